"""Demonstrations on disk: round trips, every corruption named by file and field, interrupted
saves, corpora that report what they skip, the eight recorded demonstrations (the thesis's five,
and three two-object tasks in two stages), and the stages of a multi-stage demonstration (thesis
5.1): where they split, their files, format versions 1 and 2."""

import json
import os
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from litebot import demo as dm
from litebot.camera import CameraModel, view_matrix_from_pose
from litebot.robot import Observation
from litebot.rotations import pose_to_matrix

DATA = Path(__file__).resolve().parents[1] / "data"
TASKS = ("lego", "mug", "ball", "jenga", "domino")
TWO_OBJECT = ("lego_tray", "ball_tray", "lego_jenga")


def _down(position, yaw=0.0):
    c, s = np.cos(yaw), np.sin(yaw)
    X = np.eye(4)
    X[:3, :3] = [[c, s, 0], [s, -c, 0], [0, 0, -1]]
    X[:3, 3] = position
    return X


def make_context(size=16, seed=0, segmentation=True, position=(0.5, 0.0, 0.6)):
    rng = np.random.default_rng(seed)
    cam = CameraModel(size, size)
    X_WE = _down(position)
    X_WC = X_WE.copy()
    X_WC[:3, 3] += [0.06, 0.0, 0.075]
    return Observation(
        rgb=rng.integers(0, 256, (size, size, 3), dtype=np.uint8),
        depth=rng.uniform(0.1, 1.0, (size, size)).astype(np.float32),
        segmentation=rng.integers(-1, 4, (size, size)).astype(np.int32) if segmentation else None,
        view=view_matrix_from_pose(X_WC), projection=cam.projection, K=cam.K, X_WC=X_WC, X_WE=X_WE,
        renderer="egl", near=cam.near, far=cam.far, meta={"render_seconds": 0.05})


def make_demo(name="lego", size=16, seed=0, segmentation=True, K=3, gripper=None, starts=(0,)):
    """A K-keyframe demonstration; ``starts`` beyond 0 add stages, each with its own context."""
    contexts = [make_context(size, seed + 10 * i, segmentation, position=(0.5, 0.1 * i, 0.6))
                for i in range(len(starts))]
    poses = np.stack([_down([0.5, 0.0, 0.6 - 0.05 * k], yaw=0.3 * k) for k in range(K)])
    gripper = [0] * (K - 1) + [1] if gripper is None else gripper
    later = [dm.Stage(s, c) for s, c in zip(starts[1:], contexts[1:])]
    return dm.Demonstration.from_poses(name, "lego", poses, gripper, contexts[0], notes="a test",
                                       extra={"actions": [{"do": "keyframe"}], "tuple": (1, 2)},
                                       later_stages=later)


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


def test_segmentation_can_be_left_unread(tmp_path):
    demo = make_demo(segmentation=True)
    dm.save(demo, tmp_path / "demos" / "d")
    back = dm.load(tmp_path / "demos" / "d", segmentation=False)
    assert back.context.segmentation is None
    assert np.array_equal(back.context.rgb, demo.context.rgb)
    assert np.array_equal(back.context.depth, demo.context.depth)
    corpus = dm.load_corpus(tmp_path / "demos", segmentation=False)
    assert [d.context.segmentation for d in corpus] == [None]
    assert next(iter(dm.load_corpus(tmp_path / "demos"))).context.segmentation is not None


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


def _rewrite_npz(folder, name="context.npz", **changes):
    path = folder / name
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


def _assert_named(folder, filename, field):
    with pytest.raises(dm.DemoFormatError) as info:
        dm.load(folder)
    message = str(info.value)
    assert info.value.path.name == filename, message
    assert info.value.field == field, message
    assert filename in message and repr(field) in message


@pytest.mark.parametrize("corruption", list(CORRUPTIONS))
def test_every_corruption_is_named(saved, corruption):
    _, folder = saved
    corrupt, filename, field = CORRUPTIONS[corruption]
    corrupt(folder)
    _assert_named(folder, filename, field)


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


# -- the eight recorded demonstrations ---------------------------------------------------------

def test_the_eight_demonstrations_load_and_agree_with_their_metadata():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        corpus = dm.load_corpus(DATA / "demos")
    assert sorted(corpus.names) == sorted(TASKS + TWO_OBJECT)
    for demo in corpus:
        assert demo.task == demo.name
        assert demo.meta.renderer == demo.context.renderer == "egl"
        assert demo.meta.image_size == (512, 512) == demo.context.size
        assert 3 <= len(demo) <= 6 if demo.task in TASKS else len(demo) == 8
        np.testing.assert_allclose(np.linalg.norm(demo.keyframes[:, 3:7], axis=1), 1.0, atol=1e-9)
        assert set(demo.gripper.tolist()) <= {0, 1}
        # the context was taken looking straight down from high above the table
        assert demo.context.X_WE[2, 3] > 0.54 and demo.context.X_WC[2, 2] < -0.999
        assert demo.meta.extra["actions"][0]["do"] == "go_to"
        assert demo.meta.extra["trial"]["id"] == f"{demo.task}-demo"


