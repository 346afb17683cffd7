"""The plant's ArduPilot personality: in-process firmware rules, then a real pymavlink client
(its ArduCopter mode mapping) over the sockets."""

from __future__ import annotations

import time


import numpy as np
import pytest

from companion.airframes import load_airframe
from sitl_plant.firmware.ardupilot import ArduCopter
from sitl_plant.firmware.core import ACCEPTED, FAILED, LANDED_IN_AIR, LANDED_ON_GROUND
from sitl_plant.physics.plant import Plant
from tests.sitl_server import (GCS_PEER, ack_for, drain, mavutil, pymavlink_link, sitl,
                               wait_message, worker_instance)

DT = 0.004
RATES_ONLY = 128  # SET_ATTITUDE_TARGET type_mask: attitude ignored
ALT_TOL_M = 0.1  # position hold of the PX4-like loops settles within a few cm
INSTANCE = worker_instance(10)
CLIMB_TOL_M_S = 0.1  # the PX4-like vertical velocity loop, settled after 4 s
VELOCITY_TOL_M_S = 0.15  # the horizontal velocity loop after 6 simulated s of a 1 m/s target
# At speed 4: GUID_TIMEOUT (3 s) and 9 s to stop and settle are 3 s of wall time; generous
# for a loaded machine.
STOP_TIMEOUT_WALL_S = 20.0


class Copter:
    def __init__(self, guid_options=0):
        self.af = load_airframe("seed000-quad")
        self.plant = Plant(self.af)
        self.plant.reset([0, 0, 0], np.zeros(3), [1, 0, 0, 0], np.zeros(3), on_ground=True)
        self.ap = ArduCopter(self.af)
        self.ap.params.set("GUID_OPTIONS", guid_options)
        self.t = 0.0

    def fly(self, seconds, target=None):
        for _ in range(int(round(seconds / DT))):
            if target is not None:
                assert target(self) is None
            u = self.ap.step(self.t, self.plant.p_ned_m, self.plant.v_ned_m_s,
                             self.plant.q_ned_frd, self.plant.omega_frd_rad_s, self.plant.landed)
            self.plant.step(u, 4)
            self.t += DT

    def airborne(self, altitude=3.0):
        assert self.ap.set_mode(self.t, 4) == ACCEPTED  # GUIDED
        assert self.ap.arm(self.t, True) == ACCEPTED
        assert self.ap.takeoff_command(self.t, [0, 0, 0, 0, 0, 0, altitude]) == ACCEPTED
        self.fly(altitude / 2.5 + 3.0)
        assert abs(-self.plant.p_ned_m[2] - altitude) < ALT_TOL_M
        assert self.ap.landed_state == LANDED_IN_AIR and self.ap.mode == "GUIDED"

    def rates(self, thrust, rates=(0.0, 0.0, 0.0), mask=RATES_ONLY):
        return self.ap.attitude_target(self.t, mask, [1, 0, 0, 0], list(rates), thrust)


def test_heartbeat_identity_and_mode_numbers():
    c = Copter()
    assert c.ap.autopilot_id == 3 and c.ap.custom_mode == 0  # STABILIZE
    c.ap.set_mode(0.0, 20)
    assert c.ap.custom_mode == 20 and c.ap.base_mode & 8  # GUIDED_NOGPS, GUIDED_ENABLED
    assert c.ap.set_mode(0.0, 6) == FAILED  # RTL on the ground, disarmed: refused, not ignored


def test_takeoff_only_armed_in_guided_then_auto_disarm_on_the_ground():
    c = Copter()
    assert c.ap.takeoff_command(0.0, [0] * 6 + [3.0]) == FAILED  # disarmed, STABILIZE
    c.ap.set_mode(0.0, 9)
    assert c.ap.arm(0.0, True) == FAILED  # LAND is not armable
    c.ap.set_mode(0.0, 4)
    assert c.ap.arm(0.0, True) == ACCEPTED
    c.fly(c.ap.params["DISARM_DELAY"] + 0.5)
    assert not c.ap.armed  # no take-off within DISARM_DELAY


