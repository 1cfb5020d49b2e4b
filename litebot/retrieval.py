"""Choosing the demonstration to follow from the live wrist view alone (thesis 3.4, 5.3, 5.4).

LiteBot is given a corpus of demonstrations, one per task, and no hint from a person: it must
pick the demonstration whose context image looks most like the live view (3.4). The thesis (after
DINOBot) embeds both images with the DINO vision transformer and ranks by cosine similarity; it
names removing that last AI component the project's "logical conclusion" (5.4, chapter 6), and
explains why a plain HOG of the image will not do: HOG is a concatenation of cells, so it encodes
*where* the object is, while retrieval must encode only *what* it is, position being the job of
trajectory transfer.

:func:`retrieve` offers both, behind one interface:

``method="classical"`` (the default; no neural network)
    1. *Blobs.* The depth foreground (:func:`litebot.foreground.foreground_from_depth`: what
       stands above the table plane; a real RGB-D camera gives it too) is split into objects by
       proximity: pixels closer than ``cluster_m`` (5 cm; dominoes stand 4 cm apart) on the table join one blob, so a domino
       line is one object and a distractor beside the mug is another.
    2. *A global descriptor per blob*, invariant to where the blob sits in the frame and how it
       is turned: a hue/saturation/value histogram of the blob's pixels (colour), and metric
       shape from depth: its height above the table (m), the footprint of one of its parts (m²,
       the median connected part, so two dominoes and ten compare alike), the elongation of its
       lifted points' principal axes, and the number of parts. A blob cut by the image border
       has a truncated footprint; then only "the live part is not larger" is checked.
    3. *Shortlist.* A similarity ``exp(-distance)`` for every (live blob, demonstration blob)
       pair, weighted by the live blob's salience (central, whole blobs count most) and by how
       near the live blob stands to where the demonstration's object stood on the table (the
       context's camera pose places it; of two known objects in view, the task's is the one
       nearer its own demonstration's place: ``NEAR_M``; a blob of several parts, a domino line,
       is placed by its part nearest that place); a demonstration scores its best pair. This stage only
       reads cached vectors and costs well under a millisecond per hundred demonstrations.
    4. *Re-rank* the ``top_k`` best by the number of GMS-consistent ORB matches (3.7) between
       the live foreground and each one's cached keypoints; a textured object (jenga's print,
       the ball's checks) is thus confirmed by its texture.

``method="dino"``
    The thesis's way: the CLS embedding of DINO (:mod:`litebot.vit`) of the 224x224 centre crop,
    compared by cosine similarity. Needs weights from a local file (``vit_weights=PATH``).

Every method's per-demonstration descriptors are computed once and stored in the
demonstration's folder as ``embeddings/<method>-v<version>.npz`` (5.3), keyed by a hash of the
context's contents (and for DINO of the weights), so a re-recorded demonstration is detected
and its descriptors recomputed: :func:`ensure_embeddings`.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
import time
import warnings
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Dict, List, Optional, Sequence, Tuple

import cv2
import numpy as np

from litebot.camera import transform_points
from litebot.demo import Corpus, Demonstration, load_corpus
from litebot.foreground import foreground_from_depth
from litebot.robot import Observation

__all__ = ["RetrievalError", "RetrievalWarning", "Ranking", "RetrievalOptions", "BlobDescriptor", "METHODS",
           "retrieve", "describe_blobs", "ensure_embeddings", "similarity_matrix",
           "context_hash", "LOW_SCORE"]

METHODS = ("classical", "dino")
VERSIONS = {"classical": 2, "dino": 1}
EMBEDDINGS_DIR = "embeddings"

#: Below this best score :func:`retrieve` says the corpus may lack the live view's task.
LOW_SCORE = {"classical": 0.2, "dino": 0.5}

# colour histogram: 12 hues x 2 saturations for coloured pixels, 4 values for grey ones
N_HUE, N_SAT, N_VAL = 12, 2, 4
GREY_SAT = 0.25  # HSV saturation below which a pixel is grey (black, white, wood in shadow)
SHAPE_FIELDS = ("log_height", "log_part_area", "elongation", "log_parts", "truncated",
                "cx", "cy", "wx", "wy")
#: how far (m, on the table) a live object may stand from where its demonstration's object stood
#: before the pair's similarity halves. The scenes move the task object up to 10 cm from its
#: demonstration's place and stand a distractor at least 12 cm, and 1.5 times farther, from its
#: own (``litebot.scenes.generate_suite``); halving there puts a distractor at a third or less
#: of the task object's weight. At 18 cm a distractor that looked more like its demonstration
#: than a domino line (a long object seen whole) looked like its own outscored the line.
NEAR_M = 0.12
#: the appearance similarity enters the shortlist score to this power (1: as it is)
APPEARANCE_POWER = 0.5
N_COLOUR = N_HUE * N_SAT + N_VAL
#: two parts look alike (one object's, e.g. two dominoes) within this Hellinger distance of
#: their colour histograms and this log-ratio of their heights (a factor 1.6)
ALIKE_COLOUR, ALIKE_LOG_HEIGHT = 0.4, 0.47
#: distance weights: colour (Hellinger), log height, log part area, elongation, log part count
WEIGHTS = dict(colour=3.0, height=1.5, area=1.0, elongation=1.0, parts=0.3)
#: n ORB + GMS matches count as evidence n / (n + GMS_HALF) that a view shows a demonstration's
#: object (the re-rank's bonus, and the second look's other appearance test)
GMS_HALF = 20.0


class RetrievalError(ValueError):
    """A corpus that cannot be retrieved from (empty, mixed renderers) or a method that cannot
    run (missing weights); the message says what to do."""


class RetrievalWarning(UserWarning):
    """Retrieval ran but its answer deserves doubt (low score, live renderer differs, ...)."""


# -- options ---------------------------------------------------------------------------------

@dataclass(frozen=True)
class RetrievalOptions:
    """How :func:`retrieve`, :func:`confirm` and :func:`ensure_embeddings` score and cache.

    Every field has the default the functions used before it existed; ``retrieve(corpus, live,
    near_m=0.18)`` still works and builds one (issue 14).

    Parameters
    ----------
    top_k : int
        Classical: how many leading demonstrations the ORB + GMS re-rank looks at.
    rerank : bool
        Classical: re-rank the shortlist on ORB + GMS matches.
    rerank_weight : float
        Classical: the re-rank's weight ``beta`` in ``(1 - beta) * shortlist + beta * gms``.
    rerank_same_blob : bool
        Classical: only demonstrations whose best pair is the leader's live blob are re-ranked.
    near_m : float
        Metres on the table at which a pair's proximity halves (:data:`NEAR_M`).
    appearance_power : float
        Power of the appearance similarity in the shortlist score (:data:`APPEARANCE_POWER`).
    cluster_m, min_area_m2, margin_m : float, optional
        :func:`describe_blobs`'s (metres, square metres, metres); None keeps its defaults and
        leaves the cache key as it was.
    vit_weights : str or Path, optional
        DINO: the checkpoint (``LITEBOT_VIT_WEIGHTS`` otherwise, :func:`litebot.vit.load_dino`).
    arch : str, optional
        DINO: "vit_base8" unless the file says.
    threads : int, optional
        DINO: torch threads.
    write_cache : bool
        Store computed descriptors in each demonstration's folder.
    stage_presence : float
        A demonstration of several stages (thesis 5.1) is scored on every stage's context, in
        the first look and the second (:func:`stage_score`): when each stage scores at least
        this, the scores add up (the scene holds all its objects, so it explains more than one
        of their single tasks); below it, the weakest counts (an object it needs is missing).
    """

    top_k: int = 3
    rerank: bool = True
    rerank_weight: float = 0.3
    rerank_same_blob: bool = True
    near_m: float = NEAR_M
    appearance_power: float = APPEARANCE_POWER
    cluster_m: Optional[float] = None
    min_area_m2: Optional[float] = None
    margin_m: Optional[float] = None
    vit_weights: Optional[str] = None
    arch: Optional[str] = None
    threads: Optional[int] = None
    write_cache: bool = True
    stage_presence: float = 0.3

    def blob_options(self) -> dict:
        """The :func:`describe_blobs` keywords that were set (None ones keep its defaults)."""
        return {k: getattr(self, k) for k in ("cluster_m", "min_area_m2", "margin_m")
                if getattr(self, k) is not None}


def _options(options: Optional[RetrievalOptions], overrides: dict) -> RetrievalOptions:
    """``options`` (the defaults when None) with the keyword ``overrides`` applied."""
    if options is not None and not isinstance(options, RetrievalOptions):
        raise RetrievalError(f"options must be a RetrievalOptions, not {type(options).__name__}; "
                             "pass keywords or RetrievalOptions(...)")
    names = {f.name for f in fields(RetrievalOptions)}
    unknown = sorted(set(overrides) - names)
    if unknown:
        raise RetrievalError(f"unknown retrieval options {unknown}; choose among {sorted(names)}")
    return replace(options or RetrievalOptions(), **overrides)


# -- result ----------------------------------------------------------------------------------

@dataclass(frozen=True)
class Ranking:
    """The corpus ranked against one live view.

    Attributes
    ----------
    method : str
    names : tuple of str
        Demonstration names, best first.
    scores : ndarray of shape (N,)
        Their scores, aligned with ``names``, descending; in [0, 1] for "classical", cosine
        similarity in [-1, 1] for "dino".
    seconds : dict of str -> float
        Wall time of each stage and ``"total"``.
    message : str
        A warning (low best score: the corpus may lack the task; the best candidate is still
        returned), empty otherwise.
    detail : dict
        Method-specific numbers (shortlist scores, match counts, blob descriptors of the live view).
    """

    method: str
    names: Tuple[str, ...]
    scores: np.ndarray
    seconds: dict
    message: str = ""
    detail: dict = None

    @property
    def best(self) -> str:
        """Name of the best demonstration."""
        return self.names[0]

    @property
    def best_score(self) -> float:
        return float(self.scores[0])

    def score_of(self, name: str) -> float:
        return float(self.scores[self.names.index(name)])

    def __len__(self) -> int:
        return len(self.names)


# -- blobs and their descriptors (classical) ---------------------------------------------------

@dataclass(frozen=True)
class BlobDescriptor:
    """Global descriptors of the foreground objects of one capture.

    Attributes
    ----------
    colour : ndarray of shape (B, N_COLOUR)
        Square roots of each blob's normalised colour histogram (so the Hellinger distance is a
        Euclidean one divided by sqrt 2).
    shape : ndarray of shape (B, len(SHAPE_FIELDS))
        log height (m), log median part area (m²), elongation (1 - minor/major principal
        spread, in [0, 1]), log number of parts, truncated (1 when the blob touches the image
        border), centroid (cx, cy) as a fraction of the image size, and where the blob stands
        on the table, (wx, wy) in the world frame (m), from its pixels' depth and the camera pose.
    labels : ndarray of shape (H, W), int32
        Blob label per pixel (0 background), for figures; not cached.
    nearest : tuple of ndarray of shape (P, 2), or None
        Each blob's footprint on the table, world xy (m), up to 200 points: where a blob of
        several parts stands is told by its part nearest a demonstration's place
        (:func:`_proximity`). Not cached.
    """

    colour: np.ndarray
    shape: np.ndarray
    labels: np.ndarray = None
    nearest: tuple = None

    def __len__(self) -> int:
        return len(self.colour)


def colour_histogram(rgb_pixels: np.ndarray) -> np.ndarray:
    """Square roots of the normalised hue-saturation histogram of ``rgb_pixels`` (N, 3) uint8,
    grey pixels binned by value instead, shape (N_COLOUR,): the Hellinger distance of two is
    ``sqrt(1 - a @ b)``."""
    hsv = cv2.cvtColor(rgb_pixels.reshape(-1, 1, 3), cv2.COLOR_RGB2HSV_FULL).reshape(-1, 3)
    h, s, v = hsv[:, 0] / 256.0, hsv[:, 1] / 255.0, hsv[:, 2] / 255.0
    grey = s < GREY_SAT
    hist = np.zeros(N_COLOUR)
    hb = np.minimum((h * N_HUE).astype(int), N_HUE - 1)
    sb = np.minimum(((s - GREY_SAT) / (1 - GREY_SAT) * N_SAT).astype(int), N_SAT - 1)
    np.add.at(hist, hb[~grey] * N_SAT + sb[~grey], 1.0)
    vb = np.minimum((v[grey] * N_VAL).astype(int), N_VAL - 1)
    np.add.at(hist, N_HUE * N_SAT + vb, 1.0)
    return np.sqrt(hist / max(hist.sum(), 1.0))


def _cluster(obs: Observation, mask: np.ndarray, height: np.ndarray, radius_px: int) -> np.ndarray:
    """Label map of the foreground grouped into objects.

    Connected parts closer than ``2 radius_px`` are candidates to join (a domino line is ten
    parts 4 cm apart); within such a proximity cluster, parts join only when they look alike
    (colour Hellinger distance < 0.4, heights within a factor 1.6), so a distractor standing
    beside the object stays a blob of its own.
    """
    k = 2 * radius_px + 1
    grown = cv2.dilate(mask.astype(np.uint8), cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k)))
    _, near = cv2.connectedComponents(grown, connectivity=8)
    n_parts, parts = cv2.connectedComponents(mask.astype(np.uint8), connectivity=8)
    out = np.zeros(mask.shape, np.int32)
    if n_parts <= 1:
        return out
    flat_parts, flat_near = parts.ravel(), near.ravel()
    order = np.argsort(flat_parts, kind="stable")
    starts = np.searchsorted(flat_parts[order], np.arange(n_parts + 1))
    groups = []  # (near label, hist, log height, [part ids], area)
    infos = []
    for pid in range(1, n_parts):
        idx = order[starts[pid]:starts[pid + 1]]
        rgb = obs.rgb.reshape(-1, 3)[idx]
        hgt = float(np.nanpercentile(height.ravel()[idx], 95))
        infos.append((len(idx), pid, int(flat_near[idx[0]]), colour_histogram(rgb), np.log(max(hgt, 1e-3))))
    for size, pid, cl, hist, lh in sorted(infos, key=lambda t: -t[0]):
        for g in groups:
            if (g[0] == cl and np.sqrt(max(0.0, 1.0 - hist @ g[1])) < ALIKE_COLOUR
                    and abs(lh - g[2]) < ALIKE_LOG_HEIGHT):
                g[3].append(pid)
                break
        else:
            groups.append((cl, hist, lh, [pid]))
    lut = np.zeros(n_parts, np.int32)
    for gi, g in enumerate(groups, start=1):
        lut[g[3]] = gi
    return lut[parts]


def describe_blobs(obs: Observation, cluster_m: float = 0.05, min_area_m2: float = 2e-5,
                   margin_m: float = 0.005) -> BlobDescriptor:
    """Colour and metric shape descriptors of each object standing on the table.

    Parameters
    ----------
    obs : Observation
        rgb, metric depth, K and far are read; the segmentation is not (a real camera has none).
    cluster_m : float
        Parts of the foreground closer than this on the table form one blob (metres).
    min_area_m2 : float
        Blobs with a smaller footprint are noise (0.2 cm²).
    margin_m : float
        Height above the table a pixel needs to be foreground.

    Returns
    -------
    BlobDescriptor
        With zero rows when nothing stands above the table.
    """
    fg = foreground_from_depth(obs.depth, obs.K, far=obs.far, margin=margin_m)
    h, w = obs.depth.shape
    empty = BlobDescriptor(np.zeros((0, N_COLOUR)), np.zeros((0, len(SHAPE_FIELDS))),
                           np.zeros((h, w), np.int32))
    if not fg or not fg.mask.any():
        return empty
    K = np.asarray(obs.K, float)
    f = 0.5 * (K[0, 0] + K[1, 1])
    z_med = float(np.median(obs.depth[fg.mask]))
    labels = _cluster(obs, fg.mask, fg.height, max(1, int(round(cluster_m * f / z_med / 2))))
    _, parts = cv2.connectedComponents(fg.mask.astype(np.uint8), connectivity=8)
    colours, shapes, footprints, keep = [], [], [], np.zeros_like(labels)
    for lab in range(1, labels.max() + 1):
        sel = labels == lab
        rows, cols = np.nonzero(sel)
        if len(rows) == 0:
            continue
        z = obs.depth[rows, cols].astype(float)
        pix_area = (z / f) ** 2  # m² of table seen by each pixel (a top-down view)
        if pix_area.sum() < min_area_m2:
            continue
        part_ids, inverse = np.unique(parts[rows, cols], return_inverse=True)
        part_areas = np.bincount(inverse, weights=pix_area)
        part_areas = part_areas[part_areas >= 0.1 * part_areas.max()]
        height = float(np.nanpercentile(fg.height[rows, cols], 95))
        x = (cols + 0.5 - K[0, 2]) / K[0, 0] * z
        y = (rows + 0.5 - K[1, 2]) / K[1, 1] * z
        pts = np.stack([x, y], 1)
        ev = np.linalg.eigvalsh(np.cov((pts - pts.mean(0)).T, aweights=pix_area)) if len(pts) > 2 \
            else np.array([1.0, 1.0])
        elong = 1.0 - float(np.sqrt(max(ev[0], 0.0) / max(ev[1], 1e-12)))
        truncated = float(rows.min() <= 1 or cols.min() <= 1 or rows.max() >= h - 2 or cols.max() >= w - 2)
        points_W = transform_points(np.asarray(obs.X_WC, float), np.stack([x, y, z], 1))
        p_W = points_W.mean(axis=0)
        footprints.append(points_W[::max(1, len(points_W) // 200), :2])
        shapes.append([np.log(max(height, 1e-3)), np.log(float(np.median(part_areas))), elong,
                       np.log(len(part_areas)), truncated, (cols.mean() + 0.5) / w, (rows.mean() + 0.5) / h,
                       p_W[0], p_W[1]])
        colours.append(colour_histogram(obs.rgb[rows, cols]))
        keep[sel] = len(shapes)
    if not shapes:
        return empty
    return BlobDescriptor(np.array(colours), np.array(shapes), keep, tuple(footprints))


def _pair_distance(live_colour, live_shape, colour, shape) -> np.ndarray:
    """Distance of every (live blob, demonstration blob) pair, ndarray of shape (L, B)."""
    dc = np.sqrt(np.maximum(0.0, 1.0 - live_colour @ colour.T))  # Hellinger
    ls, ds = live_shape[:, None, :], shape[None, :, :]
    dh = np.abs(ls[..., 0] - ds[..., 0])
    da = ls[..., 1] - ds[..., 1]
    either_cut = np.maximum(ls[..., 4], ds[..., 4]) > 0
    # a cut blob only shows part of its footprint: penalise the cut one being the larger only
    cut_larger = np.where(ls[..., 4] > ds[..., 4], np.maximum(da, 0.0), np.maximum(-da, 0.0))
    cut_larger = np.where((ls[..., 4] > 0) & (ds[..., 4] > 0), 0.5 * np.abs(da), cut_larger)
    da = np.where(either_cut, cut_larger, np.abs(da))
    de = np.where(either_cut, 0.0, np.abs(ls[..., 2] - ds[..., 2]))
    dp = np.where(either_cut, 0.0, np.abs(ls[..., 3] - ds[..., 3]))
    W = WEIGHTS
    return (W["colour"] * dc + W["height"] * dh + W["area"] * da + W["elongation"] * de
            + W["parts"] * dp)


def _salience(shape: np.ndarray) -> np.ndarray:
    """Weight of each live blob: the robot looks at its task's object, so central whole blobs
    count most (1 at the centre, 0.7 at a corner; x0.85 when cut by the border)."""
    r = np.hypot(shape[:, 5] - 0.5, shape[:, 6] - 0.5) / np.sqrt(0.5)
    return (1.0 - 0.3 * r ** 2) * np.where(shape[:, 4] > 0, 0.85, 1.0)


def _proximity(live_shape: np.ndarray, shape: np.ndarray, near_m, nearest=None) -> np.ndarray:
    """How plausibly each live blob is each demonstration blob's object, moved: 1 where it stands
    where the demonstrated object stood, 1/2 at ``near_m`` away. ndarray of shape (L, B).

    A live blob of several parts (a domino line) is measured from its footprint point
    (``nearest``) nearest the demonstration's blob: the demonstration's close view saw only the
    line's first dominoes, the wider live view sees all ten, so their centroids stand 15 cm
    apart where the first domino has not moved. Other blobs are measured from their centroid."""
    if near_m is None:
        return np.ones((len(live_shape), len(shape)))
    d2 = ((live_shape[:, None, 7:9] - shape[None, :, 7:9]) ** 2).sum(-1)
    if nearest is not None:
        for i, points in enumerate(nearest):
            if live_shape[i, 3] > 0 and len(points):  # log parts > 0: more than one part
                gaps = ((points[:, None, :] - shape[None, :, 7:9]) ** 2).sum(-1)
                d2[i] = np.minimum(d2[i], gaps.min(axis=0))
    return _halving(d2, near_m)


def _halving(d2, near_m: float):
    """1 at no distance, 1/2 at ``near_m``: ``2 ** -(d / near_m) ** 2`` of squared distances
    ``d2`` (metres squared), array or float."""
    return np.exp(-np.log(2.0) * np.asarray(d2) / near_m ** 2)


def shortlist_scores(live: BlobDescriptor, colour: np.ndarray, shape: np.ndarray,
                     owner: np.ndarray, n_demos: int, near_m=NEAR_M,
                     appearance_power: float = APPEARANCE_POWER, return_blobs: bool = False):
    """Best-pair similarity of each demonstration from stacked blob descriptors.

    Parameters
    ----------
    live : BlobDescriptor
    colour, shape : ndarray of shape (B, ...)
        Every demonstration's blob descriptors, stacked.
    owner : ndarray of shape (B,), int
        Which demonstration (0..n_demos-1) each blob belongs to.
    near_m : float or None
        Weigh each pair by how near the live blob stands to where the demonstration's blob stood
        (:func:`_proximity`): of two known objects in view, the one the demonstration was shown
        near is the task's. The context carries its camera pose (thesis 3.2.4), so this is known
        from the demonstration alone. None ignores where objects stand.
    appearance_power : float
        The appearance similarity enters to this power (:data:`APPEARANCE_POWER`; 1: as it is).

    return_blobs : bool
        Also return, for each demonstration, the live blob of its best pair (-1 for none).

    Returns
    -------
    ndarray of shape (n_demos,)
        ``max over pairs of salience(live blob) * proximity * exp(-distance) ** APPEARANCE_POWER``; 0 for a
        demonstration without blobs, or when the live view has none.
    ndarray of shape (n_demos,), int
        Only with ``return_blobs``: the live blob each demonstration's score comes from.
    """
    out = np.zeros(n_demos)
    which = np.full(n_demos, -1)
    if len(live) == 0 or len(colour) == 0:
        return (out, which) if return_blobs else out
    # the look says what a blob is, where it stands which task is meant: the square root keeps
    # a distractor that looks more like its own demonstration than the task object looks like
    # its own (a domino line seen whole against the close view of its first dominoes) from
    # outscoring a task object that stands where its demonstration had it
    sim = np.exp(-_pair_distance(live.colour, live.shape, colour, shape)) ** appearance_power
    sim = sim * _proximity(live.shape, shape, near_m, live.nearest)
    pair = sim * _salience(live.shape)[:, None]                      # (live blobs, demo blobs)
    best = pair.max(axis=0)
    np.maximum.at(out, owner, best)
    if not return_blobs:
        return out
    for j in np.argsort(best, kind="stable"):  # ascending: each demo ends on its best blob
        which[owner[j]] = int(np.argmax(pair[:, j]))
    which[out <= 0] = -1
    return out, which


# -- ORB re-rank -----------------------------------------------------------------------------

ORB_PARAMS = dict(nfeatures=500)


def _orb(obs: Observation, margin_m: float = 0.005):
    from litebot.keypoints import detect

    fg = foreground_from_depth(obs.depth, obs.K, far=obs.far, margin=margin_m)
    if not fg or not fg.mask.any():
        return np.zeros((0, 2)), np.zeros((0, 32), np.uint8)
    mask = cv2.dilate(fg.mask.astype(np.uint8), np.ones((9, 9), np.uint8))
    feats = detect(obs.rgb, "orb", mask, **ORB_PARAMS)
    return feats.uv.astype(np.float32), feats.descriptors.astype(np.uint8)


def _gms_matches(uv_live, d_live, shape_live, uv_demo, d_demo, shape_demo) -> tuple:
    """Live and demonstration pixels, each (K, 2), of the ORB matches that GMS keeps."""
    from litebot.keypoints import Features
    from litebot.matching import brute_force, gms

    if len(uv_live) < 2 or len(uv_demo) < 2:
        return np.zeros((0, 2)), np.zeros((0, 2))

    def feats(uv, d, shape):
        n = len(uv)
        z = np.zeros(n)
        return Features(uv.astype(float), d, z + 31, z - 1, z, z.astype(int), "orb", image_shape=shape)

    m = brute_force(feats(uv_live, d_live, shape_live), feats(uv_demo, d_demo, shape_demo))
    if len(m.query) == 0:
        return np.zeros((0, 2)), np.zeros((0, 2))
    # GMS's grid statistics need rotation tolerance: the live object may be turned by any yaw
    keep = gms(m, with_rotation=True)
    return np.asarray(uv_live, float)[m.query[keep]], np.asarray(uv_demo, float)[m.train[keep]]


def _gms_count(uv_live, d_live, shape_live, uv_demo, d_demo, shape_demo) -> int:
    return len(_gms_matches(uv_live, d_live, shape_live, uv_demo, d_demo, shape_demo)[0])


# -- embeddings on disk (thesis 5.3) ---------------------------------------------------------

def context_hash(obs: Observation) -> str:
    """SHA-256 of the context's rgb, depth and intrinsics: a stale cache has another."""
    h = hashlib.sha256()
    for a in (obs.rgb, obs.depth, np.asarray(obs.K, float)):
        a = np.ascontiguousarray(a)
        h.update(str((a.dtype.str, a.shape)).encode())
        h.update(a.tobytes())
    return h.hexdigest()[:32]


