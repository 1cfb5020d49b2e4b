"""The simulated world: IK accuracy, motion, gripper, camera, renderers, tasks."""

import numpy as np
import pybullet as p
import pytest

from litebot.camera import project_points
from litebot.robot import Observation, Robot
from litebot.rotations import euler_xyz_to_quat, matrix_to_pose, pose_to_matrix
from litebot.scenes import parse_trial
from litebot.sim import UnreachableError, World, start_pose, tasks
from litebot.sim.panda import EE_LINK, _link_error, _link_pose, pose_error
from litebot.sim.world import X_HC, HAND_LINK_FACES_MARGIN

# The thesis's five demonstration scenes (issue 3).
DEMO_SCENES = {"lego": ([0.6, 0.0], 0.0), "mug": ([0.5, -0.05], 0.0), "ball": ([0.6, 0.0], np.pi / 3),
               "jenga": ([0.41, -0.1], np.pi / 2), "domino": ([0.5, 0.0], 0.0)}


def scene(task, xy, yaw, **kw):
    z = 0.455 if task == "domino" else 0.45
    trial = parse_trial({"id": task, "task": task,
                         "objects": [{"name": task, "position": [xy[0], xy[1], z], "euler": [0, 0, yaw]}]})
    return World.from_trial(trial, **kw)


@pytest.fixture(scope="module")
def world():
    # TinyRenderer: one EGL world at a time per process, and the tests below open their own
    with World(image_size=128, renderer="tiny") as w:
        yield w


def reachable_targets(n, seed=0):
    """Poses over the table in the arm's reach, pointing down: tilt up to 0.3 rad, yaw +-90 deg,
    high enough that a tilted hand clears the table."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        x = rng.uniform(0.3, 0.6)
        position = [x, rng.uniform(-0.2, 0.2), rng.uniform(0.5, 0.82 - 0.5 * x)]
        euler = [np.pi + rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3), rng.uniform(-np.pi / 2, np.pi / 2)]
        out.append(pose_to_matrix(position, euler_xyz_to_quat(euler)))
    return out


def test_world_implements_the_robot_protocol(world):
    assert isinstance(world, Robot)


def test_ik_reaches_50_targets_under_motor_control(world):
    worst = (0.0, 0.0)
    for X in reachable_targets(50):
        world.move_to(X)
        err_p, err_a = pose_error(world.ee_pose(), X)
        worst = (max(worst[0], err_p), max(worst[1], err_a))
    assert worst[0] < 1e-3 and np.rad2deg(worst[1]) < 0.5, worst


def test_ik_link_error_equals_pose_error(world):
    """The IK's fast error read (PyBullet's quaternion, no matrices) is pose_error's figure."""
    kin = world.robot.kin
    rng = np.random.default_rng(3)
    for X in reachable_targets(20, seed=2):
        kin.forward(kin.rest[:7] + rng.normal(0, 0.05, 7))  # somewhere near, not on, the target
        pos, quat = matrix_to_pose(X)
        fast = _link_error(kin.body, EE_LINK, kin.client, pos, quat)
        slow = pose_error(_link_pose(kin.body, EE_LINK, kin.client), X)
        np.testing.assert_allclose(fast, slow, rtol=1e-9, atol=1e-12)
    # near convergence, where the IK's thresholds (1e-5 m, 1e-4 rad) decide
    q = kin.rest[:7] + 1e-6
    X = kin.forward(q)
    kin.forward(kin.rest)
    fast = _link_error(kin.body, EE_LINK, kin.client, *matrix_to_pose(X))
    slow = pose_error(_link_pose(kin.body, EE_LINK, kin.client), X)
    assert 0 < fast[1] < 1e-4
    np.testing.assert_allclose(fast, slow, rtol=1e-6, atol=1e-15)
    kin.forward(kin.rest)
    X = _link_pose(kin.body, EE_LINK, kin.client)
    assert _link_error(kin.body, EE_LINK, kin.client, *matrix_to_pose(X)) == pytest.approx((0, 0), abs=1e-7)


@pytest.mark.parametrize("renderer", ["auto", "tiny"])
def test_segmentation_can_be_left_out_of_captures(renderer):
    with scene("mug", [0.5, 0.0], 0.0, image_size=96, renderer=renderer) as w, \
            World(image_size=8, renderer="tiny", segmentation=False) as lean:
        w.move_to(start_pose([0.5, 0.0], 0.62), teleport=True)
        a = w.capture()
        w.segmentation = False  # one world switched, as EGL serves one world a process
        b = w.capture()
        assert lean.capture().segmentation is None
    assert b.segmentation is None and a.segmentation is not None
    assert np.array_equal(a.rgb, b.rgb) and np.array_equal(a.depth, b.depth)


