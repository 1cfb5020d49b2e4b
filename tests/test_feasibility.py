"""The feasibility check on the real simulator, and the generator with it."""

import numpy as np
import pytest

from litebot.demo import load_corpus
from litebot.scenes import generate_suite, parse_trial
from litebot.sim.feasibility import Checker, check_trial, start_poses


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
