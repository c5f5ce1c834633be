"""Evaluation protocol: deterministic policy, fixed episode seeds, batched inference.

Episode ``i`` of an evaluation with ``seed=s`` resets its environment with seed ``s + i`` (or with
``seeds[i]`` when a list is given, e.g. the paper's hardcore terrain seeds ``HARDCORE_SEEDS``).
All episodes run in lockstep so the policy is called once per step on a batch, which is several
times faster than one call per environment.

The policy always sees the full ``(episodes, obs_dim)`` batch (finished episodes repeat their last
observation and their actions are ignored), so an episode's result never depends, even by float
rounding, on how many other episodes are still running.

Seed ranges, so that no evaluation episode is ever a training episode:

=======================  ==============================================  =======================
what                     reset seed of episode ``i``                      range
=======================  ==============================================  =======================
training                 ``train_reset_seed(seed, i)``                   ``[0, 10_000_000)``
evaluation (default)     ``EVAL_SEED_BASE + i``                          ``[10M, 20M)``
expert cards             ``dacairl.expert.CARD_SEED_BASE + i``           ``[20M, 30M)``
expert datasets          ``dacairl.data.reset_seed(seed, i)``            ``[30M, 1,000,030M)``
augmentation rollouts    ``dacairl.algorithms.augment.AUGMENT_SEED_BASE + ...``     ``[1.1e12, 2.1e12)``
=======================  ==============================================  =======================
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Callable, Sequence

import numpy as np

from dacairl.envs import HARDCORE_SEEDS, PhysicsShift, make_env

#: Default first evaluation seed: far from every training seed range.
EVAL_SEED_BASE = 10_000_000


def train_reset_seed(seed: int, episode: int) -> int:
    """Reset seed of training episode ``episode`` of a run with ``seed``: always below EVAL_SEED_BASE."""
    return (seed * 1_000_003 + episode) % EVAL_SEED_BASE


@dataclass
class EvalResult:
    """Returns and lengths of a fixed set of evaluation episodes."""

    env_id: str
    hardcore: bool
    seeds: list[int]
    returns: list[float]
    lengths: list[int]
    #: Reward of each episode's last step (BipedalWalker: exactly -100 when the episode ended in a fall).
    final_rewards: list[float] = field(default_factory=list)
    #: How far each episode got: the body's final x position minus its first (BipedalWalker: the hull;
    #: MuJoCo: the root joint), in the simulator's length units. On hardcore terrain the return alone cannot
    #: tell a walker that stands still (about -15 to -40) from one that falls at the first obstacle.
    distances: list[float] = field(default_factory=list)
    #: Whether each episode ended in a fall (a true termination that is not the end of the course).
    fell: list[bool] = field(default_factory=list)
    #: Share of the course reached, in [0, 1] (BipedalWalker only; empty for other envs).
    course_shares: list[float] = field(default_factory=list)
    mean: float = field(init=False)
    std: float = field(init=False)
    min: float = field(init=False)
    max: float = field(init=False)
    mean_length: float = field(init=False)
    fall_rate: float | None = field(init=False)
    mean_distance: float | None = field(init=False)

    def __post_init__(self) -> None:
        r = np.asarray(self.returns, dtype=np.float64)
        self.mean, self.std = float(r.mean()), float(r.std())
        self.min, self.max = float(r.min()), float(r.max())
        self.mean_length = float(np.mean(self.lengths))
        self.fall_rate = float(np.mean(self.fell)) if self.fell else None
        self.mean_distance = float(np.mean(self.distances)) if self.distances else None

    def to_dict(self) -> dict:
        return asdict(self)

    def __str__(self) -> str:
        terrain = "hardcore" if self.hardcore else "normal"
        return (
            f"{self.env_id} ({terrain}, {len(self.returns)} episodes): "
            f"return {self.mean:.1f} +- {self.std:.1f} [min {self.min:.1f}, max {self.max:.1f}], "
            f"length {self.mean_length:.0f}"
            + ("" if self.fall_rate is None else f", fell {self.fall_rate:.0%}, distance {self.mean_distance:.1f}")
        )


def evaluate(
    policy: Callable[..., np.ndarray],
    env_id: str,
    hardcore: bool = False,
    episodes: int = 10,
    seed: int = EVAL_SEED_BASE,
    seeds: Sequence[int] | None = None,
    deterministic: bool = True,
    shift: PhysicsShift | None = None,
) -> EvalResult:
    """Run ``episodes`` episodes of ``policy`` and return their returns and lengths.

    | argument      | meaning |
    |---|---|
    | policy        | a ``Policy`` or any ``act(obs_batch, deterministic=...) -> actions`` |
    | env_id        | a supported env id |
    | hardcore      | BipedalWalker hardcore terrain |
    | episodes      | number of episodes (ignored when ``seeds`` is given) |
    | seed          | episode ``i`` resets with ``seed + i`` |
    | seeds         | explicit reset seeds, one episode each |
    | deterministic | use the policy's mean action (the paper's protocol) |
    | shift         | MuJoCo envs: evaluate under this ``PhysicsShift`` of the model |
    """
    if seeds is None:
        if episodes < 1:
            raise ValueError(f"episodes must be >= 1, got {episodes}")
        seeds = [seed + i for i in range(episodes)]
    seeds = [int(s) for s in seeds]
    if not seeds:
        raise ValueError("evaluate: seeds is empty; give at least one episode seed")
    envs = [make_env(env_id, hardcore=hardcore, shift=shift) for _ in seeds]
    obs = np.stack([env.reset(seed=s)[0] for env, s in zip(envs, seeds)]).astype(np.float32)
    start_x = np.array([body_x(env) for env in envs])
    returns = np.zeros(len(envs))
    final_rewards = np.zeros(len(envs))
    lengths = np.zeros(len(envs), dtype=int)
    end_x = start_x.copy()
    fell = np.zeros(len(envs), dtype=bool)
    active = np.ones(len(envs), dtype=bool)
    while active.any():
        actions = np.asarray(_call(policy, obs, deterministic))
        for i in np.flatnonzero(active):
            o, r, terminated, truncated, _ = envs[i].step(actions[i])
            obs[i] = o
            returns[i] += r
            final_rewards[i] = r
            lengths[i] += 1
            if terminated or truncated:
                active[i] = False
                end_x[i] = body_x(envs[i])
                fell[i] = terminated and not reached_finish(envs[i])
    shares = [course_share(env, x) for env, x in zip(envs, end_x)] if _is_walker(envs[0]) else []
    for env in envs:
        env.close()
    return EvalResult(env_id, hardcore, seeds, returns.tolist(), lengths.tolist(), final_rewards.tolist(),
                      (end_x - start_x).tolist(), fell.tolist(), shares)


def _is_walker(env) -> bool:
    return hasattr(env.unwrapped, "hull")


def body_x(env) -> float:
    """x position of the body: BipedalWalker's hull, a MuJoCo model's root joint (nan if neither)."""
    inner = env.unwrapped
    if _is_walker(env):
        return float(inner.hull.position[0])
    data = getattr(inner, "data", None)
    return float(data.qpos[0]) if data is not None else float("nan")


def _finish_x(env) -> float:
    """BipedalWalker's finish line: the episode terminates (without a fall) once the hull passes it."""
    from gymnasium.envs.box2d import bipedal_walker as bw

    return (bw.TERRAIN_LENGTH - bw.TERRAIN_GRASS) * bw.TERRAIN_STEP


def reached_finish(env) -> bool:
    """Whether a BipedalWalker episode ended past the finish line (always False for other envs)."""
    return _is_walker(env) and body_x(env) > _finish_x(env)


def course_share(env, x: float) -> float:
    """Share of BipedalWalker's course from the start pad to the finish line that ``x`` reaches, in [0, 1]."""
    from gymnasium.envs.box2d import bipedal_walker as bw

    start = bw.TERRAIN_STEP * bw.TERRAIN_STARTPAD / 2
    return float(np.clip((x - start) / (_finish_x(env) - start), 0.0, 1.0))


def _call(policy, obs: np.ndarray, deterministic: bool) -> np.ndarray:
    if hasattr(policy, "act"):
        return policy.act(obs, deterministic=deterministic)
    return policy(obs)


def evaluate_hardcore_seeds(policy, env_id: str = "BipedalWalker-v3", seeds: Sequence[int] = HARDCORE_SEEDS) -> EvalResult:
    """The paper's Table 1 protocol: one episode on each hardcore terrain seed (42, 1126, 1140, 37)."""
    return evaluate(policy, env_id, hardcore=True, seeds=seeds)
