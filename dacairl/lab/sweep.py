"""The sweep runner: an experiment grid (``dacairl.lab.experiments``) run on a local process pool or Ray.

The sweep (``sweep(name, size, out_dir)``)::

    out_dir/
      data/<env>-<size>-seed<s>.npz   expert datasets, collected once from assets/experts/ and reused
      runs/<run_id>/                  one run folder each (config.json, metrics.csv, checkpoint.pt, ...);
                                      a pipeline run's is a pipeline folder (pipeline.json, dac/, dac-airl/, ...)
      records.jsonl                   one JSON line per finished run, append-only, keyed by run_id; a
                                      pipeline run has one per arm: <run_id>/dac, <run_id>/dac-airl,
                                      <run_id>/airl-only
      .sweep.lock, .locks/<run_id>.lock   held by the sweep, and by the process training that run

1. Check the grid (a shipped expert for every environment in it; for reward-transfer, each arm's learned
   reward: the shipped AIRL g, and a finished domain-shift DAC run in ``out_dir`` or a ``reuse_from``
   folder) before anything runs.
2. Collect each expert dataset the grid's training runs need, once (in this process); a pipeline
   collects its own in its expert stage.
3. Run every spec whose records are not all in ``records.jsonl`` on a local process pool
   (``concurrent.futures.ProcessPoolExecutor``, ``spawn`` context, one torch thread per worker).
   A run always trains with ``resume=True``, so an interrupted run continues from its checkpoint;
   a pipeline resumes at its first unfinished stage (its own markers). A worker stops when the sweep
   that started it dies (killed, or its terminal closed), and a run folder is trained by one process at
   a time: a second one is refused rather than left to write beside the first.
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

    from dacairl.lab.sweep import sweep

    records = sweep("sanity", "quick", "runs/sweeps", only_env="InvertedPendulum-v5")
    for r in records:
        print(r["algo"], r["final_eval"]["mean"], r["curve"]["eval/return_mean"])
"""

from __future__ import annotations

import json
import multiprocessing
import os
import signal
import sys
import threading
import time
import traceback
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, replace
from functools import partial
from pathlib import Path
from typing import Any, Callable, Iterable, TextIO

import torch

from dacairl.data import collect_expert_dataset, load_dataset
from dacairl.expert import expert_path
from dacairl.algorithms.reward_transfer import load_transfer_reward, train_on_reward
from dacairl.expert import ASSETS
from dacairl.lab import compat
from dacairl.lab.experiments import (ALGO_NAMES, Experiment, PipelineSpec, RunSpec, Spec, TransferSpec,
                                     dac_source_command, get_experiment, size_label)
from dacairl.lab.pipeline import FigureWriter, is_results_folder, run_pipeline
from dacairl.lab.records import RECORDS_FILE, append_record, make_pipeline_records, make_record, read_records
from dacairl.lab.results import DISC_SUFFIX, RESULTS_DIR, load_results
from dacairl.learners.run import checkpoint_step

try:
    import fcntl
except ImportError:  # not POSIX: sweeps run without the locks
    fcntl = None

#: Where a sweep's runs execute: a local process pool, or Ray tasks (``run_sweep(backend=...)``).
BACKENDS: tuple[str, ...] = ("local", "ray")


def dataset_path(out_dir: str | os.PathLike, env_id: str, size: int, seed: int = 0) -> Path:
    """Where a sweep keeps the expert dataset of ``(env_id, size, seed)``: ``out_dir/data/``."""
    return Path(out_dir) / "data" / f"{env_id}-{size_label(size)}-seed{seed}.npz"


def missing_experts(env_ids: Iterable[str]) -> list[str]:
    """The environments among ``env_ids`` without a shipped expert in ``assets/experts/``."""
    return [env for env in dict.fromkeys(env_ids) if not expert_path(env).exists()]


