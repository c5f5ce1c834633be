"""The figures of docs/results.md: the paper's learning curves (Figs. 2, 6, 8 and 10) drawn from the
published runs of today's defaults at the paper's budget, written by ``python -m dacairl report`` into
``docs/figures/``.

Each figure draws every seed of every run (``plots.record_curves``: a run still training is dashed and says
the steps it reached), with the expert's return and the paper's number where it has one. Runs of earlier
rule sets stay in the tables (``report``), not in the figures: one figure, one set of rules. The figures are
redrawn from ``assets/results/`` with the tables; ``report --check`` compares the tables only, since a PNG's
bytes may differ between machines.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable

from dacairl.lab import compat
from dacairl.lab.pipeline import REACHED_SHARE
from dacairl.lab.results import alpha_of, augmentation_of, load_results, stand_in_records
from dacairl.ui import plots
from dacairl.ui.report import DOCS, expert_return

FIGURES = DOCS / "figures"


def of_todays_defaults(records: list[dict]) -> list[dict]:
    """The records of runs made with today's defaults (no pinned setting at an earlier value)."""
    return [r for r in records if not compat.rules_label(compat.rule_set(r))]


def _expert_lines(env_id: str, expert: Callable[[str], float]) -> dict[str, float]:
    value = expert(env_id)
    return {"expert": round(value, 1), f"{REACHED_SHARE:.0%} of expert": round(REACHED_SHARE * value, 1)}


def fig2(expert: Callable[[str], float]):
    """Fig. 2, sanity: DAC and AIRL on InvertedPendulum-v5 and Hopper-v5, a panel per task (None: no runs)."""
    records = of_todays_defaults(load_results("sanity", "paper"))
    envs = sorted({r["env_id"] for r in records})
    if not envs:
        return None
    fig, axes = plots._plt().subplots(1, len(envs), figsize=(6.0 * len(envs), 4.0), squeeze=False,
                             layout="constrained")
    for ax, env_id in zip(axes[0], envs):
        plots.record_curves([r for r in records if r["env_id"] == env_id], ax=ax,
                            title=f"{env_id} (50k expert transitions)", lines=_expert_lines(env_id, expert))
    fig.suptitle("Fig. 2: DAC and AIRL on the sanity tasks, normal return")
    return fig


def fig6(expert: Callable[[str], float]):
    """Fig. 6, sample efficiency: DAC and AIRL on BipedalWalker-v3, normal terrain (airl-tuning's runs of
    today's AIRL count, as in the verdict)."""
    records = of_todays_defaults(load_results("domain-shift", "paper")
                                 + stand_in_records("domain-shift", "paper"))
    if not records:
        return None
    ax = plots.record_curves(records, title="Fig. 6: DAC and AIRL on BipedalWalker-v3, normal terrain "
                             "(30k expert transitions)", lines=_expert_lines("BipedalWalker-v3", expert))
    ax.figure.set_size_inches(8, 4.5)
    return ax.figure


def fig8(expert: Callable[[str], float]):
    """Fig. 8, augmentation on normal terrain: DAC-AIRL and AIRL-only, one panel per n -> m."""
    records = [r for r in of_todays_defaults(load_results("augmentation-normal", "paper"))
               if r["algo"] in ("dac-airl", "airl-only")]
    if not records:
        return None
    axes = plots.record_panels(records, panel_of=lambda r: augmentation_of(r),
                               panel_title=lambda aug: f"{aug[0] // 1000}k -> {aug[1] // 1000}k",
                               title="Fig. 8: DAC-AIRL vs AIRL-only on BipedalWalker-v3, normal return",
                               lines={"expert": round(expert("BipedalWalker-v3"), 1)})
    return axes[0].figure


def fig10(key: str = "eval/hardcore_return_mean", expert: Callable[[str], float] | None = None):
    """Fig. 10, DAC-regulated AIRL: one panel per alpha, the hardcore return (or ``key``) with the paper's -40
    (on normal terrain, the expert's return when ``expert`` is given)."""
    records = of_todays_defaults(load_results("alpha-sweep", "paper"))
    if not records:
        return None
    terrain = "hardcore" if "hardcore" in key else "normal"
    lines = ({"the paper, settled": -40.0} if terrain == "hardcore"
             else {"expert": round(expert("BipedalWalker-v3"), 1)} if expert else None)
    axes = plots.record_panels(records, panel_of=alpha_of, panel_title=lambda a: f"alpha {a:g}", key=key,
                               title=f"Fig. 10: DAC-regulated AIRL on BipedalWalker-v3, {terrain} return "
                               "(trained on normal terrain)", lines=lines)
    budget = max(r.get("target_steps") or r["steps"] for r in records)
    for ax in axes:  # one step axis for all: a run still training shows how far it has got
        ax.set_xlim(0, budget * 1.02)
    return axes[0].figure


def write_figures(out: str | Path | None = None,
                  expert: Callable[[str], float] = expert_return) -> list[Path]:
    """Draw every figure that has runs and save it as ``out/<name>.png`` (a figure without runs any more is
    removed, so no stale picture stays); the paths written."""
    out = Path(out or FIGURES)
    drawn = {"fig2": fig2(expert), "fig6": fig6(expert), "fig8": fig8(expert), "fig10-hardcore": fig10(),
             "fig10-normal": fig10("eval/return_mean", expert)}
    written = []
    for name, fig in drawn.items():
        path = out / f"{name}.png"
        if fig is None:
            path.unlink(missing_ok=True)
            continue
        written.append(plots.save_figure(fig, path))
        plots._plt().close(fig)
    return written


__all__ = ["FIGURES", "of_todays_defaults", "fig2", "fig6", "fig8", "fig10", "write_figures"]
