"""LiteBot end to end (thesis 3.3, Figure 3.4; Algorithm 2): choose, align, transfer, execute.

``LiteBot(corpus, config).run(robot)``:

1. *Look.* Capture one wrist image from the configured look pose (above the middle of the
   demonstrations' start poses unless ``config.look_pose`` says otherwise) and rank the corpus
   against it (:func:`litebot.retrieval.retrieve`, 3.4); then take a second look at each of the
   ``config.confirm_top`` leaders, from its start pose moved by how far its object seems to have
   moved (:meth:`LiteBot.second_look_pose`), and rank them again on those
   (:func:`litebot.retrieval.confirm`). With ``retrieval="fixed"`` the demonstration is named
   instead, as in the thesis's own memory test (4.3), and no look capture is taken.
2. *Align.* Move to the chosen demonstration's start pose (where its context was captured) and
   run the alignment loop (:func:`litebot.align.align`, Algorithm 2 lines 2-10).
3. *Transfer* the demonstration's keyframes by the accumulated offset (:mod:`litebot.transfer`,
   3.5; Algorithm 2 line 11).
4. *Check* every transferred keyframe with the robot's reachability query
   (:func:`check_keyframes`), each from the last one's joints, before any is executed: the first
   one refused ends the run with status ``"unreachable"`` and nothing of the trajectory moves.
5. *Execute* them through the robot protocol (Algorithm 2 lines 12-14).

A demonstration of several stages (thesis 5.1: a context captured at each gripper change, or
where the demonstrator cut) runs steps 2-5 once a stage (:meth:`LiteBot._run_stage`): stage 1
as above, up to its last keyframe; then to the next stage's context pose, one look to check the
view (:func:`litebot.stages.check_view`: a held object hiding it, or nothing in it, ends the run
with a named status), aligned to that stage's context with the held object's pixels left out,
and its keyframes, from the one where the last stage stopped, moved by its own offset. Each
stage is reported in :attr:`RunResult.stages`.

Everything crosses the :class:`litebot.robot.Robot` protocol; nothing here reads ground truth.
Failures a user can cause are reported in the :class:`RunResult` (``status``, ``message``) rather
than raised: nothing in view, an unreachable keyframe. Configuration errors (an empty corpus, one
recorded with another renderer or image size than the config's) raise named errors.
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
import warnings
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from .align import AlignConfig, AlignmentFailed, AlignResult, align
from .demo import Corpus, keyframes_to_poses
from .estimate import THESIS, EstimateConfig, prepare_demo
from .jsonio import to_jsonable
from .robot import MoveRefused, Observation, Robot, check_reach
from .stages import HELD_DEPTH_M, VIEW_STATUSES, StageRun, check_view
from .transfer import METHODS as TRANSFER_METHODS
from .transfer import transfer

RETRIEVAL_METHODS = ("classical", "dino", "fixed")
LOOK_HEIGHT = 0.7  # metres: end-effector height of the default look pose
STATUSES = ("executed", "align_failed", "unreachable", "execute_failed") + VIEW_STATUSES


class ConfigError(ValueError):
    """A configuration that cannot run: unknown preset, method or field value."""


class CorpusError(ValueError):
    """A corpus LiteBot refuses: empty, or recorded unlike the config (renderer, image size)."""


class CorpusMismatchWarning(UserWarning):
    """The corpus was recorded with another renderer or image size than the config's."""


