"""Keypoint matching between the live and the demonstration image (thesis 3.7.2, 5.2).

Brute force matching proposes one candidate match per live keypoint; every later stage (cross
check, ratio test, GMS, the segmentation filter, the thesis's outlier filter) is a boolean mask
over those candidates, in the manner of scikit-image, so that a notebook can draw what each stage
removed. The live image is the query ("left") and the demonstration image the train ("right")
side, as in the thesis's figures (3.6).

Pixel coordinates are this package's: continuous ``uv``, pixel centres at +0.5; OpenCV's keypoint
``pt`` is ``uv - 0.5``.
"""

from __future__ import annotations

import time
from collections import OrderedDict
from dataclasses import dataclass, field, replace
from functools import lru_cache

import cv2
import numpy as np

from litebot.keypoints import Features


class DescriptorError(ValueError):
    """Descriptors that do not fit the distance (Hamming needs uint8, L2 needs float32) or differ."""


class ShapeError(ValueError):
    """Arrays of inconsistent lengths or an image size that is not (H, W[, C])."""


_NORMS = {"hamming": cv2.NORM_HAMMING, "hamming2": cv2.NORM_HAMMING2, "l2": cv2.NORM_L2}


@dataclass(frozen=True)
class Matches:
    """Candidate matches and the masks of the stages that filtered them.

    Attributes
    ----------
    query : ndarray of shape (N,), int
        Index of the live keypoint of each candidate.
    train : ndarray of shape (N,), int
        Index of the demonstration keypoint of each candidate.
    distance : ndarray of shape (N,)
        Descriptor distance (bits for Hamming, L2 norm for SIFT).
    uv_live, uv_demo : ndarray of shape (N, 2)
        The two ends of each candidate, continuous pixel coordinates.
    masks : OrderedDict of str -> ndarray of bool, shape (N,)
        Each stage's verdict on the candidates, in the order the stages ran. A stage only looks at
        the candidates the earlier stages kept, and its mask is False wherever an earlier one is.
    seconds : dict of str -> float
        Wall time of each stage (``"brute_force"`` included).
    details : dict
        Extra results of a stage for plotting, e.g. ``details["outlier"]`` is an
        :class:`OutlierResult`.
    shape_live, shape_demo : tuple of int
        ``(H, W)`` of the two images.
    message : str
        Why no match survived, when none did.

    ``len()`` counts the survivors of every stage (``len(m.query)`` the candidates); falsy when
    none survives.
    """

    query: np.ndarray
    train: np.ndarray
    distance: np.ndarray
    uv_live: np.ndarray
    uv_demo: np.ndarray
    masks: OrderedDict = field(default_factory=OrderedDict)
    seconds: dict = field(default_factory=dict)
    details: dict = field(default_factory=dict)
    shape_live: tuple = (0, 0)
    shape_demo: tuple = (0, 0)
    message: str = ""

    @property
    def final(self) -> np.ndarray:
        """Candidates that passed every stage, ndarray of bool, shape (N,)."""
        keep = np.ones(len(self.query), bool)
        for m in self.masks.values():
            keep &= m
        return keep

    @property
    def counts(self) -> OrderedDict:
        """Survivors after each stage, starting with ``"candidates"``."""
        out = OrderedDict(candidates=len(self.query))
        keep = np.ones(len(self.query), bool)
        for name, m in self.masks.items():
            keep &= m
            out[name] = int(keep.sum())
        return out

    def __len__(self) -> int:
        return int(self.final.sum())

    def __bool__(self) -> bool:
        return len(self) > 0

    def kept(self):
        """``(uv_live, uv_demo)`` of the surviving matches, each ndarray of shape (M, 2)."""
        keep = self.final
        return self.uv_live[keep], self.uv_demo[keep]

    def with_stage(self, name: str, mask: np.ndarray, seconds: float = 0.0, detail=None) -> "Matches":
        """A copy with one more stage; ``mask`` may cover all candidates (N,) or only the survivors."""
        mask = np.asarray(mask, bool)
        before = self.final
        if mask.shape == (int(before.sum()),) and mask.shape != before.shape:
            full = np.zeros_like(before)
            full[before] = mask
            mask = full
        if mask.shape != before.shape:
            raise ShapeError(f"stage {name!r} mask has shape {mask.shape}; expected {before.shape} "
                             f"(all candidates) or ({int(before.sum())},) (the survivors)")
        mask = mask & before
        masks = OrderedDict(self.masks)
        masks[name] = mask
        details = dict(self.details)
        if detail is not None:
            details[name] = detail
        message = "" if mask.any() else f"no match survived the {name!r} stage"
        return replace(self, masks=masks, seconds={**self.seconds, name: seconds}, details=details,
                       message=self.message or message)


