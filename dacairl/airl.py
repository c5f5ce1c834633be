"""Adversarial Inverse Reinforcement Learning (Fu et al., 2018), with PPO (default) or SAC.

The discriminator is ``D(s, a, s') = sigmoid(f(s, a, s') - log pi(a|s))`` with the shaped reward
``f = g(s) + gamma (1 - terminated) h(s') - h(s)`` (``dacairl.discriminators.AIRLDiscriminator``;
state-only g by default, the reward that transfers to new dynamics). Pseudocode with PPO::

    for each rollout of pi (n_steps x n_envs transitions):
        disc_updates_per_round x: one D step on B expert vs B rollout transitions, where both
            batches are read through the SAME normaliser as PPO's (agent.normalize) and carry
            log pi(a|s) of the CURRENT policy
        rewards of the rollout from the D just trained: f   (PPO's entropy bonus stands in for -log pi)
        PPO update on them

What is easy to get wrong:

- **log pi belongs to the policy as it is now**, on expert actions as on the policy's own. It is
  part of the discriminator's logit, so a stale log pi (the one stored at collection time) would
  make D classify against a policy that no longer exists. PPO scores its *unclipped* Gaussian
  samples (an exact density); expert actions lie inside the box. SAC scores actions through its
  tanh squashing, and ``SquashedGaussianActor.log_prob`` clips expert actions just inside the box
  (``1e-6`` in [-1, 1] units) before the ``atanh``. (A state-action g(s, a), when not state-only,
  sees the same actions: PPO's unclipped samples against the expert's in-box actions.)
- **One observation normaliser.** PPO standardises observations with running statistics. The
  discriminator reads ``agent.normalize(obs)`` (and ``agent.normalize(next_obs)``) for expert and
  policy data alike. Raw expert observations against normalised policy ones would be classified by
  their scale alone.
- **h(s') is dropped at a true termination only** (the ``terminated`` flag of the rollout, replay
  or dataset). A time-limit truncation keeps ``gamma h(s')``: the episode was cut, the task goes on.
- ``gamma`` in f is the learner's discount. Then f differs from g by potential-based shaping, which
  leaves the learner's optimal policy unchanged.

Reward convention (``AIRLConfig.entropy_from_learner``). ``log D - log(1 - D) = f - log pi``, so
AIRL's policy objective is ``E[sum_t gamma^t (f - log pi)]``: reward f plus an entropy bonus of
weight 1. **The default, with PPO and with SAC, is the exact reward f - log pi** (DESIGN.md), with
PPO's own entropy bonus off (``ent_coef = 0``) so entropy is not counted twice. The alternative that
``imitation`` uses, reward f with PPO's ``ent_coef * H(pi)`` standing in for ``-log pi``
(``entropy_from_learner=True``), is kept as an option, but it is not equivalent where episodes end by
termination. The discriminator pushes f below 0 on the policy's states and nothing is earned after a
termination, so with reward f alone falling early is the best the policy can do: the termination
bias that DAC's absorbing states remove. As a *per-step reward*, ``-log pi`` (about +1.4 per action
dimension at std 1) pays for every step alive; PPO's bonus sits in the loss and pays nothing per
step. Measured on InvertedPendulum-v5 (2,000 expert transitions, 16k PPO steps, seed 0): reward f
learns to fall (evaluation return 2 with ent_coef 0.01 or 0), reward f - log pi balances (return
1000 from 10k steps). With SAC, the auto-tuned alpha then only adds entropy while the policy is below
its target entropy.

``reward_test`` = g, the disentangled reward, is exported at the end of ``train`` as
``run_dir/reward_g.pt`` (with the normaliser it expects). ``load_reward`` reads it back for
reward-transfer experiments (e.g. train a fresh policy on g on hardcore terrain).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from .adversarial import AdversarialConfig, AdversarialTrainer
from .data import TransitionDataset
from .discriminators import ACTIVATIONS, AIRLDiscriminator, AIRLDiscriminatorConfig, DiscBatch
from .io import atomic_torch_save, safe_torch_load
from .learners.ppo import PPO, PPOConfig, RunningMeanStd
from .learners.sac import SACConfig
from .nets import mlp

REWARD_FORMAT = "dacairl-airl-reward"


@dataclass
class AIRLConfig(AdversarialConfig):
    """Settings of AIRL: learner, discriminator, reward convention, expert data, D schedule.

    ``disc_updates_per_round`` left at None is set from ``learner`` when the config is made, so
    config.json records the value used.
    """

    learner: str = "ppo"
    """Policy optimiser: 'ppo' (as in the AIRL paper and ``imitation``) or 'sac'."""
    ppo: PPOConfig = field(default_factory=PPOConfig)
    """PPO settings (learner='ppo'): SB3's defaults (no entropy bonus: the reward carries -log pi)."""
    sac: SACConfig = field(default_factory=SACConfig)
    """SAC settings (learner='sac')."""
    disc: AIRLDiscriminatorConfig = field(default_factory=AIRLDiscriminatorConfig)
    """Discriminator: g (state-only by default) and h networks, learning rate, optional gradient penalty."""
    entropy_from_learner: bool = False
    """False: reward f - log pi = log D - log(1 - D) (the default, see the module docstring); True:
    reward f, with the learner's entropy bonus (set ppo.ent_coef > 0) supplying -log pi."""
    disc_updates_per_round: int | None = None
    """D steps per round (PPO: per rollout; SAC: per env step); None: 16 with PPO (two passes over a
    2048-step rollout at batch 256), 1 with SAC."""

    def __post_init__(self) -> None:
        if self.disc_updates_per_round is None:
            self.disc_updates_per_round = 16 if self.learner == "ppo" else 1


