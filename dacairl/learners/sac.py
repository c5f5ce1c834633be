"""Soft Actor-Critic (Haarnoja et al., 2018), fast on a CPU.

Pseudocode (one gradient step per environment step)::

    for t in 1..T:
        a ~ pi(.|s)   (uniform random for the first `learning_starts` steps)
        step the env, store (s, a, r, s', terminated) in the replay buffer
        sample a minibatch B;  r <- reward_fn(B) if a reward hook is set (DAC / AIRL)
        y = r + gamma (1 - terminated) (min_i Q'_i(s', a') - temp log pi(a'|s')),  a' ~ pi(.|s')
        critic: minimise sum_i mean (Q_i(s, a) - y)^2
        actor:  minimise mean (temp log pi(a~|s) - min_i Q_i(s, a~)),  a~ ~ pi(.|s)
        temp:   minimise mean -log(temp) (log pi(a~|s) + target_entropy)     (the entropy temperature)
        Q' <- (1 - tau) Q' + tau Q

With absorbing states (the last observation feature is the indicator; DAC, AIRL and the mixed loss set
these): ``zero_absorbing_action`` makes a' the zero action with log pi 0 where s' is s_a, and
``actor_skips_absorbing`` takes the actor and temperature means over the rows not in s_a, skipping both
steps on a minibatch of s_a rows only, as the reference's TD3 does (google-research ``dac``,
``ddpg_td3.py``).

What makes this fast: both critics are one batched module (``TwinQ``), the replay buffer is one
tensor (one gather per batch), Adam is the fused CPU kernel, target updates are one fused lerp, the
actor's backward pass skips the critic's weight gradients, and nothing calls ``.item()`` except on
logging steps.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from typing import Callable

import torch

from dacairl.nets import SquashedGaussianActor, TwinQ, polyak_update
from dacairl.learners.replay import Batch, absorbing_rows, real_row_mean

RewardFn = Callable[[Batch], torch.Tensor]


@dataclass
class SACConfig:
    """Hyperparameters of SAC (defaults: SAC's usual 256x256 networks, Adam at 3e-4, gamma 0.99, tau 0.005,
    as Haarnoja et al. and SB3; the BipedalWalker expert's own setting is its preset in
    ``dacairl.learners.expert``)."""

    hidden: tuple[int, ...] = (256, 256)
    """Hidden layer sizes of the actor and of each critic."""
    gamma: float = 0.99
    """Discount factor."""
    tau: float = 0.005
    """Polyak averaging rate of the target critics."""
    actor_lr: float = 3e-4
    """Adam learning rate of the actor."""
    critic_lr: float = 3e-4
    """Adam learning rate of the critics."""
    temperature_lr: float = 3e-4
    """Adam learning rate of the log of the entropy temperature (automatic entropy tuning)."""
    init_temperature: float = 1.0
    """Initial entropy temperature, the weight of -log pi in the soft value (SAC papers call it alpha)."""
    autotune: bool = True
    """Tune the temperature so the policy's entropy tracks ``target_entropy``."""
    target_entropy: float | None = None
    """Target entropy; None means -act_dim (the usual heuristic)."""
    batch_size: int = 256
    """Minibatch size of each gradient step."""
    buffer_size: int = 1_000_000
    """Replay buffer capacity (transitions)."""
    learning_starts: int = 10_000
    """Uniform-random actions and no updates for this many initial env steps."""
    compile: bool = False
    """torch.compile the loss functions (a pause of tens of seconds at start; see docs/findings/cpu-speed.md)."""


