"""Companion latency and jitter: telemetry in → setpoint out, through real loopback sockets.

A scripted PX4 (:mod:`sitl_plant.harness.scripted_px4`: HEARTBEAT, COMMAND_ACK, OFFBOARD on request, 250 Hz
LOCAL_POSITION_NED + ACTUATOR_OUTPUT_STATUS + ATTITUDE_QUATERNION on the wall clock) talks
to a real ``companion run`` process flying ICL in rate mode. For each ATTITUDE_QUATERNION the
time until the SET_ATTITUDE_TARGET that answers it (same time_boot_ms) arrives is the
latency; the loop-period jitter is how much the companion's output period differs from the
input period, ``(r_k − r_{k−1}) − (s_k − s_{k−1})``, i.e. the change of latency from one
period to the next. Both are measured in this process with ``time.perf_counter`` around
``select``; only samples in OFFBOARD after a 2 s settling time count.

    python tools/bench/companion_latency.py [--seconds 20]

Targets (issue 6): p99 latency <= 1 ms, p99 |jitter| <= 0.5 ms on the 2-core machine.
"""

from __future__ import annotations

import argparse
import select
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from sitl_plant.harness.scripted_px4 import ScriptedPx4

RATE_HZ = 250.0
PORT = 14599
SETTLE_S = 2.0
FLIGHT = """
airframe: seed000-quad
mode: rate
on_complete: hold
controller: {type: icl}
trajectory: {type: hover, position: [0, 0, -2.5]}
duration_s: %(duration)s
"""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=20.0)
    args = parser.parse_args()
    run_dir = Path(tempfile.mkdtemp(prefix="companion-latency-"))
    (run_dir / "flight.yaml").write_text(FLIGHT % {"duration": args.seconds + 10})
    proc = subprocess.Popen([sys.executable, "-m", "companion", "run", "--connect",
                             f"udpin://127.0.0.1:{PORT}", "--config",
                             str(run_dir / "flight.yaml"), "--run-dir", str(run_dir / "run")],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setblocking(False)
    vehicle = ScriptedPx4(sock, ("127.0.0.1", PORT))
    sent: dict[int, float] = {}
    answered: dict[int, float] = {}
    offboard_at_ms = None
    period = 1.0 / RATE_HZ
    time.sleep(3.0)  # the companion loads and warms its compiled controller up
    t0 = time.perf_counter()
    k = 0
    try:
        while True:
            ms = int(round(k * period * 1000))
            if offboard_at_ms is not None and ms > offboard_at_ms + (SETTLE_S + args.seconds) * 1e3:
                break
            if ms > 60_000:
                raise SystemExit("the companion never reached OFFBOARD")
            deadline = t0 + k * period
            while (now := time.perf_counter()) < deadline:
                ready, _, _ = select.select([sock], [], [], deadline - now)
                if not ready:
                    continue
                stamp = time.perf_counter()
                for msg in vehicle.poll():
                    if msg.get_type() == "SET_ATTITUDE_TARGET":
                        answered.setdefault(msg.time_boot_ms, stamp)
                    elif vehicle.offboard and offboard_at_ms is None:
                        offboard_at_ms = ms
            if k % int(RATE_HZ) == 0:
                vehicle.heartbeat()
            sent[ms] = vehicle.telemetry(ms)
            k += 1
    finally:
        proc.terminate()
        proc.wait(10)
    start = offboard_at_ms + SETTLE_S * 1e3
    last = max(sent)  # its answer may still be on the way when the loop stops
    keys = sorted(m for m in sent if start <= m < last and m in answered)
    missing = sum(1 for m in sent if start <= m < last) - len(keys)
    latency = np.array([answered[m] - sent[m] for m in keys]) * 1e3
    jitter = np.abs(np.diff(latency))
    print(f"companion, ICL rate mode, {RATE_HZ:.0f} Hz telemetry over loopback UDP, "
          f"{len(keys)} states answered ({missing} unanswered):")
    print(f"  telemetry-to-setpoint latency  median {np.median(latency):.3f} ms, "
          f"p99 {np.percentile(latency, 99):.3f} ms, max {latency.max():.3f} ms (target p99 <= 1 ms)")
    print(f"  loop-period jitter             median {np.median(jitter):.3f} ms, "
          f"p99 {np.percentile(jitter, 99):.3f} ms (target p99 <= 0.5 ms)")


if __name__ == "__main__":
    main()
