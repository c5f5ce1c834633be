"""The generated parts of README.md and docs/ match the records in assets/ (no number typed by hand), and
the verdict of each claim of the paper follows its rule."""

from __future__ import annotations

import json

import pytest

from cli_helpers import cli
from dacairl.lab.experiments import grid
from dacairl.ui import report
from dacairl.ui.cli import build_parser


def test_readme_is_a_front_door():
    lines = report.README.read_text().splitlines()
    assert len(lines) <= 150, f"README.md has {len(lines)} lines; the rest belongs in docs/"
    assert "pip install -r environment.txt" in report.README.read_text()
    assert "python -m pytest" in report.README.read_text()


def test_generated_files_are_current_with_assets():
    assert report.regenerate(check=True, parser=build_parser()) == [], "stale: run `python -m dacairl report`"


def test_check_finds_a_stale_file_and_regenerate_repairs_it(tmp_path):
    stale = tmp_path / "page.md"
    current = report.render(report.README.read_text(), ["claims"])
    stale.write_text(current.replace("<!-- claims:start -->\n", "<!-- claims:start -->\n| Table 1 | typed by hand |\n"))
    files = {stale: ("claims",)}
    assert report.regenerate(check=True, files=files) == [stale]
    assert stale.read_text() != current  # check writes nothing
    assert report.regenerate(files=files) == [stale] and stale.read_text() == current
    assert report.regenerate(check=True, files=files) == []


def test_every_generated_block_has_its_markers_in_its_file():
    for path, names in report.GENERATED.items():
        text = path.read_text()
        for name in names:
            assert f"<!-- {name}:start -->" in text and f"<!-- {name}:end -->" in text, (path, name)


def test_render_fills_sections_from_cards():
    text = "x\n<!-- experts:start -->\nold\n<!-- experts:end -->\n"
    out = report.render(text, ["experts"])
    card = json.loads((report.ASSETS / "experts" / "InvertedPendulum-v5.json").read_text())
    assert f"{card['evaluation']['return_mean']:.1f}" in out
    assert "old" not in out


def test_render_requires_markers(tmp_path):
    with pytest.raises(ValueError, match="markers"):
        report.render("no markers here", ["claims"])
    missing = tmp_path / "doc.md"
    missing.write_text("no markers")
    with pytest.raises(ValueError, match="doc.md"):
        report.regenerate(check=True, parser=build_parser(), files={missing: ("cli",)})
    cli_page = tmp_path / "cli.md"
    cli_page.write_text("<!-- cli:start -->\n<!-- cli:end -->\n")
    with pytest.raises(ValueError, match="cli.md: the cli block is written from the command line's parser"):
        report.regenerate(check=True, files={cli_page: ("cli",)})


def test_cli_report_check_names_the_stale_files_and_report_repairs_them(tmp_path, monkeypatch):
    page = tmp_path / "page.md"
    current = report.render("<!-- claims:start -->\n<!-- claims:end -->\n", ["claims"])
    page.write_text(current.replace("<!-- claims:start -->\n", "<!-- claims:start -->\n| typed by hand |\n"))
    monkeypatch.setattr(report, "GENERATED", {page: ("claims",)})
    monkeypatch.setattr(report, "QUOTING", {})
    monkeypatch.setattr("dacairl.ui.cli.ROOT", tmp_path)
    drawn = []  # the figures (tests/test_figures.py draws them): where report asks for them

    def write_figures(out):
        drawn.append(out)
        return [out / "fig6.png"]

    monkeypatch.setattr("dacairl.ui.cli.write_figures", write_figures)
    code, out, err = cli(["report", "--check"])
    assert code == 2 and out == "" and drawn == []  # --check draws nothing
    assert err == "error: out of date with assets/: page.md; run `python -m dacairl report`\n"
    code, out, _ = cli(["report", "--json"])
    assert code == 0 and page.read_text() == current
    assert json.loads(out) == {"rewritten": ["page.md"], "unbacked": {}, "figures": ["docs/figures/fig6.png"]}
    assert drawn == [tmp_path / "docs" / "figures"]
    code, out, _ = cli(["report", "--check"])
    assert code == 0 and out == "generated files are up to date\n"
    code, out, _ = cli(["report"])
    assert code == 0 and out == "README.md and docs/ regenerated from assets/; figures: docs/figures/fig6.png\n"


def test_cli_reference_holds_every_command_help():
    text = report.cli_section(build_parser())
    for words in (("demo",), ("expert", "collect"), ("train", "mixed"), ("sweep",), ("results", "publish"),
                  ("report",)):
        assert f"### `{' '.join(words)}`" in text
        assert f"usage: python -m dacairl {' '.join(words)}" in text
    assert "--alpha" in text and "--backend" in text


# ------------------------------------------------------------------------------------------------
# verdict rules on synthetic records
# ------------------------------------------------------------------------------------------------

def _run(algo, env_id="BipedalWalker-v3", seed=0, complete=True, steps=600_000, normal=None, hardcore=None,
         curve=((), ()), hardcore_curve=None, **extra):
    record = {"algo": algo, "env_id": env_id, "seed": seed, "complete": complete, "steps": steps,
              "target_steps": 600_000, "learner": extra.pop("learner", "td3" if algo == "dac" else "ppo"),
              "final_eval": {"mean": normal}, "final_hardcore_eval": {"mean": hardcore},
              "curve": {"step": list(curve[0]), "eval/return_mean": list(curve[1])}, **extra}
    if hardcore_curve is not None:
        record["curve"]["eval/hardcore_return_mean"] = list(hardcore_curve)
    return record


def _expert(env_id):
    return {"BipedalWalker-v3": 300.0, "Hopper-v5": 3000.0, "InvertedPendulum-v5": 1000.0}[env_id]


#: config.json's algorithm sections of today's defaults: DAC's, and AIRL-PPO's entropy weight.
TODAYS_DAC = {"name": "dac", "absorbing_action": "zero", "absorbing_in_actor_loss": False, "disc": {"bce_weight": 1.0}}
TODAYS_AIRL = {"name": "airl", "entropy_weight": 0.1}


def test_a_verdict_rests_on_the_runs_of_one_rule_set_and_names_it():
    today = TODAYS_DAC
    before = {"name": "dac", "absorbing_action": "policy", "absorbing_in_actor_loss": True, "disc": {"bce_weight": 0.5}}
    airl = [_run("airl", seed=s, hardcore=-55.0, normal=300.0, algorithm=TODAYS_AIRL) for s in (0, 1)]
    old = [_run("dac", seed=s, hardcore=-90.0, normal=300.0, algorithm=before) for s in (0, 1)]
    claim = next(c for c in report.CLAIMS if c.paper == "Table 1")
    v = report.verdict_of(claim, airl + old, [])
    assert v.verdict == report.REPRODUCED
    assert v.ours.startswith("hardcore return AIRL -55.0 [-55.0, -55.0] (2) (paper -56.6 outside the interval")
    assert v.ours.endswith("600k steps; runs with policy action in s_a, s_a rows in the actor loss, DAC loss 0.5 x BCE")
    # by how much "above" is above, and whether the seeds tell the two apart
    assert "; AIRL's mean minus DAC's +35.0 [+35.0, +35.0], the interval lies above 0; 600k steps" in v.ours
    new = [_run("dac", seed=2, hardcore=-40.0, normal=300.0, algorithm=today)]  # today's rules decide once they have a run
    v = report.verdict_of(claim, airl + old + new, [])
    assert v.verdict == report.NOT_REPRODUCED  # -40 alone, never pooled with the old runs' -90
    assert "DAC -40.0 (1 seed) (paper -77.2, no interval with 1 seed;" in v.ours
    assert v.ours.endswith("600k steps; runs of today's defaults")
    unfinished = [dict(new[0], complete=False)]  # no finished run of today's rules: the earlier set decides
    assert report.verdict_of(claim, airl + old + unfinished, []).verdict == report.REPRODUCED


