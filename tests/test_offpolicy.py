"""Tests of dacairl.learners.offpolicy.train_off_policy: run folder, metrics, resume, absorbing
transitions, determinism."""

from __future__ import annotations

import csv
import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

import dacairl
from dacairl.envs import env_info
from dacairl.io import read_metrics, safe_torch_load
from dacairl.learners.offpolicy import train_off_policy
from dacairl.learners.run import RunConfig, seed_everything
from dacairl.learners.replay import ReplayBuffer
from dacairl.learners.sac import SAC, SACConfig

ENV = "InvertedPendulum-v5"
TIMING = {"charts/SPS", "time/wall_s"}
RUN = RunConfig(env_id=ENV, total_steps=300, seed=0, eval_every=150, eval_episodes=2, log_every=50,
                checkpoint_every=200)


def make(seed=0, absorbing=False, env_id=ENV, **cfg):
    info = env_info(env_id)
    seed_everything(seed)
    cfg = {"hidden": (32, 32), "learning_starts": 100, "batch_size": 32, "buffer_size": 5_000, **cfg}
    sac_cfg = SACConfig(**cfg)
    obs_dim = info.obs_dim + (1 if absorbing else 0)
    high = [3.0] * info.act_dim if env_id == ENV else [1.0] * info.act_dim
    agent = SAC(obs_dim, info.act_dim, [-h for h in high], high, sac_cfg)
    return agent, ReplayBuffer(obs_dim, info.act_dim, sac_cfg.buffer_size)


def train(run_dir=None, run=RUN, seed=0, absorbing=False, **kwargs):
    agent, buffer = make(seed=seed, absorbing=absorbing)
    result = train_off_policy(agent, replace(run, seed=seed), buffer, run_dir=run_dir, absorbing=absorbing,
                              progress=False, **kwargs)
    return agent, buffer, result


def csv_rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_tiny_run_writes_run_folder(tmp_path):
    calls = []
    agent, buffer, result = train(tmp_path, callback=lambda step, row: calls.append((step, row)))
    for name in ("config.json", "metrics.csv", "checkpoint.pt", "policy.pt", "policy_best.pt", "result.json"):
        assert (tmp_path / name).exists(), name
    assert not list(tmp_path.glob("*.tmp")) and not list(tmp_path.glob(".*.tmp"))

    config = json.loads((tmp_path / "config.json").read_text())
    assert config["algo"] == "sac"
    assert config["run"]["total_steps"] == 300 and config["run"]["env_id"] == ENV
    assert config["learner"]["hidden"] == [32, 32]
    assert {"commit", "versions", "machine"} <= set(config["provenance"])

    m = read_metrics(tmp_path / "metrics.csv")
    assert m["step"] == [50, 100, 150, 200, 250, 300]
    assert "charts/SPS" in m and "eval/return_mean" in m and "losses/qf_loss" in m
    evals = {s: r for s, r in zip(m["step"], m["eval/return_mean"]) if r == r}
    assert set(evals) == {150, 300}
    assert all(v > 0 for v in m["charts/SPS"])
    assert [s for s, _ in calls] == [50, 100, 150, 200, 250, 300]
    assert [h["step"] for h in result.history] == [50, 100, 150, 200, 250, 300]
    # no learner metrics before learning starts, then learner metrics on every row
    assert m["losses/qf_loss"][0] != m["losses/qf_loss"][0] and all(v == v for v in m["losses/qf_loss"][1:])

    assert result.steps == 300 and len(buffer) == 300
    assert result.final_eval["mean"] == pytest.approx(evals[300], rel=1e-5)
    assert len(result.final_eval["returns"]) == 2
    assert result.best_eval_mean == pytest.approx(max(evals.values()), rel=1e-5)
    ckpt = safe_torch_load(tmp_path / "checkpoint.pt")
    assert ckpt["step"] == 300 and ckpt["buffer"]["size"] == 300
    done = json.loads((tmp_path / "result.json").read_text())
    assert done["steps"] == 300 and done["final_eval"]["mean"] == pytest.approx(result.final_eval["mean"])

    policy = dacairl.load_policy(tmp_path / "policy.pt")
    assert policy.env_id == ENV and policy.meta["steps"] == 300 and policy.meta["algo"] == "sac"
    assert policy.act(np.zeros(4)).shape == (1,)
    obs = np.random.default_rng(0).normal(size=(5, 4))
    a = policy.act(obs)
    assert a.shape == (5, 1)
    # the saved policy is the trained actor's deterministic action
    expected = agent.act(torch.as_tensor(obs, dtype=torch.float32), deterministic=True).numpy()
    np.testing.assert_allclose(a, expected, rtol=1e-6, atol=1e-6)
    assert dacairl.load_policy(tmp_path / "policy_best.pt").meta["eval_return_mean"] == pytest.approx(
        result.best_eval_mean)


