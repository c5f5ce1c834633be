"""The layer rule: a module imports only from its own layer or the layers below, and never a dacairl module
inside a function (base < learners < algorithms < lab < ui)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "dacairl"
LAYERS = ("base", "learners", "algorithms", "lab", "ui")
#: Modules whose layer is not their folder: the entry point runs the CLI.
ENTRY_POINTS = {"dacairl.__main__": "ui"}
#: The packages: what ``from PACKAGE import name`` takes a module from.
PACKAGES = {"dacairl", *(f"dacairl.{layer}" for layer in LAYERS[1:])}


def layer_of(module: str) -> str:
    """'dacairl.lab.sweep' -> 'lab'; a module at the package root (and the package itself) is base."""
    if module in ENTRY_POINTS:
        return ENTRY_POINTS[module]
    parts = module.split(".")
    return parts[1] if len(parts) >= 2 and parts[1] in LAYERS else "base"


def module_name(path: Path, root: Path) -> str:
    rel = path.relative_to(root.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def imported(node: ast.AST) -> list[str]:
    """The dacairl modules an import statement names (``from dacairl.lab import compat`` -> dacairl.lab.compat)."""
    if isinstance(node, ast.Import):
        return [a.name for a in node.names if a.name.split(".")[0] == "dacairl"]
    if isinstance(node, ast.ImportFrom) and node.level == 0 and (node.module or "").split(".")[0] == "dacairl":
        if node.module in PACKAGES:  # from dacairl.lab import compat: the module dacairl.lab.compat
            return [f"{node.module}.{a.name}" for a in node.names]
        return [node.module]
    return []


def violations(path: Path, root: Path = PACKAGE) -> list[str]:
    """What breaks the rule in the module at ``path``: upward imports and dacairl imports inside a function."""
    name = module_name(path, root)
    own = LAYERS.index(layer_of(name))
    tree = ast.parse(path.read_text(), filename=str(path))
    found = []
    for node in ast.walk(tree):
        for target in imported(node):
            if LAYERS.index(layer_of(target)) > own:
                found.append(f"{name}:{node.lineno} imports {target} ({layer_of(target)} is above {LAYERS[own]})")
    for func in ast.walk(tree):
        if isinstance(func, (ast.FunctionDef, ast.AsyncFunctionDef)):
            for node in ast.walk(func):
                for target in imported(node):
                    found.append(f"{name}:{node.lineno} imports {target} inside {func.name}()")
    return found


def test_layer_of():
    assert layer_of("dacairl.envs") == layer_of("dacairl") == "base"
    assert layer_of("dacairl.learners.run") == "learners" and layer_of("dacairl.lab.compat") == "lab"
    assert layer_of("dacairl.ui.cli") == layer_of("dacairl.__main__") == "ui"


def test_every_module_keeps_the_layer_rule():
    modules = sorted(PACKAGE.rglob("*.py"))
    assert len(modules) > 30
    found = [v for path in modules for v in violations(path)]
    assert not found, "\n".join(found)


@pytest.mark.parametrize("source, needle", [
    ("from dacairl.ui.plots import save_figure\n", "dacairl.ui.plots (ui is above lab)"),
    ("from dacairl.ui import plots\n", "dacairl.ui.plots (ui is above lab)"),
    ("import dacairl.ui.cli\n", "dacairl.ui.cli (ui is above lab)"),
    ("def f():\n    from dacairl.envs import make_env\n", "dacairl.envs inside f()"),
])
def test_the_checker_rejects_a_bad_module(tmp_path, source, needle):
    root = tmp_path / "dacairl"
    (root / "lab").mkdir(parents=True)
    bad = root / "lab" / "bad.py"
    bad.write_text(source)
    found = violations(bad, root)
    assert len(found) == 1 and needle in found[0], found


def test_the_checker_accepts_imports_from_below_and_third_party_imports_in_functions(tmp_path):
    root = tmp_path / "dacairl"
    (root / "lab").mkdir(parents=True)
    good = root / "lab" / "good.py"
    good.write_text("from dacairl.algorithms.registry import make_trainer\nfrom dacairl.lab import compat\n"
                    "def f():\n    import matplotlib\n")
    assert violations(good, root) == []