def _norm_for(f_live: Features, f_demo: Features, norm: str | None) -> int:
    d1, d2 = f_live.descriptors, f_demo.descriptors
    if d1.dtype != d2.dtype or d1.shape[1:] != d2.shape[1:]:
        raise DescriptorError(
            f"live descriptors {d1.dtype}{d1.shape[1:]} and demo descriptors {d2.dtype}{d2.shape[1:]} "
            "differ; extract both with the same method and parameters")
    if norm is None:
        if d1.dtype == np.uint8:
            norm = "hamming2" if f_live.params.get("WTA_K", 2) in (3, 4) else "hamming"
        elif d1.dtype == np.float32:
            norm = "l2"
        else:
            raise DescriptorError(f"descriptors of dtype {d1.dtype} fit neither Hamming (uint8) nor "
                                  "L2 (float32)")
    if norm not in _NORMS:
        raise ValueError(f"norm must be one of {sorted(_NORMS)}, got {norm!r}")
    wanted = np.float32 if norm == "l2" else np.uint8
    if d1.dtype != wanted:
        raise DescriptorError(
            f"the {norm} distance needs {np.dtype(wanted)} descriptors, got {d1.dtype}: ORB gives "
            "uint8 bit strings (Hamming), SIFT float32 vectors (L2)")
    return _NORMS[norm]


def _empty_matches(f_live: Features, f_demo: Features, message: str) -> Matches:
    z = np.zeros(0, int)
    return Matches(z, z, np.zeros(0), np.zeros((0, 2)), np.zeros((0, 2)), OrderedDict(), {}, {},
                   tuple(f_live.image_shape), tuple(f_demo.image_shape), message)


def brute_force(f_live: Features, f_demo: Features, cross_check: bool = True,
                ratio: float | None = None, norm: str | None = None) -> Matches:
    """Brute force matching: each live descriptor's nearest demonstration descriptor (3.7.2).

    The cost is quadratic in the number of keypoints (measured: 5 ms at 1k, 114 ms at 4.8k, 281 ms
    at 7.4k keypoints a side).

    Parameters
    ----------
    f_live, f_demo : Features
        Keypoints of the live (query) and demonstration (train) images.
    cross_check : bool
        Add a ``"cross_check"`` stage keeping mutual nearest neighbours only.
    ratio : float, optional
        Add a ``"ratio"`` stage (Lowe's test): keep a match when its distance is below ``ratio``
        times the distance to the second nearest descriptor, e.g. 0.8.
    norm : {"hamming", "hamming2", "l2"}, optional
        Inferred from the descriptors: Hamming for ORB (Hamming2 when ``WTA_K`` is 3 or 4), L2 for
        SIFT.

    Returns
    -------
    Matches
        One candidate per live keypoint; falsy, with a message, if either side has no keypoints.

    Raises
    ------
    DescriptorError
        If the descriptor dtype does not fit the norm or the two sides differ.
    """
    code = _norm_for(f_live, f_demo, norm)
    if not f_live or not f_demo:
        side = "live" if not f_live else "demonstration"
        return _empty_matches(f_live, f_demo, f"the {side} image has no keypoints: "
                              + ((f_live if not f_live else f_demo).message or "nothing to match"))
    start = time.perf_counter()
    k = 2 if ratio is not None and len(f_demo) >= 2 else 1
    table = _hamming_table(f_live.descriptors, f_demo.descriptors) if (
        code == cv2.NORM_HAMMING and k == 1) else None
    if table is not None:
        train = table.argmin(axis=1)[:, None]  # the first of equal distances, as OpenCV's
        dist = np.take_along_axis(table, train, axis=1).astype(np.float64)
    else:
        dist, train = _nearest(f_live.descriptors, f_demo.descriptors, code, k)
    query, train = np.arange(len(f_live)), train[:, 0]
    result = Matches(query, train, dist[:, 0], f_live.uv[query], f_demo.uv[train],
                     shape_live=tuple(f_live.image_shape), shape_demo=tuple(f_demo.image_shape))
    seconds = time.perf_counter() - start
    result = replace(result, seconds={"brute_force": seconds})
    if cross_check:
        t0 = time.perf_counter()
        # only the demo keypoints some live one chose need their own nearest live keypoint
        chosen = np.unique(train)
        best_live = np.full(len(f_demo), -1)
        if table is not None:
            best_live[chosen] = table[:, chosen].argmin(axis=0)
        else:
            best_live[chosen] = _nearest(f_demo.descriptors[chosen], f_live.descriptors, code,
                                         1)[1][:, 0]
        result = result.with_stage("cross_check", best_live[train] == query, time.perf_counter() - t0)
    if ratio is not None:
        if k == 2:
            mask = dist[:, 0] < ratio * dist[:, 1]
        else:
            mask = np.ones(len(query), bool)  # a single demo keypoint has no second neighbour
        result = result.with_stage("ratio", mask)
    return result


