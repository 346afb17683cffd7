"""``sitl-plant``: the simulated multirotor.

``sitl-plant sim SCENARIO.yaml [--json] [--timeseries out.csv] [--plot out.png]`` runs the
plant and a controller in one process and prints a summary (or one JSON object with
``--json``). Exit status: 0 when the run ended ``ok``, 1 when it ``crashed`` or ``diverged``,
2 for a bad scenario file or option.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from companion.cli_support import run_command

EXIT_OK, EXIT_FLIGHT_FAILED = 0, 1


def _summary(result, scenario_path: str) -> str:
    tr = result.tracking
    lines = [
        f"scenario      {scenario_path}",
        f"status        {result.status}",
        f"simulated     {result.sim_time_s:.2f} s in {result.wall_time_s:.2f} s wall "
        f"({result.sim_time_s / max(result.wall_time_s, 1e-9):.0f}x real time)",
        f"truth         mass {result.truth_mass_kg:.3f} kg, inertia "
        f"[{', '.join(f'{v:.4f}' for v in result.truth_inertia_kg_m2)}] kg m^2",
    ]
    est = result.estimates
    if est is None:
        lines.append("estimates     none (fixed-parameter controller)")
    else:
        parts = []
        if est.get("mass") is not None:
            parts.append(f"mass {est['mass']:.3f} kg")
        if est.get("inertia") is not None:
            parts.append(f"inertia [{', '.join(f'{v:.4f}' for v in est['inertia'])}] kg m^2")
        lines.append("estimates     " + ", ".join(parts))
    if tr["rmse_m"] is not None:
        lines += [
            f"tracking      RMSE {tr['rmse_m'] * 100:.2f} cm, max {tr['max_error_m'] * 100:.2f} cm, "
            f"final {tr['final_error_m'] * 100:.2f} cm",
            f"z steady      {tr['z_steady_state_error_m'] * 100:.2f} cm (mean |e_z|, last 20 % of the run)",
        ]
    return "\n".join(lines)


class _Progress:
    """A progress bar on stderr for interactive runs (shown after 2 s of wall time)."""

    def __init__(self, total_s: float) -> None:
        from tqdm import tqdm

        self.bar = tqdm(total=round(total_s), unit="sim s", delay=2.0, file=sys.stderr,
                        leave=False, disable=not sys.stderr.isatty())
        self.done = 0

    def __call__(self, t_s: float) -> None:
        self.bar.update(int(t_s) - self.done)
        self.done = int(t_s)

    def close(self) -> None:
        self.bar.close()


def _cmd_sim(args: argparse.Namespace) -> int:
    from sitl_plant.harness.runner import run
    from sitl_plant.harness.scenario import load_scenario

    scenario = load_scenario(args.scenario)
    if args.check:
        print(f"{args.scenario}: ok: {scenario.airframe.name} {scenario.airframe.mass_kg:.4g} kg, "
              f"{scenario.controller_type}, {scenario.duration_s:g} s, "
              f"{len(scenario.events)} events")
        return EXIT_OK
    progress = _Progress(scenario.duration_s)
    try:
        result = run(scenario, progress=progress)
    finally:
        progress.close()
    if args.timeseries:
        import numpy as np

        from sitl_plant.harness.runner import COLUMNS

        np.savetxt(args.timeseries, result.timeseries, delimiter=",", header=",".join(COLUMNS),
                   comments="", fmt="%.9g")
    if args.plot:
        from sitl_plant.harness.plot import plot_run

        plot_run(result, args.plot, f"{Path(args.scenario).name}: {scenario.controller_type}")
    if args.json:
        print(json.dumps(result.to_json()))
    else:
        print(_summary(result, args.scenario))
    return EXIT_OK if result.status == "ok" else EXIT_FLIGHT_FAILED


def _version(text: str) -> tuple[int, int, int]:
    parts = text.strip().lstrip("v").split(".")
    if len(parts) != 3 or not all(p.isdigit() and int(p) < 256 for p in parts):
        raise ValueError(f"--px4-version: expected MAJOR.MINOR.PATCH (e.g. 1.15.4), got {text!r}")
    return int(parts[0]), int(parts[1]), int(parts[2])


def _param_overrides(assignments: list[str]) -> dict[str, float]:
    """``--param NAME=VALUE`` (repeated) as a mapping; a one-line error for a bad one."""
    overrides: dict[str, float] = {}
    for assignment in assignments:
        name, _, value = assignment.partition("=")
        try:
            overrides[name] = float(value)
        except ValueError:
            raise ValueError(f"--param {assignment!r}: expected NAME=NUMBER") from None
    return overrides


def _served_vehicle(args: argparse.Namespace, params, firmware):
    """The vehicle ``serve`` flies: the scenario's (airframe, rates, sensors, events), or the
    airframe's with the defaults."""
    from companion.airframes import load_airframe
    from sitl_plant.vehicle import SimulatedVehicle

    if args.scenario:
        from sitl_plant.harness.scenario import load_scenario

        sc = load_scenario(args.scenario)
        return SimulatedVehicle(sc.airframe, sc.control_rate_hz, sc.physics_rate_hz, params,
                                sc.sensors, sc.seed, sc.events, firmware=firmware)
    return SimulatedVehicle(load_airframe(args.airframe, "--airframe", "airframe"),
                            params=params, firmware=firmware)


