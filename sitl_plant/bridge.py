"""The MAVLink endpoint of the simulated vehicle: two UDP links, PX4 SITL's port convention.

- Offboard API link: from local port 14580+N to 127.0.0.1:14540+N (MAVSDK, the companion).
- Ground-station link: from local port 18570+N to 127.0.0.1:14550+N (QGroundControl, MAVProxy).

Each link replies to whoever last talked to it, has its own stream rates (changed by
SET_MESSAGE_INTERVAL) and its own codec. Both carry commands. Messages that arrive on the
offboard link addressed to another system or component (a companion's NAMED_VALUE_FLOAT) are
forwarded to the ground-station link, as PX4 does with forwarding on.

Bad input never stops the vehicle: undecodable bytes are counted and dropped, a setpoint or
command with NaN or out-of-range values is refused with a STATUSTEXT (and DENIED for a
command), and each datagram is bounded work.
"""

from __future__ import annotations

import asyncio
import logging
import math

import numpy as np

from companion.mavlink import codec, decode_frames, encode, mavlink
from sitl_plant import telemetry
from sitl_plant.firmware.core import DENIED, UNSUPPORTED, ACCEPTED, Setpoint
from sitl_plant.firmware.mission import (GLOBAL_FRAMES, RELATIVE_FRAMES, MissionItem,
                                         MissionTransfer)
from sitl_plant.firmware.params import ParamError
from sitl_plant.impairment import ImpairedPath, LinkImpairment
from sitl_plant.signing import SigningPolicy

log = logging.getLogger(__name__)

OFFBOARD_PORT, OFFBOARD_PEER = 14580, 14540
GCS_PORT, GCS_PEER = 18570, 14550
FORWARDED = {mavlink.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT, mavlink.MAVLINK_MSG_ID_NAMED_VALUE_INT,
             mavlink.MAVLINK_MSG_ID_DEBUG, mavlink.MAVLINK_MSG_ID_DEBUG_VECT,
             mavlink.MAVLINK_MSG_ID_STATUSTEXT}
FTP_NAK, FTP_ERR_FILE_NOT_FOUND = 129, 10
MAX_MESSAGES_PER_DATAGRAM = 64  # a UDP datagram holds at most ~5 full MAVLink 2 frames anyway
OUTPUT_MESSAGES = {mavlink.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS,
                   mavlink.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW}
STATE_MESSAGE = mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION  # what lockstep waits to be answered
# MISSION_ITEM(_INT) with current = 2: not part of an upload but a go-to (ArduPilot's guided
# request: MAVProxy's and older ground stations' "fly to here").
GUIDED_REQUEST = 2
MISSION_MESSAGES = {mavlink.MAVLINK_MSG_ID_MISSION_COUNT, mavlink.MAVLINK_MSG_ID_MISSION_ITEM_INT,
                    mavlink.MAVLINK_MSG_ID_MISSION_ITEM, mavlink.MAVLINK_MSG_ID_MISSION_REQUEST_LIST,
                    mavlink.MAVLINK_MSG_ID_MISSION_REQUEST_INT,
                    mavlink.MAVLINK_MSG_ID_MISSION_REQUEST, mavlink.MAVLINK_MSG_ID_MISSION_CLEAR_ALL,
                    mavlink.MAVLINK_MSG_ID_MISSION_ACK}
SETPOINTS = {mavlink.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET,
             mavlink.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED,
             mavlink.MAVLINK_MSG_ID_SET_ACTUATOR_CONTROL_TARGET}


def _stream_order(item) -> int:
    return 0 if item[0] in OUTPUT_MESSAGES else 2 if item[0] == STATE_MESSAGE else 1


