"""The command-line programs: outputs, files, and one-line errors with exit status 2."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from companion import cli as companion_cli
from mission import cli as mission_cli
from sitl_plant import cli as plant_cli

ROOT = Path(__file__).parent.parent
EXAMPLE = ROOT / "examples" / "figure8.yaml"


def write(tmp_path, text, name="scenario.yaml"):
    path = tmp_path / name
    path.write_text(text)
    return str(path)


def short_example(**changes):
    doc = yaml.safe_load(EXAMPLE.read_text())
    doc["duration_s"] = 2
    doc["events"] = [{"t": 1, "payload": {"mass": 0.2}}]
    doc.update(changes)
    return yaml.safe_dump(doc)


def test_sim_json_has_the_documented_fields(tmp_path, capsys):
    path = write(tmp_path, short_example())
    assert plant_cli.main(["sim", path, "--json"]) == 0
    out = capsys.readouterr().out
    result = json.loads(out)  # exactly one JSON object, nothing else on stdout
    assert set(result) >= {"status", "sim_time_s", "wall_time_s", "truth", "estimates", "tracking"}
    assert result["status"] == "ok" and result["sim_time_s"] == pytest.approx(2.0)
    assert result["truth"]["mass"] == pytest.approx(1.36)  # after the 0.2 kg payload
    assert result["truth"]["inertia"] == pytest.approx([0.013, 0.013, 0.024])
    assert result["estimates"] is None
    assert set(result["tracking"]) == {"rmse_m", "max_error_m", "final_error_m",
                                       "z_steady_state_error_m"}


def test_sim_writes_timeseries_and_plot(tmp_path, capsys):
    path = write(tmp_path, short_example())
    csv, png = tmp_path / "out.csv", tmp_path / "out.png"
    assert plant_cli.main(["sim", path, "--timeseries", str(csv), "--plot", str(png)]) == 0
    lines = csv.read_text().splitlines()
    header = lines[0].split(",")
    assert header[:4] == ["t_s", "p_n_m", "p_e_m", "p_d_m"] and "truth_mass_kg" in header
    assert len(lines) == 1 + 500  # one row per control step: 2 s at 250 Hz
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "RMSE" in capsys.readouterr().out


@pytest.mark.parametrize("text, expected", [
    ("airframe: seed000-quad\n", "scenario.yaml: controller.type: missing"),
    ("controller: {type: geometric}\ntrajectory: {type: hover, position: [0, 0, -1]}\n"
     "duration_s: 1\nairframe: seed000-quad\nduraton: 3\n", "scenario.yaml: duraton: unknown key"),
    ("airframe: seed000-quad\ncontroller: {type: pid}\n", "controller.type: expected one of"),
    ("airframe: nope\n", "airframe: unknown airframe 'nope'"),
    ("airframe: {base: seed000-quad, mass: -1}\n", "airframe.mass: expected a number > 0"),
    ("airframe: seed000-quad\ncontroller: {type: geometric}\n"
     "trajectory: {type: hover, position: [0, 0]}\nduration_s: 1\n",
     "trajectory.position: expected a list of 3 numbers"),
    ("airframe: seed000-quad\ncontroller: {type: geometric, gains: {kx: -1}}\n"
     "trajectory: {type: hover, position: [0, 0, -1]}\nduration_s: 1\n",
     "controller.gains.kx: expected a number > 0"),
    ("airframe: seed000-quad\ncontroller: {type: geometric}\n"
     "trajectory: {type: hover, position: [0, 0, -1]}\nduration_s: 1\n"
     "events: [{t: 0.5, motor: {index: 7, efficiency: 0.5}}]\n",
     "events[0].motor.index: expected an integer in [0, 3]"),
    ("airframe: seed000-quad\ncontroller: {type: geometric}\n"
     "trajectory: {type: hover, position: [0, 0, -1]}\nduration_s: 1\ncontrol_rate_hz: 300\n",
     "physics_rate_hz (1000) must be a whole multiple of control_rate_hz (300)"),
    ("airframe: [unclosed\n", "YAML syntax error at line 2"),
    ("- just\n- a list\n", "scenario.yaml: expected a mapping"),
    ("", "empty file"),
])
def test_bad_scenarios_get_one_line_errors(tmp_path, capsys, text, expected):
    path = write(tmp_path, text)
    assert plant_cli.main(["sim", path]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    err = captured.err.strip()
    assert "\n" not in err and "Traceback" not in err
    assert expected in err, err


def test_missing_file_is_a_bad_input(capsys):
    assert plant_cli.main(["sim", "/nonexistent/scenario.yaml"]) == 2
    assert "cannot read" in capsys.readouterr().err


def test_console_scripts_and_module_entry_points_agree(tmp_path):
    bin_dir = Path(sys.executable).parent
    env = dict(os.environ)
    for argv in ([str(bin_dir / "companion"), "airframes"],
                 [sys.executable, "-m", "companion", "airframes"]):
        out = subprocess.run(argv, capture_output=True, text=True, env=env, check=True).stdout
        assert "seed000-quad" in out and "seed003-quad" in out and "generic-quad-x" in out
    bad = write(tmp_path, "airframe: nope\n")
    for argv in ([str(bin_dir / "sitl-plant"), "sim", bad],
                 [sys.executable, "-m", "sitl_plant", "sim", bad]):
        proc = subprocess.run(argv, capture_output=True, text=True, env=env)
        assert proc.returncode == 2 and proc.stderr.count("\n") == 1
    for argv in ([str(bin_dir / "mission"), "preview", str(EXAMPLE)],
                 [sys.executable, "-m", "mission", "preview", str(EXAMPLE)]):
        proc = subprocess.run(argv, capture_output=True, text=True, env=env)
        assert proc.returncode == 0 and "feasible" in proc.stdout


def test_companion_airframe_details(capsys):
    assert companion_cli.main(["airframes", "seed000-quad"]) == 0
    out = capsys.readouterr().out
    assert "thrust-to-weight  2.000" in out and "quad_x" in out
    assert companion_cli.main(["airframes", "nope"]) == 2


def test_mission_preview_flags_an_infeasible_trajectory(tmp_path, capsys):
    fast = write(tmp_path, "trajectory: {type: circle, center: [0, 0, -5], radius: 20, "
                           "period_s: 4, ramp_s: 0}\n")
    assert mission_cli.main(["preview", fast, "--duration", "4"]) == 1
    assert "NOT feasible" in capsys.readouterr().out
    assert mission_cli.main(["preview", write(tmp_path, "trajectory: {type: hover}\n")]) == 2
    assert "trajectory.position: missing" in capsys.readouterr().err


def test_identify_refuses_what_is_not_a_flight_log(tmp_path, capsys):
    from companion.cli import main

    (tmp_path / "flight.tlog").write_bytes(b"\x00" * 64)
    assert main(["identify", str(tmp_path), "--mass", "1.2"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "flight.tlog" in err[0]
    assert main(["identify", str(tmp_path / "missing"), "--mass", "1.2"]) == 2
    assert "no such flight log" in capsys.readouterr().err