def _nearest(query: np.ndarray, train: np.ndarray, code: int, k: int):
    """Distances (N, k) and indices (N, k) of each query descriptor's ``k`` nearest train ones,
    nearest first: the distance table OpenCV's brute force matcher computes (``batchDistance``,
    the lowest index on a tie), without the Python ``DMatch`` objects it hands back."""
    dtype = cv2.CV_32F if code == cv2.NORM_L2 else cv2.CV_32S
    dist, idx = cv2.batchDistance(query, train, dtype, normType=code, K=k)
    return dist.astype(np.float64), idx.astype(int)


#: Largest table of descriptor pairs :func:`_hamming_table` fills (2 bytes a pair): two
#: thousand keypoints a side; beyond it OpenCV's row-by-row search needs no table.
HAMMING_TABLE_PAIRS = 1 << 22


def _hamming_table(query: np.ndarray, train: np.ndarray) -> np.ndarray | None:
    """Hamming distances of every query descriptor to every train one, ndarray of shape
    (N, M), uint16; None when the descriptors are not uint8 rows of whole 64-bit words or the
    table would exceed :data:`HAMMING_TABLE_PAIRS`.

    One table serves both directions of the cross check, where OpenCV's ``batchDistance`` is
    run once each way; numpy's XOR and bit count over 64-bit words fill it in about half the
    time of one of those runs (measured at 512 px: 1.4 against 2.0-3.1 ms for 353 x 369 ORB
    descriptors). Distances are exact integers, so the nearest (the first on a tie) is the
    one OpenCV finds."""
    if (query.dtype != np.uint8 or train.dtype != np.uint8 or query.shape[1] % 8
            or query.shape[1] != train.shape[1] or len(query) * len(train) > HAMMING_TABLE_PAIRS
            or not hasattr(np, "bitwise_count")):
        return None
    q = np.ascontiguousarray(query).view(np.uint64)
    t = np.ascontiguousarray(np.ascontiguousarray(train).view(np.uint64).T)  # (words, M)
    table = np.zeros((len(q), t.shape[1]), np.uint16)
    for k in range(0, q.shape[1], 2):
        # two words differ in at most 128 bits: their counts add up in uint8, and are widened
        # once per pair of words
        bits = np.bitwise_count(q[:, k, None] ^ t[k])
        if k + 1 < q.shape[1]:
            bits += np.bitwise_count(q[:, k + 1, None] ^ t[k + 1])
        table += bits
    return table


def image_size(shape) -> tuple:
    """OpenCV's ``(width, height)`` from a numpy image shape ``(H, W)`` or ``(H, W, C)``."""
    shape = tuple(int(s) for s in shape)
    if len(shape) not in (2, 3) or min(shape[:2]) <= 0:
        raise ShapeError(f"expected an image shape (H, W) or (H, W, C), got {shape}")
    return shape[1], shape[0]


GMS_IMPLEMENTATIONS = ("numpy", "opencv")


