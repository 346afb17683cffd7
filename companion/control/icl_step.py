"""One update of the ICL controller (:mod:`companion.control.icl`) as one compiled call.

The controller's memory is one float vector (layout below) plus the two history stacks.
Each update used to be a dozen compiled kernels (the applied wrench, the rate observer,
the law, the regressors, two windows, two update laws) glued by Python, each call paying
for its arguments and, mostly, for boxing the arrays it returned: about 60 us of a
control step on the harness's machine, the compiled work a tenth of it. Here the same
kernels run inside :func:`icl_step`, which returns two arrays: the new state vector and
the outputs (command, errors, flags). The arithmetic is the kernels' own, in the same
order, so the estimates and commands are those of the composed version.

Only a window that closes and is recorded needs Python (the stacks' selection, ageing and
outlier tests, :meth:`~companion.estimation.history.HistoryStack.offer`, about once per
``history.window_s``): then :func:`icl_step` stops before the update laws, sets
``out[OUT_STAGE]`` and leaves the closed windows in ``out``; the controller offers them and
calls :func:`icl_laws` with the new stacks.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from companion.control.base import DT_MAX_S, DT_MIN_S
from companion.control.icl_kernels import (N_H, N_NU, N_ROT, adapt_rotational, icl_law,
                                           in_plane_moment,
                                           inertia_from_parameters, offset_moment,
                                           rate_quadratics, rotational_increments)
from companion.control.layout import declare, finite_flag
from companion.estimation.actuators import applied_wrench
from companion.estimation.angular_velocity import observe_rates
from companion.estimation.force_observer import (MOMENT_CONSISTENCY_RATIO, consistent_share,
                                                 force_after, lag_lead, observe_moment,
                                                 transient_force)
from companion.estimation.icl import advance_window
from companion.geometry import matvec_t
from companion.estimation.mass import (N_DISTURBANCE, disturbance_increments, drag_regressor,
                                       mass_law, translational_increments)

# -- the state vector (companion.control.layout) ------------------------------------------
STATE = (
    ("OMEGA_HAT", 3),  # the rates flown on (observer output, or the gyro)
    ("OMEGA_PREV", 3),  # the gyro at the previous sample
    ("QUAD_PREV", 6),  # rate_quadratics at the previous sample
    ("LAST_MOMENT", 3),  # the moment commanded last
    ("LAST_THRUST", 1),
    ("T_PREV", 1),  # NaN before the first sample
    ("THETA_J", 6),  # [J_xx, J_yy, J_zz, J_xy, J_xz, J_yz]
    ("THETA_NU", N_NU),  # [c_x, c_y, q_x, q_y, q_z, δ_zz, κ_M, p_x, p_y, p_z, h]
    ("MASS", 1),
    ("PSI", N_DISTURBANCE),  # disturbance parameters (extended model with disturbance)
    ("V_PREV", 3),
    ("B3_PREV", 3),  # R e3 at the previous sample
    ("DRAG_PREV", 9),  # R diag(Rᵀv) at the previous sample (row-major)
    ("DRAG_KNOWN", 1),  # 1 once X_DRAG_PREV holds a value
    ("MASS_KNOWN_S", 1),  # of the mass window's elapsed time, how much was known
    ("INERTIA_KNOWN_S", 1),
    ("FORCE_OBSERVED", 3),  # the force the model leaves out, NED, N
    ("MOMENT_OBSERVED", 3),  # the moment it leaves out (yaw 0), FRD, N m
    ("MOMENT_WEIGHT", 1),  # 1 once that moment is compensated (moment_weight)
    ("WDOT_LAGGED", 3),  # the gyro's rate of change through the belief's motor lag
    #                      (rad/s², NaN until the first interval)
    ("M_TRANSIENT_PREV", 3),  # the moment observer's compensation at the last step, FRD, N m
    ("M_SIGNED_MEAN", 3),  # the low-pass of the observed moment beyond its dead zone, N m
    ("M_ABS_MEAN", 3),  # and of its magnitude per axis (moment_compensation)
    ("HV_PREV", 2),  # s (v_x, v_y) at the previous sample: the mean rotor speed of the top
    #                  speed times the body FRD velocity (rotational_increments), m/s
)
# X_FIXED: then rotor speeds (n), the mass regression's filter (nm) and window (nm + 1), the
# inertia regression's filter (ni) and window (ni + 1).
declare(globals(), "X_", STATE, "FIXED")


def state_size(rotors: int, nm: int, ni: int) -> int:
    return X_FIXED + rotors + 2 * nm + 1 + 2 * ni + 1


@njit(cache=True)
def _offsets(rotors, nm, ni):
    speeds = X_FIXED
    m_filtered = speeds + rotors
    m_window = m_filtered + nm
    i_filtered = m_window + nm + 1
    i_window = i_filtered + ni
    return speeds, m_filtered, m_window, i_filtered, i_window


def offsets(rotors: int, nm: int, ni: int) -> tuple[int, int, int, int, int]:
    """Where the rotor speeds and the two regressions' filters and windows start."""
    return _offsets(rotors, nm, ni)


