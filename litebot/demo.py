"""The one demonstration type, and its files on disk (thesis 3.2, 5.1).

A demonstration is a trajectory and the context it was given in, ``Delta = [tau, Sigma]``
(thesis 3.2.3). The trajectory ``tau`` holds ``K`` keyframes, each the robot state of 3.2.1,
the 8-vector ``[x, y, z, qx, qy, qz, qw, g]``: the end-effector position (metres, world frame),
its orientation as a unit quaternion and the gripper state ``g`` in {0 open, 1 closed}. It holds
no environment state, because a trajectory encodes a skill, not a scene. The context ``Sigma``
(3.2.4) is the wrist RGB-D image captured just before the demonstration, with the camera's view
matrix ``V``; we keep the whole :class:`litebot.robot.Observation` (projection, intrinsics,
segmentation, camera and end-effector poses, renderer) because later steps use them.

A multi-stage demonstration (thesis 5.1) has one context per stage, ``Sigma_1 ... Sigma_n``: a
new one is captured whenever the object of interest changes, which the thesis takes to be
whenever the gripper state changes. :attr:`Demonstration.stages` holds them, each a
:class:`Stage` with the keyframe it starts at; :attr:`Demonstration.context` is always the first
stage's, so a single-stage demonstration reads as before. :func:`split_stages` says where the
stages of a trajectory begin.

On disk a demonstration is a folder::

    <name>/demo.json       format version, metadata, keyframes, each context's matrices
    <name>/context.npz     stage 0: rgb (H, W, 3) uint8, depth (H, W) float32 metres,
                           segmentation (H, W) int32 (when recorded)
    <name>/context.png     stage 0's image, for people browsing the folder
    <name>/context-1.npz   stage 1, the same arrays (multi-stage demonstrations only)
    <name>/context-1.png   ... and so on, ``context-<n>`` for stage n

Format versions: version 1 (every folder in ``data/demos``) has one context, ``"context"`` in
``demo.json``, and reads as one stage starting at keyframe 0. Version 2 keeps that key for stage
0 and adds ``"stages"``: ``[{"start": 0}, {"start": s1, "context": {...}}, ...]``, one entry per
stage, each later one with its own context (the same fields, its files named in ``"arrays"`` and
``"image"``). :func:`load` reads both; :func:`save` always writes version 2, one stage or many.

No pickle anywhere: ``np.load(..., allow_pickle=False)`` and JSON. :func:`save` writes a
temporary folder and renames it into place, so an interrupted save leaves the previous
demonstration whole; :func:`load` checks every field and raises :class:`DemoFormatError` naming
the file and the field at fault; :func:`load_corpus` reads a folder of them and reports the ones
it skipped.

Convention: quaternions are [x, y, z, w].
"""

from __future__ import annotations

import datetime
import io
import json
import os
import shutil
import tempfile
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional, Sequence, Tuple

import numpy as np

from . import __version__
from .camera import view_matrix_from_pose
from .jsonio import NotJsonableError, to_jsonable
from .robot import Observation

FORMAT_NAME = "litebot-demonstration"
FORMAT_VERSION = 2  # what save writes
READ_VERSIONS = (1, 2)  # what load reads; 1 is the single-context format of data/demos
KEYFRAME_COLUMNS = ("x", "y", "z", "qx", "qy", "qz", "qw", "g")
JSON_FILE = "demo.json"
NPZ_FILE = "context.npz"
PNG_FILE = "context.png"
DEMO_FILES = (JSON_FILE, NPZ_FILE, PNG_FILE)  # any of these marks a folder as a demonstration

UNIT_QUAT_TOL = 1e-6  # |q| must be 1 within this
RIGID_TOL = 1e-6  # rotation blocks orthonormal within this
VIEW_TOL = 1e-6  # the view matrix must agree with the camera pose within this

__all__ = [
    "FORMAT_VERSION", "READ_VERSIONS", "KEYFRAME_COLUMNS", "DemoFormatError", "KeyframeError",
    "StageError", "DemoMeta", "Stage", "StageSplit", "Demonstration", "Corpus", "CorpusWarning",
    "poses_to_keyframes", "keyframes_to_poses", "check_keyframes", "gripper_changes",
    "split_stages", "check_stage_starts", "context_files", "demos_equal", "save", "load",
    "load_corpus",
]


class KeyframeError(ValueError):
    """Keyframes that are not a (K, 8) array of finite robot states with unit quaternions and
    gripper values in {0, 1}."""


class StageError(ValueError):
    """Stage starts that are not 0 first, then strictly increasing keyframe indices below K.

    Attributes
    ----------
    index : int
        The stage at fault.
    """

    def __init__(self, index: int, problem: str):
        self.index = int(index)
        super().__init__(problem)


class DemoFormatError(ValueError):
    """A demonstration folder that cannot be read.

    Attributes
    ----------
    path : pathlib.Path
        The file at fault.
    field : str
        The field (JSON key path or npz array) at fault.
    """

    def __init__(self, path, field: str, problem: str):
        self.path = Path(path)
        self.field = field
        self.problem = problem
        super().__init__(
            f"{self.path}: field {field!r}: {problem}. Re-record or re-save this demonstration "
            "(data/record_demos.py), or remove the folder from the corpus.")


class CorpusWarning(UserWarning):
    """Some folders of a corpus were skipped; :attr:`Corpus.skipped` says which and why."""


# -- keyframes (thesis 3.2.1) ----------------------------------------------------------------

