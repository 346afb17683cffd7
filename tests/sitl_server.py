"""Start ``sitl-plant serve`` as a real process for end-to-end tests, and stop it cleanly."""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import threading
import time

from companion.mavlink import mavlink  # (selects MAVLink 2 before pymavlink loads)
from pymavlink import mavutil  # noqa: E402

OFFBOARD_PEER, GCS_PEER = 14540, 14550
# ``make test`` runs the suite on parallel workers (pytest-xdist). Instance N's UDP ports are
# 14540+N, 14550+N and 14580+N (and 18570+N), so instances less than 41 apart can share a
# port: each test names a base instance 0..39 and flies worker_instance(base), 80 apart per
# worker. Workers run their tests one at a time, so bases may repeat across modules.
INSTANCE_BASES = 40
INSTANCES_PER_WORKER = 80
MAX_WORKERS = 3  # the vehicle takes instances up to 200 (sitl_plant/cli.py)
COMPILED_IN_FLIGHT = "compiled in flight"  # companion.compiled's warning: a warm-up gap
STOP_TIMEOUT_S = 60.0  # SIGINT to exit; only bounds a hung vehicle (one still warming up
# beside another worker's compiles took more than 10 s)


def worker_instance(base: int) -> int:
    """The SITL instance of ``base`` (0..39) on this pytest worker: no port another worker's
    vehicles use."""
    if not 0 <= base < INSTANCE_BASES:
        raise ValueError(f"a test's base instance is 0..{INSTANCE_BASES - 1}, got {base}")
    worker = int(os.environ.get("PYTEST_XDIST_WORKER", "gw0").removeprefix("gw"))
    if worker >= MAX_WORKERS:
        raise RuntimeError(f"the suite's vehicle instances allow {MAX_WORKERS} workers "
                           f"(pytest -n {MAX_WORKERS} at most)")
    return base + INSTANCES_PER_WORKER * worker


def bound_udp(port: int) -> socket.socket:
    """A UDP socket holding ``port`` on the loopback (a port some other program has taken)."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", port))
    return sock


@contextlib.contextmanager
def sitl(instance: int, speed: float = 1.0, *extra: str):
    """A served vehicle; yields the process. Stops it with SIGINT and checks it exited 0."""
    proc = subprocess.Popen([sys.executable, "-m", "sitl_plant", "serve", "--instance",
                             str(instance), "--speed", str(speed), *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        yield proc
    finally:
        killed_by_test = proc.poll() == -signal.SIGKILL  # a test made the vehicle vanish
        if not killed_by_test:
            proc.send_signal(signal.SIGINT)
            try:
                out, err = proc.communicate(timeout=STOP_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                proc.kill()
                raise
            assert proc.returncode == 0, err
            assert COMPILED_IN_FLIGHT not in err, err  # the vehicle's warm-up missed a path


def pymavlink_link(port: int, timeout_s: float | None = None):
    """A pymavlink connection listening where the vehicle sends, after its first HEARTBEAT
    (within PLANT_WARM_UP_S by default: a cold vehicle beside another worker's compiles
    took more than 15 s to its first)."""
    timeout_s = PLANT_WARM_UP_S if timeout_s is None else timeout_s
    conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255,
                                      source_component=190)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5) is not None:
            return conn
    raise TimeoutError(f"no HEARTBEAT on port {port}")


def drain(conn) -> None:
    """Discard what is queued: a socket nobody reads fills up, and then drops new packets."""
    while conn.recv_match(blocking=False) is not None:
        pass


def wait_message(conn, msg_type: str, reached, what: str, timeout_s: float = 30.0):
    """The first ``msg_type`` for which ``reached(msg)`` holds; TimeoutError naming ``what``
    if none within ``timeout_s`` (generous: a loaded machine runs the vehicle late)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        msg = conn.recv_match(type=msg_type, blocking=True, timeout=0.5)
        if msg is not None and reached(msg):
            return msg
    raise TimeoutError(f"{what}: not within {timeout_s:g} s")


