"""Files: atomic writes, checkpoints, metrics CSV, records files (JSON lines), and provenance of every run.

Everything this project writes goes through a temporary file and ``os.replace``, so a run killed
mid-write leaves the previous file intact, never half of a new one.
"""

from __future__ import annotations

import csv
import json
import math
import os
import platform
import socket
import subprocess
import tempfile
import time
import warnings
from pathlib import Path
from typing import Any

import torch


_UMASK = os.umask(0)
os.umask(_UMASK)


def _atomic(path: str | os.PathLike, write) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp makes 0600 files; give the file ordinary permissions
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    return _atomic(path, lambda f: f.write(data))


def atomic_write_json(path: str | os.PathLike, obj: Any) -> Path:
    return atomic_write_bytes(path, (json.dumps(obj, indent=2, default=jsonable) + "\n").encode())


def atomic_torch_save(path: str | os.PathLike, obj: Any) -> Path:
    return _atomic(path, lambda f: torch.save(obj, f))


def safe_torch_load(path: str | os.PathLike) -> Any:
    """``torch.load(..., weights_only=True)`` with a clear error for missing or corrupt files."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no such file: {path}")
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises several types for truncated/garbage files
        raise ValueError(f"{path} is not a readable dacairl checkpoint/policy file ({type(exc).__name__}: {exc})") from None


def jsonable(x: Any) -> Any:
    if hasattr(x, "tolist"):  # numpy arrays/scalars and tensors of any size -> plain Python values
        return x.tolist()
    if isinstance(x, Path):
        return str(x)
    raise TypeError(f"not JSON serialisable: {type(x).__name__}")


def git_commit(short: bool = False) -> str:
    """The current commit of the repository this package lives in (``+dirty`` if modified)."""
    here = Path(__file__).resolve().parent
    try:
        args = ["git", "rev-parse", "--short", "HEAD"] if short else ["git", "rev-parse", "HEAD"]
        commit = subprocess.run(args, cwd=here, capture_output=True, text=True, check=True, timeout=10).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no", "--", "."],
            cwd=here, capture_output=True, text=True, check=True, timeout=10,
        ).stdout.strip()
        return commit + ("+dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def machine_info() -> dict[str, Any]:
    """Where a number was measured: host, CPU, cores, torch threads."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return {
        "host": socket.gethostname(),
        "cpu": cpu,
        "cores": os.cpu_count(),
        "torch_threads": torch.get_num_threads(),
        "platform": platform.platform(),
    }


def versions() -> dict[str, str]:
    from importlib import metadata

    out = {"python": platform.python_version()}
    for dist in ("dacairl", "torch", "numpy", "gymnasium", "box2d", "mujoco"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            pass
    return out


def provenance(**extra: Any) -> dict[str, Any]:
    """A provenance record: commit, versions, machine and UTC time, plus ``extra``."""
    return {
        "commit": git_commit(),
        "versions": versions(),
        "machine": machine_info(),
        "time_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        **extra,
    }


class MetricsCSV:
    """Append-only metrics file, one row per log call, columns = union of keys seen (``step`` first).

    New keys rewrite the header (rare: on the first eval). On resume, rows after the checkpoint's
    step are dropped so a restarted run does not log the same steps twice.
    """

    def __init__(self, path: str | os.PathLike, resume_step: int | None = None):
        self.path = Path(path)
        self.rows: list[dict[str, Any]] = []
        self.keys: list[str] = ["step"]
        if resume_step is not None and self.path.exists():
            with open(self.path, newline="") as f:
                for row in csv.DictReader(f):
                    if int(float(row["step"])) <= resume_step:
                        self.rows.append({k: v for k, v in row.items() if v != ""})
            for row in self.rows:
                self._add_keys(row)
            self._rewrite()
        elif self.path.exists():
            self.path.unlink()

    def _add_keys(self, row: dict[str, Any]) -> bool:
        new = [k for k in row if k not in self.keys]
        self.keys += new
        return bool(new)

    def _rewrite(self) -> None:
        import io

        buf = io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=self.keys)
        writer.writeheader()
        writer.writerows(self.rows)
        atomic_write_bytes(self.path, buf.getvalue().encode())

    def log(self, step: int, metrics: dict[str, Any]) -> None:
        row = {"step": step, **{k: _fmt(v) for k, v in metrics.items()}}
        self.rows.append(row)
        if self._add_keys(row) or not self.path.exists():
            self._rewrite()
        else:
            with open(self.path, "a", newline="") as f:
                csv.DictWriter(f, fieldnames=self.keys).writerow(row)


def _fmt(v: Any) -> Any:
    if isinstance(v, float):
        return f"{v:.6g}" if math.isfinite(v) else str(v)
    return v


def read_metrics(path: str | os.PathLike) -> dict[str, list[float]]:
    """Read a metrics CSV into columns of floats (missing cells are NaN)."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    keys = list(rows[0].keys()) if rows else []
    return {k: [float(r[k]) if r.get(k) not in (None, "") else math.nan for r in rows] for k in keys}


def read_records(path: str | os.PathLike) -> list[dict[str, Any]]:
    """The records of a ``records.jsonl`` file, in file order ([] if it does not exist).

    A line that is not a JSON object with a ``run_id`` (a truncated last line left by a crash, or
    corruption) is skipped; one that is not the last line also gives a warning.
    """
    path = Path(path)
    if not path.exists():
        return []
    lines = path.read_bytes().split(b"\n")
    out = []
    for i, line in enumerate(lines):
        if not line.strip():
            continue
        try:
            record = json.loads(line)
            if not isinstance(record, dict) or "run_id" not in record:
                raise ValueError("not a record")
        except ValueError:
            if any(rest.strip() for rest in lines[i + 1:]):
                warnings.warn(f"{path}: line {i + 1} is not a record; skipped", stacklevel=2)
            continue
        out.append(record)
    return out
