"""Seed 002's two-link direct-drive arm as a truth model: the rigid body of
:mod:`robot_arm.control.two_link` (the C11 typo corrected), joint friction, torque limits.

State ``x = (q1, q2, q1', q2')`` in rad and rad/s; input the joint torques (N m), held over each
integration call (zero-order hold).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numba import njit

from robot_arm.control.two_link import TwoLinkParams
from robot_arm.sim.friction import friction

TORQUE_LIMIT_NM = (245.0, 40.0)  # seed 002 sec. 5.1: base and elbow motors


@njit(cache=True)
def _rhs(x, tau, p):
    """dx/dt; ``p = (p1, p2, p3, Fc1, Fc2, Fv1, Fv2)``."""
    c2, s2 = math.cos(x[1]), math.sin(x[1])
    v1, v2 = x[2], x[3]
    m11 = p[0] + 2 * p[2] * c2
    m12 = p[1] + p[2] * c2
    m22 = p[1]
    # tau - C(q, q') q' + friction
    r1 = tau[0] + p[2] * s2 * (2 * v1 * v2 + v2 * v2) + friction(v1, p[3], p[5])
    r2 = tau[1] - p[2] * s2 * v1 * v1 + friction(v2, p[4], p[6])
    det = m11 * m22 - m12 * m12
    out = np.empty(4)
    out[0], out[1] = v1, v2
    out[2] = (m22 * r1 - m12 * r2) / det
    out[3] = (m11 * r2 - m12 * r1) / det
    return out


@njit(cache=True)
def _integrate(x, tau, p, h, n):
    """``n`` RK4 steps of ``h`` with ``tau`` held."""
    for _ in range(n):
        k1 = _rhs(x, tau, p)
        k2 = _rhs(x + 0.5 * h * k1, tau, p)
        k3 = _rhs(x + 0.5 * h * k2, tau, p)
        k4 = _rhs(x + h * k3, tau, p)
        x = x + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


@dataclass(frozen=True)
class TwoLinkArm:
    """The simulated arm. ``coulomb_nm`` and ``viscous_nm_s`` per joint; ``torque_limit_nm``
    clips the command (None: no limit)."""

    params: TwoLinkParams = TwoLinkParams()
    coulomb_nm: tuple[float, float] = (0.0, 0.0)
    viscous_nm_s: tuple[float, float] = (0.0, 0.0)
    torque_limit_nm: tuple[float, float] | None = TORQUE_LIMIT_NM

    dof = 2

    @cached_property
    def _p(self) -> np.ndarray:
        return np.array([*self.params.theta(), *self.coulomb_nm, *self.viscous_nm_s])

    def state(self, q, qdot) -> np.ndarray:
        return np.concatenate([np.asarray(q, float), np.asarray(qdot, float)])

    def limit(self, tau: np.ndarray) -> np.ndarray:
        if self.torque_limit_nm is None:
            return tau
        lim = np.array(self.torque_limit_nm)
        return np.clip(tau, -lim, lim)

    def rates(self, x: np.ndarray, tau: np.ndarray) -> np.ndarray:
        return _rhs(x, np.asarray(tau, float), self._p)

    def integrate(self, x: np.ndarray, tau: np.ndarray, h: float, n: int) -> np.ndarray:
        return _integrate(x, np.asarray(tau, float), self._p, h, n)
