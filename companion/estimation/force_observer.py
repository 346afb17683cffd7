"""Fast observers of the force and the moment the model leaves out, and the share of them a
controller compensates while its parameter estimates catch up.

The model is the controller's own, ``m̂ v̇ = m̂ g e3 − f R e3 + d`` (NED, N): ``d`` is
whatever the estimated mass and disturbance fit do not explain. Its estimate is the
first-order low-pass (rate ``λ``, 1/s) of the residual of each control interval,

    d̂ ← d̂ + min(1, λ Δt) (m̂ (Δv/Δt − g e3) + f̄ b̄3 − d̂),

with ``f̄`` the mean thrust applied over the interval (the controller's rebuilt wrench) and
``b̄3`` the mean of ``R e3`` at its ends. It is the momentum observer of the disturbance-
force estimators (seed 001 estimates such a force ``b`` adaptively, through the tracking
error): here the residual is measured directly, so its rate is a bandwidth, not a gain.
Because it works on increments, a step of ``m̂`` moves the residual, not ``d̂``.

Why a controller with a mass estimate needs it: a sudden payload is a step of ``d``
(``Δm g`` downward) that the mass estimate absorbs only once its history stack has seen
the change (about a second and a half: three disagreeing windows, then a refill). Until
then the position loop alone holds the vehicle, and its stiffness is set for tracking, not
for a step of half the weight: a 1.30 kg quad taking +0.62 kg sank 1.26 m with ICL and
1.16 m with MRAC. The compensation (:func:`transient_force`) is ``d̂`` less what the
controller already compensates (its disturbance fit), through a dead zone of a few percent
of the weight: in steady flight the estimates explain the forces and nothing is added (the
loop, its margins and its gradient terms are those without the observer); after a pickup it
holds altitude, and it fades as the mass estimate takes over, since the residual is then
explained. The regressions learn from the thrust actually applied, which includes the
compensation, so the estimates stay unbiased.

The moment observer does the same for the rotational model (roll and pitch):
``τ̂ ← τ̂ + min(1, λ Δt)(Ĵ ΔΩ/Δt + Ω̄ × ĴΩ̄ − M̄ − τ̂)``, ``M̄`` the moment the model says
acted (the rebuilt rotor moment, the estimated centre of mass's lever arm, the damping). An
off-centre payload moves the centre of mass at once, and the inertia stack sees it only
after its restart and refill: a Crazyflie whose attitude loop is slowed for its 72 ms motors
(``k_R`` 0.44 mN m/rad) took a +13 % payload 5 % of an arm off-centre (a 0.25 mm shift of
the centre of mass), tilted 7 degrees and flew 13 arm lengths away before the estimate
caught up; the geometric law with the same belief did the same. With the moment observer
it stays within 8 arm lengths and finishes. A +50 % payload 7 % of an arm off moves the
Crazyflie's centre of mass 1.1 mm, 0.5 mN m about it: more than its ``k_R`` holds at a
radian, so the bound is 120 degrees' worth (at 30 degrees, with the observer at the attitude
loop's frequency and a quarter of 1/τ, such payloads pitched it 20 degrees within 0.25 s and
it struck the ground from 0.41 m). Its bandwidth is 3 times the attitude loop's natural
frequency, at most 2/τ; its dead zone the moment ``k_R`` holds at 1 degree: relative to the
loop, not to the vehicle's size, so that only what would tilt the vehicle is compensated.

The moment's compensation is asked with a lead through the rotors' lag
(:func:`lag_lead`): the rotors make the first-order lag (the belief's ``τ``) of what is
asked, so asking ``m + τ ṁ`` makes ``m``, and the moment made follows the observer instead of
the observer lagged again by ``τ``. Without it, a 72 ms Crazyflie's payload moment tilted it
20-30 degrees in the 0.3 s the observer and then the rotors took, while it fell from 0.41 m:
of the pickup campaign's 200 Crazyflie runs 20 were lost and 40 touched the ground; with it 6
and 31 (median sag 6.4 arm lengths instead of 11.7). The force's compensation is not led: it
moved nothing (9 lost), its lead along b3 only adding thrust noise.

Consistency: only the share of the moment beyond the dead zone whose sign has held is
compensated (:func:`consistent_share`: per axis ``|⟨m⟩| / ⟨|m|⟩``, the means low-passed
MOMENT_CONSISTENCY_RATIO times slower than the observer). A payload's moment is a step and
keeps its sign: all of it is compensated from its first sample, and the pickup campaign's
runs fly as before (Crazyflie 2 of 200 lost and 30 touched, the other four airframes none,
their sag and RMSE unchanged to 0.1 % of an arm). What the observer sees of an unmodelled
input delay is the delay's own moment error, an oscillation at the attitude loop's
crossover about zero: compensated, it fed the ringing. At 30 ms of extra delay (the
geometric law's margin, tools/bench/margins.py) the Typhoon H480's roll rate swung
8 rad/s with it, 2.4 with the geometric law; with the share it peaks at 2.3 rad/s and
settles to 0.5, and its delay margin is 30 ms instead of 28. A lower bandwidth did not do it: 25-45/s all failed at 30 ms,
20/s passed, and the Crazyflie's pickups need 3 times its attitude loop's frequency.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# The observer's bandwidth, as a multiple of the position loop's vertical natural frequency
# sqrt(k_x,z / m̂) (faster than the loop it helps, or it adds nothing), and at most this
# multiple of the rotors' bandwidth 1/τ: its residual is built from the applied thrust (the
# lag model's), so it sees a pickup at once and need not wait for the rotors, but it holds
# the lag model's error, which far beyond 1/τ it would feed back. Measured on the pickup
# campaign's 200 Crazyflie runs (72 ms rotors, the loop at 1.8 rad/s), with the moment
# observer below: 4x the loop capped at a quarter of 1/τ (3.5 rad/s) lost 96 of them (44
# more touched the ground), 4x capped at 1/τ (7.1 rad/s) 42 (37), 8x (13.9 rad/s) 31 (23);
# with the mass fall-back and the inertia memory, 30 at 4x and 31 at 8x: it stays 4x. That
# is below 1/τ on every vehicle whose loops are slowed for their motors (at most 0.53/τ);
# the cap acts on the moment observer, at 3x an attitude loop slowed to ω τ = 0.4 (1.2/τ).
# Held at 1/τ (13.9 rad/s instead of 16.8) it lost 30 of those 200 runs, at 2/τ 23; the
# actuator campaign unchanged (ICL 499 of 500 ok, run 184 crashing where the geometric law
# does; inertia within 10 % in 409 runs, mass within 2 % in 474).
FORCE_OBSERVER_LOOP_RATIO = 4.0
FORCE_OBSERVER_LAG_FRACTION = 2.0
# The compensation's dead zone and its bound, of the estimated weight m̂ g.
FORCE_DEADZONE_OF_WEIGHT = 0.03
FORCE_MAX_OF_WEIGHT = 1.0
# The moment observer (roll and pitch): its bandwidth, of the attitude loop's natural frequency
# sqrt(k_R / J) (capped as the force's), and its compensation's dead zone and bound, as the
# moment the attitude loop's k_R holds at this error (rad).
MOMENT_OBSERVER_LOOP_RATIO = 3.0
MOMENT_DEADZONE_RAD = math.radians(1.0)
MOMENT_MAX_RAD = math.radians(120.0)
# The share of the observed moment compensated follows its sign's consistency over a
# low-pass this many times slower than the observer (module notes, "Consistency").
MOMENT_CONSISTENCY_RATIO = 10.0


def observer_rate_per_s(loop_rad_s: float, ratio: float, motor_time_constant_s: float) -> float:
    """An observer's default bandwidth λ (1/s): ``ratio`` times the natural frequency of the
    loop it serves, at most :data:`FORCE_OBSERVER_LAG_FRACTION` times the rotors' bandwidth."""
    rate = ratio * loop_rad_s
    if motor_time_constant_s > 0.0:
        rate = min(rate, FORCE_OBSERVER_LAG_FRACTION / motor_time_constant_s)
    return rate