# -- the outputs ----------------------------------------------------------------------------
OUTPUTS = (
    ("THRUST", 1),
    ("MOMENT", 3),
    ("Q_SP", 4),
    ("RATE_FF", 3),
    ("E_X", 3),
    ("E_V", 3),
    ("E_R", 3),
    ("E_OMEGA", 3),
    ("PSI", 1),  # attitude error function Ψ
    ("ADAPTING", 1),
    ("F_DIST", 3),  # the compensated disturbance force (NED)
    ("STAGE", 1),  # windows closed, the laws wait for the offers (OUT_OFFER_*)
    ("OFFER_MASS", 1),
    ("OFFER_INERTIA", 1),
    ("GRADIENT", 1),  # the gradient terms are on (nothing saturated or limited)
    ("ROTATIONAL", 1),  # the inertia law runs this step (the moment is known)
    ("Y_M", 3),
    ("Y_J", 18),  # Y_J (3×6, row-major)
    ("ESTIMATES", 9),  # Controller.estimate_vector after this update
    ("FINITE", 1),  # 1 when the command (thrust, moment, setpoint, feed-forward) is finite
    ("F_TRANSIENT", 3),  # the observed force compensated in the thrust vector (NED, N)
    ("M_TRANSIENT", 3),  # the observed moment taken off the moment (FRD, N m)
)
# OUT_FIXED: then the closed mass window (nm + 1), the closed inertia window (ni + 1).
declare(globals(), "OUT_", OUTPUTS, "FIXED")

# -- the constants (ICLController._prm) -------------------------------------------------------
CONSTANTS = (
    ("K_F", 1), ("W_MIN", 1), ("W_MAX", 1), ("TAU", 1),  # the belief's rotors
    ("OBSERVER_GAIN", 1),  # 0: no observer
    ("G", 1),
    ("FILTER_S", 1), ("WINDOW_S", 1),
    ("GAMMA_M", 1), ("C1", 1),  # (the mass's ICL gain depends on the stack: icl_laws' m_gain)
    ("D_MAX", 1), ("B_MAX", 1), ("MASS_LO", 1), ("MASS_HI", 1),
    ("C2", 1), ("RATE_J", 1), ("C_MAX", 1),
    ("RECORD_MASS", 1), ("RECORD_INERTIA", 1),  # 1: offer closed windows to the stack
    ("MOMENT_APPLIED", 1), ("EXTENDED", 1), ("DISTURBANCE", 1),
    ("BELIEF_COM", 2),  # the belief's centre of mass (x, y) from the rotor-plane centre
    ("BELIEF_MASS", 1),  # the belief's mass and inertia diagonal, which the gains were set for
    ("BELIEF_J", 3),
    ("FOLLOW_GAINS", 1),  # 1: the gains follow the trusted estimates (followed_gains)
    ("FORCE_RATE", 1),  # the force observer's bandwidth (1/s; 0: no observer)
    ("FORCE_BOUNDS", 2),  # its compensation's dead zone and bound, of the estimated weight
    ("MOMENT_RATE", 1),  # the moment observer's bandwidth (1/s; 0: no observer)
    ("MOMENT_BOUNDS", 2),  # its compensation's dead zone and bound (N m)
    ("YAW_UNIT_TOL", 1),  # the inertia triangle's tolerance for J_zz's units (projection)
)
declare(globals(), "P_", CONSTANTS)
# The thrust asked for the rotors' spread (−κ̂ D) stays within this share of the weight: a
# 25 % speed spread with 43 % of the thrust linear costs about 3 %. (The mass running to
# +56-95 % in two ringing runs was κ̂ > 0, not the cost's size: companion.estimation.mass.)
SPREAD_COST_MAX_OF_WEIGHT = 0.05

