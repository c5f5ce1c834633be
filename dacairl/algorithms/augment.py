"""DAC augmentation: the expert set E (``n`` transitions) plus rollouts of a trained DAC policy, ``m`` in all.

The first phase of the DAC-AIRL workflow (paper section 5.1; ``dacairl.lab.pipeline`` runs it all):
DAC learns from little expert data, so its policy can *make* more expert-like data, which then feeds
AIRL (5.2). ``augment(E, dac_policy, m)`` returns::

    E, all n transitions, bit for bit (source 0 = expert)
    + m - n transitions of the DAC policy (source 1 = dac): whole episodes, the last one cut
      where the count is reached (as ``dacairl.data.collect_dataset`` does)

so ``len(result) == m`` exactly and ``result.source`` tells the two apart (the dataset file keeps it).

Rollouts use the policy's deterministic action by default (as the expert data does), batched over
``n_envs`` environments in lockstep. Episode ``i`` of an augmentation with seed ``s`` resets with
``AUGMENT_SEED_BASE + s * 1_000_000 + i`` = ``1_100_000_000_000 + s * 1_000_000 + i``. These reset
seeds are above every other range of the project (training below 10M, evaluation from 10M, expert
cards from 20M, expert datasets in [30M, 1,000,030M); ``dacairl.data`` and ``dacairl.evaluate``
list them), so a rollout never replays an expert episode, and no evaluation episode was ever
augmentation data.

The filter (optional)
---------------------
An imitation learner has no environment reward, so it cannot keep "the good rollouts" by return. What
it has is its discriminator, which scores how expert-like a transition looks. With ``score`` (e.g.
``load_dac_score(dac_run_dir)``, the trained DAC discriminator's logit ``log D - log(1 - D)``) and
``oversample=k``, ``augment`` rolls out ``k * (m - n)`` transitions, scores each episode by its
**mean logit**, and keeps episodes from the best-scored down until ``m - n`` transitions are kept (the
last one cut to fit). The score sees observations and actions only; rewards are recorded in the
dataset as in every dataset, and nothing here reads them.

Example::

    from dacairl import load_policy
    from dacairl.algorithms.augment import augment, load_dac_score
    from dacairl.data import load_dataset

    expert = load_dataset("data/bw-30k.npz")
    more = augment(expert, load_policy("runs/dac/policy.pt"), 300_000,
                   score=load_dac_score("runs/dac"), oversample=2)
    more.save("data/bw-30k-300k.npz")
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from dacairl.data import (
    EPISODES_PER_SEED,
    SOURCE_DAC,
    TransitionDataset,
    collect_dataset,
    concatenate,
    take_episodes,
)
from dacairl.algorithms.discriminators import DACDiscriminator, DACDiscriminatorConfig
from dacairl.envs import env_info
from dacairl.io import atomic_torch_save, safe_torch_load
from dacairl.policy import Policy, load_policy

#: First reset seed of augmentation rollouts (see the module docstring).
AUGMENT_SEED_BASE = 1_100_000_000_000

#: ``score(obs, actions) -> (N,)`` per-transition scores, higher = more expert-like.
Score = Callable[[np.ndarray, np.ndarray], np.ndarray]


class DACScore:
    """The trained DAC discriminator as a score of raw transitions: ``score(obs, actions) -> logits (N,)``.

    The logit is ``log D(s, a) - log(1 - D(s, a))``, DAC's own reward (expert-is-high). The
    discriminator was trained on absorbing-state inputs, so the zero indicator is appended to the
    observations here. Inputs are scored in chunks of ``chunk`` rows without a graph.
    """

    def __init__(self, disc: DACDiscriminator, env_id: str, chunk: int = 65_536):
        info = env_info(env_id)
        if (disc.obs_dim, disc.act_dim) != (info.obs_dim + 1, info.act_dim):
            raise ValueError(f"this DAC discriminator reads {disc.obs_dim} + {disc.act_dim} features; "
                             f"{env_id} with the absorbing indicator has {info.obs_dim + 1} + {info.act_dim}")
        self.disc, self.env_id, self.chunk = disc.eval(), env_id, chunk

    @torch.no_grad()
    def __call__(self, obs: np.ndarray, actions: np.ndarray) -> np.ndarray:
        o = torch.as_tensor(np.asarray(obs, dtype=np.float32))
        a = torch.as_tensor(np.asarray(actions, dtype=np.float32))
        x = torch.cat([o, torch.zeros(len(o), 1), a], dim=-1)
        return torch.cat([self.disc.score(x[k:k + self.chunk]) for k in range(0, len(x), self.chunk)]).numpy()


#: Header of a DAC discriminator file (``save_dac_discriminator``).
DISC_FORMAT = "dacairl-dac-discriminator"


def save_dac_discriminator(run_dir: str | os.PathLike, path: str | os.PathLike) -> Path:
    """Write the final discriminator of a DAC run folder to one small file (atomically): its settings and weights,
    without the run's learner and optimisers; ``load_dac_score(path)`` reads it back."""
    score = load_dac_score(run_dir)
    cfg = score.disc.config
    return atomic_torch_save(path, {
        "format": DISC_FORMAT, "env_id": score.env_id, "hidden": [int(h) for h in cfg.hidden],
        "activation": cfg.activation, "state_dict": {k: v.detach().clone() for k, v in score.disc.state_dict().items()},
        "source": str(run_dir)})


