"""Tests of ``dacairl.lab.experiments`` and ``python -m dacairl experiments|sweep``: the presets' grids and
run ids, the records file, one real quick sweep of the sanity experiment on InvertedPendulum-v5
(two runs of seconds each, one spawned worker), and one real sweep of a tiny augmentation-hardcore
pipeline (one DAC-AIRL pipeline on BipedalWalker-v3, about 15 s) with its per-arm records, publishing
and the README's Table 2 block."""

from __future__ import annotations

import io
import json
import re
import shutil
import subprocess
import sys
import time
import warnings
from dataclasses import replace

import pytest
import torch

from cli_helpers import cli
from dacairl.algorithms.registry import LEARNING_STARTS
from dacairl.lab import compat
from dacairl.lab import experiments as ex
from dacairl.lab import sweep as sweeps
from dacairl.lab.experiments import (EXPERIMENTS, PIPELINE_ARMS, SIZES, PipelineBudget, PipelineSpec, RunSpec,
                                     get_experiment, grid, spec_from_dict)
from dacairl.lab.records import append_record, make_record, read_records
from dacairl.lab.sweep import SweepError, run_one, run_sweep, sweep
from dacairl.lab.pipeline import PAPER_TABLE2, STAGE_OUTPUTS, STAGES, marker_path

IP = "InvertedPendulum-v5"
BIPEDAL = ("sample-efficiency", "domain-shift")
AUGMENTATION = ("augmentation-normal", "augmentation-hardcore")
RUN_COUNTS = {"sanity": {"quick": 4, "lab": 4, "paper": 16},
              "sample-efficiency": {"quick": 2, "lab": 2, "paper": 8},
              "domain-shift": {"quick": 2, "lab": 2, "paper": 8},
              "augmentation-normal": {"quick": 3, "lab": 3, "paper": 12},
              "augmentation-hardcore": {"quick": 3, "lab": 3, "paper": 12},
              "airl-tuning": {"quick": 4, "lab": 4, "paper": 16},
              "airl-horizon": {"quick": 2, "lab": 2, "paper": 8},
              "alpha-sweep": {"quick": 5, "lab": 10, "paper": 20},
              "reward-transfer": {"quick": 3, "lab": 3, "paper": 6}}
#: Run ids of the commit before the augmentation experiments: adding them must not change any other run's id.
OLD_RUN_IDS = {("domain-shift", "paper", 0): "domain-shift_paper_dac-td3_BipedalWalker-v3_x30k_t600k_s0_03df2506",
               ("sanity", "quick", 0): "sanity_quick_dac-td3_InvertedPendulum-v5_x1k_t2k_s0_1e20ac98",
               ("alpha-sweep", "quick", 1): "alpha-sweep_quick_mixed-sac_BipedalWalker-v3_a0.25_x2k_t2k_s0_84fcc049"}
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
    assert list(EXPERIMENTS) == ["sanity", "sample-efficiency", "domain-shift", "augmentation-normal",
                                 "augmentation-hardcore", "airl-tuning", "airl-horizon", "alpha-sweep",
                                 "reward-transfer"]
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
                back = spec_from_dict(json.loads(json.dumps(s.to_dict())))
                assert back == s and back.run_id == s.run_id and type(back) is type(s)
                assert re.fullmatch(r"[A-Za-z0-9_.-]+", s.run_id)
                assert s.run_id.startswith(f"{name}_{size}_{s.algo}-{s.learner}_{s.env_id}_")
                assert s.run_id.endswith(f"_s{s.seed}_{s.digest[:8]}")
    spec = grid("sanity", "quick")[0]
    assert replace(spec, steps=spec.steps + 1).run_id != spec.run_id
    assert replace(spec, overrides=spec.overrides[:-1]).run_id != spec.run_id


def test_other_experiments_keep_their_run_ids():
    """Only the pins (``compat.PINS``) changed these ids: without the pin each is its old run, which ran (and
    rebuilds) with the actor's action in s_a; with it, the grid's runs take the zero action there."""
    for (name, size, i), run_id in OLD_RUN_IDS.items():
        spec = grid(name, size)[i]
        assert dict(spec.overrides)["absorbing_action"] == "zero" and spec.run_id != run_id
        assert spec.algorithm_config().absorbing_action == "zero"
        kept = EXPERIMENTS[name].set_keys(size, spec.env_id, spec.algo)
        old = replace(spec, overrides=compat.unpinned(spec.algo, spec.learner, spec.overrides, kept)[-1])
        assert old.run_id == run_id and old.algorithm_config().absorbing_action == "policy"


def test_only_off_policy_runs_pin_the_absorbing_action():
    """PPO's critic never bootstraps through s_a: AIRL-PPO runs keep their ids (and records)."""
    for name in EXPERIMENTS:
        for size in SIZES:
            for spec in grid(name, size):
                if isinstance(spec, PipelineSpec):
                    assert spec.config.absorbing_action == "zero"
                    continue
                pinned = "absorbing_action" in dict(spec.overrides)
                assert pinned == (spec.learner != "ppo"), spec.run_id
    ppo = next(s for s in grid("domain-shift", "paper") if s.learner == "ppo")
    old = replace(ppo, overrides=compat.unpinned("airl", "ppo", ppo.overrides)[-1])  # its entropy weight only
    assert old.run_id == "domain-shift_paper_airl-ppo_BipedalWalker-v3_x30k_t600k_s0_319eca68"


