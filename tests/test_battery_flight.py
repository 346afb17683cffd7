"""A pack flown to its failsafe, through `sitl-plant serve --lockstep` and `companion run`:
the mass estimate stays the mass while the voltage sags (tools/reproduce/battery.py on a
small pack: the same chemistry and C-rating as the vehicle's own, so it sags as much at the
same C-rate and drains in minutes; the whole pack is in docs/results/battery.md)."""

from __future__ import annotations

from tests.sitl_server import worker_instance
from tools.reproduce.battery import fly

INSTANCE = worker_instance(8)
CAPACITY_MAH = 700.0  # about 4 minutes of the loop on seed000-quad
# The target: the mass within 1 % from 60 s to the failsafe, with the compensation.
MASS_TOLERANCE = 0.01


def test_the_mass_stays_the_mass_while_the_pack_drains(tmp_path):
    row = fly(tmp_path, INSTANCE, True, CAPACITY_MAH, 1200.0)
    battery = row["summary"]["battery"]
    print(f"flown {row['flown_s']:.0f} s, worst mass error {100 * row['mass_error_worst']:.2f} %"
          f", pack {battery['voltage_v']:.2f} V (reference {battery['reference_v']:.2f} V)")
    assert row["failsafe"]  # PX4's critical-battery landing ended the flight
    assert battery["active"] and battery["reference_from"] == "parameters"
    assert battery["voltage_v"] < 0.9 * battery["reference_v"]  # it did sag: > 19 % of thrust
    assert row["mass_error_worst"] <= MASS_TOLERANCE
