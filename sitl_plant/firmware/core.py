"""The personality-neutral core of the emulated autopilot: what every multirotor firmware does.

:class:`FirmwareCore` holds the vehicle's firmware state (armed, mode name, landed state, the
last external setpoint, the hold point, home, the mission and what an auto mode flies) and the
machinery every personality shares:

- ``step``: sensed state → normalised motor outputs (supervision, land detection, idle on the
  ground, the personality's controls, battery scaling, the mixer);
- arming mechanics (only on the ground unless forced; home is where the vehicle arms);
- the landed-state machine (ground contact, take-off, landing) and the disarm after touchdown;
- the control cascade below the mode logic (:mod:`sitl_plant.firmware.control`): heading
  smoothing, position loop, attitude and rate loops;
- the mission runner's plumbing (:mod:`sitl_plant.firmware.mission`): loading, the current
  item, flying a mission, a return to launch or a go-to, reporting items reached.

A personality (:mod:`sitl_plant.firmware.px4`, :mod:`sitl_plant.firmware.ardupilot`) is a
peer subclass that supplies what a MAVLink client sees differ: its identity (the class
attributes below), its mode table (``custom_mode``, ``base_mode``, ``set_mode``), its
setpoint rules (``attitude_target``, ``offboard_available``), its commands (``takeoff``,
``takeoff_command``, ``reposition``, ``condition_yaw``, ``guided_request``), its
failsafes (``_supervise``), when it spins up and lands (``_leaving_ground``, ``_taking_off``,
``_landing``, ``_touchdown_disarm_s``) and the controls of its modes (``_controls``). A third
personality subclasses this class and fills in the same list; nothing here names a mode.

All times are simulation time, passed in by the caller; the class reads no clock. Command
results use MAVLink's MAV_RESULT values.
"""

from __future__ import annotations

import functools
import math
from abc import ABC, abstractmethod
from collections import deque
from dataclasses import dataclass

import numpy as np

from companion.allocation import Mixer, torque_authority
from companion.geometry import euler_from_quat
from companion.mavlink import mavlink
from companion.types import GRAVITY_M_S2, Airframe
from sitl_plant.firmware.control import (HeadingSmoothing, PositionController, RateController,
                                         attitude_rate_setpoint)
from sitl_plant.firmware.mission import NAV_RTL, MissionItem, MissionRunner, RouteHeading
from sitl_plant.firmware.params import SPECS, ParamSpec, Parameters
from sitl_plant.physics.battery import default_pack

ACCEPTED, TEMPORARILY_REJECTED, DENIED, UNSUPPORTED, FAILED = 0, 1, 2, 3, 4
LANDED_ON_GROUND, LANDED_IN_AIR, LANDED_TAKEOFF, LANDED_LANDING = 1, 2, 3, 4
PX4_SITL_HOME = (47.397742, 8.545594, 488.0)  # PX4 SITL's default home (lat, lon, alt AMSL)
TAKEOFF_REACHED_M = 0.1  # a take-off ends this close to its altitude
IDLE = 0.0
# The reference quad's rate gains where they differ from PX4's defaults (an airframe file's
# ``param set-default``). Yaw: its authority / inertia is 12 s^-2 per unit torque, a
# thirteenth of roll's, and PX4's MC_YAWRATE_P 0.2 / I 0.1 make a 2.4 rad/s loop whose
# integrator zero (I/P = 0.5 rad/s) sits below both closed-loop poles: a 45 deg/s step
# overshoots to 50.6 deg/s and takes 4 s to come back within 2 %. P 0.8 puts the loop at
# 9.6 rad/s (a quarter of the 25 ms motors' bandwidth, so the motor lag costs 14 deg of
# phase); I 0.08 keeps PX4's integrator for trims but at 0.1 rad/s, where its slow tail
# after a step is (I/P) / bandwidth, about 1 %.
REFERENCE_RATE_GAINS = {"MC_YAWRATE_P": 0.8, "MC_YAWRATE_I": 0.08}


@functools.lru_cache(maxsize=1)
def _generic_rate_bandwidth() -> np.ndarray:
    """Torque authority / inertia per axis (1/s² per unit normalised torque) of the quad
    PX4's default rate gains are tuned for."""
    from companion.airframes import load_airframe

    generic = load_airframe("generic-quad-x")
    return torque_authority(generic) / generic.inertia_diagonal


