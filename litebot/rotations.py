"""Quaternions, rotation matrices and poses, in plain numpy (thesis 2.4).

Convention: quaternions are ``[x, y, z, w]``, vector part first and real part last, the order
PyBullet and ``scipy.spatial.transform.Rotation`` use. The thesis writes the same quaternion as
``w + x i + y j + z k``.

Two kinds of function live here:

* the algebra of quaternions, ``quat_multiply`` and ``quat_conjugate``, works on any
  quaternion, unit or not, because rotating a vector multiplies by a *pure* quaternion
  ``[v, 0]`` that is not a rotation;
* everything that treats a quaternion as a rotation (``quat_compose``, ``quat_rotate_vector``,
  ``quat_to_matrix``, ...) first normalises it, so ``[0, 0, 2, 2]`` means the same rotation as
  ``[0, 0, 0.7071, 0.7071]``. A zero or non-finite quaternion encodes no rotation and raises
  :class:`ZeroQuaternionError`.

Functions are vectorised over leading dimensions: a quaternion argument has shape ``(..., 4)``,
a vector ``(..., 3)``, a rotation matrix ``(..., 3, 3)`` and a pose ``(..., 4, 4)``; leading
dimensions broadcast as in numpy. Angles are in radians.

Frames follow the monogram notation: ``X_WE`` is the pose of frame E (say the end effector)
expressed in the world frame W, ``R_WE`` its rotation and ``p_WE`` its position, so that a point
``p_E`` in E's coordinates is ``p_W = R_WE @ p_E + p_WE`` in the world.
"""

import numpy as np

__all__ = [
    "ZeroQuaternionError",
    "ZeroAxisError",
    "NotARotationError",
    "quat_identity",
    "quat_normalize",
    "quat_multiply",
    "quat_conjugate",
    "quat_inverse",
    "quat_rotate_vector",
    "quat_compose",
    "quat_relative",
    "axis_angle_to_quat",
    "quat_to_axis_angle",
    "euler_xyz_to_quat",
    "quat_to_euler_xyz",
    "quat_to_matrix",
    "matrix_to_quat",
    "quat_slerp",
    "quat_angle_between",
    "matrix_angle_between",
    "quat_equal",
    "quat_canonical",
    "spherical_to_unit_vector",
    "random_unit_vector",
    "random_unit_vector_naive",
    "random_quat",
    "pose_to_matrix",
    "matrix_to_pose",
    "invert_pose",
]

# Below this norm a quaternion or axis is treated as zero: dividing by it would amplify
# rounding noise into an arbitrary direction.
_TINY = 1e-12


class ZeroQuaternionError(ValueError):
    """A zero, NaN or infinite quaternion was given where a rotation was expected."""


class ZeroAxisError(ValueError):
    """A rotation axis of zero length was given: it has no direction to rotate about."""


class NotARotationError(ValueError):
    """A matrix that is not a rotation (orthonormal, determinant +1) was given."""


def _check_last_dim(a, n, name, what):
    a = np.asarray(a, dtype=float)
    if a.ndim == 0 or a.shape[-1] != n:
        raise ValueError(
            f"{name} must have shape (..., {n}) ({what}), got shape {a.shape}"
        )
    return a


def _check_matrix(a, n, name):
    a = np.asarray(a, dtype=float)
    if a.ndim < 2 or a.shape[-2:] != (n, n):
        raise ValueError(f"{name} must have shape (..., {n}, {n}), got shape {a.shape}")
    return a


def quat_identity(shape=()):
    """The identity rotation, ``[0, 0, 0, 1]``.

    Convention: quaternions are [x, y, z, w].

    Parameters
    ----------
    shape : int or tuple of int, optional
        Leading shape; the result has shape ``shape + (4,)``.

    Returns
    -------
    q : ndarray of shape (..., 4)
    """
    q = np.zeros(_leading_shape(shape) + (4,))
    q[..., 3] = 1.0
    return q