def check_keyframes(keyframes) -> np.ndarray:
    """Check and return trajectory keyframes as a float64 array.

    Parameters
    ----------
    keyframes : array_like of shape (K, 8)
        Rows ``[x, y, z, qx, qy, qz, qw, g]``: position in metres, unit quaternion, gripper.
        Convention: quaternions are [x, y, z, w].

    Returns
    -------
    ndarray of shape (K, 8), float64, read-only copy

    Raises
    ------
    KeyframeError
        On a wrong shape, NaN or inf, a quaternion whose norm is not 1 within 1e-6, or a gripper
        value other than 0 or 1 (thesis 3.2.1: the gripper is a Boolean).
    """
    try:
        kf = np.array(keyframes, dtype=float)
    except (TypeError, ValueError) as e:
        raise KeyframeError(f"keyframes must be numbers, an array of shape (K, 8): {e}") from None
    if kf.ndim != 2 or kf.shape[1] != 8 or kf.shape[0] < 1:
        raise KeyframeError(
            f"keyframes must have shape (K, 8) with K >= 1, rows {list(KEYFRAME_COLUMNS)}; "
            f"got shape {kf.shape}")
    bad = ~np.isfinite(kf)
    if bad.any():
        k, j = np.argwhere(bad)[0]
        raise KeyframeError(f"keyframe {k} column {KEYFRAME_COLUMNS[j]!r} is {kf[k, j]} (must be finite)")
    norms = np.linalg.norm(kf[:, 3:7], axis=1)
    off = np.abs(norms - 1.0) > UNIT_QUAT_TOL
    if off.any():
        k = int(np.argmax(off))
        raise KeyframeError(f"keyframe {k} quaternion has norm {norms[k]:.9f}, not 1 "
                            "(normalise it; convention [x, y, z, w])")
    g = kf[:, 7]
    if not np.all((g == 0.0) | (g == 1.0)):
        k = int(np.argmax((g != 0.0) & (g != 1.0)))
        raise KeyframeError(f"keyframe {k} gripper is {g[k]}; it must be 0 (open) or 1 (closed)")
    kf.setflags(write=False)
    return kf


def poses_to_keyframes(X_WE, gripper) -> np.ndarray:
    """Keyframes (K, 8) from end-effector poses and gripper states.

    Parameters
    ----------
    X_WE : array_like of shape (K, 4, 4)
        End-effector poses in the world, metres.
    gripper : array_like of shape (K,)
        0 (open) or 1 (closed); bools are accepted.

    Returns
    -------
    ndarray of shape (K, 8)
        ``[x, y, z, qx, qy, qz, qw, g]``. Convention: quaternions are [x, y, z, w], canonical
        sign (``w >= 0``).
    """
    from .rotations import matrix_to_pose

    X_WE = np.asarray(X_WE, dtype=float)
    if X_WE.ndim != 3 or X_WE.shape[1:] != (4, 4):
        raise KeyframeError(f"X_WE must have shape (K, 4, 4), got {X_WE.shape}")
    g = np.asarray(gripper, dtype=float).reshape(-1)
    if g.shape[0] != X_WE.shape[0]:
        raise KeyframeError(f"{X_WE.shape[0]} poses but {g.shape[0]} gripper states; give one per pose")
    position, quat = matrix_to_pose(X_WE)
    return check_keyframes(np.concatenate([position, quat, g[:, None]], axis=1))


def keyframes_to_poses(keyframes) -> Tuple[np.ndarray, np.ndarray]:
    """End-effector poses and gripper states from keyframes (K, 8).

    Returns
    -------
    X_WE : ndarray of shape (K, 4, 4)
    gripper : ndarray of shape (K,), int
        0 open, 1 closed.
    """
    from .rotations import pose_to_matrix

    kf = check_keyframes(keyframes)
    return pose_to_matrix(kf[:, :3], kf[:, 3:7]), kf[:, 7].astype(int)


# -- stages (thesis 5.1) --------------------------------------------------------------------

def gripper_changes(keyframes) -> np.ndarray:
    """Which keyframes change the gripper state.

    Parameters
    ----------
    keyframes : array_like of shape (K, 8)
        Rows ``[x, y, z, qx, qy, qz, qw, g]``. Convention: quaternions are [x, y, z, w].

    Returns
    -------
    ndarray of shape (K,), bool
        True at keyframe ``k >= 1`` when its gripper ``g[k]`` differs from ``g[k - 1]``; keyframe
        0 is never a change (the gripper before it is not part of the trajectory).

    Examples
    --------
    >>> kf = np.tile([0.5, 0.0, 0.5, 1.0, 0.0, 0.0, 0.0, 0.0], (5, 1))
    >>> kf[2:4, 7] = 1
    >>> gripper_changes(kf).tolist()
    [False, False, True, False, True]
    """
    g = check_keyframes(keyframes)[:, 7]
    return np.concatenate([[False], g[1:] != g[:-1]])


def check_stage_starts(starts, n_keyframes: int) -> Tuple[int, ...]:
    """Check and return the first keyframe of each stage.

    Parameters
    ----------
    starts : sequence of int, length n >= 1
    n_keyframes : int
        K, the trajectory's length.

    Returns
    -------
    tuple of int
        ``starts``: 0 first, then strictly increasing, each below K (every stage holds at least
        one keyframe).

    Raises
    ------
    StageError
        Naming the first stage at fault in :attr:`StageError.index`.
    """
    starts = list(starts)
    if not starts:
        raise StageError(0, "a demonstration has at least one stage, starting at keyframe 0")
    for i, start in enumerate(starts):
        if not isinstance(start, (int, np.integer)) or isinstance(start, (bool, np.bool_)):
            raise StageError(i, f"stage {i} starts at {start!r}; a start is a keyframe index (an integer)")
        if i == 0 and start != 0:
            raise StageError(0, f"stage 0 starts at keyframe {start}; it must start at 0")
        if i > 0 and start <= starts[i - 1]:
            raise StageError(i, f"stage {i} starts at keyframe {start}, not after stage {i - 1}'s "
                             f"{starts[i - 1]}; starts must strictly increase")
        if start >= n_keyframes:
            raise StageError(i, f"stage {i} starts at keyframe {start} but there are only "
                             f"{n_keyframes} keyframes (0 to {n_keyframes - 1}); a stage holds at least one")
    return tuple(int(v) for v in starts)


