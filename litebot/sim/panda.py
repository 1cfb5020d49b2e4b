"""The simulated Franka Panda: accurate inverse kinematics, Cartesian motion, the gripper.

Facts about PyBullet's ``franka_panda/panda.urdf`` this module is built on (thesis 3.1.1, Appendix A):

- joints 0-6 are the arm, 9 and 10 the fingers (prismatic, 0 to 4 cm each). PyBullet ignores the
  URDF's mimic tag, so both fingers are commanded. Link 11 (``panda_grasptarget``, 10.5 cm past
  the hand's flange) is the end effector E.
- ``calculateInverseKinematics`` works on the 9 movable joints. With its defaults (20 iterations)
  it misses by centimetres; its null-space variant (limit and rest lists must have length 9 or
  they are silently ignored) pulls toward the rest pose and stalls millimetres short. So the
  null-space solve picks the posture and plain solves refine it, each started from the last
  result set with ``resetJointState``. That runs on a kinematic twin of the arm in a physics
  client of its own, so solving never disturbs the simulated world.
"""

from __future__ import annotations

import math

import numpy as np
import pybullet as p
import pybullet_data

from ..robot import MoveRefused, Reach
from ..rotations import matrix_to_pose, pose_to_matrix, quat_angle_between, quat_slerp
from .urdfs import wrist_panda_urdf
from .zero_pages import zero_pages_released

ARM_JOINTS = tuple(range(7))
FINGER_JOINTS = (9, 10)
HAND_LINK = 8
EE_LINK = 11
IK_JOINTS = ARM_JOINTS + FINGER_JOINTS  # the 9 movable joints calculateInverseKinematics solves for

LOWER = np.array([-2.9671, -1.8326, -2.9671, -3.1416, -2.9671, -0.0873, -2.9671, 0.0, 0.0])
UPPER = np.array([2.9671, 1.8326, 2.9671, 0.0, 2.9671, 3.8223, 2.9671, 0.04, 0.04])
# the Panda's "ready" posture: hand pointing down 0.59 m above the floor, clear of the table
REST = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785, 0.04, 0.04])
# a second posture to start from, for targets low and far over the table
REST_LOW = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785, 0.04, 0.04])
ARM_FORCES = np.array([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0])

GRIPPER_OPEN = 0.04  # metres per finger
GRIPPER_FORCE = 20.0  # newtons per finger: 70 N pushes the fingers into objects

POS_TOL = 1e-3  # what "reached" means: 1 mm ...
ANG_TOL = np.deg2rad(0.5)  # ... and half a degree


class UnreachableError(MoveRefused):
    """The arm cannot put its end effector at the asked pose (a :class:`~litebot.robot.MoveRefused`).

    Attributes
    ----------
    position_error : float
        Best position residual found, metres.
    angle_error : float
        Best orientation residual found, radians.
    """

    def __init__(self, target, position_error, angle_error, why=""):
        self._why = why
        self.target = np.asarray(target)
        self.position_error = float(position_error)
        self.angle_error = float(angle_error)
        where = np.round(self.target[:3, 3], 3).tolist()
        super().__init__(
            f"end-effector pose at {where} m is out of reach: best residual "
            f"{self.position_error * 1000:.1f} mm, {np.rad2deg(self.angle_error):.2f} deg{why}. "
            "Move the target closer to the robot base (reach is about 0.85 m) or above the table.")

    def __reduce__(self):  # picklable, so it crosses litebot.sim.process's pipe as itself
        return type(self), (self.target, self.position_error, self.angle_error, self._why)


def _load_panda(client: int, shapes: bool = True, arm_visuals: bool = True) -> int:
    """Load the Panda; ``arm_visuals=False`` takes the copy whose arm links draw nothing
    (:func:`litebot.sim.urdfs.wrist_panda_urdf`), with the same links, joints and collisions."""
    p.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=client)
    flags = p.URDF_USE_INERTIA_FROM_FILE
    if not shapes:  # kinematics only: the meshes would cost ~70 MiB and are never looked at
        flags |= p.URDF_IGNORE_VISUAL_SHAPES | p.URDF_IGNORE_COLLISION_SHAPES
    urdf = "franka_panda/panda.urdf" if arm_visuals or not shapes else wrist_panda_urdf()
    return p.loadURDF(urdf, [0, 0, 0], useFixedBase=True, flags=flags, physicsClientId=client)


def _set_joints(body: int, client: int, q) -> None:
    for j, angle in zip(IK_JOINTS, q):
        p.resetJointState(body, j, float(angle), physicsClientId=client)


def _link_pose(body: int, link: int, client: int) -> np.ndarray:
    state = p.getLinkState(body, link, computeForwardKinematics=True, physicsClientId=client)
    return pose_to_matrix(state[4], state[5])


