"""The pack: a LiPo's voltage by charge and load, less thrust per command as it sags, PX4's
battery failsafe and thrust scaling, and the daemon's voltage compensation."""

from __future__ import annotations

import numpy as np
import pytest

from companion.airframes import load_airframe
from companion.daemon.battery import FACTOR_RANGE, VoltageCompensation, speed_scaled_outputs
from companion.types import GRAVITY_M_S2
from sitl_plant.firmware.core import ACCEPTED, Setpoint
from sitl_plant.firmware.px4 import PX4
from sitl_plant.firmware.params import Parameters
from sitl_plant.physics.battery import (V_REFERENCE_CELL, LipoPack, default_pack,
                                        open_circuit_cell_v, rotor_power_w)
from sitl_plant.physics.plant import Plant
from tests.test_firmware import Flight

AIRFRAMES = ("crazyflie", "generic-quad-x", "seed000-quad", "seed003-quad", "heavy-quad-25kg")


def test_the_open_circuit_voltage_is_a_lipo_cells():
    """Chen & Rincón-Mora's fit: full, half, the knee (and monotonic in between)."""
    assert open_circuit_cell_v(1.0) == pytest.approx(4.103, abs=1e-3)
    assert open_circuit_cell_v(0.5) == pytest.approx(3.803, abs=1e-3)
    assert open_circuit_cell_v(0.1) == pytest.approx(3.675, abs=1e-3)
    soc = np.linspace(0.0, 1.0, 201)
    assert np.all(np.diff([open_circuit_cell_v(s) for s in soc]) > 0.0)


@pytest.mark.parametrize("name", AIRFRAMES)
def test_each_vehicle_gets_a_pack_it_hovers_on_for_twenty_minutes(name):
    """Sized to the vehicle: at hover, full, the pack gives the voltage its rotor figures hold
    at (4.05 V per cell, within 1 %), and lasts about DEFAULT_ENDURANCE_MIN on 80 % of its
    charge (the drain integrated at the hover power, within 5 %: the current rises as the
    voltage falls)."""
    af = load_airframe(name)
    cells, capacity = default_pack(af)
    power = rotor_power_w(np.full(af.rotor_count, af.mass_kg * GRAVITY_M_S2 / af.rotor_count),
                          af.arm_length_m)
    pack = LipoPack(cells, capacity)
    pack.draw(power, 0.01)
    assert pack.supply_ratio == pytest.approx(1.0, abs=0.01)
    t = 0.0
    while pack.remaining > 0.2:
        pack.draw(power, 1.0)
        t += 1.0
    assert t / 60.0 == pytest.approx(20.0, rel=0.05)
    # P = V I, the current solved at the step's start, the voltage read after its charge is
    # drawn (1 s: a few millivolts lower on the curve).
    assert pack.current_a * pack.voltage_v == pytest.approx(power, rel=1e-3)


def test_the_pack_sags_under_load_and_as_it_drains():
    pack = LipoPack(4, 4000.0)
    pack.draw(0.0, 1.0)
    resting = pack.voltage_v
    pack.draw(400.0, 1.0)  # about 6 C
    loaded = pack.voltage_v
    assert resting == pytest.approx(4 * open_circuit_cell_v(1.0), rel=1e-3)
    assert loaded < resting - 4 * 0.1  # at least 0.1 V per cell under 6 C
    while pack.remaining > 0.1:
        pack.draw(400.0, 5.0)
    assert pack.voltage_v / (4 * V_REFERENCE_CELL) < 0.9  # 10 % charge: more than 10 % down


def test_a_sagging_supply_gives_less_thrust_for_the_same_command():
    """Speed in proportion to the supply ratio, thrust to its square (first-order rotors)."""
    af = load_airframe("seed000-quad")
    thrusts = []
    for ratio in (1.0, 0.9):
        plant = Plant(af)
        plant.reset([0, 0, -10.0], np.zeros(3), [1, 0, 0, 0], np.zeros(3))
        plant.set_supply_ratio(ratio)
        plant.step(np.full(4, 0.6), 2000)  # 2 s: far beyond the motors' lag
        thrusts.append(plant.rotor_thrusts_n().sum())
    assert thrusts[1] / thrusts[0] == pytest.approx(0.81, rel=1e-6)


