"""The emulated PX4 autopilot, in-process with the plant: modes, offboard rules, failsafes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.airframes import load_airframe
from companion.geometry import euler_from_quat
from sitl_plant.firmware.core import (ACCEPTED, DENIED, LANDED_IN_AIR, LANDED_ON_GROUND,
                                      TEMPORARILY_REJECTED, Setpoint)
from sitl_plant.firmware.px4 import PX4, custom_mode
from sitl_plant.firmware.params import ParamError, Parameters
from sitl_plant.physics.plant import Plant

DT = 0.004
POSITION_TOL_M = 0.05  # PX4-like position hold settles within a few cm without disturbances


class Flight:
    def __init__(self, airframe="generic-quad-x", params=None):
        self.af = load_airframe(airframe)
        self.plant = Plant(self.af)
        self.plant.reset([0, 0, 0], np.zeros(3), [1, 0, 0, 0], np.zeros(3), on_ground=True)
        self.ap = PX4(self.af, params)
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



def test_the_heading_setpoint_turns_within_the_rate_and_acceleration_limits_and_wraps():
    """PX4's auto-mode heading smoothing: a yaw change is a turn whose rate stays within
    MPC_YAWRAUTO_MAX and whose acceleration within MPC_YAWRAUTO_ACC, that reaches the demanded
    heading at rest without passing it (the shortest way round)."""
    from sitl_plant.firmware.control import HeadingSmoothing

    smoothing, dt = HeadingSmoothing(), 0.004
    max_rate, max_accel = math.radians(45.0), math.radians(60.0)
    target = math.radians(90.0)
    yaws, rates = [], []
    for _ in range(int(4.0 / dt)):  # 90 deg: 0.75 s up to 45 deg/s, 1.25 s at it, 0.75 s down
        yaw, rate = smoothing.update(target, 0.0, dt, max_rate, max_accel)
        yaws.append(yaw)
        rates.append(rate)
    yaws, rates = np.array(yaws), np.array(rates)
    arrival = np.flatnonzero(yaws == target)[0]
    assert arrival * dt == pytest.approx(2 * 0.75 + 1.25, abs=0.05)  # the time-optimal turn
    assert rates.max() == pytest.approx(max_rate)
    accel_steps = np.abs(np.diff(rates)) / (max_accel * dt)
    # Every step within the acceleration limit but the one that lands on the target, where
    # the rate left over by the discrete braking (under two braking steps) goes to zero.
    assert np.delete(accel_steps, arrival - 1).max() <= 1 + 1e-9
    assert accel_steps[arrival - 1] <= 2
    assert yaws.max() <= target and np.all(np.diff(yaws) >= 0)
    assert rates[-1] == 0.0
    smoothing.reset()
    _, rate = smoothing.update(math.radians(-170.0), math.radians(170.0), dt, max_rate, max_accel)
    assert rate > 0  # across +-180 deg: 20 deg the short way, not 340 the long way


# What the yaw targets of a PX4 vehicle are measured against. The turn reaches MPC_YAWRAUTO_MAX
# (PEAK_RATE_TOL: the rate loop's own overshoot on top, 0.4 % here), the heading overshoots
# by no more than YAW_OVERSHOOT_MAX of the step; an offboard rate setpoint is held within
# RATE_TRACKING_TOL from 1 s after the step on (the integrator's slow tail, about 1 %).
PEAK_RATE_TOL = 0.05
YAW_OVERSHOOT_MAX = 0.05
RATE_TRACKING_TOL = 0.02


def _hovering(airframe="generic-quad-x"):
    f = Flight(airframe)
    f.ap.arm(f.t, True)
    f.ap.takeoff(f.t)
    f.fly(6.0)
    return f


def _record(f, seconds, setpoint):
    """(yaw rad, yaw rate rad/s) after each step of ``seconds`` of flight."""
    samples = []
    for _ in range(int(round(seconds / DT))):
        f.fly(DT, setpoint)
        samples.append((f.yaw, f.plant.omega_frd_rad_s[2]))
    return np.array(samples)


def test_a_yaw_step_turns_at_the_auto_yaw_rate_limit_without_overshoot():
    """An offboard position setpoint 90 deg off the heading, at the default limits."""
    f = _hovering()
    hold, yaw0 = f.plant.p_ned_m.copy(), f.yaw
    step = math.radians(90.0)

    def turn(t):
        return Setpoint("local", t, position=hold, yaw=yaw0 + step)

    f.fly(0.1, turn)
    assert f.ap.set_mode(f.t, 6, 0) == ACCEPTED
    samples = _record(f, 6.0, turn)
    turned = np.unwrap(samples[:, 0]) - yaw0
    limit = math.radians(f.ap.params["MPC_YAWRAUTO_MAX"])
    assert samples[:, 1].max() == pytest.approx(limit, rel=PEAK_RATE_TOL)
    assert turned.max() <= step * (1 + YAW_OVERSHOOT_MAX)
    assert turned[-1] == pytest.approx(step, abs=math.radians(0.5))


YAW_RATE_STEP_RAD_S = math.radians(45.0)


def _spinning(airframe):
    """A hovering vehicle switched to an offboard yaw-rate setpoint of 45 deg/s; the flight
    and the setpoint."""
    f = _hovering(airframe)

    def spin(t):
        return Setpoint("rates", t, rates=np.array([0.0, 0.0, YAW_RATE_STEP_RAD_S]),
                        thrust=f.ap.params["MPC_THR_HOVER"])

    f.fly(0.1, spin)
    assert f.ap.set_mode(f.t, 6, 0) == ACCEPTED
    return f, spin


@pytest.mark.parametrize("airframe", ["generic-quad-x", "seed000-quad"])
def test_a_constant_offboard_yaw_rate_is_tracked_without_steady_state_error(airframe):
    f, spin = _spinning(airframe)
    samples = _record(f, 5.0, spin)
    after_1s = samples[int(round(1.0 / DT)) - 1:, 1]
    assert np.abs(after_1s - YAW_RATE_STEP_RAD_S).max() <= RATE_TRACKING_TOL * YAW_RATE_STEP_RAD_S


def test_the_rate_integrator_removes_a_steady_torque_the_loop_does_not_model():
    """The Crazyflie's rotor drag opposes a yaw rotation (about 5 % of the demanded rate with
    the proportional term alone): PX4's rate integrator takes the error out."""
    f, spin = _spinning("crazyflie")
    early = _record(f, 1.0, spin)[-1, 1]
    late = _record(f, 39.0, spin)[-1, 1]
    assert early < YAW_RATE_STEP_RAD_S * (1 - RATE_TRACKING_TOL)  # the drag is there
    assert late == pytest.approx(YAW_RATE_STEP_RAD_S, rel=0.005)  # 4 integrator time constants


