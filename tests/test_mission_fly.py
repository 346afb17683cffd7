"""``mission fly`` end to end: the SITL plant and the companion as real processes on real
sockets, the plan flown, both stopped; the same plan handed to a running daemon through its
local API; ``mission report`` on what was flown."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from mission.api_client import ApiClient
from tests.sitl_server import COMPILED_IN_FLIGHT, Companion, OFFBOARD_PEER, sitl, worker_instance

ROOT = Path(__file__).resolve().parents[1]
MISSION = ROOT / "examples" / "mission-short.yaml"
WAYPOINT_TOL_M = 0.10  # issue 12: every waypoint within 10 cm
MASS_TOL = 0.02  # the exact belief stays within the ICL targets' 2 %
CONNECT_INSTANCE = worker_instance(31)


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("fly")
    # The instance named: the default draws from 100..200, where another pytest worker's
    # vehicles are (tests/sitl_server.py); test_launch.py checks the draw.
    proc = subprocess.run([sys.executable, "-m", "mission", "fly", str(MISSION), "--sim",
                           "--instance", str(worker_instance(30)), "--json", "--run-dir",
                           str(run_dir)],
                          capture_output=True, text=True, timeout=600)
    return proc, run_dir


def test_fly_sim_flies_every_waypoint_and_stops_both_processes(flown):
    proc, run_dir = flown
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout)
    assert result["status"] == "ok"
    for key in ("tracking", "waypoint_errors_m", "estimates", "truth"):
        assert key in result
    assert len(result["waypoint_errors_m"]) == 5
    assert max(result["waypoint_errors_m"]) <= WAYPOINT_TOL_M, result["waypoint_errors_m"]
    assert abs(result["estimates"]["mass_kg"] / result["truth"]["mass_kg"] - 1) <= MASS_TOL
    for pid in map(int, (run_dir / "pids").read_text().split()):
        assert not alive(pid)
    for log in ("daemon.log", "vehicle.log"):
        assert COMPILED_IN_FLIGHT not in (run_dir / log).read_text()


def test_report_of_the_flight(flown, tmp_path):
    _, run_dir = flown
    out = tmp_path / "report"
    proc = subprocess.run([sys.executable, "-m", "mission", "report", str(run_dir), "-o",
                           str(out), "--json"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    for name in ("path.png", "error.png", "estimates.png", "motors.png", "index.html",
                 "summary.md"):
        assert (out / name).stat().st_size > 0, name
    page = (out / "index.html").read_text()
    assert page.count("data:image/png;base64,") == 4  # self-contained
    assert "truth" in summary and len(summary["waypoint_errors_m"]) == 5


def test_fly_connect_hands_the_plan_to_a_running_daemon(tmp_path):
    api = tmp_path / "api.sock"
    daemon = Companion("--connect", f"udpin://127.0.0.1:{OFFBOARD_PEER + CONNECT_INSTANCE}",
                       "--config", str(ROOT / "configs" / "seed000-quad.toml"), "--serve",
                       "--api", f"unix:{api}", "--run-dir", str(tmp_path / "daemon"))
    try:
        daemon.wait_ready()
        with sitl(CONNECT_INSTANCE, 4.0, "--lockstep", "--airframe", "seed000-quad",
                  "--param", "MIS_TAKEOFF_ALT=2.0"):
            deadline = time.monotonic() + 120  # the vehicle warms up before it talks
            client = ApiClient(f"unix:{api}")
            while (client.status() or {}).get("autopilot") is None:
                assert time.monotonic() < deadline, "the daemon never heard the vehicle"
                time.sleep(0.2)
            client.close()
            proc = subprocess.run([sys.executable, "-m", "mission", "fly", str(MISSION),
                                   "--connect", f"unix:{api}", "--json", "--run-dir",
                                   str(tmp_path / "mission")],
                                  capture_output=True, text=True, timeout=600)
            assert proc.returncode == 0, proc.stderr
            result = json.loads(proc.stdout)
            assert result["status"] == "ok"
            assert max(result["waypoint_errors_m"]) <= WAYPOINT_TOL_M
    finally:
        daemon.proc.send_signal(2)
        assert daemon.wait(60) == 0


AUTOPILOT_WAYPOINT_TOL_M = 1.0  # the uploaded items' acceptance radius (mission upload's default)
PAYLOAD_KG = 0.348  # +30 % of seed000-quad's 1.16 kg


def test_fly_the_plan_as_the_autopilots_own_mission_with_a_payload(tmp_path):
    """``--autopilot-mission``: no companion; the plan uploaded as a MAVLink mission and flown
    by the vehicle's AUTO.MISSION, the payload on board; every item reached, every waypoint
    passed within the acceptance radius, the vehicle process stopped."""
    proc = subprocess.run([sys.executable, "-m", "mission", "fly", str(MISSION), "--sim",
                           "--autopilot-mission", "--payload-kg", str(PAYLOAD_KG), "--json",
                           "--run-dir", str(tmp_path)], capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout)
    assert result["status"] == "ok"
    items = result["autopilot_mission"]
    assert items["reached"] == items["items"]
    assert result["tracking"]["rmse_m"] is None  # the autopilot follows no timed reference
    assert result["truth"]["mass_kg"] == pytest.approx(1.16 + PAYLOAD_KG)
    assert max(result["waypoint_errors_m"]) <= AUTOPILOT_WAYPOINT_TOL_M, result
    assert result["path"]["rmse_m"] > 0
    for pid in map(int, (tmp_path / "pids").read_text().split()):
        assert not alive(pid)


def test_autopilot_mission_needs_the_sim():
    proc = subprocess.run([sys.executable, "-m", "mission", "fly", str(MISSION), "--connect",
                           "unix:/nonexistent", "--autopilot-mission"], capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 2 and "--sim" in proc.stderr.strip().splitlines()[-1]