@dataclass(frozen=True)
class StageSplit:
    """Where the stages of a trajectory begin, and why (:func:`split_stages`).

    Attributes
    ----------
    starts : tuple of int
        First keyframe of each stage; ``starts[0] == 0``.
    causes : tuple of str
        Why each stage begins there: ``"start"`` (stage 0), ``"gripper closed"``,
        ``"gripper opened"`` or ``"cut"`` (a cut by hand).
    n_keyframes : int
        K.
    """

    starts: Tuple[int, ...]
    causes: Tuple[str, ...]
    n_keyframes: int

    def __len__(self) -> int:
        return len(self.starts)

    @property
    def ranges(self) -> Tuple[range, ...]:
        """The keyframe indices of each stage."""
        ends = self.starts[1:] + (self.n_keyframes,)
        return tuple(range(a, b) for a, b in zip(self.starts, ends))


def split_stages(keyframes, cut=None, at_gripper: bool = True) -> StageSplit:
    """Split a trajectory into stages at gripper changes and cuts by hand (thesis 5.1).

    The thesis segments a demonstration "every time the object of interest changes", which
    "generally happens when the gripper closes ... or when the gripper opens", and at test time
    executes a stage "until the moment the gripper state changes", then captures a new live view,
    aligns to the next stage's context and resumes "from the key frame step we stopped at".

    We put the boundary at the first keyframe *after* a change: when keyframe ``c`` changes the
    gripper, stage n ends with ``c`` and stage n + 1 starts at ``c + 1``. A keyframe's gripper
    state is applied once its pose is reached (:func:`litebot.record.replay`), so keyframe ``c``
    is the grasp (or the release) itself and belongs with the approach that leads to it; the arm
    is then aligned to the next object of interest before it moves towards it, with the grasped
    object already in hand. Starting the stage at ``c`` instead would align, and move the hand,
    before closing the fingers. A change at the last keyframe starts no stage: nothing is left to
    execute after it.

    Parameters
    ----------
    keyframes : array_like of shape (K, 8)
        Rows ``[x, y, z, qx, qy, qz, qw, g]``. Convention: quaternions are [x, y, z, w].
    cut : array_like of shape (K,), bool, optional
        True at each keyframe where the demonstrator cut a stage by hand: a stage starts at that
        keyframe (a cut at keyframe 0 is stage 0's start and changes nothing).
    at_gripper : bool
        Start a stage after each gripper change; False keeps only the cuts.

    Returns
    -------
    StageSplit

    Examples
    --------
    Close at keyframe 2, open at keyframe 4 (a pick and a place):

    >>> kf = np.tile([0.5, 0.0, 0.5, 1.0, 0.0, 0.0, 0.0, 0.0], (6, 1))
    >>> kf[2:4, 7] = 1
    >>> split = split_stages(kf)
    >>> split.starts, split.causes
    ((0, 3, 5), ('start', 'gripper closed', 'gripper opened'))
    >>> [list(r) for r in split.ranges]
    [[0, 1, 2], [3, 4], [5]]
    """
    kf = check_keyframes(keyframes)
    K = kf.shape[0]
    causes = {0: "start"}
    if cut is not None:
        flags = np.asarray(cut, dtype=bool).reshape(-1)
        if flags.shape[0] != K:
            raise ValueError(f"cut has {flags.shape[0]} flags for {K} keyframes; give one per keyframe")
        causes.update({int(k): "cut" for k in np.flatnonzero(flags) if k > 0})
    if at_gripper:
        for c in np.flatnonzero(gripper_changes(kf)):
            if c + 1 < K:  # a change at the last keyframe leaves nothing to execute
                causes[int(c) + 1] = "gripper closed" if kf[c, 7] else "gripper opened"
    starts = tuple(sorted(causes))
    return StageSplit(starts, tuple(causes[k] for k in starts), K)


@dataclass(frozen=True, eq=False)
class Stage:
    """One stage of a demonstration: where it starts and what the wrist camera saw (thesis 5.1).

    Attributes
    ----------
    start : int
        Index of its first keyframe (0 for the first stage).
    context : Observation
        ``Sigma_n``: the wrist capture the arm is aligned to before this stage's keyframes run.

    Notes
    -----
    Compared through :func:`demos_equal` (an Observation holds arrays, so ``==`` is identity).
    """

    start: int
    context: Observation


def context_files(stage: int) -> Tuple[str, str]:
    """The npz and png file names of stage ``stage``'s context.

    Stage 0 keeps version 1's names so the shipped folders need no change.

    >>> context_files(0), context_files(2)
    (('context.npz', 'context.png'), ('context-2.npz', 'context-2.png'))
    """
    if stage == 0:
        return NPZ_FILE, PNG_FILE
    return f"context-{stage}.npz", f"context-{stage}.png"


# -- the demonstration -----------------------------------------------------------------------

@dataclass(frozen=True)
class DemoMeta:
    """Where a demonstration came from.

    Attributes
    ----------
    format_version : int
        Version of the files it was read from (:data:`FORMAT_VERSION` for one made in memory).
        :func:`save` always writes :data:`FORMAT_VERSION`, so it describes the files, not the
        demonstration, and equality ignores it: a version-1 folder saved again compares equal.
    renderer : str
        Renderer of the context image (``"egl"``, ``"tiny"`` or a real camera's name): colours
        differ between renderers, so images are only compared within one.
    image_size : (int, int)
        Context image (width, height) in pixels.
    created : str
        ISO 8601 time of recording, UTC.
    litebot_version : str
        ``litebot.__version__`` that recorded it.
    notes : str
        Free-form text: how it was made.
    extra : dict
        Free-form JSON-serialisable details (the recorder stores its action log here).
    """

    renderer: str
    image_size: Tuple[int, int]
    created: str = ""
    litebot_version: str = __version__
    notes: str = ""
    extra: dict = field(default_factory=dict)
    format_version: int = field(default=FORMAT_VERSION, compare=False)

    def __post_init__(self):
        object.__setattr__(self, "image_size", tuple(int(v) for v in self.image_size))
        # what demo.json will hold, so a save/load round trip compares equal
        object.__setattr__(self, "extra", json.loads(json.dumps(self.extra, default=_jsonable)))


