"""Tests of dacairl.algorithms.airl: the logit f - log pi with the current policy's log pi, the shared observation
normaliser, h(s') dropped at true terminations only, the reward conventions, the D schedule per
rollout, the exported reward g, the run folder, resume and determinism (PPO and SAC learners)."""

from __future__ import annotations

import json
from dataclasses import replace

from crash_helpers import Crash, crash_at
import numpy as np
import pytest
import torch

import dacairl
from dacairl.algorithms.airl import AIRL, AIRLConfig
from dacairl.algorithms.airl_reward import load_reward
from dacairl.algorithms.discriminators import AIRLDiscriminatorConfig, DiscBatch
from dacairl.io import read_metrics, safe_torch_load
from dacairl.learners import PPOConfig, RunConfig, SACConfig
from dacairl.learners.ppo import Rollout

ENV = "InvertedPendulum-v5"
N_STEPS, UPDATES = 128, 4
RUN = RunConfig(env_id=ENV, total_steps=3 * N_STEPS, eval_every=0, eval_episodes=2, checkpoint_every=256)


def tiny(learner="ppo", **kw) -> AIRLConfig:
    # absorbing=False: most tests pin Fu et al.'s f (h(s') dropped at a termination); the absorbing
    # variant, the PPO default, has its own tests below.
    kw = {"disc_batch_size": 64, "disc_updates_per_round": UPDATES if learner == "ppo" else 1,
          "absorbing": False, **kw}
    return AIRLConfig(
        learner=learner,
        ppo=PPOConfig(n_steps=N_STEPS, n_epochs=2, minibatch_size=64, hidden=(16, 16), ent_coef=0.0),
        sac=SACConfig(hidden=(32, 32), learning_starts=200, batch_size=32, buffer_size=5_000),
        disc=AIRLDiscriminatorConfig(reward_hidden=(16,), potential_hidden=(16,)), **kw)


@pytest.fixture(scope="module")
def finished(expert, tmp_path_factory):
    """A tiny AIRL-PPO run written to a run folder: (trainer, result, run_dir)."""
    run_dir = tmp_path_factory.mktemp("airl")
    airl = AIRL(expert, tiny())
    return airl, airl.train(RUN, run_dir=run_dir, progress=False), run_dir


def ready(dataset, learner="ppo", **kw) -> AIRL:
    """A set-up trainer whose PPO normaliser is far from the identity (so normalising shows)."""
    airl = AIRL(dataset, tiny(learner, **kw))
    airl.setup(RUN)
    if learner == "ppo":
        airl.learner.obs_rms.update(torch.randn(500, 4) * torch.tensor([0.5, 2.0, 3.0, 0.1]) + 1.0)
    return airl


def hand_f(disc, obs, next_obs, terminated):
    """f = g(s) + gamma (1 - terminated) h(s') - h(s), network by network."""
    with torch.no_grad():
        g, h, h_next = disc.g(obs).squeeze(-1), disc.h(obs).squeeze(-1), disc.h(next_obs).squeeze(-1)
    return g + disc.gamma * (1.0 - terminated) * h_next - h


# ---- the logit, the normaliser ---------------------------------------------------------------------

def test_logit_is_f_minus_log_pi_of_the_current_policy_on_normalised_obs(expert):
    airl = ready(expert)
    agent, disc = airl.learner, airl.disc
    e = airl.sample_expert(16)
    prep = airl.prepare(e)
    norm = agent.obs_rms.normalize(e.obs)  # the expert batch goes through PPO's running statistics
    torch.testing.assert_close(prep.obs, norm)
    torch.testing.assert_close(prep.next_obs, agent.obs_rms.normalize(e.next_obs))
    log_pi = agent.actor.log_prob(norm, e.actions).detach()
    torch.testing.assert_close(prep.log_prob, log_pi)
    logit = disc.logits(prep).detach()
    torch.testing.assert_close(logit, hand_f(disc, norm, prep.next_obs, e.terminated) - log_pi)

    # The policy moves: log pi (and the logit) follow it, with no stale value kept anywhere.
    with torch.no_grad():
        agent.actor.log_std += 0.7
        agent.actor.mean_net[0].weight.mul_(3.0)
    new_log_pi = agent.actor.log_prob(norm, e.actions).detach()
    assert not torch.allclose(new_log_pi, log_pi)
    torch.testing.assert_close(airl.prepare(e).log_prob, new_log_pi)

    # A discriminator step scores exactly these logits (its metrics are taken before the step).
    p = airl.sample_expert(16)._replace(actions=torch.randn(16, 1))
    pp = airl.prepare(p)
    expected_e, expected_p = disc.logits(airl.prepare(e)).mean().item(), disc.logits(pp).mean().item()
    info = airl.disc_update(e, p)
    assert info["disc/expert_logit"].item() == pytest.approx(expected_e, rel=1e-5)
    assert info["disc/policy_logit"].item() == pytest.approx(expected_p, rel=1e-5)


