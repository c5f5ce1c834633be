"""Widget panels driven headlessly: set `.value`, press `.click()`, read the output."""

from __future__ import annotations

import base64
import time
from dataclasses import replace
from pathlib import Path

import ipywidgets as widgets
import pytest

from dacairl.ui import widgets as panels
from dacairl.lab.pipeline import STAGES, PipelineConfig
from dacairl.ui.widgets import Panel, dataset_panel, field_doc, training_panel

#: Tiny runs: 32x32 networks everywhere, short warm-up, short PPO rollouts.
TINY = {"hidden": (32, 32), "reward_hidden": (32, 32), "potential_hidden": (32, 32), "learning_starts": 100,
        "n_steps": 128, "batch_size": 64, "disc_batch_size": 64}
ENV = "InvertedPendulum-v5"
#: A tiny DAC-AIRL workflow: n = 200 -> m = 600, a few hundred steps per run (seconds in all).
TINY_WORKFLOW = PipelineConfig(
    env_id=ENV, expert_size=200, augmented_size=600, dac_steps=300, airl_steps=256, eval_episodes=1,
    dac_learner="sac", dac_hidden=(32, 32), airl_hidden=(32, 32), dac_disc_hidden=(32,),
    airl_disc_hidden=(32,), airl_disc_updates=2, disc_batch_size=64, batch_size=64, ppo_n_steps=128,
    learning_starts=100, checkpoint_every=1_000)


def output_text(panel) -> str:
    return "".join(o.get("text", "") for o in panel.output.outputs)


def tiny_panel(**kwargs):
    args = dict(steps=300, max_steps=2_000, expert_size=1_000, max_expert_size=5_000, evals=3,
                eval_episodes=1, settings=TINY)
    return training_panel(ENV, **{**args, **kwargs})


def workflow_panel(out_dir, **kwargs):
    args = dict(algos=("dac", "dac-airl"), workflow=TINY_WORKFLOW, out_dir=out_dir, max_steps=2_000, evals=2,
                eval_episodes=1, max_expert_size=5_000, max_augmented_size=5_000)
    panel = training_panel(ENV, **{**args, **kwargs})
    panel.controls["algo"].value = "dac-airl"
    return panel


def statuses(panel) -> list[str]:
    """Every status line the panel shows from now on."""
    seen = []
    panel.status.observe(lambda change: seen.append(change["new"]), names="value")
    return seen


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
    from dacairl.algorithms.dac import DACConfig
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
    assert len(sliders) == 5 and all(not s.continuous_update for s in sliders)
    assert c["steps"].tooltip == field_doc(RunConfig, "total_steps")
    assert c["seed"].tooltip == field_doc(RunConfig, "seed")
    assert [v for _, v in c["algo"].options] == ["dac", "airl", "mixed", "dac-airl"]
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
    with pytest.raises(ValueError, match="workflow=PipelineConfig"):
        training_panel(algos=("dac-airl",), settings={"hidden": (32, 32)})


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


def test_mixed_trains_with_the_alpha_of_the_slider(expert):
    from dacairl.algorithms import mixed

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


# ---- the DAC-AIRL workflow ------------------------------------------------------------------------------


def test_workflow_sliders_are_enabled_for_the_workflow_only_and_keep_a_value_per_mode():
    from dacairl.ui.demo import DEMO_WORKFLOW

    panel = training_panel()  # the default workflow: the demo's, which finishes in a minute or two
    c, stages_bar = panel.controls, panel.children[2].children[3]
    m, airl_steps = c["augmented_size"], c["airl_steps"]
    assert not m.continuous_update and not airl_steps.continuous_update
    assert m.tooltip == field_doc(PipelineConfig, "augmented_size")
    assert airl_steps.tooltip == field_doc(PipelineConfig, "airl_steps")
    assert (m.value, airl_steps.value) == (DEMO_WORKFLOW.augmented_size, DEMO_WORKFLOW.airl_steps)
    for algo in ("dac", "airl", "mixed"):
        c["algo"].value = algo
        assert m.disabled and airl_steps.disabled and stages_bar.layout.display == "none"
        assert c["alpha"].disabled == (algo != "mixed")
    c["expert_size"].value = 3_000
    c["algo"].value = "dac-airl"
    assert not m.disabled and not airl_steps.disabled and c["alpha"].disabled
    assert stages_bar.layout.display is None
    assert (c["expert_size"].value, c["steps"].value) == (DEMO_WORKFLOW.expert_size, DEMO_WORKFLOW.dac_steps)
    assert c["steps"].description == "DAC steps"
    assert c["steps"].tooltip == field_doc(PipelineConfig, "dac_steps")
    assert c["expert_size"].tooltip == field_doc(PipelineConfig, "expert_size")
    c["steps"].value = 8_000
    c["algo"].value = "dac"  # back to single runs: their values, and the workflow keeps its own
    assert (c["expert_size"].value, c["steps"].value, c["steps"].description) == (3_000, 20_000, "steps")
    c["algo"].value = "dac-airl"
    assert (c["expert_size"].value, c["steps"].value) == (DEMO_WORKFLOW.expert_size, 8_000)

    plain = training_panel(algos=("dac", "airl"))
    assert "augmented_size" not in plain.controls and "airl_steps" not in plain.controls

    # a workflow's values outside the sliders' default ranges are kept (a slider would clamp them)
    big = training_panel(algos=("dac-airl",), workflow=replace(TINY_WORKFLOW, augmented_size=300_000))
    c = big.controls
    assert (c["expert_size"].value, c["augmented_size"].value, c["steps"].value, c["airl_steps"].value) == (
        200, 300_000, 300, 256)


