"""The results explorer: every shipped record is reachable and redraws fast; missing runs name their command;
filmstrips are deterministic, current, and small."""

from __future__ import annotations

import html
import json
import shlex
import shutil
import statistics


from dacairl.lab import sweep as sweep_module
from dacairl.lab.experiments import EXPERIMENTS, SIZES, grid
from dacairl.lab.sweep import SweepReport, select_runs
from dacairl.lab.records import read_records
from dacairl.lab.results import RESULTS_DIR, arm_of
from dacairl.ui import explorer as ex
from dacairl.ui import filmstrips as fs
from dacairl.ui import cli
from dacairl.ui.cli import build_parser, cmd_sweep

#: A redraw must take well under a second; asserted with margin, on this process's CPU time (the wall time of
#: a test on a busy CI machine measures the other processes too).
REDRAW_LIMIT_S = 2.0


def _published() -> list[dict]:
    return [r for path in sorted(RESULTS_DIR.glob("*.jsonl")) for r in read_records(path)]


def test_every_shipped_record_is_reachable_and_redraws_fast():
    explorer = ex.explorer()
    records = _published()
    assert records, "no published records in assets/results/"
    cpu, wall, points = [], [], set()
    for record in records:
        point = ex.record_point(record)
        for terrain in ex.TERRAINS:
            explorer.show(point, terrain)
            assert explorer.error.value == ""
            assert explorer.point() == point
            assert record["run_id"] in {r["run_id"] for r in explorer.index.view(point).records}
            assert html.escape(arm_of(record)) in explorer.table.value
            assert explorer.figure.value[:8] == b"\x89PNG\r\n\x1a\n"
            cpu.append(explorer.last_redraw_cpu_s)
            wall.append(explorer.last_redraw_s)
        points.add(point)
    print(f"\n{len(records)} records at {len(points)} grid points, {len(cpu)} redraws: CPU time per redraw "
          f"median {statistics.median(cpu):.3f} s, max {max(cpu):.3f} s; wall median {statistics.median(wall):.3f} s, "
          f"max {max(wall):.3f} s")
    assert max(cpu) < REDRAW_LIMIT_S


def test_every_grid_point_of_every_experiment_draws():
    """Also the unpublished ones: each says which run is missing, with the command that runs it."""
    explorer = ex.explorer()
    cpu = []
    for name in EXPERIMENTS:
        for size in SIZES:
            for point in explorer.index.points(name, size):
                explorer.show(point)
                assert explorer.error.value == ""
                view = explorer.index.view(point)
                for spec in view.missing + view.running:
                    assert spec.run_id in explorer.missing.value
                    assert html.escape(ex.sweep_command(spec)) in explorer.missing.value
                if not view.records:
                    assert "No published run" in explorer.table.value
                cpu.append(explorer.last_redraw_cpu_s)
    print(f"\n{len(cpu)} grid points: CPU time per redraw max {max(cpu):.3f} s")
    assert max(cpu) < REDRAW_LIMIT_S


def test_sweep_command_selects_exactly_its_grid_point(monkeypatch, capsys):
    captured = {}

    def fake_run_sweep(name, size, out, **kwargs):
        captured.update(name=name, size=size, out=str(out), only_env=kwargs["only_env"], select=kwargs["select"])
        return SweepReport([], [], [], {}, str(out))

    monkeypatch.setattr(sweep_module, "run_sweep", fake_run_sweep)
    monkeypatch.setattr(cli, "run_sweep", fake_run_sweep)
    for name, experiment in EXPERIMENTS.items():
        for size in SIZES:
            grid = experiment.grid(size)
            for spec in grid:
                command = ex.sweep_command(spec)
                argv = shlex.split(command)
                assert argv[:3] == ["python", "-m", "dacairl"]
                cmd_sweep(build_parser().parse_args(argv[3:]))
                chosen = select_runs(captured["name"], captured["size"], captured["only_env"], captured["select"])
                assert captured["out"] == f"runs/sweeps/{name}-{size}"
                assert spec in chosen
                if len(experiment.variants) > 1 and "alpha" not in dict(experiment.variants[0]):
                    assert chosen == [spec], command  # airl-tuning: --variant picks the one setting
                else:
                    assert [ex.spec_point(s) for s in chosen] == [ex.spec_point(spec)], command


def test_unpublished_run_says_not_run_with_its_command(tmp_path):
    """A results folder holding one arm of a domain-shift seed: the other arm is named with its commands."""
    (tmp_path / "policies").mkdir()
    records = [r for r in read_records(RESULTS_DIR / "domain-shift-paper.jsonl") if r["algo"] == "airl"]
    keep = records[0]
    (tmp_path / "domain-shift-paper.jsonl").write_text(json.dumps(keep) + "\n")
    explorer = ex.explorer(tmp_path)
    explorer.show(ex.record_point(keep), "hardcore")
    view = explorer.index.view(ex.record_point(keep))
    assert [r["run_id"] for r in view.records] == [keep["run_id"]]
    # missing: the seed's DAC run, and its AIRL run with today's default (the published one holds the old reward)
    dac = [s for s in view.missing if s.algo == "dac"]
    assert len(dac) == 1 and sorted(s.algo for s in view.missing) == ["airl", "dac"]
    assert "not run" in explorer.missing.value
    assert f"--algo dac --seed {keep['seed']}" in explorer.missing.value
    assert "python -m dacairl results publish runs/sweeps/domain-shift-paper" in explorer.missing.value
    # its policy is not in this folder: the caption says no filmstrip yet, and how to make one
    assert "no filmstrip yet" in explorer.frames.children[0].value
    assert fs.FILMSTRIP_COMMAND in explorer.frames.children[0].value