def test_airl_ppo_pins_its_entropy_weight_and_old_runs_keep_theirs():
    """New AIRL-PPO grid runs name entropy_weight=0.1 (where their experiment does not set it itself); a spec
    without it is a run of before, which ran 1.0."""
    for name, experiment in EXPERIMENTS.items():
        for size in SIZES:
            for spec in grid(name, size):
                if not isinstance(spec, RunSpec):
                    continue
                weights = [v for k, v in spec.overrides if k == "entropy_weight"]
                if (spec.algo, spec.learner) != ("airl", "ppo"):
                    assert weights == [], spec.run_id
                elif "entropy_weight" not in experiment.set_keys(size, spec.env_id, spec.algo):
                    assert weights == [0.1], spec.run_id
                else:  # airl-tuning's variants: their own value or none, never a second one
                    assert len(weights) <= 1, spec.run_id
    ppo = next(s for s in grid("domain-shift", "paper") if s.algo == "airl")
    assert ppo.algorithm_config().entropy_weight == 0.1
    kept = EXPERIMENTS["domain-shift"].set_keys("paper", ppo.env_id, "airl")
    (old,) = compat.unpinned("airl", "ppo", ppo.overrides, kept)
    assert old == () and replace(ppo, overrides=old).algorithm_config().entropy_weight == 1.0
    assert compat.pin("airl", "ppo", ()) == (("entropy_weight", 0.1),)
    assert compat.pin("airl", "ppo", (("entropy_weight", 1.0),)) == (("entropy_weight", 1.0),)  # no second value
    assert compat.pin("airl", "ppo", (), kept={"entropy_weight"}) == ()
    assert "entropy_weight" not in dict(compat.pin("airl", "sac", ()))  # SAC's reward is f: nothing to pin


def test_before_runs_a_grid_run_as_it_ran_before_a_default_changed():
    """``select_runs(..., before=KEY)``: the run of the rules before that pin (and every later one), which
    ``spec_for`` knows and which computes with the old values; a run the pin does not apply to is refused."""
    from dacairl.lab.results import spec_for

    airl = sweeps.select_runs("sanity", "paper", "Hopper-v5", lambda s: s.algo == "airl", before="entropy_weight")
    assert [s.seed for s in airl] == [0, 1, 2, 3]
    for spec in airl:
        assert "entropy_weight" not in dict(spec.overrides) and spec.algorithm_config().entropy_weight == 1.0
        assert spec_for(spec.run_id) == spec
    assert airl[0].run_id == "sanity_paper_airl-ppo_Hopper-v5_x50k_t600k_s0_5783a872"  # published, ran 1.0
    # an era-2 pin: it and the later ones go back, the era-1 zero action stays; its pipeline field names it too
    for key in ("disc.bce_weight", "dac_bce_weight"):
        (dac,) = sweeps.select_runs("domain-shift", "paper", None, lambda s: s.algo == "dac" and s.seed == 0,
                                    before=key)
        config = dac.algorithm_config()
        assert (config.disc.bce_weight, config.absorbing_in_actor_loss, config.absorbing_action) == (0.5, True, "zero")
        assert dac.overrides == (("absorbing_action", "zero"),) and spec_for(dac.run_id) == dac
    with pytest.raises(ValueError, match="not a changed default of dac .td3."):
        sweeps.select_runs("sanity", "paper", "Hopper-v5", before="entropy_weight")  # DAC has no entropy weight
    with pytest.raises(ValueError, match="theirs: none"):  # airl-tuning sets the weight itself: no pin to undo
        sweeps.select_runs("airl-tuning", "paper", select=lambda s: s.seed == 0, before="entropy_weight")
    with pytest.raises(ValueError, match="only training runs"):
        sweeps.select_runs("augmentation-normal", "paper", before="absorbing_action")


def test_airl_tuning_keeps_its_published_run_ids_and_its_variants_entropy_weights():
    """airl-tuning sets the entropy weight in some variants: no run of it gets the pin, every published record is
    a run of its grid, and the variants that leave the weight out run 1.0, the value they were compared at."""
    specs = grid("airl-tuning", "paper")
    from dacairl.lab.results import RESULTS_DIR

    published = read_records(RESULTS_DIR / "airl-tuning-paper.jsonl")
    assert published and {r["run_id"] for r in published} <= {s.run_id for s in specs}
    for r in published:
        assert spec_from_dict(r["spec"]) in specs
    for spec in specs:
        given = [v for k, v in spec.overrides if k == "entropy_weight"]
        assert given in ([], [0.1]), spec.run_id  # the variant's own value, never a second one
        assert spec.algorithm_config().entropy_weight == (given[0] if given else 1.0)


def test_airl_tunings_entropy_weight_runs_train_as_domain_shifts_airl_runs_do_now():
    """Its entropy_weight=0.1 runs are domain-shift's AIRL runs of today's default but for the experiment's name:
    the same run and algorithm configs (budget, data, evaluation, settings); another setting's are not."""
    domain = {s.seed: s for s in grid("domain-shift", "paper") if s.algo == "airl"}
    for spec in grid("airl-tuning", "paper"):
        twin = domain[spec.seed]
        same = spec.run_config() == twin.run_config() and spec.algorithm_config() == twin.algorithm_config()
        assert same == (spec.overrides == (("entropy_weight", 0.1),)), spec.overrides
        assert same == (replace(spec, experiment="domain-shift") == twin)
        assert (spec.expert_size, spec.data_seed) == (twin.expert_size, twin.data_seed)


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
            if isinstance(s, PipelineSpec):
                c = s.config
                assert max(c.dac_steps, c.airl_steps) <= 5_000 and c.augmented_size <= 10_000
                assert c.dac_hidden == c.airl_hidden == c.dac_disc_hidden == c.airl_disc_hidden == (32, 32)
            else:
                assert s.steps <= 5_000 and s.hidden == (32, 32)
            assert s.seed == 0 and s.expert_size <= 5_000
        lab = grid(name, "lab")
        # the slow learners (DAC, SAC-based) at most 100k steps; AIRL's PPO (~1,000 steps/s) the paper's 600k
        steps = [s.config.dac_steps if isinstance(s, PipelineSpec) else s.steps for s in lab]
        ppo = [s.config.airl_steps for s in lab if isinstance(s, PipelineSpec)]
        assert {s.seed for s in lab} <= {0, 1} and max(steps) <= 100_000 and max(ppo, default=0) <= 600_000


def test_specs_build_the_train_commands_configs():

    dac, airl = grid("domain-shift", "lab")
    cfg = dac.algorithm_config()
    assert (cfg.learner, cfg.td3.hidden, cfg.td3.learning_starts) == ("td3", (256, 256), LEARNING_STARTS)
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
    from dacairl.algorithms.mixed import MixedConfig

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
    from dacairl.algorithms.mixed import Mixed

    spec = replace(grid("alpha-sweep", "quick")[1], env_id=IP, eval_hardcore=False)
    trainer = spec.trainer(collect_expert_dataset(IP, 200, progress=False))
    assert isinstance(trainer, Mixed) and trainer.config.alpha == 0.25 and trainer.config.disc_batch_size == 64


