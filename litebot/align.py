"""Aligning the wrist camera to the live object (thesis 3.9, Algorithm 2 lines 2-10).

Two loops, both over the :class:`litebot.robot.Robot` protocol only (capture, ee_pose, move_to),
two functions that share the capture and estimate (:func:`_measure`), the checked move
(:func:`_move_or_halve`) and the bounded search (:func:`_search`); :func:`align` runs one:

``"thesis"`` (:func:`thesis_loop`)
    Algorithm 2 as the thesis ran it. Each pass captures, matches, lifts both images' keypoints
    into the **world** frame with their own camera poses (3.8), solves the modified
    Kabsch-Umeyama with the live points as P and the demonstration points as Q (the end of 3.8:
    the swapped order returns the end-effector move ``t, R`` directly), moves the end effector by
    ``t`` and turns it in place by ``R``, then computes the mean keypoint error and stops once it
    is below the threshold (0.2 m: our value, the thesis's text names only "the threshold
    tolerance"; line 10's "until error > threshold" is read as the loop's stopping test). Consequence, kept on purpose: both ends of each match are
    world points of a static object, so the world-frame error is the object's displacement
    between the scenes whatever the arm does. It is below 0.2 m for every test of Table 4.1, so
    the loop ends after one pass: one-shot pose estimation, not servoing. (Were it above, each
    further pass would move the arm by the same ``t`` again; ``max_iterations`` bounds that.)

``"closed"`` (default, :func:`closed_loop`)
    A closed loop in the **camera** frame. Each iteration captures and estimates the object's
    motion ``X_motion`` (demo world to live world) with :func:`litebot.estimate.estimate_motion`
    (robust matches, RANSAC, ICP). The camera must stand to the live object as the demo camera
    stood to the demo object: ``X_WC_target = X_motion X_WC_demo``, i.e. (the camera rides on
    the hand) ``X_WE_target = X_motion X_WE_demo``. The error is measured between the object's
    points as the live camera sees them and as the demo camera saw them, ``p_C_live`` against
    ``p_C_demo`` (mean distance, mm); the end effector steps towards the target (step clipped)
    until the error is below the threshold (2 mm), the iterations run out, or the error grows
    twice in a row (then it returns to the best pose measured).

Neither loop runs forever. When a capture yields no estimate (nothing in view, no keypoints:
the thesis's arm moved randomly until it found some), the arm returns to the start pose and
tries a short, fixed pattern of poses (higher, and shifted along +-x, +-y), then raises
:class:`AlignmentFailed` listing what it tried.

Every step and search pose is put to the robot's reachability query
(:func:`litebot.robot.check_reach`) before it is commanded: one it refuses is never sent to the
arm, and is handled as a refused move (a step is halved, a search pose skipped). A robot without
the query is commanded as before, and its :class:`~litebot.robot.MoveRefused` does the same.
"""

from __future__ import annotations

import time
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import List, Optional, Tuple

import numpy as np

from .camera import points_window, project_points, transform_points
from .estimate import DemoFeatures, EstimateConfig, MotionEstimate, estimate_motion, prepare_demo
from .foreground import Foreground
from .robot import MoveRefused, Observation, Robot, capture, check_reach, takes_window
from .rotations import (matrix_angle_between, matrix_to_quat, planar_motion, pose_to_matrix,
                        quat_slerp)

LOOPS = ("closed", "thesis")

#: The bounded search when nothing is found (world-frame offsets from the start pose, metres).
SEARCH_OFFSETS = ((0.0, 0.0, 0.10), (0.08, 0.0, 0.05), (-0.08, 0.0, 0.05),
                  (0.0, 0.08, 0.05), (0.0, -0.08, 0.05), (0.0, 0.0, 0.20))


class AlignmentFailed(RuntimeError):
    """No pose of the bounded search gave an estimate; ``tried`` lists (pose, why) per pose."""

    def __init__(self, message: str, tried: list):
        super().__init__(message)
        self.tried = tried


