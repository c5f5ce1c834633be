"""Per-lesson controls: each toy is right (hand computations, reference formulas) and redraws fast."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dacairl.ui import lessons as L

#: A guard against a gross regression, on this process's CPU time: a redraw takes about 0.5-1.5 s of CPU on the
#: project's 2-core machine (the largest penalty weight trains longest), up to about twice that while both cores
#: are busy with other work; the printed times are the measurement, not this limit.
REDRAW_LIMIT_S = 4.0


# ---- gradient penalty -----------------------------------------------------------------------------


def test_penalty_bounds_the_input_gradient():
    off, on = L.train_toy_discriminator(0.0), L.train_toy_discriminator(10.0)
    for toy in (off, on):  # both separate the blobs
        assert toy.expert_acc >= 0.95 and toy.policy_acc >= 0.95
    assert on.grad_norm.max() < 2.0  # the penalty holds ||grad|| near 1 ...
    assert off.grad_norm.max() > 5.0  # ... without it the logit becomes a steep step
    assert on.grad_norm.max() < 0.25 * off.grad_norm.max()


def test_toy_discriminator_is_deterministic_and_leaves_the_global_rng():
    import torch

    state = torch.random.get_rng_state()
    a = L.train_toy_discriminator.__wrapped__(1.0, steps=20)
    b = L.train_toy_discriminator.__wrapped__(1.0, steps=20)
    assert np.array_equal(a.prob, b.prob)
    assert torch.equal(torch.random.get_rng_state(), state)


# ---- absorbing states -----------------------------------------------------------------------------


def test_chain_values_match_a_hand_computation():
    # one state, gamma 1/2, r_walk 1, r_fall 0, r_absorbing -1
    kw = dict(gamma=0.5, r_walk=1.0, r_fall=0.0, r_absorbing=-1.0)
    v = L.chain_values(1, shift=0.0, absorbing=False, **kw)
    assert v.q[0] == pytest.approx([1.0, 0.0]) and v.terminal_value == 0.0
    v = L.chain_values(1, shift=0.0, absorbing=True, **kw)  # V(s_a) = -1 / (1 - 1/2) = -2
    assert v.terminal_value == pytest.approx(-2.0)
    assert v.q[0] == pytest.approx([1.0 + 0.5 * -2.0, 0.0 + 0.5 * -2.0])
    # two states: V(1) = max(1, 0) = 1, Q(0, walk) = 1 + 1/2 * 1 = 1.5
    v = L.chain_values(2, shift=0.0, absorbing=False, **kw)
    assert v.v == pytest.approx([1.5, 1.0])
    # shift -2: walk pays -1, fall -2; V(1) = -1, Q(0, walk) = -1 + 1/2 (-1) = -1.5, Q(0, fall) = -2
    v = L.chain_values(2, shift=-2.0, absorbing=False, **kw)
    assert v.q == pytest.approx(np.array([[-1.5, -2.0], [-1.0, -2.0]]))


def test_termination_and_survival_bias_without_the_absorbing_state_only():
    kw = dict(n_states=8, gamma=0.95)
    # gamma 0.95, shift -3: walking pays -2.5, falling -4. The last state walks over the finish (-2.5 > -4),
    # so V(7) = -2.5 and Q(6, walk) = -2.5 + 0.95 (-2.5); every state before it falls
    v = L.chain_values(shift=-3.0, absorbing=False, **kw)
    assert v.q[:, L.FALL] == pytest.approx(np.full(8, -4.0))
    assert v.q[:, L.WALK] == pytest.approx([-2.5 + 0.95 * -4.0] * 6 + [-2.5 + 0.95 * -2.5, -2.5])
    assert list(v.greedy) == [L.FALL] * 7 + [L.WALK]  # Q(6, walk) = -4.875 < -4 too
    assert v.greedy[0] == L.FALL and L.chain_episode(v, 5) == ("fell", 1)
    # with s_a the constant shift moves every value alike: the same choice, the same margin, at every shift
    margins = [np.diff(L.chain_values(shift=b, absorbing=True, **kw).q[0])[0] for b in L.SHIFTS]
    assert np.allclose(margins, margins[0]) and margins[0] < 0  # walk - fall > 0 means fall - walk < 0
    assert all((L.chain_values(shift=b, absorbing=True, **kw).greedy == L.WALK).all() for b in L.SHIFTS)
    walking = L.chain_values(shift=-3.0, absorbing=True, **kw)
    assert L.chain_episode(walking, 5) == ("time limit", 5)
    assert L.chain_episode(walking, 20) == ("finished", 8)
    # without s_a the margin grows with the shift: a positive shift rewards living long whatever the reward
    plain = [np.diff(L.chain_values(shift=b, absorbing=False, **kw).q[0])[0] for b in L.SHIFTS]
    assert np.all(np.diff(plain) <= 1e-12) and plain[0] > 0 > plain[-1]


def test_chain_rejects_bad_settings():
    with pytest.raises(ValueError, match="gamma"):
        L.chain_values(gamma=1.0)
    with pytest.raises(ValueError, match="n_states"):
        L.chain_values(n_states=0)


# ---- alpha ------------------------------------------------------------------------------------------


def _reference_losses(means: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The two SAC actor losses written out in numpy: a = tanh(u), u = mean + std eps, log pi(a) = log N(u) -
    log(1 - tanh(u)^2) (the textbook form of the tanh correction)."""
    eps = L._noise().numpy()
    u = means[:, None] + L.POLICY_STD * eps
    a = np.tanh(u)
    logp = (-0.5 * eps ** 2 - math.log(L.POLICY_STD) - 0.5 * math.log(2 * math.pi)) - np.log(1 - np.tanh(u) ** 2)
    dac = (L.TEMP_DAC * logp + L.Q_DAC_CURVATURE * (a - L.Q_DAC_BEST) ** 2).mean(1)
    airl = (L.TEMP_AIRL * logp + L.Q_AIRL_CURVATURE * (a - L.Q_AIRL_BEST) ** 2).mean(1)
    return dac, airl


