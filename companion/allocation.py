"""Control allocation: collective thrust and body moment to rotor thrusts, and back.

``[f, Mx, My, Mz] = B T`` (see :meth:`companion.types.Airframe.allocation_matrix`). The
inverse uses the Moore-Penrose pseudo-inverse (exact for quads, least-norm for hexas).

Saturation is resolved by priority, as multirotor firmware does: roll/pitch first (the
collective thrust gives way to keep them), then the collective, and the yaw moment gets only
the headroom left, because losing yaw for a moment is harmless while losing roll/pitch is not. The emulated firmware and the estimators
that rebuild the applied moment from motor outputs use the same mixer.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from companion.types import Airframe, thrust_to_command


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
def _shift_window(t, share, t_min, t_max):
    """Interval of collective changes δ (N) with ``t_min <= t + δ share <= t_max``."""
    lo = -np.inf
    hi = np.inf
    for i in range(t.shape[0]):
        lo = max(lo, (t_min - t[i]) / share[i])
        hi = min(hi, (t_max - t[i]) / share[i])
    return lo, hi


@njit(cache=True)
def allocate(b_pinv, thrust_n, moment_frd_nm, t_min, t_max):
    """Rotor thrusts (N) for a wrench, saturated with roll/pitch > thrust > yaw priority.

    Roll and pitch are kept whole if any collective thrust allows it: the collective is
    shifted by the smallest amount that brings every rotor into range (as PX4's "airmode"
    desaturation does), because a multirotor that cannot hold its attitude cannot hold
    anything else. Only when the roll/pitch spread alone exceeds the rotors' range is it
    scaled down (bisection on the scale). Yaw gets the headroom left.
    """
    share = b_pinv[:, 0]  # each rotor's part of 1 N of collective thrust (all positive)
    # The collective on its own is limited to what the rotors can give.
    f = min(max(thrust_n, t_min / share.min()), t_max / share.max())
    collective = share * f
    roll_pitch = b_pinv[:, 1] * moment_frd_nm[0] + b_pinv[:, 2] * moment_frd_nm[1]
    t = collective + roll_pitch
    lo, hi = _shift_window(t, share, t_min, t_max)
    if lo > hi:
        lam_ok, lam_bad = 0.0, 1.0
        for _ in range(30):  # 1e-9 of the requested moment
            lam = 0.5 * (lam_ok + lam_bad)
            lo, hi = _shift_window(collective + lam * roll_pitch, share, t_min, t_max)
            if lo <= hi:
                lam_ok = lam
            else:
                lam_bad = lam
        t = collective + lam_ok * roll_pitch
        lo, hi = _shift_window(t, share, t_min, t_max)
    t = t + min(max(0.0, lo), hi) * share
    yaw = b_pinv[:, 3] * moment_frd_nm[2]
    t = t + _largest_scale(t, yaw, t_min, t_max) * yaw
    return np.minimum(np.maximum(t, t_min), t_max)


def torque_authority(airframe: Airframe) -> np.ndarray:
    """The moment (N m) per body axis that "normalised torque 1" means in torque mode.

    Half the rotors' thrust range on each rotor, through the allocation matrix:
    ``Σ |B_axis| (T_max − T_min)/2``. It depends on the geometry and the rotors only, not on
    the mass, so an autopilot and a companion that believe different masses still agree on
    what a normalised moment is (SET_ACTUATOR_CONTROL_TARGET group 0).
    """
    b = airframe.allocation_matrix()
    half_range = 0.5 * (airframe.motor.thrust_max_n - airframe.motor.thrust_min_n)
    return np.abs(b[1:]).sum(axis=1) * half_range


class Mixer:
    """Allocation for one airframe (the controller's belief of it)."""

    def __init__(self, airframe: Airframe) -> None:
        self.airframe = airframe
        self.b = airframe.allocation_matrix()
        self.b_pinv = np.linalg.pinv(self.b)
        self.t_min = airframe.motor.thrust_min_n
        self.t_max = airframe.motor.thrust_max_n

    def rotor_thrusts(self, thrust_n: float, moment_frd_nm: np.ndarray) -> np.ndarray:
        return allocate(self.b_pinv, thrust_n, moment_frd_nm, self.t_min, self.t_max)

    def motor_commands(self, thrust_n: float, moment_frd_nm: np.ndarray) -> np.ndarray:
        """Normalised motor commands in [0, 1], through the airframe's thrust curve."""
        m = self.airframe.motor
        return thrust_to_command(self.rotor_thrusts(thrust_n, moment_frd_nm), m.k_f_n_s2,
                                 m.speed_min_rad_s, m.speed_max_rad_s)

    def wrench(self, rotor_thrusts_n: np.ndarray) -> tuple[float, np.ndarray]:
        """``(f, M)`` that rotor thrusts produce: the inverse map, for moment reconstruction."""
        w = self.b @ np.asarray(rotor_thrusts_n, dtype=float)
        return float(w[0]), w[1:].copy()