def test_table1_verdict_judges_todays_airl_runs_and_names_the_old_ones():
    """AIRL-PPO's runs of the entropy weight before (1.0) and of today's (0.1) never pool; today's decide once
    one has finished, against the DAC runs of their latest rule set."""
    claim = next(c for c in report.CLAIMS if c.paper == "Table 1")
    dac = [_run("dac", seed=s, hardcore=-60.0, normal=300.0, algorithm=TODAYS_DAC) for s in (0, 1)]
    old = [_run("airl", seed=s, hardcore=-90.0, normal=300.0) for s in (0, 1)]  # no entropy weight recorded: 1.0
    v = report.verdict_of(claim, dac + old, [])
    assert v.verdict == report.NOT_REPRODUCED and "AIRL -90.0 [-90.0, -90.0] (2)" in v.ours
    assert v.ours.endswith("600k steps; runs with AIRL reward f - log pi")
    new = [_run("airl", seed=0, hardcore=-50.0, normal=300.0, algorithm=TODAYS_AIRL)]
    v = report.verdict_of(claim, dac + old + new, [])
    assert "AIRL -50.0 (1 seed)" in v.ours  # never pooled with the -90s
    assert v.verdict == report.PARTIAL  # above DAC's -60, but one AIRL seed gives no interval
    assert v.ours.endswith("600k steps; runs of today's defaults")
    assert report.verdict_of(claim, dac + old + [dict(new[0], complete=False)], []).verdict == report.NOT_REPRODUCED


def _hardcore(mean, final_rewards):
    return {"mean": mean, "final_rewards": final_rewards, "lengths": [100] * len(final_rewards)}


def test_table1_verdict_rests_on_the_mean_hardcore_returns_and_walking():
    dac = [_run("dac", seed=s, hardcore=h, normal=300.0) for s, h in ((0, -70.0), (1, -68.0))]  # mean -69
    airl = [_run("airl", seed=s, hardcore=h, normal=n) for s, h, n in ((0, -55.0, 300.0), (1, -63.0, -100.0))]
    airl[0]["final_hardcore_eval"] = _hardcore(-55.0, [-100.0, -100.0, 0.1, 0.2])  # an old record: no "fell"
    airl[1]["final_hardcore_eval"] = _hardcore(-63.0, [-100.0] * 4)
    v = report.judge_domain_shift(dac + airl, _expert)  # mean -59, above -69 by +10 [+5, +15]; one AIRL seed walks
    assert v.verdict == report.REPRODUCED
    assert v.ours.startswith("hardcore return AIRL -59.0 [-63.0, -55.0] (2) (paper -56.6 inside the interval; "
                             "falls 75% [50%, 100%] (2); walks on normal terrain in 1 of 2 seeds), DAC -69.0 "
                             "[-70.0, -68.0] (2) (paper -77.2 outside the interval; falls not recorded; walks on "
                             "normal terrain in 2 of 2 seeds)")
    assert "AIRL's mean minus DAC's +10.0 [+5.0, +15.0], the interval lies above 0" in v.ours
    dac[1]["final_hardcore_eval"]["mean"] = -50.0  # DAC's mean -60: AIRL above by +1, the interval holds 0
    assert report.judge_domain_shift(dac + airl, _expert).verdict == report.PARTIAL
    dac[1]["final_hardcore_eval"]["mean"] = -68.0
    airl[0]["final_eval"]["mean"] = 200.0  # neither AIRL run walks: a higher return is not transfer
    assert report.judge_domain_shift(dac + airl, _expert).verdict == report.PARTIAL
    airl[1]["final_hardcore_eval"]["mean"] = -83.0  # mean -69: not above DAC's
    assert report.judge_domain_shift(dac + airl, _expert).verdict == report.NOT_REPRODUCED
    assert report.judge_domain_shift(dac) is None  # nothing to compare with
    assert report.judge_domain_shift([_run("dac", complete=False, hardcore=0.0)] + airl) is None


def test_sanity_verdict_needs_every_arm_at_ninety_percent():
    runs = [_run(algo, env_id=env, normal=0.95 * _expert(env))
            for env in ("InvertedPendulum-v5", "Hopper-v5") for algo in ("dac", "airl")]
    assert report.judge_sanity(runs, _expert).verdict == report.REPRODUCED
    runs[3]["complete"] = False  # Hopper AIRL still training
    v = report.judge_sanity(runs, _expert)
    assert v.verdict == report.PARTIAL and "AIRL not finished (at 600k of 600k: 95%)" in v.ours
    runs[0]["final_eval"]["mean"] = 0.8 * 1000.0
    assert report.judge_sanity(runs, _expert).verdict == report.NOT_REPRODUCED
    assert report.judge_sanity([], _expert) is None


def test_sample_efficiency_verdict_compares_steps_to_ninety_percent():
    def reach(algo, seed, step):
        return _run(algo, seed=seed, curve=([step, 600_000], [280.0, 280.0]) if step else ([600_000], [0.0]))

    runs = [reach("dac", 0, 40_000), reach("dac", 1, 60_000), reach("airl", 0, 400_000), reach("airl", 1, None)]
    v = report.judge_sample_efficiency(runs, _expert)
    assert v.verdict == report.REPRODUCED
    assert "DAC 40k, 60k (2 seeds); AIRL 400k, never (2 seeds)" in v.ours
    runs[1] = reach("dac", 1, 500_000)  # DAC's slower run after AIRL's first: medians 270k vs never
    assert report.judge_sample_efficiency(runs, _expert).verdict == report.PARTIAL
    runs[0] = reach("dac", 0, None)  # DAC's median never
    assert report.judge_sample_efficiency(runs, _expert).verdict == report.NOT_REPRODUCED


def _pipeline(experiment, pair, seed, dac_airl, airl_only, key):
    spec = next(s for s in grid(experiment, "paper") if s.seed == seed and (s.expert_size, s.augmented_size) == pair)
    return [{**arm, "complete": True, "steps": 600_000, key: {"mean": value}, "final_eval": arm.get("final_eval")
             or {"mean": value}} for arm, value in zip(spec.arms(), (0.0, dac_airl, airl_only))]


@pytest.mark.parametrize("experiment, key, judge", [
    ("augmentation-hardcore", "final_hardcore_eval", report.judge_augmentation_hardcore),
    ("augmentation-normal", "final_eval", report.judge_augmentation_normal)])
