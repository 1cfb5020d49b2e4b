"""The object's motion between a demonstration capture and a live one: thesis 3.6-3.8 made accurate.

The thesis's vision pipeline (3.9, Algorithm 2 lines 4-7) detects ORB keypoints on both images,
matches them by brute force, keeps the matches GMS and the outlier filter believe (3.7.2), lifts
both ends to world coordinates and solves the modified Kabsch-Umeyama (3.8, Algorithm 1). On
plain simulated objects that is where it fails: the lego's studs repeat four times (4 of 84 GMS
matches right, the rotation 87-94 degrees off) and the plain red mug has nothing to match at all
(0 of 87 right, 22-47 degrees off); the mug's yaw is told by its handle, which is in the depth.
(Those counts were taken with this module's first version and their settings were not kept;
notebook 07 measures the mug again on the shipped demonstration and trial ``mug-1`` of
``data/suites/thesis.json``: 17 of 90 cross-checked matches within 1 cm of the truth, and none
of the 3 that GMS keeps.)

:func:`estimate_motion` therefore runs the thesis's stages and then lets the depth decide:

1. foreground from depth on both captures (:mod:`litebot.foreground`, a stand-in for the
   segmentation map of 5.2), used as the keypoint detection mask;
2. ORB (3.7.1), brute force with cross-check, GMS, optionally the thesis's outlier filter and a
   segmentation filter (sim labels or the depth foreground, 5.2);
3. lifting to the world frame with each capture's camera pose (3.8);
4. a robust solve: RANSAC over Algorithm 1 with an inlier distance in metres, then a refit;
5. ICP of the demonstration's object points onto the live ones, in the world frame, about the
   table normal (world z). Reliable keypoints start it alone, and a trimmed fit within
   ``icp_accept_m`` keeps their estimate. Otherwise ICP starts from a fan of yaws as well; the
   keypoint start is kept when the keypoints were reliable and its residual is as low as the
   fan's (a symmetric shape such as the jenga block fits as well turned by 180 degrees; only its
   texture tells), else the fan's best wins.

Captures larger than ``detect_size`` (512) are detected at that scale, so ORB sees the same
structures at 1024 as at 512 and costs the same. The object's points are the foreground
component (clustered by proximity, so a domino line is one object) holding most keypoint
inliers, or the largest near the image centre; both clouds are clipped to what the other view
could see, since objects may stand partly out of frame.

The result ``X_motion`` maps demonstration-scene world points onto live-scene world points: the
object's motion ``X_WO_live X_WO_demo^-1``. Moving the end effector by it is trajectory transfer.
The demonstration's side (foreground, keypoints, object points) is computed once per
demonstration by :func:`prepare_demo`.
"""

from __future__ import annotations

import time
from collections import OrderedDict
from dataclasses import dataclass, field, replace

import cv2
import numpy as np

from litebot.camera import project_points, transform_points
from litebot.foreground import Foreground, foreground_from_depth
from litebot.icp import ICPResult, NearestPoints, icp, yaw_fan
from litebot.kabsch import Alignment, modified_kabsch_umeyama, ransac_kabsch
from litebot.keypoints import THESIS_ORB, Features, detect
from litebot.lifting import Lifted, lift_matches
from litebot.matching import Matches, match_pipeline, segmentation_filter
from litebot.retrieval import ALIKE_COLOUR, ALIKE_LOG_HEIGHT, colour_histogram
from litebot.rotations import planar_yaw

SEGMENTATION_SOURCES = ("none", "sim", "depth")


@dataclass(frozen=True)
class EstimateConfig:
    """Every threshold of :func:`estimate_motion`; the defaults are tuned for accuracy, then speed.

    Attributes
    ----------
    method : {"orb", "sift"}
        Keypoint detector (3.7.1).
    features : dict
        Detector parameters (see :func:`litebot.keypoints.detect`). Inside the foreground mask a
        few hundred ORB features cover a tabletop object; the thesis used 10,000 on the whole image.
        FAST's threshold at 1 rather than 0 keeps exactly the same keypoints and descriptors on
        both captures of the five thesis objects at 512 and 1024, in about 70 % of the time
        (measured at 512: domino 7.6 to 5.3 ms, mug 4.6 to 3.5 ms); at 2 they start to differ.
    mask_keypoints : bool
        Detect only on the (dilated) depth foreground.
    mask_dilate_px : int
        Dilation of the detection mask, pixels: keeps corners on the object's outline.
    crop_margin_px : int
        Detection runs on the mask's bounding box grown by this margin (ORB's patches and
        pyramid borders need it), pixels of the detection scale.
    detect_size : int or None
        Captures whose longer side exceeds this are detected on a crop shrunk by
        ``detect_size / max(H, W)`` and the keypoints scaled back: at 1024 ORB then sees the
        structures it sees at 512 (measured: 4 mug inliers at full resolution, 18 shrunk) in a
        quarter of the pixels. None detects at full resolution.
    cross_check : bool
        Mutual nearest neighbours only (brute force, 3.7.2).
    ratio : float or None
        Lowe's ratio test, e.g. 0.8; None skips it.
    use_gms : bool
        Grid-based Motion Statistics (3.7.2).
    gms : dict
        :func:`litebot.matching.gms` parameters (with_rotation, with_scale, threshold_factor,
        implementation: our numpy GMS by default, ``"opencv"`` for ``cv2.xfeatures2d.matchGMS``).
    use_outlier_filter : bool
        The thesis's outlier filter on match directions (3.7.2).
    outlier : dict
        Its threshold and max_share (0.05 and 30 % in the thesis).
    segmentation : {"none", "sim", "depth"}
        Segmentation filter (5.2): the simulator's body ids, the depth foreground, or none.
    foreground : dict
        :func:`litebot.foreground.foreground_from_depth` parameters (margin, ...).
    ransac : bool
        RANSAC over Algorithm 1 (else Algorithm 1 on every lifted match, as the thesis).
    inlier_distance_m : float
        RANSAC inlier distance, metres.
    ransac_iterations : int
        Number of RANSAC triples at most.
    ransac_confidence : float or None
        RANSAC stops drawing once the chance that none of its triples was clean, at the best
        inlier share so far, is below ``1 - ransac_confidence`` (adaptive RANSAC,
        :func:`litebot.kabsch.ransac_kabsch`): 25 triples where four pairs in five agree,
        instead of all 200. None draws them all.
    min_inliers : int
        Fewer keypoint inliers than this and the keypoints are not trusted with the yaw.
    min_inlier_share : float
        Likewise for the inlier share of the lifted matches.
    use_icp : bool
        Geometric refinement with ICP on the foreground depth points.
    n_yaw : int
        Yaw hypotheses of the ICP fan about world z.
    icp_points, icp_coarse_points : int
        Source subsample of ICP's refinement and of its coarse stage over all hypotheses.
    icp_iterations, icp_coarse_iterations : int
        Their iteration caps (5 coarse iterations rank the fan as well as 8 did on the five
        thesis objects, ICP alone, at 512 and 1024).
    icp_tolerance_m : float
        ICP stops once its trimmed RMS changes by less than this in an iteration, metres. At
        10 um the fits of the five thesis objects end within a millimetre of those at 1 um
        (``benchmarks/vision_stages.py``), in half the iterations: a sphere's or a
        cylinder's fit slides about its axis of symmetry without changing the RMS, and at
        1 um ran to the cap.
    icp_trim : float
        Share of closest pairs the final ICP fits (trimmed ICP: partial views, perspective).
    icp_fan_trim : float
        The same for ranking the yaw fan. Untrimmed: the mug's handle is under a tenth of its
        points, and a 0.9 trim drops exactly the pairs that tell the yaw (measured: 125 degrees
        off with 0.9, within 1 with 1.0, ICP alone on the red mug).
    icp_fan_iterations : int
        Refinement iterations of the fan's winner before the final trimmed refinement.
    point_stride : int
        Smallest stride of the pixel grid the foreground is lifted on; a larger object gets a
        larger stride, so that about ``4 * icp_points`` points are lifted.
    cluster_m : float
        Foreground pixels closer than about this in the image (at the object's depth) belong to
        one object: a domino line (4 cm spacing) is one cluster.
    part_m : float
        The same for the parts of an object: the demonstration's object is counted in parts
        this far apart (a domino line has ten, a mug one). A live view of a one-part object is
        clustered at this distance instead of ``cluster_m``, so that a distractor or clutter a
        few centimetres from it is not merged into it.
    near_m : float or None
        After the decision, the live points farther than this from every demonstration point
        moved by the estimate are dropped and ICP refines once more (metres): a distractor or
        clutter touching the object shares its cluster and pulls the fit. None skips it.
    redecide_share : float
        When fewer than this share of a one-part object's live points lie within its reach of
        where the fit put it, another object shares its cluster: the fit is decided again on
        the points within reach (:func:`_within_reach`).
    prefer_prior_m : float
        The ICP fan's hypotheses within this coarse RMS of the best count as equally good, and
        of them the one nearest the caller's ``prior`` wins (:func:`litebot.icp.icp`): the
        closed loop passes the motion the arm has already made, so a symmetric object's yaw
        stays put from one iteration to the next.
    shape_pick : bool
        Without keypoint inliers to say which live cluster is the object, choose the one whose
        height and footprint are most like the demonstration object's (discounted by its
        distance from the image centre), rather than the largest.
    covisible : bool
        Clip each cloud to what the other camera could see under the estimate, then refine.
    border_px : int
        Margin of that visibility test, pixels.
    keypoint_tolerance_m : float
        The keypoint-started ICP is kept if its residual exceeds the fan's by at most this.
    icp_accept_m : float or None
        Reliable keypoints whose trimmed ICP refinement fits within this RMS are kept without
        running the yaw fan (which costs more than the rest of ICP); None always runs the fan.
    free_space_m : float
        A point of one cloud moved by the estimate contradicts the other capture when that camera
        saw farther than the point by more than this, metres (it saw through where the point
        would be: free space).
    free_space_share : float
        The chosen fit is questioned when more than this share of either cloud's covisible points
        contradicts the other capture (a repeating pattern slid by one period leaves an object
        where the other view saw empty table: the domino line's end).
    hypotheses : int
        Then up to this many further hypotheses come from sequential RANSAC over the cross-checked
        matches on the foreground (without GMS, which keeps next to nothing on small repeated
        objects), each refined by ICP; 0 turns the check off.
    hypothesis_rms_m : float
        A hypothesis replaces the chosen fit when it contradicts the captures less and its ICP
        RMS is at most this much worse, metres.
    slide_m : tuple of float
        Further hypotheses for an object of several parts: the chosen fit slid along the live
        object's long axis on the table by each of these offsets (metres, both ways), refined by
        ICP. Keypoints on identical
        repeated parts (the dominoes, 4 cm apart) and ICP alike settle one period off; the
        matches then propose only slid placements too, so the shifts are tried directly. An
        empty tuple turns them off.
    n_turns : int
        Further hypotheses for an object of one part: the chosen fit turned about the vertical
        in this many equal steps (0 turns them off), refined by ICP (see ``turn_refine``).
        A body of revolution seen from the same place relative to it gives the same partial
        cloud, so a mug fitted with its handle on the wrong side fits its body *tighter* than
        the true pose does (measured: 0.5 mm against 3.9 mm trimmed RMS, 92 % against 55 % of
        points within 4 mm), and its keypoints, on a rim that looks the same turned, agree.
        Only free space tells: the wrong handle stands where the live camera saw table
        (6-10 % of the points, against 1-2 % for the true pose).
    twin_deg : float
        A one-part object's fit that turns more than this (degrees) from the caller's ``prior``
        (decided by keypoints, ICP or a match hypothesis) is tried a quarter, a half and three
        quarters of a turn about the object's vertical, nearest the prior first; the first that
        fits within ``keypoint_tolerance_m`` of its RMS, contradicts the captures no more, and
        turns less from the prior replaces it (:func:`_twin_near_prior`). A symmetric object (the 2x2 lego brick, the jenga block, the
        ball) has equal poses a quarter or a half turn apart, and its symmetric texture lets
        the keypoints agree with any of them; chasing the one farther round turns the arm by up
        to 180 degrees, out of its reach near the table's far edge. 0 turns it off.
    turn_refine : int
        The turns are refined together for a few iterations (as the ICP fan is); this many of
        them, those then contradicting the captures least, are refined fully and judged. All
        twelve by default: before refinement the turn nearest the truth need not contradict
        least (a mug's: 18 % against 5-6 % for three wrong turns, 0.4 % once refined).
    turn_share : float
        A turned hypothesis replaces the chosen fit when its free-space share is at most this
        and at most half the chosen fit's, whatever its RMS (see ``n_turns``).
    slide_evidence : tuple of 3 floats
        For an object of several parts, a slid placement is also judged as it is, without ICP
        (see :func:`_judge_slides`): it replaces a fit contradicting more than ``[0]`` of the
        captures' points when it contradicts at most ``free_space_share``, at least ``[1]`` of
        its demonstration points fall in the live view, and at least ``[2]`` of those lie within
        5 mm of a live point.
    min_depth_m : float or None
        Pixels nearer the camera than this (metres) hold no measurement for the estimate: an
        object held in the fingers, which moves with the wrist camera and says nothing of the
        scene (a later stage of a multi-stage demonstration, thesis 5.1; :func:`without_near`).
        None keeps every pixel.
    seed : int
        Seed of every random subsample (RANSAC, ICP, plane fit).
    """

    method: str = "orb"
    features: dict = field(default_factory=lambda: dict(nfeatures=500, fastThreshold=1))
    mask_keypoints: bool = True
    mask_dilate_px: int = 3
    crop_margin_px: int = 40
    detect_size: int | None = 512
    cross_check: bool = True
    ratio: float | None = None
    use_gms: bool = True
    gms: dict = field(default_factory=lambda: dict(with_rotation=True, threshold_factor=6.0))
    use_outlier_filter: bool = False
    outlier: dict = field(default_factory=lambda: dict(threshold=0.05, max_share=0.3))
    segmentation: str = "depth"
    foreground: dict = field(default_factory=dict)
    ransac: bool = True
    inlier_distance_m: float = 0.005
    ransac_iterations: int = 200
    ransac_confidence: float | None = 0.999999
    min_inliers: int = 12
    min_inlier_share: float = 0.3
    use_icp: bool = True
    n_yaw: int = 12
    icp_points: int = 300
    icp_coarse_points: int = 100
    icp_iterations: int = 15
    icp_coarse_iterations: int = 5
    icp_tolerance_m: float = 1e-5
    icp_trim: float = 0.9
    icp_fan_trim: float = 1.0
    icp_fan_iterations: int = 3
    point_stride: int = 2
    cluster_m: float = 0.05
    part_m: float = 0.01
    near_m: float | None = 0.01
    redecide_share: float = 0.8
    prefer_prior_m: float = 0.0003
    shape_pick: bool = True
    covisible: bool = True
    border_px: int = 4
    keypoint_tolerance_m: float = 0.001
    icp_accept_m: float | None = 0.003
    free_space_m: float = 0.01
    free_space_share: float = 0.02
    hypotheses: int = 4
    hypothesis_rms_m: float = 0.001
    slide_m: tuple = (0.04, 0.08, 0.12)
    n_turns: int = 12
    twin_deg: float = 45.0
    turn_refine: int = 12
    turn_share: float = 0.03
    slide_evidence: tuple = (0.1, 0.5, 0.3)
    min_depth_m: float | None = None
    seed: int = 0

    def __post_init__(self):
        if self.segmentation not in SEGMENTATION_SOURCES:
            raise ValueError(f"segmentation must be one of {SEGMENTATION_SOURCES}, "
                             f"got {self.segmentation!r}")

    @property
    def needs_foreground(self) -> bool:
        return self.mask_keypoints or self.use_icp or self.segmentation == "depth"


