"""Browser check of the notebook widgets: the training panel, the results explorer, the lesson controls.

Not a pytest test (no ``test_`` prefix, never collected): it needs Chromium and Playwright, which the
project does not depend on, and takes a minute or two. It checks what a headless widget test cannot: that
each widget renders in JupyterLab (no "Error displaying widget", no traceback), answers the browser, and
redraws in time:

- ``dacairl.ui.widgets.training_panel``: its Run button trains from the browser, the live curve arrives
  there, Stop stops a run, and the DAC-AIRL workflow runs from the browser and shows its comparison table
  and figure;
- ``dacairl.ui.explorer.explorer()``: the terrain toggle and the experiment dropdown, changed from the
  browser, redraw the curves image and the returns table within ``--redraw-limit`` seconds (timed in the
  browser, from the click to the new image and text), and a grid point that was not run shows "not run"
  and its ``python -m dacairl sweep`` command;
- ``dacairl.ui.lessons``: the sliders of ``gradient_penalty_control()``, ``absorbing_control()`` and
  ``alpha_control()`` (one arrow-key step on the handle) and the absorbing checkbox each redraw the figure
  and the caption, without an error line, within ``--redraw-limit`` seconds.

Set-up, once (Playwright in its own venv, driving the system Chromium: do not run ``playwright install``)::

    apt-get install -y chromium
    python -m venv /work/venv-browser && /work/venv-browser/bin/pip install playwright

Run (``--jupyter``: the JupyterLab of the project's environment, whose kernel has ``dacairl``;
``--skip-training``: the explorer and the lesson controls only, in seconds)::

    /work/venv-browser/bin/python tests/browser/check_widgets.py --jupyter /work/main/.venv/bin/jupyter \\
        --screenshot /tmp/widget_check.png --pipeline-screenshot /tmp/widget_check_pipeline.png

It writes a scratch notebook and a JupyterLab config of its own (no news pop-up) to a temporary folder
(never into the repository), starts ``jupyter lab --no-browser --port 8899`` there without a token and
opens the notebook in headless Chromium. The training panel: it runs the panel cell, clicks Run (DAC),
waits for "done:", runs a second cell that prints how many evaluation points the kernel recorded and
takes the screenshot; then it picks DAC-regulated AIRL, clicks Run and, while it trains, Stop, and waits
for "stopped at step"; then it runs a third cell, a panel whose first entry is a tiny DAC-AIRL workflow
(seconds of training, its folder in the scratch folder), clicks its Run, waits for "done:", checks that
the output area holds the comparison table and figure, and screenshots that cell
(``--pipeline-screenshot``). The explorer (domain-shift, paper size, hardcore terrain): it clicks the
terrain's "normal", waits for the new figure and "final normal" in the table (``<screenshot>_explorer``),
then selects the experiment sample-efficiency, whose grid point has no published run, and waits for its
``python -m dacairl sweep`` command beside "not run (no published record)"
(``<screenshot>_explorer_not_run``). The lessons: it runs the three cells, moves each control and waits
for the new figure and caption (``<screenshot>_lessons_4``, ``_lessons_5``, ``_lessons_6``, one per
cell). A last cell prints the kernel's own redraw times (``last_redraw_s``). The page as it is at the end
goes to ``<screenshot>_last``. It stops the server and exits 0 (or 1 with the reasons). Look at the
screenshots: the DAC curve should be in the first; the workflow's seven stage lines, its table and its
figure in the pipeline one; the domain-shift curves, returns table and two filmstrips in the explorer's;
the "no published run" figure and two sweep commands in its not-run one; the two decision surfaces, the
chain values and margins, and the two weighted losses in the lessons'.

What it gave, six runs on a 2-core machine under load (a test run and two training runs beside it),
browser times from the click to the new figure (and the explorer's text): the explorer redrew in
0.3-0.6 s (terrain) and 0.2-0.4 s (experiment; 0.2-0.4 s in the kernel, 0.13 s of it CPU); the
gradient-penalty slider in 0.9-2.4 s (it trains a toy discriminator: 0.6-0.8 s of CPU, the rest waiting
for a core), the absorbing slider and checkbox in 0.5-0.7 s, the alpha slider in 0.5-0.8 s; no widget
showed an error.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path
from typing import Callable

PANEL_CELL = """\
from dacairl.ui.widgets import training_panel
TINY = {"hidden": (32, 32), "learning_starts": 300, "disc_batch_size": 64, "batch_size": 64}
panel = training_panel(algos=("dac", "airl", "mixed"), steps=3_000, max_steps=10_000, expert_size=1_000,
                       max_expert_size=10_000, evals=6, eval_episodes=2, settings=TINY)
