"""Tests of ICP from a fan of yaw hypotheses."""


import numpy as np
import pytest

from litebot.icp import axis_angle_matrix, icp
from litebot.metrics import rotation_error


def l_shape(rng, n=2400):
    """Points filling an L-shaped block, 10 cm x 6 cm x 3 cm: no rotational symmetry about z."""
    a = rng.uniform([0, 0, 0], [0.10, 0.02, 0.03], (2 * n // 3, 3))
    b = rng.uniform([0, 0.02, 0], [0.02, 0.06, 0.03], (n - 2 * n // 3, 3))
    return np.vstack([a, b]) + [0.4, -0.1, 0.0]


@pytest.fixture
def moved(rng):
    src = l_shape(rng)
    R = axis_angle_matrix([0, 0, 1], np.radians(60.0))[0]
    t = np.array([0.05, -0.03, 0.0])
    tgt = (src - src.mean(0)) @ R.T + src.mean(0) + t + rng.normal(0, 5e-4, src.shape)
    X_true = np.eye(4)
    X_true[:3, :3], X_true[:3, 3] = R, src.mean(0) + t - R @ src.mean(0)
    return src, tgt[rng.permutation(len(tgt))], X_true


def test_fan_recovers_a_60_degree_yaw(moved):
    src, tgt, X_true = moved
    res = icp(src, tgt)
    assert res and res.message == ""
    assert rotation_error(res.X[:3, :3], X_true[:3, :3]) < 1.0
    assert np.abs(res.X[:3, 3] - X_true[:3, 3]).max() < 2e-3
    assert res.rms < 2e-3 and res.residuals.shape == (8,)
    assert res.residuals[res.hypothesis] == res.residuals.min()
    assert res.yaw == pytest.approx(2 * np.pi * res.hypothesis / 8)


def test_single_start_falls_into_a_local_minimum(moved):
    src, tgt, X_true = moved
    # started 180 degrees away, plain ICP does not find the way round; the fan does
    X0 = np.eye(4)
    X0[:3, :3] = axis_angle_matrix([0, 0, 1], np.radians(240.0))[0]
    X0[:3, 3] = tgt.mean(0) - X0[:3, :3] @ src.mean(0)
    plain = icp(src, tgt, X_init=X0, n_yaw=1)
    assert rotation_error(plain.X[:3, :3], X_true[:3, :3]) > 20.0
    fan = icp(src, tgt, X_init=X0, n_yaw=8)
    assert rotation_error(fan.X[:3, :3], X_true[:3, :3]) < 1.0


def test_given_initial_transform(moved):
    src, tgt, X_true = moved
    X0 = X_true.copy()
    X0[:3, 3] += [0.004, -0.003, 0.0]
    res = icp(src, tgt, X_init=X0, n_yaw=1)
    assert res.hypothesis == 0 and rotation_error(res.X[:3, :3], X_true[:3, :3]) < 1.0


def test_repeatable_on_a_few_thousand_points(moved):
    # its speed (about 30 ms for 2,400 points a side) is measured by benchmarks/vision_stages.py
    src, tgt, _ = moved
    a, b = icp(src, tgt), icp(src, tgt)
    np.testing.assert_array_equal(a.X, b.X)


@pytest.mark.parametrize("src, tgt, fragment", [
    (np.zeros((2, 3)), np.zeros((10, 3)), "at least 3"),
    (np.zeros((10, 3)), np.zeros((0, 3)), "at least 3"),
    (np.full((10, 3), np.nan), np.zeros((10, 3)), "non-finite"),
])
def test_degenerate_inputs(src, tgt, fragment):
    res = icp(src, tgt)
    assert not res and fragment in res.message and np.allclose(res.X, np.eye(4))


def test_axis_angle_matrix():
    R = axis_angle_matrix([0, 0, 2.0], [np.pi / 2])[0]
    assert np.allclose(R @ [1, 0, 0], [0, 1, 0])


def test_target_queries_find_the_nearest_point_within_float32_rounding(rng):
    # the float32 FLANN search finds cKDTree's nearest distance, near and far, with duplicated
    # target points (exact ties) among them; where it picks another point, that one is as near
    # within float32 rounding, and the distance returned is its own, in float64
    from scipy.spatial import cKDTree

    from litebot.icp import NearestPoints

    for scale in (0.01, 0.1, 1.0):
        tgt = l_shape(rng, 600) * scale
        tgt[:20] = tgt[20:40]
        tree = cKDTree(tgt)
        target = NearestPoints(tgt)
        for spread in (0.001, 0.03, 0.3):
            p = tgt[rng.integers(0, 600, 1200)] + rng.normal(0, spread * scale, (1200, 3))
            d_ref, i_ref = tree.query(p)
            d, i = target.query(p)
            np.testing.assert_array_equal(d, np.linalg.norm(p - tgt[i], axis=1))
            err = 4e-6 * np.abs(np.r_[tgt, p] - tgt.mean(axis=0)).max()
            assert np.all(d >= d_ref) and np.all(d - d_ref <= err)
            assert np.mean(np.all(tgt[i] == tgt[i_ref], axis=1)) > 0.99


def test_a_prior_settles_a_symmetric_shape_on_the_nearest_yaw():
    """Four studs on a square fit equally well every 90 degrees; the fan then flips between those
    yaws from one capture to the next unless a prior says which to keep."""
    rng = np.random.default_rng(5)
    corners = np.array([[1, 1], [1, -1], [-1, 1], [-1, -1]]) * 0.015
    plate = np.concatenate([np.c_[c + rng.normal(0, 0.003, (150, 2)), rng.uniform(0, 0.01, 150)]
                            for c in corners])
    R = axis_angle_matrix(np.array([0.0, 0.0, 1.0]), np.array([np.radians(20.0)]))[0]
    moved = plate @ R.T + [0.01, -0.02, 0.0]
    for prior_deg, want_deg in ((0.0, 20.0), (90.0, 110.0), (-70.0, -70.0)):
        prior = np.eye(4)
        prior[:3, :3] = axis_angle_matrix(np.array([0.0, 0.0, 1.0]), np.array([np.radians(prior_deg)]))[0]
        fit = icp(plate, moved, n_yaw=12, prior=prior, prefer_m=0.0005, rng=0)
        yaw = np.degrees(np.arctan2(fit.X[1, 0], fit.X[0, 0]))
        assert abs((yaw - want_deg + 180) % 360 - 180) < 10.0, (prior_deg, yaw)  # not 90 off
