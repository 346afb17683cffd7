"""The plant's rotor and frame aerodynamics: the direction and size of each term.

Each term is switched on alone on seed000-quad, the state derivative compared with the ideal
plant's at the same state (rotors spinning at hover speed), and the difference checked
against the closed form of :class:`companion.types.Aerodynamics`.
"""

from __future__ import annotations

import numpy as np
import pytest

from companion.airframes import load_airframe
from sitl_plant.physics.plant import Plant

EXACT = 1e-12  # the same arithmetic on both sides, in another order
W = 800.0  # rad/s, every rotor


def _plants(**aero):
    ideal = load_airframe("seed000-quad")
    with_aero = load_airframe({"base": "seed000-quad", "aerodynamics": aero})
    return ideal, with_aero


def _difference(aero: dict, v_ned=(0.0, 0.0, 0.0), omega=(0.0, 0.0, 0.0), z=-5.0):
    """(Δ force NED, Δ moment FRD) that the terms in ``aero`` add at this state."""
    out = []
    for airframe in _plants(**aero):
        plant = Plant(airframe)
        plant.reset([0.0, 0.0, z], np.array(v_ned, dtype=float), [1.0, 0.0, 0.0, 0.0],
                    np.array(omega, dtype=float))
        plant.x[13:17] = W
        u = np.full(4, (W - 100.0) / 900.0)  # holds the rotors at W (no spin-up term)
        d = plant.derivative(u)
        j = airframe.inertia_kg_m2
        omega_v = np.array(omega, dtype=float)
        moment = j @ d[10:13] + np.cross(omega_v, j @ omega_v)
        force = airframe.mass_kg * (d[3:6] - np.array([0.0, 0.0, 9.80665]))
        out.append((force, moment))
    (f0, m0), (f1, m1) = out
    return f1 - f0, m1 - m0


def test_rotor_drag_opposes_the_airspeed_in_the_rotor_plane():
    k_d = 1e-4
    force, moment = _difference({"rotor_drag": k_d}, v_ned=(2.0, 0.0, 0.0))
    np.testing.assert_allclose(force, [-4 * k_d * W * 2.0, 0.0, 0.0], atol=EXACT)
    np.testing.assert_allclose(moment, 0.0, atol=EXACT)  # rotors in the plane of the CoM


def test_rotor_drag_damps_yaw_rotation():
    """Spinning about z, each rotor moves tangentially: its H-force makes a moment against
    the rotation, −4 k_d ω |r|² Ω_z."""
    k_d, wz = 1e-4, 2.0
    arm = load_airframe("seed000-quad").arm_length_m
    force, moment = _difference({"rotor_drag": k_d}, omega=(0.0, 0.0, wz))
    assert moment[2] == pytest.approx(-4 * k_d * W * arm * arm * wz, rel=1e-12)
    np.testing.assert_allclose(force, 0.0, atol=EXACT)


def test_axial_inflow_costs_thrust_when_climbing():
    k_z = 1e-4
    force, _ = _difference({"inflow": k_z}, v_ned=(0.0, 0.0, -1.0))  # climbing at 1 m/s
    assert force[2] == pytest.approx(4 * k_z * W * 1.0, rel=1e-12)  # less up-force (NED +z)


def test_translational_lift_adds_thrust_in_forward_flight():
    k_h = 1e-3
    force, _ = _difference({"translational_lift": k_h}, v_ned=(2.0, 0.0, 0.0))
    assert force[2] == pytest.approx(-4 * k_h * 4.0, rel=1e-12)  # more up-force
    assert abs(force[0]) < EXACT


def test_blade_flapping_pitches_the_nose_up_into_the_relative_wind():
    k_flap = 1e-5
    _, moment = _difference({"flapping": k_flap}, v_ned=(2.0, 0.0, 0.0))
    np.testing.assert_allclose(moment, [0.0, 4 * k_flap * W * 2.0, 0.0], atol=EXACT)
    assert moment[1] > 0.0  # + pitch in FRD: nose up


def test_parasitic_drag_is_quadratic_in_the_airspeed():
    c = [0.05, 0.08, 0.1]
    force, _ = _difference({"parasitic_drag": c}, v_ned=(3.0, 0.0, 0.0))
    np.testing.assert_allclose(force, [-0.05 * 3.0 * 3.0, 0.0, 0.0], atol=EXACT)
    force_y, _ = _difference({"parasitic_drag": c}, v_ned=(0.0, -2.0, 0.0))
    np.testing.assert_allclose(force_y, [0.0, 0.08 * 2.0 * 2.0, 0.0], atol=EXACT)


def test_ground_effect_adds_thrust_near_the_ground_only():
    radius = 0.127  # a 10-inch propeller
    thrust = 4 * load_airframe("seed000-quad").motor.k_f_n_s2 * W * W
    near, _ = _difference({"ground_effect_rotor_radius": radius}, z=-radius)
    assert -near[2] == pytest.approx(thrust * (1 / (1 - 1 / 16) - 1), rel=1e-9)
    far, _ = _difference({"ground_effect_rotor_radius": radius}, z=-20 * radius)
    assert -far[2] == pytest.approx(thrust * (1 / (1 - (1 / 80) ** 2) - 1), rel=1e-9)
    assert -far[2] < 0.01 * -near[2]


def test_the_shipped_crazyflie_has_the_published_rotor_coefficients():
    aero = load_airframe("crazyflie").aerodynamics
    assert aero.rotor_drag == pytest.approx(10.2506e-7) and aero.inflow == pytest.approx(7.553e-7)
    assert load_airframe("seed000-quad").aerodynamics.active is False  # the seeds: ideal rotors