def ensure_dataset(out_dir: str | os.PathLike, env_id: str, size: int, seed: int = 0,
                   progress: bool = False) -> Path:
    """The cached expert dataset file, collected from the shipped expert first if it is not there yet."""
    path = dataset_path(out_dir, env_id, size, seed)
    if path.exists():
        ds = load_dataset(path, env_id=env_id)
        if len(ds) != size:
            raise ValueError(f"{path} holds {len(ds)} transitions, not {size}; delete it to collect it again")
        return path
    missing = missing_experts([env_id])
    if missing:
        raise FileNotFoundError(missing_message(missing))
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


def transfer_reward_path(spec: TransferSpec, out_dir: str | os.PathLike,
                         reuse_from: Iterable[str | os.PathLike] = ()) -> Path | None:
    """The reward file or DAC run folder a reward-transfer run trains on (None: the env's reward).

    'airl-g': the file ``spec.reward`` under the repository root. 'dac-d': the finished run folder
    ``runs/<spec.reward><hash>/`` of ``out_dir`` or of a sweep folder of ``reuse_from`` (the first found),
    else that run's discriminator as ``results publish`` ships it (``assets/results/policies/<run id>.disc.pt``);
    none raises ``FileNotFoundError`` naming the command that makes it.
    """
    if spec.source == "env":
        return None
    if spec.source == "airl":
        path = ASSETS.parent / spec.reward
        if not path.is_file():
            raise FileNotFoundError(f"{spec.arm}: the AIRL reward file {spec.reward} is missing from the repository")
        return path
    folders = [Path(out_dir), *map(Path, reuse_from)]
    found = [p.parent for folder in folders for p in sorted((folder / "runs").glob(f"{spec.reward}*/result.json"))]
    found += sorted((RESULTS_DIR / "policies").glob(f"{spec.reward}*{DISC_SUFFIX}"))
    if not found:
        raise FileNotFoundError(
            f"{spec.arm}: no finished DAC run {spec.reward}* in {', '.join(map(str, folders))}; make it with "
            f"`{dac_source_command(spec.size)}` and rerun with --reuse-from runs/sweeps/domain-shift-{spec.size} "
            f"(or leave the arm out: --algo airl-g --algo env)")
    return found[0]


def evaluation_line(run_id: str, step: int, row: dict[str, Any], total: int | None = None) -> str | None:
    """One line for an evaluation row of a training run (None for a row without one): the normal-terrain return
    and, where recorded, the share of episodes that fell, the hardcore return and its falls."""
    if "eval/return_mean" not in row:
        return None
    parts = []
    for name, prefix in (("normal", "eval/"), ("hardcore", "eval/hardcore_")):
        mean = row.get(f"{prefix}return_mean")
        if mean is None:
            continue
        falls = row.get(f"{prefix}fall_rate")
        parts.append(f"{name} {mean:.1f}" + ("" if falls is None else f" (falls {falls:.0%})"))
    at = f"{step:,}" if total is None else f"{step:,}/{total:,}"
    return f"{run_id} at {at}: " + ", ".join(parts)


def _print_line(line: str) -> None:
    """Print ``line`` to this process's stdout at once (a pool worker's evaluations: the sweep's log)."""
    print(line, flush=True)


def _evaluation_printer(spec: Spec, sink: Callable[[str], None]) -> Callable[..., None]:
    """A training callback that hands ``sink`` the ``evaluation_line`` of each evaluation (a pipeline's with its
    stage)."""
    def show(name: str, step: int, row: dict[str, Any], total: int | None = None) -> None:
        line = evaluation_line(name, step, row, total)
        if line:
            sink(line)

    if isinstance(spec, PipelineSpec):
        return lambda stage, step, row: show(f"{spec.run_id} {stage}", step, row)
    return lambda step, row: show(spec.run_id, step, row, spec.steps)


