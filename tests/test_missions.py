"""The emulated autopilot's missions in-process: the transfer protocol's states, and flying
take-off, waypoints, speed changes, return to launch and landing (sitl_plant.firmware.mission)."""

from __future__ import annotations

import math

import numpy as np
import pymap3d

from companion.airframes import load_airframe
from companion.mavlink import mavlink
from sitl_plant.firmware.mission import RETRIES, RETRY_S, MissionItem, MissionTransfer
from sitl_plant.vehicle import SimulatedVehicle

RELATIVE = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
NAN = math.nan


def item(seq, command, north=0.0, east=0.0, alt=5.0, p1=0.0, p2=1.0, origin=None):
    lat = lon = 0.0
    if origin is not None:
        lat, lon, _ = pymap3d.ned2geodetic(north, east, 0.0, *origin)
    return MissionItem(seq, RELATIVE, command, 1, (p1, p2, 0.0, NAN), lat, lon, alt)


class Peer:
    """A client's end: what the vehicle sent it."""

    def __init__(self):
        self.sent = []

    def of(self, kind):
        return [m for m in self.sent if m.get_type() == kind]


def stamped(msg, system=255, component=190):
    msg._header = mavlink.MAVLink_header(msg.id, srcSystem=system, srcComponent=component)
    return msg


def transfer():
    committed = []
    t = MissionTransfer(1, lambda link, m: link.sent.append(m), committed.append)
    return t, committed


def test_an_upload_asks_for_each_item_and_commits_on_the_last():
    t, committed = transfer()
    peer = Peer()
    t.handle(peer, stamped(mavlink.MAVLink_mission_count_message(1, 1, 2, 0)), 0.0, [], 0)
    assert [m.seq for m in peer.of("MISSION_REQUEST_INT")] == [0]
    for seq in (0, 0, 1):  # a duplicate of item 0 is answered by asking for item 1 again
        t.handle(peer, stamped(item(seq, mavlink.MAV_CMD_NAV_WAYPOINT).message(1, 1, False)),
                 0.1, [], 0)
    assert [m.seq for m in peer.of("MISSION_REQUEST_INT")] == [0, 1, 1]
    assert peer.of("MISSION_ACK")[-1].type == mavlink.MAV_MISSION_ACCEPTED
    assert len(committed) == 1 and len(committed[0]) == 2


def test_an_unanswered_request_is_repeated_then_the_upload_cancelled():
    t, committed = transfer()
    peer = Peer()
    t.handle(peer, stamped(mavlink.MAVLink_mission_count_message(1, 1, 3, 0)), 0.0, [], 0)
    for k in range(1, RETRIES + 2):
        t.tick(k * RETRY_S)
    assert len(peer.of("MISSION_REQUEST_INT")) == 1 + RETRIES
    assert peer.of("MISSION_ACK")[-1].type == mavlink.MAV_MISSION_OPERATION_CANCELLED
    assert not committed


def test_a_second_client_is_refused_while_one_uploads():
    t, _ = transfer()
    a, b = Peer(), Peer()
    t.handle(a, stamped(mavlink.MAVLink_mission_count_message(1, 1, 3, 0)), 0.0, [], 0)
    t.handle(b, stamped(mavlink.MAVLink_mission_count_message(1, 1, 1, 0)), 0.0, [], 0)
    assert b.of("MISSION_ACK")[0].type == mavlink.MAV_MISSION_DENIED


def test_geofence_uploads_are_refused_as_unsupported():
    t, _ = transfer()
    peer = Peer()
    t.handle(peer, stamped(mavlink.MAVLink_mission_count_message(
        1, 1, 4, mavlink.MAV_MISSION_TYPE_FENCE)), 0.0, [], 0)
    assert peer.of("MISSION_ACK")[0].type == mavlink.MAV_MISSION_UNSUPPORTED


def fly(vehicle, seconds):
    reached = []
    ap = vehicle.autopilot
    for _ in range(int(seconds / vehicle.dt_s)):
        vehicle.tick()
        reached.extend(ap.reached)
        ap.reached.clear()
        if not ap.armed:
            break
    return reached


def test_the_vehicle_flies_a_mission_with_a_speed_change_and_returns_to_launch():
    v = SimulatedVehicle(load_airframe("seed000-quad"))
    ap = v.autopilot
    ap.params.set("RTL_RETURN_ALT", 8.0)
    o = v.home_geodetic
    ap.set_mission([item(0, mavlink.MAV_CMD_NAV_TAKEOFF),
                    MissionItem(1, mavlink.MAV_FRAME_MISSION, mavlink.MAV_CMD_DO_CHANGE_SPEED, 1,
                                (1.0, 2.0, -1.0, 0.0), 0.0, 0.0, 0.0),
                    item(2, mavlink.MAV_CMD_NAV_WAYPOINT, 8.0, 0.0, origin=o),
                    item(3, mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH)])
    ap.arm(0.0, True)
    assert ap.set_mode(0.0, 4, 4) == mavlink.MAV_RESULT_ACCEPTED
    reached = fly(v, 60.0)
    assert reached == [0, 1, 2, 3]
    assert not ap.armed and np.hypot(*v.plant.p_ned_m[:2]) < 0.5  # descended over home
    assert ap.mission_finished


def test_mission_mode_without_a_mission_is_denied():
    v = SimulatedVehicle(load_airframe("seed000-quad"))
    v.autopilot.arm(0.0, True)
    assert v.autopilot.set_mode(0.0, 4, 4) == mavlink.MAV_RESULT_DENIED