@dataclass(frozen=True)
class AlignConfig:
    """Every threshold of :func:`align`.

    Attributes
    ----------
    loop : {"closed", "thesis"}
    threshold_mm : float
        Stop when the mean keypoint error is below this, millimetres: the closed loop's camera-
        frame error (2 mm), or the thesis loop's world-frame error (200 mm: our value, the thesis
        gives no number).
    max_iterations : int
        Captures at most (the search's are not counted).
    max_step_m, max_step_deg : float
        Largest translation (metres) and rotation (degrees) of one step of the closed loop; a
        longer step is shortened along the same path (positions linear, orientation slerp).
    move_steps : int or None
        Waypoints of each alignment move; None: ``ceil`` of the step over ``waypoint_m`` or
        ``waypoint_deg``, at least 2 (an alignment step is short and needs no fine Cartesian path;
        measured on the sim's Panda, 60 degrees in 6 waypoints arrive within 0.1 degree, in 3
        they stop 4 degrees short).
    waypoint_m, waypoint_deg : float
        Longest translation (metres) and turn (degrees) between two waypoints of a move.
    reach_m, reach_deg : float
        After each move the arm must stand within this of the commanded pose (1 mm, 0.5 deg);
        otherwise it is moved again on the robot's own finer path.
    search_offsets : tuple of (dx, dy, dz)
        Poses of the bounded search, world-frame offsets from the start pose, metres.
    error_points : int
        Object points the closed loop's error is averaged over (a subsample), count.
    planar : bool
        Objects rest on the table, so keep only the motion's turn about the vertical (the
        closed loop's target): a sphere's ICP fit may otherwise tilt the arm (seen: the ball).
    settled_m : float
        The closed loop stops on ``threshold_mm`` only when the estimate also asks for a step
        shorter than this (metres): a domino line a period off looks just like the
        demonstration's view (the view error is under the threshold) while the estimate,
        which sees where the line ends, says to move on.
    still_m, still_deg, still_factor : float
        It also stops when the estimate asks for less than ``still_m`` (metres) and
        ``still_deg`` (degrees) while the view error is under ``still_factor`` times the
        threshold: on noisy depth (a real camera's, or ``litebot.sim.perturb``'s 2 mm) the
        nearest-point error has a floor near the threshold, and the loop would otherwise spend
        every iteration verifying a pose both measures agree on.
    window_margin : float or None
        With a share (e.g. 0.1: 51 px at 512, some 3.5 cm at the start pose's distance), the
        closed loop captures after each step only the rectangle where the object should appear
        (the demonstration's object points moved by the estimate, seen from the pose the step
        reached; :func:`next_window`), grown by that share of the image width; it is taken
        again whole when the estimate on it fails or puts the object across its edge
        (``seconds["retake"]``). A rectangle costs a simulator less to render (12 against 25
        ms). None (the default) takes every capture whole: measured on ``thesis.json``
        (``litebot eval --set align.window_margin=0.1``), 0.1 saved some 10 ms a windowed
        capture but no median (0.14 against 0.13 s) and lost a trial (mug-3, 24/25 against
        25/25): the estimate's free-space tests see less of the table around the object.
    """

    loop: str = "closed"
    threshold_mm: float = 2.0
    max_iterations: int = 8
    max_step_m: float = 0.25
    max_step_deg: float = 90.0
    move_steps: Optional[int] = None
    waypoint_m: float = 0.03
    waypoint_deg: float = 10.0
    reach_m: float = 0.001
    reach_deg: float = 0.5
    search_offsets: Tuple[Tuple[float, float, float], ...] = SEARCH_OFFSETS
    error_points: int = 400
    planar: bool = True
    settled_m: float = 0.01
    still_m: float = 0.002
    still_deg: float = 1.0
    still_factor: float = 3.0
    window_margin: Optional[float] = None

    def __post_init__(self):
        if self.loop not in LOOPS:
            raise ValueError(f"loop must be one of {LOOPS}, got {self.loop!r}")
        if self.max_iterations < 1:
            raise ValueError(f"max_iterations must be >= 1, got {self.max_iterations}")


@dataclass(frozen=True)
class Iteration:
    """One capture of an alignment loop and the step it led to.

    Attributes
    ----------
    index : int
    X_WE : ndarray of shape (4, 4)
        End-effector pose at the capture.
    counts : dict of str -> int
        Keypoints and matches after each stage (:attr:`MotionEstimate.counts`).
    error_mm : float
        Mean keypoint error, millimetres: camera frame (closed) or world frame (thesis).
    keypoint_error_mm : float
        Mean distance of the matched inlier keypoints, each lifted into its own camera frame,
        millimetres (``nan`` without three inliers). The closed loop's direct measurement.
    step : ndarray of shape (4, 4)
        The move taken after this capture, ``X_WE_next X_WE^-1`` (identity when none).
    decided : str
        What decided the estimate: ``"keypoints"``, ``"icp"``, ``"hypotheses"``, ``"slid"``,
        ``"turned"``, ``"symmetric"`` or ``""`` (:attr:`MotionEstimate.decided` says each).
    seconds : dict of str -> float
        Wall time of each stage: capture, the estimate's stages, move.
    estimate : MotionEstimate
    live : Observation
        The capture (for match drawings).
    window : tuple of 4 int or None
        ``(row0, row1, col0, col1)`` when only that rectangle was captured
        (:attr:`AlignConfig.window_margin`).
    """

    index: int
    X_WE: np.ndarray
    counts: dict
    error_mm: float
    keypoint_error_mm: float
    step: np.ndarray
    decided: str
    seconds: dict
    estimate: MotionEstimate = field(repr=False)
    live: Observation = field(repr=False)
    window: Optional[tuple] = None

    def to_json(self) -> dict:
        return {"index": self.index, "X_WE": np.round(self.X_WE, 6).tolist(),
                "window": None if self.window is None else [int(v) for v in self.window],
                "counts": {k: int(v) for k, v in self.counts.items()},
                "error_mm": _num(self.error_mm), "keypoint_error_mm": _num(self.keypoint_error_mm),
                "step": np.round(self.step, 6).tolist(), "decided": self.decided,
                "seconds": {k: round(float(v), 4) for k, v in self.seconds.items()}}


