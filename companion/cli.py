"""``companion``: the companion-computer side.

``companion airframes [NAME]`` lists the shipped airframes, or shows one with the figures a
controller derives from it (hover command, thrust-to-weight, allocation matrix).
``companion run`` flies; ``companion identify RUN_DIR --mass KG`` fits the thrust curve and
motor lag from a flight's log (:mod:`companion.identify`).
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from companion.airframes import load_airframe, shipped_names
from companion.cli_support import run_command

EXIT_OK, EXIT_FLIGHT_ABORTED, EXIT_REFUSED = 0, 1, 2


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


def _check_run_arguments(args: argparse.Namespace) -> None:
    if args.duration is not None and not args.duration > 0:
        raise ValueError(f"--duration: expected a positive number of seconds, got {args.duration}")
    if args.log_max_mb is not None and not args.log_max_mb >= 0.01:
        raise ValueError(f"--log-max-mb: expected a size of at least 0.01 MB, got "
                         f"{args.log_max_mb}")


def _signing_key(args: argparse.Namespace) -> bytes | None:
    """``--signing-key``'s key (None: unsigned; ``--accept-unsigned`` needs a key)."""
    if args.signing_key is not None:
        from companion.mavlink import signing_key_from_file

        return signing_key_from_file(args.signing_key)
    if args.accept_unsigned:
        raise ValueError("--accept-unsigned: only with --signing-key")
    return None


def _cmd_run(args: argparse.Namespace) -> int:
    import asyncio
    import json
    import time
    from pathlib import Path

    from companion.daemon.flight_config import load_flight_config
    from companion.daemon.link import MavlinkLink
    from companion.daemon.runlog import RunLog
    from companion.daemon.service import COMPONENT_ID, CompanionService

    _check_run_arguments(args)
    config = load_flight_config(args.config, args.trajectory, args.duration)
    if args.check:
        plan = (f"{type(config.plan.trajectory).__name__} for {config.plan.duration_s:g} s"
                if config.plan is not None else "none (API)")
        print(f"{args.config}: ok: {config.controller_kind} in {config.mode} mode, belief "
              f"{config.belief.name} {config.belief.mass_kg:.4g} kg, trajectory {plan}")
        return EXIT_OK
    link = MavlinkLink(args.connect, 1, COMPONENT_ID, _signing_key(args), args.accept_unsigned)
    one_shot = config.plan is not None and not args.serve
    if not one_shot and args.api is None:
        raise ValueError("nothing to do: give a trajectory (--trajectory or in the config) "
                         "or --serve with --api")
    run_dir = Path(args.run_dir or Path("runs") / time.strftime("%Y%m%d-%H%M%S"))
    service = CompanionService(link, config, args.autopilot, None, one_shot)
    if args.warm_start:
        service.load_state(args.warm_start)
    api = None
    if args.api is not None:
        from companion.daemon.api import ControlApi

        api = ControlApi(service, args.api, args.api_token_file)
    service.warm_up()  # blocks for seconds on a cold cache: before the API listens
    service.run_log = RunLog(run_dir, None if args.log_max_mb is None
                             else int(args.log_max_mb * 1e6))
    link.recorder = service.run_log

    async def main() -> dict:
        if api is not None:
            await api.start()
        try:
            return await service.run()
        finally:
            if api is not None:
                await api.stop()

    summary = asyncio.run(main())
    service.save_state(run_dir / "estimates.pkl")
    summary["run_dir"] = str(run_dir)
    print(json.dumps(summary))
    if summary["refusal"]:
        print(f"companion: refused: {summary['refusal']}", file=sys.stderr)
        return EXIT_REFUSED
    return EXIT_OK if summary["completed"] or not one_shot else EXIT_FLIGHT_ABORTED


