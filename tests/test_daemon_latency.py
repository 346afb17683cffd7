"""The link's delay from the states' stamps (companion.daemon.latency), and the prediction:
the extra delay of each state is its offset beyond the least; nothing is predicted on a
clean link or when the vehicle's clock does not run at the wall clock's rate (a simulation
faster than real time, lockstep); the predicted state is the constant-rate one."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.daemon.latency import (MAX_HORIZON_S, MIN_SPAN_S, LinkLatency, predicted)
from companion.geometry import euler_from_quat
from companion.types import VehicleState

PERIOD_S = 0.004


def feed(latency, delays_s, rate=1.0, base_s=0.01):
    """States every PERIOD_S of vehicle time, received after ``base + delay`` (wall)."""
    horizons = []
    for k, d in enumerate(delays_s):
        t = k * PERIOD_S
        horizons.append(latency.on_state(t, t / rate + base_s + d))
    return np.array(horizons)


def test_a_clean_link_predicts_nothing():
    rng = np.random.default_rng(1)
    h = feed(LinkLatency(), rng.uniform(0.0, 0.0005, 2000))  # scheduling noise only
    assert np.all(h == 0.0)


def test_the_horizon_is_the_state_extra_delay_plus_the_mean():
    rng = np.random.default_rng(2)
    delays = rng.uniform(0.0, 0.05, 3000)
    latency = LinkLatency()
    h = feed(latency, delays)
    assert latency.mean_extra_s == pytest.approx(0.025, abs=0.004)  # of U(0, 50 ms)
    steady = slice(int(MIN_SPAN_S / PERIOD_S) + 100, None)
    # The least delay seen is ~0 of the jitter: each state's extra is its own delay.
    expected = np.clip(delays[steady] + latency.mean_extra_s, 0.0, MAX_HORIZON_S)
    # The horizon used each step's running mean (over ~100 states: its spread of U(0, 50 ms)
    # is 1.4 ms), not the final one: 7 of its standard deviations.
    assert np.max(np.abs(h[steady] - expected)) < 0.01
    # Before the clock is trusted: MIN_SPAN_S of wall time (less the jitter, in states).
    assert np.all(h[: int((MIN_SPAN_S - 0.05) / PERIOD_S)] == 0.0)


@pytest.mark.parametrize("rate", [4.0, 0.5])
def test_a_clock_not_at_real_time_predicts_nothing(rate):
    rng = np.random.default_rng(3)
    h = feed(LinkLatency(), rng.uniform(0.0, 0.05, 3000), rate=rate)
    assert np.all(h == 0.0)


def test_the_prediction_is_constant_velocity_and_body_rate():
    state = VehicleState(1.0, [1.0, 2.0, -3.0], [0.5, -1.0, 0.2], [1.0, 0.0, 0.0, 0.0],
                         [0.0, 0.0, 0.8], motor_outputs=[0.5] * 4)
    ahead = predicted(state, 0.05)
    assert ahead.t_s == pytest.approx(1.05)
    np.testing.assert_allclose(ahead.p_ned_m, [1.025, 1.95, -2.99], atol=1e-12)
    np.testing.assert_allclose(ahead.v_ned_m_s, state.v_ned_m_s)
    assert euler_from_quat(ahead.q_ned_frd)[2] == pytest.approx(0.04, abs=1e-12)
    assert math.isclose(np.linalg.norm(ahead.q_ned_frd), 1.0, abs_tol=1e-12)
