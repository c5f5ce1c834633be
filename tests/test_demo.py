"""`python -m dacairl demo`: the README's main job, end to end on the shipped BipedalWalker expert."""

from __future__ import annotations

import json

from PIL import Image

from dacairl.cli import main
from dacairl.demo import format_table


def test_demo_prints_table_and_writes_gif_and_png(tmp_path, capsys):
    assert main(["demo", "--episodes", "1", "--out", str(tmp_path), "--json", "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "normal" in out and "hardcore (paper seeds)" in out
    result = json.loads(out.strip().splitlines()[-1])
    assert [r["terrain"] for r in result["rows"]] == ["normal", "hardcore (paper seeds)", "hardcore"]
    assert result["rows"][1]["seeds"] == "42,1126,1140,37"
    gif, png = (tmp_path / "expert_walk.gif"), (tmp_path / "expert_walk.png")
    with Image.open(gif) as im:
        assert im.n_frames > 10
    with Image.open(png) as im:
        assert im.size[0] > 300


def test_format_table_aligns_columns():
    table = format_table([{"a": "x", "b": 1.25}, {"a": "longer", "b": -10.0}], [("a", "name", ""), ("b", "val", ".1f")])
    lines = table.splitlines()
    assert lines[0].startswith("name") and set(lines[1]) <= {"-", " "}
    assert len({len(line) for line in lines}) == 1
    assert lines[3].endswith("-10.0")
