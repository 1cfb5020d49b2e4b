"""Demonstrations on disk: round trips, every corruption named by file and field, interrupted
saves, corpora that report what they skip, and the five recorded demonstrations."""

import json
import os
import warnings
from pathlib import Path

import numpy as np
import pytest

from litebot import demo as dm
from litebot.camera import CameraModel, view_matrix_from_pose
from litebot.robot import Observation
from litebot.rotations import pose_to_matrix

DATA = Path(__file__).resolve().parents[1] / "data"
TASKS = ("lego", "mug", "ball", "jenga", "domino")


def _down(position, yaw=0.0):
    c, s = np.cos(yaw), np.sin(yaw)
    X = np.eye(4)
    X[:3, :3] = [[c, s, 0], [s, -c, 0], [0, 0, -1]]
    X[:3, 3] = position
    return X


def make_demo(name="lego", size=16, seed=0, segmentation=True, K=3):
    rng = np.random.default_rng(seed)
    cam = CameraModel(size, size)
    X_WE = _down([0.5, 0.0, 0.6])
    X_WC = X_WE.copy()
    X_WC[:3, 3] += [0.06, 0.0, 0.075]
    context = Observation(
        rgb=rng.integers(0, 256, (size, size, 3), dtype=np.uint8),
        depth=rng.uniform(0.1, 1.0, (size, size)).astype(np.float32),
        segmentation=rng.integers(-1, 4, (size, size)).astype(np.int32) if segmentation else None,
        view=view_matrix_from_pose(X_WC), projection=cam.projection, K=cam.K, X_WC=X_WC, X_WE=X_WE,
        renderer="egl", near=cam.near, far=cam.far, meta={"render_seconds": 0.05})
    poses = np.stack([_down([0.5, 0.0, 0.6 - 0.05 * k], yaw=0.3 * k) for k in range(K)])
    gripper = [0] * (K - 1) + [1]
    return dm.Demonstration.from_poses(name, "lego", poses, gripper, context, notes="a test",
                                       extra={"actions": [{"do": "keyframe"}], "tuple": (1, 2)})


@pytest.fixture
def saved(tmp_path):
    demo = make_demo()
    return demo, dm.save(demo, tmp_path / "lego")


# -- keyframes ---------------------------------------------------------------------------------

def test_keyframes_and_poses_round_trip():
    rng = np.random.default_rng(1)
    quats = rng.standard_normal((5, 4))
    poses = pose_to_matrix(rng.uniform(-1, 1, (5, 3)), quats)
    kf = dm.poses_to_keyframes(poses, [0, 1, 1, 0, 1])
    assert kf.shape == (5, 8)
    np.testing.assert_allclose(np.linalg.norm(kf[:, 3:7], axis=1), 1.0, atol=1e-12)
    back, g = dm.keyframes_to_poses(kf)
    np.testing.assert_allclose(back, poses, atol=1e-12)
    assert g.tolist() == [0, 1, 1, 0, 1]


def test_demonstration_is_frozen_and_keyframes_read_only():
    import dataclasses

    demo = make_demo()
    with pytest.raises(dataclasses.FrozenInstanceError, match="'name'"):
        demo.name = "other"
    with pytest.raises(ValueError):
        demo.keyframes[0, 0] = 1.0
    assert len(demo) == 3 and demo.poses.shape == (3, 4, 4) and demo.gripper.tolist() == [0, 0, 1]
    assert demo.meta.renderer == "egl" and demo.meta.image_size == (16, 16)
    assert demo.meta.format_version == dm.FORMAT_VERSION and demo.meta.litebot_version


@pytest.mark.parametrize("bad, words", [
    (np.zeros((2, 7)), "shape"),
    (np.r_[[0.5, 0, 0.5, 0, 0, 0, 1, 0.5]][None], "gripper"),
    (np.r_[[0.5, 0, 0.5, 0, 0, 0, 2.0, 0]][None], "norm"),
    (np.r_[[np.nan, 0, 0.5, 0, 0, 0, 1, 0]][None], "finite"),
])
def test_bad_keyframes_are_refused(bad, words):
    with pytest.raises(dm.KeyframeError, match=words):
        dm.check_keyframes(bad)


