"""Missions on the emulated autopilot: the items, their transfer over MAVLink, and flying them.

- :class:`MissionItem`: one item as MISSION_ITEM_INT carries it (and MISSION_ITEM, floats).
- :class:`MissionTransfer`: the vehicle's side of the MAVLink mission protocol
  (https://mavlink.io/en/services/mission.html) on one link at a time: upload (MISSION_COUNT,
  then MISSION_REQUEST_INT for each item, MISSION_ACK), download (MISSION_REQUEST_LIST,
  MISSION_COUNT, the items on request), MISSION_CLEAR_ALL, MISSION_SET_CURRENT. An item the
  vehicle cannot fly is refused in the MISSION_ACK with the result PX4 gives
  (MAV_MISSION_UNSUPPORTED for the command, MAV_MISSION_UNSUPPORTED_FRAME for the frame,
  MAV_MISSION_INVALID_PARAMn_X for a non-finite position), and nothing of the upload is kept.
- :class:`MissionRunner`: what AUTO.MISSION (PX4) or AUTO (ArduCopter) flies: take-off,
  waypoints (acceptance radius, hold time, yaw), loiter time, speed changes, land and return
  to launch, reporting each item reached.

Positions: the global frames are turned into the vehicle's local NED with pymap3d about the
geodetic origin of its local frame; relative altitudes are above home. The transfer keeps no
clock of its own: it retries by the simulation time ``tick`` gives it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pymap3d

from companion.mavlink import mavlink

NAV_WAYPOINT = mavlink.MAV_CMD_NAV_WAYPOINT
NAV_LOITER_TIME = mavlink.MAV_CMD_NAV_LOITER_TIME
NAV_RTL = mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH
NAV_LAND = mavlink.MAV_CMD_NAV_LAND
NAV_TAKEOFF = mavlink.MAV_CMD_NAV_TAKEOFF
DO_CHANGE_SPEED = mavlink.MAV_CMD_DO_CHANGE_SPEED
SUPPORTED = (NAV_WAYPOINT, NAV_LOITER_TIME, NAV_RTL, NAV_LAND, NAV_TAKEOFF, DO_CHANGE_SPEED)
NAV_COMMANDS = (NAV_WAYPOINT, NAV_LOITER_TIME, NAV_RTL, NAV_LAND, NAV_TAKEOFF)
GLOBAL_FRAMES = (mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_FRAME_GLOBAL_INT)
RELATIVE_FRAMES = (mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
FRAMES = GLOBAL_FRAMES + RELATIVE_FRAMES + (mavlink.MAV_FRAME_MISSION,)
MISSION_TYPE_MISSION = mavlink.MAV_MISSION_TYPE_MISSION
RETRY_S = 0.5  # simulation time before an unanswered request is sent again
RETRIES = 5  # then the transfer is abandoned (MAV_MISSION_OPERATION_CANCELLED)
MAX_ITEMS = 500  # PX4's dataman holds about this many mission items
OVER_HOME_M = 1.0  # a return to launch descends once this close to home, not NAV_ACC_RAD away


@dataclass(frozen=True)
class MissionItem:
    seq: int
    frame: int
    command: int
    autocontinue: int
    params: tuple[float, float, float, float]
    lat_deg: float  # x: latitude (global frames)
    lon_deg: float  # y
    z: float  # altitude (m; AMSL or relative to home by the frame)

    @classmethod
    def from_message(cls, msg) -> "MissionItem":
        """From MISSION_ITEM_INT (degrees x 1e7) or MISSION_ITEM (degrees)."""
        scale = 1e-7 if msg.get_type() == "MISSION_ITEM_INT" else 1.0
        return cls(int(msg.seq), int(msg.frame), int(msg.command), int(msg.autocontinue),
                   (float(msg.param1), float(msg.param2), float(msg.param3), float(msg.param4)),
                   float(msg.x) * scale, float(msg.y) * scale, float(msg.z))

    def refusal(self) -> int | None:
        """The MAV_MISSION_RESULT that refuses this item, or None if the vehicle can fly it."""
        if self.command not in SUPPORTED:
            return mavlink.MAV_MISSION_UNSUPPORTED
        if self.frame not in FRAMES or (self.command in NAV_COMMANDS and self.command != NAV_RTL
                                        and self.frame == mavlink.MAV_FRAME_MISSION):
            return mavlink.MAV_MISSION_UNSUPPORTED_FRAME
        if self.command in NAV_COMMANDS and self.command != NAV_RTL:
            for value, result in ((self.lat_deg, mavlink.MAV_MISSION_INVALID_PARAM5_X),
                                  (self.lon_deg, mavlink.MAV_MISSION_INVALID_PARAM6_Y),
                                  (self.z, mavlink.MAV_MISSION_INVALID_PARAM7)):
                if not math.isfinite(value):
                    return result
            if abs(self.lat_deg) > 90 or abs(self.lon_deg) > 180:
                return mavlink.MAV_MISSION_INVALID_PARAM5_X
        return None

    def message(self, target_system: int, target_component: int, current: bool):
        """As MISSION_ITEM_INT (what the vehicle sends when asked)."""
        return mavlink.MAVLink_mission_item_int_message(
            target_system, target_component, self.seq, self.frame, self.command, int(current),
            self.autocontinue, *self.params, int(round(self.lat_deg * 1e7)),
            int(round(self.lon_deg * 1e7)), self.z, MISSION_TYPE_MISSION)

    def position_ned(self, origin_geodetic, home_ned: np.ndarray) -> np.ndarray:
        """The item's position in the vehicle's local NED frame. A latitude and longitude of
        0 (QGroundControl's "here") keep ``home_ned``'s horizontal position."""
        lat0, lon0, h0 = origin_geodetic
        if self.lat_deg == 0.0 and self.lon_deg == 0.0:
            north, east = home_ned[0], home_ned[1]
        else:
            north, east, _ = pymap3d.geodetic2ned(self.lat_deg, self.lon_deg, h0, lat0, lon0, h0)
        if self.frame in RELATIVE_FRAMES:
            down = home_ned[2] - self.z
        else:  # AMSL
            down = -(self.z - h0)
        return np.array([north, east, down])


class MissionTransfer:
    """The vehicle's side of the mission protocol. ``send(link, message)`` sends on a link;
    ``commit(items)`` replaces the vehicle's mission with a completed upload."""

    def __init__(self, send, commit) -> None:
        self.send, self.commit = send, commit
        self._upload: dict | None = None  # link, peer ids, count, items, last request time, tries

    def ack(self, link, peer, result: int) -> None:
        self.send(link, mavlink.MAVLink_mission_ack_message(peer[0], peer[1], result,
                                                            MISSION_TYPE_MISSION))

    def handle(self, link, msg, t_s: float, items: list[MissionItem], current: int) -> None:
        kind = msg.get_type()
        peer = (msg.get_srcSystem(), msg.get_srcComponent())
        mission_type = getattr(msg, "mission_type", MISSION_TYPE_MISSION)
        if mission_type != MISSION_TYPE_MISSION and kind != "MISSION_ACK":
            # Geofence and rally points are not emulated: refused, so that a client knows.
            self.ack(link, peer, mavlink.MAV_MISSION_UNSUPPORTED)
            return
        if kind == "MISSION_COUNT":
            if self._upload is not None and self._upload["link"] is not link:
                self.ack(link, peer, mavlink.MAV_MISSION_DENIED)  # busy with another client
                return
            if msg.count > MAX_ITEMS:
                self.ack(link, peer, mavlink.MAV_MISSION_NO_SPACE)
                return
            if msg.count == 0:
                self._upload = None
                self.commit([])
                self.ack(link, peer, mavlink.MAV_MISSION_ACCEPTED)
                return
            self._upload = {"link": link, "peer": peer, "count": int(msg.count), "items": [],
                            "t": t_s, "tries": 0}
            self._request(0)
        elif kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            up = self._upload
            if up is None or up["link"] is not link:
                return  # not uploading: PX4 ignores stray items
            item = MissionItem.from_message(msg)
            expected = len(up["items"])
            if item.seq != expected:
                self._request(expected)  # a duplicate or a skip: ask for the one expected
                return
            refusal = item.refusal()
            if refusal is not None:
                self._upload = None
                self.ack(link, peer, refusal)
                return
            up["items"].append(item)
            if len(up["items"]) == up["count"]:
                self._upload = None
                self.commit(up["items"])
                self.ack(link, peer, mavlink.MAV_MISSION_ACCEPTED)
            else:
                up["tries"] = 0
                self._request(len(up["items"]), t_s)
        elif kind == "MISSION_REQUEST_LIST":
            self.send(link, mavlink.MAVLink_mission_count_message(
                peer[0], peer[1], len(items), MISSION_TYPE_MISSION))
        elif kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            if 0 <= msg.seq < len(items):
                self.send(link, items[msg.seq].message(peer[0], peer[1], msg.seq == current))
            else:
                self.ack(link, peer, mavlink.MAV_MISSION_INVALID_SEQUENCE)
        elif kind == "MISSION_CLEAR_ALL":
            self._upload = None
            self.commit([])
            self.ack(link, peer, mavlink.MAV_MISSION_ACCEPTED)

    def _request(self, seq: int, t_s: float | None = None) -> None:
        up = self._upload
        if t_s is not None:
            up["t"] = t_s
        self.send(up["link"], mavlink.MAVLink_mission_request_int_message(
            up["peer"][0], up["peer"][1], seq, MISSION_TYPE_MISSION))

    def tick(self, t_s: float) -> None:
        """Ask again for an item that did not come; give up after RETRIES."""
        up = self._upload
        if up is None or t_s - up["t"] < RETRY_S:
            return
        if up["tries"] >= RETRIES:
            self._upload = None
            self.ack(up["link"], up["peer"], mavlink.MAV_MISSION_OPERATION_CANCELLED)
            return
        up["tries"] += 1
        self._request(len(up["items"]), t_s)


def cruise_toward(p: np.ndarray, target: np.ndarray, speed_m_s: float, gain: float
                  ) -> tuple[np.ndarray, np.ndarray | None]:
    """(position, velocity) setpoints that fly toward ``target`` in a straight line at
    ``speed_m_s``, then into position hold where the position loop's own speed (``gain`` x
    distance, its P gain) falls below it: no jump in the demanded velocity there."""
    d = target - p
    horizontal = float(np.hypot(d[0], d[1]))
    if horizontal * gain <= speed_m_s:
        return target, None
    direction = np.array([d[0], d[1], 0.0]) / horizontal
    return np.array([p[0], p[1], target[2]]), direction * speed_m_s


@dataclass(frozen=True)
class Target:
    """What the position controller flies for the current item."""

    position: np.ndarray | None
    velocity: np.ndarray | None
    yaw: float | None
    land: bool = False  # descend as AUTO.LAND does


@dataclass(frozen=True)
class RouteHeading:
    """Where an auto mode points the vehicle while it flies to an item without a yaw of its
    own: ``face`` "waypoint" (toward it: PX4's MPC_YAW_MODE 0, ArduCopter's
    WP_YAW_BEHAVIOR 1 and 2), "home" or "away" (toward or away from home), or None (the
    heading is kept); on the return leg of RTL too if ``on_return``. Within ``lock_m`` of the
    point it faces (None: the target's acceptance radius, as PX4 does) the heading is locked,
    against the spin a bearing makes close to it."""

    face: str | None = None
    on_return: bool = False
    lock_m: float | None = None

    def yaw(self, p: np.ndarray, target: np.ndarray, home: np.ndarray, radius_m: float,
            returning: bool = False) -> float | None:
        if self.face is None or (returning and not self.on_return):
            return None
        toward = target if self.face == "waypoint" else home
        d = toward[:2] - p[:2]
        if float(np.hypot(d[0], d[1])) <= (radius_m if self.lock_m is None else self.lock_m):
            return None
        bearing = math.atan2(d[1], d[0])
        return math.remainder(bearing + math.pi, 2 * math.pi) if self.face == "away" else bearing


class MissionRunner:
    """Flies a mission item by item. :meth:`step` takes the vehicle's position and returns the
    target for the position controller; items reached are queued in ``reached``. ``params`` are
    the firmware's (NAV_ACC_RAD, NAV_MC_ALT_RAD, MPC_XY_CRUISE, MPC_XY_P, MIS_TAKEOFF_ALT,
    RTL_RETURN_ALT)."""

    def __init__(self, items: list[MissionItem], params, origin_geodetic, home_ned: np.ndarray,
                 start: int = 0, heading: RouteHeading = RouteHeading()) -> None:
        self.items = items
        self.params = params
        self.heading = heading
        self.home_ned = np.array(home_ned, dtype=float)
        self.current = start
        self.reached: list[int] = []
        self.finished = False
        self.cruise_m_s = float(params["MPC_XY_CRUISE"])
        # Each item's local position, once (geodesy is not for every control step).
        self.targets = [item.position_ned(origin_geodetic, self.home_ned) for item in items]
        self._arrived_t: float | None = None
        self._rtl_leg = 0  # return to launch: 0 climb, 1 fly home, 2 land

    def _advance(self) -> None:
        self.reached.append(self.current)
        self.current += 1
        self._arrived_t = None
        self._rtl_leg = 0
        if self.current >= len(self.items):
            self.finished = True

    def _cruise(self, p: np.ndarray, target: np.ndarray, yaw: float | None) -> Target:
        position, velocity = cruise_toward(p, target, self.cruise_m_s,
                                           float(self.params["MPC_XY_P"]))
        return Target(position, velocity, yaw)

    def _toward(self, p: np.ndarray, target: np.ndarray, yaw: float | None, radius_m: float,
                returning: bool = False) -> Target:
        """Cruise toward ``target`` (acceptance radius ``radius_m``), the heading the item's
        ``yaw`` or else the route's."""
        if yaw is None:
            yaw = self.heading.yaw(p, target, self.home_ned, radius_m, returning)
        return self._cruise(p, target, yaw)

    def _there(self, p: np.ndarray, target: np.ndarray, radius: float) -> bool:
        return (float(np.hypot(*(target[:2] - p[:2]))) <= radius
                and abs(target[2] - p[2]) <= float(self.params["NAV_MC_ALT_RAD"]))

    def step(self, t_s: float, p: np.ndarray, landed: bool) -> Target | None:
        """The target now; None when the mission has ended (the caller holds or lands)."""
        while not self.finished:
            item = self.items[self.current]
            if item.command == DO_CHANGE_SPEED:
                if item.params[1] > 0:
                    self.cruise_m_s = item.params[1]
                self._advance()
                continue
            return self._fly(item, t_s, p, landed)
        return None

    def _fly(self, item: MissionItem, t_s: float, p: np.ndarray, landed: bool) -> Target | None:
        yaw = None if not math.isfinite(item.params[3]) else math.radians(item.params[3])
        if item.command == NAV_RTL:
            return self._return(p, landed)
        target = self.targets[self.current]
        if item.command == NAV_TAKEOFF:
            goal = np.array([p[0], p[1], target[2]])
            if abs(p[2] - goal[2]) <= float(self.params["NAV_MC_ALT_RAD"]):
                self._advance()
                return self.step(t_s, p, landed)
            return Target(goal, None, yaw)
        if item.command == NAV_LAND:
            if item.lat_deg == 0.0 and item.lon_deg == 0.0:
                target = np.array([p[0], p[1], p[2]])
            if landed:
                self._advance()
                return None
            if float(np.hypot(*(target[:2] - p[:2]))) > float(self.params["NAV_ACC_RAD"]):
                # Neither firmware turns toward a landing point.
                return self._cruise(p, np.array([target[0], target[1], p[2]]), yaw)
            return Target(np.array([target[0], target[1], p[2]]), None, yaw, land=True)
        radius = item.params[1] if item.command == NAV_WAYPOINT and item.params[1] > 0 else \
            float(self.params["NAV_ACC_RAD"])
        hold_s = item.params[0] if item.command in (NAV_WAYPOINT, NAV_LOITER_TIME) else 0.0
        if self._arrived_t is None and self._there(p, target, radius):
            self._arrived_t = t_s
        if self._arrived_t is not None and t_s - self._arrived_t >= max(hold_s, 0.0):
            self._advance()
            return self.step(t_s, p, landed)
        if self._arrived_t is not None:
            return Target(target, None, yaw)
        return self._toward(p, target, yaw, radius)

    def _return(self, p: np.ndarray, landed: bool) -> Target | None:
        """RTL: climb to RTL_RETURN_ALT above home (if lower), fly home, land there."""
        home = self.home_ned
        altitude = min(p[2], home[2] - float(self.params["RTL_RETURN_ALT"]))
        if self._rtl_leg == 0:
            if p[2] - altitude <= float(self.params["NAV_MC_ALT_RAD"]):
                self._rtl_leg = 1
            else:
                return Target(np.array([p[0], p[1], altitude]), None, None)
        if self._rtl_leg == 1:
            goal = np.array([home[0], home[1], p[2]])
            if float(np.hypot(*(goal[:2] - p[:2]))) <= OVER_HOME_M:
                self._rtl_leg = 2
            else:
                return self._toward(p, goal, None, float(self.params["NAV_ACC_RAD"]),
                                    returning=True)
        if landed:
            self._advance()
            return None
        return Target(np.array([home[0], home[1], p[2]]), None, None, land=True)

