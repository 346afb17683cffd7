"""A minimal torque-mode offboard client: the reference peer for lockstep runs and benchmarks.

It listens on the offboard link with pymavlink, keeps only the state message
(ATTITUDE_QUATERNION, at the control rate) and LOCAL_POSITION_NED, arms, switches to
OFFBOARD and answers every state message with one SET_ACTUATOR_CONTROL_TARGET: a PD hover on
altitude and attitude, a pure function of the last state, so two runs of a lockstep vehicle
are identical. Commands are sent before the setpoint that answers a state (see
:mod:`sitl_plant.serve`).
"""

from __future__ import annotations

import time

import numpy as np

from companion.mavlink import mavlink

OFF_STREAMS = (mavlink.MAVLINK_MSG_ID_ATTITUDE, mavlink.MAVLINK_MSG_ID_HIGHRES_IMU,
               mavlink.MAVLINK_MSG_ID_ODOMETRY, mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
               mavlink.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS, mavlink.MAVLINK_MSG_ID_GPS_RAW_INT,
               mavlink.MAVLINK_MSG_ID_BATTERY_STATUS, mavlink.MAVLINK_MSG_ID_SYSTEM_TIME)


def torque_controls(q, rates, z, vz, z_target, hover):
    """Normalised (roll, pitch, yaw, thrust): PD on attitude (level, yaw 0) and altitude."""
    w, x, y, zq = q
    sign = 1.0 if w >= 0 else -1.0
    att = -2.0 * sign * np.array([x, y, zq])  # small-angle attitude error, level target
    torque = 0.5 * att - 0.08 * np.asarray(rates)
    thrust = hover + 0.08 * (z - z_target) + 0.1 * vz  # NED: below target -> more thrust
    return [float(torque[0]), float(torque[1]), float(torque[2]), float(min(max(thrust, 0), 1))]


def fly(conn, system_id: int, duration_s: float, control_rate_hz: float = 250.0,
        z_target: float = -2.0, hover: float = 0.5) -> float:
    """Fly ``duration_s`` of simulation time; returns simulated seconds per wall second."""
    mav = conn.mav
    for mid in OFF_STREAMS:
        mav.command_long_send(system_id, 1, 511, 0, mid, -1, 0, 0, 0, 0, 0)
    mav.command_long_send(system_id, 1, 511, 0, mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION,
                          1e6 / control_rate_hz, 0, 0, 0, 0, 0)
    z = vz = 0.0
    answered = 0
    start_ms = None
    wall0 = time.perf_counter()
    while True:
        msg = conn.recv_match(type=["ATTITUDE_QUATERNION", "LOCAL_POSITION_NED"], blocking=True,
                              timeout=5.0)
        if msg is None:
            raise TimeoutError("the vehicle stopped sending its state")
        if msg.get_type() == "LOCAL_POSITION_NED":
            z, vz = msg.z, msg.vz
            continue
        if start_ms is None:
            start_ms = msg.time_boot_ms
        elapsed = (msg.time_boot_ms - start_ms) / 1000.0
        if answered == 5:  # a few setpoints streamed: arm, then OFFBOARD (before the setpoint)
            mav.command_long_send(system_id, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
            mav.command_long_send(system_id, 1, 176, 0, 1, 6, 0, 0, 0, 0, 0)
        controls = torque_controls((msg.q1, msg.q2, msg.q3, msg.q4),
                                   (msg.rollspeed, msg.pitchspeed, msg.yawspeed), z, vz,
                                   z_target, hover)
        mav.set_actuator_control_target_send(0, 0, system_id, 1, controls + [0.0] * 4)
        answered += 1
        if elapsed >= duration_s:
            return elapsed / (time.perf_counter() - wall0)
