"""MAVProxy (pip, unmodified) on the ground-station link: parameters, commands, arming.

MAVProxy reads commands from its standard input; the test types each command once MAVProxy
has printed what the one before it leads to (its parameter download, an acknowledgement, a
mode), as a user watching its console would, never after a fixed pause: on a first run
MAVProxy's parameter download alone took longer than the 5 s a fixed script once gave it.
(MAVProxy 1.8.75's ``mode NAME`` cannot set PX4 modes, a MAVProxy limitation with pymavlink's
PX4 mode tuples, so the mode is set with its generic ``long DO_SET_MODE``.)
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

from sitl_plant.firmware.params import SPECS
from tests.sitl_server import OFFBOARD_PEER, PLANT_WARM_UP_S, pymavlink_link, sitl, worker_instance

INSTANCE = worker_instance(5)
MAVPROXY = shutil.which("mavproxy.py") or str(Path(sys.executable).parent / "mavproxy.py")
# Generous for a slow machine: MAVProxy's start and parameter download, a mission flown at 2x.
STEP_TIMEOUT_S = 120.0
PARAMETERS = r"Received \d+ parameters"  # MAVProxy's parameter download has ended


class Console:
    """What a MAVProxy process prints, collected by a thread; :meth:`wait_for` blocks until a
    pattern appears after the last match (its prompt ends lines without a newline, so the
    output is read in chunks, not lines)."""

    def __init__(self, proc: subprocess.Popen) -> None:
        self._proc = proc
        self._text = ""
        self._seen = 0  # where the next wait_for starts looking
        self._changed = threading.Condition()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        fd = self._proc.stdout.fileno()
        while chunk := os.read(fd, 65536):
            with self._changed:
                self._text += chunk.decode(errors="replace")
                self._changed.notify_all()
        with self._changed:
            self._changed.notify_all()

    def wait_for(self, pattern: str, timeout_s: float = STEP_TIMEOUT_S) -> re.Match:
        regex = re.compile(pattern)
        deadline = time.monotonic() + timeout_s
        with self._changed:
            while (match := regex.search(self._text, self._seen)) is None:
                left = deadline - time.monotonic()
                if left <= 0 or not self._reader.is_alive():
                    raise AssertionError(f"MAVProxy did not print {pattern!r} within "
                                         f"{timeout_s:g} s; it printed:\n{self._text}")
                self._changed.wait(min(left, 0.5))
            self._seen = match.end()
            return match

    def type(self, line: str) -> None:
        self._proc.stdin.write(line + "\n")
        self._proc.stdin.flush()

    def text(self) -> str:
        self._reader.join(timeout=20)
        with self._changed:
            return self._text


class Vehicle:
    """The served vehicle seen on its other (offboard) link by pymavlink, in a thread: the
    latest LOCAL_POSITION_NED and ATTITUDE, and :meth:`wait_until` a state is reached."""

    def __init__(self, instance: int) -> None:
        self.last: dict = {}
        self._instance = instance
        self._changed = threading.Condition()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._watch, daemon=True)

    def __enter__(self) -> "Vehicle":
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join(timeout=10)

    def _watch(self) -> None:
        conn = pymavlink_link(OFFBOARD_PEER + self._instance, PLANT_WARM_UP_S)
        try:
            while not self._stop.is_set():
                msg = conn.recv_match(type=["LOCAL_POSITION_NED", "ATTITUDE"], blocking=True,
                                      timeout=0.2)
                if msg is not None:
                    with self._changed:
                        self.last[msg.get_type()] = msg
                        self._changed.notify_all()
        finally:
            conn.close()

    def wait_until(self, reached, what: str, timeout_s: float = STEP_TIMEOUT_S) -> None:
        """Until ``reached(last)`` holds for the latest messages (both kinds received)."""
        deadline = time.monotonic() + timeout_s
        with self._changed:
            while len(self.last) < 2 or not reached(self.last):
                left = deadline - time.monotonic()
                if left <= 0:
                    raise AssertionError(f"the vehicle did not reach {what} within "
                                         f"{timeout_s:g} s (last: {self.last})")
                self._changed.wait(min(left, 0.5))

    def boot_s(self) -> float:
        """The vehicle's clock at its latest position."""
        with self._changed:
            return self.last["LOCAL_POSITION_NED"].time_boot_ms / 1000.0


