"""Tests of dacairl.algorithms.discriminators against hand computations: the BCE, the gradient penalty, AIRL's
f and logit, the termination mask, the reward conventions; and a toy DAC problem that must be learned."""

from __future__ import annotations

import copy
import math

import pytest
import torch
from torch.nn import functional as F

from dacairl.algorithms.discriminators import (
    AIRLDiscriminator,
    AIRLDiscriminatorConfig,
    DACDiscriminator,
    DACDiscriminatorConfig,
    DiscBatch,
    interpolate,
    mlp_input_gradient,
    unit_norm_penalty,
)
from dacairl.learners.replay import Batch

OBS, ACT, GAMMA = 3, 2, 0.9


def _batch(n=6, seed=0, terminated=None, log_prob=True):
    g = torch.Generator().manual_seed(seed)
    if terminated is None:
        terminated = (torch.arange(n) % 2).float()
    return DiscBatch(torch.randn(n, OBS, generator=g), torch.randn(n, ACT, generator=g),
                     torch.randn(n, OBS, generator=g), terminated,
                     torch.randn(n, generator=g) if log_prob else None)


def _dac(seed=0, **kwargs):
    torch.manual_seed(seed)
    return DACDiscriminator(OBS, ACT, DACDiscriminatorConfig(hidden=(16, 16), **kwargs))


def _airl(seed=0, **kwargs):
    torch.manual_seed(seed)
    cfg = AIRLDiscriminatorConfig(reward_hidden=(16,), potential_hidden=(16, 16), **kwargs)
    return AIRLDiscriminator(OBS, ACT, GAMMA, cfg)


# ---- the shared loss -------------------------------------------------------------------------------

@pytest.mark.parametrize("bce_weight", [1.0, 0.5])
def test_bce_matches_minus_log_sigmoid_and_metrics(bce_weight):
    disc = _dac(grad_penalty=0.0, bce_weight=bce_weight)
    expert, policy = _batch(seed=1), _batch(n=4, seed=2)  # the halves may differ in size without a GP
    loss, info = disc.loss(expert, policy)
    with torch.no_grad():
        le = disc.net(torch.cat([expert.obs, expert.actions], -1)).squeeze(-1)
        lp = disc.net(torch.cat([policy.obs, policy.actions], -1)).squeeze(-1)
        bce_expert = -torch.log(torch.sigmoid(le)).mean()
        bce_policy = -torch.log(1 - torch.sigmoid(lp)).mean()
        expected = bce_weight * (bce_expert + bce_policy)
    torch.testing.assert_close(loss.detach(), expected)
    torch.testing.assert_close(info["disc/loss"], expected)
    torch.testing.assert_close(info["disc/expert_acc"], (le > 0).float().mean())
    torch.testing.assert_close(info["disc/policy_acc"], (lp < 0).float().mean())
    torch.testing.assert_close(info["disc/expert_logit"], le.mean())
    torch.testing.assert_close(info["disc/policy_logit"], lp.mean())
    assert "disc/grad_penalty" not in info
    assert all(not v.requires_grad for v in info.values())


def test_dac_reward_is_log_d_minus_log_one_minus_d():
    disc = _dac()
    batch = _batch()
    r = disc.reward(batch)
    d = torch.sigmoid(disc.logits(batch)).detach()
    torch.testing.assert_close(r, torch.log(d) - torch.log(1 - d))
    assert not r.requires_grad and r.shape == (len(batch.obs),)


# ---- gradient penalty ------------------------------------------------------------------------------

def test_dac_default_loss_is_the_reference_sum_and_airl_keeps_the_mean_of_halves():
    # google-research dac, gail.py: tfgan's modified_discriminator_loss (the sum of the two BCE means) + 10 GP;
    # imitation's AIRL: one BCE over the concatenated expert and policy batch (the mean of the halves).
    assert DACDiscriminatorConfig().bce_weight == 1.0 and _dac().bce_weight == 1.0
    assert _airl().bce_weight == 0.5
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(ValueError, match="bce_weight"):
            _dac(bce_weight=bad)


