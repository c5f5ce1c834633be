"""ipywidgets panels for the labs: one line in a notebook, e.g. ``dataset_panel()``.

Conventions every panel follows: sliders use ``continuous_update=False`` (a drag fires once, on
release); a Run/Collect button starts the work; errors raised in a callback are shown in the panel's
output area (an ipywidgets callback's exception is otherwise lost in the kernel log); and every panel
is a plain ``ipywidgets.VBox`` that tests can drive headlessly by setting ``.value`` and calling
``.click()`` on its ``run_button``.
"""

from __future__ import annotations

import traceback
from typing import Callable

import ipywidgets as widgets

from .envs import SUPPORTED_ENVS


class Panel(widgets.VBox):
    """A control row, a Run button and an output area; ``action(values, output)`` does the work."""

    def __init__(self, controls: dict[str, widgets.Widget], action: Callable[[dict, widgets.Output], None],
                 button_label: str = "Run", title: str | None = None):
        self.controls = controls
        self.output = widgets.Output(layout=widgets.Layout(border="1px solid #ddd", min_height="60px"))
        self.run_button = widgets.Button(description=button_label, button_style="primary", icon="play")
        self.status = widgets.HTML("")
        self._action = action
        self.error: Exception | None = None
        self.run_button.on_click(self._on_click)
        header = [widgets.HTML(f"<b>{title}</b>")] if title else []
        super().__init__(header + [widgets.HBox(list(controls.values())),
                                   widgets.HBox([self.run_button, self.status]), self.output])

    def values(self) -> dict:
        return {name: w.value for name, w in self.controls.items()}

    def _on_click(self, _button=None) -> None:
        self.run_button.disabled = True
        self.status.value = "running ..."
        self.output.clear_output(wait=True)
        self.error = None
        try:
            with self.output:
                self._action(self.values(), self.output)
            self.status.value = "done"
        except Exception as exc:  # shown to the student in the panel, not lost in the kernel log
            # append_stdout works with or without a kernel (a `with output:` block needs one)
            self.output.append_stdout("".join(traceback.format_exception_only(type(exc), exc)))
            self.status.value = f"<span style='color:#b00'>error: {type(exc).__name__}</span>"
            self.error = exc
        finally:
            self.run_button.disabled = False

    def click(self) -> None:
        """Press the Run button (what a test or a script does)."""
        self.run_button.click()


def dataset_panel(default_env: str = "BipedalWalker-v3", default_size: int = 5_000, max_size: int = 200_000,
                  seed: int = 0) -> Panel:
    """Pick an env and a data size, collect expert transitions, show their statistics."""
    from IPython.display import display

    from .data import collect_expert_dataset
    from .expert import expert_path

    env = widgets.Dropdown(options=[e for e in SUPPORTED_ENVS if expert_path(e).exists()] or list(SUPPORTED_ENVS),
                           value=default_env, description="env")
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
