"""The noise panel (litebot.widgets.noise_panel), driven headless: pick an object, a kind of
noise and a keypoint count, and read the curve and the picture it drew."""

import numpy as np
import pytest

import ipywidgets as widgets  # noqa: E402


@pytest.fixture(scope="module")
def studies():
    from litebot.sim.groundtruth import ground_truth

    return {name: ground_truth(name, n=60, image_size=128, renderer="tiny")
            for name in ("mug", "jenga")}


@pytest.fixture
def panel(studies):
    from litebot.widgets import noise_panel

    return noise_panel(studies, runs=20)


def test_builds_without_display(panel, studies):
    assert isinstance(panel, widgets.VBox)
    assert set(panel.controls) == {"object", "noise", "keypoints"}
    s = panel.state
    assert s.name == "mug" and s.kind == "coordinate"
    assert s.keypoints == 16  # the thesis's hand-marked count for the mug
    assert s.png.startswith(b"\x89PNG")
    assert s.curve.keypoints == 16 and s.reference.keypoints == studies["mug"].count
    assert s.curve.runs == 20


def test_controls_redraw(panel, studies):
    first = panel.state.png
    panel.controls["keypoints"].value = 40
    assert panel.state.curve.keypoints == 40 and panel.state.png != first
    panel.controls["noise"].value = "pixel"
    assert panel.state.kind == "pixel" and panel.state.curve.kind == "pixel"
    assert panel.state.curve.translation_m[0] < 2e-3  # the noise-free point, lifted at 128 px
    panel.controls["object"].value = "jenga"
    s = panel.state
    assert s.name == "jenga" and s.curve.name == "jenga" and s.keypoints == 22
    assert panel.controls["keypoints"].max == studies["jenga"].count


def test_more_keypoints_flatter_translation(panel):
    panel.controls["keypoints"].value = 4
    steep = panel.state.curve.translation_fit[0]
    panel.controls["keypoints"].value = 60
    assert panel.state.curve.translation_fit[0] < steep
    assert np.all(np.isfinite(panel.state.curve.rotation_deg))


def test_bad_arguments(studies):
    from litebot.widgets import noise_panel

    with pytest.raises(ValueError):
        noise_panel({})
    with pytest.raises(KeyError):
        noise_panel(studies, name="ball")