def test_px4_lands_at_critical_charge_when_told_to():
    f = Flight(params=Parameters({"COM_LOW_BAT_ACT": 2, "MPC_THR_HOVER": 0.5}))
    f.ap.battery_remaining, f.ap.battery_cell_v = 0.5, 3.8
    f.ap.arm(f.t, True)
    f.ap.takeoff(f.t)
    f.fly(5.0)
    assert f.ap.mode == "AUTO.LOITER"
    f.ap.battery_remaining = 0.12
    f.fly(0.1)
    assert any("Low battery" in text for _, text in f.ap.statustext)
    assert f.ap.mode == "AUTO.LOITER"  # a warning only
    f.ap.battery_remaining = 0.06
    f.fly(0.1)
    assert f.ap.mode == "AUTO.LAND"
    assert any("Critical battery level! Landing" in text for _, text in f.ap.statustext)


def test_px4_scales_thrust_and_torque_with_the_cell_voltage_when_enabled():
    """MC_BAT_SCALE_EN: the controls times BAT1_V_CHARGED over the cell voltage, within
    1..1.3: the same outputs as the scaled controls sent unscaled."""
    af = load_airframe("generic-quad-x")
    controls = np.array([0.05, -0.02, 0.01, 0.4])

    def outputs(enabled, cell_v, sent):
        ap = PX4(af, Parameters({"MC_BAT_SCALE_EN": enabled}))
        ap.battery_cell_v, ap.battery_remaining = cell_v, 0.5
        ap.arm(0.0, True)
        ap.landed_state = 2  # in the air: the offboard controls are flown
        ap.mode = "OFFBOARD"
        ap.submit(Setpoint("actuators", 0.0, controls=sent))
        return ap.step(0.0, np.zeros(3), np.zeros(3), np.array([1.0, 0, 0, 0]), np.zeros(3),
                       False)

    np.testing.assert_allclose(outputs(1, 3.6, controls), outputs(0, 3.6, controls * 4.05 / 3.6))
    np.testing.assert_allclose(outputs(1, 2.9, controls), outputs(0, 2.9, controls * 1.3))
    np.testing.assert_allclose(outputs(1, 4.2, controls), outputs(0, 4.2, controls))


def test_the_daemon_asks_for_the_thrust_the_pack_can_give():
    comp = VoltageCompensation()
    comp.take_voltage(0.0, 16200)
    assert comp.thrust_factor == 1.0 and not comp.active  # no reference yet
    comp.take_params({"BAT1_N_CELLS": 4, "BAT1_V_CHARGED": 4.05}, armed=False)
    assert comp.thrust_factor == pytest.approx(1.0)
    for k in range(1, 100):  # to 3.6 V per cell, filtered
        comp.take_voltage(0.1 * k, 14400)
    assert comp.voltage_v == pytest.approx(14.4, rel=1e-4)
    assert comp.thrust_factor == pytest.approx((16.2 / 14.4) ** 2)
    assert comp.supply_ratio == pytest.approx(14.4 / 16.2)
    comp.take_voltage(10.0, 9000)
    for k in range(1, 50):
        comp.take_voltage(10.0 + 0.1 * k, 9000)  # an implausible 2.25 V per cell
    assert comp.thrust_factor == FACTOR_RANGE[1]
    comp.take_voltage(20.0, 65535)  # "unknown": ignored
    assert comp.voltage_v == pytest.approx(9.0, rel=1e-3)


@pytest.mark.parametrize("params", [{"MC_BAT_SCALE_EN": 1}, {"MOT_BAT_VOLT_MAX": 16.8}])
def test_the_daemon_leaves_the_compensation_to_an_autopilot_that_does_it(params):
    comp = VoltageCompensation()
    comp.take_voltage(0.0, 14400)
    comp.take_params({"BAT1_N_CELLS": 4, "BAT1_V_CHARGED": 4.05, **params}, armed=True)
    assert not comp.active and comp.thrust_factor == 1.0 and comp.supply_ratio == 1.0


def test_reported_outputs_are_read_at_the_speed_they_give_now():
    u = np.array([0.0, 0.5, 1.0])
    scaled = speed_scaled_outputs(u, 0.9, 100.0, 1100.0)
    np.testing.assert_allclose(100.0 + scaled * 1000.0, 0.9 * (100.0 + u * 1000.0))
    assert speed_scaled_outputs(u, 1.0, 100.0, 1100.0) is u


def test_px4_accepts_the_battery_parameters():
    ap = PX4(load_airframe("seed000-quad"))
    assert ap.params["BAT1_N_CELLS"] == 4 and ap.params["MC_BAT_SCALE_EN"] == 0
    assert ap.params.set("COM_LOW_BAT_ACT", 2) == 2 and ap.land(0.0) != ACCEPTED  # disarmed
