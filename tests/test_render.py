"""The wrist view's render: the arm links it never sees, EGL's shadow pass (issue 13, item 1)."""

from pathlib import Path

import numpy as np
import pybullet as p
import pybullet_data
import pytest

from litebot.camera import matrix_to_gl, view_matrix_from_pose
from litebot.demo import load
from litebot.scenes import DEFAULT_TRIAL, load_suite
from litebot.sim import World, start_pose
from litebot.sim.egl_shadow import ShadowPassError, set_shadow_pass, symbol_value
from litebot.sim.urdfs import HIDDEN_LINKS, hide_visuals, wrist_panda_urdf

DEMOS = ("lego", "mug", "ball", "jenga", "domino")


def _egl_available():
    with World(image_size=16) as w:
        return w.renderer == "egl"


EGL = _egl_available()
needs_egl = pytest.mark.skipif(not EGL, reason="the EGL plugin does not load here")


def _bodies(urdf):
    """Joint names, types and limits and each link's collision shapes of ``urdf``, loaded in a
    client of its own."""
    client = p.connect(p.DIRECT)
    try:
        p.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=client)
        body = p.loadURDF(urdf, useFixedBase=True, flags=p.URDF_USE_INERTIA_FROM_FILE,
                          physicsClientId=client)
        joints = [p.getJointInfo(body, j, physicsClientId=client)[:13]
                  for j in range(p.getNumJoints(body, physicsClientId=client))]
        collisions = [[s[2:5] + s[5:7] for s in p.getCollisionShapeData(body, link, physicsClientId=client)]
                      for link in range(-1, len(joints))]
        visuals = {s[1]: s[4] for s in p.getVisualShapeData(body, physicsClientId=client)}
        return joints, collisions, visuals
    finally:
        p.disconnect(client)


def test_wrist_urdf_keeps_joints_and_collisions_and_hides_only_the_arm():
    full_joints, full_collisions, full_visuals = _bodies("franka_panda/panda.urdf")
    joints, collisions, visuals = _bodies(wrist_panda_urdf())
    assert joints == full_joints
    assert collisions == full_collisions
    link_names = {-1: "panda_link0", **{j[0]: j[12].decode() for j in joints}}
    for link, mesh in visuals.items():
        if link_names[link] in HIDDEN_LINKS:
            assert mesh.endswith(b"empty.obj")
        else:
            assert mesh == full_visuals[link]


def test_hide_visuals_names_a_missing_link():
    with pytest.raises(ValueError, match="panda_link9"):
        hide_visuals('<robot name="r"><link name="a"/></robot>', ["panda_link9"], "/", "/e.obj")


def _link_pixels(world, X_WE):
    """Pixels of each Panda link in the wrist view from ``X_WE`` (link-index segmentation)."""
    world.move_to(X_WE, teleport=True)
    cam = world.camera
    renderer = p.ER_BULLET_HARDWARE_OPENGL if world.renderer == "egl" else p.ER_TINY_RENDERER
    w, h, _, _, seg = p.getCameraImage(
        cam.width, cam.height, matrix_to_gl(view_matrix_from_pose(world.camera_pose())),
        matrix_to_gl(cam.projection), renderer=renderer, shadow=0,
        flags=p.ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX, physicsClientId=world.client)[:5]
    seg = np.asarray(seg).reshape(h, w)
    robot = (seg >= 0) & ((seg & ((1 << 24) - 1)) == world.robot.body)
    links = (seg[robot] >> 24) - 1
    return {int(k): int((links == k).sum()) for k in np.unique(links)}


def _hidden_indices(world):
    names = {p.getJointInfo(world.robot.body, j, physicsClientId=world.client)[12].decode(): j
             for j in range(p.getNumJoints(world.robot.body, physicsClientId=world.client))}
    return {names[n] for n in HIDDEN_LINKS if n in names}  # panda_link0 is the base, not hidden


def test_wrist_camera_never_sees_the_hidden_links():
    """Straight-down views over the table where objects may stand (litebot.scenes.TABLE_X,
    TABLE_Y): the base and shoulder (links -1, 0, 1) show in a few corners, the hidden links in
    none (the measurement litebot.sim.urdfs cites, on a smaller sample)."""
    rng = np.random.default_rng(13)
    with World.from_trial(DEFAULT_TRIAL, image_size=256, renderer="tiny" if not EGL else "auto") as w:
        hidden = _hidden_indices(w)
        seen = {}
        tried = 0
        while tried < 60:
            X = start_pose(rng.uniform([0.3, -0.35], [0.8, 0.35]), height=rng.uniform(0.45, 0.8),
                           yaw=rng.uniform(-np.pi, np.pi))
            try:
                pixels = _link_pixels(w, X)
            except Exception:  # out of reach
                continue
            tried += 1
            for link, n in pixels.items():
                seen[link] = seen.get(link, 0) + n
    assert not hidden & set(seen), seen


