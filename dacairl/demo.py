"""``python -m dacairl demo``: the shipped BipedalWalker expert on normal and hardcore terrain.

Prints a table of returns on both terrains (the paper's domain shift in one glance: a walker that
solves normal terrain falls on stumps and pits), and writes a GIF and a PNG filmstrip of it walking.
"""

from __future__ import annotations

from pathlib import Path

from .envs import HARDCORE_SEEDS, filmstrip, rollout_frames, save_gif
from .evaluate import evaluate
from .expert import CARD_SEED_BASE, load_expert

ENV_ID = "BipedalWalker-v3"
#: A return above this means the walker reached the far end (a fall costs 100; a full walk earns ~300).
WALKED_THE_COURSE = 250.0
#: BipedalWalker's reward on the step the hull touches the ground.
FALL_REWARD = -100.0


def format_table(rows: list[dict], columns: list[tuple[str, str, str]]) -> str:
    """A plain-text table: ``columns`` = (key, header, format spec)."""
    cells = [[h for _, h, _ in columns]] + [[format(r[k], f) for k, _, f in columns] for r in rows]
    widths = [max(len(c[i]) for c in cells) for i in range(len(columns))]
    lines = ["  ".join(c.rjust(w) if i else c.ljust(w) for i, (c, w) in enumerate(zip(row, widths))) for row in cells]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def run_demo(episodes: int = 5, out: str | Path = "demo-output", video: bool = True, seed: int = 0,
             progress: bool = True) -> dict:
    """Evaluate the shipped expert on ``episodes`` normal-terrain seeds and on the paper's hardcore
    seeds (plus ``episodes`` more), print the table and write ``out/expert_walk.{gif,png}``."""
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
    print(f"Shipped SAC expert on {ENV_ID} (deterministic actions; ~300 = solved, -100 = a fall)\n")
    print(format_table(rows, [("terrain", "terrain", ""), ("seeds", "seeds", ""), ("mean", "mean", ".1f"),
                              ("std", "std", ".1f"), ("min", "min", ".1f"), ("max", "max", ".1f"),
                              ("falls", "falls", "d"), ("length", "mean length", ".0f")]))
    result: dict = {"env_id": ENV_ID, "rows": rows}
    if video:
        out = Path(out)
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
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 1, figsize=(12, 4.5))
    for ax, frames, ret, seed, name in ((axes[0], frames_n, ret_n, seed_n, "normal"),
                                         (axes[1], frames_h, ret_h, seed_h, "hardcore")):
        ax.imshow(filmstrip(frames, n=5))
        ax.set_title(f"{name} terrain, seed {seed}: return {ret:.1f}")
        ax.axis("off")
    fig.tight_layout()
    tmp = path.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=80)
    plt.close(fig)
    tmp.replace(path)
    return str(path)
