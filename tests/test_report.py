"""The README's generated tables match the records in assets/ (no number typed by hand)."""

from __future__ import annotations

import json

import pytest

from dacairl.ui import report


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


def test_speed_section_shows_the_update_profile_when_recorded(monkeypatch, tmp_path):
    record = json.loads((report.ASSETS / "results" / "sac_throughput.json").read_text())
    record.pop("update_profile", None)
    (tmp_path / "results").mkdir()
    (tmp_path / "results" / "sac_throughput.json").write_text(json.dumps(record))
    monkeypatch.setattr(report, "ASSETS", tmp_path)
    assert "One update alone" not in report.speed_section()
    record.update(update_profile={"updates": 200, "update_ms": 7.25, "matmul_fraction": 0.481,
                                  "optimizer_fraction": 0.14}, env_step_ms_at_2x_sb3=6.42)
    (tmp_path / "results" / "sac_throughput.json").write_text(json.dumps(record))
    text = report.speed_section()
    assert "takes 7.2 ms: matrix products 48% of it, Adam 14%" in text and "would have 6.4 ms" in text


def test_results_section_reads_the_published_records(monkeypatch, tmp_path):
    from dacairl.lab import results
    from dacairl.lab.experiments import append_record, grid

    spec = grid("domain-shift", "paper")[0]
    append_record(tmp_path / "domain-shift-paper.jsonl", {
        "run_id": spec.run_id, "experiment": spec.experiment, "size": "paper", "algo": "dac", "learner": "td3",
        "env_id": spec.env_id, "seed": 0, "spec": spec.to_dict(), "steps": 600_000, "complete": True,
        "target_steps": 600_000, "final_eval": {"mean": 301.25}, "curve": {"step": [10_000, 20_000], "eval/return_mean": [100.0, 290.0]},
        "final_hardcore_eval": {"mean": -60.0, "seeds": [42, 1126, 1140, 37], "returns": [-50.0, -55.0, -65.0, -70.0]}})
    monkeypatch.setattr(results, "RESULTS_DIR", tmp_path)
    text = report.results_section()
    # the last two: no hardcore curve, the mean of the normal curve's (at most 5) evaluations
    assert "| dacairl DAC (td3) | -50.0 | -55.0 | -65.0 | -70.0 | -60.0 | 301.2 | - | 195.0 | 1 seed, finished |" in text
    assert "| paper AIRL | -50.9 | -56.7 | -57.3 | -58.5 | -56.6 |" in text
    assert "| dacairl DAC (td3) | 0 | 20,000 | 20,000 | 301.2 |" in text


def _arm(arm, complete, steps, final, hardcore, curve):
    return {**arm, "complete": complete, "steps": steps, "final_eval": {"mean": final},
            "final_hardcore_eval": {"mean": hardcore}, "curve": {"step": curve[0], "eval/return_mean": curve[1]}}


def test_results_section_shows_the_augmentation_experiments(monkeypatch, tmp_path):
    """Table 2 beside the paper's (one scale finished, one running, one not run) and Fig. 8's normal-terrain finals."""
    from dacairl.lab import results
    from dacairl.lab.experiments import append_record, grid

    monkeypatch.setattr(results, "RESULTS_DIR", tmp_path)
    assert "Table 2" not in report.results_section() and "Fig. 8" not in report.results_section()
    hard = grid("augmentation-hardcore", "paper")
    finished, running = hard[0].arms(), hard[1].arms()  # seed 0 of 5k -> 100k and of 30k -> 150k
    for arm, hc in zip(finished, (-80.0, -50.0, -61.0)):
        append_record(tmp_path / "augmentation-hardcore-paper.jsonl",
                      _arm(arm, True, 600_000, 100.0, hc, ([10_000], [100.0])))
    append_record(tmp_path / "augmentation-hardcore-paper.jsonl",
                  _arm(running[0], False, 600_000, 90.0, -70.0, ([600_000], [90.0])))
    append_record(tmp_path / "augmentation-hardcore-paper.jsonl",
                  _arm(running[1], False, 250_000, 80.0, -66.0, ([250_000], [80.0])))
    normal = grid("augmentation-normal", "paper")[1]  # 30k -> 300k, seed 0
    for arm, final in zip(normal.arms(), (250.0, 285.0, 200.0)):
        curve = ([100_000, 600_000], [280.0, final]) if arm["algo"] == "dac-airl" else ([600_000], [final])
        append_record(tmp_path / "augmentation-normal-paper.jsonl", _arm(arm, True, 600_000, final, -60.0, curve))
    text = report.results_section()
    assert "| 5k -> 100k | -59.8 | -62.1 | -50.0 | -61.0 | -80.0 | 1 seed, finished |" in text
    assert "| 30k -> 150k | -52.7 | -60.6 | -66.0 | - | -70.0 | 1 seed, 0 finished; seed 0 DAC-AIRL at 250k of 600k |" \
        in text
    assert "| 30k -> 300k | -45.1 | -57.3 | - | - | - | not run |" in text
    assert "| average | -52.5 | -60.0 | - | - | | |" in text
    card = json.loads((report.ASSETS / "experts" / "BipedalWalker-v3.json").read_text())
    assert f"first evaluation at or above 90% of the expert ({0.9 * card['evaluation']['return_mean']:.1f})" in text
    assert "| 30k -> 300k | 250.0 | 285.0 | 200.0 | 100,000 | not within 600,000 | 1 seed, finished |" in text
    assert text.index("Table 2") < text.index("Fig. 8")


