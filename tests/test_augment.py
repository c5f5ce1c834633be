"""Tests of dacairl.algorithms.augment: exactly m transitions, the expert part bit for bit, source tags, the
augmentation seed range, determinism, the discriminator filter (by score, never by reward) and errors."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest
import torch

from dacairl.algorithms.augment import AUGMENT_SEED_BASE, augment, episode_scores, load_dac_score, rank_episodes
from dacairl.algorithms.dac import DAC, DACConfig
from dacairl.data import (
    ARRAY_NAMES,
    EPISODES_PER_SEED,
    SEED_LIMIT,
    collect_dataset,
    load_dataset,
    reset_seed,
    subsample,
)
from dacairl.algorithms.discriminators import DACDiscriminatorConfig, DiscBatch
from dacairl.envs import make_env
from dacairl.evaluate import EVAL_SEED_BASE
from dacairl.learners import RunConfig, TD3Config
from dacairl.policy import ACTORS, load_policy, save_policy

ENV = "InvertedPendulum-v5"
N, M = 300, 1000


@pytest.fixture(scope="module")
def small_expert(expert):
    """The first 300 expert transitions: part of one 1,000-step episode, cut."""
    return subsample(expert, N)


def save_actor(path, kind="deterministic", env_id=ENV, seed=0):
    """An untrained 8x8 actor of ``kind`` with the absorbing indicator, saved as DAC exports its policy."""
    torch.manual_seed(seed)
    obs_dim, act_dim, bound = {ENV: (4, 1, 3.0), "Hopper-v5": (11, 3, 1.0)}[env_id]
    low, high = [-bound] * act_dim, [bound] * act_dim
    actor = ACTORS[kind](obs_dim + 1, act_dim, low, high, (8, 8))
    return save_policy(path, actor, kind=kind, obs_dim=obs_dim, act_dim=act_dim, hidden=(8, 8), low=low, high=high,
                       absorbing=True, meta={"env_id": env_id, "steps": 0, "seed": seed})


@pytest.fixture(scope="module")
def dac_policy(tmp_path_factory):
    """An untrained deterministic (TD3-like) actor, as DAC exports it: its pole falls within a few steps."""
    return load_policy(save_actor(tmp_path_factory.mktemp("dac") / "policy.pt"))


@pytest.fixture(scope="module")
def augmented(small_expert, dac_policy):
    return augment(small_expert, dac_policy, M, progress=False)


def pole_angle(obs: np.ndarray, actions: np.ndarray) -> np.ndarray:
    """A known per-transition score: |pole angle| (large just before a fall)."""
    return np.abs(obs[:, 1]).astype(np.float64)


class FakePolicy:
    """A duck-typed policy: ``act`` is ``fn``; for NaN and varied-episode cases."""

    kind, obs_dim, act_dim, meta = "deterministic", 4, 1, {"env_id": ENV}
    env_id = ENV

    def __init__(self, fn):
        self.fn = fn

    def act(self, obs, deterministic=True):
        return self.fn(obs)


def varied(obs: np.ndarray) -> np.ndarray:
    """Holds the pole for a while, then drops it: episodes of 80 to 200 steps. The shorter an episode, the
    larger its mean |pole angle| (the fall weighs more), so ``pole_angle`` ranks the short, low-return ones first."""
    return np.clip(obs @ np.array([-1.0, 5.0, 0.0, 0.5]), -3.0, 3.0)[:, None].astype(np.float32)


# ---- size, expert part, source tags ------------------------------------------------------------------

def test_exact_size_and_the_expert_part_bit_for_bit(small_expert, augmented):
    assert len(augmented) == M and augmented.meta["size"] == M
    for name in ARRAY_NAMES:
        np.testing.assert_array_equal(getattr(augmented, name)[:N], getattr(small_expert, name), err_msg=name)
    assert 0 in augmented.meta["cut_episodes"]  # the expert's own cut episode stays cut
    record = augmented.meta["augmentation"]
    assert (record["expert_size"], record["size"], record["dac_transitions"]) == (N, M, M - N)
    assert record["filter"] is None and record["deterministic"] is True


def test_source_tags(augmented):
    np.testing.assert_array_equal(augmented.source[:N], 0)
    np.testing.assert_array_equal(augmented.source[N:], 1)
    assert augmented.source.dtype == np.uint8
    assert augmented.summary()["sources"] == {"expert": N, "dac": M - N}


def test_dac_part_is_whole_episodes_then_one_cut(augmented):
    dac = slice(N, None)
    ids = augmented.episode_ids[dac]
    last = np.append(ids[1:] != ids[:-1], True)
    ends = augmented.terminated[dac] | augmented.truncated[dac]
    np.testing.assert_array_equal(ends, last)
    assert augmented.terminated[dac][last][:-1].all()  # the untrained actor drops the pole every episode
    assert augmented.truncated[-1] and not augmented.terminated[-1]  # the cut, not a fall
    assert int(ids[-1]) in augmented.meta["cut_episodes"]


def test_rollouts_reset_from_the_augmentation_seed_range(augmented, small_expert):
    ids = augmented.episode_ids
    offset = int(small_expert.episode_ids.max()) + 1
    for episode in (0, 3):
        first = np.flatnonzero(ids == offset + episode)[0]
        obs0, _ = make_env(ENV).reset(seed=AUGMENT_SEED_BASE + episode)
        np.testing.assert_array_equal(augmented.obs[first], obs0.astype(np.float32))
    seeded = augment(small_expert, FakePolicy(varied), N + 10, seed=2, progress=False)
    obs0, _ = make_env(ENV).reset(seed=AUGMENT_SEED_BASE + 2 * EPISODES_PER_SEED)
    np.testing.assert_array_equal(seeded.obs[N], obs0.astype(np.float32))
    # Above every other range: expert datasets end below it, evaluation/cards/training lie below 30M.
    assert reset_seed(SEED_LIMIT - 1, EPISODES_PER_SEED - 1) < AUGMENT_SEED_BASE
    assert EVAL_SEED_BASE < AUGMENT_SEED_BASE


def test_same_seed_same_data_other_seed_differs(small_expert, dac_policy, augmented):
    again = augment(small_expert, dac_policy, M, progress=False)
    for name in ARRAY_NAMES:
        np.testing.assert_array_equal(getattr(again, name), getattr(augmented, name), err_msg=name)
    other = augment(small_expert, dac_policy, M, seed=1, progress=False)
    assert not np.array_equal(other.obs[N:], augmented.obs[N:])
    np.testing.assert_array_equal(other.obs[:N], augmented.obs[:N])


def test_stochastic_rollouts_are_seeded(small_expert, tmp_path):
    path = save_actor(tmp_path / "sac.pt", kind="gaussian")
    runs = [augment(small_expert, load_policy(path), 500, deterministic=False, seed=s, progress=False)
            for s in (0, 0, 1)]
    np.testing.assert_array_equal(runs[0].actions, runs[1].actions)
    assert not np.array_equal(runs[0].actions[N:], runs[2].actions[N:])
    mean = augment(small_expert, load_policy(path), 500, progress=False)
    assert not np.array_equal(mean.actions[N:], runs[0].actions[N:])


def test_file_round_trip_keeps_source_and_record(augmented, tmp_path):
    back = load_dataset(augmented.save(tmp_path / "aug.npz"), env_id=ENV)
    for name in ARRAY_NAMES:
        np.testing.assert_array_equal(getattr(back, name), getattr(augmented, name), err_msg=name)
    assert back.meta["augmentation"] == json.loads(json.dumps(augmented.meta["augmentation"]))


def test_policy_file_path_is_accepted(small_expert, tmp_path):
    assert len(augment(small_expert, save_actor(tmp_path / "p.pt"), N + 50, progress=False)) == N + 50


# ---- the filter ------------------------------------------------------------------------------------------

def test_episode_scores_and_ranking_with_known_scores(augmented):
    rng = np.random.default_rng(0)
    values = rng.normal(size=len(augmented))
    ids, means = episode_scores(augmented, lambda obs, actions: values)
    for i, mean in zip(ids, means):
        assert mean == pytest.approx(values[augmented.episode_ids == i].mean())
    ranked, ranked_means = rank_episodes(augmented, lambda obs, actions: values)
    assert sorted(ranked.tolist()) == ids.tolist()
    assert np.all(np.diff(ranked_means) <= 0)
    assert ranked[0] == ids[np.argmax(means)]


def test_filter_keeps_the_best_scored_episodes(small_expert):
    k, need = 3, 700
    policy = FakePolicy(varied)
    kept = augment(small_expert, policy, N + need, score=pole_angle, oversample=k, progress=False)
    assert len(kept) == N + need and kept.summary()["sources"] == {"expert": N, "dac": need}
    # The pool the filter chose from: the same rollouts, collected directly.
    pool = collect_dataset(policy.act, ENV, k * need, n_envs=8, progress=False, seed_base=AUGMENT_SEED_BASE)
    means = {int(i): pole_angle(pool.obs[pool.episode_ids == i], None).mean() for i in np.unique(pool.episode_ids)}
    offset = int(small_expert.episode_ids.max()) + 1
    chosen = {int(i) - offset for i in np.unique(kept.episode_ids[N:])}
    dropped = set(means) - chosen
    assert dropped and min(means[i] for i in chosen) >= max(means[i] for i in dropped)
    for i in chosen:  # each kept episode is the start of the rolled-out one (the last kept may be cut)
        np.testing.assert_array_equal(kept.obs[kept.episode_ids == i + offset][:5], pool.obs[pool.episode_ids == i][:5])
    record = kept.meta["augmentation"]["filter"]
    assert record["oversample"] == k and record["rolled_out"] == k * need
    assert record["kept_episodes"] == len(chosen) and record["score_mean_kept"] >= record["score_mean_all"]
    np.testing.assert_array_equal(kept.obs[:N], small_expert.obs)


def test_filter_never_reads_rewards(small_expert, monkeypatch):
    """Ranking by |pole angle| prefers episodes that fall soon (low return): the filter is not a reward filter,
    and with the environment's rewards negated it keeps exactly the same transitions."""
    policy = FakePolicy(varied)
    seen = []

    def spy(obs, actions):
        seen.append((obs.shape, actions.shape))
        return pole_angle(obs, actions)

    kept = augment(small_expert, policy, N + 700, score=spy, oversample=3, progress=False)
    assert seen == [((2100, 4), (2100, 1))]  # observations and actions, nothing else
    dac = kept.episode_ids >= int(small_expert.episode_ids.max()) + 1
    pool = collect_dataset(policy.act, ENV, 2100, progress=False, seed_base=AUGMENT_SEED_BASE)
    returns = dict(zip(pool.meta["complete_episodes"], pool.meta["episode_returns"]))
    offset = int(small_expert.episode_ids.max()) + 1
    chosen = {int(i) - offset for i in np.unique(kept.episode_ids[dac])}
    kept_returns = [r for i, r in returns.items() if i in chosen]
    dropped_returns = [r for i, r in returns.items() if i not in chosen]
    assert np.mean(kept_returns) < np.mean(dropped_returns)  # a reward filter would do the opposite

    from dacairl import data

    monkeypatch.setattr(data, "make_env", lambda env_id: gym.wrappers.TransformReward(make_env(env_id), lambda r: -r))
    negated = augment(small_expert, policy, N + 700, score=pole_angle, oversample=3, progress=False)
    for name in ("obs", "actions", "next_obs", "episode_ids", "terminated", "truncated", "source"):
        np.testing.assert_array_equal(getattr(negated, name), getattr(kept, name), err_msg=name)
    np.testing.assert_array_equal(negated.rewards[dac], -kept.rewards[dac])


