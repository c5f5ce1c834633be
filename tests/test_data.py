"""Tests of dacairl.data: collection (exact size, seeds, ends of episodes), the file format and its
checks (the optional source array included), subsample, take_episodes, concatenate and the
absorbing-state view."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest
import torch

from dacairl.data import (
    ARRAY_NAMES,
    DATA_SEED_BASE,
    FORMAT_VERSION,
    SEED_LIMIT,
    SOURCE_DAC,
    SOURCE_EXPERT,
    TransitionDataset,
    collect_dataset,
    collect_expert_dataset,
    concatenate,
    load_dataset,
    reset_seed,
    subsample,
    take_episodes,
    to_absorbing,
)
from dacairl.envs import env_info
from dacairl.nets import SquashedGaussianActor
from dacairl.policy import save_policy

ENV = "InvertedPendulum-v5"  # short, cheap episodes; the pole has fallen when |angle| > 0.2
SIZE = 500


def balance(obs: np.ndarray) -> np.ndarray:
    """A hand-tuned linear controller that keeps the pendulum up: every episode hits the time limit."""
    return np.clip(obs @ np.array([1.0, 10.0, 1.0, 1.0]), -3.0, 3.0)[:, None]


def wobble(obs: np.ndarray) -> np.ndarray:
    """A controller that holds the pole for a few hundred steps, then drops it: varied episode lengths."""
    return np.clip(obs @ np.array([0.0, 10.0, 0.0, 1.0]), -3.0, 3.0)[:, None]


@pytest.fixture(scope="module")
def policy_path(tmp_path_factory):
    """An untrained tanh-Gaussian actor saved as a policy file (its pole falls after a few steps)."""
    torch.manual_seed(0)
    info = env_info(ENV)
    hidden = (8, 8)
    actor = SquashedGaussianActor(info.obs_dim, info.act_dim, [-3.0], [3.0], hidden)
    path = tmp_path_factory.mktemp("policy") / "untrained.pt"
    save_policy(path, actor, kind="gaussian", obs_dim=info.obs_dim, act_dim=info.act_dim, hidden=hidden,
                low=[-3.0], high=[3.0], meta={"env_id": ENV, "steps": 0})
    return path


def collect(policy_path, size=SIZE, seed=0, n_envs=4):
    return collect_expert_dataset(ENV, size, seed=seed, policy_path=policy_path, n_envs=n_envs,
                                  progress=False)


@pytest.fixture(scope="module")
def ds(policy_path) -> TransitionDataset:
    """500 transitions of the untrained policy (shared: tests must not modify it)."""
    return collect(policy_path)


def assert_same_arrays(a: TransitionDataset, b: TransitionDataset) -> None:
    for name in ARRAY_NAMES:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


def episode_ends(d: TransitionDataset) -> np.ndarray:
    """Mask of each episode's last transition."""
    return np.append(d.episode_ids[1:] != d.episode_ids[:-1], True)


# ---------------------------------------------------------------------------------------------
# Collection
# ---------------------------------------------------------------------------------------------


def test_collect_shapes_dtypes_and_exact_size(ds):
    n = SIZE
    assert len(ds) == n and ds.meta["size"] == n
    expected = {"obs": ((n, 4), np.float32), "actions": ((n, 1), np.float32),
                "next_obs": ((n, 4), np.float32),
                "rewards": ((n,), np.float32), "terminated": ((n,), np.bool_), "truncated": ((n,), np.bool_),
                "episode_ids": ((n,), np.int64)}
    for name, (shape, dtype) in expected.items():
        assert getattr(ds, name).shape == shape, name
        assert getattr(ds, name).dtype == dtype, name
    assert np.all(np.abs(ds.actions) <= 3.0)
    assert ds.meta["env_id"] == ENV and ds.meta["seed"] == 0 and ds.meta["format_version"] == FORMAT_VERSION
    assert ds.meta["policy"]["kind"] == "gaussian" and ds.meta["policy"]["meta"]["env_id"] == ENV
    assert "commit" in ds.meta["provenance"]


