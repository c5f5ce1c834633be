#!/usr/bin/env python
"""DAC-regulated AIRL (the mix, alpha 0.5) vs DAC on SAC: env-steps/s side by side, and as a share of the
machine's matrix-product ceiling.

Both run with the same settings: BipedalWalker-v3, the same 30k expert transitions
(``dacairl.data.collect_expert_dataset``, seed 0), their default configs (SAC 256x256, batch 256,
``disc_batch_size`` 256) with ``learning_starts`` 1000, 3000 env steps, no evaluation, no checkpoints. Each
measurement is a fresh process; they alternate (DAC, mix, DAC, mix, ...) so a change in machine load hits
both. The timed window is the env steps after the warm-up (the steps that do one update each).

The FLOP share of a run is ``(matmul FLOPs of one update / seconds per timed env step) / ceiling``, the
ceiling the GFLOP/s of a float32 256x256 @ 256x256 ``torch.matmul`` measured in the same run with the same
thread count. FLOPs of one update are counted analytically from layer sizes and batch sizes: a network's
forward pass on N rows is ``F(N) = 2 N sum_l in_l out_l``, a pass trained by backpropagation (weight and
activation gradients) is 3 F, a pass backpropagated to its inputs only (the critics in the actor loss) is
2 F, and a gradient penalty through ``mlp_input_gradient`` is 4 F with ReLU (forward, the chain rule, its
backward) and 6 F with tanh (whose derivative also backpropagates through the forward pass):

    SAC learner   actor 1 F(B) (next action) + 3 F(B) (actor loss); per twin critic, per member:
                  1 F(B) target + 3 F(B) TD loss + 2 F(B) actor loss
    DAC's D       1 F(B) reward + 3 F(2 B_d) BCE + 6 F(B_d) penalty (tanh)
    AIRL's D      reward f: g 1 F(B) + h 1 F(2 B); step: log pi 1 F_actor(2 B_d) (expert and policy rows),
                  g 3 F(2 B_d) + h 3 F(4 B_d) (s and s' of both), penalty 4 F_g(B_d) + 4 F_h(2 B_d) (ReLU)

with B the learner's batch and B_d the discriminator's. The record also holds torch's own count of the same
update (``torch.utils.flop_counter``) as a check of the formula. The ceiling and the counter are
``benchmarks/ceiling.py``'s, shared with ``sac_throughput.py`` and ``dac_airl_throughput.py``.

    python benchmarks/mixed_throughput.py --threads 1 --reps 2     # writes assets/results/mixed_speed.json
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

# benchmarks/ceiling.py: a script's own folder is on sys.path
from ceiling import ceiling_shares, matmul_ceiling, replay_round_flops

ROOT = Path(__file__).resolve().parent.parent
ENV = "BipedalWalker-v3"
EXPERT_SIZE, TOTAL_STEPS, WARMUP = 30_000, 3_000, 1_000

_RUN = """
import json, time, torch
from dacairl.data import load_dataset
from dacairl.learners.run import RunConfig
from dacairl.learners.sac import SACConfig
expert = load_dataset({expert!r})
sac = SACConfig(learning_starts={warmup})
if {algo!r} == "dac":
    from dacairl.algorithms.dac import DAC as Trainer, DACConfig
    config = DACConfig(learner="sac", sac=sac)
else:
    from dacairl.algorithms.mixed import Mixed as Trainer, MixedConfig
    config = MixedConfig(alpha=0.5, sac=sac)
marks = {{}}
def mark(step, row):
    marks[step] = time.perf_counter()
run = RunConfig(env_id={env!r}, total_steps={steps}, seed={seed}, eval_episodes=0, log_every=100,
                checkpoint_every=0, threads={threads})
result = Trainer(expert, config).train(run, progress=False, callback=mark)
end = max(marks)
wall = marks[end] - marks[{warmup}]
print(json.dumps({{"env_steps_per_s": (end - {warmup}) / wall, "timed_env_steps": end - {warmup},
                  "timed_wall_s": wall, "run_wall_s": result.wall_time_s}}))
