"""The tasks' success checks, and scripted ground-truth solutions to check them with.

Both read ground truth (object poses and contacts), so they live on the simulator's side: only
evaluation and tests call them, never the pipeline.

- lego, mug, ball, jenga: picked up. At the end the object is at least 10 cm above where it
  rested and still between the fingers after a 1 s hold.
- domino: the line is knocked over. Every domino is tilted past 60 degrees.

The two-object tasks of thesis 5.1 (pick one object, put it into or onto another:
``litebot.scenes.MULTISTAGE_TASKS``) are checked after the scene settles for 1 s, the gripper
left as the run left it (a check that opened it would drop a lego still held over the tray
into it):

- lego_tray, ball_tray: the object lies in the tray. Its centre, in the tray's frame, is inside
  the tray's floor (the 12.6 cm square between the walls' inner faces,
  :func:`litebot.sim.objects.tray_geometry`) and below the rim (3.8 cm up), and it is not
  between the fingers.
- lego_jenga: the lego stands on the jenga block. Its centre is over the block's top face (in
  the block's frame), its lowest corner within 1 cm of that face's height, its vertical tilted
  less than 20 degrees, and it is not between the fingers.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Dict, Optional, Sequence

import numpy as np
import pybullet as p

from ..camera import transform_points
from ..rotations import invert_pose
from ..scenes import MULTISTAGE_TASKS, TASK_NAMES, load_plugins, register_task_name, task_names
from .objects import tray_geometry
from .panda import FINGER_JOINTS
from .world import TABLE_TOP_Z, World

LIFT_M = 0.10
HOLD_S = 1.0
TOPPLE_DEG = 60.0
SETTLE_S = 1.0  # the two-object checks let the scene come to rest this long first
STACK_GAP_M = 0.01  # the lego's lowest corner within this of the block's top face
STACK_TILT_DEG = 20.0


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


def check_pick(world: World, name: str, hold_s: float = HOLD_S, lift_m: float = LIFT_M,
               task: Optional[str] = None) -> TaskOutcome:
    """The pick check: hold for ``hold_s`` seconds, then object >= ``lift_m`` (10 cm) up and
    between the fingers. ``task`` names the outcome (``name`` by default).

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
    lifted = z - z0 >= lift_m
    ok = held and lifted
    msg = (f"{name} lifted {100 * (z - z0):.1f} cm and {'held' if held else 'not held'} "
           f"between the fingers after {hold_s:.0f} s")
    return TaskOutcome(task or name, ok, msg, {"lift_m": z - z0, "held": held, "held_start": held_start,
                                       "lift_start_m": lift_start})


def _tilt_deg(R_WO: np.ndarray) -> float:
    """Angle between a body's z axis and the world's vertical, degrees."""
    return float(np.degrees(np.arccos(np.clip(R_WO[2, 2], -1.0, 1.0))))


def check_domino(world: World, wait_s: float = 3.0) -> TaskOutcome:
    """Every domino of the line tilted past 60 degrees from upright, after ``wait_s`` seconds
    for the cascade to run its course."""
    world.step(int(wait_s / world.time_step))
    tilts = [_tilt_deg(world.object_pose("domino", i)[:3, :3])
             for i in range(len(world.objects["domino"].bodies))]
    fallen = sum(t > TOPPLE_DEG for t in tilts)
    ok = fallen == len(tilts)
    return TaskOutcome("domino", ok, f"{fallen} of {len(tilts)} dominoes tilted past {TOPPLE_DEG:.0f} deg",
                       {"tilts_deg": tilts})


def _settled(world: World, settle_s: float) -> None:
    world.step(int(settle_s / world.time_step))


