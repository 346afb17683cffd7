"""Reference trajectories: flat outputs (position to snap) and yaw, as functions of time.

Every trajectory is C⁴ in position (continuous snap, which the geometric controllers' Ω̇_d
needs) and starts at rest:

- periodic paths (``circle``, ``figure8``) are traced through a phase ``φ(t)`` whose rate
  ramps from 0 to ``2π/period`` over ``ramp_s`` with the septic smoothstep
  ``h(τ) = 35τ⁴ − 84τ⁵ + 70τ⁶ − 20τ⁷`` (its first three derivatives vanish at both ends, so
  φ is C⁴). This is the time scaling of seed 004 (section 2): the path x(s) is fixed and only
  the timing law s(t) changes, so the derivatives follow from the chain rule
  (Faà di Bruno to fourth order, :func:`_chain`).
- ``waypoints`` is an interpolating quintic spline (C⁴) with zero velocity and acceleration
  at the first and last point (scipy's ``make_interp_spline``), stored as a piecewise
  polynomial evaluated by compiled Horner's rule.

An optional yaw oscillation ``yaw_deg + yaw_amplitude_deg sin(φ_ψ(t))`` (φ_ψ ramped the same
way) excites the yaw axis, which estimating J_zz needs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numba import njit

from companion.config import Section, load_config
from companion.types import Reference

TYPES = ("hover", "circle", "figure8", "waypoints", "polynomial")  # circle + climb_m_s is a helix


@njit(cache=True)
def phase(t, rate_rad_s, ramp_s):
    """``(φ, φ', φ'', φ''', φ'''')`` of the smoothly ramped phase."""
    out = np.zeros(5)
    if ramp_s <= 0.0:
        out[0] = rate_rad_s * t
        out[1] = rate_rad_s
        return out
    if t >= ramp_s:
        out[0] = rate_rad_s * (0.5 * ramp_s + (t - ramp_s))  # ∫₀¹ h = 1/2
        out[1] = rate_rad_s
        return out
    if t <= 0.0:
        return out
    s = t / ramp_s
    s2, s3 = s * s, s * s * s
    s4 = s2 * s2
    out[0] = rate_rad_s * ramp_s * s4 * s * (7.0 - 14.0 * s + 10.0 * s2 - 2.5 * s3)
    out[1] = rate_rad_s * s4 * (35.0 - 84.0 * s + 70.0 * s2 - 20.0 * s3)
    out[2] = rate_rad_s / ramp_s * s3 * (140.0 - 420.0 * s + 420.0 * s2 - 140.0 * s3)
    out[3] = rate_rad_s / ramp_s**2 * s2 * (420.0 - 1680.0 * s + 2100.0 * s2 - 840.0 * s3)
    out[4] = rate_rad_s / ramp_s**3 * s * (840.0 - 5040.0 * s + 8400.0 * s2 - 4200.0 * s3)
    return out


@njit(cache=True)
def _chain(d, ph):
    """Time derivatives 1..4 of x(φ(t)) from the path derivatives ``d[k] = dᵏx/dφᵏ``."""
    p1, p2, p3, p4 = ph[1], ph[2], ph[3], ph[4]
    out = np.empty((5, 3))
    out[0] = d[0]
    out[1] = d[1] * p1
    out[2] = d[2] * p1 * p1 + d[1] * p2
    out[3] = d[3] * p1**3 + 3.0 * d[2] * p1 * p2 + d[1] * p3
    out[4] = (d[4] * p1**4 + 6.0 * d[3] * p1 * p1 * p2 + d[2] * (3.0 * p2 * p2 + 4.0 * p1 * p3)
              + d[1] * p4)
    return out


@njit(cache=True)
def _figure8_path(phi, center, half_x, half_y):
    """x = c + (a sin φ, b sin 2φ, 0) and its φ-derivatives 1..4."""
    s1, c1 = math.sin(phi), math.cos(phi)
    s2, c2 = math.sin(2.0 * phi), math.cos(2.0 * phi)
    d = np.zeros((5, 3))
    d[0, 0] = center[0] + half_x * s1
    d[0, 1] = center[1] + half_y * s2
    d[0, 2] = center[2]
    d[1, 0], d[1, 1] = half_x * c1, 2.0 * half_y * c2
    d[2, 0], d[2, 1] = -half_x * s1, -4.0 * half_y * s2
    d[3, 0], d[3, 1] = -half_x * c1, -8.0 * half_y * c2
    d[4, 0], d[4, 1] = half_x * s1, 16.0 * half_y * s2
    return d


@njit(cache=True)
def _circle_path(phi, center, radius, dz_dphi):
    """x = c + (r cos φ, r sin φ, dz/dφ φ) and its φ-derivatives 1..4 (a helix if dz/dφ ≠ 0)."""
    s, c = math.sin(phi), math.cos(phi)
    d = np.zeros((5, 3))
    d[0, 0] = center[0] + radius * c
    d[0, 1] = center[1] + radius * s
    d[0, 2] = center[2] + dz_dphi * phi
    d[1, 2] = dz_dphi
    d[1, 0], d[1, 1] = -radius * s, radius * c
    d[2, 0], d[2, 1] = -radius * c, -radius * s
    d[3, 0], d[3, 1] = radius * s, -radius * c
    d[4, 0], d[4, 1] = radius * c, radius * s
    return d


@njit(cache=True)
def piecewise_eval(breaks, coeffs, t):
    """Derivatives 0..4 (rows) of a piecewise polynomial at ``t`` (columns: its axes); outside
    its span, held at rest at the nearer end (the position there, no derivatives).

    ``coeffs[seg, axis, k]`` multiplies ``(t − breaks[seg])**k``. Held, not extrapolated nor
    clamped with its derivatives: the waypoint spline ends with zero velocity and
    acceleration but not zero jerk and snap, and a reference that kept them after the end
    asked for a body rate forever (the Crazyflie with 127 ms motors flew off at 2 m/s a
    second after a waypoint mission ended, the geometric law and ICL alike; with 72 ms it
    hovered 19 cm off the last point).
    """
    n_seg = coeffs.shape[0]
    held = t <= breaks[0] or t >= breaks[n_seg]
    if t <= breaks[0]:
        seg, tau = 0, 0.0
    elif t >= breaks[n_seg]:
        seg, tau = n_seg - 1, breaks[n_seg] - breaks[n_seg - 1]
    else:
        seg = np.searchsorted(breaks, t, side="right") - 1
        tau = t - breaks[seg]
    order = coeffs.shape[2]
    n_axes = coeffs.shape[1]
    out = np.zeros((5, n_axes))
    for axis in range(n_axes):
        for der in range(1 if held else 5):
            acc = 0.0
            for k in range(order - 1, der - 1, -1):
                fall = 1.0
                for j in range(der):
                    fall *= k - j
                acc = acc * tau + coeffs[seg, axis, k] * fall
            out[der, axis] = acc
    return out


@njit(cache=True)
def piecewise_sample(breaks, coeffs, times):
    """:func:`piecewise_eval` at each of ``times``: shape (len(times), 5, axes)."""
    out = np.empty((times.shape[0], 5, coeffs.shape[1]))
    for i in range(times.shape[0]):
        out[i] = piecewise_eval(breaks, coeffs, times[i])
    return out


@njit(cache=True)
def _yaw_at(t, rate, ramp_s, yaw, a):
    """``ψ = yaw + a sin φ(t)`` and its first two derivatives."""
    ph = phase(t, rate, ramp_s)
    s, c = math.sin(ph[0]), math.cos(ph[0])
    return yaw + a * s, a * c * ph[1], -a * s * ph[1] ** 2 + a * c * ph[2]


@njit(cache=True)
def _yaw_sample(times, rate, ramp_s, yaw, a):
    """:func:`_yaw_at` at each of ``times``: (len(times), 3)."""
    out = np.empty((times.shape[0], 3))
    for i in range(times.shape[0]):
        out[i, 0], out[i, 1], out[i, 2] = _yaw_at(times[i], rate, ramp_s, yaw, a)
    return out


@njit(cache=True)
def _periodic_sample(times, rate, ramp_s, figure8, center, size_a, size_b, phase0):
    """The derivatives of a figure-eight (``size_a``, ``size_b``: half extents, ``phase0``
    added to the phase) or a circle (radius ``size_a``, climb ``size_b`` per radian) at each of
    ``times``: (len(times), 5, 3), as their ``derivatives`` give them one at a time."""
    out = np.empty((times.shape[0], 5, 3))
    for i in range(times.shape[0]):
        ph = phase(times[i], rate, ramp_s)
        if figure8:
            out[i] = _chain(_figure8_path(ph[0] + phase0, center, size_a, size_b), ph)
        else:
            out[i] = _chain(_circle_path(ph[0], center, size_a, size_b), ph)
    return out


@dataclass(frozen=True)
class YawMotion:
    """``ψ = yaw + amplitude sin(φ(t))`` with φ ramped like the path's phase."""

    yaw_rad: float = 0.0
    amplitude_rad: float = 0.0
    period_s: float = 0.0
    ramp_s: float = 0.0

    def at(self, t_s: float) -> tuple[float, float, float]:
        if self.amplitude_rad == 0.0 or self.period_s <= 0.0:
            return self.yaw_rad, 0.0, 0.0
        return _yaw_at(t_s, 2.0 * math.pi / self.period_s, self.ramp_s, self.yaw_rad,
                       self.amplitude_rad)

    def sample(self, times_s: np.ndarray) -> np.ndarray:
        """(len(times), 3): :meth:`at` at each time, in one compiled loop."""
        times = np.ascontiguousarray(times_s, dtype=float)
        if self.amplitude_rad == 0.0 or self.period_s <= 0.0:
            out = np.zeros((len(times), 3))
            out[:, 0] = self.yaw_rad
            return out
        return _yaw_sample(times, 2.0 * math.pi / self.period_s, self.ramp_s, self.yaw_rad,
                           self.amplitude_rad)


class PiecewiseYaw:
    """Yaw as a piecewise polynomial in local time (``coeffs[seg, power]``, rad), as planned
    through waypoint headings; clamped to its span like the position."""

    def __init__(self, breaks_s: np.ndarray, coeffs: np.ndarray) -> None:
        self.breaks = np.ascontiguousarray(breaks_s, dtype=float)
        c = np.asarray(coeffs, dtype=float)
        self.coeffs = np.ascontiguousarray(c.reshape(c.shape[0], 1, c.shape[-1]))

    def at(self, t_s: float) -> tuple[float, float, float]:
        d = piecewise_eval(self.breaks, self.coeffs, t_s)
        return float(d[0, 0]), float(d[1, 0]), float(d[2, 0])

    def sample(self, times_s: np.ndarray) -> np.ndarray:
        """(len(times), 3): yaw, yaw rate, yaw acceleration."""
        return piecewise_sample(self.breaks, self.coeffs,
                                np.ascontiguousarray(times_s, dtype=float))[:, :3, 0]


class Trajectory:
    """Base: ``reference(t_s)`` gives the :class:`Reference` at vehicle time ``t_s``."""

    kind = "base"

    def __init__(self, yaw: YawMotion | PiecewiseYaw) -> None:
        self.yaw = yaw

    def derivatives(self, t_s: float) -> np.ndarray:
        """Rows: position, velocity, acceleration, jerk, snap (NED)."""
        raise NotImplementedError

    def sample(self, times_s) -> tuple[np.ndarray, np.ndarray]:
        """Vectorised over ``times_s``: derivatives (n, 5, 3) as :meth:`derivatives` and yaw
        (n, 3): yaw, rate, acceleration, each the same values as one time at a time."""
        times = np.ascontiguousarray(np.asarray(times_s, dtype=float).reshape(-1))
        return self._sample_path(times), self.yaw.sample(times)

    def _sample_path(self, times: np.ndarray) -> np.ndarray:
        return np.array([self.derivatives(t) for t in times]).reshape(len(times), 5, 3)

    def reference(self, t_s: float) -> Reference:
        d = self.derivatives(t_s)
        yaw, yaw_rate, yaw_acc = self.yaw.at(t_s)
        return Reference(d, yaw, yaw_rate, yaw_acc)

    def start(self) -> Reference:
        return self.reference(0.0)


class Hover(Trajectory):
    kind = "hover"

    def __init__(self, position_ned_m, yaw: YawMotion) -> None:
        super().__init__(yaw)
        self._d = np.zeros((5, 3))
        self._d[0] = position_ned_m

    def derivatives(self, t_s: float) -> np.ndarray:
        return self._d

    def _sample_path(self, times: np.ndarray) -> np.ndarray:
        return np.repeat(self._d[None], len(times), axis=0)


class Figure8(Trajectory):
    """Lemniscate of Gerono ``c + (a sin φ, b sin 2φ, 0)``: x-extent ``size[0]`` = 2a, y-extent
    ``size[1]`` = 2b about ``center`` (a negative size mirrors that axis); ``phase_rad`` is
    added to the ramped phase."""

    kind = "figure8"

    def __init__(self, center_ned_m, size_m, period_s: float, ramp_s: float, yaw: YawMotion,
                 phase_rad: float = 0.0):
        super().__init__(yaw)
        self.center = np.asarray(center_ned_m, dtype=float)
        self.half_x, self.half_y = 0.5 * float(size_m[0]), 0.5 * float(size_m[1])
        self.rate = 2.0 * math.pi / period_s
        self.ramp_s = ramp_s
        self.phase_rad = phase_rad

    def derivatives(self, t_s: float) -> np.ndarray:
        ph = phase(t_s, self.rate, self.ramp_s)
        return _chain(_figure8_path(ph[0] + self.phase_rad, self.center, self.half_x,
                                    self.half_y), ph)

    def _sample_path(self, times: np.ndarray) -> np.ndarray:
        return _periodic_sample(times, self.rate, self.ramp_s, True, self.center, self.half_x,
                                self.half_y, self.phase_rad)


class Circle(Trajectory):
    kind = "circle"

    def __init__(self, center_ned_m, radius_m: float, period_s: float, ramp_s: float,
                 yaw: YawMotion, climb_m_s: float = 0.0):
        super().__init__(yaw)
        self.center = np.asarray(center_ned_m, dtype=float)
        self.radius = float(radius_m)
        self.rate = 2.0 * math.pi / period_s
        self.ramp_s = ramp_s
        # Climbing (−z in NED) in step with the phase: a helix, C⁴ like the circle.
        self.dz_dphi = -climb_m_s / self.rate

    def derivatives(self, t_s: float) -> np.ndarray:
        ph = phase(t_s, self.rate, self.ramp_s)
        return _chain(_circle_path(ph[0], self.center, self.radius, self.dz_dphi), ph)

    def _sample_path(self, times: np.ndarray) -> np.ndarray:
        return _periodic_sample(times, self.rate, self.ramp_s, False, self.center, self.radius,
                                self.dz_dphi, 0.0)


class PiecewisePolynomial(Trajectory):
    """Position as polynomials in local time per segment (``coeffs[seg, axis, power]``, power
    ascending, local time ``t − breaks[seg]`` in s); yaw an oscillation or a
    :class:`PiecewiseYaw`. :meth:`to_mapping` and the ``polynomial`` trajectory type write and
    read it back exactly (floats as JSON writes them: shortest round-trip repr)."""

    kind = "piecewise"

    def __init__(self, breaks_s: np.ndarray, coeffs: np.ndarray,
                 yaw: YawMotion | PiecewiseYaw, info: dict | None = None) -> None:
        super().__init__(yaw)
        self.breaks = np.ascontiguousarray(breaks_s, dtype=float)
        self.coeffs = np.ascontiguousarray(coeffs, dtype=float)
        if (self.breaks.ndim != 1 or self.coeffs.ndim != 3 or self.coeffs.shape[1] != 3
                or len(self.breaks) != self.coeffs.shape[0] + 1):
            raise ValueError(f"piecewise polynomial: {len(self.breaks)} breaks for coefficients "
                             f"of shape {self.coeffs.shape} (expected segments + 1 breaks, "
                             f"(segments, 3, powers))")
        if not np.all(np.diff(self.breaks) > 0.0):
            raise ValueError("piecewise polynomial: breaks must increase strictly")
        self.info = dict(info or {})  # what planned it (kept through the file, not flown)

    @property
    def duration_s(self) -> float:
        return float(self.breaks[-1] - self.breaks[0])

    def derivatives(self, t_s: float) -> np.ndarray:
        return piecewise_eval(self.breaks, self.coeffs, t_s)

    def _sample_path(self, times: np.ndarray) -> np.ndarray:
        return piecewise_sample(self.breaks, self.coeffs, times)

    def to_mapping(self) -> dict:
        """The ``polynomial`` trajectory mapping of this trajectory (JSON-ready)."""
        out: dict = {"type": "polynomial", "breaks_s": self.breaks.tolist(),
                     "coeffs": self.coeffs.tolist()}
        if isinstance(self.yaw, PiecewiseYaw):
            out["yaw"] = {"breaks_s": self.yaw.breaks.tolist(),
                          "coeffs": self.yaw.coeffs[:, 0, :].tolist()}
        else:
            out["yaw_deg"] = math.degrees(self.yaw.yaw_rad)
        if self.info:
            out["info"] = self.info
        return out

    @classmethod
    def through_points(cls, points_ned_m: np.ndarray, segment_s: float,
                       yaw: YawMotion) -> "PiecewisePolynomial":
        """Quintic interpolating spline, at rest (zero velocity and acceleration) at both ends."""
        import scipy.interpolate as si  # here: 0.3 s at start for the vehicle, which flies none

        pts = np.asarray(points_ned_m, dtype=float)
        times = np.arange(len(pts)) * segment_s
        rest = [(1, 0.0), (2, 0.0)]
        per_axis = []
        for axis in range(3):
            spline = si.make_interp_spline(times, pts[:, axis], k=5, bc_type=(rest, rest))
            pp = si.PPoly.from_spline(spline)
            keep = np.diff(pp.x) > 0.0  # B-spline end knots give zero-length pieces
            per_axis.append((pp.x[:-1][keep], pp.c[:, keep]))
        breaks = np.append(per_axis[0][0], times[-1])
        # PPoly stores descending powers; ours are ascending.
        coeffs = np.stack([c[::-1].T for _, c in per_axis], axis=1)
        return cls(breaks, coeffs, yaw)


def _polynomial(section: Section) -> PiecewisePolynomial:
    """The ``polynomial`` type: ``breaks_s`` (segments + 1, s), ``coeffs`` [segment][axis N, E,
    D][power, ascending] in local time, and ``yaw`` ({breaks_s, coeffs [segment][power]}, rad)
    or ``yaw_deg``; or ``file``: a JSON file holding that mapping (``mission plan -o``)."""
    if section.has("file"):
        path = Path(section.str("file"))
        if not path.is_absolute() and section.source and Path(section.source).exists():
            path = Path(section.source).parent / path
        section.done()
        data = load_config(path)
        inner = Section(data, str(path))
        if inner.str("type", "polynomial", choices=("polynomial",)) != "polynomial":
            raise inner.error("type", "expected polynomial")
        return _polynomial(inner)
    breaks = _array(section, "breaks_s", 1)
    coeffs = _array(section, "coeffs", 3)
    if coeffs.shape[1:2] != (3,) or len(breaks) != coeffs.shape[0] + 1:
        raise section.error("coeffs", f"expected [segment][3 axes][powers] for "
                                      f"{len(breaks) - 1} segments, got shape {coeffs.shape}")
    if not np.all(np.diff(breaks) > 0.0):
        raise section.error("breaks_s", "expected strictly increasing times")
    if section.has("yaw"):
        y = section.section("yaw")
        yaw_breaks, yaw_coeffs = _array(y, "breaks_s", 1), _array(y, "coeffs", 2)
        if len(yaw_breaks) != yaw_coeffs.shape[0] + 1 or not np.all(np.diff(yaw_breaks) > 0):
            raise y.error("coeffs", f"expected one row of powers per segment of breaks_s "
                                    f"({len(yaw_breaks) - 1}), got {yaw_coeffs.shape[0]}")
        y.done()
        yaw: YawMotion | PiecewiseYaw = PiecewiseYaw(yaw_breaks, yaw_coeffs)
    else:
        yaw = YawMotion(math.radians(section.float("yaw_deg", 0.0)))
    info = section.raw("info", {})
    return PiecewisePolynomial(breaks, coeffs, yaw, info if isinstance(info, dict) else {})


def _array(section: Section, key: str, ndim: int) -> np.ndarray:
    raw = section.raw(key)
    try:
        arr = np.array(raw, dtype=float)
    except (TypeError, ValueError):
        raise section.error(key, f"expected a {ndim}-D array of numbers (equal-length rows)") \
            from None
    if arr.ndim != ndim or arr.size == 0:
        raise section.error(key, f"expected a {ndim}-D array of numbers, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise section.error(key, "expected finite numbers")
    return arr


def _yaw_motion(section: Section, ramp_s: float) -> YawMotion:
    amplitude = section.float("yaw_amplitude_deg", 0.0, min=0.0, max=180.0)
    period = section.float("yaw_period_s", 0.0, min=0.0)
    if amplitude > 0.0 and period <= 0.0:
        raise section.error("yaw_period_s", "a yaw oscillation needs yaw_period_s > 0")
    return YawMotion(math.radians(section.float("yaw_deg", 0.0)), math.radians(amplitude),
                     period, ramp_s)


def compile_kernels() -> None:
    """Evaluate one trajectory of each kind, so that their compiled kernels are loaded (or, in
    a fresh checkout, built) before a real-time loop first needs them."""
    yaw = YawMotion(0.0, 0.1, 4.0, 1.0)
    points = np.array([[0.0, 0.0, -1.0], [1.0, 0.0, -1.0], [1.0, 1.0, -1.5]])
    for traj in (Figure8([0.0, 0.0, -1.0], [1.0, 1.0], 8.0, 1.0, yaw),
                 Circle([0.0, 0.0, -1.0], 1.0, 8.0, 1.0, yaw, 0.1),
                 PiecewisePolynomial.through_points(points, 2.0, yaw)):
        for t in (0.0, 0.5, 3.0):
            traj.reference(t)


def trajectory_from_config(section: Section) -> Trajectory:
    """Build a trajectory from a scenario's ``trajectory`` mapping."""
    kind = section.str("type", choices=TYPES)
    if kind == "polynomial":
        traj: Trajectory = _polynomial(section)
        section.done()
        return traj
    if kind == "hover":
        traj = Hover(section.vector("position", 3),
                                 _yaw_motion(section, section.float("ramp_s", 0.0, min=0.0)))
    elif kind in ("circle", "figure8"):
        period = section.float("period_s", min=0.0, min_exclusive=True)
        ramp = section.float("ramp_s", period, min=0.0)
        yaw = _yaw_motion(section, ramp)
        center = section.vector("center", 3)
        if kind == "circle":
            traj = Circle(center, section.float("radius", min=0.0, min_exclusive=True), period,
                          ramp, yaw, section.float("climb_m_s", 0.0))
        else:
            traj = Figure8(center, section.vector("size", 2), period, ramp, yaw,
                           math.radians(section.float("phase_deg", 0.0)))
    else:
        points = section.list("points")
        if len(points) < 2:
            raise section.error("points", f"expected at least 2 points, got {len(points)}")
        pts = np.array([section.check_vector(f"points[{i}]", p, 3) for i, p in enumerate(points)])
        repeat = section.int("repeat", 1, min=1)
        # A closed loop (last point = first) is flown again from its second point.
        again = pts[1:] if np.allclose(pts[0], pts[-1]) else pts
        loop = np.vstack([pts] + [again] * (repeat - 1))
        segment_s = section.float("segment_s", min=0.0, min_exclusive=True)
        traj = PiecewisePolynomial.through_points(loop, segment_s,
                                                  _yaw_motion(section, section.float("ramp_s", 0.0, min=0.0)))
    section.done()
    return traj
