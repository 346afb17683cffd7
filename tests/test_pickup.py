"""Payload pickups: the force observer that holds the vehicle while the mass estimate catches
up, the vehicle-relative scenario keys the pickup campaign uses, and the 1.30 kg case of
issue "Estimates and control you can trust for a whole flight"."""

from __future__ import annotations

import logging
import math
from pathlib import Path

import numpy as np
import pytest

from companion.config import ConfigError
from companion.control.icl_step import (MASS_FALLBACK_OF_WEIGHT, TRUSTED_GRADIENT_FRACTION,
                                        mass_fallback)
from companion.estimation.force_observer import (consistent_share, lag_lead, observe_force,
                                                 transient_force)
from sitl_plant.campaign.spec import load_campaign
from sitl_plant.harness.runner import run
from sitl_plant.harness.scenario import scenario_from_mapping

PICKUP_CAMPAIGN = Path(__file__).resolve().parent.parent / "examples" / "campaign-pickup.yaml"


def pickup_loop(repeat: int = 2) -> dict:
    """The pickup campaign's waypoint loop (in arm lengths), flown ``repeat`` times."""
    return {**load_campaign(PICKUP_CAMPAIGN).scenario["trajectory"], "repeat": repeat}


G = 9.81
E3 = np.array([0.0, 0.0, 1.0])


def test_observer_residual_is_the_missing_weight():
    """The model ``m̂ v̇ = m̂ g e3 − f b3 + d``: hovering (v̇ = 0) on thrust f = 1.5 g with
    m̂ = 1.2 leaves d = f − m̂ g = 0.3 g along e3 (down: a weight the model misses)."""
    d = np.zeros(3)
    v = np.zeros(3)
    for _ in range(2000):
        d = observe_force(d, 4.0, 0.004, 1.2, G, v, v, E3, E3, 1.5 * G)
    assert d == pytest.approx([0.0, 0.0, 0.3 * G], abs=1e-6)


def test_a_step_of_the_mass_estimate_does_not_move_the_observed_force():
    """The observer works on increments: m̂ jumping (a detected change) at 0.5 m/s changes
    the residual of the next interval by what the new m̂ explains, and leaves d̂ where the
    data put it (a momentum form ``L (m̂ v − p̂)`` would jump by ``L Δm̂ v``)."""
    d0 = np.array([0.0, 0.0, 3.0])
    v = np.array([0.5, 0.0, 0.0])
    d = observe_force(d0, 4.0, 0.004, 1.9, G, v, v, E3, E3, 1.9 * G + 3.0)
    assert d == pytest.approx(d0, abs=1e-9)


def test_observer_ignores_a_non_finite_interval():
    d0 = np.array([0.0, 0.0, 1.0])
    nan = np.full(3, np.nan)
    assert observe_force(d0, 4.0, 0.004, 1.0, G, nan, np.zeros(3), E3, E3, G) == pytest.approx(d0)


def test_a_value_asked_with_its_lead_comes_out_of_a_first_order_lag_at_once():
    tau, dt, steps = 0.072, 0.004, 5
    keep = math.exp(-dt / tau)  # the rotors: y <- keep y + (1 - keep) u
    led = plain = 0.0
    for k in range(steps):
        value, previous = 1.0, (0.0 if k == 0 else 1.0)  # a step asked at k = 0
        led = keep * led + (1 - keep) * (value + lag_lead(value, previous, tau, dt))
        plain = keep * plain + (1 - keep) * value
    assert led == pytest.approx(1.0, abs=0.05)  # there within a step (dt/2τ of first order)
    assert plain < 0.3  # without: 1 - e^(-steps dt / τ)


def test_transient_force_dead_zone_and_bound():
    zero = np.zeros(3)
    assert transient_force(np.array([0.0, 0.0, 0.2]), zero, 0.3, 10.0) == pytest.approx(zero)
    # Beyond the dead zone it is shrunk along its direction by the dead zone's width.
    out = transient_force(np.array([0.0, 3.0, 4.0]), zero, 1.0, 10.0)
    assert out == pytest.approx(np.array([0.0, 3.0, 4.0]) * 4.0 / 5.0)
    # What the disturbance fit already compensates is not added again.
    assert transient_force(np.array([0.0, 0.0, 2.0]), np.array([0.0, 0.0, 2.0]), 0.1,
                           10.0) == pytest.approx(zero)
    # Bounded.
    assert np.linalg.norm(transient_force(np.array([100.0, 0.0, 0.0]), zero, 1.0, 5.0)) \
        == pytest.approx(5.0)


