"""ipywidgets panels for the labs: one line in a notebook, e.g. ``dataset_panel()`` or ``training_panel()``.

Conventions every panel follows: sliders use ``continuous_update=False`` (a drag fires once, on
release); a Run/Collect button starts the work; errors raised in a callback are shown in the panel's
output area (an ipywidgets callback's exception is otherwise lost in the kernel log); and every panel
is a plain ``ipywidgets.VBox`` that tests can drive headlessly by setting ``.value`` and calling
``.click()`` on its ``run_button``. Tooltips are the config dataclasses' field docstrings
(``field_doc``), so a panel says what the library says.
"""

from __future__ import annotations

import ast
import base64
import inspect
import io
import math
import os
import tempfile
import textwrap
import threading
import time
import traceback
from dataclasses import fields, is_dataclass, replace
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import ipywidgets as widgets

from dacairl.algorithms.adversarial import AdversarialConfig
from dacairl.algorithms.registry import ALGORITHMS, LEARNING_STARTS, algorithm_config, make_trainer
from dacairl.data import TransitionDataset, collect_expert_dataset, load_dataset
from dacairl.envs import SUPPORTED_ENVS
from dacairl.expert import expert_path
from dacairl.lab.pipeline import STAGES, PipelineConfig, describe_stage, run_pipeline
from dacairl.learners.run import RunConfig
from dacairl.ui.demo import DEMO_WORKFLOW
from dacairl.ui.plots import learning_curve, save_comparison_figure


def field_doc(cls: type, name: str) -> str:
    """The docstring written under field ``name`` of dataclass ``cls`` or a base class ("" if none)."""
    for klass in cls.__mro__:
        try:
            body = ast.parse(textwrap.dedent(inspect.getsource(klass))).body[0].body
        except (OSError, TypeError):  # a built-in base such as object
            continue
        for node, after in zip(body, body[1:]):
            if (isinstance(node, ast.AnnAssign) and getattr(node.target, "id", None) == name
                    and isinstance(after, ast.Expr) and isinstance(after.value, ast.Constant)
                    and isinstance(after.value.value, str)):
                return " ".join(after.value.value.split())
    return ""


class Panel(widgets.VBox):
    """A control row, a Run button and an output area; ``action(values, output)`` does the work.

    ``buttons`` are shown beside the Run button, ``body`` below the output area.
    """

    def __init__(self, controls: dict[str, widgets.Widget], action: Callable[[dict, Any], None],
                 button_label: str = "Run", title: str | None = None,
                 buttons: Sequence[widgets.Widget] = (), body: Sequence[widgets.Widget] = ()):
        self.controls = controls
        self.output = widgets.Output(layout=widgets.Layout(border="1px solid #ddd", min_height="60px"))
        self.run_button = widgets.Button(description=button_label, button_style="primary", icon="play")
        self.status = widgets.HTML("")
        self._action = action
        self.error: Exception | None = None
        self.run_button.on_click(self._on_click)
        header = [widgets.HTML(f"<b>{title}</b>")] if title else []
        row = widgets.HBox(list(controls.values()), layout=widgets.Layout(flex_flow="row wrap"))
        super().__init__(header + [row, widgets.HBox([self.run_button, *buttons, self.status]), self.output,
                                   *body])

    def values(self) -> dict:
        return {name: w.value for name, w in self.controls.items()}

    def _on_click(self, _button=None) -> None:
        self._start()
        self._run(self.values())

    def _start(self) -> None:
        self.run_button.disabled = True
        self.status.value = "running ..."
        self.output.clear_output(wait=True)
        self.error = None

    def _run(self, values: dict) -> None:
        try:
            self.status.value = self._call(values)
        except Exception as exc:  # shown to the student in the panel, not lost in the kernel log
            # append_stdout works with or without a kernel (a `with output:` block needs one)
            self.output.append_stdout("".join(traceback.format_exception_only(type(exc), exc)))
            self.status.value = f"<span style='color:#b00'>error: {type(exc).__name__}</span>"
            self.error = exc
        finally:
            self.run_button.disabled = False

    def _call(self, values: dict) -> str:
        """Run the action; returns the status line."""
        with self.output:
            self._action(values, self.output)
        return "done"

    def click(self) -> None:
        """Press the Run button (what a test or a script does)."""
        self.run_button.click()