panel"""
CHECK_CELL = """\
evals = [v for v in panel.curve["eval/return_mean"] if v == v]
bar = panel.progress
print(f"kernel: {len(panel.history)} rows, {len(evals)} evaluations, progress {bar.value}/{bar.max}")"""
WORKFLOW_CELL = """\
from dataclasses import replace
from dacairl.ui.demo import DEMO_WORKFLOW
TINY_WORKFLOW = replace(DEMO_WORKFLOW, expert_size=200, augmented_size=1_000, dac_steps=1_000,
                        airl_steps=2_048, ppo_n_steps=512, learning_starts=300)
workflow = training_panel(algos=("dac-airl", "dac"), workflow=TINY_WORKFLOW, evals=4, eval_episodes=2,
                          out_dir="runs")  # in the scratch folder, removed at the end
workflow"""
EXPLORER_CELL = """\
from dacairl.ui.explorer import explorer
results = explorer()  # domain-shift (paper): published runs, hardcore terrain
results"""
PENALTY_CELL = """\
from dacairl.ui.lessons import absorbing_control, alpha_control, gradient_penalty_control
penalty = gradient_penalty_control()
penalty"""
ABSORBING_CELL = """\
absorbing = absorbing_control()
absorbing"""
ALPHA_CELL = """\
alpha = alpha_control()
alpha"""
TIMES_CELL = """\
for name, widget in (("explorer", results), ("gradient penalty", penalty), ("absorbing", absorbing),
                     ("alpha", alpha)):
    print(f"kernel: {name} redraw {widget.last_redraw_s:.3f} s (CPU {widget.last_redraw_cpu_s:.3f} s)")"""
CELLS = (PANEL_CELL, CHECK_CELL, WORKFLOW_CELL, EXPLORER_CELL, PENALTY_CELL, ABSORBING_CELL, ALPHA_CELL,
         TIMES_CELL)
EXPLORER, PENALTY, ABSORBING, ALPHA, TIMES = range(3, 8)  # the cells' indices
#: The lesson cells: (cell, name, how its control is moved from the browser).
LESSONS = ((PENALTY, "gradient penalty", "slider"), (ABSORBING, "absorbing (reward shift)", "slider"),
           (ABSORBING, "absorbing (checkbox)", "checkbox"), (ALPHA, "alpha", "slider"))
#: Armed before a browser action: records, in the browser's clock, when the cell's first image (the figure
#: a redraw replaces) gets a new src and when the cell's text first holds ``needle``.
ARM_REDRAW = """([root, needle]) => {
  const img = root.querySelector("img.widget-image");
  const old = img ? img.getAttribute("src") : null;
  const t0 = performance.now();
  const state = window.__redraw = {image: null, text: null};
  const observer = new MutationObserver(() => {
    const now = (performance.now() - t0) / 1000;
    if (state.image === null && img && img.getAttribute("src") !== old) state.image = now;
    if (state.text === null && needle && root.innerText.includes(needle)) state.text = now;
    if (state.image !== null && (state.text !== null || !needle)) observer.disconnect();
  });
  observer.observe(root, {subtree: true, childList: true, attributes: true, characterData: true});
}"""
REDRAWN = "needle => window.__redraw.image !== null && (window.__redraw.text !== null || !needle)"
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync"]


def notebook() -> dict:
    cells = [{"cell_type": "code", "execution_count": None, "id": f"cell{i}", "metadata": {}, "outputs": [],
              "source": src} for i, src in enumerate(CELLS)]
    return {"cells": cells, "nbformat": 4, "nbformat_minor": 5,
            "metadata": {"kernelspec": {"name": "python3", "display_name": "Python 3", "language": "python"}}}


def wait_for_server(url: str, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            with urllib.request.urlopen(url + "api/status", timeout=2):
                return
        except OSError:
            time.sleep(0.5)
    raise RuntimeError(f"jupyter lab did not answer at {url} within {timeout:.0f} s")


def run_cell(page, index: int) -> None:
    """Put the cursor in code cell ``index`` and run it with Shift+Enter."""
    page.locator(".jp-Notebook .jp-CodeCell .cm-content").nth(index).click()
    page.keyboard.press("Shift+Enter")


def open_notebook(page, url: str) -> None:
    """Open the scratch notebook and wait until its kernel is up."""
    page.goto(url + "lab/tree/check.ipynb")
    page.locator(".jp-Notebook .jp-CodeCell .cm-content").first.wait_for(timeout=120_000)
    page.get_by_text(re.compile(r"\| Idle$")).first.wait_for(timeout=120_000)  # the status bar: kernel up


def code_cell(page, index: int):
    return page.locator(".jp-Notebook .jp-CodeCell").nth(index)


def timed_redraw(page, cell, action: Callable[[], None], needle: str | None,
                 timeout: float) -> tuple[float, float]:
    """Run ``action`` (a click, a key press) and wait until the cell's figure is replaced and, if given, its
    text holds ``needle``; returns both times in seconds, measured in the browser from just before the
    action."""
    page.evaluate(ARM_REDRAW, [cell.element_handle(), needle])
    action()
    page.wait_for_function(REDRAWN, arg=needle, timeout=timeout * 1000)
    times = page.evaluate("() => window.__redraw")
    return times["image"], times["text"] if needle else times["image"]


def widget_problems(cell, what: str) -> list[str]:
    """What is wrong in a widget cell's output area: the front end's error, a traceback, the widget's own
    error line (the explorer and the lesson controls show an exception in red instead of raising it)."""
    problems = []
    if cell.get_by_text("Error displaying widget").count():
        problems.append(f"{what}: 'Error displaying widget' shown")
    if "Traceback" in cell.locator(".jp-OutputArea").inner_text():
        problems.append(f"{what}: a traceback in the output area")
    shown = cell.locator("span[style*='color:#b00']")
    if shown.count():
        problems.append(f"{what}: the widget shows an error: {shown.first.inner_text()!r}")
    return problems


def drive_training(page, train_timeout: float, screenshot: Path, pipeline_screenshot: Path,
                   problems: list[str]) -> None:
    """Run the panel cell, press Run, wait for the end, run the check cell, screenshot; then train
    DAC-regulated AIRL and press Stop while it runs; then run the workflow cell, press its Run, wait for the
    end and screenshot it."""
    run_cell(page, 0)
    run = page.locator("button.widget-button", has_text="Run")
    run.wait_for(timeout=120_000)
    if page.get_by_text("Error displaying widget").count():
        problems.append("'Error displaying widget' shown after the panel cell ran")
    run.click()
    status = page.locator(".widget-html-content", has_text=re.compile(r"^(done|error|stopped)"))
    status.wait_for(timeout=train_timeout * 1000)
    text = status.inner_text()
    print("panel status:", text)
    if not text.startswith("done"):
        problems.append(f"the run did not finish: status {text!r}")
    if not page.locator(".widget-image").evaluate("img => img.naturalWidth"):
        problems.append("the live curve (the panel's image) is empty")
    run_cell(page, 1)
    kernel = page.locator(".jp-OutputArea-output", has_text="kernel:")
    kernel.wait_for(timeout=60_000)
    print(kernel.inner_text())
    if " 0 evaluations" in kernel.inner_text():
        problems.append("the kernel recorded no evaluation point")
    if page.get_by_text("Error displaying widget").count():
        problems.append("'Error displaying widget' shown")
    page.screenshot(path=str(screenshot))
    print("screenshot:", screenshot)

    # Stop while training: the click is served while the run's thread trains (the kernel is free)
    page.locator(".widget-dropdown select").select_option(label="DAC-regulated AIRL (mixed)")
    run.click()
    page.locator(".widget-html-content", has_text=re.compile(r"^running: step")).wait_for(timeout=120_000)
    page.locator("button.widget-button", has_text="Stop").click()
    status = page.locator(".widget-html-content", has_text=re.compile(r"^(done|error|stopped)"))
    status.wait_for(timeout=120_000)
    print("after Stop:", status.inner_text())
    if not status.inner_text().startswith("stopped at step"):
        problems.append(f"Stop did not stop the run: status {status.inner_text()!r}")

    # The DAC-AIRL workflow: its panel in the third cell, every locator inside that cell
    run_cell(page, 2)
    cell = page.locator(".jp-Notebook .jp-CodeCell").nth(2)
    run = cell.locator("button.widget-button", has_text="Run")
    run.wait_for(timeout=120_000)
    if cell.get_by_text("Error displaying widget").count():
        problems.append("'Error displaying widget' shown after the workflow cell ran")
    if cell.locator(".widget-slider", has_text="augmented size m").count() != 1:
        problems.append("the workflow panel shows no augmented-size slider")
    run.click()
    training = cell.locator(".widget-html-content", has_text=re.compile(r"^running \[2/7\] dac"))
    training.wait_for(timeout=120_000)  # the stage is shown while it runs
    status = cell.locator(".widget-html-content", has_text=re.compile(r"^(done|error|stopped)"))
    status.wait_for(timeout=train_timeout * 1000)
    print("workflow status:", status.inner_text())
    if not status.inner_text().startswith("done"):
        problems.append(f"the workflow did not finish: status {status.inner_text()!r}")
    text = cell.inner_text()
    for needle in ("[7/7] report:", "augmented.npz (1,000)", "AIRL-only"):
        if needle not in text:
            problems.append(f"the workflow's output area lacks {needle!r}")
    figure = cell.locator(".jp-RenderedImage img")
    if not figure.count() or not figure.first.evaluate("img => img.naturalWidth"):
        problems.append("the workflow's comparison figure is not in its output area")
    if cell.get_by_text("Error displaying widget").count():
        problems.append("'Error displaying widget' shown in the workflow cell")
    page.set_viewport_size({"width": 1300, "height": 2400})  # the whole cell: panel, table and figure
    cell.scroll_into_view_if_needed()
    cell.screenshot(path=str(pipeline_screenshot))
    print("screenshot:", pipeline_screenshot)




def cell_screenshot(page, cell, path: Path) -> None:
    """A screenshot of the whole cell (a tall viewport: the notebook clips what it scrolls out of view)."""
    page.set_viewport_size({"width": 1300, "height": 2400})
    cell.scroll_into_view_if_needed()
    cell.screenshot(path=str(path))
    print("screenshot:", path)


def drive_explorer(page, redraw_limit: float, screenshot: Path, not_run_screenshot: Path,
                   problems: list[str]) -> None:
    """Run the explorer cell; from the browser, switch the terrain to normal (screenshot), then the experiment
    to sample-efficiency, which has no published run (screenshot); check each redraw and time it."""
    run_cell(page, EXPLORER)
    cell = code_cell(page, EXPLORER)
    figure = cell.locator("img.widget-image").first
    figure.wait_for(timeout=120_000)
    cell.get_by_text("final hardcore").first.wait_for(timeout=60_000)  # the published runs' returns table
    problems += widget_problems(cell, "explorer")
    if not figure.evaluate("img => img.naturalWidth"):
        problems.append("explorer: the curves image is empty")
    shown = sum(img.evaluate("img => img.naturalWidth") > 0 for img in cell.locator("img.widget-image").all())
    print(f"explorer: {shown - 1} filmstrips shown at domain-shift (paper)")

    normal = cell.locator(".widget-toggle-button", has_text="normal")
    image_s, table_s = timed_redraw(page, cell, normal.click, "final normal", 60)
    print(f"explorer: terrain -> normal: figure redrawn in {image_s:.2f} s, table in {table_s:.2f} s "
          "(browser)")
    if "final hardcore" in cell.inner_text():
        problems.append("explorer: the table still shows the hardcore terrain after the toggle")
    cell_screenshot(page, cell, screenshot)

    # domain-shift shows "not run" too (its current DAC preset is unpublished): wait for the new command
    experiment = cell.locator(".widget-dropdown", has_text="experiment").locator("select")
    command = "python -m dacairl sweep sample-efficiency"
    image_s2, text_s = timed_redraw(page, cell, lambda: experiment.select_option(label="sample-efficiency"),
                                    command, 60)
    print(f"explorer: experiment -> sample-efficiency: figure redrawn in {image_s2:.2f} s, "
          f"its sweep command shown in {text_s:.2f} s (browser)")
    text = cell.inner_text()
    for needle in ("sample-efficiency_paper_dac", ": not run (no published record)",
                   "No published run at this grid point"):
        if needle not in text:
            problems.append(f"explorer: the unrun grid point lacks {needle!r}")
    if "domain-shift_paper" in text:
        problems.append("explorer: domain-shift's runs are still shown after the experiment changed")
    slowest = max(image_s, table_s, image_s2, text_s)
    if slowest > redraw_limit:
        problems.append(f"explorer: a redraw took {slowest:.2f} s in the browser (limit {redraw_limit:g} s)")
    problems += widget_problems(cell, "explorer")
    cell_screenshot(page, cell, not_run_screenshot)


def drive_lessons(page, redraw_limit: float, screenshot: Path, problems: list[str]) -> None:
    """Run the three lesson cells; from the browser, move each slider one step (arrow key on its handle) and
    toggle the absorbing checkbox; check each redraws its figure and caption, with no error; screenshot each
    cell (``<screenshot>_<cell index>.png``)."""
    for index in (PENALTY, ABSORBING, ALPHA):
        run_cell(page, index)
        code_cell(page, index).locator("img.widget-image").first.wait_for(timeout=120_000)
    for index, name, control in LESSONS:
        cell = code_cell(page, index)
        caption = cell.locator(".widget-html-content").last  # the caption, under the figure
        figure = cell.locator("img.widget-image").first
        figure.evaluate("img => img.complete || new Promise(r => img.onload = r)")
        problems += widget_problems(cell, name)
        before = caption.inner_text()
        if control == "slider":
            handle = cell.locator(".noUi-handle").first
            action = lambda: (handle.focus(), handle.press("ArrowRight"))
        else:
            action = cell.locator(".widget-checkbox input[type=checkbox]").click
        try:
            seconds, _ = timed_redraw(page, cell, action, None, 60)
            page.wait_for_function("([el, old]) => el.innerText !== old",
                                   arg=[caption.element_handle(), before], timeout=30_000)
        except Exception as exc:  # the timeout: the figure or the caption was not redrawn
            problems.append(f"{name}: no redraw after the {control} moved ({type(exc).__name__})")
            problems += widget_problems(cell, name)
            continue
        print(f"{name}: {control} moved, figure redrawn in {seconds:.2f} s (browser); caption: "
              f"{caption.inner_text()[:90]!r}...")
        if seconds > redraw_limit:
            problems.append(f"{name}: the redraw took {seconds:.2f} s in the browser "
                            f"(limit {redraw_limit:g} s)")
        problems += widget_problems(cell, name)
    for index in (PENALTY, ABSORBING, ALPHA):
        cell_screenshot(page, code_cell(page, index), derived(screenshot, str(index)))


def drive_times(page) -> None:
    """Run the cell that prints the kernel's own redraw times (``last_redraw_s``) of the four widgets."""
    run_cell(page, TIMES)
    output = code_cell(page, TIMES).locator(".jp-OutputArea-output")
    output.first.wait_for(timeout=60_000)
    code_cell(page, TIMES).get_by_text("kernel: alpha").wait_for(timeout=60_000)
    print(output.first.inner_text())


