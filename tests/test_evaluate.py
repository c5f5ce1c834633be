"""Tests of dacairl.evaluate: the evaluation protocol and EvalResult."""

from __future__ import annotations

import numpy as np
import pytest

from dacairl.envs import HARDCORE_SEEDS
from dacairl.evaluate import EVAL_SEED_BASE, EvalResult, evaluate, evaluate_hardcore_seeds
from dacairl.policy import load_policy

ENV = "InvertedPendulum-v5"


def zero_policy(obs):
    assert obs.ndim == 2 and obs.shape[1] == 4 and obs.dtype == np.float32
    return np.zeros((len(obs), 1), dtype=np.float32)


class Recorder:
    """An ``act(obs, deterministic)`` policy that records its calls."""

    def __init__(self, value=0.0):
        self.calls, self.value = [], value

    def act(self, obs, deterministic=True):
        self.calls.append((obs.shape, deterministic))
        return np.full((len(obs), 1), self.value, dtype=np.float32)


def test_constant_policy_is_deterministic():
    r1 = evaluate(zero_policy, ENV, episodes=3, seed=0)
    r2 = evaluate(zero_policy, ENV, episodes=3, seed=0)
    assert isinstance(r1, EvalResult)
    assert r1.returns == r2.returns and r1.lengths == r2.lengths
    assert r1.seeds == [0, 1, 2]
    assert len(r1.returns) == len(r1.lengths) == 3
    assert all(isinstance(n, int) and n > 0 for n in r1.lengths)
    # InvertedPendulum-v5 pays 1 per step that does not end the episode: a fall scores length - 1
    assert all(n < 1000 for n in r1.lengths)
    np.testing.assert_allclose(r1.returns, np.array(r1.lengths) - 1.0)
    assert r1.env_id == ENV and r1.hardcore is False


def test_default_seeds_and_episode_count():
    r = evaluate(zero_policy, ENV, episodes=4)
    assert r.seeds == [EVAL_SEED_BASE + i for i in range(4)]
    assert len(r.returns) == 4


def test_explicit_seeds_override_episodes():
    r = evaluate(zero_policy, ENV, episodes=10, seeds=[5, 7])
    assert r.seeds == [5, 7] and len(r.returns) == 2
    # episode i with seed s is the same episode as a one-episode evaluation with seed s
    assert r.returns[0] == evaluate(zero_policy, ENV, episodes=1, seed=5).returns[0]
    assert r.lengths[1] == evaluate(zero_policy, ENV, seeds=[7]).lengths[0]
    # lockstep batching does not change results: episodes 1.. of seed=0 equal seeds [1, 2]
    assert evaluate(zero_policy, ENV, episodes=3, seed=0).returns[1:] == evaluate(zero_policy, ENV,
                                                                                  seeds=[1, 2]).returns
    assert evaluate(zero_policy, ENV, episodes=0, seeds=[3]).seeds == [3]  # episodes ignored with seeds


def test_episodes_must_be_positive():
    for bad in (0, -1):
        with pytest.raises(ValueError, match="episodes must be >= 1"):
            evaluate(zero_policy, ENV, episodes=bad)


def test_act_interface_and_batching():
    rec = Recorder()
    r = evaluate(rec, ENV, episodes=3, seed=0)
    assert all(det is True for _, det in rec.calls)
    # one call per step, always on the full batch (finished episodes repeat their last observation)
    assert len(rec.calls) == max(r.lengths)
    assert all(shape == (3, 4) for shape, _ in rec.calls)
    rec2 = Recorder()
    evaluate(rec2, ENV, episodes=1, deterministic=False)
    assert all(det is False for _, det in rec2.calls)


def test_different_policies_differ():
    push = Recorder(3.0)
    r_push = evaluate(push, ENV, episodes=2, seed=0)
    r_zero = evaluate(zero_policy, ENV, episodes=2, seed=0)
    assert r_push.lengths != r_zero.lengths