@dataclass(frozen=True)
class Config:
    """Every threshold and choice of a LiteBot run.

    Attributes
    ----------
    name : str
        The preset it came from (for reports).
    estimate : EstimateConfig
        Features, matcher, GMS, outlier filter, foreground, solver (3.7, 3.8).
    align : AlignConfig
        Loop kind, convergence threshold (mm), iteration cap, step clip, search pattern (3.9).
    transfer : {"rigid", "paper"}
        Trajectory transfer (3.5).
    retrieval : {"classical", "dino", "fixed"}
        How the demonstration is chosen (3.4); ``"fixed"`` uses ``fixed_demo`` (or the name
        passed to :meth:`LiteBot.run`).
    vit_weights : str or None
        DINO checkpoint for ``retrieval="dino"``.
    fixed_demo : str or None
        The demonstration for ``retrieval="fixed"``.
    look_pose : tuple of 16 floats or None
        Row-major X_WE of the look capture; None: above the middle of the demonstrations'
        start poses (:meth:`LiteBot.look_pose`).
    confirm_top : int
        Classical retrieval only: the arm takes a second look at each of this many leading
        demonstrations, from its start pose moved by how far the first look saw its object
        move (:meth:`LiteBot.second_look_pose`), and they are ranked again on those
        (:func:`litebot.retrieval.confirm`); the leader is looked at last. 1 or less: the
        first look decides.
    renderer : {"auto", "egl", "tiny"}
        Renderer of the simulated world (what the corpus must have been recorded with).
    image_size : int
        Wrist image size in pixels.
    replay_steps : int
        Interpolation waypoints between keyframes when executing (3.1.2 interpolates between keyframes without a count; 200 in the ``thesis`` preset is our choice).
    on_mismatch : {"refuse", "warn"}
        What to do with a corpus recorded with another renderer or image size.
    camera_up_m : float
        The wrist camera's mount on the simulated arm, metres further up the wrist than the
        default (``litebot.sim.world.camera_mount``): what the corpus was recorded with. Only
        the simulated worlds that evaluation builds read it; the pipeline never does.
    realign_stages : bool
        A demonstration of several stages (thesis 5.1) is aligned again to each stage's
        context before its keyframes run; False moves the whole trajectory by the first
        stage's offset (the single-stage way: a second object that moved on its own is missed).
    held_depth_m : float
        After the gripper closed, wrist pixels nearer than this are the held object (metres):
        left out of a later stage's estimate (``EstimateConfig.min_depth_m``) and measured by its
        view check (:func:`litebot.stages.check_view`). The Panda's fingertips are 7.5 cm in
        front of the wrist camera, the table at least 0.2 m below it at the start poses.
    """

    name: str = "default"
    estimate: EstimateConfig = field(default_factory=EstimateConfig)
    align: AlignConfig = field(default_factory=AlignConfig)
    transfer: str = "rigid"
    retrieval: str = "classical"
    vit_weights: Optional[str] = None
    fixed_demo: Optional[str] = None
    look_pose: Optional[tuple] = None
    confirm_top: int = 2
    renderer: str = "auto"
    image_size: int = 512
    replay_steps: int = 100
    on_mismatch: str = "refuse"
    camera_up_m: float = 0.0
    realign_stages: bool = True
    held_depth_m: float = HELD_DEPTH_M

    def __post_init__(self):
        if self.transfer not in TRANSFER_METHODS:
            raise ConfigError(f"transfer must be one of {TRANSFER_METHODS}, got {self.transfer!r}")
        if self.retrieval not in RETRIEVAL_METHODS:
            raise ConfigError(f"retrieval must be one of {RETRIEVAL_METHODS}, got {self.retrieval!r}")
        if self.on_mismatch not in ("refuse", "warn"):
            raise ConfigError(f"on_mismatch must be 'refuse' or 'warn', got {self.on_mismatch!r}")
        if self.look_pose is not None and len(self.look_pose) != 16:
            raise ConfigError("look_pose must be 16 numbers (a row-major 4x4 X_WE) or None")

    @property
    def needs_segmentation(self) -> bool:
        """Whether the pipeline reads the simulator's segmentation (``estimate.segmentation ==
        "sim"``, the sim-only filter of 5.2); a world may skip rendering it otherwise."""
        return self.estimate.segmentation == "sim"

    def replace(self, **changes) -> "Config":
        """A copy with some fields changed (``dataclasses.replace``)."""
        return dataclasses.replace(self, **changes)

    def to_json(self) -> dict:
        return _jsonable(dataclasses.asdict(self))


def _thesis() -> Config:
    weights = os.environ.get("LITEBOT_VIT_WEIGHTS")
    has_weights = bool(weights) and os.path.isfile(weights)
    return Config(
        name="thesis", estimate=THESIS,
        align=AlignConfig(loop="thesis", threshold_mm=200.0, max_iterations=3),
        transfer="paper", retrieval="dino" if has_weights else "fixed", confirm_top=1,
        vit_weights=weights if has_weights else None, renderer="tiny", image_size=1024,
        replay_steps=200)