class Link(asyncio.DatagramProtocol):
    """One UDP link of the vehicle."""

    def __init__(self, name: str, bridge: "Bridge", peer: tuple[str, int], rates: dict,
                 signing: SigningPolicy | None = None) -> None:
        self.name = name
        self.bridge = bridge
        self.peer = peer
        self.signing = signing
        self.mav = self._new_codec()
        self.signature_rejects = 0
        self.intervals = {mid: 1.0 / hz for mid, hz in rates.items() if hz > 0}
        self.defaults = dict(self.intervals)
        self.next_due: dict[int, float] = {}
        self.transport: asyncio.DatagramTransport | None = None
        self.bad_frames = 0
        self.heard = False  # a decodable message has arrived
        self.inbound: ImpairedPath | None = None  # a bad radio (sitl_plant.impairment)
        self.outbound: ImpairedPath | None = None

    def _new_codec(self):
        mav = codec(self.bridge.system_id, 1)
        if self.signing is not None:
            self.signing.apply(mav, self.name)
        return mav

    def connection_made(self, transport) -> None:
        self.transport = transport

    def datagram_received(self, data: bytes, addr) -> None:
        if self.inbound is not None:
            self.inbound.carry(lambda: self._received(data, addr))
        else:
            self._received(data, addr)

    def _received(self, data: bytes, addr) -> None:
        self.peer = addr
        messages, bad, signature = decode_frames(self.mav, data, True,
                                                 MAX_MESSAGES_PER_DATAGRAM)
        self.bad_frames += bad
        self.signature_rejects += signature
        for msg in messages:
            self.heard = True
            try:
                self.bridge.handle(self, msg)
            except Exception:  # noqa: BLE001 - a handler bug must not stop the vehicle
                log.exception("%s: handling %s failed", self.name, msg.get_type())

    def error_received(self, exc) -> None:  # ICMP port unreachable when no client listens
        log.debug("%s: %s", self.name, exc)

    def send(self, message) -> None:
        self.send_raw(encode(self.mav, message))

    def send_raw(self, data: bytes) -> None:
        if self.outbound is not None:
            peer = self.peer  # where it was addressed when it left
            self.outbound.carry(lambda: self._sendto(data, peer))
        else:
            self._sendto(data, self.peer)

    def _sendto(self, data: bytes, peer) -> None:
        if self.transport is not None and not self.transport.is_closing():
            self.transport.sendto(data, peer)

    def stream(self, t_s: float) -> list[int]:
        """Send every stream that is due at simulation time ``t_s``; returns their ids. The
        motor outputs go first (computed a period ago, an autopilot publishes them then) and
        the state message, which a client answers, last: the client then has the outputs
        held over the period the state ends and the position of the state's time."""
        vehicle = self.bridge.vehicle
        sent = []
        for mid, interval in sorted(self.intervals.items(), key=_stream_order):
            due = self.next_due.get(mid, 0.0)
            if t_s + 1e-9 >= due:
                self.next_due[mid] = max(due + interval, t_s)
                if mid == mavlink.MAVLINK_MSG_ID_SYS_STATUS:
                    self.send(telemetry.sys_status(vehicle, self.bridge.counters()))
                else:
                    self.send(telemetry.STREAMS[mid](vehicle))
                sent.append(mid)
        return sent


