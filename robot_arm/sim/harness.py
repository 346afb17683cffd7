"""Closed loops of an arm law and a simulated arm, in simulation time.

- :func:`run_sampled`: a digital controller. Every ``sample_s`` it gets the measured joint
  positions (optionally quantized like an encoder, and noisy) and returns the input, held
  (zero-order hold) while the arm is integrated by RK4 in ``substeps`` steps; seed 002's
  experiment (4 ms control, the plant at 0.1 ms).
- :func:`run_continuous`: a continuous-time law (seed 004's were designed and simulated so,
  in MATLAB-Simulink): its own states integrated with the arm's by one RK4, the law evaluated at
  every RK4 stage with the true positions and velocities.

A sampled controller has ``update(t, q_measured) -> u`` (and may expose ``velocity_hat``, its
velocity estimate, which the log records); a continuous law has ``initial_state() -> xc`` and
``rates(t, xc, q, q') -> (u, xc')``. An arm's state vector begins with its ``dof`` joint
positions and their ``dof`` velocities (then its drives' currents, if modelled).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

ENCODER_QUANTUM_RAD = 2 * np.pi / 156_400  # seed 002's encoders: 156,400 counts per turn


def positions(arm, x: np.ndarray) -> np.ndarray:
    """The joint positions in an arm's state vector ``x`` (module notes)."""
    return x[:arm.dof]


def velocities(arm, x: np.ndarray) -> np.ndarray:
    """The joint velocities in an arm's state vector ``x``."""
    return x[arm.dof:2 * arm.dof]


@dataclass(frozen=True)
class ArmLog:
    """One run, at the control instants: truth ``q``, ``qdot``; ``q_measured``; the input
    ``u`` applied from each instant to the next; ``velocity_hat`` (the controller's velocity
    estimate, NaN where it has none); ``law_states`` (continuous laws' states, else empty)."""

    t: np.ndarray
    q: np.ndarray
    qdot: np.ndarray
    q_measured: np.ndarray
    u: np.ndarray
    velocity_hat: np.ndarray
    law_states: np.ndarray


def quantize(q: np.ndarray, quantum: float) -> np.ndarray:
    return quantum * np.round(q / quantum)


def run_sampled(arm, controller, x0, duration_s: float, sample_s: float, substeps: int,
                quantum: float | None = None, noise_std: float = 0.0,
                rng: np.random.Generator | None = None) -> ArmLog:
    n = int(round(duration_s / sample_s)) + 1
    dof = arm.dof
    t_log = np.arange(n) * sample_s
    q_log, qd_log, qm_log, u_log = (np.empty((n, dof)) for _ in range(4))
    vh_log = np.full((n, dof), np.nan)
    x = np.array(x0, dtype=float)
    h = sample_s / substeps
    if noise_std > 0 and rng is None:
        raise ValueError("noise_std > 0 needs an rng (runs are reproducible)")
    for k in range(n):
        q = positions(arm, x).copy()
        q_meas = q if quantum is None else quantize(q, quantum)
        if noise_std > 0:
            q_meas = q_meas + rng.normal(0.0, noise_std, dof)
        u = arm.limit(np.asarray(controller.update(t_log[k], q_meas), dtype=float))
        q_log[k], qd_log[k], qm_log[k], u_log[k] = q, velocities(arm, x), q_meas, u
        if hasattr(controller, "velocity_hat"):
            vh_log[k] = controller.velocity_hat
        if not np.all(np.isfinite(x)):
            raise FloatingPointError(f"the arm diverged at t = {t_log[k]:.3f} s")
        if k < n - 1:
            x = arm.integrate(x, u, h, substeps)
    return ArmLog(t_log, q_log, qd_log, qm_log, u_log, vh_log, np.empty((n, 0)))


def run_continuous(arm, law, x0, duration_s: float, dt: float) -> ArmLog:
    n = int(round(duration_s / dt)) + 1
    dof = arm.dof
    x = np.array(x0, dtype=float)
    xc = np.array(law.initial_state(), dtype=float)
    nx = x.size
    z = np.concatenate([x, xc])

    def f(t, z):
        xs, cs = z[:nx], z[nx:]
        u, c_dot = law.rates(t, cs, positions(arm, xs), velocities(arm, xs))
        u = arm.limit(np.asarray(u, dtype=float))
        return np.concatenate([arm.rates(xs, u), c_dot]), u

    t_log = np.arange(n) * dt
    q_log, qd_log, u_log = (np.empty((n, dof)) for _ in range(3))
    c_log = np.empty((n, xc.size))
    for k in range(n):
        t = t_log[k]
        k1, u = f(t, z)
        q_log[k], qd_log[k], u_log[k] = positions(arm, z[:nx]), velocities(arm, z[:nx]), u
        c_log[k] = z[nx:]
        if not np.all(np.isfinite(z)):
            raise FloatingPointError(f"the arm diverged at t = {t:.3f} s")
        if k == n - 1:
            break
        k2, _ = f(t + 0.5 * dt, z + 0.5 * dt * k1)
        k3, _ = f(t + 0.5 * dt, z + 0.5 * dt * k2)
        k4, _ = f(t + dt, z + dt * k3)
        z = z + (dt / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
    return ArmLog(t_log, q_log, qd_log, q_log.copy(), u_log, np.full((n, dof), np.nan), c_log)
