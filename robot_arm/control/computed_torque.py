"""Seed 004's model-based laws for the arm's joint torques and forces ``P`` (Šolc, sec. 4.3-4.4).

Feedback linearization (eqs. 4.48-4.56), with ``e = q_d - q`` (desired minus actual, the seed's
sign) and ``E = (e, e')``:

    P = H(q) [q_d'' - K E] + h(q, q'),   K = [-K_p, -K_d]

so that ``e'' = K E``, i.e. ``E' = (A + B K) E`` with ``A = [[0, I], [0, 0]]``, ``B = [0; I]``:
``e'' + K_d e' + K_p e = 0`` exactly when the model is.

MRAC (eqs. 4.58-4.85): the reference model ``q_m'' + A_m1 q_m' + A_m0 q_m = B_m1 r`` and

    P = K_p q + K_v q' + K_r r + P_c
    K_p = M_0 + G_0 z qᵀ,  K_v = M_1 + G_1 z q'ᵀ,  K_r = M_2 + G_2 z rᵀ,  P_c = m_3 + G_3 z
    M_0' = F_0 z qᵀ,  M_1' = F_1 z q'ᵀ,  M_2' = F_2 z rᵀ,  m_3' = F_3 z
    z = [0 I] P_L E,  A_Mᵀ P_L + P_L A_M = -Q,  E = (q_m - q, q_m' - q')

(``P_L`` is the Lyapunov matrix; the seed writes P for both it and the torques.) It needs no
model of the arm: the gains adapt toward ``K_p = -H A_m0``, ``K_v = -H A_m1 + C_v``,
``K_r = H B_m1``, ``P_c = h``. Seed typos fixed (seed-notes): (4.84) prints "P(t) = m3 + G3 z"
for ``P_c``; the third line of (4.85) prints ``M_0'`` for ``M_2'``; dots are lost on q and q'.
``F_i``, ``G_i`` are scalars times the identity here (any with ``B F_i⁻¹`` positive definite
will do); the seed gives no values.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_continuous_lyapunov

from robot_arm.control import rrp
from robot_arm.control.trajectories import Reference


def error_dynamics(k_p, k_d) -> np.ndarray:
    """``A + B K`` of the linearized error, for diagonal gains."""
    n = len(k_p)
    top = np.hstack([np.zeros((n, n)), np.eye(n)])
    return np.vstack([top, np.hstack([-np.diag(k_p), -np.diag(k_d)])])


class FeedbackLinearization:
    """``P = H(q) (q_d'' + K_p e + K_d e') + h(q, q')``, the arm's model known exactly."""

    def __init__(self, arm: rrp.RRPParams, k_p, k_d, reference: Reference) -> None:
        self.arm = arm
        self.k_p, self.k_d = np.asarray(k_p, float), np.asarray(k_d, float)
        self.reference = reference

    def initial_state(self) -> np.ndarray:
        return np.empty(0)

    def rates(self, t, xc, q, qdot):
        q_d, v_d, a_d, _ = self.reference(t)
        v = a_d + self.k_p * (q_d - q) + self.k_d * (v_d - qdot)
        return rrp.inertia(q, self.arm) @ v + rrp.bias(q, qdot, self.arm), xc


@dataclass(frozen=True)
class MracGains:
    """Reference model: per joint natural frequency (rad/s) and damping, unit DC gain
    (``B_m1 = A_m0``). ``q_weight``: Q = q_weight I. ``f``, ``g``: the integral and proportional
    adaptation gains of K_p, K_v, K_r, P_c."""

    omega_rad_s: float = 4.0
    damping: float = 1.0
    q_weight: float = 1.0
    f: tuple[float, float, float, float] = (200.0, 200.0, 200.0, 200.0)
    g: tuple[float, float, float, float] = (20.0, 20.0, 20.0, 20.0)


class ModelReferenceAdaptive:
    """Seed 004's MRAC for an n-joint arm; the law's state is
    ``(q_m, q_m', M_0, M_1, M_2, m_3)`` flattened."""

    def __init__(self, n: int, gains: MracGains, command: Reference, q_m0, qdot_m0=None) -> None:
        self.n, self.gains, self.command = n, gains, command
        w, z = gains.omega_rad_s, gains.damping
        self.a_m0, self.a_m1 = w * w * np.eye(n), 2 * z * w * np.eye(n)
        self.b_m1 = self.a_m0
        a_m = np.block([[np.zeros((n, n)), np.eye(n)], [-self.a_m0, -self.a_m1]])
        self.p_lyap = solve_continuous_lyapunov(a_m.T, -gains.q_weight * np.eye(2 * n))
        self._x0 = np.concatenate([np.asarray(q_m0, float),
                                   np.zeros(n) if qdot_m0 is None else np.asarray(qdot_m0),
                                   np.zeros(3 * n * n + n)])

    def initial_state(self) -> np.ndarray:
        return self._x0.copy()

    def unpack(self, xc):
        n = self.n
        q_m, v_m = xc[:n], xc[n:2 * n]
        m = xc[2 * n:2 * n + 3 * n * n].reshape(3, n, n)
        return q_m, v_m, m[0], m[1], m[2], xc[2 * n + 3 * n * n:]

    def gain_norm(self, xc) -> float:
        """The largest Frobenius norm of the integral gains (bounded in a stable run)."""
        _, _, m0, m1, m2, m3 = self.unpack(xc)
        return max(np.linalg.norm(m0), np.linalg.norm(m1), np.linalg.norm(m2),
                   np.linalg.norm(m3))

    def rates(self, t, xc, q, qdot):
        n, (f0, f1, f2, f3), (g0, g1, g2, g3) = self.n, self.gains.f, self.gains.g
        r = self.command(t)[0]
        q_m, v_m, m0, m1, m2, m3 = self.unpack(xc)
        e = np.concatenate([q_m - q, v_m - qdot])
        z = self.p_lyap[n:] @ e
        k_p = m0 + g0 * np.outer(z, q)
        k_v = m1 + g1 * np.outer(z, qdot)
        k_r = m2 + g2 * np.outer(z, r)
        p_c = m3 + g3 * z
        torque = k_p @ q + k_v @ qdot + k_r @ r + p_c
        a_m = -self.a_m0 @ q_m - self.a_m1 @ v_m + self.b_m1 @ r
        rates = np.concatenate([v_m, a_m, (f0 * np.outer(z, q)).ravel(),
                                (f1 * np.outer(z, qdot)).ravel(), (f2 * np.outer(z, r)).ravel(),
                                f3 * z])
        return torque, rates
