"""The plant's truth model against closed-form physics."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from companion.airframes import load_airframe
from companion.geometry import quat_from_euler, quat_to_rotmat
from companion.types import GRAVITY_M_S2
from sitl_plant.physics.plant import Plant
from sitl_plant.physics.wind import DrydenGusts, dryden_parameters

HOVER_DRIFT_M = 1e-6  # issue requirement: hover equilibrium holds position to 1e-6 m over 10 s
FREE_FALL_ATOL_M = 1e-9  # RK4 is exact for constant acceleration up to rounding
CONSERVATION_RTOL = 1e-6  # issue requirement: energy and |L| over 10 s, torque-free body
LEVEL = np.array([1.0, 0.0, 0.0, 0.0])


def airframe(name="seed000-quad", **fields):
    return dataclasses.replace(load_airframe(name), **fields)


def unpowered(af):
    """The airframe with rotors that can stop: u = 0 means no thrust and no torque."""
    return dataclasses.replace(af, motor=dataclasses.replace(af.motor, speed_min_rad_s=0.0))


def hold(plant, seconds, u):
    n = int(round(seconds / plant.dt_s))
    for _ in range(n // 4):
        plant.step(u, 4)


def test_hover_equilibrium_holds_position():
    af = airframe()
    plant = Plant(af)
    p0 = np.array([1.0, -2.0, -3.0])
    plant.reset(p0, np.zeros(3), LEVEL, np.zeros(3))
    u = np.full(4, af.hover_command)
    hold(plant, 10.0, u)
    assert np.linalg.norm(plant.p_ned_m - p0) < HOVER_DRIFT_M
    assert plant.t_s == pytest.approx(10.0)


def test_free_fall_matches_analytic_solution():
    af = unpowered(airframe())
    plant = Plant(af)
    p0, v0 = np.array([0.0, 0.0, -1000.0]), np.array([2.0, -1.0, -5.0])
    plant.reset(p0, v0, LEVEL, np.zeros(3), rotor_command=0.0)
    plant.x[13:17] = 0.0  # rotors stopped
    hold(plant, 3.0, np.zeros(4))
    t = plant.t_s
    expected = p0 + v0 * t + 0.5 * np.array([0.0, 0.0, GRAVITY_M_S2]) * t * t
    np.testing.assert_allclose(plant.p_ned_m, expected, atol=FREE_FALL_ATOL_M)
    np.testing.assert_allclose(plant.v_ned_m_s, v0 + np.array([0, 0, GRAVITY_M_S2]) * t, atol=1e-9)


def test_torque_free_asymmetric_body_conserves_energy_and_momentum():
    inertia = np.array([[0.02, 0.001, -0.002], [0.001, 0.03, 0.0015], [-0.002, 0.0015, 0.05]])
    af = unpowered(airframe(inertia_kg_m2=inertia))
    plant = Plant(af)
    omega0 = np.array([3.0, -1.0, 2.0])  # near neither principal axis: tumbling
    plant.reset([0, 0, -1e6], np.zeros(3), quat_from_euler(0.3, -0.2, 1.0), omega0,
                rotor_command=0.0)
    plant.x[13:17] = 0.0

    def invariants():
        w = plant.omega_frd_rad_s
        energy = 0.5 * w @ inertia @ w
        momentum_world = quat_to_rotmat(plant.q_ned_frd) @ (inertia @ w)
        return energy, np.linalg.norm(momentum_world), momentum_world

    e0, l0, lvec0 = invariants()
    norms = []
    for _ in range(2500):
        plant.step(np.zeros(4), 4)
        norms.append(np.linalg.norm(plant.q_ned_frd))
    e1, l1, lvec1 = invariants()
    assert abs(e1 - e0) / e0 < CONSERVATION_RTOL
    assert abs(l1 - l0) / l0 < CONSERVATION_RTOL
    # The world-frame angular momentum vector itself is constant too.
    np.testing.assert_allclose(lvec1, lvec0, rtol=0, atol=CONSERVATION_RTOL * l0)
    assert max(abs(n - 1.0) for n in norms) < 1e-14  # renormalised every step
    assert not np.allclose(plant.omega_frd_rad_s, omega0, atol=0.1)  # it really tumbled


def test_ground_holds_the_vehicle_and_take_off_works():
    af = airframe()
    plant = Plant(af)
    plant.reset([0, 0, 0], np.zeros(3), quat_from_euler(0, 0, 0.5), np.zeros(3), on_ground=True)
    hold(plant, 2.0, np.full(4, 0.3))  # 0.3 command: below hover thrust
    assert plant.landed
    assert plant.p_ned_m[2] == 0.0
    np.testing.assert_allclose(plant.v_ned_m_s, 0.0)
    hold(plant, 1.0, np.full(4, 0.9))  # above hover: climbs
    assert not plant.landed
    assert plant.p_ned_m[2] < -0.5
    assert plant.v_ned_m_s[2] < 0.0


def test_falling_vehicle_stops_at_the_ground_and_reports_impact():
    af = unpowered(airframe())
    plant = Plant(af)
    plant.reset([0, 0, -2.0], np.zeros(3), LEVEL, np.zeros(3), rotor_command=0.0)
    plant.x[13:17] = 0.0
    impacts = []
    for _ in range(500):
        plant.step(np.zeros(4), 4)
        impacts.append(plant.last_impact_m_s)
    assert plant.landed and plant.p_ned_m[2] == 0.0
    # v = sqrt(2 g h) = 6.26 m/s for 2 m; the step that touches down sees at most that.
    assert max(impacts) == pytest.approx(math.sqrt(2 * GRAVITY_M_S2 * 2.0), rel=0.01)


def test_drag_opposes_air_relative_velocity_and_wind_pushes_downwind():
    af = airframe("generic-quad-x")
    plant = Plant(af)
    plant.reset([0, 0, -10], [3.0, 0, 0], LEVEL, np.zeros(3))
    a = plant.derivative(np.full(4, af.hover_command))[3:6]
    assert a[0] == pytest.approx(-af.drag_frd_n_s_m[0] * 3.0 / af.mass_kg, rel=1e-9)
    plant.reset([0, 0, -10], np.zeros(3), LEVEL, np.zeros(3))
    plant.set_wind(velocity_ned_m_s=[0.0, 4.0, 0.0])
    a = plant.derivative(np.full(4, af.hover_command))[3:6]
    assert a[1] == pytest.approx(af.drag_frd_n_s_m[1] * 4.0 / af.mass_kg, rel=1e-9)
    plant.set_wind(velocity_ned_m_s=[0.0, 0.0, 0.0], force_ned_n=[1.0, 0.0, 0.0])
    a = plant.derivative(np.full(4, af.hover_command))[3:6]
    assert a[0] == pytest.approx(1.0 / af.mass_kg, rel=1e-9)


def test_first_order_motor_lag_time_constant():
    af = airframe()
    plant = Plant(af)
    plant.reset([0, 0, -100], np.zeros(3), LEVEL, np.zeros(3), rotor_command=0.0)
    w0 = plant.rotor_speeds_rad_s[0]
    w_target = af.motor.speed_for_command(1.0)
    tau = af.motor.time_constant_s
    n = int(round(tau / plant.dt_s))
    plant.step(np.ones(4), n)
    # After one time constant a first-order lag has covered 1 − e⁻¹ of the step.
    fraction = (plant.rotor_speeds_rad_s[0] - w0) / (w_target - w0)
    assert fraction == pytest.approx(1.0 - math.exp(-1.0), abs=1e-6)


def test_asymmetric_motor_lag_spins_up_and_down_at_its_own_time_constants():
    base = airframe()
    af = dataclasses.replace(base, motor=dataclasses.replace(
        base.motor, time_constant_s=0.02, time_constant_down_ratio=2.5))
    plant = Plant(af)
    for start, end, tau in ((0.0, 1.0, 0.02), (1.0, 0.0, 0.05)):
        plant.reset([0, 0, -100], np.zeros(3), LEVEL, np.zeros(3), rotor_command=start)
        w0, w_target = af.motor.speed_for_command(start), af.motor.speed_for_command(end)
        plant.step(np.full(4, end), int(round(tau / plant.dt_s)))
        fraction = (plant.rotor_speeds_rad_s[0] - w0) / (w_target - w0)
        assert fraction == pytest.approx(1.0 - math.exp(-1.0), abs=1e-6)


def test_a_thrust_curve_with_a_linear_term_hovers_at_its_own_command():
    """Crazyflie-like λ = 0.43: the same full thrust, more thrust at part command; the
    airframe's hover command (the curve's inverse) holds the vehicle."""
    base = airframe("crazyflie")
    af = dataclasses.replace(base, motor=dataclasses.replace(base.motor, thrust_linear=0.43))
    u = np.array([0.25, 0.5, 0.75, 1.0])
    quadratic = base.motor.thrust_for_command(u)
    assert af.motor.thrust_for_command(1.0) == pytest.approx(base.motor.thrust_max_n, rel=1e-12)
    np.testing.assert_allclose(af.motor.thrust_for_command(u),
                               (0.57 * u * u + 0.43 * u) * base.motor.thrust_max_n, rtol=1e-12)
    assert np.all(af.motor.thrust_for_command(u[:3]) > quadratic[:3])
    np.testing.assert_allclose(af.motor.command_for_thrust(af.motor.thrust_for_command(u)), u,
                               rtol=1e-12)
    plant = Plant(af)
    plant.reset([0, 0, -10], np.zeros(3), LEVEL, np.zeros(3))
    hold(plant, 1.0, np.full(4, af.hover_command))
    assert abs(plant.p_ned_m[2] + 10.0) < HOVER_DRIFT_M
    assert af.hover_command < base.hover_command


def test_dc_drive_reaches_commanded_steady_speed():
    base = airframe()
    af = dataclasses.replace(base, motor=dataclasses.replace(base.motor, model="dc"))
    plant = Plant(af)
    plant.reset([0, 0, -1000], np.zeros(3), LEVEL, np.zeros(3))
    u = np.full(4, 0.8)
    hold(plant, 0.5, u)  # mechanical time constant ~4 ms
    np.testing.assert_allclose(plant.rotor_speeds_rad_s, af.motor.speed_for_command(0.8), rtol=1e-6)
    # The hover command hovers with the DC drive as with the lag model.
    plant.reset([0, 0, -10], np.zeros(3), LEVEL, np.zeros(3))
    hold(plant, 1.0, np.full(4, af.hover_command))
    assert abs(plant.p_ned_m[2] + 10.0) < 1e-6


def test_dc_drive_rejects_too_coarse_physics_step():
    base = airframe()
    af = dataclasses.replace(base, motor=dataclasses.replace(base.motor, model="dc"))
    with pytest.raises(ValueError, match="electrical time constant"):
        Plant(af, physics_rate_hz=200.0)


def test_payload_parallel_axis_and_centre_of_mass():
    af = airframe()
    plant = Plant(af)
    plant.reset([0, 0, -5], np.zeros(3), LEVEL, np.zeros(3))
    plant.attach_payload(0.5, np.array([1e-4, 2e-4, 3e-4]), np.array([0.0, 0.0, 0.1]))
    m = 1.16 + 0.5
    c = 0.5 * 0.1 / m
    assert plant.mass_kg == pytest.approx(m)
    np.testing.assert_allclose(plant.com_offset_frd_m, [0, 0, c])
    # About the new centre of mass: the body at distance c, the payload at 0.1 − c.
    jxx = 0.013 + 1.16 * c**2 + 1e-4 + 0.5 * (0.1 - c) ** 2
    assert plant.inertia_kg_m2[0, 0] == pytest.approx(jxx, rel=1e-12)
    assert plant.inertia_kg_m2[2, 2] == pytest.approx(0.024 + 3e-4, rel=1e-12)
    assert plant.p_ned_m[2] == pytest.approx(-5 + c)  # the centre of mass moved down
    plant.attach_payload(-0.5, -np.array([1e-4, 2e-4, 3e-4]), np.array([0.0, 0.0, 0.1]))
    np.testing.assert_allclose(plant.inertia_kg_m2, af.inertia_kg_m2, atol=1e-15)
    with pytest.raises(ValueError):
        plant.attach_payload(-2.0, np.zeros(3), np.zeros(3))


def test_motor_failure_makes_a_moment():
    af = airframe()
    plant = Plant(af)
    plant.reset([0, 0, -5], np.zeros(3), LEVEL, np.zeros(3))
    plant.set_motor_efficiency(0, 0.0)  # front-right rotor, CCW
    d = plant.derivative(np.full(4, af.hover_command))
    # Rotor 1 sits front-right, at (+x, +y): its thrust made the moment (−y T, x T, +k_m ω²).
    # Without it the right side drops (positive roll), the nose drops (negative pitch) and
    # its counter-clockwise drag torque is gone (negative yaw).
    assert d[10] > 0.0 and d[11] < 0.0
    assert d[12] < 0.0
    assert d[5] > 0.0  # and sinks


def test_dryden_gusts_have_the_standard_deviation_of_the_standard():
    rng = np.random.default_rng(3)
    gusts = DrydenGusts(w20_m_s=7.7, altitude_m=30.0, mean_wind_ned_m_s=[5.0, 0.0, 0.0],
                        dt_s=0.02, rng=rng)
    samples = np.array([gusts.step() for _ in range(300_000)])
    sigmas, lengths = dryden_parameters(7.7, 30.0)
    # 6000 s is over 400 correlation times L/V of the slowest (u) filter, so the sample
    # sigma has a relative standard error near 3.5 %: 10 % is three of those.
    np.testing.assert_allclose(samples[10_000:].std(axis=0), sigmas, rtol=0.10)
    assert np.all(lengths > 0) and sigmas[2] == pytest.approx(0.77)