#: Named presets. ``thesis``: the thesis's choices (1024 px TinyRenderer, ORB with 10,000 features
#: and FAST threshold 0, brute force with cross-check, GMS with rotation, the outlier filter,
#: world-frame modified Kabsch, the paper's transfer; the filter's 0.05 / 30 %, the loop's 0.2 m
#: threshold and the 200 waypoints are our values, the thesis's text giving none;
#: DINO retrieval when ``LITEBOT_VIT_WEIGHTS`` names a checkpoint, else a fixed demonstration as
#: in its memory test, 4.3). ``default``: our best (512 px, EGL when available, the estimate's
#: defaults with RANSAC and ICP, the closed loop, rigid transfer, classical retrieval).
PRESETS = {"thesis": _thesis, "default": Config}


def preset(name: str) -> Config:
    """The named configuration; see :data:`PRESETS`.

    Raises
    ------
    ConfigError
        For an unknown name; the message lists the known ones.
    """
    if name not in PRESETS:
        raise ConfigError(f"unknown preset {name!r}; choose one of {sorted(PRESETS)}")
    return PRESETS[name]()


# -- results -------------------------------------------------------------------------------------

@dataclass(frozen=True)
class FixedRanking:
    """The demonstration named by the config or caller (``retrieval="fixed"``), as a ranking."""

    names: tuple
    scores: np.ndarray
    seconds: dict
    message: str = ""
    method: str = "fixed"

    @property
    def best(self) -> str:
        return self.names[0]

    @property
    def best_score(self) -> float:
        return float(self.scores[0])


@dataclass(frozen=True)
class Execution:
    """What executing the transferred keyframes did.

    Attributes
    ----------
    executed : bool
        Every keyframe was reached.
    error : str
        The robot's error when one was refused (e.g. ``UnreachableError: ...``), else "".
    reached_errors_m : list of float
        Distance from each keyframe reached to its target, metres.
    keyframes_done : int
    """

    executed: bool
    error: str = ""
    reached_errors_m: list = field(default_factory=list)
    keyframes_done: int = 0


@dataclass(frozen=True)
class ReachCheck:
    """The transferred keyframes put to the robot's reachability query before any is executed.

    Falsy when one was refused: the first, its pose and residual, and :attr:`message` saying so.

    Attributes
    ----------
    checked : int
        Keyframes asked about (up to and including the refused one).
    keyframe : int or None
        Index of the first refused keyframe; None when all are reachable.
    X_WE : ndarray of shape (4, 4) or None
        Its pose, metres.
    position_error_m, angle_error_rad : float
        Its best residual, metres and radians (``nan`` when none was refused).
    known : bool
        The robot answered the query (False: it has none, every keyframe assumed reachable).
    """

    checked: int
    keyframe: Optional[int] = None
    X_WE: Optional[np.ndarray] = None
    position_error_m: float = float("nan")
    angle_error_rad: float = float("nan")
    known: bool = True

    def __bool__(self) -> bool:
        return self.keyframe is None

    @property
    def message(self) -> str:
        if self.keyframe is None:
            return (f"all {self.checked} keyframes reachable" if self.known
                    else "reachability unknown (the robot has no check_reach)")
        where = np.round(self.X_WE[:3, 3], 3).tolist()
        return (f"keyframe {self.keyframe} at {where} m is out of reach: best residual "
                f"{1000 * self.position_error_m:.1f} mm, {np.degrees(self.angle_error_rad):.2f} deg; "
                "nothing of the trajectory was executed. Move the object closer to the robot "
                "base, or record a demonstration whose keyframes stay nearer")

    def to_json(self) -> dict:
        return _jsonable({"checked": self.checked, "keyframe": self.keyframe,
                          "X_WE": self.X_WE, "position_error_m": self.position_error_m,
                          "angle_error_rad": self.angle_error_rad, "known": self.known})


