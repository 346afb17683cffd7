"""Autopilot firmware releases: the plant's PX4 personality reports the release chosen with
`--px4-version` in AUTOPILOT_VERSION; the daemon asks for it and refuses torque mode on
PX4 v1.14 or later (SET_ACTUATOR_CONTROL_TARGET removed), with one line naming the release
and pointing to rate mode, before anything is armed. Rate mode on a current release is flown
by tests/test_daemon_signing.py; torque mode on the default 1.13.3 by
tests/test_companion_e2e.py."""

from __future__ import annotations

import subprocess
import sys

import pytest

from companion.mavlink import mavlink
from tests.sitl_server import OFFBOARD_PEER, pymavlink_link, refused_flight, sitl, worker_instance

INSTANCE = worker_instance(35)  # (and 36)
FLIGHT = """
airframe: seed000-quad
mode: torque
controller: {type: icl}
trajectory: {type: hover, position: [0, 0, -2.5]}
duration_s: 5
"""


def reported_version(conn, sysid):
    conn.mav.command_long_send(sysid, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
                               mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0)
    msg = conn.recv_match(type="AUTOPILOT_VERSION", blocking=True, timeout=3.0)
    word = msg.flight_sw_version
    return (word >> 24) & 0xFF, (word >> 16) & 0xFF, (word >> 8) & 0xFF, word & 0xFF


@pytest.mark.parametrize("args, expected", [
    ((), (1, 13, 3, mavlink.FIRMWARE_VERSION_TYPE_OFFICIAL)),
    (("--px4-version", "1.15.4"), (1, 15, 4, mavlink.FIRMWARE_VERSION_TYPE_OFFICIAL))])
def test_the_plant_reports_its_px4_release(args, expected):
    with sitl(INSTANCE, 1.0, *args):
        conn = pymavlink_link(OFFBOARD_PEER + INSTANCE)
        try:
            assert reported_version(conn, 1 + INSTANCE) == expected
        finally:
            conn.close()


def test_torque_mode_is_refused_on_px4_1_14_and_later(tmp_path):
    (tmp_path / "flight.yaml").write_text(FLIGHT)
    status, last, armed = refused_flight(
        INSTANCE + 1, tmp_path / "flight.yaml", tmp_path / "run",
        ("--airframe", "seed000-quad", "--px4-version", "1.15.4"))
    assert status == 2, last
    assert last == ("companion: refused: PX4 v1.15.4 takes no torque setpoints "
                    "(SET_ACTUATOR_CONTROL_TARGET was removed in v1.14): use mode: rate")
    assert not armed  # never armed


@pytest.mark.parametrize("text", ["1.15", "v1.x.0", "1.15.300"])
def test_a_bad_px4_version_is_a_one_line_error(text):
    proc = subprocess.run([sys.executable, "-m", "sitl_plant", "serve", "--instance",
                           str(INSTANCE), "--px4-version", text], capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "--px4-version" in lines[0]


@pytest.mark.parametrize("version_first", [True, False])
def test_torque_mode_is_refused_whichever_comes_first_the_release_or_the_first_state(
        version_first):
    """In-process: the AUTOPILOT_VERSION reply may reach the daemon before its first state
    (a busy machine, a vehicle up for long); the release is checked before arming either way.
    (Before, a reply that came first skipped the check and the daemon armed.)"""
    from companion.daemon.flight_config import flight_config_from_mapping
    from companion.daemon.service import CompanionService
    from tests.test_companion_service import FakeLink, attitude, feed, position

    config = flight_config_from_mapping({"airframe": "seed000-quad", "mode": "torque",
                                         "controller": {"type": "icl"},
                                         "trajectory": {"type": "hover",
                                                        "position": [0, 0, -2.5]},
                                         "duration_s": 5}, "test")
    link = FakeLink()
    svc = CompanionService(link, config, "auto")
    feed(svc, mavlink.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3))  # PX4, disarmed
    word = (1 << 24) | (15 << 16) | (4 << 8) | mavlink.FIRMWARE_VERSION_TYPE_OFFICIAL
    version = mavlink.MAVLink_autopilot_version_message(0, word, 0, 0, 0, [0] * 8, [0] * 8,
                                                        [0] * 8, 0, 0, 0, [0] * 18)
    if version_first:
        feed(svc, version)
    for k in range(50):
        feed(svc, position(k * 0.004, (0.0, 0.0, 0.0)))
        feed(svc, attitude(k * 0.004))
        if k == 10 and not version_first:
            feed(svc, version)
    assert svc.phases.phase == "done" and "v1.15.4 takes no torque setpoints" in svc.phases.refusal
    assert not [m for m in link.of("COMMAND_LONG")
                if m.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM]  # never armed