def test_augmentation_grids():
    pairs = {"augmentation-normal": [(5_000, 25_000), (30_000, 300_000), (200_000, 1_000_000)],
             "augmentation-hardcore": list(PAPER_TABLE2)}
    assert pairs["augmentation-hardcore"] == [(5_000, 100_000), (30_000, 150_000), (30_000, 300_000)]
    for name in AUGMENTATION:
        assert EXPERIMENTS[name].paper == {"augmentation-normal": "Fig. 8",
                                           "augmentation-hardcore": "Table 2, Fig. 9"}[name]
        for size in SIZES:
            specs = grid(name, size)
            assert all(isinstance(s, PipelineSpec) and s.algo == "dac-airl" and s.learner == "ppo" for s in specs)
            assert all(s.config.dac_learner == "td3" and s.env_id == "BipedalWalker-v3" for s in specs)
            assert all(s.config.eval_every > 0 and s.config.threads == 1 for s in specs)  # curves, progress
            seeds = sorted({s.seed for s in specs})
            ours = [(s.expert_size, s.augmented_size) for s in specs if s.seed == seeds[0]]
            assert len(ours) == 3 and len(specs) == 3 * len(seeds)
            if size == "quick":  # stand-ins at the paper's ratios m / n
                assert [m / n for n, m in ours] == [m / n for n, m in pairs[name]]
            else:
                assert ours == pairs[name]
        paper = grid(name, "paper")
        assert {(s.config.dac_steps, s.config.airl_steps) for s in paper} == {(600_000, 600_000)}
        # lab: the paper's AIRL budget, DAC at 100k (at the expert's return by then)
        assert {(s.config.dac_steps, s.config.airl_steps) for s in grid(name, "lab")} == {(100_000, 600_000)}
        assert {s.seed for s in paper} == {0, 1, 2, 3} and {s.config.learning_starts for s in paper} == {10_000}
        assert {s.config.eval_episodes for s in paper} == {10}
    # the run id shows n, m, the AIRL steps and the seed; every setting is in its hash
    spec = grid("augmentation-hardcore", "paper")[0]
    assert re.fullmatch(r"augmentation-hardcore_paper_dac-airl-ppo_BipedalWalker-v3_x5k_m100k_t600k_s0_[0-9a-f]{8}",
                        spec.run_id)
    assert spec.record_ids == tuple(f"{spec.run_id}/{a}" for a in ("dac", "dac-airl", "airl-only")) == tuple(
        f"{spec.run_id}/{a}" for a in PIPELINE_ARMS)
    changed = PipelineSpec(spec.experiment, spec.size, replace(spec.config, dac_steps=500_000))
    assert changed.run_id != spec.run_id and changed.run_id.endswith(f"_s0_{changed.digest[:8]}")
    assert PipelineSpec("augmentation-normal", "paper", spec.config).run_id != spec.run_id
    assert spec_from_dict(spec.to_dict()) == spec and isinstance(spec_from_dict(spec.to_dict()), PipelineSpec)
    with pytest.raises(ValueError, match="not PipelineSpec fields"):
        PipelineSpec.from_dict({**spec.to_dict(), "seed": 1})
    with pytest.raises(ValueError, match="unknown size"):
        PipelineSpec(spec.experiment, "huge", spec.config)
    arms = spec.arms()
    assert [a["run_id"] for a in arms] == list(spec.record_ids)
    assert [(a["algo"], a["learner"], a["data_size"], a["target_steps"]) for a in arms] == [
        ("dac", "td3", 5_000, 600_000), ("dac-airl", "ppo", 100_000, 600_000), ("airl-only", "ppo", 5_000, 600_000)]
    assert {(a["expert_size"], a["augmented_size"], a["pipeline_run_id"]) for a in arms} == {(5_000, 100_000, spec.run_id)}


def test_table2_reference_is_the_papers():
    ref = EXPERIMENTS["augmentation-hardcore"].paper_reference
    assert ref["source"] == "Table 2" and ref["augmentations"] == ["5k->100k", "30k->150k", "30k->300k"]
    assert ref["per_augmentation"]["dac-airl"] == {"5k->100k": -59.84, "30k->150k": -52.74, "30k->300k": -45.14}
    assert ref["per_augmentation"]["airl-only"] == {"5k->100k": -62.07, "30k->150k": -60.58, "30k->300k": -57.26}
    assert ref["average"] == {"dac-airl": -52.5, "airl-only": -60.0}
    assert EXPERIMENTS["augmentation-normal"].paper_reference is None  # Fig. 8: curves only


def test_a_pipeline_budget_runs_only_dac_airl():
    exp = replace(EXPERIMENTS["augmentation-hardcore"], algos=(("dac", "td3"),))
    with pytest.raises(ValueError, match="PipelineBudget runs 'dac-airl', not 'dac'"):
        exp.grid("quick")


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
    # the commit that trained it is config.json's (written at the start), not the one checked out at the end
    config = {"algorithm": {"name": "dac"}, "run": {"total_steps": 2000}, "provenance": {"commit": "start"}}
    (run / "config.json").write_text(json.dumps(config))
    assert make_record(spec, run, tmp_path)["train_commit"] == "start"
    config["resumed"] = [{"at_step": 1000, "provenance": {"commit": c}} for c in ("start", "later", "later")]
    (run / "config.json").write_text(json.dumps(config))
    assert make_record(spec, run, tmp_path)["train_commit"] == "start (resumed under later)"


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
    (record,) = run_one(spec, copy)
    assert policy.stat().st_mtime_ns == mtime  # not trained again
    assert record["final_eval"] == records[0]["final_eval"] and record["curve"] == records[0]["curve"]


def test_second_sweep_on_the_same_folder_is_refused(swept):
    out, _, _ = swept
    with sweeps._sweep_lock(out):
        with pytest.raises(SweepError, match="another sweep"):
            run_sweep("sanity", "quick", out, only_env=IP, progress=False)


