"""The project's stored results: sweep records published to ``assets/results/``, and their summaries.

A sweep (``dacairl.lab.sweep.sweep``) writes big things into its own folder (expert datasets,
run folders with checkpoints and replay buffers) and one small record per finished run into its
``records.jsonl``. The repository ships only the records::

    python -m dacairl results publish /path/to/sweep      # -> assets/results/<experiment>-<size>.jsonl

``publish`` merges by ``run_id`` (a record already published is replaced by the newer one, except that progress
never replaces a finished record nor progress that reached more steps), and it
also publishes runs that are **still training** as *progress records*: ``"complete": false``, the
steps reached so far, the learning curve so far and the last evaluation, read from the run's
``metrics.csv``. So a long paper-scale run can be shown honestly while it goes on ("seed 0, 350k of
600k steps"), and it is replaced by its full record once it finishes. A DAC-AIRL pipeline run (the
augmentation experiments) has one record per arm, ``<run_id>/dac``, ``<run_id>/dac-airl`` and
``<run_id>/airl-only``; while it runs, each arm that has evaluated so far gets a progress record.
Nothing in a record is typed by hand: every field comes from the run folder or the sweep's
``records.jsonl``.

Reading::

    from dacairl.lab.results import load_results, final_table
    records = load_results("domain-shift", "paper")
    for row in final_table(records):
        print(row["algo"], row["seeds"], row["hardcore_mean"], row["hardcore_outcomes_by_run"])

The notebooks and ``python -m dacairl report`` (the results tables of ``docs/results.md`` and the README's
verdicts) read only this.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import replace
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from dacairl.algorithms.augment import save_dac_discriminator
from dacairl.io import atomic_write_bytes, provenance
from dacairl.lab import compat
from dacairl.lab.experiments import (ALGO_NAMES, EXPERIMENTS, PIPELINE_ARMS, SIZES, PipelineSpec, RunSpec, Spec,
                                     augmentation_label, spec_from_dict)
from dacairl.lab.pipeline import STAGES, PipelineConfig, done_stages
from dacairl.lab.records import curve, finite, read_records
from dacairl.learners.run import OUTCOME_COLUMNS
from dacairl.policy import load_policy

RESULTS_DIR = Path(__file__).resolve().parents[2] / "assets" / "results"


def results_path(experiment: str, size: str, results_dir: str | os.PathLike | None = None) -> Path:
    """``assets/results/<experiment>-<size>.jsonl`` (or under ``results_dir``)."""
    return Path(results_dir or RESULTS_DIR) / f"{experiment}-{size}.jsonl"


def load_results(experiment: str, size: str, results_dir: str | os.PathLike | None = None,
                 complete_only: bool = False) -> list[dict[str, Any]]:
    """The published records of ``experiment`` at ``size`` ([] if none), optionally only finished runs."""
    records = read_records(results_path(experiment, size, results_dir))
    return [r for r in records if r.get("complete", True) or not complete_only]


def spec_for(run_id: str) -> Spec | None:
    """The spec (``RunSpec`` or ``PipelineSpec``) of any current experiment grid whose ``run_id`` is ``run_id``,
    or of such a run as it was before each era of its pins (``compat.unpinned``, ``compat.unpinned_pipeline``;
    None: none is)."""
    for experiment in EXPERIMENTS.values():
        if not run_id.startswith(experiment.name + "_"):
            continue
        for size in SIZES:
            for spec in experiment.grid(size):
                if isinstance(spec, PipelineSpec):
                    before = tuple(replace(spec, config=PipelineConfig.from_dict(d))
                                   for d in compat.unpinned_pipeline(spec.config.settings()))
                else:
                    kept = experiment.set_keys(size, spec.env_id, spec.algo)
                    before = tuple(replace(spec, overrides=o)
                                   for o in compat.unpinned(spec.algo, spec.learner, spec.overrides, kept))
                for candidate in (spec, *before):
                    if candidate.run_id == run_id:
                        return candidate
    return None


#: Experiments whose runs stand in for another's where they train exactly as its grid's runs do now
#: (``twin_records``): (source, the experiment whose tables, verdicts and explorer points they join).
STAND_INS: tuple[tuple[str, str], ...] = (("airl-tuning", "domain-shift"),)


def stand_in_records(experiment: str, size: str, results_dir: str | os.PathLike | None = None) -> list[dict[str, Any]]:
    """The records of ``STAND_INS`` that count as ``experiment``'s runs at ``size`` (``twin_records``)."""
    return [r for source, target in STAND_INS if target == experiment
            for r in twin_records(target, size, (source,), results_dir)]


