"""litebot.report: the thesis's figures beside ours, the 4.3 comparison, the robustness grid; and
the evaluation path of the thesis preset without ViT weights (retrieval="fixed", 4.3)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from litebot import evaluate, report
from litebot.evaluate import run_sweep
from litebot.scenes import OBJECT_NAMES
from litebot.sim.perturb import Perturbation

SUITE = "data/suites/thesis.json"


def _fake_results(preset="default", tasks=("lego", "mug"), rate=0.5, retrieval="classical"):
    per_task = {t: {"success_rate": rate, "translation_error_m": 0.01, "rotation_error_deg": 2.0,
                    "matches": 40.0, "rotation_error_sym_deg": 2.0, "trials": 2} for t in tasks}
    summary = {"success_rate": rate, "successes": 2, "trials": 4, "per_task": per_task,
               "peak_rss_mib": 600.0, "run_rss_increase_mib": 30.0, "align_seconds_mean": 1.5}
    trials = [{"translation_error_m": 0.01, "rotation_error_deg": 2.0, "rotation_error_sym_deg": 1.0}] * 4
    return {"suite": "slice", "runs": [{"preset": preset, "method": "orb+gms+filter",
                                        "config": {"retrieval": retrieval}, "summary": summary,
                                        "trials": trials}]}


def test_thesis_table_holds_the_cited_figures():
    t = report.thesis_table()
    assert t["memory"]["peak_rss_mib_fixed_demo"] == 874
    assert t["memory"]["peak_rss_gib_with_vit"] == 6.58
    assert t["time"]["align_seconds_mean"] == 6.11
    rows = t["table_4_2"]["methods"]
    assert set(rows) == set(evaluate.METHODS)
    for row in rows.values():  # each mean is its row's mean over the five objects
        rates = [row["per_task"][o]["success_rate"] for o in OBJECT_NAMES]
        assert row["success_rate"] == pytest.approx(sum(rates) / 5)


def test_comparison_has_one_column_per_object_and_the_thesis_row():
    md = report.comparison_markdown(_fake_results())
    header, rule, ours, thesis = md.strip().splitlines()
    assert header.count("|") == 4 and "Lego" in header and "Mug" in header  # 2 objects, 3 columns
    assert ours.startswith("| ours, default") and "s=50%" in ours
    assert thesis.startswith("| thesis, ORB + GMS + filtering") and "s=80% |" in thesis  # lego, Table 4.2
    assert "d=0.0050m θ=24.7° n=93.6" in thesis


def test_success_comparison_and_thesis_as_results():
    got = report.success_comparison(_fake_results(), methods=("orb", "orb+gms+filter"))
    assert got["ours, default: ORB + GMS + filtering"] == {"lego": 0.5, "mug": 0.5}
    assert got["thesis, ORB + GMS + filtering"] == {"lego": 0.8, "mug": 0.6}
    as_results = report.thesis_as_results(methods=["orb"])
    assert [r["method"] for r in as_results["runs"]] == ["orb"]
    from litebot.viz.evaluate import success_comparison_figure
    fig = success_comparison_figure(_fake_results(), report.thesis_as_results())
    assert len(fig.axes) == 2


def test_resources_compare_fixed_retrieval_with_874_mib():
    fixed, classical = (report.resources_comparison(_fake_results(retrieval=r))[0] for r in ("fixed", "classical"))
    assert fixed.thesis_peak_rss_mib == 874 and classical.thesis_peak_rss_mib == pytest.approx(6.58 * 1024)
    assert fixed.thesis_align_seconds_mean == 6.11
    assert "| 874 |" in report.resources_markdown([fixed])


def test_resources_add_the_simulators_process_when_it_ran_apart():
    split = _fake_results()
    split["runs"][0]["summary"]["simulator_peak_rss_mib"] = 450.0
    (row,) = report.resources_comparison(split)
    assert row.total_peak_rss_mib == 1050.0
    assert "| 600 | +30 | 450 | 1050 |" in report.resources_markdown([row])
    (inline,) = report.resources_comparison(_fake_results())  # an older results.json: one process
    assert inline.total_peak_rss_mib == 600.0 and "| 600 | +30 | - | 600 |" in report.resources_markdown([inline])


def test_perturbation_for_each_knob_and_its_axis():
    assert report.perturbation_for("rgb_noise", 8) == Perturbation(rgb_noise=8.0)
    assert report.perturbation_for("mount_jitter", (2, 0.2), seed=3) == Perturbation(mount_mm=2, mount_deg=0.2, seed=3)
    assert report.perturbation_for("light", [0, 0, 1]).light == (0.0, 0.0, 1.0)
    assert report.knob_x("light", (0, 0, 1)) == 0.0 and report.knob_x("light", (1, 0, 0.3)) == pytest.approx(73.3, abs=0.1)
    with pytest.raises(ValueError, match="knobs are"):
        report.perturbation_for("fog", 1)


def test_robustness_sweep_shares_the_unperturbed_sweep(tmp_path, monkeypatch):
    calls = []

    def fake_sweep(suite_path, out, perturbation, **kw):
        calls.append(perturbation)
        rate = 1.0 if perturbation == Perturbation() else 0.0
        return _fake_results(rate=rate)

    monkeypatch.setattr(report, "run_sweep", fake_sweep)
    grid = {"rgb_noise": (0, 8), "depth_noise": (0, 0.002), "mount_jitter": ((0, 0), (2, 0.2))}
    points = report.robustness_sweep(SUITE, tmp_path, grid=grid)
    assert len(calls) == 4  # the zero level of three knobs runs once
    assert report.robustness_curves(points) == {"rgb_noise": [(0.0, 1.0), (8.0, 0.0)],
                                                "depth_noise": [(0.0, 1.0), (2.0, 0.0)],
                                                "mount_jitter": [(0.0, 1.0), (2.0, 0.0)]}
    assert "| rgb_noise | 8 | 8 |" in report.robustness_markdown(points)
    base = report.robustness_sweep(SUITE, tmp_path, grid={"rgb_noise": (0,)}, baseline=_fake_results(rate=0.25))
    assert len(calls) == 4 and base["rgb_noise"][0].success_rate == 0.25


def test_write_subsuite_keeps_the_order_and_refuses_unknown_ids(tmp_path):
    path = report.write_subsuite(SUITE, report.TRIAL_1_IDS, tmp_path / "t1.json")
    from litebot.scenes import load_suite
    assert [t.id for t in load_suite(path)] == list(report.TRIAL_1_IDS)
    with pytest.raises(KeyError, match="lego-99"):
        report.write_subsuite(SUITE, ["lego-1", "lego-99"], tmp_path / "x.json")


def test_thesis_preset_without_vit_weights_runs_the_tasks_demo(tmp_path, monkeypatch):
    """4.3's memory test named the demonstration by hand: the sweep passes the trial's task demo,
    and the run follows it to the end. What was followed is read off the run itself (where
    it aligned from, which keyframes it transferred), against the mug demonstration on disk."""
    from litebot.bot import LiteBot
    from litebot.demo import load
    from litebot.transfer import transfer

    monkeypatch.delenv("LITEBOT_VIT_WEIGHTS", raising=False)  # jobs=1 runs in this process
    runs = []

    class Recording(LiteBot):
        def run(self, robot, **kwargs):
            runs.append(super().run(robot, **kwargs))
            return runs[-1]

    suite = report.write_subsuite(SUITE, ["mug-1"], tmp_path / "mug1.json")
    results = run_sweep(suite, tmp_path / "fixed", presets=("thesis",), limit=1, jobs=1,
                        progress=False, bot_factory=Recording)
    run, = results["runs"]
    assert run["config"]["retrieval"] == "fixed" and run["config"]["fixed_demo"] is None
    trial, = run["trials"]
    mug = load("data/demos/mug")
    assert mug.task == "mug" and trial["chosen_demo"] == mug.name
    # executed: no crash, aligned, every keyframe reached (whatever the task check then said)
    assert trial["status"] == "executed" and trial["cause"] != "crashed", trial["failure"]
    result, = runs
    np.testing.assert_allclose(result.align.X_WE_demo, mug.context.X_WE)
    np.testing.assert_allclose(result.trajectory, transfer(mug.keyframes, mug.context.X_WE,
                                                           result.align.X_WE_final, "paper"))
    assert json.loads((tmp_path / "fixed" / "results.json").read_text())["runs"][0]["trials"][0]["id"] == "mug-1"


def test_occlusion_table_has_a_row_per_mount():
    import json

    from litebot.report import occlusion_markdown

    rows = json.loads(open("data/results/occlusion.json").read())
    table = occlusion_markdown(rows).splitlines()
    assert len(table) == 2 + len(rows) and "views it covers > 10%" in table[0]
    assert table[2].startswith(f"| {rows[0]['mount_m']:g} | {rows[0]['second_views']} |")
