"""The machine's matrix-product ceiling and the matmul FLOPs of a learner: what the benchmarks' FLOP shares
are made of.

A throughput benchmark reports each speed also as a share of the ceiling::

    share = (matmul FLOPs per env step * env steps/s) / ceiling

with the ceiling the GFLOP/s of a float32 256x256 @ 256x256 ``torch.matmul`` on the same machine, with the
same thread count, measured in the same run (``matmul_ceiling``). FLOPs are torch's own count
(``torch.utils.flop_counter.FlopCounterMode``: matrix products, and convolutions and attention, which these
networks do not have) of a real call: any callable (``matmul_flops``), the mean of consecutive updates of a
learner on a replay of random transitions (``learner_update_flops``), or the mean of consecutive off-policy
rounds of an adversarial trainer, learner update plus discriminator steps (``replay_round_flops``).
``ceiling_shares`` turns the counts and the measured speeds into a record's ``achieved_gflops`` and
``share_of_ceiling``.

The benchmark scripts of this folder run as ``python benchmarks/x.py``, which puts this folder on
``sys.path``, and import it as ``from ceiling import ...``; ``dacairl`` must be importable (the scripts put
the repository root on ``sys.path`` before they count).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any


def matmul_ceiling(threads: int, repeats: int = 400) -> float:
    """GFLOP/s of a float32 256x256 @ 256x256 ``torch.matmul`` on ``threads`` threads (best of 5 timings)."""
    import torch

    torch.set_num_threads(threads)
    x, y = torch.randn(256, 256), torch.randn(256, 256)
    for _ in range(50):
        torch.matmul(x, y)
    best = float("inf")
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(repeats):
            torch.matmul(x, y)
        best = min(best, time.perf_counter() - t0)
    return 2 * 256**3 * repeats / best / 1e9


def matmul_flops(call: Callable[[], Any]) -> int:
    """torch's count (``FlopCounterMode``) of the matmul FLOPs of one ``call()``."""
    from torch.utils.flop_counter import FlopCounterMode

    with FlopCounterMode(display=False) as counter:
        call()
    return int(counter.get_total_flops())


def learner_update_flops(learner, updates: int = 1, rows: int = 1_000) -> float:
    """Mean matmul FLOPs of one ``learner.update`` (SAC or TD3) over ``updates`` consecutive updates, each on
    a minibatch of ``learner.config.batch_size`` rows of a replay of ``rows`` random transitions (the count
    does not depend on the values). ``updates`` > 1 averages a schedule that alternates, e.g. TD3's delayed
    actor."""
    import numpy as np
    import torch

    from dacairl.learners.replay import ReplayBuffer

    rng = np.random.default_rng(0)
    buffer = ReplayBuffer(learner.obs_dim, learner.act_dim, rows)
    buffer.add_batch(rng.standard_normal((rows, learner.obs_dim)),
                     rng.uniform(-1.0, 1.0, (rows, learner.act_dim)), rng.standard_normal(rows),
                     rng.standard_normal((rows, learner.obs_dim)), np.zeros(rows))
    generator = torch.Generator().manual_seed(0)
    batches = [buffer.sample(learner.config.batch_size, generator) for _ in range(updates)]
    return sum(matmul_flops(lambda batch=batch: learner.update(batch)) for batch in batches) / updates


def replay_round_flops(trainer, expert, rounds: int = 1) -> float:
    """Mean matmul FLOPs of one off-policy round of an adversarial ``trainer`` whose learner sees
    absorbing-state observations (DAC, the mix): the learner's update on a replay minibatch, rewards from the
    discriminator, and ``after_step``'s discriminator steps, over ``rounds`` consecutive rounds. The trainer
    is set up on ``expert.env_id`` with its replay holding the expert's wrapped transitions."""
    import numpy as np
    import torch

    from dacairl.data import to_absorbing
    from dacairl.learners.run import RunConfig

    trainer.setup(RunConfig(env_id=expert.env_id, total_steps=1, eval_episodes=0,
                            threads=torch.get_num_threads()))
    wrapped = to_absorbing(expert)
    n = len(wrapped.obs)
    trainer.buffer.add_batch(wrapped.obs, wrapped.actions, np.zeros(n), wrapped.next_obs, np.zeros(n))
    generator = torch.Generator().manual_seed(0)
    batches = [trainer.buffer.sample(trainer.learner.config.batch_size, generator) for _ in range(rounds)]

    def one_round(batch, step: int) -> None:
        trainer.learner.update(batch)
        trainer.after_step(step)

    return sum(matmul_flops(lambda batch=batch, step=step: one_round(batch, step))
               for step, batch in enumerate(batches, start=1)) / rounds


def ceiling_shares(flops_per_env_step: dict[str, float], env_steps_per_s: dict[str, float],
                   ceiling_gflops: float) -> tuple[dict[str, float], dict[str, float]]:
    """``(achieved_gflops, share_of_ceiling)`` of each name in ``env_steps_per_s``: its FLOPs per env step
    times its env steps/s in GFLOP/s (2 decimals), and that over ``ceiling_gflops`` (3 decimals)."""
    gflops = {name: flops_per_env_step[name] * speed / 1e9 for name, speed in env_steps_per_s.items()}
    return ({name: round(v, 2) for name, v in gflops.items()},
            {name: round(v / ceiling_gflops, 3) for name, v in gflops.items()})
