"""The student notebooks are the teacher notebooks with every solution replaced by a TODO."""

from __future__ import annotations

import ast
import contextlib
import io
from pathlib import Path

import nbformat
import pytest

from dacairl.ui.checkers import CHECKERS
from dacairl.ui.labs import (SOLUTIONS, build_student_notebooks, exercise_cells, grade_notebooks,
                             solution_function, strip_solution, student_version)

NOTEBOOKS = Path(__file__).resolve().parent.parent / "notebooks"

SOLVED = '''\
import numpy as np


def double(x):
    """Twice x."""
    y = np.asarray(x)
    # BEGIN SOLUTION (multiply by two)
    y = 2 * y
    # END SOLUTION
    return y


def half(x):
    # BEGIN SOLUTION
    return x / 2
    # END SOLUTION
'''


def output(text: str) -> nbformat.NotebookNode:
    return nbformat.v4.new_output("stream", name="stdout", text=text)


def teacher_notebook() -> nbformat.NotebookNode:
    nb = nbformat.v4.new_notebook()
    nb.cells = [
        nbformat.v4.new_markdown_cell("# A lab\n\nWrite `double`."),
        nbformat.v4.new_code_cell("SEED = 0", execution_count=1, outputs=[output("seeded\n")]),
        nbformat.v4.new_code_cell(SOLVED, metadata={"tags": ["solution"]}, execution_count=2,
                                  outputs=[output("solved\n")]),
        nbformat.v4.new_code_cell("assert double(2) == 4\nprint('PASS')", metadata={"tags": ["check"]},
                                  execution_count=3, outputs=[output("PASS\n")]),
        nbformat.v4.new_code_cell("double(21)", execution_count=4,
                                  outputs=[nbformat.v4.new_output("execute_result", data={"text/plain": "42"},
                                                                  execution_count=4)]),
    ]
    return nb


def test_student_version_replaces_each_region_with_a_todo():
    teacher = teacher_notebook()
    student = student_version(teacher)
    source = student.cells[2].source
    assert source == SOLVED.replace(
        "    # BEGIN SOLUTION (multiply by two)\n    y = 2 * y\n    # END SOLUTION\n",
        "    # TODO: multiply by two\n    raise NotImplementedError('multiply by two')\n",
    ).replace(
        "    # BEGIN SOLUTION\n    return x / 2\n    # END SOLUTION\n",
        "    # TODO: complete this part\n    raise NotImplementedError('complete this part')\n",
    )
    namespace: dict = {}
    exec(compile(ast.parse(source), "<student>", "exec"), namespace)
    with pytest.raises(NotImplementedError, match="multiply by two"):
        namespace["double"](1)
    assert teacher.cells[2].source == SOLVED, "the teacher notebook is left as it was"


def test_student_version_strips_outputs_of_solution_and_check_cells_only():
    teacher = teacher_notebook()
    student = student_version(teacher)
    for index in (2, 3):
        assert student.cells[index].outputs == [] and student.cells[index].execution_count is None
    for index in (1, 4):
        assert student.cells[index] == teacher.cells[index]
    assert student.cells[0] == teacher.cells[0]
    assert student.cells[3].source == teacher.cells[3].source
    assert student.cells[2].metadata == teacher.cells[2].metadata
    nbformat.validate(student)


@pytest.mark.parametrize("source, error", [
    ("x = 1\n# BEGIN SOLUTION\nx = 2\n", "without an '# END SOLUTION'"),
    ("x = 1\n# END SOLUTION\n", "without a '# BEGIN SOLUTION'"),
    ("# BEGIN SOLUTION\n# BEGIN SOLUTION\nx\n# END SOLUTION\n# END SOLUTION\n", "inside another"),
    ("x = 2  # BEGIN SOLUTION\n# END SOLUTION\n", "a line of its own"),
])
def test_bad_markers_are_refused(source, error):
    with pytest.raises(ValueError, match=error):
        strip_solution(source)


def test_markers_outside_a_solution_cell_are_refused():
    nb = teacher_notebook()
    nb.cells[2].metadata["tags"] = []
    with pytest.raises(ValueError, match="cell 2 has solution markers but is not tagged 'solution'"):
        student_version(nb)


def test_a_solution_cell_without_markers_is_refused():
    nb = teacher_notebook()
    nb.cells[1].metadata["tags"] = ["solution"]
    with pytest.raises(ValueError, match="cell 1 is tagged 'solution' but has no"):
        student_version(nb)


def test_build_student_notebooks(tmp_path):
    src, out = tmp_path / "teacher", tmp_path / "student"
    src.mkdir()
    nbformat.write(teacher_notebook(), src / "00_lab.ipynb")
    plain = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell("1 + 1", execution_count=1,
                                                                     outputs=[output("2\n")])])
    nbformat.write(plain, src / "01_plain.ipynb")
    written = build_student_notebooks(src, out)
    assert written == [out / "00_lab.ipynb", out / "01_plain.ipynb"]
    lab = nbformat.read(out / "00_lab.ipynb", as_version=4)
    assert "raise NotImplementedError('multiply by two')" in lab.cells[2].source
    assert "2 * y" not in lab.cells[2].source
    assert nbformat.read(out / "01_plain.ipynb", as_version=4).cells == plain.cells
    assert "2 * y" in nbformat.read(src / "00_lab.ipynb", as_version=4).cells[2].source


