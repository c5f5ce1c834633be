"""Tests of dacairl.algorithms.reward_transfer: learned rewards (AIRL's g, DAC's D) as PPO's reward in a new
domain, with the absorbing state's value at a termination, and the env's reward as the ceiling."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from dacairl.algorithms.airl import AIRL, AIRLConfig
from dacairl.algorithms.dac import DAC, DACConfig
from dacairl.algorithms.discriminators import AIRLDiscriminatorConfig, DACDiscriminatorConfig
from dacairl.algorithms.reward_transfer import (DACReward, load_transfer_reward, rollout_reward_fn, source_of,
                                                 train_on_reward)
from dacairl.learners import PPOConfig, RunConfig, SACConfig, TD3Config
from dacairl.learners.ppo import Rollout

ENV = "InvertedPendulum-v5"
PPO = PPOConfig(n_steps=128, n_epochs=1, minibatch_size=64, hidden=(16, 16))


@pytest.fixture(scope="module")
def airl_reward(expert, tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("airl")
    cfg = AIRLConfig(ppo=PPO, disc=AIRLDiscriminatorConfig(reward_hidden=(16,), potential_hidden=(16,)),
                     disc_batch_size=64, disc_updates_per_round=2)
    AIRL(expert, cfg).train(RunConfig(env_id=ENV, total_steps=256, eval_every=0, eval_episodes=1),
                            run_dir=run_dir, progress=False)
    return run_dir / "reward_g.pt"


@pytest.fixture(scope="module")
def dac_run(expert, tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("dac")
    small = {"hidden": (16, 16), "learning_starts": 100, "batch_size": 32, "buffer_size": 2_000}
    cfg = DACConfig(td3=TD3Config(**small), sac=SACConfig(**small), disc=DACDiscriminatorConfig(hidden=(16,)),
                    disc_batch_size=32)
    DAC(expert, cfg).train(RunConfig(env_id=ENV, total_steps=300, eval_every=0, eval_episodes=1,
                                     checkpoint_every=300), run_dir=run_dir, progress=False)
    return run_dir


def rollout(obs, actions, terminated) -> Rollout:
    t = lambda x: torch.as_tensor(np.asarray(x, dtype=np.float32))  # noqa: E731
    zeros = torch.zeros(len(obs), 1)
    return Rollout(t(obs)[:, None], t(obs)[:, None], t(actions)[:, None], zeros, zeros, zeros,
                   t(terminated)[:, None], zeros, t(obs)[:, None], zeros)


def test_airl_reward_adds_the_absorbing_future_at_a_termination(airl_reward):
    reward = load_transfer_reward(airl_reward, ENV)
    assert source_of(reward) == "airl" and source_of(None) == "env"
    obs = np.random.default_rng(0).normal(size=(3, 4)).astype(np.float32)
    fn = rollout_reward_fn(reward, np.array([-3.0]), np.array([3.0]), gamma=0.9)
    r = fn(rollout(obs, np.zeros((3, 1)), [0, 1, 0]))[:, 0].numpy()
    g = reward(obs)
    np.testing.assert_allclose(r, g + np.array([0, 1, 0]) * 0.9 * reward.absorbing_reward / 0.1, rtol=1e-5)


def test_dac_reward_is_the_logit_with_the_indicator_and_clipped_actions(dac_run):
    reward = load_transfer_reward(dac_run, ENV)
    assert isinstance(reward, DACReward) and source_of(reward) == "dac"
    obs = np.random.default_rng(1).normal(size=(2, 4)).astype(np.float32)
    fn = rollout_reward_fn(reward, np.array([-3.0]), np.array([3.0]), gamma=0.99)
    r = fn(rollout(obs, np.array([[5.0], [-1.0]]), [1, 0]))[:, 0].numpy()
    x = torch.cat([torch.as_tensor(obs), torch.zeros(2, 1), torch.tensor([[3.0], [-1.0]])], dim=-1)
    with torch.no_grad():
        logit = reward.score.disc.score(x).numpy()
    s_a = torch.cat([torch.zeros(1, 4), torch.ones(1, 1), torch.zeros(1, 1)], dim=-1)
    with torch.no_grad():
        r_abs = float(reward.score.disc.score(s_a)[0])
    np.testing.assert_allclose(r, logit + np.array([1, 0]) * 0.99 * r_abs / 0.01, rtol=1e-5)


def test_rewards_of_another_env_or_no_file_are_refused(airl_reward, dac_run, tmp_path):
    with pytest.raises(ValueError, match="not on 'Hopper-v5'"):
        load_transfer_reward(airl_reward, "Hopper-v5")
    with pytest.raises(ValueError, match="not on 'Hopper-v5'"):
        load_transfer_reward(dac_run, "Hopper-v5")
    with pytest.raises(FileNotFoundError, match="AIRL reward file"):
        load_transfer_reward(tmp_path / "missing.pt", ENV)


def test_a_policy_trains_on_a_learned_reward_and_records_its_source(airl_reward, tmp_path):
    reward = load_transfer_reward(airl_reward, ENV)
    run = RunConfig(env_id=ENV, total_steps=256, eval_every=0, eval_episodes=1)
    result = train_on_reward(reward, run, PPO, run_dir=tmp_path, progress=False, reward_path=str(airl_reward))
    config = json.loads((tmp_path / "config.json").read_text())
    assert config["algo"] == "transfer" and config["transfer"]["source"] == "airl"
    assert config["transfer"]["reward_path"] == str(airl_reward) and result.final_eval is not None
    learned = [row["train/reward_mean"] for row in result.history if "train/reward_mean" in row]
    baseline = train_on_reward(None, run, PPO, progress=False)
    env = [row["train/reward_mean"] for row in baseline.history if "train/reward_mean" in row]
    # InvertedPendulum pays 1 per step alive (0 on the falling step); g pays something else
    assert env and all(0.0 < r <= 1.0 for r in env) and not np.allclose(learned, env)


# ---- the CLI's `train transfer` and the reward-transfer preset -------------------------------------------


def cli(*argv: str) -> tuple[int, str]:
    import contextlib
    import io

    from dacairl.ui.cli import main

    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        code = main(list(argv))
    return code, err.getvalue()


def test_train_transfer_refuses_bad_rewards_in_one_line(airl_reward, dac_run, tmp_path):
    common = ("--steps", "128", "--out", str(tmp_path / "run"), "--no-progress")
    cases = [
        (("train", "transfer", "--env", "Hopper-v5", "--reward", str(airl_reward)), "not on 'Hopper-v5'"),
        (("train", "transfer", "--env", "Hopper-v5", "--reward", str(dac_run)), "not on 'Hopper-v5'"),
        (("train", "transfer", "--env", ENV, "--reward", str(tmp_path / "missing.pt")), "does not exist"),
        (("train", "transfer", "--env", ENV, "--reward", str(tmp_path)), "is not a run folder"),
        (("train", "transfer", "--env", ENV, "--hardcore"), "has no hardcore terrain"),
        (("train", "dac", "--env", ENV, "--expert", "x.npz", "--reward", str(airl_reward)),
         "--reward is for `train transfer`"),
        (("train", "transfer", "--env", ENV, "--expert", "x.npz"), "--expert/--expert-size are for"),
    ]
    for argv, needle in cases:
        code, err = cli(*argv, *common)
        assert code == 2 and needle in err and len(err.strip().splitlines()) == 1, (argv, err)
    assert not (tmp_path / "run").exists()


def test_train_transfer_trains_resumes_and_refuses_another_reward(airl_reward, tmp_path):
    out = tmp_path / "run"
    args = ("train", "transfer", "--env", ENV, "--reward", str(airl_reward), "--steps", "256",
            "--hidden", "16,16", "--eval-every", "0", "--eval-episodes", "1", "--out", str(out),
            "--no-progress")
    assert cli(*args)[0] == 0
    config = json.loads((out / "config.json").read_text())
    assert config["algo"] == "transfer" and config["transfer"]["source"] == "airl"
    assert config["transfer"]["reward_path"] == str(airl_reward.resolve())
    assert config["run"]["hardcore"] is False
    code, err = cli(*args)
    assert code == 2 and "pass --resume" in err
    no_reward = [a for a in args if a not in ("--reward", str(airl_reward))]
    code, err = cli(*no_reward, "--resume")
    assert code == 2 and "reward" in err and "--reward" in err
    steps = args.index("--steps")
    assert cli(*args[:steps + 1], "512", *args[steps + 2:], "--resume")[0] == 0


def test_reward_transfer_preset_runs_records_and_names_the_missing_dac_run(tmp_path):
    from dacairl.lab.experiments import TRANSFER_AIRL_REWARD, TransferSpec, dac_source_command, grid
    from dacairl.lab.sweep import run_sweep

    specs = grid("reward-transfer", "quick")
    assert [s.arm for s in specs] == ["airl-g", "dac-d", "env"]
    assert all(isinstance(s, TransferSpec) for s in specs)
    assert all(s.hardcore and s.eval_hardcore and s.env_id == "BipedalWalker-v3" for s in specs)
    assert specs[0].reward == TRANSFER_AIRL_REWARD
    assert specs[1].reward.startswith("domain-shift_quick_dac-td3_BipedalWalker-v3_x2k_t2k_s0_")
    with pytest.raises(FileNotFoundError) as exc:
        run_sweep("reward-transfer", "quick", tmp_path / "rt", progress=False)
    assert dac_source_command("quick") in str(exc.value) and "--reuse-from" in str(exc.value)
    assert not (tmp_path / "rt" / "runs").exists()
    report = run_sweep("reward-transfer", "quick", tmp_path / "rt", progress=False,
                       select=lambda s: s.algo in ("airl-g", "env"))
    records = {r["algo"]: r for r in report.records}
    assert set(records) == {"airl-g", "env"} and len(report.ran) == 2
    for arm, record in records.items():
        assert record["final_hardcore_eval"]["seeds"] == [42, 1126, 1140, 37], record["final_hardcore_eval"]
        assert record["run"]["hardcore"] is True and record["steps"] >= 1024 and record["learner"] == "ppo"
        assert record["transfer"]["source"] == {"airl-g": "airl", "env": "env"}[arm]
    assert records["airl-g"]["transfer"]["reward_path"].endswith(TRANSFER_AIRL_REWARD)
    assert records["env"]["transfer"]["reward_path"] is None
    again = run_sweep("reward-transfer", "quick", tmp_path / "rt", progress=False,
                      select=lambda s: s.algo in ("airl-g", "env"))
    assert again.ran == [] and len(again.skipped) == 2


def test_a_published_dac_run_ships_its_discriminator_and_the_dac_arm_trains_on_it(dac_run, tmp_path, monkeypatch):
    import dacairl.lab.sweep as sweep
    from dacairl.lab.experiments import grid
    from dacairl.lab.results import DISC_SUFFIX, _ship_policies

    (spec,) = [s for s in grid("reward-transfer", "quick") if s.arm == "dac-d"]
    results = tmp_path / "results"
    run_id = f"{spec.reward}0123abcd"
    shipped = _ship_policies(dac_run, run_id, results / "policies")
    assert shipped["disc"] == f"policies/{run_id}{DISC_SUFFIX}"
    obs = torch.randn(5, 4)
    actions = torch.rand(5, 1) * 6 - 3
    from_file = load_transfer_reward(results / shipped["disc"], ENV)
    from_run = load_transfer_reward(dac_run, ENV)
    np.testing.assert_array_equal(from_file(obs.numpy(), actions.numpy()), from_run(obs.numpy(), actions.numpy()))
    with pytest.raises(ValueError, match="InvertedPendulum"):
        load_transfer_reward(results / shipped["disc"], "Hopper-v5")

    # no DAC run folder anywhere: the 'dac-d' arm takes the shipped discriminator
    monkeypatch.setattr(sweep, "RESULTS_DIR", results)
    assert sweep.transfer_reward_path(spec, tmp_path / "empty-sweep") == results / shipped["disc"]
    monkeypatch.setattr(sweep, "RESULTS_DIR", tmp_path / "no-results")
    with pytest.raises(FileNotFoundError, match="--reuse-from"):
        sweep.transfer_reward_path(spec, tmp_path / "empty-sweep")
    # an AIRL run (no discriminator of DAC's) ships none
    airl_dir = tmp_path / "airl-run"
    airl_dir.mkdir()
    (airl_dir / "config.json").write_text(json.dumps({"algo": "airl"}))
    assert "disc" not in _ship_policies(airl_dir, "x", results / "policies")