@pytest.mark.parametrize("size, n_envs", [(1, 8), (3, 8), (9, 2)])
def test_collect_tiny_sizes_are_exact(policy_path, size, n_envs):
    assert len(collect(policy_path, size=size, n_envs=n_envs)) == size


def test_episode_ids_and_true_terminations(ds):
    ids = ds.episode_ids
    assert ids[0] == 0 and set(np.diff(ids)) <= {0, 1}  # ordered, contiguous, numbered 0, 1, 2, ...
    same_episode = ids[1:] == ids[:-1]
    np.testing.assert_array_equal(ds.next_obs[:-1][same_episode], ds.obs[1:][same_episode])
    ends = episode_ends(ds)
    assert not np.any((ds.terminated | ds.truncated) & ~ends)
    # Every termination is a real fall of the pole; the untrained policy never lasts to the time limit.
    assert ds.terminated.sum() > 10
    assert np.all(np.abs(ds.next_obs[ds.terminated, 1]) > 0.2)
    assert np.all(np.abs(ds.next_obs[~ds.terminated, 1]) <= 0.2)


def test_cut_episode_ends_truncated_not_terminated(ds):
    # 500 transitions end inside an episode (the untrained policy's episodes all last 7 steps).
    last_id = int(ds.episode_ids[-1])
    assert ds.meta["cut_episodes"] == [last_id]
    assert ds.truncated[-1] and not ds.terminated[-1]
    assert ds.truncated.sum() == 1
    assert last_id not in ds.meta["complete_episodes"]
    assert len(ds.meta["episode_returns"]) == ds.num_episodes - 1 == int(ds.terminated.sum())


def test_time_limit_is_truncation_and_cut_is_listed():
    d = collect_dataset(balance, ENV, 2500, seed=0, n_envs=2, progress=False)
    ends = np.flatnonzero(episode_ends(d))
    np.testing.assert_array_equal(ends, [999, 1999, 2499])
    assert not d.terminated.any() and d.truncated[ends].all()
    assert d.meta["cut_episodes"] == [2]  # episodes 0 and 1 hit the time limit: complete, not cut
    assert d.meta["complete_episodes"] == [0, 1] and d.meta["episode_lengths"] == [1000, 1000]
    assert d.summary()["return_mean"] == pytest.approx(1000.0)


def test_collection_steps_no_more_than_needed():
    calls = []

    def counting(obs):
        calls.append(len(obs))
        return balance(obs)

    d = collect_dataset(counting, ENV, 1500, n_envs=1, progress=False)
    assert len(calls) == 1500  # 1000 steps of episode 0, then episode 1 stops after 500
    assert set(calls) == {1} and d.meta["cut_episodes"] == [1]


def test_same_seed_same_dataset_other_seed_differs(policy_path, ds):
    assert_same_arrays(collect(policy_path), ds)
    other = collect(policy_path, seed=1)
    assert not np.allclose(other.obs, ds.obs)


def test_reset_seeds_follow_the_documented_rule(policy_path, ds):
    from dacairl.envs import make_env

    assert reset_seed(3, 7) == 30_000_000 + 3 * 1_000_000 + 7
    assert reset_seed(3, 7, base=5) == 5 + 3 * 1_000_000 + 7
    for episode in (0, 5):
        first = np.flatnonzero(ds.episode_ids == episode)[0]
        obs0, _ = make_env(ENV).reset(seed=reset_seed(0, episode))
        np.testing.assert_array_equal(ds.obs[first], obs0.astype(np.float32))
    with pytest.raises(ValueError, match=r"seed must be in \[0, 1000000\)"):
        reset_seed(SEED_LIMIT, 0)
    with pytest.raises(ValueError, match="too many episodes"):
        reset_seed(0, 1_000_000)


