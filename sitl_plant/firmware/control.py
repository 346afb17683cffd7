"""PX4-like cascaded multirotor control: position → velocity → acceleration/thrust →
attitude → body rates → normalised torque.

The structure and the parameter meanings follow PX4's ``mc_pos_control`` (P on position, PID
on velocity giving an acceleration, thrust vector scaled by MPC_THR_HOVER, tilt limited by
MPC_TILTMAX_AIR), ``mc_att_control`` (quaternion attitude error times MC_*_P, rates limited
by MC_*RATE_MAX) and ``mc_rate_control`` (PID per axis, derivative on the measurement,
integrator clamped). Normalised torque is in units of
:func:`companion.allocation.torque_authority`; normalised thrust 1 is all rotors at full thrust.
"""

from __future__ import annotations

import math

import numpy as np

from companion.geometry import (cross, dot, quat_conjugate, quat_multiply, quat_positive,
                               rotmat_to_quat)
from companion.types import GRAVITY_M_S2
from sitl_plant.firmware.params import Parameters

E3 = np.array([0.0, 0.0, 1.0])


class HeadingSmoothing:
    """The heading setpoint of the position-controlled modes, as PX4's auto modes move it
    (``lib/motion_planning/HeadingSmoothing``, MPC_YAWRAUTO_MAX and MPC_YAWRAUTO_ACC): toward
    the demanded yaw on the time-optimal profile whose rate stays within the rate limit and
    whose acceleration within the acceleration limit, the rate fed forward. It arrives at the
    demanded yaw with zero rate, so a 90 deg change is a smooth turn the attitude loop follows
    instead of a step (or a ramp that stops dead) it overshoots."""

    def __init__(self) -> None:
        self.yaw: float | None = None
        self.rate = 0.0

    def reset(self) -> None:
        self.yaw, self.rate = None, 0.0

    def update(self, target: float, heading: float, dt: float, max_rate_rad_s: float,
               max_accel_rad_s2: float) -> tuple[float, float]:
        """(yaw setpoint, its rate) for this step; starts from ``heading`` at rest."""
        if self.yaw is None:
            self.yaw, self.rate = heading, 0.0
        if dt <= 0:
            return self.yaw, self.rate
        accel_step = max_accel_rad_s2 * dt
        error = math.remainder(target - self.yaw, 2 * math.pi)
        # The fastest rate from which braking at the acceleration limit, one step at a time,
        # still stops at the target: the root of v^2 / 2a + v dt / 2 = |error|.
        stopping = math.sqrt(2.0 * max_accel_rad_s2 * abs(error) + (accel_step / 2) ** 2) \
            - accel_step / 2
        wanted = math.copysign(min(max_rate_rad_s, stopping), error)
        self.rate += max(-accel_step, min(accel_step, wanted - self.rate))
        if self.rate * error >= 0 and abs(self.rate) * dt >= abs(error) \
                and abs(self.rate) <= 2 * accel_step:
            # The last step (rounding leaves less than a braking step): land on the target.
            self.yaw, self.rate = math.remainder(target, 2 * math.pi), 0.0
        else:
            self.yaw = math.remainder(self.yaw + self.rate * dt, 2 * math.pi)
        return self.yaw, self.rate


AXES = ("ROLL", "PITCH", "YAW")
INTEGRATOR_LIMITS = ("MC_RR_INT_LIM", "MC_PR_INT_LIM", "MC_YR_INT_LIM")
I_FACTOR_RATE_RAD_S = math.radians(400.0)  # PX4's rate error at which the I gain reaches zero


