"""Soak: one hour of flight in lockstep, checking that nothing grows.

`sitl-plant serve --lockstep` and `companion run` fly a figure-eight with yaw motion for an
hour of vehicle time (both processes as fast as they can: lockstep). Every 10 s of wall time
the daemon's and the vehicle's resident memory (VmRSS) are read; afterwards the flight.tlog
gives the wall time each vehicle second took (the loop time of the pair: any slow-down of the
daemon shows in it). Reported: RSS at the start and the end, the loop time per vehicle
second over the first and the last ten minutes, the run directory's size per hour, and the
flight's summary.

    python tools/soak.py [--hours 1] [--instance 123] [--log-max-mb MB] [--json]
"""

from __future__ import annotations

import argparse
import json
import struct
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from tools.lockstep_flight import lockstep_flight, summary  # noqa: E402

ATTITUDE_QUATERNION = 31
SAMPLE_S = 10.0
BATTERY_MAH_PER_HOUR = 20_000.0  # the seed000-quad draws about 9 A from its 4S pack
STRETCH_S = 600.0  # the first and the last ten minutes are compared


def rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


def state_arrivals(tlog: Path) -> tuple[np.ndarray, np.ndarray]:
    """(vehicle s, wall s) of every ATTITUDE_QUATERNION in a tlog, read frame by frame
    (MAVLink 2 headers only: a pymavlink decode of an hour's tlog takes minutes)."""
    data = tlog.read_bytes()
    vehicle, wall = [], []
    i, n = 0, len(data)
    while i + 8 + 12 <= n:
        stamp = struct.unpack_from(">Q", data, i)[0]
        frame = i + 8
        if data[frame] != 0xFD:
            break  # a torn end, or not a MAVLink 2 tlog
        length, incompat = data[frame + 1], data[frame + 2]
        msg_id = data[frame + 7] | data[frame + 8] << 8 | data[frame + 9] << 16
        size = 10 + length + 2 + (13 if incompat & 1 else 0)
        if msg_id == ATTITUDE_QUATERNION and data[frame + 6] == 1:  # from the autopilot
            vehicle.append(struct.unpack_from("<I", data, frame + 10)[0] / 1000.0)
            wall.append(stamp / 1e6)
        i = frame + size
    return np.array(vehicle), np.array(wall)


def loop_times(vehicle: np.ndarray, wall: np.ndarray) -> np.ndarray:
    """Wall seconds per vehicle second, for each whole vehicle second flown."""
    seconds = np.floor(vehicle).astype(int)
    firsts = np.searchsorted(seconds, np.arange(seconds[0], seconds[-1] + 1))
    return np.diff(wall[firsts])


def run(hours: float, instance: int, work: Path, log_max_mb: float | None) -> dict:
    duration = 3600.0 * hours
    args = [] if log_max_mb is None else ["--log-max-mb", str(log_max_mb)]
    samples = []
    # A pack for the whole soak: the vehicle's own (4S, 3.9 Ah, sitl_plant.physics.battery)
    # is empty after about 20 minutes, and a flat pack sags below what the daemon's voltage
    # compensation may make up (companion.daemon.battery).
    battery = [f"--param=BAT1_CAPACITY={BATTERY_MAH_PER_HOUR * hours:g}"]
    with lockstep_flight(work, instance, duration, args, battery) as (daemon, plant):
        started = time.monotonic()
        while daemon.proc.poll() is None:
            samples.append((time.monotonic() - started, rss_mb(daemon.pid), rss_mb(plant.pid)))
            time.sleep(SAMPLE_S)
        wall_s = time.monotonic() - started
    summary_ = summary(work, daemon)
    run_dir = work / "run"
    vehicle, wall = state_arrivals(run_dir / "flight.tlog")
    fly = vehicle >= vehicle[-1] - duration  # the tlog also holds the take-off
    per_s = loop_times(vehicle[fly], wall[fly])
    stretch = int(STRETCH_S)
    size = sum(p.stat().st_size for p in run_dir.iterdir())
    first = [s for s in samples if s[0] >= 60.0] or samples  # after the warm-up settles
    return {
        "hours": hours, "wall_s": round(wall_s, 1), "samples": len(samples),
        "daemon_rss_mb": {"start": round(first[0][1], 1), "end": round(samples[-1][1], 1),
                          "max": round(max(s[1] for s in samples), 1)},
        "vehicle_rss_mb": {"start": round(first[0][2], 1), "end": round(samples[-1][2], 1)},
        "loop_s_per_vehicle_s": {
            "first_10_min_median": round(float(np.median(per_s[:stretch])), 4),
            "last_10_min_median": round(float(np.median(per_s[-stretch:])), 4),
            "last_10_min_p99": round(float(np.percentile(per_s[-stretch:], 99)), 4)},
        "run_dir_mb": round(size / 1e6, 1), "run_dir_mb_per_hour": round(size / 1e6 / hours, 1),
        "summary": {k: summary_.get(k) for k in ("completed", "tracking_rmse_m", "setpoints",
                                                 "mass", "inertia", "superseded_states")},
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--hours", type=float, default=1.0)
    parser.add_argument("--instance", type=int, default=123)
    parser.add_argument("--log-max-mb", type=float)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    work = Path(tempfile.mkdtemp(prefix="soak-"))
    result = run(args.hours, args.instance, work, args.log_max_mb)
    result["work_dir"] = str(work)
    print(json.dumps(result, indent=None if args.json else 2))


if __name__ == "__main__":
    main()
