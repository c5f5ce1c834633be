"""Publishing sweep records into the results folder, and the summaries notebooks and the README read."""

from __future__ import annotations

import json
import shutil
from dataclasses import replace

import pytest

from cli_helpers import cli
from dacairl.lab.experiments import grid
from dacairl.lab.records import append_record, read_records
from dacairl.lab import compat
from dacairl.lab.results import (arm_of, augmentation_of, episode_outcomes, final_table, load_results,
                                 progress_records, publish, shipped_policy, spec_for, steps_to, twin_records)


def _record(spec, steps, final, hardcore=None, curve=None):
    return {"run_id": spec.run_id, "experiment": spec.experiment, "size": spec.size, "algo": spec.algo,
            "learner": spec.learner, "env_id": spec.env_id, "seed": spec.seed, "spec": spec.to_dict(),
            "steps": steps, "wall_time_s": 1.0, "final_eval": {"mean": final},
            "final_hardcore_eval": hardcore, "curve": curve or {"step": [steps], "eval/return_mean": [final]}}


def _write_metrics(run_dir, rows):
    run_dir.mkdir(parents=True)
    keys = ["step", "eval/return_mean", "eval/return_std", "time/wall_s"]
    keys += sorted({k for r in rows for k in r} - set(keys))
    lines = [",".join(keys)] + [",".join("" if r.get(k) is None else str(r[k]) for k in keys) for r in rows]
    (run_dir / "metrics.csv").write_text("\n".join(lines) + "\n")


@pytest.fixture
def specs():
    return grid("sanity", "quick")  # InvertedPendulum-v5 and Hopper-v5, DAC and AIRL


def test_spec_for_finds_grid_runs_and_nothing_else(specs):
    assert spec_for(specs[1].run_id) == specs[1]
    assert spec_for("sanity_quick_dac-td3_nothing_1234") is None
    assert spec_for("not-an-experiment") is None


def test_progress_record_reads_the_curve_so_far(tmp_path, specs):
    run_dir = tmp_path / specs[0].run_id
    _write_metrics(run_dir, [{"step": 500, "time/wall_s": 3.0},
                             {"step": 1000, "eval/return_mean": 12.5, "eval/return_std": 1.5, "time/wall_s": 6.0}])
    (rec,) = progress_records(run_dir)
    assert rec["complete"] is False and rec["steps"] == 1000 and rec["target_steps"] == specs[0].steps
    assert rec["final_eval"] == {"mean": 12.5, "std": 1.5}
    assert rec["curve"]["step"] == [1000] and rec["curve"]["eval/return_mean"] == [12.5]
    assert rec["final_hardcore_eval"] is None
    empty = tmp_path / specs[1].run_id
    _write_metrics(empty, [{"step": 500}])
    assert progress_records(empty) == []  # no evaluation yet: nothing to show


def test_progress_record_says_how_the_last_evaluation_ended(tmp_path):
    """A run still training shows its last evaluation's falls, length, distance and course share, as a finished
    run's final one does; rows logged before evaluations recorded them leave those unknown."""
    spec = next(s for s in grid("domain-shift", "quick") if s.algo == "dac")
    run_dir = tmp_path / spec.run_id
    _write_metrics(run_dir, [{"step": 1000, "eval/return_mean": 12.5, "eval/hardcore_return_mean": -30.0,
                              "eval/fall_rate": 0.5, "eval/length_mean": 900.0, "eval/distance_mean": 40.0,
                              "eval/course_share": 0.45, "eval/hardcore_fall_rate": 0.25,
                              "eval/hardcore_length_mean": 1600.0, "eval/hardcore_distance_mean": 3.0,
                              "eval/hardcore_course_share": 0.03}])
    (rec,) = progress_records(run_dir)
    assert episode_outcomes(rec["final_eval"], spec.env_id) == {
        "fall_rate": 0.5, "mean_length": 900.0, "mean_distance": 40.0, "course_share": 0.45}
    assert episode_outcomes(rec["final_hardcore_eval"], spec.env_id) == {
        "fall_rate": 0.25, "mean_length": 1600.0, "mean_distance": 3.0, "course_share": 0.03}
    old = tmp_path / "old" / spec.run_id
    _write_metrics(old, [{"step": 1000, "eval/return_mean": 12.5, "eval/hardcore_return_mean": -30.0}])
    (rec,) = progress_records(old)
    assert rec["final_hardcore_eval"] == {"mean": -30.0}
    assert episode_outcomes(rec["final_hardcore_eval"], spec.env_id) == {
        "fall_rate": None, "mean_length": None, "mean_distance": None, "course_share": None}


