"""The alignment loops (thesis 3.9, Algorithm 2) on the simulator, through the Robot protocol."""

import time

import numpy as np
import pytest

from litebot.align import AlignConfig, AlignmentFailed, align, clipped_step
from litebot.demo import load
from litebot.estimate import EstimateConfig, prepare_demo
from litebot.scenes import parse_trial

pi = np.pi


def _world(name, xy, yaw, size=512):
    from litebot.sim import World

    z = 0.455 if name == "domino" else 0.45
    objects = [] if name is None else [
        {"name": name, "position": [xy[0], xy[1], z], "euler": [0, 0, yaw]}]
    trial = parse_trial({"id": "align-test", "task": name or "mug", "objects": objects or [
        {"name": "mug", "position": [0.5, 0.6, 0.45], "euler": [0, 0, 0]}]})  # far off the table view
    return World.from_trial(trial, image_size=size)


def test_clipped_step_limits_translation_and_rotation():
    X0 = np.eye(4)
    X1 = np.eye(4)
    X1[:3, 3] = [0.3, 0, 0]
    c, s = np.cos(1.2), np.sin(1.2)
    X1[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    X = clipped_step(X0, X1, 0.1, 90.0)
    np.testing.assert_allclose(X[:3, 3], [0.1, 0, 0], atol=1e-9)
    np.testing.assert_allclose(np.arctan2(X[1, 0], X[0, 0]), 0.4, atol=1e-9)
    np.testing.assert_allclose(clipped_step(X0, X1, 1.0, 180.0), X1, atol=1e-12)


def test_closed_loop_converges_on_the_mug_of_table_4_1():
    demo = load("data/demos/mug")
    with _world("mug", [0.5, 0.0], -pi / 6) as world:
        world.move_to(demo.context.X_WE, teleport=True)
        res = align(world, demo)
        X_true = world.object_pose("mug")
    assert res.converged, res.reason
    assert res.iterations[-1].error_mm < 2.0
    assert 2 <= len(res.iterations) <= 4
    # the offset carries the demo object's origin onto the live one's
    p_demo = np.array([0.5, -0.05, 0.45])
    moved = res.offset[:3, :3] @ p_demo + res.offset[:3, 3]
    assert np.linalg.norm(moved[:2] - X_true[:2, 3]) < 0.005
    assert res.align_seconds < 20
    it = res.iterations[0]
    assert it.counts["keypoints_live"] > 0 and "capture" in it.seconds and it.step.shape == (4, 4)
    assert res.to_json()["iterations"][0]["index"] == 0
    # the error reuses the estimate's live foreground: the figure it would compute itself
    from litebot.align import _demo_points, view_error_mm
    last = res.iterations[-1]
    assert last.estimate.foreground is not None
    features = prepare_demo(demo.context, EstimateConfig())
    p = _demo_points(last.estimate, features, None, AlignConfig().error_points)
    assert view_error_mm(p, demo.context.X_WC, last.live) == last.error_mm


def test_thesis_loop_ends_after_one_pass():
    from litebot.estimate import THESIS

    demo = load("data/demos/mug")
    with _world("mug", [0.5, 0.0], -pi / 6) as world:
        world.move_to(demo.context.X_WE, teleport=True)
        res = align(world, demo, AlignConfig(loop="thesis", threshold_mm=200.0), THESIS)
    assert res.converged and len(res.iterations) == 1, res.reason
    assert "world-frame" in res.reason


def test_empty_table_raises_after_the_bounded_search():
    demo = load("data/demos/mug")
    with _world(None, None, None, size=256) as world:
        world.move_to(demo.context.X_WE, teleport=True)
        t0 = time.perf_counter()
        with pytest.raises(AlignmentFailed) as err:
            align(world, demo, AlignConfig(move_steps=20))
        assert time.perf_counter() - t0 < 30
    tried = err.value.tried
    assert len(tried) == 1 + len(AlignConfig().search_offsets)
    assert "higher" in str(err.value) and "no foreground" in str(err.value)


class _Arm:
    """A fake arm: records moves; its reachability query refuses poses with x beyond ``x_max``."""

    def __init__(self, x_max):
        self.X, self.x_max, self.moves = np.eye(4), x_max, []

    def ee_pose(self):
        return self.X.copy()

    def move_to(self, X_WE, steps=None):
        assert X_WE[0, 3] <= self.x_max, "an unreachable step was commanded"
        self.moves.append(X_WE[0, 3])
        self.X = np.array(X_WE, dtype=float)

    def check_reach(self, X_WE, q_start=None):
        from litebot.robot import Reach
        ok = X_WE[0, 3] <= self.x_max
        return Reach(ok, 0.0 if ok else X_WE[0, 3] - self.x_max, 0.0)


def test_a_step_the_reach_query_refuses_is_halved_not_commanded():
    from litebot.align import _move_or_halve

    X_here, X_next = np.eye(4), np.eye(4)
    X_next[0, 3] = 0.4
    arm = _Arm(x_max=0.15)  # 0.4 and 0.2 refused, 0.1 reachable
    X, why = _move_or_halve(arm, X_here, X_next, AlignConfig(), {})
    assert why == "" and X[0, 3] == pytest.approx(0.1) and arm.moves == [pytest.approx(0.1)]
    arm = _Arm(x_max=0.01)  # every half refused: nothing commanded, and it says why
    X, why = _move_or_halve(arm, X_here, X_next, AlignConfig(), {})
    assert arm.moves == [] and np.array_equal(X, X_here)
    assert why.startswith("unreachable: end-effector pose at [0.1, 0.0, 0.0] m") and "mm" in why


def test_a_small_view_error_does_not_stop_the_loop_while_the_estimate_says_move(monkeypatch):
    """A domino line a period off looks like the demonstration's view: the closed loop stops
    on the view error only when the estimate, too, asks for less than ``settled_m``."""
    from types import SimpleNamespace

    import litebot.align as A

    demo_X_WE = np.eye(4)
    demo = SimpleNamespace(context=SimpleNamespace(X_WE=demo_X_WE, X_WC=np.eye(4)))
    features = SimpleNamespace(cloud=SimpleNamespace(p_W=np.zeros((10, 3))))
    object_x = 0.04  # where the object truly is: 4 cm along x

    class Estimate(SimpleNamespace):
        def __bool__(self):
            return True

    def estimate(obs_demo, live, config, features, prior=None):
        X = np.eye(4)
        X[0, 3] = object_x - live.X_WE[0, 3]  # the motion still to make, from where the arm is
        X = X @ live.X_WE  # ... as a motion of the demonstration scene
        return Estimate(X_motion=X, counts={}, seconds={}, decided="icp", foreground=None,
                        matches=None, alignment=None)

    arm = _Arm(x_max=1.0)
    arm.capture = lambda: SimpleNamespace(X_WE=arm.ee_pose())
    monkeypatch.setattr(A, "_estimate", estimate)
    monkeypatch.setattr(A, "view_error_mm", lambda *a, **k: 0.5)  # always "looks aligned"
    result = A.align(arm, demo, AlignConfig(), EstimateConfig(), features)
    assert result.converged and arm.moves == [pytest.approx(object_x)]
    assert result.X_WE_final[0, 3] == pytest.approx(object_x)
    arm = _Arm(x_max=1.0)
    arm.capture = lambda: SimpleNamespace(X_WE=arm.ee_pose())
    result = A.align(arm, demo, AlignConfig(settled_m=np.inf), EstimateConfig(), features)
    assert result.converged and arm.moves == []  # the old rule: stopped where it started


def test_a_symmetric_lego_keeps_one_yaw_through_the_loop():
    """A lego moved 5 cm and turned -62 deg (a scene of our own): its studs fit every 90
    degrees, and without a prior the estimate's yaw flips between them capture by capture: the
    arm, already aligned (view error 0.0 mm), is asked to turn by some 45 degrees and back
    (once it never settled in eight iterations; since ICP's 10 um tolerance it settles in four).
    Preferring the yaw the arm has already made (among the ICP fan's equal fits, and the
    symmetric twin nearer it, ``twin_deg``), the loop turns once and converges in two or three,
    and the lego is picked up."""
    from dataclasses import replace

    from litebot import LiteBot, load_corpus, preset
    from litebot.rotations import matrix_angle_between

    corpus = load_corpus("data/demos")
    runs = {}
    for label, prefer, twin in (("off", 0.0, 0.0), ("on", EstimateConfig().prefer_prior_m,
                                                       EstimateConfig().twin_deg)):
        config = preset("default")
        config = config.replace(estimate=replace(config.estimate, prefer_prior_m=prefer,
                                                 twin_deg=twin))
        with _world("lego", (0.593, -0.04), -1.09) as world:
            result = LiteBot(corpus, config).run(world, demo="lego")
            later_turns = [np.degrees(matrix_angle_between(it.step[:3, :3], np.eye(3)))
                           for it in result.align.iterations[1:]]
            runs[label] = (result.align.converged, len(result.align.iterations),
                           bool(world.check("lego")), max(later_turns, default=0.0))
    assert runs["off"][3] > 30.0 and runs["off"][1] > runs["on"][1], runs
    assert runs["on"][0] and runs["on"][1] <= 3 and runs["on"][2] and runs["on"][3] < 5.0, runs


def test_noisy_depth_stops_the_loop_where_estimate_and_view_agree(monkeypatch):
    """With noisy depth the view error's floor sits near the threshold: the loop stops when the
    estimate asks for no step and the error is within ``still_factor`` of the threshold, and
    not when the error is beyond it."""
    from types import SimpleNamespace

    import litebot.align as A

    demo = SimpleNamespace(context=SimpleNamespace(X_WE=np.eye(4), X_WC=np.eye(4)))
    features = SimpleNamespace(cloud=SimpleNamespace(p_W=np.zeros((10, 3))))

    class Estimate(SimpleNamespace):
        def __bool__(self):
            return True

    def stay(obs_demo, live, config, features, prior=None):  # "you are there"
        return Estimate(X_motion=live.X_WE.copy(), counts={}, seconds={}, decided="icp",
                        foreground=None, matches=None, alignment=None)

    monkeypatch.setattr(A, "_estimate", stay)
    for view_mm, converged, captures in ((4.0, True, 1), (7.0, False, 3)):
        monkeypatch.setattr(A, "view_error_mm", lambda *a, **k: view_mm)
        arm = _Arm(x_max=1.0)
        arm.capture = lambda: SimpleNamespace(X_WE=arm.ee_pose())
        result = A.align(arm, demo, AlignConfig(max_iterations=3), EstimateConfig(), features)
        assert result.converged is converged and len(result.iterations) == captures
        assert not converged or "asking for under 2 mm" in result.reason


def test_an_error_growing_on_the_way_through_a_half_turn_is_not_divergence(monkeypatch):
    """The mug's handle found on the other side asks for a half turn, which ``max_step_deg``
    cuts in two: the view error grows while the arm is on its way (blind to the handle, it was
    small at the wrong yaw). Only growth after full steps stops the loop as diverged."""
    from types import SimpleNamespace

    import litebot.align as A
    from litebot.rotations import axis_angle_to_quat, quat_to_matrix

    demo = SimpleNamespace(context=SimpleNamespace(X_WE=np.eye(4), X_WC=np.eye(4)))
    features = SimpleNamespace(cloud=SimpleNamespace(p_W=np.zeros((10, 3))))
    X_goal = np.eye(4)
    X_goal[:3, :3] = quat_to_matrix(axis_angle_to_quat([0.0, 0.0, 1.0], np.radians(170.0)))

    class Estimate(SimpleNamespace):
        def __bool__(self):
            return True

    def estimate(obs_demo, live, config, features, prior=None):
        return Estimate(X_motion=X_goal.copy(), counts={}, seconds={}, decided="turned",
                        foreground=None, matches=None, alignment=None)

    errors = iter([10.0, 14.0, 28.0, 0.5])  # the last after the second half of the turn

    arm = _Arm(x_max=1.0)
    arm.capture = lambda: SimpleNamespace(X_WE=arm.ee_pose())
    monkeypatch.setattr(A, "_estimate", estimate)
    monkeypatch.setattr(A, "view_error_mm", lambda *a, **k: next(errors))
    result = A.align(arm, demo, AlignConfig(max_step_deg=60.0), EstimateConfig(), features)
    assert result.converged, result.reason
    assert np.allclose(result.X_WE_final, X_goal)


# -- the closed loop's branches on a fake arm, the estimate scripted (no simulator) -------------

class _Robot:
    """A fake arm without a reachability query: records every pose commanded; its captures
    carry only the pose they were taken at; ``move_to`` refuses (raises MoveRefused, without
    moving) poses with x beyond ``x_max``."""

    def __init__(self, x_max=np.inf):
        self.X, self.x_max, self.moves = np.eye(4), x_max, []

    def ee_pose(self):
        return self.X.copy()

    def capture(self):
        from types import SimpleNamespace
        return SimpleNamespace(X_WE=self.X.copy())

    def move_to(self, X_WE, steps=None):
        from litebot.robot import MoveRefused
        if X_WE[0, 3] > self.x_max + 1e-12:
            raise MoveRefused(f"x = {X_WE[0, 3]:.3f} m is beyond {self.x_max} m")
        self.moves.append(np.array(X_WE, dtype=float))
        self.X = np.array(X_WE, dtype=float)


def _script(monkeypatch, estimates, errors_mm):
    """Replace the estimate by ``estimates(live) -> X_motion or str`` (a str: no estimate, its
    message) and the view error by the values of ``errors_mm`` in turn; returns the
    demonstration (its start pose the identity) and its features (ten points at the origin)."""
    from types import SimpleNamespace

    import litebot.align as A

    class Estimate(SimpleNamespace):
        def __bool__(self):
            return not self.message

    def estimate(obs_demo, live, config, features, prior=None):
        got = estimates(live)
        failed = isinstance(got, str)
        return Estimate(X_motion=np.eye(4) if failed else got, message=got if failed else "",
                        counts={}, seconds={}, decided="" if failed else "icp", foreground=None,
                        matches=None, alignment=None)

    errors = iter(errors_mm)
    monkeypatch.setattr(A, "_estimate", estimate)
    monkeypatch.setattr(A, "view_error_mm", lambda *a, **k: next(errors))
    demo = SimpleNamespace(context=SimpleNamespace(X_WE=np.eye(4), X_WC=np.eye(4)))
    return demo, SimpleNamespace(cloud=SimpleNamespace(p_W=np.zeros((10, 3))))


def _ahead(dx):
    """Estimates asking the arm, wherever it is, for a step of ``dx`` metres along x."""
    def estimates(live):
        X = np.array(live.X_WE, dtype=float)
        X[0, 3] += dx
        return X
    return estimates


def test_a_diverging_loop_returns_to_the_best_pose(monkeypatch):
    """The error grows twice in a row after full steps: the loop stops, unconverged, and the
    arm goes back to where it measured the least (the second capture, 1 cm along)."""
    demo, features = _script(monkeypatch, _ahead(0.01), [5.0, 3.0, 4.0, 6.0])
    arm = _Robot()
    result = align(arm, demo, AlignConfig(), EstimateConfig(), features)
    assert not result.converged and len(result.iterations) == 4
    assert result.reason == ("diverged: error grew twice in a row (3.0, 4.0, 6.0 mm); back to the "
                             "best pose (iteration 1)")
    assert [X[0, 3] for X in arm.moves] == pytest.approx([0.01, 0.02, 0.03, 0.04, 0.01])
    np.testing.assert_allclose(result.X_WE_final, result.iterations[1].X_WE)
    assert result.offset[0, 3] == pytest.approx(0.01)


def test_the_iteration_cap_ends_at_the_best_pose_measured(monkeypatch):
    """Out of iterations without converging, the arm takes no step after the last capture and
    goes back to the best pose measured, when that was an earlier one."""
    demo, features = _script(monkeypatch, _ahead(0.01), [5.0, 3.0, 4.0])
    arm = _Robot()
    result = align(arm, demo, AlignConfig(max_iterations=3), EstimateConfig(), features)
    assert not result.converged
    assert result.reason == "3 iterations without reaching the threshold; back to the best pose (iteration 1)"
    assert [X[0, 3] for X in arm.moves] == pytest.approx([0.01, 0.02, 0.01])
    np.testing.assert_allclose(result.iterations[-1].step, np.eye(4))
    assert result.X_WE_final[0, 3] == pytest.approx(0.01)
    # the last capture the best: the arm stays there
    demo, features = _script(monkeypatch, _ahead(0.01), [5.0, 4.0, 3.0])
    arm = _Robot()
    result = align(arm, demo, AlignConfig(max_iterations=3), EstimateConfig(), features)
    assert result.reason == "3 iterations without reaching the threshold"
    assert [X[0, 3] for X in arm.moves] == pytest.approx([0.01, 0.02])


def test_a_refused_move_back_to_the_best_pose_ends_the_loop_where_it_is(monkeypatch):
    """A real arm's driver may refuse the move back (MoveRefused): the loop says so and ends,
    instead of the error escaping align."""

    class Jams(_Robot):
        def move_to(self, X_WE, steps=None):
            from litebot.robot import MoveRefused
            if len(self.moves) == 2:  # the two steps went; the way back does not
                raise MoveRefused("a joint is at its limit")
            super().move_to(X_WE, steps)

    demo, features = _script(monkeypatch, _ahead(0.01), [5.0, 3.0, 4.0])
    arm = Jams()
    result = align(arm, demo, AlignConfig(max_iterations=3), EstimateConfig(), features)
    assert not result.converged
    assert result.reason == ("3 iterations without reaching the threshold; the move back to the best "
                             "pose (iteration 1) was refused (MoveRefused: a joint is at its limit), "
                             "so the arm stays at the last one")
    assert result.X_WE_final[0, 3] == pytest.approx(0.02)


def test_the_object_lost_after_the_search_found_it_fails_naming_the_iteration(monkeypatch):
    """Nothing at the first capture: the search returns to the start pose and finds the object
    there; lost again on the next capture, the loop does not search again but raises."""
    answers = iter(["live capture: no foreground (nothing stands above the table)", None,
                    "live capture: no foreground (the object left the view)"])

    def estimates(live):
        got = next(answers)
        return _ahead(0.01)(live) if got is None else got

    demo, features = _script(monkeypatch, estimates, [5.0])
    arm = _Robot()
    with pytest.raises(AlignmentFailed, match=r"^lost the object at iteration 1: live capture: "
                                              r"no foreground \(the object left the view\)$") as err:
        align(arm, demo, AlignConfig(), EstimateConfig(), features)
    assert err.value.tried == [([0.0, 0.0, 0.0], "estimate found")]  # the start pose, once
    assert [X[0, 3] for X in arm.moves] == pytest.approx([0.0, 0.01])  # back to start, one step


def test_a_step_the_arm_refuses_is_halved_and_one_refused_at_every_half_stops_the_loop(monkeypatch):
    """A robot without a reachability query refuses the move itself (MoveRefused): the step of
    8 cm is tried at 4 cm and then 2 cm, which it takes; refused at every half, the arm stays
    and the loop stops saying why."""
    demo, features = _script(monkeypatch, _ahead(0.08), [5.0, 1.0])
    arm = _Robot(x_max=0.025)
    result = align(arm, demo, AlignConfig(max_iterations=2, settled_m=np.inf), EstimateConfig(),
                   features)
    assert [X[0, 3] for X in arm.moves] == pytest.approx([0.02])  # 0.08 and 0.04 never reached it
    assert result.iterations[0].step[0, 3] == pytest.approx(0.02)
    assert result.converged and result.X_WE_final[0, 3] == pytest.approx(0.02)
    demo, features = _script(monkeypatch, _ahead(0.08), [5.0])
    arm = _Robot(x_max=0.005)  # 0.08, 0.04, 0.02: all refused
    result = align(arm, demo, AlignConfig(), EstimateConfig(), features)
    assert arm.moves == [] and not result.converged and len(result.iterations) == 1
    assert result.reason == ("stopped at iteration 0: the step was refused (MoveRefused: "
                             "x = 0.020 m is beyond 0.005 m)")
    np.testing.assert_allclose(result.iterations[0].step, np.eye(4))


def test_the_closed_loop_keeps_only_the_turn_about_the_vertical(monkeypatch):
    """An estimate that turns the object 20 degrees about the vertical and tilts it 5 about x
    (about its centroid c), and moves it 3 cm: with ``planar`` the arm turns 20 degrees about the
    vertical through c and follows c, its camera axis as upright as the demonstration's; without,
    it tilts by the 5 degrees too."""
    from types import SimpleNamespace

    from scipy.spatial.transform import Rotation

    c = np.array([0.5, 0.0, 0.02])
    R = (Rotation.from_euler("z", 20, degrees=True) * Rotation.from_euler("x", 5, degrees=True)).as_matrix()
    X_motion = np.eye(4)
    X_motion[:3, :3] = R
    X_motion[:3, 3] = c - R @ c + [0.03, 0.01, 0.0]
    X_WE_demo = np.eye(4)
    X_WE_demo[:3, :3] = np.diag([1.0, -1.0, -1.0])  # looking down
    X_WE_demo[:3, 3] = [0.45, 0.0, 0.5]
    for planar in (True, False):
        demo, _ = _script(monkeypatch, lambda live: X_motion, [10.0, 1.0])
        demo.context.X_WE = X_WE_demo
        features = SimpleNamespace(cloud=SimpleNamespace(p_W=c + np.zeros((10, 3))))
        arm = _Robot()
        arm.X = X_WE_demo.copy()
        align(arm, demo, AlignConfig(max_iterations=2, planar=planar), EstimateConfig(), features)
        X = arm.moves[0]
        Rz = Rotation.from_euler("z", 20, degrees=True).as_matrix()
        if planar:
            np.testing.assert_allclose(X[:3, :3], Rz @ X_WE_demo[:3, :3], atol=1e-9)
            np.testing.assert_allclose(X[:3, 3], Rz @ (X_WE_demo[:3, 3] - c) + c + [0.03, 0.01, 0.0],
                                       atol=1e-9)
        else:
            np.testing.assert_allclose(X, X_motion @ X_WE_demo, atol=1e-9)
            tilt = np.degrees(np.arccos(np.clip(-X[2, 2], -1.0, 1.0)))  # the camera axis off vertical
            assert tilt == pytest.approx(5.0)


@pytest.mark.parametrize("miss", [False, True])
def test_windowed_captures_after_a_step_and_a_retake_when_the_window_misses(miss, monkeypatch):
    """With ``window_margin`` the captures after a step are rectangles around where the object
    should appear; one that misses it (planted here: a corner of the image) is taken again
    whole, and the loop converges all the same."""
    import litebot.align as align_module
    from litebot import load_corpus

    if miss:
        monkeypatch.setattr(align_module, "next_window", lambda *a, **k: (0, 64, 0, 64))
    demo = load_corpus("data/demos")["mug"]
    with _world("mug", (0.53, 0.04), 0.4) as world:
        result = align(world, demo, AlignConfig(window_margin=0.1))
    its = result.iterations
    assert result.converged and len(its) >= 2
    assert its[0].window is None
    h, w = demo.context.depth.shape
    for it in its[1:]:
        # a capture is a rectangle, or was taken again whole when the estimate on the
        # rectangle failed or cut the object (the planted miss: every time)
        assert (it.window is None) == ("retake" in it.seconds) and (it.window is None) >= miss
        if it.window is not None:
            r0, r1, c0, c1 = it.window
            assert (r1 - r0) * (c1 - c0) < 0.6 * h * w
            assert it.to_json()["window"] == list(it.window)
    assert miss or its[-1].window is not None  # the converged capture was a rectangle
