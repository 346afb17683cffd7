"""The passivity-based comparison law of seed 002 (its eq. 29, after Slotine and Li).

    tau = M(x1) x2r' + C(x1, x2) x2r + F_v (x2r - x2)
    x2r' = x2_d' - K_d (x2 - x2_d) - K_p (x1 - x1_d),  so  x2r = x2_d - K_d e1 - K_p int e1

with the arm's parameters known exactly and the velocity ``x2`` from a first-order (one-step)
finite difference of the measured angles, as in the seed's experiments. ``K_d``, ``K_p`` (1/s,
1/s²) and ``F_v`` (N m s/rad) are not in the seed ("tuned for the lowest error"); the defaults
are tuned for its arm and trajectory (docs/results/seed002.md).

Discrete choices: the integral of ``e1`` by the trapezoidal rule; the first sample's velocity
is the desired one (no earlier angle to difference).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robot_arm.control import two_link
from robot_arm.control.trajectories import Reference as JointReference


@dataclass(frozen=True)
class PassivityGains:
    k_p: tuple[float, float] = (400.0, 400.0)
    k_d: tuple[float, float] = (40.0, 40.0)
    f_v: tuple[float, float] = (200.0, 15.0)


class PassivityBased:
    """Seed 002's comparison controller, sampled every ``sample_s``."""

    def __init__(self, gains: PassivityGains, theta, reference: JointReference,
                 sample_s: float) -> None:
        self.theta = np.array(theta, dtype=float)
        self.reference = reference
        self.sample_s = sample_s
        self._k_p, self._k_d, self._f_v = (np.array(gains.k_p), np.array(gains.k_d),
                                           np.array(gains.f_v))
        self._q_prev: np.ndarray | None = None
        self._e1_prev = np.zeros(2)
        self._int_e1 = np.zeros(2)
        self.velocity_hat = np.zeros(2)  # the finite difference (reported)

    def update(self, t: float, q: np.ndarray) -> np.ndarray:
        q_d, v_d, a_d, _ = self.reference(t)
        e1 = q - q_d
        if self._q_prev is None:
            v = v_d.copy()
        else:
            v = (q - self._q_prev) / self.sample_s
            self._int_e1 += 0.5 * self.sample_s * (e1 + self._e1_prev)
        self._q_prev, self._e1_prev = q.copy(), e1
        self.velocity_hat = v
        x2r = v_d - self._k_d * e1 - self._k_p * self._int_e1
        x2r_dot = a_d - self._k_d * (v - v_d) - self._k_p * e1
        return (two_link.mass_matrix(q, self.theta) @ x2r_dot
                + two_link.coriolis(q, v, self.theta) @ x2r + self._f_v * (x2r - v))
