"""Lab exercises: their reference solutions, their notebook cells, and the build of the student notebooks.

The notebooks in ``notebooks/`` are the teacher versions: every exercise is solved, so CI runs them
top to bottom. An exercise cell is tagged ``solution`` in its metadata, and the code a student must
write sits between two marker lines::

    def wrap_absorbing(obs, actions, next_obs, terminated, truncated):
        # BEGIN SOLUTION (wrap the true terminations)
        ...
        # END SOLUTION

The cell after it is tagged ``check`` and calls the exercise's checker (``dacairl.ui.checkers``).
``student_version(nb)`` turns a teacher notebook into the student's: each marked region becomes
``# TODO: <the text in brackets>`` and ``raise NotImplementedError(...)``, at the indentation of its
marker, and the outputs of solution and check cells are removed; every other cell, and the rest of
those cells, stays as it is. ``build_student_notebooks(src_dir, out_dir)`` does it for a folder.

``SOLUTIONS`` holds each exercise's solution cell as the notebooks hold it (the tests run the
checkers on it), and ``exercise_cells(name)`` makes the pair of notebook cells for an exercise.
``grade_notebooks(paths)`` runs the solution cells of students' notebooks through their checkers, for a
teacher's table of who passes what.
"""

from __future__ import annotations

import ast
import contextlib
import copy
import io
import re
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Iterable

import numpy as np

from dacairl.io import atomic_write_bytes
from dacairl.ui.checkers import CHECKERS

if TYPE_CHECKING:  # nbformat (with jsonschema) takes seconds to import: loaded where a notebook is read
    import nbformat

#: The cell tag of an exercise cell (its solution is between the markers) and of its checker cell.
SOLUTION_TAG, CHECK_TAG = "solution", "check"
BEGIN_MARKER, END_MARKER = "# BEGIN SOLUTION", "# END SOLUTION"
_BEGIN = re.compile(r"^(?P<indent>[ \t]*)# BEGIN SOLUTION(?:\s*\((?P<todo>.*)\))?\s*$")
_END = re.compile(r"^[ \t]*# END SOLUTION\s*$")