def quat_normalize(q):
    """Scale a quaternion to unit length, so that it encodes a pure rotation (thesis 2.4.1).

    Convention: quaternions are [x, y, z, w].

    Parameters
    ----------
    q : array_like of shape (..., 4)
        Any non-zero, finite quaternion.

    Returns
    -------
    q_unit : ndarray of shape (..., 4)
        ``q / |q|``.

    Raises
    ------
    ZeroQuaternionError
        If any quaternion is zero (norm below 1e-12) or holds NaN or inf.

    Examples
    --------
    >>> quat_normalize([0.0, 0.0, 2.0, 2.0]).round(4).tolist()
    [0.0, 0.0, 0.7071, 0.7071]
    """
    q = _check_last_dim(q, 4, "q", "a quaternion [x, y, z, w]")
    norm = np.linalg.norm(q, axis=-1, keepdims=True)
    if not np.all(np.isfinite(q)) or np.any(norm < _TINY):
        raise ZeroQuaternionError(
            "a zero, NaN or infinite quaternion encodes no rotation; pass a non-zero finite "
            "[x, y, z, w], e.g. [0, 0, 0, 1] for the identity"
        )
    return q / norm


def quat_multiply(q, r):
    """The Hamilton product ``q r`` (thesis 2.4.1); it is not commutative.

    Convention: quaternions are [x, y, z, w].

    Pure algebra: neither input is normalised, so a pure quaternion ``[v, 0]`` may be passed.
    With ``q = (u, a)`` and ``r = (v, b)`` (vector part, real part) the product is
    ``(a v + b u + u x v, a b - u . v)``, which is what ``i j = k``, ``j i = -k`` and
    ``i^2 = j^2 = k^2 = -1`` give when the two sums are multiplied out.

    Parameters
    ----------
    q, r : array_like of shape (..., 4)

    Returns
    -------
    qr : ndarray of shape (..., 4)

    Examples
    --------
    >>> i, j = [1.0, 0, 0, 0], [0, 1.0, 0, 0]
    >>> quat_multiply(i, j).tolist(), quat_multiply(j, i).tolist()
    ([0.0, 0.0, 1.0, 0.0], [0.0, 0.0, -1.0, 0.0])
    """
    q = _check_last_dim(q, 4, "q", "a quaternion [x, y, z, w]")
    r = _check_last_dim(r, 4, "r", "a quaternion [x, y, z, w]")
    u, a = q[..., :3], q[..., 3:]
    v, b = r[..., :3], r[..., 3:]
    vector = a * v + b * u + np.cross(u, v)
    real = a * b - np.sum(u * v, axis=-1, keepdims=True)
    return np.concatenate([vector, real], axis=-1)


def quat_conjugate(q):
    """The conjugate ``q*``: the vector part negated, the real part kept (thesis 2.4.1).

    Convention: quaternions are [x, y, z, w].

    Pure algebra: the input is not normalised. For a unit quaternion the conjugate is the
    inverse; see :func:`quat_inverse` for the inverse rotation of any quaternion.

    Parameters
    ----------
    q : array_like of shape (..., 4)

    Returns
    -------
    q_conj : ndarray of shape (..., 4)
    """
    q = _check_last_dim(q, 4, "q", "a quaternion [x, y, z, w]")
    return q * np.array([-1.0, -1.0, -1.0, 1.0])


def quat_inverse(q):
    """The inverse rotation ``q^-1``, as a unit quaternion.

    Convention: quaternions are [x, y, z, w].

    The input is normalised first; for a unit quaternion the inverse equals the conjugate
    (thesis 2.4.1), which is what is returned.

    Parameters
    ----------
    q : array_like of shape (..., 4)

    Returns
    -------
    q_inv : ndarray of shape (..., 4)
        Satisfies ``quat_compose(q_inv, q) == [0, 0, 0, 1]``.
    """
    return quat_conjugate(quat_normalize(q))


def quat_rotate_vector(q, v):
    """Rotate a vector by a quaternion: ``p' = q p q*`` with the pure quaternion ``p = [v, 0]``.

    Convention: quaternions are [x, y, z, w].

    Follows thesis 2.4.1 literally (two Hamilton products); ``q`` is normalised first, so the
    length of ``v`` is kept. ``v`` need not be a unit vector.

    Parameters
    ----------
    q : array_like of shape (..., 4)
        The rotation.
    v : array_like of shape (..., 3)
        The vector(s); leading dimensions broadcast against those of ``q``.

    Returns
    -------
    v_rotated : ndarray of shape (..., 3)

    Examples
    --------
    A quarter turn about z takes x to y:

    >>> q = axis_angle_to_quat([0, 0, 1], np.pi / 2)
    >>> quat_rotate_vector(q, [1.0, 0, 0]).round(6).tolist()
    [0.0, 1.0, 0.0]
    """
    q = quat_normalize(q)
    v = _check_last_dim(v, 3, "v", "a 3-vector")
    p = np.concatenate([v, np.zeros(v.shape[:-1] + (1,))], axis=-1)
    p_rotated = quat_multiply(quat_multiply(q, p), quat_conjugate(q))
    return p_rotated[..., :3]


