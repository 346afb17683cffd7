"""One control step in ``fly``: the state and the plan's reference through the controller,
the safety checks, one setpoint message out, one row in the run log.

Rate mode sends SET_ATTITUDE_TARGET (body rates toward the tilt-limited attitude setpoint,
:mod:`companion.control.rate_mode`, and the normalised thrust through the thrust curve);
torque mode SET_ACTUATOR_CONTROL_TARGET (moments normalised by the mixer's authority). The
geofence and the divergence check (:mod:`companion.daemon.safety`) act before anything is
sent: a breach, or a second divergence, asks for the vehicle to be handed back (a first
divergence resets the estimates to the belief). Before OFFBOARD, PX4 wants a stream of
setpoints: :meth:`ControlStep.hover` sends level, hover-thrust ones.
"""

from __future__ import annotations

import math

import numpy as np

from companion.allocation import torque_authority
from companion.control.rate_mode import body_rate_setpoint
from companion.daemon.flight_config import FlightConfig
from companion.daemon.outbox import Outbox
from companion.daemon.telemetry import Telemetry
from companion.mavlink import mavlink
from companion.types import GRAVITY_M_S2, Command, Reference, VehicleState


class ControlStep:
    def __init__(self, config: FlightConfig, controller, telemetry: Telemetry, link,
                 outbox: Outbox, counters: dict[str, int]) -> None:
        self.config = config
        self.controller = controller
        self.tm = telemetry
        self.link = link
        self.out = outbox
        self.counters = counters
        self.authority = torque_authority(config.belief)
        self.run_log = None  # the run directory's log, when there is one
        self.last_error_m = math.nan
        self._error_sq_sum, self._error_count = 0.0, 0  # for the RMSE: a daemon keeps no lists
        self._divergence = config.failsafe.divergence()
        self.diverged = False  # this flight: the estimates were reset on the way

    @property
    def rmse_m(self) -> float | None:
        return (math.sqrt(self._error_sq_sum / self._error_count) if self._error_count
                else None)

    def start(self) -> None:
        """Control begins: the divergence check starts afresh."""
        self._divergence = self.config.failsafe.divergence()
        self.diverged = False

    def fly(self, t: float, state: VehicleState, ref: Reference, phase: str
            ) -> tuple[str, str] | None:
        """The setpoint for ``state``; or (how, why) when the vehicle must be handed back."""
        cfg, lim = self.config, self.config.limits
        cmd = self.controller.update(t, state, ref)
        error = float(np.linalg.norm(state.p_ned_m - ref.p_ned_m))
        self.last_error_m = error
        self._error_sq_sum += error * error
        self._error_count += 1
        if cfg.geofence is not None and (why := cfg.geofence.breached(state.p_ned_m)):
            self.out.say(mavlink.MAV_SEVERITY_CRITICAL, why)
            return cfg.failsafe.on_stop, why
        if self._divergence.diverged(t, error):
            self.counters["divergences"] += 1
            if self._divergence.events >= 2:
                self.out.say(mavlink.MAV_SEVERITY_CRITICAL, "EST diverged twice: handing back")
                return cfg.failsafe.on_stop, "divergence"
            self.diverged = True
            self.out.say(mavlink.MAV_SEVERITY_WARNING, "EST diverged: estimates reset to belief")
            if hasattr(self.controller, "reset"):
                self.controller.reset()
        ms = int(round(t * 1000))
        thrust = lim.thrust(cfg.thrust_curve.normalised(cmd.thrust_n))
        profile, target = self.tm.profile, self.tm.target
        if cfg.mode == "rate":
            rates = self.body_rates(state, cmd)
            self.link.send(profile.rates_message(target, ms, rates, thrust))
            sent = (thrust, *rates)
        else:
            moments = np.clip(cmd.moment_frd_nm / self.authority, -1.0, 1.0)
            self.link.send(profile.torque_message(target, ms, [*moments, thrust]))
            sent = (thrust, *moments)
        self.counters["setpoints"] += 1
        if self.run_log is not None:
            self.run_log.row(t, phase, state.p_ned_m, ref.p_ned_m, sent,
                             self.controller.estimates())
        return None

    def body_rates(self, state: VehicleState, cmd: Command) -> np.ndarray:
        """Rate mode: the body-rate setpoint toward the (tilt-limited) attitude setpoint."""
        lim = self.config.limits
        ff = cmd.rate_ff_frd_rad_s if cmd.rate_ff_frd_rad_s is not None else np.zeros(3)
        return body_rate_setpoint(state.q_ned_frd, lim.tilt(cmd.q_sp_ned_frd), ff,
                                  self.config.attitude_gains, lim.max_rate_frd_rad_s)

    def controller_mass(self) -> float:
        est = self.controller.estimates()
        return (est.mass_kg if est is not None and est.mass_kg is not None
                else self.config.belief.mass_kg)

    def hover(self, t: float) -> None:
        """The stream PX4 wants before OFFBOARD (level, hover thrust), ignored until then.
        Nothing is streamed outside these phases and the flight: a vehicle switched to
        OFFBOARD by someone else while the daemon is not flying must refuse it."""
        ms = int(round(t * 1000))
        hover = self.config.thrust_curve.normalised(self.controller_mass() * GRAVITY_M_S2)
        profile, target = self.tm.profile, self.tm.target
        if self.config.mode == "rate":
            self.link.send(profile.rates_message(target, ms, np.zeros(3), hover))
        else:
            self.link.send(profile.torque_message(target, ms, [0.0, 0.0, 0.0, hover]))
