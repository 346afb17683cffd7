"""The companion service: adaptive outer loops flying a PX4 or ArduPilot autopilot.

It identifies as the onboard computer (MAV_COMP_ID_ONBOARD_COMPUTER, HEARTBEAT at 1 Hz), asks
for the telemetry it needs with SET_MESSAGE_INTERVAL (and says which streams do not arrive),
and runs a state machine toward the requested goal (``takeoff``, ``fly``, ``land``, ``hold``,
from the command line's flight or the local API):

    idle → checking (parameters) → guided (ArduPilot) → arming → takeoff → airborne
         → prestream (PX4: setpoints stream before OFFBOARD) → entering → fly → landing → idle

The loop is event-driven on ATTITUDE_QUATERNION and uses the vehicle's timestamps as its
clock, never the wall clock, so it runs the same at any simulation speed and answers every
state message (which a lockstep vehicle needs). In ``fly`` each state gives one setpoint:
rate mode (SET_ATTITUDE_TARGET: body rates from :mod:`companion.control.rate_mode`,
normalised thrust through the thrust curve) or torque mode (SET_ACTUATOR_CONTROL_TARGET).

Safety (:mod:`companion.safety`): no setpoint from a state that fails validation (NaN, a
non-unit quaternion: rejected, counted, logged) or whose position is older than ``stale_s``;
stale for ``grace_s`` in control, the vehicle is handed back (``on_stop``: hold or land).
Limits on every setpoint, the geofence and the divergence check act in ``fly``. When the
autopilot leaves external control (its failsafe, a pilot, a ground station) the service never
takes control back on its own, nor after the link is lost and comes back: a new start
command is needed. A link gap before the service has armed or taken control (``connect`` to
``guided``) only delays the flight asked for: when the autopilot is back, the service asks for
its streams and checks its parameters again, and goes on. While no autopilot is heard it says
so every few seconds. Estimates go out as NAMED_VALUE_FLOAT (EST_MASS, EST_JXX, EST_JYY,
EST_JZZ, EST_EXCIT, EST_COMX/EST_COMY for the centre of mass; EST_FDN/FDE/FDD for the
disturbance force of backstepping) at
``estimate_rate_hz``, to the API's subscribers and to the log.
"""

from __future__ import annotations

import asyncio
import logging
import math
import pickle
import signal
import time
from pathlib import Path

import numpy as np

from companion.allocation import torque_authority
from companion.autopilots import PROFILES, AutopilotProfile, ProfileError, profile_for_heartbeat
from companion.compiled import kernel_signatures, report_compiled_in_flight
from companion.config import ConfigError
from companion.control.rate_mode import body_rate_setpoint
from companion.flight_config import FlightConfig, FlightPlan
from companion.link import MavlinkLink
from companion.mavlink import mavlink
from companion.runlog import RunLog
from companion.trajectory import Hover, YawMotion, compile_kernels
from companion.types import GRAVITY_M_S2, NonFiniteError, VehicleState

log = logging.getLogger(__name__)

COMPONENT_ID = mavlink.MAV_COMP_ID_ONBOARD_COMPUTER
AUTOPILOT_COMPONENT = 1
STOP_POLL_S = 0.1  # wall time between checks for a stop request while no message comes
RETRY_S = 1.0  # vehicle time before a command without effect is sent again
PARAM_TIMEOUT_S = 5.0
STREAM_CHECK_S = 3.0  # vehicle time after the requests by which every stream must arrive
WARM_UP_STEPS = 1000  # 4 s at 250 Hz: every compiled path of the controllers runs once
IN_AIR = 2
DISARM_AFTER_S = 4.0  # on the ground in ``landing`` this long, the service disarms itself
WRENCH_SOURCES = {"reported": "the reported motor outputs",
                  "commanded": "the commanded wrench through the motor model (no motor "
                               "outputs reported)",
                  "none": "the thrust only (no motor outputs reported in rate mode: inertia "
                          "learning holds)"}
