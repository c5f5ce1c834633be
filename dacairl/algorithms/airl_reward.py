"""AIRL's exported reward: the file ``AIRL`` (and DAC-regulated AIRL) writes at the end of training, and
``AIRLReward``, which scores raw env observations with it.

The file holds g, the shaping potential h, the discount gamma of f = g + gamma h(s') - h(s) and the
observation normaliser they read through (PPO's running statistics; none with SAC). ``load_reward`` returns
an ``AIRLReward`` that scores raw observations, the absorbing state (``absorbing_reward`` = g(s_a)) and a
termination (``reward(obs, terminated=...)``), e.g. to train a fresh policy on g on hardcore terrain
(``dacairl.algorithms.reward_transfer``).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
import torch

from dacairl.algorithms.discriminators import ACTIVATIONS, AIRLDiscriminator, AIRLDiscriminatorConfig
from dacairl.io import atomic_torch_save, safe_torch_load
from dacairl.learners.ppo import RunningMeanStd
from dacairl.nets import mlp

REWARD_FORMAT = "dacairl-airl-reward"
#: Version 2 adds the potential h and the discount gamma; version 1 files (g only) still load.
REWARD_VERSION = 2


def save_reward_g(path: str | os.PathLike, disc: AIRLDiscriminator, cfg: AIRLDiscriminatorConfig, env_id: str,
                  rms: RunningMeanStd | None, meta: dict[str, Any], absorbing: bool = False) -> Path:
    """Write an AIRL discriminator's reward g, its potential h, the discount of f and the normaliser ``rms``
    they read through (if any), atomically; ``load_reward`` reads it back.

    With ``absorbing``, g and h read one more feature, the absorbing-state indicator; ``obs_dim`` is the
    env's, ``AIRLReward`` appends the indicator (0: an ordinary state) and scores s_a itself."""
    return atomic_torch_save(path, {
        "format": REWARD_FORMAT,
        "version": REWARD_VERSION,
        "env_id": env_id,
        "absorbing": absorbing,
        "obs_dim": disc.obs_dim - (1 if absorbing else 0),
        "act_dim": disc.act_dim,
        "state_only": cfg.state_only,
        "hidden": [int(h) for h in cfg.reward_hidden],
        "activation": cfg.activation,
        "obs_mean": rms.mean_f32.clone() if rms else None,
        "obs_std": rms.std_f32.clone() if rms else None,
        "obs_clip": float(rms.clip) if rms else None,
        "state_dict": {k: v.detach().clone() for k, v in disc.g.state_dict().items()},
        "gamma": float(disc.gamma),
        "potential_hidden": [int(h) for h in cfg.potential_hidden],
        "potential_state_dict": {k: v.detach().clone() for k, v in disc.h.state_dict().items()},
        "meta": meta,
    })


