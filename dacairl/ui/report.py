"""``python -m dacairl report``: regenerate the README's tables from the records in ``assets/``.

Every number in the README between ``<!-- NAME:start -->`` and ``<!-- NAME:end -->`` markers is
written by this module from a file in ``assets/`` (expert cards, benchmark records); none is typed
by hand. ``--check`` fails if the README is out of date (used by the tests).
"""

from __future__ import annotations

import json
import re
from pathlib import Path

from dacairl.envs import ABSORBING_ACTION_BEFORE, SUPPORTED_ENVS

ROOT = Path(__file__).resolve().parents[2]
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
        + _update_profile_line(r)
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
                    f"{target:g}x ({status}) |")
        if ours == "dacairl_dac_td3" and "dacairl_td3" in med:
            rows.append(f"| dacairl TD3 alone (context) | {med['dacairl_td3']:.1f} | SB3 2.9.2 TD3 | {med[peer]:.1f} | "
                        f"{ratios['dacairl_td3_vs_sb3_td3']:.2f}x | - |")
    s = r["settings"]
    return (f"BipedalWalker-v3, {s['threads']} torch threads, median of {s['reps']} alternating runs "
            f"(`python benchmarks/dac_airl_throughput.py`, record `assets/results/dac_airl_throughput.json`; "
            f"settings in the script's docstring), measured on {m['cpu']} ({m['cores']} cores), "
            f"{r['provenance']['time_utc'][:10]}:\n\n"
            "| ours | env-steps/s | peer | env-steps/s | ratio | target |\n|---|---|---|---|---|---|\n"
            + "\n".join(rows))


def _fmt(x, digits: int = 1) -> str:
    return "-" if x is None else f"{x:.{digits}f}"


def _status(row: dict) -> str:
    n = len(row["seeds"])
    if row["complete"] == n:
        return f"{n} seed{'s' if n > 1 else ''}, finished"
    return f"{n} seed{'s' if n > 1 else ''}, {row['complete']} finished; at {row['steps'] // 1000}k of " \
           f"{row['target_steps'] // 1000}k steps"


def results_section() -> str:
    from dacairl.envs import HARDCORE_SEEDS
    from dacairl.lab.experiments import EXPERIMENTS
    from dacairl.lab.results import LAST_EVALS, final_table, load_results

    parts = []
    ds = load_results("domain-shift", "paper")
    ref = EXPERIMENTS["domain-shift"].paper_reference
    card = json.loads((ASSETS / "experts" / "BipedalWalker-v3.json").read_text())
    expert = card["evaluation"]["return_mean"]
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
                per = row["hardcore_per_seed"]
                lines.append(f"| dacairl {row['arm']} | "
                             + " | ".join(_fmt(per.get(str(s))) for s in HARDCORE_SEEDS)
                             + f" | {_fmt(row['hardcore_mean'])} | {_fmt(row['normal_mean'])} | "
                             f"{_fmt(row['hardcore_last'])} | {_fmt(row['normal_last'])} | {_status(row)} |")
        lines += ["", f"**Fig. 6 (sample efficiency)**, the same runs on normal terrain: first evaluation at or above "
                      f"90% of the expert ({0.9 * expert:.1f}) and at or above 280 (the issue's target for DAC):", "",
                  "| | seed | steps to 90% of expert | steps to 280 | latest return |", "|---|---|---|---|---|"]
        from dacairl.lab.results import arm_of, steps_to

        for r in sorted(ds, key=lambda r: (r["algo"], r["seed"])):
            def at(t, r=r):
                v = steps_to(r, t)
                return f"{v:,}" if v is not None else f"not within {r['steps']:,}"
            lines.append(f"| dacairl {arm_of(r)} | {r['seed']} | {at(0.9 * expert)} | {at(280)} "
                         f"| {_fmt((r.get('final_eval') or {}).get('mean'))} |")
        parts.append("\n".join(lines))
    for name, block in (("augmentation-hardcore", table2_block),
                        ("augmentation-normal", lambda records, size: fig8_block(records, expert, size)),
                        ("alpha-sweep", fig10_block)):
        for size in ("paper", "lab"):  # each published size in its own block, which names its budget
            if load_results(name, size):
                parts.append(block(load_results(name, size), size))
    sanity = load_results("sanity", "paper")
    if sanity:
        lines = ["**Fig. 2 (sanity)**: 50k expert transitions; target 90% of the shipped expert.", "",
                 "| env | algorithm | final return | % of expert | runs |", "|---|---|---|---|---|"]
        for row in final_table(sanity):
            exp_ret = json.loads((ASSETS / "experts" / f"{row['env_id']}.json").read_text())["evaluation"]["return_mean"]
            lines.append(f"| {row['env_id']} | {row['arm']} | {_fmt(row['normal_mean'])} | "
                         f"{100 * row['normal_mean'] / exp_ret:.0f}% | {_status(row)} |")
        parts.append("\n".join(lines))
    from dacairl.lab.results import RESULTS_DIR, load_pipeline_results

    for name, res in load_pipeline_results().items():
        c = res["config"]
        table = (RESULTS_DIR / "pipelines" / name / "comparison.txt").read_text().rstrip()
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