def test_build_refuses_bad_folders_and_writes_nothing_on_a_marker_problem(tmp_path):
    src = tmp_path / "teacher"
    with pytest.raises(FileNotFoundError, match="not a folder"):
        build_student_notebooks(src, tmp_path / "out")
    src.mkdir()
    with pytest.raises(FileNotFoundError, match="no notebooks"):
        build_student_notebooks(src, tmp_path / "out")
    nbformat.write(teacher_notebook(), src / "00_lab.ipynb")
    with pytest.raises(ValueError, match="overwrite the teacher versions"):
        build_student_notebooks(src, src)
    bad = teacher_notebook()
    bad.cells[2].metadata["tags"] = []
    nbformat.write(bad, src / "01_bad.ipynb")
    with pytest.raises(ValueError, match="01_bad.ipynb: cell 2 has solution markers"):
        build_student_notebooks(src, tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_the_repository_notebooks_build(tmp_path):
    written = build_student_notebooks(NOTEBOOKS, tmp_path)
    assert [p.name for p in written] == sorted(p.name for p in NOTEBOOKS.glob("*.ipynb"))
    for path in written:
        assert "# BEGIN SOLUTION" not in path.read_text()


@pytest.mark.parametrize("name", list(SOLUTIONS))
def test_exercise_cells_run_the_checker_on_the_solution(name):
    solution, check = exercise_cells(name)
    assert solution.metadata["tags"] == ["solution"] and check.metadata["tags"] == ["check"]
    assert solution.source.count("# BEGIN SOLUTION") == 1 and solution.source.count("# END SOLUTION") == 1
    namespace: dict = {}
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        exec(solution.source, namespace)
        exec(check.source, namespace)
    assert printed.getvalue().startswith("PASS  Correct!")


@pytest.mark.parametrize("name", list(SOLUTIONS))
def test_the_students_starting_point_is_told_to_complete_the_todo(name):
    namespace: dict = {}
    exec(strip_solution(SOLUTIONS[name]), namespace)
    result = CHECKERS[name](namespace[name])
    assert not result and "NotImplementedError: complete its TODO first" in result.message


def test_every_exercise_has_a_solution_and_a_checker():
    assert set(SOLUTIONS) == set(CHECKERS)
    with pytest.raises(KeyError, match="no exercise 'nope'"):
        solution_function("nope")
    with pytest.raises(KeyError, match="no exercise 'nope'"):
        exercise_cells("nope")


def _submission(path: Path, *sources: str) -> Path:
    """A student's notebook: a markdown cell, then one solution-tagged cell per source."""
    nb = nbformat.v4.new_notebook()
    nb.cells = [nbformat.v4.new_markdown_cell("# A lab")] + [
        nbformat.v4.new_code_cell(source, metadata={"tags": ["solution"]}) for source in sources]
    nbformat.write(nb, path)
    return path


def test_grading_passes_the_teacher_notebooks_and_fails_the_untouched_student_ones(tmp_path):
    grades = grade_notebooks([NOTEBOOKS])
    assert [g.exercise for g in grades if g.passed] == [g.exercise for g in grades]
    assert sorted(g.exercise for g in grades) == sorted(CHECKERS)  # every exercise, once
    students = grade_notebooks(build_student_notebooks(NOTEBOOKS, tmp_path / "students"))
    assert len(students) == len(grades) and not any(g.passed for g in students)
    assert all("still raises NotImplementedError" in g.message for g in students)


def test_grading_names_a_wrong_answer_and_a_cell_that_cannot_be_checked(tmp_path):
    wrong = SOLUTIONS["mixed_actor_loss"].replace("return alpha * loss_dac + (1 - alpha) * loss_airl",
                                                  "return (1 - alpha) * loss_dac + alpha * loss_airl")
    assert wrong != SOLUTIONS["mixed_actor_loss"]
    path = _submission(tmp_path / "05_lab.ipynb", wrong, "def mixed_actor_loss(:\n    pass",
                       "import not_a_module\n\n"
                       "def shaping_gap(h_start, h_end, gamma, steps, terminated):\n    pass",
                       "x = 1", SOLUTIONS["shaping_gap"])
    grades = grade_notebooks([path])
    assert [(g.notebook, g.exercise, g.passed) for g in grades] == [
        (str(path), "mixed_actor_loss", False), (str(path), "?", False), (str(path), "shaping_gap", False),
        (str(path), "?", False), (str(path), "shaping_gap", True)]
    assert "alpha" in grades[0].message and not grades[0].message.startswith("Correct")
    assert grades[1].message.startswith("The cell does not parse")
    assert grades[2].message == "The cell does not run: ModuleNotFoundError: No module named 'not_a_module'."
    assert grades[3].message.startswith("The cell defines no exercise function")
    assert grades[4].message.startswith("Correct!")


def test_grading_tells_two_students_apart_and_survives_a_damaged_notebook(tmp_path):
    for student in ("alice", "bob"):
        (tmp_path / student).mkdir()
        _submission(tmp_path / student / "03_lab.ipynb", SOLUTIONS["shaping_gap"])
    (tmp_path / "bob" / "04_lab.ipynb").write_text('{"foo": 1}')
    grades = grade_notebooks([tmp_path / "alice", tmp_path / "bob"])
    assert [(g.notebook, g.passed) for g in grades] == [
        (str(tmp_path / "alice" / "03_lab.ipynb"), True), (str(tmp_path / "bob" / "03_lab.ipynb"), True),
        (str(tmp_path / "bob" / "04_lab.ipynb"), False)]
    assert grades[2].exercise == "?" and grades[2].message.startswith("Not a readable notebook: ")


def test_grading_refuses_what_is_not_a_notebook(tmp_path):
    with pytest.raises(FileNotFoundError, match="neither a notebook"):
        grade_notebooks([tmp_path / "missing.ipynb"])
    with pytest.raises(FileNotFoundError, match="no notebooks"):
        grade_notebooks([tmp_path])