def test_thrust_is_a_climb_rate_without_guid_options_bit_3():
    c = Copter(guid_options=0)
    c.airborne()
    z0 = c.plant.p_ned_m[2]
    c.fly(2.0, lambda c: c.rates(0.5))  # 0.5: hold altitude
    assert abs(c.plant.p_ned_m[2] - z0) < ALT_TOL_M
    c.fly(4.0, lambda c: c.rates(1.0))  # 1.0: climb at WPNAV_SPEED_UP
    assert c.plant.v_ned_m_s[2] == pytest.approx(-c.ap.params["WPNAV_SPEED_UP"] / 100,
                                                 abs=CLIMB_TOL_M_S)


def test_thrust_is_a_thrust_with_guid_options_bit_3():
    c = Copter(guid_options=8)
    c.airborne()
    hover = c.af.mass_kg * 9.80665 / c.af.thrust_max_n
    c.fly(1.0, lambda c: c.rates(hover + 0.1))
    assert c.plant.v_ned_m_s[2] < -1.0  # 10 % more than hover accelerates upwards
    c.fly(0.5, lambda c: c.rates(hover - 0.1))
    a = c.plant.v_ned_m_s[2]
    c.fly(0.5, lambda c: c.rates(hover - 0.1))
    assert c.plant.v_ned_m_s[2] > a  # and 10 % less downwards


def test_setpoint_rules_rates_all_or_none_throttle_ignore_and_guided_only():
    c = Copter(guid_options=8)
    assert c.rates(0.5) is None and c.ap.setpoint is None  # STABILIZE: silently ignored
    c.airborne()
    assert "all or none" in c.rates(0.5, mask=RATES_ONLY | 1)
    assert "THROTTLE_IGNORE" in c.rates(0.5, mask=RATES_ONLY | 64)
    assert "quaternion" in c.ap.attitude_target(c.t, 7, [2, 0, 0, 0], [0, 0, 0], 0.5)
    assert c.rates(0.5) is None and c.ap.setpoint.kind == "rates"


def test_guid_timeout_levels_and_holds_altitude_without_a_mode_change():
    c = Copter(guid_options=8)
    c.airborne()
    c.fly(0.5, lambda c: c.rates(0.5, rates=(0.5, 0.0, 0.0)))  # rolling
    c.fly(c.ap.params["GUID_TIMEOUT"] + 3.0)  # the companion went silent
    roll, pitch = np.degrees(np.arcsin(np.clip(c.plant.q_ned_frd[1:3] * 2, -1, 1)))
    assert c.ap.mode == "GUIDED" and abs(roll) < 2.0 and abs(pitch) < 2.0
    assert abs(c.plant.v_ned_m_s[2]) < 0.1
    assert any("timeout" in text for _, text in c.ap.statustext)


def test_land_mode_descends_and_disarms_at_touchdown():
    c = Copter()
    c.airborne(2.0)
    assert c.ap.set_mode(c.t, 9) == ACCEPTED
    c.fly(2.0 / (c.ap.params["LAND_SPEED"] / 100) + 3.0)
    assert c.ap.landed_state == LANDED_ON_GROUND and not c.ap.armed