SOLUTIONS: dict[str, str] = {
    "dac_discriminator_loss": '''\
import torch
from torch.nn import functional as F


def dac_discriminator_loss(D, expert_x, policy_x, eps, grad_penalty=10.0):
    """DAC's discriminator loss on a batch: BCE sum + grad_penalty * gradient penalty.

    D: a function from rows x = [s, a] of shape (B, d) to logits of shape (B,) (expert-is-high).
    expert_x, policy_x: (B, d) expert and policy rows. eps: (B,) interpolation weights in [0, 1].
    Returns a scalar tensor.
    """
    # BEGIN SOLUTION (the two BCE terms and the gradient penalty on interpolates)
    logit_e, logit_p = D(expert_x), D(policy_x)
    bce = (F.binary_cross_entropy_with_logits(logit_e, torch.ones_like(logit_e))
           + F.binary_cross_entropy_with_logits(logit_p, torch.zeros_like(logit_p)))
    w = eps[:, None]
    x_mix = (w * expert_x + (1 - w) * policy_x).detach().requires_grad_(True)
    (grad,) = torch.autograd.grad(D(x_mix).sum(), x_mix, create_graph=True)
    penalty = ((grad.norm(dim=1) - 1) ** 2).mean()
    return bce + grad_penalty * penalty
    # END SOLUTION
''',
    "wrap_absorbing": '''\
import numpy as np


def wrap_absorbing(obs, actions, next_obs, terminated, truncated):
    """Transitions in the absorbing-state representation.

    obs, next_obs: (N, d); actions: (N, k); terminated, truncated: (N,) bools.
    Returns (obs, actions, next_obs): the N transitions first, in order, with one indicator feature
    appended to every observation, then one self-loop row per true termination.
    """
    # BEGIN SOLUTION (add the indicator, absorb the true terminations, append the self-loops)
    # Only terminated matters: a truncation is an ordinary transition.
    d = obs.shape[1]
    s_a = np.zeros(d + 1, dtype=obs.dtype)
    s_a[-1] = 1.0
    zeros = np.zeros((len(obs), 1), dtype=obs.dtype)
    new_obs = np.concatenate([obs, zeros], axis=1)
    new_next = np.concatenate([next_obs, zeros], axis=1)
    new_next[terminated] = s_a
    k = int(terminated.sum())
    loops = np.tile(s_a, (k, 1))
    return (np.concatenate([new_obs, loops]),
            np.concatenate([actions, np.zeros((k, actions.shape[1]), dtype=actions.dtype)]),
            np.concatenate([new_next, loops]))
    # END SOLUTION
''',
    "airl_discriminator": '''\
def airl_discriminator(g, h, obs, next_obs, terminated, log_prob, gamma):
    """AIRL's f(s, a, s'), its logit and the learner's reward, each of shape (B,).

    g, h: functions from observations (B, d) to (B,): the reward g(s) and the potential h(s).
    terminated: (B,) floats, 1.0 at a true termination. log_prob: (B,) log pi(a|s) of the policy.
    Returns (f, logit, reward).
    """
    # BEGIN SOLUTION (f, the logit f - log pi, and the reward log D - log(1 - D))
    f = g(obs) + gamma * (1 - terminated) * h(next_obs) - h(obs)
    logit = f - log_prob
    reward = logit  # log D - log(1 - D) with D = sigmoid(logit) is the logit itself
    return f, logit, reward
    # END SOLUTION
''',
    "mixed_actor_loss": '''\
def mixed_actor_loss(log_prob, q_dac, q_airl, alpha, temp_dac, temp_airl=1.0):
    """DAC-regulated AIRL's actor loss alpha * L_DAC + (1 - alpha) * L_AIRL (a scalar tensor).

    log_prob: (B,) log pi(a~|s) of one reparameterised sample a~ per state.
    q_dac, q_airl: (2, B) the twin critics' values Q(s, a~) of DAC's and AIRL's critic.
    temp_dac, temp_airl: the entropy temperatures of the two halves.
    """
    # BEGIN SOLUTION (each half's SAC actor loss, then the mix)
    loss_dac = (temp_dac * log_prob - q_dac.min(dim=0).values).mean()
    loss_airl = (temp_airl * log_prob - q_airl.min(dim=0).values).mean()
    return alpha * loss_dac + (1 - alpha) * loss_airl
    # END SOLUTION
''',
    "augmented_set": '''\
import numpy as np


def augmented_set(expert, pool, m, score=None):
    """The DAC-augmented set: the whole expert set, then DAC rollouts until exactly m transitions.

    expert, pool: dicts of arrays with the same keys ('obs', 'actions', 'rewards', 'episode_ids');
    pool holds whole DAC rollout episodes, ids ascending. score: None (take the pool's episodes in
    id order) or score(obs, actions) -> (N,), higher = more expert-like (rank episodes by their mean
    score, best first). The last episode taken is cut to fit, and the episodes stay in id order.
    Returns a dict with the same keys, every array on the same rows; the pool's episode ids are shifted
    past the expert's (by its largest id + 1) so that no two episodes share an id.
    """
    # BEGIN SOLUTION (choose the pool's rows, then append them to the expert set)
    ids, starts, lengths = np.unique(pool["episode_ids"], return_index=True, return_counts=True)
    order = np.arange(len(ids))
    if score is not None:
        mean_score = np.add.reduceat(score(pool["obs"], pool["actions"]), starts) / lengths
        order = np.argsort(-mean_score, kind="stable")
    rows, need = [], m - len(expert["obs"])
    for e in order:
        take = min(lengths[e], need - len(rows))
        rows.extend(range(starts[e], starts[e] + take))
        if len(rows) == need:
            break
    rows = np.sort(rows)
    out = {key: np.concatenate([expert[key], pool[key][rows]]) for key in expert}
    offset = expert["episode_ids"].max() + 1
    out["episode_ids"] = np.concatenate([expert["episode_ids"], pool["episode_ids"][rows] + offset])
    return out
    # END SOLUTION
''',
    "sac_losses": '''\
import torch


def sac_losses(rewards, terminated, truncated, q_next, next_log_prob, q_new, log_prob, gamma, temperature):
    """SAC's soft Bellman target y (B,) and its actor loss (a scalar tensor), as dacairl.learners.sac.

    rewards, terminated, truncated: (B,) floats; terminated / truncated are 1.0 where the step ended the
    episode by a true termination / by the time limit.
    q_next: (2, B) the target critics Q'_i(s', a') at a' ~ pi(.|s'); next_log_prob: (B,) log pi(a'|s').
    q_new: (2, B) the critics Q_i(s, a~) at a fresh sample a~ ~ pi(.|s); log_prob: (B,) log pi(a~|s).
    The inputs come with their autograd graphs. Returns (target, actor_loss).
    """
    # BEGIN SOLUTION (the soft Bellman target, without a gradient, then the actor loss)
    # As Spinning Up's SAC: clipped double-Q, the entropy term at a' ~ pi(.|s'), no bootstrap after a
    # true termination (a truncation still bootstraps: truncated is not used).
    with torch.no_grad():
        soft_value = q_next.min(dim=0).values - temperature * next_log_prob
        target = rewards + gamma * (1 - terminated) * soft_value
    actor_loss = (temperature * log_prob - q_new.min(dim=0).values).mean()
    return target, actor_loss
    # END SOLUTION
''',
    "transfer_reward": '''\
def transfer_reward(g, g_absorbing, terminated, truncated, gamma):
    """The reward a learner that does not bootstrap at a termination (PPO) gets from AIRL's g, (B,).

    g: (B,) g(s_t) of each step's state; g_absorbing: g(s_a), the reward of one step in the absorbing state.
    terminated, truncated: (B,) floats, 1.0 where the step ended the episode by a true termination / by
    the time limit. gamma: the learner's discount.
    """
    # BEGIN SOLUTION (g, plus the absorbing state's discounted future where a step truly terminates)
    # After s_t comes s_a forever, each step earning g(s_a):
    # sum_{k>=1} gamma^k g(s_a) = gamma g(s_a) / (1 - gamma).
    # At a truncation PPO bootstraps its own value: nothing is added.
    return g + terminated * gamma * g_absorbing / (1 - gamma)
    # END SOLUTION
''',
    "walker_reward": '''\
import numpy as np

SCALE, MOTORS_TORQUE = 30.0, 80.0   # gymnasium's bipedal_walker.py


def walker_reward(x, obs, action, prev_shaping, hull_touched):
    """BipedalWalker-v3's reward of one step, as gymnasium computes it, and the step's shaping Phi_t.

    x: the hull's x position after the step; obs: the observation after it (obs[0] is the hull angle);
    action: the 4 motor commands sent (a policy may send values beyond [-1, 1]); prev_shaping: Phi_(t-1),
    None right after reset; hull_touched: whether the hull hit the ground in this step.
    Returns (reward, shaping).
    """
    # BEGIN SOLUTION (the shaping, its change, the torque cost, and the -100 of a fall)
    shaping = 130 * x / SCALE - 5.0 * abs(obs[0])
    reward = 0.0 if prev_shaping is None else shaping - prev_shaping
    reward -= 0.00035 * MOTORS_TORQUE * np.clip(np.abs(action), 0, 1).sum()
    if hull_touched or x < 0:   # a fall, or off the course backwards: -100 replaces the step's reward
        reward = -100.0
    return reward, shaping
    # END SOLUTION
''',
    "bootstrap_interval": '''\
import numpy as np


def bootstrap_interval(values, rng, n_resamples=10_000, confidence=0.95):
    """The percentile-bootstrap interval of the mean of values (one number per run seed): (low, high).

    rng: a numpy Generator; every resample is drawn from it, so the same rng seed gives the same interval.
    n_resamples: how many resamples; confidence: the interval's level, (1 - confidence) / 2 in each tail
    (0.95: from the 2.5th to the 97.5th percentile).
    """
    # BEGIN SOLUTION (resample the seeds with replacement, then the percentiles of the resamples' means)
    x = np.asarray(values, dtype=float)
    index = rng.integers(0, len(x), size=(n_resamples, len(x)))   # each row: n seeds, with replacement
    means = x[index].mean(axis=1)
    tail = (1 - confidence) / 2
    low, high = np.quantile(means, [tail, 1 - tail])
    return float(low), float(high)
    # END SOLUTION
''',
    "shaping_gap": '''\
def shaping_gap(h_start, h_end, gamma, steps, terminated):
    """The discounted return of AIRL's f = g + gamma (1 - d) h(s') - h(s) minus that of g, over a trajectory
    s_0 ... s_T of T = steps steps, in closed form.

    h_start, h_end: h(s_0) and h(s_T); gamma: the discount; terminated: whether the last step is a true
    termination (d = 1 there; a time limit keeps d = 0).
    """
    # BEGIN SOLUTION (sum_t gamma^t (gamma (1 - d_t) h(s_(t+1)) - h(s_t)) telescopes: keep its two ends)
    end = 0.0 if terminated else gamma ** steps * h_end
    return end - h_start
    # END SOLUTION
''',
}


