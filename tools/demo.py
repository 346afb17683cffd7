"""`make demo`: the product end to end on one machine.

Starts the SITL plant as a PX4 SITL vehicle (lockstep, examples/demo-vehicle.yaml: seed 000's
quadrotor, +25 % payload at t = 40 s) and the companion daemon against it
(examples/demo-flight.toml: ICL in rate mode from a belief 30 % light), and, as a ground
station would, listens on the vehicle's ground-station port for the streamed EST_* values and
prints them against the truth every few seconds. Ends with the daemon's summary and a plot of
the estimates (demo.png).

    python tools/demo.py [--instance N] [--plot demo.png] [--json]

Both processes start at once and warm up side by side (a cold numba cache compiles for
seconds); the lockstep vehicle's clock starts when the daemon first talks to it, so its
payload event comes mid-flight whatever the compile time. Every process the demo starts is
stopped on every way out: the end of the flight, an error, a port in use, Ctrl-C. Exit status:
0 flight complete, 1 the flight failed, 2 a port in use or a process that could not start,
130 interrupted. ``--json`` prints the summary as one JSON object on stdout.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import signal
import sys
import tempfile
import threading
import time
from pathlib import Path

import companion.mavlink  # noqa: F401  (selects MAVLink 2 before pymavlink loads)
from pymavlink import mavutil

from sitl_plant.launch import Process

ROOT = Path(__file__).resolve().parent.parent
VEHICLE = ROOT / "examples" / "demo-vehicle.yaml"
FLIGHT = ROOT / "examples" / "demo-flight.toml"
MASS_KG, PAYLOAD_KG, PAYLOAD_T_S = 1.16, 0.29, 40.0
INERTIA = (0.013, 0.013, 0.024)  # the payload is at the centre of mass: inertia unchanged
PRINT_EVERY_S = 4.0
START_TIMEOUT_S = 900.0  # both processes warming up: a cold cache took > 300 s on a loaded 2-core machine
FLIGHT_TIMEOUT_S = 300.0
EXIT_FAILED, EXIT_START, EXIT_INTERRUPTED = 1, 2, 130


class DemoError(Exception):
    """Why the demo cannot go on; one line, with the exit status it ends with."""

    def __init__(self, message: str, status: int = EXIT_START) -> None:
        super().__init__(message)
        self.status = status


def truth_mass(t_s: float) -> float:
    return MASS_KG + (PAYLOAD_KG if t_s >= PAYLOAD_T_S else 0.0)


def _listen_ground_station(port: int):
    """Bind the ground-station port first: if it is taken, nothing else is started."""
    try:
        return mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255,
                                          source_component=190)
    except OSError as exc:
        raise DemoError(f"ground-station UDP port {port} is in use ({exc.strerror}): another "
                        f"demo or ground station? choose another --instance") from None


def _wait_ready(daemon: Process, plant: Process) -> None:
    deadline = time.monotonic() + START_TIMEOUT_S
    while "link open:" not in daemon.log_text():
        for p in (daemon, plant):
            if p.proc.poll() is not None:
                raise DemoError(f"{p.name} exited {p.proc.returncode}: {p.last_line()}")
        if time.monotonic() > deadline:
            raise DemoError(f"the companion was not ready after {START_TIMEOUT_S:.0f} s")
        time.sleep(0.1)


def fly(instance: int, run_dir: Path, stack: contextlib.ExitStack, quiet: bool) -> dict:
    """The flight; returns the daemon's summary. Everything started is on ``stack``."""
    say = (lambda *a, **k: None) if quiet else print
    gcs = _listen_ground_station(14550 + instance)
    stack.callback(gcs.close)
    out = open(run_dir / "daemon.out", "w")
    stack.callback(out.close)
    daemon = Process("companion", ["companion", "run", "--connect",
                                   f"udpin://127.0.0.1:{14540 + instance}", "--config",
                                   str(FLIGHT), "--run-dir", str(run_dir)],
                     run_dir / "daemon.log", stdout=out)
    stack.callback(daemon.stop)
    plant = Process("vehicle", ["sitl_plant", "serve", "--lockstep", "--speed", "4",
                                "--instance", str(instance), "--scenario", str(VEHICLE)],
                    run_dir / "vehicle.log")
    stack.callback(plant.stop)
    (run_dir / "pids").write_text(f"{daemon.pid} {plant.pid}\n")
    say("companion and vehicle: warming up (a first run compiles for a while)...", flush=True)
    _wait_ready(daemon, plant)
    history: list[tuple[float, str, float]] = []
    stop = threading.Event()
    listener = threading.Thread(target=_print_estimates, args=(gcs, history, stop, say),
                                daemon=True)
    say(f"vehicle: {VEHICLE.name} (PX4 SITL, lockstep); companion: {FLIGHT.name}; "
        f"run directory {run_dir}")
    say(f"{'t (s)':>6}  {'EST_MASS':>9}  {'truth':>6}  {'error':>7}  "
        f"{'EST_JXX':>8} {'EST_JYY':>8} {'EST_JZZ':>8}  (truth {INERTIA})", flush=True)
    listener.start()
    stack.callback(listener.join, 2)
    stack.callback(stop.set)
    deadline = time.monotonic() + FLIGHT_TIMEOUT_S
    while daemon.proc.poll() is None:
        if plant.proc.poll() is not None:
            started = "serving" in plant.log_text()  # else it never started (a port in use)
            raise DemoError(f"vehicle exited {plant.proc.returncode}"
                            f"{' mid-flight' if started else ''}: {plant.last_line()}",
                            EXIT_FAILED if started else EXIT_START)
        if time.monotonic() > deadline:
            raise DemoError(f"the flight did not end within {FLIGHT_TIMEOUT_S:.0f} s",
                            EXIT_FAILED)
        time.sleep(0.2)
    time.sleep(0.5)  # the last estimates on their way to the ground station
    out.flush()
    if daemon.proc.returncode != 0:
        raise DemoError(f"companion exited {daemon.proc.returncode}: {daemon.last_line()}",
                        EXIT_FAILED)
    summary = json.loads((run_dir / "daemon.out").read_text().strip().splitlines()[-1])
    summary["history"] = history
    return summary


