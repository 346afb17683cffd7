"""Rate mode: a controller's command as the body-rate and normalised-thrust setpoint an
autopilot's own rate loop flies (PX4 OFFBOARD or ArduPilot GUIDED, SET_ATTITUDE_TARGET).

The outer loop (position → thrust vector → attitude setpoint ``R_d`` with the desired angular
velocity ``Ω_d``) is the controller's; the attitude loop here is proportional on the short-way
quaternion error with the desired rate as feed-forward, as PX4's attitude controller does:

    q_e = q⁻¹ ⊗ q_sp  (scalar part ≥ 0),   ω_sp = RᵀR_d Ω_d + 2 K_att ⊙ vec(q_e)

clipped to the configured rate limits. The collective thrust in newtons becomes the
normalised thrust the autopilot expects through the configured thrust curve
(:class:`ThrustCurve`), clipped to the thrust limits.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from companion.geometry import quat_conjugate, quat_multiply, quat_positive

# PX4's MC_ROLL_P / MC_PITCH_P / MC_YAW_P defaults (rad/s per rad): the response an
# autopilot's rate loop is tuned to follow.
DEFAULT_ATTITUDE_GAINS = (6.5, 6.5, 2.8)


@njit(cache=True)
def body_rate_setpoint(q, q_sp, rate_ff, k_att, rate_max):
    """Body-rate setpoint (rad/s, FRD) for attitude ``q`` and setpoint ``q_sp`` (NED→FRD)."""
    q_e = quat_positive(quat_multiply(quat_conjugate(q), q_sp))
    out = np.empty(3)
    for i in range(3):
        w = rate_ff[i] + 2.0 * k_att[i] * q_e[i + 1]
        out[i] = min(max(w, -rate_max[i]), rate_max[i])
    return out


@dataclass(frozen=True)
class ThrustCurve:
    """Collective thrust (N) ↔ the autopilot's normalised thrust ``u`` in [0, 1]:

        T / T_max = (1 − e) u + e u²

    ``expo`` is the curvature the autopilot leaves in (0 when it linearises the rotors with a
    correct THR_MDL_FAC / MOT_THST_EXPO, which is what its normalised thrust then means;
    the rotors' own curvature when it does not). ``max_thrust_n`` is all rotors at full output.
    """

    max_thrust_n: float
    expo: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.max_thrust_n) and self.max_thrust_n > 0.0):
            raise ValueError(f"max_thrust_n must be positive, got {self.max_thrust_n}")
        if not 0.0 <= self.expo <= 1.0:
            raise ValueError(f"expo must be in [0, 1], got {self.expo}")

    def normalised(self, thrust_n: float) -> float:
        x = min(max(thrust_n / self.max_thrust_n, 0.0), 1.0)
        e = self.expo
        if e < 1e-9:
            return x
        return (-(1.0 - e) + math.sqrt((1.0 - e) ** 2 + 4.0 * e * x)) / (2.0 * e)

    def thrust_n(self, u: float) -> float:
        u = min(max(u, 0.0), 1.0)
        return self.max_thrust_n * ((1.0 - self.expo) * u + self.expo * u * u)
