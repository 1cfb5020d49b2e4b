"""Lift matched pixels to 3-D points with the depth maps (thesis 3.8: "we convert all keypoints to
world coordinates first", so the translation comes out in metres).

A pair survives only when both its ends have a valid depth: inside the image, finite, positive and
short of the far plane (background). Frames: ``p_live_C`` is in the live camera's frame,
``p_demo_C`` in the demonstration camera's, ``p_*_W`` in the world when the camera poses
``X_WC_*`` are given.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from litebot.camera import sample_depth, transform_points, lift_pixels


class DepthError(ValueError):
    """A depth map that is not a 2-D array of metric depths, or intrinsics of the wrong shape."""


def check_depth(depth: np.ndarray, name: str = "depth") -> np.ndarray:
    """Return ``depth`` as a float array of shape (H, W), or raise :class:`DepthError`."""
    depth = np.asarray(depth)
    if depth.ndim != 2 or depth.size == 0:
        raise DepthError(f"{name} must be a non-empty (H, W) array of metres, got shape {depth.shape}"
                         + ("; squeeze the channel axis" if depth.ndim == 3 and depth.shape[2] == 1 else ""))
    if not np.issubdtype(depth.dtype, np.floating):
        raise DepthError(f"{name} must hold metres as floats, got {depth.dtype}; convert PyBullet's "
                         "buffer with litebot.camera.depth_buffer_to_metres")
    return depth


@dataclass(frozen=True)
class Lifted:
    """Matched pixels lifted to 3-D.

    Attributes
    ----------
    p_live_C, p_demo_C : ndarray of shape (M, 3)
        Points of the M surviving pairs in each camera's own frame, metres.
    p_live_W, p_demo_W : ndarray of shape (M, 3) or None
        The same in the world frame, when ``X_WC_live`` / ``X_WC_demo`` were given.
    uv_live, uv_demo : ndarray of shape (M, 2)
        Pixels of the surviving pairs.
    valid : ndarray of bool, shape (N,)
        Which input pairs survived.
    n_dropped : int
        Pairs dropped for invalid depth at either end.
    message : str
        Why no pair survived, when none did.

    Falsy when no pair survives.
    """

    p_live_C: np.ndarray
    p_demo_C: np.ndarray
    p_live_W: np.ndarray | None
    p_demo_W: np.ndarray | None
    uv_live: np.ndarray
    uv_demo: np.ndarray
    valid: np.ndarray
    n_dropped: int
    message: str = ""

    def __len__(self) -> int:
        return len(self.p_live_C)

    def __bool__(self) -> bool:
        return len(self.p_live_C) > 0


def lift_matches(uv_live: np.ndarray, uv_demo: np.ndarray, depth_live: np.ndarray,
                 depth_demo: np.ndarray, K_live: np.ndarray, K_demo: np.ndarray,
                 X_WC_live: np.ndarray | None = None, X_WC_demo: np.ndarray | None = None,
                 far: float = 10.0) -> Lifted:
    """Back-project both ends of each match with its own depth map and camera.

    Parameters
    ----------
    uv_live, uv_demo : ndarray of shape (N, 2)
        Matched pixels, continuous coordinates (centres at +0.5).
    depth_live, depth_demo : ndarray of shape (H, W) and (H', W')
        Metric depth maps, metres along each optical axis.
    K_live, K_demo : ndarray of shape (3, 3)
        Intrinsics.
    X_WC_live, X_WC_demo : ndarray of shape (4, 4), optional
        Camera poses in the world; both or neither.
    far : float
        Far plane in metres: depths at it are background.

    Returns
    -------
    Lifted

    Raises
    ------
    DepthError
        Depth maps not (H, W) floats, or intrinsics not (3, 3).
    ValueError
        ``uv_live`` and ``uv_demo`` of different lengths, or only one pose given.

    Examples
    --------
    >>> from litebot.camera import intrinsics
    >>> K = intrinsics(4, 4, 90.0)
    >>> depth = np.full((4, 4), 0.5); depth[0, 0] = 10.0          # one background pixel
    >>> uv = np.array([[2.5, 2.5], [0.5, 0.5]])
    >>> res = lift_matches(uv, uv, depth, depth, K, K)
    >>> res.n_dropped, res.p_live_C.round(3).tolist()
    (1, [[0.125, 0.125, 0.5]])
    """
    uv_live = np.asarray(uv_live, float).reshape(-1, 2)
    uv_demo = np.asarray(uv_demo, float).reshape(-1, 2)
    if len(uv_live) != len(uv_demo):
        raise ValueError(f"uv_live has {len(uv_live)} points but uv_demo has {len(uv_demo)}")
    depth_live = check_depth(depth_live, "depth_live")
    depth_demo = check_depth(depth_demo, "depth_demo")
    for name, K in (("K_live", K_live), ("K_demo", K_demo)):
        if np.shape(K) != (3, 3):
            raise DepthError(f"{name} must be a (3, 3) intrinsic matrix, got shape {np.shape(K)}")
    if (X_WC_live is None) != (X_WC_demo is None):
        raise ValueError("give both camera poses X_WC_live and X_WC_demo, or neither")

    z_live, ok_live = sample_depth(depth_live, uv_live, far)
    z_demo, ok_demo = sample_depth(depth_demo, uv_demo, far)
    valid = ok_live & ok_demo
    p_live_C = lift_pixels(uv_live[valid], z_live[valid], np.asarray(K_live, float))
    p_demo_C = lift_pixels(uv_demo[valid], z_demo[valid], np.asarray(K_demo, float))
    p_live_W = p_demo_W = None
    if X_WC_live is not None:
        p_live_W = transform_points(np.asarray(X_WC_live, float), p_live_C)
        p_demo_W = transform_points(np.asarray(X_WC_demo, float), p_demo_C)
    n_dropped = int(len(valid) - valid.sum())
    message = ""
    if not valid.any():
        message = ("no match has valid depth at both ends" if len(valid) else "no matches to lift") + \
            ": keypoints on the background or outside the image carry no 3-D position"
    return Lifted(p_live_C, p_demo_C, p_live_W, p_demo_W, uv_live[valid], uv_demo[valid], valid,
                  n_dropped, message)