class AIRL(AdversarialTrainer):
    """AIRL: ``AIRLDiscriminator`` + PPO (or SAC); logit ``f - log pi`` with the current policy's log pi.

    | argument | meaning |
    |---|---|
    | expert   | the expert's ``TransitionDataset`` (or its file) |
    | config   | ``AIRLConfig`` |

    ``train(run, run_dir=..., resume=..., progress=..., callback=...)`` returns a ``TrainResult``;
    with a run folder, ``result.extra["reward_path"]`` is the exported g.
    """

    algo = "airl"
    learners = ("ppo", "sac")
    config: AIRLConfig
    disc: AIRLDiscriminator

    def __init__(self, expert: TransitionDataset | str | os.PathLike, config: AIRLConfig | None = None):
        super().__init__(expert, config or AIRLConfig())

    def build_discriminator(self, obs_dim: int, act_dim: int) -> AIRLDiscriminator:
        return AIRLDiscriminator(obs_dim, act_dim, self.learner_config().gamma, self.config.disc)

    def expert_transitions(self) -> DiscBatch:
        """Raw expert transitions; ``terminated`` is the dataset's true termination, not ``truncated``."""
        ds = self.expert
        return DiscBatch(*(torch.as_tensor(a, dtype=torch.float32)
                           for a in (ds.obs, ds.actions, ds.next_obs, ds.terminated)))

    def normalize(self, obs: torch.Tensor) -> torch.Tensor:
        """The learner's observation normaliser (PPO's running statistics; the identity for SAC)."""
        return self.learner.normalize(obs) if isinstance(self.learner, PPO) else obs

    @torch.no_grad()
    def prepare(self, batch: DiscBatch) -> DiscBatch:
        """Normalise s and s' as the learner does and attach log pi(a|s) of the current policy."""
        obs, next_obs = self.normalize(batch.obs), self.normalize(batch.next_obs)
        return DiscBatch(obs, batch.actions, next_obs, batch.terminated,
                         self.learner.actor.log_prob(obs, batch.actions))

    def reward(self, batch: DiscBatch) -> torch.Tensor:
        """``f`` (``entropy_from_learner``) or ``f - log pi``, from the current discriminator and policy."""
        return self.disc.reward(self.prepare(batch), entropy_from_learner=self.config.entropy_from_learner)

    def export(self, run_dir: Path) -> dict[str, str]:
        return {"reward_path": str(self.save_reward(run_dir / "reward_g.pt"))}

    def save_reward(self, path: str | os.PathLike) -> Path:
        """Write g and the observation normaliser it reads through (atomically); see ``load_reward``."""
        norm = isinstance(self.learner, PPO) and self.learner.config.normalize_obs
        return save_reward_g(path, self.disc, self.config.disc, self.expert.env_id,
                             self.learner.obs_rms if norm else None,
                             {"algo": self.algo, "learner": self.config.learner, "disc_updates": self.disc_updates})


