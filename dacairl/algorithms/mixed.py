"""DAC-regulated AIRL (the paper's section 5.3, eq. 1): one policy, both discriminators, a mixed loss.

The paper trains one policy on ``Loss = alpha * loss_DAC + (1 - alpha) * loss_AIRL``. Here each loss is
that algorithm's own actor loss with SAC as the shared learner: one squashed-Gaussian actor pi, two
twin critics, each trained on its own algorithm's reward, and each half's own entropy temperature:
``temp_DAC`` is SAC's auto-tuned temperature and ``temp_AIRL`` is 1, the weight AIRL's objective has
(``airl_temperature``). ``alpha`` is only ever the paper's mixing weight. Pseudocode (one learner step and
one step of each discriminator per env step; B = ``disc_batch_size``)::

    wrap the expert transitions with absorbing states                        (data.to_absorbing)
    for t in 1..T:
        act with pi (uniform random for learning_starts steps); store the wrapped transition in R
        sample a minibatch from R; rewards from the CURRENT discriminators:   # never stored in R
            r_DAC  = log D_DAC(s, a) - log(1 - D_DAC(s, a))                  (the logit)
            r_AIRL = f(s, a, s')                   (SAC's soft backup supplies AIRL's -log pi)
        critics, with one next action a' ~ pi(.|s') (the zero action, log pi 0, where s' is s_a) and
        V'_X(s') = min Q'_X(s', a') - temp_X log pi(a'|s'):
            Q_DAC:  minimise (Q_DAC(s, a)  - [r_DAC  + gamma V'_DAC(s')])^2
            Q_AIRL: minimise (Q_AIRL(s, a) - [r_AIRL + gamma V'_AIRL(s')])^2
        actor, with ONE reparameterised sample a~ ~ pi(.|s) for both terms, means over the rows not in s_a:
            L_DAC  = mean(temp_DAC log pi(a~|s) - min Q_DAC(s, a~))
            L_AIRL = mean(temp_AIRL log pi(a~|s) - min Q_AIRL(s, a~))
            minimise alpha L_DAC + (1 - alpha) L_AIRL
        temp_DAC: SAC's entropy tuning on log pi(a~|s) of the same rows; temp_AIRL = 1 (fixed)
        Q'_DAC, Q'_AIRL <- Polyak averages
        D_DAC step and D_AIRL step, on the same B expert and B replay transitions

So ``alpha = 1`` is exactly the DAC (SAC) actor loss and ``alpha = 0`` exactly the AIRL (SAC) actor loss
on the same batch, under the same rules for s_a (``absorbing_action``, ``absorbing_in_actor_loss``).
``r_AIRL`` is AIRL's default with SAC: f, since the critics' soft backup already pays ``-temp log pi`` at
the policy's own actions. Both discriminators and both critics train at every alpha: the weight only
says which critic the actor follows, and the ``losses/actor_loss_dac`` / ``losses/actor_loss_airl``
columns show how the policy fares under each. (So a run at alpha 1 or 0 is not bit-identical to
``train dac --learner sac`` or ``train airl --learner sac``: the other half still trains and draws random
numbers, and at alpha 0 the actor still sees the indicator feature, 0 in every state it acts in.)

**One representation for everything: DAC's absorbing states.** A true termination leads to the
absorbing state ``s_a = [0..0, 1]``, which loops to itself with the zero action; the replay, the expert
data, the actor, both critics and both discriminators see the same ``obs_dim + 1`` features, and every
row bootstraps (``terminated`` is 0 in wrapped data; a time-limit truncation is an ordinary transition).
AIRL needs this as much as DAC: its rewards are mostly negative where the discriminator wins, so with
Fu et al.'s ending (nothing after a termination) falling early is the best a policy can do. AIRL reads the
wrapped rows as ``dacairl.algorithms.airl`` with SAC does, so the absorbing state is worth
``f(s_a, 0, s_a) = g(s_a) + (gamma - 1) h(s_a)`` per step, learned like any other reward; its
``log pi(a|s)`` is the current actor's, and 0 in the self-loop (the policy has no choice there). AIRL's g,
h and the discount are exported as ``run_dir/reward_g.pt`` in ``dacairl.algorithms.airl_reward``'s format. See
docs/findings/airl-termination-bias.md.

What an update costs next to DAC on SAC, and where its time goes: docs/findings/mixed-speed.md.

Metrics (besides the loop's ``charts/*``, ``eval/*``, ``time/*``): ``losses/actor_loss`` (the mix),
``losses/actor_loss_dac``, ``losses/actor_loss_airl``, ``losses/qf_loss_dac``, ``losses/qf_loss_airl``,
``losses/qf_values_dac``, ``losses/qf_values_airl``, ``losses/temperature`` (temp_DAC),
``losses/temperature_loss``, ``losses/entropy``, ``train/reward_dac_mean``, ``train/reward_airl_mean``, and
every discriminator metric twice, ``disc/dac_*`` and ``disc/airl_*`` (e.g. ``disc/dac_expert_acc``,
``disc/airl_expert_acc``), plus ``disc/updates``.

Example::

    from dacairl.data import collect_expert_dataset
    from dacairl.learners import RunConfig
    from dacairl.algorithms.mixed import Mixed, MixedConfig

    expert = collect_expert_dataset("InvertedPendulum-v5", 5_000)
    result = Mixed(expert, MixedConfig(alpha=0.5)).train(
        RunConfig(env_id="InvertedPendulum-v5", total_steps=20_000), run_dir="runs/mixed-pendulum")
"""

