"""The DAC-AIRL workflow (paper sections 5.1-5.2, 6.4) as resumable stages in one output folder.

The workflow trains AIRL, the learner whose reward transfers, on more data than the expert gave.
DAC, which learns from little data, makes up the difference (the paper's Figure 3)::

    expert set E (n)  ->  DAC on E  ->  E + DAC rollouts (m)  ->  AIRL on the m  ->  evaluate
                      \\->  AIRL on E alone, same AIRL budget (the paper's "AIRL-only" baseline)

It ends in a comparison of DAC alone, DAC-AIRL and AIRL-only (and the expert, for scale) on normal
terrain and, for BipedalWalker-v3, on the hardcore terrain seeds 42, 1126, 1140, 37 of the paper.

The folder (``run_pipeline(config, out_dir)``; ``python -m dacairl pipeline ... --out DIR``)::

    pipeline.json        the settings (PipelineConfig) and provenance; a rerun must have the same settings
    expert.npz           stage expert     n transitions of the shipped expert (dacairl.data)
    dac/                 stage dac        DAC run folder on expert.npz (policy.pt, checkpoint.pt, ...)
    augmented.npz        stage augment    m transitions: expert.npz + DAC rollouts, source-tagged
    dac-airl/            stage dac-airl   AIRL run folder on augmented.npz
    airl-only/           stage airl-only  AIRL run folder on expert.npz, the same steps
    evaluation.json      stage evaluate   returns of expert, DAC, DAC-AIRL, AIRL-only on both terrains
    comparison.txt       stage report     the comparison table
    comparison.png       stage report     the figure (returns per episode; learning curves if recorded), drawn by
                                          the ``figure`` that ``run_pipeline`` gets (the CLI's: ui.plots)
    results.json         stage report     table, augmentation, settings, wall times, provenance
    stages/<stage>.json  one marker per finished stage: its outputs with their SHA-256

Every file is written atomically (``dacairl.io``), and a stage's marker only after its outputs.
A rerun of the same command checks each marker (its outputs exist, unchanged) and continues at the
first unfinished stage. A stage that another folder already holds with the same inputs is copied from there
(``reuse_from``): another pipeline folder, a training run folder, or a results folder (``assets/results``),
whose published finished runs lend their shipped policies, so that a fresh checkout on another machine need not
train a 600k-step DAC again. A training stage continues from its run folder's checkpoint (the trainers'
``resume=True``). A folder made with other settings, a marker whose output is missing or changed,
or a marker after an unfinished stage raises ``PipelineError`` (a ``ValueError``) that says what to do.

Which policies are compared: every run's *final* ``policy.pt``. The ``policy_best.pt`` of a run
is picked by the environment's reward, which an imitation learner does not have.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import sys
import time
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any, TextIO

from dacairl.algorithms.adversarial import AdversarialTrainer
from dacairl.algorithms.airl import AIRLConfig
from dacairl.algorithms.augment import augment, load_dac_score
from dacairl.algorithms.dac import DACConfig
from dacairl.algorithms.registry import LEARNING_STARTS, algorithm_config, make_trainer
from dacairl.data import TransitionDataset, collect_expert_dataset, load_dataset
from dacairl.envs import HARDCORE_SEEDS, env_info
from dacairl.evaluate import EVAL_SEED_BASE, evaluate
from dacairl.expert import load_expert
from dacairl.io import atomic_write_bytes, atomic_write_json, provenance, read_metrics, read_records
from dacairl.lab.compat import PIPELINE_BEFORE, fill_before, pins_for
from dacairl.learners.run import RunConfig
from dacairl.policy import load_policy

#: ``save_figure(arms, out_dir, config, path)``: draws the comparison figure of a finished evaluation into
#: ``path`` (``dacairl.ui.plots.save_comparison_figure``).
FigureWriter = Callable[[list[dict[str, Any]], Path, "PipelineConfig", Path], Path]

#: The stages, in the order they run.
STAGES: tuple[str, ...] = ("expert", "dac", "augment", "dac-airl", "airl-only", "evaluate", "report")
FORMAT = "dacairl-pipeline"
FORMAT_VERSION = 1
#: Settings that may differ on a rerun: they change how fast a stage runs, not what it computes.
RESUMABLE_CHANGES = ("threads",)
#: Settings that only the augmentation, and what trains on its output, read.
AUGMENTATION_SETTINGS = ("augmented_size", "filter_oversample", "deterministic_rollouts")
#: Stages that do not read ``AUGMENTATION_SETTINGS``: two pipelines that differ only in those (30k -> 150k
#: and 30k -> 300k) compute the same expert set, DAC run and AIRL-only run, so one may copy them from the
#: other (``run_pipeline(reuse_from=...)``) instead of training them again.
SHAREABLE_STAGES = ("expert", "dac", "airl-only")
#: The stages that train: each writes a training run folder of its name.
TRAINING_STAGES = ("dac", "dac-airl", "airl-only")
#: The compared arms: (name in the table, run folder or None for the shipped expert, data it trained on).
ARMS: tuple[tuple[str, str | None, str], ...] = (
    ("expert", None, "-"),
    ("DAC", "dac", "expert.npz"),
    ("DAC-AIRL", "dac-airl", "augmented.npz"),
    ("AIRL-only", "airl-only", "expert.npz"),
)
#: The paper's Table 2 (BipedalWalker-v3, average hardcore return after 600k steps):
#: (n, m) -> (DAC-AIRL, AIRL only).
PAPER_TABLE2: dict[tuple[int, int], tuple[float, float]] = {
    (5_000, 100_000): (-59.84, -62.07),
    (30_000, 150_000): (-52.74, -60.58),
    (30_000, 300_000): (-45.14, -57.26),
}


#: ``table_rows`` reports when each run's training-time evaluation first reached this share of the
#: expert's return.
REACHED_SHARE = 0.9


class PipelineError(ValueError):
    """The output folder does not fit this pipeline: other settings, a missing or changed stage output."""


def _hidden_tuple(value: Any) -> tuple[int, ...] | None:
    return None if value is None else tuple(int(h) for h in value)


@dataclass(frozen=True)
class PipelineConfig:
    """Settings of one DAC-AIRL workflow: data sizes, budgets, seeds, evaluation, filter, networks."""

    env_id: str = "BipedalWalker-v3"
    """Environment (trained on normal terrain; BipedalWalker-v3 is also evaluated on hardcore terrain)."""
    expert_size: int = 30_000
    """n: expert transitions, rolled out by the shipped expert in assets/experts/."""
    augmented_size: int = 300_000
    """m: transitions after augmentation (the n expert ones + m - n of the DAC policy); m > n."""
    dac_steps: int = 600_000
    """Environment steps of DAC's training on the expert set."""
    airl_steps: int = 600_000
    """Environment steps of each AIRL run (DAC-AIRL and AIRL-only get the same budget)."""
    seed: int = 0
    """Seed of the training runs and of the augmentation rollouts."""
    data_seed: int = 0
    """Seed of the expert data collection (dacairl.data.collect_expert_dataset)."""
    eval_episodes: int = 10
    """Normal-terrain episodes of the final evaluation of each policy (seeds 10_000_000 + i)."""
    eval_every: int = 0
    """Evaluate during training every this many env steps, for learning curves (0: no curves)."""
    filter_oversample: int = 1
    """1: keep every DAC rollout; k >= 2: roll out k times the m - n transitions needed and keep the
    episodes with the highest mean DAC discriminator logit (never by environment reward)."""
    deterministic_rollouts: bool = True
    """Augment with the DAC policy's deterministic action (False: sampled; needs dac_learner='sac')."""
    dac_learner: str = "td3"
    """DAC's policy optimiser: 'td3' (the paper's Algorithm 1) or 'sac'."""
    airl_learner: str = "ppo"
    """AIRL's policy optimiser: 'ppo' (the AIRL paper) or 'sac'."""
    dac_hidden: tuple[int, ...] | None = None
    """Hidden layers of DAC's actor and critic (None: the learner's default, 256x256)."""
    airl_hidden: tuple[int, ...] | None = None
    """Hidden layers of AIRL's actor and critic (None: the learner's default, 64x64 for PPO)."""
    dac_disc_hidden: tuple[int, ...] = (100, 100)
    """Hidden layers of DAC's discriminator D(s, a)."""
    airl_disc_hidden: tuple[int, ...] = (256, 256)
    """Hidden layers of AIRL's reward g and potential h."""
    airl_disc_updates: int | None = None
    """AIRL's discriminator steps per round (per rollout with PPO; None: AIRL's default, 16 with PPO,
    1 with SAC)."""
    disc_batch_size: int = 256
    """Expert (and as many policy) transitions per discriminator step, DAC and AIRL."""
    batch_size: int | None = None
    """Minibatch of the off-policy learners (TD3/SAC; None: their default, 256)."""
    ppo_n_steps: int = 2048
    """Steps per PPO rollout (AIRL with PPO trains in whole rollouts and may run a little past airl_steps)."""
    learning_starts: int = LEARNING_STARTS
    """Random-action warm-up of the off-policy learners, as ``python -m dacairl train``."""
    checkpoint_every: int = 25_000
    """Checkpoint the training runs every this many env steps (a killed stage resumes from there)."""
    absorbing_action: str = "zero"
    """The action DAC's critic target (and AIRL's, with SAC) takes in the absorbing state
    (``AdversarialConfig.absorbing_action``); settings recorded without it read as 'policy', what they ran."""
    absorbing_in_actor_loss: bool = False
    """Whether absorbing-state rows enter DAC's actor loss (and AIRL's, with SAC)
    (``AdversarialConfig.absorbing_in_actor_loss``); settings recorded without it read as True, what they ran."""
    dac_bce_weight: float = 1.0
    """Weight of each BCE mean in DAC's discriminator loss (``DACDiscriminatorConfig.bce_weight``); settings
    recorded without it read as 0.5, what they ran."""
    airl_entropy_weight: float = 0.1
    """Weight w of -log pi in the reward ``f - w log pi`` of the AIRL stages with PPO
    (``AIRLConfig.entropy_weight``; with SAC they keep AIRL's default); settings recorded without it read as
    1.0, what they ran."""
    threads: int = 1
    """torch threads (may change between a run and its resumption)."""

    def __post_init__(self) -> None:
        for name in ("dac_hidden", "airl_hidden", "dac_disc_hidden", "airl_disc_hidden"):
            object.__setattr__(self, name, _hidden_tuple(getattr(self, name)))
        env_info(self.env_id)  # an unknown env raises a ValueError listing the supported ones
        if self.expert_size < 1:
            raise ValueError(f"expert_size must be >= 1, got {self.expert_size}")
        if self.augmented_size <= self.expert_size:
            raise ValueError(f"augmented size m={self.augmented_size} must be larger than the expert size "
                             f"n={self.expert_size}: nothing to add")
        for name in ("dac_steps", "airl_steps", "eval_episodes", "filter_oversample", "disc_batch_size",
                     "ppo_n_steps", "checkpoint_every", "threads"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        for name in ("seed", "data_seed", "eval_every", "learning_starts"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        for name in ("batch_size", "airl_disc_updates"):
            if getattr(self, name) is not None and getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        for name in ("dac_hidden", "airl_hidden", "dac_disc_hidden", "airl_disc_hidden"):
            sizes = getattr(self, name)
            if sizes is not None and (not sizes or min(sizes) < 1):
                raise ValueError(f"{name} must be layer sizes >= 1, got {sizes}")
        if self.dac_learner not in ("td3", "sac"):
            raise ValueError(f"dac_learner must be 'td3' or 'sac', got {self.dac_learner!r}")
        if self.airl_learner not in ("ppo", "sac"):
            raise ValueError(f"airl_learner must be 'ppo' or 'sac', got {self.airl_learner!r}")
        if not self.deterministic_rollouts and self.dac_learner == "td3":
            raise ValueError("deterministic_rollouts=False samples actions, but a TD3 policy is "
                             "deterministic; use dac_learner='sac'")
        self.dac_config(), self.airl_config()  # the algorithms' configs check their own settings

    # ---- identity ---------------------------------------------------------------------------------

    def settings(self) -> dict[str, Any]:
        """Every setting as plain JSON values (tuples as lists)."""
        return json.loads(json.dumps(asdict(self)))

    def to_dict(self) -> dict[str, Any]:
        """The settings as plain JSON values, but a setting pinned since runs were recorded
        (``dacairl.lab.compat``) left out where it holds the value those runs had: the settings of a pipeline
        recorded before have the same id now. ``from_dict`` reads them back."""
        return {k: v for k, v in self.settings().items()
                if not (k in PIPELINE_BEFORE and v == PIPELINE_BEFORE[k])}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> PipelineConfig:
        """Settings from ``to_dict()`` (e.g. ``pipeline.json``); unknown keys are refused, and a pinned setting
        absent has the value it had before it was pinned."""
        unknown = set(d) - {f.name for f in fields(cls)}
        if unknown:
            raise ValueError(f"not PipelineConfig settings: {', '.join(sorted(unknown))}")
        return cls(**{**PIPELINE_BEFORE, **d})

    # ---- what it builds -----------------------------------------------------------------------------

    def _learner_settings(self, learner: str) -> dict[str, Any]:
        if learner == "ppo":
            return {"n_steps": self.ppo_n_steps}
        return {} if self.batch_size is None else {"batch_size": self.batch_size}

    def dac_config(self) -> DACConfig:
        """The ``DACConfig`` of stage dac."""
        return algorithm_config(
            "dac", self.dac_learner, hidden=self.dac_hidden, learning_starts=self.learning_starts,
            learner_settings=self._learner_settings(self.dac_learner), disc_batch_size=self.disc_batch_size,
            absorbing_action=self.absorbing_action, absorbing_in_actor_loss=self.absorbing_in_actor_loss,
            overrides=(("disc.hidden", self.dac_disc_hidden), ("disc.bce_weight", self.dac_bce_weight)))

    def airl_config(self) -> AIRLConfig:
        """The ``AIRLConfig`` of stages dac-airl and airl-only."""
        return algorithm_config(
            "airl", self.airl_learner, hidden=self.airl_hidden,
            learning_starts=None if self.airl_learner == "ppo" else self.learning_starts,
            learner_settings=self._learner_settings(self.airl_learner), disc_batch_size=self.disc_batch_size,
            disc_updates_per_round=self.airl_disc_updates, absorbing_action=self.absorbing_action,
            absorbing_in_actor_loss=self.absorbing_in_actor_loss,
            entropy_weight=self.airl_entropy_weight if self.airl_learner == "ppo" else None,
            overrides=(("disc.reward_hidden", self.airl_disc_hidden),
                       ("disc.potential_hidden", self.airl_disc_hidden)))

    def run_config(self, steps: int) -> RunConfig:
        """The ``RunConfig`` of a training stage: normal terrain, evaluations only for learning curves."""
        curves = self.eval_every > 0
        return RunConfig(env_id=self.env_id, total_steps=steps, seed=self.seed, eval_every=self.eval_every,
                         eval_episodes=self.eval_episodes if curves else 0,
                         eval_hardcore=curves and env_info(self.env_id).has_hardcore,
                         checkpoint_every=self.checkpoint_every, threads=self.threads)


@dataclass
class PipelineResult:
    """What ``run_pipeline`` did and where things are."""

    out_dir: str
    """The output folder."""
    done: list[str]
    """Stages finished after this call (in order)."""
    ran: list[str]
    """Stages this call ran (the others were finished before, or come after ``until``)."""
    results: dict[str, Any] | None
    """The contents of results.json once stage report is done, else None."""
    copied: dict[str, str] = field(default_factory=dict)
    """Stages this call copied from another pipeline folder instead of running them: stage -> folder."""


# ------------------------------------------------------------------------------------------------
# Folder, markers
# ------------------------------------------------------------------------------------------------


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def marker_path(out_dir: str | os.PathLike, stage: str) -> Path:
    """Where stage ``stage`` records that it is done: ``out_dir/stages/<stage>.json``."""
    return Path(out_dir) / "stages" / f"{stage}.json"


#: Outputs of each stage (relative to the folder) whose SHA-256 its marker records.
STAGE_OUTPUTS: dict[str, tuple[str, ...]] = {
    "expert": ("expert.npz",),
    "dac": ("dac/policy.pt", "dac/checkpoint.pt", "dac/result.json"),
    "augment": ("augmented.npz",),
    "dac-airl": ("dac-airl/policy.pt", "dac-airl/reward_g.pt", "dac-airl/result.json"),
    "airl-only": ("airl-only/policy.pt", "airl-only/reward_g.pt", "airl-only/result.json"),
    "evaluate": ("evaluation.json",),
    "report": ("results.json", "comparison.txt", "comparison.png"),
}


#: Stage outputs that a stage may leave out: the figure, drawn only when ``run_pipeline`` gets a ``figure``.
OPTIONAL_OUTPUTS = ("comparison.png",)


def _write_marker(out: Path, stage: str, wall: float, summary: dict[str, Any], **extra: Any) -> None:
    outputs = {rel: _sha256(out / rel) for rel in STAGE_OUTPUTS[stage]
               if rel not in OPTIONAL_OUTPUTS or (out / rel).is_file()}
    atomic_write_json(marker_path(out, stage), {"stage": stage, "outputs": outputs, "wall_time_s": wall,
                                                "summary": summary, "provenance": provenance(), **extra})


def _redo_hint(out: Path, stage: str) -> str:
    """How to redo ``stage`` and what follows it: delete their outputs and markers (or use a new folder)."""
    if stage == STAGES[0]:
        return f"start over: empty {out} or choose another folder"
    later = STAGES[STAGES.index(stage):]
    paths = list(dict.fromkeys(rel.split("/")[0] for s in later for rel in STAGE_OUTPUTS[s]))
    paths += [str(marker_path("", s)) for s in later]
    return f"to redo it and what follows, delete {', '.join(paths)} in {out}; or start over in another folder"


def done_stages(out_dir: str | os.PathLike) -> list[str]:
    """The stages finished in ``out_dir``, each checked: outputs present and unchanged, no gap before it.

    Raises ``PipelineError`` naming the stage and the file when a check fails.
    """
    out = Path(out_dir)
    done: list[str] = []
    for stage in STAGES:
        path = marker_path(out, stage)
        if not path.exists():
            later = [s for s in STAGES[STAGES.index(stage) + 1:] if marker_path(out, s).exists()]
            if later:
                raise PipelineError(f"{out} is inconsistent: stage {later[0]!r} is marked done but the "
                                    f"earlier stage {stage!r} is not; {_redo_hint(out, stage)}")
            break
        try:
            outputs = json.loads(path.read_text())["outputs"]
        except (OSError, ValueError, KeyError, TypeError):
            raise PipelineError(f"{path} is not a readable stage marker; {_redo_hint(out, stage)}") from None
        for rel, digest in outputs.items():
            if not (out / rel).is_file():
                raise PipelineError(f"stage {stage!r} is marked done but its output {out / rel} is missing; "
                                    f"{_redo_hint(out, stage)}")
            if _sha256(out / rel) != digest:
                raise PipelineError(f"{out / rel} has changed since stage {stage!r} wrote it; "
                                    f"{_redo_hint(out, stage)}")
        done.append(stage)
    return done


def _open_folder(config: PipelineConfig, out: Path) -> None:
    """Write ``pipeline.json`` into a new folder, or check that an existing one has the same settings."""
    if out.exists() and not out.is_dir():
        raise PipelineError(f"{out} is a file, not a pipeline folder")
    path = out / "pipeline.json"
    if not path.exists():
        if out.exists() and any(out.iterdir()):
            raise PipelineError(f"{out} is not empty and holds no pipeline.json: not a pipeline folder; "
                                f"choose a new or empty folder")
        atomic_write_json(path, {"format": FORMAT, "format_version": FORMAT_VERSION,
                                 "config": config.to_dict(), "provenance": provenance()})
        return
    try:
        stored = json.loads(path.read_text())
        old = stored["config"]
        if stored.get("format") != FORMAT or not isinstance(old, dict):
            raise ValueError
    except (OSError, ValueError, KeyError, TypeError):
        raise PipelineError(f"{path} is not a readable pipeline record") from None
    new = config.to_dict()
    diff = [f"{k} {old.get(k)!r} -> {new[k]!r}" for k in new
            if k not in RESUMABLE_CHANGES and old.get(k) != new[k]]
    if diff:
        raise PipelineError(f"{out} holds a pipeline with other settings ({'; '.join(diff)}); rerun with its "
                            f"settings to resume it, or choose another folder")


def _stage_entries(stage: str) -> list[str]:
    """The files and folders at the top of a pipeline folder that hold ``stage``'s outputs."""
    return list(dict.fromkeys(rel.split("/")[0] for rel in STAGE_OUTPUTS[stage]))


def same_stage_inputs(a: PipelineConfig, b: PipelineConfig, stage: str) -> bool:
    """Whether stage ``stage`` computes the same thing under settings ``a`` and ``b``: every setting equal
    but ``RESUMABLE_CHANGES``, and for ``SHAREABLE_STAGES`` also but ``AUGMENTATION_SETTINGS``; the expert stage,
    DAC and the augmentation (which rolls out DAC's policy), and AIRL-only ignore the pinned settings
    (``dacairl.lab.compat``) that their algorithm and learner do not read (DAC: AIRL's entropy weight)."""
    ignored = set(RESUMABLE_CHANGES) | (set(AUGMENTATION_SETTINGS) if stage in SHAREABLE_STAGES else set())
    reads = {"expert": (), "dac": pins_for("dac", a.dac_learner), "augment": pins_for("dac", a.dac_learner),
             "airl-only": pins_for("airl", a.airl_learner)}
    if stage in reads:
        ignored |= set(PIPELINE_BEFORE) - {p.pipeline_field for p in reads[stage]}
    da, db = a.settings(), b.settings()
    return all(da[k] == db[k] for k in da if k not in ignored)


def _reusable_source(config: PipelineConfig, out: Path, stage: str, reuse_from: list[Path],
                     stages: _Stages) -> Path | None:
    """The first folder of ``reuse_from`` (not ``out``) that holds ``stage`` finished with the same inputs:
    a pipeline folder (``same_stage_inputs``), or for a training stage a training run folder whose
    config.json is the one the stage would write (``same_run``)."""
    for folder in reuse_from:
        if folder.resolve() == out.resolve():
            continue
        try:
            if (folder / "pipeline.json").is_file():
                if not marker_path(folder, stage).is_file():
                    continue
                other = PipelineConfig.from_dict(json.loads((folder / "pipeline.json").read_text())["config"])
                if same_stage_inputs(config, other, stage) and stage in done_stages(folder):
                    return folder
            elif stage in TRAINING_STAGES and same_run(folder, *stages.run_record(stage)):
                return folder
        except (OSError, ValueError, KeyError, TypeError):  # not a (readable, consistent) pipeline or run folder
            continue
    return None


#: Settings of a run's config.json that do not change what it computes: torch threads, and where the
#: expert's policy file lay (the expert data itself is compared by its fingerprint).
_RUN_RECORD_IGNORED = {("run", "threads"), ("expert", "source")}


def _comparable(record: dict[str, Any]) -> dict[str, Any]:
    """A config.json record as it compares: without provenance, ``_RUN_RECORD_IGNORED`` and the pinned settings
    its run does not read, and with the value before of each pinned setting it lacks (``compat.fill_before``)."""
    out = {k: v for k, v in record.items() if k not in ("provenance", "resumed")}
    for section, key in _RUN_RECORD_IGNORED:
        if isinstance(out.get(section), dict):
            out[section] = {k: v for k, v in out[section].items() if k != key}
    if isinstance(out.get("algorithm"), dict):
        out["algorithm"] = fill_before(out["algorithm"])
    return json.loads(json.dumps(out))


def same_run(run_dir: str | os.PathLike, record: dict[str, Any], steps: int) -> bool:
    """Whether ``run_dir`` is a finished training run of ``steps`` steps whose config.json records
    ``record`` (algorithm, learner, run settings and the expert data's fingerprint) but for
    ``_RUN_RECORD_IGNORED``: then it is the run a pipeline stage with that record would train (same
    seed, same machine), and the stage may copy it instead (e.g. a domain-shift DAC run of 30k expert
    transitions is the DAC stage of a 30k -> 300k pipeline of the same seed and budget)."""
    run_dir = Path(run_dir)
    if not _finished_run(run_dir, steps):
        return False
    stored = json.loads((run_dir / "config.json").read_text())
    return _comparable(stored) == _comparable(record)


def _link_or_copy(src: str, dst: str) -> None:
    # A finished stage's files are never written again (and every write replaces a file), so a hard
    # link is as safe as a copy and costs no disk: a DAC checkpoint is tens of MB.
    try:
        os.link(src, dst)
    except OSError:
        shutil.copy2(src, dst)


def _place(src: Path, dst: Path) -> None:
    """Copy file or folder ``src`` to ``dst`` whole: into a temporary name beside it, then renamed over it
    (an unfinished try of the stage's own at ``dst``, e.g. a DAC run stopped half way, is replaced)."""
    tmp = dst.with_name(f".{dst.name}.copying")
    if tmp.is_dir():
        shutil.rmtree(tmp)
    tmp.unlink(missing_ok=True)
    if src.is_dir():
        shutil.copytree(src, tmp, copy_function=_link_or_copy)
    else:
        _link_or_copy(str(src), str(tmp))
    if dst.is_dir():
        shutil.rmtree(dst)
    os.replace(tmp, dst)


def _copy_stage(source: Path, out: Path, stage: str) -> None:
    """Put pipeline folder ``source``'s outputs of ``stage`` into ``out``, then its marker, which records
    where they came from."""
    for name in _stage_entries(stage):
        _place(source / name, out / name)
    marker = json.loads(marker_path(source, stage).read_text())
    atomic_write_json(marker_path(out, stage), {**marker, "copied_from": str(source)})


def _copy_run(source: Path, out: Path, stage: str) -> None:
    """Put the training run folder ``source`` into ``out`` as training stage ``stage``'s folder, then the
    stage's marker (the summary ``_train`` writes), which records where it came from."""
    _place(source, out / stage)
    result = json.loads((out / stage / "result.json").read_text())
    data_size = json.loads((out / stage / "config.json").read_text())["expert"]["size"]
    _write_marker(out, stage, 0.0, {"steps": result["steps"], "wall_time_s": result["wall_time_s"],
                                    "data_size": data_size}, copied_from=str(source))


#: What a training stage copied from a published record needs shipped beside it: (the record's ``shipped`` key,
#: the file in the stage's run folder, whether the stage cannot do without it). DAC's discriminator is needed
#: only by a filtered augmentation (``filter_oversample`` > 1).
PUBLISHED_FILES: dict[str, tuple[tuple[str, str, bool], ...]] = {
    "dac": (("policy", "policy.pt", True), ("disc", "disc.pt", False)),
    "dac-airl": (("policy", "policy.pt", True), ("reward_g", "reward_g.pt", True)),
    "airl-only": (("policy", "policy.pt", True), ("reward_g", "reward_g.pt", True)),
}


def is_results_folder(path: str | os.PathLike) -> bool:
    """Whether ``path`` is a published results folder like ``assets/results``: records (``*.jsonl``) and the
    ``policies/`` they shipped (``dacairl.lab.results.publish``)."""
    path = Path(path)
    return path.is_dir() and (path / "policies").is_dir() and any(path.glob("*.jsonl"))


def _record_config(record: dict[str, Any]) -> dict[str, Any]:
    """The config.json record (without provenance) of the run a published record was made from: the sections
    ``dacairl.lab.records`` copies into it, the expert's less the dataset path that records add."""
    return {"algo": record["algorithm"]["name"], "run": record["run"], "learner": record["learner_config"],
            "algorithm": record["algorithm"],
            "expert": {k: v for k, v in record["expert"].items() if k != "dataset"}}


def _data_seed(record: dict[str, Any]) -> int:
    """The seed of the expert data collection of a published record's run (its spec's, or its pipeline's)."""
    spec = record.get("spec") or {}
    return int(spec.get("data_seed", (spec.get("pipeline") or {}).get("data_seed", 0)))


def _published_source(results_dir: Path, stage: str, stages: _Stages) -> tuple[dict[str, Any], Path, bool] | None:
    """The first finished run published in ``results_dir`` that is training stage ``stage`` (its record, the
    records file, and whether only the expert data's recipe matched): the same config.json record as ``same_run``
    compares (settings, expert data fingerprint, seed, steps) and every file ``PUBLISHED_FILES`` requires shipped.
    On a fresh checkout this is how a pipeline reuses a 600k-step DAC run: its run folder is gone,
    its published policy is not.

    The expert data's bits depend on the CPU that rolled the expert out (its float rounding steers the walker's
    trajectories apart), so a run published from another CPU never has this machine's fingerprint. Such a run
    still matches when everything else is equal and its data had the same recipe (environment, size, data seed):
    the same expert, other bits."""
    def recipe_of(comparable: dict[str, Any]) -> dict[str, Any]:  # all but the expert data's bits
        return {**comparable, "expert": {k: v for k, v in comparable["expert"].items() if k != "fingerprint"}}

    want, steps = stages.run_record(stage)
    target = _comparable(want)
    recipe = recipe_of(target)
    here = provenance()["machine"]["cpu"]
    relaxed = None
    for path in sorted(results_dir.glob("*.jsonl")):
        for record in read_records(path):
            shipped = record.get("shipped") or {}
            files = PUBLISHED_FILES[stage]
            if (not record.get("complete") or (record.get("steps") or 0) < steps
                    or (record.get("run") or {}).get("total_steps") != steps
                    or any(required and key not in shipped for key, _, required in files)
                    or not all((results_dir / shipped[key]).is_file() for key, _, _ in files if key in shipped)):
                continue
            try:
                theirs = _comparable(_record_config(record))
                if theirs == target:
                    return record, path, False
                if (relaxed is None and (record.get("machine") or {}).get("cpu") != here
                        and _data_seed(record) == stages.config.data_seed and recipe_of(theirs) == recipe):
                    relaxed = (record, path, True)
            except (KeyError, TypeError, AttributeError):  # a record of another kind (a reward-transfer run)
                continue
    return relaxed


def _write_metrics(path: Path, curve: dict[str, list]) -> None:
    """A metrics.csv of a record's learning curve: one row per evaluation (what ``records.curve`` kept)."""
    names = ["step", *[k for k in curve if k != "step"]]
    lines = [",".join(names)]
    for i in range(len(curve.get("step", []))):
        lines.append(",".join("" if curve[k][i] is None else repr(curve[k][i]) for k in names))
    atomic_write_bytes(path, ("\n".join(lines) + "\n").encode())


def _copy_published(record: dict[str, Any], records_path: Path, out: Path, stage: str, recipe_only: bool) -> None:
    """Make training stage ``stage``'s run folder of a published record: its shipped files, and config.json,
    result.json and metrics.csv rebuilt from the record (with the provenance of the machine and commit that
    trained it); then the stage's marker, which names the record (and, with ``recipe_only``, says that its expert
    data had this stage's recipe but another CPU's bits)."""
    results_dir, shipped = records_path.parent, record["shipped"]
    tmp = out / f".{stage}.copying"
    if tmp.is_dir():
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True)
    for key, name, _ in PUBLISHED_FILES[stage]:
        if key in shipped:
            _link_or_copy(str(results_dir / shipped[key]), str(tmp / name))
    trained = {"commit": record.get("train_commit"), "versions": record.get("versions"),
               "machine": record.get("machine"), "time_utc": record.get("time_utc")}
    published = {"records": str(records_path), "run_id": record["run_id"]}
    config = _record_config(record)
    atomic_write_json(tmp / "config.json", {**config, "provenance": trained, "published_from": published})
    final = record.get("final_eval")
    if final is not None and record.get("final_hardcore_eval") is not None:
        final = {**final, "hardcore": record["final_hardcore_eval"]}  # as the training loop writes it
    atomic_write_json(tmp / "result.json", {
        "algo": config["algo"], "steps": record["steps"], "wall_time_s": record["wall_time_s"],
        "final_eval": final, "best_eval_mean": record.get("best_eval_mean"), "provenance": trained})
    _write_metrics(tmp / "metrics.csv", record.get("curve") or {"step": []})
    dst = out / stage
    if dst.is_dir():  # an unfinished try of the stage's own
        shutil.rmtree(dst)
    os.replace(tmp, dst)
    outputs = {f"{stage}/{p.name}": _sha256(p) for p in sorted(dst.iterdir())}
    atomic_write_json(marker_path(out, stage), {
        "stage": stage, "outputs": outputs, "wall_time_s": 0.0,
        "summary": {"steps": record["steps"], "wall_time_s": record["wall_time_s"],
                    "data_size": record["expert"]["size"]},
        "provenance": provenance(), "copied_from": str(records_path), "published_run_id": record["run_id"],
        **({"expert_data": _other_bits(record)} if recipe_only else {})})


def _other_bits(record: dict[str, Any]) -> str:
    cpu = (record.get("machine") or {}).get("cpu") or "another CPU"
    return (f"the same recipe (n, data seed), collected on {cpu}: its fingerprint "
            f"{record['expert']['fingerprint'][:12]} is not this machine's")


def _finished_run(run_dir: Path, steps: int) -> bool:
    """Whether ``run_dir`` holds a training run of ``steps`` steps that reached the end (result.json)."""
    try:
        result = json.loads((run_dir / "result.json").read_text())
        config = json.loads((run_dir / "config.json").read_text())
    except (OSError, ValueError):
        return False
    return config.get("run", {}).get("total_steps") == steps and result.get("steps", 0) >= steps


# ------------------------------------------------------------------------------------------------
# Stages
# ------------------------------------------------------------------------------------------------


class _Stages:
    """The stage functions of one pipeline folder; each returns the summary its marker records."""

    def __init__(self, config: PipelineConfig, out: Path, progress: bool,
                 callback: Callable[[str, int, dict[str, Any]], None] | None, figure: FigureWriter | None):
        self.config, self.out, self.progress, self.callback, self.figure = config, out, progress, callback, figure

    def _dataset(self, name: str) -> TransitionDataset:
        return load_dataset(self.out / name, env_id=self.config.env_id)

    def expert(self) -> dict[str, Any]:
        c = self.config
        ds = collect_expert_dataset(c.env_id, c.expert_size, seed=c.data_seed, progress=self.progress)
        ds.save(self.out / "expert.npz")
        return _data_summary(ds)

    def trainer(self, stage: str) -> tuple[AdversarialTrainer, int]:
        """The trainer of training stage ``stage`` (on its data) and its steps."""
        c = self.config
        if stage == "dac":
            return make_trainer("dac", self._dataset("expert.npz"), c.dac_config()), c.dac_steps
        data = "augmented.npz" if stage == "dac-airl" else "expert.npz"
        return make_trainer("airl", self._dataset(data), c.airl_config()), c.airl_steps

    def run_record(self, stage: str) -> tuple[dict[str, Any], int]:
        """The config.json record training stage ``stage`` writes (without provenance), and its steps."""
        trainer, steps = self.trainer(stage)
        return {"algo": trainer.algo, "run": asdict(self.config.run_config(steps)),
                "learner": asdict(trainer.learner_config()), **trainer.config_record()}, steps

    def _train(self, stage: str) -> dict[str, Any]:
        trainer, steps = self.trainer(stage)
        run_dir = self.out / stage
        if not _finished_run(run_dir, steps):
            callback = None if self.callback is None else (lambda step, row: self.callback(stage, step, row))
            trainer.train(self.config.run_config(steps), run_dir=run_dir, resume=True, progress=self.progress,
                          callback=callback)
        result = json.loads((run_dir / "result.json").read_text())
        return {"steps": result["steps"], "wall_time_s": result["wall_time_s"],
                "data_size": len(trainer.expert)}

    def dac(self) -> dict[str, Any]:
        return self._train("dac")

    def augment(self) -> dict[str, Any]:
        c = self.config
        filtered = c.filter_oversample > 1
        policy = load_policy(self.out / "dac" / "policy.pt")
        ds = augment(self._dataset("expert.npz"), policy, c.augmented_size, seed=c.seed,
                     deterministic=c.deterministic_rollouts,
                     score=load_dac_score(self._dac_discriminator()) if filtered else None,
                     oversample=c.filter_oversample, progress=self.progress)
        ds.save(self.out / "augmented.npz")
        return {**_data_summary(ds), "augmentation": ds.meta["augmentation"]}

    def _dac_discriminator(self) -> Path:
        """Where DAC's final discriminator is: its run folder's checkpoint, or the disc.pt of a stage copied
        from a published run (``PUBLISHED_FILES``)."""
        dac = self.out / "dac"
        if (dac / "checkpoint.pt").is_file() or not (dac / "disc.pt").is_file():
            return dac
        return dac / "disc.pt"

    def dac_airl(self) -> dict[str, Any]:
        return self._train("dac-airl")

    def airl_only(self) -> dict[str, Any]:
        return self._train("airl-only")

    def evaluate(self) -> dict[str, Any]:
        c = self.config
        hardcore = env_info(c.env_id).has_hardcore
        sizes = {"-": None, "expert.npz": c.expert_size, "augmented.npz": c.augmented_size}
        arms = []
        for name, folder, data in ARMS:
            policy = load_expert(c.env_id) if folder is None else load_policy(self.out / folder / "policy.pt")
            normal = evaluate(policy, c.env_id, episodes=c.eval_episodes, seed=EVAL_SEED_BASE)
            hard = evaluate(policy, c.env_id, hardcore=True, seeds=HARDCORE_SEEDS) if hardcore else None
            where = "shipped expert" if folder is None else f"{folder}/policy.pt"
            arms.append({"name": name, "policy": where, "data": data, "data_size": sizes[data],
                         "normal": normal.to_dict(), "hardcore": None if hard is None else hard.to_dict()})
        atomic_write_json(self.out / "evaluation.json", {"env_id": c.env_id, "arms": arms,
                                                         "provenance": provenance()})
        return {a["name"]: {"normal": a["normal"]["mean"], "hardcore": (a["hardcore"] or {}).get("mean")}
                for a in arms}

    def report(self) -> dict[str, Any]:
        c = self.config
        arms = json.loads((self.out / "evaluation.json").read_text())["arms"]
        rows = table_rows(arms, self._curves() if c.eval_every > 0 else None)
        table = format_comparison(rows, c)
        paper = (PAPER_TABLE2.get((c.expert_size, c.augmented_size)) if c.env_id == "BipedalWalker-v3"
                 else None)
        markers = {s: json.loads(marker_path(self.out, s).read_text()) for s in STAGES[:-1]}
        augmented = markers["augment"]["summary"]
        results = {
            "format": "dacairl-pipeline-results", "config": c.to_dict(), "rows": rows, "table": table,
            "expert_data": markers["expert"]["summary"], "augmented_data": {
                k: v for k, v in augmented.items() if k != "augmentation"},
            "augmentation": augmented["augmentation"],
            "stage_wall_time_s": {s: m["wall_time_s"] for s, m in markers.items()},
            # a copied stage's wall time is its source's: the time it took where it ran
            "copied_stages": {s: m.get("published_run_id") or Path(m["copied_from"]).name
                              for s, m in markers.items() if "copied_from" in m},
            "paper_reference": None if paper is None else {
                "source": "Table 2", "metric": "average hardcore return after 600k steps",
                "dac_airl": paper[0], "airl_only": paper[1]},
            "provenance": provenance(),
        }
        atomic_write_bytes(self.out / "comparison.txt", (table + "\n").encode())
        if self.figure is not None:
            self.figure(arms, self.out, c, self.out / "comparison.png")
        atomic_write_json(self.out / "results.json", results)
        return {"rows": len(rows)}

    def _curves(self) -> dict[str, dict[str, list[float]]]:
        """The training-time evaluations (metrics.csv columns) of each trained arm."""
        return {name: read_metrics(self.out / folder / "metrics.csv") for name, folder, _ in ARMS if folder}


def _data_summary(ds) -> dict[str, Any]:
    s = ds.summary()
    keys = ("size", "episodes", "complete_episodes", "return_mean", "length_mean", "sources")
    return {k: s[k] for k in keys}


def table_rows(arms: list[dict[str, Any]],
               curves: dict[str, dict[str, list[float]]] | None = None) -> list[dict[str, Any]]:
    """One row per compared policy: name, training data, normal and hardcore mean and std (None: no hardcore).

    With ``curves`` (arm name -> metrics.csv columns), ``reached_step`` is the first env step at which the
    arm's training-time evaluation reached ``REACHED_SHARE`` of the expert's normal-terrain return
    (None: never; absent without curves). The first arm is the expert.
    """
    target = REACHED_SHARE * arms[0]["normal"]["mean"]
    rows = []
    for a in arms:
        hard = a.get("hardcore")
        row = {"method": a["name"], "data": a["data"], "data_size": a["data_size"],
               "normal_mean": a["normal"]["mean"], "normal_std": a["normal"]["std"],
               "normal_episodes": len(a["normal"]["returns"]),
               "hardcore_mean": None if hard is None else hard["mean"],
               "hardcore_std": None if hard is None else hard["std"]}
        if curves is not None and a["name"] in curves:
            cols = curves[a["name"]]
            curve = zip(cols.get("step", []), cols.get("eval/return_mean", []))
            reached = [s for s, r in curve if r >= target]
            row["reached_step"] = int(reached[0]) if reached else None
        rows.append(row)
    return rows


def format_table(rows: list[dict], columns: list[tuple[str, str, str]]) -> str:
    """A plain-text table: ``columns`` = (key, header, format spec)."""
    cells = [[h for _, h, _ in columns]] + [[format(r[k], f) for k, _, f in columns] for r in rows]
    widths = [max(len(c[i]) for c in cells) for i in range(len(columns))]
    lines = ["  ".join(c.rjust(w) if i else c.ljust(w) for i, (c, w) in enumerate(zip(row, widths)))
             for row in cells]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def format_comparison(rows: list[dict[str, Any]], config: PipelineConfig) -> str:
    """The comparison table: method, training data, normal and hardcore return as mean +- std, and
    (with learning curves) the step at which each run's evaluation first reached ``REACHED_SHARE`` of
    the expert's return."""

    def pm(mean: float | None, std: float | None) -> str:
        return "n/a" if mean is None else f"{mean:.1f} +- {std:.1f}"

    def data(r: dict[str, Any]) -> str:
        return "(shipped)" if r["data_size"] is None else f"{r['data']} ({r['data_size']:,})"

    def reached(r: dict[str, Any]) -> str:
        if "reached_step" not in r:
            return "-"
        return "never" if r["reached_step"] is None else f"{r['reached_step']:,}"

    cells = [{"method": r["method"], "data": data(r), "normal": pm(r["normal_mean"], r["normal_std"]),
              "hardcore": pm(r["hardcore_mean"], r["hardcore_std"]), "reached": reached(r)} for r in rows]
    hardcore = any(r["hardcore_mean"] is not None for r in rows)
    columns = [("method", "method", ""), ("data", "trained on", ""),
               ("normal", f"normal terrain ({config.eval_episodes} ep.)" if hardcore
                else f"return ({config.eval_episodes} episodes)", "")]
    if hardcore:
        columns.append(("hardcore", "hardcore (seeds " + ",".join(map(str, HARDCORE_SEEDS)) + ")", ""))
    if any("reached_step" in r for r in rows):
        columns.append(("reached", f"step at {REACHED_SHARE:.0%} of expert", ""))
    return format_table(cells, columns)


def describe_stage(stage: str, c: PipelineConfig, outputs: bool = True) -> str:
    """What ``stage`` does with the settings ``c`` (and, with ``outputs``, where it writes): the progress
    line of ``run_pipeline`` and the widget panel's status line."""
    text, written = {
        "expert": (f"collect n = {c.expert_size:,} transitions of the shipped expert", "expert.npz"),
        "dac": (f"DAC ({c.dac_learner}) on the {c.expert_size:,} expert transitions, {c.dac_steps:,} steps", "dac/"),
        "augment": (f"add {c.augmented_size - c.expert_size:,} transitions of the DAC policy: m = "
                    f"{c.augmented_size:,}" + (f", filtered by D from {c.filter_oversample}x as many"
                                               if c.filter_oversample > 1 else ""), "augmented.npz"),
        "dac-airl": (f"AIRL ({c.airl_learner}) on the {c.augmented_size:,} augmented transitions, "
                     f"{c.airl_steps:,} steps", "dac-airl/"),
        "airl-only": (f"AIRL ({c.airl_learner}) on the {c.expert_size:,} expert transitions alone, "
                      f"{c.airl_steps:,} steps", "airl-only/"),
        "evaluate": (f"evaluate expert, DAC, DAC-AIRL and AIRL-only ({c.eval_episodes} normal episode"
                     f"{'s' if c.eval_episodes > 1 else ''} each"
                     + (", hardcore seeds " + ",".join(map(str, HARDCORE_SEEDS))
                        if env_info(c.env_id).has_hardcore else "") + ")", "evaluation.json"),
        "report": ("the comparison table and figure", "comparison.txt, comparison.png, results.json"),
    }[stage]
    return f"{text} -> {written}" if outputs else text


def run_pipeline(config: PipelineConfig, out_dir: str | os.PathLike, *, until: str | None = None,
                 progress: bool = True, file: TextIO | None = None,
                 callback: Callable[[str, int, dict[str, Any]], None] | None = None,
                 reuse_from: Iterable[str | os.PathLike] = (), figure: FigureWriter | None = None) -> PipelineResult:
    """Run (or resume) the DAC-AIRL workflow of ``config`` in ``out_dir``; see the module docstring.

    | argument   | meaning |
    |---|---|
    | config     | ``PipelineConfig`` |
    | out_dir    | the output folder (new, empty, or one made by the same settings) |
    | until      | stop after this stage (one of ``STAGES``); a later call continues |
    | progress   | print one line per stage (to ``file``, default stdout) and show tqdm bars |
    | callback   | ``callback(stage, step, metrics)`` after each metrics row of a training stage |
    | reuse_from | pipeline or training run folders, or results folders (``assets/results``); a stage one of them holds with the same inputs (``same_stage_inputs``, ``same_run``; a published record, ``_published_source``) is copied from there, not run |
    | figure     | draws comparison.png in stage report (``dacairl.ui.plots.save_comparison_figure``); None: no figure |
    """
    if until is not None and until not in STAGES:
        raise ValueError(f"unknown stage {until!r}; stages: {', '.join(STAGES)}")
    out = Path(out_dir)
    _open_folder(config, out)
    done = done_stages(out)
    stream = file if file is not None else sys.stdout
    stages = _Stages(config, out, progress, callback, figure)
    last = STAGES.index(until) if until is not None else len(STAGES) - 1
    sources = [Path(p) for p in reuse_from]
    ran: list[str] = []
    copied: dict[str, str] = {}
    for k, stage in enumerate(STAGES[: last + 1]):
        head = f"[{k + 1}/{len(STAGES)}] {stage}:"
        if stage in done:
            if progress:
                print(f"{head} done earlier", file=stream, flush=True)
            continue
        source = _reusable_source(config, out, stage, sources, stages) if sources else None
        published = None
        if source is None and stage in TRAINING_STAGES:
            published = next((found for folder in sources if is_results_folder(folder)
                              and (found := _published_source(folder, stage, stages)) is not None), None)
        if published is not None:
            record, records_path, recipe_only = published
            _copy_published(record, records_path, out, stage, recipe_only)
            done.append(stage)
            copied[stage] = f"{records_path}#{record['run_id']}"
            if progress:
                same = f"expert data of {_other_bits(record)}" if recipe_only else "the same inputs"
                print(f"{head} copied from the published run {record['run_id']} ({records_path}; {same})",
                      file=stream, flush=True)
            continue
        if source is not None:
            if (source / "pipeline.json").is_file():
                _copy_stage(source, out, stage)
            else:
                _copy_run(source, out, stage)
            done.append(stage)
            copied[stage] = str(source)
            if progress:
                print(f"{head} copied from {source} (the same inputs)", file=stream, flush=True)
            continue
        if progress:
            print(f"{head} {describe_stage(stage, config)}", file=stream, flush=True)
        t0 = time.perf_counter()
        summary = getattr(stages, stage.replace("-", "_"))()
        _write_marker(out, stage, time.perf_counter() - t0, summary)
        done.append(stage)
        ran.append(stage)
    results = json.loads((out / "results.json").read_text()) if "report" in done else None
    return PipelineResult(str(out), done, ran, results, copied)


__all__ = [
    "AUGMENTATION_SETTINGS",
    "SHAREABLE_STAGES",
    "STAGES",
    "FigureWriter",
    "PipelineConfig",
    "PipelineError",
    "PipelineResult",
    "describe_stage",
    "done_stages",
    "format_comparison",
    "format_table",
    "is_results_folder",
    "marker_path",
    "run_pipeline",
    "same_run",
    "same_stage_inputs",
    "table_rows",
]
