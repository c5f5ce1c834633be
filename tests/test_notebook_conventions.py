"""The lab notebooks follow the project's conventions: layout, stored outputs, and what nbval compares.

nbval compares a cell's stored output with a fresh run; the stored outputs come from one machine and CI runs
on another, so no compared output may be a number of a chaotic rollout (see docs/testing.md)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from nbval.plugin import find_comment_markers, find_metadata_tags, get_sanitize_patterns

NOTEBOOKS = sorted((Path(__file__).resolve().parent.parent / "notebooks").glob("*.ipynb"))


def test_there_are_notebooks_in_order():
    names = [p.name for p in NOTEBOOKS]
    assert names[:2] == ["00_environments.ipynb", "01_expert_data.ipynb"]
    prefixes = [n.split("_")[0] for n in names]
    assert prefixes == sorted(prefixes) and len(set(prefixes)) == len(prefixes)


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_layout(path):
    nb = json.loads(path.read_text())
    code = [c for c in nb["cells"] if c["cell_type"] == "code"]
    assert nb["cells"][0]["cell_type"] == "markdown", "opens with a title and what the lab is about"
    assert "import" in "".join(code[0]["source"]), "first code cell: imports and seed"
    assert "SEED" in "".join(code[0]["source"])
    params = code[1]
    assert "parameters" in params["metadata"].get("tags", []), "second code cell is tagged `parameters`"
    assert "QUICK" in "".join(params["source"])
    assert any("Try this" in "".join(c["source"]) for c in nb["cells"] if c["cell_type"] == "markdown")


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_is_stored_executed_without_widget_state(path):
    nb = json.loads(path.read_text())
    code = [c for c in nb["cells"] if c["cell_type"] == "code"]
    assert "widgets" not in nb["metadata"], "widget state is not stored"
    assert any(c["outputs"] for c in code), "stored with outputs (run `python -m dacairl notebooks`)"
    for c in code:
        if c["outputs"]:
            assert c["execution_count"] is not None, "nbval refuses outputs whose count is null"
        assert not any(o.get("output_type") == "error" for o in c["outputs"])


# -- what nbval compares is the same on every CPU and thread count ----------------------------------------

#: Calls that roll out a policy or train one. A rollout of BipedalWalker or Hopper is chaotic: the last bits
#: of a matrix product (which differ between CPUs' kernels and thread counts) change its returns and lengths.
ROLLOUT_CALL = re.compile(r"\b(evaluate\w*|rollout\w*|collect_expert_dataset|collect_dataset|augment"
                          r"|run_pipeline|sweep|train\w*)\s*\(")
#: nbval compares every output field but these (its defaults without --nbdime).
UNCOMPARED_FIELDS = {"image/png", "image/jpeg", "application/vnd.jupyter.widget-view+json"}
FIGURE_REPR = re.compile(r"<Figure size \d+x\d+ with \d+ Axes>")
SANITIZE_PATTERNS = get_sanitize_patterns((Path(__file__).resolve().parent / "nbval_sanitize.cfg").read_text())


def compared_text(cell: dict) -> str:
    """The stored output text of ``cell`` that nbval compares, after the sanitize file ("" if ignored)."""
    markers = dict(find_metadata_tags(cell["metadata"])) | dict(find_comment_markers("".join(cell["source"])))
    if markers.get("skip") or markers.get("check") is False:
        return ""
    texts = []
    for output in cell["outputs"]:
        if output["output_type"] == "stream":
            texts.append("".join(output["text"]))
        for field, value in output.get("data", {}).items():
            if field not in UNCOMPARED_FIELDS:
                texts.append(value if isinstance(value, str) else "".join(value))
    text = "\n".join(texts)
    for regex, replacement in SANITIZE_PATTERNS:
        text = re.sub(regex, replacement, text)
    return text


def rollout_cells_with_compared_numbers(nb: dict) -> list[int]:
    """Indices (among code cells) of cells that roll out or train and whose compared output shows a number.

    Such a cell must carry the ``nbval-ignore-output`` tag (and assert what holds on every CPU), or print no
    number of the rollout; a figure's repr (its size and axes) is not one.
    """
    code = [c for c in nb["cells"] if c["cell_type"] == "code"]
    return [i for i, c in enumerate(code) if ROLLOUT_CALL.search("".join(c["source"]))
            and re.search(r"\d", FIGURE_REPR.sub("", compared_text(c)))]


def synthetic_notebook(source: str, stdout: str, tags: tuple[str, ...] = ()) -> dict:
    """A title, a first code cell, and code cell 1: ``source`` with ``tags``, stored with ``stdout``."""
    return {"cells": [{"cell_type": "markdown", "metadata": {}, "source": "# a lab"},
                      {"cell_type": "code", "metadata": {}, "source": "SEED = 0", "outputs": []},
                      {"cell_type": "code", "metadata": {"tags": list(tags)}, "source": source,
                       "outputs": [{"output_type": "stream", "name": "stdout", "text": stdout}]}]}


def flagged(source: str, stdout: str, tags: tuple[str, ...] = ()) -> list[int]:
    return rollout_cells_with_compared_numbers(synthetic_notebook(source, stdout, tags))


def test_the_rule_flags_an_untagged_rollout_that_prints_its_returns():
    line = "BipedalWalker-v3 (normal, 3 episodes): return 307.7 +- 0.5 [min 307.3, max 308.4], length 840\n"
    source = "r = evaluate(expert, 'BipedalWalker-v3', episodes=3)\nprint(r)"
    assert flagged(source, line) == [1]
    assert flagged(source, line, ("nbval-ignore-output",)) == []
    assert flagged(source, line, ("nbval-skip",)) == []
    assert flagged("# NBVAL_IGNORE_OUTPUT\n" + source, line) == []
    # training too, and every rollout entry point of the library
    assert flagged("result = DAC(expert, config).train(run)\nprint(result.final_eval['mean'])", "-176.1\n") == [1]
    for call in ("collect_expert_dataset(ENV_ID, 5000)", "collect_dataset(policy, ENV_ID, 301)",
                 "envs.rollout_frames(policy.act, ENV_ID)", "run_pipeline(config, out)",
                 "sweep('sanity', 'quick', out)", "evaluate_hardcore_seeds(policy)", "augment(dac, expert, 6000)"):
        assert flagged(f"x = {call}\nprint(x)", "size 5000\n") == [1], call


def test_the_rule_lets_through_what_is_the_same_on_every_cpu():
    source = "r = evaluate(expert, 'BipedalWalker-v3', episodes=3)\nassert r.min >= 300\nprint('invariants hold')"
    assert flagged(source, "invariants hold\n") == []
    figure = {"output_type": "display_data", "metadata": {},
              "data": {"image/png": "iVBORw0KGgo=", "text/plain": "<Figure size 1200x260 with 1 Axes>"}}
    nb = synthetic_notebook("frames, ret = envs.rollout_frames(expert.act, ENV_ID)\nplots.show_frames(frames)", "")
    nb["cells"][2]["outputs"] = [figure]
    assert rollout_cells_with_compared_numbers(nb) == []
    # a table read from assets/results/ is recorded text: compared, whatever numbers it holds
    assert flagged("print(final_table(records))", "309.2\n") == []
    # the sanitize file's masks apply first: a wall time is masked
    assert flagged("t = train_off_policy(agent, run)", "done in 5.4 s\n") == []


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_no_compared_output_is_a_number_of_a_rollout(path):
    cells = rollout_cells_with_compared_numbers(json.loads(path.read_text()))
    assert cells == [], (f"code cells {cells} roll out or train a policy and nbval compares the numbers they "
                         "print, which differ between CPUs: tag them nbval-ignore-output and assert what holds")


# -- every notebook is a lab: objectives first, summary and questions last, exercises paired with checkers ---


def markdown_headings(nb: dict) -> list[str]:
    """The level-2 headings of ``nb``'s markdown cells, in order."""
    return [line[3:].strip() for c in nb["cells"] if c["cell_type"] == "markdown"
            for line in "".join(c["source"]).splitlines() if line.startswith("## ")]


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_is_a_lab_with_objectives_summary_and_questions(path):
    nb = json.loads(path.read_text())
    markdown = [c for c in nb["cells"] if c["cell_type"] == "markdown"]
    headings = markdown_headings(nb)
    assert headings[0] == "Objectives of this notebook", "the first section after the title: the objectives"
    objectives = "".join(markdown[1]["source"]) if len(markdown) > 1 else ""
    assert objectives.startswith("## Objectives of this notebook")
    assert 3 <= sum(line.startswith("- ") for line in objectives.splitlines()) <= 5, "3-5 objectives"
    assert headings[-2:] == ["Summary", "Questions"], "a lab ends with its summary, then its questions"
    questions = "".join(markdown[-1]["source"]).split("### ")[0]
    assert 3 <= len(re.findall(r"^\d+\. ", questions, flags=re.M)) <= 5, "3-5 questions"
    assert nb["cells"][-1]["cell_type"] == "markdown"


