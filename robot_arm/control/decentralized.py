"""Seed 004's joint servos (Šolc, sec. 4.1-4.2): decentralized PV control and nominal control.

Each drive with L neglected and the other joints locked is ``q'' = a22 q' + b2 u + f2 P``
(:meth:`robot_arm.control.rrp.DriveParams.second_order`). The PV servo ``u = K_P (q_D - q) - K_V q'``
gives (seed eqs. 4.5-4.13)

    q/q_D = K_P K_d / (T_m s² + (1 + K_d K_V) s + K_d K_P)
    omega_0 = sqrt(K_P K_d / T_m),  xi = (1 + K_V K_d) / (2 sqrt(T_m K_d K_P))
    q(inf) - q_D = -K_m h / (K_d K_P)           (a constant load h, e.g. gravity on joint 3)
    q_D - q -> (1 + K_d K_V) v / (K_d K_P)      (a ramp q_D = v t)

Design rules: ``omega_0 < 0.5 omega_m`` (omega_m the structure's lowest resonance), so
``K_P < 0.25 omega_m² T_m / K_d`` at the smallest ``T_m`` (smallest inertia); ``K_V`` for
critical damping, ``(2 sqrt(T_m K_P K_d) - 1) / K_d``, at the largest ``T_m``.

- :class:`PVServo`: the PV law, optionally with gravity compensation ``+ h(q*) K_m / K_d``
  (eq. 4.12).
- :class:`NominalServo`: PV on the error plus a nominal (feedforward) voltage: local nominal
  control ``u_D = (q_D'' - a22 q_D') / b2`` with the drive's constants at a fixed inertia
  (eq. 4.22), or centralized nominal control ``u_C = (q_D'' - a22 q_D' - f2 P(x_D)) / b2`` with
  the motor-side constants and ``P(x_D) = H(q_D) q_D'' + h(q_D, q_D')`` (eqs. 4.41-4.47),
  which is exact for the coupled arm.

Signs as the seed's: errors are desired minus actual. These are continuous-time laws (the seed
designs and simulates them so); :func:`robot_arm.sim.harness.run_continuous` flies them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from robot_arm.control import rrp
from robot_arm.control.trajectories import Reference

STRUCTURAL_MARGIN = 0.8  # K_P at 80 % of the 0.25 omega_m² T_m / K_d bound (omega_0 < 0.5 omega_m)


@dataclass(frozen=True)
class PVGains:
    """One joint's servo gains: ``k_p`` in V per unit of q (rad or m), ``k_v`` in V s per unit."""

    k_p: float
    k_v: float


def design_pv(drive: rrp.DriveParams, h_min: float, h_max: float, omega_m_rad_s: float,
              margin: float = STRUCTURAL_MARGIN) -> PVGains:
    """The seed's rules for a joint whose load inertia ranges over [h_min, h_max]."""
    kd = drive.gain_kd()
    k_p = margin * 0.25 * omega_m_rad_s ** 2 * drive.time_constant_s(h_min) / kd
    k_v = (2.0 * math.sqrt(drive.time_constant_s(h_max) * k_p * kd) - 1.0) / kd
    return PVGains(k_p, k_v)


@dataclass(frozen=True)
class ServoResponse:
    """What the formulas predict for a PV servo at one load inertia."""

    omega0_rad_s: float
    damping: float
    load_offset_per_unit: float  # q(inf) - q_D per unit of constant load h
    ramp_error_per_speed: float  # q_D - q per unit of reference speed v


def predicted_response(drive: rrp.DriveParams, h_ii: float, gains: PVGains) -> ServoResponse:
    tm, kd, km = drive.time_constant_s(h_ii), drive.gain_kd(), drive.gain_km()
    return ServoResponse(math.sqrt(gains.k_p * kd / tm),
                         (1 + gains.k_v * kd) / (2 * math.sqrt(tm * kd * gains.k_p)),
                         -km / (kd * gains.k_p), (1 + kd * gains.k_v) / (kd * gains.k_p))


def _gain_vectors(gains: list[PVGains]) -> tuple[np.ndarray, np.ndarray]:
    return np.array([g.k_p for g in gains]), np.array([g.k_v for g in gains])


class PVServo:
    """``u = K_P (q_D - q) - K_V q' (+ h(q*) K_m / K_d)`` per joint, for a reference ``q_D(t)``;
    ``static_load``: the loads h(q*) to compensate (eq. 4.12), None for none."""

    def __init__(self, gains: list[PVGains], drives, reference: Reference,
                 static_load=None) -> None:
        self.k_p, self.k_v = _gain_vectors(gains)
        self.reference = reference
        self.u_load = (np.zeros(len(gains)) if static_load is None else
                       np.array([h * d.gain_km() / d.gain_kd()
                                 for h, d in zip(static_load, drives)]))

    def initial_state(self) -> np.ndarray:
        return np.empty(0)

    def rates(self, t, xc, q, qdot):
        q_d = self.reference(t)[0]
        return self.k_p * (q_d - q) - self.k_v * qdot + self.u_load, xc


class NominalServo:
    """``u = u_nominal + K_P (q_D - q) + K_V (q_D' - q')`` (eqs. 4.21, 4.42).

    ``arm=None``: local nominal control with each drive's constants at the inertia
    ``h_nominal[i]``; with the arm's parameters: centralized nominal control."""

    def __init__(self, gains: list[PVGains], drives, reference: Reference,
                 arm: rrp.RRPParams | None = None, h_nominal=None) -> None:
        self.k_p, self.k_v = _gain_vectors(gains)
        self.reference = reference
        self.arm = arm
        if arm is None:
            a22, b2, f2 = zip(*(d.second_order(h) for d, h in zip(drives, h_nominal)))
        else:  # motor-side constants: the load enters through P(x_D)
            a22, b2, f2 = zip(*(d.second_order(0.0) for d in drives))
        self.a22, self.b2, self.f2 = np.array(a22), np.array(b2), np.array(f2)

    def initial_state(self) -> np.ndarray:
        return np.empty(0)

    def nominal(self, t: float) -> np.ndarray:
        q_d, v_d, a_d, _ = self.reference(t)
        if self.arm is None:
            return (a_d - self.a22 * v_d) / self.b2
        load = rrp.inertia(q_d, self.arm) @ a_d + rrp.bias(q_d, v_d, self.arm)
        return (a_d - self.a22 * v_d - self.f2 * load) / self.b2

    def rates(self, t, xc, q, qdot):
        q_d, v_d, _, _ = self.reference(t)
        return self.nominal(t) + self.k_p * (q_d - q) + self.k_v * (v_d - qdot), xc
