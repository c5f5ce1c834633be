"""The one map from an imitation algorithm's name to its config class, trainer class and learners, and from
command-line style settings to its config.

``python -m dacairl train``, the experiment grids (``dacairl.lab.experiments.RunSpec``), the DAC-AIRL
pipeline (``dacairl.lab.pipeline.PipelineConfig``) and the widgets (``dacairl.ui.widgets``) all build
their configs here, so a sweep run, a pipeline stage and a ``train`` run with the same settings are the
same run::

    from dacairl.algorithms.registry import algorithm_config, make_trainer

    config = algorithm_config("dac", hidden=(64, 64), expert_size=5_000)      # TD3, 1,000 warm-up steps
    result = make_trainer("dac", "data/bw-30k.npz", config).train(run)

| algorithm | config        | trainer | learners (default first) |
|---|---|---|---|
| dac       | ``DACConfig``   | ``DAC``   | td3, sac |
| airl      | ``AIRLConfig``  | ``AIRL``  | ppo, sac |
| mixed     | ``MixedConfig`` | ``Mixed`` | sac |

Reward transfer (``train transfer``, ``dacairl.algorithms.reward_transfer``) is not in the table: it trains no
discriminator and imitates no expert, only PPO on a given reward, whose settings are ``learner_config("ppo")``.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, is_dataclass, replace
from typing import Any, Iterable, Mapping

from dacairl.algorithms.adversarial import AdversarialConfig, AdversarialTrainer
from dacairl.algorithms.airl import AIRL, AIRLConfig
from dacairl.algorithms.dac import DAC, DACConfig
from dacairl.algorithms.mixed import Mixed, MixedConfig
from dacairl.learners.ppo import PPOConfig
from dacairl.learners.sac import SACConfig
from dacairl.learners.td3 import TD3Config

#: Each learner's config class.
LEARNER_CONFIGS: dict[str, type] = {"sac": SACConfig, "td3": TD3Config, "ppo": PPOConfig}
#: The learners whose critic bootstraps through the absorbing state, where the action it takes there
#: (``AdversarialConfig.absorbing_action``) matters; PPO's does not.
OFF_POLICY_LEARNERS: tuple[str, ...] = ("td3", "sac")
#: Random-action warm-up steps of the off-policy learners in ``train``, sweeps, the pipeline and the
#: widgets (the learner configs' own 10,000 suits long runs only).
LEARNING_STARTS = 1_000


@dataclass(frozen=True)
class Algorithm:
    """One imitation algorithm: how tables name it, its config class and its trainer class."""

    name: str
    """Its name in ``train ALGO``, run ids and records ('dac', 'airl', 'mixed')."""
    label: str
    """How a panel or a table names it."""
    config_class: type[AdversarialConfig]
    """Its config dataclass (a subclass of ``AdversarialConfig``)."""
    trainer_class: type[AdversarialTrainer]
    """Its trainer: ``trainer_class(expert, config).train(run, ...)``."""

    @property
    def learners(self) -> tuple[str, ...]:
        """The learners it accepts, its default first."""
        return self.trainer_class.learners

    @property
    def default_learner(self) -> str:
        return self.learners[0]


ALGORITHMS: dict[str, Algorithm] = {
    "dac": Algorithm("dac", "DAC", DACConfig, DAC),
    "airl": Algorithm("airl", "AIRL", AIRLConfig, AIRL),
    "mixed": Algorithm("mixed", "DAC-regulated AIRL (mixed)", MixedConfig, Mixed),
}


def get_algorithm(name: str) -> Algorithm:
    """``ALGORITHMS[name]``; an unknown name raises ``ValueError`` listing the valid ones."""
    try:
        return ALGORITHMS[name]
    except KeyError:
        raise ValueError(f"unknown imitation algorithm {name!r}; valid: {', '.join(ALGORITHMS)}") from None


def learner_config(learner: str, hidden: tuple[int, ...] | None = None, learning_starts: int | None = None,
                   settings: Mapping[str, Any] | None = None) -> Any:
    """The settings of ``learner`` ('sac', 'td3', 'ppo'): its config's defaults, then ``hidden`` if given, the
    off-policy warm-up ``learning_starts`` (None: ``LEARNING_STARTS``; PPO has none: given, a ``ValueError``)
    and the further fields ``settings``."""
    if learner not in LEARNER_CONFIGS:
        raise ValueError(f"unknown learner {learner!r}; valid: {', '.join(LEARNER_CONFIGS)}")
    changes: dict[str, Any] = {} if hidden is None else {"hidden": tuple(hidden)}
    if learner in OFF_POLICY_LEARNERS:
        changes["learning_starts"] = LEARNING_STARTS if learning_starts is None else learning_starts
    elif learning_starts is not None:
        raise ValueError("learning_starts is for off-policy learners (sac, td3); PPO has no warm-up")
    return replace(LEARNER_CONFIGS[learner](), **changes, **(settings or {}))


def algorithm_config(algo: str, learner: str | None = None, *, hidden: tuple[int, ...] | None = None,
                     learning_starts: int | None = None, learner_settings: Mapping[str, Any] | None = None,
                     overrides: Iterable[tuple[str, Any]] = (), **settings: Any) -> AdversarialConfig:
    """The config of ``algo`` with ``learner`` (None: its default) built from command-line style settings.

    | argument | meaning |
    |---|---|
    | hidden, learning_starts, learner_settings | the learner's config (``learner_config``), set under its name |
    | overrides | further settings as (dotted key, value) pairs, applied last: ``("disc.hidden", (32, 32))`` |
    | settings  | top-level fields of the config, None meaning its default: ``expert_size``, ``alpha`` (mixed), ``absorbing_action``, ``absorbing`` (dac, airl), ... |

    A setting the algorithm does not have raises ``ValueError``.
    """
    spec = get_algorithm(algo)
    learner = spec.default_learner if learner is None else learner
    if learner not in spec.learners:
        raise ValueError(f"{algo} learner must be one of {spec.learners}, got {learner!r}")
    names = {f.name for f in fields(spec.config_class)}
    given = {k: v for k, v in settings.items() if v is not None}
    for key in given:
        if key not in names or key in LEARNER_CONFIGS or key == "learner":
            raise ValueError(f"{key} is not a setting of {algo}; its settings: "
                             f"{', '.join(sorted(names - {'learner', *LEARNER_CONFIGS}))}")
    config = spec.config_class(learner=learner, **given, **{learner: learner_config(
        learner, hidden=hidden, learning_starts=learning_starts, settings=learner_settings)})
    for key, value in overrides:
        config = set_setting(config, key, value)
    return config


def set_setting(config: Any, key: str, value: Any) -> Any:
    """``config`` (a new object) with the setting at dotted ``key`` set to ``value``, e.g. ``"sac.batch_size"``;
    a key that names no setting raises ``ValueError``."""

    def set_path(obj: Any, path: list[str]) -> Any:
        if not is_dataclass(obj) or path[0] not in {f.name for f in fields(obj)}:
            raise ValueError(f"override {key!r}: {type(obj).__name__} has no setting {path[0]!r}")
        inner = value if len(path) == 1 else set_path(getattr(obj, path[0]), path[1:])
        return replace(obj, **{path[0]: inner})

    return set_path(config, key.split("."))


def get_setting(config: Any, key: str) -> Any:
    """The value of the setting at dotted ``key`` of ``config``."""
    for name in key.split("."):
        config = getattr(config, name)
    return config


def make_trainer(algo: str, expert: Any, config: AdversarialConfig) -> AdversarialTrainer:
    """The trainer of ``algo`` on ``expert`` (a ``TransitionDataset`` or its file) with ``config``."""
    return get_algorithm(algo).trainer_class(expert, config)


__all__ = ["ALGORITHMS", "LEARNER_CONFIGS", "LEARNING_STARTS", "OFF_POLICY_LEARNERS", "Algorithm", "algorithm_config",
           "get_algorithm", "get_setting", "learner_config", "make_trainer", "set_setting"]
