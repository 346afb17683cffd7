"""Mass by integral concurrent learning: seed 000's translational update law, on its own.

    θ̂̇_m = Γ_m Y_mᵀ (e_v + c₁ e_x) + k_cl,m Γ_m Σ_j y_m,jᵀ (F_j − y_m,j θ̂_m)

with ``Y_m = g e3 − a_d`` and, over each window, ``y_m = g ΔT e3 − Δv`` and
``F = ∫ f R e3 dτ`` (``f R e3 = m (g e3 − v̇)`` in NED). Used by the ICL controller and, for
the adaptive mass of its position loop, by the MRAC controller (seed 003's future work).
Forward Euler at the measured Δt, then projection onto the mass bounds.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from companion.estimation.history import HistoryConfig
from companion.estimation.icl import RegressionWindow


@njit(cache=True)
def translational_increments(dt, g, v_prev, v, b3_prev, b3, f_mean):
    """``[y_m (3), F (3)]`` over one interval: Δv exact, ``f R e3`` trapezoidal in ``R e3``."""
    out = np.empty(6)
    out[0] = -(v[0] - v_prev[0])
    out[1] = -(v[1] - v_prev[1])
    out[2] = g * dt - (v[2] - v_prev[2])
    for i in range(3):
        out[3 + i] = f_mean * 0.5 * (b3_prev[i] + b3[i]) * dt
    return out


@dataclass(frozen=True)
class MassEstimate:
    mass_kg: float
    regression: RegressionWindow
    v_prev_ned_m_s: np.ndarray
    b3_prev: np.ndarray  # R e3 at the previous sample

    @property
    def excitation(self) -> float:
        return self.regression.stack.excitation


class MassICL:
    """The law's gains, bounds and window settings; estimates are :class:`MassEstimate`."""

    def __init__(self, gamma_m: float, c1: float, k_cl_m: float, bounds_kg: tuple[float, float],
                 history: HistoryConfig, g: float) -> None:
        self.gamma_m, self.c1, self.k_cl_m = gamma_m, c1, k_cl_m
        self.lo, self.hi = bounds_kg
        self.history = history
        self.g = g

    def initial(self, mass_kg: float) -> MassEstimate:
        nan3 = np.full(3, np.nan)
        return MassEstimate(min(max(float(mass_kg), self.lo), self.hi),
                            RegressionWindow.empty(self.history, 3, 1), nan3, nan3)

    def hold(self, est: MassEstimate, v: np.ndarray, b3: np.ndarray) -> MassEstimate:
        """No adaptation this sample; the window in progress is dropped."""
        return MassEstimate(est.mass_kg, est.regression.restarted_window(), v.copy(), b3)

    def step(self, est: MassEstimate, dt: float, t_s: float, v: np.ndarray, b3: np.ndarray,
             f_applied: float, y_m: np.ndarray, e_x: np.ndarray, e_v: np.ndarray,
             gradient_on: bool) -> tuple[MassEstimate, bool]:
        """One sample: integrate the window, then one Euler step of the law. Returns the new
        estimate and whether the stack detected a change of vehicle."""
        increments = translational_increments(dt, self.g, est.v_prev_ned_m_s, v, est.b3_prev,
                                              b3, f_applied)
        regression, changed = est.regression.advance(increments, dt, t_s, self.history,
                                                     record=self.k_cl_m > 0.0,
                                                     detect_change=True)
        stack = regression.stack
        rate = self.k_cl_m * self.gamma_m * (stack.s_yb[0] - stack.s_yy[0, 0] * est.mass_kg)
        if gradient_on:
            rate += self.gamma_m * float(y_m @ (e_v + self.c1 * e_x))
        mass = min(max(est.mass_kg + dt * rate, self.lo), self.hi)
        return MassEstimate(mass, regression, v.copy(), b3), changed
