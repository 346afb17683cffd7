"""Trajectories: derivatives by finite differences, C⁴ ramps, waypoint interpolation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.config import ConfigError, Section
from companion.trajectory import (Circle, Figure8, PiecewisePolynomial, YawMotion, phase,
                                  trajectory_from_config)

H = 1e-4  # central-difference step (s): truncation ~h² f''' ≈ 1e-8 relative here
FD_RTOL = 1e-5
FD_ATOL = 1e-6


def central(f, t, h=H):
    return (f(t + h) - f(t - h)) / (2.0 * h)


TRAJECTORIES = {
    "figure8": Figure8([0, 0, -1.5], [1.2, 0.6], 8.0, 8.0, YawMotion(0.2, 0.5, 5.0, 8.0)),
    "circle": Circle([1, 2, -3], 1.5, 6.0, 3.0, YawMotion()),
    "waypoints": PiecewisePolynomial.through_points(
        np.array([[0, 0, -1], [0.6, -0.6, -1], [0, 0.6, -1.2], [-0.6, -0.6, -1], [0, 0, -1]]),
        2.5, YawMotion()),
}


@pytest.mark.parametrize("name", TRAJECTORIES)
@pytest.mark.parametrize("t", [0.7, 3.3, 7.99, 8.01, 9.2])
def test_each_derivative_is_the_time_derivative_of_the_previous(name, t):
    traj = TRAJECTORIES[name]
    for k in range(4):
        numeric = central(lambda s: traj.derivatives(s)[k], t)
        np.testing.assert_allclose(numeric, traj.derivatives(t)[k + 1], rtol=FD_RTOL,
                                   atol=FD_ATOL * max(1.0, np.abs(traj.derivatives(t)[k + 1]).max()))


def test_yaw_rate_and_acceleration_are_derivatives_of_yaw():
    traj = TRAJECTORIES["figure8"]
    for t in (1.0, 4.0, 9.0):
        ref = traj.reference(t)
        assert central(lambda s: traj.reference(s).yaw_rad, t) == pytest.approx(ref.yaw_rate_rad_s, rel=1e-6)
        assert central(lambda s: traj.reference(s).yaw_rate_rad_s, t) == pytest.approx(
            ref.yaw_acc_rad_s2, rel=1e-5, abs=1e-7)


def test_phase_ramp_is_c4_and_reaches_full_rate():
    rate, ramp = 2.0, 3.0
    before, after = phase(ramp - 1e-9, rate, ramp), phase(ramp + 1e-9, rate, ramp)
    np.testing.assert_allclose(before, after, atol=1e-7)
    np.testing.assert_allclose(phase(0.0, rate, ramp), np.zeros(5))
    np.testing.assert_allclose(phase(10.0, rate, ramp)[1:], [rate, 0, 0, 0])


@pytest.mark.parametrize("name", ["figure8", "circle", "waypoints"])
def test_starts_at_rest(name):
    d = TRAJECTORIES[name].derivatives(0.0)
    np.testing.assert_allclose(d[1:3], 0.0, atol=1e-12)


def test_waypoints_pass_through_points_and_rest_at_the_end():
    points = np.array([[0, 0, -1], [2, 0, -2], [2, 3, -2], [0, 0, -1]], dtype=float)
    traj = PiecewisePolynomial.through_points(points, 2.0, YawMotion())
    for i, p in enumerate(points):
        np.testing.assert_allclose(traj.derivatives(2.0 * i)[0], p, atol=1e-12)
    end = traj.derivatives(6.0)
    np.testing.assert_allclose(end[1:3], 0.0, atol=1e-9)
    np.testing.assert_allclose(traj.derivatives(100.0)[0], points[-1], atol=1e-12)
    assert traj.duration_s == pytest.approx(6.0)


def test_after_its_end_a_spline_holds_its_last_point_at_rest():
    """The spline ends with zero velocity and acceleration, not zero jerk and snap: after the
    end (and before the start) the reference is the end point with no derivative at all,
    or the attitude loop would be asked for a body rate for ever."""
    points = np.array([[0, 0, -1], [2, 0, -2], [2, 3, -2], [0, 0, -1]], dtype=float)
    traj = PiecewisePolynomial.through_points(points, 2.0, YawMotion())
    assert np.max(np.abs(traj.derivatives(6.0 - 1e-9)[3:])) > 1e-3  # jerk, snap at the end
    for t in (6.0, 6.5, 1000.0):
        d = traj.derivatives(t)
        np.testing.assert_allclose(d[0], points[-1], atol=1e-12)
        np.testing.assert_array_equal(d[1:], 0.0)
    np.testing.assert_array_equal(traj.derivatives(-1.0)[1:], 0.0)


def test_figure8_extent_matches_size():
    traj = TRAJECTORIES["figure8"]
    pts = np.array([traj.derivatives(t)[0] for t in np.linspace(8.0, 16.0, 2001)])
    assert np.ptp(pts[:, 0]) == pytest.approx(1.2, rel=1e-4)
    assert np.ptp(pts[:, 1]) == pytest.approx(0.6, rel=1e-4)


def test_config_errors_name_the_key():
    with pytest.raises(ConfigError, match=r"f.yaml: trajectory.period_s: missing"):
        trajectory_from_config(Section({"type": "circle", "center": [0, 0, -1], "radius": 1},
                                       "f.yaml", "trajectory"))
    with pytest.raises(ConfigError, match=r"trajectory.type: expected one of"):
        trajectory_from_config(Section({"type": "spiral"}, "f.yaml", "trajectory"))
    with pytest.raises(ConfigError, match=r"trajectory.points\[1\]: expected a list of 3"):
        trajectory_from_config(Section({"type": "waypoints", "points": [[0, 0, 0], [1, 2]],
                                        "segment_s": 1}, "f.yaml", "trajectory"))
    with pytest.raises(ConfigError, match=r"trajectory.radus: unknown key"):
        trajectory_from_config(Section({"type": "circle", "center": [0, 0, -1], "radus": 1,
                                        "radius": 1, "period_s": 3}, "f.yaml", "trajectory"))


def test_repeat_flies_a_closed_loop_again():
    section = Section({"type": "waypoints", "points": [[0, 0, -1], [1, 0, -1], [0, 0, -1]],
                       "segment_s": 1.0, "repeat": 3}, "f.yaml", "trajectory")
    traj = trajectory_from_config(section)
    assert traj.duration_s == pytest.approx(6.0)
    np.testing.assert_allclose(traj.derivatives(3.0)[0], [1, 0, -1], atol=1e-12)
    assert math.isclose(traj.derivatives(4.0)[0][0], 0.0, abs_tol=1e-12)
