"""Campaign throughput: runs per minute on the local pool (1 and 2 workers) and on a local
Ray instance, and the per-run overhead of a campaign against the bare harness.

The campaign is examples/campaign-payload.yaml (ICL, seed 000's quadrotor, a figure-eight
with yaw for 30 s, a payload at 10 s, gyro noise), ``--runs`` of it. First the same runs
are flown one after another in this process with :func:`sitl_plant.harness.runner.run`
(warm numba cache: the bare harness), then as campaigns (each configuration twice, the
faster kept, since this machine's speed wanders):

- local, 1 worker (in this process): its time per run against the bare harness's is the
  campaign's own overhead (sampling, validating every scenario, building each run's
  scenario, its row);
- local, 2 workers (processes started for the campaign, each loading the numba cache):
  the ratio to 1 worker is the scaling, 1.8x or better the target on 2 cores;
- Ray, 2 CPUs (a local instance started before the clock starts, so that its start-up,
  printed apart, is not counted; its workers are warm after a first small campaign), which
  should be within 10 % of local with 2 workers.

Every campaign's rows must be the same as the 1-worker campaign's (wall time aside).

    python tools/bench/campaign_speed.py [--runs N] [--no-ray]
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time
from pathlib import Path

from sitl_plant.campaign.runner import run_campaign
from sitl_plant.campaign.spec import load_campaign, sample, validated
from sitl_plant.harness.runner import run

ROOT = Path(__file__).resolve().parents[2]
CAMPAIGN = ROOT / "examples" / "campaign-payload.yaml"


def without_wall_time(rows: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in rows]


REPEAT = 2  # each configuration, the best kept: this machine's speed wanders by 20-30 %


def timed(label: str, runs: int, fn, workers: int = 1) -> tuple[float, list]:
    """The best wall time of REPEAT calls of ``fn()`` and its rows; with rows, the workers'
    busy fraction (the runs' own wall times over the campaign's, per worker)."""
    best, rows = math.inf, []
    for _ in range(REPEAT):
        start = time.perf_counter()
        result = fn()
        wall = time.perf_counter() - start
        if wall < best:
            best, rows = wall, result
    busy = ""
    if rows and isinstance(rows[0], dict):
        busy = f"  busy {100.0 * sum(r['wall_time_s'] for r in rows) / (best * workers):.0f} %"
    print(f"{label:<34}{best:>8.1f} s  {60.0 * runs / best:>7.1f} runs/min  "
          f"{best / runs:>6.3f} s/run{busy}")
    return best, rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=60)
    parser.add_argument("--no-ray", action="store_true", help="leave Ray out")
    args = parser.parse_args()
    spec = dataclasses.replace(load_campaign(CAMPAIGN), runs=args.runs)
    scenarios = validated(spec, sample(spec))
    run(scenarios[0])  # warm the numba cache
    sim_s = sum(s.duration_s for s in scenarios)
    print(f"{CAMPAIGN.name}: {args.runs} runs, {sim_s:g} s simulated")

    bare_wall, _ = timed("bare harness (in process)", args.runs,
                         lambda: [run(s) for s in scenarios])
    print(f"{'':<34}{sim_s / bare_wall:>8.1f}x real time per worker")
    one_wall, one = timed("local, 1 worker", args.runs, lambda: run_campaign(spec, 1))
    print(f"{'':<34}overhead {1000.0 * (one_wall - bare_wall) / args.runs:+.1f} ms per run "
          f"({100.0 * (one_wall / bare_wall - 1.0):+.1f} %)")
    two_wall, two = timed("local, 2 workers", args.runs, lambda: run_campaign(spec, 2), 2)
    print(f"{'':<34}scaling {one_wall / two_wall:.2f}x (target >= 1.8x)")
    assert without_wall_time(two) == without_wall_time(one), "2 workers: other rows"
    if args.no_ray:
        return
    import ray

    start = time.perf_counter()
    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False,
             logging_level="warning", _system_config={"worker_niceness": 0})  # as the runner
    run_campaign(dataclasses.replace(spec, runs=2), backend="ray")  # start and warm its workers
    print(f"{'ray start-up and warm-up':<34}{time.perf_counter() - start:>8.1f} s (not counted)")
    try:
        ray_wall, on_ray = timed("ray, 2 CPUs", args.runs,
                                 lambda: run_campaign(spec, backend="ray"), 2)
    finally:
        ray.shutdown()
    print(f"{'':<34}{100.0 * (ray_wall / two_wall - 1.0):+.1f} % against local with 2 workers "
          f"(target within 10 %)")
    assert without_wall_time(on_ray) == without_wall_time(one), "ray: other rows"


if __name__ == "__main__":
    main()