def test_a_run_being_trained_by_another_process_is_refused_and_left_alone(swept, tmp_path):
    """A second writer of one run folder (a sweep rerun while a killed sweep's worker still trains) is refused,
    and writes nothing there: no error.txt in a folder that is not its own."""
    out, records, _ = swept
    spec = RunSpec.from_dict(records[0]["spec"])
    fresh = tmp_path / "fresh"
    with sweeps._Lock(fresh / ".locks" / f"{spec.run_id}.lock", "held by the test"):  # the other process
        with pytest.raises(SweepError, match=f"another process is training {re.escape(spec.run_id)} in "):
            run_one(spec, fresh)
    assert not (fresh / "runs").exists()
    (record,) = run_one(spec, out)  # unlocked: the finished run is read back, not trained again
    assert record["final_eval"] == records[0]["final_eval"]


_ORPHAN = """
import os, signal, sys, time
from dacairl.lab.sweep import _init_pool_worker
signal.signal(signal.SIGINT, signal.SIG_IGN)  # as `nohup python -m dacairl sweep ... &` starts it
if os.fork():                        # the sweep: dies without a word once its worker runs
    time.sleep(1.0)
    os._exit(0)
_init_pool_worker()
try:
    time.sleep(30)                   # the worker's run
except KeyboardInterrupt:
    open(sys.argv[1], "w").write("interrupted")
"""


def test_a_pool_worker_stops_when_its_sweep_dies(tmp_path):
    """A pool worker's watcher sees its parent go (a killed sweep) and interrupts the worker's main thread, also
    when the sweep was started in the background with SIGINT ignored."""
    flag = tmp_path / "stopped"
    subprocess.run([sys.executable, "-c", _ORPHAN, str(flag)], check=True, timeout=60)
    deadline = time.monotonic() + 20
    while not flag.exists() and time.monotonic() < deadline:
        time.sleep(0.1)
    assert flag.exists() and flag.read_text() == "interrupted"


def test_a_sweep_on_ray_trains_the_same_runs_as_the_pool(swept, tmp_path, capfd):
    """backend='ray' (a local Ray of 2 CPUs, started and stopped by the sweep): the same records, to the bit; on
    the command line's stdout the driver prints each evaluation its tasks send, before the run's own line."""
    out, records, _ = swept
    on_ray = sweep("sanity", "quick", tmp_path / "ray", workers=2, only_env=IP, file=sys.__stdout__, backend="ray")
    log = capfd.readouterr().out
    assert "Ray (a local cluster of 2 CPU(s))" in log
    printed = log.splitlines()
    for record in records:
        evaluations = [i for i, line in enumerate(printed) if line.startswith(f"{record['run_id']} at ")]
        finished = next(i for i, line in enumerate(printed) if f"] {record['run_id']}: " in line)
        assert len(evaluations) == len(record["curve"]["step"]) and evaluations[-1] < finished, log
        assert printed[evaluations[-1]].startswith(f"{record['run_id']} at {record['steps']:,}/")  # PPO: whole rollouts
    assert [r["run_id"] for r in on_ray] == [r["run_id"] for r in records]
    for pool_record, ray_record in zip(records, on_ray):
        assert ray_record["final_eval"] == pool_record["final_eval"]
        untimed = [{k: v for k, v in r["curve"].items() if not k.startswith("time/")} for r in (pool_record, ray_record)]
        assert untimed[0] == untimed[1] and len(untimed[0]["step"]) == 2
        assert ray_record["machine"]["torch_threads"] == 1
    assert len(read_records(tmp_path / "ray" / "records.jsonl")) == 2
    import ray

    assert not ray.is_initialized()  # the sweep's own Ray is shut down


def test_a_failed_ray_task_reports_its_own_error_and_the_rest_are_recorded(swept, tmp_path):
    import ray

    out, records, _ = swept
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    dac_id = next(r["run_id"] for r in records if r["algo"] == "dac")
    (copy / "records.jsonl").write_text("")  # nothing recorded: both runs are to do; AIRL's folder finished
    (copy / "runs" / dac_id / "result.json").unlink()  # DAC's is not, and resumes from a corrupt checkpoint
    (copy / "runs" / dac_id / "checkpoint.pt").write_bytes(b"not a checkpoint")
    ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)  # a Ray already running is used as is
    try:
        with pytest.raises(SweepError, match=rf"1 of 2 runs failed.*{dac_id}: ValueError: .*not a readable"):
            run_sweep("sanity", "quick", copy, only_env=IP, progress=False, backend="ray")
        assert ray.is_initialized()
    finally:
        ray.shutdown()
    (kept,) = read_records(copy / "records.jsonl")  # the other run is recorded (from its finished folder)
    assert kept["algo"] == "airl"


def test_ray_backend_errors(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "ray", None)  # as if Ray were not installed
    with pytest.raises(SweepError, match=r"backend 'ray' needs Ray.*pip install 'ray==2.61.0'"):
        run_sweep("sanity", "quick", tmp_path / "s", only_env=IP, progress=False, backend="ray")
    with pytest.raises(ValueError, match="backend must be one of local, ray, got 'slurm'"):
        run_sweep("sanity", "quick", tmp_path / "s", only_env=IP, progress=False, backend="slurm")
    code, _, err = cli(["sweep", "sanity", "--ray-address", "auto", "--out", tmp_path / "t"])
    one_line_error(code, err, "--ray-address needs --backend ray")
    code, _, err = cli(["sweep", "sanity", "--backend", "slurm", "--out", tmp_path / "t"])
    one_line_error(code, err, "--backend", "invalid choice: 'slurm'")
    assert not (tmp_path / "t").exists()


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
    assert listed["augmentation-hardcore"]["budgets"]["paper"]["BipedalWalker-v3"]["augmentations"] == [
        "5k->100k", "30k->150k", "30k->300k"]
    code, out, _ = cli(["experiments"])
    assert code == 0 and "sanity (Fig. 2)" in out and "paper 16" in out and "-77.2" in out
    assert "augmentation-normal (Fig. 8)" in out and "augmentation-hardcore (Table 2, Fig. 9)" in out
    assert "paper (Table 2): DAC-AIRL -52.5, AIRL-only -60.0" in out


