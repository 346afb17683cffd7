"""Scenario files: what to fly, on which airframe, with which controller, sensors and events.

A scenario is YAML (see ``examples/figure8.yaml`` and docs/sitl-plant.md's table of keys). It
is read and validated once, into a :class:`Scenario`; every problem is a one-line
:class:`~companion.config.ConfigError` naming the file and the key.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from companion.airframes import load_airframe, with_fields
from companion.config import Section, load_mapping, load_yaml
from companion.control import CONTROLLER_TYPES
from companion.estimation.velocity_observer import VelocitySourceConfig, velocity_source_from_config
from companion.geometry import quat_from_euler
from companion.trajectory import Trajectory, trajectory_from_config
from companion.types import Airframe
from sitl_plant.physics.events import Event
from sitl_plant.physics.sensors import SensorConfig
from sitl_plant.physics.wind import W20_KNOTS, w20_from_config


@dataclass(frozen=True)
class Turbulence:
    w20_m_s: float
    altitude_m: float


@dataclass(frozen=True)
class Initial:
    p_ned_m: np.ndarray
    v_ned_m_s: np.ndarray
    q_ned_frd: np.ndarray
    on_ground: bool


@dataclass(frozen=True)
class Scenario:
    source: str
    airframe: Airframe
    belief: Airframe
    controller_type: str
    controller: Section
    trajectory: Trajectory
    sensors: SensorConfig
    velocity_source: VelocitySourceConfig
    wind_velocity_ned_m_s: np.ndarray
    wind_force_ned_n: np.ndarray
    turbulence: Turbulence | None
    events: tuple[Event, ...]
    initial: Initial
    duration_s: float
    physics_rate_hz: float
    control_rate_hz: float
    control_delay_s: float
    seed: int
    metrics_from_s: float

    @property
    def physics_steps_per_control(self) -> int:
        return int(round(self.physics_rate_hz / self.control_rate_hz))


# With ``lengths_in_arms: true`` these trajectory keys are in arm lengths of the airframe (and
# the payloads' offsets too): one mission file then flies the same pattern, relative to its
# size, on a 30 g and a 25 kg vehicle.
ARM_LENGTH_KEYS = ("points", "center", "size", "radius", "position", "climb_m_s")


def _in_metres(raw: Any, arm_m: float) -> Any:
    """A trajectory mapping's lengths (:data:`ARM_LENGTH_KEYS`) from arm lengths to metres;
    anything not numeric is left for the trajectory's own checks to report."""
    if not isinstance(raw, dict):
        return raw

    def scaled(value: Any) -> Any:
        if isinstance(value, bool):
            return value
        if isinstance(value, (int, float)):
            return value * arm_m
        if isinstance(value, list):
            return [scaled(v) for v in value]
        return value

    return {k: scaled(v) if k in ARM_LENGTH_KEYS else v for k, v in raw.items()}


def _payload(body: Section, t: float, truth: Airframe, arm_m: float | None) -> Event:
    """A payload event: ``mass`` (kg) or ``mass_fraction`` (of the airframe's mass);
    ``offset`` in metres, or in arm lengths under ``lengths_in_arms``."""
    if body.has("mass") and body.has("mass_fraction"):
        raise body.error("mass_fraction", "expected mass or mass_fraction, not both")
    mass = (body.float("mass_fraction", min=0.0) * truth.mass_kg if body.has("mass_fraction")
            else body.float("mass", 0.0))
    offset = body.vector("offset", 3, [0.0, 0.0, 0.0])
    return Event(t, "payload", payload_mass_kg=mass,
                 payload_inertia_kg_m2=body.vector("inertia", 3, [0.0, 0.0, 0.0]),
                 payload_offset_frd_m=offset * (arm_m or 1.0))


def _events(section: Section, raw: list, truth: Airframe, duration_s: float,
            arm_m: float | None) -> tuple[Event, ...]:
    rotor_count = truth.rotor_count
    events = []
    for i, item in enumerate(raw):
        ev = Section(item, section.source, f"events[{i}]")
        t = ev.float("t", min=0.0)
        kinds = [k for k in ("payload", "wind", "motor", "rotor") if ev.has(k)]
        if len(kinds) != 1:
            raise ev.error(None, "expected exactly one of payload, wind, motor, rotor")
        kind = kinds[0]
        body = ev.section(kind)
        if kind == "payload":
            event = _payload(body, t, truth, arm_m)
        elif kind == "wind":
            velocity = body.vector("velocity_m_s", 3, None)
            force = body.vector("force_n", 3, None)
            if velocity is None and force is None:
                raise body.error(None, "expected velocity_m_s and/or force_n")
            event = Event(t, kind, wind_velocity_ned_m_s=velocity, wind_force_ned_n=force)
        elif kind == "rotor":  # PX4's 1-based motor numbering, as the airframe files use
            event = Event(t, "motor", motor_index=body.int("index", min=1, max=rotor_count) - 1,
                          motor_efficiency=body.float("effectiveness", min=0.0, max=1.0),
                          ramp_s=body.float("ramp_s", 0.0, min=0.0))
        else:  # motor: the 0-based index of earlier scenario files
            event = Event(t, kind, motor_index=body.int("index", min=0, max=rotor_count - 1),
                          motor_efficiency=body.float("efficiency", min=0.0, max=1.0))
        body.done()
        ev.done()
        if t > duration_s:
            raise ev.error("t", f"event at {t:g} s is after the end of the run ({duration_s:g} s)")
        events.append(event)
    return tuple(sorted(events, key=lambda e: e.t_s))