def test_teleport_is_exact(world):
    for X in reachable_targets(5, seed=1):
        world.move_to(X, teleport=True)
        err_p, err_a = pose_error(world.ee_pose(), X)
        assert err_p < 1e-4 and err_a < 1e-3


def test_unreachable_target_raises_with_residual(world):
    before = world.robot.joints()
    X = pose_to_matrix([1.5, 0.0, 0.5], euler_xyz_to_quat([np.pi, 0, 0]))
    with pytest.raises(UnreachableError, match="mm") as e:
        world.move_to(X)
    assert e.value.position_error > 0.1
    np.testing.assert_allclose(world.robot.joints(), before, atol=1e-6)  # nothing moved


def test_reach_query_answers_without_moving_the_arm(world):
    from litebot.robot import MoveRefused, Reach, check_reach

    assert issubclass(UnreachableError, MoveRefused)
    world.move_to(start_pose([0.5, 0.0], height=0.6), teleport=True)
    before_q, before_X = world.robot.joints(), world.ee_pose()
    over_table = start_pose([0.5, 0.1], height=0.55)
    far = pose_to_matrix([0.9, 0.0, 0.45], euler_xyz_to_quat([np.pi, 0, 0]))  # down, table height
    yes, no = world.check_reach(over_table), check_reach(world, far)
    assert isinstance(yes, Reach) and yes and yes.known and yes.position_error_m < 1e-3
    assert yes.joints.shape == (9,)
    assert not no and no.position_error_m > 1e-3 and "mm" in no.describe()
    # from the first answer's joints, as a path's next pose is checked
    assert world.check_reach(start_pose([0.5, 0.12], height=0.55), q_start=yes.joints)
    np.testing.assert_allclose(world.robot.joints(), before_q, atol=1e-9)  # nothing moved
    np.testing.assert_allclose(world.ee_pose(), before_X, atol=1e-9)
    # a robot without the query: unknown, assumed reachable
    unknown = check_reach(object(), far)
    assert unknown and not unknown.known


def test_capture_contents(world):
    world.move_to(start_pose([0.55, 0.0], 0.65), teleport=True)
    obs = world.capture()
    assert isinstance(obs, Observation)
    assert obs.rgb.shape == (128, 128, 3) and obs.rgb.dtype == np.uint8
    assert obs.depth.shape == (128, 128) and obs.depth.dtype == np.float32
    assert obs.segmentation.shape == (128, 128)
    assert obs.renderer == world.renderer
    np.testing.assert_allclose(obs.X_WC, world.robot.hand_pose() @ X_HC)
    # the camera hangs 7.5 cm above the end effector: the table top (z=0.426) is ~0.3 m away
    assert abs(obs.depth[64, 64] - (obs.X_WC[2, 3] - 0.426)) < 0.01


def test_camera_origin_clear_of_hand_faces(world):
    """TinyRenderer took 3.5-12 s a frame with the camera in the hand's z=0 plane."""
    X = np.eye(4)
    X[:3, :3] = np.diag([1.0, -1.0, -1.0])
    X[:3, 3] = [0.45, 0.0, 0.6]
    world.move_to(X, teleport=True)
    X_WH = world.robot.hand_pose()
    lo, hi = p.getAABB(world.robot.body, 8, physicsClientId=world.client)
    corners = np.array([[a, b, c] for a in (lo[0], hi[0]) for b in (lo[1], hi[1]) for c in (lo[2], hi[2])])
    X_HW = np.linalg.inv(X_WH)
    box = corners @ X_HW[:3, :3].T + X_HW[:3, 3]
    p_HC = X_HC[:3, 3]
    clearance = np.concatenate([np.abs(p_HC - box.min(0)), np.abs(p_HC - box.max(0)), [abs(p_HC[2])]])
    assert np.min(clearance) >= HAND_LINK_FACES_MARGIN


def test_projected_object_lands_on_its_pixels():
    with scene("ball", [0.55, 0.0], 0.0, image_size=256) as w:
        w.move_to(start_pose([0.55, 0.0], 0.65), teleport=True)
        obs = w.capture()
        top = w.object_pose("ball")[:3, 3] + [0, 0, 0.03]  # top of the 3 cm ball
        uv, z = project_points(top[None], obs.K, obs.X_WC)
        col, row = np.floor(uv[0]).astype(int)
        assert obs.segmentation[row, col] == w.objects["ball"].body
        assert abs(obs.depth[row, col] - z[0]) < 2e-3


def test_worlds_do_not_share_state():
    with World(image_size=32, renderer="tiny") as a, World(image_size=32, renderer="tiny") as b:
        assert a.client != b.client
        a.move_to(start_pose([0.5, 0.1], 0.6), teleport=True)
        b.move_to(start_pose([0.4, -0.1], 0.7), teleport=True)
        assert np.linalg.norm(a.ee_pose()[:3, 3] - b.ee_pose()[:3, 3]) > 0.1