def _cmd_serve(args: argparse.Namespace) -> int:
    import asyncio

    from sitl_plant.bridge import Bridge
    from sitl_plant.firmware import PERSONALITIES
    from sitl_plant.firmware.params import Parameters
    from sitl_plant.serve import serve

    if not args.speed > 0:
        raise ValueError("--speed: expected a positive number")
    if not 0 <= args.instance <= 200:
        raise ValueError("--instance: expected 0..200")
    firmware = PERSONALITIES[args.personality]
    params = None
    if args.params and Path(args.params).exists():
        params = Parameters.load(args.params, firmware.param_specs)
    overrides = _param_overrides(args.param or [])
    vehicle = _served_vehicle(args, params, firmware)
    for name, value in overrides.items():
        vehicle.autopilot.params.set(name, value)
    if args.px4_version is not None:
        if args.personality != "px4":
            raise ValueError("--px4-version: only with --personality px4")
        vehicle.autopilot.version = _version(args.px4_version)
    signing = None
    if args.signing_key:
        from sitl_plant.signing import SigningPolicy

        signing = SigningPolicy(SigningPolicy.key_from_file(args.signing_key), args.gcs_unsigned)
    from sitl_plant.impairment import LinkImpairment

    impairment = LinkImpairment(args.link_loss, args.link_delay_ms / 1000.0,
                                args.link_jitter_ms / 1000.0, args.link_direction,
                                args.link_seed)
    if args.lockstep and impairment.loss > 0.0:
        raise ValueError("--link-loss: not with --lockstep (a lost state or setpoint would "
                         "stall lockstep for its guard time); serve in real time (--speed)")
    bridge = Bridge(vehicle, args.instance, args.params, signing, args.ground_truth,
                    impairment if impairment.active else None)
    truth = None
    if args.truth_log:
        from sitl_plant.truthlog import TruthLog

        truth = TruthLog(args.truth_log, vehicle.plant.n_rotors)
    asyncio.run(serve(vehicle, bridge, args.speed, args.duration, lockstep=args.lockstep,
                      truth_log=truth))
    return EXIT_OK


def _cmd_campaign(args: argparse.Namespace) -> int:
    from sitl_plant.campaign.runner import read_rows, run_campaign, write_rows
    from sitl_plant.campaign.spec import load_campaign
    from sitl_plant.campaign.summary import summarise, table

    if args.workers is not None and args.workers < 1:
        raise ValueError(f"--workers: expected 1 or more, got {args.workers}")
    if args.ray_address and args.backend != "ray":
        raise ValueError("--ray-address: only with --backend ray")
    spec = load_campaign(args.file)
    out = Path(args.output)
    if out.suffix.lower() not in (".csv", ".parquet"):
        raise ValueError(f"-o {out}: results go to a .csv or .parquet file")
    kept = read_rows(out) if args.resume and out.exists() else []
    done = {int(r["run"]) for r in kept}
    bar = _Bar(spec.runs - len(done)) if sys.stderr.isatty() else None
    try:
        rows = kept + run_campaign(spec, args.workers, done,
                                   None if bar is None else bar.update, args.backend,
                                   args.ray_address)
    finally:
        if bar is not None:
            bar.close()
    write_rows(out, rows)
    if args.plot:
        from sitl_plant.campaign.plots import plot_campaign

        plot_campaign(rows, Path(args.plot), Path(args.file).name)
    summary = summarise(rows)
    failed = sum(n for status, n in summary["status"].items() if status != "ok")
    if args.json:
        print(json.dumps({"runs": len(rows), "ok": len(rows) - failed, "failed": failed,
                          "results": str(out), "summary": summary}))
    else:
        print(table(summary))
        print(f"results: {out}")
    return EXIT_OK


class _Bar:
    """Runs done, and an estimate of the time left, on one terminal line."""

    def __init__(self, total: int) -> None:
        import time

        self.total, self.started, self._time = total, time.monotonic(), time.monotonic

    def update(self, done: int, total: int) -> None:
        elapsed = self._time() - self.started
        left = elapsed / done * (total - done) if done else float("nan")
        sys.stderr.write(f"\r{done}/{total} runs, {elapsed:.0f} s, about {left:.0f} s left  ")
        sys.stderr.flush()

    def close(self) -> None:
        sys.stderr.write("\n")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="sitl-plant", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    _add_sim_parser(sub)
    _add_campaign_parser(sub)
    _add_serve_parser(sub)
    return parser


