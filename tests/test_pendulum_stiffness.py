"""Tests of benchmarks/pendulum_stiffness.py: its feedback fit and sign-flip share measure a controller as
they say (the numbers docs/findings/live-lessons.md quotes rest on them)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "pendulum_stiffness.py"


@pytest.fixture(scope="module")
def stiffness():
    spec = importlib.util.spec_from_file_location("pendulum_stiffness", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_feedback_fit_recovers_a_linear_law(stiffness):
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(200, 4))
    k, c = np.array([1.5, 40.0, 3.0, -2.0]), 0.25
    gains, offset, r2 = stiffness.feedback_fit(obs, obs @ k + c)
    np.testing.assert_allclose(gains, k, atol=1e-9)
    assert offset == pytest.approx(c) and r2 == pytest.approx(1.0)
    noisy = obs @ k + c + rng.normal(scale=20.0, size=200)
    assert stiffness.feedback_fit(obs, noisy)[2] < 0.9  # noise the law does not explain lowers R^2


def test_sign_flip_share(stiffness):
    assert stiffness.sign_flip_share(np.array([1.0, -1.0, 1.0, -1.0])) == 1.0
    assert stiffness.sign_flip_share(np.array([0.5, 0.2, 0.9])) == 0.0
    assert stiffness.sign_flip_share(np.array([1.0, 1.0, -1.0, -1.0])) == pytest.approx(1 / 3)
    assert stiffness.sign_flip_share(np.array([2.0])) == 0.0


def test_measure_reads_the_policy_it_rolls_out(stiffness):
    """A linear controller's own gains come back from its episodes, on either motor (MuJoCo clamps the
    control to its range; the fit reads the actions the policy chose)."""
    k, c = np.array([1.0, 10.0, 1.0, 1.0]), 0.1

    def linear(obs, deterministic=True):
        return np.array([obs @ k + c])

    for gain in (1.0, 0.5):
        row = stiffness.measure(linear, gain, n=2)
        np.testing.assert_allclose(row["K"], k, rtol=1e-6, atol=1e-6)
        assert row["offset"] == pytest.approx(c) and row["r2"] == pytest.approx(1.0)
        assert row["gain"] == gain and 0.0 <= row["sign_flips"] <= 1.0


def test_episodes_run_on_the_motor_asked_for(stiffness):
    """The same controller from the same reset moves the cart half as hard on the half-gain motor."""
    def push(obs, deterministic=True):
        return np.array([1.0])

    full, _, _ = stiffness.episodes(push, 1.0, n=1)
    half, _, _ = stiffness.episodes(push, 0.5, n=1)
    np.testing.assert_array_equal(full[0], half[0])  # the same reset
    steps = min(len(full), len(half), 5)
    moved = lambda obs: np.abs(obs[1:steps, 2] - obs[0, 2])  # the cart's change of velocity
    assert np.all(moved(half) < moved(full))