#: Words of the project's history that belong in docs/findings/, not in what a lab teaches.
HISTORY_WORDS = re.compile(r"\b((?-i:DESIGN)|the issue|needed (four|three|two) fixes|our four|"
                           r"today's default|"
                           r"before the .{0,20}default)\b", re.I)


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_markdown_teaches_and_leaves_history_to_the_findings(path):
    nb = json.loads(path.read_text())
    for index, cell in enumerate(nb["cells"]):
        if cell["cell_type"] == "markdown":
            match = HISTORY_WORDS.search("".join(cell["source"]))
            assert match is None, f"cell {index}: {match.group(0)!r} is history (docs/findings/)"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_each_exercise_is_followed_by_its_checker(path):
    from dacairl.ui.labs import CHECK_TAG, SOLUTION_TAG, exercise_cells

    nb = json.loads(path.read_text())
    code = [c for c in nb["cells"] if c["cell_type"] == "code"]
    for i, cell in enumerate(code):
        tags = cell["metadata"].get("tags", [])
        if SOLUTION_TAG in tags:
            check = code[i + 1] if i + 1 < len(code) else None
            assert check is not None and CHECK_TAG in check["metadata"].get("tags", []), \
                f"code cell {i}: an exercise is followed by its checker cell"
            name = re.search(r"^def (\w+)\(", "".join(cell["source"]), flags=re.M).group(1)
            solution, checker = exercise_cells(name)
            assert "".join(cell["source"]) == solution.source, f"code cell {i}: {name} as in dacairl.ui.labs"
            assert "".join(check["source"]) == checker.source
            # the checker's verdict is deterministic, so nbval compares it: it must have been stored as a pass
            assert "nbval-ignore-output" not in check["metadata"].get("tags", [])
            assert "".join("".join(o.get("text", "")) for o in check["outputs"]).startswith("PASS  Correct!")
        elif CHECK_TAG in tags:
            assert i > 0 and SOLUTION_TAG in code[i - 1]["metadata"].get("tags", []), \
                f"code cell {i}: a checker cell follows its exercise"


