"""Tests of ``dacairl.experiments`` and ``python -m dacairl experiments|sweep``: the presets' grids and
run ids, the records file, and one real quick sweep of the sanity experiment on InvertedPendulum-v5
(two runs of seconds each, one spawned worker)."""

from __future__ import annotations

import io
import json
import re
import shutil
import warnings
from dataclasses import replace

import pytest
import torch

from cli_helpers import cli
from dacairl import experiments as ex
from dacairl.experiments import (EXPERIMENTS, SIZES, RunSpec, SweepError, append_record, get_experiment, grid,
                                 make_record, read_records, run_one, run_sweep, sweep)

IP = "InvertedPendulum-v5"
BIPEDAL = ("sample-efficiency", "domain-shift")
RUN_COUNTS = {"sanity": {"quick": 4, "lab": 4, "paper": 16},
              "sample-efficiency": {"quick": 2, "lab": 2, "paper": 8},
              "domain-shift": {"quick": 2, "lab": 2, "paper": 8},
              "alpha-sweep": {"quick": 5, "lab": 5, "paper": 20}}
RECORD_KEYS = {"run_id", "experiment", "size", "algo", "learner", "env_id", "seed", "expert_size", "spec",
               "algorithm", "commit", "versions", "machine", "steps", "wall_time_s", "final_eval",
               "final_hardcore_eval", "curve", "run_dir", "policy"}


def one_line_error(code, err, *needles):
    assert code == 2, err
    lines = err.strip().splitlines()
    assert "Traceback" not in err and lines[-1].startswith(("error: ", "python -m dacairl sweep: error:")), err
    for needle in needles:
        assert needle in lines[-1], (needle, err)


# ---- presets --------------------------------------------------------------------------------------


def test_experiments_and_run_counts():
    assert list(EXPERIMENTS) == ["sanity", "sample-efficiency", "domain-shift", "alpha-sweep"]
    for name, counts in RUN_COUNTS.items():
        assert EXPERIMENTS[name].run_counts() == counts
        assert {s: len(grid(name, s)) for s in SIZES} == counts
    assert EXPERIMENTS["sanity"].paper == "Fig. 2"
    assert {s.env_id for s in grid("sanity", "paper")} == {IP, "Hopper-v5"}
    assert {s.expert_size for s in grid("sanity", "paper")} == {50_000}


def test_run_ids_are_unique_stable_and_readable():
    ids = [s.run_id for name in EXPERIMENTS for size in SIZES for s in grid(name, size)]
    assert len(ids) == len(set(ids))
    for name in EXPERIMENTS:
        for size in SIZES:
            specs = grid(name, size)
            assert [s.run_id for s in specs] == [s.run_id for s in grid(name, size)]
            for s in specs:
                back = RunSpec.from_dict(json.loads(json.dumps(s.to_dict())))
                assert back == s and back.run_id == s.run_id
                assert re.fullmatch(r"[A-Za-z0-9_.-]+", s.run_id)
                assert s.run_id.startswith(f"{name}_{size}_{s.algo}-{s.learner}_{s.env_id}_")
                assert s.run_id.endswith(f"_s{s.seed}_{s.digest[:8]}")
    spec = grid("sanity", "quick")[0]
    assert replace(spec, steps=spec.steps + 1).run_id != spec.run_id
    assert replace(spec, overrides=spec.overrides[:-1]).run_id != spec.run_id


def test_paper_size_has_the_papers_budgets():
    for name in BIPEDAL:
        specs = grid(name, "paper")
        assert {s.steps for s in specs} == {600_000}
        assert {s.seed for s in specs} == {0, 1, 2, 3}
        assert {(s.algo, s.learner) for s in specs} == {("dac", "td3"), ("airl", "ppo")}
        assert {s.expert_size for s in specs} == {30_000}
        assert {s.eval_hardcore for s in specs} == {name == "domain-shift"}
        assert all(s.eval_every > 0 for s in specs)  # learning curves
    ref = EXPERIMENTS["domain-shift"].paper_reference
    assert ref["average"] == {"dac": -77.2, "airl": -56.6}
    assert set(ref["per_seed"]["dac"]) == {"42", "1126", "1140", "37"}
    assert EXPERIMENTS["sample-efficiency"].paper_reference is None


def test_quick_and_lab_are_small():
    for name in EXPERIMENTS:
        for s in grid(name, "quick"):
            assert s.steps <= 5_000 and s.seed == 0 and s.expert_size <= 5_000 and s.hidden == (32, 32)
        lab = grid(name, "lab")
        assert {s.seed for s in lab} <= {0, 1} and max(s.steps for s in lab) <= 100_000


