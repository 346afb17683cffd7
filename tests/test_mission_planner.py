"""The mission planner (mission/planner.py): minimum snap / jerk and seed 004's spline through
waypoints, scaled in time to the limits.

Tolerances: ``CONTINUITY_TOL`` 1e-9 of each derivative's largest value over the trajectory
(double precision with normalised segment times leaves ~1e-12; 1e-9 leaves room for 200
waypoints); waypoints to 1e-9 of the mission's extent; limits to 1e-9 above (the maxima come
from polynomial roots, exact to round-off) and touched within 1 % (the issue's figure).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from companion.config import Section
from companion.trajectory import PiecewisePolynomial, trajectory_from_config
from mission.planner import Limits, PlanningError, Waypoint, _cost_matrix, plan

CONTINUITY_TOL = 1e-9
LIMIT_TOUCH = 0.01
SMOOTHNESS = {"minsnap": 6, "minjerk": 4, "spline43": 2}  # derivatives continuous


def random_waypoints(n: int, seed: int, yaw: bool = False) -> list[Waypoint]:
    rng = np.random.default_rng(seed)
    pts = np.cumsum(rng.uniform(-3.0, 3.0, (n, 3)), axis=0)
    return [Waypoint(p, float(rng.uniform(-math.pi, math.pi)) if yaw else None) for p in pts]


def derivative_at(coeffs: np.ndarray, tau: float, der: int) -> np.ndarray:
    """dᵈᵉʳ/dtᵈᵉʳ of one segment's polynomials (axes, powers; local time) at ``tau``."""
    out = np.zeros(coeffs.shape[0])
    for k in range(der, coeffs.shape[1]):
        out += coeffs[:, k] * math.perm(k, der) * tau ** (k - der)
    return out


def jumps(traj: PiecewisePolynomial, der: int) -> float:
    """Largest jump of derivative ``der`` (position and yaw) at the interior breaks, relative
    to that derivative's largest value."""
    c = np.concatenate([traj.coeffs, traj.yaw.coeffs], axis=1)
    durations = np.diff(traj.breaks)
    worst, scale = 0.0, 0.0
    for i in range(len(durations)):
        left = derivative_at(c[i], durations[i], der)
        start = derivative_at(c[i], 0.0, der)
        scale = max(scale, np.max(np.abs(left)), np.max(np.abs(start)))
        if i + 1 < len(durations):
            right = derivative_at(c[i + 1], 0.0, der)
            worst = max(worst, float(np.max(np.abs(left - right))))
    return worst / max(scale, 1e-300)


@pytest.mark.parametrize("planner", ["minsnap", "minjerk", "spline43"])
@pytest.mark.parametrize("n", [3, 12, 200])
def test_derivatives_are_continuous_and_waypoints_are_passed(planner, n):
    wps = random_waypoints(n, seed=n, yaw=True)
    p = plan(wps, Limits(2.0, 3.0), planner)
    for der in range(SMOOTHNESS[planner] + 1):
        assert jumps(p.trajectory, der) <= CONTINUITY_TOL, f"derivative {der}"
    extent = float(np.ptp(p.waypoints_ned_m, axis=0).max())
    reached = np.array([p.trajectory.derivatives(t)[0] for t in p.waypoint_times_s])
    assert np.max(np.abs(reached - p.waypoints_ned_m)) <= CONTINUITY_TOL * extent
    # At rest at both ends: velocity and acceleration (and jerk for minimum snap).
    rest = 3 if planner == "minsnap" else 2
    for t in (0.0, p.duration_s):
        d = p.trajectory.derivatives(t)
        assert np.max(np.abs(d[1:rest + 1])) <= 1e-9


def test_seed_004_spline_is_quartic_at_the_ends_and_cubic_inside():
    wps = [Waypoint(np.array(p, float), time_s=t) for p, t in
           (([0, 0, -1], 0.0), ([1, 0, -1], 1.5), ([2, 1, -1.5], 2.5), ([2, 3, -1], 5.0),
            ([0, 3, -1], 6.0))]
    p = plan(wps, Limits(1.0, 2.0), "spline43")
    c = p.trajectory.coeffs
    assert np.all(c[[0, -1], :, 5:] == 0.0) and np.any(c[0, :, 4] != 0.0)
    assert np.all(c[1:-1, :, 4:] == 0.0)
    # The teach-in times, scaled by the one factor K (seed 004 eq. 2.15).
    k = p.legs[0].time_scale
    np.testing.assert_allclose(p.waypoint_times_s, np.array([0.0, 1.5, 2.5, 5.0, 6.0]) / k,
                               rtol=1e-12)