def test_augmentation_verdicts_need_every_scale(experiment, key, judge):
    scales = report.AUGMENTATIONS_HARDCORE if experiment == "augmentation-hardcore" else report.AUGMENTATIONS_NORMAL
    first = _pipeline(experiment, scales[0], 0, -50.0, -60.0, key)
    assert judge([]) is None
    v = judge(first)
    assert v.verdict == report.PARTIAL and "-50.0 (1 seed) vs -60.0 (1 seed)" in v.ours and "not run:" in v.ours
    assert "per-seed difference +10.0 (no interval with 1 pair)" in v.ours
    if experiment == "augmentation-hardcore":  # Table 2 prints numbers: each is placed against the interval
        assert "DAC-AIRL paper -59.8, no interval with 1 seed" in v.ours
    every = [r for pair in scales for r in _pipeline(experiment, pair, 0, -50.0, -60.0, key)]
    assert judge(every).verdict == report.PARTIAL  # above at every scale, but one pair per scale: no interval
    every += [r for pair in scales for r in _pipeline(experiment, pair, 2, -52.0, -58.0, key)]
    assert judge(every).verdict == report.REPRODUCED  # per-seed differences +10 and +6 at every scale
    tie = _pipeline(experiment, scales[0], 3, -60.0, -50.0, key)  # scale 1: +10, +6, -10: mean above, holds 0
    v = judge(every + tie)
    assert v.verdict == report.PARTIAL and "per-seed difference +2.0 [-10.0, +10.0], the interval holds 0" in v.ours
    worse = _pipeline(experiment, scales[1], 1, -90.0, -60.0, key)  # seed 1 of scale 2: +10, +6, -30
    v = judge(every + worse)
    assert v.verdict == report.NOT_REPRODUCED
    # paired by seed: the differences +10 and -30, resampled as pairs
    assert "-64.0 [-90.0, -50.0] (3) vs -59.3 [-60.0, -58.0] (3), per-seed difference -4.7 [-30.0, +10.0], the " \
           "interval holds 0" in v.ours
    unpaired = [r for r in worse if r["algo"] != "airl-only"]  # a seed without its AIRL-only does not count
    assert judge(every + unpaired).verdict == report.REPRODUCED


def _before(records):
    """The records of a pipeline whose spec predates every pinned setting: it ran each one's value before."""
    from dacairl.lab.compat import PIPELINE_BEFORE

    return [{**r, "spec": {**r["spec"], "pipeline": {k: v for k, v in r["spec"]["pipeline"].items()
                                                     if k not in PIPELINE_BEFORE}}} for r in records]


def test_pipelines_of_two_rule_sets_never_share_a_row_or_a_verdict():
    """Pipelines run before and after a default changed: each rule set has its own Table 2 and Fig. 8 rows
    (today's first, the older named), and a verdict rests on today's once one of its pipelines has finished."""
    pair = report.AUGMENTATIONS_HARDCORE[2]  # 30k -> 300k
    old = _before(_pipeline("augmentation-hardcore", pair, 0, -80.0, -97.0, "final_hardcore_eval")
                  + _pipeline("augmentation-hardcore", pair, 1, -81.0, -95.0, "final_hardcore_eval"))
    today = _pipeline("augmentation-hardcore", pair, 0, -60.0, -50.0, "final_hardcore_eval")
    block = report.table2_block(old + today)
    named = "policy action in s_a, s_a rows in the actor loss, AIRL reward f - log pi, DAC loss 0.5 x BCE"
    rows = [line for line in block.splitlines() if line.startswith("| 30k -> 300k | ")]
    assert rows[0].startswith("| 30k -> 300k | defaults | -45.1 | -57.3 | -60.0 (1 seed) | -50.0 (1 seed) |")
    assert rows[1].startswith(f"| 30k -> 300k | {named} | -45.1 | -57.3 | -80.5 [")
    assert rows[1].endswith("| 2 seeds, finished |") and rows[0].endswith("| 1 seed, finished |")
    v = report.judge_augmentation_hardcore(old + today)  # today's: DAC-AIRL below AIRL-only
    assert v.verdict == report.NOT_REPRODUCED and "-60.0 (1 seed) vs -50.0 (1 seed)" in v.ours
    assert "before" not in v.ours
    v = report.judge_augmentation_hardcore(old)  # only the older rule set finished: named in the verdict
    assert "-80.5 [" in v.ours and f"pipelines with {named} (the project's defaults before)" in v.ours
    normal = _before(_pipeline("augmentation-normal", (30_000, 300_000), 0, 280.0, 100.0, "final_eval"))
    fig8 = report.fig8_block(normal + _pipeline("augmentation-normal", (30_000, 300_000), 0, 250.0, 290.0,
                                                "final_eval"), expert=300.0)
    rows = [line for line in fig8.splitlines() if line.startswith("| 30k -> 300k | ")]
    assert rows[0].startswith("| 30k -> 300k | defaults | 0.0 (1 seed) | 250.0 (1 seed) | 290.0 (1 seed) |")
    assert rows[1].startswith(f"| 30k -> 300k | {named} | 0.0 (1 seed) | 280.0 (1 seed) | 100.0 (1 seed) |")


def test_reward_transfer_verdict_compares_ppo_on_g_with_ppo_on_d():
    def arm(algo, seed, hardcore, complete=True):
        return {"algo": algo, "learner": "ppo", "seed": seed, "env_id": "BipedalWalker-v3", "complete": complete,
                "steps": 600_000,
                "target_steps": 600_000, "final_hardcore_eval": {"mean": hardcore}, "final_eval": {"mean": hardcore}}

    g = [arm("airl-g", 0, -60.0), arm("airl-g", 1, -40.0)]
    d = [arm("dac-d", 0, -80.0), arm("dac-d", 1, -90.0)]
    assert report.judge_reward_transfer([]) is None
    for pending in (g, g + [arm("dac-d", 0, -200.0, complete=False)]):  # DAC's arm has no finished run
        v = report.judge_reward_transfer(pending)
        assert v.verdict == report.NOT_YET_RUN and v.ours.endswith("no finished run on D yet"), v.ours
    v = report.judge_reward_transfer(g + d + [arm("env", 0, 10.0)])
    assert v.verdict == report.REPRODUCED
    assert v.ours.startswith("hardcore return of PPO on g -50.0 [") and "on D -85.0 [" in v.ours
    assert "on the env reward 10.0 (1 seed)" in v.ours and v.ours.endswith("; 600k steps")
    assert "; g's mean minus D's +35.0 [+20.0, +50.0], the interval lies above 0; 600k steps" in v.ours
    assert report.judge_reward_transfer([g[0]] + d[:1] + [arm("dac-d", 2, 0.0)]).verdict == report.NOT_REPRODUCED
    close = [arm("dac-d", 0, -55.0), arm("dac-d", 1, -70.0)]  # g's mean above by +12.5, the interval holds 0
    v = report.judge_reward_transfer(g + close)
    assert v.verdict == report.PARTIAL and "the interval holds 0" in v.ours
    block = report.transfer_block([*g, *d, arm("env", 0, 10.0), arm("airl-g", 2, -300.0, complete=False)])
    rows = [line for line in block.splitlines() if line.startswith("| PPO on")]
    assert [r.split(" |")[0] for r in rows] == ["| PPO on AIRL's g (ppo)", "| PPO on AIRL's g (ppo)",
                                                "| PPO on DAC's D (ppo)", "| PPO on the env reward (ppo)"]
    assert "1 seed, 0 finished; at 600k of 600k steps" in rows[1]


def _mixed(alpha, seed, normal_curve, hardcore_curve):
    spec = next(s for s in grid("alpha-sweep", "paper") if s.seed == seed and s.algorithm_config().alpha == alpha)
    return _run("mixed", seed=seed, learner="sac", normal=normal_curve[-1], hardcore=hardcore_curve[-1],
                curve=(range(len(normal_curve)), normal_curve), hardcore_curve=hardcore_curve, spec=spec.to_dict(),
                run_id=spec.run_id)


