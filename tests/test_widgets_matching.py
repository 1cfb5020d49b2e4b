"""The keypoint, matching and filter panels, driven headlessly: set controls, read the counts."""


import numpy as np
import pytest

import ipywidgets as widgets  # noqa: E402

SIZE = 256


@pytest.fixture(scope="module")
def mug():
    from litebot.sim.groundtruth import capture_pair

    return capture_pair("mug", image_size=SIZE)


def test_keypoint_panel_counts_follow_the_sliders(mug):
    from litebot.widgets import keypoint_panel

    panel = keypoint_panel(mug.live.rgb, mug.live.depth, mug.live.K)
    c, state = panel.controls, panel.state
    n0 = len(state.features)
    assert n0 > 500 and state.png
    c["fastThreshold"].value = 20
    n20 = len(state.features)
    assert n20 < n0 / 5  # FAST's default threshold, not nfeatures, caps the count
    c["fastThreshold"].value = 0
    c["nfeatures"].value = 500
    assert len(state.features) <= 500
    c["foreground"].value = True
    assert state.mask is not None and state.mask[np.floor(state.features.uv[:, 1]).astype(int),
                                                  np.floor(state.features.uv[:, 0]).astype(int)].all()
    c["method"].value = "sift"
    assert state.features.method == "sift" and c["fastThreshold"].disabled


def test_keypoint_panel_without_depth_disables_the_mask(mug):
    from litebot.widgets import keypoint_panel

    panel = keypoint_panel(mug.live.rgb)
    assert panel.controls["foreground"].disabled


def test_matching_panel_stages(mug):
    from litebot.widgets import matching_panel

    panel = matching_panel(mug.live, mug.demo)
    c, state = panel.controls, panel.state
    with_gms = state.matches.counts
    assert list(with_gms) == ["candidates", "cross_check", "gms"]
    c["gms"].value = False
    without = state.matches.counts
    assert "gms" not in without and with_gms["gms"] < without["cross_check"]
    c["gms"].value = True
    c["threshold_factor"].value = 1.0
    assert state.matches.counts["gms"] >= with_gms["gms"]  # a lower bar keeps more
    c["cross_check"].value = False
    c["gms"].value = False
    assert len(state.matches) == state.matches.counts["candidates"]
    c["ratio_test"].value = True
    c["ratio"].value = 0.6
    strict = len(state.matches)
    c["ratio"].value = 0.9
    assert strict < len(state.matches)


def test_matching_panel_redraws_on_a_control(mug):
    from litebot.widgets import matching_panel

    panel = matching_panel(mug.live, mug.demo)
    before = panel.state.png
    panel.controls["threshold_factor"].value = 4.0
    assert panel.state.png != before


def test_filter_panel_threshold_and_share(mug):
    from litebot.widgets import filter_panel

    panel = filter_panel(mug.live, mug.demo)
    c, state = panel.controls, panel.state
    assert "outlier" in state.matches.counts
    c["threshold"].value = 0.5
    loose = state.outlier.n_removed
    c["threshold"].value = 0.01
    tight = state.outlier.n_removed
    assert tight > loose
    assert tight <= 0.3 * len(state.outlier.mask)
    c["max_share"].value = 0.0
    assert state.outlier.n_removed == 0  # no split may remove anything
    assert "at most 0 of" in panel.children[1].value
    n = len(state.outlier.mask)
    c["max_share"].value = 0.5  # the cap is shown even where no split moves
    assert f"at most {n // 2} of {n} may be" in panel.children[1].value


def test_filter_panel_segmentation_sources(mug):
    from litebot.widgets import filter_panel

    panel = filter_panel(mug.live, mug.demo)
    c, state = panel.controls, panel.state
    c["segmentation"].value = True
    sim = state.matches.counts["segmentation"]
    c["source"].value = "depth"
    depth = state.matches.counts["segmentation"]
    # the simulator keeps table-to-table matches (one body); the depth foreground only the object's
    assert depth < sim <= state.matches.counts["gms"]


def test_matching_panel_disables_the_controls_without_effect(mug):
    from litebot.widgets import matching_panel

    panel = matching_panel(mug.live, mug.demo)
    c = panel.controls
    assert not c["ratio_test"].value and c["ratio"].disabled  # the ratio acts only in the test
    before = panel.state.matches.counts
    c["ratio"].value = 0.5
    assert panel.state.matches.counts == before
    c["ratio_test"].value = True
    assert not c["ratio"].disabled
    c["gms"].value = False
    assert all(c[k].disabled for k in ("threshold_factor", "with_rotation", "with_scale", "grid"))
    c["gms"].value = True
    assert not any(c[k].disabled for k in ("threshold_factor", "with_rotation", "with_scale", "grid"))


def test_panel_figures_fit_a_notebook_column(mug):
    from litebot.widgets import filter_panel, keypoint_panel, matching_panel

    for panel in (keypoint_panel(mug.live.rgb), matching_panel(mug.live, mug.demo),
                  filter_panel(mug.live, mug.demo)):
        assert panel.state.figure.get_size_inches()[0] <= 6.0


def test_pose_error_of_exact_and_of_wrong_matches(mug):
    from litebot.sim.groundtruth import ground_truth
    from litebot.viz.matching import pose_error

    exact = ground_truth("mug", n=60, image_size=SIZE, pair=mug)
    good = pose_error(exact.uv_live, exact.uv_demo, mug)
    assert good.n >= 50 and good.translation_m < 0.003 and good.rotation_deg < 2.0
    # the same pixels with the live ends shuffled are no motion at all
    bad = pose_error(exact.uv_live[::-1], exact.uv_demo, mug)
    assert bad.translation_m > 10 * good.translation_m
    assert pose_error(exact.uv_live[:2], exact.uv_demo[:2], mug).rotation_deg == float("inf")