def pose_error(X_a: np.ndarray, X_b: np.ndarray):
    """Position (metres) and geodesic angle (radians) between two poses."""
    _, q_a = matrix_to_pose(X_a)
    _, q_b = matrix_to_pose(X_b)
    return float(np.linalg.norm(X_a[:3, 3] - X_b[:3, 3])), float(quat_angle_between(q_a, q_b))


def _link_error(body: int, link: int, client: int, position, quat) -> tuple[float, float]:
    """:func:`pose_error` of a link's pose against a target, read straight from PyBullet's
    position and quaternion.

    Convention: quaternions are [x, y, z, w].

    The IK refinement asks this a few hundred times a move; going through 4x4 matrices and back
    (:func:`pose_error` of :func:`_link_pose`) cost ~0.7 ms a call, this ~10 us.

    Parameters
    ----------
    body, link, client : int
        The PyBullet body, its link index and the client.
    position : sequence of 3 floats
        Target position, metres.
    quat : sequence of 4 floats
        Target orientation, a quaternion [x, y, z, w] (need not be exactly unit).

    Returns
    -------
    position_error : float
        Metres.
    angle_error : float
        Radians in [0, pi]: ``quat_angle_between``'s ``2 atan2(|v|, |w|)`` of the relative
        rotation ``q q_link^-1``.
    """
    state = p.getLinkState(body, link, computeForwardKinematics=True, physicsClientId=client)
    (x, y, z), (ax, ay, az, aw) = state[4], state[5]
    bx, by, bz, bw = quat
    # q_b (x) q_a^-1 = (w_a w_b + v_a.v_b,  w_a v_b - w_b v_a - v_b x v_a); atan2 takes the
    # ratio |v| / |w|, so neither quaternion needs normalising first
    w = aw * bw + ax * bx + ay * by + az * bz
    vx = aw * bx - bw * ax - (by * az - bz * ay)
    vy = aw * by - bw * ay - (bz * ax - bx * az)
    vz = aw * bz - bw * az - (bx * ay - by * ax)
    angle = 2.0 * math.atan2(math.sqrt(vx * vx + vy * vy + vz * vz), abs(w))
    px, py, pz = position
    return math.sqrt((x - px) ** 2 + (y - py) ** 2 + (z - pz) ** 2), angle


class PandaKinematics:
    """A kinematic twin of the Panda in its own DIRECT client, for inverse kinematics.

    Parameters
    ----------
    rest : ndarray of shape (9,), optional
        Rest posture the null-space solve pulls toward (joint angles in radians, fingers in metres).
    """

    def __init__(self, rest=REST):
        with zero_pages_released() as self.released:  # ~19 MiB of a DIRECT client's 30
            self.client = p.connect(p.DIRECT)
        self.body = _load_panda(self.client, shapes=False)
        self.rest = np.asarray(rest, dtype=float)
        _set_joints(self.body, self.client, self.rest)

    def close(self):
        if self.client is not None and p.isConnected(self.client):
            p.disconnect(self.client)
        self.client = None

    def forward(self, q) -> np.ndarray:
        """End-effector pose X_WE for joint vector ``q`` of shape (9,) or (7,)."""
        q = np.asarray(q, dtype=float)
        if q.shape == (7,):
            q = np.concatenate([q, [GRIPPER_OPEN, GRIPPER_OPEN]])
        _set_joints(self.body, self.client, q)
        return _link_pose(self.body, EE_LINK, self.client)

    def solve(self, X_WE: np.ndarray, q_start=None, posture: bool = True, rounds: int = 12):
        """Joint angles that put the end effector at ``X_WE``.

        Parameters
        ----------
        X_WE : ndarray of shape (4, 4)
            Target end-effector pose in the world, metres.
        q_start : ndarray of shape (9,), optional
            Where to start from (the current joints when moving); the rest posture otherwise.
        posture : bool
            Choose the arm's posture with the null-space solve first, from ``q_start`` and then
            from the rest postures until one lands within limits. Skip it for small steps along
            a path, where the start is already close.
        rounds : int
            Refinement rounds of 200 plain iterations each.

        Returns
        -------
        q : ndarray of shape (9,)
            The 7 arm angles (radians) and the two finger openings from ``q_start``.
        position_error, angle_error : float
            Residual in metres and radians of the best solution within the joint limits
            (infinite when every start left them).
        """
        q0 = self.rest.copy() if q_start is None else np.asarray(q_start, dtype=float).copy()
        starts = [q0] + ([np.r_[r[:7], q0[7:]] for r in (self.rest, REST_LOW)] if posture else [])
        best = (np.inf, np.inf, q0)
        for start in starts:
            q, err_p, err_a = self._solve_from(X_WE, start, posture, rounds)
            within = np.all(q[:7] >= LOWER[:7] - 1e-3) and np.all(q[:7] <= UPPER[:7] + 1e-3)
            if within and err_p + 0.05 * err_a < best[0] + 0.05 * best[1]:
                best = (err_p, err_a, q)
            if best[0] < 1e-4 and best[1] < 1e-3:
                break
        return best[2], best[0], best[1]

    def _solve_from(self, X_WE, q, posture, rounds):
        pos, quat = matrix_to_pose(X_WE)
        q = q.copy()
        fingers = q[7:].copy()
        _set_joints(self.body, self.client, q)
        if posture:
            q = np.array(p.calculateInverseKinematics(
                self.body, EE_LINK, pos, quat, lowerLimits=LOWER.tolist(), upperLimits=UPPER.tolist(),
                jointRanges=(UPPER - LOWER).tolist(), restPoses=self.rest.tolist(), maxNumIterations=100,
                residualThreshold=1e-5, physicsClientId=self.client))
            q = np.clip(q, LOWER, UPPER)
            q[7:] = fingers
            _set_joints(self.body, self.client, q)
        best = (np.inf, np.inf, q)
        for i in range(rounds + 1):
            err_p, err_a = _link_error(self.body, EE_LINK, self.client, pos, quat)
            if err_p + 0.05 * err_a < best[0] + 0.05 * best[1]:
                best = (err_p, err_a, q.copy())
            if (err_p < 1e-5 and err_a < 1e-4) or i == rounds:
                break
            q = np.array(p.calculateInverseKinematics(
                self.body, EE_LINK, pos, quat, maxNumIterations=200, residualThreshold=1e-5,
                physicsClientId=self.client))
            q[7:] = fingers
            _set_joints(self.body, self.client, q)
        return best[2], best[0], best[1]