def test_alpha_sweep_verdict_needs_a_walking_mix_near_minus_40():
    standing = _mixed(0.25, 0, [-20.0] * 5, [-25.0] * 5)
    v = report.judge_alpha_sweep([standing], _expert)  # 0.5 and 0.75 could still meet it
    assert v.verdict == report.PARTIAL and v.ours.startswith("no 0 < alpha < 1 walks")
    assert v.ours.endswith("; alpha 0.5, 0.75 not finished yet")
    training = dict(_mixed(0.5, 0, [300.0] * 5, [-30.0] * 5), complete=False)  # still training: counts not
    assert report.judge_alpha_sweep([standing, training], _expert).verdict == report.PARTIAL
    every = [standing, _mixed(0.5, 0, [-100.0] * 5, [-100.0] * 5), _mixed(0.75, 0, [100.0] * 5, [-70.0] * 5)]
    v = report.judge_alpha_sweep(every, _expert)
    assert v.verdict == report.NOT_REPRODUCED and "the closest, alpha 0.75" in v.ours
    assert "not finished" not in v.ours
    walks_short = every[:2] + [_mixed(0.75, 0, [290.0] * 5, [-70.0] * 5)]
    assert report.judge_alpha_sweep(walks_short, _expert).verdict == report.NOT_REPRODUCED
    v = report.judge_alpha_sweep(walks_short[1:], _expert)  # alpha 0.25 not finished: it could still
    assert v.verdict == report.PARTIAL and v.ours.endswith("; alpha 0.25 not finished yet")
    walking = _mixed(0.75, 0, [290.0] * 5, [-45.0] * 5)
    v = report.judge_alpha_sweep([standing, walking], _expert)
    assert v.verdict == report.REPRODUCED and "alpha 0.75: hardcore -45.0 (1 seed), normal 290.0 (1 seed)" in v.ours
    assert "paper -40.0, no interval with 1 seed" in v.ours
    second = _mixed(0.75, 1, [290.0] * 5, [-35.0] * 5)
    assert "hardcore -40.0 [-45.0, -35.0] (2)" in report.judge_alpha_sweep([walking, second], _expert).ours
    assert "paper -40.0 inside the interval" in report.judge_alpha_sweep([walking, second], _expert).ours
    falling = _mixed(0.75, 0, [290.0] * 5, [-80.0] * 5)
    assert report.judge_alpha_sweep([standing, falling], _expert).verdict == report.PARTIAL  # 0.5 to come
    assert report.judge_alpha_sweep([standing, falling, every[1]], _expert).verdict == report.NOT_REPRODUCED
    assert report.judge_alpha_sweep([_mixed(1.0, 0, [300.0] * 5, [-30.0] * 5)], _expert) is None  # pure DAC


def test_a_claim_without_paper_runs_is_lab_size_only_or_not_yet_run():
    claim = next(c for c in report.CLAIMS if c.paper == "Table 1")
    lab = [_run("dac", hardcore=-60.0, steps=50_000), _run("airl", hardcore=-50.0, normal=300.0, steps=50_000)]
    v = report.verdict_of(claim, [], lab)
    assert v.verdict == report.LAB_SIZE_ONLY and v.ours.startswith("`--size lab` only: hardcore return AIRL -50.0")
    assert report.verdict_of(claim, [], []).verdict == report.NOT_YET_RUN
    running = [_run("dac", complete=False, hardcore=0.0, steps=120_000), _run("airl", complete=False, steps=230_000)]
    v = report.verdict_of(claim, running, [])
    assert v.verdict == report.NOT_YET_RUN
    assert v.ours == "no finished run; at the paper's budget 2 runs still training, the furthest at 230k of 600k steps"
    v = report.verdict_of(claim, running[:1], lab)  # the lab's verdict, and the paper-size run on its way
    assert v.verdict == report.LAB_SIZE_ONLY
    assert v.ours.endswith("; at the paper's budget 1 run still training, the furthest at 120k of 600k steps")
    assert report.verdict_of(claim, lab, []).verdict == report.PARTIAL  # above, with one seed: no interval
    fig10 = next(c for c in report.CLAIMS if c.paper == "Fig. 10")  # its rule reads only 0 < alpha < 1
    ends = [_mixed(0.0, 0, [-30.0] * 5, [-20.0] * 5), _mixed(0.25, 0, [-30.0] * 5, [-20.0] * 5)]
    ends[1].update(complete=False, steps=230_000)
    v = report.verdict_of(fig10, ends, [])
    assert v.verdict == report.NOT_YET_RUN
    assert v.ours == ("no finished run decides it; at the paper's budget 1 run finished and 1 still training, the "
                      "furthest at 230k of 600k steps")
    v = report.verdict_of(fig10, ends[:1], [])
    assert v.ours == "no finished run decides it; at the paper's budget 1 run finished"


def test_claims_table_has_one_row_per_claim_and_its_rules():
    text = report.claims_section()
    for claim in report.CLAIMS:
        assert f"| {claim.paper} | {claim.claim} |" in text and f"- {claim.paper}: {claim.rule}." in text
    assert {c.paper for c in report.CLAIMS} == {"Fig. 2", "Fig. 6", "Table 1", "Fig. 8", "Table 2", "Fig. 10",
                                                "beyond"}


def test_speed_section_shows_the_update_profile_when_recorded(monkeypatch, tmp_path):
    record = json.loads((report.ASSETS / "results" / "sac_throughput.json").read_text())
    record.pop("update_profile", None)
    (tmp_path / "results").mkdir()
    (tmp_path / "results" / "sac_throughput.json").write_text(json.dumps(record))
    monkeypatch.setattr(report, "ASSETS", tmp_path)
    assert "One update alone" not in report.speed_section()
    record.update(update_profile={"updates": 200, "update_ms": 7.25, "matmul_fraction": 0.481,
                                  "optimizer_fraction": 0.14}, env_step_ms_at_2x_sb3=6.42)
    (tmp_path / "results" / "sac_throughput.json").write_text(json.dumps(record))
    text = report.speed_section()
    assert "takes 7.2 ms: matrix products 48% of it, Adam 14%" in text and "would have 6.4 ms" in text


def test_speed_sections_show_each_sides_share_of_the_matmul_ceiling_when_recorded(monkeypatch, tmp_path):
    shipped = report.ASSETS / "results"
    (tmp_path / "results").mkdir()
    monkeypatch.setattr(report, "ASSETS", tmp_path)
    for name, section in (("sac_throughput", report.speed_section), ("dac_airl_throughput", report.imitation_speed_section)):
        record = json.loads((shipped / f"{name}.json").read_text())
        for key in ("share_of_ceiling", "matmul_ceiling_gflops_256", "flops_note"):
            record.pop(key, None)
        (tmp_path / "results" / f"{name}.json").write_text(json.dumps(record))
        assert "predates the share-of-ceiling fields" in section()
        shares = {k: 0.1 + i / 100 for i, k in enumerate(record["median_env_steps_per_s"])}
        record.update(share_of_ceiling=shares, matmul_ceiling_gflops_256={"runs": [120.0], "median": 120.0},
                      flops_note="peers credited with our counts")
        (tmp_path / "results" / f"{name}.json").write_text(json.dumps(record))
        text = section()
        assert "predates" not in text and "(120.0 GFLOP/s)" in text and "peers credited" in text
        assert all(f"{100 * v:.0f}%" in text for v in shares.values()), (name, text)
    assert report._share(0.309) == "31%" and report._share(0.009) == "0.9%" and report._share(None) == "-"
    # a load above the core count is said: the speeds are those of a shared machine
    record["loadavg_1min_after_each"] = [1.0, 2.6]
    (tmp_path / "results" / "dac_airl_throughput.json").write_text(json.dumps(record))
    cores = record["provenance"]["machine"]["cores"]
    assert f"(more than its {cores} cores: the machine ran other work too" in report.imitation_speed_section()
    record["loadavg_1min_after_each"] = [0.5 * cores]
    (tmp_path / "results" / "dac_airl_throughput.json").write_text(json.dumps(record))
    assert "other work" not in report.imitation_speed_section()


