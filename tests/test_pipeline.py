"""Tests of dacairl.lab.pipeline: the DAC-AIRL workflow end to end at a tiny size, its folder, resuming after a
kill at every stage (same results as an uninterrupted run), refusing inconsistent folders, and the CLI."""

from __future__ import annotations

import json
import shutil
from dataclasses import replace

import numpy as np
import pytest
from cli_helpers import cli
from PIL import Image

from dacairl.data import ARRAY_NAMES, load_dataset
from dacairl.lab.pipeline import (
    SHAREABLE_STAGES,
    STAGE_OUTPUTS,
    STAGES,
    PipelineConfig,
    PipelineError,
    done_stages,
    format_comparison,
    marker_path,
    same_stage_inputs,
    table_rows,
)
from dacairl.lab.pipeline import run_pipeline as run_pipeline_without_figure
from dacairl.ui.plots import save_comparison_figure


def run_pipeline(config, out, **kwargs):
    """``run_pipeline`` as the CLI calls it: with its comparison figure (``dacairl.ui.plots``)."""
    return run_pipeline_without_figure(config, out, figure=save_comparison_figure, **kwargs)

ENV = "InvertedPendulum-v5"
TINY = PipelineConfig(
    env_id=ENV, expert_size=200, augmented_size=500, dac_steps=200, airl_steps=256, eval_episodes=1,
    eval_every=100, checkpoint_every=100, dac_hidden=(8, 8), airl_hidden=(8, 8), dac_disc_hidden=(8,),
    airl_disc_hidden=(8,), disc_batch_size=32, batch_size=32, ppo_n_steps=128, learning_starts=100,
    filter_oversample=2)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The tiny pipeline run start to finish without interruption: (folder, PipelineResult)."""
    out = tmp_path_factory.mktemp("reference") / "run"
    return out, run_pipeline(TINY, out, progress=False)


def assert_same_outcome(a, b) -> None:
    """Same augmented data, the same evaluation returns and the same table in two pipeline folders."""
    da, db = load_dataset(a / "augmented.npz"), load_dataset(b / "augmented.npz")
    for name in ARRAY_NAMES:
        np.testing.assert_array_equal(getattr(da, name), getattr(db, name), err_msg=name)
    ea, eb = (json.loads((d / "evaluation.json").read_text())["arms"] for d in (a, b))
    assert [(x["name"], x["normal"]["returns"]) for x in ea] == [(x["name"], x["normal"]["returns"]) for x in eb]
    assert json.loads((a / "results.json").read_text())["rows"] == json.loads((b / "results.json").read_text())["rows"]


# ---- the finished folder ----------------------------------------------------------------------------------

def test_folder_outputs_and_markers(reference):
    out, result = reference
    assert result.done == list(STAGES) and result.ran == list(STAGES)
    for stage in STAGES:
        marker = json.loads(marker_path(out, stage).read_text())
        assert set(marker["outputs"]) == set(STAGE_OUTPUTS[stage])
        assert all((out / rel).is_file() for rel in marker["outputs"])
    stored = json.loads((out / "pipeline.json").read_text())
    assert PipelineConfig.from_dict(stored["config"]) == TINY and "commit" in stored["provenance"]
    assert not list(out.rglob("*.tmp"))


def test_augmented_set_has_m_transitions_with_the_expert_first(reference):
    out, _ = reference
    expert, augmented = load_dataset(out / "expert.npz"), load_dataset(out / "augmented.npz")
    assert len(expert) == TINY.expert_size and len(augmented) == TINY.augmented_size
    for name in ARRAY_NAMES:
        np.testing.assert_array_equal(getattr(augmented, name)[:len(expert)], getattr(expert, name))
    assert augmented.summary()["sources"] == {"expert": 200, "dac": 300}
    assert augmented.meta["augmentation"]["filter"]["oversample"] == 2


def test_results_table_and_figure(reference):
    out, result = reference
    results = result.results
    assert results == json.loads((out / "results.json").read_text())
    assert [r["method"] for r in results["rows"]] == ["expert", "DAC", "DAC-AIRL", "AIRL-only"]
    sizes = {r["method"]: r["data_size"] for r in results["rows"]}
    assert sizes == {"expert": None, "DAC": 200, "DAC-AIRL": 500, "AIRL-only": 200}
    assert all(r["hardcore_mean"] is None for r in results["rows"])  # InvertedPendulum has no hardcore terrain
    assert results["rows"][0]["normal_mean"] == pytest.approx(1000.0)  # the shipped expert balances
    table = (out / "comparison.txt").read_text()
    assert table.strip() == results["table"] and "DAC-AIRL" in table and "+-" in table
    assert "step at 90% of expert" in table and "hardcore" not in table  # eval_every > 0: learning curves
    assert "reached_step" not in results["rows"][0]
    assert all("reached_step" in r for r in results["rows"][1:])
    assert "commit" in results["provenance"] and results["config"] == TINY.to_dict()
    assert set(results["stage_wall_time_s"]) == set(STAGES[:-1])
    with Image.open(out / "comparison.png") as im:
        assert im.size[0] > 600  # returns and learning curves side by side


def arm(name, mean, hardcore=None):
    return {"name": name, "data": "expert.npz", "data_size": 10, "normal": {"mean": mean, "std": 1.0, "returns": [mean]},
            "hardcore": hardcore}


def test_table_rows_report_when_a_curve_reached_the_expert():
    arms = [arm("expert", 100.0), arm("DAC", 50.0), arm("AIRL-only", 60.0)]
    curves = {"DAC": {"step": [10.0, 20.0, 30.0], "eval/return_mean": [50.0, 95.0, 80.0]},
              "AIRL-only": {"step": [10.0, 20.0], "eval/return_mean": [89.0, 89.9]}}
    rows = table_rows(arms, curves)
    assert "reached_step" not in rows[0] and rows[1]["reached_step"] == 20 and rows[2]["reached_step"] is None
    table = format_comparison(rows, TINY).splitlines()
    assert table[3].split()[-1] == "20" and table[4].split()[-1] == "never"
    assert all("reached_step" not in r for r in table_rows(arms))
    hard = table_rows([arm("expert", 300.0, {"mean": -50.0, "std": 2.0})])
    assert "-50.0 +- 2.0" in format_comparison(hard, TINY) and "hardcore (seeds 42,1126,1140,37)" in \
        format_comparison(hard, TINY)


def test_rerun_of_a_finished_folder_runs_nothing(reference, tmp_path):
    out = tmp_path / "run"
    shutil.copytree(reference[0], out)
    again = run_pipeline(TINY, out, progress=False)
    assert again.ran == [] and again.done == list(STAGES) and again.results == reference[1].results


def test_threads_may_change_on_a_rerun(reference, tmp_path):
    out = tmp_path / "run"
    shutil.copytree(reference[0], out)
    assert run_pipeline(replace(TINY, threads=2), out, progress=False).ran == []


# ---- resuming after a kill ----------------------------------------------------------------------------------

def _later(stage: str) -> tuple[str, ...]:
    return STAGES[STAGES.index(stage):]


@pytest.mark.parametrize("stage", STAGES)
def test_killed_before_a_stage_wrote_anything(reference, tmp_path, stage):
    """Killed inside ``stage``: its outputs (and all later ones) are not there; a rerun redoes it identically.
    Killed in stage 'expert', nothing is left: a fresh run, which must give the same results (determinism)."""
    out = tmp_path / "run"
    shutil.copytree(reference[0], out)
    for s in _later(stage):
        marker_path(out, s).unlink()
        for rel in STAGE_OUTPUTS[s]:
            target = out / rel.split("/")[0] if "/" in rel else out / rel
            shutil.rmtree(target) if target.is_dir() else target.unlink(missing_ok=True)
    assert done_stages(out) == list(STAGES[:STAGES.index(stage)])
    result = run_pipeline(TINY, out, progress=False)
    assert result.ran == list(_later(stage))
    assert_same_outcome(out, reference[0])


@pytest.mark.parametrize("stage", STAGES)
def test_killed_after_the_outputs_before_the_marker(reference, tmp_path, stage):
    """The outputs are written, the marker is not: a rerun finishes the stage (a finished training run is not
    trained again) and gives the same results."""
    out = tmp_path / "run"
    shutil.copytree(reference[0], out)
    for s in _later(stage):
        marker_path(out, s).unlink()
    result_json = {s: (out / s / "result.json").read_text() for s in ("dac", "dac-airl", "airl-only")}
    assert run_pipeline(TINY, out, progress=False).ran == list(_later(stage))
    for s, text in result_json.items():  # not retrained: the run's result record is untouched
        assert (out / s / "result.json").read_text() == text
    assert_same_outcome(out, reference[0])


class Kill(Exception):
    """Stands in for the process being killed."""


def kill_at(stage: str, step: int):
    def callback(s, at, metrics):
        if s == stage and at >= step:
            raise Kill(f"killed in {s} at step {at}")

    return callback


def test_killed_inside_dac_training_resumes_from_its_checkpoint(reference, tmp_path):
    out = tmp_path / "run"
    with pytest.raises(Kill):
        run_pipeline(TINY, out, progress=False, callback=kill_at("dac", 200))
    assert done_stages(out) == ["expert"] and (out / "dac" / "checkpoint.pt").exists()
    assert not (out / "dac" / "result.json").exists()
    result = run_pipeline(TINY, out, progress=False)
    assert result.ran == list(STAGES[1:])
    resumed = json.loads((out / "dac" / "config.json").read_text())["resumed"]
    assert len(resumed) == 1 and 100 <= resumed[0]["at_step"] < 200
    # The off-policy loop checkpoints at an episode boundary, so the resumed DAC run is the uninterrupted one.
    assert_same_outcome(out, reference[0])


def test_killed_inside_airl_training_resumes_from_its_checkpoint(tmp_path):
    out = tmp_path / "run"
    with pytest.raises(Kill):
        run_pipeline(TINY, out, progress=False, callback=kill_at("dac-airl", 256))
    assert done_stages(out) == ["expert", "dac", "augment"]
    result = run_pipeline(TINY, out, progress=False)
    assert result.ran == ["dac-airl", "airl-only", "evaluate", "report"]
    resumed = json.loads((out / "dac-airl" / "config.json").read_text())["resumed"]
    assert [r["at_step"] for r in resumed] == [128]  # the first rollout boundary after checkpoint_every=100
    assert json.loads((out / "dac-airl" / "result.json").read_text())["steps"] == 256


def test_until_stops_after_a_stage_and_a_rerun_continues(tmp_path):
    out = tmp_path / "run"
    first = run_pipeline(TINY, out, until="augment", progress=False)
    assert first.done == ["expert", "dac", "augment"] and first.results is None
    assert not (out / "dac-airl").exists()
    with pytest.raises(ValueError, match="unknown stage 'nope'"):
        run_pipeline(TINY, out, until="nope", progress=False)


# ---- copying stages from another pipeline ------------------------------------------------------------------

def test_a_pipeline_that_differs_only_in_m_copies_expert_dac_and_airl_only(reference, tmp_path):
    other = replace(TINY, augmented_size=400)
    out = tmp_path / "m400"
    result = run_pipeline(other, out, progress=False, reuse_from=[tmp_path / "nothing-here", reference[0]])
    assert set(result.copied) == set(SHAREABLE_STAGES) and result.done == list(STAGES)
    assert result.ran == ["augment", "dac-airl", "evaluate", "report"]
    for stage in SHAREABLE_STAGES:
        for rel in STAGE_OUTPUTS[stage]:
            assert (out / rel).read_bytes() == (reference[0] / rel).read_bytes(), rel
        assert json.loads(marker_path(out, stage).read_text())["copied_from"] == str(reference[0])
    assert len(load_dataset(out / "augmented.npz")) == 400
    assert result.results["copied_stages"] == {s: reference[0].name for s in SHAREABLE_STAGES}
    assert run_pipeline(other, out, progress=False).ran == []  # a copied stage is as done as a run one

    # what makes copying right: the same inputs train the same DAC run (same seed, same machine)
    fresh = run_pipeline(other, tmp_path / "fresh", progress=False, until="dac")
    assert fresh.ran == ["expert", "dac"]
    assert (tmp_path / "fresh" / "dac" / "policy.pt").read_bytes() == (out / "dac" / "policy.pt").read_bytes()


def test_the_same_settings_copy_every_stage(reference, tmp_path):
    result = run_pipeline(replace(TINY, threads=2), tmp_path / "twin", progress=False, reuse_from=[reference[0]])
    assert result.ran == [] and list(result.copied) == list(STAGES)
    assert_same_outcome(reference[0], tmp_path / "twin")


def test_what_is_not_copied(reference, started, tmp_path):
    assert not same_stage_inputs(TINY, replace(TINY, dac_steps=300), "dac")
    assert not same_stage_inputs(TINY, replace(TINY, seed=1), "airl-only")
    assert same_stage_inputs(TINY, replace(TINY, augmented_size=900), "airl-only")
    assert not same_stage_inputs(TINY, replace(TINY, augmented_size=900), "augment")
    assert not same_stage_inputs(TINY, replace(TINY, filter_oversample=1), "dac-airl")
    # other DAC settings: only nothing; an unfinished source: only what it finished
    result = run_pipeline(replace(TINY, dac_steps=150), tmp_path / "a", progress=False, until="dac",
                          reuse_from=[reference[0]])
    assert result.copied == {} and result.ran == ["expert", "dac"]
    result = run_pipeline(TINY, tmp_path / "b", progress=False, until="dac", reuse_from=[started])
    assert list(result.copied) == ["expert"] and result.ran == ["dac"]


def test_a_training_run_with_the_stages_record_is_the_stage(reference, tmp_path):
    """A DAC run trained on its own (as `train dac` or a sweep trains one) with the settings, expert data and
    seed of a pipeline's DAC stage is that stage: the same policy, bit for bit; the pipeline copies it."""
    from dacairl.algorithms.dac import DAC

    expert = load_dataset(reference[0] / "expert.npz")
    alone = tmp_path / "dac-alone"
    DAC(expert, TINY.dac_config()).train(TINY.run_config(TINY.dac_steps), run_dir=alone, progress=False)
    assert (alone / "policy.pt").read_bytes() == (reference[0] / "dac" / "policy.pt").read_bytes()
    other_seed = tmp_path / "dac-seed1"
    DAC(expert, TINY.dac_config()).train(replace(TINY.run_config(TINY.dac_steps), seed=1), run_dir=other_seed,
                                         progress=False)
    result = run_pipeline(TINY, tmp_path / "p", progress=False, until="dac", reuse_from=[other_seed, alone])
    assert result.copied == {"dac": str(alone)} and result.ran == ["expert"]
    marker = json.loads(marker_path(tmp_path / "p", "dac").read_text())
    assert marker["copied_from"] == str(alone) and marker["summary"]["data_size"] == TINY.expert_size
    assert done_stages(tmp_path / "p") == ["expert", "dac"]
    # the rest runs on it as on a trained stage: the same augmented set as the reference's
    run_pipeline(TINY, tmp_path / "p", progress=False, until="augment")
    ours, theirs = load_dataset(tmp_path / "p" / "augmented.npz"), load_dataset(reference[0] / "augmented.npz")
    for name in ARRAY_NAMES:
        np.testing.assert_array_equal(getattr(ours, name), getattr(theirs, name), err_msg=name)
    # a run recorded before absorbing_action existed (its record lacks the field) took the actor's action:
    # it is the stage of a pipeline with 'policy', not of one with today's default, 'zero'
    config = json.loads((alone / "config.json").read_text())
    assert config["algorithm"].pop("absorbing_action") == "zero" == TINY.absorbing_action
    (alone / "config.json").write_text(json.dumps(config))
    assert run_pipeline(TINY, tmp_path / "z", progress=False, until="dac", reuse_from=[alone]).copied == {}
    policy = replace(TINY, absorbing_action="policy")
    assert run_pipeline(policy, tmp_path / "r", progress=False, until="dac", reuse_from=[alone]).copied == {
        "dac": str(alone)}
    # an unfinished run is not the stage
    (alone / "result.json").unlink()
    assert run_pipeline(TINY, tmp_path / "q", progress=False, until="dac", reuse_from=[alone]).copied == {}


