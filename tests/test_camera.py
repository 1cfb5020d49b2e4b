import numpy as np
import pybullet as p
import pytest

from litebot import camera
from litebot.camera import CameraConfigError, CameraModel


def test_projection_matches_pybullet():
    for w, h in [(1024, 1024), (640, 480), (300, 500)]:
        ours = camera.projection_matrix(w, h, 60.0, 0.01, 10.0)
        theirs = camera.gl_to_matrix(p.computeProjectionMatrixFOV(60.0, w / h, 0.01, 10.0))
        np.testing.assert_allclose(ours, theirs, rtol=1e-6, atol=1e-7)


def test_gl_order_is_column_major():
    M = np.arange(16.0).reshape(4, 4)
    flat = camera.matrix_to_gl(M)
    assert flat[:4] == [0.0, 4.0, 8.0, 12.0]
    np.testing.assert_array_equal(camera.gl_to_matrix(flat), M)


def test_view_matrix_matches_pybullet_look_at():
    eye, target, up = np.array([0.3, -0.2, 0.9]), np.array([0.6, 0.1, 0.4]), np.array([0.0, 0.0, 1.0])
    V = camera.gl_to_matrix(p.computeViewMatrix(eye.tolist(), target.tolist(), up.tolist()))
    X_WC = camera.pose_from_view_matrix(V)
    np.testing.assert_allclose(X_WC[:3, 3], eye, atol=1e-6)
    forward = (target - eye) / np.linalg.norm(target - eye)
    np.testing.assert_allclose(X_WC[:3, 2], forward, atol=1e-6)  # OpenCV z looks at the target
    assert X_WC[:3, 1] @ up < 0  # OpenCV y points down the image
    np.testing.assert_allclose(camera.view_matrix_from_pose(X_WC), V, atol=1e-6)


def test_depth_buffer_formula():
    near, far = 0.01, 10.0
    z = np.array([0.01, 0.2, 1.0, 5.0, 10.0])
    # the buffer value OpenGL writes for metric depth z
    d = (1.0 / near - 1.0 / z) / (1.0 / near - 1.0 / far)
    np.testing.assert_allclose(camera.depth_buffer_to_metres(d, near, far), z, rtol=1e-5)


def _random_pose(rng):
    from litebot.rotations import pose_to_matrix, random_quat
    return pose_to_matrix(rng.uniform(-1, 1, 3), random_quat(rng))


def test_project_then_lift_round_trip(rng):
    cam = CameraModel(640, 480)
    X_WC = _random_pose(rng)
    p_C = np.column_stack([rng.uniform(-0.5, 0.5, 5000), rng.uniform(-0.4, 0.4, 5000),
                           rng.uniform(0.05, 3.0, 5000)])
    p_W = camera.transform_points(X_WC, p_C)
    uv, z = camera.project_points(p_W, cam.K, X_WC)
    back = camera.pixels_to_world(uv, z, cam.K, X_WC)
    assert np.max(np.linalg.norm(back - p_W, axis=1)) < 1e-6


def test_pixel_centre_convention():
    cam = CameraModel(4, 4, fov_deg=90.0)
    # the optical axis passes through the principal point (2, 2): the corner shared by 4 pixels
    uv, _ = camera.project_points(np.array([[0.0, 0.0, 1.0]]), cam.K, np.eye(4))
    np.testing.assert_allclose(uv, [[2.0, 2.0]])
    centres = camera.pixel_centres(4, 4)
    np.testing.assert_allclose(centres[0, 0], [0.5, 0.5])
    np.testing.assert_allclose(centres[3, 1], [1.5, 3.5])  # row 3, column 1


def test_background_is_invalid_not_a_far_point():
    depth = np.full((8, 8), 10.0, dtype=np.float32)  # far plane everywhere
    depth[2, 3] = 0.5
    z, valid = camera.sample_depth(depth, np.array([[3.5, 2.5], [0.5, 0.5], [-1.0, 2.0], [3.2, 2.9]]), far=10.0)
    assert valid.tolist() == [True, False, False, True]
    assert np.isnan(z[1]) and np.isnan(z[2])
    pts, rc = camera.depth_to_points(depth, CameraModel(8, 8).K, far=10.0)
    assert len(pts) == 1 and rc.tolist() == [[2, 3]]
    assert not camera.valid_depth(np.array([np.nan, -1.0, 0.0]), 10.0).any()