#: The thesis's configuration (3.7, 4.2): ORB with 10,000 features and FAST's threshold at 0 on the
#: whole image, brute force with cross-check, GMS with rotation (OpenCV's matchGMS, as the thesis
#: ran it), the outlier filter (at 0.05 rad and 30 %: our values, the thesis's text gives none),
#: Algorithm 1 on every lifted match; no RANSAC, no depth mask, no ICP.
THESIS = EstimateConfig(features=dict(THESIS_ORB), mask_keypoints=False, use_outlier_filter=True,
                        segmentation="none", ransac=False, use_icp=False, min_inliers=3,
                        min_inlier_share=0.0,
                        gms=dict(with_rotation=True, threshold_factor=6.0, implementation="opencv"))


@dataclass(frozen=True)
class ObjectCloud:
    """Foreground pixels of one capture lifted to the world, with their cluster labels.

    Attributes
    ----------
    p_W : ndarray of shape (N, 3)
        Points of the foreground on a grid of ``point_stride`` pixels, world frame, metres.
    uv : ndarray of shape (N, 2)
        Their pixels (continuous coordinates).
    label : ndarray of shape (N,), int
        Proximity cluster of each point (1..n).
    cells : ndarray of shape (ceil(H / cell), ceil(W / cell)), int32
        Cluster label of each ``cell`` x ``cell`` block of pixels (0 where no foreground is near).
    cell : int
        Side of those blocks, pixels.
    mask : ndarray of bool, shape (H, W)
        The foreground the points came from.
    height : ndarray of shape (N,), float32
        Each point's height above the table plane (the foreground's), metres.
    """

    p_W: np.ndarray
    uv: np.ndarray
    label: np.ndarray
    cells: np.ndarray
    cell: int
    mask: np.ndarray
    height: np.ndarray

    def label_at(self, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """Cluster labels of pixels ``(rows, cols)`` (integer arrays), 0 off the foreground."""
        return self.cells[rows // self.cell, cols // self.cell] * self.mask[rows, cols]


@dataclass(frozen=True)
class DemoFeatures:
    """The demonstration's side of :func:`estimate_motion`, computed once per demonstration.

    Attributes
    ----------
    foreground : Foreground or None
        Depth foreground of the demonstration capture (None when the config needs none).
    features : Features
        Its keypoints.
    cloud : ObjectCloud or None
        Its foreground points.
    seconds : dict of str -> float
        Wall time of each step.
    message : str
        Why the demonstration cannot be used, when it cannot. Falsy then.
    parts : int
        Parts of the demonstration's object, ``part_m`` apart (ten dominoes, one mug).
    looks : dict of int -> tuple
        For each cluster of ``cloud`` with at least 10 points, by its label: its number of
        points, its :func:`_shape` and its :func:`_colour`, which :func:`_object_points` compares
        the live clusters with (measured once here rather than in every estimate).
    """

    foreground: Foreground | None
    features: Features
    cloud: ObjectCloud | None
    seconds: dict
    message: str = ""
    parts: int = 1
    looks: dict = field(default_factory=dict)

    def __bool__(self) -> bool:
        return not self.message


@dataclass(frozen=True)
class MotionEstimate:
    """Outcome of :func:`estimate_motion`.

    Attributes
    ----------
    X_motion : ndarray of shape (4, 4)
        Maps demonstration-scene world points onto live-scene ones: the object's motion
        ``X_WO_live X_WO_demo^-1``. Identity on failure.
    R : ndarray of shape (3, 3)
        Its rotation.
    t : ndarray of shape (3,)
        Its translation column, metres (the motion about the world origin).
    decided : str
        ``"keypoints"`` (the yaw came from the keypoint solve, perhaps refined by ICP), ``"icp"``
        (from the ICP yaw fan), ``"hypotheses"`` (the free-space check replaced that fit with a
        match or slide hypothesis, refined by ICP), ``"slid"`` (with a repeated object's slid
        placement or line hypothesis as it is, :func:`_judge_slides`, :func:`_line_hypotheses`),
        ``"turned"`` (with a one-part object's fit turned about the vertical and refined by ICP,
        :func:`_judge_turns`), ``"symmetric"`` (that fit's equal twin a quarter, half or
        three-quarter turn nearer the caller's prior, :func:`_twin_near_prior`) or ``""`` on
        failure.
    counts : OrderedDict of str -> int
        Keypoints and matches after each stage, lifted pairs, inliers, cloud sizes.
    seconds : OrderedDict of str -> float
        Wall time of each stage run here (the demonstration's side is in ``demo.seconds``).
    n_inliers : int
        Keypoint inliers of the solve.
    inlier_share : float
        Their share of the lifted matches.
    rms_keypoints : float
        RMS of the solve on its inliers, metres (``inf`` without one).
    rms_icp : float
        Trimmed RMS of the chosen ICP fit, metres (``inf`` without ICP).
    residuals : dict of str -> float
        Coarse ICP residual of the fan's best start (``"fan"``) and of the keypoint start
        (``"keypoints"``, when the keypoints were reliable), metres.
    alignment : Alignment or None
    icp : ICPResult or None
        The chosen ICP fit.
    matches : Matches or None
    lifted : Lifted or None
        The kept matches lifted to 3-D (:func:`~litebot.lifting.lift_matches`), which the solve's
        ``alignment.inliers`` index; None without matches.
    foreground : Foreground or None
        The live capture's depth foreground (None when the config needs none), for a caller
        that measures on the same object pixels (:func:`litebot.align.view_error_mm`).
    message : str
        Why nothing could be estimated, when nothing could. Falsy then.
    """

    X_motion: np.ndarray
    decided: str
    counts: OrderedDict
    seconds: OrderedDict
    n_inliers: int = 0
    inlier_share: float = 0.0
    rms_keypoints: float = float("inf")
    rms_icp: float = float("inf")
    residuals: dict = field(default_factory=dict)
    alignment: Alignment | None = None
    icp: ICPResult | None = None
    matches: Matches | None = None
    lifted: Lifted | None = None
    foreground: Foreground | None = None
    message: str = ""

    @property
    def R(self) -> np.ndarray:
        return self.X_motion[:3, :3]

    @property
    def t(self) -> np.ndarray:
        return self.X_motion[:3, 3]

    def __bool__(self) -> bool:
        return not self.message


# -- the per-capture steps ---------------------------------------------------------------------

def _foreground(obs, config: EstimateConfig) -> Foreground:
    return foreground_from_depth(obs.depth, obs.K, far=obs.far,
                                 **{"rng": config.seed, **config.foreground})


def _detect(rgb, fg: Foreground | None, config: EstimateConfig) -> Features:
    """Keypoints inside the foreground dilated by ``config.mask_dilate_px`` (anywhere without a
    foreground or with ``mask_keypoints`` off), detected on the crop of the mask's bounding box
    (plus a margin for the descriptor patches) and reported in full-image pixels: ORB's pyramid
    then costs the object's area, not the image's, and so does the dilation. Images larger than
    ``config.detect_size`` are detected at that scale (the crop is shrunk, the keypoints scaled
    back), so a 1024 capture shows ORB the structures of a 512 one."""
    if fg is None or not config.mask_keypoints:
        return detect(rgb, config.method, None, **config.features)
    box = _bounds(fg.mask)
    if box is None:
        return detect(rgb, config.method, fg.mask, **config.features)
    h, w = fg.mask.shape
    s = min(1.0, config.detect_size / max(h, w)) if config.detect_size else 1.0
    # the dilated mask's bounding box, grown by the margin
    m = config.mask_dilate_px + int(np.ceil(config.crop_margin_px / s))
    r0, r1 = max(0, box[0] - m), min(h, box[1] + m)
    c0, c1 = max(0, box[2] - m), min(w, box[3] + m)
    img, sub = rgb[r0:r1, c0:c1], _dilated(fg.mask[r0:r1, c0:c1], config.mask_dilate_px)
    if s < 1.0:
        size = (max(1, round((c1 - c0) * s)), max(1, round((r1 - r0) * s)))
        img = cv2.resize(img, size, interpolation=cv2.INTER_AREA)
        sub = cv2.resize(sub, size, interpolation=cv2.INTER_NEAREST)
    f = detect(np.ascontiguousarray(img), config.method, sub, **config.features)
    if s < 1.0:  # continuous pixel coordinates scale linearly (centres at +0.5 at both scales)
        scale = np.array([(c1 - c0) / img.shape[1], (r1 - r0) / img.shape[0]])
        f = replace(f, uv=f.uv * scale, size=f.size * scale.mean())
    return replace(f, uv=f.uv + np.array([c0, r0], float), image_shape=(h, w))


def _bounds(mask: np.ndarray):
    """``(row0, row1, col0, col1)``, the half-open bounding box of a boolean mask; None if empty."""
    rows = np.flatnonzero(mask.any(axis=1))
    if len(rows) == 0:
        return None
    cols = np.flatnonzero(mask.any(axis=0))
    return rows[0], rows[-1] + 1, cols[0], cols[-1] + 1


def _dilated(mask: np.ndarray, px: int) -> np.ndarray:
    """The mask as uint8, dilated by a ``2 px + 1`` square (a crop of it is the crop of the
    dilated whole as long as the crop reaches ``px`` beyond the mask's pixels)."""
    mask = mask.astype(np.uint8)
    return cv2.dilate(mask, np.ones((2 * px + 1, 2 * px + 1), np.uint8)) if px > 0 else mask


def _cloud(obs, fg: Foreground, config: EstimateConfig, cluster_m: float | None = None) -> ObjectCloud:
    """Lift the foreground on a pixel grid and label its proximity clusters (pixels closer
    than ``cluster_m``, default ``config.cluster_m``, join one)."""
    mask = fg.mask
    h, w = mask.shape
    box = _bounds(mask)
    r0, r1, c0, c1 = box if box is not None else (0, 0, 0, 0)
    # A grid stride that leaves about 4 x icp_points points: ICP subsamples anyway. The grid
    # (rows and columns multiples of s) is read over the bounding box only.
    s = max(int(config.point_stride),
            int(np.sqrt(np.count_nonzero(mask[r0:r1, c0:c1]) / max(1, 4 * config.icp_points))))
    top, left = r0 - r0 % s, c0 - c0 % s
    rows, cols = np.nonzero(mask[top:r1:s, left:c1:s])
    rows, cols = rows * s + top, cols * s + left
    z = obs.depth[rows, cols].astype(float)
    K = obs.K
    uv = np.stack([cols + 0.5, rows + 0.5], axis=1)
    p_C = np.stack([(uv[:, 0] - K[0, 2]) / K[0, 0] * z, (uv[:, 1] - K[1, 2]) / K[1, 1] * z, z], 1)
    p_W = p_C @ obs.X_WC[:3, :3].T + obs.X_WC[:3, 3]
    # Cluster by proximity on a coarse grid: dilating by half the cluster distance (at the
    # foreground's median depth) joins pixels closer than it, e.g. the ten separate bodies of a
    # domino line. Cells of g pixels keep the dilation kernel small.
    depth = float(np.median(z)) if len(z) else 1.0
    r_px = 0.5 * (config.cluster_m if cluster_m is None else cluster_m) * K[0, 0] / depth
    g = max(1, int(r_px // 4))
    coarse = np.zeros((-(-h // g), -(-w // g)), np.uint8)
    if box is not None:
        # A cell is set when any of its pixels is: a g x g dilation anchored at the cell's corner,
        # read at the corners (OpenCV's separable max filter; the image edge replicates), over
        # the cells the bounding box touches.
        a0, b0 = r0 // g, c0 // g
        block = mask[a0 * g:r1, b0 * g:c1].view(np.uint8)
        coarse[a0:a0 + -(-block.shape[0] // g), b0:b0 + -(-block.shape[1] // g)] = cv2.dilate(
            block, np.ones((g, g), np.uint8), anchor=(0, 0),
            borderType=cv2.BORDER_REPLICATE)[::g, ::g] if g > 1 else block
    r = max(1, int(round(r_px / g)))
    cells = _join_cells(coarse, r, None if box is None else (r0 // g, (r1 - 1) // g + 1,
                                                             c0 // g, (c1 - 1) // g + 1))
    return ObjectCloud(p_W, uv, cells[rows // g, cols // g], cells, g, mask, fg.height[rows, cols])


def _join_cells(coarse: np.ndarray, r: int, box) -> np.ndarray:
    """Labels (int32, the shape of ``coarse``) of the 8-connected parts of the occupied
    cells ``coarse`` (uint8) dilated by a disc of radius ``r`` cells, 0 where none reaches.

    Only the cells of ``box`` (``(row0, row1, col0, col1)``, half-open, holding every occupied
    one; None when none is) grown by ``r`` can be set: the dilation and the labelling run on
    them alone, at 512 px with one-pixel cells a tenth of the image. The crop starts on even
    rows and columns, so that OpenCV's labelling, which scans 2 x 2 blocks, numbers the parts
    in the order it does on the whole image."""
    h, w = coarse.shape
    cells = np.zeros((h, w), np.int32)
    if box is None:
        return cells
    a0, a1 = max(0, box[0] - r - 1), min(h, box[1] + r + 1)
    b0, b1 = max(0, box[2] - r - 1), min(w, box[3] + r + 1)
    a0, b0 = a0 - a0 % 2, b0 - b0 % 2
    disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
    joined = cv2.dilate(coarse[a0:a1, b0:b1], disc)
    cells[a0:a1, b0:b1] = cv2.connectedComponents(joined, connectivity=8)[1]
    return cells


def _shape(cloud: ObjectCloud, keep: np.ndarray) -> np.ndarray:
    """Height above the table (95th percentile) and the two planar extents (2 standard
    deviations along the principal axes on the table) of the points ``keep``, metres."""
    xy = cloud.p_W[keep, :2] - cloud.p_W[keep, :2].mean(axis=0)
    extents = 2.0 * np.sqrt(np.maximum(np.linalg.eigvalsh(xy.T @ xy / max(len(xy), 1)), 0.0))
    height = np.nanpercentile(cloud.height[keep], 95) if np.isfinite(cloud.height[keep]).any() else 0.0
    return np.array([height, extents[1], extents[0]])


def _colour(cloud: ObjectCloud, keep: np.ndarray, rgb: np.ndarray) -> np.ndarray:
    """The colour histogram (:func:`litebot.retrieval.colour_histogram`) of the points ``keep``."""
    uv = cloud.uv[keep].astype(int)
    return colour_histogram(rgb[uv[:, 1], uv[:, 0]])


def _pick_object(cloud: ObjectCloud, uv_inliers: np.ndarray | None, shape,
                 like: np.ndarray | None = None, like_colour: np.ndarray | None = None,
                 rgb: np.ndarray | None = None) -> np.ndarray:
    """Points of the object of interest: the cluster holding most keypoint inliers, else the
    cluster most like ``like`` (the demonstration object's :func:`_shape`; when None, the
    largest) and, given ``like_colour`` and the capture's ``rgb``, like its colour (a ball
    beside a domino line half out of view is as tall, and nearer the centre), discounted by its
    distance from the image centre."""
    if len(cloud.label) == 0:
        return np.zeros(0, bool)
    if uv_inliers is not None and len(uv_inliers) >= 3:
        h, w = cloud.mask.shape
        c = np.clip(np.floor(uv_inliers[:, 0]).astype(int), 0, w - 1)
        r = np.clip(np.floor(uv_inliers[:, 1]).astype(int), 0, h - 1)
        hits = cloud.label_at(r, c)
        hits = hits[hits > 0]
        if len(hits):
            return cloud.label == np.bincount(hits).argmax()
    ids, counts = np.unique(cloud.label, return_counts=True)
    centre = np.array([shape[1], shape[0]]) / 2.0
    score = []
    for i, n in zip(ids, counts):
        d = np.linalg.norm(cloud.uv[cloud.label == i].mean(axis=0) - centre) / np.linalg.norm(centre)
        if like is not None and n < 10:
            n = 0.0  # a speck of a few points (depth noise above the table margin) is no object
        elif like is not None:
            # log-ratios of height and extents: a distractor twice the object's size scores e^-0.7
            ratio = np.log(np.maximum(_shape(cloud, cloud.label == i), 1e-3) / np.maximum(like, 1e-3))
            uv = cloud.uv[cloud.label == i]
            if (uv.min(axis=0) < 3).any() or (uv.max(axis=0) > centre * 2 - 3).any():
                # cut by the image border (the first dominoes of a line moved half out of view):
                # its extents are only lower bounds, so being smaller costs nothing
                ratio[1:] = np.maximum(ratio[1:], 0.0)
            n = float(np.exp(-np.abs(ratio).sum()))
            if like_colour is not None and rgb is not None:
                hist = _colour(cloud, cloud.label == i, rgb)  # Hellinger distance, weighted as
                n *= float(np.exp(-COLOUR_WEIGHT * np.sqrt(max(0.0, 1.0 - hist @ like_colour))))
        score.append(n / (1.0 + 4.0 * d * d))
    return cloud.label == ids[int(np.argmax(score))]


def _alike_parts(keep: np.ndarray, fine: ObjectCloud, rgb: np.ndarray, height: float,
                 colour: np.ndarray) -> np.ndarray:
    """``keep`` (a cluster of a line of parts, joined at ``cluster_m``) without the parts of
    ``fine`` (the same points clustered at ``part_m``) that look unlike the demonstration's
    parts: colour histograms farther than ``ALIKE_COLOUR`` (Hellinger) or heights a factor 1.6
    apart (``ALIKE_LOG_HEIGHT``), the rule :func:`litebot.retrieval.describe_blobs` joins parts by. A ball beside a domino line
    whose first dominoes are half out of view joins the line's cluster in the image; this
    takes it out. Returns ``keep`` unchanged when no part is alike."""
    out = np.zeros_like(keep)
    for i in np.unique(fine.label[keep]):
        part = keep & (fine.label == i)
        if part.sum() < 10:
            continue
        h = np.nanpercentile(fine.height[part], 95) if np.isfinite(fine.height[part]).any() else 0.0
        d = np.sqrt(max(0.0, 1.0 - _colour(fine, part, rgb) @ colour))
        if d < ALIKE_COLOUR and abs(np.log(max(h, 1e-3) / max(height, 1e-3))) < ALIKE_LOG_HEIGHT:
            out |= part
    return out if out.any() else keep


#: weight of the colour histograms' Hellinger distance in :func:`_pick_object` (retrieval's)
COLOUR_WEIGHT = 3.0


def _visible(p_W: np.ndarray, obs, border: int) -> np.ndarray:
    """Which points ``p_W`` project in front of the camera into the pixels the capture took
    (:attr:`~litebot.robot.Observation.window`, the whole image by default), ``border`` pixels
    in from its edges."""
    uv, z = project_points(p_W, obs.K, obs.X_WC)
    h, w = obs.depth.shape
    r0, r1, c0, c1 = getattr(obs, "window", None) or (0, h, 0, w)
    return ((z > 0) & (uv[:, 0] >= c0 + border) & (uv[:, 0] < c1 - border)
            & (uv[:, 1] >= r0 + border) & (uv[:, 1] < r1 - border))


def without_near(obs, min_depth_m: float | None):
    """``obs`` with its depth set to 0 (no measurement, as outside a capture's window) where it
    is nearer than ``min_depth_m``: the held object of a later stage
    (:attr:`EstimateConfig.min_depth_m`); ``obs`` itself when None or nothing is that near."""
    if min_depth_m is None:
        return obs
    near = (obs.depth > 0) & (obs.depth < min_depth_m)
    if not near.any():
        return obs
    return replace(obs, depth=np.where(near, np.float32(0.0), obs.depth).astype(obs.depth.dtype))


def prepare_demo(obs_demo, config: EstimateConfig = EstimateConfig()) -> DemoFeatures:
    """The demonstration's foreground, keypoints and foreground points, once per demonstration.

    Parameters
    ----------
    obs_demo : Observation
        The demonstration's capture (rgb, metric depth, K, X_WC, far).
    config : EstimateConfig
        Must be the one later given to :func:`estimate_motion`.

    Returns
    -------
    DemoFeatures
        Falsy, with a message, when the capture has no foreground (and the config needs one) or
        no keypoints.
    """
    seconds = OrderedDict()
    fg = cloud = None
    obs_demo = without_near(obs_demo, config.min_depth_m)
    if config.needs_foreground:
        t0 = time.perf_counter()
        fg = _foreground(obs_demo, config)
        seconds["foreground"] = time.perf_counter() - t0
        if not fg or not fg.mask.any():
            msg = fg.message or "nothing stands above the table"
            return DemoFeatures(fg, _no_features(obs_demo, config), None, seconds,
                                f"demonstration: no foreground ({msg})")
    t0 = time.perf_counter()
    feats = _detect(obs_demo.rgb, fg, config)
    seconds["orb"] = time.perf_counter() - t0
    parts, looks = 1, {}
    if config.use_icp:
        t0 = time.perf_counter()
        cloud = _cloud(obs_demo, fg, config)
        obj = _pick_object(cloud, None, obs_demo.depth.shape)
        if obj.any():
            fine = _cloud(obs_demo, fg, config, cluster_m=config.part_m).label[obj]
            sizes = np.bincount(fine)
            parts = int(np.count_nonzero(sizes >= 0.02 * obj.sum()))  # specks are no parts
        if config.shape_pick:
            looks = _looks(cloud, obs_demo.rgb)
        seconds["cloud"] = time.perf_counter() - t0
    msg = "" if feats or config.use_icp else f"demonstration: no keypoints ({feats.message})"
    return DemoFeatures(fg, feats, cloud, seconds, msg, max(parts, 1), looks)


def _looks(cloud: ObjectCloud, rgb: np.ndarray) -> dict:
    """:attr:`DemoFeatures.looks` of ``cloud``: label -> (points, :func:`_shape`, :func:`_colour`)
    of each cluster of at least 10 points."""
    ids, counts = np.unique(cloud.label, return_counts=True)
    out = {}
    for i, n in zip(ids.tolist(), counts.tolist()):
        if n >= 10:
            keep = cloud.label == i
            out[i] = (n, _shape(cloud, keep), _colour(cloud, keep, rgb))
    return out


def _look(demo: DemoFeatures, keep: np.ndarray, rgb: np.ndarray) -> tuple:
    """(:func:`_shape`, :func:`_colour`) of the demonstration points ``keep``, one whole
    cluster of ``demo.cloud`` as :func:`_pick_object` returns it: from ``demo.looks`` when
    they are there, else measured."""
    labels = demo.cloud.label[keep]
    if len(labels):
        n, shape, colour = demo.looks.get(int(labels[0]), (-1, None, None))
        if n == len(labels):  # all of that cluster, so exactly the points measured
            return shape, colour
    return _shape(demo.cloud, keep), _colour(demo.cloud, keep, rgb)


def _no_features(obs, config) -> Features:
    return detect(np.zeros(obs.rgb.shape[:2], np.uint8), config.method, **config.features)


# -- the estimate ------------------------------------------------------------------------------

#: The estimate's wall-time keys for the stages of :func:`litebot.matching.match_pipeline`
#: (brute force with its cross check and ratio test count as ``"matching"``).
_MATCH_SECONDS = {"brute_force": "matching", "cross_check": "matching", "ratio": "matching",
                  "gms": "gms", "segmentation": "segmentation", "outlier": "outlier"}


def _match(f_live, f_demo, obs_live, obs_demo, fg_live, fg_demo, config) -> Matches:
    """Brute force, GMS, the segmentation filter and the outlier filter as ``config`` chooses
    (3.7.2, 5.2): :func:`litebot.matching.match_pipeline`, the pipeline notebooks 05-06 teach;
    the segmentation filter's labels are the simulator's (``"sim"``) or the depth foregrounds
    (``"depth"``)."""
    seg_l = seg_d = bg = None
    if config.segmentation == "sim":
        if obs_live.segmentation is None or obs_demo.segmentation is None:
            raise ValueError("segmentation='sim' needs the simulator's label maps; "
                             "use 'depth' with a real camera")
        seg_l, seg_d, bg = obs_live.segmentation, obs_demo.segmentation, -1
    elif config.segmentation == "depth":
        seg_l, seg_d, bg = fg_live.mask, fg_demo.mask, False
    return match_pipeline(f_live, f_demo, cross_check=config.cross_check, ratio=config.ratio,
                          use_gms=config.use_gms, gms_params=config.gms, seg_live=seg_l,
                          seg_demo=seg_d, seg_background=bg,
                          use_outlier_filter=config.use_outlier_filter,
                          outlier_params=config.outlier)


def _match_seconds(matches: Matches) -> OrderedDict:
    """Wall time of the matching stages under the estimate's names (:data:`_MATCH_SECONDS`)."""
    out = OrderedDict(matching=0.0)
    for name, s in matches.seconds.items():
        key = _MATCH_SECONDS.get(name, name)
        out[key] = out.get(key, 0.0) + s
    return out


def _solve(lifted, config) -> Alignment:
    if config.ransac:
        return ransac_kabsch(lifted.p_live_W, lifted.p_demo_W, config.inlier_distance_m,
                             iterations=config.ransac_iterations, rng=config.seed,
                             confidence=config.ransac_confidence)
    return modified_kabsch_umeyama(lifted.p_live_W, lifted.p_demo_W)


def _icp(src, dst, X_init, n_yaw, config, prior=None) -> ICPResult:
    """The yaw fan (``n_yaw > 1``, untrimmed, short refinement) or the final trimmed refinement."""
    fan = n_yaw > 1
    return icp(src, dst, X_init, n_yaw=n_yaw, trim=config.icp_fan_trim if fan else config.icp_trim,
               coarse_points=config.icp_coarse_points,
               coarse_iterations=config.icp_coarse_iterations, max_points=config.icp_points,
               max_iterations=config.icp_fan_iterations if fan else config.icp_iterations,
               tolerance=config.icp_tolerance_m, rng=config.seed, prior=prior,
               prefer_m=config.prefer_prior_m)


def _refine_covisible(res, src, dst, obs_live, obs_demo, config) -> ICPResult:
    """Clip both clouds to what the other camera could see under ``res`` and refine once."""
    if not (res and config.covisible):
        return res
    keep_s = _visible(transform_points(res.X, src), obs_live, config.border_px)
    keep_d = _visible(transform_points(np.linalg.inv(res.X), dst), obs_demo, config.border_px)
    if keep_s.mean() > 0.98 and keep_d.mean() > 0.98:
        return res
    if keep_s.sum() < 10 or keep_d.sum() < 10:
        return res
    again = _icp(src[keep_s], dst[keep_d], res.X, 1, config)
    return again if again else res


def _near_points(res, src, dst, config) -> np.ndarray | None:
    """Which live points lie within ``config.near_m`` of the demonstration points moved by
    ``res``; None when that cannot be asked (no fit, no ``near_m``, too few points)."""
    if not res or config.near_m is None or len(dst) < 10:
        return None
    dist, _ = NearestPoints(transform_points(res.X, src)).query(dst)
    keep = dist < config.near_m
    return keep if keep.sum() >= 10 else None


def _within_reach(res, src, dst, margin_m: float = 0.01) -> np.ndarray | None:
    """Which live points lie, on the table, within the demonstration object's reach (its
    points' largest distance from their centroid, plus ``margin_m``) of where ``res`` puts
    that centroid: a test that does not depend on the fit's yaw. None without a fit."""
    if not res or len(dst) < 10 or len(src) < 3:
        return None
    c = src.mean(axis=0)
    reach = float(np.linalg.norm(src[:, :2] - c[:2], axis=1).max()) + margin_m
    keep = np.linalg.norm(dst[:, :2] - transform_points(res.X, c[None])[0, :2], axis=1) <= reach
    return keep if keep.sum() >= 10 else None


def _refine_near(res, src, dst, config) -> ICPResult:
    """Refine ``res`` on the live points within ``config.near_m`` of the moved demonstration
    points, when some lie farther (another object in the same cluster)."""
    keep = _near_points(res, src, dst, config)
    if keep is None or keep.mean() > 0.95:
        return res
    again = _icp(src, dst[keep], res.X, 1, config)
    return again if again else res


def _icp_decide(src, dst, X_kp, config, prior=None):
    """ICP from the keypoint estimate ``X_kp`` (None when unreliable) and, unless that fits
    within ``config.icp_accept_m``, from the yaw fan (near-ties going to the one nearest
    ``prior``); returns (fit, decided, residuals)."""
    if X_kp is not None and config.icp_accept_m is not None:
        refined = _icp(src, dst, X_kp, 1, config)
        if refined and refined.rms <= config.icp_accept_m:
            return refined, "keypoints", {"keypoints": refined.rms}
    # One fan for both starts: with reliable keypoints its hypothesis 0 is the keypoint estimate.
    fan = _icp(src, dst, X_kp, config.n_yaw, config, prior)
    decided = "icp"
    residuals = {"fan": float(fan.residuals.min()) if fan else float("inf")}
    if X_kp is not None and fan:
        residuals["keypoints"] = float(fan.residuals[0])
        if fan.hypothesis == 0:
            decided = "keypoints"
        elif fan.residuals[0] <= fan.residuals[fan.hypothesis] + config.keypoint_tolerance_m:
            # A shape symmetric in depth (the jenga block turned by 180 degrees) fits as well
            # either way; only the keypoints (its texture) tell which, so keep their yaw.
            decided = "keypoints"
    if not fan:
        return fan, decided, residuals
    return _icp(src, dst, X_kp if decided == "keypoints" else fan.X, 1, config), decided, residuals


def _seen_through(p_W: np.ndarray, obs, tol: float, kernel: int = 5) -> tuple:
    """(contradicting, covisible) counts of points ``p_W`` in the capture ``obs``: covisible
    where they project into the image in front of the camera, contradicting where every depth
    of the ``kernel``-pixel neighbourhood lies farther than the point by ``tol`` (the camera saw
    through where the point would be; the neighbourhood forgives silhouettes)."""
    uv, z = project_points(p_W, obs.K, obs.X_WC)
    h, w = obs.depth.shape
    ok = (z > 0) & (uv[:, 0] >= 0) & (uv[:, 0] < w) & (uv[:, 1] >= 0) & (uv[:, 1] < h)
    if not ok.any():
        return 0, 0
    rows, cols = uv[ok, 1].astype(int), uv[ok, 0].astype(int)
    # A min filter over the points' bounding box grown by the kernel's reach: the same values
    # there as over the whole image (OpenCV's erode ignores what lies outside either), in a
    # fraction of the pixels.
    r = kernel // 2
    r0, c0 = max(0, rows.min() - r), max(0, cols.min() - r)
    box = obs.depth[r0:min(h, rows.max() + 1 + r), c0:min(w, cols.max() + 1 + r)]
    nearest = cv2.erode(box, np.ones((kernel, kernel), np.uint8))
    seen = nearest[rows - r0, cols - c0]
    # a pixel without a measurement (depth 0: outside a capture's window) is no view at all
    known = box[rows - r0, cols - c0] > 0
    return int(np.count_nonzero((seen > z[ok] + tol) & known)), int(np.count_nonzero(known))


def free_space_share(X: np.ndarray, src: np.ndarray, dst: np.ndarray, obs_live, obs_demo,
                     tol: float = 0.01) -> float:
    """How much of the two clouds the estimate ``X`` (demo world to live world) puts where the
    other camera saw empty space: the larger share over the demo points ``src`` moved into the
    live capture and the live points ``dst`` moved back into the demo capture.

    ICP and a one-sided nearest-neighbour error only ask that each demo point find a live one;
    an extra live object where the demo view showed table costs them nothing. This test charges
    it, so it tells a repeating pattern's true placement from one slid by a period when one of
    the views sees the pattern's end (the first domino of a line and the table before it).
    """
    c_s, n_s = _seen_through(transform_points(X, src), obs_live, tol)
    c_d, n_d = _seen_through(transform_points(np.linalg.inv(X), dst), obs_demo, tol)
    return max(c_s / max(n_s, 1), c_d / max(n_d, 1))


def _match_hypotheses(matches: Matches | None, fg_live, fg_demo, obs_live, obs_demo,
                      config: EstimateConfig) -> list:
    """Motions proposed by sequential RANSAC over the cross-checked matches whose both ends lie
    on the foreground, GMS left out: each round's inliers are removed before the next, so each
    placement of a repeated object that several matches agree on is proposed once."""
    if matches is None or len(matches.query) < 3 or fg_live is None or fg_demo is None:
        return []
    keep = matches.masks.get("cross_check", np.ones(len(matches.query), bool)).copy()
    keep &= segmentation_filter(matches.uv_live, matches.uv_demo, fg_live.mask, fg_demo.mask,
                                False)
    if keep.sum() < 3:
        return []
    lifted = lift_matches(matches.uv_live[keep], matches.uv_demo[keep], obs_live.depth,
                          obs_demo.depth, obs_live.K, obs_demo.K, obs_live.X_WC, obs_demo.X_WC,
                          far=obs_live.far)
    P, Q = lifted.p_live_W, lifted.p_demo_W
    alive, out = np.ones(len(P), bool), []
    for k in range(config.hypotheses):
        if alive.sum() < 3:
            break
        idx = np.flatnonzero(alive)
        a = ransac_kabsch(P[idx], Q[idx], config.inlier_distance_m,
                          iterations=config.ransac_iterations, rng=config.seed + k)
        if not a:
            break
        out.append(a.as_matrix())
        alive[idx[a.inliers]] = False
    return out


def _slide_hypotheses(X: np.ndarray, dst: np.ndarray, offsets) -> list:
    """``X`` slid on the table along the long axis of the live points ``dst`` by +- each offset
    (metres): the placements of a repeated pattern one, two, three periods off."""
    if not offsets or len(dst) < 10:
        return []
    axis = np.r_[_line_axis(dst), 0.0]
    out = []
    for d in offsets:
        for sign in (1.0, -1.0):
            shifted = X.copy()
            shifted[:3, 3] += sign * d * axis
            out.append(shifted)
    return out


def _judge_turns(chosen, share, src, dst, obs_live, obs_demo, config):
    """The chosen fit turned about the vertical (a coarse yaw fan of ``config.n_turns``
    steps, :func:`litebot.icp.yaw_fan`), the ``config.turn_refine`` turns contradicting the
    captures least refined by ICP: the one contradicting them least wins when that is at most
    ``config.turn_share`` and half of ``share``, the chosen fit's. ``(fit, share)``, or None.
    RMS is no judge here (see ``EstimateConfig.n_turns``)."""
    if not config.n_turns or len(dst) < 10 or len(src) < 10:
        return None
    fan, _ = yaw_fan(src, dst, chosen.X, n_yaw=config.n_turns, trim=config.icp_trim,
                     points=config.icp_coarse_points, iterations=config.icp_coarse_iterations,
                     rng=config.seed)
    raw = [free_space_share(X, src, dst, obs_live, obs_demo, config.free_space_m) for X in fan[1:]]
    best, best_share = None, min(config.turn_share, 0.5 * share)
    for k in np.argsort(raw, kind="stable")[:config.turn_refine]:
        fit = _refine_covisible(_icp(src, dst, fan[1 + k], 1, config), src, dst, obs_live,
                                obs_demo, config)
        if not fit:
            continue
        s = free_space_share(fit.X, src, dst, obs_live, obs_demo, config.free_space_m)
        if s <= best_share:
            best, best_share = fit, s
    return None if best is None else (best, best_share)


def _wrap(angle: float) -> float:
    return float(np.angle(np.exp(1j * angle)))


def _twin_near_prior(chosen, src, dst, obs_live, obs_demo, config, prior, share=None):
    """``chosen`` turned by a quarter, a half or three quarters of a turn about the vertical
    through the live object's centre, nearest the ``prior``'s yaw first, refined by ICP: the
    first that fits as well (``config.keypoint_tolerance_m``), contradicts the captures no more
    (:func:`free_space_share`) and ends nearer the prior's yaw, or None (see
    ``EstimateConfig.twin_deg``). Nothing is tried when ``chosen`` turns within ``twin_deg``
    of the prior. ``share`` is ``chosen``'s :func:`free_space_share` when the caller has it."""
    if prior is None or not chosen or not config.twin_deg or len(src) < 10 or len(dst) < 10:
        return None
    yaw_prior = planar_yaw(prior[:3, :3])
    gap = _wrap(planar_yaw(chosen.X[:3, :3]) - yaw_prior)
    if abs(gap) <= np.radians(config.twin_deg):
        return None
    centre = transform_points(chosen.X, src).mean(axis=0)
    for turn in sorted((k * np.pi / 2 for k in (1, 2, 3)), key=lambda t: abs(_wrap(gap + t))):
        if abs(_wrap(gap + turn)) >= abs(gap):
            break
        c, s = np.cos(turn), np.sin(turn)
        T = np.eye(4)
        T[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
        T[:3, 3] = centre - T[:3, :3] @ centre
        fit = _refine_covisible(_icp(src, dst, T @ chosen.X, 1, config), src, dst, obs_live,
                                obs_demo, config)
        if (not fit or fit.rms > chosen.rms + config.keypoint_tolerance_m
                or abs(_wrap(planar_yaw(fit.X[:3, :3]) - yaw_prior)) >= abs(gap)):
            continue
        if share is None:
            share = free_space_share(chosen.X, src, dst, obs_live, obs_demo, config.free_space_m)
        if free_space_share(fit.X, src, dst, obs_live, obs_demo,
                            config.free_space_m) <= max(config.free_space_share, share):
            return fit
    return None


def _main_part(dst: np.ndarray, src: np.ndarray, part_m: float) -> np.ndarray:
    """Which live points ``dst`` (N, 3) belong to a one-part object: the largest group of points
    within ``part_m`` of each other on the table, and any other group whose centre lies within
    the demonstration object's reach (``src``'s largest distance from its centroid) of that
    group's centre. The live cluster is grown in the image, where clutter touching the object's
    silhouette joins it though it stands apart on the table. Boolean array of shape (N,)."""
    keep = np.ones(len(dst), bool)
    if len(dst) < 20 or len(src) < 3:
        return keep
    # groups of occupied cells of half ``part_m`` on the table, touching at a side or corner
    # (points within ``part_m`` of each other, where a cloud is dense; a few milliseconds
    # where linking every pair of points took ten times that)
    ij = np.floor((dst[:, :2] - dst[:, :2].min(axis=0)) / (0.5 * part_m)).astype(int)
    grid = np.zeros(tuple(ij.max(axis=0) + 1), np.uint8)
    grid[ij[:, 0], ij[:, 1]] = 1
    n, cells = cv2.connectedComponents(grid, connectivity=8)
    n, label = n - 1, cells[ij[:, 0], ij[:, 1]] - 1
    if n == 1:
        return keep
    sizes = np.bincount(label, minlength=n)
    main = int(np.argmax(sizes))
    centre = dst[label == main, :2].mean(axis=0)
    reach = float(np.linalg.norm(src[:, :2] - src[:, :2].mean(axis=0), axis=1).max())
    near = [k for k in range(n)
            if np.linalg.norm(dst[label == k, :2].mean(axis=0) - centre) <= reach]
    return np.isin(label, near)


def _part_centres(p: np.ndarray, part_m: float, min_share: float = 0.02) -> np.ndarray:
    """Centroids of the parts of the points ``p`` (N, 3): points within ``part_m`` of each other
    on the table join one part; parts with fewer than ``min_share`` of the points are specks.
    Returns an ndarray of shape (P, 3), largest part first."""
    if len(p) < 3:
        return np.zeros((0, 3))
    p = p[::max(1, len(p) // 400)]  # a few hundred points find the parts; all of them, slowly
    n, label = _components(p[:, :2], part_m)
    sizes = np.bincount(label, minlength=n)
    keep = [k for k in np.argsort(-sizes, kind="stable") if sizes[k] >= min_share * len(p)]
    return np.array([p[label == k].mean(axis=0) for k in keep]).reshape(-1, 3)


def _components(p: np.ndarray, radius: float) -> tuple:
    """Connected parts of the points ``p`` (N, D), two points joined when within ``radius``:
    (number of parts, part label of each point (N,), numbered in order of first point).

    All pairwise distances at once: the callers pass a few hundred points, where this is
    cheaper than a tree, and it keeps scipy (about 40 MiB resident) out of the process."""
    near = ((p[:, None, :] - p[None, :, :]) ** 2).sum(axis=-1) <= radius * radius
    label = np.full(len(p), -1)
    n = 0
    for seed in range(len(p)):
        if label[seed] >= 0:
            continue
        label[seed] = n
        front = np.array([seed])
        while len(front):
            reached = near[front].any(axis=0) & (label < 0)
            label[reached] = n
            front = np.flatnonzero(reached)
        n += 1
    return n, label


def _line_axis(points: np.ndarray) -> np.ndarray | None:
    """Unit direction on the table of the long axis of ``points`` (P, 3); None for fewer than 2."""
    if len(points) < 2:
        return None
    xy = points[:, :2] - points[:, :2].mean(axis=0)
    _, vecs = np.linalg.eigh(xy.T @ xy)
    return vecs[:, -1]  # eigh sorts ascending: the last is the long axis


def _line_hypotheses(src: np.ndarray, dst: np.ndarray, part_m: float,
                     prior: np.ndarray | None = None) -> list:
    """Placements of a line of identical parts: the demonstration's line turned onto the live
    line's direction (either way along it), with its first part on each live part in turn.

    Keypoints and ICP settle a domino line anywhere along it, and sometimes end for end or
    upside down (a thin box fits itself so); ICP from the true placement drifts off it too,
    between two partial views. These are built from the parts alone, for the free-space
    judge (:func:`_judge_slides`); motions about the vertical only, the table being shared.

    With a ``prior`` (the motion the arm has made so far), only the direction nearer its yaw is
    tried: when the line's far end is out of view, the line end for end contradicts nothing
    either."""
    c_s, c_d = _part_centres(src, part_m), _part_centres(dst, part_m)
    a_s, a_d = _line_axis(c_s), _line_axis(c_d)
    if a_s is None or a_d is None:
        return []
    first = c_s[np.argmin(c_s[:, :2] @ a_s)]  # the demonstration's line, from one end
    base = np.arctan2(a_d[1], a_d[0]) - np.arctan2(a_s[1], a_s[0])
    yaws = [base, base + np.pi]
    if prior is not None:
        turn = planar_yaw(prior[:3, :3])
        yaws = [min(yaws, key=lambda a: abs(_wrap(a - turn)))]
    out = []
    for yaw in yaws:
        c, s = np.cos(yaw), np.sin(yaw)
        R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        for target in c_d:
            X = np.eye(4)
            X[:3, :3] = R
            X[:2, 3] = target[:2] - (R @ first)[:2]
            out.append(X)
    return out


def _judge_slides(slides, share, src, dst, obs_live, obs_demo, config):
    """The best of the slid placements ``slides`` of a repeated object, judged as they are:
    ``(fit, free-space share)``, or None when none convinces.

    The demonstration's close view of a domino line sees the first domino's top and the second
    one's face; a live view a period off sees a top and a face too, further along, so a fit
    that lands there is tighter than the true one, whose points lie on faces the live view saw
    from another side (measured: 1.1 mm against 2.5-6 mm RMS). ICP from the true placement
    drifts back. What tells them apart is free space: the slid fit leaves a domino where the
    live view saw table (35-40 % of the points), the true one none. So a slid placement wins on
    free space, with two checks that it is evidence and not empty space: most of its points
    fall in the live view, and enough of them lie on live points."""
    need_share, need_visible, need_near = config.slide_evidence
    if share <= need_share or len(dst) < 10:
        return None
    tree, best, best_key = NearestPoints(dst), None, None
    for X in slides:
        moved = transform_points(X, src)
        seen = _visible(moved, obs_live, config.border_px)
        if seen.mean() < need_visible:
            continue
        dist, _ = tree.query(moved[seen])
        near = float((dist < 0.005).mean())
        if near < need_near:
            continue
        s = free_space_share(X, src, dst, obs_live, obs_demo, config.free_space_m)
        if s <= config.free_space_share and (best_key is None or (s, -near) < best_key):
            rms = float(np.sqrt(np.mean(np.sort(dist)[:max(1, int(config.icp_trim * len(dist)))] ** 2)))
            best, best_key = (ICPResult(X, rms, 0, 0, 0.0, np.zeros(0), True), s), (s, -near)
    return best


# -- the stages of one capture -----------------------------------------------------------------
#
# :func:`estimate_motion` runs them in this order: foreground, keypoints, matches, solve,
# object points, ICP, decision. Each returns what it found with its own wall times and counts,
# which the estimate lists in the order the stages ran (:attr:`MotionEstimate.seconds`,
# :attr:`MotionEstimate.counts`).

@dataclass(frozen=True)
class LiveForeground:
    """Stage 1: the live capture's depth foreground (:mod:`litebot.foreground`, the stand-in
    for the segmentation map of 5.2).

    Attributes
    ----------
    foreground : Foreground or None
        None when the config needs none (:attr:`EstimateConfig.needs_foreground`).
    seconds : OrderedDict of str -> float
        ``"foreground"``, seconds.
    counts : OrderedDict of str -> int
        ``"foreground_px"``, pixels.
    message : str
        Why there is none though one is needed. Falsy then.
    """

    foreground: Foreground | None
    seconds: OrderedDict
    counts: OrderedDict
    message: str = ""

    def __bool__(self) -> bool:
        return not self.message


def _live_foreground(obs_live, config: EstimateConfig) -> LiveForeground:
    """Stage 1 on the live capture ``obs_live`` (:class:`LiveForeground`)."""
    seconds, counts = OrderedDict(), OrderedDict()
    if not config.needs_foreground:
        return LiveForeground(None, seconds, counts)
    t0 = time.perf_counter()
    fg = _foreground(obs_live, config)
    seconds["foreground"] = time.perf_counter() - t0
    if not fg or not fg.mask.any():
        return LiveForeground(fg, seconds, counts, "live capture: no foreground ("
                              + (fg.message or "nothing stands above the table") + ")")
    counts["foreground_px"] = int(np.count_nonzero(fg.mask))
    return LiveForeground(fg, seconds, counts)


@dataclass(frozen=True)
class LiveKeypoints:
    """Stage 2: the live capture's keypoints (3.7.1), inside its foreground (:func:`_detect`).

    Attributes
    ----------
    features : Features
    seconds : OrderedDict of str -> float
        ``"orb"``, seconds (whichever the detector).
    counts : OrderedDict of str -> int
        ``"keypoints_live"`` and the demonstration's, ``"keypoints_demo"``.
    """

    features: Features
    seconds: OrderedDict
    counts: OrderedDict


def _live_keypoints(obs_live, fg_live: Foreground | None, demo: DemoFeatures,
                    config: EstimateConfig) -> LiveKeypoints:
    """Stage 2 on the live capture ``obs_live`` with its foreground ``fg_live``."""
    t0 = time.perf_counter()
    features = _detect(obs_live.rgb, fg_live, config)
    seconds = OrderedDict(orb=time.perf_counter() - t0)
    return LiveKeypoints(features, seconds, OrderedDict(keypoints_live=len(features),
                                                        keypoints_demo=len(demo.features)))


@dataclass(frozen=True)
class KeypointMatches:
    """Stage 3: live to demonstration matches, each filter a mask (3.7.2, :func:`_match`).

    Attributes
    ----------
    matches : Matches or None
        None when either side has no keypoints.
    seconds : OrderedDict of str -> float
        ``"matching"`` (brute force and its cross check), ``"gms"``, ``"segmentation"``,
        ``"outlier"``: those that ran, seconds.
    counts : OrderedDict of str -> int
        :attr:`litebot.matching.Matches.counts`: candidates and the survivors of each filter.
    """

    matches: Matches | None
    seconds: OrderedDict
    counts: OrderedDict


def _keypoint_matches(f_live: Features, demo: DemoFeatures, obs_live, obs_demo,
                      fg_live: Foreground | None, config: EstimateConfig) -> KeypointMatches:
    """Stage 3 between the live keypoints ``f_live`` and the demonstration's."""
    if not (f_live and demo.features):
        return KeypointMatches(None, OrderedDict(), OrderedDict())
    m = _match(f_live, demo.features, obs_live, obs_demo, fg_live, demo.foreground, config)
    return KeypointMatches(m, _match_seconds(m), m.counts)


@dataclass(frozen=True)
class KeypointSolve:
    """Stage 4: the kept matches lifted to the world frame with each capture's camera pose (3.8)
    and the modified Kabsch-Umeyama over them (Algorithm 1; RANSAC unless ``config.ransac`` is
    off, as in the thesis).

    Attributes
    ----------
    lifted : Lifted or None
        None without a kept match.
    alignment : Alignment or None
        None with fewer than three lifted matches.
    n_inliers : int
    inlier_share : float
        Of the lifted matches.
    rms : float
        Of the solve on its inliers, metres (``inf`` without one).
    reliable : bool
        At least ``config.min_inliers`` inliers and ``config.min_inlier_share`` of the lifted
        matches: trusted with the yaw.
    seconds : OrderedDict of str -> float
        ``"lifting"``, ``"solve"``: those that ran, seconds.
    counts : OrderedDict of str -> int
        ``"lifted"`` (when something was), ``"inliers"``.
    """

    lifted: Lifted | None
    alignment: Alignment | None
    n_inliers: int
    inlier_share: float
    rms: float
    reliable: bool
    seconds: OrderedDict
    counts: OrderedDict

    @property
    def uv_inliers(self) -> tuple:
        """``(uv_live, uv_demo)`` of the inliers, each ndarray of shape (K, 2), or (None, None)
        without a solve."""
        if not self.alignment:
            return None, None
        inl = self.alignment.inliers
        return self.lifted.uv_live[inl], self.lifted.uv_demo[inl]


def _keypoint_solve(matches: Matches | None, obs_live, obs_demo,
                    config: EstimateConfig) -> KeypointSolve:
    """Stage 4 on the matches ``matches`` (None or falsy: nothing to solve)."""
    seconds, counts = OrderedDict(), OrderedDict()
    lifted = alignment = None
    n_in, share, rms = 0, 0.0, float("inf")
    if matches:
        t0 = time.perf_counter()
        uv_l, uv_d = matches.kept()
        lifted = lift_matches(uv_l, uv_d, obs_live.depth, obs_demo.depth, obs_live.K,
                              obs_demo.K, obs_live.X_WC, obs_demo.X_WC, far=obs_live.far)
        seconds["lifting"] = time.perf_counter() - t0
        counts["lifted"] = len(lifted)
        if len(lifted) >= 3:
            t0 = time.perf_counter()
            alignment = _solve(lifted, config)
            seconds["solve"] = time.perf_counter() - t0
            if alignment:
                n_in = int(alignment.inliers.sum())
                share = n_in / len(lifted)
                rms = alignment.rms
    counts["inliers"] = n_in
    reliable = bool(alignment) and n_in >= config.min_inliers and share >= config.min_inlier_share
    return KeypointSolve(lifted, alignment, n_in, share, rms, reliable, seconds, counts)


@dataclass(frozen=True)
class ObjectPoints:
    """The object's foreground points on both sides, each in its scene's world frame: the
    component holding most keypoint inliers, else the one most like the demonstration's
    object (:func:`_pick_object`).

    Attributes
    ----------
    src : ndarray of shape (N, 3)
        The demonstration's, metres.
    dst : ndarray of shape (M, 3)
        The live capture's, metres.
    seconds : OrderedDict of str -> float
        ``"cloud"``, seconds.
    counts : OrderedDict of str -> int
        ``"points_demo"``, ``"points_live"``.
    cloud_live : ObjectCloud or None
        The live foreground lifted and clustered (for a figure of the clusters).
    picked : ndarray of bool, shape (len(cloud_live.p_W),), or None
        Which of its points were picked as the object's cluster (before a one-part object's
        clutter on the table is left out, :func:`_main_part`; ``dst`` is what remains).
    picked_demo : ndarray of bool, shape (len(demo.cloud.p_W),), or None
        The same on the demonstration's cloud (:attr:`DemoFeatures.cloud`): ``src``'s points.
    """

    src: np.ndarray
    dst: np.ndarray
    seconds: OrderedDict
    counts: OrderedDict
    cloud_live: ObjectCloud | None = None
    picked: np.ndarray | None = None
    picked_demo: np.ndarray | None = None


def _object_points(obs_live, obs_demo, fg_live: Foreground, demo: DemoFeatures,
                   solve: KeypointSolve, config: EstimateConfig) -> ObjectPoints:
    """The live foreground lifted and clustered, and the object picked on both sides."""
    t0 = time.perf_counter()
    cloud_live = _cloud(obs_live, fg_live, config, cluster_m=config.part_m if demo.parts == 1 else None)
    uv_in_live, uv_in_demo = solve.uv_inliers
    in_demo = _pick_object(demo.cloud, uv_in_demo, obs_demo.depth.shape)
    src = demo.cloud.p_W[in_demo]
    like = colour = None
    if config.shape_pick and len(src) >= 10:
        like, colour = _look(demo, in_demo, obs_demo.rgb)
    picked = _pick_object(cloud_live, uv_in_live, obs_live.depth.shape, like, colour, obs_live.rgb)
    if demo.parts > 1 and like is not None:
        picked = _alike_parts(picked, _cloud(obs_live, fg_live, config, cluster_m=config.part_m),
                              obs_live.rgb, like[0], colour)
    dst = cloud_live.p_W[picked]
    if demo.parts == 1:
        dst = dst[_main_part(dst, src, config.part_m)]
    seconds = OrderedDict(cloud=time.perf_counter() - t0)
    return ObjectPoints(src, dst, seconds, OrderedDict(points_demo=len(src), points_live=len(dst)),
                        cloud_live, picked, in_demo)


@dataclass(frozen=True)
class ICPFit:
    """Stage 5: ICP of the demonstration's object points onto the live ones about the table
    normal (beyond the thesis; :func:`_icp_decide`), clipped to what both cameras could see.

    Attributes
    ----------
    fit : ICPResult
        Falsy when ICP failed.
    decided : {"keypoints", "icp"}
        Whose yaw it kept.
    residuals : dict of str -> float
        ``"fan"`` and ``"keypoints"`` (:attr:`MotionEstimate.residuals`), metres.
    dst : ndarray of shape (M, 3)
        The live points fitted: the object's, or those within its reach when another object
        shared its cluster (the fit was then decided again on them).
    seconds : OrderedDict of str -> float
        ``"icp"``, seconds.
    counts : OrderedDict of str -> int
        ``"points_live"`` again when the live points were narrowed.
    """

    fit: ICPResult
    decided: str
    residuals: dict
    dst: np.ndarray
    seconds: OrderedDict
    counts: OrderedDict


def _icp_fit(points: ObjectPoints, solve: KeypointSolve, obs_live, obs_demo,
             config: EstimateConfig, parts: int, prior: np.ndarray | None) -> ICPFit:
    """Stage 5 on the object's points, started from the keypoints when they are reliable."""
    t0 = time.perf_counter()
    src, dst = points.src, points.dst
    X_kp = solve.alignment.as_matrix() if solve.reliable else None
    chosen, decided, residuals = _icp_decide(src, dst, X_kp, config, prior)
    chosen = _refine_covisible(chosen, src, dst, obs_live, obs_demo, config)
    # (a line of parts reaches beyond what its demonstration's view saw of it: not for it)
    near = _within_reach(chosen, src, dst) if parts == 1 else None
    counts = OrderedDict()
    if near is not None and near.mean() < config.redecide_share:
        # another object shares the cluster (a distractor touching it in the image): decide
        # again on the live points within the object's reach of where the fit put its centre;
        # the mug's handle is then not outweighed by it, wherever the first fit turned it
        dst = dst[near]
        counts["points_live"] = len(dst)
        chosen, decided, residuals = _icp_decide(src, dst, X_kp, config, prior)
        chosen = _refine_covisible(chosen, src, dst, obs_live, obs_demo, config)
    return ICPFit(chosen, decided, residuals, dst, OrderedDict(icp=time.perf_counter() - t0), counts)


@dataclass(frozen=True)
class FitContext:
    """What a fit is judged on: the object's points on both sides, the two captures, their
    foregrounds and the keypoint matches (:func:`_disambiguate`).

    Attributes
    ----------
    src, dst : ndarray of shape (N, 3) and (M, 3)
        The demonstration's and the live object's points, each scene's world frame, metres.
    obs_live, obs_demo : Observation
    fg_live, fg_demo : Foreground or None
    matches : Matches or None
    """

    src: np.ndarray
    dst: np.ndarray
    obs_live: object
    obs_demo: object
    fg_live: Foreground | None = None
    fg_demo: Foreground | None = None
    matches: Matches | None = None


@dataclass(frozen=True)
class Decision:
    """Stage 6: the fit the captures' free space settles on (:func:`_disambiguate`, then the
    symmetric twin nearer the prior and the refinement on the nearby live points).

    Attributes
    ----------
    fit : ICPResult
    decided : str
        :attr:`MotionEstimate.decided`.
    free_space : float or None
        The fit's :func:`free_space_share`, when it was measured.
    seconds : OrderedDict of str -> float
        ``"free_space"``, seconds.
    counts : OrderedDict of str -> int
        ``"hypotheses"`` tried, when there were any to try.
    """

    fit: ICPResult
    decided: str
    free_space: float | None = None
    seconds: OrderedDict = field(default_factory=OrderedDict)
    counts: OrderedDict = field(default_factory=OrderedDict)


def _disambiguate(chosen: ICPResult, decided: str, ctx: FitContext, config: EstimateConfig,
                  repeated: bool = False, prior: np.ndarray | None = None) -> Decision:
    """Keep ``chosen`` unless it puts object where a camera saw empty space; then let the match
    hypotheses (refined by ICP) compete on that share, within ``hypothesis_rms_m`` of its RMS;
    one replaces ``chosen`` only when it at least halves the share. A ``repeated`` object (a
    line of parts) also tries its slid placements and line hypotheses as they are, one of a
    single part its turns (:func:`_judge_slides`, :func:`_judge_turns`)."""
    if not chosen or config.hypotheses <= 0:
        return Decision(chosen, decided)
    src, dst, obs_live, obs_demo = ctx.src, ctx.dst, ctx.obs_live, ctx.obs_demo
    share = free_space_share(chosen.X, src, dst, obs_live, obs_demo, config.free_space_m)
    if share <= config.free_space_share:
        return Decision(chosen, decided, share)
    # (a period to slide by belongs to a line of parts: the others are turned instead, below)
    slides = _slide_hypotheses(chosen.X, dst, config.slide_m) if repeated else []
    lines = _line_hypotheses(src, dst, config.part_m, prior) if repeated else []
    hyps = _match_hypotheses(ctx.matches, ctx.fg_live, ctx.fg_demo, obs_live, obs_demo,
                             config) + slides
    counts = OrderedDict(hypotheses=len(hyps))
    best, best_share = chosen, share
    for X in hyps:
        fit = _refine_covisible(_icp(src, dst, X, 1, config), src, dst, obs_live, obs_demo, config)
        if not fit or fit.rms > chosen.rms + config.hypothesis_rms_m:
            continue
        s = free_space_share(fit.X, src, dst, obs_live, obs_demo, config.free_space_m)
        # a clear win only: at least halve the contradiction (a mirrored mug, its handle the
        # only tell, fits its own silhouette about as well and may shave off a few per cent)
        if s < best_share - config.free_space_share and s < 0.5 * best_share:
            best, best_share = fit, s
    if repeated and best_share > config.free_space_share:
        # (a hypothesis that only lessens the contradiction is no answer for a line: its true
        # placement fits looser than a slid one, so ICP's RMS would never let it compete)
        slid = _judge_slides(slides + lines, share, src, dst, obs_live, obs_demo, config)
        if slid is not None:
            return Decision(slid[0], "slid", slid[1], counts=counts)
    if best is chosen and not repeated:
        turned = _judge_turns(chosen, share, src, dst, obs_live, obs_demo, config)
        if turned is not None:
            return Decision(turned[0], "turned", turned[1], counts=counts)
    if best is chosen:
        return Decision(chosen, decided, share, counts=counts)
    return Decision(best, "hypotheses", best_share, counts=counts)


def _decide(icp_fit: ICPFit, ctx: FitContext, config: EstimateConfig, parts: int,
            prior: np.ndarray | None) -> Decision:
    """Stage 6: :func:`_disambiguate`, then a one-part object's twin nearer the ``prior``
    (:func:`_twin_near_prior`), then the refinement on the live points near the fit."""
    t0 = time.perf_counter()
    d = _disambiguate(icp_fit.fit, icp_fit.decided, ctx, config, repeated=parts > 1, prior=prior)
    fit, decided = d.fit, d.decided
    if parts == 1 and decided in ("keypoints", "icp", "hypotheses"):
        twin = _twin_near_prior(fit, ctx.src, ctx.dst, ctx.obs_live, ctx.obs_demo, config, prior,
                                d.free_space)
        if twin is not None:
            fit, decided = twin, "symmetric"
    if decided != "slid":  # ICP would drag a slid placement back to where it fits tightest
        fit = _refine_near(fit, ctx.src, ctx.dst, config)
    return replace(d, fit=fit, decided=decided,
                   seconds=OrderedDict(free_space=time.perf_counter() - t0))


def _result(stages: list, X_motion: np.ndarray, decided: str, message: str = "",
            **kw) -> MotionEstimate:
    """The estimate, its ``counts`` and ``seconds`` those of ``stages`` in the order they ran
    (``seconds["total"]`` their sum); the identity and falsy when there is a ``message``."""
    counts, seconds = OrderedDict(), OrderedDict()
    for stage in stages:
        counts.update(stage.counts)
        seconds.update(stage.seconds)
    seconds["total"] = sum(seconds.values())
    return MotionEstimate(np.eye(4) if message else X_motion, "" if message else decided, counts,
                          seconds, message=message, **kw)


def _fail(stages: list, message: str, **kw) -> MotionEstimate:
    return _result(stages, np.eye(4), "", message, **kw)


@dataclass(frozen=True)
class EstimateStages:
    """Every stage of one :func:`estimate_motion`, as it ran (:func:`estimate_stages`), for a
    notebook that shows them one by one.

    Attributes
    ----------
    demo : DemoFeatures
        The demonstration's side (:func:`prepare_demo`).
    foreground : LiveForeground or None
        Stage 1; None when the demonstration could not be used.
    keypoints : LiveKeypoints or None
    matched : KeypointMatches or None
    solve : KeypointSolve or None
        Stages 2-4; None when an earlier stage ended the estimate.
    points : ObjectPoints or None
    fitted : ICPFit or None
    decision : Decision or None
        Stages 5-6 (with ``config.use_icp``); None otherwise.
    estimate : MotionEstimate
        What :func:`estimate_motion` returns.
    """

    demo: DemoFeatures
    foreground: LiveForeground | None
    keypoints: LiveKeypoints | None
    matched: KeypointMatches | None
    solve: KeypointSolve | None
    points: ObjectPoints | None
    fitted: ICPFit | None
    decision: Decision | None
    estimate: MotionEstimate


def estimate_motion(obs_demo, obs_live, config: EstimateConfig = EstimateConfig(),
                    demo_features: DemoFeatures | None = None,
                    prior: np.ndarray | None = None) -> MotionEstimate:
    """Estimate the object's motion from the demonstration scene to the live one.

    The stages, each a function returning a small result: :func:`_live_foreground`,
    :func:`_live_keypoints`, :func:`_keypoint_matches`, :func:`_keypoint_solve` (Algorithm 2
    lines 4-7 with the thesis's config), then, with ``config.use_icp``, :func:`_object_points`,
    :func:`_icp_fit` and :func:`_decide`.

    Parameters
    ----------
    obs_demo, obs_live : Observation
        The demonstration's and the live capture (rgb, metric depth, K, X_WC, far; the
        segmentation only for ``config.segmentation == "sim"``). Their camera poses may differ.
    config : EstimateConfig
        Thresholds; :data:`THESIS` runs the thesis's own pipeline.
    demo_features : DemoFeatures, optional
        :func:`prepare_demo` of ``obs_demo`` with the same config, computed once per
        demonstration; computed here when not given (its time is not in ``seconds``).
    prior : ndarray of shape (4, 4), optional
        A motion to prefer among equally good ICP yaws (``config.prefer_prior_m``): the closed
        loop passes the one the arm has already made, ``X_WE_here X_WE_demo^-1``.

    Returns
    -------
    MotionEstimate
        ``X_motion`` maps demo-scene world points onto live ones. Falsy with a message when there
        is no foreground, no keypoints and no ICP, or fewer than three lifted matches without ICP.
    """
    return estimate_stages(obs_demo, obs_live, config, demo_features, prior).estimate


def estimate_stages(obs_demo, obs_live, config: EstimateConfig = EstimateConfig(),
                    demo_features: DemoFeatures | None = None,
                    prior: np.ndarray | None = None) -> EstimateStages:
    """:func:`estimate_motion` with every stage's result kept (:class:`EstimateStages`); the
    same arguments, and ``.estimate`` is its result."""
    none = dict(foreground=None, keypoints=None, matched=None, solve=None, points=None,
                fitted=None, decision=None)
    demo = demo_features if demo_features is not None else prepare_demo(obs_demo, config)
    if not demo:
        return EstimateStages(demo, **none, estimate=_fail([], demo.message))
    obs_demo = without_near(obs_demo, config.min_depth_m)
    obs_live = without_near(obs_live, config.min_depth_m)
    fg = _live_foreground(obs_live, config)
    if not fg:
        return EstimateStages(demo, **{**none, "foreground": fg}, estimate=_fail([fg], fg.message))
    keypoints = _live_keypoints(obs_live, fg.foreground, demo, config)
    matched = _keypoint_matches(keypoints.features, demo, obs_live, obs_demo, fg.foreground, config)
    solve = _keypoint_solve(matched.matches, obs_live, obs_demo, config)
    stages = [fg, keypoints, matched, solve]
    kept = dict(foreground=fg, keypoints=keypoints, matched=matched, solve=solve, points=None,
                fitted=None, decision=None)
    kw = dict(n_inliers=solve.n_inliers, inlier_share=solve.inlier_share, rms_keypoints=solve.rms,
              alignment=solve.alignment, matches=matched.matches, lifted=solve.lifted,
              foreground=fg.foreground)
    if not config.use_icp:
        if not solve.alignment:
            f_live = keypoints.features
            why = (solve.alignment.message if solve.alignment is not None else
                   f"{solve.counts.get('lifted', 0)} lifted matches (need 3)" if matched.matches else
                   "no keypoint matches" if f_live else f"no live keypoints ({f_live.message})")
            return EstimateStages(demo, **kept,
                                  estimate=_fail(stages, f"no keypoint estimate: {why}", **kw))
        return EstimateStages(demo, **kept, estimate=_result(stages, solve.alignment.as_matrix(),
                                                             "keypoints", **kw))

    # Geometric refinement (beyond the thesis): ICP of the demo object's points onto the live one's.
    points = _object_points(obs_live, obs_demo, fg.foreground, demo, solve, config)
    fitted = _icp_fit(points, solve, obs_live, obs_demo, config, demo.parts, prior)
    ctx = FitContext(points.src, fitted.dst, obs_live, obs_demo, fg.foreground, demo.foreground,
                     matched.matches)
    decision = _decide(fitted, ctx, config, demo.parts, prior)
    stages += [points, fitted, decision]
    kept.update(points=points, fitted=fitted, decision=decision)
    residuals = dict(fitted.residuals)
    if decision.free_space is not None:
        residuals["free_space"] = decision.free_space
    chosen = decision.fit
    if not chosen:
        if solve.reliable:
            result = _result(stages, solve.alignment.as_matrix(), "keypoints",
                             residuals=residuals, **kw)
        else:
            result = _fail(stages, f"no estimate: keypoints unreliable ({solve.n_inliers} "
                           f"inliers) and ICP failed: {chosen.message}", residuals=residuals, **kw)
    else:
        result = _result(stages, chosen.X, decision.decided, rms_icp=chosen.rms,
                         residuals=residuals, icp=chosen, **kw)
    return EstimateStages(demo, **kept, estimate=result)
