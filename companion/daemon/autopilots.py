"""What differs between autopilots, one class each: modes, the way into and out of external
control, the setpoint messages, the motor-output telemetry and the pre-flight checks.

- :class:`Px4`: OFFBOARD (custom main mode 6); setpoints must already stream for over a
  second before the switch (PX4 refuses OFFBOARD otherwise); the autopilot's own failsafe
  acts after COM_OF_LOSS_T without setpoints. Take-off is AUTO.TAKEOFF to MIS_TAKEOFF_ALT,
  ending in Hold (AUTO.LOITER). Motor outputs: ACTUATOR_OUTPUT_STATUS, normalised 0..1.
  Rate mode and torque mode (SET_ACTUATOR_CONTROL_TARGET, group 0). A real PX4 reports what
  its output driver writes (1000-2000 for PWM ESCs): set ``motor_output_range`` to match.
- :class:`ArduPilot`: GUIDED (4) or GUIDED_NOGPS (20), entered before arming; take-off is
  MAV_CMD_NAV_TAKEOFF with the altitude in GUIDED. SET_ATTITUDE_TARGET rules: body rates
  all or none; ``thrust`` is a climb-rate demand unless GUID_OPTIONS bit 3 (8) is set, so the
  profile reads GUID_OPTIONS before flying and refuses without that bit; GUID_TIMEOUT is the
  autopilot's own timeout. Motor outputs: SERVO_OUTPUT_RAW, PWM 1000-2000 µs. Rate mode only.

``profile_for_heartbeat`` picks one from a HEARTBEAT's ``autopilot`` field (``--autopilot auto``).
"""

from __future__ import annotations

import math

import numpy as np

from companion.mavlink import mavlink

# SET_ATTITUDE_TARGET type_mask: the attitude ignored, body rates and thrust used.
RATES_AND_THRUST = mavlink.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE
NO_ATTITUDE = [1.0, 0.0, 0.0, 0.0]


class ProfileError(RuntimeError):
    """The autopilot cannot be flown as configured (the message says why and what to set)."""


class AutopilotProfile:
    name = ""
    autopilot_id = -1
    outputs_message = ""
    stream_ids: dict[int, float] = {}
    prestream_s = 0.0  # setpoints streamed before asking for external control
    modes_before_arming = False  # ArduPilot: enter the guided mode, then arm and take off
    torque_mode = False
    checked_params: tuple[str, ...] = ()

    # -- modes ------------------------------------------------------------------------------
    def mode(self, heartbeat) -> str:
        """``external``, ``hold``, ``takeoff``, ``land`` or the autopilot's own mode number."""
        raise NotImplementedError

    def set_mode(self, kind: str) -> tuple[int, ...]:
        """COMMAND_LONG parameters of MAV_CMD_DO_SET_MODE for ``external``/``hold``/``land``."""
        raise NotImplementedError

    def takeoff_params(self, altitude_m: float) -> tuple[float, ...]:
        raise NotImplementedError

    def takeoff_done(self, mode: str, altitude_m: float, target_m: float) -> bool:
        raise NotImplementedError

    # -- telemetry and setpoints --------------------------------------------------------------
    output_range = (0.0, 1.0)  # what the reported outputs read at stopped and full motors

    def raw_outputs(self, msg, rotor_count: int) -> np.ndarray | None:
        """The motor outputs ``msg`` reports (this profile's outputs message), as sent."""
        raise NotImplementedError

    def needs_version(self, mode: str) -> bool:
        """Whether flying ``mode`` depends on the firmware release (AUTOPILOT_VERSION)."""
        return False

    def check_version(self, version: tuple[int, int, int], mode: str) -> None:
        """Raise :class:`ProfileError` when the firmware release cannot fly ``mode``."""

    def check_params(self, values: dict[str, float]) -> None:
        """Raise :class:`ProfileError` when a parameter makes the flight unsafe."""

    def rates_message(self, target: int, t_ms: int, rates_frd: np.ndarray, thrust: float):
        return mavlink.MAVLink_set_attitude_target_message(
            t_ms, target, 1, RATES_AND_THRUST, NO_ATTITUDE, float(rates_frd[0]),
            float(rates_frd[1]), float(rates_frd[2]), float(thrust))

    def attitude_message(self, target: int, t_ms: int, q_sp, rates_ff_frd, thrust: float):
        """Attitude mode: the attitude setpoint, the thrust and the body-rate feed-forward
        (ArduPilot takes all three rates with the attitude; PX4 only the yaw rate)."""
        return mavlink.MAVLink_set_attitude_target_message(
            t_ms, target, 1, self.attitude_mask, [float(c) for c in q_sp],
            *(float(w) for w in rates_ff_frd), float(thrust))

    attitude_mask = 0  # SET_ATTITUDE_TARGET type_mask in attitude mode: all fields used

    def torque_message(self, target: int, t_ms: int, controls):
        raise ProfileError(f"{self.name} does not take torque setpoints: use mode: rate")


