"""Discriminator-Actor-Critic (Kostrikov et al., 2019): the paper's Algorithm 1.

Pseudocode (one D step and one learner step per env step; B = ``disc_batch_size``)::

    wrap the expert transitions with absorbing states                      (data.to_absorbing)
    for t in 1..T:
        act with pi (uniform random for learning_starts steps), store the transition in R,
            wrapped: a true termination leads to s_a = [0..0, 1], plus (s_a, 0, s_a)
        sample a minibatch from R;  r = log D(s, a) - log(1 - D(s, a))      (reward at sample time)
        TD3 (or SAC) update on it: the target's next action in s_a is 0 (absorbing_action='zero'),
            and rows in s_a leave the actor loss (absorbing_in_actor_loss=False), as the reference does
        D step: B expert vs B replay transitions, BCE_expert + BCE_policy + 10 GP (DACDiscriminator)

The reference is google-research ``dac`` (``ddpg_td3.py`` for the learner, ``gail.py`` for D); where this
module's defaults differ from it, the config field says so. See docs/findings/absorbing-action.md.

Two things are easy to get wrong here. **The reward is recomputed every time a minibatch is sampled**
(the learner's ``reward_fn``), from the discriminator as it is now, never stored with the transition.
And **only true terminations are absorbed**, in the policy's replay and in the expert data alike.
Time-limit truncations are ordinary transitions and bootstrap. Without the absorbing state the
value after a termination is fixed at 0. A reward that is positive everywhere then makes the agent
want to live forever, and one that is negative everywhere makes it want to die early. With the
absorbing state, its value is learned from the discriminator like any other.

The learner sees ``obs_dim + 1`` features (the indicator). The exported policy file says
``absorbing=True``, so ``dacairl.load_policy(run_dir / "policy.pt").act(raw_obs)`` appends the zero
indicator itself. ``DACConfig(absorbing=False)`` (``train dac --no-absorbing``) is the ablation: raw
observations, and a termination's value fixed at 0.

Example::

    from dacairl.algorithms.dac import DAC, DACConfig
    from dacairl.data import collect_expert_dataset
    from dacairl.learners import RunConfig

    expert = collect_expert_dataset("InvertedPendulum-v5", 5_000)
    result = DAC(expert, DACConfig(expert_size=1_000)).train(
        RunConfig(env_id="InvertedPendulum-v5", total_steps=20_000), run_dir="runs/dac-pendulum")
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

from dacairl.algorithms.adversarial import AdversarialConfig, AdversarialTrainer
from dacairl.data import TransitionDataset
from dacairl.algorithms.discriminators import DACDiscriminator, DACDiscriminatorConfig, DiscBatch
from dacairl.learners.sac import SACConfig
from dacairl.learners.td3 import TD3Config


@dataclass
class DACConfig(AdversarialConfig):
    """Settings of DAC: learner, discriminator, expert data, one D step per env step."""

    learner: str = "td3"
    """Policy optimiser: 'td3' (the paper's Algorithm 1) or 'sac'."""
    td3: TD3Config = field(default_factory=TD3Config)
    """TD3 settings (used when learner='td3')."""
    sac: SACConfig = field(default_factory=SACConfig)
    """SAC settings (used when learner='sac')."""
    disc: DACDiscriminatorConfig = field(default_factory=DACDiscriminatorConfig)
    """Discriminator D(s, a): network, learning rate, gradient penalty."""
    absorbing: bool = True
    """Wrap true terminations with absorbing states (the DAC paper). False: the ablation, where a
    termination ends bootstrapping (its value is fixed at 0) and nothing after it is scored by D."""


class DAC(AdversarialTrainer):
    """DAC: ``DACDiscriminator`` + TD3 (or SAC), with absorbing states and rewards from the current D.

    | argument | meaning |
    |---|---|
    | expert   | the expert's ``TransitionDataset`` (or its file); wrapped with absorbing states here |
    | config   | ``DACConfig`` |

    ``train(run, run_dir=..., resume=..., progress=..., callback=...)`` returns a ``TrainResult``.
    """

    algo = "dac"
    learners = ("td3", "sac")
    config: DACConfig

    def __init__(self, expert: TransitionDataset | str | os.PathLike, config: DACConfig | None = None):
        super().__init__(expert, config or DACConfig())

    @property
    def learner_absorbing(self) -> bool:
        """The learner, the replay and D see the absorbing-state representation (``config.absorbing``)."""
        return self.config.absorbing

    def build_discriminator(self, obs_dim: int, act_dim: int) -> DACDiscriminator:
        return DACDiscriminator(obs_dim, act_dim, self.config.disc)

    def expert_transitions(self) -> DiscBatch:
        """The expert data wrapped with absorbing states (``terminated`` is 0 everywhere after wrapping);
        without them, the raw transitions (D reads only s and a)."""
        return self.wrapped_expert_transitions() if self.config.absorbing else self.raw_expert_transitions()