@dataclass(frozen=True)
class AlignResult:
    """Outcome of :func:`align`.

    Attributes
    ----------
    loop : str
    iterations : list of Iteration
    offset : ndarray of shape (4, 4)
        ``X_WE_final X_WE_demo^-1``: the accumulated motion, the trajectory's offset (3.5).
    X_WE_demo, X_WE_final : ndarray of shape (4, 4)
    converged : bool
        The error fell below the threshold.
    reason : str
        Why the loop stopped.
    align_seconds : float
        From the first live capture to aligned, seconds (the thesis's 6.11 s figure, 4.3).
    searched : list of (list, str)
        Poses of the bounded search that were tried (position, what happened), if any.
    """

    loop: str
    iterations: List[Iteration]
    offset: np.ndarray
    X_WE_demo: np.ndarray
    X_WE_final: np.ndarray
    converged: bool
    reason: str
    align_seconds: float
    searched: list = field(default_factory=list)

    def __bool__(self) -> bool:
        return self.converged

    @property
    def errors_mm(self) -> np.ndarray:
        return np.array([it.error_mm for it in self.iterations])

    def to_json(self) -> dict:
        return {"loop": self.loop, "converged": self.converged, "reason": self.reason,
                "align_seconds": round(self.align_seconds, 4),
                "offset": np.round(self.offset, 6).tolist(),
                "X_WE_demo": np.round(self.X_WE_demo, 6).tolist(),
                "X_WE_final": np.round(self.X_WE_final, 6).tolist(),
                "searched": [[list(map(float, p)), why] for p, why in self.searched],
                "iterations": [it.to_json() for it in self.iterations]}


def _num(x: float):
    return None if not np.isfinite(x) else round(float(x), 4)


# -- geometry ----------------------------------------------------------------------------------

def clipped_step(X_from: np.ndarray, X_to: np.ndarray, max_step_m: float,
                 max_step_deg: float) -> np.ndarray:
    """The pose a fraction ``s`` of the way from ``X_from`` to ``X_to``, ``s <= 1`` the largest
    keeping the translation under ``max_step_m`` metres and the rotation under ``max_step_deg``
    degrees (positions linear, orientation by slerp), ndarray of shape (4, 4)."""
    dist = float(np.linalg.norm(X_to[:3, 3] - X_from[:3, 3]))
    angle = _angle_deg(X_from, X_to)
    s = min(1.0, max_step_m / dist if dist > 0 else 1.0, max_step_deg / angle if angle > 0 else 1.0)
    if s >= 1.0:
        return np.array(X_to, dtype=float)
    q = quat_slerp(matrix_to_quat(X_from[:3, :3]), matrix_to_quat(X_to[:3, :3]), s)
    return pose_to_matrix((1 - s) * X_from[:3, 3] + s * X_to[:3, 3], q)


def view_error_mm(p_W_demo: np.ndarray, X_WC_demo: np.ndarray, live: Observation,
                  trim: float = 0.8, stride: int = 2,
                  foreground: Foreground | None = None) -> float:
    """Mean distance from the demo object's points, in the demo camera's frame, to the nearest
    live foreground point in the live camera's frame (the closest ``trim`` share), mm.

    The closed loop's error: zero when the live camera sees the object where the demo camera saw
    it (3.5), and blind to a symmetric object's equivalent poses (the lego brick turned by 90
    degrees looks the same), which a per-point correspondence is not. ``inf`` when nothing
    stands on the table in the live view.

    ``foreground`` is the live capture's :class:`~litebot.foreground.Foreground` when the caller
    has it already (the estimate's, :attr:`MotionEstimate.foreground`); by default it is fitted
    here with :func:`~litebot.foreground.foreground_from_depth`'s defaults. The closed loop
    passes the estimate's, so the error is measured on the pixels the estimate used: with the
    default :class:`~litebot.estimate.EstimateConfig` (seed 0, no foreground overrides) the
    two are the same mask; a config with other foreground settings moves both together.
    """
    from .camera import depth_to_points
    from .foreground import foreground_from_depth
    from .icp import NearestPoints

    fg = foreground if foreground is not None else foreground_from_depth(live.depth, live.K, far=live.far)
    if not fg or not fg.mask.any():
        return float("inf")
    mask = np.zeros_like(fg.mask)
    mask[::stride, ::stride] = fg.mask[::stride, ::stride]
    p_C_live, _ = depth_to_points(live.depth, live.K, live.far, mask)
    if len(p_C_live) < 3:
        return float("inf")
    p_C_demo = transform_points(np.linalg.inv(X_WC_demo), p_W_demo)
    d = np.sort(NearestPoints(p_C_live).query(p_C_demo)[0])
    return float(1000.0 * d[:max(1, int(trim * len(d)))].mean())


