"""The simulated vehicle behind the MAVLink endpoint: plant physics, sensors, firmware, battery.

:class:`SimulatedVehicle` advances one control period per :meth:`tick` on its own clock; the
firmware sees the sensed state, the plant integrates the firmware's motor outputs. The
scenario's events (payload, wind, motor) fire on the simulation clock. The pack
(:mod:`sitl_plant.physics.battery`, sized by ``BAT1_N_CELLS`` and ``BAT1_CAPACITY``, whose
defaults fit the airframe) supplies the rotors' power; its voltage sets their speed per
command, so a draining pack gives less thrust for the same outputs, as on a real vehicle.
"""

from __future__ import annotations

import collections

import numpy as np


from companion.types import Airframe, VehicleState
from sitl_plant.firmware.core import PX4_SITL_HOME, FirmwareCore
from sitl_plant.firmware.px4 import PX4
from sitl_plant.physics.events import apply_event
from sitl_plant.firmware.params import Parameters
from sitl_plant.physics.battery import LipoPack, rotor_power_w
from sitl_plant.physics.plant import Plant
from sitl_plant.physics.sensors import SensorConfig, Sensors



class SimulatedVehicle:
    def __init__(self, airframe: Airframe, control_rate_hz: float = 250.0,
                 physics_rate_hz: float = 1000.0, params: Parameters | None = None,
                 sensors: SensorConfig | None = None, seed: int = 0, events=(),
                 home_geodetic=PX4_SITL_HOME, firmware: type[FirmwareCore] = PX4) -> None:
        self.plant = Plant(airframe, physics_rate_hz)
        self.plant.reset([0.0, 0.0, 0.0], np.zeros(3), [1.0, 0.0, 0.0, 0.0], np.zeros(3),
                         on_ground=True)
        self.autopilot = firmware(airframe, params)
        self.dt_s = 1.0 / control_rate_hz
        self.steps = int(round(physics_rate_hz / control_rate_hz))
        self.sensors = Sensors(sensors or SensorConfig(), np.random.default_rng(seed), self.dt_s)
        self.battery = self._pack()
        self.events = collections.deque(sorted(events, key=lambda e: e.t_s))
        self.home_geodetic = home_geodetic
        self.autopilot.geodetic_origin = home_geodetic  # mission items are global
        self._arm_length_m = airframe.arm_length_m
        self.t_s = 0.0
        self.specific_force_frd_m_s2 = np.array([0.0, 0.0, -9.80665])
        # When the firmware computed its current motor outputs (they hold from then to the
        # next tick): the outputs message's time_usec, as PX4 stamps actuator_outputs.
        self.outputs_time_usec = 0
        self.state: VehicleState = self._sense()

    def _pack(self, remaining: float = 1.0) -> LipoPack:
        """The pack the parameters describe, at ``remaining`` charge (a parameter change
        resizes it, as swapping packs would; the charge fraction carries over)."""
        p = self.autopilot.params
        self._pack_revision = p.revision
        cells, capacity = int(p["BAT1_N_CELLS"]), p["BAT1_CAPACITY"]
        r_pack = p["BAT1_R_INTERNAL"]
        pack = LipoPack(cells, capacity, r_cell_ohm=r_pack / cells if r_pack >= 0.0 else None)
        pack.consumed_mah = (1.0 - remaining) * capacity
        return pack

    # Rounded, not truncated: t_s is a sum of float periods (0.012 is 0.011999...), and a
    # truncated stamp would put a message a millisecond before the state it describes.
    @property
    def time_boot_ms(self) -> int:
        return int(round(self.t_s * 1000)) & 0xFFFFFFFF

    @property
    def time_usec(self) -> int:
        return int(round(self.t_s * 1e6))

    def _sense(self) -> VehicleState:
        p = self.plant
        return self.sensors.measure(self.t_s, p.p_ned_m, p.v_ned_m_s, p.q_ned_frd,
                                    p.omega_frd_rad_s, self.specific_force_frd_m_s2, p.landed)

    def tick(self) -> None:
        """One control period: events, firmware on the sensed state, physics."""
        while self.events and self.events[0].t_s <= self.t_s + 1e-9:
            apply_event(self.plant, self.events.popleft())
        s = self.state
        self.outputs_time_usec = self.time_usec
        ap = self.autopilot
        ap.battery_cell_v = self.battery.voltage_v / self.battery.cells
        ap.battery_remaining = self.battery.remaining
        u = self.autopilot.step(self.t_s, s.p_ned_m, s.v_ned_m_s, s.q_ned_frd,
                                s.omega_frd_rad_s, self.plant.landed)
        self.specific_force_frd_m_s2 = self.plant.specific_force_frd_m_s2(u)
        self.plant.step(u, self.steps)
        if self.autopilot.params.revision != self._pack_revision:
            self.battery = self._pack(self.battery.remaining)
        self.battery.draw(rotor_power_w(self.plant.rotor_thrusts_n(), self._arm_length_m),
                          self.dt_s)
        self.plant.set_supply_ratio(self.battery.supply_ratio)
        self.t_s += self.dt_s
        self.state = self._sense()
