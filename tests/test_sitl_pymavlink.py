"""The served vehicle against pymavlink over loopback UDP: commands, parameters, streams,
offboard loss, forwarding, and garbage that must not stop it."""

from __future__ import annotations

import math
import random
import time

import pytest

from sitl_plant.firmware.core import LANDED_IN_AIR, LANDED_ON_GROUND
from tests.sitl_server import (GCS_PEER, OFFBOARD_PEER, ack_for, drain, pymavlink_link, sitl,
                               wait_message, worker_instance)

INSTANCE = worker_instance(4)
SYSID = 1 + INSTANCE


@pytest.fixture(scope="module")
def links():
    with sitl(INSTANCE, 1.0):
        offboard = pymavlink_link(OFFBOARD_PEER + INSTANCE)
        gcs = pymavlink_link(GCS_PEER + INSTANCE)
        yield offboard, gcs
        offboard.close()
        gcs.close()


def command(conn, cmd, *params, timeout=3.0):
    drain(conn)
    p = list(params) + [0.0] * (7 - len(params))
    conn.mav.command_long_send(SYSID, 1, cmd, 0, *p)
    ack = ack_for(conn, cmd, timeout)
    if ack is None:
        raise TimeoutError(f"no ACK for {cmd}")
    return ack.result


def latest(conn, msg_type, timeout=2.0):
    return conn.recv_match(type=msg_type, blocking=True, timeout=timeout)


def vehicle_clock_ms(conn):
    """The vehicle's time_boot_ms now: the newest ATTITUDE after draining what is queued."""
    newest = None
    while True:
        msg = conn.recv_match(type="ATTITUDE", blocking=newest is None, timeout=1.0)
        if msg is None:
            return newest
        newest = msg.time_boot_ms


def rate_of(conn, msg_type, seconds=1.0):
    """Messages of ``msg_type`` per simulated second (the vehicle runs at speed 1)."""
    conn.recv_match(type=msg_type, blocking=True, timeout=1.0)
    start = time.monotonic()
    n = 0
    while time.monotonic() - start < seconds:
        if conn.recv_match(type=msg_type, blocking=True, timeout=0.2) is not None:
            n += 1
    return n / seconds


def test_parameters_list_read_and_set(links):
    _, gcs = links
    drain(gcs)
    gcs.mav.param_request_list_send(SYSID, 1)
    names = set()
    count = None
    deadline = time.monotonic() + 3.0
    while time.monotonic() < deadline and (count is None or len(names) < count):
        msg = latest(gcs, "PARAM_VALUE", 0.5)
        if msg is not None:
            names.add(msg.param_id)
            count = msg.param_count
    assert count is not None and len(names) == count
    assert {"MC_ROLLRATE_P", "MIS_TAKEOFF_ALT", "COM_OF_LOSS_T", "MPC_THR_HOVER"} <= names
    drain(gcs)
    gcs.mav.param_set_send(SYSID, 1, b"MIS_TAKEOFF_ALT", 4.0, 9)
    echo = latest(gcs, "PARAM_VALUE")
    assert echo.param_id == "MIS_TAKEOFF_ALT" and echo.param_value == pytest.approx(4.0)
    drain(gcs)
    gcs.mav.param_set_send(SYSID, 1, b"MIS_TAKEOFF_ALT", 1e6, 9)  # out of range: kept at 4
    assert latest(gcs, "PARAM_VALUE").param_value == pytest.approx(4.0)


def test_message_interval_really_changes_the_rate(links):
    offboard, _ = links
    before = rate_of(offboard, "ATTITUDE")
    assert command(offboard, 511, 30, 1e6 / 5) == 0  # ATTITUDE at 5 Hz
    after = rate_of(offboard, "ATTITUDE", 2.0)
    assert before > 15 and after == pytest.approx(5.0, abs=1.0)
    assert command(offboard, 511, 30, 0) == 0  # back to the default


def test_unknown_commands_are_unsupported_and_bad_ones_denied(links):
    offboard, _ = links
    assert command(offboard, 31000) == 3  # MAV_CMD_USER_1: UNSUPPORTED
    assert command(offboard, 176, 1, 4, 4) == 2  # AUTO.MISSION: DENIED
    assert command(offboard, 176, 1, 6, 0) == 1  # OFFBOARD with no setpoint: TEMPORARILY_REJECTED
    drain(offboard)
    offboard.mav.command_int_send(SYSID, 1, 0, 176, 0, 0, 1, 3, 0, 0, 0, 0, 0)  # COMMAND_INT
    ack = offboard.recv_match(type="COMMAND_ACK", blocking=True, timeout=2.0)
    assert ack is not None and ack.command == 176 and ack.result == 0  # POSCTL accepted
    drain(offboard)
    offboard.mav.command_long_send(SYSID, 1, 512, 0, 148, 0, 0, 0, 0, 0, 0)  # REQUEST_MESSAGE
    version = latest(offboard, "AUTOPILOT_VERSION")  # sent before its ACK, as PX4 does
    assert version is not None and version.capabilities & 8192  # MAVLink 2