class Bridge:
    """Dispatches received messages to the firmware and streams its state."""

    def __init__(self, vehicle, instance: int = 0, params_path=None,
                 signing: SigningPolicy | None = None, ground_truth: bool = False,
                 impairment: LinkImpairment | None = None) -> None:
        self.vehicle = vehicle
        self.system_id = 1 + instance
        self.instance = instance
        self.params_path = params_path
        self.offboard = Link("offboard", self, ("127.0.0.1", OFFBOARD_PEER + instance),
                             telemetry.OFFBOARD_RATES, signing)
        self.gcs = Link("gcs", self, ("127.0.0.1", GCS_PEER + instance), telemetry.GCS_RATES,
                        signing)
        self.links = (self.offboard, self.gcs)
        if impairment is not None:  # a bad radio on the offboard link
            self.offboard.outbound = impairment.path("to-client")
            self.offboard.inbound = impairment.path("from-client")
        if ground_truth:  # HIL_STATE_QUATERNION on the offboard link
            rate = 1.0 / telemetry.GROUND_TRUTH_RATE_HZ
            self.offboard.intervals[mavlink.MAVLINK_MSG_ID_HIL_STATE_QUATERNION] = rate
            self.offboard.defaults[mavlink.MAVLINK_MSG_ID_HIL_STATE_QUATERNION] = rate
        self.rejected_setpoints = 0
        self.missions = MissionTransfer(lambda link, msg: link.send(msg),
                                        vehicle.autopilot.set_mission)
        self._mission_current_sent = -1
        self._next_heartbeat = 0.0
        self.setpoint_arrived = asyncio.Event()  # set by every setpoint on the offboard link

    async def open(self) -> None:
        loop = asyncio.get_running_loop()
        for link, port in ((self.offboard, OFFBOARD_PORT), (self.gcs, GCS_PORT)):
            try:
                await loop.create_datagram_endpoint(lambda link=link: link,
                                                    local_addr=("127.0.0.1", port + self.instance))
            except OSError as exc:
                for opened in self.links:
                    if opened.transport is not None:
                        opened.transport.close()
                raise OSError(f"UDP port {port + self.instance} ({link.name} link of "
                                         f"instance {self.instance}): {exc.strerror}; another "
                                         f"vehicle may be running there: choose another "
                                         f"--instance") from None

    def counters(self) -> dict:
        """Rejections so far: signatures (unsigned, forged, replayed), undecodable frames,
        refused setpoints. Also sent in SYS_STATUS errors_count1..3."""
        out = {"signature_rejects": sum(link.signature_rejects for link in self.links),
               "bad_frames": sum(link.bad_frames for link in self.links),
               "rejected_setpoints": self.rejected_setpoints}
        for name, path in (("to_client", self.offboard.outbound),
                           ("from_client", self.offboard.inbound)):
            if path is not None:
                out[f"impaired_dropped_{name}"] = path.dropped
        return out

    def close(self) -> None:
        log.info("link counters: %s", self.counters())
        for link in self.links:
            if link.transport is not None:
                link.transport.close()

    # -- periodic -------------------------------------------------------------------------
    def tick(self, t_s: float) -> bool:
        """Heartbeat, status texts and due streams; returns whether the offboard link sent
        the state message (ATTITUDE_QUATERNION) this period (lockstep waits on it)."""
        if t_s + 1e-9 >= self._next_heartbeat:
            self._next_heartbeat = t_s + 1.0
            for link in self.links:
                link.send(telemetry.heartbeat(self.vehicle))
        ap = self.vehicle.autopilot
        while ap.statustext:
            severity, text = ap.statustext.popleft()
            for link in self.links:
                link.send(mavlink.MAVLink_statustext_message(severity, text.encode()))
        self.missions.tick(t_s)
        while ap.reached:
            seq = ap.reached.popleft()
            for link in self.links:
                link.send(mavlink.MAVLink_mission_item_reached_message(seq))
        if ap.mission_current != self._mission_current_sent:  # as it changes, and streamed
            self._mission_current_sent = ap.mission_current
            for link in self.links:
                link.send(telemetry.mission_current(self.vehicle))
        state_sent = STATE_MESSAGE in self.offboard.stream(t_s)
        self.gcs.stream(t_s)
        return state_sent

    # -- received -------------------------------------------------------------------------
    def _for_us(self, msg) -> bool:
        target_system = getattr(msg, "target_system", 0)
        target_component = getattr(msg, "target_component", 0)
        return target_system in (0, self.system_id) and target_component in (0, 1)

    def handle(self, link: Link, msg) -> None:
        """One message from a client: forwarded (the offboard link's GCS traffic), or handed
        to its handler in HANDLERS when it is addressed to this vehicle."""
        mid = msg.get_msgId()
        if link is self.offboard and mid in FORWARDED:
            self.gcs.send_raw(msg.get_msgbuf())
            return
        if not self._for_us(msg):
            return
        if mid in SETPOINTS and link is self.offboard:
            self.setpoint_arrived.set()  # even a refused one answers the state (lockstep)
        handler = HANDLERS.get(mid)
        if handler is not None:
            handler(self, link, msg, self.vehicle.t_s)

    # -- the handlers: (link, message, vehicle time) each ---------------------------------
    def _command(self, link: Link, msg, t: float) -> None:
        """COMMAND_LONG or COMMAND_INT, answered with a COMMAND_ACK."""
        if msg.get_msgId() == mavlink.MAVLINK_MSG_ID_COMMAND_LONG:
            params = [msg.param1, msg.param2, msg.param3, msg.param4, msg.param5,
                      msg.param6, msg.param7]
        else:  # COMMAND_INT: x, y are degE7 or scaled integers, z a float
            params = [msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x),
                      float(msg.y), msg.z]
        if msg.command == mavlink.MAV_CMD_DO_REPOSITION:
            result = self._reposition(msg, params)
        else:
            result = self.command(link, msg.command, params)
        link.send(mavlink.MAVLink_command_ack_message(msg.command, result, 0, 0,
                                                      msg.get_srcSystem(),
                                                      msg.get_srcComponent()))

    def _mission(self, link: Link, msg, t: float) -> None:
        """The mission protocol (MissionTransfer), or a guided go-to (ArduPilot's current=2)."""
        ap = self.vehicle.autopilot
        if getattr(msg, "current", 0) == GUIDED_REQUEST:
            done = ap.guided_request(t, MissionItem.from_message(msg))
            if done is not None:
                link.send(mavlink.MAVLink_mission_ack_message(
                    msg.get_srcSystem(), msg.get_srcComponent(),
                    mavlink.MAV_MISSION_ACCEPTED if done else mavlink.MAV_MISSION_ERROR,
                    mavlink.MAV_MISSION_TYPE_MISSION))
                return
        self.missions.handle(link, msg, t, ap.mission, ap.mission_current)

    def _mission_set_current(self, link: Link, msg, t: float) -> None:
        if not self.vehicle.autopilot.set_mission_current(msg.seq):
            link.send(mavlink.MAVLink_mission_ack_message(
                msg.get_srcSystem(), msg.get_srcComponent(),
                mavlink.MAV_MISSION_INVALID_SEQUENCE, 0))

    def _actuator_controls(self, link: Link, msg, t: float) -> None:
        ap = self.vehicle.autopilot
        if not ap.takes_torque_setpoints:
            return  # PX4 v1.14 on has no handler for it: ignored without an answer
        controls = np.array(msg.controls[:4], dtype=float)
        if msg.group_mlx != 0 or not np.all(np.isfinite(controls)):
            self._reject("actuator controls")
            return
        ap.submit(Setpoint("actuators", t, controls=controls))

    def _param_request_list(self, link: Link, msg, t: float) -> None:
        for i, name in enumerate(self.vehicle.autopilot.params.names):
            self._param_value(link, name, i)

    def _param_request_read(self, link: Link, msg, t: float) -> None:
        params = self.vehicle.autopilot.params
        name = msg.param_id if msg.param_index < 0 else (
            params.names[msg.param_index] if msg.param_index < len(params.names) else None)
        if name in params.values:
            self._param_value(link, name)

    def _param_set(self, link: Link, msg, t: float) -> None:
        ap = self.vehicle.autopilot
        try:
            ap.params.set(msg.param_id, msg.param_value)
        except ParamError as exc:
            ap.say(4, str(exc))
        if msg.param_id in ap.params.values:
            self._param_value(link, msg.param_id)

    def _file_transfer(self, link: Link, msg, t: float) -> None:
        # No MAVLink FTP here: NAK every request at once, so that a ground station such as
        # MAVProxy falls back to the parameter protocol instead of waiting for a timeout.
        request = bytes(msg.payload)
        nak = bytearray(12 + 1)
        nak[0:3] = request[0:3]  # seq, session
        nak[3], nak[4], nak[5] = FTP_NAK, 1, request[3]  # opcode, size, req_opcode
        nak[12] = FTP_ERR_FILE_NOT_FOUND
        link.send(mavlink.MAVLink_file_transfer_protocol_message(
            0, msg.get_srcSystem(), msg.get_srcComponent(), list(nak) + [0] * (251 - len(nak))))

    def _timesync(self, link: Link, msg, t: float) -> None:
        if msg.tc1 == 0:  # a request (an answer has tc1 set)
            link.send(mavlink.MAVLink_timesync_message(self.vehicle.time_usec * 1000, msg.ts1))

    def _param_value(self, link: Link, name: str, index: int | None = None) -> None:
        ap = self.vehicle.autopilot
        names = ap.params.names
        link.send(mavlink.MAVLink_param_value_message(
            name.encode(), float(ap.params[name]), ap.params.mav_type(name), len(names),
            names.index(name) if index is None else index))

    def _reject(self, what: str) -> None:
        self.rejected_setpoints += 1
        self.vehicle.autopilot.say(4, f"Rejected {what}: bad values")

    def _attitude_target(self, link: Link, msg, t: float) -> None:
        why = self.vehicle.autopilot.attitude_target(
            t, msg.type_mask, msg.q, [msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate],
            float(msg.thrust))
        if why is not None:
            self._reject(why)

    def _position_target(self, link: Link, msg, t: float) -> None:
        """SET_POSITION_TARGET_LOCAL_NED (LOCAL_NED, BODY_NED) or _GLOBAL_INT (GLOBAL_INT with
        an AMSL altitude, GLOBAL_RELATIVE_ALT_INT and GLOBAL_TERRAIN_ALT_INT above home: the
        plant's ground is flat at home), the type mask honoured."""
        ap = self.vehicle.autopilot
        mask = msg.type_mask
        is_global = msg.get_type() == "SET_POSITION_TARGET_GLOBAL_INT"
        frames = ((mavlink.MAV_FRAME_GLOBAL_INT, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                   mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT) if is_global else
                  (mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_BODY_NED))
        if msg.coordinate_frame not in frames:
            self._reject("position target frame")
            return

        def part(bits, values):
            if mask & bits == bits:
                return None
            arr = np.array(values, dtype=float)
            return arr if np.all(np.isfinite(arr)) else "bad"

        position = part(1 | 2 | 4, [msg.lat_int * 1e-7, msg.lon_int * 1e-7, msg.alt] if is_global
                        else [msg.x, msg.y, msg.z])
        if is_global and isinstance(position, np.ndarray):
            item = MissionItem(0, mavlink.MAV_FRAME_GLOBAL if msg.coordinate_frame ==
                               mavlink.MAV_FRAME_GLOBAL_INT else
                               mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, mavlink.MAV_CMD_NAV_WAYPOINT,
                               1, (0.0, 0.0, 0.0, 0.0), *position)
            position = ("bad" if item.refusal() is not None else
                        item.position_ned(self.vehicle.home_geodetic, ap.home_ned_m))
        velocity = part(8 | 16 | 32, [msg.vx, msg.vy, msg.vz])
        acceleration = part(64 | 128 | 256, [msg.afx, msg.afy, msg.afz])
        yaw = None if mask & 1024 else float(msg.yaw)
        yaw_rate = None if mask & 2048 else float(msg.yaw_rate)
        if any(isinstance(x, str) for x in (position, velocity, acceleration)) or \
                (yaw is not None and not math.isfinite(yaw)):
            self._reject("position target")
            return
        if msg.coordinate_frame == mavlink.MAV_FRAME_BODY_NED:
            # PX4's BODY_NED: x forward, y right along the current heading, z down; positions
            # are offsets from where the vehicle is.
            heading = self.vehicle.autopilot.heading_rad
            c, s = math.cos(heading), math.sin(heading)
            rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
            velocity = None if velocity is None else rot @ velocity
            acceleration = None if acceleration is None else rot @ acceleration
            if position is not None:
                position = self.vehicle.state.p_ned_m + rot @ position
        ap.submit(Setpoint("local", t, position=position, velocity=velocity,
                           acceleration=acceleration, yaw=yaw, yaw_rate=yaw_rate))

    def command(self, link: Link, command: int, p: list[float]) -> int:
        ap = self.vehicle.autopilot
        t = self.vehicle.t_s

        def num(x, default):
            return default if x is None or not math.isfinite(x) else x

        if command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            return ap.arm(t, num(p[0], 0.0) >= 0.5, force=int(num(p[1], 0)) == 21196)
        if command == mavlink.MAV_CMD_DO_SET_MODE:
            if not int(num(p[0], 0)) & 1:
                return DENIED
            return ap.set_mode(t, int(num(p[1], 0)) & 0xFF, int(num(p[2], 0)) & 0xFF)
        if command == mavlink.MAV_CMD_NAV_TAKEOFF:
            return ap.takeoff_command(t, [num(x, math.nan) for x in p])
        if command == mavlink.MAV_CMD_NAV_LAND:
            return ap.land(t)
        if command == mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return ap.return_to_launch(t)
        if command == mavlink.MAV_CMD_CONDITION_YAW:
            return ap.condition_yaw(t, [num(x, math.nan) for x in p])
        if command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            mid, interval_us = int(num(p[0], -1)), num(p[1], 0.0)
            if mid not in telemetry.STREAMS:
                return DENIED if mid != mavlink.MAVLINK_MSG_ID_HEARTBEAT else ACCEPTED
            if interval_us < 0:
                link.intervals.pop(mid, None)
            elif interval_us == 0:
                if mid in link.defaults:
                    link.intervals[mid] = link.defaults[mid]
            else:
                link.intervals[mid] = max(interval_us * 1e-6, 0.002)
            return ACCEPTED
        if command == mavlink.MAV_CMD_REQUEST_MESSAGE:
            return self._send_requested(link, int(num(p[0], -1)))
        if command == mavlink.MAV_CMD_MISSION_START:
            first = int(num(p[0], 0))
            if first > 0 and not ap.set_mission_current(first):
                return DENIED
            return ap.start_mission(t)
        if command == mavlink.MAV_CMD_DO_SET_MISSION_CURRENT:
            return ACCEPTED if ap.set_mission_current(int(num(p[0], -1))) else DENIED
        if command == mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            link.send(telemetry.autopilot_version(self.vehicle))
            return ACCEPTED
        if command == mavlink.MAV_CMD_GET_HOME_POSITION:
            link.send(telemetry.home_position(self.vehicle))
            return ACCEPTED
        if command == mavlink.MAV_CMD_PREFLIGHT_STORAGE and self.params_path is not None:
            if int(num(p[0], -1)) == 1:  # write parameters
                ap.params.save(self.params_path)
                return ACCEPTED
        return UNSUPPORTED

    def _reposition(self, msg, p: list[float]) -> int:
        """MAV_CMD_DO_REPOSITION: param 4 yaw (deg, NaN: unchanged), 5/6 latitude and longitude
        (degE7 in COMMAND_INT, degrees in COMMAND_LONG), 7 altitude (AMSL, or above home in a
        relative frame); NaN or 0 position fields keep the current ones, as PX4 does."""
        ap, v = self.vehicle.autopilot, self.vehicle
        is_int = msg.get_type() == "COMMAND_INT"
        frame = msg.frame if is_int else mavlink.MAV_FRAME_GLOBAL
        if frame not in GLOBAL_FRAMES + RELATIVE_FRAMES:
            return UNSUPPORTED
        lat, lon, alt = telemetry.geodetic(v, v.state.p_ned_m)
        lat_deg, lon_deg = lat * 1e-7, lon * 1e-7
        scale = 1e-7 if is_int else 1.0
        if math.isfinite(p[4]) and p[4] != 0:
            lat_deg = p[4] * scale
        if math.isfinite(p[5]) and p[5] != 0:
            lon_deg = p[5] * scale
        relative = frame in RELATIVE_FRAMES
        if math.isfinite(p[6]):
            alt = p[6]
        else:  # the current altitude (AMSL)
            relative = False
        item = MissionItem(0, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT if relative else
                           mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_CMD_NAV_WAYPOINT, 1,
                           (math.inf, 0.0, 0.0, p[3]), lat_deg, lon_deg, alt)
        if item.refusal() is not None:
            return DENIED
        speed = p[0] if math.isfinite(p[0]) and p[0] > 0 else None  # -1: the default
        flags = int(p[1]) if math.isfinite(p[1]) else 0
        change_mode = bool(flags & mavlink.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE)
        return ap.reposition(self.vehicle.t_s, item, speed, change_mode)

    def _send_requested(self, link: Link, mid: int) -> int:
        if mid == mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            link.send(telemetry.autopilot_version(self.vehicle))
        elif mid == mavlink.MAVLINK_MSG_ID_HEARTBEAT:
            link.send(telemetry.heartbeat(self.vehicle))
        elif mid in telemetry.STREAMS:
            link.send(telemetry.STREAMS[mid](self.vehicle))
        else:
            return UNSUPPORTED
        return ACCEPTED


