"""The NumPy rotation helpers are the CasADi formulas they stand for (a second
implementation of each, compared on random rotations), and proper rotations."""
import casadi as ca
import numpy as np
import pytest

from pilotbdft.mechanics.rotations import (axis_angle_matrix, np_matrix_to_quat,
                                           np_quat_to_matrix, np_rotvec_matrix,
                                           quat_to_matrix)

RNG = np.random.default_rng(7)


@pytest.mark.parametrize("rv", [*RNG.normal(size=(20, 3)), np.array([1e-9, 0, 0]),
                                np.array([0, np.pi, 0]), np.zeros(3)])
def test_rotvec_matrix_is_rodrigues_and_proper(rv):
    th = np.linalg.norm(rv)
    R = np_rotvec_matrix(rv)
    expected = np.eye(3) if th < 1e-15 else np.array(ca.DM(axis_angle_matrix(rv / th, th)))
    np.testing.assert_allclose(R, expected, rtol=0, atol=1e-15)
    np.testing.assert_allclose(R.T @ R, np.eye(3), rtol=0, atol=1e-14)
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-14)
    np.testing.assert_allclose(R @ rv, rv, rtol=0, atol=1e-14)   # the axis stays put


@pytest.mark.parametrize("q", [*RNG.normal(size=(20, 4)), np.array([1.0, 0, 0, 0])])
def test_quat_to_matrix_matches_the_symbolic_formula_and_inverts(q):
    R = np_quat_to_matrix(q)
    np.testing.assert_allclose(R, np.array(ca.DM(quat_to_matrix(ca.DM(q)))), rtol=0, atol=1e-15)
    u = q / np.linalg.norm(q) * np.sign(q[0] if q[0] != 0 else 1.0)
    np.testing.assert_allclose(np_matrix_to_quat(R), u, rtol=0, atol=1e-14)