def _compute(method: str, obs: Observation, options: RetrievalOptions,
             model=None) -> Dict[str, np.ndarray]:
    if method == "classical":
        blobs = describe_blobs(obs, **options.blob_options())
        uv, desc = _orb(obs)
        return {"colour": blobs.colour, "shape": blobs.shape, "orb_uv": uv, "orb_desc": desc,
                "image_shape": np.array(obs.rgb.shape[:2])}
    if method == "dino":
        from litebot import vit

        model = model if model is not None else _dino_model(options)
        return {"embedding": vit.embed(model, obs.rgb)[0]}
    raise RetrievalError(f"unknown method {method!r}; choose one of {METHODS}")


def _key(method: str, obs: Observation, options: RetrievalOptions, model=None) -> str:
    key = f"{method}-v{VERSIONS[method]}:{context_hash(obs)}"
    if method == "classical" and options.blob_options():
        key += ":" + repr(sorted(options.blob_options().items()))
    if method == "dino":
        key += ":" + (model if model is not None else _dino_model(options)).weights_id
    return key


def _cache_path(folder: Path, method: str) -> Path:
    return Path(folder) / EMBEDDINGS_DIR / f"{method}-v{VERSIONS[method]}.npz"


def _read_cache(path: Path, key: str):
    try:
        with np.load(path, allow_pickle=False) as z:
            if str(z["key"]) != key:
                return None
            return {k: z[k] for k in z.files if k != "key"}
    except (OSError, KeyError, ValueError):
        return None