def _print_estimates(gcs, history, stop: threading.Event, say) -> None:
    latest: dict[str, float] = {}
    next_print = 0.0
    while not stop.is_set():
        msg = gcs.recv_match(type="NAMED_VALUE_FLOAT", blocking=True, timeout=0.2)
        if msg is None:
            continue
        t = msg.time_boot_ms / 1000.0
        latest[msg.name] = msg.value
        history.append((t, msg.name, msg.value))
        if msg.name == "EST_MASS" and t >= next_print and "EST_JZZ" in latest:
            next_print = t + PRINT_EVERY_S
            m = truth_mass(t)
            say(f"{t:6.1f}  {msg.value:9.4f}  {m:6.3f}  {100 * (msg.value / m - 1):+6.2f}%  "
                f"{latest['EST_JXX']:8.5f} {latest['EST_JYY']:8.5f} {latest['EST_JZZ']:8.5f}"
                + ("   <- payload +0.29 kg at 40 s" if PAYLOAD_T_S <= t < PAYLOAD_T_S + 4
                   else ""), flush=True)


def _interrupted(signum, frame) -> None:
    raise KeyboardInterrupt


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--instance", type=int, default=30,
                        help="SITL instance N: ports 14540+N, 14550+N, 14580+N, 18570+N")
    parser.add_argument("--plot", default="demo.png")
    parser.add_argument("--run-dir", help="default: a new temporary directory")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")
    args = parser.parse_args()
    run_dir = Path(args.run_dir) if args.run_dir else Path(tempfile.mkdtemp(prefix="companion-demo-"))
    run_dir.mkdir(parents=True, exist_ok=True)
    signal.signal(signal.SIGTERM, _interrupted)  # stopped by a supervisor: clean up as on Ctrl-C
    # Ctrl-C even when started from a shell that ignores SIGINT for background jobs (Python
    # then keeps it ignored, and the demo would fly on), as the daemon and the vehicle do.
    signal.signal(signal.SIGINT, _interrupted)
    try:
        with contextlib.ExitStack() as stack:
            summary = fly(args.instance, run_dir, stack, args.json)
    except DemoError as exc:
        print(f"demo: {exc} (logs in {run_dir})", file=sys.stderr)
        return exc.status
    except KeyboardInterrupt:
        print(f"demo: interrupted; the vehicle and the companion are stopped (logs in "
              f"{run_dir})", file=sys.stderr)
        return EXIT_INTERRUPTED
    history = summary.pop("history")
    truth = MASS_KG + PAYLOAD_KG
    summary.update(truth_mass_kg=truth, truth_inertia_kg_m2=list(INERTIA),
                   mass_error=summary["mass"] / truth - 1, plot=args.plot)
    _plot(history, args.plot)
    if args.json:
        print(json.dumps(summary))
        return 0
    j = summary["inertia"]
    print(f"\nflight complete: final mass {summary['mass']:.4f} kg (truth {truth:.3f}, "
          f"{100 * summary['mass_error']:+.2f} %), inertia [{j[0]:.5f}, {j[1]:.5f}, "
          f"{j[2]:.5f}] (truth {list(INERTIA)}), tracking RMSE "
          f"{100 * summary['tracking_rmse_m']:.1f} cm; flight.tlog, controller.csv and the "
          f"logs in {run_dir}")
    print(f"plot: {args.plot}")
    return 0


def _plot(history, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_m, ax_j) = plt.subplots(2, 1, sharex=True, figsize=(8, 6))
    mass = [(t, v) for t, name, v in history if name == "EST_MASS"]
    ax_m.plot(*zip(*mass), label="EST_MASS")
    ts = [t for t, _ in mass]
    ax_m.plot(ts, [truth_mass(t) for t in ts], "k--", label="truth")
    ax_m.set_ylabel("mass (kg)")
    ax_m.legend()
    for name, truth in zip(("EST_JXX", "EST_JYY", "EST_JZZ"), INERTIA):
        series = [(t, v) for t, n, v in history if n == name]
        line, = ax_j.plot(*zip(*series), label=name)
        ax_j.axhline(truth, color=line.get_color(), linestyle="--")
    ax_j.set_ylabel("inertia (kg m²)")
    ax_j.set_xlabel("vehicle time (s)")
    ax_j.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
