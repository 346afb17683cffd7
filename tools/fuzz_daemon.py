"""Fuzzing the daemon over its real socket during a lockstep flight.

`sitl-plant serve --lockstep` and `companion run` fly a figure-eight while a third process
sends random and mutated MAVLink frames to the daemon's port (8000 a second by default):

- random bytes; valid frames truncated; valid frames with corrupted bytes (bad CRC);
- the autopilot's own messages (its system and component id) with one float field NaN or
  infinite, or an enum out of range, and a random timestamp;
- well-formed messages from other system or component ids (a plausible attitude among them).

Every one of those must be rejected: the flight completes, every setpoint answers a state of
the vehicle's clock (a multiple of its 4 ms period, in order, finite), and the daemon's
summary counts what it threw away. The frame kinds are :class:`FrameFuzzer`'s; the suite
runs a short version (tests/test_daemon_fuzz.py).

    python tools/fuzz_daemon.py [--frames 1000000] [--rate 8000] [--instance 121] [--seed 1]
                                [--duration 600] [--json]
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import random
import socket
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from companion.mavlink import codec, mavlink  # noqa: E402
from tools.lockstep_flight import (READY_TIMEOUT_S, lockstep_flight, summary,  # noqa: E402
                                   wait_for)

AUTOPILOT_COMPONENT = 1
DEFAULT_RATE_HZ = 8000.0  # frames per second: what the daemon reads beside its flight
PERIOD_MS = 4  # the plant's state period (250 Hz)


class FrameFuzzer:
    """Bad frames for a daemon flying the vehicle of system ``system_id``."""

    KINDS = ("random", "truncated", "corrupted", "non_finite", "bad_enum", "foreign")

    def __init__(self, system_id: int, seed: int) -> None:
        self.rng = random.Random(seed)
        self.autopilot = codec(system_id, AUTOPILOT_COMPONENT)
        self.others = [codec(system_id + 1, AUTOPILOT_COMPONENT), codec(system_id, 190),
                       codec(255, 190)]
        self.counts = dict.fromkeys(self.KINDS, 0)

    def _t_ms(self) -> int:
        return self.rng.randrange(2**32)

    def _float_messages(self, bad):
        """The autopilot's float-carrying messages, ``bad(n)`` giving n floats one of which
        is bad."""
        r, t = self.rng, self._t_ms()
        kind = r.randrange(3)
        if kind == 0:
            q1, q2, q3, q4, w1, w2, w3 = bad(7)
            return mavlink.MAVLink_attitude_quaternion_message(t, q1, q2, q3, q4, w1, w2, w3,
                                                               [0.0] * 4)
        if kind == 1:
            return mavlink.MAVLink_local_position_ned_message(t, *bad(6))
        return mavlink.MAVLink_actuator_output_status_message(t * 1000, 4, bad(4) + [0.0] * 28)

    def _with_one_bad(self, n: int) -> list[float]:
        r = self.rng
        values = [r.uniform(-1.0, 1.0) for _ in range(n)]
        values[r.randrange(n)] = r.choice((math.nan, math.inf, -math.inf))
        return values

    def _bad_enum(self):
        r = self.rng
        kind = r.randrange(5)
        if kind == 0:
            return mavlink.MAVLink_heartbeat_message(r.randrange(50, 256), 12, 157, 6 << 16, 4, 3)
        if kind == 1:
            return mavlink.MAVLink_heartbeat_message(2, r.randrange(30, 256), 157, 0, 4, 3)
        if kind == 2:
            return mavlink.MAVLink_extended_sys_state_message(0, r.randrange(5, 256))
        if kind == 3:
            return mavlink.MAVLink_statustext_message(r.randrange(8, 256), b"fuzz")
        return mavlink.MAVLink_command_ack_message(r.randrange(65536), r.randrange(9, 256),
                                                   0, 0, 1, 191)

    def _foreign(self):
        r = self.rng
        sender = r.choice(self.others)
        msg = r.choice((
            mavlink.MAVLink_attitude_quaternion_message(self._t_ms(), 0.0, 1.0, 0.0, 0.0,
                                                        5.0, 5.0, 5.0, [0.0] * 4),
            mavlink.MAVLink_local_position_ned_message(self._t_ms(), 50.0, 50.0, 10.0,
                                                       0.0, 0.0, 0.0),
            mavlink.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3)))
        return msg.pack(sender)

    def _valid(self) -> bytes:
        r = self.rng
        if r.random() < 0.5:
            return self._float_messages(lambda n: [r.uniform(-1, 1) for _ in range(n)]).pack(
                self.autopilot)
        return self._bad_enum().pack(self.autopilot)

    def frame(self) -> bytes:
        r = self.rng
        kind = self.KINDS[r.randrange(len(self.KINDS))]
        self.counts[kind] += 1
        if kind == "random":
            return bytes(r.randrange(256) for _ in range(r.randrange(1, 280)))
        if kind == "truncated":
            data = self._valid()
            return data[:r.randrange(1, len(data) - 1)]
        if kind == "corrupted":
            data = bytearray(self._valid())
            for _ in range(r.randrange(1, 4)):
                data[r.randrange(len(data))] ^= r.randrange(1, 256)
            return bytes(data)
        if kind == "non_finite":
            return self._float_messages(self._with_one_bad).pack(self.autopilot)
        if kind == "bad_enum":
            return self._bad_enum().pack(self.autopilot)
        return self._foreign()


def send_frames(fuzzer: FrameFuzzer, port: int, frames: int, stop: threading.Event,
                rate_hz: float) -> int:
    """Send up to ``frames`` to ``127.0.0.1:port`` at ``rate_hz``; returns how many were
    sent. Paced: faster than the daemon reads, the kernel would drop most of them (and the
    vehicle's own telemetry with them) before the daemon ever saw them."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sent = 0
    started = time.monotonic()
    try:
        while sent < frames and not stop.is_set():
            sock.sendto(fuzzer.frame(), ("127.0.0.1", port))
            sent += 1
            if sent % 32 == 0:
                ahead = sent / rate_hz - (time.monotonic() - started)
                time.sleep(max(ahead, 0.0))
    finally:
        sock.close()
    return sent


def check_setpoints(csv_path: Path) -> dict:
    """Every row of controller.csv answers a state of the vehicle's clock, in order, with a
    finite setpoint."""
    times, bad = [], 0
    with open(csv_path, newline="") as f:
        for row in csv.DictReader(f):
            t_ms = float(row["t_s"]) * 1000.0
            sp = [float(row[k]) for k in ("thrust_sp", "sp_x", "sp_y", "sp_z")]
            if abs(t_ms / PERIOD_MS - round(t_ms / PERIOD_MS)) > 1e-6 or not all(
                    map(math.isfinite, sp)):
                bad += 1
            times.append(t_ms)
    ordered = all(b > a for a, b in zip(times, times[1:]))
    return {"rows": len(times), "bad_rows": bad, "in_order": ordered}


def run(frames: int, instance: int, seed: int, work: Path, duration_s: float,
        rate_hz: float = DEFAULT_RATE_HZ) -> dict:
    fuzzer = FrameFuzzer(1 + instance, seed)
    stop = threading.Event()
    result: dict = {}
    with lockstep_flight(work, instance, duration_s) as (daemon, _):
        # The vehicle known to the daemon (its system id taken): fuzz it from then on.
        wait_for(daemon, "autopilot: ", time.monotonic() + READY_TIMEOUT_S)
        started = time.monotonic()
        holder: list[int] = []
        sender = threading.Thread(target=lambda: holder.append(
            send_frames(fuzzer, 14540 + instance, frames, stop, rate_hz)), daemon=True)
        sender.start()
        while sender.is_alive():
            if daemon.proc.poll() is not None:
                stop.set()  # the flight ended first: what was sent is what counts
            sender.join(0.2)
        result["fuzz_wall_s"] = round(time.monotonic() - started, 1)
        result["fuzzed_in_flight"] = daemon.proc.poll() is None  # all sent before the end
        daemon.proc.wait(timeout=1200)
    result.update({"frames_sent": holder[0] if holder else 0, "frames_by_kind": fuzzer.counts,
                   "daemon_exit": daemon.proc.returncode, "summary": summary(work, daemon),
                   "setpoints": check_setpoints(work / "run" / "controller.csv")})
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--frames", type=int, default=1_000_000)
    parser.add_argument("--instance", type=int, default=121)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--rate", type=float, default=DEFAULT_RATE_HZ, help="frames per second")
    parser.add_argument("--duration", type=float, default=600.0,
                        help="the flight's length (s of vehicle time); the fuzzing must end "
                             "within it")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    work = Path(tempfile.mkdtemp(prefix="fuzz-daemon-"))
    result = run(args.frames, args.instance, args.seed, work, args.duration, args.rate)
    result["work_dir"] = str(work)
    print(json.dumps(result, indent=None if args.json else 2))


if __name__ == "__main__":
    main()