def _pipeline_rows(records: list[dict]) -> dict[tuple[int, int], dict[str, dict]]:
    """``final_table`` rows of DAC-AIRL pipeline records: (n, m) -> arm algo -> row."""
    from dacairl.lab.results import final_table

    out: dict[tuple[int, int], dict[str, dict]] = {}
    for row in final_table(records):
        if row["augmentation"] is not None:
            out.setdefault(row["augmentation"], {})[row["algo"]] = row
    return out


def _of(records: list[dict], pair: tuple[int, int]) -> list[dict]:
    """The records of the pipelines of (n, m) ``pair``."""
    from dacairl.lab.results import augmentation_of

    return [r for r in records if augmentation_of(r) == pair]


def _pipeline_status(records: list[dict]) -> str:
    """Run status of the pipelines of one n -> m: how many seeds, how many finished (every arm's record
    complete), and for each other seed its latest arm and the steps it reached."""
    from dacairl.lab.experiments import ALGO_NAMES, PIPELINE_ARMS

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
    text = f"{n} seed{'s' if n != 1 else ''}"
    return text + (f", {n - len(running)} finished; " + ", ".join(running) if running else ", finished")


def _pipeline_budget(records: list[dict], size: str) -> str:
    """'`--size lab`: DAC 100k steps, each AIRL run 600k (the paper: 600k each; ...)', from the records."""
    from dacairl.lab.results import absorbing_action_of

    dac = max((r["target_steps"] for r in records if r["algo"] == "dac"), default=None)
    airl = max((r["target_steps"] for r in records if r["algo"] != "dac"), default=None)

    def k(n):
        return "?" if n is None else f"{n // 1000}k"

    text = f"`--size {size}`: DAC {k(dac)} steps, each AIRL run {k(airl)}"
    if (dac, airl) != (600_000, 600_000):
        text += " (the paper: 600k each; a reduced-budget stand-in)"
    rules = {absorbing_action_of(r) for r in records if r["algo"] == "dac"}
    if rules == {ABSORBING_ACTION_BEFORE}:
        text += "; DAC with the actor's action in s_a (the DAC paper's rule, this project's default before 'zero')"
    elif len(rules) > 1:
        text += "; DAC runs of both absorbing-state rules"
    return text


def table2_block(records: list[dict], size: str = "paper") -> str:
    """The README's Table 2 block: the paper's DAC-AIRL and AIRL-only hardcore averages per n -> m beside
    this project's (and its DAC arm's), from ``augmentation-hardcore`` records of one size."""
    from dacairl.lab.experiments import AUGMENTATIONS_HARDCORE, EXPERIMENTS, augmentation_label

    ref = EXPERIMENTS["augmentation-hardcore"].paper_reference
    rows = _pipeline_rows(records)
    lines = ["**Table 2 (augmentation, domain shift)**: BipedalWalker-v3, trained on normal terrain; DAC-AIRL = "
             "AIRL on n expert transitions augmented to m by DAC's rollouts, AIRL-only = AIRL on the n alone, the "
             "same steps; average return on the hardcore terrain seeds 42, 1126, 1140, 37 (the paper after 600k "
             f"steps), {_pipeline_budget(records, size)}. A run still training shows its latest evaluation. "
             "Pipelines of the same n share their DAC and AIRL-only runs (the same data, settings and seed "
             "train the same run; the sweep copies them).", "",
             "| n -> m | paper DAC-AIRL | paper AIRL-only | dacairl DAC-AIRL | dacairl AIRL-only | dacairl DAC | runs |",
             "|---|---|---|---|---|---|---|"]
    ours: dict[str, list] = {"dac-airl": [], "airl-only": []}
    # the paper's scales first (also those not run yet), then any other scale the records hold
    for pair in list(AUGMENTATIONS_HARDCORE) + sorted(set(rows) - set(AUGMENTATIONS_HARDCORE)):
        label, arms = augmentation_label(*pair), rows.get(pair, {})
        mean = {algo: arms[algo]["hardcore_mean"] if algo in arms else None
                for algo in ("dac-airl", "airl-only", "dac")}
        if pair in AUGMENTATIONS_HARDCORE:
            for algo in ours:
                ours[algo].append(mean[algo])
        cells = [ref["per_augmentation"][algo].get(label) for algo in ("dac-airl", "airl-only")] + list(mean.values())
        status = _pipeline_status(_of(records, pair)) if arms else "not run"
        lines.append(f"| {label.replace('->', ' -> ')} | " + " | ".join(map(_fmt, cells)) + f" | {status} |")
    avg = {a: None if None in v else sum(v) / len(v) for a, v in ours.items()}
    lines.append(f"| average | {ref['average']['dac-airl']:.1f} | {ref['average']['airl-only']:.1f} | "
                 f"{_fmt(avg['dac-airl'])} | {_fmt(avg['airl-only'])} | | |")
    return "\n".join(lines)