def twin_run_id(record: dict[str, Any], experiment: str) -> str:
    """The run id the stand-in ``record`` has in ``experiment``'s grid (its spec under that experiment's name)."""
    return replace(spec_from_dict(record["spec"]), experiment=experiment).run_id


def twin_records(experiment: str, size: str, sources: Iterable[str],
                 results_dir: str | os.PathLike | None = None) -> list[dict[str, Any]]:
    """The published records of the experiments ``sources`` at ``size`` whose run trains exactly as a run of
    ``experiment``'s grid at ``size`` does now, and that ``experiment`` has not published itself: the same
    ``RunSpec`` but for the experiment's name (algorithm, settings, expert data, budget, seed, evaluation). E.g.
    airl-tuning's ``entropy_weight=0.1`` runs are domain-shift's AIRL runs of today's default."""
    grid = {s for s in EXPERIMENTS[experiment].grid(size) if isinstance(s, RunSpec)}
    own = {r["run_id"] for r in load_results(experiment, size, results_dir)}
    out = []
    for source in sources:
        for r in load_results(source, size, results_dir):
            try:
                spec = spec_from_dict(r["spec"])
            except (KeyError, TypeError, ValueError):  # no spec, or not one of a grid's runs
                continue
            if not isinstance(spec, RunSpec):
                continue
            twin = replace(spec, experiment=experiment)
            if twin in grid and twin.run_id not in own:
                out.append(r)
    return out


def progress_records(run_dir: str | os.PathLike) -> list[dict[str, Any]]:
    """Records of a run that is still training: one for a training run, one per arm that has evaluated so
    far for a pipeline run ([] if nothing has evaluated yet).

    The spec is the grid run whose ``run_id`` is the folder's name ([] for a folder of a preset that has
    changed since); a pipeline arm's run folder is ``run_dir/<arm>``. The rest comes from ``metrics.csv``:
    the curve so far, the steps reached, and the last evaluation as ``final_eval`` /
    ``final_hardcore_eval`` (mean only: per-episode returns exist only in a finished run's record).
    """
    run_dir = Path(run_dir)
    spec = spec_for(run_dir.name)
    if isinstance(spec, PipelineSpec):
        arms = [(arm, run_dir / arm["algo"]) for arm in spec.arms()]
    elif spec is not None:
        arms = [({"run_id": spec.run_id, "experiment": spec.experiment, "size": spec.size, "algo": spec.algo,
                  "learner": spec.learner, "env_id": spec.env_id, "seed": spec.seed, "expert_size": spec.expert_size,
                  "spec": spec.to_dict(), "target_steps": spec.steps}, run_dir)]
    else:
        return []
    prov = provenance()
    out = []
    for identity, folder in arms:
        so_far = curve(folder / "metrics.csv")
        if not so_far["step"]:
            continue
        last = {k: v[-1] for k, v in so_far.items()}
        hardcore = last.get("eval/hardcore_return_mean")
        out.append(finite({
            **identity, "complete": False,
            "steps": int(last["step"]), "wall_time_s": last.get("time/wall_s"),
            "final_eval": {"mean": last["eval/return_mean"], "std": last.get("eval/return_std"),
                           **_last_outcomes(last, "eval/")},
            "final_hardcore_eval": None if hardcore is None or hardcore != hardcore else {
                "mean": hardcore, **_last_outcomes(last, "eval/hardcore_")},
            "curve": so_far, "commit": prov["commit"], "machine": prov["machine"], "time_utc": prov["time_utc"],
        }))
    return out


