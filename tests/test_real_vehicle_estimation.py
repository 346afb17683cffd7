"""Estimation on physics the seed's model leaves out, in the harness: an off-centre payload,
a vehicle that reports no motor outputs.

The payload case is tools/reproduce/payload.py's (docs/results/payload.md): +50 % mass at
(0.03, -0.02, 0.03) m FRD at t = 30 s, the examples' IMU noise, a waypoint loop with yaw.
"""

from __future__ import annotations

import numpy as np
import pytest

from sitl_plant.harness.metrics import stretch
from sitl_plant.harness.runner import run
from sitl_plant.harness.scenario import scenario_from_mapping
from tools.reproduce.payload import PAYLOAD_T_S, payload_scenario

# Issue 11's targets for 10-20 s after the payload.
RMSE_M = 0.02
MASS_REL = 0.01
MASS_REL_10_S = 0.02
INERTIA_REL = 0.10
COM_M = 0.005


@pytest.fixture(scope="module")
def extended():
    return run(scenario_from_mapping(payload_scenario({"type": "icl"}), "payload:icl"))


def test_icl_tracks_and_learns_an_off_centre_payload(extended):
    assert extended.status == "ok"
    s = stretch(extended, PAYLOAD_T_S + 10, PAYLOAD_T_S + 20)
    at10 = stretch(extended, PAYLOAD_T_S + 10, PAYLOAD_T_S + 10.01)
    assert s.rmse_m <= RMSE_M
    assert s.mass_rel <= MASS_REL and at10.mass_rel <= MASS_REL_10_S
    assert np.all(s.inertia_rel <= INERTIA_REL)
    assert np.all(s.com_m <= COM_M)
    print(f"off-centre payload, 10-20 s after: {s.row()}")


def test_the_published_law_is_what_leaves_the_offset():
    """The same case with ``adaptation.model: seed``: the steady offset the extension removes
    (measured 18.9 cm RMSE, inertia 68-70 % off on x and y)."""
    seed = run(scenario_from_mapping(payload_scenario(
        {"type": "icl", "adaptation": {"model": "seed"}}), "payload:seed"))
    s = stretch(seed, PAYLOAD_T_S + 10, PAYLOAD_T_S + 20)
    assert s.rmse_m > 5 * RMSE_M and s.com_m is None


NO_OUTPUTS_LAG_S = 0.02  # issue 11: 20 ms motors, no outputs reported
NO_OUTPUTS_INERTIA_REL = 0.10  # issue 11 (measured 3.0 % with the examples' noise)


def test_inertia_is_learnt_without_reported_motor_outputs():
    """The state carries no motor outputs: the regressions take the commanded wrench through
    the belief's mixer and its 20 ms motor lag (without the lag model J_xx was 36 % high at
    5 ms)."""
    doc = payload_scenario({"type": "icl", "belief": {"mass": 0.812,
                                                      "inertia": [0.0195, 0.0091, 0.012]}},
                           sensors={"gyro_noise_std": 0.005, "accel_noise_std": 0.05,
                                    "motor_outputs": False}, duration_s=60.0)
    doc["events"] = []
    doc["airframe"] = {"base": "seed000-quad", "motor": {"time_constant": NO_OUTPUTS_LAG_S}}
    result = run(scenario_from_mapping(doc, "no-outputs"))
    assert result.status == "ok"
    s = stretch(result, 40.0, 60.0)
    assert np.all(s.inertia_rel <= NO_OUTPUTS_INERTIA_REL)
    print(f"no motor outputs, 20 ms lag, 40-60 s: {s.row()}")


# Issue 11's scale targets (belief 30 % light, inertia +50/-30/-50 %, waypoint loop with yaw).
SCALE_MASS_REL, SCALE_INERTIA_REL = 0.01, 0.05  # noise-free
SCALE_MASS_REL_NOISY, SCALE_INERTIA_REL_NOISY = 0.02, 0.10  # the examples' IMU noise


@pytest.mark.parametrize("airframe, lag_s", [("crazyflie", 0.015), ("crazyflie", 0.072),
                                             ("heavy-quad-25kg", 0.08)])
