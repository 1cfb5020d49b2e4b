"""The recorder (thesis 3.1.2) on a small simulated world, and the replay of the five
demonstrations in their own scenes: each must pass its task's check."""

from pathlib import Path

import numpy as np
import pytest

from litebot import record as rec
from litebot.demo import load, load_corpus
from litebot.scenes import load_suite

from litebot.sim import World, start_pose  # noqa: E402
from litebot.sim.tasks import check, rest_height  # noqa: E402

DATA = Path(__file__).resolve().parents[1] / "data"
SUITE = load_suite(DATA / "suites" / "demos.json")
TASKS = ("lego", "mug", "ball", "jenga", "domino")


@pytest.fixture(scope="module")
def world():
    with World.from_trial(SUITE["lego-demo"], image_size=64, settle_s=0.5) as w:
        yield w


@pytest.fixture
def recorder(world):
    world.open_gripper()
    world.move_to(start_pose((0.6, 0.0), 0.6), teleport=True)
    return rec.Recorder(world, translate_step=0.02)


# -- pure parts --------------------------------------------------------------------------------

def test_jogged_pose_translates_in_world_and_rotates_about_own_axes():
    X = start_pose((0.6, 0.0), 0.6)
    Y = rec.jogged_pose(X, dp_W=[0.01, 0, -0.02], rotvec_E=[0, 0, np.pi / 2])
    np.testing.assert_allclose(Y[:3, 3], X[:3, 3] + [0.01, 0, -0.02])
    # a quarter turn about its own z, which points down: the hand's x goes to its old y
    np.testing.assert_allclose(Y[:3, 0], X[:3, 1], atol=1e-12)
    np.testing.assert_allclose(Y[:3, 2], X[:3, 2], atol=1e-12)


class FakeArm:
    """The Robot protocol and nothing else, logging each call."""

    def __init__(self):
        self.X = np.eye(4)
        self.calls = []
        self.gripper_closed = False

    def capture(self):
        raise AssertionError("replay must not capture")

    def ee_pose(self):
        return self.X.copy()

    def move_to(self, X_WE, steps=None):
        self.calls.append(("move", np.round(X_WE[2, 3], 3), steps))
        self.X = np.array(X_WE)

    def open_gripper(self):
        self.calls.append(("open",))
        self.gripper_closed = False

    def close_gripper(self):
        self.calls.append(("close",))
        self.gripper_closed = True


def test_the_fake_arm_is_a_robot_and_the_recorder_starts_from_its_gripper():
    from litebot.robot import Robot

    arm = FakeArm()
    assert isinstance(arm, Robot)
    del arm.gripper_closed
    assert not isinstance(arm, Robot)  # the protocol asks for it
    arm = FakeArm()
    arm.close_gripper()
    assert rec.Recorder(arm).gripper == 1 and rec.Recorder(FakeArm()).gripper == 0


def test_replay_applies_gripper_changes_after_reaching_the_pose():
    demo = load(DATA / "demos" / "lego")
    arm = FakeArm()
    result = rec.replay(demo, arm, steps=7, from_context=False)
    z = np.round(demo.keyframes[:, 2], 3)
    assert arm.calls == [("move", z[0], 7), ("open",), ("move", z[1], 7), ("move", z[2], 7), ("close",),
                         ("move", z[3], 7)]
    np.testing.assert_allclose(result.errors_m, 0.0, atol=1e-12)
    arm = FakeArm()
    rec.replay(demo, arm, steps=3)
    assert arm.calls[0] == ("move", np.round(demo.context.X_WE[2, 3], 3), 3)


# -- the recorder ------------------------------------------------------------------------------

def test_finish_refuses_without_context_or_keyframes(recorder):
    with pytest.raises(rec.NoContextError, match="capture_context"):
        recorder.finish("x", "lego")
    recorder.keyframe()
    with pytest.raises(rec.NoContextError):
        recorder.finish("x", "lego")
    fresh = rec.Recorder(recorder.robot)
    fresh.capture_context()
    with pytest.raises(rec.NoKeyframesError, match="keyframe"):
        fresh.finish("x", "lego")
    assert issubclass(rec.NoKeyframesError, rec.RecorderError)


def test_context_only_before_the_first_keyframe(recorder):
    recorder.capture_context()
    recorder.keyframe()
    with pytest.raises(rec.RecorderError, match="before the first keyframe"):
        recorder.capture_context()


