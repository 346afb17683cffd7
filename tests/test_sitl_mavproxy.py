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


def test_mavproxy_reads_parameters_sets_one_and_commands_the_vehicle(tmp_path):
    script = [(5.0, "param set MIS_TAKEOFF_ALT 3.5"), (1.0, "param show MIS_TAKEOFF_ALT"),
              (1.0, "long DO_SET_MODE 1 3 0"), (2.0, "arm throttle"), (2.0, "disarm"),
              (1.5, "")]
    with sitl(INSTANCE, 1.0):
        proc = subprocess.Popen([MAVPROXY, f"--master=udpin:127.0.0.1:{14550 + INSTANCE}",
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
    assert f"Received {len(SPECS)} parameters" in out
    assert "MIS_TAKEOFF_ALT  3.5" in out
    assert "DO_SET_MODE: ACCEPTED" in out and "Mode POSCTL" in out
    assert out.count("COMPONENT_ARM_DISARM: ACCEPTED") == 2
    assert "ARMED" in out and "DISARMED" in out