class RateController:
    """Body-rate PID with feed-forward, normalised torque out, as PX4's ``RateControl``:
    ``K (P e + I ∫e − D ω̇) + FF ω_sp`` per axis with the MC_*RATE_K/P/I/D/FF gains. The
    integrator is clamped to MC_*_INT_LIM, integrates less for large errors (PX4's i_factor,
    against the bounce-back after a flip), and does not wind further into a saturated output."""

    def __init__(self, params: Parameters) -> None:
        self.params = params
        self.integral = np.zeros(3)
        self.prev_rate = None
        self._revision: int | None = None

    def reset(self) -> None:
        self.integral[:] = 0.0
        self.prev_rate = None

    def _gains(self) -> None:
        """The per-axis gain vectors, read again only when a parameter changed."""
        p = self.params
        if self._revision == p.revision:
            return
        self._revision = p.revision
        k = np.array([p[f"MC_{axis}RATE_K"] for axis in AXES])
        self._kp, self._ki, self._kd = (
            k * np.array([p[f"MC_{axis}RATE_{term}"] for axis in AXES]) for term in "PID")
        self._ff = np.array([p[f"MC_{axis}RATE_FF"] for axis in AXES])
        self._limit = np.array([p[name] for name in INTEGRATOR_LIMITS])

    def update(self, rate_sp: np.ndarray, rate: np.ndarray, dt: float, integrate: bool
               ) -> np.ndarray:
        self._gains()
        err = rate_sp - rate
        d_rate = np.zeros(3) if self.prev_rate is None or dt <= 0 else (rate - self.prev_rate) / dt
        self.prev_rate = rate.copy()
        torque = self._kp * err - self._kd * d_rate + self.integral + self._ff * rate_sp
        if integrate and dt > 0:
            growth = err * np.maximum(0.0, 1.0 - (err / I_FACTOR_RATE_RAD_S) ** 2)
            growth[(torque >= 1.0) & (growth > 0)] = 0.0  # saturated: do not wind up
            growth[(torque <= -1.0) & (growth < 0)] = 0.0
            self.integral = np.clip(self.integral + self._ki * growth * dt,
                                    -self._limit, self._limit)
        return torque


def attitude_rate_setpoint(q: np.ndarray, q_sp: np.ndarray, params: Parameters,
                           yaw_rate_ff: float = 0.0, yaw_rate_max: float | None = None
                           ) -> np.ndarray:
    """Body-rate setpoint (rad/s) from the attitude error ``q⁻¹ ⊗ q_sp`` (short rotation),
    within MC_*RATE_MAX, and the yaw rate within ``yaw_rate_max`` (rad/s) if given."""
    q_err = quat_positive(quat_multiply(quat_conjugate(q), q_sp))
    gains = np.array([params["MC_ROLL_P"], params["MC_PITCH_P"], params["MC_YAW_P"]])
    rate = 2.0 * gains * q_err[1:]
    rate[2] += yaw_rate_ff
    limits = np.radians([params["MC_ROLLRATE_MAX"], params["MC_PITCHRATE_MAX"],
                         params["MC_YAWRATE_MAX"]])
    if yaw_rate_max is not None:
        limits[2] = min(limits[2], yaw_rate_max)
    return np.clip(rate, -limits, limits)


def attitude_from_thrust(thrust_ned: np.ndarray, yaw: float) -> np.ndarray:
    """``q_ned_frd`` whose body −z is along ``thrust_ned`` with heading ``yaw``."""
    # companion.geometry's compiled cross and dot: numpy's cross costs more than the rest of
    # this function for 3-vectors.
    thrust_ned = np.asarray(thrust_ned, dtype=float)
    n = math.sqrt(dot(thrust_ned, thrust_ned))
    b3 = -thrust_ned / n if n > 1e-9 else E3.copy()
    b1c = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    b2 = cross(b3, b1c)
    if dot(b2, b2) < 1e-12:
        b2 = np.array([-math.sin(yaw), math.cos(yaw), 0.0])
    b2 /= math.sqrt(dot(b2, b2))
    b1 = cross(b2, b3)
    return rotmat_to_quat(np.column_stack((b1, b2, b3)))


