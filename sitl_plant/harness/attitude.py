"""Attitude-only closed loop: the plant and an attitude controller following an Euler schedule.

Seed 003's first flight tests track piecewise-constant roll/pitch commands with no position
loop. :func:`fly_attitude` runs the plant with :class:`~companion.control.mrac.AttitudeMRAC`
(or its baseline alone) and the mixer, holding the collective thrust at the vehicle's true
weight (payload included) divided by the tilt, so that it neither climbs nor falls much: the
test is of attitude only. It starts high above the ground (the vehicle is free to drift) and
records the attitude, its command and the applied moment.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from companion.allocation import Mixer
from companion.control.mrac import AttitudeMRAC, MracGains
from companion.estimation.actuators import MotorOutputModel
from companion.geometry import quat_conjugate, quat_from_euler, quat_multiply, quat_to_rotvec
from companion.types import GRAVITY_M_S2, Airframe
from sitl_plant.physics.plant import Plant

# Seed 003's attitude "square" (Graesdal's code): (start s, end s, roll rad, pitch rad).
SEED003_SCHEDULE = (
    (3.0, 4.0, 0.3, 0.2), (4.0, 5.0, 0.0, 0.1), (5.0, 6.0, -0.3, -0.3), (7.0, 8.0, 0.1, -0.3),
    (8.0, 9.5, 0.35, 0.3), (9.5, 10.0, -0.3, 0.0), (10.0, 12.0, -0.3, 0.1),
    (12.0, 13.0, 0.3, -0.1), (13.5, 15.0, 0.15, 0.15), (15.0, 16.5, -0.3, -0.2),
    (16.5, 18.5, 0.2, 0.3),
    (23.0, 24.0, 0.3, 0.2), (24.0, 25.0, 0.0, 0.1), (25.0, 26.0, -0.3, -0.3),
    (27.0, 28.0, 0.1, -0.3), (28.0, 29.5, 0.35, 0.3), (29.5, 30.0, -0.3, 0.0),
    (30.0, 31.0, -0.3, 0.1), (33.5, 35.0, 0.3, 0.3), (35.0, 36.5, -0.3, -0.3),
)


def schedule_at(schedule, t_s: float) -> tuple[float, float]:
    for start, end, roll, pitch in schedule:
        if start <= t_s < end:
            return roll, pitch
    return 0.0, 0.0


@dataclass
class AttitudeRun:
    t_s: np.ndarray
    q: np.ndarray  # (n, 4)
    q_ref: np.ndarray  # reference (schedule)
    q_cmd: np.ndarray  # command-filter output
    moment_nm: np.ndarray  # applied moment (from the rotor thrusts)
    moment_cmd_nm: np.ndarray
    inertia_estimate: np.ndarray

    def error_deg(self, to: str = "command") -> np.ndarray:
        target = self.q_cmd if to == "command" else self.q_ref
        return np.degrees([np.linalg.norm(quat_to_rotvec(quat_multiply(quat_conjugate(c), q)))
                           for c, q in zip(target, self.q)])


def fly_attitude(truth: Airframe, belief: Airframe, gains: MracGains, duration_s: float,
                 schedule=SEED003_SCHEDULE, payload: dict | None = None,
                 control_rate_hz: float = 1000.0, physics_rate_hz: float = 4000.0,
                 adaptive: bool = True) -> AttitudeRun:
    """Fly ``schedule``; with ``adaptive=False`` the adaptation never starts (baseline)."""
    if not adaptive:
        gains = dataclasses.replace(gains, adapt_from_s=math.inf)
    j = belief.inertia_diagonal
    ctl = AttitudeMRAC(belief, gains, (0.2 * j, 5.0 * j))
    mixer = Mixer(belief)
    motors = MotorOutputModel(belief)
    plant = Plant(truth, physics_rate_hz)
    plant.reset([0.0, 0.0, -1000.0], np.zeros(3), [1.0, 0.0, 0.0, 0.0], np.zeros(3))
    if payload:
        plant.attach_payload(payload["mass"], np.asarray(payload["inertia"]),
                             np.asarray(payload["offset"]))
    steps = int(round(physics_rate_hz / control_rate_hz))
    dt = 1.0 / control_rate_hz
    n = int(round(duration_s * control_rate_hz))
    u = np.full(truth.rotor_count, truth.hover_command)
    speeds = motors.steady_speeds(u)
    state = ctl.initial(plant.q_ned_frd.copy(), plant.omega_frd_rad_s.copy())
    out = {k: [] for k in ("t", "q", "qr", "qc", "m", "mc")}
    for k in range(n):
        t = k * dt
        roll, pitch = schedule_at(schedule, t)
        q_r = quat_from_euler(roll, pitch, 0.0)
        speeds, _, applied, saturated = (motors.applied(speeds, u, dt) if k
                                         else (speeds, 0.0, None, False))
        state, tau = ctl.step(state, t, dt if k else 0.0, plant.q_ned_frd.copy(),
                              plant.omega_frd_rad_s.copy(), q_r, applied, True, saturated)
        tilt = max(math.cos(roll) * math.cos(pitch), 0.5)
        u = mixer.motor_commands(plant.mass_kg * GRAVITY_M_S2 / tilt, tau)
        _, m_applied = mixer.wrench(plant.rotor_thrusts_n())
        out["t"].append(t)
        out["q"].append(plant.q_ned_frd.copy())
        out["qr"].append(q_r)
        out["qc"].append(state.q_c)
        out["m"].append(m_applied)
        out["mc"].append(tau)
        plant.step(u, steps)
    return AttitudeRun(np.array(out["t"]), np.array(out["q"]), np.array(out["qr"]),
                       np.array(out["qc"]), np.array(out["m"]), np.array(out["mc"]),
                       ctl.inertia_estimate(state))
