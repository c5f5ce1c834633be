#!/usr/bin/env python
"""DAC and AIRL throughput, side by side with the peers, in one run.

| ours                                          | peer (``../shared/peers/peer_bench.py``) | target |
|---|---|---|
| DAC = TD3 + one discriminator step per env step | stable-baselines3 TD3 (``sb3-td3``), no discriminator | >= 1.5x |
| (context) the project's TD3 alone, same loop     | stable-baselines3 TD3                                | - |
| AIRL = PPO + AIRL discriminator                 | ``imitation`` 1.0.1 AIRL (``imitation-airl``)           | >= 2x   |

Same settings on both sides, the peers' settings:

- DAC vs TD3: BipedalWalker-v3, 256x256 actor and critics, batch 256, one gradient step per env step,
  policy delay 2, exploration noise 0.1, learning starts 1000, timed window after a warm-up of 1200
  steps. Ours also trains its discriminator (100x100, batch 256 expert + 256 policy, gradient
  penalty) every step, which SB3's TD3 does not do at all.
- AIRL vs imitation: SB3's PPO defaults on both sides (n_steps 2048, 10 epochs, minibatch 64, 64x64
  networks: ``dacairl.learners.ppo.PPOConfig``'s defaults), reward net g(s, a) 32 and potential h(s) 32x32
  (``imitation``'s ``BasicShapedRewardNet`` defaults), 4 discriminator steps per round on 1024 expert +
  1024 policy transitions; one warm-up round, then 3 timed rounds of 2048 env steps.

The runs alternate (ours, peer, ours, peer, ...) so a change in machine load hits both; medians and
ratios go to stdout as one final JSON line and to ``assets/results/dac_airl_throughput.json``.

Each speed is also a share of the machine's matrix-product ceiling: ``(matmul FLOPs per env step *
env-steps/s) / ceiling``, the ceiling the GFLOP/s of a float32 256x256 @ 256x256 ``torch.matmul`` at the
benchmark's thread count, measured once per repetition in this run (the median of those;
``benchmarks/ceiling.py``). The FLOPs per env step are torch's count (``FlopCounterMode``) of real calls
at the settings above (eager; ``--compile`` does not change them):

- DAC: one round of the off-policy loop, the TD3 update (rewards from D) and one discriminator step, the
  mean over a policy-delay cycle (2 rounds: the actor steps in one of them), on a replay of wrapped
  expert transitions; our TD3 alone: one TD3 update, the same mean, on a replay of random transitions.
  The one-row acting pass of an env step (under 0.1%) is left out.
- AIRL: one whole round (the rollout's forward passes, the 4 discriminator steps, the rollout's rewards
  and the 10 PPO epochs) trained from scratch, divided by the round's 2048 env steps.

The peers train the same networks at the same settings and are credited with our counts: imitation's
AIRL with our AIRL's, SB3's TD3 (which trains no discriminator) with our TD3's alone; work a peer does
beyond ours is not credited. The record holds, beside the settings, targets and provenance:
``env_steps_per_s`` (every run, by name: ``dacairl_dac_td3``, ``sb3_td3``, ``dacairl_td3``,
``dacairl_airl_ppo``, ``imitation_airl``), ``median_env_steps_per_s``, ``ratios``, ``flops_per_env_step``
(by name) with ``flops_note`` (how they were counted), ``matmul_ceiling_gflops_256`` (``runs``, ``median``),
``achieved_gflops`` and ``share_of_ceiling`` (by name, at the median speed) and
``loadavg_1min_after_each``.

Stop other work on the machine first (e.g. ``kill -STOP`` a training run, ``kill -CONT`` after).

    bash ../shared/peers/setup.sh /work/peers        # venv-sb3 and venv-imitation (once)
    python benchmarks/dac_airl_throughput.py --peers /work/peers --reps 3
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from collections.abc import Collection
from pathlib import Path

# benchmarks/ceiling.py: a script's own folder is on sys.path
from ceiling import ceiling_shares, learner_update_flops, matmul_ceiling, matmul_flops, replay_round_flops

ROOT = Path(__file__).resolve().parent.parent
PEER_BENCH = ROOT.parent / "shared" / "peers" / "peer_bench.py"
ENV = "BipedalWalker-v3"

_PRELUDE = """
import json, time, torch
from dacairl.data import collect_expert_dataset
from dacairl.learners.run import RunConfig
expert = collect_expert_dataset("BipedalWalker-v3", 5000, seed=0, progress=False)
marks = {{}}
def cb(step, row):
    marks[step] = time.perf_counter()
