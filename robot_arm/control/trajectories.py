"""Desired joint trajectories for the arm seeds: each a function of time returning
``(q_d, q_d', q_d'', q_d''')`` (the output-feedback law of seed 002 needs the jerk).

- :func:`seed002_cycles`: seed 002's experiment, 14 cycles in 16 s (the first and last 2 s long,
  accelerating from and decelerating to rest, twelve 1 s cycles between), as the joint-space
  surrogate of seed-notes: ``q_i = q_i0 + A_i sin(phi(t) + phi_i)``. The seed's Cartesian
  circle and link lengths are not given (they are in Kao 1990); the amplitudes make the peak
  joint speeds about 2 and 5 rad/s, as its text implies ("0.2 rad/s is about 10 % of the
  desired velocity of link 1 and 4 % of link 2"), and the quarter-period offset keeps the
  regressor persistently exciting.
- :func:`quintic`: a rest-to-rest quintic in joint space (seed 004's test T4c).
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

Reference = Callable[[float], tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]


def _smoothstep(s: float) -> tuple[float, float, float, float]:
    """The quintic 10s³ - 15s⁴ + 6s⁵ and its first three derivatives in s, plus its integral
    from 0 (returned first): (int, S, S', S'')."""
    return (2.5 * s ** 4 - 3 * s ** 5 + s ** 6, 10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5,
            30 * s ** 2 - 60 * s ** 3 + 30 * s ** 4, 60 * s - 180 * s ** 2 + 120 * s ** 3)


def cycle_phase(t: float, rate_rad_s: float, ramp_s: float, steady_s: float
                ) -> tuple[float, float, float, float]:
    """(phi, phi', phi'', phi''') of a phase whose rate ramps from 0 to ``rate_rad_s`` in
    ``ramp_s`` (quintic, so phi''' is continuous), holds for ``steady_s`` and ramps back to 0."""
    w, tr = rate_rad_s, ramp_s
    end = 2 * tr + steady_s
    t = min(max(t, 0.0), end)
    if t < tr:
        i, s0, s1, s2 = _smoothstep(t / tr)
        return w * tr * i, w * s0, w * s1 / tr, w * s2 / tr ** 2
    if t <= tr + steady_s:
        return w * tr * 0.5 + w * (t - tr), w, 0.0, 0.0
    # the mirror image of the ramp up: phi(end - u) = total - phi_up(u)
    u = end - t
    i, s0, s1, s2 = _smoothstep(u / tr)
    total = w * tr + w * steady_s
    return total - w * tr * i, w * s0, -w * s1 / tr, w * s2 / tr ** 2


SEED002_CENTER_RAD = (0.0, math.pi / 2)
SEED002_AMPLITUDE_RAD = (0.32, 0.8)
SEED002_PHASE_RAD = (0.0, math.pi / 2)
SEED002_RATE_RAD_S = 2 * math.pi  # one cycle a second in the steady part
SEED002_RAMP_S = 2.0
SEED002_STEADY_S = 12.0


def seed002_cycles(center=SEED002_CENTER_RAD, amplitude=SEED002_AMPLITUDE_RAD,
                   phase=SEED002_PHASE_RAD) -> Reference:
    c, a, p = (np.array(x, dtype=float) for x in (center, amplitude, phase))

    def reference(t: float):
        f0, f1, f2, f3 = cycle_phase(t, SEED002_RATE_RAD_S, SEED002_RAMP_S, SEED002_STEADY_S)
        s, co = np.sin(f0 + p), np.cos(f0 + p)
        return (c + a * s, a * co * f1, a * (-s * f1 ** 2 + co * f2),
                a * (-co * f1 ** 3 - 3 * s * f1 * f2 + co * f3))
    return reference


SEED002_DURATION_S = 2 * SEED002_RAMP_S + SEED002_STEADY_S


def quintic(q_start, q_end, duration_s: float) -> Reference:
    """Rest to rest in ``duration_s`` (zero velocity and acceleration at both ends); held at
    ``q_end`` after."""
    q0, q1 = np.array(q_start, dtype=float), np.array(q_end, dtype=float)
    d, T = q1 - q0, duration_s

    def reference(t: float):
        s = min(max(t / T, 0.0), 1.0)
        _, s0, s1, s2 = _smoothstep(s)
        s3 = (60 - 360 * s + 360 * s ** 2) if 0.0 < t < T else 0.0
        return q0 + d * s0, d * s1 / T, d * s2 / T ** 2, d * s3 / T ** 3
    return reference