def test_progress_of_a_run_made_before_the_absorbing_pin(tmp_path, specs):
    """A folder of a run from before every pin (old run id) still reads, labelled with the rules it ran."""
    dac = next(s for s in specs if s.algo == "dac")
    old = replace(dac, overrides=compat.unpinned(dac.algo, dac.learner, dac.overrides)[-1])
    assert old.run_id != dac.run_id and not {k for k, _ in old.overrides} & {p.key for p in compat.PINS}
    _write_metrics(tmp_path / old.run_id, [{"step": 1000, "eval/return_mean": 7.0}])
    (rec,) = progress_records(tmp_path / old.run_id)
    assert rec["run_id"] == old.run_id
    assert arm_of(rec) == "DAC (td3, policy action in s_a, s_a rows in the actor loss, DAC loss 0.5 x BCE)"
    _write_metrics(tmp_path / dac.run_id, [{"step": 1000, "eval/return_mean": 7.0}])
    assert arm_of(progress_records(tmp_path / dac.run_id)[0]) == "DAC (td3)"


def test_publish_merges_finished_and_running_runs(tmp_path, specs):
    sweep, results = tmp_path / "sweep", tmp_path / "results"
    (sweep / "runs").mkdir(parents=True)
    append_record(sweep / "records.jsonl", _record(specs[0], specs[0].steps, 900.0))
    (sweep / "runs" / specs[0].run_id).mkdir()
    (sweep / "runs" / specs[0].run_id / "policy.pt").write_bytes(b"policy bytes")
    _write_metrics(sweep / "runs" / specs[1].run_id, [{"step": 1000, "eval/return_mean": 5.0}])

    written = publish(sweep, results)
    path = results / "sanity-quick.jsonl"
    assert written == {str(path): 2}
    recs = {r["run_id"]: r for r in load_results("sanity", "quick", results)}
    assert recs[specs[0].run_id]["complete"] is True
    assert recs[specs[1].run_id]["complete"] is False and recs[specs[1].run_id]["steps"] == 1000
    assert (results / recs[specs[0].run_id]["shipped"]["policy"]).read_bytes() == b"policy bytes"
    assert [r["run_id"] for r in load_results("sanity", "quick", results, complete_only=True)] == [specs[0].run_id]

    # the running run finishes: its full record replaces the progress record
    append_record(sweep / "records.jsonl", _record(specs[1], specs[1].steps, 950.0))
    publish(sweep, results)
    recs = {r["run_id"]: r for r in load_results("sanity", "quick", results)}
    assert len(recs) == 2 and recs[specs[1].run_id]["complete"] is True
    assert recs[specs[1].run_id]["final_eval"]["mean"] == 950.0

    # a second sweep folder holding an older, unfinished copy of that run never replaces the finished record
    other = tmp_path / "other"
    _write_metrics(other / "runs" / specs[1].run_id, [{"step": 500, "eval/return_mean": 1.0}])
    kept = []
    publish(other, results, kept=kept)
    assert {r["run_id"]: r for r in load_results("sanity", "quick", results)}[specs[1].run_id]["complete"] is True
    assert kept == [f"kept {specs[1].run_id}: published as finished; this sweep's run is at 500 steps"]
    assert all(json.loads(line) for line in path.read_text().splitlines())  # strict JSON lines