def run_one(spec: Spec, out_dir: str | os.PathLike, progress: bool = False,
            reuse_from: Iterable[str | os.PathLike] = (), figure: FigureWriter | None = None,
            evaluations: Callable[[str], None] | None = None) -> list[dict[str, Any]]:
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
    ``run_dir/error.txt``. ``figure`` draws a pipeline's comparison figure (``run_pipeline``). Each
    evaluation's ``evaluation_line`` goes to ``evaluations`` where given (``_print_line``: this process's stdout).
    """
    torch.set_num_threads(1)
    out_dir = Path(out_dir)
    run_dir = out_dir / "runs" / spec.run_id
    with _Lock(out_dir / ".locks" / f"{spec.run_id}.lock",
               f"another process is training {spec.run_id} in {out_dir} (stop it, or wait for it to finish)"):
        return _run_one(spec, out_dir, run_dir, progress, reuse_from, figure,
                        None if evaluations is None else _evaluation_printer(spec, evaluations))


def _run_one(spec: Spec, out_dir: Path, run_dir: Path, progress: bool, reuse_from: Iterable[str | os.PathLike],
             figure: FigureWriter | None, callback: Callable[..., None] | None) -> list[dict[str, Any]]:
    """``run_one``'s work, under the run's lock."""
    try:
        if isinstance(spec, PipelineSpec):
            # a pipeline folder must hold only what the pipeline writes: drop a failed try's traceback first
            (run_dir / "error.txt").unlink(missing_ok=True)
            # the sweep's other pipelines: 30k->150k copies 30k->300k's expert set, DAC and AIRL-only runs
            others = sorted(p.parent for p in (out_dir / "runs").glob("*/pipeline.json") if p.parent != run_dir)
            others += sorted(p.parent for sweep_dir in reuse_from for p in Path(sweep_dir).glob("runs/*/config.json"))
            others += sorted(p.parent for sweep_dir in reuse_from for p in Path(sweep_dir).glob("runs/*/pipeline.json"))
            others += [Path(folder) for folder in reuse_from if is_results_folder(folder)]  # published runs
            run_pipeline(spec.config, run_dir, progress=progress, reuse_from=others, figure=figure,
                         callback=callback)
            return make_pipeline_records(spec, run_dir, out_dir)
        if isinstance(spec, TransferSpec):
            source = transfer_reward_path(spec, out_dir, reuse_from)
            if not _finished(spec, run_dir):
                run_dir.mkdir(parents=True, exist_ok=True)
                reward = None if source is None else load_transfer_reward(source, spec.env_id)
                train_on_reward(reward, spec.run_config(), spec.ppo_config(), run_dir=run_dir, resume=True,
                                progress=progress, callback=callback,
                                reward_path=None if source is None else str(source))
            (run_dir / "error.txt").unlink(missing_ok=True)
            return [make_record(spec, run_dir, out_dir)]
        data = ensure_dataset(out_dir, spec.env_id, spec.expert_size, spec.data_seed)
        if not _finished(spec, run_dir):
            run_dir.mkdir(parents=True, exist_ok=True)
            trainer = spec.trainer(load_dataset(data, env_id=spec.env_id))
            trainer.train(spec.run_config(), run_dir=run_dir, resume=True, progress=progress, callback=callback)
        (run_dir / "error.txt").unlink(missing_ok=True)
        return [make_record(spec, run_dir, out_dir, data)]
    except Exception:
        run_dir.mkdir(parents=True, exist_ok=True)
        (run_dir / "error.txt").write_text(traceback.format_exc())
        raise


def _init_worker() -> None:
    """A worker's setup (pool or Ray): one torch (and BLAS) thread."""
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ[var] = "1"
    torch.set_num_threads(1)


def _init_pool_worker() -> None:
    """Process-pool initializer: ``_init_worker``, and the worker ends with the sweep that started it."""
    _init_worker()
    # a sweep started in the background (`nohup ... &`) hands its workers SIGINT ignored: the watcher's signal
    # must raise KeyboardInterrupt all the same
    signal.signal(signal.SIGINT, signal.default_int_handler)
    _exit_with_parent()


