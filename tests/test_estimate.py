"""Accuracy of :func:`litebot.estimate.estimate_motion` on the thesis's test suite (Table 4.1).

Each of the five objects is captured in its demonstration pose and in its live pose, from one
wrist pose for both (looking straight down from 0.7 m, the camera's axis through the midpoint of
the demo and live positions, so that both stand in view). The true motion is
``X_WO_live X_WO_demo^-1`` from the simulator (the first domino for the line).

The translation error is measured where it matters for transfer: how far the estimated motion
takes the demonstration object's origin from the live object's origin. (The translation column
of a motion is about the world origin, 0.5 m away, where a rotation error of a fraction of a
degree already moves it by millimetres, and a 90 degree lego ambiguity by half a metre.)
"""

from dataclasses import replace

import numpy as np
import pytest

from litebot.estimate import THESIS, EstimateConfig, estimate_motion, prepare_demo
from litebot.metrics import pose_error
from litebot.robot import Observation
from litebot.scenes import parse_trial

pi = np.pi

#: name: (demo xy, demo yaw, live xy, live yaw); Table 4.1's motions.
CASES = {
    "lego": ([0.6, 0.0], 0.0, [0.5, 0.05], pi / 3),
    "mug": ([0.5, -0.05], 0.0, [0.5, 0.0], -pi / 6),
    "ball": ([0.6, 0.0], pi / 3, [0.5, 0.07], pi / 3),
    "jenga": ([0.41, -0.1], pi / 2, [0.5, 0.0], pi / 3),
    "domino": ([0.5, 0.0], 0.0, [0.55, 0.07], -pi / 4),
}
SYMMETRY = {"lego": "z4", "ball": "sphere"}
MAX_ROTATION_DEG = {"mug": 5.0}
CAMERA_HEIGHT = 0.7


def scene_pair(name, image_size=512, renderer="auto"):
    """Demo and live captures of one object from one wrist pose, and the true poses X_WO."""
    from litebot.sim.world import World, start_pose

    demo_xy, demo_yaw, live_xy, live_yaw = CASES[name]
    z = 0.455 if name == "domino" else 0.45
    X_WE = start_pose(np.add(demo_xy, live_xy) / 2, height=CAMERA_HEIGHT)
    captures, poses = [], []
    for xy, yaw in ((demo_xy, demo_yaw), (live_xy, live_yaw)):
        trial = parse_trial({"id": f"{name}-estimate", "task": name, "objects": [
            {"name": name, "position": [xy[0], xy[1], z], "euler": [0.0, 0.0, yaw]}]})
        with World.from_trial(trial, image_size=image_size, renderer=renderer) as world:
            world.move_to(X_WE, teleport=True)
            captures.append(world.capture())
            poses.append(world.object_pose(name))
    return captures, poses


def motion_errors(name, X_est, X_demo, X_live):
    """(translation of the object's origin in m, raw rotation deg, symmetric rotation deg)."""
    err = pose_error(X_est, X_live @ np.linalg.inv(X_demo), SYMMETRY.get(name, "none"))
    moved = X_est[:3, :3] @ X_demo[:3, 3] + X_est[:3, 3]
    return float(np.linalg.norm(moved - X_live[:3, 3])), err.rotation_deg, err.symmetric_rotation_deg


@pytest.fixture(scope="module")
def scenes():
    return {name: scene_pair(name) for name in CASES}


def assert_accurate(pair, name):
    """The estimated motion within 5 mm, and 3 degrees (lego modulo 90; ball translation only;
    mug 5 degrees) of the true one."""
    (obs_demo, obs_live), (X_demo, X_live) = pair
    config = EstimateConfig()
    est = estimate_motion(obs_demo, obs_live, config, prepare_demo(obs_demo, config))
    assert est, est.message
    t_err, rot, sym = motion_errors(name, est.X_motion, X_demo, X_live)
    assert t_err < 0.005, f"{name}: {t_err * 1000:.1f} mm ({est.decided})"
    if name != "ball":
        assert sym < MAX_ROTATION_DEG.get(name, 3.0), f"{name}: {sym:.1f} deg ({est.decided})"
    return est