@dataclass(frozen=True, eq=False)
class Demonstration:
    """A human demonstration, ``Delta = [tau, Sigma]`` (thesis 3.2.3-3.2.4), in one or more
    stages (thesis 5.1).

    Attributes
    ----------
    name : str
        Unique within a corpus; also the folder name it is usually saved under.
    task : str
        What it demonstrates (one of ``litebot.scenes.TASK_NAMES``).
    keyframes : ndarray of shape (K, 8)
        ``[x, y, z, qx, qy, qz, qw, g]`` per keyframe, world frame, metres, as recorded.
        Convention: quaternions are [x, y, z, w].
    context : Observation
        ``Sigma``: the wrist capture taken just before the first keyframe; the first stage's.
    meta : DemoMeta
    later_stages : tuple of Stage
        The stages after the first, in order (thesis 5.1); empty for a single-stage task. With
        stage 0 their starts must pass :func:`check_stage_starts`. :attr:`stages` is all of them.
        Stage 0 is not stored twice, so ``dataclasses.replace(demo, context=...)`` changes it.

    Notes
    -----
    Compare two demonstrations with :func:`demos_equal` (``==`` does the same, exactly).
    """

    name: str
    task: str
    keyframes: np.ndarray
    context: Observation
    meta: DemoMeta
    later_stages: Tuple[Stage, ...] = ()

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name or "/" in self.name or self.name.startswith("."):
            raise ValueError(f"name must be a non-empty string without '/' or a leading '.', got {self.name!r}")
        if not isinstance(self.task, str) or not self.task:
            raise ValueError(f"task must be a non-empty string, got {self.task!r}")
        object.__setattr__(self, "keyframes", check_keyframes(self.keyframes))
        later = tuple(self.later_stages)
        if not all(isinstance(s, Stage) for s in later):
            raise TypeError("later_stages must be Stage(start, context) objects")
        check_stage_starts([0] + [s.start for s in later], len(self.keyframes))
        object.__setattr__(self, "later_stages", later)

    @classmethod
    def from_poses(cls, name: str, task: str, X_WE, gripper, context: Observation,
                   meta: Optional[DemoMeta] = None, notes: str = "", extra: Optional[dict] = None,
                   later_stages: Sequence[Stage] = ()):
        """Build from poses (K, 4, 4) and gripper states (K,); metadata from the context."""
        if meta is None:
            meta = make_meta(context, notes=notes, extra=extra)
        return cls(name, task, poses_to_keyframes(X_WE, gripper), context, meta, tuple(later_stages))

    def __len__(self) -> int:
        return int(self.keyframes.shape[0])

    def __eq__(self, other):
        if not isinstance(other, Demonstration):
            return NotImplemented
        return demos_equal(self, other)

    __hash__ = None

    @property
    def poses(self) -> np.ndarray:
        """End-effector poses X_WE of the keyframes, ndarray of shape (K, 4, 4)."""
        return keyframes_to_poses(self.keyframes)[0]

    @property
    def gripper(self) -> np.ndarray:
        """Gripper state of each keyframe, ndarray of shape (K,), 0 open / 1 closed."""
        return self.keyframes[:, 7].astype(int)

    @property
    def view(self) -> np.ndarray:
        """The context's view matrix V, the thesis's stored extrinsics (3.2.4)."""
        return self.context.view

    @property
    def stages(self) -> Tuple[Stage, ...]:
        """Every stage, ``(Stage(0, context),) + later_stages`` (thesis 5.1)."""
        return (Stage(0, self.context),) + self.later_stages

    def stage_range(self, stage: int) -> range:
        """The keyframe indices of stage ``stage``: from its start to the next stage's.

        Raises
        ------
        IndexError
            If there is no such stage.
        """
        if not 0 <= stage < len(self.stages):
            raise IndexError(f"stage {stage} of a demonstration with {len(self.stages)} stage(s)")
        end = self.stages[stage + 1].start if stage + 1 < len(self.stages) else len(self)
        return range(self.stages[stage].start, end)


def make_meta(context: Observation, notes: str = "", extra: Optional[dict] = None) -> DemoMeta:
    """Metadata for a demonstration recorded now with ``context``."""
    created = datetime.datetime.now(datetime.timezone.utc).replace(microsecond=0).isoformat()
    return DemoMeta(renderer=context.renderer, image_size=tuple(int(v) for v in context.size),
                    created=created, notes=notes, extra=dict(extra or {}))


def _array_equal(a, b, atol):
    if a is None or b is None:
        return a is None and b is None
    a, b = np.asarray(a), np.asarray(b)
    if a.shape != b.shape or a.dtype.kind != b.dtype.kind:
        return False
    if atol == 0.0 or a.dtype.kind not in "fc":
        return bool(np.array_equal(a, b))
    return bool(np.allclose(a, b, rtol=0.0, atol=atol))


def _observations_equal(ca: Observation, cb: Observation, atol: float) -> bool:
    arrays = [(getattr(ca, k), getattr(cb, k)) for k in
              ("rgb", "depth", "segmentation", "view", "projection", "K", "X_WC", "X_WE")]
    return (ca.renderer == cb.renderer and ca.near == cb.near and ca.far == cb.far
            and ca.meta == cb.meta and all(_array_equal(x, y, atol) for x, y in arrays))


def demos_equal(a: Demonstration, b: Demonstration, atol: float = 0.0) -> bool:
    """Whether two demonstrations hold the same name, task, keyframes, stages (their starts and
    contexts, the first being the context) and metadata (but for ``meta.format_version``).

    Parameters
    ----------
    atol : float
        Tolerance on float arrays; 0 asks for exact equality (a save/load round trip is exact).
    """
    return (a.name == b.name and a.task == b.task and a.meta == b.meta
            and _array_equal(a.keyframes, b.keyframes, atol)
            and [s.start for s in a.stages] == [s.start for s in b.stages]
            and all(_observations_equal(sa.context, sb.context, atol)
                    for sa, sb in zip(a.stages, b.stages)))


