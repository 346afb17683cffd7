"""Simulator speed: simulated seconds per wall-clock second of the in-process harness.

Runs the foundation example (examples/figure8.yaml: seed000-quad, geometric controller,
1000 Hz physics, 250 Hz control) several times after a warm-up (numba compiles on first use)
and prints the best and median figures. Where rotorpy is installed in the same environment,
it also times rotorpy's own closed loop (its Multirotor with scipy solve_ivp per step and its
SE3 controller) on a circle for the same simulated time, and prints the ratio.

    python tools/bench/sim_speed.py [--repeat N] [--scenario FILE]
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

from sitl_plant.harness.runner import run
from sitl_plant.harness.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[2]


def time_ours(scenario_path: Path, repeat: int) -> list[float]:
    scenario = load_scenario(scenario_path)
    run(scenario)  # warm-up: compiles or loads the numba cache
    rates = []
    for _ in range(repeat):
        start = time.perf_counter()
        result = run(scenario)
        rates.append(result.sim_time_s / (time.perf_counter() - start))
    return rates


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
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--scenario", type=Path, default=ROOT / "examples" / "figure8.yaml")
    args = parser.parse_args()
    rates = time_ours(args.scenario, args.repeat)
    scenario = load_scenario(args.scenario)
    print(f"scenario: {args.scenario.name}, {scenario.duration_s:g} s simulated, "
          f"physics {scenario.physics_rate_hz:g} Hz, control {scenario.control_rate_hz:g} Hz")
    print(f"adaptive-companion harness: best {max(rates):.1f}x, median "
          f"{statistics.median(rates):.1f}x real time ({len(rates)} runs)")
    peer = time_rotorpy(sim_seconds=5.0, sim_rate_hz=500.0)
    if peer is None:
        print("rotorpy: not installed (pip install rotorpy to compare)")
    else:
        print(f"rotorpy (500 Hz, solve_ivp per step): {peer:.2f}x real time; "
              f"ratio {statistics.median(rates) / peer:.0f}x")


if __name__ == "__main__":
    main()