def test_rollout_is_read_through_the_same_normaliser(expert):
    airl = ready(expert, entropy_from_learner=False)
    assert airl.config.entropy_weight == 0.1  # PPO's default: reward f - 0.1 log pi
    rollout = fake_rollout(terminated=[0, 0, 0, 0], truncated=[0, 0, 0, 0])
    reward = airl.learner.reward_fn(rollout)
    assert reward.shape == (4, 1)
    norm = airl.learner.normalize
    obs, next_obs, actions = rollout.obs[:, 0], rollout.next_obs[:, 0], rollout.actions[:, 0]
    log_pi = airl.learner.actor.log_prob(norm(obs), actions).detach()
    expected = hand_f(airl.disc, norm(obs), norm(next_obs), torch.zeros(4)) - 0.1 * log_pi
    torch.testing.assert_close(reward[:, 0], expected)


# ---- terminations and truncations ------------------------------------------------------------------

def fake_rollout(terminated, truncated, seed=0) -> Rollout:
    g = torch.Generator().manual_seed(seed)
    t = len(terminated)
    obs, next_obs = torch.randn(t, 1, 4, generator=g), torch.randn(t, 1, 4, generator=g)
    zeros = torch.zeros(t, 1)
    return Rollout(obs, obs, torch.randn(t, 1, 1, generator=g), zeros, zeros, zeros,
                   torch.tensor(terminated, dtype=torch.float32)[:, None],
                   torch.tensor(truncated, dtype=torch.float32)[:, None], next_obs, zeros)


def test_h_of_next_state_dropped_at_termination_not_at_truncation(expert):
    airl = ready(expert, entropy_from_learner=True)  # reward f alone, to compare with g and h
    rollout = fake_rollout(terminated=[0, 1, 0, 0], truncated=[0, 0, 0, 1])
    reward = airl.learner.reward_fn(rollout)[:, 0]
    norm = airl.learner.normalize
    obs, next_obs = norm(rollout.obs[:, 0]), norm(rollout.next_obs[:, 0])
    with torch.no_grad():
        g, h, h_next = (airl.disc.g(obs).squeeze(-1), airl.disc.h(obs).squeeze(-1),
                        airl.disc.h(next_obs).squeeze(-1))
    gamma = airl.disc.gamma
    assert gamma == airl.learner.config.gamma == 0.99
    torch.testing.assert_close(reward[1], g[1] - h[1])  # terminated: nothing follows s'
    torch.testing.assert_close(reward[3], g[3] + gamma * h_next[3] - h[3])  # truncated: s' goes on
    torch.testing.assert_close(reward[[0, 2]], (g + gamma * h_next - h)[[0, 2]])


def test_expert_terminated_flags_are_true_terminations_only(falling):
    airl = ready(falling)
    e = airl.expert_data
    assert e.obs.shape == (301, 4)  # no absorbing states in AIRL
    np.testing.assert_array_equal(e.terminated.numpy(), falling.terminated.astype(np.float32))
    assert falling.truncated[-1] and e.terminated[-1] == 0  # the cut episode keeps h(s')


# ---- reward conventions and defaults ---------------------------------------------------------------

