"""The evaluation machinery on two-trial slices: results.json's shape, tables, determinism across
worker counts, crashes, interruption and resume, refusals, bad inputs, fell-off trials, the
joblib backend and the sim-to-real perturbations."""

from __future__ import annotations

import json
import shutil
from contextlib import contextmanager

import numpy as np
import pytest

from litebot import evaluate
from litebot.evaluate import EvalError, run_sweep
from litebot.scenes import SceneError, load_suite
from litebot.sim.perturb import Perturbation, PerturbedRobot

SUITE = "data/suites/thesis.json"
SUMMARY_KEYS = {"success_rate", "successes", "trials", "per_task", "align_seconds_median", "peak_rss_mib"}
PER_TASK_KEYS = {"success_rate", "translation_error_m", "rotation_error_deg", "matches"}


@pytest.fixture(scope="module")
def poses():
    return evaluate.demo_object_poses()


@pytest.fixture(scope="module")
def real_sweep(tmp_path_factory, poses):
    """The default preset on lego-1 and lego-2 with one worker (the real LiteBot)."""
    out = tmp_path_factory.mktemp("eval") / "jobs1"
    return out, run_sweep(SUITE, out, limit=2, jobs=1, demo_poses=poses, progress=False)


class _Result:
    """What the evaluation reads of a RunResult, for the fast fakes below."""

    align, demo, status, message = None, None, "align_failed", "fake: did nothing"
    offset = None
    timings = {}

    def __bool__(self):
        return False


class StandStill:
    """A fake bot that does not move (the thesis's 'no matches' case, 4.2)."""

    def __init__(self, corpus, config):
        pass

    def run(self, robot):
        return _Result()


class CrashOnLego1(StandStill):
    def run(self, robot):
        if robot.trial.id == "lego-1":
            raise RuntimeError("a planted crash")
        return _Result()


class InterruptOnLego2(StandStill):
    def run(self, robot):
        if robot.trial.id == "lego-2":
            raise KeyboardInterrupt
        return _Result()


def _write_suite(path, trials):
    path.write_text(json.dumps({"name": "slice", "trials": trials}))
    return path


def test_results_shape_and_files(real_sweep):
    out, results = real_sweep
    on_disk = json.loads((out / "results.json").read_text())
    assert on_disk == json.loads(json.dumps(results))
    assert set(on_disk) == {"suite", "runs", "machine", "litebot_version"}
    assert on_disk["suite"] == "thesis"
    (run,) = on_disk["runs"]
    assert set(run) == {"preset", "method", "config", "trials", "summary"}
    assert run["preset"] == "default" and run["method"] == "orb+gms"
    assert [t["id"] for t in run["trials"]] == ["lego-1", "lego-2"]
    for t in run["trials"]:
        assert tuple(t) == evaluate.TRIAL_FIELDS
        assert isinstance(t["success"], bool) and isinstance(t["matches"], int)
        assert t["chosen_demo"] == "lego"
        assert t["translation_error_m"] >= 0 and t["align_seconds"] > 0
        assert (t["failure"] is None) == t["success"]
    s = run["summary"]
    assert SUMMARY_KEYS <= set(s) and set(s["per_task"]) == {"lego"}
    assert PER_TASK_KEYS <= set(s["per_task"]["lego"])
    assert s["trials"] == 2 and s["successes"] == sum(t["success"] for t in run["trials"])
    assert 100 < s["peak_rss_mib"] < 4096 and s["run_rss_increase_mib"] > 0
    assert 50 < s["simulator_peak_rss_mib"] < 4096
    for f in ("table.md", "table.csv"):
        assert (out / f).stat().st_size > 0
    table = (out / "table.md").read_text()
    assert "| default: ORB + GMS |" in table and "peak RSS" in table and "6.58 GiB" in table
    assert "simulator's process" in table
    assert on_disk["machine"]["table"] == "wood"  # the corpus's: data/demos has the wood table
    before, after = on_disk["machine"]["speed_probe_ms"]  # the machine's speed around the trials
    assert 0 < before < 10_000 and 0 < after < 10_000
    # the sweep draws nothing; the pictures' side draws Figure 4.6 from what it wrote
    assert not (out / "success.png").exists()
    from litebot.viz.evaluate import write_success_png
    png = write_success_png(on_disk, out)
    assert png == out / "success.png" and png.read_bytes()[:4] == b"\x89PNG"