def quat_compose(r, q):
    """The orientation reached by applying rotation ``q`` first and rotation ``r`` second: ``r q``.

    Convention: quaternions are [x, y, z, w].

    This is the thesis's ``q' = r q`` (thesis 2.4.1): an object at orientation ``q`` rotated by
    ``r`` (about world axes) ends at ``r q``, because ``(r q) v (r q)^-1 = r (q v q^-1) r^-1``.
    In monogram notation, ``q_WB = quat_compose(q_WA, q_AB)``. Both inputs are normalised; the
    result is a unit quaternion.

    Parameters
    ----------
    r : array_like of shape (..., 4)
        The rotation applied second.
    q : array_like of shape (..., 4)
        The rotation applied first (or the current orientation).

    Returns
    -------
    rq : ndarray of shape (..., 4)

    Examples
    --------
    Order matters: a quarter turn about x then about z is not the same as z then x.

    >>> rx = axis_angle_to_quat([1, 0, 0], np.pi / 2)
    >>> rz = axis_angle_to_quat([0, 0, 1], np.pi / 2)
    >>> bool(quat_equal(quat_compose(rz, rx), quat_compose(rx, rz)))
    False
    """
    return quat_normalize(quat_multiply(quat_normalize(r), quat_normalize(q)))


def quat_relative(q, q_prime):
    """The rotation ``r = q' q^-1`` that takes orientation ``q`` to orientation ``q'``.

    Convention: quaternions are [x, y, z, w].

    Thesis 2.4.1: undo ``q`` to return to the reference frame, then apply ``q'``; so
    ``quat_compose(r, q) == q'`` because ``(q' q^-1) q = q'``. Both inputs are normalised.

    Parameters
    ----------
    q : array_like of shape (..., 4)
        The starting orientation.
    q_prime : array_like of shape (..., 4)
        The target orientation.

    Returns
    -------
    r : ndarray of shape (..., 4)
    """
    return quat_compose(q_prime, quat_inverse(q))


def axis_angle_to_quat(axis, angle):
    """The quaternion ``cos(theta/2) + (x i + y j + z k) sin(theta/2)`` (thesis 2.4.1).

    Convention: quaternions are [x, y, z, w].

    Parameters
    ----------
    axis : array_like of shape (..., 3)
        Rotation axis; normalised here, so it need not be a unit vector. A positive angle turns
        by the right hand rule about it (thesis 2.4.2).
    angle : float or array_like of shape (...)
        Rotation angle in radians; broadcasts against the leading dimensions of ``axis``.

    Returns
    -------
    q : ndarray of shape (..., 4)
        A unit quaternion.

    Raises
    ------
    ZeroAxisError
        If an axis has zero length (or holds NaN or inf).

    Examples
    --------
    >>> axis_angle_to_quat([0, 0, 1], np.pi / 2).round(4).tolist()
    [0.0, 0.0, 0.7071, 0.7071]
    """
    axis = _check_last_dim(axis, 3, "axis", "a 3-vector")
    norm = np.linalg.norm(axis, axis=-1, keepdims=True)
    if not np.all(np.isfinite(axis)) or np.any(norm < _TINY):
        raise ZeroAxisError(
            "a zero-length axis has no direction; pass a non-zero axis such as [0, 0, 1] "
            "(any axis with angle 0 gives the identity)"
        )
    half = 0.5 * np.asarray(angle, dtype=float)[..., None]
    vector = np.sin(half) * axis / norm
    real = np.broadcast_to(np.cos(half), vector.shape[:-1] + (1,))
    return np.concatenate([vector, real], axis=-1)


def quat_to_axis_angle(q):
    """The axis and angle of the rotation a quaternion encodes.

    Convention: quaternions are [x, y, z, w].

    ``q`` is normalised and its sign chosen so that ``w >= 0`` (``q`` and ``-q`` are the same
    rotation, thesis 2.4.2), which puts the angle in ``[0, pi]``. The angle comes from
    ``atan2(|v|, w)``, accurate near both 0 and pi where ``arccos(w)`` is not.

    Parameters
    ----------
    q : array_like of shape (..., 4)

    Returns
    -------
    axis : ndarray of shape (..., 3)
        Unit axis. For the identity, where every axis is valid, ``[0, 0, 1]``. At exactly pi,
        ``axis`` and ``-axis`` give the same rotation; either may be returned.
    angle : ndarray of shape (...)
        Angle in radians, in ``[0, pi]``.
    """
    q = quat_canonical(q)
    vector, real = q[..., :3], q[..., 3]
    sin_half = np.linalg.norm(vector, axis=-1)
    angle = 2.0 * np.arctan2(sin_half, real)
    is_identity = sin_half < _TINY
    safe = np.where(is_identity, 1.0, sin_half)[..., None]
    axis = np.where(is_identity[..., None], [0.0, 0.0, 1.0], vector / safe)
    return axis, angle


