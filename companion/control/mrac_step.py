"""One update of the MRAC controller (:mod:`companion.control.mrac`) as one compiled call.

As for the ICL controller (:mod:`companion.control.icl_step`): the controller's memory is
one float vector (layout below) and the mass's history stack, and one call runs the
position loop, the applied wrench, the attitude loop (:func:`~companion.control.mrac.
attitude_step`), the mass's window and its update law, the kernels' own arithmetic in the
order the composed version ran it. A window that closes and is recorded stops the call
before the mass law (``out[OUT_STAGE]``): the controller offers it to the stack and calls
:func:`mrac_mass_law`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from companion.control.base import DT_MAX_S, DT_MIN_S
from companion.control.layout import declare, finite_flag
from companion.control.mrac_kernels import attitude_step, inertia_from_lambda, mrac_front
from companion.estimation.force_observer import force_after, transient_force
from companion.estimation.icl import advance_window
from companion.estimation.mass import mass_law, translational_increments

N_MASS = 6  # y_m (3) and F (3)

# -- the state vector (companion.control.layout) ------------------------------------------
STATE = (
    ("STARTED", 1),  # 1 once the attitude loop has its first command
    ("T_PREV", 1),  # NaN before the first sample
    ("MASS", 1),
    ("KNOWN_S", 1),  # of the mass window's elapsed time, how much had known data
    ("Q_C", 4),  # the command filter's attitude
    ("OMEGA_C", 3),  # its rate (command frame)
    ("OMEGA_M", 3),  # the reference model's rate
    ("THETA", 9),  # Θ̂ (row-major)
    ("LAMBDA", 9),  # Λ̂
    ("TAU_D", 3),  # τ̂_d
    ("LAST_TAU", 3),  # the moment commanded at the previous sample
    ("V_PREV", 3),
    ("B3_PREV", 3),  # R e3 at the previous sample
    ("INERTIA", 3),  # the inertia diagonal Λ̂ implies (the belief's until the loop starts)
    ("FORCE_OBSERVED", 3),  # the force the model leaves out (force_observer), NED, N
)
# X_FIXED: then rotor speeds (n), the mass window's filter (N_MASS) and window (N_MASS + 1).
declare(globals(), "X_", STATE, "FIXED")


def state_size(rotors: int) -> int:
    return X_FIXED + rotors + 2 * N_MASS + 1


# -- the outputs ----------------------------------------------------------------------------
OUTPUTS = (
    ("THRUST", 1),
    ("MOMENT", 3),
    ("Q_SP", 4),  # the reference attitude
    ("FINITE", 1),
    ("STAGE", 1),  # a window closed, the mass law waits for the stack (closed window below)
    ("GRADIENT", 1),
    ("Y_M", 3), ("E_X", 3), ("E_V", 3),  # what the mass law reads
    ("ESTIMATES", 9),  # Controller.estimate_vector
    ("CLOSED", N_MASS + 1),  # the closed window
)
declare(globals(), "OUT_", OUTPUTS)

# -- the constants (MracController._prm) ------------------------------------------------------
CONSTANTS = (
    ("K_P", 1), ("K_D", 1), ("G", 1), ("TAN_TILT", 1),
    ("K_F", 1), ("W_MIN", 1), ("W_MAX", 1), ("TAU", 1),  # the belief's rotors
    ("ADAPT_FROM", 1),
    ("FILTER_S", 1), ("WINDOW_S", 1), ("RECORD", 1),
    ("GAMMA_M", 1), ("C1", 1), ("MASS_LO", 1), ("MASS_HI", 1),  # (the ICL gain: m_gain)
    ("FORCE_RATE", 1),  # the force observer's bandwidth (1/s; 0: no observer)
    ("FORCE_BOUNDS", 2),  # its compensation's dead zone and bound, of the estimated weight
)
declare(globals(), "P_", CONSTANTS)

_NO_FIT = np.zeros(0)
_NO_FORCE = np.zeros(3)
_NO_FIT_2D = np.zeros((0, 1))


@njit(cache=True)
def mrac_step(x, t, p, v, q, omega, flat, yaw, outputs, have_outputs, landed, prm, b_alloc,
              att_prm, j_d, j_d_inv, theta_d, s_yy, s_yb, m_gain):
    """The new state vector and the outputs of one update (the steps of
    :meth:`companion.control.mrac.MracController.update`)."""
    rotors = b_alloc.shape[1]
    o_speeds = X_FIXED
    o_filtered = o_speeds + rotors
    o_window = o_filtered + N_MASS
    new = x.copy()
    out = np.zeros(OUT_SIZE)
    dt = t - x[X_T_PREV]  # NaN on the first sample
    interval_ok = DT_MIN_S <= dt <= DT_MAX_S
    d_hat = x[X_FORCE_OBSERVED:X_FORCE_OBSERVED + 3]
    weight = x[X_MASS] * prm[P_G]
    f_transient = (transient_force(d_hat, _NO_FORCE, prm[P_FORCE_BOUNDS] * weight,
                                   prm[P_FORCE_BOUNDS + 1] * weight)
                   if prm[P_FORCE_RATE] > 0.0 else _NO_FORCE)
    (thrust, q_r, b3, y_m, e_x, e_v, limited, speeds, f_applied, m_applied,
     saturated) = mrac_front(p, v, q, flat, yaw, x[X_MASS], prm[P_K_P], prm[P_K_D], prm[P_G],
                             prm[P_TAN_TILT], f_transient, x[o_speeds:o_speeds + rotors],
                             outputs, dt, interval_ok and have_outputs, prm[P_K_F],
                             prm[P_W_MIN], prm[P_W_MAX], prm[P_TAU], b_alloc)
    new[o_speeds:o_speeds + rotors] = speeds
    adapting = interval_ok and not landed
    new[X_FORCE_OBSERVED:X_FORCE_OBSERVED + 3] = force_after(
        d_hat, prm[P_FORCE_RATE], landed, interval_ok, dt, x[X_MASS], prm[P_G],
        x[X_V_PREV:X_V_PREV + 3], v, x[X_B3_PREV:X_B3_PREV + 3], b3, f_applied)

    # The attitude loop (started on the first sample from the reference attitude).
    if x[X_STARTED] == 0.0:
        new[X_STARTED] = 1.0
        new[X_Q_C:X_Q_C + 4] = q_r
        new[X_OMEGA_C:X_OMEGA_C + 3] = 0.0
        new[X_OMEGA_M:X_OMEGA_M + 3] = omega
        new[X_THETA:X_THETA + 9] = theta_d.ravel()
        new[X_LAMBDA:X_LAMBDA + 9] = j_d_inv.ravel()
        new[X_TAU_D:X_TAU_D + 3] = 0.0
        new[X_LAST_TAU:X_LAST_TAU + 3] = 0.0
    last_tau = new[X_LAST_TAU:X_LAST_TAU + 3].copy()
    applied = last_tau if m_applied.shape[0] == 0 else m_applied
    q_c, omega_c, omega_m, theta, lam, tau_d, tau_c = attitude_step(
        new[X_Q_C:X_Q_C + 4].copy(), new[X_OMEGA_C:X_OMEGA_C + 3].copy(),
        new[X_OMEGA_M:X_OMEGA_M + 3].copy(), new[X_THETA:X_THETA + 9].copy().reshape(3, 3),
        new[X_LAMBDA:X_LAMBDA + 9].copy().reshape(3, 3), new[X_TAU_D:X_TAU_D + 3].copy(),
        last_tau, dt if interval_ok else 0.0, q, omega, q_r, applied, t >= prm[P_ADAPT_FROM],
        adapting, saturated, att_prm, j_d, j_d_inv, theta_d)
    new[X_Q_C:X_Q_C + 4] = q_c
    new[X_OMEGA_C:X_OMEGA_C + 3] = omega_c
    new[X_OMEGA_M:X_OMEGA_M + 3] = omega_m
    new[X_THETA:X_THETA + 9] = theta.ravel()
    new[X_LAMBDA:X_LAMBDA + 9] = lam.ravel()
    new[X_TAU_D:X_TAU_D + 3] = tau_d
    new[X_LAST_TAU:X_LAST_TAU + 3] = tau_c
    new[X_INERTIA:X_INERTIA + 3] = inertia_from_lambda(lam)

    out[OUT_THRUST] = thrust
    out[OUT_MOMENT:OUT_MOMENT + 3] = tau_c
    out[OUT_Q_SP:OUT_Q_SP + 4] = q_r
    out[OUT_FINITE] = finite_flag(out, OUT_THRUST, OUT_Q_SP + 4)
    out[OUT_GRADIENT] = 0.0 if (saturated or limited) else 1.0
    out[OUT_Y_M:OUT_Y_M + 3] = y_m
    out[OUT_E_X:OUT_E_X + 3] = e_x
    out[OUT_E_V:OUT_E_V + 3] = e_v
    new[X_T_PREV] = t

    # The mass's window and law (from adapt_from_s on), or the window dropped.
    v_prev = x[X_V_PREV:X_V_PREV + 3].copy()
    b3_prev = x[X_B3_PREV:X_B3_PREV + 3].copy()
    new[X_V_PREV:X_V_PREV + 3] = v
    new[X_B3_PREV:X_B3_PREV + 3] = b3
    if not (adapting and t >= prm[P_ADAPT_FROM]):
        new[o_filtered:o_window + N_MASS + 1] = 0.0
        new[X_KNOWN_S] = 0.0
        _estimate_vector(new, out)
        return new, out
    increments = translational_increments(dt, prm[P_G], v_prev, v, b3_prev, b3, f_applied)
    offer = advance_window(new, out, o_filtered, o_window, N_MASS, X_KNOWN_S, OUT_CLOSED,
                           increments, dt, prm[P_FILTER_S], prm[P_WINDOW_S],
                           prm[P_RECORD] != 0.0, True)
    if offer:
        out[OUT_STAGE] = 1.0
        return new, out
    mrac_mass_law(new, out, dt, prm, s_yy, s_yb, m_gain)
    return new, out


@njit(cache=True)
def mrac_mass_law(new, out, dt, prm, s_yy, s_yb, m_gain):
    """Seed 000's mass law (no disturbance model) on the stack as it is after this step's
    offer, in place in ``new``; ``m_gain`` its ICL gain for that stack
    (:class:`~companion.control.mrac.MracController`)."""
    mass, _ = mass_law(new[X_MASS], dt, s_yy, s_yb, _NO_FIT, _NO_FIT_2D, False, 0.0, 0.0,
                       m_gain, prm[P_GAMMA_M], out[OUT_GRADIENT] != 0.0,
                       out[OUT_Y_M:OUT_Y_M + 3], out[OUT_E_V:OUT_E_V + 3],
                       out[OUT_E_X:OUT_E_X + 3], prm[P_C1], prm[P_MASS_LO], prm[P_MASS_HI])
    new[X_MASS] = mass
    _estimate_vector(new, out)


@njit(cache=True)
def _estimate_vector(new, out):
    """``out[OUT_ESTIMATES:]``: mass and inertia diagonal, the rest NaN
    (``companion.control.base.ESTIMATE_VECTOR``)."""
    e = OUT_ESTIMATES
    out[e:e + 9] = math.nan
    out[e] = new[X_MASS]
    out[e + 1:e + 4] = new[X_INERTIA:X_INERTIA + 3]