# -- round trip --------------------------------------------------------------------------------

@pytest.mark.parametrize("segmentation", [True, False])
def test_save_load_round_trip_is_exact(tmp_path, segmentation):
    demo = make_demo(segmentation=segmentation)
    folder = dm.save(demo, tmp_path / "demo")
    assert sorted(os.listdir(folder)) == ["context.npz", "context.png", "demo.json"]
    back = dm.load(folder)
    assert back == demo and dm.demos_equal(back, demo)
    assert back.context.rgb.dtype == np.uint8 and back.context.depth.dtype == np.float32
    assert (back.context.segmentation is None) == (not segmentation)
    assert [p.name for p in tmp_path.iterdir()] == ["demo"]  # no temporary folder left


def test_save_replaces_and_refuses_foreign_folders(tmp_path):
    dm.save(make_demo(seed=0), tmp_path / "d")
    new = make_demo(seed=1)
    dm.save(new, tmp_path / "d")
    assert dm.load(tmp_path / "d") == new
    (tmp_path / "photos").mkdir()
    (tmp_path / "photos" / "holiday.jpg").write_bytes(b"x")
    with pytest.raises(FileExistsError, match="not a demonstration"):
        dm.save(new, tmp_path / "photos")
    assert (tmp_path / "photos" / "holiday.jpg").exists()


# -- corruptions: each names the file and the field ---------------------------------------------

def _edit_json(folder, edit):
    path = folder / "demo.json"
    data = json.loads(path.read_text())
    edit(data)
    path.write_text(json.dumps(data))


def _rewrite_npz(folder, **changes):
    path = folder / "context.npz"
    with np.load(path) as npz:
        arrays = {k: npz[k] for k in npz.files}
    arrays.update(changes)
    arrays = {k: v for k, v in arrays.items() if v is not None}
    np.savez(path, **arrays)


def _set_keyframe(k, j, value):
    def edit(data):
        data["keyframes"]["values"][k][j] = value
    return edit


