"""The results explorer of notebook 10, driven headless: on a hand-written sweep folder with a
fake re-run, and one real trial of a real sweep re-run to reproduce its record."""

import json

import numpy as np
import pytest

from litebot.viz.evaluate import (TrialReplay, replay_figure, replay_markdown, replay_trial,
                                  stored_record, trial_choices)
from litebot.widgets import results_panel


def _trial(tid, success, cause=None):
    return {"id": tid, "task": tid.split("-")[0], "success": success, "cause": cause,
            "chosen_demo": tid.split("-")[0], "status": "executed", "iterations": 2, "matches": 40,
            "translation_error_m": 0.001, "rotation_error_sym_deg": 0.5,
            "failure": None if success else "lego lifted 0.0 cm"}


@pytest.fixture
def folder(tmp_path):
    """A sweep of two runs of one method each ("default" and "default/orb+gms" share a
    preset, so the keys come from sweep.json, not from the presets)."""
    runs = [{"preset": "default", "method": "orb+gms", "trials": [_trial("lego-1", True), _trial("mug-1", False, "wrong_pose")]},
            {"preset": "default", "method": "orb+gms", "trials": [_trial("lego-1", False, "not_converged")]}]
    (tmp_path / "results.json").write_text(json.dumps({"suite": "s", "runs": runs}))
    (tmp_path / "sweep.json").write_text(json.dumps({"runs": ["default", "default/orb+gms"]}))
    return tmp_path


def test_the_explorer_shows_the_record_and_re_runs_on_request(folder):
    assert [v for _, v in trial_choices(folder)] == [("default", "lego-1"), ("default", "mug-1"),
                                                     ("default/orb+gms", "lego-1")]
    assert stored_record(folder, "default/orb+gms", "lego-1")["cause"] == "not_converged"
    with pytest.raises(KeyError, match="choose one of"):
        stored_record(folder, "thesis", "lego-1")
    calls = []

    def replay(run, tid):
        calls.append((run, tid))
        stored = stored_record(folder, run, tid)
        return TrialReplay(run, stored, {**stored, "iterations": 3}, None, None)

    panel = results_panel(folder, replay=replay)
    c, state = panel.controls, panel.state
    # the first failed trial first, its record and cause shown before anything re-runs
    assert state.pick == ("default", "mug-1") and "wrong_pose" in panel.children[1].value
    assert not calls and state.png == b"" and not c["rerun"].disabled
    got = panel.rerun()
    assert calls == [("default", "mug-1")] and got is state.replay and state.png[:4] == b"\x89PNG"
    assert c["rerun"].disabled  # nothing new to draw for this pick
    assert "differs from the record" in panel.children[1].value and not got.agrees
    assert got.differences() == {"iterations": (2, 3)}
    c["trial"].value = ("default/orb+gms", "lego-1")
    assert state.replay is None and state.png == b"" and "not_converged" in panel.children[1].value
    c["trial"].value = ("default", "mug-1")  # a re-run is kept, not run again
    assert state.replay is got and len(calls) == 1


def test_a_real_trial_re_runs_to_its_record_and_draws_what_it_counts(tmp_path):
    """One trial recorded as a sweep records it (notebook 10 runs the whole of run_sweep)."""
    from litebot.evaluate import RunSpec, TrialSettings, assemble, trial_record
    from litebot.scenes import load_suite
    from litebot.sim.perturb import Perturbation
    from litebot.tutorial import data_dir

    suite_file = data_dir("suites", "thesis.json")
    from litebot.demo import load_corpus

    meta = next(iter(load_corpus(data_dir("demos")))).meta  # the sweep's live camera: the corpus's
    run = RunSpec("default", None, {"image_size": int(meta.image_size[0]), "renderer": meta.renderer})
    # true object poses only enter d and theta, which the re-run must reproduce whatever they are
    poses = {t: np.eye(4) for t in ("lego", "mug", "ball", "jenga", "domino")}
    settings = TrialSettings(str(data_dir("demos")), poses, simulator="inline")
    rec = trial_record(load_suite(suite_file)["lego-1"], run, settings)
    out = tmp_path / "sweep"
    out.mkdir()
    (out / "results.json").write_text(json.dumps(assemble("thesis", [run], [load_suite(suite_file)["lego-1"]],
                                                          {"default|lego-1": rec}, {}, Perturbation())))
    (out / "sweep.json").write_text(json.dumps({
        "suite_file": str(suite_file), "runs": ["default"], "overrides": [run.overrides],
        "perturbation": Perturbation().to_json(), "table": "wood"}))
    replay = replay_trial(out, "default", "lego-1", demo_poses=poses)
    assert replay.agrees, replay.differences()
    assert replay.record["translation_error_m"] == pytest.approx(replay.stored["translation_error_m"])
    align = replay.result.align
    assert len(align.iterations) == replay.stored["iterations"]
    assert len(align.iterations[0].estimate.matches) == replay.stored["matches"]
    assert replay.context is not None and "reproduces the record" in replay_markdown(replay)
    fig = replay_figure(replay)
    top, last, curve = fig.axes
    assert np.allclose(curve.lines[0].get_ydata(), np.maximum(align.errors_mm, 1e-3))
    assert fig.get_size_inches()[0] <= 6.0