def dataset_panel(default_env: str = "BipedalWalker-v3", default_size: int = 5_000, max_size: int = 200_000,
                  seed: int = 0) -> Panel:
    """Pick an env and a data size, collect expert transitions, show their statistics."""
    from IPython.display import display

    shipped = [e for e in SUPPORTED_ENVS if expert_path(e).exists()] or list(SUPPORTED_ENVS)
    env = widgets.Dropdown(options=shipped, value=default_env, description="env")
    size = widgets.IntSlider(value=default_size, min=1_000, max=max_size, step=1_000, description="size",
                             continuous_update=False)
    seed_w = widgets.IntText(value=seed, description="seed", layout=widgets.Layout(width="160px"))

    def collect(values: dict, output: widgets.Output) -> None:
        import matplotlib.pyplot as plt

        ds = collect_expert_dataset(values["env"], values["size"], seed=values["seed"], progress=True)
        s = ds.summary()
        print(f"{s['size']} transitions, {s['episodes']} episodes "
              f"(complete: {s.get('complete_episodes', '?')}), mean return {s['return_mean']:.1f}")
        fig, axes = plt.subplots(1, 2, figsize=(10, 3))
        axes[0].hist(ds.rewards, bins=50)
        axes[0].set_title("per-step reward")
        axes[1].hist(ds.actions.ravel(), bins=50)
        axes[1].set_title("action values (all dims)")
        fig.tight_layout()
        display(fig)
        plt.close(fig)
        panel.dataset = ds

    panel = Panel({"env": env, "size": size, "seed": seed_w}, collect, button_label="Collect",
                  title="Collect expert data")
    panel.dataset = None
    return panel


# ------------------------------------------------------------------------------------------------
# Training panel
# ------------------------------------------------------------------------------------------------


class StopTraining(Exception):
    """Raised by ``TrainingPanel.callback`` after Stop: the training loop ends at its next metrics row."""


#: What the live figure plots, left (returns) and right (the learners' rewards): metric -> legend label.
RETURN_CURVES = {"eval/return_mean": "evaluation (deterministic)",
                 "eval/hardcore_return_mean": "evaluation, hardcore seeds",
                 "charts/episodic_return": "training episodes"}
REWARD_CURVES = {"train/reward_mean": "learned reward", "train/reward_dac_mean": "DAC reward",
                 "train/reward_airl_mean": "AIRL reward"}
#: The metrics of ``TrainingPanel.curve``.
CURVE_KEYS = (*RETURN_CURVES, *REWARD_CURVES)


def curve_png(curve: Mapping[str, Sequence[float]], title: str = "") -> bytes:
    """The live figure as PNG: returns (evaluation, training episodes) and the learned reward vs step.

    Drawn on a bare ``matplotlib.figure.Figure`` (no pyplot), so a training thread can draw it. A
    metric without a value yet is left out, except the evaluation return (the empty axes say "no
    evaluation yet").
    """
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10, 3.4))
    axes = fig.subplots(1, 2)
    for ax, curves, ylabel in ((axes[0], RETURN_CURVES, "episode return"),
                               (axes[1], REWARD_CURVES, "minibatch mean reward")):
        for key, label in curves.items():
            if key == "eval/return_mean" or not all(math.isnan(v) for v in curve.get(key, [math.nan])):
                learning_curve({label: curve}, key, ax=ax)
        ax.set_ylabel(ylabel)
    axes[1].set_title("learned reward", fontsize=10)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=80)
    return buf.getvalue()


