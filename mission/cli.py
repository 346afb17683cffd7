"""``mission``: check what a trajectory asks of a vehicle before flying it.

``mission preview FILE.yaml [--airframe NAME] [--duration S] [--plot out.png]`` reads the
``trajectory`` mapping of FILE (a scenario file, or a file holding just that mapping), samples
it at 100 Hz and prints its peak speed, acceleration and jerk and what it demands of the
airframe: the collective thrust ``m ‖g e3 − a‖`` against the rotors' maximum and the tilt.
Exit status 0 when the airframe can fly it, 1 when it cannot, 2 for a bad file.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from companion.airframes import load_airframe
from companion.cli_support import run_command
from companion.config import ConfigError, Section, load_yaml
from companion.trajectory import PiecewisePolynomial, trajectory_from_config
from companion.types import GRAVITY_M_S2

EXIT_OK, EXIT_INFEASIBLE = 0, 1
SAMPLE_RATE_HZ = 100.0
MAX_TILT_DEG = 60.0  # the geometric controllers' default tilt limit
THRUST_MARGIN = 0.8  # leave 20 % of the rotors' thrust for attitude control


def _cmd_preview(args: argparse.Namespace) -> int:
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise ConfigError("--duration: expected a positive number of seconds")
    doc = load_yaml(args.file)
    root = Section(doc, args.file)
    section = root.section("trajectory") if root.has("trajectory") else Section(doc, args.file)
    traj = trajectory_from_config(section)
    if args.airframe:  # a path on the command line is relative to where it was typed
        airframe = load_airframe(args.airframe, "--airframe", "airframe")
    else:  # one in the file, to the file
        airframe = load_airframe(root.raw("airframe", "generic-quad-x"), args.file, "airframe",
                                 Path(args.file).parent)
    if args.duration is not None:
        duration = args.duration
    elif isinstance(traj, PiecewisePolynomial):
        duration = traj.duration_s
    else:
        duration = float(doc.get("duration_s", 20.0)) if isinstance(doc, dict) else 20.0
    t = np.arange(0.0, duration + 1e-9, 1.0 / SAMPLE_RATE_HZ)
    d = np.array([traj.derivatives(s) for s in t])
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
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
        axes[0].plot(d[:, 0, 1], d[:, 0, 0])
        axes[0].set_xlabel("east (m)")
        axes[0].set_ylabel("north (m)")
        axes[0].set_aspect("equal", adjustable="datalim")
        axes[1].plot(t, speed, label="speed (m/s)")
        axes[1].plot(t, acc, label="acceleration (m/s²)")
        axes[1].set_xlabel("time (s)")
        axes[1].legend()
        fig.savefig(args.plot, dpi=110)
        plt.close(fig)
    return EXIT_OK if feasible else EXIT_INFEASIBLE


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="mission", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    preview = sub.add_parser("preview", help="peak speed, acceleration, thrust and tilt")
    preview.add_argument("file", help="scenario or trajectory YAML file")
    preview.add_argument("--airframe", help="shipped name or .yaml (default: the file's, "
                                            "else generic-quad-x)")
    preview.add_argument("--duration", type=float, help="seconds to sample (periodic paths)")
    preview.add_argument("--plot", metavar="PNG", help="write the path and speed profile")
    preview.set_defaults(func=_cmd_preview)
    return parser


def main(argv: list[str] | None = None) -> int:
    return run_command("mission", build_parser(), argv)


if __name__ == "__main__":
    sys.exit(main())
