"""The compiled kernels of the ICL controller (:mod:`companion.control.icl` has the
equations, docs/controllers.md the discrete-time derivation): the inertia parameterisation,
the rotational regressors and increments, the law of one sample and the inertia's update
law."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from companion.control.se3 import (attitude_errors, desired_attitude, force_vector_derivatives,
                                   omega_bar)
from companion.estimation.force_observer import transient_force
from companion.estimation.mass import disturbance_force
from companion.estimation.projection import project_inertia
from companion.geometry import matvec, matvec_t, quat_to_rotmat, rotmat_to_quat

N_J = 6  # θ_J = [J_xx, J_yy, J_zz, J_xy, J_xz, J_yz] (FRD, about the centre of mass)
# ν = [c_x, c_y, q_x, q_y, q_z, δ_zz, κ_M, p_x, p_y, p_z, h]: centre-of-mass offset,
# aerodynamic rate damping, how far the J_zz the roll and pitch rows' gyroscopic terms see
# (in the belief's thrust units) is from the yaw row's (in its torque units), the thrust
# curve's shape in the moments, the motor lag's error ((τ − τ_b) J_ii, kg m² s) and the
# rotors' in-plane forces' moment (N s; all in rotational_increments).
N_NU = 11
N_LAG = 7  # where p starts in ν
N_H = 10  # where h is in ν
LAG_RANGE = (0.2, 4.0)  # the vehicle's motor lag, of the belief's
N_ROT = N_J + N_NU  # θ_rot = [θ_J, ν]
DAMPING_MAX_PER_S = 20.0  # q_i <= 20 J_ii (1/s): no damping time constant below 50 ms
PRODUCT_FRACTION_MAX = 0.3  # |J_ij| <= 0.3 √(J_ii J_jj): keeps Ĵ positive definite
# The inertia believed to within this fraction (1σ) before any data: the ridge of the
# normalised ICL term (HistoryStack.partial_fit), so that what the stack knows no better
# than its noise does not move the estimate.
INERTIA_PRIOR_FRACTION = 0.5


@njit(cache=True)
def inertia_from_parameters(theta_j):
    """The symmetric inertia matrix of ``θ_J`` (six values)."""
    j = np.empty((3, 3))
    j[0, 0], j[1, 1], j[2, 2] = theta_j[0], theta_j[1], theta_j[2]
    j[0, 1] = j[1, 0] = theta_j[3]
    j[0, 2] = j[2, 0] = theta_j[4]
    j[1, 2] = j[2, 1] = theta_j[5]
    return j


@njit(cache=True)
def rate_quadratics(w):
    """``(Ω₂Ω₃, Ω₁Ω₃, Ω₁Ω₂, Ω₁², Ω₂², Ω₃²)``: what ``Ω × JΩ`` is linear in."""
    out = np.empty(6)
    out[0], out[1], out[2] = w[1] * w[2], w[0] * w[2], w[0] * w[1]
    out[3], out[4], out[5] = w[0] * w[0], w[1] * w[1], w[2] * w[2]
    return out


@njit(cache=True)
def rotational_regressor(omega, omega_bar_vec):
    """``Y_J`` (3×6) with ``Y_J θ_J = J Ω̄ − Ω × JΩ`` for the symmetric ``J`` of ``θ_J``."""
    y = np.empty((3, N_J))
    w1, w2, w3 = omega[0], omega[1], omega[2]
    b1, b2, b3 = omega_bar_vec[0], omega_bar_vec[1], omega_bar_vec[2]
    y[0, 0], y[0, 1], y[0, 2] = b1, w2 * w3, -w2 * w3
    y[0, 3], y[0, 4], y[0, 5] = b2 + w1 * w3, b3 - w1 * w2, w3 * w3 - w2 * w2
    y[1, 0], y[1, 1], y[1, 2] = -w1 * w3, b2, w1 * w3
    y[1, 3], y[1, 4], y[1, 5] = b1 - w2 * w3, w1 * w1 - w3 * w3, b3 + w1 * w2
    y[2, 0], y[2, 1], y[2, 2] = w1 * w2, -w1 * w2, b3
    y[2, 3], y[2, 4], y[2, 5] = w2 * w2 - w1 * w1, b1 + w2 * w3, b2 - w1 * w3
    return y


@njit(cache=True)
def rotational_increments(dt, w_prev, w, quad_prev, quad, m_mean, f_mean, m_spread, lag_change,
                          hv_prev, hv):
    """``[y_rot (3×N_ROT row-major), M̄ (3)]`` over one interval: ``y_rot θ_rot = ∫ M``.

    ``∫(JΩ̇ + Ω × JΩ) = ∫ M_c`` about the centre of mass, and ``M_c = M + f (c × e3) −
    diag(q) Ω`` with ``M`` the applied moment (about the belief's centre of mass, rebuilt
    from the motor outputs) and ``q`` the rotors' aerodynamic rate damping (rotor drag on
    the rotors' own motion for yaw, axial inflow for roll and pitch: both linear in Ω at a
    given rotor speed). So the offset's columns are ``[[0, −∫f], [∫f, 0], [0, 0]]`` and the
    damping's ``diag(∫Ω)``. ΔΩ is exact, the rate quadratics and ∫Ω trapezoidal, ``∫ M``
    and ``∫ f`` the exact mean applied moment and thrust times ``dt``.

    The units. The roll and pitch moments are differential thrust (the belief's ``k_f``),
    the yaw moment drag torque (its ``k_m``), and ``J_zz`` is learnt from the yaw row, in the
    torque's units; but ``J_zz`` is also in the roll and pitch rows, through the gyroscopic
    terms ``(J_zz − J_yy) Ω₂Ω₃`` and ``(J_xx − J_zz) Ω₁Ω₃``, in the thrust's. With the belief's
    ``k_m / k_f`` off by ``r`` they see ``J_zz / r``: the last column ``δ_zz`` is that
    difference (the same entries as ``J_zz``'s in those rows, none in the yaw row). Without
    it, seed 000's quad with ``k_f`` believed 18 % low and a 30 deg yaw oscillation learnt
    ``J_yy`` 15 % low (0.2 % with the belief's ``k_m`` scaled alike).

    The thrust curve's shape. Rotors giving ``a ω² + b ω`` read through the belief's
    ``k_f ω²``: with ``ω_i = ω̄ + d_i`` and moment arms ``y_i`` summing to zero,
    ``Σ y_i (a ω_i² + b ω_i) = (2aω̄ + b) Σ y_i d_i + a Σ y_i d_i²`` while the belief reads
    ``k_f (2ω̄ Σ y_i d_i + Σ y_i d_i²)``. In the units of the belief's slope at ``ω̄``
    (``s = (2aω̄ + b) / (2 k_f ω̄)``, the units the inertia is learnt in) the moment is the
    belief's plus ``κ_M B_M D``, ``D_i = k_f d_i²`` the rotors' spreads
    (:func:`~companion.estimation.actuators.thrust_spread`) and ``κ_M = a / (s k_f) − 1`` in
    (−1, 0]: one coefficient for the three axes (the drag torque follows the thrust), the
    last column, ``−∫ B_M D``. The spreads' moment is what a yaw spread and a pitch command
    make together (``Σ y_i d_i²`` has their product): a 25 kg quad with 43 % of its thrust
    linear and a 30 deg yaw oscillation learnt ``J_yy`` 11.6 % low without the column,
    0.2 % with it (the campaign's run 34: ``κ̂_M`` −0.398, ``a / (s k_f) − 1`` −0.392).

    The motor lag. ``M`` is rebuilt through the belief's lag ``L_b`` (time constant ``τ_b``)
    from the outputs ``u``; the rotors' is ``τ``. With ``(1 + τ s) M_true = B T(u) = (1 + τ_b s)
    M`` (both first order in the thrust), ``M = M_true + (τ − τ_b) L_b(Ṁ_true)`` exactly, and
    ``Ṁ_true ≈ J Ω̈`` (the gyroscopic term's own rate of change left out): three columns
    ``Δ L_b(Ω̇_i)``, the change over the interval of the gyro's rate of change passed through
    the belief's lag (icl_step's ``X_WDOT_LAGGED``), with ``p_i = (τ − τ_b) J_ii``. The lag
    is not a first-order correction here: a belief 1.8x slow reads the moments at the
    attitude loop's frequencies about 20 % large in phase, ``(1 + ω² τ τ_b) / (1 + ω² τ_b²)``
    below one, and the inertia that much low (−12 % on the Crazyflie runs of the campaign).
    The belief's lag filters the column (a column of raw second differences of the gyro,
    the unfiltered form ``(1 + τ s) M_true = B T(u)``, carried the gyro noise the rate loop
    feeds into ``u`` into the fit: its lag sat at the bound on a Crazyflie told its right τ).

    The rotors' in-plane forces. A rotor moving edgewise through the air makes a force in its
    plane against that motion, rotor drag (the H-force, ``−k_d ω v``), and its disc tilts
    back (blade flapping, a moment ``k_fl ω e3 × v``): both linear in the body's horizontal
    velocity at a given rotor speed. Acting at the rotors, the drag's moment about the
    centre of mass is its height above it times the force, so a payload hung below the
    vehicle adds a moment the hover never showed: ``h s (−v_y, v_x, 0)`` with ``s`` the mean
    rotor speed of the rotors' top speed and ``v`` body FRD, the column ``[∫s v_y, −∫s v_x,
    0]`` (``hv`` is ``s (v_x, v_y)``, trapezoidal). Without it a Crazyflie that picked up a
    +60 % payload 5 mm below its centre tracked 10-25 % of an arm off 15-20 s later (4-7 %
    with the rotors' drag taken out of the plant, 4-5 % with the column).
    """
    out = np.empty(3 * N_ROT + 3)
    iq = 0.5 * (quad_prev + quad) * dt  # ∫Ω₂Ω₃, ∫Ω₁Ω₃, ∫Ω₁Ω₂, ∫Ω₁², ∫Ω₂², ∫Ω₃²
    d1, d2, d3 = w[0] - w_prev[0], w[1] - w_prev[1], w[2] - w_prev[2]
    fi = f_mean * dt
    i1, i2, i3 = (0.5 * (w_prev[0] + w[0]) * dt, 0.5 * (w_prev[1] + w[1]) * dt,
                  0.5 * (w_prev[2] + w[2]) * dt)
    s1, s2, s3 = -m_spread[0] * dt, -m_spread[1] * dt, -m_spread[2] * dt
    a1, a2, a3 = lag_change[0], lag_change[1], lag_change[2]
    hx, hy = 0.5 * (hv_prev[0] + hv[0]) * dt, 0.5 * (hv_prev[1] + hv[1]) * dt
    row = (d1, -iq[0], iq[0], d2 - iq[1], d3 + iq[2], iq[4] - iq[5], 0.0, -fi, i1, 0.0, 0.0,
           iq[0], s1, a1, 0.0, 0.0, hy,
           iq[1], d2, -iq[1], d1 + iq[0], iq[5] - iq[3], d3 - iq[2], fi, 0.0, 0.0, i2, 0.0,
           -iq[1], s2, 0.0, a2, 0.0, -hx,
           -iq[2], iq[2], d3, iq[3] - iq[4], d1 - iq[0], d2 + iq[1], 0.0, 0.0, 0.0, 0.0, i3,
           0.0, s3, 0.0, 0.0, a3, 0.0)
    for i in range(3 * N_ROT):
        out[i] = row[i]
    for i in range(3):
        out[3 * N_ROT + i] = m_mean[i] * dt
    return out


@njit(cache=True)
def in_plane_moment(h, hv):
    """``h s (−v_y, v_x, 0)``: the moment of the rotors' in-plane forces for the coefficient
    ``h`` (N s) and ``hv = s (v_x, v_y)`` (rotational_increments)."""
    out = np.empty(3)
    out[0], out[1], out[2] = -h * hv[1], h * hv[0], 0.0
    return out


@njit(cache=True)
def offset_moment(f, c):
    """``f (c × e3)``: the moment about the centre of mass of thrust ``f`` through a point
    ``c = (c_x, c_y)`` off it (FRD)."""
    out = np.empty(3)
    out[0], out[1], out[2] = f * c[1], -f * c[0], 0.0
    return out


@njit(cache=True)
def icl_law(p, v, q, omega, flat_d, yaw, yaw_rate, yaw_acc, theta_m, theta_j, theta_nu, psi_d,
            gains, limits, g, d_hat, transient_bounds, m_transient):
    """Thrust, moment, attitude setpoint and the regressors of the ICL controller at one
    sample, in one compiled call (it runs every control step).

    ``psi_d`` are the disturbance parameters (:mod:`companion.estimation.mass`; empty without
    the extension): their force ``F̂_d`` (NED) is compensated in the thrust vector (its own
    derivatives are left out of Ȧ, Ä: it changes slowly next to the reference). The law's
    moment is about the centre of mass; the rotors are allocated about the belief's, so the
    thrust's lever arm through the estimated offset ``ν[:2]`` is taken off and the
    aerodynamic damping ``ν[2:5] Ω`` the rotors meet is added (and the roll and pitch rows'
    own ``J_zz``, ``ν[5]``, in their gyroscopic terms). ``d_hat`` is the observed
    force the model leaves out (:mod:`companion.estimation.force_observer`); what of it
    ``F̂_d`` does not already cover is compensated beyond a dead zone
    (``transient_bounds``: dead zone and bound, N; a zero bound turns it off) and returned
    as ``f_transient``. ``m_transient`` is the share of the observed moment compensated
    (:func:`companion.control.icl_step.moment_compensation`), taken off the moment.
    """
    kx, kv, kr, komega = gains[0], gains[1], gains[2], gains[3]
    r = quat_to_rotmat(q)
    f_dist = disturbance_force(r, v, psi_d) if psi_d.shape[0] > 0 else np.zeros(3)
    f_transient = (transient_force(d_hat, f_dist, transient_bounds[0], transient_bounds[1])
                   if transient_bounds[1] > 0.0 else np.zeros(3))
    e_x = p - flat_d[0]
    e_v = v - flat_d[1]
    y_m = -flat_d[2].copy()
    y_m[2] += g
    a_vec, a_dot, a_ddot, f, limited = force_vector_derivatives(
        e_x, e_v, r, flat_d[3], flat_d[4], y_m * theta_m + f_dist + f_transient, kx, kv, theta_m,
        g, limits[0], limits[1])
    r_d, omega_d, omega_d_dot = desired_attitude(a_vec, a_dot, a_ddot, yaw, yaw_rate, yaw_acc)
    e_r, e_omega = attitude_errors(r, omega, r_d, omega_d)
    y_j = rotational_regressor(omega, omega_bar(r, omega, r_d, omega_d, omega_d_dot))
    moment = (-kr * e_r - komega * e_omega - matvec(y_j, theta_j) - offset_moment(f, theta_nu[:2])
              + theta_nu[2:5] * omega - m_transient)
    moment[0] -= y_j[0, 2] * theta_nu[5]
    moment[1] -= y_j[1, 2] * theta_nu[5]
    m = r_d.T @ r
    psi = 0.5 * (3.0 - m[0, 0] - m[1, 1] - m[2, 2])
    return (f, moment, rotmat_to_quat(r_d), omega - e_omega, e_x, e_v, e_r, e_omega, psi, y_m,
            y_j, limited, r, f_dist, f_transient, m_transient)


@njit(cache=True)
def adapt_rotational(theta_j, theta_nu, dt, y_j, e_r, e_omega, gradient_on, gamma_j, c2,
                     k_cl_j, rate_j, extended, s_yy, s_yb, nu0, n_nu, s_bar_inv, j_lo, j_hi,
                     yaw_unit_tol, c_max, q_max, lead):
    """One step of the inertia law (forward Euler) and the nuisance fit, then projection.

    ``extended``: the nuisance parameters ν (offset, damping) are not integrated: given θ̂_J
    they are the stack's least-squares values ``ν̂ = ν₀ − N θ̂_J``
    (:meth:`~companion.estimation.history.HistoryStack.partial_fit`). The inertia's ICL term
    is then ``r = s_J − S_JJ θ̂_J − S_Jν ν̂ = S̄ θ̃_J``, ``S̄`` the Schur complement, so the
    offset, whose columns are a hundred times the inertia's, never drags the inertia through
    their cross-correlation while it converges. ``r`` is scaled by ``(S̄ + δI)⁻¹`` (``δ``
    0.1 % of its mean eigenvalue): θ̂_J then approaches the stack's least-squares fit at
    ``rate_j`` (1/s) whatever the vehicle's size and the excitation, which a fixed gain
    cannot do (its rate is ``Γ k_cl λ(S)``). Otherwise (the seed as published): diagonal
    inertia, no nuisance parameters, the fixed gain ``Γ_J k_cl``.
    """
    if not extended:  # the stack holds the three diagonal columns only
        rate3 = k_cl_j * gamma_j[:3] * (s_yb - s_yy @ theta_j[:3])
        if gradient_on:
            rate3 += gamma_j[:3] * (np.ascontiguousarray(y_j[:, :3].T) @ (e_omega + c2 * e_r))
        out = np.zeros(N_J)
        out[:3] = project_inertia(theta_j[:3] + dt * rate3, j_lo, j_hi, yaw_unit_tol)
        return out, theta_nu.copy()
    nu = theta_nu.copy()
    if s_yy[N_J, N_J] > 0.0:
        nu = nu0 - matvec(n_nu, theta_j)
        for i in range(2):
            nu[i] = min(max(nu[i], -c_max), c_max)
        for i in range(2, 5):
            nu[i] = min(max(nu[i], 0.0), q_max[i - 2])
        nu[6] = min(max(nu[6], -1.0), 0.0)  # as the mass's κ (companion.estimation.mass)
        for i in range(3):  # the vehicle's lag within LAG_RANGE of the belief's
            nu[N_LAG + i] = min(max(nu[N_LAG + i], (LAG_RANGE[0] - 1.0) * lead * theta_j[i]),
                                (LAG_RANGE[1] - 1.0) * lead * theta_j[i])
    residual = s_yb[:N_J].copy()
    for i in range(N_J):
        for k in range(N_ROT):
            residual[i] -= s_yy[i, k] * (theta_j[k] if k < N_J else nu[k - N_J])
    rate = rate_j * matvec(s_bar_inv, residual)
    if gradient_on:
        rate += gamma_j * matvec_t(y_j, e_omega + c2 * e_r)
    theta_new = theta_j + dt * rate
    out = np.empty(N_J)
    out[:3] = project_inertia(theta_new[:3], j_lo, j_hi, yaw_unit_tol)
    delta_max = yaw_unit_tol * out[2]  # the rows' J_zz within the units' tolerance
    nu[5] = min(max(nu[5], -delta_max), delta_max)
    for k, (i, j) in enumerate(((0, 1), (0, 2), (1, 2))):
        limit = PRODUCT_FRACTION_MAX * math.sqrt(out[i] * out[j])
        out[3 + k] = min(max(theta_new[3 + k], -limit), limit)
    return out, nu
