"""LiteBot end to end: presets, bad input, and one full default run checked by the simulator."""

import json
from dataclasses import replace

import numpy as np
import pytest

from litebot.bot import (PRESETS, Config, ConfigError, CorpusError, CorpusMismatchWarning, LiteBot,
                         preset)
from litebot.demo import load_corpus


@pytest.fixture(scope="module")
def corpus():
    return load_corpus("data/demos")


def test_presets():
    assert set(PRESETS) == {"thesis", "default"}
    t, d = preset("thesis"), preset("default")
    assert (t.image_size, t.renderer, t.transfer, t.align.loop, t.align.threshold_mm) == (
        1024, "tiny", "paper", "thesis", 200.0)
    assert t.estimate.features["nfeatures"] == 10000 and t.estimate.use_outlier_filter
    assert t.estimate.gms["implementation"] == "opencv"  # the thesis's matchGMS; ours is the same
    assert t.retrieval in ("dino", "fixed")
    assert (d.image_size, d.renderer, d.transfer, d.align.loop, d.retrieval) == (
        512, "auto", "rigid", "closed", "classical")
    # only the sim-only segmentation filter reads the simulator's label maps
    assert not d.needs_segmentation and not t.needs_segmentation
    assert d.replace(estimate=replace(d.estimate, segmentation="sim")).needs_segmentation
    with pytest.raises(ConfigError, match="choose one of"):
        preset("fastest")
    with pytest.raises(ConfigError):
        Config(transfer="affine")


def test_bad_corpora(corpus):
    with pytest.raises(CorpusError, match="no demonstrations"):
        LiteBot([], Config())
    with pytest.raises(CorpusError, match="image size"):
        LiteBot(corpus, Config(image_size=1024))
    with pytest.warns(CorpusMismatchWarning):
        LiteBot(corpus, Config(image_size=1024, on_mismatch="warn"))
    with pytest.raises(ConfigError, match="fixed_demo"):
        LiteBot(corpus, Config(retrieval="fixed")).choose(None)


def test_full_default_run_succeeds(corpus):
    from litebot.scenes import DEFAULT_TRIAL
    from litebot.sim import World
    from litebot.sim.tasks import check

    bot = LiteBot(corpus, preset("default"))
    with World.from_trial(DEFAULT_TRIAL, image_size=512) as world:
        result = bot.run(world)
        outcome = check(world, DEFAULT_TRIAL.task)
    assert result.status == "executed", result.message
    assert result.demo == "mug" and result.ranking.best == "mug"
    assert result.align.converged and result.align.iterations[-1].error_mm < 2.0
    assert outcome.success, outcome.message
    data = json.loads(json.dumps(result.to_json()))
    assert data["demo"] == "mug" and data["status"] == "executed"
    assert len(data["trajectory"]) == len(corpus["mug"].keyframes)
    assert data["timings"]["align_seconds"] > 0 and data["align"]["iterations"][0]["counts"]
    np.testing.assert_allclose(data["offset"], result.offset, atol=1e-6)


def test_empty_table_is_reported_not_raised(corpus):
    from litebot.align import AlignConfig
    from litebot.scenes import parse_trial
    from litebot.sim import World

    trial = parse_trial({"id": "empty", "task": "mug", "objects": [
        {"name": "mug", "position": [0.5, 0.6, 0.45], "euler": [0, 0, 0]}]})
    cfg = preset("default").replace(image_size=256, on_mismatch="warn",
                                    align=AlignConfig(move_steps=20))
    with pytest.warns(CorpusMismatchWarning):
        bot = LiteBot(corpus, cfg)
    with World.from_trial(trial, image_size=256) as world:
        result = bot.run(world, demo="mug")
    assert result.status == "align_failed" and not result
    assert "search poses" in result.message
    json.dumps(result.to_json())


def test_domino_line_of_table_4_1_topples(corpus):
    """The line of identical dominoes is a repeating pattern: a fit slid by one domino (4 cm)
    looks as good to ICP and to a one-sided view error, and then the push starts behind the
    second domino. The free-space check must keep the first domino where it is."""
    from litebot.scenes import load_suite
    from litebot.sim import World
    from litebot.sim.tasks import check

    trial = load_suite("data/suites/thesis.json")["domino-1"]
    bot = LiteBot(corpus, preset("default"))
    with World.from_trial(trial, image_size=512) as world:
        result = bot.run(world)
        outcome = check(world, trial.task)
    assert result.status == "executed", result.message
    assert result.demo == "domino" and result.align.converged, result.align.reason
    assert outcome.success, outcome.message


# -- reachability before motion (issue 12, item 3), on fake robots ------------------------------