def solution_function(name: str, namespace: dict | None = None):
    """Run ``SOLUTIONS[name]`` in ``namespace`` (a fresh one by default) and return its function."""
    if name not in SOLUTIONS:
        raise KeyError(f"no exercise {name!r}; exercises: {', '.join(SOLUTIONS)}")
    namespace = {} if namespace is None else namespace
    exec(compile(SOLUTIONS[name], f"<solution {name}>", "exec"), namespace)  # noqa: S102 - our own source
    return namespace[name]


def exercise_cells(name: str) -> list[nbformat.NotebookNode]:
    """The two code cells of exercise ``name`` in a teacher notebook: its solution, then its checker."""
    if name not in CHECKERS:
        raise KeyError(f"no exercise {name!r}; exercises: {', '.join(CHECKERS)}")
    import nbformat

    source = SOLUTIONS[name].rstrip("\n")
    check = f"from dacairl.ui.checkers import {CHECKERS[name].__name__}\n\n{CHECKERS[name].__name__}({name});"
    return [nbformat.v4.new_code_cell(source, metadata={"tags": [SOLUTION_TAG]}),
            nbformat.v4.new_code_cell(check, metadata={"tags": [CHECK_TAG]})]


def strip_solution(source: str) -> str:
    """``source`` with each BEGIN/END SOLUTION region replaced by a TODO and ``raise NotImplementedError``.

    The TODO says what the BEGIN line has in brackets (``# BEGIN SOLUTION (compute f)``), or
    "complete this part". Unpaired or nested markers raise ``ValueError``.
    """
    out: list[str] = []
    begin: re.Match | None = None
    for number, line in enumerate(source.splitlines(keepends=True), start=1):
        opening, closing = _BEGIN.match(line.rstrip("\n")), _END.match(line.rstrip("\n"))
        if not (opening or closing) and (BEGIN_MARKER in line or END_MARKER in line):
            raise ValueError(f"line {number}: a solution marker must be a line of its own")
        if opening:
            if begin is not None:
                raise ValueError(f"line {number}: '{BEGIN_MARKER}' inside another solution region")
            begin = opening
        elif closing:
            if begin is None:
                raise ValueError(f"line {number}: '{END_MARKER}' without a '{BEGIN_MARKER}' before it")
            indent, todo = begin["indent"], (begin["todo"] or "complete this part").strip()
            out.append(f"{indent}# TODO: {todo}\n")
            out.append(f"{indent}raise NotImplementedError({todo!r})\n")
            begin = None
        elif begin is None:
            out.append(line)
    if begin is not None:
        raise ValueError(f"'{BEGIN_MARKER}' without an '{END_MARKER}' after it")
    return "".join(out)


