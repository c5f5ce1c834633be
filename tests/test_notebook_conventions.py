"""The lab notebooks follow the project's conventions (DESIGN: "Notebooks and nbval")."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

NOTEBOOKS = sorted((Path(__file__).resolve().parent.parent / "notebooks").glob("*.ipynb"))


def test_there_are_notebooks_in_order():
    names = [p.name for p in NOTEBOOKS]
    assert names[:2] == ["00_environments.ipynb", "01_expert_data.ipynb"]
    prefixes = [n.split("_")[0] for n in names]
    assert prefixes == sorted(prefixes) and len(set(prefixes)) == len(prefixes)


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_layout(path):
    nb = json.loads(path.read_text())
    code = [c for c in nb["cells"] if c["cell_type"] == "code"]
    assert nb["cells"][0]["cell_type"] == "markdown", "opens with a title and what the lab is about"
    assert "import" in "".join(code[0]["source"]), "first code cell: imports and seed"
    assert "SEED" in "".join(code[0]["source"])
    params = code[1]
    assert "parameters" in params["metadata"].get("tags", []), "second code cell is tagged `parameters`"
    assert "QUICK" in "".join(params["source"])
    assert any("Try this" in "".join(c["source"]) for c in nb["cells"] if c["cell_type"] == "markdown")


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_is_stored_executed_without_widget_state(path):
    nb = json.loads(path.read_text())
    code = [c for c in nb["cells"] if c["cell_type"] == "code"]
    assert "widgets" not in nb["metadata"], "widget state is not stored"
    assert any(c["outputs"] for c in code), "stored with outputs (run `python -m dacairl notebooks`)"
    for c in code:
        if c["outputs"]:
            assert c["execution_count"] is not None, "nbval refuses outputs whose count is null"
        assert not any(o.get("output_type") == "error" for o in c["outputs"])