def save_reward_g(path: str | os.PathLike, disc: AIRLDiscriminator, cfg: AIRLDiscriminatorConfig, env_id: str,
                  rms: RunningMeanStd | None, meta: dict[str, Any]) -> Path:
    """Write an AIRL discriminator's reward g (and the normaliser ``rms`` it reads through, if any)."""
    return atomic_torch_save(path, {
        "format": REWARD_FORMAT,
        "version": 1,
        "env_id": env_id,
        "obs_dim": disc.obs_dim,
        "act_dim": disc.act_dim,
        "state_only": cfg.state_only,
        "hidden": [int(h) for h in cfg.reward_hidden],
        "activation": cfg.activation,
        "obs_mean": rms.mean_f32.clone() if rms else None,
        "obs_std": rms.std_f32.clone() if rms else None,
        "obs_clip": float(rms.clip) if rms else None,
        "state_dict": {k: v.detach().clone() for k, v in disc.g.state_dict().items()},
        "meta": meta,
    })


class AIRLReward:
    """AIRL's exported reward g on *raw* env observations: ``reward(obs)`` or ``reward(obs, actions)``.

    Observations are normalised with the statistics saved beside g (PPO's, at the end of training),
    exactly as the discriminator read them. The result has shape ``(B,)`` for a batch, ``()`` for one
    observation.
    """

    def __init__(self, payload: dict[str, Any]):
        self.env_id: str = payload["env_id"]
        self.obs_dim: int = payload["obs_dim"]
        self.act_dim: int = payload["act_dim"]
        self.state_only: bool = payload["state_only"]
        self.meta: dict[str, Any] = payload["meta"]
        self.obs_mean, self.obs_std = payload["obs_mean"], payload["obs_std"]
        self.obs_clip = payload["obs_clip"]
        in_dim = self.obs_dim + (0 if self.state_only else self.act_dim)
        self.g = mlp(in_dim, 1, payload["hidden"], ACTIVATIONS[payload["activation"]])
        self.g.load_state_dict(payload["state_dict"])
        self.g.eval()

    @torch.no_grad()
    def __call__(self, obs: np.ndarray, actions: np.ndarray | None = None) -> np.ndarray:
        x = torch.as_tensor(np.asarray(obs, dtype=np.float32))
        if x.shape[-1] != self.obs_dim:
            raise ValueError(f"observation has shape {tuple(x.shape)}; this reward ({self.env_id}) expects "
                             f"{self.obs_dim} features")
        if self.obs_mean is not None:
            x = torch.clamp((x - self.obs_mean) / self.obs_std, -self.obs_clip, self.obs_clip)
        if not self.state_only:
            if actions is None:
                raise ValueError("this AIRL reward is g(s, a): pass actions")
            x = torch.cat([x, torch.as_tensor(np.asarray(actions, dtype=np.float32))], dim=-1)
        return self.g(x).squeeze(-1).numpy()

    def __repr__(self) -> str:
        kind = "g(s)" if self.state_only else "g(s, a)"
        return f"AIRLReward({kind}, env={self.env_id!r}, obs_dim={self.obs_dim})"


def load_reward(path: str | os.PathLike) -> AIRLReward:
    """Load a reward file written by ``AIRL.save_reward`` (``weights_only=True``)."""
    payload = safe_torch_load(path)
    if not isinstance(payload, dict) or payload.get("format") != REWARD_FORMAT:
        raise ValueError(f"{path} is not an AIRL reward file (no '{REWARD_FORMAT}' header)")
    return AIRLReward(payload)