def gms(matches: Matches, shape_live=None, shape_demo=None, with_rotation: bool = False,
        with_scale: bool = False, threshold_factor: float = 6.0,
        implementation: str = "numpy") -> np.ndarray:
    """Grid-based Motion Statistics (Bian et al. 2017; thesis 3.7.2) on the surviving candidates.

    Two implementations with the same verdicts (the test suite compares them on thousands of
    random match sets and on the real pairs): OpenCV's ``cv2.xfeatures2d.matchGMS``, which the
    thesis used, and :func:`gms_inliers`, ours in numpy over the matches alone. OpenCV's fills and
    scans a 400 x 400 cell table per grid shift and rotation, about 2 ms for a hundred matches
    with rotation; ours takes about a quarter of that, so it is the default.

    Parameters
    ----------
    matches : Matches
        Candidates; only those passing ``matches.final`` are judged.
    shape_live, shape_demo : tuple of int, optional
        numpy shapes ``(H, W[, C])`` of the two images; default ``matches.shape_live`` / ``_demo``.
        OpenCV's ``matchGMS`` wants ``(width, height)``; the thesis's code passed ``shape[:2]``,
        which is (rows, cols): harmless on square images, wrong otherwise. We convert.
    with_rotation, with_scale : bool
        Let GMS try rotated and scaled grid pairings (slower).
    threshold_factor : float
        The higher, the fewer matches survive (OpenCV's default 6).
    implementation : {"numpy", "opencv"}
        :func:`gms_inliers` or ``cv2.xfeatures2d.matchGMS``.

    Returns
    -------
    mask : ndarray of bool, shape (N,)
        Over all candidates of ``matches``; False where an earlier stage already removed one.
    """
    if implementation not in GMS_IMPLEMENTATIONS:
        raise ValueError(f"GMS implementation must be one of {GMS_IMPLEMENTATIONS}, "
                         f"got {implementation!r}")
    size_live = image_size(matches.shape_live if shape_live is None else shape_live)
    size_demo = image_size(matches.shape_demo if shape_demo is None else shape_demo)
    before = matches.final
    idx = np.flatnonzero(before)
    mask = np.zeros(len(before), bool)
    if len(idx) == 0:
        return mask
    if implementation == "opencv":
        kp_live = cv2.KeyPoint.convert((matches.uv_live[idx] - 0.5).astype(np.float32))
        kp_demo = cv2.KeyPoint.convert((matches.uv_demo[idx] - 0.5).astype(np.float32))
        # matchGMS takes DMatch objects; candidate i pairs keypoint i with keypoint i
        dm = [cv2.DMatch(i, i, float(d)) for i, d in enumerate(matches.distance[idx])]
        kept = cv2.xfeatures2d.matchGMS(size_live, size_demo, kp_live, kp_demo, dm,
                                        withRotation=with_rotation, withScale=with_scale,
                                        thresholdFactor=threshold_factor)
        mask[idx[[m.queryIdx for m in kept]]] = True
        return mask
    mask[idx] = gms_inliers(matches.uv_live[idx] - 0.5, matches.uv_demo[idx] - 0.5, size_live,
                            size_demo, with_rotation, with_scale, threshold_factor)
    return mask


#: GMS's grid: 20 x 20 cells on the left (live) image; the right one's side is scaled by these
#: ratios when ``with_scale`` (Bian et al. 2017, 4.3; OpenCV's values).
GMS_GRID = 20
GMS_SCALES = (1.0, 0.5, 1.0 / np.sqrt(2.0), np.sqrt(2.0), 2.0)
#: The four placements of the left grid, shifted by half a cell in x, y or both, in cells.
_GMS_SHIFTS = ((0.0, 0.0), (0.5, 0.0), (0.0, 0.5), (0.5, 0.5))


