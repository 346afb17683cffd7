"""A scripted PX4 stand-in for the companion's timing benchmark and socket-level failsafe
tests: no physics, the caller decides every message and its time stamp.

It answers every COMMAND_LONG with ACCEPTED (a DO_SET_MODE also changes its mode), reports
itself armed and in the air, and sends one period of state (LOCAL_POSITION_NED,
ACTUATOR_OUTPUT_STATUS, ATTITUDE_QUATERNION, in that order) when asked.
"""

from __future__ import annotations

import socket
import time

from companion.mavlink import codec, encode, mavlink


class ScriptedPx4:
    """Just enough of PX4 for the companion to reach OFFBOARD: armed, in the air, Hold."""

    def __init__(self, sock: socket.socket, peer) -> None:
        self.sock, self.peer = sock, peer
        self.mav = codec(1, 1)
        self.reader = codec(255, 0)
        self.custom_mode = (3 << 24) | (4 << 16)  # AUTO.LOITER
        self.offboard = False

    def send(self, msg) -> None:
        self.sock.sendto(encode(self.mav, msg), self.peer)

    def heartbeat(self) -> None:
        self.send(mavlink.MAVLink_heartbeat_message(2, 12, 129, self.custom_mode, 4, 3))

    def telemetry(self, ms: int, position: bool = True) -> float:
        """One period's state (without LOCAL_POSITION_NED if not ``position``); returns when the
        ATTITUDE_QUATERNION (the message a companion answers) went out."""
        if position:
            self.send(mavlink.MAVLink_local_position_ned_message(ms, 0.0, 0.0, -2.5, 0, 0, 0))
        self.send(mavlink.MAVLink_actuator_output_status_message(ms * 1000, 4,
                                                                 [0.5] * 4 + [0.0] * 28))
        attitude = encode(self.mav, mavlink.MAVLink_attitude_quaternion_message(
            ms, 1, 0, 0, 0, 0, 0, 0, [0.0] * 4))
        stamp = time.perf_counter()
        self.sock.sendto(attitude, self.peer)
        return stamp

    def command(self, msg) -> None:
        if msg.command == mavlink.MAV_CMD_DO_SET_MODE:
            self.custom_mode = (int(msg.param3) << 24) | (int(msg.param2) << 16)
            self.offboard = int(msg.param2) == 6
        self.send(mavlink.MAVLink_command_ack_message(msg.command, 0, 0, 0, 1, 191))
        if msg.command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            self.send(mavlink.MAVLink_extended_sys_state_message(0, 2))  # in the air

    def poll(self) -> list:
        """Every message waiting on the (non-blocking) socket; commands among them have been
        answered."""
        out = []
        while True:
            try:
                data = self.sock.recv(4096)
            except BlockingIOError:
                return out
            for msg in self.reader.parse_buffer(data) or []:
                if msg.get_type() == "COMMAND_LONG":
                    self.command(msg)
                out.append(msg)