def test_publish_keeps_the_progress_that_got_furthest(tmp_path, specs):
    """A run begun again from scratch (its checkpoint lost with a machine) does not hide the published
    progress of its earlier try until it passes it."""
    results = tmp_path / "results"
    first, again = tmp_path / "first", tmp_path / "again"
    _write_metrics(first / "runs" / specs[1].run_id, [{"step": 3000, "eval/return_mean": 30.0}])
    publish(first, results)
    _write_metrics(again / "runs" / specs[1].run_id, [{"step": 1000, "eval/return_mean": 10.0}])
    kept = []
    publish(again, results, kept=kept)
    (rec,) = load_results("sanity", "quick", results)
    assert rec["steps"] == 3000 and rec["final_eval"]["mean"] == 30.0
    assert kept == [f"kept {specs[1].run_id}: its published progress reached 3,000 steps; this sweep's run is at "
                    "1,000 and replaces it once it passes that"]
    shutil.rmtree(again)
    _write_metrics(again / "runs" / specs[1].run_id, [{"step": 1000, "eval/return_mean": 10.0},
                                                      {"step": 4000, "eval/return_mean": 40.0}])
    publish(again, results)
    (rec,) = load_results("sanity", "quick", results)
    assert rec["steps"] == 4000 and rec["final_eval"]["mean"] == 40.0


def test_results_publish_prints_what_it_kept(tmp_path, monkeypatch):
    def fake_publish(sweep_dir, include_progress=True, policies=True, kept=None):
        kept.append("kept run-a: its published progress reached 3,000 steps; ...")
        return {"assets/results/sanity-quick.jsonl": 1}

    monkeypatch.setattr("dacairl.ui.cli.publish", fake_publish)
    code, out, _ = cli(["results", "publish", tmp_path, "--no-policies"])
    lines = out.splitlines()
    assert code == 0 and lines[:2] == ["assets/results/sanity-quick.jsonl: 1 records",
                                       "kept run-a: its published progress reached 3,000 steps; ..."]
    # the notebook that prints the sanity records, whose stored outputs nbval compares, is named with its command
    assert len(lines) == 3 and "nbval compares their stored outputs: 06_mujoco_sanity.ipynb;" in lines[2]
    assert "`python -m dacairl notebooks 06`" in lines[2]
    code, out, _ = cli(["results", "publish", tmp_path, "--no-policies", "--json"])
    assert code == 0 and json.loads(out.splitlines()[-1])["kept"] == ["kept run-a: its published progress reached "
                                                                      "3,000 steps; ..."]


def test_the_notebooks_that_print_an_experiments_records():
    from dacairl.ui.notebooks import readers_of

    def names(*experiments):
        return [p.name.split("_")[0] for p in readers_of(experiments)]

    assert names("sanity") == ["06"] and names("alpha-sweep") == ["05"]
    assert names("augmentation-hardcore") == names("augmentation-normal") == ["04"]
    assert names("airl-tuning") == names("domain-shift") == ["02", "03"]  # airl-tuning's runs count as domain-shift's
    assert names("sanity", "reward-transfer") == ["06", "07"] and names("airl-horizon") == names() == []


def test_publish_refuses_a_folder_that_is_not_a_sweep(tmp_path):
    with pytest.raises(FileNotFoundError, match="not a sweep folder"):
        publish(tmp_path / "nothing", tmp_path / "results")
    code, _, err = cli(["results", "publish", tmp_path / "nothing"])
    assert code == 2 and "not a sweep folder" in err


