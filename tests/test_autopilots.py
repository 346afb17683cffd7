"""The autopilot profiles' wire details: mode numbers both ways, setpoint messages, outputs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.daemon.autopilots import ArduPilot, ProfileError, Px4
from companion.mavlink import mavlink
from sitl_plant.firmware.ardupilot import MODE_NUMBERS
from sitl_plant.firmware.px4 import custom_mode


def heartbeat(autopilot, custom):
    return mavlink.MAVLink_heartbeat_message(2, autopilot, 1, custom, 4, 3)


@pytest.mark.parametrize("kind, px4_mode, copter_mode", [
    ("external", "OFFBOARD", "GUIDED"), ("hold", "AUTO.LOITER", "LOITER"),
    ("land", "AUTO.LAND", "LAND")])
def test_modes_are_set_and_read_back_as_each_autopilot_numbers_them(kind, px4_mode, copter_mode):
    px4, copter = Px4(), ArduPilot()
    # What the profile asks for is what the emulated firmware calls that mode...
    flag, main, sub = px4.set_mode(kind)
    assert flag == 1 and custom_mode(px4_mode) == (sub << 24) | (main << 16)
    assert copter.set_mode(kind) == (1, MODE_NUMBERS[copter_mode])
    # ...and the HEARTBEAT of that mode reads back as the same kind.
    assert px4.mode(heartbeat(12, custom_mode(px4_mode))) == kind
    assert copter.mode(heartbeat(3, MODE_NUMBERS[copter_mode])) == kind


def test_other_modes_are_named_not_guessed():
    assert Px4().mode(heartbeat(12, custom_mode("POSCTL"))) == "px4:3/0"
    assert ArduPilot().mode(heartbeat(3, 0)) == "ardupilot:0"  # STABILIZE
    assert ArduPilot().mode(heartbeat(3, 20)) == "external"  # GUIDED_NOGPS is guided too


def test_rate_setpoint_ignores_the_attitude_and_carries_rates_and_thrust():
    msg = Px4().rates_message(1, 1234, np.array([0.1, -0.2, 0.3]), 0.55)
    assert msg.type_mask == mavlink.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE  # all rates used
    assert (msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate) == pytest.approx(
        (0.1, -0.2, 0.3)) and msg.thrust == pytest.approx(0.55) and msg.time_boot_ms == 1234
    with pytest.raises(ProfileError, match="torque"):
        ArduPilot().torque_message(1, 0, [0, 0, 0, 0.5])


def test_takeoff_altitude_goes_where_each_autopilot_reads_it():
    assert ArduPilot().takeoff_params(3.0)[6] == 3.0  # relative altitude, m
    assert math.isnan(Px4().takeoff_params(3.0)[6])  # AMSL: NaN keeps MIS_TAKEOFF_ALT


def test_thrust_bit_check():
    ArduPilot().check_params({"GUID_OPTIONS": 8.0 + 16.0, "GUID_TIMEOUT": 3.0})
    with pytest.raises(ProfileError, match="set GUID_OPTIONS to 24"):
        ArduPilot().check_params({"GUID_OPTIONS": 16.0, "GUID_TIMEOUT": 3.0})