def gms_inliers(pt_live: np.ndarray, pt_demo: np.ndarray, size_live, size_demo,
                with_rotation: bool = False, with_scale: bool = False,
                threshold_factor: float = 6.0) -> np.ndarray:
    """GMS's verdict on matches ``pt_live[i] <-> pt_demo[i]``, ndarray of bool, shape (N,).

    For each placement of the live grid (:data:`_GMS_SHIFTS`), each live cell is paired with the
    demo cell that holds most of its matches, and the pair is kept when the matches between
    their 3 x 3 neighbourhoods (paired as turned by the rotation tried) reach
    ``threshold_factor * sqrt(mean matches per live neighbour cell)``; a match is an inlier when
    its cells are a kept pair under some placement. Of the rotations (8 turns by 45 degrees) and
    scales tried, the first with most inliers wins. Arithmetic follows OpenCV's (float32 cell
    coordinates, the lowest cell index on ties) so that the verdicts are the same.

    Parameters
    ----------
    pt_live, pt_demo : ndarray of shape (N, 2)
        OpenCV pixel coordinates (``uv - 0.5``) in each image.
    size_live, size_demo : tuple of int
        ``(width, height)`` of each image.

    Returns
    -------
    ndarray of bool, shape (N,)
        Points outside their image are never inliers (OpenCV leaves them undefined).
    """
    n = len(pt_live)
    p_live = np.asarray(pt_live, np.float32).reshape(n, 2) / np.asarray(size_live, np.float32)
    p_demo = np.asarray(pt_demo, np.float32).reshape(n, 2) / np.asarray(size_demo, np.float32)
    nc = GMS_GRID * GMS_GRID
    # live cell of each match under each placement, numbered placement-major: (4, N)
    left = np.stack([_grid_cells(p_live, GMS_GRID, shift) for shift in _GMS_SHIFTS])
    left_all = np.arange(4)[:, None] * nc + left
    turns = _gms_turns() if with_rotation else _gms_turns()[:1]
    best, best_count = np.zeros(n, bool), 0
    for ratio in GMS_SCALES if with_scale else GMS_SCALES[:1]:
        side = int(np.floor(GMS_GRID * ratio + 0.5))
        right = _grid_cells(p_demo, side)
        inliers = _gms_scale(left, left_all, right, side, turns, threshold_factor)  # (T, N)
        counts = inliers.sum(axis=1)
        k = int(np.argmax(counts))
        if counts[k] > best_count:
            best, best_count = inliers[k], int(counts[k])
    return best


def _gms_scale(left, left_all, right, side, turns, threshold_factor) -> np.ndarray:
    """Inlier masks (T, N) of GMS at one demo grid ``side`` for each rotation of ``turns``."""
    nc, ncr = GMS_GRID * GMS_GRID, side * side
    valid = (left >= 0) & (right >= 0)                                      # (4, N)
    # the motion statistics, sparse: matches per (placement and live cell, demo cell)
    pairs, count = np.unique((left_all * ncr + right)[valid], return_counts=True)
    if len(pairs) == 0:
        return np.zeros((len(turns), left.shape[1]), bool)
    cell, demo_cell = pairs // ncr, pairs % ncr
    per_cell = np.bincount(left_all[valid], minlength=4 * nc)
    # each live cell's demo cell: most matches, the lowest index on a tie
    order = np.lexsort((demo_cell, -count, cell))
    first = np.r_[True, cell[order][1:] != cell[order][:-1]]
    cells, partner = cell[order][first], demo_cell[order][first]           # (L,)
    placement, c = np.divmod(cells, nc)
    nb_live = _grid_neighbours(GMS_GRID)[c]                                # (L, 9)
    nb_demo = np.moveaxis(_grid_neighbours(side)[partner][:, turns], 1, 0)  # (T, L, 9)
    both = (nb_live >= 0) & (nb_demo >= 0)
    nb_live_all = placement[:, None] * nc + nb_live
    key = np.where(both, (nb_live_all * ncr)[None] + nb_demo, -1)
    at = np.minimum(np.searchsorted(pairs, key), len(pairs) - 1)
    score = np.where(both & (pairs[at] == key), count[at], 0).sum(axis=2)  # (T, L)
    support = np.where(both, per_cell[np.maximum(nb_live_all, 0)], 0).sum(axis=2)
    kept = score >= threshold_factor * np.sqrt(support / both.sum(axis=2))
    paired = np.full((len(turns), 4 * nc), -1)
    paired[:, cells] = np.where(kept, partner, -1)
    return (valid & (paired[:, np.maximum(left_all, 0)] == right)).any(axis=1)


