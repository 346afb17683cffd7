"""The vehicle as the daemon sees it: what the autopilot's messages say, and the validated
state the controller flies from.

:meth:`Telemetry.take` files every message from the autopilot (position, landed state,
parameters, command acknowledgements, motor outputs, text); :meth:`Telemetry.state` turns an
ATTITUDE_QUATERNION and the latest position into a :class:`~companion.types.VehicleState`, or
nothing when the position is stale (older than ``failsafe.stale_s`` at the attitude's time)
or the state fails validation (NaN, a non-unit quaternion): those are counted and logged at
most once a second. Times are the vehicle's (``time_boot_ms``), never the wall clock.

A message with a non-finite value or an out-of-range enum moves nothing: it is counted
(``rejected_*``) before its time or its values are taken.

A link that reorders (a radio, Wi-Fi, a UDP path with jitter) delivers some messages after
newer ones of the same kind; they are counted (``out_of_order``). An attitude older than the
state flown last gets no setpoint (it is a past the vehicle has left); it, and late
positions and motor outputs, still go into their place in time for the estimators, which
learn from every state in time order once the link has delivered what belongs to it
(:mod:`companion.daemon.learning`).

Each state pairs its attitude with what belongs to its time, not with whatever came last:
the newest position stamped at or before the attitude, and as motor outputs what the
autopilot held over the interval since the state before
(:mod:`companion.daemon.output_history`; an interval whose reports were lost is marked
incomplete and left out by the estimators). Each fresh state also measures the link's delay
(:mod:`companion.daemon.latency`).
"""

from __future__ import annotations

import logging
import math
import time
from collections import deque

import numpy as np

from companion.daemon.autopilots import AutopilotProfile
from companion.daemon.battery import VoltageCompensation, speed_scaled_outputs
from companion.daemon.flight_config import FlightConfig
from companion.daemon.latency import LinkLatency
from companion.daemon.learning import LearningTimeline
from companion.daemon.output_history import HISTORY, OutputHistory
from companion.mavlink import mavlink
from companion.types import NonFiniteError, VehicleState

log = logging.getLogger(__name__)

