"""litebot.rotations checked against scipy.spatial.transform.Rotation on many seeded cases."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

from litebot import rotations as rot

N = 5000


def same_rotation(q0, q1, atol=1e-9):
    """Elementwise: q0 and q1 equal up to sign (the double cover)."""
    q0, q1 = np.asarray(q0), np.asarray(q1)
    return np.minimum(
        np.abs(q0 - q1).max(axis=-1), np.abs(q0 + q1).max(axis=-1)
    ) <= atol


def wrap(angle):
    return (angle + np.pi) % (2 * np.pi) - np.pi


@pytest.fixture
def quats(rng):
    return Rotation.random(N, random_state=rng).as_quat()


@pytest.fixture
def other_quats():
    return Rotation.random(N, random_state=np.random.default_rng(1)).as_quat()


# --- normalisation and the zero quaternion ---------------------------------------------------


def test_normalize_gives_unit_length_and_keeps_direction(rng):
    q = rng.normal(size=(N, 4)) * rng.uniform(0.01, 100, size=(N, 1))
    q_unit = rot.quat_normalize(q)
    np.testing.assert_allclose(np.linalg.norm(q_unit, axis=-1), 1.0, atol=1e-12)
    np.testing.assert_allclose(q_unit * np.linalg.norm(q, axis=-1, keepdims=True), q)


@pytest.mark.parametrize(
    "bad", [[0, 0, 0, 0], [np.nan, 0, 0, 1], [np.inf, 0, 0, 1], [[0, 0, 0, 1], [0, 0, 0, 0]]]
)
def test_zero_or_nonfinite_quaternion_is_refused(bad):
    with pytest.raises(rot.ZeroQuaternionError, match=r"\[0, 0, 0, 1\]"):
        rot.quat_normalize(bad)
    # Every rotation-level function goes through the same check.
    with pytest.raises(rot.ZeroQuaternionError):
        rot.quat_to_matrix(bad)
    with pytest.raises(rot.ZeroQuaternionError):
        rot.quat_rotate_vector(bad, [1.0, 0, 0])


def test_zero_quaternion_error_is_a_value_error():
    assert issubclass(rot.ZeroQuaternionError, ValueError)


def test_wrong_shape_is_refused():
    with pytest.raises(ValueError, match=r"\(\.\.\., 4\)"):
        rot.quat_normalize([0, 0, 1])
    with pytest.raises(ValueError, match=r"\(\.\.\., 3, 3\)"):
        rot.matrix_to_quat(np.eye(4))


def test_non_unit_input_is_normalised_everywhere(quats, other_quats, rng):
    scale = rng.uniform(0.1, 10, size=(N, 1))
    big = quats * scale
    np.testing.assert_allclose(rot.quat_to_matrix(big), Rotation.from_quat(quats).as_matrix(),
                               atol=1e-12)
    v = rng.normal(size=(N, 3))
    np.testing.assert_allclose(rot.quat_rotate_vector(big, v), rot.quat_rotate_vector(quats, v),
                               atol=1e-12)
    np.testing.assert_allclose(rot.quat_compose(big, other_quats * 3),
                               rot.quat_compose(quats, other_quats), atol=1e-12)
    np.testing.assert_allclose(rot.quat_inverse(big), rot.quat_inverse(quats), atol=1e-12)
    assert np.all(rot.quat_equal(big, quats))


# --- the algebra ----------------------------------------------------------------------------


def test_unit_quaternion_rules():
    i, j, k, one = np.eye(4)
    assert np.array_equal(rot.quat_multiply(i, j), k)
    assert np.array_equal(rot.quat_multiply(j, i), -k)
    assert np.array_equal(rot.quat_multiply(j, k), i)
    assert np.array_equal(rot.quat_multiply(k, i), j)
    for unit in (i, j, k):
        assert np.array_equal(rot.quat_multiply(unit, unit), -one)
    assert np.array_equal(rot.quat_multiply(rot.quat_multiply(i, j), k), -one)


def test_multiply_matches_scipy_composition(quats, other_quats):
    # scipy's r * q applies q first, then r: the Hamilton product r q.
    expected = (Rotation.from_quat(other_quats) * Rotation.from_quat(quats)).as_quat()
    assert np.all(same_rotation(rot.quat_multiply(other_quats, quats), expected))


def test_multiply_is_associative_not_commutative(quats, other_quats, rng):
    third = rot.random_quat(rng, N)
    left = rot.quat_multiply(rot.quat_multiply(quats, other_quats), third)
    right = rot.quat_multiply(quats, rot.quat_multiply(other_quats, third))
    np.testing.assert_allclose(left, right, atol=1e-12)
    swapped = rot.quat_multiply(other_quats, quats)
    assert not np.any(rot.quat_equal(rot.quat_multiply(quats, other_quats), swapped))


def test_multiply_broadcasts_over_leading_dimensions(quats):
    grid = quats[:12].reshape(3, 4, 4)
    one = quats[12]
    out = rot.quat_multiply(grid, one)
    assert out.shape == (3, 4, 4)
    np.testing.assert_allclose(out[1, 2], rot.quat_multiply(grid[1, 2], one))


def test_conjugate_and_inverse_match_scipy(quats):
    expected = Rotation.from_quat(quats).inv().as_quat()
    assert np.all(same_rotation(rot.quat_inverse(quats), expected))
    np.testing.assert_allclose(rot.quat_conjugate(quats)[:, :3], -quats[:, :3])
    np.testing.assert_allclose(rot.quat_conjugate(quats)[:, 3], quats[:, 3])
    identity = rot.quat_multiply(rot.quat_inverse(quats), quats)
    assert np.all(same_rotation(identity, rot.quat_identity(N), atol=1e-12))


def test_identity():
    assert rot.quat_identity().tolist() == [0.0, 0.0, 0.0, 1.0]
    assert rot.quat_identity((2, 3)).shape == (2, 3, 4)
    np.testing.assert_array_equal(rot.quat_to_matrix(rot.quat_identity()), np.eye(3))
    v = np.array([0.3, -2.0, 5.0])
    np.testing.assert_allclose(rot.quat_rotate_vector(rot.quat_identity(), v), v)
    axis, angle = rot.quat_to_axis_angle(rot.quat_identity())
    assert angle == 0.0 and axis.tolist() == [0.0, 0.0, 1.0]
    assert rot.matrix_to_quat(np.eye(3)).tolist() == [0.0, 0.0, 0.0, 1.0]
    assert np.allclose(rot.quat_to_euler_xyz(rot.quat_identity()), 0.0)


# --- rotating vectors, composing, relative rotation -----------------------------------------


def test_rotate_vector_matches_scipy(quats, rng):
    v = rng.normal(size=(N, 3)) * 3.0
    expected = Rotation.from_quat(quats).apply(v)
    np.testing.assert_allclose(rot.quat_rotate_vector(quats, v), expected, atol=1e-12)


def test_rotate_vector_keeps_length_and_broadcasts(quats, rng):
    v = rng.normal(size=(7, 3))
    out = rot.quat_rotate_vector(quats[0], v)
    assert out.shape == (7, 3)
    np.testing.assert_allclose(np.linalg.norm(out, axis=-1), np.linalg.norm(v, axis=-1))


def test_compose_is_r_then_q_order(quats, other_quats, rng):
    r, q = other_quats, quats
    expected = (Rotation.from_quat(r) * Rotation.from_quat(q)).as_quat()
    rq = rot.quat_compose(r, q)
    assert np.all(same_rotation(rq, expected))
    # Thesis 2.4.1: rotating by q then by r equals rotating once by r q.
    v = rng.normal(size=(N, 3))
    twice = rot.quat_rotate_vector(r, rot.quat_rotate_vector(q, v))
    np.testing.assert_allclose(rot.quat_rotate_vector(rq, v), twice, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(rq, axis=-1), 1.0, atol=1e-12)


def test_compose_order_matters_for_quarter_turns():
    rx = rot.axis_angle_to_quat([1, 0, 0], np.pi / 2)
    rz = rot.axis_angle_to_quat([0, 0, 1], np.pi / 2)
    # x-turn then z-turn sends y to z then keeps it; z then x sends y to -x.
    np.testing.assert_allclose(rot.quat_rotate_vector(rot.quat_compose(rz, rx), [0, 1, 0]),
                               [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(rot.quat_rotate_vector(rot.quat_compose(rx, rz), [0, 1, 0]),
                               [-1, 0, 0], atol=1e-12)


def test_relative_rotation_recovers_target(quats, other_quats):
    r = rot.quat_relative(quats, other_quats)
    assert np.all(same_rotation(rot.quat_compose(r, quats), other_quats, atol=1e-12))
    expected = (Rotation.from_quat(other_quats) * Rotation.from_quat(quats).inv()).as_quat()
    assert np.all(same_rotation(r, expected))


# --- axis-angle -----------------------------------------------------------------------------


def test_axis_angle_to_quat_matches_scipy_rotvec(rng):
    axis = rot.random_unit_vector(rng, N)
    angle = rng.uniform(-2 * np.pi, 2 * np.pi, N)
    expected = Rotation.from_rotvec(axis * angle[:, None]).as_quat()
    assert np.all(same_rotation(rot.axis_angle_to_quat(axis, angle), expected))


def test_axis_is_normalised_and_zero_axis_refused():
    q = rot.axis_angle_to_quat([0, 0, 5.0], np.pi / 3)
    assert np.allclose(q, rot.axis_angle_to_quat([0, 0, 1.0], np.pi / 3))
    with pytest.raises(rot.ZeroAxisError, match="non-zero axis"):
        rot.axis_angle_to_quat([0, 0, 0], 1.0)


def test_axis_angle_broadcasts_one_axis_many_angles():
    q = rot.axis_angle_to_quat([0, 1, 0], np.linspace(0, np.pi, 5))
    assert q.shape == (5, 4)


def test_quat_to_axis_angle_matches_scipy_rotvec(quats):
    axis, angle = rot.quat_to_axis_angle(quats)
    assert np.all((angle >= 0) & (angle <= np.pi))
    np.testing.assert_allclose(np.linalg.norm(axis, axis=-1), 1.0)
    np.testing.assert_allclose(axis * angle[:, None], Rotation.from_quat(quats).as_rotvec(),
                               atol=1e-9)


def test_axis_angle_round_trip_up_to_sign(rng):
    axis = rot.random_unit_vector(rng, N)
    angle = rng.uniform(0, np.pi, N)
    back_axis, back_angle = rot.quat_to_axis_angle(rot.axis_angle_to_quat(axis, angle))
    np.testing.assert_allclose(back_angle, angle, atol=1e-9)
    np.testing.assert_allclose(back_axis, axis, atol=1e-8)


def test_half_turn_axis_angle(rng):
    axis = rot.random_unit_vector(rng, 200)
    q = rot.axis_angle_to_quat(axis, np.pi)
    np.testing.assert_allclose(q[:, 3], 0.0, atol=1e-15)
    back_axis, back_angle = rot.quat_to_axis_angle(q)
    np.testing.assert_allclose(back_angle, np.pi)
    # At pi the axis is defined only up to sign.
    np.testing.assert_allclose(np.abs(np.sum(back_axis * axis, axis=-1)), 1.0)
    # A half turn about an axis twice is the identity.
    assert np.all(rot.quat_equal(rot.quat_compose(q, q), rot.quat_identity()))


def test_negative_angle_about_negated_axis_is_same_rotation(rng):
    # Thesis 2.4.2, the right hand rule.
    axis = rot.random_unit_vector(rng, N)
    angle = rng.uniform(0, np.pi, N)
    q = rot.axis_angle_to_quat(axis, angle)
    np.testing.assert_allclose(rot.axis_angle_to_quat(-axis, -angle), q, atol=1e-15)
    # A full extra turn flips the sign of q but not the rotation.
    q_turned = rot.axis_angle_to_quat(axis, angle + 2 * np.pi)
    np.testing.assert_allclose(q_turned, -q, atol=1e-12)
    assert np.all(rot.quat_equal(q_turned, q))


# --- Euler angles ---------------------------------------------------------------------------


def test_euler_to_quat_matches_scipy_extrinsic_xyz(rng):
    angles = rng.uniform(-np.pi, np.pi, size=(N, 3))
    expected = Rotation.from_euler("xyz", angles).as_quat()
    assert np.all(same_rotation(rot.euler_xyz_to_quat(angles), expected))


def test_euler_to_quat_is_extrinsic_not_intrinsic():
    angles = [0.3, 0.5, 0.7]
    extrinsic = Rotation.from_euler("xyz", angles).as_quat()
    intrinsic = Rotation.from_euler("XYZ", angles).as_quat()
    assert rot.quat_equal(rot.euler_xyz_to_quat(angles), extrinsic)
    assert not rot.quat_equal(rot.euler_xyz_to_quat(angles), intrinsic)


def test_quat_to_euler_matches_scipy(quats):
    angles = rot.quat_to_euler_xyz(quats)
    expected = Rotation.from_quat(quats).as_euler("xyz")
    np.testing.assert_allclose(wrap(angles - expected), 0.0, atol=1e-8)
    assert np.all(np.abs(angles[:, 1]) <= np.pi / 2)


def test_euler_round_trip(rng):
    angles = np.column_stack([
        rng.uniform(-np.pi, np.pi, N),
        rng.uniform(-np.pi / 2 + 1e-3, np.pi / 2 - 1e-3, N),
        rng.uniform(-np.pi, np.pi, N),
    ])
    back = rot.quat_to_euler_xyz(rot.euler_xyz_to_quat(angles))
    np.testing.assert_allclose(wrap(back - angles), 0.0, atol=1e-8)


@pytest.mark.parametrize("pitch", [np.pi / 2, -np.pi / 2])
def test_euler_gimbal_lock_still_gives_the_rotation(pitch, rng):
    for roll, yaw in rng.uniform(-np.pi, np.pi, size=(50, 2)):
        q = rot.euler_xyz_to_quat([roll, pitch, yaw])
        back = rot.quat_to_euler_xyz(q)
        assert back[0] == 0.0
        assert abs(back[1] - pitch) < 1e-6
        assert rot.quat_equal(rot.euler_xyz_to_quat(back), q, atol=1e-7)


# --- matrices -------------------------------------------------------------------------------


def test_quat_to_matrix_matches_scipy(quats):
    np.testing.assert_allclose(rot.quat_to_matrix(quats), Rotation.from_quat(quats).as_matrix(),
                               atol=1e-12)


def test_matrix_to_quat_matches_scipy(quats):
    R = Rotation.from_quat(quats).as_matrix()
    q = rot.matrix_to_quat(R)
    assert np.all(same_rotation(q, quats, atol=1e-9))
    assert np.all(q[:, 3] >= 0)


def test_matrix_quat_round_trip_is_exact_near_half_turns(rng):
    # Angles within 1e-6 of pi and exactly pi: where the trace formula divides by ~0.
    axis = rot.random_unit_vector(rng, N)
    angle = np.pi - np.concatenate([np.zeros(N // 2), rng.uniform(0, 1e-6, N - N // 2)])
    q = rot.axis_angle_to_quat(axis, angle)
    back = rot.matrix_to_quat(rot.quat_to_matrix(q))
    assert np.all(same_rotation(back, q, atol=1e-9))


@pytest.mark.parametrize("axis", np.eye(3))
def test_half_turn_about_each_basis_axis_from_matrix(axis):
    R = 2 * np.outer(axis, axis) - np.eye(3)  # rotation by pi about axis
    q = rot.matrix_to_quat(R)
    np.testing.assert_array_equal(q, np.append(axis, 0.0))
    np.testing.assert_allclose(rot.quat_to_matrix(q), R, atol=1e-15)
    assert same_rotation(q, Rotation.from_matrix(R).as_quat())


def test_non_rotation_matrix_is_refused_or_projected(rng):
    R = Rotation.random(random_state=rng).as_matrix()
    with pytest.raises(rot.NotARotationError, match="project=True"):
        rot.matrix_to_quat(R * 1.1)
    with pytest.raises(rot.NotARotationError):
        rot.matrix_to_quat(-R)  # a reflection: determinant -1
    noisy = R + rng.normal(scale=1e-3, size=(3, 3))
    q = rot.matrix_to_quat(noisy, project=True)
    assert rot.matrix_angle_between(rot.quat_to_matrix(q), R) < 1e-2
    U, _, Vt = np.linalg.svd(noisy)
    assert rot.quat_equal(q, Rotation.from_matrix(U @ Vt).as_quat(), atol=1e-9)


def test_projection_leaves_a_rotation_alone(quats):
    R = rot.quat_to_matrix(quats)
    assert np.all(same_rotation(rot.matrix_to_quat(R, project=True), quats, atol=1e-9))


# --- slerp ----------------------------------------------------------------------------------


def test_slerp_endpoints_and_midpoint_match_scipy(quats, other_quats):
    for q0, q1 in zip(quats[:300], other_quats[:300]):
        t = np.array([0.0, 0.25, 0.5, 0.9, 1.0])
        expected = Slerp([0, 1], Rotation.from_quat([q0, q1]))(t).as_quat()
        got = rot.quat_slerp(q0, q1, t)
        assert got.shape == (5, 4)
        assert np.all(same_rotation(got, expected, atol=1e-9))
    assert np.all(same_rotation(rot.quat_slerp(quats, other_quats, 0.0), quats, atol=1e-12))
    assert np.all(same_rotation(rot.quat_slerp(quats, other_quats, 1.0), other_quats,
                                atol=1e-12))


def test_slerp_takes_the_short_way_at_constant_rate(quats, other_quats):
    total = rot.quat_angle_between(quats, other_quats)
    # Flipping the sign of the target must not change the path.
    mid = rot.quat_slerp(quats, -other_quats, 0.5)
    np.testing.assert_allclose(rot.quat_angle_between(quats, mid), total / 2, atol=1e-9)
    np.testing.assert_allclose(rot.quat_angle_between(mid, other_quats), total / 2, atol=1e-9)
    t = rot.quat_slerp(quats, other_quats, 0.3)
    np.testing.assert_allclose(rot.quat_angle_between(quats, t), 0.3 * total, atol=1e-9)


def test_slerp_of_nearly_equal_quaternions_is_finite(quats):
    q1 = rot.quat_compose(rot.axis_angle_to_quat([0, 0, 1], 1e-12), quats)
    out = rot.quat_slerp(quats, q1, 0.5)
    assert np.all(np.isfinite(out))
    assert np.all(rot.quat_equal(out, quats))


def test_slerp_with_array_t_per_pair(quats, other_quats, rng):
    t = rng.uniform(size=N)
    out = rot.quat_slerp(quats, other_quats, t)
    assert out.shape == (N, 4)
    total = rot.quat_angle_between(quats, other_quats)
    np.testing.assert_allclose(rot.quat_angle_between(quats, out), t * total, atol=1e-9)


# --- angles and equality --------------------------------------------------------------------


def test_angle_between_matches_scipy_magnitude(quats, other_quats):
    expected = (Rotation.from_quat(other_quats) * Rotation.from_quat(quats).inv()).magnitude()
    got = rot.quat_angle_between(quats, other_quats)
    np.testing.assert_allclose(got, expected, atol=1e-9)
    assert np.all((got >= 0) & (got <= np.pi))
    np.testing.assert_allclose(rot.quat_angle_between(quats, -quats), 0.0, atol=1e-12)


def test_angle_between_is_accurate_for_tiny_angles(quats):
    q1 = rot.quat_compose(rot.axis_angle_to_quat([1, 0, 0], 1e-7), quats)
    np.testing.assert_allclose(rot.quat_angle_between(quats, q1), 1e-7, rtol=1e-5)


def test_matrix_angle_between_matches_quat_angle(quats, other_quats):
    R0, R1 = rot.quat_to_matrix(quats), rot.quat_to_matrix(other_quats)
    np.testing.assert_allclose(rot.matrix_angle_between(R0, R1),
                               rot.quat_angle_between(quats, other_quats), atol=1e-6)
    assert np.all(rot.matrix_angle_between(R0, R0) < 1e-6)
    assert np.isclose(rot.matrix_angle_between(np.eye(3), np.diag([1.0, -1, -1])), np.pi)


def test_quat_equal_knows_the_double_cover(quats, other_quats):
    assert np.all(rot.quat_equal(quats, -quats))
    assert np.all(rot.quat_equal(quats, 2.5 * quats))
    assert not np.any(rot.quat_equal(quats, other_quats))
    nudged = rot.quat_compose(rot.axis_angle_to_quat([0, 1, 0], 1e-3), quats)
    assert not np.any(rot.quat_equal(quats, nudged, atol=1e-6))
    assert np.all(rot.quat_equal(quats, nudged, atol=1e-3))
    assert rot.quat_equal(quats, -quats).shape == (N,)


def test_canonical_form(quats):
    c = rot.quat_canonical(-np.abs(quats))
    assert np.all(c[:, 3] > 0)
    c = rot.quat_canonical(quats)
    assert np.all(c[:, 3] >= 0)
    assert np.all(rot.quat_equal(c, quats))
    np.testing.assert_array_equal(rot.quat_canonical(-quats), rot.quat_canonical(quats))
    # w = 0 exactly: the first non-zero vector component decides.
    assert rot.quat_canonical([0, -1.0, 1.0, 0]).tolist() == pytest.approx(
        [0, 2**-0.5, -(2**-0.5), 0])
    assert rot.quat_canonical([-1.0, 0, 0, 0]).tolist() == [1.0, 0.0, 0.0, 0.0]


# --- random sampling ------------------------------------------------------------------------


def test_random_unit_vector_shapes(rng):
    assert rot.random_unit_vector(rng).shape == (3,)
    assert rot.random_unit_vector(rng, 10).shape == (10, 3)
    assert rot.random_unit_vector(rng, (2, 5)).shape == (2, 5, 3)
    assert rot.random_quat(rng).shape == (4,)
    assert rot.random_quat(rng, (2, 5)).shape == (2, 5, 4)


def test_random_unit_vector_is_uniform_on_the_sphere(rng):
    n = 200_000
    u = rot.random_unit_vector(rng, n)
    np.testing.assert_allclose(np.linalg.norm(u, axis=-1), 1.0, atol=1e-12)
    # Mean of a uniform sphere is 0 with std 1/sqrt(3 n) per component.
    assert np.all(np.abs(u.mean(axis=0)) < 5 / np.sqrt(3 * n))
    # Second moments are I/3.
    np.testing.assert_allclose(u.T @ u / n, np.eye(3) / 3, atol=0.01)
    # Archimedes: z is uniform in [-1, 1], so each of 20 bins holds n/20 +- a few sigma.
    counts, _ = np.histogram(u[:, 2], bins=20, range=(-1, 1))
    expected = n / 20
    assert np.all(np.abs(counts - expected) < 5 * np.sqrt(expected))
    # And so is the longitude.
    counts, _ = np.histogram(np.arctan2(u[:, 1], u[:, 0]), bins=20, range=(-np.pi, np.pi))
    assert np.all(np.abs(counts - expected) < 5 * np.sqrt(expected))


def test_naive_sampling_bunches_at_the_poles(rng):
    n = 200_000
    u = rot.random_unit_vector_naive(rng, n)
    np.testing.assert_allclose(np.linalg.norm(u, axis=-1), 1.0, atol=1e-12)
    counts, _ = np.histogram(u[:, 2], bins=20, range=(-1, 1))
    # The polar bins get several times their fair share.
    assert counts[0] > 2 * n / 20 and counts[-1] > 2 * n / 20


def test_random_unit_vector_is_seeded():
    a = rot.random_unit_vector(np.random.default_rng(7), 4)
    b = rot.random_unit_vector(np.random.default_rng(7), 4)
    np.testing.assert_array_equal(a, b)


def test_random_quat_is_uniform_over_rotations(rng):
    n = 100_000
    q = rot.random_quat(rng, n)
    np.testing.assert_allclose(np.linalg.norm(q, axis=-1), 1.0, atol=1e-12)
    # Under the Haar measure the rotation angle has density (1 - cos theta) / pi on [0, pi],
    # whose CDF is (theta - sin theta) / pi.
    _, angle = rot.quat_to_axis_angle(q)
    edges = np.linspace(0, np.pi, 11)
    expected = n * np.diff((edges - np.sin(edges)) / np.pi)
    counts, _ = np.histogram(angle, bins=edges)
    assert np.all(np.abs(counts - expected) < 5 * np.sqrt(expected) + 5)
    # And the rotated x axis is uniform on the sphere.
    x = rot.quat_rotate_vector(q, [1.0, 0, 0])
    assert np.all(np.abs(x.mean(axis=0)) < 5 / np.sqrt(3 * n))


def test_spherical_to_unit_vector():
    np.testing.assert_allclose(rot.spherical_to_unit_vector(0, 0), [1, 0, 0])
    np.testing.assert_allclose(rot.spherical_to_unit_vector(np.pi / 2, 0), [0, 1, 0], atol=1e-15)
    np.testing.assert_allclose(rot.spherical_to_unit_vector(1.0, np.pi / 2), [0, 0, 1],
                               atol=1e-15)
    assert rot.spherical_to_unit_vector(np.zeros(4), 0.1).shape == (4, 3)


# --- poses ----------------------------------------------------------------------------------


def test_pose_round_trip_and_points(quats, rng):
    p = rng.normal(size=(N, 3))
    X_WE = rot.pose_to_matrix(p, quats)
    assert X_WE.shape == (N, 4, 4)
    np.testing.assert_array_equal(X_WE[:, 3], np.tile([0, 0, 0, 1.0], (N, 1)))
    p_E = rng.normal(size=(N, 3))
    p_W = (X_WE @ np.append(p_E, np.ones((N, 1)), axis=1)[..., None])[:, :3, 0]
    np.testing.assert_allclose(p_W, Rotation.from_quat(quats).apply(p_E) + p, atol=1e-12)
    position, q = rot.matrix_to_pose(X_WE)
    np.testing.assert_allclose(position, p)
    assert np.all(same_rotation(q, quats, atol=1e-9))


def test_invert_pose(quats, rng):
    X_WE = rot.pose_to_matrix(rng.normal(size=(N, 3)), quats)
    X_EW = rot.invert_pose(X_WE)
    np.testing.assert_allclose(X_EW @ X_WE, np.broadcast_to(np.eye(4), (N, 4, 4)), atol=1e-12)
    np.testing.assert_allclose(X_EW, np.linalg.inv(X_WE), atol=1e-10)


def test_pose_errors():
    X = np.eye(4)
    X[3, 0] = 1.0
    with pytest.raises(rot.NotARotationError, match=r"\[0, 0, 0, 1\]"):
        rot.invert_pose(X)
    with pytest.raises(rot.NotARotationError):
        rot.matrix_to_pose(np.diag([2.0, 1, 1, 1]))


# --- turns about the vertical ---------------------------------------------------------------


def test_planar_yaw_is_the_nearest_turn_about_the_vertical():
    """Against a search over yaws: the turn about world z at the least Frobenius distance from
    each of 20 random rotations, the search narrowed three times round its best."""
    for R in Rotation.random(20, random_state=np.random.default_rng(3)).as_matrix():
        grid = np.linspace(-np.pi, np.pi, 3601)
        for _ in range(3):
            d = np.linalg.norm(Rotation.from_euler("z", grid[:, None]).as_matrix() - R, axis=(1, 2))
            best, step = grid[np.argmin(d)], grid[1] - grid[0]
            grid = np.linspace(best - 2 * step, best + 2 * step, 401)
        assert abs(wrap(rot.planar_yaw(R) - best)) < 1e-6


def test_planar_motion_keeps_the_turn_about_the_vertical_and_where_the_centroid_goes(rng):
    """A motion turned 35 degrees about the vertical and tilted a few: its planar part turns by
    the nearest yaw about the vertical only, and still takes the points' centroid where the
    motion takes it; a motion about the vertical is its own planar part, about any centre."""
    p_W = rng.normal(size=(50, 3)) * 0.03 + [0.55, -0.05, 0.02]
    c = p_W.mean(axis=0)
    tilt = Rotation.from_euler("x", 4, degrees=True) * Rotation.from_euler("y", -3, degrees=True)
    X = np.eye(4)
    X[:3, :3] = (Rotation.from_euler("z", 35, degrees=True) * tilt).as_matrix()
    X[:3, 3] = [0.04, -0.02, 0.003]
    out = rot.planar_motion(X, p_W)
    yaw = rot.planar_yaw(X[:3, :3])
    assert abs(np.degrees(yaw) - 35.0) < 0.5
    np.testing.assert_allclose(out[:3, :3], Rotation.from_euler("z", yaw).as_matrix(), atol=1e-12)
    np.testing.assert_allclose(out[:3, :3] @ c + out[:3, 3], X[:3, :3] @ c + X[:3, 3], atol=1e-12)
    np.testing.assert_array_equal(out[3], [0.0, 0.0, 0.0, 1.0])
    flat = np.eye(4)
    flat[:3, :3] = Rotation.from_euler("z", -100, degrees=True).as_matrix()
    flat[:3, 3] = [0.1, 0.2, 0.0]
    np.testing.assert_allclose(rot.planar_motion(flat, p_W), flat, atol=1e-12)
    # without points the centre kept is the world origin
    np.testing.assert_allclose(rot.planar_motion(X)[:3, 3], X[:3, 3], atol=1e-15)
    np.testing.assert_allclose(rot.planar_motion(X, np.zeros((0, 3))), rot.planar_motion(X))