def check_in_tray(world: World, task: str, name: str, settle_s: float = SETTLE_S) -> TaskOutcome:
    """``name`` lies in the tray: after ``settle_s`` seconds its centre, in the tray's frame, is
    inside the floor's square and below the rim (:func:`litebot.sim.objects.tray_geometry`), and
    it is not between the fingers.

    ``details``: ``p_TO`` (the centre in the tray's frame, metres), ``inside``, ``below_rim``,
    ``held``, and ``inner_half_m`` and ``rim_z`` it was measured against.
    """
    _settled(world, settle_s)
    tray = tray_geometry()
    X_TW = invert_pose(world.object_pose("tray"))
    p_TO = transform_points(X_TW, world.object_pose(name)[:3, 3])[0]
    inside = bool(np.all(np.abs(p_TO[:2]) <= tray.inner_half_m))
    below = bool(p_TO[2] < tray.rim_z)
    held = _between_fingers(world, world.objects[name].body)
    ok = inside and below and not held
    where = "inside" if inside else f"outside (the floor is +-{100 * tray.inner_half_m:.1f} cm)"
    msg = (f"{name} {100 * np.hypot(*p_TO[:2]):.1f} cm from the tray's centre, {where}, "
           f"{100 * p_TO[2]:.1f} cm above its base (rim {100 * tray.rim_z:.1f} cm), "
           f"{'held' if held else 'not held'} between the fingers")
    return TaskOutcome(task, ok, msg, {"p_TO": p_TO.tolist(), "inside": inside, "below_rim": below,
                                       "held": held, "inner_half_m": tray.inner_half_m,
                                       "rim_z": tray.rim_z})


def _box_half_extents(world: World, name: str) -> np.ndarray:
    """Half the sides of an object's collision box along its own axes (the lego's box is turned
    in its file: 90 degrees about x), metres."""
    shape = p.getCollisionShapeData(world.objects[name].body, -1, physicsClientId=world.client)[0]
    R_OS = np.array(p.getMatrixFromQuaternion(shape[6])).reshape(3, 3)
    return np.abs(R_OS) @ (np.asarray(shape[3], dtype=float) / 2.0)


def check_on_top(world: World, task: str, name: str, base: str,
                 settle_s: float = SETTLE_S) -> TaskOutcome:
    """``name`` stands on ``base``'s top face: after ``settle_s`` seconds its centre is over the
    face (in ``base``'s frame, within its box's half sides), its lowest corner within
    ``STACK_GAP_M`` of the face's height, its vertical tilted less than ``STACK_TILT_DEG``, and
    it is not between the fingers. The top face is that of ``base``'s box axis nearest the
    vertical (the jenga block lying flat: its 3 cm side).

    ``details``: ``p_BO`` (the centre in the base's frame), ``over``, ``gap_m`` (lowest corner
    above the face), ``tilt_deg``, ``held``.
    """
    _settled(world, settle_s)
    X_WB, X_WO = world.object_pose(base), world.object_pose(name)
    half_B, half_O = _box_half_extents(world, base), _box_half_extents(world, name)
    up = int(np.argmax(np.abs(X_WB[2, :3])))  # the base's own axis nearest the vertical
    across = [i for i in range(3) if i != up]
    p_BO = transform_points(invert_pose(X_WB), X_WO[:3, 3])[0]
    over = bool(np.all(np.abs(p_BO[across]) <= half_B[across]))
    top_z = X_WB[2, 3] + np.abs(X_WB[2, :3]) @ half_B
    bottom_z = X_WO[2, 3] - np.abs(X_WO[2, :3]) @ half_O
    gap, tilt = float(bottom_z - top_z), _tilt_deg(X_WO[:3, :3])
    held = _between_fingers(world, world.objects[name].body)
    ok = over and abs(gap) <= STACK_GAP_M and tilt < STACK_TILT_DEG and not held
    msg = (f"{name} {'over' if over else 'not over'} the {base}'s top, its bottom "
           f"{100 * gap:+.1f} cm from it, tilted {tilt:.0f} deg, "
           f"{'held' if held else 'not held'} between the fingers")
    return TaskOutcome(task, ok, msg, {"p_BO": p_BO.tolist(), "over": over, "gap_m": gap,
                                       "tilt_deg": tilt, "held": held})


