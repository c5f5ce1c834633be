"""Tests of dacairl.nets: ensemble critics, squashed Gaussian actor, deterministic actor, polyak."""

from __future__ import annotations

import copy
import math

import pytest
import torch
from torch import nn
from torch.distributions import AffineTransform, Normal, TanhTransform, TransformedDistribution

from dacairl.nets import (
    LOG_STD_MAX,
    LOG_STD_MIN,
    ActionScaler,
    DeterministicActor,
    EnsembleLinear,
    SquashedGaussianActor,
    TwinQ,
    mlp,
    polyak_update,
)

LOW, HIGH = [-3.0, 0.0], [3.0, 2.0]  # a non-symmetric box


def test_mlp_structure():
    net = mlp(5, 2, (7, 9))
    linears = [m for m in net if isinstance(m, nn.Linear)]
    assert [(m.in_features, m.out_features) for m in linears] == [(5, 7), (7, 9), (9, 2)]
    assert sum(isinstance(m, nn.ReLU) for m in net) == 2
    assert net(torch.zeros(3, 5)).shape == (3, 2)


def test_twin_q_shape_and_members_differ():
    torch.manual_seed(0)
    q = TwinQ(obs_dim=3, act_dim=2, hidden=(16, 16))
    obs, act = torch.randn(8, 3), torch.randn(8, 2)
    out = q(obs, act)
    assert out.shape == (2, 8)
    assert not torch.allclose(out[0], out[1])
    assert torch.isfinite(out).all()


def test_twin_q_matches_two_separate_mlps():
    torch.manual_seed(1)
    q = TwinQ(obs_dim=3, act_dim=2, hidden=(16, 8))
    obs, act = torch.randn(5, 3), torch.randn(5, 2)
    x = torch.cat([obs, act], -1)
    layers = [*q.layers, q.out]
    for i in range(2):
        h = x
        for j, layer in enumerate(layers):
            h = h @ layer.weight[i] + layer.bias[i, 0]
            if j < len(layers) - 1:
                h = torch.relu(h)
        torch.testing.assert_close(q(obs, act)[i], h.squeeze(-1), rtol=1e-5, atol=1e-5)


def test_ensemble_linear_equals_separate_linears():
    torch.manual_seed(0)
    ens = EnsembleLinear(2, 4, 3)
    lins = [nn.Linear(4, 3) for _ in range(2)]
    with torch.no_grad():
        for i, lin in enumerate(lins):
            lin.weight.copy_(ens.weight[i].T)
            lin.bias.copy_(ens.bias[i, 0])
    x = torch.randn(6, 4)
    # shared input (B, in) -> (n, B, out)
    out = ens(x)
    assert out.shape == (2, 6, 3)
    for i in range(2):
        torch.testing.assert_close(out[i], lins[i](x))
    # per-member input (n, B, in)
    xs = torch.randn(2, 6, 4)
    out = ens(xs)
    for i in range(2):
        torch.testing.assert_close(out[i], lins[i](xs[i]))
    # by hand for one entry
    w, b = ens.weight.detach(), ens.bias.detach()
    expected = sum(float(x[0, k]) * float(w[1, k, 2]) for k in range(4)) + float(b[1, 0, 2])
    assert abs(float(ens(x).detach()[1, 0, 2]) - expected) < 1e-5


def test_ensemble_linear_init_bounds():
    torch.manual_seed(0)
    ens = EnsembleLinear(2, 16, 4)
    bound = 1 / math.sqrt(16)
    assert ens.weight.abs().max() <= bound and ens.bias.abs().max() <= bound
    assert not torch.equal(ens.weight[0], ens.weight[1])


def test_action_scaler_round_trip():
    sc = ActionScaler(LOW, HIGH)
    torch.testing.assert_close(sc.to_env(torch.tensor([[-1.0, -1.0], [1.0, 1.0], [0.0, 0.0]])),
                               torch.tensor([[-3.0, 0.0], [3.0, 2.0], [0.0, 1.0]]))
    a = torch.tensor([[1.5, 0.3]])
    torch.testing.assert_close(sc.to_env(sc.to_unit(a)), a)
    assert set(dict(sc.named_buffers())) == {"scale", "bias"}