def _sensors(section: Section) -> SensorConfig:
    std = section.nonnegative
    cfg = SensorConfig(
        gyro_noise_std=std("gyro_noise_std"), gyro_bias_walk=std("gyro_bias_walk"),
        accel_noise_std=std("accel_noise_std"), accel_bias_walk=std("accel_bias_walk"),
        attitude_noise_std=math.radians(std("attitude_noise_std_deg")),
        position_noise_std=std("position_noise_std"), velocity_noise_std=std("velocity_noise_std"),
        latency_s=std("latency_s"),
        accelerometer=section.bool("accelerometer", False) or section.has("accel_noise_std")
        or section.has("accel_bias_walk"),
        imu_rate_hz=section.float("imu_rate_hz", None, min=0.0, min_exclusive=True),
        position_rate_hz=section.float("position_rate_hz", None, min=0.0, min_exclusive=True),
        motor_outputs=section.bool("motor_outputs", True),
        velocity=section.bool("velocity", True))
    section.done()
    return cfg


def _initial(section: Section, trajectory: Trajectory) -> Initial:
    start = trajectory.start()
    position = section.vector("position", 3, start.p_ned_m)
    velocity = section.vector("velocity", 3, [0.0, 0.0, 0.0])
    on_ground = section.bool("on_ground", False)
    default_att = [0.0, 0.0, math.degrees(start.yaw_rad)]
    roll, pitch, yaw = np.radians(section.vector("attitude_deg", 3, default_att))
    section.done()
    if on_ground:
        position = position.copy()
        position[2] = 0.0
        velocity = np.zeros(3)
    elif position[2] > 0.0:
        raise section.error("position", f"z = {position[2]:g} m is below the ground (NED: z <= 0)")
    return Initial(position, velocity, quat_from_euler(roll, pitch, yaw), on_ground)


def _turbulence(section: Section, trajectory: Trajectory) -> Turbulence | None:
    if not section.has("turbulence"):
        return None
    raw = section.raw("turbulence")
    altitude = -float(trajectory.start().p_ned_m[2])
    if isinstance(raw, str):
        if raw not in W20_KNOTS:
            raise section.error("turbulence", f"expected one of {', '.join(W20_KNOTS)} or a "
                                              f"mapping {{w20_m_s, altitude_m}}, got {raw!r}")
        return Turbulence(w20_from_config(raw), max(altitude, 1.0))
    sub = section.section("turbulence")
    w20 = sub.float("w20_m_s", min=0.0)
    altitude = sub.float("altitude_m", max(altitude, 1.0), min=0.0, min_exclusive=True)
    sub.done()
    return Turbulence(w20, altitude)


def scenario_from_mapping(doc: Any, source: str, base_dir: Path | None = None) -> Scenario:
    root = Section(doc, source)
    airframe_spec = root.raw("airframe")
    truth = load_airframe(airframe_spec, source, "airframe", base_dir)

    ctl = root.section("controller")
    ctl_type = ctl.str("type", choices=tuple(CONTROLLER_TYPES))
    belief_fields = ctl.raw("belief", {}) or {}
    if not isinstance(belief_fields, dict):
        raise ctl.error("belief", "expected a mapping of airframe fields")
    belief = with_fields(airframe_spec, belief_fields, source, "controller.belief", base_dir)

    arm_m = truth.arm_length_m if root.bool("lengths_in_arms", False) else None
    trajectory = trajectory_from_config(
        Section(_in_metres(root.raw("trajectory"), arm_m), source, "trajectory") if arm_m
        else root.section("trajectory"))
    duration = root.float("duration_s", min=0.0, min_exclusive=True)
    physics_rate = root.float("physics_rate_hz", 1000.0, min=1.0)
    control_rate = root.float("control_rate_hz", 250.0, min=1.0)
    ratio = physics_rate / control_rate
    if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
        raise root.error("control_rate_hz", f"physics_rate_hz ({physics_rate:g}) must be a whole "
                                            f"multiple of control_rate_hz ({control_rate:g})")
    wind = root.section("wind")
    wind_velocity = wind.vector("velocity_m_s", 3, [0.0, 0.0, 0.0])
    wind_force = wind.vector("force_n", 3, [0.0, 0.0, 0.0])
    turbulence = _turbulence(wind, trajectory)
    wind.done()

    sensors = _sensors(root.section("sensors"))
    velocity_source = velocity_source_from_config(root.section("velocity_source"))
    if not sensors.velocity and velocity_source.kind == "reported":
        raise root.error("velocity_source", "sensors.velocity is false (positions only): set "
                                            "velocity_source.type to observer or finite_difference")
    scenario = Scenario(
        source=source, airframe=truth, belief=belief, controller_type=ctl_type, controller=ctl,
        trajectory=trajectory, sensors=sensors, velocity_source=velocity_source,
        wind_velocity_ned_m_s=wind_velocity, wind_force_ned_n=wind_force, turbulence=turbulence,
        events=_events(root, root.list("events", []) or [], truth, duration, arm_m),
        initial=_initial(root.section("initial"), trajectory), duration_s=duration,
        physics_rate_hz=physics_rate, control_rate_hz=control_rate,
        control_delay_s=root.float("control_delay_s", 0.0, min=0.0),
        seed=root.int("seed", 0, min=0),
        metrics_from_s=root.float("metrics_from_s", 0.0, min=0.0))
    root.done()
    if scenario.metrics_from_s >= duration:
        raise root.error("metrics_from_s", f"must be before the end of the run ({duration:g} s)")
    return scenario


def load_scenario(path: str | Path) -> Scenario:
    doc, folder = load_mapping(path, "a scenario", load_yaml)
    return scenario_from_mapping(doc, str(path), folder)