def test_reward_conventions_and_per_learner_defaults(expert):
    ppo = AIRLConfig()
    assert ppo.learner == "ppo" and not ppo.entropy_from_learner and ppo.disc_updates_per_round == 16
    assert ppo.ppo.ent_coef == 0.0  # the reward carries -0.1 log pi: no second entropy bonus
    assert ppo.entropy_weight == 0.1 and AIRLConfig(entropy_weight=1.0).entropy_weight == 1.0
    sac = AIRLConfig(learner="sac")  # SAC's soft backup carries -log pi: the reward is f
    assert sac.entropy_from_learner is True and sac.disc_updates_per_round == 1
    assert sac.entropy_weight == 1.0  # read only with entropy_from_learner=False, as before
    # ... at AIRL's entropy weight 1, fixed, whatever SACConfig it was given
    assert not sac.sac.autotune and sac.sac.init_temperature == 1.0
    given = AIRLConfig(learner="sac", sac=SACConfig(learning_starts=7, autotune=True), sac_temperature=0.5)
    assert not given.sac.autotune and given.sac.init_temperature == 0.5 and given.sac.learning_starts == 7
    assert AIRLConfig(learner="sac", sac_temperature=None).sac.autotune  # SAC's own tuning
    assert AIRLConfig().ppo == PPOConfig()  # PPO untouched
    with pytest.raises(ValueError, match="sac_temperature"):
        AIRLConfig(learner="sac", sac_temperature=0.0)
    assert AIRLConfig(entropy_from_learner=True).entropy_from_learner is True
    assert AIRLConfig(learner="sac", entropy_from_learner=False).entropy_from_learner is False

    batch = DiscBatch(torch.as_tensor(expert.obs[:8]), torch.as_tensor(expert.actions[:8]),
                      torch.as_tensor(expert.next_obs[:8]), torch.zeros(8))
    f_only, default, exact = (ready(expert, entropy_from_learner=True), ready(expert),
                              ready(expert, entropy_weight=1.0))
    prep = f_only.prepare(batch)
    torch.testing.assert_close(f_only.reward(batch), f_only.disc.f(prep).detach())
    torch.testing.assert_close(default.reward(batch), default.disc.f(prep).detach() - 0.1 * prep.log_prob)
    torch.testing.assert_close(exact.reward(batch), exact.disc.f(prep).detach() - prep.log_prob)
    d = torch.sigmoid(exact.disc.logits(prep)).detach()
    torch.testing.assert_close(exact.reward(batch), torch.log(d) - torch.log(1 - d))


def test_gradient_penalty_default_is_per_learner():
    from dacairl.algorithms.discriminators import SAC_GRAD_PENALTY
    from dacairl.algorithms.mixed import MixedConfig

    assert AIRLConfig().disc.grad_penalty == 0.0  # PPO: AIRL as published
    assert AIRLConfig(learner="sac").disc.grad_penalty == SAC_GRAD_PENALTY == 10.0
    assert MixedConfig().airl_disc.grad_penalty == SAC_GRAD_PENALTY  # the AIRL half of the mix runs on SAC
    explicit = AIRLDiscriminatorConfig(grad_penalty=0.0)
    assert AIRLConfig(learner="sac", disc=explicit).disc.grad_penalty == 0.0  # an explicit value is kept
    assert AIRLDiscriminatorConfig().grad_penalty is None  # alone: read as off by the discriminator


def test_sac_scores_expert_actions_with_the_squashed_density(expert):
    airl = ready(expert, learner="sac")
    assert airl.disc.gamma == airl.learner.config.gamma
    obs = torch.as_tensor(expert.obs[:4])
    at_bounds = torch.tensor([[3.0], [-3.0], [0.0], [2.999]])  # expert actions may sit on the box edge
    batch = DiscBatch(obs, at_bounds, torch.as_tensor(expert.next_obs[:4]), torch.zeros(4))
    prep = airl.prepare(batch)
    torch.testing.assert_close(prep.obs, obs)  # SAC does not normalise observations
    torch.testing.assert_close(prep.log_prob, airl.learner.actor.log_prob(obs, at_bounds).detach())
    assert torch.isfinite(prep.log_prob).all()
    torch.testing.assert_close(airl.disc.logits(prep).detach(), airl.disc.f(prep).detach() - prep.log_prob)


# ---- the schedule, the run folder, the exported reward ---------------------------------------------

def test_each_rollout_trains_the_discriminator_disc_updates_per_round_times(finished):
    airl, result, run_dir = finished
    assert result.steps == 3 * N_STEPS
    assert airl.disc_updates == 3 * UPDATES == result.extra["disc_updates"]
    assert {int(s["step"]) for s in airl.disc.optimizer.state.values()} == {3 * UPDATES}
    assert read_metrics(run_dir / "metrics.csv")["disc/updates"] == [4.0, 8.0, 12.0]


def test_after_rollout_pairs_equal_minibatches_over_the_rollout(expert, monkeypatch):
    airl = ready(expert, disc_batch_size=3, disc_updates_per_round=3)
    rollout = fake_rollout(terminated=[0, 1, 0, 0], truncated=[0, 0, 0, 1])
    seen = []
    train_step = airl.disc.train_step
    monkeypatch.setattr(airl.disc, "train_step",
                        lambda e, p, g: seen.append((len(e.obs), p.obs)) or train_step(e, p, g))
    airl.after_rollout(rollout)
    assert [n for n, _ in seen] == [3, 3, 3]
    rows = torch.cat([p for _, p in seen])  # 9 rows = passes over the 4 transitions, in shuffled order
    norm = airl.learner.normalize(rollout.obs[:, 0])
    hits = [(rows == x).all(-1).sum().item() for x in norm]
    assert sorted(hits) == [2, 2, 2, 3]  # the first two passes are complete; the third takes one more