"""

_DAC = _PRELUDE + """
from dacairl.algorithms.dac import DAC, DACConfig
from dacairl.learners.td3 import TD3Config
cfg = DACConfig(td3=TD3Config(hidden=(256, 256), batch_size=256, learning_starts=1000, compile={compile}))
warmup, steps = 1200, {steps}
run = RunConfig(env_id="BipedalWalker-v3", total_steps=warmup + steps, seed={seed}, eval_episodes=0,
                log_every=200, checkpoint_every=0, threads={threads})
DAC(expert, cfg).train(run, progress=False, callback=cb)
end = max(marks)  # the loop logs every 200 steps and at the end
wall = marks[end] - marks[warmup]
print(json.dumps({{"env_steps_per_s": (end - warmup) / wall, "timed_env_steps": end - warmup, "timed_wall_s": wall}}))
"""

_TD3 = _PRELUDE + """
from dacairl.envs import env_info, make_env
from dacairl.learners.offpolicy import train_off_policy
from dacairl.learners.run import seed_everything
from dacairl.learners.replay import ReplayBuffer
from dacairl.learners.td3 import TD3, TD3Config
seed_everything({seed})
info = env_info("BipedalWalker-v3"); env = make_env("BipedalWalker-v3")
cfg = TD3Config(hidden=(256, 256), batch_size=256, learning_starts=1000, compile={compile})
agent = TD3(info.obs_dim, info.act_dim, env.action_space.low, env.action_space.high, cfg)
warmup, steps = 1200, {steps}
run = RunConfig(env_id="BipedalWalker-v3", total_steps=warmup + steps, seed={seed}, eval_episodes=0,
                log_every=200, checkpoint_every=0, threads={threads})
train_off_policy(agent, run, ReplayBuffer(info.obs_dim, info.act_dim, cfg.buffer_size), progress=False, callback=cb)
end = max(marks)
wall = marks[end] - marks[warmup]
print(json.dumps({{"env_steps_per_s": (end - warmup) / wall, "timed_env_steps": end - warmup, "timed_wall_s": wall}}))
"""

_AIRL = _PRELUDE + """
from dacairl.algorithms.airl import AIRL, AIRLConfig
from dacairl.algorithms.discriminators import AIRLDiscriminatorConfig
from dacairl.learners.ppo import PPOConfig
cfg = AIRLConfig(ppo=PPOConfig(compile={compile}), disc_batch_size=1024, disc_updates_per_round=4,
                 disc=AIRLDiscriminatorConfig(state_only=False, reward_hidden=(32,), potential_hidden=(32, 32)))
rollout = cfg.ppo.n_steps
run = RunConfig(env_id="BipedalWalker-v3", total_steps=4 * rollout, seed={seed}, eval_episodes=0,
                checkpoint_every=0, threads={threads})
AIRL(expert, cfg).train(run, progress=False, callback=cb)
steps = sorted(marks)
wall = marks[steps[-1]] - marks[steps[0]]
timed = steps[-1] - steps[0]
print(json.dumps({{"env_steps_per_s": timed / wall, "timed_env_steps": timed, "timed_wall_s": wall}}))
"""


def measure_ours(algo: str, steps: int, threads: int, compile: bool, seed: int) -> dict:
    template = {"dac": _DAC, "td3": _TD3, "airl": _AIRL}[algo]
    code = template.format(steps=steps, threads=threads, compile=compile, seed=seed)
    env = dict(os.environ, OMP_NUM_THREADS=str(threads))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, env=env)
    if out.returncode != 0:
        raise SystemExit(f"our {algo} benchmark failed:\n{out.stderr[-3000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def dac_round_flops(expert) -> int:
    """torch's count of the matmul FLOPs of one DAC round at ``_DAC``'s settings (eager): the TD3 update with
    D's rewards and one D step, the mean over a policy-delay cycle."""
    from dacairl.algorithms.dac import DAC, DACConfig
    from dacairl.learners.td3 import TD3Config

    cfg = DACConfig(td3=TD3Config(hidden=(256, 256), batch_size=256, learning_starts=1000))
    return round(replay_round_flops(DAC(expert, cfg), expert, rounds=cfg.td3.policy_delay))


