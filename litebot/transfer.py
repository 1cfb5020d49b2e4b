"""Trajectory transfer (thesis 3.5): the demonstration's keyframes moved into the live scene.

Once the end effector is aligned to the live object (:mod:`litebot.align`), its pose ``X_WE_live``
stands to the live object as the demonstration's start pose ``X_WE_demo`` stood to the
demonstration object. The offset between the two poses is then the object's motion, and it
carries every keyframe of the demonstration over.

Two ways to apply it:

``"paper"``
    As the thesis writes it (3.5, Algorithm 2 lines 11-13)::

        M = E_live - E_demo        R = Phi_live Phi_demo^-1        tau' = {P + M, R O}

    The positions are shifted by ``M`` and the orientations turned by ``R``, but the positions are
    not turned. That is exact when the object only translates, or when every keyframe position
    lies on the vertical through the start pose. It fails when the object turns and the
    trajectory reaches away from the start pose: the domino line rotated about its first
    domino (Appendix B) is pushed along the old direction of the line, beside it.

``"rigid"`` (default)
    The offset as one rigid motion ``X_offset = X_WE_live X_WE_demo^-1`` applied to every keyframe
    pose, ``X_k' = X_offset X_k``: positions rotate with the object too, as the equality
    ``E_live^(obj_live) = E_demo^(obj_demo)`` of 3.5 asks for every pose of the trajectory.
"""

from __future__ import annotations

import numpy as np

from .demo import check_keyframes, keyframes_to_poses, poses_to_keyframes

METHODS = ("rigid", "paper")


class TransferError(ValueError):
    """Arguments :func:`transfer` cannot use (unknown method, poses that are not rigid)."""


def _rigid_pose(X, name: str) -> np.ndarray:
    X = np.asarray(X, dtype=float)
    if X.shape != (4, 4):
        raise TransferError(f"{name} must be a (4, 4) pose, got shape {X.shape}")
    R = X[:3, :3]
    if not (np.allclose(R @ R.T, np.eye(3), atol=1e-6) and np.linalg.det(R) > 0
            and np.allclose(X[3], [0, 0, 0, 1])):
        raise TransferError(f"{name} is not a rigid transform (rotation with det +1, last row 0 0 0 1)")
    return X


def offset(X_WE_demo: np.ndarray, X_WE_live: np.ndarray) -> np.ndarray:
    """The rigid offset ``X_WE_live X_WE_demo^-1``, ndarray of shape (4, 4).

    It maps demonstration-scene world points onto live-scene ones: after a converged alignment,
    the object's motion.
    """
    return _rigid_pose(X_WE_live, "X_WE_live") @ np.linalg.inv(_rigid_pose(X_WE_demo, "X_WE_demo"))


def motion_at(X_offset: np.ndarray, p_W) -> tuple:
    """How far ``X_offset`` moves the point ``p_W`` and how far it turns about the vertical:
    ``(distance_m, yaw_deg)``.

    The offset's own translation column is its motion of the world's origin, which a turn
    carries far (0.29 m for a mug moved 5 cm and turned 30 degrees half a metre from the arm's
    base): at the object it is how far the object moved.

    Parameters
    ----------
    X_offset : ndarray of shape (4, 4)
        A rigid motion of the world, e.g. :func:`offset`.
    p_W : array_like of shape (3,)
        A point of the demonstration's scene, metres (the object's centre).

    Examples
    --------
    >>> X = np.eye(4); X[:2, :2] = [[0, -1], [1, 0]]; X[:3, 3] = [0.5, -0.5, 0]  # 90 deg about (0.5, 0)
    >>> distance, yaw = motion_at(X, [0.5, 0.0, 0.0])
    >>> round(distance, 9), round(yaw, 6)
    (0.0, 90.0)
    """
    X = _rigid_pose(X_offset, "X_offset")
    p = np.asarray(p_W, dtype=float).reshape(3)
    moved = X[:3, :3] @ p + X[:3, 3]
    return float(np.linalg.norm(moved - p)), float(np.degrees(np.arctan2(X[1, 0], X[0, 0])))


def transfer(demo_keyframes, X_WE_demo: np.ndarray, X_WE_live: np.ndarray,
             method: str = "rigid") -> np.ndarray:
    """Move a demonstration's keyframes into the live scene (thesis 3.5).

    Parameters
    ----------
    demo_keyframes : array_like of shape (K, 8)
        Rows ``[x, y, z, qx, qy, qz, qw, g]`` in the world frame, metres; the gripper column is
        kept. Convention: quaternions are [x, y, z, w].
    X_WE_demo : ndarray of shape (4, 4)
        End-effector pose the demonstration's context was captured from (``E_demo, Phi_demo``).
    X_WE_live : ndarray of shape (4, 4)
        End-effector pose once aligned to the live object (``E_live, Phi_live``).
    method : {"rigid", "paper"}
        ``"rigid"``: ``X_k' = X_WE_live X_WE_demo^-1 X_k``. ``"paper"``: ``{P + M, R O}`` with
        ``M = E_live - E_demo`` and ``R = Phi_live Phi_demo^-1``, exactly as 3.5 writes it.

    Returns
    -------
    ndarray of shape (K, 8)
        The transferred keyframes (canonical quaternions, ``w >= 0``).

    Raises
    ------
    TransferError
        Unknown method, or a pose that is not rigid.
    KeyframeError
        Malformed keyframes.

    Examples
    --------
    A quarter turn about the start pose's vertical: the keyframe 10 cm ahead of the start pose
    swings round with ``rigid`` and stays put with ``paper``.

    >>> X_demo = np.eye(4)
    >>> X_live = np.eye(4); X_live[:3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]
    >>> kf = np.array([[0.1, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0]])
    >>> transfer(kf, X_demo, X_live, "rigid")[0, :3].round(3).tolist()
    [0.0, 0.1, 0.0]
    >>> transfer(kf, X_demo, X_live, "paper")[0, :3].round(3).tolist()
    [0.1, 0.0, 0.0]
    """
    if method not in METHODS:
        raise TransferError(f"transfer method must be one of {METHODS}, got {method!r}")
    kf = check_keyframes(demo_keyframes)
    X_demo = _rigid_pose(X_WE_demo, "X_WE_demo")
    X_live = _rigid_pose(X_WE_live, "X_WE_live")
    poses, gripper = keyframes_to_poses(kf)
    if method == "rigid":
        moved = np.einsum("ij,kjl->kil", X_live @ np.linalg.inv(X_demo), poses)
    else:
        M = X_live[:3, 3] - X_demo[:3, 3]
        R = X_live[:3, :3] @ X_demo[:3, :3].T
        moved = poses.copy()
        moved[:, :3, 3] = poses[:, :3, 3] + M
        moved[:, :3, :3] = np.einsum("ij,kjl->kil", R, poses[:, :3, :3])
    return poses_to_keyframes(moved, gripper)