def test_specs_build_the_train_commands_configs():
    from dacairl.cli import TRAIN_LEARNING_STARTS

    dac, airl = grid("domain-shift", "lab")
    cfg = dac.algorithm_config()
    assert (cfg.learner, cfg.td3.hidden, cfg.td3.learning_starts) == ("td3", (256, 256), TRAIN_LEARNING_STARTS)
    assert airl.algorithm_config().ppo.hidden == (64, 64)
    run = dac.run_config()
    assert (run.total_steps, run.eval_hardcore, run.threads) == (50_000, True, 1)
    quick = grid("sanity", "quick")[1].algorithm_config()
    assert quick.ppo.n_steps == 512 and quick.disc.reward_hidden == (32, 32)
    assert grid("domain-shift", "paper")[0].algorithm_config().td3.learning_starts == 10_000


def test_unknown_names_and_bad_specs():
    with pytest.raises(ValueError, match="unknown experiment 'nope'.*sanity, sample-efficiency, domain-shift"):
        get_experiment("nope")
    with pytest.raises(ValueError, match="unknown size 'huge'.*quick, lab, paper"):
        grid("sanity", "huge")
    spec = grid("sanity", "quick")[0]
    with pytest.raises(ValueError, match="no setting 'nope'"):
        replace(spec, overrides=(("disc.nope", 1),))
    with pytest.raises(ValueError, match="ppo learner"):
        replace(spec, overrides=(("ppo.n_steps", 64),))
    with pytest.raises(ValueError, match="hardcore"):
        replace(spec, eval_hardcore=True)
    with pytest.raises(ValueError, match="learner"):
        replace(spec, learner="ppo")
    with pytest.raises(ValueError, match="workers"):
        sweep("sanity", "quick", "unused", workers=0)
    with pytest.raises(ValueError, match="no environment BipedalWalker-v3"):
        sweep("sanity", "quick", "unused", only_env="BipedalWalker-v3")


def test_alpha_sweep_grid():
    from dacairl.mixed import MixedConfig

    alphas = [0.0, 0.25, 0.5, 0.75, 1.0]
    assert EXPERIMENTS["alpha-sweep"].paper == "Fig. 10" and EXPERIMENTS["alpha-sweep"].eval_hardcore
    for size in SIZES:
        specs = grid("alpha-sweep", size)
        assert {(s.algo, s.learner, s.env_id) for s in specs} == {("mixed", "sac", "BipedalWalker-v3")}
        assert all(s.eval_hardcore for s in specs)
        seeds = sorted({s.seed for s in specs})
        assert len(specs) == len(alphas) * len(seeds)
        for seed in seeds:  # seed-major: each seed runs every alpha, in order
            ours = [s for s in specs if s.seed == seed]
            assert [dict(s.overrides)["alpha"] for s in ours] == alphas
            for s, alpha in zip(ours, alphas):
                config = s.algorithm_config()
                assert isinstance(config, MixedConfig) and config.alpha == alpha
                assert f"_BipedalWalker-v3_a{alpha:g}_x" in s.run_id
    paper = grid("alpha-sweep", "paper")
    assert {s.steps for s in paper} == {600_000} and {s.seed for s in paper} == {0, 1, 2, 3}
    assert {s.expert_size for s in grid("alpha-sweep", "lab") + paper} == {30_000}
    quick = grid("alpha-sweep", "quick")[0].algorithm_config()
    assert quick.dac_disc.hidden == quick.airl_disc.reward_hidden == (32, 32) and quick.sac.batch_size == 64
    # run ids of the other experiments do not show an alpha; a mixed run without an override shows the default
    assert all("_a0" not in s.run_id for s in grid("domain-shift", "paper"))
    spec = grid("alpha-sweep", "quick")[2]
    default = replace(spec, overrides=tuple((k, v) for k, v in spec.overrides if k != "alpha"))
    assert "_a0.5_" in default.run_id and default.run_id != spec.run_id
    with pytest.raises(ValueError, match=r"alpha .*\[0, 1\]"):
        replace(spec, overrides=(("alpha", 1.5),))
    with pytest.raises(ValueError, match="learner"):
        replace(spec, learner="td3")


def test_alpha_sweep_spec_builds_a_mixed_trainer(tmp_path):
    from dacairl.data import collect_expert_dataset
    from dacairl.mixed import Mixed

    spec = replace(grid("alpha-sweep", "quick")[1], env_id=IP, eval_hardcore=False)
    trainer = spec.trainer(collect_expert_dataset(IP, 200, progress=False))
    assert isinstance(trainer, Mixed) and trainer.config.alpha == 0.25 and trainer.config.disc_batch_size == 64


# ---- records file ---------------------------------------------------------------------------------


