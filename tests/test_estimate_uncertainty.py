"""Estimates that settle once and stay, with a spread that tells "learnt" from "guessing".

The long flights are tools/reproduce/long_flight.py's at 5 minutes instead of 30 (the tool's
targets: after the first 60 s, mass within 0.5 % and inertia within 3 % noise-free, 1 % and
8 % with 0.005 rad/s of gyro noise); the 30-minute table is docs/results/long_flights.md.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from companion.estimation.history import (BAND_SIGMAS, SPREAD_FLOOR_RELATIVE, HistoryConfig,
                                         HistoryStack, reported_spread, student_scale)
from tools.reproduce.long_flight import CONVERGED_S, TARGETS, fly_case

SHORT_FLIGHT_S = 300.0
# The honesty target of the issue: the true error inside the reported 3-sigma band at 99 %
# of the samples after convergence.
WITHIN_3_SIGMA = 0.99
# "Learnt": a converged estimate's spread is a few per cent of its value at most (the
# controller trusts an inertia known to 10 % only halfway).
LEARNT_SD_RELATIVE = 0.05
# "Guessing": a spread of a tenth of the value or more (trusted less than halfway).
GUESS_SD_RELATIVE = 0.10


def test_least_squares_is_the_stacks_fit_and_the_spread_widens_with_the_gap():
    rng = np.random.default_rng(4)
    config = HistoryConfig(size=50, max_age_s=1e9, reject_outliers=False)
    stack = HistoryStack.empty(config, 3, 2)
    theta = np.array([1.3, -0.4])
    for i in range(40):
        y = rng.normal(size=(3, 2))
        stack, _ = stack.offer(y, y @ theta + rng.normal(scale=0.01, size=3), float(i), config,
                               False)
    ys = stack.ys[:stack.count].reshape(-1, 2)
    bs = stack.bs[:stack.count].reshape(-1)
    expected = np.linalg.lstsq(ys, bs, rcond=None)[0]
    # Both parameters solved for (k = 2: nothing eliminated), and the first given the second.
    assert stack.least_squares(2) == pytest.approx(expected, rel=1e-3)
    assert stack.least_squares(1)[0] == pytest.approx(expected[0], rel=1e-3)
    sigma = stack.standard_errors(2)
    floor_relative = SPREAD_FLOOR_RELATIVE[:2]
    floor = floor_relative * expected
    at_fit = reported_spread(expected, sigma, expected, floor_relative)
    assert at_fit == pytest.approx(np.hypot(sigma, floor))
    away = reported_spread(expected + [0.1, 0.0], sigma, expected, floor_relative)
    assert away[0] == pytest.approx(np.sqrt(sigma[0] ** 2 + 0.1 ** 2
                                            + (floor_relative[0] * (expected[0] + 0.1)) ** 2))
    assert away[1] == pytest.approx(at_fit[1])


def test_an_empty_stack_reports_no_spread():
    config = HistoryConfig()
    stack = HistoryStack.empty(config, 3, 1)
    assert np.all(np.isinf(stack.standard_errors(1)))


def test_a_few_windows_band_is_students_t_and_covers_what_it_claims():
    """A stack of 8 windows (24 equations, 4 parameters: 20 degrees of freedom) of Gaussian
    noise, 3000 times: ±3 standard errors miss the truth in about 0.9 % of the parameters
    (Student's t of 20 degrees of freedom: 0.71 %), the widened band in 0.27 %."""
    rng = np.random.default_rng(7)
    config = HistoryConfig(size=8, max_age_s=1e9, reject_outliers=False)
    theta = np.array([1.3, -0.4, 0.7, 2.0])
    inside_known = inside_widened = 0
    for _ in range(3000):
        stack = HistoryStack.empty(config, 3, 4)
        for i in range(8):
            y = rng.normal(size=(3, 4))
            stack, _ = stack.offer(y, y @ theta + rng.normal(scale=0.1, size=3), float(i),
                                   config, False)
        error = np.abs(stack.least_squares(4) - theta)
        band = BAND_SIGMAS * stack.standard_errors(4)
        inside_known += int(np.sum(error <= band))
        inside_widened += int(np.sum(error <= band * stack.band_scale))
    assert stack.residual_dof == 20
    assert stack.band_scale == pytest.approx(student_scale(20.0))
    samples = 3000 * 4
    # The two-sided 99.73 % interval, within the sampling spread of 12,000 draws (0.05 %,
    # 0.2 % allowed); the known-variance band short of 99.5 %.
    assert inside_widened / samples >= 0.995
    assert inside_known / samples < 0.995
    assert student_scale(np.inf) == 1.0 and student_scale(0.0) == np.inf
    assert student_scale(5.0) > student_scale(20.0) > student_scale(200.0) > 1.0


@pytest.fixture(scope="module")
def flights():
    """Five-minute flights, flown once for the tests below: (airframe, mission, gyro noise)."""
    cases = [("seed000-quad", "loop_hovers", 0.005), ("crazyflie", "figure8", 0.0),
             ("heavy-quad-25kg", "survey", 0.005)]
    return {c: fly_case((c[0], c[1], "icl", c[2], SHORT_FLIGHT_S)) for c in cases}


def _describe(row):
    return (f"{row['airframe']} {row['mission']} gyro {row['gyro_noise_rad_s']}: mass worst "
            f"{row['mass_worst']:.2e}, inertia worst {np.round(row['inertia_worst'], 4).tolist()}, "
            f"within 3 sigma {row['within_3sigma']}, spread/value median "
            f"{np.round(row['sd_relative_median'], 4).tolist()}")


@pytest.mark.parametrize("case", [("seed000-quad", "loop_hovers", 0.005),
                                  ("crazyflie", "figure8", 0.0)])
def test_an_excited_flight_settles_once_and_stays(flights, case):
    """Missions that turn the vehicle about every axis: the issue's targets at every sample
    from 60 s to 5 min."""
    row = flights[case]
    print(_describe(row))
    mass_tol, inertia_tol = TARGETS[case[2]]
    assert row["status"] == "ok"
    assert row["mass_worst"] <= mass_tol
    assert max(row["inertia_worst"]) <= inertia_tol
    assert all(s <= LEARNT_SD_RELATIVE for s in row["sd_relative_median"])  # and says so


@pytest.mark.parametrize("case", [("seed000-quad", "loop_hovers", 0.005),
                                  ("crazyflie", "figure8", 0.0),
                                  ("heavy-quad-25kg", "survey", 0.005)])
def test_the_reported_spread_covers_the_error(flights, case):
    """The true error inside the reported 3-sigma band at 99 % of the samples after 60 s."""
    row = flights[case]
    print(_describe(row))
    assert row["status"] == "ok"
    assert all(f >= WITHIN_3_SIGMA for f in row["within_3sigma"])
    # The spread is recorded at every 10th of a second after convergence.
    assert min(row["sigma_samples"]) >= 10 * (SHORT_FLIGHT_S - CONVERGED_S) - 1


def test_a_barely_excited_inertia_is_learnt_over_the_flight(flights):
    """The 25 kg quad's slow survey rolls and pitches it by hundredths of a radian per second,
    about the gyro's noise: a stack of 20 windows determines its roll and pitch inertia to
    20-40 %. The stack's memory (HistoryConfig.memory_s_inertia) keeps what every agreeing
    window said, and by the fifth minute they are within the noisy target and reported as
    learnt, as are the mass and the yaw inertia (180 deg turns at the row ends)."""
    row = flights[("heavy-quad-25kg", "survey", 0.005)]
    print(_describe(row))
    assert row["status"] == "ok"
    mass_tol, inertia_tol = TARGETS[0.005]
    assert all(s <= LEARNT_SD_RELATIVE for s in row["sd_relative_median"])
    assert max(row["per_minute"][-1]["inertia"]) <= inertia_tol
    assert row["mass_worst"] <= mass_tol


RIDGE_BIAS_RELATIVE = 3e-3  # the ridge's 0.1 % and three standard errors of 20 windows


def _agreeing_windows(rng, theta, count):
    for _ in range(count):
        y = rng.normal(size=(3, 2))
        yield y, y @ theta + rng.normal(scale=0.01, size=3)


def test_a_stacks_memory_keeps_what_the_windows_it_let_go_said():
    """A full stack of 20 windows stops learning; with a memory, the windows it does not keep
    still count in its fit, its standard errors shrinking like 1/√(windows) past the stack's
    size (module notes of companion.estimation.history, "Memory")."""
    rng = np.random.default_rng(7)
    theta = np.array([1.3, -0.4])
    errors = {}
    for memory_s in (0.0, 1e6):
        config = HistoryConfig(size=20, max_age_s=1e9, memory_s=memory_s)
        stack = HistoryStack.empty(config, 3, 2)
        for j, (y, b) in enumerate(_agreeing_windows(rng, theta, 500)):
            stack, _ = stack.offer(y, b, float(j), config, False)
        errors[memory_s] = stack.standard_errors(2)
        # least_squares' ridge (0.1 % of the mean eigenvalue, about zero) is 0.1 % of θ.
        assert stack.least_squares(2) == pytest.approx(theta, rel=RIDGE_BIAS_RELATIVE)
    # 500 windows against 20: five times smaller (√25), give or take the selection.
    assert np.all(errors[1e6] < errors[0.0] / 3.0)


def test_a_stacks_memory_forgets_a_vehicle_that_changed():
    """The memory describes the vehicle as it flies now: it fades with memory_s and is gone
    after a detected change: the stack restarts on a streak of windows that disagree with
    it, full as it is here, whether or not its regression asks for change detection."""
    rng = np.random.default_rng(8)
    config = HistoryConfig(size=10, max_age_s=1e9, memory_s=50.0)
    stack = HistoryStack.empty(config, 3, 2)
    for j, (y, b) in enumerate(_agreeing_windows(rng, np.array([1.3, -0.4]), 100)):
        stack, _ = stack.offer(y, b, float(j), config, False)
    remembered = stack.memory_equations
    assert remembered > 3 * 10  # the windows it let go, faded over 50 s
    faded, _ = stack.offer(*next(_agreeing_windows(rng, np.array([1.3, -0.4]), 1)), 199.0,
                           config, False)
    assert faded.memory_equations <= remembered * np.exp(-100.0 / 50.0) + 3 + 1e-9
    changed = [stack, stack]
    for j, (y, b) in enumerate(_agreeing_windows(rng, np.array([2.6, 0.4]), 3)):
        changed[0], restarted = changed[0].offer(y, b, 100.0 + j, config, True)
        changed[1], _ = changed[1].offer(y, b, 100.0 + j, config, False)
    assert restarted and changed[0].memory_equations == 0.0
    assert changed[1].flushes == 1 and changed[1].memory_equations == 0.0


def test_a_change_found_elsewhere_restarts_the_stack_only_if_its_own_windows_disagree():
    """The mass's stack detects a pickup; the inertia's stack (which does not detect change
    on its own) is kept, memory and all, while its windows agree, and restarts when a streak
    of them disagrees within the watch that follows (HistoryStack.suspected)."""
    rng = np.random.default_rng(9)
    config = HistoryConfig(size=10, max_age_s=1e9, memory_s=50.0)
    theta = np.array([1.3, -0.4])
    stack = HistoryStack.empty(config, 3, 2)
    for j, (y, b) in enumerate(_agreeing_windows(rng, theta, 60)):
        stack, _ = stack.offer(y, b, float(j), config, False)
    kept = stack.suspected(config)
    assert kept.count == stack.count and kept.memory_equations == stack.memory_equations
    assert kept.watching == 2 * config.flush_windows
    unchanged = kept
    for j, (y, b) in enumerate(_agreeing_windows(rng, theta, 2 * config.flush_windows + 1)):
        unchanged, _ = unchanged.offer(y, b, 60.0 + j, config, False)
    assert unchanged.flushes == 0 and unchanged.watching == 0
    assert unchanged.memory_equations > stack.memory_equations * np.exp(-10.0 / 50.0)
    changed, restarted = kept, False
    for j, (y, b) in enumerate(_agreeing_windows(rng, 2.0 * theta, config.flush_windows)):
        changed, restarted = changed.offer(y, b, 60.0 + j, config, False)
    assert restarted and changed.flushes == 1 and changed.memory_equations == 0.0
    # A stack whose latest window already disagreed restarts at once, as before.
    y, b = next(_agreeing_windows(rng, 2.0 * theta, 1))
    doubting, _ = stack.offer(y, b, 60.0, config, False)
    assert doubting.disagreeing == 1 and doubting.suspected(config).flushes == 1


def test_a_restarted_stacks_nuisances_stay_about_what_the_flight_had_learnt():
    """partial_fit's prior on the nuisances is centred on ``nuisance_mean``: a stack of a
    few windows returns it unchanged (zero without it: the belief), and one that determines
    them leaves it for its own fit."""
    rng = np.random.default_rng(3)
    config = HistoryConfig(size=40, max_age_s=1e9, reject_outliers=False)
    theta = np.array([2.0, 0.5, -0.3])  # one parameter, two nuisances
    learnt = np.array([0.45, -0.25])
    spread = np.array([0.1, 0.1])
    few = dataclasses.replace(HistoryStack.empty(config, 3, 3), nuisance_mean=learnt)
    y = rng.normal(size=(3, 3))
    few, _ = few.offer(y, y @ theta, 0.0, config, False)  # 3 equations: variance unknown
    assert few.partial_fit(1, None, spread)[0] == pytest.approx(learnt)
    assert HistoryStack.empty(config, 3, 3).partial_fit(1, None, spread)[0] == pytest.approx(0.0)
    many = few
    for i in range(30):
        y = rng.normal(size=(3, 3))
        many, _ = many.offer(y, y @ theta + rng.normal(scale=0.01, size=3), float(i + 1),
                             config, False)
    nu0, n = many.partial_fit(1, None, spread)[:2]
    assert nu0 - n @ theta[:1] == pytest.approx(theta[1:], abs=0.01)