from __future__ import annotations

import copy
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, NamedTuple

import torch

from dacairl.algorithms.adversarial import AdversarialConfig, AdversarialTrainer
from dacairl.algorithms.airl import with_wrapped_log_prob
from dacairl.algorithms.airl_reward import save_reward_g
from dacairl.data import TransitionDataset
from dacairl.algorithms.discriminators import (AIRLDiscriminator, AIRLDiscriminatorConfig, DACDiscriminator,
                             DACDiscriminatorConfig, DiscBatch, with_default_penalty)
from dacairl.envs import env_info
from dacairl.learners.run import RunConfig
from dacairl.learners.replay import Batch
from dacairl.learners.sac import SAC, SACConfig
from dacairl.nets import TwinQ, polyak_update


@dataclass
class MixedConfig(AdversarialConfig):
    """Settings of DAC-regulated AIRL: the mixing weight alpha, SAC, both discriminators, the expert data."""

    learner: str = "sac"
    """Policy optimiser: 'sac' (the one learner with a stochastic actor and a critic for both losses)."""
    alpha: float = 0.5
    """Weight of DAC's actor loss in ``alpha * L_DAC + (1 - alpha) * L_AIRL``, in [0, 1]: 1 is DAC (SAC),
    0 is AIRL (SAC). Not SAC's entropy temperature (that is ``sac.init_temperature`` / ``sac.autotune``)."""
    sac: SACConfig = field(default_factory=SACConfig)
    """SAC settings of the actor, the temperature and both twin critics (same sizes and learning rates)."""
    dac_disc: DACDiscriminatorConfig = field(default_factory=DACDiscriminatorConfig)
    """DAC's discriminator D(s, a): network, learning rate, gradient penalty."""
    airl_disc: AIRLDiscriminatorConfig = field(default_factory=lambda: AIRLDiscriminatorConfig(
        reward_hidden=(32, 32), potential_hidden=(32, 32)))
    """AIRL's discriminator: g (state-only by default) and h networks, learning rate, optional penalty. g and h
    are 32x32, the reference's size (inverse_rl ``models/architectures.py``, ``relu_net``: two layers of 32, for
    both reward and value); at 256x256 its step alone costs 1.7 DAC updates (docs/findings/mixed-speed.md)."""
    airl_temperature: float = 1.0
    """The entropy weight of the AIRL half (its critic's soft backup and ``L_AIRL``), fixed: AIRL's
    objective has weight 1 (``airl.AIRLConfig.sac_temperature``). DAC's half uses SAC's tuned temperature."""
    airl_disc_recent: int | None = None
    """AIRL's discriminator takes its policy transitions from the last N replay transitions, in a minibatch of
    its own (None: the same minibatch as DAC's, from the whole replay); see ``airl.AIRLConfig.disc_recent``."""

    def __post_init__(self) -> None:
        super().__post_init__()
        alpha = float(self.alpha)
        if not 0.0 <= alpha <= 1.0:  # also refuses NaN
            raise ValueError(f"alpha (the weight of DAC's loss; 1 - alpha is AIRL's) must be in [0, 1], "
                             f"got {self.alpha}")
        self.alpha = alpha
        self.airl_disc = with_default_penalty(self.airl_disc, self.learner)
        if not self.airl_temperature > 0:
            raise ValueError(f"airl_temperature must be > 0, got {self.airl_temperature}")
        if self.airl_disc_recent is not None and self.airl_disc_recent < 1:
            raise ValueError(f"airl_disc_recent must be None or >= 1, got {self.airl_disc_recent}")


