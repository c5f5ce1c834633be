#!/usr/bin/env python
"""SAC throughput, side by side: this project's SAC versus stable-baselines3's SAC, in one run.

Same settings for both (the peers harness's): BipedalWalker-v3, 256x256 networks, batch 256, one
gradient step per env step, learning starts at 1000 steps, 2 torch threads. Each measurement times
``--steps`` env steps after a warm-up of ``learning_starts + 200`` steps (so lazy initialisation and
``torch.compile`` are outside the window). The runs alternate (ours, SB3, ours, SB3, ...) so a change
in machine load hits both; the medians and their ratio go to stdout as one final JSON line and to
``assets/results/sac_throughput.json``, with a profile of one of our updates (the share of matrix
products and of Adam), which says how much of a step is left to optimise.

Each speed is also a share of the machine's matrix-product ceiling: ``(matmul FLOPs per env step *
env-steps/s) / ceiling``, the ceiling the GFLOP/s of a float32 256x256 @ 256x256 ``torch.matmul`` at the
benchmark's thread count, measured once per repetition in this run (the median of those;
``benchmarks/ceiling.py``). The FLOPs per env step are torch's count (``FlopCounterMode``) of one update
of our SAC at these settings, on a replay of random transitions (an env step after warm-up is one update;
the acting pass on one row, under 0.1% of it, is left out). SB3's SAC trains the same networks at the same
settings and is credited with the same count; work it does beyond ours is not credited.

The record holds, beside the settings and provenance: ``env_steps_per_s`` (every run, by name:
``dacairl_sac_compiled``, ``dacairl_sac_eager``, ``sb3_sac``), ``median_env_steps_per_s``, the ratios
``ratio_compiled_vs_sb3`` and ``ratio_eager_vs_sb3``, ``flops_per_env_step`` (by name) with ``flops_note``
(how they were counted), ``matmul_ceiling_gflops_256`` (``runs``, ``median``), ``achieved_gflops`` and
``share_of_ceiling`` (by name, at the median speed), ``loadavg_1min_after_each``, ``update_profile`` and
``env_step_ms_at_2x_sb3``.

SB3 runs in its own virtual environment, built by ``../shared/peers/setup.sh DIR`` (only
``DIR/venv-sb3`` is needed); pass ``--peers DIR``. stable-baselines3 is a benchmark-only dependency.

    python benchmarks/sac_throughput.py --peers /tmp/peers --reps 3
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

# benchmarks/ceiling.py: a script's own folder is on sys.path
from ceiling import ceiling_shares, learner_update_flops, matmul_ceiling

ROOT = Path(__file__).resolve().parent.parent
PEER_BENCH = ROOT.parent / "shared" / "peers" / "peer_bench.py"


def measure_ours(steps: int, threads: int, compile: bool, seed: int) -> dict:
    """Env-steps/s of this project's SAC training loop over ``steps`` timed steps."""
    code = f"""
import json, time, torch
from dacairl.envs import env_info, make_env
from dacairl.learners.offpolicy import train_off_policy
from dacairl.learners.run import RunConfig, seed_everything
from dacairl.learners.replay import ReplayBuffer
from dacairl.learners.sac import SAC, SACConfig
seed_everything({seed})
info = env_info("BipedalWalker-v3"); env = make_env("BipedalWalker-v3")
cfg = SACConfig(hidden=(256, 256), batch_size=256, buffer_size=1_000_000, learning_starts=1000, compile={compile})
agent = SAC(info.obs_dim, info.act_dim, env.action_space.low, env.action_space.high, cfg)
warmup = cfg.learning_starts + 200
marks = {{}}
def cb(step, row):
    marks[step] = time.perf_counter()
run = RunConfig(env_id="BipedalWalker-v3", total_steps=warmup + {steps}, seed={seed}, eval_episodes=0,
                log_every=200, checkpoint_every=0, threads={threads})
train_off_policy(agent, run, ReplayBuffer(info.obs_dim, info.act_dim, cfg.buffer_size), progress=False, callback=cb)
wall = marks[warmup + {steps}] - marks[warmup]
print(json.dumps({{"env_steps_per_s": {steps} / wall, "timed_env_steps": {steps}, "timed_wall_s": wall}}))
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    return json.loads(out.stdout.strip().splitlines()[-1])


_PROFILE = """
import json, time, torch
from torch.profiler import profile
from dacairl.envs import env_info, make_env
from dacairl.learners.run import seed_everything
from dacairl.learners.replay import ReplayBuffer
from dacairl.learners.sac import SAC, SACConfig
torch.set_num_threads({threads})
seed_everything({seed})
info = env_info("BipedalWalker-v3"); env = make_env("BipedalWalker-v3")
agent = SAC(info.obs_dim, info.act_dim, env.action_space.low, env.action_space.high, SACConfig())
buffer = ReplayBuffer(info.obs_dim, info.act_dim, 10_000)
obs, _ = env.reset(seed={seed})
for _ in range(5_000):
    action = env.action_space.sample()
    next_obs, reward, terminated, truncated, _ = env.step(action)
    buffer.add(obs, action, float(reward), next_obs, bool(terminated))
    obs = next_obs if not (terminated or truncated) else env.reset()[0]
g = torch.Generator().manual_seed({seed})
for _ in range(100):
    agent.update(buffer.sample(256, g))
t0 = time.perf_counter()
for _ in range({updates}):
    agent.update(buffer.sample(256, g))
update_ms = (time.perf_counter() - t0) / {updates} * 1e3
with profile() as prof:
    for _ in range({updates}):
        agent.update(buffer.sample(256, g))
self_us = {{}}
for e in prof.key_averages():
    self_us[e.key] = self_us.get(e.key, 0.0) + e.self_cpu_time_total
