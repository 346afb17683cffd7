"""Flying on positions only (issue 16's transfer of seed 002's observer to the multirotor): the
harness's sensors can report no velocity and the controller then flies an estimate from the
positions, in the harness and in the daemon (``velocity_source``). Figures in
docs/results/position_only.md (tools/reproduce/position_only.py, which these flights share)."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from companion.config import ConfigError
from companion.estimation.velocity_observer import PositionVelocity
from companion.mavlink import mavlink
from tests.sitl_server import worker_instance
from tests.test_companion_service import DT, attitude, feed, flight, flying_service

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools" / "reproduce"))
import position_only  # noqa: E402

NOISE_M = 0.002  # the position noise
# The observer's tracking on 2 mm noise: 0.36-1.36 cm RMSE over the shipped airframes
# (docs/results/position_only.md); 2 cm leaves room for other seeds, and is 9x under the
# one-step difference's best (17.7 cm).
OBSERVER_RMSE_M = 0.02
OBSERVER_VELOCITY_RMS_M_S = 0.05  # measured 0.021-0.024 m/s; the difference's is 1.2 m/s
DIFFERENCE_WORSE = 10.0  # the one-step difference's velocity error is at least 10x the observer's


@pytest.mark.parametrize("airframe", ["seed000-quad", "crazyflie", "heavy-quad-25kg"])
def test_the_observer_flies_on_noisy_positions_where_a_difference_does_not(airframe):
    obs = position_only.fly(airframe, NOISE_M, None, "observer")
    diff = position_only.fly(airframe, NOISE_M, None, "finite_difference")
    assert obs["status"] == "ok"
    assert obs["tracking_rmse_m"] < OBSERVER_RMSE_M, obs
    assert obs["velocity_error_rms_m_s"] < OBSERVER_VELOCITY_RMS_M_S, obs
    assert diff["velocity_error_rms_m_s"] > DIFFERENCE_WORSE * obs["velocity_error_rms_m_s"]
    assert diff["tracking_rmse_m"] > obs["tracking_rmse_m"]


def test_position_only_sensors_report_no_velocity():
    sc = position_only.scenario("seed000-quad", 0.0, None, "observer")
    assert not sc.sensors.velocity
    from sitl_plant.physics.sensors import Sensors
    state = Sensors(sc.sensors, np.random.default_rng(0), 0.004).measure(
        0.0, np.zeros(3), np.array([1.0, 2.0, 3.0]), np.array([1.0, 0, 0, 0]), np.zeros(3))
    assert np.all(state.v_ned_m_s == 0.0)


def test_position_only_sensors_need_a_velocity_source():
    from sitl_plant.harness.scenario import scenario_from_mapping
    with pytest.raises(ConfigError, match="velocity_source"):
        scenario_from_mapping({"airframe": "seed000-quad", "controller": {"type": "icl"},
                               "trajectory": {"type": "hover", "position": [0, 0, -1]},
                               "sensors": {"velocity": False}, "duration_s": 1}, "t.yaml")


def test_a_difference_is_taken_between_new_fixes_only():
    fd = PositionVelocity("finite_difference")
    z = np.zeros(3)
    fd.estimate(0.0, np.zeros(3), z, z)
    fd.estimate(0.004, np.zeros(3), z, z)  # the same fix, held: no new difference
    v = fd.estimate(0.010, np.array([0.01, 0.0, 0.0]), z, z)
    assert v[0] == pytest.approx(1.0)  # 1 cm in 10 ms, not in 6


def position_without_velocity(t, p=(0.0, 0.0, -2.0)):
    nan = math.nan
    return mavlink.MAVLink_local_position_ned_message(int(round(t * 1000)), *p, nan, nan, nan)


def test_the_daemon_flies_positions_without_velocity_when_told_to():
    """A vehicle reporting NaN velocity (motion capture): rejected with the reported velocity,
    flown with the observer. Seed 002's observer trusts the reference: off it at a steady
    velocity v (here 0.5 m/s north against a hover), its estimate settles at
    (eta1 v_d + eta2 v) / (eta1 + eta2) (plus lambda_c e, small), half of v at the defaults."""
    svc, link = flying_service(flight(velocity_source={"type": "observer"}))
    t = 0.0
    for _ in range(250):  # 1 s moving north at 0.5 m/s
        feed(svc, position_without_velocity(t, (0.5 * t, 0.0, -2.0)))
        feed(svc, attitude(t))
        t += DT
    assert svc.counters["rejected_positions"] == 0 and len(link.of("SET_ATTITUDE_TARGET")) > 200
    g = svc.config.velocity_source.gains
    steady = g.eta2 / (g.eta1 + g.eta2) * 0.5
    assert svc.telemetry.v[0] == pytest.approx(steady, abs=0.01)  # e_c adds 0.02 x 0.5 m
    reported, _ = flying_service()
    feed(reported, position_without_velocity(0.0))
    assert reported.counters["rejected_positions"] == 1


def test_a_bad_velocity_source_is_a_one_line_error():
    with pytest.raises(ConfigError, match="velocity_source.type"):
        flight(velocity_source={"type": "kalman"})


POSITION_ONLY_INSTANCE = worker_instance(1)  # (and 2)
NOISY_VEHICLE = """
airframe: seed000-quad
controller: {type: geometric}
trajectory: {type: hover, position: [0, 0, -2.5]}
sensors: {position_noise_std: 0.002}
duration_s: 100
"""
FIGURE8 = """
airframe: seed000-quad
mode: rate
controller: {type: icl}
trajectory: {type: figure8, center: [0, 0, -2.5], size: [1.2, 0.6], period_s: 8,
             yaw_amplitude_deg: 30, yaw_period_s: 4}
duration_s: 20
on_complete: hold
"""
# The daemon ignoring the vehicle's velocity, on positions with 2 mm of noise: within this of
# the truth (the harness: 0.29 cm; the flight prints its figure). The vehicle's own firmware
# flies on its sensors, whose noise is the scenario's.
IGNORING_RMSE_M = 0.05


def test_the_daemon_flies_on_positions_only_over_mavlink(tmp_path):
    from tests.test_companion_e2e import fly_companion

    results = {}
    for offset, source in ((0, "reported"), (1, "observer")):
        run = tmp_path / source
        run.mkdir()
        flight = FIGURE8 + f"velocity_source: {{type: {source}}}\n"
        proc, _ = fly_companion(run, POSITION_ONLY_INSTANCE + offset, flight,
                                sitl_scenario=NOISY_VEHICLE)
        assert proc.returncode == 0, proc.stderr
        results[source] = json.loads(proc.stdout.strip().splitlines()[-1])
    observed, reported = results["observer"], results["reported"]
    assert observed["completed"] and observed["tracking_rmse_m"] < IGNORING_RMSE_M
    assert reported["completed"]
    print(f"2 mm position noise: tracking RMSE {reported['tracking_rmse_m'] * 100:.2f} cm on "
          f"the reported velocity, {observed['tracking_rmse_m'] * 100:.2f} cm ignoring it")
