"""The robot protocol's helpers: windowed captures asked of robots with and without them."""

from dataclasses import replace

import numpy as np

from litebot.estimate import EstimateConfig, _seen_through, estimate_motion, prepare_demo
from litebot.robot import capture, takes_window


class Whole:
    def capture(self):
        return "whole"


class Windowed:
    def capture(self, window=None):
        return window


def test_capture_asks_a_window_only_of_a_robot_that_takes_one():
    assert not takes_window(Whole()) and takes_window(Windowed())
    assert capture(Whole(), (0, 10, 0, 10)) == "whole"
    assert capture(Windowed(), (0, 10.0, 0, 10)) == (0, 10, 0, 10)
    assert capture(Windowed()) is None


def test_pixels_outside_a_window_neither_contradict_nor_count():
    """A capture's pixels outside its window hold no measurement (depth 0): a point projected
    there is not seen through, and not counted among the covisible ones."""
    from tests.test_estimate import scene_pair

    (demo, live), _ = scene_pair("mug", image_size=128)
    cfg = EstimateConfig()
    est = estimate_motion(demo, live, cfg, prepare_demo(demo, cfg))
    h, w = live.depth.shape
    ys, xs = np.nonzero(est.foreground.mask)
    # points floating 15 cm above the object (taller than it): the camera saw through them
    p_C = np.c_[(xs + 0.5 - live.K[0, 2]) / live.K[0, 0], (ys + 0.5 - live.K[1, 2]) / live.K[1, 1],
                np.ones(len(xs))] * (live.depth[ys, xs, None] - 0.15)
    p_W = p_C @ live.X_WC[:3, :3].T + live.X_WC[:3, 3]
    seen, covisible = _seen_through(p_W, live, 0.01)
    assert seen == covisible == len(xs)
    r0 = int(np.median(ys))  # the rectangle holds the object's top half only
    depth = np.zeros_like(live.depth)
    depth[:r0] = live.depth[:r0]
    windowed = replace(live, depth=depth, meta={**live.meta, "window": (0, r0, 0, w)})
    seen_w, covisible_w = _seen_through(p_W, windowed, 0.01)
    assert covisible_w == np.count_nonzero(ys < r0) < covisible
    # none outside the window; inside, all but the two rows whose 5-pixel neighbourhood
    # reaches past its edge (a pixel without a measurement is no evidence of free space)
    assert seen_w == np.count_nonzero(ys < r0 - 2)