def _demo_views(name, arm_visuals, shadow_pass=False):
    """Wrist captures from the demonstration's context pose and keyframes, in its scene."""
    demo = load(f"data/demos/{name}")
    trial = load_suite("data/suites/demos.json")[f"{name}-demo"]
    size = tuple(demo.context.size)
    with World.from_trial(trial, image_size=size, renderer=demo.meta.renderer if EGL else "tiny",
                          arm_visuals=arm_visuals, shadow_pass=shadow_pass) as w:
        assert w.arm_visuals == arm_visuals
        views = []
        for X_WE in [demo.context.X_WE] + list(demo.poses):
            w.move_to(X_WE, teleport=True)
            views.append(w.capture())
        return views


@pytest.mark.parametrize("name", DEMOS)
def test_wrist_view_is_the_same_without_the_arm_visuals(name):
    """Without shadows, every pixel of rgb, depth and segmentation from the demonstration's own
    poses: the links left out are never in view."""
    full, light = _demo_views(name, True), _demo_views(name, False)
    for a, b in zip(full, light):
        np.testing.assert_array_equal(a.rgb, b.rgb)
        np.testing.assert_array_equal(a.depth, b.depth)
        np.testing.assert_array_equal(a.segmentation, b.segmentation)


@needs_egl
def test_with_the_shadow_pass_only_the_arms_shadow_goes():
    """EGL's shadow pass on (``shadow_pass=True``): the arm's shadow lies across the table in view
    (measured: 37-41 thousand of the 262,144 pixels of each demonstration's context view);
    without links 3-7 those pixels are lighter, and nothing else changes."""
    full, light = _demo_views("mug", True, True)[0], _demo_views("mug", False, True)[0]
    np.testing.assert_array_equal(full.depth, light.depth)
    np.testing.assert_array_equal(full.segmentation, light.segmentation)
    changed = (full.rgb != light.rgb).any(axis=2)
    assert 0.05 < changed.mean() < 0.3
    assert np.all(full.rgb[changed].astype(int).sum(axis=1) < light.rgb[changed].astype(int).sum(axis=1))


def _three_frames(**kwargs):
    with World.from_trial(DEFAULT_TRIAL, image_size=128, renderer="egl", **kwargs) as w:
        w.move_to(start_pose((0.56, 0.05), height=0.65), teleport=True)
        # warm_up rendered two frames; a world's first two frames have no shadow map yet
        return w.shadow_pass, [w.capture().rgb for _ in range(3)]


@needs_egl
def test_shadow_pass_can_really_be_turned_off():
    on, shadowed = _three_frames(shadow_pass=True)
    off, plain = _three_frames()  # World's default
    assert on and not off
    # the arm's shadow darkens the table in view
    assert (shadowed[-1].astype(int).sum(axis=2) < plain[-1].astype(int).sum(axis=2) - 30).mean() > 0.05
    assert all(np.array_equal(plain[0], f) for f in plain)
    assert all(np.array_equal(shadowed[0], f) for f in shadowed)  # warm_up paid the plain frames
    on_again, after = _three_frames(shadow_pass=True)  # the plugin's flag is set afresh for every world
    assert on_again and np.array_equal(after[-1], shadowed[-1])


def test_shadow_pass_switch_refuses_a_file_without_the_flag():
    assert symbol_value(__file__) is None
    with pytest.raises(ShadowPassError, match="shadow pass stays on"):
        set_shadow_pass(__file__, False)


def test_wrist_urdf_copies_of_two_installs_do_not_share_a_cache_entry(tmp_path, monkeypatch):
    """The copy names its meshes by absolute path, so a second pybullet_data with the same file
    (another virtualenv, a CI clone) gets its own entry, pointing at its own meshes."""
    import shutil

    import pybullet_data

    from litebot.sim import urdfs

    monkeypatch.setenv("LITEBOT_CACHE", str(tmp_path / "cache"))
    first = urdfs.wrist_panda_urdf()
    other = tmp_path / "data"
    shutil.copytree(Path(pybullet_data.getDataPath()) / "franka_panda", other / "franka_panda")
    monkeypatch.setattr(pybullet_data, "getDataPath", lambda: str(other))
    second = urdfs.wrist_panda_urdf()
    assert second != first
    assert str(other / "franka_panda") in Path(second).read_text()
    assert str(other) not in Path(first).read_text()


@needs_egl
@pytest.mark.parametrize("name", DEMOS)
def test_a_default_world_sees_what_the_demonstration_saw(name):
    """From the demonstration's context pose, in its own scene, a default world's wrist view
    is the demonstration's context (recorded before the plugin had a shadow map): no shadows
    between them. With the shadow pass on, the arm's and the object's shadows differ."""
    demo = load(f"data/demos/{name}")
    plain, shadowed = _demo_views(name, False)[0], _demo_views(name, False, True)[0]
    # (the scene, built again, settles within a fraction of a millimetre of the recorded one:
    # the colours are compared where the depth agrees)
    same = np.abs(plain.depth - demo.context.depth) < 1e-3
    assert same.mean() > 0.95
    differ = lambda obs: (np.abs(obs.rgb.astype(int) - demo.context.rgb).max(axis=2) > 8)[same].mean()
    # (measured: 0-0.5 % of those pixels without the pass, the mug's edges; 11-18 % with it)
    assert differ(plain) < 0.01, differ(plain)
    assert differ(shadowed) > 0.05, differ(shadowed)
