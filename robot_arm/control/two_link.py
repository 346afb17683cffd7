"""Seed 002's two-link direct-drive arm in the horizontal plane (Pagilla & Tomizuka 2001, sec. 5).

``M(q) q'' + C(q, q') q' = tau`` (no gravity), with the coupled inertial parameters
``theta = (p1, p2, p3)`` in kg m²:

    M = [[p1 + 2 p3 c2, p2 + p3 c2], [p2 + p3 c2, p2]]
    C = [[-p3 q2' s2, -p3 (q1' + q2') s2], [p3 q1' s2, 0]]

Departure from the seed: it prints ``C11 = -p3 x21 s2``; the regressor it gives and the
skew-symmetry of ``M' - 2C`` (its property 3) need ``C11 = -p3 x22 s2``, used here.

``regressor(q, v, a) @ theta = M(q) a + C(q, v) v`` is the seed's desired regressor ``Y_d`` when
evaluated on the desired trajectory; :func:`regressor_rate` is its time derivative along the
trajectory (the integration by parts of the adaptation law needs it: seed-notes, the missing dot).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

THETA_SEED002 = (3.6, 0.2, 0.15)  # kg m², seed 002 sec. 5.2


@dataclass(frozen=True)
class TwoLinkParams:
    """The arm's coupled inertial parameters (kg m²)."""

    p1: float = THETA_SEED002[0]
    p2: float = THETA_SEED002[1]
    p3: float = THETA_SEED002[2]

    def __post_init__(self) -> None:
        # det M = p1 p2 - p2² - p3² cos² q2 and M22 = p2: positive for every elbow angle.
        if not (self.p2 > 0 and self.p1 * self.p2 - self.p2 ** 2 - self.p3 ** 2 > 0):
            raise ValueError(f"two-link parameters {tuple(self.theta())}: the inertia is not "
                             "positive definite for every elbow angle")

    def theta(self) -> np.ndarray:
        return np.array([self.p1, self.p2, self.p3])


def mass_matrix(q, theta) -> np.ndarray:
    p1, p2, p3 = theta
    c2 = math.cos(q[1])
    return np.array([[p1 + 2 * p3 * c2, p2 + p3 * c2], [p2 + p3 * c2, p2]])


def coriolis(q, v, theta) -> np.ndarray:
    """``C(q, v)`` with the corrected C11."""
    p3 = theta[2]
    s2 = math.sin(q[1])
    return np.array([[-p3 * v[1] * s2, -p3 * (v[0] + v[1]) * s2], [p3 * v[0] * s2, 0.0]])


def mass_matrix_rate(q, v, theta) -> np.ndarray:
    """``dM/dt = (dM/dq2) q2'``."""
    p3 = theta[2]
    d = -p3 * math.sin(q[1]) * v[1]
    return np.array([[2 * d, d], [d, 0.0]])


def regressor(q, v, a) -> np.ndarray:
    """``Y(q, v, a)`` (2 x 3) with ``Y theta = M(q) a + C(q, v) v``."""
    c2, s2 = math.cos(q[1]), math.sin(q[1])
    return np.array([
        [a[0], a[1], (2 * a[0] + a[1]) * c2 - (v[1] ** 2 + 2 * v[0] * v[1]) * s2],
        [0.0, a[0] + a[1], a[0] * c2 + v[0] ** 2 * s2]])


def regressor_rate(q, v, a, j) -> np.ndarray:
    """``dY/dt`` along a trajectory with velocity ``v``, acceleration ``a``, jerk ``j``."""
    c2, s2 = math.cos(q[1]), math.sin(q[1])
    w = v[1]  # q2'
    y13 = ((2 * j[0] + j[1]) * c2 - (2 * a[0] + a[1]) * s2 * w
           - (2 * v[1] * a[1] + 2 * a[0] * v[1] + 2 * v[0] * a[1]) * s2
           - (v[1] ** 2 + 2 * v[0] * v[1]) * c2 * w)
    y23 = j[0] * c2 - a[0] * s2 * w + 2 * v[0] * a[0] * s2 + v[0] ** 2 * c2 * w
    return np.array([[j[0], j[1], y13], [0.0, j[0] + j[1], y23]])