@pytest.mark.parametrize("name", list(CASES))
def test_motion_within_5mm_and_3deg(scenes, name):
    est = assert_accurate(scenes[name], name)
    assert est.decided in ("keypoints", "icp")
    assert set(est.seconds) >= {"foreground", "orb", "matching", "icp", "total"}


def test_precomputed_demo_features_give_the_same_estimate(scenes):
    (obs_demo, obs_live), _ = scenes["jenga"]
    a = estimate_motion(obs_demo, obs_live)
    b = estimate_motion(obs_demo, obs_live, demo_features=prepare_demo(obs_demo))
    np.testing.assert_allclose(a.X_motion, b.X_motion, atol=1e-9)


def test_thesis_preset_runs_the_keypoint_pipeline(scenes):
    (obs_demo, obs_live), (X_demo, X_live) = scenes["jenga"]
    est = estimate_motion(obs_demo, obs_live, THESIS)
    assert est and est.decided == "keypoints" and est.icp is None
    assert list(est.matches.masks) == ["cross_check", "gms", "outlier"]
    assert est.counts["keypoints_live"] > 1000 and est.n_inliers == est.counts["lifted"]


def _observation(rgb, depth, like: Observation) -> Observation:
    return Observation(rgb=rgb, depth=depth, segmentation=None, view=like.view,
                       projection=like.projection, K=like.K, X_WC=like.X_WC, X_WE=like.X_WE,
                       renderer="test", near=like.near, far=like.far)


def test_blank_images_and_background_depth_are_falsy(scenes):
    (obs_demo, obs_live), _ = scenes["mug"]
    blank = _observation(np.zeros_like(obs_live.rgb), np.full_like(obs_live.depth, obs_live.far),
                         obs_live)
    est = estimate_motion(obs_demo, blank)
    assert not est and "no foreground" in est.message and "background" in est.message
    np.testing.assert_array_equal(est.X_motion, np.eye(4))
    demo = prepare_demo(blank)
    assert not demo and "demonstration" in demo.message
    assert not estimate_motion(blank, obs_live) and "demonstration" in estimate_motion(blank, obs_live).message


def test_empty_table_has_no_foreground(scenes):
    (obs_demo, obs_live), _ = scenes["mug"]
    # a flat table 0.27 m below the camera: depth that is valid but holds no object
    table = np.full_like(obs_live.depth, 0.27)
    est = estimate_motion(obs_demo, _observation(np.zeros_like(obs_live.rgb), table, obs_live))
    assert not est and "no foreground" in est.message


def test_blank_rgb_without_icp_reports_no_keypoints(scenes):
    (obs_demo, obs_live), _ = scenes["mug"]
    config = EstimateConfig(use_icp=False)
    live = _observation(np.zeros_like(obs_live.rgb), obs_live.depth, obs_live)
    est = estimate_motion(obs_demo, live, config)
    assert not est and "keypoint" in est.message


def test_blank_rgb_with_icp_still_estimates_from_depth(scenes):
    (obs_demo, obs_live), (X_demo, X_live) = scenes["mug"]
    live = _observation(np.zeros_like(obs_live.rgb), obs_live.depth, obs_live)
    est = estimate_motion(obs_demo, live)
    assert est and est.decided == "icp"
    t_err, _, sym = motion_errors("mug", est.X_motion, X_demo, X_live)
    assert t_err < 0.005 and sym < 5


def test_config_rejects_unknown_segmentation():
    with pytest.raises(ValueError, match="segmentation"):
        EstimateConfig(segmentation="sam")


@pytest.fixture(scope="module")
def scenes_1024():
    return {name: scene_pair(name, image_size=1024) for name in CASES}


@pytest.mark.parametrize("name", list(CASES))
def test_motion_within_5mm_and_3deg_at_1024(scenes_1024, name):
    assert_accurate(scenes_1024[name], name)


