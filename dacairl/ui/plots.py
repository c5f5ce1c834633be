"""Figures for the notebooks and the README (matplotlib, fixed sizes, no global style changes)."""

from __future__ import annotations

import textwrap
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from dacairl.envs import filmstrip
from dacairl.io import read_metrics
from dacairl.lab.experiments import PIPELINE_ARMS, augmentation_label
from dacairl.lab.pipeline import ARMS, PipelineConfig
from dacairl.lab.results import arm_of, augmentation_of


def _plt():
    import matplotlib.pyplot as plt

    return plt


def learning_curve(
    runs: Mapping[str, Mapping[str, Sequence[float]]],
    key: str = "eval/return_mean",
    ax=None,
    title: str | None = None,
    solve_line: float | None = None,
    xlabel: str = "environment steps",
):
    """Plot ``key`` against ``step`` for each named run (columns as from ``dacairl.io.read_metrics``)."""
    plt = _plt()
    if ax is None:
        _, ax = plt.subplots(figsize=(7, 4))
    for name, cols in runs.items():
        steps = np.asarray(cols["step"], dtype=float)
        values = np.asarray(cols.get(key, [np.nan] * len(steps)), dtype=float)
        ok = np.isfinite(values)
        ax.plot(steps[ok], values[ok], marker="o", markersize=3, label=name)
    if solve_line is not None:
        ax.axhline(solve_line, color="gray", linestyle="--", linewidth=1, label=f"{solve_line:g}")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(key)
    if title:
        ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    return ax


def record_curves(
    records: Sequence[Mapping],
    key: str = "eval/return_mean",
    ax=None,
    title: str | None = None,
    lines: Mapping[str, float] | None = None,
    xlabel: str = "environment steps",
):
    """Learning curves of published run records (``dacairl.lab.results``): one colour per arm (algorithm, and alpha for the mixed one), one line per seed.

    Every seed is drawn (no mean band): with the few seeds a CPU allows, the spread is the result.
    A run still training is drawn dashed and labelled with the steps it has reached. ``lines`` adds
    labelled horizontal references, e.g. ``{"expert": 307.9, "paper AIRL (Table 1)": -56.6}``.
    """
    plt = _plt()
    if ax is None:
        _, ax = plt.subplots(figsize=(7, 4))
    arms = sorted({arm_of(r) for r in records})
    for i, arm in enumerate(arms):
        for r in sorted((r for r in records if arm_of(r) == arm), key=lambda r: r["seed"]):
            steps = np.asarray(r["curve"]["step"], dtype=float)
            values = np.asarray([np.nan if v is None else v for v in r["curve"].get(key, [np.nan] * len(steps))],
                                dtype=float)
            ok = np.isfinite(values)
            label = f"{arm} seed {r['seed']}"
            running = not r.get("complete", True)
            if running:
                label += f", running: {r['steps'] // 1000}k of {r['target_steps'] // 1000}k"
            ax.plot(steps[ok], values[ok], color=f"C{i}", linestyle="--" if running else "-", marker="o",
                    markersize=2, linewidth=1.2, label=label)
    for j, (name, y) in enumerate((lines or {}).items()):
        ax.axhline(y, color="gray", linestyle=(":", "-.", "--")[j % 3], linewidth=1, label=f"{name}: {y:g}")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(key)
    if title:
        ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=7)
    return ax