def _calls_an_exercise_unguarded(source: str, names) -> list[str]:
    """The exercise functions ``source`` calls outside a ``try`` that catches ``NotImplementedError``."""
    import ast

    guarded: set[int] = set()
    tree = ast.parse(source)
    for node in ast.walk(tree):
        if isinstance(node, ast.Try) and any("NotImplementedError" in ast.unparse(h.type or ast.Name("x"))
                                             for h in node.handlers):
            guarded |= {id(n) for statement in node.body for n in ast.walk(statement)}
    calls = [node for node in ast.walk(tree)
             if isinstance(node, ast.Call) and isinstance(node.func, ast.Name)]
    return [node.func.id for node in calls if node.func.id in names and id(node) not in guarded]


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_the_student_version_runs_through_before_its_exercises_are_done(path):
    """Run All on a student notebook must not stop at a cell that uses an exercise not yet written: outside
    the exercise and checker cells, a call of the student's function catches NotImplementedError."""
    from dacairl.ui.labs import CHECK_TAG, SOLUTION_TAG, SOLUTIONS

    for index, cell in enumerate(json.loads(path.read_text())["cells"]):
        tags = cell["metadata"].get("tags", [])
        if cell["cell_type"] != "code" or SOLUTION_TAG in tags or CHECK_TAG in tags:
            continue
        assert _calls_an_exercise_unguarded("".join(cell["source"]), SOLUTIONS) == [], \
            f"cell {index} calls an exercise function that raises NotImplementedError in the student version"


def test_the_guard_rule_finds_an_unguarded_call():
    unguarded = "low, high = bootstrap_interval([1, 2], rng)"
    assert _calls_an_exercise_unguarded(unguarded, {"bootstrap_interval"}) == ["bootstrap_interval"]
    guarded = "try:\n    bootstrap_interval([1, 2], rng)\nexcept NotImplementedError:\n    pass"
    assert _calls_an_exercise_unguarded(guarded, {"bootstrap_interval"}) == []
    wrong_guard = "try:\n    bootstrap_interval([1, 2], rng)\nexcept ValueError:\n    pass"
    assert _calls_an_exercise_unguarded(wrong_guard, {"bootstrap_interval"}) == ["bootstrap_interval"]


def test_every_exercise_is_in_a_notebook():
    from dacairl.ui.labs import SOLUTIONS

    sources = "\n".join("".join(c["source"]) for p in NOTEBOOKS for c in json.loads(p.read_text())["cells"])
    missing = [name for name in SOLUTIONS if f"def {name}(" not in sources]
    assert missing == [], f"exercises no notebook teaches: {missing}"


#: Widgets whose state is not stored: their cells' outputs (a widget view) are not compared.
WIDGET_CALL = re.compile(r"\b(explorer|gradient_penalty_control|absorbing_control|alpha_control"
                         r"|training_panel"
                         r"|dataset_panel)\s*\(")


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_widget_cells_are_not_compared(path):
    nb = json.loads(path.read_text())
    for index, cell in enumerate(nb["cells"]):
        if cell["cell_type"] == "code" and WIDGET_CALL.search("".join(cell["source"])):
            assert "nbval-ignore-output" in cell["metadata"].get("tags", []), \
                f"cell {index} shows a widget: tag it nbval-ignore-output"


def test_lab_rules_reject_a_notebook_without_objectives():
    nb = synthetic_notebook("SEED = 1", "")
    assert markdown_headings(nb) == []
    objectives = {"cell_type": "markdown", "metadata": {}, "source": "## Objectives of this notebook\n- a"}
    nb["cells"].insert(1, objectives)
    assert markdown_headings(nb) == ["Objectives of this notebook"]
    assert HISTORY_WORDS.search("The AIRL half needed four fixes before this meant anything")
    assert HISTORY_WORDS.search("(DESIGN allows it)") and not HISTORY_WORDS.search("the design of f")
    assert WIDGET_CALL.search('explorer(experiment="domain-shift")') and not WIDGET_CALL.search("explore = 1")
