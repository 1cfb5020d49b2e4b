"""The line between LiteBot and a robot: one observation type and the few methods the pipeline calls.

``litebot.sim.World`` implements :class:`Robot`; a real arm with a wrist RGB-D camera implements
the same methods and runs the same pipeline. Ground truth (object poses, success checks) stays on
the simulator's side of this line: nothing here can read it.
"""

from __future__ import annotations

import inspect
from dataclasses import dataclass, field
from typing import Optional, Protocol, runtime_checkable

import numpy as np


@dataclass(frozen=True)
class Observation:
    """One capture of the wrist RGB-D camera (thesis 3.2.4: the context Sigma, and more).

    Attributes
    ----------
    rgb : ndarray of shape (H, W, 3), uint8
    depth : ndarray of shape (H, W), float32
        Metric depth along the optical axis, metres; background at ``far``.
    segmentation : ndarray of shape (H, W), int32, or None
        Body id per pixel (-1 for background). Simulator only: a real camera has none.
    view : ndarray of shape (4, 4)
        OpenGL view matrix V (world to eye), the thesis's extrinsics.
    projection : ndarray of shape (4, 4)
        OpenGL projection matrix.
    K : ndarray of shape (3, 3)
        Intrinsics in pixels.
    X_WC : ndarray of shape (4, 4)
        Pose of the camera (OpenCV frame: x right, y down, z forward) in the world, metres.
    X_WE : ndarray of shape (4, 4)
        Pose of the end effector when the image was taken.
    renderer : str
        Which renderer made the image (``"egl"``, ``"tiny"``, or a real camera's name).
    near, far : float
        Clipping planes in metres.
    meta : dict
        What else the camera said: ``"render_seconds"``, and ``"window"`` when only part of the
        image was taken (:attr:`window`).
    """

    rgb: np.ndarray
    depth: np.ndarray
    segmentation: Optional[np.ndarray]
    view: np.ndarray
    projection: np.ndarray
    K: np.ndarray
    X_WC: np.ndarray
    X_WE: np.ndarray
    renderer: str
    near: float = 0.01
    far: float = 10.0
    meta: dict = field(default_factory=dict)

    @property
    def size(self) -> tuple:
        """Image size as (width, height) in pixels."""
        return (self.rgb.shape[1], self.rgb.shape[0])

    @property
    def window(self) -> tuple:
        """``(row0, row1, col0, col1)``, the half-open rectangle of pixels the camera took: the
        whole image unless the capture was asked for a window (:func:`capture`). Outside it the
        image holds no measurement: rgb 0, depth 0 (which :func:`litebot.camera.valid_depth`
        rejects), segmentation -1."""
        window = self.meta.get("window")
        if window is None:
            return (0, self.rgb.shape[0], 0, self.rgb.shape[1])
        return tuple(int(v) for v in window)


@runtime_checkable
class Robot(Protocol):
    """What LiteBot needs of an arm with a wrist RGB-D camera.

    Poses are 4x4 homogeneous matrices in the robot's world frame, metres.

    Its ``capture`` may take a ``window=(row0, row1, col0, col1)`` keyword: take only those
    pixels, the rest of the image left empty (:attr:`Observation.window`). A simulator renders
    fewer pixels, so a window is cheaper; the pipeline asks through :func:`capture`, which calls
    a robot without the keyword for the whole image.

    A robot may also answer ``check_reach(X_WE, q_start=None) -> Reach`` (is the pose reachable,
    asked without moving; ``litebot.sim.World`` does). It is optional, so not a member here (a
    real arm's driver may lack it): the pipeline asks through :func:`check_reach`, which treats a
    robot without it as "unknown, assume reachable". A refused ``move_to`` should raise a
    :class:`MoveRefused`.
    """

    def capture(self) -> Observation:
        """Take one wrist RGB-D image at the current pose."""

    def ee_pose(self) -> np.ndarray:
        """The current end-effector pose X_WE, ndarray of shape (4, 4)."""

    def move_to(self, X_WE: np.ndarray, steps: Optional[int] = None) -> None:
        """Move the end effector to X_WE along a Cartesian path of ``steps`` waypoints (the
        arm's own choice when None); raise an error naming the residual if it cannot."""

    def open_gripper(self) -> None:
        """Open the gripper fully."""

    def close_gripper(self) -> None:
        """Close the gripper with its grasping force."""

    @property
    def gripper_closed(self) -> bool:
        """Whether the gripper was last told to close (the recorder's keyframes carry it)."""