def test_no_run_dir_and_bad_steps(tmp_path):
    _, _, result = train(None, run=replace(RUN, total_steps=120, eval_every=0, log_every=60))
    assert result.policy_path is None and result.steps == 120
    assert [h["step"] for h in result.history] == [60, 120]
    assert "eval/return_mean" in result.history[-1]  # the final evaluation always happens
    with pytest.raises(ValueError, match="total_steps"):
        train(None, run=replace(RUN, total_steps=0))


def test_eval_episodes_zero_disables_evaluation(tmp_path):
    _, _, result = train(tmp_path, run=replace(RUN, total_steps=120, eval_episodes=0, log_every=60))
    assert result.final_eval is None
    assert all("eval/return_mean" not in h for h in result.history)
    assert "eval/return_mean" not in read_metrics(tmp_path / "metrics.csv")
    assert (tmp_path / "policy.pt").exists()


def _reject_constant(name):
    raise ValueError(f"non-standard JSON constant {name}")


def test_no_eval_result_json_is_strict(tmp_path):
    _, _, result = train(tmp_path, run=replace(RUN, total_steps=120, eval_episodes=0, log_every=60))
    json.loads((tmp_path / "result.json").read_text(), parse_constant=_reject_constant)
    assert result.best_eval_mean is None or math.isfinite(result.best_eval_mean)


def test_no_eval_best_policy_path_exists_or_none(tmp_path):
    _, _, result = train(tmp_path, run=replace(RUN, total_steps=120, eval_episodes=0, log_every=60))
    assert result.best_policy_path is None or Path(result.best_policy_path).exists()


def test_result_json_is_strict_with_evaluation(tmp_path):
    train(tmp_path, run=replace(RUN, total_steps=120, eval_every=0, log_every=60))
    done = json.loads((tmp_path / "result.json").read_text(), parse_constant=_reject_constant)
    assert math.isfinite(done["best_eval_mean"])


def test_resume_from_finished_run(tmp_path):
    train(tmp_path, run=replace(RUN, total_steps=200))
    assert safe_torch_load(tmp_path / "checkpoint.pt")["step"] == 200
    before = csv_rows(tmp_path / "metrics.csv")
    _, buffer, result = train(tmp_path, run=RUN, seed=0, resume=True)
    assert result.steps == 300
    rows = csv_rows(tmp_path / "metrics.csv")
    steps = [int(float(r["step"])) for r in rows]
    assert steps == [50, 100, 150, 200, 250, 300]  # continued, no duplicated rows
    for old, new in zip(before, rows[:4]):  # the rows before the checkpoint are kept as they were
        assert {k: v for k, v in old.items() if v} == {k: v for k, v in new.items() if v}
    assert len(buffer) == 300  # 200 restored + 100 new
    config = json.loads((tmp_path / "config.json").read_text())
    assert config["run"]["total_steps"] == 200  # the original record is kept ...
    assert [seg["at_step"] for seg in config["resumed"]] == [200]  # ... and the resumed segment appended
    assert config["resumed"][0]["run"]["total_steps"] == 300
    assert safe_torch_load(tmp_path / "checkpoint.pt")["step"] == 300
    assert dacairl.load_policy(tmp_path / "policy.pt").meta["steps"] == 300


class Crash(Exception):
    pass


def _crash_at(step_to_crash):
    def callback(step, row):
        if step == step_to_crash:
            raise Crash

    return callback


def test_resume_after_crash_drops_rows_after_checkpoint(tmp_path):
    with pytest.raises(Crash):
        train(tmp_path, callback=_crash_at(250))  # checkpoint at 200, metrics row 250 written, then dies
    assert safe_torch_load(tmp_path / "checkpoint.pt")["step"] == 200
    assert [int(float(r["step"])) for r in csv_rows(tmp_path / "metrics.csv")] == [50, 100, 150, 200, 250]
    _, _, result = train(tmp_path, resume=True)
    assert result.steps == 300
    assert [int(float(r["step"])) for r in csv_rows(tmp_path / "metrics.csv")] == [50, 100, 150, 200, 250, 300]
    assert len(result.history) == 6


def test_resume_history_is_numeric(tmp_path):
    train(tmp_path, run=replace(RUN, total_steps=200))
    _, _, result = train(tmp_path, resume=True)
    steps = [h["step"] for h in result.history]
    assert steps == [50, 100, 150, 200, 250, 300]
    assert all(isinstance(v, (int, float)) for h in result.history for v in h.values())


def test_resume_mid_episode_matches_uninterrupted_run(tmp_path):
    # After learning_starts the trajectory does not depend on checkpoint_every (only the unused uniform
    # exploration stream is re-seeded), so find a checkpoint step in the middle of an episode first.
    _, probe, _ = train(None, run=replace(RUN, checkpoint_every=0, eval_every=0))
    ends = probe.all().terminated
    c = next(s for s in range(160, 240) if ends[s - 1] == 0 and ends[s - 2] == 0)
    run = replace(RUN, checkpoint_every=c)
    a, buf_a, _ = train(tmp_path / "a", run=run)
    with pytest.raises(Crash):
        train(tmp_path / "b", run=run, callback=_crash_at(250))
    b, buf_b, _ = train(tmp_path / "b", run=run, resume=True)
    torch.testing.assert_close(buf_b.all().obs, buf_a.all().obs)
    for p, q in zip(a.actor.parameters(), b.actor.parameters()):
        assert torch.equal(p, q)


