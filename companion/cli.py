"""``companion``: the companion-computer side.

``companion airframes [NAME]`` lists the shipped airframes, or shows one with the figures a
controller derives from it (hover command, thrust-to-weight, allocation matrix).
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from companion.airframes import load_airframe, shipped_names
from companion.cli_support import run_command

EXIT_OK, EXIT_FLIGHT_ABORTED = 0, 1


def _describe(spec: str) -> str:
    af = load_airframe(spec, "<command line>", "NAME")
    j = af.inertia_kg_m2
    lines = [
        f"name              {af.name}",
        f"mass              {af.mass_kg:.4g} kg",
        f"inertia           diag [{j[0, 0]:.4g}, {j[1, 1]:.4g}, {j[2, 2]:.4g}] kg m^2",
        f"geometry          {af.geometry}, {af.rotor_count} rotors, arm {af.arm_length_m:.4g} m",
        f"motor             {af.motor.model}, k_f {af.motor.k_f_n_s2:.4g} N/(rad/s)^2, "
        f"{af.motor.speed_min_rad_s:g}-{af.motor.speed_max_rad_s:g} rad/s, "
        f"lag {af.motor.time_constant_s * 1e3:.3g} ms",
        f"thrust-to-weight  {af.thrust_to_weight:.3f}",
        f"hover command     {af.hover_command:.4f} (normalised)",
        "allocation B      [f, Mx, My, Mz] = B T",
    ]
    with np.printoptions(precision=4, suppress=True):
        lines += ["  " + row for row in str(af.allocation_matrix()).splitlines()]
    return "\n".join(lines)


def _cmd_airframes(args: argparse.Namespace) -> int:
    if args.name:
        print(_describe(args.name))
    else:
        for name in shipped_names():
            af = load_airframe(name)
            print(f"{name:16s} {af.mass_kg:6.3f} kg  {af.geometry:9s} T/W {af.thrust_to_weight:.2f}")
    return EXIT_OK


def _cmd_run(args: argparse.Namespace) -> int:
    import asyncio
    import json
    import time
    from pathlib import Path

    from companion.airframes import with_fields
    from companion.config import Section, load_yaml
    from companion.control import CONTROLLER_TYPES, build_controller
    from companion.link import MavlinkLink
    from companion.runlog import RunLog
    from companion.service import COMPONENT_ID, CompanionService, FlightPlan
    from companion.trajectory import trajectory_from_config

    if args.autopilot != "px4":
        raise ValueError("--autopilot: only px4 is supported so far")
    path = Path(args.config)
    root = Section(load_yaml(path), str(path))
    airframe_spec = root.raw("airframe")
    ctl = root.section("controller")
    kind = ctl.str("type", "icl", choices=tuple(CONTROLLER_TYPES))
    belief = with_fields(airframe_spec, ctl.raw("belief", {}) or {}, str(path),
                         "controller.belief", path.parent)
    controller = build_controller(kind, belief, ctl)
    plan = FlightPlan(trajectory_from_config(root.section("trajectory")),
                      root.float("duration_s", min=0.0, min_exclusive=True),
                      root.float("estimate_rate_hz", 10.0, min=0.1, max=50.0))
    root.done()
    link = MavlinkLink(args.connect, 1, COMPONENT_ID)
    run_dir = Path(args.run_dir or Path("runs") / time.strftime("%Y%m%d-%H%M%S"))
    summary = asyncio.run(CompanionService(link, controller, belief, plan,
                                           RunLog(run_dir)).run())
    summary["run_dir"] = str(run_dir)
    print(json.dumps(summary))
    return EXIT_OK if summary["completed"] else EXIT_FLIGHT_ABORTED


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="companion", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    frames = sub.add_parser("airframes", help="list shipped airframes or show one")
    frames.add_argument("name", nargs="?", help="shipped name or airframe .yaml file")
    frames.set_defaults(func=_cmd_airframes)
    run = sub.add_parser("run", help="fly one offboard flight with an adaptive controller")
    run.add_argument("--connect", required=True, help="udpin://HOST:PORT or udpout://HOST:PORT")
    run.add_argument("--autopilot", default="px4", choices=("px4", "ardupilot", "auto"))
    run.add_argument("--config", required=True, help="flight YAML: airframe, controller, "
                                                     "trajectory, duration_s")
    run.add_argument("--run-dir", help="where flight.tlog and controller.csv go "
                                       "(default runs/YYYYmmdd-HHMMSS)")
    run.set_defaults(func=_cmd_run)
    return parser


def main(argv: list[str] | None = None) -> int:
    return run_command("companion", build_parser(), argv)


if __name__ == "__main__":
    sys.exit(main())
