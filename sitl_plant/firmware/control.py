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

from companion.geometry import quat_conjugate, quat_multiply, quat_positive, rotmat_to_quat
from companion.types import GRAVITY_M_S2
from sitl_plant.firmware.params import Parameters

E3 = np.array([0.0, 0.0, 1.0])


class YawSlew:
    """The heading setpoint of the position-controlled modes, moved toward the demanded yaw at
    no more than MPC_YAWRAUTO_MAX (PX4's auto yaw rate limit), with that rate fed forward, so a
    90 deg yaw change is a ramp the attitude loop follows instead of a step it overshoots."""

    def __init__(self) -> None:
        self.yaw: float | None = None

    def reset(self) -> None:
        self.yaw = None

    def update(self, target: float, heading: float, dt: float, max_rate_rad_s: float
               ) -> tuple[float, float]:
        """(yaw setpoint, its rate) for this step; starts from ``heading``."""
        if self.yaw is None:
            self.yaw = heading
        error = math.remainder(target - self.yaw, 2 * math.pi)
        step = max(-max_rate_rad_s * dt, min(max_rate_rad_s * dt, error))
        self.yaw = math.remainder(self.yaw + step, 2 * math.pi)
        return self.yaw, (step / dt if dt > 0 else 0.0)


class RateController:
    """Body-rate PID, normalised torque out."""

    def __init__(self, params: Parameters) -> None:
        self.params = params
        self.integral = np.zeros(3)
        self.prev_rate = None

    def reset(self) -> None:
        self.integral[:] = 0.0
        self.prev_rate = None

    def update(self, rate_sp: np.ndarray, rate: np.ndarray, dt: float, integrate: bool) -> np.ndarray:
        p = self.params
        kp = np.array([p["MC_ROLLRATE_P"], p["MC_PITCHRATE_P"], p["MC_YAWRATE_P"]])
        ki = np.array([p["MC_ROLLRATE_I"], p["MC_PITCHRATE_I"], p["MC_YAWRATE_I"]])
        kd = np.array([p["MC_ROLLRATE_D"], p["MC_PITCHRATE_D"], p["MC_YAWRATE_D"]])
        err = rate_sp - rate
        d_rate = np.zeros(3) if self.prev_rate is None or dt <= 0 else (rate - self.prev_rate) / dt
        self.prev_rate = rate.copy()
        if integrate and dt > 0:
            limit = p["MC_RR_INT_LIM"]
            self.integral = np.clip(self.integral + ki * err * dt, -limit, limit)
        return kp * err + self.integral - kd * d_rate


def attitude_rate_setpoint(q: np.ndarray, q_sp: np.ndarray, params: Parameters,
                           yaw_rate_ff: float = 0.0) -> np.ndarray:
    """Body-rate setpoint (rad/s) from the attitude error ``q⁻¹ ⊗ q_sp`` (short rotation)."""
    q_err = quat_positive(quat_multiply(quat_conjugate(q), q_sp))
    gains = np.array([params["MC_ROLL_P"], params["MC_PITCH_P"], params["MC_YAW_P"]])
    rate = 2.0 * gains * q_err[1:]
    rate[2] += yaw_rate_ff
    limits = np.radians([params["MC_ROLLRATE_MAX"], params["MC_PITCHRATE_MAX"],
                         params["MC_YAWRATE_MAX"]])
    return np.clip(rate, -limits, limits)


def attitude_from_thrust(thrust_ned: np.ndarray, yaw: float) -> np.ndarray:
    """``q_ned_frd`` whose body −z is along ``thrust_ned`` with heading ``yaw``."""
    n = np.linalg.norm(thrust_ned)
    b3 = -thrust_ned / n if n > 1e-9 else E3.copy()
    b1c = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    b2 = np.cross(b3, b1c)
    if np.linalg.norm(b2) < 1e-6:
        b2 = np.array([-math.sin(yaw), math.cos(yaw), 0.0])
    b2 /= np.linalg.norm(b2)
    b1 = np.cross(b2, b3)
    return rotmat_to_quat(np.column_stack([b1, b2, b3]))


class PositionController:
    """Position/velocity/acceleration setpoints to attitude and normalised thrust."""

    def __init__(self, params: Parameters) -> None:
        self.params = params
        self.vel_integral = np.zeros(3)
        self.prev_vel = None

    def reset(self) -> None:
        self.vel_integral[:] = 0.0
        self.prev_vel = None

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
            d_vel = np.zeros(3) if self.prev_vel is None or dt <= 0 else (v - self.prev_vel) / dt
            if integrate and dt > 0:
                self.vel_integral = np.clip(self.vel_integral + ki * err * dt, -5.0, 5.0)
            acc = acc + kp * err + self.vel_integral - kd * d_vel
        self.prev_vel = v.copy()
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

