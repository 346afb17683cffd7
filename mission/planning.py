"""A mission file to a plan: read, planned, summarised, written as a trajectory file.

What both ``mission plan``/``preview`` (:mod:`mission.cli`) and ``mission fly``
(:mod:`mission.fly`) do with a mission before they differ; planning problems are one-line
:class:`~companion.config.ConfigError` naming the file.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

from companion.config import ConfigError, load_yaml
from mission.missionfile import Mission, load_mission
from mission.planner import Plan, PlanningError, plan


def is_mission_file(path: str | Path) -> bool:
    """A ``.plan`` file, or YAML whose top level has ``waypoints``."""
    path = Path(path)
    if path.suffix.lower() == ".plan":
        return True
    if path.suffix.lower() not in (".yaml", ".yml"):
        return False
    doc = load_yaml(path)
    return isinstance(doc, dict) and "waypoints" in doc


def plan_mission(file: str, v_max: float | None = None,
                 a_max: float | None = None) -> tuple[Mission, Plan, float]:
    """The mission in ``file``, its plan and the planning time (s); planning problems are
    one-line errors naming the file."""
    mission = load_mission(file, v_max, a_max)
    started = time.perf_counter()
    try:
        result = plan(mission.waypoints, mission.limits, mission.planner,
                      mission.time_allocation)
    except PlanningError as exc:
        raise ConfigError(f"{file}: {exc}") from None
    return mission, result, time.perf_counter() - started


def plan_summary(mission: Mission, result: Plan, planning_time_s: float,
                 output: str | None) -> dict:
    p = result.peaks
    return {
        "file": mission.source, "planner": result.planner,
        "time_allocation": mission.time_allocation,
        "duration_s": result.duration_s, "segments": result.segments,
        "waypoints": len(result.waypoints_ned_m),
        "waypoints_ned": result.waypoints_ned_m.tolist(),
        "waypoint_times_s": result.waypoint_times_s.tolist(),
        "max_speed_m_s": p["speed_m_s"], "max_accel_m_s2": p["accel_m_s2"],
        "max_jerk_m_s3": p["jerk_m_s3"],
        "max_speed_axes_m_s": p["speed_m_s_axes"], "max_accel_axes_m_s2": p["accel_m_s2_axes"],
        "max_jerk_axes_m_s3": p["jerk_m_s3_axes"],
        "max_yaw_rate_deg_s": math.degrees(p["yaw_rate_rad_s"]),
        "limits": {"v_max_m_s": mission.limits.speed_m_s, "a_max_m_s2": mission.limits.accel_m_s2,
                   "j_max_m_s3": mission.limits.jerk_m_s3,
                   "yaw_rate_max_deg_s": math.degrees(mission.limits.yaw_rate_rad_s)},
        "legs": [{"first_waypoint": leg.first, "last_waypoint": leg.last,
                  "time_scale_K": leg.time_scale, "limited_by": leg.limiting,
                  "duration_s": leg.duration_s} for leg in result.legs],
        "time_scale_K": [leg.time_scale for leg in result.legs],
        "home": None if mission.home is None else {"lat": mission.home.lat_deg,
                                                   "lon": mission.home.lon_deg,
                                                   "alt": mission.home.alt_m},
        "planning_time_s": planning_time_s, "output": output,
    }


def write_trajectory(result: Plan, mission: Mission, path: str | Path) -> None:
    mapping = result.trajectory.to_mapping()
    mapping["info"] = {**mapping.get("info", {}), "mission": mission.source,
                       "waypoints_ned": result.waypoints_ned_m.tolist(),
                       "waypoint_times_s": result.waypoint_times_s.tolist()}
    try:
        Path(path).write_text(json.dumps(mapping) + "\n")
    except OSError as exc:
        raise ConfigError(f"{path}: cannot write: {exc.strerror or exc}") from None
