"""companion.geometry against scipy's Rotation on random inputs (scalar-last there)."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from companion import geometry as g
from tests.conftest import unit_quaternions, vec3

ATOL = 1e-12  # double precision on O(1) quantities, a few ulps of accumulated rounding
ATOL_LOG = 1e-9  # atan2/asin near their branch points lose a few more digits


def scipy_rot(q):
    return Rotation.from_quat(g.quat_to_xyzw(q))


@given(vec3, vec3)
def test_hat_is_cross_and_vee_inverts_it(a, b):
    np.testing.assert_allclose(g.hat(a) @ b, np.cross(a, b), atol=ATOL)
    np.testing.assert_allclose(g.cross(a, b), np.cross(a, b), atol=ATOL)
    np.testing.assert_allclose(g.vee(g.hat(a)), a, atol=ATOL)


@given(unit_quaternions())
def test_rotation_matrix_matches_scipy(q):
    np.testing.assert_allclose(g.quat_to_rotmat(q), scipy_rot(q).as_matrix(), atol=ATOL)


@given(unit_quaternions())
def test_rotmat_to_quat_round_trip_up_to_sign(q):
    back = g.rotmat_to_quat(g.quat_to_rotmat(q))
    assert back[0] >= 0.0
    sign = 1.0 if q[0] >= 0 else -1.0
    if abs(q[0]) < 1e-9:  # w = 0: q and -q are both "positive"
        sign = 1.0 if np.dot(back, q) > 0 else -1.0
    np.testing.assert_allclose(back, sign * q, atol=1e-9)


@given(unit_quaternions(), unit_quaternions())
def test_product_composes_like_matrices(p, q):
    np.testing.assert_allclose(g.quat_to_rotmat(g.quat_multiply(p, q)),
                               g.quat_to_rotmat(p) @ g.quat_to_rotmat(q), atol=ATOL)
    np.testing.assert_allclose(g.quat_to_rotmat(g.quat_multiply(p, q)),
                               (scipy_rot(p) * scipy_rot(q)).as_matrix(), atol=ATOL)


@given(unit_quaternions())
def test_sign_flipped_quaternion_is_the_same_rotation(q):
    np.testing.assert_allclose(g.quat_to_rotmat(q), g.quat_to_rotmat(-q), atol=ATOL)
    if abs(q[0]) > 1e-6:  # at exactly 180 degrees, +θn and −θn are both the short rotation
        np.testing.assert_allclose(g.quat_to_rotvec(q), g.quat_to_rotvec(-q), atol=ATOL_LOG)


@given(unit_quaternions())
def test_log_is_half_the_rotation_vector_and_exp_inverts_it(q):
    rotvec = scipy_rot(q).as_rotvec()  # scipy returns the short rotation, |θ| <= π
    if np.linalg.norm(rotvec) > math.pi - 1e-6:
        return  # ±π: both directions are correct
    np.testing.assert_allclose(g.quat_log(q), 0.5 * rotvec, atol=ATOL_LOG)
    np.testing.assert_allclose(g.quat_exp(g.quat_log(q)), g.quat_positive(q), atol=ATOL_LOG)
    np.testing.assert_allclose(g.rotvec_to_quat(rotvec), g.quat_positive(q), atol=ATOL_LOG)


def test_log_of_identity_and_tiny_rotations():
    np.testing.assert_array_equal(g.quat_log(np.array([1.0, 0.0, 0.0, 0.0])), np.zeros(3))
    tiny = g.rotvec_to_quat(np.array([1e-14, -2e-14, 3e-14]))
    np.testing.assert_allclose(g.quat_to_rotvec(tiny), [1e-14, -2e-14, 3e-14], rtol=1e-9)


@given(st.floats(-math.pi, math.pi), st.floats(-1.5, 1.5), st.floats(-math.pi, math.pi))
def test_euler_zyx_matches_scipy(roll, pitch, yaw):
    q = g.quat_from_euler(roll, pitch, yaw)
    expected = Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_matrix()
    np.testing.assert_allclose(g.quat_to_rotmat(q), expected, atol=ATOL)
    wrapped = np.angle(np.exp(1j * (g.euler_from_quat(q) - [roll, pitch, yaw])))  # ±π agree
    np.testing.assert_allclose(wrapped, 0.0, atol=1e-9)


@given(unit_quaternions(), vec3)
def test_rotate_and_derivative(q, w):
    v = np.array([0.3, -1.2, 2.0])
    np.testing.assert_allclose(g.quat_rotate(q, v), scipy_rot(q).apply(v), atol=ATOL)
    # q̇ = ½ q ⊗ (0, ω) is the body-rate kinematics: q(t+h) ≈ q ⊗ exp(ω h / 2).
    h = 1e-6
    q_next = g.quat_multiply(q, g.rotvec_to_quat(w * h))
    np.testing.assert_allclose(g.quat_derivative(q, w), (q_next - q) / h, atol=1e-4)


@given(unit_quaternions(), unit_quaternions())
@settings(max_examples=200)
def test_so3_errors(q, qd):
    r, rd = g.quat_to_rotmat(q), g.quat_to_rotmat(qd)
    e_r = g.so3_attitude_error(r, rd)
    psi = g.so3_error_function(r, rd)
    rel = Rotation.from_matrix(rd.T @ r)  # the rotation from desired to actual
    angle = np.linalg.norm(rel.as_rotvec())
    # e_R = sin(θ) n and Ψ = 1 − cos θ for the relative rotation θ n (Lee 2010, Prop. 1).
    np.testing.assert_allclose(e_r, math.sin(angle) * rel.as_rotvec() / max(angle, 1e-300)
                               if angle > 1e-12 else np.zeros(3), atol=1e-9)
    assert abs(psi - (1.0 - math.cos(angle))) < 1e-9
    np.testing.assert_allclose(g.so3_attitude_error(r, r), np.zeros(3), atol=ATOL)
