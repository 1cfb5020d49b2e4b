"""Point-to-point ICP of demonstration foreground points onto live ones, from a fan of yaw
hypotheses: a dense alternative to (and a check on) the keypoint alignment of thesis 3.8.

Objects on a table differ mostly by a yaw about the table normal, and ICP from a single start
falls into the nearest local minimum. We therefore start it from ``n_yaw`` yaws about the normal
through the source centroid, run all of them together for a few coarse iterations on a small
subsample (one k-d tree query and one stack of 3x3 SVDs per iteration for all hypotheses), and
refine the one with the lowest trimmed residual on more points.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class ICPResult:
    """Outcome of :func:`icp`.

    Attributes
    ----------
    X : ndarray of shape (4, 4)
        Transform mapping source points onto the target (``X_TS``: target <- source).
    rms : float
        Trimmed RMS nearest-neighbour distance at the start of the last iteration, metres
        (``inf`` on failure); after convergence it differs from the final fit's by < ``tolerance``.
    iterations : int
        Refinement iterations of the winning hypothesis.
    hypothesis : int
        Index of the winning yaw hypothesis (0 is the initial transform itself).
    yaw : float
        Its starting yaw, radians.
    residuals : ndarray of shape (n_yaw,)
        Trimmed RMS residual of every hypothesis after the coarse stage, metres.
    converged : bool
        Whether the refinement stopped on ``tolerance`` rather than on ``max_iterations``.
    message : str
        Why it failed, when it did. Falsy on failure.
    """

    X: np.ndarray
    rms: float
    iterations: int
    hypothesis: int
    yaw: float
    residuals: np.ndarray
    converged: bool
    message: str = ""

    def __bool__(self) -> bool:
        return not self.message


def axis_angle_matrix(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rotations about one unit axis by each angle (Rodrigues), ndarray of shape (K, 3, 3)."""
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    angle = np.atleast_1d(np.asarray(angle, float))
    Kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    s, c = np.sin(angle)[:, None, None], np.cos(angle)[:, None, None]
    return np.eye(3) + s * Kx + (1 - c) * (Kx @ Kx)


def _kabsch_stack(src: np.ndarray, dst: np.ndarray):
    """Best rotations and translations for stacks of pairs (K, M, 3) -> R (K, 3, 3), t (K, 3)."""
    # means and cross-covariances as matrix products: numpy's reductions over the middle axis
    # and einsum's loops cost several times more than the SVDs on stacks this small
    w = np.full(src.shape[1], 1.0 / src.shape[1])
    cs, cd = (w @ src)[:, None], (w @ dst)[:, None]
    U, _, Vt = np.linalg.svd((dst - cd).transpose(0, 2, 1) @ (src - cs))
    R = U @ Vt
    flip = np.linalg.det(R) < 0  # det(U) det(Vt) = -1: a reflection (Algorithm 1, lines 6-9)
    if flip.any():
        U[flip, :, 2] *= -1
        R[flip] = U[flip] @ Vt[flip]
    return R, (cd - cs @ R.transpose(0, 2, 1))[:, 0]


def _kabsch_one(src: np.ndarray, dst: np.ndarray):
    """:func:`_kabsch_stack` for one set of pairs (M, 3) -> R (3, 3), t (3,), on plain matmuls:
    at a few hundred pairs the stacked version's fixed overhead is most of an ICP iteration.
    OpenCV's SVD and determinant of the 3 x 3 cross-covariance: numpy's wrappers around the
    same LAPACK-sized work cost three times as much (measured: 22 and 7 us against 10 and
    1 us), and were a third of a refinement's time; the rotation agrees to rounding."""
    w = np.full(len(src), 1.0 / len(src))
    cs, cd = w @ src, w @ dst
    _, U, Vt = cv2.SVDecomp((dst - cd).T @ (src - cs))
    R = U @ Vt
    if cv2.determinant(R) < 0:  # det(U) det(Vt) = -1: flip U's last column (Algorithm 1, lines 6-9)
        U[:, 2] = -U[:, 2]
        R = U @ Vt
    return R, cd - R @ cs


#: FLANN's single k-d tree (``FLANN_INDEX_KDTREE_SINGLE``): an exact search, unlike its
#: randomised forests; OpenCV's Python binding names no constant for it.
_FLANN_KDTREE_SINGLE = 4


class NearestPoints:
    """Nearest-point queries on a fixed cloud: OpenCV's FLANN k-d tree in float32 (coordinates
    about the cloud's centroid), distances recomputed in float64.

    The float32 search finds the true nearest point except where a second one lies within its
    rounding (under a millionth of the coordinates' scale, a micrometre on a tabletop object) of
    the same distance, and then returns a point as near. Measured here on 300 query points
    against 600 (a refinement's sizes): 73 us a query against ``scipy.spatial.cKDTree``'s 144 us,
    and 50 us to build against 83 us; ICP's iterations are most of its time.

    Attributes
    ----------
    data : ndarray of shape (N, 3)
        The target points, float64.
    """

    def __init__(self, points: np.ndarray):
        self.data = np.asarray(points, float)
        self.centre = self.data.mean(axis=0)
        self._p32 = np.ascontiguousarray(self.data - self.centre, np.float32)  # FLANN keeps a view
        self._index = cv2.flann_Index(self._p32, dict(algorithm=_FLANN_KDTREE_SINGLE))

    def query(self, p: np.ndarray):
        """(distances (M,), indices (M,)) of the nearest target point of each of ``p`` (M, 3)."""
        q = np.asarray(p - self.centre, np.float32)
        idx, _ = self._index.knnSearch(q, 1, params=dict(checks=-1))
        nn = idx[:, 0].astype(np.intp)
        return np.sqrt(((p - self.data.take(nn, axis=0)) ** 2).sum(axis=1)), nn


