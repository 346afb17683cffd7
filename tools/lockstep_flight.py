"""The long runs' flight (tools/fuzz_daemon.py, tools/soak.py): `companion run` flying a
figure-eight with yaw motion on `sitl-plant serve --lockstep`, both as processes."""

from __future__ import annotations

import contextlib
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from sitl_plant.launch import Process  # noqa: E402

FLIGHT = """
airframe: seed000-quad
controller: {{type: icl}}
trajectory: {{type: figure8, center: [0, 0, -2.5], size: [1.2, 0.6], period_s: 8,
             yaw_amplitude_deg: 30, yaw_period_s: 4}}
duration_s: {duration}
on_complete: hold
"""
READY_TIMEOUT_S = 300.0  # a cold numba cache compiles for minutes on a slow machine


def wait_for(process: Process, text: str, deadline: float) -> None:
    while text not in process.log_text():
        if process.proc.poll() is not None or time.monotonic() > deadline:
            raise RuntimeError(f"{process.name}: no {text!r}: {process.last_line()}")
        time.sleep(0.05)


@contextlib.contextmanager
def lockstep_flight(work: Path, instance: int, duration_s: float, daemon_args=(),
                    vehicle_args=(), flight: str | None = None):
    """Yields (daemon, vehicle) once the daemon is ready and the vehicle started; the
    daemon's summary goes to ``work/daemon.out``, its run directory is ``work/run``. Both
    processes are stopped on every way out. ``flight``: the daemon's configuration (default:
    FLIGHT for ``duration_s``)."""
    (work / "flight.yaml").write_text(FLIGHT.format(duration=duration_s) if flight is None
                                      else flight)
    with contextlib.ExitStack() as stack:
        out = open(work / "daemon.out", "w")
        stack.callback(out.close)
        daemon = Process("companion", ["companion", "run", "--connect",
                                       f"udpin://127.0.0.1:{14540 + instance}", "--config",
                                       str(work / "flight.yaml"), "--run-dir",
                                       str(work / "run"), *daemon_args],
                         work / "daemon.log", stdout=out)
        stack.callback(daemon.stop)
        wait_for(daemon, "link open:", time.monotonic() + READY_TIMEOUT_S)
        vehicle = Process("sitl_plant", ["sitl_plant", "serve", "--lockstep", "--instance",
                                         str(instance), "--airframe", "seed000-quad",
                                         *vehicle_args],
                          work / "vehicle.log")
        stack.callback(vehicle.stop)
        yield daemon, vehicle
        out.flush()


def summary(work: Path, daemon: Process) -> dict:
    """The daemon's JSON summary (its last line of output), or the error it ended with."""
    lines = (work / "daemon.out").read_text().strip().splitlines()
    return json.loads(lines[-1]) if lines else {"error": daemon.last_line()}
