"""litebot.estimate.estimate_stages (every stage of one estimate kept) and litebot.viz.estimate
(its figures and the ground-truth match measure of notebook 07)."""

import matplotlib

matplotlib.use("Agg")

from dataclasses import replace

import numpy as np
import pytest

from litebot.estimate import EstimateConfig, THESIS, estimate_motion, estimate_stages
from litebot.lifting import Lifted
from litebot.scenes import parse_trial
from litebot.viz.estimate import (clusters_figure, draw_fits, draw_lifted_matches, lift_stage,
                                  right_matches)


def _mug(xy, yaw):
    return parse_trial({"id": "mug-viz", "task": "mug", "objects": [
        {"name": "mug", "position": [xy[0], xy[1], 0.45], "euler": [0.0, 0.0, yaw]}]})


@pytest.fixture(scope="module")
def pair():
    """Demo and live captures of the mug from one wrist pose, and the true motion."""
    from litebot.sim.world import World, start_pose

    X_WE = start_pose([0.5, -0.025], height=0.7)
    out = []
    for xy, yaw in (([0.5, -0.05], 0.0), ([0.5, 0.0], -np.pi / 6)):
        with World.from_trial(_mug(xy, yaw), image_size=256, renderer="tiny") as world:
            world.move_to(X_WE, teleport=True)
            out.append((world.capture(), world.object_pose("mug")))
    (demo, X_demo), (live, X_live) = out
    return demo, live, X_live @ np.linalg.inv(X_demo)


def test_stages_end_in_the_estimate_motion_returns(pair):
    demo, live, _ = pair
    st = estimate_stages(demo, live)
    est = estimate_motion(demo, live)
    assert np.allclose(st.estimate.X_motion, est.X_motion)
    assert st.estimate.decided == est.decided
    assert dict(st.estimate.counts) == dict(est.counts)
    for name in ("foreground", "keypoints", "matched", "solve", "points", "fitted", "decision"):
        assert getattr(st, name) is not None, name
    pts = st.points
    assert len(pts.picked) == len(pts.cloud_live.p_W)
    assert np.array_equal(pts.src, st.demo.cloud.p_W[pts.picked_demo])
    assert len(pts.dst) <= pts.picked.sum()


def test_stages_without_icp_stop_after_the_solve(pair):
    demo, live, _ = pair
    st = estimate_stages(demo, live, THESIS)
    assert st.points is None and st.fitted is None and st.decision is None
    assert np.allclose(st.estimate.X_motion, estimate_motion(demo, live, THESIS).X_motion)


def test_stages_of_an_unusable_demonstration_keep_only_it(pair):
    demo, live, _ = pair
    blank = replace(demo, depth=np.full_like(demo.depth, demo.far))
    st = estimate_stages(blank, live)
    assert not st.estimate and not st.demo and st.foreground is None


def test_right_matches_carry_the_demo_point_by_the_truth():
    X = np.eye(4)
    X[:3, 3] = [0.1, 0.0, 0.0]
    q = np.array([[0.5, 0.0, 0.43], [0.6, 0.1, 0.43], [0.5, 0.2, 0.43]])
    p = q + [0.1, 0.0, 0.0]
    p[2] = q[2]  # a match on the table: it did not move
    z = np.zeros((3, 2))
    lifted = Lifted(p, q, p, q, z, z, np.ones(3, bool), 0)
    assert right_matches(lifted, X).tolist() == [True, True, False]
    assert right_matches(None, X).shape == (0,)


def test_lift_stage_lifts_the_survivors_of_a_stage(pair):
    demo, live, X_true = pair
    est = estimate_motion(demo, live)
    cc = lift_stage(est.matches, live, demo, "cross_check")
    kept = lift_stage(est.matches, live, demo)
    assert len(cc.p_live_W) >= len(kept.p_live_W) == len(est.lifted.p_live_W)
    with pytest.raises(KeyError, match="no stage"):
        lift_stage(est.matches, live, demo, "nonsense")


def test_figures_draw(pair):
    import matplotlib.pyplot as plt

    demo, live, X_true = pair
    st = estimate_stages(demo, live)
    fig = clusters_figure(st, live, demo)
    assert fig.get_size_inches()[0] <= 6
    fig2, (a, b) = plt.subplots(1, 2)
    right = draw_lifted_matches(a, lift_stage(st.estimate.matches, live, demo, "cross_check"),
                                X_true)
    assert right.dtype == bool
    draw_fits(b, st.points.src, st.fitted.dst, {"estimate": st.estimate.X_motion, "truth": X_true})
    assert len(b.collections) == 3
    plt.close("all")