@pytest.mark.parametrize("argv, needles", [
    (["sweep", "nope"], ["unknown experiment 'nope'", "sanity"]),
    (["sweep", "sanity", "--size", "huge"], ["unknown size 'huge'", "quick, lab, paper"]),
    (["sweep", "sanity", "--workers", "0"], ["--workers", "must be > 0"]),
    (["sweep", "sanity", "--env", "BipedalWalker-v3"], ["no environment BipedalWalker-v3"]),
    (["sweep", "alpha-sweep", "--alpha", "1.5"], ["--alpha", "must be in [0, 1], got 1.5"]),
    (["sweep", "alpha-sweep", "--alpha", "nan"], ["--alpha", "must be in [0, 1], got nan"]),
    (["sweep", "augmentation-hardcore", "--augmentation", "30k"], ["--augmentation", "N->M such as 30k->300k"]),
    (["sweep", "augmentation-hardcore", "--augmentation", "5x->1M"], ["--augmentation", "'5x->1M'"]),
])
def test_cli_sweep_errors(argv, needles, tmp_path):
    code, _, err = cli([*argv, "--out", tmp_path / "sweep"])
    one_line_error(code, err, *needles)
    assert not (tmp_path / "sweep").exists()


def test_cli_sweep_alpha_selects_the_mixed_runs_of_those_alphas(monkeypatch, tmp_path):
    chosen = {}

    def fake_run_sweep(name, size, out, workers, progress, only_env, select, file, reuse_from, **backend):
        chosen["alphas"] = [s.algorithm_config().alpha for s in grid(name, size) if select(s)]
        return sweeps.SweepReport([], [], [], {}, str(out))

    monkeypatch.setattr("dacairl.ui.cli.run_sweep", fake_run_sweep)
    code, _, err = cli(["sweep", "alpha-sweep", "--alpha", "0.25", "--alpha", "1", "--out", tmp_path / "s"])
    assert code == 0, err
    assert chosen["alphas"] == [0.25, 1.0]


def test_cli_sweep_augmentation_selects_those_pipelines(monkeypatch, tmp_path):
    chosen = {}

    def fake_run_sweep(name, size, out, workers, progress, only_env, select, file, reuse_from, **backend):
        chosen["pairs"] = [(s.expert_size, s.augmented_size) for s in grid(name, size) if select(s)]
        return sweeps.SweepReport([], [], [], {}, str(out))

    monkeypatch.setattr("dacairl.ui.cli.run_sweep", fake_run_sweep)
    code, _, err = cli(["sweep", "augmentation-normal", "--size", "lab", "--augmentation", "200k->1M",
                        "--augmentation", "5000->25k", "--out", tmp_path / "s"])
    assert code == 0, err
    assert chosen["pairs"] == [(5_000, 25_000), (200_000, 1_000_000)]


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


# ---- a real sweep of a tiny augmentation-hardcore pipeline --------------------------------------------

BW = "BipedalWalker-v3"
#: One DAC-AIRL pipeline of about 15 s: 300 expert transitions augmented to 1,500, 800 steps of DAC and of
#: each AIRL run, evaluated at 400 and 800 steps.
TINY_PIPELINE = PipelineBudget(augmentations=((300, 1_500),), steps=800, seeds=(0,), eval_every=400, eval_episodes=1,
                               settings={**ex._QUICK_PIPELINE, "learning_starts": 200, "ppo_n_steps": 256,
                                         "checkpoint_every": 400})


def tiny_experiment():
    """augmentation-hardcore with the tiny pipeline as its quick grid."""
    real = EXPERIMENTS["augmentation-hardcore"]
    return replace(real, budgets={**real.budgets, "quick": {BW: TINY_PIPELINE}})


@pytest.fixture
def tiny(monkeypatch):
    """The tiny augmentation-hardcore grid in EXPERIMENTS for one test (the CLI, spec_for and publish read it)."""
    monkeypatch.setitem(EXPERIMENTS, "augmentation-hardcore", tiny_experiment())
    (spec,) = grid("augmentation-hardcore", "quick")
    return spec


@pytest.fixture(scope="module")
def aug_swept(tmp_path_factory):
    """``sweep("augmentation-hardcore", "quick")`` of the tiny grid: one pipeline, one spawned worker."""
    torch.set_num_threads(1)
    out = tmp_path_factory.mktemp("aug-sweep")
    log = io.StringIO()
    with pytest.MonkeyPatch.context() as mp:
        mp.setitem(EXPERIMENTS, "augmentation-hardcore", tiny_experiment())
        (spec,) = grid("augmentation-hardcore", "quick")
        records = sweep("augmentation-hardcore", "quick", out, workers=1, file=log)
    return out, spec, records, log.getvalue()


