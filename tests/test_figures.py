"""The figures of docs/results.md (``dacairl.ui.figures``), drawn from the published runs of today's
defaults."""

from __future__ import annotations

from dacairl.lab.results import load_results
from dacairl.ui import figures

PNG = b"\x89PNG\r\n\x1a\n"


def test_of_todays_defaults_keeps_the_runs_of_todays_rules_only():
    records = load_results("domain-shift", "paper")
    kept = {r["run_id"] for r in figures.of_todays_defaults(records)}
    assert any(r.endswith("9699410d") for r in kept)  # DAC seed 0 of today's defaults
    assert not any(r.endswith("03df2506") for r in kept)  # DAC seed 0 of the policy action in s_a
    assert not any(r.endswith("319eca68") for r in kept)  # AIRL seed 0 of the entropy weight before
    assert 0 < len(kept) < len(records)


def test_write_figures_draws_every_figure_of_the_published_runs(tmp_path):
    written = figures.write_figures(tmp_path, expert=lambda env_id: 100.0)
    names = ["fig10-hardcore.png", "fig10-normal.png", "fig2.png", "fig6.png", "fig8.png"]
    assert sorted(p.name for p in written) == names
    for path in written:
        assert path.parent == tmp_path and path.read_bytes()[:8] == PNG and path.stat().st_size > 10_000


def test_a_figure_without_runs_is_removed(tmp_path, monkeypatch):
    (tmp_path / "fig2.png").write_bytes(PNG)  # drawn when sanity had runs
    monkeypatch.setattr(figures, "load_results", lambda experiment, size: [])
    monkeypatch.setattr(figures, "stand_in_records", lambda experiment, size: [])
    assert figures.write_figures(tmp_path, expert=lambda env_id: 100.0) == []
    assert list(tmp_path.iterdir()) == []


def test_fig10_puts_every_alpha_on_one_step_axis():
    fig = figures.fig10()
    limits = {ax.get_xlim() for ax in fig.axes}
    assert len(limits) == 1 and limits.pop()[1] >= 600_000  # a run still training shows how far it has got
    assert [ax.get_title() for ax in fig.axes][:2] == ["alpha 0", "alpha 0.25"]