def derived(screenshot: Path, name: str) -> Path:
    """``<screenshot>_<name>.png`` beside ``screenshot``."""
    return screenshot.with_name(f"{screenshot.stem}_{name}{screenshot.suffix}")


def check(url: str, chromium: str, screenshot: Path, pipeline_screenshot: Path, train_timeout: float,
          redraw_limit: float, training: bool) -> list[str]:
    """Drive the notebook in Chromium; returns the problems found (empty: all good)."""
    from playwright.sync_api import sync_playwright

    problems = []
    parts = [lambda page: drive_explorer(page, redraw_limit, derived(screenshot, "explorer"),
                                         derived(screenshot, "explorer_not_run"), problems),
             lambda page: drive_lessons(page, redraw_limit, derived(screenshot, "lessons"), problems),
             drive_times]
    if training:
        parts.insert(0, lambda page: drive_training(page, train_timeout, screenshot, pipeline_screenshot,
                                                    problems))
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=chromium, args=CHROMIUM_ARGS)
        page = browser.new_page(viewport={"width": 1300, "height": 1100})
        try:
            open_notebook(page, url)
            for part in parts:
                try:
                    part(page)
                except Exception as exc:  # a timeout names the step that never came; the screenshot shows why
                    problems.append(f"{type(exc).__name__}: {str(exc).splitlines()[0]}")
        except Exception as exc:
            problems.append(f"{type(exc).__name__}: {str(exc).splitlines()[0]}")
        last = derived(screenshot, "last")
        page.screenshot(path=str(last))
        print("screenshot:", last)
        browser.close()
    return problems


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jupyter", default=shutil.which("jupyter") or "jupyter",
                        help="jupyter executable of the environment that has dacairl (default: on PATH)")
    parser.add_argument("--chromium", default="/usr/bin/chromium", help="Chromium executable")
    parser.add_argument("--port", type=int, default=8899)
    parser.add_argument("--screenshot", type=Path, default=Path("/tmp/widget_check.png"))
    parser.add_argument("--pipeline-screenshot", type=Path, default=Path("/tmp/widget_check_pipeline.png"))
    parser.add_argument("--train-timeout", type=float, default=300.0, help="seconds to wait for the run")
    parser.add_argument("--redraw-limit", type=float, default=3.0,
                        help="seconds a redraw of the explorer or a lesson control may take in the browser")
    parser.add_argument("--skip-training", action="store_true",
                        help="check only the explorer and the lesson controls (no training panel, seconds)")
    args = parser.parse_args()

    scratch = Path(tempfile.mkdtemp(prefix="dacairl-widget-check-"))
    (scratch / "nb").mkdir()
    (scratch / "nb" / "check.ipynb").write_text(json.dumps(notebook(), indent=1))
    (scratch / "config" / "labconfig").mkdir(parents=True)  # its own config: no news pop-up over the cells
    (scratch / "config" / "labconfig" / "page_config.json").write_text(json.dumps(
        {"disabledExtensions": {"@jupyterlab/apputils-extension:announcements": True}}))
    url = f"http://localhost:{args.port}/"
    command = [args.jupyter, "lab", "--no-browser", f"--port={args.port}", "--IdentityProvider.token=",
               f"--ServerApp.root_dir={scratch / 'nb'}"] + (["--allow-root"] if os.geteuid() == 0 else [])
    log = scratch / "jupyter.log"
    env = {**os.environ, "OMP_NUM_THREADS": "1", "JUPYTER_CONFIG_DIR": str(scratch / "config")}
    server = subprocess.Popen(command, stdout=open(log, "w"), stderr=subprocess.STDOUT,
                              start_new_session=True, env=env)
    try:
        wait_for_server(url, 60)
        problems = check(url, args.chromium, args.screenshot, args.pipeline_screenshot, args.train_timeout,
                         args.redraw_limit, not args.skip_training)
    except RuntimeError:
        print(log.read_text()[-3000:])
        raise
    finally:
        os.killpg(server.pid, signal.SIGTERM)  # the server and the kernel it started, nothing else
        try:
            server.wait(20)
        except subprocess.TimeoutExpired:
            os.killpg(server.pid, signal.SIGKILL)
        shutil.rmtree(scratch, ignore_errors=True)
    for problem in problems:
        print("PROBLEM:", problem)
    print("OK" if not problems else "FAILED")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