def test_pipeline_sweep_writes_one_record_per_arm(aug_swept):
    out, spec, records, log = aug_swept
    assert [r["run_id"] for r in records] == list(spec.record_ids)
    assert sorted(r["run_id"] for r in read_records(out / "records.jsonl")) == sorted(spec.record_ids)
    assert spec.run_id in log and "DAC-AIRL" in log  # one progress line for the pipeline, naming each arm
    folder = out / "runs" / spec.run_id
    assert (folder / "results.json").exists() and not (folder / "error.txt").exists()
    assert not (out / "data").exists()  # the pipeline collected its expert data itself: folder/expert.npz
    for r, arm in zip(records, spec.arms()):
        assert RECORD_KEYS <= set(r) and {k: r[k] for k in arm} == arm
        assert (r["experiment"], r["size"], r["env_id"], r["seed"], r["expert_size"], r["augmented_size"]) == (
            "augmentation-hardcore", "quick", BW, 0, 300, 1_500)
        assert r["complete"] is True and r["pipeline_run_id"] == spec.run_id
        assert spec_from_dict(r["spec"]) == spec
        assert r["algorithm"]["name"] == ("dac" if r["algo"] == "dac" else "airl")
        assert r["algorithm"]["learner"] == r["learner"] == ("td3" if r["algo"] == "dac" else "ppo")
        assert r["expert"]["dataset"] == f"runs/{spec.run_id}/{r['data']}"
        assert r["expert"]["size"] == r["data_size"] == (1_500 if r["algo"] == "dac-airl" else 300)
        assert r["steps"] >= r["target_steps"] == 800 and r["wall_time_s"] > 0
        assert r["run_dir"] == f"runs/{r['run_id']}" and (out / r["policy"]).exists()
        assert (r["reward_g"] is None) == (r["algo"] == "dac")
        assert set(r["stage_wall_time_s"]) == set(STAGES[:-1])
        assert r["machine"]["torch_threads"] == 1 and r["commit"] and "torch" in r["versions"]
        # final evaluations: the pipeline's evaluation.json, per episode, on both terrains
        assert r["final_eval"]["hardcore"] is False and len(r["final_eval"]["returns"]) == 1
        assert {"mean", "std", "returns", "seeds", "lengths"} <= set(r["final_eval"])
        assert r["final_hardcore_eval"]["hardcore"] is True
        assert r["final_hardcore_eval"]["seeds"] == [42, 1126, 1140, 37]
        assert len(r["final_hardcore_eval"]["returns"]) == 4
        assert len(r["curve"]["step"]) == 2 and r["curve"]["step"][-1] == r["steps"]
        assert len(r["curve"]["eval/hardcore_return_mean"]) == 2
    evaluation = json.loads((folder / "evaluation.json").read_text())["arms"]
    assert [a["normal"]["returns"] for a in evaluation[1:]] == [r["final_eval"]["returns"] for r in records]


def test_pipeline_sweep_rerun_skips_and_completes_a_partial_record_set(aug_swept, tiny, tmp_path):
    out, spec, records, _ = aug_swept
    before = (out / "records.jsonl").read_bytes()
    report = run_sweep("augmentation-hardcore", "quick", out, progress=False)
    assert report.ran == [] and report.skipped == [spec.run_id] and report.records == records
    assert (out / "records.jsonl").read_bytes() == before
    # a crash after the first arm's record was appended: the rerun appends only the two missing ones
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    (copy / "records.jsonl").write_bytes(before.splitlines(keepends=True)[0])
    report = run_sweep("augmentation-hardcore", "quick", copy, progress=False)
    assert report.ran == [spec.run_id] and report.skipped == []
    lines = (copy / "records.jsonl").read_text().splitlines()
    assert len(lines) == 3 and sorted(json.loads(x)["run_id"] for x in lines) == sorted(spec.record_ids)
    assert [r["final_eval"] for r in report.records] == [r["final_eval"] for r in records]


def test_interrupted_pipeline_resumes_at_its_first_unfinished_stage(aug_swept, tmp_path):
    """Killed during the evaluation: run_one continues there (no training again) and gives the same records."""
    out, spec, records, _ = aug_swept
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    folder = copy / "runs" / spec.run_id
    for stage in ("evaluate", "report"):
        marker_path(folder, stage).unlink()
        for rel in STAGE_OUTPUTS[stage]:
            (folder / rel).unlink(missing_ok=True)  # comparison.png: only with a figure writer
    policy = folder / "dac-airl" / "policy.pt"
    mtime = policy.stat().st_mtime_ns
    again = run_one(spec, copy)
    assert policy.stat().st_mtime_ns == mtime
    assert [r["run_id"] for r in again] == list(spec.record_ids)
    assert [(r["final_eval"], r["final_hardcore_eval"], r["curve"]) for r in again] == [
        (r["final_eval"], r["final_hardcore_eval"], r["curve"]) for r in records]


def test_a_pipeline_of_the_same_n_copies_the_sweeps_dac_and_airl_only_runs(aug_swept, tmp_path):
    """30k->150k beside 30k->300k: the second pipeline of a sweep copies the expert set, the DAC run and the
    AIRL-only run of the first (the same inputs), and trains only AIRL on its own augmented set."""
    out, spec, records, _ = aug_swept
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    smaller = PipelineSpec(spec.experiment, spec.size, replace(spec.config, augmented_size=900))
    again = run_one(smaller, copy)
    results = json.loads((copy / "runs" / smaller.run_id / "results.json").read_text())
    assert results["copied_stages"] == {"expert": spec.run_id, "dac": spec.run_id, "airl-only": spec.run_id}
    by_algo = {r["algo"]: r for r in again}
    old = {r["algo"]: r for r in records}
    for algo in ("dac", "airl-only"):
        assert by_algo[algo]["final_eval"] == old[algo]["final_eval"] and by_algo[algo]["curve"] == old[algo]["curve"]
    assert by_algo["dac-airl"]["data_size"] == 900


def test_a_sweep_reuses_a_matching_run_of_another_sweep(aug_swept, tiny, tmp_path):
    """`sweep --reuse-from OTHER`: a DAC run in OTHER/runs/ with the DAC stage's record is copied, not trained."""
    out, spec, records, _ = aug_swept
    other = tmp_path / "other-sweep"
    shutil.copytree(out / "runs" / spec.run_id / "dac", other / "runs" / "some-dac-run")
    code, _, err = cli(["sweep", "augmentation-hardcore", "--size", "quick", "--out", tmp_path / "new",
                        "--reuse-from", other, "--no-progress"])
    assert code == 0, err
    results = json.loads((tmp_path / "new" / "runs" / spec.run_id / "results.json").read_text())
    assert results["copied_stages"] == {"dac": "some-dac-run"}
    again = {r["algo"]: r for r in read_records(tmp_path / "new" / "records.jsonl")}
    assert again["dac"]["final_eval"] == records[0]["final_eval"]
    code, _, err = cli(["sweep", "augmentation-hardcore", "--out", tmp_path / "x", "--reuse-from", tmp_path / "nope"])
    one_line_error(code, err, "--reuse-from", "neither a sweep folder (no runs/) nor a results folder")


