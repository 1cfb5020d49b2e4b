"""The line between LiteBot and a robot: one observation type and the few methods the pipeline calls.

``litebot.sim.World`` implements :class:`Robot`; a real arm with a wrist RGB-D camera implements
the same methods and runs the same pipeline. Ground truth (object poses, success checks) stays on
the simulator's side of this line: nothing here can read it.
"""

from __future__ import annotations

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


@runtime_checkable
class Robot(Protocol):
    """What LiteBot needs of an arm with a wrist RGB-D camera.

    Poses are 4x4 homogeneous matrices in the robot's world frame, metres.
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
