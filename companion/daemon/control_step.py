"""One control step in ``fly``: the state and the plan's reference through the controller,
the safety checks, one setpoint message out, one row in the run log.

Rate mode sends SET_ATTITUDE_TARGET (body rates toward the tilt-limited attitude setpoint,
:mod:`companion.control.rate_mode`, and the normalised thrust through the thrust curve);
attitude mode the tilt-limited attitude setpoint and the thrust (the autopilot's own
attitude loop then closes the fast loop on board, out of reach of the link's delay);
torque mode SET_ACTUATOR_CONTROL_TARGET (moments normalised by the mixer's authority). The
geofence and the divergence check (:mod:`companion.daemon.safety`) act before anything is
sent: a breach, or a second divergence, asks for the vehicle to be handed back (a first
divergence resets the estimates to the belief). Before OFFBOARD, PX4 wants a stream of
setpoints: :meth:`ControlStep.hover` sends the controller's own for the plan's first
reference.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

from companion.allocation import torque_authority
from companion.control.rate_mode import body_rate_setpoint
from companion.daemon.flight_config import FlightConfig
from companion.daemon.latency import predicted
from companion.daemon.outbox import Outbox
from companion.geometry import euler_from_quat
from companion.daemon.telemetry import Telemetry
from companion.mavlink import mavlink
from companion.types import Command, Reference, VehicleState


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
        """Control begins: the divergence check and the estimation timeline start afresh."""
        self._divergence = self.config.failsafe.divergence()
        self.diverged = False
        self.tm.learning.start()

    def fly(self, t: float, state: VehicleState, reference_at: Callable[[float], Reference],
            phase: str, learn: list[tuple[VehicleState, Reference]] = ()
            ) -> tuple[str, str] | None:
        """The setpoint for ``state``; or (how, why) when the vehicle must be handed back.

        ``learn`` are the states the estimators can now learn from, in time order, with the
        reference of their time (:mod:`companion.daemon.learning`): the controller updates on
        them first. On a link that does not reorder the last of them is ``state`` itself and
        its command is flown; otherwise the command for ``state`` comes from an update whose
        own adaptation is discarded (the controller's state is immutable: kept and put back),
        so the estimates learn in time order while the setpoint answers the freshest state.

        Over a link with a measured delay (``predict_delay``, :mod:`companion.daemon.latency`)
        that command is for the state predicted at the time the setpoint will act, against
        the reference of that time. ``reference_at(t)`` is the plan's reference at vehicle
        time ``t``."""
        cfg = self.config
        ref = reference_at(t)
        horizon = self.tm.horizon_s if cfg.predict_delay else 0.0
        cmd = None
        for learnt_state, learnt_ref in learn:
            learnt_cmd = self.controller.update(learnt_state.t_s, learnt_state, learnt_ref)
            if learnt_state.t_s == t and horizon == 0.0:
                cmd = learnt_cmd
        if cmd is None and horizon > 0.0:
            self.counters["predicted_states"] += 1
            cmd = self._command_only(t + horizon, predicted(state, horizon),
                                     reference_at(t + horizon))
        elif cmd is None:
            cmd = self._command_only(t, state, ref)
        error = float(np.linalg.norm(state.p_ned_m - ref.p_ned_m))
        self.last_error_m = error
        self._error_sq_sum += error * error
        self._error_count += 1
        if cfg.geofence is not None and (why := cfg.geofence.breached(state.p_ned_m)):
            self.out.say(mavlink.MAV_SEVERITY_CRITICAL, why)
            return cfg.failsafe.on_stop, why
        if self._divergence.diverged(t, error, self._authority_limited(state, ref, cmd)):
            self.counters["divergences"] += 1
            if self._divergence.events >= 2:
                self.out.say(mavlink.MAV_SEVERITY_CRITICAL, "EST diverged twice: handing back")
                return cfg.failsafe.on_stop, "divergence"
            self.diverged = True
            self.out.say(mavlink.MAV_SEVERITY_WARNING, "EST diverged: estimates reset to belief")
            if hasattr(self.controller, "reset"):
                self.controller.reset()
        sent = self._send(t, state, cmd)
        self.counters["setpoints"] += 1
        if self.run_log is not None:
            self.run_log.row(t, phase, state.p_ned_m, ref.p_ned_m, sent,
                             self.controller.estimates())
        return None

    def _authority_limited(self, state: VehicleState, ref: Reference, cmd: Command) -> bool:
        """The thrust is at its limit on the side that would close the height error."""
        lim = self.config.limits
        u = self.config.thrust_curve.normalised(cmd.thrust_n * self.tm.voltage.thrust_factor)
        below = state.p_ned_m[2] > ref.p_ned_m[2]  # NED: down is positive
        return (u >= lim.thrust_max and below) or (u <= lim.thrust_min and not below)

    def _send(self, t: float, state: VehicleState, cmd: Command) -> tuple[float, ...]:
        """The setpoint message for ``cmd``; returns what it carries (thrust, x, y, z)."""
        cfg, lim = self.config, self.config.limits
        ms = int(round(t * 1000))
        # The thrust (and the moments) the pack can give now at this setpoint
        # (companion.daemon.battery): (V_ref / V)² of what the curve says.
        factor = self.tm.voltage.thrust_factor
        thrust = lim.thrust(cfg.thrust_curve.normalised(cmd.thrust_n * factor))
        profile, target = self.tm.profile, self.tm.target
        if cfg.mode == "rate":
            rates = self.body_rates(state, cmd)
            self.link.send(profile.rates_message(target, ms, rates, thrust))
            return (thrust, *rates)
        if cfg.mode == "attitude":
            q_sp = lim.tilt(cmd.q_sp_ned_frd)
            ff = cmd.rate_ff_frd_rad_s if cmd.rate_ff_frd_rad_s is not None else np.zeros(3)
            self.link.send(profile.attitude_message(
                target, ms, q_sp, np.clip(ff, -lim.max_rate_frd_rad_s, lim.max_rate_frd_rad_s),
                thrust))
            return (thrust, *euler_from_quat(q_sp))
        moments = np.clip(cmd.moment_frd_nm * factor / self.authority, -1.0, 1.0)
        self.link.send(profile.torque_message(target, ms, [*moments, thrust]))
        return (thrust, *moments)

    def body_rates(self, state: VehicleState, cmd: Command) -> np.ndarray:
        """Rate mode: the body-rate setpoint toward the (tilt-limited) attitude setpoint."""
        lim = self.config.limits
        ff = cmd.rate_ff_frd_rad_s if cmd.rate_ff_frd_rad_s is not None else np.zeros(3)
        return body_rate_setpoint(state.q_ned_frd, lim.tilt(cmd.q_sp_ned_frd), ff,
                                  self.config.attitude_gains, lim.max_rate_frd_rad_s)

    def hover(self, t: float, state: VehicleState, ref: Reference) -> None:
        """The stream PX4 wants before OFFBOARD, ignored until then: the controller's own
        setpoints for ``state`` and the plan's first reference ``ref`` (its estimates left
        untouched: the vehicle is not yet flying them). So the vehicle is flown closed-loop
        from the moment PX4 switches, which can be a second before the daemon hears of it (a
        lost acknowledgement; the HEARTBEAT comes once a second): open-loop hover setpoints
        from a light belief let it sink half a metre meanwhile. Nothing is streamed outside
        these phases and the flight: a vehicle switched to OFFBOARD by someone else while
        the daemon is not flying must refuse it."""
        self._send(t, state, self._command_only(t, state, ref))

    def _command_only(self, t: float, state: VehicleState, ref: Reference) -> Command:
        """The controller's command for ``state``, its own adaptation discarded (the
        controller's state is immutable: kept and put back)."""
        learnt = self.controller.state
        cmd = self.controller.update(t, state, ref)
        self.controller.state = learnt
        return cmd
