"""The recorder panel, driven headlessly: click its buttons, read the recorder's state."""

import numpy as np
import pytest

import ipywidgets as widgets  # noqa: E402

from litebot.demo import load  # noqa: E402
from litebot.scenes import parse_trial  # noqa: E402
from litebot.sim import World, start_pose  # noqa: E402

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def world():
    trial = parse_trial({"id": "lego-panel", "task": "lego",
                         "objects": [{"name": "lego", "position": [0.6, 0.0, 0.45]}]})
    with World.from_trial(trial, image_size=64, settle_s=0.5) as w:
        yield w


@pytest.fixture
def panel(world, tmp_path):
    from litebot.widgets import recorder_panel

    world.open_gripper()
    world.move_to(start_pose((0.6, 0.0), 0.6), teleport=True)
    return recorder_panel(world, out_dir=tmp_path)


def test_panel_has_its_buttons_views_and_recorder(panel):
    assert isinstance(panel, widgets.VBox)
    for name in ("+x", "-x", "+y", "-y", "+z", "-z", "+yaw", "-yaw", "gripper", "context",
                 "keyframe", "undo", "cut", "save"):
        assert isinstance(panel.buttons[name], widgets.Button)
    assert panel.buttons["cut"].description == "cut stage here"
    assert isinstance(panel.auto_stage, widgets.Checkbox) and panel.auto_stage.value is False
    assert panel.auto_stage.description == "auto stage at gripper change"
    assert set(panel.sliders) == {"step_cm", "turn_deg"}
    assert panel.task == "lego" and panel.recorder.keyframes == []
    for image in panel.images.values():
        assert bytes(image.value).startswith(PNG)


def test_clicks_jog_with_the_slider_step_and_refresh_the_views(panel, world):
    wrist_before = bytes(panel.images["wrist"].value)
    z0 = panel.recorder.target[2, 3]
    panel.sliders["step_cm"].value = 3.0
    panel.buttons["-z"].click()
    assert panel.recorder.target[2, 3] == pytest.approx(z0 - 0.03)
    assert world.ee_pose()[2, 3] == pytest.approx(z0 - 0.03, abs=1e-3)
    assert bytes(panel.images["wrist"].value) != wrist_before  # the live view followed the arm
    panel.sliders["turn_deg"].value = 20.0
    panel.buttons["+yaw"].click()
    X = panel.recorder.target
    assert np.degrees(np.arctan2(X[1, 0], X[0, 0])) == pytest.approx(20.0)


def test_save_refuses_politely_then_saves(panel, tmp_path):
    panel.buttons["save"].click()  # nothing recorded: reported, not raised
    assert panel.saved is None and "not saved" in panel.status.value and "context" in panel.status.value
    panel.buttons["context"].click()
    panel.buttons["save"].click()
    assert panel.saved is None and "no keyframes" in panel.status.value
    panel.buttons["+x"].click()
    panel.buttons["keyframe"].click()
    panel.buttons["gripper"].click()
    panel.buttons["keyframe"].click()
    assert "2 keyframe(s)" in panel.status.value and "closed" in panel.status.value
    panel.name.value = "clicked"
    panel.buttons["save"].click()
    assert panel.saved == tmp_path / "clicked"
    demo = load(panel.saved)
    assert demo.name == "clicked" and demo.task == "lego" and demo.gripper.tolist() == [0, 1]


def test_undo_and_unreachable_are_reported(panel, world):
    panel.buttons["context"].click()
    panel.buttons["keyframe"].click()
    X_kf = panel.recorder.target.copy()
    panel.sliders["step_cm"].value = 10.0
    panel.buttons["+x"].click()
    panel.buttons["undo"].click()
    np.testing.assert_allclose(world.ee_pose()[:3, 3], X_kf[:3, 3], atol=1e-3)
    for _ in range(6):
        panel.buttons["+z"].click()
    assert "out of reach" in panel.status.value
    panel.buttons["context"].click()  # after a keyframe: refused, said in the status line
    assert "before the first keyframe" in panel.status.value


def test_stages_by_checkbox_and_by_cut_are_saved(panel, tmp_path):
    panel.buttons["cut"].click()  # before any keyframe: reported, not raised
    assert "nothing to cut yet" in panel.status.value
    panel.auto_stage.value = True
    assert panel.recorder.auto_stage and "each gripper change" in panel.status.value
    panel.buttons["context"].click()
    panel.buttons["-z"].click()
    panel.buttons["keyframe"].click()
    panel.buttons["gripper"].click()
    panel.buttons["keyframe"].click()  # the gripper closed: stage 1 starts at the next keyframe
    assert "2 stage(s)" in panel.status.value and "starts at keyframe 2" in panel.status.value
    panel.buttons["+z"].click()
    panel.buttons["keyframe"].click()
    panel.buttons["+x"].click()
    panel.buttons["cut"].click()  # by hand: stage 2 starts at keyframe 3
    assert "3 stage(s)" in panel.status.value
    panel.buttons["keyframe"].click()
    panel.auto_stage.value = False
    panel.buttons["gripper"].click()
    panel.buttons["keyframe"].click()  # the gripper opened, auto off: no stage
    assert not panel.recorder.auto_stage and "3 stage(s)" in panel.status.value
    panel.name.value = "staged"
    panel.buttons["save"].click()
    assert panel.saved == tmp_path / "staged" and "3 stage(s)" in panel.status.value
    demo = load(panel.saved)
    assert [s.start for s in demo.stages] == [0, 2, 3] and demo.gripper.tolist() == [0, 1, 1, 1, 0]
    assert (panel.saved / "context-2.png").is_file()


def test_the_box_can_start_ticked(world, tmp_path):
    from litebot.widgets import recorder_panel

    panel = recorder_panel(world, out_dir=tmp_path, auto_stage=True)
    assert panel.auto_stage.value is True and panel.recorder.auto_stage is True
    assert "auto at gripper change" in panel.status.value