SOURCE_REPORTED, SOURCE_COMMANDED, SOURCE_NONE = 0, 1, 2


@njit(cache=True)
def icl_step(x, t, outputs, have_outputs, source, complete, landed, p, v, q, omega_meas,
             flat_d, yaw, yaw_rate, yaw_acc, prm, b_alloc, gains, limits, gamma_j, k_cl_j,
             j_lo, j_hi, q_max, gamma_m, m_s_yy, m_s_yb, m_nu0, m_n_nu, m_fit, m_gain, i_s_yy,
             i_s_yb, i_nu0, i_n_nu, i_s_bar_inv, trust, nm, ni):
    """The new state vector and the outputs of one update (see the module's notes; the
    steps are those of :meth:`companion.control.icl.ICLController.update`). ``trust`` is
    how far the gains follow the estimates (:func:`followed_gains`)."""
    rotors = b_alloc.shape[1]
    o_speeds, o_mf, o_mw, o_if, o_iw = _offsets(rotors, nm, ni)
    new = x.copy()
    out = np.zeros(OUT_FIXED + nm + 1 + ni + 1)
    dt = t - x[X_T_PREV]  # NaN on the first sample
    interval_ok = DT_MIN_S <= dt <= DT_MAX_S
    theta_j = x[X_THETA_J:X_THETA_J + 6]
    theta_nu = x[X_THETA_NU:X_THETA_NU + N_NU]
    extended = prm[P_EXTENDED] != 0.0
    disturbance = prm[P_DISTURBANCE] != 0.0

    # The wrench the rotors applied over the interval.
    speeds_prev = x[o_speeds:o_speeds + rotors]
    saturated = False
    spread = np.zeros(4)  # unknown without outputs: the thrust-curve terms then see nothing
    if interval_ok and have_outputs:
        speeds, f_applied, m_applied, saturated, spread = applied_wrench(
            speeds_prev, outputs, dt, prm[P_K_F], prm[P_W_MIN], prm[P_W_MAX], prm[P_TAU],
            b_alloc)
    else:
        speeds = speeds_prev
        if have_outputs:
            speeds = prm[P_W_MIN] + np.minimum(np.maximum(outputs, 0.0), 1.0) * (
                prm[P_W_MAX] - prm[P_W_MIN])
        f_applied = x[X_LAST_THRUST]
        m_applied = x[X_LAST_MOMENT:X_LAST_MOMENT + 3]
    new[o_speeds:o_speeds + rotors] = speeds

    # The rates flown on: the observer's (its model's moment about the estimated centre of
    # mass) or the gyro's.
    omega_hat_prev = x[X_OMEGA_HAT:X_OMEGA_HAT + 3]
    gain = observer_gain(prm[P_OBSERVER_GAIN], trust)
    m_curve = theta_nu[6] * spread[1:]  # the moment the thrust curve's shape adds
    hv_prev = x[X_HV_PREV:X_HV_PREV + 2]
    m_plane = in_plane_moment(theta_nu[N_H], hv_prev)  # and the rotors' in-plane forces
    if gain < 1.0 and interval_ok:
        omega = observe_rates(omega_hat_prev,
                              m_applied + m_curve + m_plane
                              + offset_moment(f_applied, theta_nu[:2])
                              - theta_nu[2:5] * omega_hat_prev,
                              inertia_from_parameters(theta_j), dt, omega_meas, gain)
    else:
        omega = omega_meas
    psi_d = x[X_PSI:X_PSI + N_DISTURBANCE] if disturbance else x[X_PSI:X_PSI]
    d_hat = x[X_FORCE_OBSERVED:X_FORCE_OBSERVED + 3]
    tau_hat = x[X_MOMENT_OBSERVED:X_MOMENT_OBSERVED + 3]
    weight = moment_weight(x[X_MOMENT_WEIGHT], theta_j, trust)
    new[X_MOMENT_WEIGHT] = weight
    m_transient, m_signed, m_abs = moment_compensation(
        weight * tau_hat, prm[P_MOMENT_BOUNDS:P_MOMENT_BOUNDS + 2], prm[P_MOMENT_RATE],
        x[X_M_SIGNED_MEAN:X_M_SIGNED_MEAN + 3], x[X_M_ABS_MEAN:X_M_ABS_MEAN + 3], dt,
        interval_ok)
    new[X_M_SIGNED_MEAN:X_M_SIGNED_MEAN + 3] = m_signed
    new[X_M_ABS_MEAN:X_M_ABS_MEAN + 3] = m_abs
    (f, moment, q_sp, rate_ff, e_x, e_v, e_r, e_omega, psi, y_m, y_j, limited, r_now, f_dist,
     f_transient, m_transient) = icl_law(
        p, v, q, omega, flat_d, yaw, yaw_rate, yaw_acc, x[X_MASS], theta_j, theta_nu, psi_d,
        followed_gains(gains, trust, prm), limits, prm[P_G], d_hat,
        prm[P_FORCE_BOUNDS:P_FORCE_BOUNDS + 2] * (x[X_MASS] * prm[P_G]), m_transient)
    if disturbance:
        # The rotors' spread as the last interval had it costs −κ̂ of itself in thrust
        # (companion.estimation.mass, "The thrust curve's shape"): asked for, not left to sag.
        # κ̂ <= 0 and the spread >= 0, so the cost only adds thrust.
        f += min(-psi_d[5] * spread[0], SPREAD_COST_MAX_OF_WEIGHT * x[X_MASS] * prm[P_G])
    # In the moments the spread adds κ̂_M B_M D and the rotors' in-plane forces ĥ s (−v_y,
    # v_x, 0) (rotational_increments): taken off what is asked, so that what the rotors
    # make is the law's moment.
    v_body = matvec_t(r_now, v)
    speed_share = 0.0
    if rotors > 0 and prm[P_W_MAX] > 0.0:
        speed_share = np.sum(speeds) / (rotors * prm[P_W_MAX])
    hv = np.array([speed_share * v_body[0], speed_share * v_body[1]])
    moment = moment - m_curve - in_plane_moment(theta_nu[N_H], hv)
    # The observer's compensation (taken off in icl_law) asked through the rotors' lag.
    if interval_ok:
        moment = moment - lag_lead(m_transient, x[X_M_TRANSIENT_PREV:X_M_TRANSIENT_PREV + 3],
                                   prm[P_TAU], dt)
    new[X_M_TRANSIENT_PREV:X_M_TRANSIENT_PREV + 3] = m_transient
    b3 = r_now[:, 2].copy()
    # The observed force and moment, from this interval's data (used from the next step on).
    new[X_FORCE_OBSERVED:X_FORCE_OBSERVED + 3] = force_after(
        d_hat, prm[P_FORCE_RATE], landed, interval_ok, dt, x[X_MASS], prm[P_G],
        x[X_V_PREV:X_V_PREV + 3], v, x[X_B3_PREV:X_B3_PREV + 3], b3, f_applied)
    omega_prev = x[X_OMEGA_PREV:X_OMEGA_PREV + 3]
    # The moment only where it is this controller's (torque mode) and known.
    if (landed or prm[P_MOMENT_RATE] == 0.0 or prm[P_MOMENT_APPLIED] == 0.0
            or source == SOURCE_NONE):
        new[X_MOMENT_OBSERVED:X_MOMENT_OBSERVED + 3] = 0.0
    elif interval_ok:
        model = (m_applied + m_curve + in_plane_moment(theta_nu[N_H], 0.5 * (hv_prev + hv))
                 + offset_moment(f_applied, theta_nu[:2])
                 - theta_nu[2:5] * (0.5 * (omega_prev + omega_meas)))
        new[X_MOMENT_OBSERVED:X_MOMENT_OBSERVED + 3] = observe_moment(
            tau_hat, prm[P_MOMENT_RATE], dt, inertia_from_parameters(theta_j), omega_prev,
            omega_meas, model)
    quad = rate_quadratics(omega_meas)
    # The gyro's rate of change through the belief's motor lag, and its change over the
    # interval: the lag error's column (rotational_increments).
    lagged = x[X_WDOT_LAGGED:X_WDOT_LAGGED + 3]
    lag_change = np.zeros(3)
    if interval_ok:
        wdot = (omega_meas - omega_prev) / dt
        if math.isfinite(lagged[0]):
            lag_change = (1.0 - math.exp(-dt / prm[P_TAU])) * (wdot - lagged)
            new[X_WDOT_LAGGED:X_WDOT_LAGGED + 3] = lagged + lag_change
        else:
            new[X_WDOT_LAGGED:X_WDOT_LAGGED + 3] = wdot
    adapting = interval_ok and not landed
    gradient_on = not (saturated or limited)

    # The command, and whether all of it is finite (the caller's guard).
    out[OUT_THRUST] = f
    out[OUT_MOMENT:OUT_MOMENT + 3] = moment
    out[OUT_Q_SP:OUT_Q_SP + 4] = q_sp
    out[OUT_RATE_FF:OUT_RATE_FF + 3] = rate_ff
    out[OUT_FINITE] = finite_flag(out, OUT_THRUST, OUT_RATE_FF + 3)
    # The diagnostics: the tracking errors, what adapted, what the observers compensated,
    # the regressors.
    out[OUT_E_X:OUT_E_X + 3] = e_x
    out[OUT_E_V:OUT_E_V + 3] = e_v
    out[OUT_E_R:OUT_E_R + 3] = e_r
    out[OUT_E_OMEGA:OUT_E_OMEGA + 3] = e_omega
    out[OUT_PSI] = psi
    out[OUT_ADAPTING] = 1.0 if adapting else 0.0
    out[OUT_GRADIENT] = 1.0 if gradient_on else 0.0
    if disturbance:
        out[OUT_F_DIST:OUT_F_DIST + 3] = f_dist
    out[OUT_F_TRANSIENT:OUT_F_TRANSIENT + 3] = f_transient
    out[OUT_M_TRANSIENT:OUT_M_TRANSIENT + 3] = m_transient
    out[OUT_Y_M:OUT_Y_M + 3] = y_m
    out[OUT_Y_J:OUT_Y_J + 18] = y_j.ravel()

    new[X_OMEGA_HAT:X_OMEGA_HAT + 3] = omega
    new[X_OMEGA_PREV:X_OMEGA_PREV + 3] = omega_meas
    new[X_QUAD_PREV:X_QUAD_PREV + 6] = quad
    new[X_HV_PREV:X_HV_PREV + 2] = hv
    new[X_LAST_MOMENT:X_LAST_MOMENT + 3] = moment
    new[X_LAST_THRUST] = f
    new[X_T_PREV] = t
    new[X_V_PREV:X_V_PREV + 3] = v
    new[X_B3_PREV:X_B3_PREV + 3] = b3
    if disturbance:
        new[X_DRAG_PREV:X_DRAG_PREV + 9] = drag_regressor(r_now, v).ravel()
        new[X_DRAG_KNOWN] = 1.0

    if not adapting:  # a gap or ground contact breaks both windows' integrals
        new[o_mf:o_iw + ni + 1] = 0.0
        new[X_MASS_KNOWN_S] = 0.0
        new[X_INERTIA_KNOWN_S] = 0.0
        _estimate_vector(new, out, prm)
        return new, out

    # The mass's window.
    if disturbance:
        drag_now = new[X_DRAG_PREV:X_DRAG_PREV + 9].reshape(3, 3)
        drag_prev = (x[X_DRAG_PREV:X_DRAG_PREV + 9].reshape(3, 3) if x[X_DRAG_KNOWN] != 0.0
                     else drag_now)
        increments = disturbance_increments(dt, prm[P_G], x[X_V_PREV:X_V_PREV + 3], v,
                                            x[X_B3_PREV:X_B3_PREV + 3], b3, f_applied,
                                            spread[0], drag_prev, drag_now)
    else:
        increments = translational_increments(dt, prm[P_G], x[X_V_PREV:X_V_PREV + 3], v,
                                              x[X_B3_PREV:X_B3_PREV + 3], b3, f_applied)
    offer_mass = advance_window(new, out, o_mf, o_mw, nm, X_MASS_KNOWN_S, OUT_FIXED,
                                increments, dt, prm[P_FILTER_S], prm[P_WINDOW_S],
                                prm[P_RECORD_MASS] != 0.0, True)

    # The inertia's window (the moment rebuilt from the outputs; none in rate mode without
    # reported outputs, and an interval whose outputs were partly lost contributes nothing).
    offer_inertia = False
    rotational = source != SOURCE_NONE
    if not rotational:
        new[o_if:o_iw + ni + 1] = 0.0
        new[X_INERTIA_KNOWN_S] = 0.0
    else:
        known = source == SOURCE_COMMANDED or complete
        increments = np.zeros(ni)
        if known:
            full = rotational_increments(dt, omega_prev, omega_meas,
                                         x[X_QUAD_PREV:X_QUAD_PREV + 6], quad, m_applied,
                                         f_applied, spread[1:], lag_change, hv_prev, hv)
            if extended:
                increments = full
            else:  # the seed's model: J's diagonal columns only
                for i in range(3):
                    for k in range(3):
                        increments[3 * i + k] = full[N_ROT * i + k]
                    increments[9 + i] = full[3 * N_ROT + i]
        offer_inertia = advance_window(new, out, o_if, o_iw, ni, X_INERTIA_KNOWN_S,
                                       OUT_FIXED + nm + 1, increments, dt, prm[P_FILTER_S],
                                       prm[P_WINDOW_S], prm[P_RECORD_INERTIA] != 0.0, known)
    out[OUT_ROTATIONAL] = 1.0 if rotational else 0.0
    if offer_mass or offer_inertia:
        out[OUT_STAGE] = 1.0
        out[OUT_OFFER_MASS] = 1.0 if offer_mass else 0.0
        out[OUT_OFFER_INERTIA] = 1.0 if offer_inertia else 0.0
        return new, out
    icl_laws(new, out, dt, prm, gamma_j, k_cl_j, j_lo, j_hi, q_max, gamma_m, m_s_yy, m_s_yb,
             m_nu0, m_n_nu, m_fit, m_gain, i_s_yy, i_s_yb, i_nu0, i_n_nu, i_s_bar_inv)
    return new, out


