"""The paper's experiments as named, sized presets, and the sweep runner that runs them.

An **experiment** (``EXPERIMENTS``) is one figure or table of the paper: which environments, which
algorithms, how much expert data, and what to measure. Each comes in three **sizes**:

| size    | for                          | budget |
|---|---|---|
| quick   | CI, nbval, a first look      | seconds per run: 1 seed, ~2k env steps, 1-2k expert transitions, 32x32 networks |
| lab     | a course lab on 2 cores      | minutes per run: 1 seed (alpha-sweep: 2), 20k-50k env steps, the paper's expert set size |
| paper   | reproducing the paper        | the paper's budgets: 600k env steps (BipedalWalker), 4 seeds; hours per run |

A run of an augmentation experiment is a whole DAC-AIRL pipeline (three training runs, the augmentation
and the evaluation): quick, under a minute, with (n, m) scaled down to at most 2k -> 10k at the paper's
ratios m / n; lab, the paper's (n, m) with 100k DAC steps and the paper's 600k steps per AIRL run
(about an hour per pipeline on a core; 200k -> 1M rolls out 800k transitions); paper, the paper's
(n, m) with 600k steps per training run. A pipeline copies what another one of the sweep (or, with
``reuse_from``, a run of another sweep) already trained with the same inputs: 30k -> 150k takes
30k -> 300k's DAC and AIRL-only runs, and the paper-size 30k pipelines take domain-shift's DAC runs.

``Experiment.grid(size)`` expands an experiment into its runs, one frozen spec each, with a stable
``run_id`` (readable fields + a hash of every setting, so a changed preset never reuses an old run's
results). A spec is a ``RunSpec`` (one training run) or, for the augmentation experiments, a
``PipelineSpec`` (one DAC-AIRL workflow of ``dacairl.lab.pipeline``: DAC, DAC-AIRL and AIRL-only).

| name                  | paper            | runs (quick / lab / paper) |
|---|---|---|
| sanity                | Fig. 2           | InvertedPendulum-v5, Hopper-v5 x DAC, AIRL x seeds |
| sample-efficiency     | Fig. 6           | BipedalWalker-v3 x DAC, AIRL x seeds, learning curves on normal terrain |
| domain-shift          | Table 1, Fig. 7  | as sample-efficiency, every evaluation also on the 4 hardcore seeds |
| augmentation-normal   | Fig. 8           | BipedalWalker-v3 pipelines 5k->25k, 30k->300k, 200k->1M x seeds; normal-terrain returns |
| augmentation-hardcore | Table 2, Fig. 9  | BipedalWalker-v3 pipelines 5k->100k, 30k->150k, 30k->300k x seeds; hardcore returns |
| alpha-sweep           | Fig. 10          | BipedalWalker-v3 x DAC-regulated AIRL, alpha 0 to 1 by 0.25 x seeds, as domain-shift |

An experiment compares ``algos`` and, within each, ``variants``: sets of algorithm settings (overrides)
that make one arm each, such as the alpha values of the alpha sweep. An augmentation experiment runs
one pipeline per (n, m) pair of its ``PipelineBudget`` and seed; each pipeline compares three arms.

The sweep (``sweep(name, size, out_dir)``)::

    out_dir/
      data/<env>-<size>-seed<s>.npz   expert datasets, collected once from assets/experts/ and reused
      runs/<run_id>/                  one run folder each (config.json, metrics.csv, checkpoint.pt, ...);
                                      a pipeline run's is a pipeline folder (pipeline.json, dac/, dac-airl/, ...)
      records.jsonl                   one JSON line per finished run, append-only, keyed by run_id; a
                                      pipeline run has one per arm: <run_id>/dac, <run_id>/dac-airl,
                                      <run_id>/airl-only

1. Check the grid (a shipped expert for every environment in it) before anything runs.
2. Collect each expert dataset the grid's training runs need, once (in this process); a pipeline
   collects its own in its expert stage.
3. Run every spec whose records are not all in ``records.jsonl`` on a local process pool
   (``concurrent.futures.ProcessPoolExecutor``, ``spawn`` context, one torch thread per worker).
   A run always trains with ``resume=True``, so an interrupted run continues from its checkpoint;
   a pipeline resumes at its first unfinished stage (its own markers).
4. As each run finishes, the parent process (only it) appends its records to ``records.jsonl``,
   flushed and fsynced. A crash can at worst leave a truncated last line, which ``read_records``
   ignores; rerunning the same sweep skips what is recorded and resumes what is not.

Beyond one machine: ``run_one(spec, out_dir)`` is the whole unit of work (it collects the expert
dataset itself when it is missing, trains, and returns the run's records), and ``backend='ray'``
(``sweep --backend ray [--ray-address ADDR]``) runs each as a Ray task of one CPU instead of a pool
worker, on a local Ray or a cluster whose nodes share ``out_dir``; the driver still appends every
record and holds the lock, so resuming and skipping work as with the pool. Ray is optional: only that
backend imports it.

Example::

    from dacairl.lab.experiments import EXPERIMENTS, read_records, sweep

    print(EXPERIMENTS["domain-shift"].paper_reference["average"])   # {'dac': -77.2, 'airl': -56.6}
    records = sweep("sanity", "quick", "runs/sweeps", only_env="InvertedPendulum-v5")
    for r in records:
        print(r["algo"], r["final_eval"]["mean"], r["curve"]["eval/return_mean"])
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import sys
import time
import traceback
import warnings
from dataclasses import asdict, dataclass, field, fields, is_dataclass, replace
from functools import partial
from itertools import product
from pathlib import Path
from typing import Any, Callable, Iterable, TextIO

from dacairl.envs import ABSORBING_ACTION_BEFORE, HARDCORE_SEEDS, OFF_POLICY_LEARNERS, env_info
from dacairl.lab.pipeline import ARMS, PAPER_TABLE2, STAGES, PipelineConfig

#: The three sizes of every experiment, smallest first.
SIZES: tuple[str, ...] = ("quick", "lab", "paper")
#: Learners each imitation algorithm accepts (the first is the default, as in ``python -m dacairl train``).
ALGO_LEARNERS: dict[str, tuple[str, ...]] = {"dac": ("td3", "sac"), "airl": ("ppo", "sac"), "mixed": ("sac",)}
#: The algorithm of a pipeline run (``PipelineSpec``): the DAC-AIRL workflow of ``dacairl.lab.pipeline``.
PIPELINE_ALGO = "dac-airl"
#: The ``algo`` of each compared arm's record of a pipeline run, in the pipeline's order; each is also
#: the arm's run folder inside the pipeline folder (``dacairl.lab.pipeline.ARMS``).
PIPELINE_ARMS: tuple[str, ...] = tuple(folder for _, folder, _ in ARMS if folder is not None)
#: How records and tables name each algorithm.
ALGO_NAMES: dict[str, str] = {"dac": "DAC", "airl": "AIRL", "mixed": "mixed", "dac-airl": "DAC-AIRL",
                              "airl-only": "AIRL-only"}
#: Version of the record format written to ``records.jsonl``.
RECORD_VERSION = 1
RECORDS_FILE = "records.jsonl"
#: Where a sweep's runs execute: a local process pool, or Ray tasks (``run_sweep(backend=...)``).
BACKENDS: tuple[str, ...] = ("local", "ray")
#: Columns of a run's metrics.csv that make up a record's learning curve (rows with an evaluation).
#: ``charts/episodic_return`` is the training episodes' return (the exploring policy) beside the
#: deterministic evaluation: for PPO the two can differ by hundreds.
CURVE_COLUMNS: tuple[str, ...] = ("eval/return_mean", "eval/return_std", "eval/hardcore_return_mean",
                                  "charts/episodic_return", "time/wall_s")

Override = tuple[str, Any]
#: Settings pinned in the overrides of every grid run they matter to (off-policy learners), with the
#: value the grids use now. A run id hashes the overrides, not the config defaults, so a run recorded
#: before the pin, whose overrides lack it, keeps its id, and ``RunSpec`` rebuilds it with the setting it
#: ran with (``ABSORBING_ACTION_BEFORE``); every grid run since hashes the pinned value into its id.
PINNED: tuple[Override, ...] = (("absorbing_action", "zero"),)


# ------------------------------------------------------------------------------------------------
# Run specifications
# ------------------------------------------------------------------------------------------------


def _freeze(value: Any) -> Any:
    """Lists (e.g. from JSON) as tuples, so a spec stays hashable and compares equal after a round trip."""
    if isinstance(value, (list, tuple)):
        return tuple(_freeze(v) for v in value)
    return value


def _k(n: int) -> str:
    """30000 -> '30k', 600000 -> '600k', 1500 -> '1500': the paper's way of writing sizes."""
    return f"{n // 1000}k" if n % 1000 == 0 else str(n)