def _last_outcomes(last: dict[str, float], prefix: str) -> dict[str, float]:
    """The outcome summary (``OUTCOME_COLUMNS``) of the last evaluation in a metrics row: the columns it has,
    none in rows written before evaluations logged them."""
    return {key: last[prefix + column] for column, key in OUTCOME_COLUMNS.items()
            if last.get(prefix + column) is not None and last[prefix + column] == last[prefix + column]}


def publish(sweep_dir: str | os.PathLike, results_dir: str | os.PathLike | None = None,
            include_progress: bool = True, policies: bool = True, kept: list[str] | None = None) -> dict[str, int]:
    """Merge a sweep's records (and its unfinished runs' progress) into ``assets/results/``.

    Returns ``{results file: number of records written to it}``. A finished run's record replaces
    its progress record, and a progress record replaces one that reached fewer steps (never one that got
    further: a run begun again from scratch keeps the published progress until it passes it); files are
    rewritten atomically. With ``policies``, each finished run's
    final policy (and AIRL's reward ``g``) is copied to ``assets/results/policies/<run_id>[.reward_g].pt``
    and named in the record's ``shipped`` field (a few hundred kB each), so notebooks can film them. A list
    given as ``kept`` receives one line for each sweep record that the published one stays in place of.
    """
    sweep_dir = Path(sweep_dir)
    if (sweep_dir / "pipeline.json").exists():
        return publish_pipeline(sweep_dir, results_dir)
    records_file = sweep_dir / "records.jsonl"
    if not records_file.exists() and not (sweep_dir / "runs").is_dir():
        raise FileNotFoundError(f"{sweep_dir} is not a sweep folder (no records.jsonl, no runs/) "
                                f"nor a pipeline folder (no pipeline.json)")
    new = [dict(r, complete=True) for r in read_records(records_file)]
    if policies:
        for r in new:
            r["shipped"] = _ship_policies(sweep_dir / "runs" / r["run_id"], r["run_id"],
                                          Path(results_dir or RESULTS_DIR) / "policies")
    finished = {r["run_id"] for r in new}
    if include_progress and (sweep_dir / "runs").is_dir():
        for run_dir in sorted((sweep_dir / "runs").iterdir()):
            new += [rec for rec in progress_records(run_dir) if rec["run_id"] not in finished]
    by_file: dict[Path, list[dict[str, Any]]] = {}
    for rec in new:
        by_file.setdefault(results_path(rec["experiment"], rec["size"], results_dir), []).append(rec)
    written = {}
    for path, recs in by_file.items():
        merged = {r["run_id"]: r for r in read_records(path)}
        for r in recs:
            published = merged.get(r["run_id"], {})
            if published.get("complete") and not r.get("complete"):  # never replace a finished run with progress
                if kept is not None:
                    kept.append(f"kept {r['run_id']}: published as finished; this sweep's run is at "
                                f"{r['steps']:,} steps")
                continue
            if not r.get("complete") and published and r["steps"] < published.get("steps", 0):
                if kept is not None:  # nor with progress that got less far (a run begun again from step 0)
                    kept.append(f"kept {r['run_id']}: its published progress reached {published['steps']:,} steps; "
                                f"this sweep's run is at {r['steps']:,} and replaces it once it passes that")
                continue
            merged[r["run_id"]] = r
        ordered = sorted(merged.values(), key=lambda r: (r["algo"], r.get("learner", ""), r["env_id"], r["seed"],
                                                         r["run_id"]))
        text = "".join(json.dumps(finite(r), allow_nan=False, separators=(",", ":"), default=str) + "\n"
                       for r in ordered)
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_bytes(path, text.encode())
        written[str(path)] = len(ordered)
    return written