def test_run_folder_policy_and_exported_reward(finished, expert):
    airl, result, run_dir = finished
    config = json.loads((run_dir / "config.json").read_text())
    assert config["algo"] == "airl" and config["algorithm"]["learner"] == "ppo"
    assert config["algorithm"]["entropy_from_learner"] is False and config["learner"]["ent_coef"] == 0.0
    cols = read_metrics(run_dir / "metrics.csv")
    assert {"disc/loss", "disc/expert_acc", "disc/policy_acc"} <= cols.keys()
    extra = safe_torch_load(run_dir / "checkpoint.pt")["extra"]
    assert extra["disc_updates"] == 3 * UPDATES and "g.0.weight" in extra["disc"]["model"]

    policy = dacairl.load_policy(result.policy_path)
    assert policy.kind == "diag_gaussian" and not policy.absorbing and policy.obs_mean is not None
    obs = expert.obs[:5]
    expected = airl.learner.act(torch.as_tensor(obs), deterministic=True).numpy()
    np.testing.assert_allclose(policy.act(obs), expected, rtol=1e-5, atol=1e-6)

    reward = load_reward(result.extra["reward_path"])
    assert result.extra["reward_path"] == str(run_dir / "reward_g.pt")
    assert reward.state_only and reward.env_id == ENV
    expected = airl.disc.reward_test(airl.learner.normalize(torch.as_tensor(obs))).detach().numpy()
    np.testing.assert_allclose(reward(obs), expected, rtol=1e-5, atol=1e-6)
    assert reward(obs[0]).shape == ()
    with pytest.raises(ValueError, match="features"):
        reward(np.zeros(3))
    with pytest.raises(ValueError, match="not an AIRL reward"):
        load_reward(result.policy_path)


def test_resume_continues_the_discriminator(expert, tmp_path):
    AIRL(expert, tiny()).train(replace(RUN, total_steps=2 * N_STEPS), run_dir=tmp_path, progress=False)
    airl = AIRL(expert, tiny())
    result = airl.train(replace(RUN, total_steps=4 * N_STEPS), run_dir=tmp_path, resume=True, progress=False)
    assert result.steps == 4 * N_STEPS and airl.disc_updates == 4 * UPDATES
    assert {int(s["step"]) for s in airl.disc.optimizer.state.values()} == {4 * UPDATES}
    assert read_metrics(tmp_path / "metrics.csv")["step"] == [128, 256, 384, 512]
    assert "resumed" in json.loads((tmp_path / "config.json").read_text())


def test_same_seed_same_actions(expert):
    obs = torch.as_tensor(expert.obs[:3])

    def run(seed):
        airl = AIRL(expert, tiny())
        airl.train(replace(RUN, total_steps=2 * N_STEPS, seed=seed, eval_episodes=0), progress=False)
        return airl.learner.act(obs, deterministic=True), [p.detach().clone() for p in airl.disc.parameters()]

    (a1, d1), (a2, d2), (a3, _) = run(0), run(0), run(1)
    assert torch.equal(a1, a2) and all(torch.equal(x, y) for x, y in zip(d1, d2))
    assert not torch.equal(a1, a3)


def test_sac_learner_run(expert, tmp_path):
    airl = AIRL(expert, tiny("sac"))
    result = airl.train(replace(RUN, total_steps=250, eval_episodes=0), run_dir=tmp_path, progress=False)
    assert airl.disc_updates == 250 - 200 + 1  # one D step per env step after learning_starts
    assert dacairl.load_policy(result.policy_path).kind == "gaussian"
    reward = load_reward(result.extra["reward_path"])
    assert reward.obs_mean is None  # SAC does not normalise: g reads raw observations
    obs = torch.as_tensor(expert.obs[:4])
    np.testing.assert_allclose(reward(expert.obs[:4]), airl.disc.reward_test(obs).detach().numpy(), rtol=1e-6)


