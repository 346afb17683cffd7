"""The arm models of seeds 002 and 004: identities the controllers rely on, checked on random
states, and the observer's algebra."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robot_arm.control import rrp, two_link
from robot_arm.control.trajectories import quintic, seed002_cycles
from companion.estimation.velocity_observer import (ObserverGains, VelocityObserver,
                                                    bounded_error)
from robot_arm.sim.rrp import RRPArm
from robot_arm.sim.two_link import TwoLinkArm

RTOL_IDENTITY = 1e-12  # exact algebra in float64
FD_STEP_S = 1e-6
ATOL_FD = 1e-6  # central differences at 1e-6 s of functions with O(100) third derivatives
THETA = np.array(two_link.THETA_SEED002)


def test_the_regressor_is_the_model():
    rng = np.random.default_rng(2)
    for _ in range(50):
        q, v, a = rng.normal(size=(3, 2)) * 3
        lhs = two_link.regressor(q, v, a) @ THETA
        rhs = two_link.mass_matrix(q, THETA) @ a + two_link.coriolis(q, v, THETA) @ v
        assert np.allclose(lhs, rhs, rtol=RTOL_IDENTITY, atol=RTOL_IDENTITY)


def test_the_corrected_coriolis_matrix_makes_mdot_minus_2c_skew():
    rng = np.random.default_rng(3)
    for _ in range(50):
        q, v = rng.normal(size=(2, 2)) * 3
        n = two_link.mass_matrix_rate(q, v, THETA) - 2 * two_link.coriolis(q, v, THETA)
        assert np.abs(n + n.T).max() < RTOL_IDENTITY


def test_the_regressor_rate_is_the_time_derivative_along_the_trajectory():
    ref = seed002_cycles()
    for t in (0.7, 1.9, 6.3, 15.1):
        numeric = (two_link.regressor(*ref(t + FD_STEP_S)[:3])
                   - two_link.regressor(*ref(t - FD_STEP_S)[:3])) / (2 * FD_STEP_S)
        assert np.abs(numeric - two_link.regressor_rate(*ref(t))).max() < ATOL_FD


@pytest.mark.parametrize("reference", [seed002_cycles(), quintic([0, 1, 2], [1, -1, 0], 1.5)])
def test_trajectory_derivatives_are_consistent(reference):
    for t in (0.3, 1.1, 1.4, 2.5, 14.9):
        ahead, behind, now = reference(t + FD_STEP_S), reference(t - FD_STEP_S), reference(t)
        for i in range(3):
            assert np.allclose((ahead[i] - behind[i]) / (2 * FD_STEP_S), now[i + 1],
                               atol=ATOL_FD * 10)


def test_the_seed002_trajectory_is_fourteen_cycles_from_rest_to_rest():
    ref = seed002_cycles()
    start, end = ref(0.0), ref(16.0)
    for x in (start, end):
        assert np.allclose(x[1], 0) and np.allclose(x[2], 0)
    # 14 cycles: the end is where it started
    assert np.allclose(start[0], end[0], atol=1e-12)


def test_an_inertia_that_is_not_positive_definite_is_refused():
    with pytest.raises(ValueError, match="positive definite"):
        two_link.TwoLinkParams(1.0, 0.5, 0.6)


def test_the_plant_accelerations_solve_the_model():
    """The simulated arms' q'' satisfy the controller-side model they were written apart from."""
    rng = np.random.default_rng(5)
    arm = TwoLinkArm(torque_limit_nm=None)
    rrp_arm = RRPArm(drive_order=0)
    a = rrp.RRPParams()
    for _ in range(20):
        q, v, tau = rng.normal(size=(3, 2))
        qdd = arm.rates(arm.state(q, v), tau)[2:]
        model = two_link.mass_matrix(q, THETA) @ qdd + two_link.coriolis(q, v, THETA) @ v
        assert np.allclose(model, tau, atol=1e-12)
        q3, v3, p3 = rng.normal(size=(3, 3))
        qdd3 = rrp_arm.rates(rrp_arm.state(q3, v3), p3)[3:6]
        assert np.allclose(rrp.inertia(q3, a) @ qdd3 + rrp.bias(q3, v3, a), p3, atol=1e-12)
        assert math.isclose(rrp.kinetic_energy(q3, v3, a), 0.5 * v3 @ rrp.inertia(q3, a) @ v3,
                            rel_tol=1e-12)


def test_a_locked_joint_stays_still():
    arm = RRPArm(drive_order=2, locked=(True, False, True))
    x = arm.integrate(arm.state([0.1, 0.2, 0.3], [0, 0, 0]), np.array([5.0, 5.0, 5.0]), 1e-3, 100)
    assert np.allclose(x[[0, 2]], [0.1, 0.3]) and abs(x[1] - 0.2) > 1e-3


def test_the_bounded_error_saturates_at_lambda_c():
    e = np.array([-1e6, -1.0, 0.0, 1e-3, 1e6])
    ec = bounded_error(e, 5.0)
    assert np.all(np.abs(ec) < 5.0) and ec[3] == pytest.approx(5e-3, rel=1e-2)


def test_the_observer_converges_on_a_tracked_motion():
    """Moving at the desired velocity with no tracking error, the estimate is that velocity after
    the initial error decays (rate eta1 + eta2), up to the Euler step's lag: the position moves
    by the mean velocity over a step, the estimate uses the one at its start, an error of about
    eta2 / (eta1 + eta2) * |x''| dt / 2 = 1.5e-3 here."""
    obs = VelocityObserver(ObserverGains(25.0, 75.0, 5.0), np.array([0.1]))
    dt = 0.004
    for k in range(300):
        t = k * dt
        x = np.array([math.sin(t)])
        v_hat = obs.step(x, x, np.array([math.cos(t)]), dt)
    assert abs(v_hat[0] - math.cos(t)) < 2e-3