def td3_update_flops() -> int:
    """torch's count of the matmul FLOPs of one update of our TD3 alone at ``_TD3``'s settings (eager), the
    mean over a policy-delay cycle."""
    from dacairl.envs import env_info, make_env
    from dacairl.learners.td3 import TD3, TD3Config

    info = env_info(ENV)
    env = make_env(ENV)
    low, high = env.action_space.low, env.action_space.high
    env.close()
    cfg = TD3Config(hidden=(256, 256), batch_size=256, learning_starts=1000)
    agent = TD3(info.obs_dim, info.act_dim, low, high, cfg)
    return round(learner_update_flops(agent, updates=cfg.policy_delay))


def airl_round_flops(expert, seed: int) -> tuple[int, int]:
    """torch's count of the matmul FLOPs of one real AIRL-PPO round at ``_AIRL``'s settings (eager), trained
    from scratch: the rollout's forward passes, the discriminator steps, the rollout's rewards and the PPO
    epochs; and the round's env steps."""
    import torch

    from dacairl.algorithms.airl import AIRL, AIRLConfig
    from dacairl.algorithms.discriminators import AIRLDiscriminatorConfig
    from dacairl.learners.run import RunConfig

    cfg = AIRLConfig(disc_batch_size=1024, disc_updates_per_round=4,
                     disc=AIRLDiscriminatorConfig(state_only=False, reward_hidden=(32,),
                                                  potential_hidden=(32, 32)))
    steps = cfg.ppo.n_steps * cfg.ppo.n_envs
    run = RunConfig(env_id=ENV, total_steps=steps, seed=seed, eval_episodes=0, checkpoint_every=0,
                    threads=torch.get_num_threads())
    trainer = AIRL(expert, cfg)
    return matmul_flops(lambda: trainer.train(run, progress=False)), steps


def flops_per_env_step(algos: Collection[str], seed: int) -> tuple[dict[str, int], str]:
    """Matmul FLOPs per env step of every run name of the pairs ``algos`` ('dac', 'airl'), peers credited with
    ours, and the record's note on how they were counted."""
    from dacairl.data import collect_expert_dataset

    expert = collect_expert_dataset(ENV, 5000, seed=0, progress=False)  # the runs' expert data (_PRELUDE)
    flops, notes = {}, []
    if "dac" in algos:
        td3 = td3_update_flops()
        flops.update(dacairl_dac_td3=dac_round_flops(expert), dacairl_td3=td3, sb3_td3=td3)
        notes.append("dacairl_dac_td3: one DAC round (TD3 update with D's rewards + one D step), the mean "
                     "over a policy-delay cycle of 2 rounds; dacairl_td3: one TD3 update alone, the same "
                     "mean; sb3_td3 trains the same actor and critics at the same settings and no "
                     "discriminator, so it is credited with dacairl_td3's count; the one-row acting pass of "
                     "an env step is left out")
    if "airl" in algos:
        round_flops, steps = airl_round_flops(expert, seed)
        flops.update(dacairl_airl_ppo=round(round_flops / steps), imitation_airl=round(round_flops / steps))
        notes.append(f"dacairl_airl_ppo: one whole AIRL-PPO round ({round_flops} FLOPs: the rollout's "
                     f"forward passes, 4 D steps, the rollout's rewards, 10 PPO epochs) over its {steps} "
                     "env steps; imitation_airl trains the same networks at the same settings and is "
                     "credited with the same count")
    note = ("torch's FlopCounterMode count of the matmul FLOPs of dacairl's learners at the benchmark's "
            "settings (eager). " + "; ".join(notes) + ". Work a peer does beyond ours is not credited.")
    return flops, note