def test_a_step_is_compensated_whole_and_an_oscillation_about_zero_is_not():
    rate, dt = 4.5, 0.004  # typhoon-h480's: its moment observer's 45/s over 10
    zero = np.zeros(3)
    # A step from rest keeps its sign: all of it from the first sample on.
    signed, magnitude = zero, zero
    for _ in range(50):
        share, signed, magnitude = consistent_share(np.array([0.3, -0.2, 0.0]), signed,
                                                    magnitude, rate, dt)
        assert share == pytest.approx([0.3, -0.2, 0.0])
    # A swing at the attitude loop's crossover (29 rad/s) about zero: after a second, at
    # most the low-pass's gain at that frequency over the mean of |sin| (rate/ω / (2/π)).
    signed, magnitude = zero, zero
    worst = 0.0
    for i in range(1000):
        value = np.array([math.sin(29.0 * i * dt), 0.0, 0.0])
        share, signed, magnitude = consistent_share(value, signed, magnitude, rate, dt)
        if i * dt >= 1.0:
            worst = max(worst, abs(share[0]))
    assert worst < (rate / 29.0) / (2.0 / math.pi)
    # A gap (dt 0) holds the means.
    held = consistent_share(np.array([1.0, 0.0, 0.0]), signed, magnitude, rate, 0.0)
    assert held[1] == pytest.approx(signed) and held[2] == pytest.approx(magnitude)


def _pickup_doc(controller: dict) -> dict:
    """Issue 25's case: a 1.30 kg quad taking +0.62 kg at (-2.5, 3.5, 2.0) cm at 30 s on
    the waypoint loop (thrust-to-weight 1.3 after it), the examples' noise."""
    return {"airframe": {"base": "seed000-quad", "mass": 1.30}, "controller": controller,
            "trajectory": {"type": "waypoints", "segment_s": 2.5, "repeat": 8,
                           "yaw_amplitude_deg": 30, "yaw_period_s": 4.0,
                           "points": [[0, 0, -1.5], [0.6, -0.6, -1.5], [0, 0.6, -1.5],
                                      [-0.6, -0.6, -1.5], [0, 0, -1.5]]},
            "sensors": {"gyro_noise_std": 0.005, "accel_noise_std": 0.05},
            "events": [{"t": 30.0, "payload": {"mass": 0.62, "offset": [-0.025, 0.035, 0.02]}}],
            "duration_s": 50, "seed": 7}


def _fly(controller: dict, must_fly: bool = True) -> tuple[float, float]:
    """The largest sag below the reference in the 10 s after the pickup, and the tracking
    RMSE 10-20 s after it (m). ``must_fly`` false: a flight that ends on the ground gives its
    sag until then (and no RMSE)."""
    logging.disable(logging.WARNING)
    try:
        result = run(scenario_from_mapping(_pickup_doc(controller), "pickup"))
    finally:
        logging.disable(logging.NOTSET)
    assert result.status == "ok" or (not must_fly and result.status == "crashed")
    t = result.column("t_s")
    error = result.timeseries[:, 1:4] - result.timeseries[:, 4:7]
    sag = float(error[(t >= 30.0) & (t < 40.0), 2].max())
    late = (t >= 40.0) & (t < 50.0)
    if not np.any(late):
        return sag, math.nan
    return sag, float(np.sqrt(np.mean(np.sum(error[late] ** 2, axis=1))))


# The target: no sag below 30 cm (at 1.5 m altitude), and afterwards tracking at least as
# good as MRAC's on the same flight.
SAG_MAX_M = 0.30


def test_icl_holds_a_heavy_pickup_within_30_cm_and_tracks_like_mrac():
    sag, rmse = _fly({"type": "icl"})
    # Without the observer the vehicle sinks to within centimetres of the ground (1.5 m
    # down): 1.28 m at 33 s, then it touches or crashes depending on the estimator's details.
    sag_off, _ = _fly({"type": "icl", "adaptation": {"force_observer": False}}, must_fly=False)
    _, rmse_mrac = _fly({"type": "mrac"})
    assert sag < SAG_MAX_M
    assert sag_off > 2.0 * sag  # the observer is what holds it
    assert rmse <= rmse_mrac


def test_relative_payload_and_lengths_in_arms():
    doc = {"airframe": "crazyflie", "controller": {"type": "icl"}, "lengths_in_arms": True,
           "trajectory": {"type": "waypoints", "segment_s": 2.0,
                          "points": [[0, 0, -9], [4, 0, -9]]},
           "events": [{"t": 1.0, "payload": {"mass_fraction": 0.5, "offset": [0.1, 0, 0]}}],
           "duration_s": 3}
    logging.disable(logging.WARNING)
    try:
        sc = scenario_from_mapping(doc, "relative")
    finally:
        logging.disable(logging.NOTSET)
    arm = sc.airframe.arm_length_m
    assert sc.trajectory.start().p_ned_m == pytest.approx([0.0, 0.0, -9.0 * arm])
    assert sc.events[0].payload_mass_kg == pytest.approx(0.5 * sc.airframe.mass_kg)
    assert sc.events[0].payload_offset_frd_m == pytest.approx([0.1 * arm, 0.0, 0.0])


def test_payload_mass_and_fraction_together_is_a_config_error():
    doc = {"airframe": "seed000-quad", "controller": {"type": "icl"},
           "trajectory": {"type": "hover", "position": [0, 0, -1.5]},
           "events": [{"t": 1.0, "payload": {"mass": 0.2, "mass_fraction": 0.5}}],
           "duration_s": 3}
    with pytest.raises(ConfigError, match=r"events\[0\]\.payload.*mass_fraction"):
        scenario_from_mapping(doc, "both")


