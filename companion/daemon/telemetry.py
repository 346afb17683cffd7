"""The vehicle as the daemon sees it: what the autopilot's messages say, and the validated
state the controller flies from.

:meth:`Telemetry.take` files every message from the autopilot (position, landed state,
parameters, command acknowledgements, motor outputs, text); :meth:`Telemetry.state` turns an
ATTITUDE_QUATERNION and the latest position into a :class:`~companion.types.VehicleState`, or
nothing when the position is stale (older than ``failsafe.stale_s`` at the attitude's time)
or the state fails validation (NaN, a non-unit quaternion): those are counted and logged at
most once a second. Times are the vehicle's (``time_boot_ms``), never the wall clock.

A link that reorders (a radio, Wi-Fi, a UDP path with jitter) delivers some messages after
newer ones of the same kind. A position, attitude or motor-output message older than the
newest already taken is dropped and counted (``out_of_order``): flown, an old attitude would
give a setpoint for a past state, and an old position paired with a newer attitude would put
a step backwards into the estimators' integrals.
"""

from __future__ import annotations

import logging
import math

import numpy as np

from companion.daemon.autopilots import AutopilotProfile
from companion.daemon.flight_config import FlightConfig
from companion.mavlink import mavlink
from companion.types import NonFiniteError, VehicleState

log = logging.getLogger(__name__)

AUTOPILOT_COMPONENT = 1
STREAM_CHECK_S = 3.0  # vehicle time after the first state by which every stream must arrive
LANDED, IN_AIR = 1, 2  # MAV_LANDED_STATE


REORDER_WINDOW_S = 1.0  # older by up to this: reordered; by more: a new time base (a reboot)


def _reordered(t: float, newest: float) -> bool:
    """``t`` is older than ``newest`` by less than REORDER_WINDOW_S: a message that a link
    delivered late. A larger jump back is a new time base (an autopilot that rebooted, a
    32-bit microsecond clock that wrapped) and is taken."""
    return newest - REORDER_WINDOW_S < t < newest


class Telemetry:
    """The latest of each kind of message from the autopilot, and who it is."""

    def __init__(self, config: FlightConfig, counters: dict[str, int],
                 profile: AutopilotProfile | None = None) -> None:
        self.config = config
        self.counters = counters
        self.rotor_count = config.belief.rotor_count
        self.profile = profile
        self.target: int | None = None  # the autopilot's system id, from its first HEARTBEAT
        self.p = self.v = self.outputs = None
        self.p_t = -math.inf
        self.mode = ""
        self.armed = False
        self.landed_state = 0
        self.seen: set[str] = set()
        self.params: dict[str, float] = {}
        self.acks: dict[int, int] = {}  # command → last result, cleared on each phase change
        self.t_now = 0.0  # vehicle time of the last state
        self._state_t = -math.inf  # the attitude time flown last (reordering check)
        self.outputs_t_us = -1  # time_usec of the motor outputs taken
        self._stale_since: float | None = None
        self._last_rejection_log = -math.inf
        self._streams_from: float | None = None  # the first state's time
        self._streams_checked = False

    def from_autopilot(self, msg) -> bool:
        """Whether ``msg`` comes from the autopilot flown (its component, its system)."""
        return msg.get_srcComponent() == AUTOPILOT_COMPONENT and (
            self.target is None or msg.get_srcSystem() == self.target)

    def take(self, msg, phase: str) -> None:
        """File a message that is not a HEARTBEAT or an ATTITUDE_QUATERNION."""
        kind = msg.get_type()
        if kind == "LOCAL_POSITION_NED":
            t = msg.time_boot_ms / 1000.0
            if _reordered(t, self.p_t):
                self.counters["out_of_order"] += 1
                return
            self.p = np.array([msg.x, msg.y, msg.z])
            self.v = np.array([msg.vx, msg.vy, msg.vz])
            self.p_t = msg.time_boot_ms / 1000.0
        elif kind == "EXTENDED_SYS_STATE":
            self.landed_state = msg.landed_state
        elif kind == "PARAM_VALUE":
            self.params[msg.param_id] = msg.param_value
        elif kind == "COMMAND_ACK":
            self.acks[msg.command] = msg.result
            if msg.result not in (0, 5):  # accepted, in progress
                log.warning("autopilot refused command %d (result %d) in phase %s",
                            msg.command, msg.result, phase)
        elif kind == "STATUSTEXT":
            log.info("autopilot: %s", msg.text)
        elif self.profile is not None and kind == self.profile.outputs_message:
            t_us = msg.time_usec  # SERVO_OUTPUT_RAW's wraps (32 bits): a jump back, accepted
            if _reordered(t_us * 1e-6, self.outputs_t_us * 1e-6):
                self.counters["out_of_order"] += 1
                return
            self.outputs_t_us = t_us
            lo, hi = self.config.motor_output_range or self.profile.output_range
            raw = self.profile.raw_outputs(msg, self.rotor_count)
            if np.all(np.isfinite(raw)):
                self.outputs = (raw - lo) / (hi - lo)
            else:  # fly on; the estimator falls back to the commanded wrench meanwhile
                self.outputs = None
                self.counters["rejected_outputs"] += 1

    def heartbeat(self, msg) -> None:
        """Mode and arming from the autopilot's HEARTBEAT (its profile known)."""
        self.mode = self.profile.mode(msg)
        self.armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)

    def ready(self) -> bool:
        """An attitude can become a state: the autopilot is known and a position came."""
        return self.profile is not None and self.p is not None and self.target is not None

    def state(self, msg) -> tuple[VehicleState | None, float]:
        """The state at an ATTITUDE_QUATERNION, or None, and for how long (s) the position has
        been stale (0 when fresh)."""
        t = msg.time_boot_ms / 1000.0
        if _reordered(t, self._state_t):  # older than the state already flown
            self.counters["out_of_order"] += 1
            return None, 0.0
        self._state_t = self.t_now = t
        self._check_streams(t)
        if t - self.p_t > self.config.failsafe.stale_s + 1e-9:  # times are whole milliseconds
            self.counters["stale_states"] += 1
            if self._stale_since is None:
                self._stale_since = t
            return None, t - self._stale_since
        self._stale_since = None
        try:
            return VehicleState(t, self.p, self.v, [msg.q1, msg.q2, msg.q3, msg.q4],
                                [msg.rollspeed, msg.pitchspeed, msg.yawspeed],
                                landed=self.landed_state == LANDED,
                                motor_outputs=self.outputs), 0.0
        except (NonFiniteError, ValueError) as exc:
            self.counters["rejected_states"] += 1
            if t - self._last_rejection_log >= 1.0:  # at most once a second in the log
                self._last_rejection_log = t
                log.warning("state rejected at t = %.3f s (%d so far): %s", t,
                            self.counters["rejected_states"], exc)
            return None, 0.0

    def _check_streams(self, t: float) -> None:
        if self._streams_from is None:
            self._streams_from = t
        elif not self._streams_checked and t - self._streams_from > STREAM_CHECK_S:
            missing = [m for m in ("LOCAL_POSITION_NED", "EXTENDED_SYS_STATE",
                                   self.profile.outputs_message) if m not in self.seen]
            if missing:
                log.warning("requested telemetry not arriving: %s", ", ".join(missing))
            self._streams_checked = True