def test_read_records_ignores_a_truncated_last_line(tmp_path):
    path = tmp_path / "records.jsonl"
    assert read_records(path) == []
    for i in range(2):
        append_record(path, {"run_id": f"r{i}", "x": float("nan")})
    with open(path, "ab") as f:
        f.write(b'{"run_id": "r2", "x": 1')  # a crash in the middle of an append
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert [r["run_id"] for r in read_records(path)] == ["r0", "r1"]
    assert read_records(path)[0]["x"] is None  # NaN is stored as null (strict JSON)
    append_record(path, {"run_id": "r3"})  # the next append starts on a line of its own
    with pytest.warns(UserWarning, match="line 3"):
        assert [r["run_id"] for r in read_records(path)] == ["r0", "r1", "r3"]


def test_record_of_a_hardcore_run(tmp_path):
    """make_record on a hand-made run folder with hardcore evaluations (no BipedalWalker training here)."""
    spec = grid("domain-shift", "quick")[0]
    run = tmp_path / "runs" / spec.run_id
    run.mkdir(parents=True)
    hc = {"env_id": "BipedalWalker-v3", "hardcore": True, "seeds": [42, 1126, 1140, 37],
          "returns": [-100.0, -90.0, -110.0, -100.0], "lengths": [50, 60, 40, 55], "mean": -100.0}
    final = {"env_id": "BipedalWalker-v3", "hardcore": False, "seeds": [10_000_000], "returns": [-20.0],
             "lengths": [1600], "mean": -20.0, "std": 0.0}
    final["hardcore"] = hc  # as offpolicy.evaluation_row does: the hardcore result replaces the flag
    (run / "result.json").write_text(json.dumps({"steps": 2000, "wall_time_s": 3.0, "final_eval": final,
                                                 "best_eval_mean": -20.0, "provenance": {"commit": "abc"}}))
    (run / "config.json").write_text(json.dumps({"algorithm": {"name": "dac"}, "run": {"total_steps": 2000}}))
    (run / "metrics.csv").write_text("step,charts/SPS,eval/return_mean,eval/hardcore_return_mean\n"
                                     "500,10,,\n1000,10,-50,-120\n1500,10,,\n2000,10,-20,-100\n")
    record = make_record(spec, run, tmp_path)
    assert record["final_eval"]["mean"] == -20.0 and record["final_eval"]["hardcore"] is False
    assert record["final_hardcore_eval"]["returns"] == hc["returns"]
    assert record["curve"] == {"step": [1000, 2000], "eval/return_mean": [-50.0, -20.0],
                               "eval/hardcore_return_mean": [-120.0, -100.0]}
    assert record["run_dir"] == f"runs/{spec.run_id}" and record["train_commit"] == "abc"


# ---- a real sweep ---------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    """``sweep("sanity", "quick")`` on InvertedPendulum only: DAC and AIRL, one worker (seconds each)."""
    torch.set_num_threads(1)
    out = tmp_path_factory.mktemp("sweep")
    log = io.StringIO()
    records = sweep("sanity", "quick", out, workers=1, only_env=IP, file=log)
    return out, records, log.getvalue()


def test_sweep_writes_records(swept):
    out, records, log = swept
    specs = [s for s in grid("sanity", "quick") if s.env_id == IP]
    assert [r["run_id"] for r in records] == [s.run_id for s in specs]
    on_disk = read_records(out / "records.jsonl")
    assert len(on_disk) == 2 and sorted(r["run_id"] for r in on_disk) == sorted(s.run_id for s in specs)
    assert len((out / "records.jsonl").read_text().splitlines()) == 2
    for spec in specs:
        assert spec.run_id in log  # one progress line per finished run
        r = next(r for r in on_disk if r["run_id"] == spec.run_id)
        assert RECORD_KEYS <= set(r)
        assert RunSpec.from_dict(r["spec"]) == spec
        assert (r["experiment"], r["size"], r["algo"], r["env_id"], r["seed"]) == ("sanity", "quick", spec.algo, IP, 0)
        assert r["algorithm"]["name"] == spec.algo and r["algorithm"]["learner"] == spec.learner
        assert r["steps"] >= spec.steps and r["wall_time_s"] > 0
        assert r["machine"]["torch_threads"] == 1 and "torch" in r["versions"] and r["commit"]
        assert {"mean", "std", "returns"} <= set(r["final_eval"]) and len(r["final_eval"]["returns"]) == 1
        assert r["final_hardcore_eval"] is None and r["final_eval"]["hardcore"] is False
        assert r["curve"]["step"][-1] == r["steps"] and len(r["curve"]["step"]) == 2
        assert len(r["curve"]["eval/return_mean"]) == 2
        assert (out / r["run_dir"] / "checkpoint.pt").exists() and (out / r["policy"]).exists()
        assert r["expert"]["dataset"] == "data/InvertedPendulum-v5-1k-seed0.npz"
    assert (out / "data" / "InvertedPendulum-v5-1k-seed0.npz").exists()