def _grid_cells(p: np.ndarray, side: int, shift=(0.0, 0.0)) -> np.ndarray:
    """Cell index ``x + side * y`` of normalised points ``p`` (N, 2) on a side x side grid moved
    by ``shift`` cells, -1 off the grid. Products and shifts stay in float32 (a Python float
    added to a float32 array keeps it float32); the tests check the cells against OpenCV's."""
    x = np.floor(p[:, 0] * np.float32(side) + shift[0])
    y = np.floor(p[:, 1] * np.float32(side) + shift[1])
    on = (x >= 0) & (y >= 0) & (x < side) & (y < side)
    return np.where(on, x + side * y, -1).astype(np.int64)


@lru_cache(maxsize=None)
def _grid_neighbours(side: int) -> np.ndarray:
    """(side^2, 9) indices of each cell's 3 x 3 neighbourhood, row by row, -1 off the grid."""
    x, y = np.meshgrid(np.arange(side), np.arange(side))
    x, y = x.reshape(-1, 1) + np.tile([-1, 0, 1], 3), y.reshape(-1, 1) + np.repeat([-1, 0, 1], 3)
    out = np.where((x >= 0) & (x < side) & (y >= 0) & (y < side), x + side * y, -1)
    out.setflags(write=False)
    return out


@lru_cache(maxsize=None)
def _gms_turns() -> np.ndarray:
    """(8, 9): for a turn by ``45 r`` degrees, the demo neighbour paired with live neighbour k
    (row-major 3 x 3): the outer ring shifted by r places, the centre fixed."""
    ring = np.array([0, 1, 2, 5, 8, 7, 6, 3])  # clockwise from the top left
    out = np.tile(np.arange(9), (8, 1))
    for r in range(8):
        out[r, ring] = ring[(np.arange(8) - r) % 8]
    out.setflags(write=False)
    return out


@dataclass(frozen=True)
class OutlierResult:
    """The thesis's outlier filter (3.7.2) and what a notebook needs to plot Figures 3.11 / 3.13.

    Attributes
    ----------
    mask : ndarray of bool, shape (N,)
        True for the matches kept, in the input order.
    order : ndarray of int, shape (N,)
        Indices sorting the matches by deviation, ascending.
    deviation : ndarray of shape (N,)
        Sorted angular deviation of each match vector from the circular mean direction, radians.
    difference : ndarray of shape (N - 1,)
        Finite difference of ``deviation``, radians.
    spikes : ndarray of int
        Positions ``i`` in the sorted list where ``difference[i] > threshold``: candidate splits
        between sorted match ``i`` and ``i + 1``.
    split : int
        Number of sorted matches kept (``N`` when no spike passed).
    mean_angle : float
        Circular mean direction of the match vectors, radians in image coordinates (v down).
    """

    mask: np.ndarray
    order: np.ndarray
    deviation: np.ndarray
    difference: np.ndarray
    spikes: np.ndarray
    split: int
    mean_angle: float
    threshold: float
    max_share: float

    @property
    def n_removed(self) -> int:
        return int(len(self.mask) - self.mask.sum())

    @property
    def max_removed(self) -> int:
        """How many matches a split may remove at ``max_share``: the filter takes a split only
        where ``removed <= max_share * n``, i.e. at most ``floor(max_share * n)``."""
        return int(np.floor(self.max_share * len(self.mask)))


