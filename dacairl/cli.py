"""``python -m dacairl``: the command line of the project.

Every command takes ``--seed`` and ``--json`` (print one final JSON line of results, for scripts).
Errors from bad input (unknown env, missing or corrupt file, bad sizes) print one clear line and
exit with status 2, never a traceback.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any, Callable

from .envs import SUPPORTED_ENVS

EPILOG = """examples:
  python -m dacairl demo
  python -m dacairl expert train --env InvertedPendulum-v5 --out runs/expert-ip
  python -m dacairl expert card --env InvertedPendulum-v5 --run runs/expert-ip
  python -m dacairl expert collect --env BipedalWalker-v3 --size 30000 --seed 0 --out data/bw-30k.npz
  python -m dacairl evaluate assets/experts/BipedalWalker-v3.pt --env BipedalWalker-v3 --hardcore --episodes 20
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


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m dacairl",
        description="DAC-Augmented AIRL: train SAC experts, collect expert data, train DAC / AIRL / "
                    "DAC-AIRL, evaluate on normal and hardcore BipedalWalker.",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    p = sub.add_parser("demo", help="evaluate the shipped BipedalWalker expert on normal and hardcore terrain",
                       description="Evaluate the shipped BipedalWalker-v3 expert on normal and hardcore "
                                   "terrain, print a table, and write a GIF and a PNG filmstrip of it walking.")
    p.add_argument("--episodes", type=_positive(), default=5, help="episodes per terrain (default 5)")
    p.add_argument("--out", type=Path, default=Path("demo-output"), help="folder for the GIF/PNG (default demo-output)")
    p.add_argument("--no-video", action="store_true", help="skip the GIF/PNG")
    _common(p)

    p = sub.add_parser("expert", help="train, card and collect data from SAC experts")
    esub = p.add_subparsers(dest="expert_command", metavar="ACTION", required=True)
    q = esub.add_parser("train", help="train a SAC expert with the project's preset for the env",
                        description="Train a SAC expert (settings: dacairl.expert.EXPERT_PRESETS) into a run "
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

    p = sub.add_parser("notebooks", help="execute the lab notebooks in quick mode and store their outputs",
                       description="Run notebooks/*.ipynb top to bottom with DACAIRL_QUICK=1 and write them "
                                   "back with outputs (what nbval checks in CI).")
    p.add_argument("names", nargs="*", help="only notebooks whose file name contains one of these")
    p.add_argument("--timeout", type=_positive(), default=900, help="seconds per cell (default 900)")
    _common(p)

    p = sub.add_parser("report", help="regenerate the README's tables from assets/",
                       description="Rewrite the README sections between <!-- NAME:start/end --> markers from "
                                   "the expert cards and benchmark records in assets/.")
    p.add_argument("--check", action="store_true", help="exit 1 if the README is out of date")
    _common(p)
    return parser


# ------------------------------------------------------------------------------------------------


def cmd_demo(args) -> dict:
    from .demo import run_demo

    return run_demo(episodes=args.episodes, out=args.out, video=not args.no_video, seed=args.seed,
                    progress=not args.no_progress)


def cmd_expert(args) -> dict:
    from . import expert

    if args.expert_command == "train":
        overrides = {"compile": False} if args.no_compile else None
        result = expert.train_expert(args.env, args.out, steps=args.steps, seed=args.seed, threads=args.threads,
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
        card = expert.make_card(args.env, args.run, episodes=args.episodes, which=args.which,
                                install=not args.no_install)
        if not args.json:
            ev = card["evaluation"]
            print(f"{args.env}: {ev['return_mean']:.1f} +- {ev['return_std']:.1f} (min {ev['return_min']:.1f}) "
                  f"over {ev['episodes']} episodes; target {card['target_return']}: "
                  f"{'met' if card['meets_target'] else 'NOT met'}")
        return card
    if args.expert_command == "collect":
        from .data import collect_expert_dataset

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
    from .envs import HARDCORE_SEEDS
    from .evaluate import evaluate
    from .policy import load_policy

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
    from .notebooks import execute_all

    done = execute_all(args.names, timeout=args.timeout)
    return {"executed": [str(p) for p in done]}


def cmd_report(args) -> dict:
    from .report import update_readme

    current = update_readme(check=args.check)
    if args.check and not current:
        raise CLIError("README.md is out of date with assets/: run `python -m dacairl report`")
    if not args.json:
        print("README.md is up to date" if args.check else "README.md regenerated from assets/")
    return {"up_to_date": current}


COMMANDS = {"demo": cmd_demo, "expert": cmd_expert, "evaluate": cmd_evaluate, "notebooks": cmd_notebooks,
            "report": cmd_report}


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
