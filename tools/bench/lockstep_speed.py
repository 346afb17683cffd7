"""Lockstep speed: simulated seconds per wall second with a pymavlink client in the loop.

``sitl-plant serve --lockstep`` (1000 Hz physics, 250 Hz control) with the reference
torque-mode client answering every ATTITUDE_QUATERNION at 250 Hz over loopback UDP
(both processes on this machine).

    python tools/bench/lockstep_speed.py [--seconds 30]
"""

from __future__ import annotations

import argparse
import signal
import subprocess
import sys
import time

import companion.mavlink  # noqa: E402,F401  (selects MAVLink 2 before pymavlink loads)
from pymavlink import mavutil  # noqa: E402

from sitl_plant.harness.torque_client import fly  # noqa: E402

INSTANCE = 9


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=30.0)
    args = parser.parse_args()
    proc = subprocess.Popen([sys.executable, "-m", "sitl_plant", "serve", "--lockstep",
                             "--instance", str(INSTANCE), "--duration", str(args.seconds + 2)])
    try:
        conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{14540 + INSTANCE}",
                                          source_system=255)
        conn.wait_heartbeat(timeout=20)
        fly(conn, 1 + INSTANCE, 1.0)  # warm-up: the vehicle's kernels are loaded
        start = time.perf_counter()
        rate = fly(conn, 1 + INSTANCE, args.seconds)
        wall = time.perf_counter() - start
        print(f"lockstep, 1000 Hz physics, 250 Hz control, client answering every state: "
              f"{rate:.1f}x real time ({args.seconds:g} s simulated in {wall:.2f} s)")
    finally:
        proc.send_signal(signal.SIGINT)
        proc.wait(10)


if __name__ == "__main__":
    main()
