"""Tests of dacairl.lab.live: the labs' live lessons at the quick size, their records, publishing and the CLI."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from dacairl.algorithms.augment import load_dac_score, save_dac_discriminator
from dacairl.algorithms.reward_transfer import AIRLReward, DACReward, load_transfer_reward
from dacairl.evaluate import evaluate
from dacairl.expert import load_expert
from dacairl.lab import live
from dacairl.ui import cli


@pytest.fixture(scope="module")
def lesson(tmp_path_factory):
    out = tmp_path_factory.mktemp("live") / "dac-vs-airl"
    return live.dac_vs_airl("quick", seed=0, out=out)


def test_unknown_size_and_lesson():
    with pytest.raises(ValueError, match="unknown live size 'huge'.*quick, lab"):
        live.budget("huge")
    with pytest.raises(ValueError, match="unknown lesson 'nope'"):
        live.run_lesson("nope", size="quick")


def test_the_shift_breaks_the_expert():
    """The live domain shift is a real one: the shipped expert balances 1000 steps with its motor, not at half."""
    expert = load_expert(live.LIVE_ENV)
    assert evaluate(expert, live.LIVE_ENV, episodes=2).mean == 1000.0
    assert evaluate(expert, live.LIVE_ENV, episodes=2, shift=live.SHIFT).mean < 600.0


def test_dac_vs_airl_record(lesson):
    json.dumps(lesson)  # JSON-ready
    assert lesson["lesson"] == "dac-vs-airl" and lesson["size"] == "quick" and lesson["shift"] == "gain x0.5"
    b = live.budget("quick")
    for name, steps in (("DAC (TD3)", b.dac_steps), ("AIRL (PPO)", b.airl_steps)):
        run = lesson["runs"][name]
        assert run["steps"] >= steps
        c = run["curve"]
        assert len(c["step"]) >= 2 and c["step"] == sorted(c["step"])
        assert all(np.isfinite(c[k]).all() for k in live.CURVE_KEYS)
        assert run["final_eval"]["shifted"]["shift"] == "gain x0.5"
    curve = lesson["shift_curve"]
    assert curve["gains"] == list(live.GAINS)
    assert set(curve["returns"]) == {"expert", "DAC (TD3)", "AIRL (PPO)"}
    assert curve["returns"]["expert"][0] == 1000.0  # gain 1.0: the pendulum as trained
    assert lesson["wall_time_s"] > 0 and lesson["provenance"]["machine"]["cpu"]


def test_first_at():
    entry = {"curve": {"step": [10, 20, 30], "eval/return_mean": [5.0, 1000.0, 1000.0], "time/wall_s": [1.0, 2.0, 3.0]}}
    assert live.first_at(entry, 1000.0) == (20, 2.0)
    assert live.first_at(entry, 2000.0) is None


def test_reward_grid(lesson):
    grid = live.reward_grid(lesson["reward_path"], angles=np.array([-0.1, 0.0, 0.1]), velocities=np.array([0.0, 1.0]))
    g = np.asarray(grid["g"])
    assert g.shape == (2, 3) and np.isfinite(g).all()
    reward = load_transfer_reward(lesson["reward_path"], live.LIVE_ENV)
    obs = np.array([[0.0, 0.1, 0.0, 1.0]], dtype=np.float32)
    assert g[1, 2] == pytest.approx(float(reward(obs)[0]), rel=1e-6)
    assert grid["absorbing"] == pytest.approx(reward.absorbing_reward)


def test_dac_discriminator_file_scores_as_the_run(lesson, tmp_path):
    run_dir = lesson["runs"]["DAC (TD3)"]["run_dir"]
    path = save_dac_discriminator(run_dir, tmp_path / "d.pt")
    obs = np.random.default_rng(0).normal(size=(7, 4)).astype(np.float32)
    actions = np.random.default_rng(1).uniform(-3, 3, size=(7, 1)).astype(np.float32)
    np.testing.assert_array_equal(load_dac_score(path)(obs, actions), load_dac_score(run_dir)(obs, actions))
    reward = load_transfer_reward(path, live.LIVE_ENV)
    assert isinstance(reward, DACReward)
    with pytest.raises(ValueError, match="DAC discriminator learned on 'InvertedPendulum-v5', not on 'Hopper-v5'"):
        load_transfer_reward(path, "Hopper-v5")
    (tmp_path / "junk.pt").write_bytes(b"not a torch file")
    with pytest.raises(ValueError):
        load_dac_score(tmp_path / "junk.pt")


def test_publish_live(lesson, tmp_path):
    with pytest.raises(ValueError, match="only lab-size"):
        live.publish_live(lesson, tmp_path)
    lab_like = {**lesson, "size": "lab"}
    path = live.publish_live(lab_like, tmp_path)
    assert live.load_live("dac-vs-airl", tmp_path) == json.loads(json.dumps(lab_like))
    assert live.load_live("workflow", tmp_path) is None
    sources = {k: tmp_path / "sources" / name for k, name in live.SOURCE_FILES.items()}
    assert isinstance(load_transfer_reward(sources["airl"], live.LIVE_ENV), AIRLReward)
    assert isinstance(load_transfer_reward(sources["dac"], live.LIVE_ENV), DACReward)
    assert path == tmp_path / "dac-vs-airl.json"
    # the lab size at seed 0 trains on the published sources; any other size or seed on its own
    assert live.source_paths("lab", 0, tmp_path / "x", tmp_path / "sources") == sources


def test_reward_transfer_quick(lesson, tmp_path):
    sources = tmp_path / "out" / "sources"
    sources.mkdir(parents=True)
    for name in ("airl", "dac"):  # the quick lesson's sources, already trained
        (sources / name).symlink_to(lesson["runs"][f"{name.upper()} ({'PPO' if name == 'airl' else 'TD3'})"]["run_dir"])
    record = live.reward_transfer("quick", seed=0, out=tmp_path / "out")
    assert set(record["runs"]) == {"AIRL's g", "DAC's D", "env reward"}
    assert record["sources"]["airl"].startswith(str(sources))
    for run in record["runs"].values():
        assert run["steps"] >= live.budget("quick").airl_steps
        assert run["final_eval"]["mean"] > 0 and "shifted" not in run["final_eval"]  # trained on the shifted one
    paths = {"AIRL's g": record["sources"]["airl"], "DAC's D": record["sources"]["dac"], "env reward": None}
    for name, run in record["runs"].items():  # each run's config.json names the reward file it trained on
        transfer = json.loads((Path(run["run_dir"]) / "config.json").read_text())["transfer"]
        assert transfer["reward_path"] == paths[name]


def test_workflow_quick(tmp_path):
    record = live.workflow("quick", seed=0, out=tmp_path / "wf")
    assert set(record["runs"]) == {"DAC", "DAC-AIRL", "AIRL-only"}
    assert "DAC-AIRL" in record["results"]["table"]
    assert record["config"]["expert_size"] == live.budget("quick").workflow_expert_size


def test_alpha_quick(tmp_path):
    record = live.alpha_runs("quick", seed=0, out=tmp_path / "alpha", alphas=(0.0, 1.0))
    assert list(record["runs"]) == ["alpha 0", "alpha 1"]
    assert all(r["steps"] >= live.budget("quick").mixed_steps for r in record["runs"].values())


def test_cli_live_errors(capsys):
    assert cli.main(["live", "nope", "--size", "quick"]) == 2
    assert "unknown lesson(s) nope" in capsys.readouterr().err
    assert cli.main(["live", "workflow", "--size", "quick", "--publish"]) == 2
    assert "--publish writes lab-size records only" in capsys.readouterr().err


def test_cli_live_quick(tmp_path, capsys):
    assert cli.main(["live", "workflow", "--size", "quick", "--out", str(tmp_path), "--no-progress"]) == 0
    assert capsys.readouterr().out.startswith("workflow: ")
    assert (tmp_path / "workflow" / "stages" / "report.json").exists()


def test_live_figures(lesson):
    import matplotlib

    matplotlib.use("Agg")
    from dacairl.ui import plots

    axes = plots.live_panels(lesson, title="this run")
    assert len(axes) == 3 and axes[1].get_xlabel().startswith("seconds")
    assert axes[0].figure._suptitle.get_text().startswith("this run: dac-vs-airl, quick size, seed 0")
    assert len(plots.live_panels(lesson, shifted=False)) == 2
    ax = plots.shift_curve(lesson["shift_curve"])
    assert [line.get_label() for line in ax.get_lines()] == ["expert", "DAC (TD3)", "AIRL (PPO)"]
    ax = plots.reward_surface(live.reward_grid(lesson["reward_path"]))
    assert "g(s_a)" in ax.get_title()


def test_same_seed_same_numbers(lesson, tmp_path):
    again = live.dac_vs_airl("quick", seed=0, out=tmp_path / "again")
    for name, run in lesson["runs"].items():
        assert again["runs"][name]["curve"]["eval/return_mean"] == run["curve"]["eval/return_mean"]
        assert again["runs"][name]["curve"]["eval/shifted_return_mean"] == run["curve"]["eval/shifted_return_mean"]
    assert again["shift_curve"] == lesson["shift_curve"]


def test_records_of_other_seeds_have_their_own_files(lesson, tmp_path):
    other = {**lesson, "size": "lab", "seed": 3}
    assert live.publish_live(other, tmp_path).name == "dac-vs-airl-seed3.json"
    assert not (tmp_path / "sources").exists()  # only seed 0 ships the learned rewards
    assert live.load_live("dac-vs-airl", tmp_path) is None
    assert live.load_live("dac-vs-airl", tmp_path, seed=3)["seed"] == 3
    live.publish_live({**lesson, "size": "lab"}, tmp_path)
    assert live.published_seeds("dac-vs-airl", tmp_path) == [0, 3]
    assert live.published_seeds("alpha", tmp_path) == []