#: What a finished one-off pipeline folder (``python -m dacairl pipeline``) ships: its table, figure, results.
PIPELINE_FILES = ("results.json", "comparison.txt", "comparison.png")


def publish_pipeline(pipeline_dir: str | os.PathLike, results_dir: str | os.PathLike | None = None) -> dict[str, int]:
    """Ship a finished one-off pipeline run (not part of a sweep grid) to ``assets/results/pipelines/<name>/``.

    Its ``results.json`` (table, settings, wall times, provenance), ``comparison.txt`` and
    ``comparison.png`` are copied; an unfinished pipeline is refused (its stages say where it is).
    """
    pipeline_dir = Path(pipeline_dir)
    done = done_stages(pipeline_dir)
    if not done or done[-1] != STAGES[-1]:
        raise FileNotFoundError(f"{pipeline_dir} is an unfinished pipeline (stages done: {', '.join(done) or 'none'}); "
                                f"rerun its `python -m dacairl pipeline` command to finish it")
    dest = Path(results_dir or RESULTS_DIR) / "pipelines" / pipeline_dir.name
    dest.mkdir(parents=True, exist_ok=True)
    shipped = [name for name in PIPELINE_FILES if name != "comparison.png" or (pipeline_dir / name).is_file()]
    for name in shipped:  # the figure is there when the pipeline ran with one (the CLI's always is)
        atomic_write_bytes(dest / name, (pipeline_dir / name).read_bytes())
    return {str(dest): len(shipped)}


def load_pipeline_results(results_dir: str | os.PathLike | None = None) -> dict[str, dict[str, Any]]:
    """``{name: results.json}`` of the shipped one-off pipeline runs (``publish_pipeline``)."""
    root = Path(results_dir or RESULTS_DIR) / "pipelines"
    if not root.is_dir():
        return {}
    return {d.name: json.loads((d / "results.json").read_text()) for d in sorted(root.iterdir())
            if (d / "results.json").exists()}


#: The file suffix of a shipped DAC discriminator.
DISC_SUFFIX = ".disc.pt"


def _ship_policies(run_dir: Path, run_id: str, dest: Path) -> dict[str, str]:
    """Copy a finished run's policy.pt (and reward_g.pt) to ``dest``; names relative to the results folder.
    A DAC run also ships its final discriminator (``<run_id>.disc.pt``, ``augment.save_dac_discriminator``; a
    pipeline's DAC stage made from a published run, the disc.pt it took from there),
    the reward reward-transfer's 'dac-d' arm trains on, so that arm needs no run folder of its own.
    ``run_dir`` is ``runs/<run_id>``: a pipeline arm's ``runs/<pipeline run_id>/<arm>`` is its run folder."""
    shipped = {}
    for name, suffix in (("policy.pt", ".pt"), ("reward_g.pt", ".reward_g.pt")):
        src = run_dir / name
        if src.exists():  # a pipeline arm's run_id "<pipeline>/<arm>" puts its files in a folder per pipeline
            atomic_write_bytes(dest / f"{run_id}{suffix}", src.read_bytes())
            shipped[name.removesuffix(".pt")] = f"policies/{run_id}{suffix}"
    if _is_dac_run(run_dir):
        save_dac_discriminator(run_dir, dest / f"{run_id}{DISC_SUFFIX}")
        shipped["disc"] = f"policies/{run_id}{DISC_SUFFIX}"
    elif (run_dir / "disc.pt").is_file():  # a pipeline's DAC stage made from a published run: its shipped D
        atomic_write_bytes(dest / f"{run_id}{DISC_SUFFIX}", (run_dir / "disc.pt").read_bytes())
        shipped["disc"] = f"policies/{run_id}{DISC_SUFFIX}"
    return shipped