def euler_xyz_to_quat(angles):
    """The quaternion for roll, pitch, yaw about the fixed (extrinsic) x, y, z axes, in that order.

    Convention: quaternions are [x, y, z, w].

    Same meaning as ``pybullet.getQuaternionFromEuler`` and scipy's
    ``Rotation.from_euler('xyz', angles)`` (lowercase: extrinsic): turn by ``roll`` about the
    world x axis, then by ``pitch`` about world y, then by ``yaw`` about world z, so the
    quaternion is ``q_z q_y q_x`` and the matrix ``R_z R_y R_x``.

    Parameters
    ----------
    angles : array_like of shape (..., 3)
        ``[roll, pitch, yaw]`` in radians.

    Returns
    -------
    q : ndarray of shape (..., 4)

    Examples
    --------
    >>> euler_xyz_to_quat([0, 0, np.pi / 2]).round(4).tolist()
    [0.0, 0.0, 0.7071, 0.7071]
    """
    angles = _check_last_dim(angles, 3, "angles", "[roll, pitch, yaw] in radians")
    q_x = axis_angle_to_quat([1.0, 0.0, 0.0], angles[..., 0])
    q_y = axis_angle_to_quat([0.0, 1.0, 0.0], angles[..., 1])
    q_z = axis_angle_to_quat([0.0, 0.0, 1.0], angles[..., 2])
    return quat_compose(q_z, quat_compose(q_y, q_x))


def quat_to_euler_xyz(q):
    """Extrinsic x, y, z angles ``[roll, pitch, yaw]`` of a rotation; inverse of ``euler_xyz_to_quat``.

    Convention: quaternions are [x, y, z, w].

    Matches ``pybullet.getEulerFromQuaternion`` and scipy's ``as_euler('xyz')``: roll and yaw in
    ``[-pi, pi]``, pitch in ``[-pi/2, pi/2]``. Read off ``R = R_z(yaw) R_y(pitch) R_x(roll)``,
    whose bottom row is ``[-sin pitch, cos pitch sin roll, cos pitch cos roll]`` and first
    column ``cos pitch [cos yaw, sin yaw, .]``. At gimbal lock (pitch = +-pi/2) only
    ``roll -+ yaw`` is defined; roll is then set to 0.

    Parameters
    ----------
    q : array_like of shape (..., 4)

    Returns
    -------
    angles : ndarray of shape (..., 3)
        ``[roll, pitch, yaw]`` in radians.
    """
    R = quat_to_matrix(q)
    cos_pitch = np.hypot(R[..., 0, 0], R[..., 1, 0])
    pitch = np.arctan2(-R[..., 2, 0], cos_pitch)
    locked = cos_pitch < 1e-9
    roll = np.where(locked, 0.0, np.arctan2(R[..., 2, 1], R[..., 2, 2]))
    # With roll = 0 at pitch = +-pi/2 the matrix keeps [[., -sin yaw, .], [., cos yaw, .]].
    yaw = np.where(
        locked,
        np.arctan2(-R[..., 0, 1], R[..., 1, 1]),
        np.arctan2(R[..., 1, 0], R[..., 0, 0]),
    )
    return np.stack([roll, pitch, yaw], axis=-1)


def quat_to_matrix(q):
    """The rotation matrix ``R`` with ``R @ v == quat_rotate_vector(q, v)``.

    Convention: quaternions are [x, y, z, w].

    ``q`` is normalised first. Each entry is what ``q p q*`` does to one basis vector, written
    out in the quaternion's components.

    Parameters
    ----------
    q : array_like of shape (..., 4)

    Returns
    -------
    R : ndarray of shape (..., 3, 3)
        Orthonormal, determinant +1.
    """
    x, y, z, w = np.moveaxis(quat_normalize(q), -1, 0)
    rows = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ]
    return np.stack([np.stack(row, axis=-1) for row in rows], axis=-2)