class TrainingPanel(Panel):
    """A ``Panel`` whose ``action(values, panel)`` trains in a background thread (the kernel stays free).

    The action passes ``panel.callback`` as the training function's ``callback(step, metrics)``; each
    metrics row is appended to ``history``, moves ``progress`` (set its ``max`` to the step budget) and
    redraws ``figure`` (at most once a second, and on every evaluation). Stop makes the next callback
    (or ``check_stop``) raise ``StopTraining``; the run then ends and the panel says where it stopped.
    Run is disabled while a run is in progress and starts a fresh run afterwards. ``join(timeout)``
    waits for the run. ``buttons`` are shown after the progress bar.
    """

    def __init__(self, controls: dict[str, widgets.Widget], action: Callable[[dict, TrainingPanel], str],
                 title: str | None = None, buttons: Sequence[widgets.Widget] = ()):
        self.stop_button = widgets.Button(description="Stop", icon="stop", disabled=True)
        self.stop_button.on_click(lambda _button: self.stop())
        self.progress = widgets.IntProgress(value=0, min=0, max=1, description="progress")
        self.figure = widgets.Image(format="png", layout=widgets.Layout(max_width="800px"))
        super().__init__(controls, action, title=title, buttons=[self.stop_button, self.progress, *buttons],
                         body=[self.figure])
        self.history: list[dict[str, Any]] = []
        self.thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._drawn_at = 0.0
        self.plot_title = ""
        #: What is training, for the status line (e.g. a workflow's stage); "" for a single run.
        self.phase = ""

    @property
    def running(self) -> bool:
        return self.thread is not None and self.thread.is_alive()

    @property
    def curve(self) -> dict[str, list[float]]:
        """``step`` and ``CURVE_KEYS`` columns of ``history`` (NaN where a row lacks a metric)."""
        cols = {"step": [row["step"] for row in self.history]}
        for key in CURVE_KEYS:
            cols[key] = [float(row.get(key, float("nan"))) for row in self.history]
        return cols

    def _on_click(self, _button=None) -> None:
        if self.running:  # a second press while training does nothing
            return
        self.run_button.disabled = True
        self.status.value = "running ..."
        self.output.outputs = ()  # set directly: clear_output() needs the kernel's main thread
        self.error = None
        self._stop.clear()
        self.history = []
        self.phase = ""
        self.progress.value = 0
        self.stop_button.disabled = False
        self.thread = threading.Thread(target=self._run, args=(self.values(),), daemon=True)
        self.thread.start()

    def _call(self, values: dict) -> str:
        try:
            status = self._action(values, self)
        except StopTraining:
            status = f"stopped at step {self.history[-1]['step'] if self.history else 0:,}"
        finally:
            self.stop_button.disabled = True
        self.draw()  # the final state: the throttle may have skipped the last rows
        return status

    def callback(self, step: int, metrics: dict[str, Any]) -> None:
        """The training loop's ``callback``: record the row, move the bar, redraw; raise after Stop."""
        self.history.append({"step": step, **metrics})
        self.progress.value = min(step, self.progress.max)
        self.check_stop()
        what = f"running {self.phase}" if self.phase else "running"
        self.status.value = f"{what}: step {step:,} of {self.progress.max:,}"
        if "eval/return_mean" in metrics or time.monotonic() - self._drawn_at >= 1.0:
            self.draw()

    def check_stop(self) -> None:
        """Raise ``StopTraining`` if Stop was pressed during this run."""
        if self._stop.is_set():
            raise StopTraining("stopped by the Stop button")

    def draw(self) -> None:
        self.figure.value = curve_png(self.curve, self.plot_title)
        self._drawn_at = time.monotonic()

    def stop(self) -> None:
        """Ask the run to end at its next metrics row (what the Stop button does)."""
        if self.running:
            self._stop.set()
            self.status.value = "stopping at the next metrics row ..."

    def join(self, timeout: float | None = None) -> bool:
        """Wait for the run (at most ``timeout`` seconds); True if no run is in progress any more."""
        if self.thread is not None:
            self.thread.join(timeout)
        return not self.running


def field_names(config: Any) -> set[str]:
    """Names of the fields of dataclass instance ``config`` and of the dataclasses nested in it."""
    names = set()
    for f in fields(config):
        names.add(f.name)
        if is_dataclass(getattr(config, f.name)):
            names |= field_names(getattr(config, f.name))
    return names


