"""Pinhole camera geometry: intrinsics, PyBullet's view and projection matrices, depth in metres,
and the round trip between pixels and 3-D points.

Conventions
-----------
- The camera frame ``C`` is OpenCV's: x to the right of the image, y down, z along the optical
  axis. PyBullet's view matrix maps the world into OpenGL's eye frame (x right, y up, looking
  down -z); ``X_CG`` below converts between the two.
- A pixel is addressed by continuous coordinates ``uv = (u, v)``: u along columns, v along rows,
  row 0 at the top of the image. The pixel at column ``i`` and row ``j`` covers
  ``[i, i + 1) x [j, j + 1)``, so its centre is ``(i + 0.5, j + 0.5)``.
- PyBullet passes matrices as 16 floats in column-major order: ``matrix_to_gl`` and
  ``gl_to_matrix`` convert (thesis 3.1.1 on view and projection matrices).
- Depth maps are metric: metres along the optical axis (z in ``C``), not the [0, 1] buffer.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# OpenGL eye frame G (y up, looking down -z) -> OpenCV camera frame C (y down, looking down +z).
X_CG = np.diag([1.0, -1.0, -1.0, 1.0])


class CameraConfigError(ValueError):
    """A camera was asked for with an impossible size, field of view or clipping range."""


@dataclass(frozen=True)
class CameraModel:
    """A pinhole camera as PyBullet renders it.

    Parameters
    ----------
    width, height : int
        Image size in pixels.
    fov_deg : float
        Vertical field of view in degrees (PyBullet's ``computeProjectionMatrixFOV``).
    near, far : float
        Clipping planes in metres.

    Examples
    --------
    >>> cam = CameraModel(640, 480, fov_deg=60.0)
    >>> cam.K.round(2)
    array([[415.69,   0.  , 320.  ],
           [  0.  , 415.69, 240.  ],
           [  0.  ,   0.  ,   1.  ]])
    """

    width: int = 1024
    height: int = 1024
    fov_deg: float = 60.0
    near: float = 0.01
    far: float = 10.0

    def __post_init__(self):
        if int(self.width) != self.width or int(self.height) != self.height:
            raise CameraConfigError(f"camera size must be whole pixels, got {self.width}x{self.height}")
        if self.width <= 0 or self.height <= 0:
            raise CameraConfigError(
                f"camera size must be positive, got {self.width}x{self.height}; pass e.g. width=512, height=512")
        if not 0.0 < self.fov_deg < 180.0:
            raise CameraConfigError(f"fov_deg must lie in (0, 180) degrees, got {self.fov_deg}")
        if not 0.0 < self.near < self.far:
            raise CameraConfigError(f"need 0 < near < far, got near={self.near}, far={self.far}")

    @property
    def K(self) -> np.ndarray:
        """Intrinsic matrix, ndarray of shape (3, 3), in pixels."""
        return intrinsics(self.width, self.height, self.fov_deg)

    @property
    def projection(self) -> np.ndarray:
        """OpenGL projection matrix, ndarray of shape (4, 4), as PyBullet builds it."""
        return projection_matrix(self.width, self.height, self.fov_deg, self.near, self.far)


def intrinsics(width: int, height: int, fov_deg: float) -> np.ndarray:
    """Intrinsic matrix of a pinhole camera with square pixels.

    Parameters
    ----------
    width, height : int
        Image size in pixels.
    fov_deg : float
        Vertical field of view in degrees; the horizontal one follows from the aspect ratio.

    Returns
    -------
    K : ndarray of shape (3, 3)
        ``[[f, 0, W/2], [0, f, H/2], [0, 0, 1]]`` with ``f = (H/2) / tan(fov/2)`` pixels. The principal
        point sits at the image centre in the pixel-centres-at-+0.5 convention of this module.
    """
    if width <= 0 or height <= 0:
        raise CameraConfigError(f"camera size must be positive, got {width}x{height}")
    if not 0.0 < fov_deg < 180.0:
        raise CameraConfigError(f"fov_deg must lie in (0, 180) degrees, got {fov_deg}")
    f = 0.5 * height / np.tan(np.deg2rad(fov_deg) / 2.0)
    return np.array([[f, 0.0, width / 2.0], [0.0, f, height / 2.0], [0.0, 0.0, 1.0]])


def projection_matrix(width: int, height: int, fov_deg: float, near: float, far: float) -> np.ndarray:
    """The OpenGL projection matrix that ``pybullet.computeProjectionMatrixFOV`` returns.

    Returns
    -------
    P : ndarray of shape (4, 4)
        Maps OpenGL eye coordinates to clip coordinates; pass ``matrix_to_gl(P)`` to PyBullet.
    """
    if not 0.0 < near < far:
        raise CameraConfigError(f"need 0 < near < far, got near={near}, far={far}")
    f = 1.0 / np.tan(np.deg2rad(fov_deg) / 2.0)
    aspect = width / height
    return np.array([
        [f / aspect, 0.0, 0.0, 0.0],
        [0.0, f, 0.0, 0.0],
        [0.0, 0.0, (far + near) / (near - far), 2.0 * far * near / (near - far)],
        [0.0, 0.0, -1.0, 0.0],
    ])


def window_projection(P: np.ndarray, width: int, height: int, window) -> np.ndarray:
    """The projection matrix that renders only ``window`` of a ``width`` x ``height`` image of
    projection ``P``, at the same pixel size: an off-axis frustum whose image is the crop
    ``[row0:row1, col0:col1]`` of the full one (pixel rows counted from the top).

    Parameters
    ----------
    P : ndarray of shape (4, 4)
        The full image's OpenGL projection (:func:`projection_matrix`).
    width, height : int
        The full image's size, pixels.
    window : tuple of 4 int
        ``(row0, row1, col0, col1)``, half-open, within the image.

    Returns
    -------
    ndarray of shape (4, 4)
        Render it at ``(col1 - col0) x (row1 - row0)`` pixels.
    """
    r0, r1, c0, c1 = (int(v) for v in window)
    if not (0 <= r0 < r1 <= height and 0 <= c0 < c1 <= width):
        raise CameraConfigError(f"window {window} is not a rectangle of a {width}x{height} image; "
                                "give (row0, row1, col0, col1) with 0 <= row0 < row1 <= height")
    P = np.asarray(P, float)
    out = P.copy()
    # normalised x' = x W / w + (W - 2 c0) / w - 1 maps columns c0 and c1 to -1 and +1; rows run
    # down while y runs up, so y' = y H / h + 1 - (H - 2 r0) / h maps rows r0 and r1 to +1 and -1
    # (in clip coordinates the offsets multiply w, P's last row)
    out[0] = width / (c1 - c0) * P[0] + ((width - 2 * c0) / (c1 - c0) - 1.0) * P[3]
    out[1] = height / (r1 - r0) * P[1] + (1.0 - (height - 2 * r0) / (r1 - r0)) * P[3]
    return out


def points_window(uv: np.ndarray, shape, margin_px: int, max_share: float = 0.6):
    """The rectangle around image points ``uv`` grown by ``margin_px``, within an image of
    ``shape`` (H, W): ``(row0, row1, col0, col1)``, or None when no point falls in the image or
    the rectangle would cover more than ``max_share`` of it (the whole image then costs little
    more).

    Parameters
    ----------
    uv : ndarray of shape (N, 2)
        Pixel coordinates (u right, v down), continuous, centres at +0.5.
    """
    h, w = int(shape[0]), int(shape[1])
    uv = np.asarray(uv, float).reshape(-1, 2)
    inside = (uv[:, 0] >= 0) & (uv[:, 0] < w) & (uv[:, 1] >= 0) & (uv[:, 1] < h)
    if not inside.any():
        return None
    lo = np.floor(uv.min(axis=0)).astype(int) - margin_px
    hi = np.ceil(uv.max(axis=0)).astype(int) + margin_px
    c0, r0 = max(0, lo[0]), max(0, lo[1])
    c1, r1 = min(w, hi[0]), min(h, hi[1])
    if c1 <= c0 or r1 <= r0 or (r1 - r0) * (c1 - c0) > max_share * h * w:
        return None
    return (int(r0), int(r1), int(c0), int(c1))


def gl_to_matrix(values) -> np.ndarray:
    """PyBullet's 16 column-major floats to a (4, 4) matrix."""
    values = np.asarray(values, dtype=float)
    if values.size != 16:
        raise ValueError(f"a PyBullet matrix has 16 values, got {values.size}")
    return values.reshape(4, 4, order="F")


def matrix_to_gl(M: np.ndarray) -> list:
    """A (4, 4) matrix to the 16 column-major floats PyBullet takes."""
    return [float(x) for x in np.asarray(M, dtype=float).reshape(4, 4).flatten(order="F")]


def view_matrix_from_pose(X_WC: np.ndarray) -> np.ndarray:
    """The OpenGL view matrix of a camera at pose ``X_WC`` (OpenCV camera frame).

    Parameters
    ----------
    X_WC : ndarray of shape (4, 4)
        Pose of the camera frame C in the world W, metres.

    Returns
    -------
    V : ndarray of shape (4, 4)
        World to OpenGL eye coordinates, ``X_GW = X_CG^-1 X_CW``.
    """
    X_CW = np.linalg.inv(np.asarray(X_WC, dtype=float))
    return X_CG @ X_CW  # X_CG is its own inverse


def look_at(eye, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """Pose X_WC of a camera at ``eye`` looking at ``target``, ``up`` pointing up in the picture.

    Parameters
    ----------
    eye, target : array_like of shape (3,)
        Metres, world frame.
    up : array_like of shape (3,)
        A world direction not parallel to the line of sight.

    Returns
    -------
    X_WC : ndarray of shape (4, 4)
        OpenCV camera frame: z along the line of sight, y down the picture.
    """
    eye, target = np.asarray(eye, float), np.asarray(target, float)
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, float))
    norm = np.linalg.norm(x)
    if norm < 1e-9:
        raise ValueError("look_at: 'up' is parallel to the line of sight; pick another up vector")
    x /= norm
    X_WC = np.eye(4)
    X_WC[:3, :3] = np.stack([x, np.cross(z, x), z], axis=1)
    X_WC[:3, 3] = eye
    return X_WC