# The roll and pitch inertia estimates within this fraction of the stack's fit confirm them
# for the moment observer (moment_weight): the belief's own prior spread
# (icl_kernels.INERTIA_PRIOR_FRACTION); the observer flew beliefs 50 % off from the start.
OBSERVER_AGREEMENT = 0.5


@njit(cache=True)
def moment_compensation(tau_hat, bounds, rate, signed_mean, abs_mean, dt, interval_ok):
    """``(m, signed_mean, abs_mean)``: the observed moment compensated, beyond its dead zone
    and within its bound (``bounds``, N m; a zero bound: none), and only the share of it
    whose sign has held (:func:`~companion.estimation.force_observer.consistent_share`, at
    MOMENT_CONSISTENCY_RATIO below the observer's ``rate``)."""
    if not bounds[1] > 0.0:
        return np.zeros(3), signed_mean.copy(), abs_mean.copy()
    beyond = transient_force(tau_hat, np.zeros(3), bounds[0], bounds[1])
    # Over a gap the means hold (no time has been measured).
    return consistent_share(beyond, signed_mean, abs_mean, rate / MOMENT_CONSISTENCY_RATIO,
                            dt if interval_ok else 0.0)


@njit(cache=True)
def moment_weight(previous, theta_j, trust):
    """Whether the observed moment is compensated (1) or not (0): from the first time in this
    flight the inertia stack determines the roll and pitch inertia (``trust[1:3]`` above 0,
    :func:`followed_gains`) and the estimates are within OBSERVER_AGREEMENT of its fits
    (``trust[5:7]``), then held. The moment observer predicts the rates through Ĵ, so
    before the data confirm Ĵ its "unexplained moment" is Ĵ's own error, ``(Ĵ J⁻¹ − 1) M``:
    told an inertia 6.2x the vehicle's, generic-quad-x's compensation of it rang the
    attitude loop 1.5 m off its mission before the stack learnt the inertia (0.16 m without
    the moment observer, 0.17 m for the geometric law told the same; tools/bench/margins.py's
    gain margin). Held, not followed: after a detected change restarts the stack (a payload
    picked up), Ĵ is still the vehicle's last and the observer holds the new payload's
    moment while the stack learns it."""
    if previous != 0.0:
        return previous
    for i in range(2):
        fit = trust[5 + i]
        if trust[1 + i] <= 0.0 or abs(theta_j[i] - fit) > OBSERVER_AGREEMENT * fit:
            return 0.0
    return 1.0