AUTOPILOT_COMPONENT = 1
STREAM_CHECK_S = 3.0  # vehicle time after the first state by which every stream must arrive
LANDED, IN_AIR = 1, 2  # MAV_LANDED_STATE
MAX_LANDED_STATE = 4  # MAV_LANDED_STATE_LANDING: above it, not a landed state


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
        self.vehicle_type = self.autopilot_field = -1  # and that HEARTBEAT's type, autopilot
        self.p = self.v = self.outputs = None
        self.velocity = config.velocity_source.build()  # None: LOCAL_POSITION_NED's velocity
        # The reference the controller flies at a time (set by the service), for the velocity
        # observer; None outside control (the observer then only filters the positions).
        self.reference_at = None
        self.p_t = -math.inf
        self.mode = ""
        self.armed = False
        self.landed_state = 0
        self.seen: set[str] = set()
        self.params: dict[str, float] = {}
        self.voltage = VoltageCompensation(config.voltage_compensation,
                                           config.reference_voltage_v)
        self.version: tuple[int, int, int] | None = None  # the firmware's, AUTOPILOT_VERSION
        self.acks: dict[int, int] = {}  # command → last result, cleared on each phase change
        self.t_now = 0.0  # vehicle time of the last state
        self._state_t = -math.inf  # the attitude time flown last (reordering check)
        self.outputs_t_us = -1  # time_usec of the newest motor outputs taken
        # Recent positions (t, p, v) and motor-output reports, each in time order, to pair a
        # state with what belongs to its time.
        self._positions: deque = deque(maxlen=HISTORY)
        self.output_history = OutputHistory()
        self.learning = LearningTimeline()  # the states in time order, for the estimators
        self.latency = LinkLatency()
        self.horizon_s = 0.0  # how far ahead to predict the last state (daemon.latency)
        self._fresh = None  # (t, t_prev, state) of the last state built for control
        self._stale_since: float | None = None
        self._last_rejection_log = -math.inf  # wall clock: only to rate-limit the log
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
            self._take_position(msg)
        elif kind == "AUTOPILOT_VERSION":
            word = int(msg.flight_sw_version)
            version = ((word >> 24) & 0xFF, (word >> 16) & 0xFF, (word >> 8) & 0xFF)
            if version != self.version:
                log.info("autopilot firmware: v%s", ".".join(map(str, version)))
            self.version = version
        elif kind == "EXTENDED_SYS_STATE":
            if 0 <= msg.landed_state <= MAX_LANDED_STATE:
                self.landed_state = msg.landed_state
            else:
                self.counters["rejected_messages"] += 1
        elif kind == "PARAM_VALUE":
            if math.isfinite(msg.param_value):
                self.params[msg.param_id] = msg.param_value
                self.voltage.take_params(self.params, self.armed)
            else:
                self.counters["rejected_messages"] += 1
        elif kind == "SYS_STATUS":
            self.voltage.take_voltage(self.t_now, msg.voltage_battery)
        elif kind == "COMMAND_ACK":
            if msg.result >= mavlink.MAV_RESULT_ENUM_END:
                self.counters["rejected_messages"] += 1
                return
            self.acks[msg.command] = msg.result
            if msg.result not in (0, 5):  # accepted, in progress
                log.warning("autopilot refused command %d (result %d) in phase %s",
                            msg.command, msg.result, phase)
        elif kind == "STATUSTEXT":
            if 0 <= msg.severity <= mavlink.MAV_SEVERITY_DEBUG:
                log.info("autopilot: %s", msg.text)
            else:
                self.counters["rejected_messages"] += 1
        elif self.profile is not None and kind == self.profile.outputs_message:
            self._take_outputs(msg)

    def _take_position(self, msg) -> None:
        # With velocity_source other than reported, the message's velocity is not read (a
        # motion-capture setup may leave it NaN): the fix's velocity is estimated from positions.
        values = ((msg.x, msg.y, msg.z) if self.velocity is not None else
                  (msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz))
        if not all(map(math.isfinite, values)):  # never replaces a good position
            self.counters["rejected_positions"] += 1
            return
        t = msg.time_boot_ms / 1000.0
        p = np.array(values[:3])
        if self.velocity is None:
            v = np.array(values[3:])
        elif _reordered(t, self.p_t):  # a late fix: the newest estimate
            v = np.zeros(3) if self.v is None else self.v
        else:
            if t < self.p_t:  # a new time base: the estimator anew
                self.velocity = self.config.velocity_source.build()
            ref = None if self.reference_at is None else self.reference_at(t)
            v = self.velocity.estimate(t, p, p if ref is None else ref.p_ned_m,
                                       np.zeros(3) if ref is None else ref.v_ned_m_s)
        if _reordered(t, self.p_t):  # not flown; into its place for the estimators
            self.counters["out_of_order"] += 1
            self._late(t)
            kept = self._positions
            i = len(kept)
            while i > 0 and kept[i - 1][0] > t:
                i -= 1
            if i > 0 and kept[i - 1][0] != t:  # (older than all kept: of no use)
                if len(kept) == kept.maxlen:
                    kept.popleft()
                    i -= 1
                kept.insert(i, (t, p, v))
            return
        if t < self.p_t:  # a new time base: positions of the old one are void
            self._positions.clear()
        self.p, self.v, self.p_t = p, v, t
        self._positions.append((t, p, v))

    def _take_outputs(self, msg) -> None:
        lo, hi = self.config.motor_output_range or self.profile.output_range
        raw = self.profile.raw_outputs(msg, self.rotor_count)
        if not np.all(np.isfinite(raw)):  # as if lost: the estimators leave its time out
            self.counters["rejected_outputs"] += 1
            return
        # At the speed they give on the pack as it is now (companion.daemon.battery).
        motor = self.config.belief.motor
        outputs = speed_scaled_outputs((raw - lo) / (hi - lo), self.voltage.supply_ratio,
                                       motor.speed_min_rad_s, motor.speed_max_rad_s)
        t_us = msg.time_usec  # SERVO_OUTPUT_RAW's wraps (32 bits): a jump back, accepted
        t = t_us * 1e-6
        late = _reordered(t, self.outputs_t_us * 1e-6)
        if late:
            self.counters["out_of_order"] += 1
            self._late(t)
            if t <= min(self._state_t, self.learning.t_learnt):  # every use of it is past
                return
        if not late and t_us < self.outputs_t_us:  # a new time base (reboot, wrap)
            self.output_history.clear()
        self.output_history.add(t, outputs)
        if not late:
            self.outputs_t_us = t_us
            self.outputs = outputs

    def _position_at(self, t: float):
        """(time, position, velocity): the newest position stamped at or before ``t`` (else
        the oldest kept: a vehicle that stamps positions after attitudes)."""
        for entry in reversed(self._positions):
            if entry[0] <= t + 1e-9:
                return entry
        return self._positions[0] if self._positions else (self.p_t, self.p, self.v)

    def heartbeat(self, msg) -> None:
        """Mode and arming from the autopilot's HEARTBEAT (its profile known)."""
        self.mode = self.profile.mode(msg)
        armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        if armed and not self.armed:
            self.voltage.take_params(self.params, True)
        self.armed = armed

    def snapshot(self) -> dict:
        """The autopilot as the telemetry knows it, for the daemon's status, as of now."""
        return {"autopilot": getattr(self.profile, "name", None),
                "autopilot_version": None if self.version is None
                else ".".join(map(str, self.version)),
                "mode": self.mode, "armed": self.armed, "streams_seen": sorted(self.seen)}

    def ready(self) -> bool:
        """An attitude can become a state: the autopilot is known and a position came."""
        return self.profile is not None and self.p is not None and self.target is not None

    def _late(self, t: float) -> None:
        """A message stamped ``t`` arrived: how far behind the newest state, for learning."""
        if t < self._state_t:
            self.learning.note_late(self._state_t - t, self._state_t)

    def queue_for_learning(self, msg) -> None:
        """An ATTITUDE_QUATERNION for the estimators only (a newer one is flown)."""
        if self.valid_attitude(msg):
            self.learning.add(msg.time_boot_ms / 1000.0, msg)

    def valid_attitude(self, msg) -> bool:
        """Finite, with a unit quaternion (VehicleState's rule); else counted and logged at
        most once a second. Checked before its time is taken: a bad message moves nothing."""
        q = (msg.q1, msg.q2, msg.q3, msg.q4)
        w = (msg.rollspeed, msg.pitchspeed, msg.yawspeed)
        if all(map(math.isfinite, q + w)) and abs(math.sqrt(sum(c * c for c in q)) - 1) <= 1e-3:
            return True
        self.counters["rejected_states"] += 1
        if time.monotonic() - self._last_rejection_log >= 1.0:
            self._last_rejection_log = time.monotonic()
            log.warning("state rejected (%d so far): attitude %s, rates %s",
                        self.counters["rejected_states"], q, w)
        return False

    def settled_states(self) -> list[VehicleState]:
        """The states the estimators can now learn from, oldest first (see
        :mod:`companion.daemon.learning`); positions stale or states invalid are left out."""
        out = []
        for t, t_prev, msg in self.learning.settled(self._state_t):
            if self._fresh is not None and self._fresh[:2] == (t, t_prev):
                out.append(self._fresh[2])  # a clean link: the state just flown
                continue
            p_t, p, v = self._position_at(t)
            if t - p_t > self.config.failsafe.stale_s + 1e-9:
                continue
            try:
                out.append(self._paired(t, t_prev, msg, p, v))
            except (NonFiniteError, ValueError):
                continue  # counted and logged where it was flown
        return out

    def _paired(self, t: float, t_prev: float, msg, p, v) -> VehicleState:
        outputs, complete = self.output_history.over(t_prev, t)
        return VehicleState(t, p, v, [msg.q1, msg.q2, msg.q3, msg.q4],
                            [msg.rollspeed, msg.pitchspeed, msg.yawspeed],
                            landed=self.landed_state == LANDED, motor_outputs=outputs,
                            motor_outputs_complete=complete)

    def state(self, msg) -> tuple[VehicleState | None, float]:
        """The state at an ATTITUDE_QUATERNION, or None, and for how long (s) the position has
        been stale (0 when fresh). Every attitude, flown or late, is queued for learning."""
        if not self.valid_attitude(msg):
            return None, 0.0
        t = msg.time_boot_ms / 1000.0
        self.learning.add(t, msg)
        if _reordered(t, self._state_t):  # older than the state already flown
            self.counters["out_of_order"] += 1
            self._late(t)
            return None, 0.0
        t_prev = self._state_t
        self._state_t = self.t_now = t
        received = getattr(msg, "_received", None)
        self.horizon_s = (self.latency.on_state(t, received)
                          if received is not None and self.config.predict_delay else 0.0)
        self._check_streams(t)
        p_t, p, v = self._position_at(t)
        if t - p_t > self.config.failsafe.stale_s + 1e-9:  # times are whole milliseconds
            self.counters["stale_states"] += 1
            if self._stale_since is None:
                self._stale_since = t
            return None, t - self._stale_since
        self._stale_since = None
        try:
            state = self._paired(t, t_prev, msg, p, v)
            self._fresh = (t, t_prev, state)  # learnt from as it is, when it settles at once
            return state, 0.0
        except (NonFiniteError, ValueError) as exc:
            self.counters["rejected_states"] += 1
            if time.monotonic() - self._last_rejection_log >= 1.0:  # once a second at most
                self._last_rejection_log = time.monotonic()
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
