"""The pixel-lift panel: pick a pixel of the wrist view, see its 3-D point and its way back.

The callback is :func:`litebot.viz.camera.lift_pixel` (no ipywidgets), so the numbers the panel
shows can be computed and tested without a browser; :func:`pixel_lift_panel` wires it to sliders.
"""

from dataclasses import dataclass

from ..viz import figure_png as _render
from ._panel import wire


@dataclass
class PixelLiftPanelState:
    """What the panel shows now; updated in place whenever a slider moves.

    Attributes
    ----------
    observation : litebot.robot.Observation
        The wrist capture the panel works on (taken once when the panel is built).
    lift : litebot.viz.camera.PixelLift
        The current pixel, its depth, ``p_C``, ``p_W`` and round-trip error; falsy on background.
    figure : matplotlib.figure.Figure
        The wrist image with the chosen pixel and its re-projection marked.
    png : bytes
        The figure as rendered into the panel's image.
    """

    observation: object
    lift: object
    figure: object
    png: bytes


def _observation_of(world_or_observation):
    if hasattr(world_or_observation, "capture"):
        return world_or_observation.capture()
    if hasattr(world_or_observation, "depth") and hasattr(world_or_observation, "X_WC"):
        return world_or_observation
    raise TypeError("pixel_lift_panel needs a World (or any robot with capture()) or an "
                    f"Observation, got {type(world_or_observation).__name__}")


def pixel_lift_panel(world_or_observation, column=None, row=None):
    """Sliders for a pixel's column and row over the wrist view, and the point it lifts to.

    The chosen pixel's centre is lifted with its depth into the camera frame and the world
    (``litebot.camera.pixels_to_world``) and projected back (``project_points``); the readout
    gives p_C, p_W, the depth and the round-trip error. A background pixel has no point.

    Parameters
    ----------
    world_or_observation : litebot.sim.World or litebot.robot.Observation
        A world is captured once, at its current pose.
    column, row : int, optional
        The initial pixel; the image centre by default.

    Returns
    -------
    ipywidgets.VBox
        The panel, not displayed. ``panel.sliders`` maps ``"u"`` (column) and ``"v"`` (row) to
        their sliders; ``panel.state`` is a :class:`PixelLiftPanelState` kept up to date.
    """
    import ipywidgets as widgets
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from litebot.viz.camera import describe_lift, draw_pixel_lift, lift_pixel

    observation = _observation_of(world_or_observation)
    height, width = observation.depth.shape
    sliders = {
        "u": widgets.IntSlider(value=width // 2 if column is None else column, min=0,
                               max=width - 1, description="u (column)"),
        "v": widgets.IntSlider(value=height // 2 if row is None else row, min=0,
                               max=height - 1, description="v (row)"),
    }
    for slider in sliders.values():
        slider.style.description_width = "initial"
        slider.continuous_update = False  # one lift per release, not per pixel dragged over
    # A bare Figure, not pyplot: it never shows itself in the notebook and leaves no global state.
    figure = Figure(figsize=(6, 3))  # sized to the panel
    FigureCanvasAgg(figure)
    axes = figure.subplots(1, 2)
    image = widgets.Image(format="png")
    readout = widgets.HTML()

    def update(_change=None):
        lift = lift_pixel(observation, sliders["u"].value, sliders["v"].value)
        draw_pixel_lift(axes, observation, lift)
        figure.tight_layout()
        png = _render(figure)
        image.value = png
        readout.value = describe_lift(lift)
        state.lift, state.png = lift, png

    state = PixelLiftPanelState(observation=observation, lift=None, figure=figure, png=b"")
    box = widgets.VBox([widgets.HBox([*sliders.values()]), image, readout])
    return wire(sliders, update, box, sliders=sliders, state=state)