@njit(cache=True)
def observe_force(d_hat, rate, dt, mass, g, v_prev, v, b3_prev, b3_now, f_applied):
    """``d̂`` after one control interval (see the module's notes); unchanged if the
    interval's data are not finite."""
    step = min(1.0, rate * dt)
    out = d_hat.copy()
    for i in range(3):
        residual = (mass * ((v[i] - v_prev[i]) / dt - (g if i == 2 else 0.0))
                    + f_applied * 0.5 * (b3_prev[i] + b3_now[i]))
        if not math.isfinite(residual):
            return d_hat.copy()
        out[i] += step * (residual - d_hat[i])
    return out


@njit(cache=True)
def force_after(d_hat, rate, landed, interval_ok, dt, mass, g, v_prev, v, b3_prev, b3_now,
                f_applied):
    """The observer's state after a control step: cleared on the ground (the ground's
    reaction is no force to compensate) or with no observer (``rate`` 0), held over a gap
    (``interval_ok`` false), else :func:`observe_force`."""
    if landed or rate == 0.0:
        return np.zeros(3)
    if not interval_ok:
        return d_hat.copy()
    return observe_force(d_hat, rate, dt, mass, g, v_prev, v, b3_prev, b3_now, f_applied)


@njit(cache=True)
def transient_force(d_hat, f_compensated, deadzone_n, max_n):
    """The force (NED, N) to add to the thrust vector: the observed force less what is
    already compensated, shrunk by ``deadzone_n`` along its direction and bounded by
    ``max_n``."""
    out = d_hat - f_compensated
    norm = math.sqrt(out[0] * out[0] + out[1] * out[1] + out[2] * out[2])
    if not norm > deadzone_n:
        return np.zeros(3)
    scale = min(norm - deadzone_n, max_n) / norm
    return out * scale


