"""Expert presets, cards and the shipped experts."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dacairl import expert as expert_paths
from dacairl.learners import expert as expert_mod
from dacairl.envs import env_info
from dacairl.evaluate import EVAL_SEED_BASE, evaluate, train_reset_seed
from dacairl.learners.offpolicy import train_off_policy
from dacairl.learners.run import RunConfig, seed_everything
from dacairl.learners.replay import ReplayBuffer
from dacairl.learners.sac import SAC, SACConfig


def test_presets_cover_every_env_with_its_target_return():
    targets = {env: p.target_return for env, p in expert_mod.EXPERT_PRESETS.items()}
    assert targets == {"BipedalWalker-v3": 300.0, "Hopper-v5": 2500.0, "InvertedPendulum-v5": 1000.0}


def test_card_seeds_are_disjoint_from_training_and_selection_seeds():
    card = set(range(expert_paths.CARD_SEED_BASE, expert_paths.CARD_SEED_BASE + 1000))
    selection = set(range(EVAL_SEED_BASE, EVAL_SEED_BASE + 1000))
    training = {train_reset_seed(seed, ep) for seed in (*range(30), 10**6, 2**31) for ep in range(5000)}
    assert not card & selection and not card & training and not selection & training


@pytest.fixture
def tiny_run(tmp_path):
    seed_everything(0)
    cfg = SACConfig(hidden=(16, 16), batch_size=32, buffer_size=1000, learning_starts=50)
    agent = SAC(4, 1, [-3.0], [3.0], cfg)
    run = RunConfig(env_id="InvertedPendulum-v5", total_steps=120, eval_every=60, eval_episodes=2,
                    log_every=60, checkpoint_every=0)
    train_off_policy(agent, run, ReplayBuffer(4, 1, 1000), run_dir=tmp_path / "run", progress=False)
    return tmp_path / "run"


def test_make_card_installs_policy_and_card(tiny_run, tmp_path, monkeypatch):
    monkeypatch.setattr(expert_paths, "EXPERTS_DIR", tmp_path / "experts")
    card = expert_mod.make_card("InvertedPendulum-v5", tiny_run, episodes=3)
    assert (tmp_path / "experts" / "InvertedPendulum-v5.pt").exists()
    on_disk = json.loads((tmp_path / "experts" / "InvertedPendulum-v5.json").read_text())
    assert on_disk["evaluation"]["returns"] == card["evaluation"]["returns"]
    for key in ("env_id", "steps_trained", "steps_selected", "seed", "train_commit", "wall_time_s", "config",
                "eval_history", "meets_target", "training_complete"):
        assert key in card
    assert card["steps_trained"] == 120 and card["training_complete"] is True
    assert card["eval_history"]["step"] == [60, 120]
    assert card["evaluation"]["episodes"] == 3
    assert card["meets_target"] is (card["evaluation"]["return_mean"] >= 1000.0)


def test_missing_expert_names_the_command_to_train_it(tmp_path, monkeypatch):
    monkeypatch.setattr(expert_paths, "EXPERTS_DIR", tmp_path)
    with pytest.raises(FileNotFoundError, match="expert train --env Hopper-v5"):
        expert_paths.load_expert("Hopper-v5")


@pytest.mark.parametrize("env_id", ["InvertedPendulum-v5", "Hopper-v5", "BipedalWalker-v3"])
def test_shipped_expert_card_matches_its_policy(env_id):
    """The shipped policy, on the card's episodes, still shows what its card says, on any CPU.

    A rollout of Hopper or BipedalWalker is chaotic: the last bits of a matrix product, which differ between
    CPUs' kernels and thread counts, change single episodes (by up to 410 on Hopper, an Intel card replayed on
    an AMD CPU). So the mean return and length are compared within 3 % (Hopper's card: 3 standard errors of
    its mean), and what does not move: the target met or missed, and where the card's expert never falls, it
    falls in at most 2 of its episodes here (replayed with MKL's conditional-numerical-reproducibility mode and 2
    threads, 1 of 100 BipedalWalker card episodes fell: a chaotic rollout can tip, the walker does not).
    """
    card = expert_paths.load_card(env_id)
    recorded = card["evaluation"]
    policy = expert_paths.load_expert(env_id)
    ev = evaluate(policy, env_id, episodes=recorded["episodes"], seed=expert_paths.CARD_SEED_BASE)
    assert len(ev.returns) == len(recorded["returns"]) == recorded["episodes"]
    assert ev.mean == pytest.approx(recorded["return_mean"], rel=0.03)
    assert ev.mean_length == pytest.approx(recorded["length_mean"], rel=0.03)
    assert (ev.mean >= card["target_return"]) is card["meets_target"]
    if recorded["length_mean"] == env_info(env_id).max_episode_steps:  # every card episode lasts: none falls
        assert ev.lengths == [env_info(env_id).max_episode_steps] * recorded["episodes"]
    if env_id == "BipedalWalker-v3" and recorded["return_min"] >= card["target_return"]:  # a fall ends at -100
        falls = sum(r == -100.0 for r in ev.final_rewards)
        assert falls <= max(2, recorded["episodes"] // 50), f"{falls} of {recorded['episodes']} episodes fell"
        assert np.median(ev.returns) >= card["target_return"]
