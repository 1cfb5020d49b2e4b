"""The simulated robot in a process of its own, reached over a pipe.

A real arm's driver and camera run apart from the policy that commands them; the thesis could
not separate its simulator from its pipeline (4.3: "this value includes the overhead of running
the simulation environment ... there is little way to remove this systematic overhead"), so its
memory figures are the sum of both. :class:`WorldProcess` makes the split: it starts a child
process that builds a :class:`~litebot.sim.World` and answers calls on it, and implements the
same robot protocol (:class:`litebot.robot.Robot`) in the caller's process. LiteBot's own memory
is then what its process holds, and the simulator's is measured apart (:meth:`peak_rss_mib`).

Most of the simulator's memory is PyBullet's EGL plugin with Mesa's software OpenGL (measured:
the plugin alone adds ~240 MiB to a process, the first frame ~80 MiB more), which a real robot
does not have.

Ground truth stays on the simulator's side of the pipe as before: :meth:`WorldProcess.object_pose`
and :meth:`WorldProcess.check` exist for evaluation, never for the pipeline.

Examples
--------
>>> from litebot.scenes import DEFAULT_TRIAL
>>> with WorldProcess(DEFAULT_TRIAL, image_size=64) as robot:   # doctest: +SKIP
...     obs = robot.capture()
"""

from __future__ import annotations

import contextlib
import mmap
import os
import secrets
import shutil
import subprocess
import sys
import tempfile
import time
import traceback
from multiprocessing.connection import Client, Listener
from pathlib import Path
from dataclasses import replace
from typing import Optional

import numpy as np

from ..resources import peak_rss_mib
from ..robot import Observation, Reach
from ..scenes import DEFAULT_TRIAL, Trial
from .world import Closeable


class SimProcessError(RuntimeError):
    """The simulator's process failed to start, died, or raised an error that cannot cross the pipe."""


def _accept(listener, proc, timeout_s: float):
    """Wait for the child to connect, giving up when it exits or ``timeout_s`` passes."""
    import select

    sock = listener._listener._socket  # the listening socket, to wait on it with a timeout
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise SimProcessError(f"the simulator process exited with code {proc.returncode} "
                                  "before connecting; its error is printed above")
        if select.select([sock], [], [], 0.1)[0]:
            return listener.accept()
    proc.kill()
    raise SimProcessError(f"the simulator process did not connect within {timeout_s:.0f} s")


#: The arrays of an Observation that travel through the shared frame buffer, not the socket.
_FRAME_FIELDS = ("rgb", "depth", "segmentation")


def _frame_bytes(width: int, height: int) -> int:
    return width * height * (3 + 4 + 4)  # rgb uint8, depth float32, segmentation int32


def _pack(obs: Observation, buf) -> tuple:
    """Write ``obs``'s images into ``buf``; return the observation without them and their layout
    (field, offset, shape, dtype), or ``(obs, None)`` when they do not fit."""
    arrays = [(f, getattr(obs, f)) for f in _FRAME_FIELDS if getattr(obs, f) is not None]
    if buf is None or sum(a.nbytes for _, a in arrays) > len(buf):
        return obs, None
    layout, offset = [], 0
    for name, a in arrays:
        np.frombuffer(buf, a.dtype, a.size, offset).reshape(a.shape)[...] = a
        layout.append((name, offset, a.shape, a.dtype.str))
        offset += a.nbytes
    return replace(obs, **{name: None for name, _ in arrays}), layout


def _unpack(obs: Observation, layout, buf) -> Observation:
    """The observation with its images copied out of ``buf`` (the next frame overwrites it)."""
    return replace(obs, **{name: np.frombuffer(buf, np.dtype(dt), int(np.prod(shape)), offset)
                           .reshape(shape).copy() for name, offset, shape, dt in layout})