def _write_cache(path: Path, key: str, arrays: dict) -> None:
    path.parent.mkdir(exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".", suffix=".npz")
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez(f, key=np.array(key), **arrays)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _demo_folders(corpus: Corpus) -> Dict[str, Path]:
    """Folder of each demonstration of a corpus read from disk (usually ``root/name``)."""
    import json

    out = {}
    for demo in corpus.demos:
        guess = corpus.root / demo.name
        if (guess / "demo.json").is_file():
            out[demo.name] = guess
    if len(out) < len(corpus.demos):
        for path in sorted(corpus.root.rglob("demo.json")):
            try:
                name = json.loads(path.read_text()).get("name")
            except (OSError, ValueError):
                continue
            out.setdefault(name, path.parent)
    return out


def _entries(demos, folders, method, options: RetrievalOptions, recompute=False, model=None):
    """Per-demonstration descriptors, read from each folder's cache or computed (and stored);
    ``model`` is DINO's, loaded once by the caller."""
    entries, stats = [], {"read": 0, "computed": 0}
    for demo in demos:
        key = _key(method, demo.context, options, model)
        folder = folders.get(demo.name)
        arrays = None
        if folder is not None and not recompute:
            arrays = _read_cache(_cache_path(folder, method), key)
        if arrays is None:
            arrays = _compute(method, demo.context, options, model)
            stats["computed"] += 1
            if folder is not None and options.write_cache:
                try:
                    _write_cache(_cache_path(folder, method), key, arrays)
                except OSError as e:  # a read-only corpus still retrieves, only slower
                    warnings.warn(f"could not store embeddings in {folder}: {e}", RetrievalWarning,
                                  stacklevel=3)
        else:
            stats["read"] += 1
        if method == "classical" and len(getattr(demo, "stages", ())) > 1:
            arrays = dict(arrays, later=[_stage_entry(st.context, options, held_out=True)
                                         for st in demo.stages[1:]])
        entries.append(arrays)
    return entries, stats