def test_two_workers_give_the_same_results(real_sweep, tmp_path, poses):
    _, one = real_sweep
    two = run_sweep(SUITE, tmp_path / "jobs2", limit=2, jobs=2, demo_poses=poses, progress=False)
    assert evaluate.comparable(one) == evaluate.comparable(two)


def test_simulator_inline_gives_the_same_trials_and_moves_the_memory(real_sweep, tmp_path, poses):
    """The world in its own process (the default) or in LiteBot's: the same trials; the first
    reports the simulator's memory apart, so LiteBot's own figure is smaller."""
    _, split = real_sweep
    inline = run_sweep(SUITE, tmp_path / "inline", limit=2, jobs=2, simulator="inline",
                       demo_poses=poses, progress=False)
    assert evaluate.comparable(split) == evaluate.comparable(inline)
    assert split["machine"]["simulator"] == "process" and inline["machine"]["simulator"] == "inline"
    s, i = split["runs"][0]["summary"], inline["runs"][0]["summary"]
    assert s["simulator_peak_rss_mib"] > 50 and np.isnan(i["simulator_peak_rss_mib"])
    # while a trial runs, an inline worker's memory grows by the world it builds (the EGL
    # plugin alone maps ~140 MiB afresh); with the world in a child it grows by LiteBot's share
    assert i["run_rss_increase_mib"] > s["run_rss_increase_mib"] + 50
    with pytest.raises(EvalError, match="simulator placement"):
        run_sweep(SUITE, tmp_path / "bad", limit=1, simulator="thread", progress=False)


def test_resume_completes_a_partial_sweep(real_sweep, tmp_path, poses):
    out, full = real_sweep
    part = tmp_path / "part"
    shutil.copytree(out, part)
    (part / "results.json").unlink()
    first = (part / "partial.jsonl").read_text().splitlines()[0]
    (part / "partial.jsonl").write_text(first + "\n")
    with pytest.raises(EvalError, match="--resume"):
        run_sweep(SUITE, part, limit=2, demo_poses=poses, progress=False)
    resumed = run_sweep(SUITE, part, limit=2, resume=True, demo_poses=poses, progress=False)
    assert evaluate.comparable(resumed) == evaluate.comparable(full)
    assert len((part / "partial.jsonl").read_text().splitlines()) == 2


def test_interrupted_sweep_keeps_finished_trials_and_resumes(tmp_path, poses):
    out = tmp_path / "cut"
    with pytest.raises(KeyboardInterrupt):
        run_sweep(SUITE, out, limit=2, bot_factory=InterruptOnLego2, demo_poses=poses, progress=False)
    lines = (out / "partial.jsonl").read_text().splitlines()
    assert [json.loads(x)["trial"]["id"] for x in lines] == ["lego-1"]
    results = run_sweep(SUITE, out, limit=2, resume=True, bot_factory=StandStill, demo_poses=poses,
                        progress=False)
    assert [t["id"] for t in results["runs"][0]["trials"]] == ["lego-1", "lego-2"]


def test_crash_is_a_failure_and_the_sweep_goes_on(tmp_path, poses):
    results = run_sweep(SUITE, tmp_path / "crash", limit=2, bot_factory=CrashOnLego1,
                        demo_poses=poses, progress=False)
    crashed, other = results["runs"][0]["trials"]
    assert not crashed["success"] and "RuntimeError: a planted crash" in crashed["failure"]
    # the thesis's rule (4.2): a robot that could not go on did not move; the error is the motion
    assert crashed["translation_error_m"] == pytest.approx(np.hypot(0.1, 0.05), abs=0.01)
    assert other["failure"].startswith("align_failed")
    assert results["runs"][0]["summary"]["crashed"] == 1


