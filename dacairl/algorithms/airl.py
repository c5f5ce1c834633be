"""Adversarial Inverse Reinforcement Learning (Fu et al., 2018), with PPO (default) or SAC.

The discriminator is ``D(s, a, s') = sigmoid(f(s, a, s') - log pi(a|s))`` with the shaped reward
``f = g(s) + gamma (1 - terminated) h(s') - h(s)`` (``dacairl.algorithms.discriminators.AIRLDiscriminator``;
state-only g by default, the reward that transfers to new dynamics). Pseudocode with PPO::

    for each rollout of pi (n_steps x n_envs transitions):
        disc_updates_per_round x: one D step on B expert vs B rollout transitions, where both
            batches are read through the SAME normaliser as PPO's (agent.normalize) and carry
            log pi(a|s) of the CURRENT policy
        rewards of the rollout from the D just trained: f - log pi, and at a true termination
            also the absorbing state's discounted future (see "Terminations" below)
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
- **Terminations** (see below): only a true termination (the ``terminated`` flag of the rollout,
  replay or dataset) ends the task. A time-limit truncation keeps ``gamma h(s')``: the episode was
  cut, the task goes on.
- ``gamma`` in f is the learner's discount. Then f differs from g by potential-based shaping, which
  leaves the learner's optimal policy unchanged.

Reward convention (``AIRLConfig.entropy_from_learner``). ``log D - log(1 - D) = f - log pi``, so
AIRL's policy objective is ``E[sum_t gamma^t (f - log pi)]``: reward f plus an entropy bonus of
weight 1. **With PPO the default is the exact reward f - log pi** (DESIGN.md), with PPO's own entropy
bonus off (``ent_coef = 0``) so entropy is not counted twice. The alternative that ``imitation``
uses, reward f with PPO's ``ent_coef * H(pi)`` standing in for ``-log pi``
(``entropy_from_learner=True``), is kept as an option, but it is not equivalent where episodes end by
termination. The discriminator pushes f below 0 on the policy's states and nothing is earned after a
termination, so with reward f alone falling early is the best the policy can do: the termination
bias that DAC's absorbing states remove. As a *per-step reward*, ``-log pi`` (about +1.4 per action
dimension at std 1) pays for every step alive; PPO's bonus sits in the loss and pays nothing per
step. Measured on InvertedPendulum-v5 (2,000 expert transitions, 16k PPO steps, seed 0): reward f
learns to fall (evaluation return 2 with ent_coef 0.01 or 0), reward f - log pi balances (return
1000 from 10k steps).

**With SAC the default is reward f** (``entropy_from_learner`` None resolves to True): SAC's soft
Bellman backup already pays ``-temp log pi(a'|s')`` per step, at the policy's *own* next actions, which
is the ``-log pi`` term of AIRL's objective (with SAC's tuned temperature for weight). The exact
``f - log pi(a|s)`` would count entropy twice, and at the *replay's* actions: the critic then learns
that actions the current policy finds unlikely are worth more, the actor follows, and the policy
collapses. Measured on InvertedPendulum-v5 (absorbing states, 50k expert transitions, seed 0): with
reward f - log pi the evaluation return reached 80 at 7.5k steps, then the entropy fell to -47 and the
policy fell at once (return 2 at 15k).

**With SAC the temperature is fixed at 1** (``AIRLConfig.sac_temperature``): reward f plus SAC's entropy
term at weight 1 is AIRL's objective exactly, while SAC's usual tuning (towards entropy ``-dim(a)``)
is another objective, and it lets the policy get so narrow that the expert's actions become very
improbable under it. Then D is satisfied on the expert side by ``log pi`` alone, f only moves down on
the policy's states, every living step earns less than the absorbing state, and falling wins.
Measured on BipedalWalker-v3 (30k expert transitions, seed 0, absorbing states, reward f): with the tuned
temperature (0.03-0.1) the policy fell by 15k steps (evaluation -118, f about -6.4 per step even with a
density floor under log pi; without one D's logits drifted to +399 / -96); at temperature 1 D stayed
bounded (logits about +-1.2), the entropy near 2.4, and the policy stood without falling (evaluation
-22 at 20k steps) but did not yet walk.

Terminations: absorbing states (``AIRLConfig.absorbing``, the default with PPO). The discriminator
beats the policy, so the policy's rewards ``f - log pi`` are mostly negative, and in Fu et al.'s
form nothing follows a termination (h(s') dropped, no bootstrap): ending the episode is then the
best thing the policy can do. Measured on InvertedPendulum-v5 (50k expert transitions, the sanity
preset's 100k steps, seed 0): the policy learns to fall within a few steps (evaluation return 2),
with or without a gradient penalty on D. The fix is DAC's (Kostrikov et al., 2019): a termination
leads to an absorbing state ``s_a = [0..0, 1]`` (one indicator feature, on the discriminator's inputs
only; the policy never acts there) that loops to itself with a zero action. The expert data gets
``(s, a, s_a)`` and one ``(s_a, 0, s_a)`` row per termination, each rollout the same, so D learns
what the absorbing state is worth (in ``log pi`` the self-loop counts 0: the policy has no choice
there). The learner's return keeps it: at a termination PPO's reward gains the absorbing state's
discounted future ``gamma r(s_a) / (1 - gamma)``, ``r(s_a) = g(s_a) + (gamma - 1) h(s_a)``, since PPO
does not bootstrap there. With it the same run balances the pole (1000 from 61k steps). ``absorbing=False``
keeps Fu et al.'s form (h(s') dropped at a termination); SAC runs use it (absorbing states for the
off-policy AIRL are not implemented).

With SAC, a gradient penalty on f by default (``AIRLDiscriminatorConfig.grad_penalty`` None resolves to
``SAC_GRAD_PENALTY`` = 10 with SAC, 0 with PPO). Without it AIRL on SAC diverges on BipedalWalker: the
tanh-squashed policy gives the expert's often saturated actions a tiny density, so D separates expert from
policy by ``log pi`` alone, its expert-side loss saturates, and the policy side drives f down without bound.
Measured (30k expert transitions, seed 0, learning starts 1000): after 5k steps the expert logit was +166,
the policy logit -255, the reward -241 per step; with the penalty, +2.0, -1.7 and -1.7. That keeps D
bounded; that AIRL on SAC then *learns* BipedalWalker is not shown yet (a 30k-step run still fell).

``reward_test`` = g, the disentangled reward, is exported at the end of ``train`` as
``run_dir/reward_g.pt`` (with the normaliser it expects). ``load_reward`` reads it back for
reward-transfer experiments (e.g. train a fresh policy on g on hardcore terrain).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from dacairl.algorithms.adversarial import AdversarialConfig, AdversarialTrainer, rollout_batch
from dacairl.data import TransitionDataset
from dacairl.algorithms.discriminators import ACTIVATIONS, AIRLDiscriminator, AIRLDiscriminatorConfig, DiscBatch, with_default_penalty
from dacairl.io import atomic_torch_save, safe_torch_load
from dacairl.learners.ppo import PPO, PPOConfig, Rollout, RunningMeanStd
from dacairl.learners.replay import absorbing_rows
from dacairl.learners.sac import SACConfig
from dacairl.nets import mlp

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
    entropy_from_learner: bool | None = None
    """False: reward f - log pi = log D - log(1 - D); True: reward f, with the learner's entropy term
    supplying -log pi (SAC's soft backup; PPO's bonus, set ppo.ent_coef > 0). None: False with PPO,
    True with SAC (see the module docstring)."""
    disc_updates_per_round: int | None = None
    """D steps per round (PPO: per rollout; SAC: per env step); None: 16 with PPO (two passes over a
    2048-step rollout at batch 256), 1 with SAC."""
    sac_temperature: float | None = 1.0
    """SAC only: its entropy weight, fixed (``sac.autotune`` off, ``sac.init_alpha`` this). AIRL's objective
    ``E[sum_t gamma^t (f - log pi)]`` has weight 1, which reward f with SAC at temperature 1 is exactly;
    None keeps the ``sac`` settings (auto-tuned by default). See the module docstring."""
    disc_recent: int | None = None
    """SAC only: the discriminator's policy transitions come from the last N replay transitions (None: the
    whole replay). Its logit scores them with the *current* policy's log pi, which fits the actions of
    recent policies better than those of old ones (an option to try; not measured to help yet)."""
    entropy_weight: float = 1.0
    """Weight w of the entropy term in the learner's reward ``f - w log pi`` (``entropy_from_learner``
    False). 1 is ``log D - log(1 - D)`` exactly; inverse_rl's AIRL weighs it 0.1. The discriminator's logit
    keeps ``f - log pi`` whatever w is."""
    absorbing: bool | None = None
    """A true termination leads to an absorbing state that the discriminator scores and the return
    keeps (see "Terminations" in the module docstring); False: h(s') is dropped and nothing follows
    (Fu et al.). None: True."""

    def __post_init__(self) -> None:
        if self.disc_updates_per_round is None:
            self.disc_updates_per_round = 16 if self.learner == "ppo" else 1
        if self.absorbing is None:
            self.absorbing = True
        if self.entropy_from_learner is None:
            self.entropy_from_learner = self.learner != "ppo"
        if not self.entropy_weight >= 0:
            raise ValueError(f"entropy_weight must be >= 0, got {self.entropy_weight}")
        if self.sac_temperature is not None:
            if not self.sac_temperature > 0:
                raise ValueError(f"sac_temperature must be > 0 (or None), got {self.sac_temperature}")
            if self.learner == "sac":
                self.sac = replace(self.sac, autotune=False, init_alpha=float(self.sac_temperature))
        if self.disc_recent is not None and (self.learner == "ppo" or self.disc_recent < 1):
            raise ValueError(f"disc_recent (the last N replay transitions for the discriminator) must be None or "
                             f">= 1, and only with an off-policy learner; got {self.disc_recent} with {self.learner}")
        self.disc = with_default_penalty(self.disc, self.learner)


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

    @property
    def learner_absorbing(self) -> bool:
        """With SAC the learner acts on wrapped observations, as DAC's does; PPO reads raw ones."""
        return bool(self.config.absorbing) and self.config.learner != "ppo"

    def build_discriminator(self, obs_dim: int, act_dim: int) -> AIRLDiscriminator:
        # PPO's observations lack the absorbing indicator that its discriminator reads (see prepare)
        extra = 1 if self.config.absorbing and not self.learner_absorbing else 0
        return AIRLDiscriminator(obs_dim + extra, act_dim, self.learner_config().gamma, self.config.disc)

    def expert_transitions(self) -> DiscBatch:
        """Raw expert transitions; ``terminated`` is the dataset's true termination, not ``truncated``.

        With absorbing states, one self-loop row (s_a, 0, s_a) per termination follows, as
        ``data.to_absorbing`` does for DAC; with SAC the rows are wrapped as DAC's are."""
        if self.learner_absorbing:
            return self.wrapped_expert_transitions()
        batch = self.raw_expert_transitions()
        return with_absorbing_rows(batch) if self.config.absorbing else batch

    def sample_policy(self, n: int, recent: int | None = None) -> DiscBatch:
        """Replay transitions for the discriminator, from the last ``config.disc_recent`` if set."""
        return super().sample_policy(n, self.config.disc_recent if recent is None else recent)

    def normalize(self, obs: torch.Tensor) -> torch.Tensor:
        """The learner's observation normaliser (PPO's running statistics; the identity for SAC)."""
        return self.learner.normalize(obs) if isinstance(self.learner, PPO) else obs

    @torch.no_grad()
    def prepare(self, batch: DiscBatch) -> DiscBatch:
        """Normalise s and s' as the learner does and attach log pi(a|s) of the current policy.

        With absorbing states: every observation gets the indicator feature (0), a termination's s'
        becomes s_a = [0..0, 1] and its ``terminated`` 0, and a self-loop row is (s_a, 0, s_a) with
        log pi = 0 (the policy has no choice there)."""
        if self.learner_absorbing:  # already wrapped (SAC's replay, the expert data)
            return with_wrapped_log_prob(batch, self.learner.actor)
        obs, next_obs = self.normalize(batch.obs), self.normalize(batch.next_obs)
        log_prob = self.learner.actor.log_prob(obs, batch.actions)
        if not self.config.absorbing:
            return DiscBatch(obs, batch.actions, next_obs, batch.terminated, log_prob)
        n = obs.shape[0]
        loop = torch.zeros(n) if batch.absorbing is None else batch.absorbing
        s_a = torch.cat([torch.zeros(obs.shape[1]), torch.ones(1)])
        zero = torch.zeros(n, 1)
        obs = torch.where(loop[:, None] > 0, s_a, torch.cat([obs, zero], dim=1))
        ends = (batch.terminated > 0) | (loop > 0)
        next_obs = torch.where(ends[:, None], s_a, torch.cat([next_obs, zero], dim=1))
        actions = torch.where(loop[:, None] > 0, 0.0, batch.actions)
        log_prob = torch.where(loop > 0, 0.0, log_prob)
        return DiscBatch(obs, actions, next_obs, torch.zeros(n), log_prob)

    def reward(self, batch: DiscBatch) -> torch.Tensor:
        """``f`` (``entropy_from_learner``) or ``f - w log pi``, from the current discriminator and policy."""
        return self.disc.reward(self.prepare(batch), entropy_from_learner=self.config.entropy_from_learner,
                                entropy_weight=self.config.entropy_weight)

    def rollout_reward(self, rollout: Rollout) -> torch.Tensor:
        """PPO's rewards ``(T, N)``; with absorbing states a termination also earns the absorbing state's
        discounted future, ``gamma r(s_a) / (1 - gamma)``, since PPO does not bootstrap there."""
        rewards = super().rollout_reward(rollout)
        if not self.config.absorbing:
            return rewards
        gamma = self.learner_config().gamma
        return rewards + rollout.terminated * (gamma * self.absorbing_reward() / (1.0 - gamma))

    def absorbing_reward(self) -> torch.Tensor:
        """The reward of one step in the absorbing state, ``f(s_a, 0, s_a) = g(s_a) + (gamma - 1) h(s_a)``."""
        loop = with_absorbing_rows(DiscBatch(torch.zeros(0, self.disc.obs_dim - 1), torch.zeros(0, self.disc.act_dim),
                                             torch.zeros(0, self.disc.obs_dim - 1), torch.ones(0)), count=1)
        return self.reward(loop)[0]

    def policy_transitions(self, rollout: Rollout) -> DiscBatch:
        """A rollout's transitions for the discriminator (and, with absorbing states, a self-loop row after
        each termination, as the expert data has)."""
        batch = rollout_batch(rollout)
        return with_absorbing_rows(batch) if self.config.absorbing else batch

    def export(self, run_dir: Path) -> dict[str, str]:
        return {"reward_path": str(self.save_reward(run_dir / "reward_g.pt"))}

    def save_reward(self, path: str | os.PathLike) -> Path:
        """Write g and the observation normaliser it reads through (atomically); see ``load_reward``."""
        norm = isinstance(self.learner, PPO) and self.learner.config.normalize_obs
        return save_reward_g(path, self.disc, self.config.disc, self.expert.env_id,
                             self.learner.obs_rms if norm else None,
                             {"algo": self.algo, "learner": self.config.learner, "disc_updates": self.disc_updates},
                             absorbing=bool(self.config.absorbing))


def save_reward_g(path: str | os.PathLike, disc: AIRLDiscriminator, cfg: AIRLDiscriminatorConfig, env_id: str,
                  rms: RunningMeanStd | None, meta: dict[str, Any], absorbing: bool = False) -> Path:
    """Write an AIRL discriminator's reward g (and the normaliser ``rms`` it reads through, if any).

    With ``absorbing``, g reads one more feature, the absorbing-state indicator; ``obs_dim`` is the
    env's and ``AIRLReward`` appends the indicator (0: an ordinary state)."""
    return atomic_torch_save(path, {
        "format": REWARD_FORMAT,
        "version": 1,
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
        "meta": meta,
    })


def with_wrapped_log_prob(batch: DiscBatch, actor) -> DiscBatch:
    """Wrapped rows (absorbing indicator last) with ``actor``'s log pi(a|s), 0 in the self-loop
    ``(s_a, 0, s_a)`` where the indicator is 1 (the policy has no choice there)."""
    log_prob = torch.where(absorbing_rows(batch.obs), 0.0, actor.log_prob(batch.obs, batch.actions))
    return DiscBatch(batch.obs, batch.actions, batch.next_obs, batch.terminated, log_prob)


def with_absorbing_rows(batch: DiscBatch, count: int | None = None) -> DiscBatch:
    """``batch`` (absorbing 0) followed by ``count`` self-loop rows (absorbing 1; default: one per termination)."""
    n_loops = int(batch.terminated.sum().item()) if count is None else count
    obs_dim, act_dim = batch.obs.shape[1], batch.actions.shape[1]
    zeros = torch.zeros(n_loops, obs_dim)
    return DiscBatch(torch.cat([batch.obs, zeros]), torch.cat([batch.actions, torch.zeros(n_loops, act_dim)]),
                     torch.cat([batch.next_obs, zeros]), torch.cat([batch.terminated, torch.zeros(n_loops)]),
                     None, torch.cat([torch.zeros(len(batch.obs)), torch.ones(n_loops)]))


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
        self.absorbing: bool = bool(payload.get("absorbing", False))
        in_dim = self.obs_dim + (1 if self.absorbing else 0) + (0 if self.state_only else self.act_dim)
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
        if self.absorbing:  # an ordinary state: indicator 0
            x = torch.cat([x, torch.zeros(*x.shape[:-1], 1)], dim=-1)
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