class FakeArm:
    """Records every command; ``refuse`` holds positions its reachability query refuses."""

    def __init__(self, refuse=(), query=True):
        self.X = np.eye(4)
        self.moves, self.asked, self.gripper = [], [], []
        self.refuse = [np.asarray(p, dtype=float) for p in refuse]
        if not query:
            self.check_reach = None  # a driver without the query

    def capture(self):
        raise AssertionError("no capture expected")

    def ee_pose(self):
        return self.X.copy()

    def move_to(self, X_WE, steps=None):
        self.moves.append(np.array(X_WE, dtype=float))
        self.X = np.array(X_WE, dtype=float)

    def open_gripper(self):
        self.gripper.append("open")

    def close_gripper(self):
        self.gripper.append("close")

    def check_reach(self, X_WE, q_start=None):
        from litebot.robot import Reach
        self.asked.append((np.array(X_WE), q_start))
        bad = any(np.linalg.norm(X_WE[:3, 3] - p) < 1e-6 for p in self.refuse)
        return Reach(not bad, 0.1489 if bad else 0.0, 0.0341 if bad else 0.0, joints=len(self.asked))


def _aligned_in_place(monkeypatch):
    """LiteBot's alignment replaced by one that stays where it starts (offset: identity)."""
    import litebot.bot as bot_module
    from litebot.align import AlignResult

    def fake_align(robot, demo, *args, **kwargs):
        X = np.asarray(demo.context.X_WE, dtype=float)
        return AlignResult("closed", [], np.eye(4), X, X, True, "fake: aligned in place", 0.0)

    monkeypatch.setattr(bot_module, "align", fake_align)
    monkeypatch.setattr(bot_module, "prepare_demo", lambda *a, **k: None)


def test_an_unreachable_keyframe_ends_the_run_before_anything_moves(corpus, monkeypatch):
    from litebot.demo import keyframes_to_poses

    _aligned_in_place(monkeypatch)
    poses, _ = keyframes_to_poses(corpus["mug"].keyframes)
    assert len(poses) >= 3
    arm = FakeArm(refuse=[poses[3][:3, 3]])  # the lift, the last keyframe
    result = LiteBot(corpus, preset("default")).run(arm, demo="mug")
    assert result.status == "unreachable" and not result
    assert "keyframe 3 at [0.5, 0.025, 0.63] m" in result.message
    assert "148.9 mm, 1.95 deg" in result.message
    assert result.reach.keyframe == 3 and result.reach.checked == 4 and result.execution is None
    # only the move to the demonstration's start pose was commanded: no keyframe, no gripper
    assert len(arm.moves) == 1 and arm.gripper == []
    np.testing.assert_allclose(arm.moves[0], corpus["mug"].context.X_WE)
    # each keyframe was checked from the joints the query found for the one before
    assert [q for _, q in arm.asked] == [None, 1, 2, 3]
    data = json.loads(json.dumps(result.to_json()))
    assert data["status"] == "unreachable" and data["reach"]["keyframe"] == 3


def test_reachable_keyframes_are_executed_and_a_robot_without_the_query_runs_as_before(corpus, monkeypatch):
    _aligned_in_place(monkeypatch)
    k = len(corpus["mug"].keyframes)
    for arm in (FakeArm(), FakeArm(query=False)):
        result = LiteBot(corpus, preset("default")).run(arm, demo="mug")
        assert result.status == "executed", result.message
        assert result.execution.keyframes_done == k and len(arm.moves) == 1 + k
        assert result.reach and result.reach.known == (arm.check_reach is not None)


def test_a_refused_move_while_executing_is_execute_failed(corpus, monkeypatch):
    from litebot.robot import MoveRefused

    class Refuses(FakeArm):
        def move_to(self, X_WE, steps=None):
            if steps is not None:  # the keyframes', not the start pose's
                raise MoveRefused("the driver says no")
            super().move_to(X_WE, steps)

    _aligned_in_place(monkeypatch)
    result = LiteBot(corpus, preset("default")).run(Refuses(query=False), demo="mug")
    assert result.status == "execute_failed" and "keyframe 0: MoveRefused" in result.message


