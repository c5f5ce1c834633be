"""Widget panels driven headlessly: set `.value`, press `.click()`, read the output."""

from __future__ import annotations

import sys
import time

import ipywidgets as widgets
import pytest

from dacairl import widgets as panels
from dacairl.widgets import Panel, dataset_panel, field_doc, training_panel

#: Tiny runs: 32x32 networks everywhere, short warm-up, short PPO rollouts.
TINY = {"hidden": (32, 32), "reward_hidden": (32, 32), "potential_hidden": (32, 32), "learning_starts": 100,
        "n_steps": 128, "batch_size": 64, "disc_batch_size": 64}
ENV = "InvertedPendulum-v5"


def output_text(panel) -> str:
    return "".join(o.get("text", "") for o in panel.output.outputs)


def tiny_panel(**kwargs):
    args = dict(steps=300, max_steps=2_000, expert_size=1_000, max_expert_size=5_000, evals=3,
                eval_episodes=1, settings=TINY)
    return training_panel(ENV, **{**args, **kwargs})


def run(panel, timeout: float = 120.0):
    panel.click()
    assert panel.join(timeout), "the run did not finish in time"
    return panel


@pytest.fixture(scope="module")
def expert():
    from dacairl.data import collect_expert_dataset

    return collect_expert_dataset(ENV, 1_000, seed=0, progress=False)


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
    assert "alpha must be in [0, 1]" in output_text(panel)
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


def test_field_doc_reads_the_docstring_under_a_field_also_from_a_base_class():
    from dacairl.dac import DACConfig
    from dacairl.learners import RunConfig

    assert field_doc(RunConfig, "total_steps") == "Environment steps to train for."
    # inherited from AdversarialConfig
    assert field_doc(DACConfig, "expert_size").startswith("Train on this many expert transitions")
    assert field_doc(DACConfig, "learner").startswith("Policy optimiser: 'td3'")  # the subclass's own text
    assert field_doc(RunConfig, "no_such_field") == ""


def test_training_panel_controls_come_from_the_configs():
    from dacairl.learners import RunConfig

    panel = training_panel()
    c = panel.controls
    assert (c["alpha"].min, c["alpha"].max) == (0.0, 1.0)
    sliders = [w for w in c.values() if isinstance(w, (widgets.IntSlider, widgets.FloatSlider))]
    assert len(sliders) == 3 and all(not s.continuous_update for s in sliders)
    assert c["steps"].tooltip == field_doc(RunConfig, "total_steps")
    assert c["seed"].tooltip == field_doc(RunConfig, "seed")
    assert [v for _, v in c["algo"].options] == ["dac", "airl", "mixed"]
    assert c["alpha"].disabled  # alpha only means something for DAC-regulated AIRL
    c["algo"].value = "mixed"
    assert not c["alpha"].disabled
    c["algo"].value = "airl"
    assert c["alpha"].disabled
    assert panel.stop_button.disabled and not panel.running


def test_training_panel_refuses_settings_no_config_has():
    with pytest.raises(ValueError, match="hiden"):
        training_panel(settings={"hiden": (32, 32)})
    with pytest.raises(ValueError, match="unknown algorithm"):
        training_panel(algos=("dac", "gail"))


def test_dac_run_draws_a_live_curve_and_fills_the_progress_bar():
    panel = tiny_panel(algos=("dac", "airl"))  # no expert given: collected from the shipped expert at Run
    drawn = []
    original = panel.draw
    panel.draw = lambda: (original(), drawn.append(len(panel.history)))
    run(panel)
    assert panel.error is None, output_text(panel)
    assert "collecting 1,000 transitions" in output_text(panel)
    assert panel.status.value.startswith("done: 300 steps,")
    assert panel.progress.value == panel.progress.max == 300
    curve = panel.curve
    evals = [v for v in curve["eval/return_mean"] if v == v]
    assert len(evals) == 3 and curve["step"][-1] == 300  # evaluations at 100, 200, 300
    assert any(v == v for v in curve["train/reward_mean"])  # the discriminator's reward, after the warm-up
    assert any(0 < n < len(panel.history) for n in drawn)  # redrawn while training, not only at the end
    assert bytes(panel.figure.value).startswith(b"\x89PNG")
    cfg = panel.trainer.config
    assert (cfg.expert_size, cfg.td3.hidden, cfg.disc.hidden, cfg.td3.learning_starts) == (1_000, (32, 32),
                                                                                          (32, 32), 100)
    assert panel.result.steps == 300
    assert not panel.run_button.disabled and panel.stop_button.disabled


