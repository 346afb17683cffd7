"""A LiPo pack: open-circuit voltage by state of charge, sag under load, and the power the
rotors draw from it.

- **Open-circuit voltage per cell** ``V_oc(s)``, ``s`` the state of charge in [0, 1]: the
  fit of Chen & Rincón-Mora, "Accurate electrical battery model capable of predicting
  runtime and I-V performance", IEEE Trans. Energy Conversion 21(2), 2006 (their fitted
  open-circuit voltage of a lithium-ion polymer cell): ``V_oc = −1.031 e^(−35 s) + 3.685 + 0.2156 s − 0.1178 s² +
  0.3201 s³`` V: 4.10 V full, 3.80 V half, 3.73 V at 20 %, the knee below 10 %.
- **Sag under load**: the terminal voltage is ``V_oc − I R`` per cell, ``R`` the cell's
  internal resistance. A high-rate pack of capacity ``C`` has about ``R = R_AH / C``
  (``R_AH`` = 0.025 Ω Ah: 5 mΩ for a 5 Ah cell, what RC hobby packs of 25-50 C measure), so
  the sag at a given C-rate is the same for every pack size. The current follows from the
  power: ``P = (V_oc − I R) I`` per cell, solved for the smaller root.
- **Power**: each rotor's ideal induced power by momentum theory, ``T^1.5 / √(2 ρ A)``
  (Leishman, *Principles of Helicopter Aerodynamics*, 2nd ed., 2006, ch. 2), over a figure
  of merit of 0.65 and a motor and ESC efficiency of 0.8, for a rotor of radius 0.6 arm
  lengths (a 10-inch prop on a 450 mm frame), plus the electronics' ``P_AVIONICS_W``.
- **Default pack for a vehicle**: ``cells`` about √(hover power / 10 W), 1 to 14 (a 30 g quad
  1S, a 1.2 kg quad 4S, a 25 kg quad 14S), and the capacity for ``DEFAULT_ENDURANCE_MIN`` of
  hover on 80 % of the charge; ``BAT1_N_CELLS`` and ``BAT1_CAPACITY`` set them.

The motors' speed for a given command falls with the terminal voltage (an ESC's duty cycle
times the pack's voltage drives the motor): :meth:`LipoPack.supply_ratio` is that voltage over
``cells × V_REFERENCE_CELL``, the voltage the airframe's rotor figures hold at (PX4's
``BAT1_V_CHARGED``, 4.05 V: full, under load).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from companion.types import GRAVITY_M_S2, Airframe

V_REFERENCE_CELL = 4.05  # V: PX4's BAT1_V_CHARGED default ("full cell voltage, 5C load")
R_AH = 0.025  # Ω Ah: a cell's internal resistance times its capacity
AIR_DENSITY_KG_M3 = 1.225
FIGURE_OF_MERIT = 0.65
DRIVE_EFFICIENCY = 0.8
ROTOR_RADIUS_ARMS = 0.6
P_AVIONICS_W = 0.5
DEFAULT_ENDURANCE_MIN = 20.0
USABLE_FRACTION = 0.8


def open_circuit_cell_v(soc: float) -> float:
    """Chen & Rincón-Mora (2006): a LiPo cell's open-circuit voltage (V)."""
    s = min(max(soc, 0.0), 1.0)
    return -1.031 * math.exp(-35.0 * s) + 3.685 + 0.2156 * s - 0.1178 * s * s + 0.3201 * s ** 3


def rotor_power_w(thrusts_n: np.ndarray, arm_length_m: float) -> float:
    """Electrical power the rotors draw for these thrusts (momentum theory; module notes)."""
    area = math.pi * (ROTOR_RADIUS_ARMS * arm_length_m) ** 2
    ideal = np.maximum(thrusts_n, 0.0) ** 1.5 / math.sqrt(2.0 * AIR_DENSITY_KG_M3 * area)
    return float(np.sum(ideal)) / (FIGURE_OF_MERIT * DRIVE_EFFICIENCY) + P_AVIONICS_W


def default_pack(airframe: Airframe) -> tuple[int, float]:
    """``(cells, capacity_mah)`` for ``airframe`` (module notes)."""
    hover = np.full(airframe.rotor_count, airframe.mass_kg * GRAVITY_M_S2 / airframe.rotor_count)
    power = rotor_power_w(hover, airframe.arm_length_m)
    cells = int(min(max(round(math.sqrt(power / 10.0)), 1), 14))
    energy_wh = power * DEFAULT_ENDURANCE_MIN / 60.0 / USABLE_FRACTION
    return cells, energy_wh / (cells * 3.7) * 1000.0


@dataclass
class LipoPack:
    """A pack's state; :meth:`draw` advances it by one period at a power."""

    cells: int
    capacity_mah: float
    consumed_mah: float = 0.0
    current_a: float = 0.0
    r_cell_ohm: float | None = None  # None: R_AH / capacity

    def __post_init__(self) -> None:
        if self.r_cell_ohm is None:
            self.r_cell_ohm = R_AH / max(self.capacity_mah / 1000.0, 1e-6)

    @property
    def remaining(self) -> float:
        return max(0.0, 1.0 - self.consumed_mah / self.capacity_mah)

    @property
    def voltage_v(self) -> float:
        """The terminal voltage under the last current."""
        cell = open_circuit_cell_v(self.remaining) - self.current_a * self.r_cell_ohm
        return self.cells * max(cell, 0.0)

    @property
    def supply_ratio(self) -> float:
        """Terminal voltage over the voltage the rotor figures hold at (module notes)."""
        return self.voltage_v / (self.cells * V_REFERENCE_CELL)

    def draw(self, power_w: float, dt_s: float) -> None:
        """Supply ``power_w`` for ``dt_s``: the current from ``P = (V_oc − I R) I`` per cell
        (the smaller root; at the pack's limit, the current of its peak power)."""
        v_oc = open_circuit_cell_v(self.remaining)
        p_cell = max(power_w, 0.0) / self.cells
        r = self.r_cell_ohm
        disc = v_oc * v_oc - 4.0 * r * p_cell
        self.current_a = (v_oc - math.sqrt(disc)) / (2.0 * r) if disc > 0.0 else v_oc / (2.0 * r)
        self.consumed_mah += self.current_a * dt_s / 3.6
