"""The recorder panel: jog the arm with buttons, save keyframes, cut stages, save the demonstration
(thesis 3.1.2, 5.1).

Every button calls one :meth:`litebot.record.Recorder.press`, the plain callback, so what the
panel does can be done, and tested, without a browser; the panel only adds the pictures.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from litebot.record import Recorder

WRIST_PX = 256  # live wrist view size: small enough to refresh at every press
SHOULDER_SIZE = (360, 270)


def _png(rgb: np.ndarray) -> bytes:
    from PIL import Image

    buffer = io.BytesIO()
    Image.fromarray(np.asarray(rgb, dtype=np.uint8)).save(buffer, format="PNG")
    return buffer.getvalue()


def wrist_preview(world, size: int = WRIST_PX) -> np.ndarray:
    """The wrist camera's view at ``size`` pixels, rgb (size, size, 3) uint8.

    Rendered at the small size when the world can (``litebot.sim.World.render``), otherwise a
    full capture downsampled.
    """
    from litebot.camera import CameraModel

    if hasattr(world, "render") and hasattr(world, "camera_pose"):
        cam = world.camera
        small = CameraModel(size, size, fov_deg=cam.fov_deg, near=cam.near, far=cam.far)
        return world.render(world.camera_pose(), small).rgb
    rgb = world.capture().rgb
    step = max(1, rgb.shape[0] // size)
    return rgb[::step, ::step]


def shoulder_preview(world, keyframes=(), size=SHOULDER_SIZE) -> np.ndarray:
    """An over-the-shoulder picture with the keyframes saved so far drawn in as dots
    (green: gripper open, red: closed), rgb (H, W, 3) uint8."""
    from PIL import Image, ImageDraw

    from litebot.camera import project_points
    from litebot.viz.demo import shoulder_picture

    rgb, K, X_WV = shoulder_picture(world, size)
    if not len(keyframes):
        return rgb
    image = Image.fromarray(rgb)
    draw = ImageDraw.Draw(image)
    points = np.array([X[:3, 3] for X, _ in keyframes])
    uv, _ = project_points(points, K, X_WV)
    if len(uv) > 1:
        draw.line([tuple(p) for p in uv], fill=(255, 255, 255), width=2)
    for (u, v), (_, g) in zip(uv, keyframes):
        colour = (220, 40, 40) if g else (40, 180, 60)
        draw.ellipse([u - 4, v - 4, u + 4, v + 4], fill=colour, outline=(0, 0, 0))
    return np.asarray(image)


def recorder_panel(world, task: str | None = None, out_dir=".", translate_step: float = 0.02,
                   rotate_step_deg: float = 15.0, auto_stage: bool = False):
    """Buttons to jog the arm and record a demonstration, with live wrist and shoulder views.

    Press "context" first (the wrist image Sigma, thesis 3.2.4), then jog (+/- x, y, z in world
    coordinates, +/- yaw about the vertical), toggle the gripper and press "keyframe" at each
    pose of the task; "undo" takes the arm back to the last keyframe, "drop" forgets it. "save
    as" writes the demonstration to ``out_dir / <name>``.

    For a multi-stage task (thesis 5.1), "cut stage here" captures the next stage's context at
    the current pose (the next keyframe starts that stage), and the "auto stage at gripper
    change" box, off by default (see :class:`~litebot.record.Recorder`'s ``auto_stage``), does
    so whenever a saved keyframe changes the gripper.

    Parameters
    ----------
    world : litebot.sim.World
    task : str, optional
        The task the demonstration is for; the world's trial's task by default.
    out_dir : str or Path
        Where "save as" writes.
    translate_step : float
        Initial translation step, metres (the slider is in centimetres).
    rotate_step_deg : float
        Initial yaw step, degrees.
    auto_stage : bool
        Initial state of the "auto stage at gripper change" box.

    Returns
    -------
    ipywidgets.VBox
        Not displayed. ``panel.recorder`` is the :class:`~litebot.record.Recorder`;
        ``panel.buttons`` maps each name of ``Recorder.BUTTONS`` and ``"save"`` to its Button;
        ``panel.sliders`` holds ``"step_cm"`` and ``"turn_deg"``; ``panel.auto_stage`` is the
        Checkbox that sets ``recorder.auto_stage``; ``panel.name`` is the text box;
        ``panel.status`` the message line; ``panel.images`` the ``"wrist"`` and ``"shoulder"``
        Image widgets; ``panel.saved`` the path of the last save (or None).
    """
    import ipywidgets as widgets

    if task is None:
        trial = getattr(world, "trial", None)
        task = trial.task if trial is not None else "demo"
    recorder = Recorder(world, translate_step=translate_step, rotate_step=np.radians(rotate_step_deg),
                        auto_stage=auto_stage)
    buttons = _recorder_buttons(widgets)
    sliders = _recorder_sliders(widgets, translate_step, rotate_step_deg)
    auto_stage = widgets.Checkbox(value=recorder.auto_stage, description="auto stage at gripper change",
                                  indent=False)
    name = widgets.Text(value=f"my-{task}", description="name", layout=widgets.Layout(width="220px"))
    status = widgets.HTML()
    images = {"wrist": widgets.Image(format="png", width=WRIST_PX, height=WRIST_PX),
              "shoulder": widgets.Image(format="png", width=SHOULDER_SIZE[0], height=SHOULDER_SIZE[1])}
    panel = None

    def refresh():
        images["wrist"].value = _png(wrist_preview(world))
        images["shoulder"].value = _png(shoulder_preview(world, recorder.keyframes))
        status.value = (f"<b>{len(recorder.keyframes)} keyframe(s)</b>, gripper "
                        f"{'closed' if recorder.gripper else 'open'}, context "
                        f"{'captured' if recorder.context is not None else '<i>not captured</i>'}, "
                        f"{len(recorder.stages)} stage(s)"
                        f"{' (auto at gripper change)' if recorder.auto_stage else ''}"
                        f"<br>{recorder.message}")

    def on_press(button_name):
        def handler(_button):
            recorder.translate_step = sliders["step_cm"].value / 100.0
            recorder.rotate_step = float(np.radians(sliders["turn_deg"].value))
            try:
                recorder.press(button_name)
            except Exception as e:  # the panel reports, the user decides
                recorder.message = f"{button_name}: {e}"
            refresh()
        return handler

    def on_save(_button):
        from litebot.demo import save

        try:
            demo = recorder.finish(name.value.strip(), task)
            panel.saved = save(demo, Path(out_dir) / demo.name)
            recorder.message = f"saved {len(demo)} keyframes in {len(demo.stages)} stage(s) to {panel.saved}"
        except Exception as e:
            recorder.message = f"not saved: {e}"
        refresh()

    def on_auto_stage(change):
        recorder.auto_stage = bool(change["new"])
        recorder.message = ("a new stage will start at each gripper change" if recorder.auto_stage
                            else "stages start only where you cut them")
        refresh()

    for button_name in Recorder.BUTTONS:
        buttons[button_name].on_click(on_press(button_name))
    buttons["save"].on_click(on_save)
    auto_stage.observe(on_auto_stage, names="value")

    panel = _recorder_layout(widgets, buttons, sliders, auto_stage, name, status, images)
    panel.recorder = recorder
    panel.buttons = buttons
    panel.sliders = sliders
    panel.auto_stage = auto_stage
    panel.name = name
    panel.status = status
    panel.images = images
    panel.saved = None
    panel.task = task
    refresh()
    return panel


_JOG_WIDTH = "64px"


def _recorder_buttons(widgets) -> dict:
    """A Button for each name of ``Recorder.BUTTONS`` and ``"save"``."""
    labels = {"gripper": "gripper", "context": "context", "keyframe": "keyframe", "undo": "undo",
              "drop": "drop kf", "cut": "cut stage here"}
    widths = {"cut": "130px"}
    buttons = {name: widgets.Button(description=labels.get(name, name),
                                    layout=widgets.Layout(width=widths.get(
                                        name, _JOG_WIDTH if name not in labels else "90px")))
               for name in Recorder.BUTTONS}
    buttons["save"] = widgets.Button(description="save as", button_style="success")
    buttons["keyframe"].button_style = "primary"
    return buttons


def _recorder_sliders(widgets, translate_step: float, rotate_step_deg: float) -> dict:
    """The jog steps: ``"step_cm"`` (centimetres) and ``"turn_deg"`` (degrees)."""
    sliders = {
        "step_cm": widgets.FloatSlider(value=100 * translate_step, min=0.5, max=10.0, step=0.5,
                                       description="step (cm)"),
        "turn_deg": widgets.FloatSlider(value=rotate_step_deg, min=1.0, max=45.0, step=1.0,
                                        description="yaw step (deg)"),
    }
    for slider in sliders.values():
        slider.style.description_width = "initial"
        # they set the jog step for the next click and redraw nothing: the browser test knows
        slider.add_class("litebot-setting")
    return sliders


def _recorder_layout(widgets, buttons: dict, sliders: dict, auto_stage, name, status, images: dict):
    """The panel's boxes: the jog pad and controls on the left, the two views on the right."""
    b = buttons
    pad = widgets.Label(layout=widgets.Layout(width=_JOG_WIDTH))
    jog = widgets.VBox([
        widgets.HBox([pad, b["+x"], pad, b["+z"]]),
        widgets.HBox([b["+y"], pad, b["-y"], pad]),
        widgets.HBox([pad, b["-x"], pad, b["-z"]]),
        widgets.HBox([b["+yaw"], b["-yaw"]]),
    ])
    controls = widgets.VBox([
        widgets.HTML("<b>jog</b> (world axes; +x away from the robot)"), jog,
        sliders["step_cm"], sliders["turn_deg"],
        widgets.HBox([b["context"], b["gripper"]]),
        widgets.HBox([b["keyframe"], b["undo"], b["drop"]]),
        widgets.HBox([b["cut"], auto_stage]),
        widgets.HBox([name, b["save"]]),
    ])
    views = widgets.VBox([widgets.HBox([images["wrist"], images["shoulder"]]), status])
    return widgets.VBox([widgets.HBox([controls, views])])
