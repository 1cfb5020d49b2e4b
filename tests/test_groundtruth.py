"""Exact correspondences from the simulator (litebot.sim.groundtruth) for the five objects of
thesis Table 4.1: enough of them, visible, and solved exactly by Algorithm 1."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest


from litebot.camera import pixels_to_world, project_points, sample_depth  # noqa: E402
from litebot.kabsch import modified_kabsch_umeyama  # noqa: E402
from litebot.metrics import rotation_error, translation_error  # noqa: E402
from litebot.scenes import OBJECT_NAMES  # noqa: E402
from litebot.sim.groundtruth import TABLE_4_1, capture_pair, match_exactly  # noqa: E402

SIZE = 256


@pytest.fixture(scope="module")
def pairs():
    return {name: capture_pair(name, image_size=SIZE, renderer="tiny") for name in OBJECT_NAMES}


@pytest.fixture(scope="module")
def gts(pairs):
    return {name: match_exactly(name, p.demo, p.live, p.demo_bodies, p.live_bodies, p.motions,
                                n=200, rng=0) for name, p in pairs.items()}


@pytest.mark.parametrize("name", OBJECT_NAMES)
def test_enough_visible_correspondences(gts, name):
    gt = gts[name]
    assert gt.count > 20
    assert gt.uv_demo.shape == gt.uv_live.shape == (gt.count, 2)
    assert gt.p_demo_W.shape == gt.p_live_W.shape == (gt.count, 3)
    # the live pixels are inside the image and show the same body
    h, w = gt.live.depth.shape
    assert np.all((gt.uv_live >= 0) & (gt.uv_live < [w, h]))
    cols, rows = np.floor(gt.uv_live).astype(int).T
    bodies = gt.live.segmentation[rows, cols]
    assert np.isin(bodies, gt.live_bodies).all()
    np.testing.assert_array_equal(bodies, np.asarray(gt.live_bodies)[gt.body])


@pytest.mark.parametrize("name", OBJECT_NAMES)
def test_zero_noise_recovers_true_motion(pairs, gts, name):
    """Algorithm 1 on exact correspondences takes the demonstration object's origin to the live
    object's origin, both from the simulator (the first domino's for the line), within 0.1 mm.
    (``gt.t``, the centroid difference, is what the fit's ``t`` is by construction: no test.)"""
    gt, pair = gts[name], pairs[name]
    fit = modified_kabsch_umeyama(gt.p_live_W, gt.p_demo_W)  # LiteBot's order (3.8): live as P
    assert fit
    X_demo, X_live = pair.X_WO_demo[0], pair.X_WO_live[0]
    moved = fit.apply(X_demo[:3, 3])[0]  # R (q - q_bar) + p_bar, Algorithm 1's motion
    d = translation_error(moved, X_live[:3, 3])
    assert d < 1e-4, f"{name}: {1000 * d:.3f} mm"
    if name != "ball":  # a sphere shows no rotation in practice; translation only
        assert rotation_error(fit.R, X_live[:3, :3] @ X_demo[:3, :3].T) < 0.5


@pytest.mark.parametrize("name", OBJECT_NAMES)
def test_points_lie_where_the_cameras_see_them(gts, name):
    gt = gts[name]
    # demo points are lifted pixel centres: they project back onto their pixels
    uv, _ = project_points(gt.p_demo_W, gt.demo.K, gt.demo.X_WC)
    np.testing.assert_allclose(uv, gt.uv_demo, atol=1e-3)
    # live points lie on the surface the live camera sees, within the depth tolerance
    z_seen, ok = sample_depth(gt.live.depth, gt.uv_live, gt.live.far)
    assert ok.all()
    p_seen = pixels_to_world(gt.uv_live, z_seen, gt.live.K, gt.live.X_WC)
    assert np.median(np.linalg.norm(p_seen - gt.p_live_W, axis=1)) < 2e-3


@pytest.mark.parametrize("name", OBJECT_NAMES)
def test_true_motion_matches_table_4_1(gts, name):
    gt = gts[name]
    (xd, yd, yawd), (xl, yl, yawl) = TABLE_4_1[name]["demo"], TABLE_4_1[name]["live"]
    yaw = np.arctan2(gt.R[1, 0], gt.R[0, 0])
    assert abs(np.angle(np.exp(1j * (yaw - (yawl - yawd))))) < np.radians(2)
    assert gt.t.shape == (3,)
    # t is the centroid difference (Algorithm 1 line 11); for a subset it is recomputed
    sub = gt.subset(np.arange(10))
    np.testing.assert_allclose(sub.t, sub.p_live_W.mean(0) - sub.p_demo_W.mean(0))
    assert sub.count == 10


def test_count_and_grid_sampling(pairs):
    p = pairs["mug"]
    few = match_exactly("mug", p.demo, p.live, p.demo_bodies, p.live_bodies, p.motions, n=7)
    grid = match_exactly("mug", p.demo, p.live, p.demo_bodies, p.live_bodies, p.motions, n=50,
                         sampling="grid")
    assert few.count == 7 and grid.count == 50
    # grid pixels sit on a lattice (stride 6 for the mug's ~6,600 pixels at 256 px and n = 50)
    cols, rows = np.floor(grid.uv_demo).astype(int).T
    assert np.gcd.reduce(cols) > 1 and np.gcd.reduce(rows) > 1


def test_domino_uses_every_domino(gts):
    assert len(set(gts["domino"].body)) >= 5


def test_a_trial_captured_from_its_demonstrations_start_pose_with_the_true_motion():
    from litebot.demo import load
    from litebot.scenes import load_suite
    from litebot.sim.groundtruth import capture_trial, demo_object_pose

    data = Path(__file__).resolve().parents[1] / "data"
    demo = load(data / "demos" / "mug", segmentation=False)
    trial = {t.id: t for t in load_suite(data / "suites" / "thesis.json").trials}["mug-1"]
    cap = capture_trial(trial, demo)
    assert cap.live.rgb.shape == demo.context.rgb.shape
    assert np.allclose(cap.live.X_WC, demo.context.X_WC, atol=1e-4)  # its view, to the arm's 0.01 mm
    # Table 4.1's mug: 5 cm along y and -30 degrees about z (as this package sets it)
    assert np.allclose(cap.X_WO_live[:2, 3] - cap.X_WO_demo[:2, 3], [0.0, 0.05], atol=0.005)
    yaw = np.degrees(np.arctan2(cap.X_motion[1, 0], cap.X_motion[0, 0]))
    assert abs(yaw + 30) < 1.0
    assert np.allclose(cap.X_motion @ cap.X_WO_demo, cap.X_WO_live)
    assert np.array_equal(demo_object_pose(demo), cap.X_WO_demo)  # remembered, same pose
    no_scene = dataclasses.replace(demo, meta=dataclasses.replace(demo.meta, extra={}))
    with pytest.raises(KeyError, match="records no scene"):
        demo_object_pose(no_scene)