@dataclass(frozen=True)
class InlierPairs:
    """The solve's inlier keypoints lifted in each camera's frame and in the world frame (3.8).

    Attributes
    ----------
    p_live_C, p_demo_C : ndarray of shape (K, 3)
        The live and the demonstration ends, each in its own camera's frame, metres.
    p_live_W, p_demo_W : ndarray of shape (K, 3)
        The same in the world frame, metres.
    """

    p_live_C: np.ndarray
    p_demo_C: np.ndarray
    p_live_W: np.ndarray
    p_demo_W: np.ndarray

    @property
    def camera_error_mm(self) -> float:
        """Mean distance of the pairs in their camera frames, millimetres (the closed loop's
        direct measurement, :attr:`Iteration.keypoint_error_mm`)."""
        return float(1000 * np.linalg.norm(self.p_live_C - self.p_demo_C, axis=1).mean())

    @property
    def world_error_mm(self) -> float:
        """Mean distance of the pairs in the world frame, millimetres (the thesis's error)."""
        return float(1000 * np.linalg.norm(self.p_live_W - self.p_demo_W, axis=1).mean())


def _inlier_pairs(est: MotionEstimate) -> InlierPairs | None:
    """The solve's inlier keypoints, lifted (by the estimate); None without three of them."""
    if est.alignment is None or not est.alignment or est.lifted is None:
        return None
    lifted, inl = est.lifted, est.alignment.inliers
    if len(inl) != len(lifted) or inl.sum() < 3:
        return None
    return InlierPairs(lifted.p_live_C[inl], lifted.p_demo_C[inl], lifted.p_live_W[inl],
                       lifted.p_demo_W[inl])


def _demo_points(est: MotionEstimate, features: DemoFeatures, pairs: InlierPairs | None,
                 n: int) -> np.ndarray | None:
    """Up to ``n`` of the demonstration object's points (its cloud, else the inlier keypoints),
    world frame, ndarray of shape (N, 3); None without either."""
    if features.cloud is not None and len(features.cloud.p_W) >= 3:
        p = features.cloud.p_W
    elif pairs is not None:
        p = pairs.p_demo_W
    else:
        return None
    if len(p) > n:
        p = p[np.random.default_rng(0).choice(len(p), n, replace=False)]
    return p


# -- the loops ---------------------------------------------------------------------------------

def _pos(X) -> list:
    return np.round(np.asarray(X)[:3, 3], 3).tolist()


def _capture(robot: Robot, seconds: dict, window: Optional[tuple] = None,
             key: str = "capture") -> Observation:
    t0 = time.perf_counter()
    obs = capture(robot, window)
    seconds[key] = time.perf_counter() - t0
    return obs


def next_window(p_W_demo: np.ndarray, X_motion: np.ndarray, live: Observation,
                X_WE_next: np.ndarray, margin: Optional[float]) -> Optional[tuple]:
    """Where the object should appear in the capture after a step: the rectangle around the
    demonstration's object points ``p_W_demo`` moved by the estimate ``X_motion``, projected
    from the camera pose the step reaches (the camera rides on the hand:
    ``X_WC_next = X_WE_next X_WE^-1 X_WC`` of ``live``), grown by ``margin`` times the image
    width (:func:`litebot.camera.points_window`).

    Returns
    -------
    tuple of 4 int or None
        ``(row0, row1, col0, col1)``; None (take the whole image) without a ``margin``, when a
        point falls behind the camera or the rectangle would cover most of the image.
    """
    if margin is None or p_W_demo is None or len(p_W_demo) == 0:
        return None
    X_WC_next = (np.asarray(X_WE_next, float) @ np.linalg.inv(np.asarray(live.X_WE, float))
                 @ np.asarray(live.X_WC, float))
    uv, z = project_points(transform_points(X_motion, p_W_demo), live.K, X_WC_next)
    if np.any(z <= 0):
        return None
    h, w = live.depth.shape
    return points_window(uv, (h, w), int(round(margin * w)))


def _window_taken(obs) -> Optional[tuple]:
    """The rectangle a capture was asked for (:attr:`Observation.window`), None when it was
    taken whole (or is not an :class:`Observation` at all: a test's stand-in)."""
    return getattr(obs, "meta", {}).get("window")


def _cut_by_window(est: MotionEstimate, p_W_demo: Optional[np.ndarray], live: Observation,
                   border_px: int = 4) -> bool:
    """Whether a windowed capture may have cut the object off: the estimate puts some of its
    points (``p_W_demo`` moved by it) inside the image but outside the window, or within
    ``border_px`` of one of the window's edges that is not the image's."""
    if _window_taken(live) is None or p_W_demo is None:
        return False
    uv, z = project_points(transform_points(est.X_motion, p_W_demo), live.K, live.X_WC)
    h, w = live.depth.shape
    r0, r1, c0, c1 = live.window
    in_image = (z > 0) & (uv[:, 0] >= 0) & (uv[:, 0] < w) & (uv[:, 1] >= 0) & (uv[:, 1] < h)
    lo_c, hi_c = (c0 + border_px if c0 > 0 else 0), (c1 - border_px if c1 < w else w)
    lo_r, hi_r = (r0 + border_px if r0 > 0 else 0), (r1 - border_px if r1 < h else h)
    inside = (uv[:, 0] >= lo_c) & (uv[:, 0] < hi_c) & (uv[:, 1] >= lo_r) & (uv[:, 1] < hi_r)
    return bool(np.any(in_image & ~inside))