_STAGE_ENTRIES: Dict[tuple, dict] = {}  # later stages' descriptors, by context and options


def _stage_entry(context: Observation, options: RetrievalOptions, held_out: bool) -> dict:
    """The classical descriptors of a later stage's ``context`` (:func:`_compute`), with the
    held object's pixels left out (``held_out``: nearer than
    :data:`litebot.stages.HELD_DEPTH_M`) or as captured; computed once a process (a corpus
    holds a few such contexts)."""
    key = (_key("classical", context, options), held_out)
    if key not in _STAGE_ENTRIES:
        from .estimate import without_near
        from .stages import HELD_DEPTH_M

        obs = without_near(context, HELD_DEPTH_M) if held_out else context
        _STAGE_ENTRIES[key] = _compute("classical", obs, options)
    return _STAGE_ENTRIES[key]


def ensure_embeddings(corpus, method: str = "classical", recompute: bool = False,
                      options: Optional[RetrievalOptions] = None, **overrides) -> dict:
    """Compute and store every demonstration's descriptors for ``method`` once (thesis 5.3).

    Each lands in ``<demo folder>/embeddings/<method>-v<version>.npz`` with the key
    ``<method>-v<version>:<context hash>[:<weights id>]``; a file whose key differs (the context
    was re-recorded, the weights changed) is recomputed.

    Parameters
    ----------
    corpus : Corpus or str or Path
        A corpus read from disk, or its folder.
    method : {"classical", "dino"}
    recompute : bool
        Recompute even when the cache is fresh.
    options : RetrievalOptions, optional
        As for :func:`retrieve` (``vit_weights`` for DINO).
    **overrides
        Fields of :class:`RetrievalOptions` to change (``vit_weights=PATH``).

    Returns
    -------
    dict
        ``{"read": n, "computed": n, "paths": [...]}``.
    """
    corpus = _as_corpus(corpus)
    if not isinstance(corpus, Corpus):
        raise RetrievalError("ensure_embeddings needs a corpus on disk (a Corpus or a folder); a list "
                             "of demonstrations has no folders to store them in")
    _check_corpus(corpus.demos)
    options = _options(options, overrides)
    folders = _demo_folders(corpus)
    model = _dino_model(options) if method == "dino" else None
    _, stats = _entries(corpus.demos, folders, method, options, recompute, model)
    stats["paths"] = [str(_cache_path(folders[d.name], method)) for d in corpus.demos if d.name in folders]
    return stats


