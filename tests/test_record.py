"""The recorder (thesis 3.1.2) on a small simulated world and on a fake arm, its stages (thesis
5.1: a new context at each gripper change, or where the demonstrator cuts), and the replay of the
eight demonstrations in their own scenes (the five of the thesis, and the three two-object tasks,
each recorded in two stages): each must pass its task's check."""

from pathlib import Path

import numpy as np
import pytest

from litebot import record as rec
from litebot.demo import load, load_corpus, save, split_stages
from litebot.scenes import TASK_NAMES, load_suite, task_objects

from litebot.sim import World, start_pose  # noqa: E402
from litebot.sim.tasks import check, rest_height  # noqa: E402

DATA = Path(__file__).resolve().parents[1] / "data"
SUITE = load_suite(DATA / "suites" / "demos.json")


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


class CameraArm(FakeArm):
    """A FakeArm with a camera: each capture is logged with the gripper state and height it saw,
    and its image holds the capture's number."""

    def capture(self):
        from litebot.camera import CameraModel, view_matrix_from_pose
        from litebot.robot import Observation

        n = sum(call[0] == "capture" for call in self.calls)
        self.calls.append(("capture", self.gripper_closed, np.round(self.X[2, 3], 3)))
        cam = CameraModel(4, 4)
        return Observation(rgb=np.full((4, 4, 3), n, np.uint8), depth=np.ones((4, 4), np.float32),
                           segmentation=None, view=view_matrix_from_pose(self.X), projection=cam.projection,
                           K=cam.K, X_WC=self.X.copy(), X_WE=self.X.copy(), renderer="fake")


# pick, place, pick again, place again: the gripper closes at keyframes 2 and 6, opens at 4 and 8
TWO_PICKS = ["context", "keyframe", "-z", "keyframe", "gripper", "keyframe", "+x", "keyframe",
             "gripper", "keyframe", "+z", "keyframe", "-z", "gripper", "keyframe", "+x", "keyframe",
             "gripper", "keyframe"]


def test_auto_stage_captures_a_context_right_after_each_gripper_change():
    arm = CameraArm()
    recorder = rec.Recorder(arm, translate_step=0.05, auto_stage=True)
    for line in TWO_PICKS:
        rec.perform(recorder, line)
    demo = recorder.finish("two-picks", "lego")
    assert demo.gripper.tolist() == [0, 0, 1, 1, 0, 0, 1, 1, 0]
    # the release at the last keyframe captured a context for a stage with nothing in it
    assert [s.start for s in recorder.stages] == [0, 3, 5, 7, 9]
    assert [s.start for s in demo.stages] == [0, 3, 5, 7] == list(split_stages(demo.keyframes).starts)
    # each context was taken after its keyframe was saved, with the gripper already changed,
    # and before the arm moved on; it is the view from that keyframe's pose
    captures = [i for i, call in enumerate(arm.calls) if call[0] == "capture"]
    assert [arm.calls[i][1] for i in captures] == [False, True, False, True, False]
    assert [arm.calls[i - 1][0] for i in captures[1:]] == ["close", "open", "close", "open"]
    assert all(arm.calls[i + 1][0] == "move" for i in captures[:-1])
    for stage in demo.stages[1:]:
        np.testing.assert_allclose(stage.context.X_WE, demo.poses[stage.start - 1], atol=1e-12)
    assert [int(s.context.rgb[0, 0, 0]) for s in demo.stages] == [0, 1, 2, 3]
    assert [a for a in demo.meta.extra["actions"] if a["do"] == "stage_at_gripper"] == [
        {"do": "stage_at_gripper", "start": k} for k in (3, 5, 7, 9)]


def test_auto_stage_is_off_by_default():
    arm = CameraArm()
    recorder = rec.Recorder(arm, translate_step=0.05)
    assert recorder.auto_stage is False
    for line in TWO_PICKS:
        rec.perform(recorder, line)
    demo = recorder.finish("two-picks", "lego")
    assert len(demo.stages) == 1 and sum(call[0] == "capture" for call in arm.calls) == 1
    rec.perform(recorder, "auto-stage on")
    assert recorder.auto_stage
    rec.perform(recorder, "auto-stage off")
    assert not recorder.auto_stage
    with pytest.raises(ValueError, match="'on' or 'off'"):
        rec.perform(recorder, "auto-stage maybe")