def test_final_table_averages_over_seeds_and_keeps_hardcore_seeds(specs):
    a, b, c = (specs[0].__class__.from_dict({**specs[0].to_dict(), "seed": s}) for s in (0, 1, 2))
    recs = [
        dict(_record(a, 2000, 100.0, {"mean": -50.0, "seeds": [42, 37], "returns": [-40.0, -60.0]},
                     {"step": [1000, 2000], "eval/return_mean": [50.0, 100.0]}), complete=True),
        dict(_record(b, 2000, 200.0, {"mean": -30.0, "seeds": [42, 37], "returns": [-20.0, -40.0]},
                     {"step": [1000, 2000], "eval/return_mean": [95.0, 200.0]}), complete=True),
        dict(_record(c, 1000, 300.0, {"mean": -10.0}, {"step": [1000], "eval/return_mean": [300.0]}),
             complete=False, target_steps=2000),
    ]
    finished, running = final_table(recs, threshold=90.0)  # a running run never shares a row
    assert finished["seeds"] == [0, 1] and finished["complete"] == 2
    assert finished["steps"] == 2000 and finished["target_steps"] == 2000
    assert finished["normal_mean"] == pytest.approx(150.0) and finished["hardcore_mean"] == pytest.approx(-40.0)
    assert finished["hardcore_per_seed"] == {"42": -30.0, "37": -50.0}
    assert finished["hardcore_by_run"] == {0: -50.0, 1: -30.0} and finished["normal_by_run"] == {0: 100.0, 1: 200.0}
    assert finished["steps_to_threshold"] == {0: 2000, 1: 1000}
    assert running["seeds"] == [2] and running["complete"] == 0 and running["steps"] == 1000
    assert running["normal_mean"] == pytest.approx(300.0) and running["hardcore_per_seed"] == {}
    assert steps_to(recs[0], 1e9) is None
    from dacairl.ui.report import _status

    assert _status(finished) == "2 seeds, finished" and _status(running) == "1 seed, 0 finished; at 1k of 2k steps"
    # two runs still training at different steps: the runs cell names each seed's, not only the lesser
    c, d = (specs[0].__class__.from_dict({**specs[0].to_dict(), "seed": s}) for s in (1, 2))
    (both,) = final_table([dict(_record(spec, steps, 100.0), complete=False, target_steps=600_000)
                           for spec, steps in ((c, 540_000), (d, 480_500))])
    assert both["steps_by_run"] == {1: 540_000, 2: 480_500} and both["steps"] == 480_500
    assert _status(both) == "2 seeds, 0 finished; seed 1 at 540k, seed 2 at 480k of 600k steps"


def test_final_table_keeps_runs_of_each_absorbing_action_apart(specs):
    dac = next(s for s in specs if s.algo == "dac")
    unpinned = replace(dac, overrides=tuple(o for o in dac.overrides if o[0] != "absorbing_action"))
    old = dict(_record(unpinned, 2000, 100.0), complete=True, algorithm={"name": "dac"})  # before the setting
    policy = dict(_record(dac, 2000, 120.0), complete=True, algorithm={"name": "dac", "absorbing_action": "policy"})
    zero = dict(_record(dac, 2000, 300.0), complete=True, algorithm={"name": "dac", "absorbing_action": "zero"})
    rows = final_table([old, policy, zero])
    assert [(r["arm"], r["absorbing_action"], len(r["seeds"])) for r in rows] == [  # today's default first
        ("DAC (td3)", "zero", 1), ("DAC (td3, policy action in s_a)", "policy", 2)]
    assert rows[0]["normal_mean"] == pytest.approx(300.0) and rows[1]["normal_mean"] == pytest.approx(110.0)
    # the earlier DAC loss alone (the zero action) is a row of its own, with a name of its own
    old_loss = dict(_record(dac, 2000, 80.0), complete=True,
                    algorithm={"name": "dac", "absorbing_action": "zero", "disc": {"bce_weight": 0.5}})
    rows = final_table([old, policy, zero, old_loss])
    assert [r["arm"] for r in rows] == ["DAC (td3)", "DAC (td3, DAC loss 0.5 x BCE)", "DAC (td3, policy action in s_a)"]
    assert rows[1]["normal_mean"] == pytest.approx(80.0) and len({r["arm"] for r in rows}) == len(rows)
    # with PPO no critic bootstraps through s_a: the setting names no row
    airl = next(s for s in specs if s.algo == "airl")
    ppo = [dict(_record(airl, 2000, 50.0), complete=True, algorithm={"name": "airl", **extra})
           for extra in ({}, {"absorbing_action": "policy"}, {"absorbing_action": "zero"})]
    assert [(r["arm"], r["absorbing_action"], len(r["seeds"])) for r in final_table(ppo)] == [("AIRL (ppo)", None, 3)]


