"""The companion service: adaptive outer loops flying a PX4 or ArduPilot autopilot.

It identifies as the onboard computer (MAV_COMP_ID_ONBOARD_COMPUTER, HEARTBEAT at 1 Hz), asks
for the telemetry it needs with SET_MESSAGE_INTERVAL (and says which streams do not arrive),
and flies toward the goal asked for (the command line's flight or the local API). The
service is the composition of one module per job:

- :mod:`~companion.daemon.telemetry`: messages in, a validated :class:`VehicleState` out;
- :mod:`~companion.daemon.phases`: goals, phases, retries (the state machine);
- :mod:`~companion.daemon.control_step`: in ``fly``, controller, safety, one setpoint out;
- :mod:`~companion.daemon.publisher`: estimates out (NAMED_VALUE_FLOAT, API events);
- :mod:`~companion.daemon.outbox`: commands, mode changes, parameter reads, text.

The loop is event-driven on ATTITUDE_QUATERNION and uses the vehicle's timestamps as its
clock, never the wall clock, so it runs the same at any simulation speed and answers every
state message (which a lockstep vehicle needs); the wall clock only times the link (no
message for ``failsafe.link_timeout_s``: lost). Safety (:mod:`companion.daemon.safety`): no
setpoint from a state that fails validation or whose position is older than ``stale_s``;
stale for ``grace_s`` in control, the vehicle is handed back (``on_stop``: hold or land).
"""

from __future__ import annotations

import asyncio
import dataclasses
import logging
import math
import os
import pickle
import time
from pathlib import Path

import numpy as np

from companion.cli_support import stop_on_signals
from companion.compiled import kernel_signatures, report_compiled_in_flight
from companion.config import ConfigError
from companion.daemon.autopilots import PROFILES, AutopilotProfile, profile_for_heartbeat
from companion.daemon.control_step import ControlStep
from companion.daemon.flight_config import FlightConfig, FlightPlan
from companion.daemon.latency import predicted
from companion.daemon.link import MavlinkLink
from companion.daemon.outbox import Outbox
from companion.daemon.phases import FlightPhases, Phase
from companion.daemon.publisher import EstimatePublisher, estimates_dict
from companion.daemon.runlog import RunLog
from companion.daemon.telemetry import Telemetry
from companion.geometry import euler_from_quat
from companion.mavlink import mavlink
from companion.trajectory import Hover, YawMotion, compile_kernels
from companion.types import Command, VehicleState

log = logging.getLogger(__name__)

COMPONENT_ID = mavlink.MAV_COMP_ID_ONBOARD_COMPUTER
STOP_POLL_S = 0.1  # wall time between checks for a stop request while no message comes
WARM_UP_STEPS = 1000  # 4 s at 250 Hz: every compiled path of the controllers runs once
WAITING_LOG_S = 5.0  # wall time between "waiting for the autopilot" lines
STATE_FILE_VERSION = 6  # 2: full inertia and the centre of mass; 3: the ICL state vector;
#                          4: the moment observer's last compensation in it; 5: its sign's
#                          consistency (two means); 6: the rotors' in-plane forces' moment
# The estimates are saved to the run directory this often (vehicle time) in flight, so that
# a daemon killed outright loses at most this much learning (--warm-start from the file).
SAVE_EVERY_S = 5.0
VERSION_REQUESTS = 10  # AUTOPILOT_VERSION asked again at most this many times, one a HEARTBEAT
WAITING_FOR_LINK = (Phase.CONNECT, Phase.LOST)  # no autopilot: nothing to time out
# Setpoints stream before external control is entered: the controller hovers at the plan's
# start (or where it was paused).
STREAMING_PHASES = (Phase.PRESTREAM, Phase.ENTERING)


def _over_tilted(cmd: Command, max_tilt_rad: float) -> Command:
    """``cmd`` with its attitude setpoint tilted 0.2 rad beyond ``max_tilt_rad`` (about x)."""
    half = 0.5 * (max_tilt_rad + 0.2)
    return dataclasses.replace(cmd, q_sp_ned_frd=np.array([math.cos(half), math.sin(half),
                                                           0.0, 0.0]))


