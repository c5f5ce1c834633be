"""Tests of dacairl.io: atomic writes, metrics CSV, safe loading, provenance."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
import torch

from dacairl.io import (
    MetricsCSV,
    atomic_torch_save,
    atomic_write_bytes,
    atomic_write_json,
    git_commit,
    machine_info,
    provenance,
    read_metrics,
    safe_torch_load,
    versions,
)


def leftovers(folder: Path):
    return [p.name for p in folder.iterdir() if p.name.endswith(".tmp")]


def test_atomic_write_json_round_trip(tmp_path):
    path = tmp_path / "sub" / "dir" / "x.json"  # parents are created
    atomic_write_json(path, {"a": 1, "b": [1.5, "x"], "p": Path("/tmp/q"), "f": np.float32(0.5),
                             "i": np.int64(3), "t": torch.tensor(2.0)})
    assert json.loads(path.read_text()) == {"a": 1, "b": [1.5, "x"], "p": "/tmp/q", "f": 0.5, "i": 3, "t": 2.0}
    assert path.read_text().endswith("\n")


def test_atomic_write_json_failure_keeps_old_file(tmp_path):
    path = tmp_path / "x.json"
    atomic_write_json(path, {"old": True})
    with pytest.raises(TypeError, match="not JSON serialisable"):
        atomic_write_json(path, {"new": object()})
    assert json.loads(path.read_text()) == {"old": True}
    assert leftovers(tmp_path) == []


@pytest.mark.parametrize("value", [np.array([1.0, 2.0]), torch.tensor([1.0, 2.0])])
def test_atomic_write_json_arrays(tmp_path, value):
    atomic_write_json(tmp_path / "a.json", {"v": value})
    assert json.loads((tmp_path / "a.json").read_text()) == {"v": [1.0, 2.0]}


def test_atomic_write_failure_mid_write_keeps_old_file(tmp_path):
    path = tmp_path / "x.pt"
    atomic_torch_save(path, {"w": torch.ones(3)})
    with pytest.raises(Exception):
        atomic_torch_save(path, {"w": torch.zeros(3), "f": lambda: 0})  # a lambda cannot be pickled
    assert torch.equal(safe_torch_load(path)["w"], torch.ones(3))
    assert leftovers(tmp_path) == [] and [p.name for p in tmp_path.iterdir()] == ["x.pt"]
    atomic_write_bytes(tmp_path / "b.bin", b"abc")
    assert (tmp_path / "b.bin").read_bytes() == b"abc"


def test_safe_torch_load(tmp_path):
    atomic_torch_save(tmp_path / "ok.pt", {"x": torch.arange(3), "n": 4})
    out = safe_torch_load(tmp_path / "ok.pt")
    assert out["n"] == 4 and torch.equal(out["x"], torch.arange(3))
    with pytest.raises(FileNotFoundError, match="no such file"):
        safe_torch_load(tmp_path / "missing.pt")
    (tmp_path / "bad.pt").write_bytes(b"\x00garbage" * 100)
    with pytest.raises(ValueError, match="bad.pt is not a readable"):
        safe_torch_load(tmp_path / "bad.pt")
    data = (tmp_path / "ok.pt").read_bytes()
    (tmp_path / "short.pt").write_bytes(data[: len(data) // 3])
    with pytest.raises(ValueError, match="not a readable"):
        safe_torch_load(tmp_path / "short.pt")


def test_metrics_csv_adds_columns(tmp_path):
    path = tmp_path / "m.csv"
    m = MetricsCSV(path)
    m.log(1, {"a": 0.5})
    m.log(2, {"a": 0.25, "b": 3})
    m.log(3, {"b": 4})
    m.log(4, {"a": 1 / 3, "b": float("nan"), "c": float("inf")})
    header = path.read_text().splitlines()[0]
    assert header == "step,a,b,c"
    cols = read_metrics(path)
    assert cols["step"] == [1, 2, 3, 4]
    assert cols["a"][:2] == [0.5, 0.25] and math.isnan(cols["a"][2])
    assert cols["a"][3] == pytest.approx(1 / 3, rel=1e-5)  # written with 6 significant digits
    assert math.isnan(cols["b"][0]) and cols["b"][1:3] == [3, 4] and math.isnan(cols["b"][3])
    assert math.isinf(cols["c"][3]) and all(math.isnan(x) for x in cols["c"][:3])


def test_metrics_csv_fresh_run_replaces_old_file(tmp_path):
    path = tmp_path / "m.csv"
    m = MetricsCSV(path)
    m.log(1, {"a": 1.0})
    MetricsCSV(path)  # not resuming: the old file goes
    assert not path.exists()


def test_metrics_csv_resume_drops_rows_after_step(tmp_path):
    path = tmp_path / "m.csv"
    m = MetricsCSV(path)
    for step in (10, 20, 30, 40):
        m.log(step, {"a": float(step)})
    m.log(50, {"a": 5.0, "late": 1.0})
    resumed = MetricsCSV(path, resume_step=30)
    assert [int(r["step"]) for r in resumed.rows] == [10, 20, 30]
    assert read_metrics(path)["step"] == [10, 20, 30]
    assert "late" not in read_metrics(path)  # columns only of kept rows
    resumed.log(40, {"a": 44.0})
    resumed.log(50, {"a": 55.0, "b": 1.0})
    cols = read_metrics(path)
    assert cols["step"] == [10, 20, 30, 40, 50]
    assert cols["a"] == [10, 20, 30, 44, 55]
    assert math.isnan(cols["b"][0]) and cols["b"][4] == 1.0
    # resuming when no file exists starts empty
    fresh = MetricsCSV(tmp_path / "none.csv", resume_step=5)
    assert fresh.rows == []


def test_read_metrics_empty(tmp_path):
    (tmp_path / "e.csv").write_text("")
    assert read_metrics(tmp_path / "e.csv") == {}


def test_provenance():
    p = provenance(run_id="abc", steps=3)
    assert {"commit", "versions", "machine", "time_utc"} <= set(p)
    assert p["run_id"] == "abc" and p["steps"] == 3
    assert re.fullmatch(r"[0-9a-f]{40}(\+dirty)?", p["commit"]), p["commit"]
    assert re.fullmatch(r"[0-9a-f]{4,40}(\+dirty)?", git_commit(short=True))
    v = versions()
    assert {"python", "torch", "numpy", "gymnasium", "dacairl"} <= set(v)
    assert v["torch"].split("+")[0] == torch.__version__.split("+")[0]
    m = machine_info()
    assert {"host", "cpu", "cores", "torch_threads", "platform"} <= set(m)
    assert m["torch_threads"] == torch.get_num_threads() == 1
    assert isinstance(m["cores"], int) and m["cores"] >= 1
    assert re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ", p["time_utc"])
    json.dumps(p)  # provenance is JSON-serialisable as is
