"""What the history stacks' outlier rule buys: brief events the model does not have, in the
off-centre payload case, with ``history.reject_outliers`` on (the default) and off.

Writes docs/results/outliers.md.

    python tools/reproduce/outliers.py [--out docs/results]

The case is tools/reproduce/payload.py's (seed000-quad, the examples' IMU noise, seed 000's
waypoint loop with yaw, +50 % off-centre payload at t = 30 s, which also drops the vehicle
onto the ground for a moment), with five brief events at t = 12.3, 17.7, 23.1, 41.3 and
47.9 s, each 0.1 s long:

- **motor glitches**: rotor 1 gives half its thrust (an ESC desync, a prop touching a
  branch) while the reported outputs say nothing of it;
- **gusts**: a horizontal force of 0.4 times the weight.

Each lands in one or two history windows whose residual against the stack's fit is far
above its noise; with the rule those windows never enter the stack. The figures are the
worst errors over 20-30 s (after three events, before the payload) and over 40-50 s (10-20
s after the payload, two events in it), against the plant's truth, and the worst of three
runs with the events shifted against the history windows (SHIFTS_S).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:  # run as a script from anywhere
    sys.path.insert(0, str(ROOT))

from sitl_plant.harness.metrics import stretch  # noqa: E402
from sitl_plant.harness.runner import run  # noqa: E402
from sitl_plant.harness.scenario import scenario_from_mapping  # noqa: E402
from tools.reproduce.payload import PAYLOAD_T_S, payload_scenario  # noqa: E402

EVENT_TIMES_S = (12.3, 17.7, 23.1, 41.3, 47.9)
EVENT_S = 0.1
# The events shifted by these, so that they fall at different places in the 0.5 s history
# windows (one event can land in one window or straddle two); the table gives the worst.
SHIFTS_S = (0.0, 0.17, 0.31)
GUST_FRACTION_OF_WEIGHT = 0.4
SEED000_WEIGHT_N = 1.16 * 9.81
DURATION_S = 55.0


def event_list(kind: str, times=EVENT_TIMES_S) -> list[dict]:
    """Scenario events for ``kind`` (``motor`` or ``gust``), each ``EVENT_S`` long."""
    events = []
    for t in times:
        if kind == "motor":
            events += [{"t": t, "motor": {"index": 0, "efficiency": 0.5}},
                       {"t": t + EVENT_S, "motor": {"index": 0, "efficiency": 1.0}}]
        elif kind == "gust":
            force = [GUST_FRACTION_OF_WEIGHT * SEED000_WEIGHT_N, 0.0, 0.0]
            events += [{"t": t, "wind": {"force_n": force}},
                       {"t": t + EVENT_S, "wind": {"force_n": [0.0, 0.0, 0.0]}}]
        else:
            raise ValueError(f"unknown event kind {kind!r}")
    return events


def glitch_scenario(kind: str, reject_outliers: bool, duration_s: float = DURATION_S,
                    shift_s: float = 0.0) -> dict:
    doc = payload_scenario({"type": "icl", "history": {"reject_outliers": reject_outliers}},
                           duration_s=duration_s)
    times = [t + shift_s for t in EVENT_TIMES_S if t + shift_s + EVENT_S < duration_s]
    doc["events"] = event_list(kind, times) + (doc["events"] if duration_s > PAYLOAD_T_S
                                               else [])
    return doc


def _worse(a, b):
    """Element-wise worst of two (before, after) pairs of stretches."""
    from sitl_plant.harness.metrics import Stretch

    def worst(x: Stretch, y: Stretch) -> Stretch:
        return Stretch(max(x.rmse_m, y.rmse_m), max(x.mass_rel, y.mass_rel),
                       np.maximum(x.inertia_rel, y.inertia_rel), np.maximum(x.com_m, y.com_m))

    return worst(a[0], b[0]), worst(a[1], b[1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "results")
    args = parser.parse_args()
    rows = []
    for kind, label in (("motor", "motor glitches"), ("gust", "gusts")):
        for reject in (True, False):
            rule = "on" if reject else "off"
            worst = None
            for shift in SHIFTS_S:
                result = run(scenario_from_mapping(glitch_scenario(kind, reject, shift_s=shift),
                                                   f"{kind}+{shift}"))
                if result.status != "ok":
                    worst = f"| {label} | {rule} | {result.status} (shift {shift} s) | | | | | |"
                    break
                figures = (stretch(result, 20.0, PAYLOAD_T_S),
                           stretch(result, PAYLOAD_T_S + 10, PAYLOAD_T_S + 20))
                worst = figures if worst is None else _worse(worst, figures)
            if isinstance(worst, str):
                rows.append(worst)
                continue
            before, after = worst
            _, mass_b, inertia_b, _ = before.row()
            rmse, mass, inertia, com = after.row()
            rows.append(f"| {label} | {rule} | {mass_b} | {inertia_b} | {rmse} | {mass} | "
                        f"{inertia} | {com} |")
    lines = [
        "# Outlier windows",
        "",
        "Generated by `python tools/reproduce/outliers.py` (harness, in process). The off-centre "
        "payload case of payload.md with five 0.1 s events the estimator's model does not "
        "have (t = " + ", ".join(f"{t:g}" for t in EVENT_TIMES_S) + " s): rotor 1 at half "
        "thrust (motor glitches) or a horizontal force of 0.4 times the weight (gusts). "
        "`history.reject_outliers` on (the default) and off. Worst errors over 20-30 s "
        "(before the payload) and 40-50 s (after it), and over three runs with the events "
        "shifted by " + ", ".join(f"{s:g}" for s in SHIFTS_S) + " s (one event may fall in "
        "one history window or straddle two).",
        "",
        "| events | rule | mass 20-30 s (%) | inertia x, y, z 20-30 s (%) | RMSE 40-50 s (cm) "
        "| mass 40-50 s (%) | inertia x, y, z 40-50 s (%) | centre of mass 40-50 s (mm) |",
        "|---|---|---|---|---|---|---|---|",
        *rows,
        "",
        "The rule (companion/estimation/history.py): a window whose residual against the fit "
        "of the stack's other windows exceeds 3 times the spread it would have if it agreed "
        "(their RMS residual, widened by what their fit does not know in the window's "
        "direction, its leverage) and 3 % of their RMS prediction (0.03 % for the inertia) "
        "is held out; three in a row mean the vehicle changed (the mass's stack restarts, "
        "and the inertia's too unless its own windows still agree), fewer were outliers "
        "and are dropped. Windows that entered while the "
        "stack could not judge (right after a restart) are screened the same way once it "
        "can, one per new window. The tracking RMSE after the payload includes the "
        "transients of the two events in that stretch.",
        "",
    ]
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "outliers.md").write_text("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