def look_down_pose(target_xy, height: float, yaw: float, X_EC: np.ndarray) -> np.ndarray:
    """End-effector pose ``X_WE`` pointing straight down (its z along world -z), ``height`` metres
    above the world's z = 0 plane, placed so that the optical axis of a camera mounted at
    ``X_EC`` passes through ``target_xy`` (where the camera looks along the hand's z, as a
    wrist camera pointing down does).

    Parameters
    ----------
    target_xy : (float, float)
        Point on the table to centre in the view, metres.
    height : float
        End-effector height in the world, metres.
    yaw : float
        Rotation of the hand about the vertical, radians (0: hand x along world x).
    X_EC : ndarray of shape (4, 4)
        The camera's pose in the end effector's frame (its mount), metres.

    Returns
    -------
    ndarray of shape (4, 4)

    Examples
    --------
    >>> X_EC = np.eye(4); X_EC[:3, 3] = [0.05, 0.0, 0.0]     # a camera 5 cm along the hand's x
    >>> X_WE = look_down_pose((0.5, 0.1), 0.6, 0.0, X_EC)
    >>> (X_WE @ X_EC)[:2, 3].round(6).tolist(), float(X_WE[2, 3]), X_WE[:3, 2].round(6).tolist()
    ([0.5, 0.1], 0.6, [0.0, 0.0, -1.0])
    """
    c, s = np.cos(yaw), np.sin(yaw)
    # a half turn about x (pointing down), then the yaw about the world's vertical
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ np.diag([1.0, -1.0, -1.0])
    offset = R @ np.asarray(X_EC, float)[:3, 3]
    X_WE = np.eye(4)
    X_WE[:3, :3] = R
    X_WE[:3, 3] = [target_xy[0] - offset[0], target_xy[1] - offset[1], height]
    return X_WE