def test_collect_with_another_seed_base():
    from dacairl.envs import make_env

    d = collect_dataset(balance, ENV, 10, seed=2, n_envs=1, progress=False, seed_base=7_000)
    obs0, _ = make_env(ENV).reset(seed=7_000 + 2 * 1_000_000)
    np.testing.assert_array_equal(d.obs[0], obs0.astype(np.float32))
    assert d.meta["reset_seeds"] == "7000 + seed * 1000000 + episode_id"
    assert collect_dataset(balance, ENV, 10, n_envs=1, progress=False).meta["reset_seeds"].startswith(
        str(DATA_SEED_BASE))


def test_smaller_collection_is_a_prefix_and_n_envs_only_rounds(policy_path, ds):
    # Bit for bit: the policy sees a full batch of n_envs observations at every step, also when fewer
    # environments are still running, so its rounding cannot depend on the dataset size.
    for n_envs in (4, 8):
        small, big = collect(policy_path, size=123, n_envs=n_envs), collect(policy_path, n_envs=n_envs)
        for name in ("obs", "actions", "next_obs", "rewards", "episode_ids"):
            np.testing.assert_array_equal(getattr(small, name), getattr(big, name)[:123], err_msg=name)
    one_env = collect(policy_path, n_envs=1)
    for name in ("episode_ids", "terminated", "truncated"):
        np.testing.assert_array_equal(getattr(one_env, name), getattr(ds, name), err_msg=name)
    np.testing.assert_allclose(one_env.obs, ds.obs, atol=1e-5)


def test_collect_rejects_bad_arguments(policy_path, tmp_path):
    with pytest.raises(ValueError, match="size"):
        collect(policy_path, size=0)
    with pytest.raises(ValueError, match="seed"):
        collect(policy_path, seed=-1)
    with pytest.raises(ValueError, match="seed must be in"):
        collect(policy_path, seed=SEED_LIMIT)
    with pytest.raises(ValueError, match="InvertedPendulum-v5, not Hopper-v5"):
        collect_expert_dataset("Hopper-v5", 10, policy_path=policy_path, progress=False)


# ---------------------------------------------------------------------------------------------
# Files and their checks
# ---------------------------------------------------------------------------------------------


def test_save_load_round_trip(ds, tmp_path):
    path = ds.save(tmp_path / "data.npz")
    assert path == tmp_path / "data.npz" and [p.name for p in tmp_path.iterdir()] == ["data.npz"]
    back = load_dataset(path, env_id=ENV)
    assert_same_arrays(back, ds)
    assert back.meta == json.loads(json.dumps(ds.meta))
    with np.load(path, allow_pickle=False) as npz:  # the format needs no pickle
        assert set(npz.files) == set(ARRAY_NAMES) | {"meta"}
        assert npz["meta"].dtype == np.uint8


def rewrite(ds: TransitionDataset, path, **changes) -> None:
    """Write ``ds`` as a .npz with some arrays (or ``meta`` as a dict) replaced, or removed with None."""
    contents = {**ds.arrays(), "meta": ds.meta}
    contents.update(changes)
    contents = {k: v for k, v in contents.items() if v is not None}
    contents["meta"] = np.frombuffer(json.dumps(contents["meta"]).encode(), dtype=np.uint8)
    np.savez(path, **contents)


def test_load_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="no such dataset file"):
        load_dataset(tmp_path / "nope.npz")


def test_load_random_bytes(tmp_path):
    path = tmp_path / "junk.npz"
    path.write_bytes(np.random.default_rng(0).bytes(4096))
    with pytest.raises(ValueError, match=r"junk\.npz is not a readable dataset file"):
        load_dataset(path)


@pytest.mark.parametrize("keep", [0.3, 0.9])
def test_load_truncated_file(ds, tmp_path, keep):
    good = ds.save(tmp_path / "good.npz").read_bytes()
    path = tmp_path / "half.npz"
    path.write_bytes(good[: int(len(good) * keep)])
    with pytest.raises(ValueError, match=r"half\.npz is not a readable dataset file"):
        load_dataset(path)