def _crazyflie_pickup(adaptation: dict) -> float:
    """Run 180 of the pickup campaign: the 30 g Crazyflie (72 ms rotors) 9 arm lengths
    (0.41 m) up on the waypoint loop takes +29 % of its mass 8 % of an arm off-centre at
    8.2 s. Its deepest sink below the reference after the pickup, in arm lengths (9 is the
    ground)."""
    doc = {"airframe": "crazyflie", "controller": {"type": "icl", "adaptation": adaptation},
           "lengths_in_arms": True,
           "trajectory": pickup_loop(),
           "sensors": {"gyro_noise_std": 0.005},
           "events": [{"t": 8.194828328716323,
                       "payload": {"mass_fraction": 0.2923012684276387,
                                   "offset": [0.03348364744003256, -0.07889201002061054,
                                              0.049470783372137464]}}],
           "duration_s": 14, "seed": 1395488307}
    logging.disable(logging.WARNING)
    try:
        result = run(scenario_from_mapping(doc, "crazyflie pickup"))
    finally:
        logging.disable(logging.NOTSET)
    t = result.column("t_s")
    sink = result.timeseries[:, 3] - result.timeseries[:, 6]  # NED down: below the reference
    return float(sink[t >= 8.1].max()) / 0.046


def test_a_crazyflie_pickup_stays_off_the_ground():
    """The force observer capped at the rotors' bandwidth and the moment observer at 3x the
    attitude loop (bound 120 degrees of k_R) hold it 1.4 arm lengths above the ground
    (measured; with the observers of the previous release this run diverged); without the
    force observer it sinks onto the ground."""
    held = _crazyflie_pickup({})
    dropped = _crazyflie_pickup({"force_observer": False})
    assert held < 8.0  # at least an arm length (4.6 cm) of the 0.41 m to spare
    assert dropped > 8.9  # on the ground


# The pickup campaign's run 95: the Crazyflie takes +53 % of its mass 7 % of an arm behind
# its centre and 6 % below at 12.3 s. It struck the ground 0.7 s later, tilted 20 degrees,
# while the attitude and vertical loops waited on its rotors; with the moment observer's
# compensation led through the rotors' lag (companion.estimation.force_observer) and the
# vertical loop at the seed's frequency (companion.control.geometric) it stays up.
NANO_PICKUP_T_S = 12.26
NANO_PICKUP_MIN_HEIGHT_ARMS = 3.0  # of its 9 (a third): measured 3.7, 0 before


def test_a_heavy_off_centre_crazyflie_pickup_stays_off_the_ground():
    doc = {"airframe": "crazyflie", "controller": {"type": "icl"}, "lengths_in_arms": True,
           "trajectory": pickup_loop(3), "sensors": {"gyro_noise_std": 0.005},
           "events": [{"t": NANO_PICKUP_T_S,
                       "payload": {"mass_fraction": 0.532, "offset": [-0.0696, 0.002, 0.0624]}}],
           "duration_s": 30}
    logging.disable(logging.WARNING)
    try:
        sc = scenario_from_mapping(doc, "crazyflie heavy pickup")
        result = run(sc)
    finally:
        logging.disable(logging.NOTSET)
    assert result.status == "ok"
    t = result.column("t_s")
    height_arms = -result.column("p_d_m")[t >= NANO_PICKUP_T_S] / sc.airframe.arm_length_m
    mass_error = abs(result.column("est_mass_kg")[-1] / result.column("truth_mass_kg")[-1] - 1)
    print(f"crazyflie +53 % pickup: lowest {height_arms.min():.1f} of 9 arm lengths, "
          f"mass {mass_error * 100:.2f} % at {t[-1]:.0f} s")
    assert height_arms.min() > NANO_PICKUP_MIN_HEIGHT_ARMS
    assert mass_error < 0.02  # the campaign's target, 15 s after the pickup


def test_a_trusted_mass_falls_back_to_its_gradient_while_the_observer_holds_a_pickup():
    """mass_fallback: the ICL term off and the gradient at full gain only while the force
    observer compensates more than MASS_FALLBACK_OF_WEIGHT of the weight for a trusted stack
    (gradient below TRUSTED_GRADIENT_FRACTION of its gain)."""
    weight, gamma_full = 10.0, 0.2
    big = np.array([0.0, 0.0, 1.5 * MASS_FALLBACK_OF_WEIGHT * weight])
    small = 0.5 * big
    trusted, untrusted = 0.1 * TRUSTED_GRADIENT_FRACTION * gamma_full, gamma_full
    assert mass_fallback(big, weight, 3.0, trusted, gamma_full) == (0.0, gamma_full)
    assert mass_fallback(small, weight, 3.0, trusted, gamma_full) == (3.0, trusted)
    assert mass_fallback(big, weight, 3.0, untrusted, gamma_full) == (3.0, untrusted)
