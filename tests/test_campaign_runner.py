"""Running a campaign (sitl_plant/campaign/runner.py): the same rows with one worker and
two, a run that raises recorded as an error row without ending the campaign, resume from
the rows already written."""

from __future__ import annotations

from pathlib import Path

import pytest

import sitl_plant.harness.runner
from companion.config import ConfigError
from sitl_plant.campaign.runner import read_rows, run_campaign, write_rows
from sitl_plant.campaign.spec import campaign_from_mapping

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = {"airframe": "seed000-quad", "controller": {"type": "icl"},
            "trajectory": {"type": "figure8", "center": [0, 0, -1.5], "size": [1.2, 0.6],
                           "period_s": 8},
            "sensors": {"gyro_noise_std": 0.005}, "duration_s": 2.0}  # short: a test
VARY = {"airframe.mass": {"uniform": [1.0, 1.4]},
        "controller.belief.mass": {"grid": [1.0, 1.2]}}


def spec(runs=4):
    return campaign_from_mapping({"scenario": SCENARIO, "runs": runs, "seed": 7,
                                  "vary": VARY}, "campaign", ROOT)


def without_wall_time(rows):
    return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in rows]


def test_one_and_two_workers_give_the_same_rows():
    one = run_campaign(spec(), workers=1)
    two = run_campaign(spec(), workers=2)
    assert [r["run"] for r in one] == [0, 1, 2, 3]
    assert without_wall_time(one) == without_wall_time(two)
    row = one[0]
    assert row["status"] == "ok" and row["sim_time_s"] == pytest.approx(2.0)
    assert row["truth_mass_kg"] == row["vary.airframe.mass"]
    assert row["mass_error_rel"] == pytest.approx(row["est_mass_kg"] / row["truth_mass_kg"] - 1)
    assert {"rmse_m", "est_jxx_kg_m2", "inertia_error_max_rel"} <= set(row)


def test_a_run_that_raises_is_an_error_row(monkeypatch):
    real = sitl_plant.harness.runner.run

    def flaky(scenario, *args, **kwargs):
        if scenario.source == "run 2":
            raise FloatingPointError("the plant blew up")
        return real(scenario, *args, **kwargs)

    monkeypatch.setattr(sitl_plant.harness.runner, "run", flaky)
    rows = run_campaign(spec(), workers=1)
    assert [r["status"] for r in rows] == ["ok", "ok", "error", "ok"]
    assert rows[2]["error"] == "FloatingPointError: the plant blew up"


def test_resume_runs_only_what_is_missing(tmp_path):
    out = tmp_path / "results.csv"
    first = run_campaign(spec(), workers=1, done={2, 3})
    write_rows(out, first)
    done = {int(r["run"]) for r in read_rows(out)}
    assert done == {0, 1}
    rest = run_campaign(spec(), workers=1, done=done)
    assert [r["run"] for r in rest] == [2, 3]
    write_rows(out, read_rows(out) + rest)
    rows = read_rows(out)
    assert [int(r["run"]) for r in rows] == [0, 1, 2, 3]
    full = run_campaign(spec(), workers=1)
    assert rows[3]["rmse_m"] == pytest.approx(full[3]["rmse_m"], rel=1e-12)  # CSV round trip


def test_a_bad_value_stops_the_campaign_before_anything_runs(monkeypatch):
    bad = campaign_from_mapping({"scenario": SCENARIO, "runs": 2,
                                 "vary": {"airframe.mass": {"uniform": [-2.0, -1.0]}}},
                                "campaign", ROOT)
    monkeypatch.setattr(sitl_plant.harness.runner, "run",
                        lambda *a, **k: pytest.fail("a run started"))
    with pytest.raises(ConfigError, match="run 0"):
        run_campaign(bad, workers=1)
    with pytest.raises(ConfigError, match="results go to a .csv or .parquet file"):
        write_rows(Path("results.xlsx"), [])


def test_parquet_holds_the_same_table(tmp_path):
    rows = run_campaign(spec(), workers=1)
    write_rows(tmp_path / "r.parquet", rows)
    write_rows(tmp_path / "r.csv", rows)
    parquet, csv_rows = read_rows(tmp_path / "r.parquet"), read_rows(tmp_path / "r.csv")
    assert [r["rmse_m"] for r in parquet] == [r["rmse_m"] for r in rows]
    assert [r["rmse_m"] for r in csv_rows] == pytest.approx([r["rmse_m"] for r in rows],
                                                            rel=1e-15)
    assert [r["status"] for r in parquet] == ["ok"] * 4


def test_the_command_writes_the_table_resumes_and_reports(tmp_path):
    import json
    import subprocess
    import sys

    import yaml

    campaign = tmp_path / "campaign.yaml"
    campaign.write_text(yaml.safe_dump({"scenario": SCENARIO, "runs": 2, "seed": 7,
                                        "vary": {"airframe.mass": {"uniform": [1.0, 1.4]}}}))
    out = tmp_path / "results.csv"
    cmd = [sys.executable, "-m", "sitl_plant", "campaign", str(campaign), "-o", str(out),
           "--workers", "1", "--json", "--plot", str(tmp_path / "plots")]
    first = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert first.returncode == 0, first.stderr
    report = json.loads(first.stdout)
    assert {"runs", "ok", "failed", "results", "summary"} <= set(report)
    assert report["runs"] == 2 and report["ok"] == 2 and report["results"] == str(out)
    assert report["summary"]["errors"]["rmse_m"]["runs"] == 2
    plots = sorted(p.name for p in (tmp_path / "plots").iterdir())
    assert plots == ["distributions.png", "vs_airframe_mass.png"]
    again = subprocess.run(cmd + ["--resume"], capture_output=True, text=True, timeout=300)
    assert json.loads(again.stdout)["runs"] == 2  # nothing left to run, the table kept
    assert [int(r["run"]) for r in read_rows(out)] == [0, 1]
    bad = subprocess.run([sys.executable, "-m", "sitl_plant", "campaign", str(tmp_path / "no")],
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1