def test_offboard_loss_triggers_the_failsafe_on_time(links):
    offboard, _ = links
    assert command(offboard, 400, 1) == 0
    assert command(offboard, 22) == 0
    wait_message(offboard, "EXTENDED_SYS_STATE", lambda m: m.landed_state == LANDED_IN_AIR,
                 "the take-off leaves the ground")
    wait_message(offboard, "HEARTBEAT", _in_loiter, "the take-off ends in AUTO.LOITER")
    t_end = time.monotonic() + 1.0
    while time.monotonic() < t_end:  # 20 Hz body-rate setpoints at hover thrust
        offboard.mav.set_attitude_target_send(0, SYSID, 1, 128, [1, 0, 0, 0], 0, 0, 0, 0.5)
        time.sleep(0.05)
    assert command(offboard, 176, 1, 6, 0) == 0
    for _ in range(10):
        offboard.mav.set_attitude_target_send(0, SYSID, 1, 128, [1, 0, 0, 0], 0, 0, 0, 0.5)
        time.sleep(0.05)
    last_ms = vehicle_clock_ms(offboard)  # the vehicle's clock when the last one arrived
    deadline = time.monotonic() + 3.0
    lost_ms = None
    while time.monotonic() < deadline and lost_ms is None:
        msg = offboard.recv_match(type=["STATUSTEXT", "ATTITUDE"], blocking=True, timeout=0.5)
        if msg is not None and msg.get_type() == "ATTITUDE":
            now_ms = msg.time_boot_ms
        elif msg is not None and "Offboard lost" in msg.text:
            lost_ms = now_ms
    assert lost_ms is not None
    # COM_OF_LOSS_T = 1 s; the issue allows 0.2 s more (one 50 Hz stream sample of slack here).
    assert 0.9 <= (lost_ms - last_ms) / 1000.0 <= 1.2 + 0.02
    assert _in_loiter(latest(offboard, "HEARTBEAT"))
    assert command(offboard, 21) == 0  # land, so the next tests start on the ground
    wait_message(offboard, "EXTENDED_SYS_STATE",
                 lambda m: m.landed_state == LANDED_ON_GROUND, "the landing")


def _in_loiter(hb) -> bool:
    return (hb.custom_mode >> 16) & 0xFF == 4 and (hb.custom_mode >> 24) == 3  # AUTO.LOITER


def test_estimates_are_forwarded_to_the_ground_station(links):
    offboard, gcs = links
    offboard.mav.srcComponent = 191  # the companion's onboard-computer identity
    drain(gcs)
    for _ in range(5):
        offboard.mav.named_value_float_send(1234, b"EST_MASS", 1.16)
        time.sleep(0.05)
    msg = gcs.recv_match(type="NAMED_VALUE_FLOAT", blocking=True, timeout=2.0)
    assert msg is not None and msg.name == "EST_MASS" and msg.value == pytest.approx(1.16)


def test_garbage_and_bad_setpoints_do_not_stop_the_vehicle(links):
    offboard, gcs = links
    rng = random.Random(7)
    good = offboard.mav.heartbeat_encode(6, 8, 0, 0, 0).pack(offboard.mav)
    for i in range(3000):
        kind = i % 3
        if kind == 0:
            data = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 300)))
        elif kind == 1:
            data = good[: rng.randrange(1, len(good))]  # truncated frame
        else:
            mutated = bytearray(good)
            mutated[rng.randrange(len(mutated))] ^= 1 << rng.randrange(8)  # bad CRC or id
            data = bytes(mutated)
        offboard.port.sendto(data, ("127.0.0.1", 14580 + INSTANCE))
    drain(offboard)
    # The vehicle works through the 3000 datagrams' backlog first (on a loaded 2-core machine
    # for seconds), and while its socket's buffer is full the kernel drops what arrives: the
    # two bad setpoints are sent again each second, as a client repeats a setpoint, until
    # both refusals have been reported.
    expected = {"Rejected body rates: bad values",
                "Rejected attitude target quaternion: bad values"}
    texts, next_send = set(), 0.0
    deadline = time.monotonic() + 30.0
    while time.monotonic() < deadline and texts != expected:
        if time.monotonic() >= next_send:
            next_send = time.monotonic() + 1.0
            offboard.mav.set_attitude_target_send(0, SYSID, 1, 128, [1, 0, 0, 0], math.nan, 0, 0,
                                                  0.5)
            offboard.mav.set_attitude_target_send(0, SYSID, 1, 0, [2, 0, 0, 0], 0, 0, 0, 0.5)
        msg = offboard.recv_match(type="STATUSTEXT", blocking=True, timeout=0.3)
        if msg is not None and "Rejected" in msg.text:
            texts.add(msg.text)
    assert texts == expected  # the NaN rate and the non-unit quaternion, refused and reported
    assert command(offboard, 400, 0) == 0  # still answering commands
    assert latest(gcs, "HEARTBEAT") is not None
