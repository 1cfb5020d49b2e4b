"""Tests of the thesis's modified Kabsch-Umeyama (3.8, Algorithm 1), Umeyama and RANSAC."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from litebot.kabsch import Alignment, modified_kabsch_umeyama, ransac_kabsch, umeyama


def random_rotation(rng):
    return Rotation.random(random_state=int(rng.integers(1 << 31))).as_matrix()


@pytest.fixture
def cloud(rng):
    Q = rng.uniform(-0.05, 0.05, (40, 3)) + [0.5, 0.1, 0.02]
    R = random_rotation(rng)
    t = np.array([0.07, -0.03, 0.01])
    P = (Q - Q.mean(0)) @ R.T + Q.mean(0) + t  # rotated about its own centroid, then moved
    return P, Q, R, t


def test_exact_recovery(cloud):
    P, Q, R, t = cloud
    a = modified_kabsch_umeyama(P, Q)
    assert a and a.message == "" and a.method == "modified"
    assert np.abs(a.R - R).max() < 1e-9
    assert np.abs(a.t - t).max() < 1e-9  # t is the centroid difference (line 11)
    assert a.rms < 1e-9 and a.n == 40 and a.inliers.all()
    assert np.isclose(np.linalg.det(a.R), 1.0)


def test_orientation_R_maps_Q_onto_P(cloud):
    P, Q, R, _ = cloud
    a = modified_kabsch_umeyama(P, Q)
    assert np.abs(a.apply(Q) - P).max() < 1e-9
    X = a.as_matrix()
    assert np.abs(Q @ X[:3, :3].T + X[:3, 3] - P).max() < 1e-9
    # the transposed covariance would give the inverse rotation: make sure we are not doing that
    assert not np.allclose(a.R, R.T)


def test_argument_swap_gives_minus_t_and_R_transpose(cloud):
    P, Q, _, _ = cloud
    a = modified_kabsch_umeyama(P, Q)
    b = modified_kabsch_umeyama(Q, P)
    assert np.abs(b.R - a.R.T).max() < 1e-12
    assert np.abs(b.t + a.t).max() < 1e-12


def test_umeyama_translation_and_scale(cloud, rng):
    P, Q, R, t = cloud
    u = umeyama(P, Q)
    m = modified_kabsch_umeyama(P, Q)
    assert np.allclose(u.R, m.R, atol=1e-12)
    assert np.abs(u.t - (P.mean(0) - R @ Q.mean(0))).max() < 1e-9
    assert np.abs(Q @ u.R.T + u.t - P).max() < 1e-9  # rotation about the origin
    assert np.allclose(u.as_matrix(), m.as_matrix())
    s = umeyama(1.5 * P, Q, with_scale=True)
    assert abs(s.scale - 1.5) < 1e-9 and s.rms < 1e-9


def test_reflection_is_never_returned(rng):
    Q = rng.normal(size=(30, 3))
    P = Q * [1, 1, -1]  # a mirror image: the best orthogonal map would be a reflection
    a = modified_kabsch_umeyama(P, Q)
    assert a
    assert np.isclose(np.linalg.det(a.R), 1.0)
    # without the S fix the SVD's U V^T is the reflection itself
    H = (P - P.mean(0)).T @ (Q - Q.mean(0))
    U, _, Vt = np.linalg.svd(H)
    assert np.linalg.det(U @ Vt) < 0


def test_planar_points_are_fine(rng):
    Q = np.c_[rng.normal(size=(20, 2)), np.zeros(20)]
    R = Rotation.from_euler("z", 40, degrees=True).as_matrix()
    a = modified_kabsch_umeyama(Q @ R.T, Q)
    assert a and np.abs(a.R - R).max() < 1e-9


def test_weights(cloud, rng):
    P, Q, R, t = cloud
    bad = P.copy()
    bad[:5] += rng.normal(0, 0.05, (5, 3))
    w = np.r_[np.zeros(5), np.ones(35)]
    a = modified_kabsch_umeyama(bad, Q, weights=w)
    assert a and np.abs(a.R - R).max() < 1e-9 and a.n == 35
    assert not a.inliers[:5].any()
    # weighted centroids: t is the weighted centroid difference
    assert np.abs(a.t - (P[5:].mean(0) - Q[5:].mean(0))).max() < 1e-9


@pytest.mark.parametrize("make, fragment", [
    (lambda P, Q: (P[:2], Q[:2]), "fewer than 3 pairs"),
    (lambda P, Q: (P[:0], Q[:0]), "fewer than 3 pairs"),
    (lambda P, Q: (P, Q[:-1]), "shape mismatch"),
    (lambda P, Q: (P[:, :2], Q[:, :2]), "shape mismatch"),
    (lambda P, Q: (np.where(np.arange(len(P))[:, None] == 3, np.nan, P), Q), "non-finite"),
    (lambda P, Q: (np.where(np.arange(len(P))[:, None] == 3, np.inf, P), Q), "non-finite"),
    (lambda P, Q: (np.outer(np.linspace(0, 1, 10), [1, 2, 3]), Q[:10]), "collinear"),
    (lambda P, Q: (P[:10], np.outer(np.linspace(0, 1, 10), [1, 0, 0]) + 0.3), "collinear"),
    (lambda P, Q: (np.ones((10, 3)), Q[:10]), "coincide"),
])
def test_degenerate_inputs_are_falsy_with_a_message(cloud, make, fragment):
    P, Q, _, _ = cloud
    for solver in (modified_kabsch_umeyama, umeyama, ransac_kabsch):
        a = solver(*make(P, Q))
        assert isinstance(a, Alignment)
        assert not a, solver.__name__
        assert fragment in a.message, (solver.__name__, a.message)
        assert np.all(np.isfinite(a.R)) and np.all(np.isfinite(a.t))
        assert np.allclose(a.R, np.eye(3)) and np.allclose(a.t, 0)  # "do not move"


def test_rank_deficient_covariance():
    # both sets span a plane, but their centred coordinates are uncorrelated: H = 0
    e = np.eye(5)[:, 1:] - 0.2                       # 4 vectors, each orthogonal to ones
    basis = np.linalg.qr(np.c_[np.ones(5), e])[0][:, 1:]  # orthonormal, orthogonal to ones
    P = np.c_[basis[:, 0], basis[:, 1], np.zeros(5)]
    Q = np.c_[basis[:, 2], basis[:, 3], np.zeros(5)]
    a = modified_kabsch_umeyama(P, Q)
    assert not a and "rank-deficient covariance" in a.message


def test_ransac_with_40_percent_outliers(rng):
    n = 200
    Q = rng.uniform(-0.05, 0.05, (n, 3)) + [0.4, 0.0, 0.05]
    R = Rotation.from_euler("zyx", [50, 10, -5], degrees=True).as_matrix()
    t = np.array([0.05, 0.08, -0.01])
    P = (Q - Q.mean(0)) @ R.T + Q.mean(0) + t + rng.normal(0, 0.0005, (n, 3))
    out = rng.choice(n, int(0.4 * n), replace=False)
    P[out] = rng.uniform(-0.1, 0.1, (len(out), 3)) + [0.4, 0.0, 0.05]
    a = ransac_kabsch(P, Q, inlier_distance_m=0.005, rng=1)
    assert a and a.method == "ransac+modified"
    truth_inlier = np.ones(n, bool)
    truth_inlier[out] = False
    assert (a.inliers == truth_inlier).mean() > 0.97
    # compare full motions: where do the inlier Q points land, within 1 mm
    pred = a.apply(Q[truth_inlier])
    clean = (Q[truth_inlier] - Q.mean(0)) @ R.T + Q.mean(0) + t
    assert np.abs(pred - clean).max() < 1e-3
    plain = modified_kabsch_umeyama(P, Q)
    assert np.abs(plain.apply(Q[truth_inlier]) - clean).max() > 5e-3  # outliers do hurt plain Kabsch
    u = ransac_kabsch(P, Q, solver="umeyama", rng=1)
    assert u and np.abs(u.apply(Q[truth_inlier]) - clean).max() < 1e-3


def test_ransac_is_reproducible(cloud):
    P, Q, _, _ = cloud
    a, b = ransac_kabsch(P, Q, rng=3), ransac_kabsch(P, Q, rng=3)
    assert np.array_equal(a.R, b.R) and np.array_equal(a.inliers, b.inliers)


def test_ransac_tries_every_triple_of_a_few_pairs(rng):
    # 3 good pairs among 11: one clean triple of 165. 200 random draws would miss it about one
    # time in three (all 8 seeds would find it one time in 40); with no more triples than draws
    # each triple is tried once, so every seed finds it
    Q = rng.uniform(-0.05, 0.05, (11, 3)) + [0.4, 0.0, 0.05]
    R = Rotation.from_euler("z", 30, degrees=True).as_matrix()
    P = (Q - Q.mean(0)) @ R.T + Q.mean(0) + [0.02, 0.01, 0.0]
    P[3:] += rng.uniform(0.03, 0.1, (8, 3)) * rng.choice([-1, 1], (8, 3))
    for seed in range(8):
        a = ransac_kabsch(P, Q, inlier_distance_m=0.002, rng=seed)
        assert a and a.inliers.tolist() == [True] * 3 + [False] * 8, seed
        assert np.allclose(a.R, R, atol=1e-9)


def test_ransac_no_consensus(rng):
    P, Q = rng.normal(size=(30, 3)), rng.normal(size=(30, 3))
    a = ransac_kabsch(P, Q, inlier_distance_m=1e-6)
    assert not a and "inliers" in a.message


@pytest.mark.parametrize("outlier_share", [0.2, 0.6])
def test_adaptive_ransac_stops_early_and_finds_the_same_inliers(rng, outlier_share, monkeypatch):
    import litebot.kabsch as kabsch

    n = 120
    Q = rng.uniform(-0.05, 0.05, (n, 3)) + [0.4, 0.0, 0.05]
    R = Rotation.from_euler("zyx", [30, 5, -5], degrees=True).as_matrix()
    P = (Q - Q.mean(0)) @ R.T + Q.mean(0) + [0.02, -0.03, 0.0] + rng.normal(0, 0.0005, (n, 3))
    out = rng.choice(n, int(outlier_share * n), replace=False)
    P[out] = rng.uniform(-0.1, 0.1, (len(out), 3)) + [0.4, 0.0, 0.05]
    scored = []
    real = kabsch._batched_rotations
    monkeypatch.setattr(kabsch, "_batched_rotations",
                        lambda P3, Q3: scored.append(len(P3)) or real(P3, Q3))
    full = ransac_kabsch(P, Q, rng=3)
    n_full, scored[:] = sum(scored), []
    early = ransac_kabsch(P, Q, rng=3, confidence=0.999999)
    assert n_full == 200
    # (1 - 0.8^3)^25 < 1e-6: one chunk at 20 % outliers; at 60 % (0.4^3) all 200 are needed
    assert sum(scored) == (25 if outlier_share == 0.2 else 200)
    assert early and np.array_equal(early.inliers, full.inliers)
    truth = np.ones(n, bool)
    truth[out] = False
    assert (early.inliers == truth).mean() > 0.97