def test_domino_line_a_period_off_is_caught_by_free_space():
    """A line moved 8 cm and turned -31 deg (a scene of our own, in no suite), its first domino
    at the edge of the start pose's view: ICP and keypoints both settle two dominoes along and
    the push leaves one standing; judging the slid placements by free space finds the line.
    (Keeping only the line's cluster parts alike the demonstration's, :func:`_alike_parts`,
    now finds it too: it is left out here, so that the test is about the slides.)"""

    import litebot.estimate as E
    from litebot import LiteBot, load_corpus, preset
    from litebot.sim import World

    trial = parse_trial({"id": "domino-period", "task": "domino", "objects": [
        {"name": "domino", "position": [0.425, 0.005, 0.455], "euler": [0.0, 0.0, -0.55]}]})
    corpus = load_corpus("data/demos")
    outcomes = {}
    for label, need_share in (("off", 1.0), ("on", EstimateConfig().slide_evidence[0])):
        config = preset("default")
        evidence = (need_share,) + EstimateConfig().slide_evidence[1:]
        config = config.replace(estimate=replace(config.estimate, slide_evidence=evidence))
        with pytest.MonkeyPatch.context() as mp:
            mp.setattr(E, "_alike_parts", lambda keep, *a, **k: keep)
            with World.from_trial(trial, image_size=512) as world:
                result = LiteBot(corpus, config).run(world, demo="domino")
                outcomes[label] = (world.check("domino"), [it.decided for it in result.align.iterations])
    assert not outcomes["off"][0], outcomes["off"]
    assert outcomes["on"][0] and "slid" in outcomes["on"][1], outcomes["on"]


def _near_scene(task, xy_yaw, others):
    """The task's demonstration context, and a live capture from its start pose of a scene of
    our own (in no suite): the object at ``xy_yaw`` and other objects near it."""
    from litebot.demo import load
    from litebot.evaluate import demo_object_poses
    from litebot.scenes import is_clutter
    from litebot.sim import World

    demo = load(f"data/demos/{task}")
    x, y, yaw = xy_yaw
    spec = {"id": f"{task}-near", "task": task,
            "objects": [{"name": task, "position": [x, y, 0.45], "euler": [0.0, 0.0, yaw]}],
            "distractors": [], "clutter": []}
    for name, ox, oy in others:
        spec["clutter" if is_clutter(name) else "distractors"].append(
            {"name": name, "position": [ox, oy, 0.46]})
    with World.from_trial(parse_trial(spec), image_size=512) as world:
        world.move_to(demo.context.X_WE)
        live, X_live = world.capture(), world.object_pose(task)
    X_demo = demo_object_poses(tasks=(task,), simulator="inline")[task]
    return demo.context, live, X_demo, X_live


def test_a_distractor_beside_the_lego_is_not_taken_for_it():
    """A mug 13 cm from a lego turned -57 deg: without keypoint inliers on the lego the old
    choice, the largest cluster, was the mug (17 cm off); clustered in parts and chosen by
    shape, the lego is found to the millimetre."""

    demo, live, X_demo, X_live = _near_scene("lego", (0.58, 0.04, -1.0), [("mug", 0.52, -0.1)])
    old = replace(EstimateConfig(), part_m=EstimateConfig().cluster_m, shape_pick=False, near_m=None)
    errors = {}
    for name, config in (("old", old), ("new", EstimateConfig())):
        est = estimate_motion(demo, live, config)
        errors[name] = motion_errors("lego", est.X_motion, X_demo, X_live)[0]
    assert errors["old"] > 0.05 and errors["new"] < 0.003, errors


def test_demonstration_objects_are_counted_in_parts():
    from litebot.demo import load_corpus

    parts = {d.name: prepare_demo(d.context).parts for d in load_corpus("data/demos")}
    assert parts["domino"] >= 2
    assert all(parts[k] == 1 for k in ("lego", "mug", "ball", "jenga")), parts


def test_refine_near_drops_a_touching_neighbour():
    """A box's points with a blob of clutter touching its side: ICP on everything is pulled
    towards the blob; refined on the points near the moved box, it is not."""
    from litebot.estimate import _icp, _refine_near

    rng = np.random.default_rng(3)
    box = rng.uniform([-0.075, -0.025, 0.0], [0.075, 0.025, 0.03], (800, 3))
    X = np.eye(4)
    X[:3, 3] = [0.004, -0.003, 0.0]
    blob = rng.normal([0.0, 0.045, 0.015], 0.008, (1500, 3))  # more than ICP's trim drops
    dst = np.vstack([box + X[:3, 3], blob])
    config = EstimateConfig()
    first = _icp(box, dst, np.eye(4), 1, config)
    again = _refine_near(first, box, dst, config)
    assert np.linalg.norm(first.X[:3, 3] - X[:3, 3]) > 0.001
    assert np.linalg.norm(again.X[:3, 3] - X[:3, 3]) < 0.0002


