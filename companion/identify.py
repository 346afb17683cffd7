"""Identify the thrust curve and the motor lag from a flight log with a known mass.

The estimates of mass and inertia are in the units of the thrust curve (the regressions see
thrust and mass only as their ratio): a real vehicle needs its curve measured once. This fits
it from a ``companion run`` directory's ``flight.tlog`` of a flight whose mass is known (hover
and some climbs and descents), as ``T = T_max ((1 − expo) ū + expo ū²)`` where ``ū`` is the
normalised thrust the companion sent (SET_ATTITUDE_TARGET) passed through a first-order lag
of time constant ``τ`` (the motors'):

    m (g ΔT e3 − Δv) = ∫ T R e3 dt = a ∫ ū R e3 dt + b ∫ ū² R e3 dt,    a = T_max (1 − expo),
                                                                           b = T_max expo

over windows of ``WINDOW_S`` of vehicle time (integrals, no differentiated velocity: the
velocity's noise does not grow), ``a, b >= 0`` by non-negative least squares for each ``τ``
on a grid, and the ``τ`` with the smallest residual. Only airborne samples count
(EXTENDED_SYS_STATE), and only while the companion was sending thrust.

That ``τ`` is the lag from setpoint to thrust, the autopilot's pipeline included. The motor
time constant the estimators need is the lag from the *reported motor outputs* to thrust:
when the log has them (ACTUATOR_OUTPUT_STATUS, SERVO_OUTPUT_RAW) and the airframe's rotor
speed range is known, it is fitted on those instead, ``m (g ΔT e3 − Δv) = κ ∫ Σ ω_i² R e3 dt``
with each ``ω_i`` lagging ``ω_min + u_i (ω_max − ω_min)`` by ``τ`` (``κ`` the rotor constant).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.optimize import nnls

from companion.config import ConfigError
from companion.geometry import quat_to_rotmat
from companion.types import GRAVITY_M_S2

WINDOW_S = 0.25
LAGS_S = np.arange(0.0, 0.2005, 0.0025)  # the τ grid: 0 to 200 ms in 2.5 ms steps
MIN_WINDOWS = 40  # 10 s of airborne flight under the companion's thrust
IN_AIR = 2
SETPOINT_STALE_S = 0.1  # a gap in the setpoints longer than this ends a stretch


@dataclass(frozen=True)
class ThrustCurveFit:
    max_thrust_n: float
    expo: float
    time_constant_s: float
    residual_rms_n: float  # of the window equations, per second of window (N)
    windows: int
    thrust_range: tuple[float, float]  # normalised thrust seen (min, max)
    lag_source: str = "setpoints"  # or "motor outputs"

    def toml(self) -> str:
        return (f"[thrust_curve]\nmax_thrust_n = {self.max_thrust_n:.4g}\n"
                f"expo = {self.expo:.3g}\n\n[controller.belief.motor]\n"
                f"time_constant = {self.time_constant_s:.3g}\n")


@dataclass(frozen=True)
class FlightSamples:
    t_s: np.ndarray  # on the attitude's clock (vehicle time)
    b3_ned: np.ndarray  # R e3 at each sample
    v_ned_m_s: np.ndarray
    thrust: np.ndarray  # normalised thrust sent, held
    valid: np.ndarray  # airborne and under the companion's thrust
    outputs: np.ndarray | None = None  # raw motor outputs reported (held), one column a rotor
    outputs_message: str | None = None


def _tlog_messages(path: Path) -> tuple[list, list, list, list, list, str | None]:
    """The rows the fit reads, in the log's order: attitudes ``(t, q)``, velocities
    ``(t, v)``, the companion's thrust setpoints ``(t, thrust)``, landed states ``(index of
    the next attitude, state)``, motor outputs ``(t, u...)`` and the outputs' message."""
    import companion.mavlink  # noqa: F401  (MAVLink 2 before pymavlink loads)
    from pymavlink import mavutil

    log = mavutil.mavlink_connection(str(path))
    att, pos, sp, landed, outs = [], [], [], [], []
    out_kind = None
    while True:
        try:
            msg = log.recv_match(type=["ATTITUDE_QUATERNION", "LOCAL_POSITION_NED",
                                       "SET_ATTITUDE_TARGET", "EXTENDED_SYS_STATE",
                                       "ACTUATOR_OUTPUT_STATUS", "SERVO_OUTPUT_RAW"])
        except Exception as exc:  # noqa: BLE001 - a truncated or foreign file
            raise ConfigError(f"{path}: not a readable telemetry log ({exc})") from None
        if msg is None:
            break
        kind = msg.get_type()
        if kind == "ATTITUDE_QUATERNION":
            att.append((msg.time_boot_ms / 1000.0, msg.q1, msg.q2, msg.q3, msg.q4))
        elif kind == "LOCAL_POSITION_NED":
            pos.append((msg.time_boot_ms / 1000.0, msg.vx, msg.vy, msg.vz))
        elif kind == "SET_ATTITUDE_TARGET" and msg.get_srcComponent() != 1:  # ours, not echoes
            sp.append((msg.time_boot_ms / 1000.0, msg.thrust))
        elif kind == "EXTENDED_SYS_STATE":
            landed.append((len(att), msg.landed_state))
        elif kind == "ACTUATOR_OUTPUT_STATUS":
            out_kind = kind
            outs.append((msg.time_usec / 1e6, *msg.actuator[:8]))
        elif kind == "SERVO_OUTPUT_RAW":
            out_kind = kind
            outs.append((msg.time_usec / 1e6, *[getattr(msg, f"servo{i}_raw")
                                                for i in range(1, 9)]))
    log.close()
    return att, pos, sp, landed, outs, out_kind


