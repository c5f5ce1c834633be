"""The results explorer: every shipped grid point of every experiment, redrawn in well under a second.

Training a grid point of the paper's experiments takes hours, so the widgets that move alpha, the data
sizes or the seed do not train: ``explorer()`` reads the published records (``dacairl.lab.results``) and
the filmstrips precomputed from the shipped policies, and redraws on every change::

    from dacairl.ui.explorer import explorer
    explorer()            # dropdowns: experiment, size, environment, alpha, n, m, seed; terrain toggle

A **grid point** is what the dropdowns select: (experiment, size, environment, alpha, expert size n,
augmented size m, seed). It shows the learning curves of every published run there (every arm: DAC and
AIRL for domain-shift, DAC / DAC-AIRL / AIRL-only for a pipeline), a table of their final returns beside
the paper's number where the paper prints one (``TABLE1``, ``TABLE2``; otherwise the paper's claim in
words), and a filmstrip of each run's shipped policy on hardcore terrain seed 42. A run of the current
grid that is not published (or still training) is named with the exact ``python -m dacairl sweep``
command that runs it; a record of a run from before a preset changed (e.g. DAC with the actor's action
in the absorbing state) is still shown, labelled as such.

The filmstrips are made by ``dacairl.ui.filmstrips`` (``python -m dacairl frames``).
"""

from __future__ import annotations

import html
import io
import os
import shlex
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

import ipywidgets as widgets
import numpy as np
from matplotlib.figure import Figure

from dacairl.envs import HARDCORE_SEEDS, env_info
from dacairl.lab.experiments import (EXPERIMENTS, SIZES, TABLE1, TABLE2, PipelineSpec, Spec, augmentation_label,
                                     variant_text)
from dacairl.lab.records import read_records
from dacairl.lab.results import RESULTS_DIR, alpha_of, arm_of, results_path, stand_in_records, twin_run_id
from dacairl.ui.filmstrips import FILMSTRIP_COMMAND, file_sha256, frames_path, read_filmstrip
from dacairl.ui.plots import record_curves

#: The two terrains a BipedalWalker run is evaluated on.
TERRAINS: tuple[str, ...] = ("normal", "hardcore")
#: The record's curve column and final evaluation of each terrain.
CURVE_KEYS: dict[str, str] = {"normal": "eval/return_mean", "hardcore": "eval/hardcore_return_mean"}
FINAL_KEYS: dict[str, str] = {"normal": "final_eval", "hardcore": "final_hardcore_eval"}
#: How many of a run's last evaluations the table's "last" column averages (as ``final_table``).
LAST_EVALS = 5

#: (experiment, size, env_id, alpha, n, m, seed): what the explorer's dropdowns select.
Point = tuple[str, str, str, "float | None", int, "int | None", int]


# ------------------------------------------------------------------------------------------------
# Grid points: the published records and the current grids
# ------------------------------------------------------------------------------------------------


def _spec_alpha(spec: Spec) -> float | None:
    return None if isinstance(spec, PipelineSpec) or spec.algo != "mixed" else float(spec.algorithm_config().alpha)


def spec_point(spec: Spec) -> Point:
    """The grid point of a run spec."""
    m = spec.augmented_size if isinstance(spec, PipelineSpec) else None
    return (spec.experiment, spec.size, spec.env_id, _spec_alpha(spec), spec.expert_size, m, spec.seed)


def record_point(record: dict[str, Any]) -> Point:
    """The grid point of a published record (a pipeline's three arms share one)."""
    m = record.get("augmented_size")
    return (record["experiment"], record["size"], record["env_id"], alpha_of(record), int(record["expert_size"]),
            None if m is None else int(m), int(record["seed"]))


def sweep_command(spec: Spec, out: str | None = None) -> str:
    """The ``python -m dacairl sweep`` command that runs ``spec`` and nothing else of its grid."""
    experiment = EXPERIMENTS[spec.experiment]
    parts = ["python -m dacairl sweep", spec.experiment, "--size", spec.size]
    if len(experiment.envs) > 1:
        parts += ["--env", spec.env_id]
    if len({algo for algo, _ in experiment.algos}) > 1:
        parts += ["--algo", spec.algo]
    parts += ["--seed", str(spec.seed)]
    alpha = _spec_alpha(spec)
    if alpha is not None:
        parts += ["--alpha", f"{alpha:g}"]
    elif len(experiment.variants) > 1:
        parts += ["--variant", shlex.quote(variant_text(experiment.variant_of(spec)))]
    if isinstance(spec, PipelineSpec):
        parts += ["--augmentation", f"'{augmentation_label(spec.expert_size, spec.augmented_size)}'"]
    parts += ["--out", out or f"runs/sweeps/{spec.experiment}-{spec.size}"]
    return " ".join(parts)