def augmentation_label(expert_size: int, augmented_size: int) -> str:
    """(30000, 300000) -> '30k->300k': how the paper names an augmentation scale n -> m."""
    return f"{_k(expert_size)}->{_k(augmented_size)}"


@dataclass(frozen=True)
class RunSpec:
    """One training run of an experiment grid: algorithm, environment, budgets, seed, settings.

    Everything that changes what a run computes is a field, so ``run_id`` (readable fields and a
    hash of all of them) names the run: the same id is the same run, a changed preset a new id.
    """

    experiment: str
    """Name of the experiment in ``EXPERIMENTS`` this run belongs to."""
    size: str
    """Size of the grid it came from: 'quick', 'lab' or 'paper'."""
    algo: str
    """Imitation algorithm: 'dac', 'airl' or 'mixed' (DAC-regulated AIRL, ``dacairl.algorithms.mixed``)."""
    learner: str
    """Policy optimiser: 'td3' or 'sac' for DAC, 'ppo' or 'sac' for AIRL, 'sac' for mixed."""
    env_id: str
    """Environment (trained on normal terrain)."""
    expert_size: int
    """Expert transitions (the paper's "number of steps" of expert data), rolled out by the shipped expert."""
    steps: int
    """Environment steps to train for (PPO trains in whole rollouts and may run a little past it)."""
    seed: int
    """Seed of the run (networks, exploration, training episodes)."""
    eval_every: int
    """Evaluate the deterministic policy every this many env steps (0: only at the end)."""
    eval_episodes: int
    """Normal-terrain episodes per evaluation (evaluation seeds 10_000_000 + i)."""
    eval_hardcore: bool = False
    """Also evaluate every time on the paper's hardcore seeds 42, 1126, 1140, 37 (BipedalWalker only)."""
    hidden: tuple[int, ...] | None = None
    """Hidden layers of the learner's actor and critic (None: the learner's default, as ``train``)."""
    learning_starts: int | None = None
    """Off-policy warm-up steps (None: ``train``'s default of 1,000); must be None for PPO."""
    overrides: tuple[Override, ...] = ()
    """Further settings of the algorithm config as (dotted key, value) pairs, e.g.
    ``("disc.hidden", (32, 32))``, ``("ppo.n_steps", 512)`` or mixed's ``("alpha", 0.25)``; kept sorted
    by key."""
    data_seed: int = 0
    """Seed of the expert data collection (``data.collect_expert_dataset(..., seed=data_seed)``)."""

    def __post_init__(self) -> None:
        set_ = object.__setattr__  # normalise the frozen fields (JSON lists -> tuples, sorted overrides)
        set_(self, "hidden", None if self.hidden is None else tuple(int(h) for h in self.hidden))
        set_(self, "overrides", tuple(sorted((str(k), _freeze(v)) for k, v in self.overrides)))
        if self.size not in SIZES:
            raise ValueError(f"unknown size {self.size!r}; valid: {', '.join(SIZES)}")
        if self.algo not in ALGO_LEARNERS:
            raise ValueError(f"unknown algorithm {self.algo!r}; valid: {', '.join(ALGO_LEARNERS)}")
        if self.learner not in ALGO_LEARNERS[self.algo]:
            raise ValueError(f"{self.algo} learner must be one of {ALGO_LEARNERS[self.algo]}, got {self.learner!r}")
        info = env_info(self.env_id)
        for name in ("expert_size", "steps"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        for name in ("seed", "eval_every", "eval_episodes", "data_seed"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        if self.eval_hardcore and not info.has_hardcore:
            raise ValueError(f"eval_hardcore: {self.env_id} has no hardcore terrain (only BipedalWalker-v3 does)")
        if self.learning_starts is not None and self.learner == "ppo":
            raise ValueError("learning_starts is for off-policy learners (sac, td3); PPO has no warm-up")
        for key, _ in self.overrides:
            head = key.split(".")[0]
            if head in ("td3", "sac", "ppo") and head != self.learner:
                raise ValueError(f"override {key!r} is for the {head} learner, but this run uses {self.learner}")
        self.algorithm_config()  # every override must name a real setting

    # ---- identity ---------------------------------------------------------------------------------

    def to_dict(self) -> dict[str, Any]:
        """The fields as plain JSON values (tuples as lists); ``RunSpec.from_dict`` reads it back."""
        return json.loads(json.dumps(asdict(self)))

    @property
    def record_ids(self) -> tuple[str, ...]:
        """The ``run_id`` of each record this run yields: its own."""
        return (self.run_id,)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> RunSpec:
        """A spec from ``to_dict()`` (e.g. a record's ``spec``); unknown keys are refused."""
        names = {f.name for f in fields(cls)}
        unknown = set(d) - names
        if unknown:
            raise ValueError(f"not RunSpec fields: {', '.join(sorted(unknown))}")
        return cls(**{k: _freeze(v) if k == "overrides" else v for k, v in d.items()})

    @property
    def digest(self) -> str:
        """SHA-1 of every field (sorted JSON): the part of ``run_id`` that changes with any setting."""
        text = json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha1(text.encode()).hexdigest()

    @property
    def run_id(self) -> str:
        """A stable, file-name-safe id, e.g. ``sanity_quick_dac-td3_InvertedPendulum-v5_x1k_t2k_s0_1a2b3c4d``;
        a mixed run also shows its alpha: ``alpha-sweep_quick_mixed-sac_BipedalWalker-v3_a0.25_x2k_...``."""
        alpha = f"_a{self.algorithm_config().alpha:g}" if self.algo == "mixed" else ""
        return (f"{self.experiment}_{self.size}_{self.algo}-{self.learner}_{self.env_id}{alpha}"
                f"_x{_k(self.expert_size)}_t{_k(self.steps)}_s{self.seed}_{self.digest[:8]}")

    # ---- what it builds -----------------------------------------------------------------------------

    def run_config(self):
        """The ``RunConfig`` of this run (normal terrain, one torch thread)."""
        from dacairl.learners import RunConfig

        return RunConfig(env_id=self.env_id, total_steps=self.steps, seed=self.seed, eval_every=self.eval_every,
                         eval_episodes=self.eval_episodes, eval_hardcore=self.eval_hardcore, threads=1)

    def algorithm_config(self):
        """``DACConfig`` / ``AIRLConfig`` / ``MixedConfig``, built as ``python -m dacairl train`` builds it,
        plus ``overrides``."""
        from dacairl.ui.cli import train_algorithm_config, train_learner_config

        learner_cfg = train_learner_config(self.learner, hidden=self.hidden, learning_starts=self.learning_starts)
        config = train_algorithm_config(self.algo, self.learner, learner_cfg)
        for key, value in self.overrides:
            config = _set_path(config, key.split("."), value, key)
        if self.learner in OFF_POLICY_LEARNERS and "absorbing_action" not in dict(self.overrides):
            config = replace(config, absorbing_action=ABSORBING_ACTION_BEFORE)  # a spec from before ``PINNED``
        return config

    def trainer(self, expert):
        """A ``DAC``, ``AIRL`` or ``Mixed`` trainer on ``expert`` (a ``TransitionDataset`` or its file)."""
        if self.algo == "dac":
            from dacairl.algorithms.dac import DAC

            return DAC(expert, self.algorithm_config())
        if self.algo == "mixed":
            from dacairl.algorithms.mixed import Mixed

            return Mixed(expert, self.algorithm_config())
        from dacairl.algorithms.airl import AIRL

        return AIRL(expert, self.algorithm_config())


def _set_path(config: Any, path: list[str], value: Any, key: str) -> Any:
    """``config`` with the nested dataclass field ``path`` set to ``value`` (a new object)."""
    if not is_dataclass(config) or path[0] not in {f.name for f in fields(config)}:
        raise ValueError(f"override {key!r}: {type(config).__name__} has no setting {path[0]!r}")
    if len(path) == 1:
        return replace(config, **{path[0]: value})
    return replace(config, **{path[0]: _set_path(getattr(config, path[0]), path[1:], value, key)})


@dataclass(frozen=True)
class PipelineSpec:
    """One DAC-AIRL workflow run of an experiment grid (``dacairl.lab.pipeline.run_pipeline``): n expert
    transitions -> DAC -> augmented to m -> AIRL, beside AIRL-only on the n, all evaluated on both terrains.

    The same contract as ``RunSpec``: ``run_id`` (readable fields and a hash of every setting),
    ``digest``, ``to_dict`` / ``from_dict``. Its folder is ``out_dir/runs/<run_id>/`` (a pipeline folder,
    resumable by its stage markers), and it yields one record per compared arm (``PIPELINE_ARMS``),
    whose run ids are ``record_ids``: ``<run_id>/dac``, ``<run_id>/dac-airl``, ``<run_id>/airl-only``.
    """

    experiment: str
    """Name of the experiment in ``EXPERIMENTS`` this run belongs to."""
    size: str
    """Size of the grid it came from: 'quick', 'lab' or 'paper'."""
    config: PipelineConfig
    """The pipeline's settings: (n, m), DAC and AIRL budgets, seeds, evaluation, networks."""

    def __post_init__(self) -> None:
        if self.size not in SIZES:
            raise ValueError(f"unknown size {self.size!r}; valid: {', '.join(SIZES)}")
        if not isinstance(self.config, PipelineConfig):
            raise TypeError(f"config must be a PipelineConfig, got {type(self.config).__name__}")

    algo = PIPELINE_ALGO
    """What runs: the DAC-AIRL workflow (what ``sweep --algo dac-airl`` selects)."""

    @property
    def learner(self) -> str:
        """AIRL's learner (the DAC-AIRL arm's policy optimiser)."""
        return self.config.airl_learner

    @property
    def env_id(self) -> str:
        return self.config.env_id

    @property
    def seed(self) -> int:
        return self.config.seed

    @property
    def expert_size(self) -> int:
        """n: expert transitions."""
        return self.config.expert_size

    @property
    def augmented_size(self) -> int:
        """m: transitions after augmentation."""
        return self.config.augmented_size

    # ---- identity ---------------------------------------------------------------------------------

    def to_dict(self) -> dict[str, Any]:
        """``{"experiment", "size", "pipeline": PipelineConfig.to_dict()}``; ``from_dict`` reads it back."""
        return {"experiment": self.experiment, "size": self.size, "pipeline": self.config.to_dict()}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> PipelineSpec:
        """A spec from ``to_dict()`` (e.g. a record's ``spec``); other keys are refused."""
        if set(d) != {"experiment", "size", "pipeline"}:
            raise ValueError(f"not PipelineSpec fields: {', '.join(sorted(d))} "
                             f"(expected experiment, size, pipeline)")
        return cls(d["experiment"], d["size"], PipelineConfig.from_dict(d["pipeline"]))

    @property
    def digest(self) -> str:
        """SHA-1 of every setting (sorted JSON): the part of ``run_id`` that changes with any setting."""
        text = json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha1(text.encode()).hexdigest()

    @property
    def run_id(self) -> str:
        """A stable, file-name-safe id, e.g.
        ``augmentation-hardcore_paper_dac-airl-ppo_BipedalWalker-v3_x5k_m100k_t600k_s0_1a2b3c4d``
        (x: n, m: m, t: the AIRL runs' steps)."""
        c = self.config
        return (f"{self.experiment}_{self.size}_{self.algo}-{self.learner}_{c.env_id}_x{_k(c.expert_size)}"
                f"_m{_k(c.augmented_size)}_t{_k(c.airl_steps)}_s{c.seed}_{self.digest[:8]}")

    @property
    def record_ids(self) -> tuple[str, ...]:
        """The ``run_id`` of each arm's record: ``<run_id>/<arm>`` for the arms of ``PIPELINE_ARMS``."""
        return tuple(f"{self.run_id}/{algo}" for algo in PIPELINE_ARMS)

    def arms(self) -> list[dict[str, Any]]:
        """The identity fields of each compared arm's record (its run folder is ``<pipeline folder>/<algo>``):
        run_id, pipeline_run_id, experiment, size, algo, learner, env_id, seed, expert_size (n),
        augmented_size (m), data and data_size (what the arm trained on), target_steps and spec."""
        c = self.config
        out = []
        for _, folder, data in ARMS:
            if folder is None:
                continue
            out.append({
                "run_id": f"{self.run_id}/{folder}", "pipeline_run_id": self.run_id,
                "experiment": self.experiment, "size": self.size, "algo": folder,
                "learner": c.dac_learner if folder == "dac" else c.airl_learner, "env_id": c.env_id,
                "seed": c.seed, "expert_size": c.expert_size, "augmented_size": c.augmented_size,
                "data": data, "data_size": c.augmented_size if data == "augmented.npz" else c.expert_size,
                "target_steps": c.dac_steps if folder == "dac" else c.airl_steps, "spec": self.to_dict()})
        return out


Spec = RunSpec | PipelineSpec


def spec_from_dict(d: dict[str, Any]) -> Spec:
    """``RunSpec.from_dict`` or ``PipelineSpec.from_dict``, whichever ``d`` (a record's ``spec``) is."""
    return PipelineSpec.from_dict(d) if "pipeline" in d else RunSpec.from_dict(d)


# ------------------------------------------------------------------------------------------------
# Experiments
# ------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Budget:
    """How big one size of an experiment is on one environment."""

    steps: int
    """Environment steps per run."""
    seeds: tuple[int, ...]
    """Run seeds (one run per seed and algorithm)."""
    expert_size: int
    """Expert transitions."""
    eval_every: int
    """Evaluate every this many env steps (0: only at the end)."""
    eval_episodes: int
    """Normal-terrain episodes per evaluation."""
    hidden: tuple[int, ...] | None = None
    """Learner networks (None: the learner's default: 256x256 for TD3/SAC, 64x64 for PPO)."""
    learning_starts: int | None = None
    """Off-policy warm-up (None: 1,000, ``train``'s default); ignored for PPO."""
    overrides: dict[str, tuple[Override, ...]] = field(default_factory=dict)
    """Extra settings per algorithm ('dac' / 'airl' / 'mixed'): ``RunSpec.overrides`` of its runs."""


@dataclass(frozen=True)
class PipelineBudget:
    """How big one size of an augmentation experiment is on one environment: one pipeline per (n, m) and seed."""

    augmentations: tuple[tuple[int, int], ...]
    """(n, m) pairs: n expert transitions augmented to m."""
    steps: int
    """Environment steps of each AIRL run (DAC-AIRL and AIRL-only get the same), and of DAC unless
    ``dac_steps`` says otherwise."""
    seeds: tuple[int, ...]
    """Run seeds (one pipeline per seed and pair)."""
    eval_every: int
    """Evaluate during training every this many env steps, for learning curves and progress records."""
    eval_episodes: int
    """Normal-terrain episodes per evaluation (and of the pipeline's final evaluation)."""
    settings: dict[str, Any] = field(default_factory=dict)
    """Further ``PipelineConfig`` settings (networks, batch sizes, PPO rollout, warm-up)."""
    dac_steps: int | None = None
    """Environment steps of DAC's training (None: ``steps``)."""


@dataclass(frozen=True)
class Experiment:
    """One experiment of the paper: environments x algorithms x seeds, in three sizes.

    ``grid(size)`` lists its runs. ``paper_reference`` holds the numbers the paper prints for it
    (None where it gives none, e.g. curves only), so notebooks and the README can show them beside
    this project's results; ``paper_claim`` is what the paper says the experiment shows.
    """

    name: str
    """Id used by ``sweep`` and ``python -m dacairl sweep``."""
    paper: str
    """Where it is in the paper (figure / table)."""
    description: str
    """What is trained and measured."""
    envs: tuple[str, ...]
    """Environments (training on normal terrain)."""
    algos: tuple[tuple[str, str], ...]
    """(algorithm, learner) pairs compared."""
    budgets: dict[str, dict[str, Budget | PipelineBudget]]
    """size -> environment -> ``Budget`` (training runs) or ``PipelineBudget`` (DAC-AIRL pipelines, with
    ``algos`` ``(("dac-airl", airl_learner),)``)."""
    metric: str
    """The figure of merit and how to read it off the records."""
    paper_claim: str
    """What the paper reports, in words."""
    eval_hardcore: bool = False
    """Every evaluation also on the hardcore seeds of Table 1."""
    paper_reference: dict[str, Any] | None = None
    """The paper's numbers for this experiment (None: the paper shows curves only)."""
    variants: tuple[tuple[Override, ...], ...] = ((),)
    """Arms within each algorithm: one run per variant, with the variant's overrides added to the
    budget's (e.g. ``(("alpha", 0.0),), (("alpha", 1.0),)``; for a pipeline, ``PipelineConfig``
    settings); ``((),)``: one arm per algorithm."""

    def grid(self, size: str) -> list[Spec]:
        """The runs of ``size`` ('quick', 'lab', 'paper'), seed-major: every arm's seed 0 first (for an
        augmentation experiment: every (n, m) pair's)."""
        if size not in SIZES:
            raise ValueError(f"unknown size {size!r} for experiment {self.name!r}; valid: {', '.join(SIZES)}")
        budgets = self.budgets[size]
        seeds = sorted({s for env in self.envs for s in budgets[env].seeds})
        specs = []
        for seed in seeds:
            for env_id in self.envs:
                b = budgets[env_id]
                if seed not in b.seeds:
                    continue
                if isinstance(b, PipelineBudget):
                    specs += self._pipelines(size, env_id, seed, b)
                    continue
                for (algo, learner), variant in product(self.algos, self.variants):
                    overrides = b.overrides.get(algo, ()) + variant
                    if learner in OFF_POLICY_LEARNERS:
                        overrides += tuple(p for p in PINNED if p[0] not in dict(overrides))
                    specs.append(RunSpec(
                        experiment=self.name, size=size, algo=algo, learner=learner, env_id=env_id,
                        expert_size=b.expert_size, steps=b.steps, seed=seed, eval_every=b.eval_every,
                        eval_episodes=b.eval_episodes, eval_hardcore=self.eval_hardcore, hidden=b.hidden,
                        learning_starts=None if learner == "ppo" else b.learning_starts,
                        overrides=overrides))
        return specs

    def _pipelines(self, size: str, env_id: str, seed: int, b: PipelineBudget) -> list[PipelineSpec]:
        specs = []
        for (algo, learner), (n, m), variant in product(self.algos, b.augmentations, self.variants):
            if algo != PIPELINE_ALGO:
                raise ValueError(f"experiment {self.name!r}: a PipelineBudget runs {PIPELINE_ALGO!r}, not {algo!r}")
            config = PipelineConfig(env_id=env_id, expert_size=n, augmented_size=m,
                                    dac_steps=b.dac_steps or b.steps, airl_steps=b.steps, seed=seed,
                                    eval_every=b.eval_every, eval_episodes=b.eval_episodes, airl_learner=learner,
                                    **{**b.settings, **dict(variant)})
            specs.append(PipelineSpec(experiment=self.name, size=size, config=config))
        return specs

    def run_counts(self) -> dict[str, int]:
        """Number of runs per size."""
        return {size: len(self.grid(size)) for size in SIZES}

    def summary(self) -> dict[str, Any]:
        """A JSON-ready description (what ``python -m dacairl experiments --json`` prints)."""
        return {
            "name": self.name, "paper": self.paper, "description": self.description, "envs": list(self.envs),
            "algos": [f"{a} ({learner})" for a, learner in self.algos],
            "variants": [dict(v) for v in self.variants], "eval_hardcore": self.eval_hardcore,
            "metric": self.metric, "paper_claim": self.paper_claim, "paper_reference": self.paper_reference,
            "runs": self.run_counts(),
            "budgets": {size: {env: _budget_summary(b) for env, b in self.budgets[size].items()}
                        for size in SIZES},
        }


def _budget_summary(b: Budget | PipelineBudget) -> dict[str, Any]:
    if isinstance(b, PipelineBudget):
        return {"steps": b.steps, "dac_steps": b.dac_steps or b.steps, "seeds": list(b.seeds),
                "augmentations": [augmentation_label(n, m) for n, m in b.augmentations]}
    return {"steps": b.steps, "seeds": list(b.seeds), "expert_size": b.expert_size}


# Quick: tiny networks and short PPO rollouts, so a run takes seconds on one core.
_QUICK_OVERRIDES = {
    "dac": (("disc.hidden", (32, 32)), ("disc_batch_size", 64), ("td3.batch_size", 64)),
    "airl": (("disc.reward_hidden", (32, 32)), ("disc.potential_hidden", (32, 32)), ("disc_batch_size", 64),
             ("ppo.n_steps", 512)),
    "mixed": (("dac_disc.hidden", (32, 32)), ("airl_disc.reward_hidden", (32, 32)),
              ("airl_disc.potential_hidden", (32, 32)), ("disc_batch_size", 64), ("sac.batch_size", 64)),
}
_PAPER_SEEDS = (0, 1, 2, 3)
_DAC_VS_AIRL = (("dac", "td3"), ("airl", "ppo"))
#: The alpha values of the alpha sweep (Fig. 10): AIRL (SAC) alone, three mixes, DAC (SAC) alone.
ALPHAS: tuple[float, ...] = (0.0, 0.25, 0.5, 0.75, 1.0)
_SMALL_AIRL_DISC: tuple[Override, ...] = (("disc.reward_hidden", (32, 32)), ("disc.potential_hidden", (32, 32)))
#: The AIRL (PPO) settings that airl-tuning compares (each against the default, domain-shift's AIRL rows).
AIRL_TUNING: tuple[tuple[Override, ...], ...] = (
    (("entropy_weight", 0.1),),
    (("entropy_from_learner", True), ("ppo.ent_coef", 0.002)),
    _SMALL_AIRL_DISC,
    (("entropy_weight", 0.1),) + _SMALL_AIRL_DISC,
)


def _quick(expert_size: int) -> Budget:
    return Budget(steps=2_000, seeds=(0,), expert_size=expert_size, eval_every=1_000, eval_episodes=1,
                  hidden=(32, 32), learning_starts=500, overrides=_QUICK_OVERRIDES)


def _bipedal_budgets(lab_seeds: tuple[int, ...] = (0,)) -> dict[str, dict[str, Budget]]:
    env = "BipedalWalker-v3"
    return {
        "quick": {env: _quick(2_000)},
        "lab": {env: Budget(steps=50_000, seeds=lab_seeds, expert_size=30_000, eval_every=5_000,
                            eval_episodes=5)},
        "paper": {env: Budget(steps=600_000, seeds=_PAPER_SEEDS, expert_size=30_000, eval_every=10_000,
                              eval_episodes=10, learning_starts=10_000)},
    }


#: Table 1 of the paper: return after 600k steps on each hardcore terrain seed, and the printed average.
TABLE1 = {
    "source": "Table 1",
    "metric": "hardcore return after 600k steps, per hardcore terrain seed, and their average",
    "seeds": list(HARDCORE_SEEDS),
    "per_seed": {"dac": {"42": -75.76, "1126": -75.31, "1140": -80.60, "37": -63.78},
                 "airl": {"42": -50.87, "1126": -56.68, "1140": -57.26, "37": -58.47}},
    "average": {"dac": -77.2, "airl": -56.6},
    "note": "as printed; the means of the printed per-seed rows are -73.86 (DAC) and -55.82 (AIRL)",
}


# Quick pipelines: the quick training runs' tiny networks and short PPO rollouts, in PipelineConfig's terms.
_QUICK_PIPELINE = {"dac_hidden": (32, 32), "airl_hidden": (32, 32), "dac_disc_hidden": (32, 32),
                   "airl_disc_hidden": (32, 32), "disc_batch_size": 64, "batch_size": 64, "ppo_n_steps": 512,
                   "learning_starts": 500}
#: The paper's augmentation scales (n, m): Fig. 8 (normal terrain) and Table 2 / Fig. 9 (hardcore terrain).
AUGMENTATIONS_NORMAL: tuple[tuple[int, int], ...] = ((5_000, 25_000), (30_000, 300_000), (200_000, 1_000_000))
AUGMENTATIONS_HARDCORE: tuple[tuple[int, int], ...] = tuple(PAPER_TABLE2)


def _augmentation_budgets(paper_pairs: tuple[tuple[int, int], ...],
                          quick_pairs: tuple[tuple[int, int], ...]) -> dict[str, dict[str, PipelineBudget]]:
    """Quick: small stand-ins for the paper's (n, m) at the same ratios of m to n; lab and paper: the paper's
    data sizes. Paper: 600k steps for DAC and for each AIRL run. Lab: the paper's 600k for each AIRL run
    (AIRL with PPO walks only after 250k-500k steps, and PPO is fast: about 12 minutes per run on a core),
    100k for DAC (slow, about 70 steps/s, but at the expert's return by 100k: both 600k-step DAC seeds
    of domain-shift returned 300-310 on normal terrain at 100k steps, as at 600k)."""
    env = "BipedalWalker-v3"
    return {
        "quick": {env: PipelineBudget(augmentations=quick_pairs, steps=2_000, seeds=(0,), eval_every=1_000,
                                      eval_episodes=1, settings=_QUICK_PIPELINE)},
        "lab": {env: PipelineBudget(augmentations=paper_pairs, steps=600_000, dac_steps=100_000, seeds=(0,),
                                    eval_every=25_000, eval_episodes=5)},
        "paper": {env: PipelineBudget(augmentations=paper_pairs, steps=600_000, seeds=_PAPER_SEEDS,
                                      eval_every=10_000, eval_episodes=10, settings={"learning_starts": 10_000})},
    }


#: Table 2 of the paper: average hardcore return after 600k steps per augmentation scale n -> m, and the
#: printed average (from ``dacairl.lab.pipeline.PAPER_TABLE2``).
TABLE2 = {
    "source": "Table 2",
    "metric": "average hardcore return after 600k steps, per augmentation scale n -> m, and their average",
    "augmentations": [augmentation_label(n, m) for n, m in PAPER_TABLE2],
    "per_augmentation": {algo: {augmentation_label(n, m): row[i] for (n, m), row in PAPER_TABLE2.items()}
                         for i, algo in enumerate(("dac-airl", "airl-only"))},
    "average": {"dac-airl": -52.5, "airl-only": -60.0},
    "note": "as printed; the means of the printed rows are -52.57 (DAC-AIRL) and -59.97 (AIRL-only)",
}

EXPERIMENTS: dict[str, Experiment] = {
    "sanity": Experiment(
        name="sanity", paper="Fig. 2",
        description="DAC and AIRL on the MuJoCo sanity tasks InvertedPendulum-v5 and Hopper-v5 "
                    "(the paper: -v2 / -v3), 50k expert transitions",
        envs=("InvertedPendulum-v5", "Hopper-v5"), algos=_DAC_VS_AIRL,
        budgets={
            "quick": {"InvertedPendulum-v5": _quick(1_000), "Hopper-v5": _quick(1_000)},
            "lab": {"InvertedPendulum-v5": Budget(steps=20_000, seeds=(0,), expert_size=50_000, eval_every=2_000,
                                                  eval_episodes=5),
                    "Hopper-v5": Budget(steps=30_000, seeds=(0,), expert_size=50_000, eval_every=5_000,
                                        eval_episodes=5)},
            "paper": {"InvertedPendulum-v5": Budget(steps=100_000, seeds=_PAPER_SEEDS, expert_size=50_000,
                                                    eval_every=5_000, eval_episodes=10, learning_starts=10_000),
                      "Hopper-v5": Budget(steps=600_000, seeds=_PAPER_SEEDS, expert_size=50_000,
                                          eval_every=10_000, eval_episodes=10, learning_starts=10_000)},
        },
        metric="final normal-terrain return (record 'final_eval'.mean) per env and algorithm, vs the expert's",
        paper_claim="both algorithms reach near-perfect (expert) performance on both tasks: too easy to tell "
                    "them apart",
    ),
    "sample-efficiency": Experiment(
        name="sample-efficiency", paper="Fig. 6",
        description="BipedalWalker-v3 normal terrain: DAC vs AIRL on the same 30k-transition expert set, "
                    "learning curves from periodic evaluation",
        envs=("BipedalWalker-v3",), algos=_DAC_VS_AIRL, budgets=_bipedal_budgets(),
        metric="learning curve (record 'curve': step vs eval/return_mean): env steps to reach a return",
        paper_claim="DAC learns faster than AIRL and reaches the highest return (about 300) in fewer steps",
    ),
    "domain-shift": Experiment(
        name="domain-shift", paper="Table 1, Fig. 7",
        description="trained as sample-efficiency (BipedalWalker-v3 normal terrain, 30k expert transitions); "
                    "every evaluation also on the hardcore terrain seeds 42, 1126, 1140, 37",
        envs=("BipedalWalker-v3",), algos=_DAC_VS_AIRL, budgets=_bipedal_budgets(), eval_hardcore=True,
        metric="average hardcore return after 600k steps (record 'final_hardcore_eval'.mean, "
               "averaged over run seeds)",
        paper_claim="AIRL transfers better: after 600k steps its average hardcore return is higher than DAC's",
        paper_reference=TABLE1,
    ),
    "augmentation-normal": Experiment(
        name="augmentation-normal", paper="Fig. 8",
        description="the DAC-AIRL pipeline on BipedalWalker-v3 at the augmentation scales 5k->25k, 30k->300k, "
                    "200k->1M: DAC on n expert transitions, its rollouts added up to m, AIRL (PPO) on the m "
                    "(DAC-AIRL) beside AIRL on the n alone (AIRL-only, same steps); normal-terrain learning "
                    "curves and final returns (every evaluation is also on the hardcore seeds)",
        envs=("BipedalWalker-v3",), algos=((PIPELINE_ALGO, "ppo"),),
        budgets=_augmentation_budgets(AUGMENTATIONS_NORMAL, ((500, 2_500), (1_000, 10_000), (2_000, 10_000))),
        eval_hardcore=True,
        metric="normal-terrain learning curve (record 'curve': step vs eval/return_mean) and final return "
               "(record 'final_eval'.mean) of the DAC-AIRL and AIRL-only records per n -> m, averaged over seeds",
        paper_claim="at every scale the augmented run converges faster and more stably than AIRL on the original "
                    "data; only 30k->300k improves markedly, and past 200k-300k transitions more data adds little",
    ),
    "augmentation-hardcore": Experiment(
        name="augmentation-hardcore", paper="Table 2, Fig. 9",
        description="the DAC-AIRL pipeline on BipedalWalker-v3 at the augmentation scales 5k->100k, 30k->150k, "
                    "30k->300k: DAC-AIRL vs AIRL-only as augmentation-normal, trained on normal terrain, "
                    "every evaluation also on the hardcore terrain seeds 42, 1126, 1140, 37",
        envs=("BipedalWalker-v3",), algos=((PIPELINE_ALGO, "ppo"),),
        budgets=_augmentation_budgets(AUGMENTATIONS_HARDCORE, ((500, 10_000), (1_000, 5_000), (1_000, 10_000))),
        eval_hardcore=True,
        metric="average hardcore return after 600k steps of the DAC-AIRL and AIRL-only records per n -> m "
               "(record 'final_hardcore_eval'.mean, averaged over run seeds)",
        paper_claim="DAC-AIRL beats AIRL-only at every scale (-52.5 vs -60.0 on average), most at 30k->300k; "
                    "under domain shift the augmented size matters more than the ratio m / n",
        paper_reference=TABLE2,
    ),
    "airl-tuning": Experiment(
        name="airl-tuning", paper="(beyond the paper)",
        description="AIRL (PPO) settings that may make it reach the expert on normal terrain and hold it: the "
                    "entropy weight of the reward f - w log pi (inverse_rl: 0.1), imitation's reward f with PPO's "
                    "entropy bonus 0.002, a 32x32 discriminator; trained as domain-shift (BipedalWalker-v3, 30k "
                    "expert transitions, every evaluation also on the hardcore seeds); the default's runs are "
                    "domain-shift's AIRL rows",
        envs=("BipedalWalker-v3",), algos=(("airl", "ppo"),),
        budgets={**_bipedal_budgets(), "paper": {"BipedalWalker-v3": Budget(
            steps=600_000, seeds=(0, 1), expert_size=30_000, eval_every=10_000, eval_episodes=10)}},
        eval_hardcore=True, variants=AIRL_TUNING,
        metric="normal-terrain return at 600k steps and the mean of the last 5 evaluations (target: >= 280 and "
               ">= 250 in most seeds), and the hardcore return",
        paper_claim="(not in the paper) AIRL with PPO reaches the expert's return on normal terrain",
    ),
    "alpha-sweep": Experiment(
        name="alpha-sweep", paper="Fig. 10",
        description="DAC-regulated AIRL (policy loss alpha * L_DAC + (1 - alpha) * L_AIRL, SAC learner) at "
                    "alpha 0, 0.25, 0.5, 0.75, 1; BipedalWalker-v3 normal terrain, 30k expert transitions; "
                    "every evaluation also on the hardcore terrain seeds 42, 1126, 1140, 37",
        # Two seeds at lab size: the sweep's runs differ by one seed's luck as much as by alpha (a 50k-step
        # mixed run is about 40 minutes on a core; `--seed 0` runs one seed).
        envs=("BipedalWalker-v3",), algos=(("mixed", "sac"),), budgets=_bipedal_budgets(lab_seeds=(0, 1)),
        eval_hardcore=True, variants=tuple((("alpha", a),) for a in ALPHAS),
        metric="hardcore learning curve per alpha (record 'curve': step vs eval/hardcore_return_mean) and the "
               "final hardcore return (record 'final_hardcore_eval'.mean, averaged over run seeds)",
        paper_claim="after a large early fluctuation the hardcore return converges near -40, better and more "
                    "stable than running DAC and AIRL one after the other (section 6.5)",
    ),
}


def get_experiment(name: str) -> Experiment:
    """``EXPERIMENTS[name]``; an unknown name raises ``ValueError`` listing the valid ones."""
    try:
        return EXPERIMENTS[name]
    except KeyError:
        raise ValueError(f"unknown experiment {name!r}; valid: {', '.join(EXPERIMENTS)}") from None


def grid(name: str, size: str) -> list[RunSpec]:
    """``get_experiment(name).grid(size)``."""
    return get_experiment(name).grid(size)


# ------------------------------------------------------------------------------------------------
# Records
# ------------------------------------------------------------------------------------------------


def _finite(x: Any) -> Any:
    """NaN/inf as None, recursively: records are strict JSON."""
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_finite(v) for v in x]
    return x


def read_records(path: str | os.PathLike) -> list[dict[str, Any]]:
    """The records of a ``records.jsonl`` file, in file order ([] if it does not exist).

    A line that is not a JSON object with a ``run_id`` (a truncated last line left by a crash, or
    corruption) is skipped; one that is not the last line also gives a warning.
    """
    path = Path(path)
    if not path.exists():
        return []
    lines = path.read_bytes().split(b"\n")
    out = []
    for i, line in enumerate(lines):
        if not line.strip():
            continue
        try:
            record = json.loads(line)
            if not isinstance(record, dict) or "run_id" not in record:
                raise ValueError("not a record")
        except ValueError:
            if any(rest.strip() for rest in lines[i + 1:]):
                warnings.warn(f"{path}: line {i + 1} is not a record; skipped", stacklevel=2)
            continue
        out.append(record)
    return out


def append_record(path: str | os.PathLike, record: dict[str, Any]) -> None:
    """Append one record as a JSON line, flushed and fsynced; a partial last line is first terminated."""
    path = Path(path)
    line = json.dumps(_finite(record), allow_nan=False, separators=(",", ":"), default=str) + "\n"
    new = not path.exists()
    with open(path, "ab") as f:
        if f.tell() > 0:
            with open(path, "rb") as r:
                r.seek(-1, os.SEEK_END)
                if r.read(1) != b"\n":
                    line = "\n" + line  # close a truncated line so this record stays on a line of its own
        f.write(line.encode())
        f.flush()
        os.fsync(f.fileno())
    if new:  # make the new directory entry durable too
        fd = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def _curve(metrics_path: Path) -> dict[str, list]:
    """Rows of metrics.csv with an evaluation: step and ``CURVE_COLUMNS`` (absent columns are left out)."""
    from dacairl.io import read_metrics

    if not metrics_path.exists():
        return {"step": []}
    cols = read_metrics(metrics_path)
    evals = [i for i, v in enumerate(cols.get("eval/return_mean", [])) if v == v]
    curve: dict[str, list] = {"step": [int(cols["step"][i]) for i in evals]}
    for name in CURVE_COLUMNS:
        if name in cols:
            curve[name] = [cols[name][i] for i in evals]
    return curve


def _train_commit(config: dict[str, Any], result: dict[str, Any]) -> str | None:
    """The commit whose code trained the run: config.json's, written when training started (a process runs
    the code it imported then; result.json's is the commit checked out when it ended). A resumed run
    lists every commit it ran under, e.g. 'abc123 (resumed under def456)'."""
    start = (config.get("provenance") or {}).get("commit")
    if start is None:
        return (result.get("provenance") or {}).get("commit")
    later = [c for r in config.get("resumed") or [] if (c := (r.get("provenance") or {}).get("commit")) != start]
    return start if not later else f"{start} (resumed under {', '.join(dict.fromkeys(later))})"


def make_record(spec: RunSpec, run_dir: str | os.PathLike, out_dir: str | os.PathLike | None = None,
                dataset_path: str | os.PathLike | None = None) -> dict[str, Any]:
    """The record of a finished run folder: its spec, config, provenance, final evaluations and curve."""
    from dacairl.io import provenance

    run_dir = Path(run_dir)
    result = json.loads((run_dir / "result.json").read_text())
    config = json.loads((run_dir / "config.json").read_text())
    final = dict(result.get("final_eval") or {})
    # The training loops' final_eval is the normal-terrain EvalResult, whose own "hardcore" flag (False)
    # is replaced by the hardcore EvalResult when the run evaluates on hardcore too: split the two here.
    hardcore = final.get("hardcore")
    if isinstance(hardcore, dict):
        final["hardcore"] = False
    else:
        hardcore = None
    prov = provenance()
    rel = (lambda p: os.path.relpath(p, out_dir)) if out_dir is not None else str
    return _finite({
        "record_version": RECORD_VERSION,
        "run_id": spec.run_id,
        "experiment": spec.experiment, "size": spec.size, "algo": spec.algo, "learner": spec.learner,
        "env_id": spec.env_id, "seed": spec.seed, "expert_size": spec.expert_size,
        "spec": spec.to_dict(),
        "algorithm": config.get("algorithm"), "learner_config": config.get("learner"), "run": config.get("run"),
        "expert": {**(config.get("expert") or {}), "dataset": rel(dataset_path) if dataset_path else None},
        "commit": prov["commit"], "versions": prov["versions"], "machine": prov["machine"],
        "train_commit": _train_commit(config, result), "time_utc": prov["time_utc"],
        "steps": result["steps"], "wall_time_s": result["wall_time_s"],
        "final_eval": final or None, "final_hardcore_eval": hardcore,
        "best_eval_mean": result.get("best_eval_mean"),
        "curve": _curve(run_dir / "metrics.csv"),
        "run_dir": rel(run_dir),
        "policy": rel(run_dir / "policy.pt"),
        "reward_g": rel(run_dir / "reward_g.pt") if (run_dir / "reward_g.pt").exists() else None,
    })


def make_pipeline_records(spec: PipelineSpec, run_dir: str | os.PathLike,
                          out_dir: str | os.PathLike | None = None) -> list[dict[str, Any]]:
    """The records of a finished pipeline folder, one per compared arm (``PIPELINE_ARMS``, in that order).

    Each has a training run's record fields, from the arm's run folder (config, steps, wall time, curve
    of its metrics.csv, policy) and from the pipeline's final evaluation (evaluation.json: ``final_eval``
    on normal terrain, ``final_hardcore_eval`` on the hardcore seeds), plus the arm's identity from
    ``PipelineSpec.arms()`` (``augmented_size``, ``data``, ``data_size``, ``pipeline_run_id``, ...).
    """
    from dacairl.io import provenance
    from dacairl.lab.pipeline import marker_path

    run_dir = Path(run_dir)
    if not marker_path(run_dir, STAGES[-1]).exists():
        raise ValueError(f"{run_dir} is not a finished pipeline (no marker of its last stage {STAGES[-1]!r})")
    evaluation = {a["name"]: a for a in json.loads((run_dir / "evaluation.json").read_text())["arms"]}
    stage_wall = json.loads((run_dir / "results.json").read_text())["stage_wall_time_s"]
    prov = provenance()
    rel = (lambda p: os.path.relpath(p, out_dir)) if out_dir is not None else str
    records = []
    for arm in spec.arms():
        arm_dir = run_dir / arm["algo"]
        result = json.loads((arm_dir / "result.json").read_text())
        config = json.loads((arm_dir / "config.json").read_text())
        ev = evaluation[ALGO_NAMES[arm["algo"]]]
        records.append(_finite({
            "record_version": RECORD_VERSION, **arm, "complete": True,
            "algorithm": config.get("algorithm"), "learner_config": config.get("learner"), "run": config.get("run"),
            "expert": {**(config.get("expert") or {}), "dataset": rel(run_dir / arm["data"])},
            "commit": prov["commit"], "versions": prov["versions"], "machine": prov["machine"],
            "train_commit": _train_commit(config, result), "time_utc": prov["time_utc"],
            "steps": result["steps"], "wall_time_s": result["wall_time_s"], "stage_wall_time_s": stage_wall,
            "final_eval": ev["normal"], "final_hardcore_eval": ev["hardcore"],
            "best_eval_mean": result.get("best_eval_mean"),
            "curve": _curve(arm_dir / "metrics.csv"),
            "run_dir": rel(arm_dir), "pipeline_dir": rel(run_dir),
            "policy": rel(arm_dir / "policy.pt"),
            "reward_g": rel(arm_dir / "reward_g.pt") if (arm_dir / "reward_g.pt").exists() else None,
        }))
    return records


# ------------------------------------------------------------------------------------------------
# Expert data and one run
# ------------------------------------------------------------------------------------------------


def dataset_path(out_dir: str | os.PathLike, env_id: str, size: int, seed: int = 0) -> Path:
    """Where a sweep keeps the expert dataset of ``(env_id, size, seed)``: ``out_dir/data/``."""
    return Path(out_dir) / "data" / f"{env_id}-{_k(size)}-seed{seed}.npz"


def missing_experts(env_ids: Iterable[str]) -> list[str]:
    """The environments among ``env_ids`` without a shipped expert in ``assets/experts/``."""
    from dacairl.expert import expert_path

    return [env for env in dict.fromkeys(env_ids) if not expert_path(env).exists()]


def ensure_dataset(out_dir: str | os.PathLike, env_id: str, size: int, seed: int = 0,
                   progress: bool = False) -> Path:
    """The cached expert dataset file, collected from the shipped expert first if it is not there yet."""
    from dacairl.data import collect_expert_dataset, load_dataset

    path = dataset_path(out_dir, env_id, size, seed)
    if path.exists():
        ds = load_dataset(path, env_id=env_id)
        if len(ds) != size:
            raise ValueError(f"{path} holds {len(ds)} transitions, not {size}; delete it to collect it again")
        return path
    missing = missing_experts([env_id])
    if missing:
        raise FileNotFoundError(_missing_message(missing))
    collect_expert_dataset(env_id, size, seed=seed, progress=progress).save(path)
    return path


def _finished(spec: RunSpec, run_dir: Path) -> bool:
    """Whether ``run_dir`` holds this run, trained to the end (result.json with all the steps)."""
    try:
        result = json.loads((run_dir / "result.json").read_text())
        config = json.loads((run_dir / "config.json").read_text())
    except (OSError, ValueError):
        return False
    return config.get("run", {}).get("total_steps") == spec.steps and result.get("steps", 0) >= spec.steps


def run_one(spec: Spec, out_dir: str | os.PathLike, progress: bool = False,
            reuse_from: Iterable[str | os.PathLike] = ()) -> list[dict[str, Any]]:
    """Train ``spec`` in ``out_dir/runs/<run_id>/`` (resuming) and return its records, in ``record_ids`` order.

    The unit of work of a sweep: a process-pool worker calls it, and so would a Ray task. A
    ``RunSpec`` collects its expert dataset into ``out_dir/data/`` if it is not there, trains from its
    checkpoint and yields one record; a ``PipelineSpec`` runs (or resumes at its first unfinished stage)
    the DAC-AIRL pipeline in that folder, whose expert stage collects its own data, and yields one
    record per arm; a stage that another pipeline folder of the sweep finished with the same inputs
    (``dacairl.lab.pipeline.same_stage_inputs``), or that a run folder of one of the sweep folders
    ``reuse_from`` trained with the same record (``dacairl.lab.pipeline.same_run``), is copied from there
    instead of trained again. It does not write ``records.jsonl`` (the caller appends the returned records). A
    finished folder is not trained again. On an error, the traceback is also written to
    ``run_dir/error.txt``.
    """
    import torch

    torch.set_num_threads(1)
    out_dir = Path(out_dir)
    run_dir = out_dir / "runs" / spec.run_id
    try:
        if isinstance(spec, PipelineSpec):
            from dacairl.lab.pipeline import run_pipeline

            # a pipeline folder must hold only what the pipeline writes: drop a failed try's traceback first
            (run_dir / "error.txt").unlink(missing_ok=True)
            # the sweep's other pipelines: 30k->150k copies 30k->300k's expert set, DAC and AIRL-only runs
            others = sorted(p.parent for p in (out_dir / "runs").glob("*/pipeline.json") if p.parent != run_dir)
            others += sorted(p.parent for sweep_dir in reuse_from for p in Path(sweep_dir).glob("runs/*/config.json"))
            others += sorted(p.parent for sweep_dir in reuse_from for p in Path(sweep_dir).glob("runs/*/pipeline.json"))
            run_pipeline(spec.config, run_dir, progress=progress, reuse_from=others)
            return make_pipeline_records(spec, run_dir, out_dir)
        data = ensure_dataset(out_dir, spec.env_id, spec.expert_size, spec.data_seed)
        if not _finished(spec, run_dir):
            run_dir.mkdir(parents=True, exist_ok=True)
            from dacairl.data import load_dataset

            trainer = spec.trainer(load_dataset(data, env_id=spec.env_id))
            trainer.train(spec.run_config(), run_dir=run_dir, resume=True, progress=progress)
        (run_dir / "error.txt").unlink(missing_ok=True)
        return [make_record(spec, run_dir, out_dir, data)]
    except Exception:
        run_dir.mkdir(parents=True, exist_ok=True)
        (run_dir / "error.txt").write_text(traceback.format_exc())
        raise


def _init_worker() -> None:
    """Process-pool initializer: one torch (and BLAS) thread per worker."""
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ[var] = "1"
    import torch

    torch.set_num_threads(1)


# ------------------------------------------------------------------------------------------------
# The sweep
# ------------------------------------------------------------------------------------------------


class SweepError(RuntimeError):
    """Some runs of a sweep failed (the others were recorded), or another sweep holds the folder."""


@dataclass
class SweepReport:
    """What ``run_sweep`` did: the grid's records (grid order), and which runs ran, were skipped or failed."""

    records: list[dict[str, Any]]
    """Records of the selected runs found in records.jsonl after the sweep, in grid order (a pipeline run's
    arms in ``record_ids`` order)."""
    ran: list[str]
    """run_ids trained (or finished) and recorded by this call."""
    skipped: list[str]
    """run_ids whose records were all in records.jsonl before this call."""
    failed: dict[str, str]
    """run_id -> error of runs that raised (see their ``error.txt``)."""
    records_path: str
    """The records file."""


def _missing_message(envs: list[str]) -> str:
    cmds = "; ".join(f"`python -m dacairl expert train --env {e} --out runs/expert-{e}` then "
                     f"`python -m dacairl expert card --env {e} --run runs/expert-{e}`" for e in envs)
    return (f"no shipped expert in assets/experts/ for {', '.join(envs)}; train and install one with {cmds}, "
            f"or leave {'it' if len(envs) == 1 else 'them'} out of the sweep (only_env= / --env)")


def select_runs(name: str, size: str, only_env: str | Iterable[str] | None = None,
                select: Callable[[Spec], bool] | None = None) -> list[Spec]:
    """The runs of ``grid(name, size)`` on the environments ``only_env`` (all if None) that ``select`` keeps."""
    experiment = get_experiment(name)
    specs = experiment.grid(size)
    if only_env is not None:
        wanted = [only_env] if isinstance(only_env, str) else list(only_env)
        unknown = [e for e in wanted if e not in experiment.envs]
        if unknown:
            raise ValueError(f"experiment {name!r} has no environment {', '.join(unknown)}; "
                             f"its environments: {', '.join(experiment.envs)}")
        specs = [s for s in specs if s.env_id in wanted]
    if select is not None:
        specs = [s for s in specs if select(s)]
    if not specs:
        raise ValueError(f"the selection leaves no run of {name!r} ({size})")
    return specs


def run_sweep(name: str, size: str, out_dir: str | os.PathLike, workers: int = 1, progress: bool = True, *,
              only_env: str | Iterable[str] | None = None, select: Callable[[Spec], bool] | None = None,
              file: TextIO | None = None, reuse_from: Iterable[str | os.PathLike] = (),
              backend: str = "local", ray_address: str | None = None) -> SweepReport:
    """``sweep``, returning a ``SweepReport`` (records, and which runs ran, were skipped or failed).
    ``reuse_from``: other sweep folders whose finished runs a pipeline may copy (``run_one``).

    Raises ``SweepError`` after recording the others if some runs failed.
    """
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be an int >= 1, got {workers!r}")
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    if ray_address is not None and backend != "ray":
        raise ValueError("ray_address is for backend='ray'")
    specs = select_runs(name, size, only_env, select)
    missing = missing_experts(s.env_id for s in specs)
    if missing:
        raise FileNotFoundError(_missing_message(missing))
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise ValueError(f"out_dir {out_dir} is a file, not a folder")
    out_dir.mkdir(parents=True, exist_ok=True)
    stream = file if file is not None else sys.stdout

    def say(text: str) -> None:
        if progress:
            print(text, file=stream, flush=True)

    records_path = out_dir / RECORDS_FILE
    with _SweepLock(out_dir):
        done = {r["run_id"] for r in read_records(records_path)}
        todo = [s for s in specs if not done.issuperset(s.record_ids)]
        skipped = [s.run_id for s in specs if done.issuperset(s.record_ids)]
        n_workers = min(workers, len(todo)) if todo else 0
        where = (f"{n_workers} worker(s)" if backend == "local" else
                 f"Ray ({ray_address or f'a local cluster of {n_workers} CPU(s)'})")
        say(f"sweep {name} ({size}): {len(specs)} runs, {len(skipped)} already recorded in {records_path}, "
            f"{len(todo)} to run on {where}")
        failed: dict[str, str] = {}
        ran: list[str] = []
        if todo:
            import torch

            threads = torch.get_num_threads()
            torch.set_num_threads(1)  # collection runs here, beside the workers: one thread, restored after
            try:
                for key in dict.fromkeys((s.env_id, s.expert_size, s.data_seed) for s in todo
                                         if isinstance(s, RunSpec)):
                    path = dataset_path(out_dir, *key)
                    if not path.exists():
                        say(f"collecting {key[1]} expert transitions on {key[0]} -> {path}")
                    ensure_dataset(out_dir, *key, progress=progress)
            finally:
                torch.set_num_threads(threads)
            run = _run_pool if backend == "local" else partial(_run_ray, address=ray_address)
            ran, failed = run(todo, out_dir, n_workers, records_path, done, say, [str(p) for p in reuse_from])
    by_id = {r["run_id"]: r for r in read_records(records_path)}
    report = SweepReport([by_id[i] for s in specs for i in s.record_ids if i in by_id], ran, skipped, failed,
                         str(records_path))
    if failed:
        first = next(iter(failed.items()))
        raise SweepError(f"{len(failed)} of {len(todo)} runs failed (the others are recorded in {records_path}); "
                         f"first: {first[0]}: {first[1]} (traceback in {out_dir / 'runs' / first[0] / 'error.txt'})")
    return report


def _run_pool(todo: list[Spec], out_dir: Path, n_workers: int, records_path: Path, recorded: set[str],
              say: Callable[[str], None], reuse_from: list[str]) -> tuple[list[str], dict[str, str]]:
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    collect = _Collector(len(todo), records_path, recorded, say)
    with ProcessPoolExecutor(max_workers=n_workers, mp_context=multiprocessing.get_context("spawn"),
                             initializer=_init_worker) as pool:
        futures = {pool.submit(run_one, spec, str(out_dir), False, reuse_from): spec for spec in todo}
        for future in as_completed(futures):
            collect(futures[future], future.result)
    return collect.ran, collect.failed


def _ray_run_one(spec: Spec, out_dir: str, reuse_from: list[str]) -> list[dict[str, Any]]:
    """A Ray task: ``run_one`` with one torch thread (as a pool worker has)."""
    _init_worker()
    return run_one(spec, out_dir, False, reuse_from)


def _run_ray(todo: list[Spec], out_dir: Path, n_workers: int, records_path: Path, recorded: set[str],
             say: Callable[[str], None], reuse_from: list[str], address: str | None = None
             ) -> tuple[list[str], dict[str, str]]:
    """The runs as Ray tasks of one CPU each; this process (only it) appends their records, as with the pool.

    ``address`` None starts a local Ray of ``n_workers`` CPUs for the sweep; otherwise this process joins that
    cluster ('auto': the one ``ray start`` runs here), whose nodes must see ``out_dir`` at the same path and
    import the same ``dacairl`` (and shipped experts). A Ray this process had already started is used as is.
    """
    try:
        import ray
    except ImportError:
        raise SweepError("backend 'ray' needs Ray, which is not installed: pip install 'ray==2.61.0' (the version "
                         "environment.txt pins)") from None
    own = not ray.is_initialized()
    if own:
        # include_dashboard=False: the dashboard needs ray[default]; log_to_driver=False: runs report here
        ray.init(address=address, num_cpus=None if address else n_workers, include_dashboard=False,
                 log_to_driver=False)
    try:
        task = ray.remote(num_cpus=1, max_retries=0)(_ray_run_one)
        pending = {task.remote(spec, str(out_dir), reuse_from): spec for spec in todo}
        collect = _Collector(len(todo), records_path, recorded, say)
        while pending:
            (ref,), _ = ray.wait(list(pending), num_returns=1)
            collect(pending.pop(ref), partial(_ray_result, ray, ref))
    finally:
        if own:
            ray.shutdown()
    return collect.ran, collect.failed


def _ray_result(ray, ref) -> list[dict[str, Any]]:
    """``ray.get(ref)``, raising the task's own exception rather than Ray's wrapper of it."""
    try:
        return ray.get(ref)
    except ray.exceptions.RayTaskError as exc:
        cause = getattr(exc, "cause", None)
        raise (cause if isinstance(cause, Exception) else exc) from None


class _Collector:
    """The sweep's bookkeeping as runs finish: append each run's records (once), say what it did, note failures."""

    def __init__(self, total: int, records_path: Path, recorded: set[str], say: Callable[[str], None]):
        self.total, self.records_path, self.recorded, self.say = total, records_path, recorded, say
        self.ran: list[str] = []
        self.failed: dict[str, str] = {}
        self.t0 = time.perf_counter()

    def __call__(self, spec: Spec, result: Callable[[], list[dict[str, Any]]]) -> None:
        k = len(self.ran) + len(self.failed) + 1
        try:
            records = result()
        except Exception as exc:  # noqa: BLE001 - one failed run must not lose the others' records
            self.failed[spec.run_id] = f"{type(exc).__name__}: {' '.join(str(exc).split())}"
            self.say(f"[{k}/{self.total}] FAILED {spec.run_id}: {self.failed[spec.run_id]}")
            return
        for record in records:
            if record["run_id"] not in self.recorded:  # a crash may have left some of a pipeline's records
                append_record(self.records_path, record)
        self.ran.append(spec.run_id)
        described = (_describe(records[0]) if len(records) == 1 else
                     "; ".join(f"{ALGO_NAMES[r['algo']]} {_describe(r)}" for r in records))
        self.say(f"[{k}/{self.total}] {spec.run_id}: {described} "
                 f"({time.perf_counter() - self.t0:.0f} s into the sweep)")


def _describe(record: dict[str, Any]) -> str:
    def fmt(ev):
        return "n/a" if not ev or ev.get("mean") is None else f"{ev['mean']:.1f}"

    text = f"{record['steps']} steps in {record['wall_time_s']:.0f} s, final return {fmt(record['final_eval'])}"
    if record.get("final_hardcore_eval"):
        text += f", hardcore {fmt(record['final_hardcore_eval'])}"
    return text


def sweep(name: str, size: str, out_dir: str | os.PathLike, workers: int = 1, progress: bool = True, *,
          only_env: str | Iterable[str] | None = None, select: Callable[[Spec], bool] | None = None,
          file: TextIO | None = None, reuse_from: Iterable[str | os.PathLike] = (), backend: str = "local",
          ray_address: str | None = None) -> list[dict[str, Any]]:
    """Run the grid of experiment ``name`` at ``size`` into ``out_dir``; returns the grid's records.

    | argument | meaning |
    |---|---|
    | name     | an experiment of ``EXPERIMENTS`` (unknown: ``ValueError`` listing them) |
    | size     | 'quick', 'lab' or 'paper' |
    | out_dir  | sweep folder: ``data/``, ``runs/<run_id>/``, ``records.jsonl`` (see the module docstring) |
    | workers  | processes in the local pool (``spawn``, one torch thread each) |
    | progress | print one line per finished run (to ``file``, default stdout) |
    | only_env | only the runs on this environment (or these) |
    | select   | only the runs for which ``select(spec)`` is true |
    | reuse_from | other sweep folders: a pipeline stage that one of their runs already trained with the same record is copied (``run_one``) |
    | backend  | 'local' (a process pool of ``workers``) or 'ray' (one Ray task per run; the optional ``ray`` dependency) |
    | ray_address | with 'ray': the cluster to join ('auto', 'ray://host:10001'); None starts a local Ray of ``workers`` CPUs |

    Runs already in ``records.jsonl`` are skipped; the others train with ``resume=True`` (a pipeline
    resumes at its first unfinished stage). The grid's
    environments must each have a shipped expert, or nothing runs (``FileNotFoundError`` naming the
    ``expert train`` command). If some runs fail, the rest are recorded and ``SweepError`` is raised.
    Returns the records of the selected runs (from this call and earlier ones), in grid order.
    """
    return run_sweep(name, size, out_dir, workers, progress, only_env=only_env, select=select, file=file,
                     reuse_from=reuse_from, backend=backend, ray_address=ray_address).records


class _SweepLock:
    """An exclusive lock on ``out_dir/.sweep.lock``: two sweeps must not train the same run folders at once."""

    def __init__(self, out_dir: Path):
        self.path = out_dir / ".sweep.lock"
        self.fd: int | None = None

    def __enter__(self) -> _SweepLock:
        try:
            import fcntl
        except ImportError:  # not POSIX: no lock
            return self
        self.fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(self.fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(self.fd)
            self.fd = None
            raise SweepError(f"another sweep is running in {self.path.parent} (it holds {self.path})") from None
        return self

    def __exit__(self, *exc) -> None:
        if self.fd is not None:
            os.close(self.fd)  # closing releases the lock
            self.fd = None


__all__ = ["SIZES", "BACKENDS", "EXPERIMENTS", "PINNED", "TABLE1", "TABLE2", "ALGO_NAMES", "PIPELINE_ALGO", "PIPELINE_ARMS",
           "AUGMENTATIONS_NORMAL", "AUGMENTATIONS_HARDCORE", "Budget", "PipelineBudget", "Experiment", "RunSpec",
           "PipelineSpec", "Spec", "SweepError", "SweepReport", "augmentation_label", "get_experiment", "grid",
           "select_runs", "spec_from_dict", "sweep", "run_sweep", "run_one", "read_records", "append_record",
           "make_record", "make_pipeline_records", "dataset_path", "ensure_dataset", "missing_experts"]
