"""The geometric SE(3) controller: derivatives, and short closed loops with the plant."""

from __future__ import annotations

import copy
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from companion.control.geometric import GeometricGains
from companion.control.se3 import desired_attitude, unit_vector_derivatives
from companion.geometry import quat_to_rotmat, vee
from companion.airframes import load_airframe
from companion.trajectory import Figure8, YawMotion
from companion.types import GRAVITY_M_S2
from sitl_plant.harness.runner import run
from sitl_plant.harness.scenario import scenario_from_mapping

EXAMPLE = yaml.safe_load((Path(__file__).parent.parent / "examples" / "figure8.yaml").read_text())
RMSE_EXACT_M = 0.02  # issue requirement: figure-eight RMSE below 2 cm with exact parameters
H = 1e-5


def scenario(**changes):
    doc = copy.deepcopy(EXAMPLE)
    for key, value in changes.items():
        if value is None:
            doc.pop(key, None)
        else:
            doc[key] = value
    return doc


def test_unit_vector_derivatives_by_finite_differences():
    def a(t):
        return np.array([math.sin(t), 2.0 + math.cos(3 * t), 5.0 + t * t])

    def a_dot(t):
        return (a(t + H) - a(t - H)) / (2 * H)

    def a_ddot(t):
        return (a(t + H) - 2 * a(t) + a(t - H)) / H**2

    t = 0.7
    u, u_dot, u_ddot = unit_vector_derivatives(a(t), a_dot(t), a_ddot(t))
    unit = lambda s: a(s) / np.linalg.norm(a(s))  # noqa: E731
    np.testing.assert_allclose(u, unit(t), atol=1e-12)
    np.testing.assert_allclose(u_dot, (unit(t + H) - unit(t - H)) / (2 * H), atol=1e-6)
    np.testing.assert_allclose(u_ddot, (unit(t + H) - 2 * unit(t) + unit(t - H)) / H**2, atol=1e-3)


def test_desired_rates_are_derivatives_of_the_desired_attitude():
    traj = Figure8([0, 0, -1.5], [1.2, 0.6], 4.0, 0.0, YawMotion(0.3, 0.8, 3.0, 0.0))
    m, e3 = 1.16, np.array([0.0, 0.0, 1.0])

    def at(t):
        d = traj.derivatives(t)
        ref = traj.reference(t)
        a = m * GRAVITY_M_S2 * e3 - m * d[2]
        return desired_attitude(a, -m * d[3], -m * d[4], ref.yaw_rad, ref.yaw_rate_rad_s,
                                ref.yaw_acc_rad_s2)

    h = 1e-5
    for t in (0.3, 1.7, 2.9):
        r_d, omega_d, omega_d_dot = at(t)
        r_dot = (at(t + h)[0] - at(t - h)[0]) / (2 * h)
        np.testing.assert_allclose(omega_d, vee(r_d.T @ r_dot), atol=1e-6)
        np.testing.assert_allclose(omega_d_dot, (at(t + h)[1] - at(t - h)[1]) / (2 * h), atol=1e-4)
        assert np.abs(omega_d).max() > 0.1  # the test exercises real rotation


def test_default_gains_are_seed000_firmware_gains_on_seed000_quad():
    gains = GeometricGains.scaled_for(load_airframe("seed000-quad"))
    np.testing.assert_allclose(gains.kx, [9.31, 11.27, 8.53])
    np.testing.assert_allclose(gains.kr, [2.95, 2.95, 28.4])


def test_slow_motors_slow_the_horizontal_loop_below_the_attitude_loop_not_the_vertical():
    fast, slow = load_airframe("seed000-quad"), load_airframe("crazyflie")  # 20 and 72 ms
    g_fast, g_slow = GeometricGains.scaled_for(fast), GeometricGains.scaled_for(slow)
    w_fast = np.sqrt(g_fast.kx / fast.mass_kg)
    w_slow = np.sqrt(g_slow.kx / slow.mass_kg)
    w_roll = np.sqrt(g_slow.kr[0] / slow.inertia_diagonal[0])
    assert w_roll * slow.motor.time_constant_s == pytest.approx(0.4)  # the attitude cap
    assert w_slow[0] <= w_roll / 3.0 * (1 + 1e-12) < w_fast[0]  # horizontal: the separation
    # Vertical: the thrust needs no tilt, only the rotors: the seed's 2.7 rad/s stays.
    assert w_slow[2] == pytest.approx(w_fast[2])
    assert w_slow[2] * slow.motor.time_constant_s < 0.4


def test_tracks_figure_eight_with_exact_parameters():
    doc = scenario(events=None)
    doc["controller"] = {"type": "geometric"}
    result = run(scenario_from_mapping(doc, "figure8-exact"))
    assert result.status == "ok"
    assert result.tracking["rmse_m"] < RMSE_EXACT_M
    print(f"figure-eight, exact parameters: RMSE {result.tracking['rmse_m'] * 1e3:.3f} mm")


def test_wrong_mass_gives_the_predicted_z_offset():
    doc = scenario(events=None)
    doc["controller"] = {"type": "geometric", "belief": {"mass": 0.8 * 1.16}}
    result = run(scenario_from_mapping(doc, "figure8-light"))
    # Steady state of m z̈ = m g − f: k_z e_z = (m − m̂) g with k_z scaled to the belief.
    k_z = 8.53 * 0.8
    predicted = 0.2 * 1.16 * GRAVITY_M_S2 / k_z
    z_error = result.tracking["z_steady_state_error_m"]
    assert z_error == pytest.approx(predicted, rel=0.05)  # 5 %: figure-eight couples in a little
    assert z_error > 0.10  # large: seed 000's "geometric > 10 cm"
    # The vehicle sits below the setpoint (z larger in NED) when it believes it is lighter.
    tail = result.column("t_s") > 16.0
    assert np.mean(result.column("p_d_m")[tail] - result.column("p_ref_d_m")[tail]) > 0
    print(f"mass belief 20 % low: z steady-state error {z_error * 100:.1f} cm "
          f"(predicted {predicted * 100:.1f} cm)")


def test_recovers_from_150_degree_attitude_error():
    doc = scenario(events=None, duration_s=10)
    doc["controller"] = {"type": "geometric"}
    doc["trajectory"] = {"type": "hover", "position": [0, 0, -10]}
    doc["initial"] = {"attitude_deg": [150, 0, 30]}
    result = run(scenario_from_mapping(doc, "upside-down"))
    assert result.status == "ok"
    t = result.column("t_s")
    tilt = np.degrees([math.acos(np.clip(quat_to_rotmat(q)[2, 2], -1, 1))
                       for q in result.timeseries[:, 13:17]])
    assert tilt[0] == pytest.approx(150.0, abs=1e-6)
    assert tilt[t > 0.5].max() < 30.0  # upright within half a second
    assert tilt[t > 3.0].max() < 2.0  # and settled
    altitude_lost = result.column("p_d_m").max() + 10.0
    assert altitude_lost < 3.0
    assert result.tracking["final_error_m"] < 0.01
    print(f"150 deg recovery: tilt < 30 deg after {t[np.argmax(tilt < 30.0)]:.2f} s, "
          f"altitude lost {altitude_lost:.2f} m, final error "
          f"{result.tracking['final_error_m'] * 1e3:.3f} mm")
