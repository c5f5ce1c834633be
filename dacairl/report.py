"""``python -m dacairl report``: regenerate the README's tables from the records in ``assets/``.

Every number in the README between ``<!-- NAME:start -->`` and ``<!-- NAME:end -->`` markers is
written by this module from a file in ``assets/`` (expert cards, benchmark records); none is typed
by hand. ``--check`` fails if the README is out of date (used by the tests).
"""

from __future__ import annotations

import json
import re
from pathlib import Path

from .envs import SUPPORTED_ENVS

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
ASSETS = ROOT / "assets"


def _count(n) -> str:
    return "?" if n is None else f"{n:,}"


def _hours(seconds) -> str:
    return "?" if seconds is None else f"{seconds / 3600:.1f} h"


def experts_section() -> str:
    rows = []
    for env_id in SUPPORTED_ENVS:
        path = ASSETS / "experts" / f"{env_id}.json"
        if not path.exists():
            rows.append(f"| {env_id} | not shipped yet | | | | | |")
            continue
        card = json.loads(path.read_text())
        ev = card["evaluation"]
        status = "met" if card["meets_target"] else "**not met**"
        rows.append(
            f"| {env_id} | {ev['return_mean']:.1f} +- {ev['return_std']:.1f} | {ev['return_min']:.1f} | "
            f"{ev['episodes']} | {card['target_return']:g} ({status}) | {_count(card['steps_selected'])} / "
            f"{_count(card['steps_trained'])} | {_hours(card['wall_time_s'])} |"
        )
    head = ("Deterministic actions, evaluation seeds that training never used (cards: `assets/experts/*.json`).\n\n"
            "| env | return mean +- std | min | episodes | target | steps (shipped / trained) | wall time |\n"
            "|---|---|---|---|---|---|---|")
    return head + "\n" + "\n".join(rows)


def speed_section() -> str:
    path = ASSETS / "results" / "sac_throughput.json"
    if not path.exists():
        return "No throughput record yet: run `python benchmarks/sac_throughput.py --peers DIR`."
    r = json.loads(path.read_text())
    med = r["median_env_steps_per_s"]
    m = r["provenance"]["machine"]
    s = r["settings"]
    return (
        f"SAC on BipedalWalker-v3, {s['hidden'][0]}x{s['hidden'][1]} networks, batch {s['batch_size']}, one gradient "
        f"step per env step, {s['threads']} torch threads, median of {s['reps']} alternating runs of "
        f"{s['timed_steps']} timed steps (`python benchmarks/sac_throughput.py`, record "
        f"`assets/results/sac_throughput.json`), measured on {m['cpu']} ({m['cores']} cores), "
        f"{r['provenance']['time_utc'][:10]}, load average after each run {r['loadavg_1min_after_each']}:\n\n"
        "| implementation | env-steps/s | ratio to SB3 |\n|---|---|---|\n"
        f"| dacairl SAC (`compile=True`) | {med['dacairl_sac_compiled']:.1f} | {r['ratio_compiled_vs_sb3']:.2f}x |\n"
        f"| dacairl SAC (eager) | {med['dacairl_sac_eager']:.1f} | {r['ratio_eager_vs_sb3']:.2f}x |\n"
        f"| stable-baselines3 2.9.2 SAC | {med['sb3_sac']:.1f} | 1.00x |"
    )


SECTIONS = {"experts": experts_section, "speed": speed_section}


def render(text: str) -> str:
    for name, fn in SECTIONS.items():
        pattern = re.compile(rf"(<!-- {name}:start -->\n).*?(<!-- {name}:end -->)", re.S)
        if not pattern.search(text):
            raise ValueError(f"README has no <!-- {name}:start --> ... <!-- {name}:end --> markers")
        text = pattern.sub(lambda m: m.group(1) + fn() + "\n" + m.group(2), text)
    return text


def update_readme(check: bool = False, path: Path = README) -> bool:
    """Rewrite the generated sections; with ``check``, only report whether they are current."""
    from .io import atomic_write_bytes

    text = path.read_text()
    new = render(text)
    if check:
        return new == text
    if new != text:
        atomic_write_bytes(path, new.encode())
    return True