def _serve(conn) -> None:
    """The child's loop: build the world, then answer ``(method, args, kwargs)`` until ``close``."""
    from .world import World

    trial, settle_s, world_kwargs = conn.recv()
    try:
        world = World.from_trial(trial, settle_s=settle_s, **world_kwargs)
    except BaseException as e:  # noqa: BLE001 - reported to the parent, which raises it
        conn.send(("error", _portable(e)))
        conn.close()
        return
    conn.send(("ready", {"_X_WE": world.ee_pose(), "renderer": world.renderer, "camera": world.camera,
                         "settle_report": world.settle_report, "rest_heights": world.rest_heights,
                         "time_step": world.time_step, "object_names": list(world.objects)}))
    frames = None

    def attach(path: str) -> int:
        nonlocal frames
        with open(path, "r+b") as f:
            frames = mmap.mmap(f.fileno(), 0)
        return len(frames)

    extra = {"peak_rss_mib": peak_rss_mib, "attach_frames": attach,
             "gripper_closed": lambda: world.gripper_closed}
    try:
        while True:
            try:
                name, args, kwargs = conn.recv()
            except EOFError:  # the parent went away
                break
            if name == "close":
                conn.send(("ok", peak_rss_mib()))
                break
            try:
                fn = extra.get(name) or getattr(world, name)
                result = fn(*args, **kwargs)
                if isinstance(result, Observation):
                    # ~3 MB of images a 512 px frame: through shared memory, not the socket
                    # (measured: the socket added ~13 ms a capture, as much as a quarter of a render)
                    stub, layout = _pack(result, frames)
                    if layout is not None:
                        conn.send(("frame", (stub, layout), world.ee_pose()))
                        continue
                # every answer carries the end effector's pose, so the caller never asks for it
                conn.send(("ok", result, world.ee_pose()))
            except BaseException as e:  # noqa: BLE001 - crosses the pipe, raised in the parent
                conn.send(("error", _portable(e)))
    finally:
        world.close()
        conn.close()
        if frames is not None:
            frames.close()


def _portable(e: BaseException) -> BaseException:
    """The exception itself when it pickles (so ``UnreachableError`` stays catchable), else a
    :class:`SimProcessError` carrying its traceback."""
    import pickle

    try:
        pickle.loads(pickle.dumps(e))
        e.__traceback__ = None
        return e
    except Exception:  # noqa: BLE001
        return SimProcessError(f"{type(e).__name__} in the simulator process:\n"
                               + "".join(traceback.format_exception(e)))