def _iterate(tree, src, R, t, iterations, trim, tolerance):
    """Run ICP on K hypotheses at once; return R, t, trimmed rms (K,), iterations done, converged."""
    if len(R) == 1:
        return _iterate_one(tree, src, R, t, iterations, trim, tolerance)
    k, m = len(R), len(src)
    keep = max(3, int(round(trim * m)))
    rows = np.arange(k)[:, None]
    prev = np.full(k, np.inf)
    rms = prev
    for it in range(1, iterations + 1):
        moved = src @ R.transpose(0, 2, 1) + t[:, None]                  # (K, M, 3)
        dist, nn = tree.query(moved.reshape(-1, 3))
        dist, nn = dist.reshape(k, m), nn.reshape(k, m)
        if keep < m:
            # Trimmed ICP: fit only the `trim` share of closest pairs, so clutter and partial
            # overlap do not drag the fit.
            part = np.argpartition(dist, keep - 1, axis=1)[:, :keep]
            dist, moved, nn = dist[rows, part], moved[rows, part], nn[rows, part]
        rms = np.sqrt((dist ** 2).mean(axis=1))
        dR, dt = _kabsch_stack(moved, tree.data.take(nn, axis=0))
        R = dR @ R
        t = (dR @ t[:, :, None])[:, :, 0] + dt
        if np.all(np.abs(prev - rms) < tolerance):
            return R, t, rms, it, True
        prev = rms
    return R, t, rms, iterations, False


def _iterate_one(tree, src, R, t, iterations, trim, tolerance):
    """:func:`_iterate` for a single hypothesis, on (3, 3) and (3,) arrays: same steps, a third
    of the fixed cost per iteration (the k-d tree query is then most of it)."""
    m = len(src)
    keep = max(3, int(round(trim * m)))
    R, t = R[0], t[0]
    prev = rms = np.inf
    for it in range(1, iterations + 1):
        moved = src @ R.T + t
        dist, nn = tree.query(moved)
        if keep < m:  # trimmed ICP, as in _iterate; take() gathers rows faster than indexing
            part = np.argpartition(dist, keep - 1)[:keep]
            dist, moved, nn = dist.take(part), moved.take(part, axis=0), nn.take(part)
        rms = np.sqrt(dist @ dist / keep)
        dR, dt = _kabsch_one(moved, tree.data.take(nn, axis=0))
        R, t = dR @ R, dR @ t + dt
        if abs(prev - rms) < tolerance:
            return R[None], t[None], np.array([rms]), it, True
        prev = rms
    return R[None], t[None], np.array([rms]), iterations, False


def _fan_start(X_init: np.ndarray, c_s: np.ndarray, yaws: np.ndarray, axis):
    """Rotations (K, 3, 3) and translations (K, 3) of ``X_init`` composed with each yaw of
    ``yaws`` about ``axis`` through the source centroid ``c_s``: ``p -> X_init (R_k (p - c_s) + c_s)``."""
    R0 = X_init[:3, :3] @ axis_angle_matrix(axis, yaws)
    t0 = X_init[:3, :3] @ c_s - np.einsum("kij,j->ki", R0, c_s) + X_init[:3, 3]
    return R0, t0