class MixedRewards(NamedTuple):
    """Both rewards of a minibatch, shape ``(B,)`` each."""

    dac: torch.Tensor
    airl: torch.Tensor


# ---------------------------------------------------------------------------------------------------
# The learner: SAC with a second twin critic


class MixedSAC(SAC):
    """SAC with one actor and two twin critics, ``critic`` (Q_DAC, SAC's tuned temperature) and ``critic_airl``
    (Q_AIRL, the fixed ``airl_temperature``).

    | argument      | meaning |
    |---|---|
    | obs_dim       | observation size, including the absorbing indicator |
    | act_dim       | action size |
    | low, high     | the env's action box |
    | config        | ``SACConfig`` (both critics use its sizes and learning rate) |
    | alpha         | the paper's weight (eq. 1): the actor minimises ``alpha L_DAC + (1 - alpha) L_AIRL`` |
    | reward_fn     | ``reward_fn(batch) -> MixedRewards`` from the current discriminators |
    | airl_temperature | the AIRL half's fixed entropy weight (default 1) |
    | zero_absorbing_action | both critics' targets take the zero action in the absorbing state (``SAC.next_action``) |
    | actor_skips_absorbing | rows in s_a leave both halves of the actor loss and the temperature loss (``SAC.actor_mean``) |

    ``config.compile`` compiles the two overridden loss functions (``SAC.__init__`` does).
    """

    def __init__(self, obs_dim: int, act_dim: int, low, high, config: SACConfig, alpha: float,
                 reward_fn: Callable[[Batch], MixedRewards], airl_temperature: float = 1.0,
                 zero_absorbing_action: bool = False, actor_skips_absorbing: bool = False):
        super().__init__(obs_dim, act_dim, low, high, config, reward_fn=reward_fn,
                         zero_absorbing_action=zero_absorbing_action, actor_skips_absorbing=actor_skips_absorbing)
        self.alpha = alpha
        self.airl_temperature = airl_temperature
        self.critic_airl = TwinQ(obs_dim, act_dim, config.hidden)
        self.critic_airl_target = copy.deepcopy(self.critic_airl).requires_grad_(False)
        # One Adam over both critics (each weight keeps its own moments, as with two): one step per update.
        self.critic_opt = torch.optim.Adam([*self.critic.parameters(), *self.critic_airl.parameters()],
                                           lr=config.critic_lr, fused=True)

    def compute_loss_q(self, batch: Batch, rewards: MixedRewards) -> tuple[torch.Tensor, dict]:
        """Both critics' TD losses (summed; their weights are disjoint) from one next-action sample.

        Both bootstrap on every row (``terminated`` is 0 in wrapped data: a fall leads to s_a).
        """
        gamma = self.config.gamma
        with torch.no_grad():
            next_action, next_logp = self.next_action(batch.next_obs)

            def soft_value(critic: TwinQ, temperature: torch.Tensor | float) -> torch.Tensor:
                return critic(batch.next_obs, next_action).min(0).values - temperature * next_logp

            not_done = 1.0 - batch.terminated
            y_dac = rewards.dac + gamma * not_done * soft_value(self.critic_target, self.temperature)
            y_airl = rewards.airl + gamma * not_done * soft_value(self.critic_airl_target, self.airl_temperature)
        q_dac = self.critic(batch.obs, batch.actions)
        q_airl = self.critic_airl(batch.obs, batch.actions)
        loss_dac = (q_dac - y_dac).pow(2).mean(dim=1).sum()
        loss_airl = (q_airl - y_airl).pow(2).mean(dim=1).sum()
        return loss_dac + loss_airl, {
            "losses/qf_loss_dac": loss_dac.detach(), "losses/qf_loss_airl": loss_airl.detach(),
            "losses/qf_values_dac": q_dac.detach().mean(), "losses/qf_values_airl": q_airl.detach().mean(),
        }

    def compute_loss_pi(self, batch: Batch) -> tuple[torch.Tensor, dict]:
        """``alpha L_DAC + (1 - alpha) L_AIRL`` on one reparameterised sample a~ for both terms.

        info carries log pi(a~|s) for the temperature step.
        """
        action, logp = self.actor(batch.obs)
        loss_dac = self.actor_mean(self.temperature * logp - self.critic(batch.obs, action).min(0).values,
                                   batch.obs)
        loss_airl = self.actor_mean(self.airl_temperature * logp - self.critic_airl(batch.obs, action).min(0).values,
                                    batch.obs)
        loss = self.alpha * loss_dac + (1.0 - self.alpha) * loss_airl
        return loss, {"losses/actor_loss": loss.detach(), "losses/actor_loss_dac": loss_dac.detach(),
                      "losses/actor_loss_airl": loss_airl.detach(), "logp": logp.detach()}

    def update_targets(self) -> None:
        polyak_update(self.critic_target, self.critic, self.config.tau)
        polyak_update(self.critic_airl_target, self.critic_airl, self.config.tau)

    def reward_metrics(self, batch: Batch, rewards: MixedRewards) -> dict[str, torch.Tensor]:
        return {"train/reward_dac_mean": rewards.dac.detach().mean(),
                "train/reward_airl_mean": rewards.airl.detach().mean()}

    def state_dict(self) -> dict:
        return {**super().state_dict(), "critic_airl": self.critic_airl.state_dict(),
                "critic_airl_target": self.critic_airl_target.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        super().load_state_dict(state)
        self.critic_airl.load_state_dict(state["critic_airl"])
        self.critic_airl_target.load_state_dict(state["critic_airl_target"])


# ---------------------------------------------------------------------------------------------------
# The trainer


class Mixed(AdversarialTrainer):
    """DAC-regulated AIRL: ``DACDiscriminator`` + ``AIRLDiscriminator`` side by side, one ``MixedSAC`` policy.

    | argument | meaning |
    |---|---|
    | expert   | the expert's ``TransitionDataset`` (or its file); wrapped with absorbing states here |
    | config   | ``MixedConfig`` |

    ``train(run, run_dir=..., resume=..., progress=..., callback=...)`` returns a ``TrainResult``; with a
    run folder, ``result.extra["reward_path"]`` is the exported AIRL reward g. After ``setup``, ``disc`` is
    the DAC discriminator (as in ``DAC``) and ``disc_airl`` the AIRL one.
    """

    algo = "mixed"
    learners = ("sac",)
    learner_absorbing = True
    config: MixedConfig
    disc: DACDiscriminator
    learner: MixedSAC

    def __init__(self, expert: TransitionDataset | str | os.PathLike, config: MixedConfig | None = None):
        super().__init__(expert, config or MixedConfig())
        self.disc_airl: AIRLDiscriminator | None = None

    # ---- set-up ------------------------------------------------------------------------------------

    def setup(self, run: RunConfig) -> None:
        """The base set-up (the learner, the DAC discriminator, the replay), then the AIRL discriminator."""
        super().setup(run)
        info = env_info(run.env_id)
        self.disc_airl = AIRLDiscriminator(info.obs_dim + 1, info.act_dim, self.config.sac.gamma,
                                           self.config.airl_disc)

    def build_learner(self, obs_dim: int, act_dim: int, low, high) -> MixedSAC:
        return MixedSAC(obs_dim, act_dim, low, high, self.config.sac, self.config.alpha, self.replay_reward,
                        airl_temperature=self.config.airl_temperature, **self.absorbing_rules())

    def build_discriminator(self, obs_dim: int, act_dim: int) -> DACDiscriminator:
        return DACDiscriminator(obs_dim, act_dim, self.config.dac_disc)

    def expert_transitions(self) -> DiscBatch:
        """The expert data wrapped with absorbing states (``terminated`` 0), for both discriminators."""
        return self.wrapped_expert_transitions()

    # ---- rewards ---------------------------------------------------------------------------------

    @torch.no_grad()
    def airl_batch(self, batch: DiscBatch) -> DiscBatch:
        """What the AIRL discriminator reads: the wrapped rows with the current actor's log pi(a|s),
        0 in the absorbing state's self-loop (the policy has no choice there)."""
        return with_wrapped_log_prob(batch, self.learner.actor)

    @torch.no_grad()
    def airl_batches(self, expert: DiscBatch, policy: DiscBatch) -> tuple[DiscBatch, DiscBatch]:
        """``airl_batch`` of both minibatches of a discriminator step, from one actor pass over their rows
        (the actor's forward pass is row by row, so each row's log pi is the one ``airl_batch`` gives)."""
        n = len(expert.obs)
        both = DiscBatch(*(torch.cat([e, p]) for e, p in zip(expert[:4], policy[:4])))
        log_prob = self.airl_batch(both).log_prob
        return expert._replace(log_prob=log_prob[:n]), policy._replace(log_prob=log_prob[n:])

    def reward(self, batch: DiscBatch) -> MixedRewards:
        """Both rewards from the current discriminators: DAC's logit and AIRL's f (which reads no log pi:
        SAC's soft backup pays it, so the actor is not run on the minibatch here)."""
        return MixedRewards(self.disc.reward(batch), self.disc_airl.reward(batch, entropy_from_learner=True))

    # ---- discriminator updates ---------------------------------------------------------------------

    def after_step(self, step: int) -> dict[str, torch.Tensor]:
        """``disc_updates_per_round`` x: one DAC and one AIRL step on the same expert and replay minibatches.

        Returns the last round's ``disc/dac_*`` and ``disc/airl_*`` metrics and ``disc/updates``.
        """
        n, recent = self.config.disc_batch_size, self.config.airl_disc_recent
        for _ in range(self.config.disc_updates_per_round):
            expert = self.sample_expert(n)
            policy = self.sample_policy(n)
            info = _prefixed(self.disc.train_step(expert, policy, self.generator), "dac")
            policy_airl = policy if recent is None else self.sample_policy(n, recent)
            airl = self.disc_airl.train_step(*self.airl_batches(expert, policy_airl), self.generator)
            info.update(_prefixed(airl, "airl"))
            self.disc_updates += 1
        return {**info, "disc/updates": torch.tensor(float(self.disc_updates))}

    # ---- checkpoints and exports -------------------------------------------------------------------

    def state_dict(self) -> dict:
        """The base class's (DAC discriminator, random stream, counts) plus the AIRL discriminator."""
        return {**super().state_dict(), "disc_airl": self.disc_airl.training_state()}

    def load_state_dict(self, state: dict) -> None:
        super().load_state_dict(state)
        self.disc_airl.load_training_state(state["disc_airl"])

    def export(self, run_dir: Path) -> dict[str, str]:
        return {"reward_path": str(self.save_reward(run_dir / "reward_g.pt"))}

    def save_reward(self, path: str | os.PathLike) -> Path:
        """Write AIRL's g and h (raw observations: SAC normalises nothing) in ``dacairl.algorithms.airl_reward``'s format."""
        return save_reward_g(path, self.disc_airl, self.config.airl_disc, self.expert.env_id, None,
                             {"algo": self.algo, "learner": self.config.learner, "alpha": self.config.alpha,
                              "disc_updates": self.disc_updates}, absorbing=True)


def _prefixed(info: dict[str, torch.Tensor], name: str) -> dict[str, torch.Tensor]:
    """``disc/loss`` -> ``disc/<name>_loss``: the metrics of two discriminators side by side."""
    return {f"disc/{name}_{key.removeprefix('disc/')}": value for key, value in info.items()}


__all__ = ["MixedConfig", "Mixed", "MixedSAC", "MixedRewards"]