def _cmd_identify(args: argparse.Namespace) -> int:
    import json
    from pathlib import Path

    from companion.identify import fit_thrust_curve, read_tlog

    run_dir = Path(args.run_dir)
    log = run_dir / "flight.tlog" if run_dir.is_dir() else run_dir
    airframe, output_range = None, None
    if args.config:
        from companion.daemon.flight_config import load_flight_config

        config = load_flight_config(args.config)
        airframe, output_range = config.belief, config.motor_output_range
    fit = fit_thrust_curve(read_tlog(log), args.mass, airframe, output_range)
    if args.json:
        print(json.dumps({"max_thrust_n": fit.max_thrust_n, "expo": fit.expo,
                          "time_constant_s": fit.time_constant_s,
                          "residual_rms_n": fit.residual_rms_n, "windows": fit.windows,
                          "thrust_range": list(fit.thrust_range),
                          "lag_source": fit.lag_source}))
        return EXIT_OK
    lo, hi = fit.thrust_range
    print(f"# {log}: {fit.windows} windows, normalised thrust {lo:.2f}-{hi:.2f}, residual "
          f"{fit.residual_rms_n:.3g} N rms; motor lag from the {fit.lag_source}; paste into "
          f"the flight configuration:")
    if fit.lag_source == "setpoints":
        print("# (give --config to fit the lag on the reported motor outputs instead of the "
              "setpoints, whose lag includes the autopilot's)")
    if hi - lo < 0.1:
        print("# the thrust hardly varied: expo is poorly determined (fly climbs and descents)")
    print(fit.toml(), end="")
    return EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="companion", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    frames = sub.add_parser("airframes", help="list shipped airframes or show one")
    frames.add_argument("name", nargs="?", help="shipped name or airframe .yaml file")
    frames.set_defaults(func=_cmd_airframes)
    run = sub.add_parser("run", help="fly offboard with an adaptive controller")
    run.add_argument("--connect", required=True,
                     help="udpin://HOST:PORT, udpout://HOST:PORT, tcp://HOST:PORT or "
                          "serial:///dev/ttyX:BAUD")
    run.add_argument("--autopilot", default="auto", choices=("px4", "ardupilot", "auto"),
                     help="autopilot profile (auto: from the HEARTBEAT)")
    run.add_argument("--config", required=True,
                     help="flight configuration (.toml or .yaml), e.g. configs/seed000-quad.toml")
    run.add_argument("--trajectory", help="trajectory file (scenario syntax) to fly: arm, take "
                                          "off, fly it, land")
    run.add_argument("--duration", type=float, help="seconds of the trajectory to fly "
                                                     "(periodic trajectories)")
    run.add_argument("--run-dir", help="where flight.tlog, controller.csv and estimates.pkl go "
                                       "(default runs/YYYYmmdd-HHMMSS)")
    run.add_argument("--signing-key", metavar="FILE",
                     help="MAVLink 2 signing: 32 raw bytes or a passphrase (hashed with SHA-256 "
                          "as MAVProxy does); everything sent is signed and only signed "
                          "packets are taken")
    run.add_argument("--accept-unsigned", action="store_true",
                     help="with --signing-key: take unsigned packets from the autopilot too")
    run.add_argument("--log-max-mb", type=float, metavar="MB",
                     help="cap the run directory's logs at about MB (each file rotated to "
                          "NAME.1 at a quarter of it); default: unbounded, ~600 MB per hour")
    run.add_argument("--warm-start", help="estimates.pkl of an earlier run to start from")
    run.add_argument("--api", help="local control API: unix:PATH (0600) or "
                                   "tcp://127.0.0.1:PORT (needs --api-token-file)")
    run.add_argument("--api-token-file", help="file holding the API's bearer token (TCP)")
    run.add_argument("--serve", action="store_true",
                     help="stay up for API commands instead of flying the configured trajectory")
    run.add_argument("--check", action="store_true",
                     help="validate the configuration and trajectory, then exit (0 or 2)")
    run.set_defaults(func=_cmd_run)
    ident = sub.add_parser("identify", help="fit the thrust curve and motor lag from a run "
                                            "directory's flight.tlog (known mass)")
    ident.add_argument("run_dir", help="run directory of a rate-mode flight (or its flight.tlog)")
    ident.add_argument("--mass", type=float, required=True, help="the vehicle's mass (kg)")
    ident.add_argument("--config", help="the flight configuration flown: its belief's rotor "
                                         "speeds let the motor lag be fitted on the reported "
                                         "motor outputs")
    ident.add_argument("--json", action="store_true", help="print one JSON object")
    ident.set_defaults(func=_cmd_identify)
    return parser


def main(argv: list[str] | None = None) -> int:
    return run_command("companion", build_parser(), argv)


if __name__ == "__main__":
    sys.exit(main())