def _cloud_of(clusters):
    """An ObjectCloud of labelled point clusters (their heights are their z), for the pickers."""
    from litebot.estimate import ObjectCloud

    p = np.concatenate(clusters)
    label = np.concatenate([np.full(len(c), i + 1) for i, c in enumerate(clusters)])
    uv = np.full((len(p), 2), 256.0)
    return ObjectCloud(p, uv, label, np.zeros((1, 1), np.int32), 512, np.zeros((512, 512), bool),
                       p[:, 2].astype(np.float32))


def test_a_speck_of_depth_noise_is_not_taken_for_the_object():
    """Depth noise leaves specks of a few points above the table margin; chosen by shape, they
    must score nothing, however central (they scored their point count before: 5 beat e^-0.3)."""
    from litebot.estimate import _pick_object, _shape

    rng = np.random.default_rng(0)
    lego = np.c_[rng.uniform(-0.016, 0.016, (300, 2)) + [0.6, 0.0], rng.uniform(0.0, 0.023, 300)]
    speck = np.c_[rng.normal([0.55, 0.02], 0.001, (6, 2)), np.full(6, 0.006)]
    cloud = _cloud_of([lego * [1, 1, 1.2], speck])
    like = _shape(_cloud_of([lego]), np.ones(len(lego), bool))
    picked = _pick_object(cloud, None, (512, 512), like)
    assert picked.sum() == len(lego) and not picked[len(lego):].any()


def test_within_reach_keeps_the_handle_wherever_the_fit_turned_it():
    """A mug's points with a block touching it: the points within the mug's reach of the fit's
    centre are kept whatever the fit's yaw (a test near the moved points would drop the live
    handle when the fit turned it away), and the block beyond is dropped."""
    from litebot.estimate import _within_reach
    from litebot.icp import ICPResult

    rng = np.random.default_rng(1)
    body = np.c_[rng.normal(0, 0.02, (400, 2)).clip(-0.04, 0.04), rng.uniform(0, 0.1, 400)]
    handle = np.c_[rng.uniform(0.045, 0.075, (60, 1)), rng.uniform(-0.01, 0.01, (60, 1)),
                   rng.uniform(0.03, 0.08, (60, 1))]
    mug = np.vstack([body, handle])
    block = np.c_[rng.uniform(0.12, 0.2, (300, 1)), rng.uniform(-0.03, 0.03, (300, 1)),
                  rng.uniform(0, 0.03, (300, 1))]
    dst = np.vstack([mug, block])
    c = mug.mean(axis=0)
    for yaw in (0.0, 2.5):  # the right turn, and one that puts the handle on the other side
        X = np.eye(4)  # turned about the mug's centroid, as the ICP fan turns its hypotheses
        X[:2, :2] = [[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]]
        X[:3, 3] = c - X[:3, :3] @ c
        keep = _within_reach(ICPResult(X, 0.001, 1, 0, 0.0, np.zeros(0), True), mug, dst)
        assert keep[:len(mug)].all() and not keep[len(mug):].any()


def test_a_mug_fitted_with_its_handle_on_the_wrong_side_is_turned_by_free_space():
    """A mug moved 3 cm and turned 80 deg (a scene of our own, in no suite): seen from where
    the demonstration saw it under a wrong yaw, its body fits tighter than at the true pose and
    the rim's keypoints agree, so ICP and keypoints keep the handle on the wrong side and the
    grasp misses. The turned hypotheses, judged on free space, find the handle."""

    from litebot import LiteBot, load_corpus, preset
    from litebot.sim import World

    trial = parse_trial({"id": "mug-turned", "task": "mug", "objects": [
        {"name": "mug", "position": [0.46, -0.03, 0.45], "euler": [0.0, 0.0, 1.4]}]})
    corpus = load_corpus("data/demos")
    outcomes = {}
    for label, turns in (("off", 0), ("on", EstimateConfig().n_turns)):
        config = preset("default")
        config = config.replace(estimate=replace(config.estimate, n_turns=turns))
        with World.from_trial(trial, image_size=512) as world:
            result = LiteBot(corpus, config).run(world, demo="mug")
            outcomes[label] = (world.check("mug"), [it.decided for it in result.align.iterations])
    assert not outcomes["off"][0], outcomes["off"]
    assert outcomes["on"][0] and "turned" in outcomes["on"][1], outcomes["on"]