def test_a_finished_run_can_be_followed_by_a_fresh_one(expert):
    panel = tiny_panel(expert=expert)
    run(panel)
    first = panel.history
    panel.controls["algo"].value = "airl"
    panel.controls["steps"].value = 200
    run(panel)
    assert panel.error is None, output_text(panel)
    assert panel.history is not first and panel.history[0]["step"] == 128  # one PPO rollout
    assert panel.progress.max == 200 and panel.progress.value == 200  # PPO ran whole rollouts past 200
    assert panel.result.steps == 256
    assert type(panel.trainer).__name__ == "AIRL"


def test_stop_ends_a_run_early_and_run_works_again(expert):
    panel = tiny_panel(expert=expert, steps=2_000)
    panel.click()
    thread = panel.thread
    panel.click()  # pressing Run while training does nothing
    assert panel.thread is thread and panel.run_button.disabled and not panel.stop_button.disabled
    deadline = time.monotonic() + 60
    while not panel.history and time.monotonic() < deadline:
        time.sleep(0.02)
    panel.stop_button.click()
    assert panel.join(60)
    assert panel.error is None, output_text(panel)
    last = panel.history[-1]["step"]
    assert panel.status.value == f"stopped at step {last:,}"
    assert last < 2_000 and panel.progress.value < panel.progress.max
    assert panel.result is None and panel.trainer is not None  # the stopped trainer is kept
    assert not panel.run_button.disabled and panel.stop_button.disabled

    panel.controls["steps"].value = 200
    run(panel)
    assert panel.error is None, output_text(panel)
    assert panel.status.value.startswith("done: 200 steps,")
    assert panel.history[0]["step"] == 2 and panel.history[-1]["step"] == 200  # a fresh history (log every 2)
    assert panel.progress.value == panel.progress.max == 200


def test_an_expert_size_larger_than_the_data_is_shown_in_the_output_area(expert):
    panel = tiny_panel(expert=expert)
    panel.controls["expert_size"].value = 2_000
    run(panel)
    assert isinstance(panel.error, ValueError)
    assert "expert_size=2000, but the expert dataset has 1000 transitions" in output_text(panel)
    assert "error: ValueError" in panel.status.value
    assert not panel.run_button.disabled and not panel.history


def test_an_error_inside_the_training_callback_is_shown(expert, monkeypatch):
    panel = tiny_panel(expert=expert)

    def broken(curve, title=""):
        if curve["step"]:
            raise RuntimeError("the plot broke")
        return b""

    monkeypatch.setattr(panels, "curve_png", broken)
    run(panel)
    assert isinstance(panel.error, RuntimeError)
    assert "RuntimeError: the plot broke" in output_text(panel)
    assert not panel.run_button.disabled and panel.stop_button.disabled


def test_mixed_that_cannot_be_imported_says_so_instead_of_crashing(expert, monkeypatch):
    monkeypatch.setitem(sys.modules, "dacairl.mixed", None)  # as before dacairl/mixed.py existed
    panel = tiny_panel(expert=expert)
    panel.controls["algo"].value = "mixed"
    run(panel)
    text = output_text(panel)
    assert "DAC-regulated AIRL (mixed) is not available: dacairl.mixed cannot be imported" in text
    assert "error" in panel.status.value and not panel.run_button.disabled


def test_mixed_trains_with_the_alpha_of_the_slider(expert):
    mixed = pytest.importorskip("dacairl.mixed")
    panel = tiny_panel(expert=expert)
    assert panel.controls["alpha"].value == mixed.MixedConfig().alpha
    assert panel.controls["alpha"].tooltip == field_doc(mixed.MixedConfig, "alpha")
    panel.controls["algo"].value = "mixed"
    panel.controls["alpha"].value = 0.25
    run(panel)
    assert panel.error is None, output_text(panel)
    assert panel.trainer.config.alpha == 0.25 and panel.trainer.config.sac.hidden == (32, 32)
    assert any(v == v for v in panel.curve["train/reward_dac_mean"])
    assert panel.progress.value == panel.progress.max