class WorldProcess(Closeable):
    """A trial's :class:`~litebot.sim.World` in a child process, behind the robot protocol.

    Parameters
    ----------
    trial : Trial
        The scene to build (``World.from_trial``).
    settle_s : float
        Settling time of the objects, seconds.
    **world_kwargs
        Passed to :class:`~litebot.sim.World` (``renderer``, ``image_size``, ``table``,
        ``light_direction``, ...).

    Attributes
    ----------
    renderer : str
        The renderer the world took (``"egl"`` or ``"tiny"``).
    camera : CameraModel
        The wrist camera model.
    settle_report, rest_heights : dict
        As :class:`~litebot.sim.World` has them after settling.
    simulator_peak_rss_mib : float or None
        The child's peak resident set, MiB, once it has closed (None before).

    Raises
    ------
    SimProcessError
        When the child cannot be started or dies; errors raised while building the world (e.g.
        :class:`~litebot.sim.RendererError`) are raised as themselves.
    """

    def __init__(self, trial: Trial = DEFAULT_TRIAL, settle_s: float = 2.0,
                 start_timeout_s: float = 120.0, **world_kwargs):
        # A fresh interpreter (``python -m litebot.sim.process``) rather than multiprocessing's
        # spawn, which re-imports the caller's __main__ (breaking scripts without a main guard)
        # and fork, unsafe beside the caller's threads and PyBullet clients. The two ends meet
        # on a private Unix socket with a random key.
        self._conn = self._proc = self._frames = self._frames_path = None
        self.simulator_peak_rss_mib: Optional[float] = None
        self.trial = trial
        key = secrets.token_bytes(32)
        folder = tempfile.mkdtemp(prefix="litebot-sim-")
        address = os.path.join(folder, "pipe")
        listener = Listener(address, family="AF_UNIX", authkey=key)
        env = dict(os.environ, LITEBOT_SIM_KEY=key.hex())
        root = str(Path(__file__).resolve().parents[2])
        env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
        try:
            self._proc = subprocess.Popen([sys.executable, "-m", "litebot.sim.process", address],
                                          env=env, stdin=subprocess.DEVNULL,
                                          stdout=subprocess.DEVNULL)  # answers go by the socket
            self._conn = _accept(listener, self._proc, start_timeout_s)
            self._conn.send((trial, settle_s, world_kwargs))
            status, payload = self._receive("start")
        except BaseException:
            self._reap()
            raise
        finally:
            listener.close()
            shutil.rmtree(folder, ignore_errors=True)
        if status == "error":
            self._reap()
            raise payload
        for name, value in payload.items():
            setattr(self, name, value)
        try:
            self._open_frames(_frame_bytes(self.camera.width, self.camera.height))
        except BaseException:
            self.close()
            raise

    def _open_frames(self, size: int) -> None:
        """A file in shared memory (``/dev/shm`` where there is one) both processes map."""
        folder = "/dev/shm" if os.path.isdir("/dev/shm") else None
        fd, self._frames_path = tempfile.mkstemp(prefix="litebot-frames-", dir=folder)
        try:
            os.ftruncate(fd, size)
            self._frames = mmap.mmap(fd, size)
        finally:
            os.close(fd)
        self._call("attach_frames", self._frames_path)
        os.unlink(self._frames_path)  # both have it mapped: nothing is left behind, even on a kill
        self._frames_path = None

    @classmethod
    def from_trial(cls, trial: Trial = DEFAULT_TRIAL, settle_s: float = 2.0,
                   **world_kwargs) -> "WorldProcess":
        """The same call as :meth:`World.from_trial`, so either can build a trial's robot."""
        return cls(trial, settle_s, **world_kwargs)

    # -- the pipe ----------------------------------------------------------------------------
    def _receive(self, what: str):
        try:
            return self._conn.recv()
        except (EOFError, OSError) as e:
            code = self._proc.poll() if self._proc is not None else None
            self._reap()
            raise SimProcessError(f"the simulator process ended during {what!r} (exit code {code}); "
                                  "run with WorldProcess replaced by World to see its error") from e

    def _call(self, name: str, *args, **kwargs):
        if self._conn is None:
            raise SimProcessError(f"{name}: the simulator process is closed")
        try:
            self._conn.send((name, args, kwargs))
        except (BrokenPipeError, OSError) as e:
            self._reap()
            raise SimProcessError(f"{name}: the simulator process is gone") from e
        status, payload, *rest = self._receive(name)
        if rest:
            self._X_WE = rest[0]
        if status == "error":
            raise payload
        if status == "frame":
            return _unpack(*payload, self._frames)
        return payload

    def _reap(self) -> None:
        if self._frames is not None:
            self._frames.close()
            self._frames = None
        if self._frames_path:
            with contextlib.suppress(OSError):
                os.unlink(self._frames_path)
            self._frames_path = None
        if self._conn is not None:
            self._conn.close()
            self._conn = None
        if self._proc is not None:
            try:
                self._proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self._proc.kill()
                self._proc.wait()
            self._proc = None

    # -- the robot protocol ------------------------------------------------------------------
    def capture(self, window: Optional[tuple] = None) -> Observation:
        """One wrist RGB-D capture (rendered in the simulator's process), of ``window`` only
        when one is given (:meth:`World.capture`)."""
        return self._call("capture", window=window)

    def ee_pose(self) -> np.ndarray:
        """End-effector pose X_WE, ndarray of shape (4, 4).

        No round trip: every answer of the simulator carries it, and only calls through this
        object change the simulated world, so the last one is current (a bot asks for it before
        and after each move; measured, the round trips cost a few hundredths of a second per
        alignment when two sweeps' processes share two cores)."""
        if self._conn is None:
            raise SimProcessError("ee_pose: the simulator process is closed")
        return self._X_WE.copy()

    def move_to(self, X_WE: np.ndarray, teleport: bool = False, steps: Optional[int] = None) -> None:
        """Move the end effector to ``X_WE``; raises ``UnreachableError`` as the world does."""
        self._call("move_to", np.asarray(X_WE, float), teleport=teleport, steps=steps)

    def check_reach(self, X_WE: np.ndarray, q_start=None) -> Reach:
        """Whether ``X_WE`` is reachable, asked of the simulator's kinematic twin
        (:meth:`World.check_reach`); nothing moves."""
        return self._call("check_reach", np.asarray(X_WE, float),
                          q_start=None if q_start is None else np.asarray(q_start, float))

    def open_gripper(self) -> None:
        self._call("open_gripper")

    def close_gripper(self) -> None:
        self._call("close_gripper")

    @property
    def gripper_closed(self) -> bool:
        return self._call("gripper_closed")

    def camera_pose(self) -> np.ndarray:
        """Pose of the wrist camera X_WC."""
        return self._call("camera_pose")

    def render(self, X_WC: np.ndarray, camera, X_WE=None) -> Observation:
        """Render the scene from any camera pose (see :meth:`World.render`)."""
        return self._call("render", np.asarray(X_WC, float), camera, X_WE=X_WE)

    def shoulder_camera(self, size=(480, 360)):
        return self._call("shoulder_camera", size)

    def shoulder_view(self, size=(480, 360)) -> np.ndarray:
        """An over-the-shoulder picture, rgb (H, W, 3) uint8."""
        return self._call("shoulder_view", size)

    # -- the simulator's side: ground truth, for evaluation only -----------------------------
    def object_pose(self, name: str, index: int = 0) -> np.ndarray:
        """Ground truth X_WO of a task object (see :meth:`World.object_pose`)."""
        return self._call("object_pose", name, index)

    def check(self, task: str):
        """The task's success check (:func:`litebot.sim.tasks.check`), run in the simulator."""
        return self._call("check", task)

    def peak_rss_mib(self) -> float:
        """The simulator process's peak resident set so far, MiB."""
        if self._conn is None:
            return float("nan") if self.simulator_peak_rss_mib is None else self.simulator_peak_rss_mib
        return self._call("peak_rss_mib")

    # -- life cycle --------------------------------------------------------------------------
    def close(self) -> None:
        """Close the world and end the child; records :attr:`simulator_peak_rss_mib`. Safe twice."""
        if self._conn is not None:
            try:
                self._conn.send(("close", (), {}))
                status, payload = self._conn.recv()
                if status == "ok":
                    self.simulator_peak_rss_mib = float(payload)
            except (EOFError, OSError, BrokenPipeError):
                pass
        self._reap()

    @property
    def pid(self) -> Optional[int]:
        """The child's process id (None once closed)."""
        return None if self._proc is None else self._proc.pid


def main(argv=None) -> int:
    """The child's entry point: ``python -m litebot.sim.process ADDRESS`` (key in the environment)."""
    argv = sys.argv[1:] if argv is None else argv
    key = bytes.fromhex(os.environ.pop("LITEBOT_SIM_KEY"))
    _serve(Client(argv[0], family="AF_UNIX", authkey=key))
    return 0


if __name__ == "__main__":
    # the package's copy of this module, so what crosses the pipe names litebot.sim.process
    # (importing litebot.sim silenced PyBullet's greeting: litebot.sim._import_pybullet_quietly)
    from litebot.sim import process
    sys.exit(process.main())
