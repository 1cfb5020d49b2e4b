"""Foreground from depth alone: fit the dominant plane (the table) and keep what stands on it.

A stand-in for the segmentation map of thesis 5.2 that a real RGB-D camera can also provide: the
mask can restrict keypoint detection (``detect(image, mask=fg.mask)``) or serve as a label map
for :func:`litebot.matching.segmentation_filter`.

The plane is fitted by RANSAC on a random subsample of the valid pixels (seeded, a bounded number
of hypotheses, all evaluated at once), refined by least squares on its inliers, and then every
pixel is classified by its height above the plane, computed straight from the depth map without
building the (H, W, 3) point cloud.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import cv2
import numpy as np

from litebot.camera import valid_depth
from litebot.lifting import DepthError, check_depth


@dataclass(frozen=True)
class Foreground:
    """Pixels standing above the dominant plane.

    Attributes
    ----------
    mask : ndarray of bool, shape (H, W)
        True where the surface lies more than ``margin`` above the plane, on the camera's side.
    normal : ndarray of shape (3,)
        Unit normal of the plane in the camera frame, pointing towards the camera.
    offset : float
        ``d`` in ``normal . p_C + d = 0``, metres; ``d > 0`` is the camera's height above the plane.
    inlier_share : float
        Share of the valid pixels within ``inlier_distance`` of the plane.
    height : ndarray of shape (H, W), float32
        Signed height of each pixel's surface above the plane, metres (NaN where depth is invalid).
    seconds : float
        Wall time.
    message : str
        Why it failed, when it did.

    Falsy when no plane was found.
    """

    mask: np.ndarray
    normal: np.ndarray
    offset: float
    inlier_share: float
    height: np.ndarray
    seconds: float
    message: str = ""

    def __bool__(self) -> bool:
        return not self.message


def _fail(shape, start, message) -> Foreground:
    return Foreground(np.zeros(shape, bool), np.array([0.0, 0.0, -1.0]), 0.0, 0.0,
                      np.full(shape, np.nan, np.float32), time.perf_counter() - start, message)


def foreground_from_depth(depth: np.ndarray, K: np.ndarray, far: float = 10.0,
                          margin: float = 0.005, inlier_distance: float = 0.003,
                          iterations: int = 64, sample: int = 2000, min_inlier_share: float = 0.1,
                          min_part_px: int = 16, rng=0) -> Foreground:
    """Mask of what stands more than ``margin`` above the dominant plane of a depth map.

    Parameters
    ----------
    depth : ndarray of shape (H, W), float
        Metric depth, metres along the optical axis.
    K : ndarray of shape (3, 3)
        Intrinsics.
    far : float
        Far plane, metres; depths at it are background.
    margin : float
        Height above the plane a pixel needs to count as foreground, metres (default 5 mm).
    inlier_distance : float
        RANSAC inlier distance to the plane, metres.
    iterations : int
        Number of plane hypotheses (bounded, evaluated at once).
    sample : int
        Number of valid pixels the plane is fitted on.
    min_inlier_share : float
        A plane holding fewer of the valid pixels than this is not "dominant": the result fails.
    min_part_px : int
        Connected parts of the mask smaller than this many pixels are dropped: depth noise
        lifts scattered table pixels above the margin (2 mm of it, a few hundredths of the
        table), and specks between two objects would join them into one cluster downstream.
        0 keeps every pixel.
    rng : int or numpy.random.Generator
        Seed for the subsample and the hypotheses.

    Returns
    -------
    Foreground
        Falsy, with a message, when every pixel is background or no dominant plane exists.

    Raises
    ------
    DepthError
        Depth that is not a float (H, W) array, or K not (3, 3).

    Examples
    --------
    >>> from litebot.camera import intrinsics
    >>> K = intrinsics(64, 64, 60.0)
    >>> depth = np.full((64, 64), 0.8, np.float32)
    >>> depth[20:40, 20:40] = 0.75                       # a 5 cm box on a table facing the camera
    >>> fg = foreground_from_depth(depth, K)
    >>> bool(fg), int(fg.mask.sum()), fg.normal.round(3).tolist()
    (True, 400, [-0.0, -0.0, -1.0])
    """
    start = time.perf_counter()
    depth = check_depth(depth)
    if np.shape(K) != (3, 3):
        raise DepthError(f"K must be a (3, 3) intrinsic matrix, got shape {np.shape(K)}")
    K = np.asarray(K, float)
    rng = np.random.default_rng(rng)
    h, w = depth.shape
    valid = valid_depth(depth, far)
    n_valid = int(np.count_nonzero(valid))
    if n_valid < 3:
        return _fail(depth.shape, start, f"all-background depth: only {n_valid} pixels nearer than "
                     f"the far plane ({far} m); is the camera looking at the table?")

    # Per-pixel ray (x/z, y/z); a point is z * ray, so heights need no (H, W, 3) cloud.
    a = ((np.arange(w) + 0.5 - K[0, 2]) / K[0, 0]).astype(np.float32)
    b = ((np.arange(h) + 0.5 - K[1, 2]) / K[1, 1]).astype(np.float32)

    # Subsample valid pixels: draw at random, keep the valid ones (cheap when most are valid).
    draw = rng.integers(0, h * w, size=4 * sample)
    idx = draw[valid.ravel()[draw]][:sample]
    if len(idx) < min(sample, n_valid) // 2:
        idx = rng.choice(np.flatnonzero(valid), size=min(sample, n_valid), replace=False)
    rows, cols = np.divmod(idx, w)
    z = depth[rows, cols].astype(float)
    pts = np.stack([a[cols] * z, b[rows] * z, z], axis=1)

    # RANSAC: planes through random triples, all scored at once on the subsample.
    tri = pts[rng.integers(0, len(pts), size=(iterations, 3))]
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    norm = np.linalg.norm(normals, axis=1)
    good = norm > 1e-12
    if not good.any():
        return _fail(depth.shape, start, "degenerate depth: the sampled points are collinear")
    normals = normals[good] / norm[good, None]
    offsets = -np.einsum("ki,ki->k", normals, tri[good, 0])
    # one row per hypothesis (the counts are then sums along contiguous rows), in place
    dist = normals @ pts.T
    dist += offsets[:, None]
    inliers = np.abs(dist, out=dist) < inlier_distance
    best = int(np.argmax(np.count_nonzero(inliers, axis=1)))
    sel = pts[inliers[best]]

    # Least-squares refit on the inliers: the normal is the direction of least spread, the
    # eigenvector of the smallest eigenvalue of their 3 x 3 scatter (their smallest singular
    # direction, without the SVD of the whole (n, 3) array).
    centre = sel.mean(axis=0)
    spread = sel - centre
    normal = np.linalg.eigh(spread.T @ spread)[1][:, 0]
    offset = -float(normal @ centre)
    if offset < 0:  # orient towards the camera (the origin of C)
        normal, offset = -normal, -offset

    # Every full-resolution pass in float32 and in place: at 1024 x 1024 they are most of the time.
    n32 = normal.astype(np.float32)
    height = np.add.outer(b * n32[1] + n32[2], a * n32[0])             # ray . normal, (H, W)
    height *= depth
    height += np.float32(offset)
    invalid = np.logical_not(valid, out=valid)  # valid is not needed again: inverted in place
    np.copyto(height, np.float32(np.nan), where=invalid)
    with np.errstate(invalid="ignore"):
        # |h| < d as -d < h < d: the same test (the bound rounds alike either sign) without
        # a full-size float array for |h|
        near = height < inlier_distance
        near &= height > -inlier_distance
        share = float(np.count_nonzero(near) / n_valid)
        mask = height > margin
    if share < min_inlier_share:
        return _fail(depth.shape, start, f"no dominant plane: the best plane holds {share:.0%} of the "
                     f"valid pixels (< {min_inlier_share:.0%}); is the table in view?")
    if min_part_px > 1:
        _drop_small_parts(mask, min_part_px)
    return Foreground(mask, normal, offset, share, height, time.perf_counter() - start)


def _drop_small_parts(mask: np.ndarray, min_px: int) -> None:
    """Clear, in place, the 8-connected parts of ``mask`` (bool, (H, W)) smaller than
    ``min_px`` pixels. They are labelled on the mask's bounding box only, which holds all of
    them: at 512 px an object covers a few per cent of the image."""
    x, y, w, h = cv2.boundingRect(mask.view(np.uint8))
    if w == 0:
        return
    box = mask[y:y + h, x:x + w]
    _, labels, stats, _ = cv2.connectedComponentsWithStats(box.view(np.uint8), connectivity=8)
    small = stats[:, cv2.CC_STAT_AREA] < min_px
    small[0] = False  # the background
    if small[1:].any():
        box &= ~small[labels]