def segment_cost(coeffs: np.ndarray, duration: float, r: int) -> float:
    """∫₀ᵀ (dʳp/dtʳ)² dt of one segment (axes, powers in local time)."""
    nc = coeffs.shape[1]
    scaled = coeffs * duration ** np.arange(nc)  # in normalised time
    h = _cost_matrix(nc, r)
    return float(sum(c @ h @ c for c in scaled)) * duration ** (1 - 2 * r)


def hermite(ends0: np.ndarray, ends1: np.ndarray, duration: float) -> np.ndarray:
    """Degree-7 polynomial (local time) with derivatives 0..3 ``ends0`` at 0, ``ends1`` at T."""
    m = np.zeros((8, 8))
    for j in range(4):
        for k in range(j, 8):
            m[j, k] = math.perm(k, j) * (0.0 if k > j else 1.0)
            m[4 + j, k] = math.perm(k, j) * duration ** (k - j)
    return np.linalg.solve(m, np.concatenate([ends0, ends1]))


def test_min_snap_cost_is_below_feasible_perturbations_of_the_free_derivatives():
    """Richter et al.'s free derivatives: velocity, acceleration and jerk at the interior
    waypoints. Any other choice (a C³ trajectory through the same waypoints, at rest at the
    ends) costs more snap."""
    wps = random_waypoints(6, seed=3)
    p = plan(wps, Limits(2.0, 3.0), "minsnap")
    c, durations = p.trajectory.coeffs, np.diff(p.trajectory.breaks)
    n_seg = len(durations)
    # Derivatives 0..3 at every break, per axis, from the optimal trajectory.
    ends = np.zeros((n_seg + 1, 3, 4))
    for i in range(n_seg):
        for j in range(4):
            ends[i, :, j] = derivative_at(c[i], 0.0, j)
    for j in range(4):
        ends[-1, :, j] = derivative_at(c[-1], durations[-1], j)

    def cost(e):
        return sum(segment_cost(np.array([hermite(e[i, a], e[i + 1, a], durations[i])
                                          for a in range(3)]), durations[i], 4)
                   for i in range(n_seg))

    optimum = sum(segment_cost(c[i], durations[i], 4) for i in range(n_seg))
    assert cost(ends) == pytest.approx(optimum, rel=1e-9)  # the same trajectory rebuilt
    rng = np.random.default_rng(11)
    for size in (1e-4, 1e-2, 1.0):
        for _ in range(50):
            e = ends.copy()
            e[1:-1, :, 1:] += size * rng.standard_normal((n_seg - 1, 3, 3)) * np.abs(
                ends[1:-1, :, 1:]).mean()
            assert cost(e) > optimum


@pytest.mark.parametrize("planner", ["minsnap", "minjerk", "spline43"])
@pytest.mark.parametrize("limits", [Limits(2.0, 3.0), Limits(5.0, 1.0), Limits(3.0, 4.0, 2.0)])
def test_time_scaled_trajectory_respects_and_touches_its_limits(planner, limits):
    p = plan(random_waypoints(15, seed=5), limits, planner)
    t = np.linspace(0.0, p.duration_s, 40001)
    d, _ = p.trajectory.sample(t)
    ratios = [np.linalg.norm(d[:, 1], axis=1).max() / limits.speed_m_s,
              np.linalg.norm(d[:, 2], axis=1).max() / limits.accel_m_s2]
    if limits.jerk_m_s3 is not None:
        ratios.append(np.linalg.norm(d[:, 3], axis=1).max() / limits.jerk_m_s3)
    assert max(ratios) <= 1.0 + 1e-9
    assert max(ratios) >= 1.0 - LIMIT_TOUCH
    # The reported peaks are the polynomial maxima: never below what sampling finds.
    assert p.peaks["speed_m_s"] >= np.linalg.norm(d[:, 1], axis=1).max() * (1 - 1e-12)


def test_json_round_trip_is_exact(tmp_path):
    p = plan(random_waypoints(8, seed=7, yaw=True), Limits(2.0, 2.0), "minsnap")
    path = tmp_path / "traj.json"
    path.write_text(json.dumps(p.trajectory.to_mapping()))
    back = trajectory_from_config(Section({"type": "polynomial", "file": str(path)}, "test"))
    assert np.array_equal(back.breaks, p.trajectory.breaks)
    assert np.array_equal(back.coeffs, p.trajectory.coeffs)
    assert np.array_equal(back.yaw.coeffs, p.trajectory.yaw.coeffs)
    for t in np.random.default_rng(1).uniform(0.0, p.duration_s, 20):
        a, b = p.trajectory.reference(t), back.reference(t)
        assert np.array_equal(a.flat_ned, b.flat_ned) and a.yaw_rad == b.yaw_rad
        assert a.yaw_rate_rad_s == b.yaw_rate_rad_s and a.yaw_acc_rad_s2 == b.yaw_acc_rad_s2


