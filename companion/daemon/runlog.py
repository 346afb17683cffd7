"""The files one companion run leaves in its run directory.

- ``flight.tlog``: every MAVLink message sent and received, in the standard telemetry-log
  format (8-byte big-endian microseconds since the epoch, then the frame), readable by
  pymavlink's ``mavlogdump.py`` and MAVExplorer.
- ``controller.csv``: per control update, vehicle time, the flight phase, position and
  reference (NED), position error, the setpoint sent (normalised thrust and body rates in rate
  mode, or normalised roll/pitch/yaw moments in torque mode), the estimates and the health
  of both history stacks (λ_min of the mass and inertia regressions), and the estimated
  centre of mass (x, y from the rotor-plane centre, FRD) where the controller estimates it.

Both are flushed at least once a second of wall time and closed on every exit path, so a crash
loses at most the last second.
"""

from __future__ import annotations

import struct
import time
from pathlib import Path

CSV_COLUMNS = ("t_s", "phase", "p_n_m", "p_e_m", "p_d_m", "ref_n_m", "ref_e_m", "ref_d_m",
               "error_m", "thrust_sp", "sp_x", "sp_y", "sp_z", "est_mass_kg", "est_jxx",
               "est_jyy", "est_jzz", "excitation_mass", "excitation_inertia", "est_com_x_m",
               "est_com_y_m", "wrench_source")


class RunLog:
    def __init__(self, run_dir: str | Path) -> None:
        self.dir = Path(run_dir)
        self.dir.mkdir(parents=True, exist_ok=True)
        self.tlog = open(self.dir / "flight.tlog", "wb")
        self.csv = open(self.dir / "controller.csv", "w", encoding="utf-8")
        self.csv.write(",".join(CSV_COLUMNS) + "\n")
        self._last_flush = time.monotonic()

    def frame(self, data: bytes) -> None:
        """One MAVLink frame, sent or received, stamped with the wall clock."""
        self.tlog.write(struct.pack(">Q", int(time.time() * 1e6)) + data)
        self._maybe_flush()

    def row(self, t_s, phase, p, ref, setpoint, est) -> None:
        """One control update; ``setpoint`` is ``[thrust, x, y, z]`` as sent."""
        def num(x):
            return "" if x is None else repr(float(x))

        inertia = [None] * 3 if est is None or est.inertia_kg_m2 is None else est.inertia_kg_m2
        com = ([None] * 2 if est is None or est.com_offset_xy_frd_m is None
               else est.com_offset_xy_frd_m)
        err = float(((p - ref) ** 2).sum() ** 0.5)
        values = ([num(t_s), phase] + [num(x) for x in p] + [num(x) for x in ref] + [num(err)]
                  + [num(x) for x in setpoint]
                  + [num(None if est is None else est.mass_kg)] + [num(x) for x in inertia]
                  + [num(None if est is None else est.excitation_mass),
                     num(None if est is None else est.excitation_inertia)]
                  + [num(x) for x in com]
                  + ["" if est is None or est.wrench_source is None else est.wrench_source])
        self.csv.write(",".join(values) + "\n")
        self._maybe_flush()

    def _maybe_flush(self) -> None:
        now = time.monotonic()
        if now - self._last_flush >= 1.0:
            self.flush()
            self._last_flush = now

    def flush(self) -> None:
        self.tlog.flush()
        self.csv.flush()

    def close(self) -> None:
        for f in (self.tlog, self.csv):
            if not f.closed:
                f.close()
