"""The wrench the rotors are actually producing, rebuilt from the motor outputs.

An autopilot reports normalised motor outputs ``u`` (ACTUATOR_OUTPUT_STATUS on PX4,
SERVO_OUTPUT_RAW on ArduPilot; the harness passes the commands it held). Each rotor's speed
follows the belief's first-order lag toward ``ω_c = ω_min + u (ω_max − ω_min)``, so over a
hold interval of length ``h`` starting from ``ω_0``

    ω(t) = ω_c + b e^{−t/τ},  b = ω_0 − ω_c
    (1/h) ∫₀ʰ k_f ω² dt = k_f [ω_c² + 2 ω_c b (τ/h)(1 − e^{−h/τ}) + b² (τ/2h)(1 − e^{−2h/τ})]

exactly, and the mean wrench ``[f̄, M̄] = B T̄`` follows through the allocation matrix. This is
what "use the thrust and moment actually applied, and account for motor lag" means for the
ICL regressors: saturation shows up in ``u``, lag in the integral. A DC-drive vehicle is
modelled with the same lag (its time constant from the belief); the mismatch is small next
to the lag itself.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from companion.geometry import matvec
from companion.types import GRAVITY_M_S2, Airframe

OUTPUT_LIMIT_EPS = 1e-6  # an output this close to 0 or 1 counts as saturated


@njit(cache=True)
def advance_rotors(speeds, outputs, h, k_f, w_min, w_max, tau):
    """New rotor speeds after holding ``outputs`` for ``h`` s, the mean thrusts (N), and
    whether any output sat at a limit."""
    n = speeds.shape[0]
    new_speeds = np.empty(n)
    mean_thrust = np.empty(n)
    e1 = math.exp(-h / tau)
    e2 = e1 * e1
    saturated = False
    for i in range(n):
        if outputs[i] <= OUTPUT_LIMIT_EPS or outputs[i] >= 1.0 - OUTPUT_LIMIT_EPS:
            saturated = True
        u = min(max(outputs[i], 0.0), 1.0)
        c = w_min + u * (w_max - w_min)
        b = speeds[i] - c
        new_speeds[i] = c + b * e1
        if h > 0.0:
            mean_sq = c * c + 2.0 * c * b * (tau / h) * (1.0 - e1) + b * b * (tau / (2.0 * h)) * (1.0 - e2)
        else:
            mean_sq = speeds[i] * speeds[i]
        mean_thrust[i] = k_f * mean_sq
    return new_speeds, mean_thrust, saturated


@njit(cache=True)
def thrust_spread(thrusts):
    """``k_f (ω_i − ω̄)²`` (N) per rotor from the rotors' thrusts ``k_f ω_i²``: how far each
    rotor turns from the rotors' mean speed, in thrust units (zero when they all turn
    alike)."""
    n = thrusts.shape[0]
    roots = np.empty(n)
    mean_root = 0.0
    for i in range(n):
        roots[i] = math.sqrt(max(thrusts[i], 0.0))
        mean_root += roots[i] / n
    out = np.empty(n)
    for i in range(n):
        out[i] = (roots[i] - mean_root) ** 2
    return out


@njit(cache=True)
def applied_wrench(speeds, outputs, h, k_f, w_min, w_max, tau, b_alloc):
    """:func:`advance_rotors` and the mean wrench through the allocation matrix: the new
    speeds, the mean thrust (N) and moment (N m) over the interval, whether any output sat
    at a limit, and the wrench of the rotors' :func:`thrust_spread` (``[Σ D_i, B_M D]``: the
    total spread (N) and the moment the spread would make through the allocation, N m)."""
    new_speeds, thrusts, saturated = advance_rotors(speeds, outputs, h, k_f, w_min, w_max, tau)
    wrench = matvec(b_alloc, thrusts)
    spread = matvec(b_alloc, thrust_spread(thrusts))
    return new_speeds, wrench[0], wrench[1:], saturated, spread


def effective_truth(truth: Airframe, belief: Airframe) -> tuple[float, np.ndarray]:
    """The mass and inertia diagonal an estimator reading thrust through the belief's rotor
    model converges to: the vehicle's in the belief's thrust-curve units at the true hover
    speed ``ω_h`` (no measurement separates the mass from the thrust's scale). The mass
    ``m T_b(ω_h) / T(ω_h)``; roll and pitch inertia ``J T_b'(ω_h) / T'(ω_h)`` (differential
    thrust about hover), yaw ``J_zz Q_b'(ω_h) / Q'(ω_h)`` (drag torque). The truth itself
    when the belief's curve is the vehicle's."""
    m = truth.motor
    a, b = m.thrust_coefficients
    hover_n = truth.mass_kg * GRAVITY_M_S2 / truth.rotor_count
    w = float(m.speed_for_command(m.command_for_thrust(hover_n)))
    k_fb, k_mb = belief.motor.k_f_n_s2, belief.motor.k_m_nm_s2
    kappa = m.k_m_nm_s2 / m.k_f_n_s2  # the vehicle's torque per thrust
    slope = 2.0 * a * w + b
    mass = truth.mass_kg * k_fb * w * w / hover_n
    j = truth.inertia_diagonal.copy()
    j[:2] *= 2.0 * k_fb * w / slope
    j[2] *= 2.0 * k_mb * w / (kappa * slope)
    return mass, j


class MotorOutputModel:
    """Belief of the rotors: thrust curve, lag and allocation matrix of one airframe."""

    def __init__(self, belief: Airframe) -> None:
        m = belief.motor
        self.k_f = m.k_f_n_s2
        self.w_min = m.speed_min_rad_s
        self.w_max = m.speed_max_rad_s
        self.tau = m.time_constant_s
        self.b = np.ascontiguousarray(belief.allocation_matrix())

    def steady_speeds(self, outputs: np.ndarray) -> np.ndarray:
        u = np.clip(outputs, 0.0, 1.0)
        return self.w_min + u * (self.w_max - self.w_min)

    def applied(self, speeds: np.ndarray, outputs: np.ndarray, dt: float
                ) -> tuple[np.ndarray, float, np.ndarray, bool]:
        """Rotor speeds after an interval of ``dt`` with ``outputs`` held, the mean thrust (N)
        and moment (N m) over it, and whether any output sat at a limit."""
        speeds, f, m, saturated, _ = applied_wrench(speeds, outputs, dt, self.k_f, self.w_min,
                                                    self.w_max, self.tau, self.b)
        return speeds, f, m, saturated