def test_twin_records_are_other_experiments_runs_of_a_grid_spec_not_yet_published_there(tmp_path):
    """airl-tuning's entropy_weight=0.1 runs are domain-shift's AIRL runs of today's default; its other settings'
    runs are not, and a run domain-shift has published itself takes the place of its twin."""
    tuning = grid("airl-tuning", "paper")
    for spec in tuning[:8]:  # seeds 0 and 1 of every setting
        append_record(tmp_path / "airl-tuning-paper.jsonl", dict(_record(spec, 600_000, 1.0), complete=True))
    twins = twin_records("domain-shift", "paper", ("airl-tuning",), tmp_path)
    assert [(r["seed"], r["spec"]["overrides"]) for r in twins] == [(0, [["entropy_weight", 0.1]]),
                                                                     (1, [["entropy_weight", 0.1]])]
    assert arm_of(twins[0]) == "AIRL (ppo)"  # today's rules: an unnamed row
    own = next(s for s in grid("domain-shift", "paper") if s.algo == "airl" and s.seed == 1)
    append_record(tmp_path / "domain-shift-paper.jsonl", dict(_record(own, 600_000, 2.0), complete=True))
    assert [r["seed"] for r in twin_records("domain-shift", "paper", ("airl-tuning",), tmp_path)] == [0]
    assert twin_records("sample-efficiency", "paper", ("airl-tuning",), tmp_path) == []  # no hardcore evaluations


def test_an_airl_ppo_run_of_the_entropy_weight_before_is_a_row_of_its_own(specs):
    airl = next(s for s in specs if s.algo == "airl")
    old = replace(airl, overrides=compat.unpinned("airl", "ppo", airl.overrides)[-1])
    recs = [dict(_record(spec, 2000, final), complete=True) for spec, final in ((old, 10.0), (airl, 30.0))]
    assert compat.record_rules(recs[0]) == (("entropy_weight", 1.0),)
    assert [(r["arm"], r["normal_mean"]) for r in final_table(recs)] == [
        ("AIRL (ppo)", 30.0), ("AIRL (ppo, AIRL reward f - log pi)", 10.0)]  # today's first


def test_final_table_last_columns_average_the_last_evaluations(specs):
    a, b = (specs[0].__class__.from_dict({**specs[0].to_dict(), "seed": s}) for s in (0, 1))
    steps = list(range(1000, 8000, 1000))
    curve_a = {"step": steps, "eval/return_mean": [0.0, 0, 10, 20, 30, 40, -50],  # last 5: mean 10
               "eval/hardcore_return_mean": [0.0, 0, -1, -2, -3, -4, -5]}        # last 5: mean -3
    curve_b = {"step": steps[:2], "eval/return_mean": [4.0, 6.0]}                 # fewer than 5: mean 5
    recs = [dict(_record(a, 7000, -50.0, {"mean": -5.0}, curve_a), complete=True),
            dict(_record(b, 7000, 6.0, None, curve_b), complete=True)]
    (row,) = final_table(recs)
    assert row["normal_mean"] == pytest.approx(-22.0)  # the final evaluations: (-50 + 6) / 2
    assert row["normal_last"] == pytest.approx(7.5)    # (10 + 5) / 2
    assert row["hardcore_last"] == pytest.approx(-3.0)  # only run a has hardcore evaluations


def test_shipped_policy_loads_the_copied_policy(tmp_path, specs, small_policy_file):
    sweep, results = tmp_path / "sweep", tmp_path / "results"
    run_dir = sweep / "runs" / specs[0].run_id
    run_dir.mkdir(parents=True)
    shutil.copy(small_policy_file, run_dir / "policy.pt")
    append_record(sweep / "records.jsonl", _record(specs[0], specs[0].steps, 1.0))
    publish(sweep, results)
    (rec,) = read_records(results / "sanity-quick.jsonl")
    policy = shipped_policy(rec, results)
    assert policy.act([0.0, 0.0, 0.0, 0.0]).shape == (1,)
    assert shipped_policy({"run_id": "x"}, results) is None


