"""Simulator speed: simulated seconds per wall-clock second of the in-process harness, for
every controller type.

Each type flies seed 000's quadrotor (examples/figure8.yaml, its controller type replaced)
on the figure-eight with a yaw oscillation (30 deg, 4 s: the motion the inertia estimate
needs) for 60 s, 1000 Hz physics and 250 Hz control, told a mass of 1.0 kg against the
truth's 1.16; with ``--noise`` the gyro is noisy (0.005 rad/s), which turns the ICL
controller's rate observer on. One warm-up run per type (numba compiles or loads its cache
on first use), then the best and median of ``--repeat`` runs. Where rotorpy is installed in
the same environment, rotorpy's own closed loop (its Multirotor with scipy solve_ivp per
step and its SE3 controller, on a circle) is timed in the same run for comparison.

    python tools/bench/sim_speed.py [--repeat N] [--duration S] [--noise] [--types T ...]
"""

from __future__ import annotations

import argparse
import copy
import statistics
import time
from pathlib import Path

import yaml

from companion.control import CONTROLLER_TYPES
from sitl_plant.harness.runner import run
from sitl_plant.harness.scenario import scenario_from_mapping

ROOT = Path(__file__).resolve().parents[2]
TARGET = 100.0  # x real time per worker (issue 15)


def scenario_for(kind: str, duration_s: float, noise: bool):
    doc = yaml.safe_load((ROOT / "examples" / "figure8.yaml").read_text())
    doc = copy.deepcopy(doc)
    doc["controller"]["type"] = kind
    doc["trajectory"].update(yaw_amplitude_deg=30.0, yaw_period_s=4.0)
    doc["events"] = []
    doc["duration_s"] = duration_s
    doc["sensors"] = {"gyro_noise_std": 0.005 if noise else 0.0}
    return scenario_from_mapping(doc, f"sim_speed {kind}", ROOT / "examples")


def time_ours(kind: str, duration_s: float, noise: bool, repeat: int
              ) -> tuple[list[float], list[float]]:
    """Simulated over wall-clock seconds, and over this process's CPU seconds, per run (on a
    virtual machine the CPU figure leaves out the time the host gave to others)."""
    scenario = scenario_for(kind, duration_s, noise)
    run(scenario)  # warm-up: compiles or loads the numba cache
    wall, cpu = [], []
    for _ in range(repeat):
        start, start_cpu = time.perf_counter(), time.process_time()
        result = run(scenario)
        wall.append(result.sim_time_s / (time.perf_counter() - start))
        cpu.append(result.sim_time_s / (time.process_time() - start_cpu))
    return wall, cpu


def time_rotorpy(sim_seconds: float, sim_rate_hz: float) -> float | None:
    try:
        import numpy as np
        from rotorpy.controllers.quadrotor_control import SE3Control
        from rotorpy.environments import Environment
        from rotorpy.trajectories.circular_traj import ThreeDCircularTraj
        from rotorpy.vehicles.crazyflie_params import quad_params
        from rotorpy.vehicles.multirotor import Multirotor
    except ImportError:
        return None
    env = Environment(vehicle=Multirotor(quad_params), controller=SE3Control(quad_params),
                      trajectory=ThreeDCircularTraj(radius=np.array([0.6, 0.6, 0.0])), sim_rate=sim_rate_hz)
    start = time.perf_counter()
    env.run(t_final=sim_seconds, use_mocap=False, terminate=False, plot=False, animate_bool=False,
            verbose=False)
    return sim_seconds / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--duration", type=float, default=60.0, help="simulated seconds per run")
    parser.add_argument("--noise", action="store_true", help="noisy gyro (rate observer on)")
    parser.add_argument("--types", nargs="+", default=list(CONTROLLER_TYPES),
                        choices=list(CONTROLLER_TYPES))
    args = parser.parse_args()
    print(f"seed000-quad, figure-eight with yaw, {args.duration:g} s simulated, physics 1000 Hz, "
          f"control 250 Hz, gyro noise {'0.005 rad/s' if args.noise else 'none'}; "
          f"{args.repeat} runs per type after a warm-up")
    print(f"{'controller':<14}{'best':>9}{'median':>9}{'CPU':>9}  (x real time; CPU: simulated "
          f"per CPU second, median; target {TARGET:g}x)")
    medians = []
    for kind in args.types:
        rates, cpu = time_ours(kind, args.duration, args.noise, args.repeat)
        medians.append(statistics.median(rates))
        mark = "" if medians[-1] >= TARGET else "  below target"
        print(f"{kind:<14}{max(rates):>8.1f}x{medians[-1]:>8.1f}x{statistics.median(cpu):>8.1f}x"
              f"{mark}")
    peer = time_rotorpy(sim_seconds=5.0, sim_rate_hz=500.0)
    if peer is None:
        print("rotorpy: not installed (pip install rotorpy to compare)")
    else:
        print(f"rotorpy (500 Hz, solve_ivp per step): {peer:.2f}x real time; the slowest type "
              f"here is {min(medians) / peer:.0f}x faster")


if __name__ == "__main__":
    main()