CORRUPTIONS = {
    "truncated npz": (lambda f: (f / "context.npz").write_bytes((f / "context.npz").read_bytes()[:500]),
                      "context.npz", "(file)"),
    "empty npz": (lambda f: (f / "context.npz").write_bytes(b""), "context.npz", "(file)"),
    "missing npz": (lambda f: (f / "context.npz").unlink(), "context.npz", "(file)"),
    "missing json": (lambda f: (f / "demo.json").unlink(), "demo.json", "(file)"),
    "missing png": (lambda f: (f / "context.png").unlink(), "context.png", "(file)"),
    "bad png": (lambda f: (f / "context.png").write_bytes(b"not a png"), "context.png", "(file)"),
    "bad JSON": (lambda f: (f / "demo.json").write_text('{"format": "litebot-demonstration", '),
                 "demo.json", "(file)"),
    "JSON not an object": (lambda f: (f / "demo.json").write_text("[1, 2]"), "demo.json", "(file)"),
    "depth wrong shape": (lambda f: _rewrite_npz(f, depth=np.ones((8, 8), np.float32)), "context.npz", "depth"),
    "rgb wrong shape": (lambda f: _rewrite_npz(f, rgb=np.zeros((16, 16, 4), np.uint8)), "context.npz", "rgb"),
    "rgb wrong dtype": (lambda f: _rewrite_npz(f, rgb=np.zeros((16, 16, 3), np.float32)), "context.npz", "rgb"),
    "segmentation missing": (lambda f: _rewrite_npz(f, segmentation=None), "context.npz", "segmentation"),
    "NaN depth": (lambda f: _rewrite_npz(f, depth=np.full((16, 16), np.nan, np.float32)), "context.npz", "depth"),
    "NaN keyframe": (lambda f: _edit_json(f, _set_keyframe(1, 2, float("nan"))), "demo.json", "keyframes.values"),
    "keyframes wrong shape": (lambda f: _edit_json(f, lambda d: d["keyframes"].update(
        values=[row[:7] for row in d["keyframes"]["values"]])), "demo.json", "keyframes.values"),
    "non-unit quaternion": (lambda f: _edit_json(f, _set_keyframe(0, 6, 0.5)), "demo.json", "keyframes.values"),
    "gripper 0.5": (lambda f: _edit_json(f, _set_keyframe(2, 7, 0.5)), "demo.json", "keyframes.values"),
    "future version": (lambda f: _edit_json(f, lambda d: d.update(format_version=dm.FORMAT_VERSION + 1)),
                       "demo.json", "format_version"),
    "version not an int": (lambda f: _edit_json(f, lambda d: d.update(format_version="1")), "demo.json",
                           "format_version"),
    "wrong format name": (lambda f: _edit_json(f, lambda d: d.update(format="something")), "demo.json", "format"),
    "missing name": (lambda f: _edit_json(f, lambda d: d.pop("name")), "demo.json", "name"),
    "missing keyframes": (lambda f: _edit_json(f, lambda d: d.pop("keyframes")), "demo.json", "keyframes"),
    "missing context.view": (lambda f: _edit_json(f, lambda d: d["context"].pop("view")), "demo.json",
                             "context.view"),
    "missing meta.renderer": (lambda f: _edit_json(f, lambda d: d["meta"].pop("renderer")), "demo.json",
                              "meta.renderer"),
    "view 3x3": (lambda f: _edit_json(f, lambda d: d["context"].update(view=np.eye(3).tolist())), "demo.json",
                 "context.view"),
    "view disagrees with camera pose": (lambda f: _edit_json(f, lambda d: d["context"]["view"][0].__setitem__(
        3, 5.0)), "demo.json", "context.view"),
    "X_WE not rigid": (lambda f: _edit_json(f, lambda d: d["context"]["X_WE"][0].__setitem__(0, 2.0)),
                       "demo.json", "context.X_WE"),
    "NaN in K": (lambda f: _edit_json(f, lambda d: d["context"]["K"][0].__setitem__(0, float("nan"))),
                 "demo.json", "context.K"),
    "image size disagrees": (lambda f: _edit_json(f, lambda d: d["context"].update(image_size=[32, 32])),
                             "demo.json", "meta.image_size"),
}


@pytest.mark.parametrize("corruption", list(CORRUPTIONS))
def test_every_corruption_is_named(saved, corruption):
    _, folder = saved
    corrupt, filename, field = CORRUPTIONS[corruption]
    corrupt(folder)
    with pytest.raises(dm.DemoFormatError) as info:
        dm.load(folder)
    message = str(info.value)
    assert info.value.path.name == filename, message
    assert info.value.field == field, message
    assert filename in message and repr(field) in message


def test_future_version_says_upgrade(saved):
    _, folder = saved
    _edit_json(folder, lambda d: d.update(format_version=99))
    with pytest.raises(dm.DemoFormatError, match="upgrade litebot"):
        dm.load(folder)


# -- interrupted saves -------------------------------------------------------------------------

