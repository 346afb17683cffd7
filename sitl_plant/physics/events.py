"""What happens to the plant during a flight: a payload attached, a wind, a motor's
efficiency changed. Scenarios (:mod:`sitl_plant.harness.scenario`) schedule them; the harness
and the served vehicle apply them, so that ``sitl-plant serve`` needs no scenario code (and
loads no controller) unless it is given a scenario."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sitl_plant.physics.plant import Plant


@dataclass(frozen=True)
class Event:
    """Something that happens to the plant at ``t_s``: ``kind`` is payload, wind or motor."""

    t_s: float
    kind: str
    payload_mass_kg: float = 0.0
    payload_inertia_kg_m2: np.ndarray = field(default_factory=lambda: np.zeros(3))
    payload_offset_frd_m: np.ndarray = field(default_factory=lambda: np.zeros(3))
    wind_velocity_ned_m_s: np.ndarray | None = None
    wind_force_ned_n: np.ndarray | None = None
    motor_index: int = 0  # 0-based, in the airframe's rotor order
    motor_efficiency: float = 1.0
    ramp_s: float = 0.0  # the efficiency reached linearly over this long (0: at once)


def apply_event(plant: Plant, event: Event) -> None:
    """Make ``event`` happen to the plant now."""
    if event.kind == "payload":
        plant.attach_payload(event.payload_mass_kg, event.payload_inertia_kg_m2,
                             event.payload_offset_frd_m)
    elif event.kind == "wind":
        plant.set_wind(event.wind_velocity_ned_m_s, event.wind_force_ned_n)
    else:
        plant.set_motor_efficiency(event.motor_index, event.motor_efficiency, event.ramp_s)
