"""Trajectories through waypoints, scaled in time to the vehicle's limits. No I/O here.

Planners (``PLANNERS``):

- ``minsnap`` / ``minjerk`` (seed 000, Experiments, "Trajectory Generation": piecewise
  polynomials through waypoints as a QP; Mellinger & Kumar, ICRA 2011). Per axis (north,
  east, down, yaw) a polynomial of degree ``2r − 1`` per segment (r = 4 snap, 3 jerk),
  minimising ``Σ_i ∫ (dʳp/dtʳ)² dt`` subject to passing every waypoint, continuity of the
  derivatives up to snap at interior waypoints and rest (velocity, acceleration, jerk zero:
  derivatives 1..r−1) at both ends. The equality-constrained QP is solved in closed form
  from its KKT system ``[[2Q, Aᵀ], [A, 0]] [c; λ] = [0; b]`` with a sparse LU (one
  factorisation, four right-hand sides). Each segment's polynomial is written in its own
  normalised time ``τ = (t − t_i)/T_i ∈ [0, 1]`` and every continuity row is scaled by
  ``T_i^j`` so that the system's entries stay O(1) whatever the segment lengths: 200
  waypoints solve to round-off. The optimum is C⁶ for snap (C⁴ imposed; the natural
  conditions of the free derivatives give the rest), C⁴ for jerk.
- ``spline43`` (seed 004, 2.3.1, eq. 2.12-2.14): quartic first and last segments, cubic inner
  ones, positions, velocities and accelerations continuous at every inner point, at rest at
  both ends, through timed teach-in points. A square linear system, solved the same way. With
  two points only it is the rest-to-rest quintic (the seed's scheme needs three).

Timing (seed 004, eq. 2.15-2.16, generalised): the planned ``q(t)`` is flown as ``q(Kt)``, so
velocity scales with K, acceleration with K², jerk with K³ (seed-notes: 2.16's K_a must use
the acceleration limit, as ``sqrt``). ``K = min(V/max|v|, sqrt(A/max|a|), cbrt(J/max|j|),
Ψ̇/max|ψ̇|)``, the maxima of the speed, acceleration and jerk norms (and the yaw rate) found
exactly, from the real roots in each segment of the derivative of the squared norm (a
polynomial) plus the segment ends; the limiting quantity then touches its limit. The
initial segment times (before K) are those of a rest-to-rest trapezoidal speed profile over
each segment's length at V and A (and of the yaw change at Ψ̇), or the teach-in times for
``spline43`` when the waypoints carry them. Scaling every segment by the same K leaves the
normalised polynomials unchanged (the QP's constraints and cost scale uniformly), so this
is exact, not a re-plan.

``time_allocation: refined`` (min-snap and min-jerk) then adjusts the segment-time *ratios*
before K, as cost-plus-time planners do (Richter, Bry & Roy, ISRR 2013: minimise
``J(T) + ρ ΣT``). Followed by a uniform time scale, that objective's optimal ratios are the
same for every ρ: those minimising the time-scale-free cost ``J(T) (ΣT)^{2r−1}``, which is
what is minimised here over ``log T`` (scipy's L-BFGS-B, ratios within a factor 4 of the
trapezoidal ones). It gives the smoothest trajectory for its duration, not the shortest:
measured on random walks of 10, 20 and 50 waypoints the mission came out +7.8 %, +6.2 % and
−2.3 % in duration, on a 4 m square −18 %; planning takes 50-150 times longer.

Corridors (``corridor_m`` on a waypoint: the segment arriving there stays within that distance
of the straight line from the previous waypoint; minsnap and minjerk) turn the QP into one
with linear inequalities (:func:`_solve_in_corridors`), solved by OSQP (the ``solvers``
extra), never by hand. The path is geometric, so K still scales it exactly.

A waypoint with ``hold_s`` splits the mission into legs that each end at rest there (the
vehicle stops, holds, and goes on); each leg has its own K. Yaw: a waypoint without a
heading keeps the previous one's (the first defaults to 0); headings are unwrapped so the
vehicle turns the short way.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.optimize as so
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from companion.trajectory import PiecewisePolynomial, PiecewiseYaw

PLANNERS = ("minsnap", "minjerk", "spline43")
TIME_ALLOCATIONS = ("trapezoid", "refined")
ORDER = {"minsnap": 4, "minjerk": 3}  # r: the derivative whose square is minimised
CONTINUITY = 4  # derivatives 1..4 continuous at interior waypoints (up to snap)
N_COEFFS = 8  # coefficients per segment in the trajectory (degree 7)
DEFAULT_YAW_RATE_RAD_S = math.radians(60.0)


class PlanningError(ValueError):
    """The waypoints and limits cannot be planned (named in the message)."""


@dataclass(frozen=True)
class Waypoint:
    ned_m: np.ndarray  # local NED from home, m
    yaw_rad: float | None = None  # None: keep the previous heading
    hold_s: float = 0.0  # stop here and hold this long
    time_s: float | None = None  # teach-in time (spline43), s from the leg's first point
    corridor_m: float | None = None  # the path from the previous waypoint stays this close
    #                                  to the straight line (minsnap, minjerk; needs osqp)


@dataclass(frozen=True)
class Limits:
    speed_m_s: float
    accel_m_s2: float
    jerk_m_s3: float | None = None
    yaw_rate_rad_s: float = DEFAULT_YAW_RATE_RAD_S

    def __post_init__(self) -> None:
        for name in ("speed_m_s", "accel_m_s2", "jerk_m_s3", "yaw_rate_rad_s"):
            value = getattr(self, name)
            if value is not None and not (math.isfinite(value) and value > 0.0):
                raise PlanningError(f"limits: {name} must be a positive number, got {value}")


@dataclass(frozen=True)
class Leg:
    """One rest-to-rest piece of the mission: waypoints ``first..last`` (mission indices)."""

    first: int
    last: int
    time_scale: float  # K
    limiting: str  # which limit K comes from: speed, acceleration, jerk or yaw rate
    duration_s: float


@dataclass(frozen=True)
class Plan:
    trajectory: PiecewisePolynomial
    legs: tuple[Leg, ...]
    waypoints_ned_m: np.ndarray  # (n, 3)
    waypoint_times_s: np.ndarray  # when the reference is at each waypoint (arrival)
    planner: str
    peaks: dict = field(default_factory=dict)  # speed, accel, jerk: norm and per axis

    @property
    def duration_s(self) -> float:
        return self.trajectory.duration_s

    @property
    def segments(self) -> int:
        return int(self.trajectory.coeffs.shape[0])


# -- polynomial algebra in normalised time ------------------------------------------------
def _derivative_row(n_coeffs: int, der: int, tau: float) -> np.ndarray:
    """Row ``D`` with ``D · c = dᵈᵉʳ/dτᵈᵉʳ Σ c_k τᵏ`` at ``tau``."""
    row = np.zeros(n_coeffs)
    for k in range(der, n_coeffs):
        row[k] = math.perm(k, der) * tau ** (k - der)
    return row


def _cost_matrix(n_coeffs: int, r: int) -> np.ndarray:
    """``H`` with ``cᵀ H c = ∫₀¹ (dʳp/dτʳ)² dτ``."""
    h = np.zeros((n_coeffs, n_coeffs))
    for k in range(r, n_coeffs):
        for m in range(r, n_coeffs):
            h[k, m] = math.perm(k, r) * math.perm(m, r) / (k + m - 2 * r + 1)
    return h


def _constraint_matrix(times: np.ndarray, r: int) -> tuple[sp.csr_matrix, int]:
    """The QP's equality constraints on the normalised coefficients, rows in this order: the
    two ends of every segment at its waypoints, continuity of derivatives 1..4 at every
    interior waypoint (scaled by ``T_i^j``: ``D_j(1) c_i = (T_i/T_{i+1})^j D_j(0) c_{i+1}``),
    derivatives 1..r−1 zero at the start, then the same at the end (interleaved)."""
    n_seg, nc = len(times), 2 * r
    perm = np.array([[math.perm(k, j) for k in range(nc)] for j in range(nc)], dtype=float)
    seg, k = np.arange(n_seg), np.arange(nc)
    rows, cols, vals = [2 * seg], [seg * nc], [np.ones(n_seg)]  # p_i(0) = w_i
    rows.append(np.repeat(2 * seg + 1, nc))  # p_i(1) = Σ c_ik = w_{i+1}
    cols.append((seg[:, None] * nc + k).ravel())
    vals.append(np.ones(n_seg * nc))
    base = 2 * n_seg
    inner = np.arange(n_seg - 1)
    ratio = times[:-1] / times[1:]
    for j in range(1, CONTINUITY + 1):
        row = base + CONTINUITY * inner + (j - 1)
        kk = k[j:]
        rows.append(np.repeat(row, len(kk)))
        cols.append((inner[:, None] * nc + kk).ravel())
        vals.append(np.tile(perm[j, j:], n_seg - 1))
        rows.append(row)
        cols.append((inner + 1) * nc + j)
        vals.append(-ratio ** j * perm[j, j])
    base += CONTINUITY * (n_seg - 1)
    for j in range(1, r):
        rows.append(np.array([base]))
        cols.append(np.array([j]))
        vals.append(np.array([perm[j, j]]))
        rows.append(np.full(nc - j, base + 1))
        cols.append((n_seg - 1) * nc + k[j:])
        vals.append(perm[j, j:])
        base += 2
    a = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(base, n_seg * nc))
    return a, base


def _solve_min_derivative(points: np.ndarray, times: np.ndarray, r: int,
                          with_cost: bool = False):
    """Normalised coefficients (segments, axes, 2r) of the minimum-``r`` polynomial through
    ``points`` (n, axes) with segment durations ``times``, at rest at both ends; with
    ``with_cost`` also the cost ``Σ ∫ (dʳp/dtʳ)²`` summed over axes."""
    n_seg, n_axes = len(times), points.shape[1]
    nc = 2 * r
    nv = n_seg * nc
    a, n_con = _constraint_matrix(times, r)
    h = _cost_matrix(nc, r)
    t_ref = float(np.mean(times))
    # Segment i's cost in t is T_i^{1−2r} cᵀHc; scaled by the mean T^{2r−1} it stays O(1).
    weights = (times / t_ref) ** (1 - 2 * r)
    q = sp.block_diag([w * h for w in weights], format="csr")
    kkt = sp.bmat([[2.0 * q, a.T], [a, None]], format="csc")
    b = np.zeros((nv + n_con, n_axes))
    b[nv:nv + 2 * n_seg:2] = points[:-1]  # each segment starts at its waypoint...
    b[nv + 1:nv + 2 * n_seg:2] = points[1:]  # ...and ends at the next
    try:
        sol = spla.splu(kkt).solve(b)
    except RuntimeError as exc:  # a singular system: repeated points with no time between
        raise PlanningError(f"the waypoints give a singular system ({exc})") from None
    coeffs = sol[:nv].reshape(n_seg, nc, n_axes).transpose(0, 2, 1)
    if not with_cost:
        return coeffs
    per_segment = np.einsum("sak,kl,sal->s", coeffs, h, coeffs)
    return coeffs, float(per_segment @ times ** (1 - 2 * r))


CORRIDOR_SAMPLES = 12  # per segment, inside (0, 1): where the corridor is imposed


def _corridor_rows(points: np.ndarray, corridors: list[float | None], nc: int, nv: int,
                   n_axes: int):
    """The corridors' inequality rows ``lo <= G c <= hi`` on the coefficients ``c`` (all
    axes, ``nv`` per axis, ``nc`` per segment): at each of CORRIDOR_SAMPLES instants of a
    segment with a corridor, each component of the offset from its line within ``δ/√3``."""
    rows, cols, vals, lo, hi = [], [], [], [], []
    row = 0
    taus = (np.arange(CORRIDOR_SAMPLES) + 0.5) / CORRIDOR_SAMPLES
    powers = taus[:, None] ** np.arange(nc)  # (samples, nc)
    for i, width in enumerate(corridors):
        if width is None:
            continue
        step = points[i + 1] - points[i]
        length = float(np.linalg.norm(step))
        if length == 0.0:
            continue
        t_hat = step / length
        m = np.eye(3) - np.outer(t_hat, t_hat)  # projection onto the perpendicular plane
        offset = m @ points[i]
        bound = width / math.sqrt(3.0)
        for s_row in powers:
            for a in range(3):
                for b in range(3):
                    if m[a, b] != 0.0:
                        rows.extend([row] * nc)
                        cols.extend(range(b * nv + i * nc, b * nv + (i + 1) * nc))
                        vals.extend((m[a, b] * s_row).tolist())
                lo.append(offset[a] - bound)
                hi.append(offset[a] + bound)
                row += 1
    return sp.csc_matrix((vals, (rows, cols)), shape=(row, n_axes * nv)), lo, hi


def _exact_on_active_set(res, p_mat, a_eq_all, g, eq: np.ndarray, lo: list, hi: list
                         ) -> np.ndarray:
    """The QP's solution again with its active corridor bounds (non-zero multipliers) as
    equalities beside the waypoint and continuity rows, solved exactly: ADMM and its
    polishing leave the equalities at 1e-9. OSQP's own where the active set is degenerate."""
    y = res.y[a_eq_all.shape[0]:]
    active = np.nonzero(np.abs(y) > 1e-9 * max(1.0, float(np.max(np.abs(y)))))[0]
    bounds = np.where(y[active] < 0.0, np.asarray(lo)[active], np.asarray(hi)[active])
    a_act = sp.vstack([a_eq_all, g[active]], format="csc")
    kkt = sp.bmat([[p_mat, a_act.T], [a_act, None]], format="csc")
    n = p_mat.shape[0]
    rhs = np.concatenate([np.zeros(n), eq, bounds])
    try:
        return spla.splu(kkt).solve(rhs)[:n]
    except RuntimeError:  # a degenerate active set: keep the polished solution
        return res.x