def _nearest_rotation(R):
    # Orthogonal Procrustes: U V^T is the nearest orthonormal matrix in the Frobenius norm;
    # flipping the last singular direction keeps the determinant +1.
    U, _, Vt = np.linalg.svd(R)
    d = np.sign(np.linalg.det(U @ Vt))
    d = np.where(d == 0, 1.0, d)
    U = U.copy()
    U[..., :, 2] *= d[..., None]
    return U @ Vt


def matrix_to_quat(R, project=False, atol=1e-6):
    """The unit quaternion (with ``w >= 0``) of a rotation matrix.

    Convention: quaternions are [x, y, z, w].

    Uses Shepperd's method: of ``4 w^2 = 1 + tr R``, ``4 x^2 = 1 + R_00 - R_11 - R_22`` and so
    on, take the largest, so the component divided by is never near zero; this stays exact at
    180 degrees, where ``w = 0`` and the trace formula alone breaks down.

    Parameters
    ----------
    R : array_like of shape (..., 3, 3)
        Rotation matrix.
    project : bool, optional
        If False (default), a matrix that is not a rotation within ``atol`` raises
        :class:`NotARotationError`. If True, it is first replaced by the nearest rotation
        (SVD projection), useful for matrices built from noisy measurements.
    atol : float, optional
        Tolerance on ``|R^T R - I|`` and ``|det R - 1|``.

    Returns
    -------
    q : ndarray of shape (..., 4)
        Canonical sign (see :func:`quat_canonical`).

    Raises
    ------
    NotARotationError
        If ``R`` is not orthonormal with determinant +1 and ``project`` is False.

    Examples
    --------
    Half a turn about x, where the naive trace formula divides by zero:

    >>> matrix_to_quat(np.diag([1.0, -1.0, -1.0])).tolist()
    [1.0, 0.0, 0.0, 0.0]
    """
    R = _check_matrix(R, 3, "R")
    if not np.all(np.isfinite(R)):
        raise NotARotationError("R holds NaN or inf; pass a finite 3x3 rotation matrix")
    if project:
        R = _nearest_rotation(R)
    else:
        gram_error = np.abs(np.swapaxes(R, -1, -2) @ R - np.eye(3)).max(axis=(-2, -1))
        det_error = np.abs(np.linalg.det(R) - 1.0)
        if np.any(gram_error > atol) or np.any(det_error > atol):
            raise NotARotationError(
                f"R is not a rotation (|R^T R - I| up to {np.max(gram_error):.2g}, "
                f"|det R - 1| up to {np.max(det_error):.2g}); pass an orthonormal matrix with "
                "determinant +1, or project=True to use the nearest rotation"
            )
    r = R
    trace = r[..., 0, 0] + r[..., 1, 1] + r[..., 2, 2]
    # Each candidate is the quaternion scaled by 4 times one of its components.
    candidates = np.stack(
        [
            np.stack([1 + 2 * r[..., 0, 0] - trace, r[..., 0, 1] + r[..., 1, 0],
                      r[..., 0, 2] + r[..., 2, 0], r[..., 2, 1] - r[..., 1, 2]], axis=-1),
            np.stack([r[..., 0, 1] + r[..., 1, 0], 1 + 2 * r[..., 1, 1] - trace,
                      r[..., 1, 2] + r[..., 2, 1], r[..., 0, 2] - r[..., 2, 0]], axis=-1),
            np.stack([r[..., 0, 2] + r[..., 2, 0], r[..., 1, 2] + r[..., 2, 1],
                      1 + 2 * r[..., 2, 2] - trace, r[..., 1, 0] - r[..., 0, 1]], axis=-1),
            np.stack([r[..., 2, 1] - r[..., 1, 2], r[..., 0, 2] - r[..., 2, 0],
                      r[..., 1, 0] - r[..., 0, 1], 1 + trace], axis=-1),
        ],
        axis=-2,
    )
    diagonal = np.stack(
        [1 + 2 * r[..., 0, 0] - trace, 1 + 2 * r[..., 1, 1] - trace,
         1 + 2 * r[..., 2, 2] - trace, 1 + trace],
        axis=-1,
    )
    best = np.argmax(diagonal, axis=-1)[..., None, None]
    q = np.take_along_axis(candidates, best, axis=-2)[..., 0, :]
    return quat_canonical(q)