def test_clear_errors(expert):
    with pytest.raises(ValueError, match=r"InvertedPendulum-v5.*BipedalWalker-v3"):
        AIRL(expert, tiny()).train(replace(RUN, env_id="BipedalWalker-v3"), progress=False)
    with pytest.raises(ValueError, match="learner must be one of"):
        AIRL(expert, AIRLConfig(learner="td3"))
    with pytest.raises(ValueError, match="once per rollout"):
        AIRL(expert, AIRLConfig(disc_every=2))
    with pytest.raises(ValueError, match=r"expert_size=2001"):
        AIRL(expert, tiny(expert_size=2001))


# ---- learning (slow) -------------------------------------------------------------------------------

@pytest.mark.slow
def test_airl_learns_inverted_pendulum(expert):
    """~10 s: AIRL-PPO with reward f - log pi balances from 2,000 expert transitions.

    Reward f alone (entropy_from_learner=True, entropy from ent_coef) learns to fall here: see the termination
    bias in the dacairl.algorithms.airl docstring.
    """
    config = AIRLConfig(ppo=PPOConfig(n_steps=1024, ent_coef=0.0), entropy_from_learner=False,
                        entropy_weight=1.0,  # f - log pi; AIRL-PPO's default w = 0.1 reaches 33 of 1000 in these 12k steps
                        disc=AIRLDiscriminatorConfig(reward_hidden=(32,), potential_hidden=(32, 32)),
                        disc_batch_size=128, disc_updates_per_round=8)
    run = RunConfig(env_id=ENV, total_steps=12_288, eval_every=0, eval_episodes=5)
    result = AIRL(expert, config).train(run, progress=False)
    first = result.history[0]["charts/episodic_return"]
    assert result.final_eval["mean"] > max(100.0, 3 * first)


# ---- absorbing states (the default) -----------------------------------------------------------------


def test_absorbing_is_the_default_with_either_learner():
    assert AIRLConfig().absorbing is True
    assert AIRLConfig(learner="sac").absorbing is True
    assert AIRLConfig(learner="sac", absorbing=False).absorbing is False


def test_absorbing_with_sac_the_learner_acts_on_wrapped_observations(falling):
    airl = ready(falling, "sac", absorbing=True)
    assert airl.learner_absorbing and airl.disc.obs_dim == 5  # the indicator, once (not added twice)
    assert airl.learner.actor(torch.zeros(1, 5))[0].shape == (1, 1)
    e = airl.expert_transitions()
    n_term = int(falling.terminated.sum())
    assert n_term > 0 and len(e.obs) == len(falling) + n_term and e.terminated.eq(0).all()
    prep = airl.prepare(e)
    loops = e.obs[:, -1] == 1
    assert int(loops.sum()) == n_term and prep.log_prob[loops].eq(0).all()  # no choice in s_a
    torch.testing.assert_close(prep.obs, e.obs)  # SAC normalises nothing
    with torch.no_grad():
        log_pi = airl.learner.actor.log_prob(e.obs[~loops], e.actions[~loops])
    torch.testing.assert_close(prep.log_prob[~loops], log_pi)
    # A fall now bootstraps into s_a: f keeps gamma h(s_a); the learner's reward is f (SAC's default).
    f = hand_f(airl.disc, prep.obs, prep.next_obs, torch.zeros(len(prep.obs)))
    torch.testing.assert_close(airl.reward(e), f)


def test_absorbing_with_sac_run_exports_a_wrapped_policy_and_a_raw_reward(falling, tmp_path):
    airl = AIRL(falling, tiny("sac", absorbing=True))
    run = replace(RUN, total_steps=400)
    airl.train(run, run_dir=tmp_path, progress=False)
    policy = dacairl.load_policy(tmp_path / "policy.pt")
    assert policy.absorbing and policy.act(falling.obs[0]).shape == (1,)
    reward = load_reward(tmp_path / "reward_g.pt")
    assert reward.absorbing and reward.obs_dim == 4
    with torch.no_grad():
        x = torch.cat([torch.as_tensor(falling.obs[:10]), torch.zeros(10, 1)], dim=1)
        want = airl.disc.g(x).squeeze(-1).numpy()
    np.testing.assert_allclose(reward(falling.obs[:10]), want, rtol=1e-5, atol=1e-6)


