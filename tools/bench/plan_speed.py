"""Mission planning time: 10, 50 and 200 waypoints, median of repeated runs, per planner.

Random waypoints (a walk of up to 3 m per axis per step, fixed seed), limits 2 m/s and
3 m/s²; each call plans, time-scales (K from the polynomial extrema) and reports the peaks,
as ``mission plan`` does. Where rotorpy is installed, its MinSnap (minimum snap through the
same points, a QP through cvxopt; with ``v_avg`` time allocation and no limits) is timed
on the same points in the same run, for scale. Target (issue 12): 50 waypoints in <= 20 ms.

    python tools/bench/plan_speed.py [--repeat 7]
"""

from __future__ import annotations

import argparse
import contextlib
import io
import time

import numpy as np

from mission.planner import Limits, Waypoint, plan

SIZES = (10, 50, 200)
PLANNERS = ("minsnap", "minjerk", "spline43")
LIMITS = Limits(2.0, 3.0)


def waypoints(n: int) -> np.ndarray:
    return np.cumsum(np.random.default_rng(n).uniform(-3.0, 3.0, (n, 3)), axis=0)


def timed(fn, repeat: int) -> float:
    fn()  # first call: imports, caches
    samples = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - start)
    return float(np.median(samples))


def rotorpy_time(points: np.ndarray, repeat: int) -> float | None:
    try:
        from rotorpy.trajectories.minsnap import MinSnap
    except ImportError:
        return None

    def once():
        with contextlib.redirect_stdout(io.StringIO()):  # it prints solver progress
            MinSnap(points, v_max=LIMITS.speed_m_s, v_avg=1.0, verbose=False)

    return timed(once, repeat)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=int, default=7)
    args = parser.parse_args()
    print(f"{'waypoints':>9} " + " ".join(f"{p + ' (ms)':>14}" for p in PLANNERS)
          + f" {'rotorpy MinSnap (ms)':>21}")
    for n in SIZES:
        pts = waypoints(n)
        wps = [Waypoint(p) for p in pts]
        times = [timed(lambda: plan(wps, LIMITS, p), args.repeat) for p in PLANNERS]
        peer = rotorpy_time(pts, max(1, args.repeat // 3))
        peer_text = "not installed" if peer is None else f"{1000 * peer:.1f}"
        print(f"{n:9d} " + " ".join(f"{1000 * t:14.1f}" for t in times) + f" {peer_text:>21}")


if __name__ == "__main__":
    main()
