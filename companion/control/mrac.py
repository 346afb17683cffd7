"""Quaternion attitude control with indirect MRAC augmentation, and its position loop (seed 003).

Source: seed 003 (003_968d10af3cd988f5.txt; Graesdal, "Adaptive Quaternion Control of a
Quadrotor", MIT 2.152, with its code). NED inertial and body frames, ``q`` body to world.

Command filter (report §VI and code): ``ω̇_c = −2ω₀² logv((q̄_r ⊗ q_c)⁺) − 2Dω₀ ω_c``,
``q̇_c = ½ q_c ⊗ (0, ω_c)`` with ω₀ = 11 rad/s, D = 1; ``ω_c`` in the command frame.

Errors (eqs. 10-11): ``q_e = q̄_c ⊗ q`` (body to command frame), ``ω_bc = ω − ω_c^B`` with
``ω_c^B = R_eᵀ ω_c`` and ``R_e = R(q_e)``.

Baseline (eq. 20, derived again, see departures):
``τ_b = ω × J_D ω + J_D (R_eᵀ ω̇_c − ω × ω_c^B − k_q logv(q_e⁺) − k_ω ω_bc)`` gives
``ω̇_bc = −k_q logv(q_e⁺) − k_ω ω_bc`` when J_D = J.

Reference model (eqs. 23-24): ``ω̇_m = A_m ω_m + r_m − k_e e``, ``e = ω_m − ω``,
``A_m = −(k_ω I − [ω_c^B]×)``, ``r_m = R_eᵀ ω̇_c − k_q logv(q_e⁺) + k_ω ω_c^B``.

Plant parametrisation (eqs. 25-28): ``ω̇ = Θ φ + Λ τ_c + τ_d`` with
``Θ = diag((J_z − J_y)/J_x, (J_x − J_z)/J_y, (J_y − J_x)/J_z)``, ``φ = −[ω_yω_z, ω_xω_z, ω_xω_y]``
(the minus sign the slide's eq. 25 drops), ``Λ = J⁻¹`` and ``τ_d`` an angular-acceleration
disturbance.

Adaptive control (eq. 30): ``τ_a = Λ̂⁻¹[−(Θ̂ − Θ_D)φ − τ̂_d] − (I − Λ̂⁻¹ J_D⁻¹) τ_b``,
``τ_c = τ_b + τ_a``; laws (32-34) with P = I (``A_m + A_mᵀ = −2k_ω I``):
``τ̂̇_d = −γ_τ e``, ``Θ̂̇ = −Γ_Θ e φᵀ``, ``Λ̂̇ = −Γ_Λ e τᵀ`` (full 3×3, as the code).

Position loop (eqs. 37-39): ``u_pos = −K_pos (x − x_d) + p̈_d``, ``u_pd = u_pos − g``; the
thrust is ``F_c = m̂ ‖u_pd‖`` along ``u_pd`` and the reference attitude turns −e3 onto it with
the reference yaw. ``K_pos`` is the LQR gain of the double integrator (:func:`lqr_position_gains`;
Q = diag(10, 1), R = 1 gives the seed's 3.16 and 2.71).

Departures, and the seed's future work done here:

- The sign of the ``ω × ω_c^B`` term: with ``ω_c^B = R_eᵀ ω_c`` and ``Ṙ_e = R_e hat(ω_bc)``,
  ``d/dt ω_c^B = R_eᵀ ω̇_c − ω × ω_c^B``, so exact linearisation needs ``−ω × ω_c^B`` in τ_b
  (the seed and its code write +) and ``A_m = −(k_ω I − [ω_c^B]×)`` (the seed: +). Both are
  stable; only this one gives the error dynamics of eq. 22 exactly (tested).
- The reference attitude uses the absolute frame (−e3 onto u_pd, then the yaw), not the
  code's rotation relative to the current thrust axis (a bug the seed notes record).
- Projection (on by default): Θ̂ entries in [−1, 1] (the triangle inequality bounds the true
  ones); Λ̂ onto symmetric matrices with eigenvalues in [1/J_max, 1/J_min] (Frobenius
  projection: symmetrise, clip eigenvalues); τ̂_d in a box. It keeps Λ̂ invertible, which
  eq. 30 needs. e-modification (``e_modification`` = σ > 0) adds ``−σ‖e‖(x̂ − x_D)`` to each
  law, leaking toward the nominal values rather than zero (Λ̂ = 0 would be singular).
- Input prioritisation under saturation is the mixer's (roll/pitch, then thrust, yaw last).
  While a motor output saturates the reference model is hedged by the moment the rotors
  could not give (pseudo-control hedging): with a 3.5× inertia belief the baseline asks for
  up to 40 times the 2.75 N m the rotors have, and unhedged the estimates wound up to their
  bounds within 10 s of the payload test (43° RMS attitude error).
- Γ_Θ = Γ_Λ = 50 by default instead of the seed's 2: with saturation this frequent, Λ̂
  learns only during the manoeuvres, and at Γ = 2 it had moved 10 % of the way to J⁻¹ after
  20 s (payload attitude test: 3.2° RMS with Γ = 2, 2.2° with 50, against 2.3° for the
  baseline that knows the payload).
- The Λ̂ law uses the moment actually applied, rebuilt from the motor outputs through the
  belief's thrust curve, lag and mixer, not the unsaturated command (the seed's code).
- Adaptive mass (the seed's future work): seed 000's ICL translational law
  (:class:`~companion.estimation.mass.MassICL`) supplies m̂ for the position loop.
- Adaptation (the attitude laws and the mass law) starts at ``adapt_from_s`` (the seed
  switches it on mid-flight); before that the reference model is reset to the plant (e = 0)
  and τ_c = τ_b.
- Discrete time: forward Euler at the measured Δt for the filter's rate, the reference model
  and the laws (the seed's code does the same at 1 ms); q_c is advanced by the exact
  exponential.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg
from numba import njit

from companion.control.base import Controller, valid_interval
from companion.control.se3 import desired_attitude, limit_force_vector
from companion.estimation.actuators import MotorOutputModel, applied_wrench
from companion.estimation.history import HistoryConfig
from companion.estimation.mass import MassEstimate, MassICL
from companion.geometry import (cross, hat, quat_conjugate, quat_exp, quat_log, quat_multiply,
                                quat_positive, quat_to_rotmat, rotmat_to_quat)
from companion.types import GRAVITY_M_S2, Airframe, Command, Estimates, Reference, VehicleState



def lqr_position_gains(q_position: float = 10.0, q_velocity: float = 1.0,
                       r: float = 1.0) -> tuple[float, float]:
    """Per-axis LQR gains of ``ë = u`` for cost ``∫ q_p e² + q_v ė² + r u²`` (scipy's CARE)."""
    a = np.array([[0.0, 1.0], [0.0, 0.0]])
    b = np.array([[0.0], [1.0]])
    p = scipy.linalg.solve_continuous_are(a, b, np.diag([q_position, q_velocity]), np.array([[r]]))
    k = (b.T @ p) / r
    return float(k[0, 0]), float(k[0, 1])


@dataclass(frozen=True)
class MracGains:
    k_q: float = 60.0
    k_w: float = 10.0
    k_e: float = 25.0
    gamma_theta: float = 50.0  # the seed: 2 (see departures)
    gamma_lambda: float = 50.0
    gamma_tau: float = 350.0
    filter_omega0: float = 11.0
    filter_damping: float = 1.0
    e_modification: float = 0.0  # σ; 0 = off
    projection: bool = True
    tau_d_max: float = 50.0  # rad/s², box on the disturbance estimate
    adapt_from_s: float = 0.0


@dataclass(frozen=True)
class AttitudeState:
    """Command filter, reference model and estimates of the attitude loop."""

    q_c: np.ndarray
    omega_c: np.ndarray  # command frame
    omega_m: np.ndarray
    theta_hat: np.ndarray  # 3×3
    lambda_hat: np.ndarray  # 3×3
    tau_d_hat: np.ndarray
    last_tau_c: np.ndarray  # the moment commanded at the previous sample


@njit(cache=True)
def command_filter(q_c, omega_c, q_r, dt, omega0, damping):
    """One step of the second-order attitude command filter: new q_c, ω_c and ω̇_c."""
    err = quat_log(quat_multiply(quat_conjugate(q_r), q_c))  # logv((q̄_r ⊗ q_c)⁺)
    omega_c_dot = -2.0 * omega0 * omega0 * err - 2.0 * damping * omega0 * omega_c
    omega_new = omega_c + dt * omega_c_dot
    q_new = quat_multiply(q_c, quat_exp(0.5 * dt * omega_new))
    return q_new / math.sqrt(q_new @ q_new), omega_new, omega_c_dot


@njit(cache=True)
def mrac_torque(q, omega, q_c, omega_c, omega_c_dot, theta_hat, lambda_hat, tau_d_hat, j_d,
                j_d_inv, theta_d, k_q, k_w, adaptive_on):
    """Baseline and adaptive torque, and the terms the reference model needs."""
    q_e = quat_multiply(quat_conjugate(q_c), q)
    r_e = quat_to_rotmat(q_e)
    omega_c_b = r_e.T @ omega_c
    omega_c_dot_b = r_e.T @ omega_c_dot
    log_e = quat_log(quat_positive(q_e))
    omega_bc = omega - omega_c_b
    tau_b = cross(omega, j_d @ omega) + j_d @ (omega_c_dot_b - cross(omega, omega_c_b)
                                               - k_q * log_e - k_w * omega_bc)
    phi = -np.array([omega[1] * omega[2], omega[0] * omega[2], omega[0] * omega[1]])
    if adaptive_on:
        lam_inv = np.linalg.inv(lambda_hat)
        tau_a = (lam_inv @ (-(theta_hat - theta_d) @ phi - tau_d_hat)
                 - (np.eye(3) - lam_inv @ j_d_inv) @ tau_b)
        tau_c = tau_b + tau_a
    else:
        tau_c = tau_b
    r_m = omega_c_dot_b - k_q * log_e + k_w * omega_c_b
    return tau_c, phi, omega_c_b, r_m, log_e


@njit(cache=True)
def reference_model_step(omega_m, omega, omega_c_b, r_m, k_w, k_e, dt):
    """``ω̇_m = A_m ω_m + r_m − k_e (ω_m − ω)``, ``A_m = −(k_ω I − [ω_c^B]×)``."""
    a_m = -(k_w * np.eye(3) - hat(omega_c_b))
    return omega_m + dt * (a_m @ omega_m + r_m - k_e * (omega_m - omega))


@njit(cache=True)
def mrac_adapt(theta_hat, lambda_hat, tau_d_hat, e, phi, tau, dt, g_theta, g_lambda, g_tau,
               sigma, theta_d, lambda_d, projection, lam_lo, lam_hi, tau_d_max):
    """Euler step of laws (32)-(34) with P = I, e-modification and projection."""
    en = math.sqrt(e @ e)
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
    hedge = lambda_hat @ (last_tau_c - applied) if saturated else np.zeros(3)
    omega_m = reference_model_step(omega_m, omega, omega_c_b, r_m - hedge, k_w, k_e, dt)
    return q_c, omega_c, omega_m, theta_new, lambda_new, tau_d_new, tau_c


@njit(cache=True)
def inertia_from_lambda(lambda_hat):
    """The inertia diagonal that Λ̂ ≈ J⁻¹ implies (its symmetric part, inverted)."""
    return np.diag(np.linalg.inv(0.5 * (lambda_hat + lambda_hat.T))).copy()


@njit(cache=True)
def position_loop(p, v, q, flat, yaw, m_hat, k_p, k_d, g, tan_max_tilt):
    """The position loop (eqs. 37-39): the thrust, the reference attitude ``q_r``, ``R e3``
    and what the mass law reads (``Y_m``, e_x, e_v, whether the tilt limit acted)."""
    e_x = p - flat[0]
    e_v = v - flat[1]
    y_m = -flat[2].copy()
    y_m[2] += g
    # A = −m̂ u_pd = m̂ (K_p e_x + K_d e_v + g e3 − p̈_d): the desired force, e3 down.
    a_vec = m_hat * (k_p * e_x + k_d * e_v + y_m)
    limited = limit_force_vector(a_vec, m_hat, g, tan_max_tilt)
    thrust = math.sqrt(a_vec @ a_vec)
    zero = np.zeros(3)
    r_d, _, _ = desired_attitude(a_vec, zero, zero, yaw, 0.0, 0.0)
    return thrust, rotmat_to_quat(r_d), quat_to_rotmat(q)[:, 2].copy(), y_m, e_x, e_v, limited


@njit(cache=True)
def mrac_front(p, v, q, flat, yaw, m_hat, k_p, k_d, g, tan_max_tilt, speeds, outputs, dt,
               apply_outputs, k_f, w_min, w_max, tau, b_alloc):
    """The position loop and, over an interval with motor outputs (``apply_outputs``), the
    wrench they applied (:func:`applied_wrench`), in one compiled call; without, the speeds
    held, the thrust as commanded and no moment."""
    thrust, q_r, b3, y_m, e_x, e_v, limited = position_loop(p, v, q, flat, yaw, m_hat, k_p, k_d,
                                                            g, tan_max_tilt)
    if apply_outputs:
        speeds, f_applied, m_applied, saturated = applied_wrench(speeds, outputs, dt, k_f,
                                                                 w_min, w_max, tau, b_alloc)
    else:
        f_applied, m_applied, saturated = thrust, np.zeros(0), False
    return thrust, q_r, b3, y_m, e_x, e_v, limited, speeds, f_applied, m_applied, saturated


def gyroscopic_coefficients(inertia_diag: np.ndarray) -> np.ndarray:
    """Θ = diag((J_z − J_y)/J_x, (J_x − J_z)/J_y, (J_y − J_x)/J_z)."""
    jx, jy, jz = inertia_diag
    return np.diag([(jz - jy) / jx, (jx - jz) / jy, (jy - jx) / jz])


class AttitudeMRAC:
    """The attitude loop alone: reference attitude in, body moment out."""

    def __init__(self, belief: Airframe, gains: MracGains, inertia_bounds: tuple) -> None:
        self.gains = gains
        j_d = np.diag(belief.inertia_diagonal)
        self.j_d = j_d
        self.j_d_inv = np.linalg.inv(j_d)
        self.theta_d = gyroscopic_coefficients(belief.inertia_diagonal)
        j_lo, j_hi = inertia_bounds
        self.lam_lo, self.lam_hi = 1.0 / float(np.max(j_hi)), 1.0 / float(np.min(j_lo))
        g = gains
        self._prm = np.array([g.k_q, g.k_w, g.k_e, g.filter_omega0, g.filter_damping,
                              g.gamma_theta, g.gamma_lambda, g.gamma_tau, g.e_modification,
                              1.0 if g.projection else 0.0, self.lam_lo, self.lam_hi,
                              g.tau_d_max])

    def initial(self, q: np.ndarray, omega: np.ndarray) -> AttitudeState:
        return AttitudeState(np.array(q, dtype=float), np.zeros(3), np.array(omega, dtype=float),
                             self.theta_d.copy(), self.j_d_inv.copy(), np.zeros(3), np.zeros(3))

    def step(self, s: AttitudeState, t_s: float, dt: float, q: np.ndarray, omega: np.ndarray,
             q_r: np.ndarray, applied_moment: np.ndarray | None, adapting: bool,
             saturated: bool = False) -> tuple[AttitudeState, np.ndarray]:
        """Advance the filter, model and laws by ``dt``; return the new state and τ_c.

        ``applied_moment`` is the mean moment the rotors produced over the last interval (from
        the motor outputs) and ``saturated`` whether an output sat at a limit. While saturated
        the reference model is hedged by the moment the rotors could not give,
        ``Λ̂(τ_c,prev − τ_applied)`` (pseudo-control hedging, Johnson & Calise 2003), and the
        Λ̂ law sees the applied moment: otherwise the model runs ahead of a plant that cannot
        follow and the estimates wind up.
        """
        applied = s.last_tau_c if applied_moment is None else applied_moment
        *new, tau_c = attitude_step(s.q_c, s.omega_c, s.omega_m, s.theta_hat, s.lambda_hat,
                                    s.tau_d_hat, s.last_tau_c, dt, q, omega, q_r, applied,
                                    t_s >= self.gains.adapt_from_s, adapting, saturated,
                                    self._prm, self.j_d, self.j_d_inv, self.theta_d)
        return AttitudeState(*new, tau_c), tau_c

    def inertia_estimate(self, s: AttitudeState) -> np.ndarray:
        return inertia_from_lambda(s.lambda_hat)


@dataclass(frozen=True)
class MracState:
    attitude: AttitudeState | None
    mass: MassEstimate
    rotor_speeds_rad_s: np.ndarray
    t_prev_s: float


class MracController(Controller):
    """Seed 003: LQR position loop with ICL mass, quaternion attitude loop with MRAC."""

    kind = "mrac"

    def __init__(self, belief: Airframe, gains: MracGains | None = None,
                 position_gains: tuple[float, float] | None = None,
                 mass_law: tuple[float, float, float] = (0.1, 0.1, 0.05),
                 history: HistoryConfig | None = None, mass_bounds: tuple | None = None,
                 inertia_bounds: tuple | None = None,
                 max_tilt_rad: float = math.radians(60.0)) -> None:
        super().__init__(belief)
        self.gains = gains or MracGains()
        self.k_p, self.k_d = position_gains or lqr_position_gains()
        j = belief.inertia_diagonal
        self.attitude = AttitudeMRAC(belief, self.gains, inertia_bounds or (0.2 * j, 5.0 * j))
        gamma_m, c1, k_cl_m = mass_law
        self.history = history or HistoryConfig()
        self._mass = MassICL(gamma_m, c1, k_cl_m, mass_bounds or
                             (0.25 * belief.mass_kg, 4.0 * belief.mass_kg), self.history,
                             GRAVITY_M_S2)
        self._motors = MotorOutputModel(belief)
        self._tan_max_tilt = math.tan(max_tilt_rad)
        hover = belief.mass_kg * GRAVITY_M_S2 / belief.rotor_count
        self.state = MracState(None, self._mass.initial(belief.mass_kg),
                               np.full(belief.rotor_count, math.sqrt(hover / belief.motor.k_f_n_s2)),
                               math.nan)

    def estimates(self) -> Estimates:
        s = self.state
        inertia = (self.belief.inertia_diagonal if s.attitude is None
                   else self.attitude.inertia_estimate(s.attitude))
        return Estimates(mass_kg=s.mass.mass_kg, inertia_kg_m2=inertia,
                         excitation_mass=s.mass.excitation)

    def estimate_vector(self) -> np.ndarray:
        s = self.state
        out = _NO_ESTIMATE.copy()
        out[0] = s.mass.mass_kg
        out[1:4] = (self.belief.inertia_diagonal if s.attitude is None
                    else inertia_from_lambda(s.attitude.lambda_hat))
        return out

    def update(self, t_s: float, state: VehicleState, reference: Reference) -> Command:
        s = self.state
        dt = t_s - s.t_prev_s
        interval_ok = valid_interval(dt)
        outputs = state.motor_outputs
        mo = self._motors
        (thrust, q_r, b3, y_m, e_x, e_v, limited, speeds, f_applied, m_applied,
         saturated) = mrac_front(state.p_ned_m, state.v_ned_m_s, state.q_ned_frd,
                                 reference.flat_ned, reference.yaw_rad, s.mass.mass_kg, self.k_p,
                                 self.k_d, GRAVITY_M_S2, self._tan_max_tilt,
                                 s.rotor_speeds_rad_s, _NO_OUTPUTS if outputs is None else outputs,
                                 dt, interval_ok and outputs is not None, mo.k_f, mo.w_min,
                                 mo.w_max, mo.tau, mo.b)
        if m_applied.shape[0] == 0:
            m_applied = None  # nothing reported: the attitude loop takes its own last command
        adapting = interval_ok and not state.landed
        att = s.attitude or self.attitude.initial(q_r, state.omega_frd_rad_s)
        step_dt = dt if interval_ok else 0.0
        att, moment = self.attitude.step(att, t_s, step_dt, state.q_ned_frd,
                                         state.omega_frd_rad_s, q_r, m_applied, adapting,
                                         saturated)
        if adapting and t_s >= self.gains.adapt_from_s:
            mass, _ = self._mass.step(s.mass, dt, t_s, state.v_ned_m_s, b3, f_applied, y_m,
                                      e_x, e_v, not (saturated or limited))
        else:
            mass = self._mass.hold(s.mass, state.v_ned_m_s, b3)
        self.state = MracState(att, mass, speeds, t_s)
        return Command(thrust_n=thrust, moment_frd_nm=moment, q_sp_ned_frd=q_r)


_NO_ESTIMATE = np.full(9, np.nan)  # Controller.estimate_vector's layout, nothing known
_NO_OUTPUTS = np.zeros(0)
