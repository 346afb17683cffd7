"""The daemon's configuration file (TOML or YAML), validated at start into a :class:`FlightConfig`.

Keys (all but ``airframe`` optional; every error names the key and the expected value):

    airframe          shipped name, airframe file, or a mapping (the belief's starting point)
    mode              rate (default: SET_ATTITUDE_TARGET) | torque (SET_ACTUATOR_CONTROL_TARGET)
    controller        type (icl default; geometric, adaptive, mrac, backstepping), belief
                      overrides (mass, inertia, ...), gains, adaptation, history, bounds
    attitude_gains    rate mode: rad/s per rad, [roll, pitch, yaw] (PX4's 6.5, 6.5, 2.8)
    thrust_curve      max_thrust_n (default: the belief's rotors at full speed), expo (0),
                      voltage_compensation (true: scale with the pack's voltage,
                      companion.daemon.battery), reference_voltage_v (the pack voltage the
                      curve holds at; default from the autopilot's BAT1_* parameters)
    limits            thrust_min, thrust_max (normalised), max_tilt_deg, max_rate_deg_s [3]
    geofence          type box (low, high: NED m) | cylinder (center, radius_m, max_altitude_m)
    failsafe          stale_s (0.1), grace_s (0.5), link_timeout_s (3), on_stop hold|land,
                      divergence_error_m (2), divergence_s (1)
    motor_output_range  [stopped, full] as the autopilot reports its motor outputs (default:
                      PX4 profile 0..1 as the SITL plant, ArduPilot 1000..2000 µs PWM)
    takeoff_altitude_m, estimate_rate_hz (10), on_complete land|hold (land)
    trajectory        a trajectory mapping (scenario syntax), with duration_s: flown on start
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from companion.estimation.velocity_observer import VelocitySourceConfig, velocity_source_from_config
from companion.airframes import load_airframe, with_fields
from companion.config import ConfigError, Section, load_config
from companion.control import CONTROLLER_TYPES, build_controller
from companion.control.base import Controller
from companion.control.rate_mode import DEFAULT_ATTITUDE_GAINS, ThrustCurve
from companion.daemon.safety import DivergenceMonitor, Geofence, SetpointLimits
from companion.trajectory import Trajectory, trajectory_from_config
from companion.types import Airframe

RATE_MODE_CONTROLLERS = ("icl", "adaptive", "geometric")  # they give R_d and Ω_d


@dataclass(frozen=True)
class Failsafe:
    stale_s: float = 0.1
    grace_s: float = 0.5
    link_timeout_s: float = 3.0
    on_stop: str = "hold"
    divergence_error_m: float = 2.0
    divergence_s: float = 1.0

    def divergence(self) -> DivergenceMonitor:
        return DivergenceMonitor(self.divergence_error_m, self.divergence_s)


@dataclass
class FlightPlan:
    trajectory: Trajectory
    duration_s: float


@dataclass
class FlightConfig:
    belief: Airframe
    controller_kind: str
    controller_section: dict
    source: str
    mode: str = "rate"
    attitude_gains: np.ndarray = field(default_factory=lambda: np.array(DEFAULT_ATTITUDE_GAINS))
    thrust_curve: ThrustCurve | None = None
    voltage_compensation: bool = True
    reference_voltage_v: float | None = None
    limits: SetpointLimits = field(default_factory=SetpointLimits)
    geofence: Geofence | None = None
    failsafe: Failsafe = field(default_factory=Failsafe)
    takeoff_altitude_m: float = 2.5
    estimate_rate_hz: float = 10.0
    on_complete: str = "land"
    motor_output_range: tuple[float, float] | None = None
    # Fly the state predicted over the link's measured delay (companion.daemon.latency);
    # it acts only on a link with a delay beyond its least, in real time.
    predict_delay: bool = False
    # Where the controller's velocity comes from: LOCAL_POSITION_NED's (reported), or an
    # estimate from its positions (motion capture without velocity, a poor velocity estimate).
    velocity_source: VelocitySourceConfig = field(default_factory=VelocitySourceConfig)
    plan: FlightPlan | None = None

    def new_controller(self) -> Controller:
        """A fresh controller from the configuration (its section is read again)."""
        controller = build_controller(self.controller_kind, self.belief,
                                      Section(self.controller_section, self.source,
                                              "controller"))
        controller.moment_applied = self.mode == "torque"
        return controller


def plan_from_section(section: Section, duration_s: float | None = None) -> FlightPlan:
    """A trajectory mapping plus its ``duration_s`` (required unless the path has an end or
    ``duration_s`` is given, as by ``--duration``, which wins)."""
    duration_key = "duration_s"
    data = dict(section.data)
    duration = data.pop(duration_key, None)
    trajectory = trajectory_from_config(Section(data, section.source, section.path))
    if duration_s is not None:
        return FlightPlan(trajectory, duration_s)
    if duration is None:
        duration = getattr(trajectory, "duration_s", None)
        if duration is None:
            raise section.error(duration_key, "missing: a periodic trajectory needs duration_s")
    duration = section.check_number(duration_key, duration, min=0.0, min_exclusive=True)
    return FlightPlan(trajectory, duration)


def _geofence(section: Section) -> Geofence:
    kind = section.str("type", choices=("box", "cylinder"))
    if kind == "box":
        low, high = section.vector("low", 3), section.vector("high", 3)
        if np.any(low >= high):
            raise section.error("high", "expected high > low on every axis")
        fence = Geofence("box", low=low, high=high)
    else:
        fence = Geofence("cylinder", center=section.vector("center", 3),
                         radius_m=section.float("radius_m", min=0.0, min_exclusive=True),
                         max_altitude_m=section.float("max_altitude_m", min=0.0,
                                                      min_exclusive=True))
    section.done()
    return fence


def load_flight_config(path: str | Path, trajectory_path: str | Path | None = None,
                       duration_s: float | None = None) -> FlightConfig:
    """The configuration file at ``path``; ``--trajectory`` / ``--duration`` override its plan."""
    path = Path(path)
    return flight_config_from_mapping(load_config(path), str(path), path.parent,
                                      trajectory_path, duration_s)


def _thrust_curve(tc: Section, belief: Airframe, cfg: FlightConfig) -> None:
    """``thrust_curve``: the rate-mode thrust curve and the voltage compensation."""
    try:
        cfg.thrust_curve = ThrustCurve(tc.float("max_thrust_n", belief.thrust_max_n, min=0.0,
                                                min_exclusive=True),
                                       tc.float("expo", 0.0, min=0.0, max=1.0))
    except ValueError as exc:
        raise tc.error(None, str(exc)) from None
    cfg.voltage_compensation = tc.bool("voltage_compensation", True)
    cfg.reference_voltage_v = tc.float("reference_voltage_v", None, min=0.0, min_exclusive=True)
    tc.done()


def _limits(lim: Section) -> SetpointLimits:
    """``limits``: the setpoints' thrust range, tilt and rates."""
    d = SetpointLimits()
    thrust_min = lim.float("thrust_min", d.thrust_min, min=0.0, max=1.0)
    thrust_max = lim.float("thrust_max", d.thrust_max, min=0.0, max=1.0)
    if not thrust_min < thrust_max:
        raise lim.error("thrust_max", f"expected thrust_max > thrust_min ({thrust_min:g})")
    limits = SetpointLimits(
        thrust_min, thrust_max,
        math.radians(lim.float("max_tilt_deg", math.degrees(d.max_tilt_rad), min=1.0, max=89.0)),
        np.radians(lim.vector("max_rate_deg_s", 3, np.degrees(d.max_rate_frd_rad_s),
                              scalar_ok=True, min=0.0, min_exclusive=True)))
    lim.done()
    return limits


