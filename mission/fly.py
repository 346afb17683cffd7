"""``mission fly``: plan a mission and fly it, on the SITL plant or through a running daemon.

``--sim`` (the embedded default) starts ``sitl-plant serve`` (lockstep, a free SITL instance,
the true state logged to ``truth.csv``) and ``companion run`` (ICL in rate mode, the plan as
its trajectory, a local API for progress) as processes, flies take-off, the plan and
landing, and stops both on every exit path (the flight's end, an error, Ctrl-C, SIGTERM).
The plan starts where the take-off leaves the vehicle, above home at the first waypoint's
altitude: when the first waypoint is elsewhere, the path to it is planned too.

``--connect unix:PATH`` (or ``tcp://127.0.0.1:PORT`` with ``--api-token-file``) hands the
plan to a running daemon (``companion run --serve --api ...``) through its local API
(``load``, then ``start``) and follows it until it lands or holds.

The result (``--json``: one object) has ``status`` (``ok``, ``failed``), ``tracking``
(``rmse_m``, ``max_error_m`` over the flown plan), ``waypoint_errors_m`` (closest approach of
the flown path to each waypoint), ``estimates`` and, with ``--sim``, ``truth``. Exit status 0
when the plan was flown, 1 when the flight failed, 2 for bad input, 130 interrupted.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import signal
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from companion.airframes import load_airframe
from companion.config import ConfigError, load_config
from mission.api_client import EXIT_USAGE, ApiClient, ApiError, read_token
from mission.flown import path_errors, track_errors
from mission.planner import Waypoint, plan
from mission.planning import plan_mission, write_trajectory
from mission.rundir import last_flight, read_csv

EXIT_OK, EXIT_FAILED, EXIT_INTERRUPTED = 0, 1, 130
START_TIMEOUT_S = 300.0  # both processes warm up (a cold numba cache compiles for a while)
FLIGHT_MARGIN_S = 240.0  # wall time beyond the plan's own duration (take-off, landing)
POLL_S = 0.5
START_TOLERANCE_M = 0.05  # a first waypoint this close to the take-off point is the start
GEOFENCE_MARGIN_M = 10.0
CONNECTED_TIME_FACTOR = 4.0  # a daemon's vehicle may be simulated slower than real time


class FlightError(Exception):
    """Why the flight cannot go on (one line) and the exit status it ends with."""

    def __init__(self, message: str, status: int = EXIT_FAILED) -> None:
        super().__init__(message)
        self.status = status


def add_fly_parser(sub) -> None:
    fly = sub.add_parser("fly", help="fly a mission (SITL, or a running daemon)")
    fly.add_argument("file", help="mission .yaml or QGroundControl .plan")
    how = fly.add_mutually_exclusive_group(required=True)
    how.add_argument("--sim", action="store_true",
                     help="start the SITL plant and the companion here, fly, stop both")
    how.add_argument("--connect", metavar="API",
                     help="a running daemon's local API: unix:PATH or tcp://127.0.0.1:PORT")
    fly.add_argument("--api-token-file", help="the API's token (TCP)")
    fly.add_argument("--airframe", default="seed000-quad",
                     help="--sim: the simulated vehicle (shipped name or .yaml)")
    fly.add_argument("--config", help="--sim: companion flight configuration to start from "
                                      "(default: ICL in rate mode on the airframe)")
    fly.add_argument("--speed", type=float, default=4.0,
                     help="--sim: simulated seconds per wall second at most (lockstep)")
    fly.add_argument("--instance", type=int, help="--sim: SITL instance (default: a free one)")
    fly.add_argument("--run-dir", help="where the logs go (default: a new temporary directory)")
    fly.add_argument("--json", action="store_true", help="print one JSON object")
    fly.add_argument("--v-max", type=float, help="speed limit, m/s (overrides the file's)")
    fly.add_argument("--a-max", type=float, help="acceleration limit, m/s^2")
    fly.add_argument("--autopilot-mission", action="store_true",
                     help="--sim: no companion; upload the plan as a MAVLink mission and let "
                          "the autopilot fly it (AUTO.MISSION), for comparison")
    fly.add_argument("--payload-kg", type=float, default=0.0,
                     help="--sim: a payload the vehicle carries from the start, unknown to the "
                          "companion's belief (kg)")
    fly.set_defaults(func=cmd_fly)


def cmd_fly(args: argparse.Namespace) -> int:

    mission, result, _ = plan_mission(args.file, args.v_max, args.a_max)
    if not (math.isfinite(args.speed) and args.speed > 0):
        raise ConfigError("--speed: expected a positive number")
    if not (math.isfinite(args.payload_kg) and args.payload_kg >= 0):
        raise ConfigError("--payload-kg: expected a mass of 0 kg or more")
    if (args.autopilot_mission or args.payload_kg) and not args.sim:
        raise ConfigError("--autopilot-mission and --payload-kg fly the SITL plant: use --sim")
    run_dir = Path(args.run_dir) if args.run_dir else Path(
        tempfile.mkdtemp(prefix="mission-fly-"))
    run_dir.mkdir(parents=True, exist_ok=True)
    waypoints = result.waypoints_ned_m  # the mission's (a path from the take-off may be added)
    takeoff_m = 0.0
    if args.sim:
        result, takeoff_m = _from_takeoff_point(mission, result)
    write_trajectory(result, mission, run_dir / "trajectory.json")
    previous = signal.signal(signal.SIGTERM, _interrupted)
    progress = _Progress(sys.stderr.isatty() and not args.json)
    try:
        with contextlib.ExitStack() as stack:
            if args.autopilot_mission:
                outcome = _fly_autopilot_mission(args, mission, run_dir, stack, progress)
            elif args.sim:
                outcome = _fly_sim(args, run_dir, takeoff_m, result, stack, progress)
            else:
                outcome = _fly_connected(args, run_dir, result, progress)
    except (FlightError, ApiError) as exc:
        progress.end()
        print(f"mission: {exc} (logs in {run_dir})", file=sys.stderr)
        return exc.status
    except KeyboardInterrupt:
        progress.end()
        print(f"mission: interrupted; everything started is stopped (logs in {run_dir})",
              file=sys.stderr)
        return EXIT_INTERRUPTED
    finally:
        signal.signal(signal.SIGTERM, previous)
    progress.end()
    flown_dir = Path(outcome.get("daemon", {}).get("run_dir") or run_dir)
    try:
        if args.autopilot_mission:  # no time-parametrized reference: the path only
            outcome.update(tracking={"rmse_m": None, "max_error_m": None},
                           **_flown_path(_truth_track(run_dir), waypoints, result))
        else:
            outcome.update(_flown(flown_dir, waypoints))
            if args.sim:
                outcome.update(path=_flown_path(_truth_track(run_dir), waypoints,
                                                result)["path"])
    except (FlightError, ApiError) as exc:
        print(f"mission: {exc}", file=sys.stderr)
        return EXIT_FAILED
    outcome.update(mission=mission.source, run_dir=str(run_dir),
                   planned_duration_s=result.duration_s)
    if args.json:
        print(json.dumps(outcome))
    else:
        _print_outcome(outcome)
    return EXIT_OK if outcome["status"] == "ok" else EXIT_FAILED


def _interrupted(signum, frame) -> None:
    raise KeyboardInterrupt


def _from_takeoff_point(mission, result):
    """The plan from above home at the first waypoint's altitude (where the take-off ends)."""
    first = result.waypoints_ned_m[0]
    takeoff_m = -float(first[2])
    if takeoff_m < 0.5:
        raise ConfigError(f"{mission.source}: the first waypoint is {takeoff_m:.2f} m above "
                          f"home; the take-off needs it at 0.5 m or more")
    if np.linalg.norm(first[:2]) <= START_TOLERANCE_M:
        return result, takeoff_m
    start = Waypoint(np.array([0.0, 0.0, first[2]]), mission.waypoints[0].yaw_rad)
    return plan([start, *mission.waypoints], mission.limits, mission.planner,
                mission.time_allocation), takeoff_m


