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

Departures from the seed and the seed's future work done here, each with what was measured:
docs/controllers.md, "MRAC: where it departs from seed 003".
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from companion.control import mrac_step as k
from companion.control.base import Controller
from companion.control.mrac_kernels import (  # the kernels, importable from here as before
    attitude_step, command_filter, inertia_from_lambda, mrac_adapt, mrac_front, mrac_torque,
    position_loop, reference_model_step)
from companion.estimation.actuators import MotorOutputModel
from companion.estimation.force_observer import (FORCE_DEADZONE_OF_WEIGHT, FORCE_MAX_OF_WEIGHT,
                                                 FORCE_OBSERVER_LOOP_RATIO, observer_rate_per_s)
from companion.estimation.history import (MASS_SPREAD_FLOOR_RELATIVE, HistoryConfig,
                                         HistoryStack, reported_spread)
from companion.types import (GRAVITY_M_S2, Airframe, Command, Estimates, Reference, VectorPart,
                             VehicleState)

__all__ = ["AttitudeMRAC", "AttitudeState", "MracController", "MracGains", "MracState",
           "attitude_step", "command_filter", "gyroscopic_coefficients", "inertia_from_lambda", "lambda_gain",
           "lqr_position_gains", "mrac_adapt", "mrac_front", "mrac_torque", "position_loop",
           "reference_model_step"]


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
    gamma_lambda: float | None = None  # Γ_Λ; None: lambda_rate / J̄_D² (see departures)
    lambda_rate: float = 0.05  # Γ_Λ J̄_D² (s²): Γ_Λ's form that is the same on every vehicle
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


