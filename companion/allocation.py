"""Control allocation: collective thrust and body moment to rotor thrusts, and back.

``[f, Mx, My, Mz] = B T`` (see :meth:`companion.types.Airframe.allocation_matrix`). The
inverse uses the Moore-Penrose pseudo-inverse (exact for quads, least-norm for hexas).

Saturation is resolved by priority, as multirotor firmware does: the collective thrust is
first limited to what the rotors can give, then the roll/pitch moment is scaled down until
every rotor fits, and the yaw moment gets only the headroom left, because losing yaw for a
moment is harmless while losing roll/pitch is not. The emulated firmware and the estimators
that rebuild the applied moment from motor outputs use the same mixer.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from companion.types import Airframe


@njit(cache=True)
def _largest_scale(base, extra, t_min, t_max):
    """Largest λ in [0, 1] with ``t_min <= base + λ extra <= t_max`` element-wise."""
    lam = 1.0
    for i in range(base.shape[0]):
        e = extra[i]
        if e > 1e-12:
            lam = min(lam, (t_max - base[i]) / e)
        elif e < -1e-12:
            lam = min(lam, (t_min - base[i]) / e)
    return max(0.0, lam)


@njit(cache=True)
def allocate(b_pinv, thrust_n, moment_frd_nm, t_min, t_max):
    """Rotor thrusts (N) for a wrench, saturated with thrust > roll/pitch > yaw priority."""
    # The collective share of each rotor is b_pinv[:, 0] f (all positive); limit f so
    # that every share fits in [t_min, t_max] before any moment is added.
    share = b_pinv[:, 0]
    f = min(max(thrust_n, t_min / share.min()), t_max / share.max())
    collective = share * f
    roll_pitch = b_pinv[:, 1] * moment_frd_nm[0] + b_pinv[:, 2] * moment_frd_nm[1]
    t = collective + _largest_scale(collective, roll_pitch, t_min, t_max) * roll_pitch
    yaw = b_pinv[:, 3] * moment_frd_nm[2]
    t = t + _largest_scale(t, yaw, t_min, t_max) * yaw
    return np.minimum(np.maximum(t, t_min), t_max)


class Mixer:
    """Allocation for one airframe (the controller's belief of it)."""

    def __init__(self, airframe: Airframe) -> None:
        self.airframe = airframe
        self.b = airframe.allocation_matrix()
        self.b_pinv = np.linalg.pinv(self.b)
        self.t_min = airframe.motor.thrust_min_n
        self.t_max = airframe.motor.thrust_max_n

    def rotor_thrusts(self, thrust_n: float, moment_frd_nm: np.ndarray) -> np.ndarray:
        return allocate(self.b_pinv, float(thrust_n), np.asarray(moment_frd_nm, dtype=float),
                        self.t_min, self.t_max)

    def motor_commands(self, thrust_n: float, moment_frd_nm: np.ndarray) -> np.ndarray:
        """Normalised motor commands in [0, 1], through the airframe's thrust curve."""
        return self.airframe.motor.command_for_thrust(self.rotor_thrusts(thrust_n, moment_frd_nm))

    def wrench(self, rotor_thrusts_n: np.ndarray) -> tuple[float, np.ndarray]:
        """``(f, M)`` that rotor thrusts produce: the inverse map, for moment reconstruction."""
        w = self.b @ np.asarray(rotor_thrusts_n, dtype=float)
        return float(w[0]), w[1:].copy()
