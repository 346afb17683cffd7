"""Where a control period's time goes: the companion daemon and the lockstep plant, per stage.

One process runs both sides of a lockstep flight with no sockets between them: the plant
(:class:`~sitl_plant.vehicle.SimulatedVehicle` behind its :class:`~sitl_plant.bridge.Bridge`,
PX4 personality) streams its telemetry as encoded frames, which go to the daemon's
:class:`~companion.daemon.link.MavlinkLink` as datagrams; the daemon's
:class:`~companion.daemon.service.CompanionService` handles them exactly as ``companion run``
does (arming, takeoff, OFFBOARD, the flight: ICL in rate mode on a figure-eight, the run log
written) and its frames go back to the plant. Each stage is timed around the method that does
it (``time.perf_counter_ns``); the table gives each stage's cost per control period (one
ATTITUDE_QUATERNION), median and p99 over the flight's periods in OFFBOARD, and the period's
total on each side. Stages nest as listed (an indented stage is part of the one above it).
What the two sides cost together is what a lockstep pair costs without its sockets and event
loops; ``lockstep_speed.py`` and ``companion_latency.py`` measure those with them.

    python tools/bench/daemon_stages.py [--seconds 30] [--json]

On a companion computer slower than this one, multiply; ``taskset -c 0`` pins it to one core.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import companion.mavlink  # noqa: E402,F401  (selects MAVLink 2 before pymavlink loads)
from companion.airframes import load_airframe  # noqa: E402
from companion.daemon.flight_config import flight_config_from_mapping  # noqa: E402
from companion.daemon.link import MavlinkLink  # noqa: E402
from companion.daemon.runlog import RunLog  # noqa: E402
from companion.daemon.service import COMPONENT_ID, CompanionService  # noqa: E402
from sitl_plant.bridge import Bridge  # noqa: E402
from sitl_plant.vehicle import SimulatedVehicle  # noqa: E402
from sitl_plant.warmup import warm_up  # noqa: E402

FLIGHT = {"airframe": "seed000-quad", "mode": "rate", "on_complete": "hold",
          "controller": {"type": "icl", "belief": {"scale": {"mass": 0.7,
                                                             "inertia": [1.5, 1.5, 0.5]}}},
          "trajectory": {"type": "figure8", "center": [0, 0, -2.5], "size": [1.2, 0.6],
                         "period_s": 8, "yaw_amplitude_deg": 30, "yaw_period_s": 4}}
CLIENT_ADDR = ("127.0.0.1", 14540)
HEARTBEAT_S = 1.0  # the daemon's own HEARTBEAT (its event loop sends it once a second)
SETTLE_S = 2.0  # periods counted from this long after OFFBOARD is entered

# (side, stage, depth): the object path and method timed, in the order of the table.
STAGES = (
    ("daemon", "link: decode and queue", 0, "link", "receive"),
    ("daemon", "pymavlink parse", 1, "link.mav", "parse_buffer"),
    ("daemon", "run log: tlog frame", 1, "run_log", "frame"),
    ("daemon", "other telemetry filed", 0, "svc.telemetry", "take"),
    ("daemon", "state message handled", 0, "svc", "_tick"),
    ("daemon", "state: validation, pairing", 1, "svc.telemetry", "state"),
    ("daemon", "phase step", 1, "svc.phases", "advance"),
    ("daemon", "learning timeline", 1, "svc.telemetry", "settled_states"),
    ("daemon", "control step", 1, "svc.control", "fly"),
    ("daemon", "controller update", 2, "svc.controller", "update"),
    ("daemon", "setpoint encode and send", 2, "svc.control", "_send"),
    ("daemon", "estimates", 2, "svc.controller", "estimates"),
    ("daemon", "run log: csv row", 2, "run_log", "row"),
    ("daemon", "publisher", 1, "svc.publisher", "publish"),
    ("plant", "vehicle: firmware, physics, sensors", 0, "vehicle", "tick"),
    ("plant", "streams: build, encode, send", 0, "bridge", "tick"),
    ("plant", "setpoint decode and handle", 0, "bridge.offboard", "_received"),
)


class _Wire:
    """A datagram transport that keeps what is sent on it."""

    def __init__(self) -> None:
        self.sent: list[bytes] = []

    def sendto(self, data: bytes, addr=None) -> None:
        self.sent.append(data)

    def write(self, data: bytes) -> bool:  # as the daemon's _Udp.write
        self.sent.append(data)
        return True

    def is_closing(self) -> bool:
        return False

    def take(self) -> list[bytes]:
        out, self.sent = self.sent, []
        return out


class _Timers:
    """Per-period sums of each timed method's wall time, ns."""

    def __init__(self) -> None:
        self.current: dict[str, int] = defaultdict(int)
        self.periods: list[dict[str, int]] = []

    def wrap(self, owner, method: str, label: str) -> None:
        inner = getattr(owner, method)
        current = self.current
        clock = time.perf_counter_ns

        def timed(*args, **kwargs):
            start = clock()
            try:
                return inner(*args, **kwargs)
            finally:
                current[label] += clock() - start

        setattr(owner, method, timed)

    def end_period(self, keep: bool) -> None:
        if keep:
            self.periods.append(dict(self.current))
        self.current.clear()