def test_a_ball_beside_a_line_half_out_of_view_is_left_out_of_it():
    """A domino line moved 8 cm and turned -63 deg with a ball 11 cm from it (a scene of our
    own, in no suite): the first dominoes stand half out of the start pose's view, and in the
    image the ball joins the line's cluster, so ICP fitted the line to the ball for eight
    iterations. Keeping only the cluster's parts whose colour and height are like the
    demonstration's leaves the dominoes."""
    import litebot.estimate as E
    from litebot import LiteBot, load_corpus, preset
    from litebot.sim import World

    trial = parse_trial({"id": "domino-ball", "task": "domino",
                         "objects": [{"name": "domino", "position": [0.55, 0.03, 0.455],
                                      "euler": [0.0, 0.0, -1.1]}],
                         "distractors": [{"name": "ball", "position": [0.47, 0.10, 0.45]}]})
    corpus = load_corpus("data/demos")
    outcomes = {}
    for label, alike in (("off", lambda keep, *a, **k: keep), ("on", E._alike_parts)):
        with pytest.MonkeyPatch.context() as mp:
            mp.setattr(E, "_alike_parts", alike)
            with World.from_trial(trial, image_size=512) as world:
                LiteBot(corpus, preset("default")).run(world, demo="domino")
                outcomes[label] = bool(world.check("domino"))
    assert outcomes == {"off": False, "on": True}, outcomes


def test_line_hypotheses_put_the_first_part_on_each_live_part():
    """Two parts of a line seen by the demonstration, six of it live, turned 30 deg and moved:
    one hypothesis is the true motion (the demonstration's first part on the live first), and
    with a prior only the direction nearer its yaw is tried."""
    from litebot.estimate import _line_hypotheses

    rng = np.random.default_rng(4)

    def line(n, X):
        parts = [rng.uniform([-0.0035, -0.012, 0.0], [0.0035, 0.012, 0.05], (150, 3)) + [0.04 * k, 0, 0]
                 for k in range(n)]
        p = np.vstack(parts)
        return p @ X[:3, :3].T + X[:3, 3]

    X_demo = np.eye(4)
    X_demo[:3, 3] = [0.5, 0.0, 0.0]
    yaw = np.radians(30.0)
    X_true = np.eye(4)
    X_true[:2, :2] = [[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]]
    X_true[:3, 3] = [0.03, -0.05, 0.0]
    src, dst = line(2, X_demo), line(6, X_true @ X_demo)
    hyps = _line_hypotheses(src, dst, 0.01)
    assert len(hyps) == 12  # two directions, six live parts
    moved = lambda X: src @ X[:3, :3].T + X[:3, 3]
    errors = [np.abs(moved(X) - moved(X_true)).max() for X in hyps]
    # (within the judge's 5 mm: part centroids of a few hundred points, a yaw from two parts)
    assert min(errors) < 0.005, min(errors)
    one_way = _line_hypotheses(src, dst, 0.01, prior=np.eye(4))
    assert len(one_way) == 6 and min(np.abs(moved(X) - moved(X_true)).max() for X in one_way) < 0.005
    flipped = _line_hypotheses(src, dst, 0.01, prior=np.diag([-1.0, -1.0, 1.0, 1.0]))
    assert min(np.abs(moved(X) - moved(X_true)).max() for X in flipped) > 0.05


def _turned_about(X: np.ndarray, centre: np.ndarray, yaw: float) -> np.ndarray:
    """``X`` followed by a turn of ``yaw`` radians about the vertical through ``centre``."""
    T = np.eye(4)
    T[:2, :2] = [[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]]
    T[:3, 3] = centre - T[:3, :3] @ centre
    return T @ X