@pytest.mark.parametrize("task", TWO_OBJECT)
def test_each_two_object_demonstration_has_two_stages(task):
    """Stage 0 picks and lifts; stage 1, its context captured with the object held where the
    camera looks down at the second object, lowers, lets go and lifts away (thesis 5.1)."""
    demo = dm.load(DATA / "demos" / task)
    assert [s.start for s in demo.stages] == [0, 4]
    assert demo.gripper.tolist() == [0, 0, 1, 1, 1, 1, 0, 0]
    assert list(demo.stage_range(0)) == [0, 1, 2, 3] and list(demo.stage_range(1)) == [4, 5, 6, 7]
    second = demo.stages[1].context
    assert second.size == demo.context.size and second.renderer == "egl"
    assert second.X_WE[2, 3] == pytest.approx(0.59, abs=1e-3) and second.X_WC[2, 2] < -0.999
    # the hand at the second stage's first keyframe is 6 cm on from where the camera looked (the
    # context keeps the pose measured, within the arm's 1 mm of the one commanded)
    np.testing.assert_allclose(demo.poses[4][:3, 3] - second.X_WE[:3, 3], [0.06, 0.0, 0.0], atol=1e-3)
    assert (DATA / "demos" / task / "context-1.npz").exists()
    assert demo.meta.extra["actions"][-1]["do"] == "keyframe"
    assert sum(a["do"] == "cut_stage" for a in demo.meta.extra["actions"]) == 1


# -- stages (thesis 5.1) -----------------------------------------------------------------------

def _keyframes(gripper):
    kf = np.tile([0.5, 0.0, 0.5, 1.0, 0.0, 0.0, 0.0, 0.0], (len(gripper), 1))
    kf[:, 2] -= 0.01 * np.arange(len(gripper))
    kf[:, 7] = gripper
    return kf


def test_stages_start_right_after_each_gripper_change():
    # pick, place, pick again, place again: close at 2, open at 4, close at 6, open at 8 (the last)
    kf = _keyframes([0, 0, 1, 1, 0, 0, 1, 1, 0])
    assert dm.gripper_changes(kf).tolist() == [False, False, True, False, True, False, True, False, True]
    split = dm.split_stages(kf)
    assert split.starts == (0, 3, 5, 7)  # the release at the last keyframe leaves nothing to run
    assert split.causes == ("start", "gripper closed", "gripper opened", "gripper closed")
    assert [list(r) for r in split.ranges] == [[0, 1, 2], [3, 4], [5, 6], [7, 8]]
    assert len(split) == 4 and split.n_keyframes == 9
    # each stage but the first begins with the gripper as the change left it
    assert [kf[s, 7] for s in split.starts[1:]] == [1, 0, 1]


def test_a_gripper_closed_from_the_start_is_no_change():
    assert dm.split_stages(_keyframes([1, 1, 1])).starts == (0,)
    assert dm.split_stages(_keyframes([0])).starts == (0,)


def test_cuts_by_hand_and_the_gripper_switch():
    kf = _keyframes([0, 0, 1, 1, 1])
    cut = [True, False, False, False, True]  # a cut at keyframe 0 is stage 0's own start
    split = dm.split_stages(kf, cut=cut)
    assert split.starts == (0, 3, 4) and split.causes == ("start", "gripper closed", "cut")
    assert dm.split_stages(kf, cut=cut, at_gripper=False).starts == (0, 4)
    assert dm.split_stages(kf, at_gripper=False).starts == (0,)
    both = dm.split_stages(kf, cut=[0, 0, 0, 1, 0])  # a cut where the gripper cuts anyway
    assert both.starts == (0, 3) and both.causes == ("start", "gripper closed")
    with pytest.raises(ValueError, match="one per keyframe"):
        dm.split_stages(kf, cut=[True])


def test_the_shipped_lego_splits_after_its_grasp():
    demo = dm.load(DATA / "demos" / "lego")  # above, down to the grasp, close, lift
    assert demo.gripper.tolist() == [0, 0, 1, 1]
    assert dm.split_stages(demo.keyframes).starts == (0, 3)


@pytest.mark.parametrize("starts, words", [
    ((1, 3), "must start at 0"),
    ((0, 3, 3), "strictly increase"),
    ((0, 4, 2), "strictly increase"),
    ((0, 6), "only 6 keyframes"),
    ((0, 2.0), "integer"),
    ((), "at least one stage"),
])
def test_bad_stage_starts_are_refused(starts, words):
    with pytest.raises(dm.StageError, match=words):
        dm.check_stage_starts(starts, 6)


