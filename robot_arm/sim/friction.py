"""Joint friction shared by the simulated arms: Coulomb, regularized, plus viscous.

``tau_f = -F_c tanh(q' / W_STICK) - F_v q'``. A sign function would make RK4 chatter at every
velocity reversal; tanh with a small width is the usual smooth stand-in (it lets the joint creep
at under W_STICK instead of sticking, which is below anything the seeds' tests resolve).
"""

from __future__ import annotations

import math

from numba import njit

W_STICK_RAD_S = 1e-3  # 0.5 % of seed 002's 0.2 rad/s error bound; stable for RK4 at 0.1 ms


@njit(cache=True)
def friction(qdot: float, coulomb: float, viscous: float) -> float:
    return -coulomb * math.tanh(qdot / W_STICK_RAD_S) - viscous * qdot
