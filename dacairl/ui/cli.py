"""``python -m dacairl``: the command line of the project.

Every command takes ``--seed`` and ``--json`` (print one final JSON line of results, for scripts).
Errors from bad input (unknown env, missing or corrupt file, bad sizes) print one clear line and
exit with status 2, never a traceback.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from pathlib import Path
from typing import Any, Callable

import torch

from dacairl.algorithms.registry import ALGORITHMS, LEARNING_STARTS, algorithm_config, learner_config, make_trainer
from dacairl.algorithms.reward_transfer import load_transfer_reward, train_on_reward
from dacairl.data import collect_expert_dataset, load_dataset
from dacairl.envs import FIXED_HORIZON_KWARGS, HARDCORE_SEEDS, SUPPORTED_ENVS, env_info, make_env
from dacairl.evaluate import evaluate
from dacairl.lab.live import BUDGETS as LIVE_BUDGETS, LESSONS, publish_live, run_lesson
from dacairl.lab import compat
from dacairl.lab.experiments import ALGO_NAMES, EXPERIMENTS, PIPELINE_ALGO, SIZES, get_experiment, variant_text
from dacairl.lab.pipeline import STAGES, PipelineConfig, PipelineError, is_results_folder, run_pipeline
from dacairl.lab.results import publish
from dacairl.lab.sweep import SweepError, run_sweep
from dacairl.learners import SAC, train_off_policy
from dacairl.learners.expert import make_card, train_expert
from dacairl.learners.replay import ReplayBuffer
from dacairl.learners.run import RunConfig, seed_everything
from dacairl.policy import load_policy
from dacairl.ui.demo import run_demo
from dacairl.ui.figures import write_figures
from dacairl.ui.filmstrips import make_filmstrips, unfilmed_policies
from dacairl.ui.labs import build_student_notebooks, grade_notebooks
from dacairl.ui.notebooks import NOTEBOOKS_DIR, execute_all, readers_of
from dacairl.ui.plots import save_comparison_figure
from dacairl.ui.report import ROOT, regenerate, unbacked_numbers

EPILOG = """examples:
  python -m dacairl demo
  python -m dacairl expert train --env InvertedPendulum-v5 --out runs/expert-ip
  python -m dacairl expert card --env InvertedPendulum-v5 --run runs/expert-ip
  python -m dacairl expert collect --env BipedalWalker-v3 --size 30000 --seed 0 --out data/bw-30k.npz
  python -m dacairl evaluate assets/experts/BipedalWalker-v3.pt --env BipedalWalker-v3 --hardcore --episodes 20
  python -m dacairl train dac --env BipedalWalker-v3 --expert data/bw-30k.npz --steps 600000 --out runs/dac-bw
  python -m dacairl train airl --env BipedalWalker-v3 --expert data/bw-30k.npz --steps 600000 --hardcore-eval --out runs/airl-bw
  python -m dacairl train transfer --env BipedalWalker-v3 --hardcore --reward runs/airl-bw/reward_g.pt --steps 600000 --out runs/transfer-g
  python -m dacairl experiments
  python -m dacairl labs --student student-notebooks
  python -m dacairl labs --grade submissions/
  python -m dacairl sweep domain-shift --size lab --workers 2 --out runs/sweeps
  python -m dacairl sweep reward-transfer --size paper --reuse-from runs/sweeps/domain-shift-paper --out runs/sweeps/rt
  python -m dacairl frames
  python -m dacairl pipeline --env BipedalWalker-v3 --expert-size 30000 --augmented-size 300000 --dac-steps 600000 --airl-steps 600000 --out runs/dac-airl
