"""The one demonstration type, and its files on disk (thesis 3.2).

A demonstration is a trajectory and the context it was given in, ``Delta = [tau, Sigma]``
(thesis 3.2.3). The trajectory ``tau`` holds ``K`` keyframes, each the robot state of 3.2.1,
the 8-vector ``[x, y, z, qx, qy, qz, qw, g]``: the end-effector position (metres, world frame),
its orientation as a unit quaternion and the gripper state ``g`` in {0 open, 1 closed}. It holds
no environment state, because a trajectory encodes a skill, not a scene. The context ``Sigma``
(3.2.4) is the wrist RGB-D image captured just before the demonstration, with the camera's view
matrix ``V``; we keep the whole :class:`litebot.robot.Observation` (projection, intrinsics,
segmentation, camera and end-effector poses, renderer) because later steps use them.

On disk a demonstration is a folder::

    <name>/demo.json     format version, metadata, keyframes, the context's matrices
    <name>/context.npz   rgb (H, W, 3) uint8, depth (H, W) float32 metres, segmentation (H, W) int32
    <name>/context.png   the context image, for people browsing the folder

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
from typing import Optional, Tuple

import numpy as np

from . import __version__
from .camera import view_matrix_from_pose
from .jsonio import NotJsonableError, to_jsonable
from .robot import Observation

FORMAT_NAME = "litebot-demonstration"
FORMAT_VERSION = 1
KEYFRAME_COLUMNS = ("x", "y", "z", "qx", "qy", "qz", "qw", "g")
JSON_FILE = "demo.json"
NPZ_FILE = "context.npz"
PNG_FILE = "context.png"
DEMO_FILES = (JSON_FILE, NPZ_FILE, PNG_FILE)

UNIT_QUAT_TOL = 1e-6  # |q| must be 1 within this
RIGID_TOL = 1e-6  # rotation blocks orthonormal within this
VIEW_TOL = 1e-6  # the view matrix must agree with the camera pose within this

__all__ = [
    "FORMAT_VERSION", "KEYFRAME_COLUMNS", "DemoFormatError", "KeyframeError", "DemoMeta",
    "Demonstration", "Corpus", "CorpusWarning", "poses_to_keyframes", "keyframes_to_poses",
    "check_keyframes", "demos_equal", "save", "load", "load_corpus",
]


class KeyframeError(ValueError):
    """Keyframes that are not a (K, 8) array of finite robot states with unit quaternions and
    gripper values in {0, 1}."""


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


# -- the demonstration -----------------------------------------------------------------------

@dataclass(frozen=True)
class DemoMeta:
    """Where a demonstration came from.

    Attributes
    ----------
    format_version : int
        Version of the files' format (:data:`FORMAT_VERSION`).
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
    format_version: int = FORMAT_VERSION

    def __post_init__(self):
        object.__setattr__(self, "image_size", tuple(int(v) for v in self.image_size))
        # what demo.json will hold, so a save/load round trip compares equal
        object.__setattr__(self, "extra", json.loads(json.dumps(self.extra, default=_jsonable)))


@dataclass(frozen=True, eq=False)
class Demonstration:
    """A human demonstration, ``Delta = [tau, Sigma]`` (thesis 3.2.3-3.2.4).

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
        ``Sigma``: the wrist capture taken just before the first keyframe.
    meta : DemoMeta

    Notes
    -----
    Compare two demonstrations with :func:`demos_equal` (``==`` does the same, exactly).
    """

    name: str
    task: str
    keyframes: np.ndarray
    context: Observation
    meta: DemoMeta

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name or "/" in self.name or self.name.startswith("."):
            raise ValueError(f"name must be a non-empty string without '/' or a leading '.', got {self.name!r}")
        if not isinstance(self.task, str) or not self.task:
            raise ValueError(f"task must be a non-empty string, got {self.task!r}")
        object.__setattr__(self, "keyframes", check_keyframes(self.keyframes))

    @classmethod
    def from_poses(cls, name: str, task: str, X_WE, gripper, context: Observation,
                   meta: Optional[DemoMeta] = None, notes: str = "", extra: Optional[dict] = None):
        """Build from poses (K, 4, 4) and gripper states (K,); metadata from the context."""
        if meta is None:
            meta = make_meta(context, notes=notes, extra=extra)
        return cls(name, task, poses_to_keyframes(X_WE, gripper), context, meta)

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


def demos_equal(a: Demonstration, b: Demonstration, atol: float = 0.0) -> bool:
    """Whether two demonstrations hold the same name, task, keyframes, context and metadata.

    Parameters
    ----------
    atol : float
        Tolerance on float arrays; 0 asks for exact equality (a save/load round trip is exact).
    """
    ca, cb = a.context, b.context
    arrays = [(a.keyframes, b.keyframes)] + [(getattr(ca, k), getattr(cb, k)) for k in
                                             ("rgb", "depth", "segmentation", "view", "projection",
                                              "K", "X_WC", "X_WE")]
    return (a.name == b.name and a.task == b.task and a.meta == b.meta
            and ca.renderer == cb.renderer and ca.near == cb.near and ca.far == cb.far
            and ca.meta == cb.meta and all(_array_equal(x, y, atol) for x, y in arrays))


# -- writing ---------------------------------------------------------------------------------

def _jsonable(value):
    """:func:`json.dumps`'s ``default`` hook for demo.json: numpy values and tuples, nothing else."""
    try:
        return to_jsonable(value, dataclasses=False, strict=True)
    except NotJsonableError:
        raise TypeError(f"cannot store {type(value).__name__} in demo.json; use numbers, strings, "
                        "lists, dicts") from None