def measure_peer(peers: Path, cmd: str, steps: int, threads: int, seed: int) -> dict:
    venv = "venv-sb3" if cmd.startswith("sb3") else "venv-imitation"
    python = peers / venv / "bin" / "python"
    if not python.exists():
        raise SystemExit(f"no {python}: build it with `bash ../shared/peers/setup.sh {peers}`")
    argv = [str(python), str(PEER_BENCH), cmd, "--threads", str(threads), "--seed", str(seed)]
    argv += ["--steps", str(steps)] if cmd.startswith("sb3") else ["--rounds", "3", "--warmup-rounds", "1"]
    out = subprocess.run(argv, capture_output=True, text=True)
    if out.returncode != 0:
        raise SystemExit(f"peer {cmd} failed:\n{out.stderr[-3000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--peers", type=Path, default=Path("/tmp/peers"), help="folder holding venv-sb3, venv-imitation")
    parser.add_argument("--steps", type=int, default=2000, help="timed env steps of DAC / TD3 (default 2000)")
    parser.add_argument("--reps", type=int, default=3, help="measurements of each (default 3)")
    parser.add_argument("--threads", type=int, default=2, help="torch threads (default 2)")
    parser.add_argument("--compile", action="store_true", help="torch.compile our networks")
    parser.add_argument("--only", choices=["dac", "airl"], default=None, help="measure one pair only")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=ROOT / "assets" / "results" / "dac_airl_throughput.json")
    args = parser.parse_args()

    sys.path.insert(0, str(ROOT))
    import torch

    from dacairl.io import atomic_write_json, provenance

    pairs = {"dac": ("dacairl_dac_td3", "sb3-td3", "sb3_td3"), "airl": ("dacairl_airl_ppo", "imitation-airl",
                                                                       "imitation_airl")}
    if args.only:
        pairs = {args.only: pairs[args.only]}
    runs: dict[str, list[float]] = {name: [] for ours, _, peer in pairs.values() for name in (ours, peer)}
    if "dac" in pairs:  # context for the DAC ratio: the project's TD3 alone, the same loop without D
        runs["dacairl_td3"] = []
    torch.set_num_threads(args.threads)
    flops, flops_note = flops_per_env_step(pairs, args.seed)
    load, ceilings = [], []
    for rep in range(args.reps):
        ceilings.append(round(matmul_ceiling(args.threads), 2))
        print(f"rep {rep}: matmul ceiling {ceilings[-1]:.1f} GFLOP/s", file=sys.stderr, flush=True)
        for algo, (ours, cmd, peer) in pairs.items():
            for name in (ours, peer) + (("dacairl_td3",) if algo == "dac" else ()):
                t0 = time.time()
                if name == "dacairl_td3":
                    r = measure_ours("td3", args.steps, args.threads, args.compile, args.seed)
                elif name == ours:
                    r = measure_ours(algo, args.steps, args.threads, args.compile, args.seed)
                else:
                    r = measure_peer(args.peers, cmd, args.steps, args.threads, args.seed)
                runs[name].append(round(r["env_steps_per_s"], 2))
                load.append(round(os.getloadavg()[0], 2))
                print(f"rep {rep}: {name:18s} {r['env_steps_per_s']:8.1f} env-steps/s ({time.time() - t0:.0f} s)",
                      file=sys.stderr, flush=True)
    med = {k: statistics.median(v) for k, v in runs.items()}
    ratios = {f"{ours}_vs_{peer}": round(med[ours] / med[peer], 3) for ours, _, peer in pairs.values()}
    if "dacairl_td3" in med:
        ratios["dacairl_td3_vs_sb3_td3"] = round(med["dacairl_td3"] / med["sb3_td3"], 3)
    ceiling = statistics.median(ceilings)
    achieved, share = ceiling_shares(flops, med, ceiling)
    for name in runs:
        print(f"{name:18s} {med[name]:8.1f} env-steps/s, {achieved[name]:6.2f} GFLOP/s, "
              f"{share[name]:.1%} of the {ceiling:.1f} GFLOP/s matmul ceiling", file=sys.stderr, flush=True)
    record = {
        "bench": "dac_airl_throughput",
        "env": ENV,
        "settings": {"threads": args.threads, "compile": args.compile, "dac_timed_steps": args.steps,
                     "reps": args.reps, "dac": "TD3 256x256, batch 256, 1 grad step/env step, policy delay 2, "
                                               "learning starts 1000, + D 100x100 step per env step",
                     "airl": "PPO SB3 defaults (2048 x 10 epochs x 64), g(s,a) 32, h 32x32, 4 D steps x "
                             "(1024 + 1024) per round, 3 timed rounds"},
        "targets": {"dacairl_dac_td3_vs_sb3_td3": 1.5, "dacairl_airl_ppo_vs_imitation_airl": 2.0},
        "env_steps_per_s": runs,
        "median_env_steps_per_s": med,
        "ratios": ratios,
        "flops_per_env_step": flops,
        "flops_note": flops_note,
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
