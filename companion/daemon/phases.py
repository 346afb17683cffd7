"""The daemon's flight phases: from a goal (``takeoff``, ``fly``, ``land``, ``hold``, by the
command line or the local API) to the commands that get the autopilot there, one step per
state:

    idle → checking (parameters) → guided (ArduPilot) → arming → takeoff → airborne
         → prestream (PX4: setpoints stream before OFFBOARD) → entering → fly → landing → idle

(``holding`` after a hand-back to the autopilot's hold, ``connect`` and ``lost`` without an
autopilot link, ``done`` at the end of a one-shot flight.) A command without effect is sent
again every ``RETRY_S`` of vehicle time; acknowledgements are forgotten at each phase change.
When the autopilot leaves external control (its failsafe, a pilot, a ground station) control
is never taken back on its own, nor after the link is lost and comes back: a new start is
needed. A link gap before anything was armed or controlled only delays the flight asked for.
"""

from __future__ import annotations

import logging
import math
from enum import StrEnum
from typing import Callable

from companion.daemon.autopilots import ProfileError
from companion.daemon.flight_config import FlightConfig, FlightPlan
from companion.daemon.outbox import Outbox
from companion.daemon.telemetry import IN_AIR, LANDED, Telemetry
from companion.mavlink import mavlink
from companion.types import VehicleState

log = logging.getLogger(__name__)



class Phase(StrEnum):
    """The daemon's phases (a str each: ``status()["phase"]``, the run log and the logs show
    its name, and a phase compares equal to it)."""
    CONNECT = "connect"
    LOST = "lost"
    IDLE = "idle"
    CHECKING = "checking"
    GUIDED = "guided"
    ARMING = "arming"
    TAKEOFF = "takeoff"
    AIRBORNE = "airborne"
    PRESTREAM = "prestream"
    ENTERING = "entering"
    FLY = "fly"
    LANDING = "landing"
    HOLDING = "holding"
    DONE = "done"


RETRY_S = 1.0  # vehicle time before a command without effect is sent again
PARAM_TIMEOUT_S = 5.0
DISARM_AFTER_S = 4.0  # on the ground in ``landing`` this long, the daemon disarms itself
# Phases in which the daemon has armed the vehicle or has (or is taking) control: a link lost
# in one of them ends the request, and control never resumes on its own. Before them (idle,
# checking, guided: nothing armed, no setpoint) a gap only delays the flight asked for.
ENGAGED_PHASES = (Phase.ARMING, Phase.TAKEOFF, Phase.AIRBORNE, Phase.PRESTREAM, Phase.ENTERING,
                  Phase.FLY, Phase.LANDING, Phase.HOLDING)
CONTROLLING_PHASES = (Phase.PRESTREAM, Phase.ENTERING, Phase.FLY, Phase.AIRBORNE, Phase.TAKEOFF)