def test_hold_stops_the_vehicle_for_its_time_and_each_leg_has_its_own_scale():
    wps = [Waypoint(np.array([0.0, 0.0, -2.0])), Waypoint(np.array([4.0, 0.0, -2.0]), hold_s=2.0),
           Waypoint(np.array([4.0, 1.0, -2.0]))]
    p = plan(wps, Limits(2.0, 2.0), "minsnap")
    arrive = p.waypoint_times_s[1]
    t = np.linspace(arrive, arrive + 2.0, 50)
    d, _ = p.trajectory.sample(t)
    assert np.max(np.abs(d[:, 0] - wps[1].ned_m)) <= 1e-12
    assert np.max(np.abs(d[:, 1:4])) <= 1e-12  # at rest; snap is free at a leg's ends
    assert len(p.legs) == 2 and p.legs[0].time_scale != p.legs[1].time_scale
    assert p.duration_s == pytest.approx(sum(leg.duration_s for leg in p.legs) + 2.0)


def test_yaw_reaches_each_heading_the_short_way():
    wps = [Waypoint(np.array([0.0, 0.0, -2.0]), math.radians(170.0)),
           Waypoint(np.array([1.0, 0.0, -2.0]), math.radians(-170.0)),
           Waypoint(np.array([2.0, 0.0, -2.0]))]
    p = plan(wps, Limits(1.0, 1.0), "minsnap")
    yaw = np.array([p.trajectory.yaw.at(t)[0] for t in p.waypoint_times_s])
    np.testing.assert_allclose(yaw, np.radians([170.0, 190.0, 190.0]), atol=1e-9)
    _, y = p.trajectory.sample(np.linspace(0.0, p.duration_s, 2001))
    assert np.ptp(y[:, 0]) < math.radians(45.0)  # a 20 deg turn, never the 340 deg one
    assert np.abs(y[:, 1]).max() <= Limits(1.0, 1.0).yaw_rate_rad_s * (1 + 1e-9)


def test_refined_time_allocation_lowers_the_scale_free_cost():
    wps = random_waypoints(10, seed=9)
    base = plan(wps, Limits(2.0, 3.0), "minsnap")
    refined = plan(wps, Limits(2.0, 3.0), "minsnap", "refined")
    for der in range(7):
        assert jumps(refined.trajectory, der) <= CONTINUITY_TOL

    def scale_free(p):
        c, durations = p.trajectory.coeffs, np.diff(p.trajectory.breaks)
        j = sum(segment_cost(c[i], durations[i], 4) for i in range(len(durations)))
        return j * durations.sum() ** 7

    assert scale_free(refined) < scale_free(base)


@pytest.mark.parametrize("wps, message", [
    ([Waypoint(np.zeros(3))], "at least 2 waypoints"),
    ([Waypoint(np.zeros(3)), Waypoint(np.zeros(3))], "waypoints 0 and 1 are the same point"),
])
def test_unplannable_missions_say_why(wps, message):
    with pytest.raises(PlanningError, match=message):
        plan(wps, Limits(1.0, 1.0))


SQUARE = np.array([[0, 0, -2], [4, 0, -2], [4, 4, -2], [0, 4, -3], [0, 0, -2]], float)


def deviations(p, points) -> list[float]:
    """Largest distance of each segment's path from its straight line (dense samples)."""
    t = np.linspace(0.0, p.duration_s, 40001)
    d, _ = p.trajectory.sample(t)
    out = []
    for i in range(len(points) - 1):
        m = (t >= p.waypoint_times_s[i]) & (t <= p.waypoint_times_s[i + 1])
        direction = (points[i + 1] - points[i]) / np.linalg.norm(points[i + 1] - points[i])
        v = d[m, 0] - points[i]
        out.append(float(np.linalg.norm(v - np.outer(v @ direction, direction), axis=1).max()))
    return out


@pytest.mark.parametrize("width", [0.3, 0.05])
def test_corridors_hold_the_path_near_the_straight_lines(width):
    pytest.importorskip("osqp")  # the solvers extra; make test installs it
    free = plan([Waypoint(p) for p in SQUARE], Limits(2.0, 3.0))
    assert max(deviations(free, SQUARE)) > 1.0  # a square's corners bulge without them
    wps = [Waypoint(SQUARE[0])] + [Waypoint(p, corridor_m=width) for p in SQUARE[1:]]
    p = plan(wps, Limits(2.0, 3.0))
    assert max(deviations(p, SQUARE)) <= width
    for der in range(5):  # the QP's equalities hold to the same tolerance as the KKT solve
        assert jumps(p.trajectory, der) <= CONTINUITY_TOL
    reached = np.array([p.trajectory.derivatives(t)[0] for t in p.waypoint_times_s])
    assert np.max(np.abs(reached - SQUARE)) <= CONTINUITY_TOL * 4.0