def quat_slerp(q0, q1, t):
    """Spherical linear interpolation from ``q0`` (t = 0) to ``q1`` (t = 1), the short way round.

    Convention: quaternions are [x, y, z, w].

    Both inputs are normalised. If ``q0 . q1 < 0`` then ``-q1`` (the same rotation, thesis
    2.4.2) is used, so the path turns by the smaller angle; it turns at a constant rate about a
    fixed axis. Nearly equal inputs fall back to normalised linear interpolation.

    Parameters
    ----------
    q0, q1 : array_like of shape (..., 4)
    t : float or array_like of shape (...)
        Interpolation parameter(s), usually in ``[0, 1]``; broadcasts against the leading
        dimensions of ``q0`` and ``q1``, so one pair and ``t`` of shape (N,) give (N, 4).

    Returns
    -------
    q_t : ndarray of shape (..., 4)

    Examples
    --------
    Halfway through a quarter turn about z is an eighth of a turn:

    >>> q = quat_slerp([0, 0, 0, 1.0], axis_angle_to_quat([0, 0, 1], np.pi / 2), 0.5)
    >>> bool(quat_equal(q, axis_angle_to_quat([0, 0, 1], np.pi / 4)))
    True
    """
    q0, q1 = quat_normalize(q0), quat_normalize(q1)
    t = np.asarray(t, dtype=float)[..., None]
    dot = np.sum(q0 * q1, axis=-1, keepdims=True)
    q1 = np.where(dot < 0, -q1, q1)
    dot = np.clip(np.abs(dot), 0.0, 1.0)
    omega = np.arccos(dot)
    sin_omega = np.sin(omega)
    close = sin_omega < 1e-9
    safe = np.where(close, 1.0, sin_omega)
    w0 = np.where(close, 1.0 - t, np.sin((1.0 - t) * omega) / safe)
    w1 = np.where(close, t, np.sin(t * omega) / safe)
    return quat_normalize(w0 * q0 + w1 * q1)


def quat_angle_between(q0, q1):
    """The geodesic angle between two orientations: the angle of the rotation ``q1 q0^-1``.

    Convention: quaternions are [x, y, z, w].

    Both inputs are normalised; ``q`` and ``-q`` are at angle 0. Computed as
    ``2 atan2(|v|, |w|)`` of the relative rotation, accurate for small angles.

    Parameters
    ----------
    q0, q1 : array_like of shape (..., 4)

    Returns
    -------
    angle : ndarray of shape (...)
        Radians, in ``[0, pi]``.
    """
    r = quat_relative(q0, q1)
    return 2.0 * np.arctan2(np.linalg.norm(r[..., :3], axis=-1), np.abs(r[..., 3]))


def matrix_angle_between(R0, R1):
    """The geodesic angle between two rotation matrices, ``arccos((tr(R0^T R1) - 1) / 2)``.

    The trace of a rotation by ``theta`` is ``1 + 2 cos theta``; the argument is clipped to
    ``[-1, 1]`` so rounding cannot produce NaN. Less accurate than :func:`quat_angle_between`
    for angles below about 1e-4 rad. The package's one rotation angle: the rotation error
    (:func:`litebot.metrics.rotation_error`) and the alignment loop's step sizes use it.

    Parameters
    ----------
    R0, R1 : array_like of shape (..., 3, 3)

    Returns
    -------
    angle : ndarray of shape (...)
        Radians, in ``[0, pi]``.
    """
    R0 = _check_matrix(R0, 3, "R0")
    R1 = _check_matrix(R1, 3, "R1")
    trace = np.trace(np.swapaxes(R0, -1, -2) @ R1, axis1=-2, axis2=-1)
    return np.arccos(np.clip((trace - 1.0) / 2.0, -1.0, 1.0))


def quat_equal(q0, q1, atol=1e-6):
    """Whether two quaternions encode the same rotation, counting ``q`` and ``-q`` as equal.

    Convention: quaternions are [x, y, z, w].

    Both inputs are normalised, then compared componentwise against ``q1`` and ``-q1``
    (thesis 2.4.2: the double cover).

    Parameters
    ----------
    q0, q1 : array_like of shape (..., 4)
    atol : float, optional
        Absolute tolerance per component.

    Returns
    -------
    equal : ndarray of bool, shape (...)

    Examples
    --------
    >>> q = axis_angle_to_quat([0, 1, 0], 0.3)
    >>> bool(quat_equal(q, -q)), bool(quat_equal(q, 5 * q))
    (True, True)
    """
    q0, q1 = quat_normalize(q0), quat_normalize(q1)
    same = np.all(np.abs(q0 - q1) <= atol, axis=-1)
    opposite = np.all(np.abs(q0 + q1) <= atol, axis=-1)
    return same | opposite