class FlightPhases:
    def __init__(self, config: FlightConfig, telemetry: Telemetry, outbox: Outbox,
                 one_shot: bool, on_fly: Callable[[], None],
                 flown_to_plan: Callable[[], bool] = lambda: True) -> None:
        self.config = config
        self.tm = telemetry
        self.out = outbox
        self.one_shot = one_shot
        self.on_fly = on_fly  # called as control starts (the divergence check begins afresh)
        # Whether the flight so far was flown as planned (no divergence reset on the way):
        # ``completed`` says the plan was flown, not merely that its time ran out.
        self.flown_to_plan = flown_to_plan
        self.plan: FlightPlan | None = config.plan
        self.phase, self.phase_t = Phase.CONNECT, 0.0
        self.goal: str | None = "fly" if (one_shot and config.plan is not None) else None
        self.t_fly = 0.0
        self.plan_elapsed_s = 0.0
        self.completed = False
        self.refusal: str | None = None
        self.home_z = 0.0
        self._last_sent = -math.inf
        self._touchdown_t: float | None = None
        self._lost_in: str | None = None  # the phase in which the link was last lost
        self._version_waived = False  # no AUTOPILOT_VERSION came: flown without it

    # -- requests -------------------------------------------------------------------------------
    def request(self, goal: str, plan: FlightPlan | None = None) -> str | None:
        """Ask for ``takeoff``, ``fly`` (``start``), ``pause``, ``abort``, ``land`` or ``hold``;
        returns why it cannot be done now, or None."""
        if plan is not None:
            if self.phase == Phase.FLY:
                return "cannot load a trajectory while flying one (pause or abort first)"
            self.plan, self.plan_elapsed_s, self.completed = plan, 0.0, False
            return None
        if self.phase in (Phase.CONNECT, Phase.LOST):
            return f"no autopilot link (phase {self.phase})"
        if goal == "fly" and self.plan is None:
            return "no trajectory loaded"
        if goal in ("pause", "abort", "hold", "land"):
            if goal == "abort":
                self.plan_elapsed_s = 0.0
            self.hand_back("land" if goal == "land" else "hold", f"{goal} requested")
            return None
        self.goal = goal
        return None

    # -- the link -------------------------------------------------------------------------------
    def autopilot_heard(self) -> None:
        """A HEARTBEAT from the autopilot: leave ``connect`` or ``lost``."""
        if self.phase == Phase.CONNECT:
            self.phase = Phase.IDLE
        elif self.phase == Phase.LOST and self._lost_in in ENGAGED_PHASES:
            log.warning("autopilot link back (mode %s, %s): not resuming control without a "
                        "new start command", self.tm.mode,
                        "armed" if self.tm.armed else "disarmed")
            self.phase = Phase.DONE if self.one_shot else Phase.IDLE
        elif self.phase == Phase.LOST:
            # It may have rebooted meanwhile: streams and parameters are asked for again.
            log.info("autopilot link back (mode %s, %s): carrying on from the checks",
                     self.tm.mode, "armed" if self.tm.armed else "disarmed")
            self.out.request_streams()
            self.phase = Phase.IDLE

    def link_lost(self) -> None:
        if self.phase in ENGAGED_PHASES:
            log.warning("autopilot link lost in phase %s: no setpoints; control will not resume "
                        "without a new start command", self.phase)
            self.goal = None
        else:  # nothing armed or controlled yet: the flight asked for still stands
            log.warning("autopilot link lost in phase %s, before arming: the %s goes on from "
                        "its checks when the autopilot is back", self.phase,
                        f"'{self.goal}' request" if self.goal else "service")
        self._lost_in = self.phase
        self.phase = Phase.LOST

    def _version_missing(self) -> bool:
        """The flight depends on the firmware's release (PX4 in torque mode) and it is not
        known yet (nor given up on after PARAM_TIMEOUT_S)."""
        return (self.tm.version is None and not self._version_waived
                and self.tm.profile.needs_version(self.config.mode))

    def _checks_pass(self) -> bool:
        """The parameters and the firmware's release (when known) allow the flight; else it is
        refused. Checked before every arming, whichever came first: the answers or the request
        (a reply that beat the first state to the daemon once skipped the check)."""
        prof = self.tm.profile
        try:
            prof.check_params(self.tm.params)
            if self.tm.version is not None:
                prof.check_version(self.tm.version, self.config.mode)
        except ProfileError as exc:
            self.refuse(str(exc))
            return False
        return True

    # -- the machine ------------------------------------------------------------------------------
    def go(self, phase: Phase, t: float) -> None:
        log.info("t = %.2f s: %s -> %s", t, self.phase, phase)
        self.phase, self.phase_t = phase, t
        self._last_sent = -math.inf
        self._touchdown_t = None
        self.tm.acks.clear()

    def accepted(self, cmd: int) -> bool:
        return self.tm.acks.get(cmd) == mavlink.MAV_RESULT_ACCEPTED

    def retry(self, t: float, cmd: int | None = None) -> bool:
        """True once per RETRY_S in the current phase while ``cmd`` has not been accepted:
        time to (re)send it."""
        if cmd is not None and self.accepted(cmd):
            return False
        if t - self._last_sent >= RETRY_S:
            self._last_sent = t
            return True
        return False

    def advance(self, t: float, state: VehicleState) -> None:
        """One step toward the goal at the state of vehicle time ``t``: the current phase's
        step (STEPS; the phases without one wait on the link, :meth:`heard`)."""
        step = STEPS.get(self.phase)
        if step is not None:
            step(self, t, state)

    # -- one step per phase: (vehicle time, state) each, moving on with go() ---------------
    def _idle(self, t: float, state: VehicleState) -> None:
        prof = self.tm.profile
        if self.goal not in ("takeoff", "fly"):
            return
        if (any(name not in self.tm.params for name in prof.checked_params)
                or self._version_missing()):
            self.go(Phase.CHECKING, t)
        elif not self._checks_pass():
            return  # refused
        elif not self.tm.armed:
            self.go(Phase.GUIDED if prof.modes_before_arming else Phase.ARMING, t)
        elif self.tm.landed_state == IN_AIR:
            self.go(Phase.AIRBORNE, t)

    def _checking(self, t: float, state: VehicleState) -> None:
        prof = self.tm.profile
        missing = [n for n in prof.checked_params if n not in self.tm.params]
        if not missing and self._version_missing() and t - self.phase_t > PARAM_TIMEOUT_S:
            log.warning("no AUTOPILOT_VERSION within %g s: flying %s mode without "
                        "knowing the firmware's release", PARAM_TIMEOUT_S, self.config.mode)
            self._version_waived = True
        if not missing and not self._version_missing():
            if not self._checks_pass():
                return
            if prof.checked_params:
                log.info("autopilot parameters: %s", ", ".join(
                    f"{n} = {self.tm.params[n]:g}" for n in prof.checked_params))
            self.go(Phase.IDLE, t)
        elif missing and t - self.phase_t > PARAM_TIMEOUT_S:
            self.refuse(f"no answer for parameter(s) {', '.join(missing)} within "
                        f"{PARAM_TIMEOUT_S:g} s")
        elif self.retry(t):
            for name in missing:
                self.out.read_param(name)
            if self._version_missing():
                self.out.request_version()

    def _guided(self, t: float, state: VehicleState) -> None:
        if self.tm.mode == "external":
            self.go(Phase.ARMING, t)
        elif self.retry(t):
            self.out.set_mode("external")

    def _arming(self, t: float, state: VehicleState) -> None:
        if self.tm.armed:
            self.home_z = float(state.p_ned_m[2])
            self.go(Phase.TAKEOFF, t)
        elif self.retry(t):
            self.out.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)

    def _takeoff(self, t: float, state: VehicleState) -> None:
        prof = self.tm.profile
        altitude = self.home_z - float(state.p_ned_m[2])
        if not self.tm.armed:
            self.go(Phase.IDLE, t)  # disarmed (timeout, a pilot): ask again from the start
        elif (t - self.phase_t > RETRY_S and self.tm.landed_state == IN_AIR
              and prof.takeoff_done(self.tm.mode, altitude, self.config.takeoff_altitude_m)):
            self.go(Phase.AIRBORNE, t)
        elif self.tm.landed_state != IN_AIR and self.retry(t, mavlink.MAV_CMD_NAV_TAKEOFF):
            self.out.command(mavlink.MAV_CMD_NAV_TAKEOFF,
                             *prof.takeoff_params(self.config.takeoff_altitude_m))

    def _airborne(self, t: float, state: VehicleState) -> None:
        if self.goal == "fly":
            self.go(Phase.PRESTREAM, t)

    def _prestream(self, t: float, state: VehicleState) -> None:
        if t - self.phase_t >= self.tm.profile.prestream_s:
            self.go(Phase.ENTERING, t)

    def _entering(self, t: float, state: VehicleState) -> None:
        # Control starts with the accepted mode change: the heartbeat that shows the new
        # mode comes up to a second later, and the vehicle flies our setpoints meanwhile.
        if self.tm.mode == "external" or self.accepted(mavlink.MAV_CMD_DO_SET_MODE):
            self.tm.mode = "external"
            self.t_fly = t - self.plan_elapsed_s
            self.on_fly()
            self.go(Phase.FLY, t)
        elif t - self.phase_t > 3 * RETRY_S:
            self.go(Phase.PRESTREAM, t)  # refused (no stream yet?): stream again, then ask
        elif self.retry(t):
            self.out.set_mode("external")

    def _fly(self, t: float, state: VehicleState) -> None:
        self.plan_elapsed_s = t - self.t_fly
        if self.plan_elapsed_s >= self.plan.duration_s:
            self.completed = self.flown_to_plan()
            if not self.completed:
                log.warning("trajectory ended, not flown to plan (the estimates diverged "
                            "and were reset on the way): completed is false")
            self.hand_back(self.config.on_complete, "trajectory complete")
        elif self.tm.mode != "external":
            log.warning("autopilot left external control at t = %.2f s (mode %s): "
                        "stopping, not taking control back", t, self.tm.mode)
            self.goal = None
            self.go(Phase.DONE if self.one_shot else Phase.AIRBORNE, t)
        elif not self.tm.armed:
            # Disarmed with the mode left as it was: PX4's land detector on a vehicle
            # that sank to the ground (a sagging pack), a pilot's kill switch. Setpoints
            # to a disarmed vehicle, and estimates learnt on the ground, would be wrong.
            log.warning("vehicle disarmed at t = %.2f s in external control: stopping, "
                        "not arming it again", t)
            self.goal = None
            self.go(Phase.DONE if self.one_shot else Phase.IDLE, t)

    def _landing(self, t: float, state: VehicleState) -> None:
        if not self.tm.armed:
            self.go(Phase.DONE if self.one_shot else Phase.IDLE, t)
        elif self.tm.landed_state == LANDED:
            if self._touchdown_t is None:
                self._touchdown_t = t
            elif t - self._touchdown_t > DISARM_AFTER_S and self.retry(t):
                # The autopilot's own auto-disarm is off or slow: disarm on the ground.
                self.out.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0)
        elif self.tm.mode != "land" and self.retry(t):
            self.out.set_mode("land")

    def _holding(self, t: float, state: VehicleState) -> None:
        if self.one_shot:
            self.go(Phase.DONE, t)
        elif self.tm.mode == "hold" or t - self.phase_t > 3 * RETRY_S:
            self.go(Phase.AIRBORNE if self.tm.landed_state == IN_AIR else Phase.IDLE, t)

    def refuse(self, why: str) -> None:
        self.refusal = why
        self.goal = None
        log.error("refusing to fly: %s", why)
        self.phase = Phase.DONE if self.one_shot else Phase.IDLE

    def stop(self, how: str, why: str) -> None:
        """The daemon stops (a signal, the API): the vehicle handed back (``how``: hold or
        land) if we were in control, then ``done``."""
        self.hand_back(how, why)
        self.phase = Phase.DONE

    def snapshot(self) -> dict:
        """The phases' part of the daemon's status, as of now."""
        return {"phase": self.phase, "goal": self.goal, "completed": self.completed,
                "plan_elapsed_s": self.plan_elapsed_s, "refusal": self.refusal}

    def hand_back(self, how: str, why: str) -> None:
        """Give the vehicle back to the autopilot's hold (or land) when we were (about to be)
        in control; ``how`` is ``hold`` or ``land``."""
        if self.tm.target is None or self.tm.profile is None:
            return
        self.goal = None
        if self.phase in CONTROLLING_PHASES:
            self.out.set_mode(how)
            log.warning("%s: %s commanded in phase %s", why, how, self.phase)
            self.go(Phase.LANDING if how == "land" else Phase.HOLDING, self.tm.t_now)
        elif why and self.phase not in (Phase.IDLE, Phase.DONE):
            log.warning("%s in phase %s", why, self.phase)


# What each phase does at a state (FlightPhases.advance); connect, lost and done wait.
STEPS = {
    Phase.IDLE: FlightPhases._idle,
    Phase.CHECKING: FlightPhases._checking,
    Phase.GUIDED: FlightPhases._guided,
    Phase.ARMING: FlightPhases._arming,
    Phase.TAKEOFF: FlightPhases._takeoff,
    Phase.AIRBORNE: FlightPhases._airborne,
    Phase.PRESTREAM: FlightPhases._prestream,
    Phase.ENTERING: FlightPhases._entering,
    Phase.FLY: FlightPhases._fly,
    Phase.LANDING: FlightPhases._landing,
    Phase.HOLDING: FlightPhases._holding,
}
