"""Tests of dacairl.ui.plots: the figures draw what their records hold."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import numpy as np
import pytest

from dacairl.ui import plots
from dacairl.lab.experiments import grid
from dacairl.lab.pipeline import PAPER_TABLE2


def _records():
    """Two seeds of 5k -> 100k (all arms) and one of 30k -> 300k (DAC-AIRL only)."""
    out = []
    five, thirty = grid("augmentation-hardcore", "paper")[0], grid("augmentation-hardcore", "paper")[2]
    for seed, offset in ((0, 0.0), (1, 10.0)):
        for arm, hc in zip(five.arms(), (-90.0, -50.0, -60.0)):
            out.append({**arm, "seed": seed, "final_hardcore_eval": {"mean": hc + offset},
                        "final_eval": {"mean": 100.0 + offset}})
    arm = thirty.arms()[1]
    out.append({**arm, "final_hardcore_eval": {"mean": -40.0}, "final_eval": {"mean": 300.0}})
    return out


def test_augmentation_bars_draw_the_mean_per_arm_and_scale_and_the_papers_values():
    ax = plots.augmentation_bars(_records(), paper=PAPER_TABLE2, title="Table 2")
    heights = sorted(round(p.get_height(), 6) for p in ax.patches)
    assert heights == sorted([-85.0, -45.0, -55.0, -40.0])  # means over seeds; missing arms draw nothing
    assert [t.get_text() for t in ax.get_xticklabels()] == ["5k->100k", "30k->300k"]
    ticks = [c for c in ax.collections if c.__class__.__name__ == "LineCollection"]
    ys = sorted(seg[0][1] for c in ticks for seg in c.get_segments())
    assert ys == sorted([-59.84, -62.07, -45.14, -57.26])  # the paper's DAC-AIRL and AIRL-only per scale
    labels = ax.get_legend_handles_labels()[1]
    assert labels.count("the paper") == 1 and {"DAC", "DAC-AIRL", "AIRL-only"} <= set(labels)
    normal = plots.augmentation_bars(_records(), key="normal_mean")
    assert max(p.get_height() for p in normal.patches) == pytest.approx(300.0)
    assert np.isclose(sorted(p.get_height() for p in normal.patches)[0], 105.0)


def test_augmentation_bars_refuse_an_unknown_key():
    with pytest.raises(ValueError, match="key must be one of hardcore_mean, normal_mean, got 'bogus'"):
        plots.augmentation_bars(_records(), key="bogus")


def test_record_panels_draw_one_panel_per_value_with_every_seed():
    from dacairl.lab.results import alpha_of

    recs = []
    for spec in grid("alpha-sweep", "lab"):
        alpha = spec.algorithm_config().alpha
        if alpha in (0.0, 0.75):
            recs.append({"run_id": spec.run_id, "algo": "mixed", "learner": "sac", "seed": spec.seed,
                         "spec": spec.to_dict(), "steps": 50_000, "complete": True,
                         "curve": {"step": [25_000, 50_000], "eval/hardcore_return_mean": [-90.0, -40.0 - spec.seed]}})
    axes = plots.record_panels(recs, alpha_of, key="eval/hardcore_return_mean", panel_title=lambda a: f"alpha {a:g}",
                               lines={"paper": -40.0})
    assert [ax.get_title() for ax in axes] == ["alpha 0", "alpha 0.75"]
    for ax in axes:  # two seeds per panel, plus the reference line
        curves = [ln for ln in ax.get_lines() if len(ln.get_xdata()) == 2 and ln.get_label().endswith(("seed 0", "seed 1"))]
        assert sorted(ln.get_ydata()[-1] for ln in curves) == [-41.0, -40.0]
    with pytest.raises(ValueError, match="at least one record"):
        plots.record_panels([], alpha_of)


def test_reward_surface_shows_the_absorbing_reward_with_a_given_title_too():
    grid_ = {"angles": [-0.1, 0.0, 0.1], "velocities": [-1.0, 1.0], "g": [[0.0, 1.0, 0.0], [0.0, 0.5, 0.0]],
             "absorbing": -1.234}
    assert plots.reward_surface(grid_).get_title().endswith("; after a fall g(s_a) = -1.23")
    titled = plots.reward_surface(grid_, title="this live run's g(s)").get_title()
    assert titled == "this live run's g(s); after a fall g(s_a) = -1.23"
    without = plots.reward_surface({**grid_, "absorbing": None}, title="no absorbing state").get_title()
    assert without == "no absorbing state"