def record_panels(
    records: Sequence[Mapping],
    panel_of: Callable[[Mapping], object],
    key: str = "eval/return_mean",
    title: str | None = None,
    lines: Mapping[str, float] | None = None,
    panel_title: Callable[[object], str] = str,
):
    """``record_curves`` in one panel per value of ``panel_of(record)`` (sorted), side by side, one y scale.

    For a sweep with several seeds per setting, e.g. ``panel_of=results.alpha_of`` and
    ``panel_title=lambda a: f"alpha {a:g}"``: ten curves on one axis hide which seed is which alpha.
    Returns the array of axes.
    """
    values = sorted({panel_of(r) for r in records})
    if not values:
        raise ValueError("record_panels needs at least one record")
    plt = _plt()
    fig, axes = plt.subplots(1, len(values), figsize=(3.0 * len(values) + 1.0, 3.6), sharey=True, squeeze=False,
                             layout="constrained")  # long legend labels (a run's old settings) fit without warnings
    for ax, value in zip(axes[0], values):
        record_curves([r for r in records if panel_of(r) == value], key=key, ax=ax, title=panel_title(value),
                      lines=lines)
        handles, labels = ax.get_legend_handles_labels()  # a run's old settings make long labels: wrap them
        ax.legend(handles, [textwrap.fill(label, 34) for label in labels], loc="best", fontsize=6)
        if ax is not axes[0][0]:
            ax.set_ylabel("")
    if title:
        fig.suptitle(title)
    return axes[0]


def return_bars(
    groups: Mapping[str, Sequence[float]],
    ax=None,
    title: str | None = None,
    ylabel: str = "episode return",
    reference: float | None = None,
):
    """One bar per group (mean) with its episodes as dots: spread matters as much as the mean here."""
    plt = _plt()
    if ax is None:
        _, ax = plt.subplots(figsize=(6, 3.5))
    names = list(groups)
    for i, name in enumerate(names):
        values = np.asarray(groups[name], dtype=float)
        ax.bar(i, values.mean(), color=f"C{i}", alpha=0.6)
        jitter = np.linspace(-0.15, 0.15, len(values)) if len(values) > 1 else np.zeros(1)
        ax.scatter(i + jitter, values, color=f"C{i}", s=12, zorder=3)
    if reference is not None:
        ax.axhline(reference, color="gray", linestyle="--", linewidth=1)
    ax.axhline(0, color="black", linewidth=0.5)
    ax.set_xticks(range(len(names)), names)
    ax.set_ylabel(ylabel)
    if title:
        ax.set_title(title)
    ax.grid(axis="y", alpha=0.3)
    return ax