def pose_from_view_matrix(V: np.ndarray) -> np.ndarray:
    """Inverse of :func:`view_matrix_from_pose`: the camera pose ``X_WC`` of a view matrix."""
    return np.linalg.inv(X_CG @ np.asarray(V, dtype=float))


def depth_buffer_to_metres(buffer: np.ndarray, near: float, far: float) -> np.ndarray:
    """Convert PyBullet's non-linear depth buffer to metric depth.

    Parameters
    ----------
    buffer : ndarray of shape (H, W)
        Depth buffer values in [0, 1] (0 on the near plane, 1 on the far plane; thesis 3.2.4).
    near, far : float
        Clipping planes in metres.

    Returns
    -------
    depth : ndarray of shape (H, W), float32
        Metres along the optical axis, ``z = f n / (f - (f - n) d)``. Background pixels come out
        at ``far``; :func:`valid_depth` tells them apart.

    Examples
    --------
    >>> depth_buffer_to_metres(np.array([0.0, 1.0]), near=0.01, far=10.0)
    array([ 0.01, 10.  ], dtype=float32)
    """
    # in place on one float64 copy: the same operations, so the same bits, as
    # far * near / (far - (far - near) * d), without three temporaries of a frame each
    d = np.array(buffer, dtype=np.float64)
    d *= -(far - near)
    d += far
    np.divide(far * near, d, out=d)
    return d.astype(np.float32)[()]  # [()]: a scalar stays a scalar, an array stays itself