total = sum(self_us.values())
matmul = sum(v for k, v in self_us.items() if k in ("aten::mm", "aten::bmm", "aten::addmm", "aten::baddbmm"))
optim = sum(v for k, v in self_us.items() if "Adam" in k or k == "aten::_fused_adam_")
print(json.dumps({{"updates": {updates}, "update_ms": update_ms, "matmul_fraction": matmul / total,
                  "optimizer_fraction": optim / total}}))
"""


def profile_ours(threads: int, seed: int, updates: int = 200) -> dict:
    """Time one SAC update (no env step) and split it with torch.profiler: matrix products, Adam, the rest.

    The fractions are of the profiled self CPU time; ``update_ms`` comes from an unprofiled timing.
    """
    code = _PROFILE.format(threads=threads, seed=seed, updates=updates)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    return json.loads(out.stdout.strip().splitlines()[-1])


def sac_update_flops() -> int:
    """torch's count of the matmul FLOPs of one update of our SAC at the benchmark's settings (eager)."""
    from dacairl.envs import env_info, make_env
    from dacairl.learners.sac import SAC, SACConfig

    info = env_info("BipedalWalker-v3")
    env = make_env("BipedalWalker-v3")
    low, high = env.action_space.low, env.action_space.high
    env.close()
    agent = SAC(info.obs_dim, info.act_dim, low, high, SACConfig(hidden=(256, 256), batch_size=256))
    return round(learner_update_flops(agent))


def measure_sb3(peers: Path, steps: int, threads: int, seed: int) -> dict:
    python = peers / "venv-sb3" / "bin" / "python"
    if not python.exists():
        raise SystemExit(f"no {python}: build it with `bash ../shared/peers/setup.sh {peers}`")
    out = subprocess.run([str(python), str(PEER_BENCH), "sb3-sac", "--steps", str(steps), "--threads", str(threads),
                          "--seed", str(seed)], capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--peers", type=Path, default=Path("/tmp/peers"), help="folder holding venv-sb3")
    parser.add_argument("--steps", type=int, default=3000, help="timed env steps per measurement (default 3000)")
    parser.add_argument("--reps", type=int, default=3, help="measurements of each (default 3)")
    parser.add_argument("--threads", type=int, default=2, help="torch threads (default 2)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=ROOT / "assets" / "results" / "sac_throughput.json")
    args = parser.parse_args()

    sys.path.insert(0, str(ROOT))
    import torch

    from dacairl.io import atomic_write_json, provenance

    torch.set_num_threads(args.threads)
    update_flops = sac_update_flops()
    runs: dict[str, list[float]] = {"dacairl_sac_compiled": [], "dacairl_sac_eager": [], "sb3_sac": []}
    load, ceilings = [], []
    for rep in range(args.reps):
        ceilings.append(round(matmul_ceiling(args.threads), 2))
        print(f"rep {rep}: matmul ceiling {ceilings[-1]:.1f} GFLOP/s", file=sys.stderr, flush=True)
        for name in runs:
            t0 = time.time()
            if name == "sb3_sac":
                r = measure_sb3(args.peers, args.steps, args.threads, args.seed)
            else:
                r = measure_ours(args.steps, args.threads, name.endswith("compiled"), args.seed)
            runs[name].append(round(r["env_steps_per_s"], 2))
            load.append(round(os.getloadavg()[0], 2))
            print(f"rep {rep}: {name:22s} {r['env_steps_per_s']:7.1f} env-steps/s ({time.time() - t0:.0f} s)",
                  file=sys.stderr, flush=True)
    med = {k: statistics.median(v) for k, v in runs.items()}
    ceiling = statistics.median(ceilings)
    flops = {name: update_flops for name in runs}  # SB3 trains the same networks at the same settings
    achieved, share = ceiling_shares(flops, med, ceiling)
    for name in runs:
        print(f"{name:22s} {med[name]:7.1f} env-steps/s, {achieved[name]:6.2f} GFLOP/s, "
              f"{share[name]:.1%} of the {ceiling:.1f} GFLOP/s matmul ceiling", file=sys.stderr, flush=True)
    update_profile = profile_ours(args.threads, args.seed)
    record = {
        "bench": "sac_throughput",
        "env": "BipedalWalker-v3",
        "settings": {"hidden": [256, 256], "batch_size": 256, "gradient_steps_per_env_step": 1,
                     "learning_starts": 1000, "threads": args.threads, "timed_steps": args.steps, "reps": args.reps},
        "env_steps_per_s": runs,
        "median_env_steps_per_s": med,
        "ratio_compiled_vs_sb3": round(med["dacairl_sac_compiled"] / med["sb3_sac"], 3),
        "ratio_eager_vs_sb3": round(med["dacairl_sac_eager"] / med["sb3_sac"], 3),
        "flops_per_env_step": flops,
        "flops_note": "torch's FlopCounterMode count of the matmul FLOPs of one update of dacairl's SAC "
                      "(256x256, batch 256, eager; an env step after warm-up is one update, its one-row "
                      "acting pass left out); stable-baselines3's SAC trains the same networks at the same "
                      "settings and is credited with the same count (work it does beyond ours is not "
                      "credited)",
        "matmul_ceiling_gflops_256": {"runs": ceilings, "median": round(ceiling, 2)},
        "achieved_gflops": achieved,
        "share_of_ceiling": share,
        "loadavg_1min_after_each": load,
        # Where one update's time goes, and what a 2x ratio would leave for a whole env step.
        "update_profile": update_profile,
        "env_step_ms_at_2x_sb3": round(1e3 / (2 * med["sb3_sac"]), 2),
        "provenance": provenance(command=" ".join(sys.argv)),
    }
    atomic_write_json(args.out, record)
    print(json.dumps(record))


if __name__ == "__main__":
    main()