def _move(robot: Robot, X: np.ndarray, steps, seconds: dict) -> None:
    t0 = time.perf_counter()
    robot.move_to(X, steps=steps)
    seconds["move"] = time.perf_counter() - t0


def _back_to(robot: Robot, best: "Iteration", config: "AlignConfig") -> str:
    """Move back to ``best``'s pose; the words for the loop's reason, which say so when the
    robot refused the move (the arm then stays where it is, and the loop still ends)."""
    try:
        _move(robot, best.X_WE, config.move_steps, OrderedDict())
    except MoveRefused as e:
        return (f"; the move back to the best pose (iteration {best.index}) was refused "
                f"({type(e).__name__}: {e}), so the arm stays at the last one")
    return f"; back to the best pose (iteration {best.index})"


def _align_move(robot: Robot, X_here: np.ndarray, X: np.ndarray, config: "AlignConfig",
                seconds: dict) -> None:
    """One alignment move with few waypoints, checked: if the arm stops farther than
    ``reach_m`` / ``reach_deg`` from ``X``, it moves again on the robot's own path."""
    steps = config.move_steps
    if steps is None:
        steps = max(2, int(np.ceil(max(np.linalg.norm(X[:3, 3] - X_here[:3, 3]) / config.waypoint_m,
                                       _angle_deg(X_here, X) / config.waypoint_deg))))
    t0 = time.perf_counter()
    robot.move_to(X, steps=steps)
    X_at = np.asarray(robot.ee_pose(), dtype=float)
    if (np.linalg.norm(X_at[:3, 3] - X[:3, 3]) > config.reach_m
            or _angle_deg(X_at, X) > config.reach_deg):
        robot.move_to(X, steps=None)
    seconds["move"] = time.perf_counter() - t0


def _refusal(robot, X: np.ndarray) -> str:
    """Why the robot's reachability query refuses ``X`` (asked without moving), or "" when it
    is reachable or the robot cannot tell (:func:`litebot.robot.check_reach`)."""
    reach = check_reach(robot, X)
    return "" if reach else f"unreachable: end-effector pose at {_pos(X)} m, {reach.describe()}"


def _move_or_halve(robot, X_here, X_next, config, seconds, tries: int = 3):
    """Move to ``X_next``; if the arm would refuse it (its reachability query says so, and then
    it is not commanded) or refuses it (out of reach along the way), try half the step, up to
    ``tries`` times. Returns the pose moved to and, if all were refused, why."""
    why = ""
    for _ in range(tries):
        why = _refusal(robot, X_next)
        if not why:
            try:
                _align_move(robot, X_here, X_next, config, seconds)
                return X_next, ""
            except MoveRefused as e:  # e.g. UnreachableError: the arm did not move
                why = f"{type(e).__name__}: {e}"
        X_next = clipped_step(X_here, X_next, 0.5 * np.linalg.norm(X_next[:3, 3] - X_here[:3, 3]),
                              0.5 * _angle_deg(X_here, X_next))
    return X_here, why


def _angle_deg(X_a: np.ndarray, X_b: np.ndarray) -> float:
    """The turn from pose ``X_a`` to pose ``X_b`` (4, 4), degrees."""
    # the inverses' angle is the same; in this order the trace is that of R_b R_a^T, the step
    return float(np.degrees(matrix_angle_between(X_b[:3, :3].T, X_a[:3, :3].T)))


def _estimate(obs_demo, live, config, features, prior=None) -> MotionEstimate:
    return estimate_motion(obs_demo, live, config, demo_features=features, prior=prior)


def _usable(est: MotionEstimate, loop: str) -> bool:
    if loop == "thesis":
        return est.alignment is not None and bool(est.alignment)
    return bool(est)


def _search(robot, obs_demo, X_start, est_config, features, config, first_why, tried):
    """Return to the start pose, then the search pattern; the first usable (obs, estimate, s)."""
    poses = [X_start]
    for d in config.search_offsets:
        X = np.array(X_start, dtype=float)
        X[:3, 3] += d
        poses.append(X)
    for X in poses:
        seconds = OrderedDict()
        why = _refusal(robot, X)
        if why:  # out of reach: not commanded; say so and go on
            tried.append((_pos(X), why))
            continue
        try:
            _move(robot, X, config.move_steps, seconds)
        except MoveRefused as e:  # refused all the same: say so and go on
            tried.append((_pos(X), f"{type(e).__name__}: {e}"))
            continue
        live = _capture(robot, seconds)
        est = _estimate(obs_demo, live, est_config, features)
        if _usable(est, config.loop):
            tried.append((_pos(X), "estimate found"))
            return live, est, seconds
        tried.append((_pos(X), est.message or "no keypoint alignment"))
    lines = "; ".join(f"{p}: {why}" for p, why in tried)
    raise AlignmentFailed(
        f"no estimate from the start pose ({first_why}) nor from {len(poses)} search poses "
        f"(start, higher, +-x, +-y): {lines}. Is the object in view of the demonstration's "
        "start pose? Check the scene, or record a demonstration from a wider view.", tried)