def valid_depth(depth: np.ndarray, far: float, margin: float = 1e-3) -> np.ndarray:
    """Mask of depths that belong to a surface: finite, positive and short of the far plane.

    Parameters
    ----------
    depth : ndarray
        Metric depth, any shape.
    far : float
        Far clipping plane in metres; depths within ``margin * far`` of it are background.

    Returns
    -------
    mask : ndarray of bool, same shape as ``depth``
    """
    depth = np.asarray(depth)
    # NaN fails both comparisons and an infinity one of them, so they test finiteness too:
    # two full-size passes instead of five (a capture's depth is a megabyte at 512 px)
    with np.errstate(invalid="ignore"):
        valid = depth > 0
        valid &= depth < far * (1.0 - margin)
    return valid


def pixel_centres(height: int, width: int) -> np.ndarray:
    """The continuous coordinates of every pixel centre, ndarray of shape (H, W, 2) as (u, v)."""
    v, u = np.mgrid[0:height, 0:width].astype(float)
    return np.stack([u + 0.5, v + 0.5], axis=-1)


def lift_pixels(uv: np.ndarray, depth: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Back-project pixels with known depth into the camera frame.

    Parameters
    ----------
    uv : ndarray of shape (N, 2)
        Continuous pixel coordinates (u along columns, v along rows; centres at +0.5).
    depth : ndarray of shape (N,)
        Metric depth of each pixel, metres along the optical axis.
    K : ndarray of shape (3, 3)
        Intrinsics.

    Returns
    -------
    p_C : ndarray of shape (N, 3)
        Points in the OpenCV camera frame, metres.
    """
    uv = np.asarray(uv, dtype=float).reshape(-1, 2)
    z = np.asarray(depth, dtype=float).reshape(-1)
    if len(z) != len(uv):
        raise ValueError(f"uv has {len(uv)} pixels but depth has {len(z)} values")
    x = (uv[:, 0] - K[0, 2]) / K[0, 0] * z
    y = (uv[:, 1] - K[1, 2]) / K[1, 1] * z
    return np.stack([x, y, z], axis=1)


def transform_points(X_AB: np.ndarray, p_B: np.ndarray) -> np.ndarray:
    """Apply a pose to points: ``p_A = X_AB p_B``.

    Parameters
    ----------
    X_AB : ndarray of shape (4, 4)
    p_B : ndarray of shape (N, 3)

    Returns
    -------
    p_A : ndarray of shape (N, 3)
    """
    p_B = np.asarray(p_B, dtype=float).reshape(-1, 3)
    return p_B @ X_AB[:3, :3].T + X_AB[:3, 3]


def pixels_to_world(uv: np.ndarray, depth: np.ndarray, K: np.ndarray, X_WC: np.ndarray) -> np.ndarray:
    """Lift pixels with depth into the world frame: ``p_W = X_WC lift(uv, depth)``.

    Returns
    -------
    p_W : ndarray of shape (N, 3), metres
    """
    return transform_points(X_WC, lift_pixels(uv, depth, K))


def project_points(p_W: np.ndarray, K: np.ndarray, X_WC: np.ndarray):
    """Project world points into the image.

    Parameters
    ----------
    p_W : ndarray of shape (N, 3)
        Points in the world, metres.
    K : ndarray of shape (3, 3)
    X_WC : ndarray of shape (4, 4)
        Camera pose in the world.

    Returns
    -------
    uv : ndarray of shape (N, 2)
        Continuous pixel coordinates; meaningless where ``z <= 0``.
    z : ndarray of shape (N,)
        Depth of each point along the optical axis, metres (negative behind the camera).
    """
    p_C = transform_points(np.linalg.inv(X_WC), p_W)
    z = p_C[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = K[0, 0] * p_C[:, 0] / z + K[0, 2]
        v = K[1, 1] * p_C[:, 1] / z + K[1, 2]
    return np.stack([u, v], axis=1), z


def sample_depth(depth: np.ndarray, uv: np.ndarray, far: float):
    """Read the depth under continuous pixel coordinates.

    Parameters
    ----------
    depth : ndarray of shape (H, W)
        Metric depth map.
    uv : ndarray of shape (N, 2)
        Continuous pixel coordinates; each reads the pixel that contains it.
    far : float
        Far plane in metres, to flag background.

    Returns
    -------
    z : ndarray of shape (N,)
        Depth in metres (NaN where invalid).
    valid : ndarray of bool, shape (N,)
        False outside the image, on the background, or where depth is not finite.
    """
    uv = np.asarray(uv, dtype=float).reshape(-1, 2)
    h, w = depth.shape
    cols = np.floor(uv[:, 0]).astype(int)
    rows = np.floor(uv[:, 1]).astype(int)
    inside = (cols >= 0) & (cols < w) & (rows >= 0) & (rows < h)
    z = np.full(len(uv), np.nan)
    z[inside] = depth[rows[inside], cols[inside]]
    valid = inside & valid_depth(z, far)
    z[~valid] = np.nan
    return z, valid


def depth_to_points(depth: np.ndarray, K: np.ndarray, far: float, mask: np.ndarray | None = None):
    """Every valid pixel of a depth map as a camera-frame point.

    Parameters
    ----------
    depth : ndarray of shape (H, W)
        Metric depth.
    K : ndarray of shape (3, 3)
    far : float
        Far plane in metres; background pixels are left out.
    mask : ndarray of bool, shape (H, W), optional
        Only pixels where it is True are lifted.

    Returns
    -------
    p_C : ndarray of shape (N, 3)
        Points in the camera frame, metres.
    rows_cols : ndarray of shape (N, 2)
        The (row, column) of each point's pixel.
    """
    keep = valid_depth(depth, far)
    if mask is not None:
        if mask.shape != depth.shape:
            raise ValueError(f"mask shape {mask.shape} differs from depth shape {depth.shape}")
        keep &= mask
    rows, cols = np.nonzero(keep)
    uv = np.stack([cols + 0.5, rows + 0.5], axis=1)
    return lift_pixels(uv, depth[rows, cols], K), np.stack([rows, cols], axis=1)
