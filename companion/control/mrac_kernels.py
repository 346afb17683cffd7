"""The compiled kernels of the MRAC controller (:mod:`companion.control.mrac`, whose docstring
derives them): the command filter, the torque, the reference model, the update laws, the
attitude loop's step, the position loop."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from companion.control.se3 import desired_attitude, limit_force_vector
from companion.estimation.actuators import applied_wrench
from companion.geometry import (cross, dot, hat, matvec, matvec_t, quat_conjugate, quat_exp,
                                quat_log, quat_multiply, quat_positive, quat_to_rotmat,
                                rotmat_to_quat)


@njit(cache=True)
def command_filter(q_c, omega_c, q_r, dt, omega0, damping):
    """One step of the second-order attitude command filter: new q_c, ω_c and ω̇_c."""
    err = quat_log(quat_multiply(quat_conjugate(q_r), q_c))  # logv((q̄_r ⊗ q_c)⁺)
    omega_c_dot = -2.0 * omega0 * omega0 * err - 2.0 * damping * omega0 * omega_c
    omega_new = omega_c + dt * omega_c_dot
    q_new = quat_multiply(q_c, quat_exp(0.5 * dt * omega_new))
    return q_new / math.sqrt(dot(q_new, q_new)), omega_new, omega_c_dot


@njit(cache=True)
def mrac_torque(q, omega, q_c, omega_c, omega_c_dot, theta_hat, lambda_hat, tau_d_hat, j_d,
                j_d_inv, theta_d, k_q, k_w, adaptive_on):
    """Baseline and adaptive torque, and the terms the reference model needs."""
    q_e = quat_multiply(quat_conjugate(q_c), q)
    r_e = quat_to_rotmat(q_e)
    omega_c_b = matvec_t(r_e, omega_c)
    omega_c_dot_b = matvec_t(r_e, omega_c_dot)
    log_e = quat_log(quat_positive(q_e))
    omega_bc = omega - omega_c_b
    tau_b = cross(omega, matvec(j_d, omega)) + matvec(j_d, omega_c_dot_b - cross(omega, omega_c_b)
                                               - k_q * log_e - k_w * omega_bc)
    phi = -np.array([omega[1] * omega[2], omega[0] * omega[2], omega[0] * omega[1]])
    if adaptive_on:
        lam_inv = np.linalg.inv(lambda_hat)
        tau_a = (matvec(lam_inv, -matvec(theta_hat - theta_d, phi) - tau_d_hat)
                 - matvec(np.eye(3) - lam_inv @ j_d_inv, tau_b))
        tau_c = tau_b + tau_a
    else:
        tau_c = tau_b
    r_m = omega_c_dot_b - k_q * log_e + k_w * omega_c_b
    return tau_c, phi, omega_c_b, r_m, log_e


@njit(cache=True)
def reference_model_step(omega_m, omega, omega_c_b, r_m, k_w, k_e, dt):
    """``ω̇_m = A_m ω_m + r_m − k_e (ω_m − ω)``, ``A_m = −(k_ω I − [ω_c^B]×)``."""
    a_m = -(k_w * np.eye(3) - hat(omega_c_b))
    return omega_m + dt * (matvec(a_m, omega_m) + r_m - k_e * (omega_m - omega))


@njit(cache=True)
def mrac_adapt(theta_hat, lambda_hat, tau_d_hat, e, phi, tau, dt, g_theta, g_lambda, g_tau,
               sigma, theta_d, lambda_d, projection, lam_lo, lam_hi, tau_d_max):
    """Euler step of laws (32)-(34) with P = I, e-modification and projection."""
    en = math.sqrt(dot(e, e))
    d_tau = -g_tau * (e + sigma * en * tau_d_hat)
    d_theta = -g_theta * (np.outer(e, phi) + sigma * en * (theta_hat - theta_d))
    d_lambda = -g_lambda * (np.outer(e, tau) + sigma * en * (lambda_hat - lambda_d))
    th = theta_hat + dt * d_theta
    lam = lambda_hat + dt * d_lambda
    td = tau_d_hat + dt * d_tau
    if projection:
        th = np.minimum(np.maximum(th, -1.0), 1.0)
        sym = 0.5 * (lam + lam.T)
        w, v = np.linalg.eigh(sym)
        w = np.minimum(np.maximum(w, lam_lo), lam_hi)
        lam = v @ np.diag(w) @ v.T
        td = np.minimum(np.maximum(td, -tau_d_max), tau_d_max)
    return th, lam, td


@njit(cache=True)
def attitude_step(q_c, omega_c, omega_m, theta_hat, lambda_hat, tau_d_hat, last_tau_c, dt, q,
                  omega, q_r, applied, adaptive_on, adapting, saturated, prm, j_d, j_d_inv,
                  theta_d):
    """One step of the attitude loop in one compiled call (:meth:`AttitudeMRAC.step`):
    the new ``(q_c, ω_c, ω_m, Θ̂, Λ̂, τ̂_d)`` and τ_c. ``prm``: :attr:`AttitudeMRAC._prm`."""
    k_q, k_w, k_e = prm[0], prm[1], prm[2]
    q_c, omega_c, omega_c_dot = command_filter(q_c, omega_c, q_r, dt, prm[3], prm[4])
    tau_c, phi, omega_c_b, r_m, _ = mrac_torque(q, omega, q_c, omega_c, omega_c_dot, theta_hat,
                                                lambda_hat, tau_d_hat, j_d, j_d_inv, theta_d,
                                                k_q, k_w, adaptive_on)
    if not adaptive_on:  # e = 0 when adaptation starts
        return q_c, omega_c, omega.copy(), theta_hat, lambda_hat, tau_d_hat, tau_c
    e = omega_m - omega
    theta_new, lambda_new, tau_d_new = theta_hat, lambda_hat, tau_d_hat
    if adapting:
        theta_new, lambda_new, tau_d_new = mrac_adapt(
            theta_hat, lambda_hat, tau_d_hat, e, phi, applied, dt, prm[5], prm[6], prm[7],
            prm[8], theta_d, j_d_inv, prm[9] != 0.0, prm[10], prm[11], prm[12])
    hedge = matvec(lambda_hat, last_tau_c - applied) if saturated else np.zeros(3)
    omega_m = reference_model_step(omega_m, omega, omega_c_b, r_m - hedge, k_w, k_e, dt)
    return q_c, omega_c, omega_m, theta_new, lambda_new, tau_d_new, tau_c


@njit(cache=True)
def inertia_from_lambda(lambda_hat):
    """The inertia diagonal that Λ̂ ≈ J⁻¹ implies (its symmetric part, inverted)."""
    return np.diag(np.linalg.inv(0.5 * (lambda_hat + lambda_hat.T))).copy()


@njit(cache=True)
def position_loop(p, v, q, flat, yaw, m_hat, k_p, k_d, g, tan_max_tilt, f_transient):
    """The position loop (eqs. 37-39): the thrust, the reference attitude ``q_r``, ``R e3``
    and what the mass law reads (``Y_m``, e_x, e_v, whether the tilt limit acted).
    ``f_transient`` (NED, N) is added to the desired force: the observed force the mass
    estimate does not yet explain (:mod:`companion.estimation.force_observer`)."""
    e_x = p - flat[0]
    e_v = v - flat[1]
    y_m = -flat[2].copy()
    y_m[2] += g
    # A = −m̂ u_pd = m̂ (K_p e_x + K_d e_v + g e3 − p̈_d): the desired force, e3 down.
    a_vec = m_hat * (k_p * e_x + k_d * e_v + y_m) + f_transient
    limited = limit_force_vector(a_vec, m_hat, g, tan_max_tilt)
    thrust = math.sqrt(dot(a_vec, a_vec))
    zero = np.zeros(3)
    r_d, _, _ = desired_attitude(a_vec, zero, zero, yaw, 0.0, 0.0)
    return thrust, rotmat_to_quat(r_d), quat_to_rotmat(q)[:, 2].copy(), y_m, e_x, e_v, limited


@njit(cache=True)
def mrac_front(p, v, q, flat, yaw, m_hat, k_p, k_d, g, tan_max_tilt, f_transient, speeds,
               outputs, dt, apply_outputs, k_f, w_min, w_max, tau, b_alloc):
    """The position loop and, over an interval with motor outputs (``apply_outputs``), the
    wrench they applied (:func:`applied_wrench`), in one compiled call; without, the speeds
    held, the thrust as commanded and no moment."""
    thrust, q_r, b3, y_m, e_x, e_v, limited = position_loop(p, v, q, flat, yaw, m_hat, k_p, k_d,
                                                            g, tan_max_tilt, f_transient)
    if apply_outputs:
        speeds, f_applied, m_applied, saturated, _ = applied_wrench(speeds, outputs, dt, k_f,
                                                                    w_min, w_max, tau, b_alloc)
    else:
        f_applied, m_applied, saturated = thrust, np.zeros(0), False
    return thrust, q_r, b3, y_m, e_x, e_v, limited, speeds, f_applied, m_applied, saturated
