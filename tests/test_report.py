"""The README's generated tables match the records in assets/ (no number typed by hand)."""

from __future__ import annotations

import json

import pytest

from dacairl import report


def test_readme_is_current_with_assets():
    assert report.update_readme(check=True), "README.md is stale: run `python -m dacairl report`"


def test_render_fills_sections_from_cards(tmp_path):
    text = "x\n" + "".join(f"<!-- {name}:start -->\nold\n<!-- {name}:end -->\n" for name in report.SECTIONS)
    out = report.render(text)
    card = json.loads((report.ASSETS / "experts" / "InvertedPendulum-v5.json").read_text())
    assert f"{card['evaluation']['return_mean']:.1f}" in out
    assert "old" not in out


def test_render_requires_markers():
    with pytest.raises(ValueError, match="markers"):
        report.render("no markers here")


def test_results_section_reads_the_published_records(monkeypatch, tmp_path):
    from dacairl import results
    from dacairl.experiments import append_record, grid

    spec = grid("domain-shift", "paper")[0]
    append_record(tmp_path / "domain-shift-paper.jsonl", {
        "run_id": spec.run_id, "experiment": spec.experiment, "size": "paper", "algo": "dac", "learner": "td3",
        "env_id": spec.env_id, "seed": 0, "steps": 600_000, "complete": True, "target_steps": 600_000,
        "final_eval": {"mean": 301.25}, "curve": {"step": [10_000, 20_000], "eval/return_mean": [100.0, 290.0]},
        "final_hardcore_eval": {"mean": -60.0, "seeds": [42, 1126, 1140, 37], "returns": [-50.0, -55.0, -65.0, -70.0]}})
    monkeypatch.setattr(results, "RESULTS_DIR", tmp_path)
    text = report.results_section()
    assert "| dacairl DAC (td3) | -50.0 | -55.0 | -65.0 | -70.0 | -60.0 | 301.2 | 1 seed, finished |" in text
    assert "| paper AIRL | -50.9 | -56.7 | -57.3 | -58.5 | -56.6 |" in text
    assert "| dacairl DAC (td3) | 0 | 20,000 | 20,000 | 301.2 |" in text