"""


def forward_flops(dims: list[int], rows: int) -> int:
    """Matmul FLOPs of one forward pass of an MLP with layer sizes ``dims`` on ``rows`` rows."""
    return 2 * rows * sum(a * b for a, b in zip(dims[:-1], dims[1:]))


def update_flops(algo: str, obs_dim: int, act_dim: int) -> dict[str, int]:
    """Analytic matmul FLOPs of one update (learner + discriminator steps) of 'dac' or 'mix', by part
    (the formula of the module docstring), for the default configs of ``_RUN``."""
    from dacairl.algorithms.dac import DACConfig
    from dacairl.algorithms.mixed import MixedConfig

    config = DACConfig(learner="sac") if algo == "dac" else MixedConfig(alpha=0.5)
    sac, n_d = config.sac, config.disc_batch_size
    b, o, a = sac.batch_size, obs_dim + 1, act_dim  # + 1: the absorbing indicator
    actor = [o, *sac.hidden, 2 * a]
    member = [o + a, *sac.hidden, 1]
    dac = config.disc if algo == "dac" else config.dac_disc
    d_net = [o + a, *dac.hidden, 1]
    penalty = 6 if dac.activation == "tanh" else 4
    parts = {
        "actor": forward_flops(actor, b) * (1 + 3),
        "twin_critic_dac": 2 * forward_flops(member, b) * (1 + 3 + 2),
        "disc_dac": (forward_flops(d_net, b) + 3 * forward_flops(d_net, 2 * n_d)
                     + penalty * forward_flops(d_net, n_d)),
    }
    if algo == "mix":
        airl = config.airl_disc
        g_net = [o + (0 if airl.state_only else a), *airl.reward_hidden, 1]
        h_net = [o, *airl.potential_hidden, 1]
        penalty = 6 if airl.activation == "tanh" else 4
        parts["twin_critic_airl"] = parts["twin_critic_dac"]
        parts["disc_airl_reward"] = forward_flops(g_net, b) + forward_flops(h_net, 2 * b)
        parts["disc_airl_step"] = (forward_flops(actor, 2 * n_d) + 3 * forward_flops(g_net, 2 * n_d)
                                   + 3 * forward_flops(h_net, 4 * n_d)
                                   + (penalty * (forward_flops(g_net, n_d) + forward_flops(h_net, 2 * n_d))
                                      if airl.grad_penalty else 0))
    return parts


def counted_flops(algo: str, expert) -> int:
    """torch's count (``FlopCounterMode``) of the matmul FLOPs of one update, on a replay of expert rows."""
    from dacairl.algorithms.dac import DAC, DACConfig
    from dacairl.algorithms.mixed import Mixed, MixedConfig

    if algo == "dac":
        trainer = DAC(expert, DACConfig(learner="sac"))
    else:
        trainer = Mixed(expert, MixedConfig(alpha=0.5))
    return round(replay_round_flops(trainer, expert))


def measure(algo: str, expert_path: Path, threads: int, seed: int) -> dict:
    code = _RUN.format(expert=str(expert_path), algo=algo, env=ENV, steps=TOTAL_STEPS, warmup=WARMUP,
                       seed=seed, threads=threads)
    env = dict(os.environ, OMP_NUM_THREADS=str(threads))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, env=env)
    if out.returncode != 0:
        raise SystemExit(f"the {algo} run failed:\n{out.stderr[-3000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--reps", type=int, default=2, help="measurements of each (default 2)")
    parser.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=ROOT / "assets" / "results" / "mixed_speed.json")
    args = parser.parse_args()

    sys.path.insert(0, str(ROOT))
    import torch

    from dacairl.data import collect_expert_dataset
    from dacairl.envs import env_info
    from dacairl.io import atomic_write_json, provenance

    torch.set_num_threads(args.threads)
    info = env_info(ENV)
    expert = collect_expert_dataset(ENV, EXPERT_SIZE, seed=0, progress=False)
    analytic = {algo: update_flops(algo, info.obs_dim, info.act_dim) for algo in ("dac", "mix")}
    counted = {algo: counted_flops(algo, expert) for algo in ("dac", "mix")}
    runs: dict[str, list[dict]] = {"dac": [], "mix": []}
    ceilings, load = [], []
    with tempfile.TemporaryDirectory() as tmp:
        expert_path = expert.save(Path(tmp) / "expert.npz")
        for rep in range(args.reps):
            ceilings.append(round(matmul_ceiling(args.threads), 2))
            for algo in ("dac", "mix"):
                t0 = time.time()
                r = measure(algo, expert_path, args.threads, args.seed)
                runs[algo].append({k: round(v, 3) for k, v in r.items()})
                load.append(round(os.getloadavg()[0], 2))
                print(f"rep {rep}: {algo} {r['env_steps_per_s']:7.1f} env-steps/s "
                      f"({time.time() - t0:.0f} s), "
                      f"ceiling {ceilings[-1]:.1f} GFLOP/s, load {load[-1]}", file=sys.stderr, flush=True)
    ceiling = statistics.median(ceilings)
    speeds = {algo: statistics.median(r["env_steps_per_s"] for r in rs) for algo, rs in runs.items()}
    flops = {algo: sum(parts.values()) for algo, parts in analytic.items()}
    achieved, share = ceiling_shares(flops, speeds, ceiling)
    record = {
        "bench": "mixed_speed",
        "env": ENV,
        "settings": {"threads": args.threads, "reps": args.reps, "seed": args.seed,
                     "expert_size": EXPERT_SIZE, "total_steps": TOTAL_STEPS, "learning_starts": WARMUP,
                     "dac": "DACConfig(learner='sac'): SAC 256x256, batch 256, D 100x100 tanh, "
                            "disc batch 256",
                     "mix": "MixedConfig(alpha=0.5): SAC 256x256 with two twin critics, batch 256, "
                            "DAC's D 100x100 tanh, AIRL's g and h 32x32 ReLU with gradient penalty, "
                            "disc batch 256"},
        "target": {"mix_vs_dac_env_steps_per_s": 0.5},
        "runs": runs,
        "median_env_steps_per_s": {k: round(v, 2) for k, v in speeds.items()},
        "mix_vs_dac": round(speeds["mix"] / speeds["dac"], 3),
        "update_flops_analytic": analytic,
        "update_flops_total": flops,
        "update_flops_counted_by_torch": counted,
        "matmul_ceiling_gflops_256": {"runs": ceilings, "median": round(ceiling, 2)},
        "achieved_gflops": achieved,
        "share_of_ceiling": share,
        "loadavg_1min_after_each": load,
        "provenance": provenance(command=" ".join(sys.argv)),
    }
    atomic_write_json(args.out, record)
    print(json.dumps(record))


if __name__ == "__main__":
    main()
