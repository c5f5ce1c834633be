"""Shared test set-up: one torch thread (tests stay light beside training runs) and small saved
policies for the policy / CLI tests. Quick mode and headless rendering are set in the root conftest."""

from __future__ import annotations

import pytest
import torch

torch.set_num_threads(1)


@pytest.fixture(autouse=True)
def _one_thread():
    torch.set_num_threads(1)
    yield


def make_small_policy_file(path, kind="gaussian", env_id="InvertedPendulum-v5", absorbing=False, hidden=(8, 8),
                           seed=0, low=None, high=None, obs_mean=None, obs_std=None):
    """Save a tiny randomly initialised actor for ``env_id`` as a policy file; returns (path, actor)."""
    from dacairl.envs import env_info
    from dacairl.policy import ACTORS, save_policy

    info = env_info(env_id)
    if low is None:
        low = [-3.0] * info.act_dim if env_id == "InvertedPendulum-v5" else [-1.0] * info.act_dim
    if high is None:
        high = [-x for x in low]
    torch.manual_seed(seed)
    in_dim = info.obs_dim + (1 if absorbing else 0)
    actor = ACTORS[kind](in_dim, info.act_dim, low, high, hidden)
    save_policy(path, actor, kind=kind, obs_dim=info.obs_dim, act_dim=info.act_dim, hidden=hidden,
                low=low, high=high, absorbing=absorbing, obs_mean=obs_mean, obs_std=obs_std,
                meta={"env_id": env_id, "steps": 0, "seed": seed})
    return path, actor


@pytest.fixture
def small_policy_file(tmp_path):
    path, _ = make_small_policy_file(tmp_path / "policy.pt")
    return path


@pytest.fixture
def policy_factory(tmp_path):
    """``policy_factory(name="p.pt", **kwargs) -> (path, actor)``: see ``make_small_policy_file``."""

    def factory(name="p.pt", **kwargs):
        return make_small_policy_file(tmp_path / name, **kwargs)

    return factory


@pytest.fixture(scope="session")
def expert():
    """2,000 InvertedPendulum-v5 transitions of the shipped expert (two 1,000-step episodes: it never falls)."""
    from dacairl.data import collect_expert_dataset

    return collect_expert_dataset("InvertedPendulum-v5", 2000, progress=False)


@pytest.fixture(scope="session")
def falling():
    """301 InvertedPendulum-v5 transitions of a policy that always pushes right: 100 falls, then a cut episode."""
    import numpy as np

    from dacairl.data import collect_dataset

    push_right = lambda o: np.full((len(o), 1), 3.0, np.float32)  # noqa: E731
    return collect_dataset(push_right, "InvertedPendulum-v5", 301, n_envs=2, progress=False)
