#!/usr/bin/env python
"""Why the labs' imitators keep the pendulum up on a weaker motor when the expert they imitate does not.

The live lesson ``dac-vs-airl`` (notebooks 02 and 03) trains DAC (TD3) and AIRL (PPO) on four episodes of the
shipped InvertedPendulum-v5 expert; with the motor's gear at half (``PhysicsShift(actuator_gain=0.5)``) the
expert drops the pole within about 200 steps while both imitators balance to the time limit. This script
measures each policy as a feedback controller. Along deterministic episodes it fits the linear law
``a = K s + c`` to the policy's actions by least squares (``feedback_fit``; s = cart position, pole angle,
cart velocity, pole angular velocity) and prints K, the fit's R^2, the share of steps whose action changes
sign (``sign_flip_share``: how much the controller over-corrects) and the spread of the pole's angle, as
trained and on the weaker motor. A larger K is a stiffer controller; halving the motor halves the push that
each unit of K buys (whether the imitators hold because their K is larger is what the numbers are read for).

    python benchmarks/pendulum_stiffness.py --seed 0    # trains the lesson's DAC and AIRL (2.5-8 min)
    python benchmarks/pendulum_stiffness.py --policy DAC=runs/live/dac-vs-airl/dac/policy.pt

Without ``--policy`` it trains both imitators as ``dacairl.lab.live.dac_vs_airl`` does (the lab size, the
seed's expert data) into ``--out``. The numbers in docs/findings/live-lessons.md come from ``--seed 0`` and
``--seed 1``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

from dacairl.envs import PhysicsShift, make_env
from dacairl.evaluate import EVAL_SEED_BASE
from dacairl.expert import load_expert
from dacairl.io import provenance
from dacairl.policy import load_policy

ENV_ID = "InvertedPendulum-v5"
STATE_NAMES = ("cart x", "pole angle", "cart v", "pole omega")


def feedback_fit(obs: np.ndarray, actions: np.ndarray) -> tuple[np.ndarray, float, float]:
    """Least-squares ``actions ~ obs @ K + c``: returns (K, c, R^2) for a one-dimensional action."""
    design = np.c_[obs, np.ones(len(obs))]
    coef, *_ = np.linalg.lstsq(design, actions, rcond=None)
    residual = actions - design @ coef
    r2 = 1.0 - residual.var() / actions.var() if actions.var() > 0 else 1.0
    return coef[:-1], float(coef[-1]), float(r2)


def sign_flip_share(actions: np.ndarray) -> float:
    """Share of consecutive steps whose action changes sign (0: never; 1: every step)."""
    signs = np.sign(actions)
    return float(np.mean(signs[1:] != signs[:-1])) if len(actions) > 1 else 0.0


def episodes(policy, gain: float, n: int,
             seed: int = EVAL_SEED_BASE) -> tuple[np.ndarray, np.ndarray, list[int]]:
    """States and deterministic actions along ``n`` episodes on the motor at ``gain`` (1: as trained), and
    each episode's length (1000 at the time limit)."""
    obs_rows, act_rows, lengths = [], [], []
    shift = None if gain == 1.0 else PhysicsShift(actuator_gain=gain)
    for episode in range(n):
        env = make_env(ENV_ID, seed=seed + episode, shift=shift)
        obs, _ = env.reset(seed=seed + episode)
        length = 0
        while True:
            action = np.asarray(policy(obs, deterministic=True), dtype=np.float64).reshape(-1)
            obs_rows.append(np.asarray(obs, dtype=np.float64))
            act_rows.append(action[0])
            obs, _, terminated, truncated, _ = env.step(action)
            length += 1
            if terminated or truncated:
                break
        env.close()
        lengths.append(length)
    return np.array(obs_rows), np.array(act_rows), lengths


def measure(policy, gain: float, n: int) -> dict:
    """A controller's numbers on the motor at ``gain``: mean episode length, K, c, R^2, sign flips, angle."""
    obs, actions, lengths = episodes(policy, gain, n)
    gains, offset, r2 = feedback_fit(obs, actions)
    return {"gain": gain, "mean_length": float(np.mean(lengths)), "K": [float(k) for k in gains],
            "offset": offset, "r2": r2, "sign_flips": sign_flip_share(actions),
            "angle_std": float(obs[:, 1].std()), "mean_abs_action": float(np.abs(actions).mean())}


def train_imitators(seed: int, out: Path) -> dict[str, str]:
    """DAC (TD3) and AIRL (PPO) of the live lesson ``dac-vs-airl`` at the lab size; their policy files."""
    from dacairl.algorithms.airl import AIRL
    from dacairl.algorithms.dac import DAC
    from dacairl.data import collect_expert_dataset
    from dacairl.lab import live

    size, b = "lab", live.budget("lab")
    expert = collect_expert_dataset(live.LIVE_ENV, b.expert_size, seed=seed, progress=False)
    dac = DAC(expert, live.dac_config(size)).train(live.run_config(size, seed, b.dac_steps),
                                                   run_dir=out / "dac")
    airl = AIRL(expert, live.airl_config(size)).train(live.run_config(size, seed, b.airl_steps),
                                                      run_dir=out / "airl")
    return {"DAC (TD3)": str(dac.policy_path), "AIRL (PPO)": str(airl.policy_path)}


def table(results: dict[str, list[dict]]) -> str:
    """The markdown table of ``results`` (policy name -> one ``measure`` per gain)."""
    head = ("| policy | motor gain | steps balanced | " + " | ".join(f"K {name}" for name in STATE_NAMES)
            + " | R^2 | sign flips | angle std | mean abs action |")
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for name, rows in results.items():
        for r in rows:
            lines.append(f"| {name} | {r['gain']:g} | {r['mean_length']:.0f} | "
                         + " | ".join(f"{k:.1f}" for k in r["K"])
                         + f" | {r['r2']:.2f} | {r['sign_flips']:.2f} | {r['angle_std']:.4f}"
                         + f" | {r['mean_abs_action']:.2f} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seed", type=int, default=0, help="the live lesson's seed (its expert data's too)")
    parser.add_argument("--policy", action="append", default=[], metavar="NAME=PATH",
                        help="measure this policy file instead of training the imitators (repeatable)")
    parser.add_argument("--gains", type=float, nargs="+", default=[1.0, 0.5], help="motor gains to test")
    parser.add_argument("--episodes", type=int, default=3, help="deterministic episodes per policy and gain")
    parser.add_argument("--out", type=Path, default=Path("runs/stiffness"),
                        help="run folder of the trained imitators")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    named = dict(item.split("=", 1) for item in args.policy)
    if not named:
        named = train_imitators(args.seed, args.out / f"seed{args.seed}")
    policies = {"expert": load_expert(ENV_ID), **{name: load_policy(path) for name, path in named.items()}}
    results = {name: [measure(policy, gain, args.episodes) for gain in args.gains]
               for name, policy in policies.items()}
    machine = provenance()["machine"]
    trained = f"the lesson's imitators of seed {args.seed}" if not args.policy else "the policy files given"
    print(f"{ENV_ID}, the expert and {trained}, {args.episodes} deterministic episodes per row, "
          f"on {machine.get('cpu')}:\n")
    print(table(results))


if __name__ == "__main__":
    main()