def test_absorbing_prepare_wraps_terminations_and_self_loops(falling):
    airl = ready(falling, absorbing=True)
    e = airl.expert_transitions()
    n_term = int(falling.terminated.sum())
    assert n_term > 0 and len(e.obs) == len(falling) + n_term
    assert e.absorbing[-n_term:].eq(1).all() and e.absorbing[:-n_term].eq(0).all()
    prep = airl.prepare(e)
    s_a = torch.cat([torch.zeros(4), torch.ones(1)])
    assert prep.obs.shape[1] == 5 and prep.terminated.eq(0).all()
    term = torch.as_tensor(falling.terminated).nonzero().squeeze(-1)
    torch.testing.assert_close(prep.next_obs[term], s_a.expand(len(term), 5))       # a fall leads to s_a
    torch.testing.assert_close(prep.obs[-n_term:], s_a.expand(n_term, 5))           # s_a -> s_a
    torch.testing.assert_close(prep.next_obs[-n_term:], s_a.expand(n_term, 5))
    assert prep.actions[-n_term:].eq(0).all() and prep.log_prob[-n_term:].eq(0).all()
    ordinary = (~torch.as_tensor(falling.terminated)).nonzero().squeeze(-1)
    torch.testing.assert_close(prep.obs[ordinary, :4], airl.learner.obs_rms.normalize(e.obs[ordinary]))
    assert prep.obs[ordinary, 4].eq(0).all() and prep.next_obs[ordinary, 4].eq(0).all()


def test_absorbing_termination_earns_the_absorbing_states_discounted_future(expert):
    airl = ready(expert, absorbing=True)
    T, obs = 3, torch.randn(3, 1, 4)
    terminated = torch.tensor([[0.0], [0.0], [1.0]])
    rollout = Rollout(obs=obs, obs_norm=obs, actions=torch.randn(T, 1, 1), log_probs=torch.zeros(T, 1),
                      values=torch.zeros(T, 1), rewards=torch.zeros(T, 1), terminated=terminated,
                      truncated=torch.zeros(T, 1), next_obs=torch.randn(T, 1, 4), next_values=torch.zeros(T, 1))
    r = airl.rollout_reward(rollout)
    disc, gamma = airl.disc, airl.learner.config.gamma
    s_a = torch.cat([torch.zeros(4), torch.ones(1)])[None]
    with torch.no_grad():
        r_abs = (disc.g(s_a) + (gamma - 1.0) * disc.h(s_a)).squeeze()
        step = airl.disc.reward(airl.prepare(DiscBatch(obs[:, 0], rollout.actions[:, 0], rollout.next_obs[:, 0],
                                                       terminated[:, 0])), entropy_weight=0.1)  # PPO's default
    torch.testing.assert_close(r[:, 0], step + terminated[:, 0] * gamma * r_abs / (1 - gamma))
    torch.testing.assert_close(airl.absorbing_reward(), r_abs)


def test_absorbing_reward_file_reads_raw_observations(expert, tmp_path):
    airl = AIRL(expert, tiny(absorbing=True))
    airl.train(RUN, run_dir=tmp_path, progress=False)
    reward = load_reward(tmp_path / "reward_g.pt")
    assert reward.absorbing and reward.obs_dim == 4
    obs = expert.obs[:10]
    x = airl.learner.normalize(torch.as_tensor(obs))
    with torch.no_grad():
        want = airl.disc.g(torch.cat([x, torch.zeros(10, 1)], dim=1)).squeeze(-1).numpy()
    np.testing.assert_allclose(reward(obs), want, rtol=1e-5, atol=1e-6)


def test_resume_after_a_crash_matches_the_uninterrupted_run(expert, tmp_path):
    """Every env restarts its episode at a checkpoint, so a resumed run (new envs) continues exactly."""
    run = replace(RUN, total_steps=4 * N_STEPS, checkpoint_every=2 * N_STEPS, eval_episodes=0)
    whole = AIRL(expert, tiny())
    whole.train(run, run_dir=tmp_path / "whole", progress=False)

    with pytest.raises(Crash):  # checkpointed at 2 rollouts, dies after the third
        AIRL(expert, tiny()).train(run, run_dir=tmp_path / "cut", progress=False, callback=crash_at(3 * N_STEPS))
    resumed = AIRL(expert, tiny())
    resumed.train(run, run_dir=tmp_path / "cut", resume=True, progress=False)
    for a, b in [*zip(whole.disc.parameters(), resumed.disc.parameters()),
                 *zip(whole.learner.actor.parameters(), resumed.learner.actor.parameters()),
                 *zip(whole.learner.critic.parameters(), resumed.learner.critic.parameters())]:
        assert torch.equal(a, b)
    assert resumed.disc_updates == whole.disc_updates
    assert resumed.learner.obs_rms.count == whole.learner.obs_rms.count


# ---- the discriminator's policy data from recent transitions (SAC, an option) ------------------------