@njit(cache=True)
def observer_gain(gain, trust):
    """The rate observer's gain on the gyro: the configured one (0: no observer) once the
    inertia is trusted, 1 (the gyro alone) while it is not, in proportion between
    (``trust[1:]``, :func:`followed_gains`). The observer predicts the rates through Ĵ:
    with Ĵ four times the vehicle's (a loop-gain error) it lagged the gyro enough to
    destabilise the loop it fed before the stack had learnt the inertia."""
    if gain <= 0.0:
        return 1.0
    w = min(trust[1], min(trust[2], trust[3]))
    return 1.0 - w * (1.0 - gain)


@njit(cache=True)
def followed_gains(gains, trust, prm):
    """The gains scaled to the stacks' fits as far as they are trusted: k_x, k_v by
    ``m_g / m_b`` and k_R, k_Ω per axis by ``J_g / J_b``, with ``m_g = m_b + w_m (m_fit − m_b)``
    (likewise J_g; ``m_b``, ``J_b`` the belief's, for which the gains were set; ``trust`` =
    ``[w_m, w_Jxx, w_Jyy, w_Jzz, m_fit, Jxx_fit, Jyy_fit, Jzz_fit]``, weights in [0, 1] and
    the stacks' least-squares values; none without ``P_FOLLOW_GAINS``). The gains were chosen for closed-loop
    frequencies and damping relative to the mass and inertia; flown with the belief's after
    the vehicle is known to differ, an inertia belief 30 % light left a 30 % softer attitude
    loop, which with slow motors rang as a 1 m limit cycle the geometric law shares."""
    if prm[P_FOLLOW_GAINS] == 0.0 or (trust[0] == 0.0 and trust[1] == 0.0 and trust[2] == 0.0
                                      and trust[3] == 0.0):
        return gains
    out = gains.copy()
    m_b = prm[P_BELIEF_MASS]
    ratio = (m_b + trust[0] * (trust[4] - m_b)) / m_b
    for i in range(3):
        out[0, i] *= ratio
        out[1, i] *= ratio
        j_b = prm[P_BELIEF_J + i]
        ratio_j = (j_b + trust[1 + i] * (trust[5 + i] - j_b)) / j_b
        out[2, i] *= ratio_j
        out[3, i] *= ratio_j
    return out