@dataclass(frozen=True)
class RegisteredTask:
    """A task of your own (:func:`register_task`).

    Attributes
    ----------
    name : str
    check : callable
        ``check(world) -> TaskOutcome`` (or anything truthy on success), run when the run ends.
    objects : tuple of str
        The object it manipulates (one: a single-stage task).
    grasp : callable or None
        ``grasp(world) -> X_WE``, ndarray of shape (4, 4): where the scripted solution closes
        the fingers, from ground truth (None: from above, at the object's centre).
    solve : callable or None
        ``solve(world) -> keyframes``: a whole scripted solution instead of the pick at ``grasp``.
    """

    name: str
    check: Callable
    objects: tuple
    grasp: Optional[Callable] = None
    solve: Optional[Callable] = None


_REGISTERED: Dict[str, RegisteredTask] = {}


def register_task(name: str, check: Callable, objects: Optional[Sequence[str]] = None,
                  demo_scene=None, grasp: Optional[Callable] = None,
                  solve: Optional[Callable] = None) -> RegisteredTask:
    """Teach LiteBot a task of your own: its check, its scripted solution, its demo scene.

    Parameters
    ----------
    name : str
        The task's name (trial ids are ``<name>-...``); it may be its object's name.
    check : callable
        ``check(world) -> TaskOutcome``: success read from ground truth when a run ends (e.g.
        ``lambda world: check_pick(world, "toy_duck", lift_m=0.05, task=name)``).
    objects : sequence of str, optional
        The registered object it manipulates (:func:`litebot.sim.objects.register_object`);
        ``(name,)`` by default. One object: the task has one stage.
    demo_scene : dict or litebot.scenes.Trial, optional
        The scene its demonstration is recorded in, a trial of this task: ``litebot suite``
        draws fresh trials around it (:func:`litebot.scenes.generate_suite`).
    grasp : callable, optional
        ``grasp(world) -> X_WE`` (4, 4): the scripted solution's grasp; it comes down from 12 cm
        above, closes the fingers and lifts 15 cm, as :func:`scripted_solution` does for the
        shipped picks. Default: the hand pointing down at the object's centre.
    solve : callable, optional
        ``solve(world) -> keyframes`` instead, for a task that is no pick.

    Returns
    -------
    RegisteredTask

    Raises
    ------
    litebot.scenes.SceneError
        For a name LiteBot ships, an unknown object or a demo scene of another task.
    """
    objects = tuple(objects) if objects is not None else (name,)
    if len(objects) != 1:
        raise ValueError(f"task {name!r}: one object (a single-stage task), got {list(objects)}")
    task = RegisteredTask(name, check, objects, grasp, solve)
    _REGISTERED[name] = task
    register_task_name(name, objects, demo_scene)
    return task


def registered_task(name: str) -> Optional[RegisteredTask]:
    """The :class:`RegisteredTask` of ``name``, or None for a shipped or unknown task."""
    if name not in _REGISTERED and name not in TASK_NAMES:
        load_plugins()
    return _REGISTERED.get(name)


def _check_registered(world: World, own: RegisteredTask) -> TaskOutcome:
    outcome = own.check(world)
    if isinstance(outcome, TaskOutcome):
        return outcome
    return TaskOutcome(own.name, bool(outcome), f"{own.name}: the check said {outcome!r}")


def check(world: World, task: str) -> TaskOutcome:
    """The success check of ``task`` in ``world`` (a registered task's own, :func:`register_task`)."""
    if task not in TASK_NAMES:
        own = registered_task(task)
        if own is None:
            raise ValueError(f"unknown task {task!r}; known tasks are {list(task_names())}")
        return _check_registered(world, own)
    if task == "domino":
        return check_domino(world)
    if task in MULTISTAGE_TASKS:
        picked, placed = MULTISTAGE_TASKS[task]
        if placed == "tray":
            return check_in_tray(world, task, picked)
        return check_on_top(world, task, picked, placed)
    return check_pick(world, task)