@dataclass
class Setpoint:
    kind: str  # "rates", "attitude", "local", "actuators"
    t_s: float
    rates: np.ndarray | None = None  # rad/s FRD, NaN = hold
    q: np.ndarray | None = None
    thrust: float = 0.0  # normalised 0..1
    position: np.ndarray | None = None
    velocity: np.ndarray | None = None
    acceleration: np.ndarray | None = None
    yaw: float | None = None
    yaw_rate: float | None = None
    controls: np.ndarray | None = None  # roll, pitch, yaw (−1..1), thrust (0..1)


class FirmwareCore(ABC):
    """One vehicle's firmware without a personality; see the module docstring for what a
    personality subclass supplies (the abstract methods: a subclass that leaves one out
    cannot be built, and the error names it)."""

    # -- a personality's identity (its subclass sets every one) ---------------------------
    personality: str  # "px4", "ardupilot": sitl-plant serve --autopilot
    autopilot_id: int  # HEARTBEAT autopilot (MAV_AUTOPILOT)
    version: tuple[int, int, int]  # the release reported in AUTOPILOT_VERSION
    outputs_stream: str  # the motor-output message it streams
    param_specs: dict[str, ParamSpec] = SPECS
    external_mode: str  # where the firmware flies a companion's setpoints
    warm_up_params: tuple[dict[str, float], ...] = ({},)  # settings that change code paths
    initial_mode: str  # the mode at power-up
    mission_mode: str  # flies the uploaded mission
    rtl_mode: str  # returns to launch
    hold_mode: str  # holds position; where a go-to and a finished mission end
    land_mode: str  # lands where the vehicle is
    holds_on_entry: tuple[str, ...] = ()  # modes that hold where they are entered
    first_item = 0  # the first item a mission mode flies
    takes_torque_setpoints = False  # SET_ACTUATOR_CONTROL_TARGET handled

    def __init__(self, airframe: Airframe, params: Parameters | None = None) -> None:
        self.airframe = airframe
        self.params = params or self.default_params(airframe)
        self.mixer = Mixer(airframe)
        self.authority_nm = torque_authority(airframe)
        self.rate_ctl = RateController(self.params)
        self.pos_ctl = PositionController(self.params)
        self.heading = HeadingSmoothing()
        self.armed = False
        self.mode = self.initial_mode
        self.landed_state = LANDED_ON_GROUND
        self.setpoint: Setpoint | None = None
        self.hold_position: np.ndarray | None = None
        self.hold_yaw = 0.0
        self.takeoff_target: np.ndarray | None = None
        self.home_ned_m = np.zeros(3)
        self.statustext: deque[tuple[int, str]] = deque(maxlen=32)
        self.outputs = np.zeros(airframe.rotor_count)
        self._touchdown_t: float | None = None
        self._last_t: float | None = None
        self._p = np.zeros(3)
        self._yaw = 0.0  # heading at the last step (rad), for body-frame setpoints
        # The mission (sitl_plant.firmware.mission): its items, the current one, the runner
        # while a mission mode flies it; the geodetic origin of the local frame (the vehicle's).
        self.mission: list[MissionItem] = []
        self.mission_current = 0
        # What an auto mode flies: the mission, a return to launch or a go-to (reposition),
        # each a MissionRunner; with the mode it belongs to (a change of mode drops it).
        self.runner: MissionRunner | None = None
        self.runner_mode: str | None = None
        self.geodetic_origin = PX4_SITL_HOME  # the vehicle sets its own
        self.reached: deque[int] = deque(maxlen=64)  # MISSION_ITEM_REACHED to send
        self.mission_finished = False  # flown to its end since it was loaded or started
        # The pack as the vehicle measures it (set before each step; None: no battery).
        self.battery_cell_v: float | None = None
        self.battery_remaining: float | None = None

    @staticmethod
    def _hover_fraction(airframe: Airframe) -> float:
        return min(max(airframe.mass_kg * GRAVITY_M_S2 / airframe.thrust_max_n, 0.1), 0.8)

    @classmethod
    def default_params(cls, airframe: Airframe) -> Parameters:
        """The vehicle's tuned parameters: hover thrust, and rate-loop gains that give this
        airframe the rate response the 1 kg X quad (``generic-quad-x``) has with
        :data:`REFERENCE_RATE_GAINS`, as a SITL model ships its own tuning. The rate loop's
        output is a normalised torque, so its bandwidth scales with authority / inertia per
        axis."""
        ratio = _generic_rate_bandwidth() * airframe.inertia_diagonal / torque_authority(airframe)
        cells, capacity_mah = default_pack(airframe)
        values = {"MPC_THR_HOVER": cls._hover_fraction(airframe), "BAT1_N_CELLS": cells,
                  "BAT1_CAPACITY": capacity_mah}
        for axis, scale in zip(("ROLL", "PITCH", "YAW"), ratio):
            gains = {term: REFERENCE_RATE_GAINS.get(f"MC_{axis}RATE_{term}",
                                                    SPECS[f"MC_{axis}RATE_{term}"].default)
                     for term in ("P", "I", "D")}
            # Where a gain would leave its range the whole loop is scaled down with it: a
            # slower loop of the same shape (integrator zero, derivative corner) instead of
            # one with its P capped and its I not.
            for term, gain in gains.items():
                if gain > 0:
                    scale = min(scale, SPECS[f"MC_{axis}RATE_{term}"].maximum / gain)
            for term, gain in gains.items():
                values[f"MC_{axis}RATE_{term}"] = gain * scale
        return Parameters(values, cls.param_specs)

    # -- status ---------------------------------------------------------------------------
    @property
    def heading_rad(self) -> float:
        return self._yaw

    def say(self, severity: int, text: str) -> None:
        """Queue a STATUSTEXT (severity as MAV_SEVERITY: 4 warning, 6 info)."""
        self.statustext.append((severity, text[:50]))

    def _set_mode(self, name: str, t_s: float) -> None:
        if name != self.mode:
            self.mode = name
            self.heading.reset()
            self.say(6, f"Mode: {name}")
        if name != self.runner_mode:
            self.runner = self.runner_mode = None
            self._mission_landing = False
        if name in self.holds_on_entry:
            self.hold_position, self.hold_yaw = self._p.copy(), self._yaw

    @property
    def mission_runner(self) -> MissionRunner | None:
        return self.runner if self.runner_mode == self.mission_mode else None

    def _fly(self, runner: MissionRunner, mode: str, t_s: float) -> None:
        self._set_mode(mode, t_s)
        self.runner, self.runner_mode = runner, mode

    # -- commands -------------------------------------------------------------------------
    def arm(self, t_s: float, arm: bool, force: bool = False) -> int:
        on_ground = self.landed_state == LANDED_ON_GROUND
        if arm == self.armed:
            return ACCEPTED
        if not on_ground and not force:
            self.say(4, "Arming denied: not landed" if arm else "Disarming denied: in air")
            return DENIED
        self.armed = arm
        self.rate_ctl.reset()
        self.pos_ctl.reset()
        if arm:  # the mode is kept; home is where the vehicle arms
            self.home_ned_m = self._p.copy()
            self.hold_position, self.hold_yaw = self._p.copy(), self._yaw
        self.say(6, "Armed" if arm else "Disarmed")
        return ACCEPTED

    def _flying(self, what: str) -> bool:
        if not self.armed or self.landed_state == LANDED_ON_GROUND:
            self.say(4, f"{what} denied: not flying")
            return False
        return True

    def land(self, t_s: float) -> int:
        """Land where the vehicle is (``land_mode``), armed only."""
        if not self.armed:
            return DENIED
        self.hold_position, self.hold_yaw = self._p.copy(), self._yaw
        self._set_mode(self.land_mode, t_s)
        return ACCEPTED

    def _climb_target(self, altitude_m: float) -> None:
        """A take-off from here to ``altitude_m`` above home, keeping the heading."""
        target = self._p.copy()
        target[2] = self.home_ned_m[2] - altitude_m
        self.takeoff_target = target
        self.hold_yaw = self._yaw

    # -- missions -------------------------------------------------------------------------
    def set_mission(self, items: list[MissionItem]) -> None:
        """A completed upload (or a clear) replaces the mission; a mission in flight stops
        and holds (neither firmware flies a mission changed under it)."""
        self.mission, self.mission_current = list(items), 0
        self.mission_finished = False
        if self.mission_runner is not None:
            self._set_mode(self.hold_mode, self._last_t or 0.0)

    def set_mission_current(self, seq: int) -> bool:
        if not 0 <= seq < len(self.mission):
            return False
        self.mission_current = seq
        if self.mission_runner is not None:
            self.runner = self._runner(self.mission, seq)
        return True

    def _runner(self, items: list[MissionItem], start: int = 0) -> MissionRunner:
        return MissionRunner(items, self.params, self.geodetic_origin, self.home_ned_m, start,
                             self.route_heading())

    @abstractmethod
    def route_heading(self) -> RouteHeading:
        """Where an auto mode points the vehicle (the personality's yaw-mode parameter)."""

    def start_mission(self, t_s: float) -> int:
        if not self.mission:
            self.say(4, "Mission rejected: no mission")
            return DENIED
        if not self.armed:
            self.say(4, "Mission denied: disarmed")
            return DENIED
        if self.mission_current >= len(self.mission) or self.mission_current < self.first_item:
            self.mission_current = self.first_item  # a finished mission flies again
        if self.mission_current >= len(self.mission):
            self.say(4, "Mission rejected: no mission items")
            return DENIED
        self.mission_finished = False
        self._fly(self._runner(self.mission, self.mission_current), self.mission_mode, t_s)
        return ACCEPTED

    def return_to_launch(self, t_s: float) -> int:
        """Climb to the return altitude above home (if lower), fly home, land, disarm."""
        if not self._flying("RTL"):
            return DENIED
        self._fly(self._runner([MissionItem(0, mavlink.MAV_FRAME_MISSION, NAV_RTL, 1,
                                            (0.0, 0.0, 0.0, math.nan), 0.0, 0.0, 0.0)]),
                  self.rtl_mode, t_s)
        return ACCEPTED

    def guided_request(self, t_s: float, item: MissionItem) -> bool | None:
        """A MISSION_ITEM with current = 2 outside an upload: whether it was flown, or None if
        this firmware does not take them (ignored, as a stray item)."""
        return None

    @property
    @abstractmethod
    def land_speed_m_s(self) -> float:
        """The final descent speed of a landing (m/s)."""

    # -- external setpoints ---------------------------------------------------------------
    def submit(self, setpoint: Setpoint) -> None:
        """A setpoint arrived (any mode): remembered; the personality's controls decide
        where it is flown."""
        self.setpoint = setpoint

    # -- the loop -------------------------------------------------------------------------
    def step(self, t_s: float, p: np.ndarray, v: np.ndarray, q: np.ndarray,
             omega: np.ndarray, on_ground: bool) -> np.ndarray:
        """Normalised motor outputs for the next control interval."""
        dt = 0.0 if self._last_t is None else t_s - self._last_t
        self._last_t = t_s
        self._p, self._yaw = p.copy(), float(euler_from_quat(q)[2])
        self._supervise(t_s)
        self._update_landed(t_s, v, on_ground)
        if not self.armed:
            self.outputs = np.zeros(self.airframe.rotor_count)
            return self.outputs
        if self.landed_state == LANDED_ON_GROUND and not self._leaving_ground(t_s):
            # Armed on the ground, waiting for a take-off: rotors at idle (a spool-up).
            self.outputs = np.full(self.airframe.rotor_count, IDLE)
            return self.outputs
        controls = self._controls(t_s, dt, p, v, q, omega)
        if self.params["MC_BAT_SCALE_EN"] and self.battery_cell_v:
            # PX4's MC_BAT_SCALE_EN (mc_rate_control, Battery::computeScale): torque and
            # thrust times BAT1_V_CHARGED over the cell voltage, within 1..1.3 (PX4 low-pass
            # filters the voltage first; the plant's pack has no noise to filter).
            scale = min(max(self.params["BAT1_V_CHARGED"] / self.battery_cell_v, 1.0), 1.3)
            controls = np.clip(controls * scale, [-1, -1, -1, 0], 1.0)
        thrust_n = controls[3] * self.airframe.thrust_max_n
        moment = controls[:3] * self.authority_nm
        self.outputs = self.mixer.motor_commands(thrust_n, moment)
        return self.outputs

    _mission_landing = False  # the mission's land or return item descends

    def _update_landed(self, t_s: float, v: np.ndarray, on_ground: bool) -> None:
        if self._taking_off() and self.armed and self.landed_state == LANDED_ON_GROUND:
            self.landed_state = LANDED_TAKEOFF
        if on_ground and self.landed_state != LANDED_TAKEOFF:
            if self.landed_state != LANDED_ON_GROUND:
                self._touchdown_t = t_s
                self.say(6, "Landing detected")
            self.landed_state = LANDED_ON_GROUND
        elif not on_ground:
            if self.landed_state == LANDED_ON_GROUND:
                self.landed_state = LANDED_IN_AIR
            if self.landed_state == LANDED_TAKEOFF and not self._taking_off():
                self.landed_state = LANDED_IN_AIR
            if self._landing():
                self.landed_state = LANDED_LANDING
            elif self.landed_state == LANDED_LANDING:
                self.landed_state = LANDED_IN_AIR
        delay = self._touchdown_disarm_s()
        if (self.armed and self.landed_state == LANDED_ON_GROUND and self._touchdown_t is not None
                and delay >= 0 and t_s - self._touchdown_t >= delay):
            self._touchdown_t = None
            self.arm(t_s, False)

    def _touchdown_disarm_s(self) -> float:
        """How long after a touchdown the vehicle disarms itself (s; negative: never):
        the land detector's COM_DISARM_LAND, a personality may shorten it per mode."""
        return self.params["COM_DISARM_LAND"]

    def _fly_runner(self, t_s, dt, p, v, q, omega) -> np.ndarray:
        """The controls toward the runner's target; at its end, hold (``hold_mode``)."""
        runner = self.runner
        target = runner.step(t_s, p, self.landed_state == LANDED_ON_GROUND)
        if runner is self.mission_runner:
            self.reached.extend(runner.reached)
            self.mission_current = min(runner.current, max(len(self.mission) - 1, 0))
            self.mission_finished = runner.finished
        runner.reached.clear()
        self._mission_landing = target is not None and target.land
        if target is None:  # the end: hold there (or stay landed, to be disarmed)
            self.runner = self.runner_mode = None
            self.hold_position, self.hold_yaw = p.copy(), self._yaw
            self._set_mode(self.hold_mode, t_s)
            return self._controls(t_s, dt, p, v, q, omega)
        if target.yaw is not None:
            self.hold_yaw = target.yaw
        yaw, yaw_rate = self._smooth_heading(self.hold_yaw, dt)
        velocity = target.velocity
        if target.land:
            velocity = np.array([0.0, 0.0, self.land_speed_m_s])
        q_sp, thrust = self.pos_ctl.update(p, v, dt, target.position, velocity, None, yaw)
        return self._toward_heading(q, q_sp, yaw_rate, omega, dt, thrust)

    def _flying_runner(self) -> bool:
        return self.runner is not None and self.mode == self.runner_mode

    def _held_heading(self, p: np.ndarray, dt: float) -> tuple[float, float]:
        """The smoothed heading toward the hold yaw (and its rate); the hold point set here
        if there is none yet."""
        if self.hold_position is None:
            self.hold_position, self.hold_yaw = p.copy(), self._yaw
        return self._smooth_heading(self.hold_yaw, dt)

    def _hold(self, dt, p, v, q, omega) -> np.ndarray:
        """Position hold at the hold point, turning to the hold yaw."""
        yaw, yaw_rate = self._held_heading(p, dt)
        q_sp, thrust = self.pos_ctl.update(p, v, dt, self.hold_position, None, None, yaw)
        return self._toward_heading(q, q_sp, yaw_rate, omega, dt, thrust)

    def _climb(self, dt, p, v, climb_m_s: float, yaw: float) -> tuple[np.ndarray, float]:
        """The attitude and thrust of a take-off's climb toward ``takeoff_target``."""
        target = self.takeoff_target
        return self.pos_ctl.update(p, v, dt, np.array([target[0], target[1], p[2]]),
                                   np.array([0.0, 0.0, -climb_m_s if p[2] > target[2] else 0.0]),
                                   None, yaw)

    def _descend(self, dt, p, v, speed_m_s: float, yaw: float) -> tuple[np.ndarray, float]:
        """The attitude and thrust of a landing's descent above the hold point."""
        hold = self.hold_position
        return self.pos_ctl.update(p, v, dt, np.array([hold[0], hold[1], p[2]]),
                                   np.array([0.0, 0.0, speed_m_s]), None, yaw)

    turn_rate_rad_s: float | None = None  # a commanded turn rate (CONDITION_YAW) in its place

    def _heading_rate_max(self) -> float:
        """How fast a heading target is turned to (rad/s): MPC_YAWRAUTO_MAX, or the commanded
        turn rate."""
        if self.turn_rate_rad_s is not None:
            return self.turn_rate_rad_s
        return math.radians(self.params["MPC_YAWRAUTO_MAX"])

    def _smooth_heading(self, yaw: float, dt: float) -> tuple[float, float]:
        """The heading setpoint on its way to ``yaw`` and its rate, within the turn rate and
        MPC_YAWRAUTO_ACC."""
        return self.heading.update(yaw, self._yaw, dt, self._heading_rate_max(),
                                   math.radians(self.params["MPC_YAWRAUTO_ACC"]))

    def _toward_heading(self, q, q_sp, yaw_rate, omega, dt, thrust) -> np.ndarray:
        """The rate loop toward ``q_sp``, whose heading is a smoothed heading target: its rate
        fed forward, and the yaw rate kept within the turn rate, as PX4 limits the yaw rate of
        its auto modes to MPC_YAWRAUTO_MAX (mc_att_control's auto rate limit)."""
        rate_sp = attitude_rate_setpoint(q, q_sp, self.params, yaw_rate,
                                         self._heading_rate_max())
        return self._rate_loop(rate_sp, omega, dt, thrust)

    def _attitude_loop(self, q, q_sp, omega, dt, thrust, yaw_rate: float = 0.0) -> np.ndarray:
        """The rate loop toward the attitude ``q_sp`` (no turn-rate limit)."""
        return self._rate_loop(attitude_rate_setpoint(q, q_sp, self.params, yaw_rate), omega,
                               dt, thrust)

    def _rate_loop(self, rate_sp, omega, dt, thrust) -> np.ndarray:
        torque = self.rate_ctl.update(np.asarray(rate_sp, dtype=float), omega, dt,
                                      integrate=self.landed_state != LANDED_ON_GROUND)
        return np.concatenate([np.clip(torque, -1.0, 1.0), [min(max(thrust, 0.0), 1.0)]])

    # -- what a personality supplies ------------------------------------------------------
    @property
    @abstractmethod
    def custom_mode(self) -> int:
        """HEARTBEAT custom_mode of the current mode."""

    @property
    @abstractmethod
    def base_mode(self) -> int:
        """HEARTBEAT base_mode flags."""

    @abstractmethod
    def set_mode(self, t_s: float, main: int, sub: int) -> int:
        """MAV_CMD_DO_SET_MODE / SET_MODE: the personality's mode numbers; a MAV_RESULT."""

    @abstractmethod
    def takeoff(self, t_s: float, altitude_m: float | None = None) -> int:
        """A take-off to ``altitude_m`` above home (None: the personality's default)."""

    @abstractmethod
    def takeoff_command(self, t_s: float, params: list[float]) -> int:
        """MAV_CMD_NAV_TAKEOFF with its seven parameters, read as the personality reads them."""

    @abstractmethod
    def reposition(self, t_s: float, item: MissionItem, speed_m_s: float | None = None,
                   change_mode: bool = True) -> int:
        """MAV_CMD_DO_REPOSITION: fly to ``item`` and hold there."""

    @abstractmethod
    def condition_yaw(self, t_s: float, params: list[float]) -> int:
        """MAV_CMD_CONDITION_YAW outside a mission."""

    @abstractmethod
    def attitude_target(self, t_s: float, mask: int, q, rates, thrust: float) -> str | None:
        """SET_ATTITUDE_TARGET under the personality's rules: why it is refused, or None."""

    @abstractmethod
    def offboard_available(self, t_s: float) -> bool:
        """Whether the external setpoint stream is alive (its timeout not passed)."""

    @abstractmethod
    def _supervise(self, t_s: float) -> None:
        """Per-step failsafes (before land detection)."""

    @abstractmethod
    def _leaving_ground(self, t_s: float) -> bool:
        """Whether, armed on the ground, the rotors spin up (else they idle)."""

    @abstractmethod
    def _taking_off(self) -> bool:
        """Whether a take-off is under way (the land detector's LANDED_TAKEOFF)."""

    @abstractmethod
    def _landing(self) -> bool:
        """Whether a landing is under way (the land detector's LANDED_LANDING)."""

    @abstractmethod
    def _controls(self, t_s, dt, p, v, q, omega) -> np.ndarray:
        """Normalised roll, pitch, yaw torque and collective thrust for the active mode."""