def load_dac_score(run_dir: str | os.PathLike) -> DACScore:
    """The final discriminator of a DAC run folder (``config.json`` + ``checkpoint.pt``), or of a file written by
    ``save_dac_discriminator``, as a ``DACScore``."""
    run_dir = Path(run_dir)
    if run_dir.is_file():
        payload = safe_torch_load(run_dir)
        if not isinstance(payload, dict) or payload.get("format") != DISC_FORMAT:
            raise ValueError(f"{run_dir} is not a DAC discriminator file (no '{DISC_FORMAT}' header)")
        info = env_info(payload["env_id"])
        cfg = DACDiscriminatorConfig(hidden=tuple(payload["hidden"]), activation=payload["activation"])
        disc = DACDiscriminator(info.obs_dim + 1, info.act_dim, cfg)
        disc.load_state_dict(payload["state_dict"])
        return DACScore(disc, payload["env_id"])
    try:
        config = json.loads((run_dir / "config.json").read_text())
    except OSError:
        raise FileNotFoundError(f"{run_dir} is not a run folder (no readable config.json)") from None
    except ValueError as exc:
        raise ValueError(f"{run_dir / 'config.json'} is not JSON ({exc})") from None
    if config.get("algo") != "dac":
        raise ValueError(f"{run_dir} is a run of {config.get('algo')!r}, not of DAC: "
                         "it has no DAC discriminator")
    ckpt = safe_torch_load(run_dir / "checkpoint.pt")
    env_id = config["run"]["env_id"]
    info = env_info(env_id)
    disc_cfg = config["algorithm"]["disc"]
    cfg = DACDiscriminatorConfig(hidden=tuple(disc_cfg["hidden"]), activation=disc_cfg["activation"])
    disc = DACDiscriminator(info.obs_dim + 1, info.act_dim, cfg)
    try:
        disc.load_state_dict(ckpt["extra"]["disc"]["model"])
    except (KeyError, TypeError, RuntimeError) as exc:
        raise ValueError(f"{run_dir / 'checkpoint.pt'} holds no DAC discriminator matching config.json "
                         f"({type(exc).__name__}: {exc})") from None
    return DACScore(disc, env_id)


def episode_scores(ds: TransitionDataset, score: Score) -> tuple[np.ndarray, np.ndarray]:
    """``(episode ids, mean score of each episode's transitions)`` of ``ds``, ids ascending.

    ``score`` gets ``(ds.obs, ds.actions)`` and must return one finite number per transition.
    """
    values = np.asarray(score(ds.obs, ds.actions), dtype=np.float64)
    if values.shape != (len(ds),):
        raise ValueError(f"score returned shape {values.shape}; expected one value per transition "
                         f"({len(ds)},)")
    bad = int((~np.isfinite(values)).sum())
    if bad:
        raise ValueError(f"score returned {bad} NaN/inf value(s): is the discriminator diverged?")
    ids, starts, lengths = np.unique(ds.episode_ids, return_index=True, return_counts=True)
    return ids, np.add.reduceat(values, starts) / lengths


def rank_episodes(ds: TransitionDataset, score: Score) -> tuple[np.ndarray, np.ndarray]:
    """Episode ids of ``ds`` from the best mean score down (ties: lower id first), and those scores."""
    ids, means = episode_scores(ds, score)
    order = np.argsort(-means, kind="stable")
    return ids[order], means[order]