def test_final_table_keeps_each_alpha_of_the_mixed_algorithm_apart():
    specs = grid("alpha-sweep", "quick")
    recs = [dict(_record(s, s.steps, float(i)), complete=True) for i, s in enumerate(specs)]
    rows = final_table(recs)
    assert [row["alpha"] for row in rows] == [0.0, 0.25, 0.5, 0.75, 1.0]
    assert [row["arm"] for row in rows][1] == "mixed alpha=0.25 (sac)"
    assert [row["normal_mean"] for row in rows] == [0.0, 1.0, 2.0, 3.0, 4.0]


# ---- DAC-AIRL pipeline runs (augmentation experiments): one record per arm -------------------------------


@pytest.fixture
def pipeline_spec():
    return grid("augmentation-hardcore", "quick")[0]  # 500 -> 10k


def _arm_record(arm, final, hardcore, complete=True, steps=None):
    """A record of one pipeline arm as make_pipeline_records / progress_records write it (the fields read here)."""
    steps = arm["target_steps"] if steps is None else steps
    return {**arm, "complete": complete, "steps": steps, "wall_time_s": 1.0, "final_eval": {"mean": final},
            "final_hardcore_eval": {"mean": hardcore, "seeds": [42, 1126, 1140, 37], "returns": [hardcore] * 4},
            "curve": {"step": [steps], "eval/return_mean": [final]}}


def test_spec_for_finds_pipeline_runs(pipeline_spec):
    assert spec_for(pipeline_spec.run_id) == pipeline_spec
    assert spec_for(pipeline_spec.record_ids[0]) is None  # an arm's record id is not a run folder name


def test_progress_records_of_a_running_pipeline(tmp_path, pipeline_spec):
    """DAC has finished training, DAC-AIRL is half way, AIRL-only has not started: two progress records."""
    folder = tmp_path / pipeline_spec.run_id
    _write_metrics(folder / "dac", [{"step": 1000, "eval/return_mean": -110.0, "time/wall_s": 5.0},
                                    {"step": 2000, "eval/return_mean": -100.0, "eval/return_std": 2.0}])
    _write_metrics(folder / "dac-airl", [{"step": 512, "time/wall_s": 1.0},
                                         {"step": 1024, "eval/return_mean": -90.0, "time/wall_s": 2.0}])
    dac, dac_airl = progress_records(folder)
    arms = pipeline_spec.arms()
    assert {k: dac[k] for k in arms[0]} == arms[0] and {k: dac_airl[k] for k in arms[1]} == arms[1]
    assert dac["run_id"] == f"{pipeline_spec.run_id}/dac" and dac_airl["run_id"] == f"{pipeline_spec.run_id}/dac-airl"
    assert dac["complete"] is False and dac_airl["complete"] is False  # trained is not yet evaluated
    assert (dac["steps"], dac["target_steps"], dac["final_eval"]) == (2000, 2000, {"mean": -100.0, "std": 2.0})
    assert (dac_airl["steps"], dac_airl["target_steps"], dac_airl["wall_time_s"]) == (1024, 2000, 2.0)
    assert (dac_airl["expert_size"], dac_airl["augmented_size"], dac_airl["data_size"]) == (500, 10_000, 10_000)
    assert dac_airl["curve"]["step"] == [1024]