# -- writing ---------------------------------------------------------------------------------

def _jsonable(value):
    """:func:`json.dumps`'s ``default`` hook for demo.json: numpy values and tuples, nothing else."""
    try:
        return to_jsonable(value, dataclasses=False, strict=True)
    except NotJsonableError:
        raise TypeError(f"cannot store {type(value).__name__} in demo.json; use numbers, strings, "
                        "lists, dicts") from None


def _context_json(c: Observation, stage: int) -> dict:
    npz_name, png_name = context_files(stage)
    return {
        "arrays": npz_name,
        "image": png_name,
        "has_segmentation": c.segmentation is not None,
        "image_size": list(c.size),
        "view": np.asarray(c.view, float).tolist(),
        "projection": np.asarray(c.projection, float).tolist(),
        "K": np.asarray(c.K, float).tolist(),
        "X_WC": np.asarray(c.X_WC, float).tolist(),
        "X_WE": np.asarray(c.X_WE, float).tolist(),
        "renderer": c.renderer,
        "near": float(c.near),
        "far": float(c.far),
        "meta": c.meta,
    }


def _to_json(demo: Demonstration) -> dict:
    m = demo.meta
    later = [{"start": s.start, "context": _context_json(s.context, i)}
             for i, s in enumerate(demo.later_stages, start=1)]
    return {
        "format": FORMAT_NAME,
        "format_version": FORMAT_VERSION,
        "name": demo.name,
        "task": demo.task,
        "keyframes": {"columns": list(KEYFRAME_COLUMNS), "values": demo.keyframes.tolist()},
        "context": _context_json(demo.context, 0),
        "stages": [{"start": 0}] + later,
        "meta": {"renderer": m.renderer, "image_size": list(m.image_size), "created": m.created,
                 "litebot_version": m.litebot_version, "notes": m.notes, "extra": m.extra},
    }


def _fsync_write(path: Path, data: bytes) -> None:
    with open(path, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())


def _write_npz(path: Path, context: Observation) -> None:
    arrays = {"rgb": np.ascontiguousarray(context.rgb, dtype=np.uint8),
              "depth": np.ascontiguousarray(context.depth, dtype=np.float32)}
    if context.segmentation is not None:
        arrays["segmentation"] = np.ascontiguousarray(context.segmentation, dtype=np.int32)
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays)
    _fsync_write(path, buffer.getvalue())


def _write_png(path: Path, rgb: np.ndarray) -> None:
    from PIL import Image

    buffer = io.BytesIO()
    Image.fromarray(np.asarray(rgb, dtype=np.uint8)).save(buffer, format="PNG", optimize=True)
    _fsync_write(path, buffer.getvalue())


def _write_json(path: Path, data: dict) -> None:
    text = json.dumps(data, indent=1, allow_nan=False, default=_jsonable)
    _fsync_write(path, (text + "\n").encode())


def _check_context_for_save(demo: Demonstration) -> None:
    first = demo.context
    for i, stage in enumerate(demo.stages):
        c, what = stage.context, "context" if i == 0 else f"stage {i}'s context"
        h, w = c.rgb.shape[:2]
        if c.rgb.shape != (h, w, 3) or c.depth.shape != (h, w):
            raise ValueError(f"{what} rgb {c.rgb.shape} and depth {c.depth.shape} must be (H, W, 3) and (H, W)")
        if c.segmentation is not None and np.shape(c.segmentation) != (h, w):
            raise ValueError(f"{what} segmentation {np.shape(c.segmentation)} must be ({h}, {w})")
        if not np.all(np.isfinite(c.depth)):
            raise ValueError(f"{what} depth holds NaN or inf; capture it again")
        if c.size != first.size or c.renderer != first.renderer:
            raise ValueError(f"{what} is {c.size[0]}x{c.size[1]} from {c.renderer!r} but stage 0's is "
                             f"{first.size[0]}x{first.size[1]} from {first.renderer!r}; capture every "
                             "stage with the same camera settings")


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def save(demo: Demonstration, folder) -> Path:
    """Write ``demo`` as a folder (``demo.json``, ``context.npz``, ``context.png``, and
    ``context-<n>.npz``, ``context-<n>.png`` for each later stage n), format version 2.

    The files go to a hidden temporary folder beside ``folder``, each flushed to disk, and the
    folder is then renamed into place. An existing demonstration at ``folder`` is first renamed
    aside and deleted only once the new one is in place, so a save interrupted at any point
    leaves either the old demonstration or the new one, never half of one.

    Parameters
    ----------
    demo : Demonstration
    folder : str or Path
        The demonstration's folder, e.g. ``data/demos/mug``; its parent is created if needed.

    Returns
    -------
    Path
        ``folder``.

    Raises
    ------
    FileExistsError
        If ``folder`` exists and is not a demonstration (it has no ``demo.json``): it is never
        overwritten.
    ValueError
        If a context's arrays are malformed, or a later stage's context differs from the first's
        in image size or renderer; nothing is written.
    """
    folder = Path(folder)
    _check_context_for_save(demo)
    data = _to_json(demo)
    json.dumps(data, allow_nan=False, default=_jsonable)  # fail before touching the disk
    if folder.exists() and not (folder / JSON_FILE).is_file():
        raise FileExistsError(f"{folder} exists and is not a demonstration (no {JSON_FILE}); "
                              "choose another folder or remove it yourself")
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{folder.name}.saving-", dir=folder.parent))
    os.chmod(tmp, 0o777 & ~_umask())  # mkdtemp makes it private; a demonstration is not
    try:
        for i, stage in enumerate(demo.stages):
            npz_name, png_name = context_files(i)
            _write_npz(tmp / npz_name, stage.context)
            _write_png(tmp / png_name, stage.context.rgb)
        _write_json(tmp / JSON_FILE, data)
        if folder.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{folder.name}.replaced-", dir=folder.parent))
            try:
                os.rename(folder, old / "demo")
            except BaseException:
                shutil.rmtree(old, ignore_errors=True)
                raise
            try:
                os.rename(tmp, folder)
            except BaseException:
                os.rename(old / "demo", folder)  # put the previous demonstration back
                shutil.rmtree(old, ignore_errors=True)
                raise
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.rename(tmp, folder)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return folder