@pytest.mark.parametrize("alpha", [0.0, 0.5, 1.0])
def test_alpha_sum_is_the_mixed_loss(alpha):
    out = L.mixed_actor_losses(alpha)
    dac, airl = _reference_losses(L.MEANS)
    np.testing.assert_allclose(out["dac"], dac, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(out["airl"], airl, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(out["total"], alpha * dac + (1 - alpha) * airl, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(out["weighted_dac"] + out["weighted_airl"], out["total"])
    if alpha == 1.0:
        np.testing.assert_array_equal(out["total"], out["dac"])
    if alpha == 0.0:
        np.testing.assert_array_equal(out["total"], out["airl"])
    # the gradient at the current policy: a central difference of the reference
    h = 1e-5
    d_plus, a_plus = _reference_losses(np.array([L.CURRENT_MEAN + h]))
    d_minus, a_minus = _reference_losses(np.array([L.CURRENT_MEAN - h]))
    numeric = (alpha * (d_plus - d_minus) + (1 - alpha) * (a_plus - a_minus))[0] / (2 * h)
    assert out["gradient"] == pytest.approx(numeric, rel=1e-5)


def test_alpha_moves_the_policy_between_the_two_critics():
    best = [L.mixed_actor_losses(a)["best_mean"] for a in (0.0, 0.5, 1.0)]
    assert best[0] < best[1] < best[2]  # AIRL's critic prefers a < 0, DAC's a > 0
    assert L.mixed_actor_losses(1.0)["gradient"] < 0 < L.mixed_actor_losses(0.0)["gradient"]
    with pytest.raises(ValueError, match="alpha"):
        L.mixed_actor_losses(1.5)


# ---- the controls redraw fast ------------------------------------------------------------------------


@pytest.mark.parametrize("make, name, values", [
    (L.gradient_penalty_control, "lambda", L.PENALTY_WEIGHTS),
    (L.absorbing_control, "shift", (-3.0, 0.0, 3.0)),
    (L.absorbing_control, "absorbing", (True, False)),
    (L.alpha_control, "alpha", (0.0, 0.25, 0.5, 1.0)),
])
def test_controls_redraw_fast(make, name, values):
    control = make()
    times = []
    for value in values:
        control.controls[name].value = value
        assert control.figure.value[:8] == b"\x89PNG\r\n\x1a\n"
        assert "error" not in control.caption.value.lower() and control.caption.value
        times.append(control.last_redraw_cpu_s)
    print(f"\n{make.__name__} {name}: CPU time per redraw {', '.join(f'{t:.2f}' for t in times)} s "
          f"(wall of the last {control.last_redraw_s:.2f} s)")
    assert max(times) < REDRAW_LIMIT_S
