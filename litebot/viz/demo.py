"""Pictures of demonstrations: the context Sigma (RGB and metric depth) and the keyframes of tau
drawn into a view of the scene (thesis 3.2).

Figures are bare ``matplotlib.figure.Figure`` objects (no pyplot state); a notebook shows one as
a cell's last expression.
"""

from __future__ import annotations

import numpy as np

from ..camera import project_points

OPEN_COLOUR = "tab:green"
CLOSED_COLOUR = "tab:red"


def shoulder_picture(world, size=(480, 360)):
    """Render the scene from over the shoulder, and the camera that took it.

    Parameters
    ----------
    world : litebot.sim.World
        Anything with ``shoulder_camera(size)`` and ``render(X_WC, camera)``.
    size : (int, int)
        Width and height in pixels.

    Returns
    -------
    rgb : ndarray of shape (H, W, 3), uint8
    K : ndarray of shape (3, 3)
    X_WV : ndarray of shape (4, 4)
        Pose of the picture's camera, for :func:`draw_keyframes`.
    """
    X_WV, camera = world.shoulder_camera(size)
    return world.render(X_WV, camera).rgb, camera.K, X_WV


def draw_keyframes(ax, keyframes, K, X_WV, axis_m: float = 0.04, label: bool = True):
    """Draw keyframe positions, the path between them, and each gripper's pointing axis into an
    image axes showing a picture taken by camera (K, X_WV).

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        Already showing the picture (``ax.imshow``).
    keyframes : ndarray of shape (K, 8)
        ``[x, y, z, qx, qy, qz, qw, g]``. Convention: quaternions are [x, y, z, w].
    K : ndarray of shape (3, 3)
    X_WV : ndarray of shape (4, 4)
    axis_m : float
        Length of the drawn approach axis (the end effector's +z), metres.
    """
    from ..demo import keyframes_to_poses

    poses, gripper = keyframes_to_poses(keyframes)
    p_W = poses[:, :3, 3]
    uv, _ = project_points(p_W, K, X_WV)
    ax.plot(uv[:, 0], uv[:, 1], "-", color="white", lw=1.5, alpha=0.9)
    tips, _ = project_points(p_W - axis_m * poses[:, :3, 2], K, X_WV)  # back along the approach
    for k, (pt, tip, g) in enumerate(zip(uv, tips, gripper)):
        colour = CLOSED_COLOUR if g else OPEN_COLOUR
        ax.plot([pt[0], tip[0]], [pt[1], tip[1]], "-", color=colour, lw=2)
        ax.plot(pt[0], pt[1], "o", color=colour, ms=6, mec="black", mew=0.8)
        if label:
            ax.annotate(str(k), pt, xytext=(6, -6), textcoords="offset points", color="white",
                        fontsize=9, weight="bold")
    return ax


def keyframes_figure(demo, world, size=(480, 360)):
    """The demonstration's keyframes drawn into an over-the-shoulder picture of ``world``.

    Numbered dots are keyframe positions (green: gripper open, red: closed), each with a stroke
    back along its approach axis; the white line is the order they are visited in.

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    rgb, K, X_WV = shoulder_picture(world, size)
    figure = Figure(figsize=(size[0] / 80, size[1] / 80))
    FigureCanvasAgg(figure)
    ax = figure.add_axes([0, 0, 1, 1])
    ax.imshow(rgb)
    draw_keyframes(ax, demo.keyframes, K, X_WV)
    ax.set_axis_off()
    ax.set_title(f"{demo.name}: {len(demo)} keyframes (green open, red closed)", fontsize=9, y=0.93,
                 color="black")
    return figure


def context_figure(demo):
    """The context Sigma: the RGB image and the metric depth map with a colour bar in metres.

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    c = demo.context
    figure = Figure(figsize=(9, 4))
    FigureCanvasAgg(figure)
    ax_rgb, ax_depth = figure.subplots(1, 2)
    ax_rgb.imshow(c.rgb)
    ax_rgb.set_title(f"context RGB ({c.size[0]}x{c.size[1]}, {c.renderer})", fontsize=9)
    image = ax_depth.imshow(c.depth, cmap="viridis")
    ax_depth.set_title("context depth", fontsize=9)
    figure.colorbar(image, ax=ax_depth, label="depth along the optical axis (m)")
    for ax in (ax_rgb, ax_depth):
        ax.set_axis_off()
    return figure


def keyframes_3d_figure(demo):
    """A 3-D plot of the keyframe positions, with each end effector's axes and the camera pose of
    the context.

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=(5, 5))
    FigureCanvasAgg(figure)
    ax = figure.add_subplot(projection="3d")
    poses, gripper = demo.poses, demo.gripper
    p = poses[:, :3, 3]
    ax.plot(*p.T, "-", color="grey")
    for X, g in zip(poses, gripper):
        for j, colour in enumerate(("r", "g", "b")):
            tip = X[:3, 3] + 0.03 * X[:3, j]
            ax.plot(*np.stack([X[:3, 3], tip]).T, color=colour, lw=1.5)
        ax.scatter(*X[:3, 3], color=CLOSED_COLOUR if g else OPEN_COLOUR, s=30)
    cam = demo.context.X_WC[:3, 3]
    ax.scatter(*cam, marker="^", color="black", s=40, label="context camera")
    ax.plot(*np.stack([cam, cam + 0.08 * demo.context.X_WC[:3, 2]]).T, "k--", lw=1)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.legend(loc="upper left", fontsize=8)
    return figure