def test_pymavlink_flies_the_ardupilot_personality_with_its_own_mode_names():
    with sitl(INSTANCE, 4.0, "--personality", "ardupilot", "--airframe", "seed000-quad",
              "--param", "GUID_OPTIONS=8"):
        gcs = pymavlink_link(GCS_PEER + INSTANCE)
        try:
            hb = gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=3)
            assert hb.autopilot == mavutil.mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
            assert gcs.flightmode == "STABILIZE"  # pymavlink decodes ArduCopter's numbers
            gcs.param_fetch_one("GUID_OPTIONS")
            value = gcs.recv_match(type="PARAM_VALUE", blocking=True, timeout=3)
            assert value.param_id == "GUID_OPTIONS" and value.param_value == 8
            gcs.set_mode("GUIDED")
            assert ack_for(gcs, mavutil.mavlink.MAV_CMD_DO_SET_MODE).result == ACCEPTED
            gcs.arducopter_arm()
            assert ack_for(gcs, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM).result == ACCEPTED
            gcs.mav.command_long_send(gcs.target_system, 1, mavutil.mavlink.MAV_CMD_NAV_TAKEOFF,
                                      0, 0, 0, 0, 0, 0, 0, 3.0)
            assert ack_for(gcs, mavutil.mavlink.MAV_CMD_NAV_TAKEOFF).result == ACCEPTED
            drain(gcs)
            gcs.mav.command_long_send(gcs.target_system, 1,
                                      mavutil.mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                      mavutil.mavlink.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW, 1e5,
                                      0, 0, 0, 0, 0)
            for _ in range(10):  # the first may carry the outputs of the step before take-off
                servo = gcs.recv_match(type="SERVO_OUTPUT_RAW", blocking=True, timeout=3)
            assert all(1000 < getattr(servo, f"servo{i}_raw") <= 2000 for i in range(1, 5))
            altitude = 0.0
            for _ in range(200):  # about 4 s of vehicle time at --speed 4
                pos = gcs.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=1)
                altitude = -pos.z
                if abs(altitude - 3.0) < ALT_TOL_M:
                    break
            assert abs(altitude - 3.0) < ALT_TOL_M and gcs.flightmode == "GUIDED"
            gcs.set_mode("LAND")
            assert ack_for(gcs, mavutil.mavlink.MAV_CMD_DO_SET_MODE).result == ACCEPTED
        finally:
            gcs.close()


GUIDED_TARGET_NED_M = np.array([4.0, 2.0, -3.0])
GUIDED_TOL_M = 0.2  # position hold of the PX4-like loops, settled


def test_guided_position_target_is_flown_to_and_held():
    """SET_POSITION_TARGET_LOCAL_NED in GUIDED (the issue: ignored before, the vehicle stayed
    at its take-off point): flown to at WPNAV_SPEED and held without renewal."""
    from sitl_plant.firmware.core import Setpoint

    c = Copter()
    c.airborne()
    c.ap.submit(Setpoint("local", c.t, position=GUIDED_TARGET_NED_M.copy(), velocity=None,
                         acceleration=None, yaw=None, yaw_rate=None))
    c.fly(8.0)  # sent once: a position target does not time out
    assert np.linalg.norm(c.plant.p_ned_m - GUIDED_TARGET_NED_M) < GUIDED_TOL_M


def test_guided_velocity_target_stops_when_not_renewed():
    from sitl_plant.firmware.core import Setpoint

    c = Copter()
    c.airborne()

    def north(c):
        c.ap.submit(Setpoint("local", c.t, position=None, velocity=np.array([1.0, 0.0, 0.0]),
                             acceleration=None, yaw=None, yaw_rate=None))
    c.fly(4.0, north)
    assert c.plant.v_ned_m_s[0] == pytest.approx(1.0, abs=CLIMB_TOL_M_S)
    c.fly(c.ap.params["GUID_TIMEOUT"] + 6.0)  # no renewal: stops and holds
    assert np.linalg.norm(c.plant.v_ned_m_s) < CLIMB_TOL_M_S and c.ap.mode == "GUIDED"