def quat_canonical(q):
    """The unit quaternion of the same rotation whose real part ``w`` is positive.

    Convention: quaternions are [x, y, z, w].

    Picks one of ``q`` and ``-q`` (thesis 2.4.2). When ``w`` is exactly 0 (a half turn) the
    first non-zero of ``x, y, z`` is made positive instead, so the choice is always unique.

    Parameters
    ----------
    q : array_like of shape (..., 4)

    Returns
    -------
    q_canonical : ndarray of shape (..., 4)
    """
    q = quat_normalize(q)
    wxyz = q[..., [3, 0, 1, 2]]
    first_nonzero = np.argmax(wxyz != 0, axis=-1)[..., None]
    sign = np.sign(np.take_along_axis(wxyz, first_nonzero, axis=-1))
    return q * sign


def spherical_to_unit_vector(azimuth, elevation):
    """The unit vector at ``azimuth`` round from x towards y and ``elevation`` up from the xy plane.

    Parameters
    ----------
    azimuth, elevation : float or array_like of shape (...)
        Radians; they broadcast together.

    Returns
    -------
    u : ndarray of shape (..., 3)
    """
    azimuth, elevation = np.broadcast_arrays(
        np.asarray(azimuth, dtype=float), np.asarray(elevation, dtype=float)
    )
    return np.stack(
        [np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth),
         np.sin(elevation)],
        axis=-1,
    )


def _leading_shape(size):
    if size is None:
        return ()
    return tuple(int(n) for n in np.atleast_1d(size))


def random_unit_vector(rng, size=None):
    """Points uniform on the unit sphere, by the equal-area cylinder projection (thesis 4.1.1).

    Archimedes: projecting the sphere sideways onto its circumscribing cylinder keeps areas, so
    drawing ``z`` uniform in ``[-1, 1]`` and ``phi`` uniform in ``[0, 2 pi)`` and mapping back,
    ``(sqrt(1 - z^2) cos phi, sqrt(1 - z^2) sin phi, z)``, is uniform on the sphere, with no
    bunching at the poles (compare :func:`random_unit_vector_naive`).

    Parameters
    ----------
    rng : numpy.random.Generator
        e.g. ``np.random.default_rng(0)``.
    size : int or tuple of int, optional
        Number (or shape) of vectors; None gives a single vector of shape (3,).

    Returns
    -------
    u : ndarray of shape (size..., 3)

    Examples
    --------
    >>> u = random_unit_vector(np.random.default_rng(0), 5)
    >>> u.shape, bool(np.allclose(np.linalg.norm(u, axis=-1), 1.0))
    ((5, 3), True)
    """
    shape = _leading_shape(size)
    z = rng.uniform(-1.0, 1.0, shape)
    phi = rng.uniform(0.0, 2.0 * np.pi, shape)
    r = np.sqrt(1.0 - z * z)
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=-1)


def random_unit_vector_naive(rng, size=None):
    """Unit vectors from uniform latitude and longitude: *not* uniform, kept to show why.

    A band of latitude near a pole has less area than one at the equator but receives as many
    samples, so points bunch at the poles (thesis 4.1.1). Use :func:`random_unit_vector`.

    Parameters
    ----------
    rng : numpy.random.Generator
    size : int or tuple of int, optional

    Returns
    -------
    u : ndarray of shape (size..., 3)
    """
    shape = _leading_shape(size)
    elevation = rng.uniform(-np.pi / 2, np.pi / 2, shape)
    azimuth = rng.uniform(0.0, 2.0 * np.pi, shape)
    return spherical_to_unit_vector(azimuth, elevation)


def random_quat(rng, size=None):
    """Rotations uniform over all orientations (Haar measure), as unit quaternions.

    Convention: quaternions are [x, y, z, w].

    A 4-D standard normal is spherically symmetric, so its direction is uniform on the unit
    3-sphere of quaternions, and hence uniform over rotations.

    Parameters
    ----------
    rng : numpy.random.Generator
    size : int or tuple of int, optional
        Number (or shape) of quaternions; None gives a single one of shape (4,).

    Returns
    -------
    q : ndarray of shape (size..., 4)
    """
    return quat_normalize(rng.standard_normal(_leading_shape(size) + (4,)))


