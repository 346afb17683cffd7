"""Compiled truth model of a multirotor: rigid body, rotors, drag, ground; fixed-step RK4.

State vector ``x`` (float64), with ``n`` rotors::

    x[0:3]    p_ned_m         position of the centre of mass
    x[3:6]    v_ned_m_s       its velocity
    x[6:10]   q_ned_frd       attitude, (w, x, y, z), body to world
    x[10:13]  omega_frd_rad_s body rates
    x[13:13+n]      rotor speeds (rad/s, >= 0)
    x[13+n:13+2n]   armature currents (A), DC drive model only

Equations (NED, body FRD, centre of mass as the body origin):

    ṗ = v
    m v̇ = m g e3 + R (F_rotor + F_drag + F_aero) + F_ext,   F_rotor = (0, 0, −Σ ε_i k_f ω_i²)
    q̇ = ½ q ⊗ (0, Ω)
    J Ω̇ = M − Ω × J Ω,   M = Σ r_i × (0, 0, −ε_i k_f ω_i²) + (0, 0, Σ s_i ε_i k_m ω_i²)
    F_drag = −D Rᵀ (v − v_wind)                 (linear drag, body axes)

``F_aero`` and its moments (rotor drag, axial inflow, translational lift, blade flapping,
parasitic drag, ground effect) are the airframe's :class:`companion.types.Aerodynamics`,
each rotor's force acting at the rotor (``r_i × f_i``); all zero by default.

with ε_i the rotor efficiency (1 healthy; a failed motor 0), s_i its spin sign and r_i its
position from the centre of mass. A rotor's thrust may have a linear term, ``k_f ω² +
k_lin ω`` (its drag torque keeps the ratio ``k_m/k_f`` to it: ``prm`` holds the quadratic
coefficients of both), as identified thrust curves of small rotors have
(:class:`companion.types.MotorModel`'s ``thrust_linear``). Rotors follow either a first-order lag toward the commanded speed,
``ω̇ = (ω_cmd − ω)/τ`` with ``τ = τ_up`` speeding up and ``τ_down`` slowing down (an ESC
drives a rotor up but, without active braking, lets drag slow it), or seed 004's armature-controlled DC drive
(eqs. 3.10-3.12: ``L i̇ + R i + k_e ω = V``, ``J_r ω̇ = k_t i − b ω − k_m ω²``) fed by the
voltage an ESC applies to reach the commanded speed.

The ground is the plane z = 0. A vehicle that reaches it with the net force pressing it down
rests there: velocity and rates zero, attitude levelled at its yaw (the landing gear). When
the rotors lift more than the weight it takes off from rest.

Everything runs inside one compiled call per control period (:func:`step`), so the control
loop pays one Python call, not one per physics step.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from companion.geometry import quat_to_rotmat

MOTOR_FIRST_ORDER = 0
MOTOR_DC = 1

# Indices into the scalar parameter vector ``prm``.
P_MASS = 0
P_GRAVITY = 1
P_KF = 2
P_KM = 3
P_W_MIN = 4
P_W_MAX = 5
P_TAU = 6
P_DC_R = 7
P_DC_L = 8
P_DC_KT = 9
P_DC_KE = 10
P_DC_B = 11
P_DC_JR = 12
P_DC_VMAX = 13
P_AERO = 14  # 1: the aerodynamic terms below are on
P_KD = 15  # rotor drag (H-force)
P_KZ = 16  # axial inflow
P_KH = 17  # translational lift
P_KFLAP = 18  # blade flapping moment
P_CD = 19  # parasitic drag, three values (body x, y, z)
P_GE_R = 22  # rotor radius for ground effect (0: off)
P_KF_LINEAR = 23  # the thrust's linear term: T = P_KF ω² + P_KF_LINEAR ω
P_TAU_DOWN = 24  # the first-order lag while a rotor slows down (P_TAU while it speeds up)
P_SUPPLY = 25  # the pack's voltage over the one the rotor figures hold at (1: nominal)
N_PRM = 26

STATE_BASE = 13


@njit(cache=True)
def _derivative(x, rotor_target, prm, motor_model, j, j_inv, r_rotor, spin, eff, drag,
                wind_v, f_ext, out):
    """Write ẋ into ``out``; ``rotor_target`` is ω_cmd (first order) or V (DC).

    Written in scalars: this runs four times per physics step, and avoiding small-array
    allocations here is most of the simulator's speed.
    """
    n = spin.shape[0]
    m = prm[P_MASS]
    kf = prm[P_KF]
    km = prm[P_KM]
    k_lin = prm[P_KF_LINEAR]
    qw, qx, qy, qz = x[6], x[7], x[8], x[9]
    wx, wy, wz = x[10], x[11], x[12]
    r00 = 1.0 - 2.0 * (qy * qy + qz * qz)
    r01 = 2.0 * (qx * qy - qw * qz)
    r02 = 2.0 * (qx * qz + qw * qy)
    r10 = 2.0 * (qx * qy + qw * qz)
    r11 = 1.0 - 2.0 * (qx * qx + qz * qz)
    r12 = 2.0 * (qy * qz - qw * qx)
    r20 = 2.0 * (qx * qz - qw * qy)
    r21 = 2.0 * (qy * qz + qw * qx)
    r22 = 1.0 - 2.0 * (qx * qx + qy * qy)

    # Air-relative velocity in body axes (Rᵀ v_air).
    ax_ = x[3] - wind_v[0]
    ay_ = x[4] - wind_v[1]
    az_ = x[5] - wind_v[2]
    vbx = r00 * ax_ + r10 * ay_ + r20 * az_
    vby = r01 * ax_ + r11 * ay_ + r21 * az_
    vbz = r02 * ax_ + r12 * ay_ + r22 * az_

    fbx = -drag[0] * vbx
    fby = -drag[1] * vby
    fbz = -drag[2] * vbz
    mx = 0.0
    my = 0.0
    mz = 0.0
    aero = prm[P_AERO] > 0.0
    ground_gain = _ground_effect(x, prm) if aero else 1.0
    for i in range(n):
        w = x[STATE_BASE + i]
        rx, ry, rz = r_rotor[i, 0], r_rotor[i, 1], r_rotor[i, 2]
        t_i = eff[i] * (kf * w + k_lin) * w * ground_gain
        f_x = 0.0
        f_y = 0.0
        f_z = 0.0
        if aero:  # the rotor's own air-relative velocity, v_b + Ω × r_i
            vx = vbx + wy * rz - wz * ry
            vy = vby + wz * rx - wx * rz
            vz = vbz + wx * ry - wy * rx
            t_i += prm[P_KH] * (vx * vx + vy * vy)
            f_x = -prm[P_KD] * w * vx
            f_y = -prm[P_KD] * w * vy
            f_z = -prm[P_KZ] * w * vz
            k = prm[P_KFLAP] * w  # e3 × v = (−v_y, v_x, 0)
            mx -= k * vy
            my += k * vx
        f_z -= t_i
        fbx += f_x
        fby += f_y
        fbz += f_z
        # r_i × f_i
        mx += ry * f_z - rz * f_y
        my += rz * f_x - rx * f_z
        mz += rx * f_y - ry * f_x + spin[i] * eff[i] * km * (w + k_lin / kf) * w
    if aero:
        speed = math.sqrt(vbx * vbx + vby * vby + vbz * vbz)
        fbx -= prm[P_CD] * vbx * speed
        fby -= prm[P_CD + 1] * vby * speed
        fbz -= prm[P_CD + 2] * vbz * speed

    out[0] = x[3]
    out[1] = x[4]
    out[2] = x[5]
    out[3] = (r00 * fbx + r01 * fby + r02 * fbz + f_ext[0]) / m
    out[4] = (r10 * fbx + r11 * fby + r12 * fbz + f_ext[1]) / m
    out[5] = prm[P_GRAVITY] + (r20 * fbx + r21 * fby + r22 * fbz + f_ext[2]) / m
    # q̇ = ½ q ⊗ (0, Ω)
    out[6] = 0.5 * (-qx * wx - qy * wy - qz * wz)
    out[7] = 0.5 * (qw * wx + qy * wz - qz * wy)
    out[8] = 0.5 * (qw * wy - qx * wz + qz * wx)
    out[9] = 0.5 * (qw * wz + qx * wy - qy * wx)
    # J Ω̇ = M − Ω × JΩ
    hx = j[0, 0] * wx + j[0, 1] * wy + j[0, 2] * wz
    hy = j[1, 0] * wx + j[1, 1] * wy + j[1, 2] * wz
    hz = j[2, 0] * wx + j[2, 1] * wy + j[2, 2] * wz
    tx = mx - (wy * hz - wz * hy)
    ty = my - (wz * hx - wx * hz)
    tz = mz - (wx * hy - wy * hx)
    out[10] = j_inv[0, 0] * tx + j_inv[0, 1] * ty + j_inv[0, 2] * tz
    out[11] = j_inv[1, 0] * tx + j_inv[1, 1] * ty + j_inv[1, 2] * tz
    out[12] = j_inv[2, 0] * tx + j_inv[2, 1] * ty + j_inv[2, 2] * tz

    if motor_model == MOTOR_FIRST_ORDER:
        for i in range(n):
            change = rotor_target[i] - x[STATE_BASE + i]
            out[STATE_BASE + i] = change / (prm[P_TAU] if change >= 0.0 else prm[P_TAU_DOWN])
    else:
        for i in range(n):
            w = x[STATE_BASE + i]
            cur = x[STATE_BASE + n + i]
            out[STATE_BASE + i] = (prm[P_DC_KT] * cur - prm[P_DC_B] * w - km * w * w) / prm[P_DC_JR]
            out[STATE_BASE + n + i] = (rotor_target[i] - prm[P_DC_R] * cur
                                       - prm[P_DC_KE] * w) / prm[P_DC_L]


@njit(cache=True)
def _ground_effect(x, prm):
    """Thrust gain in ground effect (Cheeseman and Bennett): 1 / (1 − (R / 4h)²), h >= R."""
    radius = prm[P_GE_R]
    if radius <= 0.0:
        return 1.0
    h = max(-x[2], radius)
    ratio = radius / (4.0 * h)
    return 1.0 / (1.0 - ratio * ratio)


@njit(cache=True)
def _net_down_force(x, prm, eff, drag, wind_v, f_ext):
    """Vertical (down-positive) net force on the vehicle at state ``x`` (at rest: the
    aerodynamic terms but ground effect vanish)."""
    n = eff.shape[0]
    r = quat_to_rotmat(x[6:10])
    thrust = 0.0
    gain = _ground_effect(x, prm) if prm[P_AERO] > 0.0 else 1.0
    for i in range(n):
        w = x[STATE_BASE + i]
        thrust += eff[i] * (prm[P_KF] * w + prm[P_KF_LINEAR]) * w * gain
    v_air_b = r.T @ (x[3:6] - wind_v)
    f_body = np.empty(3)
    f_body[0] = -drag[0] * v_air_b[0]
    f_body[1] = -drag[1] * v_air_b[1]
    f_body[2] = -drag[2] * v_air_b[2] - thrust
    return prm[P_MASS] * prm[P_GRAVITY] + (r @ f_body)[2] + f_ext[2]


@njit(cache=True)
def _rest_on_ground(x):
    """Zero the motion and level the attitude, keeping the yaw."""
    q = x[6:10]
    yaw = math.atan2(2.0 * (q[0] * q[3] + q[1] * q[2]), 1.0 - 2.0 * (q[2] * q[2] + q[3] * q[3]))
    x[2] = 0.0
    x[3:6] = 0.0
    x[6] = math.cos(0.5 * yaw)
    x[7] = 0.0
    x[8] = 0.0
    x[9] = math.sin(0.5 * yaw)
    x[10:13] = 0.0


@njit(cache=True)
def rotor_targets(u, prm, motor_model, n):
    """ω_cmd (first order) or the ESC voltage (DC) for normalised commands ``u``. An ESC
    drives its motor with a duty cycle of the pack's voltage, so both scale with the supply
    ratio ``P_SUPPLY`` (a sagging pack: less speed, ω² less thrust, for the same command)."""
    out = np.empty(n)
    supply = prm[P_SUPPLY]
    for i in range(n):
        ui = min(max(u[i], 0.0), 1.0)
        w = prm[P_W_MIN] + ui * (prm[P_W_MAX] - prm[P_W_MIN])
        if motor_model == MOTOR_FIRST_ORDER:
            out[i] = w * supply
        else:
            torque = prm[P_DC_B] * w + prm[P_KM] * w * w
            v = prm[P_DC_R] * torque / prm[P_DC_KT] + prm[P_DC_KE] * w
            out[i] = min(max(v, 0.0), prm[P_DC_VMAX]) * supply
    return out


@njit(cache=True)
def step(x, u, n_steps, dt, prm, motor_model, j, j_inv, r_rotor, spin, eff, drag, wind_v,
         f_ext):
    """Advance ``x`` in place by ``n_steps`` RK4 steps of ``dt`` with commands ``u`` held.

    Returns ``(landed, impact_speed_m_s)``: whether the vehicle rests on the ground at the
    end, and the largest downward speed with which it touched the ground during the call.
    """
    n = spin.shape[0]
    target = rotor_targets(u, prm, motor_model, n)
    size = x.shape[0]
    k1 = np.empty(size)
    k2 = np.empty(size)
    k3 = np.empty(size)
    k4 = np.empty(size)
    tmp = np.empty(size)
    impact = 0.0
    landed = False
    for _ in range(n_steps):
        _derivative(x, target, prm, motor_model, j, j_inv, r_rotor, spin, eff, drag, wind_v,
                    f_ext, k1)
        for i in range(size):
            tmp[i] = x[i] + 0.5 * dt * k1[i]
        _derivative(tmp, target, prm, motor_model, j, j_inv, r_rotor, spin, eff, drag, wind_v,
                    f_ext, k2)
        for i in range(size):
            tmp[i] = x[i] + 0.5 * dt * k2[i]
        _derivative(tmp, target, prm, motor_model, j, j_inv, r_rotor, spin, eff, drag, wind_v,
                    f_ext, k3)
        for i in range(size):
            tmp[i] = x[i] + dt * k3[i]
        _derivative(tmp, target, prm, motor_model, j, j_inv, r_rotor, spin, eff, drag, wind_v,
                    f_ext, k4)
        for i in range(size):
            x[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
        qn = math.sqrt(x[6] * x[6] + x[7] * x[7] + x[8] * x[8] + x[9] * x[9])
        for i in range(6, 10):
            x[i] /= qn
        for i in range(n):
            # Speeds cannot go negative (no reversible ESCs) nor above the motor's limit.
            x[STATE_BASE + i] = min(max(x[STATE_BASE + i], 0.0), prm[P_W_MAX])
        landed = False
        if x[2] >= 0.0:
            impact = max(impact, x[5])
            x[2] = 0.0
            if _net_down_force(x, prm, eff, drag, wind_v, f_ext) >= 0.0:
                _rest_on_ground(x)
                landed = True
            elif x[5] > 0.0:
                x[5] = 0.0
    return landed, impact


@njit(cache=True)
def state_derivative(x, u, prm, motor_model, j, j_inv, r_rotor, spin, eff, drag, wind_v, f_ext):
    """ẋ at ``x`` (for the accelerometer's specific force and for tests)."""
    out = np.empty(x.shape[0])
    target = rotor_targets(u, prm, motor_model, spin.shape[0])
    _derivative(x, target, prm, motor_model, j, j_inv, r_rotor, spin, eff, drag, wind_v, f_ext,
                out)
    return out
