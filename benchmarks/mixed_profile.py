#!/usr/bin/env python
"""Where one update of DAC-regulated AIRL spends its time, next to DAC on SAC with the same settings.

One update is what the off-policy loop does per env step after warm-up: the learner's ``update`` on a
replay minibatch (rewards from the current discriminators) and the trainer's ``after_step`` (the
discriminator steps). Both trainers are set up on BipedalWalker-v3 with their defaults (SAC 256x256,
batch 256, ``disc_batch_size`` 256), their replay filled with wrapped expert transitions; the script
prints the mean milliseconds per update of each and a ``torch.profiler`` table of the mix's top operators.

    python benchmarks/mixed_profile.py --threads 1 --updates 200
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from dacairl.algorithms.dac import DAC, DACConfig
from dacairl.algorithms.mixed import Mixed, MixedConfig
from dacairl.data import collect_expert_dataset, to_absorbing
from dacairl.learners.run import RunConfig

ENV = "BipedalWalker-v3"


def ready(trainer, expert, threads: int):
    """``trainer`` set up on ENV with its replay holding the wrapped expert transitions."""
    trainer.setup(RunConfig(env_id=ENV, total_steps=1, eval_episodes=0, threads=threads))
    wrapped = to_absorbing(expert)
    trainer.buffer.add_batch(wrapped.obs, wrapped.actions, np.zeros(len(wrapped.obs)), wrapped.next_obs,
                             np.zeros(len(wrapped.obs)))
    return trainer


def one_update(trainer, generator: torch.Generator, step: int) -> None:
    info = trainer.learner.update(trainer.buffer.sample(trainer.learner.config.batch_size, generator))
    info.update(trainer.after_step(step))


def ms_per_update(trainer, updates: int) -> float:
    generator = torch.Generator().manual_seed(0)
    for step in range(20):  # warm-up: allocator, Adam state
        one_update(trainer, generator, step)
    t0 = time.perf_counter()
    for step in range(updates):
        one_update(trainer, generator, step)
    return 1e3 * (time.perf_counter() - t0) / updates


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--updates", type=int, default=200, help="timed updates of each (default 200)")
    parser.add_argument("--rows", type=int, default=40, help="operators in the profile table (default 40)")
    args = parser.parse_args()
    expert = collect_expert_dataset(ENV, 5_000, seed=0, progress=False)
    dac = ready(DAC(expert, DACConfig(learner="sac")), expert, args.threads)
    mix = ready(Mixed(expert, MixedConfig(alpha=0.5)), expert, args.threads)
    for rep in range(2):  # alternating, so a change in machine load hits both
        t_dac, t_mix = ms_per_update(dac, args.updates), ms_per_update(mix, args.updates)
        print(f"rep {rep}: DAC-SAC {t_dac:.2f} ms/update, mix {t_mix:.2f} ms/update, "
              f"ratio {t_dac / t_mix:.3f}")
    generator = torch.Generator().manual_seed(1)
    with torch.profiler.profile(activities=[torch.profiler.ProfilerActivity.CPU]) as prof:
        for step in range(50):
            one_update(mix, generator, step)
    print(prof.key_averages().table(sort_by="self_cpu_time_total", row_limit=args.rows))


if __name__ == "__main__":
    main()
