"""The simulated world: the thesis's scene (3.1.1), its renderers, and the robot protocol.

``World`` implements :class:`litebot.robot.Robot` (capture, ee_pose, move_to, open and close the
gripper), so the pipeline runs on it as it would on a real arm. Object poses, the ground truth,
are read only through :meth:`World.object_pose`, which only tasks and evaluation call.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import pkgutil
import sys
import time
import warnings
import weakref
from typing import Dict, Optional

import numpy as np
import pybullet as p
import pybullet_data

from ..camera import (CameraModel, depth_buffer_to_metres, look_at, look_down_pose, matrix_to_gl,
                      view_matrix_from_pose, window_projection)
from ..robot import Observation, Reach
from ..rotations import euler_xyz_to_quat, pose_to_matrix
from ..scenes import DEFAULT_TRIAL, ObjectSpec, Trial
from . import objects as _objects
from .panda import Panda
from .zero_pages import zero_pages_released

TABLE_POSITION = [0.6, 0.0, -0.2]
TABLE_TOP_Z = 0.426  # metres: where objects rest (measured from the table's AABB)

# The wrist camera in the hand frame H: 6 cm along the hand's x, 3 cm below its flange plane,
# looking along the gripper (+z of H). Its origin must stay >= 1 cm off the planes of the hand's
# faces: with it in the hand's z = 0 plane TinyRenderer took 3.5-12 s a frame.
X_HC = np.array([
    [0.0, -1.0, 0.0, 0.06],
    [1.0, 0.0, 0.0, 0.0],
    [0.0, 0.0, 1.0, 0.03],
    [0.0, 0.0, 0.0, 1.0],
])

HAND_LINK_FACES_MARGIN = 0.01  # metres the camera origin keeps from the hand's face planes


def camera_mount(up_m: float = 0.0) -> np.ndarray:
    """The wrist camera's pose in the hand frame, ``X_HC``, moved ``up_m`` metres up the wrist
    (along the hand's -z, away from the fingertips). Thesis 5.1 suggests mounting it further up
    against a held object hiding the view of the next one; the fingertips stand 7.5 cm in front
    of the default mount (``up_m = 0``).

    Raises
    ------
    ValueError
        When the camera's origin would come within :data:`HAND_LINK_FACES_MARGIN` of the hand's
        z = 0 face plane (TinyRenderer then took 3.5-12 s a frame): ``up_m`` within 1 cm of 3 cm.
    """
    X = X_HC.copy()
    X[2, 3] -= float(up_m)
    if abs(X[2, 3]) < HAND_LINK_FACES_MARGIN:
        raise ValueError(f"a camera {up_m} m up the wrist sits {100 * abs(X[2, 3]):.1f} cm off the "
                         f"hand's face plane (keep {100 * HAND_LINK_FACES_MARGIN:.0f} cm); choose "
                         "another offset, e.g. 0.01 or 0.05")
    return X

# Over-the-shoulder view for pictures and animations (not seen by the pipeline).
SHOULDER_EYE = [1.35, -0.95, 1.15]
SHOULDER_TARGET = [0.35, 0.0, 0.5]

RENDERERS = ("auto", "egl", "tiny")
_LIBC = ctypes.CDLL(None)


class RendererError(RuntimeError):
    """The renderer asked for cannot be used here."""


class RendererFallbackWarning(UserWarning):
    """``renderer="auto"`` took TinyRenderer although EGL loads here (another EGL world is open)."""


#: This process's open EGL world, as a weak reference (None when there is none). PyBullet's EGL
#: plugin serves one world per process: measured, once a second world loads it, the first world's
#: captures show the second's scene (or nothing at all), and closing either ends the process's
#: EGL display under the other, whose next capture crashes the process (a segmentation fault).
_EGL_OWNER = None

_EGL_BUSY = ("an EGL world is open in this process already (client {}): PyBullet's EGL plugin "
             "renders one world per process (a second one's captures show the other scene, and "
             "closing either crashes the other). ")


def _egl_world():
    """The open EGL world of this process, or None (a world closed or collected is not open)."""
    world = _EGL_OWNER() if _EGL_OWNER is not None else None
    if world is None or world.client is None or not p.isConnected(world.client):
        return None
    return world


def _switch_shadow_pass(plugin: str, enabled: bool) -> bool:
    """Set the freshly loaded EGL plugin's shadow pass (a flag of the plugin's, not the world's:
    set on every load, so a world never inherits the last one's); returns whether it is on."""
    from .egl_shadow import ShadowPassError, ShadowPassWarning, set_shadow_pass

    try:
        set_shadow_pass(plugin, enabled)
    except ShadowPassError as e:
        if not enabled:  # on is the plugin's own default: nothing to do when on is asked for
            warnings.warn(str(e), ShadowPassWarning, stacklevel=_outside_package_stacklevel())
        return True
    return bool(enabled)


def _outside_package_stacklevel() -> int:
    """The ``stacklevel`` that names the first caller outside ``litebot/sim`` (the line that
    asked for the world, whether through ``World(...)`` or ``World.from_trial(...)``)."""
    here = os.path.dirname(os.path.abspath(__file__))
    frame, level = sys._getframe(1), 1
    while frame is not None and os.path.dirname(os.path.abspath(frame.f_code.co_filename)) == here:
        frame, level = frame.f_back, level + 1
    return level


@contextlib.contextmanager
def _quiet_stdout(stderr: bool = False):
    """Silence what PyBullet's C code prints (EGL banners) while keeping Python's own streams;
    ``stderr=True`` silences C's stderr too (the plugin's "EGL device choice" line)."""
    streams = [sys.__stdout__] + ([sys.__stderr__] if stderr else [])
    try:
        fds = [s.fileno() for s in streams]
    except (AttributeError, ValueError, OSError):
        yield
        return
    for stream in (sys.stdout, sys.stderr):
        stream.flush()
    saved = [os.dup(fd) for fd in fds]
    try:
        with open(os.devnull, "w") as devnull:
            for fd in fds:
                os.dup2(devnull.fileno(), fd)
        yield
    finally:
        _LIBC.fflush(None)  # C's buffers, else a pipe gets the banner later
        for fd, keep in zip(fds, saved):
            os.dup2(keep, fd)
            os.close(keep)


def _load_egl(client: int) -> Optional[str]:
    """Load the EGL plugin into ``client``; returns the plugin's file, or None when it did not load."""
    loader = pkgutil.get_loader("eglRenderer")
    if loader is None:
        return None
    with _quiet_stdout(stderr=True):  # a failure shows in the return value, and we say so
        plugin = p.loadPlugin(loader.get_filename(), "_eglRendererPlugin", physicsClientId=client)
    return loader.get_filename() if plugin >= 0 else None


class Closeable:
    """``with`` support and a last-chance close on garbage collection, for anything with a
    ``close()`` that is safe to call twice (:class:`World`, ``WorldProcess``)."""

    def close(self) -> None:  # pragma: no cover - overridden
        raise NotImplementedError

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass



def _in_full_image(shape, corner, rgb, depth, seg):
    """A window's rgb, depth and segmentation set into empty images of ``shape`` (H, W) with
    their top-left pixel at ``corner`` (row, col): rgb 0, depth 0 (no measurement), seg -1."""
    (r0, c0), (h, w) = corner, depth.shape
    rgb_full = np.zeros(tuple(shape) + (3,), np.uint8)
    rgb_full[r0:r0 + h, c0:c0 + w] = rgb
    depth_full = np.zeros(shape, np.float32)
    depth_full[r0:r0 + h, c0:c0 + w] = depth
    seg_full = None
    if seg is not None:
        seg_full = np.full(shape, -1, np.int32)
        seg_full[r0:r0 + h, c0:c0 + w] = seg
    return rgb_full, depth_full, seg_full

class World(Closeable):
    """The thesis's scene in its own PyBullet client.

    Plane, ``table/table.urdf`` at ``[0.6, 0, -0.2]`` turned 90 degrees about z, the fixed-base
    Franka Panda at the origin, objects dropped onto the table. Several worlds in one process
    never share state: each has its own client id. Only one of them at a time can render with
    EGL, though (PyBullet's plugin serves one world per process): while an EGL world is open,
    ``renderer="auto"`` gives the next world TinyRenderer with a
    :class:`RendererFallbackWarning` and ``renderer="egl"`` raises :class:`RendererError`. Worlds
    in processes of their own (:class:`~litebot.sim.process.WorldProcess`) each have EGL. A GUI
    world draws with its window's OpenGL and holds no EGL slot (a GUI world beside an EGL one in
    the same process is untested).

    Parameters
    ----------
    gui : bool
        Open PyBullet's window (``p.GUI``) instead of running headless (``p.DIRECT``).
    renderer : {"auto", "egl", "tiny"}
        ``"egl"``: PyBullet's EGL plugin (software OpenGL here, ~3-5x faster than TinyRenderer);
        ``"tiny"``: TinyRenderer; ``"auto"``: EGL when it loads. :attr:`renderer` says which
        was taken. Colours differ between the two, so demonstrations record their renderer.
    image_size : int or (int, int)
        Wrist camera size in pixels, as ``size`` or ``(width, height)``; 1024 in the thesis.
    table : {"wood", "grey"}
        Keep the table's wood texture (the harder background) or render it flat grey as in the
        thesis's images.
    time_step : float
        Physics time step in seconds.
    light_direction : array_like of shape (3,), optional
        Direction towards the light in the world frame; None keeps PyBullet's default. Shifting it
        is one of the knobs for a simulated sim-to-real gap (thesis 5.5).
    segmentation : bool
        Render the simulator's body-id map with each capture (:attr:`Observation.segmentation`).
        It is ground truth a real camera lacks, and EGL draws it in a second pass (measured at
        512 px: 37 ms a frame with it, 30 ms without), so a run whose pipeline never reads it
        (the depth foreground stands in for it) can turn it off; captures then carry None. The
        attribute of the same name may be switched between captures.
    arm_visuals : bool
        Draw the whole arm (True), or leave out ``panda_link3`` to ``panda_link7`` (False), the
        links the wrist camera never sees (:mod:`litebot.sim.urdfs` says how that was
        measured). False renders the wrist view faster (``benchmarks/render.py``) and leaves it
        as it was: without the shadow pass (the default), rgb, depth and segmentation are
        identical from the five demonstrations' poses (``tests/test_render.py``); with it,
        links 3-7's shadow across the table goes with them. Pictures
        from elsewhere (:meth:`shoulder_view`, GIFs) show an arm cut off at the shoulder and a
        hand floating in the air: build worlds that record such pictures with True.
    camera_up_m : float
        The wrist camera mounted this far further up the wrist than the default (metres,
        :func:`camera_mount`): a demonstration and the runs that follow it must share it.
    shadow_pass : bool
        EGL only: really turn off the shadow map that PyBullet's EGL plugin draws whatever
        ``shadow=0`` says (False, the default: :mod:`litebot.sim.egl_shadow`), or let it draw
        it (True: the arm's and the objects' shadows on the table and inside the mug, from a
        world's third frame on). Off is how the demonstrations in ``data/demos`` were recorded
        (each context was its world's first frame, before the plugin had a shadow map), so live
        views look like them; it also draws a 512 px frame in a third of the time (the 4096 x
        4096 shadow map costs ~40 ms whatever the image size) and saves ~115 MiB. Where the
        plugin's flag cannot be found, the pass stays on with a
        :class:`~litebot.sim.egl_shadow.ShadowPassWarning`; :attr:`shadow_pass` says which.

    Examples
    --------
    >>> with World(image_size=64) as world:
    ...     obs = world.capture()
    >>> obs.rgb.shape, obs.depth.dtype
    ((64, 64, 3), dtype('float32'))
    """

    def __init__(self, gui: bool = False, renderer: str = "auto", image_size=1024,
                 table: str = "wood", time_step: float = 1.0 / 240.0, light_direction=None,
                 segmentation: bool = True, arm_visuals: bool = True, shadow_pass: bool = False,
                 camera_up_m: float = 0.0):
        self.client, self.gui, self.robot = None, gui, None
        self.camera_up_m = float(camera_up_m)
        self.X_HC = camera_mount(camera_up_m)
        if renderer not in RENDERERS:
            raise RendererError(f"renderer must be one of {RENDERERS}, got {renderer!r}")
        if table not in ("wood", "grey"):
            raise ValueError(f"table must be 'wood' or 'grey', got {table!r}")
        width, height = (image_size, image_size) if np.isscalar(image_size) else image_size
        self.camera = CameraModel(width, height, fov_deg=60.0, near=0.01, far=10.0)
        busy = None if gui else _egl_world()
        if busy is not None and renderer == "egl":
            raise RendererError(_EGL_BUSY.format(busy.client) + (
                "Close that world first, pass renderer='tiny', or run this one in a process of "
                "its own (litebot.sim.process.WorldProcess)."))
        self.memory_released_mib = 0.0
        with _quiet_stdout(), zero_pages_released() as released:
            self.client = p.connect(p.GUI if gui else p.DIRECT)
        self.memory_released_mib += released.mib
        try:
            self._build(gui, renderer, busy, table, time_step, light_direction, segmentation,
                        arm_visuals, shadow_pass)
        except BaseException:
            self.close()  # a half-built world must not keep its client, nor the EGL slot
            raise

    def _build(self, gui, renderer, busy, table, time_step, light_direction, segmentation,
               arm_visuals, shadow_pass):
        """The rest of ``__init__`` once the client is connected (``busy``: the open EGL world)."""
        global _EGL_OWNER
        self.renderer = "tiny"
        if gui:
            self.renderer = "egl"  # the GUI's own OpenGL context serves the hardware path
        elif renderer == "auto" and busy is not None:
            warnings.warn(_EGL_BUSY.format(busy.client) + (
                "This world renders with TinyRenderer instead; close the other first, or run "
                "this one in a process of its own (litebot.sim.process.WorldProcess)."),
                RendererFallbackWarning, stacklevel=_outside_package_stacklevel())
        elif renderer in ("auto", "egl"):
            # the plugin must come before any URDF, else frames come out blank
            with zero_pages_released() as released:  # the 136 MiB vertex buffer it zero-fills
                plugin = _load_egl(self.client)
            self.memory_released_mib += released.mib
            if plugin is not None:
                self.renderer = "egl"
                _EGL_OWNER = weakref.ref(self)
                shadow_pass = _switch_shadow_pass(plugin, shadow_pass)
            elif renderer == "egl":
                raise RendererError(
                    "the EGL renderer did not load; install Debian's libegl1 libegl-mesa0 "
                    "libgl1-mesa-dri (make setup does), or pass renderer='tiny'")
        self.shadow_pass = bool(shadow_pass) and self.renderer == "egl" and not gui
        # the GUI's shadows must be off before the first render (EGL's: _switch_shadow_pass)
        p.configureDebugVisualizer(p.COV_ENABLE_SHADOWS, 0, physicsClientId=self.client)
        if gui:
            p.configureDebugVisualizer(p.COV_ENABLE_GUI, 0, physicsClientId=self.client)
        p.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=self.client)
        p.setGravity(0, 0, -9.81, physicsClientId=self.client)
        p.setTimeStep(time_step, physicsClientId=self.client)
        self.time_step = time_step
        self.segmentation = bool(segmentation)
        self.light_direction = None if light_direction is None else [float(x) for x in light_direction]
        self.plane = p.loadURDF("plane.urdf", physicsClientId=self.client)
        self.table = p.loadURDF("table/table.urdf" if table == "wood" else _grey_table_urdf(),
                                TABLE_POSITION, list(euler_xyz_to_quat([0.0, 0.0, np.pi / 2])),
                                useFixedBase=True, physicsClientId=self.client)
        self.table_style = table
        self.robot = Panda(self.client, arm_visuals=arm_visuals)
        self.arm_visuals = self.robot.arm_visuals
        self.memory_released_mib += self.robot.kin.released.mib
        # The arm stands at the table's edge, its shoulder below the table top: the thesis's layout.
        # Its base and first links would otherwise scrape the edge and stall joint 1 (seen with the
        # hand low over the far side), so they do not collide with the table they are clamped to.
        for link in (-1, 0, 1, 2):
            p.setCollisionFilterPair(self.robot.body, self.table, link, -1, 0, physicsClientId=self.client)
        self.objects: Dict[str, _objects.SceneObject] = {}
        self.distractors: list = []
        self.trial: Optional[Trial] = None
        self.settle_report: dict = {}
        self.rest_heights: dict = {}

    # -- life cycle --------------------------------------------------------------------------
    def close(self) -> None:
        """Disconnect the world's clients. Safe to call twice."""
        if getattr(self, "robot", None) is not None:
            self.robot.close()
        global _EGL_OWNER
        if _EGL_OWNER is not None and _EGL_OWNER() is self:
            _EGL_OWNER = None
        if self.client is not None and p.isConnected(self.client):
            with _quiet_stdout():
                p.disconnect(self.client)
        self.client = None

    # -- scene -------------------------------------------------------------------------------
    @classmethod
    def from_trial(cls, trial: Trial = DEFAULT_TRIAL, settle_s: float = 2.0, **kwargs) -> "World":
        """Build a trial's scene: drop its objects and distractors and let them settle.

        ``settle_report`` then says, per object, whether it stayed on the table.
        """
        world = cls(**kwargs)
        try:
            for spec in trial.objects:
                world.add_object(spec)
            for spec in trial.distractors:
                world.add_object(spec, role="distractor")
            for spec in trial.clutter:
                world.add_object(spec, role="clutter")
            world.trial = trial
            world.settle(settle_s)
            world.warm_up()
        except Exception:
            world.close()
            raise
        return world

    def add_object(self, spec: ObjectSpec, role: str = "object") -> _objects.SceneObject:
        """Drop an object at ``spec``'s pose. The first object of a name is the task's object."""
        obj = _objects.place(spec, self.client, role)
        if role == "object" and spec.name not in self.objects:
            self.objects[spec.name] = obj
        else:
            self.distractors.append(obj)
        return obj

    def all_objects(self):
        return list(self.objects.values()) + self.distractors

    def step(self, n: int = 1) -> None:
        for _ in range(n):
            p.stepSimulation(physicsClientId=self.client)

    def settle(self, max_s: float = 2.0, tol: float = 1e-3) -> dict:
        """Step until every object is at rest (at most ``max_s`` seconds); report who fell off."""
        bodies = [b for o in self.all_objects() for b in o.bodies]
        for i in range(int(max_s / self.time_step)):
            self.step()
            if i > 24 and i % 12 == 0:
                speed = max((np.linalg.norm(p.getBaseVelocity(b, physicsClientId=self.client)[0])
                             for b in bodies), default=0.0)
                if speed < tol:
                    break
        # where each task object rests: the pick checks measure the lift from here
        self.rest_heights = {name: float(self.object_pose(name)[2, 3]) for name in self.objects}
        self.settle_report = {
            o.name if o.role == "object" else f"{o.name} ({o.role})": {
                "on_table": all(p.getBasePositionAndOrientation(b, physicsClientId=self.client)[0][2]
                                > TABLE_TOP_Z - 0.02 for b in o.bodies)}
            for o in self.all_objects()}
        return self.settle_report

    def object_pose(self, name: str, index: int = 0) -> np.ndarray:
        """Ground truth X_WO of a task object (the ``index``-th body of a domino line).

        Only tasks and evaluation may read this; the pipeline must not.
        """
        if name not in self.objects:
            raise KeyError(f"no object {name!r} in this world; it has {sorted(self.objects)}")
        pos, quat = p.getBasePositionAndOrientation(self.objects[name].bodies[index],
                                                    physicsClientId=self.client)
        return pose_to_matrix(pos, quat)

    def check(self, task: str):
        """The task's success check (:func:`litebot.sim.tasks.check`): ground truth, for
        evaluation only. :class:`~litebot.sim.process.WorldProcess` has the same method."""
        from .tasks import check
        return check(self, task)

    # -- the robot protocol ------------------------------------------------------------------
    def ee_pose(self) -> np.ndarray:
        """End-effector pose X_WE (link 11, ``panda_grasptarget``), ndarray of shape (4, 4)."""
        return self.robot.ee_pose()

    def move_to(self, X_WE: np.ndarray, teleport: bool = False, steps: Optional[int] = None) -> None:
        """Move the end effector to ``X_WE`` (motor control along a Cartesian path, or at once).

        Raises
        ------
        UnreachableError
            When no joint solution is within 1 mm and 0.5 degrees; the arm does not move.
        """
        if teleport:
            self.robot.teleport(X_WE)
        else:
            self.robot.move(X_WE, steps=steps)

    def check_reach(self, X_WE: np.ndarray, q_start=None) -> Reach:
        """Whether the end effector can reach ``X_WE`` (within 1 mm and 0.5 degrees), asked of
        the arm's kinematic twin: nothing in this world moves.

        Parameters
        ----------
        X_WE : ndarray of shape (4, 4)
            Target end-effector pose, metres.
        q_start : ndarray of shape (9,), optional
            ``joints`` of a previous :class:`~litebot.robot.Reach`, to check the next pose of a
            path from there; None: from the arm's current joints, as :meth:`move_to` solves.

        Returns
        -------
        Reach
            Reachable or not, the best residual (metres, radians) and the joint solution.
        """
        return self.robot.reach(np.asarray(X_WE, dtype=float), q_start)

    def open_gripper(self) -> None:
        self.robot.set_gripper(False)

    def close_gripper(self) -> None:
        self.robot.set_gripper(True)

    @property
    def gripper_closed(self) -> bool:
        return self.robot.gripper_closed

    def camera_pose(self) -> np.ndarray:
        """Pose of the wrist camera X_WC (OpenCV frame: x right, y down, z along the gripper)."""
        return self.robot.hand_pose() @ self.X_HC

    def capture(self, window: Optional[tuple] = None) -> Observation:
        """One wrist RGB-D capture at the current pose.

        Parameters
        ----------
        window : tuple of 4 int, optional
            ``(row0, row1, col0, col1)``: render only these pixels (:meth:`render`).

        Returns
        -------
        Observation
            rgb (H, W, 3) uint8, metric depth (H, W) float32, segmentation (H, W) int32 (body ids,
            -1 for background; None when the world renders none), view and projection matrices,
            K, X_WC, X_WE and the renderer.
        """
        X_WC = self.camera_pose()
        return self.render(X_WC, self.camera, X_WE=self.ee_pose(), window=window)

    def render(self, X_WC: np.ndarray, camera: CameraModel, X_WE=None,
               window: Optional[tuple] = None) -> Observation:
        """Render the scene from any camera pose (the wrist camera, or a view for pictures).

        With a ``window`` ``(row0, row1, col0, col1)`` only that rectangle of the image is
        rendered, through an off-axis frustum at the same pixel size
        (:func:`litebot.camera.window_projection`), and set into an empty full-size image (rgb
        0, depth 0, segmentation -1): the same pixels there as the whole image's, in a time
        that shrinks with the rectangle (``benchmarks/render.py``: 12 ms at 256x256 against 25
        ms at 512x512). The observation's ``K`` and ``projection`` are the full image's, and
        ``meta["window"]`` says which pixels were taken (:attr:`Observation.window`).
        """
        view = view_matrix_from_pose(X_WC)
        proj = camera.projection
        W, H = camera.width, camera.height
        r0, r1, c0, c1 = (0, H, 0, W) if window is None else (int(v) for v in window)
        gl_proj = proj if window is None else window_projection(proj, W, H, (r0, r1, c0, c1))
        renderer = p.ER_BULLET_HARDWARE_OPENGL if self.renderer == "egl" else p.ER_TINY_RENDERER
        t0 = time.perf_counter()
        flags = 0 if self.segmentation else p.ER_NO_SEGMENTATION_MASK
        with _quiet_stdout():
            w, h, rgba, buf, seg = p.getCameraImage(
                c1 - c0, r1 - r0, matrix_to_gl(view), matrix_to_gl(gl_proj), renderer=renderer,
                shadow=0, flags=flags, physicsClientId=self.client, **self._light())[:5]
        seconds = time.perf_counter() - t0
        rgb = np.asarray(rgba, dtype=np.uint8).reshape(h, w, 4)[:, :, :3]
        depth = depth_buffer_to_metres(np.asarray(buf, dtype=np.float32).reshape(h, w),
                                       camera.near, camera.far)
        seg = np.asarray(seg, dtype=np.int32).reshape(h, w) if self.segmentation else None
        meta = {"render_seconds": seconds}
        if window is not None:
            meta["window"] = (r0, r1, c0, c1)
            rgb, depth, seg = _in_full_image((H, W), (r0, c0), rgb, depth, seg)
        else:
            rgb = rgb.copy()
        return Observation(rgb=rgb, depth=depth, segmentation=seg, view=view, projection=proj,
                           K=camera.K, X_WC=np.asarray(X_WC, dtype=float),
                           X_WE=np.eye(4) if X_WE is None else X_WE, renderer=self.renderer,
                           near=camera.near, far=camera.far, meta=meta)

    def warm_up(self, frames: int = 2) -> None:
        """Render a few tiny frames so that the renderer's one-off start-up cost is paid now.

        The EGL path runs Mesa's llvmpipe, which compiles its shaders on first use: the first two
        frames of a world take ~0.45 s and ~0.2 s, every later one ~0.05 s at 512x512. A real
        wrist camera streams and has no such cost, so ``from_trial`` pays it while building the
        scene rather than charging it to the first captures of a run.
        """
        if self.renderer != "egl":
            return
        small = CameraModel(64, 64, fov_deg=self.camera.fov_deg, near=self.camera.near,
                            far=self.camera.far)
        for _ in range(frames):
            self.render(self.camera_pose(), small)

    def _light(self) -> dict:
        return {} if self.light_direction is None else {"lightDirection": self.light_direction}

    def shoulder_camera(self, size=(480, 360)):
        """The over-the-shoulder camera of :meth:`shoulder_view`: its pose X_WV and model."""
        camera = CameraModel(size[0], size[1], fov_deg=45.0, near=0.05, far=5.0)
        return look_at(SHOULDER_EYE, SHOULDER_TARGET), camera

    def shoulder_view(self, size=(480, 360)) -> np.ndarray:
        """An over-the-shoulder picture of the scene, rgb (H, W, 3) uint8, for figures and GIFs."""
        return self.render(*self.shoulder_camera(size)).rgb