class PositionController:
    """Position/velocity/acceleration setpoints to attitude and normalised thrust."""

    def __init__(self, params: Parameters) -> None:
        self.params = params
        self.vel_integral = np.zeros(3)
        self.prev_vel = None
        self.vel_derivative = np.zeros(3)

    def reset(self) -> None:
        self.vel_integral[:] = 0.0
        self.prev_vel = None
        self.vel_derivative[:] = 0.0

    def _differentiate(self, v: np.ndarray, dt: float) -> np.ndarray:
        """The velocity's derivative, low-passed at MPC_VELD_LP as PX4's BlockDerivative does:
        a raw difference of a noisy velocity at the control rate would put the noise, over
        dt, into the thrust (0.3 m/s of noise at 250 Hz: 100 m/s^2)."""
        if self.prev_vel is not None and dt > 0:
            raw = (v - self.prev_vel) / dt
            cutoff_hz = self.params["MPC_VELD_LP"]
            if cutoff_hz > 0:
                self.vel_derivative += (raw - self.vel_derivative) * (
                    dt / (dt + 1.0 / (2.0 * math.pi * cutoff_hz)))
            else:
                self.vel_derivative = raw
        self.prev_vel = v.copy()
        return self.vel_derivative

    def update(self, p: np.ndarray, v: np.ndarray, dt: float, pos_sp=None, vel_sp=None,
               acc_sp=None, yaw_sp: float = 0.0, integrate: bool = True
               ) -> tuple[np.ndarray, float]:
        """``(q_sp, thrust_normalised)``; any of the setpoints may be None (not controlled)."""
        pr = self.params
        vel_cmd = np.zeros(3) if vel_sp is None else np.array(vel_sp, dtype=float)
        if pos_sp is not None:
            gain = np.array([pr["MPC_XY_P"], pr["MPC_XY_P"], pr["MPC_Z_P"]])
            vel_cmd = vel_cmd + gain * (np.asarray(pos_sp) - p)
        horizontal = np.linalg.norm(vel_cmd[:2])
        if horizontal > pr["MPC_XY_VEL_MAX"]:
            vel_cmd[:2] *= pr["MPC_XY_VEL_MAX"] / horizontal
        vel_cmd[2] = min(max(vel_cmd[2], -pr["MPC_Z_VEL_MAX_UP"]), pr["MPC_Z_VEL_MAX_DN"])
        acc = np.zeros(3) if acc_sp is None else np.array(acc_sp, dtype=float)
        if pos_sp is not None or vel_sp is not None:
            kp = np.array([pr["MPC_XY_VEL_P_ACC"]] * 2 + [pr["MPC_Z_VEL_P_ACC"]])
            ki = np.array([pr["MPC_XY_VEL_I_ACC"]] * 2 + [pr["MPC_Z_VEL_I_ACC"]])
            kd = np.array([pr["MPC_XY_VEL_D_ACC"]] * 2 + [pr["MPC_Z_VEL_D_ACC"]])
            err = vel_cmd - v
            d_vel = self._differentiate(v, dt)
            if integrate and dt > 0:
                self.vel_integral = np.clip(self.vel_integral + ki * err * dt, -5.0, 5.0)
            acc = acc + kp * err + self.vel_integral - kd * d_vel
        else:
            self._differentiate(v, dt)
        # Thrust per unit acceleration: hover thrust balances g (PX4's MPC_THR_HOVER scaling).
        thrust_ned = (acc - GRAVITY_M_S2 * E3) * (pr["MPC_THR_HOVER"] / GRAVITY_M_S2)
        # Tilt limit: keep the horizontal part within MPC_TILTMAX_AIR of the vertical one.
        vertical = max(-thrust_ned[2], pr["MPC_THR_MIN"])
        thrust_ned[2] = -vertical
        max_h = vertical * math.tan(math.radians(pr["MPC_TILTMAX_AIR"]))
        h = np.linalg.norm(thrust_ned[:2])
        if h > max_h:
            thrust_ned[:2] *= max_h / h
        magnitude = min(float(np.linalg.norm(thrust_ned)), pr["MPC_THR_MAX"])
        return attitude_from_thrust(thrust_ned, yaw_sp), magnitude