def test_load_corrupted_bytes_always_give_a_clear_error(ds, tmp_path):
    small = subsample(ds, 100)
    good = small.save(tmp_path / "good.npz").read_bytes()
    rng = np.random.default_rng(0)
    path = tmp_path / "bad.npz"
    errors = 0
    for _ in range(400):  # overwrite a random stretch of the file with random bytes
        start, n = int(rng.integers(len(good) - 32)), int(rng.integers(1, 32))
        path.write_bytes(good[:start] + rng.bytes(n) + good[start + n:])
        try:
            back = load_dataset(path)
        except ValueError as exc:
            assert "bad.npz" in str(exc)
            errors += 1
        else:  # bytes the zip format does not check (e.g. timestamps): the data must be intact
            assert_same_arrays(back, small)
    assert errors >= 300


def test_load_single_npy_array(tmp_path):
    path = tmp_path / "one.npz"
    with open(path, "wb") as f:
        np.save(f, np.zeros(3))
    with pytest.raises(ValueError, match="not an .npz archive"):
        load_dataset(path)


def test_load_npz_without_meta(tmp_path):
    np.savez(tmp_path / "plain.npz", obs=np.zeros((2, 4), np.float32))
    with pytest.raises(ValueError, match="no 'meta' array"):
        load_dataset(tmp_path / "plain.npz")


def test_source_defaults_to_expert(ds):
    assert ds.source.dtype == np.uint8 and ds.source.shape == (SIZE,) and not ds.source.any()
    assert ds.summary()["sources"] == {"expert": SIZE, "dac": 0}


def test_file_without_source_loads_as_all_expert(ds, tmp_path):
    rewrite(ds, tmp_path / "old.npz", source=None)  # a file written before the source array existed
    with np.load(tmp_path / "old.npz") as npz:
        assert "source" not in npz.files
    back = load_dataset(tmp_path / "old.npz", ENV)
    assert_same_arrays(back, ds)
    np.testing.assert_array_equal(back.source, np.zeros(SIZE, np.uint8))


def with_source(d: TransitionDataset, source: np.ndarray) -> TransitionDataset:
    return TransitionDataset(**{**d.arrays(), "source": source}, meta=d.meta)


def test_source_round_trips(ds, tmp_path):
    tags = np.where(ds.episode_ids % 2 == 1, SOURCE_DAC, SOURCE_EXPERT).astype(np.uint8)
    tagged = with_source(ds, tags)
    back = load_dataset(tagged.save(tmp_path / "t.npz"), ENV)
    np.testing.assert_array_equal(back.source, tags)
    assert back.summary()["sources"] == {"expert": int((tags == 0).sum()), "dac": int((tags == 1).sum())}


def test_load_bad_source(ds, tmp_path):
    rewrite(ds, tmp_path / "d.npz", source=np.zeros(SIZE, np.int64))
    with pytest.raises(ValueError, match=r"d\.npz: array 'source' has dtype int64, expected uint8"):
        load_dataset(tmp_path / "d.npz")
    rewrite(ds, tmp_path / "d.npz", source=np.full(SIZE, 2, np.uint8))
    with pytest.raises(ValueError, match=r"d\.npz: array 'source' holds 2; its values are 0 \(expert\), "
                                         r"1 \(dac\)"):
        load_dataset(tmp_path / "d.npz")
    mixed = np.zeros(SIZE, np.uint8)
    mixed[1] = 1  # the first episode starts as the expert's and goes on as DAC's
    rewrite(ds, tmp_path / "d.npz", source=mixed)
    with pytest.raises(ValueError, match="'source' changes inside an episode"):
        load_dataset(tmp_path / "d.npz")
    rewrite(ds, tmp_path / "d.npz", source=np.zeros(SIZE - 1, np.uint8))
    with pytest.raises(ValueError, match="'source' has 499 rows"):
        load_dataset(tmp_path / "d.npz")


def test_load_missing_array(ds, tmp_path):
    rewrite(ds, tmp_path / "d.npz", truncated=None)
    with pytest.raises(ValueError, match=r"d\.npz: missing array\(s\) truncated"):
        load_dataset(tmp_path / "d.npz")