# -- the interface ---------------------------------------------------------------------------

def _as_corpus(corpus):
    if isinstance(corpus, (str, os.PathLike)):
        return load_corpus(corpus)
    if isinstance(corpus, Corpus):
        return corpus
    if isinstance(corpus, Demonstration):
        return [corpus]
    return list(corpus)


def _check_corpus(demos: Sequence[Demonstration]) -> None:
    if len(demos) == 0:
        raise RetrievalError("the corpus holds no demonstrations: record one per task "
                             "(data/record_demos.py) or pass the folder that holds them")
    renderers = sorted({d.meta.renderer for d in demos})
    if len(renderers) > 1:
        by = {r: [d.name for d in demos if d.meta.renderer == r] for r in renderers}
        raise RetrievalError(f"the corpus mixes renderers {by}: their colours differ, so their images "
                             "cannot be compared; keep one renderer per corpus (data/demos_<renderer>)")
    sizes = sorted({tuple(d.meta.image_size) for d in demos})
    if len(sizes) > 1:
        warnings.warn(f"the corpus mixes image sizes {sizes}; the classical descriptors are metric and "
                      "cope, but re-record at one size for DINO", RetrievalWarning, stacklevel=3)


def _low_message(method, names, scores) -> str:
    threshold = LOW_SCORE[method]
    if scores[0] >= threshold:
        return ""
    return (f"no demonstration resembles the live view closely: the best, {names[0]!r}, scores "
            f"{scores[0]:.2f} < {threshold} ({method}); it is used anyway, but the corpus may lack "
            "this task: record a demonstration for it")


