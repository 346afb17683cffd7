"""The adaptive loop on actuators it does not model exactly: never less stable than the fixed
law it replaces, on a vehicle its user measured well."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from companion.airframes import load_airframe
from companion.control.icl_step import (P_BELIEF_J, P_BELIEF_MASS, P_FOLLOW_GAINS, P_SIZE,
                                        followed_gains, moment_weight, observer_gain)
from companion.estimation.actuators import effective_truth
from companion.estimation.history import HistoryConfig, HistoryStack
from sitl_plant.campaign.spec import load_campaign, sample
from sitl_plant.harness.runner import run
from sitl_plant.harness.scenario import scenario_from_mapping

CF_INERTIA = np.array([1.43e-5, 1.43e-5, 2.89e-5])
LOOP = {"type": "waypoints", "segment_s": 2.5, "repeat": 5, "yaw_amplitude_deg": 30,
        "yaw_period_s": 4.0,
        "points": [[0, 0, -1], [0.6, -0.6, -1], [0, 0.6, -1], [-0.6, -0.6, -1], [0, 0, -1]]}
# The targets for the slow-motor Crazyflie told its right mass, from 20 s on.
MASS_REL = 0.01
TRACKING_RMSE_M = 0.02
# Standard errors from random windows: the residual variance of 300-1200 equations (2-4 %)
# and the draws' own information (about 5 %) spread the ratio; 15 % is beyond both.
STANDARD_ERROR_RTOL = 0.15


def crazyflie_88ms(controller: str, inertia_factor: float):
    doc = {"airframe": {"base": "crazyflie", "motor": {"time_constant": 0.088}},
           "controller": {"type": controller,
                          "belief": {"mass": 0.03, "inertia": (inertia_factor
                                                               * CF_INERTIA).tolist()}},
           "trajectory": LOOP, "duration_s": 40.0, "seed": 3}
    return run(scenario_from_mapping(doc, "crazyflie 88 ms"))


@pytest.mark.parametrize("inertia_factor", [0.5, 1.5])
def test_a_slow_motor_crazyflie_told_its_right_mass_tracks_and_keeps_it(inertia_factor):
    """RotorPy's 72-88 ms motors, the right mass and an inertia 50 % off, with the published
    rotor drag and inflow: the mass estimate once ran to +82 % and the vehicle away (a fixed
    mass ICL gain too weak on 30 g, drag and damping fits that overpowered the loop's own
    damping, gains left at the wrong inertia). Measured: mass within 0.01 % and 1.1 cm both
    ways; the geometric law with the same belief 3.0 cm (inertia +50 %) and 72 cm (-50 %)."""
    result = crazyflie_88ms("icl", inertia_factor)
    assert result.status == "ok"
    t = result.column("t_s")
    late = t >= 20.0
    mass = result.column("est_mass_kg")[late]
    assert np.max(np.abs(mass / 0.03 - 1.0)) <= MASS_REL
    error = np.linalg.norm(result.timeseries[late, 1:4] - result.timeseries[late, 4:7], axis=1)
    assert np.sqrt(np.mean(error ** 2)) <= TRACKING_RMSE_M


def test_the_gains_follow_the_stacks_fits_as_far_as_they_are_trusted():
    prm = np.zeros(P_SIZE)
    prm[P_BELIEF_MASS] = 2.0
    prm[P_FOLLOW_GAINS] = 1.0
    prm[P_BELIEF_J:P_BELIEF_J + 3] = [0.01, 0.02, 0.04]
    gains = np.arange(1.0, 13.0).reshape(4, 3)
    fits = np.array([3.0, 0.02, 0.02, 0.02])  # mass 1.5x, inertia 2x, 1x, 0.5x the belief

    def trusted(w):
        return np.concatenate([np.full(4, w), fits])

    untrusted = followed_gains(gains, trusted(0.0), prm)
    np.testing.assert_array_equal(untrusted, gains)
    full = followed_gains(gains, trusted(1.0), prm)
    np.testing.assert_allclose(full[:2], 1.5 * gains[:2], rtol=1e-15)  # m_fit / m_b
    np.testing.assert_allclose(full[2:], gains[2:] * [2.0, 1.0, 0.5], rtol=1e-15)
    half = followed_gains(gains, trusted(0.5), prm)
    np.testing.assert_allclose(half[:2], 1.25 * gains[:2], rtol=1e-15)
    np.testing.assert_allclose(half[2:], gains[2:] * [1.5, 1.0, 0.75], rtol=1e-15)
    prm[P_FOLLOW_GAINS] = 0.0
    np.testing.assert_array_equal(followed_gains(gains, trusted(1.0), prm), gains)


def test_the_rate_observer_engages_as_far_as_the_inertia_is_trusted():
    assert observer_gain(0.2, np.zeros(4)) == 1.0  # the gyro alone
    assert observer_gain(0.2, np.ones(4)) == pytest.approx(0.2)
    assert observer_gain(0.2, np.array([1.0, 1.0, 0.5, 1.0])) == pytest.approx(0.6)  # weakest
    assert observer_gain(0.0, np.ones(4)) == 1.0  # no observer configured


def test_the_moment_observer_waits_for_the_data_to_confirm_the_inertia():
    theta_j = np.array([0.06, 0.06, 0.1, 0.0, 0.0, 0.0])  # 6x the fits below

    def trust(w, fit_xy):
        return np.array([w, w, w, w, 1.0, fit_xy, fit_xy, 0.1])

    assert moment_weight(0.0, theta_j, trust(0.0, 0.06)) == 0.0  # the stack determines nothing
    assert moment_weight(0.0, theta_j, trust(0.9, 0.01)) == 0.0  # determined, Ĵ 6x the fit
    assert moment_weight(0.0, theta_j, trust(0.1, 0.05)) == 1.0  # within OBSERVER_AGREEMENT
    assert moment_weight(1.0, theta_j, trust(0.0, 0.01)) == 1.0  # held after a restart


def test_a_stack_knows_how_well_it_determines_each_parameter():
    """Standard errors shrink like 1/√(windows) for windows of the same excitation and the
    same noise; none (inf) before the stack has twice as many equations as parameters (with
    fewer, the fit absorbs the noise and its residual variance says nothing)."""
    rng = np.random.default_rng(4)
    config = HistoryConfig(size=400, max_age_s=1e9, reject_outliers=False)
    theta = np.array([1.5, -0.5])
    stack = HistoryStack.empty(config, 3, 2)
    assert np.all(np.isinf(stack.standard_errors(2)))
    errors = {}
    y = rng.standard_normal((3, 2))
    stack, _ = stack.offer(y, y @ theta, 0.0, config, False)  # 3 equations, 2 parameters
    assert np.all(np.isinf(stack.standard_errors(2)))
    for j in range(400):
        y = rng.standard_normal((3, 2))
        stack, _ = stack.offer(y, y @ theta + 0.01 * rng.standard_normal(3), float(j), config,
                               False)
        if stack.count in (100, 400):
            errors[stack.count] = stack.standard_errors(2)
    np.testing.assert_allclose(errors[100] / errors[400], 2.0, rtol=STANDARD_ERROR_RTOL)
    np.testing.assert_allclose(errors[400], 0.01 / np.sqrt(1200), rtol=STANDARD_ERROR_RTOL)


# Run 459 of examples/campaign-actuators.yaml: the 25 kg quad on motors 2x slower than the
# belief says (99.5 ms against 50.8), a thrust curve with a 17 % linear term, the belief
# 17 % heavy and 25 % high in inertia. Its yaw loop at the roll loop's scaling asked ten times
# the rotors' yaw authority, rang up and spun the vehicle into the ground at 8.5 s with ICL
# (the geometric law, told the same, flew). A lost vehicle ends far beyond this bound; ICL
# with the yaw loop held to the seed's ω τ tracks within 5 cm here.
HEAVY_SLOW_MOTORS_RUN = 459
HEAVY_SLOW_MOTORS_RMSE_M = 0.3  # half the arm length
ACTUATOR_CAMPAIGN = Path(__file__).resolve().parent.parent / "examples" / "campaign-actuators.yaml"


def test_a_heavy_quad_on_motors_twice_as_slow_as_believed_keeps_its_yaw_and_flies():
    doc = sample(load_campaign(ACTUATOR_CAMPAIGN))[HEAVY_SLOW_MOTORS_RUN].scenario
    result = run(scenario_from_mapping(doc, f"actuator campaign run {HEAVY_SLOW_MOTORS_RUN}"))
    assert result.status == "ok"
    assert result.tracking["rmse_m"] < HEAVY_SLOW_MOTORS_RMSE_M
    print(f"heavy quad, motors 2x slow: RMSE {result.tracking['rmse_m'] * 100:.1f} cm")


# Run 200 of the same campaign: a Crazyflie on 41 ms motors (0.57x the file's 72 ms) with a
# 31 % linear thrust term, told a mass 27 % heavy, an inertia 49 % high, a lag of 43 ms and a
# thrust coefficient 18 % low, its motor outputs reported. Its inertia stack's fourth window
# (12 equations for 11 parameters) fitted itself to a residual variance of 3.5e-17, 1e-5 of
# the next window's; standard errors of 1 % then trusted a fit with J_xx negative and the
# vehicle crashed at 2.9 s (the geometric law, told the same, flew). The variance now waits
# for twice as many equations as parameters: ICL tracks within 2 mm here.
CRAZYFLIE_EARLY_FIT_RUN = 200
CRAZYFLIE_EARLY_FIT_RMSE_M = 0.023  # half the arm length (46 mm)


def test_a_stack_that_just_determines_the_inertia_does_not_steer_the_loop():
    doc = sample(load_campaign(ACTUATOR_CAMPAIGN))[CRAZYFLIE_EARLY_FIT_RUN].scenario
    result = run(scenario_from_mapping(doc, f"actuator campaign run {CRAZYFLIE_EARLY_FIT_RUN}"))
    assert result.status == "ok"
    assert result.tracking["rmse_m"] < CRAZYFLIE_EARLY_FIT_RMSE_M


# tools/bench/margins.py's gain margin on generic-quad-x: the vehicle's inertia 1/6.2 of the
# belief's. The moment observer, compensating from the start, took Ĵ's own error for an
# unexplained moment and rang the loop 1.5 m (8.9 arm lengths) off the mission before the
# stack learnt the inertia; it now waits for the data to confirm Ĵ (0.16 m; the geometric
# law told the same 0.17 m). The margins tool fails a flight beyond 2 arm lengths.
GAIN_MARGIN_CASE = 6.2
GAIN_MARGIN_PEAK_ARMS = 2.0
MARGINS_LOOP = {**LOOP, "repeat": 3,
                "points": [[0, 0, -1.5], [0.6, -0.6, -1.5], [0, 0.6, -1.5], [-0.6, -0.6, -1.5],
                           [0, 0, -1.5]]}  # the margins tool's


def test_told_an_inertia_six_times_the_vehicles_icl_holds_its_mission():
    af = load_airframe("generic-quad-x")
    doc = {"airframe": {"base": "generic-quad-x", "scale": {"inertia": 1.0 / GAIN_MARGIN_CASE}},
           "controller": {"type": "icl", "belief": {"inertia": af.inertia_diagonal.tolist()}},
           "trajectory": MARGINS_LOOP, "sensors": {"gyro_noise_std": 0.005},
           "duration_s": 20.0, "seed": 1}
    result = run(scenario_from_mapping(doc, "generic-quad-x, inertia 1/6.2 of the belief's"))
    assert result.status == "ok"
    t = result.column("t_s")
    error = np.linalg.norm(result.timeseries[:, 1:4] - result.timeseries[:, 4:7], axis=1)
    assert error[t >= 2.0].max() < GAIN_MARGIN_PEAK_ARMS * af.arm_length_m


# A belief whose rotor torque-to-thrust ratio k_m / k_f is off (here k_f believed 18 % low,
# k_m right): the roll and pitch moments are learnt in its k_f units, the yaw moment in
# k_m's, so the truth the estimates must reach is J_xx, J_yy x 0.82 and J_zz itself (and the
# mass x 0.82). Held to the exact inertia triangle, and with the roll and pitch rows'
# gyroscopic J_zz taken from the yaw row, this flight ended with J_xx 14.5 % high and J_zz
# 4.8 % low; measured now: all three within 0.001 %. 3 % is the issue's 10 % with room
# for the noise-free flight's scatter, and a third of the old error.
UNITS_INERTIA_REL = 0.03
UNITS_LOOP = {**LOOP, "repeat": 4, "points": [[0, 0, -1.5], [0.6, -0.6, -1.5], [0, 0.6, -1.5],
                                              [-0.6, -0.6, -1.5], [0, 0, -1.5]]}


# tools/bench/margins.py's delay margin on typhoon-h480: at 30 ms of extra input delay both
# laws ring the attitude loop at about its crossover (the geometric law's roll rate swings
# 2.4 rad/s), and the moment observer, whose residual is then the delay's own moment error,
# compensated the ringing and grew it to 8 rad/s, 3.5 arm lengths off (ICL's margin 28 ms
# against the geometric law's 30). Compensating only the share whose sign holds, it swings
# 0.26 arm lengths, the geometric law 0.42.
DELAY_MARGIN_CASE_S = 0.030


def test_at_the_geometric_laws_delay_margin_icl_still_holds_its_mission():
    af = load_airframe("typhoon-h480")
    doc = {"airframe": "typhoon-h480",
           "controller": {"type": "icl", "belief": {"inertia": af.inertia_diagonal.tolist()}},
           "trajectory": MARGINS_LOOP, "sensors": {"gyro_noise_std": 0.005},
           "duration_s": 20.0, "control_delay_s": DELAY_MARGIN_CASE_S, "seed": 1}
    result = run(scenario_from_mapping(doc, "typhoon-h480, 30 ms extra delay"))
    assert result.status == "ok"
    t = result.column("t_s")
    error = np.linalg.norm(result.timeseries[:, 1:4] - result.timeseries[:, 4:7], axis=1)
    assert error[t >= 2.0].max() < GAIN_MARGIN_PEAK_ARMS * af.arm_length_m


def test_a_wrong_torque_to_thrust_ratio_is_learnt_as_units_not_as_inertia():
    k_f_scale = 0.82
    doc = {"airframe": "seed000-quad",
           "controller": {"type": "icl", "belief": {"scale": {"mass": 0.8, "inertia": 1.4,
                                                              "motor": {"k_f": k_f_scale}}}},
           "trajectory": UNITS_LOOP, "duration_s": 40.0, "metrics_from_s": 20.0, "seed": 4}
    result = run(scenario_from_mapping(doc, "seed000-quad, k_f believed 18 % low"))
    assert result.status == "ok"
    truth = load_airframe("seed000-quad").inertia_diagonal * np.array([k_f_scale, k_f_scale, 1.0])
    learnt = np.array([result.column(f"est_j{a}_kg_m2")[-1] for a in ("xx", "yy", "zz")])
    print(f"inertia in the belief's units: {np.round(learnt / truth - 1.0, 5).tolist()}")
    assert np.max(np.abs(learnt / truth - 1.0)) <= UNITS_INERTIA_REL


# A thrust curve 43 % linear in the speed (the Crazyflie's share) on the 25 kg quad, which the
# belief's k_f w^2 does not know: its 30 deg yaw oscillation turns the rotor pairs far apart,
# and that spread, read through a quadratic curve, looked like weight (+2.1 % at the end of
# this flight). The mass regression's spread term takes it: measured -0.3 %, and the thrust
# asks for the spread's cost (without that, 6.3 cm RMSE from 20 s instead of 1.5; 1.3 before
# the spread term). The truth is the mass in the belief's thrust units at equal rotor speeds
# (companion.estimation.actuators.effective_truth); 1 % is half the campaign's 2 % target.
# The same spread made moments the quadratic curve does not predict (a yaw spread times a
# pitch command rolls the vehicle): J_yy -11.6 % before the rotational regression's κ_M
# column, measured -0.2 % with it; the truth the inertia in the units of the belief's thrust
# slope at hover (effective_truth again), 5 % half the campaign's 10 % target.
LINEAR_CURVE_MASS_REL = 0.01
LINEAR_CURVE_INERTIA_REL = 0.05
LINEAR_CURVE_RMSE_M = 0.04  # from 20 s: a fifteenth of the arm (0.6 m); 6.3 cm fails it


def test_a_thrust_curve_with_a_linear_term_does_not_read_the_rotors_spread_as_weight_or_inertia():
    doc = {"airframe": {"base": "heavy-quad-25kg", "motor": {"thrust_linear": 0.43}},
           "controller": {"type": "icl", "belief": {"motor": {"thrust_linear": 0.0},
                                                    "scale": {"mass": 0.8}}},
           "trajectory": UNITS_LOOP, "duration_s": 40.0, "metrics_from_s": 20.0, "seed": 4}
    scenario = scenario_from_mapping(doc, "heavy quad, 43 % linear thrust")
    result = run(scenario)
    assert result.status == "ok"
    effective, inertia = effective_truth(scenario.airframe, scenario.belief)
    learnt = result.column("est_mass_kg")[-1]
    learnt_j = np.array([result.column(f"est_j{axis}_kg_m2")[-1] for axis in ("xx", "yy", "zz")])
    print(f"mass {learnt / effective - 1.0:+.4f}, inertia "
          f"{np.round(learnt_j / inertia - 1.0, 4).tolist()}, "
          f"RMSE {result.tracking['rmse_m'] * 100:.1f} cm")
    assert abs(learnt / effective - 1.0) <= LINEAR_CURVE_MASS_REL
    assert np.max(np.abs(learnt_j / inertia - 1.0)) <= LINEAR_CURVE_INERTIA_REL
    assert result.tracking["rmse_m"] <= LINEAR_CURVE_RMSE_M