def align(robot: Robot, demo, config: AlignConfig = AlignConfig(),
          estimate_config: EstimateConfig = EstimateConfig(),
          demo_features: DemoFeatures | None = None) -> AlignResult:
    """Align the end effector to the live object, starting from the current pose (Algorithm 2).

    Runs :func:`thesis_loop` or :func:`closed_loop` as ``config.loop`` says; both share the
    capture, the estimate (:func:`_measure`), the checked move (:func:`_move_or_halve`) and the
    bounded search (:func:`_search`).

    Parameters
    ----------
    robot : Robot
        Only ``capture``, ``ee_pose``, ``move_to`` and, when it has one, the reachability query
        ``check_reach`` are called: each step and search pose is checked before it is
        commanded, and one the query refuses is treated as a refused move (halved, or skipped).
    demo : Demonstration
        Its ``context`` (captured at ``context.X_WE``) is the image to align to.
    config : AlignConfig
        The loop and its thresholds (see the module docstring).
    estimate_config : EstimateConfig
        Matches, filters and solver (``litebot.estimate.THESIS`` for the thesis's).
    demo_features : DemoFeatures, optional
        ``prepare_demo(demo.context, estimate_config)``, computed once per demonstration.

    Returns
    -------
    AlignResult
        Falsy when the loop stopped without converging (its ``reason`` says why); the arm is
        then at the best pose measured.

    Raises
    ------
    AlignmentFailed
        No estimate at the start pose nor at any pose of the bounded search.
    """
    start = _start(robot, demo, estimate_config, demo_features)
    loop = thesis_loop if config.loop == "thesis" else closed_loop
    return loop(robot, start, config, estimate_config)


@dataclass(frozen=True)
class AlignStart:
    """What both loops start from.

    Attributes
    ----------
    obs_demo : Observation
        The demonstration's context capture, the image to align to.
    X_WE_demo : ndarray of shape (4, 4)
        The end-effector pose it was captured at.
    features : DemoFeatures
        :func:`~litebot.estimate.prepare_demo` of it.
    X_start : ndarray of shape (4, 4)
        The end-effector pose the loop starts at (the bounded search returns to it).
    t_start : float
        :func:`time.perf_counter` at the call, seconds (for :attr:`AlignResult.align_seconds`).
    """

    obs_demo: Observation
    X_WE_demo: np.ndarray
    features: DemoFeatures
    X_start: np.ndarray
    t_start: float


def _start(robot: Robot, demo, estimate_config: EstimateConfig,
           demo_features: DemoFeatures | None) -> AlignStart:
    t_start = time.perf_counter()
    obs_demo = demo.context
    X_WE_demo = np.asarray(obs_demo.X_WE, dtype=float)
    features = demo_features if demo_features is not None else prepare_demo(obs_demo, estimate_config)
    return AlignStart(obs_demo, X_WE_demo, features, np.asarray(robot.ee_pose(), dtype=float), t_start)


@dataclass(frozen=True)
class Measured:
    """One capture of a loop and its estimate (Algorithm 2 lines 3-6).

    Attributes
    ----------
    live : Observation
        The capture (the search's, when the loop's own gave no estimate).
    estimate : MotionEstimate
    X_WE : ndarray of shape (4, 4)
        End-effector pose at the capture.
    pairs : InlierPairs or None
        The solve's inlier keypoints, lifted (:func:`_inlier_pairs`).
    keypoint_error_mm : float
        :attr:`InlierPairs.camera_error_mm`, ``nan`` without pairs.
    seconds : OrderedDict of str -> float
        The search's wall times (``"search_"`` and its stage) if it ran, then the estimate's.
    """

    live: Observation
    estimate: MotionEstimate
    X_WE: np.ndarray
    pairs: Optional[InlierPairs]
    keypoint_error_mm: float
    seconds: OrderedDict