@pytest.mark.parametrize("name, turn", [("lego", np.pi / 2), ("jenga", np.pi)])
def test_a_symmetric_object_keeps_to_the_twin_nearer_the_prior(scenes, name, turn):
    """The lego brick looks the same a quarter turn round, the jenga block a half turn; told
    that the arm has already turned so far from the estimate's pose, the estimate keeps to
    the equal pose there, its centre where it is, instead of turning the arm back."""
    (obs_demo, obs_live), (X_demo, X_live) = scenes[name]
    X_true = X_live @ np.linalg.inv(X_demo)
    config = EstimateConfig()
    demo = prepare_demo(obs_demo, config)
    centre = X_true[:3, :3] @ demo.cloud.p_W.mean(axis=0) + X_true[:3, 3]
    # (the scene's keypoints choose the yaw a half turn from the true one for the lego)
    est = estimate_motion(obs_demo, obs_live, config, demo)
    prior = _turned_about(est.X_motion, centre, turn)
    gap = lambda X: np.degrees(abs(np.angle(np.exp(1j * (
        np.arctan2(X[1, 0], X[0, 0]) - np.arctan2(prior[1, 0], prior[0, 0]))))))
    on = estimate_motion(obs_demo, obs_live, config, demo, prior=prior)
    off = estimate_motion(obs_demo, obs_live, replace(config, twin_deg=0.0), demo, prior=prior)
    assert on.decided == "symmetric" and gap(on.X_motion) < 3.0, (on.decided, gap(on.X_motion))
    assert off.decided != "symmetric" and gap(off.X_motion) > 45.0
    moved = on.X_motion[:3, :3] @ demo.cloud.p_W.mean(axis=0) + on.X_motion[:3, 3]
    assert np.linalg.norm(moved - centre) < 0.004


def test_the_mug_is_not_turned_to_its_twin_the_handle_says_no(scenes):
    """A mug has no equal pose a half turn round (its handle stands where the other camera saw
    table): with the prior half round from the truth, the estimate stays at the true yaw."""
    (obs_demo, obs_live), (X_demo, X_live) = scenes["mug"]
    X_true = X_live @ np.linalg.inv(X_demo)
    demo = prepare_demo(obs_demo)
    centre = X_true[:3, :3] @ demo.cloud.p_W.mean(axis=0) + X_true[:3, 3]
    est = estimate_motion(obs_demo, obs_live, demo_features=demo,
                          prior=_turned_about(X_true, centre, np.pi))
    assert est.decided != "symmetric"
    assert motion_errors("mug", est.X_motion, X_demo, X_live)[2] < MAX_ROTATION_DEG["mug"]


def test_main_part_leaves_out_clutter_touching_the_object_in_the_image():
    """A mug's points, its handle 1 cm out from the body, and a blob of clutter 3 cm beyond
    the handle on the table (in the image the two silhouettes touch, so the live cluster holds
    both): the mug is kept, handle included, and the blob is left out."""
    from litebot.estimate import _main_part

    rng = np.random.default_rng(5)
    angle = rng.uniform(0, 2 * np.pi, 600)
    body = np.c_[0.04 * np.cos(angle), 0.04 * np.sin(angle), rng.uniform(0, 0.1, 600)]
    handle = np.c_[rng.uniform(0.043, 0.065, 80), rng.uniform(-0.006, 0.006, 80),
                   rng.uniform(0.03, 0.08, 80)]
    blob = np.c_[rng.uniform(0.095, 0.14, 200), rng.uniform(-0.02, 0.02, 200),
                 rng.uniform(0, 0.03, 200)]
    dst = np.vstack([body, handle, blob])
    keep = _main_part(dst, np.vstack([body, handle]), 0.01)
    assert keep[:680].all() and not keep[680:].any()


# -- the free-space check's match hypotheses, on a scene drawn without the simulator ------------