def with_fields(config: Any, values: Mapping[str, Any]) -> Any:
    """``config`` with every field named in ``values``, there or in a nested dataclass, set to its value."""
    changes = {}
    for f in fields(config):
        value = getattr(config, f.name)
        if f.name in values:
            changes[f.name] = values[f.name]
        elif is_dataclass(value):
            changes[f.name] = with_fields(value, values)
    return replace(config, **changes)


#: The dropdown entry of ``training_panel`` that runs the DAC-AIRL workflow (``dacairl.lab.pipeline``): its key
#: in ``algos``, and its label.
WORKFLOW = "dac-airl"
WORKFLOW_LABEL = "DAC-AIRL workflow"


def _grid(step: int, maximum: int, *values: int) -> dict[str, int]:
    """``min``, ``max`` and ``step`` of an IntSlider: steps of ``step`` up to ``maximum``, wide enough for
    ``values`` (a value outside a slider's range would be clamped without a word)."""
    return {"min": min(step, *values), "max": max(maximum, *values), "step": step}


def training_panel(env_id: str = "InvertedPendulum-v5",
                   algos: Sequence[str] = ("dac", "airl", "mixed", WORKFLOW), *,
                   expert: TransitionDataset | str | os.PathLike | None = None, expert_size: int = 5_000,
                   max_expert_size: int = 50_000, steps: int = 20_000, max_steps: int = 200_000,
                   seed: int = 0, evals: int = 10, eval_episodes: int = 5, eval_hardcore: bool = False,
                   settings: Mapping[str, Any] | None = None, data_seed: int = 0,
                   workflow: PipelineConfig | None = None, max_augmented_size: int = 100_000,
                   out_dir: str | os.PathLike | None = None) -> TrainingPanel:
    """Train DAC, AIRL or DAC-regulated AIRL on ``env_id``, or run the DAC-AIRL workflow; watch it live.

    | argument      | meaning |
    |---|---|
    | env_id        | environment to train and evaluate on (normal terrain) |
    | algos         | dropdown entries: ``ALGORITHMS`` keys ("mixed": ``dacairl.algorithms.mixed``), "dac-airl" |
    | expert        | ``TransitionDataset`` or file to train on; None: the shipped expert's rollouts (below) |
    | expert_size   | initial value of the expert-size slider (``max_expert_size`` its maximum) |
    | steps         | initial value of the env-steps slider (``max_steps`` its maximum, also of AIRL steps) |
    | seed          | initial run seed |
    | evals         | evaluations per run (every ``steps // evals`` env steps), ``eval_episodes`` each |
    | eval_hardcore | also evaluate on the paper's hardcore seeds (BipedalWalker-v3) and plot it |
    | settings      | config fields set by name at any depth of the config, e.g. ``{"hidden": (32, 32)}`` |
    | data_seed     | seed of the expert rollouts collected when ``expert`` is None (and of the workflow's) |
    | workflow      | ``PipelineConfig``: the workflow's initial n, m, DAC, AIRL steps and other settings |
    | max_augmented_size | maximum of the augmented-size slider |
    | out_dir       | where each workflow Run makes its new folder; None: a new temporary folder |

    Without ``expert``, Run collects ``expert size`` transitions of the shipped expert (kept for the
    next run of that size). ``settings["learning_starts"]`` defaults to ``python -m dacairl train``'s
    1,000 (the configs' 10,000 suits long runs only).

    A notebook writes ``training_panel()`` or ``training_panel(env_id="BipedalWalker-v3",
    algos=("dac", "mixed"), eval_hardcore=True)``. The alpha slider (the weight of DAC's actor loss in
    ``alpha * L_DAC + (1 - alpha) * L_AIRL``) is enabled for "mixed" only. After a run, ``panel.result``
    is the ``TrainResult`` and ``panel.trainer`` the trainer (also after Stop: its learner holds the
    policy as it was).

    The workflow entry ("dac-airl", in the default ``algos``; ``training_panel(algos=("dac-airl",))``
    for it alone) runs ``dacairl.lab.pipeline.run_pipeline``: expert data (n) -> DAC -> augmented set (m >
    n) -> AIRL on it, and AIRL-only on the n with the same AIRL steps -> evaluation -> table. Its
    settings are ``workflow`` (None: ``dacairl.ui.demo.DEMO_WORKFLOW``, a minute or two on
    InvertedPendulum-v5) with the sliders' n, m, DAC steps and AIRL steps, the seed, ``data_seed`` and
    ``eval_episodes``. Its sliders, enabled for it only, are the augmented size m and the AIRL steps;
    expert size is n and steps are DAC's. The expert-size and steps sliders keep one value per mode:
    choosing the workflow shows its values (initially ``workflow``'s), going back the single run's. Each
    Run starts afresh in a new folder (``panel.out_dir``); the stages bar counts finished stages, the
    progress bar and the live curve follow the stage that trains, and at the end the output area shows
    the comparison table and figure; ``panel.result`` is then the ``PipelineResult`` (``panel.trainer``
    None). Stop ends the workflow at the next metrics row or the next stage, whichever is first. The
    workflow collects its own expert data (``expert`` and ``settings`` are for single runs), evaluates
    with ``eval_episodes`` every ``max(DAC steps, AIRL steps) // evals`` steps, and on BipedalWalker-v3
    also on the hardcore seeds.
    """
    configs, settings = _checked_settings(algos, settings)
    base = None  # the workflow's settings, if it is offered
    if WORKFLOW in algos:
        base = workflow if workflow is not None else DEMO_WORKFLOW
    controls = _TrainingControls(algos, configs, base, expert_size=expert_size, max_expert_size=max_expert_size,
                                 steps=steps, max_steps=max_steps, seed=seed,
                                 max_augmented_size=max_augmented_size)
    runner = _TrainingRunner(env_id, controls, base, expert=expert, evals=evals, eval_episodes=eval_episodes,
                             eval_hardcore=eval_hardcore, settings=settings, data_seed=data_seed, out_dir=out_dir)
    if all(a == WORKFLOW for a in algos):
        title = f"Run the DAC-AIRL workflow on {env_id}"
    else:
        title = f"Train an imitation learner on {env_id}" + (
            " or run the DAC-AIRL workflow" if WORKFLOW in algos else "")
    panel = TrainingPanel(controls.widgets, runner.train, title=title,
                          buttons=[] if controls.stages is None else [controls.stages])
    panel.result = panel.trainer = panel.out_dir = None
    return panel


