"""The emulated PX4 autopilot, in-process with the plant: modes, offboard rules, failsafes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.airframes import load_airframe
from companion.geometry import euler_from_quat
from sitl_plant.firmware.autopilot import (ACCEPTED, DENIED, LANDED_IN_AIR, LANDED_ON_GROUND,
                                           TEMPORARILY_REJECTED, Autopilot, Setpoint,
                                           custom_mode)
from sitl_plant.firmware.params import ParamError, Parameters
from sitl_plant.physics.plant import Plant

DT = 0.004
POSITION_TOL_M = 0.05  # PX4-like position hold settles within a few cm without disturbances


class Flight:
    def __init__(self, airframe="generic-quad-x", params=None):
        self.af = load_airframe(airframe)
        self.plant = Plant(self.af)
        self.plant.reset([0, 0, 0], np.zeros(3), [1, 0, 0, 0], np.zeros(3), on_ground=True)
        self.ap = Autopilot(self.af, params)
        self.t = 0.0

    def fly(self, seconds, setpoint=None):
        for _ in range(int(round(seconds / DT))):
            if setpoint is not None:
                self.ap.submit(setpoint(self.t))
            u = self.ap.step(self.t, self.plant.p_ned_m, self.plant.v_ned_m_s,
                             self.plant.q_ned_frd, self.plant.omega_frd_rad_s, self.plant.landed)
            self.plant.step(u, 4)
            self.t += DT

    @property
    def yaw(self):
        return float(euler_from_quat(self.plant.q_ned_frd)[2])


def test_custom_mode_encoding_matches_px4():
    assert custom_mode("OFFBOARD") == 393216
    assert custom_mode("AUTO.LOITER") == 50593792
    assert custom_mode("AUTO.TAKEOFF") == 33816576
    assert custom_mode("AUTO.LAND") == 100925440


def test_takeoff_hold_and_land_with_auto_disarm():
    f = Flight()
    f.fly(0.5)
    assert f.ap.takeoff(f.t) == DENIED  # disarmed
    assert f.ap.arm(f.t, True) == ACCEPTED and f.ap.takeoff(f.t) == ACCEPTED
    f.fly(6.0)
    alt = f.ap.params["MIS_TAKEOFF_ALT"]
    assert f.ap.mode == "AUTO.LOITER" and f.ap.landed_state == LANDED_IN_AIR
    assert abs(-f.plant.p_ned_m[2] - alt) < POSITION_TOL_M
    assert f.ap.arm(f.t, False) == DENIED  # not in the air
    assert f.ap.land(f.t) == ACCEPTED
    f.fly(alt / f.ap.params["MPC_LAND_SPEED"] + 4.0)
    assert f.ap.landed_state == LANDED_ON_GROUND and not f.ap.armed


def test_offboard_needs_a_live_setpoint_and_falls_back_to_hold():
    f = Flight()
    f.ap.arm(f.t, True)
    f.ap.takeoff(f.t)
    f.fly(5.0)
    assert f.ap.set_mode(f.t, 6, 0) == TEMPORARILY_REJECTED

    def yaw_rate(t):
        return Setpoint("rates", t, rates=np.array([0.0, 0.0, 0.5]), thrust=0.5)

    f.fly(0.1, yaw_rate)
    assert f.ap.set_mode(f.t, 6, 0) == ACCEPTED
    yaw0 = f.yaw
    f.fly(1.0, yaw_rate)
    assert f.yaw > yaw0 + 0.3  # positive yaw rate: clockwise seen from above
    lost_at = f.t
    f.fly(f.ap.params["COM_OF_LOSS_T"] + 0.2)
    assert f.ap.mode == "AUTO.LOITER"
    assert any("Offboard lost" in text for _, text in f.ap.statustext)
    assert f.t - lost_at <= f.ap.params["COM_OF_LOSS_T"] + 0.2


def test_offboard_position_and_land_as_the_loss_action():
    f = Flight(params=Parameters({"COM_OBL_RC_ACT": 4, "MPC_THR_HOVER": 0.5}))
    f.ap.arm(f.t, True)
    f.ap.takeoff(f.t)
    f.fly(5.0)
    target = np.array([3.0, -2.0, -4.0])

    def go(t):
        return Setpoint("local", t, position=target, yaw=math.radians(90))

    f.fly(0.1, go)
    assert f.ap.set_mode(f.t, 6, 0) == ACCEPTED
    f.fly(10.0, go)
    assert np.linalg.norm(f.plant.p_ned_m - target) < POSITION_TOL_M
    assert f.yaw == pytest.approx(math.radians(90), abs=0.02)
    f.fly(1.5)
    assert f.ap.mode == "AUTO.LAND"


def test_torque_mode_actuator_controls_reach_the_mixer():
    f = Flight()
    f.ap.arm(f.t, True)
    f.ap.takeoff(f.t)
    f.fly(5.0)
    hover = f.ap.params["MPC_THR_HOVER"]

    def roll_right(t):
        return Setpoint("actuators", t, controls=np.array([0.05, 0.0, 0.0, hover]))

    f.fly(0.1, roll_right)
    f.ap.set_mode(f.t, 6, 0)
    f.fly(0.3, roll_right)
    assert f.plant.omega_frd_rad_s[0] > 0.5  # a positive roll moment rolls right


def test_unsupported_modes_are_denied_and_parameters_validated(tmp_path):
    f = Flight()
    assert f.ap.set_mode(0.0, 4, 4) == DENIED  # AUTO.MISSION
    p = Parameters()
    with pytest.raises(ParamError):
        p.set("MC_ROLLRATE_P", 10.0)
    with pytest.raises(ParamError):
        p.set("NOPE", 1.0)
    p.set("MIS_TAKEOFF_ALT", 5.0)
    p.save(tmp_path / "params.json")
    assert Parameters.load(tmp_path / "params.json")["MIS_TAKEOFF_ALT"] == 5.0



def test_the_heading_setpoint_slews_at_the_auto_yaw_rate_limit_and_wraps():
    """PX4 limits the heading's rate in position-controlled flight to MPC_YAWRAUTO_MAX: a yaw
    change is a ramp at that rate with the rate fed forward (the shortest way round)."""
    import math

    from sitl_plant.firmware.control import YawSlew

    slew, dt, limit = YawSlew(), 0.004, math.radians(45.0)
    yaw, rate = slew.update(math.radians(90.0), 0.0, dt, limit)
    assert rate == pytest.approx(limit) and yaw == pytest.approx(limit * dt)
    for _ in range(int(2.0 / dt)):  # 90 deg at 45 deg/s: 2 s
        yaw, rate = slew.update(math.radians(90.0), 0.0, dt, limit)
    assert yaw == pytest.approx(math.radians(90.0)) and rate == 0.0
    slew.reset()
    yaw, rate = slew.update(math.radians(-170.0), math.radians(170.0), dt, limit)
    assert rate > 0  # across +-180 deg: 20 deg the short way, not 340 the long way