@dataclass(frozen=True)
class RunResult:
    """Everything one LiteBot run did (the pipeline's side only: no ground truth).

    Attributes
    ----------
    status : {"executed", "align_failed", "unreachable", "execute_failed", "view_blocked",
              "view_empty"}
        The last stage's: the view statuses end a later stage whose first look showed nothing
        to align to (:func:`litebot.stages.check_view`).
    message : str
    demo : str or None
        The demonstration followed.
    ranking : Ranking or FixedRanking or None
    align : AlignResult or None
        Every iteration (matches per stage, error, step, time per stage), the offset.
    offset : ndarray of shape (4, 4) or None
    trajectory : ndarray of shape (K, 8) or None
        The transferred keyframes [x, y, z, qx, qy, qz, qw, g]. Convention: [x, y, z, w].
    execution : Execution or None
        None when nothing was executed (``align_failed``, ``unreachable``).
    timings : dict of str -> float
        Seconds: look, retrieval, confirm (the second looks), to_start, align, transfer,
        execute, total; ``align_seconds`` is
        from the live capture to aligned. A later stage's as ``stage2_to_stage``,
        ``stage2_view``, ``stage2_align``, ... (counted from 1).
    config : Config
    look : Observation or None
        The look capture (for figures).
    reach : ReachCheck or None
        The keyframes' reachability check (None when the run stopped before it): the last
        stage's that ran one.
    stages : tuple of StageRun
        Each stage the run reached (:class:`litebot.stages.StageRun`): its iterations, error,
        offset and outcome. One for a single-stage demonstration; ``align`` and ``offset`` above
        are the first's, ``trajectory`` and ``execution`` those of every stage run.
    """

    status: str
    message: str
    demo: Optional[str]
    ranking: object
    align: Optional[AlignResult]
    offset: Optional[np.ndarray]
    trajectory: Optional[np.ndarray]
    execution: Optional[Execution]
    timings: dict
    config: Config
    look: Optional[Observation] = field(default=None, repr=False)
    reach: Optional[ReachCheck] = None
    stages: tuple = ()

    def __bool__(self) -> bool:
        return self.status == "executed"

    def to_json(self) -> dict:
        """A JSON-ready dict (numbers, lists, strings): ``json.dumps(result.to_json())`` works."""
        r = self.ranking
        ranking = None if r is None else {
            "method": r.method, "names": list(r.names), "scores": [round(float(s), 4) for s in r.scores],
            "seconds": {k: round(float(v), 4) for k, v in r.seconds.items()}, "message": r.message}
        return _jsonable({
            "status": self.status, "message": self.message, "demo": self.demo, "ranking": ranking,
            "align": None if self.align is None else self.align.to_json(),
            "offset": self.offset, "trajectory": self.trajectory,
            "execution": None if self.execution is None else dataclasses.asdict(self.execution),
            "reach": None if self.reach is None else self.reach.to_json(),
            "stages": [stage.to_json() for stage in self.stages],
            "timings": {k: round(float(v), 4) for k, v in self.timings.items()},
            "config": self.config.to_json()})


def _jsonable(value):
    # a run's report: arrays rounded, NaN and inf scalars as None (litebot.jsonio)
    return to_jsonable(value, nonfinite=None, digits=6, dataclasses=False)


# -- the bot -------------------------------------------------------------------------------------

def _check_corpus(corpus, config: Config):
    demos = list(corpus)
    if not demos:
        raise CorpusError("the corpus holds no demonstrations: record some (data/record_demos.py) "
                          "or pass the folder that holds them")
    problems = []
    renderers = {d.meta.renderer for d in demos}
    sizes = {tuple(d.meta.image_size) for d in demos}
    if len(renderers) > 1 or len(sizes) > 1:
        raise CorpusError(f"the corpus mixes renderers {sorted(renderers)} or image sizes "
                          f"{sorted(sizes)}; keep one kind per corpus")
    (renderer,), (size,) = renderers, sizes
    if config.renderer != "auto" and renderer != config.renderer:
        problems.append(f"renderer {renderer!r} (config: {config.renderer!r})")
    if size != (config.image_size, config.image_size):
        problems.append(f"image size {size} (config: {config.image_size})")
    if problems:
        msg = ("the corpus was recorded with " + " and ".join(problems) + "; colours and scales "
               "differ between the two. Record a corpus for this config, or change the config's "
               "renderer/image_size (Config.replace)")
        if config.on_mismatch == "refuse":
            raise CorpusError(msg)
        warnings.warn(msg, CorpusMismatchWarning, stacklevel=3)


