"""Tests of dacairl.ui.cli (``python -m dacairl``): help, evaluate, and clear errors with exit status 2."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

import pytest

from dacairl.ui.cli import build_parser, main

SUPPORTED = ("BipedalWalker-v3", "Hopper-v5", "InvertedPendulum-v5")


def run_cli(argv, capsys):
    """Run ``main(argv)``; returns (exit code, stdout, stderr) whether it returns or raises SystemExit."""
    try:
        code = main(argv)
    except SystemExit as exc:
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize("argv", [
    ["--help"],
    ["demo", "--help"],
    ["expert", "--help"],
    ["expert", "train", "--help"],
    ["expert", "card", "--help"],
    ["expert", "collect", "--help"],
    ["evaluate", "--help"],
])
def test_help_exits_zero(argv, capsys):
    code, out, _ = run_cli(argv, capsys)
    assert code == 0
    assert "usage:" in out
    if argv == ["--help"]:
        for cmd in ("demo", "expert", "evaluate", "examples:"):
            assert cmd in out
    if argv[0] != "--help" and argv[-2:] != ["expert", "--help"]:
        assert "--seed" in out and "--json" in out


def _subcommands(parser, prefix=()):
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield prefix + (name,)
                yield from _subcommands(sub, prefix + (name,))


def test_every_subcommand_has_help(capsys):
    commands = list(_subcommands(build_parser()))
    assert {("demo",), ("expert",), ("expert", "train"), ("expert", "card"), ("expert", "collect"),
            ("evaluate",)} <= set(commands)
    for cmd in commands:
        code, out, _ = run_cli([*cmd, "--help"], capsys)
        assert code == 0, cmd
        assert "usage: python -m dacairl " + " ".join(cmd) in out, cmd


def test_every_subcommand_explains_itself_in_its_help():
    """`--help` of each command says what it does, not only its options."""
    parser = build_parser()
    for cmd in _subcommands(parser):
        sub = parser
        for name in cmd:
            sub = next(a for a in sub._actions if isinstance(a, argparse._SubParsersAction)).choices[name]
        assert sub.description and len(sub.description) > 40, cmd


def test_python_dash_m_help():
    proc = subprocess.run([sys.executable, "-m", "dacairl", "--help"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0 and "usage: python -m dacairl" in proc.stdout


def test_the_command_line_loads_no_notebook_plotting_or_statistics_library():
    # nbformat (jsonschema), scipy, matplotlib and ipywidgets take seconds to import together: `--help` and
    # every command that needs none of them (train, evaluate, sweep) must not pay for them
    heavy = ("nbformat", "scipy", "matplotlib", "ipywidgets")
    code = f"import sys, dacairl.ui.cli; print([m for m in {heavy!r} if m in sys.modules])"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[]"


def test_no_command_is_an_error(capsys):
    code, _, err = run_cli([], capsys)
    assert code == 2 and "COMMAND" in err


def test_evaluate_json(small_policy_file, capsys):
    code, out, err = run_cli(["evaluate", str(small_policy_file), "--episodes", "2", "--json"], capsys)
    assert code == 0, err
    last = out.strip().splitlines()[-1]
    result = json.loads(last)
    assert "NaN" not in last and "Infinity" not in last  # strict JSON
    for key in ("mean", "std", "min", "max", "lengths", "returns", "seeds"):
        assert key in result
    assert result["env_id"] == "InvertedPendulum-v5"  # taken from the policy file
    assert len(result["lengths"]) == 2 and result["seeds"] == [10_000_000, 10_000_001]
    assert result["min"] <= result["mean"] <= result["max"]
    # the same command twice gives the same numbers; --seed changes the episodes
    code, out2, _ = run_cli(["evaluate", str(small_policy_file), "--episodes", "2", "--json"], capsys)
    assert json.loads(out2.strip().splitlines()[-1]) == result
    code, out3, _ = run_cli(["evaluate", str(small_policy_file), "--episodes", "2", "--seed", "5", "--json",
                             "--env", "InvertedPendulum-v5"], capsys)
    assert code == 0 and json.loads(out3.strip().splitlines()[-1])["seeds"] == [5, 6]


def test_evaluate_text_output(small_policy_file, capsys):
    code, out, _ = run_cli(["evaluate", str(small_policy_file), "--episodes", "1", "--stochastic"], capsys)
    assert code == 0
    assert "InvertedPendulum-v5" in out and "return" in out
    with pytest.raises(json.JSONDecodeError):
        json.loads(out.strip().splitlines()[-1])


def test_unknown_env_exit_2(small_policy_file, capsys):
    code, _, err = run_cli(["evaluate", str(small_policy_file), "--env", "CartPole-v1"], capsys)
    assert code == 2
    assert "CartPole-v1" in err
    for env_id in SUPPORTED:
        assert env_id in err
    code, _, err = run_cli(["expert", "train", "--env", "Nope-v0", "--out", "x"], capsys)
    assert code == 2 and "supported" in err


def test_wrong_env_for_policy_exit_2(small_policy_file, capsys):
    code, _, err = run_cli(["evaluate", str(small_policy_file), "--env", "Hopper-v5"], capsys)
    assert code == 2
    assert err.startswith("error:") and "InvertedPendulum-v5" in err and "Traceback" not in err


def test_missing_policy_file_exit_2(tmp_path, capsys):
    missing = tmp_path / "no-such-policy.pt"
    code, out, err = run_cli(["evaluate", str(missing)], capsys)
    assert code == 2
    assert "no-such-policy.pt" in err and err.startswith("error:")
    assert "Traceback" not in err and err.count("\n") == 1


def test_corrupt_policy_file_exit_2(tmp_path, capsys):
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a torch file" * 10)
    code, _, err = run_cli(["evaluate", str(bad)], capsys)
    assert code == 2 and "bad.pt" in err and "Traceback" not in err


def test_hardcore_on_pendulum_exit_2(small_policy_file, capsys):
    code, _, err = run_cli(["evaluate", str(small_policy_file), "--hardcore", "--episodes", "1"], capsys)
    assert code == 2 and "hardcore" in err


def test_stochastic_deterministic_policy_exit_2(policy_factory, capsys):
    path, _ = policy_factory(kind="deterministic")
    code, _, err = run_cli(["evaluate", str(path), "--stochastic", "--episodes", "1"], capsys)
    assert code == 2 and "deterministic" in err


@pytest.mark.parametrize("value", ["-3", "0", "two"])
def test_bad_episodes_rejected(small_policy_file, capsys, value):
    code, _, err = run_cli(["evaluate", str(small_policy_file), "--episodes", value], capsys)
    assert code == 2
    assert "--episodes" in err
    assert ("must be > 0" in err) if value != "two" else ("expected a int" in err)


def test_expert_card_needs_run_folder(tmp_path, capsys):
    code, _, err = run_cli(["expert", "card", "--env", "InvertedPendulum-v5", "--run", str(tmp_path)], capsys)
    assert code == 2 and "no config.json" in err


def test_parser_defaults():
    args = build_parser().parse_args(["evaluate", "p.pt"])
    assert args.episodes == 10 and args.seed == 10_000_000 and args.env is None
    assert not args.hardcore and not args.paper_seeds and not args.json
    args = build_parser().parse_args(["expert", "train", "--env", "Hopper-v5", "--out", "r"])
    assert args.seed == 0 and args.threads == 1 and args.steps is None and not args.resume


def test_expert_train_card_evaluate_tiny(tmp_path, capsys):
    # 300 steps < the preset's learning_starts (1000): no updates, so this is fast; checks the plumbing only.
    run = tmp_path / "run"
    code, out, err = run_cli(["expert", "train", "--env", "InvertedPendulum-v5", "--out", str(run), "--steps", "300",
                              "--no-progress", "--no-compile", "--json"], capsys)
    assert code == 0, err
    trained = json.loads(out.strip().splitlines()[-1])
    assert trained["steps"] == 300 and trained["run_dir"] == str(run)
    for name in ("config.json", "metrics.csv", "checkpoint.pt", "policy.pt", "policy_best.pt", "result.json"):
        assert (run / name).exists()
    code, out, err = run_cli(["expert", "card", "--env", "InvertedPendulum-v5", "--run", str(run), "--episodes", "2",
                              "--no-install", "--json"], capsys)
    assert code == 0, err
    card = json.loads(out.strip().splitlines()[-1])
    assert card["env_id"] == "InvertedPendulum-v5" and card["steps_trained"] == 300
    assert card["evaluation"]["episodes"] == 2 and len(card["evaluation"]["returns"]) == 2
    assert card["evaluation"]["seeds"] == "20000000..20000001"
    assert card["meets_target"] is False  # an untrained policy is no expert
    code, out, err = run_cli(["evaluate", str(run / "policy.pt"), "--episodes", "1", "--json"], capsys)
    assert code == 0, err
    assert json.loads(out.strip().splitlines()[-1])["env_id"] == "InvertedPendulum-v5"


def _teacher_notebook(path, solution_source):
    import nbformat

    nb = nbformat.v4.new_notebook()
    nb.cells = [nbformat.v4.new_markdown_cell("# A lab"),
                nbformat.v4.new_code_cell(solution_source, metadata={"tags": ["solution"]})]
    path.write_text(nbformat.writes(nb))


def test_cli_labs_writes_the_student_notebooks(monkeypatch, tmp_path, capsys):
    import nbformat

    teacher = tmp_path / "notebooks"
    teacher.mkdir()
    _teacher_notebook(teacher / "01_lab.ipynb", "def f(x):\n    # BEGIN SOLUTION (double x)\n    return 2 * x\n"
                                                "    # END SOLUTION\n")
    monkeypatch.setattr("dacairl.ui.cli.NOTEBOOKS_DIR", teacher)
    code, out, err = run_cli(["labs", "--student", str(tmp_path / "student")], capsys)
    assert code == 0, err
    assert out == f"{tmp_path / 'student' / '01_lab.ipynb'}\n"
    source = nbformat.read(tmp_path / "student" / "01_lab.ipynb", as_version=4).cells[1].source
    assert "return 2 * x" not in source and "# TODO: double x" in source and "NotImplementedError" in source
    code, out, _ = run_cli(["labs", "--student", str(tmp_path / "again"), "--json"], capsys)
    assert code == 0 and json.loads(out) == {"written": [str(tmp_path / "again" / "01_lab.ipynb")]}


def test_cli_labs_grades_students_notebooks(tmp_path, capsys):
    from dacairl.ui.labs import SOLUTIONS

    _teacher_notebook(tmp_path / "03_lab.ipynb", SOLUTIONS["shaping_gap"])
    _teacher_notebook(tmp_path / "05_lab.ipynb", "def mixed_actor_loss(log_prob, q_dac, q_airl, alpha, "
                                                 "temp_dac, temp_airl=1.0):\n    raise NotImplementedError\n")
    code, out, err = run_cli(["labs", "--grade", str(tmp_path)], capsys)
    assert code == 0, err
    lines = out.splitlines()
    assert lines[0].startswith(f"{tmp_path / '03_lab.ipynb'} shaping_gap") and "  PASS  Correct!" in lines[0]
    assert lines[1].startswith(f"{tmp_path / '05_lab.ipynb'} mixed_actor_loss")
    assert "  FAIL  Your function still raises" in lines[1]
    assert lines[2] == "1 of 2 exercises pass"
    code, out, _ = run_cli(["labs", "--grade", str(tmp_path / "03_lab.ipynb"), "--json"], capsys)
    grades = json.loads(out)["grades"]
    assert code == 0 and [(g["exercise"], g["passed"]) for g in grades] == [("shaping_gap", True)]
    code, out, err = run_cli(["labs", "--grade", str(tmp_path / "nothing.ipynb")], capsys)
    assert code == 2 and out == "" and "neither a notebook" in err and err.count("\n") == 1


@pytest.mark.parametrize("case, needle", [
    ("same-folder", "must go to another folder than"),
    ("no-notebooks", "no notebooks (*.ipynb) in"),
    ("unmarked-solution", "01_lab.ipynb: cell 1 is tagged 'solution' but has no '# BEGIN SOLUTION' region"),
])
def test_cli_labs_errors_are_one_line(case, needle, monkeypatch, tmp_path, capsys):
    teacher = tmp_path / "notebooks"
    teacher.mkdir()
    if case == "unmarked-solution":
        _teacher_notebook(teacher / "01_lab.ipynb", "def f(x):\n    return 2 * x\n")
    elif case == "same-folder":
        _teacher_notebook(teacher / "01_lab.ipynb", "# BEGIN SOLUTION\nx = 1\n# END SOLUTION\n")
    monkeypatch.setattr("dacairl.ui.cli.NOTEBOOKS_DIR", teacher)
    out_dir = teacher if case == "same-folder" else tmp_path / "student"
    code, out, err = run_cli(["labs", "--student", str(out_dir)], capsys)
    assert code == 2 and out == ""
    assert err.startswith("error: ") and needle in err and err.count("\n") == 1
    assert not (tmp_path / "student").exists()


def test_sweep_before_refuses_an_unknown_default_and_writes_nothing(capsys, tmp_path):
    out = tmp_path / "sweep"
    assert main(["sweep", "sanity", "--size", "paper", "--algo", "airl", "--before", "entropy", "--out",
                 str(out)]) == 2
    err = capsys.readouterr().err
    assert "'entropy' is not a changed default of airl (ppo)" in err and "theirs: entropy_weight" in err
    assert not out.exists()


def test_sweep_variant_reads_back_each_variant_and_refuses_others(capsys):
    from dacairl.lab.experiments import EXPERIMENTS, variant_text
    from dacairl.ui.cli import _variant

    experiment = EXPERIMENTS["airl-tuning"]
    for variant in experiment.variants:
        assert _variant(variant_text(variant)) == tuple(sorted(variant))
    for size in ("quick", "paper"):
        for spec in experiment.grid(size):  # every run is of exactly one variant
            assert [v for v in experiment.variants if tuple(sorted(v)) == experiment.variant_of(spec)]
    assert main(["sweep", "airl-tuning", "--variant", "entropy_weight=0.2", "--out", "unused"]) == 2
    err = capsys.readouterr().err
    assert "not a variant of airl-tuning" in err and "'entropy_weight=0.1'" in err
    with pytest.raises(SystemExit):
        build_parser().parse_args(["sweep", "airl-tuning", "--variant", "novalue", "--out", "x"])