@pytest.fixture
def actor():
    torch.manual_seed(0)
    return SquashedGaussianActor(3, 2, LOW, HIGH, hidden=(16, 16))


def test_actor_actions_in_non_symmetric_box(actor):
    obs = torch.randn(512, 3) * 5
    a, logp = actor(obs)
    assert a.shape == (512, 2) and logp.shape == (512,)
    low, high = torch.tensor(LOW), torch.tensor(HIGH)
    assert (a >= low).all() and (a <= high).all()
    # the samples actually use the box (not only [-1, 1])
    assert a[:, 0].max() > 1.0 and a[:, 1].min() < 0.5 and a[:, 1].max() > 1.5
    det, none = actor(obs, deterministic=True, with_log_prob=False)
    assert none is None
    assert (det >= low).all() and (det <= high).all()


def test_actor_deterministic_is_scaled_tanh_mu(actor):
    obs = torch.randn(10, 3)
    mu = actor.trunk(obs)[:, :2]
    expected = torch.tensor([3.0, 1.0]) * torch.tanh(mu) + torch.tensor([0.0, 1.0])
    det, _ = actor(obs, deterministic=True)
    torch.testing.assert_close(det, expected)


def test_actor_log_std_is_clamped():
    torch.manual_seed(0)
    actor = SquashedGaussianActor(3, 2, LOW, HIGH, hidden=(8,))
    with torch.no_grad():
        actor.trunk[-1].bias[2:] = 100.0
    _, log_std = actor._dist(torch.zeros(4, 3))
    assert torch.all(log_std == LOG_STD_MAX)
    with torch.no_grad():
        actor.trunk[-1].bias[2:] = -100.0
    _, log_std = actor._dist(torch.zeros(4, 3))
    assert torch.all(log_std == LOG_STD_MIN)


def test_actor_log_prob_agrees_with_forward(actor):
    torch.manual_seed(1)
    obs = torch.randn(256, 3)
    a, logp = actor(obs)
    torch.testing.assert_close(actor.log_prob(obs, a), logp, rtol=1e-4, atol=2e-4)
    # in float64 the two agree tightly
    actor64 = copy.deepcopy(actor).double()
    obs64 = obs.double()
    a64, logp64 = actor64(obs64)
    torch.testing.assert_close(actor64.log_prob(obs64, a64), logp64, rtol=1e-8, atol=1e-8)


def test_actor_log_prob_matches_torch_distributions(actor):
    actor = actor.double()
    torch.manual_seed(2)
    obs = torch.randn(64, 3, dtype=torch.float64)
    a, logp = actor(obs)
    out = actor.trunk(obs)
    mu, log_std = out[:, :2], out[:, 2:].clamp(LOG_STD_MIN, LOG_STD_MAX)
    dist = TransformedDistribution(
        Normal(mu, log_std.exp()),
        [TanhTransform(cache_size=1), AffineTransform(torch.tensor([0.0, 1.0], dtype=torch.float64),
                                                      torch.tensor([3.0, 1.0], dtype=torch.float64))],
    )
    reference = dist.log_prob(a).sum(-1)
    torch.testing.assert_close(logp, reference, rtol=1e-6, atol=1e-6)
    torch.testing.assert_close(actor.log_prob(obs, a), reference, rtol=1e-6, atol=1e-6)
    # and by hand: Gaussian density of u minus log|d a/d u| = log(scale (1 - tanh(u)^2))
    u = torch.atanh((a - torch.tensor([0.0, 1.0], dtype=torch.float64)) / torch.tensor([3.0, 1.0],
                                                                                          dtype=torch.float64))
    hand = (Normal(mu, log_std.exp()).log_prob(u) - torch.log(1 - torch.tanh(u) ** 2)
            - torch.log(torch.tensor([3.0, 1.0], dtype=torch.float64))).sum(-1)
    torch.testing.assert_close(logp, hand, rtol=1e-6, atol=1e-6)


