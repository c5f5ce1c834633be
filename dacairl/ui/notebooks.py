"""Execute the lab notebooks in quick mode and store them with their outputs (what nbval checks).

``python -m dacairl notebooks`` runs every ``notebooks/*.ipynb`` top to bottom in a fresh kernel
with ``DACAIRL_QUICK=1`` and writes it back in place (atomically), keeping execution counts (nbval
refuses outputs whose count is null) and dropping widget state (nbval compares no widget models,
and stored widget state renders as "Error displaying widget" once the kernel is gone).
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable
from pathlib import Path

from dacairl.io import atomic_write_bytes
from dacairl.lab.results import STAND_INS

NOTEBOOKS_DIR = Path(__file__).resolve().parents[2] / "notebooks"


def execute_notebook(path: str | Path, timeout: int = 900, quick: bool = True) -> Path:
    """Execute one notebook in place; returns its path. Raises if a cell fails."""
    import nbformat
    from nbclient import NotebookClient

    path = Path(path)
    nb = nbformat.read(path, as_version=4)
    env_before = os.environ.get("DACAIRL_QUICK")
    os.environ["DACAIRL_QUICK"] = "1" if quick else "0"
    os.environ.setdefault("MUJOCO_GL", "egl")
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    try:
        client = NotebookClient(nb, timeout=timeout, kernel_name="python3",
                                resources={"metadata": {"path": str(path.parent)}})
        client.execute()
    finally:
        if env_before is None:
            os.environ.pop("DACAIRL_QUICK", None)
        else:
            os.environ["DACAIRL_QUICK"] = env_before
    nb.metadata.pop("widgets", None)
    for cell in nb.cells:
        cell.metadata.pop("execution", None)
    atomic_write_bytes(path, nbformat.writes(nb).encode())
    return path


def execute_all(names: list[str] | None = None, timeout: int = 900) -> list[Path]:
    paths = sorted(NOTEBOOKS_DIR.glob("*.ipynb"))
    if names:
        paths = [p for p in paths if any(n in p.name for n in names)]
        if not paths:
            raise FileNotFoundError(f"no notebook matches {names} in {NOTEBOOKS_DIR}")
    done = []
    for p in paths:
        print(f"executing {p.name} ...", flush=True)
        done.append(execute_notebook(p, timeout=timeout))
    return done


def readers_of(experiments: Iterable[str]) -> list[Path]:
    """The notebooks whose code names one of ``experiments`` as a string literal ('"sanity"'), or an experiment
    whose tables count their runs (``results.STAND_INS``): those print published records, so nbval's stored
    outputs go stale when those records change, until the notebook is executed again."""
    names = set(experiments)
    names |= {target for source, target in STAND_INS if source in names}
    found = []
    for path in sorted(NOTEBOOKS_DIR.glob("*.ipynb")):
        cells = json.loads(path.read_text()).get("cells", [])
        code = "\n".join("".join(c.get("source", "")) for c in cells if c.get("cell_type") == "code")
        if any(f'"{name}"' in code or f"'{name}'" in code for name in names):
            found.append(path)
    return found
