"""Velocity from positions only: the nonlinear observer of seed 002 (Pagilla & Tomizuka 2001).

With the tracking error ``e = x - x_d`` and its bounded version

    e_c = A_c(e) e,   A_c = diag(lambda_c / (1 + |e_i| / s))                     (seed eq. 2)

the observer is

    x1_hat' = -eta1 (x1_hat - x) + x2_hat                                        (eq. 5)
    x2_hat  = x_d' - eta2 (x1_hat - x) + e_c                                     (eq. 6)

so it needs the measured position, the desired velocity and nothing else. ``|e_c,i| <
lambda_c s``: a large error (a start away from the trajectory) cannot drive the estimate
without bound, which is what makes the closed loop semi-globally stable (seed sec. 4).

Departures: the seed's saturation scale ``s`` is 1 in the joint's unit (rad); it is a
parameter here (``saturation``, default 1) so that the same law serves metres. The
observer is integrated with forward Euler at the sample period (what the seed's 4 ms DSP
loop does); Euler is stable for ``(eta1 + eta2) dt < 2`` and :meth:`VelocityObserver.step`
splits a longer step so that ``(eta1 + eta2) dt <= MAX_EULER_GAIN``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

MAX_EULER_GAIN = 0.5  # (eta1 + eta2) dt per Euler step: well inside the stability limit 2


@dataclass(frozen=True)
class ObserverGains:
    """Seed 002's observer gains. ``eta1``, ``eta2`` in 1/s; ``lambda_c`` in 1/s (the slope
    of ``e_c`` at zero error); ``saturation`` in the position's unit."""

    eta1: float
    eta2: float
    lambda_c: float
    saturation: float = 1.0

    def __post_init__(self) -> None:
        for name in ("eta1", "eta2", "lambda_c", "saturation"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"observer gain {name} = {value}: expected a positive number")


def bounded_error(e: np.ndarray, lambda_c: float, saturation: float = 1.0) -> np.ndarray:
    """``e_c = lambda_c e / (1 + |e| / saturation)`` elementwise (seed 002 eq. 2)."""
    return lambda_c * e / (1.0 + np.abs(e) / saturation)


def velocity_estimate(x1_hat: np.ndarray, x1: np.ndarray, v_desired: np.ndarray,
                      e_c: np.ndarray, eta2: float) -> np.ndarray:
    """``x2_hat = x_d' - eta2 (x1_hat - x1) + e_c`` (eq. 6)."""
    return v_desired - eta2 * (x1_hat - x1) + e_c


class VelocityObserver:
    """Seed 002's observer as a stateful estimator: :meth:`step` takes the measured position,
    the desired position and velocity at one sample and returns the velocity estimate there;
    it then propagates ``x1_hat`` to the next sample."""

    def __init__(self, gains: ObserverGains, x1_hat0: np.ndarray) -> None:
        self.gains = gains
        self.x1_hat = np.array(x1_hat0, dtype=float)

    def step(self, x1: np.ndarray, x_desired: np.ndarray, v_desired: np.ndarray,
             dt: float) -> np.ndarray:
        g = self.gains
        e_c = bounded_error(np.asarray(x1) - x_desired, g.lambda_c, g.saturation)
        x2_hat = velocity_estimate(self.x1_hat, x1, v_desired, e_c, g.eta2)
        n = max(1, math.ceil((g.eta1 + g.eta2) * dt / MAX_EULER_GAIN))
        h = dt / n
        for _ in range(n):  # inputs held over the sample; x1_hat and x2_hat move together
            rate = -g.eta1 * (self.x1_hat - x1) + velocity_estimate(self.x1_hat, x1, v_desired,
                                                                     e_c, g.eta2)
            self.x1_hat = self.x1_hat + h * rate
        return x2_hat