@pytest.mark.parametrize("bce_weight", [1.0, 0.5])
def test_gradient_penalty_matches_hand_autograd_with_fixed_eps(bce_weight):
    disc = _dac(bce_weight=bce_weight)
    expert, policy = _batch(seed=1), _batch(seed=2)
    loss, info = disc.loss(expert, policy, generator=torch.Generator().manual_seed(7))

    eps = torch.rand(len(expert.obs), generator=torch.Generator().manual_seed(7))
    x_e = torch.cat([expert.obs, expert.actions], -1)
    x_p = torch.cat([policy.obs, policy.actions], -1)
    x_hat = (eps[:, None] * x_e + (1 - eps[:, None]) * x_p).requires_grad_(True)
    grads = [torch.autograd.grad(disc.net(x_hat[i:i + 1]).sum(), x_hat, create_graph=True)[0][i]
             for i in range(len(x_hat))]  # one sample at a time: no batching shortcut
    gp = torch.stack([(g.norm() - 1) ** 2 for g in grads]).mean()
    torch.testing.assert_close(info["disc/grad_penalty"], gp.detach())
    torch.testing.assert_close(loss.detach(), info["disc/bce"] + 10.0 * gp.detach())

    # The penalty is differentiable in the weights (create_graph=True): its weight gradient matches.
    disc.zero_grad()
    disc.loss(expert, policy, generator=torch.Generator().manual_seed(7))[0].backward()
    got = [p.grad.clone() for p in disc.parameters()]
    disc.zero_grad()
    le = disc.logits(expert)
    lp = disc.logits(policy)
    bce = bce_weight * (F.softplus(-le).mean() + F.softplus(lp).mean())
    torch.testing.assert_close(info["disc/bce"], bce.detach())
    (bce + 10.0 * gp).backward()
    for a, b in zip(got, (p.grad for p in disc.parameters())):
        torch.testing.assert_close(a, b)


def test_gradient_penalty_of_a_linear_discriminator_is_analytic():
    # With no hidden layer the logit is w.x + b: its input gradient is w everywhere.
    torch.manual_seed(0)
    disc = DACDiscriminator(OBS, ACT, DACDiscriminatorConfig(hidden=()))
    w = disc.net[0].weight.detach()[0]
    _, info = disc.loss(_batch(seed=1), _batch(seed=2))
    torch.testing.assert_close(info["disc/grad_penalty"], (w.norm() - 1) ** 2)


def test_unit_norm_penalty_and_the_pairing_check():
    grad = torch.tensor([[3.0, 4.0], [0.0, 1.0]])
    torch.testing.assert_close(unit_norm_penalty(grad), torch.tensor(8.0))  # ((5 - 1)^2 + 0) / 2
    x_e, x_p = torch.randn(5, 2), torch.randn(5, 2)
    with pytest.raises(ValueError, match="pairs"):
        interpolate(x_e, x_p[:4], torch.rand(5))
    with pytest.raises(ValueError, match="pairs"):
        _dac().loss(_batch(n=6), _batch(n=4))


@pytest.mark.parametrize("activation", [torch.nn.Tanh, torch.nn.ReLU])
def test_mlp_input_gradient_equals_double_backward(activation):
    torch.manual_seed(0)
    net = torch.nn.Sequential(torch.nn.Linear(5, 8), activation(), torch.nn.Linear(8, 6), activation(),
                              torch.nn.Linear(6, 1))
    x = torch.randn(7, 5, requires_grad=True)
    (expected,) = torch.autograd.grad(net(x).sum(), x, create_graph=True)
    got = mlp_input_gradient(net, x.detach())
    torch.testing.assert_close(got, expected)
    # ... and so are the weight gradients of a penalty built on it.
    penalty = lambda g: (g.norm(dim=-1) - 1).pow(2).mean()  # noqa: E731
    params = list(net.parameters())  # the output bias has no effect on the input gradient: zeros
    want = torch.autograd.grad(penalty(expected), params, allow_unused=True, materialize_grads=True)
    have = torch.autograd.grad(penalty(got), params, allow_unused=True, materialize_grads=True)
    for a, b in zip(have, want):
        torch.testing.assert_close(a, b)


def test_mlp_input_gradient_rejects_other_shapes():
    with pytest.raises(ValueError, match="one output"):
        mlp_input_gradient(torch.nn.Sequential(torch.nn.Linear(3, 2)), torch.randn(4, 3))
    with pytest.raises(ValueError, match="tanh and ReLU"):
        mlp_input_gradient(torch.nn.Sequential(torch.nn.Linear(3, 4), torch.nn.GELU(), torch.nn.Linear(4, 1)),
                           torch.randn(4, 3))


# ---- AIRL ----------------------------------------------------------------------------------------

