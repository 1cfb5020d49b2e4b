"""``litebot demo``: the default scene built, the arm at the start pose, the wrist view written."""

import json

import numpy as np
import pytest
from PIL import Image

from litebot.cli import main


def _capture(size=8, far=10.0):
    """An 8 x 8 wrist capture: table 0.6 m away, a 3 x 3 object 0.5 m away, one background pixel."""
    from litebot.camera import CameraModel, view_matrix_from_pose
    from litebot.robot import Observation

    cam = CameraModel(size, size, far=far)
    depth = np.full((size, size), 0.6, np.float32)
    depth[2:5, 3:6] = 0.5
    depth[7, 0] = far
    X_WC = np.eye(4)
    X_WC[:3, 3] = [0.5, 0.0, 1.0]
    rgb = np.random.default_rng(0).integers(0, 256, (size, size, 3), dtype=np.uint8)
    return Observation(rgb=rgb, depth=depth, segmentation=None, view=view_matrix_from_pose(X_WC),
                       projection=cam.projection, K=cam.K, X_WC=X_WC, X_WE=np.eye(4),
                       renderer="fake", near=cam.near, far=far, meta={"render_seconds": 0.25})


def test_demo_builds_the_trial_moves_to_its_start_pose_and_writes_the_capture(tmp_path, capsys,
                                                                              monkeypatch):
    """On a fake world (no simulator): the scene of ``--trial-json`` is built with the renderer
    and size asked for, the arm sent to the start pose above its target, and the capture
    written as it is: the RGB exactly, the depth as a picture (near bright 255, far dark 40,
    background black 0), and demo.json's figures those of the capture."""
    import litebot.sim
    from litebot.scenes import trial_from_json
    from litebot.sim import start_pose

    built, obs = [], _capture()

    class FakeWorld:
        settle_report = {"ball": {"on_table": True}}

        def __init__(self, trial, renderer, image_size):
            self.trial, self.renderer, self.image_size = trial, renderer, image_size
            self.X, self.moves = np.eye(4), []

        @classmethod
        def from_trial(cls, trial, renderer="auto", image_size=512):
            built.append(cls(trial, renderer, image_size))
            return built[-1]

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            self.closed = True

        def move_to(self, X_WE, steps=None):
            self.moves.append(np.array(X_WE))
            self.X = np.array(X_WE)

        def ee_pose(self):
            return self.X.copy()

        def capture(self):
            return obs

    monkeypatch.setattr(litebot.sim, "World", FakeWorld)
    spec = json.dumps({"id": "ball-7", "task": "ball",
                       "objects": [{"name": "ball", "position": [0.55, 0.05, 0.45]}]})
    out = tmp_path / "out"
    code = main(["demo", "--out", str(out), "--renderer", "tiny", "--size", "8", "--height", "0.62",
                 "--trial-json", spec])
    printed = capsys.readouterr().out
    assert code == 0
    world, = built
    assert world.trial == trial_from_json(spec) and (world.renderer, world.image_size) == ("tiny", 8)
    assert world.closed
    start, = world.moves
    np.testing.assert_allclose(start, start_pose((0.55, 0.05), height=0.62))

    np.testing.assert_array_equal(np.array(Image.open(out / "wrist_rgb.png")), obs.rgb)
    depth_png = np.array(Image.open(out / "wrist_depth.png"))
    expected = np.full((8, 8), 40, np.uint8)
    expected[2:5, 3:6] = 255
    expected[7, 0] = 0
    np.testing.assert_array_equal(depth_png, expected)
    report = json.loads((out / "demo.json").read_text())
    assert report["trial"] == "ball-7" and report["renderer"] == "fake"
    assert report["image_size"] == [8, 8] and report["render_seconds"] == 0.25
    assert report["depth_range_m"] == [0.5, 0.6]
    assert report["camera_position_m"] == [0.5, 0.0, 1.0]
    assert report["end_effector_position_m"] == np.round(start[:3, 3], 4).tolist()
    assert report["settled"] == FakeWorld.settle_report
    assert "litebot demo: scene 'ball-7' built in" in printed and "renderer fake, 8x8 px" in printed
    assert f"wrote {out / 'wrist_rgb.png'}, {out / 'wrist_depth.png'}, {out / 'demo.json'}" in printed


def test_demo_refuses_a_trial_that_is_not_json(tmp_path, capsys):
    assert main(["demo", "--out", str(tmp_path), "--trial-json", "{not json"]) == 2
    assert "litebot: SceneError: trial JSON is not valid JSON" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())  # refused before anything was written


def test_demo_in_a_small_simulated_world_looks_straight_down_at_the_target(tmp_path, capsys):
    """One 64 px TinyRenderer world of the default scene: the camera stands straight above the
    trial's target (the start pose puts its optical axis through it) at the height asked for,
    and the farthest surface it sees is the bare table straight below."""
    from litebot.scenes import DEFAULT_TRIAL
    from litebot.sim.world import TABLE_TOP_Z

    assert main(["demo", "--out", str(tmp_path), "--size", "64", "--renderer", "tiny"]) == 0
    capsys.readouterr()
    report = json.loads((tmp_path / "demo.json").read_text())
    camera = np.array(report["camera_position_m"])
    np.testing.assert_allclose(camera[:2], DEFAULT_TRIAL.target.position[:2], atol=1e-3)
    assert report["end_effector_position_m"][2] == pytest.approx(0.65, abs=1e-3)  # --height's default
    near, far = report["depth_range_m"]
    assert far == pytest.approx(camera[2] - TABLE_TOP_Z, abs=2e-3)
    assert near < far - 0.05  # something stands on the table
    assert all(s["on_table"] for s in report["settled"].values())
    assert np.array(Image.open(tmp_path / "wrist_rgb.png")).shape == (64, 64, 3)
    depth_png = np.array(Image.open(tmp_path / "wrist_depth.png"))
    assert depth_png.shape == (64, 64) and depth_png.min() == 40 and depth_png.max() == 255


def test_demo_says_what_to_do_when_the_wrist_sees_nothing(tmp_path, capsys, monkeypatch):
    """A view with no depth nearer than the far plane stops with a named error, not numpy's."""
    import litebot.sim

    blank = _capture()
    blank.depth[:] = blank.far

    class EmptyWorld:
        settle_report = {}

        @classmethod
        def from_trial(cls, trial, renderer="auto", image_size=512):
            return cls()

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            pass

        def move_to(self, X_WE, steps=None):
            pass

        def capture(self):
            return blank

    monkeypatch.setattr(litebot.sim, "World", EmptyWorld)
    assert main(["demo", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "litebot: DemoViewError: the wrist camera at [0.5, 0.0, 1.0] m sees nothing" in err
    assert "lower --height" in err and not (tmp_path / "out" / "demo.json").exists()