# ---- the DAC discriminator as the score ------------------------------------------------------------------

@pytest.fixture(scope="module")
def dac_run(expert, tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("dac-run")
    small = {"hidden": (16, 16), "learning_starts": 100, "batch_size": 32, "buffer_size": 2_000}
    config = DACConfig(td3=TD3Config(**small), disc=DACDiscriminatorConfig(hidden=(16,)), disc_batch_size=32)
    trainer = DAC(expert, config)
    trainer.train(RunConfig(env_id=ENV, total_steps=200, eval_every=0, eval_episodes=0), run_dir=run_dir,
                  progress=False)
    return trainer, run_dir


def test_load_dac_score_is_the_trained_discriminator_logit(dac_run, augmented):
    trainer, run_dir = dac_run
    score = load_dac_score(run_dir)
    assert score.env_id == ENV
    obs = torch.as_tensor(augmented.obs)
    wrapped = torch.cat([obs, torch.zeros(len(obs), 1)], dim=-1)
    actions = torch.as_tensor(augmented.actions)
    with torch.no_grad():
        expected = trainer.disc.logits(DiscBatch(wrapped, actions, wrapped, torch.zeros(len(obs))))
    np.testing.assert_allclose(score(augmented.obs, augmented.actions), expected.numpy(), rtol=1e-5, atol=1e-6)
    score.chunk = 7  # chunked scoring gives the same numbers
    np.testing.assert_allclose(score(augmented.obs, augmented.actions), expected.numpy(), rtol=1e-5, atol=1e-6)


def test_augment_with_the_dac_discriminator_and_policy(dac_run, small_expert):
    _, run_dir = dac_run
    kept = augment(small_expert, run_dir / "policy.pt", N + 200, score=load_dac_score(run_dir), oversample=2,
                   progress=False)
    assert len(kept) == N + 200 and kept.meta["augmentation"]["filter"]["rolled_out"] == 400


def test_load_dac_score_errors(tmp_path, expert):
    with pytest.raises(FileNotFoundError, match="not a run folder"):
        load_dac_score(tmp_path / "nothing")
    (tmp_path / "config.json").write_text(json.dumps({"algo": "airl", "run": {"env_id": ENV}}))
    with pytest.raises(ValueError, match="not of DAC"):
        load_dac_score(tmp_path)


# ---- errors ----------------------------------------------------------------------------------------------

def test_nothing_to_add(small_expert, dac_policy):
    for m in (N, N - 1):
        with pytest.raises(ValueError, match="nothing to add"):
            augment(small_expert, dac_policy, m, progress=False)


def test_wrong_env(small_expert, tmp_path):
    path = save_actor(tmp_path / "hopper.pt", env_id="Hopper-v5")
    with pytest.raises(ValueError, match="trained on Hopper-v5, but the expert data is of InvertedPendulum-v5"):
        augment(small_expert, load_policy(path), M, progress=False)


def test_nan_actions_and_nan_scores(small_expert, dac_policy):
    with pytest.raises(ValueError, match="NaN/inf actions"):
        augment(small_expert, FakePolicy(lambda o: np.full((len(o), 1), np.nan, np.float32)), M, progress=False)
    with pytest.raises(ValueError, match="NaN/inf value"):
        augment(small_expert, dac_policy, M, score=lambda o, a: np.full(len(o), np.nan), oversample=2,
                progress=False)
    with pytest.raises(ValueError, match="one value per transition"):
        augment(small_expert, dac_policy, M, score=lambda o, a: np.zeros(3), oversample=2, progress=False)


def test_filter_settings_must_agree(small_expert, dac_policy):
    with pytest.raises(ValueError, match="needs both a score and oversample"):
        augment(small_expert, dac_policy, M, score=pole_angle, progress=False)
    with pytest.raises(ValueError, match="needs both a score and oversample"):
        augment(small_expert, dac_policy, M, oversample=3, progress=False)
    with pytest.raises(ValueError, match="oversample must be >= 1"):
        augment(small_expert, dac_policy, M, score=pole_angle, oversample=0, progress=False)


def test_stochastic_rollouts_of_a_deterministic_policy(small_expert, dac_policy):
    with pytest.raises(ValueError, match="no stochastic actions"):
        augment(small_expert, dac_policy, M, deterministic=False, progress=False)
