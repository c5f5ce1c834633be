"""``python -m dacairl report``: write the generated parts of the README and of ``docs/`` from ``assets/``.

Every number between ``<!-- NAME:start -->`` and ``<!-- NAME:end -->`` markers in these files is written
by this module from a file in ``assets/`` (expert cards, published run records, benchmark records) or
from the command line's parser (which the caller passes in: ``python -m dacairl report`` gives
``dacairl.ui.cli.build_parser()``); none is typed by hand:

| file | blocks |
|---|---|
| ``README.md`` | ``claims``: one row per claim of the paper, the paper's number, this project's, a verdict |
| ``docs/results.md`` | ``experts`` (the shipped experts' cards), ``results`` (every published table) |
| ``docs/benchmarks.md`` | ``speed``, ``imitation-speed`` (the throughput records) |
| ``docs/cli.md`` | ``cli`` (each command's ``--help``) |

A verdict follows a rule written in code beside its claim (``CLAIMS``) and printed under the table.
``regenerate(check=True, parser=build_parser())`` lists the files that are out of date without writing (the
tests use it). The prose around the blocks is written by hand; ``unbacked_numbers()`` lists the results it
quotes that no block shows any more, so prose left behind by new runs is found too.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import statistics
import textwrap
from dataclasses import dataclass
from itertools import product
from pathlib import Path
from typing import Callable, Iterable

from dacairl.envs import HARDCORE_SEEDS, SUPPORTED_ENVS
from dacairl.io import atomic_write_bytes
from dacairl.lab import results as published
from dacairl.lab import compat
from dacairl.lab.experiments import (ALGO_NAMES, ALPHAS, AUGMENTATIONS_HARDCORE, AUGMENTATIONS_NORMAL,
                                     EXPERIMENTS, PIPELINE_ARMS, augmentation_label)
from dacairl.lab.live import LESSONS, first_at, load_live, published_seeds
from dacairl.lab.pipeline import REACHED_SHARE
from dacairl.lab.results import (LAST_EVALS, arm_of, augmentation_of, episode_outcomes, final_table,
                                 load_pipeline_results, load_results, steps_to)
from dacairl.lab.stats import Difference, SeedSummary, difference, summarize

ROOT = Path(__file__).resolve().parents[2]
README = ROOT / "README.md"
DOCS = ROOT / "docs"
ASSETS = ROOT / "assets"


def _count(n) -> str:
    return "?" if n is None else f"{n:,}"


def _hours(seconds) -> str:
    return "?" if seconds is None else f"{seconds / 3600:.1f} h"


def _plural(n: int, word: str = "seed") -> str:
    return f"{n} {word}{'' if n == 1 else 's'}"


def expert_return(env_id: str) -> float:
    """The shipped expert's mean return on its card's evaluation seeds."""
    card = json.loads((ASSETS / "experts" / f"{env_id}.json").read_text())
    return card["evaluation"]["return_mean"]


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
    share_head, share_rule = _share_columns(r)
    return (
        f"SAC on BipedalWalker-v3, {s['hidden'][0]}x{s['hidden'][1]} networks, batch {s['batch_size']}, one gradient "
        f"step per env step, {_threads(s['threads'])}, median of {s['reps']} alternating runs of "
        f"{s['timed_steps']} timed steps (`python benchmarks/sac_throughput.py`, record "
        f"`assets/results/sac_throughput.json`), measured on {m['cpu']} ({m['cores']} cores), "
        f"{r['provenance']['time_utc'][:10]}{_load_line(r)}:\n\n"
        f"| implementation | env-steps/s | ratio to SB3 |{share_head}\n|---|---|---|{share_rule}\n"
        f"| dacairl SAC (`compile=True`) | {med['dacairl_sac_compiled']:.1f} | {r['ratio_compiled_vs_sb3']:.2f}x |"
        f"{_share_cell(r, 'dacairl_sac_compiled')}\n"
        f"| dacairl SAC (eager) | {med['dacairl_sac_eager']:.1f} | {r['ratio_eager_vs_sb3']:.2f}x |"
        f"{_share_cell(r, 'dacairl_sac_eager')}\n"
        f"| stable-baselines3 2.9.2 SAC | {med['sb3_sac']:.1f} | 1.00x |{_share_cell(r, 'sb3_sac')}"
        + _ceiling_line(r) + _update_profile_line(r)
    )


def _threads(n: int) -> str:
    return f"{n} torch thread" + ("" if n == 1 else "s")


def _load_line(r: dict) -> str:
    """The load average after each run, and what a load above the core count means for the numbers."""
    loads, cores = r.get("loadavg_1min_after_each") or [], r["provenance"]["machine"]["cores"]
    text = f", load average after each run {loads}"
    if loads and max(loads) > cores:
        text += (f" (more than its {cores} cores: the machine ran other work too, so every speed is lower than on an "
                 "idle machine; the two sides of each ratio ran alternately under the same load)")
    return text


def _share(x: float | None) -> str:
    """A share of the matmul ceiling as a percentage, with a decimal where it is under 10%."""
    if x is None or x != x:
        return "-"
    return f"{100 * x:.0f}%" if x >= 0.1 else f"{100 * x:.1f}%"


def _share_columns(r: dict) -> tuple[str, str]:
    """The table head and rule of the share-of-ceiling column, where the record has shares (older ones do not)."""
    return (" share of the matmul ceiling |", "---|") if r.get("share_of_ceiling") else ("", "")


def _share_cell(r: dict, name: str) -> str:
    """Run ``name``'s share of the matmul ceiling as a table cell ('' for a record without shares)."""
    shares = r.get("share_of_ceiling")
    if not shares:
        return ""
    return f" {_share(shares.get(name))} |"


def _ceiling_line(r: dict) -> str:
    """What the share column means and the ceiling it divides by, or that the record predates the shares."""
    ceiling = r.get("matmul_ceiling_gflops_256")
    if not r.get("share_of_ceiling") or not ceiling:
        return ("\n\nThis record predates the share-of-ceiling fields; rerun the benchmark to add them "
                "(docs/benchmarks.md).")
    note = f" FLOPs: {r['flops_note'].rstrip('.')}." if r.get("flops_note") else ""
    return (f"\n\nShare of the matmul ceiling: matmul FLOPs per env step times env-steps/s, over a 256x256 float32 "
            f"matmul on the same machine in the same run ({ceiling['median']:.1f} GFLOP/s).{note}")


def mix_speed_section() -> str:
    """DAC-regulated AIRL against DAC on SAC, from ``benchmarks/mixed_throughput.py``'s record."""
    path = ASSETS / "results" / "mixed_speed.json"
    if not path.exists():
        return "No record yet: run `python benchmarks/mixed_throughput.py --out assets/results/mixed_speed.json`."
    r = json.loads(path.read_text())
    med, share, flops = r["median_env_steps_per_s"], r["share_of_ceiling"], r["update_flops_analytic"]
    m, s = r["provenance"]["machine"], r["settings"]
    return (
        f"DAC-regulated AIRL (alpha 0.5) against DAC on SAC, the same settings ({s['total_steps']} steps, "
        f"{s['learning_starts']} of warm-up, {s['expert_size']:,} expert transitions, {_threads(s['threads'])}), "
        f"median of {s['reps']} alternating runs each (`python benchmarks/mixed_throughput.py`, record "
        f"`assets/results/mixed_speed.json`), measured on {m['cpu']} ({m['cores']} cores), load average after each "
        f"run {r['loadavg_1min_after_each']}; the ceiling is a 256x256 float32 matmul on the same machine in the "
        f"same run ({r['matmul_ceiling_gflops_256']['median']:.1f} GFLOP/s):\n\n"
        "| learner | env-steps/s | GFLOP per update | share of the matmul ceiling |\n|---|---|---|---|\n"
        f"| DAC on SAC | {med['dac']:.1f} | {sum(flops['dac'].values()) / 1e9:.3f} | {_share(share['dac'])} |\n"
        f"| mix, alpha 0.5 | {med['mix']:.1f} | {sum(flops['mix'].values()) / 1e9:.3f} | {_share(share['mix'])} |\n\n"
        f"The mix runs at **{r['mix_vs_dac']:.2f}x** DAC's env-steps/s (target "
        f"{r['target']['mix_vs_dac_env_steps_per_s']:g}x); see docs/findings/mixed-speed.md."
    )


def _update_profile_line(r: dict) -> str:
    """Where one of our SAC updates spends its time, beside the budget a 2x ratio would leave."""
    prof = r.get("update_profile")
    if not prof:
        return ""
    return (f"\n\nOne update alone (no env step; `update_profile` in the record, torch.profiler over "
            f"{prof['updates']} updates) takes {prof['update_ms']:.1f} ms: matrix products "
            f"{prof['matmul_fraction']:.0%} of it, Adam {prof['optimizer_fraction']:.0%}. At 2x SB3 a whole env step "
            f"(env, action, update) would have {r['env_step_ms_at_2x_sb3']:.1f} ms.")


def imitation_speed_section() -> str:
    path = ASSETS / "results" / "dac_airl_throughput.json"
    if not path.exists():
        return "No DAC/AIRL throughput record yet: run `python benchmarks/dac_airl_throughput.py --peers DIR`."
    r = json.loads(path.read_text())
    med, ratios, m = r["median_env_steps_per_s"], r["ratios"], r["provenance"]["machine"]
    rows = []
    for ours, peer, label in (("dacairl_dac_td3", "sb3_td3", ("dacairl DAC (TD3 + D step)", "SB3 2.9.2 TD3 (no D)")),
                              ("dacairl_airl_ppo", "imitation_airl", ("dacairl AIRL (PPO)", "imitation 1.0.1 AIRL"))):
        if ours not in med:
            continue
        key = f"{ours}_vs_{peer}"
        target = r["targets"][key]
        status = "met" if ratios[key] >= target else "**not met**"
        rows.append(f"| {label[0]} | {med[ours]:.1f} | {label[1]} | {med[peer]:.1f} | {ratios[key]:.2f}x | "
                    f"{target:g}x ({status}) |" + _share_pair(r, ours, peer))
        if ours == "dacairl_dac_td3" and "dacairl_td3" in med:
            rows.append(f"| dacairl TD3 alone (context) | {med['dacairl_td3']:.1f} | SB3 2.9.2 TD3 | {med[peer]:.1f} | "
                        f"{ratios['dacairl_td3_vs_sb3_td3']:.2f}x | - |" + _share_pair(r, "dacairl_td3", peer))
    s = r["settings"]
    return (f"BipedalWalker-v3, {_threads(s['threads'])}, median of {s['reps']} alternating runs "
            f"(`python benchmarks/dac_airl_throughput.py`, record `assets/results/dac_airl_throughput.json`; "
            f"settings in the script's docstring), measured on {m['cpu']} ({m['cores']} cores), "
            f"{r['provenance']['time_utc'][:10]}{_load_line(r)}:\n\n"
            "| ours | env-steps/s | peer | env-steps/s | ratio | target |"
            + (" share of the ceiling: ours / peer |\n|---|---|---|---|---|---|---|\n" if r.get("share_of_ceiling")
               else "\n|---|---|---|---|---|---|\n")
            + "\n".join(rows) + _ceiling_line(r))


