"""Tests of benchmarks/termination_value.py: its learned f and r(s_a), read from a reward file, are the ones the
AIRL trainer computed (the numbers docs/findings/airl-tuning.md quotes rest on them)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import torch

from dacairl.algorithms.airl import AIRL, AIRLConfig
from dacairl.algorithms.airl_reward import load_reward
from dacairl.algorithms.discriminators import AIRLDiscriminatorConfig, DiscBatch
from dacairl.learners import PPOConfig, RunConfig

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "termination_value.py"


def load_script():
    spec = importlib.util.spec_from_file_location("termination_value", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_learned_f_and_the_absorbing_value_match_the_trainer(expert, tmp_path):
    tv = load_script()
    cfg = AIRLConfig(ppo=PPOConfig(n_steps=128, n_epochs=1, minibatch_size=64, hidden=(16, 16)),
                     disc=AIRLDiscriminatorConfig(reward_hidden=(16,), potential_hidden=(16,)),
                     disc_batch_size=64, disc_updates_per_round=2)
    trainer = AIRL(expert, cfg)
    trainer.train(RunConfig(env_id="InvertedPendulum-v5", total_steps=256, eval_every=0, eval_episodes=1),
                  run_dir=tmp_path, progress=False)
    reward = load_reward(tmp_path / "reward_g.pt")
    rows = slice(0, 32)
    obs, next_obs = expert.obs[rows], expert.next_obs[rows]
    terminated = np.zeros(32, dtype=np.float32)
    terminated[[3, 17]] = 1.0  # a termination's s' is s_a
    batch = DiscBatch(*(torch.as_tensor(x) for x in (obs, expert.actions[rows], next_obs, terminated)))
    with torch.no_grad():
        want = trainer.disc.f(trainer.prepare(batch)).numpy()
    got = tv.learned_f(reward, obs, next_obs, terminated)
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-5)
    assert not np.allclose(got, tv.learned_f(reward, obs, next_obs, np.zeros(32, dtype=np.float32)))
    np.testing.assert_allclose(tv.absorbing_value(reward), float(trainer.absorbing_reward()), rtol=1e-5, atol=1e-6)


def test_own_episodes_split_f_at_the_first_fall_and_go_on_only_with_fixed_horizon(tmp_path):
    """An untrained hopper falls at once: with fixed_horizon its episode runs to the time limit and f is split at
    the fall; without, the fall ends the episode and nothing comes after it."""
    from dacairl.data import collect_expert_dataset

    tv = load_script()
    cfg = AIRLConfig(ppo=PPOConfig(n_steps=128, n_epochs=1, minibatch_size=64, hidden=(16, 16)),
                     disc=AIRLDiscriminatorConfig(reward_hidden=(16,), potential_hidden=(16,)),
                     disc_batch_size=64, disc_updates_per_round=2)
    AIRL(collect_expert_dataset("Hopper-v5", 300, progress=False), cfg).train(
        RunConfig(env_id="Hopper-v5", total_steps=128, eval_every=0, eval_episodes=1), run_dir=tmp_path,
        progress=False)
    reward = load_reward(tmp_path / "reward_g.pt")
    mean, lengths, before, after, falls = tv.own_episodes(reward, tmp_path / "policy.pt", "Hopper-v5", 1)
    assert after is None and falls == lengths and lengths[0] < 1000 and before == mean
    mean, lengths, before, after, falls = tv.own_episodes(reward, tmp_path / "policy.pt", "Hopper-v5", 1,
                                                          fixed_horizon=True)
    assert lengths == [1000] and falls[0] < 1000 and after is not None
    n = falls[0]  # the first n steps count as before the fall, the other 1000 - n after it
    np.testing.assert_allclose(mean, (n * before + (1000 - n) * after) / 1000, rtol=1e-5)