def test_results_section_reads_the_published_records(monkeypatch, tmp_path):
    from dacairl.lab import results
    from dacairl.lab.records import append_record

    spec = grid("domain-shift", "paper")[0]
    append_record(tmp_path / "domain-shift-paper.jsonl", {
        "run_id": spec.run_id, "experiment": spec.experiment, "size": "paper", "algo": "dac", "learner": "td3",
        "env_id": spec.env_id, "seed": 0, "spec": spec.to_dict(), "steps": 600_000, "complete": True,
        "target_steps": 600_000, "final_eval": {"mean": 301.25}, "curve": {"step": [10_000, 20_000], "eval/return_mean": [100.0, 290.0]},
        "final_hardcore_eval": {"mean": -60.0, "seeds": [42, 1126, 1140, 37], "returns": [-50.0, -55.0, -65.0, -70.0]}})
    monkeypatch.setattr(results, "RESULTS_DIR", tmp_path)
    text = report.results_section()
    # the last two: no hardcore curve, the mean of the normal curve's (at most 5) evaluations
    assert ("| dacairl DAC (td3) | -50.0 (1 seed) | -55.0 (1 seed) | -65.0 (1 seed) | -70.0 (1 seed) | -60.0 (1 seed) "
            "| 301.2 (1 seed) | - | 195.0 (1 seed) | 1 seed, finished |") in text
    assert "| paper AIRL | -50.9 | -56.7 | -57.3 | -58.5 | -56.6 |" in text
    assert "| dacairl DAC (td3) | 0 | 20,000 | 20,000 | 301.2 |" in text


def _arm(arm, complete, steps, final, hardcore, curve):
    return {**arm, "complete": complete, "steps": steps, "final_eval": {"mean": final},
            "final_hardcore_eval": {"mean": hardcore}, "curve": {"step": curve[0], "eval/return_mean": curve[1]}}


def test_results_section_shows_the_augmentation_experiments(monkeypatch, tmp_path):
    """Table 2 beside the paper's (one scale finished, one running, one not run) and Fig. 8's normal-terrain finals."""
    from dacairl.lab import results
    from dacairl.lab.records import append_record

    monkeypatch.setattr(results, "RESULTS_DIR", tmp_path)
    assert "Table 2" not in report.results_section() and "Fig. 8" not in report.results_section()
    hard = grid("augmentation-hardcore", "paper")
    finished, running = hard[0].arms(), hard[1].arms()  # seed 0 of 5k -> 100k and of 30k -> 150k
    for arm, hc in zip(finished, (-80.0, -50.0, -61.0)):
        append_record(tmp_path / "augmentation-hardcore-paper.jsonl",
                      _arm(arm, True, 600_000, 100.0, hc, ([10_000], [100.0])))
    append_record(tmp_path / "augmentation-hardcore-paper.jsonl",
                  _arm(running[0], False, 600_000, 90.0, -70.0, ([600_000], [90.0])))
    append_record(tmp_path / "augmentation-hardcore-paper.jsonl",
                  _arm(running[1], False, 250_000, 80.0, -66.0, ([250_000], [80.0])))
    normal = grid("augmentation-normal", "paper")[1]  # 30k -> 300k, seed 0
    for arm, final in zip(normal.arms(), (250.0, 285.0, 200.0)):
        curve = ([100_000, 600_000], [280.0, final]) if arm["algo"] == "dac-airl" else ([600_000], [final])
        append_record(tmp_path / "augmentation-normal-paper.jsonl", _arm(arm, True, 600_000, final, -60.0, curve))
    text = report.results_section()
    assert "| 5k -> 100k | defaults | -59.8 | -62.1 | -50.0 (1 seed) | -61.0 (1 seed) | -80.0 (1 seed) | 1 seed, finished |" in text
    assert ("| 30k -> 150k | defaults | -52.7 | -60.6 | -66.0 (1 seed) | - | -70.0 (1 seed) | 1 seed, 0 finished; seed 0 DAC-AIRL "
            "at 250k of 600k |") in text
    assert "| 30k -> 300k | - | -45.1 | -57.3 | - | - | - | not run |" in text
    assert "| average | defaults | -52.5 | -60.0 | - | - | | |" in text
    card = json.loads((report.ASSETS / "experts" / "BipedalWalker-v3.json").read_text())
    assert f"first evaluation at or above 90% of the expert ({0.9 * card['evaluation']['return_mean']:.1f})" in text
    assert ("| 30k -> 300k | defaults | 250.0 (1 seed) | 285.0 (1 seed) | 200.0 (1 seed) | 100,000 | not within 600,000 | "
            "1 seed, finished |") in text
    assert text.index("Table 2") < text.index("Fig. 8")


def test_each_size_of_augmentation_results_has_its_block_naming_its_budget(monkeypatch, tmp_path):
    from dacairl.lab import results
    from dacairl.lab.records import append_record

    monkeypatch.setattr(results, "RESULTS_DIR", tmp_path)
    lab = grid("augmentation-hardcore", "lab")[2]  # 30k -> 300k: DAC 100k steps, AIRL 600k
    for arm, hc in zip(lab.arms(), (-90.0, -55.0, -65.0)):
        append_record(tmp_path / "augmentation-hardcore-lab.jsonl",
                      _arm(arm, True, arm["target_steps"], 100.0, hc, ([arm["target_steps"]], [100.0])))
    text = report.results_section()
    assert "`--size lab`: DAC 100k steps, each AIRL run 600k (the paper: 600k each; a reduced-budget stand-in)" in text
    assert "| 30k -> 300k | defaults | -45.1 | -57.3 | -55.0 (1 seed) | -65.0 (1 seed) | -90.0 (1 seed) | 1 seed, finished |" in text
    paper = grid("augmentation-hardcore", "paper")[2]
    for arm in paper.arms():  # a paper-size record gets its block, first; the lab block stays
        append_record(tmp_path / "augmentation-hardcore-paper.jsonl",
                      _arm(arm, True, 600_000, 100.0, -50.0, ([600_000], [100.0])))
    text = report.results_section()
    assert "`--size paper`: DAC 600k steps, each AIRL run 600k." in text and "-55.0" in text
    assert text.index("`--size paper`") < text.index("`--size lab`")
    # a pipeline spec from before the zero-action default (its settings lack the field) ran the old rule
    old = {**paper.to_dict(), "pipeline": {k: v for k, v in paper.to_dict()["pipeline"].items()
                                           if k != "absorbing_action"}}
    assert "DAC with policy action in s_a (the project's defaults before" in report._pipeline_budget(
        [{**a, "spec": old} for a in paper.arms()], "paper")
    assert "s_a" not in report._pipeline_budget(paper.arms(), "paper")
    # one from before AIRL's entropy weight 0.1 ran 1.0: named as AIRL's, not as DAC's
    old = {**paper.to_dict(), "pipeline": {k: v for k, v in paper.to_dict()["pipeline"].items()
                                           if k != "airl_entropy_weight"}}
    assert report._pipeline_budget([{**a, "spec": old} for a in paper.arms()], "paper").endswith(
        "600k; AIRL reward f - log pi (the project's defaults before; see docs/findings/)")