def ack_for(conn, cmd: int, timeout_s: float = 1.5):
    """The COMMAND_ACK for ``cmd``, or None if none comes within ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        msg = conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.2)
        if msg is not None and msg.command == cmd:
            return msg
    return None


class Companion:
    """``companion run ARGS`` as a process, its output collected by threads (a pipe nobody
    reads fills up and blocks the writer)."""

    READY = "link open:"  # logged once the compiled paths are warm and the link is open

    def __init__(self, *args: str) -> None:
        self.proc = subprocess.Popen([sys.executable, "-m", "companion", "run", *args],
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        self._out: list[str] = []
        self._err: list[str] = []
        self._threads = [threading.Thread(target=self._drain, args=(f, sink), daemon=True)
                         for f, sink in ((self.proc.stdout, self._out),
                                         (self.proc.stderr, self._err))]
        for t in self._threads:
            t.start()

    @staticmethod
    def _drain(stream, sink) -> None:
        for line in stream:
            sink.append(line)

    def wait_ready(self, timeout_s: float = 180.0) -> None:
        """Until the daemon has warmed up and opened its link (a cold numba cache compiles for
        many seconds first: a vehicle started before would fly its scenario without it)."""
        deadline = time.monotonic() + timeout_s
        while not any(self.READY in line for line in self._err):
            if self.proc.poll() is not None:
                raise RuntimeError(f"companion exited {self.proc.returncode}: {self.stderr}")
            if time.monotonic() > deadline:
                raise TimeoutError("companion not ready")
            time.sleep(0.05)

    def wait(self, timeout_s: float = 120.0) -> int:
        try:
            self.proc.wait(timeout_s)
        finally:
            if self.proc.poll() is None:
                self.proc.kill()
                self.proc.wait()
            for t in self._threads:
                t.join(5)
        assert COMPILED_IN_FLIGHT not in self.stderr, self.stderr  # the warm-up missed a path
        return self.proc.returncode

    @property
    def returncode(self):
        return self.proc.returncode

    @property
    def stdout(self) -> str:
        return "".join(self._out)

    @property
    def stderr(self) -> str:
        return "".join(self._err)


# A refusal comes seconds after the first HEARTBEAT, but ``companion run`` warms up first: on a
# cold numba cache (a fresh clone) its warm-up alone took 45 s on a 2-core machine, and longer
# beside a vehicle compiling its own (21 s alone). The limit only bounds a hung daemon.
REFUSAL_TIMEOUT_S = 240.0
PLANT_WARM_UP_S = 120.0  # a cold vehicle's first HEARTBEAT comes after its warm-up


def refused_flight(instance: int, config, run_dir, plant_args=(), companion_args=(),
                   timeout_s: float = REFUSAL_TIMEOUT_S):
    """``companion run`` once against a served vehicle that it must refuse to fly:
    (its exit status, its last stderr line, whether the vehicle is armed afterwards, from the
    ground-station link's HEARTBEAT)."""
    with sitl(instance, 4.0, *plant_args):
        gcs = pymavlink_link(GCS_PEER + instance, PLANT_WARM_UP_S)
        try:
            try:
                proc = subprocess.run([sys.executable, "-m", "companion", "run", "--connect",
                                       f"udpin://127.0.0.1:{OFFBOARD_PEER + instance}",
                                       "--config", str(config), "--run-dir", str(run_dir),
                                       *companion_args], capture_output=True, text=True,
                                      timeout=timeout_s)
            except subprocess.TimeoutExpired as exc:  # what it did instead of refusing
                raise AssertionError(f"not refused within {timeout_s:g} s; the daemon's log:\n"
                                     f"{exc.stderr.decode() if exc.stderr else ''}") from None
            heartbeat = gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=3)
        finally:
            gcs.close()
    lines = proc.stderr.strip().splitlines()
    return (proc.returncode, lines[-1] if lines else "",
            bool(heartbeat.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED))
