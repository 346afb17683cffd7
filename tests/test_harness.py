"""The in-process harness: sensors, events, delays, determinism, take-off, crash detection."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from companion.config import ConfigError
from companion.types import GRAVITY_M_S2
from sitl_plant.harness.runner import FAR_ARM_LENGTHS, FAR_SUSTAINED_S, run
from sitl_plant.harness.scenario import scenario_from_mapping
from sitl_plant.physics.sensors import SensorConfig, Sensors

HOVER = {
    "airframe": "seed000-quad",
    "controller": {"type": "geometric"},
    "trajectory": {"type": "hover", "position": [0, 0, -2]},
    "duration_s": 4,
    "seed": 7,
}
STD_RTOL = 0.05  # 20 000 samples: the sample std of a Gaussian is within 5 % at ~7 sigma


def fly(**changes):
    doc = copy.deepcopy(HOVER)
    doc.update(changes)
    return run(scenario_from_mapping(doc, "test"))


def test_sensor_noise_has_the_configured_level_and_latency_delays():
    rng = np.random.default_rng(1)
    sensors = Sensors(SensorConfig(gyro_noise_std=0.02, position_noise_std=0.003), rng, 0.004)
    omega = np.array([0.1, -0.2, 0.3])
    readings = np.array([sensors.measure(k * 0.004, np.zeros(3), np.zeros(3),
                                         np.array([1.0, 0, 0, 0]), omega).omega_frd_rad_s
                         for k in range(20000)])
    np.testing.assert_allclose(readings.mean(axis=0), omega, atol=0.001)
    np.testing.assert_allclose(readings.std(axis=0), 0.02, rtol=STD_RTOL)

    delayed = Sensors(SensorConfig(latency_s=0.02), rng, 0.004)  # 5 control periods
    seen = [delayed.measure(k * 0.004, np.array([k * 1.0, 0, 0]), np.zeros(3),
                            np.array([1.0, 0, 0, 0]), np.zeros(3)).p_ned_m[0] for k in range(20)]
    assert seen[10] == 5.0 and seen[19] == 14.0


def test_gyro_bias_walk_grows_like_sqrt_time():
    walks = []
    for seed in range(200):
        s = Sensors(SensorConfig(gyro_bias_walk=0.01), np.random.default_rng(seed), 0.004)
        for k in range(2501):  # 10 s
            s.measure(k * 0.004, np.zeros(3), np.zeros(3), np.array([1.0, 0, 0, 0]), np.zeros(3))
        walks.append(s.gyro_bias)
    # After 10 s the bias has std 0.01 sqrt(10) per axis; 600 samples: within 10 %.
    assert np.std(walks) == pytest.approx(0.01 * np.sqrt(10.0), rel=0.10)


def test_imu_rate_holds_samples_between_updates():
    s = Sensors(SensorConfig(gyro_noise_std=0.01, imu_rate_hz=125.0), np.random.default_rng(0), 0.004)
    vals = [s.measure(k * 0.004, np.zeros(3), np.zeros(3), np.array([1.0, 0, 0, 0]),
                      np.zeros(3)).omega_frd_rad_s[0] for k in range(8)]
    assert vals[0] == vals[1] and vals[2] == vals[3] and vals[0] != vals[2]


def test_same_seed_same_run_other_seed_other_run():
    noisy = {"gyro_noise_std": 0.01, "position_noise_std": 0.002}
    a = fly(sensors=noisy)
    b = fly(sensors=noisy)
    c = fly(sensors=noisy, seed=8)
    np.testing.assert_array_equal(a.timeseries, b.timeseries)
    assert not np.array_equal(a.timeseries, c.timeseries)


def test_takes_off_from_the_ground():
    result = fly(initial={"on_ground": True}, duration_s=8)
    assert result.status == "ok"
    z = result.column("p_d_m")
    assert z[0] == 0.0 and abs(z[-1] + 2.0) < 0.01


def test_losing_all_thrust_is_a_crash():
    events = [{"t": 1.0, "motor": {"index": i, "efficiency": 0.0}} for i in range(4)]
    result = fly(events=events)
    assert result.status == "crashed"
    # Free fall from 2 m reaches the ground in sqrt(2 h / g) = 0.64 s.
    assert result.sim_time_s == pytest.approx(1.0 + np.sqrt(2 * 2.0 / GRAVITY_M_S2), abs=0.02)


def test_a_fly_away_is_diverged_on_the_vehicles_own_scale():
    """A 30 g quad whose fixed law believes it twice as heavy climbs away: its saturated
    position error (1 m) asks for less than the extra weight it thinks it carries. Far from
    the 50 m bound, it is farther than ten arm lengths from a hover point for more than
    FAR_SUSTAINED_S: diverged, not ok."""
    hover = {"airframe": "crazyflie", "trajectory": {"type": "hover", "position": [0, 0, -1]},
             "duration_s": 20}
    right = fly(**hover, controller={"type": "geometric"})
    heavy = fly(**hover, controller={"type": "geometric", "belief": {"mass": 0.06}})
    assert right.status == "ok" and right.sim_time_s == pytest.approx(20.0)
    assert heavy.status == "diverged"
    error = np.linalg.norm(heavy.timeseries[:, 1:4] - heavy.timeseries[:, 4:7], axis=1)
    far = error > FAR_ARM_LENGTHS * 0.046
    assert far[-1] and error.max() < 50.0  # ended for being lost, not by the absolute bound
    # ...and only after it had been lost for the sustained time (rows are 4 ms apart).
    since = np.argmin(far[::-1])  # the trailing run of rows beyond the bound
    assert since * 0.004 == pytest.approx(FAR_SUSTAINED_S, abs=0.01)


def test_one_weak_motor_is_flown_through_with_an_offset():
    result = fly(events=[{"t": 1.0, "motor": {"index": 2, "efficiency": 0.8}}], duration_s=6)
    assert result.status == "ok"
    # A fixed-parameter PD law keeps a steady offset: the thrust lost is 20 % of one rotor's,
    # 5 % of the weight, so about 0.05 m g / k_z = 6.7 cm in z, plus the attitude offset
    # that balances the moment the belief's mixer does not know about.
    z_offset = result.column("p_d_m")[-1] - result.column("p_ref_d_m")[-1]
    assert 0.05 < z_offset < 0.10
    assert result.tracking["final_error_m"] < 0.15


def test_a_rotor_event_numbers_rotors_from_one_and_ramps():
    """``rotor: {index: I}`` is PX4's 1-based numbering of ``motor: {index: I - 1}`` (the same
    flight, bit for bit); ``ramp_s`` moves the effectiveness linearly, advanced once a control
    interval; the result's truth says where each rotor ended."""
    at_once = fly(events=[{"t": 1.0, "motor": {"index": 2, "efficiency": 0.8}}])
    numbered = fly(events=[{"t": 1.0, "rotor": {"index": 3, "effectiveness": 0.8}}])
    np.testing.assert_array_equal(at_once.timeseries, numbered.timeseries)
    assert numbered.to_json()["truth"]["rotor_effectiveness"] == [1.0, 1.0, 0.8, 1.0]
    for bad in (0, 5):
        with pytest.raises(ConfigError, match=r"events\[0\]\.rotor\.index: expected an integer "
                                              r"in \[1, 4\]"):
            fly(events=[{"t": 1.0, "rotor": {"index": bad, "effectiveness": 0.8}}])

    from companion.airframes import load_airframe
    from sitl_plant.physics.events import Event, apply_event
    from sitl_plant.physics.plant import Plant

    plant = Plant(load_airframe("seed000-quad"))
    plant.reset([0, 0, -2], np.zeros(3), [1, 0, 0, 0], np.zeros(3))
    apply_event(plant, Event(0.0, "motor", motor_index=1, motor_efficiency=0.5, ramp_s=1.0))
    hover = np.full(4, plant.airframe.hover_command)
    halfway = round(0.5 / (4 * plant.dt_s))  # control intervals of four physics steps
    for _ in range(halfway):
        plant.step(hover, 4)
    np.testing.assert_allclose(plant.efficiency, [1.0, 0.75, 1.0, 1.0], rtol=1e-12)
    for _ in range(2 * halfway):
        plant.step(hover, 4)
    np.testing.assert_array_equal(plant.efficiency, [1.0, 0.5, 1.0, 1.0])  # and held there


