"""SAC experts: per-environment settings, training, and the expert card written beside each shipped policy.

The paper (section 6.1) trains "SAC ... in the normal BipedalWalker-v3 environment until
convergence" and records its deterministic rollouts as expert data. ``EXPERT_PRESETS`` holds the
settings this project used for each shipped expert; ``make_card`` evaluates a trained one and installs
it where ``dacairl.expert`` finds it.
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from dacairl.envs import env_info, make_env
from dacairl.evaluate import evaluate
from dacairl.expert import CARD_SEED_BASE, card_path, expert_path, safe_json
from dacairl.io import atomic_write_json, provenance, read_metrics, safe_torch_load
from dacairl.learners.offpolicy import train_off_policy
from dacairl.learners.replay import ReplayBuffer
from dacairl.learners.run import RunConfig, TrainResult, seed_everything
from dacairl.learners.sac import SAC, SACConfig
from dacairl.policy import load_policy


@dataclass(frozen=True)
class ExpertPreset:
    """How the expert of one environment is trained, and the return it must reach."""

    sac: SACConfig
    run: RunConfig
    target_return: float


EXPERT_PRESETS: dict[str, ExpertPreset] = {
    # rl-baselines3-zoo's BipedalWalker SAC setting (lr 7.3e-4, gamma 0.98, tau 0.02, 300k buffer),
    # with one gradient step per env step and 256x256 networks.
    "BipedalWalker-v3": ExpertPreset(
        SACConfig(actor_lr=7.3e-4, critic_lr=7.3e-4, temperature_lr=7.3e-4, gamma=0.98, tau=0.02,
                  buffer_size=300_000, learning_starts=10_000, compile=True),
        RunConfig(env_id="BipedalWalker-v3", total_steps=700_000, eval_every=20_000, eval_episodes=10),
        target_return=300.0,
    ),
    "Hopper-v5": ExpertPreset(
        SACConfig(buffer_size=1_000_000, learning_starts=10_000, compile=True),
        RunConfig(env_id="Hopper-v5", total_steps=500_000, eval_every=20_000, eval_episodes=10),
        target_return=2500.0,
    ),
    "InvertedPendulum-v5": ExpertPreset(
        SACConfig(buffer_size=100_000, learning_starts=1_000),
        RunConfig(env_id="InvertedPendulum-v5", total_steps=30_000, eval_every=2_500, eval_episodes=10),
        target_return=1000.0,
    ),
}


def train_expert(
    env_id: str,
    out_dir: str | Path,
    *,
    steps: int | None = None,
    seed: int = 0,
    threads: int = 1,
    resume: bool = False,
    progress: bool = True,
    overrides: dict[str, Any] | None = None,
) -> TrainResult:
    """Train the SAC expert of ``env_id`` into ``out_dir`` (resumable) with its preset settings."""
    info = env_info(env_id)
    if env_id not in EXPERT_PRESETS:
        raise ValueError(f"no expert preset for {env_id}")
    preset = EXPERT_PRESETS[env_id]
    run = replace(preset.run, seed=seed, threads=threads, **({"total_steps": steps} if steps else {}))
    sac_cfg = replace(preset.sac, **(overrides or {}))
    seed_everything(seed)
    env = make_env(env_id)
    low, high = env.action_space.low, env.action_space.high
    env.close()
    agent = SAC(info.obs_dim, info.act_dim, low, high, sac_cfg)
    buffer = ReplayBuffer(info.obs_dim, info.act_dim, sac_cfg.buffer_size)
    return train_off_policy(agent, run, buffer, run_dir=out_dir, resume=resume, progress=progress,
                            algo="sac-expert")


def make_card(
    env_id: str,
    run_dir: str | Path,
    *,
    episodes: int = 20,
    which: str = "best",
    install: bool = True,
) -> dict[str, Any]:
    """Evaluate a trained expert on card seeds and (optionally) install it in ``assets/experts/``.

    ``which`` is ``best`` (the checkpoint with the best training-time evaluation, on seeds distinct
    from the card's) or ``final``.
    """
    run_dir = Path(run_dir)
    src = run_dir / ("policy_best.pt" if which == "best" else "policy.pt")
    policy = load_policy(src)
    result = evaluate(policy, env_id, episodes=episodes, seed=CARD_SEED_BASE)
    config = safe_json(run_dir / "config.json")
    history = _eval_history(run_dir / "metrics.csv")
    train_result = safe_json(run_dir / "result.json")
    training_complete = bool(train_result)
    if not training_complete and (run_dir / "checkpoint.pt").exists():
        # A run stopped before its step budget (or still running): report what its checkpoint reached.
        # The metrics file runs ahead of the last checkpoint; take whichever got further.
        ckpt = safe_torch_load(run_dir / "checkpoint.pt")
        train_result = {"steps": int(ckpt["step"]), "wall_time_s": float(ckpt["wall_time_s"])}
        if (run_dir / "metrics.csv").exists():
            cols = read_metrics(run_dir / "metrics.csv")
            if cols.get("step") and cols["step"][-1] > train_result["steps"]:
                train_result = {"steps": int(cols["step"][-1]), "wall_time_s": float(cols["time/wall_s"][-1])}
    card = {
        "env_id": env_id,
        "algo": "SAC",
        "policy_file": f"{env_id}.pt",
        "selected": which,
        "steps_selected": policy.meta.get("steps"),
        "steps_trained": train_result.get("steps"),
        "training_complete": training_complete,
        "seed": config.get("run", {}).get("seed"),
        "train_commit": config.get("provenance", {}).get("commit"),
        "resumed": [{"at_step": r["at_step"], "commit": r["provenance"]["commit"], "threads": r["run"]["threads"]}
                    for r in config.get("resumed", [])],
        "wall_time_s": train_result.get("wall_time_s"),
        "train_machine": config.get("provenance", {}).get("machine"),
        "config": {"run": config.get("run"), "sac": config.get("learner")},
        "evaluation": {
            "episodes": episodes,
            "seeds": f"{CARD_SEED_BASE}..{CARD_SEED_BASE + episodes - 1}",
            "deterministic": True,
            "return_mean": result.mean,
            "return_std": result.std,
            "return_min": result.min,
            "return_max": result.max,
            "length_mean": result.mean_length,
            "returns": result.returns,
        },
        "eval_history": history,
        "target_return": EXPERT_PRESETS[env_id].target_return,
        "meets_target": bool(result.mean >= EXPERT_PRESETS[env_id].target_return - 1e-9),
        "card_provenance": provenance(),
    }
    if install:
        expert_path(env_id).parent.mkdir(parents=True, exist_ok=True)
        tmp = expert_path(env_id).with_suffix(".pt.tmp")
        shutil.copyfile(src, tmp)
        tmp.replace(expert_path(env_id))
        atomic_write_json(card_path(env_id), card)
    return card


def _eval_history(metrics_path: Path) -> dict[str, list[float]]:
    """Training-time evaluations (step, mean return) from a run's metrics.csv, for the card's curve."""
    if not metrics_path.exists():
        return {"step": [], "return_mean": []}
    cols = read_metrics(metrics_path)
    pairs = [(s, r) for s, r in zip(cols["step"], cols.get("eval/return_mean", [])) if r == r]
    return {"step": [int(s) for s, _ in pairs], "return_mean": [round(r, 2) for _, r in pairs]}


__all__ = ["ExpertPreset", "EXPERT_PRESETS", "train_expert", "make_card"]