def icp(source: np.ndarray, target: np.ndarray, X_init: np.ndarray | None = None,
        n_yaw: int = 8, axis=(0.0, 0.0, 1.0), trim: float = 0.9, coarse_points: int = 300,
        coarse_iterations: int = 8, max_points: int = 1000, max_iterations: int = 20,
        tolerance: float = 1e-6, rng=0, prior: np.ndarray | None = None,
        prefer_m: float = 0.0) -> ICPResult:
    """Align ``source`` (demonstration foreground points) onto ``target`` (live ones).

    Hypothesis ``k`` starts from ``X_init`` composed with a yaw of ``2 pi k / n_yaw`` about
    ``axis`` through the source centroid: ``p -> X_init (R_k (p - c_S) + c_S)``; ``k = 0`` is
    ``X_init`` itself.

    Parameters
    ----------
    source, target : ndarray of shape (N, 3) and (M, 3)
        Points in one frame (e.g. both lifted to the world), metres.
    X_init : ndarray of shape (4, 4), optional
        Starting transform; by default the translation taking the source centroid onto the
        target centroid.
    n_yaw : int
        Number of yaw hypotheses (1 = plain ICP from ``X_init``).
    axis : array_like of shape (3,)
        Yaw axis in the source frame: the table normal (world z by default).
    trim : float
        Share of closest pairs fitted and scored each iteration (trimmed ICP).
    coarse_points, coarse_iterations : int
        Subsample size and iterations of the stage that runs all hypotheses together.
    max_points, max_iterations : int
        Subsample size and iteration cap of the refinement of the winner; the target is
        subsampled to ``2 * max_points``.
    tolerance : float
        Stop when the trimmed RMS changes by less than this, metres.
    rng : int or numpy.random.Generator
        Seed for the subsamples.
    prior : ndarray of shape (4, 4), optional
        A transform to stay near: of the hypotheses whose coarse RMS is within ``prefer_m`` of
        the best, the one whose rotation is nearest the prior's wins. A symmetric object (the
        lego's four-fold studs) fits equally well at several yaws; without a preference the
        winner flips between them from one capture to the next.
    prefer_m : float
        That tolerance, metres (0: the lowest RMS wins, as without a prior).

    Returns
    -------
    ICPResult
        Falsy, with a message, for fewer than 3 points on either side or non-finite points.
    """
    source = np.asarray(source, float).reshape(-1, 3)
    target = np.asarray(target, float).reshape(-1, 3)
    fail = None
    if len(source) < 3 or len(target) < 3:
        fail = (f"ICP needs at least 3 points a side, got {len(source)} source and {len(target)} "
                "target points; is the object in the foreground mask?")
    elif not (np.isfinite(source).all() and np.isfinite(target).all()):
        fail = "non-finite points: drop invalid depth before ICP"
    if fail:
        return ICPResult(np.eye(4), float("inf"), 0, 0, 0.0, np.zeros(0), False, fail)
    rng = np.random.default_rng(rng)

    def subsample(p, n):
        return p if len(p) <= n else p[rng.choice(len(p), n, replace=False)]

    tree = NearestPoints(subsample(target, 2 * max_points))
    c_s = source.mean(axis=0)
    if X_init is None:
        X_init = np.eye(4)
        X_init[:3, 3] = target.mean(axis=0) - c_s
    X_init = np.asarray(X_init, float)
    yaws = 2 * np.pi * np.arange(n_yaw) / n_yaw
    R0, t0 = _fan_start(X_init, c_s, yaws, axis)

    R, t, coarse_rms, _, _ = _iterate(tree,
                                      subsample(source, coarse_points), R0, t0,
                                      coarse_iterations, trim, tolerance)
    best = int(np.argmin(coarse_rms))
    if prior is not None and n_yaw > 1 and prefer_m > 0:
        near = np.flatnonzero(coarse_rms <= coarse_rms[best] + prefer_m)
        # rotation angle between each near-best hypothesis and the prior: trace(R_prior^T R_k)
        cos = (np.einsum("ij,kij->k", np.asarray(prior, float)[:3, :3], R[near]) - 1.0) / 2.0
        best = int(near[np.argmax(cos)])
    R, t, rms, its, converged = _iterate(tree, subsample(source, max_points), R[best:best + 1],
                                         t[best:best + 1], max_iterations, trim, tolerance)
    X = np.eye(4)
    X[:3, :3], X[:3, 3] = R[0], t[0]
    return ICPResult(X, float(rms[0]), its, best, float(yaws[best]), coarse_rms, converged)


def yaw_fan(source: np.ndarray, target: np.ndarray, X_init: np.ndarray, n_yaw: int = 12,
            trim: float = 0.9, points: int = 100, iterations: int = 5, rng=0):
    """Every hypothesis of :func:`icp`'s coarse stage, not only the best: ``X_init`` turned by
    ``2 pi k / n_yaw`` about world z through the source centroid, each refined together.

    Parameters
    ----------
    source, target : ndarray of shape (N, 3) and (M, 3)
        Points in one frame, metres (at least 3 a side).
    X_init : ndarray of shape (4, 4)
        Hypothesis 0.
    n_yaw, trim, points, iterations, rng
        As :func:`icp`'s ``n_yaw``, ``trim``, ``coarse_points``, ``coarse_iterations``, ``rng``.

    Returns
    -------
    X : ndarray of shape (n_yaw, 4, 4)
    rms : ndarray of shape (n_yaw,)
        Trimmed RMS of each, metres.
    """
    source = np.asarray(source, float).reshape(-1, 3)
    target = np.asarray(target, float).reshape(-1, 3)
    rng = np.random.default_rng(rng)
    sub = source if len(source) <= points else source[rng.choice(len(source), points, replace=False)]
    cap = 10 * points  # the target, subsampled as icp's tree is
    tgt = target if len(target) <= cap else target[rng.choice(len(target), cap, replace=False)]
    R0, t0 = _fan_start(np.asarray(X_init, float), source.mean(axis=0),
                        2 * np.pi * np.arange(n_yaw) / n_yaw, (0.0, 0.0, 1.0))
    R, t, rms, _, _ = _iterate(NearestPoints(tgt), sub, R0, t0, iterations, trim, 1e-6)
    X = np.tile(np.eye(4), (n_yaw, 1, 1))
    X[:, :3, :3], X[:, :3, 3] = R, t
    return X, rms
