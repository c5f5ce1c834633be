"""Transition datasets: collect expert rollouts, save/load (validated), subsample, concatenate.

An imitation learner never sees the expert, only a set of its transitions ``(s, a, s')``. This
module makes that set: it rolls out a policy's deterministic (mean) action, as the paper does with
its SAC expert, and stores what happened.

Data size
---------
The paper measures expert data in *steps*: "5k" is 5,000 transitions, whatever the number of
episodes. ``collect_expert_dataset(env_id, 5000)`` returns exactly 5,000 transitions. It rolls out
whole episodes and cuts the last one where the count is reached.

Ends of episodes: ``terminated`` vs ``truncated``
-------------------------------------------------
``terminated[t]`` is the environment's *true termination* (the walker fell, the pole dropped):
the transition leads to the absorbing state (see :mod:`dacairl.envs`). ``truncated[t]`` means "the
episode stops here but the task did not end": the environment's time limit, **and also the last
kept transition of an episode that the size cut ends early**. Both are ends of patience, not ends
of the task, so a learner bootstraps through them and :func:`to_absorbing` leaves them alone.
Episodes ended by the cut are listed in ``meta["cut_episodes"]``. Their returns are partial, so
return statistics use complete episodes only.

Seeds
-----
Episode ``i`` of a collection with ``seed=s`` resets its environment with
``DATA_SEED_BASE + s * EPISODES_PER_SEED + i`` = ``30_000_000 + s * 1_000_000 + i``, for
``0 <= s < SEED_LIMIT`` (1,000,000) and ``i < EPISODES_PER_SEED``, so expert datasets use the reset
seeds ``[30_000_000, 1_000_030_000_000)``. These seeds never meet the evaluation seeds
(``10_000_000 + i``), the expert-card seeds (``20_000_000 + i``), the training seeds (below
``10_000_000``, ``dacairl.evaluate.train_reset_seed``) or the rollouts of a DAC policy that
augment a dataset (``dacairl.algorithms.augment.AUGMENT_SEED_BASE + s * 1_000_000 + i``, from
``1_100_000_000_000``: ``collect_dataset(..., seed_base=...)``). An episode depends
only on its reset seed and the (deterministic) policy, and the cut keeps the first ``size``
transitions in episode order. So the same seed gives the same dataset, and a smaller dataset is a
prefix of a larger one collected with the same seed and ``n_envs`` (5k inside 30k inside 200k),
bit for bit. The policy always sees a batch of ``n_envs`` observations. With a different
``n_envs`` the batch has another size, the policy's matrix products round differently, and the
values differ by float rounding (~1e-7). In practice the episodes and the cut stay the same.

File format (version 1)
-----------------------
A dataset file is a NumPy ``.npz`` archive (``np.savez_compressed``). It is written atomically:
a temporary file, then ``os.replace``. It holds seven arrays over ``N`` transitions: ``obs``,
``next_obs`` ``(N, obs_dim)`` float32, ``actions`` ``(N, act_dim)`` float32, ``rewards`` ``(N,)``
float32, ``terminated``, ``truncated`` ``(N,)`` bool, ``episode_ids`` ``(N,)`` int64
(non-decreasing), and an optional eighth, ``source`` ``(N,)`` uint8: where each transition came
from, ``0`` the expert and ``1`` a DAC policy's rollout (``SOURCES``; ``dacairl.algorithms.augment`` writes
the ``1``). All transitions of one episode share their source. A file without ``source`` (every file
written before it existed) loads as all-expert, and a reader that does not know it ignores it, so
the format version stays 1. A ``meta`` array (uint8) holds a UTF-8 JSON object: ``format``
(``"dacairl-dataset"``), ``format_version``, ``env_id``, ``size``, ``seed``, ``layout``,
``cut_episodes``, the complete episodes' ids, returns and lengths, the policy (or expert card)
summary and ``provenance``. Nothing needs pickle: read it with
``np.load(path, allow_pickle=False)``, or better with :func:`load_dataset`, which also checks the
file.
"""

from __future__ import annotations

import io
import json
import os
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np
from tqdm.auto import tqdm

from dacairl.envs import AbsorbingTransitions, env_info, make_env, wrap_absorbing
from dacairl.expert import card_path, expert_path, load_card, load_expert
from dacairl.io import atomic_write_bytes, jsonable, provenance
from dacairl.policy import load_policy