def test_pymavlink_guided_local_and_global_position_targets():
    """A pymavlink GUIDED script (as DroneKit's simple_goto, SET_POSITION_TARGET_GLOBAL_INT)."""
    import pymap3d
    from sitl_plant.vehicle import PX4_SITL_HOME

    with sitl(INSTANCE, 4.0, "--personality", "ardupilot", "--airframe", "seed000-quad"):
        conn = pymavlink_link(GCS_PEER + INSTANCE)
        try:
            target = 1 + INSTANCE
            conn.target_system, conn.target_component = target, 1
            conn.set_mode("GUIDED")
            conn.arducopter_arm()
            assert ack_for(conn, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM).result == 0
            conn.mav.command_long_send(target, 1, mavutil.mavlink.MAV_CMD_NAV_TAKEOFF, 0,
                                       0, 0, 0, 0, 0, 0, 3.0)

            def position(timeout_s=1.0):
                msg = conn.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=timeout_s)
                return np.array([msg.x, msg.y, msg.z])

            def settles_at(goal, wall_s):
                deadline = time.monotonic() + wall_s
                while time.monotonic() < deadline:
                    if np.linalg.norm(position() - goal) < GUIDED_TOL_M:
                        return True
                return False

            assert settles_at(np.array([0.0, 0.0, -3.0]), 10.0)
            mask_position = 0b110111111000
            conn.mav.set_position_target_local_ned_send(
                0, target, 1, mavutil.mavlink.MAV_FRAME_LOCAL_NED, mask_position,
                *GUIDED_TARGET_NED_M, 0, 0, 0, 0, 0, 0, 0, 0)
            assert settles_at(GUIDED_TARGET_NED_M, 10.0)
            lat, lon, _ = pymap3d.ned2geodetic(-3.0, 6.0, 0.0, *PX4_SITL_HOME)
            conn.mav.set_position_target_global_int_send(
                0, target, 1, mavutil.mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mask_position,
                int(round(lat * 1e7)), int(round(lon * 1e7)), 5.0, 0, 0, 0, 0, 0, 0, 0, 0)
            assert settles_at(np.array([-3.0, 6.0, -5.0]), 12.0)
            # A velocity target, renewed at 10 Hz (wall), then left to time out: it stops.
            mask_velocity = 0b110111000111
            deadline = time.monotonic() + 1.5
            while time.monotonic() < deadline:
                conn.mav.set_position_target_local_ned_send(
                    0, target, 1, mavutil.mavlink.MAV_FRAME_LOCAL_NED, mask_velocity,
                    0, 0, 0, 1.0, 0.0, 0.0, 0, 0, 0, 0, 0)
                time.sleep(0.1)
            drain(conn)
            moving = conn.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=1.0)
            assert moving.vx == pytest.approx(1.0, abs=VELOCITY_TOL_M_S)
            wait_message(conn, "LOCAL_POSITION_NED",
                         lambda m: np.hypot(m.vx, m.vy) < VELOCITY_TOL_M_S,
                         "stopped after GUID_TIMEOUT", STOP_TIMEOUT_WALL_S)
            # MAVProxy's and older ground stations' "fly to here": a MISSION_ITEM_INT with
            # current = 2, answered with a MISSION_ACK.
            lat, lon, _ = pymap3d.ned2geodetic(2.0, -4.0, 0.0, *PX4_SITL_HOME)
            conn.mav.mission_item_int_send(
                target, 1, 0, mavutil.mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                mavutil.mavlink.MAV_CMD_NAV_WAYPOINT, 2, 0, 0, 0, 0, 0,
                int(round(lat * 1e7)), int(round(lon * 1e7)), 4.0)
            ack = conn.recv_match(type="MISSION_ACK", blocking=True, timeout=5.0)
            assert ack is not None and ack.type == mavutil.mavlink.MAV_MISSION_ACCEPTED
            assert settles_at(np.array([2.0, -4.0, -4.0]), 12.0)
        finally:
            conn.close()


def _heading_deg(c) -> float:
    import math

    from companion.geometry import euler_from_quat

    return math.degrees(euler_from_quat(c.plant.q_ned_frd)[2])


HEADING_TOL_DEG = 2.0  # the heading loop settled; the bearing frozen 2 m before the target


@pytest.mark.parametrize("behaviour, expected_deg", [(2, 26.57), (0, 0.0)])
def test_a_guided_destination_is_faced_by_wp_yaw_behavior(behaviour, expected_deg):
    """ArduCopter turns toward a position target that has no yaw (WP_YAW_BEHAVIOR 1 or 2; the
    default 2): (4, 2) m from the take-off point is a bearing of atan2(2, 4) = 26.57 deg."""
    from sitl_plant.firmware.core import Setpoint

    c = Copter()
    c.ap.params.set("WP_YAW_BEHAVIOR", behaviour)
    c.airborne()
    c.ap.submit(Setpoint("local", c.t, position=GUIDED_TARGET_NED_M.copy()))
    c.fly(8.0)
    assert np.linalg.norm(c.plant.p_ned_m - GUIDED_TARGET_NED_M) < GUIDED_TOL_M
    assert _heading_deg(c) == pytest.approx(expected_deg, abs=HEADING_TOL_DEG)