def _is_dac_run(run_dir: Path) -> bool:
    """Whether ``run_dir`` is a DAC run folder with its final checkpoint (the discriminator lives there)."""
    try:
        algo = json.loads((run_dir / "config.json").read_text()).get("algo")
    except (OSError, ValueError):
        return False
    return algo == "dac" and (run_dir / "checkpoint.pt").is_file()


def shipped_policy(record: dict[str, Any], results_dir: str | os.PathLike | None = None):
    """The shipped final policy of a published finished run (``load_policy``), or None if none was shipped."""
    rel = (record.get("shipped") or {}).get("policy")
    return None if rel is None else load_policy(Path(results_dir or RESULTS_DIR) / rel)


# ------------------------------------------------------------------------------------------------
# Summaries
# ------------------------------------------------------------------------------------------------


#: How many of a run's last evaluations ``final_table``'s ``*_last`` columns average: the final evaluation
#: of a policy that still changes every update (PPO's especially) is one noisy sample of it.
LAST_EVALS = 5


def _last_evals(record: dict[str, Any], key: str) -> float | None:
    """Mean of ``key`` over the record's last ``LAST_EVALS`` evaluations (None: not evaluated)."""
    values = [v for v in (record.get("curve") or {}).get(key, [])[-LAST_EVALS:] if v is not None]
    return float(np.mean(values)) if values else None


def _mean(values: Iterable[float | None]) -> float | None:
    xs = [v for v in values if v is not None and math.isfinite(v)]
    return float(np.mean(xs)) if xs else None


#: BipedalWalker's last reward of an episode that ends in a fall: a record made before evaluations kept
#: ``fell`` gives its falls by this (``dacairl.evaluate.EvalResult.final_rewards``).
FALL_REWARD = -100.0


def episode_outcomes(evaluation: dict[str, Any] | None, env_id: str) -> dict[str, float | None]:
    """How one evaluation's episodes ended, beside their return (each None where the record does not say):

    | key | meaning |
    |---|---|
    | fall_rate | share of episodes that ended in a fall (``fell``; a BipedalWalker record without it: a last reward of exactly -100) |
    | mean_length | mean episode length in steps |
    | mean_distance | mean distance the body got (``distances``) |
    | course_share | mean share of the course reached (``course_shares``, BipedalWalker) |

    On hardcore terrain a policy that stands without walking scores about -15 to -40 and one that falls at
    the first obstacle -60 to -100, so the return alone cannot tell transfer from standing still. A progress
    record's evaluation holds no episodes, only these keys of its last evaluation (``progress_records``).
    """
    ev = evaluation or {}
    fell = ev.get("fell") or []
    final_rewards = ev.get("final_rewards") or []
    if not fell and final_rewards and env_id.startswith("BipedalWalker"):
        fell = [reward == FALL_REWARD for reward in final_rewards]
    lengths = ev.get("lengths") or []
    return {  # per episode where the record has them; else the summary of a progress record (``_last_outcomes``)
        "fall_rate": float(np.mean(fell)) if fell else ev.get("fall_rate"),
        "mean_length": float(np.mean(lengths)) if lengths else ev.get("mean_length"),
        "mean_distance": _mean(ev["distances"]) if ev.get("distances") else ev.get("mean_distance"),
        "course_share": _mean(ev["course_shares"]) if ev.get("course_shares") else ev.get("course_share"),
    }


def steps_to(record: dict[str, Any], threshold: float, key: str = "eval/return_mean") -> int | None:
    """The first evaluated step whose ``key`` is at least ``threshold`` (None: never, so far)."""
    curve = record.get("curve") or {}
    for step, value in zip(curve.get("step", []), curve.get(key, [])):
        if value is not None and value == value and value >= threshold:
            return int(step)
    return None


def alpha_of(record: dict[str, Any]) -> float | None:
    """The mixing weight alpha of a DAC-regulated AIRL run (None for the other algorithms)."""
    if record["algo"] != "mixed":
        return None
    overrides = dict(tuple(kv) for kv in (record.get("spec") or {}).get("overrides", []))
    if "alpha" in overrides:
        return float(overrides["alpha"])
    return float(((record.get("algorithm") or {}).get("alpha")))