# -- scripted ground-truth solutions ---------------------------------------------------------

def _down(yaw: float, position) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    X = np.eye(4)
    # pointing down (rotation of pi about x), then turned by yaw about the vertical
    X[:3, :3] = np.array([[c, s, 0.0], [s, -c, 0.0], [0.0, 0.0, -1.0]])
    X[:3, 3] = position
    return X


def pointing_down(position, yaw: float = 0.0) -> np.ndarray:
    """X_WE of the hand pointing straight down at ``position`` (metres), turned ``yaw`` radians
    about the vertical: yaw 0 closes the fingers along the world's y. For a ``grasp`` of
    :func:`register_task`.

    Examples
    --------
    >>> pointing_down([0.6, 0.0, 0.45])[:3, 2].tolist()
    [0.0, 0.0, -1.0]
    """
    return _down(yaw, np.asarray(position, dtype=float))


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


#: How far above the surface it is put on the held object is let go, metres: a drop this short
#: does not bounce the ball out of the tray nor tip the lego off the block.
RELEASE_M = 0.01
#: The height of the object's centre above its lowest point when grasped by :func:`grasp_pose`
#: (the lego's half height plus the grasp's 4 mm above its centre; the ball's radius), metres.
HELD_DROP_M = {"lego": 0.0115 + 0.004, "ball": 0.03}


def place_pose(world: World, task: str, X_grasp: np.ndarray) -> np.ndarray:
    """Where the hand lets go in a two-object task, from the placed object's true pose: the
    grasp's orientation, over the centre of the tray or of the block's top face, the held
    object's lowest point ``RELEASE_M`` above the floor or the face."""
    picked, placed = MULTISTAGE_TASKS[task]
    X_WP = world.object_pose(placed)
    if placed == "tray":
        surface = X_WP[2, 3] + tray_geometry().floor_z
    else:
        surface = X_WP[2, 3] + np.abs(X_WP[2, :3]) @ _box_half_extents(world, placed)
    X = X_grasp.copy()
    X[:3, 3] = [X_WP[0, 3], X_WP[1, 3], surface + RELEASE_M + HELD_DROP_M[picked]]
    return X


def scripted_solution(world: World, task: str):
    """Do ``task`` from ground truth: the reference that the success checks are tested with.

    A pick task grasps from above and lifts 15 cm; the domino line is pushed along its axis; a
    two-object task picks its first object so, moves 12 cm above :func:`place_pose`, lowers to
    it, opens the gripper and lifts the hand 12 cm away.

    Returns the list of (end-effector pose, gripper closed) keyframes it executed.
    """
    own = registered_task(task) if task not in TASK_NAMES else None
    if own is not None and own.solve is not None:
        return own.solve(world)
    keyframes = []

    def go(X, closed=None):
        world.move_to(X)
        if closed is not None:
            world.close_gripper() if closed else world.open_gripper()
        keyframes.append((X.copy(), world.gripper_closed))

    def up(X, dz):
        Y = X.copy()
        Y[2, 3] += dz
        return Y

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
    picked = MULTISTAGE_TASKS.get(task, (task,))[0] if own is None else own.objects[0]
    if own is None:
        X_grasp = grasp_pose(world, picked)
    elif own.grasp is not None:
        X_grasp = own.grasp(world)
    else:  # from above, at the object's centre
        X_grasp = _down(0.0, world.object_pose(picked)[:3, 3])
    go(up(X_grasp, 0.12), closed=False)
    go(X_grasp)
    go(X_grasp, closed=True)
    go(up(X_grasp, 0.15))
    if task in MULTISTAGE_TASKS:
        X_place = place_pose(world, task, X_grasp)
        go(up(X_place, 0.12))
        go(X_place)
        go(X_place, closed=False)
        go(up(X_place, 0.12))
    return keyframes
