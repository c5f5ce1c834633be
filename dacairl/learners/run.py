"""The bookkeeping every training loop shares, on-policy (PPO) and off-policy (SAC, TD3 and the adversarial
trainers on them): what to train for (``RunConfig``), what a run returns (``TrainResult``), seeding,
evaluating the policy as training does, and a run folder's config.json, result.json and checkpoint step.
"""

from __future__ import annotations

import json
import random
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from dacairl.envs import HARDCORE_SEEDS, PhysicsShift, env_info
from dacairl.evaluate import EVAL_SEED_BASE, evaluate
from dacairl.io import atomic_write_json, provenance


@dataclass
class RunConfig:
    """What to train on and for how long; how often to evaluate, log and checkpoint."""

    env_id: str = "BipedalWalker-v3"
    """Environment id (see ``dacairl.envs.SUPPORTED_ENVS``)."""
    hardcore: bool = False
    """Train on BipedalWalker hardcore terrain (the paper trains on normal terrain)."""
    total_steps: int = 500_000
    """Environment steps to train for."""
    seed: int = 0
    """Seed of networks, replay sampling, exploration and training episodes."""
    eval_every: int = 20_000
    """Evaluate the deterministic policy every this many env steps (0: only at the end)."""
    eval_episodes: int = 10
    """Episodes per evaluation (seeds disjoint from training episodes); 0 disables evaluation."""
    eval_hardcore: bool = False
    """Also evaluate on the hardcore terrain seeds of the paper's Table 1 (BipedalWalker only)."""
    shift: PhysicsShift | None = None
    """MuJoCo envs: train and evaluate under this change of the model's physics (``dacairl.envs.PhysicsShift``)."""
    fixed_horizon: bool = False
    """Hopper-v5: training episodes go on after a fall, to the time limit (``make_env(fixed_horizon=True)``);
    evaluations keep the task's terminations."""
    eval_shift: PhysicsShift | None = None
    """MuJoCo envs: also evaluate under this change of physics, the minutes-scale domain shift (``eval/shifted_*``)."""
    checkpoint_every: int = 25_000
    """Write a resumable checkpoint every this many env steps (needs a run directory)."""
    log_every: int = 1_000
    """Write a metrics row every this many env steps."""
    threads: int = 1
    """torch CPU threads (1 per process when running two processes on two cores)."""


@dataclass
class TrainResult:
    """What a training run returns."""

    steps: int
    wall_time_s: float
    history: list[dict[str, Any]]
    final_eval: dict[str, Any] | None = None
    best_eval_mean: float | None = None
    policy_path: str | None = None
    best_policy_path: str | None = None
    extra: dict[str, Any] = field(default_factory=dict)


def seed_everything(seed: int) -> None:
    """Seed Python's, NumPy's and torch's generators with ``seed`` (NumPy's modulo 2**32)."""
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)


class AgentPolicy:
    """Adapter: an agent's actor (off-policy or PPO) as ``act(obs_batch, deterministic)`` on raw env observations."""

    def __init__(self, agent: Any, absorbing: bool):
        self.agent, self.absorbing = agent, absorbing

    def act(self, obs: np.ndarray, deterministic: bool = True) -> np.ndarray:
        t = torch.as_tensor(np.asarray(obs, dtype=np.float32))
        if self.absorbing:
            t = torch.cat([t, torch.zeros(t.shape[:-1] + (1,))], dim=-1)
        return self.agent.act(t, deterministic=deterministic).numpy()


