"""Browser check of ``dacairl.ui.widgets.training_panel``: render it in a real JupyterLab, press Run, look.

Not a pytest test (no ``test_`` prefix, never collected): it needs Chromium and Playwright, which the
project does not depend on, and takes about a minute. It checks what a headless widget test cannot:
that the panel renders in JupyterLab (no "Error displaying widget"), that its Run button trains from
the browser, that the live curve arrives there, and that the DAC-AIRL workflow runs from the browser
and shows its comparison table and figure. Set-up, once (Playwright in its own venv, driving
the system Chromium: do not run ``playwright install``)::

    apt-get install -y chromium
    python -m venv /work/venv-browser && /work/venv-browser/bin/pip install playwright

Run (``--jupyter``: the JupyterLab of the project's environment, whose kernel has ``dacairl``)::

    /work/venv-browser/bin/python tests/browser/check_widgets.py --jupyter /work/venv/bin/jupyter \\
        --screenshot /tmp/widget_check.png --pipeline-screenshot /tmp/widget_check_pipeline.png

It writes a scratch notebook to a temporary folder (never into the repository), starts
``jupyter lab --no-browser --port 8899`` there without a token, opens the notebook in headless
Chromium, runs the panel cell, clicks Run (DAC), waits for "done:", runs a second cell that prints
how many evaluation points the kernel recorded and takes the screenshot. Then it picks DAC-regulated
AIRL, clicks Run and, while it trains, Stop, and waits for "stopped at step". Last, it runs a third
cell, a panel whose first entry is a tiny DAC-AIRL workflow (seconds of training, its folder in the
scratch folder), clicks its Run, waits for "done:", checks that the output area holds the comparison
table and figure, and takes a screenshot of that cell (``--pipeline-screenshot``). The page as it is
at the end goes to ``<screenshot>_last.png``. It stops the server and exits 0 (or 1 with the
reasons). Look at the screenshots: the DAC curve should be in the first; the workflow's seven stage
lines, its table and its figure in the second.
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
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync"]


def notebook() -> dict:
    cells = [{"cell_type": "code", "execution_count": None, "id": f"cell{i}", "metadata": {}, "outputs": [],
              "source": src} for i, src in enumerate((PANEL_CELL, CHECK_CELL, WORKFLOW_CELL))]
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


def drive(page, url: str, train_timeout: float, screenshot: Path, pipeline_screenshot: Path,
          problems: list[str]) -> None:
    """Open the notebook, run the panel cell, press Run, wait for the end, run the check cell, screenshot;
    then train DAC-regulated AIRL and press Stop while it runs; then run the workflow cell, press its
    Run, wait for the end and screenshot it."""
    page.goto(url + "lab/tree/check.ipynb")
    page.locator(".jp-Notebook .jp-CodeCell .cm-content").first.wait_for(timeout=120_000)
    page.get_by_text(re.compile(r"\| Idle$")).first.wait_for(timeout=120_000)  # the status bar: kernel up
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


def check(url: str, chromium: str, screenshot: Path, pipeline_screenshot: Path,
          train_timeout: float) -> list[str]:
    """Drive the notebook in Chromium; returns the problems found (empty: all good)."""
    from playwright.sync_api import sync_playwright

    problems = []
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=chromium, args=CHROMIUM_ARGS)
        page = browser.new_page(viewport={"width": 1300, "height": 1100})
        try:
            drive(page, url, train_timeout, screenshot, pipeline_screenshot, problems)
        except Exception as exc:  # a timeout names the step that never came; the screenshot shows why
            problems.append(f"{type(exc).__name__}: {str(exc).splitlines()[0]}")
        last = screenshot.with_name(f"{screenshot.stem}_last{screenshot.suffix}")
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
    args = parser.parse_args()

    scratch = Path(tempfile.mkdtemp(prefix="dacairl-widget-check-"))
    (scratch / "nb").mkdir()
    (scratch / "nb" / "check.ipynb").write_text(json.dumps(notebook(), indent=1))
    url = f"http://localhost:{args.port}/"
    command = [args.jupyter, "lab", "--no-browser", f"--port={args.port}", "--IdentityProvider.token=",
               f"--ServerApp.root_dir={scratch / 'nb'}"] + (["--allow-root"] if os.geteuid() == 0 else [])
    log = scratch / "jupyter.log"
    server = subprocess.Popen(command, stdout=open(log, "w"), stderr=subprocess.STDOUT,
                              start_new_session=True, env={**os.environ, "OMP_NUM_THREADS": "1"})
    try:
        wait_for_server(url, 60)
        problems = check(url, args.chromium, args.screenshot, args.pipeline_screenshot, args.train_timeout)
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
