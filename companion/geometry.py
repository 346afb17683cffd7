"""Frames and rotations: the one module that knows quaternion and matrix conventions.

Conventions (see README, "Frames"):
- World NED, body FRD, SI units, radians.
- Quaternions are Hamilton, scalar first ``(w, x, y, z)``, rotating body to world
  (``v_ned = q ⊗ v_frd ⊗ q*``), as MAVLink's ATTITUDE_QUATERNION.
- ``R_ned_frd`` maps body vectors to world vectors.
- scipy's ``Rotation`` is scalar last; :func:`quat_to_xyzw` / :func:`quat_from_xyzw` are the
  only conversions to it.

Every function is compiled with numba (``cache=True``) so that the physics kernel and the
controller kernels can call them without leaving machine code; from Python they cost about
a quarter of a microsecond per call. They take and return float64 numpy arrays and never
modify their inputs.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

E3 = np.array([0.0, 0.0, 1.0])  # NED down axis


@njit(cache=True)
def hat(v):
    """Skew-symmetric matrix with ``hat(a) @ b == cross(a, b)``."""
    out = np.empty((3, 3))
    out[0, 0] = 0.0
    out[0, 1] = -v[2]
    out[0, 2] = v[1]
    out[1, 0] = v[2]
    out[1, 1] = 0.0
    out[1, 2] = -v[0]
    out[2, 0] = -v[1]
    out[2, 1] = v[0]
    out[2, 2] = 0.0
    return out


@njit(cache=True)
def vee(m):
    """Inverse of :func:`hat` (reads the skew part of ``m``)."""
    out = np.empty(3)
    out[0] = 0.5 * (m[2, 1] - m[1, 2])
    out[1] = 0.5 * (m[0, 2] - m[2, 0])
    out[2] = 0.5 * (m[1, 0] - m[0, 1])
    return out


@njit(cache=True, inline="always")
def dot(a, b):
    """``a · b`` for short vectors, summed in order (see :func:`matvec`)."""
    acc = 0.0
    for i in range(a.shape[0]):
        acc += a[i] * b[i]
    return acc


@njit(cache=True, inline="always")
def matvec(a, v):
    """``a @ v`` for a small matrix, summed in column order: numba hands ``@`` to BLAS,
    whose call costs several times the arithmetic at the sizes the laws use."""
    out = np.zeros(a.shape[0])
    for i in range(a.shape[0]):
        acc = 0.0
        for j in range(a.shape[1]):
            acc += a[i, j] * v[j]
        out[i] = acc
    return out


@njit(cache=True, inline="always")
def matvec_t(a, v):
    """``aᵀ @ v`` for a small matrix, as :func:`matvec` (the same sums, in the same order)."""
    return matvec(a.T, v)


@njit(cache=True)
def cross(a, b):
    out = np.empty(3)
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]
    return out


@njit(cache=True)
def quat_normalize(q):
    return q / math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])


@njit(cache=True)
def quat_conjugate(q):
    out = np.empty(4)
    out[0] = q[0]
    out[1] = -q[1]
    out[2] = -q[2]
    out[3] = -q[3]
    return out


@njit(cache=True)
def quat_multiply(p, q):
    """Hamilton product ``p ⊗ q`` (apply q first, then p)."""
    out = np.empty(4)
    out[0] = p[0] * q[0] - p[1] * q[1] - p[2] * q[2] - p[3] * q[3]
    out[1] = p[0] * q[1] + p[1] * q[0] + p[2] * q[3] - p[3] * q[2]
    out[2] = p[0] * q[2] - p[1] * q[3] + p[2] * q[0] + p[3] * q[1]
    out[3] = p[0] * q[3] + p[1] * q[2] - p[2] * q[1] + p[3] * q[0]
    return out


@njit(cache=True)
def quat_positive(q):
    """The same rotation with a non-negative scalar part (the short rotation)."""
    if q[0] < 0.0:
        return -q
    return q.copy()


@njit(cache=True)
def quat_to_rotmat(q):
    """``R_ned_frd`` from a unit quaternion ``q_ned_frd``."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    out = np.empty((3, 3))
    out[0, 0] = 1.0 - 2.0 * (y * y + z * z)
    out[0, 1] = 2.0 * (x * y - w * z)
    out[0, 2] = 2.0 * (x * z + w * y)
    out[1, 0] = 2.0 * (x * y + w * z)
    out[1, 1] = 1.0 - 2.0 * (x * x + z * z)
    out[1, 2] = 2.0 * (y * z - w * x)
    out[2, 0] = 2.0 * (x * z - w * y)
    out[2, 1] = 2.0 * (y * z + w * x)
    out[2, 2] = 1.0 - 2.0 * (x * x + y * y)
    return out