@pytest.mark.parametrize("east_m_s, expected_deg", [(1.0, 90.0), (0.2, 0.0)])
def test_a_guided_velocity_target_is_faced_once_faster_than_5_percent_of_wpnav_speed(
        east_m_s, expected_deg):
    """AC_PosControl turns the vehicle along a velocity target without a yaw, once it asks
    for more than 5 % of WPNAV_SPEED (10 m/s: 0.5 m/s); slower, the heading is kept."""
    from sitl_plant.firmware.core import Setpoint

    c = Copter()
    c.airborne()

    def east(c):
        c.ap.submit(Setpoint("local", c.t, velocity=np.array([0.0, east_m_s, 0.0])))
    c.fly(4.0, east)
    assert _heading_deg(c) == pytest.approx(expected_deg, abs=HEADING_TOL_DEG)


def _waypoint(north_m, east_m, up_m, command=16, params=(0.0, 0.0, 0.0, 0.0)):
    import pymap3d

    from sitl_plant.firmware.mission import MissionItem
    from sitl_plant.vehicle import PX4_SITL_HOME

    lat, lon, _ = pymap3d.ned2geodetic(north_m, east_m, 0.0, *PX4_SITL_HOME)
    return MissionItem(0, mavutil.mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, command, 1, params,
                       lat, lon, up_m)


def test_guided_requests_and_reposition_fly_to_a_destination_in_guided_only():
    """MISSION_ITEM with current = 2 (guided request) needs GUIDED; DO_REPOSITION switches to
    GUIDED when its CHANGE_MODE flag is set, and is denied outside GUIDED without it."""
    from sitl_plant.firmware.core import DENIED

    c = Copter()
    c.airborne()
    goal = np.array([3.0, -3.0, -4.0])
    assert c.ap.guided_request(c.t, _waypoint(3.0, -3.0, 4.0)) is True
    c.fly(8.0)
    assert np.linalg.norm(c.plant.p_ned_m - goal) < GUIDED_TOL_M
    assert c.ap.guided_request(c.t, _waypoint(0, 0, 0, command=115,
                                              params=(90.0, 45.0, 0.0, 0.0))) is True  # yaw
    c.fly(5.0)
    assert _heading_deg(c) == pytest.approx(90.0, abs=HEADING_TOL_DEG)
    assert c.ap.guided_request(c.t, _waypoint(0, 0, 4.0, command=21)) is False  # a land item
    assert c.ap.set_mode(c.t, 5) == ACCEPTED  # LOITER
    assert c.ap.guided_request(c.t, _waypoint(0.0, 0.0, 4.0)) is False
    assert c.ap.reposition(c.t, _waypoint(0.0, 0.0, 4.0), change_mode=False) == DENIED
    assert c.ap.reposition(c.t, _waypoint(0.0, 0.0, 4.0), change_mode=True) == ACCEPTED
    assert c.ap.mode == "GUIDED"
    c.fly(8.0)
    assert np.linalg.norm(c.plant.p_ned_m - np.array([0.0, 0.0, -4.0])) < GUIDED_TOL_M


def test_condition_yaw_turns_to_the_heading_at_the_rate_asked_for():
    import math

    from companion.geometry import euler_from_quat

    c = Copter()
    c.airborne()
    rate_deg_s = 30.0
    assert c.ap.condition_yaw(c.t, [90.0, rate_deg_s, 0.0, 0.0]) == ACCEPTED
    c.fly(1.0)
    after_1s = math.degrees(euler_from_quat(c.plant.q_ned_frd)[2])
    assert after_1s < 1.5 * rate_deg_s  # a ramp at the rate, not a step to 90 deg
    c.fly(8.0)  # 3 s of ramp, then the slow yaw loop's settling (see docs/sitl-plant.md's table)
    assert math.degrees(euler_from_quat(c.plant.q_ned_frd)[2]) == pytest.approx(90.0, abs=2.0)
    assert c.ap.condition_yaw(c.t, [30.0, 0.0, -1.0, 1.0]) == ACCEPTED  # 30 deg to the left
    c.fly(8.0)
    assert math.degrees(euler_from_quat(c.plant.q_ned_frd)[2]) == pytest.approx(60.0, abs=2.0)
    c.ap.set_mode(c.t, 5)  # LOITER
    assert c.ap.condition_yaw(c.t, [0.0, 0.0, 0.0, 0.0]) == FAILED  # GUIDED only