def student_version(nb: nbformat.NotebookNode) -> nbformat.NotebookNode:
    """A copy of the teacher notebook ``nb`` with every solution removed (see the module docstring).

    A cell with solution markers must be tagged ``solution``, and a ``solution`` cell must have at least
    one marked region: otherwise ``ValueError`` (a solution would be left in, or nothing removed).
    """
    nb = copy.deepcopy(nb)
    for index, cell in enumerate(nb.cells):
        tags = cell.get("metadata", {}).get("tags", [])
        has_marker = cell.cell_type == "code" and (BEGIN_MARKER in cell.source or END_MARKER in cell.source)
        if SOLUTION_TAG in tags:
            if cell.cell_type != "code" or not has_marker:
                raise ValueError(f"cell {index} is tagged {SOLUTION_TAG!r} but has no "
                                 f"'{BEGIN_MARKER}' region")
            try:
                cell.source = strip_solution(cell.source)
            except ValueError as exc:
                raise ValueError(f"cell {index}: {exc}") from None
        elif has_marker:
            raise ValueError(f"cell {index} has solution markers but is not tagged {SOLUTION_TAG!r}: "
                             "its solution would stay in the student notebook")
        if cell.cell_type == "code" and (SOLUTION_TAG in tags or CHECK_TAG in tags):
            cell.outputs = []
            cell.execution_count = None
    return nb


def build_student_notebooks(src_dir: str | Path, out_dir: str | Path) -> list[Path]:
    """Write the student version of every ``src_dir/*.ipynb`` to ``out_dir`` (same names); returns the paths.

    ``out_dir`` is created if needed and must not be ``src_dir`` (the teacher versions would be lost).
    Each file is written atomically; a notebook with a marker problem raises before anything is written.
    """
    src_dir, out_dir = Path(src_dir), Path(out_dir)
    if not src_dir.is_dir():
        raise FileNotFoundError(f"{src_dir} is not a folder of notebooks")
    if out_dir.resolve() == src_dir.resolve():
        raise ValueError(f"the student notebooks must go to another folder than {src_dir}: "
                         "writing them there would overwrite the teacher versions")
    sources = sorted(src_dir.glob("*.ipynb"))
    if not sources:
        raise FileNotFoundError(f"no notebooks (*.ipynb) in {src_dir}")
    import nbformat

    students = []
    for path in sources:
        try:
            students.append(student_version(nbformat.read(path, as_version=4)))
        except ValueError as exc:
            raise ValueError(f"{path.name}: {exc}") from None
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for path, nb in zip(sources, students):
        target = out_dir / path.name
        atomic_write_bytes(target, nbformat.writes(nb).encode())
        written.append(target)
    return written


