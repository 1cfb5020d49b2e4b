"""LiteBot end to end (thesis 3.3, Figure 3.4; Algorithm 2): choose, align, transfer, execute.

``LiteBot(corpus, config).run(robot)``:

1. *Look.* Capture one wrist image from the configured look pose (the first demonstration's
   start pose unless ``config.look_pose`` says otherwise) and rank the corpus against it
   (:func:`litebot.retrieval.retrieve`, 3.4); with ``retrieval="fixed"`` the demonstration is named
   instead, as in the thesis's own memory test (4.3), and no look capture is taken.
2. *Align.* Move to the chosen demonstration's start pose (where its context was captured) and
   run the alignment loop (:func:`litebot.align.align`, Algorithm 2 lines 2-10).
3. *Transfer* the demonstration's keyframes by the accumulated offset (:mod:`litebot.transfer`,
   3.5; Algorithm 2 line 11).
4. *Execute* them through the robot protocol (Algorithm 2 lines 12-14).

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
from .robot import Observation, Robot
from .transfer import METHODS as TRANSFER_METHODS
from .transfer import transfer

RETRIEVAL_METHODS = ("classical", "dino", "fixed")
LOOK_HEIGHT = 0.7  # metres: end-effector height of the default look pose
STATUSES = ("executed", "align_failed", "execute_failed")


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
    renderer : {"auto", "egl", "tiny"}
        Renderer of the simulated world (what the corpus must have been recorded with).
    image_size : int
        Wrist image size in pixels.
    replay_steps : int
        Interpolation waypoints between keyframes when executing (thesis 3.1.2: 200).
    on_mismatch : {"refuse", "warn"}
        What to do with a corpus recorded with another renderer or image size.
    """

    name: str = "default"
    estimate: EstimateConfig = field(default_factory=EstimateConfig)
    align: AlignConfig = field(default_factory=AlignConfig)
    transfer: str = "rigid"
    retrieval: str = "classical"
    vit_weights: Optional[str] = None
    fixed_demo: Optional[str] = None
    look_pose: Optional[tuple] = None
    renderer: str = "auto"
    image_size: int = 512
    replay_steps: int = 100
    on_mismatch: str = "refuse"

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
        transfer="paper", retrieval="dino" if has_weights else "fixed",
        vit_weights=weights if has_weights else None, renderer="tiny", image_size=1024,
        replay_steps=200)


#: Named presets. ``thesis``: the thesis's choices (1024 px TinyRenderer, ORB with 10,000 features
#: and FAST threshold 0, brute force with cross-check, GMS with rotation, the outlier filter at
#: 0.05 / 30 %, world-frame modified Kabsch, 0.2 m threshold, the paper's transfer, 200 waypoints;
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
class RunResult:
    """Everything one LiteBot run did (the pipeline's side only: no ground truth).

    Attributes
    ----------
    status : {"executed", "align_failed", "execute_failed"}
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
    timings : dict of str -> float
        Seconds: look, retrieval, to_start, align, transfer, execute, total; ``align_seconds`` is
        from the live capture to aligned.
    config : Config
    look : Observation or None
        The look capture (for figures).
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
            "timings": {k: round(float(v), 4) for k, v in self.timings.items()},
            "config": self.config.to_json()})


def _jsonable(value):
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return np.round(value.astype(float), 6).tolist()
    if isinstance(value, (np.floating, float)):
        return None if not np.isfinite(value) else float(value)
    if isinstance(value, (np.integer, np.bool_)):
        return value.item()
    return value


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

    def features(self, name: str):
        """The demonstration's side of the estimate, computed once (3.7)."""
        if name not in self._features:
            self._features[name] = prepare_demo(self.demos[name].context, self.config.estimate)
        return self._features[name]

    def choose(self, live: Optional[Observation], demo: Optional[str] = None):
        """Rank the corpus against ``live`` (or take the fixed demonstration)."""
        cfg = self.config
        fixed = demo or (cfg.fixed_demo if cfg.retrieval == "fixed" else None)
        if fixed is not None:
            if fixed not in self.demos:
                raise ConfigError(f"no demonstration named {fixed!r}; the corpus has {sorted(self.demos)}")
            return FixedRanking((fixed,), np.array([1.0]), {"total": 0.0},
                                "named by the caller" if demo else "fixed by the config")
        if cfg.retrieval == "fixed":
            raise ConfigError("retrieval='fixed' needs Config.fixed_demo or run(robot, demo=NAME)")
        from .retrieval import retrieve
        kw = {"vit_weights": cfg.vit_weights} if cfg.retrieval == "dino" else {}
        return retrieve(self.corpus, live, method=cfg.retrieval, **kw)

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

    def run(self, robot: Robot, demo: Optional[str] = None) -> RunResult:
        """Do the task in front of the robot: choose, align, transfer, execute (Algorithm 2).

        Parameters
        ----------
        robot : Robot
        demo : str, optional
            Follow this demonstration instead of retrieving one.

        Returns
        -------
        RunResult
            ``status`` "executed" when every keyframe was reached; "align_failed" when nothing
            could be estimated (e.g. an empty table), "execute_failed" when the robot refused a
            keyframe. Whether the task succeeded is for the caller (the simulator) to check.
        """
        cfg = self.config
        t_run = time.perf_counter()
        timings = {}
        look = None
        if demo is None and cfg.retrieval != "fixed":
            t0 = time.perf_counter()
            robot.move_to(self.look_pose())
            look = robot.capture()
            timings["look"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        ranking = self.choose(look, demo)
        timings["retrieval"] = time.perf_counter() - t0
        chosen = self.demos[ranking.best]
        features = self.features(chosen.name)
        base = dict(demo=chosen.name, ranking=ranking, config=cfg, look=look)

        t0 = time.perf_counter()
        robot.move_to(chosen.context.X_WE)
        timings["to_start"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        try:
            aligned = align(robot, chosen, cfg.align, cfg.estimate, features)
        except AlignmentFailed as e:
            timings["align"] = time.perf_counter() - t0
            timings["total"] = time.perf_counter() - t_run
            return RunResult("align_failed", str(e), align=None, offset=None, trajectory=None,
                             execution=None, timings=timings, **base)
        timings["align"] = time.perf_counter() - t0
        timings["align_seconds"] = aligned.align_seconds

        t0 = time.perf_counter()
        kf = transfer(chosen.keyframes, aligned.X_WE_demo, aligned.X_WE_final, cfg.transfer)
        timings["transfer"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        execution = execute(robot, kf, cfg.replay_steps)
        timings["execute"] = time.perf_counter() - t0
        timings["total"] = time.perf_counter() - t_run
        notes = [f"followed {chosen.name!r}"]
        if ranking.message:
            notes.append(ranking.message)
        notes.append(aligned.reason)
        if not execution.executed:
            notes.append(execution.error)
        status = "executed" if execution.executed else "execute_failed"
        return RunResult(status, "; ".join(notes), align=aligned, offset=aligned.offset,
                         trajectory=kf, execution=execution, timings=timings, **base)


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
        except RuntimeError as e:  # UnreachableError from the simulator; a driver's own error
            return Execution(False, f"keyframe {k}: {type(e).__name__}: {e}", errors, k)
        if k == 0 or g != gripper[k - 1]:
            robot.close_gripper() if g else robot.open_gripper()
        errors.append(float(np.linalg.norm(np.asarray(robot.ee_pose())[:3, 3] - X[:3, 3])))
    return Execution(True, "", errors, len(poses))


def dumps(result: RunResult) -> str:
    """The result as indented JSON text."""
    return json.dumps(result.to_json(), indent=1)