def _published(reference, tmp_path, stages=("dac", "airl-only")):
    """A results folder as ``results publish`` leaves it, holding the reference pipeline's ``stages`` run
    folders published as runs of a sweep (records, shipped policy, reward g, DAC's discriminator)."""
    from types import SimpleNamespace

    from dacairl.lab.records import RECORDS_FILE, append_record, make_record
    from dacairl.lab.results import publish

    sweep = tmp_path / "sweep"
    for stage in stages:
        run_id = f"sanity_lab_{stage}_published"
        shutil.copytree(reference[0] / stage, sweep / "runs" / run_id)
        spec = SimpleNamespace(run_id=run_id, experiment="sanity", size="lab", algo=stage, learner="td3",
                               env_id=ENV, seed=0, expert_size=TINY.expert_size, to_dict=dict)
        append_record(sweep / RECORDS_FILE, make_record(spec, sweep / "runs" / run_id, sweep))
    results = tmp_path / "results"
    publish(sweep, results)
    shutil.rmtree(sweep)  # what a wiped machine keeps: the published results only
    return results


def test_a_published_run_is_the_stage(reference, tmp_path):
    """A finished run published to a results folder (its run folder gone) is the stage it matches: the stage
    takes its shipped policy (and DAC's discriminator, which the filtered augmentation reads) and the rest of
    the pipeline computes what it computes on the trained stage."""
    results = _published(reference, tmp_path)
    out = tmp_path / "p"
    result = run_pipeline(TINY, out, progress=False, reuse_from=[results])
    assert set(result.copied) == {"dac", "airl-only"}
    assert result.ran == ["expert", "augment", "dac-airl", "evaluate", "report"]
    assert result.copied["dac"] == f"{results / 'sanity-lab.jsonl'}#sanity_lab_dac_published"
    for rel in ("dac/policy.pt", "airl-only/policy.pt", "airl-only/reward_g.pt"):
        assert (out / rel).read_bytes() == (reference[0] / rel).read_bytes(), rel
    assert not (out / "dac" / "checkpoint.pt").exists() and (out / "dac" / "disc.pt").is_file()
    assert_same_outcome(reference[0], out)  # filter_oversample=2: the shipped D picks the same episodes
    marker = json.loads(marker_path(out, "dac").read_text())
    assert marker["published_run_id"] == "sanity_lab_dac_published"
    assert result.results["copied_stages"] == {"dac": "sanity_lab_dac_published",
                                               "airl-only": "sanity_lab_airl-only_published"}
    assert done_stages(out) == list(STAGES)
    # the rebuilt run folder reads as the trained one: its steps, wall time, final evaluation and curve
    ours, theirs = (json.loads((d / "dac" / "result.json").read_text()) for d in (out, reference[0]))
    assert {k: ours[k] for k in ("steps", "wall_time_s", "final_eval")} == {
        k: theirs[k] for k in ("steps", "wall_time_s", "final_eval")}
    from dacairl.io import read_metrics
    cols, ref = read_metrics(out / "dac" / "metrics.csv"), read_metrics(reference[0] / "dac" / "metrics.csv")
    evals = [i for i, v in enumerate(ref["eval/return_mean"]) if v == v]
    assert cols["step"] == [ref["step"][i] for i in evals]
    assert cols["eval/return_mean"] == [ref["eval/return_mean"][i] for i in evals]