def test_rerun_skips_recorded_runs(swept):
    out, records, _ = swept
    before = (out / "records.jsonl").read_bytes()
    report = run_sweep("sanity", "quick", out, only_env=IP, progress=False)
    assert report.ran == [] and report.skipped == [r["run_id"] for r in records] and not report.failed
    assert (out / "records.jsonl").read_bytes() == before
    assert report.records == records


def test_finished_run_folder_is_recorded_without_training(swept, tmp_path):
    """A crash between the end of a run and its record: run_one rebuilds the record from the folder."""
    out, records, _ = swept
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    spec = RunSpec.from_dict(records[0]["spec"])
    policy = copy / records[0]["policy"]
    mtime = policy.stat().st_mtime_ns
    record = run_one(spec, copy)
    assert policy.stat().st_mtime_ns == mtime  # not trained again
    assert record["final_eval"] == records[0]["final_eval"] and record["curve"] == records[0]["curve"]


def test_second_sweep_on_the_same_folder_is_refused(swept):
    out, _, _ = swept
    with ex._SweepLock(out):
        with pytest.raises(SweepError, match="another sweep"):
            run_sweep("sanity", "quick", out, only_env=IP, progress=False)


def test_missing_shipped_expert_is_a_clear_error(tmp_path, monkeypatch):
    """With only the InvertedPendulum expert shipped, the full sanity grid stops before running anything."""
    import dacairl.expert as expert

    shipped = tmp_path / "experts"
    shipped.mkdir()
    for suffix in (".pt", ".json"):
        shutil.copy(expert.EXPERTS_DIR / f"{IP}{suffix}", shipped)
    monkeypatch.setattr(expert, "EXPERTS_DIR", shipped)
    out = tmp_path / "sweep"
    with pytest.raises(FileNotFoundError, match="Hopper-v5") as info:
        sweep("sanity", "quick", out, progress=False)
    assert "python -m dacairl expert train --env Hopper-v5" in str(info.value)
    assert IP not in str(info.value) and not out.exists()
    code, _, err = cli(["sweep", "sanity", "--size", "quick", "--out", out])
    one_line_error(code, err, "Hopper-v5", "expert train --env Hopper-v5")
    assert not out.exists()


# ---- CLI ------------------------------------------------------------------------------------------


def test_cli_experiments(tmp_path):
    code, out, _ = cli(["experiments", "--json"])
    assert code == 0
    listed = {e["name"]: e for e in json.loads(out.strip().splitlines()[-1])["experiments"]}
    assert set(listed) == set(RUN_COUNTS)
    for name, counts in RUN_COUNTS.items():
        assert listed[name]["runs"] == counts
    assert listed["domain-shift"]["paper"] == "Table 1, Fig. 7"
    assert listed["domain-shift"]["paper_reference"]["average"] == {"dac": -77.2, "airl": -56.6}
    code, out, _ = cli(["experiments"])
    assert code == 0 and "sanity (Fig. 2)" in out and "paper 16" in out and "-77.2" in out


@pytest.mark.parametrize("argv, needles", [
    (["sweep", "nope"], ["unknown experiment 'nope'", "sanity"]),
    (["sweep", "sanity", "--size", "huge"], ["unknown size 'huge'", "quick, lab, paper"]),
    (["sweep", "sanity", "--workers", "0"], ["--workers", "must be > 0"]),
    (["sweep", "sanity", "--env", "BipedalWalker-v3"], ["no environment BipedalWalker-v3"]),
])
def test_cli_sweep_errors(argv, needles, tmp_path):
    code, _, err = cli([*argv, "--out", tmp_path / "sweep"])
    one_line_error(code, err, *needles)
    assert not (tmp_path / "sweep").exists()


def test_cli_sweep_json_on_a_finished_sweep(swept):
    out, records, _ = swept
    code, stdout, err = cli(["sweep", "sanity", "--size", "quick", "--env", IP, "--out", out, "--json"])
    assert code == 0, err
    result = json.loads(stdout.strip())  # stdout holds only the JSON line; progress goes to stderr
    assert result == {"experiment": "sanity", "size": "quick", "runs": 2, "done": 0, "skipped": 2,
                      "records": str(out / "records.jsonl")}
    assert "2 already recorded" in err
    code, stdout, _ = cli(["sweep", "sanity", "--env", IP, "--algo", "dac", "--out", out])
    assert code == 0 and "1 runs, 1 already recorded" in stdout and "0 runs recorded, 1 skipped" in stdout
