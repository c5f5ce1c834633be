"""Tests of dacairl.policy: the policy file format, load_policy's errors, Policy.act."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import dacairl
from dacairl.policy import FORMAT, Policy, load_policy, save_policy


def test_round_trip_identical_actions(policy_factory):
    path, actor = policy_factory()
    policy = load_policy(path)
    assert isinstance(policy, Policy) and isinstance(dacairl.load_policy(path), Policy)
    assert policy.kind == "gaussian" and policy.obs_dim == 4 and policy.act_dim == 1
    assert policy.env_id == "InvertedPendulum-v5" and policy.meta["seed"] == 0
    obs = np.random.default_rng(0).normal(size=(16, 4)).astype(np.float32)
    with torch.no_grad():
        expected, _ = actor(torch.from_numpy(obs), deterministic=True)
    np.testing.assert_array_equal(policy.act(obs), expected.numpy())
    np.testing.assert_array_equal(policy(obs), policy.act(obs, deterministic=True))
    for k, v in actor.state_dict().items():
        assert torch.equal(policy.actor.state_dict()[k], v)
    assert "InvertedPendulum-v5" in repr(policy)


def test_round_trip_deterministic_kind(policy_factory):
    path, actor = policy_factory(kind="deterministic", env_id="Hopper-v5")
    policy = load_policy(path)
    assert policy.kind == "deterministic"
    obs = np.random.default_rng(1).normal(size=(3, 11)).astype(np.float32)
    with torch.no_grad():
        np.testing.assert_array_equal(policy.act(obs), actor(torch.from_numpy(obs)).numpy())


def test_single_obs_and_batch_shapes(policy_factory):
    path, _ = policy_factory(env_id="BipedalWalker-v3")
    policy = load_policy(path)
    single = policy.act(np.zeros(24))
    assert single.shape == (4,) and single.dtype == np.float32
    batch = policy.act(np.zeros((7, 24)))
    assert batch.shape == (7, 4)
    np.testing.assert_allclose(batch[0], single, rtol=1e-6, atol=1e-7)
    # float64 and list inputs are accepted
    assert policy.act(np.zeros(24, dtype=np.float64).tolist()).shape == (4,)


@pytest.mark.parametrize("shape", [(3,), (5,), (2, 3), (2, 2, 4), ()])
def test_wrong_obs_shape_names_expected_shape(small_policy_file, shape):
    policy = load_policy(small_policy_file)
    with pytest.raises(ValueError) as exc:
        policy.act(np.zeros(shape))
    msg = str(exc.value)
    assert "(4,)" in msg and "(batch, 4)" in msg
    assert str(tuple(shape)) in msg


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_obs(small_policy_file, bad):
    policy = load_policy(small_policy_file)
    obs = np.zeros((3, 4))
    obs[1, 2] = bad
    with pytest.raises(ValueError, match="NaN or inf"):
        policy.act(obs)


def test_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="no such file"):
        load_policy(tmp_path / "nope.pt")


def test_corrupt_file(tmp_path):
    path = tmp_path / "garbage.pt"
    path.write_bytes(np.random.default_rng(0).bytes(4096))
    with pytest.raises(ValueError, match="not a readable dacairl"):
        load_policy(path)


def test_truncated_file(small_policy_file, tmp_path):
    data = small_policy_file.read_bytes()
    path = tmp_path / "truncated.pt"
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError, match="truncated.pt"):
        load_policy(path)
    path.write_bytes(b"")
    with pytest.raises(ValueError, match="not a readable"):
        load_policy(path)


def test_non_policy_torch_files(tmp_path):
    for i, obj in enumerate([{"weights": torch.zeros(3)}, torch.zeros(2), [1, 2], {"format": "other"}]):
        path = tmp_path / f"other{i}.pt"
        torch.save(obj, path)
        with pytest.raises(ValueError, match="not a dacairl policy file"):
            load_policy(path)


class _Arbitrary:
    """An arbitrary pickled object: weights_only loading must refuse it."""


def test_unsafe_pickle_rejected(tmp_path):
    path = tmp_path / "pickle.pt"
    torch.save({"format": FORMAT, "obj": _Arbitrary()}, path)
    with pytest.raises(ValueError, match="not a readable"):
        load_policy(path)


def test_inconsistent_policy_files(small_policy_file, tmp_path):
    payload = torch.load(small_policy_file, weights_only=True)
    bad_kind = dict(payload, kind="stochastic-ish")
    torch.save(bad_kind, tmp_path / "kind.pt")
    with pytest.raises(ValueError, match="unknown policy kind"):
        load_policy(tmp_path / "kind.pt")
    missing = {k: v for k, v in payload.items() if k != "hidden"}
    torch.save(missing, tmp_path / "missing.pt")
    with pytest.raises(ValueError, match="incomplete or inconsistent"):
        load_policy(tmp_path / "missing.pt")
    wrong_hidden = dict(payload, hidden=[16, 16])
    torch.save(wrong_hidden, tmp_path / "hidden.pt")
    with pytest.raises(ValueError, match="incomplete or inconsistent"):
        load_policy(tmp_path / "hidden.pt")


def test_save_policy_rejects_unknown_kind(tmp_path):
    from dacairl.nets import SquashedGaussianActor

    with pytest.raises(ValueError, match="kind"):
        save_policy(tmp_path / "x.pt", SquashedGaussianActor(4, 1, [-1], [1], (8,)), kind="ppo", obs_dim=4,
                    act_dim=1, hidden=(8,), low=[-1], high=[1])
    assert not (tmp_path / "x.pt").exists()


def test_deterministic_actor_refuses_stochastic(policy_factory):
    path, _ = policy_factory(kind="deterministic")
    policy = load_policy(path)
    with pytest.raises(ValueError, match="deterministic=True"):
        policy.act(np.zeros(4), deterministic=False)


def test_stochastic_actions_seeded(small_policy_file):
    policy = load_policy(small_policy_file)
    obs = np.zeros((50, 4))
    policy.seed(3)
    a1 = policy.act(obs, deterministic=False)
    policy.seed(3)
    a2 = policy.act(obs, deterministic=False)
    np.testing.assert_array_equal(a1, a2)
    assert a1.std() > 0  # actually stochastic
    assert not np.array_equal(a1, policy.act(obs, deterministic=False))
    # the global torch RNG is not consumed
    state = torch.get_rng_state()
    policy.act(obs, deterministic=False)
    assert torch.equal(state, torch.get_rng_state())


def test_absorbing_flag_appends_indicator(policy_factory):
    path, actor = policy_factory(absorbing=True)
    policy = load_policy(path)
    assert policy.absorbing and policy.obs_dim == 4
    assert policy.actor.trunk[0].in_features == 5
    obs = np.random.default_rng(0).normal(size=(6, 4)).astype(np.float32)
    t = policy.preprocess(obs)
    assert t.shape == (6, 5) and torch.all(t[:, -1] == 0)
    with torch.no_grad():
        expected, _ = actor(torch.cat([torch.from_numpy(obs), torch.zeros(6, 1)], -1), deterministic=True)
    np.testing.assert_array_equal(policy.act(obs), expected.numpy())
    assert policy.act(obs[0]).shape == (1,)
    with pytest.raises(ValueError):
        policy.act(np.zeros(5))  # the caller never passes the indicator


def test_observation_normalisation(policy_factory):
    mean, std = np.array([1.0, 2.0, 3.0, 4.0]), np.array([2.0, 2.0, 0.5, 1.0])
    path, actor = policy_factory(obs_mean=mean, obs_std=std)
    policy = load_policy(path)
    obs = np.array([[3.0, 2.0, 3.5, 100.0]])
    t = policy.preprocess(obs)
    torch.testing.assert_close(t, torch.tensor([[1.0, 0.0, 1.0, 10.0]]))  # clipped to +-10


def test_actions_within_bounds(policy_factory):
    low, high = [-0.5, 0.0, 1.0], [0.5, 2.0, 4.0]
    path, _ = policy_factory(env_id="Hopper-v5", low=low, high=high)
    policy = load_policy(path)
    obs = np.random.default_rng(0).normal(size=(200, 11)) * 100
    for det in (True, False):
        a = policy.act(obs, deterministic=det)
        assert a.shape == (200, 3)
        assert np.all(a >= np.array(low, np.float32)) and np.all(a <= np.array(high, np.float32))


def test_round_trip_diag_gaussian_kind(policy_factory):
    low, high = [-0.5, 0.0, 1.0], [0.5, 2.0, 4.0]
    path, actor = policy_factory(kind="diag_gaussian", env_id="Hopper-v5", low=low, high=high)
    policy = load_policy(path)
    assert policy.kind == "diag_gaussian"
    obs = np.random.default_rng(0).normal(size=(64, 11)).astype(np.float32)
    with torch.no_grad():
        mean = actor.mean_net(torch.from_numpy(obs)).numpy()
    # deterministic action = the Gaussian mean, clipped to the box
    np.testing.assert_allclose(policy.act(obs), np.clip(mean, low, high), rtol=1e-6, atol=1e-7)
    policy.seed(0)
    a = policy.act(obs, deterministic=False)
    assert np.all(a >= np.array(low, np.float32)) and np.all(a <= np.array(high, np.float32))
    assert not np.allclose(a, policy.act(obs))
