"""Drawings of coordinate frames and of points on the unit sphere (thesis 2.4, 4.1.1).

Functions draw onto a matplotlib 3-D axes passed in (``fig.add_subplot(projection="3d")``), so
they work alike in a notebook, in a widget that renders to PNG, and in a headless test.
"""

import numpy as np

# x, y, z in the usual red, green, blue.
AXIS_COLOURS = ("tab:red", "tab:green", "tab:blue")


def draw_frames(ax, R_WB, axis=None, length=1.0, labels=("W", "B"), title=None):
    """Draw the world frame W (dotted) and the rotated frame B (solid), as in thesis figure 2.1.

    Parameters
    ----------
    ax : mpl_toolkits.mplot3d.axes3d.Axes3D
        A 3-D axes; it is not cleared first.
    R_WB : array_like of shape (3, 3)
        Orientation of B in W: its columns are B's x, y, z axes in world coordinates.
    axis : array_like of shape (3,), optional
        A rotation axis to draw as a dashed black line through the origin.
    length : float, optional
        Length of the drawn axes.
    labels : tuple of str, optional
        Names of the two frames, written at the axis tips (``xW``, ``xB``, ...).
    title : str, optional

    Returns
    -------
    ax : the same axes
    """
    R_WB = np.asarray(R_WB, dtype=float)
    for i, colour in enumerate(AXIS_COLOURS):
        world_tip = length * np.eye(3)[i]
        body_tip = length * R_WB[:, i]
        ax.plot(*np.stack([np.zeros(3), world_tip], axis=1), linestyle=":", color=colour,
                linewidth=1.5)
        ax.plot(*np.stack([np.zeros(3), body_tip], axis=1), linestyle="-", color=colour,
                linewidth=3)
        ax.text(*(1.08 * world_tip), f"{'xyz'[i]}{labels[0]}", color=colour, alpha=0.6)
        ax.text(*(1.08 * body_tip), f"{'xyz'[i]}{labels[1]}", color=colour)
    if axis is not None:
        axis = np.asarray(axis, dtype=float)
        axis = 1.2 * length * axis / np.linalg.norm(axis)
        ax.plot(*np.stack([-axis, axis], axis=1), linestyle="--", color="black", linewidth=1)
    _square_axes(ax, 1.2 * length)
    if title:
        ax.set_title(title)
    return ax


def draw_sphere_points(ax, points, title=None, size=1.0, colour="tab:blue", view_elevation=30.0):
    """Scatter unit vectors on a 3-D axes, over a faint wireframe of the unit sphere.

    Parameters
    ----------
    ax : mpl_toolkits.mplot3d.axes3d.Axes3D
    points : array_like of shape (N, 3)
        Unit vectors.
    title : str, optional
    size : float, optional
        Marker size in points^2.
    colour : str, optional
    view_elevation : float, optional
        Camera elevation in degrees; looking down near a pole (e.g. 75) shows bunching there.

    Returns
    -------
    ax : the same axes
    """
    points = np.asarray(points, dtype=float)
    azimuth, elevation = np.meshgrid(np.linspace(0, 2 * np.pi, 25), np.linspace(-np.pi / 2,
                                                                              np.pi / 2, 13))
    ax.plot_wireframe(np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth),
                      np.sin(elevation), color="grey", linewidth=0.3, alpha=0.5)
    ax.scatter(points[:, 0], points[:, 1], points[:, 2], s=size, color=colour, depthshade=False)
    _square_axes(ax, 1.0)
    ax.view_init(elev=view_elevation)
    if title:
        ax.set_title(title)
    return ax


def _square_axes(ax, half_width):
    # Equal limits and box aspect so a rotation looks rigid rather than sheared.
    for set_lim in (ax.set_xlim, ax.set_ylim, ax.set_zlim):
        set_lim(-half_width, half_width)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.set_zlabel("z")
