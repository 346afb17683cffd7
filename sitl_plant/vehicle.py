"""The simulated vehicle behind the MAVLink endpoint: plant physics, sensors, firmware, battery.

:class:`SimulatedVehicle` advances one control period per :meth:`tick` on its own clock; the
firmware sees the sensed state, the plant integrates the firmware's motor outputs. The
scenario's events (payload, wind, motor) fire on the simulation clock.
"""

from __future__ import annotations

import collections
from dataclasses import dataclass

import numpy as np

from companion.types import Airframe, VehicleState
from sitl_plant.firmware.autopilot import PX4_SITL_HOME, Autopilot
from sitl_plant.harness.scenario import apply_event
from sitl_plant.firmware.params import Parameters
from sitl_plant.physics.plant import Plant
from sitl_plant.physics.sensors import SensorConfig, Sensors



@dataclass
class Battery:
    """A LiPo pack: voltage falls linearly with charge; current from rotor power."""

    cells: int
    capacity_mah: float
    consumed_mah: float = 0.0
    current_a: float = 0.0

    @property
    def remaining(self) -> float:
        return max(0.0, 1.0 - self.consumed_mah / self.capacity_mah)

    @property
    def voltage_v(self) -> float:
        return self.cells * (3.5 + 0.7 * self.remaining)

    def draw(self, rotor_thrusts_n: np.ndarray, dt_s: float) -> None:
        # Ideal rotor power grows as T^1.5; 50 W per rotor at 5 N is typical of 10-inch props.
        power_w = float(np.sum(10.0 * np.maximum(rotor_thrusts_n, 0.0) ** 1.5)) + 5.0
        self.current_a = power_w / self.voltage_v
        self.consumed_mah += self.current_a * dt_s / 3.6


class SimulatedVehicle:
    def __init__(self, airframe: Airframe, control_rate_hz: float = 250.0,
                 physics_rate_hz: float = 1000.0, params: Parameters | None = None,
                 sensors: SensorConfig | None = None, seed: int = 0, events=(),
                 home_geodetic=PX4_SITL_HOME, firmware: type[Autopilot] = Autopilot) -> None:
        self.plant = Plant(airframe, physics_rate_hz)
        self.plant.reset([0.0, 0.0, 0.0], np.zeros(3), [1.0, 0.0, 0.0, 0.0], np.zeros(3),
                         on_ground=True)
        self.autopilot = firmware(airframe, params)
        self.dt_s = 1.0 / control_rate_hz
        self.steps = int(round(physics_rate_hz / control_rate_hz))
        self.sensors = Sensors(sensors or SensorConfig(), np.random.default_rng(seed), self.dt_s)
        self.battery = Battery(int(self.autopilot.params["BAT1_N_CELLS"]),
                               self.autopilot.params["BAT1_CAPACITY"])
        self.events = collections.deque(sorted(events, key=lambda e: e.t_s))
        self.home_geodetic = home_geodetic
        self.autopilot.geodetic_origin = home_geodetic  # mission items are global
        self.t_s = 0.0
        self.specific_force_frd_m_s2 = np.array([0.0, 0.0, -9.80665])
        # When the firmware computed its current motor outputs (they hold from then to the
        # next tick): the outputs message's time_usec, as PX4 stamps actuator_outputs.
        self.outputs_time_usec = 0
        self.state: VehicleState = self._sense()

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
        u = self.autopilot.step(self.t_s, s.p_ned_m, s.v_ned_m_s, s.q_ned_frd,
                                s.omega_frd_rad_s, self.plant.landed)
        self.specific_force_frd_m_s2 = self.plant.specific_force_frd_m_s2(u)
        self.plant.step(u, self.steps)
        self.battery.draw(self.plant.rotor_thrusts_n(), self.dt_s)
        self.t_s += self.dt_s
        self.state = self._sense()
