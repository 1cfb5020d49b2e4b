"""The stage panel of notebook 11: scrub through a demonstration's keyframes and see the stage
each belongs to, that stage's context and where the keyframe lies in it.

The callback is :func:`litebot.viz.stages.keyframe_in_stage` (no ipywidgets), so what the panel
shows can be computed and tested without a browser; :func:`stage_panel` wires it to a slider.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..viz import bare_figure, figure_png as _render
from ._panel import wire


@dataclass
class StagePanelState:
    """What the panel shows now; updated in place whenever the slider moves.

    Attributes
    ----------
    at : litebot.viz.stages.KeyframeInStage
        The chosen keyframe, its stage and where it projects in that stage's context.
    png : bytes
        The stage's context with the keyframe marked, as drawn into the panel's image.
    """

    at: object
    png: bytes


def stage_panel(demo, keyframe: int = 0):
    """A slider over ``demo``'s keyframes; shows the stage of the chosen one, its context image
    with the keyframe's end effector marked, and a line saying where it stands.

    Parameters
    ----------
    demo : litebot.demo.Demonstration
        One stage or several (thesis 5.1).
    keyframe : int
        The keyframe shown first.

    Returns
    -------
    ipywidgets.VBox
        With ``.slider`` (the keyframe) and ``.state`` (:class:`StagePanelState`).
    """
    import ipywidgets as w

    from ..viz.stages import draw_stage_context, keyframe_in_stage

    slider = w.IntSlider(value=keyframe, min=0, max=len(demo.keyframes) - 1,
                         description="keyframe", continuous_update=False)
    text, image = w.HTML(), w.Image(format="png")
    state = StagePanelState(None, b"")

    def update(_=None):
        at = keyframe_in_stage(demo, slider.value)
        fig, ax = bare_figure((3.6, 3.6), 1)
        draw_stage_context(ax, demo, at.stage, at)
        fig.tight_layout()
        state.at, state.png = at, _render(fig, dpi=72)
        image.value, text.value = state.png, at.describe()

    return wire({"keyframe": slider}, update, w.VBox([slider, text, image]), slider=slider,
                state=state)