def test_a_sweep_on_a_wiped_machine_reuses_the_published_runs(aug_swept, tiny, tmp_path):
    """`sweep --reuse-from assets/results`: with only the published results left (no run folders), a pipeline
    takes each training stage from the published run with its record (the shipped policy, reward g and DAC's
    discriminator) and computes the same augmented set, evaluations and table again."""
    from dacairl.lab.results import publish

    out, spec, records, _ = aug_swept
    results = tmp_path / "results"
    publish(out, results)
    code, _, err = cli(["sweep", "augmentation-hardcore", "--size", "quick", "--out", tmp_path / "new",
                        "--reuse-from", results, "--no-progress"])
    assert code == 0, err
    run_dir = tmp_path / "new" / "runs" / spec.run_id
    copied = json.loads((run_dir / "results.json").read_text())["copied_stages"]
    assert copied == {stage: f"{spec.run_id}/{stage}" for stage in ("dac", "dac-airl", "airl-only")}
    assert not (run_dir / "dac" / "checkpoint.pt").exists()
    again = {r["algo"]: r for r in read_records(tmp_path / "new" / "records.jsonl")}
    for r in records:
        assert (again[r["algo"]]["final_eval"], again[r["algo"]]["final_hardcore_eval"], again[r["algo"]]["curve"]) == (
            r["final_eval"], r["final_hardcore_eval"], r["curve"]), r["algo"]
    # published again, the stage made from a published run ships the discriminator it took
    publish(tmp_path / "new", tmp_path / "again")
    first, second = ({r["algo"]: r for r in read_records(d / "augmentation-hardcore-quick.jsonl")}["dac"]
                     for d in (results, tmp_path / "again"))
    assert (tmp_path / "again" / second["shipped"]["disc"]).read_bytes() == (
        results / first["shipped"]["disc"]).read_bytes()


def test_a_failed_try_does_not_block_the_pipeline_folder(tmp_path, monkeypatch):
    """A try that failed before the pipeline wrote anything left only error.txt in the folder: the next try
    opens it all the same (here it stops after stage expert, so run_one refuses to make records of it)."""
    (spec,) = tiny_experiment().grid("quick")
    folder = tmp_path / "runs" / spec.run_id
    folder.mkdir(parents=True)
    (folder / "error.txt").write_text("Traceback (most recent call last): ...")
    real = sweeps.run_pipeline
    monkeypatch.setattr(sweeps, "run_pipeline", lambda config, out, **kw: real(config, out, until="expert", **kw))
    with pytest.raises(ValueError, match="not a finished pipeline"):
        run_one(spec, tmp_path)
    assert (folder / "pipeline.json").exists() and (folder / "expert.npz").exists()
    assert "not a finished pipeline" in (folder / "error.txt").read_text()


def test_pipeline_sweep_publishes_and_reports(aug_swept, tiny, tmp_path):
    from dacairl.ui import report
    from dacairl.lab.results import final_table, load_results, publish

    out, spec, records, _ = aug_swept
    results = tmp_path / "results"
    assert publish(out, results) == {str(results / "augmentation-hardcore-quick.jsonl"): 3}
    published = load_results("augmentation-hardcore", "quick", results)
    assert sorted(r["run_id"] for r in published) == sorted(spec.record_ids)
    for r in published:
        assert r["complete"] is True
        assert (results / r["shipped"]["policy"]).read_bytes() == (out / r["policy"]).read_bytes()
        assert r["shipped"]["policy"] == f"policies/{spec.run_id}/{r['algo']}.pt"
        assert ("reward_g" in r["shipped"]) == (r["algo"] != "dac")
    rows = final_table(published)
    assert [row["arm"] for row in rows] == ["DAC 300->1500 (td3)", "DAC-AIRL 300->1500 (ppo)",
                                            "AIRL-only 300->1500 (ppo)"]
    by_algo = {r["algo"]: r for r in records}
    for row in rows:
        assert row["augmentation"] == (300, 1_500) and row["seeds"] == [0] and row["complete"] == 1
        assert row["hardcore_mean"] == pytest.approx(by_algo[row["algo"]]["final_hardcore_eval"]["mean"])
        assert set(row["hardcore_per_seed"]) == {"42", "1126", "1140", "37"}
    block = report.table2_block(published)
    fmt = {a: f"{by_algo[a]['final_hardcore_eval']['mean']:.1f} (1 seed)" for a in PIPELINE_ARMS}
    assert (f"| 300 -> 1500 | defaults | - | - | {fmt['dac-airl']} | {fmt['airl-only']} | {fmt['dac']} | 1 seed, finished |"
            in block)
    assert "| 5k -> 100k | - | -59.8 | -62.1 | - | - | - | not run |" in block
    assert "| average | defaults | -52.5 | -60.0 | - | - | | |" in block  # the paper's scales are not all run
    # Fig. 8's block reads the same kind of records (normal-terrain finals per n -> m)
    fig8 = report.fig8_block(published, expert=300.0)
    normal = {a: f"{by_algo[a]['final_eval']['mean']:.1f} (1 seed)" for a in PIPELINE_ARMS}
    assert f"| 300 -> 1500 | defaults | {normal['dac']} | {normal['dac-airl']} | {normal['airl-only']} | not within 1,024 | " \
           f"not within 1,024 | 1 seed, finished |" in fig8


def test_cli_sweep_of_an_augmentation_experiment(aug_swept, tiny):
    out, spec, _, _ = aug_swept
    code, stdout, err = cli(["sweep", "augmentation-hardcore", "--size", "quick", "--out", out, "--json"])
    assert code == 0, err
    assert json.loads(stdout.strip()) == {"experiment": "augmentation-hardcore", "size": "quick", "runs": 1,
                                          "done": 0, "skipped": 1, "records": str(out / "records.jsonl")}
    code, stdout, _ = cli(["sweep", "augmentation-hardcore", "--algo", "dac-airl", "--out", out])
    assert code == 0 and "1 runs, 1 already recorded" in stdout
    code, _, err = cli(["sweep", "augmentation-hardcore", "--algo", "dac", "--out", out])
    one_line_error(code, err, "leaves no run of 'augmentation-hardcore'")