FORMAT = "dacairl-dataset"
FORMAT_VERSION = 1
#: First reset seed of dataset collections (see the module docstring).
DATA_SEED_BASE = 30_000_000
#: Reset seeds reserved per collection seed: at most this many episodes per dataset.
EPISODES_PER_SEED = 1_000_000
#: Collection seeds are in ``[0, SEED_LIMIT)``: a range of ``SEED_LIMIT * EPISODES_PER_SEED`` reset seeds.
SEED_LIMIT = 1_000_000
#: Values of the ``source`` array: ``source[t] == 0`` is an expert transition, ``1`` a DAC rollout's.
SOURCES = ("expert", "dac")
SOURCE_EXPERT, SOURCE_DAC = 0, 1
#: Layouts: ``episodes``: each episode is a contiguous run from its reset, ending in ``terminated`` or
#: ``truncated``. ``transitions``: individual transitions sampled from episodes (``subsample`` with
#: ``whole_episodes=False``), so no episode is complete.
LAYOUTS = ("episodes", "transitions")

#: (name, dtype, number of dimensions) of each array in a dataset.
ARRAYS: tuple[tuple[str, type, int], ...] = (
    ("obs", np.float32, 2),
    ("actions", np.float32, 2),
    ("next_obs", np.float32, 2),
    ("rewards", np.float32, 1),
    ("terminated", np.bool_, 1),
    ("truncated", np.bool_, 1),
    ("episode_ids", np.int64, 1),
    ("source", np.uint8, 1),
)
ARRAY_NAMES = tuple(name for name, _, _ in ARRAYS)
#: Arrays a file may lack: ``source`` (then every transition is the expert's).
OPTIONAL_ARRAYS = ("source",)
#: Metadata computed from the arrays: recomputed whenever a dataset is built, checked on load.
DERIVED_META = ("size", "complete_episodes", "episode_returns", "episode_lengths")


def reset_seed(seed: int, episode: int, base: int = DATA_SEED_BASE) -> int:
    """The reset seed ``base + seed * EPISODES_PER_SEED + episode`` of episode ``episode`` in a
    collection with seed ``seed`` (``base``: ``DATA_SEED_BASE``, or ``AUGMENT_SEED_BASE`` for rollouts
    that augment a dataset)."""
    if not 0 <= seed < SEED_LIMIT:
        raise ValueError(f"seed must be in [0, {SEED_LIMIT}), got {seed}")
    if not 0 <= episode < EPISODES_PER_SEED:
        raise ValueError(f"episode index {episode} outside [0, {EPISODES_PER_SEED}): "
                         "too many episodes for one seed")
    return base + seed * EPISODES_PER_SEED + episode