def publish_command(spec: Spec, out: str | None = None) -> str:
    """The command that ships the sweep folder's records to ``assets/results/`` (where the explorer reads)."""
    return f"python -m dacairl results publish {out or f'runs/sweeps/{spec.experiment}-{spec.size}'}"


@dataclass
class PointView:
    """What the explorer shows at one grid point."""

    records: list[dict[str, Any]]
    """Published records there (finished runs and progress records), arms in the order of ``arm_of``."""
    missing: list[Spec]
    """Runs of the current grid there whose records are not all published."""
    running: list[Spec]
    """Runs of the current grid there that are published only as progress records (still training)."""


class ResultsIndex:
    """The published records of ``results_dir`` and the current grids, keyed by grid point.

    Records are read once per (experiment, size) and grids expanded once, so a redraw only looks up.
    """

    def __init__(self, results_dir: str | os.PathLike | None = None):
        self.results_dir = Path(results_dir or RESULTS_DIR)
        self._records: dict[tuple[str, str], list[dict[str, Any]]] = {}
        self._grids: dict[tuple[str, str], list[tuple[Point, Spec]]] = {}

    def records(self, experiment: str, size: str) -> list[dict[str, Any]]:
        """The experiment's published records, and the stand-ins that count as its runs in the results tables
        (``results.stand_in_records``, e.g. airl-tuning's runs of today's AIRL default at domain-shift's points),
        placed at their points there: ``stand_in`` names the experiment and run id they were published under."""
        key = (experiment, size)
        if key not in self._records:
            own = read_records(results_path(experiment, size, self.results_dir))
            twins = [{**r, "experiment": experiment, "stand_in": {"experiment": r["experiment"], "run_id": r["run_id"],
                                                                  "twin_run_id": twin_run_id(r, experiment)}}
                     for r in stand_in_records(experiment, size, self.results_dir)]
            self._records[key] = own + twins
        return self._records[key]

    def grid(self, experiment: str, size: str) -> list[tuple[Point, Spec]]:
        key = (experiment, size)
        if key not in self._grids:
            self._grids[key] = [(spec_point(s), s) for s in EXPERIMENTS[experiment].grid(size)]
        return self._grids[key]

    def points(self, experiment: str, size: str) -> list[Point]:
        """Every grid point of the current grid and of the published records, sorted."""
        found = {p for p, _ in self.grid(experiment, size)} | {record_point(r) for r in self.records(experiment, size)}
        return sorted(found, key=lambda p: (p[2], -1.0 if p[3] is None else p[3], p[4], p[5] or 0, p[6]))

    def view(self, point: Point) -> PointView:
        records = [r for r in self.records(*point[:2]) if record_point(r) == point]
        by_id = {(r.get("stand_in") or {}).get("twin_run_id", r["run_id"]): r for r in records}
        missing, running = [], []
        for p, spec in self.grid(*point[:2]):
            if p != point:
                continue
            recs = [by_id.get(i) for i in spec.record_ids]
            if any(r is None for r in recs):
                missing.append(spec)
            elif not all(r.get("complete", True) for r in recs):
                running.append(spec)
        records.sort(key=lambda r: (arm_of(r), r["run_id"]))
        return PointView(records, missing, running)


# ------------------------------------------------------------------------------------------------
# What a redraw draws
# ------------------------------------------------------------------------------------------------


def paper_number(record: dict[str, Any], terrain: str) -> tuple[float, str] | None:
    """The paper's printed number for this record's arm on ``terrain`` and where it is printed (None: none)."""
    if terrain != "hardcore":
        return None
    if record["experiment"] == "domain-shift" and record["algo"] in TABLE1["average"]:
        return TABLE1["average"][record["algo"]], f"{TABLE1['source']} average, 600k steps"
    if record["experiment"] == "augmentation-hardcore" and record.get("augmented_size") is not None:
        label = augmentation_label(int(record["expert_size"]), int(record["augmented_size"]))
        value = TABLE2["per_augmentation"].get(record["algo"], {}).get(label)
        if value is not None:
            return value, f"{TABLE2['source']} {label}, 600k steps"
    return None


def _fmt(x: float | None) -> str:
    return "–" if x is None else f"{x:.1f}"


