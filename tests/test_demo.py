"""`python -m dacairl demo`: the README's main job. Part 1 on the shipped BipedalWalker expert; part 2, the
DAC-AIRL workflow, with a tiny configuration here (the demo's own takes minutes)."""

from __future__ import annotations

import json

import pytest
from PIL import Image

import dacairl.ui.demo
from dacairl.ui.cli import main
from dacairl.ui.demo import PARTS, format_table, run_demo
from dacairl.lab.pipeline import PipelineConfig

TINY = PipelineConfig(
    env_id="InvertedPendulum-v5", expert_size=200, augmented_size=400, dac_steps=150, airl_steps=128,
    eval_episodes=1, dac_hidden=(8, 8), airl_hidden=(8, 8), dac_disc_hidden=(8,), airl_disc_hidden=(8,),
    disc_batch_size=32, batch_size=32, ppo_n_steps=128, learning_starts=100)


def test_demo_prints_table_and_writes_gif_and_png(tmp_path, capsys):
    assert main(["demo", "--only", "expert", "--episodes", "1", "--out", str(tmp_path), "--json",
                 "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "normal" in out and "hardcore (paper seeds)" in out and "Part 2" not in out
    result = json.loads(out.strip().splitlines()[-1])
    assert [r["terrain"] for r in result["rows"]] == ["normal", "hardcore (paper seeds)", "hardcore"]
    assert result["rows"][1]["seeds"] == "42,1126,1140,37"
    gif, png = (tmp_path / "expert_walk.gif"), (tmp_path / "expert_walk.png")
    with Image.open(gif) as im:
        assert im.n_frames > 10
    with Image.open(png) as im:
        assert im.size[0] > 300
    assert not list(tmp_path.glob(".*tmp*"))


def test_demo_runs_both_parts_in_order_and_the_workflow_resumes(tmp_path, capsys):
    result = run_demo(episodes=1, out=tmp_path, video=False, seed=1, progress=True, workflow=TINY)
    out = capsys.readouterr().out
    assert out.index("Part 1") < out.index("Part 2") < out.index("DAC-AIRL  ")
    assert "[7/7] report:" in out
    assert "the baseline, AIRL-only, gets the same 128 steps on the 200" in out
    workflow = result["workflow"]
    folder = tmp_path / "workflow-seed1"
    assert workflow["out"] == str(folder) and workflow["config"]["seed"] == 1
    assert [r["method"] for r in workflow["rows"]] == ["expert", "DAC", "DAC-AIRL", "AIRL-only"]
    assert (folder / "comparison.png").exists() and (folder / "comparison.txt").read_text().strip() in out
    rows = {r["method"]: r["normal_mean"] for r in workflow["rows"]}
    assert f"({rows['DAC-AIRL']:.1f} vs {rows['AIRL-only']:.1f})" in out  # the verdict quotes the table
    assert result["rows"][0]["terrain"] == "normal" and "files" not in result

    again = run_demo(out=tmp_path, seed=1, parts=("workflow",), workflow=TINY)
    out = capsys.readouterr().out
    assert "Part 1" not in out and out.count("done earlier") == 7
    assert again["workflow"]["rows"] == workflow["rows"]


def test_cli_demo_parts(monkeypatch, tmp_path):
    calls = []
    monkeypatch.setattr(dacairl.ui.cli, "run_demo", lambda **kw: calls.append(kw) or {})
    assert main(["demo", "--only", "workflow", "--out", str(tmp_path), "--no-progress"]) == 0
    assert main(["demo", "--out", str(tmp_path), "--seed", "2"]) == 0
    assert calls[0]["parts"] == ("workflow",) and calls[0]["progress"] is False
    assert calls[1]["parts"] == PARTS and calls[1]["seed"] == 2


def test_demo_rejects_unknown_parts(tmp_path):
    with pytest.raises(ValueError, match="unknown demo part"):
        run_demo(out=tmp_path, parts=("video",))
    with pytest.raises(ValueError, match="seed must be >= 0"):
        run_demo(out=tmp_path, seed=-1, parts=("workflow",), workflow=TINY)


def test_format_table_aligns_columns():
    table = format_table([{"a": "x", "b": 1.25}, {"a": "longer", "b": -10.0}], [("a", "name", ""), ("b", "val", ".1f")])
    lines = table.splitlines()
    assert lines[0].startswith("name") and set(lines[1]) <= {"-", " "}
    assert len({len(line) for line in lines}) == 1
    assert lines[3].endswith("-10.0")
