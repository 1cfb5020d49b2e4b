"""Tests of lifting matched pixels to 3-D (thesis 3.8)."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from litebot.camera import intrinsics, project_points
from litebot.kabsch import modified_kabsch_umeyama
from litebot.lifting import DepthError, lift_matches

H = W = 128
K = intrinsics(W, H, 60.0)


def down_camera(x, y, height, yaw_deg):
    """A camera ``height`` metres above the table (z = 0), looking straight down."""
    X = np.eye(4)
    X[:3, :3] = Rotation.from_euler("z", yaw_deg, degrees=True).as_matrix() @ np.diag([1.0, -1.0, -1.0])
    X[:3, 3] = [x, y, height]
    return X


@pytest.fixture
def scene(rng):
    X_live, X_demo = down_camera(0.02, -0.01, 0.5, 20.0), down_camera(-0.03, 0.02, 0.6, -15.0)
    p_W = np.c_[rng.uniform(-0.1, 0.1, (50, 2)), np.zeros(50)]
    uv_live, _ = project_points(p_W, K, X_live)
    uv_demo, _ = project_points(p_W, K, X_demo)
    # a flat table seen from straight above has the camera's height as depth everywhere
    return p_W, uv_live, uv_demo, np.full((H, W), 0.5), np.full((H, W), 0.6), X_live, X_demo


def test_round_trip_to_world(scene):
    p_W, uv_live, uv_demo, d_live, d_demo, X_live, X_demo = scene
    res = lift_matches(uv_live, uv_demo, d_live, d_demo, K, K, X_live, X_demo)
    assert res and len(res) == 50 and res.n_dropped == 0 and res.valid.all()
    # depth is read from the pixel containing uv: exact here because the table is flat
    assert np.abs(res.p_live_W - p_W).max() < 1e-9
    assert np.abs(res.p_demo_W - p_W).max() < 1e-9
    assert np.allclose(res.p_live_C[:, 2], 0.5) and np.allclose(res.p_demo_C[:, 2], 0.6)


def test_camera_frames_only(scene):
    _, uv_live, uv_demo, d_live, d_demo, _, _ = scene
    res = lift_matches(uv_live, uv_demo, d_live, d_demo, K, K)
    assert res.p_live_W is None and res.p_demo_W is None and res.p_live_C.shape == (50, 3)


def test_invalid_depth_drops_pairs(scene):
    p_W, uv_live, uv_demo, d_live, d_demo, X_live, X_demo = scene
    d_live, d_demo = d_live.copy(), d_demo.copy()
    r, c = np.floor(uv_live[:3, ::-1]).astype(int).T
    d_live[r[0], c[0]] = 10.0          # background (far plane)
    d_live[r[1], c[1]] = np.nan        # a hole
    r, c = np.floor(uv_demo[2, ::-1]).astype(int)
    d_demo[r, c] = 0.0                  # not a surface
    uv_live = uv_live.copy()
    uv_live[3] = [-4.0, 10.0]           # outside the image
    res = lift_matches(uv_live, uv_demo, d_live, d_demo, K, K, X_live, X_demo, far=10.0)
    assert res.n_dropped == 4 and len(res) == 46
    assert not res.valid[:4].any() and res.valid[4:].all()
    assert np.abs(res.p_live_W - p_W[4:]).max() < 1e-9
    assert np.isfinite(res.p_live_C).all()


def test_lift_then_kabsch_recovers_object_motion(rng):
    X_cam = down_camera(0.0, 0.0, 0.5, 0.0)
    q_W = np.c_[rng.uniform(-0.05, 0.05, (40, 2)), np.zeros(40)]          # demo object, on the table
    R = Rotation.from_euler("z", 30, degrees=True).as_matrix()
    t = np.array([0.03, -0.02, 0.0])
    p_W = (q_W - q_W.mean(0)) @ R.T + q_W.mean(0) + t                    # the live object
    uv_live, _ = project_points(p_W, K, X_cam)
    uv_demo, _ = project_points(q_W, K, X_cam)
    depth = np.full((H, W), 0.5)
    lifted = lift_matches(uv_live, uv_demo, depth, depth, K, K, X_cam, X_cam)
    a = modified_kabsch_umeyama(lifted.p_live_W, lifted.p_demo_W)  # live as P, demo as Q (3.8)
    assert a and np.abs(a.R - R).max() < 1e-9 and np.abs(a.t - t).max() < 1e-9


def test_all_background_is_falsy(scene):
    _, uv_live, uv_demo, d_live, _, _, _ = scene
    res = lift_matches(uv_live, uv_demo, d_live, np.full((H, W), 10.0), K, K)
    assert not res and res.n_dropped == 50 and "valid depth" in res.message
    empty = lift_matches(np.zeros((0, 2)), np.zeros((0, 2)), d_live, d_live, K, K)
    assert not empty and empty.n_dropped == 0


def test_bad_inputs(scene):
    _, uv_live, uv_demo, d_live, d_demo, X_live, _ = scene
    with pytest.raises(DepthError, match="shape"):
        lift_matches(uv_live, uv_demo, d_live[..., None], d_demo, K, K)
    with pytest.raises(DepthError, match="shape"):
        lift_matches(uv_live, uv_demo, d_live.ravel(), d_demo, K, K)
    with pytest.raises(DepthError, match="floats"):
        lift_matches(uv_live, uv_demo, d_live.astype(np.uint16), d_demo, K, K)
    with pytest.raises(DepthError, match="K_demo"):
        lift_matches(uv_live, uv_demo, d_live, d_demo, K, K[:2])
    with pytest.raises(ValueError, match="points"):
        lift_matches(uv_live[:-1], uv_demo, d_live, d_demo, K, K)
    with pytest.raises(ValueError, match="both camera poses"):
        lift_matches(uv_live, uv_demo, d_live, d_demo, K, K, X_WC_live=X_live)