"""


class CLIError(Exception):
    """A user error: printed as one line, exit status 2."""


def _positive(kind: type = int) -> Callable[[str], Any]:
    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a {kind.__name__}, got {text!r}") from None
        if value <= 0:
            raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
        return value

    return parse


def _env_id(text: str) -> str:
    if text not in SUPPORTED_ENVS:
        raise argparse.ArgumentTypeError(f"unknown environment {text!r}; supported: {', '.join(SUPPORTED_ENVS)}")
    return text


def _common(p: argparse.ArgumentParser, seed_default: int = 0) -> None:
    p.add_argument("--seed", type=int, default=seed_default, help=f"random seed (default {seed_default})")
    p.add_argument("--json", action="store_true", help="print one final JSON line of results")
    p.add_argument("--no-progress", action="store_true", help="hide progress bars")


def _nonnegative(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an int, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text}")
    return value


def _unit_interval(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not 0.0 <= value <= 1.0:  # also refuses nan
        raise argparse.ArgumentTypeError(f"must be in [0, 1], got {text}")
    return value


def _transition_count(text: str) -> int:
    """'30k' -> 30000, '1M' -> 1000000, '2500' -> 2500 (how the paper writes data sizes)."""
    scale = {"k": 1_000, "m": 1_000_000}.get(text[-1:].lower(), 1)
    digits = text[:-1] if scale > 1 else text
    if not digits.isdigit():
        raise ValueError(text)
    return int(digits) * scale


def _augmentation(text: str) -> tuple[int, int]:
    try:
        n, m = (_transition_count(part.strip()) for part in text.split("->"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an augmentation scale N->M such as 30k->300k, got {text!r}") \
            from None
    return n, m


def _variant(text: str) -> tuple[tuple[str, object], ...]:
    """'entropy_weight=0.1' or 'a=1;b=[32,32]' -> sorted (key, value) pairs; values read as JSON where they can."""
    pairs = []
    for part in filter(None, (p.strip() for p in text.split(";"))):
        key, sep, raw = part.partition("=")
        if not sep or not key.strip():
            raise argparse.ArgumentTypeError(f"expected KEY=VALUE pairs separated by ';', got {text!r}")
        try:
            value = json.loads(raw)
        except ValueError:
            value = raw.strip()
        pairs.append((key.strip(), tuple(value) if isinstance(value, list) else value))
    if not pairs:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE pairs separated by ';', got {text!r}")
    return tuple(sorted(pairs))


def _hidden(text: str) -> tuple[int, ...]:
    try:
        sizes = tuple(int(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated layer sizes such as 64,64, got {text!r}") from None
    if not sizes or min(sizes) < 1:
        raise argparse.ArgumentTypeError(f"layer sizes must be >= 1, got {text!r}")
    return sizes


#: ``train ALGO``: (one-line summary, description) of each algorithm.
TRAIN_ALGOS: dict[str, tuple[str, str]] = {
    "sac": ("Soft Actor-Critic on the environment's own reward (the RL baseline; how experts are made)",
            "SAC (Haarnoja et al. 2018): off-policy maximum-entropy RL on the environment's reward. "
            "No expert data: it is the reinforcement-learning baseline and the way experts are trained."),
    "dac": ("Discriminator-Actor-Critic: imitate expert data with D(s, a), absorbing states, TD3 or SAC",
            "DAC (Kostrikov et al. 2019, the paper's Algorithm 1): a discriminator D(s, a) with gradient "
            "penalty tells expert from policy transitions; the off-policy learner (TD3 by default, or SAC) "
            "maximises the reward log D - log(1 - D), recomputed from the current D at every minibatch; "
            "true terminations lead to an absorbing state."),
    "airl": ("Adversarial Inverse RL: imitate expert data and recover a transferable reward g(s); PPO or SAC",
             "AIRL (Fu et al. 2018): discriminator logit f(s, a, s') - log pi(a|s) with "
             "f = g(s) + gamma h(s') - h(s); the learner maximises f - 0.1 log pi (PPO, the default; the entropy "
             "weight 0.1 is inverse_rl's and the best of airl-tuning) or f with SAC's own entropy term (SAC); true terminations lead to an absorbing state. "
             "The disentangled reward g is exported as RUN/reward_g.pt. PPO trains in whole rollouts of "
             "2048 steps, so it may run a little past --steps."),
    "mixed": ("DAC-regulated AIRL (paper 5.3): one SAC policy on alpha * L_DAC + (1 - alpha) * L_AIRL",
              "DAC-regulated AIRL (the paper's section 5.3, eq. 1): DAC's discriminator D(s, a) and AIRL's "
              "f(s, a, s') - log pi(a|s) train side by side on the same expert and replay data; one SAC "
              "actor minimises alpha * L_DAC + (1 - alpha) * L_AIRL, where L_DAC and L_AIRL are SAC's actor "
              "loss against a critic trained on DAC's reward and one trained on AIRL's. --alpha 1 is "
              "DAC (SAC), --alpha 0 is AIRL (SAC). AIRL's reward g is exported as RUN/reward_g.pt. "
              "Example: python -m dacairl train mixed --alpha 0.5 --env BipedalWalker-v3 "
              "--expert data/bw-30k.npz --steps 600000 --hardcore-eval --out runs/mixed-bw"),
    "transfer": ("Reward transfer: a fresh PPO policy on a learned reward (AIRL's g or DAC's D) or the env's",
                 "Reward transfer (Fu et al. 2018's test of AIRL; dacairl.algorithms.reward_transfer): a fresh PPO "
                 "policy trains, usually in the shifted domain (--hardcore), on the reward --reward gives: an "
                 "AIRL reward file (RUN/reward_g.pt of `train airl` or `train mixed`: g(s)) or a DAC run folder "
                 "(its discriminator: log D - log(1 - D)); without --reward, on the env's reward (the ceiling). "
                 "A true termination also earns the absorbing state's discounted value. Evaluation uses the "
                 "env's true return. Example: python -m dacairl train transfer --env BipedalWalker-v3 --hardcore "
                 "--reward runs/airl-bw/reward_g.pt --steps 600000 --out runs/transfer-g"),
}

TRAIN_EPILOG = """run folder: config.json, metrics.csv, checkpoint.pt (resumable), policy.pt (final), policy_best.pt
(best evaluation), result.json. --resume continues OUT/checkpoint.pt up to the new --steps and refuses
a folder made by another algorithm, env, learner, network size or seed; without --resume an existing run
folder is refused rather than overwritten.
"""

def _train_flags(q: argparse.ArgumentParser, algo: str) -> None:
    q.add_argument("--env", type=_env_id, required=True, help="environment id")
    if algo == "transfer":
        q.add_argument("--reward", type=Path, default=None, metavar="FILE_OR_DAC_RUN",
                       help="the reward to train on: an AIRL reward file (reward_g.pt) or a DAC run folder "
                            "(config.json, checkpoint.pt), learned on --env (default: the env's own reward)")
        q.add_argument("--hardcore", action="store_true",
                       help="BipedalWalker-v3 only: train on hardcore terrain (the shifted domain); evaluations "
                            "then also run on the hardcore terrain seeds of the paper's Table 1")
    else:
        # Not offered: given anyway, they are refused with a clear message (cmd_train).
        q.add_argument("--reward", type=Path, default=None, help=argparse.SUPPRESS)
        q.add_argument("--hardcore", action="store_true", help=argparse.SUPPRESS)
    if algo in ("sac", "transfer"):
        # Not offered: given anyway, they are refused with a clear message (cmd_train).
        q.add_argument("--expert", type=Path, default=None, help=argparse.SUPPRESS)
        q.add_argument("--expert-size", type=_positive(), default=None, help=argparse.SUPPRESS)
    else:
        q.add_argument("--expert", type=Path, required=True, metavar="FILE",
                       help="expert dataset (.npz from `expert collect`) for --env")
        q.add_argument("--expert-size", type=_positive(), default=None, metavar="N",
                       help="use only the first N transitions of FILE (default: all)")
    if algo in ("dac", "airl"):
        learners = ALGORITHMS[algo].learners
        q.add_argument("--learner", choices=learners, default=learners[0],
                       help=f"policy optimiser (default {learners[0]})")
    if algo == "mixed":
        q.add_argument("--alpha", type=float, default=0.5, metavar="A",
                       help="weight of DAC in the policy loss alpha * L_DAC + (1 - alpha) * L_AIRL, in [0, 1]: "
                            "1 trains on DAC's loss alone, 0 on AIRL's alone (both discriminators train either "
                            "way); not SAC's entropy temperature (default 0.5)")
    if algo in ("dac", "airl"):
        q.add_argument("--no-absorbing", dest="absorbing", action="store_false", default=None,
                       help="the ablation: a true termination ends the episode's value (0 after it) instead of "
                            "leading to an absorbing state whose reward D learns")
    if algo not in ("sac", "transfer"):
        q.add_argument("--absorbing-action", choices=["zero", "policy"], default=None,
                       help="the action an off-policy critic's target takes in the absorbing state: the zero "
                            "action of its self-loop (zero, the default: no action the critic never saw) or the "
                            "actor's (policy, for comparison; one of four paper-budget DAC seeds diverged with it); the zero "
                            "action is google-research dac's rule (ddpg_td3.py); see dacairl.algorithms.adversarial")
    if algo not in ("sac", "transfer"):
        q.add_argument("--fixed-horizon", action="store_true",
                       help="Hopper-v5 only: a fall does not end a training episode, which runs to the time limit "
                            "(seals' fixed-horizon form, what imitation benchmarks AIRL on), so a learned reward "
                            "cannot pay the policy to fall; evaluations keep the task's terminations; see "
                            "docs/findings/airl-fixed-horizon.md")
    q.add_argument("--steps", type=_positive(), required=True, help="environment steps to train for (total, "
                   "counting those already done when resuming)")
    q.add_argument("--out", type=Path, required=True, help="run folder")
    q.add_argument("--resume", action="store_true", help="continue the run in OUT from OUT/checkpoint.pt")
    q.add_argument("--threads", type=_positive(), default=1, help="torch threads (default 1)")
    q.add_argument("--eval-every", type=_nonnegative, default=10_000, metavar="N",
                   help="evaluate the deterministic policy every N env steps (0: only at the end; default 10000)")
    q.add_argument("--eval-episodes", type=_nonnegative, default=5, metavar="N",
                   help="episodes per evaluation (0: no evaluation; default 5)")
    q.add_argument("--hardcore-eval", action="store_true",
                   help="BipedalWalker-v3 only: also evaluate on the hardcore terrain seeds of the paper's Table 1")
    off_policy = "" if algo != "airl" else " (not with --learner ppo, which has no warm-up)"
    q.add_argument("--learning-starts", type=_nonnegative, default=None, metavar="N",
                   help=argparse.SUPPRESS if algo == "transfer" else
                   f"random actions and no updates for the first N steps{off_policy} (default {LEARNING_STARTS})")
    defaults = {"sac": "256,256", "dac": "256,256 (td3, sac)", "airl": "64,64 (ppo), 256,256 (sac)",
                "mixed": "256,256 (sac)", "transfer": "64,64 (ppo)"}[algo]
    q.add_argument("--hidden", type=_hidden, default=None, metavar="SIZES",
                   help=f"hidden layer sizes of the learner's actor and critic, e.g. 32,32 for quick tests "
                        f"(default {defaults}; discriminators keep theirs)")
    _common(q)


PIPELINE_EPILOG = """stages: expert -> dac -> augment -> dac-airl -> airl-only -> evaluate -> report. Rerunning
the same command resumes at the first unfinished stage (a training stage from its checkpoint); a folder
made with other settings is refused. OUT: pipeline.json, expert.npz, dac/, augmented.npz, dac-airl/,
airl-only/, evaluation.json, comparison.txt, comparison.png, results.json, stages/<stage>.json.

