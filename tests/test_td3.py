"""Tests of dacairl.learners.td3: the critic target, the policy delay, the reward hook, determinism,
exploration in the box, and a short run inside the off-policy loop."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch

from dacairl import load_policy
from dacairl.learners.offpolicy import train_off_policy
from dacairl.learners.run import RunConfig, seed_everything
from dacairl.learners.replay import Batch, ReplayBuffer
from dacairl.learners.td3 import TD3, TD3Config

OBS, ACT = 3, 2
LOW, HIGH = [-2.0, 0.0], [2.0, 1.0]  # a non-symmetric box: scale (2, 0.5), bias (0, 0.5)
TINY = TD3Config(hidden=(16, 16), batch_size=8)


def _agent(seed=0, config=TINY, **kwargs):
    torch.manual_seed(seed)
    return TD3(OBS, ACT, LOW, HIGH, config, **kwargs)


def _batch(n=8, seed=0):
    g = torch.Generator().manual_seed(seed)
    actions = torch.rand(n, ACT, generator=g) * (torch.tensor(HIGH) - torch.tensor(LOW)) + torch.tensor(LOW)
    terminated = torch.zeros(n)
    terminated[::3] = 1.0
    return Batch(torch.randn(n, OBS, generator=g), actions, torch.randn(n, generator=g),
                 torch.randn(n, OBS, generator=g), terminated)


def _params(module):
    return [p.detach().clone() for p in module.parameters()]


def _same(a, b):
    return all(torch.equal(x, y) for x, y in zip(a, b))


def test_critic_loss_matches_hand_computed_target():
    agent = _agent()
    # Make the targets differ from the online networks, so using the wrong ones would show.
    with torch.no_grad():
        for p in [*agent.actor_target.parameters(), *agent.critic_target.parameters()]:
            p.add_(0.1 * torch.randn_like(p))
    batch = _batch()
    cfg = agent.config

    torch.manual_seed(123)
    loss, info = agent.compute_loss_q(batch, batch.rewards)

    torch.manual_seed(123)
    noise = (torch.randn(len(batch.obs), ACT) * cfg.target_policy_noise).clamp(
        -cfg.target_noise_clip, cfg.target_noise_clip)
    scale = (torch.tensor(HIGH) - torch.tensor(LOW)) / 2
    with torch.no_grad():
        a_next = torch.max(torch.min(agent.actor_target(batch.next_obs) + noise * scale, torch.tensor(HIGH)),
                           torch.tensor(LOW))
        q_next = agent.critic_target(batch.next_obs, a_next)
        target = batch.rewards + cfg.gamma * (1 - batch.terminated) * torch.minimum(q_next[0], q_next[1])
        q = agent.critic(batch.obs, batch.actions)
        expected = ((q[0] - target) ** 2).mean() + ((q[1] - target) ** 2).mean()
    torch.testing.assert_close(loss.detach(), expected)
    torch.testing.assert_close(info["losses/qf_values"], q.mean())
    # Terminated rows do not bootstrap: their target is the reward itself.
    done = batch.terminated == 1
    assert done.any() and (~done).any()
    torch.testing.assert_close(target[done], batch.rewards[done])


def _into_absorbing(batch: Batch) -> Batch:
    """Rows 0 and 1 lead to the absorbing state [0, 0, 1] (the last feature is the indicator)."""
    next_obs = batch.next_obs.clone()
    next_obs[:, -1] = 0.0
    next_obs[:2] = torch.tensor([0.0, 0.0, 1.0])
    return batch._replace(next_obs=next_obs, terminated=torch.zeros(len(batch.obs)))


@pytest.mark.parametrize("zero", [False, True])
def test_absorbing_state_target_action(zero):
    """With ``zero_absorbing_action`` the target takes s_a's self-loop action 0 there (the actor elsewhere),
    as the reference does (google-research dac, ddpg_td3.py: the next action times max(0, mask)); without
    it, the target actor's action everywhere."""
    agent = _agent(zero_absorbing_action=zero)
    batch = _into_absorbing(_batch())
    torch.manual_seed(7)
    loss, _ = agent.compute_loss_q(batch, batch.rewards)
    torch.manual_seed(7)
    with torch.no_grad():
        a_next = agent.target_action(batch.next_obs)
        if zero:
            a_next[:2] = 0.0
        q_next = agent.critic_target(batch.next_obs, a_next).min(0).values
        target = batch.rewards + agent.config.gamma * q_next
        q = agent.critic(batch.obs, batch.actions)
        expected = ((q - target) ** 2).mean(dim=1).sum()
    torch.testing.assert_close(loss.detach(), expected)
    # in s_a, the target actor's output matters only without the option
    loops = Batch(*(field[:2] for field in batch))

    def loss_with_actor_target_shifted(shift):
        shifted = _agent(zero_absorbing_action=zero)
        with torch.no_grad():
            for p in shifted.actor_target.parameters():
                p.add_(shift)
        torch.manual_seed(7)
        return shifted.compute_loss_q(loops, loops.rewards)[0]

    assert torch.equal(loss_with_actor_target_shifted(0.0), loss_with_actor_target_shifted(1.0)) == zero


