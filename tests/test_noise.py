"""The noise study of thesis 4.1 (litebot.noise) on synthetic exact correspondences: the bins,
the noise-free point, growth with noise, the batched solver against the one-pair-set solver, and
the slopes against the number of keypoints."""

import numpy as np
import pytest

from litebot import noise
from litebot.kabsch import modified_kabsch_umeyama
from litebot.metrics import rotation_error


def rot_z(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


ORIGIN = np.array([0.6, 0.0, 0.44])  # the demonstration object's origin, off its points' centroid


@pytest.fixture
def pairs(rng):
    """An object-sized cloud (a few cm) moved by 60 degrees about z and 12 cm."""
    Q = rng.normal(size=(60, 3)) * [0.03, 0.02, 0.01] + ORIGIN
    R = rot_z(np.pi / 3)
    P = (Q - Q.mean(0)) @ R.T + Q.mean(0) + [-0.1, 0.05, 0.0]
    return P, Q, R


def true_motion(Q, R):
    """The motion the ``pairs`` fixture applied, about the world origin: ``P = X Q``."""
    X = np.eye(4)
    X[:3, :3] = R
    X[:3, 3] = Q.mean(0) - R @ Q.mean(0) + [-0.1, 0.05, 0.0]
    return X


def test_bins():
    assert noise.magnitude_bin(0.0, 0.001) == (0.0, 0.0)
    lo, hi = noise.magnitude_bin(0.05, 0.001)
    assert lo == pytest.approx(0.0495) and hi == pytest.approx(0.0505)
    assert noise.magnitude_bin(0.0002, 0.001)[0] == 0.0  # cut at zero
    rng = np.random.default_rng(1)
    m = noise.sample_magnitudes(rng, 0.05, 0.001, 20000)
    assert m.min() >= 0.0495 and m.max() < 0.0505
    assert np.all(noise.sample_magnitudes(rng, 0.0, 0.001, 10) == 0.0)
    with pytest.raises(ValueError):
        noise.magnitude_bin(-0.1, 0.001)


def test_noise_vectors_have_the_binned_length_and_no_preferred_direction():
    rng = np.random.default_rng(2)
    v = noise.coordinate_noise(rng, 0.02, 0.001, (5000,))
    assert v.shape == (5000, 3)
    assert np.all(np.abs(np.linalg.norm(v, axis=1) - 0.02) <= 0.0005 + 1e-12)
    assert np.all(np.abs(v.mean(0)) < 0.001)
    u = noise.pixel_noise(rng, 10.0, 2.0, (3, 4000))
    assert u.shape == (3, 4000, 2)
    assert np.all(np.abs(np.linalg.norm(u, axis=-1) - 10.0) <= 1.0 + 1e-9)


def test_zero_noise_point_is_exact(pairs):
    """Noise-free, the solver recovers the true motion: the rotation, and (the curve's
    translation error is against the centroid difference, zero by construction) where the
    motion takes the object's origin, compared with where the true motion takes it."""
    P, Q, R = pairs
    c = noise.coordinate_noise_curve(P, Q, R, levels=[0.0, 0.01], runs=20)
    assert c.rotation_deg[0] < 1e-5 and c.translation_m[1] > 1e-4
    rng = np.random.default_rng(5)
    idx = np.argsort(rng.random((20, len(P))), axis=1)[:, :10]  # 20 runs of 10 keypoints
    Rb, tb, ok = noise.kabsch_batch(P[idx], Q[idx])
    assert ok.all()
    q_bar = Q[idx].mean(axis=1)
    # Algorithm 1's motion turns about the points' centroid q_bar, then moves by t
    moved = np.einsum("bij,bj->bi", Rb, ORIGIN - q_bar) + q_bar + tb
    X = true_motion(Q, R)
    np.testing.assert_allclose(moved, np.broadcast_to(X[:3, :3] @ ORIGIN + X[:3, 3], moved.shape),
                               atol=1e-12)


def test_error_grows_with_noise(pairs):
    P, Q, R = pairs
    c = noise.coordinate_noise_curve(P, Q, R, levels=[0.0, 0.002, 0.005, 0.01, 0.02], runs=300,
                                     keypoints=10)
    assert np.all(np.diff(c.translation_m) > 0)
    assert np.all(np.diff(c.rotation_deg) > 0)
    assert c.translation_fit[0] > 0


def test_batch_equals_a_slow_loop(pairs):
    P, Q, R = pairs
    rng = np.random.default_rng(3)
    Pn = P[None] + rng.normal(scale=0.005, size=(8,) + P.shape)
    Qn = Q[None] + rng.normal(scale=0.005, size=(8,) + Q.shape)
    w = (rng.random((8, len(P))) > 0.2).astype(float)
    Rb, tb, ok = noise.kabsch_batch(Pn, Qn, weights=w)
    assert ok.all()
    for b in range(8):
        fit = modified_kabsch_umeyama(Pn[b], Qn[b], weights=w[b])
        np.testing.assert_allclose(Rb[b], fit.R, atol=1e-10)
        np.testing.assert_allclose(tb[b], fit.t, atol=1e-12)
        assert noise.rotation_errors_deg(Rb[b:b + 1], R)[0] == pytest.approx(
            rotation_error(fit.R, R), abs=1e-6)


def test_curve_equals_a_slow_loop(pairs):
    """The same noise drawn in the same order, solved one run at a time."""
    P, Q, R = pairs
    levels, runs, k = [0.0, 0.004], 5, 12
    c = noise.coordinate_noise_curve(P, Q, R, levels=levels, runs=runs, keypoints=k, rng=7)
    rng = np.random.default_rng(7)
    for i, level in enumerate(levels):
        idx = np.argsort(rng.random((runs, len(P))), axis=1)[:, :k]
        dp = noise.coordinate_noise(rng, level, noise.COORDINATE_BIN_M, (runs, k))
        dq = noise.coordinate_noise(rng, level, noise.COORDINATE_BIN_M, (runs, k))
        et, er = [], []
        for r in range(runs):
            fit = modified_kabsch_umeyama(P[idx[r]] + dp[r], Q[idx[r]] + dq[r])
            t_true = P[idx[r]].mean(0) - Q[idx[r]].mean(0)
            et.append(np.linalg.norm(fit.t - t_true))
            er.append(rotation_error(fit.R, R))
        assert c.translation_m[i] == pytest.approx(np.mean(et), abs=1e-12)
        assert c.rotation_deg[i] == pytest.approx(np.mean(er), abs=1e-6)


def test_reflection_is_fixed():
    rng = np.random.default_rng(4)
    Q = rng.normal(size=(1, 30, 3))
    P = Q * [1, 1, -1]  # a mirror image: the best orthogonal map is a reflection
    R, _, _ = noise.kabsch_batch(P, Q)
    assert np.linalg.det(R[0]) == pytest.approx(1.0)
    np.testing.assert_allclose(R[0], modified_kabsch_umeyama(P[0], Q[0]).R, atol=1e-10)


def test_too_few_pairs_fail_as_do_not_move():
    P = np.zeros((2, 4, 3)) + np.arange(12).reshape(4, 3)
    w = np.array([[1, 1, 0, 0], [1, 1, 1, 1]], float)
    R, t, ok = noise.kabsch_batch(P, P + 0.1, weights=w)
    assert list(ok) == [False, True]
    np.testing.assert_allclose(R[0], np.eye(3))
    np.testing.assert_allclose(t[0], 0.0)


def test_pixel_noise_on_a_flat_plane():
    """A camera 0.3 m above a floor: pixel noise moves points by about depth / f per pixel."""
    from litebot.camera import intrinsics, pixels_to_world

    K = intrinsics(128, 128, 60.0)
    X_WC = np.eye(4)
    X_WC[:3, :3] = np.diag([1.0, -1.0, -1.0])
    X_WC[:3, 3] = [0.5, 0.0, 0.3]
    depth = np.full((128, 128), 0.3, np.float32)
    scene = noise.PixelScene(depth, depth, K, K, X_WC, X_WC)
    rng = np.random.default_rng(5)
    uv_d = rng.uniform(30, 98, size=(40, 2))
    Qw = pixels_to_world(uv_d, np.full(40, 0.3), K, X_WC)
    R = rot_z(0.2)
    Pw = (Qw - Qw.mean(0)) @ R.T + Qw.mean(0)
    uv_l = np.c_[(Pw[:, 0] - 0.5) / 0.3 * K[0, 0] + 64, -(Pw[:, 1]) / 0.3 * K[1, 1] + 64]
    c = noise.pixel_noise_curve(uv_l, uv_d, scene, Pw, Qw, R, levels=[0.0, 40.0, 80.0],
                                width=8.0, runs=200)
    assert c.translation_m[0] < 1e-9 and c.rotation_deg[0] < 1e-4
    assert np.all(np.diff(c.translation_m) > 0)
    assert c.failures.sum() == 0


def test_slope_table_on_synthetic_data():
    ks = [4, 8, 16, 32]
    s = noise.slope_table(ks, [1.0 / k for k in ks])
    assert s.decreasing and s.exponent == pytest.approx(-1.0)
    s = noise.slope_table([16, 4, 8], [0.25, 0.5, 0.1])  # sorted by k: 0.5, 0.1, 0.25
    assert list(s.keypoints) == [4, 8, 16] and not s.decreasing
    assert noise.fit_line([0, 1, 2, 3], [1, 3, 5, 7]) == (2.0, 1.0)


def test_slopes_fall_with_more_keypoints(pairs):
    """Translation error of a centroid of k noisy points: slope ~ k^-1/2 (4.1.1's trend)."""
    P, Q, R = pairs
    levels = [0.0, 0.01, 0.02, 0.04]
    curves = [noise.coordinate_noise_curve(P, Q, R, levels=levels, runs=400, keypoints=k, rng=k)
              for k in (4, 8, 16, 32)]
    tab = noise.slopes_by_keypoints(curves)
    assert tab.decreasing
    assert -0.65 < tab.exponent < -0.35
    rot = noise.slopes_by_keypoints(curves, "rotation", max_level=0.01)
    assert rot.metric == "rotation" and rot.slopes.shape == (4,)


def test_default_runs_shrink_under_fast(monkeypatch):
    monkeypatch.setenv("LITEBOT_FAST", "1")
    assert noise.default_runs() == 50
    monkeypatch.delenv("LITEBOT_FAST")
    assert noise.default_runs() == 1000