def pose_to_matrix(position, quat):
    """The 4x4 homogeneous pose ``X_WE`` from a position ``p_WE`` and orientation ``q_WE``.

    Convention: quaternions are [x, y, z, w].

    Converts PyBullet's ``(position, orientation)`` pairs into the matrices used inside the
    package. ``quat`` is normalised.

    Parameters
    ----------
    position : array_like of shape (..., 3)
        Metres.
    quat : array_like of shape (..., 4)

    Returns
    -------
    X : ndarray of shape (..., 4, 4)
        ``[[R, p], [0, 0, 0, 1]]``, so ``X @ [p_E, 1] = [p_W, 1]``.

    Examples
    --------
    >>> X_WE = pose_to_matrix([1.0, 2.0, 3.0], [0, 0, 0, 1.0])
    >>> (X_WE @ [0, 0, 0, 1.0]).tolist()
    [1.0, 2.0, 3.0, 1.0]
    """
    position = _check_last_dim(position, 3, "position", "a point in metres")
    R = quat_to_matrix(quat)
    shape = np.broadcast_shapes(position.shape[:-1], R.shape[:-2])
    X = np.zeros(shape + (4, 4))
    X[..., :3, :3] = R
    X[..., :3, 3] = position
    X[..., 3, 3] = 1.0
    return X


def matrix_to_pose(X, atol=1e-6):
    """The position and orientation ``(p_WE, q_WE)`` of a 4x4 homogeneous pose ``X_WE``.

    Convention: quaternions are [x, y, z, w].

    Parameters
    ----------
    X : array_like of shape (..., 4, 4)
        Its rotation block must be a rotation within ``atol``.
    atol : float, optional

    Returns
    -------
    position : ndarray of shape (..., 3)
        Metres.
    quat : ndarray of shape (..., 4)
        Canonical sign (``w >= 0``).

    Raises
    ------
    NotARotationError
        If the upper-left 3x3 block is not a rotation, or the bottom row is not [0, 0, 0, 1].
    """
    X = _check_pose(X, atol)
    return X[..., :3, 3].copy(), matrix_to_quat(X[..., :3, :3], atol=atol)


def _check_pose(X, atol):
    X = _check_matrix(X, 4, "X")
    if np.any(np.abs(X[..., 3, :] - [0.0, 0.0, 0.0, 1.0]) > atol):
        raise NotARotationError(
            "the bottom row of a homogeneous pose must be [0, 0, 0, 1]; build poses with "
            "pose_to_matrix(position, quat)"
        )
    return X


def invert_pose(X):
    """The inverse pose: from ``X_WE`` to ``X_EW``, ``[[R^T, -R^T p], [0, 0, 0, 1]]``.

    Uses the transpose rather than a general matrix inverse, which is exact for a rigid
    transform and cheaper.

    Parameters
    ----------
    X : array_like of shape (..., 4, 4)
        A rigid transform (rotation block orthonormal).

    Returns
    -------
    X_inv : ndarray of shape (..., 4, 4)

    Raises
    ------
    NotARotationError
        If the bottom row is not [0, 0, 0, 1].

    Examples
    --------
    >>> X_WE = pose_to_matrix([1.0, 0, 0], axis_angle_to_quat([0, 0, 1], np.pi / 2))
    >>> bool(np.allclose(invert_pose(X_WE) @ X_WE, np.eye(4)))
    True
    """
    X = _check_pose(X, 1e-6)
    R_T = np.swapaxes(X[..., :3, :3], -1, -2)
    X_inv = np.zeros_like(X)
    X_inv[..., :3, :3] = R_T
    X_inv[..., :3, 3] = -(R_T @ X[..., :3, 3, None])[..., 0]
    X_inv[..., 3, 3] = 1.0
    return X_inv


def planar_yaw(R: np.ndarray) -> float:
    """The angle about the world vertical of the rotation nearest ``R`` (3, 3) among those
    about it, radians."""
    return float(np.arctan2(R[1, 0] - R[0, 1], R[0, 0] + R[1, 1]))


def planar_motion(X_motion: np.ndarray, p_W: np.ndarray | None = None) -> np.ndarray:
    """The nearest motion turning only about the world vertical, shape (4, 4): the yaw of
    ``X_motion``'s rotation, and the translation that still takes the centroid of ``p_W`` (demo
    object points, metres; the origin when None) where ``X_motion`` takes it."""
    R = X_motion[:3, :3]
    yaw = planar_yaw(R)
    c, s = np.cos(yaw), np.sin(yaw)
    out = np.eye(4)
    out[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    centre = np.zeros(3) if p_W is None or len(p_W) == 0 else np.mean(p_W, axis=0)
    out[:3, 3] = R @ centre + X_motion[:3, 3] - out[:3, :3] @ centre
    return out