def test_workflow_with_m_not_above_n_says_so_in_the_output_area(tmp_path):
    panel = workflow_panel(tmp_path)
    panel.controls["expert_size"].value = 1_000
    panel.controls["augmented_size"].value = 1_000
    run(panel)
    assert isinstance(panel.error, ValueError)
    assert ("augmented size m=1000 must be larger than the expert size n=1000: nothing to add"
            in output_text(panel))
    assert "error: ValueError" in panel.status.value and not panel.run_button.disabled
    assert list(tmp_path.iterdir()) == []  # no folder for a refused Run


def test_tiny_workflow_runs_every_stage_and_shows_the_table_and_figure(tmp_path):
    panel = workflow_panel(tmp_path)
    seen = statuses(panel)
    run(panel)
    assert panel.error is None, output_text(panel)
    assert panel.status.value.startswith("done: ") and "DAC-AIRL" in panel.status.value
    out = Path(panel.out_dir)
    assert out.parent == tmp_path and panel.result.done == list(STAGES)
    text = output_text(panel)
    for k, stage in enumerate(STAGES, 1):
        assert f"[{k}/{len(STAGES)}] {stage}: " in text
    for k, stage in ((2, "dac"), (4, "dac-airl"), (5, "airl-only")):  # the live step count of each run
        assert any(s.startswith(f"running [{k}/7] {stage}: step ") for s in seen), seen
    table = (out / "comparison.txt").read_text().strip()
    assert table == panel.result.results["table"] and table in text
    assert "DAC-AIRL   augmented.npz (600)" in table
    figures = [o for o in panel.output.outputs if "image/png" in o.get("data", {})]
    assert len(figures) == 1
    assert base64.b64decode(figures[0]["data"]["image/png"]) == (out / "comparison.png").read_bytes()
    assert panel.progress.value == panel.progress.max
    assert panel.children[2].children[3].value == len(STAGES)  # the stages bar
    assert panel.history[-1]["step"] == 256 and "train/reward_mean" in panel.history[-1]  # AIRL-only's curve
    assert bytes(panel.figure.value).startswith(b"\x89PNG")
    assert panel.plot_title.startswith("[5/7] airl-only: AIRL (ppo) on the 200 expert transitions alone")
    assert not panel.run_button.disabled and panel.stop_button.disabled


def test_stop_ends_the_workflow_in_its_training_stage_and_run_starts_afresh(tmp_path):
    panel = workflow_panel(tmp_path, evals=4)
    panel.controls["steps"].value = 600  # DAC: a metrics row every 150 steps (the evaluations)
    panel.click()
    deadline = time.monotonic() + 60
    while not (panel.phase.endswith("dac") and panel.history) and time.monotonic() < deadline:
        time.sleep(0.02)
    panel.stop_button.click()
    assert panel.join(60)
    assert panel.error is None, output_text(panel)
    last = panel.history[-1]["step"]
    assert panel.status.value == f"stopped in stage dac at step {last:,}" and last < 600
    first = Path(panel.out_dir)
    assert (first / "stages" / "expert.json").exists() and not (first / "stages" / "dac.json").exists()
    assert panel.result is None and panel.children[2].children[3].value == 1
    assert not panel.run_button.disabled and panel.stop_button.disabled

    panel.controls["steps"].value = 300
    run(panel)
    assert panel.error is None, output_text(panel)
    assert panel.status.value.startswith("done: ")
    assert Path(panel.out_dir) != first and panel.result.done == list(STAGES)  # in a new folder
    assert "[1/7] expert: " in output_text(panel) and "stopped" not in output_text(panel)


def test_stop_during_a_stage_without_metrics_rows_ends_the_workflow_before_the_next(tmp_path, monkeypatch):
    panel = workflow_panel(tmp_path)
    original = panels.run_pipeline

    def press_stop_during_augment(config, out_dir, *, until, **kwargs):
        result = original(config, out_dir, until=until, **kwargs)
        if until == "augment":
            panel.stop()
        return result

    monkeypatch.setattr(panels, "run_pipeline", press_stop_during_augment)
    run(panel)
    assert panel.error is None, output_text(panel)
    assert panel.status.value == "stopped before stage dac-airl (3 of 7 done)"
    assert not (Path(panel.out_dir) / "dac-airl").exists()
