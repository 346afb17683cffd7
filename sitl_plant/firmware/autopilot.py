"""The emulated PX4 autopilot: arming, flight modes, offboard rules, failsafes, controllers.

It behaves as PX4 does toward MAVLink clients (see shared/reference/mavlink-px4-emulation.md):

- Modes (PX4 custom_mode = ``sub << 24 | main << 16``): POSCTL (position hold without sticks),
  AUTO.TAKEOFF (climb to MIS_TAKEOFF_ALT above home, then Hold), AUTO.LOITER (Hold),
  AUTO.LAND (descend at MPC_LAND_SPEED, disarm COM_DISARM_LAND after touchdown), OFFBOARD.
  Other PX4 modes are refused (DENIED).
- Offboard: every setpoint is proof of life in any mode; OFFBOARD is refused with
  TEMPORARILY_REJECTED unless a setpoint arrived within COM_OF_LOSS_T; in OFFBOARD, no setpoint
  for COM_OF_LOSS_T triggers COM_OBL_RC_ACT (4: Land; anything else: Hold), announced in a
  status text. Setpoints: body rates + normalised thrust, attitude + thrust, position /
  velocity / acceleration (local NED) and actuator controls (normalised roll, pitch, yaw
  moment and thrust: the torque mode).
- Arming only on the ground (or forced), disarming only on the ground (or forced).
- Land detection from the plant's ground contact, the thrust and the vertical speed.

All times are simulation time, passed in by the caller; the class reads no clock.
Command results use MAVLink's MAV_RESULT values.
"""

from __future__ import annotations

import functools
import math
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
from sitl_plant.firmware.params import SPECS, Parameters
from sitl_plant.physics.battery import default_pack

ACCEPTED, TEMPORARILY_REJECTED, DENIED, UNSUPPORTED, FAILED = 0, 1, 2, 3, 4
LANDED_ON_GROUND, LANDED_IN_AIR, LANDED_TAKEOFF, LANDED_LANDING = 1, 2, 3, 4

MODES: dict[str, tuple[int, int]] = {
    "MANUAL": (1, 0), "ALTCTL": (2, 0), "POSCTL": (3, 0), "AUTO.READY": (4, 1),
    "AUTO.TAKEOFF": (4, 2), "AUTO.LOITER": (4, 3), "AUTO.MISSION": (4, 4), "AUTO.RTL": (4, 5),
    "AUTO.LAND": (4, 6), "ACRO": (5, 0), "OFFBOARD": (6, 0), "STABILIZED": (7, 0),
}
MODE_NAMES = {v: k for k, v in MODES.items()}
PX4_SITL_HOME = (47.397742, 8.545594, 488.0)  # PX4 SITL's default home (lat, lon, alt AMSL)
FLYABLE = ("POSCTL", "AUTO.TAKEOFF", "AUTO.LOITER", "AUTO.LAND", "OFFBOARD", "AUTO.MISSION",
           "AUTO.RTL")
TAKEOFF_REACHED_M = 0.1  # AUTO.TAKEOFF ends this close to its altitude
MAX_BODY_RATE_RAD_S = 35.0  # 2000 deg/s, a gyro's range: anything above is a bad setpoint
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


def custom_mode(name: str) -> int:
    main, sub = MODES[name]
    return (sub << 24) | (main << 16)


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


