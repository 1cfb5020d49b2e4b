"""The five tasks' success checks, and scripted ground-truth solutions to check them with.

Both read ground truth (object poses and contacts), so they live on the simulator's side: only
evaluation and tests call them, never the pipeline.

- lego, mug, ball, jenga: picked up. At the end the object is at least 10 cm above where it
  rested and still between the fingers after a 1 s hold.
- domino: the line is knocked over. Every domino is tilted past 60 degrees.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pybullet as p

from ..scenes import TASK_NAMES
from .panda import FINGER_JOINTS
from .world import TABLE_TOP_Z, World

LIFT_M = 0.10
HOLD_S = 1.0
TOPPLE_DEG = 60.0


@dataclass(frozen=True)
class TaskOutcome:
    """Did the task succeed, and the figures that decided it."""

    task: str
    success: bool
    message: str
    details: dict = field(default_factory=dict)

    def __bool__(self) -> bool:
        return self.success


def rest_height(world: World, name: str) -> float:
    """Where the task object rested when the scene settled (``World.settle`` records it)."""
    if name not in world.rest_heights:
        raise ValueError(f"{name!r} has no resting height: build the world with World.from_trial "
                         "or call world.settle() after adding objects")
    return world.rest_heights[name]


def _between_fingers(world: World, body: int) -> bool:
    touching = {c[3] for c in p.getContactPoints(world.robot.body, body, physicsClientId=world.client)}
    return all(f in touching for f in FINGER_JOINTS)


def check_pick(world: World, name: str, hold_s: float = HOLD_S) -> TaskOutcome:
    """The pick check: hold for ``hold_s`` seconds, then object >= 10 cm up and between fingers.

    ``details``: ``lift_m`` and ``held`` at the end of the hold; ``held_start`` and
    ``lift_start_m`` when the hold began (whether the object was between the fingers at all).
    """
    z0 = rest_height(world, name)
    body = world.objects[name].body
    # read (not stepped) before the hold: tells a grasp that missed from an object dropped later
    held_start = _between_fingers(world, body)
    lift_start = float(world.object_pose(name)[2, 3]) - z0
    world.step(int(hold_s / world.time_step))
    z = float(world.object_pose(name)[2, 3])
    held = _between_fingers(world, body)
    lifted = z - z0 >= LIFT_M
    ok = held and lifted
    msg = (f"{name} lifted {100 * (z - z0):.1f} cm and {'held' if held else 'not held'} "
           f"between the fingers after {hold_s:.0f} s")
    return TaskOutcome(name, ok, msg, {"lift_m": z - z0, "held": held, "held_start": held_start,
                                       "lift_start_m": lift_start})


def check_domino(world: World, wait_s: float = 3.0) -> TaskOutcome:
    """Every domino of the line tilted past 60 degrees from upright, after ``wait_s`` seconds
    for the cascade to run its course."""
    world.step(int(wait_s / world.time_step))
    tilts = []
    for body in world.objects["domino"].bodies:
        _, quat = p.getBasePositionAndOrientation(body, physicsClientId=world.client)
        up = np.array(p.getMatrixFromQuaternion(quat)).reshape(3, 3)[:, 2]
        tilts.append(float(np.degrees(np.arccos(np.clip(up[2], -1.0, 1.0)))))
    fallen = sum(t > TOPPLE_DEG for t in tilts)
    ok = fallen == len(tilts)
    return TaskOutcome("domino", ok, f"{fallen} of {len(tilts)} dominoes tilted past {TOPPLE_DEG:.0f} deg",
                       {"tilts_deg": tilts})


def check(world: World, task: str) -> TaskOutcome:
    """The success check of ``task`` in ``world``."""
    if task not in TASK_NAMES:
        raise ValueError(f"unknown task {task!r}; known tasks are {list(TASK_NAMES)}")
    if task == "domino":
        return check_domino(world)
    return check_pick(world, task)


# -- scripted ground-truth solutions ---------------------------------------------------------

def _down(yaw: float, position) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    X = np.eye(4)
    # pointing down (rotation of pi about x), then turned by yaw about the vertical
    X[:3, :3] = np.array([[c, s, 0.0], [s, -c, 0.0], [0.0, 0.0, -1.0]])
    X[:3, 3] = position
    return X


def _yaw(X: np.ndarray) -> float:
    return float(np.arctan2(X[1, 0], X[0, 0]))


def grasp_pose(world: World, task: str) -> np.ndarray:
    """A grasp X_WE for a pick task from the object's true pose (the scripted solution's)."""
    X_WO = world.object_pose(task)
    yaw = _yaw(X_WO)
    if task == "mug":
        # by the handle: its outer bar, 7.5 cm out along the mug's y; fingers close along mug x
        p_W = X_WO[:3, :3] @ [0.0, 0.075, 0.055] + X_WO[:3, 3]
        return _down(yaw + np.pi / 2, p_W)
    if task == "jenga":
        return _down(yaw, X_WO[:3, 3])  # fingers close across its 5 cm width
    if task == "lego":
        return _down(yaw, X_WO[:3, 3] + [0, 0, 0.004])
    return _down(0.0, X_WO[:3, 3])  # ball


def scripted_solution(world: World, task: str):
    """Do ``task`` from ground truth: the reference that the success checks are tested with.

    Returns the list of (end-effector pose, gripper closed) keyframes it executed.
    """
    keyframes = []

    def go(X, closed=None):
        world.move_to(X)
        if closed is not None:
            world.close_gripper() if closed else world.open_gripper()
        keyframes.append((X.copy(), world.gripper_closed))

    if task == "domino":
        X_WO = world.object_pose("domino")
        yaw = _yaw(X_WO)
        line_x = X_WO[:3, 0]
        base = X_WO[:3, 3].copy()
        base[2] = TABLE_TOP_Z + 0.035
        world.close_gripper()
        go(_down(yaw + np.pi / 2, base - 0.05 * line_x + [0, 0, 0.1]))
        go(_down(yaw + np.pi / 2, base - 0.05 * line_x))
        go(_down(yaw + np.pi / 2, base + 0.03 * line_x))
        return keyframes
    X_grasp = grasp_pose(world, task)
    above = X_grasp.copy()
    above[2, 3] += 0.12
    go(above, closed=False)
    go(X_grasp)
    go(X_grasp, closed=True)
    lifted = X_grasp.copy()
    lifted[2, 3] += 0.15
    go(lifted)
    return keyframes