def test_what_a_published_run_does_not_stand_for(reference, tmp_path):
    results = _published(reference, tmp_path, stages=("dac",))
    # other settings, or another seed: it is not the stage
    for k, other in enumerate((replace(TINY, dac_steps=150), replace(TINY, seed=1), replace(TINY, dac_disc_hidden=(4,)))):
        assert run_pipeline(other, tmp_path / f"other{k}", progress=False, until="dac",
                            reuse_from=[results]).copied == {}
    # a record whose shipped policy is missing cannot lend it
    policy = next((results / "policies").glob("sanity_lab_dac_published.pt"))
    policy.rename(policy.with_suffix(".gone"))
    assert run_pipeline(TINY, tmp_path / "m", progress=False, until="dac", reuse_from=[results]).copied == {}
    policy.with_suffix(".gone").rename(policy)
    assert list(run_pipeline(TINY, tmp_path / "n", progress=False, until="dac", reuse_from=[results]).copied) == [
        "dac"]


def test_a_published_run_from_another_cpu_matches_by_the_datas_recipe(reference, tmp_path):
    """Expert data rolled out on another CPU has other bits (another fingerprint): a run published from there is
    the stage when all else is equal and its data had the same recipe, and its marker says so; from this CPU,
    another fingerprint means other data."""
    from dacairl.io import provenance
    from dacairl.lab.records import read_records

    results = _published(reference, tmp_path, stages=("dac",))
    path = results / "sanity-lab.jsonl"
    [record] = read_records(path)

    def publish_as(cpu, fingerprint="0" * 40, spec=None):
        changed = {**record, "machine": {**record["machine"], "cpu": cpu},
                   "expert": {**record["expert"], "fingerprint": fingerprint}, "spec": spec or record["spec"]}
        path.write_text(json.dumps(changed) + "\n")

    here = provenance()["machine"]["cpu"]
    publish_as(here)
    assert run_pipeline(TINY, tmp_path / "a", progress=False, until="dac", reuse_from=[results]).copied == {}
    publish_as("Some Other CPU", spec={"data_seed": 3})  # another recipe
    assert run_pipeline(TINY, tmp_path / "b", progress=False, until="dac", reuse_from=[results]).copied == {}
    publish_as("Some Other CPU")
    result = run_pipeline(TINY, tmp_path / "c", progress=False, until="dac", reuse_from=[results])
    assert list(result.copied) == ["dac"]
    marker = json.loads(marker_path(tmp_path / "c", "dac").read_text())
    assert marker["expert_data"].startswith("the same recipe (n, data seed), collected on Some Other CPU")
    assert (tmp_path / "c" / "dac" / "policy.pt").read_bytes() == (reference[0] / "dac" / "policy.pt").read_bytes()
    publish_as("Some Other CPU", fingerprint=record["expert"]["fingerprint"])  # the same bits: a plain copy
    result = run_pipeline(TINY, tmp_path / "d", progress=False, until="dac", reuse_from=[results])
    assert "expert_data" not in json.loads(marker_path(tmp_path / "d", "dac").read_text())