def _flight_config(args, airframe, run_dir: Path, takeoff_m: float,
                   waypoints: np.ndarray) -> Path:
    """The companion's configuration: the given one (or ICL in rate mode on the airframe),
    with the take-off altitude of the plan and a geofence around it."""
    if args.config:
        config = load_config(args.config)
        if not isinstance(config, dict):
            raise ConfigError(f"{args.config}: expected a mapping")
        config = {k: v for k, v in config.items() if k not in ("trajectory", "duration_s")}
    else:
        config = {"airframe": args.airframe, "mode": "rate", "on_complete": "land",
                  "controller": {"type": "icl"},
                  "thrust_curve": {"max_thrust_n": airframe.thrust_max_n, "expo": 0.0}}
    reach = float(np.max(np.linalg.norm(waypoints[:, :2], axis=1)))
    config["takeoff_altitude_m"] = takeoff_m
    config.setdefault("geofence", {"type": "cylinder", "center": [0.0, 0.0, 0.0],
                                   "radius_m": reach + GEOFENCE_MARGIN_M,
                                   "max_altitude_m": float(-waypoints[:, 2].min())
                                   + GEOFENCE_MARGIN_M})
    path = run_dir / "flight.json"
    path.write_text(json.dumps(config) + "\n")
    return path


def _fly_sim(args, run_dir: Path, takeoff_m: float, result, stack: contextlib.ExitStack,
             progress: "_Progress") -> dict:
    from sitl_plant.launch import Process

    instance, airframe = _sim_vehicle(args)
    config = _flight_config(args, airframe, run_dir, takeoff_m, result.waypoints_ned_m)
    api = run_dir / "api.sock"
    out = open(run_dir / "daemon.out", "w")
    stack.callback(out.close)
    daemon = Process("companion", ["companion", "run", "--connect",
                                   f"udpin://127.0.0.1:{14540 + instance}", "--config",
                                   str(config), "--trajectory", str(run_dir / "trajectory.json"),
                                   "--run-dir", str(run_dir), "--api", f"unix:{api}"],
                     run_dir / "daemon.log", stdout=out)
    stack.callback(daemon.stop)
    plant = Process("vehicle", ["sitl_plant", "serve", "--lockstep", "--speed", str(args.speed),
                                "--instance", str(instance),
                                *_vehicle_arguments(args, run_dir),
                                # PX4 takes off to MIS_TAKEOFF_ALT: where the plan starts
                                "--param", f"MIS_TAKEOFF_ALT={takeoff_m!r}",
                                "--truth-log", str(run_dir / "truth.csv")],
                    run_dir / "vehicle.log")
    stack.callback(plant.stop)
    (run_dir / "pids").write_text(f"{daemon.pid} {plant.pid}\n")
    progress.say("companion and vehicle: warming up (a first run compiles for a while)")
    deadline = time.monotonic() + START_TIMEOUT_S
    while "link open:" not in daemon.log_text():
        _check_alive(daemon, plant)
        if time.monotonic() > deadline:
            raise FlightError(f"the companion was not ready after {START_TIMEOUT_S:.0f} s")
        time.sleep(0.1)
    client = ApiClient(f"unix:{api}")
    stack.callback(client.close)
    deadline = time.monotonic() + result.duration_s / min(args.speed, 1.0) + FLIGHT_MARGIN_S
    while daemon.proc.poll() is None:
        _check_alive(daemon, plant)
        status = client.status()
        if status is not None:
            progress.show(status, result.duration_s)
        if time.monotonic() > deadline:
            raise FlightError("the flight did not end in time")
        time.sleep(POLL_S)
    out.flush()
    lines = (run_dir / "daemon.out").read_text().strip().splitlines()
    if daemon.proc.returncode != 0 or not lines:
        raise FlightError(f"companion exited {daemon.proc.returncode}: {daemon.last_line()}")
    summary = json.loads(lines[-1])
    outcome = {"status": "ok" if summary.get("completed") else "failed",
               "estimates": _estimates_of(summary), "instance": instance,
               "airframe": airframe.name, "daemon": summary}
    truth = _truth(run_dir / "truth.csv")
    if truth is not None:
        outcome["truth"] = truth
    return outcome