def augmentation_of(record: dict[str, Any]) -> tuple[int, int] | None:
    """(n, m) of a DAC-AIRL pipeline arm's record (None for the other experiments' records)."""
    if record.get("augmented_size") is None:
        return None
    return int(record["expert_size"]), int(record["augmented_size"])


def absorbing_action_of(record: dict[str, Any]) -> str | None:
    """The run's ``absorbing_action`` ('policy' where the record predates the setting, as its runs did);
    None where it has no effect (PPO: no critic bootstraps through the absorbing state)."""
    return dict(compat.record_rules(record)).get("absorbing_action")


def arm_of(record: dict[str, Any]) -> str:
    """A readable name of the record's arm: 'DAC (td3)', 'AIRL (ppo)', 'mixed alpha=0.25 (sac)', and for
    the arms of a DAC-AIRL pipeline its n -> m: 'DAC-AIRL 5k->100k (ppo)', 'AIRL-only 5k->100k (ppo)'. A run
    with a pinned setting (``compat.PINS``) at another value than today's says which
    (``compat.rules_label``): 'DAC (td3, policy action in s_a, s_a rows in the actor loss, DAC loss 0.5 x BCE)'
    for a run of the DAC paper's absorbing-state rule and the earlier DAC loss. Two records of one
    ``final_table`` row have one name, and two rows never do."""
    alpha = alpha_of(record)
    name = ALGO_NAMES.get(record["algo"], record["algo"].upper()) if alpha is None else f"mixed alpha={alpha:g}"
    aug = augmentation_of(record)
    if aug is not None:
        name += f" {augmentation_label(*aug)}"
    return f"{name} ({', '.join((record.get('learner', ''), *compat.rules_label(compat.record_rules(record))))})"


def _arm_order(algo: str, aug: tuple[int, int] | None) -> tuple:
    """Sort key within an environment: by n -> m, then the pipeline's arm order; otherwise by algorithm."""
    return (aug or (0, 0), PIPELINE_ARMS.index(algo) if aug is not None else 0, algo)