def lambda_gain(gains: MracGains, inertia_diag: np.ndarray) -> float:
    """Γ_Λ: ``gains.gamma_lambda`` if set, else ``lambda_rate / J̄_D²`` with J̄_D the mean of the
    belief's inertia diagonal.

    Λ̂ = J⁻¹ moves at ``Γ_Λ e τᵀ``, and τ ≈ J ω̇, so its rate relative to itself is
    ``Γ_Λ J² e ω̇``: a fixed Γ_Λ is 10⁴ times faster on a 25 kg quad than on a 3 kg one and
    10⁻⁶ times slower on a Crazyflie. Dividing by J̄_D² gives every vehicle the same relative
    rate for the same angular motion."""
    if gains.gamma_lambda is not None:
        return float(gains.gamma_lambda)
    return gains.lambda_rate / float(np.mean(inertia_diag)) ** 2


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
        self.gamma_lambda = lambda_gain(gains, belief.inertia_diagonal)
        self._prm = np.array([g.k_q, g.k_w, g.k_e, g.filter_omega0, g.filter_damping,
                              g.gamma_theta, self.gamma_lambda, g.gamma_tau, g.e_modification,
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
    """Everything the controller remembers; replaced (never mutated) by each update.

    ``x`` is the state vector of :mod:`companion.control.mrac_step` (the attitude loop's
    filter, model and estimates, the mass, the previous sample, the rotors' speeds, the mass
    regression's filter and window); ``mass_stack`` its history stack."""

    x: np.ndarray
    mass_stack: HistoryStack

    def __post_init__(self) -> None:
        self.x.setflags(write=False)

    mass_kg = VectorPart("x", k.X_MASS, float)
    t_prev_s = VectorPart("x", k.X_T_PREV, float)
    lambda_hat = VectorPart("x", slice(k.X_LAMBDA, k.X_LAMBDA + 9), lambda a: a.reshape(3, 3))
    inertia_kg_m2 = VectorPart("x", slice(k.X_INERTIA, k.X_INERTIA + 3),
                               doc="The inertia diagonal Λ̂ implies (the belief's before the "
                                   "first update).")


class MracController(Controller):
    """Seed 003: LQR position loop with ICL mass, quaternion attitude loop with MRAC."""

    kind = "mrac"

    def __init__(self, belief: Airframe, gains: MracGains | None = None,
                 position_gains: tuple[float, float] | None = None,
                 mass_law: tuple[float, float, float] = (0.1, 0.1, 0.05),
                 history: HistoryConfig | None = None, mass_bounds: tuple | None = None,
                 inertia_bounds: tuple | None = None,
                 max_tilt_rad: float = math.radians(60.0),
                 mass_rate_per_s: float | None = 2.0, force_observer: bool = True) -> None:
        super().__init__(belief)
        self.gains = gains or MracGains()
        self.k_p, self.k_d = position_gains or lqr_position_gains()
        j = belief.inertia_diagonal
        self.attitude = AttitudeMRAC(belief, self.gains, inertia_bounds or (0.2 * j, 5.0 * j))
        gamma_m, c1, k_cl_m = mass_law
        self.history = history or HistoryConfig()
        lo, hi = mass_bounds or (0.25 * belief.mass_kg, 4.0 * belief.mass_kg)
        motors = MotorOutputModel(belief)
        prm = np.zeros(k.P_SIZE)
        prm[k.P_K_P], prm[k.P_K_D], prm[k.P_G] = self.k_p, self.k_d, GRAVITY_M_S2
        prm[k.P_TAN_TILT] = math.tan(max_tilt_rad)
        prm[k.P_K_F], prm[k.P_W_MIN], prm[k.P_W_MAX], prm[k.P_TAU] = (
            motors.k_f, motors.w_min, motors.w_max, motors.tau)
        prm[k.P_ADAPT_FROM] = self.gains.adapt_from_s
        prm[k.P_FILTER_S], prm[k.P_WINDOW_S] = (self.history.regressor_filter_s,
                                                self.history.window_s)
        # The mass's ICL gain: normalised, mass_rate_per_s S_mm⁻¹ per stack (the same rate on
        # every vehicle, companion.estimation.mass), or seed 000's fixed k_cl_m Γ_m (None).
        self._mass_rate = mass_rate_per_s
        self._k_cl_gamma_m = k_cl_m * gamma_m
        learns = (k_cl_m if mass_rate_per_s is None else mass_rate_per_s) > 0.0
        prm[k.P_RECORD] = 1.0 if learns else 0.0
        prm[k.P_GAMMA_M], prm[k.P_C1] = gamma_m, c1
        prm[k.P_MASS_LO], prm[k.P_MASS_HI] = lo, hi
        if force_observer:
            prm[k.P_FORCE_RATE] = observer_rate_per_s(math.sqrt(self.k_p),
                                                      FORCE_OBSERVER_LOOP_RATIO,
                                                      belief.motor.time_constant_s)
            prm[k.P_FORCE_BOUNDS:k.P_FORCE_BOUNDS + 2] = (FORCE_DEADZONE_OF_WEIGHT,
                                                          FORCE_MAX_OF_WEIGHT)
        self._prm = prm
        a = self.attitude
        self._constants = (motors.b, a._prm, a.j_d, a.j_d_inv, a.theta_d)
        x = np.zeros(k.state_size(belief.rotor_count))
        x[k.X_T_PREV] = math.nan
        mass = min(max(float(belief.mass_kg), lo), hi)
        x[k.X_MASS] = mass
        x[k.X_V_PREV:k.X_B3_PREV + 3] = math.nan
        x[k.X_INERTIA:k.X_INERTIA + 3] = j
        hover = mass * GRAVITY_M_S2 / belief.rotor_count
        x[k.X_FIXED:k.X_FIXED + belief.rotor_count] = math.sqrt(hover / belief.motor.k_f_n_s2)
        self.state = MracState(x, HistoryStack.empty(self.history, 3, 1))
        self._out: np.ndarray | None = None
        self._out_state: MracState | None = None

    def _mass_gain(self, stack: HistoryStack) -> float:
        if self._mass_rate is None:
            return self._k_cl_gamma_m
        return self._mass_rate * stack.information_inverse()

    def estimates(self) -> Estimates:
        s = self.state
        stack = s.mass_stack
        sd = float(reported_spread(np.array([s.mass_kg]), stack.standard_errors(1),
                                   stack.least_squares(1), MASS_SPREAD_FLOOR_RELATIVE,
                                   stack.band_scale)[0])
        # The inertia is the attitude law's adaptive parameter, with no regression behind
        # it: no spread is reported for it.
        return Estimates(mass_kg=s.mass_kg, inertia_kg_m2=s.inertia_kg_m2.copy(),
                         excitation_mass=stack.excitation,
                         mass_sd_kg=sd if math.isfinite(sd) else None)

    def estimate_vector(self) -> np.ndarray:
        if self._out is None or self._out_state is not self.state:  # none since this state
            return super().estimate_vector()
        return self._out[k.OUT_ESTIMATES:k.OUT_ESTIMATES + 9]  # the update wrote it

    def update(self, t_s: float, state: VehicleState, reference: Reference) -> Command:
        s = self.state
        outputs = state.motor_outputs
        stack = s.mass_stack
        x, out = k.mrac_step(s.x, t_s, state.p_ned_m, state.v_ned_m_s, state.q_ned_frd,
                             state.omega_frd_rad_s, reference.flat_ned, reference.yaw_rad,
                             _NO_OUTPUTS if outputs is None else outputs, outputs is not None,
                             state.landed, self._prm, *self._constants, stack.info_yy,
                             stack.info_yb, self._mass_gain(stack))
        if out[k.OUT_STAGE]:  # a window closed: the stack first, then the mass law
            window = out[k.OUT_CLOSED:k.OUT_CLOSED + k.N_MASS + 1]
            stack, _ = stack.offer(window[:3].reshape(3, 1), window[3:-1].copy(), t_s,
                                   self.history, True)
            k.mrac_mass_law(x, out, t_s - s.t_prev_s, self._prm, stack.info_yy, stack.info_yb,
                            self._mass_gain(stack))
        self.state = MracState(x, stack)
        out.setflags(write=False)  # the command and the estimates are views of it
        self._out, self._out_state = out, self.state
        command = Command.checked if out[k.OUT_FINITE] else Command  # which names what is not
        return command(float(out[k.OUT_THRUST]), out[k.OUT_MOMENT:k.OUT_MOMENT + 3],
                       out[k.OUT_Q_SP:k.OUT_Q_SP + 4], None)


_NO_OUTPUTS = np.zeros(0)
