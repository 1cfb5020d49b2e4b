"""The pixel-lift panel, driven headlessly: set the sliders, read the world point and its way back."""

import dataclasses

import numpy as np
import pytest

from litebot.camera import pixels_to_world, project_points
from litebot.viz.camera import BACKGROUND, compare_renderers, lift_pixel

import ipywidgets as widgets  # noqa: E402

SIZE = 96


@pytest.fixture(scope="module")
def world():
    from litebot.scenes import DEFAULT_TRIAL
    from litebot.sim.world import World, start_pose

    world = World.from_trial(DEFAULT_TRIAL, renderer="tiny", image_size=SIZE)
    world.move_to(start_pose((0.56, 0.05), height=0.65), teleport=True)
    yield world
    world.close()


@pytest.fixture(scope="module")
def obs(world):
    return world.capture()


@pytest.fixture
def panel(obs):
    from litebot.widgets import pixel_lift_panel

    return pixel_lift_panel(obs)


def mug_pixel(world, obs):
    """(column, row) of the mug pixel nearest the mug's centroid in the image."""
    rows, cols = np.nonzero(obs.segmentation == world.objects["mug"].body)
    k = np.argmin((rows - rows.mean()) ** 2 + (cols - cols.mean()) ** 2)
    return int(cols[k]), int(rows[k])


def with_background(obs, column, row):
    depth = obs.depth.copy()
    depth[row, column] = obs.far
    return dataclasses.replace(obs, depth=depth)


def test_callback_needs_no_widgets(obs):
    lift = lift_pixel(obs, 10, 20)
    assert lift
    np.testing.assert_allclose(lift.uv, [10.5, 20.5])
    assert lift.depth == pytest.approx(float(obs.depth[20, 10]))
    np.testing.assert_allclose(lift.p_W, pixels_to_world([[10.5, 20.5]], [lift.depth], obs.K,
                                                         obs.X_WC)[0])
    assert lift.p_C[2] == pytest.approx(lift.depth)
    assert lift.error_px < 1e-6