def _exit_with_parent(poll_s: float = 1.0, grace_s: float = 5.0) -> None:
    """Stop this process soon after its parent dies. A killed sweep (SIGTERM, SIGKILL) leaves its pool workers
    running, and rerunning the sweep would then train the same run folder twice at once: easy to overlook,
    since nothing fails, the two just write over each other. A daemon thread notices the parent is gone (this
    process is handed to another one) and sends this process SIGINT: the run unwinds (KeyboardInterrupt; atomic
    writes clean up) within ``grace_s``, after which the process exits (a pool worker would otherwise go back
    to wait for work that never comes)."""
    parent = os.getppid()

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(poll_s)
        os.kill(os.getpid(), signal.SIGINT)  # a real signal: it also wakes a main thread blocked in a call
        time.sleep(grace_s)
        os._exit(1)

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()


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


def missing_message(envs: list[str]) -> str:
    cmds = "; ".join(f"`python -m dacairl expert train --env {e} --out runs/expert-{e}` then "
                     f"`python -m dacairl expert card --env {e} --run runs/expert-{e}`" for e in envs)
    return (f"no shipped expert in assets/experts/ for {', '.join(envs)}; train and install one with {cmds}, "
            f"or leave {'it' if len(envs) == 1 else 'them'} out of the sweep (only_env= / --env)")


def select_runs(name: str, size: str, only_env: str | Iterable[str] | None = None,
                select: Callable[[Spec], bool] | None = None, before: str | None = None) -> list[Spec]:
    """The runs of ``grid(name, size)`` on the environments ``only_env`` (all if None) that ``select`` keeps;
    with ``before`` (a changed default's key, ``dacairl.lab.compat.PINS``), each as it ran before that default
    changed (``compat.before_pin``: a run id of its own, publishable beside today's), to measure the old value
    over more seeds. ValueError where the default does not apply to a selected run."""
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
    if before is not None:
        specs = [_before(experiment, s, before) for s in specs]
    return specs


def _before(experiment: Experiment, spec: Spec, key: str) -> RunSpec:
    """``spec`` as recorded before the default ``key`` changed (``select_runs``)."""
    if not isinstance(spec, RunSpec):
        raise ValueError(f"before {key!r}: only training runs have a run of the rules before here, not the "
                         f"{spec.algo} run {spec.run_id} (select training runs with --algo)")
    kept = experiment.set_keys(spec.size, spec.env_id, spec.algo)
    return replace(spec, overrides=compat.before_pin(spec.algo, spec.learner, spec.overrides, key, kept))


def published_notices(specs: Iterable[Spec], out_dir: str | os.PathLike,
                      results_dir: str | os.PathLike | None = None) -> list[str]:
    """A line for each run about to start from step 0 in ``out_dir`` (no run folder with a checkpoint there) that
    ``assets/results`` (or ``results_dir``) already holds: finished, so it trains again, or as the progress
    of an earlier try whose folder is elsewhere (or lost with its machine)."""
    out, published = [], {}
    for spec in specs:
        folder = Path(out_dir) / "runs" / spec.run_id
        if folder.exists() and (isinstance(spec, PipelineSpec) or _has_checkpoint(folder)):
            continue  # it resumes from its own folder
        key = (spec.experiment, spec.size)
        if key not in published:
            published[key] = {r["run_id"]: r for r in load_results(*key, results_dir)}
        for run_id in spec.record_ids:
            record = published[key].get(run_id)
            if record is None:
                continue
            if record.get("complete", True):
                out.append(f"note: {run_id} is published as finished in assets/results; it trains again here")
            else:
                out.append(f"note: {run_id} starts from step 0 here; assets/results holds an earlier try's "
                           f"progress at {record['steps']:,} steps, whose run folder is not in {out_dir} (give "
                           "that sweep folder as --out to continue it); `results publish` keeps that progress "
                           "until this run passes it")
    return out


