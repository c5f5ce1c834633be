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
import importlib
import inspect
import io
import math
import os
import textwrap
import threading
import time
import traceback
from dataclasses import fields, is_dataclass, replace
from typing import TYPE_CHECKING, Any, Callable, Mapping, Sequence

import ipywidgets as widgets

from .envs import SUPPORTED_ENVS

if TYPE_CHECKING:
    from .data import TransitionDataset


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

    from .data import collect_expert_dataset
    from .expert import expert_path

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

    from .plots import learning_curve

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
    raise ``StopTraining``; the run then ends and the panel says where it stopped. Run is disabled while
    a run is in progress and starts a fresh run afterwards. ``join(timeout)`` waits for the run.
    """

    def __init__(self, controls: dict[str, widgets.Widget], action: Callable[[dict, TrainingPanel], str],
                 title: str | None = None):
        self.stop_button = widgets.Button(description="Stop", icon="stop", disabled=True)
        self.stop_button.on_click(lambda _button: self.stop())
        self.progress = widgets.IntProgress(value=0, min=0, max=1, description="progress")
        self.figure = widgets.Image(format="png", layout=widgets.Layout(max_width="800px"))
        super().__init__(controls, action, title=title, buttons=[self.stop_button, self.progress],
                         body=[self.figure])
        self.history: list[dict[str, Any]] = []
        self.thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._drawn_at = 0.0
        self.plot_title = ""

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
        self.status.value = f"running: step {step:,} of {self.progress.max:,}"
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


#: Imitation algorithms a training panel offers: module, and the label shown in the dropdown.
ALGORITHMS = {
    "dac": ("dacairl.dac", "DAC"),
    "airl": ("dacairl.airl", "AIRL"),
    "mixed": ("dacairl.mixed", "DAC-regulated AIRL (mixed)"),
}


def load_algorithm(name: str) -> tuple[type, type]:
    """The trainer class and config class of an algorithm of ``ALGORITHMS``, imported now.

    The trainer is the class of the module whose ``algo`` is ``name`` (as ``DAC.algo == "dac"``); its
    config class is the annotation of its ``config`` attribute (as ``config: DACConfig``).
    """
    module_name, label = ALGORITHMS[name]
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise RuntimeError(f"{label} is not available: {module_name} cannot be imported ({exc}). "
                           f"Pick another algorithm.") from None
    for obj in vars(module).values():
        if isinstance(obj, type) and obj.__module__ == module_name and getattr(obj, "algo", None) == name:
            config_cls = inspect.get_annotations(obj, eval_str=True).get("config")
            if is_dataclass(config_cls):
                return obj, config_cls
    raise RuntimeError(f"{label} is not available: {module_name} has no trainer class with algo = {name!r} "
                       f"and a dataclass-annotated 'config' attribute")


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


def training_panel(env_id: str = "InvertedPendulum-v5", algos: Sequence[str] = ("dac", "airl", "mixed"), *,
                   expert: TransitionDataset | str | os.PathLike | None = None, expert_size: int = 5_000,
                   max_expert_size: int = 50_000, steps: int = 20_000, max_steps: int = 200_000,
                   seed: int = 0, evals: int = 10, eval_episodes: int = 5, eval_hardcore: bool = False,
                   settings: Mapping[str, Any] | None = None, data_seed: int = 0) -> TrainingPanel:
    """Train DAC, AIRL or DAC-regulated AIRL on ``env_id`` and watch the learning curve live.

    | argument      | meaning |
    |---|---|
    | env_id        | environment to train and evaluate on (normal terrain) |
    | algos         | the dropdown's algorithms, keys of ``ALGORITHMS`` ("mixed" needs ``dacairl.mixed``) |
    | expert        | ``TransitionDataset`` or file to train on; None: the shipped expert's rollouts (below) |
    | expert_size   | initial value of the expert-size slider (``max_expert_size`` its maximum) |
    | steps         | initial value of the env-steps slider (``max_steps`` its maximum) |
    | seed          | initial run seed |
    | evals         | evaluations per run (every ``steps // evals`` env steps), ``eval_episodes`` each |
    | eval_hardcore | also evaluate on the paper's hardcore seeds (BipedalWalker-v3) and plot it |
    | settings      | config fields set by name at any depth of the config, e.g. ``{"hidden": (32, 32)}`` |
    | data_seed     | seed of the expert rollouts collected when ``expert`` is None |

    Without ``expert``, Run collects ``expert size`` transitions of the shipped expert (kept for the
    next run of that size). ``settings["learning_starts"]`` defaults to ``python -m dacairl train``'s
    1,000 (the configs' 10,000 suits long runs only).

    A notebook writes ``training_panel()`` or ``training_panel(env_id="BipedalWalker-v3",
    algos=("dac", "mixed"), eval_hardcore=True)``. The alpha slider (the weight of DAC's actor loss in
    ``alpha * L_DAC + (1 - alpha) * L_AIRL``) is enabled for "mixed" only; if ``dacairl.mixed`` cannot be
    imported, choosing it and pressing Run says so in the output area. After a run, ``panel.result``
    is the ``TrainResult`` and ``panel.trainer`` the trainer (also after Stop: its learner holds the
    policy as it was). There is no augmented-size slider: the augmented set belongs to the DAC-AIRL
    workflow (``dacairl.pipeline.run_pipeline``: DAC, augmentation, two AIRL runs, in an output
    folder), which this panel of single runs does not drive.
    """
    from .adversarial import AdversarialConfig
    from .cli import TRAIN_LEARNING_STARTS
    from .learners import RunConfig

    for name in algos:
        if name not in ALGORITHMS:
            raise ValueError(f"unknown algorithm {name!r}; valid: {', '.join(ALGORITHMS)}")
    configs = {}  # the config classes that load now ("mixed" may not exist yet: Run then says so)
    for name in algos:
        try:
            configs[name] = load_algorithm(name)[1]
        except RuntimeError:
            pass
    settings = {"learning_starts": TRAIN_LEARNING_STARTS, **(settings or {})}
    unknown = set(settings) - set().union(*(field_names(c()) for c in configs.values()))
    if unknown:
        raise ValueError(f"settings {sorted(unknown)} name no field of the {'/'.join(configs)} configs")

    wide = {"description_width": "initial"}
    algo_w = widgets.Dropdown(options=[(ALGORITHMS[a][1], a) for a in algos], value=algos[0],
                              description="algorithm", style=wide)
    alpha_doc, alpha_default = "weight of DAC's actor loss: alpha L_DAC + (1 - alpha) L_AIRL", 0.5
    if "mixed" in configs:
        alpha_doc = field_doc(configs["mixed"], "alpha") or alpha_doc
        alpha_default = float(configs["mixed"]().alpha)
    alpha_w = widgets.FloatSlider(value=alpha_default, min=0.0, max=1.0, step=0.05, description="alpha",
                                  tooltip=alpha_doc, continuous_update=False,
                                  disabled=algo_w.value != "mixed")
    algo_w.observe(lambda change: setattr(alpha_w, "disabled", change["new"] != "mixed"), names="value")
    size_step = max(1, max_expert_size // 100)
    size_w = widgets.IntSlider(value=expert_size, min=size_step, max=max_expert_size, step=size_step,
                               description="expert size", continuous_update=False, style=wide,
                               tooltip=field_doc(AdversarialConfig, "expert_size"))
    steps_step = max(1, max_steps // 100)
    steps_w = widgets.IntSlider(value=steps, min=steps_step, max=max_steps, step=steps_step,
                                description="steps", continuous_update=False,
                                tooltip=field_doc(RunConfig, "total_steps"))
    seed_w = widgets.IntText(value=seed, description="seed", tooltip=field_doc(RunConfig, "seed"),
                             layout=widgets.Layout(width="160px"))

    datasets: dict[int, Any] = {}

    def expert_data(size: int, panel: TrainingPanel):
        if expert is not None:
            if not datasets:
                from .data import TransitionDataset, load_dataset

                given = isinstance(expert, TransitionDataset)
                datasets[0] = expert if given else load_dataset(expert, env_id=env_id)
            return datasets[0]
        if size not in datasets:
            from .data import collect_expert_dataset

            panel.output.append_stdout(f"collecting {size:,} transitions of the shipped {env_id} expert\n")
            datasets[size] = collect_expert_dataset(env_id, size, seed=data_seed, progress=False)
        return datasets[size]

    def train(values: dict, panel: TrainingPanel) -> str:
        algo, n = values["algo"], values["expert_size"]
        trainer_cls, config_cls = load_algorithm(algo)
        chosen = {**settings, "expert_size": n}
        if algo == "mixed":
            chosen["alpha"] = values["alpha"]
        config = with_fields(config_cls(), chosen)
        data = expert_data(n, panel)
        run = RunConfig(env_id=env_id, total_steps=values["steps"], seed=values["seed"],
                        eval_every=max(1, values["steps"] // evals), eval_episodes=eval_episodes,
                        eval_hardcore=eval_hardcore, log_every=max(1, values["steps"] // 100))
        panel.result = panel.trainer = None
        panel.trainer = trainer_cls(data, config)
        panel.progress.max = run.total_steps
        mix = f", alpha {values['alpha']:g}" if algo == "mixed" else ""
        panel.plot_title = f"{ALGORITHMS[algo][1]}{mix}: {env_id}, {n:,} expert transitions, seed {run.seed}"
        panel.draw()
        panel.check_stop()  # Stop pressed while the data was collected
        panel.result = panel.trainer.train(run, progress=False, callback=panel.callback)
        final = panel.curve["eval/return_mean"][-1] if panel.history else float("nan")
        result = panel.result
        return f"done: {result.steps:,} steps, {result.wall_time_s:.0f} s, final evaluation {final:.1f}"

    panel = TrainingPanel({"algo": algo_w, "alpha": alpha_w, "expert_size": size_w, "steps": steps_w,
                           "seed": seed_w}, train, title=f"Train an imitation learner on {env_id}")
    panel.result = panel.trainer = None
    return panel

