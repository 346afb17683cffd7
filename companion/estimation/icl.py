"""Integral concurrent learning of one linear regression ``b = y θ`` (seed 000).

Each control interval contributes the increments of both sides (``y_incr``, ``b_incr``: the
integrals over the interval); they pass through one first-order low-pass filter
(``HistoryConfig.regressor_filter_s``) and are summed into a window of ``window_s``. A
completed window is offered to the :class:`~companion.estimation.history.HistoryStack`. The
ICL term of an update law is then ``Σ yⱼᵀ(bⱼ − yⱼθ̂) = s_yb − S θ̂``.

Filtering every term of a linear identity with the same linear time-invariant filter keeps it
exact (``Σ F(b_incr) = Σ F(y_incr) θ``), while differenced sensor noise, which is mostly high
frequency, loses most of its variance: with 4 ms samples and 0.1 s the variance of the noise
in a window's ΔΩ drops about 25-fold, and with it the errors-in-variables bias of the
estimate.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numba import njit

from companion.estimation.history import HistoryConfig, HistoryStack

MIN_KNOWN_FRACTION = 0.5


@njit(cache=True)
def accumulate(filtered, window, increments, dt, filter_s):
    """The filter's and the window's new state after one interval's ``increments``: one
    compiled call, since every control step makes two (mass and inertia)."""
    alpha = dt / (filter_s + dt)
    n = filtered.shape[0]
    new_filtered = np.empty(n)
    new_window = np.empty(n + 1)
    for i in range(n):
        new_filtered[i] = filtered[i] + alpha * (increments[i] - filtered[i])
        new_window[i] = window[i] + new_filtered[i]
    new_window[n] = window[n] + dt
    return new_filtered, new_window


@dataclass(frozen=True)
class RegressionWindow:
    """The window being integrated, the filter's state and the stack of one regression."""

    k: int
    p: int
    window: np.ndarray  # y (k·p, row-major), b (k), elapsed time (s)
    filtered: np.ndarray  # filtered increments of y and b
    stack: HistoryStack
    known_s: float = 0.0  # of the window's elapsed time, how much had known data

    @classmethod
    def empty(cls, config: HistoryConfig, k: int, p: int) -> "RegressionWindow":
        n = k * p + k
        return cls(k, p, np.zeros(n + 1), np.zeros(n), HistoryStack.empty(config, k, p))

    def restarted_window(self) -> "RegressionWindow":
        """Drop the window in progress (a gap or ground contact breaks its integrals)."""
        return RegressionWindow(self.k, self.p, np.zeros_like(self.window),
                                np.zeros_like(self.filtered), self.stack)

    def advance(self, increments: np.ndarray | None, dt: float, t_s: float,
                config: HistoryConfig, record: bool = True, detect_change: bool = False
                ) -> tuple["RegressionWindow", bool]:
        """Add one interval's increments ``[y (k·p), b (k)]`` (None: the interval's data is
        not known, it contributes nothing); ``record`` offers completed windows to the
        stack. Returns the new state and whether the stack saw a change."""
        known_s = self.known_s
        if increments is None:
            increments = np.zeros(self.filtered.shape[0])
        else:
            known_s += dt
        filtered, window = accumulate(self.filtered, self.window, increments, dt,
                                      config.regressor_filter_s)
        stack, changed = self.stack, False
        if window[-1] >= config.window_s - 1e-9:
            if record and known_s >= MIN_KNOWN_FRACTION * window[-1]:
                kp = self.k * self.p
                stack, changed = stack.offer(window[:kp].reshape(self.k, self.p),
                                             window[kp:-1].copy(), t_s, config, detect_change)
            window, known_s = np.zeros_like(window), 0.0
        return RegressionWindow(self.k, self.p, window, filtered, stack, known_s), changed

    def with_stack(self, stack: HistoryStack) -> "RegressionWindow":
        return replace(self, stack=stack)
