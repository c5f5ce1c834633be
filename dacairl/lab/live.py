"""The labs' live runs: each lab's concept, learned on one core in a few minutes.

BipedalWalker needs hours of CPU before a policy walks, so the labs' live sections run on
InvertedPendulum-v5, where DAC, AIRL and DAC-regulated AIRL reach the expert in minutes
(docs/findings/live-lessons.md has the measurements). Its domain shift is a
change of the pendulum's physics (``dacairl.envs.PhysicsShift``): the motor's gear at half strength
(``SHIFT``), a pushing force the shipped expert never needed to learn. The paper-scale BipedalWalker results
stay in ``assets/results/`` and the labs show them beside the live runs.

| lesson | lab | what trains (``BUDGETS['lab']``) |
|---|---|---|
| ``dac-vs-airl``     | 02, 03 | DAC (TD3) from four expert episodes, AIRL (PPO) on the same data; evaluated with the motor as trained and at half gain |
| ``workflow``        | 04     | the DAC-AIRL workflow of ``dacairl.lab.pipeline``: a fifth of an expert episode, DAC, augmented data, AIRL on it and AIRL alone |
| ``alpha``           | 05     | DAC-regulated AIRL at alpha 0, 0.5 and 1 |
| ``reward-transfer`` | 07     | fresh PPO policies on the half-gain pendulum, each on one reward: AIRL's g, DAC's D, the env's |

Each lesson is a function ``(size, seed, out) -> record``: a JSON-ready dict with the learning curves, wall
times and provenance. ``python -m dacairl live LESSON --size lab --publish`` writes it to
``assets/results/live/LESSON.json`` (``LESSON-seedN.json`` for another seed), which the lab draws as "what the lab
size gives" (``load_live``) while its stored outputs come from the quick size that CI runs.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any, Callable

import numpy as np
import torch

from dacairl.algorithms.airl import AIRL, AIRLConfig
from dacairl.algorithms.airl_reward import load_reward
from dacairl.algorithms.augment import save_dac_discriminator
from dacairl.algorithms.dac import DAC, DACConfig
from dacairl.algorithms.discriminators import AIRLDiscriminatorConfig, DACDiscriminatorConfig
from dacairl.algorithms.mixed import Mixed, MixedConfig
from dacairl.algorithms.reward_transfer import load_transfer_reward, train_on_reward
from dacairl.data import collect_expert_dataset
from dacairl.envs import PhysicsShift
from dacairl.evaluate import EVAL_SEED_BASE, evaluate
from dacairl.expert import load_expert
from dacairl.io import atomic_write_bytes, atomic_write_json, provenance, read_metrics
from dacairl.lab.results import RESULTS_DIR
from dacairl.lab.pipeline import PipelineConfig, run_pipeline
from dacairl.learners import RunConfig, TrainResult
from dacairl.learners.ppo import PPOConfig
from dacairl.learners.sac import SACConfig
from dacairl.learners.td3 import TD3Config
from dacairl.policy import load_policy

LIVE_ENV = "InvertedPendulum-v5"
#: The live domain shift: the same pendulum, its motor's gear at half (the shipped expert falls within ~200 steps).
SHIFT = PhysicsShift(actuator_gain=0.5)
#: Motor gains of the shift curve (1.0: as trained).
GAINS: tuple[float, ...] = (1.0, 0.75, 0.5, 0.35, 0.25, 0.15)
#: The lessons, in the labs' order.
LESSONS: tuple[str, ...] = ("dac-vs-airl", "workflow", "alpha", "reward-transfer")
#: Where published live records live.
LIVE_DIR = RESULTS_DIR / "live"
#: The learned rewards of the published ``dac-vs-airl`` record, which lesson ``reward-transfer`` trains on.
SOURCE_FILES = {"airl": "airl-reward_g.pt", "dac": "dac-discriminator.pt"}


@dataclass(frozen=True)
class LiveBudget:
    """How much one live size trains."""

    expert_size: int
    """Expert transitions (1,000 = one episode of the pendulum's time limit)."""
    dac_steps: int
    """Env steps of DAC."""
    mixed_steps: int
    """Env steps of DAC-regulated AIRL, per alpha."""
    airl_steps: int
    """Env steps of AIRL (PPO) and of each reward-transfer policy."""
    eval_every: int
    """Env steps between evaluations (PPO evaluates after the rollout that crosses it)."""
    eval_episodes: int
    """Episodes per evaluation, with the motor as trained and under ``SHIFT``."""
    hidden: tuple[int, ...]
    """Hidden layers of the off-policy learners' actor and critics."""
    learning_starts: int
    """Uniformly random steps before an off-policy learner's first update."""
    ppo_n_steps: int
    """PPO's rollout length."""
    workflow_expert_size: int
    """The workflow's expert transitions (its point: DAC makes up for too few of them)."""
    workflow_augmented_size: int
    """The workflow's augmented data set size (expert plus DAC rollouts)."""
    workflow_dac_steps: int
    """Env steps of the workflow's DAC stage."""
    workflow_airl_steps: int
    """Env steps of each of the workflow's AIRL stages (DAC-AIRL and AIRL-only)."""
    shift_episodes: int
    """Episodes per motor gain of the shift curve."""


BUDGETS: dict[str, LiveBudget] = {
    # CI and nbval: seconds; learns nothing yet.
    "quick": LiveBudget(expert_size=1_000, dac_steps=600, mixed_steps=600, airl_steps=1_024, eval_every=300, eval_episodes=1,
                        hidden=(32, 32), learning_starts=200, ppo_n_steps=512, workflow_expert_size=200,
                        workflow_augmented_size=1_000, workflow_dac_steps=300, workflow_airl_steps=1_024,
                        shift_episodes=1),
    # A lab: each lesson in about 3 minutes of one core (the measured times are in assets/results/live/).
    "lab": LiveBudget(expert_size=4_000, dac_steps=22_000, mixed_steps=8_000, airl_steps=81_920, eval_every=2_000, eval_episodes=5,
                      hidden=(64, 64), learning_starts=1_000, ppo_n_steps=2_048, workflow_expert_size=200,
                      workflow_augmented_size=5_000, workflow_dac_steps=5_000, workflow_airl_steps=16_384,
                      shift_episodes=3),
}


def budget(size: str) -> LiveBudget:
    """``BUDGETS[size]``; an unknown size raises ``ValueError`` naming the known ones."""
    try:
        return BUDGETS[size]
    except KeyError:
        raise ValueError(f"unknown live size {size!r}; sizes: {', '.join(BUDGETS)}") from None


# ---- the algorithms at live size -------------------------------------------------------------------------

def dac_config(size: str) -> DACConfig:
    """DAC (TD3) at live size: 64x64 networks and minibatches of 128, which learn the pendulum in as many steps as
    256x256 does at a fraction of the cost per step, a target rate of 0.01, and the discriminator on every second
    env step on 256 + 256 rows (``disc_every``: the rows per env step of the reference's schedule at half its cost;
    docs/findings/live-lessons.md)."""
    b = budget(size)
    return DACConfig(td3=TD3Config(hidden=b.hidden, batch_size=128, learning_starts=b.learning_starts, tau=0.01),
                     disc=DACDiscriminatorConfig(hidden=b.hidden), disc_batch_size=256, disc_every=2)


def airl_config(size: str) -> AIRLConfig:
    """AIRL (PPO) at live size: the reference's 32x32 discriminator (inverse_rl ``relu_net``) and the reward
    ``log D - log(1 - D)`` (entropy weight 1), which learns the pendulum more reliably than the default 0.1
    (docs/findings/live-lessons.md)."""
    b = budget(size)
    return AIRLConfig(ppo=PPOConfig(n_steps=b.ppo_n_steps), entropy_weight=1.0,
                      disc=AIRLDiscriminatorConfig(reward_hidden=(32, 32), potential_hidden=(32, 32)))


def mixed_config(size: str, alpha: float) -> MixedConfig:
    """DAC-regulated AIRL (SAC) at live size, the mixing weight ``alpha``: 64x64 networks, minibatches of 256,
    TD3's learning rates (1e-3) and a target rate of 0.02, with which SAC learns the pendulum in a fraction of the
    steps it needs with its own 3e-4 and 0.005; both discriminators train on every second env step on 256 + 256
    rows (``disc_every``), the rows per env step of the reference's schedule at half its cost
    (docs/findings/live-lessons.md)."""
    b = budget(size)
    sac = SACConfig(hidden=b.hidden, batch_size=256, learning_starts=b.learning_starts, actor_lr=1e-3, critic_lr=1e-3,
                    tau=0.02)
    return MixedConfig(alpha=alpha, sac=sac, dac_disc=DACDiscriminatorConfig(hidden=(64,)), disc_batch_size=256,
                       disc_every=2)


def run_config(size: str, seed: int, steps: int, shift: PhysicsShift | None = None) -> RunConfig:
    """A live run: ``steps`` on the pendulum (``shift``: train under that physics), evaluated as trained and
    under ``SHIFT``."""
    b = budget(size)
    return RunConfig(env_id=LIVE_ENV, total_steps=steps, seed=seed, eval_every=b.eval_every,
                     eval_episodes=b.eval_episodes, shift=shift, eval_shift=SHIFT if shift is None else None,
                     checkpoint_every=max(steps, 1))


# ---- records --------------------------------------------------------------------------------------------

CURVE_KEYS = ("eval/return_mean", "eval/shifted_return_mean", "time/wall_s")


def run_entry(result: TrainResult, run_dir: Path) -> dict[str, Any]:
    """What a live record keeps of one training run: its evaluation curve, wall time and final evaluation."""
    return {"steps": result.steps, "wall_time_s": result.wall_time_s, "final_eval": result.final_eval,
            "curve": eval_curve(result.history), "run_dir": str(run_dir)}


def eval_curve(rows: list[dict[str, Any]]) -> dict[str, list]:
    """The evaluation rows of metrics rows (a run's history, or ``read_rows``) as a live record's curve: ``step``
    and ``CURVE_KEYS``, None where a row lacks one."""
    rows = [r for r in rows if "eval/return_mean" in r]
    curve = {"step": [int(r["step"]) for r in rows]}
    for key in CURVE_KEYS:
        curve[key] = [None if r.get(key) is None else float(r[key]) for r in rows]
    return curve


def first_at(entry: dict[str, Any], threshold: float, key: str = "eval/return_mean") -> tuple[int, float] | None:
    """(step, wall seconds) of the first evaluation of a run entry at or above ``threshold``; None if none."""
    c = entry["curve"]
    for step, value, wall in zip(c["step"], c[key], c["time/wall_s"]):
        if value is not None and value >= threshold:
            return step, wall
    return None


def _record(lesson: str, size: str, seed: int, started: float, **content: Any) -> dict[str, Any]:
    return {"lesson": lesson, "size": size, "seed": seed, "env_id": LIVE_ENV, "shift": SHIFT.label(),
            "budget": asdict(budget(size)), **content, "wall_time_s": time.perf_counter() - started,
            "threads": torch.get_num_threads(), "provenance": provenance()}


# ---- lessons --------------------------------------------------------------------------------------------

def dac_vs_airl(size: str = "lab", seed: int = 0, out: str | os.PathLike = "runs/live/dac-vs-airl",
                progress: bool = False) -> dict[str, Any]:
    """Labs 02 and 03: DAC (TD3) and AIRL (PPO) on the same ``expert_size`` expert transitions; both evaluated
    as trained and under ``SHIFT``; then the shift curve of both and of the expert (``shift_curve``)."""
    started, b, out = time.perf_counter(), budget(size), Path(out)
    expert = collect_expert_dataset(LIVE_ENV, b.expert_size, seed=seed, progress=False)
    runs = {}
    dac = DAC(expert, dac_config(size)).train(run_config(size, seed, b.dac_steps), run_dir=out / "dac",
                                              progress=progress)
    runs["DAC (TD3)"] = run_entry(dac, out / "dac")
    airl = AIRL(expert, airl_config(size)).train(run_config(size, seed, b.airl_steps), run_dir=out / "airl",
                                                 progress=progress)
    runs["AIRL (PPO)"] = run_entry(airl, out / "airl")
    policies = {"expert": load_expert(LIVE_ENV), "DAC (TD3)": load_policy(dac.policy_path),
                "AIRL (PPO)": load_policy(airl.policy_path)}
    curve = shift_curve(policies, episodes=b.shift_episodes)
    return _record("dac-vs-airl", size, seed, started, runs=runs, shift_curve=curve,
                   reward_path=str(out / "airl" / "reward_g.pt"))


def shift_curve(policies: dict[str, Any], gains: tuple[float, ...] = GAINS, episodes: int = 5) -> dict[str, Any]:
    """Mean return of each policy on the pendulum with each motor gain (the same ``episodes`` reset seeds)."""
    returns: dict[str, list[float]] = {name: [] for name in policies}
    for gain in gains:
        shift = None if gain == 1.0 else PhysicsShift(actuator_gain=gain)
        for name, policy in policies.items():
            returns[name].append(evaluate(policy, LIVE_ENV, episodes=episodes, seed=EVAL_SEED_BASE, shift=shift).mean)
    return {"gains": list(gains), "episodes": episodes, "returns": returns}


def reward_grid(reward_path: str | os.PathLike, angles: np.ndarray | None = None,
                velocities: np.ndarray | None = None) -> dict[str, Any]:
    """AIRL's recovered reward g(s) over the pole's angle and angular velocity (the cart at rest at 0): what
    the discriminator learned to pay for. Also g(s_a), the reward of the absorbing state after a fall."""
    reward = load_reward(reward_path, env_id=LIVE_ENV)
    angles = np.linspace(-0.25, 0.25, 41) if angles is None else np.asarray(angles)
    velocities = np.linspace(-1.5, 1.5, 31) if velocities is None else np.asarray(velocities)
    a, v = np.meshgrid(angles, velocities)
    obs = np.zeros((a.size, 4), dtype=np.float32)
    obs[:, 1], obs[:, 3] = a.ravel(), v.ravel()
    g = np.asarray(reward(obs), dtype=np.float64).reshape(a.shape)
    return {"angles": angles.tolist(), "velocities": velocities.tolist(), "g": g.tolist(),
            "absorbing": reward.absorbing_reward}


def workflow(size: str = "lab", seed: int = 0, out: str | os.PathLike = "runs/live/workflow",
             progress: bool = False) -> dict[str, Any]:
    """Lab 04: the DAC-AIRL workflow on the pendulum (``workflow_config``), with its comparison."""
    started = time.perf_counter()
    result = run_pipeline(workflow_config(size, seed), out, progress=progress)
    runs = {}
    for arm, folder in (("DAC", "dac"), ("DAC-AIRL", "dac-airl"), ("AIRL-only", "airl-only")):
        history = eval_curve(read_rows(Path(out) / folder))
        runs[arm] = {"curve": history, "wall_time_s": history["time/wall_s"][-1] if history["time/wall_s"] else None}
    return _record("workflow", size, seed, started, runs=runs, results=result.results,
                   config=asdict(workflow_config(size, seed)))


def workflow_config(size: str, seed: int) -> PipelineConfig:
    """The workflow at live size: a fifth of an expert episode (``workflow_expert_size``) augmented by DAC (SAC,
    which learns the pendulum from so little data faster than TD3) to ``workflow_augmented_size``."""
    b = budget(size)
    return PipelineConfig(
        env_id=LIVE_ENV, expert_size=b.workflow_expert_size, augmented_size=b.workflow_augmented_size,
        dac_steps=b.workflow_dac_steps, airl_steps=b.workflow_airl_steps, eval_episodes=b.eval_episodes,
        eval_every=b.eval_every, seed=seed, dac_learner="sac", dac_hidden=b.hidden, dac_disc_hidden=(64,),
        airl_disc_hidden=(32,), airl_disc_updates=8, disc_batch_size=128, batch_size=64,
        ppo_n_steps=min(b.ppo_n_steps, 1_024), learning_starts=min(b.learning_starts, 500), airl_entropy_weight=1.0,
        checkpoint_every=b.workflow_dac_steps)


def read_rows(run_dir: str | os.PathLike) -> list[dict[str, float]]:
    """The metrics rows of a run folder's metrics.csv, each with the columns that row has (no NaN)."""
    columns = read_metrics(Path(run_dir) / "metrics.csv")
    n = len(next(iter(columns.values()), []))
    return [{k: v[i] for k, v in columns.items() if not np.isnan(v[i])} for i in range(n)]


def alpha_runs(size: str = "lab", seed: int = 0, out: str | os.PathLike = "runs/live/alpha",
               alphas: tuple[float, ...] = (0.0, 0.5, 1.0), progress: bool = False) -> dict[str, Any]:
    """Lab 05: DAC-regulated AIRL at each of ``alphas`` on the same expert data and seed."""
    started, b, out = time.perf_counter(), budget(size), Path(out)
    expert = collect_expert_dataset(LIVE_ENV, b.expert_size, seed=seed, progress=False)
    runs = {}
    for alpha in alphas:
        r = Mixed(expert, mixed_config(size, alpha)).train(run_config(size, seed, b.mixed_steps),
                                                            run_dir=out / f"alpha{alpha:g}", progress=progress)
        runs[f"alpha {alpha:g}"] = run_entry(r, out / f"alpha{alpha:g}")
    return _record("alpha", size, seed, started, runs=runs)


def source_paths(size: str, seed: int, out: Path, directory: str | os.PathLike | None = None,
                 progress: bool = False) -> dict[str, Path]:
    """The learned rewards lesson ``reward-transfer`` trains on: at the lab size and seed 0 the ones published
    with ``dac-vs-airl`` (``SOURCE_FILES`` in ``directory``, default ``LIVE_DIR/sources``); otherwise (or where
    none is published) those of a ``dac_vs_airl`` run trained first in ``out/sources``."""
    shipped = {k: Path(directory or LIVE_DIR / "sources") / name for k, name in SOURCE_FILES.items()}
    if size == "lab" and seed == 0 and all(p.exists() for p in shipped.values()):
        return shipped
    trained = {"airl": out / "sources" / "airl" / "reward_g.pt", "dac": out / "sources" / "dac"}
    if not (trained["airl"].exists() and (trained["dac"] / "checkpoint.pt").exists()):
        dac_vs_airl(size, seed, out / "sources", progress=progress)
    return trained


def reward_transfer(size: str = "lab", seed: int = 0, out: str | os.PathLike = "runs/live/reward-transfer",
                    sources: str | os.PathLike | None = None, progress: bool = False) -> dict[str, Any]:
    """Lab 07: on the pendulum under ``SHIFT``, a fresh PPO policy per reward: AIRL's g, DAC's D (both learned
    with the motor as trained: ``source_paths``, ``sources`` the folder of shipped ones) and the env's reward
    (the ceiling); each evaluated on the shifted pendulum with the true return."""
    started, b, out = time.perf_counter(), budget(size), Path(out)
    paths = source_paths(size, seed, out, sources, progress=progress)
    rewards = {"AIRL's g": ("airl-g", paths["airl"]), "DAC's D": ("dac-d", paths["dac"]),
               "env reward": ("env", None)}
    runs = {}
    for name, (arm, path) in rewards.items():
        folder = out / arm
        reward = None if path is None else load_transfer_reward(path, LIVE_ENV)
        run = replace(run_config(size, seed, b.airl_steps, shift=SHIFT), eval_shift=None)
        r = train_on_reward(reward, run, PPOConfig(n_steps=b.ppo_n_steps), run_dir=folder, progress=progress,
                            reward_path=None if path is None else str(path))
        runs[name] = run_entry(r, folder)
    return _record("reward-transfer", size, seed, started, runs=runs,
                   sources={k: str(p) for k, p in paths.items()})


LESSON_FUNCTIONS: dict[str, Callable[..., dict[str, Any]]] = {
    "dac-vs-airl": dac_vs_airl, "workflow": workflow, "alpha": alpha_runs, "reward-transfer": reward_transfer}


def run_lesson(lesson: str, size: str = "lab", seed: int = 0, out: str | os.PathLike | None = None,
               progress: bool = False) -> dict[str, Any]:
    """Run one lesson (``LESSONS``) into ``out`` (default ``runs/live/LESSON``) and return its record."""
    if lesson not in LESSON_FUNCTIONS:
        raise ValueError(f"unknown lesson {lesson!r}; lessons: {', '.join(LESSONS)}")
    return LESSON_FUNCTIONS[lesson](size=size, seed=seed, out=out or Path("runs/live") / lesson, progress=progress)


def publish_live(record: dict[str, Any], directory: str | os.PathLike | None = None) -> Path:
    """Write a lab-size record to ``assets/results/live/LESSON.json`` (atomically); run folders stay out. With
    ``dac-vs-airl`` (seed 0) also its two learned rewards, as ``sources/`` files (``SOURCE_FILES``) for
    ``reward-transfer``."""
    if record["size"] != "lab":
        raise ValueError(f"only lab-size live records are published (this one is {record['size']!r})")
    directory = Path(directory or LIVE_DIR)
    if record["lesson"] == "dac-vs-airl" and record["seed"] == 0:
        runs = {name: Path(run["run_dir"]) for name, run in record["runs"].items()}
        sources = directory / "sources"
        atomic_write_bytes(sources / SOURCE_FILES["airl"], Path(record["reward_path"]).read_bytes())
        save_dac_discriminator(runs["DAC (TD3)"], sources / SOURCE_FILES["dac"])
    path = directory / record_name(record["lesson"], record["seed"])
    atomic_write_json(path, record)
    return path


def record_name(lesson: str, seed: int = 0) -> str:
    """The file of a published record: ``LESSON.json`` for seed 0 (what the labs show), else ``LESSON-seedN.json``."""
    return f"{lesson}.json" if seed == 0 else f"{lesson}-seed{seed}.json"


def load_live(lesson: str, directory: str | os.PathLike | None = None, seed: int = 0) -> dict[str, Any] | None:
    """The published lab-size record of ``lesson`` and ``seed``, or None if none is published."""
    path = Path(directory or LIVE_DIR) / record_name(lesson, seed)
    return json.loads(path.read_text()) if path.exists() else None


def published_seeds(lesson: str, directory: str | os.PathLike | None = None) -> list[int]:
    """The seeds of ``lesson`` with a published lab-size record, ascending."""
    directory = Path(directory or LIVE_DIR)
    seeds = [0] if (directory / record_name(lesson)).exists() else []
    for path in directory.glob(f"{lesson}-seed*.json"):
        suffix = path.stem[len(lesson) + len("-seed"):]
        if suffix.isdigit():
            seeds.append(int(suffix))
    return sorted(seeds)
