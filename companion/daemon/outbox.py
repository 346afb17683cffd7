"""What the daemon sends the autopilot besides setpoints: commands, mode changes, parameter
reads and text for the ground station, addressed to the autopilot of :class:`Telemetry`."""

from __future__ import annotations

import logging

from companion.daemon.battery import PARAMS as BATTERY_PARAMS
from companion.daemon.telemetry import AUTOPILOT_COMPONENT, Telemetry
from companion.mavlink import mavlink

log = logging.getLogger(__name__)


class Outbox:
    def __init__(self, link, telemetry: Telemetry) -> None:
        self.link = link
        self.tm = telemetry

    def command(self, cmd: int, *params: float) -> None:
        p = list(params) + [0.0] * (7 - len(params))
        self.link.send(mavlink.MAVLink_command_long_message(self.tm.target, AUTOPILOT_COMPONENT,
                                                            cmd, 0, *p))

    def set_mode(self, kind: str) -> None:
        """``kind``: external, hold, land (the profile maps it to the autopilot's mode)."""
        self.command(mavlink.MAV_CMD_DO_SET_MODE, *self.tm.profile.set_mode(kind))

    def read_param(self, name: str) -> None:
        self.link.send(mavlink.MAVLink_param_request_read_message(
            self.tm.target, AUTOPILOT_COMPONENT, name.encode(), -1))

    def request_streams(self) -> None:
        """The telemetry the daemon needs, and its parameter checks made again."""
        for mid, hz in self.tm.profile.stream_ids.items():
            self.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mid, 1e6 / hz)
        self.request_version()
        for name in self.tm.profile.checked_params:
            self.tm.params.pop(name, None)
        # What the voltage compensation needs to know (companion.daemon.battery); asked
        # once, not waited for: an autopilot without them is flown with the fall-backs.
        for name in BATTERY_PARAMS:
            self.read_param(name)

    def request_version(self) -> None:
        self.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION)

    def say(self, severity: int, text: str) -> None:
        """A STATUSTEXT to the vehicle (forwarded to ground stations) and the log."""
        log.log(logging.WARNING if severity <= mavlink.MAV_SEVERITY_WARNING else logging.INFO,
                "%s", text)
        self.link.send(mavlink.MAVLink_statustext_message(severity, text[:50].encode()))

    def heartbeat(self) -> None:
        self.link.send(mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
            mavlink.MAV_STATE_ACTIVE, 3))
