"""A newcomer's first run: `make demo` on a cold numba cache, and every process it starts ended.

The demo (tools/demo.py: vehicle and daemon as processes, the flight, the summary) runs here
with an empty NUMBA_CACHE_DIR for both processes, so every run of the suite exercises the cold
start: the vehicle compiles before its first HEARTBEAT, the daemon before it opens its link,
and neither compiles anything in flight. The clean-up tests take a port the demo needs, or
interrupt it, and check by pid that nothing it started is left running.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from companion.mavlink import mavlink
from tests.sitl_server import (COMPILED_IN_FLIGHT, OFFBOARD_PEER, Companion, bound_udp, mavutil,
                               sitl, worker_instance)

ROOT = Path(__file__).resolve().parent.parent
DEMO = ROOT / "tools" / "demo.py"
FINAL_MASS_KG = 1.45  # examples/demo-vehicle.yaml: 1.16 kg + 0.29 kg payload at 40 s
MASS_REL = 0.02  # measured -0.01 %; 2 % is the product's "back within 2 %" promise
INERTIA = (0.013, 0.013, 0.024)
INERTIA_REL = 0.05  # measured within 0.5 %; 5 % as the daemon's own end-to-end tests
DEMO_TIMEOUT_S = 1200  # the demo's start guard (900 s: a cold compile of both programs took
# more than 300 s on a loaded 2-core machine) and its flight


def _alive(pid: int) -> bool:
    """Whether ``pid`` is a running process (a zombie, reaped by nobody yet, is not)."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except FileNotFoundError:
        return False
    return "\nState:\tZ" not in status


def _started_pids(run_dir: Path) -> list[int]:
    return [int(p) for p in (run_dir / "pids").read_text().split()]


def _demo(instance: int, run_dir: Path, *extra: str, env=None) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, str(DEMO), "--instance", str(instance),
                             "--run-dir", str(run_dir), "--plot", str(run_dir / "demo.png"),
                             *extra], cwd=ROOT, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def test_demo_flies_from_a_cold_numba_cache(tmp_path):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "empty-numba-cache"))
    run_dir = tmp_path / "run"
    demo = _demo(worker_instance(21), run_dir, "--json", env=env)
    out, err = demo.communicate(timeout=DEMO_TIMEOUT_S)
    assert demo.returncode == 0, err
    summary = json.loads(out.strip().splitlines()[-1])
    assert summary["completed"] is True
    assert summary["mass"] == pytest.approx(FINAL_MASS_KG, rel=MASS_REL)
    assert summary["inertia"] == pytest.approx(INERTIA, rel=INERTIA_REL)
    assert (run_dir / "demo.png").stat().st_size > 0
    assert any((tmp_path / "empty-numba-cache").rglob("*.nbi"))  # it did compile, cold
    vehicle_log = (run_dir / "vehicle.log").read_text()
    daemon_log = (run_dir / "daemon.log").read_text()
    assert "vehicle warm-up done" in vehicle_log
    assert COMPILED_IN_FLIGHT not in vehicle_log and COMPILED_IN_FLIGHT not in daemon_log
    assert "link lost" not in daemon_log
    assert not any(_alive(pid) for pid in _started_pids(run_dir))


def test_demo_with_its_ground_station_port_taken_starts_nothing(tmp_path):
    instance = worker_instance(22)
    with bound_udp(14550 + instance):
        demo = _demo(instance, tmp_path)
        out, err = demo.communicate(timeout=60)
    assert demo.returncode == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and f"port {14550 + instance}" in lines[0] and "--instance" in lines[0]
    assert not (tmp_path / "pids").exists()  # it checked the port before starting anything


def test_demo_with_the_vehicle_port_taken_stops_the_daemon(tmp_path):
    instance = worker_instance(23)
    with bound_udp(14580 + instance):  # the vehicle's offboard port: it cannot serve
        demo = _demo(instance, tmp_path)
        out, err = demo.communicate(timeout=DEMO_TIMEOUT_S)
    assert demo.returncode == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and f"UDP port {14580 + instance}" in lines[0]
    assert "--instance" in lines[0]
    pids = _started_pids(tmp_path)
    assert len(pids) == 2 and not any(_alive(pid) for pid in pids)


def test_interrupted_demo_stops_the_vehicle_and_the_daemon(tmp_path):
    demo = _demo(worker_instance(24), tmp_path)
    deadline = time.monotonic() + DEMO_TIMEOUT_S
    while "EST_MASS" not in demo.stdout.readline():  # the flight's table has begun
        assert demo.poll() is None and time.monotonic() < deadline
    demo.send_signal(signal.SIGINT)
    out, err = demo.communicate(timeout=60)
    assert demo.returncode == 130
    assert "interrupted" in err
    pids = _started_pids(tmp_path)
    assert len(pids) == 2 and not any(_alive(pid) for pid in pids)


def _wait_for(daemon: Companion, text: str, timeout_s: float = 30.0) -> None:
    deadline = time.monotonic() + timeout_s
    while text not in daemon.stderr:
        assert time.monotonic() < deadline and daemon.proc.poll() is None, daemon.stderr
        time.sleep(0.05)


def test_daemon_waits_through_a_silent_vehicle_then_flies_it(tmp_path):
    """The first run's failure: the vehicle heartbeats and falls silent (compiling), longer
    than the link timeout. The flight asked for goes on once a vehicle answers."""
    instance = worker_instance(25)
    (tmp_path / "flight.yaml").write_text(
        "airframe: seed000-quad\ncontroller: {type: geometric}\n"
        "trajectory: {type: hover, position: [0, 0, -2.5]}\nduration_s: 5\n")
    daemon = Companion("--connect", f"udpin://127.0.0.1:{OFFBOARD_PEER + instance}",
                       "--config", str(tmp_path / "flight.yaml"), "--run-dir",
                       str(tmp_path / "run"))
    try:
        daemon.wait_ready()
        _wait_for(daemon, "waiting for a HEARTBEAT on udpin://")  # said at once, then every 5 s
        silent = mavutil.mavlink_connection(f"udpout:127.0.0.1:{OFFBOARD_PEER + instance}",
                                            source_system=1 + instance, source_component=1)
        silent.mav.heartbeat_send(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4,
                                  mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 0,
                                  mavlink.MAV_STATE_STANDBY)
        silent.close()
        _wait_for(daemon, "link lost in phase idle, before arming")
        with sitl(instance, 4.0, "--lockstep", "--airframe", "seed000-quad"):
            assert daemon.wait(120) == 0, daemon.stderr
    finally:
        if daemon.proc.poll() is None:
            daemon.proc.kill()
    assert "carrying on from the checks" in daemon.stderr
    assert json.loads(daemon.stdout.strip().splitlines()[-1])["completed"] is True


def test_serve_takes_an_airframe_file_in_the_base_form(tmp_path):
    (tmp_path / "heavy.yaml").write_text("base: seed000-quad\nmass: 1.3\n")
    truth = tmp_path / "truth.csv"
    with sitl(worker_instance(26), 1.0, "--airframe", str(tmp_path / "heavy.yaml"),
              "--truth-log", str(truth)):
        deadline = time.monotonic() + 60
        while not truth.exists() or truth.read_text().count("\n") < 3:
            assert time.monotonic() < deadline
            time.sleep(0.1)
    header, first = truth.read_text().splitlines()[:2]
    assert float(first.split(",")[header.split(",").index("mass_kg")]) == pytest.approx(1.3)