def outlier_filter(uv_live: np.ndarray, uv_demo: np.ndarray, threshold: float = 0.05,
                   max_share: float = 0.3) -> OutlierResult:
    """The thesis's outlier filter on match vectors (3.7.2, "Outlier Filtering").

    Each match is the image-space vector from its live keypoint ``(x, y)`` to its demonstration
    keypoint ``(x', y')``, as if the images were superimposed. The thesis examines each vector's
    "gradient relative to the mean"; we read that as its direction: the absolute angle between the
    vector and the circular mean direction of all vectors. (Its other words, "how much they differ
    from the mean vector" and Figure 3.11's "distance from the mean vector", would rank
    ``|v - mean(v)|`` in pixels instead; we take the direction because its argument for the finite
    difference is about orientation under a rotation. Notebook 06 draws both.) The steps:

    1. angle of each vector, ``atan2(dv, du)``, and their circular mean;
    2. deviation of each angle from the mean, wrapped to ``[0, pi]``, sorted ascending;
    3. finite difference of the sorted curve; a spike is a difference above ``threshold``;
    4. the spikes are checked left to right: the first whose split would remove at most
       ``max_share`` of the matches is taken, and every match beyond it is discarded. If none
       passes, nothing is removed (a large group is not an outlier group).

    A rotation spreads the directions smoothly, so its sorted curve rises without spikes and its
    matches survive (Figures 3.12 and 3.13); a coherent group of wrong matches stands apart as a
    step in the curve (Figures 3.10 and 3.11). A zero-length vector has no direction and is given
    deviation 0; when the object hardly moved the directions are noise and the filter should be
    skipped.

    Parameters
    ----------
    uv_live, uv_demo : ndarray of shape (N, 2)
        The two ends of each match, pixels.
    threshold : float
        Spike height, radians. 0.05 is litebot's choice: the thesis's text (3.7.2) names no value,
        only "some hyperparameter threshold".
    max_share : float
        Largest share of the matches a split may remove. 30 % is litebot's choice, below the
        thesis's "a majority or close to it" (3.7.2), which gives no number.

    Returns
    -------
    OutlierResult

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> live = rng.uniform(0, 500, (100, 2))
    >>> step = np.where(np.arange(100)[:, None] < 80, [20.0, 20.0], [40.0, 0.0])
    >>> res = outlier_filter(live, live + step + rng.normal(0, 0.5, (100, 2)))
    >>> res.n_removed, bool(res.mask[80:].any())
    (20, False)
    """
    uv_live = np.asarray(uv_live, float).reshape(-1, 2)
    uv_demo = np.asarray(uv_demo, float).reshape(-1, 2)
    if uv_live.shape != uv_demo.shape:
        raise ShapeError(f"uv_live has {len(uv_live)} points but uv_demo has {len(uv_demo)}")
    n = len(uv_live)
    vec = uv_demo - uv_live
    length = np.hypot(vec[:, 0], vec[:, 1])
    angle = np.arctan2(vec[:, 1], vec[:, 0])
    moving = length > 0
    mean = float(np.arctan2(np.sin(angle[moving]).sum(), np.cos(angle[moving]).sum())) if moving.any() else 0.0
    dev = np.abs(np.angle(np.exp(1j * (angle - mean))))
    dev[~moving] = 0.0
    order = np.argsort(dev, kind="stable")
    curve = dev[order]
    diff = np.diff(curve)
    spikes = np.flatnonzero(diff > threshold)
    removed = n - (spikes + 1)  # a split after sorted position i keeps i + 1 matches
    passing = spikes[removed <= max_share * n]
    split = int(passing[0] + 1) if len(passing) else n
    mask = np.zeros(n, bool)
    mask[order[:split]] = True
    return OutlierResult(mask, order, curve, diff, spikes, split, mean, threshold, max_share)


def segmentation_filter(uv_live: np.ndarray, uv_demo: np.ndarray, seg_live: np.ndarray,
                        seg_demo: np.ndarray, background=None) -> np.ndarray:
    """Drop matches whose two ends lie on different objects (thesis 5.2).

    Parameters
    ----------
    uv_live, uv_demo : ndarray of shape (N, 2)
        The two ends of each match, continuous pixel coordinates.
    seg_live, seg_demo : ndarray of shape (H, W) and (H', W')
        Label maps: PyBullet's segmentation ids, or a boolean foreground mask from
        :func:`litebot.foreground.foreground_from_depth`. Labels are compared as they are, so both
        maps must use the same labels for the same object.
    background : scalar or sequence, optional
        Label(s) of the background; a match touching one at either end is dropped too
        (e.g. ``-1`` for PyBullet's empty pixels, ``False`` for a foreground mask).

    Returns
    -------
    mask : ndarray of bool, shape (N,)
        True where both ends carry the same label; False outside either image.
    """
    uv_live = np.asarray(uv_live, float).reshape(-1, 2)
    uv_demo = np.asarray(uv_demo, float).reshape(-1, 2)
    if uv_live.shape != uv_demo.shape:
        raise ShapeError(f"uv_live has {len(uv_live)} points but uv_demo has {len(uv_demo)}")
    lab_live, in_live = _labels_at(seg_live, uv_live)
    lab_demo, in_demo = _labels_at(seg_demo, uv_demo)
    keep = in_live & in_demo & (lab_live == lab_demo)
    if background is not None:
        bg = np.atleast_1d(np.asarray(background))
        keep &= ~np.isin(lab_live, bg) & ~np.isin(lab_demo, bg)
    return keep