def test_one_egl_world_at_a_time():
    """PyBullet's EGL plugin serves one world per process: a second world's captures showed the
    first one's scene, and closing either crashed the other. So the second gets TinyRenderer
    (auto, with a warning) or an error (egl); once the first closes, EGL is free again."""
    from litebot.sim import RendererError, RendererFallbackWarning

    with scene("jenga", [0.5, 0.0], 0.3, image_size=64) as first:
        if first.renderer != "egl":
            pytest.skip("EGL renderer not available here")
        with pytest.raises(RendererError, match="WorldProcess"):
            World(image_size=32, renderer="egl")
        with pytest.warns(RendererFallbackWarning, match="TinyRenderer"):
            second = World(image_size=32)
        with second:
            assert second.renderer == "tiny"
        with pytest.warns(RendererFallbackWarning) as caught:  # still held after the tiny one closed
            World(image_size=16).close()
        assert caught[0].filename == __file__  # the warning names the caller's line, not ours
        first.move_to(start_pose([0.5, 0.0], 0.65), teleport=True)
        assert first.objects["jenga"].body in first.capture().segmentation  # its own scene still
    with scene("mug", [0.5, 0.0], 0.0, image_size=64) as again:
        assert again.renderer == "egl"
        again.move_to(start_pose([0.5, 0.0], 0.65), teleport=True)
        assert again.objects["mug"].body in again.capture().segmentation


def test_a_world_that_fails_to_build_frees_its_egl_slot(monkeypatch):
    import litebot.sim.world as world_module

    def broken(client, **kwargs):
        raise RuntimeError("no arm today")

    monkeypatch.setattr(world_module, "Panda", broken)
    with pytest.raises(RuntimeError, match="no arm today") as err:
        World(image_size=16)
    monkeypatch.undo()
    assert err.value.__traceback__ is not None  # the half-built world is still referenced there
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error", world_module.RendererFallbackWarning)
        with World(image_size=16) as again:  # yet the slot is free: no fallback warning
            assert again.renderer in ("egl", "tiny")


def test_renderers_agree_on_depth_and_segmentation():
    with scene("jenga", [0.5, 0.0], 0.3, image_size=128, renderer="tiny") as tiny, \
            scene("jenga", [0.5, 0.0], 0.3, image_size=128, renderer="auto") as auto:
        if auto.renderer != "egl":
            pytest.skip("EGL renderer not available here")
        for w in (tiny, auto):
            w.move_to(start_pose([0.5, 0.0], 0.65), teleport=True)
        a, b = tiny.capture(), auto.capture()
        assert (a.renderer, b.renderer) == ("tiny", "egl")
        assert np.median(np.abs(a.depth - b.depth)) < 1e-3
        assert np.mean(a.segmentation == b.segmentation) > 0.99


def test_gripper_holds_while_moving():
    with scene("jenga", [0.45, 0.0], 0.0, image_size=32) as w:
        X = tasks.grasp_pose(w, "jenga")
        above = X.copy()
        above[2, 3] += 0.1
        w.move_to(above)
        w.move_to(X)
        w.close_gripper()
        assert 0.04 < w.robot.gripper_width() < 0.06  # closed on the 5 cm block, not through it
        for dx, dy in [(0.0, 0.0), (-0.08, 0.1), (0.05, -0.1)]:
            Y = X.copy()
            Y[:3, 3] += [dx, dy, 0.15]
            w.move_to(Y)
            held = w.object_pose("jenga")[:3, 3]
            assert np.linalg.norm(held - w.ee_pose()[:3, 3]) < 0.02


@pytest.mark.parametrize("task", sorted(DEMO_SCENES))
def test_scripted_ground_truth_solves_each_task(task):
    xy, yaw = DEMO_SCENES[task]
    with scene(task, xy, yaw, image_size=32) as w:
        assert all(v["on_table"] for v in w.settle_report.values())
        tasks.scripted_solution(w, task)
        outcome = tasks.check(w, task)
        assert outcome, outcome.message


def test_checks_fail_when_nothing_is_done():
    with scene("lego", [0.55, 0.0], 0.0, image_size=32) as w:
        assert not tasks.check(w, "lego")
    with scene("domino", [0.5, 0.0], 0.0, image_size=32) as w:
        assert not tasks.check(w, "domino")


def test_bad_world_arguments():
    from litebot.camera import CameraConfigError
    from litebot.sim import RendererError
    with pytest.raises(CameraConfigError):
        World(image_size=0)
    with pytest.raises(RendererError):
        World(renderer="vulkan")


def test_light_direction_changes_the_picture_not_the_depth():
    views = []
    for light in (None, [-1.0, 0.5, 0.3]):
        with World(image_size=64, renderer="tiny", light_direction=light) as w:
            w.move_to(start_pose([0.5, 0.0], 0.65), teleport=True)
            views.append(w.capture())
    assert np.abs(views[0].rgb.astype(float) - views[1].rgb).mean() > 5.0
    np.testing.assert_allclose(views[0].depth, views[1].depth, atol=1e-5)