class Panda:
    """The simulated arm in a world's physics client.

    Parameters
    ----------
    client : int
        PyBullet client id of the world.
    arm_visuals : bool
        Draw the whole arm (True), or leave out ``panda_link3`` to ``panda_link7``, which the
        wrist camera never sees (:mod:`litebot.sim.urdfs`).
    """

    def __init__(self, client: int, arm_visuals: bool = True):
        self.client = client
        self.arm_visuals = bool(arm_visuals)
        self.body = _load_panda(client, arm_visuals=self.arm_visuals)
        self.kin = PandaKinematics()
        for finger in FINGER_JOINTS:
            p.changeDynamics(self.body, finger, lateralFriction=1.5, spinningFriction=0.01,
                             frictionAnchor=True, physicsClientId=client)
        self.gripper_closed = False
        self.q_target = REST.copy()
        self.reset(REST)

    def close(self):
        self.kin.close()

    # -- state -------------------------------------------------------------------------------
    def joints(self) -> np.ndarray:
        """Current 9 joint values (7 arm angles in radians, 2 finger openings in metres)."""
        states = p.getJointStates(self.body, list(IK_JOINTS), physicsClientId=self.client)
        return np.array([s[0] for s in states])

    def ee_pose(self) -> np.ndarray:
        """End-effector pose X_WE, ndarray of shape (4, 4)."""
        return _link_pose(self.body, EE_LINK, self.client)

    def hand_pose(self) -> np.ndarray:
        """Pose of the hand link X_WH, where the wrist camera is mounted."""
        return _link_pose(self.body, HAND_LINK, self.client)

    def reset(self, q) -> None:
        """Teleport the joints to ``q`` (shape (9,)) and hold them there."""
        q = np.asarray(q, dtype=float)
        _set_joints(self.body, self.client, q)
        self.q_target = q.copy()
        self._command(q[:7])

    def _command(self, q_arm) -> None:
        p.setJointMotorControlArray(self.body, list(ARM_JOINTS), p.POSITION_CONTROL,
                                    targetPositions=list(q_arm), forces=list(ARM_FORCES),
                                    physicsClientId=self.client)
        width = 0.0 if self.gripper_closed else GRIPPER_OPEN
        p.setJointMotorControlArray(self.body, list(FINGER_JOINTS), p.POSITION_CONTROL,
                                    targetPositions=[width, width], forces=[GRIPPER_FORCE] * 2,
                                    physicsClientId=self.client)

    # -- motion ------------------------------------------------------------------------------
    def reach(self, X_WE: np.ndarray, q_start=None, posture: bool = True) -> Reach:
        """Whether ``X_WE`` is reachable within ``POS_TOL`` / ``ANG_TOL``, solved on the kinematic
        twin: the arm does not move.

        Parameters
        ----------
        X_WE : ndarray of shape (4, 4)
            Target end-effector pose, metres.
        q_start : ndarray of shape (9,), optional
            Joints to solve from; the arm's current joints when None (what :meth:`move` does).
        posture : bool
            As :meth:`PandaKinematics.solve`.

        Returns
        -------
        Reach
            ``joints`` is the solution, shape (9,); the residuals are infinite when every
            solution leaves the joint limits.
        """
        q, err_p, err_a = self.kin.solve(X_WE, self.joints() if q_start is None else q_start, posture)
        ok = bool(np.isfinite(err_p) and err_p <= POS_TOL and err_a <= ANG_TOL)
        return Reach(ok, float(err_p), float(err_a), q)

    def solve(self, X_WE: np.ndarray, q_start=None, posture=True) -> np.ndarray:
        """Joint vector for ``X_WE``; raises :class:`UnreachableError` beyond 1 mm / 0.5 deg."""
        r = self.reach(X_WE, q_start, posture)
        if not np.isfinite(r.position_error_m):
            raise UnreachableError(X_WE, np.inf, np.inf, " (every solution leaves the joint limits)")
        if not r:
            raise UnreachableError(X_WE, r.position_error_m, r.angle_error_rad)
        return r.joints

    def teleport(self, X_WE: np.ndarray) -> None:
        """Put the end effector at ``X_WE`` at once, without physics (for tests and set-up)."""
        q = self.solve(X_WE)
        q[7:] = self.joints()[7:]
        self.reset(q)

    def move(self, X_WE: np.ndarray, step_m: float = 0.01, step_rad: float = 0.05,
             steps: int | None = None, substeps: int = 4, settle_s: float = 1.0) -> None:
        """Move along the straight Cartesian path to ``X_WE`` under motor control, physics running.

        Positions are interpolated linearly and orientations by slerp; each waypoint is solved
        from the last one, so the arm keeps its posture along the way.

        Parameters
        ----------
        X_WE : ndarray of shape (4, 4)
            Target end-effector pose, metres.
        step_m, step_rad : float
            Largest translation (metres) and rotation (radians) between two waypoints.
        steps : int, optional
            Number of waypoints, overriding ``step_m`` and ``step_rad`` (the ``thesis`` preset uses 200, our choice: the thesis gives no count).
        substeps : int
            Physics steps (1/240 s each) per waypoint.
        settle_s : float
            Most simulated time to wait at the end for the joints to reach the target.
        """
        X_start = self.ee_pose()
        p0, q0 = matrix_to_pose(X_start)
        p1, q1 = matrix_to_pose(X_WE)
        # the target must be reachable before anything moves
        q_goal = self.solve(X_WE, posture=True)
        dist = np.linalg.norm(p1 - p0)
        ang = quat_angle_between(q0, q1)
        n = steps if steps is not None else int(np.ceil(max(dist / step_m, ang / step_rad, 1)))
        q = self.joints()
        for t in np.linspace(0.0, 1.0, n + 1)[1:]:
            X = pose_to_matrix((1 - t) * p0 + t * p1, quat_slerp(q0, q1, t))
            if t < 1.0:
                q, _, _ = self.kin.solve(X, q, posture=False, rounds=2)
            else:
                q = q_goal
            self.q_target = q.copy()
            self._command(q[:7])
            for _ in range(substeps):
                p.stepSimulation(physicsClientId=self.client)
        self.wait_until_still(settle_s)

    def wait_until_still(self, max_s: float = 1.0, tol: float = 2e-5) -> None:
        """Step physics until the arm is at its target and at rest, at most ``max_s`` seconds."""
        target = self.q_target[:7].tolist()
        for _ in range(int(max_s * 240)):
            p.stepSimulation(physicsClientId=self.client)
            # one read of the arm's joints a step: positions and velocities together
            states = p.getJointStates(self.body, ARM_JOINTS, physicsClientId=self.client)
            if (max(abs(s[0] - g) for s, g in zip(states, target)) < tol
                    and max(abs(s[1]) for s in states) < 1e-3):
                break

    # -- gripper -----------------------------------------------------------------------------
    def set_gripper(self, closed: bool, max_s: float = 1.0) -> None:
        """Open or close both fingers with 20 N each and wait until they stop."""
        self.gripper_closed = bool(closed)
        self._command(self.q_target[:7])
        last = self.joints()[7:]
        for i in range(int(max_s * 240)):
            p.stepSimulation(physicsClientId=self.client)
            if i % 12 == 11:
                now = self.joints()[7:]
                if np.max(np.abs(now - last)) < 2e-5:
                    break
                last = now

    def gripper_width(self) -> float:
        """Distance between the fingers, metres."""
        return float(np.sum(self.joints()[7:]))