def test_cli_reuse_from(reference, tmp_path):
    code, _, err = cli(pipeline_args(tmp_path / "x", "--reuse-from", tmp_path))
    assert code == 2 and "neither a pipeline folder (pipeline.json), a training run folder" in err
    code, stdout, err = cli(pipeline_args(tmp_path / "y", "--json", "--reuse-from", reference[0], "--until", "dac"))
    assert code == 0, err
    assert json.loads(stdout.strip().splitlines()[-1])["copied"] == {}  # other settings than TINY's


# ---- inconsistent folders ----------------------------------------------------------------------------------

@pytest.fixture
def started(tmp_path):
    out = tmp_path / "run"
    run_pipeline(TINY, out, until="expert", progress=False)
    return out


def test_other_settings_are_refused(started):
    with pytest.raises(PipelineError, match=r"other settings \(expert_size 200 -> 300; augmented_size 500 -> 600\)"):
        run_pipeline(replace(TINY, expert_size=300, augmented_size=600), started, progress=False)
    with pytest.raises(PipelineError, match="seed 0 -> 1"):
        run_pipeline(replace(TINY, seed=1), started, progress=False)


def test_missing_stage_output(started):
    (started / "expert.npz").unlink()
    with pytest.raises(PipelineError, match=r"stage 'expert' is marked done but its output .*expert\.npz is missing"):
        run_pipeline(TINY, started, progress=False)


