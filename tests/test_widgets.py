"""Widget panels driven headlessly: set `.value`, press `.click()`, read the output."""

from __future__ import annotations

import ipywidgets as widgets

from dacairl.widgets import Panel, dataset_panel


def test_panel_runs_action_with_current_values():
    seen = []
    size = widgets.IntSlider(value=3, min=1, max=10, continuous_update=False)
    panel = Panel({"size": size}, lambda values, out: seen.append(values), button_label="Go")
    size.value = 7
    panel.click()
    assert seen == [{"size": 7}]
    assert panel.error is None
    assert panel.status.value == "done"
    assert not panel.run_button.disabled


def test_panel_shows_errors_in_its_output_area():
    def fail(values, out):
        raise ValueError("alpha must be in [0, 1], got 2")

    panel = Panel({}, fail)
    panel.click()  # must not raise: a callback's exception would be lost in the kernel log
    assert isinstance(panel.error, ValueError)
    assert "error" in panel.status.value
    text = "".join(o.get("text", "") for o in panel.output.outputs)
    assert "alpha must be in [0, 1]" in text
    assert not panel.run_button.disabled  # the panel can be used again


def test_dataset_panel_collects_from_the_shipped_expert():
    panel = dataset_panel(default_env="InvertedPendulum-v5", default_size=1_000)
    sliders = [w for w in panel.controls.values() if isinstance(w, widgets.IntSlider)]
    assert sliders and all(not s.continuous_update for s in sliders)
    panel.controls["size"].value = 2_000
    panel.click()
    assert panel.error is None, panel.error
    assert len(panel.dataset) == 2_000
    assert panel.dataset.env_id == "InvertedPendulum-v5"
