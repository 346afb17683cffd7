"""Mass by integral concurrent learning: seed 000's translational update law, on its own.

    θ̂̇_m = Γ_m Y_mᵀ (e_v + c₁ e_x) + k_cl,m Γ_m Σ_j y_m,jᵀ (F_j − y_m,j θ̂_m)

with ``Y_m = g e3 − a_d`` and, over each window, ``y_m = g ΔT e3 − Δv`` and
``F = ∫ f R e3 dτ`` (``f R e3 = m (g e3 − v̇)`` in NED). Used by the ICL controller and, for
the adaptive mass of its position loop, by the MRAC controller (seed 003's future work).
Forward Euler at the measured Δt, then projection onto the mass bounds.

With ``disturbance`` (the ICL controller's extended model) the translational dynamics carry
what drag and wind leave, ``m v̇ = m g e3 − f R e3 + F_d`` with

    F_d = −R D R^T v + (b_N, b_E, 0),    D = diag(d_x, d_y, d_z) ≥ 0 (body axes)

a linear drag in body axes (rotor H-force and inflow are linear in the airspeed at a given
rotor speed) and a constant horizontal force (a steady wind). The regression becomes
``F = y_m m − ∫ R diag(Rᵀv) dτ · d + ΔT (b_N, b_E, 0)``, six parameters. A constant *vertical*
force is left out on purpose: it is indistinguishable from weight (the column ``ΔT e3`` is
``y_m``'s own in steady flight), so estimating it would trade mass for it; left out, the mass
stays the quantity the thrust has to carry. The disturbance parameters ``ψ`` are the stack's
least-squares values given ``m̂`` (``ψ̂ = (S_ψψ + δI)⁻¹(s_ψ − S_ψm m̂)``, like the centre of
mass in :func:`companion.control.icl.adapt_rotational`), and the mass law's ICL term uses the
residual with ``ψ̂`` in (the Schur complement): velocity-correlated drag no longer leaks into
the mass (1.3 % on a Crazyflie with rotor drag at 1.6 m/s before).

The thrust curve's shape. The thrust ``F`` is the belief's ``Σ k_f ω_i²``; a vehicle whose
rotors give ``a ω² + b ω`` (a linear term, as small rotors' identified curves have) gives
``Σ (a ω_i² + b ω_i) = (a ω̄ + b) n ω̄ + a D/k_f`` with ``D = k_f Σ (ω_i − ω̄)²`` (the sum of
:func:`~companion.estimation.actuators.thrust_spread`), so

    F ≈ m_eff y_m − κ ∫ D R e3 dτ,     κ = −b / (a ω̄ + b),     m_eff = m k_f ω̄ / (a ω̄ + b)

``m_eff`` the mass in the belief's thrust units at equal rotor speeds (the weight the
collective must carry), and ``κ`` in (−1, 0], held there: a rotor's thrust grows no faster
than its speed squared (the inflow makes it slower). Left free, in two flights already
ringing (where the geometric law diverged) ``κ̂`` went to +1 and the mass, asked to make up
for the thrust the law then took off, to +56 and +80 %. Without the column the spread is
read as weight: a 25 kg quad whose yaw oscillation turned its rotor pairs 25 % apart, with
43 % of its thrust linear in the speed, learnt its mass 3.4 % high (0.3 % without the yaw
oscillation). ``κ`` is the sixth disturbance parameter, fitted like the others given ``m̂``
with a prior spread ``SPREAD_PRIOR_STD`` about zero: a flight whose spread never changes
cannot tell it from weight, and then it stays near zero, the mass taking what it leaves.
The control law asks
for the spread's cost, ``f − κ̂ D`` with the last interval's ``D``
(:func:`~companion.control.icl_step.icl_step`): with the estimate alone the same quad
tracked 6.3 cm RMS instead of 1.5 (the thrust sagging wherever the rotors turned apart).

The ICL term's gain ``k_cl Γ_m`` is, by default, normalised: ``rate_m S_mm⁻¹``
(:meth:`~companion.estimation.history.HistoryStack.information_inverse`), ``S_mm`` the
stack's information on m alone (with ψ determined, its Schur complement is within 1 % of
it). With ``Γ_m`` in proportion to the mass, as the gradient term needs to
move the estimate at the same relative rate on every vehicle, a fixed ``k_cl`` made the ICL
term's rate ``k_cl Γ_m S`` (1/s; ``S`` about 475 (m/s)² for a full stack whatever the
vehicle) proportional to the mass: 1.7/s on seed 000's quad, 0.043/s (a 23 s time
constant) on a 30 g Crazyflie, 35/s on a 25 kg quad. Worse, the balance of the two terms
under a sustained position error ``e`` (a limit cycle, a sag the model does not explain)
leaves ``m̃ = c₁ g e / (k_cl S)``, an *absolute* 0.04 kg per metre: 3.5 % on the seed's
quad, 136 % on the Crazyflie, whose mass estimate then ran away with its thrust when slow
(88 ms) motors made its position loop ring, though told its right mass. Normalised, the ICL
term approaches the stack's least-squares mass at ``rate_m`` on every vehicle, and that
error is ``Γ_m c₁ g e / (m rate_m)``: 3.5 % per metre on every vehicle.

What the mass does not separate: rotors that spin down slower than up (the airframe's
``time_constant_down_ratio`` r > 1). Whenever the commands move they make more thrust than
the symmetric lag the thrust is read through: to first order ``ω − ω_b`` follows
``λ |ω̇_b|`` through the lag, ``λ = (τ_down − τ_up) / 2``, so the excess is ``λ`` times the
rotors' rectified thrust rate ``Σ 2 k_f ω_i |ω̇_i|``, low-passed by τ. On the actuator
campaign's run 9 (a 25 kg quad, τ 0.154 s up and 0.240 s down, the belief's 0.149 s) the
excess averages 6.2 N, 2.5 % of the weight; that column explains 96 % of its variance over
1 s windows (coefficient 0.26 s/s, 0.29 predicted), and the mass ends 2.9 % low (0.4 % with
r = 1). Under a mission that keeps turning (the campaign's yaw oscillation never stops) the
mean excess is a constant share of the weight, which no regression tells from mass. A
seventh disturbance column for it took 10 of the campaign's 15 mass misses within 2 %, but
over 1 s windows it is 0.992 correlated with the spread's column (both follow the yaw
oscillation): the two traded against each other (κ̂ −0.9 and μ̂ −0.4 where about −0.5 and
+0.3 are right), and of the 14 runs it was tried on one crashed and five tracked 1.8-4.3x
worse. Not adopted: these are docs/results/actuators.md's mass misses (all 25 kg quads,
14 of the 15 with r > 1.15).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from companion.geometry import matvec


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


N_DISTURBANCE = 6  # ψ = [d_x, d_y, d_z (N/(m/s)), b_N, b_E (N), κ (the thrust's spread term)]
SPREAD_MAX = 1.0  # -κ: a linear share of the thrust up to all of it
SPREAD_PRIOR_STD = 0.5  # κ's prior spread about zero (the shipped curves give 0 to -0.6)
DRAG_MAX_PER_KG = 2.0  # d <= 2 m (1/s): a drag time constant no shorter than 0.5 s
WIND_FORCE_MAX_G = 0.5  # |b| <= half the (largest admissible) weight


@njit(cache=True)
def drag_regressor(r, v):
    """``R diag(Rᵀ v)``: its columns times D give ``R D Rᵀ v``."""
    out = np.empty((3, 3))
    for k in range(3):
        vb = r[0, k] * v[0] + r[1, k] * v[1] + r[2, k] * v[2]
        for i in range(3):
            out[i, k] = r[i, k] * vb
    return out


@njit(cache=True)
def disturbance_increments(dt, g, v_prev, v, b3_prev, b3, f_mean, spread_mean, drag_prev,
                           drag_now):
    """``[y (3×7 row-major), F (3)]`` over one interval with the disturbance columns:
    ``y_m``, ``−∫R diag(Rᵀv)`` (trapezoidal), ``ΔT e_N``, ``ΔT e_E``, ``−∫D R e3``."""
    base = translational_increments(dt, g, v_prev, v, b3_prev, b3, f_mean)
    p = 1 + N_DISTURBANCE
    out = np.zeros(3 * p + 3)
    for i in range(3):
        out[p * i] = base[i]
        for k in range(3):
            out[p * i + 1 + k] = -0.5 * (drag_prev[i, k] + drag_now[i, k]) * dt
        out[p * i + 6] = -spread_mean * 0.5 * (b3_prev[i] + b3[i]) * dt
        out[3 * p + i] = base[3 + i]
    out[4] = dt
    out[p + 5] = dt
    return out


@njit(cache=True)
def disturbance_fit(theta_m, nu0, n_nu, d_max, b_max):
    """``ψ̂ = ψ₀ − N m̂`` (:meth:`HistoryStack.partial_fit`), the drag projected onto
    [0, d_max], the wind force onto [−b_max, b_max], κ onto [−SPREAD_MAX, 0]."""
    psi = nu0 - n_nu[:, 0] * theta_m
    for i in range(3):
        psi[i] = min(max(psi[i], 0.0), d_max)
    for i in range(3, 5):
        psi[i] = min(max(psi[i], -b_max), b_max)
    psi[5] = min(max(psi[5], -SPREAD_MAX), 0.0)
    return psi


@njit(cache=True)
def disturbance_force(r, v, psi):
    """``F̂_d = −R D̂ Rᵀ v + (b̂_N, b̂_E, 0)`` (N, NED)."""
    out = -matvec(drag_regressor(r, v), psi[:3])
    out[0] += psi[3]
    out[1] += psi[4]
    return out


@njit(cache=True)
def mass_law(mass, dt, s_yy, s_yb, nu0, n_nu, fit, d_max, b_max, k_cl_gamma, gamma, gradient_on,
             y_m, e_v, e_x, c1, lo, hi):
    """One forward-Euler step of the mass law, projected onto [lo, hi], and ψ̂ (when ``fit``,
    the disturbance's least-squares values given m̂, whose share the ICL residual leaves out;
    otherwise ``nu0`` unchanged)."""
    residual = s_yb[0] - s_yy[0, 0] * mass
    psi = nu0  # returned only when ``fit`` (then replaced): no copy in the hot loop
    if fit:
        psi = disturbance_fit(mass, nu0, n_nu, d_max, b_max)
        for k in range(psi.shape[0]):
            residual -= s_yy[0, 1 + k] * psi[k]
    rate = k_cl_gamma * residual
    if gradient_on:
        for i in range(3):
            rate += gamma * y_m[i] * (e_v[i] + c1 * e_x[i])
    return min(max(mass + dt * rate, lo), hi), psi
