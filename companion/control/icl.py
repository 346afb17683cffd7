"""Adaptive geometric control with integral concurrent learning (ICL) of mass and inertia.

Source: seed 000 (000_20be0519f5f64a73.txt, "Controller Design" and "Estimator of the
Angular Velocity"; clean equations in shared/reference/seed-notes.md). NED, body FRD,
``m v̇ = m g e3 − f R e3``, ``J Ω̇ + Ω × JΩ = M``, ``θ_m = m``, ``θ_J = [J_xx, J_yy, J_zz]``,
``θ̃ = θ − θ̂``.

Control (seed, "Translational/Rotational Controller"):

    f = (k_x e_x + k_v e_v + Y_m θ̂_m) · R e3,        Y_m = [−ẍ_d1, −ẍ_d2, g − ẍ_d3]ᵀ
    M = −k_R e_R − k_Ω e_Ω − Y_J θ̂_J

``Y_J`` is derived so that ``Y_J θ_J = J Ω̄ − Ω × JΩ`` for diagonal J, with
``Ω̄ = hat(Ω) RᵀR_d Ω_d − RᵀR_d Ω̇_d``; then with ``θ̂_J = θ_J`` the moment is exactly Lee's
``−k_R e_R − k_Ω e_Ω + Ω × JΩ − J Ω̄`` (the geometric controller):

    Y_J = [[Ω̄₁,  Ω₂Ω₃, −Ω₂Ω₃],
           [−Ω₁Ω₃, Ω̄₂,  Ω₁Ω₃],
           [Ω₁Ω₂, −Ω₁Ω₂, Ω̄₃ ]]        (Ω × JΩ)₁ = Ω₂Ω₃ (J_zz − J_yy), and cyclically.

Update laws (seed; the gradient sign follows from V̇ with ``m ė_v = −k_x e_x − k_v e_v + Y_m θ̃_m``
and ``J ė_Ω = −k_R e_R − k_Ω e_Ω + Y_J θ̃_J``, the seed's closed-loop error systems):

    θ̂̇_m = Γ_m Y_mᵀ (e_v + c₁ e_x) + k_cl,m Γ_m Σ_j y_m,jᵀ (F_j − y_m,j θ̂_m)
    θ̂̇_J = Γ_J Y_Jᵀ (e_Ω + c₂ e_R) + k_cl,J Γ_J Σ_j y_J,jᵀ (M̄_j − y_J,j θ̂_J)

Integrated regressors over a window [t − ΔT, t] (no accelerations needed):

    y_m = g ΔT e3 − Δv,   F = ∫ f R e3 dτ                      (f R e3 = m (g e3 − v̇))
    y_J = [[ΔΩ₁, −∫Ω₂Ω₃, ∫Ω₂Ω₃], [∫Ω₁Ω₃, ΔΩ₂, −∫Ω₁Ω₃], [−∫Ω₁Ω₂, ∫Ω₁Ω₂, ΔΩ₃]],  M̄ = ∫ M dτ

(``y_J`` integrates ``Y_J^cl``, whose product terms have the opposite signs of ``Y_J``'s.)

Discrete-time choices, and where this departs from the seed:

- ``f`` and ``M`` in the regressors are the ones actually applied, rebuilt from the motor
  outputs the autopilot reports through the belief's thrust curve, lag and allocation
  (:mod:`companion.estimation.actuators`); the firmware used its own command, one step
  misaligned with Δv. Without reported outputs the last command goes through the belief's
  mixer and the same lag model (torque mode); in rate mode the moment is the autopilot's,
  so the inertia regression holds and the mass learns from the thrust sent.
  ``Estimates.wrench_source`` says which (reported, commanded, none).
- Integrals are trapezoidal over each control interval (``R e3`` and the rate products at
  both ends; the applied wrench is the exact mean over the interval); Δv and ΔΩ are exact.
- Each interval's increments (both sides of both regressions) pass through the same
  first-order low-pass filter (``history.regressor_filter_s``; every default of the windows
  is in :class:`~companion.estimation.history.HistoryConfig`) before they are summed into
  windows. A linear time-invariant filter applied to every term keeps
  ``Σ F(M̄ dt) = J Σ F(ΔΩ) + Σ F(∫Ω×JΩ)`` exact, while the differenced gyro noise in ΔΩ, which
  is almost all high-frequency, drops about 25-fold in variance: the errors-in-variables bias
  that drove the seed's inertia estimate 75 % low goes with it.
- Windows last ``history.window_s`` (several control periods, not one sample): the gyro noise in ΔΩ is
  that of two samples whatever the window's length while the signal grows with it, which
  removes most of the errors-in-variables bias that made the seed's inertia estimate
  converge 75 % low. The stacks are selected, aged and kept free of outlier windows, each
  on its own residuals; a change of vehicle is detected on the mass's windows and restarts
  both (:mod:`companion.estimation.history`); ``selection: fifo`` with ``window_s`` = one control
  period and ``size: 10`` is the firmware's.
- θ̂ is integrated by forward Euler at the measured Δt (as the firmware), then projected onto
  the configured bounds and the inertia triangle inequalities
  (:mod:`companion.estimation.projection`).
- An interval whose motor outputs were partly lost on the link
  (``VehicleState.motor_outputs_complete`` false) is left out of the inertia's window (it
  contributes nothing to either side, which keeps the window exact; see
  :mod:`companion.estimation.icl`); the rotors' lag model still runs on the best guess.
- Adaptation freezes while landed, on the first sample and whenever Δt is outside
  [0.5, 40] ms (duplicate or stale samples; the window then restarts); the gradient terms also
  freeze while a motor output is at its limit or the controller's own tilt/position limits
  act, because the tracking error then says nothing about the parameters.
- The seed's angular-velocity observer is optional (on by default when the scenario has gyro
  noise); its estimate replaces the gyro in the control law. The regressors keep the
  (filtered) gyro: the observer's output follows its model with the current Ĵ, and fed to
  the regressors it pulls the estimate toward Ĵ (+6.6 % on J_yy, −6.5 % on J_zz in a
  noise-free seed-000 run).
- ``variant="adaptive"`` is the same controller with ``k_cl = 0`` (gradient terms only), the
  seed's comparison case.
- ``adaptation.model: extended`` (the default) goes beyond the seed's vehicle, because a
  payload is rarely on the centre of mass. (1) Full inertia: ``θ_J`` holds the products
  ``J_xy, J_xz, J_yz`` too (an off-centre payload creates them; with yaw motion a 2 %
  product biased J_xx by 10 %), with ``Y_J`` and ``y_J`` extended to match (derived in
  :func:`rotational_regressor` and :func:`rotational_increments`, checked against the rigid
  body numerically). (2) The centre-of-mass offset ``c = (c_x, c_y)`` from the belief's:
  about the centre of mass the rotors give ``M + f (c × e3)``, so the regression gains two
  columns ``[[0, −∫f], [∫f, 0], [0, 0]]``, ``ĉ`` is the stack's least-squares value given
  ``θ̂_J``, and the commanded moment has ``f (ĉ × e3)`` taken off (the law's moment is about
  the centre of mass; the rotors are allocated about the belief's). The vertical offset
  gives no moment with the thrust along the body axis and is not observable here. (3) The
  inertia's ICL term is normalised, ``rate_j (S̄ + δI)⁻¹ r`` with ``S̄`` the Schur complement
  of the offset (:func:`adapt_rotational`): the same convergence rate on a 30 g and a 25 kg
  vehicle, and after a restart from two windows. ``model: seed`` is the law as published
  (diagonal inertia, no offset, ``Γ_J k_cl``): the Lyapunov test runs it.
- In rate mode (``moment_applied`` False: the autopilot's rate loop makes the moment, not
  ``M`` above) the inertia law's gradient term ``Γ_J Y_Jᵀ(e_Ω + c₂ e_R)`` is off, since its
  derivation assumes ``M`` is applied; the ICL term alone learns θ_J from the moments rebuilt
  from the reported motor outputs. The mass law is unchanged (the thrust is flown as sent).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from companion.allocation import Mixer
from companion.control.base import Controller, valid_interval
from companion.control.geometric import (DEFAULT_MAX_POSITION_ERROR_M, DEFAULT_MAX_TILT_RAD,
                                         SEED000_INERTIA_KG_M2, SEED000_MASS_KG,
                                         GeometricGains)
from companion.control.se3 import (attitude_errors, desired_attitude, force_vector_derivatives,
                                   omega_bar)
from companion.estimation.actuators import MotorOutputModel
from companion.estimation.angular_velocity import observe_rates
from companion.estimation.history import HistoryConfig
from companion.estimation.icl import RegressionWindow
from companion.estimation.mass import MassEstimate, MassICL, disturbance_force
from companion.estimation.projection import project_inertia
from companion.geometry import quat_to_rotmat, rotmat_to_quat
from companion.types import GRAVITY_M_S2, Airframe, Command, Estimates, Reference, VehicleState



MODELS = ("extended", "seed")


@dataclass(frozen=True)
class AdaptationGains:
    gamma_m: float = 0.1  # seed 000 firmware
    gamma_j: np.ndarray = dataclasses.field(default_factory=lambda: np.full(3, 0.02))
    c1: float = 0.1  # seed 000 firmware
    c2: float = 0.1
    k_cl_m: float = 0.05
    k_cl_j: np.ndarray = dataclasses.field(default_factory=lambda: np.full(3, 1000.0))
    # extended: full inertia and centre-of-mass offset, inertia ICL at rate_j; seed: the
    # published law (diagonal inertia, no offset, ICL gain k_cl_j Γ_J).
    model: str = "extended"
    rate_j: float = 2.0  # 1/s: approach to the stack's least-squares inertia (extended)
    disturbance: bool = True  # extended: estimate and compensate drag and steady wind force

    def __post_init__(self) -> None:
        if self.model not in MODELS:
            raise ValueError(f"adaptation model must be one of {', '.join(MODELS)}")

    @classmethod
    def scaled_for(cls, belief: Airframe) -> "AdaptationGains":
        """The defaults, with the adaptation gains Γ_m, Γ_J in proportion to the belief's mass
        and inertia (the seed's values at its 1.16 kg): the estimates then move at the same
        relative rate, gradient and ICL terms alike, on a 30 g or a 25 kg vehicle."""
        d = cls()
        return dataclasses.replace(
            d, gamma_m=d.gamma_m * belief.mass_kg / SEED000_MASS_KG,
            gamma_j=d.gamma_j * belief.inertia_diagonal / SEED000_INERTIA_KG_M2)


@dataclass(frozen=True)
class Bounds:
    mass_kg: tuple[float, float]
    inertia_min_kg_m2: np.ndarray
    inertia_max_kg_m2: np.ndarray
    com_offset_max_m: float = math.inf  # |c_x|, |c_y| from the belief's centre of mass
    damping_max_nm_s: np.ndarray = dataclasses.field(
        default_factory=lambda: np.full(3, np.inf))  # aerodynamic rate damping, per axis

    @classmethod
    def around(cls, belief: Airframe) -> "Bounds":
        """Default bounds: a quarter to four times the belief's mass, a fifth to five times
        its inertia, wide enough for any payload a multirotor can lift, a centre of mass
        within half an arm of the belief's (beyond that the rotors cannot hold it level) and
        a rate damping up to DAMPING_MAX_PER_S times the inertia."""
        j = belief.inertia_diagonal
        return cls((0.25 * belief.mass_kg, 4.0 * belief.mass_kg), 0.2 * j, 5.0 * j,
                   0.5 * belief.arm_length_m, DAMPING_MAX_PER_S * j)


@dataclass(frozen=True)
class ICLState:
    """Everything the controller remembers; replaced (never mutated) by each update."""

    mass: MassEstimate
    theta_j: np.ndarray  # [J_xx, J_yy, J_zz, J_xy, J_xz, J_yz], kg m², FRD
    theta_nu: np.ndarray  # [c_x, c_y] offset from the belief's CoM (m, FRD), [q] rate damping (N m s)
    inertia: RegressionWindow  # of θ_rot = [θ_J, ν] (the seed's model: J's diagonal only)
    rotor_speeds_rad_s: np.ndarray
    omega_hat_frd_rad_s: np.ndarray
    t_prev_s: float  # NaN before the first sample
    omega_prev_frd_rad_s: np.ndarray  # the gyro rate at the previous sample
    quadratics_prev: np.ndarray  # rate_quadratics at the previous sample
    last_moment_frd_nm: np.ndarray
    last_thrust_n: float

    @property
    def theta_m(self) -> float:
        return self.mass.mass_kg


@dataclass(frozen=True)
class Diagnostics:
    """The errors of the last update (for logs and the Lyapunov check)."""

    e_x: np.ndarray
    e_v: np.ndarray
    e_r: np.ndarray
    e_omega: np.ndarray
    psi: float
    adapting: bool


N_J = 6  # θ_J = [J_xx, J_yy, J_zz, J_xy, J_xz, J_yz] (FRD, about the centre of mass)
N_NU = 5  # ν = [c_x, c_y, q_x, q_y, q_z]: centre-of-mass offset, aerodynamic rate damping
N_ROT = N_J + N_NU  # θ_rot = [θ_J, ν]
DAMPING_MAX_PER_S = 20.0  # q_i <= 20 J_ii (1/s): no damping time constant below 50 ms
PRODUCT_FRACTION_MAX = 0.3  # |J_ij| <= 0.3 √(J_ii J_jj): keeps Ĵ positive definite
# The inertia believed to within this fraction (1σ) before any data: the ridge of the
# normalised ICL term (HistoryStack.partial_fit), so that what the stack knows no better
# than its noise does not move the estimate.
INERTIA_PRIOR_FRACTION = 0.5


@njit(cache=True)
def inertia_from_parameters(theta_j):
    """The symmetric inertia matrix of ``θ_J`` (six values)."""
    j = np.empty((3, 3))
    j[0, 0], j[1, 1], j[2, 2] = theta_j[0], theta_j[1], theta_j[2]
    j[0, 1] = j[1, 0] = theta_j[3]
    j[0, 2] = j[2, 0] = theta_j[4]
    j[1, 2] = j[2, 1] = theta_j[5]
    return j


@njit(cache=True)
def rate_quadratics(w):
    """``(Ω₂Ω₃, Ω₁Ω₃, Ω₁Ω₂, Ω₁², Ω₂², Ω₃²)``: what ``Ω × JΩ`` is linear in."""
    out = np.empty(6)
    out[0], out[1], out[2] = w[1] * w[2], w[0] * w[2], w[0] * w[1]
    out[3], out[4], out[5] = w[0] * w[0], w[1] * w[1], w[2] * w[2]
    return out


@njit(cache=True)
def rotational_regressor(omega, omega_bar_vec):
    """``Y_J`` (3×6) with ``Y_J θ_J = J Ω̄ − Ω × JΩ`` for the symmetric ``J`` of ``θ_J``."""
    y = np.empty((3, N_J))
    w1, w2, w3 = omega[0], omega[1], omega[2]
    b1, b2, b3 = omega_bar_vec[0], omega_bar_vec[1], omega_bar_vec[2]
    y[0, 0], y[0, 1], y[0, 2] = b1, w2 * w3, -w2 * w3
    y[0, 3], y[0, 4], y[0, 5] = b2 + w1 * w3, b3 - w1 * w2, w3 * w3 - w2 * w2
    y[1, 0], y[1, 1], y[1, 2] = -w1 * w3, b2, w1 * w3
    y[1, 3], y[1, 4], y[1, 5] = b1 - w2 * w3, w1 * w1 - w3 * w3, b3 + w1 * w2
    y[2, 0], y[2, 1], y[2, 2] = w1 * w2, -w1 * w2, b3
    y[2, 3], y[2, 4], y[2, 5] = w2 * w2 - w1 * w1, b1 + w2 * w3, b2 - w1 * w3
    return y


@njit(cache=True)
def rotational_increments(dt, w_prev, w, quad_prev, quad, m_mean, f_mean):
    """``[y_rot (3×11 row-major), M̄ (3)]`` over one interval: ``y_rot θ_rot = ∫ M``.

    ``∫(JΩ̇ + Ω × JΩ) = ∫ M_c`` about the centre of mass, and ``M_c = M + f (c × e3) −
    diag(q) Ω`` with ``M`` the applied moment (about the belief's centre of mass, rebuilt
    from the motor outputs) and ``q`` the rotors' aerodynamic rate damping (rotor drag on
    the rotors' own motion for yaw, axial inflow for roll and pitch: both linear in Ω at a
    given rotor speed). So the offset's columns are ``[[0, −∫f], [∫f, 0], [0, 0]]`` and the
    damping's ``diag(∫Ω)``. ΔΩ is exact, the rate quadratics and ∫Ω trapezoidal, ``∫ M``
    and ``∫ f`` the exact mean applied moment and thrust times ``dt``.
    """
    out = np.empty(3 * N_ROT + 3)
    iq = 0.5 * (quad_prev + quad) * dt  # ∫Ω₂Ω₃, ∫Ω₁Ω₃, ∫Ω₁Ω₂, ∫Ω₁², ∫Ω₂², ∫Ω₃²
    d1, d2, d3 = w[0] - w_prev[0], w[1] - w_prev[1], w[2] - w_prev[2]
    fi = f_mean * dt
    i1, i2, i3 = (0.5 * (w_prev[0] + w[0]) * dt, 0.5 * (w_prev[1] + w[1]) * dt,
                  0.5 * (w_prev[2] + w[2]) * dt)
    row = (d1, -iq[0], iq[0], d2 - iq[1], d3 + iq[2], iq[4] - iq[5], 0.0, -fi, i1, 0.0, 0.0,
           iq[1], d2, -iq[1], d1 + iq[0], iq[5] - iq[3], d3 - iq[2], fi, 0.0, 0.0, i2, 0.0,
           -iq[2], iq[2], d3, iq[3] - iq[4], d1 - iq[0], d2 + iq[1], 0.0, 0.0, 0.0, 0.0, i3)
    for i in range(3 * N_ROT):
        out[i] = row[i]
    for i in range(3):
        out[3 * N_ROT + i] = m_mean[i] * dt
    return out


@njit(cache=True)
def offset_moment(f, c):
    """``f (c × e3)``: the moment about the centre of mass of thrust ``f`` through a point
    ``c = (c_x, c_y)`` off it (FRD)."""
    out = np.empty(3)
    out[0], out[1], out[2] = f * c[1], -f * c[0], 0.0
    return out


@njit(cache=True)
def icl_law(p, v, q, omega, flat_d, yaw, yaw_rate, yaw_acc, theta_m, theta_j, theta_nu, psi_d,
            gains, limits, g):
    """Thrust, moment, attitude setpoint and the regressors of the ICL controller at one
    sample, in one compiled call (it runs every control step).

    ``psi_d`` are the disturbance parameters (:mod:`companion.estimation.mass`; empty without
    the extension): their force ``F̂_d`` (NED) is compensated in the thrust vector (its own
    derivatives are left out of Ȧ, Ä: it changes slowly next to the reference). The law's
    moment is about the centre of mass; the rotors are allocated about the belief's, so the
    thrust's lever arm through the estimated offset ``ν[:2]`` is taken off and the
    aerodynamic damping ``ν[2:] Ω`` the rotors meet is added.
    """
    kx, kv, kr, komega = gains[0], gains[1], gains[2], gains[3]
    r = quat_to_rotmat(q)
    f_dist = disturbance_force(r, v, psi_d) if psi_d.shape[0] > 0 else np.zeros(3)
    e_x = p - flat_d[0]
    e_v = v - flat_d[1]
    y_m = -flat_d[2].copy()
    y_m[2] += g
    a_vec, a_dot, a_ddot, f, limited = force_vector_derivatives(
        e_x, e_v, r, flat_d[3], flat_d[4], y_m * theta_m + f_dist, kx, kv, theta_m, g, limits[0],
        limits[1])
    r_d, omega_d, omega_d_dot = desired_attitude(a_vec, a_dot, a_ddot, yaw, yaw_rate, yaw_acc)
    e_r, e_omega = attitude_errors(r, omega, r_d, omega_d)
    y_j = rotational_regressor(omega, omega_bar(r, omega, r_d, omega_d, omega_d_dot))
    moment = (-kr * e_r - komega * e_omega - y_j @ theta_j - offset_moment(f, theta_nu[:2])
              + theta_nu[2:] * omega)
    m = r_d.T @ r
    psi = 0.5 * (3.0 - m[0, 0] - m[1, 1] - m[2, 2])
    return (f, moment, rotmat_to_quat(r_d), omega - e_omega, e_x, e_v, e_r, e_omega, psi, y_m,
            y_j, limited, r, f_dist)


@njit(cache=True)
def adapt_rotational(theta_j, theta_nu, dt, y_j, e_r, e_omega, gradient_on, gamma_j, c2,
                     k_cl_j, rate_j, extended, s_yy, s_yb, nu0, n_nu, s_bar_inv, j_lo, j_hi,
                     c_max, q_max):
    """One step of the inertia law (forward Euler) and the nuisance fit, then projection.

    ``extended``: the nuisance parameters ν (offset, damping) are not integrated: given θ̂_J
    they are the stack's least-squares values ``ν̂ = ν₀ − N θ̂_J``
    (:meth:`~companion.estimation.history.HistoryStack.partial_fit`). The inertia's ICL term
    is then ``r = s_J − S_JJ θ̂_J − S_Jν ν̂ = S̄ θ̃_J``, ``S̄`` the Schur complement, so the
    offset, whose columns are a hundred times the inertia's, never drags the inertia through
    their cross-correlation while it converges. ``r`` is scaled by ``(S̄ + δI)⁻¹`` (``δ``
    0.1 % of its mean eigenvalue): θ̂_J then approaches the stack's least-squares fit at
    ``rate_j`` (1/s) whatever the vehicle's size and the excitation, which a fixed gain
    cannot do (its rate is ``Γ k_cl λ(S)``). Otherwise (the seed as published): diagonal
    inertia, no nuisance parameters, the fixed gain ``Γ_J k_cl``.
    """
    if not extended:  # the stack holds the three diagonal columns only
        rate3 = k_cl_j * gamma_j[:3] * (s_yb - s_yy @ theta_j[:3])
        if gradient_on:
            rate3 += gamma_j[:3] * (np.ascontiguousarray(y_j[:, :3].T) @ (e_omega + c2 * e_r))
        out = np.zeros(N_J)
        out[:3] = project_inertia(theta_j[:3] + dt * rate3, j_lo, j_hi)
        return out, theta_nu.copy()
    nu = theta_nu.copy()
    if s_yy[N_J, N_J] > 0.0:
        nu = nu0 - n_nu @ theta_j
        for i in range(2):
            nu[i] = min(max(nu[i], -c_max), c_max)
        for i in range(2, N_NU):
            nu[i] = min(max(nu[i], 0.0), q_max[i - 2])
    residual = s_yb[:N_J].copy()
    for i in range(N_J):
        for k in range(N_ROT):
            residual[i] -= s_yy[i, k] * (theta_j[k] if k < N_J else nu[k - N_J])
    rate = rate_j * (s_bar_inv @ residual)
    if gradient_on:
        rate += gamma_j * (y_j.T @ (e_omega + c2 * e_r))
    theta_new = theta_j + dt * rate
    out = np.empty(N_J)
    out[:3] = project_inertia(theta_new[:3], j_lo, j_hi)
    for k, (i, j) in enumerate(((0, 1), (0, 2), (1, 2))):
        limit = PRODUCT_FRACTION_MAX * math.sqrt(out[i] * out[j])
        out[3 + k] = min(max(theta_new[3 + k], -limit), limit)
    return out, nu


class ICLController(Controller):
    """Seed 000's adaptive geometric controller; ``variant`` is ``icl`` or ``adaptive``."""

    kind = "icl"

    def __init__(self, belief: Airframe, gains: GeometricGains | None = None,
                 adaptation: AdaptationGains | None = None, history: HistoryConfig | None = None,
                 bounds: Bounds | None = None, rate_observer_gain: float | None = None,
                 variant: str = "icl", max_tilt_rad: float = DEFAULT_MAX_TILT_RAD,
                 max_position_error_m: float = DEFAULT_MAX_POSITION_ERROR_M) -> None:
        super().__init__(belief)
        if variant not in ("icl", "adaptive"):
            raise ValueError(f"variant must be icl or adaptive, got {variant!r}")
        if rate_observer_gain is not None and not 0.0 < rate_observer_gain <= 1.0:
            raise ValueError(f"rate observer gain must be in (0, 1], got {rate_observer_gain}")
        self.variant = variant
        self.gains = gains or GeometricGains.scaled_for(belief)
        self.adaptation = adaptation or AdaptationGains.scaled_for(belief)
        self.history = history or HistoryConfig()
        self._inertia_history = self.history.for_inertia()
        self.bounds = bounds or Bounds.around(belief)
        self.rate_observer_gain = rate_observer_gain
        self._gains = self.gains.matrix()
        self._limits = np.array([math.tan(max_tilt_rad), max_position_error_m])
        a = self.adaptation
        learn = variant == "icl"
        self._k_cl_j = np.asarray(a.k_cl_j, dtype=float) if learn else np.zeros(3)
        g = np.asarray(a.gamma_j, dtype=float)  # products: the geometric mean of their axes
        self._gamma_j = np.concatenate([g, np.sqrt([g[0] * g[1], g[0] * g[2], g[1] * g[2]])])
        self._rate_j = a.rate_j if learn else 0.0
        self._extended = a.model == "extended"  # else the seed's stack: J's diagonal columns
        self._no_disturbance = np.zeros(0)
        self._inertia_prior_std = INERTIA_PRIOR_FRACTION * float(
            np.linalg.norm(belief.inertia_diagonal))
        self._no_partial = (np.zeros(N_NU), np.zeros((N_NU, N_J)), np.zeros((N_J, N_J)))
        self._mass = MassICL(a.gamma_m, a.c1, a.k_cl_m if learn else 0.0, self.bounds.mass_kg,
                             self.history, GRAVITY_M_S2,
                             disturbance=self._extended and a.disturbance)
        self._motors = MotorOutputModel(belief)
        self._mixer = Mixer(belief)
        self.wrench_source: str | None = None
        self._f_dist: np.ndarray | None = None  # the disturbance force of the last update
        self.diagnostics: Diagnostics | None = None
        self.state = self.initial_state(belief.mass_kg, belief.inertia_diagonal)

    # -- estimates: reset and warm start --------------------------------------------------
    def initial_state(self, mass_kg: float, inertia_diag: np.ndarray) -> ICLState:
        """A fresh state with the given estimates (projected onto the bounds), empty stacks."""
        b = self.bounds
        mass = self._mass.initial(mass_kg)
        theta_j = np.zeros(N_J)
        theta_j[:3] = project_inertia(np.asarray(inertia_diag, dtype=float),
                                      b.inertia_min_kg_m2, b.inertia_max_kg_m2)
        hover = mass.mass_kg * GRAVITY_M_S2 / self.belief.rotor_count
        speeds = np.full(self.belief.rotor_count,
                         math.sqrt(hover / self.belief.motor.k_f_n_s2))
        nan3 = np.full(3, np.nan)
        return ICLState(mass, theta_j, np.zeros(N_NU),
                        RegressionWindow.empty(self.history, 3, N_ROT if self._extended else 3),
                        speeds, nan3, math.nan,
                        nan3, np.full(6, np.nan), np.zeros(3), mass.mass_kg * GRAVITY_M_S2)

    def reset(self, mass_kg: float | None = None, inertia_diag: np.ndarray | None = None) -> None:
        """Start estimating again from the given values (default: the belief; the centre of
        mass the belief's), forgetting the recorded data: after a known change of vehicle,
        or to warm-start from a saved run."""
        self.state = self.initial_state(
            self.belief.mass_kg if mass_kg is None else mass_kg,
            self.belief.inertia_diagonal if inertia_diag is None else inertia_diag)

    def estimates(self) -> Estimates:
        s = self.state
        extended = self._extended
        return Estimates(mass_kg=float(s.theta_m), inertia_kg_m2=s.theta_j[:3].copy(),
                         excitation_mass=s.mass.excitation,
                         excitation_inertia=s.inertia.stack.excitation,
                         com_offset_xy_frd_m=(self.belief.com_offset_frd_m[:2] + s.theta_nu[:2]
                                              if extended else None),
                         inertia_products_kg_m2=s.theta_j[3:].copy() if extended else None,
                         wrench_source=self.wrench_source,
                         disturbance_force_ned_n=self._f_dist,
                         drag_frd_n_s_m=(None if s.mass.disturbance is None
                                         else s.mass.disturbance[:3].copy()),
                         rate_damping_frd_nm_s=s.theta_nu[2:].copy() if extended else None)

    # -- the update -----------------------------------------------------------------------
    def update(self, t_s: float, state: VehicleState, reference: Reference) -> Command:
        s = self.state
        dt = t_s - s.t_prev_s  # NaN on the first sample
        interval_ok = valid_interval(dt)
        outputs, source = state.motor_outputs, "reported"
        if outputs is None and self.moment_applied:
            # No outputs reported: the rotors follow what was commanded, through the same
            # mixer and lag model (without the lag J_xx came out 36 % high at 5 ms).
            outputs, source = self._mixer.motor_commands(s.last_thrust_n,
                                                         s.last_moment_frd_nm), "commanded"
        elif outputs is None:
            source = "none"  # rate mode: the autopilot makes the moment; nothing to learn from
        if interval_ok and outputs is not None:
            speeds, f_applied, m_applied, saturated = self._motors.applied(
                s.rotor_speeds_rad_s, outputs, dt)
        else:
            speeds = s.rotor_speeds_rad_s
            if outputs is not None:
                speeds = self._motors.steady_speeds(outputs)
            f_applied, m_applied, saturated = s.last_thrust_n, s.last_moment_frd_nm, False

        omega_meas = state.omega_frd_rad_s
        if self.rate_observer_gain is None:
            omega = omega_meas
        elif interval_ok:  # the model's moment is about the estimated centre of mass
            omega = observe_rates(s.omega_hat_frd_rad_s,
                                  m_applied + offset_moment(f_applied, s.theta_nu[:2])
                                  - s.theta_nu[2:] * s.omega_hat_frd_rad_s,
                                  inertia_from_parameters(s.theta_j), dt, omega_meas,
                                  self.rate_observer_gain)
        else:
            omega = omega_meas.copy()

        psi_d = s.mass.disturbance
        (f, moment, q_sp, rate_ff, e_x, e_v, e_r, e_omega, psi, y_m, y_j, limited, r_now,
         f_dist) = icl_law(state.p_ned_m, state.v_ned_m_s, state.q_ned_frd, omega,
                           reference.flat_ned, reference.yaw_rad, reference.yaw_rate_rad_s,
                           reference.yaw_acc_rad_s2, s.theta_m, s.theta_j, s.theta_nu,
                           self._no_disturbance if psi_d is None else psi_d, self._gains,
                           self._limits, GRAVITY_M_S2)
        self._f_dist = None if psi_d is None else f_dist
        b3 = r_now[:, 2].copy()

        adapting = interval_ok and not state.landed
        gradient_on = not (saturated or limited)
        # The regressors use the gyro itself (low-pass filtered in the window), never the
        # observer's output: that output follows the model with the current Ĵ and pulls the
        # estimate toward it (7 % off, noise-free, on the seed-000 run).
        w = omega_meas
        quad = rate_quadratics(w)
        theta_j, theta_nu, inertia = s.theta_j, s.theta_nu, s.inertia
        if adapting:
            mass, changed = self._mass.step(s.mass, dt, t_s, state.v_ned_m_s, b3, f_applied,
                                            y_m, e_x, e_v, gradient_on, r_now)
            if source == "none":  # the mass learns from the thrust sent; the inertia holds
                inertia = inertia.restarted_window()
            else:
                increments = None  # outputs partly lost on the link: the interval is left out
                if source == "commanded" or state.motor_outputs_complete:
                    increments = rotational_increments(dt, s.omega_prev_frd_rad_s, w,
                                                       s.quadratics_prev, quad, m_applied,
                                                       f_applied)
                    if not self._extended:
                        y = increments[:3 * N_ROT].reshape(3, N_ROT)[:, :3]
                        increments = np.concatenate([y.ravel(), increments[3 * N_ROT:]])
                # Change is judged on the mass's windows (nearly noise-free): those of the
                # inertia disagree also in a glitch's violent recovery, and a restart from
                # them was worse than the glitch. Its outliers are held out all the same.
                inertia, _ = inertia.advance(increments, dt, t_s, self._inertia_history,
                                             record=self.variant == "icl")
            if changed:  # a payload that changed the mass changed the inertia too
                inertia = inertia.with_stack(inertia.stack.restarted(self._inertia_history))
            if source != "none":
                b = self.bounds
                stack = inertia.stack
                nu0, n_nu, s_bar_inv = (stack.partial_fit(N_J, self._inertia_prior_std)
                                        if self._extended else self._no_partial)
                theta_j, theta_nu = adapt_rotational(
                    theta_j, theta_nu, dt, y_j, e_r, e_omega, gradient_on and self.moment_applied,
                    self._gamma_j, self.adaptation.c2, self._k_cl_j, self._rate_j, self._extended,
                    stack.s_yy, stack.s_yb, nu0, n_nu, s_bar_inv, b.inertia_min_kg_m2,
                    b.inertia_max_kg_m2, b.com_offset_max_m, b.damping_max_nm_s)
        else:
            mass = self._mass.hold(s.mass, state.v_ned_m_s, b3, r_now)
            inertia = inertia.restarted_window()  # a gap or ground contact breaks the integrals

        self.state = ICLState(mass, theta_j, theta_nu, inertia, speeds, omega, t_s, w, quad,
                              moment, f)
        self.wrench_source = source
        self.diagnostics = Diagnostics(e_x, e_v, e_r, e_omega, psi, adapting)
        return Command(thrust_n=f, moment_frd_nm=moment, q_sp_ned_frd=q_sp,
                       rate_ff_frd_rad_s=rate_ff)  # Ω − e_Ω = RᵀR_dΩ_d
