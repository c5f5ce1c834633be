"""Record compatibility: settings whose default changed after runs were recorded with the old one.

A run id hashes a run's spec, not the config defaults, so a changed default alone would make a recorded
spec rebuild as a run it never was. Each such setting is a ``Pin`` of ``PINS``: every new grid run it
applies to names it in its overrides (``pin``), with the value it has now, so new runs get new ids; a
spec, record or pipeline setting without it was recorded before and is read with the value it ran with
(``with_before``, ``PipelineConfig.from_dict``, ``fill_before``). An experiment whose budget or variants set
a pin's key itself (airl-tuning's entropy weight) never has the pin added to any of its runs. The history of
each default is in ``docs/findings/`` (absorbing-action.md, dac-loss-weighting.md, airl-tuning.md).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Iterable

from dacairl.algorithms.registry import OFF_POLICY_LEARNERS, get_setting, set_setting

Override = tuple[str, Any]


@dataclass(frozen=True)
class Pin:
    """One setting whose default changed after runs were recorded."""

    key: str
    """Dotted key in the algorithm config (a ``RunSpec`` override, config.json's ``algorithm`` section)."""
    algos: tuple[str, ...]
    """The algorithms it applies to."""
    learners: tuple[str, ...]
    """The learners it applies to (with another it computes nothing, and is neither pinned nor compared)."""
    now: Any
    """The value new grid runs pin."""
    before: Any
    """The value every run recorded without it ran with."""
    era: int
    """When it was pinned, in order: a spec recorded before era k lacks every pin of era k or later."""
    pipeline_field: str | None
    """The ``PipelineConfig`` setting that holds it for the pipeline's stages (None: no stage has it)."""
    label: str
    """How a table names a run that holds the value ``before`` (a run with the value ``now`` goes unnamed)."""

    def applies(self, algo: str, learner: str) -> bool:
        return algo in self.algos and learner in self.learners

    @property
    def name(self) -> str:
        """Its name in ``rule_set``: the pipeline field if it has one, else the config key."""
        return self.pipeline_field or self.key


PINS: tuple[Pin, ...] = (
    Pin("absorbing_action", ("dac", "airl", "mixed"), OFF_POLICY_LEARNERS, "zero", "policy", 1, "absorbing_action",
        "policy action in s_a"),
    Pin("absorbing_in_actor_loss", ("dac", "airl", "mixed"), OFF_POLICY_LEARNERS, False, True, 2,
        "absorbing_in_actor_loss", "s_a rows in the actor loss"),
    Pin("disc.bce_weight", ("dac",), OFF_POLICY_LEARNERS, 1.0, 0.5, 2, "dac_bce_weight", "DAC loss 0.5 x BCE"),
    Pin("dac_disc.bce_weight", ("mixed",), OFF_POLICY_LEARNERS, 1.0, 0.5, 2, "dac_bce_weight",
        "DAC loss 0.5 x BCE"),
    Pin("airl_disc.reward_hidden", ("mixed",), OFF_POLICY_LEARNERS, (32, 32), (256, 256), 3, None,
        "AIRL D 256x256"),
    Pin("airl_disc.potential_hidden", ("mixed",), OFF_POLICY_LEARNERS, (32, 32), (256, 256), 3, None,
        "AIRL D 256x256"),
    # AIRL's with PPO only: with SAC (reward f) its default stays 1.0
    Pin("entropy_weight", ("airl",), ("ppo",), 0.1, 1.0, 4, "airl_entropy_weight", "AIRL reward f - log pi"),
)
#: ``absorbing_action`` of every run recorded without it: the actor's action in the absorbing state.
ABSORBING_ACTION_BEFORE = PINS[0].before
#: The algorithm each arm of a DAC-AIRL pipeline record trained (its ``algo`` is the arm's name).
STAGE_ALGOS: dict[str, str] = {"dac-airl": "airl", "airl-only": "airl"}
#: ``PipelineConfig`` settings that hold pins, and the value a pipeline recorded without one ran with.
PIPELINE_BEFORE: dict[str, Any] = {p.pipeline_field: p.before for p in PINS if p.pipeline_field}


def pins_for(algo: str, learner: str) -> tuple[Pin, ...]:
    """The pins that apply to runs of ``algo`` with ``learner``."""
    return tuple(p for p in PINS if p.applies(algo, learner))


def pin(algo: str, learner: str, overrides: tuple[Override, ...],
        kept: Iterable[str] = ()) -> tuple[Override, ...]:
    """``overrides`` of a new grid run with every pin that applies and that it does not set added, at its
    value now. ``kept``: keys that the run's experiment sets itself in its budget or any variant
    (``Experiment.set_keys``); no pin adds them, so a variant that leaves such a key out runs with the value
    the experiment's other runs are compared against, its value before (``with_before``)."""
    given = set(dict(overrides)) | set(kept)
    return overrides + tuple((p.key, p.now) for p in pins_for(algo, learner) if p.key not in given)


def with_before(config: Any, algo: str, learner: str, overrides: Iterable[Override]) -> Any:
    """``config`` of a spec with ``overrides`` where every pin that applies and that the overrides lack is set
    to its value before: what a spec recorded before the pin ran with."""
    given = dict(overrides)
    for p in pins_for(algo, learner):
        if p.key not in given:
            config = set_setting(config, p.key, p.before)
    return config


def unpinned(algo: str, learner: str, overrides: tuple[Override, ...],
             kept: Iterable[str] = ()) -> list[tuple[Override, ...]]:
    """The overrides a spec with ``overrides`` had when recorded before each era of its pins, latest era
    first: the pins of that era and later left out (where they hold their value now). ``kept``: keys that the
    experiment's budget or variant sets itself (``Experiment.set_keys``), which a pin never added."""
    kept = set(kept)
    pins = [p for p in pins_for(algo, learner) if p.key not in kept]
    out = []
    for era in sorted({p.era for p in pins}, reverse=True):
        before = _without_pins_from(era, pins, overrides)
        if before != overrides and before not in out:
            out.append(before)
    return out


def _without_pins_from(era: int, pins: list[Pin], overrides: tuple[Override, ...]) -> tuple[Override, ...]:
    """``overrides`` without the ``pins`` of ``era`` and later where they hold their value now."""
    dropped = {(p.key, p.now) for p in pins if p.era >= era}
    return tuple(o for o in overrides if o not in dropped)


def before_pin(algo: str, learner: str, overrides: tuple[Override, ...], key: str,
               kept: Iterable[str] = ()) -> tuple[Override, ...]:
    """``overrides`` of a new grid run as the run was recorded before the pin of ``key`` (its config key or its
    ``PipelineConfig`` field): that pin and every later one left out where they hold their value now, so they
    run with their value before (``with_before``); the entry of that era in ``unpinned``, so the run id is one
    that ``dacairl.lab.results.spec_for`` knows. ``kept``: as in ``pin``. ValueError where no such pin applies
    to ``algo`` with ``learner``, or the experiment sets the key itself."""
    kept = set(kept)
    pins = [p for p in pins_for(algo, learner) if p.key not in kept]
    match = [p for p in pins if key in (p.key, p.name)]
    if not match:
        known = sorted({p.key for p in PINS})
        applies = sorted(p.key for p in pins)
        raise ValueError(f"{key!r} is not a changed default of {algo} ({learner}) runs here; "
                         f"theirs: {', '.join(applies) or 'none'} (all changed defaults: {', '.join(known)})")
    return _without_pins_from(match[0].era, pins, overrides)


def unpinned_pipeline(settings: dict[str, Any]) -> list[dict[str, Any]]:
    """The ``PipelineConfig`` settings a pipeline with ``settings`` had when recorded before each era of the
    pins, latest era first: the settings of that era and later at their value before."""
    out = []
    for era in sorted({p.era for p in PINS if p.pipeline_field}, reverse=True):
        before = {**settings, **{p.pipeline_field: p.before for p in PINS if p.era >= era and p.pipeline_field}}
        if before != settings and before not in out:
            out.append(before)
    return out


#: Settings of the adversarial configs added after runs were recorded, with the value those runs computed with
#: (a config.json without one reads as if it had it; no default changed, so no run id does).
ADDED_SETTINGS: dict[str, Any] = {"disc_every": 1}


#: The learner settings sections of an adversarial algorithm's config (``AdversarialConfig``): a run reads only
#: its own learner's.
LEARNER_SECTIONS = ("td3", "sac", "ppo")


def fill_before(algorithm: dict[str, Any]) -> dict[str, Any]:
    """config.json's ``algorithm`` section (name, learner and the config) as it reads now: each setting of
    ``ADDED_SETTINGS`` and each pin that applies and that it lacks set to its value before, and each pin that
    does not apply left out, as are the settings of the learners it does not train with (two runs that differ
    only there compute the same)."""
    out = _copy(algorithm)
    algo, learner = out.get("name"), out.get("learner")
    if "disc_batch_size" in out:  # an adversarial algorithm's config
        for key, value in ADDED_SETTINGS.items():
            out.setdefault(key, value)
        for other in LEARNER_SECTIONS:
            if other != learner and isinstance(out.get(other), dict):
                out.pop(other)
    for p in PINS:
        path = p.key.split(".")
        if algo not in p.algos:
            continue
        parent = out
        for name in path[:-1]:
            parent = parent.get(name)
            if not isinstance(parent, dict):
                break
        else:
            if not p.applies(algo, learner):
                parent.pop(path[-1], None)
            else:
                parent.setdefault(path[-1], p.before)
    return out


def rules_of(algo: str, learner: str, config: Any) -> tuple[tuple[str, Any], ...]:
    """(key, value) of every pin that applies to ``config`` (an algorithm config)."""
    return tuple((p.key, get_setting(config, p.key)) for p in pins_for(algo, learner))


def record_rules(record: dict[str, Any]) -> tuple[tuple[str, Any], ...]:
    """(key, value) of every pin that applies to a published record's run: from its ``algorithm`` section,
    else its spec's overrides or pipeline settings, else the value before."""
    algo, learner = STAGE_ALGOS.get(record.get("algo"), record.get("algo")), record.get("learner")
    algorithm, spec = record.get("algorithm") or {}, record.get("spec") or {}
    overrides, pipeline = dict(map(tuple, spec.get("overrides") or ())), spec.get("pipeline")
    out = []
    for p in pins_for(algo, learner):
        found, value = _lookup(algorithm, p.key)
        if not found:
            value = (overrides.get(p.key, p.before) if pipeline is None or p.pipeline_field is None
                     else pipeline.get(p.pipeline_field, p.before))
        out.append((p.key, tuple(value) if isinstance(value, list) else value))  # JSON lists: hidden sizes
    return tuple(out)


def rule_set(record: dict[str, Any]) -> tuple[tuple[str, Any], ...]:
    """The pinned settings a published record's result depends on, named by their ``PipelineConfig`` field and
    sorted: ``record_rules`` of a training run (() where no pin applies); every arm of a DAC-AIRL pipeline has
    its pipeline's (DAC-AIRL trains on the rollouts of the pipeline's DAC stage)."""
    pipeline = (record.get("spec") or {}).get("pipeline")
    if pipeline is not None:
        return tuple(sorted((f, pipeline.get(f, before)) for f, before in PIPELINE_BEFORE.items()))
    field = {p.key: p.name for p in PINS}
    return tuple(sorted((field[key], value) for key, value in record_rules(record)))


def rules_label(rules: Iterable[tuple[str, Any]]) -> tuple[str, ...]:
    """How a table names the settings of ``rules`` (pairs of ``record_rules`` or ``rule_set``) that are not at their
    value now: a pin's ``label`` for its value before, 'key=value' for any other; () for today's rules."""
    out = []
    for key, value in rules:
        p = next(p for p in PINS if key in (p.key, p.name))
        if value != p.now:
            text = p.label if value == p.before else f"{key}={value}"
            if text not in out:
                out.append(text)
    return tuple(out)


def rules_age(rules: Iterable[tuple[str, Any]]) -> tuple[bool, ...]:
    """A sort key of rule sets (``rule_set``), today's first: for each pin, latest era first, whether ``rules``
    holds another value than its value now."""
    given = dict(rules)
    order = sorted({p.name: p for p in PINS}.values(), key=lambda p: -p.era)
    return tuple(p.name in given and given[p.name] != p.now for p in order)


def _lookup(d: dict[str, Any], key: str) -> tuple[bool, Any]:
    """(True, the value at dotted ``key`` of nested dict ``d``), or (False, None) where there is none."""
    for name in key.split("."):
        if not isinstance(d, dict) or name not in d:
            return False, None
        d = d[name]
    return True, d


def _copy(d: Any) -> Any:
    return {k: _copy(v) for k, v in d.items()} if isinstance(d, dict) else d


__all__ = ["ABSORBING_ACTION_BEFORE", "PINS", "PIPELINE_BEFORE", "Pin", "before_pin", "fill_before", "pin",
           "pins_for", "STAGE_ALGOS", "record_rules", "rule_set", "rules_age", "rules_label", "rules_of", "unpinned",
           "unpinned_pipeline", "with_before"]