def mavproxy_session(tmp_path, instance: int, speed: float, script, *plant_args,
                     vehicle_out: dict | None = None) -> str:
    """MAVProxy on a served vehicle's ground-station link; returns everything it printed.

    ``script`` is a list of ``(wait, line)``: ``wait`` a regular expression MAVProxy must have
    printed (after the previous one) or a callable ``wait(console, vehicle)`` returning once
    the state it needs is reached (:class:`Console`, :class:`Vehicle`); then ``line`` is typed
    (None: nothing). ``vehicle_out``, if given, receives the vehicle's last messages."""
    with sitl(instance, speed, *plant_args), Vehicle(instance) as vehicle:
        proc = subprocess.Popen([MAVPROXY, f"--master=udpin:127.0.0.1:{14550 + instance}",
                                 f"--state-basedir={tmp_path}"], stdin=subprocess.PIPE,
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                cwd=tmp_path)
        console = Console(proc)
        try:
            for wait, line in script:
                if callable(wait):
                    wait(console, vehicle)
                else:
                    console.wait_for(wait)
                if line is not None:
                    console.type(line)
            proc.stdin.close()  # MAVProxy exits at the end of its input
            proc.wait(timeout=20)
            out = console.text()
        finally:
            if proc.poll() is None:
                proc.kill()
        if vehicle_out is not None:
            vehicle_out.update(vehicle.last)
    return out


def climbed_to(altitude_m: float):
    """A wait: the vehicle within 0.3 m of ``altitude_m`` above home."""
    def wait(console: Console, vehicle: Vehicle) -> None:
        vehicle.wait_until(lambda last: abs(-last["LOCAL_POSITION_NED"].z - altitude_m) < 0.3,
                           f"{altitude_m:g} m")
    return wait


RETRY_S = 0.25  # between two ``param show`` while the vehicle's PARAM_VALUE is on its way


def shows_parameter(name: str, value: float):
    """A wait: ``param show NAME`` until MAVProxy's table has ``value`` (``param set`` prints
    nothing; the table changes when the vehicle's PARAM_VALUE answer arrives)."""
    def wait(console: Console, vehicle: Vehicle) -> None:
        deadline = time.monotonic() + STEP_TIMEOUT_S
        while True:
            console.type(f"param show {name}")
            shown = float(console.wait_for(rf"{name}\s+(\S+)")[1])
            if shown == value:
                return
            if time.monotonic() > deadline:
                raise AssertionError(f"{name} still {shown:g}, not {value:g}")
            time.sleep(RETRY_S)
    return wait


def test_mavproxy_reads_parameters_sets_one_and_commands_the_vehicle(tmp_path):
    params = f"Received {len(SPECS)} parameters"  # every parameter the vehicle has
    script = [(params, "param set MIS_TAKEOFF_ALT 3.5"),
              (shows_parameter("MIS_TAKEOFF_ALT", 3.5), "long DO_SET_MODE 1 3 0"),
              ("Mode POSCTL", "arm throttle"), ("ARMED", "disarm"), ("DISARMED", None)]
    out = mavproxy_session(tmp_path, INSTANCE, 1.0, script)
    assert params in out
    assert "MIS_TAKEOFF_ALT  3.5" in out
    assert "DO_SET_MODE: ACCEPTED" in out and "Mode POSCTL" in out
    assert out.count("COMPONENT_ARM_DISARM: ACCEPTED") == 2
    assert "ARMED" in out and "DISARMED" in out


MISSION_INSTANCE = worker_instance(8)


def qgc_wpl(path: Path) -> int:
    """A QGroundControl WPL 110 file: home (item 0, which AUTO does not fly), take-off to 5 m,
    the corners of a 10 m square, land; returns the number of items."""
    import pymap3d

    from sitl_plant.vehicle import PX4_SITL_HOME

    lat0, lon0, h0 = PX4_SITL_HOME
    rows = [(0, 1, 0, 16, 0, 0, lat0, lon0, h0), (1, 0, 3, 22, 0, 0, 0, 0, 5.0)]
    for n, e in ((10, 0), (10, 10), (0, 10), (0, 0)):
        lat, lon, _ = pymap3d.ned2geodetic(n, e, 0.0, lat0, lon0, h0)
        rows.append((len(rows), 0, 3, 16, 0, 1.0, lat, lon, 5.0))
    rows.append((len(rows), 0, 3, 21, 0, 0, 0, 0, 0.0))
    lines = ["QGC WPL 110"] + ["\t".join(map(str, (seq, cur, frame, cmd, p1, p2, 0, 0, f"{x:.8f}",
                                                  f"{y:.8f}", z, 1)))
                              for seq, cur, frame, cmd, p1, p2, x, y, z in rows]
    path.write_text("\n".join(lines) + "\n")
    return len(rows)


