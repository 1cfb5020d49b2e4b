"""Rigid alignment of matched 3-D points: the thesis's modified Kabsch-Umeyama (3.8, Algorithm 1),
the standard Umeyama (1991) for comparison, and RANSAC around either.

Points are rows: ``P`` and ``Q`` are ndarrays of shape (N, 3), metres, and point ``p_i`` matches
``q_i``. Every solver returns an :class:`Alignment`; a failed estimate is a falsy ``Alignment``
whose ``message`` says what went wrong and what to do, with ``R = I`` and ``t = 0`` ("do not
move"), never NaN.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Alignment:
    """A rotation and translation relating two matched point sets, ``P ~ Q`` moved.

    Attributes
    ----------
    R : ndarray of shape (3, 3)
        Rotation (det +1) that turns ``Q`` onto ``P``.
    t : ndarray of shape (3,)
        Translation, metres. Its meaning depends on ``method``: for ``"modified"`` (Algorithm 1)
        it is the centroid difference ``p_bar - q_bar``, the rotation being applied about the
        point set's own centroid; for ``"umeyama"`` it is ``p_bar - c R q_bar``, the rotation
        being applied about the origin.
    p_bar, q_bar : ndarray of shape (3,)
        (Weighted) centroids of the inliers of ``P`` and ``Q``.
    scale : float
        Umeyama's ``c``; 1 unless ``with_scale`` was asked for.
    inliers : ndarray of bool, shape (N,)
        Pairs used in the final fit (all valid pairs unless RANSAC dropped some).
    rms : float
        Root mean square of ``|p_i - (c R (q_i - q_bar) + p_bar)|`` over the inliers, metres;
        ``inf`` on failure.
    n : int
        Number of pairs used.
    message : str
        Empty on success; otherwise what failed and what to do.
    method : str
        ``"modified"``, ``"umeyama"`` or ``"ransac+<solver>"``.
    """

    R: np.ndarray
    t: np.ndarray
    p_bar: np.ndarray
    q_bar: np.ndarray
    scale: float
    inliers: np.ndarray
    rms: float
    n: int
    message: str
    method: str

    def __bool__(self) -> bool:
        return not self.message

    def as_matrix(self) -> np.ndarray:
        """The homogeneous transform ``X_PQ`` of shape (4, 4) that maps points of Q onto P.

        Its translation column is ``p_bar - c R q_bar``, for either method: applying
        ``(R, t)`` of the modified algorithm *about the centroid* ``q_bar`` is the same motion
        as this matrix applied about the origin.
        """
        X = np.eye(4)
        X[:3, :3] = self.scale * self.R
        X[:3, 3] = self.p_bar - self.scale * self.R @ self.q_bar
        return X

    def apply(self, q: np.ndarray) -> np.ndarray:
        """Map points of shape (M, 3) from Q's frame onto P's: ``c R (q - q_bar) + p_bar``."""
        q = np.asarray(q, float).reshape(-1, 3)
        return self.scale * (q - self.q_bar) @ self.R.T + self.p_bar


def _failure(message: str, n_total: int, n: int, method: str) -> Alignment:
    z = np.zeros(3)
    return Alignment(np.eye(3), z, z, z, 1.0, np.zeros(n_total, bool), float("inf"), n, message, method)


def _check(P, Q, weights, method, rank_tol):
    """Validate inputs; return (P, Q, w, valid, failure-or-None)."""
    P = np.asarray(P, dtype=float)
    Q = np.asarray(Q, dtype=float)
    if P.ndim != 2 or Q.ndim != 2 or P.shape[1:] != (3,) or Q.shape[1:] != (3,) or len(P) != len(Q):
        n = len(P) if P.ndim >= 1 else 0
        return None, None, None, None, _failure(
            f"shape mismatch: P is {P.shape} and Q is {Q.shape}; both must be (N, 3) with the same "
            "N, row i of P matching row i of Q", n, 0, method)
    n_total = len(P)
    if weights is None:
        w = np.ones(n_total)
    else:
        w = np.asarray(weights, dtype=float).reshape(-1)
        if len(w) != n_total:
            return None, None, None, None, _failure(
                f"shape mismatch: {len(w)} weights for {n_total} pairs", n_total, 0, method)
        if not np.all(np.isfinite(w)) or np.any(w < 0):
            return None, None, None, None, _failure(
                "weights must be finite and non-negative", n_total, 0, method)
    finite = np.isfinite(P).all(axis=1) & np.isfinite(Q).all(axis=1)
    if not finite.all():
        return None, None, None, None, _failure(
            f"non-finite values: {int((~finite).sum())} of {n_total} pairs hold NaN or inf; drop "
            "pairs with invalid depth first (litebot.lifting.lift_matches does)", n_total, 0, method)
    valid = w > 0
    n = int(valid.sum())
    if n < 3:
        return None, None, None, None, _failure(
            f"fewer than 3 pairs ({n}): a rotation needs at least 3 non-collinear matches; "
            "detect more keypoints (lower fastThreshold, raise nfeatures) or loosen the filters",
            n_total, n, method)
    for name, X in (("P", P), ("Q", Q)):
        c = np.average(X[valid], axis=0, weights=w[valid])
        s = np.linalg.svd((X[valid] - c) * np.sqrt(w[valid, None]), compute_uv=False)
        if s[0] <= 1e-12:
            return None, None, None, None, _failure(
                f"degenerate input: all points of {name} coincide; the rotation is undefined",
                n_total, n, method)
        if s[1] <= rank_tol * s[0]:
            return None, None, None, None, _failure(
                f"collinear points: the points of {name} lie on a line, so the rotation about it is "
                "undefined; use matches spread over the object", n_total, n, method)
    return P, Q, w, valid, None


def _rotation(H: np.ndarray) -> tuple:
    """Algorithm 1 lines 5-10: ``R = U S V^T`` from ``H = U Sigma V^T`` with the reflection fix."""
    U, sigma, Vt = np.linalg.svd(H)                              # line 5
    S = np.eye(3)                                                 # line 6
    if np.linalg.det(U) * np.linalg.det(Vt) < 0:                 # line 7 (== -1 up to rounding)
        S[2, 2] = -1.0                                            # line 8
    return U @ S @ Vt, sigma, S                                   # line 10


def _solve(P, Q, weights, method, with_scale, rank_tol) -> Alignment:
    P, Q, w, valid, fail = _check(P, Q, weights, method, rank_tol)
    if fail is not None:
        return fail
    Pv, Qv, wv = P[valid], Q[valid], w[valid] / w[valid].sum()
    p_bar = wv @ Pv                                               # line 2
    q_bar = wv @ Qv                                               # line 3
    Pc, Qc = Pv - p_bar, Qv - q_bar
    # Line 4 with row vectors: (p_i - p_bar)^T (q_i - q_bar) is the 3x3 outer product, so
    # H = sum w_i p_i q_i^T = Pc^T diag(w) Qc. With this orientation R = U S V^T maps q onto p;
    # the transposed H would give the inverse rotation.
    H = (Pc * wv[:, None]).T @ Qc
    R, sigma, S = _rotation(H)
    # sqrt(var_P var_Q) bounds sigma_1 (Cauchy-Schwarz): a yardstick that does not vanish with H.
    spread = np.sqrt((wv @ (Pc ** 2).sum(axis=1)) * (wv @ (Qc ** 2).sum(axis=1)))
    if sigma[1] <= rank_tol * spread:
        return _failure(
            "rank-deficient covariance: P and Q vary together along fewer than two directions, so "
            "the matches do not determine a rotation; check the matching (are these the same "
            "object?)", len(P), int(valid.sum()), method)
    scale = 1.0
    if with_scale:
        var_q = wv @ (Qc ** 2).sum(axis=1)
        scale = float((sigma * np.diag(S)).sum() / var_q)        # Umeyama (1991) eq. 42
    if method == "modified":
        t = p_bar - q_bar                                         # line 11
    else:
        t = p_bar - scale * R @ q_bar                             # Umeyama (1991) eq. 41
    resid = Pc - scale * Qc @ R.T
    rms = float(np.sqrt(wv @ (resid ** 2).sum(axis=1)))
    return Alignment(R, t, p_bar, q_bar, scale, valid, rms, int(valid.sum()), "", method)


def modified_kabsch_umeyama(P: np.ndarray, Q: np.ndarray, weights: np.ndarray | None = None,
                            rank_tol: float = 1e-9) -> Alignment:
    """The thesis's modified Kabsch-Umeyama algorithm (3.8, Algorithm 1): the rotation and
    translation that best move ``Q`` onto ``P``, with no scale and no reflection.

    Steps, by the line numbers of Algorithm 1: centroids ``p_bar``, ``q_bar`` (lines 2-3);
    covariance ``H = (1/N) sum (p_i - p_bar)^T (q_i - q_bar)`` with row vectors, i.e. the
    cross-covariance ``Pc^T Qc`` (line 4); ``U, Sigma, V^T = SVD(H)`` (line 5); ``S = I`` with
    ``S[2, 2] = -1`` when ``det(U) det(V^T) = -1``, so that R is a rotation and never a reflection,
    which no motion of the arm can produce (lines 6-9); ``R = U S V^T`` (line 10);
    ``t = p_bar - q_bar`` (line 11).

    Two modifications against Umeyama (1991): no scale ``c`` (the object cannot change size, and
    perspective makes the estimate of ``c`` unreliable), and the translation is the difference of
    the centroids rather than ``p_bar - c R q_bar``. With that ``t`` the rotation is about the
    points' centroid ``q_bar``: the full motion maps a point ``q`` to ``R (q - q_bar) + p_bar``
    (see :meth:`Alignment.apply`; :meth:`Alignment.as_matrix` gives the same motion as a matrix
    about the origin). Both forms describe one motion; only the point the rotation is about
    differs.

    How to move the hand by it. The thesis (3.8, Algorithm 2 lines 7-9) turns the end effector
    in place, about its own position ``E``, and moves it by ``t``, as if rotation and translation
    were independent steps. They are not: the motion turns the hand about the centroid
    ``q_bar``, which carries ``E`` to ``R (E - q_bar) + p_bar = E + t + (R - I)(E - q_bar)``.
    Turning in place misses by ``(R - I)(E - q_bar)``, of length ``2 sin(theta / 2)`` times
    ``E``'s distance from the vertical through ``q_bar`` for a yaw ``theta``: 6 cm for a 60 degree
    turn with the camera 6 cm off the hand, looking at the object. Only when ``R = I`` or the
    hand stands above the centroid are the two the same. LiteBot's closed loop
    (:func:`litebot.align.closed_loop`) composes instead: ``X_WE_target = X_motion X_WE_demo``
    with ``X_motion = as_matrix()``, the whole rigid motion applied to the hand's pose;
    :func:`litebot.align.thesis_loop` keeps the thesis's move, to reproduce it.

    Argument order (the end of 3.8). The function moves ``Q`` onto ``P``. It would seem natural
    to pass the demonstration points as P and the live points as Q: that says how the live points
    should move to line up with the demonstration. But the robot moves the camera, not the points,
    and the points move the opposite way in the image: it must move the end effector by ``-t`` and
    rotate it by ``R^-1 = R^T``. Swapping the inputs yields exactly that pair: with ``H`` replaced
    by ``H^T`` the SVD swaps U and V, so ``R`` becomes ``R^T``, and the centroid difference changes
    sign. LiteBot therefore passes the **live points as P and the demonstration points as Q**, and
    moves the end effector by the motion returned (about ``q_bar``, as above).

    ``U`` and ``V^T`` are orthogonal but need not be rotations: either may have determinant -1
    (the SVD's signs are arbitrary), and when ``det(U) det(V^T) = -1`` the best orthogonal map
    ``U V^T`` is a reflection. That happens with mirrored points, and readily with nearly
    coplanar ones under noise: the smallest singular value is then noise, and its sign a coin
    toss. ``S`` flips the axis of that smallest singular value (lines 6-9): ``U S V^T`` is then
    the rotation that fits the points best (Umeyama 1991), the flip costing least along the axis
    the points constrain least.

    Parameters
    ----------
    P : ndarray of shape (N, 3)
        Reference points (LiteBot: live keypoints in the world frame), metres.
    Q : ndarray of shape (N, 3)
        Points to move (LiteBot: the matching demonstration keypoints), metres.
    weights : ndarray of shape (N,), optional
        Non-negative weight of each pair (weighted Kabsch); zero-weight pairs are ignored.
    rank_tol : float
        Relative size below which a singular value counts as zero (collinearity, rank tests).

    Returns
    -------
    Alignment
        Falsy, with a message, for fewer than 3 pairs, non-finite values, shape mismatch,
        coincident or collinear points, or a rank-deficient covariance.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> Q = rng.normal(size=(10, 3))
    >>> c, s = np.cos(0.3), np.sin(0.3)
    >>> R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    >>> P = (Q - Q.mean(0)) @ R.T + Q.mean(0) + [0.1, 0.0, 0.0]
    >>> a = modified_kabsch_umeyama(P, Q)
    >>> bool(a), np.allclose(a.R, R), np.allclose(a.t, [0.1, 0, 0])
    (True, True, True)
    >>> b = modified_kabsch_umeyama(Q, P)  # swapped: (R^T, -t)
    >>> np.allclose(b.R, R.T), np.allclose(b.t, -a.t)
    (True, True)
    >>> modified_kabsch_umeyama(P[:2], Q[:2]).message[:22]
    'fewer than 3 pairs (2)'
    """
    return _solve(P, Q, weights, "modified", False, rank_tol)


def umeyama(P: np.ndarray, Q: np.ndarray, with_scale: bool = False,
            weights: np.ndarray | None = None, rank_tol: float = 1e-9) -> Alignment:
    """Umeyama's (1991) least-squares similarity: ``P ~ c R Q + t`` with ``t = p_bar - c R q_bar``.

    The same rotation as :func:`modified_kabsch_umeyama`; the translation is the one of a rotation
    about the origin, and ``c`` is estimated when ``with_scale`` (eq. 42:
    ``c = trace(Sigma S) / var(Q)``), for comparison with the thesis's choices (3.8).

    Parameters
    ----------
    P, Q : ndarray of shape (N, 3)
        Matched points, metres.
    with_scale : bool
        Estimate the scale ``c``; otherwise ``c = 1``.
    weights : ndarray of shape (N,), optional
    rank_tol : float

    Returns
    -------
    Alignment
        ``t`` is ``p_bar - c R q_bar``, so ``P ~ c Q R^T + t`` row-wise.
    """
    return _solve(P, Q, weights, "umeyama", with_scale, rank_tol)


def _batched_rotations(P3: np.ndarray, Q3: np.ndarray) -> tuple:
    """Kabsch on a stack of minimal samples: P3, Q3 of shape (K, 3, 3) -> R (K, 3, 3), p_bar, q_bar."""
    p_bar = P3.mean(axis=1)
    q_bar = Q3.mean(axis=1)
    H = np.einsum("kni,knj->kij", P3 - p_bar[:, None], Q3 - q_bar[:, None])
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(U) * np.linalg.det(Vt))
    d[d == 0] = 1.0
    U[:, :, 2] *= d[:, None]  # U S with S = diag(1, 1, d): Algorithm 1 lines 6-9
    return U @ Vt, p_bar, q_bar


def ransac_kabsch(P: np.ndarray, Q: np.ndarray, inlier_distance_m: float = 0.005,
                  iterations: int = 200, rng=0, solver: str = "modified",
                  weights: np.ndarray | None = None, rank_tol: float = 1e-9,
                  score_points: int = 500, confidence: float | None = None,
                  chunk: int = 25) -> Alignment:
    """RANSAC over minimal 3-pair samples, then a refit on the inliers with ``solver``.

    Each of ``iterations`` random triples gives a rotation about its centroids (all at once, as a
    stack of 3x3 SVDs); a pair is an inlier of a hypothesis when ``|p - (R (q - q_bar) + p_bar)|``
    is below ``inlier_distance_m``. The hypothesis with the most inliers (counted on a subset of
    ``score_points`` pairs) wins, the solver is refitted on its inliers, and the inliers are
    re-counted under the refit. With an inlier share
    ``s`` the chance that no triple is clean is ``(1 - s^3)^iterations``: 200 iterations leave
    ``1e-21`` at ``s = 0.6`` and ``3e-12`` at ``s = 0.5``.

    Parameters
    ----------
    P, Q : ndarray of shape (N, 3)
        Matched points, metres (P reference, Q moved; see :func:`modified_kabsch_umeyama`).
    inlier_distance_m : float
        Inlier radius, metres.
    iterations : int
        Number of random triples at most (see ``confidence`` for stopping earlier). When the
        valid pairs make no more distinct triples than this (up to 11 pairs at 200), each
        triple is tried once instead.
    rng : int or numpy.random.Generator
        Seed or generator, for reproducible samples.
    solver : {"modified", "umeyama"}
        The refit; decides the meaning of ``t`` as in :class:`Alignment`.
    weights : ndarray of shape (N,), optional
        Used in the refit (weighted Kabsch).
    score_points : int
        Hypotheses are ranked on a random subset of this many pairs; the winner's inliers are
        then counted on all pairs.
    confidence : float, optional
        Stop drawing early (adaptive RANSAC): the triples are scored ``chunk`` at a time, and
        once the best so far holds a share ``s`` of the scored pairs, the loop ends when
        ``(1 - s^3)^k <= 1 - confidence`` after ``k`` triples, the chance that none of them
        was clean had ``s`` been the true inlier share. At ``s = 0.8`` and ``1 - 1e-6``, 25
        triples do. None scores all ``iterations`` (the same triples, so the same answer
        whenever the winner is among the first ones scored).
    chunk : int
        Triples scored at a time with ``confidence``.

    Returns
    -------
    Alignment
        ``method`` is ``"ransac+<solver>"`` and ``inliers`` the final inlier mask; falsy with a
        message when the input is degenerate or fewer than 3 inliers are found.
    """
    if solver not in ("modified", "umeyama"):
        raise ValueError(f"solver must be 'modified' or 'umeyama', got {solver!r}")
    method = f"ransac+{solver}"
    P, Q, w, valid, fail = _check(P, Q, weights, method, rank_tol)
    if fail is not None:
        return fail
    rng = np.random.default_rng(rng)
    idx = np.flatnonzero(valid)
    n = len(idx)
    if math.comb(n, 3) <= iterations:
        # no more distinct triples than draws: try each once (fewer hypotheses, none missed)
        samples = idx[np.array(list(itertools.combinations(range(n), 3)))]
    else:
        samples = _distinct_triples(rng, idx, iterations)
    Pv, Qv = P[idx], Q[idx]
    # Hypotheses are ranked on at most `score_points` pairs (a random subset), which is plenty to
    # tell a clean triple from a contaminated one; the winner's inliers are then counted on all.
    sub = rng.choice(n, score_points, replace=False) if n > score_points else np.arange(n)
    R, c = _best_triple(Pv[sub], Qv[sub], P[samples], Q[samples], inlier_distance_m,
                        confidence, chunk if confidence is not None else len(samples))
    best = ((Qv @ R.T + c - Pv) ** 2).sum(axis=1) < inlier_distance_m ** 2
    best_count = int(best.sum())
    if best_count < 3:
        return _failure(f"RANSAC found only {best_count} inliers within {inlier_distance_m} m; "
                        "raise inlier_distance_m or check the matches", len(P), n, method)
    mask = np.zeros(len(P), bool)
    mask[idx[best]] = True
    for _ in range(2):  # refit, re-count, refit once more on the grown set
        wk = np.where(mask, w, 0.0)
        fit = _solve(P, Q, wk, solver, False, rank_tol)
        if not fit:
            return _failure(f"refit on {int(mask.sum())} RANSAC inliers failed: {fit.message}",
                            len(P), int(mask.sum()), method)
        d2 = ((P - fit.apply(Q)) ** 2).sum(axis=1)
        new = valid & (d2 < inlier_distance_m ** 2)
        if new.sum() < 3 or np.array_equal(new, mask):
            break
        mask = new
    return Alignment(fit.R, fit.t, fit.p_bar, fit.q_bar, fit.scale, fit.inliers, fit.rms,
                     fit.n, "", method)


def _best_triple(Ps, Qs, P3, Q3, inlier_distance_m, confidence, chunk) -> tuple:
    """The rotation and offset ``(R (3, 3), c (3,))`` of the triple (``P3``, ``Q3``, shape
    (K, 3, 3)) whose ``p = R q + c`` holds the most of the pairs ``Ps``, ``Qs`` within
    ``inlier_distance_m``, the first on ties; triples are scored ``chunk`` at a time, and with
    a ``confidence`` no more are scored once enough have been (see :func:`ransac_kabsch`)."""
    best_count, best = -1, None
    for start in range(0, len(P3), chunk):
        R, p_bar, q_bar = _batched_rotations(P3[start:start + chunk], Q3[start:start + chunk])
        # Hypothesis k predicts p = R_k q + c_k with c_k = p_bar_k - R_k q_bar_k. Coordinate by
        # coordinate, all hypotheses of a chunk are one (N, 3) x (3, k) product.
        c = p_bar - np.einsum("kij,kj->ki", R, q_bar)
        d2 = np.zeros((len(Ps), len(R)))
        for axis in range(3):
            e = Qs @ R[:, axis, :].T + (c[:, axis] - Ps[:, axis:axis + 1])
            d2 += e * e
        counts = (d2 < inlier_distance_m ** 2).sum(axis=0)
        k = int(np.argmax(counts))
        if counts[k] > best_count:
            best_count, best = int(counts[k]), (R[k], c[k])
        if confidence is not None:
            clean = (best_count / len(Ps)) ** 3  # the chance that a triple is all inliers
            done = start + len(R)
            if clean >= 1.0 or (clean > 0.0 and done * np.log1p(-clean) <= np.log1p(-confidence)):
                break
    return best


def _distinct_triples(rng, idx: np.ndarray, k: int) -> np.ndarray:
    """``k`` triples of three distinct entries of ``idx`` (``len(idx) >= 3``), shape (k, 3)."""
    n = len(idx)
    a = rng.integers(0, n, k)
    b = (a + rng.integers(1, n, k)) % n
    c = rng.integers(0, n - 2, k)
    # map c into the n - 2 indices different from a and b
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    c = c + (c >= lo)
    c = c + (c >= hi)
    return idx[np.stack([a, b, c], axis=1)]