# -- reading ---------------------------------------------------------------------------------

def _get(data: dict, key: str, path: Path, where: str = ""):
    name = f"{where}.{key}" if where else key
    if not isinstance(data, dict) or key not in data:
        raise DemoFormatError(path, name, "missing")
    return data[key], name


def _matrix(value, shape, path, name, rigid=False) -> np.ndarray:
    try:
        M = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise DemoFormatError(path, name, f"must be a {shape[0]}x{shape[1]} matrix of numbers") from None
    if M.shape != shape:
        raise DemoFormatError(path, name, f"has shape {M.shape}, expected {shape}")
    if not np.all(np.isfinite(M)):
        raise DemoFormatError(path, name, "holds NaN or inf")
    if rigid:
        R = M[:3, :3]
        if (np.abs(M[3] - [0, 0, 0, 1]).max() > RIGID_TOL or np.abs(R.T @ R - np.eye(3)).max() > RIGID_TOL
                or abs(np.linalg.det(R) - 1.0) > RIGID_TOL):
            raise DemoFormatError(path, name, "is not a rigid transform (rotation block orthonormal, "
                                  "bottom row [0, 0, 0, 1])")
    return M


def _string(value, path, name, empty_ok=False) -> str:
    if not isinstance(value, str) or (not empty_ok and not value):
        raise DemoFormatError(path, name, f"must be a {'' if empty_ok else 'non-empty '}string, got {value!r}")
    return value


def _size(value, path, name) -> Tuple[int, int]:
    if (not isinstance(value, list) or len(value) != 2
            or not all(isinstance(v, int) and not isinstance(v, bool) and v > 0 for v in value)):
        raise DemoFormatError(path, name, f"must be [width, height] in pixels, got {value!r}")
    return int(value[0]), int(value[1])


def _read_json(path: Path) -> dict:
    if not path.is_file():
        raise DemoFormatError(path, "(file)", "missing")
    try:
        data = json.loads(path.read_text())
    except UnicodeDecodeError:
        raise DemoFormatError(path, "(file)", "is not UTF-8 text") from None
    except json.JSONDecodeError as e:
        raise DemoFormatError(path, "(file)", f"is not valid JSON ({e.msg} at line {e.lineno}, "
                              f"column {e.colno})") from None
    if not isinstance(data, dict):
        raise DemoFormatError(path, "(file)", "must hold a JSON object")
    return data


def _check_version(data: dict, path: Path) -> int:
    fmt, name = _get(data, "format", path)
    if fmt != FORMAT_NAME:
        raise DemoFormatError(path, name, f"is {fmt!r}, expected {FORMAT_NAME!r}")
    version, name = _get(data, "format_version", path)
    if not isinstance(version, int) or isinstance(version, bool):
        raise DemoFormatError(path, name, f"must be an integer, got {version!r}")
    if version > FORMAT_VERSION:
        raise DemoFormatError(path, name, f"is {version}, newer than this litebot reads "
                              f"({FORMAT_VERSION}); upgrade litebot")
    if version not in READ_VERSIONS:
        raise DemoFormatError(path, name, f"is {version}, not a known version (this litebot reads "
                              f"{', '.join(map(str, READ_VERSIONS))})")
    return version


def _read_npz(path: Path, size: Tuple[int, int], has_segmentation: bool) -> dict:
    if not path.is_file():
        raise DemoFormatError(path, "(file)", "missing")
    w, h = size
    expected = {"rgb": ((h, w, 3), np.uint8), "depth": ((h, w), np.float32)}
    if has_segmentation:
        expected["segmentation"] = ((h, w), np.int32)
    out = {}
    try:
        with np.load(path, allow_pickle=False) as npz:
            for key, (shape, dtype) in expected.items():
                if key not in npz.files:
                    raise DemoFormatError(path, key, f"missing (the file has {sorted(npz.files)})")
                a = npz[key]
                if a.shape != shape:
                    raise DemoFormatError(path, key, f"has shape {a.shape}, expected {shape} "
                                          f"(demo.json says the image is {w}x{h})")
                if a.dtype != dtype:
                    raise DemoFormatError(path, key, f"has dtype {a.dtype}, expected {np.dtype(dtype)}")
                out[key] = a
    except DemoFormatError:
        raise
    except Exception as e:  # zipfile.BadZipFile, EOFError, zlib.error, ValueError: all mean damaged
        raise DemoFormatError(path, "(file)", f"cannot be read as an npz archive, probably truncated "
                              f"or damaged ({type(e).__name__}: {e})") from None
    if not np.all(np.isfinite(out["depth"])) or np.any(out["depth"] < 0):
        raise DemoFormatError(path, "depth", "holds NaN, inf or negative values (metres expected)")
    return out


def _check_png(path: Path, size: Tuple[int, int]) -> None:
    from PIL import Image, UnidentifiedImageError

    if not path.is_file():
        raise DemoFormatError(path, "(file)", "missing")
    try:
        with Image.open(path) as image:
            got = image.size
            image.verify()
    except (UnidentifiedImageError, OSError, SyntaxError) as e:
        raise DemoFormatError(path, "(file)", f"is not a readable PNG ({e})") from None
    if tuple(got) != tuple(size):
        raise DemoFormatError(path, "(image size)", f"is {got[0]}x{got[1]}, expected {size[0]}x{size[1]}")


@dataclass(frozen=True)
class _ContextFields:
    """What demo.json says of one context, checked, before its files are read."""

    where: str  # its JSON key path, for messages
    size: Tuple[int, int]
    has_segmentation: bool
    matrices: dict
    renderer: str
    near: float
    far: float
    meta: dict


