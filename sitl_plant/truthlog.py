"""The truth log of a served run: one CSV row per control period, flushed every second.

Columns: simulation time, true position, velocity, attitude and rates, the motor outputs the
firmware applied, and the vehicle's true mass and inertia. Written by ``sitl-plant serve
--truth-log FILE``; closed on every exit path (the server's ``finally``).
"""

from __future__ import annotations

import time
from pathlib import Path


class TruthLog:
    def __init__(self, path: str | Path, rotor_count: int) -> None:
        self.file = open(path, "w", encoding="utf-8", newline="\n")
        cols = (["t_s", "p_n_m", "p_e_m", "p_d_m", "v_n_m_s", "v_e_m_s", "v_d_m_s", "q_w", "q_x",
                 "q_y", "q_z", "omega_x_rad_s", "omega_y_rad_s", "omega_z_rad_s"]
                + [f"u{i}" for i in range(rotor_count)] + ["mass_kg", "jxx", "jyy", "jzz"])
        self.file.write(",".join(cols) + "\n")
        self._last_flush = time.monotonic()

    def write(self, vehicle) -> None:
        plant = vehicle.plant
        j = plant.inertia_kg_m2
        values = [vehicle.t_s, *plant.x[:13], *vehicle.autopilot.outputs, plant.mass_kg,
                  j[0, 0], j[1, 1], j[2, 2]]
        self.file.write(",".join(repr(float(v)) for v in values) + "\n")
        now = time.monotonic()
        if now - self._last_flush >= 1.0:
            self.file.flush()
            self._last_flush = now

    def close(self) -> None:
        if not self.file.closed:
            self.file.close()