def test_load_wrong_dtype(ds, tmp_path):
    rewrite(ds, tmp_path / "d.npz", obs=ds.obs.astype(np.float64))
    with pytest.raises(ValueError, match=r"d\.npz: array 'obs' has dtype float64, expected float32"):
        load_dataset(tmp_path / "d.npz")


def test_load_shape_inconsistent_with_env(ds, tmp_path):
    rewrite(ds, tmp_path / "d.npz", actions=np.zeros((len(ds), 2), np.float32))
    with pytest.raises(ValueError, match=r"d\.npz: array 'actions' has shape \(500, 2\), "
                                         r"but InvertedPendulum-v5 has act_dim = 1"):
        load_dataset(tmp_path / "d.npz")


def test_load_inconsistent_lengths(ds, tmp_path):
    rewrite(ds, tmp_path / "d.npz", rewards=ds.rewards[:-1])
    with pytest.raises(ValueError, match=r"d\.npz: array 'rewards' has 499 rows but 'obs' has 500"):
        load_dataset(tmp_path / "d.npz")


@pytest.mark.parametrize("name", ["obs", "rewards"])
def test_load_nan(ds, tmp_path, name):
    bad = getattr(ds, name).copy()
    bad.flat[7] = np.nan
    rewrite(ds, tmp_path / "d.npz", **{name: bad})
    with pytest.raises(ValueError, match=rf"d\.npz: array '{name}' contains 1 NaN/inf"):
        load_dataset(tmp_path / "d.npz")


def test_load_inf(ds, tmp_path):
    bad = ds.next_obs.copy()
    bad[3, 2] = np.inf
    rewrite(ds, tmp_path / "d.npz", next_obs=bad)
    with pytest.raises(ValueError, match="'next_obs' contains 1 NaN/inf"):
        load_dataset(tmp_path / "d.npz")


def test_load_other_env(ds, tmp_path):
    path = ds.save(tmp_path / "d.npz")
    assert len(load_dataset(path)) == SIZE  # no env asked: fine
    with pytest.raises(ValueError, match=r"d\.npz holds data of 'InvertedPendulum-v5', not of 'Hopper-v5'"):
        load_dataset(path, env_id="Hopper-v5")


def test_load_meta_claims_another_env(ds, tmp_path):
    rewrite(ds, tmp_path / "d.npz", meta={**ds.meta, "env_id": "Hopper-v5"})
    with pytest.raises(ValueError, match="'obs' has shape \\(500, 4\\), but Hopper-v5 has obs_dim = 11"):
        load_dataset(tmp_path / "d.npz")


def test_load_unknown_format_version(ds, tmp_path):
    rewrite(ds, tmp_path / "d.npz", meta={**ds.meta, "format_version": FORMAT_VERSION + 1})
    with pytest.raises(ValueError, match=rf"d\.npz: unknown format version {FORMAT_VERSION + 1}"):
        load_dataset(tmp_path / "d.npz")


def test_load_not_a_dataset_meta(ds, tmp_path):
    rewrite(ds, tmp_path / "d.npz", meta={"format": "something-else"})
    with pytest.raises(ValueError, match="is not a dacairl dataset"):
        load_dataset(tmp_path / "d.npz")


def test_load_broken_episode_structure(ds, tmp_path):
    ids = ds.episode_ids[::-1].copy()
    rewrite(ds, tmp_path / "d.npz", episode_ids=ids)
    with pytest.raises(ValueError, match="non-decreasing"):
        load_dataset(tmp_path / "d.npz")
    flags = ds.terminated.copy()
    flags[np.flatnonzero(ds.terminated)[0]] = False  # an episode that just stops
    rewrite(ds, tmp_path / "d.npz", terminated=flags)
    with pytest.raises(ValueError, match="neither terminated nor truncated"):
        load_dataset(tmp_path / "d.npz")


def test_load_metadata_disagreeing_with_arrays(ds, tmp_path):
    rewards = ds.rewards.copy()
    rewards[0] += 5.0
    rewrite(ds, tmp_path / "d.npz", rewards=rewards)  # the stored episode returns no longer match
    with pytest.raises(ValueError, match="disagrees with the arrays"):
        load_dataset(tmp_path / "d.npz")


