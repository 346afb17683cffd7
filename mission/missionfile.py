"""Mission files: this project's YAML form and QGroundControl ``.plan`` files, to waypoints in
local NED from home (pymap3d for the geodesy). Every problem is a one-line
:class:`~companion.config.ConfigError` naming the file, the key or JSON path, and what was
expected.

YAML (keys may be added, never renamed)::

    home: {lat: 47.397742, lon: 8.545594, alt: 488.0}   # needed for lat/lon waypoints
    v_max: 2.0            # m/s
    a_max: 3.0            # m/s^2
    j_max: 10.0           # m/s^3 (optional)
    yaw_rate_max_deg_s: 60
    planner: minsnap      # minsnap | minjerk | spline43
    time_allocation: trapezoid   # or refined
    corridor_m: 0.5       # optional: every segment within 0.5 m of its straight line
    waypoints:
      - {ned: [0, 0, -2]}
      - {ned: [5, 0, -2], yaw_deg: 90, hold_s: 1.0}
      - {lat: 47.39790, lon: 8.54570, alt: 491.0}      # alt AMSL; or rel_alt above home
      - {ned: [0, 0, -2], corridor_m: 0.1}             # the segment to it: within 0.1 m

Corridors (minsnap, minjerk) are linear inequality constraints: the QP is solved by OSQP,
the ``solvers`` extra (``pip install 'adaptive-companion[solvers]'``).

QGroundControl plans (https://docs.qgroundcontrol.com, "Plan File Format"): ``SimpleItem``s
with take-off (22), waypoint (16: hold time, yaw), loiter time (19), land (21) and return to
launch (20), in the frames global (0, 5: altitude AMSL) and relative altitude (3, 6: above
home); ``plannedHomePosition`` is home. The take-off item becomes a waypoint at its altitude
above home (or above its own position when it has one); land and return to launch end the
mission with a waypoint above the landing point at the altitude flown, the descent being the
autopilot's landing. Speeds are not taken from the plan (QGroundControl's ``hoverSpeed`` is a
default of its editor): ``--v-max`` / ``--a-max`` or the defaults apply.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pymap3d

from companion.config import ConfigError, Section, load_json, load_yaml
from mission.planner import PLANNERS, TIME_ALLOCATIONS, Limits, Waypoint

DEFAULT_V_MAX_M_S = 2.0
DEFAULT_A_MAX_M_S2 = 2.0
NAV_WAYPOINT, NAV_LOITER_TIME, NAV_RTL, NAV_LAND, NAV_TAKEOFF = 16, 19, 20, 21, 22
QGC_COMMANDS = {NAV_WAYPOINT: "waypoint", NAV_LOITER_TIME: "loiter time", NAV_RTL:
                "return to launch", NAV_LAND: "land", NAV_TAKEOFF: "take-off"}
KNOWN_UNSUPPORTED = {177: "DO_JUMP", 178: "DO_CHANGE_SPEED", 17: "LOITER_UNLIM",
                     18: "LOITER_TURNS", 201: "DO_SET_ROI", 206: "DO_SET_CAM_TRIGG_DIST",
                     2000: "IMAGE_START_CAPTURE", 530: "SET_CAMERA_MODE"}
FRAME_AMSL, FRAME_RELATIVE = (0, 5), (3, 6)  # MAV_FRAME_GLOBAL(_INT), ..._RELATIVE_ALT(_INT)


@dataclass(frozen=True)
class Home:
    lat_deg: float
    lon_deg: float
    alt_m: float  # AMSL


@dataclass(frozen=True)
class Mission:
    source: str
    waypoints: list[Waypoint]
    limits: Limits
    planner: str
    time_allocation: str
    home: Home | None
    lands: bool  # ends with a landing (QGroundControl land / return to launch)


def load_mission(path: str | Path, v_max: float | None = None,
                 a_max: float | None = None) -> Mission:
    """The mission in ``path`` (``.plan``: QGroundControl; anything else: YAML); ``v_max`` and
    ``a_max`` override the file's (or the defaults)."""
    path = Path(path)
    if path.suffix.lower() == ".plan":
        return _qgc_plan(path, v_max, a_max)
    return _yaml_mission(path, v_max, a_max)