@njit(cache=True)
def lag_lead(value, value_prev, tau_s, dt):
    """``τ (value − value_prev) / Δt``: added to what is asked of rotors of first-order lag
    ``τ`` (s), it makes them give ``value`` rather than its lag (the module's notes)."""
    return tau_s * (value - value_prev) / dt


@njit(cache=True)
def consistent_share(value, signed_mean, abs_mean, rate, dt):
    """``(share, signed_mean, abs_mean)``: ``value`` scaled per axis by how consistent its
    sign has been, ``|⟨v⟩| / ⟨|v|⟩`` with ``⟨·⟩`` the low-pass at ``rate`` (1/s) including
    this sample, and the two means after it. A step keeps its sign (share 1 from its first
    sample); an oscillation about zero averages out (share about ``rate / ω``)."""
    step = min(1.0, rate * dt)
    share = np.zeros(value.shape[0])
    new_signed = signed_mean + step * (value - signed_mean)
    new_abs = abs_mean + step * (np.abs(value) - abs_mean)
    for i in range(value.shape[0]):
        if new_abs[i] > 0.0:
            share[i] = value[i] * abs(new_signed[i]) / new_abs[i]
    return share, new_signed, new_abs


@njit(cache=True)
def observe_moment(tau_hat, rate, dt, inertia, omega_prev, omega, moment_model):
    """``τ̂`` (roll and pitch; yaw stays 0) after one control interval: the low-pass of
    ``Ĵ ΔΩ/Δt + Ω̄ × ĴΩ̄ − M̄``, the rotational model's residual with ``M̄`` the moment the
    model says acted about the centre of mass (``moment_model``: the applied moment, the
    estimated offset's lever arm and damping); unchanged if not finite."""
    step = min(1.0, rate * dt)
    mean = 0.5 * (omega_prev + omega)
    jw = inertia @ mean
    accel = inertia @ ((omega - omega_prev) / dt)
    out = tau_hat.copy()
    gyroscopic = (mean[1] * jw[2] - mean[2] * jw[1], mean[2] * jw[0] - mean[0] * jw[2])
    for i in range(2):
        residual = accel[i] + gyroscopic[i] - moment_model[i]
        if not math.isfinite(residual):
            return tau_hat.copy()
        out[i] += step * (residual - tau_hat[i])
    out[2] = 0.0
    return out