def test_mavproxy_loads_a_qgc_mission_and_flies_it_in_auto_on_ardupilot(tmp_path):
    count = qgc_wpl(tmp_path / "square.txt")
    script = [(PARAMETERS, f"wp load {tmp_path / 'square.txt'}"),
              (rf"Loaded {count} waypoints", None), ("Sent all .* waypoints", "mode guided"),
              ("Mode GUIDED", "arm throttle"), ("ARMED", "takeoff 5"),
              ("NAV_TAKEOFF: ACCEPTED", None), (climbed_to(5.0), "mode auto"),
              ("DISARMED", None)]  # landed at the end of the mission and disarmed
    out = mavproxy_session(tmp_path, MISSION_INSTANCE, 2.0, script, "--personality",
                           "ardupilot")
    assert f"Loaded {count} waypoints" in out, out
    assert "AUTO" in out
    flown = [int(line.split()[-1]) for line in out.splitlines()
             if line.strip().startswith("waypoint ") and line.split()[-1].isdigit()]
    print("waypoints announced:", flown)
    assert flown == list(range(1, count)), flown  # each item in turn, home (0) not flown
    assert "DISARMED" in out  # landed at the end and disarmed


GUIDED_INSTANCE = worker_instance(7)
GUIDED_EAST_M = 10.0
GUIDED_TOL_M = 0.3  # position hold of the PX4-like loops, seconds after arriving
FACING_TOL_DEG = 3.0  # the heading loop settled, the bearing frozen 2 m before the target
ARRIVED_M = 1.0  # near the point: from here on the vehicle holds it...
HOLD_S = 8.0  # ...for this long (vehicle time) before it is judged


def test_mavproxy_guided_flies_the_ardupilot_personality_to_a_point_it_faces(tmp_path):
    """MAVProxy's ``guided LAT LON ALT`` (MAV_CMD_DO_REPOSITION with its CHANGE_MODE flag):
    flown to in GUIDED, turning to face it (WP_YAW_BEHAVIOR 2); watched with pymavlink on the
    vehicle's other link."""
    import math

    import pymap3d

    from sitl_plant.vehicle import PX4_SITL_HOME

    lat, lon, _ = pymap3d.ned2geodetic(0.0, GUIDED_EAST_M, 0.0, *PX4_SITL_HOME)
    target = (0.0, GUIDED_EAST_M, -5.0)

    def held_there(console: Console, vehicle: Vehicle) -> None:
        """Arrived (within ARRIVED_M), then HOLD_S of the vehicle's own time."""
        def position(last):
            p = last["LOCAL_POSITION_NED"]
            return (p.x, p.y, p.z)
        vehicle.wait_until(lambda last: math.dist(position(last), target) < ARRIVED_M,
                           "the guided point")
        t_hold = vehicle.boot_s() + HOLD_S
        vehicle.wait_until(lambda last: last["LOCAL_POSITION_NED"].time_boot_ms / 1e3 >= t_hold,
                           f"{HOLD_S:g} s at the guided point")

    last: dict = {}
    script = [(PARAMETERS, "mode guided"), ("Mode GUIDED", "arm throttle"),
              ("ARMED", "takeoff 5"), (climbed_to(5.0), f"guided {lat:.8f} {lon:.8f} 5"),
              ("DO_REPOSITION: ACCEPTED", None), (held_there, None)]
    out = mavproxy_session(tmp_path, GUIDED_INSTANCE, 4.0, script, "--personality",
                           "ardupilot", vehicle_out=last)
    assert "DO_REPOSITION: ACCEPTED" in out, out
    p = last["LOCAL_POSITION_NED"]
    assert math.dist((p.x, p.y, p.z), target) < GUIDED_TOL_M
    assert abs(math.degrees(last["ATTITUDE"].yaw) - 90.0) < FACING_TOL_DEG
