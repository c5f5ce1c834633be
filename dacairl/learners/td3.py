"""Twin Delayed DDPG (TD3, Fujimoto et al., 2018): the learner of DAC's Algorithm 1.

Pseudocode (one critic step per environment step)::

    for t in 1..T:
        a = clip(mu(s) + N(0, (sigma_explore * scale)^2), low, high)   (uniform for `learning_starts` steps)
        step the env, store (s, a, r, s', terminated) in the replay buffer
        sample a minibatch B;  r <- reward_fn(B) if a reward hook is set (DAC)
        a' = clip(mu'(s') + clip(N(0, (sigma_target * scale)^2), -c * scale, c * scale), low, high)
        y  = r + gamma (1 - terminated) min_i Q'_i(s', a')
        critic: minimise sum_i mean (Q_i(s, a) - y)^2
        every `policy_delay`-th step:
            actor:  minimise mean -Q_1(s, mu(s))
            Q' <- (1 - tau) Q' + tau Q;   mu' <- (1 - tau) mu' + tau mu

With absorbing states (the last observation feature is the indicator), as the reference does
(google-research ``dac``, ``ddpg_td3.py``): ``zero_absorbing_action`` makes a' the zero action where s' is
s_a (``_update_critic_td3``: the target action times ``max(0, mask)``), and ``actor_skips_absorbing``
takes the actor's mean over the rows not in s_a, with no actor step on a minibatch of s_a rows only
(``_update_actor``).

The three tricks, each against over-estimation of Q: the *minimum* of two target critics (clipped
double-Q), *target policy smoothing* (noise on a', so the target cannot exploit a sharp peak of Q'),
and a *delayed* actor (the critic takes ``policy_delay`` steps per actor step, and the target
networks move only when the actor does). Noise widths are in units of the action scale
``(high - low) / 2``, so ``0.2`` means 20% of the half-width of the box in every dimension.

Speed, as in ``sac.py``: batched twin critics, fused Adam, one fused lerp per target network, and
the actor's backward pass skips the critic's weight gradients.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from dataclasses import dataclass

import torch

from dacairl.nets import DeterministicActor, TwinQ, polyak_update
from dacairl.learners.replay import Batch, absorbing_rows, real_row_mean

RewardFn = Callable[[Batch], torch.Tensor]


@dataclass
class TD3Config:
    """Hyperparameters of TD3 (defaults: Stable-Baselines3's TD3 learning rates, discount, tau, delay and
    target smoothing, with 256x256 networks (SB3: 400x300) and the project's warm-up length)."""

    hidden: tuple[int, ...] = (256, 256)
    """Hidden layer sizes of the actor and of each critic."""
    gamma: float = 0.99
    """Discount factor."""
    tau: float = 0.005
    """Polyak averaging rate of the target actor and target critics."""
    actor_lr: float = 1e-3
    """Adam learning rate of the actor (SB3's TD3 default)."""
    critic_lr: float = 1e-3
    """Adam learning rate of the critics (SB3's TD3 default)."""
    policy_delay: int = 2
    """Critic updates per actor update; the target networks are updated with the actor."""
    target_policy_noise: float = 0.2
    """Std of the Gaussian noise on the target action a', in units of the action scale."""
    target_noise_clip: float = 0.5
    """The target noise is clipped to +-this, in units of the action scale."""
    exploration_noise: float = 0.1
    """Std of the Gaussian noise on mu(s) when acting with ``deterministic=False``, in action-scale units."""
    batch_size: int = 256
    """Minibatch size of each gradient step."""
    buffer_size: int = 1_000_000
    """Replay buffer capacity (transitions)."""
    learning_starts: int = 10_000
    """Uniform-random actions and no updates for this many initial env steps."""
    compile: bool = False
    """torch.compile the loss functions (a pause of tens of seconds at start; see docs/findings/cpu-speed.md)."""


class TD3:
    """The TD3 learner: networks, target networks, optimisers and one ``update`` per call.

    | argument      | meaning |
    |---|---|
    | obs_dim       | observation size (including an absorbing indicator if the caller adds one) |
    | act_dim       | action size |
    | low, high     | the env's action box |
    | config        | ``TD3Config`` |
    | reward_fn     | optional ``reward_fn(batch) -> rewards``: replaces the stored env reward (DAC) |
    | zero_absorbing_action | the last observation feature is the absorbing indicator, and the critic's target takes the zero action there |
    | actor_skips_absorbing | the last observation feature is the absorbing indicator, and rows in s_a leave the actor loss |

    Randomness (exploration noise, target smoothing noise) comes from the global torch RNG, which
    the off-policy loop seeds and checkpoints.
    """

    kind = "deterministic"

    def __init__(self, obs_dim: int, act_dim: int, low, high, config: TD3Config | None = None,
                 reward_fn: RewardFn | None = None, zero_absorbing_action: bool = False,
                 actor_skips_absorbing: bool = False):
        self.config = cfg = config or TD3Config()
        self.zero_absorbing_action = zero_absorbing_action
        self.actor_skips_absorbing = actor_skips_absorbing
        if cfg.policy_delay < 1:
            raise ValueError(f"policy_delay must be >= 1, got {cfg.policy_delay}")
        self.obs_dim, self.act_dim = obs_dim, act_dim
        self.low, self.high = [float(x) for x in low], [float(x) for x in high]
        self.reward_fn = reward_fn
        self.actor = DeterministicActor(obs_dim, act_dim, low, high, cfg.hidden)
        self.actor_target = copy.deepcopy(self.actor).requires_grad_(False)
        self.critic = TwinQ(obs_dim, act_dim, cfg.hidden)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=cfg.actor_lr, fused=True)
        self.critic_opt = torch.optim.Adam(self.critic.parameters(), lr=cfg.critic_lr, fused=True)
        self._actor_params = list(self.actor.parameters())
        self._low_t = torch.tensor(self.low)
        self._high_t = torch.tensor(self.high)
        self.n_updates = 0  # critic updates so far; the actor steps when this is a multiple of policy_delay
        self._last_actor_loss: torch.Tensor | None = None
        if cfg.compile:
            self.compute_loss_q = torch.compile(self.compute_loss_q)
            self.compute_loss_pi = torch.compile(self.compute_loss_pi)

    @torch.no_grad()
    def act(self, obs: torch.Tensor, deterministic: bool = False) -> torch.Tensor:
        """mu(s), plus clipped Gaussian exploration noise unless ``deterministic``; always inside the box."""
        action = self.actor(obs)
        if deterministic:
            return action
        noise = torch.randn_like(action) * (self.config.exploration_noise * self.actor.scaler.scale)
        return torch.clamp(action + noise, self._low_t, self._high_t)

    def target_action(self, next_obs: torch.Tensor) -> torch.Tensor:
        """Target policy smoothing: mu'(s') plus clipped noise, clipped to the box (no grad needed)."""
        cfg, scale = self.config, self.actor_target.scaler.scale
        noise = (torch.randn(next_obs.shape[0], self.act_dim) * cfg.target_policy_noise).clamp(
            -cfg.target_noise_clip, cfg.target_noise_clip)
        return torch.clamp(self.actor_target(next_obs) + noise * scale, self._low_t, self._high_t)

    def compute_loss_q(self, batch: Batch, rewards: torch.Tensor) -> tuple[torch.Tensor, dict]:
        """Twin-critic TD loss against ``min_i Q'_i(s', a')``; bootstraps only where ``terminated == 0``.

        A time-limit truncation is stored with ``terminated = 0``, so it *does* bootstrap: the episode
        was cut, not ended, and the value of s' is real.
        """
        with torch.no_grad():
            next_action = self.target_action(batch.next_obs)
            if self.zero_absorbing_action:  # s_a's one action: the zero action its self-loop stores
                next_action = next_action.masked_fill(absorbing_rows(batch.next_obs)[:, None], 0.0)
            q_next = self.critic_target(batch.next_obs, next_action).min(0).values
            target = rewards + self.config.gamma * (1.0 - batch.terminated) * q_next
        q = self.critic(batch.obs, batch.actions)
        loss = (q - target).pow(2).mean(dim=1).sum()
        return loss, {"losses/qf_loss": loss.detach(), "losses/qf_values": q.detach().mean()}

    def compute_loss_pi(self, batch: Batch) -> tuple[torch.Tensor, dict]:
        """Deterministic policy gradient: ``mean -Q_1(s, mu(s))`` (the first critic only, as in TD3), with
        ``actor_skips_absorbing`` over the rows not in s_a."""
        q1 = self.critic.first(batch.obs, self.actor(batch.obs))
        loss = -(real_row_mean(q1, batch.obs) if self.actor_skips_absorbing else q1.mean())
        return loss, {"losses/actor_loss": loss.detach()}

    def update(self, batch: Batch) -> dict[str, torch.Tensor]:
        """One critic step; every ``policy_delay``-th call also an actor step and the target updates."""
        rewards = batch.rewards if self.reward_fn is None else self.reward_fn(batch)

        loss_q, info = self.compute_loss_q(batch, rewards)
        self.critic_opt.zero_grad(set_to_none=True)
        loss_q.backward()
        self.critic_opt.step()
        self.n_updates += 1

        if self.n_updates % self.config.policy_delay == 0:
            if not (self.actor_skips_absorbing and bool(absorbing_rows(batch.obs).all())):  # else: no actor step
                loss_pi, info_pi = self.compute_loss_pi(batch)
                self.actor_opt.zero_grad(set_to_none=True)
                # Only the actor's gradients are needed: `inputs=` skips the critic's weight gradients.
                loss_pi.backward(inputs=self._actor_params)
                self.actor_opt.step()
                self._last_actor_loss = info_pi["losses/actor_loss"]
            polyak_update(self.critic_target, self.critic, self.config.tau)
            polyak_update(self.actor_target, self.actor, self.config.tau)

        if self._last_actor_loss is not None:  # between actor steps, report the latest actor loss
            info["losses/actor_loss"] = self._last_actor_loss
        info["train/reward_mean"] = rewards.detach().mean()
        return info

    def state_dict(self) -> dict:
        return {
            "actor": self.actor.state_dict(),
            "actor_target": self.actor_target.state_dict(),
            "critic": self.critic.state_dict(),
            "critic_target": self.critic_target.state_dict(),
            "actor_opt": self.actor_opt.state_dict(),
            "critic_opt": self.critic_opt.state_dict(),
            "n_updates": self.n_updates,
        }

    def load_state_dict(self, state: dict) -> None:
        self.actor.load_state_dict(state["actor"])
        self.actor_target.load_state_dict(state["actor_target"])
        self.critic.load_state_dict(state["critic"])
        self.critic_target.load_state_dict(state["critic_target"])
        self.actor_opt.load_state_dict(state["actor_opt"])
        self.critic_opt.load_state_dict(state["critic_opt"])
        self.n_updates = int(state["n_updates"])
