"""Failsafe through real sockets: a `companion run` process against a scripted PX4 that stops
its position telemetry. No setpoint may answer a state whose position is more than 100 ms
(vehicle time) old, and the companion hands the vehicle back to Hold after the grace time."""

from __future__ import annotations

import select
import socket
import subprocess
import sys
import time

from companion.mavlink import mavlink
from sitl_plant.harness.scripted_px4 import ScriptedPx4
from tests.sitl_server import OFFBOARD_PEER, worker_instance

PORT = OFFBOARD_PEER + worker_instance(37)  # the scripted vehicle's
PERIOD_MS = 4
STALE_MS = 100  # the default failsafe.stale_s
GRACE_MS = 500  # the default failsafe.grace_s
ANSWER_WAIT_S = 0.05  # how long a state waits for its setpoint before the next is sent
FLIGHT = """
airframe: seed000-quad
controller: {type: icl}
trajectory: {type: hover, position: [0, 0, -2.5]}
duration_s: 600
"""


def test_position_telemetry_stops_and_setpoints_stop_within_100_ms(tmp_path):
    (tmp_path / "flight.yaml").write_text(FLIGHT)
    proc = subprocess.Popen([sys.executable, "-m", "companion", "run", "--connect",
                             f"udpin://127.0.0.1:{PORT}", "--config", str(tmp_path / "flight.yaml"),
                             "--run-dir", str(tmp_path / "run")],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setblocking(False)
    vehicle = ScriptedPx4(sock, ("127.0.0.1", PORT))
    answered, hold_at_ms = [], None
    offboard_at_ms = stop_at_ms = None
    try:
        ms = 0
        deadline = time.monotonic() + 90
        # Vehicle time runs only as this loop sends: 4 ms of it per step, each step once the
        # companion has answered it (its setpoint for this state), or after ANSWER_WAIT_S
        # without one (before it is ready, and once it must not answer). Waiting on any
        # message instead let the next state go out before the answer to this one, whenever
        # the companion sent something else first (its estimates), and the companion then
        # rightly answered only the newer of the two.
        while time.monotonic() < deadline:
            position = stop_at_ms is None or ms < stop_at_ms
            if ms % 1000 == 0:
                vehicle.heartbeat()
            vehicle.telemetry(ms, position=position)
            wait_until, answer = time.monotonic() + ANSWER_WAIT_S, False
            while not answer and time.monotonic() < wait_until:
                select.select([sock], [], [], max(wait_until - time.monotonic(), 0.0))
                for msg in vehicle.poll():
                    if msg.get_type() == "SET_ATTITUDE_TARGET":
                        answer = answer or msg.time_boot_ms >= ms
                        if vehicle.offboard:
                            answered.append(msg.time_boot_ms)
                    elif (msg.get_type() == "COMMAND_LONG"
                          and msg.command == mavlink.MAV_CMD_DO_SET_MODE):
                        if vehicle.offboard and offboard_at_ms is None:
                            offboard_at_ms, stop_at_ms = ms, ms + 2000
                        elif (msg.param2, msg.param3) == (4, 3) and stop_at_ms is not None:
                            hold_at_ms = ms
            if hold_at_ms is not None:
                break
            ms += PERIOD_MS
    finally:
        proc.terminate()
        out, err = proc.communicate(timeout=20)
    assert offboard_at_ms is not None, err
    last_position_ms = stop_at_ms - PERIOD_MS
    after = [t for t in answered if t > last_position_ms]
    assert after and max(after) - last_position_ms <= STALE_MS  # nothing from older state
    assert len(after) == STALE_MS // PERIOD_MS  # and every fresh-enough state answered
    assert hold_at_ms is not None and STALE_MS + GRACE_MS <= hold_at_ms - last_position_ms \
        <= STALE_MS + GRACE_MS + 2 * PERIOD_MS
    print(f"last setpoint {max(after) - last_position_ms} ms after the last position; Hold "
          f"commanded {hold_at_ms - last_position_ms} ms after it")