def _add_sim_parser(sub) -> None:
    sim = sub.add_parser("sim", help="run a scenario in-process (plant + controller)")
    sim.add_argument("scenario", help="scenario YAML file")
    sim.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    sim.add_argument("--timeseries", metavar="CSV", help="write one row per control step")
    sim.add_argument("--plot", metavar="PNG", help="write position, error and estimate plots")
    sim.add_argument("--check", action="store_true",
                     help="validate the scenario, then exit (0 or 2) without running it")
    sim.set_defaults(func=_cmd_sim)


def _add_campaign_parser(sub) -> None:
    camp = sub.add_parser("campaign", help="many harness runs of one scenario, values varied "
                                           "(Monte-Carlo, sweeps) on a local process pool")
    camp.add_argument("file", help="campaign file: scenario, runs, seed, vary")
    camp.add_argument("--backend", choices=("local", "ray"), default="local",
                      help="local: a process pool; ray: a Ray cluster or a local Ray instance")
    camp.add_argument("--workers", type=int,
                      help="processes (default: the CPU count); with ray, a local instance's CPUs")
    camp.add_argument("--ray-address", metavar="ADDR",
                      help="a running Ray cluster (host:port of its head); default: start one here")
    camp.add_argument("-o", "--output", default="campaign.csv",
                      help="results table: .csv, or .parquet (pyarrow: the parquet extra)")
    camp.add_argument("--resume", action="store_true",
                      help="keep the runs already in the results and run the rest")
    camp.add_argument("--plot", metavar="DIR",
                      help="write the errors' distributions and each error against each "
                           "varied key")
    camp.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    camp.set_defaults(func=_cmd_campaign)


def _add_serve_parser(sub) -> None:
    srv = sub.add_parser("serve", help="run the vehicle as a MAVLink 2 endpoint (PX4 SITL ports)")
    srv.add_argument("--airframe", default="generic-quad-x", help="shipped name or .yaml file")
    srv.add_argument("--scenario", help="scenario YAML: airframe, sensors, events, rates, seed")
    srv.add_argument("--speed", type=float, default=1.0, help="simulated seconds per wall second")
    srv.add_argument("--instance", type=int, default=0, help="N: sysid 1+N, ports offset by N")
    srv.add_argument("--params", metavar="JSON", help="parameter file (loaded, saved on request)")
    srv.add_argument("--param", action="append", metavar="NAME=VALUE",
                     help="set a parameter at start (repeatable), e.g. GUID_OPTIONS=8")
    srv.add_argument("--personality", choices=("px4", "ardupilot"), default="px4",
                     help="which autopilot the vehicle behaves as on the wire")
    srv.add_argument("--px4-version", metavar="X.Y.Z",
                     help="the PX4 release reported in AUTOPILOT_VERSION (default 1.13.3, the "
                          "last taking SET_ACTUATOR_CONTROL_TARGET; from 1.14 it is ignored)")
    srv.add_argument("--duration", type=float, help="stop after this much simulated time (s)")
    srv.add_argument("--lockstep", action="store_true",
                     help="advance only as far as the offboard link's setpoints allow")
    srv.add_argument("--truth-log", metavar="CSV", help="write the true state every period")
    srv.add_argument("--link-loss", type=float, default=0.0, metavar="P",
                     help="offboard link: drop each datagram with probability P")
    srv.add_argument("--link-delay-ms", type=float, default=0.0, metavar="D",
                     help="offboard link: delay each datagram D ms (wall time)")
    srv.add_argument("--link-jitter-ms", type=float, default=0.0, metavar="J",
                     help="offboard link: and a further uniform 0..J ms (reorders)")
    srv.add_argument("--link-direction", default="both",
                     choices=("both", "to-client", "from-client"),
                     help="which direction the impairment acts on")
    srv.add_argument("--link-seed", type=int, default=0, help="the impairment's random seed")
    srv.add_argument("--ground-truth", action="store_true",
                     help="stream HIL_STATE_QUATERNION (the true state) on the offboard link")
    srv.add_argument("--signing-key", metavar="FILE",
                     help="MAVLink 2 signing: 32-byte key or passphrase file")
    srv.add_argument("--gcs-unsigned", choices=("none", "telemetry", "all"), default="telemetry",
                     help="unsigned messages taken on the ground-station link when signing")
    srv.set_defaults(func=_cmd_serve)


def main(argv: list[str] | None = None) -> int:
    return run_command("sitl-plant", build_parser(), argv)


if __name__ == "__main__":
    sys.exit(main())
