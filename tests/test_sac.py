"""Tests of dacairl.learners.sac: losses against hand computations, temperature tuning, the reward hook,
metrics, determinism, checkpoints, and a short learning check on InvertedPendulum-v5."""

from __future__ import annotations

import math

import pytest
import torch

from dacairl.learners.offpolicy import train_off_policy
from dacairl.learners.run import RunConfig, seed_everything
from dacairl.learners.replay import Batch, ReplayBuffer
from dacairl.learners.sac import SAC, SACConfig

OBS, ACT = 3, 2
LOW, HIGH = [-2.0, 0.0], [2.0, 1.0]
EXPECTED_KEYS = {"losses/qf_loss", "losses/qf_values", "losses/actor_loss", "losses/temperature_loss", "losses/temperature",
                 "losses/entropy", "train/reward_mean"}


def make_agent(seed=0, reward_fn=None, **cfg):
    torch.manual_seed(seed)
    cfg.setdefault("hidden", (16, 16))
    return SAC(OBS, ACT, LOW, HIGH, SACConfig(**cfg), reward_fn=reward_fn)


def make_batch(n=6, seed=0, terminated=None):
    g = torch.Generator().manual_seed(seed)
    if terminated is None:
        terminated = torch.tensor([0.0, 1.0] * (n // 2) + [0.0] * (n % 2))
    return Batch(
        obs=torch.randn(n, OBS, generator=g),
        actions=torch.rand(n, ACT, generator=g) * torch.tensor([4.0, 1.0]) + torch.tensor([-2.0, 0.0]),
        rewards=torch.randn(n, generator=g),
        next_obs=torch.randn(n, OBS, generator=g),
        terminated=terminated,
    )


def params(module):
    return [p.detach().clone() for p in module.parameters()]


def perturb_target(agent, seed=5):
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in agent.critic_target.parameters():
            p.add_(0.1 * torch.randn(p.shape, generator=g))


# ---------------------------------------------------------------------------------------------
# Losses by hand
# ---------------------------------------------------------------------------------------------


def test_compute_loss_q_hand_computation():
    agent = make_agent(gamma=0.9, init_temperature=0.3)
    perturb_target(agent)  # the target critic must be the one used for bootstrapping
    batch = make_batch()
    torch.manual_seed(11)
    loss, info = agent.compute_loss_q(batch, batch.rewards)

    torch.manual_seed(11)
    with torch.no_grad():
        a2, logp2 = agent.actor(batch.next_obs)
        qt = agent.critic_target(batch.next_obs, a2)
        soft = torch.minimum(qt[0], qt[1]) - 0.3 * logp2
        y = batch.rewards + 0.9 * (1 - batch.terminated) * soft
        q = agent.critic(batch.obs, batch.actions)
        expected = ((q[0] - y) ** 2).mean() + ((q[1] - y) ** 2).mean()
    torch.testing.assert_close(loss.detach(), expected, rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(info["losses/qf_loss"], expected, rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(info["losses/qf_values"], q.mean(), rtol=1e-5, atol=1e-6)
    # the loss trains the critics only
    loss.backward()
    assert all(p.grad is not None for p in agent.critic.parameters())
    assert all(p.grad is None for p in agent.actor.parameters())
    assert all(p.grad is None for p in agent.critic_target.parameters())


def test_absorbing_state_target_has_the_zero_action_and_no_entropy_bonus():
    """``zero_absorbing_action``: where s' is the absorbing state, a' = 0 and log pi = 0 (no choice there);
    elsewhere the sampled action and its log pi, as without the option."""
    torch.manual_seed(0)
    agent = SAC(OBS, ACT, LOW, HIGH, SACConfig(hidden=(16, 16), gamma=0.9, init_temperature=0.3),
                zero_absorbing_action=True)
    perturb_target(agent)
    batch = make_batch(terminated=torch.zeros(6))
    next_obs = batch.next_obs.clone()
    next_obs[:, -1] = 0.0
    next_obs[:2] = torch.tensor([0.0, 0.0, 1.0])
    batch = batch._replace(next_obs=next_obs)
    torch.manual_seed(11)
    a2, logp2 = agent.next_action(batch.next_obs)
    assert torch.equal(a2[:2], torch.zeros(2, ACT)) and torch.equal(logp2[:2], torch.zeros(2))
    torch.manual_seed(11)
    sampled, sampled_logp = agent.actor(batch.next_obs)
    torch.testing.assert_close(a2[2:], sampled[2:])
    torch.testing.assert_close(logp2[2:], sampled_logp[2:])
    torch.manual_seed(11)
    loss, _ = agent.compute_loss_q(batch, batch.rewards)
    with torch.no_grad():
        qt = agent.critic_target(batch.next_obs, a2)
        y = batch.rewards + 0.9 * (torch.minimum(qt[0], qt[1]) - 0.3 * logp2)
        q = agent.critic(batch.obs, batch.actions)
        expected = ((q[0] - y) ** 2).mean() + ((q[1] - y) ** 2).mean()
    torch.testing.assert_close(loss.detach(), expected, rtol=1e-5, atol=1e-6)


def test_compute_loss_q_terminated_drops_bootstrap():
    agent = make_agent(gamma=0.99)
    perturb_target(agent)
    batch = make_batch(terminated=torch.ones(6))
    loss, _ = agent.compute_loss_q(batch, batch.rewards)
    with torch.no_grad():
        q = agent.critic(batch.obs, batch.actions)
    # with every transition terminated the target is the reward alone
    torch.testing.assert_close(loss.detach(), ((q - batch.rewards) ** 2).mean(1).sum())
    # ... and the next states do not matter at all
    far = batch._replace(next_obs=batch.next_obs * 100 + 7)
    loss_far, _ = agent.compute_loss_q(far, far.rewards)
    torch.testing.assert_close(loss_far.detach(), loss.detach())
    # whereas without termination they do
    live = batch._replace(terminated=torch.zeros(6))
    live_far = far._replace(terminated=torch.zeros(6))
    torch.manual_seed(0)
    l1, _ = agent.compute_loss_q(live, live.rewards)
    torch.manual_seed(0)
    l2, _ = agent.compute_loss_q(live_far, live_far.rewards)
    assert not torch.allclose(l1, l2)


def test_compute_loss_pi_formula():
    agent = make_agent(init_temperature=0.2)
    batch = make_batch()
    torch.manual_seed(3)
    loss, info = agent.compute_loss_pi(batch)
    torch.manual_seed(3)
    with torch.no_grad():
        a, logp = agent.actor(batch.obs)
        q = agent.critic(batch.obs, a)
        expected = (0.2 * logp - torch.minimum(q[0], q[1])).mean()
    torch.testing.assert_close(loss.detach(), expected, rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(info["logp"], logp)
    assert not info["logp"].requires_grad


def test_compute_loss_temperature_formula():
    agent = make_agent(init_temperature=0.5)
    logp = torch.tensor([-1.0, 0.5, 2.0])
    expected = -(math.log(0.5) * (logp + agent.target_entropy)).mean()
    torch.testing.assert_close(agent.compute_loss_temperature(logp, torch.randn(3, OBS)).detach(), expected)
    assert agent.target_entropy == -ACT
    assert make_agent(target_entropy=-0.5).target_entropy == -0.5


@pytest.mark.parametrize("target_entropy, direction", [(10.0, +1), (-50.0, -1)])
def test_temperature_autotune_direction(target_entropy, direction):
    # entropy (~1-2 nats here) below a target of 10: the temperature must grow; far above -50: it must shrink
    agent = make_agent(init_temperature=0.5, target_entropy=target_entropy, temperature_lr=1e-2)
    before = agent.log_temperature.item()
    batch = make_batch(32)
    for _ in range(5):
        agent.update(batch)
    after = agent.log_temperature.item()
    assert direction * (after - before) > 0.02
    assert agent.temperature.item() == pytest.approx(math.exp(after))


def test_no_autotune_keeps_the_temperature():
    agent = make_agent(init_temperature=0.3, autotune=False)
    info = agent.update(make_batch(16))
    assert agent.temperature.item() == pytest.approx(0.3)
    assert "losses/temperature_loss" not in info
    assert info["losses/temperature"].item() == pytest.approx(0.3)


# ---------------------------------------------------------------------------------------------
# Absorbing rows and the actor (google-research dac, ddpg_td3.py, _update_actor)
# ---------------------------------------------------------------------------------------------

S_A = torch.tensor([0.0, 0.0, 1.0])  # the absorbing state of wrapped observations (indicator last)


def with_absorbing_rows(batch, rows=(0, 3)):
    """``batch`` with ordinary wrapped states (indicator 0) except ``rows``, which are s_a's self-loop."""
    obs = batch.obs.clone()
    obs[:, -1] = 0.0
    obs[list(rows)] = S_A
    return batch._replace(obs=obs, terminated=torch.zeros(len(obs)))


def test_actor_and_temperature_losses_leave_the_absorbing_rows_out():
    agent = SAC(OBS, ACT, LOW, HIGH, SACConfig(hidden=(16, 16), init_temperature=0.2), actor_skips_absorbing=True)
    batch = with_absorbing_rows(make_batch(6))
    real = torch.tensor([1, 2, 4, 5])
    params_ = list(agent.actor.parameters())
    torch.manual_seed(3)
    loss, info = agent.compute_loss_pi(batch)
    grad = torch.autograd.grad(loss, params_)
    torch.manual_seed(3)
    a, logp = agent.actor(batch.obs)  # the same reparameterised samples, row for row
    q = agent.critic(batch.obs, a)
    per_row = 0.2 * logp - torch.minimum(q[0], q[1])
    by_hand = per_row[real].mean()
    torch.testing.assert_close(loss.detach(), by_hand.detach())
    for g, h in zip(grad, torch.autograd.grad(by_hand, params_)):
        torch.testing.assert_close(g, h)
    assert not torch.allclose(loss.detach(), per_row.mean().detach())  # the s_a rows would change it
    temperature_loss = agent.compute_loss_temperature(info["logp"], batch.obs)
    torch.testing.assert_close(temperature_loss.detach(),
                               -(math.log(0.2) * (info["logp"][real] + agent.target_entropy)).mean())


def test_every_row_in_the_actor_loss_is_the_plain_mean_bit_for_bit():
    agent = make_agent(init_temperature=0.2)
    assert not agent.actor_skips_absorbing
    batch = with_absorbing_rows(make_batch(6))
    torch.manual_seed(3)
    loss, info = agent.compute_loss_pi(batch)
    torch.manual_seed(3)
    a, logp = agent.actor(batch.obs)
    q = agent.critic(batch.obs, a)
    assert torch.equal(loss, (agent.temperature * logp - q.min(0).values).mean())
    assert torch.equal(agent.compute_loss_temperature(info["logp"], batch.obs),
                       -(agent.log_temperature * (info["logp"] + agent.target_entropy)).mean())


def test_a_batch_of_absorbing_rows_only_has_no_actor_or_temperature_step():
    torch.manual_seed(0)
    agent = SAC(OBS, ACT, LOW, HIGH, SACConfig(hidden=(16, 16), tau=0.1), actor_skips_absorbing=True)
    batch = with_absorbing_rows(make_batch(4), rows=range(4))
    actor0, critic0, target0 = params(agent.actor), params(agent.critic), params(agent.critic_target)
    temperature0 = agent.log_temperature.item()
    info = agent.update(batch)
    assert all(torch.equal(a, b) for a, b in zip(actor0, agent.actor.parameters()))
    assert agent.log_temperature.item() == temperature0
    assert not all(torch.equal(a, b) for a, b in zip(critic0, agent.critic.parameters()))
    for t_new, t_old, c in zip(agent.critic_target.parameters(), target0, agent.critic.parameters()):
        torch.testing.assert_close(t_new, 0.9 * t_old + 0.1 * c.detach())  # the targets still move
    assert "losses/actor_loss" not in info and all(math.isfinite(float(v)) for v in info.values())
    # one real row is enough for a step
    assert not math.isnan(float(agent.update(with_absorbing_rows(make_batch(4), rows=(0, 1, 2)))
                                ["losses/actor_loss"]))


def test_a_checkpoint_that_names_the_temperature_alpha_loads():
    a = make_agent(seed=0, init_temperature=0.4)
    a.update(make_batch(16))
    state = a.state_dict()
    state["log_alpha"], state["alpha_opt"] = state.pop("log_temperature"), state.pop("temperature_opt")
    b = make_agent(seed=1)
    b.load_state_dict(state)
    assert torch.equal(a.log_temperature, b.log_temperature)
    assert b.temperature_opt.state_dict()["state"][0]["step"] == a.temperature_opt.state_dict()["state"][0]["step"]


# ---------------------------------------------------------------------------------------------
# Reward hook, metrics, target update
# ---------------------------------------------------------------------------------------------


def test_reward_fn_replaces_rewards():
    seen = []

    def constant(batch):
        seen.append(batch)
        return torch.full_like(batch.rewards, 5.0)

    batch = make_batch(16)
    hooked = make_agent(seed=0, reward_fn=constant)
    plain = make_agent(seed=0)
    other = make_agent(seed=0)
    torch.manual_seed(1)
    info = hooked.update(batch)
    torch.manual_seed(1)
    plain.update(batch._replace(rewards=torch.full((16,), 5.0)))
    torch.manual_seed(1)
    other.update(batch)
    assert len(seen) == 1 and seen[0] is batch
    assert info["train/reward_mean"].item() == pytest.approx(5.0)
    # a hook returning 5 is exactly the same as storing reward 5
    for p, q in zip(hooked.critic.parameters(), plain.critic.parameters()):
        assert torch.equal(p, q)
    for p, q in zip(hooked.actor.parameters(), plain.actor.parameters()):
        assert torch.equal(p, q)
    # and not the same as the stored rewards
    assert not all(torch.equal(p, q) for p, q in zip(hooked.critic.parameters(), other.critic.parameters()))


def test_reward_fn_target_exact():
    agent = make_agent(gamma=0.5, init_temperature=0.1, reward_fn=lambda b: torch.full_like(b.rewards, -2.0))
    batch = make_batch(terminated=torch.ones(6))
    # with everything terminated the TD target is exactly the hook's reward
    rewards = agent.reward_fn(batch)
    loss, _ = agent.compute_loss_q(batch, rewards)
    with torch.no_grad():
        q = agent.critic(batch.obs, batch.actions)
    torch.testing.assert_close(loss.detach(), ((q + 2.0) ** 2).mean(1).sum())


def test_update_metrics_finite_and_namespaced():
    agent = make_agent()
    info = agent.update(make_batch(32))
    assert set(info) == EXPECTED_KEYS
    for k, v in info.items():
        assert isinstance(v, torch.Tensor) and v.dim() == 0, k
        assert not v.requires_grad, k
        assert math.isfinite(float(v)), k
    assert all("/" in k for k in info)


def test_update_changes_networks_and_polyak_target():
    agent = make_agent(tau=0.1)
    actor0, target0 = params(agent.actor), params(agent.critic_target)
    agent.update(make_batch(32))
    assert not all(torch.equal(a, b) for a, b in zip(actor0, agent.actor.parameters()))
    for t_new, t_old, c in zip(agent.critic_target.parameters(), target0, agent.critic.parameters()):
        torch.testing.assert_close(t_new, 0.9 * t_old + 0.1 * c.detach())


def test_act_shapes_and_bounds():
    agent = make_agent()
    obs = torch.randn(50, OBS) * 3
    for det in (False, True):
        a = agent.act(obs, deterministic=det)
        assert a.shape == (50, ACT)
        assert (a >= torch.tensor(LOW)).all() and (a <= torch.tensor(HIGH)).all()
    torch.testing.assert_close(agent.act(obs, True), agent.act(obs, True))
    assert not torch.equal(agent.act(obs), agent.act(obs))


# ---------------------------------------------------------------------------------------------
# Determinism and checkpoints
# ---------------------------------------------------------------------------------------------


def test_determinism_same_seed_same_parameters_and_actions():
    batches = [make_batch(32, seed=s) for s in range(4)]

    def run():
        agent = make_agent(seed=0)
        torch.manual_seed(1)
        for b in batches:
            agent.update(b)
        torch.manual_seed(2)
        return agent, agent.act(torch.ones(4, OBS))

    a1, act1 = run()
    a2, act2 = run()
    for m1, m2 in [(a1.actor, a2.actor), (a1.critic, a2.critic), (a1.critic_target, a2.critic_target)]:
        for p, q in zip(m1.parameters(), m2.parameters()):
            assert torch.equal(p, q)
    assert torch.equal(a1.log_temperature, a2.log_temperature)
    assert torch.equal(act1, act2)
    # a different seed gives a different agent
    a3 = make_agent(seed=1)
    assert not torch.equal(next(a3.actor.parameters()), next(make_agent(seed=0).actor.parameters()))


def test_state_dict_round_trip_continues_identically(tmp_path):
    batches = [make_batch(32, seed=s) for s in range(3)]
    a = make_agent(seed=0)
    a.update(batches[0])
    torch.save(a.state_dict(), tmp_path / "sac.pt")
    b = make_agent(seed=123)  # different init, then restored
    b.load_state_dict(torch.load(tmp_path / "sac.pt", weights_only=True))
    for agent in (a, b):
        torch.manual_seed(9)
        for batch in batches[1:]:
            agent.update(batch)
    for m1, m2 in [(a.actor, b.actor), (a.critic, b.critic), (a.critic_target, b.critic_target)]:
        for p, q in zip(m1.parameters(), m2.parameters()):
            assert torch.equal(p, q)
    assert torch.equal(a.log_temperature, b.log_temperature)


# ---------------------------------------------------------------------------------------------
# Learning check
# ---------------------------------------------------------------------------------------------


def _learn_pendulum(steps, eval_every, hidden=(64, 64), batch_size=64, seed=0, eval_episodes=5):
    seed_everything(seed)
    cfg = SACConfig(hidden=hidden, learning_starts=500, batch_size=batch_size, buffer_size=20_000,
                    actor_lr=1e-3, critic_lr=1e-3, temperature_lr=1e-3)
    agent = SAC(4, 1, [-3.0], [3.0], cfg)
    buffer = ReplayBuffer(4, 1, cfg.buffer_size)
    run = RunConfig(env_id="InvertedPendulum-v5", total_steps=steps, seed=seed, eval_every=eval_every,
                    eval_episodes=eval_episodes, log_every=eval_every)
    return train_off_policy(agent, run, buffer, progress=False)


def test_sac_learns_inverted_pendulum_short():
    # Calibrated: a random policy scores ~5; this run reaches eval ~60-90 by 3-5k steps (~15 s on a
    # loaded CPU core). The preset expert (256x256, 30k steps) reaches 1000 at ~15k steps.
    result = _learn_pendulum(5000, 1000)
    evals = [h["eval/return_mean"] for h in result.history if "eval/return_mean" in h]
    assert len(evals) == 5
    assert result.steps == 5000
    assert result.best_eval_mean == max(evals)
    assert result.best_eval_mean > 50
    assert result.final_eval["mean"] > 40
    assert evals[-1] > 4 * 6.0  # well above random


@pytest.mark.slow
def test_sac_solves_inverted_pendulum():
    # Calibrated: this exact run first evaluates at 1000 at step ~17k (seed 0; another seeding of the same
    # setting did at 11k); ~90 s on one loaded core.
    result = _learn_pendulum(20_000, 1000, batch_size=128, eval_episodes=3)
    assert result.best_eval_mean >= 500
