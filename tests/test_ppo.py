"""Tests of dacairl.learners.ppo: GAE, the normaliser, the losses, rollouts, the training loop."""

from __future__ import annotations

import json
import math

import gymnasium as gym
import numpy as np
import pytest
import torch
from torch.distributions import Normal

from dacairl import load_policy
from dacairl.evaluate import evaluate
from dacairl.io import read_metrics, safe_torch_load
from dacairl.learners.run import AgentPolicy, RunConfig, seed_everything
from dacairl.learners.ppo import (
    PPO,
    PPOConfig,
    Rollout,
    RolloutCollector,
    RunningMeanStd,
    compute_gae,
    train_ppo,
)
from dacairl.nets import DiagGaussianActor

ENV = "InvertedPendulum-v5"
LOW, HIGH = [-3.0], [3.0]


def tiny_config(**kw) -> PPOConfig:
    return PPOConfig(**{"n_steps": 128, "n_epochs": 2, "minibatch_size": 64, "hidden": (16, 16), **kw})


def tiny_run(**kw) -> RunConfig:
    return RunConfig(**{"env_id": ENV, "total_steps": 256, "eval_every": 0, "eval_episodes": 0, **kw})


def make_agent(seed: int = 0, reward_fn=None, **kw) -> PPO:
    seed_everything(seed)
    return PPO(4, 1, LOW, HIGH, tiny_config(**kw), reward_fn=reward_fn)


# ---- GAE ------------------------------------------------------------------------------------------


def test_gae_bootstraps_on_truncation_not_on_termination():
    gamma, lam = 0.9, 0.8
    r = torch.tensor([[1.0], [2.0], [3.0], [4.0], [5.0]])
    v = torch.tensor([[0.5], [0.6], [0.7], [0.8], [0.9]])
    # V(s_{t+1}): t=1 ends in a termination (its 9.0 must be ignored), t=3 in a truncation (its 7.0,
    # the value of the real final observation, must be used); t=4 is the rollout's last step.
    nv = torch.tensor([[0.6], [9.0], [0.8], [7.0], [1.1]])
    term = torch.tensor([[0.0], [1.0], [0.0], [0.0], [0.0]])
    trunc = torch.tensor([[0.0], [0.0], [0.0], [1.0], [0.0]])
    adv, ret = compute_gae(r, v, nv, term, trunc, gamma, lam)
    gl = gamma * lam
    a4 = 5 + gamma * 1.1 - 0.9  # bootstraps from the state after the rollout
    a3 = 4 + gamma * 7.0 - 0.8  # truncation: bootstrap, but A_4 is the next episode's
    a2 = (3 + gamma * 0.8 - 0.7) + gl * a3
    a1 = 2 - 0.6  # termination: no bootstrap, no carry
    a0 = (1 + gamma * 0.6 - 0.5) + gl * a1
    expected = torch.tensor([[a0], [a1], [a2], [a3], [a4]])
    torch.testing.assert_close(adv, expected)
    torch.testing.assert_close(ret, expected + v)


def test_gae_lambda_one_is_discounted_return_minus_value():
    torch.manual_seed(0)
    r, v = torch.randn(6, 2), torch.randn(6, 2)
    nv = torch.cat([v[1:], torch.zeros(1, 2)])  # the episode terminates at the last step
    term = torch.zeros(6, 2)
    term[-1] = 1.0
    adv, _ = compute_gae(r, v, nv, term, torch.zeros(6, 2), gamma=0.9, gae_lambda=1.0)
    disc = torch.tensor([0.9**k for k in range(6)])
    for t in range(6):
        mc = (r[t:] * disc[: 6 - t, None]).sum(0)
        torch.testing.assert_close(adv[t], mc - v[t])


# ---- RunningMeanStd ------------------------------------------------------------------------------------


def test_running_mean_std_matches_numpy_on_chunks():
    rng = np.random.default_rng(0)
    data = rng.normal(3.0, 2.0, size=(1000, 3)) * np.array([1.0, 10.0, 0.1])
    rms = RunningMeanStd(3)
    for chunk in np.array_split(data, [1, 7, 100, 101, 650]):
        rms.update(chunk)
    np.testing.assert_allclose(rms.mean.numpy(), data.mean(0), rtol=1e-10)
    np.testing.assert_allclose(rms.var.numpy(), data.var(0), rtol=1e-10)
    assert rms.count == 1000
    x = torch.as_tensor(data[:5], dtype=torch.float32)
    expected = (data[:5] - data.mean(0)) / np.sqrt(data.var(0) + 1e-8)
    np.testing.assert_allclose(rms.normalize(x).numpy(), expected, rtol=1e-5, atol=1e-5)


