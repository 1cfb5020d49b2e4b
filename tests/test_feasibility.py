"""The feasibility check on the real simulator, and the generator with it."""

import numpy as np
import pytest

from litebot.demo import load_corpus
from litebot.scenes import generate_suite, parse_trial
from litebot.sim.feasibility import Checker, check_trial, stage_poses, start_poses


@pytest.fixture(scope="module")
def poses():
    return start_poses(load_corpus("data/demos"))


def _lego(x, y):
    return parse_trial({"id": f"lego-{x}-{y}", "task": "lego",
                        "objects": [{"name": "lego", "position": [x, y, 0.45]}]})


def test_a_fair_trial_passes(poses):
    verdict = check_trial(_lego(0.58, 0.02), poses)
    assert verdict and verdict.scripted and verdict.pixels > 500 and verdict.on_table


def test_out_of_reach_and_out_of_view_fail(poses):
    far = check_trial(_lego(0.70, 0.05), poses)  # on the table, beyond the down-pointing reach
    assert not far and far.scripted is False and "out of reach" in far.message
    away = check_trial(_lego(0.40, 0.30), poses, scripted=False)  # far from the start pose's view
    assert not away and "out of view" in away.message and away.scripted is None


def test_generated_trials_pass_the_check_again(poses):
    checker = Checker(poses)
    suite = generate_suite(seed=7, trials=2, tasks=["lego", "mug"], distractors=1.0, clutter=1.0,
                           check=checker)
    assert suite.meta["checked"] and all(t.clutter and t.distractors for t in suite)
    for trial in suite:
        verdict = checker(trial)
        assert verdict, verdict.message
        assert np.all(np.asarray(verdict.distractor_m) >= 0.08)


# -- two-object tasks (thesis 5.1) -------------------------------------------------------------

@pytest.fixture(scope="module")
def stages():
    return stage_poses(load_corpus("data/demos"))


def _lego_tray(tray_xy, lego_xy=(0.45, -0.22)):
    return parse_trial({"id": "lego_tray-x", "task": "lego_tray", "objects": [
        {"name": "lego", "position": [*lego_xy, 0.45]}, {"name": "tray", "position": [*tray_xy, 0.45]}]})


def test_each_stage_object_is_checked_from_its_own_context_pose(stages, poses):
    assert stages["lego_tray"].shape == (2, 4, 4) and stages["lego"].shape == (1, 4, 4)
    np.testing.assert_array_equal(stages["lego_tray"][0], poses["lego_tray"])
    fair = check_trial(_lego_tray((0.42, 0.05)), stages)
    assert fair and fair.scripted and len(fair.stage_pixels) == 2 and min(fair.stage_pixels) > 500
    assert fair.pixels == fair.stage_pixels[0]
    # the tray 26 cm beyond where the second stage's context looked: on the table, out of view
    away = check_trial(_lego_tray((0.45, 0.28)), stages, scripted=False)
    assert not away and "out of view: the tray" in away.message and "stage 1" in away.message
    assert check_trial(_lego_tray((0.45, 0.28)), poses, scripted=False)  # one pose: the lego only


def test_generated_two_object_trials_pass_the_check_again(stages):
    checker = Checker(stages)
    suite = generate_suite(seed=9, trials=3, tasks=["lego_tray", "ball_tray", "lego_jenga"],
                           distractors=1.0, check=checker)
    for trial in suite:
        verdict = checker(trial)
        assert verdict and verdict.scripted, verdict.message
        assert len(verdict.stage_pixels) == 2 and np.all(np.asarray(verdict.distractor_m) >= 0.08)