def test_changed_stage_output(started):
    (started / "expert.npz").write_bytes(b"not the data")
    with pytest.raises(PipelineError, match=r"expert\.npz has changed since stage 'expert' wrote it"):
        done_stages(started)


def test_a_marker_after_an_unfinished_stage(reference, tmp_path):
    out = tmp_path / "run"
    shutil.copytree(reference[0], out)
    marker_path(out, "augment").unlink()
    with pytest.raises(PipelineError, match="stage 'dac-airl' is marked done but the earlier stage 'augment' is not"):
        run_pipeline(TINY, out, progress=False)


def test_not_a_pipeline_folder(tmp_path):
    (tmp_path / "something.txt").write_text("x")
    with pytest.raises(PipelineError, match="not a pipeline folder"):
        run_pipeline(TINY, tmp_path, progress=False)
    with pytest.raises(PipelineError, match="is a file"):
        run_pipeline(TINY, tmp_path / "something.txt", progress=False)


@pytest.mark.parametrize("changes, message", [
    ({"augmented_size": 200}, "nothing to add"),
    ({"augmented_size": 100}, "must be larger than the expert size"),
    ({"dac_steps": -5}, "dac_steps must be >= 1"),
    ({"airl_steps": 0}, "airl_steps must be >= 1"),
    ({"env_id": "Pong-v5"}, "Pong-v5"),
    ({"dac_learner": "ppo"}, "dac_learner"),
    ({"deterministic_rollouts": False}, "TD3 policy is deterministic"),
    ({"dac_hidden": (0,)}, "dac_hidden"),
    ({"seed": -1}, "seed must be >= 0"),
    ({"absorbing_action": "none"}, "absorbing_action must be 'policy' or 'zero'"),
    ({"airl_entropy_weight": -1.0}, "entropy_weight must be >= 0"),
])
def test_config_errors(changes, message):
    with pytest.raises(ValueError, match=message):
        replace(TINY, **changes)


