"""``mission``: plan waypoint missions, check them, fly them, report on a flight.

    mission plan FILE [-o traj.json] [--json]          plan and summarise (segments, duration,
                                                       peaks per axis, time scale K)
    mission preview FILE [-o preview.png]              plan, side and speed/acceleration views
                                                       against the limits; the airframe's
                                                       thrust and tilt margins
    mission fly FILE --sim [--airframe NAME] [--json]  fly it on the SITL plant (or
                 --connect unix:PATH: a running daemon)
    mission report RUN_DIR -o report/                  plots, HTML page and markdown summary

FILE is a mission (``.yaml`` with ``waypoints``, or a QGroundControl ``.plan``);
``preview`` also takes a scenario or trajectory file (any ``trajectory`` mapping). Bad input
is one line naming the file and key, exit status 2; ``preview`` exits 1 when the airframe
cannot fly the trajectory.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

from companion.airframes import load_airframe
from companion.cli_support import run_command
from companion.config import ConfigError, Section, load_yaml
from companion.trajectory import PiecewisePolynomial, trajectory_from_config
from companion.types import GRAVITY_M_S2
from mission.planning import is_mission_file, plan_mission, plan_summary, write_trajectory

EXIT_OK, EXIT_INFEASIBLE = 0, 1
SAMPLE_RATE_HZ = 100.0
MAX_TILT_DEG = 60.0  # the geometric controllers' default tilt limit
THRUST_MARGIN = 0.8  # leave 20 % of the rotors' thrust for attitude control


def _cmd_plan(args: argparse.Namespace) -> int:
    mission, result, elapsed = plan_mission(args.file, args.v_max, args.a_max)
    if args.output:
        write_trajectory(result, mission, args.output)
    summary = plan_summary(mission, result, elapsed, args.output)
    if args.json:
        print(json.dumps(summary))
        return EXIT_OK
    axes = "N, E, D"

    def triple(v):
        return ", ".join(f"{x:.2f}" for x in v)

    print(f"mission       {mission.source}: {summary['waypoints']} waypoints, planner "
          f"{result.planner} ({mission.time_allocation} time allocation)")
    print(f"trajectory    {result.segments} segments, {result.duration_s:.2f} s "
          f"(planned in {1000 * elapsed:.1f} ms)")
    print(f"peak speed    {summary['max_speed_m_s']:.3f} m/s of {mission.limits.speed_m_s:g} "
          f"({axes}: {triple(summary['max_speed_axes_m_s'])})")
    print(f"peak accel    {summary['max_accel_m_s2']:.3f} m/s^2 of "
          f"{mission.limits.accel_m_s2:g} ({axes}: {triple(summary['max_accel_axes_m_s2'])})")
    print(f"peak jerk     {summary['max_jerk_m_s3']:.3f} m/s^3 ({axes}: "
          f"{triple(summary['max_jerk_axes_m_s3'])})")
    print(f"peak yaw rate {summary['max_yaw_rate_deg_s']:.1f} deg/s of "
          f"{summary['limits']['yaw_rate_max_deg_s']:g}")
    for leg in result.legs:
        print(f"leg           waypoints {leg.first}-{leg.last}: K = {leg.time_scale:.4f} "
              f"(limited by {leg.limiting}), {leg.duration_s:.2f} s")
    if args.output:
        print(f"written       {args.output} (companion run --trajectory, sitl-plant sim, the "
              f"API's load)")
    return EXIT_OK


def _airframe(args: argparse.Namespace, root: Section | None):
    if args.airframe:  # a path on the command line is relative to where it was typed
        return load_airframe(args.airframe, "--airframe", "airframe")
    if root is not None:  # one in the file, to the file
        return load_airframe(root.raw("airframe", "generic-quad-x"), args.file, "airframe",
                             Path(args.file).parent)
    return load_airframe("generic-quad-x", "--airframe", "airframe")


def _cmd_preview(args: argparse.Namespace) -> int:
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise ConfigError("--duration: expected a positive number of seconds")
    result = mission = None
    if is_mission_file(args.file):
        mission, result, _ = plan_mission(args.file, args.v_max, args.a_max)
        traj = result.trajectory
        airframe = _airframe(args, None)
        root = None
    else:
        doc = load_yaml(args.file)
        root = Section(doc, args.file)
        section = root.section("trajectory") if root.has("trajectory") else Section(doc, args.file)
        traj = trajectory_from_config(section)
        airframe = _airframe(args, root)
    if args.duration is not None:
        duration = args.duration
    elif isinstance(traj, PiecewisePolynomial):
        duration = traj.duration_s
    else:
        duration = float(root.data.get("duration_s", 20.0)) if root is not None else 20.0
    t = np.arange(0.0, duration + 1e-9, 1.0 / SAMPLE_RATE_HZ)
    d, _ = traj.sample(t)
    speed = np.linalg.norm(d[:, 1], axis=1)
    acc = np.linalg.norm(d[:, 2], axis=1)
    jerk = np.linalg.norm(d[:, 3], axis=1)
    force = airframe.mass_kg * (np.array([0.0, 0.0, GRAVITY_M_S2]) - d[:, 2])
    thrust = np.linalg.norm(force, axis=1)
    tilt_deg = np.degrees(np.arccos(np.clip(force[:, 2] / thrust, -1.0, 1.0)))
    available = THRUST_MARGIN * airframe.thrust_max_n
    feasible = thrust.max() <= available and tilt_deg.max() <= MAX_TILT_DEG
    print(f"trajectory    {traj.kind}, {duration:.2f} s")
    print(f"peak speed    {speed.max():.3f} m/s at t = {t[speed.argmax()]:.2f} s")
    print(f"peak accel    {acc.max():.3f} m/s^2, peak jerk {jerk.max():.3f} m/s^3")
    print(f"on {airframe.name}: thrust up to {thrust.max():.2f} N of {available:.2f} N "
          f"({THRUST_MARGIN:.0%} of max), tilt up to {tilt_deg.max():.1f} deg "
          f"(limit {MAX_TILT_DEG:.0f})")
    print("feasible" if feasible else "NOT feasible for this airframe")
    if args.output:
        if result is not None:
            from mission.plots import preview_figure

            preview_figure(result, mission.limits, args.output,
                           f"{mission.source}: {result.planner}, {result.duration_s:.1f} s")
        else:
            _trajectory_figure(t, d, args.output)
        print(f"written       {args.output}")
    return EXIT_OK if feasible else EXIT_INFEASIBLE


def _trajectory_figure(t: np.ndarray, d: np.ndarray, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
    axes[0].plot(d[:, 0, 1], d[:, 0, 0])
    axes[0].set_xlabel("east (m)")
    axes[0].set_ylabel("north (m)")
    axes[0].set_aspect("equal", adjustable="datalim")
    axes[1].plot(t, np.linalg.norm(d[:, 1], axis=1), label="speed (m/s)")
    axes[1].plot(t, np.linalg.norm(d[:, 2], axis=1), label="acceleration (m/s²)")
    axes[1].set_xlabel("time (s)")
    axes[1].legend()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _limits_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--v-max", type=float, help="speed limit, m/s (overrides the file's)")
    p.add_argument("--a-max", type=float, help="acceleration limit, m/s^2 (overrides the file's)")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="mission", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("plan", help="plan a mission and summarise it")
    p.add_argument("file", help="mission .yaml or QGroundControl .plan")
    p.add_argument("-o", "--output", metavar="JSON", help="write the trajectory (JSON)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    _limits_arguments(p)
    p.set_defaults(func=_cmd_plan)
    preview = sub.add_parser("preview", help="plan and speed views, thrust and tilt margins")
    preview.add_argument("file", help="mission (.yaml, .plan), scenario or trajectory file")
    preview.add_argument("--airframe", help="shipped name or .yaml (default: the file's, "
                                            "else generic-quad-x)")
    preview.add_argument("--duration", type=float, help="seconds to sample (periodic paths)")
    preview.add_argument("-o", "--output", "--plot", dest="output", metavar="PNG",
                         help="write the figure")
    _limits_arguments(preview)
    preview.set_defaults(func=_cmd_preview)
    from mission.fly import add_fly_parser
    from mission.report import add_report_parser
    from mission.upload import add_upload_parser

    add_fly_parser(sub)
    add_report_parser(sub)
    add_upload_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    return run_command("mission", build_parser(), argv)


if __name__ == "__main__":
    sys.exit(main())
