"""Mission files (mission/missionfile.py) and the ``mission`` CLI's plan and preview: YAML and
QGroundControl plans to local NED (checked against pymap3d), one-line errors with exit
status 2, the ``--json`` keys others rely on, and the written trajectory flown by
``sitl-plant sim``."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pymap3d
import pytest

from mission.cli import main as mission_main
from mission.missionfile import load_mission

ROOT = Path(__file__).resolve().parents[1]
HOME = (47.397742, 8.545594, 488.0)
GEODESY_TOL_M = 1e-6  # the same library both ways: only round-off


def qgc_item(command, frame, params, **extra):
    return {"type": "SimpleItem", "autoContinue": True, "command": command, "frame": frame,
            "params": params, "doJumpId": 1, **extra}


def plan_file(path: Path, items, home=HOME) -> Path:
    """A plan in QGroundControl's documented format (docs.qgroundcontrol.com, Plan File)."""
    path.write_text(json.dumps({
        "fileType": "Plan", "version": 1, "groundStation": "QGroundControl",
        "geoFence": {"circles": [], "polygons": [], "version": 2},
        "rallyPoints": {"points": [], "version": 2},
        "mission": {"version": 2, "firmwareType": 12, "vehicleType": 2, "cruiseSpeed": 15,
                    "hoverSpeed": 5, "globalPlanAltitudeMode": 1,
                    "plannedHomePosition": list(home), "items": items}}, indent=2))
    return path


def test_a_qgroundcontrol_plan_parses_to_the_right_local_waypoints(tmp_path):
    lat1, lon1 = 47.39790, 8.54570
    lat2, lon2 = 47.39780, 8.54590
    path = plan_file(tmp_path / "m.plan", [
        qgc_item(22, 3, [0, 0, 0, None, 0, 0, 10], AMSLAltAboveTerrain=None, Altitude=10,
                 AltitudeMode=1),
        qgc_item(16, 3, [2.5, 0, 0, 90, lat1, lon1, 12]),                 # relative altitude
        qgc_item(16, 0, [0, 0, 0, None, lat2, lon2, 500.0]),             # AMSL
        qgc_item(19, 3, [4.0, 0, 0, 0, lat2, lon2, 8]),                   # loiter time
        qgc_item(20, 2, [0, 0, 0, 0, 0, 0, 0]),                          # return to launch
    ])
    m = load_mission(path)
    ned = np.array([w.ned_m for w in m.waypoints])
    expected = np.array([
        [0.0, 0.0, -10.0],
        pymap3d.geodetic2ned(lat1, lon1, HOME[2] + 12, *HOME),
        pymap3d.geodetic2ned(lat2, lon2, 500.0, *HOME),
        pymap3d.geodetic2ned(lat2, lon2, HOME[2] + 8, *HOME),
    ])
    np.testing.assert_allclose(ned[:4], expected, atol=GEODESY_TOL_M)
    np.testing.assert_allclose(ned[4], [0.0, 0.0, expected[3][2]], atol=GEODESY_TOL_M)
    assert [w.hold_s for w in m.waypoints] == [0.0, 2.5, 0.0, 4.0, 0.0]
    assert m.waypoints[1].yaw_rad == pytest.approx(np.pi / 2)
    assert m.waypoints[2].yaw_rad == pytest.approx(np.pi / 2)  # unchanged (null)
    assert m.lands and m.home.alt_m == HOME[2]


def test_yaml_mission_with_geodetic_waypoints(tmp_path):
    path = tmp_path / "m.yaml"
    path.write_text(f"""
home: {{lat: {HOME[0]}, lon: {HOME[1]}, alt: {HOME[2]}}}
v_max: 2.0
a_max: 3.0
planner: minjerk
corridor_m: 0.5
waypoints:
  - {{ned: [0, 0, -2]}}
  - {{ned: [5, 0, -2], yaw_deg: 90, hold_s: 1.0, corridor_m: 0.2}}
  - {{lat: 47.39790, lon: 8.54570, alt: 491.0}}
  - {{lat: 47.39790, lon: 8.54580, rel_alt: 4.0}}
""")
    m = load_mission(path)
    assert m.planner == "minjerk" and m.limits.speed_m_s == 2.0 and m.limits.accel_m_s2 == 3.0
    np.testing.assert_allclose(m.waypoints[2].ned_m,
                               pymap3d.geodetic2ned(47.39790, 8.54570, 491.0, *HOME),
                               atol=GEODESY_TOL_M)
    np.testing.assert_allclose(m.waypoints[3].ned_m,
                               pymap3d.geodetic2ned(47.39790, 8.54580, HOME[2] + 4.0, *HOME),
                               atol=GEODESY_TOL_M)
    assert m.waypoints[1].hold_s == 1.0
    # A waypoint's own corridor, else the file's; none before the first waypoint.
    assert [w.corridor_m for w in m.waypoints] == [None, 0.2, 0.5, 0.5]