@pytest.mark.parametrize("noisy", [False, True], ids=["noise-free", "noisy"])
def test_one_configuration_learns_a_30_g_and_a_25_kg_vehicle(airframe, lag_s, noisy):
    """Default gains, windows and bounds, all relative to the belief: the same (empty)
    controller configuration on both ends of the range. The loop flies 3 m up: a 25 kg
    vehicle told it weighs 30 % less sinks before it learns."""
    from companion.airframes import load_airframe

    # The ideal rotor (the crazyflie's published aerodynamics off): size alone is tested here,
    # the aerodynamics in test_icl_with_rotor_aerodynamics.
    spec = {"base": airframe, "motor": {"time_constant": lag_s},
            "aerodynamics": {"rotor_drag": 0.0, "inflow": 0.0}}
    truth = load_airframe(spec)
    j = truth.inertia_diagonal
    belief = {"mass": 0.7 * truth.mass_kg, "inertia": [1.5 * j[0], 0.7 * j[1], 0.5 * j[2]]}
    sensors = {"gyro_noise_std": 0.005, "accel_noise_std": 0.05} if noisy else {}
    doc = payload_scenario({"type": "icl", "belief": belief}, sensors=sensors, duration_s=60.0,
                           altitude_m=3.0)
    doc["events"] = []
    doc["airframe"] = spec
    result = run(scenario_from_mapping(doc, f"scale:{airframe}"))
    assert result.status == "ok"
    s = stretch(result, 40.0, 60.0)
    mass_tol, inertia_tol = ((SCALE_MASS_REL_NOISY, SCALE_INERTIA_REL_NOISY) if noisy
                             else (SCALE_MASS_REL, SCALE_INERTIA_REL))
    assert s.mass_rel <= mass_tol and np.all(s.inertia_rel <= inertia_tol)
    print(f"{airframe}, {lag_s * 1e3:.0f} ms motors, {'noisy' if noisy else 'noise-free'}, "
          f"40-60 s: {s.row()}")


# Issue 11's aerodynamics targets, 40-60 s of a figure-eight at up to 1.6 m/s with yaw motion.
AERO_MASS_REL, AERO_INERTIA_REL, AERO_RMSE_M = 0.01, 0.10, 0.015


# The aerodynamics targets were set on the Crazyflie with 15 ms motors; the shipped file's
# 72 ms (RotorPy's) slows the loops for the lag, and on this 1.6 m/s figure-eight tracks at
# 4.3 cm with the disturbance term. These tests are about the aerodynamics: they keep 15 ms.
FAST_CRAZYFLIE = {"base": "crazyflie", "motor": {"time_constant": 0.015}}


def _aero_run(adaptation: dict):
    from companion.airframes import load_airframe

    truth = load_airframe(FAST_CRAZYFLIE)  # published rotor drag and inflow on
    j = truth.inertia_diagonal
    belief = {"mass": 0.7 * truth.mass_kg, "inertia": [1.5 * j[0], 0.7 * j[1], 0.5 * j[2]],
              "aerodynamics": {"rotor_drag": 0.0, "inflow": 0.0}}  # the controller's ideal rotor
    doc = {"airframe": FAST_CRAZYFLIE,
           "controller": {"type": "icl", "belief": belief, "adaptation": adaptation},
           "trajectory": {"type": "figure8", "center": [0, 0, -2], "size": [2.0, 1.0],
                          "period_s": 5.5, "yaw_amplitude_deg": 30, "yaw_period_s": 4},
           "sensors": {"gyro_noise_std": 0.005, "accel_noise_std": 0.05},
           "duration_s": 60.0, "seed": 7}
    result = run(scenario_from_mapping(doc, "aero"))
    assert result.status == "ok"
    speed = np.linalg.norm(np.stack([result.column(f"v_ref_{a}_m_s") for a in "ned"], axis=1),
                           axis=1)
    assert speed.max() >= 1.5  # the issue: a peak speed of at least 1.5 m/s
    return stretch(result, 40.0, 60.0)


def test_icl_with_rotor_aerodynamics():
    """Rotor drag and inflow the controller does not model: the drag/wind term of the mass
    regression carries the tracking (measured 1.24 cm; 4.00 cm without it) and keeps the mass
    unbiased (0.6 %; 1.3 % without)."""
    with_term = _aero_run({})
    without = _aero_run({"disturbance": False})
    assert with_term.rmse_m <= AERO_RMSE_M and with_term.mass_rel <= AERO_MASS_REL
    assert np.all(with_term.inertia_rel <= AERO_INERTIA_REL)
    assert without.rmse_m > 2 * with_term.rmse_m  # the term is what does it
    print(f"aerodynamics, 40-60 s: with the disturbance term {with_term.row()}, "
          f"without {without.row()}")


OUTLIER_INERTIA_REL = 0.10  # issue 11's inertia target, held through brief unmodelled events


def test_outlier_windows_are_kept_out_of_the_inertia():
    """Three 0.1 s half-thrust glitches of one rotor (tools/reproduce/outliers.py) before the
    payload: with the rule the inertia stays within target over 20-30 s (measured 2.0 %);
    without it the glitch windows, which look exciting, enter the stack (measured 306 %)."""
    from tools.reproduce.outliers import glitch_scenario

    errors = {}
    for reject in (True, False):
        result = run(scenario_from_mapping(glitch_scenario("motor", reject, duration_s=30.0),
                                           f"glitches:{reject}"))
        assert result.status == "ok"
        errors[reject] = np.max(stretch(result, 20.0, 30.0).inertia_rel)
    assert errors[True] <= OUTLIER_INERTIA_REL
    assert errors[False] > OUTLIER_INERTIA_REL