def _last_mean(record: dict[str, Any], key: str) -> float | None:
    values = [v for v in (record.get("curve") or {}).get(key, [])[-LAST_EVALS:] if v is not None]
    return float(np.mean(values)) if values else None


def returns_table(records: Sequence[dict[str, Any]], terrain: str) -> str:
    """HTML: one row per record, its final return on ``terrain`` beside the paper's number, and for the
    hardcore terrain its return on each terrain seed (with Table 1's per-seed number for domain-shift)."""
    head = ["arm", "seed", "steps", f"final {terrain}", f"mean of last {LAST_EVALS} evals", "paper"]
    seeds = [str(s) for s in HARDCORE_SEEDS] if terrain == "hardcore" else []
    rows = []
    for r in records:
        final = (r.get(FINAL_KEYS[terrain]) or {})
        paper = paper_number(r, terrain)
        per_seed = dict(zip(map(str, final.get("seeds") or []), final.get("returns") or []))
        table1 = TABLE1["per_seed"].get(r["algo"], {}) if r["experiment"] == "domain-shift" else {}
        steps = f"{r['steps'] // 1000}k" + ("" if r.get("complete", True) else
                                            f" of {(r.get('target_steps') or r['steps']) // 1000}k, running")
        cells = [arm_of(r), str(r["seed"]), steps, _fmt(final.get("mean")), _fmt(_last_mean(r, CURVE_KEYS[terrain])),
                 "–" if paper is None else f"{paper[0]:g} ({paper[1]})"]
        cells += [_fmt(per_seed.get(s)) + (f" (paper {table1[s]:g})" if s in table1 else "") for s in seeds]
        rows.append(cells)
    head += [f"terrain seed {s}" for s in seeds]
    cell = "<td style='padding:1px 8px'>{}</td>"
    body = "".join("<tr>" + "".join(cell.format(html.escape(c)) for c in row) + "</tr>" for row in rows)
    return ("<table style='font-size:12px'><tr>" + "".join(f"<th style='padding:1px 8px'>{html.escape(h)}</th>"
                                                            for h in head) + f"</tr>{body}</table>")


def curves_png(records: Sequence[dict[str, Any]], terrain: str, title: str) -> bytes:
    """The learning curves of ``records`` on ``terrain`` (``record_curves``) with the paper's numbers as lines,
    as PNG (a bare ``Figure``: no pyplot state)."""
    fig = Figure(figsize=(9, 3.6))
    ax = fig.subplots()
    lines = {}
    for r in records:
        paper = paper_number(r, terrain)
        if paper is not None:
            lines[f"paper {arm_of(r).split(' (')[0]} ({paper[1].split(',')[0]})"] = paper[0]
    if records:
        record_curves(records, key=CURVE_KEYS[terrain], ax=ax, lines=lines)
    else:
        ax.text(0.5, 0.5, "no published run at this grid point", ha="center", va="center", transform=ax.transAxes)
        ax.set_xlabel("environment steps")
    ax.set_ylabel(f"{terrain} return (evaluation)")
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=72)
    return buf.getvalue()


def filmstrip_caption(record: dict[str, Any], results_dir: str | os.PathLike | None = None
                      ) -> tuple[bytes | None, str]:
    """The record's filmstrip PNG (None: none yet) and a one-line caption: its episode, or why it is missing."""
    root = Path(results_dir or RESULTS_DIR)
    rel = (record.get("shipped") or {}).get("policy")
    if rel is None:
        why = "still training" if not record.get("complete", True) else "no policy was shipped with this record"
        return None, f"{arm_of(record)}, seed {record['seed']}: no filmstrip ({why})" + _stand_in_text(record)
    path = frames_path(record["run_id"], root)
    if not path.exists():
        return None, (f"{arm_of(record)}, seed {record['seed']}: no filmstrip yet; make it with {FILMSTRIP_COMMAND}"
                      + _stand_in_text(record))
    data, text = read_filmstrip(path)
    stale = text.get("policy_sha256") != file_sha256(root / rel)
    caption = (f"{arm_of(record)}, seed {record['seed']}: {text.get('terrain')} terrain seed {text.get('seed')}, "
               f"return {text.get('return')}, {text.get('length')} steps ({text.get('ending')}); "
               f"frames at steps {text.get('frame_steps', '').replace(' ', ', ')}")
    evaluated = record.get("final_hardcore_eval") if text.get("terrain") == "hardcore" else None
    seeds = [str(x) for x in (evaluated or {}).get("seeds") or []]
    if text.get("seed") in seeds and (evaluated or {}).get("returns"):
        i = seeds.index(text["seed"])
        caption += (f". The record's evaluation of this terrain seed: return {evaluated['returns'][i]:.1f}"
                    + (f", {evaluated['lengths'][i]} steps" if evaluated.get("lengths") else "")
                    + " (it steps the policy in a batch of episodes, whose float rounding a chaotic simulator "
                      "may amplify)")
    if stale:
        caption += f". STALE: the policy was published again since; refilm it with {FILMSTRIP_COMMAND}"
    return data, caption + _stand_in_text(record)


