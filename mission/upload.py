"""``mission upload``: a mission file to a PX4 or ArduPilot autopilot as a MAVLink mission.

The autopilot flies it itself (PX4 AUTO.MISSION, ArduPilot AUTO), no companion involved. The
mission's waypoints (local NED from home) become MISSION_ITEM_INTs in the relative-altitude
frame about home: the file's ``home`` when it has one, else the vehicle's HOME_POSITION.
Items: a speed change to the mission's ``v_max`` (DO_CHANGE_SPEED), a take-off to the first
waypoint's altitude, each waypoint (hold time, heading, ``--acceptance-radius``), and a land
when the mission ends with one (``--land`` adds it anyway). ArduPilot numbers home as item 0,
which its AUTO does not fly: it is put first there.

The upload is the MAVLink mission protocol (https://mavlink.io/en/services/mission.html) over
a pymavlink connection: MISSION_COUNT, then each item as the autopilot asks for it
(MISSION_REQUEST_INT, or MISSION_REQUEST), until its MISSION_ACK. Exit status 0 when the
autopilot accepted the mission, 1 when it refused it or did not answer, 2 for bad input.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import dataclass

import pymap3d

from companion.config import ConfigError
from companion.mavlink import mavlink
from mission.missionfile import Home, Mission

HEARTBEAT_TIMEOUT_S = 15.0
ANSWER_TIMEOUT_S = 3.0  # for each answer of the transfer (PX4 retries its requests in 0.25 s)
DEFAULT_ACCEPTANCE_M = 1.0
RELATIVE = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
CONNECT_SCHEMES = {"udpin": "udpin:{}", "udpout": "udpout:{}", "tcp": "tcp:{}",
                   "serial": "{}"}


class UploadError(Exception):
    """The autopilot refused the mission or did not answer (one line)."""


@dataclass(frozen=True)
class Item:
    command: int
    frame: int
    params: tuple[float, float, float, float]
    lat_e7: int = 0
    lon_e7: int = 0
    z: float = 0.0


def pymavlink_url(url: str) -> str:
    """``companion run``'s URL forms (udpin://HOST:PORT, udpout://, tcp://, serial:///dev/X:BAUD)
    as pymavlink's connection strings."""
    scheme, sep, rest = url.partition("://")
    if not sep or scheme not in CONNECT_SCHEMES or not rest:
        raise ConfigError(f"--connect {url!r}: expected udpin://HOST:PORT, udpout://HOST:PORT, "
                          "tcp://HOST:PORT or serial:///dev/ttyX:BAUD")
    if scheme == "serial":
        device, _, baud = rest.rpartition(":")
        if not device or not baud.isdigit():
            raise ConfigError(f"--connect {url!r}: expected serial:///dev/ttyX:BAUD")
        return f"{device},{baud}"
    return CONNECT_SCHEMES[scheme].format(rest)


def mission_items(mission: Mission, home: Home, ardupilot: bool, acceptance_m: float,
                  land: bool) -> list[Item]:
    """The MAVLink items of ``mission`` about ``home``."""
    items = []
    if ardupilot:  # item 0 is home (ArduPilot's numbering; AUTO starts at 1)
        items.append(Item(mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_FRAME_GLOBAL_INT,
                          (0.0, 0.0, 0.0, 0.0), round(home.lat_deg * 1e7),
                          round(home.lon_deg * 1e7), home.alt_m))
    items.append(Item(mavlink.MAV_CMD_DO_CHANGE_SPEED, mavlink.MAV_FRAME_MISSION,
                      (1.0, mission.limits.speed_m_s, -1.0, 0.0)))
    first = mission.waypoints[0].ned_m
    items.append(Item(mavlink.MAV_CMD_NAV_TAKEOFF, RELATIVE, (0.0, 0.0, 0.0, math.nan),
                      z=float(-first[2])))
    for wp in mission.waypoints:
        lat, lon, _ = pymap3d.ned2geodetic(wp.ned_m[0], wp.ned_m[1], 0.0, home.lat_deg,
                                           home.lon_deg, home.alt_m)
        yaw = math.nan if wp.yaw_rad is None else math.degrees(wp.yaw_rad)
        items.append(Item(mavlink.MAV_CMD_NAV_WAYPOINT, RELATIVE,
                          (wp.hold_s, acceptance_m, 0.0, yaw), round(lat * 1e7), round(lon * 1e7),
                          float(-wp.ned_m[2])))
    if land or mission.lands:
        items.append(Item(mavlink.MAV_CMD_NAV_LAND, RELATIVE, (0.0, 0.0, 0.0, math.nan)))
    return items


