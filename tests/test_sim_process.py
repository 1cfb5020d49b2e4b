"""The simulated robot in its own process: the same world, the same answers, errors that keep their
type, a child that is gone when closed, and the memory that moves out of the caller's process."""

import os
import signal
from pathlib import Path

import numpy as np
import pytest

from litebot.robot import Observation, Robot
from litebot.scenes import DEFAULT_TRIAL
from litebot.sim import RendererError, UnreachableError, World, start_pose
from litebot.sim.process import SimProcessError, WorldProcess


@pytest.fixture(scope="module")
def pair():
    """The default trial built twice: in a child process and inline."""
    with WorldProcess(DEFAULT_TRIAL, image_size=96) as remote, \
            World.from_trial(DEFAULT_TRIAL, image_size=96) as local:
        yield remote, local


def test_it_is_a_robot_in_another_process(pair):
    remote, _ = pair
    assert isinstance(remote, Robot)
    assert remote.pid is not None and remote.pid != os.getpid()
    assert remote.renderer in ("egl", "tiny") and remote.camera.width == 96


def test_answers_match_the_inline_world(pair):
    remote, local = pair
    assert remote.settle_report == local.settle_report
    np.testing.assert_allclose(remote.object_pose("mug"), local.object_pose("mug"), atol=1e-9)
    X = start_pose([0.5, 0.0], height=0.62)
    remote.move_to(X)
    local.move_to(X)
    np.testing.assert_allclose(remote.ee_pose(), local.ee_pose(), atol=1e-9)
    np.testing.assert_allclose(remote.camera_pose(), local.camera_pose(), atol=1e-9)
    a, b = remote.capture(), local.capture()
    assert isinstance(a, Observation) and a.renderer == b.renderer
    np.testing.assert_array_equal(a.depth, b.depth)
    np.testing.assert_array_equal(a.segmentation, b.segmentation)
    np.testing.assert_array_equal(a.rgb, b.rgb)
    for robot in (remote, local):  # both, so the two scenes stay alike for the next tests
        robot.close_gripper()
        assert robot.gripper_closed
        robot.open_gripper()
        assert not robot.gripper_closed


def test_frames_larger_than_the_shared_buffer_still_arrive(pair):
    """Wrist frames come through shared memory sized for the wrist camera; a larger picture
    (the shoulder view) falls back to the socket and arrives the same."""
    remote, local = pair
    X_WV, camera = local.shoulder_camera((200, 150))
    a, b = remote.render(X_WV, camera), local.render(X_WV, camera)
    assert a.rgb.shape == (150, 200, 3)
    np.testing.assert_array_equal(a.depth, b.depth)
    np.testing.assert_array_equal(remote.shoulder_view((200, 150)), local.shoulder_view((200, 150)))


def test_a_world_without_segmentation_sends_none():
    with WorldProcess(DEFAULT_TRIAL, image_size=32, renderer="tiny", segmentation=False) as robot:
        obs = robot.capture()
    assert obs.segmentation is None and obs.rgb.shape == (32, 32, 3) and obs.depth.shape == (32, 32)


def test_errors_cross_the_pipe_as_themselves(pair):
    remote, _ = pair
    X = start_pose([0.5, 0.0])
    X[:3, 3] = [3.0, 0.0, 0.5]
    with pytest.raises(UnreachableError, match="out of reach") as err:
        remote.move_to(X)
    assert err.value.position_error > 1.0
    with pytest.raises(KeyError, match="no object 'teapot'"):
        remote.object_pose("teapot")


def test_reach_query_crosses_the_pipe(pair):
    remote, local = pair
    X_before = remote.ee_pose()
    far = start_pose([0.5, 0.0], height=0.45)
    far[:3, 3] = [0.9, 0.0, 0.45]
    for X in (start_pose([0.5, 0.1], height=0.55), far):
        a, b = remote.check_reach(X), local.check_reach(X)
        assert bool(a) == bool(b) and a.position_error_m == pytest.approx(b.position_error_m, abs=1e-6)
    assert not remote.check_reach(far)
    np.testing.assert_allclose(remote.ee_pose(), X_before, atol=1e-12)


def test_task_check_runs_in_the_simulator(pair):
    remote, _ = pair
    outcome = remote.check("mug")
    assert not outcome and "not held" in outcome.message  # nothing picked it up


def test_a_world_that_cannot_be_built_raises_its_own_error():
    with pytest.raises(RendererError, match="renderer must be one of"):
        WorldProcess(DEFAULT_TRIAL, renderer="raytracer", image_size=32)


def test_a_dead_child_is_a_named_error_and_close_is_safe():
    robot = WorldProcess(DEFAULT_TRIAL, image_size=32, renderer="tiny")
    os.kill(robot.pid, signal.SIGKILL)
    with pytest.raises(SimProcessError, match="ended during 'capture'"):
        robot.capture()
    robot.close()
    robot.close()
    with pytest.raises(SimProcessError, match="closed"):
        robot.ee_pose()


def test_memory_is_reported_and_the_child_is_gone_after_close():
    with WorldProcess(DEFAULT_TRIAL, image_size=64) as robot:
        robot.capture()
        pid, live = robot.pid, robot.peak_rss_mib()
    # a world with its robot, table and objects holds well over 50 MiB (measured ~150 tiny, ~500 EGL)
    assert live > 50 and robot.simulator_peak_rss_mib >= live
    assert robot.pid is None
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)


def _resident_mapping(mib):
    """``mib`` MiB of fresh anonymous memory, every page written: resident, and returned to the
    kernel by ``close()``. (np.ones might reuse a hole in malloc's heap that is resident already,
    and freeing it might keep the pages: see tests/test_resources.py.)"""
    import mmap

    region = mmap.mmap(-1, mib << 20)
    np.frombuffer(region, np.uint8)[:] = 1
    return region


def test_the_simulators_peak_is_its_own_not_its_parents():
    """Linux carries getrusage's ru_maxrss across fork and exec; the figure must not."""
    from litebot.resources import peak_rss_mib

    ballast = _resident_mapping(400)  # held by this process while the child starts
    with WorldProcess(DEFAULT_TRIAL, image_size=32, renderer="tiny") as robot:
        robot.capture()
    assert peak_rss_mib() > 400
    # a TinyRenderer world holds ~150-200 MiB (measured), far less than the 400 MiB parent
    assert robot.simulator_peak_rss_mib < 350, robot.simulator_peak_rss_mib
    ballast.close()


def test_the_peak_can_start_afresh():
    from litebot.resources import peak_rss_mib, reset_peak_rss

    _resident_mapping(300).close()  # the pages go back to the kernel at once
    before = peak_rss_mib()
    assert reset_peak_rss()  # Linux; the figure would otherwise span the process's life
    assert peak_rss_mib() < before - 250


def test_no_pybullet_greeting_reaches_stderr():
    """PyBullet prints "pybullet build time: ..." to stderr at its first import in a process;
    neither the caller importing ``litebot.sim`` nor a world's own process lets it through (it
    broke ``litebot eval``'s progress bar once a trial). An error still reaches stderr."""
    import subprocess
    import sys

    code = ("import sys\nfrom litebot.sim.process import WorldProcess\n"
            "with WorldProcess(image_size=32) as w:\n    w.capture()\n"
            "print('after', file=sys.stderr)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
                         cwd=str(Path(__file__).resolve().parents[1]))
    assert out.returncode == 0, out.stderr
    assert "build time" not in out.stderr and "build time" not in out.stdout, out.stderr
    assert "after" in out.stderr