def _context_fields(ctx, jpath: Path, cw: str, stage: int, version: int) -> _ContextFields:
    if not isinstance(ctx, dict):
        raise DemoFormatError(jpath, cw, "must be a JSON object")
    if version >= 2:  # version 1 named no image file and read context.npz whatever "arrays" said
        for key, expected in zip(("arrays", "image"), context_files(stage)):
            value, fname = _get(ctx, key, jpath, cw)
            if value != expected:
                raise DemoFormatError(jpath, fname, f"is {value!r}; stage {stage}'s file is {expected!r}")
    size = _size(_get(ctx, "image_size", jpath, cw)[0], jpath, f"{cw}.image_size")
    has_seg, sname = _get(ctx, "has_segmentation", jpath, cw)
    if not isinstance(has_seg, bool):
        raise DemoFormatError(jpath, sname, f"must be true or false, got {has_seg!r}")
    mats = {}
    for key, shape, rigid in (("view", (4, 4), False), ("projection", (4, 4), False),
                              ("K", (3, 3), False), ("X_WC", (4, 4), True), ("X_WE", (4, 4), True)):
        value, mname = _get(ctx, key, jpath, cw)
        mats[key] = _matrix(value, shape, jpath, mname, rigid=rigid)
    if np.abs(mats["view"] - view_matrix_from_pose(mats["X_WC"])).max() > VIEW_TOL:
        raise DemoFormatError(jpath, f"{cw}.view", f"disagrees with {cw}.X_WC (the view matrix must be "
                              "view_matrix_from_pose(X_WC))")
    renderer = _string(_get(ctx, "renderer", jpath, cw)[0], jpath, f"{cw}.renderer")
    near, far = (_get(ctx, k, jpath, cw)[0] for k in ("near", "far"))
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v) for v in (near, far)) \
            or not 0 < near < far:
        raise DemoFormatError(jpath, f"{cw}.near/far", f"need finite 0 < near < far, got {near!r}, {far!r}")
    cmeta, cmname = _get(ctx, "meta", jpath, cw)
    if not isinstance(cmeta, dict):
        raise DemoFormatError(jpath, cmname, "must be a JSON object")
    return _ContextFields(cw, size, has_seg, mats, renderer, float(near), float(far), cmeta)


def _load_context(fields: _ContextFields, folder: Path, stage: int,
                  segmentation: bool = True) -> Observation:
    """Read one context's npz (its segmentation only if ``segmentation``) and check its png
    against what demo.json said of it."""
    npz_name, png_name = context_files(stage)
    arrays = _read_npz(folder / npz_name, fields.size, fields.has_segmentation and segmentation)
    _check_png(folder / png_name, fields.size)
    m = fields.matrices
    return Observation(rgb=arrays["rgb"], depth=arrays["depth"], segmentation=arrays.get("segmentation"),
                       view=m["view"], projection=m["projection"], K=m["K"], X_WC=m["X_WC"],
                       X_WE=m["X_WE"], renderer=fields.renderer, near=fields.near, far=fields.far,
                       meta=fields.meta)


def _stage_entries(data: dict, jpath: Path, version: int, n_keyframes: int) -> list:
    """The (start, context fields) of the stages after the first, their starts checked."""
    if version < 2:
        return []
    entries, sw = _get(data, "stages", jpath)
    if not isinstance(entries, list) or not entries:
        raise DemoFormatError(jpath, sw, 'must be a non-empty list, [{"start": 0}, ...]')
    starts = []
    for i, entry in enumerate(entries):
        starts.append(_get(entry, "start", jpath, f"{sw}[{i}]")[0])
    if "context" in entries[0]:
        raise DemoFormatError(jpath, f"{sw}[0].context", "stage 0's context is the top-level "
                              "'context'; remove this key")
    try:
        check_stage_starts(starts, n_keyframes)
    except StageError as e:
        raise DemoFormatError(jpath, f"{sw}[{e.index}].start", str(e)) from None
    return [(starts[i], _context_fields(_get(entries[i], "context", jpath, f"{sw}[{i}]")[0], jpath,
                                        f"{sw}[{i}].context", i, version))
            for i in range(1, len(entries))]


def _check_same_camera(jpath: Path, where: str, size, renderer: str, first: _ContextFields,
                       whose: str) -> None:
    if tuple(size) != first.size:
        raise DemoFormatError(jpath, f"{where}.image_size", f"is {list(size)} but {whose} is "
                              f"{list(first.size)}")
    if renderer != first.renderer:
        raise DemoFormatError(jpath, f"{where}.renderer", f"is {renderer!r} but {whose} is {first.renderer!r}")