def test_each_size_of_augmentation_results_has_its_block_naming_its_budget(monkeypatch, tmp_path):
    from dacairl.lab import results
    from dacairl.lab.experiments import append_record, grid

    monkeypatch.setattr(results, "RESULTS_DIR", tmp_path)
    lab = grid("augmentation-hardcore", "lab")[2]  # 30k -> 300k: DAC 100k steps, AIRL 600k
    for arm, hc in zip(lab.arms(), (-90.0, -55.0, -65.0)):
        append_record(tmp_path / "augmentation-hardcore-lab.jsonl",
                      _arm(arm, True, arm["target_steps"], 100.0, hc, ([arm["target_steps"]], [100.0])))
    text = report.results_section()
    assert "`--size lab`: DAC 100k steps, each AIRL run 600k (the paper: 600k each; a reduced-budget stand-in)" in text
    assert "| 30k -> 300k | -45.1 | -57.3 | -55.0 | -65.0 | -90.0 | 1 seed, finished |" in text
    paper = grid("augmentation-hardcore", "paper")[2]
    for arm in paper.arms():  # a paper-size record gets its block, first; the lab block stays
        append_record(tmp_path / "augmentation-hardcore-paper.jsonl",
                      _arm(arm, True, 600_000, 100.0, -50.0, ([600_000], [100.0])))
    text = report.results_section()
    assert "`--size paper`: DAC 600k steps, each AIRL run 600k." in text and "-55.0" in text
    assert text.index("`--size paper`") < text.index("`--size lab`")
    # a pipeline spec from before the zero-action default (its settings lack the field) ran the old rule
    old = {**paper.to_dict(), "pipeline": {k: v for k, v in paper.to_dict()["pipeline"].items()
                                           if k != "absorbing_action"}}
    assert "actor's action in s_a" in report._pipeline_budget([{**a, "spec": old} for a in paper.arms()], "paper")
    assert "s_a" not in report._pipeline_budget(paper.arms(), "paper")


def test_table2_average_over_the_papers_scales(monkeypatch, tmp_path):
    from dacairl.lab.experiments import grid

    records = [_arm(arm, True, 600_000, 0.0, hc, ([600_000], [0.0]))
               for spec, (dac_airl, airl_only) in zip(grid("augmentation-hardcore", "paper")[:3],
                                                      ((-50.0, -60.0), (-40.0, -62.0), (-30.0, -64.0)))
               for arm, hc in zip(spec.arms(), (-90.0, dac_airl, airl_only))]
    block = report.table2_block(records)
    assert "| average | -52.5 | -60.0 | -40.0 | -62.0 | | |" in block
    assert block.count("1 seed, finished") == 3


def test_results_section_shows_the_alpha_sweep_and_its_budget(monkeypatch, tmp_path):
    from dacairl.lab import results
    from dacairl.lab.experiments import grid

    lines = []
    for spec in grid("alpha-sweep", "lab")[:2]:  # alpha 0 finished, alpha 0.25 running
        done = spec.algorithm_config().alpha == 0.0
        lines.append(json.dumps({
            "run_id": spec.run_id, "experiment": spec.experiment, "size": "lab", "algo": "mixed", "learner": "sac",
            "env_id": spec.env_id, "seed": 0, "spec": spec.to_dict(), "steps": 50_000 if done else 20_000,
            "complete": done, "target_steps": 50_000, "final_eval": {"mean": 250.0 if done else 10.0},
            "final_hardcore_eval": {"mean": -80.0 if done else -100.0},
            "curve": {"step": [10_000, 20_000], "eval/return_mean": [200.0, 300.0],
                      "eval/hardcore_return_mean": [-90.0, -70.0]}}))
    (tmp_path / "alpha-sweep-lab.jsonl").write_text("\n".join(lines) + "\n")
    monkeypatch.setattr(results, "RESULTS_DIR", tmp_path)
    text = report.results_section()
    assert "**Fig. 10 (alpha sweep)**" in text and "50k steps per run (the paper: 600k; a reduced-budget stand-in)" in text
    assert "| 0 | zero | -80.0 | -80.0 | 250.0 | 250.0 | 1 seed, finished |" in text
    assert "| 0.25 | zero | -100.0 | -80.0 | 10.0 | 250.0 | 1 seed, 0 finished; at 20k of 50k steps |" in text


def test_alpha_sweep_with_two_seeds_shows_each_run_beside_the_mean(monkeypatch, tmp_path):
    from dacairl.lab import results
    from dacairl.lab.experiments import grid

    specs = [s for s in grid("alpha-sweep", "lab") if s.algorithm_config().alpha == 0.75]
    assert [s.seed for s in specs] == [0, 1]
    lines = [json.dumps({
        "run_id": spec.run_id, "experiment": spec.experiment, "size": "lab", "algo": "mixed", "learner": "sac",
        "env_id": spec.env_id, "seed": spec.seed, "spec": spec.to_dict(), "steps": 50_000, "complete": True,
        "target_steps": 50_000, "final_eval": {"mean": normal}, "final_hardcore_eval": {"mean": hardcore},
        "curve": {"step": [50_000], "eval/return_mean": [normal], "eval/hardcore_return_mean": [hardcore]}})
        for spec, normal, hardcore in zip(specs, (300.0, -100.0), (-40.0, -110.0))]
    (tmp_path / "alpha-sweep-lab.jsonl").write_text("\n".join(lines) + "\n")
    monkeypatch.setattr(results, "RESULTS_DIR", tmp_path)
    text = report.results_section()
    assert "| per seed: hardcore / normal | runs |" in text
    assert "| 0.75 | zero | -75.0 | -75.0 | 100.0 | 100.0 | s0 -40.0 / 300.0; s1 -110.0 / -100.0 | 2 seeds, finished |" \
        in text