def _failsafe(fs: Section) -> Failsafe:
    """``failsafe``: stale states, the link, what a stop does, the divergence check."""
    f = Failsafe()
    failsafe = Failsafe(
        fs.float("stale_s", f.stale_s, min=0.004, max=5.0),
        fs.float("grace_s", f.grace_s, min=0.0, max=10.0),
        fs.float("link_timeout_s", f.link_timeout_s, min=0.5, max=60.0),
        fs.str("on_stop", f.on_stop, choices=("hold", "land")),
        fs.float("divergence_error_m", f.divergence_error_m, min=0.0, min_exclusive=True),
        fs.float("divergence_s", f.divergence_s, min=0.0, min_exclusive=True))
    fs.done()
    return failsafe


def _plan(root: Section, trajectory_path: str | Path | None,
          duration_s: float | None) -> FlightPlan | None:
    """The plan to fly: ``--trajectory`` (a file) over the configuration's ``trajectory``,
    with ``duration_s`` (``--duration``, or the top-level key); None without either."""
    plan = None
    if root.has("trajectory"):
        traj = root.section("trajectory")
        data = dict(traj.data)
        if root.has("duration_s"):  # the top-level spelling of the foundation's scenarios
            data["duration_s"] = root.raw("duration_s")
        if trajectory_path is None:
            plan = plan_from_section(Section(data, traj.source, traj.path), duration_s)
    elif root.has("duration_s"):
        raise root.error("duration_s", "given without a trajectory")
    if trajectory_path is not None:
        tpath = Path(trajectory_path)
        plan = plan_from_section(Section(load_config(tpath), str(tpath)), duration_s)
    elif duration_s is not None and plan is None:
        raise ConfigError("--duration: no trajectory to fly (give --trajectory or a "
                          "trajectory in the config)")
    return plan


