"""The companion service: one flight with an adaptive outer loop against a PX4 autopilot.

This first version flies PX4 in torque mode (SET_ACTUATOR_CONTROL_TARGET group 0, as the SITL
plant accepts): it identifies as the onboard computer (compid 191, HEARTBEAT at 1 Hz), asks
for the telemetry it needs with SET_MESSAGE_INTERVAL, arms, has the autopilot take off, streams
setpoints for a second (PX4 refuses OFFBOARD without a live stream), switches to OFFBOARD,
flies the configured trajectory for ``duration_s`` of vehicle time and hands back to Hold.

The loop is event-driven on ATTITUDE_QUATERNION and uses the vehicle's timestamps as its
clock, never the wall clock, so it runs the same at any simulation speed and answers every
state message (which a lockstep vehicle needs). No setpoint is sent from a state that fails
validation (NaN, a non-unit quaternion: rejected and counted) or whose position is older than
STALE_S; stale for STALE_GRACE_S while in control, the vehicle is handed back to Hold. Commands go out before the setpoint that
answers a state. Estimates are streamed as NAMED_VALUE_FLOAT (EST_MASS, EST_JXX, EST_JYY,
EST_JZZ, EST_EXCIT) at ``estimate_rate_hz``.
"""

from __future__ import annotations

import asyncio
import logging
import signal
from dataclasses import dataclass

import numpy as np

from companion.allocation import torque_authority
from companion.control.base import Controller
from companion.link import MavlinkLink
from companion.mavlink import mavlink
from companion.runlog import RunLog
from companion.trajectory import Trajectory
from companion.types import GRAVITY_M_S2, Airframe, NonFiniteError, VehicleState

log = logging.getLogger(__name__)

COMPONENT_ID = mavlink.MAV_COMP_ID_ONBOARD_COMPUTER
PRESTREAM_S = 1.2
STOP_POLL_S = 0.1
STALE_S = 0.1  # a position older than this (vehicle time) is not flown on
STALE_GRACE_S = 0.5  # then, in control, the vehicle is handed back to Hold  # wall time between checks for a stop request while no message comes
WARM_UP_STEPS = 1000  # 4 s at 250 Hz: every compiled path of the controllers runs once  # PX4: setpoints must stream for about a second before OFFBOARD
LOITER = (4, 3)
OFFBOARD = (6, 0)
STREAMS_HZ = {mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 250.0,
              mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 250.0,
              mavlink.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS: 250.0,
              mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 5.0}


@dataclass
class FlightPlan:
    trajectory: Trajectory
    duration_s: float
    estimate_rate_hz: float = 10.0


@dataclass
class Telemetry:
    p: np.ndarray | None = None
    v: np.ndarray | None = None
    outputs: np.ndarray | None = None
    mode: tuple[int, int] | None = None
    armed: bool = False
    landed_state: int = 0
    p_t: float = float("-inf")  # vehicle time of the position above
    rejected: int = 0
    stale: int = 0