def _solve_in_corridors(points: np.ndarray, times: np.ndarray, r: int,
                        corridors: list[float | None]) -> np.ndarray:
    """As :func:`_solve_min_derivative` for the three position axes, with the path of each
    segment that has a corridor held within it of the straight line between its waypoints
    (Mellinger & Kumar 2011, "corridor constraints"): at ``CORRIDOR_SAMPLES`` instants each
    component of the offset perpendicular to the line is bounded by ``δ/√3``, so its length is
    at most ``δ`` there. Linear inequalities: a QP, solved by OSQP (not by hand); OSQP's
    active set then goes back into the KKT system, solved exactly, so the waypoints and the
    continuity hold to round-off as without corridors."""
    try:
        import osqp
    except ImportError:
        raise PlanningError("corridor_m needs the OSQP solver: pip install "
                            "'adaptive-companion[solvers]'") from None
    n_seg, n_axes = len(times), 3
    nc = 2 * r
    nv = n_seg * nc
    a_eq, n_con = _constraint_matrix(times, r)
    h = _cost_matrix(nc, r)
    weights = (times / float(np.mean(times))) ** (1 - 2 * r)
    q_axis = sp.block_diag([w * h for w in weights], format="csc")
    p_mat = sp.block_diag([2.0 * q_axis] * n_axes, format="csc")
    b_eq = np.zeros((n_con, n_axes))
    b_eq[0:2 * n_seg:2] = points[:-1]
    b_eq[1:2 * n_seg:2] = points[1:]
    g, lo, hi = _corridor_rows(points, corridors, nc, nv, n_axes)
    a_all = sp.vstack([sp.block_diag([a_eq] * n_axes), g], format="csc")
    eq = b_eq.T.ravel()
    solver = osqp.OSQP()
    solver.setup(p_mat, np.zeros(n_axes * nv), a_all, np.concatenate([eq, lo]),
                 np.concatenate([eq, hi]), verbose=False, polishing=True, eps_abs=1e-5,
                 eps_rel=1e-5, max_iter=100_000, polish_refine_iter=10)
    res = solver.solve(raise_error=False)
    if res.info.status_val not in (1, 2) or res.x is None:  # solved (or to reduced accuracy)
        raise PlanningError(f"the corridors cannot be met ({res.info.status}): widen "
                            f"corridor_m or add waypoints")
    x = _exact_on_active_set(res, p_mat, sp.block_diag([a_eq] * n_axes), g, eq, lo, hi)
    coeffs = x.reshape(n_axes, n_seg, nc).transpose(1, 0, 2)
    residual = a_eq @ coeffs.transpose(1, 0, 2).reshape(n_axes, nv).T - b_eq
    if np.max(np.abs(residual)) > 1e-8 * max(1.0, float(np.max(np.abs(points)))):
        raise PlanningError("the corridor QP did not converge to the waypoint and continuity "
                            "constraints: widen corridor_m")
    return coeffs


