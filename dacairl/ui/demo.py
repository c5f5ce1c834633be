"""``python -m dacairl demo``: the paper's two ideas in a few minutes on one core.

Part 1 (``expert``, seconds): the shipped BipedalWalker-v3 expert on normal and hardcore terrain. A
table of returns on both terrains (the paper's domain shift in one glance: a walker that solves normal
terrain falls on stumps and pits), and a GIF and a PNG filmstrip of it walking.

Part 2 (``workflow``, a minute or two): the DAC-AIRL workflow of ``dacairl.lab.pipeline``, end to end, at a
size that finishes on one core: InvertedPendulum-v5, 200 expert transitions (a fifth of one expert
episode) augmented to 5,000 by a DAC policy, AIRL trained on the 5,000 and, as the baseline, AIRL on the
200 with the same budget; the table adds when each run's evaluation first reached 90% of the expert's
return. BipedalWalker cannot learn to walk in minutes, so the workflow runs on the pendulum, whose
policies learn in a few thousand steps. The pendulum has no second terrain, so the demo cannot show the
paper's point (AIRL's transfer to hardcore terrain), and with one seed the numbers move with ``--seed``:
it shows the workflow and how to read its results (``python -m dacairl pipeline`` at the paper's sizes
runs the real comparison).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from dacairl.envs import HARDCORE_SEEDS, filmstrip, rollout_frames, save_gif
from dacairl.evaluate import evaluate
from dacairl.expert import CARD_SEED_BASE, load_expert
from dacairl.lab.pipeline import REACHED_SHARE, PipelineConfig, format_table, run_pipeline
from dacairl.ui.plots import save_comparison_figure, save_figure

ENV_ID = "BipedalWalker-v3"
#: A return above this means the walker reached the far end (a fall costs 100; a full walk earns ~300).
WALKED_THE_COURSE = 250.0
#: BipedalWalker's reward on the step the hull touches the ground.
FALL_REWARD = -100.0
#: The parts of the demo, in the order they run.
PARTS = ("expert", "workflow")
#: Part 2: the DAC-AIRL workflow at demo size (about a minute of one core). DAC learns with SAC, which learns
#: the pendulum faster than TD3; networks and rollouts are small so that every stage takes seconds. AIRL's reward
#: is log D - log(1 - D) (entropy weight 1), which learns the pendulum more reliably than the default 0.1
#: (docs/findings/live-lessons.md).
DEMO_WORKFLOW = PipelineConfig(
    env_id="InvertedPendulum-v5", expert_size=200, augmented_size=5_000, dac_steps=5_000, airl_steps=16_384,
    eval_episodes=5, eval_every=2_048, dac_learner="sac", dac_hidden=(64, 64), dac_disc_hidden=(64,),
    airl_disc_hidden=(32,), airl_disc_updates=8, disc_batch_size=128, batch_size=64, ppo_n_steps=1024,
    learning_starts=500, checkpoint_every=2_500, airl_entropy_weight=1.0)


def run_demo(episodes: int = 5, out: str | Path = "demo-output", video: bool = True, seed: int = 0,
             progress: bool = True, parts: tuple[str, ...] = PARTS,
             workflow: PipelineConfig = DEMO_WORKFLOW) -> dict:
    """Run the demo's ``parts`` (see the module docstring) and print what they show.

    | argument | meaning |
    |---|---|
    | episodes | part 1: episodes per terrain (plus the paper's four hardcore seeds) |
    | out      | folder of the GIF/PNG (part 1) and of the workflow's folder ``workflow-seed<seed>/`` (part 2) |
    | video    | part 1: write ``out/expert_walk.{gif,png}`` |
    | seed     | part 1: shifts the evaluation seeds; part 2: the workflow's seed |
    | progress | part 2: stage lines and progress bars |
    | parts    | which of ``PARTS`` to run |
    | workflow | part 2's ``PipelineConfig`` (its seed is replaced by ``seed``); tests pass a tiny one |

    Part 2 is resumable: run again, it picks up where it stopped (or reprints a finished comparison).
    """
    unknown = [p for p in parts if p not in PARTS]
    if unknown or not parts:
        raise ValueError(f"unknown demo part(s) {unknown}; parts: {', '.join(PARTS)}")
    result: dict = {}
    if "expert" in parts:
        result.update(_expert_part(episodes, Path(out), video, seed))
    if "workflow" in parts:
        if "expert" in parts:
            print()
        result["workflow"] = _workflow_part(replace(workflow, seed=seed), Path(out) / f"workflow-seed{seed}",
                                            progress)
    return result


# ---- part 1 ----------------------------------------------------------------------------------------------

def _expert_part(episodes: int, out: Path, video: bool, seed: int) -> dict:
    policy = load_expert(ENV_ID)
    base = CARD_SEED_BASE + 1000 * seed
    normal = evaluate(policy, ENV_ID, episodes=episodes, seed=base)
    paper = evaluate(policy, ENV_ID, hardcore=True, seeds=HARDCORE_SEEDS)
    hard = evaluate(policy, ENV_ID, hardcore=True, episodes=episodes, seed=base)
    rows = [
        {"terrain": "normal", "seeds": f"{base}..{base + episodes - 1}", **_stats(normal)},
        {"terrain": "hardcore (paper seeds)", "seeds": ",".join(map(str, HARDCORE_SEEDS)), **_stats(paper)},
        {"terrain": "hardcore", "seeds": f"{base}..{base + episodes - 1}", **_stats(hard)},
    ]
    print(f"Part 1: the shipped SAC expert on {ENV_ID} (deterministic actions; ~300 = solved, -100 = a fall)\n")
    print(format_table(rows, [("terrain", "terrain", ""), ("seeds", "seeds", ""), ("mean", "mean", ".1f"),
                              ("std", "std", ".1f"), ("min", "min", ".1f"), ("max", "max", ".1f"),
                              ("falls", "falls", "d"), ("length", "mean length", ".0f")]))
    result: dict = {"env_id": ENV_ID, "rows": rows}
    if video:
        out.mkdir(parents=True, exist_ok=True)
        # The film shows a typical walk: the first normal-terrain seed on which this single-episode rollout
        # walks the course (a fall costs 100, a full walk earns ~300). One-observation inference rounds
        # differently from the batched table and the walker is chaotic, so a seed that walks in the table
        # can fall here; the table has every episode.
        for seed_n in range(base, base + max(episodes, 5)):
            frames_n, ret_n = rollout_frames(policy.act, ENV_ID, seed=seed_n, every=4)
            if ret_n > WALKED_THE_COURSE:
                break
        frames_h, ret_h = rollout_frames(policy.act, ENV_ID, hardcore=True, seed=HARDCORE_SEEDS[0], every=4)
        gif = save_gif(frames_n, out / "expert_walk.gif", fps=12)
        png = _save_strips(frames_n, ret_n, seed_n, frames_h, ret_h, HARDCORE_SEEDS[0], out / "expert_walk.png")
        print(f"\nwrote {gif} and {png}")
        result["files"] = [str(gif), str(png)]
    return result


def _stats(ev) -> dict:
    falls = sum(1 for r in ev.final_rewards if r == FALL_REWARD)
    return {"mean": ev.mean, "std": ev.std, "min": ev.min, "max": ev.max, "falls": falls, "length": ev.mean_length}


def _save_strips(frames_n, ret_n, seed_n, frames_h, ret_h, seed_h, path: Path) -> str:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(12, 4.5))
    axes = fig.subplots(2, 1)
    for ax, frames, ret, seed, name in ((axes[0], frames_n, ret_n, seed_n, "normal"),
                                         (axes[1], frames_h, ret_h, seed_h, "hardcore")):
        ax.imshow(filmstrip(frames, n=5))
        ax.set_title(f"{name} terrain, seed {seed}: return {ret:.1f}")
        ax.axis("off")
    fig.tight_layout()
    return str(save_figure(fig, path, dpi=80))


# ---- part 2 ----------------------------------------------------------------------------------------------

def _workflow_part(config: PipelineConfig, out: Path, progress: bool) -> dict:
    c = config
    print(f"Part 2: the DAC-AIRL workflow (paper section 5) at demo size, on {c.env_id}\n"
          f"  n = {c.expert_size:,} expert transitions -> DAC ({c.dac_learner}, {c.dac_steps:,} steps) -> "
          f"augmented to m = {c.augmented_size:,} with DAC rollouts -> AIRL ({c.airl_learner}, {c.airl_steps:,} "
          f"steps);\n  the baseline, AIRL-only, gets the same {c.airl_steps:,} steps on the {c.expert_size:,} "
          f"expert transitions alone. Folder: {out} (resumable)\n", flush=True)
    result = run_pipeline(config, out, progress=progress, figure=save_comparison_figure).results
    rows = {r["method"]: r for r in result["rows"]}
    expert, dac, dac_airl, airl = (rows[k]["normal_mean"] for k in ("expert", "DAC", "DAC-AIRL", "AIRL-only"))
    verdict = ("beats" if dac_airl > airl else "does not beat" if dac_airl < airl else "ties")
    print(f"\n{result['table']}\n")
    print(f"Here DAC-AIRL {verdict} AIRL-only at the end ({dac_airl:.1f} vs {airl:.1f}): the same AIRL budget, "
          f"trained on {c.augmented_size:,} transitions instead of {c.expert_size:,}.")
    if "reached_step" in rows["DAC-AIRL"]:
        def when(method: str) -> str:
            step = rows[method]["reached_step"]
            return f"never (within {c.airl_steps:,})" if step is None else f"{step:,}"

        print(f"Steps until the evaluation during training first reached {REACHED_SHARE:.0%} of the expert's return: "
              f"DAC-AIRL {when('DAC-AIRL')}, AIRL-only {when('AIRL-only')}. The paper (6.4.1) reports that the "
              f"augmented run converges faster.")
    if dac_airl > dac:
        print(f"DAC-AIRL ends above DAC alone ({dac:.1f}), whose rollouts are {1 - c.expert_size / c.augmented_size:.0%} "
              f"of its data: AIRL learns a reward (which states look like the expert's) from them, not DAC's actions.")
    else:
        print(f"DAC-AIRL ends at or below DAC alone ({dac:.1f}): its data is {1 - c.expert_size / c.augmented_size:.0%} "
              f"DAC rollouts, and AIRL learned to behave like them.")
    print(f"The expert returns {expert:.0f}. One seed is one sample, and at this size the numbers move a lot "
          f"with --seed. The paper's comparison (BipedalWalker-v3, 30k -> 300k, 600k steps, normal and hardcore "
          f"terrain) takes hours:\n"
          f"  python -m dacairl pipeline --env BipedalWalker-v3 --expert-size 30000 --augmented-size 300000 "
          f"--dac-steps 600000 --airl-steps 600000 --out runs/dac-airl\n"
          f"wrote {out / 'comparison.txt'}, {out / 'comparison.png'} and {out / 'results.json'}")
    return {"out": str(out), **result}
