"""Records: one JSON line per finished run, what a sweep appends to its ``records.jsonl`` and what
``dacairl.lab.results`` publishes to ``assets/results/``.

A record holds a run's spec, config, provenance, final evaluations and learning curve (``make_record``;
a DAC-AIRL pipeline has one per compared arm, ``make_pipeline_records``). A records file is append-only
(``append_record``: flushed and fsynced); a crash can at worst leave a truncated last line, which
``read_records`` skips.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

from dacairl.io import provenance, read_metrics, read_records
from dacairl.lab.experiments import ALGO_NAMES, PipelineSpec, RunSpec, TransferSpec
from dacairl.lab.pipeline import STAGES, marker_path
from dacairl.learners.run import OUTCOME_COLUMNS

#: Version of the record format written to ``records.jsonl``.
RECORD_VERSION = 1
RECORDS_FILE = "records.jsonl"
#: Columns of a run's metrics.csv that make up a record's learning curve (rows with an evaluation).
#: ``charts/episodic_return`` is the training episodes' return (the exploring policy) beside the
#: deterministic evaluation: for PPO the two can differ by hundreds.
CURVE_COLUMNS: tuple[str, ...] = (
    "eval/return_mean", "eval/return_std", "eval/hardcore_return_mean", "charts/episodic_return", "time/wall_s",
    # how each evaluation's episodes ended: returns alone hide standing vs falling
    *(f"eval/{terrain}{column}" for terrain in ("", "hardcore_") for column in OUTCOME_COLUMNS))


def finite(x: Any) -> Any:
    """NaN/inf as None, recursively: records are strict JSON."""
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: finite(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [finite(v) for v in x]
    return x


def append_record(path: str | os.PathLike, record: dict[str, Any]) -> None:
    """Append one record as a JSON line, flushed and fsynced; a partial last line is first terminated."""
    path = Path(path)
    line = json.dumps(finite(record), allow_nan=False, separators=(",", ":"), default=str) + "\n"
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


def curve(metrics_path: Path) -> dict[str, list]:
    """Rows of metrics.csv with an evaluation: step and ``CURVE_COLUMNS`` (absent columns are left out)."""
    if not metrics_path.exists():
        return {"step": []}
    cols = read_metrics(metrics_path)
    evals = [i for i, v in enumerate(cols.get("eval/return_mean", [])) if v == v]
    out: dict[str, list] = {"step": [int(cols["step"][i]) for i in evals]}
    for name in CURVE_COLUMNS:
        if name in cols:
            out[name] = [cols[name][i] for i in evals]
    return out


def _train_commit(config: dict[str, Any], result: dict[str, Any]) -> str | None:
    """The commit whose code trained the run: config.json's, written when training started (a process runs
    the code it imported then; result.json's is the commit checked out when it ended). A resumed run
    lists every commit it ran under, e.g. 'abc123 (resumed under def456)'."""
    start = (config.get("provenance") or {}).get("commit")
    if start is None:
        return (result.get("provenance") or {}).get("commit")
    later = [c for r in config.get("resumed") or [] if (c := (r.get("provenance") or {}).get("commit")) != start]
    return start if not later else f"{start} (resumed under {', '.join(dict.fromkeys(later))})"


def make_record(spec: RunSpec | TransferSpec, run_dir: str | os.PathLike, out_dir: str | os.PathLike | None = None,
                dataset_path: str | os.PathLike | None = None) -> dict[str, Any]:
    """The record of a finished run folder: its spec, config, provenance, final evaluations and curve; a
    reward-transfer run's also holds ``transfer`` (config.json's: source, reward_path, absorbing_reward)."""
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
    return finite({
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
        "curve": curve(run_dir / "metrics.csv"),
        "run_dir": rel(run_dir),
        "policy": rel(run_dir / "policy.pt"),
        "reward_g": rel(run_dir / "reward_g.pt") if (run_dir / "reward_g.pt").exists() else None,
        **({"transfer": config.get("transfer")} if isinstance(spec, TransferSpec) else {}),
    })


def make_pipeline_records(spec: PipelineSpec, run_dir: str | os.PathLike,
                          out_dir: str | os.PathLike | None = None) -> list[dict[str, Any]]:
    """The records of a finished pipeline folder, one per compared arm (``PIPELINE_ARMS``, in that order).

    Each has a training run's record fields, from the arm's run folder (config, steps, wall time, curve
    of its metrics.csv, policy) and from the pipeline's final evaluation (evaluation.json: ``final_eval``
    on normal terrain, ``final_hardcore_eval`` on the hardcore seeds), plus the arm's identity from
    ``PipelineSpec.arms()`` (``augmented_size``, ``data``, ``data_size``, ``pipeline_run_id``, ...).
    """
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
        records.append(finite({
            "record_version": RECORD_VERSION, **arm, "complete": True,
            "algorithm": config.get("algorithm"), "learner_config": config.get("learner"), "run": config.get("run"),
            "expert": {**(config.get("expert") or {}), "dataset": rel(run_dir / arm["data"])},
            "commit": prov["commit"], "versions": prov["versions"], "machine": prov["machine"],
            "train_commit": _train_commit(config, result), "time_utc": prov["time_utc"],
            "steps": result["steps"], "wall_time_s": result["wall_time_s"], "stage_wall_time_s": stage_wall,
            "final_eval": ev["normal"], "final_hardcore_eval": ev["hardcore"],
            "best_eval_mean": result.get("best_eval_mean"),
            "curve": curve(arm_dir / "metrics.csv"),
            "run_dir": rel(arm_dir), "pipeline_dir": rel(run_dir),
            "policy": rel(arm_dir / "policy.pt"),
            "reward_g": rel(arm_dir / "reward_g.pt") if (arm_dir / "reward_g.pt").exists() else None,
        }))
    return records


__all__ = ["CURVE_COLUMNS", "RECORDS_FILE", "RECORD_VERSION", "append_record", "curve", "finite", "make_pipeline_records",
           "make_record", "read_records"]