def connect(url: str, timeout_s: float = HEARTBEAT_TIMEOUT_S):
    """A pymavlink connection and the autopilot's first HEARTBEAT."""
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(pymavlink_url(url), source_system=255,
                                      source_component=190)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        hb = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
        if hb is not None and hb.autopilot != mavlink.MAV_AUTOPILOT_INVALID:
            conn.target_system, conn.target_component = hb.get_srcSystem(), 1
            return conn, hb
    conn.close()
    raise UploadError(f"no autopilot HEARTBEAT on {url} within {timeout_s:g} s")


def vehicle_home(conn) -> Home:
    conn.mav.command_long_send(conn.target_system, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
                               mavlink.MAVLINK_MSG_ID_HOME_POSITION, 0, 0, 0, 0, 0, 0)
    msg = conn.recv_match(type="HOME_POSITION", blocking=True, timeout=ANSWER_TIMEOUT_S)
    if msg is None:
        raise UploadError("the vehicle sent no HOME_POSITION (the mission file has no home)")
    return Home(msg.latitude * 1e-7, msg.longitude * 1e-7, msg.altitude * 1e-3)


def upload(conn, items: list[Item]) -> None:
    """The mission protocol's upload; raises UploadError naming the autopilot's refusal."""
    target = conn.target_system
    conn.mav.mission_count_send(target, 1, len(items), mavlink.MAV_MISSION_TYPE_MISSION)
    while True:
        msg = conn.recv_match(type=["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"],
                              blocking=True, timeout=ANSWER_TIMEOUT_S)
        if msg is None:
            raise UploadError(f"the autopilot stopped answering the upload "
                              f"({ANSWER_TIMEOUT_S:g} s without a request or an ack)")
        if msg.get_type() == "MISSION_ACK":
            if msg.type != mavlink.MAV_MISSION_ACCEPTED:
                name = mavlink.enums["MAV_MISSION_RESULT"][msg.type].name
                raise UploadError(f"the autopilot refused the mission: {name}")
            return
        if not 0 <= msg.seq < len(items):
            raise UploadError(f"the autopilot asked for item {msg.seq} of {len(items)}")
        it = items[msg.seq]
        conn.mav.mission_item_int_send(target, 1, msg.seq, it.frame, it.command, 0, 1,
                                       *it.params, it.lat_e7, it.lon_e7, it.z,
                                       mavlink.MAV_MISSION_TYPE_MISSION)


def add_upload_parser(sub) -> None:
    p = sub.add_parser("upload", help="upload a mission to a PX4 or ArduPilot autopilot")
    p.add_argument("file", help="mission .yaml or QGroundControl .plan")
    p.add_argument("--connect", required=True,
                   help="udpin://HOST:PORT, udpout://HOST:PORT, tcp://HOST:PORT or "
                        "serial:///dev/ttyX:BAUD (a ground-station link)")
    p.add_argument("--acceptance-radius", type=float, default=DEFAULT_ACCEPTANCE_M,
                   help=f"waypoint acceptance radius, m (default {DEFAULT_ACCEPTANCE_M:g})")
    p.add_argument("--land", action="store_true", help="end with a landing in any case")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--v-max", type=float, help="speed, m/s (overrides the file's)")
    p.set_defaults(func=cmd_upload)


def cmd_upload(args: argparse.Namespace) -> int:
    from mission.missionfile import load_mission

    if not (math.isfinite(args.acceptance_radius) and args.acceptance_radius > 0):
        raise ConfigError("--acceptance-radius: expected a positive number of metres")
    mission = load_mission(args.file, args.v_max, None)
    pymavlink_url(args.connect)  # a bad URL is bad input (2), before anything is opened
    try:
        summary = upload_mission(mission, args.connect, args.acceptance_radius, args.land)
    except UploadError as exc:
        print(f"mission: upload to {args.connect}: {exc}", file=sys.stderr)
        return 1
    print(json.dumps(summary) if args.json else
          f"uploaded {summary['items']} items to {summary['autopilot']} system "
          f"{summary['system_id']}")
    return 0


def upload_mission(mission: Mission, url: str, acceptance_m: float = DEFAULT_ACCEPTANCE_M,
                   land: bool = False) -> dict:
    """Connect, upload, close; a summary (``autopilot``, ``system_id``, ``items``, ``home``)."""
    conn, hb = connect(url)
    try:
        ardupilot = hb.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
        home = mission.home if mission.home is not None else vehicle_home(conn)
        items = mission_items(mission, home, ardupilot, acceptance_m, land)
        upload(conn, items)
    finally:
        conn.close()
    return {"autopilot": "ardupilot" if ardupilot else "px4", "system_id": conn.target_system,
            "items": len(items), "home": [home.lat_deg, home.lon_deg, home.alt_m]}