@njit(cache=True)
def _estimate_vector(new, out, prm):
    """``out[OUT_ESTIMATES:]``: mass, inertia diagonal, disturbance force, centre of mass
    (``companion.control.base.ESTIMATE_VECTOR``; NaN where the model has none)."""
    e = OUT_ESTIMATES
    out[e:e + 9] = math.nan
    out[e] = new[X_MASS]
    out[e + 1:e + 4] = new[X_THETA_J:X_THETA_J + 3]
    if prm[P_DISTURBANCE] != 0.0:
        out[e + 4:e + 7] = out[OUT_F_DIST:OUT_F_DIST + 3]
    if prm[P_EXTENDED] != 0.0:
        for i in range(2):
            out[e + 7 + i] = prm[P_BELIEF_COM + i] + new[X_THETA_NU + i]


@njit(cache=True)
def icl_laws(new, out, dt, prm, gamma_j, k_cl_j, j_lo, j_hi, q_max, gamma_m, m_s_yy, m_s_yb,
             m_nu0, m_n_nu, m_fit, m_gain, i_s_yy, i_s_yb, i_nu0, i_n_nu, i_s_bar_inv):
    """The update laws of mass (with the disturbance fit) and inertia, in place in ``new``,
    on the stacks as they are after this step's offers; ``m_gain`` is the mass's ICL gain
    ``k_cl Γ_m`` for that stack, ``gamma_m`` and ``gamma_j`` the gradient terms' gains for it
    (:class:`~companion.control.icl.ICLController`)."""
    gradient_on = out[OUT_GRADIENT] != 0.0
    y_m = out[OUT_Y_M:OUT_Y_M + 3]
    e_x = out[OUT_E_X:OUT_E_X + 3]
    e_v = out[OUT_E_V:OUT_E_V + 3]
    m_gain, gamma_m = mass_fallback(out[OUT_F_TRANSIENT:OUT_F_TRANSIENT + 3],
                                    new[X_MASS] * prm[P_G], m_gain, gamma_m, prm[P_GAMMA_M])
    mass, psi_fit = mass_law(new[X_MASS], dt, m_s_yy, m_s_yb, m_nu0, m_n_nu, m_fit,
                             prm[P_D_MAX], prm[P_B_MAX], m_gain, gamma_m,
                             gradient_on, y_m, e_v, e_x, prm[P_C1], prm[P_MASS_LO],
                             prm[P_MASS_HI])
    new[X_MASS] = mass
    if m_fit:
        new[X_PSI:X_PSI + N_DISTURBANCE] = psi_fit
    if out[OUT_ROTATIONAL] != 0.0:
        _adapt_rotational(new, out, dt, prm, gradient_on, gamma_j, k_cl_j, j_lo, j_hi, q_max,
                          i_s_yy, i_s_yb, i_nu0, i_n_nu, i_s_bar_inv)
    _estimate_vector(new, out, prm)