def test_running_mean_std_clips_and_round_trips():
    rms = RunningMeanStd(2)
    torch.testing.assert_close(rms.normalize(torch.tensor([[1.0, -2.0]])), torch.tensor([[1.0, -2.0]]))
    rms.update(np.array([[0.0, 0.0], [2.0, 2.0]]))
    assert rms.normalize(torch.tensor([[1e6, -1e6]])).tolist() == [[10.0, -10.0]]
    other = RunningMeanStd(2)
    other.load_state_dict(rms.state_dict())
    x = torch.tensor([[0.3, 5.0]])
    torch.testing.assert_close(other.normalize(x), rms.normalize(x))


# ---- the actor ------------------------------------------------------------------------------------------


def test_diag_gaussian_log_prob_and_entropy_match_torch_normal():
    torch.manual_seed(0)
    actor = DiagGaussianActor(3, 2, [-1.0, 0.0], [1.0, 2.0], hidden=(8, 8))
    with torch.no_grad():
        actor.log_std.copy_(torch.tensor([-0.5, 0.3]))
    obs, actions = torch.randn(10, 3), 3.0 * torch.randn(10, 2)  # also far outside the box: unclipped
    dist = Normal(actor.mean_net(obs), actor.log_std.exp())
    torch.testing.assert_close(actor.log_prob(obs, actions), dist.log_prob(actions).sum(-1))
    torch.testing.assert_close(actor(obs).log_prob(actions).sum(-1), dist.log_prob(actions).sum(-1))
    torch.testing.assert_close(actor.entropy(), dist.entropy().sum(-1)[0])
    a, logp = actor.sample(obs, torch.Generator().manual_seed(0))
    torch.testing.assert_close(logp, dist.log_prob(a).sum(-1))
    clipped = actor.clip(actions)
    assert (clipped >= torch.tensor([-1.0, 0.0])).all() and (clipped <= torch.tensor([1.0, 2.0])).all()
    assert "low" not in actor.state_dict()  # the box lives in the policy file, not the weights


# ---- losses --------------------------------------------------------------------------------------------


def test_clipped_surrogate_loss_by_hand():
    agent = make_agent(normalize_advantage=False, ent_coef=0.01, clip_range=0.2)
    obs, actions = torch.randn(4, 4), torch.randn(4, 1)
    ratios = torch.tensor([0.5, 1.0, 1.5, 1.1])
    adv = torch.tensor([1.0, -1.0, 1.0, -1.0])
    with torch.no_grad():
        old = agent.actor.log_prob(obs, actions) - ratios.log()
    loss, info = agent.compute_loss_pi(obs, actions, old, adv)
    # min(r A, clip(r) A): 0.5 (not clipped up), -1, 1.2 (clipped), -1.1 (not clipped for A < 0)
    policy_loss = -(0.5 - 1.0 + 1.2 - 1.1) / 4
    entropy = 0.5 * math.log(2 * math.pi * math.e)  # log_std = 0, one action dimension
    assert info["losses/policy_loss"].item() == pytest.approx(policy_loss, abs=1e-5)
    assert loss.item() == pytest.approx(policy_loss - 0.01 * entropy, abs=1e-5)
    assert info["losses/entropy"].item() == pytest.approx(entropy, abs=1e-6)
    assert info["losses/clipfrac"].item() == pytest.approx(0.5)
    kl = ((ratios - 1) - ratios.log()).mean().item()
    assert info["losses/approx_kl"].item() == pytest.approx(kl, abs=1e-5)


def test_surrogate_normalises_advantages_per_minibatch():
    agent, plain = make_agent(normalize_advantage=True), make_agent(normalize_advantage=False)
    obs, actions = torch.randn(5, 4), torch.randn(5, 1)
    with torch.no_grad():
        old = agent.actor.log_prob(obs, actions) + 0.1 * torch.randn(5)
    adv = torch.tensor([1.0, 4.0, -2.0, 0.5, 3.0])
    loss, _ = agent.compute_loss_pi(obs, actions, old, adv)
    expected, _ = plain.compute_loss_pi(obs, actions, old, (adv - adv.mean()) / (adv.std() + 1e-8))
    torch.testing.assert_close(loss, expected)


def test_value_loss_is_mse_to_returns():
    agent = make_agent()
    obs, returns = torch.randn(7, 4), torch.randn(7)
    loss, info = agent.compute_loss_v(obs, returns)
    expected = (agent.critic(obs).squeeze(-1) - returns).pow(2).mean()
    torch.testing.assert_close(loss, expected)
    assert info["losses/value_loss"] == loss.detach()


# ---- rollouts ------------------------------------------------------------------------------------------


