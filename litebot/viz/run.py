"""Figures of a LiteBot run: the alignment error curve, match drawings per iteration, the
transferred trajectories, outcomes against a setting (:func:`sweep_figure`), and an animated GIF
of the run recorded through the robot protocol (:class:`FrameRecorder`); and a robot that
overshoots every move (:class:`OvershootingRobot`), to show the closed loop diverging."""

from __future__ import annotations

from pathlib import Path
from typing import Callable, List, Optional

import numpy as np

from ..demo import keyframes_to_poses
from ..robot import capture as robot_capture
from ..rotations import (axis_angle_to_quat, matrix_to_quat, pose_to_matrix, quat_slerp,
                         quat_to_axis_angle, quat_to_matrix)


def draw_error_curve(ax, align_result, threshold_mm: Optional[float] = None):
    """Mean keypoint error per iteration (log scale), with the threshold when given."""
    errs = align_result.errors_mm
    ax.semilogy(np.arange(len(errs)), np.maximum(errs, 1e-3), "o-", label="error")
    if threshold_mm is not None:
        ax.axhline(threshold_mm, color="tab:red", ls="--", lw=1, label=f"threshold {threshold_mm:g} mm")
    ax.set_xlabel("iteration")
    ax.set_ylabel("mean keypoint error (mm)")
    ax.set_title(f"{align_result.loop} loop: {'converged' if align_result.converged else 'not converged'}")
    ax.set_xticks(np.arange(len(errs)))
    ax.legend(loc="upper right", fontsize=8)
    return ax


#: Size of :func:`error_curve_figure`, inches (width, height): a panel's width, not a page's.
ERROR_CURVE_SIZE = (4.0, 2.6)


def error_curve_figure(align_result, threshold_mm: Optional[float] = None,
                       size=ERROR_CURVE_SIZE):
    """:func:`draw_error_curve` on a figure of its own, ``size`` inches (width, height).

    A bare :class:`matplotlib.figure.Figure`, not pyplot's: it never shows itself in a notebook,
    needs no closing and leaves no global state, so a panel can draw it again on every run.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=size)
    FigureCanvasAgg(fig)
    draw_error_curve(fig.subplots(), align_result, threshold_mm)
    fig.tight_layout()
    return fig


#: What :func:`sweep_figure` draws per setting: (row field, how to reduce the trials, y label).
SWEEP_PANELS = (("success", "mean", "success rate"), ("iterations", "mean", "iterations (mean)"),
                ("matches", "mean", "matches, first capture"),
                ("align_seconds", "median", "align time (s, median)"))


def sweep_table(rows, setting: str) -> dict:
    """The rows of one setting reduced over the trials: ``{field: (values, ys)}`` for each
    field of :data:`SWEEP_PANELS`, values sorted, ndarray of shape (V,) each."""
    mine = [r for r in rows if r.setting == setting]
    values = np.array(sorted({r.value for r in mine}))
    out = {}
    for name, how, _ in SWEEP_PANELS:
        reduce = np.nanmedian if how == "median" else np.nanmean
        out[name] = (values, np.array([reduce([float(getattr(r, name)) for r in mine if r.value == v])
                                       for v in values]))
    return out


def sweep_figure(rows, settings=None, marks=None):
    """Outcomes against each setting of a sweep (:func:`litebot.sweep.sweep_settings`): one row
    of axes per setting (success rate, mean iterations, mean matches of the first capture,
    median alignment time), values on a log axis; ``marks`` = {setting: value} draws the
    default's value as a dotted line. Returns the pyplot figure."""
    import matplotlib.pyplot as plt

    settings = list(dict.fromkeys(r.setting for r in rows)) if settings is None else list(settings)
    fig, axes = plt.subplots(len(settings), len(SWEEP_PANELS), figsize=(10, 2.3 * len(settings)),
                             squeeze=False)
    for row_axes, setting in zip(axes, settings):
        table = sweep_table(rows, setting)
        n = len({r.trial for r in rows if r.setting == setting})
        for ax, (name, _, label) in zip(row_axes, SWEEP_PANELS):
            x, y = table[name]
            ax.semilogx(x, y, "o-")
            if marks and setting in marks:
                ax.axvline(marks[setting], color="grey", ls=":", lw=1)
            ax.set_xlabel(f"{setting} ({n} trials)", fontsize=8)
            ax.set_ylabel(label, fontsize=8)
            ax.tick_params(labelsize=7)
            if name == "success":
                ax.set_ylim(-0.05, 1.05)
    fig.tight_layout()
    return fig


def iteration_matches_figure(iteration, demo_context):
    """The live capture of one iteration beside the demonstration context, with its matches
    after every filter stage (:func:`litebot.viz.matching.draw_match_stages`)."""
    import matplotlib.pyplot as plt

    from .matching import draw_match_stages, side_by_side

    fig, ax = plt.subplots(figsize=(8, 4))
    est = iteration.estimate
    if est.matches is not None and len(est.matches.query):
        draw_match_stages(ax, iteration.live.rgb, demo_context.rgb, est.matches)
    else:
        ax.imshow(side_by_side(iteration.live.rgb, demo_context.rgb)[0])
        ax.axis("off")
    ax.set_title(f"iteration {iteration.index}: error {iteration.error_mm:.1f} mm "
                 f"({iteration.decided or 'no estimate'}); live | demonstration", fontsize=9)
    fig.tight_layout()
    return fig