def test_the_rate_integrator_does_not_wind_into_a_saturated_output():
    from sitl_plant.firmware.control import RateController

    ctl = RateController(Parameters())
    for _ in range(500):  # 2 s of a 10 rad/s yaw error, far beyond the output's range
        torque = ctl.update(np.array([0.0, 0.0, 10.0]), np.zeros(3), DT, integrate=True)
    assert torque[2] >= 1.0 and ctl.integral[2] == 0.0
    ctl.update(np.array([0.0, 0.0, 0.5]), np.zeros(3), DT, integrate=True)
    assert ctl.integral[2] > 0.0  # below saturation it integrates again


# A noisy velocity estimate (0.3 m/s white at 250 Hz, a poor EKF) in position hold: within
# these of the take-off point once settled. With the raw difference of the velocity as the
# derivative (MPC_VELD_LP 0) the same flights sag 4 to 28 cm and wander 5 to 14 cm.
NOISY_HOLD_ALT_TOL_M = 0.05
NOISY_HOLD_WANDER_M = 0.03


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_position_hold_on_a_noisy_velocity_low_passes_its_derivative(seed):
    """PX4's BlockDerivative at MPC_VELD_LP (5 Hz) in the velocity loop's D term."""
    from sitl_plant.physics.sensors import SensorConfig
    from sitl_plant.vehicle import SimulatedVehicle

    v = SimulatedVehicle(load_airframe("generic-quad-x"),
                         sensors=SensorConfig(velocity_noise_std=0.3), seed=seed)
    v.autopilot.arm(0.0, True)
    v.autopilot.takeoff(0.0)
    settled = []
    for i in range(int(8.0 / v.dt_s)):
        v.tick()
        if i * v.dt_s >= 6.0:
            settled.append(v.plant.p_ned_m.copy())
    settled = np.array(settled)
    assert v.autopilot.mode == "AUTO.LOITER"
    assert abs(-settled[:, 2].mean() - v.autopilot.params["MIS_TAKEOFF_ALT"]) \
        < NOISY_HOLD_ALT_TOL_M
    assert settled[:, :2].std(axis=0).max() < NOISY_HOLD_WANDER_M


def test_the_personalities_are_peers_that_supply_what_the_core_declares():
    """PX4 and ArduCopter each subclass the personality-neutral core, neither the other, and
    fill in every abstract method it declares; a personality that leaves one out cannot be
    built, and the error names what is missing."""
    from sitl_plant.firmware import PERSONALITIES
    from sitl_plant.firmware.ardupilot import ArduCopter
    from sitl_plant.firmware.core import FirmwareCore

    assert set(PERSONALITIES.values()) == {PX4, ArduCopter}
    assert not issubclass(ArduCopter, PX4) and not issubclass(PX4, ArduCopter)
    assert FirmwareCore.__abstractmethods__
    assert not PX4.__abstractmethods__ and not ArduCopter.__abstractmethods__

    class Incomplete(FirmwareCore):
        personality, initial_mode = "incomplete", "HOLD"

    with pytest.raises(TypeError, match="_controls"):
        Incomplete(load_airframe("generic-quad-x"))