def _boxes_surface(boxes, spacing=0.0008):
    """Points every ``spacing`` metres on the top and the four sides of each box (lo, hi)."""
    out = []
    for lo, hi in boxes:
        lo, hi = np.asarray(lo, float), np.asarray(hi, float)
        grids = [np.linspace(lo[i], hi[i], max(2, int(np.ceil((hi[i] - lo[i]) / spacing))))
                 for i in range(3)]
        for axis, values in ((0, (lo[0], hi[0])), (1, (lo[1], hi[1])), (2, (hi[2],))):
            a, b = (i for i in range(3) if i != axis)
            A, B = np.meshgrid(grids[a], grids[b], indexing="ij")
            for value in values:
                p = np.empty(A.shape + (3,))
                p[..., axis], p[..., a], p[..., b] = value, A, B
                out.append(p.reshape(-1, 3))
    return np.concatenate(out)


def _look_down(p_W, xy, height=0.5, size=160):
    """A depth capture of surface points ``p_W`` over a table at z = 0 from ``height`` metres
    straight above ``xy`` (a z-buffer of the points), its foreground, and the foreground's
    points lifted back into the world: (Observation, foreground with ``mask``, p_W)."""
    from types import SimpleNamespace

    from litebot.camera import (CameraModel, pixel_centres, pixels_to_world, project_points,
                                view_matrix_from_pose)

    cam = CameraModel(size, size, fov_deg=40.0)
    X_WC = np.eye(4)
    X_WC[:3, :3] = np.diag([1.0, -1.0, -1.0])  # optical axis down
    X_WC[:3, 3] = [xy[0], xy[1], height]
    depth = np.full((size, size), height)  # the table, seen straight down
    uv, z = project_points(p_W, cam.K, X_WC)
    cols, rows = np.floor(uv).astype(int).T
    inside = (cols >= 0) & (cols < size) & (rows >= 0) & (rows < size)
    np.minimum.at(depth, (rows[inside], cols[inside]), z[inside])
    obs = Observation(rgb=np.zeros((size, size, 3), np.uint8), depth=depth.astype(np.float32),
                      segmentation=None, view=view_matrix_from_pose(X_WC),
                      projection=cam.projection, K=cam.K, X_WC=X_WC, X_WE=X_WC, renderer="test",
                      near=cam.near, far=cam.far)
    mask = depth < height - 0.003
    r, c = np.nonzero(mask)
    lifted = pixels_to_world(pixel_centres(size, size)[r, c], depth[r, c], cam.K, X_WC)
    return obs, SimpleNamespace(mask=mask), lifted


def _turn(yaw, centre, shift=(0.0, 0.0, 0.0)):
    """A turn of ``yaw`` radians about the vertical through ``centre``, then ``shift``."""
    X = np.eye(4)
    X[:2, :2] = [[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]]
    X[:3, 3] = np.asarray(centre) - X[:3, :3] @ centre + shift
    return X


