"""Pose errors (thesis 4.1): translation error in metres, rotation error as a geodesic angle, and
a rotation error that ignores an object's symmetry (the Lego brick's four-fold studs, the ball).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from litebot.rotations import matrix_angle_between


def _rotation(R, name):
    R = np.asarray(R, float)
    if R.shape != (3, 3):
        raise ValueError(f"{name} must be a (3, 3) rotation matrix, got shape {R.shape}")
    return R


def translation_error(t_est: np.ndarray, t_true: np.ndarray) -> float:
    """Euclidean distance between two translations (or positions), metres (thesis 4.1.1, ``d``)."""
    t_est, t_true = np.asarray(t_est, float).reshape(-1), np.asarray(t_true, float).reshape(-1)
    if t_est.shape != t_true.shape:
        raise ValueError(f"translations of shapes {t_est.shape} and {t_true.shape}")
    return float(np.linalg.norm(t_est - t_true))


def rotation_error(R_est: np.ndarray, R_true: np.ndarray) -> float:
    """Geodesic angle between two rotations, degrees.

    ``E = R_est^T R_true`` rotates the estimate onto the truth; its angle is
    ``arccos(clip((trace(E) - 1) / 2, -1, 1))``. Thesis 4.1.1 writes ``(trace(E) - 1) / 2`` without
    the arccos: that is the cosine of the angle, not the angle. The clip guards against rounding
    pushing the cosine just outside [-1, 1].

    Examples
    --------
    >>> c, s = np.cos(np.pi / 3), np.sin(np.pi / 3)
    >>> round(rotation_error(np.eye(3), [[c, -s, 0], [s, c, 0], [0, 0, 1]]), 6)
    60.0
    """
    return float(np.degrees(matrix_angle_between(_rotation(R_est, "R_est"), _rotation(R_true, "R_true"))))


def _about(axis, angle) -> np.ndarray:
    k = np.asarray(axis, float)
    k = k / np.linalg.norm(k)
    Kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * Kx + (1 - np.cos(angle)) * Kx @ Kx


def symmetric_rotation_error(R_est: np.ndarray, R_true: np.ndarray, symmetry: str = "none",
                             axis=(0.0, 0.0, 1.0)) -> float:
    """Rotation error that does not count rotations the object's symmetry makes invisible.

    Parameters
    ----------
    R_est, R_true : ndarray of shape (3, 3)
    symmetry : {"none", "z4", "sphere"} or "z<N>"
        ``"zN"``: N-fold symmetry about ``axis`` (``"z4"``: the Lego brick, whose studs repeat
        every 90 degrees): the smallest error over ``R_true S_k``, ``S_k`` the rotation by
        ``360 k / N`` degrees about ``axis``. ``"sphere"``: any rotation looks the same (the ball),
        the error is 0 and only translation counts.
    axis : array_like of shape (3,)
        Symmetry axis in the frame ``R_true`` rotates from (the object's own frame for an absolute
        orientation; for a demo-to-live rotation of an upright object, the vertical).

    Returns
    -------
    float
        Degrees.

    Examples
    --------
    >>> c, s = np.cos(np.radians(95)), np.sin(np.radians(95))
    >>> Rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    >>> round(symmetric_rotation_error(Rz, np.eye(3), "z4"), 6), symmetric_rotation_error(Rz, np.eye(3), "sphere")
    (5.0, 0.0)
    """
    R_est, R_true = _rotation(R_est, "R_est"), _rotation(R_true, "R_true")
    if symmetry == "none":
        return rotation_error(R_est, R_true)
    if symmetry == "sphere":
        return 0.0
    m = re.fullmatch(r"z(\d+)", symmetry)
    if not m or int(m.group(1)) < 1:
        raise ValueError(f"symmetry must be 'none', 'sphere' or 'z<N>' (e.g. 'z4'), got {symmetry!r}")
    n = int(m.group(1))
    return min(rotation_error(R_est, R_true @ _about(axis, 2 * np.pi * k / n)) for k in range(n))


#: Symmetries of thesis test objects (Appendix B) that change how rotation errors read: the
#: Lego brick's studs repeat every 90 degrees about its vertical; the ball shows no rotation.
OBJECT_SYMMETRY = {"lego": "z4", "ball": "sphere", "mug": "none"}


@dataclass(frozen=True)
class PoseError:
    """Errors of an estimated pose against the truth.

    Attributes
    ----------
    translation_m : float
        Position error, metres.
    rotation_deg : float
        Geodesic rotation error, degrees (ignoring symmetry).
    symmetric_rotation_deg : float
        Rotation error modulo the object's symmetry, degrees (0 for a sphere).
    rotation_observable : bool
        False for a sphere: report translation only.
    """

    translation_m: float
    rotation_deg: float
    symmetric_rotation_deg: float
    rotation_observable: bool


def pose_error(X_est: np.ndarray, X_true: np.ndarray, symmetry: str = "none",
               axis=(0.0, 0.0, 1.0)) -> PoseError:
    """Translation and rotation errors of two (4, 4) poses, with the symmetry-aware rotation error."""
    X_est, X_true = np.asarray(X_est, float), np.asarray(X_true, float)
    if X_est.shape != (4, 4) or X_true.shape != (4, 4):
        raise ValueError(f"poses must be (4, 4), got {X_est.shape} and {X_true.shape}")
    R_est, R_true = X_est[:3, :3], X_true[:3, :3]
    return PoseError(translation_error(X_est[:3, 3], X_true[:3, 3]), rotation_error(R_est, R_true),
                     symmetric_rotation_error(R_est, R_true, symmetry, axis), symmetry != "sphere")