def test_actor_log_prob_is_a_density_1d():
    # A 1-D policy on [0, 2]: integrating pi(a|s) over the box gives 1.
    torch.manual_seed(0)
    actor = SquashedGaussianActor(2, 1, [0.0], [2.0], hidden=(8,)).double()
    obs = torch.zeros(1, 2, dtype=torch.float64)
    grid = torch.linspace(1e-6, 2 - 1e-6, 20001, dtype=torch.float64)
    dens = actor.log_prob(obs.expand(len(grid), 2), grid[:, None]).exp()
    assert abs(torch.trapezoid(dens, grid).item() - 1.0) < 1e-3


def test_actor_reparameterised_gradients(actor):
    obs = torch.randn(8, 3)
    a, logp = actor(obs)
    (a.sum() + logp.sum()).backward()
    assert all(p.grad is not None and torch.isfinite(p.grad).all() for p in actor.parameters())


def test_deterministic_actor():
    torch.manual_seed(0)
    actor = DeterministicActor(3, 2, LOW, HIGH, hidden=(16,))
    obs = torch.randn(100, 3) * 10
    a = actor(obs)
    assert a.shape == (100, 2)
    assert (a >= torch.tensor(LOW)).all() and (a <= torch.tensor(HIGH)).all()
    expected = torch.tensor([3.0, 1.0]) * torch.tanh(actor.trunk(obs)) + torch.tensor([0.0, 1.0])
    torch.testing.assert_close(a, expected)


def _params(m):
    return [p.detach().clone() for p in m.parameters()]


def test_polyak_update():
    torch.manual_seed(0)
    source, target = TwinQ(3, 1, (8,)), TwinQ(3, 1, (8,))
    s0, t0 = _params(source), _params(target)
    assert not all(torch.equal(a, b) for a, b in zip(s0, t0))

    polyak_update(target, source, 0.0)
    for p, t in zip(target.parameters(), t0):
        assert torch.equal(p, t)

    polyak_update(target, source, 0.5)
    for p, s, t in zip(target.parameters(), s0, t0):
        torch.testing.assert_close(p, 0.5 * (s + t))

    polyak_update(target, source, 1.0)
    for p, s in zip(target.parameters(), s0):
        torch.testing.assert_close(p, s)
    # the source is never modified
    for p, s in zip(source.parameters(), s0):
        assert torch.equal(p, s)


def test_polyak_update_small_tau():
    torch.manual_seed(0)
    source, target = nn.Linear(3, 2), nn.Linear(3, 2)
    s0, t0 = _params(source), _params(target)
    polyak_update(target, source, 0.005)
    for p, s, t in zip(target.parameters(), s0, t0):
        torch.testing.assert_close(p, 0.995 * t + 0.005 * s)


def test_actor_log_prob_finite_at_box_edges(actor):
    # expert actions may sit exactly on the bounds (AIRL scores them): the log-prob must stay finite
    obs = torch.zeros(4, 3)
    edges = torch.tensor([[-3.0, 0.0], [3.0, 2.0], [-3.0, 2.0], [0.0, 1.0]])
    logp = actor.log_prob(obs, edges)
    assert logp.shape == (4,) and torch.isfinite(logp).all()
    assert (logp[:3] < logp[3]).all()  # the edges are far less likely than the centre


def test_twin_q_first_is_the_first_member_alone():
    import torch

    from dacairl.nets import TwinQ

    torch.manual_seed(0)
    q = TwinQ(5, 2, (16, 16))
    obs, act = torch.randn(7, 5), torch.randn(7, 2)
    assert q.first(obs, act).shape == (7,)
    torch.testing.assert_close(q.first(obs, act), q(obs, act)[0], rtol=1e-5, atol=1e-6)
    # gradients w.r.t. the action agree too (TD3's actor step differentiates through Q_1)
    a1, a2 = act.clone().requires_grad_(), act.clone().requires_grad_()
    q.first(obs, a1).sum().backward()
    q(obs, a2)[0].sum().backward()
    torch.testing.assert_close(a1.grad, a2.grad, rtol=1e-5, atol=1e-6)