def test_eval_result_statistics():
    r = EvalResult("X", False, [1, 2, 3], [1.0, 2.0, 6.0], [10, 20, 30])
    assert r.mean == pytest.approx(3.0)
    assert r.std == pytest.approx(np.std([1.0, 2.0, 6.0]))
    assert (r.min, r.max, r.mean_length) == (1.0, 6.0, 20.0)
    d = r.to_dict()
    assert {"env_id", "hardcore", "seeds", "returns", "lengths", "mean", "std", "min", "max", "mean_length"} <= set(d)
    assert "3 episodes" in str(r) and "normal" in str(r)


def test_with_saved_policy(small_policy_file):
    policy = load_policy(small_policy_file)
    r1 = evaluate(policy, ENV, episodes=2, seed=0)
    r2 = evaluate(policy, ENV, episodes=2, seed=0)
    assert r1.returns == r2.returns


def test_hardcore_only_for_bipedal_walker():
    with pytest.raises(ValueError, match="hardcore"):
        evaluate(zero_policy, ENV, hardcore=True, episodes=1)


def test_evaluate_hardcore_seeds():
    r = evaluate_hardcore_seeds(lambda obs: np.zeros((len(obs), 4), dtype=np.float32))
    assert r.hardcore is True and r.env_id == "BipedalWalker-v3"
    assert r.seeds == list(HARDCORE_SEEDS)
    assert len(r.returns) == 4
    assert "hardcore" in str(r)
    # standing still, the walker's hull falls onto the ground: -100 for the fall, long before the limit
    assert all(ret < -50 for ret in r.returns) and all(n < 1600 for n in r.lengths)


def test_each_episode_records_how_far_it_got_and_whether_it_fell():
    """Distance, fall and course share tell standing, falling and walking apart where returns alone cannot."""
    from dacairl.expert import load_expert

    walker = evaluate(load_expert("BipedalWalker-v3"), "BipedalWalker-v3", episodes=1)
    assert walker.fell == [False] and walker.course_shares == [1.0] and walker.distances[0] > 80
    assert walker.fall_rate == 0.0
    limp = evaluate(lambda o: np.zeros((len(o), 4)), "BipedalWalker-v3", episodes=2)
    assert limp.fell == [True, True] and limp.fall_rate == 1.0
    assert all(0.0 <= s < 0.1 for s in limp.course_shares) and all(d < 10 for d in limp.distances)
    hopper = evaluate(lambda o: np.zeros((len(o), 3)), "Hopper-v5", episodes=1)
    assert hopper.course_shares == [] and len(hopper.distances) == 1 and hopper.fell == [True]


def test_an_eval_result_without_the_newer_fields_still_reads():
    """Records written before distances and falls were recorded load with them unknown (None)."""
    old = EvalResult("BipedalWalker-v3", False, [1], [10.0], [100], [0.0])
    assert old.fall_rate is None and old.mean_distance is None and "fell" not in str(old)


def test_each_training_evaluation_logs_how_its_episodes_ended():
    """A training run's periodic evaluation logs falls, distance and course share beside the return, on both
    terrains: a progress record (a run still training) then tells standing from falling too."""
    from dacairl.learners.run import RunConfig, evaluation_row

    limp = lambda o: np.zeros((len(o), 4), dtype=np.float32)  # noqa: E731 - falls within a few dozen steps
    row, record = evaluation_row(limp, RunConfig(env_id="BipedalWalker-v3", eval_episodes=2, eval_hardcore=True))
    assert row["eval/fall_rate"] == 1.0 and row["eval/hardcore_fall_rate"] == 1.0
    assert row["eval/distance_mean"] == pytest.approx(np.mean(record["distances"]))
    assert row["eval/course_share"] == pytest.approx(np.mean(record["course_shares"]))
    hardcore = record["hardcore"]
    assert row["eval/hardcore_distance_mean"] == pytest.approx(np.mean(hardcore["distances"]))
    assert row["eval/hardcore_course_share"] == pytest.approx(np.mean(hardcore["course_shares"]))
    assert row["eval/hardcore_length_mean"] == np.mean(hardcore["lengths"]) < 1600
    pendulum, _ = evaluation_row(zero_policy, RunConfig(env_id=ENV, eval_episodes=1))
    assert pendulum["eval/fall_rate"] == 1.0 and "eval/distance_mean" in pendulum
    assert not any("course_share" in key or "hardcore" in key for key in pendulum)  # neither has a course
