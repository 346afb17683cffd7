"""MAVProxy (pip, unmodified) on the ground-station link: parameters, commands, arming.

MAVProxy reads commands from its standard input; the test types them with pauses, as a user
would. (MAVProxy 1.8.75's ``mode NAME`` cannot set PX4 modes, a MAVProxy limitation with
pymavlink's PX4 mode tuples, so the mode is set with its generic ``long DO_SET_MODE``.)
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

from sitl_plant.firmware.params import SPECS
from tests.sitl_server import OFFBOARD_PEER, pymavlink_link, sitl

INSTANCE = 5
MAVPROXY = shutil.which("mavproxy.py") or str(Path(sys.executable).parent / "mavproxy.py")


def mavproxy_session(tmp_path, instance: int, speed: float, script, *plant_args,
                     watch=None) -> str:
    """MAVProxy on a served vehicle's ground-station link, typed ``script`` ((pause s, line)
    pairs); returns everything it printed. ``watch(stop)``, if given, runs in a thread while
    MAVProxy does (to watch the vehicle on its other link) until ``stop`` is set."""
    with sitl(instance, speed, *plant_args):
        stop = threading.Event()
        watcher = threading.Thread(target=watch, args=(stop,)) if watch else None
        if watcher is not None:
            watcher.start()
        proc = subprocess.Popen([MAVPROXY, f"--master=udpin:127.0.0.1:{14550 + instance}",
                                 f"--state-basedir={tmp_path}"], stdin=subprocess.PIPE,
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                cwd=tmp_path)
        try:
            for pause, line in script:
                time.sleep(pause)
                proc.stdin.write(line + "\n")
                proc.stdin.flush()
            proc.stdin.close()  # MAVProxy exits at the end of its input
            out = proc.stdout.read()
            proc.wait(timeout=20)
        finally:
            if proc.poll() is None:
                proc.kill()
            stop.set()
            if watcher is not None:
                watcher.join(timeout=10)
    return out


def test_mavproxy_reads_parameters_sets_one_and_commands_the_vehicle(tmp_path):
    script = [(5.0, "param set MIS_TAKEOFF_ALT 3.5"), (1.0, "param show MIS_TAKEOFF_ALT"),
              (1.0, "long DO_SET_MODE 1 3 0"), (2.0, "arm throttle"), (2.0, "disarm"),
              (1.5, "")]
    out = mavproxy_session(tmp_path, INSTANCE, 1.0, script)
    assert f"Received {len(SPECS)} parameters" in out
    assert "MIS_TAKEOFF_ALT  3.5" in out
    assert "DO_SET_MODE: ACCEPTED" in out and "Mode POSCTL" in out
    assert out.count("COMPONENT_ARM_DISARM: ACCEPTED") == 2
    assert "ARMED" in out and "DISARMED" in out


MISSION_INSTANCE = 48  # (38 and 58 unused: tests/sitl_server.py's port rule)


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
    script = [(5.0, f"wp load {tmp_path / 'square.txt'}"), (3.0, "mode guided"),
              (1.0, "arm throttle"), (1.0, "takeoff 5"), (3.0, "mode auto"), (15.0, "")]
    out = mavproxy_session(tmp_path, MISSION_INSTANCE, 2.0, script, "--personality",
                           "ardupilot")
    assert f"Loaded {count} waypoints" in out, out
    assert "AUTO" in out
    flown = [int(line.split()[-1]) for line in out.splitlines()
             if line.strip().startswith("waypoint ") and line.split()[-1].isdigit()]
    print("waypoints announced:", flown)
    assert flown == list(range(1, count)), flown  # each item in turn, home (0) not flown
    assert "DISARMED" in out  # landed at the end and disarmed


GUIDED_INSTANCE = 47  # (37 and 57 unused: tests/sitl_server.py's port rule)
GUIDED_EAST_M = 10.0
GUIDED_TOL_M = 0.3  # position hold of the PX4-like loops, seconds after arriving
FACING_TOL_DEG = 3.0  # the heading loop settled, the bearing frozen 2 m before the target


def test_mavproxy_guided_flies_the_ardupilot_personality_to_a_point_it_faces(tmp_path):
    """MAVProxy's ``guided LAT LON ALT`` (MAV_CMD_DO_REPOSITION with its CHANGE_MODE flag):
    flown to in GUIDED, turning to face it (WP_YAW_BEHAVIOR 2); watched with pymavlink on the
    vehicle's other link."""
    import math

    import pymap3d

    from sitl_plant.vehicle import PX4_SITL_HOME

    lat, lon, _ = pymap3d.ned2geodetic(0.0, GUIDED_EAST_M, 0.0, *PX4_SITL_HOME)
    last = {}

    def watch(stop):
        conn = pymavlink_link(OFFBOARD_PEER + GUIDED_INSTANCE)
        try:
            while not stop.is_set():
                msg = conn.recv_match(type=["LOCAL_POSITION_NED", "ATTITUDE"], blocking=True,
                                      timeout=0.2)
                if msg is not None:
                    last[msg.get_type()] = msg
        finally:
            conn.close()

    # At 4x: the climb is 2 simulated s, the flight about 3, then 8 s of hold before the end.
    script = [(4.0, "mode guided"), (1.0, "arm throttle"), (1.0, "takeoff 5"),
              (2.0, f"guided {lat:.8f} {lon:.8f} 5"), (3.0, "")]
    out = mavproxy_session(tmp_path, GUIDED_INSTANCE, 4.0, script, "--personality",
                           "ardupilot", watch=watch)
    assert "DO_REPOSITION: ACCEPTED" in out, out
    p = last["LOCAL_POSITION_NED"]
    assert math.dist((p.x, p.y, p.z), (0.0, GUIDED_EAST_M, -5.0)) < GUIDED_TOL_M
    assert abs(math.degrees(last["ATTITUDE"].yaw) - 90.0) < FACING_TOL_DEG
