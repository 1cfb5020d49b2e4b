"""The rotation panel, driven headlessly: set sliders, read the quaternion and the drawn frame."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from litebot import rotations as rot
from litebot.widgets.rotations import rotation_from_sliders

import ipywidgets as widgets  # noqa: E402


@pytest.fixture
def panel():
    from litebot.widgets import rotation_panel

    return rotation_panel()


def test_callback_needs_no_widgets():
    r = rotation_from_sliders(azimuth_deg=0, elevation_deg=0, angle_deg=90)
    np.testing.assert_allclose(r.axis, [1, 0, 0], atol=1e-15)
    expected = Rotation.from_rotvec([np.pi / 2, 0, 0])
    assert rot.quat_equal(r.quat, expected.as_quat())
    np.testing.assert_allclose(r.matrix, expected.as_matrix(), atol=1e-12)


def test_panel_is_a_widget_with_sliders_and_state(panel):
    assert isinstance(panel, widgets.VBox)
    assert set(panel.sliders) == {"azimuth", "elevation", "angle"}
    # Default: thesis figure 2.1, pi/4 about z.
    assert rot.quat_equal(panel.state.rotation.quat, rot.axis_angle_to_quat([0, 0, 1], np.pi / 4))
    assert panel.state.png.startswith(b"\x89PNG")


def test_moving_sliders_updates_quaternion_and_frame(panel):
    before_png = panel.state.png
    panel.sliders["elevation"].value = 0.0
    panel.sliders["azimuth"].value = 90.0  # axis = y
    panel.sliders["angle"].value = 90.0
    state = panel.state.rotation
    expected = rot.axis_angle_to_quat([0, 1, 0], np.pi / 2)
    assert rot.quat_equal(state.quat, expected)
    # A quarter turn about y takes the body x axis to -z and keeps y.
    np.testing.assert_allclose(state.matrix[:, 0], [0, 0, -1], atol=1e-12)
    np.testing.assert_allclose(state.matrix[:, 1], [0, 1, 0], atol=1e-12)
    assert panel.state.png != before_png
    # The drawn solid x axis of the rotated frame ends at -z.
    ax = panel.state.figure.axes[0]
    solid = [line for line in ax.get_lines() if line.get_linestyle() == "-"]
    x_line = solid[0]
    tip = np.array([x_line.get_data_3d()[k][-1] for k in range(3)])
    np.testing.assert_allclose(tip, [0, 0, -1], atol=1e-12)


def test_full_turn_is_identity_rotation(panel):
    panel.sliders["angle"].value = 360.0
    assert rot.quat_equal(panel.state.rotation.quat, rot.quat_identity())
    np.testing.assert_allclose(panel.state.rotation.matrix, np.eye(3), atol=1e-12)


def test_readout_shows_the_quaternion(panel):
    panel.sliders["angle"].value = 180.0
    readout = panel.children[0].children[0].children[-1]
    assert "[0.000, 0.000, 1.000, 0.000]" in readout.value


def test_sliders_without_effect_are_disabled(panel):
    s = panel.sliders
    assert s["azimuth"].disabled and not s["elevation"].disabled  # the default axis is +z
    png = panel.state.png
    s["elevation"].value = 30.0
    assert not s["azimuth"].disabled and panel.state.png != png
    s["angle"].value = 360.0  # a whole turn: no axis changes anything
    assert s["azimuth"].disabled and s["elevation"].disabled and not s["angle"].disabled
    s["angle"].value = -90.0
    assert not s["azimuth"].disabled and not s["elevation"].disabled