def test_config_round_trip():
    assert PipelineConfig.from_dict(json.loads(json.dumps(TINY.to_dict()))) == TINY
    with pytest.raises(ValueError, match="not PipelineConfig settings: bogus"):
        PipelineConfig.from_dict({**TINY.to_dict(), "bogus": 1})


def test_absorbing_action_reaches_dac_and_old_settings_read_as_policy():
    assert TINY.absorbing_action == "zero" and TINY.dac_config().absorbing_action == "zero"
    policy = replace(TINY, absorbing_action="policy")
    assert policy.dac_config().absorbing_action == policy.airl_config().absorbing_action == "policy"
    recorded_before = {k: v for k, v in TINY.to_dict().items() if k != "absorbing_action"}
    assert PipelineConfig.from_dict(recorded_before) == policy
    # with PPO the AIRL-only stage reads no absorbing action: pipelines of either rule share it; DAC's they do not
    assert same_stage_inputs(TINY, policy, "airl-only") and same_stage_inputs(TINY, policy, "expert")
    assert not same_stage_inputs(TINY, policy, "dac")
    sac = replace(TINY, airl_learner="sac")
    assert not same_stage_inputs(sac, replace(sac, absorbing_action="policy"), "airl-only")


def test_airl_entropy_weight_reaches_the_airl_stages_and_old_settings_read_as_one():
    assert TINY.airl_entropy_weight == 0.1 and TINY.airl_config().entropy_weight == 0.1
    assert TINY.to_dict()["airl_entropy_weight"] == 0.1  # new pipelines name it: new ids
    recorded_before = {k: v for k, v in TINY.to_dict().items() if k != "airl_entropy_weight"}
    old = PipelineConfig.from_dict(recorded_before)
    assert old == replace(TINY, airl_entropy_weight=1.0) and old.airl_config().entropy_weight == 1.0
    assert old.to_dict() == recorded_before  # a pipeline recorded before keeps its id
    # DAC, and the augmentation that rolls out its policy, read no AIRL entropy weight: those stages are shared
    for stage in ("expert", "dac", "augment"):
        assert same_stage_inputs(TINY, old, stage), stage
    for stage in ("dac-airl", "airl-only", "evaluate"):
        assert not same_stage_inputs(TINY, old, stage), stage
    # with SAC the AIRL stages keep AIRL's own default (reward f): the setting is not read
    sac = replace(TINY, airl_learner="sac")
    assert {c.airl_config().entropy_weight for c in (sac, replace(sac, airl_entropy_weight=1.0))} == {1.0}
    assert same_stage_inputs(sac, replace(sac, airl_entropy_weight=1.0), "airl-only")


