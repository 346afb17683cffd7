"""Cost of one controller update (state and reference construction included), per controller.

The daemon runs the outer loop at 250-500 Hz; this prints the microseconds per update and
the share of a 500 Hz period (2 ms) it takes on this machine.

    python tools/bench/controller_speed.py
"""

from __future__ import annotations

import timeit

import numpy as np

from companion.airframes import load_airframe
from companion.config import Section
from companion.control import CONTROLLER_TYPES, build_controller
from companion.trajectory import Figure8, YawMotion
from companion.types import VehicleState

N = 20000


def main() -> None:
    belief = load_airframe("seed000-quad")
    traj = Figure8([0, 0, -1.5], [1.2, 0.6], 8.0, 8.0, YawMotion())
    state = VehicleState(3.0, np.array([0.1, 0.0, -1.4]), np.zeros(3),
                         np.array([1.0, 0.0, 0.0, 0.0]), np.array([0.01, -0.02, 0.0]))
    print(f"{'controller':14s} {'update (us)':>12s} {'of 2 ms':>8s}")
    for kind in CONTROLLER_TYPES:
        controller = build_controller(kind, belief, Section({}, "bench"))

        def step():
            controller.update(3.0, VehicleState(3.0, state.p_ned_m, state.v_ned_m_s,
                                                state.q_ned_frd, state.omega_frd_rad_s),
                              traj.reference(3.0))

        step()
        us = min(timeit.repeat(step, number=N, repeat=5)) / N * 1e6
        print(f"{kind:14s} {us:12.1f} {us / 2000:8.1%}")


if __name__ == "__main__":
    main()