def test_from_trial_warms_the_renderer_up(monkeypatch):
    """llvmpipe compiles its shaders on a world's first frames (~0.45 s, ~0.2 s, then ~0.05 s):
    from_trial pays that while building, not the first captures of a run."""
    frames = []
    monkeypatch.setattr(World, "render", lambda self, X_WC, camera, X_WE=None: frames.append(camera.width))
    with scene("mug", [0.5, 0.0], 0.0, image_size=256) as w:
        expected = [64, 64] if w.renderer == "egl" else []
        assert frames == expected


@pytest.mark.parametrize("renderer", ["egl", "tiny"])
def test_grey_table_is_flat_grey_and_wood_is_not(renderer):
    """``table="grey"`` draws the thesis's untextured grey table in both renderers (changing the
    texture of the loaded table instead left EGL drawing no table top at all)."""
    from litebot.scenes import DEFAULT_TRIAL

    def table_pixels(table):
        with World.from_trial(DEFAULT_TRIAL, image_size=128, renderer=renderer, table=table) as w:
            w.move_to(start_pose([0.5, 0.0], height=0.62))
            obs = w.capture()
            return obs.rgb[obs.segmentation == w.table].astype(float)

    grey, wood = table_pixels("grey"), table_pixels("wood")
    assert len(grey) > 0.5 * 128 * 128  # the table fills most of the view
    spread = np.abs(grey - grey.mean(axis=1, keepdims=True)).max(axis=1)  # colourless: r = g = b
    assert np.median(spread) <= 2 and np.percentile(grey.mean(axis=1), 90) < 200
    wood_spread = np.abs(wood - wood.mean(axis=1, keepdims=True)).max(axis=1)
    assert np.median(wood_spread) > 10  # the wood texture is brown


@pytest.mark.parametrize("renderer", ["tiny", "egl"])
def test_a_windowed_capture_is_the_crop_of_the_whole_one(renderer):
    """An off-axis frustum renders the window's pixels as the whole image has them (to a level
    of rgb: rasterisation), and leaves the rest without a measurement."""
    from litebot.robot import capture

    trial = parse_trial({"id": "w", "task": "mug",
                         "objects": [{"name": "mug", "position": [0.5, 0.0, 0.45]}]})
    with World.from_trial(trial, image_size=128, renderer=renderer) as w:
        w.move_to(start_pose([0.5, 0.0], 0.65), teleport=True)
        whole = w.capture()
        r0, r1, c0, c1 = window = (20, 90, 35, 128)
        part = capture(w, window)
    assert part.window == window and whole.window == (0, 128, 0, 128)
    assert part.rgb.shape == whole.rgb.shape and part.depth.shape == whole.depth.shape
    crop = np.s_[r0:r1, c0:c1]
    assert np.abs(part.rgb[crop].astype(int) - whole.rgb[crop]).max() <= 2
    depth_diff = np.abs(part.depth[crop] - whole.depth[crop])
    assert np.mean(depth_diff < 1e-4) > 0.999 and depth_diff.max() < 0.005  # (silhouettes)
    assert np.mean(part.segmentation[crop] == whole.segmentation[crop]) > 0.995
    outside = np.ones(whole.depth.shape, bool)
    outside[crop] = False
    assert not part.depth[outside].any() and not part.rgb[outside].any()
    assert np.all(part.segmentation[outside] == -1)
    np.testing.assert_array_equal(part.K, whole.K)


def test_the_camera_can_be_mounted_further_up_the_wrist():
    """camera_up_m moves the wrist camera away from the fingertips along the hand's axis, and
    start_pose still centres the table point in its view."""
    from litebot.sim.world import camera_mount

    with World(image_size=64, renderer="tiny", camera_up_m=0.05) as up:
        X = start_pose([0.5, 0.05], 0.6, camera_up_m=0.05)
        up.move_to(X, teleport=True)
        X_WC = up.camera_pose()
        X_EC = np.linalg.inv(up.ee_pose()) @ X_WC
    # the default mount stands 6 cm beside and 7.5 cm behind the grasp point: now 12.5 cm
    np.testing.assert_allclose(X_EC[:3, 3], [0.06, 0.0, 0.03 - 0.105 - 0.05], atol=1e-6)
    # the optical axis (camera z) meets the table top at the target point
    t = (0.426 - X_WC[2, 3]) / X_WC[2, 2]
    np.testing.assert_allclose(X_WC[:2, 3] + t * X_WC[:2, 2], [0.5, 0.05], atol=2e-3)
    with pytest.raises(ValueError, match="face plane"):
        camera_mount(0.03)