def augment(
    expert: TransitionDataset,
    policy: Policy | str | os.PathLike,
    size: int,
    *,
    seed: int = 0,
    deterministic: bool = True,
    n_envs: int = 8,
    score: Score | None = None,
    oversample: int = 1,
    progress: bool = True,
) -> TransitionDataset:
    """``expert`` (kept whole, first) + rollouts of ``policy``: exactly ``size`` transitions, source-tagged.

    | argument      | meaning |
    |---|---|
    | expert        | the expert set E (``n = len(expert)`` transitions); its arrays are kept as they are |
    | policy        | the trained DAC policy (a ``dacairl.load_policy`` result, or its file) |
    | size          | m, the size of the augmented set; must be larger than n |
    | seed          | rollout seed: episode ``i`` resets with ``AUGMENT_SEED_BASE + seed * 1_000_000 + i`` |
    | deterministic | the policy's mean action (default); False: sampled (stochastic policies, ``seed``) |
    | n_envs        | environments stepped in lockstep (one batched policy call per step) |
    | score         | optional filter: ``score(obs, actions)`` per transition, e.g. ``load_dac_score(dir)`` |
    | oversample    | with ``score``: roll out ``oversample`` x the ``m - n`` needed, keep the best-scored |
    | progress      | show a tqdm bar while rolling out |

    ``meta["augmentation"]`` records n, m, the rollouts' seeds, the policy and, with a filter, the
    scores of the kept and of all rolled-out episodes.
    """
    n = len(expert)
    if size <= n:
        raise ValueError(f"augmented size m={size} must be larger than the expert set (n={n}): "
                         "nothing to add")
    if isinstance(policy, (str, os.PathLike)):
        policy = load_policy(policy)
    env_id = expert.env_id
    info = env_info(env_id)
    if policy.env_id not in (None, env_id):
        raise ValueError(f"the policy was trained on {policy.env_id}, but the expert data is of {env_id}")
    if (policy.obs_dim, policy.act_dim) != (info.obs_dim, info.act_dim):
        raise ValueError(f"the policy has obs/act dims {policy.obs_dim}/{policy.act_dim}; "
                         f"{env_id} has {info.obs_dim}/{info.act_dim}")
    if oversample < 1:
        raise ValueError(f"oversample must be >= 1, got {oversample}")
    if (score is None) != (oversample == 1):
        raise ValueError(f"the filter needs both a score and oversample >= 2 (got score="
                         f"{'given' if score is not None else None}, oversample={oversample})")
    if getattr(score, "env_id", env_id) != env_id:
        raise ValueError(f"the score is a discriminator of {score.env_id}, but the expert data is of "
                         f"{env_id}")
    if not deterministic:
        policy.seed(seed)

    def act(obs: np.ndarray) -> np.ndarray:
        actions = policy.act(obs, deterministic=deterministic)
        if not np.all(np.isfinite(actions)):
            raise ValueError("the DAC policy returned NaN/inf actions: its weights have diverged")
        return actions

    need = size - n
    rollout_meta = {"policy": {"kind": policy.kind, "meta": policy.meta}, "deterministic": deterministic}
    pool = collect_dataset(act, env_id, oversample * need, seed=seed, n_envs=n_envs, progress=progress,
                           meta=rollout_meta, seed_base=AUGMENT_SEED_BASE)
    record: dict[str, Any] = {
        "expert_size": n, "size": size, "dac_transitions": need, "seed": seed, "deterministic": deterministic,
        "n_envs": n_envs, "reset_seeds": f"{AUGMENT_SEED_BASE} + seed * {EPISODES_PER_SEED} + episode_id",
        "policy": rollout_meta["policy"], "filter": None,
    }
    if score is None:
        rollouts = pool
    else:
        order, means = rank_episodes(pool, score)
        rollouts = take_episodes(pool, order, need)
        kept = np.isin(order, rollouts.episode_ids)
        record["filter"] = {
            "by": "mean score(obs, actions) per episode, never the environment's reward",
            "score": type(score).__name__,
            "oversample": oversample, "rolled_out": len(pool), "rolled_out_episodes": len(order),
            "kept_episodes": int(kept.sum()),
            "score_mean_kept": float(means[kept].mean()), "score_mean_all": float(means.mean()),
            "score_min_kept": float(means[kept].min()),
        }
    rollouts = TransitionDataset(**{**rollouts.arrays(), "source": np.full(need, SOURCE_DAC, np.uint8)},
                                 meta=rollouts.meta)
    return concatenate([expert, rollouts], meta={"augmentation": record})


__all__ = ["AUGMENT_SEED_BASE", "DACScore", "augment", "episode_scores", "load_dac_score",
           "rank_episodes"]
