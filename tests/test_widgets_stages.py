"""The stage panel and figures of notebook 11, driven headless on a two-stage demonstration."""

from dataclasses import replace

import numpy as np
import pytest

from litebot import load_corpus
from litebot.demo import Stage
from litebot.viz.stages import keyframe_in_stage, stages_figure
from litebot.widgets import stage_panel


@pytest.fixture(scope="module")
def two_stage():
    """The lego demonstration cut after its grasp (keyframe 2), the lift a stage of its own
    whose context is the first one's seen 20 cm along y."""
    demo = load_corpus("data/demos")["lego"]
    X = np.array(demo.context.X_WE, dtype=float)
    X_WC = np.array(demo.context.X_WC, dtype=float)
    X[1, 3] += 0.2
    X_WC[1, 3] += 0.2
    return replace(demo, later_stages=(Stage(3, replace(demo.context, X_WE=X, X_WC=X_WC)),))


def test_a_keyframe_is_found_in_its_stage_and_its_context(two_stage):
    at = [keyframe_in_stage(two_stage, k) for k in range(4)]
    assert [a.stage for a in at] == [0, 0, 0, 1] and at[3].stage_keyframes == (3, 4)
    assert [a.gripper_closed for a in at] == [False, False, True, True]
    # the grasp, straight below the first context's camera, lands near its image centre; the
    # lift stands 20 cm to the side of the second context's view
    h, w = two_stage.context.depth.shape
    assert at[1].uv is not None and np.abs(at[1].uv - [w / 2, h / 2]).max() < 0.3 * w
    assert at[3].uv is None and "out of the stage's context view" in at[3].describe()
    with pytest.raises(IndexError):
        keyframe_in_stage(two_stage, 4)


def test_the_panel_follows_its_slider_and_the_figure_draws_every_stage(two_stage):
    panel = stage_panel(two_stage)
    assert panel.state.at.stage == 0 and panel.state.png[:4] == b"\x89PNG"
    first = panel.state.png
    panel.slider.value = 3
    assert panel.state.at.keyframe == 3 and panel.state.at.stage == 1
    assert "stage 2 (keyframes 3-3)" in panel.children[1].value and panel.state.png != first
    fig = stages_figure(two_stage)
    assert len(fig.axes) == 3
    assert [a.get_title() for a in fig.axes[:2]] == ["stage 1: keyframes 0-2", "stage 2: keyframes 3-3"]