def test_output_folder_is_refused_then_forced(tmp_path, poses):
    out = tmp_path / "busy"
    run_sweep(SUITE, out, limit=1, bot_factory=StandStill, demo_poses=poses, progress=False)
    with pytest.raises(EvalError, match="already holds results"):
        run_sweep(SUITE, out, limit=1, bot_factory=StandStill, demo_poses=poses, progress=False)
    run_sweep(SUITE, out, limit=1, force=True, bot_factory=StandStill, demo_poses=poses, progress=False)
    assert len((out / "partial.jsonl").read_text().splitlines()) == 1


def test_bad_inputs_fail_before_anything_runs(tmp_path):
    bad = _write_suite(tmp_path / "bad.json", [
        {"id": "ok-1", "task": "mug", "objects": [{"name": "mug", "position": [0.5, 0, 0.45]}]},
        {"id": "broken-2", "task": "mug", "objects": [{"name": "mug", "position": [0.5, 0.45]}]}])
    with pytest.raises(SceneError, match=r"broken-2.*position"):
        run_sweep(bad, tmp_path / "a", progress=False)
    with pytest.raises(EvalError, match=r"unknown preset 'fast'.*default.*thesis"):
        run_sweep(SUITE, tmp_path / "b", presets=["fast"], progress=False)
    with pytest.raises(EvalError, match=r"unknown method 'surf'.*orb\+gms\+filter"):
        run_sweep(SUITE, tmp_path / "c", methods=["surf"], progress=False)
    with pytest.raises(EvalError, match=r"table must be 'wood' or 'grey', got 'marble'"):
        run_sweep(SUITE, tmp_path / "e", table="marble", progress=False)
    assert not any((tmp_path / d).exists() for d in "abce")
    from litebot.cli import main
    assert main(["eval", "--suite", SUITE, "--preset", "fast", "--out", str(tmp_path / "d")]) == 2


