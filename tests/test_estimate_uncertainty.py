"""Estimates that settle once and stay, with a spread that tells "learnt" from "guessing".

The long flights are tools/reproduce/long_flight.py's at 5 minutes instead of 30 (the tool's
targets: after the first 60 s, mass within 0.5 % and inertia within 3 % noise-free, 1 % and
8 % with 0.005 rad/s of gyro noise); the 30-minute table is docs/results/long_flights.md.
"""

from __future__ import annotations

import numpy as np
import pytest

from companion.estimation.history import (SPREAD_FLOOR_RELATIVE, HistoryConfig, HistoryStack,
                                         reported_spread)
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


def test_a_barely_excited_inertia_is_reported_as_a_guess(flights):
    """The 25 kg quad's slow survey rolls and pitches it by hundredths of a radian per second,
    about the gyro's noise: its roll and pitch inertia are not determined (they come out
    10-40 % off) and the spread says so (a median above GUESS_SD_RELATIVE), while the mass
    and the yaw inertia (180 deg turns at the row ends) are learnt."""
    row = flights[("heavy-quad-25kg", "survey", 0.005)]
    print(_describe(row))
    assert row["status"] == "ok"
    sd = row["sd_relative_median"]
    assert sd[1] >= GUESS_SD_RELATIVE and sd[2] >= GUESS_SD_RELATIVE
    assert sd[0] <= LEARNT_SD_RELATIVE and sd[3] <= LEARNT_SD_RELATIVE
    assert row["mass_worst"] <= TARGETS[0.005][0]
