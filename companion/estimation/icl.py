"""Integral concurrent learning of one linear regression ``b = y θ`` (seed 000).

Each control interval contributes the increments of both sides (``y_incr``, ``b_incr``: the
integrals over the interval); they pass through one first-order low-pass filter
(``HistoryConfig.regressor_filter_s``) and are summed into a window of ``window_s``. A
completed window is offered to the :class:`~companion.estimation.history.HistoryStack` (by
the controller, between compiled calls: :func:`advance_window` reports it). The
ICL term of an update law is then ``Σ yⱼᵀ(bⱼ − yⱼθ̂) = s_yb − S θ̂``.

Filtering every term of a linear identity with the same linear time-invariant filter keeps it
exact (``Σ F(b_incr) = Σ F(y_incr) θ``), while differenced sensor noise, which is mostly high
frequency, loses most of its variance: with 4 ms samples and 0.1 s the variance of the noise
in a window's ΔΩ drops about 25-fold, and with it the errors-in-variables bias of the
estimate.
"""

from __future__ import annotations

import numpy as np
from numba import njit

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


@njit(cache=True)
def advance_window(x, out, o_filtered, o_window, n, x_known, o_closed, increments, dt,
                   filter_s, window_s, record, known):
    """One interval into the window of a controller's state vector ``x`` (filter at
    ``o_filtered``, window at ``o_window``: ``n`` sums and the elapsed time; known time at
    ``x_known``), in place: :func:`accumulate`, then a window that has lasted ``window_s``
    closes, copied to ``out[o_closed:]`` and restarted. ``known`` false: the interval's data
    is not known (it passes as zero increments, and counts toward the window's time but not
    its known time). Returns whether the closed window goes to the stack: ``record`` and
    known for at least MIN_KNOWN_FRACTION of it."""
    filtered, window = accumulate(x[o_filtered:o_filtered + n], x[o_window:o_window + n + 1],
                                  increments, dt, filter_s)
    known_s = x[x_known] + dt if known else x[x_known]
    offer = False
    if window[n] >= window_s - 1e-9:
        offer = record and known_s >= MIN_KNOWN_FRACTION * window[n]
        out[o_closed:o_closed + n + 1] = window
        window[:] = 0.0
        known_s = 0.0
    x[o_filtered:o_filtered + n] = filtered
    x[o_window:o_window + n + 1] = window
    x[x_known] = known_s
    return offer
