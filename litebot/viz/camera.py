"""The wrist camera in pictures: one pixel lifted to the world and projected back, depth maps, and
how far two renderers agree (thesis 3.1.1 on PyBullet's cameras, 3.2.4 on the RGB-D context).

:func:`lift_pixel` is the plain callback behind ``litebot.widgets.pixel_lift_panel``; the drawing
functions take a matplotlib axes, so they work alike in a notebook, a widget and a headless test.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from litebot.camera import pixels_to_world, project_points, sample_depth, transform_points

BACKGROUND = "background (far plane): no point"


@dataclass
class PixelLift:
    """One pixel taken to the world with its depth, and back into the image.

    Falsy when the pixel shows no surface (background at the far plane, or outside the image);
    then the point fields are None and :attr:`message` says why.

    Attributes
    ----------
    pixel : (int, int)
        The pixel's (column, row).
    uv : ndarray of shape (2,)
        Its centre in continuous coordinates, ``(column + 0.5, row + 0.5)``.
    depth : float
        Metres along the optical axis; NaN when there is no surface.
    p_C, p_W : ndarray of shape (3,) or None
        The lifted point in the camera frame and in the world, metres.
    uv_back : ndarray of shape (2,) or None
        Where ``p_W`` projects back to through K and X_WC.
    error_px : float
        ``|uv_back - uv|`` in pixels; NaN when there is no point.
    message : str
        What the panel writes when there is no point, else "".
    """

    pixel: tuple
    uv: np.ndarray
    depth: float
    p_C: Optional[np.ndarray] = None
    p_W: Optional[np.ndarray] = None
    uv_back: Optional[np.ndarray] = None
    error_px: float = float("nan")
    message: str = ""

    def __bool__(self) -> bool:
        return self.p_W is not None


def lift_pixel(observation, column: int, row: int) -> PixelLift:
    """Lift the centre of one pixel with its depth to the camera and world frames, then project it.

    The forward way is what LiteBot does to every matched keypoint (thesis 3.2.4: with the view
    matrix V stored, pixel coordinates give world coordinates); the way back checks it.

    Parameters
    ----------
    observation : litebot.robot.Observation
        Needs ``depth`` (H, W) in metres, ``K``, ``X_WC`` and ``far``.
    column, row : int
        The pixel, column along u and row along v.

    Returns
    -------
    PixelLift
        Falsy on the background (depth at the far plane) or outside the image.

    Examples
    --------
    >>> from litebot.camera import CameraModel
    >>> from litebot.robot import Observation
    >>> cam = CameraModel(4, 4, fov_deg=90.0)
    >>> obs = Observation(rgb=np.zeros((4, 4, 3), np.uint8), depth=np.full((4, 4), 2.0, np.float32),
    ...                   segmentation=None, view=np.eye(4), projection=cam.projection, K=cam.K,
    ...                   X_WC=np.eye(4), X_WE=np.eye(4), renderer="none")
    >>> lift = lift_pixel(obs, 3, 2)
    >>> lift.p_C, lift.error_px
    (array([1.5, 0.5, 2. ]), 0.0)
    """
    uv = np.array([column + 0.5, row + 0.5])
    z, valid = sample_depth(observation.depth, uv[None], observation.far)
    if not valid[0]:
        h, w = observation.depth.shape
        inside = 0 <= column < w and 0 <= row < h
        return PixelLift(pixel=(int(column), int(row)), uv=uv, depth=float("nan"),
                         message=BACKGROUND if inside else f"pixel outside the {w}x{h} image")
    p_W = pixels_to_world(uv[None], z, observation.K, observation.X_WC)
    p_C = transform_points(np.linalg.inv(observation.X_WC), p_W)
    uv_back, _ = project_points(p_W, observation.K, observation.X_WC)
    return PixelLift(pixel=(int(column), int(row)), uv=uv, depth=float(z[0]), p_C=p_C[0],
                     p_W=p_W[0], uv_back=uv_back[0],
                     error_px=float(np.linalg.norm(uv_back[0] - uv)))


def describe_lift(lift: PixelLift) -> str:
    """The panel's readout of a :class:`PixelLift`, as HTML."""
    head = (f"<p>pixel (column, row) = ({lift.pixel[0]}, {lift.pixel[1]}), "
            f"centre uv = ({lift.uv[0]:.1f}, {lift.uv[1]:.1f})</p>")
    if not lift:
        return head + f"<p><b>{lift.message}</b></p>"

    def vec(p):
        return "[" + ", ".join(f"{x:+.4f}" for x in p) + "]"

    return head + (
        f"<p>depth z = {lift.depth:.4f} m</p>"
        f"<p>p_C = {vec(lift.p_C)} m</p>"
        f"<p>p_W = {vec(lift.p_W)} m</p>"
        f"<p>back to uv = ({lift.uv_back[0]:.4f}, {lift.uv_back[1]:.4f}), "
        f"round-trip error = {lift.error_px:.1e} px</p>")