# The mass law falls back to its gradient term while the force observer's compensation
# exceeds this fraction of the estimated weight and the stack is trusted (the gradient at
# less than half its gain, ICLController._gradient_gains): mass_fallback.
MASS_FALLBACK_OF_WEIGHT = 0.1
TRUSTED_GRADIENT_FRACTION = 0.5


@njit(cache=True)
def mass_fallback(f_transient, weight_n, m_gain, gamma_m, gamma_full):
    """The mass law's ICL and gradient gains for this step: ``(0, Γ_m)`` while the force
    observer compensates more than MASS_FALLBACK_OF_WEIGHT of the weight (``f_transient``,
    N) for a stack that is trusted, else ``(m_gain, gamma_m)`` as given. A sudden payload
    is a force the trusted stack does not know: for the second and a half until three
    windows disagree and it restarts, its ICL term holds m̂ at the old mass (at ``rate_m``)
    and the gradient term, scaled down because the stack is trusted, cannot move it, so the
    observer alone holds the vehicle up. The observer's residual says the model is wrong:
    then m̂ follows the tracking error at the gradient's full gain, as MRAC's does. On the
    pickup campaign's 200 Crazyflie runs (72 ms rotors, 0.41 m up, +10 to +60 %) 30 failed
    instead of 42. Not from an untrusted stack: at start-up the observer sees the belief's
    error and the ICL term is what converges (without the gate, actuator campaign run 200
    tracked 5.7 cm instead of under 2.3)."""
    norm = math.sqrt(f_transient[0] ** 2 + f_transient[1] ** 2 + f_transient[2] ** 2)
    trusted = gamma_m < TRUSTED_GRADIENT_FRACTION * gamma_full
    if trusted and norm > MASS_FALLBACK_OF_WEIGHT * weight_n:
        return 0.0, gamma_full
    return m_gain, gamma_m