def _has_checkpoint(folder: Path) -> bool:
    """Whether a run folder holds a checkpoint to resume from (readable or not: a run with one does not start over)."""
    return (folder / "checkpoint.pt").is_file()


def resume_notices(specs: Iterable[Spec], out_dir: str | os.PathLike) -> list[str]:
    """A line for each run that goes on from its own folder in ``out_dir``: the step of its checkpoint (a
    pipeline: at its first unfinished stage), that it has finished there and is only recorded, that it starts
    again because no checkpoint was written yet, or that its checkpoint cannot be read."""
    out = []
    for spec in specs:
        folder = Path(out_dir) / "runs" / spec.run_id
        if not folder.is_dir():
            continue
        if isinstance(spec, PipelineSpec):
            out.append(f"resuming {spec.run_id} at its first unfinished stage")
            continue
        if _finished(spec, folder):
            out.append(f"{spec.run_id} has finished in its folder: it is recorded without training")
            continue
        try:
            step = checkpoint_step(folder)
        except ValueError as exc:
            out.append(f"{spec.run_id} cannot resume: {exc}; delete it to train the run again from step 0")
            continue
        out.append(f"resuming {spec.run_id} from its checkpoint at step {step:,} of {spec.steps:,}" if step is not None
                   else f"{spec.run_id} starts again from step 0: its folder holds no checkpoint yet")
    return out


def run_sweep(name: str, size: str, out_dir: str | os.PathLike, workers: int = 1, progress: bool = True, *,
              only_env: str | Iterable[str] | None = None, select: Callable[[Spec], bool] | None = None,
              file: TextIO | None = None, reuse_from: Iterable[str | os.PathLike] = (),
              backend: str = "local", ray_address: str | None = None,
              figure: FigureWriter | None = None, before: str | None = None) -> SweepReport:
    """``sweep``, returning a ``SweepReport`` (records, and which runs ran, were skipped or failed).
    ``reuse_from``: other sweep folders whose finished runs a pipeline may copy (``run_one``); ``figure``: what
    draws each pipeline's comparison figure (a module-level function: it goes to the workers); ``before``: run
    the selected runs as they ran before this default changed (``select_runs``).

    Raises ``SweepError`` after recording the others if some runs failed.
    """
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be an int >= 1, got {workers!r}")
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    if ray_address is not None and backend != "ray":
        raise ValueError("ray_address is for backend='ray'")
    specs = select_runs(name, size, only_env, select, before)
    missing = missing_experts(s.env_id for s in specs)
    if missing:
        raise FileNotFoundError(missing_message(missing))
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise ValueError(f"out_dir {out_dir} is a file, not a folder")
    out_dir.mkdir(parents=True, exist_ok=True)
    stream = file if file is not None else sys.stdout

    def say(text: str) -> None:
        if progress:
            print(text, file=stream, flush=True)

    reuse_from = [str(p) for p in reuse_from]
    records_path = out_dir / RECORDS_FILE
    with _sweep_lock(out_dir):
        done = {r["run_id"] for r in read_records(records_path)}
        todo = [s for s in specs if not done.issuperset(s.record_ids)]
        skipped = [s.run_id for s in specs if done.issuperset(s.record_ids)]
        for spec in todo:  # a reward-transfer run whose learned reward is nowhere fails before anything runs
            if isinstance(spec, TransferSpec):
                transfer_reward_path(spec, out_dir, reuse_from)
        n_workers = min(workers, len(todo)) if todo else 0
        where = (f"{n_workers} worker(s)" if backend == "local" else
                 f"Ray ({ray_address or f'a local cluster of {n_workers} CPU(s)'})")
        rules = "" if before is None else f" (as they ran before the default {before} changed)"
        say(f"sweep {name} ({size}){rules}: {len(specs)} runs, {len(skipped)} already recorded in {records_path}, "
            f"{len(todo)} to run on {where}")
        for line in published_notices(todo, out_dir) + resume_notices(todo, out_dir):  # with --no-progress too:
            print(line, file=stream, flush=True)  # where each run starts, and compute that may be wasted
        failed: dict[str, str] = {}
        ran: list[str] = []
        if todo:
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
            # a pool worker prints its evaluations to the stdout it inherits: only where the sweep speaks there
            # (the command line's, not a notebook's or a test's captured stream, nor stderr under --json); Ray's
            # tasks send theirs to this process, which prints them on that stdout too
            evaluations = progress and stream is sys.__stdout__
            run = (partial(_run_pool, evaluations=evaluations) if backend == "local"
                   else partial(_run_ray, address=ray_address, evaluations=evaluations))
            ran, failed = run(todo, out_dir, n_workers, records_path, done, say, reuse_from, figure)
    by_id = {r["run_id"]: r for r in read_records(records_path)}
    report = SweepReport([by_id[i] for s in specs for i in s.record_ids if i in by_id], ran, skipped, failed,
                         str(records_path))
    if failed:
        first = next(iter(failed.items()))
        raise SweepError(f"{len(failed)} of {len(todo)} runs failed (the others are recorded in {records_path}); "
                         f"first: {first[0]}: {first[1]} (traceback in {out_dir / 'runs' / first[0] / 'error.txt'})")
    return report