def test_table2_average_over_the_papers_scales(monkeypatch, tmp_path):

    records = [_arm(arm, True, 600_000, 0.0, hc, ([600_000], [0.0]))
               for spec, (dac_airl, airl_only) in zip(grid("augmentation-hardcore", "paper")[:3],
                                                      ((-50.0, -60.0), (-40.0, -62.0), (-30.0, -64.0)))
               for arm, hc in zip(spec.arms(), (-90.0, dac_airl, airl_only))]
    block = report.table2_block(records)
    assert "| average | defaults | -52.5 | -60.0 | -40.0 | -62.0 | | |" in block
    assert block.count("| 1 seed, finished |") == 3 + 9  # the scales, then each of their arms


def test_a_seed_still_training_never_stands_in_for_a_finished_one():
    """Seed 0 of 5k -> 100k finished, seed 1's DAC is at 10k: the cells and the average hold seed 0's arms, the
    runs column names seed 1's progress, and the outcome table shows the running DAC as a row of its own."""
    specs = [s for s in grid("augmentation-hardcore", "paper") if s.seed in (0, 1)]
    finished = [_arm(arm, True, 600_000, 300.0, hc, ([600_000], [300.0]))
                for spec in specs if spec.seed == 0 for arm, hc in zip(spec.arms(), (-90.0, -50.0, -60.0))]
    seed1 = next(s for s in specs if s.seed == 1 and (s.expert_size, s.augmented_size) == (5_000, 100_000))
    running = _arm(seed1.arms()[0], False, 10_000, -100.2, -100.2, ([10_000], [-100.2]))
    block = report.table2_block(finished + [running])
    assert "| 5k -> 100k | defaults | -59.8 | -62.1 | -50.0 (1 seed) | -60.0 (1 seed) | -90.0 (1 seed) | 2 seeds, " \
           "1 finished; seed 1 DAC at 10k of 600k |" in block
    assert "| average | defaults | -52.5 | -60.0 | -50.0 | -60.0 | | |" in block
    dac_rows = [line for line in block.splitlines() if line.startswith("| 5k -> 100k | defaults | DAC | ")]
    assert len(dac_rows) == 2 and dac_rows[0].startswith("| 5k -> 100k | defaults | DAC | -90.0 (1 seed) |")
    assert dac_rows[0].endswith("| 1 seed, finished |") and dac_rows[1].startswith(
        "| 5k -> 100k | defaults | DAC | -100.2 (1 seed) |") and dac_rows[1].endswith("at 10k of 600k steps |")


def test_results_section_shows_the_alpha_sweep_and_its_budget(monkeypatch, tmp_path):
    from dacairl.lab import results

    lines = []
    for spec in grid("alpha-sweep", "lab")[:2]:  # alpha 0 finished, alpha 0.25 running
        done = spec.algorithm_config().alpha == 0.0
        lines.append(json.dumps({
            "run_id": spec.run_id, "experiment": spec.experiment, "size": "lab", "algo": "mixed", "learner": "sac",
            "env_id": spec.env_id, "seed": 0, "spec": spec.to_dict(), "steps": 50_000 if done else 20_000,
            "complete": done, "target_steps": 50_000, "final_eval": {"mean": 250.0 if done else 10.0},
            "final_hardcore_eval": {"mean": -80.0 if done else -100.0},
            "curve": {"step": [10_000, 20_000], "eval/return_mean": [200.0, 300.0],
                      "eval/hardcore_return_mean": [-90.0, -70.0]}}))
    (tmp_path / "alpha-sweep-lab.jsonl").write_text("\n".join(lines) + "\n")
    monkeypatch.setattr(results, "RESULTS_DIR", tmp_path)
    text = report.results_section()
    assert "**Fig. 10 (alpha sweep)**" in text and "50k steps per run (the paper: 600k; a reduced-budget stand-in)" in text
    assert ("| 0 | defaults | -80.0 (1 seed) | -80.0 (1 seed) | - | - | - | - | 250.0 (1 seed) | 250.0 (1 seed) "
            "| 1 seed, finished |") in text
    assert ("| 0.25 | defaults | -100.0 (1 seed) | -80.0 (1 seed) | - | - | - | - | 10.0 (1 seed) | 250.0 (1 seed) "
            "| 1 seed, 0 finished; at 20k of 50k steps |") in text


def test_alpha_sweep_with_two_seeds_shows_each_run_beside_the_mean(monkeypatch, tmp_path):
    from dacairl.lab import results

    specs = [s for s in grid("alpha-sweep", "lab") if s.algorithm_config().alpha == 0.75]
    assert [s.seed for s in specs] == [0, 1]
    lines = [json.dumps({
        "run_id": spec.run_id, "experiment": spec.experiment, "size": "lab", "algo": "mixed", "learner": "sac",
        "env_id": spec.env_id, "seed": spec.seed, "spec": spec.to_dict(), "steps": 50_000, "complete": True,
        "target_steps": 50_000, "final_eval": {"mean": normal}, "final_hardcore_eval": {"mean": hardcore},
        "curve": {"step": [50_000], "eval/return_mean": [normal], "eval/hardcore_return_mean": [hardcore]}})
        for spec, normal, hardcore in zip(specs, (300.0, -100.0), (-40.0, -110.0))]
    (tmp_path / "alpha-sweep-lab.jsonl").write_text("\n".join(lines) + "\n")
    monkeypatch.setattr(results, "RESULTS_DIR", tmp_path)
    text = report.results_section()
    assert "| per seed: hardcore / normal | runs |" in text
    assert ("| 0.75 | defaults | -75.0 [-110.0, -40.0] (2) | -75.0 [-110.0, -40.0] (2) | - | - | - | - | "
            "100.0 [-100.0, 300.0] (2) | 100.0 [-100.0, 300.0] (2) | s0 -40.0 / 300.0; s1 -110.0 / -100.0 | "
            "2 seeds, finished |") in text


def test_tables_of_several_seeds_show_intervals_counts_and_falls(monkeypatch, tmp_path):
    from dacairl.lab import results
    from dacairl.lab.stats import summarize

    specs = [s for s in grid("domain-shift", "paper") if s.algo == "airl"][:4]
    returns = (-101.3, -95.7, -82.8, -98.2)
    lines = [json.dumps({
        "run_id": spec.run_id, "experiment": spec.experiment, "size": "paper", "algo": "airl", "learner": "ppo",
        "env_id": spec.env_id, "seed": spec.seed, "spec": spec.to_dict(), "steps": 600_000, "complete": True,
        "target_steps": 600_000, "final_eval": {"mean": 300.0, "final_rewards": [0.1], "lengths": [1600]},
        "final_hardcore_eval": {"mean": ret, "seeds": [42], "returns": [ret], "lengths": [100 + spec.seed],
                                "final_rewards": [-100.0 if spec.seed else 0.2]},
        "curve": {"step": [600_000], "eval/return_mean": [300.0]}}) for spec, ret in zip(specs, returns)]
    (tmp_path / "domain-shift-paper.jsonl").write_text("\n".join(lines) + "\n")
    monkeypatch.setattr(results, "RESULTS_DIR", tmp_path)
    text = report.results_section()
    cell = str(summarize(returns))
    assert cell.endswith("(4)") and "[" in cell
    falls = summarize([0.0, 100.0, 100.0, 100.0]).format(0, "%")
    assert (f"| dacairl AIRL (ppo) | {cell} | {falls} | {summarize([100, 101, 102, 103]).format(0)} | - | - | "
            "300.0 [300.0, 300.0] (4) | 0% [0%, 0%] (4) | 4 seeds, finished |") in text