def _in_air(n: int, landed: list) -> np.ndarray:
    """Whether each of ``n`` attitude samples was in the air, from the landed states."""
    in_air = np.zeros(n, dtype=bool)
    state, marks = 0, iter(landed)
    mark = next(marks, None)
    for k in range(n):
        while mark is not None and mark[0] <= k:
            state = mark[1]
            mark = next(marks, None)
        in_air[k] = state == IN_AIR
    return in_air


def read_tlog(path: str | Path) -> FlightSamples:
    """The samples the fit needs, from a ``flight.tlog``."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: no such flight log")
    att, pos, sp, landed, outs, out_kind = _tlog_messages(path)
    if len(att) < 10 or len(pos) < 10 or len(sp) < 10:
        raise ConfigError(f"{path}: too few samples (attitude {len(att)}, position {len(pos)}, "
                          f"thrust setpoints {len(sp)}): a rate-mode flight is needed")
    att = np.array(sorted(att))
    t = att[:, 0]
    keep = np.concatenate([[True], np.diff(t) > 0])  # repeated timestamps
    att, t = att[keep], t[keep]
    b3 = np.array([quat_to_rotmat(np.asarray(q, dtype=float))[:, 2] for q in att[:, 1:]])
    pos = np.array(sorted(pos))
    v = np.stack([np.interp(t, pos[:, 0], pos[:, 1 + i]) for i in range(3)], axis=1)
    sp = np.array(sorted(sp))
    idx = np.searchsorted(sp[:, 0], t + 1e-6, side="right") - 1  # the setpoint in force
    thrust = np.where(idx >= 0, sp[np.maximum(idx, 0), 1], np.nan)
    fresh = (idx >= 0) & (t - sp[np.maximum(idx, 0), 0] <= SETPOINT_STALE_S)
    in_air = _in_air(len(t), landed)
    held = None
    if outs:
        outs = np.array(sorted(outs))
        j = np.maximum(np.searchsorted(outs[:, 0], t + 1e-6, side="right") - 1, 0)
        held = outs[j, 1:]
    return FlightSamples(t, b3, v, thrust, fresh & in_air & np.isfinite(thrust), held,
                         out_kind)


def _lagged(u: np.ndarray, t: np.ndarray, tau: float) -> np.ndarray:
    if tau <= 0.0:
        return u.copy()
    out = np.empty_like(u)
    out[0] = u[0]
    for k in range(1, len(u)):
        a = 1.0 - np.exp(-(t[k] - t[k - 1]) / tau)
        out[k] = out[k - 1] + a * (u[k - 1] - out[k - 1])  # u held over the interval
    return out


def _windows(samples: FlightSamples, mass_kg: float, u_bar: np.ndarray,
             u_bar2: np.ndarray | None = None):
    """Rows of ``m (g ΔT e3 − Δv) = a X1 + b X2`` over the valid stretches (``X2`` from
    ``u_bar²``, or from ``u_bar2`` when given)."""
    sq = u_bar ** 2 if u_bar2 is None else u_bar2
    t, b3, v, ok = samples.t_s, samples.b3_ned, samples.v_ned_m_s, samples.valid
    lhs, x1, x2 = [], [], []
    k = 0
    while k < len(t) - 1:
        if not ok[k]:
            k += 1
            continue
        start = k
        i1 = np.zeros(3)
        i2 = np.zeros(3)
        while k < len(t) - 1 and ok[k + 1] and t[k] - t[start] < WINDOW_S:
            dt = t[k + 1] - t[k]
            mean_b3 = 0.5 * (b3[k] + b3[k + 1])
            i1 += 0.5 * (u_bar[k] + u_bar[k + 1]) * mean_b3 * dt  # trapezoidal, as b3
            i2 += 0.5 * (sq[k] + sq[k + 1]) * mean_b3 * dt
            k += 1
        duration = t[k] - t[start]
        if duration >= WINDOW_S - 1e-9:
            y = GRAVITY_M_S2 * duration * np.array([0.0, 0.0, 1.0]) - (v[k] - v[start])
            lhs.append(mass_kg * y)
            x1.append(i1)
            x2.append(i2)
        else:
            k += 1
    if not lhs:
        return np.zeros(0), np.zeros((0, 2))
    return np.concatenate(lhs), np.stack([np.concatenate(x1), np.concatenate(x2)], axis=1)


def fit_motor_lag(samples: FlightSamples, mass_kg: float, speed_range_rad_s: tuple[float, float],
                  output_range: tuple[float, float], rotors: int) -> float:
    """``τ`` from the reported motor outputs (see the module's docstring)."""
    lo, hi = output_range
    w_min, w_max = speed_range_rad_s
    u = np.clip((samples.outputs[:, :rotors] - lo) / (hi - lo), 0.0, 1.0)
    # The report in force at t_k was computed then (PX4 stamps actuator outputs when they
    # are computed) and holds over (t_k, t_{k+1}], as _lagged holds sample k.
    target = w_min + u * (w_max - w_min)
    best = None
    for tau in LAGS_S:
        speeds = np.stack([_lagged(target[:, i], samples.t_s, tau) for i in range(rotors)],
                          axis=1)
        b, a = _windows(samples, mass_kg, np.zeros(len(speeds)), np.sum(speeds ** 2, axis=1))
        coef, resid = nnls(a[:, 1:], b)
        if best is None or resid < best[0]:
            best = (resid, tau)
    return float(best[1])


def fit_thrust_curve(samples: FlightSamples, mass_kg: float, airframe=None,
                     output_range: tuple[float, float] | None = None) -> ThrustCurveFit:
    """The thrust curve from the setpoints; the motor lag from the outputs when the log has
    them and ``airframe`` (the belief: rotor count and speed range) is given."""
    if not mass_kg > 0.0:
        raise ConfigError(f"--mass: expected a positive mass in kg, got {mass_kg}")
    best = None
    for tau in LAGS_S:
        u_bar = _lagged(np.nan_to_num(samples.thrust), samples.t_s, tau)
        b, a = _windows(samples, mass_kg, u_bar)
        if len(b) < 3 * MIN_WINDOWS:
            raise ConfigError(f"only {len(b) // 3} windows of {WINDOW_S:g} s airborne under the "
                              f"companion's thrust (at least {MIN_WINDOWS} needed): fly longer")
        coef, resid = nnls(a, b)
        if best is None or resid < best[0]:
            best = (resid, tau, coef, len(b) // 3)
    resid, tau, (lin, quad), n = best
    t_max = lin + quad
    if not t_max > 0.0:
        raise ConfigError("the fit found no thrust: is the mass right, and did the flight climb?")
    u = samples.thrust[samples.valid]
    source = "setpoints"
    if airframe is not None and samples.outputs is not None:
        if output_range is None:  # as the autopilots report them (companion.daemon.autopilots)
            output_range = ((0.0, 1.0) if samples.outputs_message == "ACTUATOR_OUTPUT_STATUS"
                            else (1000.0, 2000.0))
        m = airframe.motor
        tau = fit_motor_lag(samples, mass_kg, (m.speed_min_rad_s, m.speed_max_rad_s),
                            output_range, airframe.rotor_count)
        source = "motor outputs"
    return ThrustCurveFit(float(t_max), float(quad / t_max), float(tau),
                          float(resid / np.sqrt(3 * n) / WINDOW_S), n,
                          (float(u.min()), float(u.max())), source)
