"""MAVLink 2 signing on the daemon: `companion run --signing-key` flies a vehicle that signs
(`sitl-plant serve --signing-key`, lockstep, real sockets) while unsigned, forged and replayed
packets injected into its socket are rejected and counted, and do not redirect its setpoints;
`--accept-unsigned` flies a vehicle that does not sign. The signed vehicle reports PX4
v1.15.4: rate mode flies on a current release."""

from __future__ import annotations

import hashlib
import json
import socket
import threading
import time

import pytest

from companion.mavlink import codec, enable_signing, mavlink, signing_timestamp
from tests.sitl_server import OFFBOARD_PEER, Companion, sitl, worker_instance

INSTANCE = worker_instance(33)  # (and 34)
PASSPHRASE = b"adaptive-companion flight key"
KEY = hashlib.sha256(PASSPHRASE).digest()
FLIGHT = """
airframe: seed000-quad
controller: {type: icl}
trajectory: {type: hover, position: [0, 0, -2.5]}  # at the take-off height
duration_s: 10
on_complete: hold
"""
# Measured 1.5 cm; one injected attitude flown (upside down, 9 rad/s) would cost metres.
HOVER_RMSE_M = 0.05
# 150 packets in 0.3 s of wall time, well inside the flight: a lockstep flight of 6 s ran
# faster than real time on a loaded machine and once ended before the last of 1.5 s of
# packets was read (149 of 150 counted).
INJECT_EVERY_S = 0.002


def bad_packets(system_id: int) -> dict[str, list[bytes]]:
    """Attitudes that, if flown, would wreck the flight (upside down), in three kinds."""
    def attitude(mav, t_ms):
        return mavlink.MAVLink_attitude_quaternion_message(
            t_ms, 0.0, 1.0, 0.0, 0.0, 9.0, 9.0, 9.0, [0.0] * 4).pack(mav)

    unsigned = codec(system_id, 1)
    forged = codec(system_id, 1)
    enable_signing(forged, hashlib.sha256(b"not the key").digest(), 0)
    replayed = codec(system_id, 1)  # the right key, a timestamp the stream has passed
    enable_signing(replayed, KEY, 0)
    old = signing_timestamp() - 100_000  # a second ago
    packets = {"unsigned": [], "forged": [], "replayed": []}
    for k in range(50):
        packets["unsigned"].append(attitude(unsigned, 10**6 + k))
        packets["forged"].append(attitude(forged, 10**6 + k))
        replayed.signing.timestamp = old
        replayed.signing.sign_outgoing = True
        packets["replayed"].append(mavlink.MAVLink_attitude_quaternion_message(
            10**6 + k, 0.0, 1.0, 0.0, 0.0, 9.0, 9.0, 9.0, [0.0] * 4).pack(replayed))
    return packets


def fly(tmp_path, instance, companion_args, plant_args, inject=None):
    (tmp_path / "flight.yaml").write_text(FLIGHT)
    daemon = Companion("--connect", f"udpin://127.0.0.1:{OFFBOARD_PEER + instance}",
                       "--config", str(tmp_path / "flight.yaml"), "--run-dir",
                       str(tmp_path / "run"), *companion_args)
    injected = []
    try:
        daemon.wait_ready()
        with sitl(instance, 4.0, "--lockstep", "--airframe", "seed000-quad", *plant_args):
            stop = threading.Event()

            def injector():
                sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                queue = [p for kind in inject.values() for p in kind]
                while queue and not stop.wait(INJECT_EVERY_S):
                    sock.sendto(queue.pop(), ("127.0.0.1", OFFBOARD_PEER + instance))
                    injected.append(1)
                sock.close()

            thread = threading.Thread(target=injector, daemon=True) if inject else None
            if thread is not None:  # once the vehicle's own signed stream is known
                deadline = time.monotonic() + 60
                while "autopilot: " not in daemon.stderr and time.monotonic() < deadline:
                    time.sleep(0.05)
                thread.start()
            try:
                assert daemon.wait(150) == 0, daemon.stderr
            finally:
                stop.set()
                if thread is not None:
                    thread.join(5)
    finally:
        daemon.wait(10)
    return json.loads(daemon.stdout.strip().splitlines()[-1]), len(injected)


def test_signed_flight_rejects_unsigned_forged_and_replayed_packets(tmp_path):
    key_file = tmp_path / "key.txt"
    key_file.write_bytes(PASSPHRASE + b"\n")  # a passphrase, as MAVProxy takes it
    summary, injected = fly(tmp_path, INSTANCE, ["--signing-key", str(key_file)],
                            ["--signing-key", str(key_file), "--px4-version", "1.15.4"],
                            inject=bad_packets(1 + INSTANCE))
    assert summary["completed"] is True and summary["rejected_states"] == 0
    assert injected == 150
    # Every injected packet rejected by its signature (the vehicle's own are all signed).
    assert summary["signature_rejects"] == injected
    assert summary["tracking_rmse_m"] < HOVER_RMSE_M  # nothing upside down was flown


def test_accept_unsigned_flies_a_vehicle_that_does_not_sign(tmp_path):
    key_file = tmp_path / "key.bin"
    key_file.write_bytes(KEY)  # 32 raw bytes
    summary, _ = fly(tmp_path, INSTANCE + 1, ["--signing-key", str(key_file),
                                              "--accept-unsigned"], [])
    assert summary["completed"] is True and summary["signature_rejects"] == 0


@pytest.mark.parametrize("content, message", [(b"", "empty"), (None, "cannot read")])
def test_a_bad_key_file_is_a_one_line_error(tmp_path, content, message):
    import subprocess
    import sys

    key_file = tmp_path / "key"
    if content is not None:
        key_file.write_bytes(content)
    (tmp_path / "flight.yaml").write_text(FLIGHT)
    proc = subprocess.run([sys.executable, "-m", "companion", "run", "--connect",
                           "udpin://127.0.0.1:1", "--config", str(tmp_path / "flight.yaml"),
                           "--signing-key", str(key_file)], capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "--signing-key" in lines[0] and message in lines[0]