class CounterEnv(gym.Env):
    """obs = [t, 0]; terminates at ``t == terminate_at`` (if set); reward 1 per step."""

    observation_space = gym.spaces.Box(-np.inf, np.inf, (2,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)

    def __init__(self, terminate_at: int | None):
        self.terminate_at, self.t = terminate_at, 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return np.zeros(2, np.float32), {}

    def step(self, action):
        self.t += 1
        return np.array([self.t, 0.0], np.float32), 1.0, self.t == self.terminate_at, False, {}


def test_rollout_keeps_real_final_observation_and_its_value():
    # env 0 terminates after 2 steps; env 1 is truncated by its 3-step time limit.
    envs = [gym.wrappers.TimeLimit(CounterEnv(2), 5), gym.wrappers.TimeLimit(CounterEnv(None), 3)]
    seed_everything(0)
    agent = PPO(2, 1, [-1.0], [1.0], tiny_config(normalize_obs=False))
    ro = RolloutCollector(envs, seed=0).collect(agent, 7, torch.Generator().manual_seed(0))
    assert isinstance(ro, Rollout) and ro.obs.shape == (7, 2, 2) and ro.actions.shape == (7, 2, 1)
    assert ro.terminated[:, 0].tolist() == [0, 1, 0, 1, 0, 1, 0] and ro.truncated[:, 0].sum() == 0
    assert ro.truncated[:, 1].tolist() == [0, 0, 1, 0, 0, 1, 0] and ro.terminated[:, 1].sum() == 0
    # At the truncation the next observation is the real last one (t=3), not the reset one (t=0)...
    assert ro.next_obs[2, 1].tolist() == [3.0, 0.0] and ro.obs[3, 1].tolist() == [0.0, 0.0]
    # ... and next_values is V of that real observation; elsewhere the next step's V(s).
    with torch.no_grad():
        torch.testing.assert_close(ro.next_values[2, 1], agent.value(torch.tensor([[3.0, 0.0]]))[0])
        torch.testing.assert_close(ro.next_values[6], agent.value(ro.next_obs[6]))
    torch.testing.assert_close(ro.next_values[:2, 1], ro.values[1:3, 1])
    torch.testing.assert_close(ro.log_probs, agent.actor.log_prob(ro.obs_norm, ro.actions).detach())


def test_collector_normalises_with_running_statistics():
    envs = [gym.wrappers.TimeLimit(CounterEnv(None), 4)]
    agent = PPO(2, 1, [-1.0], [1.0], tiny_config(normalize_obs=True))
    ro = RolloutCollector(envs, seed=0).collect(agent, 8, None)
    assert agent.obs_rms.count == 8
    # Step t was normalised with the statistics of observations 0..t.
    raw = ro.obs[:, 0]
    for t in range(8):
        m, var = raw[: t + 1].mean(0), raw[: t + 1].var(0, correction=0)
        expected = (raw[t] - m) / torch.sqrt(var + 1e-8)
        torch.testing.assert_close(ro.obs_norm[t, 0], expected, atol=1e-4, rtol=1e-4)


# ---- hooks and determinism -------------------------------------------------------------------------------


def test_reward_hook_replaces_env_rewards():
    calls = []

    def reward_fn(rollout: Rollout) -> torch.Tensor:
        calls.append(rollout)
        return torch.full_like(rollout.rewards, 5.0)

    env_agent = make_agent()
    hooked = make_agent(reward_fn=reward_fn)
    ro = RolloutCollector([gym.make(ENV)], seed=0).collect(env_agent, 64, torch.Generator().manual_seed(0))
    rewards, _, ret = hooked.compute_advantages(ro)
    _, _, env_ret = env_agent.compute_advantages(ro)
    assert (rewards == 5.0).all() and not torch.allclose(ret, env_ret)
    info = hooked.update(ro)
    assert info["train/reward_mean"].item() == pytest.approx(5.0)
    assert len(calls) == 2  # once per compute_advantages / update: once per rollout


def train_params(seed: int) -> list[torch.Tensor]:
    agent = make_agent(seed)
    train_ppo(agent, tiny_run(seed=seed), progress=False)
    return [p.detach().clone() for p in [*agent.actor.parameters(), *agent.critic.parameters()]]


def test_same_seed_same_parameters():
    a, b, c = train_params(0), train_params(0), train_params(1)
    assert all(torch.equal(x, y) for x, y in zip(a, b))
    assert not all(torch.equal(x, y) for x, y in zip(a, c))


# ---- the training loop ------------------------------------------------------------------------------------


def test_train_ppo_writes_run_dir_and_a_loadable_policy(tmp_path):
    agent = make_agent(n_steps=256)
    seen = []
    res = train_ppo(agent, tiny_run(total_steps=512, eval_every=256, eval_episodes=2, checkpoint_every=256),
                    run_dir=tmp_path, progress=False, after_rollout=lambda ro: {"disc/calls": len(seen)},
                    callback=lambda step, row: seen.append(step))
    assert res.steps == 512 and seen == [256, 512]
    for name in ("metrics.csv", "policy.pt", "policy_best.pt", "checkpoint.pt", "config.json", "result.json"):
        assert (tmp_path / name).exists(), name
    cols = read_metrics(tmp_path / "metrics.csv")
    assert cols["step"] == [256, 512] and cols["disc/calls"] == [0, 1]
    for key in ("charts/SPS", "charts/episodic_return", "losses/policy_loss", "losses/value_loss",
                "losses/entropy", "losses/approx_kl", "losses/clipfrac", "eval/return_mean"):
        assert key in cols and all(math.isfinite(x) for x in cols[key]), key
    assert json.loads((tmp_path / "config.json").read_text())["learner"]["n_steps"] == 256
    assert safe_torch_load(tmp_path / "checkpoint.pt")["step"] == 512

    policy = load_policy(tmp_path / "policy.pt")
    assert policy.kind == "diag_gaussian" and policy.obs_mean is not None and policy.meta["steps"] == 512
    obs = np.random.default_rng(0).normal(size=(6, 4)).astype(np.float32)
    batch = policy.act(obs)
    assert batch.shape == (6, 1) and policy.act(obs[0]).shape == (1,)
    # The file reproduces the agent's deterministic action, normalisation included.
    np.testing.assert_allclose(batch, agent.act(torch.from_numpy(obs), deterministic=True).numpy(), atol=1e-6)
    policy.seed(3)
    sample = policy.act(obs, deterministic=False)
    policy.seed(3)
    np.testing.assert_array_equal(sample, policy.act(obs, deterministic=False))
    assert (np.abs(policy.act(100 * obs, deterministic=False)) <= 3.0).all()
    # The saved policy evaluates exactly as the agent did at the end of training.
    ev = evaluate(policy, ENV, episodes=2)
    assert ev.mean == pytest.approx(res.final_eval["mean"])


def test_resume_continues_from_checkpoint(tmp_path):
    state = {"d": torch.tensor(0.0)}
    extra = (lambda: {"d": state["d"].clone()}, lambda s: state.update(d=s["d"]))

    def bump(_rollout):
        state["d"] += 1
        return {}

    first = train_ppo(make_agent(), tiny_run(total_steps=256), run_dir=tmp_path, progress=False,
                      after_rollout=bump, extra_state=extra)
    assert first.steps == 256 and safe_torch_load(tmp_path / "checkpoint.pt")["step"] == 256
    saved = safe_torch_load(tmp_path / "checkpoint.pt")["agent"]
    state["d"] = torch.tensor(-100.0)  # must be restored from the checkpoint
    fresh = make_agent(seed=5)
    res = train_ppo(fresh, tiny_run(total_steps=512), run_dir=tmp_path, resume=True, progress=False,
                    after_rollout=bump, extra_state=extra)
    assert res.steps == 512 and state["d"].item() == 4.0
    assert read_metrics(tmp_path / "metrics.csv")["step"] == [128, 256, 384, 512]
    assert safe_torch_load(tmp_path / "checkpoint.pt")["step"] == 512
    assert not torch.equal(fresh.actor.log_std, saved["actor"]["log_std"])  # it trained on from there
    assert fresh.obs_rms.count == 512
    assert "resumed" in json.loads((tmp_path / "config.json").read_text())


def test_ppo_learns_inverted_pendulum():
    """~10 s: 8 rollouts of 1024 steps lift the deterministic return far above the initial policy's."""
    seed_everything(0)
    agent = PPO(4, 1, LOW, HIGH, PPOConfig(n_steps=1024))
    before = evaluate(AgentPolicy(agent, absorbing=False), ENV, episodes=5).mean
    run = RunConfig(env_id=ENV, total_steps=8192, eval_every=0, eval_episodes=5)
    res = train_ppo(agent, run, progress=False)
    assert res.final_eval["mean"] > max(100.0, 3 * before)


def test_a_stop_from_the_callback_closes_the_envs(monkeypatch):
    import dacairl.learners.ppo as ppo

    closed, collector_close = [], ppo.RolloutCollector.close
    monkeypatch.setattr(ppo.RolloutCollector, "close", lambda self: (closed.append(True), collector_close(self))[1])

    class Stop(Exception):
        pass

    def stop(step, row):
        raise Stop

    with pytest.raises(Stop):
        train_ppo(make_agent(n_steps=256), tiny_run(total_steps=512, eval_episodes=0), progress=False, callback=stop)
    assert closed == [True]