class Autopilot:
    """One vehicle's firmware (PX4's behaviour). ``step`` turns sensed state into normalised
    motor outputs. A personality (:mod:`sitl_plant.firmware.ardupilot`) overrides the mode
    table, the setpoint rules and the hooks below."""

    personality = "px4"
    autopilot_id = 12  # MAV_AUTOPILOT_PX4
    # The release reported in AUTOPILOT_VERSION (sitl-plant serve --px4-version). 1.13.3 is the
    # last that takes SET_ACTUATOR_CONTROL_TARGET (removed in v1.14, PX4-Autopilot pull
    # request 20837): the default, so that both offboard modes can be flown.
    version = (1, 13, 3)
    TORQUE_SETPOINTS_REMOVED = (1, 14, 0)
    REPOSITION_NEEDS_MODE_FLAG = (1, 15, 0)  # DO_REPOSITION without it: UNSUPPORTED
    outputs_stream = "ACTUATOR_OUTPUT_STATUS"
    param_specs = SPECS
    external_mode = "OFFBOARD"  # where the firmware flies a companion's setpoints
    warm_up_params: tuple[dict[str, float], ...] = ({},)  # settings that change code paths

    def __init__(self, airframe: Airframe, params: Parameters | None = None) -> None:
        self.airframe = airframe
        self.params = params or self.default_params(airframe)
        self.mixer = Mixer(airframe)
        self.authority_nm = torque_authority(airframe)
        self.rate_ctl = RateController(self.params)
        self.pos_ctl = PositionController(self.params)
        self.heading = HeadingSmoothing()
        self.armed = False
        self.mode = "AUTO.LOITER"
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
        self._battery_warned = 0  # 1 low announced, 2 critical acted on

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

    @property
    def base_mode(self) -> int:
        """HEARTBEAT base_mode: custom mode enabled (1), armed (128)."""
        return 1 | (128 if self.armed else 0)

    # -- status ---------------------------------------------------------------------------
    @property
    def heading_rad(self) -> float:
        return self._yaw

    @property
    def custom_mode(self) -> int:
        return custom_mode(self.mode)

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
        if name in ("AUTO.LOITER", "POSCTL"):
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
        if arm:  # PX4 keeps the mode; home is where the vehicle arms
            self.home_ned_m = self._p.copy()
            self.hold_position, self.hold_yaw = self._p.copy(), self._yaw
        self.say(6, "Armed" if arm else "Disarmed")
        return ACCEPTED

    def set_mode(self, t_s: float, main: int, sub: int) -> int:
        name = MODE_NAMES.get((main, sub if main == 4 else 0))
        if name is None or name not in FLYABLE:
            self.say(4, f"Mode {main}/{sub} not supported")
            return DENIED
        if name == "OFFBOARD" and not self.offboard_available(t_s):
            self.say(4, "Offboard denied: no setpoint stream")
            return TEMPORARILY_REJECTED
        if name == "AUTO.TAKEOFF":
            return self.takeoff(t_s)
        if name == "AUTO.LAND":
            return self.land(t_s)
        if name == self.mission_mode:
            return self.start_mission(t_s)
        if name == self.rtl_mode:
            return self.return_to_launch(t_s)
        self.runner = self.runner_mode = None  # a mode asked for ends a go-to (PX4's Hold stops)
        self._set_mode(name, t_s)
        return ACCEPTED

    # -- missions ---------------------------------------------------------------------------
    mission_mode = "AUTO.MISSION"
    first_item = 0  # the first item a mission mode flies

    def set_mission(self, items: list[MissionItem]) -> None:
        """A completed upload (or a clear) replaces the mission; a mission in flight stops
        and holds (PX4 does not fly a mission changed under it)."""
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

    def route_heading(self) -> RouteHeading:
        """MPC_YAW_MODE: 0 toward the waypoint, 1 toward home, 2 away from home (3 along the
        trajectory and 4 yaw-first are not emulated: refused); the heading is locked within
        the target's acceptance radius, as PX4's auto flight task does."""
        face = ("waypoint", "home", "away")[int(self.params["MPC_YAW_MODE"])]
        return RouteHeading(face, on_return=True)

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

    rtl_mode = "AUTO.RTL"

    def return_to_launch(self, t_s: float) -> int:
        """Climb to RTL_RETURN_ALT above home (if lower), fly home, land, disarm."""
        if not self._flying("RTL"):
            return DENIED
        self._fly(self._runner([MissionItem(0, mavlink.MAV_FRAME_MISSION, NAV_RTL, 1,
                                            (0.0, 0.0, 0.0, math.nan), 0.0, 0.0, 0.0)]),
                  self.rtl_mode, t_s)
        return ACCEPTED

    def reposition(self, t_s: float, item: MissionItem, speed_m_s: float | None = None,
                   change_mode: bool = True) -> int:
        """MAV_CMD_DO_REPOSITION (MAVSDK's goto_location, which sets param 2's
        MAV_DO_REPOSITION_FLAGS_CHANGE_MODE): switch to Hold, fly there and stay (``item`` a
        waypoint held for ever), at ``speed_m_s`` or MPC_XY_CRUISE. Without the flag
        (``change_mode`` False) the mode is left alone: the navigator flies the go-to only
        if the vehicle is already in Hold, and the commander answers ACCEPTED (to v1.14) or
        UNSUPPORTED (v1.15's commander, which wants the flag)."""
        if not self._flying("Reposition"):
            return DENIED
        answer = ACCEPTED if change_mode or self.version < self.REPOSITION_NEEDS_MODE_FLAG \
            else UNSUPPORTED
        if not change_mode and self.mode != self.hold_mode:
            return answer
        runner = self._runner([item])
        if speed_m_s is not None:
            runner.cruise_m_s = min(speed_m_s, self.params["MPC_XY_VEL_MAX"])
        self._fly(runner, self.hold_mode, t_s)
        return answer

    hold_mode = "AUTO.LOITER"

    def _flying(self, what: str) -> bool:
        if not self.armed or self.landed_state == LANDED_ON_GROUND:
            self.say(4, f"{what} denied: not flying")
            return False
        return True

    def guided_request(self, t_s: float, item: MissionItem) -> bool | None:
        """A MISSION_ITEM with current = 2 outside an upload: whether it was flown, or None if
        this firmware does not take them (PX4: ignored, as a stray item)."""
        return None

    @property
    def land_speed_m_s(self) -> float:
        return self.params["MPC_LAND_SPEED"]

    def takeoff(self, t_s: float, altitude_m: float | None = None) -> int:
        if not self.armed:
            self.say(4, "Takeoff denied: disarmed")
            return DENIED
        alt = self.params["MIS_TAKEOFF_ALT"] if altitude_m is None or math.isnan(altitude_m) \
            else altitude_m
        target = self._p.copy()
        target[2] = self.home_ned_m[2] - alt
        self.takeoff_target = target
        self.hold_yaw = self._yaw
        self._set_mode("AUTO.TAKEOFF", t_s)
        return ACCEPTED

    def takeoff_command(self, t_s: float, params: list[float]) -> int:
        """MAV_CMD_NAV_TAKEOFF: PX4 reads param 7 as an AMSL altitude; MIS_TAKEOFF_ALT here."""
        return self.takeoff(t_s, None)

    def land(self, t_s: float) -> int:
        if not self.armed:
            return DENIED
        self.hold_position, self.hold_yaw = self._p.copy(), self._yaw
        self._set_mode("AUTO.LAND", t_s)
        return ACCEPTED

    def condition_yaw(self, t_s: float, params: list[float]) -> int:
        """MAV_CMD_CONDITION_YAW: PX4 takes it only inside a mission (not emulated)."""
        return UNSUPPORTED

    # -- offboard setpoints ---------------------------------------------------------------
    def offboard_available(self, t_s: float) -> bool:
        return (self.setpoint is not None
                and t_s - self.setpoint.t_s <= self.params["COM_OF_LOSS_T"])

    def submit(self, setpoint: Setpoint) -> None:
        """A setpoint arrived (any mode): remembered, applied only in OFFBOARD."""
        self.setpoint = setpoint

    # -- the loop -------------------------------------------------------------------------
    @property
    def takes_torque_setpoints(self) -> bool:
        """Whether SET_ACTUATOR_CONTROL_TARGET is handled (PX4 before v1.14)."""
        return self.version < self.TORQUE_SETPOINTS_REMOVED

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
            # Armed on the ground, waiting for a take-off: rotors at idle (PX4's spool-up).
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

    # -- hooks a personality overrides ----------------------------------------------------
    def _supervise(self, t_s: float) -> None:
        """Per-step failsafes. PX4: OFFBOARD without a setpoint for COM_OF_LOSS_T →
        COM_OBL_RC_ACT; the battery's (:meth:`_battery_failsafe`)."""
        if self.mode == "OFFBOARD" and not self.offboard_available(t_s):
            action = int(self.params["COM_OBL_RC_ACT"])
            self.say(4, "Offboard lost: " + ("landing" if action == 4 else "holding"))
            self.land(t_s) if action == 4 else self._set_mode("AUTO.LOITER", t_s)
        self._battery_failsafe(t_s)

    def _battery_failsafe(self, t_s: float) -> None:
        """PX4's battery failsafe (commander): below BAT_LOW_THR of the charge a warning;
        below BAT_CRIT_THR, COM_LOW_BAT_ACT 2 lands and 3 returns (PX4 returns at critical
        and lands at emergency; the emulation returns), 0 warns. Once each per flight."""
        remaining = self.battery_remaining
        if remaining is None or not self.armed or self.landed_state == LANDED_ON_GROUND:
            return
        if self._battery_warned < 1 and remaining < self.params["BAT_LOW_THR"]:
            self._battery_warned = 1
            self.say(4, "Low battery level! Return advised")
        if self._battery_warned < 2 and remaining < self.params["BAT_CRIT_THR"]:
            self._battery_warned = 2
            action = int(self.params["COM_LOW_BAT_ACT"])
            if action == 2:
                self.say(2, "Critical battery level! Landing")
                self.land(t_s)
            elif action == 3:
                self.say(2, "Critical battery level! Returning")
                self.return_to_launch(t_s)
            else:
                self.say(2, "Critical battery level! Land now")

    def _leaving_ground(self, t_s: float) -> bool:
        """Whether, armed on the ground, the rotors spin up (else they idle)."""
        return self.mode in ("AUTO.TAKEOFF", "OFFBOARD", self.mission_mode)

    def _taking_off(self) -> bool:
        return self.mode == "AUTO.TAKEOFF"

    def _landing(self) -> bool:
        return self.mode == "AUTO.LAND" or self._mission_landing

    _mission_landing = False  # the mission's land or return item descends

    def attitude_target(self, t_s: float, mask: int, q, rates, thrust: float) -> str | None:
        """SET_ATTITUDE_TARGET with PX4's rules; returns why it is refused, or None."""
        if not (math.isfinite(thrust) and 0.0 <= thrust <= 1.0):
            return "attitude target thrust"
        if not mask & 128:
            q = np.array(q, dtype=float)
            if not np.all(np.isfinite(q)) or abs(np.linalg.norm(q) - 1.0) > 1e-3:
                return "attitude target quaternion"
            yaw_rate = None if mask & 4 else float(rates[2])
            self.submit(Setpoint("attitude", t_s, q=q / np.linalg.norm(q), thrust=thrust,
                                 yaw_rate=yaw_rate))
            return None
        rates = np.array(rates, dtype=float)
        ignored = np.array([bool(mask & 1), bool(mask & 2), bool(mask & 4)])
        used = rates[~ignored]
        if not np.all(np.isfinite(used)) or np.any(np.abs(used) > MAX_BODY_RATE_RAD_S):
            return "body rates"
        rates[ignored] = math.nan  # ignored axes: hold
        self.submit(Setpoint("rates", t_s, rates=rates, thrust=thrust))
        return None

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
        delay = self.params["COM_DISARM_LAND"]
        if (self.armed and self.landed_state == LANDED_ON_GROUND and self._touchdown_t is not None
                and delay >= 0 and t_s - self._touchdown_t >= delay):
            self._touchdown_t = None
            self.arm(t_s, False)

    def _controls(self, t_s, dt, p, v, q, omega) -> np.ndarray:
        """Normalised roll, pitch, yaw torque and collective thrust for the active mode."""
        sp = self.setpoint
        if self.mode == "OFFBOARD" and sp is not None:
            if sp.kind == "actuators":
                self.rate_ctl.reset()
                return np.clip(sp.controls, [-1, -1, -1, 0], [1, 1, 1, 1])
            if sp.kind == "rates":
                rates = np.where(np.isnan(sp.rates), 0.0, sp.rates)
                return self._rate_loop(rates, omega, dt, sp.thrust)
            if sp.kind == "attitude":
                rate_sp = attitude_rate_setpoint(q, sp.q, self.params, sp.yaw_rate or 0.0)
                return self._rate_loop(rate_sp, omega, dt, sp.thrust)
            if sp.yaw is None:  # heading held, or turned at the yaw rate asked for
                self.heading.reset()
                q_sp, thrust = self.pos_ctl.update(p, v, dt, sp.position, sp.velocity,
                                                   sp.acceleration, self._yaw)
                return self._rate_loop(attitude_rate_setpoint(q, q_sp, self.params,
                                                              sp.yaw_rate or 0.0),
                                       omega, dt, thrust)
            yaw, yaw_rate = self._smooth_heading(sp.yaw, dt)
            q_sp, thrust = self.pos_ctl.update(p, v, dt, sp.position, sp.velocity,
                                               sp.acceleration, yaw)
            return self._toward_heading(q, q_sp, yaw_rate, omega, dt, thrust)
        if self.runner is not None and self.mode == self.runner_mode:
            return self._fly_runner(t_s, dt, p, v, q, omega)
        if self.hold_position is None:
            self.hold_position, self.hold_yaw = p.copy(), self._yaw
        yaw, yaw_rate = self._smooth_heading(self.hold_yaw, dt)
        if self.mode == "AUTO.TAKEOFF":
            target = self.takeoff_target
            climb = self.params["MPC_TKO_SPEED"]
            if abs(p[2] - target[2]) < TAKEOFF_REACHED_M:
                self._set_mode("AUTO.LOITER", t_s)
                self.hold_position = target.copy()
            q_sp, thrust = self.pos_ctl.update(p, v, dt, np.array([target[0], target[1], p[2]]),
                                               np.array([0.0, 0.0, -climb if p[2] > target[2]
                                                         else 0.0]), None, yaw)
        elif self.mode == "AUTO.LAND":
            hold = self.hold_position
            q_sp, thrust = self.pos_ctl.update(
                p, v, dt, np.array([hold[0], hold[1], p[2]]),
                np.array([0.0, 0.0, self.params["MPC_LAND_SPEED"]]), None, yaw)
        else:  # AUTO.LOITER, POSCTL, OFFBOARD without a setpoint
            q_sp, thrust = self.pos_ctl.update(p, v, dt, self.hold_position, None, None, yaw)
        return self._toward_heading(q, q_sp, yaw_rate, omega, dt, thrust)

    def _fly_runner(self, t_s, dt, p, v, q, omega) -> np.ndarray:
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

    def _rate_loop(self, rate_sp, omega, dt, thrust) -> np.ndarray:
        torque = self.rate_ctl.update(np.asarray(rate_sp, dtype=float), omega, dt,
                                      integrate=self.landed_state != LANDED_ON_GROUND)
        return np.concatenate([np.clip(torque, -1.0, 1.0), [min(max(thrust, 0.0), 1.0)]])

