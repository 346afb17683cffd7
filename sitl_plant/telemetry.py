"""MAVLink messages describing the simulated vehicle, as PX4 SITL sends them.

Every builder takes the :class:`~sitl_plant.vehicle.SimulatedVehicle` and returns a pymavlink
message; units and frames are MAVLink's (NED, body FRD, quaternion w-x-y-z body to NED,
time_boot_ms / time_usec on the simulation clock). ODOMETRY uses ``frame_id = LOCAL_NED`` and
``child_frame_id = LOCAL_NED`` (velocity in NED), as current PX4 does.
"""

from __future__ import annotations

import math

import numpy as np
import pymap3d

from companion.geometry import euler_from_quat
from companion.mavlink import MAV_TYPE_QUADROTOR, mavlink

# SYS_STATUS sensor bits: gyro, accel, mag, absolute pressure, GPS, local and global position
# (PX4 health-check bits MAVSDK reads), pre-arm check.
SENSORS = (mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
           | mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG | mavlink.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
           | mavlink.MAV_SYS_STATUS_SENSOR_GPS | mavlink.MAV_SYS_STATUS_PREARM_CHECK)
CAPABILITIES = (mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
                | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | mavlink.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
                | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT)


def heartbeat(v) -> mavlink.MAVLink_heartbeat_message:
    ap = v.autopilot
    status = mavlink.MAV_STATE_ACTIVE if ap.armed else mavlink.MAV_STATE_STANDBY
    return mavlink.MAVLink_heartbeat_message(MAV_TYPE_QUADROTOR, ap.autopilot_id, ap.base_mode,
                                             ap.custom_mode, status, 3)


def sys_status(v, counters=None):
    """SYS_STATUS; errors_count1..3 carry the link's rejection counters (signatures, bad
    frames, refused setpoints), saturated at 65535."""
    mv = int(v.battery.voltage_v * 1000)
    c = counters or {}
    e1, e2, e3 = (min(int(c.get(k, 0)), 65535) for k in ("signature_rejects", "bad_frames",
                                                         "rejected_setpoints"))
    return mavlink.MAVLink_sys_status_message(SENSORS, SENSORS, SENSORS, 250, mv,
                                              int(v.battery.current_a * 100),
                                              int(v.battery.remaining * 100), 0, 0, e1, e2, e3, 0)


def attitude(v):
    roll, pitch, yaw = euler_from_quat(v.state.q_ned_frd)
    w = v.state.omega_frd_rad_s
    return mavlink.MAVLink_attitude_message(v.time_boot_ms, roll, pitch, yaw, w[0], w[1], w[2])


def attitude_quaternion(v):
    q, w = v.state.q_ned_frd, v.state.omega_frd_rad_s
    return mavlink.MAVLink_attitude_quaternion_message(v.time_boot_ms, q[0], q[1], q[2], q[3],
                                                       w[0], w[1], w[2], [0.0, 0.0, 0.0, 0.0])


def local_position_ned(v):
    p, vel = v.state.p_ned_m, v.state.v_ned_m_s
    return mavlink.MAVLink_local_position_ned_message(v.time_boot_ms, p[0], p[1], p[2],
                                                      vel[0], vel[1], vel[2])


def geodetic(v, p_ned):
    lat, lon, alt = pymap3d.ned2geodetic(p_ned[0], p_ned[1], p_ned[2], *v.home_geodetic)
    return int(round(lat * 1e7)), int(round(lon * 1e7)), alt


def global_position_int(v):
    p, vel = v.state.p_ned_m, v.state.v_ned_m_s
    lat, lon, alt = geodetic(v, p)
    rel = -(p[2] - v.autopilot.home_ned_m[2])
    hdg = int(round(math.degrees(euler_from_quat(v.state.q_ned_frd)[2]) % 360.0 * 100))
    return mavlink.MAVLink_global_position_int_message(
        v.time_boot_ms, lat, lon, int(alt * 1000), int(rel * 1000), int(vel[0] * 100),
        int(vel[1] * 100), int(vel[2] * 100), hdg)


