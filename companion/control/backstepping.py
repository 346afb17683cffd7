"""Adaptive backstepping with a saturated position error and force-disturbance estimation
(seed 001: Cabecinhas, Cunha, Silvestre, slides of 7 July 2010).

The seed's model, with ``u3`` down and the velocity in the body frame, is
``ṗ = R v``, ``v̇ = −ω × v + f/m``, ``f = −T u3 + m g Rᵀu3 + Rᵀ b``. Here the same physics in the
project's frames: NED world, FRD body, world velocity ``ṗ`` (= the seed's ``R v``), and

    p̈ = g e3 − (T/m) r3 + b/m,       r3 = R e3 (the body z axis in NED; thrust along −r3)

with ``b`` a constant world-frame force (wind, a gravity error times the mass). With the
seed's input transformation ``n = J τ + ω × J ω`` (so ω̇ = τ) and the thrust made a state
(dynamic extension: T and Ṫ are controller states, T̈ an input), the fourth derivative of the
position is affine in ``ū = [T̈, τ₁, τ₂]``:

    p⁽³⁾ = −(Ṫ r3 + T ṙ3)/m,                ṙ3 = R (ω × e3)
    p⁽⁴⁾ = −(2Ṫ ṙ3 + T R (ω × (ω × e3)))/m − R N(T) ū/m,   N = [[0, 0, T], [0, −T, 0], [1, 0, 0]]

(``R N(T)/m`` is the seed's ``R M(T)``, invertible iff T ≠ 0.)

Backstepping (the seed gives e₁, e₂, e₃ and the structure; e₄ and h(·) are derived here).
Per axis, with ``σ = p_max tanh(e₁/p_max)`` (a smooth saturation: the seed's σ must be
differentiated three times) and ``s_k = σ⁽ᵏ⁾(e₁)``, the predicted acceleration
``â = g_c e3 − (T/m) r3 + b̂/m`` (``g_c`` the controller's gravity):

    x₂ = ṗ − ṗ_d,  x₃ = â − p̈_d,  x₄ = p⁽³⁾ − p_d⁽³⁾
    e₁ = p − p_d
    e₂ = σ(e₁) + x₂/k₁                                  (seed)
    e₃ = e₂ + (ė₂* + k₁ e₁)/c₂,   ė₂* = s₁ x₂ + x₃/k₁
    e₄ = e₃ + (ė₃* + e₂)/c₃,      ė₃* = ė₂* + (g₂ + k₁ x₂)/c₂,   g₂ = s₂ x₂² + s₁ x₃ + x₄/k₁

where ``*`` marks a derivative with b̃ = 0 and b̂̇ = 0. The control makes
``ė₄* = −c₄ e₄ − e₃ − D₄ b̂̇/m``; then, with ``β = b̃/m`` (b̃ = b − b̂),

    ė₁ = k₁(e₂ − σ),  ė₂ = −k₁e₁ − c₂e₂ + c₂e₃ + B₂β,  ė₃ = −e₂ − c₃e₃ + c₃e₄ + B₃β + D₃b̂̇/m,
    ė₄ = −e₃ − c₄e₄ + B₄β

with the diagonal weights ``B₂ = 1/k₁``, ``B₃ = B₂ + s₁/c₂``,
``B₄ = B₃ + (s₁ + (2s₂x₂ + k₁)/c₂ + 1/k₁)/c₃``, ``D₃ = 1/(c₂k₁)``,
``D₄ = D₃ + (1/k₁ + s₁/c₂)/c₃``. The estimator ``b̂̇ = Γ(B₂e₂ + B₃e₃ + B₄e₄)`` makes
``V = ½|e₁|² + ½Σ|eᵢ|² + b̃ᵀΓ⁻¹b̃/(2m)`` decrease as
``V̇ = −k₁e₁ᵀσ − Σcᵢ|eᵢ|² + e₃ᵀD₃b̂̇/m``; the seed's ``b̂̇ = Γ(e₂ + e₃ + e₄)`` is this law with
its own scaling of the errors (equal weights). The remaining cross term, certainty
equivalence at step 3, is second order in the errors times Γ and is dominated by the
``−cᵢ|eᵢ|²`` terms for small Γ: with k₁ = 1, c = 2 and 20 ms rotor lag, Γ = 2 grows an
oscillation in b̂ and diverges within 25 s, Γ = 0.5 converges. The tuning-function
construction would remove the term at the price of b̂̈ in the control.

Yaw (τ₃ plays no part in tracking): ``yaw: rate_damping`` is the seed's first approach,
``τ₃ = −k₃ ω₃``; ``yaw: zero_sideslip`` the second, ``τ₃ = −l₂(ω₃ − ω₃d + l₁ r₂dᵀr₁) + ω̇₃d
− l₁ d/dt(r₂dᵀr₁)`` with ``r₂d = (r₃ × ṗ)/‖·‖`` (the lateral axis that makes the body-y
velocity zero), ``ω₃d = −r₁dᵀ ṙ₂d`` and ω̇₃d from the second derivative of r₂d (without
ω̇₃d the heading lags: |v_y| peaked at 9 cm/s on the seed's eight, 0.2 cm/s with it). Below
``SIDESLIP_MIN_SPEED_M_S`` of horizontal speed (where r₂d is undefined) the first approach
is used.

Departures: the smooth (tanh) saturation, per axis; the b̂ weights above; T clipped away
from zero (N(T) must stay invertible); forward Euler for T, Ṫ and b̂ at the measured Δt.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from companion.control.base import DT_MAX_S, DT_MIN_S, Controller
from companion.control.se3 import unit_vector_derivatives
from companion.geometry import cross, quat_to_rotmat
from companion.types import GRAVITY_M_S2, Airframe, Command, Estimates, Reference, VehicleState

SIDESLIP_MIN_SPEED_M_S = 0.5
MIN_THRUST_FRACTION = 0.05  # T >= 5 % of the weight keeps N(T) invertible


@dataclass(frozen=True)
class BacksteppingGains:
    """The backstepping errors' gains (1/s: ``k1`` on e₁, ``c2``-``c4`` on e₂-e₄, above),
    the disturbance estimator's rate ``gamma`` (Γ) and the yaw laws' gains."""

    k1: float = 1.0
    c2: float = 2.0
    c3: float = 2.0
    c4: float = 2.0
    gamma: float = 0.5  # 2 (the seed notes' suggestion) oscillates and diverges here, see below
    p_max: float = 1.0  # m, saturation of the position error
    k3: float = 2.0  # yaw-rate damping (first approach)
    l1: float = 1.0  # zero-sideslip law (second approach)
    l2: float = 2.0
    yaw: str = "zero_sideslip"  # or "rate_damping"
    gravity_m_s2: float = GRAVITY_M_S2  # the controller's g (seed 001 runs it 5 % off)


@dataclass(frozen=True)
class BacksteppingState:
    thrust_n: float
    thrust_rate_n_s: float
    b_hat_ned_n: np.ndarray
    t_prev_s: float


@njit(cache=True)
def saturation(e1, p_max):
    """σ = p_max tanh(e/p_max) and its first three derivatives, element-wise."""
    th = np.tanh(e1 / p_max)
    sech2 = 1.0 - th * th
    s0 = p_max * th
    s1 = sech2
    s2 = -2.0 * th * sech2 / p_max
    s3 = (-2.0 * sech2 * sech2 + 4.0 * th * th * sech2) / (p_max * p_max)
    return s0, s1, s2, s3


@njit(cache=True)
def backstepping_law(p, v, r, omega, flat_d, thrust, thrust_rate, b_hat, mass, g_c, k1, c2,
                     c3, c4, gamma, p_max):
    """``ū = [T̈, τ₁, τ₂]``, ``b̂̇`` and the errors e₁..e₄ (see the module docstring)."""
    e3v = np.array([0.0, 0.0, 1.0])
    r3 = r[:, 2].copy()
    r3_dot = r @ cross(omega, e3v)
    e1 = p - flat_d[0]
    x2 = v - flat_d[1]
    a_hat = g_c * e3v - (thrust / mass) * r3 + b_hat / mass
    x3 = a_hat - flat_d[2]
    jerk = -(thrust_rate * r3 + thrust * r3_dot) / mass
    x4 = jerk - flat_d[3]
    s0, s1, s2, s3 = saturation(e1, p_max)

    e2 = s0 + x2 / k1
    de2 = s1 * x2 + x3 / k1
    e3 = e2 + (de2 + k1 * e1) / c2
    g2 = s2 * x2 * x2 + s1 * x3 + x4 / k1
    de3 = de2 + (g2 + k1 * x2) / c2
    e4 = e3 + (de3 + e2) / c3

    b2 = np.full(3, 1.0 / k1)
    b3 = b2 + s1 / c2
    b4 = b3 + (s1 + (2.0 * s2 * x2 + k1) / c2 + 1.0 / k1) / c3
    d4 = 1.0 / (c2 * k1) + (1.0 / k1 + s1 / c2) / c3
    b_hat_dot = gamma * (b2 * e2 + b3 * e3 + b4 * e4)

    # ė₄* = ė₃* + (d/dt ė₃* + ė₂*)/c₃ with d/dt ė₃* = g₂ + (g₃ + k₁ x₃)/c₂ and
    # g₃ = s₃x₂³ + 3 s₂x₂x₃ + s₁x₄ + ẋ₄/k₁: affine in ẋ₄ with slope L = 1/(c₂ c₃ k₁).
    lin = 1.0 / (c2 * c3 * k1)
    known = de3 + (g2 + (s3 * x2 ** 3 + 3.0 * s2 * x2 * x3 + s1 * x4 + k1 * x3) / c2 + de2) / c3
    x4_dot = (-c4 * e4 - e3 - d4 * b_hat_dot / mass - known) / lin
    snap_des = x4_dot + flat_d[4]
    f0 = -(2.0 * thrust_rate * r3_dot + thrust * (r @ cross(omega, cross(omega, e3v)))) / mass
    # p⁽⁴⁾ = f0 − R N(T) ū / m  =>  ū = −m N⁻¹ Rᵀ (snap_des − f0)
    w = -mass * (r.T @ (snap_des - f0))
    u_bar = np.empty(3)
    u_bar[0] = w[2]  # T̈
    u_bar[1] = -w[1] / thrust  # τ₁
    u_bar[2] = w[0] / thrust  # τ₂
    return u_bar, b_hat_dot, e1, e2, e3, e4


@njit(cache=True)
def yaw_torque(r, omega, v, a_hat, jerk, tau12, mode_sideslip, k3, l1, l2, min_speed):
    """τ₃ by the seed's first (rate damping) or second (zero sideslip) approach.

    For the second, ``r₂d = c/‖c‖`` with ``c = r₃ × ṗ``; ``ċ`` and ``c̈`` use the model's
    acceleration and jerk and ``r̈₃ = R(ω × (ω × e3) + τ × e3)`` with this sample's τ₁, τ₂,
    so ``ω₃d = −r₁dᵀṙ₂d`` and ``ω̇₃d = −(ṙ₁dᵀṙ₂d + r₁dᵀr̈₂d)`` are exact along the model.
    """
    if not mode_sideslip:
        return -k3 * omega[2]
    e3v = np.array([0.0, 0.0, 1.0])
    r1, r3 = r[:, 0].copy(), r[:, 2].copy()
    c = cross(r3, v)
    if math.sqrt(v[0] * v[0] + v[1] * v[1]) < min_speed or math.sqrt(c @ c) < 1e-9:
        return -k3 * omega[2]
    r3_dot = r @ cross(omega, e3v)
    tau = np.array([tau12[0], tau12[1], 0.0])
    r3_ddot = r @ (cross(omega, cross(omega, e3v)) + cross(tau, e3v))
    c_dot = cross(r3_dot, v) + cross(r3, a_hat)
    c_ddot = cross(r3_ddot, v) + 2.0 * cross(r3_dot, a_hat) + cross(r3, jerk)
    r2d, r2d_dot, r2d_ddot = unit_vector_derivatives(c, c_dot, c_ddot)
    r1d = cross(r2d, r3)
    r1d_dot = cross(r2d_dot, r3) + cross(r2d, r3_dot)
    omega3d = -(r1d @ r2d_dot)
    omega3d_dot = -(r1d_dot @ r2d_dot + r1d @ r2d_ddot)
    r1_dot = r @ cross(omega, np.array([1.0, 0.0, 0.0]))
    err = r2d @ r1
    err_dot = r2d_dot @ r1 + r2d @ r1_dot
    return -l2 * (omega[2] - omega3d + l1 * err) + omega3d_dot - l1 * err_dot


class BacksteppingController(Controller):
    """Seed 001's adaptive backstepping; estimates the constant force disturbance b (NED)."""

    kind = "backstepping"

    def __init__(self, belief: Airframe, gains: BacksteppingGains | None = None) -> None:
        super().__init__(belief)
        self.gains = gains or BacksteppingGains()
        if self.gains.yaw not in ("zero_sideslip", "rate_damping"):
            raise ValueError(f"yaw must be zero_sideslip or rate_damping, got {self.gains.yaw!r}")
        self._j = np.ascontiguousarray(belief.inertia_kg_m2)
        g, m = self.gains, belief.mass_kg
        self._prm = np.array([m, g.gravity_m_s2, g.k1, g.c2, g.c3, g.c4, g.gamma, g.p_max,
                              1.0 if g.yaw == "zero_sideslip" else 0.0, g.k3, g.l1, g.l2,
                              MIN_THRUST_FRACTION * m * g.gravity_m_s2, belief.thrust_max_n])
        self.reset()

    def reset(self, b_hat_ned_n: np.ndarray | None = None) -> None:
        g = self.gains
        b = np.zeros(3) if b_hat_ned_n is None else np.asarray(b_hat_ned_n, dtype=float)
        self.state = BacksteppingState(self.belief.mass_kg * g.gravity_m_s2, 0.0, b, math.nan)

    def estimates(self) -> Estimates:
        return Estimates(disturbance_force_ned_n=self.state.b_hat_ned_n.copy())

    def update(self, t_s: float, state: VehicleState, reference: Reference) -> Command:
        s = self.state
        moment, thrust, rate, b_hat = backstepping_step(
            t_s, state.p_ned_m, state.v_ned_m_s, state.q_ned_frd, state.omega_frd_rad_s,
            reference.flat_ned, s.thrust_n, s.thrust_rate_n_s, s.b_hat_ned_n, s.t_prev_s,
            self._prm, self._j)
        self.state = BacksteppingState(thrust, rate, b_hat, t_s)
        return Command(thrust_n=s.thrust_n, moment_frd_nm=moment)


