"""Recording demonstrations by jogging the arm, and replaying them (thesis 3.1.2, 5.1).

The thesis's recorder was driven by a game controller: the user moves the end effector in
Cartesian world coordinates, saves the current pose as a keyframe when it is right, and can
revert the arm to the last saved keyframe after a mistake. :class:`Recorder` is that program
without the controller: each button of :func:`litebot.widgets.recorder_panel` (or each line of
``data/record_demos.py``) calls one of its methods. It touches the arm only through the
:class:`litebot.robot.Robot` protocol, as does :func:`replay`.

For a multi-stage task (thesis 5.1: pick the spoon, then place it in the mug) the recorder
captures a context for each stage: at every gripper change when ``auto_stage`` is on, and
wherever the demonstrator cuts by hand (:meth:`Recorder.cut_stage`).

Convention: quaternions are [x, y, z, w]; poses are 4x4 matrices in the world frame, metres.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import List, Optional, Tuple

import numpy as np

from .demo import Demonstration, Stage, make_meta
from .robot import MoveRefused, Observation, Robot
from .rotations import axis_angle_to_quat, quat_to_matrix

AXES = {"x": 0, "y": 1, "z": 2}
DEFAULT_TRANSLATE_M = 0.02
DEFAULT_ROTATE_RAD = np.radians(15.0)
BLOCKED_M = 0.005  # measured pose this far from the commanded one: something is in the way
REPLAY_STEPS = 200  # interpolation waypoints between keyframes: our choice (3.1.2 gives no number)


class RecorderError(RuntimeError):
    """The recorder cannot do what was asked; the message says what to do first."""


class NoContextError(RecorderError):
    """Finishing a demonstration whose context (thesis 3.2.4) was never captured."""


class NoKeyframesError(RecorderError):
    """Finishing a demonstration with no keyframes."""


@dataclass(frozen=True)
class JogResult:
    """What one arm motion did. Falsy when the arm did not move.

    Attributes
    ----------
    ok : bool
    message : str
        What happened, or why the arm stayed put and what to try.
    X_WE : ndarray of shape (4, 4)
        The commanded end-effector pose after the action (unchanged on failure).
    residual_m : float
        Distance between the measured and the commanded end-effector position, metres.
    """

    ok: bool
    message: str
    X_WE: np.ndarray
    residual_m: float = 0.0

    def __bool__(self) -> bool:
        return self.ok


def jogged_pose(X_WE: np.ndarray, dp_W=(0.0, 0.0, 0.0), rotvec_E=(0.0, 0.0, 0.0)) -> np.ndarray:
    """The pose after a jog: translated in world coordinates, rotated about its own axes.

    Parameters
    ----------
    X_WE : ndarray of shape (4, 4)
        Current end-effector pose.
    dp_W : array_like of shape (3,)
        Translation in the world frame, metres.
    rotvec_E : array_like of shape (3,)
        Rotation vector (axis times angle, radians) in the end effector's own frame, applied
        about the end effector's origin: ``R_WE' = R_WE R(rotvec_E)``.

    Returns
    -------
    ndarray of shape (4, 4)
    """
    X = np.array(X_WE, dtype=float)
    rotvec = np.asarray(rotvec_E, dtype=float)
    angle = float(np.linalg.norm(rotvec))
    if angle > 0.0:
        X[:3, :3] = X[:3, :3] @ quat_to_matrix(axis_angle_to_quat(rotvec / angle, angle))
    X[:3, 3] += np.asarray(dp_W, dtype=float)
    return X


class Recorder:
    """Record one demonstration by jogging an arm (thesis 3.1.2), in one stage or several (5.1).

    Capture the context first (:meth:`capture_context`, thesis 3.2.4: the scene before the
    demonstration), then jog the end effector, open or close the gripper, and save keyframes
    (:meth:`keyframe`); :meth:`undo` brings the arm back to the last keyframe. :meth:`finish`
    returns the :class:`~litebot.demo.Demonstration`.

    Stages (thesis 5.1). A new stage starts, with its own context captured by
    ``robot.capture()`` as the first one is, in two ways:

    - with ``auto_stage`` on, when a saved keyframe changes the gripper: the context is captured
      right after that keyframe is saved, before the arm moves on, so it shows what the live
      camera will see at test time once that keyframe has been executed (the pose reached, the
      gripper closed or opened), and the stage starts at the next keyframe, where
      :func:`litebot.demo.split_stages` puts the boundary. We capture at the keyframe rather than
      at the gripper button so that jogging between the toggle and the save moves the view too.
    - by hand, :meth:`cut_stage` (the panel's "cut stage here"): the context is captured at the
      current pose, which need not be a keyframe's (move up to see the next object whole), and
      the stage starts at the next keyframe saved.

    A stage whose start is dropped with its keyframe (:meth:`drop_keyframe`) goes too; a stage
    cut after the last keyframe holds none and :meth:`finish` leaves it out.

    Keyframes store the commanded pose (reached within the arm's tolerance, 1 mm and 0.5 degrees
    in the simulator), so jogs add up exactly: two presses of 2 cm are 4 cm.

    Parameters
    ----------
    robot : Robot
        The arm, e.g. a ``litebot.sim.World``.
    translate_step : float
        Metres per translation press.
    rotate_step : float
        Radians per rotation press.
    steps : int, optional
        Interpolation waypoints per motion, passed to ``robot.move_to``; None lets the robot
        choose (1 cm / 3 degrees per waypoint in the simulator).
    auto_stage : bool
        Start a new stage at each gripper change. Off by default: every single-object task
        closes the gripper once, to grasp what it then lifts or pushes, and its object of
        interest never changes; with this on, the five demonstrations of ``data/demos`` recorded
        again would become two stages each, and the pipeline would stop after the grasp to align
        again to the object in its hand. Turn it on for tasks whose object of interest changes
        when the gripper does.

    Attributes
    ----------
    context : Observation or None
        Stage 0's context.
    keyframes : list of (ndarray of shape (4, 4), int)
        Pose and gripper state (0 open, 1 closed) of each saved keyframe.
    later_stages : list of Stage
        The stages after the first, in order of their start keyframe.
    auto_stage : bool
    actions : list of dict
        Every action taken, in order: the recipe to record the same demonstration again.
    message : str
        What the last action did.
    """

    def __init__(self, robot: Robot, translate_step: float = DEFAULT_TRANSLATE_M,
                 rotate_step: float = DEFAULT_ROTATE_RAD, steps: Optional[int] = None,
                 auto_stage: bool = False):
        self.robot = robot
        self.translate_step = float(translate_step)
        self.rotate_step = float(rotate_step)
        self.steps = steps
        self.target = np.array(robot.ee_pose(), dtype=float)
        self.gripper = int(bool(robot.gripper_closed))
        self.context: Optional[Observation] = None
        self.keyframes: List[Tuple[np.ndarray, int]] = []
        self.later_stages: List[Stage] = []
        self.auto_stage = bool(auto_stage)
        self.actions: List[dict] = []
        self.message = "ready: capture the context, then jog and save keyframes"

    # -- motion ------------------------------------------------------------------------------
    def _move(self, X_WE: np.ndarray, what: str) -> JogResult:
        try:
            if self.steps is None:
                self.robot.move_to(X_WE)
            else:
                self.robot.move_to(X_WE, steps=self.steps)
        except MoveRefused as e:  # the simulator's UnreachableError, a real driver's own refusal
            self.message = f"{what}: not done, the arm stayed put. {e}"
            return JogResult(False, self.message, self.target.copy())
        self.target = np.array(X_WE, dtype=float)
        residual = float(np.linalg.norm(self.robot.ee_pose()[:3, 3] - self.target[:3, 3]))
        self.message = f"{what}: end effector at {np.round(self.target[:3, 3], 3).tolist()} m"
        if residual > BLOCKED_M:
            self.message += (f"; it stopped {1000 * residual:.0f} mm short, something is in the way: "
                             "undo, or jog back")
        return JogResult(True, self.message, self.target.copy(), residual)

    def jog(self, dp_W=(0.0, 0.0, 0.0), rotvec_E=(0.0, 0.0, 0.0)) -> JogResult:
        """Move by ``dp_W`` (world frame, metres) and rotate by ``rotvec_E`` (own axes, radians).

        Returns a falsy :class:`JogResult` when the pose is out of reach; the arm does not move.
        """
        dp, rv = [float(v) for v in dp_W], [float(v) for v in rotvec_E]
        self.actions.append({"do": "jog", "dp_W": dp, "rotvec_E": rv})
        what = " and ".join(([f"move {np.round(dp, 4).tolist()} m"] if any(dp) else [])
                            + ([f"turn {np.round(np.degrees(rv), 2).tolist()} deg"] if any(rv) else []))
        return self._move(jogged_pose(self.target, dp, rv), what or "stay")

    def translate(self, axis: str, sign: int = 1, step: Optional[float] = None) -> JogResult:
        """One press of a translation button: ``sign * step`` metres along world ``axis``."""
        if axis not in AXES:
            raise ValueError(f"axis must be one of {list(AXES)}, got {axis!r}")
        dp = np.zeros(3)
        dp[AXES[axis]] = np.sign(sign) * (self.translate_step if step is None else float(step))
        return self.jog(dp_W=dp)

    def rotate(self, axis: str, sign: int = 1, step: Optional[float] = None) -> JogResult:
        """One press of a rotation button: ``sign * step`` radians about the end effector's own
        ``axis`` (for a hand pointing down, +z turns it clockwise seen from above)."""
        if axis not in AXES:
            raise ValueError(f"axis must be one of {list(AXES)}, got {axis!r}")
        rv = np.zeros(3)
        rv[AXES[axis]] = np.sign(sign) * (self.rotate_step if step is None else float(step))
        return self.jog(rotvec_E=rv)

    def go_to(self, X_WE: np.ndarray) -> JogResult:
        """Move straight to a pose (a preset, such as a start pose looking down at the table)."""
        X_WE = np.asarray(X_WE, dtype=float)
        self.actions.append({"do": "go_to", "X_WE": X_WE.tolist()})
        return self._move(X_WE, "go to pose")

    # -- gripper -----------------------------------------------------------------------------
    def close_gripper(self) -> None:
        self.actions.append({"do": "close_gripper"})
        self.robot.close_gripper()
        self.gripper = 1
        self.message = "gripper closed"

    def open_gripper(self) -> None:
        self.actions.append({"do": "open_gripper"})
        self.robot.open_gripper()
        self.gripper = 0
        self.message = "gripper opened"

    def toggle_gripper(self) -> None:
        """Close an open gripper, open a closed one (the panel's single gripper button)."""
        self.open_gripper() if self.gripper else self.close_gripper()

    # -- the demonstration -------------------------------------------------------------------
    def capture_context(self) -> Observation:
        """Capture Sigma, the wrist RGB-D image at the current pose (thesis 3.2.4).

        Raises
        ------
        RecorderError
            After the first keyframe: the context must show the scene before the demonstration
            touched it. Start a new Recorder (in a fresh scene) to change it.
        """
        if self.keyframes:
            raise RecorderError("the context must be captured before the first keyframe (thesis 3.2.4: "
                                "the scene as it was when the demonstration began); start a new "
                                "Recorder in a fresh scene to capture another, or cut_stage() to "
                                "start a new stage with its own context (thesis 5.1)")
        self.actions.append({"do": "capture_context"})
        self.context = self.robot.capture()
        self.message = f"context captured at {np.round(self.target[:3, 3], 3).tolist()} m"
        return self.context

    def keyframe(self) -> int:
        """Save the current pose and gripper state as the next keyframe; return its index.

        With :attr:`auto_stage` on, a keyframe whose gripper differs from the previous one's
        ends its stage: the next stage's context is captured here, now.
        """
        self.actions.append({"do": "keyframe"})
        k = len(self.keyframes)
        self.keyframes.append((self.target.copy(), self.gripper))
        self.message = (f"keyframe {k} saved at {np.round(self.target[:3, 3], 3).tolist()} m, gripper "
                        f"{'closed' if self.gripper else 'open'}")
        if self.auto_stage and k > 0 and self.gripper != self.keyframes[k - 1][1]:
            self.actions.append({"do": "stage_at_gripper", "start": k + 1})
            self._capture_stage(k + 1)
        return k

    def cut_stage(self) -> Observation:
        """End the stage at the last keyframe saved: capture the next stage's context here, now
        (thesis 5.1); the next keyframe saved is the new stage's first.

        For an object of interest that changes without the gripper changing, or with
        :attr:`auto_stage` off. Cutting again before the next keyframe captures the context again.

        Raises
        ------
        RecorderError
            Before the first keyframe: stage 0's context is :meth:`capture_context`'s.
        """
        if not self.keyframes:
            raise RecorderError("nothing to cut yet: the first stage's context is capture_context() "
                                "(the panel's 'context' button), before the first keyframe")
        self.actions.append({"do": "cut_stage", "start": len(self.keyframes)})
        return self._capture_stage(len(self.keyframes))

    def _capture_stage(self, start: int) -> Observation:
        context = self.robot.capture()
        replaced = [s for s in self.later_stages if s.start == start]
        self.later_stages = [s for s in self.later_stages if s.start != start] + [Stage(start, context)]
        n = len(self.later_stages)
        self.message += (f"; stage {n} context {'captured again' if replaced else 'captured'} at "
                         f"{np.round(self.target[:3, 3], 3).tolist()} m, the stage starts at keyframe {start}")
        return context

    @property
    def stages(self) -> Tuple[Stage, ...]:
        """Every stage so far, stage 0 first (empty before :meth:`capture_context`); the last may
        still wait for its first keyframe."""
        first = (Stage(0, self.context),) if self.context is not None else ()
        return first + tuple(self.later_stages)

    def undo(self) -> JogResult:
        """Revert the arm to the last saved keyframe, its pose and its gripper state (thesis
        3.1.2); to the pose the context was captured from when there is no keyframe yet."""
        self.actions.append({"do": "undo"})
        return self._revert()

    def drop_keyframe(self) -> JogResult:
        """Forget the last keyframe and revert the arm to the one before it."""
        if not self.keyframes:
            self.message = "no keyframe to drop"
            return JogResult(False, self.message, self.target.copy())
        self.actions.append({"do": "drop_keyframe"})
        self.keyframes.pop()
        # a stage that started after the dropped keyframe started at nothing
        dropped = [s for s in self.later_stages if s.start > len(self.keyframes)]
        self.later_stages = [s for s in self.later_stages if s.start <= len(self.keyframes)]
        result = self._revert()
        if dropped:
            self.message += f"; the stage that began after it is gone ({len(self.stages)} stage(s) left)"
        return result

    def _revert(self) -> JogResult:
        if self.keyframes:
            X, g = self.keyframes[-1]
            label = f"back to keyframe {len(self.keyframes) - 1}"
        elif self.context is not None:
            X, g = self.context.X_WE, self.gripper
            label = "back to the context pose"
        else:
            self.message = "undo: nothing to go back to yet"
            return JogResult(False, self.message, self.target.copy())
        result = self._move(np.asarray(X, dtype=float), label)
        if result and g != self.gripper:
            self.robot.close_gripper() if g else self.robot.open_gripper()
            self.gripper = g
        return result

    # the panel's buttons, and data/record_demos.py's recipes, by name
    BUTTONS = ("+x", "-x", "+y", "-y", "+z", "-z", "+yaw", "-yaw", "gripper", "context",
               "keyframe", "undo", "drop", "cut")

    def press(self, button: str):
        """Do what the panel's button ``button`` does (one of :attr:`BUTTONS`).

        ``"+yaw"`` turns the hand about the vertical by ``+rotate_step`` in the world's sense
        (anticlockwise seen from above) whichever way the hand points.
        """
        if button in ("+x", "-x", "+y", "-y", "+z", "-z"):
            return self.translate(button[1], +1 if button[0] == "+" else -1)
        if button in ("+yaw", "-yaw"):
            return self.turn(+1 if button[0] == "+" else -1)
        actions = {"gripper": self.toggle_gripper, "context": self.capture_context,
                   "keyframe": self.keyframe, "undo": self.undo, "drop": self.drop_keyframe,
                   "cut": self.cut_stage}
        if button not in actions:
            raise ValueError(f"unknown button {button!r}; buttons are {list(self.BUTTONS)}")
        return actions[button]()

    def turn(self, sign: int = 1, step: Optional[float] = None) -> JogResult:
        """Yaw the hand about the world vertical through the end effector by ``sign * step``
        radians (the rotation about its own axis that points most nearly up or down)."""
        angle = np.sign(sign) * (self.rotate_step if step is None else float(step))
        R = self.target[:3, :3]
        k = int(np.argmax(np.abs(R[2])))  # the own axis closest to the vertical
        rv = np.zeros(3)
        rv[k] = angle * np.sign(R[2, k])
        return self.jog(rotvec_E=rv)

    def finish(self, name: str, task: str, notes: str = "", extra: Optional[dict] = None) -> Demonstration:
        """The recorded :class:`~litebot.demo.Demonstration`.

        Its metadata keeps the renderer and image size of the context, ``notes``, and in
        ``extra["actions"]`` the action log (plus anything in ``extra``). Its stages are
        :attr:`stages` but for one cut after the last keyframe (it would hold no keyframe).

        Raises
        ------
        NoContextError
            If :meth:`capture_context` was never called.
        NoKeyframesError
            If no keyframe was saved.
        """
        if self.context is None:
            raise NoContextError("cannot finish: no context was captured. Move the arm where the object "
                                 "is in view and call capture_context() (the panel's 'context' "
                                 "button) before the first keyframe")
        if not self.keyframes:
            raise NoKeyframesError("cannot finish: no keyframes were saved. Jog the arm through the task "
                                   "and call keyframe() (the panel's 'keyframe' button) at each pose")
        poses = np.stack([X for X, _ in self.keyframes])
        gripper = np.array([g for _, g in self.keyframes])
        extra = {**(extra or {}), "actions": list(self.actions)}
        meta = make_meta(self.context, notes=notes, extra=extra)
        later = [s for s in self.later_stages if s.start < len(self.keyframes)]
        return Demonstration.from_poses(name, task, poses, gripper, self.context, meta=meta,
                                        later_stages=later)


# -- replay ----------------------------------------------------------------------------------

@dataclass(frozen=True)
class ReplayResult:
    """What a replay did.

    Attributes
    ----------
    reached : ndarray of shape (K, 4, 4)
        Measured end-effector pose after each keyframe (and its gripper change).
    errors_m : ndarray of shape (K,)
        Distance from each keyframe's position to the position reached, metres.
    final_X_WE : ndarray of shape (4, 4)
    """

    reached: np.ndarray
    errors_m: np.ndarray
    final_X_WE: np.ndarray


def replay(demo: Demonstration, robot: Robot, steps: int = REPLAY_STEPS, from_context: bool = True,
           keyframes=None) -> ReplayResult:
    """Execute a demonstration's keyframes with interpolated motion (thesis 3.1.2).

    Each keyframe's pose is reached along ``steps`` interpolated waypoints (positions linear,
    orientations by slerp, in ``robot.move_to``); its gripper state is applied after the pose
    is reached, so a keyframe that closes the gripper closes it where it was saved.

    Parameters
    ----------
    demo : Demonstration
    robot : Robot
        Needs ``move_to(X_WE, steps=...)``, ``open_gripper``, ``close_gripper`` and ``ee_pose``.
    steps : int
        Interpolation waypoints between consecutive keyframes (200, :data:`REPLAY_STEPS`, is
        our choice: thesis 3.1.2 interpolates without a count).
    from_context : bool
        First go to the pose the context was captured from, where the demonstrator started.
    keyframes : ndarray of shape (K, 8), optional
        Execute these instead of ``demo.keyframes`` (e.g. a transferred trajectory).

    Returns
    -------
    ReplayResult

    Raises
    ------
    MoveRefused
        From the robot, if a keyframe is out of reach (the arm stops before it; the
        simulator's :class:`~litebot.sim.panda.UnreachableError` is one).
    """
    from .demo import keyframes_to_poses

    poses, gripper = keyframes_to_poses(demo.keyframes if keyframes is None else keyframes)
    if from_context:
        robot.move_to(demo.context.X_WE, steps=steps)
    reached = []
    for k, (X_WE, g) in enumerate(zip(poses, gripper)):
        robot.move_to(X_WE, steps=steps)
        if k == 0 or g != gripper[k - 1]:
            robot.close_gripper() if g else robot.open_gripper()
        reached.append(np.array(robot.ee_pose(), dtype=float))
    reached = np.stack(reached)
    errors = np.linalg.norm(reached[:, :3, 3] - poses[:, :3, 3], axis=1)
    return ReplayResult(reached=reached, errors_m=errors, final_X_WE=reached[-1].copy())


def perform(recorder: Recorder, line: str):
    """Do one line of a recording recipe, as a person at the panel would.

    A recipe is the list of presses that made a demonstration, so it can be recorded again
    (``data/record_demos.py``). A line is a button of :attr:`Recorder.BUTTONS`, optionally
    repeated (``"-z*3"``: three presses), or a setting: ``"step 0.02"`` (metres per
    translation press), ``"turn 15"`` (degrees per yaw press), ``"auto-stage on"`` or
    ``"auto-stage off"`` (:attr:`Recorder.auto_stage`).

    Returns
    -------
    The last press's result. A falsy :class:`JogResult` raises :class:`RecorderError`: a recipe
    that no longer works must say so, not record something else.
    """
    words = line.split()
    if len(words) == 2 and words[0] == "auto-stage":
        if words[1] not in ("on", "off"):
            raise ValueError(f"recipe line {line!r}: auto-stage is 'on' or 'off'")
        recorder.auto_stage = words[1] == "on"
        return None
    if len(words) == 2 and words[0] in ("step", "turn"):
        value = float(words[1])
        if words[0] == "step":
            recorder.translate_step = value
        else:
            recorder.rotate_step = float(np.radians(value))
        return None
    button, _, count = line.partition("*")
    result = None
    for _ in range(int(count) if count else 1):
        result = recorder.press(button.strip())
        if isinstance(result, JogResult) and not result:
            raise RecorderError(f"recipe line {line!r} failed: {result.message}")
    return result
