"""Sensor models between the truth and the controller: IMU and position/velocity fixes.

- Gyro: ``ω_meas = ω + b_g + n``, ``n ~ N(0, gyro_noise_std²)`` per sample (rad/s), bias
  random walk ``b_g += gyro_bias_walk √dt N(0, 1)`` (rad/s/√s).
- Accelerometer: specific force ``Rᵀ(a − g e3)`` plus white noise and its own bias walk.
- Attitude: the truth rotated by a small random rotation of ``attitude_noise_std`` (rad) per
  axis, standing in for an attitude estimator's error.
- Position and velocity: white noise (``position_noise_std`` m, ``velocity_noise_std`` m/s)
  and a transport delay ``latency_s``, like motion capture or GNSS.

Each sensor is sampled at its own rate (held between samples). Latency is rounded to whole
sensor samples of the position/velocity rate. All noise comes from one seeded generator, so a
run is reproducible.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from companion.geometry import quat_multiply, rotvec_to_quat
from companion.types import VehicleState


@dataclass(frozen=True)
class SensorConfig:
    gyro_noise_std: float = 0.0  # rad/s
    gyro_bias_walk: float = 0.0  # rad/s/√s
    accel_noise_std: float = 0.0  # m/s²
    accel_bias_walk: float = 0.0  # m/s²/√s
    attitude_noise_std: float = 0.0  # rad
    position_noise_std: float = 0.0  # m
    velocity_noise_std: float = 0.0  # m/s
    latency_s: float = 0.0
    accelerometer: bool = False  # report the specific force in the state
    imu_rate_hz: float | None = None  # None: every control step
    position_rate_hz: float | None = None
    motor_outputs: bool = True  # the state carries the motor outputs (as an autopilot reports)
    velocity: bool = True  # False: positions only (motion capture); the velocity reads zero


# The sampler's memory (Sensors._mem): the previous sample's time, the ring of delayed
# fixes, the biases and the values held between samples.
M_LAST_T, M_FIX_COUNT, M_FIX_HEAD = 0, 1, 2
M_GYRO_BIAS, M_ACCEL_BIAS = 3, 6
M_OMEGA, M_Q, M_ACCEL, M_P, M_V = 9, 12, 16, 19, 22
M_SIZE = 25
# The configuration (Sensors._cfg): the standard deviations.
C_GYRO, C_GYRO_WALK, C_ACCEL, C_ACCEL_WALK, C_ATTITUDE, C_POSITION, C_VELOCITY = range(7)
# The reading (_sample's result) after p, v, q, ω and the specific force.
OUT_FINITE, OUT_OUTPUTS = 16, 17


@njit(cache=True)
def _sample(t, p, v, q, omega, specific_force, has_accel, imu_due, pos_due, noise, cfg, mem,
            fixes, outputs):
    """One reading of every sensor at ``t``: ``[p (3), v (3), q (4, unit), ω (3), specific
    force (3), 1 if all of it and the motor outputs are finite, the motor outputs]``.
    ``noise`` holds this sample's standard normal draws, consumed in the order
    :meth:`Sensors.measure` counts them (one generator call per sample: passing the
    generator itself into compiled code costs more than the whole sample)."""
    dt = 0.0 if math.isnan(mem[M_LAST_T]) else t - mem[M_LAST_T]
    mem[M_LAST_T] = t
    used = 0
    if cfg[C_GYRO_WALK] > 0.0:
        mem[M_GYRO_BIAS:M_GYRO_BIAS + 3] += noise[used:used + 3] * (
            cfg[C_GYRO_WALK] * math.sqrt(dt))
        used += 3
    if cfg[C_ACCEL_WALK] > 0.0:
        mem[M_ACCEL_BIAS:M_ACCEL_BIAS + 3] += noise[used:used + 3] * (
            cfg[C_ACCEL_WALK] * math.sqrt(dt))
        used += 3
    if imu_due:
        w = omega.copy()
        if cfg[C_GYRO] > 0.0:
            w = omega + noise[used:used + 3] * cfg[C_GYRO]
            used += 3
        if cfg[C_GYRO_WALK] > 0.0:
            w += mem[M_GYRO_BIAS:M_GYRO_BIAS + 3]
        mem[M_OMEGA:M_OMEGA + 3] = w
        if cfg[C_ATTITUDE] > 0.0:
            mem[M_Q:M_Q + 4] = quat_multiply(q, rotvec_to_quat(noise[used:used + 3]
                                                                 * cfg[C_ATTITUDE]))
            used += 3
        else:
            mem[M_Q:M_Q + 4] = q
        if has_accel:
            a = specific_force.copy()
            if cfg[C_ACCEL] > 0.0:
                a = specific_force + noise[used:used + 3] * cfg[C_ACCEL]
                used += 3
            mem[M_ACCEL:M_ACCEL + 3] = a + mem[M_ACCEL_BIAS:M_ACCEL_BIAS + 3]
    if pos_due:
        n = fixes.shape[0]  # the delay in samples, plus one
        slot = int(mem[M_FIX_HEAD] + mem[M_FIX_COUNT]) % n
        if mem[M_FIX_COUNT] == n:  # full: the oldest goes
            mem[M_FIX_HEAD] = (mem[M_FIX_HEAD] + 1) % n
        else:
            mem[M_FIX_COUNT] += 1
        fixes[slot, :3] = p
        if cfg[C_POSITION] > 0.0:
            fixes[slot, :3] = p + noise[used:used + 3] * cfg[C_POSITION]
            used += 3
        fixes[slot, 3:] = v
        if cfg[C_VELOCITY] > 0.0:
            fixes[slot, 3:] = v + noise[used:used + 3] * cfg[C_VELOCITY]
            used += 3
        oldest = int(mem[M_FIX_HEAD])
        mem[M_P:M_P + 3] = fixes[oldest, :3]
        mem[M_V:M_V + 3] = fixes[oldest, 3:]
    out = np.empty(OUT_OUTPUTS + outputs.shape[0])
    out[0:3] = mem[M_P:M_P + 3]
    out[3:6] = mem[M_V:M_V + 3]
    qh = mem[M_Q:M_Q + 4]
    norm = math.sqrt(qh[0] * qh[0] + qh[1] * qh[1] + qh[2] * qh[2] + qh[3] * qh[3])
    out[6:10] = qh / norm  # as VehicleState normalises
    out[10:13] = mem[M_OMEGA:M_OMEGA + 3]
    out[13:16] = mem[M_ACCEL:M_ACCEL + 3]
    out[OUT_OUTPUTS:] = outputs
    finite = True
    for i in range(out.shape[0]):
        finite = finite and math.isfinite(out[i])
    out[OUT_FINITE] = 1.0 if finite else 0.0
    return out


class _Held:
    """Sample-and-hold at a rate: ``due(t)`` is true once per sample period."""

    def __init__(self, rate_hz: float | None) -> None:
        self.period = 0.0 if rate_hz is None else 1.0 / rate_hz
        self.next_t = -math.inf

    def due(self, t_s: float) -> bool:
        if t_s + 1e-9 >= self.next_t:
            self.next_t = (t_s if self.next_t == -math.inf else self.next_t) + self.period
            return True
        return False


class Sensors:
    """Turns truth into the :class:`VehicleState` a controller sees."""

    def __init__(self, config: SensorConfig, rng: np.random.Generator, dt_control_s: float):
        self.cfg = config
        self.rng = rng
        pos_period = dt_control_s if config.position_rate_hz is None else 1.0 / config.position_rate_hz
        delay_samples = int(round(config.latency_s / pos_period))
        self._cfg = np.array([config.gyro_noise_std, config.gyro_bias_walk,
                              config.accel_noise_std, config.accel_bias_walk,
                              config.attitude_noise_std, config.position_noise_std,
                              config.velocity_noise_std])
        self._imu = _Held(config.imu_rate_hz)
        self._pos = _Held(config.position_rate_hz)
        c = config
        self._walk_draws = 3 * ((c.gyro_bias_walk > 0.0) + (c.accel_bias_walk > 0.0))
        self._imu_draws = 3 * ((c.gyro_noise_std > 0.0) + (c.attitude_noise_std > 0.0))
        self._accel_draws = 3 * (c.accel_noise_std > 0.0)
        self._pos_draws = 3 * ((c.position_noise_std > 0.0) + (c.velocity_noise_std > 0.0))
        self._mem = np.zeros(M_SIZE)
        self._mem[M_LAST_T] = math.nan
        self._mem[M_Q] = 1.0
        self._fixes = np.zeros((delay_samples + 1, 6))

    @property
    def gyro_bias(self) -> np.ndarray:
        return self._mem[M_GYRO_BIAS:M_GYRO_BIAS + 3].copy()

    @property
    def accel_bias(self) -> np.ndarray:
        return self._mem[M_ACCEL_BIAS:M_ACCEL_BIAS + 3].copy()

    def measure(self, t_s: float, p, v, q, omega, specific_force=None, landed=False,
                motor_outputs=None) -> VehicleState:
        """The state a controller sees at ``t_s``; ``motor_outputs`` (the normalised commands
        applied since the last sample) pass through as the autopilot would report them."""
        has_accel = specific_force is not None
        imu_due, pos_due = self._imu.due(t_s), self._pos.due(t_s)
        # This sample's draws, in the order _sample consumes them: bias walks, then gyro
        # and attitude (and accelerometer) if the IMU is due, then position and velocity.
        draws = (self._walk_draws
                 + (self._imu_draws + (self._accel_draws if has_accel else 0) if imu_due else 0)
                 + (self._pos_draws if pos_due else 0))
        noise = self.rng.standard_normal(draws) if draws else _NO_NOISE
        if not self.cfg.motor_outputs:
            motor_outputs = None
        out = _sample(float(t_s), p, v, q, omega,
                      specific_force if has_accel else _NO_ACCEL, has_accel, imu_due, pos_due,
                      noise, self._cfg, self._mem, self._fixes,
                      _NO_NOISE if motor_outputs is None else motor_outputs)
        if not self.cfg.velocity:
            out[3:6] = 0.0  # nothing of the truth's velocity reaches the controller
        accel = out[13:16] if has_accel else None
        outputs = None if motor_outputs is None else out[OUT_OUTPUTS:]
        if not out[OUT_FINITE]:  # let the constructor name the field at fault
            return VehicleState(t_s, out[0:3], out[3:6], out[6:10], out[10:13], landed, accel,
                                outputs)
        out.setflags(write=False)
        return VehicleState.checked(t_s, out[0:3], out[3:6], out[6:10], out[10:13], landed,
                                    accel, outputs)


_NO_ACCEL = np.zeros(3)
_NO_NOISE = np.zeros(0)