def test_the_mix_pins_the_reference_size_of_airls_discriminator_and_old_runs_keep_theirs():
    """New mixed runs pin g and h at 32x32 (inverse_rl's size); a run recorded before the pin rebuilds at 256x256,
    while a budget that sets the size itself (quick) keeps it when its spec is unpinned."""
    paper = next(s for s in grid("alpha-sweep", "paper") if s.algo == "mixed")
    assert dict(paper.overrides)["airl_disc.reward_hidden"] == (32, 32)
    assert paper.algorithm_config().airl_disc.potential_hidden == (32, 32)
    kept = EXPERIMENTS["alpha-sweep"].set_keys("paper", paper.env_id, "mixed")
    old = replace(paper, overrides=compat.unpinned("mixed", "sac", paper.overrides, kept)[-1])
    assert old.algorithm_config().airl_disc.reward_hidden == (256, 256)
    quick = next(s for s in grid("alpha-sweep", "quick") if s.algo == "mixed")
    kept = EXPERIMENTS["alpha-sweep"].set_keys("quick", quick.env_id, "mixed")
    assert "airl_disc.reward_hidden" in kept
    for before in compat.unpinned("mixed", "sac", quick.overrides, kept):
        assert dict(before)["airl_disc.reward_hidden"] == (32, 32)


def test_a_sweep_says_when_a_run_it_starts_is_published_already(tmp_path):
    """A run about to start from step 0 whose finished record or earlier progress is published is named, with
    how far the earlier try got; a run that resumes from its own folder is not."""
    from dacairl.lab.results import results_path

    specs = ex.grid("sanity", "quick")
    results, out = tmp_path / "results", tmp_path / "sweep"
    path = results_path("sanity", "quick", results)
    results.mkdir()
    append_record(path, {"run_id": specs[0].run_id, "complete": False, "steps": 340_000})
    append_record(path, {"run_id": specs[1].run_id, "complete": True, "steps": 600_000})
    notes = sweeps.published_notices(specs, out, results)
    assert len(notes) == 2
    assert specs[0].run_id in notes[0] and "340,000 steps" in notes[0] and "starts from step 0" in notes[0]
    assert specs[1].run_id in notes[1] and "published as finished" in notes[1]
    (out / "runs" / specs[0].run_id).mkdir(parents=True)  # begun here, before its first checkpoint: from step 0
    assert [specs[0].run_id in n for n in sweeps.published_notices(specs, out, results)] == [True, False]
    torch.save({"step": 25_000}, out / "runs" / specs[0].run_id / "checkpoint.pt")  # it resumes: nothing to say
    assert [specs[0].run_id in n for n in sweeps.published_notices(specs, out, results)] == [False]
    assert sweeps.published_notices(specs, out, tmp_path / "nothing") == []


def test_a_sweep_says_where_each_run_it_resumes_goes_on_from(tmp_path):
    """A run with its own folder resumes from its checkpoint's step (or starts again without one); a pipeline at
    its first unfinished stage; a run without a folder is not named."""
    runs = ex.grid("sanity", "quick")[:3]
    pipeline = ex.grid("augmentation-normal", "quick")[0]
    folders = tmp_path / "runs"
    (folders / runs[0].run_id).mkdir(parents=True)
    torch.save({"step": 12_345, "episodes": 7}, folders / runs[0].run_id / "checkpoint.pt")
    (folders / runs[1].run_id).mkdir()  # interrupted before its first checkpoint
    (folders / pipeline.run_id).mkdir()
    notes = sweeps.resume_notices([*runs, pipeline], tmp_path)
    assert notes == [f"resuming {runs[0].run_id} from its checkpoint at step 12,345 of {runs[0].steps:,}",
                     f"{runs[1].run_id} starts again from step 0: its folder holds no checkpoint yet",
                     f"resuming {pipeline.run_id} at its first unfinished stage"]
    (folders / runs[0].run_id / "checkpoint.pt").write_bytes(b"not a checkpoint")
    note, = sweeps.resume_notices(runs[:1], tmp_path)
    assert note.startswith(f"{runs[0].run_id} cannot resume: ") and "not a readable checkpoint" in note
    assert note.endswith("delete it to train the run again from step 0")
    # trained to the end but not recorded (the sweep was stopped in between): recorded without training
    (folders / runs[0].run_id / "config.json").write_text(json.dumps({"run": {"total_steps": runs[0].steps}}))
    (folders / runs[0].run_id / "result.json").write_text(json.dumps({"steps": runs[0].steps}))
    assert sweeps.resume_notices(runs[:1], tmp_path) == [
        f"{runs[0].run_id} has finished in its folder: it is recorded without training"]


def test_evaluation_line_names_the_run_its_step_and_both_terrains():
    row = {"eval/return_mean": -29.317, "eval/fall_rate": 0.0, "eval/hardcore_return_mean": -106.2,
           "eval/hardcore_fall_rate": 0.75, "losses/q": 1.0}
    assert sweeps.evaluation_line("run-a", 230_000, row, 600_000) == (
        "run-a at 230,000/600,000: normal -29.3 (falls 0%), hardcore -106.2 (falls 75%)")
    assert sweeps.evaluation_line("run-b dac", 2000, {"eval/return_mean": 1000.0}) == "run-b dac at 2,000: normal 1000.0"
    assert sweeps.evaluation_line("run-a", 230_000, {"losses/q": 1.0}, 600_000) is None  # a row without one


def test_the_command_line_sweep_prints_each_evaluation_of_its_runs(tmp_path):
    """From a worker of the pool, on the command line's stdout (a background run's log); --no-progress: none."""
    spec = next(s for s in ex.grid("sanity", "quick") if s.algo == "dac" and s.seed == 0)
    command = [sys.executable, "-m", "dacairl", "sweep", "sanity", "--size", "quick", "--algo", "dac", "--seed", "0",
               "--env", spec.env_id]
    proc = subprocess.run([*command, "--out", str(tmp_path / "a")], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    lines = [line for line in proc.stdout.splitlines() if line.startswith(f"{spec.run_id} at ")]
    assert lines and lines[-1].startswith(f"{spec.run_id} at {spec.steps:,}/{spec.steps:,}: normal "), proc.stdout
    proc = subprocess.run([*command, "--out", str(tmp_path / "b"), "--no-progress"], capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0 and f"{spec.run_id} at " not in proc.stdout
