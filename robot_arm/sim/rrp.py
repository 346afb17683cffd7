"""Seed 004's RRP manipulator as a truth model, with or without its DC drives.

The rigid body of :mod:`robot_arm.control.rrp`; the drives of its docstring in matrix form (seed
eqs. 3.17-3.21), which has no algebraic loop: the joint accelerations come from one linear solve

    (H(q) + diag(N² J_M)) q'' = diag(C_M N) i - diag(F_v) q' - h(q, q') + friction
    L i' = u - R i - C_E N q'          (``drive_order=3``)
    i = (u - C_E N q') / R             (``drive_order=2``: L neglected, as the seed's design does)

or, without drives (``drive_order=0``), ``H(q) q'' = P - h(q, q') + friction`` with the joint
torques and force ``P`` as the input. A locked joint (the seed's "other joints locked" design
condition) has ``q'' = 0``: its row of the solve is replaced by that equation.

State ``x = (q1, q2, q3, q1', q2', q3', i1, i2, i3)``; the currents stay 0 unless
``drive_order=3``. Input: the drive voltages (V), or ``P`` (N m, N m, N) without drives.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from numba import njit

from robot_arm.control.rrp import DriveParams, RRPParams
from robot_arm.sim.friction import friction

# Offsets into the parameter vector of _rhs.
_ARM, _R, _L, _KM, _KE, _JM, _N, _FV, _FC, _LOCK = 0, 6, 9, 12, 15, 18, 21, 24, 27, 30


@njit(cache=True)
def _rhs(x, u, p, order):
    l1, ls, l3, m1, m3, g = p[0], p[1], p[2], p[3], p[4], p[5]
    c2, s2 = math.cos(x[1]), math.sin(x[1])
    w1, w2, w3 = x[3], x[4], x[5]
    b = m3 * l1 * l3
    a = np.zeros((3, 3))
    a[0, 0] = m1 * ls * ls + m3 * l1 * l1 + m3 * l3 * l3 + 2 * b * c2
    a[0, 1] = m3 * l3 * l3 + b * c2
    a[1, 0] = a[0, 1]
    a[1, 1] = m3 * l3 * l3
    a[2, 2] = m3
    rhs = np.empty(3)
    rhs[0] = b * s2 * w2 * (w2 + 2 * w1)
    rhs[1] = -b * s2 * w1 * w1
    rhs[2] = -m3 * g
    out = np.zeros(9)
    for j in range(3):
        qd = x[3 + j]
        rhs[j] += friction(qd, p[_FC + j], 0.0)
        if order == 0:
            rhs[j] += u[j]
            continue
        n = p[_N + j]
        a[j, j] += n * n * p[_JM + j]
        if order == 3:
            current = x[6 + j]
            out[6 + j] = (u[j] - p[_R + j] * current - p[_KE + j] * n * qd) / p[_L + j]
        else:
            current = (u[j] - p[_KE + j] * n * qd) / p[_R + j]
        rhs[j] += p[_KM + j] * n * current - p[_FV + j] * qd
    for j in range(3):
        if p[_LOCK + j] > 0.5:
            a[j, :] = 0.0
            a[j, j] = 1.0
            rhs[j] = 0.0
    qdd = np.linalg.solve(a, rhs)
    out[0], out[1], out[2] = w1, w2, w3
    out[3], out[4], out[5] = qdd[0], qdd[1], qdd[2]
    return out


@njit(cache=True)
def _integrate(x, u, p, order, h, n):
    for _ in range(n):
        k1 = _rhs(x, u, p, order)
        k2 = _rhs(x + 0.5 * h * k1, u, p, order)
        k3 = _rhs(x + 0.5 * h * k2, u, p, order)
        k4 = _rhs(x + h * k3, u, p, order)
        x = x + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


@dataclass(frozen=True)
class RRPArm:
    """The simulated RRP arm. ``drive_order`` 0 (torques in), 2 or 3 (voltages in);
    ``locked``: joints held still; ``coulomb``: Coulomb friction per joint (N m, N m, N)."""

    params: RRPParams = RRPParams()
    drives: tuple[DriveParams, DriveParams, DriveParams] = field(
        default_factory=lambda: (DriveParams(),) * 3)
    drive_order: int = 2
    locked: tuple[bool, bool, bool] = (False, False, False)
    coulomb: tuple[float, float, float] = (0.0, 0.0, 0.0)

    dof = 3

    def __post_init__(self) -> None:
        if self.drive_order not in (0, 2, 3):
            raise ValueError(f"drive_order {self.drive_order}: expected 0, 2 or 3")

    @cached_property
    def _p(self) -> np.ndarray:
        d = self.drives
        cols = [[getattr(x, name) for x in d] for name in
                ("resistance_ohm", "inductance_h", "k_m", "k_e", "j_m", "n", "f_v")]
        return np.array([*self.params.array(), *sum(cols, []), *self.coulomb,
                         *(1.0 if lock else 0.0 for lock in self.locked)])

    def state(self, q, qdot, current=(0.0, 0.0, 0.0)) -> np.ndarray:
        return np.concatenate([np.asarray(q, float), np.asarray(qdot, float),
                               np.asarray(current, float)])

    def limit(self, u: np.ndarray) -> np.ndarray:
        return u

    def rates(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return _rhs(x, np.asarray(u, float), self._p, self.drive_order)

    def integrate(self, x: np.ndarray, u: np.ndarray, h: float, n: int) -> np.ndarray:
        return _integrate(x, np.asarray(u, float), self._p, self.drive_order, h, n)