def _run_pool(todo: list[Spec], out_dir: Path, n_workers: int, records_path: Path, recorded: set[str],
              say: Callable[[str], None], reuse_from: list[str], figure: FigureWriter | None,
              evaluations: bool = False) -> tuple[list[str], dict[str, str]]:
    """The runs on a pool of spawned processes; with ``evaluations`` each prints a line per evaluation to the
    stdout it shares with this process."""
    collect = _Collector(len(todo), records_path, recorded, say)
    with ProcessPoolExecutor(max_workers=n_workers, mp_context=multiprocessing.get_context("spawn"),
                             initializer=_init_pool_worker) as pool:
        futures = {pool.submit(run_one, spec, str(out_dir), False, reuse_from, figure,
                               _print_line if evaluations else None): spec
                   for spec in todo}
        for future in as_completed(futures):
            collect(futures[future], future.result)
    return collect.ran, collect.failed


def _ray_run_one(spec: Spec, out_dir: str, reuse_from: list[str], figure: FigureWriter | None,
                 lines: Any = None) -> list[dict[str, Any]]:
    """A Ray task: ``run_one`` with one torch thread (as a pool worker has), putting its evaluation lines on the
    Ray queue ``lines`` where given."""
    _init_worker()
    return run_one(spec, out_dir, False, reuse_from, figure, None if lines is None else lines.put)


