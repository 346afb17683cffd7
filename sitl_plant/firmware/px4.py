"""The PX4 personality of the emulated autopilot.

It behaves as PX4 does toward MAVLink clients (see shared/reference/mavlink-px4-emulation.md):

- Modes (PX4 custom_mode = ``sub << 24 | main << 16``): POSCTL (position hold without sticks),
  AUTO.TAKEOFF (climb to MIS_TAKEOFF_ALT above home, then Hold), AUTO.LOITER (Hold),
  AUTO.LAND (descend at MPC_LAND_SPEED, disarm COM_DISARM_LAND after touchdown),
  AUTO.MISSION, AUTO.RTL, OFFBOARD. Other PX4 modes are refused (DENIED).
- Offboard: every setpoint is proof of life in any mode; OFFBOARD is refused with
  TEMPORARILY_REJECTED unless a setpoint arrived within COM_OF_LOSS_T; in OFFBOARD, no setpoint
  for COM_OF_LOSS_T triggers COM_OBL_RC_ACT (4: Land; anything else: Hold), announced in a
  status text. Setpoints: body rates + normalised thrust, attitude + thrust, position /
  velocity / acceleration (local NED) and actuator controls (normalised roll, pitch, yaw
  moment and thrust: the torque mode, up to v1.13).
- Arming only on the ground (or forced), disarming only on the ground (or forced); the mode
  is kept.
- The battery failsafe: BAT_LOW_THR warns, BAT_CRIT_THR acts by COM_LOW_BAT_ACT.

The arming mechanics, land detection, the control cascade and the mission runner are the
core's (:mod:`sitl_plant.firmware.core`); this module is the rest, readable alone.
"""

from __future__ import annotations

import math

import numpy as np

from sitl_plant.firmware.core import (ACCEPTED, DENIED, LANDED_ON_GROUND, TAKEOFF_REACHED_M,
                                      TEMPORARILY_REJECTED, UNSUPPORTED, FirmwareCore,
                                      Setpoint)
from sitl_plant.firmware.mission import MissionItem, RouteHeading

MODES: dict[str, tuple[int, int]] = {
    "MANUAL": (1, 0), "ALTCTL": (2, 0), "POSCTL": (3, 0), "AUTO.READY": (4, 1),
    "AUTO.TAKEOFF": (4, 2), "AUTO.LOITER": (4, 3), "AUTO.MISSION": (4, 4), "AUTO.RTL": (4, 5),
    "AUTO.LAND": (4, 6), "ACRO": (5, 0), "OFFBOARD": (6, 0), "STABILIZED": (7, 0),
}
MODE_NAMES = {v: k for k, v in MODES.items()}
FLYABLE = ("POSCTL", "AUTO.TAKEOFF", "AUTO.LOITER", "AUTO.LAND", "OFFBOARD", "AUTO.MISSION",
           "AUTO.RTL")
MAX_BODY_RATE_RAD_S = 35.0  # 2000 deg/s, a gyro's range: anything above is a bad setpoint


def custom_mode(name: str) -> int:
    main, sub = MODES[name]
    return (sub << 24) | (main << 16)


