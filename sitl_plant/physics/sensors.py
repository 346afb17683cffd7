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

import collections
import math
from dataclasses import dataclass

import numpy as np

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
        self.gyro_bias = np.zeros(3)
        self.accel_bias = np.zeros(3)
        self._imu = _Held(config.imu_rate_hz)
        self._pos = _Held(config.position_rate_hz)
        pos_period = dt_control_s if config.position_rate_hz is None else 1.0 / config.position_rate_hz
        self._delay_samples = int(round(config.latency_s / pos_period))
        self._fixes: collections.deque = collections.deque(maxlen=self._delay_samples + 1)
        self._last_t = None
        self.omega = np.zeros(3)
        self.q = np.array([1.0, 0.0, 0.0, 0.0])
        self.accel = np.zeros(3)
        self.p = np.zeros(3)
        self.v = np.zeros(3)

    def _noisy_copy(self, value: np.ndarray, std: float) -> np.ndarray:
        return value + self.rng.standard_normal(3) * std if std > 0.0 else value.copy()

    def measure(self, t_s: float, p, v, q, omega, specific_force=None, landed=False,
                motor_outputs=None) -> VehicleState:
        """The state a controller sees at ``t_s``; ``motor_outputs`` (the normalised commands
        applied since the last sample) pass through as the autopilot would report them."""
        cfg = self.cfg
        dt = 0.0 if self._last_t is None else t_s - self._last_t
        self._last_t = t_s
        if cfg.gyro_bias_walk > 0.0:
            self.gyro_bias += self.rng.standard_normal(3) * (cfg.gyro_bias_walk * math.sqrt(dt))
        if cfg.accel_bias_walk > 0.0:
            self.accel_bias += self.rng.standard_normal(3) * (cfg.accel_bias_walk * math.sqrt(dt))
        if self._imu.due(t_s):
            self.omega = self._noisy_copy(omega, cfg.gyro_noise_std)
            if cfg.gyro_bias_walk > 0.0:
                self.omega += self.gyro_bias
            if cfg.attitude_noise_std > 0.0:
                tilt = self.rng.standard_normal(3) * cfg.attitude_noise_std
                self.q = quat_multiply(q, rotvec_to_quat(tilt))
            else:
                self.q = q.copy()  # held between IMU samples: never alias the truth
            if specific_force is not None:
                self.accel = self._noisy_copy(specific_force, cfg.accel_noise_std) + self.accel_bias
        if self._pos.due(t_s):
            self._fixes.append((self._noisy_copy(p, cfg.position_noise_std),
                                self._noisy_copy(v, cfg.velocity_noise_std)))
            self.p, self.v = self._fixes[0]
        return VehicleState(t_s, self.p, self.v, self.q, self.omega, landed,
                            self.accel if specific_force is not None else None,
                            motor_outputs if cfg.motor_outputs else None)