def _run_ray(todo: list[Spec], out_dir: Path, n_workers: int, records_path: Path, recorded: set[str],
             say: Callable[[str], None], reuse_from: list[str], figure: FigureWriter | None,
             address: str | None = None, evaluations: bool = False) -> tuple[list[str], dict[str, str]]:
    """The runs as Ray tasks of one CPU each; this process (only it) appends their records, as with the pool.
    With ``evaluations`` the tasks put a line per evaluation on a Ray queue, which this process prints each
    second to its stdout (the workers' own output stays theirs: ``log_to_driver=False``).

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
    lines = None
    try:
        if evaluations:
            from ray.util.queue import Queue

            lines = Queue(actor_options={"num_cpus": 0})  # holds no CPU that a run could train on
        task = ray.remote(num_cpus=1, max_retries=0)(_ray_run_one)
        pending = {task.remote(spec, str(out_dir), reuse_from, figure, lines): spec for spec in todo}
        collect = _Collector(len(todo), records_path, recorded, say)
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1, timeout=None if lines is None else 1.0)
            _print_queued(lines)  # a finished task's lines are all queued: they print before its own line
            for ref in ready:
                collect(pending.pop(ref), partial(_ray_result, ray, ref))
    finally:
        if lines is not None and not own:
            lines.shutdown(force=True)  # a Ray that is not the sweep's own keeps running: end the queue's actor
        if own:
            ray.shutdown()
    return collect.ran, collect.failed


def _print_queued(lines: Any) -> None:
    """Print, in order, the evaluation lines that Ray tasks have put on the queue ``lines`` (None: nothing)."""
    if lines is None:
        return
    waiting = lines.qsize()
    for line in lines.get_nowait_batch(waiting) if waiting else ():
        _print_line(line)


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
          ray_address: str | None = None, figure: FigureWriter | None = None,
          before: str | None = None) -> list[dict[str, Any]]:
    """Run the grid of experiment ``name`` at ``size`` into ``out_dir``; returns the grid's records.

    | argument | meaning |
    |---|---|
    | name     | an experiment of ``EXPERIMENTS`` (unknown: ``ValueError`` listing them) |
    | size     | 'quick', 'lab' or 'paper' |
    | out_dir  | sweep folder: ``data/``, ``runs/<run_id>/``, ``records.jsonl`` (see the module docstring) |
    | workers  | processes in the local pool (``spawn``, one torch thread each) |
    | progress | print one line per finished run (to ``file``, default stdout); on the local pool, when that is the process's own stdout, also one per evaluation of each run |
    | only_env | only the runs on this environment (or these) |
    | select   | only the runs for which ``select(spec)`` is true |
    | reuse_from | other sweep folders: a pipeline stage that one of their runs already trained with the same record is copied (``run_one``) |
    | backend  | 'local' (a process pool of ``workers``) or 'ray' (one Ray task per run; the optional ``ray`` dependency) |
    | ray_address | with 'ray': the cluster to join ('auto', 'ray://host:10001'); None starts a local Ray of ``workers`` CPUs |
    | figure   | draws each pipeline's comparison.png (``dacairl.ui.plots.save_comparison_figure``); None: none |
    | before   | a changed default's key (``dacairl.lab.compat.PINS``): the runs as they ran before it changed |

    Runs already in ``records.jsonl`` are skipped; the others train with ``resume=True`` (a pipeline
    resumes at its first unfinished stage). The grid's
    environments must each have a shipped expert, or nothing runs (``FileNotFoundError`` naming the
    ``expert train`` command). If some runs fail, the rest are recorded and ``SweepError`` is raised.
    Returns the records of the selected runs (from this call and earlier ones), in grid order.
    """
    return run_sweep(name, size, out_dir, workers, progress, only_env=only_env, select=select, file=file,
                     reuse_from=reuse_from, backend=backend, ray_address=ray_address, figure=figure,
                     before=before).records


class _Lock:
    """An exclusive lock on the file ``path`` (created with its folder); ``busy`` is the error's message when
    another process holds it. Without POSIX locks (Windows) it locks nothing."""

    def __init__(self, path: Path, busy: str):
        self.path, self.busy = path, busy
        self.fd: int | None = None

    def __enter__(self) -> _Lock:
        if fcntl is None:
            return self
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(self.fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(self.fd)
            self.fd = None
            raise SweepError(self.busy) from None
        return self

    def __exit__(self, *exc) -> None:
        if self.fd is not None:
            os.close(self.fd)  # closing releases the lock
            self.fd = None


def _sweep_lock(out_dir: Path) -> _Lock:
    """The lock on ``out_dir/.sweep.lock``: two sweeps must not train the same run folders at once."""
    path = out_dir / ".sweep.lock"
    return _Lock(path, f"another sweep is running in {out_dir} (it holds {path})")


__all__ = ["BACKENDS", "SweepError", "SweepReport", "dataset_path", "ensure_dataset", "missing_experts", "run_one",
           "published_notices", "resume_notices", "run_sweep", "select_runs", "sweep", "transfer_reward_path"]
