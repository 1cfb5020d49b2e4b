"""The two-object tasks' success checks (thesis 5.1): each passes the scripted ground-truth
solution and fails when nothing is done, when the object is let go beside the tray or the block,
and when it is still held; and the tray as litebot places it."""

import numpy as np
import pytest

from litebot.scenes import MULTISTAGE_TASKS, load_suite
from litebot.sim import World, tasks
from litebot.sim.objects import tray_geometry
from litebot.sim.world import TABLE_TOP_Z

SCENES = load_suite("data/suites/demos.json")
TWO_OBJECT = sorted(MULTISTAGE_TASKS)


def _scene(task):
    return World.from_trial(SCENES[f"{task}-demo"], image_size=32, renderer="tiny")


def _over(X, dz=0.12):
    Y = X.copy()
    Y[2, 3] += dz
    return Y


def _carry(world, task, dx=0.0, dz=0.0, release=True):
    """Pick the task's first object as the scripted solution does and take it to the place pose
    moved ``dx`` metres along x and ``dz`` up; let go there (``release``) and lift the hand
    away, or stay."""
    picked, _ = MULTISTAGE_TASKS[task]
    X_grasp = tasks.grasp_pose(world, picked)
    X = tasks.place_pose(world, task, X_grasp)
    X[:3, 3] += [dx, 0.0, dz]
    world.move_to(_over(X_grasp))
    world.move_to(X_grasp)
    world.close_gripper()
    for pose in (_over(X_grasp), _over(X), X):
        world.move_to(pose)
    if release:
        world.open_gripper()
        world.move_to(_over(X))


@pytest.mark.parametrize("task", TWO_OBJECT)
def test_the_check_fails_untouched_and_passes_the_scripted_solution(task):
    with _scene(task) as w:
        assert all(v["on_table"] for v in w.settle_report.values())
        untouched = tasks.check(w, task)
        assert not untouched and untouched.task == task and not untouched.details["held"]
        keyframes = tasks.scripted_solution(w, task)
        outcome = tasks.check(w, task)
    assert outcome, outcome.message
    assert [closed for _, closed in keyframes] == [False, False, True, True, True, True, False, False]


@pytest.mark.parametrize("task", TWO_OBJECT)
def test_the_check_fails_when_let_go_beside_the_tray_or_the_block(task):
    with _scene(task) as w:
        _carry(w, task, dx=-0.13)  # towards the robot, on the table
        outcome = tasks.check(w, task)
    assert not outcome and not outcome.details["held"]
    if MULTISTAGE_TASKS[task][1] == "tray":
        assert not outcome.details["inside"] and "outside" in outcome.message
    else:
        assert not outcome.details["over"] and outcome.details["gap_m"] < -0.02  # on the table


@pytest.mark.parametrize("task", TWO_OBJECT)
def test_the_check_fails_while_the_object_is_still_held(task):
    with _scene(task) as w:
        # set down where the scripted solution lets go, fingers closed
        _carry(w, task, dz=-tasks.RELEASE_M, release=False)
        outcome = tasks.check(w, task)
    assert not outcome and outcome.details["held"] and "held between" in outcome.message
    if MULTISTAGE_TASKS[task][1] == "tray":  # all else says it is in the tray
        assert outcome.details["inside"] and outcome.details["below_rim"]
    else:  # ... or on the block
        assert outcome.details["over"] and abs(outcome.details["gap_m"]) <= tasks.STACK_GAP_M


def test_the_tray_fits_the_scene_and_settles():
    """pybullet_data's tray is 60 cm wide and static (mass 0); ours is 18 cm, 0.3 kg, and comes
    to rest on the table where it is dropped."""
    g = tray_geometry()
    assert 0.08 < g.outer_half_m < 0.10 and 0.06 < g.inner_half_m < g.outer_half_m
    assert g.floor_z < 0.01 and 0.035 < g.rim_z < 0.04
    with _scene("lego_tray") as w:
        X_WT = w.object_pose("tray")
        assert abs(X_WT[2, 3] - TABLE_TOP_Z) < 0.005  # on the table, not hanging at 0.45 m
        np.testing.assert_allclose(X_WT[:2, 3], [0.45, 0.02], atol=1e-3)
        import pybullet as p
        assert p.getDynamicsInfo(w.objects["tray"].body, -1, physicsClientId=w.client)[0] == 0.3