def test_airl_logit_is_f_minus_log_pi_by_hand():
    disc = _airl()
    b = _batch()
    with torch.no_grad():
        g = disc.g(b.obs).squeeze(-1)
        h_s, h_next = disc.h(b.obs).squeeze(-1), disc.h(b.next_obs).squeeze(-1)
        f = g + GAMMA * (1 - b.terminated) * h_next - h_s
        torch.testing.assert_close(disc.f(b), f)
        torch.testing.assert_close(disc.logits(b), f - b.log_prob)
        torch.testing.assert_close(disc.reward_test(b.obs), g)
    torch.testing.assert_close(disc.reward(b), f - b.log_prob)  # log D - log(1 - D)
    # For PPO: f alone, PPO's entropy bonus stands in for -log pi.
    torch.testing.assert_close(disc.reward(b, entropy_from_learner=True), f)
    d = torch.sigmoid(f - b.log_prob)
    torch.testing.assert_close(d, torch.exp(f) / (torch.exp(f) + torch.exp(b.log_prob)))


def test_airl_termination_drops_next_potential_truncation_keeps_it():
    disc = _airl()
    n = 4
    done = _batch(n=n, terminated=torch.ones(n))
    cut = done._replace(terminated=torch.zeros(n))  # a time-limit truncation has terminated = 0
    other_next = done._replace(next_obs=torch.randn(n, OBS))
    with torch.no_grad():
        g, h_s = disc.g(done.obs).squeeze(-1), disc.h(done.obs).squeeze(-1)
        torch.testing.assert_close(disc.f(done), g - h_s)
        torch.testing.assert_close(disc.f(done), disc.f(other_next))  # s' is irrelevant after a termination
        torch.testing.assert_close(disc.f(cut), g + GAMMA * disc.h(cut.next_obs).squeeze(-1) - h_s)
        assert not torch.allclose(disc.f(cut), disc.f(done))


def test_airl_state_action_reward():
    disc = _airl(state_only=False)
    b = _batch()
    with torch.no_grad():
        g = disc.g(torch.cat([b.obs, b.actions], -1)).squeeze(-1)
        torch.testing.assert_close(disc.reward_test(b.obs, b.actions), g)
        f = g + GAMMA * (1 - b.terminated) * disc.h(b.next_obs).squeeze(-1) - disc.h(b.obs).squeeze(-1)
        torch.testing.assert_close(disc.f(b), f)
    with pytest.raises(ValueError, match="actions"):
        disc.reward_test(b.obs)
    # The state-only g ignores actions.
    state_only = _airl()
    other_actions = b._replace(actions=torch.randn(len(b.obs), ACT))
    torch.testing.assert_close(state_only.f(b), state_only.f(other_actions))


def test_airl_missing_log_prob_raises():
    disc = _airl()
    no_lp = _batch(log_prob=False)
    with pytest.raises(ValueError, match="log_prob"):
        disc.logits(no_lp)
    with pytest.raises(ValueError, match="log_prob"):
        disc.loss(no_lp, _batch(seed=1))
    with pytest.raises(ValueError, match="log_prob"):
        disc.reward(no_lp)
    assert disc.reward(no_lp, entropy_from_learner=True).shape == (len(no_lp.obs),)  # f needs no log pi


@pytest.mark.parametrize("state_only", [True, False])
def test_airl_optional_gradient_penalty_by_hand(state_only):
    assert "disc/grad_penalty" not in _airl().loss(_batch(seed=1), _batch(seed=2))[1]  # off by default
    disc = _airl(grad_penalty=2.0, state_only=state_only, activation="tanh")
    e = _batch(seed=1, terminated=torch.tensor([1.0, 0, 0, 1, 0, 0]))
    p = _batch(seed=2, terminated=torch.tensor([0.0, 0, 1, 1, 0, 0]))
    loss, info = disc.loss(e, p, generator=torch.Generator().manual_seed(3))
    eps = torch.rand(6, generator=torch.Generator().manual_seed(3))[:, None]
    s = (eps * e.obs + (1 - eps) * p.obs).requires_grad_(True)
    a = (eps * e.actions + (1 - eps) * p.actions).requires_grad_(True)
    s2 = (eps * e.next_obs + (1 - eps) * p.next_obs).requires_grad_(True)
    t = eps[:, 0] * e.terminated + (1 - eps[:, 0]) * p.terminated
    g = disc.g(s if state_only else torch.cat([s, a], -1)).squeeze(-1)
    f = g + GAMMA * (1 - t) * disc.h(s2).squeeze(-1) - disc.h(s).squeeze(-1)
    gs, ga, gs2 = torch.autograd.grad(f.sum(), [s, a, s2], allow_unused=True, materialize_grads=True,
                                      create_graph=True)
    assert torch.equal(ga, torch.zeros_like(ga)) == state_only  # a state-only f ignores the action
    gp = ((torch.cat([gs, ga, gs2], -1).norm(dim=-1) - 1) ** 2).mean()
    torch.testing.assert_close(info["disc/grad_penalty"], gp.detach())
    torch.testing.assert_close(loss.detach(), info["disc/bce"] + 2.0 * gp.detach())
    # ... and its weight gradients are autograd's double-backward ones
    got = torch.autograd.grad(loss, list(disc.parameters()))
    bce = 0.5 * (F.softplus(-disc.logits(e)).mean() + F.softplus(disc.logits(p)).mean())
    for x, y in zip(got, torch.autograd.grad(bce + 2.0 * gp, list(disc.parameters()))):
        torch.testing.assert_close(x, y)


