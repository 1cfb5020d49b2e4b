"""The rotation panel: choose an axis and an angle, see the quaternion and the rotated frame.

:func:`rotation_from_sliders` is the plain callback (no ipywidgets), so the same numbers can be
computed and tested without a browser; :func:`rotation_panel` wires it to sliders.
"""

from dataclasses import dataclass

import numpy as np

from litebot import rotations
from ..viz import figure_png as _render
from ._panel import wire


@dataclass
class SliderRotation:
    """The rotation chosen on the panel's sliders.

    Attributes
    ----------
    axis : ndarray of shape (3,)
        Unit rotation axis.
    angle : float
        Radians.
    quat : ndarray of shape (4,)
        Convention: quaternions are [x, y, z, w].
    matrix : ndarray of shape (3, 3)
        ``R_WB``; its columns are the rotated frame's axes in world coordinates.
    """

    axis: np.ndarray
    angle: float
    quat: np.ndarray
    matrix: np.ndarray


def rotation_from_sliders(azimuth_deg, elevation_deg, angle_deg):
    """The rotation by ``angle_deg`` about the axis at (``azimuth_deg``, ``elevation_deg``).

    Parameters
    ----------
    azimuth_deg : float
        Axis direction round from x towards y, in degrees.
    elevation_deg : float
        Axis direction up from the xy plane, in degrees (90 is the z axis).
    angle_deg : float
        Rotation angle in degrees, positive by the right hand rule (thesis 2.4.2).

    Returns
    -------
    SliderRotation
    """
    axis = rotations.spherical_to_unit_vector(np.radians(azimuth_deg), np.radians(elevation_deg))
    angle = float(np.radians(angle_deg))
    quat = rotations.axis_angle_to_quat(axis, angle)
    return SliderRotation(axis=axis, angle=angle, quat=quat,
                          matrix=rotations.quat_to_matrix(quat))


@dataclass
class RotationPanelState:
    """What the panel shows now; updated in place whenever a slider moves.

    Attributes
    ----------
    rotation : SliderRotation
        The current rotation (``rotation.quat`` is the quaternion shown).
    figure : matplotlib.figure.Figure
        The drawing of the world and rotated frames.
    png : bytes
        The figure as rendered into the panel's image.
    """

    rotation: SliderRotation
    figure: object
    png: bytes


def _describe(rotation):
    x, y, z, w = rotation.quat
    ax, ay, az = rotation.axis
    return (
        f"<p>axis = [{ax:.3f}, {ay:.3f}, {az:.3f}], angle = {np.degrees(rotation.angle):.1f} deg"
        f"</p><p>q = [x, y, z, w] = [{x:.3f}, {y:.3f}, {z:.3f}, {w:.3f}]</p>"
    )


def rotation_panel(azimuth_deg=0.0, elevation_deg=90.0, angle_deg=45.0):
    """Sliders for an axis and an angle, the quaternion they give, and a 3-D drawing of the frames.

    The default is thesis figure 2.1: a rotation of pi/4 about z. The world frame is dotted, the
    rotated frame solid, the axis dashed.

    Parameters
    ----------
    azimuth_deg, elevation_deg : float, optional
        Initial axis direction, degrees.
    angle_deg : float, optional
        Initial rotation angle, degrees.

    Returns
    -------
    ipywidgets.VBox
        The panel, not displayed. ``panel.sliders`` maps ``"azimuth"``, ``"elevation"`` and
        ``"angle"`` to their sliders; ``panel.state`` is a :class:`RotationPanelState` kept
        up to date as sliders move. The azimuth is disabled while the axis points straight up
        or down (elevation +-90 degrees), and both axis sliders while the angle is a whole
        number of turns: there they change nothing.
    """
    import ipywidgets as widgets
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from litebot.viz.rotations import draw_frames

    sliders = {
        "azimuth": widgets.FloatSlider(value=azimuth_deg, min=-180, max=180, step=1,
                                       description="azimuth (deg)"),
        "elevation": widgets.FloatSlider(value=elevation_deg, min=-90, max=90, step=1,
                                         description="elevation (deg)"),
        "angle": widgets.FloatSlider(value=angle_deg, min=-360, max=360, step=1,
                                     description="angle (deg)"),
    }
    for slider in sliders.values():
        slider.style.description_width = "initial"
    # A bare Figure, not pyplot: it never shows itself in the notebook and leaves no global state.
    figure = Figure(figsize=(4.5, 4.5))
    FigureCanvasAgg(figure)
    ax = figure.add_subplot(projection="3d")
    image = widgets.Image(format="png")
    readout = widgets.HTML()

    def update(_change=None):
        rotation = rotation_from_sliders(sliders["azimuth"].value, sliders["elevation"].value,
                                         sliders["angle"].value)
        # a slider with no effect in this state is disabled: the azimuth at a pole (the axis is
        # straight up or down whatever it says), both axis sliders at a whole number of turns
        turn = float(np.remainder(sliders["angle"].value, 360.0))
        whole_turn = bool(np.isclose(turn, 0.0) or np.isclose(turn, 360.0))
        sliders["azimuth"].disabled = whole_turn or abs(sliders["elevation"].value) >= 90.0
        sliders["elevation"].disabled = whole_turn
        ax.clear()
        draw_frames(ax, rotation.matrix, axis=rotation.axis)
        png = _render(figure)
        image.value = png
        readout.value = _describe(rotation)
        state.rotation, state.png = rotation, png

    state = RotationPanelState(rotation=None, figure=figure, png=b"")
    box = widgets.VBox([widgets.HBox([widgets.VBox([*sliders.values(), readout]), image])])
    return wire(sliders, update, box, sliders=sliders, state=state)