@pytest.mark.parametrize("kwargs", [dict(width=0, height=64), dict(width=64, height=-1),
                                    dict(fov_deg=0.0), dict(fov_deg=180.0), dict(near=1.0, far=0.5)])
def test_bad_camera_config_is_refused(kwargs):
    with pytest.raises(CameraConfigError):
        CameraModel(**kwargs)


def test_lift_shape_mismatch():
    with pytest.raises(ValueError, match="depth"):
        camera.lift_pixels(np.zeros((3, 2)), np.zeros(2), np.eye(3))


def test_look_down_pose_centres_the_camera_and_matches_pybullets_rotation():
    """The hand turned half a turn about x then yawed, checked against PyBullet's own matrix of
    the Euler angles (pi, 0, yaw); the mounted camera's axis through the target."""
    pybullet = pytest.importorskip("pybullet")
    from litebot.camera import look_down_pose
    from litebot.rotations import euler_xyz_to_quat

    rng = np.random.default_rng(3)
    X_EC = np.eye(4)
    X_EC[:3, 3] = [0.06, -0.02, 0.03]
    for _ in range(50):
        xy, height, yaw = rng.uniform(-0.8, 0.8, 2), rng.uniform(0.3, 0.9), rng.uniform(-4.0, 4.0)
        X_WE = look_down_pose(xy, height, yaw, X_EC)
        R = np.array(pybullet.getMatrixFromQuaternion(list(euler_xyz_to_quat([np.pi, 0.0, yaw])))).reshape(3, 3)
        np.testing.assert_allclose(X_WE[:3, :3], R, atol=1e-12)
        X_WC = X_WE @ X_EC
        np.testing.assert_allclose(X_WC[:2, 3], xy, atol=1e-12)
        assert X_WE[2, 3] == height


def test_window_projection_maps_the_window_onto_the_whole_frustum(rng):
    P = camera.projection_matrix(200, 100, 60.0, 0.01, 10.0)
    window = (10, 60, 50, 170)
    Pw = camera.window_projection(P, 200, 100, window)
    # a pixel of the full image lands on the same pixel of the window, shifted by its corner
    K = camera.intrinsics(200, 100, 60.0)
    uv = rng.uniform([50, 10], [170, 60], (50, 2))
    z = rng.uniform(0.2, 2.0, 50)
    p_C = np.c_[(uv[:, 0] - K[0, 2]) / K[0, 0] * z, (uv[:, 1] - K[1, 2]) / K[1, 1] * z, z]
    p_eye = np.c_[p_C[:, 0], -p_C[:, 1], -p_C[:, 2], np.ones(50)]  # OpenGL eye: y up, z back
    for proj, (w, h), corner in ((P, (200, 100), (0, 0)), (Pw, (120, 50), (50, 10))):
        clip = p_eye @ proj.T
        ndc = clip[:, :3] / clip[:, 3:]
        cols = (ndc[:, 0] + 1) / 2 * w + corner[0]
        rows = (1 - ndc[:, 1]) / 2 * h + corner[1]
        np.testing.assert_allclose(np.c_[cols, rows], uv, atol=1e-9)
        np.testing.assert_allclose(ndc[:, 2], (p_eye @ P.T)[:, 2] / (p_eye @ P.T)[:, 3])
    with pytest.raises(CameraConfigError, match="row0"):
        camera.window_projection(P, 200, 100, (60, 10, 0, 10))


def test_points_window_grows_clips_and_gives_up_on_most_of_the_image():
    uv = np.array([[30.5, 40.5], [60.5, 45.5]])
    assert camera.points_window(uv, (100, 200), 10) == (30, 56, 20, 71)
    assert camera.points_window(uv - 40, (100, 200), 10) == (0, 16, 0, 31)  # clipped
    assert camera.points_window(uv + 1000, (100, 200), 10) is None  # nothing in the image
    assert camera.points_window(uv, (100, 200), 60) is None  # most of the image