def draw_pixel_lift(axes, observation, lift: PixelLift, zoom: int = 12):
    """Draw the wrist image with the chosen pixel (+) and its re-projection (o).

    Parameters
    ----------
    axes : (matplotlib.axes.Axes, matplotlib.axes.Axes)
        The whole image goes on the first, a close-up of ``2 * zoom`` pixels on the second.
    observation : litebot.robot.Observation
    lift : PixelLift
    zoom : int
        Half-width of the close-up in pixels.
    """
    h, w = observation.depth.shape
    for ax in axes:
        ax.clear()
        # extent puts pixel (i, j) on [i, i + 1) x [j, j + 1), the convention of litebot.camera
        ax.imshow(observation.rgb, extent=(0, w, h, 0), interpolation="nearest")
        ax.plot(*lift.uv, marker="+", color="cyan", markersize=14, mew=2, linestyle="none",
                label="chosen pixel")
        if lift:
            ax.plot(*lift.uv_back, marker="o", markerfacecolor="none", color="magenta",
                    markersize=10, mew=1.5, linestyle="none", label="p_W projected back")
        ax.set_xticks([])
        ax.set_yticks([])
    axes[0].set_title(f"wrist view ({observation.renderer}, {w}x{h})")
    u, v = lift.uv
    axes[1].set_xlim(u - zoom, u + zoom)
    axes[1].set_ylim(v + zoom, v - zoom)
    axes[1].set_title("close-up" if lift else "close-up: " + lift.message)
    axes[1].legend(loc="lower right", fontsize="small")
    return axes


def draw_depth(ax, observation, title="metric depth", cmap="viridis"):
    """Show a depth map in metres with a colour bar; background pixels are left blank.

    Returns the image artist (for ``figure.colorbar``).
    """
    from litebot.camera import valid_depth

    depth = np.ma.masked_where(~valid_depth(observation.depth, observation.far), observation.depth)
    image = ax.imshow(depth, cmap=cmap)
    ax.figure.colorbar(image, ax=ax, label="depth z (m)", fraction=0.046, pad=0.04)
    ax.set_title(title)
    ax.set_xticks([])
    ax.set_yticks([])
    return image


@dataclass
class RendererAgreement:
    """How far two captures of the same scene from the same pose agree.

    Attributes
    ----------
    depth_max_mm, depth_median_mm : float
        Max and median of ``|z_a - z_b|`` over pixels valid in both, millimetres.
    object_median_mm, object_p95_mm : float
        Median and 95th percentile of the same over object pixels (segmentation id not the plane,
        table or robot, and equal in both).
    flat_max_mm : float
        Max over table pixels at least two pixels from any other body: a surface facing the
        camera, where a sub-pixel shift between renderers changes nothing.
    segmentation_equal : float
        Fraction of pixels with the same body id.
    rgb_mean_abs : float
        Mean absolute colour difference, 0-255 scale.
    depth_diff_m : ndarray of shape (H, W)
        ``z_a - z_b`` in metres (NaN where either is background).
    """

    depth_max_mm: float
    depth_median_mm: float
    object_median_mm: float
    object_p95_mm: float
    flat_max_mm: float
    segmentation_equal: float
    rgb_mean_abs: float
    depth_diff_m: np.ndarray


def compare_renderers(a, b, scenery_ids=(0, 1, 2)) -> RendererAgreement:
    """Compare two observations of one scene from one camera pose (e.g. EGL against TinyRenderer).

    Parameters
    ----------
    a, b : litebot.robot.Observation
        Same size, same K and X_WC; both with a segmentation.
    scenery_ids : tuple of int
        Body ids that are not objects: in ``World`` the plane, the table and the Panda are 0, 1, 2.
        The table is taken to be ``scenery_ids[1]``.
    """
    from litebot.camera import valid_depth

    if a.depth.shape != b.depth.shape:
        raise ValueError(f"images differ in size: {a.depth.shape} and {b.depth.shape}")
    both = valid_depth(a.depth, a.far) & valid_depth(b.depth, b.far)
    diff = np.where(both, a.depth.astype(float) - b.depth.astype(float), np.nan)
    absmm = np.abs(diff) * 1e3
    same = a.segmentation == b.segmentation
    objects = both & same & ~np.isin(a.segmentation, scenery_ids)
    flat = both & _away_from_edges(a.segmentation == scenery_ids[1], 2) & same

    def stat(fn, mask):
        return float(fn(absmm[mask])) if mask.any() else float("nan")

    return RendererAgreement(
        depth_max_mm=stat(np.max, both), depth_median_mm=stat(np.median, both),
        object_median_mm=stat(np.median, objects),
        object_p95_mm=stat(lambda x: np.percentile(x, 95), objects),
        flat_max_mm=stat(np.max, flat), segmentation_equal=float(same.mean()),
        rgb_mean_abs=float(np.abs(a.rgb.astype(int) - b.rgb.astype(int)).mean()),
        depth_diff_m=diff)


def _away_from_edges(mask, margin):
    """``mask`` shrunk by ``margin`` pixels (a square erosion, numpy only)."""
    keep = mask.copy()
    h, w = mask.shape
    padded = np.pad(mask, margin, constant_values=False)
    for dr in range(-margin, margin + 1):
        for dc in range(-margin, margin + 1):
            keep &= padded[margin + dr:margin + dr + h, margin + dc:margin + dc + w]
    return keep
