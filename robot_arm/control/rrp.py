"""Seed 004's RRP manipulator (Šolc, fig. 3.1): two revolute joints in the horizontal plane and
a vertical prismatic joint, lumped masses, driven by armature-controlled DC motors.

Rigid body (seed eqs. 3.1-3.4; "(2.4)" in the seed means (3.4)):

    K = 1/2 {m1 (l1* q1')² + m3 [(l1 q1')² + l3² (q1' + q2')² + 2 l1 l3 q1' (q1' + q2') c2 + q3'²]}
    H(q) q'' + h(q, q') = P,  P = (T1, T2, F3)
    H = [[m1 l1*² + m3 l1² + m3 l3² + 2 m3 l1 l3 c2, m3 l3² + m3 l1 l3 c2, 0],
         [m3 l3² + m3 l1 l3 c2, m3 l3², 0], [0, 0, m3]]
    h = (-m3 l1 l3 q2' (q2' + 2 q1') s2, m3 l1 l3 q1'² s2, m3 g)

``h = C(q, q') q' + g`` with the Christoffel-symbol Coriolis matrix :func:`coriolis`, for which
``H' - 2C`` is skew-symmetric.

Drive of joint i (seed sec. 3.2; N the inverse gear ratio, motor angle = N q):

    N² J_M q'' + F_v q' + P_i = C_M N i,    L i' + R i + C_E N q' = u

With L neglected: ``T_m = R (J_M N² + H_ii) / (R F_v + C_E C_M N²)`` (the electromechanical time
constant), ``K_d = C_M N / (R F_v + C_M C_E N²)`` and ``K_m = R K_d / (C_M N)``; then
``a22 = -1/T_m``, ``b2 = K_d/T_m`` and ``f2 = -K_m/T_m`` in ``q'' = a22 q' + b2 u + f2 P_i``.
Seed 004 gives no drive constants; :class:`DriveParams` defaults to the ones seed-notes
suggests.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class RRPParams:
    """Seed 004's example arm: lengths in m, masses in kg."""

    l1: float = 0.6
    l1_star: float = 0.36  # where m1 sits on link 1
    l3: float = 0.2
    m1: float = 7.0
    m3: float = 4.0
    g: float = 9.81

    def array(self) -> np.ndarray:
        return np.array([self.l1, self.l1_star, self.l3, self.m1, self.m3, self.g])


def inertia(q, a: RRPParams) -> np.ndarray:
    c2 = math.cos(q[1])
    b = a.m3 * a.l1 * a.l3
    h22 = a.m3 * a.l3 ** 2
    h11 = a.m1 * a.l1_star ** 2 + a.m3 * a.l1 ** 2 + h22 + 2 * b * c2
    h12 = h22 + b * c2
    return np.array([[h11, h12, 0.0], [h12, h22, 0.0], [0.0, 0.0, a.m3]])


def inertia_rate(q, qdot, a: RRPParams) -> np.ndarray:
    """``dH/dt = (dH/dq2) q2'``."""
    d = -a.m3 * a.l1 * a.l3 * math.sin(q[1]) * qdot[1]
    return np.array([[2 * d, d, 0.0], [d, 0.0, 0.0], [0.0, 0.0, 0.0]])


def coriolis(q, qdot, a: RRPParams) -> np.ndarray:
    bs = a.m3 * a.l1 * a.l3 * math.sin(q[1])
    return np.array([[-bs * qdot[1], -bs * (qdot[0] + qdot[1]), 0.0],
                     [bs * qdot[0], 0.0, 0.0], [0.0, 0.0, 0.0]])


def gravity(a: RRPParams) -> np.ndarray:
    return np.array([0.0, 0.0, a.m3 * a.g])


def bias(q, qdot, a: RRPParams) -> np.ndarray:
    """``h(q, q')`` as the seed prints it."""
    bs = a.m3 * a.l1 * a.l3 * math.sin(q[1])
    return np.array([-bs * qdot[1] * (qdot[1] + 2 * qdot[0]), bs * qdot[0] ** 2, a.m3 * a.g])


def kinetic_energy(q, qdot, a: RRPParams) -> float:
    """K of the seed's eq. (3.2), written out (not ``q'ᵀ H q' / 2``, so that the two check
    each other)."""
    w1, w2, v3 = qdot
    return 0.5 * (a.m1 * (a.l1_star * w1) ** 2
                  + a.m3 * ((a.l1 * w1) ** 2 + a.l3 ** 2 * (w1 + w2) ** 2
                            + 2 * a.l1 * a.l3 * w1 * (w1 + w2) * math.cos(q[1]) + v3 ** 2))


@dataclass(frozen=True)
class DriveParams:
    """One joint's DC drive: ``resistance_ohm``, ``inductance_h``, torque and back-EMF constants
    ``k_m`` (N m/A), ``k_e`` (V s/rad), rotor inertia ``j_m`` (kg m²), inverse gear ratio
    ``n`` and viscous friction ``f_v`` (N m s/rad, at the joint). Defaults: seed-notes'
    suggestion (seed 004 gives none)."""

    resistance_ohm: float = 1.0
    inductance_h: float = 1e-3
    k_m: float = 0.05
    k_e: float = 0.05
    j_m: float = 5e-5
    n: float = 100.0
    f_v: float = 1e-3

    def _damping(self) -> float:
        return self.resistance_ohm * self.f_v + self.k_e * self.k_m * self.n ** 2

    def time_constant_s(self, h_ii: float) -> float:
        """``T_m`` with the joint's load inertia ``h_ii``."""
        return self.resistance_ohm * (self.j_m * self.n ** 2 + h_ii) / self._damping()

    def gain_kd(self) -> float:
        """``K_d``: joint speed per volt in steady state (rad/s/V)."""
        return self.k_m * self.n / self._damping()

    def gain_km(self) -> float:
        """``K_m``: the load torque's steady-state effect, in volts (V/(N m))."""
        return self.resistance_ohm * self.gain_kd() / (self.k_m * self.n)

    def second_order(self, h_ii: float) -> tuple[float, float, float]:
        """``(a22, b2, f2)`` of ``q'' = a22 q' + b2 u + f2 P`` with L neglected."""
        tm = self.time_constant_s(h_ii)
        return -1.0 / tm, self.gain_kd() / tm, -self.gain_km() / tm