@dataclass(eq=False)  # `==` on arrays is ambiguous; compare the arrays themselves
class TransitionDataset:
    """``N`` transitions ``(obs, action, reward, next_obs, terminated, truncated)`` with episode ids
    and each transition's ``source`` (``SOURCES``; left out, every transition is the expert's).

    Building one checks every array: dtypes exactly as in ``ARRAYS``, equal lengths, shapes that match
    ``env_info(meta["env_id"])``, finite values, and the episode structure of the layout. It also
    refreshes the metadata computed from the arrays (``DERIVED_META``). Treat a dataset as immutable:
    the helpers of this module return new ones.
    """

    obs: np.ndarray
    actions: np.ndarray
    next_obs: np.ndarray
    rewards: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    episode_ids: np.ndarray
    meta: dict[str, Any]
    source: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.source is None:
            self.source = np.full(len(self.obs), SOURCE_EXPERT, dtype=np.uint8)
        self.meta = dict(self.meta)
        self.meta.setdefault("format", FORMAT)
        self.meta.setdefault("format_version", FORMAT_VERSION)
        self.meta.setdefault("layout", "episodes")
        self.meta.setdefault("cut_episodes", [])
        _check(self)
        self.meta.update(_derived_meta(self))

    # -- basic facts -------------------------------------------------------------------------------

    def __len__(self) -> int:
        return len(self.obs)

    def __repr__(self) -> str:
        return f"TransitionDataset(env={self.env_id!r}, size={len(self)}, episodes={self.num_episodes})"

    @property
    def env_id(self) -> str:
        return self.meta["env_id"]

    @property
    def num_episodes(self) -> int:
        """Number of distinct episodes with at least one transition here."""
        return len(np.unique(self.episode_ids))

    def arrays(self) -> dict[str, np.ndarray]:
        """The eight arrays by name (the order of ``ARRAYS``)."""
        return {name: getattr(self, name) for name in ARRAY_NAMES}

    def take(self, index: np.ndarray, meta: dict[str, Any]) -> TransitionDataset:
        """A new dataset of the rows ``index`` (in that order) with metadata ``meta``."""
        return TransitionDataset(**{k: v[index] for k, v in self.arrays().items()}, meta=meta)

    # -- statistics ----------------------------------------------------------------------------------

    def summary(self) -> dict[str, Any]:
        """Size, episode counts, return and length statistics (complete episodes), obs/action moments.

        Return statistics are ``nan`` when no episode is complete (e.g. a tiny cut, or the
        ``transitions`` layout). All values are plain Python numbers and lists (JSON-ready).
        """
        returns = np.asarray(self.meta["episode_returns"], dtype=np.float64)
        lengths = np.asarray(self.meta["episode_lengths"], dtype=np.float64)

        def stat(fn: Callable[[np.ndarray], Any], x: np.ndarray) -> float:
            return float(fn(x)) if len(x) else float("nan")

        return {
            "env_id": self.env_id,
            "size": len(self),
            "episodes": self.num_episodes,
            "complete_episodes": len(returns),
            "cut_episodes": len(self.meta["cut_episodes"]),
            "terminations": int(self.terminated.sum()),
            "sources": {name: int((self.source == k).sum()) for k, name in enumerate(SOURCES)},
            "truncations": int(self.truncated.sum()),
            "return_mean": stat(np.mean, returns),
            "return_std": stat(np.std, returns),
            "return_min": stat(np.min, returns),
            "return_max": stat(np.max, returns),
            "length_mean": stat(np.mean, lengths),
            "obs_mean": self.obs.mean(axis=0, dtype=np.float64).tolist(),
            "obs_std": self.obs.std(axis=0, dtype=np.float64).tolist(),
            "action_mean": self.actions.mean(axis=0, dtype=np.float64).tolist(),
            "action_std": self.actions.std(axis=0, dtype=np.float64).tolist(),
        }

    # -- files ---------------------------------------------------------------------------------------

    def save(self, path: str | os.PathLike) -> Path:
        """Write the dataset to ``path`` exactly (no ``.npz`` is appended), atomically; returns the path."""
        buf = io.BytesIO()
        meta = np.frombuffer(json.dumps(self.meta, default=jsonable).encode("utf-8"), dtype=np.uint8)
        np.savez_compressed(buf, meta=meta, **self.arrays())
        return atomic_write_bytes(path, buf.getvalue())


# ----------------------------------------------------------------------------------------------
# Checks
# ----------------------------------------------------------------------------------------------


