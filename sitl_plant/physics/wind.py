"""Dryden turbulence: gust velocities added to the mean wind.

Model and parameters from MIL-F-8785C (section 3.7.3.3) / MIL-HDBK-1797, low altitude
(h < 1000 ft), with h in feet:

    σ_w = 0.1 W20,  σ_u = σ_v = σ_w / (0.177 + 0.000823 h)^0.4
    L_w = h,        L_u = L_v = h / (0.177 + 0.000823 h)^1.2

    H_u(s) = σ_u √(2 L_u/(π V)) · 1/(1 + (L_u/V) s)
    H_v(s) = σ_v √(L_v/(π V)) · (1 + √3 (L_v/V) s)/(1 + (L_v/V) s)²    (same form for w)

W20 is the wind speed at 20 ft: 15 kt (light), 30 kt (moderate), 45 kt (severe). u is along
the mean wind, v across it, w vertical. A hovering multirotor has no airspeed to advect the
frozen turbulence past it, so V is the mean wind speed, at least 1 m/s (a documented
departure: the standard assumes an aircraft in forward flight).

Each filter is discretised (zero-order hold on the white-noise input, scipy's
``cont2discrete``) at the rate it is stepped. The spectra above are one-sided in rad/s
(σ² = ∫₀^∞ Φ(ω) dω), so the driving white noise has two-sided intensity π: samples of
variance π/dt.
"""

from __future__ import annotations

import math

import numpy as np

FT_PER_M = 1.0 / 0.3048
W20_KNOTS = {"light": 15.0, "moderate": 30.0, "severe": 45.0}
KNOT_M_S = 0.514444


def dryden_parameters(w20_m_s: float, altitude_m: float) -> tuple[np.ndarray, np.ndarray]:
    """``(σ_u, σ_v, σ_w)`` in m/s and ``(L_u, L_v, L_w)`` in m at ``altitude_m``."""
    h_ft = max(altitude_m * FT_PER_M, 10.0)  # the model is undefined at the ground
    sigma_w = 0.1 * w20_m_s
    denom = 0.177 + 0.000823 * h_ft
    sigma_uv = sigma_w / denom**0.4
    l_uv_ft = h_ft / denom**1.2
    sigmas = np.array([sigma_uv, sigma_uv, sigma_w])
    lengths = np.array([l_uv_ft, l_uv_ft, h_ft]) / FT_PER_M
    return sigmas, lengths


class DrydenGusts:
    """Gust velocity (NED, m/s) stepped at a fixed ``dt_s``, reproducible for a seed."""

    def __init__(self, w20_m_s: float, altitude_m: float, mean_wind_ned_m_s, dt_s: float,
                 rng: np.random.Generator) -> None:
        self.sigmas, self.lengths = dryden_parameters(w20_m_s, altitude_m)
        mean = np.asarray(mean_wind_ned_m_s, dtype=float)
        speed = max(float(np.hypot(mean[0], mean[1])), 1.0)
        heading = math.atan2(mean[1], mean[0]) if np.hypot(mean[0], mean[1]) > 0 else 0.0
        c, s = math.cos(heading), math.sin(heading)
        # Columns: along-wind u, cross-wind v (to the right), vertical w (down) in NED.
        self.axes_ned = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        self.rng = rng
        self.dt_s = dt_s
        self.noise_std = math.sqrt(math.pi / dt_s)
        # Imported here: scipy.signal costs every served vehicle 0.6 s at start, and most fly
        # no gusts.
        from scipy.signal import cont2discrete, tf2ss

        self._filters = []
        for axis in range(3):
            sigma, length = self.sigmas[axis], self.lengths[axis]
            t = length / speed
            if axis == 0:
                gain = sigma * math.sqrt(2.0 * length / (math.pi * speed))
                num, den = [gain], [t, 1.0]
            else:
                gain = sigma * math.sqrt(length / (math.pi * speed))
                num, den = [gain * math.sqrt(3.0) * t, gain], [t * t, 2.0 * t, 1.0]
            a, b, c_out, d, _ = cont2discrete(tf2ss(num, den), dt_s, method="zoh")
            self._filters.append((a, b[:, 0], c_out[0], float(d[0, 0]), np.zeros(a.shape[0])))

    def step(self) -> np.ndarray:
        """Advance one ``dt_s`` and return the gust velocity in NED."""
        gust_uvw = np.empty(3)
        noise = self.rng.standard_normal(3) * self.noise_std
        for axis, (a, b, c, d, x) in enumerate(self._filters):
            gust_uvw[axis] = c @ x + d * noise[axis]
            x[:] = a @ x + b * noise[axis]
        return self.axes_ned @ gust_uvw


def w20_from_config(value) -> float:
    """W20 in m/s from a named intensity or a number (m/s)."""
    if isinstance(value, str):
        return W20_KNOTS[value] * KNOT_M_S
    return float(value)