def _measure(robot: Robot, start: AlignStart, live: Observation, i: int,
             estimate_config: EstimateConfig, config: AlignConfig, searched: list) -> Measured:
    """The estimate of capture ``i``, ``live``; without one, the bounded search's (the first
    time; ``searched`` collects its poses) or :class:`AlignmentFailed` (after it)."""
    # the motion the arm has made so far: of equally good yaws, the estimate keeps to it
    prior = np.asarray(live.X_WE, dtype=float) @ np.linalg.inv(start.X_WE_demo)
    est = _estimate(start.obs_demo, live, estimate_config, start.features, prior)
    seconds = OrderedDict()
    if _window_taken(live) is not None and (
            not _usable(est, config.loop)
            or _cut_by_window(est, _demo_points(est, start.features, _inlier_pairs(est),
                                                config.error_points), live)):
        # the rectangle missed the object, or cut it: take the whole image and estimate again
        seconds["windowed"] = est.seconds.get("total", 0.0)
        live = _capture(robot, seconds, key="retake")
        est = _estimate(start.obs_demo, live, estimate_config, start.features, prior)
    if not _usable(est, config.loop):
        if searched:
            raise AlignmentFailed(f"lost the object at iteration {i}: {est.message}", searched)
        live, est, extra = _search(robot, start.obs_demo, start.X_start, estimate_config,
                                   start.features, config, est.message or "no keypoint alignment",
                                   searched)
        seconds.update({f"search_{k}": v for k, v in extra.items()})
    seconds.update(est.seconds)
    pairs = _inlier_pairs(est)
    kp_err = pairs.camera_error_mm if pairs is not None else float("nan")
    return Measured(live, est, np.asarray(live.X_WE, dtype=float), pairs, kp_err, seconds)


def _iteration(i: int, m: Measured, error_mm: float, step: np.ndarray, seconds: dict) -> Iteration:
    est = m.estimate
    return Iteration(i, m.X_WE, dict(est.counts), error_mm, m.keypoint_error_mm, step, est.decided,
                     dict(seconds), est, m.live, _window_taken(m.live))


def _finish(robot: Robot, start: AlignStart, config: AlignConfig, iterations: list,
            converged: bool, reason: str, searched: list) -> AlignResult:
    X_final = np.asarray(robot.ee_pose(), dtype=float)
    return AlignResult(config.loop, iterations, X_final @ np.linalg.inv(start.X_WE_demo),
                       start.X_WE_demo, X_final, converged, reason,
                       time.perf_counter() - start.t_start, searched)


def _passes(robot: Robot, start: AlignStart, config: AlignConfig,
            estimate_config: EstimateConfig, searched: list, ask: Optional[dict] = None):
    """The captures of a loop, each with its estimate: yields ``(i, measured, seconds)`` for
    ``i`` up to ``config.max_iterations - 1``, ``seconds`` the iteration's wall times so far
    (the loop adds its own), and captures the next image only when the loop asks for the next
    pass (a loop that stops captures no more); of the rectangle ``ask["window"]`` when the loop
    left one there (:func:`next_window`)."""
    ask = {} if ask is None else ask
    seconds = OrderedDict()
    live = _capture(robot, seconds)
    for i in range(config.max_iterations):
        m = _measure(robot, start, live, i, estimate_config, config, searched)
        seconds.update(m.seconds)
        yield i, m, seconds
        if i == config.max_iterations - 1:
            return
        seconds = OrderedDict()
        live = _capture(robot, seconds, ask.pop("window", None))


def _stepped(robot: Robot, X_here: np.ndarray, X_next: np.ndarray, config: AlignConfig,
             seconds: dict) -> tuple:
    """Move towards ``X_next`` (:func:`_move_or_halve`): ``(step, why)``, the step taken
    ``X_next X_here^-1`` (the identity when every try was refused) and why it was refused."""
    X_next, unreachable = _move_or_halve(robot, X_here, X_next, config, seconds)
    return (X_next @ np.linalg.inv(X_here) if not unreachable else np.eye(4)), unreachable


def thesis_loop(robot: Robot, start: AlignStart, config: AlignConfig,
                estimate_config: EstimateConfig) -> AlignResult:
    """Algorithm 2 as the thesis ran it (the module docstring's ``"thesis"``): each pass moves
    the end effector by the keypoint solve's ``t`` and turns it in place by its ``R`` (lines
    7-9), then stops once the world-frame keypoint error is below the threshold (line 10)."""
    iterations, searched = [], []
    converged, reason = False, f"{config.max_iterations} iterations without reaching the threshold"
    for i, m, seconds in _passes(robot, start, config, estimate_config, searched):
        t0 = time.perf_counter()
        # Algorithm 2 lines 7-9: move by t, turn in place by R, error in the world frame
        a = m.estimate.alignment
        X_next = np.eye(4)
        X_next[:3, :3] = a.R @ m.X_WE[:3, :3]
        X_next[:3, 3] = m.X_WE[:3, 3] + a.t
        err = m.pairs.world_error_mm if m.pairs is not None else float(1000 * a.rms)
        seconds["error"] = time.perf_counter() - t0
        # the error is checked after the move (line 10)
        step, unreachable = _stepped(robot, m.X_WE, X_next, config, seconds)
        iterations.append(_iteration(i, m, err, step, seconds))
        if err < config.threshold_mm:
            converged, reason = True, (f"world-frame keypoint error {err:.0f} mm < "
                                       f"{config.threshold_mm:.0f} mm after the move")
            break
        if unreachable:
            reason = f"stopped at iteration {i}: the step was refused ({unreachable})"
            break
    return _finish(robot, start, config, iterations, converged, reason, searched)