def _solve_spline43(points: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Seed 004's 4-3-…-3-4 spline (normalised coefficients, 5 per segment)."""
    n_seg, n_axes = len(times), points.shape[1]
    if n_seg == 1:  # two points: the seed's scheme needs three; the rest-to-rest quintic
        return _solve_min_derivative(points, times, 3)
    nc = 5
    nv = n_seg * nc
    m = np.zeros((nv, nv))
    rhs = np.zeros((nv, n_axes))
    row = 0
    at0 = [_derivative_row(nc, j, 0.0) for j in range(3)]
    at1 = [_derivative_row(nc, j, 1.0) for j in range(3)]
    for i in range(n_seg):
        m[row, i * nc:(i + 1) * nc] = at0[0]
        rhs[row] = points[i]
        m[row + 1, i * nc:(i + 1) * nc] = at1[0]
        rhs[row + 1] = points[i + 1]
        row += 2
    for i in range(n_seg - 1):
        ratio = times[i] / times[i + 1]
        for j in (1, 2):
            m[row, i * nc:(i + 1) * nc] = at1[j]
            m[row, (i + 1) * nc:(i + 2) * nc] = -ratio ** j * at0[j]
            row += 1
    for j in (1, 2):
        m[row, :nc] = at0[j]
        m[row + 1, (n_seg - 1) * nc:] = at1[j]
        row += 2
    for i in range(1, n_seg - 1):  # the inner segments are cubic
        m[row, i * nc + 4] = 1.0
        row += 1
    sol = spla.spsolve(sp.csc_matrix(m), rhs).reshape(nv, n_axes)
    return sol.reshape(n_seg, nc, n_axes).transpose(0, 2, 1)


def _peak(coeffs: np.ndarray, times: np.ndarray, der: int) -> tuple[float, int]:
    """Max over the segments of ‖dᵈᵉʳp/dtᵈᵉʳ‖ (all axes of ``coeffs``, normalised time) and
    the segment: at the real roots in (0, 1) of the derivative of the squared norm, and at both
    ends. All segments at once: one batch of companion-matrix eigenvalue problems."""
    n_seg, n_axes, nc = coeffs.shape
    m = nc - der  # coefficients of the derivative
    if m <= 0:
        return 0.0, 0
    fall = np.array([math.perm(k + der, der) for k in range(m)], dtype=float)
    d = coeffs[:, :, der:] * fall  # (segments, axes, m), ascending powers
    sq = np.zeros((n_seg, 2 * m - 1))  # Σ_axes d², ascending
    for k in range(m):
        sq[:, k:k + m] += np.einsum("sa,sab->sb", d[:, :, k], d)
    candidates = [np.zeros((n_seg, 1)), np.ones((n_seg, 1))]
    # One axis: |p| peaks where p' = 0 (half the degree of (p²)' = 2pp', whose other roots
    # are p's zeros). Several: where the squared norm's derivative vanishes.
    turning = d[:, 0] if n_axes == 1 else sq
    if turning.shape[1] > 2:
        dsq = turning[:, 1:] * np.arange(1, turning.shape[1])
        scale = np.max(np.abs(dsq), axis=1, keepdims=True)
        scale[scale == 0.0] = 1.0
        dsq = dsq / scale
        lead = dsq[:, -1].copy()
        tiny = np.abs(lead) < 1e-12
        lead[tiny] = 1e-12  # a vanishing leading term only adds roots far outside [0, 1]
        deg = dsq.shape[1] - 1
        companion = np.zeros((n_seg, deg, deg))
        companion[:, 1:, :-1] = np.eye(deg - 1)
        companion[:, :, -1] = -dsq[:, :-1] / lead[:, None]
        roots = np.linalg.eigvals(companion)
        ok = (np.abs(roots.imag) <= 1e-7) & (roots.real > 0.0) & (roots.real < 1.0)
        candidates.append(np.where(ok, roots.real, 0.0))
    tau = np.concatenate(candidates, axis=1)  # (segments, candidates)
    values = np.zeros_like(tau)
    for k in range(sq.shape[1] - 1, -1, -1):  # Horner on every candidate
        values = values * tau + sq[:, k:k + 1]
    peak_per_segment = np.sqrt(np.maximum(values.max(axis=1), 0.0)) / times ** der
    where = int(np.argmax(peak_per_segment))
    return float(peak_per_segment[where]), where


def _trapezoid_time(distance: float, v: float, a: float) -> float:
    """Rest-to-rest time over ``distance`` with speed ≤ v and acceleration ≤ a."""
    if distance >= v * v / a:
        return distance / v + v / a
    return 2.0 * math.sqrt(distance / a)


def _initial_times(points: np.ndarray, limits: Limits) -> np.ndarray:
    steps = np.diff(points, axis=0)
    dist = np.linalg.norm(steps[:, :3], axis=1)
    turn = np.abs(steps[:, 3])
    out = np.empty(len(steps))
    for i in range(len(steps)):
        t_move = _trapezoid_time(dist[i], limits.speed_m_s, limits.accel_m_s2)
        t_turn = turn[i] / limits.yaw_rate_rad_s * 2.0  # rest to rest: twice the mean rate
        out[i] = max(t_move, t_turn)
    return out


def _refine(points: np.ndarray, times: np.ndarray, r: int) -> np.ndarray:
    """Segment-time ratios minimising the scale-free cost ``J(T) (ΣT)^{2r−1}``."""
    def objective(log_t: np.ndarray) -> float:
        t = np.exp(log_t)
        _, cost = _solve_min_derivative(points, t, r, with_cost=True)
        return math.log(max(cost, 1e-300)) + (2 * r - 1) * math.log(t.sum())

    start = np.log(times)
    res = so.minimize(objective, start, method="L-BFGS-B",
                      bounds=[(s - math.log(4.0), s + math.log(4.0)) for s in start],
                      options={"maxiter": 60})
    return np.exp(res.x) if res.fun < objective(start) else times


def _time_scale(coeffs: np.ndarray, times: np.ndarray, limits: Limits) -> tuple[float, str]:
    """K of seed 004's rule over speed, acceleration, jerk and yaw rate."""
    pos = coeffs[:, :3]
    candidates = []
    v_peak, _ = _peak(pos, times, 1)
    a_peak, _ = _peak(pos, times, 2)
    if v_peak > 0.0:
        candidates.append((limits.speed_m_s / v_peak, "speed"))
    if a_peak > 0.0:
        candidates.append((math.sqrt(limits.accel_m_s2 / a_peak), "acceleration"))
    if limits.jerk_m_s3 is not None:
        j_peak, _ = _peak(pos, times, 3)
        if j_peak > 0.0:
            candidates.append(((limits.jerk_m_s3 / j_peak) ** (1.0 / 3.0), "jerk"))
    yaw_peak, _ = _peak(coeffs[:, 3:4], times, 1)
    if yaw_peak > 0.0:
        candidates.append((limits.yaw_rate_rad_s / yaw_peak, "yaw rate"))
    if not candidates:
        raise PlanningError("the leg does not move: its waypoints are one point and heading")
    return min(candidates)


def _headings(waypoints: list[Waypoint]) -> np.ndarray:
    yaw = np.empty(len(waypoints))
    previous = next((w.yaw_rad for w in waypoints if w.yaw_rad is not None), 0.0)
    for i, w in enumerate(waypoints):
        previous = previous if w.yaw_rad is None else w.yaw_rad
        yaw[i] = previous
    return np.unwrap(yaw)


def _to_local_time(coeffs_tau: np.ndarray, durations: np.ndarray) -> np.ndarray:
    """Coefficients in ``t − t_i`` (s) from normalised ones, padded to N_COEFFS."""
    n_seg, n_axes, nc = coeffs_tau.shape
    out = np.zeros((n_seg, n_axes, N_COEFFS))
    powers = np.arange(nc)
    out[:, :, :nc] = coeffs_tau / durations[:, None, None] ** powers[None, None, :]
    return out


def _check_request(waypoints: list[Waypoint], planner: str, time_allocation: str) -> None:
    if planner not in PLANNERS:
        raise PlanningError(f"planner must be one of {', '.join(PLANNERS)}, got {planner!r}")
    if time_allocation not in TIME_ALLOCATIONS:
        raise PlanningError(f"time_allocation must be one of {', '.join(TIME_ALLOCATIONS)}")
    if len(waypoints) < 2:
        raise PlanningError(f"expected at least 2 waypoints, got {len(waypoints)}")
    if planner == "spline43" and any(w.corridor_m is not None for w in waypoints):
        raise PlanningError("corridor_m is for the minsnap and minjerk planners")


def _leg(waypoints: list[Waypoint], pts: np.ndarray, first: int, limits: Limits, planner: str,
         time_allocation: str) -> tuple[np.ndarray, np.ndarray]:
    """One leg's polynomial coefficients (unscaled) and segment times, through its
    ``waypoints`` (``pts``: their positions and headings; ``first``: the first one's index in
    the mission, for errors)."""
    same = np.nonzero(np.all(np.abs(np.diff(pts, axis=0)) < 1e-9, axis=1))[0]
    if len(same):
        raise PlanningError(f"waypoints {first + same[0]} and {first + same[0] + 1} are the "
                            f"same point and heading (use hold_s to wait there)")
    times = _leg_times(waypoints, pts, limits, planner)
    if planner == "spline43":
        return _solve_spline43(pts, times), times
    r = ORDER[planner]
    if time_allocation == "refined" and len(times) > 1:
        times = _refine(pts, times, r)
    corridors = [w.corridor_m for w in waypoints[1:]]
    coeffs = _solve_min_derivative(pts, times, r)
    if any(c is not None for c in corridors):
        coeffs[:, :3] = _solve_in_corridors(pts[:, :3], times, r, corridors)
    return coeffs, times


def plan(waypoints: list[Waypoint], limits: Limits, planner: str = "minsnap",
         time_allocation: str = "trapezoid") -> Plan:
    """The mission through ``waypoints`` (local NED): a flyable trajectory and its figures."""
    _check_request(waypoints, planner, time_allocation)
    ned = np.array([w.ned_m for w in waypoints], dtype=float)
    points4 = np.column_stack([ned, _headings(waypoints)])
    # Legs end at holds (and at the last waypoint).
    ends = [i for i, w in enumerate(waypoints[:-1]) if w.hold_s > 0.0 and i > 0]
    bounds = [0, *ends, len(waypoints) - 1]
    seg_breaks: list[float] = [0.0]
    seg_coeffs: list[np.ndarray] = []
    legs: list[Leg] = []
    arrival = np.zeros(len(waypoints))

    def hold_at(index: int) -> None:  # a constant segment: stopped at the waypoint
        if waypoints[index].hold_s > 0.0:
            c = np.zeros((1, 4, N_COEFFS))
            c[0, :, 0] = points4[index]
            seg_coeffs.append(c)
            seg_breaks.append(seg_breaks[-1] + waypoints[index].hold_s)

    hold_at(0)
    for first, last in zip(bounds[:-1], bounds[1:]):
        coeffs, times = _leg(waypoints[first:last + 1], points4[first:last + 1], first, limits,
                             planner, time_allocation)
        k, limiting = _time_scale(coeffs, times, limits)
        durations = times / k
        seg_coeffs.append(_to_local_time(coeffs, durations))
        for i, d in enumerate(durations):
            seg_breaks.append(seg_breaks[-1] + d)
            arrival[first + i + 1] = seg_breaks[-1]
        legs.append(Leg(first, last, float(k), limiting, float(durations.sum())))
        hold_at(last)
    coeffs_all = np.concatenate(seg_coeffs, axis=0)
    breaks = np.array(seg_breaks)
    trajectory = PiecewisePolynomial(breaks, coeffs_all[:, :3],
                                     PiecewiseYaw(breaks, coeffs_all[:, 3]),
                                     info={"planner": planner,
                                           "time_allocation": time_allocation,
                                           "time_scale_K": [leg.time_scale for leg in legs]})
    return Plan(trajectory, tuple(legs), ned, arrival, planner,
                _peaks(coeffs_all, np.diff(breaks)))


def _leg_times(waypoints: list[Waypoint], pts: np.ndarray, limits: Limits,
               planner: str) -> np.ndarray:
    taught = [w.time_s for w in waypoints]
    if planner == "spline43" and all(t is not None for t in taught):
        times = np.diff(np.array(taught, dtype=float))
        if np.any(times <= 0.0):
            raise PlanningError("spline43: the waypoints' t_s must increase")
        return times
    return _initial_times(pts, limits)


def _peaks(coeffs: np.ndarray, durations: np.ndarray) -> dict:
    """Peak speed, acceleration and jerk (norm and per axis N, E, D) of the flown trajectory,
    whose coefficients are in local time (so the normalised form is ``c_k T^k``)."""
    powers = np.arange(coeffs.shape[2])
    tau = coeffs * durations[:, None, None] ** powers[None, None, :]
    out = {}
    for der, name in ((1, "speed_m_s"), (2, "accel_m_s2"), (3, "jerk_m_s3")):
        out[name] = _peak(tau[:, :3], durations, der)[0]
        out[name + "_axes"] = [_peak(tau[:, a:a + 1], durations, der)[0] for a in range(3)]
    out["yaw_rate_rad_s"] = _peak(tau[:, 3:4], durations, 1)[0]
    return out