def test_panel_is_a_widget_with_sliders_and_state(panel, obs):
    assert isinstance(panel, widgets.VBox)
    assert set(panel.sliders) == {"u", "v"}
    assert panel.sliders["u"].max == SIZE - 1 and panel.sliders["v"].max == SIZE - 1
    assert panel.state.lift.pixel == (SIZE // 2, SIZE // 2)  # the image centre by default
    assert panel.state.observation is obs
    assert panel.state.png.startswith(b"\x89PNG")


def test_table_pixel_lifts_onto_the_table_top(panel):
    from litebot.sim.world import TABLE_TOP_Z

    panel.sliders["u"].value, panel.sliders["v"].value = 3, SIZE - 4  # a corner: bare table
    lift = panel.state.lift
    assert lift.pixel == (3, SIZE - 4)
    assert abs(lift.p_W[2] - TABLE_TOP_Z) < 3e-3
    assert lift.error_px < 1e-6


def test_mug_pixel_lifts_to_the_mug_and_back(panel, world, obs):
    before = panel.state.png
    column, row = mug_pixel(world, obs)
    panel.sliders["u"].value = column
    panel.sliders["v"].value = row
    lift = panel.state.lift
    assert lift.pixel == (column, row)
    # the point is on the mug: within its radius of the mug's axis, above the table
    X_WO = world.object_pose("mug")
    assert np.linalg.norm(lift.p_W[:2] - X_WO[:2, 3]) < 0.06
    uv_back, z = project_points(lift.p_W[None], obs.K, obs.X_WC)
    assert np.linalg.norm(uv_back[0] - [column + 0.5, row + 0.5]) < 1e-6
    assert z[0] == pytest.approx(lift.depth)
    assert lift.error_px < 1e-6
    assert panel.state.png != before
    # both markers sit on the chosen pixel's centre in the close-up
    markers = panel.state.figure.axes[1].get_lines()
    assert len(markers) == 2
    for marker in markers:
        np.testing.assert_allclose(np.ravel(marker.get_data()), lift.uv, atol=1e-6)


def test_readout_shows_the_points(panel):
    panel.sliders["u"].value, panel.sliders["v"].value = 5, 7
    readout = panel.children[-1].value
    lift = panel.state.lift
    assert "p_C = [" in readout and "p_W = [" in readout
    assert f"{lift.p_W[2]:+.4f}" in readout
    assert "round-trip error" in readout


def test_background_pixel_has_no_point(obs):
    from litebot.widgets import pixel_lift_panel

    panel = pixel_lift_panel(with_background(obs, 4, 6), column=0, row=0)
    assert panel.state.lift
    panel.sliders["u"].value, panel.sliders["v"].value = 4, 6
    lift = panel.state.lift
    assert not lift
    assert lift.p_W is None and lift.p_C is None and np.isnan(lift.depth)
    assert lift.message == BACKGROUND
    assert BACKGROUND in panel.children[-1].value
    assert len(panel.state.figure.axes[1].get_lines()) == 1  # no re-projected point to draw


def test_panel_captures_a_world(world):
    from litebot.widgets import pixel_lift_panel

    panel = pixel_lift_panel(world, column=1, row=2)
    assert panel.state.lift.pixel == (1, 2)
    assert panel.state.observation.depth.shape == (SIZE, SIZE)


def test_panel_refuses_other_things():
    from litebot.widgets import pixel_lift_panel

    with pytest.raises(TypeError, match="World"):
        pixel_lift_panel(np.zeros((4, 4)))


def test_renderer_agreement_reads_back_the_differences_put_in(obs):
    """A second capture made from the first with known differences (objects 3 mm farther, the
    table 1 mm, one bare-table pixel 5 mm, one table pixel touching an object 8 mm, 12 table
    pixels relabelled, one pixel turned background, every colour 10 levels off): each figure
    of the comparison is the difference put in."""
    seg = obs.segmentation
    table, objects = seg == 1, ~np.isin(seg, (0, 1, 2))  # World's plane, table, Panda
    assert objects.any() and table.mean() > 0.5  # so the median pixel is a table pixel
    depth = obs.depth.astype(float)
    depth[objects] += 0.003
    depth[table] += 0.001
    assert table[8:13, 8:13].all()  # bare table two pixels round: in the flat region
    depth[10, 10] += 0.004
    edge = np.argwhere(table & np.roll(objects, 1, axis=1))[0]  # its left neighbour an object
    depth[tuple(edge)] += 0.007
    relabel = np.zeros_like(table)
    relabel[20:23, 40:44] = True
    assert table[relabel].all()
    depth[30, 5] = obs.far  # background in the second capture only
    rgb = np.where(obs.rgb < 128, obs.rgb + 10, obs.rgb - 10).astype(np.uint8)
    other = dataclasses.replace(obs, depth=depth.astype(np.float32), rgb=rgb,
                                segmentation=np.where(relabel, 7, seg).astype(seg.dtype))

    agree = compare_renderers(obs, other)
    mm = dict(abs=1e-3)  # float32 depths of ~0.5 m hold ~0.1 um
    assert agree.depth_max_mm == pytest.approx(8.0, **mm)  # the edge pixel
    assert agree.flat_max_mm == pytest.approx(5.0, **mm)  # the edge pixel is not flat table
    assert agree.depth_median_mm == pytest.approx(1.0, **mm)
    assert agree.object_median_mm == pytest.approx(3.0, **mm)
    assert agree.object_p95_mm == pytest.approx(3.0, **mm)
    assert agree.segmentation_equal == pytest.approx(1.0 - 12 / seg.size)
    assert agree.rgb_mean_abs == pytest.approx(10.0)
    diff = agree.depth_diff_m
    assert np.isnan(diff[30, 5]) and np.isfinite(np.delete(diff.ravel(), 30 * seg.shape[1] + 5)).all()
    np.testing.assert_allclose(diff[objects], -0.003, atol=1e-6)  # z_a - z_b
