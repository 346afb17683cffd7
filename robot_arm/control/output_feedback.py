"""Adaptive output feedback of a robot arm: seed 002 (Pagilla & Tomizuka, Automatica 2001).

Positions only. With ``e1 = x1 - x1_d``, ``e_c = A_c(e1) e1`` and the observer of
:mod:`companion.estimation.velocity_observer` (``e1_hat = x1_hat - x1``):

    tau = Y_d(x1_d, x2_d, x2_d') theta_hat - K_d (e_v + e2_hat) - K_p e1               (eq. 3)
        with e_v + e2_hat = x2_hat - x2_d + e_c = 2 e_c - eta2 e1_hat  (no velocity needed)
    theta_hat(t) = theta_hat(0) - Gamma { Y_d' e_r(t) - Y_d(0)' e_r(0)
                                           - int_0^t (dY_d/dt)' e_r dw }              (eq. 4)
    e_r = e1 - e1_hat + int_0^t e_c dw - eta1 int_0^t e1_hat dw

Signs as the seed's: ``theta_tilde = theta_hat - theta`` (the reverse of seed 000).

Departures from the seed:
- eq. (4) prints ``Y_d'`` inside the integral; the integration by parts of
  ``theta_hat' = -Gamma Y_d' (e_v - e2_hat)`` (with ``e_r' = e_v - e2_hat``) needs its time
  derivative ``dY_d/dt`` (:func:`robot_arm.control.two_link.regressor_rate`).
- the printed law jumps by ``-Gamma Y_d(0)' e_r(0)`` at t = 0; the ``Y_d(0)' e_r(0)`` term
  removes it (zero for a trajectory starting at rest).
- discrete time, at the sample period T (the seed's DSP ran at 4 ms): the integrals by the
  trapezoidal rule, the observer by forward Euler (stable for ``(eta1 + eta2) T < 2``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robot_arm.control import two_link
from robot_arm.control.trajectories import Reference as JointReference
from companion.estimation.velocity_observer import ObserverGains, VelocityObserver, bounded_error


@dataclass(frozen=True)
class OutputFeedbackGains:
    """Seed 002 gives none (seed-notes: [U]); these are tuned for its arm and trajectory
    (docs/results/seed002.md). ``k_p`` in N m/rad, ``k_d`` in N m s/rad, ``gamma`` per
    parameter."""

    k_p: tuple[float, float] = (1500.0, 100.0)
    k_d: tuple[float, float] = (250.0, 15.0)
    # eta2 T = 0.3 at 4 ms: with seed-notes' (50, 150) (eta2 T = 0.6) the sampled loop settles
    # on estimates 2.8x the truth (at 1 ms it converges); (25, 75) converges within 3 %.
    observer: ObserverGains = ObserverGains(eta1=25.0, eta2=75.0, lambda_c=5.0)
    gamma: tuple[float, float, float] = (5.0, 0.5, 0.5)


class AdaptiveOutputFeedback:
    """Seed 002's controller for the two-link arm, sampled: :meth:`update` takes the measured
    joint angles at time ``t`` (every ``sample_s``) and returns the joint torques (N m)."""

    def __init__(self, gains: OutputFeedbackGains, theta_hat0, reference: JointReference,
                 sample_s: float) -> None:
        self.gains = gains
        self.reference = reference
        self.sample_s = sample_s
        self.theta_hat0 = np.array(theta_hat0, dtype=float)
        self.theta_hat = self.theta_hat0.copy()
        q_d0 = reference(0.0)[0]
        self.observer = VelocityObserver(gains.observer, q_d0)
        self.velocity_hat = np.zeros(2)  # x2_hat at the last sample (reported, not used)
        self._k_p, self._k_d = np.array(gains.k_p), np.array(gains.k_d)
        self._gamma = np.array(gains.gamma)
        self._int_ec = np.zeros(2)
        self._int_e1_hat = np.zeros(2)
        self._int_ydot_er = np.zeros(3)
        self._last: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None  # e_c, e1_hat, Y'e_r
        self._y0_er0: np.ndarray | None = None

    def update(self, t: float, q: np.ndarray) -> np.ndarray:
        g, T = self.gains, self.sample_s
        q_d, v_d, a_d, j_d = self.reference(t)
        e1 = q - q_d
        e_c = bounded_error(e1, g.observer.lambda_c, g.observer.saturation)
        e1_hat = self.observer.x1_hat - q
        if self._last is not None:  # trapezoidal integrals from the previous sample
            ec_prev, e1h_prev, _ = self._last
            self._int_ec += 0.5 * T * (e_c + ec_prev)
            self._int_e1_hat += 0.5 * T * (e1_hat + e1h_prev)
        e_r = e1 - e1_hat + self._int_ec - g.observer.eta1 * self._int_e1_hat
        y_d = two_link.regressor(q_d, v_d, a_d)
        ydot_er = two_link.regressor_rate(q_d, v_d, a_d, j_d).T @ e_r
        if self._last is None:
            self._y0_er0 = y_d.T @ e_r
        else:
            self._int_ydot_er += 0.5 * T * (ydot_er + self._last[2])
        self._last = (e_c, e1_hat, ydot_er)
        self.theta_hat = self.theta_hat0 - self._gamma * (y_d.T @ e_r - self._y0_er0
                                                          - self._int_ydot_er)
        damping = 2.0 * e_c - g.observer.eta2 * e1_hat  # e_v + e2_hat
        tau = y_d @ self.theta_hat - self._k_d * damping - self._k_p * e1
        self.velocity_hat = self.observer.step(q, q_d, v_d, T)
        return tau