class Px4(AutopilotProfile):
    name = "px4"
    autopilot_id = mavlink.MAV_AUTOPILOT_PX4
    outputs_message = "ACTUATOR_OUTPUT_STATUS"
    prestream_s = 1.2  # > 1 s of setpoints at >= 2 Hz before OFFBOARD
    torque_mode = True
    stream_ids = {mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 250.0,
                  mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 250.0,
                  mavlink.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS: 250.0,
                  mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 5.0,
                  mavlink.MAVLINK_MSG_ID_SYS_STATUS: 10.0}  # the pack's voltage
    _MODES = {(6, 0): "external", (4, 3): "hold", (4, 2): "takeoff", (4, 6): "land"}
    _SET = {"external": (6, 0), "hold": (4, 3), "land": (4, 6)}

    def mode(self, heartbeat) -> str:
        main, sub = (heartbeat.custom_mode >> 16) & 0xFF, (heartbeat.custom_mode >> 24) & 0xFF
        return self._MODES.get((main, sub if main == 4 else 0), f"px4:{main}/{sub}")

    def set_mode(self, kind: str) -> tuple[int, ...]:
        return (mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, *self._SET[kind])

    def takeoff_params(self, altitude_m: float) -> tuple[float, ...]:
        # PX4 takes param 7 as AMSL altitude; NaN keeps MIS_TAKEOFF_ALT above home.
        return (math.nan, 0.0, 0.0, math.nan, math.nan, math.nan, math.nan)

    def takeoff_done(self, mode: str, altitude_m: float, target_m: float) -> bool:
        return mode == "hold"  # AUTO.TAKEOFF hands over to Hold at its altitude

    def raw_outputs(self, msg, rotor_count: int) -> np.ndarray | None:
        return np.array(msg.actuator[:msg.active or rotor_count], dtype=float)

    # PX4-Autopilot pull request 20837 removed SET_ACTUATOR_CONTROL_TARGET in v1.14: thrust
    # and torque setpoints exist since only through its uXRCE-DDS bridge.
    TORQUE_SETPOINTS_REMOVED = (1, 14, 0)

    def needs_version(self, mode: str) -> bool:
        return mode == "torque"

    def check_version(self, version: tuple[int, int, int], mode: str) -> None:
        if mode == "torque" and version >= self.TORQUE_SETPOINTS_REMOVED:
            raise ProfileError(
                f"PX4 v{'.'.join(map(str, version))} takes no torque setpoints "
                f"(SET_ACTUATOR_CONTROL_TARGET was removed in v1.14): use mode: rate")

    # PX4 flies the attitude with the yaw rate as feed-forward; its roll and pitch rates
    # are ignored with an attitude, so say so.
    attitude_mask = (mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
                     | mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE)

    def torque_message(self, target: int, t_ms: int, controls):
        return mavlink.MAVLink_set_actuator_control_target_message(
            t_ms * 1000, 0, target, 1, [float(c) for c in controls] + [0.0] * 4)


class ArduPilot(AutopilotProfile):
    name = "ardupilot"
    autopilot_id = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
    outputs_message = "SERVO_OUTPUT_RAW"
    modes_before_arming = True
    checked_params = ("GUID_OPTIONS", "GUID_TIMEOUT")
    stream_ids = {mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 250.0,
                  mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 250.0,
                  mavlink.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: 250.0,
                  mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 5.0,
                  mavlink.MAVLINK_MSG_ID_SYS_STATUS: 10.0}  # the pack's voltage
    GUIDED, LOITER, LAND, GUIDED_NOGPS = 4, 5, 9, 20
    THRUST_AS_THRUST = 8  # GUID_OPTIONS bit 3
    output_range = (1000.0, 2000.0)  # PWM µs
    TAKEOFF_REACHED_M = 0.15

    def __init__(self, guided_mode: int = GUIDED) -> None:
        self.guided_mode = guided_mode

    def mode(self, heartbeat) -> str:
        m = heartbeat.custom_mode
        if m in (self.GUIDED, self.GUIDED_NOGPS):
            return "external"
        return {self.LOITER: "hold", self.LAND: "land"}.get(m, f"ardupilot:{m}")

    def set_mode(self, kind: str) -> tuple[int, ...]:
        number = {"external": self.guided_mode, "hold": self.LOITER, "land": self.LAND}[kind]
        return (mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, number)

    def takeoff_params(self, altitude_m: float) -> tuple[float, ...]:
        return (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, altitude_m)

    def takeoff_done(self, mode: str, altitude_m: float, target_m: float) -> bool:
        return mode == "external" and altitude_m >= target_m - self.TAKEOFF_REACHED_M

    def raw_outputs(self, msg, rotor_count: int) -> np.ndarray | None:
        return np.array([getattr(msg, f"servo{i + 1}_raw") for i in range(rotor_count)], float)

    def check_params(self, values: dict[str, float]) -> None:
        options = int(values["GUID_OPTIONS"])
        if not options & self.THRUST_AS_THRUST:
            raise ProfileError(
                f"GUID_OPTIONS = {options}: bit 3 (8, SetAttitudeTarget_ThrustAsThrust) is not "
                f"set, so ArduPilot would read the thrust setpoint as a climb rate; set "
                f"GUID_OPTIONS to {options | self.THRUST_AS_THRUST} and reboot")


PROFILES = {"px4": Px4, "ardupilot": ArduPilot}


def profile_for_heartbeat(heartbeat) -> AutopilotProfile | None:
    """The profile for the autopilot that sent ``heartbeat``, or None if unknown."""
    for cls in PROFILES.values():
        if heartbeat.autopilot == cls.autopilot_id:
            return cls()
    return None