@dataclass(frozen=True)
class ClosedStep:
    """What the closed loop makes of one capture (the module docstring's ``"closed"``).

    Attributes
    ----------
    error_mm : float
        The camera-frame view error (:func:`view_error_mm`), or the keypoint error without the
        demonstration's points, millimetres.
    X_next : ndarray of shape (4, 4)
        The pose one clipped step towards where the end effector should stand,
        ``X_motion X_WE_demo`` (:func:`clipped_step`).
    clipped : bool
        The step was cut short by ``max_step_m`` / ``max_step_deg``.
    done : bool
        The view error is under the threshold and the estimate asks for less than
        ``settled_m``, or both are small enough (``still_m``, ``still_deg``, ``still_factor``).
    p_W_demo : ndarray of shape (N, 3) or None
        The demonstration's object points the error was measured on, world frame, metres.
    """

    error_mm: float
    X_next: np.ndarray
    clipped: bool
    done: bool
    p_W_demo: Optional[np.ndarray] = None


def _closed_step(m: Measured, start: AlignStart, config: AlignConfig) -> ClosedStep:
    est, X_here = m.estimate, m.X_WE
    p = _demo_points(est, start.features, m.pairs, config.error_points)
    err = (view_error_mm(p, start.obs_demo.X_WC, m.live, foreground=est.foreground)
           if p is not None else m.keypoint_error_mm)
    X_motion = planar_motion(est.X_motion, p) if config.planar else est.X_motion
    X_target = X_motion @ start.X_WE_demo
    X_next = clipped_step(X_here, X_target, config.max_step_m, config.max_step_deg)
    asked_m = float(np.linalg.norm(X_target[:3, 3] - X_here[:3, 3]))
    done = ((err < config.threshold_mm and asked_m < config.settled_m)
            or (err < config.still_factor * config.threshold_mm and asked_m < config.still_m
                and _angle_deg(X_here, X_target) < config.still_deg))
    return ClosedStep(err, X_next, not np.allclose(X_next, X_target), done, p)


def _converged_reason(err: float, config: AlignConfig) -> str:
    if err < config.threshold_mm:
        return f"camera-frame error {err:.2f} mm < {config.threshold_mm} mm"
    return (f"camera-frame error {err:.2f} mm, the estimate asking for under "
            f"{1000 * config.still_m:.0f} mm and {config.still_deg:g} deg")


def closed_loop(robot: Robot, start: AlignStart, config: AlignConfig,
                estimate_config: EstimateConfig) -> AlignResult:
    """The closed loop in the camera frame (the module docstring's ``"closed"``): steps towards
    ``X_motion X_WE_demo`` until the view error is under the threshold (:class:`ClosedStep`),
    the iterations run out or the error grows twice in a row after full steps; then back to the
    best pose measured."""
    iterations, searched, ask = [], [], {}
    # (not for a line of parts: which placement it is shows only where the line ends, and the
    # rectangle around the demonstration's part of it would hide the rest; measured on
    # thesis.json's domino-1, a windowed loop settled one domino off)
    windows = (config.window_margin is not None and takes_window(robot)
               and getattr(start.features, "parts", 1) == 1)
    clipped = []  # whether the step after each iteration was cut short by max_step_m / _deg
    converged, reason = False, f"{config.max_iterations} iterations without reaching the threshold"
    for i, m, seconds in _passes(robot, start, config, estimate_config, searched, ask):
        t0 = time.perf_counter()
        s = _closed_step(m, start, config)
        clipped.append(s.clipped)
        seconds["error"] = time.perf_counter() - t0
        last = i == config.max_iterations - 1
        step, unreachable = np.eye(4), ""
        if not s.done and not last:  # no step after the last capture
            step, unreachable = _stepped(robot, m.X_WE, s.X_next, config, seconds)
            if windows:
                ask["window"] = next_window(s.p_W_demo, m.estimate.X_motion, m.live,
                                            step @ m.X_WE, config.window_margin)
        iterations.append(_iteration(i, m, s.error_mm, step, seconds))
        if s.done:
            converged, reason = True, _converged_reason(s.error_mm, config)
            break
        errs = [it.error_mm for it in iterations]
        if unreachable:
            reason = f"stopped at iteration {i}: the step was refused ({unreachable})"
            break
        # (an error that grows while the arm is still on its way, after a step cut short,
        # is no divergence: the mug's handle found on the other side asks for a half turn)
        if len(errs) >= 3 and errs[-1] > errs[-2] > errs[-3] and not any(clipped[-3:-1]):
            best = iterations[int(np.argmin(errs))]
            reason = (f"diverged: error grew twice in a row ({errs[-3]:.1f}, {errs[-2]:.1f}, "
                      f"{errs[-1]:.1f} mm)" + _back_to(robot, best, config))
            break
        if last:
            best = iterations[int(np.argmin(errs))]
            if best.index != i:
                reason += _back_to(robot, best, config)
    return _finish(robot, start, config, iterations, converged, reason, searched)
