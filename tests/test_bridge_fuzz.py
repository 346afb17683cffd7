"""Fuzzing the vehicle's MAVLink endpoint in-process: 100 000 random and mutated frames.

The frames go straight into the links' ``datagram_received`` (no socket drops any), the vehicle
flies between bursts, and afterwards it still hovers and still answers a command.
"""

from __future__ import annotations

import math
import random

import numpy as np
import pytest

from companion.airframes import load_airframe
from companion.geometry import quat_from_euler
from companion.mavlink import codec, encode, mavlink
from sitl_plant.bridge import Bridge
from sitl_plant.vehicle import SimulatedVehicle

FRAMES = 100_000


class Capture:
    """A stand-in transport that keeps what the vehicle sends."""

    def __init__(self):
        self.sent = []

    def sendto(self, data, addr):
        self.sent.append(data)

    def is_closing(self):
        return False


def valid_frames(sender):
    """Well-formed frames of the kinds clients send, to be mutated."""
    return [
        encode(sender, mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3)),
        encode(sender, mavlink.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)),
        encode(sender, mavlink.MAVLink_command_long_message(1, 1, 176, 0, 1, 6, 0, 0, 0, 0, 0)),
        encode(sender, mavlink.MAVLink_set_attitude_target_message(
            0, 1, 1, 128, [1, 0, 0, 0], 0.1, 0.0, 0.2, 0.5)),
        encode(sender, mavlink.MAVLink_set_position_target_local_ned_message(
            0, 1, 1, 1, 2552, 1, 2, -3, 0, 0, 0, 0, 0, 0, 0.5, 0)),
        encode(sender, mavlink.MAVLink_set_actuator_control_target_message(
            0, 0, 1, 1, [0.1, 0, 0, 0.5, 0, 0, 0, 0])),
        encode(sender, mavlink.MAVLink_param_set_message(1, 1, b"MPC_XY_P", 1.0, 9)),
        encode(sender, mavlink.MAVLink_param_request_list_message(1, 1)),
        encode(sender, mavlink.MAVLink_file_transfer_protocol_message(0, 1, 1, [0] * 251)),
    ]


def test_hundred_thousand_bad_frames_do_not_stop_the_vehicle():
    vehicle = SimulatedVehicle(load_airframe("generic-quad-x"))
    bridge = Bridge(vehicle)
    for link in bridge.links:
        link.transport = Capture()
    ap = vehicle.autopilot
    ap.arm(0.0, True)
    ap.takeoff(0.0)
    for _ in range(1500):  # 6 s: up to the take-off altitude and holding
        bridge.tick(vehicle.t_s)
        vehicle.tick()
    hover_z = float(vehicle.plant.p_ned_m[2])
    rng = random.Random(2024)
    frames = valid_frames(codec(255, 190))
    for i in range(FRAMES):
        kind = i % 4
        if kind == 0:
            data = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 280)))
        elif kind == 1:
            f = rng.choice(frames)
            data = f[: rng.randrange(1, len(f))]
        elif kind == 2:
            f = bytearray(rng.choice(frames))
            for _ in range(rng.randrange(1, 4)):
                f[rng.randrange(len(f))] = rng.randrange(256)
            data = bytes(f)
        else:  # several frames glued, one of them corrupted
            parts = [bytearray(rng.choice(frames)) for _ in range(3)]
            parts[1][rng.randrange(len(parts[1]))] ^= 0xFF
            data = b"".join(parts)
        link = bridge.links[i % 2]
        link.datagram_received(data, ("127.0.0.1", 14540))
        if i % 200 == 0:
            bridge.tick(vehicle.t_s)
            vehicle.tick()
            assert np.all(np.isfinite(vehicle.plant.x))
    assert sum(link.bad_frames for link in bridge.links) > FRAMES / 4
    # Still flying: airborne, upright, not far from where it was (mutated setpoints may have
    # moved it, and then the offboard-loss failsafe holds it).
    for _ in range(1000):
        bridge.tick(vehicle.t_s)
        vehicle.tick()
    assert vehicle.plant.p_ned_m[2] < -0.5 and not vehicle.plant.landed
    assert abs(vehicle.plant.p_ned_m[2] - hover_z) < 5.0
    # Still answering.
    capture = bridge.offboard.transport
    capture.sent.clear()
    bridge.offboard.datagram_received(frames[1], ("127.0.0.1", 14540))
    acks = [m for d in capture.sent for m in (codec(1, 1).parse_buffer(d) or [])
            if m.get_type() == "COMMAND_ACK"]
    assert acks and acks[0].command == 400


def test_body_frame_velocity_setpoints_follow_the_heading():
    vehicle = SimulatedVehicle(load_airframe("generic-quad-x"))
    vehicle.plant.reset([0, 0, 0], np.zeros(3), quat_from_euler(0.0, 0.0, math.pi / 2),
                        np.zeros(3), on_ground=True)  # heading east
    vehicle.tick()  # senses the new attitude at its end...
    vehicle.tick()  # ...which the firmware then reads
    bridge = Bridge(vehicle)
    for link in bridge.links:
        link.transport = Capture()
    frame = encode(codec(255, 190), mavlink.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, mavlink.MAV_FRAME_BODY_NED, 0b0000_1111_1100_0111, 0, 0, 0, 1.0, 0, 0, 0, 0,
        0, 0, 0))
    bridge.offboard.datagram_received(frame, ("127.0.0.1", 14540))
    np.testing.assert_allclose(vehicle.autopilot.setpoint.velocity, [0.0, 1.0, 0.0], atol=1e-12)


def test_ground_truth_stream_carries_the_plant_state():
    vehicle = SimulatedVehicle(load_airframe("generic-quad-x"))
    bridge = Bridge(vehicle, ground_truth=True)
    for link in bridge.links:
        link.transport = Capture()
    vehicle.plant.x[0:3] = [1.0, 2.0, -3.0]
    bridge.tick(vehicle.t_s)
    decoder = codec(1, 1)
    truth = [m for d in bridge.offboard.transport.sent for m in (decoder.parse_buffer(d) or [])
             if m.get_type() == "HIL_STATE_QUATERNION"]
    gcs = [m for d in bridge.gcs.transport.sent for m in (codec(1, 1).parse_buffer(d) or [])
           if m.get_type() == "HIL_STATE_QUATERNION"]
    assert len(truth) == 1 and not gcs  # offboard link only
    home_alt = vehicle.home_geodetic[2]
    assert truth[0].alt == pytest.approx((home_alt + 3.0) * 1000, abs=2)


def test_a_truncated_frame_does_not_swallow_the_next_datagram():
    vehicle = SimulatedVehicle(load_airframe("generic-quad-x"))
    bridge = Bridge(vehicle)
    link = bridge.offboard
    link.transport = Capture()
    sender = codec(255, 190)
    ping = encode(sender, mavlink.MAVLink_command_long_message(1, 1, 512, 0, 148, 0, 0, 0, 0,
                                                               0, 0))  # AUTOPILOT_VERSION
    for _ in range(20):  # each a frame cut short, then a good request in its own datagram
        link.datagram_received(ping[:len(ping) // 2], ("127.0.0.1", 14540))
        link.datagram_received(ping, ("127.0.0.1", 14540))
    reader = codec(1, 1)
    acks = [m for data in link.transport.sent for m in reader.parse_buffer(data) or []
            if m.get_type() == "COMMAND_ACK"]
    assert len(acks) == 20 and link.bad_frames == 20