# ---- command line ----------------------------------------------------------------------------------------

def pipeline_args(out, *extra):
    return ["pipeline", "--env", ENV, "--expert-size", 200, "--augmented-size", 400, "--dac-steps", 150,
            "--airl-steps", 128, "--out", out, "--eval-episodes", 1, "--dac-hidden", "8,8", "--airl-hidden", "8,8",
            "--ppo-n-steps", 128, "--learning-starts", 100, "--no-progress", *extra]


def test_cli_runs_resumes_and_refuses(tmp_path):
    out = tmp_path / "cli"
    code, stdout, err = cli(pipeline_args(out, "--until", "augment"))
    assert code == 0, err
    assert "stopped after stage 'augment'" in stdout
    code, stdout, err = cli(pipeline_args(out, "--json", "--filter", "1"))
    assert code == 0, err
    payload = json.loads(stdout.strip().splitlines()[-1])
    assert payload["ran"] == ["dac-airl", "airl-only", "evaluate", "report"]
    assert [r["method"] for r in payload["results"]["rows"]] == ["expert", "DAC", "DAC-AIRL", "AIRL-only"]
    code, stdout, err = cli(pipeline_args(out))
    assert code == 0 and "DAC-AIRL" in stdout and "comparison.png" in stdout
    code, _, err = cli(pipeline_args(out, "--seed", 3))
    assert code == 2 and "other settings (seed 0 -> 3)" in err and len(err.strip().splitlines()) == 1
    (out / "augmented.npz").unlink()
    code, _, err = cli(pipeline_args(out))
    assert code == 2 and "augmented.npz is missing" in err


