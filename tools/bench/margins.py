"""Stability margins of every controller on every shipped airframe: the largest extra input
delay and the largest loop-gain factor each survives.

The delay margin is AdaptiveQuadBench's (arXiv 2510.03471): the commands reach the motors
``d`` seconds late (the harness's ``control_delay_s``, whole physics steps), ``d`` raised
until the flight fails. The gain margin multiplies the attitude loop's gain by ``k``: the
vehicle's inertia is ``1/k`` of what the controller's belief says (the truth's inertia scaled,
the belief keeping the airframe's), so each commanded moment turns it ``k`` times as fast;
``k`` raised until the flight fails. (Scaling the rotors' thrust instead would also move the
hover trim, and a fixed law's steady offset, not its stability, would end the flight.) An
adaptive law that learns the inertia also learns this error away: its margin is the range
of its adaptation, a fixed law's that of its loop. A flight fails when the harness ends it
``crashed`` or ``diverged`` (:mod:`sitl_plant.harness.runner`: hit the ground, or lost for
a sustained time) or when it no longer tracks: an RMSE over the flight's second half above
FAIL_RMSE_ARM_LENGTHS arm lengths, or an error at any moment above FAIL_PEAK_ARM_LENGTHS (an
oscillation the harness's bounds still contain is not a stable loop). Margins are found to
DELAY_RESOLUTION_S and GAIN_RESOLUTION, the survival of each tried value taken as the
flight's. The delay margin is the edge of the connected region from 0 delay, found by trying
the delays upward on the grid (survival is not monotonic near the edge:
:func:`delay_margin`); the gain margin is bisected, which assumes one region.

The flight: the belief is the truth (the margins of the nominal loop; an adaptive law starts
at the truth and must stay there), the examples' gyro noise, seed 000's 4-waypoint loop with
a 30 deg yaw oscillation at 1.5 m, DURATION_S long.

    python tools/bench/margins.py [--json] [--airframes a,b] [--controllers a,b]
        [--out docs/results/margins.md]
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from companion.airframes import load_airframe, shipped_names
from sitl_plant.harness.runner import RunResult, run, tracking_metrics
from sitl_plant.harness.scenario import scenario_from_mapping

ROOT = Path(__file__).resolve().parents[2]
CONTROLLERS = ("geometric", "icl", "mrac", "backstepping")
DURATION_S = 20.0
DELAY_MAX_S = 0.3  # beyond any loop here: 75 control periods
DELAY_RESOLUTION_S = 0.002  # two physics steps at 1 kHz
GAIN_MAX = 8.0
GAIN_RESOLUTION = 1.02  # 2 %
# Tracking lost: the nominal loops track within a tenth of an arm length here; a delay that
# rings the loop puts the RMSE above the arm length within a few periods.
FAIL_RMSE_ARM_LENGTHS = 1.0
# Nor one swing of several arm lengths that the loop then recovers from: at the edge of the
# delay margin a loop rings up, throws the vehicle metres off and settles again, and when
# that swing fell before the second half the RMSE alone let the flight pass (the geometric
# law on seed003-quad at 30 ms: 1.57 m off, 7.8 arm lengths, and "flew"). The nominal
# loops' worst error after the take-off is 0.05-0.65 arm lengths on the shipped airframes.
FAIL_PEAK_ARM_LENGTHS = 2.0
PEAK_FROM_S = 2.0  # after the first waypoint leg's start
LOOP = {"type": "waypoints", "segment_s": 2.5, "repeat": 3, "yaw_amplitude_deg": 30,
        "yaw_period_s": 4.0,
        "points": [[0, 0, -1.5], [0.6, -0.6, -1.5], [0, 0.6, -1.5], [-0.6, -0.6, -1.5],
                   [0, 0, -1.5]]}


def flies(airframe: str, controller: str, delay_s: float = 0.0, gain: float = 1.0) -> bool:
    """Whether the flight ends ``ok`` with this extra delay and loop-gain factor."""
    af = load_airframe(airframe)
    doc = {"airframe": {"base": airframe, "scale": {"inertia": 1.0 / gain}},
           "controller": {"type": controller,
                          "belief": {"inertia": af.inertia_diagonal.tolist()}},
           "trajectory": LOOP, "sensors": {"gyro_noise_std": 0.005},
           "duration_s": DURATION_S, "metrics_from_s": 0.5 * DURATION_S,
           "control_delay_s": delay_s, "seed": 1}
    result = run(scenario_from_mapping(doc, f"margins {airframe} {controller}"))
    return (result.status == "ok"
            and result.tracking["rmse_m"] <= FAIL_RMSE_ARM_LENGTHS * af.arm_length_m
            and peak_error_m(result) <= FAIL_PEAK_ARM_LENGTHS * af.arm_length_m)


def peak_error_m(result: RunResult) -> float:
    """The largest distance from the reference after PEAK_FROM_S (m)."""
    error = np.column_stack([result.column(f"p_{a}_m") - result.column(f"p_ref_{a}_m")
                             for a in "ned"])
    return tracking_metrics(result.column("t_s"), error, PEAK_FROM_S)["max_error_m"]


def delay_margin(airframe: str, controller: str) -> float:
    """The largest extra delay (s) below which every delay on the DELAY_RESOLUTION_S grid
    flies: the delays are tried upward from the first step until one fails. Survival is not
    monotonic in the delay near the edge (the geometric law on generic-quad-x fails at 28 ms
    and flies at 30 ms), so a bisection found an edge that depended on the points it tried,
    and two laws that fly alike there got margins 2 ms apart."""
    steps = int(round(DELAY_MAX_S / DELAY_RESOLUTION_S))
    for i in range(1, steps + 1):
        if not flies(airframe, controller, delay_s=i * DELAY_RESOLUTION_S):
            return (i - 1) * DELAY_RESOLUTION_S
    return DELAY_MAX_S


def gain_margin(airframe: str, controller: str) -> float:
    """The largest loop-gain factor that still flies, to GAIN_RESOLUTION (a ratio)."""
    lo, hi = 1.0, GAIN_MAX
    if flies(airframe, controller, gain=hi):
        return hi
    while hi / lo > GAIN_RESOLUTION:
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if flies(airframe, controller, gain=mid) else (lo, mid)
    return lo


def margins(case: tuple[str, str]) -> dict:
    airframe, controller = case
    logging.disable(logging.WARNING)  # a worker's: the crazyflie's rounding warning
    nominal = flies(airframe, controller)
    return {"airframe": airframe, "controller": controller, "nominal_ok": nominal,
            "delay_margin_s": delay_margin(airframe, controller) if nominal else 0.0,
            "gain_margin": gain_margin(airframe, controller) if nominal else 1.0}


def markdown(rows: list[dict], seconds: float) -> str:
    controllers = list(dict.fromkeys(r["controller"] for r in rows))
    airframes = list(dict.fromkeys(r["airframe"] for r in rows))
    by = {(r["airframe"], r["controller"]): r for r in rows}
    head = " | ".join(f"{c} delay (ms) / gain" for c in controllers)
    lines = ["# Stability margins", "",
             f"Regenerated by `python tools/bench/margins.py` ({seconds:.0f} s on this "
             f"machine). The largest extra input delay and loop-gain factor each controller "
             f"survives on each shipped airframe, belief = truth, gyro noise 0.005 rad/s, "
             f"seed 000's waypoint loop with a 30 deg yaw oscillation, {DURATION_S:g} s "
             f"(the script's notes); delay to {DELAY_RESOLUTION_S * 1e3:g} ms, gain to "
             f"{(GAIN_RESOLUTION - 1) * 100:g} %, capped at {DELAY_MAX_S * 1e3:g} ms and "
             f"{GAIN_MAX:g}.", "", f"| airframe | {head} |",
             "|---|" + "---|" * len(controllers)]
    for a in airframes:
        cells = []
        for c in controllers:
            r = by[(a, c)]
            cells.append("fails nominal" if not r["nominal_ok"] else
                         f"{r['delay_margin_s'] * 1e3:.0f} / {r['gain_margin']:.2f}")
        lines.append(f"| {a} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--airframes", default=",".join(shipped_names()))
    parser.add_argument("--controllers", default=",".join(CONTROLLERS))
    parser.add_argument("--workers", type=int, default=None)
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--out", default=str(ROOT / "docs/results/margins.md"))
    args = parser.parse_args()
    cases = [(a, c) for a in args.airframes.split(",") for c in args.controllers.split(",")]
    start = time.perf_counter()
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        rows = list(pool.map(margins, cases))
    seconds = time.perf_counter() - start
    if args.json:
        json.dump(rows, sys.stdout, indent=1)
        print()
    else:
        Path(args.out).write_text(markdown(rows, seconds))
        print(markdown(rows, seconds))
    return 0


if __name__ == "__main__":
    sys.exit(main())
