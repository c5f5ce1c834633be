"""Adversarial Inverse Reinforcement Learning (Fu et al., 2018), with PPO (default) or SAC.

Fu et al. train the policy with TRPO (inverse_rl's ``IRLTRPO``); PPO stands in for it, as in ``imitation``.

The discriminator is ``D(s, a, s') = sigmoid(f(s, a, s') - log pi(a|s))`` with the shaped reward
``f = g(s) + gamma (1 - terminated) h(s') - h(s)`` (``AIRLDiscriminator``; a state-only g by default, the
reward that transfers to new dynamics). ``gamma`` is the learner's discount, so f differs from g by
potential-based shaping, which leaves the optimal policy unchanged. Pseudocode with PPO::

    expert data: a true termination leads to s_a = [0..0, 1], plus one row (s_a, 0, s_a)      (absorbing)
    for each rollout of pi (n_steps x n_envs transitions), wrapped the same way:
        disc_updates_per_round x: one D step on B expert vs B rollout transitions, each batch
            read through PPO's observation normaliser      # raw vs normalised is told apart by scale alone
            with log pi(a|s) of the CURRENT policy          # a stored log pi scores a policy that is gone
            loss: BCE of the concatenated batch (the mean of the two halves, as ``imitation``)
        rewards from the D just trained: r = f - w log pi   (w = entropy_weight: 0.1; 1 is log D - log(1 - D))
            at a true termination also gamma r(s_a) / (1 - gamma), r(s_a) = g(s_a) + (gamma - 1) h(s_a),
            the absorbing state's discounted future        # PPO does not bootstrap at a termination
        PPO update on r (ent_coef 0: r already pays -w log pi)

With SAC, D takes one step per env step on expert vs replay minibatches, the learner acts on wrapped
observations (as DAC's does), its reward is f (SAC's soft backup pays ``-temp log pi`` at the policy's own
actions) at a temperature fixed at 1 (``sac_temperature``), and D has a gradient penalty
(``SAC_GRAD_PENALTY``).

- ``log pi``: PPO scores its unclipped Gaussian samples (an exact density); SAC scores through its tanh
  squashing, with expert actions clipped ``1e-6`` inside the box before the ``atanh``. In the self-loop
  ``(s_a, 0, s_a)`` log pi is 0: the policy has no choice there.
- Only a true termination ends the task; a time-limit truncation keeps ``gamma h(s')``.
- Reward convention: ``f - 0.1 log pi`` with PPO (``entropy_weight``, inverse_rl's 0.1; see
  docs/findings/airl-tuning.md), f with SAC (``entropy_from_learner``). See
  docs/findings/airl-reward-convention.md.
- Absorbing states remove the termination bias of rewards that are mostly negative. See
  docs/findings/airl-termination-bias.md.
- SAC's fixed temperature and the gradient penalty keep D bounded. See docs/findings/airl-on-sac.md.

At the end of ``train`` the disentangled reward g is exported as ``run_dir/reward_g.pt``
(``dacairl.algorithms.airl_reward``: its file format and ``load_reward``).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field, replace
from pathlib import Path

import torch

from dacairl.algorithms.adversarial import AdversarialConfig, AdversarialTrainer, rollout_batch
from dacairl.algorithms.airl_reward import save_reward_g
from dacairl.algorithms.discriminators import (AIRLDiscriminator, AIRLDiscriminatorConfig, DiscBatch,
                                               with_default_penalty)
from dacairl.data import TransitionDataset
from dacairl.learners.ppo import PPO, PPOConfig, Rollout
from dacairl.learners.replay import absorbing_rows
from dacairl.learners.sac import SACConfig


@dataclass
class AIRLConfig(AdversarialConfig):
    """Settings of AIRL: learner, discriminator, reward convention, expert data, D schedule.

    ``disc_updates_per_round`` left at None is set from ``learner`` when the config is made, so
    config.json records the value used.
    """

    learner: str = "ppo"
    """Policy optimiser: 'ppo' (standing in for the AIRL paper's TRPO, inverse_rl's ``IRLTRPO``, as in
    ``imitation``) or 'sac'."""
    ppo: PPOConfig = field(default_factory=PPOConfig)
    """PPO settings (learner='ppo'): SB3's defaults (no entropy bonus: the reward carries -log pi)."""
    sac: SACConfig = field(default_factory=SACConfig)
    """SAC settings (learner='sac')."""
    disc: AIRLDiscriminatorConfig = field(default_factory=AIRLDiscriminatorConfig)
    """Discriminator: g (state-only by default) and h networks, learning rate, optional gradient penalty."""
    entropy_from_learner: bool | None = None
    """False: reward f - log pi = log D - log(1 - D); True: reward f, with the learner's entropy term
    supplying -log pi (SAC's soft backup; PPO's bonus, set ppo.ent_coef > 0). None: False with PPO,
    True with SAC. See docs/findings/airl-reward-convention.md."""
    disc_updates_per_round: int | None = None
    """D steps per round (PPO: per rollout; SAC: per env step); None: 16 with PPO (two passes over a
    2048-step rollout at batch 256), 1 with SAC."""
    sac_temperature: float | None = 1.0
    """SAC only: its entropy weight, fixed (``sac.autotune`` off, ``sac.init_temperature`` this). AIRL's objective
    ``E[sum_t gamma^t (f - log pi)]`` has weight 1, which reward f with SAC at temperature 1 is exactly;
    None keeps the ``sac`` settings (auto-tuned by default). See docs/findings/airl-on-sac.md."""
    disc_recent: int | None = None
    """SAC only: the discriminator's policy transitions come from the last N replay transitions (None: the
    whole replay). Its logit scores them with the *current* policy's log pi, which fits the actions of
    recent policies better than those of old ones."""
    entropy_weight: float | None = None
    """Weight w of the entropy term in the learner's reward ``f - w log pi`` (``entropy_from_learner``
    False); the discriminator's logit keeps ``f - log pi`` whatever w is, and w = 1 is ``log D - log(1 - D)``
    exactly. None: 0.1 with PPO, inverse_rl's entropy weight and the best setting that airl-tuning measured
    (docs/findings/airl-tuning.md); 1.0 with SAC, whose reward is f by default (its temperature,
    ``sac_temperature``, weighs log pi) and which reads w only with ``entropy_from_learner`` False."""
    absorbing: bool | None = None
    """A true termination leads to an absorbing state that the discriminator scores and the return
    keeps, with PPO and SAC alike; False: h(s') is dropped and nothing follows (Fu et al.). None: True."""

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.disc_updates_per_round is None:
            self.disc_updates_per_round = 16 if self.learner == "ppo" else 1
        if self.absorbing is None:
            self.absorbing = True
        if self.entropy_from_learner is None:
            self.entropy_from_learner = self.learner != "ppo"
        if self.entropy_weight is None:
            self.entropy_weight = 0.1 if self.learner == "ppo" else 1.0
        if not self.entropy_weight >= 0:
            raise ValueError(f"entropy_weight must be >= 0, got {self.entropy_weight}")
        if self.sac_temperature is not None:
            if not self.sac_temperature > 0:
                raise ValueError(f"sac_temperature must be > 0 (or None), got {self.sac_temperature}")
            if self.learner == "sac":
                self.sac = replace(self.sac, autotune=False, init_temperature=float(self.sac_temperature))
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
        """Write g, h, the discount and the observation normaliser they read through (atomically); see
        ``load_reward``."""
        norm = isinstance(self.learner, PPO) and self.learner.config.normalize_obs
        return save_reward_g(path, self.disc, self.config.disc, self.expert.env_id,
                             self.learner.obs_rms if norm else None,
                             {"algo": self.algo, "learner": self.config.learner, "disc_updates": self.disc_updates},
                             absorbing=bool(self.config.absorbing))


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