def test_absorbing_stores_absorbing_transitions(tmp_path):
    run = replace(RUN, total_steps=150, eval_every=0, log_every=150, checkpoint_every=0)
    agent, buffer, result = train(tmp_path, run=run, absorbing=True)
    b = buffer.all()
    terminations = int(result.history[-1]["charts/episodes"])
    assert terminations > 5  # random actions: the pendulum falls every few steps, and never times out
    assert b.obs.shape[1] == 5
    is_abs = b.obs[:, -1] == 1
    assert int(is_abs.sum()) == terminations
    assert len(buffer) == 150 + terminations  # one extra (s_a, 0, s_a) per termination
    s_a = torch.tensor([0.0, 0, 0, 0, 1])
    for i in torch.nonzero(is_abs).flatten().tolist():
        assert torch.equal(b.obs[i], s_a) and torch.equal(b.next_obs[i], s_a)
        assert torch.equal(b.actions[i], torch.zeros(1))
        assert b.rewards[i] == 0
        # the transition before it is the terminal one and leads to the absorbing state
        assert b.obs[i - 1, -1] == 0 and torch.equal(b.next_obs[i - 1], s_a)
    # ordinary states carry indicator 0; nothing is masked in the absorbing representation
    assert torch.all(b.obs[~is_abs, -1] == 0)
    assert torch.all(b.terminated == 0)
    policy = dacairl.load_policy(tmp_path / "policy.pt")
    assert policy.absorbing and policy.actor.trunk[0].in_features == 5
    assert policy.act(np.zeros(4)).shape == (1,)


def _buffer_rewards(env_id, absorbing):
    info = env_info(env_id)
    agent, buffer = make(absorbing=absorbing, env_id=env_id, learning_starts=10_000)
    run = RunConfig(env_id=env_id, total_steps=120, seed=0, eval_every=0, eval_episodes=1, log_every=120,
                    checkpoint_every=0)
    result = train_off_policy(agent, run, buffer, absorbing=absorbing, progress=False)
    assert agent.obs_dim == info.obs_dim + absorbing
    return buffer.all(), result


def test_absorbing_keeps_rewards_inverted_pendulum():
    plain, _ = _buffer_rewards(ENV, False)
    wrapped, _ = _buffer_rewards(ENV, True)
    # same random actions, so the same transitions: the ordinary rows agree
    ordinary = wrapped.obs[:, -1] == 0
    torch.testing.assert_close(wrapped.obs[ordinary, :4], plain.obs)
    torch.testing.assert_close(wrapped.actions[ordinary], plain.actions)
    torch.testing.assert_close(wrapped.rewards.sum(), plain.rewards.sum())


def test_absorbing_keeps_terminal_reward_hopper():
    # Hopper's terminal reward is not 0 (InvertedPendulum's is, which hides the bug there)
    plain, _ = _buffer_rewards("Hopper-v5", False)
    wrapped, _ = _buffer_rewards("Hopper-v5", True)
    assert plain.terminated.sum() > 0
    ordinary = wrapped.obs[:, -1] == 0
    torch.testing.assert_close(wrapped.rewards[ordinary], plain.rewards)


def test_same_seed_is_deterministic(tmp_path):
    a1, _, _ = train(tmp_path / "a")
    a2, _, _ = train(tmp_path / "b")
    m1, m2 = csv_rows(tmp_path / "a" / "metrics.csv"), csv_rows(tmp_path / "b" / "metrics.csv")
    assert len(m1) == len(m2) == 6
    for r1, r2 in zip(m1, m2):
        assert {k: v for k, v in r1.items() if k not in TIMING} == {k: v for k, v in r2.items() if k not in TIMING}
    p1 = safe_torch_load(tmp_path / "a" / "policy.pt")["state_dict"]
    p2 = safe_torch_load(tmp_path / "b" / "policy.pt")["state_dict"]
    assert p1.keys() == p2.keys()
    assert all(torch.equal(p1[k], p2[k]) for k in p1)
    # a different seed gives a different run
    a3, _, _ = train(tmp_path / "c", seed=1)
    p3 = safe_torch_load(tmp_path / "c" / "policy.pt")["state_dict"]
    assert not all(torch.equal(p1[k], p3[k]) for k in p1)


def test_a_stop_from_the_callback_closes_the_env(monkeypatch):
    import dacairl.learners.offpolicy as offpolicy

    closed, make_env = [], offpolicy.make_env

    def spying_make_env(*args, **kwargs):
        env = make_env(*args, **kwargs)
        close = env.close
        env.close = lambda: (closed.append(True), close())[1]
        return env

    class Stop(Exception):
        pass

    def stop(step, row):
        raise Stop

    monkeypatch.setattr(offpolicy, "make_env", spying_make_env)
    with pytest.raises(Stop):
        train(run=replace(RUN, eval_episodes=0), callback=stop)
    assert closed == [True]
