"""The files one companion run leaves in its run directory.

- ``flight.tlog``: every MAVLink message sent and received, in the standard telemetry-log
  format (8-byte big-endian microseconds since the epoch, then the frame), readable by
  pymavlink's ``mavlogdump.py`` and MAVExplorer.
- ``controller.csv``: per control update, vehicle time, the flight phase, position and
  reference (NED), position error, the setpoint sent (normalised thrust and body rates in rate
  mode, or normalised roll/pitch/yaw moments in torque mode), the estimates and the health
  of both history stacks (λ_min of the mass and inertia regressions), and the estimated
  centre of mass (x, y from the rotor-plane centre, FRD) where the controller estimates it,
  the source of the regressions' wrench, and the 1-sigma spreads of the mass and inertia
  (:attr:`companion.types.Estimates.mass_sd_kg`; empty while undetermined).

Both are flushed at least once a second of wall time and closed on every exit path, so a crash
loses at most the last second.

They grow by about 300 MB each per hour of flight at 250 Hz. With ``max_bytes``
(``companion run --log-max-mb``) each file is rotated when it reaches a quarter of it: the
full part is renamed ``flight.1.tlog`` / ``controller.1.csv`` (replacing the one before) and
a new one started, so the directory holds at most about ``max_bytes`` of logs and always the
last stretch of the flight.
"""

from __future__ import annotations

import os
import struct
import time
from pathlib import Path

CSV_COLUMNS = ("t_s", "phase", "p_n_m", "p_e_m", "p_d_m", "ref_n_m", "ref_e_m", "ref_d_m",
               "error_m", "thrust_sp", "sp_x", "sp_y", "sp_z", "est_mass_kg", "est_jxx",
               "est_jyy", "est_jzz", "excitation_mass", "excitation_inertia", "est_com_x_m",
               "est_com_y_m", "wrench_source", "est_mass_sd_kg", "est_jxx_sd", "est_jyy_sd",
               "est_jzz_sd")


TLOG, CSV = "flight.tlog", "controller.csv"
CSV_HEADER = ",".join(CSV_COLUMNS) + "\n"
_EMPTY_ESTIMATES = "," * (len(CSV_COLUMNS) - 1 - CSV_COLUMNS.index("est_mass_kg"))


def _num(x) -> str:
    return "" if x is None else repr(float(x))


def _nums(values, n: int) -> str:
    """``n`` comma-separated numbers, or ``n`` empty fields where ``values`` is None."""
    return "," * (n - 1) if values is None else ",".join(map(_num, values))


def _estimates(est) -> str:
    """The row's estimate columns, from ``est_mass_kg`` on."""
    source = "" if est.wrench_source is None else est.wrench_source
    return (f"{_num(est.mass_kg)},{_nums(est.inertia_kg_m2, 3)},{_num(est.excitation_mass)},"
            f"{_num(est.excitation_inertia)},{_nums(est.com_offset_xy_frd_m, 2)},{source},"
            f"{_num(est.mass_sd_kg)},{_nums(est.inertia_sd_kg_m2, 3)}")


class RunLog:
    def __init__(self, run_dir: str | Path, max_bytes: int | None = None) -> None:
        if max_bytes is not None and max_bytes < 4096:
            raise ValueError(f"run log cap of {max_bytes} bytes is too small")
        self.dir = Path(run_dir)
        self.dir.mkdir(parents=True, exist_ok=True)
        self.part_bytes = None if max_bytes is None else max_bytes // 4
        self.rotations = 0
        self.tlog = open(self.dir / TLOG, "wb")
        self.csv = open(self.dir / CSV, "w", encoding="utf-8")
        self.csv.write(CSV_HEADER)
        self._sizes = {TLOG: 0, CSV: len(CSV_HEADER)}
        self._last_flush = time.monotonic()

    def frame(self, data: bytes) -> None:
        """One MAVLink frame, sent or received, stamped with the wall clock."""
        self.tlog.write(struct.pack(">Q", int(time.time() * 1e6)) + data)
        self._grew(TLOG, 8 + len(data))
        self._maybe_flush()

    def _grew(self, name: str, n: int) -> None:
        self._sizes[name] += n
        if self.part_bytes is not None and self._sizes[name] >= self.part_bytes:
            self._rotate(name)

    def _rotate(self, name: str) -> None:
        """The full part becomes NAME.1 (the one before goes); a new part starts."""
        path = self.dir / name
        old = path.with_name(f"{path.stem}.1{path.suffix}")
        if name == TLOG:
            self.tlog.close()
            os.replace(path, old)
            self.tlog = open(path, "wb")
            self._sizes[name] = 0
        else:
            self.csv.close()
            os.replace(path, old)
            self.csv = open(path, "w", encoding="utf-8")
            self.csv.write(CSV_HEADER)
            self._sizes[name] = len(CSV_HEADER)
        self.rotations += 1

    def row(self, t_s, phase, p, ref, setpoint, est) -> None:
        """One control update; ``setpoint`` is ``[thrust, x, y, z]`` as sent. Numbers are
        written as ``repr(float)`` (they read back exactly), an absent one as empty."""
        err = float(((p - ref) ** 2).sum() ** 0.5)
        numbers = ",".join(map(_num, [*p.tolist(), *ref.tolist(), err, *setpoint]))
        line = (f"{_num(t_s)},{phase},{numbers},"
                f"{_EMPTY_ESTIMATES if est is None else _estimates(est)}\n")
        self.csv.write(line)
        self._grew(CSV, len(line))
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