def test_a_stand_in_run_fills_its_grid_point_and_says_whose_it_is(tmp_path):
    """airl-tuning's run of today's AIRL default is domain-shift's AIRL run at its point (as the results tables
    count it): the explorer shows it there, the point's AIRL run is no longer missing, and the caption says whose
    run it is; once domain-shift publishes its own, the stand-in leaves the point."""
    (tmp_path / "policies").mkdir()
    tuning = [r for r in read_records(RESULTS_DIR / "airl-tuning-paper.jsonl")
              if r["spec"].get("overrides") == [["entropy_weight", 0.1]] and r["seed"] == 0]
    (tmp_path / "airl-tuning-paper.jsonl").write_text(json.dumps(tuning[0]) + "\n")
    index = ex.ResultsIndex(tmp_path)
    [twin] = index.records("domain-shift", "paper")
    assert twin["run_id"] == tuning[0]["run_id"] and twin["stand_in"]["experiment"] == "airl-tuning"
    view = index.view(ex.record_point(twin))
    assert view.records == [twin] and [s.algo for s in view.missing] == ["dac"]
    assert f"(airl-tuning's run {twin['run_id']}, which trains exactly as" in ex.filmstrip_caption(twin, tmp_path)[1]
    own = next(s for s in grid("domain-shift", "paper") if s.algo == "airl" and s.seed == 0)
    (tmp_path / "domain-shift-paper.jsonl").write_text(json.dumps({**tuning[0], "run_id": own.run_id,
                                                                   "experiment": "domain-shift",
                                                                   "spec": own.to_dict()}) + "\n")
    records = ex.ResultsIndex(tmp_path).records("domain-shift", "paper")
    assert [r["run_id"] for r in records] == [own.run_id] and "stand_in" not in records[0]


def test_paper_numbers_beside_the_returns():
    ds = {"experiment": "domain-shift", "algo": "airl", "expert_size": 30000}
    assert ex.paper_number(ds, "hardcore")[0] == EXPERIMENTS["domain-shift"].paper_reference["average"]["airl"]
    assert ex.paper_number(ds, "normal") is None
    aug = {"experiment": "augmentation-hardcore", "algo": "dac-airl", "expert_size": 30000, "augmented_size": 300000}
    assert ex.paper_number(aug, "hardcore")[0] == EXPERIMENTS["augmentation-hardcore"].paper_reference[
        "per_augmentation"]["dac-airl"]["30k->300k"]
    assert ex.paper_number({**aug, "algo": "dac"}, "hardcore") is None  # Table 2 has no DAC row
    explorer = ex.explorer(experiment="domain-shift", size="paper")
    explorer.controls["terrain"].value = "hardcore"
    assert "Table 1 average" in explorer.table.value
    assert "(paper -50.87)" in explorer.table.value  # Table 1's AIRL number on terrain seed 42


def test_environment_without_hardcore_says_so():
    explorer = ex.explorer(experiment="sanity", size="paper")
    explorer.controls["env"].value = "Hopper-v5"
    explorer.controls["terrain"].value = "hardcore"
    assert "no hardcore terrain" in explorer.header.value
    assert explorer.error.value == ""


def test_filmstrip_is_deterministic_small_and_goes_stale(tmp_path):
    source = min((r for r in fs.shipped_records() if r["env_id"] == "BipedalWalker-v3"),
                 key=lambda r: (r.get("final_hardcore_eval") or {}).get("lengths", [10**9])[0])  # the shortest episode
    results = tmp_path / "results"
    (results / "policies").mkdir(parents=True)
    record = dict(source, run_id="test_run", shipped={"policy": "policies/test_run.pt"})
    shutil.copy(RESULTS_DIR / source["shipped"]["policy"], results / "policies" / "test_run.pt")
    (results / f"{record['experiment']}-{record['size']}.jsonl").write_text(json.dumps(record) + "\n")
    assert fs.make_filmstrips(results, progress=False) == {"test_run": "made"}
    path = fs.frames_path("test_run", results)
    first = path.read_bytes()
    assert len(first) < 60_000
    _, text = fs.read_filmstrip(path)
    assert text["terrain"] == "hardcore" and text["seed"] == str(fs.FILMSTRIP_SEED)
    steps = [int(s) for s in text["frame_steps"].split()]
    assert len(steps) == fs.FILMSTRIP_FRAMES and steps[0] == 0 and steps[-1] == int(text["length"])
    assert fs.make_filmstrips(results, progress=False) == {"test_run": "kept"}
    assert fs.make_filmstrips(results, force=True, progress=False) == {"test_run": "made"}
    assert path.read_bytes() == first  # the same episode, the same bytes
    data, caption = ex.filmstrip_caption(record, results)
    assert data == first and "STALE" not in caption and f"return {text['return']}" in caption
    other = next(r for r in fs.shipped_records() if r["shipped"]["policy"] != source["shipped"]["policy"])
    shutil.copy(RESULTS_DIR / other["shipped"]["policy"], results / "policies" / "test_run.pt")
    assert "STALE" in ex.filmstrip_caption(record, results)[1]


def test_every_shipped_policy_has_a_current_filmstrip():
    """assets/results/frames/ films every shipped policy as it is now (else: run fs.FILMSTRIP_COMMAND)."""
    for record in fs.shipped_records():
        path = fs.frames_path(record["run_id"])
        assert path.exists(), f"no filmstrip of {record['run_id']}; make it with {fs.FILMSTRIP_COMMAND}"
        _, text = fs.read_filmstrip(path)
        assert text["policy_sha256"] == fs.file_sha256(RESULTS_DIR / record["shipped"]["policy"]), record["run_id"]
        assert path.stat().st_size < 60_000