class AIRLReward:
    """AIRL's exported reward on *raw* env observations, for reward transfer (e.g. a fresh policy trained on
    g on hardcore terrain).

    | call | value |
    |---|---|
    | ``reward(obs)``, ``reward(obs, actions)`` | g(s) (or g(s, a)) of ordinary states |
    | ``reward(obs, terminated=flags)`` | plus ``gamma g(s_a) / (1 - gamma)`` where a flag is 1 |
    | ``absorbing_reward`` | g(s_a), one step in the absorbing state |
    | ``potential(obs)`` | the shaping potential h(s) (files of version 2) |

    A learner that does not bootstrap at a termination (PPO) needs ``terminated`` so that ending the
    episode is worth what the discriminator says; one that wraps terminations itself needs
    ``absorbing_reward``.

    Observations are normalised with the statistics saved beside g (PPO's, at the end of training), exactly
    as the discriminator read them; s_a is the indicator state ``[0..0, 1]`` of the discriminator's inputs
    (and the zero action for g(s, a)). Without absorbing states (Fu et al.'s form) nothing follows a
    termination: ``absorbing_reward`` is None and ``terminated`` adds 0. Results have shape ``(B,)`` for a
    batch, ``()`` for one observation.
    """

    def __init__(self, payload: dict[str, Any]):
        self.version: int = int(payload.get("version", 1))
        if self.version > REWARD_VERSION:
            raise ValueError(f"this reward file has version {self.version}; this dacairl reads versions up to "
                             f"{REWARD_VERSION}")
        self.env_id: str = payload["env_id"]
        self.obs_dim: int = payload["obs_dim"]
        self.act_dim: int = payload["act_dim"]
        self.state_only: bool = payload["state_only"]
        self.meta: dict[str, Any] = payload["meta"]
        self.obs_mean, self.obs_std = payload["obs_mean"], payload["obs_std"]
        self.obs_clip = payload["obs_clip"]
        self.absorbing: bool = bool(payload.get("absorbing", False))
        #: The discount of f = g + gamma h(s') - h(s) in training (version 1 files do not record it).
        self.gamma: float | None = payload.get("gamma")
        activation = ACTIVATIONS[payload["activation"]]
        state_dim = self.obs_dim + (1 if self.absorbing else 0)
        self.g = mlp(state_dim + (0 if self.state_only else self.act_dim), 1, payload["hidden"], activation)
        self.g.load_state_dict(payload["state_dict"])
        self.g.eval()
        self.h = None
        if "potential_state_dict" in payload:
            self.h = mlp(state_dim, 1, payload["potential_hidden"], activation)
            self.h.load_state_dict(payload["potential_state_dict"])
            self.h.eval()

    def _states(self, obs: np.ndarray) -> torch.Tensor:
        """Raw observations -> the discriminator's state inputs (normalised; indicator 0 if absorbing)."""
        x = torch.as_tensor(np.asarray(obs, dtype=np.float32))
        if x.shape[-1] != self.obs_dim:
            raise ValueError(f"observation has shape {tuple(x.shape)}; this reward ({self.env_id}) expects "
                             f"{self.obs_dim} features")
        if self.obs_mean is not None:
            x = torch.clamp((x - self.obs_mean) / self.obs_std, -self.obs_clip, self.obs_clip)
        if self.absorbing:
            x = torch.cat([x, torch.zeros(*x.shape[:-1], 1)], dim=-1)
        return x

    def _g(self, states: torch.Tensor, actions: np.ndarray | torch.Tensor | None) -> torch.Tensor:
        if not self.state_only:
            if actions is None:
                raise ValueError("this AIRL reward is g(s, a): pass actions")
            states = torch.cat([states, torch.as_tensor(np.asarray(actions, dtype=np.float32))], dim=-1)
        return self.g(states).squeeze(-1)

    @torch.no_grad()
    def __call__(self, obs: np.ndarray, actions: np.ndarray | None = None, *,
                 terminated: np.ndarray | None = None, gamma: float | None = None) -> np.ndarray:
        """g of ``obs`` (and ``actions``); with ``terminated``, plus ``gamma g(s_a) / (1 - gamma)`` where it is
        1, ``gamma`` the learner's discount (default: the one AIRL trained with)."""
        r = self._g(self._states(obs), actions).numpy()
        if terminated is None or not self.absorbing:
            return r
        flags = np.asarray(terminated, dtype=np.float32)
        if flags.shape != r.shape:
            raise ValueError(f"terminated has shape {flags.shape}; the observations give {r.shape}")
        return r + flags * np.float32(self.termination_value(gamma))

    @property
    def absorbing_reward(self) -> float | None:
        """g(s_a): the reward of one step in the absorbing state (None without absorbing states)."""
        if not self.absorbing:
            return None
        s_a = torch.cat([torch.zeros(1, self.obs_dim), torch.ones(1, 1)], dim=-1)
        with torch.no_grad():
            return float(self._g(s_a, None if self.state_only else np.zeros((1, self.act_dim)))[0])

    def termination_value(self, gamma: float | None = None) -> float:
        """``gamma g(s_a) / (1 - gamma)``: the discounted future of the absorbing state after a termination
        (0 without absorbing states); ``gamma`` defaults to the discount AIRL trained with."""
        if not self.absorbing:
            return 0.0
        gamma = self.gamma if gamma is None else gamma
        if gamma is None:
            raise ValueError("this reward file (version 1) does not record AIRL's discount: pass gamma")
        if not 0.0 <= gamma < 1.0:
            raise ValueError(f"gamma must be in [0, 1), got {gamma}")
        return gamma * self.absorbing_reward / (1.0 - gamma)

    @torch.no_grad()
    def potential(self, obs: np.ndarray) -> np.ndarray:
        """The shaping potential h of raw observations (as the discriminator read them)."""
        if self.h is None:
            raise ValueError("this reward file (version 1) holds g only, not the potential h")
        return self.h(self._states(obs)).squeeze(-1).numpy()

    def __repr__(self) -> str:
        kind = "g(s)" if self.state_only else "g(s, a)"
        return f"AIRLReward({kind}, env={self.env_id!r}, obs_dim={self.obs_dim}, absorbing={self.absorbing})"


def load_reward(path: str | os.PathLike, env_id: str | None = None) -> AIRLReward:
    """Load a reward file written by ``save_reward_g`` (``AIRL.save_reward``, ``Mixed.save_reward``) with
    ``weights_only=True``; with ``env_id``, refuse a reward learned on another environment."""
    payload = safe_torch_load(path)
    if not isinstance(payload, dict) or payload.get("format") != REWARD_FORMAT:
        raise ValueError(f"{path} is not an AIRL reward file (no '{REWARD_FORMAT}' header)")
    if env_id is not None and payload.get("env_id") != env_id:
        raise ValueError(f"{path} is a reward learned on {payload.get('env_id')!r}, not on {env_id!r}")
    return AIRLReward(payload)
