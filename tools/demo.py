"""`make demo`: the product end to end on one machine.

Starts the SITL plant as a PX4 SITL vehicle (lockstep, examples/demo-vehicle.yaml: seed 000's
quadrotor, +25 % payload at t = 40 s), starts the companion daemon against it
(examples/demo-flight.toml: ICL in rate mode from a belief 30 % light), and, as a ground
station would, listens on the vehicle's ground-station port for the streamed EST_* values and
prints them against the truth every few seconds. Ends with the daemon's summary and a plot of
the estimates (demo.png).

    python tools/demo.py [--instance N] [--plot demo.png]
"""

from __future__ import annotations

import argparse
import json
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import companion.mavlink  # noqa: F401  (selects MAVLink 2 before pymavlink loads)
from pymavlink import mavutil

ROOT = Path(__file__).resolve().parent.parent
VEHICLE = ROOT / "examples" / "demo-vehicle.yaml"
FLIGHT = ROOT / "examples" / "demo-flight.toml"
MASS_KG, PAYLOAD_KG, PAYLOAD_T_S = 1.16, 0.29, 40.0
INERTIA = (0.013, 0.013, 0.024)  # the payload is at the centre of mass: inertia unchanged
PRINT_EVERY_S = 4.0


def truth_mass(t_s: float) -> float:
    return MASS_KG + (PAYLOAD_KG if t_s >= PAYLOAD_T_S else 0.0)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--instance", type=int, default=30)
    parser.add_argument("--plot", default="demo.png")
    args = parser.parse_args()
    run_dir = Path(tempfile.mkdtemp(prefix="companion-demo-"))
    # The daemon first: in a fresh checkout it compiles its controllers for several seconds
    # before it opens its link, and the vehicle's clock (and its payload event) must not run
    # ahead of it meanwhile.
    out, err = open(run_dir / "daemon.out", "w"), open(run_dir / "daemon.log", "w")
    daemon = subprocess.Popen([sys.executable, "-m", "companion", "run", "--connect",
                               f"udpin://127.0.0.1:{14540 + args.instance}", "--config",
                               str(FLIGHT), "--run-dir", str(run_dir)], stdout=out, stderr=err)
    print("companion: warming up (compiles on the first run)...", flush=True)
    while "link open:" not in (run_dir / "daemon.log").read_text():
        if daemon.poll() is not None:
            print((run_dir / "daemon.log").read_text(), file=sys.stderr)
            return daemon.returncode
        time.sleep(0.1)
    plant = subprocess.Popen([sys.executable, "-m", "sitl_plant", "serve", "--lockstep",
                              "--speed", "4", "--instance", str(args.instance), "--scenario",
                              str(VEHICLE)], stderr=subprocess.DEVNULL)
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{14550 + args.instance}",
                                     source_system=255, source_component=190)
    latest: dict[str, float] = {}
    history: list[tuple[float, str, float]] = []
    stop = threading.Event()

    def listen() -> None:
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
                print(f"{t:6.1f}  {msg.value:9.4f}  {m:6.3f}  {100 * (msg.value / m - 1):+6.2f}%  "
                      f"{latest['EST_JXX']:8.5f} {latest['EST_JYY']:8.5f} "
                      f"{latest['EST_JZZ']:8.5f}" + ("   <- payload +0.29 kg at 40 s"
                                                     if PAYLOAD_T_S <= t < PAYLOAD_T_S + 4 else ""),
                      flush=True)

    listener = threading.Thread(target=listen, daemon=True)
    try:
        print(f"vehicle: {VEHICLE.name} (PX4 SITL, lockstep); companion: {FLIGHT.name}; "
              f"run directory {run_dir}")
        print(f"{'t (s)':>6}  {'EST_MASS':>9}  {'truth':>6}  {'error':>7}  "
              f"{'EST_JXX':>8} {'EST_JYY':>8} {'EST_JZZ':>8}  (truth {INERTIA})", flush=True)
        listener.start()
        daemon.wait(300)
    finally:
        if daemon.poll() is None:
            daemon.kill()
        out.close()
        err.close()
        time.sleep(0.5)
        stop.set()
        listener.join(2)
        gcs.close()
        plant.send_signal(signal.SIGINT)
        plant.wait(10)
    if daemon.returncode != 0:
        print((run_dir / "daemon.log").read_text(), file=sys.stderr)
        return daemon.returncode
    summary = json.loads((run_dir / "daemon.out").read_text().strip().splitlines()[-1])
    j = summary["inertia"]
    print(f"\nflight complete: final mass {summary['mass']:.4f} kg (truth "
          f"{MASS_KG + PAYLOAD_KG:.3f}, {100 * (summary['mass'] / (MASS_KG + PAYLOAD_KG) - 1):+.2f} %), "
          f"inertia [{j[0]:.5f}, {j[1]:.5f}, {j[2]:.5f}] (truth {list(INERTIA)}), "
          f"tracking RMSE {100 * summary['tracking_rmse_m']:.1f} cm; "
          f"flight.tlog, controller.csv and the daemon's log in {run_dir}")
    _plot(history, args.plot)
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
    print(f"plot: {path}")


if __name__ == "__main__":
    sys.exit(main())