class MoveRefused(RuntimeError):
    """The robot refused a commanded pose and did not move (``litebot.sim.panda.UnreachableError``
    is one). A driver of a real arm should raise a subclass of it, so the pipeline can tell a
    refused move from a crash."""


@dataclass(frozen=True)
class Reach:
    """Whether the arm can put its end effector at a pose, asked without moving it.

    Attributes
    ----------
    reachable : bool
        A joint solution lands within the robot's tolerances (the simulator's: 1 mm, 0.5 deg).
    position_error_m : float
        Residual of the best solution, metres (``inf`` when every solution leaves the joint
        limits; ``nan`` when unknown).
    angle_error_rad : float
        Its orientation residual, radians (``inf`` / ``nan`` as above).
    joints : ndarray or None
        The robot's own solution (for the simulated Panda, shape (9,): 7 angles in radians, 2
        finger openings in metres); pass it back as ``q_start`` to check the next pose of a path
        from there. Opaque to the pipeline.
    known : bool
        False when the robot has no reachability query (:func:`check_reach`'s fallback): the
        pose is then assumed reachable, and the move itself may still refuse it.
    """

    reachable: bool
    position_error_m: float = 0.0
    angle_error_rad: float = 0.0
    joints: Optional[np.ndarray] = field(default=None, repr=False)
    known: bool = True

    def __bool__(self) -> bool:
        return bool(self.reachable)

    def describe(self) -> str:
        """The residual as text, e.g. ``"best residual 148.9 mm, 1.96 deg"``."""
        if not self.known:
            return "reachability unknown (the robot has no check_reach)"
        return (f"best residual {1000 * self.position_error_m:.1f} mm, "
                f"{np.degrees(self.angle_error_rad):.2f} deg")


#: What :func:`check_reach` answers for a robot without a reachability query.
UNKNOWN_REACH = Reach(True, float("nan"), float("nan"), None, known=False)


def capture(robot, window: Optional[tuple] = None) -> Observation:
    """``robot.capture(window=window)``, or the whole image when there is no ``window`` or the
    robot's ``capture`` takes none (a window only saves time: the whole image holds it).

    Parameters
    ----------
    robot : Robot
    window : tuple of 4 int, optional
        ``(row0, row1, col0, col1)``, a half-open rectangle of pixels of the full image.
    """
    if window is None or not takes_window(robot):
        return robot.capture()
    return robot.capture(window=tuple(int(v) for v in window))


def takes_window(robot) -> bool:
    """Whether ``robot.capture`` takes a ``window`` keyword (:func:`capture`)."""
    try:
        return "window" in inspect.signature(robot.capture).parameters
    except (TypeError, ValueError):  # a builtin or a C extension's method: no window
        return False


def check_reach(robot, X_WE: np.ndarray, q_start=None) -> Reach:
    """Ask ``robot.check_reach(X_WE, q_start)`` whether the pose is reachable, without moving.

    A robot without the method (a real arm's driver may have none) gets :data:`UNKNOWN_REACH`:
    unknown, assumed reachable, so the pipeline runs as before and ``move_to`` remains the judge.

    Parameters
    ----------
    robot : Robot
    X_WE : ndarray of shape (4, 4)
        Target end-effector pose in the robot's world frame, metres.
    q_start : optional
        ``joints`` of the previous pose's :class:`Reach`, to solve from there (a path's next
        pose); None: from where the arm stands now.
    """
    query = getattr(robot, "check_reach", None)
    if query is None:
        return UNKNOWN_REACH
    return query(np.asarray(X_WE, dtype=float), q_start=q_start)