def test_save_is_atomic(ds, tmp_path, monkeypatch):
    path = ds.save(tmp_path / "d.npz")
    before = path.read_bytes()

    def crash(fd):  # the machine dies after the bytes are written, before the file is replaced
        raise KeyboardInterrupt

    monkeypatch.setattr(os, "fsync", crash)
    with pytest.raises(KeyboardInterrupt):
        subsample(ds, 100).save(path)
    assert path.read_bytes() == before and [p.name for p in tmp_path.iterdir()] == ["d.npz"]


# ---------------------------------------------------------------------------------------------
# Summary, subsample, concatenate, absorbing states
# ---------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def varied() -> TransitionDataset:
    """Episodes of a few hundred steps, each of a different length."""
    return collect_dataset(wobble, ENV, 3000, seed=0, n_envs=4, progress=False)


def test_summary(varied):
    s = varied.summary()
    lengths = np.unique(varied.episode_ids, return_counts=True)[1]
    assert s["size"] == 3000 and s["episodes"] == len(lengths) and s["complete_episodes"] == len(lengths) - 1
    assert s["length_mean"] == pytest.approx(lengths[:-1].mean())
    assert s["return_mean"] == pytest.approx(lengths[:-1].mean() - 1)  # reward 1 per step, 0 on the fall
    assert s["return_min"] <= s["return_mean"] <= s["return_max"] and s["return_std"] > 0
    assert len(s["obs_mean"]) == 4 and len(s["action_std"]) == 1
    json.dumps(s)


def test_subsample_prefix_equals_a_smaller_collection(varied):
    sub = subsample(varied, 1234)
    assert_same_arrays(sub, collect_dataset(wobble, ENV, 1234, seed=0, n_envs=4, progress=False))
    assert sub.meta["subsample"] == {"from_size": 3000, "size": 1234, "seed": None, "whole_episodes": True}


def test_subsample_random_whole_episodes(varied):
    sub = subsample(varied, 700, seed=1)
    assert len(sub) == 700
    assert np.all(np.diff(sub.episode_ids) >= 0)
    ids, counts = np.unique(sub.episode_ids, return_counts=True)
    full = dict(zip(*np.unique(varied.episode_ids, return_counts=True)))
    shortened = [int(i) for i, c in zip(ids, counts) if c < full[i]]
    assert len(shortened) == 1  # all but the last drawn episode are whole; that one is cut to fit
    assert ids.tolist() != list(range(len(ids)))  # drawn at random, not the first episodes
    for i, c in zip(ids, counts):  # each kept episode is the start of the original one
        np.testing.assert_array_equal(sub.obs[sub.episode_ids == i], varied.obs[varied.episode_ids == i][:c])
    already_cut = set(varied.meta["cut_episodes"]) & set(ids.tolist())
    assert sub.meta["cut_episodes"] == sorted(already_cut | set(shortened))
    last = np.flatnonzero(sub.episode_ids == shortened[0])[-1]
    assert sub.truncated[last] and not sub.terminated[last]
    assert_same_arrays(subsample(varied, 700, seed=1), sub)
    assert not np.array_equal(subsample(varied, 700, seed=2).episode_ids, sub.episode_ids)


def test_subsample_individual_transitions(varied):
    sub = subsample(varied, 300, seed=0, whole_episodes=False)
    assert len(sub) == 300 and sub.meta["layout"] == "transitions"
    assert sub.summary()["complete_episodes"] == 0
    assert np.isnan(sub.summary()["return_mean"])
    assert sub.num_episodes > 5  # spread over the episodes, not one block
    with pytest.raises(ValueError, match="layout 'transitions'"):
        subsample(sub, 10)
    with pytest.raises(ValueError, match="subsample size"):
        subsample(varied, 3001)