def evaluation_row(policy, run: RunConfig) -> tuple[dict[str, float], dict[str, Any]]:
    """Evaluate ``policy`` as the training loops do: ``eval/*`` metrics and the full result record.

    Normal terrain on ``run.eval_episodes`` evaluation seeds; with ``run.eval_hardcore`` (BipedalWalker)
    also the paper's four hardcore terrain seeds; with ``run.eval_shift`` (MuJoCo) also the same episode seeds
    under that change of physics.
    """
    ev = evaluate(policy, run.env_id, episodes=run.eval_episodes, seed=EVAL_SEED_BASE, shift=run.shift)
    row = {"eval/return_mean": ev.mean, "eval/return_std": ev.std, "eval/length_mean": ev.mean_length,
           **_outcome_metrics(ev, "eval/")}
    record = ev.to_dict()
    if run.eval_hardcore and env_info(run.env_id).has_hardcore:
        hc = evaluate(policy, run.env_id, hardcore=True, seeds=HARDCORE_SEEDS)
        row.update({"eval/hardcore_return_mean": hc.mean, "eval/hardcore_length_mean": hc.mean_length,
                    **_outcome_metrics(hc, "eval/hardcore_")})
        record["hardcore"] = hc.to_dict()
    if run.eval_shift is not None:
        sh = evaluate(policy, run.env_id, episodes=run.eval_episodes, seed=EVAL_SEED_BASE, shift=run.eval_shift)
        row["eval/shifted_return_mean"] = sh.mean
        record["shifted"] = {**sh.to_dict(), "shift": run.eval_shift.label()}
    return row, record


#: How an evaluation's episodes ended, beside the return (a walker that stands and one that falls can score
#: alike): each ``metrics.csv`` column (after ``eval/`` or ``eval/hardcore_``) and the summary key it holds in
#: a record's evaluation (``lab.results.episode_outcomes``).
OUTCOME_COLUMNS: dict[str, str] = {"length_mean": "mean_length", "fall_rate": "fall_rate",
                                   "distance_mean": "mean_distance", "course_share": "course_share"}


def _outcome_metrics(ev, prefix: str) -> dict[str, float]:
    """``<prefix>fall_rate``, ``<prefix>distance_mean`` and, on BipedalWalker, ``<prefix>course_share`` of an
    evaluation (the columns of ``OUTCOME_COLUMNS`` but the length, which the caller logs)."""
    row = {}
    if ev.fall_rate is not None:
        row[prefix + "fall_rate"] = ev.fall_rate
    if ev.mean_distance is not None:
        row[prefix + "distance_mean"] = ev.mean_distance
    if ev.course_shares:
        row[prefix + "course_share"] = float(np.mean(ev.course_shares))
    return row


def finish_run(run_dir: Path | None, algo: str, step: int, wall: float, history: list[dict[str, Any]],
               final_eval: dict[str, Any] | None, best_mean: float | None, policy_path: Path | None) -> TrainResult:
    """Write ``run_dir/result.json`` (if there is a run folder) and return the run's ``TrainResult``."""
    best_path = None
    if run_dir:
        best_path = run_dir / "policy_best.pt" if (run_dir / "policy_best.pt").exists() else None
        atomic_write_json(run_dir / "result.json", {
            "algo": algo, "steps": step, "wall_time_s": wall, "final_eval": final_eval,
            "best_eval_mean": best_mean, "provenance": provenance(),
        })
    return TrainResult(step, wall, history, final_eval, best_mean,
                       str(policy_path) if policy_path else None, str(best_path) if best_path else None)


def write_config(run_dir: Path, step: int, record: dict[str, Any]) -> None:
    """Write run_dir/config.json; a resumed run keeps the original record and appends a segment."""
    path = run_dir / "config.json"
    if step > 0 and path.exists():
        old = json.loads(path.read_text())
        old.setdefault("resumed", []).append({"at_step": step, "run": record["run"], "provenance": provenance()})
        atomic_write_json(path, old)
    else:
        atomic_write_json(path, {**record, "provenance": provenance()})


def checkpoint_step(run_dir: str | Path) -> int | None:
    """The env step of ``run_dir/checkpoint.pt``, where a resumed run goes on from (None: no checkpoint yet).

    The file is memory-mapped, so reading the step does not load the replay buffer it holds. An unreadable
    file raises ``ValueError``, as loading it to resume does."""
    path = Path(run_dir) / "checkpoint.pt"
    if not path.is_file():
        return None
    try:
        step = torch.load(path, map_location="cpu", weights_only=True, mmap=True)["step"]
    except Exception as exc:  # torch raises several types for truncated or foreign files
        raise ValueError(f"{path} is not a readable checkpoint ({type(exc).__name__}: {exc})") from None
    return int(step)