def _limits(root: Section, v_max, a_max) -> Limits:
    v = v_max if v_max is not None else root.float("v_max", DEFAULT_V_MAX_M_S, min=0.0,
                                                    min_exclusive=True)
    a = a_max if a_max is not None else root.float("a_max", DEFAULT_A_MAX_M_S2, min=0.0,
                                                    min_exclusive=True)
    j = root.float("j_max", None, min=0.0, min_exclusive=True) if root.has("j_max") else None
    yaw_rate = root.float("yaw_rate_max_deg_s", 60.0, min=0.0, min_exclusive=True)
    return Limits(float(v), float(a), j, math.radians(yaw_rate))


def _home(section: Section) -> Home:
    return Home(section.float("lat", min=-90.0, max=90.0),
                section.float("lon", min=-180.0, max=180.0), section.float("alt"))


def _to_ned(home: Home, lat: float, lon: float, alt_amsl: float) -> np.ndarray:
    # Heights are AMSL on both sides: the geoid's undulation cancels over a mission's extent.
    n, e, d = pymap3d.geodetic2ned(lat, lon, alt_amsl, home.lat_deg, home.lon_deg, home.alt_m)
    return np.array([n, e, d], dtype=float)


def _yaml_mission(path: Path, v_max, a_max) -> Mission:
    root = Section(load_yaml(path), str(path))
    home = None
    if root.has("home"):
        home_section = root.section("home")
        home = _home(home_section)
        home_section.done()
    limits = _limits(root, v_max, a_max)
    planner = root.str("planner", "minsnap", choices=PLANNERS)
    allocation = root.str("time_allocation", "trapezoid", choices=TIME_ALLOCATIONS)
    corridor = (root.float("corridor_m", min=0.0, min_exclusive=True)
                if root.has("corridor_m") else None)
    items = root.list("waypoints")
    if len(items) < 2:
        raise root.error("waypoints", f"expected at least 2 waypoints, got {len(items)}")
    waypoints = []
    for i, item in enumerate(items):
        w = Section(item, str(path), f"waypoints[{i}]")
        forms = [k for k in ("ned", "lat") if w.has(k)]
        if len(forms) != 1:
            raise w.error(None, "expected exactly one of ned: [n, e, d] or lat/lon with "
                                "alt (AMSL) or rel_alt")
        if forms[0] == "ned":
            ned = w.vector("ned", 3)
        else:
            if home is None:
                raise w.error("lat", "a lat/lon waypoint needs home: {lat, lon, alt} in the "
                                     "file")
            lat = w.float("lat", min=-90.0, max=90.0)
            lon = w.float("lon", min=-180.0, max=180.0)
            heights = [k for k in ("alt", "rel_alt") if w.has(k)]
            if len(heights) != 1:
                raise w.error(None, "expected exactly one of alt (AMSL, m) or rel_alt (m above "
                                    "home)")
            alt = (w.float("alt") if heights[0] == "alt"
                   else home.alt_m + w.float("rel_alt"))
            ned = _to_ned(home, lat, lon, alt)
        yaw = w.float("yaw_deg", None) if w.has("yaw_deg") else None
        own = (w.float("corridor_m", min=0.0, min_exclusive=True) if w.has("corridor_m")
               else None)
        waypoints.append(Waypoint(ned, None if yaw is None else math.radians(yaw),
                                  w.float("hold_s", 0.0, min=0.0),
                                  w.float("t_s", None, min=0.0) if w.has("t_s") else None,
                                  own if own is not None else (corridor if i > 0 else None)))
        w.done()
    taught = [wp.time_s is not None for wp in waypoints]
    if any(taught) and not all(taught):
        raise root.error("waypoints", "t_s (teach-in times) must be on every waypoint or none")
    if any(taught) and planner != "spline43":
        raise root.error("planner", "waypoint t_s (teach-in times) are for planner: spline43")
    root.done()
    return Mission(str(path), waypoints, limits, planner, allocation, home, lands=False)


