"""Missions on the served vehicle with unmodified clients: MAVSDK uploads a plan over the MAVLink
mission protocol, starts it and the vehicle flies it (PX4 AUTO.MISSION), reporting each item
reached; the protocol's refusals and download, with pymavlink."""

from __future__ import annotations

import math
import threading

import pymap3d
from mavsdk import ComponentType, Configuration, Mavsdk
from mavsdk.plugins.action import Action
from mavsdk.plugins.mission_raw import MissionItem, MissionRaw
from mavsdk.plugins.telemetry import FlightMode, LandedState, Telemetry

from companion.mavlink import mavlink
from sitl_plant.vehicle import PX4_SITL_HOME
from tests.sitl_server import GCS_PEER, OFFBOARD_PEER, pymavlink_link, sitl, worker_instance
from tests.test_sitl_mavsdk import wait_for

INSTANCE = worker_instance(6)
SPEED = 4.0
ALTITUDE_M = 5.0
ACCEPTANCE_M = 1.0  # each waypoint's own acceptance radius (param 2)
SQUARE_NE_M = [(10.0, 0.0), (10.0, 10.0), (0.0, 10.0), (0.0, 0.0)]
RELATIVE = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
NAN = float("nan")


def global_int(north_m: float, east_m: float) -> tuple[int, int]:
    lat0, lon0, h0 = PX4_SITL_HOME
    lat, lon, _ = pymap3d.ned2geodetic(north_m, east_m, 0.0, lat0, lon0, h0)
    return int(round(lat * 1e7)), int(round(lon * 1e7))


def plan() -> list[MissionItem]:
    """Take off to 5 m, the four corners of a 10 m square (2 s hold at the second), land."""
    items = [MissionItem(0, RELATIVE, mavlink.MAV_CMD_NAV_TAKEOFF, 1, 1, 0, 0, 0, NAN, 0, 0,
                         ALTITUDE_M, 0)]
    for i, (n, e) in enumerate(SQUARE_NE_M, start=1):
        x, y = global_int(n, e)
        items.append(MissionItem(i, RELATIVE, mavlink.MAV_CMD_NAV_WAYPOINT, 0, 1,
                                 2.0 if i == 2 else 0.0, ACCEPTANCE_M, 0, NAN, x, y, ALTITUDE_M,
                                 0))
    items.append(MissionItem(len(items), RELATIVE, mavlink.MAV_CMD_NAV_LAND, 0, 1, 0, 0, 0, NAN,
                             0, 0, 0.0, 0))
    return items


def test_mavsdk_uploads_a_mission_and_the_vehicle_flies_it_to_landing():
    with sitl(INSTANCE, SPEED):
        gcs = pymavlink_link(GCS_PEER + INSTANCE)
        reached, stop = [], threading.Event()

        def listen():
            while not stop.is_set():
                msg = gcs.recv_match(type=["MISSION_ITEM_REACHED", "GLOBAL_POSITION_INT"],
                                     blocking=True, timeout=0.2)
                if msg is not None and msg.get_type() == "MISSION_ITEM_REACHED":
                    reached.append(msg.seq)

        listener = threading.Thread(target=listen, daemon=True)
        listener.start()
        drone = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        drone.add_any_connection(f"udpin://0.0.0.0:{OFFBOARD_PEER + INSTANCE}")
        system = drone.first_autopilot(15.0)
        tel, act, missions = Telemetry(system), Action(system), MissionRaw(system)
        try:
            items = plan()
            missions.upload_mission(items)
            downloaded = missions.download_mission()
            assert [m.command for m in downloaded] == [m.command for m in items]
            assert [(m.x, m.y) for m in downloaded] == [(m.x, m.y) for m in items]
            assert wait_for(lambda: tel.health().is_armable)
            act.arm()
            assert wait_for(tel.armed)
            missions.start_mission()
            assert wait_for(lambda: tel.landed_state() == LandedState.IN_AIR)
            # about 25 s of flight: 5 m up, 40 m at 5 m/s, a 2 s hold, 5 m down at 0.7 m/s
            assert wait_for(lambda: not tel.armed()), "never landed"
            p = tel.position_velocity_ned().position
        finally:
            stop.set()
            listener.join(2)
            gcs.close()
            del drone
    assert reached == list(range(len(items)))  # every item, in order
    # landed where the last waypoint was (home), within its acceptance radius
    assert abs(p.north_m) < ACCEPTANCE_M + 0.5 and abs(p.east_m) < ACCEPTANCE_M + 0.5
    assert abs(p.down_m) < 0.2


