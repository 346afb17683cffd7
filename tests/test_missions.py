"""The emulated autopilot's missions in-process: the transfer protocol's states, and flying
take-off, waypoints, speed changes, return to launch and landing (sitl_plant.firmware.mission)."""

from __future__ import annotations

import math

import numpy as np
import pymap3d
import pytest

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
    t = MissionTransfer(lambda link, m: link.sent.append(m), committed.append)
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


def test_the_route_heading_faces_the_waypoint_and_locks_inside_its_radius():
    """PX4's MPC_YAW_MODE 0 (and ArduCopter's WP_YAW_BEHAVIOR 1, 2): toward the waypoint while
    farther than the lock distance, then the heading is kept (None); 1 and 2 toward and away
    from home; an item's own yaw wins over the route's."""
    from sitl_plant.firmware.mission import MissionRunner, RouteHeading
    from sitl_plant.firmware.params import Parameters

    here, home = np.array([0.0, 0.0, -5.0]), np.array([0.0, -10.0, 0.0])
    east = np.array([0.0, 20.0, -5.0])
    face = RouteHeading("waypoint", on_return=False)
    assert face.yaw(here, east, home, 1.0) == math.pi / 2
    assert face.yaw(np.array([0.0, 19.5, -5.0]), east, home, 1.0) is None  # locked
    assert face.yaw(here, east, home, 1.0, returning=True) is None  # not on the return
    assert RouteHeading("home").yaw(here, east, home, 1.0) == -math.pi / 2
    assert RouteHeading("away").yaw(here, east, home, 1.0) == math.pi / 2
    assert RouteHeading().yaw(here, east, home, 1.0) is None

    o = (47.397742, 8.545594, 488.0)
    home_ned = np.zeros(3)
    runner = MissionRunner([item(0, mavlink.MAV_CMD_NAV_WAYPOINT, 0.0, 20.0, origin=o)],
                           Parameters(), o, home_ned, heading=face)
    assert runner.step(0.0, here, False).yaw == pytest.approx(math.pi / 2)  # geodesy: 1e-11
    own = MissionItem(0, RELATIVE, mavlink.MAV_CMD_NAV_WAYPOINT, 1, (0.0, 1.0, 0.0, 180.0),
                      *pymap3d.ned2geodetic(0.0, 20.0, 0.0, *o)[:2], 5.0)
    runner = MissionRunner([own], Parameters(), o, home_ned, heading=face)
    assert runner.step(0.0, here, False).yaw == pytest.approx(math.pi)


def test_a_mission_points_the_vehicle_along_its_legs():
    """Flown by the PX4 personality at the default MPC_YAW_MODE: east, then north, the turns
    within MPC_YAWRAUTO_MAX."""
    from companion.geometry import euler_from_quat

    v = SimulatedVehicle(load_airframe("seed000-quad"))
    ap = v.autopilot
    o = v.home_geodetic
    ap.set_mission([item(0, mavlink.MAV_CMD_NAV_TAKEOFF),
                    item(1, mavlink.MAV_CMD_NAV_WAYPOINT, 0.0, 15.0, origin=o),
                    item(2, mavlink.MAV_CMD_NAV_WAYPOINT, 15.0, 15.0, origin=o)])
    ap.arm(0.0, True)
    assert ap.set_mode(0.0, 4, 4) == mavlink.MAV_RESULT_ACCEPTED
    headings, legs = [], []
    for _ in range(int(30.0 / v.dt_s)):
        v.tick()
        headings.append(math.degrees(euler_from_quat(v.plant.q_ned_frd)[2]))
        legs.append(ap.mission_current)
        if ap.mission_finished:
            break
    headings, legs = np.array(headings), np.array(legs)
    rates = np.abs(np.diff(headings)) / v.dt_s
    assert rates.max() <= ap.params["MPC_YAWRAUTO_MAX"] * 1.05  # PEAK_RATE_TOL of test_firmware
    # Settled along each leg before its waypoint: east (90 deg), then north (0 deg).
    assert abs(headings[legs == 1][-1] - 90.0) < 2.0
    assert abs(headings[legs == 2][-1]) < 2.0


def test_a_reposition_without_the_change_mode_flag_leaves_the_mode_alone():
    """PX4's commander: MAV_DO_REPOSITION_FLAGS_CHANGE_MODE switches to Hold; without it the
    go-to is flown only in Hold already, answered ACCEPTED up to v1.14, UNSUPPORTED from
    v1.15."""
    from sitl_plant.firmware.core import ACCEPTED, UNSUPPORTED

    v = SimulatedVehicle(load_airframe("seed000-quad"))
    ap = v.autopilot
    ap.arm(0.0, True)
    ap.takeoff(0.0)
    fly(v, 1.0)
    assert ap.mode == "AUTO.TAKEOFF"
    lat, lon, _ = pymap3d.ned2geodetic(6.0, 0.0, 0.0, *v.home_geodetic)
    goal = MissionItem(0, RELATIVE, mavlink.MAV_CMD_NAV_WAYPOINT, 1, (math.inf, 0.0, 0.0, NAN),
                       lat, lon, 5.0)  # as the bridge makes it: held there for ever
    assert ap.reposition(v.t_s, goal, change_mode=False) == ACCEPTED
    assert ap.mode == "AUTO.TAKEOFF" and ap.runner is None  # no effect outside Hold
    fly(v, 6.0)
    assert ap.mode == "AUTO.LOITER"
    assert ap.reposition(v.t_s, goal, change_mode=False) == ACCEPTED  # in Hold: flown
    fly(v, 8.0)
    assert abs(v.plant.p_ned_m[0] - 6.0) < 0.1  # position hold, settled
    ap.version = (1, 15, 4)
    assert ap.reposition(v.t_s, goal, change_mode=False) == UNSUPPORTED
