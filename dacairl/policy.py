"""Saved policies: one file format for every policy the project trains, and ``load_policy``.

A policy file is a ``torch.save`` of plain tensors and Python values (loadable with
``weights_only=True``): the actor's state dict plus what is needed to rebuild and use it
(kind, sizes, action box, whether observations carry the absorbing indicator, observation
normalisation) and free-form metadata (env id, steps, seed ...).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import torch
from torch import nn

from dacairl.io import atomic_torch_save, safe_torch_load
from dacairl.nets import DeterministicActor, DiagGaussianActor, SquashedGaussianActor

FORMAT = "dacairl-policy"
KINDS = ("gaussian", "deterministic", "diag_gaussian")
#: The actor class of each policy kind: SAC's tanh-squashed Gaussian, TD3's deterministic actor, and
#: PPO's unsquashed Gaussian whose samples are clipped to the action box.
ACTORS: dict[str, type[nn.Module]] = {
    "gaussian": SquashedGaussianActor,
    "deterministic": DeterministicActor,
    "diag_gaussian": DiagGaussianActor,
}


def save_policy(
    path: str | os.PathLike,
    actor: nn.Module,
    *,
    kind: str,
    obs_dim: int,
    act_dim: int,
    hidden: Sequence[int],
    low: Sequence[float],
    high: Sequence[float],
    absorbing: bool = False,
    obs_mean: np.ndarray | None = None,
    obs_std: np.ndarray | None = None,
    meta: dict[str, Any] | None = None,
) -> Path:
    """Write ``actor`` as a policy file (atomically). ``obs_dim`` excludes the absorbing indicator."""
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
    payload = {
        "format": FORMAT,
        "version": 1,
        "kind": kind,
        "obs_dim": int(obs_dim),
        "act_dim": int(act_dim),
        "hidden": [int(h) for h in hidden],
        "low": [float(x) for x in low],
        "high": [float(x) for x in high],
        "absorbing": bool(absorbing),
        "obs_mean": None if obs_mean is None else torch.as_tensor(obs_mean, dtype=torch.float32),
        "obs_std": None if obs_std is None else torch.as_tensor(obs_std, dtype=torch.float32),
        "state_dict": {k: v.detach().cpu().clone() for k, v in actor.state_dict().items()},
        "meta": meta or {},
    }
    return atomic_torch_save(path, payload)


class Policy:
    """A trained policy: ``act(obs, deterministic=True)`` maps observations to env actions.

    ``obs`` may be one observation ``(obs_dim,)`` or a batch ``(B, obs_dim)``; the result has the
    matching shape ``(act_dim,)`` or ``(B, act_dim)`` and lies in the env's action box.
    """

    def __init__(self, payload: dict[str, Any]):
        self.kind: str = payload["kind"]
        self.obs_dim: int = payload["obs_dim"]
        self.act_dim: int = payload["act_dim"]
        self.hidden: list[int] = payload["hidden"]
        self.low = np.asarray(payload["low"], dtype=np.float32)
        self.high = np.asarray(payload["high"], dtype=np.float32)
        self.absorbing: bool = payload["absorbing"]
        self.meta: dict[str, Any] = payload["meta"]
        self.obs_mean = payload.get("obs_mean")
        self.obs_std = payload.get("obs_std")
        in_dim = self.obs_dim + (1 if self.absorbing else 0)
        self.actor = ACTORS[self.kind](in_dim, self.act_dim, self.low, self.high, self.hidden)
        self.actor.load_state_dict(payload["state_dict"])
        self.actor.eval()
        self._generator = torch.Generator().manual_seed(0)

    @property
    def env_id(self) -> str | None:
        return self.meta.get("env_id")

    def seed(self, seed: int) -> None:
        """Seed the sampling of stochastic actions (``deterministic=False``)."""
        self._generator.manual_seed(seed)

    def preprocess(self, obs: np.ndarray) -> torch.Tensor:
        """Validate, normalise and (if needed) add the absorbing indicator; returns a float tensor."""
        x = np.asarray(obs, dtype=np.float32)
        if x.ndim not in (1, 2) or x.shape[-1] != self.obs_dim:
            raise ValueError(
                f"observation has shape {x.shape}; this policy ({self.env_id}) expects "
                f"({self.obs_dim},) or (batch, {self.obs_dim})"
            )
        if not np.all(np.isfinite(x)):
            raise ValueError("observation contains NaN or inf")
        t = torch.from_numpy(x)
        if self.obs_mean is not None:
            t = torch.clamp((t - self.obs_mean) / self.obs_std, -10.0, 10.0)
        if self.absorbing:
            t = torch.cat([t, torch.zeros(t.shape[:-1] + (1,))], dim=-1)
        return t

    @torch.no_grad()
    def act(self, obs: np.ndarray, deterministic: bool = True) -> np.ndarray:
        t = self.preprocess(obs)
        if self.kind == "gaussian":
            if deterministic:
                a, _ = self.actor(t, deterministic=True, with_log_prob=False)
            else:
                mu, log_std = self.actor._dist(t)
                u = mu + log_std.exp() * torch.randn(mu.shape, generator=self._generator)
                a = self.actor.scaler.to_env(torch.tanh(u))
        elif self.kind == "diag_gaussian":
            a = self.actor.mean_net(t)
            if not deterministic:
                a = a + self.actor.log_std.exp() * torch.randn(a.shape, generator=self._generator)
        else:
            if not deterministic:
                raise ValueError("a deterministic (TD3) policy has no stochastic actions; use deterministic=True")
            a = self.actor(t)
        return np.clip(a.numpy(), self.low, self.high)

    __call__ = act

    def __repr__(self) -> str:
        return f"Policy(kind={self.kind!r}, env={self.env_id!r}, obs_dim={self.obs_dim}, act_dim={self.act_dim})"


def load_policy(path: str | os.PathLike) -> Policy:
    """Load a policy file written by ``save_policy`` (``weights_only=True``; clear errors otherwise)."""
    payload = safe_torch_load(path)
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise ValueError(f"{path} is not a dacairl policy file (no '{FORMAT}' header)")
    if payload.get("kind") not in KINDS:
        raise ValueError(f"{path}: unknown policy kind {payload.get('kind')!r}")
    try:
        return Policy(payload)
    except (KeyError, RuntimeError, TypeError, ValueError) as exc:
        raise ValueError(f"{path}: policy file is incomplete or inconsistent ({exc})") from None
