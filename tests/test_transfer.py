"""Trajectory transfer (thesis 3.5): algebra, and the rotated domino line of Table 4.1.

The domino comparison uses the TRUE offset from the simulator (the first domino's pose in the
demo and live scenes), so that only the transfer rule differs between the two runs.
"""

import numpy as np
import pytest

from litebot.demo import load
from litebot.rotations import matrix_to_quat
from litebot.transfer import TransferError, offset, transfer

pi = np.pi


def _yaw(angle, xyz=(0.0, 0.0, 0.0)):
    c, s = np.cos(angle), np.sin(angle)
    X = np.eye(4)
    X[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    X[:3, 3] = xyz
    return X


def _keyframes(poses, g=0.0):
    return np.array([[*X[:3, 3], *matrix_to_quat(X[:3, :3]), g] for X in poses])


def test_identity_offset_returns_the_demonstration():
    kf = _keyframes([_yaw(0.3, [0.5, 0.1, 0.5]), _yaw(-1.0, [0.4, 0.0, 0.45])])
    for method in ("rigid", "paper"):
        out = transfer(kf, np.eye(4), np.eye(4), method)
        np.testing.assert_allclose(out[:, :3], kf[:, :3], atol=1e-12)
        np.testing.assert_allclose(np.abs(out[:, 3:7] @ kf[:, 3:7].T).diagonal(), 1.0, atol=1e-9)


def test_pure_translation_agrees():
    kf = _keyframes([_yaw(0.3, [0.5, 0.1, 0.5]), _yaw(-1.0, [0.4, 0.0, 0.45])])
    X_demo, X_live = _yaw(0.0, [0.4, 0, 0.6]), _yaw(0.0, [0.5, 0.05, 0.6])
    a, b = transfer(kf, X_demo, X_live, "rigid"), transfer(kf, X_demo, X_live, "paper")
    np.testing.assert_allclose(a, b, atol=1e-9)
    np.testing.assert_allclose(a[:, :3] - kf[:, :3], [[0.1, 0.05, 0]] * 2, atol=1e-12)


def test_rotation_paper_keeps_positions_rigid_turns_them():
    kf = _keyframes([_yaw(0.0, [0.6, 0.0, 0.5])], g=1.0)
    X_demo = _yaw(0.0, [0.5, 0.0, 0.6])
    X_live = _yaw(pi / 2, [0.5, 0.0, 0.6])  # a quarter turn in place
    rigid, paper = transfer(kf, X_demo, X_live, "rigid"), transfer(kf, X_demo, X_live, "paper")
    np.testing.assert_allclose(rigid[0, :3], [0.5, 0.1, 0.5], atol=1e-12)
    np.testing.assert_allclose(paper[0, :3], [0.6, 0.0, 0.5], atol=1e-12)
    np.testing.assert_allclose(np.abs(rigid[0, 3:7] @ paper[0, 3:7]), 1.0, atol=1e-12)  # same O
    assert rigid[0, 7] == paper[0, 7] == 1.0
    np.testing.assert_allclose(offset(X_demo, X_live), X_live @ np.linalg.inv(X_demo))


def test_bad_arguments():
    kf = _keyframes([np.eye(4)])
    with pytest.raises(TransferError, match="one of"):
        transfer(kf, np.eye(4), np.eye(4), "affine")
    bad = np.eye(4)
    bad[0, 0] = 2.0
    with pytest.raises(TransferError, match="not a rigid"):
        transfer(kf, bad, np.eye(4))
    with pytest.raises(TransferError, match="shape"):
        transfer(kf, np.eye(3), np.eye(4))


def _domino_run(method):
    """Execute the domino demonstration transferred by ``method`` with the true offset."""
    from litebot.record import replay
    from litebot.scenes import parse_trial
    from litebot.sim import World
    from litebot.sim.tasks import check

    demo = load("data/demos/domino")
    scene = lambda xy, yaw: parse_trial({"id": "domino-transfer", "task": "domino", "objects": [
        {"name": "domino", "position": [xy[0], xy[1], 0.455], "euler": [0, 0, yaw]}]})
    with World.from_trial(scene([0.5, 0.0], 0.0), image_size=64) as world:
        X_WO_demo = world.object_pose("domino")
    with World.from_trial(scene([0.55, 0.07], -pi / 4), image_size=64) as world:
        X_motion = world.object_pose("domino") @ np.linalg.inv(X_WO_demo)
        X_WE_live = X_motion @ demo.context.X_WE  # the perfectly aligned end effector
        kf = transfer(demo.keyframes, demo.context.X_WE, X_WE_live, method)
        world.move_to(X_WE_live, teleport=True)
        replay(demo, world, steps=60, from_context=False, keyframes=kf)
        return check(world, "domino")


def test_domino_line_rotated_about_its_first_domino():
    """Appendix B: the line turned by -pi/4 about its first domino. Rigid transfer pushes along
    the turned line and topples it; the paper's P + M pushes along the old direction."""
    rigid = _domino_run("rigid")
    paper = _domino_run("paper")
    assert rigid.success, rigid.message
    assert not paper.success, paper.message