def test_a_demonstration_checks_its_stages():
    demo = make_demo(K=6, gripper=[0, 0, 1, 1, 0, 0], starts=(0, 3, 5))
    assert [s.start for s in demo.stages] == [0, 3, 5] and demo.stages[0].context is demo.context
    assert [list(demo.stage_range(i)) for i in range(3)] == [[0, 1, 2], [3, 4], [5]]
    with pytest.raises(IndexError, match="3 stage"):
        demo.stage_range(3)
    with pytest.raises(dm.StageError, match="strictly increase"):
        make_demo(K=6, starts=(0, 3, 3))
    with pytest.raises(dm.StageError, match="only 6 keyframes"):
        make_demo(K=6, starts=(0, 6))
    with pytest.raises(dm.StageError, match="not after stage 0"):
        make_demo(K=6, starts=(0, 0))
    with pytest.raises(dm.StageError, match="only 2 keyframes"):
        replace(demo, keyframes=demo.keyframes[:2])  # stage 1 would start past the end
    single = make_demo()
    assert len(single.stages) == 1 and single.stages[0].context is single.context
    assert list(single.stage_range(0)) == [0, 1, 2]


def test_replacing_the_context_replaces_stage_0s_and_keeps_the_rest():
    # the idiom callers use to give a demonstration a re-recorded context (tests/test_retrieval.py)
    demo = make_demo(K=6, starts=(0, 3, 5))
    new = make_context(seed=7)
    changed = replace(demo, context=new)
    assert changed.stages[0].context is new and changed.context is new
    assert [s.start for s in changed.stages] == [0, 3, 5]
    assert changed.stages[1].context is demo.stages[1].context


def test_demos_equal_compares_the_stages():
    a = make_demo(K=6, starts=(0, 3))
    assert a == make_demo(K=6, starts=(0, 3))
    assert a != make_demo(K=6, starts=(0, 4))
    assert a != make_demo(K=6)
    changed = replace(a, later_stages=(dm.Stage(3, make_context(seed=99)),))
    assert changed != a  # only stage 1's context differs


def test_multi_stage_round_trip_is_exact(tmp_path):
    demo = make_demo(K=6, gripper=[0, 0, 1, 1, 0, 0], starts=(0, 3, 5))
    folder = dm.save(demo, tmp_path / "two-picks")
    assert sorted(os.listdir(folder)) == ["context-1.npz", "context-1.png", "context-2.npz",
                                          "context-2.png", "context.npz", "context.png", "demo.json"]
    data = json.loads((folder / "demo.json").read_text())
    assert data["format_version"] == 2 == dm.FORMAT_VERSION
    assert [e["start"] for e in data["stages"]] == [0, 3, 5] and "context" not in data["stages"][0]
    assert data["stages"][2]["context"]["arrays"] == "context-2.npz"
    back = dm.load(folder)
    assert back == demo and len(back.stages) == 3 and back.stages[0].context is back.context
    np.testing.assert_array_equal(back.stages[2].context.rgb, demo.stages[2].context.rgb)
    assert back.meta.format_version == 2


def test_a_single_stage_demonstration_is_written_as_version_2(tmp_path):
    folder = dm.save(make_demo(), tmp_path / "d")
    data = json.loads((folder / "demo.json").read_text())
    assert data["format_version"] == 2 and data["stages"] == [{"start": 0}]
    assert sorted(os.listdir(folder)) == ["context.npz", "context.png", "demo.json"]


def _as_version_1(data):
    """demo.json as litebot wrote it before stages: no "stages", no "image"."""
    data["format_version"] = 1
    data.pop("stages")
    data["context"].pop("image")


def test_a_version_1_folder_loads_as_one_stage(saved):
    demo, folder = saved
    _edit_json(folder, _as_version_1)
    back = dm.load(folder)
    assert back == demo and back.meta.format_version == 1
    assert len(back.stages) == 1 and back.stages[0].start == 0 and back.stages[0].context is back.context


def test_the_shipped_version_1_demonstrations_are_one_stage_and_save_as_version_2(tmp_path):
    for path in (DATA / "demos" / task for task in TASKS):  # the five, recorded before stages
        assert json.loads((path / "demo.json").read_text())["format_version"] == 1, path
        demo = dm.load(path)
        assert demo.meta.format_version == 1
        assert len(demo.stages) == 1 and demo.stages[0].start == 0
        assert demo.stages[0].context is demo.context and list(demo.stage_range(0)) == list(range(len(demo)))
        again = dm.load(dm.save(demo, tmp_path / path.name))
        assert again == demo and again.meta.format_version == 2