def load(folder, segmentation: bool = True) -> Demonstration:
    """Read and check a demonstration folder written by :func:`save`, format version 1 or 2.

    Every field is checked: the format name and version, shapes and dtypes of the arrays,
    finite values, rigid poses, the view matrix against the camera pose, unit quaternions and
    gripper values in {0, 1}, image sizes across the files; for version 2 also the stages:
    starts 0 first, strictly increasing, within the keyframes, and each later stage's context,
    whose image size and renderer must be the first's. A version-1 folder is one stage.

    Parameters
    ----------
    folder : str or Path
    segmentation : bool
        Read the contexts' segmentation images (when recorded). ``False`` leaves
        ``Observation.segmentation`` None and saves 4 bytes a pixel a stage (4 MiB at 1024 px):
        only the sim-only segmentation filter reads them (``Config.needs_segmentation``).

    Returns
    -------
    Demonstration

    Raises
    ------
    DemoFormatError
        On any problem, naming the file and the field (a missing file, bad JSON, a missing
        field, a truncated npz, a wrong shape or dtype, NaN, a non-unit quaternion, a gripper of
        0.5, a format version from a newer litebot, a stage starting out of order or beyond the
        keyframes, a missing ``context-<n>.npz``, ...).
    """
    folder = Path(folder)
    jpath = folder / JSON_FILE
    data = _read_json(jpath)
    version = _check_version(data, jpath)
    name = _string(_get(data, "name", jpath)[0], jpath, "name")
    task = _string(_get(data, "task", jpath)[0], jpath, "task")

    kf_data, where = _get(data, "keyframes", jpath)
    columns, cname = _get(kf_data, "columns", jpath, where)
    if columns != list(KEYFRAME_COLUMNS):
        raise DemoFormatError(jpath, cname, f"is {columns!r}, expected {list(KEYFRAME_COLUMNS)}")
    values, vname = _get(kf_data, "values", jpath, where)
    try:
        keyframes = check_keyframes(values)
    except KeyframeError as e:
        raise DemoFormatError(jpath, vname, str(e)) from None

    ctx, cw = _get(data, "context", jpath)
    first = _context_fields(ctx, jpath, cw, 0, version)
    later = _stage_entries(data, jpath, version, len(keyframes))

    m, mw = _get(data, "meta", jpath)
    meta = DemoMeta(
        renderer=_string(_get(m, "renderer", jpath, mw)[0], jpath, f"{mw}.renderer"),
        image_size=_size(_get(m, "image_size", jpath, mw)[0], jpath, f"{mw}.image_size"),
        created=_string(_get(m, "created", jpath, mw)[0], jpath, f"{mw}.created", empty_ok=True),
        litebot_version=_string(_get(m, "litebot_version", jpath, mw)[0], jpath, f"{mw}.litebot_version"),
        notes=_string(_get(m, "notes", jpath, mw)[0], jpath, f"{mw}.notes", empty_ok=True),
        extra=_get(m, "extra", jpath, mw)[0],
        format_version=version)
    if not isinstance(meta.extra, dict):
        raise DemoFormatError(jpath, f"{mw}.extra", "must be a JSON object")
    _check_same_camera(jpath, mw, meta.image_size, meta.renderer, first, "the context's")
    for _, fields in later:  # one camera: the stages' images are compared with live ones alike
        _check_same_camera(jpath, fields.where, fields.size, fields.renderer, first, "stage 0's")

    context = _load_context(first, folder, 0, segmentation)
    later_stages = tuple(Stage(start, _load_context(fields, folder, i, segmentation))
                         for i, (start, fields) in enumerate(later, start=1))
    try:
        return Demonstration(name, task, keyframes, context, meta, later_stages)
    except ValueError as e:
        raise DemoFormatError(jpath, "name", str(e)) from None


# -- corpora ---------------------------------------------------------------------------------

@dataclass(frozen=True)
class Corpus:
    """The demonstrations found under a folder, and the folders skipped.

    Attributes
    ----------
    root : Path
    demos : tuple of Demonstration
        Sorted by folder path.
    skipped : tuple of (Path, str)
        Each folder that looked like a demonstration but could not be used, and why.
    """

    root: Path
    demos: Tuple[Demonstration, ...]
    skipped: Tuple[Tuple[Path, str], ...] = ()

    def __len__(self) -> int:
        return len(self.demos)

    def __iter__(self):
        return iter(self.demos)

    @property
    def names(self) -> Tuple[str, ...]:
        return tuple(d.name for d in self.demos)

    def __getitem__(self, name: str) -> Demonstration:
        for demo in self.demos:
            if demo.name == name:
                return demo
        raise KeyError(f"no demonstration named {name!r} under {self.root}; it has {list(self.names)}")


def _candidates(root: Path):
    """Folders under ``root`` holding any demonstration file, and leftovers of interrupted saves."""
    found, leftovers = [], []
    for here, dirs, files in os.walk(root):
        here_path = Path(here)
        leftovers += [here_path / d for d in dirs if ".saving-" in d or ".replaced-" in d]
        dirs[:] = sorted(d for d in dirs if not d.startswith("."))
        if any(f in files for f in DEMO_FILES):
            found.append(here_path)
            dirs[:] = []  # a demonstration holds no demonstrations
    return sorted(found), sorted(leftovers)


def load_corpus(folder, segmentation: bool = True) -> Corpus:
    """Read every demonstration under ``folder`` (recursively), skipping, and reporting, the bad.

    A folder is taken for a demonstration when it holds any of ``demo.json``, ``context.npz``
    or ``context.png``; one that fails :func:`load`, or repeats a name already read, is skipped
    with its reason. Hidden folders left by an interrupted :func:`save` are reported too.
    ``segmentation=False`` leaves the contexts' segmentation unread (see :func:`load`).

    Returns
    -------
    Corpus
        ``demos`` and ``skipped`` [(path, reason)].

    Warns
    -----
    CorpusWarning
        When anything was skipped, or nothing was found.

    Raises
    ------
    FileNotFoundError
        If ``folder`` is not a folder.
    """
    root = Path(folder)
    if not root.is_dir():
        raise FileNotFoundError(f"{root}: no such folder of demonstrations; record them with "
                                "data/record_demos.py or pass the folder that holds them")
    found, leftovers = _candidates(root)
    demos, skipped, seen = [], [], {}
    for path in found:
        try:
            demo = load(path, segmentation)
        except DemoFormatError as e:
            skipped.append((path, str(e)))
            continue
        if demo.name in seen:
            skipped.append((path, f"duplicate name {demo.name!r}, already read from {seen[demo.name]}"))
            continue
        seen[demo.name] = path
        demos.append(demo)
    skipped += [(p, "left by an interrupted save; safe to delete") for p in leftovers]
    if skipped:
        lines = "\n".join(f"  {p}: {why}" for p, why in skipped)
        warnings.warn(f"load_corpus({str(root)!r}) skipped {len(skipped)} folder(s):\n{lines}",
                      CorpusWarning, stacklevel=2)
    elif not demos:
        warnings.warn(f"load_corpus({str(root)!r}) found no demonstrations", CorpusWarning, stacklevel=2)
    return Corpus(root, tuple(demos), tuple(skipped))