@njit(cache=True)
def _adapt_rotational(new, out, dt, prm, gradient_on, gamma_j, k_cl_j, j_lo, j_hi, q_max,
                      i_s_yy, i_s_yb, i_nu0, i_n_nu, i_s_bar_inv):
    """The inertia's update law and the nuisance fit, in place in ``new``."""
    theta_j, theta_nu = adapt_rotational(
        new[X_THETA_J:X_THETA_J + 6], new[X_THETA_NU:X_THETA_NU + N_NU], dt,
        out[OUT_Y_J:OUT_Y_J + 18].reshape(3, 6), out[OUT_E_R:OUT_E_R + 3],
        out[OUT_E_OMEGA:OUT_E_OMEGA + 3], gradient_on and prm[P_MOMENT_APPLIED] != 0.0, gamma_j,
        prm[P_C2], k_cl_j, prm[P_RATE_J], prm[P_EXTENDED] != 0.0, i_s_yy, i_s_yb, i_nu0, i_n_nu,
        i_s_bar_inv, j_lo, j_hi, prm[P_YAW_UNIT_TOL], prm[P_C_MAX], q_max, prm[P_TAU])
    new[X_THETA_J:X_THETA_J + 6] = theta_j
    new[X_THETA_NU:X_THETA_NU + N_NU] = theta_nu