def test_disc_recent_draws_the_discriminators_policy_data_from_the_newest_replay(falling, monkeypatch):
    with pytest.raises(ValueError, match="disc_recent"):
        AIRLConfig(disc_recent=100)  # PPO has no replay
    with pytest.raises(ValueError, match="disc_recent"):
        AIRLConfig(learner="sac", disc_recent=0)
    airl = ready(falling, "sac", disc_recent=10, absorbing=True)
    n = 300
    obs = torch.cat([torch.arange(n, dtype=torch.float32)[:, None].expand(n, 4), torch.zeros(n, 1)], 1)
    airl.buffer.add_batch(obs, torch.zeros(n, 1), torch.zeros(n), obs, torch.zeros(n))
    seen = []
    monkeypatch.setattr(airl.disc, "train_step", lambda e, p, g: seen.append(p) or {})
    airl.after_step(1)
    assert seen[0].obs[:, 0].min() >= n - 10  # only the 10 newest transitions


def test_entropy_weight_scales_log_pi_in_the_reward_only():
    """reward = f - w log pi; the discriminator's logit stays f - log pi."""
    from dacairl.algorithms.discriminators import AIRLDiscriminator, DiscBatch

    torch.manual_seed(0)
    disc = AIRLDiscriminator(3, 2, 0.99)
    batch = DiscBatch(torch.randn(5, 3), torch.randn(5, 2), torch.randn(5, 3), torch.zeros(5), torch.randn(5))
    f = disc.f(batch).detach()
    for w in (0.0, 0.1, 1.0):
        torch.testing.assert_close(disc.reward(batch, entropy_weight=w), f - w * batch.log_prob)
    torch.testing.assert_close(disc.logits(batch).detach(), f - batch.log_prob)
    with pytest.raises(ValueError, match="entropy_weight"):
        AIRLConfig(entropy_weight=-1.0)


# ---- the exported reward: g, g(s_a), h, the discount ------------------------------------------------