def test_publish_a_pipeline_never_replaces_finished_arms_with_progress(tmp_path, pipeline_spec):
    sweep, results = tmp_path / "sweep", tmp_path / "results"
    folder = sweep / "runs" / pipeline_spec.run_id
    arms = pipeline_spec.arms()
    _write_metrics(folder / "dac", [{"step": 2000, "eval/return_mean": -100.0}])
    _write_metrics(folder / "dac-airl", [{"step": 1024, "eval/return_mean": -90.0}])
    (folder / "dac-airl" / "policy.pt").write_bytes(b"not shipped: the run is not finished")
    assert publish(sweep, results) == {str(results / "augmentation-hardcore-quick.jsonl"): 2}
    recs = load_results("augmentation-hardcore", "quick", results)
    assert {r["run_id"]: r["complete"] for r in recs} == {arms[0]["run_id"]: False, arms[1]["run_id"]: False}
    assert not (results / "policies").exists()
    # the pipeline finishes: the sweep records its three arms, which replace the progress records
    for arm, (final, hard) in zip(arms, [(-100.0, -120.0), (-20.0, -60.0), (-40.0, -70.0)]):
        append_record(sweep / "records.jsonl", _arm_record(arm, final, hard))
        (sweep / "runs" / arm["run_id"]).mkdir(exist_ok=True)
        (sweep / "runs" / arm["run_id"] / "policy.pt").write_bytes(arm["algo"].encode())
    publish(sweep, results)
    recs = {r["run_id"]: r for r in load_results("augmentation-hardcore", "quick", results)}
    assert set(recs) == set(pipeline_spec.record_ids) and all(r["complete"] for r in recs.values())
    for arm in arms:
        shipped = recs[arm["run_id"]]["shipped"]["policy"]
        assert shipped == f"policies/{pipeline_spec.run_id}/{arm['algo']}.pt"
        assert (results / shipped).read_bytes() == arm["algo"].encode()
    # an older, unfinished copy of the same pipeline elsewhere does not replace them
    other = tmp_path / "other"
    _write_metrics(other / "runs" / pipeline_spec.run_id / "dac", [{"step": 1000, "eval/return_mean": -1.0}])
    publish(other, results)
    assert all(r["complete"] for r in load_results("augmentation-hardcore", "quick", results))


def test_final_table_keeps_each_augmentation_scale_apart():
    specs = grid("augmentation-hardcore", "paper")
    by_pair = {}
    for s in specs:
        by_pair.setdefault((s.expert_size, s.augmented_size), []).append(s)
    recs = []
    for i, (pair, pair_specs) in enumerate(sorted(by_pair.items())):
        for s in pair_specs[:2]:  # seeds 0 and 1
            recs += [_arm_record(arm, 10.0 * i + s.seed, -50.0 - i - s.seed) for arm in s.arms()]
    rows = final_table(recs)
    assert [row["arm"] for row in rows] == [f"{name} {label} ({learner})" for label in ("5k->100k", "30k->150k", "30k->300k")
                                            for name, learner in (("DAC", "td3"), ("DAC-AIRL", "ppo"),
                                                                  ("AIRL-only", "ppo"))]
    for row in rows:
        i = [(5_000, 100_000), (30_000, 150_000), (30_000, 300_000)].index(row["augmentation"])
        assert row["seeds"] == [0, 1] and row["complete"] == 2 and row["target_steps"] == 600_000
        assert row["normal_mean"] == pytest.approx(10.0 * i + 0.5)
        assert row["hardcore_mean"] == pytest.approx(-50.5 - i)
    assert augmentation_of(recs[0]) == (5_000, 100_000) and arm_of(recs[1]) == "DAC-AIRL 5k->100k (ppo)"
    # records of the other experiments have no n -> m: their names and grouping are unchanged
    (spec,) = [s for s in grid("domain-shift", "quick") if s.algo == "airl"]
    other = dict(_record(spec, spec.steps, 1.0), complete=True)
    assert augmentation_of(other) is None and arm_of(other) == "AIRL (ppo)"
    assert final_table([other])[0]["augmentation"] is None


def test_falls_of_an_old_bipedalwalker_record_come_from_its_final_rewards():
    from dacairl.lab.results import episode_outcomes

    old = {"final_rewards": [-100.0, 0.3, -100.0, -100.0], "lengths": [100, 1600, 80, 120]}
    out = episode_outcomes(old, "BipedalWalker-v3")
    assert out == {"fall_rate": 0.75, "mean_length": 475.0, "mean_distance": None, "course_share": None}
    assert episode_outcomes(old, "Hopper-v5")["fall_rate"] is None  # -100 means a fall only on BipedalWalker
    new = {**old, "fell": [False, False, True, False], "distances": [10.0, 30.0], "course_shares": [0.1, 0.3]}
    assert episode_outcomes(new, "BipedalWalker-v3") == {"fall_rate": 0.25, "mean_length": 475.0,
                                                         "mean_distance": 20.0, "course_share": 0.2}
    assert episode_outcomes(None, "BipedalWalker-v3")["fall_rate"] is None