# What each message a client sends does (Bridge.handle): one handler per message id.
HANDLERS = {
    mavlink.MAVLINK_MSG_ID_COMMAND_LONG: Bridge._command,
    mavlink.MAVLINK_MSG_ID_COMMAND_INT: Bridge._command,
    **{mid: Bridge._mission for mid in MISSION_MESSAGES},
    mavlink.MAVLINK_MSG_ID_MISSION_SET_CURRENT: Bridge._mission_set_current,
    mavlink.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET: Bridge._attitude_target,
    mavlink.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED: Bridge._position_target,
    mavlink.MAVLINK_MSG_ID_SET_POSITION_TARGET_GLOBAL_INT: Bridge._position_target,
    mavlink.MAVLINK_MSG_ID_SET_ACTUATOR_CONTROL_TARGET: Bridge._actuator_controls,
    mavlink.MAVLINK_MSG_ID_PARAM_REQUEST_LIST: Bridge._param_request_list,
    mavlink.MAVLINK_MSG_ID_PARAM_REQUEST_READ: Bridge._param_request_read,
    mavlink.MAVLINK_MSG_ID_PARAM_SET: Bridge._param_set,
    mavlink.MAVLINK_MSG_ID_FILE_TRANSFER_PROTOCOL: Bridge._file_transfer,
    mavlink.MAVLINK_MSG_ID_TIMESYNC: Bridge._timesync,
}