def test_an_unknown_setting_is_named_before_anything_runs(tmp_path, capsys):
    from litebot.cli import main

    assert main(["eval", "--suite", SUITE, "--set", "align.nope=1", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "SettingError: no field 'nope' in AlignConfig; known: [" in err and "'threshold_mm'" in err
    assert not (tmp_path / "o").exists()


def test_methods_modify_the_preset(tmp_path):
    config = evaluate.make_config(evaluate.RunSpec("thesis", "sift+filter"))
    assert (config.estimate.method, config.estimate.use_gms, config.estimate.use_outlier_filter) == ("sift", False, True)
    assert set(config.estimate.features) <= {"nfeatures"}  # ORB's FAST threshold dropped
    assert evaluate.method_name(evaluate.make_config(evaluate.RunSpec("thesis")).estimate) == "orb+gms+filter"


def test_overrides_reach_the_config_the_estimate_and_the_loop():
    config = evaluate.make_config(evaluate.RunSpec("default", None, {
        "image_size": 256, "estimate.n_yaw": 6, "align.threshold_mm": 3.5}))
    assert (config.image_size, config.estimate.n_yaw, config.align.threshold_mm) == (256, 6, 3.5)
    default = evaluate.make_config(evaluate.RunSpec("default"))
    assert default.align.threshold_mm == 2.0 and default.estimate.n_yaw != 6
    with pytest.raises(KeyError, match="no field 'no_such_field' in AlignConfig; known: .*'threshold_mm'"):
        evaluate.make_config(evaluate.RunSpec("default", None, {"align.no_such_field": 1}))
    # deeper than one level, as a sweep's settings, and after the method has set the detector
    deep = evaluate.make_config(evaluate.RunSpec("default", "sift", {"estimate.gms.threshold_factor": 2.5}))
    assert deep.estimate.gms["threshold_factor"] == 2.5 and deep.estimate.method == "sift"


def test_fell_off_the_table_is_reported_not_counted(tmp_path, poses):
    suite = _write_suite(tmp_path / "edge.json", [
        {"id": "ball-off", "task": "ball", "objects": [{"name": "ball", "position": [0.6, 0.9, 0.45]}]},
        {"id": "ball-on", "task": "ball", "objects": [{"name": "ball", "position": [0.6, 0.0, 0.45]}]}])
    results = run_sweep(suite, tmp_path / "out", bot_factory=StandStill, demo_poses=poses, progress=False)
    off, on = results["runs"][0]["trials"]
    assert off["failure"] == evaluate.FELL_OFF and not off["success"]
    s = results["runs"][0]["summary"]
    assert s["excluded"] == 1 and s["trials"] == 1 and s["per_task"]["ball"]["success_rate"] == 0.0


def test_backend_is_passed_to_joblib(tmp_path, poses, monkeypatch):
    seen = []
    real = evaluate.parallel_config

    @contextmanager
    def recording(**kw):
        seen.append(kw)
        with real(backend="loky", n_jobs=1):
            yield

    closed = []

    class FakeClient:
        def close(self):
            closed.append(True)

    monkeypatch.setattr(evaluate, "parallel_config", recording)
    monkeypatch.setattr(evaluate, "_dask_client", lambda address: seen.append(address) or FakeClient())
    run_sweep(SUITE, tmp_path / "dask", limit=1, backend="dask", scheduler="tcp://10.0.0.1:8786",
              jobs=4, bot_factory=StandStill, demo_poses=poses, progress=False)
    assert seen == ["tcp://10.0.0.1:8786", {"backend": "dask", "n_jobs": 4}] and closed == [True]


def test_dask_missing_says_what_to_install(tmp_path, monkeypatch):
    import builtins
    real_import = builtins.__import__

    def no_dask(name, *args, **kw):
        if name.split(".")[0] in ("distributed", "dask"):
            raise ImportError(f"No module named {name!r}")
        return real_import(name, *args, **kw)

    monkeypatch.setattr(builtins, "__import__", no_dask)
    with pytest.raises(EvalError, match="pip install dask distributed"):
        evaluate._parallel_context("dask", 2, "tcp://localhost:8786")


def test_perturbed_robot_is_seeded_and_reports_the_nominal_pose():
    from litebot.sim import World
    trial = load_suite(SUITE)["lego-1"]
    knobs = Perturbation(rgb_noise=4.0, depth_noise=0.002, mount_mm=3.0, mount_deg=0.3, seed=1)
    with World.from_trial(trial, image_size=96, renderer="tiny") as world:
        plain = world.capture()
        a = PerturbedRobot(world, knobs, "lego-1").capture()
        b = PerturbedRobot(world, knobs, "lego-1").capture()
        c = PerturbedRobot(world, knobs, "lego-2").capture()
    assert np.array_equal(a.rgb, b.rgb) and np.array_equal(a.depth, b.depth)
    assert not np.array_equal(a.rgb, c.rgb)
    np.testing.assert_allclose(a.X_WC, plain.X_WC)
    np.testing.assert_allclose(a.view, plain.view)
    assert not np.array_equal(a.rgb, plain.rgb)
    X = PerturbedRobot(world, knobs, "lego-1").X_CC
    assert np.linalg.norm(X[:3, 3]) == pytest.approx(0.003)
    assert np.degrees(np.arccos((np.trace(X[:3, :3]) - 1) / 2)) == pytest.approx(0.3)


# -- the failure breakdown by cause (issue 12, item 3) ------------------------------------------

def _record(**kw):
    base = {"id": "t", "task": "lego", "chosen_task": "lego", "success": False, "failure": "x",
            "status": "executed", "converged": True, "translation_error_m": 0.003,
            "rotation_error_sym_deg": 2.0, "held_start": True, "held_end": False}
    return {**base, **kw}


CAUSE_RECORDS = {
    "crashed": _record(status="crashed", chosen_task=None, converged=None),
    "wrong_demo": _record(chosen_task="mug", status="unreachable"),  # the wrong demo comes first
    "unreachable": _record(status="unreachable", converged=False),  # before not_converged
    "not_converged": _record(converged=False, translation_error_m=0.2),  # before wrong_pose
    "wrong_pose": _record(translation_error_m=0.05, held_start=False),  # before grasp_missed
    "grasp_missed": _record(held_start=False),
    "dropped": _record(held_start=True, held_end=False),
    "other": _record(task="domino", chosen_task="domino", held_start=None, held_end=None),
}


def test_every_failure_cause_and_its_precedence():
    for cause, record in CAUSE_RECORDS.items():
        assert evaluate.failure_cause(record) == cause, cause
    assert evaluate.failure_cause(_record(status="align_failed", converged=None)) == "not_converged"
    assert evaluate.failure_cause(_record(status="execute_failed")) == "unreachable"
    assert evaluate.failure_cause(_record(rotation_error_sym_deg=40.0)) == "wrong_pose"
    assert evaluate.failure_cause(_record(success=True, failure=None)) is None
    assert evaluate.failure_cause(_record(failure=evaluate.FELL_OFF, status=None)) is None
    assert set(CAUSE_RECORDS) == set(evaluate.CAUSES)


def test_summary_breaks_failures_down_by_cause():
    records = [dict(r, cause=evaluate.failure_cause(r)) for r in CAUSE_RECORDS.values()]
    records.append(_record(success=True, failure=None, cause=None))
    records.append(_record(failure=evaluate.FELL_OFF, status=None, cause=None))
    extras = [{"excluded": False, "traceback": "tb" if r["status"] == "crashed" else None,
               "peak_rss_mib": 1.0, "rss_increase_mib": 0.0} for r in records]
    extras[-1]["excluded"] = True
    s = evaluate._summary([{**r, "matches": 0, "rotation_error_deg": 0.0, "align_seconds": 1.0}
                           for r in records], extras)
    assert s["failures"] == {c: 1 for c in evaluate.CAUSES} and s["unreachable"] == 1
    assert s["per_task"]["lego"]["failures"]["dropped"] == 1
    assert s["per_task"]["lego"]["failures"]["other"] == 0
    assert s["per_task"]["domino"]["failures"] == {**dict.fromkeys(evaluate.CAUSES, 0), "other": 1}
    results = {"suite": "s", "litebot_version": "0", "runs": [
        {"preset": "default", "method": "orb+gms", "summary": {**s, "simulator_peak_rss_mib": None}}]}
    table = evaluate.table_markdown(results)
    assert "## Failures by cause" in table and "| grasp missed |" in table
    assert "| default: ORB + GMS | all | 1 | 1 | 1 | 1 | 1 | 1 | 1 | 1 |" in table
    assert "1 unreachable" in table


def test_speed_probe_is_the_median_time_of_the_documented_workload(monkeypatch):
    """speed_probe_ms: the median, in milliseconds, of ``repeats`` timings of OpenCV's
    cross-checked Hamming brute force on two fixed sets of 4,800 random 32-byte descriptors.
    Read against a scripted clock and a matcher that records its work (a real timing can only
    be bounded, and a bound tests nothing)."""
    import types

    import cv2

    made, matched = [], []

    class Matcher:
        def __init__(self, norm, crossCheck=False):
            made.append((norm, crossCheck))

        def match(self, a, b):
            matched.append((a.copy(), b.copy()))
            return []

    ticks = iter([0.0, 0.1, 1.0, 1.4, 2.0, 2.2, 5.0, 5.05])  # 100, 400, 200 ms; then 50 ms
    monkeypatch.setattr(cv2, "BFMatcher", Matcher)
    monkeypatch.setattr(evaluate, "time", types.SimpleNamespace(perf_counter=lambda: next(ticks)))
    assert evaluate.speed_probe_ms(repeats=3) == pytest.approx(200.0)
    assert made == [(cv2.NORM_HAMMING, True)] and len(matched) == 3
    a, b = matched[0]
    assert a.shape == b.shape == (4800, 32) and a.dtype == b.dtype == np.uint8
    assert not np.array_equal(a, b) and 100 < a.mean() < 155  # two different sets of random bytes
    assert evaluate.speed_probe_ms(repeats=0) == pytest.approx(50.0)  # at least one timing
    for again in matched[1:]:  # the same workload every time (fixed seed)
        np.testing.assert_array_equal(again[0], a)
        np.testing.assert_array_equal(again[1], b)


def test_run_sweep_keywords_are_the_settings_fields():
    """run_sweep builds a SweepSettings from its keywords in order (issue 14)."""
    import dataclasses
    import inspect

    params = list(inspect.signature(run_sweep).parameters)
    assert params == [f.name for f in dataclasses.fields(evaluate.SweepSettings)]
    assert [p for p in inspect.signature(evaluate.run_trial).parameters][:4] == [
        "trial", "run", "demos", "demo_poses"]


def test_run_trial_positional_form_is_trial_record(poses):
    """benchmarks/align.py --ab calls run_trial(trial, run, demos, poses) (issue 14): the same
    record as trial_record with the TrialSettings those arguments make."""
    trial = load_suite(SUITE)["lego-1"]
    run = evaluate.RunSpec("default")
    old = evaluate.run_trial(trial, run, "data/demos", poses, Perturbation(), StandStill, "inline")
    new = evaluate.trial_record(trial, run, evaluate.TrialSettings("data/demos", poses,
                                                                  bot_factory=StandStill,
                                                                  simulator="inline"))
    assert evaluate._untimed(old["trial"]) == evaluate._untimed(new["trial"])


def test_set_reads_none_and_json_values():
    from litebot.cli import _override

    assert _override("align.window_margin=None") == ("align.window_margin", None)
    assert _override("align.window_margin=null") == ("align.window_margin", None)
    assert _override("estimate.n_yaw=6") == ("estimate.n_yaw", 6)
    assert _override("method=orb") == ("method", "orb")


def test_stage_records_and_the_per_stage_table():
    """A two-object task's stages: the pick counts when its object was carried 5 cm or more
    (or the task succeeded), the place is the task's check; a stage never reached has none."""
    from litebot.evaluate import stage_records, stages_markdown

    ran = [{"status": "executed", "iterations": 2, "converged": True, "align_seconds": 0.2},
           {"status": "executed", "iterations": 3, "converged": True, "align_seconds": 0.3}]
    assert [s["success"] for s in stage_records(ran, True, 0.3, 2)] == [True, True]
    assert [s["success"] for s in stage_records(ran, False, 0.2, 2)] == [True, False]  # dropped beside
    assert [s["success"] for s in stage_records(ran, False, 0.01, 2)] == [False, False]  # missed
    blocked = stage_records(ran[:1], False, 0.2, 2)
    assert blocked[1]["status"] == "not_reached" and not blocked[1]["success"]
    assert [s["success"] for s in stage_records(ran[:1], True, 0.0, 1)] == [True]
    records = [{"task": "lego_tray", "success": ok, "stages": stage_records(ran, ok, moved, 2)}
               for ok, moved in ((True, 0.3), (False, 0.2), (False, 0.0), (True, 0.3))]
    per_task = {"lego_tray": {"success_rate": 0.5, "trials": 4,
                              "stage_success_rate": [0.75, 0.5],
                              "stage_align_seconds_median": [0.2, 0.3]}}
    results = {"runs": [{"preset": "default", "method": "orb+gms", "summary": {"per_task": per_task}}]}
    table = stages_markdown(results)
    assert "| stage 1 | stage 2 | whole task |" in table
    assert "| lego_tray | 75 % | 50 % | 50 % (4 trials) | 0.20 s, 0.30 s |" in table
    assert sum(r["stages"][0]["success"] for r in records) == 3
    assert stages_markdown({"runs": [{"preset": "default", "method": "orb+gms", "summary": {
        "per_task": {"mug": {"success_rate": 1.0, "trials": 2}}}}]}) == ""