@dataclass(frozen=True)
class Grade:
    """One exercise of a graded notebook: the checker's verdict on the function its solution cell defines."""

    notebook: str
    """The notebook's path, as found under the paths given (``alice/05_alpha_sweep.ipynb``)."""
    exercise: str
    """The exercise (the function the student completes), or '?' for a solution cell that defines none."""
    passed: bool
    """Whether the checker passed the student's function."""
    message: str
    """The checker's sentence, or why the cell could not be checked."""


def _notebook_paths(paths: Iterable[str | Path]) -> list[Path]:
    """Every notebook named in ``paths``: a .ipynb file itself, a folder's *.ipynb in name order."""
    found: list[Path] = []
    for path in map(Path, paths):
        if path.is_dir():
            inside = sorted(path.glob("*.ipynb"))
            if not inside:
                raise FileNotFoundError(f"no notebooks (*.ipynb) in {path}")
            found += inside
        elif path.suffix == ".ipynb" and path.is_file():
            found.append(path)
        else:
            raise FileNotFoundError(f"{path} is neither a notebook (.ipynb) nor a folder of notebooks")
    return found


def _grade_cell(notebook: str, source: str) -> Grade:
    """Run one solution cell in a fresh namespace that holds ``np`` (every lab's first code cell imports numpy
    as np) and check the exercise function it defines; the checker's printout is captured, not shown."""
    try:
        tree = ast.parse(source)
    except SyntaxError as exc:
        return Grade(notebook, "?", False, f"The cell does not parse: {exc.msg} (line {exc.lineno}).")
    names = [node.name for node in tree.body if isinstance(node, ast.FunctionDef) and node.name in CHECKERS]
    if not names:
        return Grade(notebook, "?", False, "The cell defines no exercise function "
                                           f"(one of {', '.join(CHECKERS)}).")
    name = names[-1]
    namespace: dict = {"np": np}
    quiet = io.StringIO()
    try:
        with contextlib.redirect_stdout(quiet):
            # the students' code, which the caller chose to run
            exec(compile(tree, f"<{notebook}: {name}>", "exec"), namespace)  # noqa: S102
    except Exception as exc:  # noqa: BLE001 - a student's cell that fails is graded, not raised
        return Grade(notebook, name, False, f"The cell does not run: {type(exc).__name__}: {exc}.")
    with contextlib.redirect_stdout(quiet):
        result = CHECKERS[name](namespace[name])
    return Grade(notebook, name, result.passed, result.message)


def grade_notebooks(paths: Iterable[str | Path]) -> list[Grade]:
    """The checker's verdict on every exercise of the notebooks in ``paths`` (files or folders of them).

    Each cell tagged ``solution`` runs on its own in a fresh namespace that holds ``np`` (as every lab's
    first code cell imports it), and the function it defines goes to its checker. This runs the students'
    code on this machine: grade only notebooks you would run yourself. A notebook without solution cells
    gives no grade, one that cannot be read one failed grade ('?'); a path that is neither a notebook nor a
    folder of them raises ``FileNotFoundError``.
    """
    import nbformat

    grades = []
    for path in _notebook_paths(paths):
        try:
            nb = nbformat.read(path, as_version=4)
        except Exception as exc:  # noqa: BLE001 - a damaged submission is graded, the others still are
            text = " ".join(str(exc).split())[:200]
            why = f"Not a readable notebook: {type(exc).__name__}: {text}."
            grades.append(Grade(str(path), "?", False, why))
            continue
        for cell in nb.cells:
            if cell.cell_type == "code" and SOLUTION_TAG in cell.get("metadata", {}).get("tags", []):
                grades.append(_grade_cell(str(path), cell.source))
    return grades


__all__ = ["BEGIN_MARKER", "CHECK_TAG", "END_MARKER", "SOLUTIONS", "SOLUTION_TAG", "Grade",
           "build_student_notebooks", "exercise_cells", "grade_notebooks", "solution_function",
           "strip_solution", "student_version"]