def retrieve(corpus, live: Observation, method: str = "classical",
             options: Optional[RetrievalOptions] = None, **overrides) -> Ranking:
    """Rank a corpus of demonstrations against the live wrist view (thesis 3.4).

    Parameters
    ----------
    corpus : Corpus, list of Demonstration, str or Path
        The demonstrations, or the folder holding them. Descriptors of a corpus on disk are
        cached in each demonstration's folder (:func:`ensure_embeddings`).
    live : Observation
        The live capture: rgb and, for "classical", metric depth, K and far.
    method : {"classical", "dino"}
    options : RetrievalOptions, optional
        classical: ``top_k`` (3) demonstrations re-ranked by ORB/GMS, ``rerank`` (True),
        ``rerank_weight`` (0.3), ``rerank_same_blob`` (True: only demonstrations whose best
        pair is the leader's live blob are re-ranked), ``near_m`` (:data:`NEAR_M`), ``appearance_power``
        (:data:`APPEARANCE_POWER`), ``cluster_m``, ``min_area_m2``, ``margin_m`` (see
        :func:`describe_blobs`). dino: ``vit_weights`` (path of a DINO checkpoint),
        ``arch`` ("vit_base8" unless the file says), ``threads``. Both: ``write_cache`` (True).
    **overrides
        Fields of :class:`RetrievalOptions` to change: ``retrieve(corpus, live, near_m=0.18)``.

    Returns
    -------
    Ranking
        Every demonstration, best first; ``message`` warns when the best score is low.

    Raises
    ------
    RetrievalError
        An empty corpus, one mixing renderers, an unknown method, an unknown option, DINO
        without weights.
    """
    t_start = time.perf_counter()
    if method not in METHODS:
        raise RetrievalError(f"unknown method {method!r}; choose one of {METHODS}")
    options = _options(options, overrides)
    corpus = _as_corpus(corpus)
    demos = list(corpus.demos if isinstance(corpus, Corpus) else corpus)
    _check_corpus(demos)
    if live.renderer != demos[0].meta.renderer:
        warnings.warn(f"the live view comes from renderer {live.renderer!r}, the corpus from "
                      f"{demos[0].meta.renderer!r}: colours differ", RetrievalWarning, stacklevel=2)
    folders = _demo_folders(corpus) if isinstance(corpus, Corpus) else {}
    seconds, model = {}, None
    if method == "dino":
        t0 = time.perf_counter()
        model = _dino_model(options)  # once per call, for the corpus and the live view
        seconds["load"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    entries, stats = _entries(demos, folders, method, options, model=model)
    seconds["descriptors"] = time.perf_counter() - t0
    names = [d.name for d in demos]
    if method == "classical":
        scores, detail = _classical(live, entries, seconds, options)
        detail["shift"] = {names[i]: v for i, v in detail["shift"].items()}
    else:
        scores, detail = _dino(live, entries, seconds, model)
    detail["cache"] = stats
    order = np.argsort(-scores, kind="stable")
    names_sorted = tuple(names[i] for i in order)
    scores_sorted = scores[order]
    seconds["total"] = time.perf_counter() - t_start
    message = _low_message(method, names_sorted, scores_sorted)
    if method == "classical" and len(detail["live_blobs"]) == 0:
        message = ("nothing stands above the table in the live view (no depth foreground): every "
                   "score is 0; point the camera at the object and capture again")
    return Ranking(method, names_sorted, scores_sorted, seconds, message, detail)


def _shifts(live: BlobDescriptor, shape: np.ndarray, owner: np.ndarray, which: np.ndarray) -> dict:
    """How far each demonstration's object seems to have moved on the table: from its context's
    blob nearest the live blob of its best pair to that blob (for a blob of several parts, its
    footprint point nearest, as :func:`_proximity` measures), metres; ``{demo index: (dx, dy)}``
    for the demonstrations with a pair."""
    out = {}
    for i, b in enumerate(which):
        rows = np.flatnonzero(owner == i)
        if b < 0 or not len(rows):
            continue
        here = live.shape[b, 7:9]
        if live.shape[b, 3] > 0 and live.nearest is not None and len(live.nearest[b]):
            gaps = ((live.nearest[b][:, None, :] - shape[None, rows, 7:9]) ** 2).sum(-1)
            k, j = np.unravel_index(np.argmin(gaps), gaps.shape)
            here, there = live.nearest[b][k], shape[rows[j], 7:9]
        else:
            there = shape[rows[np.argmin(((shape[rows, 7:9] - here) ** 2).sum(-1))], 7:9]
        out[int(i)] = tuple(float(v) for v in here - there)
    return out


def _second_look(view: Observation, entry: dict, context: Observation,
                 options: RetrievalOptions) -> float:
    """One demonstration's second-look score: the better of two tests of the view against its
    context, each weighing what it sees by how near it stands to where the demonstration had
    its object (:func:`_proximity`).

    * The blobs, as :func:`shortlist_scores`: the best live blob's likeness to the context's
      times its proximity and salience.
    * The ORB + GMS matches with the context: ``n / (n + GMS_HALF)`` for ``n`` matches, times
      the proximity of the matched points' median on the table to the median of their
      context ends. From the context's own viewpoint a textured object matches its context
      well (the jenga block's print: 28-55 matches), and the matches land on the object alone,
      where clutter touching it in the image spoils its blob's colours and moves its centroid.
    """
    from litebot.lifting import lift_matches

    blobs = describe_blobs(view, **options.blob_options())
    if len(blobs) == 0 or len(entry["colour"]) == 0:
        return 0.0
    near_m = options.near_m
    like = np.exp(-_pair_distance(blobs.colour, blobs.shape, entry["colour"], entry["shape"]))
    like = like ** options.appearance_power
    near = _proximity(blobs.shape, entry["shape"], near_m, blobs.nearest)
    score = float((like * near * _salience(blobs.shape)[:, None]).max())
    uv_v, uv_c = _gms_matches(*_orb(view), view.rgb.shape[:2], entry["orb_uv"], entry["orb_desc"],
                              tuple(int(v) for v in entry["image_shape"]))
    if len(uv_v) >= 3:
        lifted = lift_matches(uv_v, uv_c, view.depth, context.depth, view.K, context.K,
                              view.X_WC, context.X_WC, far=view.far)
        if len(lifted) >= 3:
            moved = np.median(lifted.p_live_W[:, :2], axis=0) - np.median(lifted.p_demo_W[:, :2], axis=0)
            n = len(lifted)
            score = max(score, n / (n + GMS_HALF) * float(_halving(moved @ moved, near_m)))
    return score


def confirm(corpus, ranking: Ranking, views: Dict[str, Observation],
            options: Optional[RetrievalOptions] = None, **overrides) -> Ranking:
    """Re-rank the leading demonstrations of a classical ``ranking`` on second looks: each
    from its own start pose, where its context was captured (thesis 3.2.4).

    The first look, from above the middle of every start pose, sees each object from afar and
    often cut by the image's border or touching another in the image (a jenga block beside a
    duck scored as the mug); it chooses well among the unlikely but ranks the leaders poorly.
    A second look from a demonstration's start pose moved by how far its object seems to have
    moved (:meth:`litebot.bot.LiteBot.second_look_pose`) sees the object as its context saw
    it, so what the object is, how near it stands to where that demonstration had it and how
    central and whole it is in view compare like with like (:func:`_second_look`).

    Parameters
    ----------
    corpus : Corpus, list of Demonstration, str or Path
    ranking : Ranking
        From :func:`retrieve` with ``method="classical"``.
    views : dict of str -> Observation or sequence of Observation
        A capture for each demonstration to re-rank, from its start pose (``context.X_WE``)
        or near it; for a demonstration of several stages, one per stage, each from its
        stage's context pose (the first from near its start pose, as a single stage's),
        combined by :func:`stage_score`.
    options : RetrievalOptions, optional
        ``near_m``, ``appearance_power``, ``cluster_m``, ``min_area_m2``, ``margin_m`` are
        read, as :func:`retrieve`.
    **overrides
        Fields of :class:`RetrievalOptions` to change.

    Returns
    -------
    Ranking
        The demonstrations of ``views`` first, by their second-look score (best first), then
        the rest in their first order with their first scores scaled below the last of those;
        ``detail["confirm"]`` maps each looked-at name to its second-look score, and
        ``detail["stage_scores"]`` a demonstration of several stages to each stage's.
    """
    if ranking.method != "classical":
        raise RetrievalError(f"confirm re-ranks a classical ranking, not {ranking.method!r}")
    options = _options(options, overrides)
    t_start = time.perf_counter()
    corpus = _as_corpus(corpus)
    demos = {d.name: d for d in (corpus.demos if isinstance(corpus, Corpus) else corpus)}
    unknown = sorted(set(views) - set(demos))
    if unknown:
        raise RetrievalError(f"no demonstrations named {unknown} in the corpus to confirm")
    folders = _demo_folders(corpus) if isinstance(corpus, Corpus) else {}
    looked = [n for n in ranking.names if n in views]
    entries, _ = _entries([demos[n] for n in looked], folders, "classical", options)
    second, staged = {}, {}
    for name, entry in zip(looked, entries):
        view = views[name]
        if isinstance(view, (list, tuple)):
            stages = demos[name].stages
            scores = [_second_look(view[0], entry, demos[name].context, options)] + [
                _second_look(v, _stage_entry(st.context, options, held_out=False), st.context,
                             options)
                for v, st in zip(view[1:], stages[1:])]
            staged[name] = scores
            second[name] = stage_score(scores, options.stage_presence)
        else:
            second[name] = _second_look(view, entry, demos[name].context, options)
    first = sorted(looked, key=lambda n: -second[n])
    rest = [n for n in ranking.names if n not in views]
    floor = min(second.values()) if second else 1.0
    top = max((ranking.score_of(n) for n in rest), default=0.0)
    scale = 0.999 * floor / top if top > 0 else 0.0
    names = tuple(first + rest)
    scores = np.array([second[n] for n in first] + [ranking.score_of(n) * scale for n in rest])
    seconds = dict(ranking.seconds, confirm=time.perf_counter() - t_start)
    detail = dict(ranking.detail or {}, confirm=second, first_look=dict(zip(ranking.names,
                                                                              map(float, ranking.scores))))
    if staged:
        detail["stage_scores"] = staged
    return Ranking(ranking.method, names, scores, seconds, _low_message("classical", names, scores),
                   detail)


def stage_score(scores: Sequence[float], presence: float = 0.3) -> float:
    """A demonstration's score from its stages' ``scores`` (the first stage's first): their
    sum when every stage scores at least ``presence`` (each object it works on stands where it
    should, so it explains more of the scene than any one of their single tasks), else the
    weakest one (an object it needs is missing: below a single task's on any one of them).

    Examples
    --------
    >>> stage_score([0.8])
    0.8
    >>> round(stage_score([0.8, 0.6]), 6), round(stage_score([0.8, 0.15]), 6)
    (1.4, 0.15)
    """
    scores = [max(0.0, float(v)) for v in scores]
    if len(scores) == 1:
        return scores[0]
    return sum(scores) if min(scores) >= presence else min(scores)


def stack_entries(entries: List[dict]):
    """Stack per-demonstration blob descriptors: (colour (B, C), shape (B, S), owner (B,))."""
    colour = np.concatenate([e["colour"] for e in entries]) if entries else np.zeros((0, N_COLOUR))
    shape = np.concatenate([e["shape"] for e in entries]) if entries else np.zeros((0, len(SHAPE_FIELDS)))
    owner = np.concatenate([np.full(len(e["colour"]), i) for i, e in enumerate(entries)]).astype(int)
    return colour, shape, owner


def _later_stage_scores(blobs: BlobDescriptor, entries: List[dict], first: np.ndarray,
                        options: RetrievalOptions) -> Dict[int, list]:
    """``{demo index: [first stage's score, later stages' ...]}`` of the shortlist, for the
    demonstrations of several stages: each later stage's context blobs against the look's, as
    :func:`shortlist_scores` scores a demonstration's (combined by :func:`stage_score`)."""
    out = {}
    for i, e in enumerate(entries):
        later = e.get("later") or []
        if not later:
            continue
        scores = [float(first[i])]
        for st in later:
            owner = np.zeros(len(st["colour"]), int)
            scores.append(float(shortlist_scores(blobs, st["colour"], st["shape"], owner, 1,
                                                 options.near_m, options.appearance_power)[0]))
        out[i] = scores
    return out


def _classical(live, entries, seconds, options: RetrievalOptions):
    t0 = time.perf_counter()
    blobs = describe_blobs(live, **options.blob_options())
    seconds["live_blobs"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    colour, shape, owner = stack_entries(entries)
    short, which = shortlist_scores(blobs, colour, shape, owner, len(entries),
                                    options.near_m, options.appearance_power,
                                    return_blobs=True)
    staged = _later_stage_scores(blobs, entries, short, options)
    for i, scores in staged.items():
        # any of its objects in view brings a demonstration of several stages forward: the
        # look from above the middle sees a small first object poorly (a lego brick at the
        # view's edge), and the second looks, stage by stage, decide (stage_score)
        short[i] = float(sum(scores))
    seconds["shortlist"] = time.perf_counter() - t0
    detail = {"shortlist": short.copy(), "live_blobs": blobs, "gms": {},
              "shift": _shifts(blobs, shape, owner, which)}
    if staged:
        detail["shortlist_stages"] = staged
    if not options.rerank or len(blobs) == 0:
        return short, detail
    t0 = time.perf_counter()
    beta = float(options.rerank_weight)
    k = min(int(options.top_k), len(entries))
    top = np.argsort(-short, kind="stable")[:k]
    if options.rerank_same_blob:
        # ORB + GMS tell what a blob is, not which of several objects is meant (that is where
        # they stand): only demonstrations whose best pair is the leader's live blob compete.
        # Otherwise a textured distractor near its own place (the lego, 18 matches) outvotes
        # the plain jenga block that stands where the jenga was shown (0 matches from afar).
        top = top[which[top] == which[top[0]]]
    detail["rerank_blob"] = int(which[top[0]]) if len(top) else -1
    uv_l, d_l = _orb(live)
    scores = (1.0 - beta) * short
    for i in top:
        e = entries[i]
        n = _gms_count(uv_l, d_l, live.rgb.shape[:2], e["orb_uv"], e["orb_desc"],
                       tuple(int(v) for v in e["image_shape"]))
        detail["gms"][int(i)] = n
        scores[i] += beta * n / (n + GMS_HALF)
    seconds["rerank"] = time.perf_counter() - t0
    return scores, detail


# -- DINO ------------------------------------------------------------------------------------

def _dino_model(options: RetrievalOptions):
    from litebot import vit

    return vit.load_dino(options.vit_weights, arch=options.arch, threads=options.threads)


def _dino(live, entries, seconds, model):
    from litebot import vit

    t0 = time.perf_counter()
    q = vit.embed(model, live.rgb)[0]
    seconds["embed_live"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    E = np.stack([e["embedding"] for e in entries])
    scores = vit.cosine_similarity(q[None], E)[0]
    seconds["compare"] = time.perf_counter() - t0
    return scores, {"weights": model.weights_id}


def similarity_matrix(corpus, lives: Sequence[Observation], method: str = "classical",
                      options: Optional[RetrievalOptions] = None, **overrides):
    """Scores of every live view (rows) against every demonstration (columns, corpus order).

    ``options`` and ``overrides`` as for :func:`retrieve`.

    Returns
    -------
    names : tuple of str
    S : ndarray of shape (len(lives), len(names))
    rankings : list of Ranking
    """
    corpus = _as_corpus(corpus)
    demos = list(corpus.demos if isinstance(corpus, Corpus) else corpus)
    names = tuple(d.name for d in demos)
    options = _options(options, overrides)
    rankings = [retrieve(corpus, obs, method, options) for obs in lives]
    S = np.array([[r.score_of(n) for n in names] for r in rankings])
    return names, S, rankings