def draw_trajectories(ax, trajectories: dict, marks=None):
    """Top view (x, y) of keyframe trajectories, ``{label: (K, 8) keyframes}``, with an arrow
    along each pose's gripper x axis; ``marks`` = {label: (N, 2) points} (e.g. dominoes)."""
    for label, kf in trajectories.items():
        poses, _ = keyframes_to_poses(kf)
        xy = poses[:, :2, 3]
        line, = ax.plot(xy[:, 0], xy[:, 1], "o-", label=label)
        ax.quiver(xy[:, 0], xy[:, 1], poses[:, 0, 1], poses[:, 1, 1], color=line.get_color(),
                  scale=25, width=0.004)
    for label, pts in (marks or {}).items():
        pts = np.asarray(pts)
        ax.plot(pts[:, 0], pts[:, 1], "s", ms=5, alpha=0.6, label=label)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(fontsize=8)
    return ax


def save_figure(fig, path) -> Path:
    import matplotlib.pyplot as plt

    path = Path(path)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def write_gif(frames: List[np.ndarray], path, size=(240, 180), max_frames: int = 60,
              frame_ms: int = 120) -> Path:
    """Write rgb frames (H, W, 3) uint8 as an animated GIF, resized to ``size`` and thinned to
    at most ``max_frames`` (the last frame is held a little longer)."""
    from PIL import Image

    if not frames:
        raise ValueError("no frames to write")
    idx = np.unique(np.linspace(0, len(frames) - 1, min(max_frames, len(frames))).round().astype(int))
    images = [Image.fromarray(frames[i]).resize(size, Image.BILINEAR).convert(
        "P", palette=Image.ADAPTIVE, colors=128) for i in idx]
    durations = [frame_ms] * (len(images) - 1) + [frame_ms * 8]
    path = Path(path)
    images[0].save(path, save_all=True, append_images=images[1:], duration=durations, loop=0,
                   optimize=True)
    return path


class _Forwarding:
    """The part of a :class:`litebot.robot.Robot` that a wrapper passes on unchanged: what the
    wrapped robot sees and where it is. ``_from_to(X_WE)`` is (current pose, commanded pose)."""

    def capture(self, window=None):
        return robot_capture(self.robot, window)

    def ee_pose(self):
        return self.robot.ee_pose()

    def _from_to(self, X_WE):
        return np.asarray(self.robot.ee_pose(), dtype=float), np.asarray(X_WE, dtype=float)


class FrameRecorder(_Forwarding):
    """A :class:`litebot.robot.Robot` that forwards to another and grabs a picture as it moves.

    Each ``move_to`` is split into ``pieces`` consecutive moves along the same straight path
    (positions linear, orientations by slerp), and ``grab()`` is called after each piece; so a
    run of a dozen moves yields a few dozen frames. ``grab`` is any callable returning an rgb
    image, e.g. the simulator's ``world.shoulder_view`` (the pipeline never sees the frames).
    """

    def __init__(self, robot, grab: Callable[[], np.ndarray], pieces: int = 3):
        self.robot = robot
        self.grab = grab
        self.pieces = pieces
        self.frames: List[np.ndarray] = []

    def snap(self) -> None:
        self.frames.append(np.asarray(self.grab()))

    def move_to(self, X_WE, steps=None):
        X0, X1 = self._from_to(X_WE)
        q0, q1 = matrix_to_quat(X0[:3, :3], project=True), matrix_to_quat(X1[:3, :3], project=True)
        n = self.pieces
        for k in range(1, n + 1):
            s = k / n
            X = X1 if k == n else pose_to_matrix((1 - s) * X0[:3, 3] + s * X1[:3, 3], quat_slerp(q0, q1, s))
            self.robot.move_to(X, steps=None if steps is None else max(1, steps // n))
            self.snap()

    def check_reach(self, X_WE, q_start=None):
        """The wrapped robot's reachability query (unknown when it has none); nothing moves,
        so nothing is grabbed."""
        from ..robot import check_reach
        return check_reach(self.robot, X_WE, q_start=q_start)

    def open_gripper(self):
        self.robot.open_gripper()
        self.snap()

    def close_gripper(self):
        self.robot.close_gripper()
        self.snap()


class OvershootingRobot(_Forwarding):
    """A :class:`litebot.robot.Robot` that carries out every move ``gain`` times too far.

    A commanded pose ``X`` from the current ``X0`` is the step ``X X0^-1``; this robot moves by
    that step's translation times ``gain`` and its rotation (as a rotation vector) times
    ``gain``, and reports where it really is. ``gain=1`` forwards the moves unchanged. Above 2
    each correction lands farther on the other side than it started: a servo loop with too
    much gain, or a hand-eye calibration off by a factor, which the closed loop's divergence
    test exists for (:func:`litebot.align.closed_loop`). It has no reachability query, so
    every step is commanded and the simulator is the judge.
    """

    def __init__(self, robot, gain: float = 2.5):
        self.robot = robot
        self.gain = float(gain)

    def move_to(self, X_WE, steps=None):
        X0, X1 = self._from_to(X_WE)
        axis, angle = quat_to_axis_angle(matrix_to_quat(X1[:3, :3] @ X0[:3, :3].T, project=True))
        turn = quat_to_matrix(axis_angle_to_quat(axis, self.gain * angle))
        position = X0[:3, 3] + self.gain * (X1[:3, 3] - X0[:3, 3])
        X = pose_to_matrix(position, matrix_to_quat(turn @ X0[:3, :3], project=True))
        self.robot.move_to(X, steps=steps)