def _stand_in_text(record: dict[str, Any]) -> str:
    """'' for a run of the point's own experiment; for a stand-in, whose run it is and why it counts."""
    source = record.get("stand_in")
    if not source:
        return ""
    return (f" ({source['experiment']}'s run {source['run_id']}, which trains exactly as this point's run does now; "
            f"the results tables count it here too)")


def missing_html(view: PointView) -> str:
    """HTML naming each run of the grid point that is not published (or still training) with its commands."""
    parts = []
    for spec, state in [(s, "not run (no published record)") for s in view.missing] + \
                       [(s, "still training (a progress record)") for s in view.running]:
        parts.append(f"<div><b>{html.escape(spec.run_id)}</b>: {state}. Run (or resume) it, then publish:"
                     f"<pre style='margin:2px 0'>{html.escape(sweep_command(spec))}\n"
                     f"{html.escape(publish_command(spec))}</pre></div>")
    return "".join(parts)


# ------------------------------------------------------------------------------------------------
# The widget
# ------------------------------------------------------------------------------------------------


def _options(values: Iterable, fmt: Callable[[Any], str]) -> list[tuple[str, Any]]:
    return [(fmt(v), v) for v in dict.fromkeys(values)]


class Explorer(widgets.VBox):
    """The results explorer (``explorer()``): dropdowns over grid points, a terrain toggle, and the redrawn view.

    Each change of a dropdown or the terrain redraws once (``redraw``); ``last_redraw_s`` is how long the last
    redraw took (``last_redraw_cpu_s``: its CPU time). The dropdowns cascade: experiment and size list the environments, each environment its
    alphas, each alpha its expert sizes n, each n its augmented sizes m, each m its seeds, so every
    selection is a grid point. Tests drive it by setting ``.value`` of the ``controls``.
    """

    def __init__(self, results_dir: str | os.PathLike | None = None, experiment: str = "domain-shift",
                 size: str = "paper"):
        self.index = ResultsIndex(results_dir)
        layout = widgets.Layout(width="auto")
        self.controls = {
            "experiment": widgets.Dropdown(options=list(EXPERIMENTS), value=experiment, description="experiment"),
            "size": widgets.Dropdown(options=list(SIZES), value=size, description="size"),
            "env": widgets.Dropdown(description="env", layout=layout),
            "alpha": widgets.Dropdown(description="alpha"),
            "n": widgets.Dropdown(description="expert n"),
            "m": widgets.Dropdown(description="augmented m", style={"description_width": "initial"}),
            "seed": widgets.Dropdown(description="seed"),
            "terrain": widgets.ToggleButtons(options=list(TERRAINS), value="hardcore", description="terrain",
                                              style={"description_width": "initial"}),
        }
        self.header = widgets.HTML()
        self.figure = widgets.Image(format="png")
        self.table = widgets.HTML()
        self.missing = widgets.HTML()
        self.frames = widgets.VBox()
        self.error = widgets.HTML()
        self.last_redraw_s: float | None = None
        #: CPU time of this process in the last redraw (what it takes on an idle machine).
        self.last_redraw_cpu_s: float | None = None
        self._cascading = self._selecting = False
        rows = [widgets.HBox([self.controls[k] for k in ("experiment", "size", "env", "terrain")],
                             layout=widgets.Layout(flex_flow="row wrap")),
                widgets.HBox([self.controls[k] for k in ("alpha", "n", "m", "seed")],
                             layout=widgets.Layout(flex_flow="row wrap"))]
        super().__init__(rows + [self.header, self.figure, self.table, self.missing, self.frames, self.error])
        for name, control in self.controls.items():
            control.observe(lambda change, name=name: self._changed(name), names="value")
        self._cascade("experiment")
        self.redraw()

    # ---- selection ----------------------------------------------------------------------------------

    #: The cascade order: a change at one level refills the options of the levels after it.
    LEVELS = ("experiment", "size", "env", "alpha", "n", "m", "seed")

    def point(self) -> Point:
        v = {k: self.controls[k].value for k in self.LEVELS}
        return (v["experiment"], v["size"], v["env"], v["alpha"], v["n"], v["m"], v["seed"])

    def _cascade(self, changed: str) -> None:
        """Refill the options of every level after ``changed``, keeping each value that is still valid."""
        self._cascading = True
        try:
            points = self.index.points(self.controls["experiment"].value, self.controls["size"].value)
            fmt = {"env": str, "alpha": lambda a: "–" if a is None else f"{a:g}",
                   "n": lambda n: f"{n:,}", "m": lambda m: "–" if m is None else f"{m:,}", "seed": str}
            for depth, level in enumerate(self.LEVELS[2:], start=2):
                if self.LEVELS.index(changed) >= depth:
                    points = [p for p in points if p[depth] == self.controls[level].value]
                    continue
                control = self.controls[level]
                options = _options((p[depth] for p in points), fmt[level])
                values = [v for _, v in options]
                keep = control.value if control.value in values else (values[0] if values else None)
                control.options = options
                control.value = keep
                control.disabled = len(options) <= 1
                points = [p for p in points if p[depth] == keep]
        finally:
            self._cascading = False

    def _changed(self, name: str) -> None:
        if self._cascading:
            return
        if name != "terrain":
            self._cascade(name)
        if not self._selecting:
            self.redraw()

    def show(self, point: Point, terrain: str | None = None) -> None:
        """Select ``point`` (a grid point, e.g. ``record_point(record)``) level by level, and ``terrain``."""
        self._selecting = True  # one redraw at the end, not one per level
        try:
            for level, value in zip(self.LEVELS, point):
                if self.controls[level].value != value:
                    self.controls[level].value = value
            if terrain is not None:
                self.controls["terrain"].value = terrain
        finally:
            self._selecting = False
        self.redraw()
        if self.point() != tuple(point):
            raise ValueError(f"{point} is not a grid point of {point[0]} ({point[1]}) nor of its published records")

    # ---- drawing ------------------------------------------------------------------------------------

    def redraw(self) -> None:
        """Draw the selected grid point: curves, the returns table, missing runs' commands, filmstrips."""
        t0, cpu0 = time.perf_counter(), time.process_time()
        try:
            self._draw()
            self.error.value = ""
        except Exception as exc:  # shown in the widget, not lost in the kernel log
            self.error.value = f"<span style='color:#b00'>{html.escape(type(exc).__name__)}: {html.escape(str(exc))}</span>"
        self.last_redraw_s = time.perf_counter() - t0
        self.last_redraw_cpu_s = time.process_time() - cpu0

    def _draw(self) -> None:
        point = self.point()
        experiment, size, env_id, alpha, n, m, seed = point
        terrain = self.controls["terrain"].value
        spec = EXPERIMENTS[experiment]
        view = self.index.view(point)
        where = f"{experiment} ({size}), {env_id}" + ("" if alpha is None else f", alpha {alpha:g}")
        where += f", n {n:,}" if m is None else f", {augmentation_label(n, m)}"
        where += f", seed {seed}"
        note = ""
        if terrain == "hardcore" and not env_info(env_id).has_hardcore:
            note = f" {env_id} has no hardcore terrain: its runs are evaluated on normal terrain only."
        elif terrain == "hardcore" and not spec.eval_hardcore:
            note = " This experiment evaluates on normal terrain only (no hardcore curve)."
        self.header.value = (f"<b>{html.escape(where)}</b><br><i>{html.escape(spec.paper)}, the paper: "
                             f"{html.escape(spec.paper_claim)}.</i>{html.escape(note)}")
        self.figure.value = curves_png(view.records, terrain, f"{where}: {terrain} terrain")
        self.table.value = returns_table(view.records, terrain) if view.records else (
            "<i>No published run at this grid point.</i>")
        self.missing.value = missing_html(view)
        children = []
        for record in view.records:
            data, caption = filmstrip_caption(record, self.index.results_dir)
            children.append(widgets.HTML(f"<small>{html.escape(caption)}</small>"))
            if data is not None:
                children.append(widgets.Image(value=data, format="png"))
        self.frames.children = children


def explorer(results_dir: str | os.PathLike | None = None, experiment: str = "domain-shift",
             size: str = "paper") -> Explorer:
    """The results explorer over ``results_dir`` (default ``assets/results/``), opened at ``experiment`` / ``size``."""
    return Explorer(results_dir, experiment, size)


__all__ = ["Explorer", "ResultsIndex", "PointView", "explorer", "sweep_command", "publish_command", "paper_number",
           "returns_table", "curves_png", "record_point", "spec_point", "TERRAINS"]
