"""The ArduPilot (ArduCopter) personality of the emulated autopilot.

What a MAVLink client sees differ from PX4 (shared/reference/mavlink-px4-emulation.md §5,
ArduCopter's GCS_Mavlink.cpp and mode_guided.cpp):

- HEARTBEAT ``autopilot = MAV_AUTOPILOT_ARDUPILOTMEGA``, ``custom_mode`` the plain copter mode
  number, base_mode CUSTOM_MODE | STABILIZE | MANUAL_INPUT (| GUIDED in guided-like modes,
  | SAFETY_ARMED). Modes here: STABILIZE 0 and ALT_HOLD 2 (hold, no sticks), GUIDED 4, LOITER
  5, LAND 9, BRAKE 17, GUIDED_NOGPS 20; others fail.
- Arming in STABILIZE, ALT_HOLD, GUIDED, GUIDED_NOGPS or LOITER on the ground; disarmed again
  after DISARM_DELAY on the ground without a take-off, and at touchdown in LAND.
- MAV_CMD_NAV_TAKEOFF (param 7: altitude above home, m) only armed, landed and in GUIDED:
  climbs at WPNAV_SPEED_UP and holds there, still in GUIDED.
- SET_ATTITUDE_TARGET only in GUIDED / GUIDED_NOGPS; THROTTLE_IGNORE is refused; a quaternion
  that is used must be unit length; body rates are all or none (a mix is refused); with the
  attitude ignored it is pure rate control. ``thrust`` is a climb-rate demand (0.5 holds
  altitude, 1 climbs at WPNAV_SPEED_UP, 0 descends at WPNAV_SPEED_DN) unless GUID_OPTIONS
  bit 3 (8) is set, then a normalised thrust (clamped to [-1, 1], negative as 0). No new
  target for GUID_TIMEOUT: the vehicle levels and holds its altitude (no mode change: an
  ArduPilot in GUIDED has no offboard-loss mode switch).
- Motor outputs as SERVO_OUTPUT_RAW (PWM µs); the parameter table adds ArduPilot's names
  (``ardupilot_params.yaml``: GUID_OPTIONS, GUID_TIMEOUT, WPNAV_SPEED_UP/DN in cm/s,
  LAND_SPEED, DISARM_DELAY...) to the control loops' gains, which keep the names of the
  shared PX4-like loops (``px4_params.yaml``).

The arming mechanics, land detection, the control cascade and the mission runner are the
core's (:mod:`sitl_plant.firmware.core`); this module is the rest, readable alone (it does not
build on the PX4 personality).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from companion.mavlink import mavlink
from sitl_plant.firmware.core import (ACCEPTED, DENIED, FAILED, LANDED_ON_GROUND,
                                      TAKEOFF_REACHED_M, FirmwareCore, Setpoint)
from sitl_plant.firmware.control import attitude_from_thrust
from sitl_plant.firmware.mission import MissionItem, RouteHeading, cruise_toward
from sitl_plant.firmware.params import SPECS, ParamSpec, Parameters, load_specs

MODE_NUMBERS = {"STABILIZE": 0, "ALT_HOLD": 2, "AUTO": 3, "GUIDED": 4, "LOITER": 5, "RTL": 6,
                "LAND": 9, "BRAKE": 17, "GUIDED_NOGPS": 20}
MODE_BY_NUMBER = {v: k for k, v in MODE_NUMBERS.items()}
GUIDED_MODES = ("GUIDED", "GUIDED_NOGPS")
HOLDING_MODES = ("STABILIZE", "ALT_HOLD", "LOITER", "BRAKE")
ARMABLE = ("STABILIZE", "ALT_HOLD", "GUIDED", "GUIDED_NOGPS", "LOITER")
THRUST_AS_THRUST = 8  # GUID_OPTIONS bit 3
THROTTLE_IGNORE = 64  # SET_ATTITUDE_TARGET type_mask bit 6
ATTITUDE_IGNORE = 128
LAND_DISARM_S = 1.0
# CONDITION_YAW without a rate: this emulation turns at 60 deg/s (ArduCopter then turns as
# fast as its attitude controller's yaw slew allows).
DEFAULT_YAW_RATE_DEG_S = 60.0
YAW_LOCK_M = 2.0  # AC_WPNav: no turning toward a destination closer than this
VELOCITY_YAW_MIN = 0.05  # of WPNAV_SPEED: slower velocity targets keep the heading

# PX4's names (the core's cascade reads them) and ArduCopter's own.
ARDUPILOT_SPECS: dict[str, ParamSpec] = {
    **SPECS, **load_specs(Path(__file__).with_name("ardupilot_params.yaml"))}


class _MissionParams:
    """The mission runner's parameters under ArduCopter's names (cm, cm/s)."""

    CENTIMETRES = {"NAV_ACC_RAD": "WPNAV_RADIUS", "MPC_XY_CRUISE": "WPNAV_SPEED",
                   "RTL_RETURN_ALT": "RTL_ALT"}

    def __init__(self, params: Parameters) -> None:
        self.params = params

    def __getitem__(self, name: str) -> float:
        alias = self.CENTIMETRES.get(name)
        return self.params[name] if alias is None else self.params[alias] / 100.0


class ArduCopter(FirmwareCore):
    """One vehicle's firmware with ArduCopter's behaviour."""

    personality = "ardupilot"
    autopilot_id = 3  # MAV_AUTOPILOT_ARDUPILOTMEGA
    version = (4, 5, 7)  # ArduCopter, reported in AUTOPILOT_VERSION
    outputs_stream = "SERVO_OUTPUT_RAW"
    param_specs = ARDUPILOT_SPECS
    external_mode = "GUIDED"
    warm_up_params = ({"GUID_OPTIONS": 0}, {"GUID_OPTIONS": THRUST_AS_THRUST})
    initial_mode = "STABILIZE"
    # AUTO flies the mission from item 1: item 0 is home (ArduPilot's mission numbering).
    mission_mode, rtl_mode, hold_mode, land_mode, first_item = "AUTO", "RTL", "LOITER", "LAND", 1
    holds_on_entry = HOLDING_MODES + GUIDED_MODES

    def __init__(self, airframe, params: Parameters | None = None) -> None:
        super().__init__(airframe, params)
        self._takeoff_active = False
        self._armed_on_ground_t: float | None = None
        self._timed_out = False

    # -- identity -------------------------------------------------------------------------
    @property
    def custom_mode(self) -> int:
        return MODE_NUMBERS[self.mode]

    @property
    def base_mode(self) -> int:
        base = 1 | 16 | 64  # CUSTOM_MODE_ENABLED | STABILIZE_ENABLED | MANUAL_INPUT_ENABLED
        if self.mode in GUIDED_MODES or self.mode in ("LOITER", "BRAKE"):
            base |= 8  # GUIDED_ENABLED
        return base | (128 if self.armed else 0)

    # -- commands -------------------------------------------------------------------------
    def _set_mode(self, name: str, t_s: float) -> None:
        if name != self.mode:
            self._takeoff_active = False  # a mode change ends a guided take-off
        super()._set_mode(name, t_s)

    @property
    def land_speed_m_s(self) -> float:
        return self.params["LAND_SPEED"] / 100.0

    def _runner(self, items, start: int = 0):
        runner = super()._runner(items, start)
        runner.params = _MissionParams(self.params)
        runner.cruise_m_s = self.params["WPNAV_SPEED"] / 100.0
        return runner

    def route_heading(self) -> RouteHeading:
        """WP_YAW_BEHAVIOR (3, along the ground course, is not emulated: refused); the heading
        is locked within WPNAV_YAW_DIST_MIN (2 m) of the destination, as AC_WPNav does."""
        behaviour = int(self.params["WP_YAW_BEHAVIOR"])
        return RouteHeading("waypoint" if behaviour else None, on_return=behaviour == 1,
                            lock_m=YAW_LOCK_M)

    def set_mode(self, t_s: float, number: int, _sub: int = 0) -> int:
        name = MODE_BY_NUMBER.get(number)
        if name is None:
            self.say(4, f"Flight mode change failed: {number}")
            return FAILED
        if name in (self.mission_mode, self.rtl_mode):
            result = (self.start_mission(t_s) if name == self.mission_mode
                      else self.return_to_launch(t_s))
            return ACCEPTED if result == ACCEPTED else FAILED
        self._set_mode(name, t_s)
        self.setpoint = None  # a new guided session starts without a target
        return ACCEPTED

    def arm(self, t_s: float, arm: bool, force: bool = False) -> int:
        if arm and not self.armed and self.mode not in ARMABLE and not force:
            self.say(4, f"Arm: Mode not armable ({self.mode})")
            return FAILED
        result = super().arm(t_s, arm, force)
        if result == ACCEPTED and arm:
            self._armed_on_ground_t = t_s
        return result

    def takeoff(self, t_s: float, altitude_m: float | None = None) -> int:
        if self.mode not in GUIDED_MODES or not self.armed or \
                self.landed_state != LANDED_ON_GROUND:
            self.say(4, "Takeoff: not armed, landed and in GUIDED")
            return FAILED
        alt = 2.5 if altitude_m is None or not math.isfinite(altitude_m) or altitude_m <= 0 \
            else altitude_m
        self._climb_target(alt)
        self._takeoff_active = True
        self.setpoint = None
        return ACCEPTED

    def takeoff_command(self, t_s: float, params: list[float]) -> int:
        """MAV_CMD_NAV_TAKEOFF: param 7 is the altitude above home (m)."""
        return self.takeoff(t_s, params[6])

    def offboard_available(self, t_s: float) -> bool:
        return self.setpoint is not None and t_s - self.setpoint.t_s <= self.params["GUID_TIMEOUT"]

    def attitude_target(self, t_s: float, mask: int, q, rates, thrust: float) -> str | None:
        if self.mode not in GUIDED_MODES:
            return None  # ignored outside the guided modes (no STATUSTEXT, as ArduPilot)
        if mask & THROTTLE_IGNORE:
            return "attitude target: THROTTLE_IGNORE"
        rate_bits = mask & 7
        if rate_bits not in (0, 7):
            return "attitude target: body rates must be all or none"
        if not math.isfinite(thrust):
            return "attitude target thrust"
        q = np.array(q, dtype=float)
        use_q = not mask & ATTITUDE_IGNORE
        if use_q and (not np.all(np.isfinite(q)) or abs(np.linalg.norm(q) - 1.0) > 1e-3):
            return "attitude target quaternion"
        rates = np.array(rates, dtype=float)
        if rate_bits == 0 and not np.all(np.isfinite(rates)):
            return "body rates"
        if not use_q and rate_bits == 7:
            return "attitude target: nothing to fly"
        self._takeoff_active = False  # a target ends a guided take-off, as in ArduCopter
        if use_q:
            self.submit(Setpoint("attitude", t_s, q=q / np.linalg.norm(q), thrust=thrust,
                                 yaw_rate=None if rate_bits else float(rates[2])))
        else:
            self.submit(Setpoint("rates", t_s, rates=rates, thrust=thrust))
        self._timed_out = False
        return None

    # -- hooks ----------------------------------------------------------------------------
    def _supervise(self, t_s: float) -> None:
        """GUID_TIMEOUT (levelling, announced once) and DISARM_DELAY on the ground."""
        sp = self.setpoint
        if (self.mode in GUIDED_MODES and sp is not None and sp.kind in ("rates", "attitude")
                and not self._timed_out and not self.offboard_available(t_s)):
            self._timed_out = True
            self.say(4, "Guided: attitude target timeout, levelling")
        if self.armed and self.landed_state == LANDED_ON_GROUND and not self._takeoff_active \
                and self._armed_on_ground_t is not None:
            delay = self.params["DISARM_DELAY"]
            if delay > 0 and t_s - self._armed_on_ground_t >= delay and \
                    not self._leaving_ground(t_s):
                self.say(6, "Disarming: auto-disarm")
                self.arm(t_s, False)
        if self.landed_state != LANDED_ON_GROUND:
            self._armed_on_ground_t = t_s

    def _leaving_ground(self, t_s: float) -> bool:
        return (self._takeoff_active or self.runner is not None
                or (self.mode in GUIDED_MODES and self.offboard_available(t_s)
                    and self.setpoint.kind in ("rates", "attitude")))

    def _taking_off(self) -> bool:
        return self._takeoff_active

    def _landing(self) -> bool:
        return self.mode == "LAND" or self._mission_landing

    def _touchdown_disarm_s(self) -> float:
        """LAND disarms LAND_DISARM_S after touchdown; any landing, after the land detector's
        COM_DISARM_LAND (of the shared parameter table) if that is sooner."""
        delay = super()._touchdown_disarm_s()
        if self.mode != "LAND":
            return delay
        return LAND_DISARM_S if delay < 0 else min(delay, LAND_DISARM_S)

    # -- the loop -------------------------------------------------------------------------
    def _controls(self, t_s, dt, p, v, q, omega) -> np.ndarray:
        pr = self.params
        if self.mode != "GUIDED":
            self.turn_rate_rad_s = None
        if self.mode == "LAND":
            q_sp, thrust = self._descend(dt, p, v, self.land_speed_m_s, self.hold_yaw)
            return self._attitude_loop(q, q_sp, omega, dt, thrust)
        if self.mode in GUIDED_MODES and self._takeoff_active:
            if abs(p[2] - self.takeoff_target[2]) < TAKEOFF_REACHED_M:
                self._takeoff_active = False
                self.hold_position = self.takeoff_target.copy()
            q_sp, thrust = self._climb(dt, p, v, pr["WPNAV_SPEED_UP"] / 100.0, self.hold_yaw)
            return self._attitude_loop(q, q_sp, omega, dt, thrust)
        sp = self.setpoint
        if self.mode == "GUIDED" and sp is not None and sp.kind == "local":
            return self._guided_local(sp, t_s, dt, p, v, q, omega)
        if self.mode in GUIDED_MODES and sp is not None and sp.kind in ("rates", "attitude"):
            if self.offboard_available(t_s):
                return self._guided_target(sp, dt, p, v, q, omega)
            # Timed out: level, hold the altitude, keep the heading.
            _, thrust = self.pos_ctl.update(p, v, dt, None, np.array([v[0], v[1], 0.0]), None,
                                            self._yaw)
            level = attitude_from_thrust(np.array([0.0, 0.0, -1.0]), self._yaw)
            return self._attitude_loop(q, level, omega, dt, thrust)
        if self._flying_runner():  # AUTO, RTL, a go-to
            return self._fly_runner(t_s, dt, p, v, q, omega)
        return self._hold(dt, p, v, q, omega)  # STABILIZE, ALT_HOLD, LOITER, BRAKE, GUIDED

    def condition_yaw(self, t_s: float, params: list[float]) -> int:
        """MAV_CMD_CONDITION_YAW in GUIDED (ArduCopter's mode_guided): param 1 the heading
        (deg), 2 the turn rate (deg/s, 0: the default), 3 direction (-1 counter-clockwise,
        1 clockwise, 0 the shortest), 4 relative (1) or absolute (0). Held until the next
        target that sets a yaw."""
        angle, rate, direction, relative = params[:4]
        if self.mode not in GUIDED_MODES or not math.isfinite(angle):
            return FAILED
        rate = rate if math.isfinite(rate) and rate > 0 else DEFAULT_YAW_RATE_DEG_S
        if relative >= 0.5:
            sign = -1.0 if direction < 0 else 1.0
            target = self._yaw + sign * math.radians(abs(angle))
        else:
            target = math.radians(angle)
        self.hold_yaw = math.remainder(target, 2 * math.pi)
        self.turn_rate_rad_s = math.radians(rate)
        return ACCEPTED

    def reposition(self, t_s: float, item: MissionItem, speed_m_s: float | None = None,
                   change_mode: bool = True) -> int:
        """MAV_CMD_DO_REPOSITION (GCS_MAVLINK_Copter's handler; MAVProxy's ``guided LAT LON
        ALT``): a GUIDED destination, flown to at WPNAV_SPEED (the command's speed is not
        used) and held; from another mode only with MAV_DO_REPOSITION_FLAGS_CHANGE_MODE, which
        switches to GUIDED."""
        if self.mode != "GUIDED" and not change_mode:
            return DENIED
        if not self._flying("Reposition"):
            return DENIED
        self._set_mode("GUIDED", t_s)
        self._go_to(t_s, item)
        return ACCEPTED

    def guided_request(self, t_s: float, item: MissionItem) -> bool:
        """MISSION_ITEM(_INT) with current = 2 (ArduCopter's handle_guided_request, then
        ModeAuto::do_guided): in GUIDED a waypoint is a destination as above, CONDITION_YAW a
        turn; anything else, or another mode, fails (MAV_MISSION_ERROR)."""
        if self.mode != "GUIDED":
            return False
        if item.command == mavlink.MAV_CMD_CONDITION_YAW:
            return self.condition_yaw(t_s, list(item.params)) == ACCEPTED
        if item.command != mavlink.MAV_CMD_NAV_WAYPOINT or item.refusal() is not None \
                or not self._flying("Guided waypoint"):
            return False
        self._go_to(t_s, item)
        return True

    def _go_to(self, t_s: float, item: MissionItem) -> None:
        self.submit(Setpoint("local", t_s,
                             position=item.position_ned(self.geodetic_origin, self.home_ned_m)))

    def submit(self, setpoint: Setpoint) -> None:
        super().submit(setpoint)
        if setpoint.kind == "local":
            # A new target without a heading of its own puts the yaw back to
            # WP_YAW_BEHAVIOR's (ModeGuided::set_destination: auto_yaw's default mode),
            # replacing a CONDITION_YAW.
            self.turn_rate_rad_s = None
            self._face_route = setpoint.yaw is None and setpoint.yaw_rate is None

    _face_route = False  # a target without a heading: WP_YAW_BEHAVIOR's (1, 2: face the way)

    def _route_yaw(self, sp: Setpoint, p: np.ndarray) -> float | None:
        """Toward a position target's destination, or along a velocity target's horizontal
        direction once faster than 5 % of WPNAV_SPEED (AC_PosControl's yaw from the desired
        velocity); None: keep the heading."""
        heading = self.route_heading()
        if sp.position is not None and sp.velocity is None and sp.acceleration is None:
            return heading.yaw(p, sp.position, self.home_ned_m, 0.0)
        if sp.velocity is None or heading.face is None:
            return None
        if math.hypot(sp.velocity[0], sp.velocity[1]) * 100.0 <= \
                VELOCITY_YAW_MIN * self.params["WPNAV_SPEED"]:
            return None
        return math.atan2(sp.velocity[1], sp.velocity[0])

    def _guided_local(self, sp: Setpoint, t_s, dt, p, v, q, omega) -> np.ndarray:
        """A SET_POSITION_TARGET in GUIDED (mode_guided.cpp): a position is flown to at
        WPNAV_SPEED, facing it by WP_YAW_BEHAVIOR, and held until the next target; velocity
        and acceleration targets stop the vehicle when not renewed within GUID_TIMEOUT; yaw
        or yaw rate if given."""
        pr = self.params
        if sp.position is None and not self.offboard_available(t_s):
            if self.hold_position is None or not self._stopped:
                self.hold_position, self._stopped = p.copy(), True
            position, velocity, acceleration = self.hold_position, None, None
        else:
            self._stopped = False
            position, velocity, acceleration = sp.position, sp.velocity, sp.acceleration
            if position is not None and velocity is None and acceleration is None:
                position, velocity = cruise_toward(p, position, pr["WPNAV_SPEED"] / 100.0,
                                                   pr["MPC_XY_P"])
        if sp.yaw is None and sp.yaw_rate is not None:  # turned at the rate asked for
            self.heading.reset()
            self.hold_yaw, self.turn_rate_rad_s = self._yaw, None
            q_sp, thrust = self.pos_ctl.update(p, v, dt, position, velocity, acceleration,
                                               self._yaw)
            return self._attitude_loop(q, q_sp, omega, dt, thrust, sp.yaw_rate)
        # The target's heading, the one CONDITION_YAW asked for, or the destination's.
        if sp.yaw is not None:
            self.hold_yaw, self.turn_rate_rad_s = sp.yaw, None
        elif self._face_route and self.turn_rate_rad_s is None:
            facing = self._route_yaw(sp, p)
            if facing is not None:
                self.hold_yaw = facing
        yaw, yaw_rate = self._smooth_heading(self.hold_yaw, dt)
        q_sp, thrust = self.pos_ctl.update(p, v, dt, position, velocity, acceleration, yaw)
        return self._toward_heading(q, q_sp, yaw_rate, omega, dt, thrust)

    _stopped = False  # a velocity target timed out: holding where it stopped

    def _guided_target(self, sp: Setpoint, dt, p, v, q, omega) -> np.ndarray:
        pr = self.params
        if int(pr["GUID_OPTIONS"]) & THRUST_AS_THRUST:
            thrust = min(max(sp.thrust, -1.0), 1.0)
        else:  # a climb-rate demand around 0.5
            demand = min(max(sp.thrust, 0.0), 1.0) - 0.5
            climb = 2.0 * demand * (pr["WPNAV_SPEED_UP"] if demand > 0 else pr["WPNAV_SPEED_DN"])
            _, thrust = self.pos_ctl.update(p, v, dt, None, np.array([v[0], v[1], -climb / 100.0]),
                                            None, self._yaw)
        if sp.kind == "rates":
            return self._rate_loop(sp.rates, omega, dt, thrust)
        return self._attitude_loop(q, sp.q, omega, dt, thrust, sp.yaw_rate or 0.0)