# ---- training ------------------------------------------------------------------------------------

def _toy(n, g, action):
    obs = torch.rand(n, OBS, generator=g) * 2 - 1
    return DiscBatch(obs, torch.full((n, ACT), action), obs, torch.zeros(n))


def test_dac_learns_expert_from_policy_actions_on_a_toy_problem():
    disc = _dac()
    g = torch.Generator().manual_seed(0)
    # This seed's initial D ranks the policy above the expert; undoing that under the two-sided
    # penalty takes a few hundred steps (the gradient norm has to pass through 0 on the way).
    for _ in range(600):
        disc.train_step(_toy(64, g, 0.8), _toy(64, g, -0.8), generator=g)
    expert, policy = _toy(256, g, 0.8), _toy(256, g, -0.8)
    r_e, r_p = disc.reward(expert), disc.reward(policy)
    gap = (r_e.mean() - r_p.mean()).item()
    # The penalty keeps |grad logit| ~ 1 on the segment between the pairs, so the logit gap cannot
    # much exceed their distance ||a_E - a_pi|| = 1.6 sqrt(2): a bounded reward, not a step function.
    distance = 1.6 * math.sqrt(ACT)
    assert 1.5 < gap < 1.1 * distance
    assert (r_e > r_p).float().mean() > 0.95
    _, info = disc.loss(expert, policy)
    assert info["disc/expert_acc"] > 0.9 and info["disc/policy_acc"] > 0.9


def test_same_seed_same_training():
    def train(seed):
        disc = _dac(seed=seed)
        g = torch.Generator().manual_seed(seed)
        for _ in range(5):
            disc.train_step(_toy(16, g, 0.5), _toy(16, g, -0.5), generator=g)
        return [p.detach().clone() for p in disc.parameters()]

    a, b, c = train(0), train(0), train(1)
    assert all(torch.equal(x, y) for x, y in zip(a, b))
    assert not all(torch.equal(x, y) for x, y in zip(a, c))


def test_training_state_roundtrip_continues_identically():
    disc, other = _dac(seed=0), _dac(seed=1)
    e, p = _toy(16, torch.Generator().manual_seed(0), 0.5), _toy(16, torch.Generator().manual_seed(1), -0.5)
    disc.train_step(e, p, generator=torch.Generator().manual_seed(0))
    # A deep copy, as a checkpoint on disk would be (a state dict holds references to live tensors).
    other.load_training_state(copy.deepcopy(disc.training_state()))
    for d in (disc, other):
        d.train_step(e, p, generator=torch.Generator().manual_seed(1))
    assert all(torch.equal(x, y) for x, y in zip(disc.parameters(), other.parameters()))


def test_disc_batch_from_replay_batch_and_bad_activation():
    rb = Batch(torch.zeros(2, OBS), torch.ones(2, ACT), torch.zeros(2), torch.ones(2, OBS), torch.zeros(2))
    db = DiscBatch.from_batch(rb)
    assert db.log_prob is None and db.next_obs is rb.next_obs and db.actions is rb.actions
    lp = torch.zeros(2)
    assert DiscBatch.from_batch(rb, log_prob=lp).log_prob is lp
    with pytest.raises(ValueError, match="activation"):
        DACDiscriminator(OBS, ACT, DACDiscriminatorConfig(activation="gelu"))