def final_table(records: list[dict[str, Any]], threshold: float | None = None) -> list[dict[str, Any]]:
    """One row per (env, algorithm, learner, alpha, n -> m, pinned settings (``compat.record_rules``: the absorbing
    action, ...), finished or not): seeds, steps,
    and the final returns averaged over seeds. Finished and running runs never share a row (an average over both would
    mix budgets); a row of finished runs comes first, and of otherwise equal rows one of today's rules.

    | column | meaning |
    |---|---|
    | arm | readable name of the row's algorithm (and alpha, for DAC-regulated AIRL; n -> m, for a pipeline's arms) |
    | augmentation | (n, m) of a DAC-AIRL pipeline's arm (None for the other experiments) |
    | absorbing_action | the critic target's action in the absorbing state ('zero' or 'policy'; None with PPO): runs of both never share a row |
    | rules | (key, value) of every pinned setting that applies (``compat.record_rules``): runs of two never share a row |
    | seeds | run seeds that went into the row |
    | complete | how many of them finished their budget (all of them, or none) |
    | steps | steps reached (min over the row's runs) and the budget |
    | steps_by_run | run seed -> the steps that run reached |
    | normal_mean | mean over seeds of each run's last normal-terrain evaluation mean |
    | hardcore_mean | the same on the hardcore seeds (None if not evaluated) |
    | hardcore_per_seed | terrain seed -> mean over runs (finished runs only, which keep each episode) |
    | hardcore_per_seed_by_run | terrain seed -> each run's mean there (one value per finished run; for intervals) |
    | hardcore_by_run, normal_by_run | run seed -> that run's last hardcore / normal-terrain evaluation mean |
    | normal_last, hardcore_last | mean over seeds of each run's mean over its last ``LAST_EVALS`` evaluations |
    | normal_last_by_run, hardcore_last_by_run | run seed -> that run's mean over its last ``LAST_EVALS`` evaluations |
    | hardcore_outcomes_by_run, normal_outcomes_by_run | run seed -> ``episode_outcomes`` of its last evaluation |
    | steps_to_threshold | per run seed: first step with eval mean >= ``threshold`` (if given) |
    """
    groups: dict[tuple, list[dict[str, Any]]] = {}
    for r in records:
        groups.setdefault((r["env_id"], r["algo"], r.get("learner", ""), alpha_of(r), augmentation_of(r),
                           compat.record_rules(r), bool(r.get("complete", True))), []).append(r)
    rows = []
    for (env_id, algo, learner, alpha, aug, rules, _), recs in groups.items():
        absorbing_action = dict(rules).get("absorbing_action")
        recs = sorted(recs, key=lambda r: r["seed"])
        per_seed: dict[str, list[float]] = {}
        per_seed_by_run: dict[str, list[float]] = {}
        for r in recs:
            hc = r.get("final_hardcore_eval") or {}
            this_run: dict[str, list[float]] = {}
            for terrain_seed, ret in zip(hc.get("seeds") or [], hc.get("returns") or []):
                per_seed.setdefault(str(terrain_seed), []).append(ret)
                this_run.setdefault(str(terrain_seed), []).append(ret)
            for terrain_seed, rets in this_run.items():
                per_seed_by_run.setdefault(terrain_seed, []).append(float(np.mean(rets)))
        rows.append({
            "env_id": env_id, "algo": algo, "learner": learner, "alpha": alpha, "augmentation": aug,
            "absorbing_action": absorbing_action, "rules": rules, "arm": arm_of(recs[0]),
            "seeds": [r["seed"] for r in recs],
            "complete": sum(bool(r.get("complete", True)) for r in recs),
            "steps": min(r["steps"] for r in recs),
            "steps_by_run": {r["seed"]: r["steps"] for r in recs},
            "target_steps": max(r.get("target_steps", r["steps"]) or r["steps"] for r in recs),
            "normal_mean": _mean((r.get("final_eval") or {}).get("mean") for r in recs),
            "hardcore_mean": _mean((r.get("final_hardcore_eval") or {}).get("mean") for r in recs),
            "hardcore_per_seed": {k: float(np.mean(v)) for k, v in per_seed.items()},
            "hardcore_per_seed_by_run": per_seed_by_run,
            "hardcore_by_run": {r["seed"]: (r.get("final_hardcore_eval") or {}).get("mean") for r in recs},
            "normal_by_run": {r["seed"]: (r.get("final_eval") or {}).get("mean") for r in recs},
            "normal_last": _mean(_last_evals(r, "eval/return_mean") for r in recs),
            "hardcore_last": _mean(_last_evals(r, "eval/hardcore_return_mean") for r in recs),
            "normal_last_by_run": {r["seed"]: _last_evals(r, "eval/return_mean") for r in recs},
            "hardcore_last_by_run": {r["seed"]: _last_evals(r, "eval/hardcore_return_mean") for r in recs},
            "hardcore_outcomes_by_run": {r["seed"]: episode_outcomes(r.get("final_hardcore_eval"), env_id)
                                         for r in recs},
            "normal_outcomes_by_run": {r["seed"]: episode_outcomes(r.get("final_eval"), env_id) for r in recs},
            "steps_to_threshold": None if threshold is None else {r["seed"]: steps_to(r, threshold) for r in recs},
        })
    return sorted(rows, key=lambda row: (row["env_id"], *_arm_order(row["algo"], row["augmentation"]),
                                         row["alpha"] or 0.0, row["absorbing_action"] == compat.ABSORBING_ACTION_BEFORE,
                                         row["complete"] == 0, bool(compat.rules_label(row["rules"]))))