@njit(cache=True)
def backstepping_step(t, p, v, q, omega, flat_d, thrust, thrust_rate, b_hat, t_prev, prm, j):
    """One update in one compiled call: the moment ``n = J τ + ω × J ω`` for this sample's
    ``ū`` and yaw torque, and the thrust, its rate and b̂ integrated (forward Euler) over
    the measured Δt (none when Δt is outside [DT_MIN_S, DT_MAX_S]). ``prm``:
    :attr:`BacksteppingController._prm`."""
    mass, g_c = prm[0], prm[1]
    dt = t - t_prev
    if not DT_MIN_S <= dt <= DT_MAX_S:
        dt = 0.0
    r = quat_to_rotmat(q)
    u_bar, b_hat_dot, _, _, _, _ = backstepping_law(p, v, r, omega, flat_d, thrust, thrust_rate,
                                                    b_hat, mass, g_c, prm[2], prm[3], prm[4],
                                                    prm[5], prm[6], prm[7])
    e3v = np.array([0.0, 0.0, 1.0])
    a_hat = g_c * e3v - thrust / mass * r[:, 2] + b_hat / mass
    r3_dot = r @ cross(omega, e3v)
    jerk = -(thrust_rate * r[:, 2] + thrust * r3_dot) / mass
    tau3 = yaw_torque(r, omega, v, a_hat, jerk, u_bar[1:], prm[8] != 0.0, prm[9], prm[10],
                      prm[11], SIDESLIP_MIN_SPEED_M_S)
    tau = np.array([u_bar[1], u_bar[2], tau3])
    moment = j @ tau + cross(omega, j @ omega)
    t_min, t_max = prm[12], prm[13]
    new_thrust = min(max(thrust + dt * thrust_rate + 0.5 * dt * dt * u_bar[0], t_min), t_max)
    new_rate = thrust_rate + dt * u_bar[0]
    if new_thrust == t_min or new_thrust == t_max:
        new_rate = 0.0  # the thrust state sits at a limit: stop its integrator winding up
    return moment, new_thrust, new_rate, b_hat + dt * b_hat_dot
