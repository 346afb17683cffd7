"""The mixer: exact inverse when feasible, priorities when saturated."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from companion.allocation import Mixer
from companion.airframes import load_airframe
from companion.types import GRAVITY_M_S2

ATOL_N = 1e-9  # exact linear algebra on newton-sized values


@pytest.mark.parametrize("name", ["seed000-quad", "seed003-quad", "generic-quad-x"])
def test_round_trip_when_feasible(name):
    af = load_airframe(name)
    mixer = Mixer(af)
    f = af.mass_kg * GRAVITY_M_S2
    moment = np.array([0.05, -0.04, 0.01]) * af.arm_length_m * f / 4
    thrusts = mixer.rotor_thrusts(f, moment)
    f_back, m_back = mixer.wrench(thrusts)
    assert f_back == pytest.approx(f, abs=ATOL_N)
    np.testing.assert_allclose(m_back, moment, atol=ATOL_N)


def test_hexa_least_norm_round_trip():
    quad = load_airframe("generic-quad-x")
    hexa = load_airframe({"base": "generic-quad-x", "geometry": "hexa_x"})
    assert hexa.rotor_count == 6 and quad.rotor_count == 4
    mixer = Mixer(hexa)
    thrusts = mixer.rotor_thrusts(12.0, np.array([0.1, 0.05, -0.02]))
    f, m = mixer.wrench(thrusts)
    assert f == pytest.approx(12.0, abs=ATOL_N)
    np.testing.assert_allclose(m, [0.1, 0.05, -0.02], atol=ATOL_N)


def test_yaw_gives_way_first():
    af = load_airframe("seed000-quad")
    mixer = Mixer(af)
    f = af.mass_kg * GRAVITY_M_S2
    roll = 0.3
    thrusts = mixer.rotor_thrusts(f, np.array([roll, 0.0, 5.0]))  # absurd yaw request
    f_back, m_back = mixer.wrench(thrusts)
    assert m_back[0] == pytest.approx(roll, abs=ATOL_N)
    assert f_back == pytest.approx(f, abs=ATOL_N)
    assert 0.0 < m_back[2] < 5.0
    assert thrusts.min() >= mixer.t_min - ATOL_N and thrusts.max() <= mixer.t_max + ATOL_N


def test_roll_kept_at_zero_thrust_by_raising_the_collective():
    af = load_airframe("seed000-quad")
    mixer = Mixer(af)
    thrusts = mixer.rotor_thrusts(0.0, np.array([0.4, 0.0, 0.0]))
    f_back, m_back = mixer.wrench(thrusts)
    assert m_back[0] == pytest.approx(0.4, abs=ATOL_N)
    assert f_back > 0.0


def test_infeasible_roll_is_scaled_and_rotors_stay_in_range():
    af = load_airframe("seed000-quad")
    mixer = Mixer(af)
    thrusts = mixer.rotor_thrusts(10.0, np.array([50.0, 0.0, 0.0]))
    _, m_back = mixer.wrench(thrusts)
    assert thrusts.min() == pytest.approx(mixer.t_min, abs=1e-6)
    assert thrusts.max() == pytest.approx(mixer.t_max, abs=1e-6)
    # The most roll the rotors can make: arm·sin45°·(t_max − t_min) per side pair.
    r = af.arm_length_m * np.sqrt(0.5)
    assert m_back[0] == pytest.approx(2 * r * (mixer.t_max - mixer.t_min), rel=1e-6)


def test_motor_commands_follow_the_thrust_curve():
    af = load_airframe("seed000-quad")
    mixer = Mixer(af)
    f = af.mass_kg * GRAVITY_M_S2
    u = mixer.motor_commands(f, np.zeros(3))
    np.testing.assert_allclose(u, af.hover_command, atol=1e-12)
    np.testing.assert_allclose(af.motor.thrust_for_command(u), f / 4, rtol=1e-12)


def test_com_offset_shifts_the_allocation():
    af = load_airframe("seed000-quad")
    shifted = dataclasses.replace(af, com_offset_frd_m=np.array([0.02, 0.0, 0.0]))
    thrusts = Mixer(shifted).rotor_thrusts(10.0, np.zeros(3))
    # Centre of mass forward: front rotors carry more to give zero pitch moment about it.
    front = thrusts[[0, 2]].sum()
    rear = thrusts[[1, 3]].sum()
    assert front > rear
