"""Tests of pose error metrics (thesis 4.1)."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from litebot.metrics import (OBJECT_SYMMETRY, pose_error, rotation_error, symmetric_rotation_error,
                             translation_error)


def Rz(deg):
    return Rotation.from_euler("z", deg, degrees=True).as_matrix()


def test_translation_error():
    assert translation_error([0.1, 0.05, 0], [0.1, 0.05, 0.03]) == pytest.approx(0.03)
    with pytest.raises(ValueError):
        translation_error([0, 0, 0], [0, 0])


def test_rotation_error_is_the_geodesic_angle(rng):
    for _ in range(20):
        A, B = Rotation.random(2, random_state=int(rng.integers(1 << 31))).as_matrix()
        expected = np.degrees(Rotation.from_matrix(A.T @ B).magnitude())
        assert rotation_error(A, B) == pytest.approx(expected, abs=1e-6)
    assert rotation_error(np.eye(3), np.eye(3)) == 0.0
    assert rotation_error(np.eye(3), Rz(180)) == pytest.approx(180.0)
    # the thesis's formula without arccos would give cos(60 deg) = 0.5, not an angle
    assert rotation_error(np.eye(3), Rz(60)) == pytest.approx(60.0)


def test_rounding_is_clipped():
    R = Rz(1e-9) * (1 + 1e-12)  # trace a hair above 3
    assert rotation_error(R, np.eye(3)) == pytest.approx(0.0, abs=1e-4)
    assert np.isfinite(rotation_error(-np.eye(3) * (1 + 1e-12), np.eye(3)))


def test_z4_symmetry_for_the_lego():
    assert symmetric_rotation_error(Rz(95), np.eye(3), "z4") == pytest.approx(5.0)
    assert symmetric_rotation_error(Rz(180), np.eye(3), "z4") == pytest.approx(0.0, abs=1e-6)
    assert symmetric_rotation_error(Rz(45), np.eye(3), "z4") == pytest.approx(45.0)
    assert symmetric_rotation_error(Rz(95), np.eye(3), "none") == pytest.approx(95.0)
    # the symmetry axis matters: a 90 degree turn about x is no symmetry of z4 about z
    Rx = Rotation.from_euler("x", 90, degrees=True).as_matrix()
    assert symmetric_rotation_error(Rx, np.eye(3), "z4") == pytest.approx(90.0)
    assert symmetric_rotation_error(Rx, np.eye(3), "z4", axis=[1, 0, 0]) == pytest.approx(0, abs=1e-6)


def test_symmetry_in_the_object_frame():
    # an object tipped on its side: its own z (the stud axis) is world x
    R_true = Rotation.from_euler("y", 90, degrees=True).as_matrix()
    R_est = R_true @ Rz(90)  # spun a quarter turn about its own studs' axis
    assert rotation_error(R_est, R_true) == pytest.approx(90.0)
    assert symmetric_rotation_error(R_est, R_true, "z4") == pytest.approx(0.0, abs=1e-6)


def test_sphere_and_pose_error():
    assert symmetric_rotation_error(Rz(130), np.eye(3), "sphere") == 0.0
    X_est, X_true = np.eye(4), np.eye(4)
    X_est[:3, :3], X_est[:3, 3] = Rz(93), [0.01, 0, 0]
    e = pose_error(X_est, X_true, OBJECT_SYMMETRY["ball"])
    assert e.translation_m == pytest.approx(0.01) and e.rotation_deg == pytest.approx(93)
    assert e.symmetric_rotation_deg == 0.0 and not e.rotation_observable
    e = pose_error(X_est, X_true, OBJECT_SYMMETRY["lego"])
    assert e.symmetric_rotation_deg == pytest.approx(3.0) and e.rotation_observable


def test_bad_inputs():
    with pytest.raises(ValueError, match="symmetry"):
        symmetric_rotation_error(np.eye(3), np.eye(3), "cube")
    with pytest.raises(ValueError, match=r"\(3, 3\)"):
        rotation_error(np.eye(4), np.eye(3))
    with pytest.raises(ValueError, match=r"\(4, 4\)"):
        pose_error(np.eye(3), np.eye(4))