def _with_loops(batch: Batch, rows) -> Batch:
    """``batch`` as wrapped rows (indicator 0) except ``rows``, which are s_a's self-loop (s_a = [0, 0, 1])."""
    obs = batch.obs.clone()
    obs[:, -1] = 0.0
    obs[list(rows)] = torch.tensor([0.0, 0.0, 1.0])
    return batch._replace(obs=obs, terminated=torch.zeros(len(obs)))


def test_actor_gradient_leaves_the_absorbing_rows_out():
    """``actor_skips_absorbing``: the actor's gradient is that of ``-mean Q_1`` over the real rows only, as
    in the reference (google-research dac, ddpg_td3.py, _update_actor)."""
    agent = _agent(actor_skips_absorbing=True)
    batch = _with_loops(_batch(), rows=(1, 4))
    real = [0, 2, 3, 5, 6, 7]
    params = list(agent.actor.parameters())
    loss, _ = agent.compute_loss_pi(batch)
    by_hand = -agent.critic.first(batch.obs[real], agent.actor(batch.obs[real])).mean()
    torch.testing.assert_close(loss, by_hand)
    for g, h in zip(torch.autograd.grad(loss, params), torch.autograd.grad(by_hand, params)):
        torch.testing.assert_close(g, h)
    every_row = _agent()  # the rule off: every row, exactly the plain mean
    assert torch.equal(every_row.compute_loss_pi(batch)[0],
                       -every_row.critic.first(batch.obs, every_row.actor(batch.obs)).mean())
    assert not torch.allclose(every_row.compute_loss_pi(batch)[0], loss)


def test_a_batch_of_absorbing_rows_only_skips_the_actor_step_not_the_targets():
    agent = _agent(config=TD3Config(hidden=(16, 16), batch_size=8, policy_delay=1, tau=0.1),
                   actor_skips_absorbing=True)
    batch = _with_loops(_batch(), rows=range(8))
    actor0, actor_target0 = _params(agent.actor), _params(agent.actor_target)
    info = agent.update(batch)
    assert _same(actor0, agent.actor.parameters()) and "losses/actor_loss" not in info
    for t_new, t_old, a in zip(agent.actor_target.parameters(), actor_target0, agent.actor.parameters()):
        torch.testing.assert_close(t_new, 0.9 * t_old + 0.1 * a.detach())
    agent.update(_with_loops(_batch(), rows=range(7)))  # one real row: an actor step
    assert not _same(actor0, agent.actor.parameters())


def test_target_noise_is_clipped_and_action_stays_in_box():
    agent = _agent(config=TD3Config(hidden=(16, 16), target_policy_noise=5.0, target_noise_clip=0.5))
    next_obs = torch.randn(2000, OBS)
    with torch.no_grad():
        dev = agent.target_action(next_obs) - agent.actor_target(next_obs)
        a = agent.target_action(next_obs)
    scale = (torch.tensor(HIGH) - torch.tensor(LOW)) / 2
    assert (dev.abs() <= 0.5 * scale + 1e-6).all()
    assert (a >= torch.tensor(LOW)).all() and (a <= torch.tensor(HIGH)).all()


def test_policy_delay_actor_and_targets_move_every_second_update():
    agent = _agent()
    actor0, critic0 = _params(agent.actor), _params(agent.critic)
    actor_t0, critic_t0 = _params(agent.actor_target), _params(agent.critic_target)

    info1 = agent.update(_batch(seed=1))
    assert not _same(critic0, _params(agent.critic))
    assert _same(actor0, _params(agent.actor))
    assert _same(actor_t0, _params(agent.actor_target)) and _same(critic_t0, _params(agent.critic_target))
    assert "losses/actor_loss" not in info1 and agent.n_updates == 1

    info2 = agent.update(_batch(seed=2))
    assert not _same(actor0, _params(agent.actor))
    assert not _same(actor_t0, _params(agent.actor_target))
    assert not _same(critic_t0, _params(agent.critic_target))
    actor2 = _params(agent.actor)

    info3 = agent.update(_batch(seed=3))  # a critic-only step reports the last actor loss
    assert _same(actor2, _params(agent.actor))
    assert torch.equal(info3["losses/actor_loss"], info2["losses/actor_loss"])
    for key in ("losses/qf_loss", "losses/qf_values", "train/reward_mean"):
        assert info3[key].shape == () and not info3[key].requires_grad


