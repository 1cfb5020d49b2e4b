"""Running a demonstration of several stages (thesis 5.1): what each stage did, and whether its
first live view shows anything to align to.

A stage of a demonstration (:class:`litebot.demo.Stage`) is a run of keyframes with its own
context: the wrist view of the object the stage works on, captured when the gripper changed
or where the demonstrator cut. :meth:`litebot.bot.LiteBot.run` aligns to each stage's context
in turn and executes that stage's keyframes moved by that stage's offset, so that a second
object that moved on its own is reached where it stands (5.1's spoon into the mug).

After a grasp the held object hangs in front of the wrist camera. Its pixels move with the
camera, so they say nothing of the scene: a later stage's estimate leaves out what is nearer
than :attr:`litebot.bot.Config.held_depth_m` (:attr:`litebot.estimate.EstimateConfig.min_depth_m`),
and :func:`check_view` ends the stage with a named status, rather than a blind guess, when that
leaves too little to see.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from .camera import valid_depth
from .foreground import foreground_from_depth

VIEW_STATUSES = ("view_blocked", "view_empty")
#: After a grasp, what is nearer the wrist camera than this is the held object (metres): the
#: Panda's fingertips are 7.5 cm in front of it, the table at least 0.2 m below it at the start
#: poses (:attr:`litebot.bot.Config.held_depth_m`'s default).
HELD_DEPTH_M = 0.15


@dataclass(frozen=True)
class ViewCheck:
    """What a stage's first live view holds (:func:`check_view`).

    Attributes
    ----------
    status : {"ok", "view_blocked", "view_empty"}
        ``"view_blocked"``: the held object covers most of the image; ``"view_empty"``: too
        little valid depth, or too few pixels standing above the table, once the held object's
        are left out.
    near_share : float
        Share of the image nearer than the held-object depth (the held object), 0-1.
    valid_share : float
        Share of the image with valid depth farther than it, 0-1.
    foreground_share : float
        Share of the image standing above the table, the held object left out, 0-1.
    message : str
    """

    status: str
    near_share: float
    valid_share: float
    foreground_share: float
    message: str = ""

    def __bool__(self) -> bool:
        return self.status == "ok"

    def to_json(self) -> dict:
        return {"status": self.status, "near_share": round(self.near_share, 4),
                "valid_share": round(self.valid_share, 4),
                "foreground_share": round(self.foreground_share, 5), "message": self.message}


def check_view(obs, held_depth_m: Optional[float] = HELD_DEPTH_M, blocked_share: float = 0.5,
               min_valid_share: float = 0.2, min_foreground_share: float = 0.001) -> ViewCheck:
    """Whether a wrist view shows a scene to align to, or the held object hides it.

    Parameters
    ----------
    obs : Observation
        The capture (metric depth (H, W), K, far).
    held_depth_m : float or None
        Pixels nearer than this are the held object, metres (None: nothing is held).
    blocked_share : float
        More of the image than this held-object pixels: ``"view_blocked"``.
    min_valid_share : float
        Less of the image than this with valid depth beyond the held object: ``"view_empty"``.
    min_foreground_share : float
        Less of the image than this standing above the table (the foreground of
        :func:`litebot.foreground.foreground_from_depth` on the pixels beyond the held object):
        ``"view_empty"`` (0.001: 262 pixels at 512 x 512).

    Returns
    -------
    ViewCheck
        Falsy with a message saying what hid the scene.
    """
    depth = np.asarray(obs.depth)
    valid = valid_depth(depth, obs.far)
    near = valid & (depth < held_depth_m) if held_depth_m is not None else np.zeros_like(valid)
    n = depth.size
    near_share = float(np.count_nonzero(near)) / n
    beyond = valid & ~near
    valid_share = float(np.count_nonzero(beyond)) / n
    if near_share > blocked_share:
        return ViewCheck("view_blocked", near_share, valid_share, 0.0,
                         f"the held object covers {near_share:.0%} of the wrist image (more than "
                         f"{blocked_share:.0%}): nothing of the scene to align to; mount the camera "
                         "further up the wrist, or cut the stage where the object hangs aside")
    if valid_share < min_valid_share:
        return ViewCheck("view_empty", near_share, valid_share, 0.0,
                         f"only {valid_share:.0%} of the wrist image has depth beyond the held "
                         "object: is the camera looking at the table?")
    fg = foreground_from_depth(np.where(near, np.float32(0.0), depth).astype(np.float32), obs.K,
                               far=obs.far)
    fg_share = float(np.count_nonzero(fg.mask)) / n if fg else 0.0
    if fg_share < min_foreground_share:
        why = fg.message if not fg else (f"{fg_share:.2%} of the image stands above the table "
                                         f"(need {min_foreground_share:.2%})")
        return ViewCheck("view_empty", near_share, valid_share, fg_share,
                         f"nothing to align to in the stage's view: {why}")
    return ViewCheck("ok", near_share, valid_share, fg_share)


@dataclass(frozen=True)
class StageRun:
    """One stage of a run: its view, alignment, transferred keyframes and their execution.

    Attributes
    ----------
    index : int
        The stage, 0 first.
    keyframes : tuple of 2 int
        The demonstration keyframes it covers, ``range(*keyframes)``.
    status : str
        ``"executed"``, a view status (``"view_blocked"``, ``"view_empty"``),
        ``"align_failed"``, ``"unreachable"`` or ``"execute_failed"``.
    message : str
    align : AlignResult or None
        Its iterations (error, matches, time per stage), its offset.
    offset : ndarray of shape (4, 4) or None
        ``X_WE_aligned X_WE_context^-1``: the stage object's motion, its keyframes' transfer.
    trajectory : ndarray of shape (K_i, 8) or None
        Its transferred keyframes [x, y, z, qx, qy, qz, qw, g].
    execution : Execution or None
    reach : ReachCheck or None
    view : ViewCheck or None
        Its first live view's check (stages after the first).
    seconds : dict of str -> float
        ``to_stage``, ``view``, ``align``, ``align_seconds``, ``transfer``, ``reach``,
        ``execute``, as far as the stage went.
    """

    index: int
    keyframes: tuple
    status: str
    message: str = ""
    align: object = None
    offset: Optional[np.ndarray] = None
    trajectory: Optional[np.ndarray] = None
    execution: object = None
    reach: object = None
    view: Optional[ViewCheck] = None
    seconds: dict = field(default_factory=dict)

    def __bool__(self) -> bool:
        return self.status == "executed"

    def to_json(self) -> dict:
        """Per stage: iterations, final error, offset and outcome (the report's ``stages``)."""
        a = self.align
        return {"index": self.index, "keyframes": list(self.keyframes), "status": self.status,
                "message": self.message,
                "iterations": None if a is None else len(a.iterations),
                "converged": None if a is None else bool(a.converged),
                "error_mm": (None if a is None or not len(a.iterations)
                             or not np.isfinite(a.iterations[-1].error_mm)
                             else round(float(a.iterations[-1].error_mm), 4)),
                "align_seconds": None if a is None else round(float(a.align_seconds), 4),
                "offset": None if self.offset is None else np.round(self.offset, 6).tolist(),
                "view": None if self.view is None else self.view.to_json(),
                "seconds": {k: round(float(v), 4) for k, v in self.seconds.items()}}
