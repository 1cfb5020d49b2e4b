"""Sensitivity of the modified Kabsch-Umeyama algorithm to noise (thesis 4.1), vectorised.

Two experiments run on exact correspondences (``litebot.sim.groundtruth`` makes them; the thesis
marked 4-22 keypoints by hand):

- **coordinate noise** (4.1.1): a uniform random 3-D direction (the equal-area method,
  :func:`litebot.rotations.random_unit_vector`) times a magnitude drawn from the bin
  ``[x - w/2, x + w/2)`` is added to each world point after lifting; the bin at ``x = 0`` adds
  nothing;
- **pixel noise** (4.1.2): a uniform random 2-D direction times a magnitude from the same kind of
  bin is added to each pixel before it is lifted with the depth image, so a pixel that slides off
  the object takes the depth of whatever lies behind it (thesis Figure 4.4).

For each noise level, every run solves Algorithm 1 with LiteBot's argument order (3.8: live
points as ``P``, demonstration points as ``Q``) and is scored against the true motion: translation
error in metres (``t = p_bar - q_bar``, compared with the centroid difference of the same exact
points) and the geodesic rotation error in degrees (as :func:`litebot.metrics.rotation_error`).
All runs of a level are one stack of 3x3 SVDs. :func:`slopes_by_keypoints` fits the error against
the noise and asks the thesis's question: does the slope fall as keypoints are added?

numpy only: the correspondences come in as arrays.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional, Sequence

import numpy as np

from litebot.rotations import matrix_angle_between, random_unit_vector
from litebot.tutorial import pick

#: Coordinate noise levels of Figure 4.1, metres, and the bin width (4.1.1: "within a range of
#: 0.001 meters").
COORDINATE_LEVELS_M = np.linspace(0.0, 0.2, 11)
COORDINATE_BIN_M = 0.001
#: Pixel noise levels of Figure 4.3, in pixels of a 1024-pixel-wide image, and the bin width.
PIXEL_LEVELS_PX = np.linspace(0.0, 100.0, 11)
PIXEL_BIN_PX = 10.0
REFERENCE_WIDTH_PX = 1024
#: Keypoint counts for the error-against-keypoints study; the thesis's hand marking spans 4-22.
KEYPOINT_COUNTS = (4, 8, 16, 32, 64, 128)


def default_runs(full: int = 1000, fast: int = 50) -> int:
    """Runs per noise level: 1,000 as in 4.1.2, or ``fast`` under ``LITEBOT_FAST``."""
    return pick(full, fast)


# -- noise ---------------------------------------------------------------------------------------
def magnitude_bin(level: float, width: float) -> tuple:
    """The half-open interval ``[x - w/2, x + w/2)`` a level's magnitudes are drawn from (4.1.1),
    cut at 0; ``(0, 0)`` for ``level = 0`` (the noise-free point).

    Examples
    --------
    >>> magnitude_bin(0.02, 0.001), magnitude_bin(0.0, 0.001)
    ((0.0195, 0.0205), (0.0, 0.0))
    """
    if level < 0 or width < 0:
        raise ValueError(f"noise level and bin width must be >= 0, got {level} and {width}")
    if level == 0:
        return (0.0, 0.0)
    return (max(0.0, level - width / 2.0), level + width / 2.0)


def sample_magnitudes(rng, level: float, width: float, size) -> np.ndarray:
    """Magnitudes uniform in :func:`magnitude_bin`; exactly zero at level 0."""
    lo, hi = magnitude_bin(level, width)
    if hi == 0.0:
        return np.zeros(size)
    return rng.uniform(lo, hi, size)


def coordinate_noise(rng, level: float, width: float, size) -> np.ndarray:
    """3-D noise vectors of shape (size..., 3): equal-area unit direction times a binned magnitude."""
    return random_unit_vector(rng, size) * sample_magnitudes(rng, level, width, size)[..., None]


def pixel_noise(rng, level: float, width: float, size) -> np.ndarray:
    """2-D noise vectors of shape (size..., 2): uniform direction on the circle times a magnitude."""
    phi = rng.uniform(0.0, 2.0 * np.pi, size)
    m = sample_magnitudes(rng, level, width, size)
    return np.stack([np.cos(phi), np.sin(phi)], axis=-1) * m[..., None]


# -- the solver, batched -------------------------------------------------------------------------
def kabsch_batch(P: np.ndarray, Q: np.ndarray, weights: Optional[np.ndarray] = None):
    """Algorithm 1 on a batch: B problems of N pairs each, all at once.

    Parameters
    ----------
    P, Q : ndarray of shape (B, N, 3)
        Reference and moved points (LiteBot: live, demonstration), metres.
    weights : ndarray of shape (B, N), optional
        Non-negative weights; 0 drops a pair (e.g. a pixel pushed off the image).

    Returns
    -------
    R : ndarray of shape (B, 3, 3)
        ``U S V^T`` with the reflection fix (lines 5-10).
    t : ndarray of shape (B, 3)
        ``p_bar - q_bar`` (line 11).
    ok : ndarray of bool, shape (B,)
        False where fewer than 3 pairs have weight; there ``R = I`` and ``t = 0``, the "do not
        move" of :class:`litebot.kabsch.Alignment`'s failures.
    """
    P = np.asarray(P, float)
    Q = np.asarray(Q, float)
    w = np.ones(P.shape[:2]) if weights is None else np.asarray(weights, float)
    ok = (w > 0).sum(axis=1) >= 3
    total = w.sum(axis=1, keepdims=True)
    wn = w / np.where(total > 0, total, 1.0)
    p_bar = (wn[:, None] @ P)[:, 0]                                 # line 2
    q_bar = (wn[:, None] @ Q)[:, 0]                                 # line 3
    # line 4 with row vectors: H = sum_i w_i (p_i - p_bar)(q_i - q_bar)^T, as litebot.kabsch
    H = np.swapaxes((P - p_bar[:, None]) * wn[..., None], 1, 2) @ (Q - q_bar[:, None])
    U, _, Vt = np.linalg.svd(H)                                     # line 5
    d = np.where(np.linalg.det(U) * np.linalg.det(Vt) < 0, -1.0, 1.0)  # lines 6-9
    U[:, :, 2] *= d[:, None]
    R = U @ Vt                                                      # line 10
    t = p_bar - q_bar                                               # line 11
    R[~ok] = np.eye(3)
    t[~ok] = 0.0
    return R, t, ok


def rotation_errors_deg(R_est: np.ndarray, R_true: np.ndarray) -> np.ndarray:
    """Geodesic angles of (B, 3, 3) estimates against one (3, 3) or (B, 3, 3) truth, degrees: the
    batched :func:`litebot.metrics.rotation_error`, both :func:`~litebot.rotations.matrix_angle_between`."""
    return np.degrees(matrix_angle_between(R_est, np.broadcast_to(R_true, np.shape(R_est))))


# -- one curve -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class NoiseCurve:
    """Mean errors of Algorithm 1 against one kind of noise, one value per level.

    Attributes
    ----------
    kind : {"coordinate", "pixel"}
    levels : ndarray of shape (L,)
        Noise levels: metres for coordinate noise, pixels of a ``REFERENCE_WIDTH_PX``-wide image
        for pixel noise.
    translation_m, rotation_deg : ndarray of shape (L,)
        Mean errors over the successful runs of each level.
    translation_sd_m, rotation_sd_deg : ndarray of shape (L,)
        Their standard deviations across runs.
    keypoints : int
        Correspondences used per run (a random subset of this size, drawn anew each run).
    runs : int
        Runs per level.
    failures : ndarray of int, shape (L,)
        Runs left with fewer than 3 usable pairs (pixel noise can push pixels off the image).
    name : str
        The object.
    """

    kind: str
    levels: np.ndarray
    translation_m: np.ndarray
    rotation_deg: np.ndarray
    translation_sd_m: np.ndarray
    rotation_sd_deg: np.ndarray
    keypoints: int
    runs: int
    failures: np.ndarray
    name: str = ""

    @property
    def translation_fit(self) -> tuple:
        """Least-squares ``(slope, intercept)`` of translation error against noise level."""
        return fit_line(self.levels, self.translation_m)

    @property
    def rotation_fit(self) -> tuple:
        """Least-squares ``(slope, intercept)`` of rotation error (degrees) against noise level."""
        return fit_line(self.levels, self.rotation_deg)


def fit_line(x: np.ndarray, y: np.ndarray) -> tuple:
    """Least-squares line ``y ~ slope x + intercept``; returns ``(slope, intercept)``.

    Examples
    --------
    >>> fit_line([0, 1, 2], [1, 3, 5])
    (2.0, 1.0)
    """
    x, y = np.asarray(x, float), np.asarray(y, float)
    A = np.stack([x, np.ones_like(x)], axis=1)
    (slope, intercept), *_ = np.linalg.lstsq(A, y, rcond=None)
    return float(round(slope, 12)), float(round(intercept, 12))


def _subsets(rng, n: int, k: Optional[int], runs: int) -> np.ndarray:
    """Index arrays of shape (runs, k): a fresh random k-subset of range(n) per run."""
    if k is None or k >= n:
        return np.broadcast_to(np.arange(n), (runs, n))
    if k < 3:
        raise ValueError(f"need at least 3 keypoints for a rotation, got k={k}")
    return np.argsort(rng.random((runs, n)), axis=1)[:, :k]


def _curve(kind, levels, solve, runs, k, name):
    L = len(levels)
    mean_t, mean_r, sd_t, sd_r = (np.zeros(L) for _ in range(4))
    fails = np.zeros(L, int)
    for i, level in enumerate(levels):
        et, er, ok = solve(level)
        fails[i] = int((~ok).sum())
        et, er = et[ok], er[ok]
        if len(et):
            mean_t[i], mean_r[i], sd_t[i], sd_r[i] = et.mean(), er.mean(), et.std(), er.std()
        else:
            mean_t[i] = mean_r[i] = sd_t[i] = sd_r[i] = np.nan
    return NoiseCurve(kind, np.asarray(levels, float), mean_t, mean_r, sd_t, sd_r, k, runs, fails,
                      name)


def _check_pairs(p_live_W, p_demo_W):
    P = np.asarray(p_live_W, float).reshape(-1, 3)
    Q = np.asarray(p_demo_W, float).reshape(-1, 3)
    if len(P) != len(Q) or len(P) < 3:
        raise ValueError(f"need N >= 3 matched points on both sides, got {len(P)} and {len(Q)}")
    return P, Q


def coordinate_noise_curve(p_live_W: np.ndarray, p_demo_W: np.ndarray, R_true: np.ndarray,
                           levels: Sequence[float] = COORDINATE_LEVELS_M,
                           width: float = COORDINATE_BIN_M, runs: Optional[int] = None,
                           keypoints: Optional[int] = None, noise_on: str = "both", rng=0,
                           name: str = "") -> NoiseCurve:
    """Thesis 4.1.1: errors against noise added to the lifted world points.

    Parameters
    ----------
    p_live_W, p_demo_W : ndarray of shape (N, 3)
        Exact matched points of the live and demonstration scenes, metres.
    R_true : ndarray of shape (3, 3)
        True demo-to-live rotation. The true translation of each run is the centroid difference
        of its exact points (Algorithm 1's convention).
    levels : sequence of float
        Noise magnitudes, metres (the centres of the bins).
    width : float
        Bin width, metres.
    runs : int, optional
        Runs per level; :func:`default_runs` by default.
    keypoints : int, optional
        Use a fresh random subset of this many pairs in every run; all N by default.
    noise_on : {"both", "live", "demo"}
        Which side gets noise (both, independently, by default).
    rng : int or numpy.random.Generator

    Returns
    -------
    NoiseCurve
    """
    P, Q = _check_pairs(p_live_W, p_demo_W)
    if noise_on not in ("both", "live", "demo"):
        raise ValueError(f"noise_on must be 'both', 'live' or 'demo', got {noise_on!r}")
    runs = default_runs() if runs is None else int(runs)
    rng = np.random.default_rng(rng)
    R_true = np.asarray(R_true, float)

    def solve(level):
        idx = _subsets(rng, len(P), keypoints, runs)
        Pk, Qk = P[idx], Q[idx]                                      # (runs, k, 3)
        t_true = Pk.mean(axis=1) - Qk.mean(axis=1)
        Pn = Pk + coordinate_noise(rng, level, width, Pk.shape[:2]) if noise_on != "demo" else Pk
        Qn = Qk + coordinate_noise(rng, level, width, Qk.shape[:2]) if noise_on != "live" else Qk
        R, t, ok = kabsch_batch(Pn, Qn)
        return np.linalg.norm(t - t_true, axis=1), rotation_errors_deg(R, R_true), ok

    return _curve("coordinate", levels, solve, runs, keypoints or len(P), name)


def _lift_batch(uv: np.ndarray, depth: np.ndarray, K: np.ndarray, X_WC: np.ndarray, far: float):
    """Lift (B, N, 2) pixels with the depth of the pixel each falls in: (B, N, 3) points and a
    (B, N) validity mask (inside the image, on a surface short of the far plane)."""
    h, w = depth.shape
    cols = np.floor(uv[..., 0]).astype(int)
    rows = np.floor(uv[..., 1]).astype(int)
    inside = (cols >= 0) & (cols < w) & (rows >= 0) & (rows < h)
    z = depth[np.clip(rows, 0, h - 1), np.clip(cols, 0, w - 1)].astype(float)
    valid = inside & np.isfinite(z) & (z > 0) & (z < far * (1.0 - 1e-3))
    z = np.where(valid, z, 1.0)
    p_C = np.stack([(uv[..., 0] - K[0, 2]) / K[0, 0] * z, (uv[..., 1] - K[1, 2]) / K[1, 1] * z, z],
                   axis=-1)
    return p_C @ X_WC[:3, :3].T + X_WC[:3, 3], valid


@dataclass(frozen=True)
class PixelScene:
    """What pixel noise needs of the two captures: depth maps, intrinsics and camera poses.

    Build it from a ``litebot.sim.groundtruth.Correspondences`` with :meth:`from_observations`
    (``PixelScene.from_observations(gt.live, gt.demo)``).
    """

    depth_live: np.ndarray
    depth_demo: np.ndarray
    K_live: np.ndarray
    K_demo: np.ndarray
    X_WC_live: np.ndarray
    X_WC_demo: np.ndarray
    far: float = 10.0

    @classmethod
    def from_observations(cls, live, demo) -> "PixelScene":
        return cls(live.depth, demo.depth, live.K, demo.K, live.X_WC, demo.X_WC, float(live.far))

    @property
    def width(self) -> int:
        return int(self.depth_live.shape[1])


def pixel_noise_curve(uv_live: np.ndarray, uv_demo: np.ndarray, scene: PixelScene,
                      p_live_W: np.ndarray, p_demo_W: np.ndarray, R_true: np.ndarray,
                      levels: Sequence[float] = PIXEL_LEVELS_PX, width: float = PIXEL_BIN_PX,
                      runs: Optional[int] = None, keypoints: Optional[int] = None,
                      noise_on: str = "both", reference_width: int = REFERENCE_WIDTH_PX, rng=0,
                      name: str = "") -> NoiseCurve:
    """Thesis 4.1.2: errors against noise added to the pixels before lifting.

    Parameters
    ----------
    uv_live, uv_demo : ndarray of shape (N, 2)
        Exact matched pixels (continuous coordinates, centres at +0.5).
    scene : PixelScene
        The depth maps and cameras the noisy pixels are lifted with.
    p_live_W, p_demo_W : ndarray of shape (N, 3)
        The exact points, for the true translation (centroid difference of each run's subset).
    R_true : ndarray of shape (3, 3)
    levels, width : pixels of a ``reference_width``-pixel-wide image
        Scaled to the captures' width, so a figure made from small fast images reads like the
        thesis's 1024-pixel one.
    runs, keypoints, noise_on, rng
        As in :func:`coordinate_noise_curve`.

    Returns
    -------
    NoiseCurve
        ``levels`` as given (reference pixels). Pairs whose noisy pixel leaves the image or lands on
        the background are dropped from their run.
    """
    uv_l = np.asarray(uv_live, float).reshape(-1, 2)
    uv_d = np.asarray(uv_demo, float).reshape(-1, 2)
    P, Q = _check_pairs(p_live_W, p_demo_W)
    if not (len(uv_l) == len(uv_d) == len(P)):
        raise ValueError("uv_live, uv_demo, p_live_W and p_demo_W must have one row per pair")
    if noise_on not in ("both", "live", "demo"):
        raise ValueError(f"noise_on must be 'both', 'live' or 'demo', got {noise_on!r}")
    runs = default_runs() if runs is None else int(runs)
    rng = np.random.default_rng(rng)
    scale = scene.width / float(reference_width)
    R_true = np.asarray(R_true, float)

    def solve(level):
        idx = _subsets(rng, len(P), keypoints, runs)
        t_true = P[idx].mean(axis=1) - Q[idx].mean(axis=1)
        ul, ud = uv_l[idx], uv_d[idx]
        if noise_on != "demo":
            ul = ul + scale * pixel_noise(rng, level, width, ul.shape[:2])
        if noise_on != "live":
            ud = ud + scale * pixel_noise(rng, level, width, ud.shape[:2])
        Pn, vl = _lift_batch(ul, scene.depth_live, scene.K_live, scene.X_WC_live, scene.far)
        Qn, vd = _lift_batch(ud, scene.depth_demo, scene.K_demo, scene.X_WC_demo, scene.far)
        R, t, ok = kabsch_batch(Pn, Qn, weights=(vl & vd).astype(float))
        return np.linalg.norm(t - t_true, axis=1), rotation_errors_deg(R, R_true), ok

    return _curve("pixel", levels, solve, runs, keypoints or len(P), name)


def noise_curve(gt, kind: str = "coordinate", **kwargs) -> NoiseCurve:
    """Either curve straight from a ``litebot.sim.groundtruth.Correspondences`` (duck-typed)."""
    if kind == "coordinate":
        return coordinate_noise_curve(gt.p_live_W, gt.p_demo_W, gt.R, name=gt.name, **kwargs)
    if kind == "pixel":
        scene = PixelScene.from_observations(gt.live, gt.demo)
        return pixel_noise_curve(gt.uv_live, gt.uv_demo, scene, gt.p_live_W, gt.p_demo_W, gt.R,
                                 name=gt.name, **kwargs)
    raise ValueError(f"kind must be 'coordinate' or 'pixel', got {kind!r}")


# -- slopes against keypoint count ---------------------------------------------------------------
@dataclass(frozen=True)
class SlopeTable:
    """Slopes of error against noise for several keypoint counts (the thesis's 4.1.1 claim).

    Attributes
    ----------
    keypoints : ndarray of int, shape (K,)
    slopes : ndarray of shape (K,)
        Least-squares slope per count (metres per unit noise for translation, degrees per unit
        noise for rotation).
    intercepts : ndarray of shape (K,)
    metric : {"translation", "rotation"}
    decreasing : bool
        Every slope is below the one for fewer keypoints.
    exponent : float
        ``a`` of the log-log fit ``slope ~ k^a``: -1 would be the thesis's "inversely
        proportional"; averaging independent noise predicts -1/2 for translation.
    curves : list of NoiseCurve
    """

    keypoints: np.ndarray
    slopes: np.ndarray
    intercepts: np.ndarray
    metric: str
    decreasing: bool
    exponent: float
    curves: list = field(default_factory=list, repr=False)


def slope_table(keypoints: Sequence[int], slopes: Sequence[float], metric: str = "translation",
                intercepts: Optional[Sequence[float]] = None, curves=()) -> SlopeTable:
    """Order slopes by keypoint count, test that they fall, and fit ``slope ~ k^a``.

    Examples
    --------
    >>> s = slope_table([4, 16, 64], [0.5, 0.25, 0.125])
    >>> s.decreasing, round(s.exponent, 3)
    (True, -0.5)
    """
    k = np.asarray(keypoints, float)
    s = np.asarray(slopes, float)
    order = np.argsort(k)
    k, s = k[order], s[order]
    b = np.zeros_like(s) if intercepts is None else np.asarray(intercepts, float)[order]
    decreasing = bool(len(s) > 1 and np.all(np.diff(s) < 0))
    positive = s > 0
    exponent = (fit_line(np.log(k[positive]), np.log(s[positive]))[0]
                if positive.sum() >= 2 else float("nan"))
    return SlopeTable(k.astype(int), s, b, metric, decreasing, exponent,
                      [curves[i] for i in order] if len(curves) else [])


def slopes_by_keypoints(curves: Sequence[NoiseCurve], metric: str = "translation",
                        max_level: Optional[float] = None) -> SlopeTable:
    """The slope of each curve against its keypoint count.

    Parameters
    ----------
    curves : sequence of NoiseCurve
        One per keypoint count (same object and kind of noise).
    metric : {"translation", "rotation"}
    max_level : float, optional
        Fit only levels up to this: rotation errors saturate (4.1.1: they "plateau"), so their
        slope means something only on the rising part.
    """
    if metric not in ("translation", "rotation"):
        raise ValueError(f"metric must be 'translation' or 'rotation', got {metric!r}")
    slopes, intercepts = [], []
    for c in curves:
        y = c.translation_m if metric == "translation" else c.rotation_deg
        keep = np.ones(len(c.levels), bool) if max_level is None else c.levels <= max_level
        s, b = fit_line(c.levels[keep], y[keep])
        slopes.append(s)
        intercepts.append(b)
    return slope_table([c.keypoints for c in curves], slopes, metric, intercepts, list(curves))


def keypoint_study(gt, kind: str = "coordinate", keypoints: Sequence[int] = KEYPOINT_COUNTS,
                   metric: str = "translation", max_level: Optional[float] = None,
                   **kwargs) -> SlopeTable:
    """Curves for several keypoint counts of one object, and their slopes (:class:`SlopeTable`).

    Counts above the number of correspondences are skipped.
    """
    ks = [k for k in keypoints if k <= gt.count]
    curves = [noise_curve(gt, kind, keypoints=k, rng=i, **kwargs) for i, k in enumerate(ks)]
    return slopes_by_keypoints(curves, metric, max_level)