class PX4(FirmwareCore):
    """One vehicle's firmware with PX4's behaviour."""

    personality = "px4"
    autopilot_id = 12  # MAV_AUTOPILOT_PX4
    # The release reported in AUTOPILOT_VERSION (sitl-plant serve --px4-version). 1.13.3 is the
    # last that takes SET_ACTUATOR_CONTROL_TARGET (removed in v1.14, PX4-Autopilot pull
    # request 20837): the default, so that both offboard modes can be flown.
    version = (1, 13, 3)
    TORQUE_SETPOINTS_REMOVED = (1, 14, 0)
    REPOSITION_NEEDS_MODE_FLAG = (1, 15, 0)  # DO_REPOSITION without it: UNSUPPORTED
    outputs_stream = "ACTUATOR_OUTPUT_STATUS"
    external_mode = "OFFBOARD"
    initial_mode = "AUTO.LOITER"
    mission_mode, rtl_mode, hold_mode, land_mode = ("AUTO.MISSION", "AUTO.RTL", "AUTO.LOITER",
                                                    "AUTO.LAND")
    holds_on_entry = ("AUTO.LOITER", "POSCTL")

    def __init__(self, airframe, params=None) -> None:
        super().__init__(airframe, params)
        self._battery_warned = 0  # 1 low announced, 2 critical acted on

    # -- identity -------------------------------------------------------------------------
    @property
    def base_mode(self) -> int:
        """HEARTBEAT base_mode: custom mode enabled (1), armed (128)."""
        return 1 | (128 if self.armed else 0)

    @property
    def custom_mode(self) -> int:
        return custom_mode(self.mode)

    @property
    def takes_torque_setpoints(self) -> bool:
        """Whether SET_ACTUATOR_CONTROL_TARGET is handled (PX4 before v1.14)."""
        return self.version < self.TORQUE_SETPOINTS_REMOVED

    # -- commands -------------------------------------------------------------------------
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

    def route_heading(self) -> RouteHeading:
        """MPC_YAW_MODE: 0 toward the waypoint, 1 toward home, 2 away from home (3 along the
        trajectory and 4 yaw-first are not emulated: refused); the heading is locked within
        the target's acceptance radius, as PX4's auto flight task does."""
        face = ("waypoint", "home", "away")[int(self.params["MPC_YAW_MODE"])]
        return RouteHeading(face, on_return=True)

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

    @property
    def land_speed_m_s(self) -> float:
        return self.params["MPC_LAND_SPEED"]

    def takeoff(self, t_s: float, altitude_m: float | None = None) -> int:
        if not self.armed:
            self.say(4, "Takeoff denied: disarmed")
            return DENIED
        alt = self.params["MIS_TAKEOFF_ALT"] if altitude_m is None or math.isnan(altitude_m) \
            else altitude_m
        self._climb_target(alt)
        self._set_mode("AUTO.TAKEOFF", t_s)
        return ACCEPTED

    def takeoff_command(self, t_s: float, params: list[float]) -> int:
        """MAV_CMD_NAV_TAKEOFF: PX4 reads param 7 as an AMSL altitude; MIS_TAKEOFF_ALT here."""
        return self.takeoff(t_s, None)

    def condition_yaw(self, t_s: float, params: list[float]) -> int:
        """MAV_CMD_CONDITION_YAW: PX4 takes it only inside a mission (not emulated)."""
        return UNSUPPORTED

    # -- offboard setpoints ---------------------------------------------------------------
    def offboard_available(self, t_s: float) -> bool:
        return (self.setpoint is not None
                and t_s - self.setpoint.t_s <= self.params["COM_OF_LOSS_T"])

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

    # -- supervision and land detection ---------------------------------------------------
    def _supervise(self, t_s: float) -> None:
        """OFFBOARD without a setpoint for COM_OF_LOSS_T → COM_OBL_RC_ACT; the battery's
        (:meth:`_battery_failsafe`)."""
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
        return self.mode in ("AUTO.TAKEOFF", "OFFBOARD", self.mission_mode)

    def _taking_off(self) -> bool:
        return self.mode == "AUTO.TAKEOFF"

    def _landing(self) -> bool:
        return self.mode == "AUTO.LAND" or self._mission_landing

    # -- the controls of each mode --------------------------------------------------------
    def _controls(self, t_s, dt, p, v, q, omega) -> np.ndarray:
        sp = self.setpoint
        if self.mode == "OFFBOARD" and sp is not None:
            return self._offboard(sp, dt, p, v, q, omega)
        if self._flying_runner():
            return self._fly_runner(t_s, dt, p, v, q, omega)
        if self.mode == "AUTO.TAKEOFF":
            yaw, yaw_rate = self._held_heading(p, dt)
            if abs(p[2] - self.takeoff_target[2]) < TAKEOFF_REACHED_M:
                self._set_mode("AUTO.LOITER", t_s)
                self.hold_position = self.takeoff_target.copy()
            q_sp, thrust = self._climb(dt, p, v, self.params["MPC_TKO_SPEED"], yaw)
        elif self.mode == "AUTO.LAND":
            yaw, yaw_rate = self._held_heading(p, dt)
            q_sp, thrust = self._descend(dt, p, v, self.params["MPC_LAND_SPEED"], yaw)
        else:  # AUTO.LOITER, POSCTL, OFFBOARD without a setpoint
            return self._hold(dt, p, v, q, omega)
        return self._toward_heading(q, q_sp, yaw_rate, omega, dt, thrust)

    def _offboard(self, sp: Setpoint, dt, p, v, q, omega) -> np.ndarray:
        """OFFBOARD's controls for the last setpoint, by its kind."""
        if sp.kind == "actuators":
            self.rate_ctl.reset()
            return np.clip(sp.controls, [-1, -1, -1, 0], [1, 1, 1, 1])
        if sp.kind == "rates":
            rates = np.where(np.isnan(sp.rates), 0.0, sp.rates)
            return self._rate_loop(rates, omega, dt, sp.thrust)
        if sp.kind == "attitude":
            return self._attitude_loop(q, sp.q, omega, dt, sp.thrust, sp.yaw_rate or 0.0)
        if sp.yaw is None:  # heading held, or turned at the yaw rate asked for
            self.heading.reset()
            q_sp, thrust = self.pos_ctl.update(p, v, dt, sp.position, sp.velocity,
                                               sp.acceleration, self._yaw)
            return self._attitude_loop(q, q_sp, omega, dt, thrust, sp.yaw_rate or 0.0)
        yaw, yaw_rate = self._smooth_heading(sp.yaw, dt)
        q_sp, thrust = self.pos_ctl.update(p, v, dt, sp.position, sp.velocity,
                                           sp.acceleration, yaw)
        return self._toward_heading(q, q_sp, yaw_rate, omega, dt, thrust)