def test_a_stage_cut_by_hand():
    arm = CameraArm()
    recorder = rec.Recorder(arm, translate_step=0.05)
    recorder.capture_context()
    with pytest.raises(rec.RecorderError, match="capture_context"):
        recorder.cut_stage()  # before the first keyframe the context is stage 0's
    rec.perform(recorder, "keyframe")
    rec.perform(recorder, "-z")
    rec.perform(recorder, "keyframe")
    rec.perform(recorder, "+z*2")  # up, to see the next object whole
    first = recorder.press("cut")
    assert "stage 1 context captured" in recorder.message and "starts at keyframe 2" in recorder.message
    # where the arm is now, 10 cm above keyframe 1, not a keyframe's pose
    np.testing.assert_allclose(first.X_WE[2, 3], recorder.keyframes[1][0][2, 3] + 0.1, atol=1e-12)
    again = recorder.cut_stage()  # cutting again captures the context again
    assert "captured again" in recorder.message and len(recorder.stages) == 2
    assert recorder.stages[1].context is again
    rec.perform(recorder, "keyframe")
    rec.perform(recorder, "keyframe")
    demo = recorder.finish("cut", "lego")
    assert [s.start for s in demo.stages] == [0, 2] and demo.stages[1].context is again
    cut = np.zeros(len(demo), bool)
    cut[2] = True
    assert split_stages(demo.keyframes, cut=cut, at_gripper=False).starts == (0, 2)
    assert list(demo.stage_range(1)) == [2, 3]


def test_dropping_the_keyframe_a_stage_began_after_drops_the_stage():
    arm = CameraArm()
    recorder = rec.Recorder(arm, translate_step=0.05, auto_stage=True)
    for line in ("context", "keyframe", "gripper", "keyframe"):
        rec.perform(recorder, line)
    assert [s.start for s in recorder.stages] == [0, 2]
    assert recorder.drop_keyframe() and "stage that began after it is gone" in recorder.message
    assert [s.start for s in recorder.stages] == [0]
    recorder.keyframe()  # the drop took the arm back to keyframe 0, gripper open: no change
    assert [s.start for s in recorder.stages] == [0]
    recorder.cut_stage()
    demo = recorder.finish("after-cut", "lego")  # cut after the last keyframe: left out
    assert len(recorder.stages) == 2 and len(demo.stages) == 1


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
    with pytest.raises(rec.RecorderError, match="before the first keyframe.*cut_stage"):
        recorder.capture_context()


def test_stages_on_the_simulator_are_captured_and_saved(world, tmp_path):
    recorder = rec.Recorder(world, translate_step=0.04)
    for line in ("auto-stage on", "context", "-z*2", "keyframe", "gripper", "keyframe", "+z*2",
                 "keyframe", "+x", "keyframe"):
        rec.perform(recorder, line)
    demo = recorder.finish("lift-and-look", "lego")
    assert demo.gripper.tolist() == [0, 1, 1, 1] and [s.start for s in demo.stages] == [0, 2]
    stage = demo.stages[1]
    # taken at the grasp, fingers closed, before the lift: 8 cm lower than the first context
    np.testing.assert_allclose(stage.context.X_WE[:3, 3], demo.poses[1][:3, 3], atol=1e-3)
    assert demo.context.X_WE[2, 3] - stage.context.X_WE[2, 3] == pytest.approx(0.08, abs=1e-3)
    assert stage.context.rgb.shape == (64, 64, 3) and not np.array_equal(stage.context.rgb, demo.context.rgb)
    assert stage.context.segmentation is not None
    back = load(save(demo, tmp_path / "lift-and-look"))
    assert back == demo and (tmp_path / "lift-and-look" / "context-1.npz").is_file()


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


# -- the eight demonstrations, replayed in their own scenes ------------------------------------

def _replay_in_scene(demo):
    # no pictures needed, and the module's world holds this process's EGL renderer
    with World.from_trial(SUITE[f"{demo.task}-demo"], image_size=64, renderer="tiny") as world:
        # a pick check measures the lift from the resting height
        rest_height(world, task_objects(demo.task)[0])
        result = rec.replay(demo, world, steps=200)
        return result, check(world, demo.task)


@pytest.fixture(scope="module")
def replays():
    corpus = load_corpus(DATA / "demos")
    return {demo.task: (demo, *_replay_in_scene(demo)) for demo in corpus}


def test_each_demonstration_replays_to_success(replays):
    outcomes = {task: outcome for task, (_, _, outcome) in replays.items()}
    assert sorted(outcomes) == sorted(TASK_NAMES)
    failed = {t: o.message for t, o in outcomes.items() if not o}
    assert not failed, f"{len(outcomes) - len(failed)} of {len(outcomes)} replays succeeded; failed: {failed}"
    for _, result, _ in replays.values():
        assert np.all(result.errors_m < 5e-3)  # every keyframe reached within 5 mm


def test_replay_is_deterministic(replays):
    demo, first, _ = replays["ball"]
    second, _ = _replay_in_scene(demo)
    assert np.abs(second.final_X_WE[:3, 3] - first.final_X_WE[:3, 3]).max() < 1e-6
    np.testing.assert_allclose(second.reached, first.reached, atol=1e-6)