def fig8_block(records: list[dict], expert: float, size: str = "paper") -> str:
    """The README's Fig. 8 block: final normal-terrain return of DAC, DAC-AIRL and AIRL-only per n -> m, and
    per seed when DAC-AIRL and AIRL-only first reached 90% of the expert, from ``augmentation-normal`` records."""
    from dacairl.lab.experiments import augmentation_label
    from dacairl.lab.results import steps_to

    def reached(algo: str, pair: tuple[int, int]) -> str:
        recs = sorted((r for r in _of(records, pair) if r["algo"] == algo), key=lambda r: r["seed"])
        return ", ".join(f"{v:,}" if (v := steps_to(r, 0.9 * expert)) is not None else f"not within {r['steps']:,}"
                         for r in recs) or "-"

    rows = _pipeline_rows(records)
    lines = [f"**Fig. 8 (augmentation, normal terrain)**: BipedalWalker-v3, DAC, DAC-AIRL and AIRL-only (as in "
             f"Table 2) at the augmentation scales of Fig. 8 (the paper shows curves only): final normal-terrain "
             f"return, and per seed the first evaluation at or above 90% of the expert ({0.9 * expert:.1f}); "
             f"{_pipeline_budget(records, size)}.", "",
             "| n -> m | DAC | DAC-AIRL | AIRL-only | DAC-AIRL steps to 90% | AIRL-only steps to 90% | runs |",
             "|---|---|---|---|---|---|---|"]
    for pair in sorted(rows):
        arms = rows[pair]
        cells = [_fmt(arms[a]["normal_mean"]) if a in arms else "-" for a in ("dac", "dac-airl", "airl-only")]
        cells += [reached("dac-airl", pair), reached("airl-only", pair), _pipeline_status(_of(records, pair))]
        lines.append(f"| {augmentation_label(*pair).replace('->', ' -> ')} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def fig10_block(records: list[dict], size: str) -> str:
    """The README's Fig. 10 block: DAC-regulated AIRL's hardcore and normal returns per alpha, from
    ``alpha-sweep`` records of one size (the budget is named: lab runs are far shorter than the paper's)."""
    from dacairl.lab.results import LAST_EVALS, final_table

    rows = [row for row in final_table(records) if row["algo"] == "mixed"]
    budget = max(row["target_steps"] for row in rows)
    by_seed = any(len(row["seeds"]) > 1 for row in rows)  # a mean of two runs hides how far apart they are
    lines = [f"**Fig. 10 (alpha sweep)**: DAC-regulated AIRL (SAC learner), policy loss alpha L_DAC + (1 - alpha) "
             f"L_AIRL, BipedalWalker-v3 trained on normal terrain (30k expert transitions), `--size {size}`: "
             f"{budget // 1000}k steps per run"
             + (" (the paper: 600k; a reduced-budget stand-in)" if size != "paper" else "")
             + f". The paper: after a large early fluctuation the hardcore return settles near -40. 'Last "
             f"{LAST_EVALS}' averages each run's last {LAST_EVALS} evaluations; 'action in s_a' is the critics' "
             "target action in the absorbing state (zero: the default; policy: the DAC paper's rule, the "
             "default before)." + (" Columns 3-6 average the row's seeds; 'per seed' gives each run's final "
                                   "evaluations." if by_seed else ""), "",
             f"| alpha | action in s_a | hardcore | hardcore, last {LAST_EVALS} | normal terrain | "
             f"normal, last {LAST_EVALS} |" + (" per seed: hardcore / normal |" if by_seed else "") + " runs |",
             "|---|---|---|---|---|---|" + ("---|" if by_seed else "") + "---|"]
    for row in rows:
        per_run = "; ".join(f"s{seed} {_fmt(row['hardcore_by_run'][seed])} / {_fmt(row['normal_by_run'][seed])}"
                            for seed in row["seeds"])
        lines.append(f"| {row['alpha']:g} | {row['absorbing_action']} | {_fmt(row['hardcore_mean'])} | "
                     f"{_fmt(row['hardcore_last'])} | "
                     f"{_fmt(row['normal_mean'])} | {_fmt(row['normal_last'])} |"
                     + (f" {per_run} |" if by_seed else "") + f" {_status(row)} |")
    return "\n".join(lines)


SECTIONS = {"experts": experts_section, "speed": speed_section, "imitation-speed": imitation_speed_section,
            "results": results_section}


def render(text: str) -> str:
    for name, fn in SECTIONS.items():
        pattern = re.compile(rf"(<!-- {name}:start -->\n).*?(<!-- {name}:end -->)", re.S)
        if not pattern.search(text):
            raise ValueError(f"README has no <!-- {name}:start --> ... <!-- {name}:end --> markers")
        text = pattern.sub(lambda m: m.group(1) + fn() + "\n" + m.group(2), text)
    return text


def update_readme(check: bool = False, path: Path = README) -> bool:
    """Rewrite the generated sections; with ``check``, only report whether they are current."""
    from dacairl.io import atomic_write_bytes

    text = path.read_text()
    new = render(text)
    if check:
        return new == text
    if new != text:
        atomic_write_bytes(path, new.encode())
    return True