def _tuning(setting, seed, final, last, experiment="airl-tuning"):
    return _run("airl", seed=seed, normal=final, curve=([1, 2, 3, 4, 5], [last] * 4 + [final]),
                experiment=experiment, spec={"overrides": [list(kv) for kv in setting]})


def test_airl_tuning_verdict_counts_seeds_at_the_target_per_setting():
    default = [_tuning((), s, 290.0, 200.0, "domain-shift") for s in range(4)]  # last 5 below 250
    assert report.judge_airl_tuning(default) is None  # not yet run until an airl-tuning run finished
    tuned = (("entropy_weight", 0.1),)
    two = [_tuning(tuned, s, 290.0, 270.0) for s in (0, 1)]
    v = report.judge_airl_tuning(default + two)
    assert v.verdict == report.PARTIAL  # 2 of 2 at the target: seeds 2 and 3 could still make 3 of 4
    assert v.ours.startswith("entropy_weight=0.1 (today's default): 2 of 2 seeds at the target")
    assert "entropy_weight=1.0 (the default before): 0 of 4 seeds at the target" in v.ours
    claim = next(c for c in report.CLAIMS if c.paper == "beyond")
    assert report.verdict_of(claim, default + two, []) == v  # the claim compares the entropy weights itself
    three = two + [_tuning(tuned, 2, 285.0, 260.0), _tuning(tuned, 3, 100.0, 100.0)]
    assert report.judge_airl_tuning(default + three).verdict == report.REPRODUCED
    missed = [_tuning(tuned, s, 290.0 if s == 0 else 100.0, 270.0) for s in range(4)]
    assert report.judge_airl_tuning(default + missed).verdict == report.NOT_REPRODUCED
    claim = next(c for c in report.CLAIMS if c.paper == "beyond")
    assert report.verdict_of(claim, default, []).verdict == report.NOT_YET_RUN


def test_airl_tuning_settings_with_list_values_group_and_the_findings_table_marks_the_target():
    """Overrides read from JSON hold lists (hidden sizes): they must group as one setting."""
    small = (("disc.reward_hidden", [32, 32]),)
    runs = [_tuning(small, s, 290.0, 270.0) for s in (0, 1)] + [_tuning((), 0, 100.0, 90.0, "domain-shift")]
    v = report.judge_airl_tuning(runs)
    # a variant that leaves the entropy weight out ran with 1.0, the default before, and says so
    assert "disc.reward_hidden=(32, 32), entropy_weight=1.0: 2 of 2 seeds at the target" in v.ours
    assert report._setting(runs[0]) == report._setting(runs[1]) == (("disc.reward_hidden", (32, 32)),
                                                                      ("entropy_weight", 1.0))


def test_table1_airl_row_of_todays_default_holds_the_airl_tuning_runs_that_train_as_domain_shifts(monkeypatch,
                                                                                                  tmp_path):
    """airl-tuning's entropy_weight=0.1 runs train exactly as domain-shift's AIRL runs do now: they are Table 1's
    AIRL (ppo) row (and its verdict's AIRL runs), beside domain-shift's own runs of the entropy weight before; a
    run of another airl-tuning setting (the 32x32 discriminator) is not."""
    from dataclasses import replace

    from dacairl.lab import compat, results

    def record(spec, hardcore, normal=300.0):
        return json.dumps({
            "run_id": spec.run_id, "experiment": spec.experiment, "size": "paper", "algo": spec.algo,
            "learner": spec.learner, "env_id": spec.env_id, "seed": spec.seed, "spec": spec.to_dict(),
            "steps": 600_000, "complete": True, "target_steps": 600_000, "final_eval": {"mean": normal},
            "final_hardcore_eval": {"mean": hardcore, "seeds": [42], "returns": [hardcore]},
            "curve": {"step": [600_000], "eval/return_mean": [normal]}}) + "\n"

    domain = grid("domain-shift", "paper")
    dac, airl = (next(s for s in domain if s.algo == algo and s.seed == 0) for algo in ("dac", "airl"))
    old = replace(airl, overrides=compat.unpinned("airl", "ppo", airl.overrides)[-1])  # before the pin: 1.0
    tuning = {s.overrides: s for s in grid("airl-tuning", "paper") if s.seed == 0}
    tuned, small = tuning[(("entropy_weight", 0.1),)], tuning[(("disc.potential_hidden", (32, 32)),
                                                               ("disc.reward_hidden", (32, 32)),
                                                               ("entropy_weight", 0.1))]
    (tmp_path / "domain-shift-paper.jsonl").write_text(record(dac, -60.0) + record(old, -91.0))
    (tmp_path / "airl-tuning-paper.jsonl").write_text(record(tuned, -42.0) + record(small, -77.7))
    monkeypatch.setattr(results, "RESULTS_DIR", tmp_path)
    text = report.results_section()
    assert "| dacairl AIRL (ppo) | -42.0 (1 seed) |" in text
    assert "| dacairl AIRL (ppo, AIRL reward f - log pi) | -91.0 (1 seed) |" in text
    assert text.index("| dacairl AIRL (ppo) |") < text.index("| dacairl AIRL (ppo, AIRL reward f - log pi) |")
    assert "-77.7" not in text  # another setting than today's default
    assert ("The AIRL (ppo) rows hold airl-tuning's `entropy_weight=0.1` runs (seed 0; "
            "`assets/results/airl-tuning-paper.jsonl`)") in text
    assert "`python -m dacairl sweep domain-shift --size paper --algo airl` would train them in domain-shift" in text
    claim = next(c for c in report.CLAIMS if c.paper == "Table 1")
    v = report.verdict_of(claim, report._records(claim, "paper"), [])
    assert v.verdict == report.PARTIAL and v.ours.startswith("hardcore return AIRL -42.0 (1 seed)")
    # once domain-shift has its own run of that spec, it is the row's run, not airl-tuning's
    with open(tmp_path / "domain-shift-paper.jsonl", "a") as f:
        f.write(record(airl, -55.5))
    text = report.results_section()
    assert "| dacairl AIRL (ppo) | -55.5 (1 seed) |" in text and "-42.0" not in text
    assert "airl-tuning's" not in text


def test_the_results_prose_quotes_only_numbers_its_tables_show():
    assert report.unbacked_numbers() == {}, "edit the prose of docs/results.md: the tables moved"


def test_unbacked_numbers_finds_a_quoted_result_no_table_shows(tmp_path):
    page, other = tmp_path / "results.md", tmp_path / "README.md"
    page.write_text("DAC averages -77.3 and AIRL -80.8, Fig. 8 190.6; not counted: 600k, -40, seed 1126, alpha 0.75,\n"
                    "v1.2.3, x2.5y\n<!-- results:start -->\n| DAC | -77.3 [-82.3, -72.3] (2) |\n<!-- results:end -->\n")
    other.write_text("<!-- claims:start -->\n| Fig. 8 | 190.6 |\n<!-- claims:end -->\nprose -80.8 is not a source\n")
    assert report.unbacked_numbers({page: (page,)}) == {page: ["-80.8", "190.6"]}
    assert report.unbacked_numbers({page: (page, other)}) == {page: ["-80.8"]}
    page.write_text(page.read_text().replace("AIRL -80.8", "AIRL fell"))
    assert report.unbacked_numbers({page: (page, other)}) == {}