def gps_raw_int(v):
    lat, lon, alt = geodetic(v, v.state.p_ned_m)
    speed = float(np.hypot(*v.state.v_ned_m_s[:2]))
    cog = int(math.degrees(math.atan2(v.state.v_ned_m_s[1], v.state.v_ned_m_s[0])) % 360 * 100)
    return mavlink.MAVLink_gps_raw_int_message(v.time_usec, 3, lat, lon, int(alt * 1000), 80, 120,
                                               int(speed * 100), cog, 12)


def home_position(v):
    h = v.autopilot.home_ned_m
    lat, lon, alt = geodetic(v, h)
    return mavlink.MAVLink_home_position_message(lat, lon, int(alt * 1000), h[0], h[1], h[2],
                                                 [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0,
                                                 v.time_usec)


def extended_sys_state(v):
    return mavlink.MAVLink_extended_sys_state_message(mavlink.MAV_VTOL_STATE_UNDEFINED,
                                                      v.autopilot.landed_state)


def battery_status(v):
    b = v.battery
    cells = int(v.autopilot.params["BAT1_N_CELLS"])
    volts = [int(b.voltage_v / cells * 1000)] * min(cells, 10) + [65535] * (10 - min(cells, 10))
    return mavlink.MAVLink_battery_status_message(
        0, mavlink.MAV_BATTERY_FUNCTION_ALL, mavlink.MAV_BATTERY_TYPE_LIPO, 2500, volts,
        int(b.current_a * 100), int(b.consumed_mah), -1, int(b.remaining * 100))


def highres_imu(v):
    """The sensed IMU: gyro and accelerometer with the scenario's noise and biases."""
    f = v.state.specific_force_frd_m_s2
    w = v.state.omega_frd_rad_s
    return mavlink.MAVLink_highres_imu_message(v.time_usec, f[0], f[1], f[2], w[0], w[1], w[2],
                                               0.2, 0.0, 0.4, 1013.0, 0.0, float(-v.state.p_ned_m[2]),
                                               25.0, 0x1FFF)


def actuator_output_status(v):
    """The motor outputs, stamped when the firmware computed them (they hold from then)."""
    outputs = list(map(float, v.autopilot.outputs)) + [0.0] * (32 - len(v.autopilot.outputs))
    return mavlink.MAVLink_actuator_output_status_message(v.outputs_time_usec,
                                                          len(v.autopilot.outputs),
                                                          outputs)


def servo_output_raw(v):
    """ArduPilot's motor outputs: PWM µs, 1000 (stopped) to 2000 (full), first 8 channels,
    stamped when computed."""
    pwm = [int(round(1000 + 1000 * min(max(u, 0.0), 1.0))) for u in v.autopilot.outputs[:8]]
    pwm += [0] * (16 - len(pwm))
    return mavlink.MAVLink_servo_output_raw_message(v.outputs_time_usec & 0xFFFFFFFF, 0, *pwm)


def odometry(v):
    s = v.state
    nan21 = [math.nan] * 21
    return mavlink.MAVLink_odometry_message(
        v.time_usec, mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_LOCAL_NED, s.p_ned_m[0],
        s.p_ned_m[1], s.p_ned_m[2], list(map(float, s.q_ned_frd)), s.v_ned_m_s[0], s.v_ned_m_s[1],
        s.v_ned_m_s[2], s.omega_frd_rad_s[0], s.omega_frd_rad_s[1], s.omega_frd_rad_s[2], nan21,
        nan21, 0, mavlink.MAV_ESTIMATOR_TYPE_NAIVE, 100)


def system_time(v):
    return mavlink.MAVLink_system_time_message(0, v.time_boot_ms)


def hil_state_quaternion(v):
    """Ground truth (the plant's state, not the sensors'), as PX4 SITL can stream it."""
    p = v.plant
    lat, lon, alt = geodetic(v, p.p_ned_m)
    vel = p.v_ned_m_s
    acc_mg = [int(round(a / 9.80665 * 1000)) for a in v.specific_force_frd_m_s2]
    speed = int(round(float(np.linalg.norm(vel)) * 100))
    w = p.omega_frd_rad_s
    return mavlink.MAVLink_hil_state_quaternion_message(
        v.time_usec, list(map(float, p.q_ned_frd)), w[0], w[1], w[2], lat, lon, int(alt * 1000),
        int(vel[0] * 100), int(vel[1] * 100), int(vel[2] * 100), speed, speed, *acc_mg)


def firmware_version_word(version: tuple[int, int, int]) -> int:
    """``flight_sw_version`` as PX4 and ArduPilot pack it: major, minor, patch, release type
    (FIRMWARE_VERSION_TYPE_OFFICIAL) one byte each."""
    major, minor, patch = version
    return (major << 24) | (minor << 16) | (patch << 8) | mavlink.FIRMWARE_VERSION_TYPE_OFFICIAL


def autopilot_version(v):
    return mavlink.MAVLink_autopilot_version_message(
        CAPABILITIES, firmware_version_word(v.autopilot.version), 0, 0, 0, [0] * 8, [0] * 8,
        [0] * 8, 0, 0, 0)


def mission_current(v):
    """MISSION_CURRENT: the current item, the count, and the mission's state (MISSION_STATE)."""
    ap = v.autopilot
    if not ap.mission:
        state = mavlink.MISSION_STATE_NO_MISSION
    elif ap.mission_runner is not None:
        state = mavlink.MISSION_STATE_ACTIVE
    elif ap.mission_finished:
        state = mavlink.MISSION_STATE_COMPLETE
    else:
        state = mavlink.MISSION_STATE_NOT_STARTED
    return mavlink.MAVLink_mission_current_message(ap.mission_current, len(ap.mission), state)


STREAMS = {
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: sys_status,
    mavlink.MAVLINK_MSG_ID_ATTITUDE: attitude,
    mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: attitude_quaternion,
    mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: local_position_ned,
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: global_position_int,
    mavlink.MAVLINK_MSG_ID_GPS_RAW_INT: gps_raw_int,
    mavlink.MAVLINK_MSG_ID_HOME_POSITION: home_position,
    mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: extended_sys_state,
    mavlink.MAVLINK_MSG_ID_BATTERY_STATUS: battery_status,
    mavlink.MAVLINK_MSG_ID_HIGHRES_IMU: highres_imu,
    mavlink.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS: actuator_output_status,
    mavlink.MAVLINK_MSG_ID_ODOMETRY: odometry,
    mavlink.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: servo_output_raw,
    mavlink.MAVLINK_MSG_ID_SYSTEM_TIME: system_time,
    mavlink.MAVLINK_MSG_ID_MISSION_CURRENT: mission_current,
    mavlink.MAVLINK_MSG_ID_HIL_STATE_QUATERNION: hil_state_quaternion,  # off unless asked
}
GROUND_TRUTH_RATE_HZ = 50

# Default stream rates (Hz) per link, after PX4 SITL's onboard and normal modes.
OFFBOARD_RATES = {
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: 2, mavlink.MAVLINK_MSG_ID_ATTITUDE: 20,
    mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 50, mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 30,
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 10, mavlink.MAVLINK_MSG_ID_GPS_RAW_INT: 2,
    mavlink.MAVLINK_MSG_ID_HOME_POSITION: 0.5, mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 2,
    mavlink.MAVLINK_MSG_ID_BATTERY_STATUS: 1, mavlink.MAVLINK_MSG_ID_HIGHRES_IMU: 50,
    mavlink.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS: 10, mavlink.MAVLINK_MSG_ID_ODOMETRY: 30,
    mavlink.MAVLINK_MSG_ID_SYSTEM_TIME: 1, mavlink.MAVLINK_MSG_ID_MISSION_CURRENT: 1,
}
GCS_RATES = {k: min(r, 10) for k, r in OFFBOARD_RATES.items()}