def _labels_at(seg: np.ndarray, uv: np.ndarray):
    seg = np.asarray(seg)
    if seg.ndim != 2:
        raise ShapeError(f"a segmentation map has shape (H, W), got {seg.shape}")
    h, w = seg.shape
    cols = np.floor(uv[:, 0]).astype(int)
    rows = np.floor(uv[:, 1]).astype(int)
    inside = (cols >= 0) & (cols < w) & (rows >= 0) & (rows < h)
    labels = seg[np.clip(rows, 0, h - 1), np.clip(cols, 0, w - 1)]
    return labels, inside


def match_pipeline(f_live: Features, f_demo: Features, *, cross_check: bool = True,
                   ratio: float | None = None, use_gms: bool = True, gms_params: dict | None = None,
                   seg_live: np.ndarray | None = None, seg_demo: np.ndarray | None = None,
                   seg_background=None, use_outlier_filter: bool = True,
                   outlier_params: dict | None = None) -> Matches:
    """Brute force, then GMS, the segmentation filter and the outlier filter, as chosen.

    The thesis's final configuration (3.7.2, 4.2) is ORB + brute force + GMS + outlier filtering,
    the defaults here. The segmentation filter (5.2) runs when both label maps are given, before
    the outlier filter so that cross-object matches do not bend the mean direction.

    Parameters
    ----------
    f_live, f_demo : Features
    cross_check, ratio
        Passed to :func:`brute_force`.
    use_gms : bool
        Run :func:`gms` with ``gms_params`` (with_rotation, with_scale, threshold_factor).
    seg_live, seg_demo, seg_background
        Passed to :func:`segmentation_filter`; each map must have its image's (H, W).
    use_outlier_filter : bool
        Run :func:`outlier_filter` with ``outlier_params`` (threshold, max_share); its full result
        is in ``details["outlier"]``.

    Returns
    -------
    Matches
        With masks, counts and ``seconds`` per stage; falsy with a message when nothing survives.

    Examples
    --------
    >>> from litebot.keypoints import detect, textured_image
    >>> img = textured_image(384, 384, seed=3)
    >>> shifted = np.roll(img, (7, 11), axis=(0, 1))
    >>> m = match_pipeline(detect(img, nfeatures=1500), detect(shifted, nfeatures=1500))
    >>> list(m.counts)
    ['candidates', 'cross_check', 'gms', 'outlier']
    >>> live, demo = m.kept()
    >>> bool(np.median(np.abs(demo - live - [11, 7])) < 0.5)
    True
    """
    result = brute_force(f_live, f_demo, cross_check=cross_check, ratio=ratio)
    if not result and len(result.query) == 0:
        return result
    if use_gms:
        t0 = time.perf_counter()
        mask = gms(result, **(gms_params or {}))
        result = result.with_stage("gms", mask, time.perf_counter() - t0)
    if seg_live is not None and seg_demo is not None:
        for name, seg, shape in (("seg_live", seg_live, f_live.image_shape),
                                 ("seg_demo", seg_demo, f_demo.image_shape)):
            if np.shape(seg)[:2] != tuple(shape):
                raise ShapeError(f"{name} has shape {np.shape(seg)} but its image is {tuple(shape)}; "
                                 "a label map must be rendered with its image")
        t0 = time.perf_counter()
        mask = segmentation_filter(result.uv_live, result.uv_demo, seg_live, seg_demo, seg_background)
        result = result.with_stage("segmentation", mask, time.perf_counter() - t0)
    if use_outlier_filter:
        t0 = time.perf_counter()
        keep = result.final
        res = outlier_filter(result.uv_live[keep], result.uv_demo[keep], **(outlier_params or {}))
        result = result.with_stage("outlier", res.mask, time.perf_counter() - t0, detail=res)
    return result