def _to_json(demo: Demonstration) -> dict:
    c = demo.context
    m = demo.meta
    return {
        "format": FORMAT_NAME,
        "format_version": m.format_version,
        "name": demo.name,
        "task": demo.task,
        "keyframes": {"columns": list(KEYFRAME_COLUMNS), "values": demo.keyframes.tolist()},
        "context": {
            "arrays": NPZ_FILE,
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
        },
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
    c = demo.context
    h, w = c.rgb.shape[:2]
    if c.rgb.shape != (h, w, 3) or c.depth.shape != (h, w):
        raise ValueError(f"context rgb {c.rgb.shape} and depth {c.depth.shape} must be (H, W, 3) and (H, W)")
    if c.segmentation is not None and np.shape(c.segmentation) != (h, w):
        raise ValueError(f"context segmentation {np.shape(c.segmentation)} must be ({h}, {w})")
    if not np.all(np.isfinite(c.depth)):
        raise ValueError("context depth holds NaN or inf; capture the context again")


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def save(demo: Demonstration, folder) -> Path:
    """Write ``demo`` as a folder (``demo.json``, ``context.npz``, ``context.png``).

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
        _write_npz(tmp / NPZ_FILE, demo.context)
        _write_png(tmp / PNG_FILE, demo.context.rgb)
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


def _check_version(data: dict, path: Path) -> None:
    fmt, name = _get(data, "format", path)
    if fmt != FORMAT_NAME:
        raise DemoFormatError(path, name, f"is {fmt!r}, expected {FORMAT_NAME!r}")
    version, name = _get(data, "format_version", path)
    if not isinstance(version, int) or isinstance(version, bool):
        raise DemoFormatError(path, name, f"must be an integer, got {version!r}")
    if version > FORMAT_VERSION:
        raise DemoFormatError(path, name, f"is {version}, newer than this litebot reads "
                              f"({FORMAT_VERSION}); upgrade litebot")
    if version != FORMAT_VERSION:
        raise DemoFormatError(path, name, f"is {version}, not a known version (this litebot reads "
                              f"{FORMAT_VERSION})")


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


def load(folder) -> Demonstration:
    """Read and check a demonstration folder written by :func:`save`.

    Every field is checked: the format name and version, shapes and dtypes of the arrays,
    finite values, rigid poses, the view matrix against the camera pose, unit quaternions and
    gripper values in {0, 1}, image sizes across the three files.

    Parameters
    ----------
    folder : str or Path

    Returns
    -------
    Demonstration

    Raises
    ------
    DemoFormatError
        On any problem, naming the file and the field (a missing file, bad JSON, a missing
        field, a truncated npz, a wrong shape or dtype, NaN, a non-unit quaternion, a gripper of
        0.5, a format version from a newer litebot, ...).
    """
    folder = Path(folder)
    jpath = folder / JSON_FILE
    data = _read_json(jpath)
    _check_version(data, jpath)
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
        raise DemoFormatError(jpath, f"{cw}.view", "disagrees with context.X_WC (the view matrix must be "
                              "view_matrix_from_pose(X_WC))")
    renderer = _string(_get(ctx, "renderer", jpath, cw)[0], jpath, f"{cw}.renderer")
    near, far = (_get(ctx, k, jpath, cw)[0] for k in ("near", "far"))
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v) for v in (near, far)) \
            or not 0 < near < far:
        raise DemoFormatError(jpath, f"{cw}.near/far", f"need finite 0 < near < far, got {near!r}, {far!r}")
    cmeta, cmname = _get(ctx, "meta", jpath, cw)
    if not isinstance(cmeta, dict):
        raise DemoFormatError(jpath, cmname, "must be a JSON object")

    m, mw = _get(data, "meta", jpath)
    meta = DemoMeta(
        renderer=_string(_get(m, "renderer", jpath, mw)[0], jpath, f"{mw}.renderer"),
        image_size=_size(_get(m, "image_size", jpath, mw)[0], jpath, f"{mw}.image_size"),
        created=_string(_get(m, "created", jpath, mw)[0], jpath, f"{mw}.created", empty_ok=True),
        litebot_version=_string(_get(m, "litebot_version", jpath, mw)[0], jpath, f"{mw}.litebot_version"),
        notes=_string(_get(m, "notes", jpath, mw)[0], jpath, f"{mw}.notes", empty_ok=True),
        extra=_get(m, "extra", jpath, mw)[0],
        format_version=data["format_version"])
    if not isinstance(meta.extra, dict):
        raise DemoFormatError(jpath, f"{mw}.extra", "must be a JSON object")
    if meta.image_size != size:
        raise DemoFormatError(jpath, f"{mw}.image_size", f"is {list(meta.image_size)} but the context "
                              f"is {list(size)}")
    if meta.renderer != renderer:
        raise DemoFormatError(jpath, f"{mw}.renderer", f"is {meta.renderer!r} but the context's is {renderer!r}")

    arrays = _read_npz(folder / NPZ_FILE, size, has_seg)
    _check_png(folder / PNG_FILE, size)
    context = Observation(rgb=arrays["rgb"], depth=arrays["depth"], segmentation=arrays.get("segmentation"),
                          view=mats["view"], projection=mats["projection"], K=mats["K"],
                          X_WC=mats["X_WC"], X_WE=mats["X_WE"], renderer=renderer,
                          near=float(near), far=float(far), meta=cmeta)
    try:
        return Demonstration(name, task, keyframes, context, meta)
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


def load_corpus(folder) -> Corpus:
    """Read every demonstration under ``folder`` (recursively), skipping, and reporting, the bad.

    A folder is taken for a demonstration when it holds any of ``demo.json``, ``context.npz``
    or ``context.png``; one that fails :func:`load`, or repeats a name already read, is skipped
    with its reason. Hidden folders left by an interrupted :func:`save` are reported too.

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
            demo = load(path)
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
