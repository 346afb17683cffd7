"""``mission upload``: a mission file to the served vehicle's autopilot (PX4 and ArduPilot
personalities) over the MAVLink mission protocol, read back with pymavlink."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from companion.mavlink import mavlink
from tests.sitl_server import GCS_PEER, pymavlink_link, sitl, worker_instance

ROOT = Path(__file__).resolve().parents[1]
MISSION = ROOT / "examples" / "mission-short.yaml"  # 5 waypoints, no landing
INSTANCE = worker_instance(12)


def download(conn, target: int) -> list:
    conn.mav.mission_request_list_send(target, 1, 0)
    count = conn.recv_match(type="MISSION_COUNT", blocking=True, timeout=3).count
    items = []
    for seq in range(count):
        conn.mav.mission_request_int_send(target, 1, seq, 0)
        items.append(conn.recv_match(type="MISSION_ITEM_INT", blocking=True, timeout=3))
    return items


@pytest.mark.parametrize("personality, first", [("px4", mavlink.MAV_CMD_DO_CHANGE_SPEED),
                                                ("ardupilot", mavlink.MAV_CMD_NAV_WAYPOINT)])
def test_mission_upload_to_each_autopilot(personality, first):
    with sitl(INSTANCE, 4.0, "--personality", personality):
        proc = subprocess.run([sys.executable, "-m", "mission", "upload", str(MISSION),
                               "--connect", f"udpin://127.0.0.1:{GCS_PEER + INSTANCE}",
                               "--land", "--json"], capture_output=True, text=True, timeout=60)
        assert proc.returncode == 0, proc.stderr
        summary = json.loads(proc.stdout)
        assert summary["autopilot"] == personality
        conn = pymavlink_link(GCS_PEER + INSTANCE)
        try:
            items = download(conn, summary["system_id"])
        finally:
            conn.close()
    commands = [m.command for m in items]
    assert len(items) == summary["items"] and commands[0] == first  # ArduPilot: home first
    assert commands[-1] == mavlink.MAV_CMD_NAV_LAND
    assert commands.count(mavlink.MAV_CMD_NAV_WAYPOINT) == 5 + (personality == "ardupilot")
    speed = next(m for m in items if m.command == mavlink.MAV_CMD_DO_CHANGE_SPEED)
    assert speed.param2 == pytest.approx(1.5)  # the file's v_max


def test_mission_upload_bad_input_is_a_one_line_error(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("waypoints: []\n")
    for args in ([str(MISSION), "--connect", "bogus"], [str(bad), "--connect", "udpin://x:1"],
                 [str(MISSION), "--connect", "udpin://127.0.0.1:1", "--acceptance-radius",
                  "-1"]):
        proc = subprocess.run([sys.executable, "-m", "mission", "upload", *args],
                              capture_output=True, text=True, timeout=60)
        lines = proc.stderr.strip().splitlines()
        assert proc.returncode == 2 and len(lines) == 1, proc.stderr
