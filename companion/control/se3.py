"""Compiled building blocks of the geometric SE(3) tracking controllers (seed 000, Lee 2010).

Shared by the fixed-parameter geometric controller and the adaptive ones, which differ only
in what multiplies the feed-forward terms.

Notation (NED, e3 down, body FRD, ``R = R_ned_frd``):

- ``A = k_x e_x + k_v e_v + m g e3 − m a_d`` is the desired force direction times its size
  (seed 000: ``R_d e3 = A/‖A‖``, ``f = A · R e3``).
- ``b1c = (cos ψ_d, sin ψ_d, 0)``; ``b3d = A/‖A‖``, ``b2d = b3d × b1c/‖·‖``,
  ``b1d = b2d × b3d`` (Lee, Leok, McClamroch 2010, section IV).
- ``Ω_d = vee(R_dᵀ Ṙ_d)``, ``Ω̇_d = vee(R_dᵀ R̈_d − hat(Ω_d)²)``, with ``Ṙ_d``, ``R̈_d`` from
  ``Ȧ``, ``Ä`` and the yaw rate and acceleration. ``Ȧ`` and ``Ä`` are exact derivatives of
  ``A`` without the acceleration-error terms (see :func:`force_vector_derivatives`): the
  jerk and snap of the reference enter through ``−m j_d`` and ``−m s_d``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from companion.geometry import cross, dot, hat, matvec, matvec_t, vee


# 3×3 products by hand (the vector ones are companion.geometry's dot, matvec, matvec_t): numba
# sends ``@`` on arrays this small to BLAS, whose call costs five times the arithmetic.
@njit(cache=True, inline="always")
def mat_t_mat3(a, b):
    """``aᵀ b``."""
    out = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            out[i, j] = a[0, i] * b[0, j] + a[1, i] * b[1, j] + a[2, i] * b[2, j]
    return out


@njit(cache=True)
def unit_vector_derivatives(a, a_dot, a_ddot):
    """``u = a/‖a‖`` and its first two time derivatives."""
    n = math.sqrt(dot(a, a))
    n_dot = dot(a, a_dot) / n
    n_ddot = (dot(a_dot, a_dot) + dot(a, a_ddot)) / n - dot(a, a_dot) ** 2 / n**3
    u = a / n
    u_dot = a_dot / n - a * n_dot / n**2
    u_ddot = (a_ddot / n - 2.0 * a_dot * n_dot / n**2 - a * n_ddot / n**2
              + 2.0 * a * n_dot**2 / n**3)
    return u, u_dot, u_ddot


@njit(cache=True)
def desired_attitude(a, a_dot, a_ddot, yaw, yaw_rate, yaw_acc):
    """``(R_d, Ω_d, Ω̇_d)`` from the desired force vector and yaw (Lee 2010, sec. IV)."""
    b3, b3_dot, b3_ddot = unit_vector_derivatives(a, a_dot, a_ddot)
    cy, sy = math.cos(yaw), math.sin(yaw)
    b1c = np.array([cy, sy, 0.0])
    b1c_dot = np.array([-sy * yaw_rate, cy * yaw_rate, 0.0])
    b1c_ddot = np.array([-cy * yaw_rate**2 - sy * yaw_acc, -sy * yaw_rate**2 + cy * yaw_acc, 0.0])
    c = cross(b3, b1c)
    c_dot = cross(b3_dot, b1c) + cross(b3, b1c_dot)
    c_ddot = cross(b3_ddot, b1c) + 2.0 * cross(b3_dot, b1c_dot) + cross(b3, b1c_ddot)
    b2, b2_dot, b2_ddot = unit_vector_derivatives(c, c_dot, c_ddot)
    b1 = cross(b2, b3)
    b1_dot = cross(b2_dot, b3) + cross(b2, b3_dot)
    b1_ddot = cross(b2_ddot, b3) + 2.0 * cross(b2_dot, b3_dot) + cross(b2, b3_ddot)
    r_d = np.empty((3, 3))
    r_d_dot = np.empty((3, 3))
    r_d_ddot = np.empty((3, 3))
    for i in range(3):
        r_d[i, 0], r_d[i, 1], r_d[i, 2] = b1[i], b2[i], b3[i]
        r_d_dot[i, 0], r_d_dot[i, 1], r_d_dot[i, 2] = b1_dot[i], b2_dot[i], b3_dot[i]
        r_d_ddot[i, 0], r_d_ddot[i, 1], r_d_ddot[i, 2] = b1_ddot[i], b2_ddot[i], b3_ddot[i]
    omega_d = vee(mat_t_mat3(r_d, r_d_dot))
    h = hat(omega_d)
    omega_d_dot = vee(mat_t_mat3(r_d, r_d_ddot) - mat_t_mat3(h.T.copy(), h))
    return r_d, omega_d, omega_d_dot


MIN_LIFT_FRACTION = 0.1  # A_z >= 0.1 m g: never ask the thrust axis to point down


@njit(cache=True)
def limit_force_vector(a_vec, mass, g, tan_max_tilt):
    """Keep ``A`` pointing up (A_z >= 0.1 m g, e3 down) and within ``max_tilt`` of vertical.

    Lee's law has no such limit: after a large error (an upset, a fall) the position
    feedback can ask for more than gravity downward, and ``R_d e3 = A/‖A‖`` then flips the
    vehicle over. Tilt limiting is what PX4 does too (MPC_TILTMAX_AIR). Returns whether the
    limit was active.
    """
    limited = False
    min_z = MIN_LIFT_FRACTION * mass * g
    if a_vec[2] < min_z:
        a_vec[2] = min_z
        limited = True
    horizontal = math.sqrt(a_vec[0] * a_vec[0] + a_vec[1] * a_vec[1])
    max_horizontal = a_vec[2] * tan_max_tilt
    if horizontal > max_horizontal:
        a_vec[0] *= max_horizontal / horizontal
        a_vec[1] *= max_horizontal / horizontal
        limited = True
    return limited


@njit(cache=True)
def saturated_position_error(e_x, e_v, max_error_m):
    """``σ(e_x) = e_x min(1, p_max/‖e_x‖)`` and its rate ``σ̇``.

    Seed 001's saturated position error: far from the reference the position feedback asks
    for a bounded force, so a vehicle several metres off (after an upset, or a new setpoint)
    approaches at about ``k_x p_max / k_v`` instead of accelerating without bound. Inside
    ``p_max`` it is the identity, and the law is Lee's. Outside,
    ``σ̇ = (p_max/‖e_x‖)(I − u uᵀ) e_v`` with ``u = e_x/‖e_x‖``.
    """
    n = math.sqrt(dot(e_x, e_x))
    if n <= max_error_m:
        return e_x, e_v
    u = e_x / n
    k = max_error_m / n
    return e_x * k, k * (e_v - u * dot(u, e_v))


@njit(cache=True)
def force_vector_derivatives(e_x, e_v, r, j_d, s_d, feedforward, kx, kv, mass, g,
                             tan_max_tilt, max_error_m):
    """``A``, ``Ȧ``, ``Ä``, the thrust ``f = A·R e3`` and whether a limit was active.

    ``feedforward`` is the model term ``m g e3 − m a_d`` (or its adaptive estimate
    ``Y_m θ̂_m``). The derivatives keep what is measured or known:
    ``Ȧ = k_x σ̇(e_x) − m j_d`` and ``Ä = −m s_d``. The terms in the acceleration error
    (``k_v ė_v``, ``k_x ë_x``, ``k_v ë_v``) are dropped: the acceleration is not measured
    cleanly, and predicting it from the model instead biases the equilibrium whenever a force
    is unmodelled (a 2 N wind on seed000-quad settled 0.37 m downwind instead of the
    0.21 m = F/k_x of the PD law, through a spurious Ω_d). At equilibrium e_v = 0, so the
    dropped terms vanish there and the equilibrium is Lee's.

    While :func:`limit_force_vector` is active the derivatives of the unlimited ``A`` mean
    nothing, so ``Ȧ = Ä = 0``: the attitude loop then regulates to the limited ``R_d``.
    """
    b3 = r[:, 2].copy()
    sigma, sigma_dot = saturated_position_error(e_x, e_v, max_error_m)
    a_vec = kx * sigma + kv * e_v + feedforward
    if limit_force_vector(a_vec, mass, g, tan_max_tilt):
        return a_vec, np.zeros(3), np.zeros(3), dot(a_vec, b3), True
    a_dot = kx * sigma_dot - mass * j_d
    a_ddot = -mass * s_d
    position_limited = dot(e_x, e_x) > max_error_m * max_error_m
    return a_vec, a_dot, a_ddot, dot(a_vec, b3), position_limited


@njit(cache=True)
def attitude_errors(r, omega, r_d, omega_d):
    """``e_R = ½ vee(R_dᵀR − RᵀR_d)`` and ``e_Ω = Ω − RᵀR_d Ω_d`` (seed 000)."""
    m = mat_t_mat3(r_d, r)
    e_r = 0.5 * vee(m - m.T)
    e_omega = omega - matvec_t(m, omega_d)
    return e_r, e_omega


@njit(cache=True)
def omega_bar(r, omega, r_d, omega_d, omega_d_dot):
    """``Ω̄ = hat(Ω) RᵀR_d Ω_d − RᵀR_d Ω̇_d``, so that the feed-forward moment is
    ``Ω × JΩ − J Ω̄`` (seed 000, rotational control)."""
    rt_rd = mat_t_mat3(r, r_d)
    return cross(omega, matvec(rt_rd, omega_d)) - matvec(rt_rd, omega_d_dot)