class CompanionService:
    """One flight: connect, arm, take off, fly offboard, hand back."""

    def __init__(self, link: MavlinkLink, controller: Controller, belief: Airframe,
                 plan: FlightPlan, run_log: RunLog | None = None) -> None:
        self.link = link
        self.run_log = run_log
        link.recorder = run_log
        self.controller = controller
        self.belief = belief
        self.plan = plan
        self.authority = torque_authority(belief)
        self.thrust_max = belief.thrust_max_n
        self.hover = belief.mass_kg * GRAVITY_M_S2 / self.thrust_max
        self.tel = Telemetry()
        self.target: int | None = None
        self.phase = "connect"
        self.phase_t = 0.0
        self.t_fly = None
        self._next_estimate = 0.0
        self.errors: list[float] = []
        self.completed = False
        self.stop_requested = False
        self._stale_since: float | None = None

    # -- outgoing -------------------------------------------------------------------------
    def _command(self, cmd: int, *params: float) -> None:
        p = list(params) + [0.0] * (7 - len(params))
        self.link.send(mavlink.MAVLink_command_long_message(self.target, 1, cmd, 0, *p))

    def _controls(self, controls) -> None:
        self.link.send(mavlink.MAVLink_set_actuator_control_target_message(
            0, 0, self.target, 1, [float(c) for c in controls] + [0.0] * 4))

    def _estimates(self, t: float) -> None:
        est = self.controller.estimates()
        if est is None or t < self._next_estimate:
            return
        self._next_estimate = t + 1.0 / self.plan.estimate_rate_hz
        ms = int(t * 1000)
        values = [("EST_MASS", est.mass_kg)]
        if est.inertia_kg_m2 is not None:
            values += [("EST_JXX", est.inertia_kg_m2[0]), ("EST_JYY", est.inertia_kg_m2[1]),
                       ("EST_JZZ", est.inertia_kg_m2[2])]
        if est.excitation_inertia is not None:
            values.append(("EST_EXCIT", est.excitation_inertia))
        for name, value in values:
            if value is not None:
                self.link.send(mavlink.MAVLink_named_value_float_message(ms, name.encode(),
                                                                         float(value)))

    async def _heartbeats(self) -> None:
        while True:
            self.link.send(mavlink.MAVLink_heartbeat_message(
                mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                mavlink.MAV_STATE_ACTIVE, 3))
            await asyncio.sleep(1.0)

    # -- the flight -----------------------------------------------------------------------
    def warm_up(self) -> None:
        """Run the controller once on a made-up hover and restore its state.

        The compiled kernels load (or, in a fresh checkout, compile for seconds) on first
        use; doing that before connecting keeps the first real update from stalling a
        lockstep vehicle, whose guard would then treat the companion as silent.
        """
        saved = self.controller.state
        outputs = np.full(self.belief.rotor_count, 0.5)
        for k in range(WARM_UP_STEPS):  # long enough to fill, select and check history windows
            t = k * 0.004
            state = VehicleState(t, [0.0, 0.0, -1.0], np.zeros(3), [1.0, 0.0, 0.0, 0.0],
                                 np.zeros(3), motor_outputs=outputs)
            self.controller.update(t, state, self.plan.trajectory.reference(t))
        self.controller.state = saved

    def request_stop(self) -> None:
        """Ctrl-C / SIGTERM: hand the vehicle back to Hold at the next state, then stop."""
        self.stop_requested = True

    async def run(self) -> dict:
        """Fly the plan; returns a summary (tracking RMSE, final estimates)."""
        self.warm_up()
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGINT, signal.SIGTERM):
            try:
                loop.add_signal_handler(sig, self.request_stop)
            except (NotImplementedError, RuntimeError):  # not the main thread
                pass
        await self.link.open()
        heartbeat = asyncio.create_task(self._heartbeats())
        try:
            while self.phase != "done":
                try:
                    msg = await asyncio.wait_for(self.link.queue.get(), STOP_POLL_S)
                except asyncio.TimeoutError:
                    msg = None
                if self.stop_requested:
                    self._leave("stop requested")
                    break
                if msg is not None:
                    self._handle(msg)
        finally:
            heartbeat.cancel()
            self.link.close()
            if self.run_log is not None:
                self.run_log.close()
        est = self.controller.estimates()
        rmse = float(np.sqrt(np.mean(np.square(self.errors)))) if self.errors else None
        return {"completed": self.completed, "tracking_rmse_m": rmse,
                "stale_states": self.tel.stale, "dropped_messages": self.link.dropped,
                "mass": None if est is None else est.mass_kg,
                "inertia": None if est is None or est.inertia_kg_m2 is None
                else [float(x) for x in est.inertia_kg_m2], "rejected_states": self.tel.rejected}

    def _handle(self, msg) -> None:
        kind = msg.get_type()
        tel = self.tel
        if kind == "HEARTBEAT" and msg.get_srcComponent() == 1:
            if self.target is None:
                self.target = msg.get_srcSystem()
                for mid, hz in STREAMS_HZ.items():
                    self._command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mid, 1e6 / hz)
            tel.mode = ((msg.custom_mode >> 16) & 0xFF, (msg.custom_mode >> 24) & 0xFF)
            tel.armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        elif kind == "LOCAL_POSITION_NED":
            tel.p = np.array([msg.x, msg.y, msg.z])
            tel.v = np.array([msg.vx, msg.vy, msg.vz])
            tel.p_t = msg.time_boot_ms / 1000.0
        elif kind == "ACTUATOR_OUTPUT_STATUS":
            tel.outputs = np.array(msg.actuator[:msg.active or self.belief.rotor_count])
        elif kind == "EXTENDED_SYS_STATE":
            tel.landed_state = msg.landed_state
        elif kind == "ATTITUDE_QUATERNION" and self.target is not None and tel.p is not None:
            self._tick(msg)

    def _tick(self, msg) -> None:
        t = msg.time_boot_ms / 1000.0
        tel = self.tel
        if t - tel.p_t > STALE_S:
            # No setpoint from stale state; after the grace time in control, hand back.
            tel.stale += 1
            if self._stale_since is None:
                self._stale_since = t
            if self.phase == "fly" and t - self._stale_since > STALE_GRACE_S:
                self._leave("position telemetry stale")
            return
        self._stale_since = None
        try:
            state = VehicleState(t, tel.p, tel.v, [msg.q1, msg.q2, msg.q3, msg.q4],
                                 [msg.rollspeed, msg.pitchspeed, msg.yawspeed],
                                 landed=tel.landed_state == 1, motor_outputs=tel.outputs)
        except (NonFiniteError, ValueError) as exc:
            tel.rejected += 1
            log.warning("state rejected: %s", exc)
            return
        self._advance_phase(t, state)
        if self.phase == "fly":
            ref = self.plan.trajectory.reference(t - self.t_fly)
            cmd = self.controller.update(t, state, ref)
            self.errors.append(float(np.linalg.norm(state.p_ned_m - ref.p_ned_m)))
            if self.run_log is not None:
                self.run_log.row(t, self.phase, state.p_ned_m, ref.p_ned_m,
                                 self.controller.estimates())
            controls = np.concatenate([np.clip(cmd.moment_frd_nm / self.authority, -1, 1),
                                       [min(max(cmd.thrust_n / self.thrust_max, 0.0), 1.0)]])
            self._estimates(t)
        else:
            controls = [0.0, 0.0, 0.0, self.hover]  # ignored outside OFFBOARD; keeps the stream
        self._controls(controls)

    def _advance_phase(self, t: float, state: VehicleState) -> None:
        tel = self.tel
        if self.phase == "connect":
            self._command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
            self.phase, self.phase_t = "arming", t
        elif self.phase == "arming" and tel.armed:
            self._command(mavlink.MAV_CMD_NAV_TAKEOFF)
            self.phase, self.phase_t = "takeoff", t
        elif self.phase == "arming" and t - self.phase_t > 1.0:
            self.phase = "connect"  # the arm command or its effect was lost: ask again
        elif (self.phase == "takeoff" and tel.mode == LOITER and t - self.phase_t > 1.0
              and tel.landed_state == 2):
            self.phase, self.phase_t = "prestream", t
        elif self.phase == "prestream" and t - self.phase_t >= PRESTREAM_S:
            self._command(mavlink.MAV_CMD_DO_SET_MODE, 1, *OFFBOARD)
            self.phase, self.phase_t = "entering", t
        elif self.phase == "entering" and tel.mode == OFFBOARD:
            self.phase, self.t_fly = "fly", t
            log.info("offboard at t = %.2f s", t)
        elif self.phase == "entering" and t - self.phase_t > 2.0:
            self.phase = "prestream"
        elif self.phase == "fly" and t - self.t_fly >= self.plan.duration_s:
            self._command(mavlink.MAV_CMD_DO_SET_MODE, 1, *LOITER)
            self.phase, self.completed = "done", True
        elif self.phase == "fly" and tel.mode != OFFBOARD:
            # The autopilot left OFFBOARD (its failsafe, a pilot, a ground station): never
            # take control back on our own.
            log.warning("autopilot left OFFBOARD at t = %.2f s (mode %s): stopping", t, tel.mode)
            self.phase = "done"

    def _leave(self, why: str) -> None:
        """Give the vehicle back: Hold if we were (about to be) in control, then stop."""
        if self.target is not None and self.phase in ("prestream", "entering", "fly"):
            self._command(mavlink.MAV_CMD_DO_SET_MODE, 1, *LOITER)
        log.warning("%s: vehicle handed back in phase %s", why, self.phase)
        self.phase = "done"
