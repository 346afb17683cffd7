"""Cost of one controller update, per controller: median and 99th percentile in microseconds.

The daemon runs the outer loop at 250-500 Hz. Each controller is fed 20 s of a recorded
seed000-quad flight at 250 Hz (states with motor outputs, references), so the adaptive ones
do all their bookkeeping: window integration every sample, history-stack selection every
window. Each update is timed on its own (time.perf_counter_ns); state and reference
construction are outside the timed region. Where rotorpy is installed, its
SE3Control.update is timed the same way for scale.

    python tools/bench/controller_speed.py
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from companion.airframes import load_airframe
from companion.config import Section
from companion.control import CONTROLLER_TYPES, build_controller
from companion.types import VehicleState
from sitl_plant.harness.runner import run
from sitl_plant.harness.scenario import scenario_from_mapping

ROOT = Path(__file__).resolve().parents[2]
SCENARIO = {
    "airframe": "seed000-quad",
    "controller": {"type": "geometric"},
    "trajectory": {"type": "figure8", "center": [0, 0, -1.5], "size": [1.2, 0.6], "period_s": 8,
                   "yaw_amplitude_deg": 30, "yaw_period_s": 4},
    "duration_s": 20,
}


def recorded_inputs():
    """(t, state, reference) triples of a 20 s flight, built before any timing."""
    scenario = scenario_from_mapping(SCENARIO, "bench")
    result = run(scenario)
    rows = result.timeseries
    af = scenario.airframe
    hover = np.full(af.rotor_count, af.hover_command)
    inputs = []
    for row in rows:
        t = float(row[0])
        state = VehicleState(t, row[1:4], row[7:10], row[13:17], row[17:20],
                             motor_outputs=hover)
        inputs.append((t, state, scenario.trajectory.reference(t)))
    return inputs


def time_updates(update, inputs) -> np.ndarray:
    for t, state, ref in inputs[:50]:
        update(t, state, ref)  # warm-up (numba compiles or loads its cache)
    samples = np.empty(len(inputs))
    for i, (t, state, ref) in enumerate(inputs):
        start = time.perf_counter_ns()
        update(t, state, ref)
        samples[i] = (time.perf_counter_ns() - start) * 1e-3
    return samples


def rotorpy_samples(inputs) -> np.ndarray | None:
    try:
        from rotorpy.controllers.quadrotor_control import SE3Control
        from rotorpy.vehicles.crazyflie_params import quad_params
    except ImportError:
        return None
    ctrl = SE3Control(quad_params)
    flat = []
    for t, state, ref in inputs:
        s = {"x": state.p_ned_m, "v": state.v_ned_m_s,
             "q": np.roll(state.q_ned_frd, -1), "w": state.omega_frd_rad_s}
        f = {"x": ref.p_ned_m, "x_dot": ref.v_ned_m_s, "x_ddot": ref.a_ned_m_s2,
             "x_dddot": ref.j_ned_m_s3, "x_ddddot": ref.s_ned_m_s4, "yaw": ref.yaw_rad,
             "yaw_dot": ref.yaw_rate_rad_s, "yaw_ddot": ref.yaw_acc_rad_s2}
        flat.append((t, s, f))
    return time_updates(ctrl.update, flat)


def main() -> None:
    inputs = recorded_inputs()
    belief = load_airframe("seed000-quad")
    print(f"{len(inputs)} updates per controller (20 s at 250 Hz)")
    print(f"{'controller':16s} {'median (us)':>12s} {'p99 (us)':>9s} {'of 2 ms':>8s}")
    for kind in CONTROLLER_TYPES:
        controller = build_controller(kind, belief, Section({}, "bench"))
        s = time_updates(controller.update, inputs)
        med, p99 = np.median(s), np.percentile(s, 99)
        print(f"{kind:16s} {med:12.1f} {p99:9.1f} {med / 2000:8.1%}")
    peer = rotorpy_samples(inputs)
    if peer is None:
        print("rotorpy: not installed (pip install rotorpy to compare)")
    else:
        print(f"{'rotorpy SE3':16s} {np.median(peer):12.1f} {np.percentile(peer, 99):9.1f}")


if __name__ == "__main__":
    main()
