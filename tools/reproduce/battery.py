"""A whole pack, flown: does the mass estimate stay the mass while the battery drains?

`sitl-plant serve --lockstep` (PX4 personality, seed000-quad, its default pack: 4S, 3.9 Ah,
:mod:`sitl_plant.physics.battery`; the low-battery failsafe set to land at critical,
``COM_LOW_BAT_ACT`` = 2) and `companion run` (ICL in rate mode, told a mass 30 % light and an
inertia 50 % off) flying a hover, then a waypoint loop with hovers and 90 deg turns until the
failsafe lands the vehicle. Once with the daemon's voltage compensation
(``thrust_curve.voltage_compensation``, the default) and once without. Reports, from
``controller.csv``, the worst mass error from 60 s to the failsafe, per minute, and the
pack's voltage; writes docs/results/battery.md or prints ``--json``.

    python tools/reproduce/battery.py [--capacity-mah MAH] [--instance N] [--json]

``--capacity-mah`` flies a smaller pack (the suite's test does, to be short): the same
chemistry and C-rating, so the sag at a given current in C is the same and it drains faster.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from mission.planner import Limits, Waypoint, plan  # noqa: E402
from tools.lockstep_flight import lockstep_flight, summary  # noqa: E402

TRUE_MASS_KG = 1.16  # seed000-quad
CONVERGED_S = 60.0
HOVER_S = 60.0
SIDE_M = 1.2
ALTITUDE_M = 2.5
FLIGHT = """
airframe: seed000-quad
controller: {{type: icl, belief: {{scale: {{mass: 0.7, inertia: [1.5, 1.5, 0.5]}}}}}}
thrust_curve: {{voltage_compensation: {compensation}}}
trajectory: {{type: polynomial, file: {plan}}}
duration_s: {duration}
on_complete: hold
"""
WALL_LIMIT_S = 3600.0


def mission(duration_s: float) -> dict:
    """A hover of HOVER_S, then a square loop with 3 s hovers and 90 deg turns at its
    corners, again and again to ``duration_s``: a trajectory mapping (``polynomial``)."""
    corners = [(0, 0), (1, 0), (1, 1), (0, 1), (0, 0)]
    loop = [Waypoint(np.array([n * SIDE_M, e * SIDE_M, -ALTITUDE_M]), math.radians(90.0 * i), 3.0)
            for i, (n, e) in enumerate(corners)]
    limits = Limits(1.0, 1.5)
    one = plan(loop, limits).duration_s
    wps = [Waypoint(loop[0].ned_m, 0.0, HOVER_S)] + loop[1:]
    for _ in range(int(math.ceil(duration_s / one))):
        wps += loop[1:]
    return plan(wps, limits).trajectory.to_mapping()


def fly(work: Path, instance: int, compensation: bool, capacity_mah: float | None,
        duration_s: float) -> dict:
    work.mkdir(parents=True, exist_ok=True)
    (work / "plan.json").write_text(json.dumps(mission(duration_s)))
    flight = FLIGHT.format(compensation="true" if compensation else "false",
                           plan=work / "plan.json", duration=duration_s)
    vehicle_args = ["--param", "COM_LOW_BAT_ACT=2"]
    if capacity_mah is not None:
        vehicle_args += ["--param", f"BAT1_CAPACITY={capacity_mah:g}"]
    started = time.monotonic()
    with lockstep_flight(work, instance, duration_s, (), vehicle_args, flight) as (daemon, veh):
        while daemon.proc.poll() is None and time.monotonic() - started < WALL_LIMIT_S:
            if veh.proc.poll() is not None:
                raise RuntimeError(f"the vehicle ended: {veh.last_line()}")
            time.sleep(1.0)
    out = summary(work, daemon)
    return {"compensation": compensation, "wall_s": time.monotonic() - started,
            "summary": out, **figures(work / "run" / "controller.csv"),
            "failsafe": "Critical battery level! Landing" in (work / "daemon.log").read_text()}


def figures(csv_path: Path) -> dict:
    """Mass errors from CONVERGED_S while the daemon flew its trajectory (phase ``fly``)."""
    t, mass = [], []
    with open(csv_path, newline="") as f:
        for row in csv.DictReader(f):
            if row["phase"] == "fly" and row["est_mass_kg"]:
                t.append(float(row["t_s"]))
                mass.append(float(row["est_mass_kg"]))
    t_arr, err = np.array(t), np.array(mass) / TRUE_MASS_KG - 1.0
    w = t_arr >= t_arr[0] + CONVERGED_S if len(t_arr) else np.zeros(0, bool)
    minutes = []
    for start in np.arange(t_arr[0] + CONVERGED_S, t_arr[-1], 60.0) if len(t_arr) else []:
        m = (t_arr >= start) & (t_arr < start + 60.0)
        minutes.append({"from_s": float(start - t_arr[0]),
                        "mass_error_worst": float(np.abs(err[m]).max())})
    return {"flown_s": float(t_arr[-1] - t_arr[0]) if len(t_arr) else 0.0,
            "mass_error_worst": float(np.abs(err[w]).max()) if w.any() else None,
            "mass_error_final": float(err[-1]) if len(err) else None,
            "per_minute": minutes}


def markdown(rows: list[dict], capacity: str) -> str:
    lines = ["# A whole pack (`tools/reproduce/battery.py`)", "",
             f"seed000-quad on a full pack ({capacity}), PX4 personality, ICL in rate mode told a "
             "mass 30 % light; hover, then a waypoint loop until the low-battery failsafe "
             "lands it. Mass error against 1.16 kg from 60 s to the failsafe.", "",
             "| voltage compensation | flown (min) | failsafe | worst mass error | final "
             "| pack at the end (V) |", "|---|---|---|---|---|---|"]
    for r in rows:
        bat = (r["summary"].get("battery") or {})
        lines.append(f"| {'on' if r['compensation'] else 'off'} | {r['flown_s'] / 60:.1f} | "
                     f"{'yes' if r['failsafe'] else 'no'} | "
                     f"{100 * (r['mass_error_worst'] or math.nan):.2f} % | "
                     f"{100 * (r['mass_error_final'] or math.nan):+.2f} % | "
                     f"{bat.get('voltage_v') or math.nan:.2f} |")
    lines += ["", "Worst mass error per minute (%):", ""]
    for r in rows:
        per = " ".join(f"{100 * m['mass_error_worst']:.2f}" for m in r["per_minute"])
        lines.append(f"- compensation {'on' if r['compensation'] else 'off'}: {per}")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--capacity-mah", type=float, default=None)
    parser.add_argument("--instance", type=int, default=131)
    parser.add_argument("--duration", type=float, default=3600.0,
                        help="the flight's longest duration, s (the failsafe ends it sooner)")
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "results")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory(prefix="battery-") as tmp:
        for i, compensation in enumerate((True, False)):
            rows.append(fly(Path(tmp) / f"comp-{compensation}", args.instance + i, compensation,
                            args.capacity_mah, args.duration))
    if args.json:
        print(json.dumps(rows))
    else:
        capacity = ("default" if args.capacity_mah is None else f"{args.capacity_mah:g} mAh")
        (args.out / "battery.md").write_text(markdown(rows, capacity))
        print(markdown(rows, capacity))
    return 0


if __name__ == "__main__":
    sys.exit(main())