def _check(ds: TransitionDataset) -> None:
    """Raise ``ValueError`` naming the first problem found in ``ds`` (see ``TransitionDataset``)."""
    meta = ds.meta
    info = env_info(meta.get("env_id"))  # unknown or missing env ids raise a ValueError here
    if meta["format_version"] != FORMAT_VERSION:
        raise ValueError(f"unknown format version {meta['format_version']!r} "
                         f"(this dacairl reads version {FORMAT_VERSION})")
    if meta["layout"] not in LAYOUTS:
        raise ValueError(f"unknown layout {meta['layout']!r}; expected one of {LAYOUTS}")
    n = len(ds.obs)
    for name, dtype, ndim in ARRAYS:
        a = getattr(ds, name)
        if not isinstance(a, np.ndarray) or a.dtype != dtype:
            got = a.dtype if isinstance(a, np.ndarray) else type(a).__name__
            raise ValueError(f"array {name!r} has dtype {got}, expected {np.dtype(dtype)}")
        if a.ndim != ndim:
            raise ValueError(f"array {name!r} has shape {a.shape}, expected {ndim} dimension(s)")
        if len(a) != n:
            raise ValueError(f"array {name!r} has {len(a)} rows but 'obs' has {n}: inconsistent lengths")
    if n == 0:
        raise ValueError("dataset is empty")
    for name, width, what in (("obs", info.obs_dim, "obs_dim"), ("next_obs", info.obs_dim, "obs_dim"),
                              ("actions", info.act_dim, "act_dim")):
        if getattr(ds, name).shape[1] != width:
            raise ValueError(f"array {name!r} has shape {getattr(ds, name).shape}, but {info.env_id} has "
                             f"{what} = {width}")
    for name in ("obs", "actions", "next_obs", "rewards"):
        bad = int((~np.isfinite(getattr(ds, name))).sum())
        if bad:
            raise ValueError(f"array {name!r} contains {bad} NaN/inf value(s)")
    ids = ds.episode_ids
    if ids[0] < 0 or np.any(np.diff(ids) < 0):
        raise ValueError("'episode_ids' must be >= 0 and non-decreasing (transitions ordered by episode)")
    if ds.source.max() >= len(SOURCES):
        raise ValueError(f"array 'source' holds {int(ds.source.max())}; its values are "
                         + ", ".join(f"{k} ({name})" for k, name in enumerate(SOURCES)))
    if np.any((ids[1:] == ids[:-1]) & (ds.source[1:] != ds.source[:-1])):
        raise ValueError("array 'source' changes inside an episode (an episode has one source)")
    cut = np.asarray(meta["cut_episodes"], dtype=np.int64)
    if not np.all(np.isin(cut, ids)):
        raise ValueError(f"meta 'cut_episodes' names episodes that are not in the data: "
                         f"{cut[~np.isin(cut, ids)].tolist()}")
    if meta["layout"] == "episodes":
        last = np.append(ids[1:] != ids[:-1], True)  # last transition of each episode
        ends = ds.terminated | ds.truncated
        if np.any(ends & ~last):
            raise ValueError("an episode has a terminated/truncated transition before its last transition")
        if np.any(~ends & last):
            raise ValueError("an episode's last transition is neither terminated nor truncated "
                             "(episodes cut early must end with truncated=True)")
        if np.any(ds.terminated[np.isin(ids, cut) & last]):
            raise ValueError("a cut episode ends in a true termination: it was not cut")


def _derived_meta(ds: TransitionDataset) -> dict[str, Any]:
    """Metadata that follows from the arrays: size, and ids/returns/lengths of complete episodes."""
    ids, starts, lengths = np.unique(ds.episode_ids, return_index=True, return_counts=True)
    if ds.meta["layout"] == "episodes":
        complete = ~np.isin(ids, np.asarray(ds.meta["cut_episodes"], dtype=np.int64))
    else:
        complete = np.zeros(len(ids), dtype=bool)
    returns = np.add.reduceat(ds.rewards.astype(np.float64), starts)
    return {
        "size": len(ds),
        "complete_episodes": ids[complete].tolist(),
        "episode_returns": returns[complete].tolist(),
        "episode_lengths": lengths[complete].tolist(),
    }


# ----------------------------------------------------------------------------------------------
# Loading
# ----------------------------------------------------------------------------------------------


def _same(stored: Any, computed: Any) -> bool:
    """Whether stored metadata equals the value recomputed from the arrays (floats to rounding)."""
    try:
        a, b = np.asarray(stored, dtype=np.float64), np.asarray(computed, dtype=np.float64)
    except (TypeError, ValueError):
        return False
    return a.shape == b.shape and bool(np.allclose(a, b, rtol=1e-6, atol=1e-6))