def test_mission_protocol_refusals_and_clear():
    """An item the vehicle cannot fly is refused in the MISSION_ACK with its reason; a cleared
    mission downloads empty."""
    with sitl(INSTANCE, SPEED):
        conn = pymavlink_link(GCS_PEER + INSTANCE)
        try:
            target = 1 + INSTANCE

            def upload(command: int, frame: int = RELATIVE):
                conn.mav.mission_count_send(target, 1, 1, 0)
                req = conn.recv_match(type="MISSION_REQUEST_INT", blocking=True, timeout=3)
                assert req is not None and req.seq == 0
                x, y = global_int(5.0, 0.0)
                conn.mav.mission_item_int_send(target, 1, 0, frame, command, 0, 1, 0, 0, 0, 0,
                                               x, y, 5.0, 0)
                return conn.recv_match(type="MISSION_ACK", blocking=True, timeout=3).type

            assert upload(mavlink.MAV_CMD_DO_SET_SERVO) == mavlink.MAV_MISSION_UNSUPPORTED
            assert (upload(mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_FRAME_BODY_FRD)
                    == mavlink.MAV_MISSION_UNSUPPORTED_FRAME)
            assert upload(mavlink.MAV_CMD_NAV_WAYPOINT) == mavlink.MAV_MISSION_ACCEPTED
            conn.mav.mission_request_list_send(target, 1, 0)
            assert conn.recv_match(type="MISSION_COUNT", blocking=True, timeout=3).count == 1
            conn.mav.mission_clear_all_send(target, 1, 0)
            assert (conn.recv_match(type="MISSION_ACK", blocking=True, timeout=3).type
                    == mavlink.MAV_MISSION_ACCEPTED)
            conn.mav.mission_request_list_send(target, 1, 0)
            assert conn.recv_match(type="MISSION_COUNT", blocking=True, timeout=3).count == 0
        finally:
            conn.close()


GOTO_NED_M = (15.0, 5.0, -10.0)
GOTO_TOL_M = 1.0  # the go-to holds at its target once there (PX4's reposition does)
RTL_ALT_M = 12.0


def test_mavsdk_goto_location_and_return_to_launch():
    with sitl(INSTANCE, SPEED, "--param", f"RTL_RETURN_ALT={RTL_ALT_M}"):
        drone = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        drone.add_any_connection(f"udpin://0.0.0.0:{OFFBOARD_PEER + INSTANCE}")
        system = drone.first_autopilot(15.0)
        tel, act = Telemetry(system), Action(system)
        try:
            assert wait_for(lambda: tel.health().is_armable)
            act.arm()
            assert wait_for(tel.armed)
            act.takeoff()
            assert wait_for(lambda: tel.landed_state() == LandedState.IN_AIR)
            assert wait_for(lambda: tel.flight_mode() == FlightMode.HOLD)
            lat0, lon0, h0 = PX4_SITL_HOME
            lat, lon, alt = pymap3d.ned2geodetic(*GOTO_NED_M, lat0, lon0, h0)
            act.goto_location(lat, lon, alt, 0.0)

            def distance():
                p = tel.position_velocity_ned().position
                return math.dist((p.north_m, p.east_m, p.down_m), GOTO_NED_M)

            assert wait_for(lambda: distance() < GOTO_TOL_M), distance()
            assert tel.flight_mode() == FlightMode.HOLD
            peak = [0.0]

            def home_and_disarmed():
                p = tel.position_velocity_ned().position
                peak[0] = max(peak[0], -p.down_m)
                return not tel.armed()

            act.return_to_launch()
            assert wait_for(lambda: tel.flight_mode() == FlightMode.RETURN_TO_LAUNCH)
            assert wait_for(home_and_disarmed, period_s=0.02), "not home"
            p = tel.position_velocity_ned().position
        finally:
            del drone
    assert math.hypot(p.north_m, p.east_m) < GOTO_TOL_M and abs(p.down_m) < 0.2
    assert peak[0] >= RTL_ALT_M - 1.0  # climbed to the return altitude first