def flight_config_from_mapping(data, source: str, base_dir: Path | None = None,
                               trajectory_path: str | Path | None = None,
                               duration_s: float | None = None) -> FlightConfig:
    root = Section(data, source)
    ctl = root.section("controller")
    kind = ctl.str("type", "icl", choices=tuple(CONTROLLER_TYPES))
    belief = with_fields(root.raw("airframe"), ctl.raw("belief", {}) or {}, source,
                         "controller.belief", base_dir)
    if np.any(load_airframe(root.raw("airframe"), source, "airframe",
                            base_dir).rotor_effectiveness != 1.0):
        raise root.error("airframe", "rotor_effectiveness: the controllers allocate for rotors "
                                     "at full effectiveness; the key is the simulated vehicle's")
    controller_data = {k: v for k, v in ctl.data.items() if k not in ("belief", "type")}
    cfg = FlightConfig(belief, kind, controller_data, source)
    cfg.mode = root.str("mode", "rate", choices=("rate", "attitude", "torque"))
    cfg.velocity_source = velocity_source_from_config(root.section("velocity_source"))
    if cfg.mode != "torque" and kind not in RATE_MODE_CONTROLLERS:
        raise root.error("mode", f"{cfg.mode} mode flies {', '.join(RATE_MODE_CONTROLLERS)}; "
                                 f"controller {kind!r} needs mode: torque (its adaptive laws act "
                                 f"on the moment it commands)")
    cfg.attitude_gains = root.vector("attitude_gains", 3, list(DEFAULT_ATTITUDE_GAINS),
                                     min=0.0, min_exclusive=True)
    _thrust_curve(root.section("thrust_curve"), belief, cfg)
    cfg.limits = _limits(root.section("limits"))
    if root.has("geofence"):
        cfg.geofence = _geofence(root.section("geofence"))
    cfg.failsafe = _failsafe(root.section("failsafe"))
    cfg.takeoff_altitude_m = root.float("takeoff_altitude_m", 2.5, min=0.5, max=100.0)
    cfg.estimate_rate_hz = root.float("estimate_rate_hz", 10.0, min=0.1, max=50.0)
    cfg.on_complete = root.str("on_complete", "land", choices=("land", "hold"))
    cfg.predict_delay = root.bool("predict_delay", False)
    if root.has("motor_output_range"):
        lo, hi = root.vector("motor_output_range", 2)
        if not lo < hi:
            raise root.error("motor_output_range", f"expected [stopped, full] with stopped < "
                                                   f"full, got [{lo:g}, {hi:g}]")
        cfg.motor_output_range = (float(lo), float(hi))
    cfg.plan = _plan(root, trajectory_path, duration_s)
    # Check the controller section now (unknown keys, bad gains), not at the first start.
    cfg.new_controller()
    root.done()
    return cfg