def test_wind_force_event_pushes_the_vehicle_downwind():
    result = fly(events=[{"t": 1.0, "wind": {"force_n": [2.0, 0.0, 0.0]}}], duration_s=6)
    north = result.column("p_n_m")
    # A PD position loop settles at F / k_x = 2 / 9.31 m downwind.
    assert north[-1] == pytest.approx(2.0 / 9.31, rel=0.02)


def test_payload_drops_the_fixed_parameter_vehicle():
    result = fly(events=[{"t": 1.0, "payload": {"mass": 0.3}}], duration_s=8)
    z_error = result.column("p_d_m")[-1] - result.column("p_ref_d_m")[-1]
    assert z_error == pytest.approx(0.3 * GRAVITY_M_S2 / 8.53, rel=0.01)
    assert result.truth_mass_kg == pytest.approx(1.46)


def test_control_delay_still_flies_and_changes_the_response():
    on_time = fly(trajectory={"type": "circle", "center": [0, 0, -2], "radius": 1,
                              "period_s": 4}, duration_s=8)
    late = fly(trajectory={"type": "circle", "center": [0, 0, -2], "radius": 1, "period_s": 4},
               duration_s=8, control_delay_s=0.010)
    assert late.status == "ok"
    assert late.tracking["rmse_m"] > on_time.tracking["rmse_m"]