def _share_pair(r: dict, ours: str, peer: str) -> str:
    """'ours / peer' shares of the matmul ceiling as a table cell ('' for a record without shares)."""
    shares = r.get("share_of_ceiling")
    if not shares:
        return ""
    return f" {_share(shares.get(ours))} / {_share(shares.get(peer))} |"


def _fmt(x, digits: int = 1) -> str:
    return "-" if x is None else f"{x:.{digits}f}"


def _summary(values: Iterable[float | None]) -> SeedSummary | None:
    """Mean and 95% bootstrap interval over run seeds of the finite ``values`` (None: none is finite)."""
    finite = [v for v in values if v is not None and math.isfinite(v)]
    return summarize(finite) if finite else None


def _cell(values: Iterable[float | None], digits: int = 1, unit: str = "", scale: float = 1.0) -> str:
    """A table cell over run seeds: '-94.5 [-105.8, -83.5] (4)', '-46.1 (1 seed)', '-' where unknown."""
    summary = _summary(None if v is None else scale * v for v in values)
    return "-" if summary is None else summary.format(digits, unit)


def _outcome(row: dict, key: str, terrain: str = "hardcore") -> list[float | None]:
    """``episode_outcomes``'s ``key`` of each run of a ``final_table`` row, on ``terrain``."""
    return [outcome[key] for outcome in row[f"{terrain}_outcomes_by_run"].values()]


#: The columns beside a hardcore return that tell walking from standing still and from falling.
OUTCOME_HEAD = "falls on hardcore | hardcore episode length | hardcore distance | course reached"


def _outcome_cells(row: dict) -> list[str]:
    """``OUTCOME_HEAD``'s cells of a ``final_table`` row: each over the row's runs, '-' where not recorded."""
    return [_cell(_outcome(row, "fall_rate"), 0, "%", 100.0), _cell(_outcome(row, "mean_length"), 0),
            _cell(_outcome(row, "mean_distance")), _cell(_outcome(row, "course_share"), 0, "%", 100.0)]


OUTCOME_NOTE = ("A policy that stands without walking scores about -15 to -40 on hardcore, one that falls at the "
                "first obstacle -60 to -100: the falls, the episode length (an episode without a fall runs to the "
                "time limit) and the distance tell them apart where the return cannot. Distance and course "
                "share exist only in records made since evaluations keep them ('-': not recorded); a BipedalWalker "
                "fall is read from an episode's last reward (-100) where a record predates the fall field. A cell "
                "over several run seeds gives the mean, its 95% bootstrap interval and the seed count.")