@pytest.mark.parametrize("state_only", [True, False])
def test_reward_file_gives_the_discriminators_numbers_on_real_and_absorbing_rows(falling, tmp_path, state_only):
    airl = AIRL(falling, replace(tiny(absorbing=True), disc=AIRLDiscriminatorConfig(
        state_only=state_only, reward_hidden=(16,), potential_hidden=(16,), grad_penalty=0.0)))
    airl.setup(RUN)
    airl.learner.obs_rms.update(torch.randn(500, 4) * torch.tensor([0.5, 2.0, 3.0, 0.1]) + 1.0)
    path = airl.save_reward(tmp_path / "reward_g.pt")
    reward = load_reward(path, env_id=ENV)
    assert reward.version == 2 and reward.absorbing and reward.gamma == airl.learner.config.gamma
    batch = airl.expert_transitions()  # raw rows, then one self-loop row per termination
    prep = airl.prepare(batch)
    real, loops = batch.absorbing == 0, batch.absorbing == 1
    assert loops.sum() == int(falling.terminated.sum()) > 0
    with torch.no_grad():
        g = airl.disc.reward_test(prep.obs, prep.actions)  # the discriminator's own g on its own inputs
        h = airl.disc.h(prep.obs).squeeze(-1)
    obs, actions = batch.obs[real].numpy(), batch.actions[real].numpy()
    np.testing.assert_allclose(reward(obs, None if state_only else actions), g[real].numpy(), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(reward.potential(obs), h[real].numpy(), rtol=1e-5, atol=1e-6)
    assert reward.absorbing_reward == pytest.approx(float(g[loops][0]), rel=1e-5, abs=1e-6)
    # ... and f of the self-loop, the per-step reward AIRL's learner gets in s_a, from g(s_a) and h(s_a)
    gamma = reward.gamma
    f_loop = reward.absorbing_reward + (gamma - 1.0) * float(h[loops][0])
    assert airl.absorbing_reward().item() == pytest.approx(f_loop, rel=1e-5, abs=1e-6)
    # a termination is scored with the absorbing state's discounted future
    flags = np.zeros(len(obs), np.float32)
    flags[:3] = 1.0
    with_end = reward(obs, None if state_only else actions, terminated=flags)
    np.testing.assert_allclose(with_end - reward(obs, None if state_only else actions),
                               flags * gamma * reward.absorbing_reward / (1 - gamma), rtol=1e-5, atol=1e-5)
    assert reward.termination_value(0.5) == pytest.approx(reward.absorbing_reward)


def test_a_reward_file_of_another_env_is_refused(expert, tmp_path):
    airl = ready(expert, absorbing=True)
    path = airl.save_reward(tmp_path / "reward_g.pt")
    with pytest.raises(ValueError, match=r"learned on 'InvertedPendulum-v5', not on 'Hopper-v5'"):
        load_reward(path, env_id="Hopper-v5")
    with pytest.raises(ValueError, match="expects 4 features"):
        load_reward(path)(np.zeros((2, 11), np.float32))


def test_version_1_reward_files_still_load(expert, tmp_path):
    airl = ready(expert, absorbing=True)
    payload = safe_torch_load(airl.save_reward(tmp_path / "v2.pt"))
    for key in ("gamma", "potential_hidden", "potential_state_dict"):
        del payload[key]
    payload["version"] = 1
    torch.save(payload, tmp_path / "v1.pt")
    old, new = load_reward(tmp_path / "v1.pt"), load_reward(tmp_path / "v2.pt")
    obs = expert.obs[:5]
    np.testing.assert_array_equal(old(obs), new(obs))
    assert old.absorbing_reward == new.absorbing_reward and old.gamma is None
    with pytest.raises(ValueError, match="does not record AIRL's discount: pass gamma"):
        old(obs, terminated=np.ones(5))
    np.testing.assert_allclose(old(obs, terminated=np.ones(5), gamma=0.99), new(obs, terminated=np.ones(5)))
    with pytest.raises(ValueError, match="holds g only"):
        old.potential(obs)
    payload["version"] = 3
    torch.save(payload, tmp_path / "v3.pt")
    with pytest.raises(ValueError, match="version 3"):
        load_reward(tmp_path / "v3.pt")


def test_published_reward_files_load_and_score_the_absorbing_state():
    from pathlib import Path

    files = sorted((Path(__file__).parents[1] / "assets" / "results" / "policies").glob("*.reward_g.pt"))
    assert files, "the results folder ships AIRL rewards"
    for path in files:
        reward = load_reward(path)
        assert load_reward(path, env_id=reward.env_id).env_id in path.name
        assert (reward.absorbing_reward is None) is not reward.absorbing
        assert reward.absorbing_reward is None or np.isfinite(reward.absorbing_reward)
        assert np.isfinite(reward(np.zeros((2, reward.obs_dim), np.float32), terminated=np.ones(2), gamma=0.99)).all()


def test_without_absorbing_states_nothing_follows_a_termination(expert, tmp_path):
    airl = ready(expert, absorbing=False)
    reward = load_reward(airl.save_reward(tmp_path / "reward_g.pt"))
    obs = expert.obs[:4]
    assert reward.absorbing_reward is None and reward.termination_value() == 0.0
    np.testing.assert_array_equal(reward(obs, terminated=np.ones(4)), reward(obs))


def test_fixed_horizon_training_episodes_go_on_after_a_fall_and_evaluations_do_not(tmp_path):
    """fixed_horizon: no rollout step is a termination (the untrained hopper falls often without it), config.json
    says so, and the evaluation still ends each episode at the fall."""
    from dacairl.data import collect_expert_dataset

    hopper = collect_expert_dataset("Hopper-v5", 300, progress=False)
    terminations: dict[bool, float] = {}

    class Counting(AIRL):
        def after_rollout(self, rollout):
            key = self.config.fixed_horizon
            terminations[key] = terminations.get(key, 0.0) + float(rollout.terminated.sum())
            return super().after_rollout(rollout)

    run = RunConfig(env_id="Hopper-v5", total_steps=2 * N_STEPS, eval_every=0, eval_episodes=1)
    results = {fixed: Counting(hopper, tiny(fixed_horizon=fixed, absorbing=True)).train(
        run, run_dir=tmp_path / str(fixed), progress=False) for fixed in (False, True)}
    assert terminations[False] > 0 and terminations[True] == 0
    config = json.loads((tmp_path / "True" / "config.json").read_text())
    assert config["run"]["fixed_horizon"] is True and config["algorithm"]["fixed_horizon"] is True
    assert json.loads((tmp_path / "False" / "config.json").read_text())["run"]["fixed_horizon"] is False
    assert max(results[True].final_eval["lengths"]) < 1000  # evaluated with the task's terminations


def test_fixed_horizon_on_a_task_without_the_switch_is_refused_before_training(expert):
    with pytest.raises(ValueError, match="fixed_horizon"):
        AIRL(expert, tiny(fixed_horizon=True)).train(RUN, progress=False)