def test_turbulence_disturbs_but_does_not_break_hover():
    calm = fly(airframe="generic-quad-x")
    gusty = fly(airframe="generic-quad-x", wind={"velocity_m_s": [3, 0, 0], "turbulence": "light"})
    assert gusty.status == "ok"
    assert gusty.tracking["rmse_m"] > 10 * calm.tracking["rmse_m"]


@pytest.mark.parametrize("airframe", [
    {"base": "generic-quad-x", "geometry": "hexa_x"},
    {"base": "seed000-quad", "motor": {"model": "dc"}},
    "seed003-quad",
    {"base": "generic-quad-x", "geometry": "quad_plus"},
])
def test_every_rotor_layout_and_motor_model_flies_a_circle(airframe):
    result = fly(airframe=airframe, trajectory={"type": "circle", "center": [0, 0, -2],
                                                "radius": 1, "period_s": 6}, duration_s=10)
    assert result.status == "ok"
    assert result.tracking["rmse_m"] < 0.02


# The shipped hexarotor (PX4 SITL's Typhoon H480), ICL told its airframe, the waypoint loop with
# yaw motion and the examples' noise: measured 1.8 cm RMSE from 25 s and the mass 1.1 % light
# (its rotors spin down at twice their spin-up lag, which the belief's symmetric lag does not
# know: the same bias as the 25 kg quad's on the actuator campaign). The bounds are the
# project's targets: a few cm of tracking, the mass within 2 %.
HEXA_RMSE_M = 0.03
HEXA_MASS_REL = 0.02


def test_the_shipped_hexarotor_flies_a_waypoint_loop_and_learns_its_mass():
    loop = {"type": "waypoints", "segment_s": 4.0, "repeat": 3, "yaw_amplitude_deg": 30,
            "yaw_period_s": 6.0,
            "points": [[0, 0, -3], [3, -3, -3], [0, 3, -3], [-3, -3, -3], [0, 0, -3]]}
    result = fly(airframe="typhoon-h480", controller={"type": "icl"}, trajectory=loop,
                 duration_s=48.0, sensors={"gyro_noise_std": 0.005, "position_noise_std": 0.005,
                                           "velocity_noise_std": 0.01})
    assert result.status == "ok" and len(result.to_json()["truth"]["rotor_effectiveness"]) == 6
    late = result.column("t_s") >= 25.0
    error = np.linalg.norm(result.timeseries[late, 1:4] - result.timeseries[late, 4:7], axis=1)
    assert np.sqrt(np.mean(error ** 2)) <= HEXA_RMSE_M
    assert abs(result.estimates["mass"] / 2.65 - 1.0) <= HEXA_MASS_REL