def test_interrupted_multi_stage_save_leaves_the_previous_demonstration(tmp_path, monkeypatch):
    old = make_demo(K=6, starts=(0, 3, 5), seed=0)
    folder = dm.save(old, tmp_path / "staged")
    for name, n, partial in (("_write_npz", 2, False),  # stage 1's npz
                             ("_fsync_write", 3, True),  # half of stage 1's npz bytes
                             ("_write_png", 3, False)):  # stage 2's png
        monkeypatch.setattr(dm, name, _fail_on_call(n, getattr(dm, name), partial))
        with pytest.raises(KeyboardInterrupt):
            dm.save(make_demo(K=6, starts=(0, 2, 4), seed=1), folder)
        monkeypatch.undo()
        assert dm.load(folder) == old, name
        assert [p.name for p in tmp_path.iterdir()] == ["staged"], "temporary folders left behind"


def _stage_entry(i, edit):
    def apply(data):
        edit(data["stages"][i])
    return apply


STAGE_CORRUPTIONS = {
    "missing stage npz": (lambda f: (f / "context-1.npz").unlink(), "context-1.npz", "(file)"),
    "missing stage png": (lambda f: (f / "context-2.png").unlink(), "context-2.png", "(file)"),
    "truncated stage npz": (lambda f: (f / "context-2.npz").write_bytes(b"PK\x03\x04"), "context-2.npz",
                            "(file)"),
    "stage depth wrong shape": (lambda f: _rewrite_npz(f, "context-1.npz", depth=np.ones((8, 8), np.float32)),
                                "context-1.npz", "depth"),
    "starts not increasing": (lambda f: _edit_json(f, _stage_entry(2, lambda e: e.update(start=3))),
                              "demo.json", "stages[2].start"),
    "start beyond the keyframes": (lambda f: _edit_json(f, _stage_entry(2, lambda e: e.update(start=6))),
                                   "demo.json", "stages[2].start"),
    "stage 0 not at 0": (lambda f: _edit_json(f, _stage_entry(0, lambda e: e.update(start=1))),
                         "demo.json", "stages[0].start"),
    "start not an integer": (lambda f: _edit_json(f, _stage_entry(1, lambda e: e.update(start="3"))),
                             "demo.json", "stages[1].start"),
    "missing start": (lambda f: _edit_json(f, _stage_entry(1, lambda e: e.pop("start"))),
                      "demo.json", "stages[1].start"),
    "missing stages": (lambda f: _edit_json(f, lambda d: d.pop("stages")), "demo.json", "stages"),
    "empty stages": (lambda f: _edit_json(f, lambda d: d.update(stages=[])), "demo.json", "stages"),
    "missing stage context": (lambda f: _edit_json(f, _stage_entry(1, lambda e: e.pop("context"))),
                              "demo.json", "stages[1].context"),
    "stage 0 with a context": (lambda f: _edit_json(f, lambda d: d["stages"][0].update(context=d["context"])),
                               "demo.json", "stages[0].context"),
    "stage view missing": (lambda f: _edit_json(f, _stage_entry(1, lambda e: e["context"].pop("view"))),
                           "demo.json", "stages[1].context.view"),
    "stage X_WC not rigid": (lambda f: _edit_json(f, _stage_entry(2, lambda e: e["context"]["X_WC"][0]
                                                                  .__setitem__(0, 2.0))),
                             "demo.json", "stages[2].context.X_WC"),
    "stage file name wrong": (lambda f: _edit_json(f, _stage_entry(1, lambda e: e["context"].update(
        arrays="../elsewhere.npz"))), "demo.json", "stages[1].context.arrays"),
    "stage image size differs": (lambda f: _edit_json(f, _stage_entry(1, lambda e: e["context"].update(
        image_size=[32, 32]))), "demo.json", "stages[1].context.image_size"),
    "stage renderer differs": (lambda f: _edit_json(f, _stage_entry(1, lambda e: e["context"].update(
        renderer="tiny"))), "demo.json", "stages[1].context.renderer"),
    "version 0": (lambda f: _edit_json(f, lambda d: d.update(format_version=0)), "demo.json", "format_version"),
}


@pytest.mark.parametrize("corruption", list(STAGE_CORRUPTIONS))
def test_every_stage_corruption_is_named(tmp_path, corruption):
    folder = dm.save(make_demo(K=6, gripper=[0, 0, 1, 1, 0, 0], starts=(0, 3, 5)), tmp_path / "staged")
    corrupt, filename, field = STAGE_CORRUPTIONS[corruption]
    corrupt(folder)
    _assert_named(folder, filename, field)


def test_saving_stages_from_different_cameras_is_refused(tmp_path):
    demo = make_demo(K=4)
    mixed = replace(demo, later_stages=(dm.Stage(2, make_context(size=8)),))
    with pytest.raises(ValueError, match="same camera"):
        dm.save(mixed, tmp_path / "mixed")
    assert list(tmp_path.iterdir()) == []
