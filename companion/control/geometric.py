"""Geometric SE(3) tracking controller with fixed parameters: the baseline seed 000 compares with.

Source: T. Lee, M. Leok, N. H. McClamroch, "Geometric tracking control of a quadrotor UAV on
SE(3)", CDC 2010, eqs. (15)-(16); in seed 000 (000_20be0519f5f64a73.txt, "Geometric
controller") as

    f = (k_x e_x + k_v e_v + m g e3 − m ẍ_d) · R e3
    M = −k_R e_R − k_Ω e_Ω + Ω × JΩ − J (hat(Ω) RᵀR_d Ω_d − RᵀR_d Ω̇_d)

with the errors of seed 000 (``e_x = x − x_d``, ``e_R = ½ vee(R_dᵀR − RᵀR_d)``,
``e_Ω = Ω − RᵀR_d Ω_d``). The seed's "mg_3" is m g e3 (seed notes). The desired attitude,
``Ω_d`` and ``Ω̇_d`` come from :mod:`companion.control.se3`.

Departures:
- the gains are diagonal matrices (per-axis), as in seed 000's firmware, not scalars;
- ``Ȧ``, ``Ä`` (hence ``Ω_d``, ``Ω̇_d``) drop the acceleration-error terms, which need a
  measured acceleration (see :func:`~companion.control.se3.force_vector_derivatives`);
- the desired force vector ``A`` is limited to point up and within ``max_tilt`` (default
  60°) of vertical (:func:`~companion.control.se3.limit_force_vector`), so that a large
  position error cannot ask for a flip, and the position error is saturated at
  ``max_position_error_m`` (default 1 m; seed 001's σ(e1),
  :func:`~companion.control.se3.saturated_position_error`); both are inactive in tracking;
- the thrust is not clipped here; the mixer limits it to what the rotors can give.

Default gains are seed 000's firmware gains (ncrl-flight-control 1ac2354) for its 1.16 kg,
J = diag(0.013, 0.013, 0.024) vehicle, scaled by the belief's mass (k_x, k_v) and inertia
(k_R, k_Ω) so that every airframe gets the same closed-loop bandwidths:
position 2.8 rad/s (x, y) and 2.7 rad/s (z), attitude 15 rad/s (roll, pitch) and 34 rad/s (yaw).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from companion.control.base import Controller, as_gain_vector
from companion.control.se3 import (attitude_errors, desired_attitude, force_vector_derivatives,
                                   omega_bar)
from companion.geometry import cross, quat_to_rotmat, rotmat_to_quat
from companion.types import GRAVITY_M_S2, Airframe, Command, Reference, VehicleState

DEFAULT_MAX_TILT_RAD = math.radians(60.0)
DEFAULT_MAX_POSITION_ERROR_M = 1.0
SEED000_MASS_KG = 1.16
SEED000_INERTIA_KG_M2 = np.array([0.013, 0.013, 0.024])
SEED000_KX = np.array([9.31, 11.27, 8.53])  # N/m
SEED000_KV = np.array([6.86, 7.84, 3.92])  # N s/m
SEED000_KR = np.array([2.95, 2.95, 28.4])  # N m/rad
SEED000_KOMEGA = np.array([0.36, 0.36, 1.96])  # N m s/rad
# The attitude loop's natural frequency (roll: sqrt(k_R / J) = 15 rad/s at the seed's gains)
# times the motor time constant stays below this: with a first-order rotor lag the loop
# J s² (τ s + 1) + k_Ω s + k_R is stable only for ω τ < 2ζ (about 1.8 here), and 0.4 keeps a
# phase margin. Seed 000's 20 ms motors give 0.30 (unchanged up to 26 ms); a 72 ms nano
# quadrotor's 1.1 diverged.
MAX_ATTITUDE_BANDWIDTH_LAG = 0.4
# The yaw loop has its own cap: the seed's yaw gains make it 2.3 times as fast as roll (34 rad/s,
# ζ 1.19), ω τ = 0.69 on its 20 ms motors, and scaled by the roll loop's factor alone it kept
# that ratio on slow motors: 0.91 on the 25 kg quadrotor's 80 ms. There the yaw moment it asks
# for is ten times what the rotors' drag torque can give (7.3 N m), and with motors 2x slower
# than the belief says the saturated loop rang up, spun the vehicle and took roll and pitch with
# it: 5 of the actuator campaign's 100 heavy-quad-25kg runs crashed with ICL, 1 (one the geometric
# law crashes too) once yaw is held to the seed's own ω τ (examples/campaign-actuators.yaml,
# docs/results/actuators.md). On the seed's 20 ms motors, and faster, it changes nothing.
SEED000_MOTOR_TIME_CONSTANT_S = 0.02
# Slowed down, the horizontal position loop stays at least this many times slower than the
# attitude loop (the seed's gains: 2.8 and 15 rad/s, 5.3 times), no slower than that needs.
# The vertical loop is not held to it: the thrust moves the vehicle along b3 without a tilt,
# through the rotors' lag alone, the plant the attitude loop has, so it is capped as that loop
# is (ω τ <= MAX_ATTITUDE_BANDWIDTH_LAG at the seed's 2.7 rad/s, which no shipped airframe's
# motors reach). Held to the separation, a Crazyflie's (72 ms) was at 1.8 rad/s and its
# force observer (4x the vertical loop, companion.estimation.force_observer) at 7.1: 27 of
# the pickup campaign's 200 Crazyflie runs were lost and 62 more touched the ground; at
# 2.7 rad/s 20 and 40 (with the moment observer's lead, 6 and 31 against 7 and 66).
MIN_LOOP_SEPARATION = 3.0


@dataclass(frozen=True)
class GeometricGains:
    kx: np.ndarray
    kv: np.ndarray
    kr: np.ndarray
    komega: np.ndarray

    def matrix(self) -> np.ndarray:
        """Rows k_x, k_v, k_R, k_Ω, the form the compiled law takes."""
        return np.array([self.kx, self.kv, self.kr, self.komega])

    @classmethod
    def scaled_for(cls, belief: Airframe) -> "GeometricGains":
        """Seed 000's firmware gains scaled to ``belief``'s mass and inertia (the same closed-
        loop frequencies and damping), and slowed, attitude and position loops alike, where
        the motors are too slow for them (:data:`MAX_ATTITUDE_BANDWIDTH_LAG`; the yaw loop no
        faster against its motors than the seed's, :data:`SEED000_MOTOR_TIME_CONSTANT_S`; the
        horizontal position loop :data:`MIN_LOOP_SEPARATION` slower than the attitude loop,
        the vertical one capped against the motors as the attitude loop is)."""
        mass_ratio = belief.mass_kg / SEED000_MASS_KG
        inertia_ratio = belief.inertia_diagonal / SEED000_INERTIA_KG_M2
        omega_roll = math.sqrt(SEED000_KR[0] / SEED000_INERTIA_KG_M2[0])
        omega_x = math.sqrt(SEED000_KX[0] / SEED000_MASS_KG)
        tau = belief.motor.time_constant_s
        s = min(1.0, MAX_ATTITUDE_BANDWIDTH_LAG / (omega_roll * tau))
        s_yaw = min(s, SEED000_MOTOR_TIME_CONSTANT_S / tau)  # yaw's ω τ at most the seed's
        sp = min(1.0, s * omega_roll / (MIN_LOOP_SEPARATION * omega_x))
        omega_z = math.sqrt(SEED000_KX[2] / SEED000_MASS_KG)
        sz = min(1.0, MAX_ATTITUDE_BANDWIDTH_LAG / (omega_z * tau))
        # Frequencies scale by s (attitude; s_yaw about z), sp (horizontal position) and sz
        # (vertical): stiffness by the square, damping by the factor, so the damping ratios
        # stay.
        s_att = np.array([s, s, s_yaw])
        s_pos = np.array([sp, sp, sz])
        return cls(SEED000_KX * mass_ratio * s_pos * s_pos, SEED000_KV * mass_ratio * s_pos,
                   SEED000_KR * inertia_ratio * s_att ** 2, SEED000_KOMEGA * inertia_ratio * s_att)

    @classmethod
    def from_values(cls, default: "GeometricGains", **values) -> "GeometricGains":
        """``default`` with the given gains (scalars or 3-vectors) replaced."""
        fields = {k: as_gain_vector(v, k) for k, v in values.items() if v is not None}
        return cls(**{**default.__dict__, **fields})


@njit(cache=True)
def geometric_law(p, v, q, omega, flat_d, yaw, yaw_rate, yaw_acc, mass, inertia, gains, g,
                  limits):
    """Thrust (N), moment (N m), R_d and the desired rate in the body frame ``RᵀR_dΩ_d`` of
    the Lee 2010 controller.

    ``flat_d`` rows: desired position, velocity, acceleration, jerk, snap (NED);
    ``gains`` rows: k_x, k_v, k_R, k_Ω; ``limits``: tan(max tilt), max position error (m).
    """
    kx, kv, kr, komega = gains[0], gains[1], gains[2], gains[3]
    a_d, j_d, s_d = flat_d[2], flat_d[3], flat_d[4]
    r = quat_to_rotmat(q)
    e_x = p - flat_d[0]
    e_v = v - flat_d[1]
    feedforward = -mass * a_d
    feedforward[2] += mass * g
    a_vec, a_dot, a_ddot, f, _ = force_vector_derivatives(e_x, e_v, r, j_d, s_d, feedforward,
                                                       kx, kv, mass, g, limits[0], limits[1])
    r_d, omega_d, omega_d_dot = desired_attitude(a_vec, a_dot, a_ddot, yaw, yaw_rate, yaw_acc)
    e_r, e_omega = attitude_errors(r, omega, r_d, omega_d)
    moment = (-kr * e_r - komega * e_omega + cross(omega, inertia @ omega)
              - inertia @ omega_bar(r, omega, r_d, omega_d, omega_d_dot))
    return f, moment, r_d, omega - e_omega  # e_Ω = Ω − RᵀR_dΩ_d


class GeometricController(Controller):
    """Lee 2010 SE(3) controller with the belief's mass and inertia held fixed."""

    kind = "geometric"

    def __init__(self, belief: Airframe, gains: GeometricGains | None = None,
                 max_tilt_rad: float = DEFAULT_MAX_TILT_RAD,
                 max_position_error_m: float = DEFAULT_MAX_POSITION_ERROR_M) -> None:
        super().__init__(belief)
        if not 0.0 < max_tilt_rad < 0.5 * math.pi:
            raise ValueError(f"max tilt must be in (0, 90) degrees, got {math.degrees(max_tilt_rad)}")
        if not max_position_error_m > 0.0:
            raise ValueError(f"max position error must be positive, got {max_position_error_m}")
        self._limits = np.array([math.tan(max_tilt_rad), max_position_error_m])
        self.gains = gains or GeometricGains.scaled_for(belief)
        self._inertia = np.ascontiguousarray(belief.inertia_kg_m2)
        self._gains = self.gains.matrix()

    def update(self, t_s: float, state: VehicleState, reference: Reference) -> Command:
        f, moment, r_d, rate_ff = geometric_law(
            state.p_ned_m, state.v_ned_m_s, state.q_ned_frd, state.omega_frd_rad_s,
            reference.flat_ned, reference.yaw_rad, reference.yaw_rate_rad_s,
            reference.yaw_acc_rad_s2, self.belief.mass_kg, self._inertia, self._gains,
            GRAVITY_M_S2, self._limits)
        return Command(thrust_n=f, moment_frd_nm=moment, q_sp_ned_frd=rotmat_to_quat(r_d),
                       rate_ff_frd_rad_s=rate_ff)