def test_a_fit_contradicted_by_free_space_is_replaced_by_a_match_hypothesis():
    """An L-shaped block moved 3.6 cm and turned 40 degrees; ICP started half a turn off settles
    there (its bar fits, its foot stands where the live camera saw table). Matches that the
    true motion carried, and ten wrong ones, propose the true motion by sequential RANSAC: the
    free-space check takes it, ``decided == "hypotheses"``. Without the matches (and the turned
    hypotheses) the contradicted fit stays."""
    from collections import OrderedDict

    from litebot.camera import pixel_centres, pixels_to_world, project_points
    from litebot.estimate import FitContext, _disambiguate, _icp, free_space_share
    from litebot.matching import Matches

    origin = np.array([0.5, 0.0, 0.0])  # the demonstration object's
    L = _boxes_surface([([-0.04, -0.0125, 0.0], [0.04, 0.0125, 0.03]),  # the bar
                        ([0.015, 0.0125, 0.0], [0.04, 0.0375, 0.015])]) + origin  # its foot
    X_true = _turn(np.radians(40.0), origin, (0.03, 0.02, 0.0))
    obs_demo, fg_demo, src = _look_down(L, origin[:2])
    obs_live, fg_live, dst = _look_down(L @ X_true[:3, :3].T + X_true[:3, 3], origin[:2])
    config = EstimateConfig()
    half_off = _turn(np.pi, X_true[:3, :3] @ src.mean(axis=0) + X_true[:3, 3]) @ X_true
    chosen = _icp(src, dst, half_off, 1, config)
    share = free_space_share(chosen.X, src, dst, obs_live, obs_demo, config.free_space_m)
    assert chosen and share > 0.1  # the foot on empty table

    rng = np.random.default_rng(0)
    uv = pixel_centres(*obs_demo.depth.shape)
    rows, cols = np.nonzero(fg_demo.mask)
    k = rng.choice(len(rows), 40, replace=False)
    p_demo = pixels_to_world(uv[rows[k], cols[k]], obs_demo.depth[rows[k], cols[k]], obs_demo.K,
                             obs_demo.X_WC)
    uv_live, _ = project_points(p_demo @ X_true[:3, :3].T + X_true[:3, 3], obs_live.K, obs_live.X_WC)
    rows_l, cols_l = np.nonzero(fg_live.mask)
    wrong_d, wrong_l = rng.choice(len(rows), 10), rng.choice(len(rows_l), 10)
    uv_live = np.vstack([uv_live, uv[rows_l[wrong_l], cols_l[wrong_l]]])
    uv_demo = np.vstack([uv[rows[k], cols[k]], uv[rows[wrong_d], cols[wrong_d]]])
    n = len(uv_live)
    matches = Matches(np.arange(n), np.arange(n), np.zeros(n), uv_live, uv_demo,
                      OrderedDict(cross_check=np.ones(n, bool)))

    ctx = FitContext(src, dst, obs_live, obs_demo, fg_live, fg_demo, matches)
    decision = _disambiguate(chosen, "icp", ctx, config)
    fit, decided = decision.fit, decision.decided
    assert decided == "hypotheses" and decision.counts["hypotheses"] >= 1
    assert decision.free_space <= config.free_space_share < share
    # against the true motion: the object's origin within 1 mm, the yaw within 1.5 degrees
    moved = fit.X[:3, :3] @ origin + fit.X[:3, 3]
    assert np.linalg.norm(moved - (X_true[:3, :3] @ origin + X_true[:3, 3])) < 0.001
    assert abs(np.degrees(np.arctan2(fit.X[1, 0], fit.X[0, 0])) - 40.0) < 1.5
    kept = _disambiguate(chosen, "icp", FitContext(src, dst, obs_live, obs_demo, fg_live, fg_demo),
                         replace(config, n_turns=0))
    assert kept.decided == "icp" and kept.fit is chosen


def test_components_are_scipys_connected_components():
    """The pairwise-distance labelling joins the same points as a k-d tree's pairs within the
    radius fed to a graph's connected components, on clustered random points."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    from litebot.estimate import _components

    rng = np.random.default_rng(4)
    p = np.concatenate([c + 0.01 * rng.standard_normal((n, 2)) for c, n in
                        [((0, 0), 120), ((0.05, 0.0), 80), ((0.2, 0.1), 60), ((0.3, -0.2), 3)]])
    n, label = _components(p, 0.012)
    pairs = cKDTree(p).query_pairs(0.012, output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(p), len(p)))
    n_ref, ref = connected_components(graph, directed=False)
    assert n == n_ref > 3
    same = label[:, None] == label[None, :]
    assert np.array_equal(same, ref[:, None] == ref[None, :])


def test_cells_are_joined_and_numbered_as_on_the_whole_image():
    """:func:`_join_cells` dilates and labels only the occupied cells' box (grown by the
    disc): the same labels, numbered alike, as OpenCV's dilation and labelling of the whole
    grid, on random blobs and specks of grids up to 1024 cells a side."""
    import cv2

    from litebot.estimate import _bounds, _join_cells

    rng = np.random.default_rng(5)
    for trial in range(300):
        h, w = rng.integers(8, 1024 if trial % 3 == 0 else 200, size=2)
        coarse = np.zeros((h, w), np.uint8)
        for _ in range(rng.integers(0, 12)):
            y, x = rng.integers(0, h), rng.integers(0, w)
            coarse[y:y + rng.integers(1, 60), x:x + rng.integers(1, 60)] = 1
        coarse[rng.random((h, w)) < rng.choice([0.0, 0.001])] = 1
        r = int(rng.integers(1, 10))
        disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
        whole = cv2.connectedComponents(cv2.dilate(coarse, disc), connectivity=8)[1]
        assert np.array_equal(_join_cells(coarse, r, _bounds(coarse > 0)), whole), trial