class LiteBot:
    """LiteBot over a corpus of demonstrations (thesis 3.3).

    Parameters
    ----------
    corpus : Corpus or sequence of Demonstration
    config : Config

    Raises
    ------
    CorpusError
        An empty corpus, one mixing renderers or sizes, or (``on_mismatch="refuse"``) one
        recorded unlike the config.
    """

    def __init__(self, corpus, config: Config = Config()):
        _check_corpus(corpus, config)
        self.corpus = corpus
        self.demos = {d.name: d for d in corpus}
        self.config = config
        self._features = {}

    def features(self, name: str, stage: int = 0, held: bool = False):
        """The demonstration's side of the estimate for one of its stages, computed once (3.7;
        a later stage's with the held object left out, :meth:`stage_estimate`)."""
        key = (name, stage, held)
        if key not in self._features:
            demo = self.demos[name]
            context = demo.stages[stage].context if stage else demo.context
            self._features[key] = prepare_demo(context, self.stage_estimate(stage, held))
        return self._features[key]

    def choose(self, live: Optional[Observation], demo: Optional[str] = None,
               task: Optional[str] = None):
        """Rank the corpus against ``live`` (or take the fixed demonstration).

        Parameters
        ----------
        live : Observation or None
            The look capture; not needed when the choice is fixed (see :meth:`needs_look`).
        demo : str, optional
            Take this demonstration.
        task : str, optional
            Choose only among the demonstrations whose ``task`` is this: the one there is, or
            the best ranked of several.

        Raises
        ------
        ConfigError
            An unknown demonstration or task (the message lists the corpus's), a ``demo`` of
            another task than ``task``, or ``retrieval="fixed"`` without a demonstration.
        """
        cfg = self.config
        candidates = self.demos_of(task)
        fixed = demo
        if (fixed is None and cfg.retrieval == "fixed" and cfg.fixed_demo is not None
                and (task is None or cfg.fixed_demo in [d.name for d in candidates])):
            fixed = cfg.fixed_demo
        if fixed is not None:
            if fixed not in self.demos:
                raise ConfigError(f"no demonstration named {fixed!r}; the corpus has {sorted(self.demos)}")
            if task is not None and self.demos[fixed].task != task:
                raise ConfigError(f"demonstration {fixed!r} shows task {self.demos[fixed].task!r}, "
                                  f"not {task!r}; name one of {[d.name for d in candidates]}")
            return FixedRanking((fixed,), np.array([1.0]), {"total": 0.0},
                                "named by the caller" if demo else "fixed by the config")
        if task is not None and len(candidates) == 1:
            return FixedRanking((candidates[0].name,), np.array([1.0]), {"total": 0.0},
                                f"the corpus's only demonstration of task {task!r}")
        if cfg.retrieval == "fixed":
            raise ConfigError("retrieval='fixed' needs Config.fixed_demo, run(robot, demo=NAME), or "
                              "a task with one demonstration")
        from .retrieval import retrieve
        kw = {"vit_weights": cfg.vit_weights} if cfg.retrieval == "dino" else {}
        corpus = self.corpus
        if task is not None:
            corpus = (dataclasses.replace(corpus, demos=tuple(candidates))
                      if dataclasses.is_dataclass(corpus) and hasattr(corpus, "demos") else candidates)
        return retrieve(corpus, live, method=cfg.retrieval, **kw)

    def confirm(self, robot: Robot, ranking):
        """Rank the ``config.confirm_top`` leaders of a classical ``ranking`` again on second
        looks (:func:`litebot.retrieval.confirm`), the leader's last: each from its start pose
        moved by how far the first look saw its object moved (:meth:`second_look_pose`; from
        the start pose itself where that is out of the arm's reach); a demonstration of
        several stages from each of its stages' context poses, so that it is chosen only where
        all its objects stand (:func:`litebot.retrieval.stage_score`). Which are looked at:
        :func:`leaders`. A pose the arm refuses all the same is left out (its demonstration
        keeps its first-look place after the others)."""
        names = leaders(ranking, self.demos, self.config.confirm_top)
        if len(names) < 2:
            return ranking
        from .retrieval import confirm

        views, shifts = {}, (ranking.detail or {}).get("shift", {})
        for name in reversed(names):
            # a demonstration of several stages is looked at from each later stage's context
            # pose too (its other objects must stand there), its first stage last
            # (from the stages' own context poses, unshifted: the first look's shift may come
            # from another stage's object, and each stage's object is in view of its context
            # pose in every scene the generator draws, litebot.sim.feasibility)
            stages = self.demos[name].stages if self.config.realign_stages else ()
            looks = [self.second_look_pose(name, shifts.get(name) if len(stages) < 2 else None)]
            looks += [np.asarray(st.context.X_WE, dtype=float) for st in stages[1:]]
            seen = [None] * len(looks)
            for k in [*range(1, len(looks)), 0]:
                X = looks[k]
                if k == 0 and not check_reach(robot, X):
                    X = self.demos[name].context.X_WE
                try:
                    robot.move_to(X)
                except MoveRefused:
                    break
                seen[k] = robot.capture()
            if any(v is None for v in seen):
                continue
            views[name] = seen[0] if len(seen) == 1 else tuple(seen)
        return confirm(self.corpus, ranking, views) if views else ranking

    def second_look_pose(self, name: str, shift=None) -> np.ndarray:
        """Where the second look at demonstration ``name`` is taken: its start pose
        (``context.X_WE``) moved on the table by ``shift`` (dx, dy, metres: how far the first
        look saw its object moved), so that the object stands in view as its context saw it;
        the start pose itself without a shift. ndarray of shape (4, 4)."""
        X = np.array(self.demos[name].context.X_WE, dtype=float)
        if shift is not None:
            X[:2, 3] += np.asarray(shift, dtype=float)[:2]
        return X

    def demos_of(self, task: Optional[str]) -> list:
        """The demonstrations of ``task`` (all when None); ConfigError naming the corpus's tasks
        when it has none of it."""
        if task is None:
            return list(self.demos.values())
        found = [d for d in self.demos.values() if d.task == task]
        if not found:
            raise ConfigError(f"no demonstration of task {task!r}; the corpus's tasks are "
                              f"{sorted({d.task for d in self.demos.values()})}")
        return found

    def needs_look(self, demo: Optional[str] = None, task: Optional[str] = None) -> bool:
        """Whether :meth:`run` takes a look capture to choose: not when the demonstration is
        named, fixed by the config, or the only one of ``task``."""
        if demo is not None:
            return False
        if self.config.retrieval == "fixed":
            return False
        return task is None or len(self.demos_of(task)) > 1

    def look_pose(self) -> np.ndarray:
        """Where the look capture is taken: ``config.look_pose``, else above the middle of the
        demonstrations' start poses (their mean position, ``LOOK_HEIGHT`` up), looking down as
        the first one does: a wider view than any start pose, centred where the tasks are."""
        if self.config.look_pose is not None:
            return np.asarray(self.config.look_pose, dtype=float).reshape(4, 4)
        starts = np.stack([np.asarray(d.context.X_WE, dtype=float) for d in self.demos.values()])
        X = starts[0].copy()
        X[:3, 3] = starts[:, :3, 3].mean(axis=0)
        X[2, 3] = max(X[2, 3], LOOK_HEIGHT)
        return X

    def run(self, robot: Robot, demo: Optional[str] = None, task: Optional[str] = None) -> RunResult:
        """Do the task in front of the robot: choose, align, transfer, check, execute (Algorithm 2).

        Parameters
        ----------
        robot : Robot
            Its reachability query ``check_reach`` is used when it has one
            (:func:`litebot.robot.check_reach`); without it every keyframe is assumed reachable.
        demo : str, optional
            Follow this demonstration instead of retrieving one.
        task : str, optional
            Retrieve only among the demonstrations of this task (with one, take it without a
            look capture, as ``demo`` does).

        Returns
        -------
        RunResult
            ``status`` "executed" when every keyframe was reached; "align_failed" when nothing
            could be estimated (e.g. an empty table); "unreachable" when the reachability query
            refused a transferred keyframe (nothing of the trajectory executed: ``reach`` names
            it); "execute_failed" when the robot refused a keyframe while executing;
            "view_blocked" / "view_empty" when a later stage's look showed nothing to align to.
            For a demonstration of several stages these are the stage's that ended the run
            (``stages`` has each). Whether the task succeeded is for the caller (the simulator)
            to check.

        Raises
        ------
        ConfigError
            An unknown ``demo`` or ``task`` (see :meth:`choose`).
        """
        cfg = self.config
        t_run = time.perf_counter()
        timings = {}
        look = None
        if self.needs_look(demo, task):
            t0 = time.perf_counter()
            robot.move_to(self.look_pose())
            look = robot.capture()
            timings["look"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        ranking = self.choose(look, demo, task)
        timings["retrieval"] = time.perf_counter() - t0
        if look is not None and getattr(ranking, "method", None) == "classical":
            t0 = time.perf_counter()
            ranking = self.confirm(robot, ranking)
            timings["confirm"] = time.perf_counter() - t0
        chosen = self.demos[ranking.best]
        base = dict(demo=chosen.name, ranking=ranking, config=cfg, look=look)
        notes = [f"followed {chosen.name!r}"] + ([ranking.message] if ranking.message else [])
        runs = []
        for i, (a, b) in enumerate(self.stage_ranges(chosen)):
            runs.append(self._run_stage(robot, chosen, i, (a, b), timings))
            if not runs[-1]:
                break
        timings["total"] = time.perf_counter() - t_run
        return _run_result(runs, notes, timings, base)

    def stage_ranges(self, demo) -> list:
        """The keyframe ranges ``(start, stop)`` the run aligns for: each stage's of a
        multi-stage ``demo`` (thesis 5.1), or all its keyframes at once for a single stage or
        with ``config.realign_stages`` off."""
        n = len(demo.keyframes)
        stages = getattr(demo, "stages", ())
        if len(stages) <= 1 or not self.config.realign_stages:
            return [(0, n)]
        return [(r.start, r.stop) for r in map(demo.stage_range, range(len(stages)))]

    def stage_estimate(self, i: int, held: bool) -> EstimateConfig:
        """The estimate's config for stage ``i``: the held object's pixels left out after a
        grasp (``config.held_depth_m``); the config's own for the first stage."""
        if i == 0 or not held:
            return self.config.estimate
        return dataclasses.replace(self.config.estimate, min_depth_m=self.config.held_depth_m)

    def _run_stage(self, robot: Robot, demo, i: int, keyframes: tuple, timings: dict) -> StageRun:
        """Stage ``i`` of ``demo``: to its context's pose, its view checked (after the first),
        aligned, its keyframes transferred by its own offset, checked and executed. Its
        seconds go into ``timings`` too (the first stage's under the run's own keys, e.g.
        ``align``; the second's as ``stage2_align``, counted from 1 as the messages are)."""
        cfg, seconds = self.config, {}
        stage = demo.stages[i] if i else demo
        held = bool(getattr(robot, "gripper_closed", False)) if i else False
        t0 = time.perf_counter()
        try:
            robot.move_to(stage.context.X_WE)
        except MoveRefused as e:
            return self._stage_end(i, keyframes, "unreachable", f"the stage's context pose was "
                                   f"refused: {type(e).__name__}: {e}", seconds, timings)
        seconds["to_start" if i == 0 else "to_stage"] = time.perf_counter() - t0
        view = None
        if i:
            t0 = time.perf_counter()
            view = check_view(robot.capture(), cfg.held_depth_m if held else None)
            seconds["view"] = time.perf_counter() - t0
            if not view:
                return self._stage_end(i, keyframes, view.status, view.message, seconds, timings,
                                       view=view)
        est_config = self.stage_estimate(i, held)
        t0 = time.perf_counter()
        try:
            aligned = align(robot, stage, cfg.align, est_config, self.features(demo.name, i, held))
        except AlignmentFailed as e:
            seconds["align"] = time.perf_counter() - t0
            return self._stage_end(i, keyframes, "align_failed", str(e), seconds, timings, view=view)
        seconds["align"] = time.perf_counter() - t0
        seconds["align_seconds"] = aligned.align_seconds
        t0 = time.perf_counter()
        a, b = keyframes
        kf = transfer(demo.keyframes[a:b], aligned.X_WE_demo, aligned.X_WE_final, cfg.transfer)
        seconds["transfer"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        reach = check_keyframes(robot, kf)
        seconds["reach"] = time.perf_counter() - t0
        kw = dict(align=aligned, offset=aligned.offset, trajectory=kf, reach=reach, view=view)
        if not reach:
            return self._stage_end(i, keyframes, "unreachable", "; ".join(
                [aligned.reason, reach.message]), seconds, timings, **kw)
        t0 = time.perf_counter()
        execution = execute(robot, kf, cfg.replay_steps)
        seconds["execute"] = time.perf_counter() - t0
        notes = [aligned.reason] + ([execution.error] if not execution.executed else [])
        return self._stage_end(i, keyframes, "executed" if execution.executed else "execute_failed",
                               "; ".join(notes), seconds, timings, execution=execution, **kw)

    @staticmethod
    def _stage_end(i, keyframes, status, message, seconds, timings, **kw) -> StageRun:
        timings.update({(k if i == 0 else f"stage{i + 1}_{k}"): v for k, v in seconds.items()})
        return StageRun(i, tuple(keyframes), status, message, seconds=dict(seconds), **kw)


def _run_result(runs: list, notes: list, timings: dict, base: dict) -> RunResult:
    """The run's result from its stages: the last one's status; the first one's alignment and
    offset; every stage's transferred keyframes and execution together."""
    last = runs[-1]
    multi = len(runs) > 1 or last.keyframes[0] != 0
    if not multi and last.status == "align_failed":
        message = last.message  # (as a single-stage run always said it)
    else:
        said = [f"stage {r.index + 1}: {r.message}" if multi else r.message for r in runs]
        message = "; ".join(notes + said)
    trajectories = [r.trajectory for r in runs if r.trajectory is not None]
    executions = [r.execution for r in runs if r.execution is not None]
    execution = None
    if executions:
        execution = Execution(all(e.executed for e in executions) and last.status == "executed",
                              next((e.error for e in executions if e.error), ""),
                              [x for e in executions for x in e.reached_errors_m],
                              sum(e.keyframes_done for e in executions))
        if not multi:
            execution = executions[0]
    reach = next((r.reach for r in reversed(runs) if r.reach is not None), None)
    first = runs[0]
    return RunResult(last.status, message, align=first.align, offset=first.offset,
                     trajectory=np.concatenate(trajectories) if trajectories else None,
                     execution=execution, timings=timings, reach=reach, stages=tuple(runs), **base)


def leaders(ranking, demos: dict, top: int) -> list:
    """The demonstrations :meth:`LiteBot.confirm` looks at again: the ``top`` first of
    ``ranking``, and when one of them has several stages, the best-ranked one of a single stage
    besides. The look scores a demonstration of several stages on any of its objects
    (:func:`litebot.retrieval.retrieve`), so one may lead on an object that a single task
    shares (a jenga block), or on a distractor; the single task must stay in the running for
    the second looks, which ask for every stage's object, to choose it."""
    names = list(ranking.names[:max(0, top)])
    if any(len(demos[n].stages) > 1 for n in names):
        single = [n for n in ranking.names if n not in names and len(demos[n].stages) == 1]
        names += single[:1]
    return names


def check_keyframes(robot: Robot, keyframes: np.ndarray) -> ReachCheck:
    """Put every keyframe to the robot's reachability query, in order, without moving it.

    The first keyframe is solved from where the arm stands (aligned), each next one from the
    joints the query found for the last, as :func:`execute` would reach them. A robot without the
    query (:func:`litebot.robot.check_reach`) passes every keyframe, ``known`` False.

    Parameters
    ----------
    robot : Robot
    keyframes : ndarray of shape (K, 8)
        [x, y, z, qx, qy, qz, qw, g]. Convention: quaternions are [x, y, z, w].

    Returns
    -------
    ReachCheck
        Falsy at the first keyframe refused, naming it, its pose and its residual.
    """
    poses, _ = keyframes_to_poses(keyframes)
    q, known = None, True
    for k, X in enumerate(poses):
        reach = check_reach(robot, X, q_start=q)
        known = known and reach.known
        if not reach:
            return ReachCheck(k + 1, k, np.asarray(X, dtype=float), reach.position_error_m,
                              reach.angle_error_rad, known)
        q = reach.joints
    return ReachCheck(len(poses), known=known)


def execute(robot: Robot, keyframes: np.ndarray, steps: int) -> Execution:
    """Move through keyframes (Algorithm 2 lines 12-14), gripper changes after each pose is
    reached (as :func:`litebot.record.replay`); a refused pose is reported, not raised.

    Parameters
    ----------
    robot : Robot
    keyframes : ndarray of shape (K, 8)
        [x, y, z, qx, qy, qz, qw, g]. Convention: quaternions are [x, y, z, w].
    steps : int
        Interpolation waypoints per segment.
    """
    poses, gripper = keyframes_to_poses(keyframes)
    errors = []
    for k, (X, g) in enumerate(zip(poses, gripper)):
        try:
            robot.move_to(X, steps=steps)
        except MoveRefused as e:  # UnreachableError from the simulator; a driver's own refusal
            return Execution(False, f"keyframe {k}: {type(e).__name__}: {e}", errors, k)
        if k == 0 or g != gripper[k - 1]:
            robot.close_gripper() if g else robot.open_gripper()
        errors.append(float(np.linalg.norm(np.asarray(robot.ee_pose())[:3, 3] - X[:3, 3])))
    return Execution(True, "", errors, len(poses))


def dumps(result: RunResult) -> str:
    """The result as indented JSON text."""
    return json.dumps(result.to_json(), indent=1)