def augmentation_bars(
    records: Sequence[Mapping],
    key: str = "hardcore_mean",
    paper: Mapping[tuple[int, int], tuple[float, float]] | None = None,
    ax=None,
    title: str | None = None,
):
    """Final return of each arm of DAC-AIRL pipeline records (``dacairl.lab.results``) per scale n -> m: one bar
    per arm (DAC, DAC-AIRL, AIRL-only; the mean over seeds), each seed a dot, and the paper's DAC-AIRL and
    AIRL-only values (``paper``: (n, m) -> (DAC-AIRL, AIRL-only), as ``dacairl.lab.pipeline.PAPER_TABLE2``) as
    black ticks. ``key``: 'hardcore_mean' (Table 2) or 'normal_mean' (Fig. 8)."""
    finals = {"hardcore_mean": "final_hardcore_eval", "normal_mean": "final_eval"}
    if key not in finals:
        raise ValueError(f"key must be one of {', '.join(finals)}, got {key!r}")
    final = finals[key]
    plt = _plt()
    if ax is None:
        _, ax = plt.subplots(figsize=(7, 3.8))
    pairs = sorted({augmentation_of(r) for r in records} - {None})
    width = 0.8 / len(PIPELINE_ARMS)
    names = {"dac": "DAC", "dac-airl": "DAC-AIRL", "airl-only": "AIRL-only"}
    for j, algo in enumerate(PIPELINE_ARMS):
        for i, pair in enumerate(pairs):
            values = [r[final]["mean"] for r in records
                      if r["algo"] == algo and augmentation_of(r) == pair and (r.get(final) or {}).get("mean") is not None]
            x = i + (j - (len(PIPELINE_ARMS) - 1) / 2) * width
            if values:
                ax.bar(x, np.mean(values), width * 0.9, color=f"C{j}", alpha=0.6,
                       label=names[algo] if i == 0 else None)
                ax.scatter(np.full(len(values), x), values, color=f"C{j}", s=12, zorder=3)
            reference = (paper or {}).get(pair)
            if reference is not None and algo != "dac":
                ax.hlines(reference[0 if algo == "dac-airl" else 1], x - width / 2, x + width / 2, color="black",
                          linewidth=2, zorder=4, label="the paper" if (i, algo) == (0, "dac-airl") else None)
    ax.axhline(0, color="black", linewidth=0.5)
    ax.set_xticks(range(len(pairs)), [augmentation_label(*p) for p in pairs])
    ax.set_xlabel("augmentation n -> m")
    ax.set_ylabel({"hardcore_mean": "hardcore return", "normal_mean": "normal-terrain return"}[key])
    if title:
        ax.set_title(title)
    ax.grid(axis="y", alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    return ax


def live_panels(record: Mapping[str, Any], title: str | None = None, shifted: bool = True):
    """A live record (``dacairl.lab.live``) in two or three panels: return against env steps, against wall-clock
    seconds of one core, and (``shifted``, where recorded) the return under the record's physics shift."""
    plt = _plt()
    runs = record["runs"]
    has_shift = shifted and any(any(v is not None for v in r["curve"].get("eval/shifted_return_mean", []))
                                for r in runs.values())
    fig, axes = plt.subplots(1, 3 if has_shift else 2, figsize=(13 if has_shift else 10, 3.6))
    for name, run in runs.items():
        c = run["curve"]
        step = np.asarray(c["step"], dtype=float)
        wall = np.asarray([np.nan if v is None else v for v in c["time/wall_s"]], dtype=float)
        ret = np.asarray([np.nan if v is None else v for v in c["eval/return_mean"]], dtype=float)
        line, = axes[0].plot(step, ret, marker="o", markersize=3, label=name)
        axes[1].plot(wall, ret, marker="o", markersize=3, color=line.get_color(), label=name)
        if has_shift:
            sh = np.asarray([np.nan if v is None else v for v in c["eval/shifted_return_mean"]], dtype=float)
            axes[2].plot(step, sh, marker="o", markersize=3, color=line.get_color(), label=name)
    axes[0].set_xlabel("environment steps")
    axes[1].set_xlabel("seconds of training (one core)")
    axes[0].set_ylabel("return (motor as trained)")
    if has_shift:
        axes[2].set_xlabel("environment steps")
        axes[2].set_ylabel(f"return ({record.get('shift', 'shifted')})")
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[0].legend(loc="best", fontsize=8)
    prov = record.get("provenance", {})
    fig.suptitle(f"{title or 'live lesson'}: {record['lesson']}, {record['size']} size, seed {record['seed']}, "
                 f"{record['wall_time_s'] / 60:.1f} min in all (commit {str(prov.get('commit', '?'))[:8]})",
                 fontsize=10)
    fig.tight_layout()
    return axes


def shift_curve(curve: Mapping[str, Any], ax=None, title: str | None = None):
    """Return against the motor's gain (``dacairl.lab.live.shift_curve``): 1.0 is the pendulum as trained."""
    plt = _plt()
    if ax is None:
        _, ax = plt.subplots(figsize=(6, 3.6))
    for name, values in curve["returns"].items():
        ax.plot(curve["gains"], values, marker="o", label=name, linestyle="--" if name == "expert" else "-")
    ax.set_xlabel("motor gain (1.0 = as trained)")
    ax.set_ylabel(f"return (mean of {curve['episodes']} episodes)")
    ax.invert_xaxis()
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    ax.set_title(title or "the trained policies on a weaker motor")
    return ax


def reward_surface(grid: Mapping[str, Any], ax=None, title: str | None = None):
    """AIRL's recovered reward g over the pole's angle and angular velocity
    (``dacairl.lab.live.reward_grid``).

    The title (``title``, or a default) always ends with g(s_a), the absorbing state's reward, when the grid
    has it."""
    plt = _plt()
    if ax is None:
        _, ax = plt.subplots(figsize=(6, 4))
    g = np.asarray(grid["g"], dtype=float)
    a, v = grid["angles"], grid["velocities"]
    mesh = ax.pcolormesh(a, v, g, shading="auto", cmap="viridis")
    ax.figure.colorbar(mesh, ax=ax, label="g(s)")
    ax.set_xlabel("pole angle (rad)")
    ax.set_ylabel("pole angular velocity (rad/s)")
    absorbing = grid.get("absorbing")
    # g(s_a) is part of every title, a given one included (the labs read it there)
    base = title or "AIRL's recovered reward g(s), cart at rest"
    ax.set_title(base + ("" if absorbing is None else f"; after a fall g(s_a) = {absorbing:.2f}"), fontsize=9)
    return ax


def show_frames(frames: Sequence[np.ndarray], n: int = 5, title: str | None = None, ax=None):
    """``n`` evenly spaced frames of an episode as one strip."""
    plt = _plt()
    if ax is None:
        _, ax = plt.subplots(figsize=(12, 2.6))
    ax.imshow(filmstrip(list(frames), n=n))
    ax.axis("off")
    if title:
        ax.set_title(title)
    return ax


def histogram_grid(data: np.ndarray, names: Sequence[str] | None = None, cols: int = 6, bins: int = 40,
                   title: str | None = None):
    """Histograms of each column of ``data`` (dataset statistics)."""
    plt = _plt()
    d = data.shape[1]
    rows = int(np.ceil(d / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(2.2 * cols, 1.6 * rows), squeeze=False)
    for i, ax in enumerate(axes.flat):
        if i < d:
            ax.hist(data[:, i], bins=bins, color="C0", alpha=0.8)
            ax.set_title(names[i] if names else f"dim {i}", fontsize=7)
            ax.tick_params(labelsize=6)
        else:
            ax.axis("off")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig


def save_comparison_figure(arms: list[dict[str, Any]], out: Path, config: PipelineConfig, path: Path) -> Path:
    """The comparison figure of a DAC-AIRL pipeline folder ``out`` (its ``evaluation.json`` arms), the
    ``figure`` of ``dacairl.lab.pipeline.run_pipeline``: returns per episode of every arm on each terrain, and
    the runs' learning curves when recorded.

    Each arm has the same colour in every panel; the dashed line of the curves is the expert's return.
    """
    from matplotlib.figure import Figure
    from matplotlib.ticker import FuncFormatter

    terrains = ["normal"] + (["hardcore"] if arms[0]["hardcore"] is not None else [])
    panels = len(terrains) + (1 if config.eval_every > 0 else 0)
    fig = Figure(figsize=(4.5 * panels, 3.6))
    axes = fig.subplots(1, panels, squeeze=False)[0]
    for ax, terrain in zip(axes, terrains):
        return_bars({a["name"]: a[terrain]["returns"] for a in arms}, ax=ax,
                    title=f"{config.env_id}, {terrain} terrain" if len(terrains) > 1 else config.env_id)
    if config.eval_every > 0:
        ax = axes[-1]
        for i, (name, folder, _) in enumerate(ARMS):
            if folder is None:
                ax.axhline(arms[i]["normal"]["mean"], color=f"C{i}", linestyle="--", linewidth=1, label=name)
                continue
            cols = read_metrics(out / folder / "metrics.csv")
            steps = np.asarray(cols["step"], dtype=float)
            values = np.asarray(cols.get("eval/return_mean", [np.nan] * len(steps)), dtype=float)
            ok = np.isfinite(values)
            ax.plot(steps[ok], values[ok], marker="o", markersize=3, color=f"C{i}", label=name)
        ax.xaxis.set_major_formatter(FuncFormatter(lambda x, _: f"{x / 1000:g}k"))
        ax.set_xlabel("environment steps")
        ax.set_ylabel("evaluation return" + (" (normal terrain)" if len(terrains) > 1 else ""))
        ax.set_title("evaluation during training")
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    fig.suptitle(f"DAC-AIRL: n = {config.expert_size:,} expert transitions, augmented to m = "
                 f"{config.augmented_size:,}", fontsize=10)
    fig.tight_layout()
    return save_figure(fig, path)


def save_figure(fig, path: str | Path, dpi: int = 100) -> Path:
    """Save a figure atomically (PNG)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp{path.suffix}")
    fig.savefig(tmp, dpi=dpi, bbox_inches="tight")
    tmp.replace(path)
    return path