def _resolve(roots: dict, path: str):
    head, *rest = path.split(".")
    obj = roots[head]
    for name in rest:
        obj = getattr(obj, name)
    return obj


def fly(seconds: float, work: Path) -> tuple[_Timers, dict]:
    vehicle = SimulatedVehicle(load_airframe("seed000-quad"))
    warm_up(vehicle)
    bridge = Bridge(vehicle)
    plant_wires = {link.name: _Wire() for link in bridge.links}
    for link in bridge.links:
        link.transport = plant_wires[link.name]
    config = flight_config_from_mapping({**FLIGHT, "duration_s": seconds}, "daemon_stages")
    link = MavlinkLink("udpin://127.0.0.1:14540", 1, COMPONENT_ID)
    daemon_wire = _Wire()
    link._transport = daemon_wire
    svc = CompanionService(link, config, "auto", None, True)
    svc.warm_up()
    svc.run_log = link.recorder = RunLog(work / "run")
    timers = _Timers()
    roots = {"link": link, "svc": svc, "run_log": svc.run_log, "vehicle": vehicle,
             "bridge": bridge}
    for _side, label, _depth, path, method in STAGES:
        timers.wrap(_resolve(roots, path), method, label)
    next_heartbeat = 0.0
    fly_from = None
    offboard = plant_wires["offboard"]
    wall0 = time.perf_counter()
    while svc.phases.phase != "done" and vehicle.t_s < seconds + 60.0:
        bridge.setpoint_arrived.clear()
        bridge.tick(vehicle.t_s)
        plant_wires["gcs"].take()  # no ground station listens
        for data in offboard.take():
            link.receive(data, datagram=True)
            while not link.queue.empty():
                svc._handle(link.queue.get_nowait())
        if vehicle.t_s >= next_heartbeat:
            next_heartbeat = vehicle.t_s + HEARTBEAT_S
            svc.outbox.heartbeat()
        for data in daemon_wire.take():
            bridge.offboard._received(data, CLIENT_ADDR)
        vehicle.tick()
        if svc.phases.phase == "fly" and fly_from is None:
            fly_from = vehicle.t_s
        timers.end_period(fly_from is not None and vehicle.t_s >= fly_from + SETTLE_S)
    wall = time.perf_counter() - wall0
    svc.run_log.close()
    est = svc.controller.estimates()
    return timers, {"simulated_s": vehicle.t_s, "wall_s": wall, "phase": svc.phases.phase,
                    "mass_kg": est.mass_kg, "setpoints": svc.counters["setpoints"]}


def table(timers: _Timers) -> list[dict]:
    rows = []
    n = len(timers.periods)
    for side, label, depth, _path, _method in STAGES:
        per = np.array([p.get(label, 0) for p in timers.periods], float) / 1e3
        rows.append({"side": side, "stage": label, "depth": depth,
                     "median_us": float(np.median(per)), "p99_us": float(np.percentile(per, 99)),
                     "mean_us": float(per.mean())})
    for side in ("daemon", "plant"):
        tops = [label for s, label, depth, *_ in STAGES if s == side and depth == 0]
        per = np.array([sum(p.get(label, 0) for label in tops) for p in timers.periods],
                       float) / 1e3
        rows.append({"side": side, "stage": f"{side} total", "depth": 0,
                     "median_us": float(np.median(per)), "p99_us": float(np.percentile(per, 99)),
                     "mean_us": float(per.mean())})
    for row in rows:
        row["periods"] = n
    return rows


def markdown(rows: list[dict], info: dict) -> str:
    lines = ["| side | stage | median (us) | p99 (us) | mean (us) |", "|---|---|---|---|---|"]
    for r in rows:
        name = "&nbsp;&nbsp;" * r["depth"] + r["stage"]
        if r["stage"].endswith("total"):
            name = f"**{name}**"
        lines.append(f"| {r['side']} | {name} | {r['median_us']:.0f} | {r['p99_us']:.0f} | "
                     f"{r['mean_us']:.0f} |")
    lines.append("")
    lines.append(f"{rows[0]['periods']} control periods in OFFBOARD; {info['simulated_s']:.1f} s "
                 f"simulated in {info['wall_s']:.1f} s of wall time, both sides in one process "
                 f"({info['simulated_s'] / info['wall_s']:.2f}x real time without sockets).")
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=30.0,
                        help="the flight's duration in OFFBOARD, s")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="daemon-stages-") as work:
        timers, info = fly(args.seconds, Path(work))
    if info["phase"] != "done":
        raise SystemExit(f"daemon_stages: the flight did not end (phase {info['phase']})")
    rows = table(timers)
    if args.json:
        print(json.dumps({"stages": rows, **info}))
    else:
        print(markdown(rows, info), end="")


if __name__ == "__main__":
    main()