@njit(cache=True)
def rotmat_to_quat(r):
    """Unit quaternion (scalar part >= 0) from a rotation matrix, Shepperd's method.

    The largest of the four squared components is computed first, so the result stays
    accurate near 180-degree rotations where the trace method loses precision.
    """
    tr = r[0, 0] + r[1, 1] + r[2, 2]
    out = np.empty(4)
    if tr >= r[0, 0] and tr >= r[1, 1] and tr >= r[2, 2]:
        s = 2.0 * math.sqrt(1.0 + tr)
        out[0] = 0.25 * s
        out[1] = (r[2, 1] - r[1, 2]) / s
        out[2] = (r[0, 2] - r[2, 0]) / s
        out[3] = (r[1, 0] - r[0, 1]) / s
    elif r[0, 0] >= r[1, 1] and r[0, 0] >= r[2, 2]:
        s = 2.0 * math.sqrt(max(1.0 + r[0, 0] - r[1, 1] - r[2, 2], 0.0))
        out[0] = (r[2, 1] - r[1, 2]) / s
        out[1] = 0.25 * s
        out[2] = (r[0, 1] + r[1, 0]) / s
        out[3] = (r[0, 2] + r[2, 0]) / s
    elif r[1, 1] >= r[2, 2]:
        s = 2.0 * math.sqrt(max(1.0 - r[0, 0] + r[1, 1] - r[2, 2], 0.0))
        out[0] = (r[0, 2] - r[2, 0]) / s
        out[1] = (r[0, 1] + r[1, 0]) / s
        out[2] = 0.25 * s
        out[3] = (r[1, 2] + r[2, 1]) / s
    else:
        s = 2.0 * math.sqrt(max(1.0 - r[0, 0] - r[1, 1] + r[2, 2], 0.0))
        out[0] = (r[1, 0] - r[0, 1]) / s
        out[1] = (r[0, 2] + r[2, 0]) / s
        out[2] = (r[1, 2] + r[2, 1]) / s
        out[3] = 0.25 * s
    return quat_normalize(quat_positive(out))


@njit(cache=True)
def quat_rotate(q, v):
    """``q ⊗ v ⊗ q*``: a body vector expressed in the world frame."""
    return quat_to_rotmat(q) @ v


@njit(cache=True)
def quat_log(q):
    """Vector part of the quaternion logarithm, ``(θ/2) n`` for ``q = (cos θ/2, sin θ/2 n)``.

    Takes the short rotation first (seed 003's ``logv(q⁺)``), so the result has norm <= π/2.
    """
    qp = quat_positive(q)
    s = math.sqrt(qp[1] * qp[1] + qp[2] * qp[2] + qp[3] * qp[3])
    out = np.empty(3)
    if s < 1e-12:
        # log(q) -> v/|w| as s -> 0 (first-order term of atan2(s, w)/s).
        out[0] = qp[1] / qp[0]
        out[1] = qp[2] / qp[0]
        out[2] = qp[3] / qp[0]
        return out
    half_angle = math.atan2(s, qp[0])
    out[0] = qp[1] * half_angle / s
    out[1] = qp[2] * half_angle / s
    out[2] = qp[3] * half_angle / s
    return out


@njit(cache=True)
def quat_exp(v):
    """Inverse of :func:`quat_log`: the unit quaternion ``(cos|v|, sin|v| v/|v|)``."""
    n = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    out = np.empty(4)
    out[0] = math.cos(n)
    if n < 1e-12:
        out[1] = v[0]
        out[2] = v[1]
        out[3] = v[2]
        return out
    k = math.sin(n) / n
    out[1] = v[0] * k
    out[2] = v[1] * k
    out[3] = v[2] * k
    return out


@njit(cache=True)
def quat_to_rotvec(q):
    """Rotation vector ``θ n`` (rad) of the short rotation."""
    return 2.0 * quat_log(q)


@njit(cache=True)
def rotvec_to_quat(v):
    return quat_exp(0.5 * v)


@njit(cache=True)
def quat_from_euler(roll, pitch, yaw):
    """``q_ned_frd`` from aerospace ZYX Euler angles (yaw, then pitch, then roll), rad."""
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    out = np.empty(4)
    out[0] = cr * cp * cy + sr * sp * sy
    out[1] = sr * cp * cy - cr * sp * sy
    out[2] = cr * sp * cy + sr * cp * sy
    out[3] = cr * cp * sy - sr * sp * cy
    return out


@njit(cache=True)
def euler_from_quat(q):
    """``(roll, pitch, yaw)`` in rad, ZYX, of ``q_ned_frd``; pitch is clamped to ±π/2."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    sp = 2.0 * (w * y - z * x)
    sp = min(1.0, max(-1.0, sp))
    pitch = math.asin(sp)
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    out = np.empty(3)
    out[0] = roll
    out[1] = pitch
    out[2] = yaw
    return out


@njit(cache=True)
def so3_attitude_error(r, r_d):
    """Lee et al. (2010) attitude error ``e_R = ½ vee(R_dᵀR − RᵀR_d)`` (seed 000)."""
    return 0.5 * vee(r_d.T @ r - r.T @ r_d)


@njit(cache=True)
def so3_error_function(r, r_d):
    """Lee et al. (2010) configuration error ``Ψ = ½ tr(I − R_dᵀR)``, in [0, 2]."""
    m = r_d.T @ r
    return 0.5 * (3.0 - m[0, 0] - m[1, 1] - m[2, 2])


@njit(cache=True)
def quat_derivative(q, omega_frd):
    """``q̇ = ½ q ⊗ (0, ω)`` for body rates ``omega_frd`` (rad/s)."""
    w = np.empty(4)
    w[0] = 0.0
    w[1] = omega_frd[0]
    w[2] = omega_frd[1]
    w[3] = omega_frd[2]
    return 0.5 * quat_multiply(q, w)


def quat_to_xyzw(q_wxyz: np.ndarray) -> np.ndarray:
    """Scalar-last copy for scipy's ``Rotation.from_quat``."""
    q = np.asarray(q_wxyz, dtype=float)
    return np.array([q[1], q[2], q[3], q[0]])


def quat_from_xyzw(q_xyzw: np.ndarray) -> np.ndarray:
    """Scalar-first copy of a scipy (scalar-last) quaternion."""
    q = np.asarray(q_xyzw, dtype=float)
    return np.array([q[3], q[0], q[1], q[2]])