def test_take_episodes_in_a_given_order(varied):
    ids, lengths = np.unique(varied.episode_ids, return_counts=True)
    order = [int(ids[3]), int(ids[0]), int(ids[5])]
    size = int(lengths[3] + lengths[0]) + 10
    taken = take_episodes(varied, order, size)
    assert len(taken) == size and np.unique(taken.episode_ids).tolist() == sorted(order)
    for i in order[:2]:  # whole episodes, unchanged
        np.testing.assert_array_equal(taken.obs[taken.episode_ids == i], varied.obs[varied.episode_ids == i])
    assert (taken.episode_ids == order[2]).sum() == 10 and taken.meta["cut_episodes"] == [order[2]]
    assert taken.truncated[-1] and not taken.terminated[-1]
    with pytest.raises(ValueError, match="not in the dataset"):
        take_episodes(varied, [10_000], 5)
    with pytest.raises(ValueError, match="an episode twice"):
        take_episodes(varied, order + order[:1], 5)
    with pytest.raises(ValueError, match="size must be in"):
        take_episodes(varied, order[:1], int(lengths[3]) + 1)


def test_subsample_and_concatenate_keep_source(varied, ds):
    tags = (varied.episode_ids % 2).astype(np.uint8)
    tagged = with_source(varied, tags)
    for sub in (subsample(tagged, 700, seed=1), subsample(tagged, 300, seed=0, whole_episodes=False),
                subsample(tagged, 1234)):
        np.testing.assert_array_equal(sub.source, sub.episode_ids % 2)
    both = concatenate([ds, tagged], meta={"note": "kept"})
    np.testing.assert_array_equal(both.source, np.concatenate([ds.source, tags]))
    assert both.meta["note"] == "kept"


def test_subsampled_dataset_round_trips(varied, tmp_path):
    for sub in (subsample(varied, 700, seed=1), subsample(varied, 300, seed=0, whole_episodes=False)):
        assert_same_arrays(load_dataset(sub.save(tmp_path / "s.npz"), ENV), sub)


def test_concatenate(ds, varied):
    both = concatenate([ds, varied])
    assert len(both) == len(ds) + len(varied)
    offset = int(ds.episode_ids.max()) + 1
    np.testing.assert_array_equal(both.episode_ids[len(ds):], varied.episode_ids + offset)
    assert both.num_episodes == ds.num_episodes + varied.num_episodes
    shifted_cuts = [c + offset for c in varied.meta["cut_episodes"]]
    assert both.meta["cut_episodes"] == ds.meta["cut_episodes"] + shifted_cuts
    assert [s["episode_id_offset"] for s in both.meta["sources"]] == [0, offset]
    complete = [d.summary()["complete_episodes"] for d in (ds, varied)]
    assert both.summary()["complete_episodes"] == sum(complete)
    np.testing.assert_array_equal(both.obs[: len(ds)], ds.obs)


def test_concatenate_requires_one_env(ds):
    hopper = TransitionDataset(
        obs=np.zeros((1, 11), np.float32), actions=np.zeros((1, 3), np.float32),
        next_obs=np.zeros((1, 11), np.float32), rewards=np.zeros(1, np.float32),
        terminated=np.array([True]), truncated=np.array([False]), episode_ids=np.zeros(1, np.int64),
        meta={"env_id": "Hopper-v5"},
    )
    with pytest.raises(ValueError, match="different envs"):
        concatenate([ds, hopper])
    with pytest.raises(ValueError, match="no datasets"):
        concatenate([])


def test_to_absorbing_adds_one_transition_per_termination(ds):
    wrapped = to_absorbing(ds)
    k = int(ds.terminated.sum())
    assert len(wrapped.obs) == len(ds) + k and wrapped.is_absorbing.sum() == k
    assert wrapped.obs.shape[1] == 5
    # the cut episode's last transition (truncated) leads to an ordinary state, not the absorbing one
    assert wrapped.next_obs[len(ds) - 1, -1] == 0.0
    assert np.all(wrapped.next_obs[: len(ds)][ds.terminated, -1] == 1.0)


def test_to_absorbing_of_time_limited_episodes_adds_nothing():
    d = collect_dataset(balance, ENV, 1500, seed=0, n_envs=2, progress=False)
    assert len(to_absorbing(d).obs) == 1500