def _sim_vehicle(args):
    """(SITL instance, airframe) of a --sim flight: the instance's ports free."""
    from sitl_plant.launch import free_instance, ports_free

    instance = args.instance if args.instance is not None else free_instance()
    if not ports_free(instance):
        raise FlightError(f"the ports of SITL instance {instance} are in use: choose another "
                          f"--instance", 2)
    return instance, load_airframe(args.airframe, "--airframe", "airframe")


def _vehicle_arguments(args, run_dir: Path) -> list[str]:
    """The served vehicle: the airframe, or a scenario carrying ``--payload-kg`` from t = 0."""
    if not args.payload_kg:
        return ["--airframe", str(args.airframe)]
    scenario = {"airframe": str(args.airframe), "controller": {"type": "geometric"},
                "trajectory": {"type": "hover", "position": [0.0, 0.0, 0.0]},
                "duration_s": 1e6, "events": [{"t": 0.0, "payload": {"mass": args.payload_kg}}]}
    path = run_dir / "vehicle.json"
    path.write_text(json.dumps(scenario) + "\n")
    return ["--scenario", str(path)]


def _follow_autopilot_mission(conn, target: int, plant, progress: "_Progress",
                              timeout_s: float) -> int:
    """Follow the autopilot's own mission until it disarms after arming; the items reached."""
    from pymavlink import mavutil

    armed_seen, reached = False, 0
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if plant.proc.poll() is not None:
            raise FlightError(f"vehicle exited {plant.proc.returncode}: {plant.last_line()}")
        msg = conn.recv_match(type=["HEARTBEAT", "MISSION_ITEM_REACHED", "COMMAND_ACK"],
                              blocking=True, timeout=POLL_S)
        if msg is None:
            continue
        kind = msg.get_type()
        if kind == "COMMAND_ACK" and msg.result != mavutil.mavlink.MAV_RESULT_ACCEPTED:
            raise FlightError(f"the autopilot refused command {msg.command} (result "
                              f"{msg.result})")
        if kind == "MISSION_ITEM_REACHED":
            reached += 1
            progress.say(f"autopilot mission: item {msg.seq} reached")
        if kind == "HEARTBEAT" and msg.get_srcSystem() == target:
            armed = bool(msg.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            armed_seen = armed_seen or armed
            if armed_seen and not armed:
                return reached
    raise FlightError("the autopilot's mission did not end in time")


def _fly_autopilot_mission(args, mission, run_dir: Path, stack: contextlib.ExitStack,
                           progress: "_Progress") -> dict:
    """The plan as a MAVLink mission flown by the vehicle's own autopilot (no companion)."""
    from pymavlink import mavutil

    from mission.upload import UploadError, connect, upload_mission
    from sitl_plant.launch import Process

    instance, airframe = _sim_vehicle(args)
    plant = Process("vehicle", ["sitl_plant", "serve", "--speed", str(args.speed),
                                "--instance", str(instance), *_vehicle_arguments(args, run_dir),
                                "--truth-log", str(run_dir / "truth.csv")],
                    run_dir / "vehicle.log")
    stack.callback(plant.stop)
    (run_dir / "pids").write_text(f"{plant.pid}\n")
    progress.say("vehicle: warming up (a first run compiles for a while)")
    url = f"udpin://127.0.0.1:{14550 + instance}"
    try:
        upload = upload_mission(mission, url, land=True)
    except UploadError as exc:
        raise FlightError(f"upload: {exc}") from None
    try:
        conn, _ = connect(url)  # (a udpin socket can answer only once it has heard the vehicle)
    except UploadError as exc:
        raise FlightError(str(exc)) from None
    stack.callback(conn.close)
    target = upload["system_id"]
    conn.mav.command_long_send(target, 1, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0,
                               1, 0, 0, 0, 0, 0, 0)
    conn.mav.command_long_send(target, 1, mavutil.mavlink.MAV_CMD_MISSION_START, 0,
                               0, 0, 0, 0, 0, 0, 0)
    reached = _follow_autopilot_mission(conn, target, plant, progress,
                                        FLIGHT_MARGIN_S + 600.0 / args.speed)
    plant.stop()  # the truth log is closed and complete
    outcome = {"status": "ok" if reached == upload["items"] else "failed",
               "autopilot_mission": {"items": upload["items"], "reached": reached},
               "instance": instance, "airframe": airframe.name, "estimates": None}
    truth = _truth(run_dir / "truth.csv")
    if truth is not None:
        outcome["truth"] = truth
    return outcome


def _truth_track(run_dir: Path) -> np.ndarray:
    """The true positions (NED) of the truth log, in flight (more than 0.3 m up)."""
    path = run_dir / "truth.csv"
    if not path.exists():
        raise FlightError(f"{path}: missing (the vehicle wrote no truth log)")
    truth = read_csv(path)
    p = np.column_stack([truth[k] for k in ("p_n_m", "p_e_m", "p_d_m")]).reshape(-1, 3)
    return p[p[:, 2] < -0.3]


def _flown_path(p: np.ndarray, waypoints: np.ndarray, result) -> dict:
    if len(p) == 0:
        raise FlightError("the vehicle never flew (no position above 0.3 m)")
    return path_errors(p, waypoints, result)


def _check_alive(daemon, plant) -> None:
    if plant.proc.poll() is not None:
        raise FlightError(f"vehicle exited {plant.proc.returncode}: {plant.last_line()}")
    if daemon.proc.poll() is not None and daemon.proc.returncode != 0:
        raise FlightError(f"companion exited {daemon.proc.returncode}: {daemon.last_line()}")


def _fly_connected(args, run_dir: Path, result, progress: "_Progress") -> dict:
    client = ApiClient(args.connect)
    try:
        if (args.api_token_file is not None
                and not client.authenticate(read_token(args.api_token_file)).get("ok")):
            raise FlightError("the daemon's API refused the token", EXIT_USAGE)
        answer = client.request({"cmd": "load", "trajectory": result.trajectory.to_mapping()})
        if not answer.get("ok"):
            raise FlightError(f"the daemon refused the plan: {answer.get('error')}")
        answer = client.request({"cmd": "start"})
        if not answer.get("ok"):
            raise FlightError(f"the daemon refused to start: {answer.get('error')}")
        started = False
        status: dict = {}
        deadline = (time.monotonic() + result.duration_s * CONNECTED_TIME_FACTOR
                    + FLIGHT_MARGIN_S)
        while time.monotonic() < deadline:
            status = client.status() or status
            progress.show(status, result.duration_s)
            phase = status.get("phase")
            started = started or phase == "fly"
            if started and phase != "fly" and status.get("goal") is None:
                break
            if status.get("refusal"):
                raise FlightError(f"the daemon refused to fly: {status['refusal']}")
            time.sleep(POLL_S)
        else:
            raise FlightError("the flight did not end in time")
    finally:
        client.close()
    return {"status": "ok" if status.get("completed") else "failed",
            "estimates": status.get("estimates"), "daemon": status}


class _Progress:
    """A live line on a terminal: phase, plan time, tracking error, mass estimate."""

    def __init__(self, live: bool) -> None:
        self.live = live
        self.shown = False

    def say(self, text: str) -> None:
        if self.live:
            print(text, file=sys.stderr, flush=True)

    def show(self, status: dict, duration_s: float) -> None:
        if not self.live or not status:
            return
        err = status.get("tracking_error_m")
        mass = (status.get("estimates") or {}).get("mass_kg")
        line = (f"{status.get('phase', '?'):>9}  t {status.get('plan_elapsed_s', 0.0):6.1f}/"
                f"{duration_s:.1f} s  error {'-' if err is None else f'{100 * err:5.1f} cm'}  "
                f"mass {'-' if mass is None else f'{mass:.3f} kg'}")
        print("\r" + line.ljust(70), end="", file=sys.stderr, flush=True)
        self.shown = True

    def end(self) -> None:
        if self.shown:
            print(file=sys.stderr)
            self.shown = False


def _estimates_of(summary: dict) -> dict:
    """The daemon's final estimates, under the API status's keys."""
    return {"mass_kg": summary.get("mass"), "inertia_kg_m2": summary.get("inertia"),
            "com_offset_xy_frd_m": summary.get("com_offset_xy_m")}


def _truth(path: Path) -> dict | None:
    if not path.exists():
        return None
    truth = read_csv(path)
    if len(truth.get("mass_kg", ())) == 0:
        return None
    return {"mass_kg": float(truth["mass_kg"][-1]),
            "inertia_kg_m2": [float(truth[k][-1]) for k in ("jxx", "jyy", "jzz")]}


def flown_track(run_dir: Path) -> dict[str, np.ndarray]:
    """The last ``fly`` phase of ``controller.csv`` (a daemon serving the API may have flown
    others before): time, position and reference (NED), error."""
    path = run_dir / "controller.csv"
    if not path.exists():
        raise FlightError(f"{path}: missing (the daemon wrote no control log)")
    flight = last_flight(read_csv(path))
    cols = ("t_s", "p_n_m", "p_e_m", "p_d_m", "ref_n_m", "ref_e_m", "ref_d_m", "error_m")
    return {c: np.asarray(flight.get(c, ()), dtype=float) for c in cols}


def _flown(run_dir: Path, waypoints: np.ndarray) -> dict:
    return track_errors(flown_track(run_dir), waypoints)


def _print_outcome(o: dict) -> None:
    t = o["tracking"]
    print(f"mission {o['mission']}: {o['status']}")
    if t["rmse_m"] is not None:
        print(f"tracking      RMSE {100 * t['rmse_m']:.1f} cm, max {100 * t['max_error_m']:.1f} cm "
              f"over {t['flown_s']:.1f} s")
        print("waypoints     closest approach " + ", ".join(
            f"{100 * e:.1f}" for e in o["waypoint_errors_m"]) + " cm")
    est = o.get("estimates") or {}
    if est.get("mass_kg") is not None:
        truth = o.get("truth")
        tail = f" (truth {truth['mass_kg']:.3f} kg)" if truth else ""
        print(f"estimates     mass {est['mass_kg']:.3f} kg{tail}")
    print(f"logs          {o['run_dir']}")