def _fail_on_call(n, real, partial=False):
    calls = {"n": 0}

    def wrapper(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == n:
            if partial:  # write half the bytes, then die, as a crash mid-write would
                path, data = args
                Path(path).write_bytes(data[: len(data) // 2])
            raise KeyboardInterrupt("simulated crash")
        return real(*args, **kwargs)
    return wrapper


INTERRUPTIONS = {
    "writing the npz": ("_write_npz", 1, False),
    "writing the png": ("_write_png", 1, False),
    "writing the json": ("_write_json", 1, False),
    "half-way through the npz bytes": ("_fsync_write", 1, True),
    "half-way through the png bytes": ("_fsync_write", 2, True),
    "half-way through the json bytes": ("_fsync_write", 3, True),
    "renaming the old folder aside": ("rename", 1, False),
    "renaming the new folder into place": ("rename", 2, False),
}


@pytest.mark.parametrize("where", list(INTERRUPTIONS))
def test_interrupted_save_leaves_the_previous_demonstration(tmp_path, monkeypatch, where):
    old = make_demo(seed=0)
    folder = dm.save(old, tmp_path / "lego")
    name, n, partial = INTERRUPTIONS[where]
    if name == "rename":
        monkeypatch.setattr(dm.os, "rename", _fail_on_call(n, os.rename))
    else:
        monkeypatch.setattr(dm, name, _fail_on_call(n, getattr(dm, name), partial))
    with pytest.raises(KeyboardInterrupt):
        dm.save(make_demo(seed=1), folder)
    monkeypatch.undo()
    assert dm.load(folder) == old
    assert [p.name for p in tmp_path.iterdir()] == ["lego"], "temporary folders left behind"


def test_interrupted_first_save_leaves_nothing(tmp_path, monkeypatch):
    monkeypatch.setattr(dm, "_write_json", _fail_on_call(1, dm._write_json))
    with pytest.raises(KeyboardInterrupt):
        dm.save(make_demo(), tmp_path / "lego")
    assert list(tmp_path.iterdir()) == []


# -- corpora -----------------------------------------------------------------------------------

def test_corpus_reports_what_it_skips(tmp_path):
    dm.save(make_demo("a", seed=0), tmp_path / "a")
    dm.save(make_demo("b", seed=1), tmp_path / "nested" / "b")
    dm.save(make_demo("c", seed=2), tmp_path / "c")
    (tmp_path / "c" / "context.npz").write_bytes(b"PK\x03\x04 truncated")
    dm.save(make_demo("a", seed=3), tmp_path / "z-copy-of-a")
    (tmp_path / ".a.saving-xyz").mkdir()
    (tmp_path / "notes").mkdir()  # not a demonstration at all: not reported
    with pytest.warns(dm.CorpusWarning, match="skipped 3"):
        corpus = dm.load_corpus(tmp_path)
    assert corpus.names == ("a", "b") and len(corpus) == 2
    reasons = {p.name: why for p, why in corpus.skipped}
    assert set(reasons) == {"c", "z-copy-of-a", ".a.saving-xyz"}
    assert "context.npz" in reasons["c"] and "duplicate" in reasons["z-copy-of-a"]
    assert "interrupted save" in reasons[".a.saving-xyz"]
    assert corpus["b"].name == "b"
    with pytest.raises(KeyError, match="no demonstration"):
        corpus["nope"]


def test_corpus_of_good_demos_is_silent(tmp_path):
    dm.save(make_demo("a"), tmp_path / "a")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert dm.load_corpus(tmp_path).names == ("a",)
    with pytest.raises(FileNotFoundError, match="record_demos"):
        dm.load_corpus(tmp_path / "missing")


# -- the five recorded demonstrations ----------------------------------------------------------

def test_the_five_demonstrations_load_and_agree_with_their_metadata():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        corpus = dm.load_corpus(DATA / "demos")
    assert sorted(corpus.names) == sorted(TASKS)
    for demo in corpus:
        assert demo.task == demo.name
        assert demo.meta.renderer == demo.context.renderer == "egl"
        assert demo.meta.image_size == (512, 512) == demo.context.size
        assert 3 <= len(demo) <= 6
        np.testing.assert_allclose(np.linalg.norm(demo.keyframes[:, 3:7], axis=1), 1.0, atol=1e-9)
        assert set(demo.gripper.tolist()) <= {0, 1}
        # the context was taken looking straight down from high above the table
        assert demo.context.X_WE[2, 3] > 0.54 and demo.context.X_WC[2, 2] < -0.999
        assert demo.meta.extra["actions"][0]["do"] == "go_to"
        assert demo.meta.extra["trial"]["id"] == f"{demo.task}-demo"