def test_cli_report_names_prose_that_quotes_a_number_no_table_shows(tmp_path, monkeypatch):
    page = tmp_path / "page.md"
    page.write_text(report.render("DAC averages -71.9.\n<!-- claims:start -->\n<!-- claims:end -->\n", ["claims"]))
    assert "-71.9" not in report.claims_section()  # the prose quotes a number no table shows
    monkeypatch.setattr(report, "GENERATED", {page: ("claims",)})
    monkeypatch.setattr(report, "QUOTING", {page: (page,)})
    monkeypatch.setattr("dacairl.ui.cli.ROOT", tmp_path)
    monkeypatch.setattr("dacairl.ui.cli.write_figures", lambda out: [])
    code, out, err = cli(["report", "--check"])
    assert code == 2 and out == ""
    assert err == ("error: prose quotes numbers that no generated table shows: page.md quotes -71.9; "
                   "edit the prose\n")
    code, out, err = cli(["report", "--json"])
    assert code == 0 and json.loads(out) == {"rewritten": [], "unbacked": {"page.md": ["-71.9"]}, "figures": []}
    assert err == ("warning: prose quotes numbers that no generated table shows any more: page.md quotes -71.9; "
                   "edit the prose\n")


def _horizon(setting, seed, final, experiment="airl-horizon", lengths=None):
    """A Hopper-v5 AIRL-PPO record of ``setting`` (its overrides) ending at ``final``."""
    record = _run("airl", env_id="Hopper-v5", seed=seed, normal=final, experiment=experiment,
                  spec={"overrides": [list(kv) for kv in setting]})
    if lengths is not None:
        record["final_eval"]["lengths"] = lengths
    return record


TODAY, FIXED = (("entropy_weight", 0.1),), (("entropy_weight", 0.1), ("fixed_horizon", True))


def test_airl_horizon_verdict_counts_the_fixed_horizon_seeds_at_the_experts_return():
    ends = [_horizon(TODAY, s, 200.0, "sanity") for s in range(4)]
    assert report.judge_airl_horizon(ends, _expert) is None  # not yet run until an airl-horizon run finished
    two = [_horizon(FIXED, s, 2900.0) for s in (0, 1)]
    v = report.judge_airl_horizon(ends + two, _expert)
    assert v.verdict == report.PARTIAL  # 2 of 2: seeds 2 and 3 could still make 3 of 4
    assert v.ours.startswith("episodes end at a fall, entropy weight 0.1: 0 of 4 seeds at 90% of the expert "
                             "(7% [7%, 7%] (4))")
    assert "episodes go on after a fall, entropy weight 0.1: 2 of 2 seeds at 90% of the expert" in v.ours
    three = two + [_horizon(FIXED, 2, 2800.0), _horizon(FIXED, 3, 100.0)]
    assert report.judge_airl_horizon(ends + three, _expert).verdict == report.REPRODUCED
    missed = [_horizon(FIXED, s, 2900.0 if s == 0 else 100.0) for s in range(4)]
    assert report.judge_airl_horizon(ends + missed, _expert).verdict == report.NOT_REPRODUCED
    # runs whose episodes end at a fall never decide it, however well they do
    at_expert = [_horizon(TODAY, s, 3000.0, "sanity") for s in range(4)]
    assert report.judge_airl_horizon(at_expert + missed, _expert).verdict == report.NOT_REPRODUCED
    # the sanity experiment's other task and DAC's runs are not AIRL on Hopper
    others = [_run("airl", env_id="InvertedPendulum-v5", normal=1000.0, experiment="sanity", steps=100_000),
              _run("dac", env_id="Hopper-v5", normal=3000.0, experiment="sanity")]
    assert report.judge_airl_horizon(ends + two + others, _expert) == v
    assert v.ours.endswith("; 600k steps")  # the pendulum's 100k are not the budget of these runs


def test_airl_horizon_claim_judges_both_entropy_weights_together():
    """The sanity runs of the weight before (no pin in their overrides: 1.0) stand beside today's, not apart."""
    claim = next(c for c in report.CLAIMS if c.judge is report.judge_airl_horizon)
    records = ([_horizon(TODAY, s, 200.0, "sanity") for s in range(4)] + [_horizon((), 0, 3300.0, "sanity")]
               + [_horizon(FIXED, s, 3300.0) for s in range(3)])
    v = report.verdict_of(claim, records, [])
    assert v.verdict == report.REPRODUCED
    assert "episodes end at a fall, entropy weight 1: 1 of 1 seed at 90% of the expert" in v.ours
    assert "episodes end at a fall, entropy weight 0.1: 0 of 4 seeds" in v.ours


def test_airl_horizon_section_lists_each_run_and_each_setting(monkeypatch, tmp_path):
    from dacairl.lab import results

    def lines(records):
        return "".join(json.dumps({**r, "size": "paper", "run_id": f"{r['experiment']}-{i}"}) + "\n"
                       for i, r in enumerate(records))

    (tmp_path / "sanity-paper.jsonl").write_text(lines([_horizon(TODAY, 0, 67.5, "sanity", [42, 43])]))
    monkeypatch.setattr(results, "RESULTS_DIR", tmp_path)
    assert report.airl_horizon_section().startswith("_No airl-horizon run")
    running = {**_horizon(FIXED, 1, 1000.0, lengths=[1000, 1000]), "complete": False, "steps": 200_000}
    (tmp_path / "airl-horizon-paper.jsonl").write_text(lines([_horizon(FIXED, 0, 3300.0, lengths=[1000, 800]),
                                                             running]))
    text = report.airl_horizon_section()
    expert = report.expert_return("Hopper-v5")
    assert f"| end at a fall | 0.1 | 0 | 600k | 67.5 | {67.5 / expert:.0%} | 42 | 100% |" in text
    assert f"| go on after a fall | 0.1 | 0 | 600k | 3300.0 | {3300 / expert:.0%} | 900 | 50% |" in text
    assert "| go on after a fall | 0.1 | 1 | 200k (training) | 1000.0 |" in text
    assert f"| go on after a fall | 0.1 | 1 | {3300 / expert:.0%} (1 seed) | 1 |" in text  # one finished seed


def test_claim_text_gives_the_readme_verdict_of_the_claims_at_a_place():
    text = report.claim_text("Table 2")
    claim = next(c for c in report.CLAIMS if c.paper == "Table 2")
    v = report.claim_verdict(claim)
    assert text.startswith("Table 2: " + claim.claim[:40]) and text.rstrip().endswith(f"verdict: {v.verdict}")
    assert " ".join(text.split()).count(" ".join(v.ours.split())) == 1  # this project's number, only wrapped
    assert all(len(line) <= 110 for line in text.splitlines())
    beyond = report.claim_text("beyond", about="reward transfer")
    assert beyond.count("verdict:") == 1 and "g's mean minus D's" in beyond
    assert report.claim_text("beyond").count("verdict:") == sum(c.paper == "beyond" for c in report.CLAIMS)
    with pytest.raises(KeyError, match="no claim at 'Fig. 99'; claims at: Fig. 2"):
        report.claim_text("Fig. 99")
    with pytest.raises(KeyError, match="about 'nothing like this'"):
        report.claim_text("Fig. 8", about="nothing like this")