def test_actor_loss_is_minus_first_critic():
    agent = _agent()
    batch = _batch()
    loss, _ = agent.compute_loss_pi(batch)
    with torch.no_grad():
        expected = -agent.critic(batch.obs, agent.actor(batch.obs))[0].mean()
    torch.testing.assert_close(loss.detach(), expected)


def test_reward_hook_replaces_env_reward():
    calls = []

    def reward_fn(batch):
        calls.append(batch)
        return torch.full_like(batch.rewards, 7.0)

    hooked, plain = _agent(reward_fn=reward_fn), _agent()
    batch = _batch()
    torch.manual_seed(1)  # the same target-smoothing noise in both updates
    info = hooked.update(batch)
    assert len(calls) == 1 and calls[0] is batch
    assert info["train/reward_mean"].item() == pytest.approx(7.0)
    # The same as training the plain agent on a batch whose stored reward is 7.
    torch.manual_seed(1)
    plain.update(batch._replace(rewards=torch.full_like(batch.rewards, 7.0)))
    assert _same(_params(hooked.critic), _params(plain.critic))


def test_same_seed_same_params_and_actions():
    def run(seed):
        agent = _agent(seed=seed)
        torch.manual_seed(seed + 100)
        for i in range(4):
            agent.update(_batch(seed=i))
        return _params(agent.actor) + _params(agent.critic), agent.act(torch.randn(5, OBS))

    (p1, a1), (p2, a2), (p3, _) = run(0), run(0), run(1)
    assert _same(p1, p2) and torch.equal(a1, a2)
    assert not _same(p1, p3)


def test_exploration_noise_stays_in_box_and_deterministic_is_mean():
    agent = _agent(config=TD3Config(hidden=(16, 16), exploration_noise=3.0))
    obs = torch.randn(1000, OBS)
    a = agent.act(obs)
    low, high = torch.tensor(LOW), torch.tensor(HIGH)
    assert (a >= low).all() and (a <= high).all()
    assert not torch.equal(a, agent.act(obs))  # noisy
    assert torch.equal(agent.act(obs, deterministic=True), agent.actor(obs).detach())
    assert not agent.act(obs).requires_grad
    # The noise is scaled per dimension by the box's half-width.
    small = _agent(config=TD3Config(hidden=(16, 16), exploration_noise=1e-3))
    dev = small.act(obs) - small.act(obs, deterministic=True)
    std = dev.std(0)
    torch.testing.assert_close(std, 1e-3 * (high - low) / 2, rtol=0.15, atol=0)


def test_state_dict_roundtrip_keeps_update_count():
    agent = _agent()
    agent.update(_batch(seed=1))
    state = copy.deepcopy(agent.state_dict())
    other = _agent(seed=5)
    other.load_state_dict(state)
    assert other.n_updates == 1
    assert _same(_params(other.actor_target), _params(agent.actor_target))
    torch.manual_seed(0)
    agent.update(_batch(seed=2))
    torch.manual_seed(0)
    other.update(_batch(seed=2))
    assert _same(_params(other.actor), _params(agent.actor))  # both took their first actor step


def test_train_off_policy_inverted_pendulum_and_export(tmp_path):
    from dacairl.envs import env_info

    info = env_info("InvertedPendulum-v5")
    run = RunConfig(env_id="InvertedPendulum-v5", total_steps=300, seed=0, eval_every=0, eval_episodes=1,
                    checkpoint_every=0, log_every=100)
    cfg = TD3Config(hidden=(16, 16), batch_size=32, buffer_size=1000, learning_starts=100)
    seed_everything(run.seed)
    low, high = [-3.0] * info.act_dim, [3.0] * info.act_dim
    agent = TD3(info.obs_dim, info.act_dim, low, high, cfg)
    result = train_off_policy(agent, run, ReplayBuffer(info.obs_dim, info.act_dim, cfg.buffer_size),
                              run_dir=tmp_path, progress=False, algo="td3")
    assert result.steps == 300 and agent.n_updates == 201
    last = result.history[-1]
    for key in ("losses/qf_loss", "losses/actor_loss", "losses/qf_values", "train/reward_mean"):
        assert np.isfinite(last[key])

    policy = load_policy(result.policy_path)
    assert policy.kind == "deterministic"
    obs = np.random.default_rng(0).normal(size=(4, info.obs_dim)).astype(np.float32)
    a1, a2 = policy.act(obs), policy.act(obs)
    np.testing.assert_array_equal(a1, a2)
    expected = agent.act(torch.from_numpy(obs), deterministic=True).numpy()
    np.testing.assert_allclose(a1, expected, rtol=1e-6, atol=1e-6)
    assert a1.shape == (4, info.act_dim) and (np.abs(a1) <= 3.0).all()