def test_a_keyframe_refused_on_the_way_stops_the_execution_there(corpus, monkeypatch):
    """The reachability query passed every keyframe, but the arm refuses the lift (keyframe 3)
    on the way: what came before it was executed (the approach, the descent, the grasp, each
    reached), nothing after; the run is ``execute_failed``, falsy, and says which and why."""
    from litebot.demo import keyframes_to_poses
    from litebot.robot import MoveRefused

    poses, gripper = keyframes_to_poses(corpus["mug"].keyframes)
    assert len(poses) == 4 and list(gripper) == [0, 0, 1, 1]

    class RefusesTheLift(FakeArm):
        def move_to(self, X_WE, steps=None):
            if np.allclose(X_WE, poses[3]):
                raise MoveRefused("joint 4 at its limit")
            super().move_to(X_WE, steps)

    _aligned_in_place(monkeypatch)
    arm = RefusesTheLift()
    result = LiteBot(corpus, preset("default")).run(arm, demo="mug")
    assert result.status == "execute_failed" and not result
    assert result.reach and result.reach.checked == 4  # the query had passed them all
    assert result.message.endswith("keyframe 3: MoveRefused: joint 4 at its limit")
    ex = result.execution
    assert not ex.executed and ex.keyframes_done == 3 and ex.error in result.message
    assert ex.reached_errors_m == pytest.approx([0.0, 0.0, 0.0])
    # the start pose, then keyframes 0-2 (the offset is the identity); opened, then closed
    np.testing.assert_allclose(np.array(arm.moves), np.array([corpus["mug"].context.X_WE, *poses[:3]]),
                               atol=1e-9)
    assert arm.gripper == ["open", "close"]
    data = json.loads(json.dumps(result.to_json()))
    assert data["status"] == "execute_failed" and data["execution"]["keyframes_done"] == 3


def test_task_narrows_the_choice(corpus, monkeypatch):
    import dataclasses

    import litebot.retrieval

    bot = LiteBot(corpus, preset("default"))
    assert not bot.needs_look(task="mug") and bot.needs_look()
    ranking = bot.choose(None, task="mug")  # the only mug demonstration: no look capture needed
    assert ranking.best == "mug" and "only demonstration of task 'mug'" in ranking.message
    with pytest.raises(ConfigError, match=r"no demonstration of task 'teapot'.*'mug'"):
        bot.choose(None, task="teapot")
    with pytest.raises(ConfigError, match="shows task 'lego'"):
        bot.choose(None, demo="lego", task="mug")
    # two demonstrations of one task: retrieval ranks those two only
    two = dataclasses.replace(corpus, demos=tuple(corpus.demos) + (
        dataclasses.replace(corpus["mug"], name="mug-again"),))
    seen = {}

    def fake_retrieve(sub, live, method, **kw):
        seen["names"] = sorted(d.name for d in sub)
        return "ranked"

    monkeypatch.setattr(litebot.retrieval, "retrieve", fake_retrieve)
    bot2 = LiteBot(two, preset("default"))
    assert bot2.needs_look(task="mug")
    assert bot2.choose("live", task="mug") == "ranked" and seen["names"] == ["mug", "mug-again"]


def test_run_with_a_task_takes_no_look_capture(corpus, monkeypatch):
    _aligned_in_place(monkeypatch)
    arm = FakeArm()  # its capture raises
    result = LiteBot(corpus, preset("default")).run(arm, task="lego")
    assert result.status == "executed" and result.demo == "lego" and result.look is None


def test_keyframes_out_of_the_simulated_arms_reach_are_refused_without_moving(corpus):
    from litebot.bot import check_keyframes
    from litebot.sim import World

    kf = np.array(corpus["mug"].keyframes)
    with World(image_size=32, renderer="tiny") as world:
        world.move_to(corpus["mug"].context.X_WE, teleport=True)
        q = world.robot.joints()
        assert check_keyframes(world, kf)  # the demonstration's own keyframes are in reach
        far = kf.copy()
        far[2:, 0] += 0.45  # from the grasp on, 0.95 m out: past the Panda's ~0.85 m
        check = check_keyframes(world, far)
        np.testing.assert_allclose(world.robot.joints(), q, atol=1e-9)
    assert not check and check.keyframe == 2 and check.known
    assert "keyframe 2 at [0.95, 0.025, 0.48] m is out of reach" in check.message