def _checked_settings(algos: Sequence[str], settings: Mapping[str, Any] | None) -> tuple[dict[str, type], dict]:
    """The config class of each single-run entry of ``algos``, and ``settings`` with the panel's warm-up
    default; an unknown entry, or a setting no config has, raises ``ValueError``."""
    for name in algos:
        if name not in ALGORITHMS and name != WORKFLOW:
            raise ValueError(f"unknown algorithm {name!r}; valid: {', '.join([*ALGORITHMS, WORKFLOW])}")
    configs = {name: ALGORITHMS[name].config_class for name in algos if name != WORKFLOW}
    if settings and all(a == WORKFLOW for a in algos):
        raise ValueError(f"settings set fields of single runs' configs and {algos} has none; the workflow's "
                         f"settings are workflow=PipelineConfig(...)")
    unknown = set(settings or {}) - set().union(*(field_names(c()) for c in configs.values()))
    if unknown:
        raise ValueError(f"settings {sorted(unknown)} name no field of the {'/'.join(configs)} configs")
    return configs, {"learning_starts": LEARNING_STARTS, **(settings or {})}


class _TrainingControls:
    """The controls of ``training_panel`` and how they follow the algorithm dropdown.

    ``widgets`` maps each value name (``algo``, ``alpha``, ``expert_size``, ``steps``, with the workflow also
    ``augmented_size`` and ``airl_steps``, then ``seed``) to its widget; ``stages`` is the workflow's stages
    bar (None without the workflow). The alpha slider is enabled for "mixed" only, the workflow's sliders and
    bar for the workflow only. The expert-size and steps sliders are shared: each mode ("run", "workflow")
    keeps its own values, labels and tooltips, swapped in when the dropdown changes mode.
    """

    def __init__(self, algos: Sequence[str], configs: Mapping[str, type], base: PipelineConfig | None, *,
                 expert_size: int, max_expert_size: int, steps: int, max_steps: int, seed: int,
                 max_augmented_size: int):
        wide = {"description_width": "initial"}
        labels = {**{a: spec.label for a, spec in ALGORITHMS.items()}, WORKFLOW: WORKFLOW_LABEL}
        self.algo = widgets.Dropdown(options=[(labels[a], a) for a in algos], value=algos[0],
                                     description="algorithm", style=wide)
        alpha_doc, alpha_default = "weight of DAC's actor loss: alpha L_DAC + (1 - alpha) L_AIRL", 0.5
        if "mixed" in configs:
            alpha_doc = field_doc(configs["mixed"], "alpha") or alpha_doc
            alpha_default = float(configs["mixed"]().alpha)
        self.alpha = widgets.FloatSlider(value=alpha_default, min=0.0, max=1.0, step=0.05, description="alpha",
                                         tooltip=alpha_doc, continuous_update=False)
        sizes, budgets = [expert_size], [steps]
        if base is not None:
            sizes, budgets = sizes + [base.expert_size], budgets + [base.dac_steps, base.airl_steps]
        self.expert_size = widgets.IntSlider(**_grid(max(1, max_expert_size // 500), max_expert_size, *sizes),
                                             continuous_update=False, style=wide)
        self.steps = widgets.IntSlider(**_grid(max(1, max_steps // 400), max_steps, *budgets),
                                       continuous_update=False, style=wide)
        self.widgets: dict[str, widgets.Widget] = {"algo": self.algo, "alpha": self.alpha,
                                                   "expert_size": self.expert_size, "steps": self.steps}
        self.values_of = {"run": {"expert_size": expert_size, "steps": steps}}
        self.meaning = {"run": {"expert_size": ("expert size", field_doc(AdversarialConfig, "expert_size")),
                                "steps": ("steps", field_doc(RunConfig, "total_steps"))}}
        self.stages: widgets.IntProgress | None = None
        if base is not None:
            self._add_workflow(base, max_augmented_size, wide)
        self.widgets["seed"] = widgets.IntText(value=seed, description="seed", tooltip=field_doc(RunConfig, "seed"),
                                               layout=widgets.Layout(width="160px"))
        self.show(self.algo.value)
        self.algo.observe(self._on_algo, names="value")

    def _add_workflow(self, base: PipelineConfig, max_augmented_size: int, style: dict) -> None:
        """The workflow's mode of the shared sliders, its augmented-size and AIRL-steps sliders, its stages bar."""
        self.values_of["workflow"] = {"expert_size": base.expert_size, "steps": base.dac_steps}
        self.meaning["workflow"] = {"expert_size": ("expert size n", field_doc(PipelineConfig, "expert_size")),
                                    "steps": ("DAC steps", field_doc(PipelineConfig, "dac_steps"))}
        self.widgets["augmented_size"] = widgets.IntSlider(
            value=base.augmented_size, **_grid(max(1, max_augmented_size // 500), max_augmented_size,
                                               base.augmented_size),
            description="augmented size m", continuous_update=False, style=style,
            tooltip=field_doc(PipelineConfig, "augmented_size"))
        self.widgets["airl_steps"] = widgets.IntSlider(
            value=base.airl_steps, min=self.steps.min, max=self.steps.max, step=self.steps.step,
            description="AIRL steps", continuous_update=False, style=style,
            tooltip=field_doc(PipelineConfig, "airl_steps"))
        self.stages = widgets.IntProgress(value=0, min=0, max=len(STAGES), description="stages")

    @staticmethod
    def mode(algo: str) -> str:
        return "workflow" if algo == WORKFLOW else "run"

    def show(self, algo: str) -> None:
        """Enable the sliders ``algo`` uses; give the shared ones the values and meaning of its mode."""
        self.alpha.disabled = algo != "mixed"
        m = self.mode(algo)
        for name, w in (("expert_size", self.expert_size), ("steps", self.steps)):
            w.description, w.tooltip = self.meaning[m][name]
            w.value = self.values_of[m][name]
        if self.stages is not None:
            for name in ("augmented_size", "airl_steps"):
                self.widgets[name].disabled = m != "workflow"
            self.stages.layout.display = None if m == "workflow" else "none"

    def _on_algo(self, change: dict) -> None:
        self.values_of[self.mode(change["old"])] = {"expert_size": self.expert_size.value,
                                                    "steps": self.steps.value}
        self.show(change["new"])


class _TrainingRunner:
    """What ``training_panel``'s Run does (in the panel's thread): one training run, or the DAC-AIRL workflow
    stage by stage. Expert datasets collected for single runs are kept, one per size."""

    def __init__(self, env_id: str, controls: _TrainingControls, base: PipelineConfig | None, *,
                 expert: TransitionDataset | str | os.PathLike | None, evals: int, eval_episodes: int,
                 eval_hardcore: bool, settings: Mapping[str, Any], data_seed: int,
                 out_dir: str | os.PathLike | None):
        self.env_id, self.controls, self.base = env_id, controls, base
        self.expert, self.evals, self.eval_episodes, self.eval_hardcore = expert, evals, eval_episodes, eval_hardcore
        self.settings, self.data_seed, self.out_dir = settings, data_seed, out_dir
        self.datasets: dict[int, TransitionDataset] = {}

    def train(self, values: dict, panel: TrainingPanel) -> str:
        """The panel's action: the status line at the end."""
        if values["algo"] == WORKFLOW:
            return self.run_workflow(values, panel)
        return self.run_single(values, panel)

    def expert_data(self, size: int, panel: TrainingPanel) -> TransitionDataset:
        """The given expert data, or ``size`` transitions of the shipped expert (collected once per size)."""
        if self.expert is not None:
            if not self.datasets:
                given = isinstance(self.expert, TransitionDataset)
                self.datasets[0] = self.expert if given else load_dataset(self.expert, env_id=self.env_id)
            return self.datasets[0]
        if size not in self.datasets:
            panel.output.append_stdout(f"collecting {size:,} transitions of the shipped {self.env_id} expert\n")
            self.datasets[size] = collect_expert_dataset(self.env_id, size, seed=self.data_seed, progress=False)
        return self.datasets[size]

    def run_single(self, values: dict, panel: TrainingPanel) -> str:
        """Train one algorithm with the sliders' settings, the curve drawn live."""
        algo, n, env_id = values["algo"], values["expert_size"], self.env_id
        config = with_fields(algorithm_config(algo, expert_size=n, alpha=values["alpha"] if algo == "mixed" else None),
                             self.settings)
        data = self.expert_data(n, panel)
        run = RunConfig(env_id=env_id, total_steps=values["steps"], seed=values["seed"],
                        eval_every=max(1, values["steps"] // self.evals), eval_episodes=self.eval_episodes,
                        eval_hardcore=self.eval_hardcore, log_every=max(1, values["steps"] // 100))
        panel.result = panel.trainer = None
        panel.trainer = make_trainer(algo, data, config)
        panel.progress.max = run.total_steps
        mix = f", alpha {values['alpha']:g}" if algo == "mixed" else ""
        panel.plot_title = f"{ALGORITHMS[algo].label}{mix}: {env_id}, {n:,} expert transitions, seed {run.seed}"
        panel.draw()
        panel.check_stop()  # Stop pressed while the data was collected
        panel.result = panel.trainer.train(run, progress=False, callback=panel.callback)
        final = panel.curve["eval/return_mean"][-1] if panel.history else float("nan")
        result = panel.result
        return f"done: {result.steps:,} steps, {result.wall_time_s:.0f} s, final evaluation {final:.1f}"

    def workflow_config(self, values: dict) -> tuple[PipelineConfig, dict[str, int]]:
        """The workflow's settings from the sliders, and the step budget of each of its training stages."""
        budget = {"dac": values["steps"], "dac-airl": values["airl_steps"], "airl-only": values["airl_steps"]}
        config = replace(self.base, env_id=self.env_id, expert_size=values["expert_size"],
                         augmented_size=values["augmented_size"], dac_steps=values["steps"],
                         airl_steps=values["airl_steps"], seed=values["seed"], data_seed=self.data_seed,
                         eval_episodes=self.eval_episodes, eval_every=max(1, max(budget.values()) // self.evals))
        return config, budget

    def new_folder(self, config: PipelineConfig) -> str:
        """A new folder for one workflow Run: under ``out_dir``, or a new temporary folder."""
        if self.out_dir is None:
            return tempfile.mkdtemp(prefix="dacairl-workflow-")
        os.makedirs(self.out_dir, exist_ok=True)
        name = f"n{config.expert_size}-m{config.augmented_size}-seed{config.seed}-"
        return tempfile.mkdtemp(prefix=name, dir=self.out_dir)

    def run_workflow(self, values: dict, panel: TrainingPanel) -> str:
        """Run the DAC-AIRL workflow stage by stage in a new folder; Stop ends it at the next metrics row or the
        next stage."""
        stages_w = self.controls.stages
        panel.result = panel.trainer = panel.out_dir = None
        stages_w.value = 0
        config, budget = self.workflow_config(values)
        folder = self.new_folder(config)  # made after the config's checks (m > n, ...): a refused Run leaves none
        panel.out_dir = folder
        panel.output.append_stdout(f"DAC-AIRL workflow on {self.env_id} in {folder}\n")

        def on_row(_stage: str, step: int, metrics: dict[str, Any]) -> None:
            panel.callback(step, metrics)

        t0 = time.monotonic()
        for k, stage in enumerate(STAGES, 1):
            panel.phase = f"[{k}/{len(STAGES)}] {stage}"
            try:
                panel.check_stop()  # Stop pressed during a stage without metrics rows
            except StopTraining:
                return f"stopped before stage {stage} ({k - 1} of {len(STAGES)} done)"
            text = describe_stage(stage, config, outputs=False)
            panel.progress.value, panel.progress.max = 0, budget.get(stage, 1)
            if stage in budget:  # a training stage: the curve is its own
                panel.history = []
                panel.plot_title = f"{panel.phase}: {text}, seed {config.seed}"
                panel.draw()
            panel.status.value = f"running {panel.phase}: {text}"
            started = time.monotonic()
            try:
                result = run_pipeline(config, folder, until=stage, progress=False, callback=on_row,
                                      figure=save_comparison_figure)
            except StopTraining:
                last = panel.history[-1]["step"] if panel.history else 0
                return f"stopped in stage {stage} at step {last:,}"
            panel.progress.value = panel.progress.max
            stages_w.value = k
            panel.output.append_stdout(f"{panel.phase}: {text} ({time.monotonic() - started:.0f} s)\n")
        panel.result = result
        return self.show_workflow_result(panel, result, folder, time.monotonic() - t0)

    @staticmethod
    def show_workflow_result(panel: TrainingPanel, result: Any, folder: str, seconds: float) -> str:
        """Put the workflow's table and figure in the output area; the status line."""
        panel.output.append_stdout(f"\n{result.results['table']}\n")
        png = (Path(folder) / "comparison.png").read_bytes()
        panel.output.outputs += ({"output_type": "display_data", "metadata": {},
                                  "data": {"image/png": base64.b64encode(png).decode("ascii"),
                                           "text/plain": f"<comparison figure: {folder}/comparison.png>"}},)
        rows = {r["method"]: r["normal_mean"] for r in result.results["rows"]}
        return (f"done: {seconds:.0f} s; return DAC-AIRL {rows['DAC-AIRL']:.1f}, AIRL-only "
                f"{rows['AIRL-only']:.1f}, DAC {rows['DAC']:.1f}, expert {rows['expert']:.1f}")