def load_dataset(path: str | os.PathLike, env_id: str | None = None) -> TransitionDataset:
    """Read and check a dataset file; with ``env_id``, also require that it was made on that env.

    A problem raises ``ValueError``. The message names the file and the problem: unreadable or
    truncated file, missing array, wrong dtype or shape, NaN/inf, a ``source`` value that is not in
    ``SOURCES``, wrong env, unknown format version, inconsistent metadata. A file without the
    optional ``source`` array loads as all-expert. A missing file raises ``FileNotFoundError``.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no such dataset file: {path}")
    try:
        npz = np.load(path, allow_pickle=False)
        if not isinstance(npz, np.lib.npyio.NpzFile):
            raise ValueError("it holds a single array, not an .npz archive")
        with npz:
            contents = {name: npz[name] for name in npz.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, zlib.error, NotImplementedError,
            RuntimeError) as exc:
        # Random bytes make np.load refuse to unpickle (ValueError); a cut-off archive has no zip
        # directory (BadZipFile) or ends inside a member (EOFError, zlib.error); corrupt zip header
        # flags ask zipfile for features it lacks or a password (NotImplementedError, RuntimeError).
        raise ValueError(
            f"{path} is not a readable dataset file (.npz): {type(exc).__name__}: {exc}"
        ) from None

    if "meta" not in contents:
        raise ValueError(f"{path} is not a dacairl dataset: it has no 'meta' array")
    try:
        meta = json.loads(contents.pop("meta").tobytes().decode("utf-8"))
    except (ValueError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: its 'meta' array is not UTF-8 JSON ({exc})") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise ValueError(f"{path} is not a dacairl dataset (meta 'format' is not {FORMAT!r})")
    if meta.get("format_version") != FORMAT_VERSION:
        raise ValueError(f"{path}: unknown format version {meta.get('format_version')!r} "
                         f"(this dacairl reads version {FORMAT_VERSION})")
    missing = [name for name in ARRAY_NAMES if name not in contents and name not in OPTIONAL_ARRAYS]
    if missing:
        raise ValueError(f"{path}: missing array(s) {', '.join(missing)}")
    if env_id is not None and meta.get("env_id") != env_id:
        raise ValueError(f"{path} holds data of {meta.get('env_id')!r}, not of {env_id!r}")
    try:
        arrays = {name: contents[name] for name in ARRAY_NAMES if name in contents}
        ds = TransitionDataset(**arrays, meta=meta)
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None
    if not all(_same(meta.get(k), ds.meta[k]) for k in DERIVED_META):
        raise ValueError(f"{path}: metadata ({', '.join(DERIVED_META)}) disagrees with the arrays")
    return ds


# ----------------------------------------------------------------------------------------------
# Collection
# ----------------------------------------------------------------------------------------------


class _Episode:
    """What one episode has produced so far (Python lists; stacked once at the end)."""

    def __init__(self, obs: np.ndarray):
        self.obs: list[np.ndarray] = [obs]
        self.actions: list[np.ndarray] = []
        self.rewards: list[float] = []
        self.terminated = False
        self.truncated = False
        self.ended = False

    def __len__(self) -> int:
        return len(self.actions)


def collect_dataset(
    act: Callable[[np.ndarray], np.ndarray],
    env_id: str,
    size: int,
    *,
    seed: int = 0,
    n_envs: int = 8,
    progress: bool = True,
    meta: dict[str, Any] | None = None,
    seed_base: int = DATA_SEED_BASE,
) -> TransitionDataset:
    """Roll out ``act(obs_batch) -> action_batch`` until exactly ``size`` transitions are collected.

    ``n_envs`` environments run in lockstep, and ``act`` is called once per step on the
    ``(n_envs, obs_dim)`` batch of their observations. Episode ``i`` resets with
    ``reset_seed(seed, i, seed_base)``. A new episode starts only while the episodes started so far hold
    fewer than ``size`` transitions. An episode stops early once it and the episodes before it
    hold ``size``, so no step is wasted on data that the cut would drop. The result is the first ``size``
    transitions in episode order. If that ends inside an episode, its last kept transition gets
    ``truncated=True`` and its id goes into ``meta["cut_episodes"]``. ``meta`` adds to the dataset's
    metadata.
    """
    info = env_info(env_id)
    if size < 1:
        raise ValueError(f"size must be >= 1, got {size}")
    if n_envs < 1:
        raise ValueError(f"n_envs must be >= 1, got {n_envs}")
    reset_seed(seed, 0, seed_base)  # a seed out of range fails here, before any environment is made
    envs = [make_env(env_id) for _ in range(n_envs)]
    obs = np.zeros((n_envs, info.obs_dim), dtype=np.float32)
    slot: list[int | None] = [None] * n_envs  # episode id running in each environment
    episodes: list[_Episode] = []
    total = 0  # transitions in all episodes started so far
    done_below, first_open = 0, 0  # transitions in episodes < first_open, all of which have stopped

    def start(e: int) -> None:
        i = len(episodes)
        obs[e] = envs[e].reset(seed=reset_seed(seed, i, seed_base))[0]
        episodes.append(_Episode(obs[e].copy()))
        slot[e] = i

    for e in range(min(n_envs, size)):
        start(e)
    bar = tqdm(total=size, desc=f"collect {env_id}", unit="step", disable=not progress)
    try:
        while any(s is not None for s in slot):
            running = [e for e in range(n_envs) if slot[e] is not None]
            # Always the full (n_envs, obs_dim) batch (stopped envs repeat their last observation, and
            # their actions are ignored): a fixed batch shape makes the rounding of the policy's matrix
            # products the same at every step, so a smaller dataset is an exact prefix of a larger one.
            actions = np.asarray(act(obs), dtype=np.float32).reshape(n_envs, info.act_dim)
            for e in running:
                action = actions[e]
                ep = episodes[slot[e]]
                o, r, terminated, truncated, _ = envs[e].step(action)
                obs[e] = o
                ep.obs.append(obs[e].copy())
                ep.actions.append(action)
                ep.rewards.append(float(r))
                ep.terminated, ep.truncated = bool(terminated), bool(truncated)
                ep.ended = ep.terminated or ep.truncated
            total += len(running)
            bar.update(min(total, size) - bar.n)
            # Stop what is no longer needed; start new episodes while the started ones are short of size.
            for e in running:
                ep_id = slot[e]
                up_to = done_below + sum(len(episodes[j]) for j in range(first_open, ep_id + 1))
                if episodes[ep_id].ended or up_to >= size:
                    slot[e] = None
                    if total < size:
                        start(e)
            open_ids = {s for s in slot if s is not None}
            while first_open < len(episodes) and first_open not in open_ids:
                done_below += len(episodes[first_open])
                first_open += 1
    finally:
        bar.close()
        for env in envs:
            env.close()
    return _assemble(episodes, size, {"env_id": env_id, "seed": seed, **(meta or {})}, seed_base)


def _assemble(episodes: Sequence[_Episode], size: int, meta: dict[str, Any],
              seed_base: int) -> TransitionDataset:
    """Concatenate episodes in id order and keep the first ``size`` transitions."""
    parts: dict[str, list[np.ndarray]] = {name: [] for name in ARRAY_NAMES if name != "source"}
    cut: list[int] = []
    kept = 0
    for i, ep in enumerate(episodes):
        if kept == size:
            break
        k = min(len(ep), size - kept)
        o = np.asarray(ep.obs, dtype=np.float32)
        terminated = np.zeros(k, dtype=bool)
        truncated = np.zeros(k, dtype=bool)
        if k == len(ep) and ep.ended:
            terminated[-1], truncated[-1] = ep.terminated, ep.truncated
        else:  # the size cut ends this episode: a time-limit-like stop, not a termination
            truncated[-1] = True
            cut.append(i)
        parts["obs"].append(o[:k])
        parts["next_obs"].append(o[1:k + 1])
        parts["actions"].append(np.asarray(ep.actions[:k], dtype=np.float32))
        parts["rewards"].append(np.asarray(ep.rewards[:k], dtype=np.float32))
        parts["terminated"].append(terminated)
        parts["truncated"].append(truncated)
        parts["episode_ids"].append(np.full(k, i, dtype=np.int64))
        kept += k
    if kept != size:
        raise RuntimeError(f"collected {kept} transitions instead of {size} (bug in collect_dataset)")
    arrays = {name: np.concatenate(p) for name, p in parts.items()}
    meta = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        **meta,
        "layout": "episodes",
        "cut_episodes": cut,
        "deterministic": True,
        "reset_seeds": f"{seed_base} + seed * {EPISODES_PER_SEED} + episode_id",
        "provenance": provenance(),
    }
    return TransitionDataset(**arrays, meta=meta)


def collect_expert_dataset(
    env_id: str,
    size: int,
    *,
    seed: int = 0,
    policy_path: str | os.PathLike | None = None,
    n_envs: int = 8,
    progress: bool = True,
) -> TransitionDataset:
    """Exactly ``size`` transitions of an expert's deterministic action on ``env_id``.

    See ``collect_dataset`` for how episodes are run, seeded and cut.
    The expert is the shipped one (``dacairl.expert.load_expert``; its card summary goes into
    ``meta["expert_card"]``) or the policy file ``policy_path``. Its kind, metadata and (for a file)
    path go into ``meta["policy"]``.
    """
    info = env_info(env_id)
    if policy_path is None:
        policy = load_expert(env_id)
        source = str(expert_path(env_id))
        card = _card_summary(load_card(env_id)) if card_path(env_id).exists() else None
    else:
        policy = load_policy(policy_path)
        source, card = str(policy_path), None
    if policy.env_id not in (None, env_id):
        raise ValueError(f"policy {source} was trained on {policy.env_id}, not {env_id}")
    if (policy.obs_dim, policy.act_dim) != (info.obs_dim, info.act_dim):
        raise ValueError(f"policy {source} has obs/act dims {policy.obs_dim}/{policy.act_dim}; "
                         f"{env_id} has {info.obs_dim}/{info.act_dim}")
    meta = {"policy": {"source": source, "kind": policy.kind, "meta": policy.meta}, "expert_card": card}
    return collect_dataset(lambda o: policy.act(o, deterministic=True), env_id, size, seed=seed,
                           n_envs=n_envs, progress=progress, meta=meta)


def _card_summary(card: dict[str, Any]) -> dict[str, Any]:
    """The facts of an expert card that a dataset should carry (how good the expert is, where from)."""
    evaluation = card.get("evaluation") or {}
    return {
        "policy_file": card.get("policy_file"),
        "selected": card.get("selected"),
        "steps_selected": card.get("steps_selected"),
        "seed": card.get("seed"),
        "train_commit": card.get("train_commit"),
        "return_mean": evaluation.get("return_mean"),
        "return_std": evaluation.get("return_std"),
        "eval_episodes": evaluation.get("episodes"),
        "meets_target": card.get("meets_target"),
    }


# ----------------------------------------------------------------------------------------------
# Subsets, unions, absorbing states
# ----------------------------------------------------------------------------------------------


def subsample(
    ds: TransitionDataset, size: int, seed: int | None = None, whole_episodes: bool = True
) -> TransitionDataset:
    """A dataset of exactly ``size`` transitions taken from ``ds``.

    | seed | whole_episodes | what is taken |
    |---|---|---|
    | ``None`` | (ignored) | the first ``size`` transitions in episode order |
    | int | ``True`` | random whole episodes, the last one cut to fit |
    | int | ``False`` | ``size`` random transitions (GAIL/DAC-style expert subsampling) |

    - ``seed=None``: for a collected ``ds`` this is exactly what collecting ``size`` transitions
      with the same seed and ``n_envs`` gives, so smaller sets nest in larger ones.
    - random whole episodes: drawn without replacement and kept in id order. The last one drawn is
      cut to fit: ``truncated=True``, listed in ``cut_episodes``.
    - random transitions: drawn without replacement and kept in dataset order. The layout becomes
      ``transitions``, and no episode is complete any more.

    Episode ids are kept. For a collected dataset, every transition can still be traced to its
    reset seed.
    """
    if not 1 <= size <= len(ds):
        raise ValueError(f"subsample size must be in [1, {len(ds)}], got {size}")
    meta = {**ds.meta, "subsample": {"from_size": len(ds), "size": size, "seed": seed,
                                     "whole_episodes": whole_episodes}}
    if seed is not None and not whole_episodes:
        index = np.sort(np.random.default_rng(seed).choice(len(ds), size=size, replace=False))
        return ds.take(index, {**meta, "layout": "transitions", "cut_episodes": []})
    if ds.meta["layout"] != "episodes":
        raise ValueError("this dataset holds individual transitions (layout 'transitions'); "
                         "only subsample(..., seed=s, whole_episodes=False) applies")
    ids = np.unique(ds.episode_ids)
    order = ids if seed is None else ids[np.random.default_rng(seed).permutation(len(ids))]
    return take_episodes(ds, order, size, meta)


def take_episodes(ds: TransitionDataset, order: Sequence[int] | np.ndarray, size: int,
                  meta: dict[str, Any] | None = None) -> TransitionDataset:
    """Whole episodes of ``ds``, taken in the order of the episode ids ``order``, until ``size`` transitions.

    The last episode taken is cut to fit (its first transitions; the last kept one becomes
    ``truncated``, and its id goes into ``cut_episodes``). The result keeps the episodes in id order.
    ``order`` must hold each id at most once and enough episodes to reach ``size``; ids of ``ds``
    that it leaves out are not taken. ``meta`` replaces the metadata (default: ``ds.meta``).
    ``subsample`` takes episodes in id order or in a random order; ``dacairl.algorithms.augment`` in the order
    of a discriminator's score.
    """
    if ds.meta["layout"] != "episodes":
        raise ValueError("take_episodes needs whole episodes (layout 'episodes'), not individual transitions")
    order = np.asarray(order, dtype=np.int64)
    ids, starts, lengths = np.unique(ds.episode_ids, return_index=True, return_counts=True)
    pos = np.searchsorted(ids, order)
    if len(order) == 0 or np.any(pos >= len(ids)) or np.any(ids[np.minimum(pos, len(ids) - 1)] != order):
        raise ValueError("take_episodes: order names episode ids that are not in the dataset")
    if len(np.unique(order)) != len(order):
        raise ValueError("take_episodes: order names an episode twice")
    total = np.cumsum(lengths[pos])
    if not 1 <= size <= total[-1]:
        raise ValueError(f"take_episodes: size must be in [1, {int(total[-1])}] (the transitions of the "
                         f"episodes in order), got {size}")
    chosen = pos[: int(np.searchsorted(total, size)) + 1]
    room = size - int(lengths[chosen[:-1]].sum())  # transitions left for the last chosen episode
    rows = [np.arange(s, s + n) for s, n in zip(starts[chosen[:-1]], lengths[chosen[:-1]])]
    rows.append(np.arange(starts[chosen[-1]], starts[chosen[-1]] + room))
    index = np.sort(np.concatenate(rows))  # back into id order (ids are non-decreasing)
    arrays = {name: a[index] for name, a in ds.arrays().items()}
    meta = dict(ds.meta if meta is None else meta)
    cut = set(ds.meta["cut_episodes"]) & set(ids[chosen].tolist())
    if room < lengths[chosen[-1]]:  # the last chosen episode is cut here: it now ends truncated
        last = int(np.flatnonzero(arrays["episode_ids"] == ids[chosen[-1]])[-1])
        arrays["terminated"][last], arrays["truncated"][last] = False, True
        cut.add(int(ids[chosen[-1]]))
    return TransitionDataset(**arrays, meta={**meta, "layout": "episodes", "cut_episodes": sorted(cut)})


def concatenate(datasets: Sequence[TransitionDataset],
                meta: dict[str, Any] | None = None) -> TransitionDataset:
    """One dataset with the transitions of ``datasets`` in order (e.g. expert data + DAC rollouts).

    All must be on the same env. Episode ids of dataset ``k`` are shifted by ``offset_k`` (the number
    of ids used before it, ``max id + 1`` of each earlier dataset), so they stay unique and ordered.
    Every array, ``source`` included, is kept as it is. ``meta["sources"]`` keeps each input's
    metadata (without its per-episode lists) and its offset; ``meta`` adds to the result's metadata.
    The layout is ``transitions`` if any input has it.
    """
    if not datasets:
        raise ValueError("concatenate: no datasets")
    env_ids = sorted({d.env_id for d in datasets})
    if len(env_ids) > 1:
        raise ValueError(f"concatenate: datasets of different envs {env_ids}")
    offsets = np.cumsum([0] + [int(d.episode_ids.max()) + 1 for d in datasets[:-1]])
    arrays = {name: np.concatenate([getattr(d, name) for d in datasets]) for name in ARRAY_NAMES}
    arrays["episode_ids"] = np.concatenate([d.episode_ids + off for d, off in zip(datasets, offsets)])
    layouts = {d.meta["layout"] for d in datasets}
    sources = [{"episode_id_offset": int(off),
                **{k: v for k, v in d.meta.items() if k not in DERIVED_META and k != "cut_episodes"}}
               for d, off in zip(datasets, offsets)]
    meta = {
        **(meta or {}),
        "env_id": env_ids[0],
        "layout": "transitions" if "transitions" in layouts else "episodes",
        "cut_episodes": [int(c + off) for d, off in zip(datasets, offsets) for c in d.meta["cut_episodes"]],
        "sources": sources,
        "provenance": provenance(),
    }
    return TransitionDataset(**arrays, meta=meta)


def to_absorbing(ds: TransitionDataset) -> AbsorbingTransitions:
    """``ds`` in the absorbing-state representation (``dacairl.envs.wrap_absorbing``).

    Each true termination becomes a transition into the absorbing state, plus one extra absorbing ->
    absorbing transition: ``len(ds) + ds.terminated.sum()`` rows. Truncations are left alone, and
    that includes the last transition of a cut episode.
    """
    return wrap_absorbing(ds.obs, ds.actions, ds.next_obs, ds.terminated)


__all__ = [
    "TransitionDataset", "collect_dataset", "collect_expert_dataset", "load_dataset", "subsample",
    "take_episodes", "concatenate", "to_absorbing", "reset_seed", "FORMAT", "FORMAT_VERSION",
    "DATA_SEED_BASE",
    "EPISODES_PER_SEED", "SEED_LIMIT", "SOURCES", "SOURCE_EXPERT", "SOURCE_DAC",
]
