"""Emulated autopilot speed: microseconds per control step of the firmware a served vehicle
runs (sitl_plant.firmware), in each kind of flight it does.

Every step of a served vehicle at 250 Hz control runs one ``FirmwareCore.step``: position hold,
an offboard position setpoint turning the heading, offboard body rates, a mission leg. The
plant is not stepped (the state is held), so this is the firmware alone; best of
``--repeat`` runs of ``--steps`` steps each, for the PX4 and ArduPilot personalities.

    python tools/bench/firmware_speed.py [--steps N] [--repeat N]
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from companion.airframes import load_airframe
from companion.mavlink import mavlink
from sitl_plant.firmware.ardupilot import ArduCopter
from sitl_plant.firmware.core import FirmwareCore, Setpoint
from sitl_plant.firmware.mission import MissionItem
from sitl_plant.firmware.px4 import PX4

DT_S = 0.004
HOVER_NED_M = np.array([0.0, 0.0, -3.0])


def flight(personality: type[FirmwareCore], kind: str) -> FirmwareCore:
    ap = personality(load_airframe("generic-quad-x"))
    ap.arm(0.0, True)
    ap.landed_state = 2  # in the air: every loop runs, integrators included
    if kind == "offboard position + yaw":
        ap.submit(Setpoint("local", 0.0, position=np.array([5.0, 0.0, -3.0]), yaw=math.pi / 2))
        ap.mode = ap.external_mode
    elif kind == "offboard rates":
        ap.submit(Setpoint("rates", 0.0, rates=np.array([0.0, 0.0, 0.5]), thrust=0.5))
        ap.mode = ap.external_mode
    elif kind == "mission leg":
        far = MissionItem(0, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, mavlink.MAV_CMD_NAV_WAYPOINT,
                          1, (0.0, 1.0, 0.0, math.nan), 47.3987, 8.5456, 3.0)
        ap.set_mission([far, far])
        ap.start_mission(0.0)
    return ap


def time_steps(ap: FirmwareCore, steps: int) -> float:
    p, v = HOVER_NED_M.copy(), np.zeros(3)
    q, omega = np.array([1.0, 0.0, 0.0, 0.0]), np.zeros(3)
    t = 0.0
    start = time.perf_counter()
    for _ in range(steps):
        if ap.setpoint is not None:
            ap.setpoint.t_s = t  # kept fresh: no offboard-loss failsafe
        ap.step(t, p, v, q, omega, False)
        t += DT_S
    return (time.perf_counter() - start) / steps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=20000)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    for personality in (PX4, ArduCopter):
        for kind in ("position hold", "offboard position + yaw", "offboard rates",
                     "mission leg"):
            best = min(time_steps(flight(personality, kind), args.steps)
                       for _ in range(args.repeat))
            print(f"{personality.personality:9s} {kind:24s} {best * 1e6:6.1f} us/step "
                  f"({DT_S / best:5.0f}x the 250 Hz budget)")


if __name__ == "__main__":
    main()