WAITING_LOG_S = 5.0  # wall time between "waiting for the autopilot" lines
# Phases in which the service has armed the vehicle or has (or is taking) control: a link lost
# in one of them ends the request, and control never resumes on its own. Before them (idle,
# checking, guided: nothing armed, no setpoint) a gap only delays the flight asked for.
ENGAGED_PHASES = ("arming", "takeoff", "airborne", "prestream", "entering", "fly", "landing",
                  "holding")
STATE_FILE_VERSION = 2  # 2: the ICL state holds full inertia and the centre of mass


class CompanionService:
    """Connect, check, take off, fly offboard, hand back; driven by goals."""

    def __init__(self, link: MavlinkLink, config: FlightConfig, autopilot: str = "auto",
                 run_log: RunLog | None = None, one_shot: bool = True) -> None:
        self.link = link
        self.config = config
        self.run_log = run_log
        link.recorder = run_log
        self.controller = config.new_controller()
        self.belief = config.belief
        self.profile: AutopilotProfile | None = (None if autopilot == "auto"
                                                 else PROFILES[autopilot]())
        if self.profile is not None and config.mode == "torque" and not self.profile.torque_mode:
            raise ConfigError(f"mode: torque: {self.profile.name} takes no torque setpoints; "
                              f"use mode: rate")
        self.authority = torque_authority(self.belief)
        self.one_shot = one_shot
        self.plan: FlightPlan | None = config.plan
        self.target: int | None = None
        self.phase, self.phase_t = "connect", 0.0
        self.goal: str | None = "fly" if (one_shot and config.plan is not None) else None
        self.t_fly = 0.0
        self.plan_elapsed_s = 0.0
        self.completed = False
        self.refusal: str | None = None
        self.stop_requested = False
        self.params: dict[str, float] = {}
        self.acks: dict[int, int] = {}  # command → last result, cleared on each phase change
        self.counters = {"rejected_states": 0, "rejected_outputs": 0, "stale_states": 0,
                         "setpoints": 0, "divergences": 0, "link_losses": 0}
        self._error_sq_sum, self._error_count = 0.0, 0  # for the RMSE: a daemon keeps no lists
        self.last_error_m = math.nan
        self.subscribers: list[asyncio.Queue] = []
        # telemetry
        self.p = self.v = self.outputs = None
        self.p_t = -math.inf
        self.mode = ""
        self.armed = False
        self.landed_state = 0
        self.home_z = 0.0
        self.seen: set[str] = set()
        self._stale_since: float | None = None
        self._touchdown_t: float | None = None
        self._next_estimate = 0.0
        self._last_sent = -math.inf
        self._last_rejection_log = -math.inf
        self._streams_from: float | None = None  # the first state's time
        self._streams_checked = False
        self._divergence = config.failsafe.divergence()
        self.t_now = 0.0  # vehicle time of the last state
        self._last_heard = None
        self._lost_in: str | None = None  # the phase in which the link was last lost
        self._last_wait_log = -math.inf
        self._warm_signatures: frozenset | None = None  # kernels loaded by the warm-up
        self._wrench_source: str | None = None

    # -- requests (command line, API, signals) -------------------------------------------------
    def request(self, goal: str, plan: FlightPlan | None = None) -> str | None:
        """Ask for ``takeoff``, ``fly`` (``start``), ``pause``, ``abort``, ``land`` or ``hold``;
        returns why it cannot be done now, or None."""
        if plan is not None:
            if self.phase == "fly":
                return "cannot load a trajectory while flying one (pause or abort first)"
            self.plan, self.plan_elapsed_s, self.completed = plan, 0.0, False
            return None
        if self.phase in ("connect", "lost"):
            return f"no autopilot link (phase {self.phase})"
        if goal == "fly" and self.plan is None:
            return "no trajectory loaded"
        if goal in ("pause", "abort", "hold", "land"):
            if goal == "abort":
                self.plan_elapsed_s = 0.0
            self._hand_back("land" if goal == "land" else "hold", f"{goal} requested")
            return None
        self.goal = goal
        return None

    def request_stop(self) -> None:
        """Ctrl-C / SIGTERM: hand the vehicle back (``on_stop``) at the next state, then stop."""
        self.stop_requested = True

    def status(self) -> dict:
        est = self.controller.estimates()
        return {"phase": self.phase, "goal": self.goal, "autopilot": getattr(self.profile, "name", None),
                "mode": self.mode, "armed": self.armed, "completed": self.completed,
                "plan_elapsed_s": self.plan_elapsed_s, "refusal": self.refusal,
                "tracking_error_m": None if math.isnan(self.last_error_m) else self.last_error_m,
                "estimates": _estimates_dict(est), "counters": dict(self.counters),
                "streams_seen": sorted(self.seen),
                "run_dir": None if self.run_log is None else str(self.run_log.dir)}

    # -- state persistence ------------------------------------------------------------------------
    def save_state(self, path: str | Path) -> None:
        """The controller's estimates and history stack, for ``--warm-start``."""
        with open(path, "wb") as f:
            pickle.dump({"version": STATE_FILE_VERSION, "kind": self.controller.kind,
                         "rotors": self.belief.rotor_count, "state": self.controller.state}, f)

    def load_state(self, path: str | Path) -> None:
        try:
            with open(path, "rb") as f:
                data = pickle.load(f)
        except (OSError, pickle.UnpicklingError, EOFError, AttributeError) as exc:
            raise ConfigError(f"--warm-start {path}: cannot load: {exc}") from None
        if not isinstance(data, dict) or data.get("version") != STATE_FILE_VERSION:
            raise ConfigError(f"--warm-start {path}: not a companion state file")
        if data["kind"] != self.controller.kind or data["rotors"] != self.belief.rotor_count:
            raise ConfigError(f"--warm-start {path}: saved by a {data['kind']} controller on "
                              f"{data['rotors']} rotors, this is {self.controller.kind} on "
                              f"{self.belief.rotor_count}")
        self.controller.state = data["state"]

    # -- outgoing -----------------------------------------------------------------------------------
    def _command(self, cmd: int, *params: float) -> None:
        p = list(params) + [0.0] * (7 - len(params))
        self.link.send(mavlink.MAVLink_command_long_message(self.target, AUTOPILOT_COMPONENT,
                                                            cmd, 0, *p))

    def _set_mode(self, kind: str) -> None:
        self._command(mavlink.MAV_CMD_DO_SET_MODE, *self.profile.set_mode(kind))

    def say(self, severity: int, text: str) -> None:
        """A STATUSTEXT to the vehicle (forwarded to ground stations) and the log."""
        log.log(logging.WARNING if severity <= mavlink.MAV_SEVERITY_WARNING else logging.INFO,
                "%s", text)
        self.link.send(mavlink.MAVLink_statustext_message(severity, text[:50].encode()))

    def _estimates(self, t: float) -> None:
        if t < self._next_estimate:  # every state passes here: decide before building anything
            return
        est = self.controller.estimates()
        if est is None:
            return
        self._next_estimate = t + 1.0 / self.config.estimate_rate_hz
        if est.wrench_source != self._wrench_source:
            log.info("estimates learn from %s", WRENCH_SOURCES.get(est.wrench_source,
                                                                  est.wrench_source))
            self._wrench_source = est.wrench_source
        ms = int(round(t * 1000))
        values = [("EST_MASS", est.mass_kg)]
        if est.inertia_kg_m2 is not None:
            values += [("EST_JXX", est.inertia_kg_m2[0]), ("EST_JYY", est.inertia_kg_m2[1]),
                       ("EST_JZZ", est.inertia_kg_m2[2])]
        if est.excitation_inertia is not None:
            values.append(("EST_EXCIT", est.excitation_inertia))
        if est.com_offset_xy_frd_m is not None:  # m, FRD, from the rotor-plane centre
            values += list(zip(("EST_COMX", "EST_COMY"), est.com_offset_xy_frd_m))
        if est.disturbance_force_ned_n is not None:  # backstepping's b̂ (N, NED)
            values += list(zip(("EST_FDN", "EST_FDE", "EST_FDD"), est.disturbance_force_ned_n))
        for name, value in values:
            if value is not None:
                self.link.send(mavlink.MAVLink_named_value_float_message(ms, name.encode(),
                                                                         float(value)))
        if self.subscribers:
            event = {"t_s": t, "phase": self.phase, "estimates": _estimates_dict(est),
                     "tracking_error_m": None if math.isnan(self.last_error_m)
                     else self.last_error_m}
            for queue in self.subscribers:
                if not queue.full():
                    queue.put_nowait(event)

    async def _heartbeats(self) -> None:
        while True:
            self.link.send(mavlink.MAVLink_heartbeat_message(
                mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                mavlink.MAV_STATE_ACTIVE, 3))
            await asyncio.sleep(1.0)

    # -- the run ------------------------------------------------------------------------------------
    def warm_up(self) -> None:
        """Run the controller on a made-up hover and restore its state.

        The compiled kernels load (or, in a fresh checkout, compile for seconds) on first
        use; doing that before connecting keeps the first real update from stalling a
        lockstep vehicle, whose guard would then treat the companion as silent. It blocks:
        call it before anything else (the API) listens; :meth:`run` calls it otherwise.
        """
        started = time.perf_counter()
        compile_kernels()  # every trajectory kind: a plan may come later, by the API
        saved = self.controller.state
        outputs = np.full(self.belief.rotor_count, 0.5)
        traj = self.plan.trajectory if self.plan is not None else Hover([0.0, 0.0, -1.0],
                                                                           YawMotion())
        for k in range(WARM_UP_STEPS):  # long enough to fill, select and check history windows
            t = k * 0.004
            ref = traj.reference(t)
            # On the plan, with some rotation, so that every regression is excited and the
            # stacks reach their selection and change checks; on the ground first (adaptation
            # frozen), then a stretch without motor outputs (the commanded-wrench path).
            wobble = 0.05 * math.sin(2.0 * t)
            # Arrays and lists as _tick builds them (numba compiles per argument type).
            state = VehicleState(t, np.array(ref.p_ned_m), ref.flat_ned[1] + wobble,
                                 [math.cos(wobble), math.sin(wobble), 0.0, 0.0],
                                 [wobble, -wobble, 2.0 * wobble], landed=k < WARM_UP_STEPS // 20,
                                 motor_outputs=None if k % 500 > 400 else outputs)
            cmd = self.controller.update(t, state, ref)
            if cmd.q_sp_ned_frd is not None:
                self._body_rates(state, cmd)
            if k % 50 == 49:
                self.controller.estimates()  # as the status stream reads them in flight
        self.controller.state = saved
        self._warm_signatures = kernel_signatures()
        log.debug("warm-up done in %.1f s", time.perf_counter() - started)

    async def run(self) -> dict:
        """Run until the one-shot flight ends, or until stopped; returns a summary."""
        if self._warm_signatures is None:
            self.warm_up()
        warm = self._warm_signatures
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGINT, signal.SIGTERM):
            try:
                loop.add_signal_handler(sig, self.request_stop)
            except (NotImplementedError, RuntimeError):  # not the main thread
                pass
        await self.link.open()
        log.info("link open: %s (warm-up done)", self.link.url)
        self._last_heard = loop.time()
        heartbeat = asyncio.create_task(self._heartbeats())
        try:
            while self.phase != "done":
                try:
                    msg = await asyncio.wait_for(self.link.queue.get(), STOP_POLL_S)
                except asyncio.TimeoutError:
                    msg = None
                if self.stop_requested:
                    self._hand_back(self.config.failsafe.on_stop, "stop requested")
                    self.phase = "done"
                    break
                if msg is not None:
                    self._last_heard = loop.time()
                    self._handle(msg)
                elif (self.phase not in ("connect", "lost")
                      and loop.time() - self._last_heard > self.config.failsafe.link_timeout_s):
                    self._link_lost()
                if self.phase in ("connect", "lost") and \
                        loop.time() - self._last_wait_log >= WAITING_LOG_S:
                    self._last_wait_log = loop.time()
                    log.info("waiting for a HEARTBEAT on %s%s", self.link.url,
                             "" if self.phase == "connect" else " (link lost)")
        finally:
            heartbeat.cancel()
            self.link.close()
            if self.run_log is not None:
                self.run_log.close()
            report_compiled_in_flight(warm, "companion run")
        est = self.controller.estimates()
        rmse = (math.sqrt(self._error_sq_sum / self._error_count) if self._error_count
                else None)
        return {"completed": self.completed, "refusal": self.refusal, "tracking_rmse_m": rmse,
                "dropped_messages": self.link.dropped, **self.counters,
                "mass": None if est is None else est.mass_kg,
                "inertia": None if est is None or est.inertia_kg_m2 is None
                else [float(x) for x in est.inertia_kg_m2],
                "com_offset_xy_m": None if est is None or est.com_offset_xy_frd_m is None
                else [float(x) for x in est.com_offset_xy_frd_m]}

    def _link_lost(self) -> None:
        self.counters["link_losses"] += 1
        if self.phase in ENGAGED_PHASES:
            log.warning("autopilot link lost in phase %s: no setpoints; control will not resume "
                        "without a new start command", self.phase)
            self.goal = None
        else:  # nothing armed or controlled yet: the flight asked for still stands
            log.warning("autopilot link lost in phase %s, before arming: the %s goes on from "
                        "its checks when the autopilot is back", self.phase,
                        f"'{self.goal}' request" if self.goal else "service")
        self._lost_in = self.phase
        self.phase = "lost"

    # -- incoming -------------------------------------------------------------------------------------
    def _handle(self, msg) -> None:
        kind = msg.get_type()
        if msg.get_srcComponent() != AUTOPILOT_COMPONENT or (
                self.target is not None and msg.get_srcSystem() != self.target):
            return
        self.seen.add(kind)
        if kind == "HEARTBEAT":
            self._heartbeat(msg)
        elif kind == "LOCAL_POSITION_NED":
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
                            msg.command, msg.result, self.phase)
        elif kind == "STATUSTEXT":
            log.info("autopilot: %s", msg.text)
        elif kind == "ATTITUDE_QUATERNION":
            if self.profile is not None and self.p is not None and self.target is not None:
                self._tick(msg)
        elif self.profile is not None and kind == self.profile.outputs_message:
            lo, hi = self.config.motor_output_range or self.profile.output_range
            raw = self.profile.raw_outputs(msg, self.belief.rotor_count)
            if np.all(np.isfinite(raw)):
                self.outputs = (raw - lo) / (hi - lo)
            else:  # fly on; the estimator falls back to the commanded wrench meanwhile
                self.outputs = None
                self.counters["rejected_outputs"] += 1

    def _heartbeat(self, msg) -> None:
        if self.profile is None:
            self.profile = profile_for_heartbeat(msg)
            if self.profile is None:
                log.warning("unknown autopilot type %d in HEARTBEAT: waiting", msg.autopilot)
                return
            log.info("autopilot: %s (--autopilot auto)", self.profile.name)
            if self.config.mode == "torque" and not self.profile.torque_mode:
                self._refuse(f"{self.profile.name} takes no torque setpoints; use mode: rate")
                return
        if self.target is None:
            self.target = msg.get_srcSystem()
            # A component of the vehicle: it takes the vehicle's system id (MAVLink's rule).
            self.link.mav.srcSystem = self.target
            self._request_streams()
        if msg.autopilot != self.profile.autopilot_id:
            log.warning("HEARTBEAT says autopilot %d, flying it as %s", msg.autopilot,
                        self.profile.name)
        self.mode = self.profile.mode(msg)
        self.armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        if self.phase == "connect":
            self.phase = "idle"
        elif self.phase == "lost" and self._lost_in in ENGAGED_PHASES:
            log.warning("autopilot link back (mode %s, %s): not resuming control without a "
                        "new start command", self.mode, "armed" if self.armed else "disarmed")
            self.phase = "done" if self.one_shot else "idle"
        elif self.phase == "lost":
            # It may have rebooted meanwhile: streams and parameters are asked for again.
            log.info("autopilot link back (mode %s, %s): carrying on from the checks",
                     self.mode, "armed" if self.armed else "disarmed")
            self._request_streams()
            self.phase = "idle"

    def _request_streams(self) -> None:
        """The telemetry the service needs, and its parameter checks made again."""
        for mid, hz in self.profile.stream_ids.items():
            self._command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mid, 1e6 / hz)
        for name in self.profile.checked_params:
            self.params.pop(name, None)

    def _tick(self, msg) -> None:
        t = msg.time_boot_ms / 1000.0
        self.t_now = t
        fs = self.config.failsafe
        if self._streams_from is None:
            self._streams_from = t
        elif not self._streams_checked and t - self._streams_from > STREAM_CHECK_S:
            missing = [m for m in ("LOCAL_POSITION_NED", "EXTENDED_SYS_STATE",
                                   self.profile.outputs_message) if m not in self.seen]
            if missing:
                log.warning("requested telemetry not arriving: %s", ", ".join(missing))
            self._streams_checked = True
        if t - self.p_t > fs.stale_s + 1e-9:  # times are whole milliseconds
            self.counters["stale_states"] += 1
            if self._stale_since is None:
                self._stale_since = t
            if self.phase == "fly" and t - self._stale_since > fs.grace_s:
                self._hand_back(fs.on_stop, "position telemetry stale")
            return
        self._stale_since = None
        try:
            state = VehicleState(t, self.p, self.v, [msg.q1, msg.q2, msg.q3, msg.q4],
                                 [msg.rollspeed, msg.pitchspeed, msg.yawspeed],
                                 landed=self.landed_state == 1, motor_outputs=self.outputs)
        except (NonFiniteError, ValueError) as exc:
            self.counters["rejected_states"] += 1
            if t - self._last_rejection_log >= 1.0:  # at most once a second in the log
                self._last_rejection_log = t
                log.warning("state rejected at t = %.3f s (%d so far): %s", t,
                            self.counters["rejected_states"], exc)
            return
        self._advance(t, state)
        if self.phase == "fly":
            self._fly(t, state)
        elif self.phase in ("prestream", "entering") and self.profile.prestream_s > 0:
            self._send_hover(t)
        self._estimates(t)

    # -- the state machine ------------------------------------------------------------------------
    def _go(self, phase: str, t: float) -> None:
        log.info("t = %.2f s: %s -> %s", t, self.phase, phase)
        self.phase, self.phase_t = phase, t
        self._last_sent = -math.inf
        self._touchdown_t = None
        self.acks.clear()

    def _accepted(self, cmd: int) -> bool:
        return self.acks.get(cmd) == mavlink.MAV_RESULT_ACCEPTED

    def _retry(self, t: float, cmd: int | None = None) -> bool:
        """True once per RETRY_S in the current phase while ``cmd`` has not been accepted:
        time to (re)send it."""
        if cmd is not None and self._accepted(cmd):
            return False
        if t - self._last_sent >= RETRY_S:
            self._last_sent = t
            return True
        return False

    def _advance(self, t: float, state: VehicleState) -> None:
        ph, prof = self.phase, self.profile
        if ph == "idle" and self.goal in ("takeoff", "fly"):
            if any(name not in self.params for name in prof.checked_params):
                self._go("checking", t)
            elif not self.armed:
                self._go("guided" if prof.modes_before_arming else "arming", t)
            elif self.landed_state == IN_AIR:
                self._go("airborne", t)
        elif ph == "checking":
            missing = [n for n in prof.checked_params if n not in self.params]
            if not missing:
                try:
                    prof.check_params(self.params)
                except ProfileError as exc:
                    self._refuse(str(exc))
                    return
                log.info("autopilot parameters: %s", ", ".join(
                    f"{n} = {self.params[n]:g}" for n in prof.checked_params))
                self._go("idle", t)
            elif t - self.phase_t > PARAM_TIMEOUT_S:
                self._refuse(f"no answer for parameter(s) {', '.join(missing)} within "
                             f"{PARAM_TIMEOUT_S:g} s")
            elif self._retry(t):
                for name in missing:
                    self.link.send(mavlink.MAVLink_param_request_read_message(
                        self.target, AUTOPILOT_COMPONENT, name.encode(), -1))
        elif ph == "guided":
            if self.mode == "external":
                self._go("arming", t)
            elif self._retry(t):
                self._set_mode("external")
        elif ph == "arming":
            if self.armed:
                self.home_z = float(state.p_ned_m[2])
                self._go("takeoff", t)
            elif self._retry(t):
                self._command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        elif ph == "takeoff":
            altitude = self.home_z - float(state.p_ned_m[2])
            if not self.armed:
                self._go("idle", t)  # disarmed (timeout, a pilot): ask again from the start
            elif (t - self.phase_t > RETRY_S and self.landed_state == IN_AIR
                  and prof.takeoff_done(self.mode, altitude, self.config.takeoff_altitude_m)):
                self._go("airborne", t)
            elif self.landed_state != IN_AIR and self._retry(t, mavlink.MAV_CMD_NAV_TAKEOFF):
                self._command(mavlink.MAV_CMD_NAV_TAKEOFF,
                              *prof.takeoff_params(self.config.takeoff_altitude_m))
        elif ph == "airborne":
            if self.goal == "fly":
                self._go("prestream", t)
        elif ph == "prestream" and t - self.phase_t >= prof.prestream_s:
            self._go("entering", t)
        elif ph == "entering":
            # Control starts with the accepted mode change: the heartbeat that shows the new
            # mode comes up to a second later, and the vehicle flies our setpoints meanwhile.
            if self.mode == "external" or self._accepted(mavlink.MAV_CMD_DO_SET_MODE):
                self.mode = "external"
                self.t_fly = t - self.plan_elapsed_s
                self._divergence = self.config.failsafe.divergence()
                self._go("fly", t)
            elif t - self.phase_t > 3 * RETRY_S:
                self._go("prestream", t)  # refused (no stream yet?): stream again, then ask
            elif self._retry(t):
                self._set_mode("external")
        elif ph == "fly":
            self.plan_elapsed_s = t - self.t_fly
            if self.plan_elapsed_s >= self.plan.duration_s:
                self.completed = True
                self._hand_back(self.config.on_complete, "trajectory complete")
            elif self.mode != "external":
                log.warning("autopilot left external control at t = %.2f s (mode %s): "
                            "stopping, not taking control back", t, self.mode)
                self.goal = None
                self._go("done" if self.one_shot else "airborne", t)
        elif ph == "landing":
            if not self.armed:
                self._go("done" if self.one_shot else "idle", t)
            elif self.landed_state == 1:
                if self._touchdown_t is None:
                    self._touchdown_t = t
                elif t - self._touchdown_t > DISARM_AFTER_S and self._retry(t):
                    # The autopilot's own auto-disarm is off or slow: disarm on the ground.
                    self._command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0)
            elif self.mode != "land" and self._retry(t):
                self._set_mode("land")
        elif ph == "holding":
            if self.one_shot:
                self._go("done", t)
            elif self.mode == "hold" or t - self.phase_t > 3 * RETRY_S:
                self._go("airborne" if self.landed_state == IN_AIR else "idle", t)

    def _refuse(self, why: str) -> None:
        self.refusal = why
        self.goal = None
        log.error("refusing to fly: %s", why)
        self.phase = "done" if self.one_shot else "idle"

    def _hand_back(self, how: str, why: str) -> None:
        """Give the vehicle back to the autopilot's hold (or land) when we were (about to be)
        in control; ``how`` is ``hold`` or ``land``."""
        if self.target is None or self.profile is None:
            return
        self.goal = None
        if self.phase in ("prestream", "entering", "fly", "airborne", "takeoff"):
            self._set_mode(how)
            log.warning("%s: %s commanded in phase %s", why, how, self.phase)
            self._go("landing" if how == "land" else "holding", self.t_now)
        elif why and self.phase not in ("idle", "done"):
            log.warning("%s in phase %s", why, self.phase)

    # -- flying ----------------------------------------------------------------------------------
    def _send_hover(self, t: float) -> None:
        """The stream PX4 wants before OFFBOARD (level, hover thrust), ignored until then.
        Nothing is streamed outside these phases and the flight: a vehicle switched to
        OFFBOARD by someone else while the service is not flying must refuse it."""
        ms = int(round(t * 1000))
        hover = self.config.thrust_curve.normalised(
            self.controller_mass() * GRAVITY_M_S2)
        if self.config.mode == "rate":
            self.link.send(self.profile.rates_message(self.target, ms, np.zeros(3), hover))
        else:
            self.link.send(self.profile.torque_message(self.target, ms, [0.0, 0.0, 0.0, hover]))

    def controller_mass(self) -> float:
        est = self.controller.estimates()
        return est.mass_kg if est is not None and est.mass_kg is not None else self.belief.mass_kg

    def _fly(self, t: float, state: VehicleState) -> None:
        cfg, lim = self.config, self.config.limits
        ref = self.plan.trajectory.reference(t - self.t_fly)
        cmd = self.controller.update(t, state, ref)
        error = float(np.linalg.norm(state.p_ned_m - ref.p_ned_m))
        self.last_error_m = error
        self._error_sq_sum += error * error
        self._error_count += 1
        if cfg.geofence is not None and (why := cfg.geofence.breached(state.p_ned_m)):
            self.say(mavlink.MAV_SEVERITY_CRITICAL, why)
            self._hand_back(cfg.failsafe.on_stop, why)
            return
        if self._divergence.diverged(t, error):
            self.counters["divergences"] += 1
            if self._divergence.events >= 2:
                self.say(mavlink.MAV_SEVERITY_CRITICAL, "EST diverged twice: handing back")
                self._hand_back(cfg.failsafe.on_stop, "divergence")
                return
            self.say(mavlink.MAV_SEVERITY_WARNING, "EST diverged: estimates reset to belief")
            if hasattr(self.controller, "reset"):
                self.controller.reset()
        ms = int(round(t * 1000))
        thrust = lim.thrust(cfg.thrust_curve.normalised(cmd.thrust_n))
        if cfg.mode == "rate":
            rates = self._body_rates(state, cmd)
            self.link.send(self.profile.rates_message(self.target, ms, rates, thrust))
            sent = (thrust, *rates)
        else:
            moments = np.clip(cmd.moment_frd_nm / self.authority, -1.0, 1.0)
            self.link.send(self.profile.torque_message(self.target, ms, [*moments, thrust]))
            sent = (thrust, *moments)
        self.counters["setpoints"] += 1
        if self.run_log is not None:
            self.run_log.row(t, self.phase, state.p_ned_m, ref.p_ned_m, sent,
                             self.controller.estimates())


    def _body_rates(self, state: VehicleState, cmd) -> np.ndarray:
        """Rate mode: the body-rate setpoint toward the (tilt-limited) attitude setpoint."""
        lim = self.config.limits
        ff = cmd.rate_ff_frd_rad_s if cmd.rate_ff_frd_rad_s is not None else np.zeros(3)
        return body_rate_setpoint(state.q_ned_frd, lim.tilt(cmd.q_sp_ned_frd), ff,
                                  self.config.attitude_gains, lim.max_rate_frd_rad_s)


def _estimates_dict(est) -> dict | None:
    if est is None:
        return None
    return {"mass_kg": est.mass_kg,
            "inertia_kg_m2": None if est.inertia_kg_m2 is None
            else [float(x) for x in est.inertia_kg_m2],
            "excitation_inertia": est.excitation_inertia, "excitation_mass": est.excitation_mass,
            "disturbance_force_ned_n": None if est.disturbance_force_ned_n is None
            else [float(x) for x in est.disturbance_force_ned_n],
            "com_offset_xy_frd_m": None if est.com_offset_xy_frd_m is None
            else [float(x) for x in est.com_offset_xy_frd_m],
            "inertia_products_kg_m2": None if est.inertia_products_kg_m2 is None
            else [float(x) for x in est.inertia_products_kg_m2],
            "wrench_source": est.wrench_source}