example (the paper's main case, 30k -> 300k, hours):
  python -m dacairl pipeline --env BipedalWalker-v3 --expert-size 30000 --augmented-size 300000 \\
      --dac-steps 600000 --airl-steps 600000 --seed 0 --out runs/dac-airl-30k-300k
"""


def _add_demo(sub) -> None:
    """The ``demo`` command."""
    p = sub.add_parser("demo", help="the shipped BipedalWalker expert on both terrains, then the DAC-AIRL "
                                    "workflow at demo size (a minute or two)",
                       description="Part 1: evaluate the shipped BipedalWalker-v3 expert on normal and hardcore "
                                   "terrain, print a table, and write a GIF and a PNG filmstrip of it walking. "
                                   "Part 2: the DAC-AIRL workflow (expert data -> DAC -> augment -> AIRL, vs "
                                   "AIRL-only) on InvertedPendulum-v5 at a size that runs in a minute or two on one "
                                   "core; resumable in OUT/workflow-seed<SEED>/.")
    p.add_argument("--episodes", type=_positive(), default=5, help="part 1: episodes per terrain (default 5)")
    p.add_argument("--out", type=Path, default=Path("demo-output"),
                   help="folder for the GIF/PNG and the workflow (default demo-output)")
    p.add_argument("--no-video", action="store_true", help="skip the GIF/PNG")
    p.add_argument("--only", choices=["expert", "workflow"], default=None, help="run only this part")
    _common(p)


def _add_expert(sub) -> None:
    """The ``expert`` command."""
    p = sub.add_parser("expert", help="train, card and collect data from SAC experts",
                       description="The SAC experts every imitation run learns from: `train` one with the project's "
                                   "preset, `card` it (evaluate on fixed seeds and install it as "
                                   "assets/experts/<env>.pt with its card <env>.json), `collect` an expert dataset "
                                   "from the shipped one. The shipped experts cover BipedalWalker-v3, Hopper-v5 and "
                                   "InvertedPendulum-v5.")
    esub = p.add_subparsers(dest="expert_command", metavar="ACTION", required=True)
    q = esub.add_parser("train", help="train a SAC expert with the project's preset for the env",
                        description="Train a SAC expert (settings: dacairl.learners.expert.EXPERT_PRESETS) into a run "
                                    "folder: config.json, metrics.csv, checkpoint.pt, policy.pt, policy_best.pt.")
    q.add_argument("--env", type=_env_id, required=True, help="environment id")
    q.add_argument("--out", type=Path, required=True, help="run folder")
    q.add_argument("--steps", type=_positive(), default=None, help="env steps (default: the preset's)")
    q.add_argument("--threads", type=_positive(), default=1, help="torch threads (default 1)")
    q.add_argument("--resume", action="store_true", help="continue from OUT/checkpoint.pt")
    q.add_argument("--no-compile", action="store_true", help="do not torch.compile the losses")
    _common(q)
    q = esub.add_parser("card", help="evaluate a trained expert on card seeds and install it in assets/experts/",
                        description="Evaluate RUN/policy_best.pt (or policy.pt) on evaluation seeds that "
                                    "training never used and write assets/experts/<env>.{pt,json}.")
    q.add_argument("--env", type=_env_id, required=True, help="environment id")
    q.add_argument("--run", type=Path, required=True, help="run folder of `expert train`")
    q.add_argument("--episodes", type=_positive(), default=20, help="evaluation episodes (default 20)")
    q.add_argument("--which", choices=["best", "final"], default="best", help="which policy to ship (default best)")
    q.add_argument("--no-install", action="store_true", help="only print the card")
    _common(q)
    q = esub.add_parser("collect", help="roll out the shipped expert into an expert dataset",
                        description="Roll out an expert's deterministic policy (whole episodes, cut to exactly "
                                    "--size transitions) into a .npz dataset (see dacairl.data).")
    q.add_argument("--env", type=_env_id, required=True, help="environment id")
    q.add_argument("--size", type=_positive(), required=True, help="number of transitions")
    q.add_argument("--out", type=Path, required=True, help="output .npz file")
    q.add_argument("--policy", type=Path, default=None, help="policy file (default: the shipped expert)")
    q.add_argument("--envs", type=_positive(), default=8, help="environments stepped in lockstep (default 8)")
    _common(q)


def _add_evaluate(sub) -> None:
    """The ``evaluate`` command."""
    p = sub.add_parser("evaluate", help="evaluate a policy file",
                       description="Evaluate a policy (deterministic actions) and print mean/std/min/max "
                                   "return and episode length.")
    p.add_argument("policy", type=Path, help="policy file (.pt)")
    p.add_argument("--env", type=_env_id, default=None, help="environment id (default: the policy's)")
    p.add_argument("--hardcore", action="store_true", help="BipedalWalker hardcore terrain")
    p.add_argument("--paper-seeds", action="store_true",
                   help="hardcore terrain seeds 42, 1126, 1140, 37 of the paper's Table 1 (implies --hardcore)")
    p.add_argument("--episodes", type=_positive(), default=10, help="episodes (default 10)")
    p.add_argument("--stochastic", action="store_true", help="sample actions instead of the mean")
    _common(p, seed_default=10_000_000)


def _add_notebooks(sub) -> None:
    """The ``notebooks`` command."""
    p = sub.add_parser("notebooks", help="execute the lab notebooks in quick mode and store their outputs",
                       description="Run notebooks/*.ipynb top to bottom with DACAIRL_QUICK=1 and write them "
                                   "back with outputs (what nbval checks in CI).")
    p.add_argument("names", nargs="*", help="only notebooks whose file name contains one of these")
    p.add_argument("--timeout", type=_positive(), default=900, help="seconds per cell (default 900)")
    _common(p)


def _add_report(sub) -> None:
    """The ``report`` command."""
    p = sub.add_parser("report", help="regenerate the README's verdict table and docs/ tables from assets/",
                       description="Rewrite the blocks between <!-- NAME:start/end --> markers in README.md, "
                                   "docs/results.md, docs/benchmarks.md and docs/cli.md from assets/ and the "
                                   "CLI's parsers, and draw the paper's curves of today's runs into docs/figures/.")
    p.add_argument("--check", action="store_true", help="exit 2 if a generated file is out of date, or if the "
                   "hand-written prose of docs/results.md quotes a result that no generated table shows")
    _common(p)


def _add_labs(sub) -> None:
    """The ``labs`` command."""
    p = sub.add_parser("labs", help="write the student versions of the lab notebooks (exercises left to do), "
                                    "or grade students' notebooks",
                       description="--student OUT writes the student version of every notebooks/*.ipynb "
                                   "into a folder: each exercise's solution becomes a # TODO and raise "
                                   "NotImplementedError, and the outputs of exercise and checker cells are "
                                   "removed. --grade runs each solution cell of the given notebooks (files "
                                   "or folders) on its own and its function through the exercise's checker, "
                                   "and prints a table of what passes; it runs the students' code on this "
                                   "machine (see dacairl.ui.labs).")
    task = p.add_mutually_exclusive_group(required=True)
    task.add_argument("--student", type=Path, metavar="OUT",
                      help="folder for the student notebooks (created if needed; not notebooks/ itself)")
    task.add_argument("--grade", type=Path, nargs="+", metavar="NOTEBOOK",
                      help="students' notebooks, or folders of them, to grade")
    p.add_argument("--json", action="store_true", help="print one final JSON line of results")


def _add_train(sub) -> None:
    """The ``train`` command."""
    p = sub.add_parser("train", help="train SAC, DAC, AIRL, DAC-regulated AIRL or PPO on a learned reward into a "
                                     "resumable run folder",
                       description="Train one algorithm into a run folder (config.json, metrics.csv, "
                                   "checkpoint.pt, policy.pt, policy_best.pt, result.json; AIRL and mixed "
                                   "also reward_g.pt). DAC, AIRL and mixed (DAC-regulated AIRL) imitate an "
                                   "expert dataset made by `expert collect`; SAC learns from the "
                                   "environment's reward; transfer trains PPO on a learned reward.",
                       epilog=TRAIN_EPILOG)
    tsub = p.add_subparsers(dest="algo", metavar="ALGO", required=True)
    for algo, (summary, description) in TRAIN_ALGOS.items():
        q = tsub.add_parser(algo, help=summary, description=description, epilog=TRAIN_EPILOG)
        _train_flags(q, algo)


def _add_experiments(sub) -> None:
    """The ``experiments`` command."""
    p = sub.add_parser("experiments", help="list the paper's experiments, their paper reference and run counts",
                       description="List the experiment presets of dacairl.lab.experiments: where each is in the "
                                   "paper, what it runs, and how many runs each size (quick, lab, paper) has.")
    p.add_argument("--json", action="store_true", help="print one final JSON line of results")


def _add_sweep(sub) -> None:
    """The ``sweep`` command."""
    p = sub.add_parser("sweep", help="run an experiment's grid of runs on a local process pool or Ray (resumable)",
                       description="Run every run of an experiment at one size into OUT: expert datasets in "
                                   "OUT/data/ (collected once from the shipped experts), run folders in "
                                   "OUT/runs/<run_id>/, one JSON line per finished run appended to "
                                   "OUT/records.jsonl. Rerunning the same command skips recorded runs and "
                                   "resumes interrupted ones from their checkpoints (it says from which step); "
                                   "stopping a sweep (Ctrl-C, kill) stops its workers within seconds. Each "
                                   "evaluation of a run prints a line (on Ray too: the driver prints them). A run of an augmentation "
                                   "experiment is a DAC-AIRL pipeline (OUT/runs/<run_id>/ is its folder, "
                                   "resumed at its first unfinished stage) with one record per arm: DAC, "
                                   "DAC-AIRL, AIRL-only.",
                       epilog="experiments: see `python -m dacairl experiments`.")
    p.add_argument("experiment", metavar="EXPERIMENT", help="experiment name (see `python -m dacairl experiments`)")
    p.add_argument("--size", default="quick", metavar="SIZE",
                   help="quick (seconds per run), lab (minutes per run) or paper (the paper's budgets); "
                        "default quick")
    p.add_argument("--workers", type=_positive(), default=1, help="parallel runs, one process and one torch "
                   "thread each (default 1); with --backend ray and no --ray-address, the CPUs of the local Ray")
    p.add_argument("--backend", choices=["local", "ray"], default="local",
                   help="local: a process pool on this machine (default); ray: one Ray task (1 CPU) per run, "
                        "needs `pip install ray` (optional; the version environment.txt pins)")
    p.add_argument("--ray-address", metavar="ADDR", default=None,
                   help="with --backend ray: join this Ray cluster ('auto' for the one `ray start` runs here, "
                        "or ray://HOST:10001) instead of starting a local one; every node must see --out at the "
                        "same path and have dacairl installed")
    p.add_argument("--out", type=Path, required=True, help="sweep folder (data/, runs/, records.jsonl)")
    p.add_argument("--env", type=_env_id, action="append", default=None, metavar="ENV",
                   help="only the runs on this environment (repeatable)")
    p.add_argument("--algo", choices=["dac", "airl", "mixed", "dac-airl", "airl-g", "dac-d", "env"],
                   action="append", default=None,
                   help="only the runs of this algorithm (repeatable; dac-airl: the pipelines of the augmentation "
                        "experiments; airl-g, dac-d, env: the arms of reward-transfer)")
    p.add_argument("--seed", type=_nonnegative, action="append", default=None, dest="seeds", metavar="SEED",
                   help="only the runs with this run seed (repeatable), e.g. one seed per machine")
    p.add_argument("--alpha", type=_unit_interval, action="append", default=None, dest="alphas", metavar="A",
                   help="only the DAC-regulated AIRL runs with this alpha (repeatable; alpha-sweep), e.g. "
                        "one alpha per core")
    p.add_argument("--variant", type=_variant, action="append", default=None, dest="variants", metavar="SETTINGS",
                   help="only the runs of this variant of the experiment, its settings as KEY=VALUE separated by "
                        "';' (repeatable; quote it in a shell), e.g. --variant entropy_weight=0.1 for airl-tuning; "
                        "`python -m dacairl experiments --json` lists each experiment's variants")
    p.add_argument("--augmentation", type=_augmentation, action="append", default=None, dest="augmentations",
                   metavar="N->M", help="only the DAC-AIRL pipelines of this augmentation scale, e.g. 30k->300k "
                                        "(repeatable; quote it in a shell: '30k->300k')")
    p.add_argument("--before", metavar="KEY", default=None,
                   help="run the selected training runs as they ran before the default KEY changed (that setting "
                        "and any changed after it at their old values; a run id of its own, published beside "
                        "today's), to measure an old value over more seeds, e.g. `sweep sanity --size paper --env "
                        "Hopper-v5 --algo airl --seed 1 --before entropy_weight`; the keys: "
                        + ", ".join(dict.fromkeys(pin.key for pin in compat.PINS)))
    p.add_argument("--reuse-from", type=Path, action="append", default=[], metavar="SWEEP",
                   help="another sweep folder (repeatable): a DAC-AIRL pipeline copies a DAC or AIRL run of it "
                        "that trained with the same settings, data and seed instead of training it again, e.g. "
                        "augmentation-hardcore's 30k pipelines take domain-shift's DAC runs; reward-transfer's "
                        "dac-d arm takes domain-shift's seed-0 DAC run of the same size as its reward. A results "
                        "folder (assets/results) lends its published runs the same way: a pipeline stage takes a "
                        "finished run's shipped policy, so a 600k-step DAC need not train again")
    p.add_argument("--json", action="store_true", help="print one final JSON line of results")
    p.add_argument("--no-progress", action="store_true",
                   help="no line per finished run, nor per evaluation of a run")


def _add_results(sub) -> None:
    """The ``results`` command."""
    description = ("Merge the records of a sweep folder (OUT/records.jsonl of `sweep`) into "
                   "assets/results/<experiment>-<size>.jsonl, keyed by run id. Runs still training are published as "
                   "progress records (complete: false, the steps and curve so far) and replaced by their full record "
                   "once finished. Finished runs' final policies are copied to assets/results/policies/. Then "
                   "`python -m dacairl report` regenerates the README's verdicts and docs/results.md from them, and "
                   "`python -m dacairl notebooks NN` executes again the notebooks that print them (named at the end: "
                   "nbval compares their stored outputs, so CI fails until they are).")
    p = sub.add_parser("results", help="publish a sweep's records into assets/results/ (what the notebooks, docs/results.md and the "
                            "README's verdicts read)", description=description)
    rsub = p.add_subparsers(dest="results_command", metavar="ACTION", required=True)
    q = rsub.add_parser("publish", help="merge a sweep folder's records into assets/results/ (or ship a "
                                        "finished pipeline folder to assets/results/pipelines/)",
                        description=description)
    q.add_argument("sweep_dir", type=Path, metavar="SWEEP", help="a sweep folder (records.jsonl, runs/), or a "
                   "finished `pipeline` folder (its results.json, comparison.txt and .png are shipped)")
    q.add_argument("--no-progress-records", action="store_true", help="publish finished runs only")
    q.add_argument("--no-policies", action="store_true", help="do not copy the finished runs' policies")
    q.add_argument("--frames", action="store_true", help="also film the newly shipped policies into "
                   "assets/results/frames/ (a few seconds each; else a line says how many are unfilmed)")
    q.add_argument("--json", action="store_true", help="print one final JSON line of results")


def _add_frames(sub) -> None:
    """The ``frames`` command."""
    p = sub.add_parser("frames", help="film every shipped policy of assets/results/ into a filmstrip PNG "
                                      "(what the explorer shows)",
                       description="Precompute one filmstrip per shipped policy of assets/results/policies/ into "
                                   "assets/results/frames/<run_id>.png (dacairl.ui.filmstrips.make_filmstrips): a "
                                   "deterministic episode, a few seconds per policy. A filmstrip of the same "
                                   "policy file is kept.")
    p.add_argument("--force", action="store_true", help="film every policy again, even when up to date")
    p.add_argument("--json", action="store_true", help="print one final JSON line of results")
    p.add_argument("--no-progress", action="store_true", help="no line per filmstrip")


def _add_pipeline(sub) -> None:
    """The ``pipeline`` command: the DAC-AIRL workflow."""
    defaults = PipelineConfig()
    p = sub.add_parser(
        "pipeline",
        help="the DAC-AIRL workflow: expert data -> DAC -> augment -> AIRL, vs AIRL-only (resumable)",
        description="The DAC-AIRL workflow (paper sections 5.1-5.2, 6.4): collect n expert transitions, train\n"
                    "DAC on them, augment them to m with DAC rollouts, train AIRL on the m and, for comparison,\n"
                    "AIRL on the n alone; evaluate DAC, DAC-AIRL and AIRL-only on normal and (BipedalWalker)\n"
                    "hardcore terrain. Writes a table, a figure and results.json into OUT.",
        epilog=PIPELINE_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--env", type=_env_id, required=True, help="environment id")
    p.add_argument("--expert-size", type=_positive(), required=True, metavar="N",
                   help="n: expert transitions")
    p.add_argument("--augmented-size", type=_positive(), required=True, metavar="M",
                   help="m: transitions after augmentation (M > N)")
    p.add_argument("--dac-steps", type=_positive(), required=True, metavar="STEPS", help="env steps of DAC")
    p.add_argument("--airl-steps", type=_positive(), required=True, metavar="STEPS",
                   help="env steps of each AIRL run (DAC-AIRL and AIRL-only)")
    p.add_argument("--out", type=Path, required=True, help="output folder (new, or one to resume)")
    p.add_argument("--data-seed", type=_nonnegative, default=0, help="seed of the expert data (default 0)")
    p.add_argument("--filter", type=_positive(), default=1, metavar="K",
                   help="roll out K times the transitions needed and keep the episodes the DAC discriminator "
                        "scores highest (default 1: no filter)")
    p.add_argument("--stochastic-rollouts", action="store_true",
                   help="augment with sampled actions instead of the mean (needs --dac-learner sac)")
    p.add_argument("--eval-episodes", type=_positive(), default=defaults.eval_episodes, metavar="N",
                   help=f"normal-terrain episodes of the final evaluation (default {defaults.eval_episodes})")
    p.add_argument("--eval-every", type=_nonnegative, default=0, metavar="N",
                   help="also evaluate during training every N steps, for learning curves (default 0: no)")
    p.add_argument("--dac-learner", choices=["td3", "sac"], default="td3", help="DAC's learner (default td3)")
    p.add_argument("--airl-learner", choices=["ppo", "sac"], default="ppo",
                   help="AIRL's learner (default ppo)")
    p.add_argument("--dac-hidden", type=_hidden, default=None, metavar="SIZES",
                   help="DAC's actor/critic layers, e.g. 64,64 (default 256,256)")
    p.add_argument("--airl-hidden", type=_hidden, default=None, metavar="SIZES",
                   help="AIRL's actor/critic layers (default 64,64 with ppo, 256,256 with sac)")
    p.add_argument("--ppo-n-steps", type=_positive(), default=defaults.ppo_n_steps, metavar="N",
                   help=f"steps per PPO rollout of AIRL (default {defaults.ppo_n_steps}; less: quicker runs)")
    p.add_argument("--learning-starts", type=_nonnegative, default=defaults.learning_starts, metavar="N",
                   help=f"random-action warm-up of the off-policy learners "
                        f"(default {defaults.learning_starts})")
    p.add_argument("--absorbing-action", choices=["zero", "policy"], default=defaults.absorbing_action,
                   help="the action DAC's critic target takes in the absorbing state: the zero action of its "
                        "self-loop (zero, the default, as google-research dac's ddpg_td3.py) or the actor's (policy, "
                        "for comparison)")
    p.add_argument("--airl-entropy-weight", type=float, default=defaults.airl_entropy_weight, metavar="W",
                   help=f"AIRL (PPO) stages: weight of -log pi in the reward f - w log pi (default "
                        f"{defaults.airl_entropy_weight:g}; 1 is log D - log(1 - D))")
    p.add_argument("--threads", type=_positive(), default=1, help="torch threads (default 1)")
    p.add_argument("--until", choices=STAGES, default=None, metavar="STAGE",
                   help=f"stop after this stage ({', '.join(STAGES)}); rerun without it to continue")
    p.add_argument("--reuse-from", type=Path, action="append", default=[], metavar="DIR",
                   help="another pipeline folder, or a training run folder (repeatable): copy each stage it "
                        "finished with the same inputs instead of running it (e.g. 30k->150k takes the expert "
                        "set, DAC and AIRL-only runs of a 30k->300k pipeline; a `train dac` run with the same "
                        "settings, expert data and seed is the DAC stage); or a results folder such as "
                        "assets/results, whose published runs lend their shipped policies the same way")
    _common(p)


def _add_live(sub) -> None:
    """The ``live`` command."""
    p = sub.add_parser("live", help="run the labs' live lessons on InvertedPendulum (minutes each) and publish "
                                    "their lab-size records",
                       description="Run a lab's live lesson (dacairl.lab.live) at a size: lab is what a lab runs "
                                   "on one core (minutes; each record holds its measured times), quick what CI runs. --publish writes the "
                                   "lab-size record (curves, wall times, provenance) to "
                                   "assets/results/live/LESSON.json, the figure each lab shows beside its live run.",
                       epilog="lessons: " + ", ".join(LESSONS) + ". reward-transfer at the lab size and seed 0 "
                              "trains on the rewards published with dac-vs-airl (assets/results/live/sources/); "
                              "otherwise on those of a dac-vs-airl run in OUT/reward-transfer/sources, trained "
                              "first if that folder has none. --publish with another seed writes "
                              "LESSON-seedN.json beside the seed-0 record the labs show.")
    p.add_argument("lessons", nargs="*", metavar="LESSON", help="lessons to run (default: all, in order)")
    p.add_argument("--size", choices=list(LIVE_BUDGETS), default="lab", help="default lab")
    p.add_argument("--out", type=Path, default=Path("runs/live"), help="folder of the run folders (default runs/live)")
    p.add_argument("--publish", action="store_true", help="write each lab-size record to assets/results/live/")
    p.add_argument("--threads", type=_positive(), default=1, help="torch threads (default 1: one core)")
    _common(p)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m dacairl",
        description="DAC-Augmented AIRL: train SAC experts, collect expert data, train DAC / AIRL / "
                    "DAC-AIRL, evaluate on normal and hardcore BipedalWalker.",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for add in (_add_demo, _add_expert, _add_evaluate, _add_notebooks, _add_labs, _add_report, _add_train, _add_experiments,
                _add_sweep, _add_results, _add_frames, _add_pipeline, _add_live):
        add(sub)
    return parser

# ------------------------------------------------------------------------------------------------


def cmd_demo(args) -> dict:
    return run_demo(episodes=args.episodes, out=args.out, video=not args.no_video, seed=args.seed,
                    progress=not args.no_progress, parts=(args.only,) if args.only else ("expert", "workflow"))


def cmd_expert(args) -> dict:
    if args.expert_command == "train":
        overrides = {"compile": False} if args.no_compile else None
        result = train_expert(args.env, args.out, steps=args.steps, seed=args.seed, threads=args.threads,
                                     resume=args.resume, progress=not args.no_progress, overrides=overrides)
        out = {"env_id": args.env, "steps": result.steps, "wall_time_s": result.wall_time_s,
               "best_eval_mean": result.best_eval_mean, "final_eval_mean": (result.final_eval or {}).get("mean"),
               "run_dir": str(args.out)}
        if not args.json:
            best = "none" if result.best_eval_mean is None else f"{result.best_eval_mean:.1f}"
            print(f"trained {args.env} for {result.steps} steps in {result.wall_time_s / 60:.1f} min; "
                  f"best eval {best}; run folder {args.out}")
        return out
    if args.expert_command == "card":
        if not (args.run / "config.json").exists():
            raise CLIError(f"{args.run} is not a run folder of `expert train` (no config.json)")
        card = make_card(args.env, args.run, episodes=args.episodes, which=args.which,
                                install=not args.no_install)
        if not args.json:
            ev = card["evaluation"]
            print(f"{args.env}: {ev['return_mean']:.1f} +- {ev['return_std']:.1f} (min {ev['return_min']:.1f}) "
                  f"over {ev['episodes']} episodes; target {card['target_return']}: "
                  f"{'met' if card['meets_target'] else 'NOT met'}")
        return card
    if args.expert_command == "collect":
        ds = collect_expert_dataset(args.env, args.size, seed=args.seed, policy_path=args.policy,
                                    n_envs=args.envs, progress=not args.no_progress)
        ds.save(args.out)
        summary = ds.summary()
        if not args.json:
            print(f"wrote {args.out}: {summary['size']} transitions from {summary['episodes']} episodes "
                  f"(mean complete-episode return {summary['return_mean']:.1f})")
        return {"out": str(args.out), **summary}
    raise CLIError(f"unknown expert action {args.expert_command}")


def cmd_evaluate(args) -> dict:
    policy = load_policy(args.policy)
    env_id = args.env or policy.env_id
    if env_id is None:
        raise CLIError(f"{args.policy} does not say which env it is for; pass --env")
    if env_id != policy.env_id and policy.env_id is not None:
        raise CLIError(f"{args.policy} is a policy for {policy.env_id}, not {env_id}")
    policy.seed(args.seed)
    seeds = list(HARDCORE_SEEDS) if args.paper_seeds else None
    result = evaluate(policy, env_id, hardcore=args.hardcore or args.paper_seeds, episodes=args.episodes,
                      seed=args.seed, seeds=seeds, deterministic=not args.stochastic)
    if not args.json:
        print(result)
    return result.to_dict()


def cmd_notebooks(args) -> dict:
    done = execute_all(args.names, timeout=args.timeout)
    return {"executed": [str(p) for p in done]}


def cmd_labs(args) -> dict:
    if args.grade:
        try:
            grades = grade_notebooks(args.grade)
        except FileNotFoundError as exc:
            raise CLIError(str(exc)) from None
        if not args.json:
            width = max([len(f"{g.notebook} {g.exercise}") for g in grades] or [0])
            for g in grades:
                verdict = "PASS" if g.passed else "FAIL"
                print(f"{g.notebook + ' ' + g.exercise:{width}s}  {verdict}  {g.message}")
            print(f"{sum(g.passed for g in grades)} of {len(grades)} exercises pass")
        return {"grades": [dataclasses.asdict(g) for g in grades]}
    try:
        written = build_student_notebooks(NOTEBOOKS_DIR, args.student)
    except (ValueError, FileNotFoundError) as exc:
        raise CLIError(" ".join(str(exc).split())) from None
    if not args.json:
        for path in written:
            print(path)
    return {"written": [str(path) for path in written]}


def cmd_report(args) -> dict:
    stale = regenerate(check=args.check, parser=build_parser())
    names = [str(path.relative_to(ROOT)) for path in stale]
    unbacked = {str(page.relative_to(ROOT)): numbers for page, numbers in unbacked_numbers().items()}
    says = "; ".join(f"{page} quotes {', '.join(numbers)}" for page, numbers in unbacked.items())
    if args.check:
        if stale:
            raise CLIError(f"out of date with assets/: {', '.join(names)}; run `python -m dacairl report`")
        if unbacked:
            raise CLIError(f"prose quotes numbers that no generated table shows: {says}; edit the prose")
        if not args.json:
            print("generated files are up to date")
        return {"stale": []}
    figures = [str(path.relative_to(ROOT)) for path in write_figures(ROOT / "docs" / "figures")]
    if not args.json:
        print(f"README.md and docs/ regenerated from assets/; figures: {', '.join(figures) or 'none'}")
    if unbacked:  # the blocks are current; the hand-written text around them is the reader's to fix
        print(f"warning: prose quotes numbers that no generated table shows any more: {says}; edit the prose",
              file=sys.stderr)
    return {"rewritten": names, "unbacked": unbacked, "figures": figures}


def _check_run_folder(args, learner: str, hidden: tuple[int, ...]) -> None:
    """Refuse to overwrite a run without --resume, or to resume a run of another algo/env/learner/network."""
    path = args.out / "config.json"
    if args.out.exists() and not args.out.is_dir():
        raise CLIError(f"--out {args.out} is a file, not a run folder")
    if not path.exists():
        return
    if not args.resume:
        raise CLIError(f"{args.out} already holds a run (config.json); pass --resume to continue it "
                       f"or choose another --out")
    try:
        config = json.loads(path.read_text())
        algorithm = config.get("algorithm") or {}
        old = {"algo": config["algo"], "env": config["run"]["env_id"],
               "learner": algorithm.get("learner", "ppo" if config["algo"] == "transfer" else "sac"),
               "hidden": tuple(config["learner"]["hidden"]), "seed": config["run"]["seed"],
               "alpha": algorithm.get("alpha"), "hardcore": config["run"].get("hardcore", False),
               "reward": (config.get("transfer") or {}).get("reward_path")}
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise CLIError(f"cannot resume: {path} is unreadable or not a run config "
                       f"({type(exc).__name__}: {exc})") from None
    new = {"algo": args.algo, "env": args.env, "learner": learner, "hidden": hidden, "seed": args.seed}
    if args.algo == "mixed":
        new["alpha"] = args.alpha
    if args.algo == "transfer":
        new["hardcore"] = args.hardcore
        new["reward"] = None if args.reward is None else str(args.reward.resolve())
        old["reward"] = None if old["reward"] is None else str(Path(old["reward"]).resolve())
    flags = {"algo": "train ALGO", "env": "--env", "learner": "--learner", "hidden": "--hidden",
             "seed": "--seed", "alpha": "--alpha", "hardcore": "--hardcore", "reward": "--reward"}
    for key, value in new.items():
        if old[key] != value:
            shown = ",".join(map(str, old[key])) if key == "hidden" else old[key]
            raise CLIError(f"cannot resume: {args.out} is a run with {key} {shown}, not "
                           f"{','.join(map(str, value)) if key == 'hidden' else value} "
                           f"(match {flags[key]} or choose another --out)")


def cmd_train(args) -> dict:
    torch.set_num_threads(args.threads)
    algo = args.algo
    info = env_info(args.env)
    if algo in ("sac", "transfer") and (args.expert is not None or args.expert_size is not None):
        trains_on = "the env reward" if algo == "sac" else "--reward (or the env reward)"
        raise CLIError(f"{algo} trains on {trains_on}; --expert/--expert-size are for dac/airl/mixed")
    if algo != "transfer" and (args.reward is not None or args.hardcore):
        flag = "--reward" if args.reward is not None else "--hardcore"
        raise CLIError(f"{flag} is for `train transfer` (a fresh PPO policy on a given reward); {algo} trains "
                       f"on normal terrain{' and learns its own reward' if algo != 'sac' else ''}")
    learner = getattr(args, "learner", None) or {"sac": "sac", "transfer": "ppo"}.get(algo) \
        or ALGORITHMS[algo].default_learner
    if (args.hardcore_eval or args.hardcore) and not info.has_hardcore:
        flag = "--hardcore" if args.hardcore else "--hardcore-eval"
        raise CLIError(f"{flag}: {args.env} has no hardcore terrain (only BipedalWalker-v3 does)")
    if getattr(args, "fixed_horizon", False) and args.env not in FIXED_HORIZON_KWARGS:
        raise CLIError(f"--fixed-horizon: {args.env}'s episodes cannot go on after a failure; only "
                       f"{', '.join(FIXED_HORIZON_KWARGS)} can")
    if learner == "ppo" and args.learning_starts is not None:
        raise CLIError("--learning-starts is for off-policy learners (sac, td3); PPO has no warm-up")
    reward = None
    if algo == "transfer":  # PPO on a given reward: no discriminator, so not in the registry's table
        config, learner_cfg = None, learner_config("ppo", hidden=args.hidden)
        if args.reward is not None:
            try:
                reward = load_transfer_reward(args.reward, args.env)
            except (ValueError, FileNotFoundError) as exc:
                raise CLIError(f"--reward: {' '.join(str(exc).split())}") from None
    elif algo == "sac":
        config, learner_cfg = None, learner_config("sac", hidden=args.hidden, learning_starts=args.learning_starts)
    else:  # bad settings (--alpha) fail here
        config = algorithm_config(algo, learner, hidden=args.hidden, learning_starts=args.learning_starts,
                                  expert_size=args.expert_size, alpha=getattr(args, "alpha", None),
                                  absorbing_action=getattr(args, "absorbing_action", None),
                                  absorbing=getattr(args, "absorbing", None),
                                  fixed_horizon=getattr(args, "fixed_horizon", False) or None)
        learner_cfg = getattr(config, learner)
    _check_run_folder(args, learner, tuple(learner_cfg.hidden))

    expert = None
    if algo not in ("sac", "transfer"):
        try:
            expert = load_dataset(args.expert, env_id=args.env)
        except (ValueError, FileNotFoundError) as exc:
            raise CLIError(" ".join(str(exc).split())) from None
        if args.expert_size is not None and args.expert_size > len(expert):
            raise CLIError(f"--expert-size {args.expert_size} is larger than {args.expert} "
                           f"({len(expert)} transitions)")

    run = RunConfig(env_id=args.env, hardcore=args.hardcore, total_steps=args.steps, seed=args.seed,
                    eval_every=args.eval_every, eval_episodes=args.eval_episodes,
                    eval_hardcore=args.hardcore_eval or args.hardcore, threads=args.threads)
    common = dict(run_dir=args.out, resume=args.resume, progress=not args.no_progress)
    args.out.mkdir(parents=True, exist_ok=True)
    if algo == "sac":
        seed_everything(args.seed)
        env = make_env(args.env)
        low, high = env.action_space.low, env.action_space.high
        env.close()
        agent = SAC(info.obs_dim, info.act_dim, low, high, learner_cfg)
        buffer = ReplayBuffer(info.obs_dim, info.act_dim, learner_cfg.buffer_size)
        result = train_off_policy(agent, run, buffer, algo="sac", **common)
    elif algo == "transfer":
        result = train_on_reward(reward, run, learner_cfg, reward_path=None if args.reward is None else
                                 str(args.reward.resolve()), **common)
    else:
        result = make_trainer(algo, expert, config).train(run, **common)

    out = {"algo": algo, "env_id": args.env, "steps": result.steps, "wall_time_s": result.wall_time_s,
           "best_eval_mean": result.best_eval_mean, "final_eval_mean": (result.final_eval or {}).get("mean"),
           "policy": result.policy_path, "run_dir": str(args.out)}
    hardcore = (result.final_eval or {}).get("hardcore")
    if isinstance(hardcore, dict):
        out["final_hardcore_eval_mean"] = hardcore.get("mean")
    if not args.json:
        best = "none" if result.best_eval_mean is None else f"{result.best_eval_mean:.1f}"
        final = "none" if out["final_eval_mean"] is None else f"{out['final_eval_mean']:.1f}"
        name = algo if algo == "sac" else f"{algo} ({learner})"
        if algo == "mixed":
            name = f"mixed (sac, alpha {config.alpha:g})"
        if algo == "transfer":
            name = f"ppo on {args.reward or 'the env reward'}"
        if out.get("final_hardcore_eval_mean") is not None:
            final += f" (hardcore {out['final_hardcore_eval_mean']:.1f})"
        print(f"trained {name} on {args.env} for {result.steps} steps in {result.wall_time_s / 60:.1f} min; "
              f"final eval {final}, best eval {best}; policy {result.policy_path}")
    return out



def cmd_experiments(args) -> dict:
    out = {"experiments": [e.summary() for e in EXPERIMENTS.values()]}
    if not args.json:
        for e in EXPERIMENTS.values():
            counts = e.run_counts()
            print(f"{e.name} ({e.paper}): {e.description}")
            print("    runs: " + ", ".join(f"{size} {counts[size]}" for size in SIZES))
            if e.paper_reference and "average" in e.paper_reference:
                ref = ", ".join(f"{ALGO_NAMES[k]} {v}" for k, v in e.paper_reference["average"].items())
                print(f"    paper ({e.paper_reference['source']}): {ref}")
    return out


def cmd_sweep(args) -> dict:
    experiment = get_experiment(args.experiment)  # an unknown name fails before anything else
    variants = [tuple(sorted(v)) for v in experiment.variants]
    for wanted in args.variants or ():
        if wanted not in variants:
            listed = ", ".join(repr(variant_text(v)) for v in variants) or "none"
            raise CLIError(f"--variant {variant_text(wanted)!r}: not a variant of {args.experiment} "
                           f"(its variants: {listed})")
    for folder in args.reuse_from:
        if not (folder / "runs").is_dir() and not is_results_folder(folder):
            raise CLIError(f"--reuse-from {folder}: neither a sweep folder (no runs/) nor a results folder "
                           f"(no *.jsonl records beside a policies/ folder, as in assets/results)")
    def select(spec) -> bool:
        return ((args.algo is None or spec.algo in args.algo or getattr(spec, "arm", None) in args.algo)
                and (args.seeds is None or spec.seed in args.seeds)
                and (args.variants is None or experiment.variant_of(spec) in args.variants)
                and (args.alphas is None or (spec.algo == "mixed" and spec.algorithm_config().alpha in args.alphas))
                and (args.augmentations is None
                     or (spec.algo == PIPELINE_ALGO
                         and (spec.expert_size, spec.augmented_size) in args.augmentations)))

    if args.ray_address is not None and args.backend != "ray":
        raise CLIError("--ray-address needs --backend ray")
    try:
        report = run_sweep(args.experiment, args.size, args.out, workers=args.workers,
                           progress=not args.no_progress, only_env=args.env, select=select,
                           file=sys.stderr if args.json else sys.stdout, reuse_from=args.reuse_from,
                           backend=args.backend, ray_address=args.ray_address, figure=save_comparison_figure,
                           before=args.before)
    except SweepError as exc:
        raise CLIError(str(exc)) from None
    if not args.json:
        print(f"done: {len(report.ran)} runs recorded, {len(report.skipped)} skipped (already recorded); "
              f"records {report.records_path}")
    runs = len(report.ran) + len(report.skipped) + len(report.failed)
    return {"experiment": args.experiment, "size": args.size, "runs": runs,
            "done": len(report.ran), "skipped": len(report.skipped), "records": report.records_path}


def cmd_results(args) -> dict:
    kept: list[str] = []
    try:
        written = publish(args.sweep_dir, include_progress=not args.no_progress_records,
                          policies=not args.no_policies, kept=kept)
    except FileNotFoundError as exc:
        raise CLIError(str(exc)) from None
    unfilmed = [] if args.no_policies else unfilmed_policies()
    if args.frames and unfilmed:
        wanted = set(unfilmed)
        make_filmstrips(only=lambda record: record["run_id"] in wanted, progress=not args.json)
        unfilmed = []
    if not args.json:
        for path, n in written.items():
            print(f"{path}: {n} records")
        for line in kept:
            print(line)
        if unfilmed:
            print(f"{len(unfilmed)} shipped policies have no up-to-date filmstrip; make them with "
                  f"`python -m dacairl frames` (or publish with --frames)")
    readers = [p.name for p in readers_of(_published_experiments(written))]
    if readers and not args.json:
        print(f"these notebooks print the records just published, and nbval compares their stored outputs: "
              f"{', '.join(readers)}; execute them again with `python -m dacairl notebooks "
              f"{' '.join(name.split('_')[0] for name in readers)}`, and regenerate the README and docs/results.md "
              f"with `python -m dacairl report`")
    return {"written": written, "kept": kept, "unfilmed": unfilmed, "notebooks": readers}


def _published_experiments(written: dict[str, int]) -> set[str]:
    """The experiments of the results files ``publish`` wrote ('assets/results/sanity-paper.jsonl': 'sanity')."""
    stems = [Path(path).stem for path in written if str(path).endswith(".jsonl")]
    return {name for stem in stems for name in EXPERIMENTS if stem.startswith(f"{name}-")}


def cmd_frames(args) -> dict:
    done = make_filmstrips(force=args.force, progress=not args.no_progress and not args.json)
    if not args.json:
        made = sum(v == "made" for v in done.values())
        print(f"{made} filmstrips made, {len(done) - made} kept (up to date) in assets/results/frames/")
    return {"filmstrips": done}


def cmd_pipeline(args) -> dict[str, Any]:
    """``python -m dacairl pipeline``: run or resume; prints the table (or, with --json, the results)."""
    config = PipelineConfig(
        env_id=args.env, expert_size=args.expert_size, augmented_size=args.augmented_size,
        dac_steps=args.dac_steps, airl_steps=args.airl_steps, seed=args.seed, data_seed=args.data_seed,
        eval_episodes=args.eval_episodes, eval_every=args.eval_every, filter_oversample=args.filter,
        deterministic_rollouts=not args.stochastic_rollouts, dac_learner=args.dac_learner,
        airl_learner=args.airl_learner, dac_hidden=args.dac_hidden, airl_hidden=args.airl_hidden,
        ppo_n_steps=args.ppo_n_steps, learning_starts=args.learning_starts, threads=args.threads,
        absorbing_action=args.absorbing_action, airl_entropy_weight=args.airl_entropy_weight)
    for folder in args.reuse_from:
        if not ((folder / "pipeline.json").is_file() or (folder / "config.json").is_file()
                or is_results_folder(folder)):
            raise PipelineError(f"--reuse-from {folder}: neither a pipeline folder (pipeline.json), a training "
                                f"run folder (config.json) nor a results folder (*.jsonl beside policies/)")
    result = run_pipeline(config, args.out, until=args.until, progress=not args.no_progress,
                          file=sys.stderr if args.json else sys.stdout, reuse_from=args.reuse_from,
                          figure=save_comparison_figure)
    if not args.json:
        if result.results is not None:
            print(f"\n{result.results['table']}\n\nwrote {args.out / 'comparison.txt'}, "
                  f"{args.out / 'comparison.png'} and {args.out / 'results.json'}")
        else:
            print(f"stopped after stage {result.done[-1]!r}; rerun without --until to continue")
    return {"out": result.out_dir, "done": result.done, "ran": result.ran, "copied": result.copied,
            "results": result.results}

def cmd_live(args) -> dict:
    unknown = [name for name in args.lessons if name not in LESSONS]
    if unknown:
        raise CLIError(f"unknown lesson(s) {', '.join(unknown)}; lessons: {', '.join(LESSONS)}")
    if args.publish and args.size != "lab":
        raise CLIError("--publish writes lab-size records only; use --size lab")
    torch.set_num_threads(args.threads)
    out = {}
    for lesson in args.lessons or LESSONS:
        record = run_lesson(lesson, size=args.size, seed=args.seed, out=args.out / lesson,
                            progress=not args.no_progress)
        out[lesson] = {"wall_time_s": record["wall_time_s"],
                       "published": str(publish_live(record)) if args.publish else None}
        if not args.json:
            finals = "; ".join(f"{name} {run['final_eval']['mean']:.0f}" for name, run in record["runs"].items()
                               if run.get("final_eval"))
            print(f"{lesson}: {record['wall_time_s']:.0f} s" + (f"; final return {finals}" if finals else "")
                  + (f"; wrote {out[lesson]['published']}" if args.publish else ""))
    return out


COMMANDS = {"demo": cmd_demo, "expert": cmd_expert, "evaluate": cmd_evaluate, "notebooks": cmd_notebooks,
            "labs": cmd_labs, "report": cmd_report, "train": cmd_train, "experiments": cmd_experiments, "sweep": cmd_sweep,
            "results": cmd_results, "frames": cmd_frames, "pipeline": cmd_pipeline,
            "live": cmd_live}


def _strict_json(x: Any) -> Any:
    """NaN/inf (e.g. no complete episode to average) become null: `--json` output stays strict JSON."""
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _strict_json(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_strict_json(v) for v in x]
    return x


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        out = COMMANDS[args.command](args)
    except (CLIError, ValueError, FileNotFoundError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted (a run folder can be continued with --resume)", file=sys.stderr)
        return 130
    if args.json:
        print(json.dumps(_strict_json(out), default=str, allow_nan=False))
    return 0


if __name__ == "__main__":
    sys.exit(main())