class CompanionService:
    """Connect, check, take off, fly offboard, hand back; driven by goals."""

    def __init__(self, link: MavlinkLink, config: FlightConfig, autopilot: str = "auto",
                 run_log: RunLog | None = None, one_shot: bool = True) -> None:
        self.link = link
        self.config = config
        self.controller = config.new_controller()
        self.belief = config.belief
        profile: AutopilotProfile | None = (None if autopilot == "auto"
                                            else PROFILES[autopilot]())
        if profile is not None and config.mode == "torque" and not profile.torque_mode:
            raise ConfigError(f"mode: torque: {profile.name} takes no torque setpoints; "
                              f"use mode: rate")
        self.counters = dict.fromkeys((
            "rejected_states", "rejected_positions", "rejected_outputs", "rejected_heartbeats",
            "rejected_messages", "foreign_messages", "stale_states", "out_of_order",
            "superseded_states", "predicted_states", "setpoints", "divergences",
            "link_losses"), 0)
        self.telemetry = Telemetry(config, self.counters, profile)
        self.telemetry.reference_at = self._reference_at
        link.peer_source = self.telemetry.from_autopilot
        self.outbox = Outbox(link, self.telemetry)
        self.control = ControlStep(config, self.controller, self.telemetry, link, self.outbox,
                                   self.counters)
        self.phases = FlightPhases(config, self.telemetry, self.outbox, one_shot,
                                   self.control.start, lambda: not self.control.diverged)
        self.publisher = EstimatePublisher(link, self.controller, config.estimate_rate_hz)
        self.run_log = run_log
        self.stop_requested = False
        self._last_heard = None
        self._last_wait_log = -math.inf
        self._warm_signatures: frozenset | None = None  # kernels loaded by the warm-up
        self._next_save = SAVE_EVERY_S  # vehicle time of the next periodic estimates save
        self._version_requests = 0

    @property
    def run_log(self) -> RunLog | None:
        return self.control.run_log

    @run_log.setter
    def run_log(self, run_log: RunLog | None) -> None:
        self.control.run_log = run_log
        self.link.recorder = run_log

    # -- requests (command line, API, signals) -------------------------------------------------
    def request(self, goal: str, plan: FlightPlan | None = None) -> str | None:
        """Ask for ``takeoff``, ``fly`` (``start``), ``pause``, ``abort``, ``land`` or ``hold``;
        returns why it cannot be done now, or None."""
        return self.phases.request(goal, plan)

    def request_stop(self) -> None:
        """Ctrl-C / SIGTERM: hand the vehicle back (``on_stop``) at the next state, then stop."""
        self.stop_requested = True

    def status(self) -> dict:
        """What the API's ``/status`` shows: a snapshot of each part's state (the phases',
        the autopilot's as the telemetry knows it, the controller's), taken now."""
        err = self.control.last_error_m
        return {**self.phases.snapshot(), **self.telemetry.snapshot(),
                "tracking_error_m": None if math.isnan(err) else err,
                "estimates": estimates_dict(self.controller.estimates()),
                "counters": dict(self.counters),
                "run_dir": None if self.run_log is None else str(self.run_log.dir)}

    def say(self, severity: int, text: str) -> None:
        """A STATUSTEXT to the vehicle (forwarded to ground stations) and the log."""
        self.outbox.say(severity, text)

    # -- state persistence ------------------------------------------------------------------------
    def save_state(self, path: str | Path) -> None:
        """The controller's estimates and history stack, for ``--warm-start``. Written to a
        temporary file and renamed: a process killed while saving leaves the previous one."""
        path = Path(path)
        partial = path.with_name(path.name + ".partial")
        with open(partial, "wb") as f:
            pickle.dump({"version": STATE_FILE_VERSION, "kind": self.controller.kind,
                         "rotors": self.belief.rotor_count, "state": self.controller.state}, f)
        os.replace(partial, path)

    def load_state(self, path: str | Path) -> None:
        try:
            with open(path, "rb") as f:
                data = pickle.load(f)
        except (OSError, pickle.UnpicklingError, EOFError, AttributeError) as exc:
            raise ConfigError(f"--warm-start {path}: cannot load: {exc}") from None
        if not isinstance(data, dict) or data.get("version") != STATE_FILE_VERSION:
            raise ConfigError(f"--warm-start {path}: not a companion state file of this "
                              f"version ({STATE_FILE_VERSION}; the file says "
                              f"{data.get('version') if isinstance(data, dict) else None})")
        if data["kind"] != self.controller.kind or data["rotors"] != self.belief.rotor_count:
            raise ConfigError(f"--warm-start {path}: saved by a {data['kind']} controller on "
                              f"{data['rotors']} rotors, this is {self.controller.kind} on "
                              f"{self.belief.rotor_count}")
        self.controller.state = data["state"]

    async def _heartbeats(self) -> None:
        while True:
            self.outbox.heartbeat()
            await asyncio.sleep(1.0)

    async def _wakes(self) -> None:
        """A None into an empty queue every STOP_POLL_S: the run loop wakes to check for a
        stop request and a lost link while no message comes."""
        queue = self.link.queue
        while True:
            await asyncio.sleep(STOP_POLL_S)
            if queue.empty():
                queue.put_nowait(None)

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
        plan = self.phases.plan
        traj = plan.trajectory if plan is not None else Hover([0.0, 0.0, -1.0], YawMotion())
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
                # And once beyond the tilt limit: the limited setpoint is built anew (other
                # argument types), the path a first hard manoeuvre takes in flight.
                setpoints = [cmd]
                if k == 0:
                    setpoints.append(_over_tilted(cmd, self.config.limits.max_tilt_rad))
                for c in setpoints:
                    self.control.body_rates(state, c)
                    euler_from_quat(self.config.limits.tilt(c.q_sp_ned_frd))  # attitude mode
            if k % 100 == 0:  # a link with a varying delay flies predicted states
                predicted(state, 0.01)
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
        stop_on_signals(self.request_stop)
        await self.link.open()
        log.info("link open: %s (warm-up done)", self.link.url)
        self._last_heard = loop.time()
        heartbeat = asyncio.create_task(self._heartbeats())
        wakes = asyncio.create_task(self._wakes())
        queue = self.link.queue
        try:
            while self.phases.phase != Phase.DONE:
                # No timed wait per message: its task and timer cost more than the message's
                # handling (a lockstep state comes as three or four datagrams). A queued
                # message is taken without yielding; the loop yields once the queue is empty.
                msg = await queue.get()
                if self.stop_requested:
                    self.phases.stop(self.config.failsafe.on_stop, "stop requested")
                    break
                if msg is not None:
                    self._last_heard = loop.time()
                    self._handle(msg)
                elif (self.phases.phase not in WAITING_FOR_LINK
                      and loop.time() - self._last_heard > self.config.failsafe.link_timeout_s):
                    self._link_lost()
                if self.phases.phase in WAITING_FOR_LINK and \
                        loop.time() - self._last_wait_log >= WAITING_LOG_S:
                    self._last_wait_log = loop.time()
                    log.info("waiting for a HEARTBEAT on %s%s", self.link.url,
                             "" if self.phases.phase == Phase.CONNECT else " (link lost)")
        finally:
            heartbeat.cancel()
            wakes.cancel()
            self.link.close()
            if self.run_log is not None:
                self.run_log.close()
            report_compiled_in_flight(warm, "companion run")
        return self.summary()

    def summary(self) -> dict:
        """What ``companion run`` prints at the end (one JSON object)."""
        est = self.controller.estimates()
        version = self.telemetry.version
        return {"completed": self.phases.completed, "refusal": self.phases.refusal,
                "autopilot_version": None if version is None else ".".join(map(str, version)),
                "tracking_rmse_m": self.control.rmse_m,
                "dropped_messages": self.link.dropped, "bad_frames": self.link.bad_frames,
                "signature_rejects": self.link.signature_rejects, **self.counters,
                "mass": None if est is None else est.mass_kg,
                "inertia": None if est is None or est.inertia_kg_m2 is None
                else [float(x) for x in est.inertia_kg_m2],
                "com_offset_xy_m": None if est is None or est.com_offset_xy_frd_m is None
                else [float(x) for x in est.com_offset_xy_frd_m],
                "battery": self.telemetry.voltage.summary(),
                "mass_sd": None if est is None else est.mass_sd_kg,
                "inertia_sd": None if est is None or est.inertia_sd_kg_m2 is None
                else [float(x) for x in est.inertia_sd_kg_m2]}

    def _link_lost(self) -> None:
        self.counters["link_losses"] += 1
        self.phases.link_lost()

    # -- incoming -------------------------------------------------------------------------------------
    def _handle(self, msg) -> None:
        """One message from the link: the autopilot's, filed; a state, flown."""
        tm = self.telemetry
        if not tm.from_autopilot(msg):
            self.counters["foreign_messages"] += 1  # another system or component
            return
        kind = msg.get_type()
        tm.seen.add(kind)
        if kind == "HEARTBEAT":
            self._heartbeat(msg)
        elif kind == "ATTITUDE_QUATERNION":
            msg = self._freshest(msg)
            if tm.ready():
                self._tick(msg)
        else:
            tm.take(msg, self.phases.phase)

    def _freshest(self, msg):
        """The newest state already received, with everything queued before it filed: a
        daemon that fell behind answers the vehicle's current state, not a backlog of old
        ones (counted as ``superseded_states``). A lockstep vehicle has one state in flight,
        so nothing is superseded there."""
        queue = self.link.queue
        while not queue.empty():
            nxt = queue.get_nowait()
            if nxt is None:  # a wake (_wakes): the message is the news
                continue
            if not self.telemetry.from_autopilot(nxt):
                self.counters["foreign_messages"] += 1
                continue
            kind = nxt.get_type()
            self.telemetry.seen.add(kind)
            if kind == "ATTITUDE_QUATERNION":
                if not self.telemetry.valid_attitude(nxt):
                    continue  # counted; it must not push a good state aside
                self.counters["superseded_states"] += 1
                older, msg = sorted((msg, nxt), key=lambda m: m.time_boot_ms)  # by its stamp
                self.telemetry.queue_for_learning(older)  # not flown, still learnt from
            elif kind == "HEARTBEAT":
                self._heartbeat(nxt)
            else:
                self.telemetry.take(nxt, self.phases.phase)
        return msg

    def _heartbeat(self, msg) -> None:
        tm = self.telemetry
        if tm.target is not None and (msg.type != tm.vehicle_type
                                      or msg.autopilot != tm.autopilot_field
                                      or msg.system_status > mavlink.MAV_STATE_FLIGHT_TERMINATION):
            # A vehicle does not change its kind or autopilot in flight, and MAV_STATE has
            # nine values: a corrupted or forged HEARTBEAT must not move the mode or arming.
            self.counters["rejected_heartbeats"] += 1
            return
        if tm.profile is None:
            tm.profile = profile_for_heartbeat(msg)
            if tm.profile is None:
                log.warning("unknown autopilot type %d in HEARTBEAT: waiting", msg.autopilot)
                return
            log.info("autopilot: %s (--autopilot auto)", tm.profile.name)
            if self.config.mode == "torque" and not tm.profile.torque_mode:
                self.phases.refuse(f"{tm.profile.name} takes no torque setpoints; use mode: rate")
                return
        first = tm.target is None
        if first:
            tm.target = msg.get_srcSystem()
            tm.vehicle_type, tm.autopilot_field = msg.type, msg.autopilot
            # A component of the vehicle: it takes the vehicle's system id (MAVLink's rule).
            self.link.mav.srcSystem = tm.target
            self.outbox.request_streams()
        if msg.autopilot != tm.profile.autopilot_id:
            log.warning("HEARTBEAT says autopilot %d, flying it as %s", msg.autopilot,
                        tm.profile.name)
        tm.heartbeat(msg)
        if tm.version is None and not first and self._version_requests < VERSION_REQUESTS:
            self._version_requests += 1  # asked at the first; a lost answer: again, a while
            self.outbox.request_version()
        self.phases.autopilot_heard()

    def _reference_at(self, t: float):
        """The reference the controller flies at vehicle time ``t`` in this phase, or None
        (not controlling); the velocity observer of a position-only flight reads it."""
        ph = self.phases
        if ph.plan is None:
            return None
        if ph.phase == Phase.FLY:
            return ph.plan.trajectory.reference(t - ph.t_fly)
        if ph.phase in STREAMING_PHASES:
            return ph.plan.trajectory.reference(ph.plan_elapsed_s)
        return None

    def _tick(self, msg) -> None:
        """An ATTITUDE_QUATERNION: the state, the next phase step, the setpoint, estimates."""
        ph, tm = self.phases, self.telemetry
        state, stale_for_s = tm.state(msg)
        t = tm.t_now
        if state is None:
            if ph.phase == Phase.FLY and stale_for_s > self.config.failsafe.grace_s:
                ph.hand_back(self.config.failsafe.on_stop, "position telemetry stale")
            return
        ph.advance(t, state)
        if ph.phase == Phase.FLY:
            traj, t_fly = ph.plan.trajectory, ph.t_fly
            learn = [(s, traj.reference(s.t_s - t_fly)) for s in tm.settled_states()]
            hand_back = self.control.fly(t, state, lambda t_s: traj.reference(t_s - t_fly),
                                         ph.phase, learn)
            if hand_back is not None:
                ph.hand_back(*hand_back)
        else:
            tm.learning.stop()
            if (ph.phase in STREAMING_PHASES and tm.profile.prestream_s > 0
                    and ph.plan is not None):
                self.control.hover(t, state, ph.plan.trajectory.reference(ph.plan_elapsed_s))
        self.publisher.publish(t, ph.phase, self.control.last_error_m)
        if self.run_log is not None and ph.phase == Phase.FLY and t >= self._next_save:
            self._next_save = t + SAVE_EVERY_S
            self.save_state(self.run_log.dir / "estimates.pkl")