def test_second_looks_visit_the_leaders_start_poses_the_leaders_last(corpus, monkeypatch):
    """The run looks, then visits the runner-up's start pose and the leader's, capturing at
    each, before the alignment starts from the leader's; a start pose the arm refuses is left
    out, and the thesis preset (whose retrieval is its own) makes no second look."""
    import litebot.retrieval
    from litebot.robot import MoveRefused

    class Looks(FakeArm):
        def __init__(self, refuse_start=None, **kw):
            super().__init__(**kw)
            self.captures, self.refuse_start = [], refuse_start

        def move_to(self, X_WE, steps=None):
            if self.refuse_start is not None and np.allclose(X_WE, self.refuse_start):
                raise MoveRefused("not there")
            super().move_to(X_WE, steps)

        def capture(self):
            self.captures.append(self.X.copy())
            return "capture"

    _aligned_in_place(monkeypatch)
    first = litebot.retrieval.Ranking("classical", ("lego", "mug", "ball"), np.array([0.5, 0.4, 0.1]), {})
    monkeypatch.setattr(litebot.retrieval, "retrieve", lambda *a, **k: first)
    got = {}

    def fake_confirm(corpus_, ranking, views):
        got["views"] = sorted(views)
        return litebot.retrieval.Ranking("classical", ("mug", "lego", "ball"), np.array([0.9, 0.2, 0.1]), {})

    monkeypatch.setattr(litebot.retrieval, "confirm", fake_confirm)
    bot = LiteBot(corpus, preset("default"))
    arm = Looks()
    result = bot.run(arm)
    starts = [corpus[n].context.X_WE for n in ("mug", "lego")]  # runner-up first, leader last
    np.testing.assert_allclose(np.array(arm.captures[1:]), np.array(starts))
    assert got["views"] == ["lego", "mug"] and result.demo == "mug" and "confirm" in result.timings
    np.testing.assert_allclose(arm.moves[-len(corpus["mug"].keyframes) - 1], corpus["mug"].context.X_WE)
    refusing = Looks(refuse_start=corpus["lego"].context.X_WE)
    bot.run(refusing)
    assert got["views"] == ["mug"] and len(refusing.captures) == 2
    assert preset("thesis").confirm_top == 1


# -- multi-stage demonstrations (issue 15, thesis 5.1), on fake robots ---------------------------

class StageArm(FakeArm):
    """A fake arm with a wrist camera: its captures show a table 0.3 m away with a box on it,
    or, with ``blocked``, a held object 7 cm in front of the lens over most of the image."""

    def __init__(self, context, blocked=False, **kw):
        super().__init__(**kw)
        self.context, self.blocked, self.captures = context, blocked, 0
        self.closed = False

    @property
    def gripper_closed(self):
        return self.closed

    def close_gripper(self):
        super().close_gripper()
        self.closed = True

    def open_gripper(self):
        super().open_gripper()
        self.closed = False

    def capture(self):
        from dataclasses import replace as _replace
        self.captures += 1
        depth = np.full(self.context.depth.shape, 0.3, np.float32)
        depth[200:300, 200:300] = 0.25
        if self.blocked:
            depth[:, :400] = 0.07
        return _replace(self.context, depth=depth, X_WE=self.X.copy())


def _two_stages(demo):
    """``demo`` (four keyframes, the gripper closing at the third) cut in two after the grasp:
    stage 1 starts at the lift, its context taken 20 cm along y of the first's."""
    from dataclasses import replace as _replace

    from litebot.demo import Stage
    X = np.array(demo.context.X_WE, dtype=float)
    X[1, 3] += 0.2
    return _replace(demo, later_stages=(Stage(3, _replace(demo.context, X_WE=X)),))


def _aligned_by_stage(monkeypatch, offsets):
    """Alignment replaced by one that reports ``offsets[i]`` for the stage whose context pose
    is the i-th one asked for, and records which contexts it was given."""
    import litebot.bot as bot_module
    from litebot.align import AlignResult

    asked = []

    def fake_align(robot, stage, config, estimate_config, features):
        X = np.asarray(stage.context.X_WE, dtype=float)
        T = offsets[len(asked)]
        asked.append((X, estimate_config.min_depth_m))
        return AlignResult("closed", [], T, X, T @ X, True, f"fake: stage {len(asked)}", 0.01)

    monkeypatch.setattr(bot_module, "align", fake_align)
    monkeypatch.setattr(bot_module, "prepare_demo", lambda *a, **k: None)
    return asked


def _shift(dx=0.0, dy=0.0):
    T = np.eye(4)
    T[:2, 3] = dx, dy
    return T