class SAC:
    """The SAC learner: networks, optimisers and one ``update`` per call.

    | argument      | meaning |
    |---|---|
    | obs_dim       | observation size (including an absorbing indicator if the caller adds one) |
    | act_dim       | action size |
    | low, high     | the env's action box |
    | config        | ``SACConfig`` |
    | reward_fn     | optional ``reward_fn(batch) -> rewards``: replaces the stored env reward (DAC/AIRL) |
    | zero_absorbing_action | the last observation feature is the absorbing indicator, and the critic's target takes the zero action there (``next_action``) |
    | actor_skips_absorbing | the last observation feature is the absorbing indicator, and rows in s_a leave the actor and temperature losses (``actor_mean``) |
    """

    kind = "gaussian"

    def __init__(self, obs_dim: int, act_dim: int, low, high, config: SACConfig | None = None,
                 reward_fn: RewardFn | None = None, zero_absorbing_action: bool = False,
                 actor_skips_absorbing: bool = False):
        self.config = cfg = config or SACConfig()
        self.zero_absorbing_action = zero_absorbing_action
        self.actor_skips_absorbing = actor_skips_absorbing
        self.obs_dim, self.act_dim = obs_dim, act_dim
        self.low, self.high = [float(x) for x in low], [float(x) for x in high]
        self.reward_fn = reward_fn
        self.actor = SquashedGaussianActor(obs_dim, act_dim, low, high, cfg.hidden)
        self.critic = TwinQ(obs_dim, act_dim, cfg.hidden)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        self.log_temperature = torch.tensor(math.log(cfg.init_temperature), requires_grad=True)
        self.target_entropy = -float(act_dim) if cfg.target_entropy is None else cfg.target_entropy
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=cfg.actor_lr, fused=True)
        self.critic_opt = torch.optim.Adam(self.critic.parameters(), lr=cfg.critic_lr, fused=True)
        self.temperature_opt = torch.optim.Adam([self.log_temperature], lr=cfg.temperature_lr)
        self._actor_params = list(self.actor.parameters())
        if cfg.compile:
            self.compute_loss_q = torch.compile(self.compute_loss_q)
            self.compute_loss_pi = torch.compile(self.compute_loss_pi)

    @property
    def temperature(self) -> torch.Tensor:
        """The entropy temperature (no graph)."""
        return self.log_temperature.detach().exp()

    @torch.no_grad()
    def act(self, obs: torch.Tensor, deterministic: bool = False) -> torch.Tensor:
        action, _ = self.actor(obs, deterministic=deterministic, with_log_prob=False)
        return action

    def next_action(self, next_obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The critic target's a' ~ pi(.|s') and log pi(a'|s'); with ``zero_absorbing_action``, in the
        absorbing state the zero action its self-loop stores, with log pi 0 (no choice, no entropy bonus)."""
        next_action, next_logp = self.actor(next_obs)
        if self.zero_absorbing_action:
            loop = absorbing_rows(next_obs)
            next_action, next_logp = next_action.masked_fill(loop[:, None], 0.0), next_logp.masked_fill(loop, 0.0)
        return next_action, next_logp

    def compute_loss_q(self, batch: Batch, rewards: torch.Tensor) -> tuple[torch.Tensor, dict]:
        """Twin-critic TD loss; the target bootstraps only where ``terminated == 0``."""
        with torch.no_grad():
            next_action, next_logp = self.next_action(batch.next_obs)
            q_next = self.critic_target(batch.next_obs, next_action).min(0).values
            target = rewards + self.config.gamma * (1.0 - batch.terminated) * (q_next - self.temperature * next_logp)
        q = self.critic(batch.obs, batch.actions)
        loss = (q - target).pow(2).mean(dim=1).sum()
        return loss, {"losses/qf_loss": loss.detach(), "losses/qf_values": q.detach().mean()}

    def actor_mean(self, values: torch.Tensor, obs: torch.Tensor) -> torch.Tensor:
        """The mean of per-row actor (or temperature) loss terms over the rows the actor learns from: every
        row, or with ``actor_skips_absorbing`` the rows not in s_a (0 when there are none)."""
        return real_row_mean(values, obs) if self.actor_skips_absorbing else values.mean()

    def compute_loss_pi(self, batch: Batch) -> tuple[torch.Tensor, dict]:
        """Actor loss ``mean(temperature log pi - min Q)`` on freshly sampled actions; info carries log pi."""
        action, logp = self.actor(batch.obs)
        q = self.critic(batch.obs, action).min(0).values
        loss = self.actor_mean(self.temperature * logp - q, batch.obs)
        return loss, {"losses/actor_loss": loss.detach(), "logp": logp.detach()}

    def compute_loss_temperature(self, logp: torch.Tensor, obs: torch.Tensor) -> torch.Tensor:
        """``mean -log(temperature) (log pi + target_entropy)`` over the actor's rows (``actor_mean``)."""
        return -self.actor_mean(self.log_temperature * (logp + self.target_entropy), obs)

    def skips_actor_step(self, obs: torch.Tensor) -> bool:
        """With ``actor_skips_absorbing``, a minibatch of s_a rows only has no actor (or temperature) step."""
        return self.actor_skips_absorbing and bool(absorbing_rows(obs).all())

    def update(self, batch: Batch) -> dict[str, torch.Tensor]:
        """One gradient step on critics, actor and temperature; returns detached metric tensors."""
        rewards = batch.rewards if self.reward_fn is None else self.reward_fn(batch)

        loss_q, info = self.compute_loss_q(batch, rewards)
        self.critic_opt.zero_grad(set_to_none=True)
        loss_q.backward()
        self.critic_opt.step()

        if not self.skips_actor_step(batch.obs):
            loss_pi, info_pi = self.compute_loss_pi(batch)
            self.actor_opt.zero_grad(set_to_none=True)
            # Only the actor's gradients are needed: `inputs=` skips the critics' weight gradients.
            loss_pi.backward(inputs=self._actor_params)
            self.actor_opt.step()
            logp = info_pi.pop("logp")
            info.update(info_pi)

            if self.config.autotune:
                loss_temperature = self.compute_loss_temperature(logp, batch.obs)
                self.temperature_opt.zero_grad(set_to_none=True)
                loss_temperature.backward()
                self.temperature_opt.step()
                info["losses/temperature_loss"] = loss_temperature.detach()
            info["losses/entropy"] = -self.actor_mean(logp, batch.obs)

        self.update_targets()
        info["losses/temperature"] = self.temperature
        info.update(self.reward_metrics(batch, rewards))
        return info

    def update_targets(self) -> None:
        """Polyak-average the target critics towards the critics."""
        polyak_update(self.critic_target, self.critic, self.config.tau)

    def reward_metrics(self, batch: Batch, rewards: torch.Tensor) -> dict[str, torch.Tensor]:
        """Metrics of the minibatch's rewards."""
        return {"train/reward_mean": rewards.detach().mean()}

    def state_dict(self) -> dict:
        return {
            "actor": self.actor.state_dict(),
            "critic": self.critic.state_dict(),
            "critic_target": self.critic_target.state_dict(),
            "log_temperature": self.log_temperature.detach().clone(),
            "actor_opt": self.actor_opt.state_dict(),
            "critic_opt": self.critic_opt.state_dict(),
            "temperature_opt": self.temperature_opt.state_dict(),
        }

    def load_state_dict(self, state: dict) -> None:
        """Restore ``state_dict()``; a checkpoint that names the temperature 'alpha' loads too."""
        self.actor.load_state_dict(state["actor"])
        self.critic.load_state_dict(state["critic"])
        self.critic_target.load_state_dict(state["critic_target"])
        with torch.no_grad():
            self.log_temperature.copy_(state["log_temperature"] if "log_temperature" in state else state["log_alpha"])
        self.actor_opt.load_state_dict(state["actor_opt"])
        self.critic_opt.load_state_dict(state["critic_opt"])
        self.temperature_opt.load_state_dict(state["temperature_opt"] if "temperature_opt" in state
                                             else state["alpha_opt"])
