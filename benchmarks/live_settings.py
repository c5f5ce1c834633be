#!/usr/bin/env python
"""One candidate setting of a live lesson on InvertedPendulum-v5: its evaluation curve and wall time.

The rows of docs/findings/live-lessons.md ("Choosing the lab size") were measured with this script, one process
and one torch thread each. It trains DAC, AIRL or DAC-regulated AIRL on ``n`` expert transitions (the shipped
expert, data seed 0), evaluates every ``eval_every`` steps with the motor as trained and at half gain, and prints
one JSON line: the settings, the wall time and ``[step, return, return at half gain, seconds]`` per evaluation.

    python benchmarks/live_settings.py dac '{"batch": 128, "disc_hidden": [64, 64], "steps": 22000, "seed": 1}'
    python benchmarks/live_settings.py airl '{"entropy_weight": 1.0, "steps": 40960, "seed": 0}'
    python benchmarks/live_settings.py mixed '{"alpha": 0.5, "lr": 0.001, "steps": 10000}'

Keys (all optional): n (4000), steps, seed (0), learning_starts (1000), hidden ([64, 64]), batch (DAC 256, mix 64),
disc_hidden (DAC [64, 64], mix [64]), disc_batch (128), disc_every (DAC and mix, 1), tau (DAC and mix, 0.005),
learner (DAC: td3 or sac), lr (mix, 3e-4), alpha (mix, 0.5), entropy_weight (AIRL, 1.0), disc (AIRL's g and h,
[32, 32]), n_steps (AIRL's rollout, 2048), eval_every, data_seed (the expert data's, 0).
"""

from __future__ import annotations

import json
import sys
import tempfile
import time

import torch

from dacairl.algorithms.airl import AIRL, AIRLConfig
from dacairl.algorithms.dac import DAC, DACConfig
from dacairl.algorithms.discriminators import AIRLDiscriminatorConfig, DACDiscriminatorConfig
from dacairl.algorithms.mixed import Mixed, MixedConfig
from dacairl.data import collect_expert_dataset
from dacairl.learners import RunConfig
from dacairl.learners.ppo import PPOConfig
from dacairl.learners.sac import SACConfig
from dacairl.learners.td3 import TD3Config
from dacairl.lab.live import LIVE_ENV, SHIFT


def trainer(algo: str, a: dict, expert):
    """The trainer of ``algo`` with the settings ``a``."""
    hidden, starts = tuple(a.get("hidden", (64, 64))), a.get("learning_starts", 1_000)
    if algo == "dac":
        learner = dict(hidden=hidden, learning_starts=starts, batch_size=a.get("batch", 256), tau=a.get("tau", 0.005))
        return DAC(expert, DACConfig(learner=a.get("learner", "td3"), td3=TD3Config(**learner),
                                     sac=SACConfig(**learner), disc_batch_size=a.get("disc_batch", 128),
                                     disc_every=a.get("disc_every", 1),
                                     disc=DACDiscriminatorConfig(hidden=tuple(a.get("disc_hidden", (64, 64))))))
    if algo == "airl":
        disc = tuple(a.get("disc", (32, 32)))
        return AIRL(expert, AIRLConfig(entropy_weight=a.get("entropy_weight", 1.0),
                                       ppo=PPOConfig(n_steps=a.get("n_steps", 2_048)),
                                       disc=AIRLDiscriminatorConfig(reward_hidden=disc, potential_hidden=disc)))
    if algo == "mixed":
        lr = a.get("lr", 3e-4)
        sac = SACConfig(hidden=hidden, batch_size=a.get("batch", 64), learning_starts=starts, actor_lr=lr,
                        critic_lr=lr, tau=a.get("tau", 0.005))
        return Mixed(expert, MixedConfig(alpha=a.get("alpha", 0.5), sac=sac, disc_batch_size=a.get("disc_batch", 128),
                                         disc_every=a.get("disc_every", 1),
                                         dac_disc=DACDiscriminatorConfig(hidden=tuple(a.get("disc_hidden", (64,))))))
    raise SystemExit(f"unknown algorithm {algo!r}: dac, airl or mixed")


def main() -> None:
    if len(sys.argv) != 3:
        raise SystemExit(__doc__)
    algo, a = sys.argv[1], json.loads(sys.argv[2])
    torch.set_num_threads(1)
    expert = collect_expert_dataset(LIVE_ENV, a.get("n", 4_000), seed=a.get("data_seed", 0), progress=False)
    run = RunConfig(env_id=LIVE_ENV, total_steps=a.get("steps", 10_000), seed=a.get("seed", 0),
                    eval_every=a.get("eval_every", 4_096 if algo == "airl" else 1_000), eval_episodes=3,
                    eval_shift=SHIFT)
    started = time.perf_counter()
    result = trainer(algo, a, expert).train(run, run_dir=tempfile.mkdtemp(), progress=False)
    curve = [[h["step"], round(h["eval/return_mean"], 1), round(h["eval/shifted_return_mean"], 1),
              round(h.get("time/wall_s", 0.0), 1)] for h in result.history if "eval/return_mean" in h]
    print(json.dumps({"algo": algo, "settings": a, "wall_time_s": round(time.perf_counter() - started, 1),
                      "curve": curve}))


if __name__ == "__main__":
    main()