#: Colour of the grey table (``World(table="grey")``), as in the thesis's images.
TABLE_GREY = (0.6, 0.6, 0.6, 1.0)


def _grey_table_urdf() -> str:
    """PyBullet's table with its wood texture taken out of the material and its colour set to
    :data:`TABLE_GREY`, written once to a temporary folder; returns the URDF's path.

    Changing the loaded table's texture with ``changeVisualShape`` does not do it: the EGL
    renderer then draws no table top at all (seen: the floor's checkerboard instead).
    """
    import tempfile
    from pathlib import Path

    from .urdfs import _write_once

    source = Path(pybullet_data.getDataPath()) / "table"
    grey = " ".join(f"{c:g}" for c in TABLE_GREY)
    uid = os.getuid() if hasattr(os, "getuid") else 0
    folder = Path(tempfile.gettempdir()) / f"litebot-grey-table-{uid}-{grey.replace(' ', '_')}"
    urdf = folder / "table.urdf"
    if not urdf.exists():
        folder.mkdir(parents=True, exist_ok=True)
        mtl = "".join(line for line in (source / "table.mtl").read_text().splitlines(True)
                      if not line.strip().startswith("map_"))
        for name, text in (("table.mtl", mtl), ("table.obj", (source / "table.obj").read_text()),
                           ("table.urdf", (source / "table.urdf").read_text()
                            .replace('rgba="1 1 1 1"', f'rgba="{grey}"'))):
            _write_once(folder / name, text)  # concurrent workers never see half a file
    return str(urdf)


def start_pose(target_xy, height: float = 0.6, yaw: float = 0.0,
               camera_up_m: float = 0.0) -> np.ndarray:
    """An end-effector pose looking straight down, ``height`` metres above the world origin's
    plane, placed so the wrist camera's optical axis passes through ``target_xy`` on the table:
    :func:`litebot.camera.look_down_pose` with this arm's camera mount.

    Parameters
    ----------
    target_xy : (float, float)
        Point on the table to centre in the wrist view, metres.
    height : float
        End-effector height in the world, metres.
    yaw : float
        Rotation of the hand about the vertical, radians (0: hand x along world x).
    camera_up_m : float
        The camera's mount (:func:`camera_mount`), metres up the wrist.
    """
    return look_down_pose(target_xy, height, yaw, np.linalg.inv(_X_HE) @ camera_mount(camera_up_m))


# grasp target E relative to the hand H: 10.5 cm along the hand's z (panda.urdf)
_X_HE = np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0], [0, 0, 1.0, 0.105], [0, 0, 0, 1.0]])