@pytest.mark.parametrize("args, message", [
    (["--augmented-size", 200], "nothing to add"),
    (["--dac-steps", -3], "must be > 0"),
    (["--env", "Pong-v5"], "unknown environment"),
    (["--filter", 0], "must be > 0"),
    (["--absorbing-action", "none"], "invalid choice: 'none'"),
])
def test_cli_errors(tmp_path, args, message):
    code, _, err = cli(pipeline_args(tmp_path / "x") + [str(a) for a in args])
    assert code == 2 and message in err
    assert not (tmp_path / "x").exists()


def test_bipedalwalker_is_compared_on_the_paper_hardcore_seeds(tmp_path):
    config = replace(TINY, env_id="BipedalWalker-v3", expert_size=100, augmented_size=150, dac_steps=60,
                     airl_steps=64, ppo_n_steps=64, learning_starts=50, eval_every=0, filter_oversample=1)
    result = run_pipeline(config, tmp_path / "bw", progress=False)
    arms = json.loads((tmp_path / "bw" / "evaluation.json").read_text())["arms"]
    assert all(a["hardcore"]["seeds"] == [42, 1126, 1140, 37] for a in arms)
    assert all(r["hardcore_mean"] is not None for r in result.results["rows"])
    assert "hardcore (seeds 42,1126,1140,37)" in result.results["table"]
    assert result.results["paper_reference"] is None  # only 5k->100k, 30k->150k, 30k->300k are in Table 2


def test_results_publish_ships_a_finished_pipeline_and_refuses_an_unfinished_one(reference, started, tmp_path):
    from dacairl.lab.results import load_pipeline_results, publish

    out, result = reference
    written = publish(out, tmp_path / "results")
    dest = tmp_path / "results" / "pipelines" / out.name
    assert written == {str(dest): 3}
    assert (dest / "comparison.txt").read_text() == (out / "comparison.txt").read_text()
    assert load_pipeline_results(tmp_path / "results")[out.name] == result.results
    with pytest.raises(FileNotFoundError, match="unfinished pipeline"):
        publish(started, tmp_path / "results")