def _qgc_item(s: Section, item, lands: bool) -> tuple[int, list[float]]:
    """A plan item's command and its seven parameters (null as NaN), checked: a SimpleItem
    with a supported command, none after the landing."""
    kind = s.raw("type", None)
    if kind != "SimpleItem":
        what = item.get("complexItemType", kind) if isinstance(item, dict) else kind
        raise s.error("type", f"{what} is not supported (only SimpleItems: take-off, "
                              f"waypoint, loiter time, land, return to launch)")
    command = s.raw("command")
    if command not in QGC_COMMANDS:
        name = KNOWN_UNSUPPORTED.get(command, "")
        raise s.error("command", f"MAV_CMD {command}{' (' + name + ')' if name else ''} is "
                                 f"not supported (supported: " + ", ".join(
                                     f"{c} {n}" for c, n in QGC_COMMANDS.items()) + ")")
    if lands:
        raise s.error("command", "a mission item after the landing (land or return to "
                                 "launch ends the mission)")
    params = s.raw("params")
    if not isinstance(params, list) or len(params) != 7:
        raise s.error("params", "expected 7 values (param1..param7)")
    p = [math.nan if v is None else v for v in params]
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in p):
        raise s.error("params", "expected numbers or null")
    return command, p


def _qgc_plan(path: Path, v_max, a_max) -> Mission:
    root = Section(load_json(path), str(path))
    if root.raw("fileType", None) != "Plan":
        raise root.error("fileType", "expected \"Plan\" (a QGroundControl plan file)")
    mission = root.section("mission")
    home_raw = mission.raw("plannedHomePosition")
    if (not isinstance(home_raw, list) or len(home_raw) != 3
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                       and math.isfinite(v) for v in home_raw)):
        raise mission.error("plannedHomePosition", "expected [lat, lon, alt AMSL]")
    home = Home(float(home_raw[0]), float(home_raw[1]), float(home_raw[2]))
    items = mission.list("items")
    waypoints: list[Waypoint] = []
    yaw: float | None = None
    lands = False
    for i, item in enumerate(items):
        s = Section(item, str(path), f"mission.items[{i}]")
        command, p = _qgc_item(s, item, lands)
        current = waypoints[-1].ned_m if waypoints else np.zeros(3)
        if command in (NAV_RTL,):
            ned = np.array([0.0, 0.0, current[2]])
            lands = True
        else:
            frame = s.raw("frame")
            ned = _qgc_position(s, home, frame, p, current, command)
            if command == NAV_LAND:
                ned = np.array([ned[0], ned[1], current[2]])  # the descent is the autopilot's
                lands = True
        heading = p[3]
        if command in (NAV_WAYPOINT, NAV_LAND, NAV_TAKEOFF) and math.isfinite(heading):
            yaw = math.radians(heading)
        hold = p[0] if command in (NAV_WAYPOINT, NAV_LOITER_TIME) else 0.0
        if not (math.isfinite(hold) and hold >= 0.0):
            raise s.error("params", f"param1 (hold time, s) must be >= 0, got {hold}")
        waypoints.append(Waypoint(ned, yaw, float(hold)))
    if len(waypoints) < 2:
        raise mission.error("items", f"expected at least 2 positions (take-off and a waypoint), "
                                     f"got {len(waypoints)}")
    return Mission(str(path), waypoints, Limits(v_max or DEFAULT_V_MAX_M_S,
                                                a_max or DEFAULT_A_MAX_M_S2),
                   "minsnap", "trapezoid", home, lands)


def _qgc_position(s: Section, home: Home, frame, p: list, current: np.ndarray,
                  command: int) -> np.ndarray:
    lat, lon, alt = p[4], p[5], p[6]
    if frame not in FRAME_AMSL + FRAME_RELATIVE:
        what = {10: "terrain altitude (10)", 11: "terrain altitude (11)"}.get(frame, str(frame))
        raise s.error("frame", f"frame {what} is not supported (0/5 global AMSL, 3/6 relative "
                               f"altitude)")
    if not math.isfinite(alt):
        raise s.error("params", "param7 (altitude) is missing")
    amsl = alt if frame in FRAME_AMSL else home.alt_m + alt
    if command == NAV_TAKEOFF and (not math.isfinite(lat) or not math.isfinite(lon)
                                   or (lat == 0.0 and lon == 0.0)):
        return np.array([current[0], current[1], home.alt_m - amsl])  # straight up from home
    if not (math.isfinite(lat) and math.isfinite(lon)) or abs(lat) > 90 or abs(lon) > 180:
        raise s.error("params", f"param5/param6 (latitude, longitude) are not a position: "
                                f"{lat}, {lon}")
    return _to_ned(home, lat, lon, amsl)


__all__ = ["ConfigError", "Home", "Mission", "load_mission"]
