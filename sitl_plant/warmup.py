"""Warm the served vehicle up before it announces itself: fly a throwaway copy through every path.

The physics, the sensors and the firmware call compiled kernels; numba builds each (or loads it
from its cache) on the first call with a new signature. With a cold cache that took seconds on
the vehicle's first steps, after its first HEARTBEAT: a client that had seen the HEARTBEAT
heard nothing for longer than a link timeout. :func:`warm_up` runs a copy of the vehicle (same
airframe, firmware, rates and sensors) through everything a flight does: disarmed and armed on
the ground, take-off, hold, every offboard setpoint kind (rates, attitude, local position,
velocity and acceleration in both frames, actuator controls), a payload, wind, landing, and
every telemetry message. The copy's links are never opened, so nothing goes on the wire. The
served vehicle is untouched; ``sitl-plant serve`` checks at exit that nothing compiled after
this (:mod:`companion.compiled`).
"""

from __future__ import annotations

import math

import numpy as np

from companion.mavlink import mavlink
from companion.types import GRAVITY_M_S2
from sitl_plant import telemetry
from sitl_plant.bridge import Bridge
from sitl_plant.physics.events import Event, apply_event
from sitl_plant.vehicle import SimulatedVehicle

SETPOINT_S = 0.3  # of each setpoint kind: long enough for the rate loop's every branch
TAKEOFF_S = 1.5
STREAM_LOSS_MAX_S = 60.0  # simulated; bounds the wait for the firmware's setpoint timeout


def _setpoints(t_ms: int, q_hover: np.ndarray, hover: float) -> list:
    """One message of each offboard setpoint kind the vehicle takes."""
    local, body = mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_BODY_NED
    ignore_attitude, ignore_rates = 128, 7
    pos_only, vel_only, acc_only = 0b110111111000, 0b110111000111, 0b110000111111
    return [
        mavlink.MAVLink_set_attitude_target_message(t_ms, 1, 1, ignore_attitude, [1, 0, 0, 0],
                                                    0.1, -0.1, 0.2, hover),
        mavlink.MAVLink_set_attitude_target_message(t_ms, 1, 1, ignore_rates, list(q_hover),
                                                    0.0, 0.0, 0.0, hover),
        mavlink.MAVLink_set_attitude_target_message(t_ms, 1, 1, 3, list(q_hover), 0.0, 0.0,
                                                    0.3, hover),  # attitude + yaw rate
        mavlink.MAVLink_set_position_target_local_ned_message(
            t_ms, 1, 1, local, pos_only, 0.1, 0.0, -1.0, 0, 0, 0, 0, 0, 0, 0.1, 0),
        mavlink.MAVLink_set_position_target_local_ned_message(
            t_ms, 1, 1, body, vel_only, 0, 0, 0, 0.2, 0.1, 0.0, 0, 0, 0, 0, 0.1),
        mavlink.MAVLink_set_position_target_local_ned_message(
            t_ms, 1, 1, local, acc_only, 0, 0, 0, 0, 0, 0, 0.1, 0.0, 0.0, 0, 0),
        mavlink.MAVLink_set_position_target_local_ned_message(
            t_ms, 1, 1, body, 0b110000000000, 0.1, 0.0, 0.0, 0.1, 0.0, 0.0, 0.0, 0.1, 0.0, 0, 0),
        mavlink.MAVLink_set_actuator_control_target_message(
            t_ms * 1000, 0, 1, 1, [0.01, -0.01, 0.01, hover, 0, 0, 0, 0]),
    ]


def warm_up(vehicle: SimulatedVehicle) -> None:
    """Run a throwaway copy of ``vehicle`` through every path a flight takes."""
    copy = SimulatedVehicle(vehicle.plant.airframe, 1.0 / vehicle.dt_s,
                            1.0 / vehicle.plant.dt_s, sensors=vehicle.sensors.cfg,
                            firmware=type(vehicle.autopilot))
    bridge = Bridge(copy, ground_truth=True)  # never opened: what it sends goes nowhere
    ap = copy.autopilot

    def fly(seconds: float, messages=()) -> None:
        for _ in range(max(1, round(seconds / copy.dt_s))):
            for msg in messages:
                bridge.handle(bridge.offboard, msg)
            bridge.tick(copy.t_s)
            copy.tick()

    def command(cmd: int, *params: float) -> None:
        p = [*params, *[math.nan] * (7 - len(params))]
        bridge.command(bridge.offboard, cmd, p)

    fly(0.1)  # disarmed on the ground
    ap._set_mode(ap.external_mode, copy.t_s)  # ArduPilot takes off only in GUIDED
    command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    fly(0.1)  # armed, idling
    command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, 1.0)
    fly(TAKEOFF_S)
    hover = copy.plant.mass_kg * GRAVITY_M_S2 / copy.plant.airframe.thrust_max_n
    q_now = copy.state.q_ned_frd.copy()
    ap._set_mode(ap.external_mode, copy.t_s)
    for options in ap.warm_up_params:  # parameters that select other code paths
        for name, value in options.items():
            ap.params.set(name, value)
        for msg in _setpoints(copy.time_boot_ms, q_now, hover):
            fly(SETPOINT_S, [msg])
    while ap.offboard_available(copy.t_s) and copy.t_s < STREAM_LOSS_MAX_S:
        fly(copy.dt_s)  # the stream stops: the firmware's setpoint-timeout path
    fly(SETPOINT_S)
    for event in (Event(copy.t_s, "payload", payload_mass_kg=0.01 * copy.plant.mass_kg,
                        payload_offset_frd_m=np.array([0.01, 0.0, 0.0])),
                  Event(copy.t_s, "wind", wind_velocity_ned_m_s=np.array([1.0, 0.0, 0.0]),
                        wind_force_ned_n=np.zeros(3)),
                  Event(copy.t_s, "motor", motor_index=0, motor_efficiency=0.99)):
        apply_event(copy.plant, event)
    fly(SETPOINT_S)
    command(mavlink.MAV_CMD_NAV_LAND)
    fly(2 * SETPOINT_S)
    for build in telemetry.STREAMS.values():  # including those no link streams by default
        build(copy) if build is not telemetry.sys_status else build(copy, bridge.counters())
    telemetry.heartbeat(copy)
    telemetry.autopilot_version(copy)
