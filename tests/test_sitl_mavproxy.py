"""MAVProxy (pip, unmodified) on the ground-station link: parameters, commands, arming.

MAVProxy reads commands from its standard input; the test types them with pauses, as a user
would. (MAVProxy 1.8.75's ``mode NAME`` cannot set PX4 modes, a MAVProxy limitation with
pymavlink's PX4 mode tuples, so the mode is set with its generic ``long DO_SET_MODE``.)
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import time
from pathlib import Path

from sitl_plant.firmware.params import SPECS
from tests.sitl_server import sitl

INSTANCE = 5
MAVPROXY = shutil.which("mavproxy.py") or str(Path(sys.executable).parent / "mavproxy.py")


def mavproxy_session(tmp_path, instance: int, speed: float, script, *plant_args) -> str:
    """MAVProxy on a served vehicle's ground-station link, typed ``script`` ((pause s, line)
    pairs); returns everything it printed."""
    with sitl(instance, speed, *plant_args):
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