BAD_YAML = {
    "no_waypoints": ("v_max: 2\n", "waypoints: missing"),
    "one_waypoint": ("waypoints:\n  - {ned: [0, 0, -2]}\n", "at least 2 waypoints"),
    "two_forms": ("waypoints:\n  - {ned: [0, 0, -2], lat: 47}\n  - {ned: [1, 0, -2]}\n",
                  "waypoints[0]: expected exactly one of"),
    "no_home": ("waypoints:\n  - {ned: [0, 0, -2]}\n  - {lat: 47.3, lon: 8.5, alt: 490}\n",
                "waypoints[1].lat: a lat/lon waypoint needs home"),
    "bad_vector": ("waypoints:\n  - {ned: [0, 0]}\n  - {ned: [1, 0, -2]}\n",
                   "waypoints[0].ned: expected a list of 3 numbers"),
    "typo": ("v_mx: 2\nwaypoints:\n  - {ned: [0, 0, -2]}\n  - {ned: [1, 0, -2]}\n",
             "v_mx: unknown key"),
    "planner": ("planner: fast\nwaypoints:\n  - {ned: [0, 0, -2]}\n  - {ned: [1, 0, -2]}\n",
                "planner: expected one of minsnap, minjerk, spline43"),
    "same_point": ("waypoints:\n  - {ned: [0, 0, -2]}\n  - {ned: [0, 0, -2]}\n",
                   "waypoints 0 and 1 are the same point"),
    "yaml_syntax": ("waypoints: [\n", "YAML syntax error"),
    "negative_speed": ("v_max: -1\nwaypoints:\n  - {ned: [0, 0, -2]}\n  - {ned: [1, 0, -2]}\n",
                       "v_max: expected a number > 0"),
}

BAD_PLANS = {
    "complex": ({"type": "ComplexItem", "complexItemType": "survey"},
                "mission.items[1].type: survey is not supported"),
    "do_jump": (qgc_item(177, 2, [1, 3, 0, 0, 0, 0, 0]),
                "mission.items[1].command: MAV_CMD 177 (DO_JUMP) is not supported"),
    "terrain": (qgc_item(16, 10, [0, 0, 0, 0, 47.3979, 8.5457, 10]),
                "mission.items[1].frame: frame terrain altitude (10) is not supported"),
    "params": (qgc_item(16, 3, [0, 0, 0]), "mission.items[1].params: expected 7 values"),
}


def run_cli(*args) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "mission", *args], capture_output=True,
                          text=True, timeout=120)


def assert_one_line_error(proc, path: Path, message: str) -> None:
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert lines[0].startswith(f"mission: error: {path}"), lines[0]
    assert message in lines[0], lines[0]


@pytest.mark.parametrize("case", sorted(BAD_YAML))
def test_bad_yaml_missions_give_one_line_and_exit_2(tmp_path, case, capsys):
    text, message = BAD_YAML[case]
    path = tmp_path / f"{case}.yaml"
    path.write_text(text)
    assert mission_main(["plan", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"mission: error: {path}"), err
    assert message in err[0], err[0]


@pytest.mark.parametrize("case", sorted(BAD_PLANS))
def test_unsupported_plan_items_give_one_line_and_exit_2(tmp_path, case):
    item, message = BAD_PLANS[case]
    path = plan_file(tmp_path / f"{case}.plan",
                     [qgc_item(22, 3, [0, 0, 0, None, 0, 0, 10]), item])
    assert_one_line_error(run_cli("plan", str(path)), path, message)


def test_a_malformed_plan_file_is_one_line(tmp_path):
    path = tmp_path / "broken.plan"
    path.write_text('{"fileType": "Plan", "mission": {')
    assert_one_line_error(run_cli("plan", str(path)), path, "JSON syntax error at line 1")


def test_plan_json_keys_and_the_trajectory_file(tmp_path):
    out = tmp_path / "traj.json"
    proc = run_cli("plan", str(ROOT / "examples" / "mission-short.yaml"), "-o", str(out),
                   "--json")
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    for key in ("duration_s", "segments", "max_speed_m_s", "max_accel_m_s2", "waypoints_ned",
                "planning_time_s", "time_scale_K", "legs"):
        assert key in summary
    assert summary["max_speed_m_s"] <= summary["limits"]["v_max_m_s"] * (1 + 1e-9)
    assert len(summary["waypoints_ned"]) == 5 and out.exists()
    # The written trajectory is what sitl-plant sim flies (ICL on the seed-000 quadrotor).
    scenario = tmp_path / "fly.yaml"
    scenario.write_text(f"airframe: seed000-quad\ncontroller: {{type: icl}}\n"
                        f"trajectory: {{type: polynomial, file: {out}}}\n"
                        f"duration_s: {summary['duration_s']}\n")
    sim = subprocess.run([sys.executable, "-m", "sitl_plant", "sim", str(scenario), "--json"],
                         capture_output=True, text=True, timeout=300)
    assert sim.returncode == 0, sim.stderr
    result = json.loads(sim.stdout)
    assert result["status"] == "ok"
    assert result["tracking"]["rmse_m"] <= 0.02  # the exact belief: the loop, not the estimator


def test_preview_draws_a_mission_and_judges_the_airframe(tmp_path):
    png = tmp_path / "preview.png"
    proc = run_cli("preview", str(ROOT / "examples" / "mission-short.yaml"), "-o", str(png),
                   "--airframe", "seed000-quad")
    assert proc.returncode == 0, proc.stderr
    assert "feasible" in proc.stdout and png.stat().st_size > 10_000
    # A 25 m/s^2 mission asks more thrust than the rotors have.
    fast = tmp_path / "fast.yaml"
    fast.write_text("v_max: 30\na_max: 25\nwaypoints:\n  - {ned: [0, 0, -2]}\n"
                    "  - {ned: [40, 0, -2]}\n")
    proc = run_cli("preview", str(fast), "--airframe", "seed000-quad")
    assert proc.returncode == 1 and "NOT feasible" in proc.stdout