def test_each_stage_is_aligned_to_its_context_and_resumes_at_its_keyframe(corpus, monkeypatch):
    from litebot.demo import keyframes_to_poses

    demo = _two_stages(corpus["lego"])
    corpus2 = [demo] + [d for d in corpus if d.name != "lego"]
    T0, T1 = _shift(dx=0.01), _shift(dy=-0.03)
    asked = _aligned_by_stage(monkeypatch, [T0, T1])
    arm = StageArm(demo.context)
    result = LiteBot(corpus2, preset("default")).run(arm, demo="lego")
    assert result.status == "executed", result.message
    poses, _ = keyframes_to_poses(demo.keyframes)
    # to stage 0's context, its keyframes 0-2 moved by T0 (the grasp closes at 2), then to
    # stage 1's context (holding the brick), one look, and keyframe 3 moved by T1
    want = ([demo.context.X_WE] + [T0 @ P for P in poses[:3]] + [demo.stages[1].context.X_WE]
            + [T1 @ poses[3]])
    assert len(arm.moves) == len(want)
    for got, expected in zip(arm.moves, want):
        np.testing.assert_allclose(got, expected, atol=1e-12)
    assert arm.captures == 1 and arm.gripper == ["open", "close", "close"]
    # the second stage's estimate leaves the held object out; the first's keeps every pixel
    assert [m for _, m in asked] == [None, preset("default").held_depth_m]
    assert [s.keyframes for s in result.stages] == [(0, 3), (3, 4)]
    np.testing.assert_allclose(result.stages[1].offset, T1)
    np.testing.assert_allclose(result.offset, T0)
    assert result.execution.keyframes_done == 4 and len(result.trajectory) == 4
    data = json.loads(json.dumps(result.to_json()))
    assert [s["status"] for s in data["stages"]] == ["executed", "executed"]
    assert data["stages"][1]["view"]["status"] == "ok" and "stage2_align" in data["timings"]


def test_without_realigning_the_whole_trajectory_follows_the_first_offset(corpus, monkeypatch):
    from litebot.demo import keyframes_to_poses

    demo = _two_stages(corpus["lego"])
    T0 = _shift(dx=0.01)
    asked = _aligned_by_stage(monkeypatch, [T0])
    arm = StageArm(demo.context)
    config = preset("default").replace(realign_stages=False)
    result = LiteBot([demo], config).run(arm, demo="lego")
    poses, _ = keyframes_to_poses(demo.keyframes)
    assert result.status == "executed" and len(asked) == 1 and len(result.stages) == 1
    for got, P in zip(arm.moves[1:], poses):
        np.testing.assert_allclose(got, T0 @ P, atol=1e-12)


def test_a_stage_whose_view_the_held_object_hides_ends_with_a_named_status(corpus, monkeypatch):
    demo = _two_stages(corpus["lego"])
    asked = _aligned_by_stage(monkeypatch, [np.eye(4), np.eye(4)])
    arm = StageArm(demo.context, blocked=True)
    result = LiteBot([demo], preset("default")).run(arm, demo="lego")
    assert result.status == "view_blocked" and not result
    assert "held object covers 78%" in result.message and "stage 2:" in result.message
    # stage 1 ran; stage 2 looked once and stopped: no alignment, none of its keyframes
    assert len(asked) == 1 and [s.status for s in result.stages] == ["executed", "view_blocked"]
    assert result.execution.keyframes_done == 3 and not result.execution.executed
    np.testing.assert_allclose(arm.moves[-1], demo.stages[1].context.X_WE)


def test_check_view_names_a_blocked_an_empty_and_a_clear_view(corpus):
    from dataclasses import replace as _replace

    from litebot.stages import check_view

    obs = corpus["lego"].context
    assert check_view(obs), check_view(obs).message  # the context: the brick on the table
    held = obs.depth.copy()
    held[:, : int(0.6 * held.shape[1])] = 0.07
    assert check_view(_replace(obs, depth=held)).status == "view_blocked"
    free = check_view(_replace(obs, depth=held), held_depth_m=None)  # nothing held: no blocking
    assert free.status != "view_blocked" and free.near_share == 0.0
    table = np.full_like(obs.depth, 0.3)
    assert check_view(_replace(obs, depth=table)).status == "view_empty"  # only the table
    far = np.full_like(obs.depth, obs.far)
    v = check_view(_replace(obs, depth=far))
    assert v.status == "view_empty" and "has depth beyond the held object" in v.message


def test_the_leaders_looked_at_again_keep_a_single_task_in_the_running(corpus):
    """A demonstration of several stages leads the look on any one of its objects; the best
    single-stage one joins the second looks, which ask for every stage's object."""
    from types import SimpleNamespace

    from litebot.bot import leaders

    demos = {"a": SimpleNamespace(stages=(1, 2)), "b": SimpleNamespace(stages=(1, 2)),
             "c": SimpleNamespace(stages=(1,)), "d": SimpleNamespace(stages=(1,))}
    ranking = SimpleNamespace(names=("a", "b", "c", "d"))
    assert leaders(ranking, demos, 2) == ["a", "b", "c"]
    assert leaders(SimpleNamespace(names=("c", "a", "d", "b")), demos, 2) == ["c", "a", "d"]
    assert leaders(SimpleNamespace(names=("c", "d", "a")), demos, 2) == ["c", "d"]