def test_jogs_add_up_and_keyframes_record_pose_and_gripper(recorder, world):
    X0 = recorder.target.copy()
    recorder.capture_context()
    assert recorder.press("+x") and recorder.press("+x") and recorder.press("-z")
    np.testing.assert_allclose(recorder.target[:3, 3], X0[:3, 3] + [0.04, 0, -0.02], atol=1e-12)
    np.testing.assert_allclose(world.ee_pose()[:3, 3], recorder.target[:3, 3], atol=1e-3)
    recorder.keyframe()
    recorder.press("gripper")
    recorder.keyframe()
    recorder.rotate_step = np.radians(30)
    assert recorder.press("+yaw")
    yaw = np.arctan2(recorder.target[1, 0], recorder.target[0, 0])
    assert yaw == pytest.approx(np.radians(30), abs=1e-9)  # anticlockwise seen from above
    recorder.keyframe()
    demo = recorder.finish("mine", "lego", notes="test")
    assert len(demo) == 3 and demo.gripper.tolist() == [0, 1, 1]
    assert [a["do"] for a in demo.meta.extra["actions"]][:2] == ["capture_context", "jog"]
    assert demo.meta.renderer == world.renderer and demo.meta.image_size == (64, 64)


def test_unreachable_jog_reports_and_does_not_move(recorder, world):
    before = world.ee_pose()
    result = recorder.translate("x", +1, step=1.5)
    assert not result and "out of reach" in result.message and "stayed put" in result.message
    np.testing.assert_allclose(world.ee_pose(), before, atol=1e-6)
    np.testing.assert_allclose(recorder.target, before, atol=1e-3)
    with pytest.raises(rec.RecorderError, match="failed"):
        rec.perform(recorder, "step 1.5")
        rec.perform(recorder, "+x")


def test_undo_reverts_to_the_last_keyframe(recorder, world):
    assert not recorder.undo()  # nothing to go back to yet
    recorder.capture_context()
    rec.perform(recorder, "-z*2")
    recorder.keyframe()
    X_kf = recorder.target.copy()
    rec.perform(recorder, "+y*2")
    recorder.press("gripper")
    assert recorder.undo()
    np.testing.assert_allclose(world.ee_pose()[:3, 3], X_kf[:3, 3], atol=1e-3)
    assert recorder.gripper == 0 and not world.gripper_closed
    assert recorder.drop_keyframe() and recorder.keyframes == []
    np.testing.assert_allclose(world.ee_pose()[:3, 3], recorder.context.X_WE[:3, 3], atol=1e-3)


def test_perform_reads_steps_and_repeats(recorder):
    z0 = recorder.target[2, 3]
    rec.perform(recorder, "step 0.01")
    rec.perform(recorder, "-z*3")
    rec.perform(recorder, "turn 45")
    assert recorder.target[2, 3] == pytest.approx(z0 - 0.03)
    assert recorder.rotate_step == pytest.approx(np.pi / 4)
    with pytest.raises(ValueError, match="unknown button"):
        rec.perform(recorder, "jump")


# -- the five demonstrations, replayed in their own scenes -------------------------------------

def _replay_in_scene(demo):
    # no pictures needed, and the module's world holds this process's EGL renderer
    with World.from_trial(SUITE[f"{demo.task}-demo"], image_size=64, renderer="tiny") as world:
        rest_height(world, demo.task)  # the pick check measures the lift from the resting height
        result = rec.replay(demo, world, steps=200)
        return result, check(world, demo.task)


@pytest.fixture(scope="module")
def replays():
    corpus = load_corpus(DATA / "demos")
    return {demo.task: (demo, *_replay_in_scene(demo)) for demo in corpus}


def test_each_demonstration_replays_to_success(replays):
    outcomes = {task: outcome for task, (_, _, outcome) in replays.items()}
    assert sorted(outcomes) == sorted(TASKS)
    failed = {t: o.message for t, o in outcomes.items() if not o}
    assert not failed, f"{5 - len(failed)} of 5 replays succeeded; failed: {failed}"
    for _, result, _ in replays.values():
        assert np.all(result.errors_m < 5e-3)  # every keyframe reached within 5 mm


def test_replay_is_deterministic(replays):
    demo, first, _ = replays["ball"]
    second, _ = _replay_in_scene(demo)
    assert np.abs(second.final_X_WE[:3, 3] - first.final_X_WE[:3, 3]).max() < 1e-6
    np.testing.assert_allclose(second.reached, first.reached, atol=1e-6)