def _status(row: dict) -> str:
    """The runs cell of a ``final_table`` row: '4 seeds, finished', '1 seed, 0 finished; at 540k of 600k steps',
    and where running seeds reached different steps, each: '2 seeds, 0 finished; seed 1 at 540k, seed 2 at 480k
    of 600k steps'."""
    n = len(row["seeds"])
    if row["complete"] == n:
        return f"{_plural(n)}, finished"
    reached = row.get("steps_by_run") or {}
    at = (", ".join(f"seed {seed} at {steps // 1000}k" for seed, steps in sorted(reached.items()))
          if len({steps // 1000 for steps in reached.values()}) > 1 else f"at {row['steps'] // 1000}k")
    return f"{_plural(n)}, {row['complete']} finished; {at} of {row['target_steps'] // 1000}k steps"


def _stand_ins(experiment: str, size: str) -> list[dict]:
    """The records of ``results.STAND_INS`` that count as ``experiment``'s runs at ``size``."""
    return published.stand_in_records(experiment, size)


def _stand_in_note(twins: list[dict], experiment: str, size: str) -> str:
    """One sentence under a table: which of its rows hold runs of another experiment (``_stand_ins``), why they
    count, and the command that would train them in ``experiment``."""
    groups: dict[tuple[str, str, str, str], list[int]] = {}
    for r in twins:
        setting = ", ".join(f"{k}={v}" for k, v in _overrides(r)) or "default"
        groups.setdefault((arm_of(r), r["experiment"], setting, r["algo"]), []).append(r["seed"])
    parts = [f"the {arm} rows hold {source}'s `{setting}` runs ({'seed' if len(seeds) == 1 else 'seeds'} "
             f"{', '.join(map(str, sorted(seeds)))}; "
             f"`assets/results/{source}-{size}.jsonl`), which train exactly as {experiment}'s {ALGO_NAMES[algo]} "
             f"runs do now (the same run spec but for the experiment's name); `python -m dacairl sweep "
             f"{experiment} --size {size} --algo {algo}` would train them in {experiment}"
             for (arm, source, setting, algo), seeds in groups.items()]
    text = ("; ".join(parts) + ". A row that names a setting ran it at the project's default before "
            "(see docs/findings/).")
    return text[0].upper() + text[1:]


def results_section() -> str:
    parts = []
    twins = _stand_ins("domain-shift", "paper")
    ds = load_results("domain-shift", "paper") + twins
    ref = EXPERIMENTS["domain-shift"].paper_reference
    expert = expert_return("BipedalWalker-v3")
    if ds:
        rows = final_table(ds)  # finished and running runs in separate rows
        lines = ["**Table 1 (domain shift)**: BipedalWalker-v3, trained on normal terrain (30k expert transitions), "
                 "return on the hardcore terrain seeds; the paper after 600k steps. Finished and running runs are "
                 "separate rows; a running run shows its latest evaluation (per-seed columns need a finished run).",
                 "",
                 f"The last two columns average each run's last {LAST_EVALS} evaluations (10k steps apart), a steadier "
                 "estimate than the final one of a policy that changes every update.",
                 "",
                 "| | " + " | ".join(f"seed {s}" for s in HARDCORE_SEEDS)
                 + f" | average | normal terrain | hardcore, last {LAST_EVALS} | normal, last {LAST_EVALS} | runs |",
                 "|---|" + "---|" * (len(HARDCORE_SEEDS) + 5)]
        for algo in ("dac", "airl"):
            paper = ref["per_seed"][algo]
            lines.append(f"| paper {algo.upper()} | " + " | ".join(f"{paper[str(s)]:.1f}" for s in HARDCORE_SEEDS)
                         + f" | {ref['average'][algo]:.1f} | | | | |")
            for row in (r for r in rows if r["algo"] == algo):
                per = row["hardcore_per_seed_by_run"]
                lines.append(f"| dacairl {row['arm']} | "
                             + " | ".join(_cell(per.get(str(s), [])) for s in HARDCORE_SEEDS)
                             + f" | {_cell(row['hardcore_by_run'].values())} | {_cell(row['normal_by_run'].values())} | "
                             f"{_cell(row['hardcore_last_by_run'].values())} | "
                             f"{_cell(row['normal_last_by_run'].values())} | {_status(row)} |")
        if twins:
            lines += ["", _stand_in_note(twins, "domain-shift", "paper")]
        lines += ["", "How the same runs end their hardcore episodes (final evaluation), beside both returns. "
                  + OUTCOME_NOTE, "",
                  f"| | hardcore return | {OUTCOME_HEAD} | normal terrain | falls on normal terrain | runs |",
                  "|---|---|---|---|---|---|---|---|---|"]
        for algo in ("dac", "airl"):
            lines.append(f"| paper {algo.upper()} | {ref['average'][algo]:.1f} | | | | | | | |")
            for row in (r for r in rows if r["algo"] == algo):
                lines.append(f"| dacairl {row['arm']} | {_cell(row['hardcore_by_run'].values())} | "
                             + " | ".join(_outcome_cells(row))
                             + f" | {_cell(row['normal_by_run'].values())} | "
                             f"{_cell(_outcome(row, 'fall_rate', 'normal'), 0, '%', 100.0)} | {_status(row)} |")
        lines += ["", f"**Fig. 6 (sample efficiency)**, the same runs on normal terrain: first evaluation at or above "
                      f"{REACHED_SHARE:.0%} of the expert ({REACHED_SHARE * expert:.1f}) and at or above 280:", "",
                  f"| | seed | steps to {REACHED_SHARE:.0%} of expert | steps to 280 | latest return |",
                  "|---|---|---|---|---|"]
        today_first = lambda r: bool(compat.rules_label(compat.record_rules(r)))  # noqa: E731
        for r in sorted(ds, key=lambda r: (r["algo"], today_first(r), r["seed"])):
            def at(t, r=r):
                v = steps_to(r, t)
                return f"{v:,}" if v is not None else f"not within {r['steps']:,}"
            lines.append(f"| dacairl {arm_of(r)} | {r['seed']} | {at(REACHED_SHARE * expert)} | {at(280)} "
                         f"| {_fmt((r.get('final_eval') or {}).get('mean'))} |")
        parts.append("\n".join(lines))
    for name, block in (("augmentation-hardcore", table2_block),
                        ("augmentation-normal", lambda records, size: fig8_block(records, expert, size)),
                        ("alpha-sweep", fig10_block), ("reward-transfer", transfer_block)):
        for size in ("paper", "lab"):  # each published size in its own block, which names its budget
            if load_results(name, size):
                parts.append(block(load_results(name, size), size))
    sanity = load_results("sanity", "paper")
    if sanity:
        lines = [f"**Fig. 2 (sanity)**: 50k expert transitions; target {REACHED_SHARE:.0%} of the shipped expert.", "",
                 "| env | algorithm | final return | % of expert | runs |", "|---|---|---|---|---|"]
        for row in final_table(sanity):
            lines.append(f"| {row['env_id']} | {row['arm']} | {_cell(row['normal_by_run'].values())} | "
                         f"{_cell(row['normal_by_run'].values(), 0, '%', 100 / expert_return(row['env_id']))} | "
                         f"{_status(row)} |")
        parts.append("\n".join(lines))
    for name, res in load_pipeline_results().items():
        c = res["config"]
        table = (published.RESULTS_DIR / "pipelines" / name / "comparison.txt").read_text().rstrip()
        parts.append(f"**A one-off DAC-AIRL pipeline run** (`assets/results/pipelines/{name}/`, below the paper's "
                     f"budgets): {c['env_id']}, {c['expert_size']:,} -> {c['augmented_size']:,} transitions, DAC "
                     f"{c['dac_steps']:,} steps, each AIRL {c['airl_steps']:,} steps, seed {c['seed']}; made with "
                     f"`python -m dacairl pipeline --env {c['env_id']} --expert-size {c['expert_size']} "
                     f"--augmented-size {c['augmented_size']} --dac-steps {c['dac_steps']} --airl-steps "
                     f"{c['airl_steps']} --eval-every {c['eval_every']} --seed {c['seed']} --out DIR`, then "
                     f"`python -m dacairl results publish DIR`. Final policies; the last column reads the "
                     f"training-time evaluations:\n\n```\n{table}\n```")
    if not parts:
        return "No published results yet: `python -m dacairl sweep ...` then `python -m dacairl results publish SWEEP`."
    return "\n\n".join(parts)


#: The order of reward-transfer's arms in its table: the two learned rewards, then the ceiling.
TRANSFER_ORDER = ("airl-g", "dac-d", "env")


def transfer_block(records: list[dict], size: str = "paper") -> str:
    """Reward transfer (beyond the paper): a fresh PPO policy per reward, trained and evaluated on hardcore terrain."""
    rows = sorted(final_table(records), key=lambda row: (TRANSFER_ORDER.index(row["algo"])
                                                         if row["algo"] in TRANSFER_ORDER else len(TRANSFER_ORDER),
                                                         row["complete"] < len(row["seeds"])))
    lines = [f"**Reward transfer** (beyond the paper: AIRL's own claim, Fu et al. 2018; `--size {size}`): "
             f"BipedalWalker-v3, a fresh PPO policy trained on hardcore terrain for {_budget(records)} on one reward "
             "each (AIRL's g learned on normal terrain, DAC's discriminator learned there, the environment's reward "
             "as the ceiling), evaluated with the true return on the hardcore terrain seeds "
             f"{', '.join(map(str, HARDCORE_SEEDS))}. A running run shows its latest evaluation. " + OUTCOME_NOTE, "",
             f"| reward | hardcore return | hardcore, last {LAST_EVALS} | {OUTCOME_HEAD} | runs |",
             "|---|---|---|---|---|---|---|---|"]
    for row in rows:
        lines.append(f"| {row['arm']} | {_cell(row['hardcore_by_run'].values())} | "
                     f"{_cell(row['hardcore_last_by_run'].values())} | " + " | ".join(_outcome_cells(row))
                     + f" | {_status(row)} |")
    return "\n".join(lines)


def _pipeline_row_lists(records: list[dict]) -> dict[tuple[int, int], dict[str, list[dict]]]:
    """``final_table`` rows of DAC-AIRL pipeline records of one rule set: (n, m) -> arm algo -> its rows, the
    finished runs' row first, then the running runs' (``final_table`` never mixes the two)."""
    out: dict[tuple[int, int], dict[str, list[dict]]] = {}
    for row in final_table(records):
        if row["augmentation"] is not None:
            out.setdefault(row["augmentation"], {}).setdefault(row["algo"], []).append(row)
    return out


def _pipeline_rows(records: list[dict]) -> dict[tuple[int, int], dict[str, dict]]:
    """One row per (n, m) and arm: its finished runs' where any has finished (a seed still training must not
    stand in for one that finished), else its running runs' latest evaluations."""
    return {pair: {algo: rows[0] for algo, rows in arms.items()}
            for pair, arms in _pipeline_row_lists(records).items()}


def _by_rule_set(records: list[dict]) -> list[tuple[tuple, list[dict]]]:
    """Pipeline records split by their pipeline's pinned settings (``compat.rule_set``), today's first: the
    arms of two rule sets never share a row or a verdict (DAC-AIRL of one trained on the other's DAC)."""
    groups: dict[tuple, list[dict]] = {}
    for r in records:
        groups.setdefault(compat.rule_set(r), []).append(r)
    return sorted(groups.items(), key=lambda g: (len(compat.rules_label(g[0])), g[0]))


def _settings(rules: tuple) -> str:
    """The settings cell of a rule set: each pinned setting held at the project's default before, or 'defaults'."""
    return ", ".join(compat.rules_label(rules)) or "defaults"


#: What the settings column of the augmentation tables says.
SETTINGS_NOTE = ("'settings' names each setting a row's pipelines hold at the project's default before (policy "
                 "action in s_a: the critics' target takes the actor's action in the absorbing state; s_a rows in "
                 "the actor loss; DAC loss 0.5 x BCE: the mean instead of the sum of the discriminator's two BCE "
                 "terms; AIRL reward f - log pi: entropy weight 1.0 instead of 0.1); 'defaults': none.")


def _of(records: list[dict], pair: tuple[int, int]) -> list[dict]:
    """The records of the pipelines of (n, m) ``pair``."""
    return [r for r in records if augmentation_of(r) == pair]


def _pipeline_status(records: list[dict]) -> str:
    """Run status of the pipelines of one n -> m: how many seeds, how many finished (every arm's record
    complete), and for each other seed its latest arm and the steps it reached."""
    by_seed: dict[int, dict[str, dict]] = {}
    for r in records:
        by_seed.setdefault(r["seed"], {})[r["algo"]] = r
    n = len(by_seed)
    running = []
    for seed, arms in sorted(by_seed.items()):
        if all(arms.get(a, {}).get("complete", False) for a in PIPELINE_ARMS):
            continue
        latest = arms[max(arms, key=PIPELINE_ARMS.index)]
        running.append(f"seed {seed} {ALGO_NAMES[latest['algo']]} at {latest['steps'] // 1000}k of "
                       f"{latest['target_steps'] // 1000}k")
    text = _plural(n)
    return text + (f", {n - len(running)} finished; " + ", ".join(running) if running else ", finished")


def _pipeline_budget(records: list[dict], size: str) -> str:
    """'`--size lab`: DAC 100k steps, each AIRL run 600k (the paper: 600k each; ...)', from the records."""
    dac = max((r["target_steps"] for r in records if r["algo"] == "dac"), default=None)
    airl = max((r["target_steps"] for r in records if r["algo"] != "dac"), default=None)

    def k(n):
        return "?" if n is None else f"{n // 1000}k"

    text = f"`--size {size}`: DAC {k(dac)} steps, each AIRL run {k(airl)}"
    if (dac, airl) != (600_000, 600_000):
        text += " (the paper: 600k each; a reduced-budget stand-in)"
    rules = {compat.rule_set(r) for r in records if r["algo"] == "dac"}
    if len(rules) > 1:
        text += "; DAC runs of " + _plural(len(rules), "rule set") + " (pinned settings)"
    elif rules:
        dac = {p.name for p in compat.PINS if "dac" in p.algos}  # the others' labels name their algorithm
        rules = rules.pop()
        labels = compat.rules_label([(k, v) for k, v in rules if k in dac])
        parts = [f"DAC with {', '.join(labels)}"] if labels else []
        parts += compat.rules_label([(k, v) for k, v in rules if k not in dac])
        if parts:
            text += f"; {'; '.join(parts)} (the project's defaults before; see docs/findings/)"
    return text


def table2_block(records: list[dict], size: str = "paper") -> str:
    """The Table 2 block: the paper's DAC-AIRL and AIRL-only hardcore averages per n -> m beside this
    project's (and its DAC arm's), from ``augmentation-hardcore`` records of one size; one row per scale and
    rule set (today's first)."""
    ref = EXPERIMENTS["augmentation-hardcore"].paper_reference
    groups = [(rules, recs, _pipeline_rows(recs)) for rules, recs in _by_rule_set(records)]
    lines = ["**Table 2 (augmentation, domain shift)**: BipedalWalker-v3, trained on normal terrain; DAC-AIRL = "
             "AIRL on n expert transitions augmented to m by DAC's rollouts, AIRL-only = AIRL on the n alone, the "
             "same steps; average return on the hardcore terrain seeds 42, 1126, 1140, 37 (the paper after 600k "
             f"steps), {_pipeline_budget(records, size)}. A cell holds the finished runs of its arm, or, while none "
             "has finished, the latest evaluation of those still training (the runs column names them). "
             "Pipelines of the same n share their DAC and AIRL-only runs (the same data, settings and seed "
             "train the same run; the sweep copies them). " + SETTINGS_NOTE, "",
             "| n -> m | settings | paper DAC-AIRL | paper AIRL-only | dacairl DAC-AIRL | dacairl AIRL-only | "
             "dacairl DAC | runs |",
             "|---|---|---|---|---|---|---|---|"]
    every = {pair for _, _, rows in groups for pair in rows}
    # the paper's scales first (also those not run yet), then any other scale the records hold
    for pair in list(AUGMENTATIONS_HARDCORE) + sorted(every - set(AUGMENTATIONS_HARDCORE)):
        label = augmentation_label(*pair)
        paper = [_fmt(ref["per_augmentation"][algo].get(label)) for algo in ("dac-airl", "airl-only")]
        held = [(rules, recs, rows[pair]) for rules, recs, rows in groups if pair in rows]
        if not held:
            lines.append(f"| {label.replace('->', ' -> ')} | - | " + " | ".join(paper) + " | - | - | - | not run |")
        for rules, recs, arms in held:
            mine = [_cell(arms[algo]["hardcore_by_run"].values()) if algo in arms else "-"
                    for algo in ("dac-airl", "airl-only", "dac")]
            lines.append(f"| {label.replace('->', ' -> ')} | {_settings(rules)} | " + " | ".join(paper + mine)
                         + f" | {_pipeline_status(_of(recs, pair))} |")
    # one average row per rule set (one with '-' when nothing is run): the mean of the paper's scales' means
    for settings, rows in [(_settings(rules), rows) for rules, _, rows in groups] or [("-", {})]:
        avg = {}
        for algo in ("dac-airl", "airl-only"):
            means = [rows.get(pair, {}).get(algo, {}).get("hardcore_mean") for pair in AUGMENTATIONS_HARDCORE]
            avg[algo] = None if None in means else sum(means) / len(means)
        lines.append(f"| average | {settings} | {ref['average']['dac-airl']:.1f} | {ref['average']['airl-only']:.1f} | "
                     f"{_fmt(avg['dac-airl'])} | {_fmt(avg['airl-only'])} | | |")
    if every:
        lines += ["", "The average is the mean of the three scales' means. How each arm ends its hardcore episodes "
                  "(final evaluation), beside its normal-terrain return. " + OUTCOME_NOTE, "",
                  f"| n -> m | settings | arm | hardcore return | {OUTCOME_HEAD} | normal terrain | runs |",
                  "|---|---|---|---|---|---|---|---|---|---|"]
        row_lists = [(rules, _pipeline_row_lists(recs)) for rules, recs, _ in groups]
        for pair in sorted(every):
            for rules, lists in row_lists:
                arms = lists.get(pair, {})
                for row in (row for algo in PIPELINE_ARMS for row in arms.get(algo, [])):
                    algo = row["algo"]
                    lines.append(f"| {augmentation_label(*pair).replace('->', ' -> ')} | {_settings(rules)} | "
                                 f"{ALGO_NAMES[algo]} | {_cell(row['hardcore_by_run'].values())} | "
                                 + " | ".join(_outcome_cells(row))
                                 + f" | {_cell(row['normal_by_run'].values())} | {_status(row)} |")
    return "\n".join(lines)


def fig8_block(records: list[dict], expert: float, size: str = "paper") -> str:
    """The Fig. 8 block: final normal-terrain return of DAC, DAC-AIRL and AIRL-only per n -> m and rule set, and
    per seed when DAC-AIRL and AIRL-only first reached 90% of the expert, from ``augmentation-normal`` records."""
    def reached(recs: list[dict], algo: str, pair: tuple[int, int]) -> str:
        recs = sorted((r for r in _of(recs, pair) if r["algo"] == algo), key=lambda r: r["seed"])
        return ", ".join(f"{v:,}" if (v := steps_to(r, REACHED_SHARE * expert)) is not None
                         else f"not within {r['steps']:,}" for r in recs) or "-"

    groups = [(rules, recs, _pipeline_rows(recs)) for rules, recs in _by_rule_set(records)]
    lines = [f"**Fig. 8 (augmentation, normal terrain)**: BipedalWalker-v3, DAC, DAC-AIRL and AIRL-only (as in "
             f"Table 2) at the augmentation scales of Fig. 8 (the paper shows curves only): final normal-terrain "
             f"return, and per seed the first evaluation at or above {REACHED_SHARE:.0%} of the expert "
             f"({REACHED_SHARE * expert:.1f}); {_pipeline_budget(records, size)}. " + SETTINGS_NOTE, "",
             f"| n -> m | settings | DAC | DAC-AIRL | AIRL-only | DAC-AIRL steps to {REACHED_SHARE:.0%} | "
             f"AIRL-only steps to {REACHED_SHARE:.0%} | runs |",
             "|---|---|---|---|---|---|---|---|"]
    for pair in sorted({pair for _, _, rows in groups for pair in rows}):
        for rules, recs, rows in groups:
            if pair not in rows:
                continue
            arms = rows[pair]
            cells = [_cell(arms[a]["normal_by_run"].values()) if a in arms else "-"
                     for a in ("dac", "dac-airl", "airl-only")]
            cells += [reached(recs, "dac-airl", pair), reached(recs, "airl-only", pair),
                      _pipeline_status(_of(recs, pair))]
            lines.append(f"| {augmentation_label(*pair).replace('->', ' -> ')} | {_settings(rules)} | "
                         + " | ".join(cells) + " |")
    return "\n".join(lines)


def fig10_block(records: list[dict], size: str) -> str:
    """The Fig. 10 block: DAC-regulated AIRL's hardcore and normal returns per alpha, from ``alpha-sweep``
    records of one size (the budget is named: lab runs are far shorter than the paper's)."""
    rows = [row for row in final_table(records) if row["algo"] == "mixed"]
    budget = max(row["target_steps"] for row in rows)
    by_seed = any(len(row["seeds"]) > 1 for row in rows)  # a mean of two runs hides how far apart they are
    lines = [f"**Fig. 10 (alpha sweep)**: DAC-regulated AIRL (SAC learner), policy loss alpha L_DAC + (1 - alpha) "
             f"L_AIRL, BipedalWalker-v3 trained on normal terrain (30k expert transitions), `--size {size}`: "
             f"{budget // 1000}k steps per run"
             + (" (the paper: 600k; a reduced-budget stand-in)" if size != "paper" else "")
             + f". The paper: after a large early fluctuation the hardcore return settles near -40. 'Last "
             f"{LAST_EVALS}' averages each run's last {LAST_EVALS} evaluations; 'settings' names each setting "
             "the row's runs hold at the project's default before (policy action in s_a: the critics' target "
             "takes the actor's action in the absorbing state, the DAC paper's rule; s_a rows in the actor loss; "
             "DAC loss 0.5 x BCE: the mean instead of the sum of the discriminator's two BCE terms); "
             "'defaults': none." + (" Columns 3-10 average the row's seeds; 'per seed' gives each run's final "
                                   "evaluations." if by_seed else ""), "",
             f"| alpha | settings | hardcore | hardcore, last {LAST_EVALS} | {OUTCOME_HEAD} | normal terrain | "
             f"normal, last {LAST_EVALS} |" + (" per seed: hardcore / normal |" if by_seed else "") + " runs |",
             "|---|---|---|---|---|---|---|---|---|---|" + ("---|" if by_seed else "") + "---|"]
    for row in rows:
        per_run = "; ".join(f"s{seed} {_fmt(row['hardcore_by_run'][seed])} / {_fmt(row['normal_by_run'][seed])}"
                            for seed in row["seeds"])
        settings = ", ".join(compat.rules_label(row["rules"])) or "defaults"
        lines.append(f"| {row['alpha']:g} | {settings} | {_cell(row['hardcore_by_run'].values())} | "
                     f"{_cell(row['hardcore_last_by_run'].values())} | " + " | ".join(_outcome_cells(row)) + " | "
                     f"{_cell(row['normal_by_run'].values())} | {_cell(row['normal_last_by_run'].values())} |"
                     + (f" {per_run} |" if by_seed else "") + f" {_status(row)} |")
    return "\n".join(lines + ["", OUTCOME_NOTE + " The outcome columns read each run's final evaluation (a run "
                                                "still training: its latest one)."])


# ------------------------------------------------------------------------------------------------
# The paper's claims and their verdicts
# ------------------------------------------------------------------------------------------------

REPRODUCED, PARTIAL, NOT_REPRODUCED = "reproduced", "partial", "not reproduced"
LAB_SIZE_ONLY, NOT_YET_RUN = "lab size only", "not yet run"
#: Fig. 10's "near -40": a mean hardcore return at or above this counts as settling there.
FIG10_HARDCORE_BAR = -50.0
#: The hardcore return Fig. 10's curves settle at, placed against this project's interval.
FIG10_PAPER = -40.0
#: AIRL-PPO at the expert on normal terrain (beyond the paper): a run's final normal-terrain return and the mean
#: of its last ``LAST_EVALS`` evaluations must reach these, in ``AIRL_TARGET_SEEDS[0]`` of ``AIRL_TARGET_SEEDS[1]``
#: seeds of one setting.
AIRL_TARGET_FINAL, AIRL_TARGET_LAST = 280.0, 250.0
AIRL_TARGET_SEEDS = (3, 4)


@dataclass(frozen=True)
class Verdict:
    """What a claim's rule makes of one size's records: this project's number, in words, and the verdict."""

    ours: str
    """This project's number, with its seeds and steps."""
    verdict: str
    """REPRODUCED, PARTIAL or NOT_REPRODUCED."""


@dataclass(frozen=True)
class Claim:
    """One claim of the paper, the experiments whose records test it, and the rule that decides it."""

    paper: str
    """Where the paper makes the claim."""
    claim: str
    """The claim, in words."""
    paper_number: str
    """What the paper prints (or shows) for it."""
    experiments: tuple[str, ...]
    """Experiments whose published records the rule reads (their records pooled)."""
    rule: str
    """How the verdict is decided, in words (printed under the table)."""
    judge: Callable[[list[dict]], Verdict | None]
    """The rule in code: the records of one size -> a verdict (None: no finished run to judge)."""
    decided_by: str
    """What the verdict rests on (return, falls, distance, steps), printed beside it."""
    algos: tuple[str, ...] | None = None
    """Only these algorithms' records of ``experiments`` go to the rule (None: all)."""
    stand_ins: bool = False
    """The runs of ``results.STAND_INS`` that train exactly as runs of ``experiments`` go to the rule as theirs."""
    compares: tuple[str, ...] = ()
    """Pinned settings (``compat.Pin.name``) whose values the rule compares itself: runs that differ there are
    judged together, not as runs of two rule sets."""


def _finished(records: Iterable[dict]) -> list[dict]:
    return [r for r in records if r.get("complete", True)]


def _mean_of(records: Iterable[dict], key: str) -> float | None:
    values = [(r.get(key) or {}).get("mean") for r in records]
    values = [v for v in values if v is not None and math.isfinite(v)]
    return sum(values) / len(values) if values else None


def _k(steps: int) -> str:
    return f"{steps // 1000}k"


def _budget(records: Iterable[dict]) -> str:
    """'600k steps' (or '100k-600k steps' where the runs' budgets differ)."""
    budgets = sorted({(r.get("target_steps") or r["steps"]) // 1000 for r in records})
    return "-".join(f"{k}k" for k in dict.fromkeys((budgets[0], budgets[-1]))) + " steps"


def judge_sanity(records: list[dict], expert: Callable[[str], float] = expert_return) -> Verdict | None:
    """Fig. 2: both algorithms reach REACHED_SHARE of the expert's return on both MuJoCo tasks."""
    finished = _finished(records)
    if not finished:
        return None
    envs, algos = EXPERIMENTS["sanity"].envs, [algo for algo, _ in EXPERIMENTS["sanity"].algos]
    shares, parts = [], []
    for env_id in envs:
        cells = []
        for algo in algos:
            done = [r for r in finished if r["env_id"] == env_id and r["algo"] == algo]
            if done:
                share = _mean_of(done, "final_eval") / expert(env_id)
                shares.append(share)
                cell = _cell([(r.get("final_eval") or {}).get("mean") for r in done], 0, "%", 100 / expert(env_id))
                cells.append(f"{ALGO_NAMES[algo]} {cell} at {_budget(done)}")
                continue
            running = [r for r in records if r["env_id"] == env_id and r["algo"] == algo]
            cells.append(f"{ALGO_NAMES[algo]} not finished" + "".join(
                f" (at {_k(r['steps'])} of {_k(r['target_steps'])}: {_mean_of([r], 'final_eval') / expert(env_id):.0%})"
                for r in running[:1]))
        parts.append(f"{env_id}: " + ", ".join(cells))
    text = "; ".join(parts) + " of the expert's return"
    if any(share < REACHED_SHARE for share in shares):
        return Verdict(text, NOT_REPRODUCED)
    return Verdict(text, REPRODUCED if len(shares) == len(envs) * len(algos) else PARTIAL)


def _steps_list(records: list[dict], threshold: float) -> list[float]:
    return [float(s) if (s := steps_to(r, threshold)) is not None else math.inf
            for r in sorted(records, key=lambda r: r["seed"])]


def judge_sample_efficiency(records: list[dict], expert: Callable[[str], float] = expert_return) -> Verdict | None:
    """Fig. 6: DAC reaches the expert's return in fewer steps than AIRL."""
    finished = _finished(records)
    dac = [r for r in finished if r["algo"] == "dac"]
    airl = [r for r in finished if r["algo"] == "airl"]
    if not dac or not airl:
        return None
    threshold = REACHED_SHARE * expert(dac[0]["env_id"])
    steps = {"DAC": _steps_list(dac, threshold), "AIRL": _steps_list(airl, threshold)}
    text = f"steps to {REACHED_SHARE:.0%} of the expert ({threshold:.1f}), per seed: " + "; ".join(
        f"{name} " + ", ".join("never" if math.isinf(s) else _k(int(s)) for s in values) + f" ({_plural(len(values))})"
        for name, values in steps.items()) + f"; {_budget(dac + airl)}"
    if max(steps["DAC"]) < min(steps["AIRL"]):
        return Verdict(text, REPRODUCED)
    if statistics.median(steps["DAC"]) < statistics.median(steps["AIRL"]):
        return Verdict(text, PARTIAL)
    return Verdict(text, NOT_REPRODUCED)


def _walking(records: list[dict], expert: Callable[[str], float]) -> int:
    """How many of ``records`` end walking on normal terrain: a final return of REACHED_SHARE of the expert."""
    return sum(((r.get("final_eval") or {}).get("mean") or -math.inf) >= REACHED_SHARE * expert(r["env_id"])
               for r in records)


def _falls(records: Iterable[dict], key: str = "final_hardcore_eval") -> str:
    """'falls 100% [..] (4)' of ``records``' final evaluation ``key`` ('falls not recorded' where none says)."""
    cell = _cell([episode_outcomes(r.get(key), r["env_id"])["fall_rate"] for r in records], 0, "%", 100.0)
    return "falls not recorded" if cell == "-" else f"falls {cell}"


def _returns(records: Iterable[dict], key: str) -> SeedSummary | None:
    return _summary((r.get(key) or {}).get("mean") for r in records)


def _difference(a: list[dict], b: list[dict], key: str, paired: bool = False) -> Difference:
    """Mean final ``key`` return of runs ``a`` minus that of runs ``b``, with its interval (``stats.difference``);
    ``paired``: ``a[i]`` and ``b[i]`` are one seed's two arms."""
    def value(r: dict) -> float | None:
        v = (r.get(key) or {}).get("mean")
        return v if v is not None and math.isfinite(v) else None

    if paired:  # a seed whose either arm lacks the value leaves both out, so the pairs stay aligned
        pairs = [(x, y) for x, y in zip(map(value, a), map(value, b)) if x is not None and y is not None]
        return difference([x for x, _ in pairs], [y for _, y in pairs], paired=True)
    return difference([v for v in map(value, a) if v is not None], [v for v in map(value, b) if v is not None])


def _above_zero(gap: Difference) -> bool:
    """Whether the seeds tell "above" apart from a tie: the difference's 95% interval lies above 0 (an interval
    needs 2 seeds, or 2 pairs). A mean above with an interval that holds 0 makes a claim of "beats" partial."""
    return gap.low is not None and gap.low > 0


def judge_domain_shift(records: list[dict], expert: Callable[[str], float] = expert_return) -> Verdict | None:
    """Table 1: AIRL's mean hardcore return is above DAC's, and AIRL walks on normal terrain."""
    finished = _finished(records)
    dac = [r for r in finished if r["algo"] == "dac"]
    airl = [r for r in finished if r["algo"] == "airl"]
    if not dac or not airl:
        return None
    ref = EXPERIMENTS["domain-shift"].paper_reference["average"]
    parts = []
    for name, runs in (("AIRL", airl), ("DAC", dac)):
        summary = _returns(runs, "final_hardcore_eval")
        parts.append(f"{name} {summary} ({summary.versus(ref[name.lower()])}; {_falls(runs)}; walks on normal "
                     f"terrain in {_walking(runs, expert)} of {_plural(len(runs))})")
    margin = _difference(airl, dac, "final_hardcore_eval")
    # the difference and its interval are printed: "above" by a hair reads the same as by 20 in the verdict alone
    text = "hardcore return " + ", ".join(parts) + f"; AIRL's mean minus DAC's {margin}; {_budget(dac + airl)}"
    if margin.mean <= 0:
        return Verdict(text, NOT_REPRODUCED)
    walks = 2 * _walking(airl, expert) >= len(airl)
    return Verdict(text, REPRODUCED if walks and _above_zero(margin) else PARTIAL)


def judge_reward_transfer(records: list[dict]) -> Verdict | None:
    """Beyond the paper: PPO trained on AIRL's g in hardcore terrain ends with a higher mean hardcore return than
    PPO trained on DAC's D (the env reward's runs are shown as the ceiling)."""
    finished = _finished(records)
    arms = {arm: [r for r in finished if r["algo"] == arm] for arm in TRANSFER_ORDER}
    if not finished:
        return None
    names = {"airl-g": "on g", "dac-d": "on D", "env": "on the env reward"}
    text = "hardcore return of PPO " + ", ".join(
        f"{names[arm]} {_returns(runs, 'final_hardcore_eval')} ({_falls(runs)})" for arm, runs in arms.items() if runs)
    missing = [names[arm] for arm in ("airl-g", "dac-d") if not arms[arm]]
    if missing:
        return Verdict(f"{text}; {_budget(finished)}; no finished run {' or '.join(missing)} yet", NOT_YET_RUN)
    gap = _difference(arms["airl-g"], arms["dac-d"], "final_hardcore_eval")
    return Verdict(f"{text}; g's mean minus D's {gap}; {_budget(finished)}",
                   NOT_REPRODUCED if gap.mean <= 0 else REPRODUCED if _above_zero(gap) else PARTIAL)


def _paired(records: list[dict], pair: tuple[int, int]) -> list[dict[str, dict]]:
    """{arm: record} of DAC-AIRL and AIRL-only for each seed where both finished at ``pair``."""
    arms: dict[int, dict[str, dict]] = {}
    for r in _finished(records):
        if augmentation_of(r) == pair and r["algo"] in ("dac-airl", "airl-only"):
            arms.setdefault(r["seed"], {})[r["algo"]] = r
    return [a for a in arms.values() if len(a) == 2]


def _judge_augmentation(records: list[dict], scales: tuple[tuple[int, int], ...], key: str,
                        paper: dict[str, dict[str, float]] | None = None) -> Verdict | None:
    """DAC-AIRL above AIRL-only at every scale of ``scales`` (mean ``key`` over seeds where both finished);
    ``paper``: the paper's number per arm and n -> m, placed against this project's interval."""
    # the verdict rests on one rule set: today's if any of its pipelines finished, else the first that did
    for rules, group in _by_rule_set(records):
        done = {pair: both for pair in scales if (both := _paired(group, pair))}
        if done:
            break
    else:
        return None
    parts, above, told_apart = [], [], []
    for pair, both in done.items():
        label = augmentation_label(*pair)
        summaries = {arm: _returns((a[arm] for a in both), key) for arm in ("dac-airl", "airl-only")}
        above.append(summaries["dac-airl"].mean > summaries["airl-only"].mean)
        gap = _difference([a["dac-airl"] for a in both], [a["airl-only"] for a in both], key, paired=True)
        told_apart.append(_above_zero(gap))
        text = f"{label} {summaries['dac-airl']} vs {summaries['airl-only']}, per-seed difference {gap}"
        if paper is not None:
            text += " (" + "; ".join(
                f"{ALGO_NAMES[arm]} {summaries[arm].versus(paper[arm][label])}, "
                f"{_falls(a[arm] for a in both)}" for arm in summaries if label in paper[arm]) + ")"
        parts.append(text)
    text = "DAC-AIRL vs AIRL-only: " + "; ".join(parts)
    if compat.rules_label(rules):
        text += f"; pipelines with {_settings(rules)} (the project's defaults before)"
    missing = [augmentation_label(*pair) for pair in scales if pair not in done]
    text += (f"; not run: {', '.join(missing)}" if missing else "") + f"; {_budget(_finished(group))}"
    if not all(above):
        return Verdict(text, NOT_REPRODUCED)
    return Verdict(text, REPRODUCED if not missing and all(told_apart) else PARTIAL)


def judge_augmentation_normal(records: list[dict]) -> Verdict | None:
    """Fig. 8: DAC-AIRL ends above AIRL-only on normal terrain at every scale."""
    return _judge_augmentation(records, AUGMENTATIONS_NORMAL, "final_eval")


def judge_augmentation_hardcore(records: list[dict]) -> Verdict | None:
    """Table 2: DAC-AIRL ends above AIRL-only on the hardcore seeds at every scale."""
    return _judge_augmentation(records, AUGMENTATIONS_HARDCORE, "final_hardcore_eval",
                               EXPERIMENTS["augmentation-hardcore"].paper_reference["per_augmentation"])


def judge_alpha_sweep(records: list[dict], expert: Callable[[str], float] = expert_return) -> Verdict | None:
    """Fig. 10: some 0 < alpha < 1 walks on normal terrain and settles near -40 on hardcore."""
    rows = [row for row in final_table(_finished(records))
            if row["algo"] == "mixed" and 0.0 < row["alpha"] < 1.0 and row["hardcore_last"] is not None]
    if not rows:
        return None
    walk = REACHED_SHARE * expert(rows[0]["env_id"])
    walking = [row for row in rows if (row["normal_last"] or -math.inf) >= walk]

    def describe(row: dict) -> str:
        hardcore = _summary(row["hardcore_last_by_run"].values())
        falls = _cell(_outcome(row, "fall_rate"), 0, "%", 100.0)
        return (f"alpha {row['alpha']:g}: hardcore {hardcore}, normal {_cell(row['normal_last_by_run'].values())} "
                f"(means of the last {LAST_EVALS} evaluations, {_k(row['target_steps'])} steps; "
                f"{hardcore.versus(FIG10_PAPER)}; final hardcore "
                + ("falls not recorded" if falls == "-" else f"falls {falls}") + ")")

    # an alpha of the sweep with no finished run could still meet the bar: no 'not reproduced' until each has one
    pending = [a for a in ALPHAS if 0.0 < a < 1.0 and a not in {row["alpha"] for row in rows}]
    short_of_it = PARTIAL if pending else NOT_REPRODUCED
    to_come = f"; alpha {', '.join(f'{a:g}' for a in pending)} not finished yet" if pending else ""
    if not walking:
        best = max(rows, key=lambda row: row["normal_last"] or -math.inf)
        return Verdict(f"no 0 < alpha < 1 walks (normal terrain at least {walk:.1f}); the closest, "
                       + describe(best) + to_come, short_of_it)
    best = max(walking, key=lambda row: row["hardcore_last"])
    if best["hardcore_last"] >= FIG10_HARDCORE_BAR:
        return Verdict("best walking 0 < alpha < 1, " + describe(best), REPRODUCED)
    return Verdict("best walking 0 < alpha < 1, " + describe(best) + to_come, short_of_it)


def _overrides(record: dict) -> tuple:
    """The overrides of the record's spec (() for none)."""
    return tuple((k, tuple(v) if isinstance(v, list) else v)  # JSON lists (hidden sizes) as tuples: hashable
                 for k, v in (record.get("spec") or {}).get("overrides") or [])


def _setting(record: dict) -> tuple:
    """The run's setting, by key: its spec's overrides, and each pinned setting (``compat.record_rules``) they
    leave out at the value the run had where that is not today's (domain-shift's AIRL rows and airl-tuning's
    variants without an entropy weight ran ``entropy_weight=1.0``, the default before it was pinned)."""
    given = dict(_overrides(record))
    pins = {p.key: p for p in compat.PINS}
    given.update((k, v) for k, v in compat.record_rules(record) if k not in given and v != pins[k].now)
    return tuple(sorted(given.items(), key=lambda kv: kv[0]))


def _setting_rank(setting: tuple) -> int:
    """0: today's defaults (nothing but pins at their value now), 1: the defaults before (pins at their value
    before), 2: any other setting."""
    pins = {p.key: p for p in compat.PINS}
    if all(k in pins and v == pins[k].now for k, v in setting):
        return 0
    return 1 if all(k in pins and v == pins[k].before for k, v in setting) else 2


def _setting_name(setting: tuple) -> str:
    """'entropy_weight=0.1 (today's default)', 'entropy_weight=1.0 (the default before)', or the settings."""
    text = ", ".join(f"{k}={v}" for k, v in setting) or "default"
    rank = _setting_rank(setting)
    if rank == 0 and setting:
        return text + " (today's default)"
    return text + (" (the default before)" if rank == 1 else "")


def _seeds_verdict(hits: int, seeds: int) -> str:
    """``AIRL_TARGET_SEEDS``'s rule for one setting that meets its target in ``hits`` of ``seeds`` finished seeds:
    reproduced with enough hits, partial while the seeds not run yet could still make it, else not reproduced."""
    need, of = AIRL_TARGET_SEEDS
    if hits >= need:
        return REPRODUCED
    return PARTIAL if hits > 0 and hits + max(of - seeds, 0) >= need else NOT_REPRODUCED


def _strongest(text: str, verdicts: Iterable[str]) -> Verdict | None:
    """The best of the settings' ``verdicts`` (reproduced, then partial, then not reproduced) with ``text``; None
    for no verdict."""
    verdicts = set(verdicts)
    return next((Verdict(text, v) for v in (REPRODUCED, PARTIAL, NOT_REPRODUCED) if v in verdicts), None)


def judge_airl_tuning(records: list[dict]) -> Verdict | None:
    """Beyond the paper: some AIRL-PPO setting ends at the expert's return on normal terrain in most seeds.

    A run meets the target when its final normal-terrain return is at least ``AIRL_TARGET_FINAL`` and the mean
    of its last ``LAST_EVALS`` evaluations at least ``AIRL_TARGET_LAST``; the runs group by their setting
    (``_setting``: the overrides and the entropy weight they ran with), domain-shift's AIRL rows being the
    default before's. None until an ``airl-tuning`` run has finished."""
    finished = [r for r in _finished(records) if r["algo"] == "airl"]
    if not any(r.get("experiment") == "airl-tuning" for r in finished):
        return None
    settings: dict[tuple, list[dict]] = {}
    for r in finished:
        settings.setdefault(_setting(r), []).append(r)
    parts, verdicts = [], []
    for setting, runs in sorted(settings.items(), key=lambda item: (_setting_rank(item[0]), repr(item[0]))):
        hits = sum((r.get("final_eval") or {}).get("mean", -math.inf) >= AIRL_TARGET_FINAL
                   and (published._last_evals(r, "eval/return_mean") or -math.inf) >= AIRL_TARGET_LAST
                   for r in runs)
        parts.append(f"{_setting_name(setting)}: {hits} of {_plural(len(runs))} at the target (final "
                     f"{_returns(runs, 'final_eval')}, last {LAST_EVALS} "
                     f"{_summary(published._last_evals(r, 'eval/return_mean') for r in runs)})")
        verdicts.append(_seeds_verdict(hits, len(runs)))
    return _strongest("; ".join(parts) + f"; {_budget(finished)}", verdicts)


def airl_tuning_section() -> str:
    """One row per AIRL-PPO run at the paper's budget: domain-shift's AIRL rows (the default before, or today's)
    and each airl-tuning setting's, with the target of the "beyond the paper" claim."""
    records = [r for name in ("domain-shift", "airl-tuning") for r in load_results(name, "paper")
               if r["algo"] == "airl"]
    if not records:
        return "_No AIRL-PPO run at the paper's budget is published yet._"
    lines = ["| setting | seed | steps | final normal | last 5 normal | final hardcore | falls on hardcore | "
             "at the target |", "|---|---|---|---|---|---|---|---|"]
    for r in sorted(records, key=lambda r: (_setting_rank(_setting(r)), repr(_setting(r)), r["seed"])):
        final = (r.get("final_eval") or {}).get("mean")
        last = published._last_evals(r, "eval/return_mean")
        hardcore = (r.get("final_hardcore_eval") or {}).get("mean")
        fell = episode_outcomes(r.get("final_hardcore_eval"), r["env_id"]).get("fall_rate")
        hit = (r.get("complete") and final is not None and last is not None
               and final >= AIRL_TARGET_FINAL and last >= AIRL_TARGET_LAST)
        steps = _k(r["steps"]) + ("" if r.get("complete") else " (training)")
        lines.append(f"| {_setting_name(_setting(r))} | {r['seed']} | {steps} | {_fmt(final)} | {_fmt(last)} | "
                     f"{_fmt(hardcore)} | {'-' if fell is None else f'{fell:.0%}'} | {'yes' if hit else 'no'} |")
    return "\n".join(lines + ["", f"Target: final normal return at least {AIRL_TARGET_FINAL:g} and the mean of the "
                                   f"last {LAST_EVALS} evaluations at least {AIRL_TARGET_LAST:g}."])


#: The task of airl-horizon: the one whose falls a training episode can go on after (``envs.FIXED_HORIZON_KWARGS``).
HORIZON_ENV = "Hopper-v5"


def _horizon_setting(record: dict) -> tuple[bool, float]:
    """(whether the training episodes went on after a fall, the entropy weight) of an AIRL-PPO record."""
    setting = dict(_setting(record))
    return bool(setting.get("fixed_horizon", False)), float(setting.get("entropy_weight", 0.1))


def _horizon_name(setting: tuple[bool, float]) -> str:
    """'episodes go on after a fall, entropy weight 0.1' (or 'end at a fall')."""
    fixed, weight = setting
    return f"episodes {'go on after a fall' if fixed else 'end at a fall'}, entropy weight {weight:g}"


def _horizon_groups(records: Iterable[dict]) -> dict[tuple[bool, float], list[dict]]:
    """The Hopper-v5 AIRL-PPO records by ``_horizon_setting``: ending at a fall first, then by weight; seeds in
    order within each."""
    groups: dict[tuple[bool, float], list[dict]] = {}
    for r in sorted(records, key=lambda r: r["seed"]):
        if r["env_id"] == HORIZON_ENV and r["algo"] == "airl" and r["learner"] == "ppo":
            groups.setdefault(_horizon_setting(r), []).append(r)
    return dict(sorted(groups.items()))


def _hopper_falls(evaluation: dict | None) -> float | None:
    """Share of an evaluation's Hopper episodes that ended in a fall: ``fell`` where recorded, else an episode
    shorter than the time limit (on Hopper only a fall ends one early)."""
    fell = episode_outcomes(evaluation, HORIZON_ENV)["fall_rate"]
    lengths = (evaluation or {}).get("lengths") or []
    if fell is None and lengths:
        fell = sum(n < SUPPORTED_ENVS[HORIZON_ENV].max_episode_steps for n in lengths) / len(lengths)
    return fell


def judge_airl_horizon(records: list[dict], expert: Callable[[str], float] = expert_return) -> Verdict | None:
    """Beyond the paper: on Hopper-v5, AIRL-PPO trained on episodes that go on after a fall reaches
    ``REACHED_SHARE`` of the expert's return (final evaluation, with the task's terminations) in at least
    ``AIRL_TARGET_SEEDS[0]`` of ``AIRL_TARGET_SEEDS[1]`` seeds at some entropy weight. The sanity experiment's
    runs, whose episodes end at a fall, are shown beside. None until an ``airl-horizon`` run has finished."""
    finished = _finished(records)
    if not any(r.get("experiment") == "airl-horizon" for r in finished):
        return None
    scale = 1.0 / expert(HORIZON_ENV)
    parts, verdicts = [], []
    groups = _horizon_groups(finished)
    for setting, runs in groups.items():
        finals = [(r.get("final_eval") or {}).get("mean") for r in runs]
        hits = sum(f is not None and f * scale >= REACHED_SHARE for f in finals)
        parts.append(f"{_horizon_name(setting)}: {hits} of {_plural(len(runs))} at {REACHED_SHARE:.0%} of the "
                     f"expert ({_cell(finals, 0, '%', 100 * scale)})")
        if setting[0]:
            verdicts.append(_seeds_verdict(hits, len(runs)))
    return _strongest("; ".join(parts) + f"; {_budget([r for runs in groups.values() for r in runs])}", verdicts)


def airl_horizon_section() -> str:
    """One row per Hopper-v5 AIRL-PPO run at the paper's budget, the sanity experiment's (episodes end at a fall)
    and airl-horizon's (they go on), then each setting over its finished seeds."""
    records = [r for name in ("sanity", "airl-horizon") for r in load_results(name, "paper")]
    groups = _horizon_groups(records)
    if not any(setting[0] for setting in groups):
        return "_No airl-horizon run at the paper's budget is published yet._"
    expert = expert_return(HORIZON_ENV)
    lines = ["| training episodes | entropy weight | seed | steps | final return | share of the expert | "
             "episode length | falls |", "|---|---|---|---|---|---|---|---|"]
    summary = ["| training episodes | entropy weight | finished seeds | share of the expert | "
               f"at {REACHED_SHARE:.0%} |", "|---|---|---|---|---|"]
    for (fixed, weight), runs in groups.items():
        where = "go on after a fall" if fixed else "end at a fall"
        for r in runs:
            final = r.get("final_eval")
            mean = (final or {}).get("mean")
            falls = _hopper_falls(final)
            steps = _k(r["steps"]) + ("" if r.get("complete", True) else " (training)")
            lines.append(f"| {where} | {weight:g} | {r['seed']} | {steps} | {_fmt(mean)} | "
                         f"{'-' if mean is None else f'{mean / expert:.0%}'} | "
                         f"{_fmt(episode_outcomes(final, HORIZON_ENV)['mean_length'], 0)} | "
                         f"{'-' if falls is None else f'{falls:.0%}'} |")
        done = [(r.get("final_eval") or {}).get("mean") for r in _finished(runs)]
        hits = sum(v is not None and v / expert >= REACHED_SHARE for v in done)
        summary.append(f"| {where} | {weight:g} | {len(done)} | {_cell(done, 0, '%', 100 / expert)} | {hits} |")
    episodes = EXPERIMENTS["airl-horizon"].budgets["paper"][HORIZON_ENV].eval_episodes
    return "\n".join(lines + ["", *summary, "", f"Final evaluation: {episodes} episodes with the task's terminations "
                                                  f"(a fall ends the episode); the expert's return is {expert:.1f}. "
                                                  "A share over seeds is their mean, its 95% bootstrap interval and "
                                                  "the seed count."])


_T1, _T2 = EXPERIMENTS["domain-shift"].paper_reference, EXPERIMENTS["augmentation-hardcore"].paper_reference
CLAIMS: tuple[Claim, ...] = (
    Claim("Fig. 2", "sanity: DAC and AIRL both reach the expert on InvertedPendulum and Hopper",
          "both near-perfect (curves)", ("sanity",),
          f"reproduced if DAC and AIRL each reach {REACHED_SHARE:.0%} of the shipped expert's return (final "
          "evaluation, mean over finished runs) on both tasks; not reproduced if a finished one falls short; "
          "partial while one has no finished run", judge_sanity,
          decided_by="final normal return (the paper: curves only, no number to place in an interval)"),
    Claim("Fig. 6", "sample efficiency: DAC learns faster than AIRL on BipedalWalker",
          "DAC reaches ~300 in fewer steps (curves)", ("sample-efficiency", "domain-shift"),
          f"first evaluation at or above {REACHED_SHARE:.0%} of the expert's return, per finished run (the "
          "domain-shift runs, trained as this experiment, with the runs of other experiments that train exactly "
          "as domain-shift's do now): reproduced if every DAC run gets there before any AIRL run, partial if "
          "only DAC's median is earlier, else not reproduced",
          judge_sample_efficiency, decided_by="steps to 90% of the expert (the paper: curves only)",
          stand_ins=True),
    Claim("Table 1", "domain shift: AIRL transfers better than DAC (train normal, test hardcore)",
          f"hardcore AIRL {_T1['average']['airl']:.1f}, DAC {_T1['average']['dac']:.1f} (600k steps)",
          ("domain-shift",),
          "reproduced if the finished AIRL runs' mean final return on the hardcore terrain seeds "
          f"{', '.join(map(str, HARDCORE_SEEDS))} is above the finished DAC runs' and at least half the AIRL runs "
          f"walk on normal terrain (final return at least {REACHED_SHARE:.0%} of the expert's: a 'transfer' that "
          "does not walk there is not transfer), with the 95% interval of AIRL's mean minus DAC's above 0; partial "
          "if the return is above but AIRL does not walk or the interval holds 0; else not reproduced. The runs "
          "of other experiments that train exactly as domain-shift's do now count as its runs (airl-tuning's "
          "entropy_weight=0.1 runs: AIRL's of today's default). The falls on hardcore are shown, not judged",
          judge_domain_shift, decided_by="mean hardcore return; walking on normal terrain", stand_ins=True),
    Claim("Fig. 8", "augmentation, normal terrain: DAC-AIRL beats AIRL on the original data at every scale",
          "DAC-AIRL converges faster and more stably at every scale (curves)", ("augmentation-normal",),
          "at each scale " + ", ".join(augmentation_label(*p) for p in AUGMENTATIONS_NORMAL) + ", over the seeds "
          "where both arms finished: DAC-AIRL's mean final normal-terrain return above AIRL-only's. Reproduced if "
          "so at every scale with the 95% interval of the per-seed difference above 0 (2 seeds at least), partial "
          "if so at every scale run but not all are run or an interval holds 0, not reproduced if not at one",
          judge_augmentation_normal, decided_by="mean final normal return (the paper: curves only)"),
    Claim("Table 2", "augmentation, domain shift: DAC-AIRL transfers better than AIRL-only at every scale",
          f"hardcore DAC-AIRL {_T2['average']['dac-airl']:.1f}, AIRL-only {_T2['average']['airl-only']:.1f} "
          "(average of 3 scales, 600k steps)", ("augmentation-hardcore",),
          "as Fig. 8, with the mean final hardcore return, at the scales "
          + ", ".join(augmentation_label(*p) for p in AUGMENTATIONS_HARDCORE) + "; the falls are shown, not judged",
          judge_augmentation_hardcore, decided_by="mean hardcore return"),
    Claim("Fig. 10", "DAC-regulated AIRL settles near -40 on hardcore", "hardcore return near -40 (curves)",
          ("alpha-sweep",),
          f"reproduced if some 0 < alpha < 1, averaged over its finished runs' last {LAST_EVALS} evaluations, has "
          f"a hardcore return of at least {FIG10_HARDCORE_BAR:g} and walks on normal terrain (at least "
          f"{REACHED_SHARE:.0%} of the expert's return: a policy that only stands scores -15 to -40 on "
          "hardcore); partial while none does yet and some 0 < alpha < 1 of the sweep has no finished run; "
          "else not reproduced", judge_alpha_sweep,
          decided_by="hardcore return (last 5 evaluations); walking on normal terrain"),
    Claim("beyond", "AIRL-PPO reaches the expert on normal terrain (beyond the paper)", "(not in the paper)",
          ("airl-tuning", "domain-shift"),
          f"per AIRL-PPO setting (runs group by their overrides and the entropy weight they ran with, whatever "
          f"the rule set; domain-shift's AIRL runs made before 0.1 became the default ran 1.0): a run meets the "
          f"target with a final normal-terrain return of at least "
          f"{AIRL_TARGET_FINAL:g} and a mean of its last {LAST_EVALS} evaluations of at least {AIRL_TARGET_LAST:g}; "
          f"reproduced if one setting meets it in at least {AIRL_TARGET_SEEDS[0]} of {AIRL_TARGET_SEEDS[1]} seeds, "
          "partial if none does yet but one that meets it in some seed still could with the seeds not run yet, "
          "else not reproduced; not yet run until an airl-tuning run has finished",
          judge_airl_tuning, decided_by="final and last-5 normal return, seeds at the target",
          algos=("airl",), compares=("airl_entropy_weight",)),
    Claim("beyond", "AIRL-PPO reaches the expert on Hopper once a fall no longer ends the training episode (the "
          "seals form that imitation benchmarks on; beyond the paper)", "(not in the paper)",
          ("airl-horizon", "sanity"),
          f"over the finished Hopper-v5 AIRL-PPO runs at each entropy weight: reproduced if those trained on episodes "
          f"that go on after a fall reach {REACHED_SHARE:.0%} of the expert's return (final evaluation, where a fall "
          f"still ends the episode) in at least {AIRL_TARGET_SEEDS[0]} of {AIRL_TARGET_SEEDS[1]} seeds at one weight, "
          "partial if none does yet but one still could with the seeds not run yet, else not reproduced; the sanity "
          "experiment's runs (episodes end at a fall) are shown beside; not yet run until an airl-horizon run has "
          "finished", judge_airl_horizon, decided_by=f"final normal return, seeds at {REACHED_SHARE:.0%} of the expert",
          algos=("airl",), compares=("airl_entropy_weight",)),
    Claim("beyond", "reward transfer: a fresh policy trained on AIRL's g in the new domain beats one trained on "
          "DAC's D (Fu et al.; beyond the paper)", "(not in the paper)", ("reward-transfer",),
          "over the finished runs of each arm (PPO on hardcore terrain, the same budget and seeds): reproduced if "
          "the mean final hardcore return of the runs on AIRL's g is above that of the runs on DAC's D with the 95% "
          "interval of the difference above 0, partial if above with an interval that holds 0, else not reproduced; "
          "the env reward's runs are the ceiling, shown with the falls, not judged; not yet run until "
          "both learned-reward arms have a finished run",
          judge_reward_transfer, decided_by="mean hardcore return"),
)


def _records(claim: Claim, size: str) -> list[dict]:
    records = [r for name in claim.experiments for r in load_results(name, size)]
    if claim.stand_ins:
        records += [r for name in claim.experiments for r in _stand_ins(name, size)]
    return [r for r in records if claim.algos is None or r["algo"] in claim.algos]


def _rules(record: dict, ignored: Iterable[str] = ()) -> tuple[tuple[str, object], ...]:
    """``compat.rule_set`` of ``record`` without the pins named in ``ignored``."""
    return tuple((k, v) for k, v in compat.rule_set(record) if k not in ignored)


def _rule_sets(records: list[dict], ignored: Iterable[str] = ()) -> list[tuple[tuple[str, object], ...]]:
    """The rule sets a verdict on ``records`` may rest on, today's first, then by era (``compat.rules_age``):
    one rule set (``_rules``) of each kind of run (runs that hold different pins, as DAC's and AIRL-PPO's)
    merged into one, where they agree on the pins they share."""
    kinds: dict[frozenset, set] = {}
    for r in records:
        if rules := _rules(r, ignored):
            kinds.setdefault(frozenset(k for k, _ in rules), set()).add(rules)
    if not kinds:
        return []
    merged = set()
    for combo in product(*kinds.values()):
        rules: dict[str, object] = {}
        if all(rules.setdefault(k, v) == v for one in combo for k, v in one):
            merged.add(tuple(sorted(rules.items())))
    return sorted(merged, key=lambda rules: (compat.rules_age(rules), repr(rules)))


def _of_rules(records: list[dict], rules: tuple, ignored: Iterable[str] = ()) -> list[dict]:
    """The records of ``rules``, with those no pin applies to (the same run under every rule set)."""
    wanted = dict(rules)
    return [r for r in records if all(wanted.get(k, v) == v for k, v in _rules(r, ignored))]


def judge_by_rule_set(claim: Claim, records: list[dict]) -> Verdict | None:
    """The claim's rule on the runs of one rule set: the first in ``_rule_sets`` order on whose runs it has a
    verdict (runs of two rule sets never pool, but where they differ in ``claim.compares``); the verdict says
    which, where it is not today's."""
    candidates = _rule_sets(records, claim.compares)
    if not candidates:
        return claim.judge(records)
    for rules in candidates:
        verdict = claim.judge(_of_rules(records, rules, claim.compares))
        if verdict is not None:
            labels = compat.rules_label(rules)
            which = f"runs with {', '.join(labels)}" if labels else "runs of today's defaults"
            return Verdict(f"{verdict.ours}; {which}", verdict.verdict)
    return None


def verdict_of(claim: Claim, paper_records: list[dict], lab_records: list[dict]) -> Verdict:
    """The claim's verdict: its rule on the paper-size records of one rule set (``judge_by_rule_set``); 'lab size
    only' (with the lab runs' number) where only lab-size runs have finished; 'not yet run' where none has."""
    at_paper = judge_by_rule_set(claim, paper_records)
    if at_paper is not None:
        return at_paper
    at_lab = judge_by_rule_set(claim, lab_records)
    if at_lab is not None:
        return Verdict(f"`--size lab` only: {at_lab.ours}{_training(paper_records)}", LAB_SIZE_ONLY)
    finished = any(r.get("complete") is not False for r in paper_records)
    return Verdict(f"no finished run{' decides it' if finished else ''}{_training(paper_records)}", NOT_YET_RUN)


def _training(paper_records: list[dict]) -> str:
    """'; at the paper's budget 2 runs still training, the furthest at 230k of 600k steps' ('' for none). Runs of
    the paper's budget that finished without deciding the verdict (Fig. 10's alpha 0 and 1, which its rule does not
    read) are counted first: '; at the paper's budget 1 run finished and 1 still training, ...'."""
    running = [r for r in paper_records if r.get("complete") is False]
    n_finished = len(paper_records) - len(running)
    parts = [f"{_plural(n_finished, 'run')} finished"] if n_finished else []
    if running:
        furthest = max(running, key=lambda r: r["steps"] / r["target_steps"])
        parts.append(f"{len(running) if n_finished else _plural(len(running), 'run')} still training, the furthest "
                     f"at {_k(furthest['steps'])} of {_k(furthest['target_steps'])} steps")
    return f"; at the paper's budget {' and '.join(parts)}" if parts else ""


def claim_verdict(claim: Claim) -> Verdict:
    """The verdict the README's claims table gives ``claim``, from the published records."""
    return verdict_of(claim, _records(claim, "paper"), _records(claim, "lab"))


def claim_text(paper: str, about: str | None = None, width: int = 110) -> str:
    """The README's verdict on each claim made at ``paper`` ('Table 2', 'Fig. 8', 'beyond', ...) whose text
    holds ``about`` (any, if None), as plain text for a notebook, wrapped at ``width``: the claim, the paper's
    number, this project's, what decides it, and the verdict."""
    chosen = [claim for claim in CLAIMS if claim.paper == paper and (about is None or about in claim.claim)]
    if not chosen:
        raise KeyError(f"no claim at {paper!r}{'' if about is None else f' about {about!r}'}; claims at: "
                       f"{', '.join(dict.fromkeys(c.paper for c in CLAIMS))}")
    parts = []
    for claim in chosen:
        v = claim_verdict(claim)
        fields = (("the paper", claim.paper_number), ("this project", v.ours),
                  ("decided by", claim.decided_by), ("verdict", v.verdict))
        parts.append("\n".join([textwrap.fill(f"{claim.paper}: {claim.claim}", width)]
                               + [textwrap.fill(f"{name}: {text}", width, initial_indent="  ",
                                                subsequent_indent="    ") for name, text in fields]))
    return "\n\n".join(parts)


def claims_section() -> str:
    lines = ["| paper | claim | the paper | this project | decided by | verdict |", "|---|---|---|---|---|---|"]
    for claim in CLAIMS:
        v = claim_verdict(claim)
        lines.append(f"| {claim.paper} | {claim.claim} | {claim.paper_number} | {v.ours} | {claim.decided_by} | "
                     f"**{v.verdict}** |")
    lines += ["", "A number over several run seeds is their mean, its 95% bootstrap interval and the seed count, "
                  "'-94.5 [-105.8, -83.5] (4)'; beside it, whether the paper's number lies inside that interval "
                  "(with one seed there is none). Where a claim says one method beats another, the difference "
                  "of their means is shown with its 95% bootstrap interval (per seed for the two arms of one "
                  "seed's pipeline): an interval that holds 0 (or none, with one seed) says these seeds do not tell "
                  "the two apart, and such a claim is at most partial: reproduced needs the interval above 0. "
                  "Falls are the share of the final evaluation's hardcore episodes "
                  "that end in a fall; on hardcore a policy that stands still scores about -15 to -40 and one that "
                  "falls at the first obstacle -60 to -100, so a verdict on hardcore returns also names the falls "
                  "and whether the runs walk on normal terrain.", "", "Only finished runs of the paper's budget (`--size paper`) decide a verdict; where only lab-size "
                  "runs have finished it is 'lab size only' (their number shown), and with none 'not yet run'. "
                  "A verdict rests on runs of one rule set (the pinned settings: the action in the absorbing state, "
                  "whether s_a rows count in the actor loss, the DAC loss, AIRL-PPO's entropy weight; an arm of "
                  "a DAC-AIRL pipeline has its pipeline's): today's defaults where such runs decide it, else the "
                  "latest earlier set that does, named beside the number. The rules:", ""]
    lines += [f"- {claim.paper}: {claim.rule}." for claim in CLAIMS]
    return "\n".join(lines)


# ------------------------------------------------------------------------------------------------
# The command line reference
# ------------------------------------------------------------------------------------------------

#: Width of the generated ``--help`` texts (argparse otherwise follows the terminal).
HELP_WIDTH = 100


def _commands(parser: argparse.ArgumentParser, path: tuple[str, ...] = ()):
    """(command words, parser) of every command that takes no further subcommand, in definition order."""
    subcommands = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not subcommands:
        yield path, parser
    for action in subcommands:
        for name, sub in action.choices.items():
            yield from _commands(sub, path + (name,))


def cli_section(parser: argparse.ArgumentParser) -> str:
    """Each command's ``--help`` of ``parser`` (the command line's, ``dacairl.ui.cli.build_parser()``)."""
    parts = []
    for words, command in _commands(parser):
        formatter = command.formatter_class
        command.formatter_class = lambda prog, formatter=formatter: formatter(prog, width=HELP_WIDTH)
        parts.append(f"### `{' '.join(words)}`\n\n```\n{command.format_help().rstrip()}\n```")
    return "\n\n".join(parts)


# ------------------------------------------------------------------------------------------------
# Writing the files
# ------------------------------------------------------------------------------------------------

#: The blocks written from ``assets/`` alone; ``cli`` is written from the command line's parser.
def live_section() -> str:
    """docs/findings/live-lessons.md: what each published lab-size live lesson gave (``assets/results/live/``)."""
    parts = []
    for lesson, seed in ((lesson, seed) for lesson in LESSONS for seed in published_seeds(lesson) or [None]):
        record = None if seed is None else load_live(lesson, seed=seed)
        if record is None:
            parts.append(f"**{lesson}**: not published yet (`python -m dacairl live {lesson} --publish`).")
            continue
        cpu = record["provenance"].get("machine", {}).get("cpu", "?")
        where = (f"; trained and evaluated on the pendulum at {record['shift']}" if lesson == "reward-transfer"
                 else "")
        lines = [f"**{lesson}** (seed {record['seed']}, {record['wall_time_s'] / 60:.1f} min in all on one core of "
                 f"{cpu}, commit {str(record['provenance'].get('commit', '?'))[:10]}{where}):", "",
                 "| run | env steps | minutes | final return | first at 1000: step | minutes | "
                 f"final return, {record['shift']} |", "|---|---|---|---|---|---|---|"]
        for name, run in record["runs"].items():
            reached = first_at(run, 1000.0)
            final = run.get("final_eval") or {}
            shifted = (final.get("shifted") or {}).get("mean")
            steps = run.get("steps", run["curve"]["step"][-1] if run["curve"]["step"] else 0)
            wall = run.get("wall_time_s")
            lines.append(f"| {name} | {steps:,} | {_fmt(None if wall is None else wall / 60)} | "
                         f"{_fmt(final.get('mean', run['curve']['eval/return_mean'][-1] if run['curve']['eval/return_mean'] else None))} | "
                         + ("never | - | " if reached is None else f"{reached[0]:,} | {reached[1] / 60:.1f} | ")
                         + f"{_fmt(shifted)} |")
        if "shift_curve" in record:
            c = record["shift_curve"]
            lines += ["", f"Return with the motor's gain scaled (mean of {c['episodes']} episodes; 1.0 as trained):", "",
                      "| policy | " + " | ".join(f"gain {g:g}" for g in c["gains"]) + " |",
                      "|---|" + "---|" * len(c["gains"])]
            lines += [f"| {name} | " + " | ".join(_fmt(v) for v in values) + " |" for name, values in c["returns"].items()]
        parts.append("\n".join(lines))
    return "\n\n".join(parts)


SECTIONS: dict[str, Callable[[], str]] = {
    "claims": claims_section, "experts": experts_section, "results": results_section, "speed": speed_section,
    "imitation-speed": imitation_speed_section, "mix-speed": mix_speed_section, "airl-tuning": airl_tuning_section,
    "airl-horizon": airl_horizon_section, "live": live_section}
#: Each generated file and the blocks it holds.
GENERATED: dict[Path, tuple[str, ...]] = {
    README: ("claims",), DOCS / "results.md": ("experts", "results"),
    DOCS / "benchmarks.md": ("speed", "imitation-speed", "mix-speed"), DOCS / "cli.md": ("cli",),
    DOCS / "findings" / "airl-tuning.md": ("airl-tuning",), DOCS / "findings" / "airl-fixed-horizon.md": ("airl-horizon",),
    DOCS / "findings" / "live-lessons.md": ("live",)}


#: Each page whose hand-written prose quotes numbers of the generated tables, and the pages whose blocks those
#: numbers come from.
QUOTING: dict[Path, tuple[Path, ...]] = {DOCS / "results.md": (DOCS / "results.md", README)}
#: A quoted result: a number with one decimal, as the tables print returns ("-77.3", "190.6").
_QUOTED_NUMBER = re.compile(r"(?<![\w.])-?\d+\.\d(?!\d|\.\d)")
_BLOCK = re.compile(r"<!-- ([a-z0-9-]+):start -->.*?<!-- \1:end -->", re.S)


def unbacked_numbers(quoting: dict[Path, tuple[Path, ...]] | None = None) -> dict[Path, list[str]]:
    """The numbers each page's prose (its text outside the generated blocks) quotes and none of its sources'
    generated blocks shows: prose that new runs left stale, since only the blocks are rewritten. Pages with
    none are left out."""
    found = {}
    for page, sources in (QUOTING if quoting is None else quoting).items():
        prose = _BLOCK.sub("", page.read_text())
        shown = {n for source in sources for block in _BLOCK.finditer(source.read_text())
                 for n in _QUOTED_NUMBER.findall(block.group(0))}
        missing = sorted({n for n in _QUOTED_NUMBER.findall(prose) if n not in shown}, key=float)
        if missing:
            found[page] = missing
    return found


def render(text: str, names: Iterable[str], parser: argparse.ArgumentParser | None = None) -> str:
    """``text`` with each block of ``names`` rewritten (``cli`` from ``parser``); a missing marker pair, or the
    ``cli`` block without a parser, raises ``ValueError``."""
    for name in names:
        pattern = re.compile(rf"(<!-- {name}:start -->\n).*?(<!-- {name}:end -->)", re.S)
        if not pattern.search(text):
            raise ValueError(f"no <!-- {name}:start --> ... <!-- {name}:end --> markers")
        if name == "cli":
            if parser is None:
                raise ValueError("the cli block is written from the command line's parser; pass parser=")
            block = cli_section(parser)
        else:
            block = SECTIONS[name]()
        text = pattern.sub(lambda m: m.group(1) + block + "\n" + m.group(2), text)
    return text


def regenerate(check: bool = False, parser: argparse.ArgumentParser | None = None,
               files: dict[Path, tuple[str, ...]] | None = None) -> list[Path]:
    """Rewrite the generated blocks of ``files`` (default ``GENERATED``; the ``cli`` block from ``parser``); the
    files that were out of date. With ``check``, write nothing and only list them."""
    stale = []
    for path, names in (GENERATED if files is None else files).items():
        text = path.read_text()
        try:
            new = render(text, names, parser)
        except ValueError as err:
            raise ValueError(f"{path}: {err}") from None
        if new != text:
            stale.append(path)
            if not check:
                atomic_write_bytes(path, new.encode())
    return stale
