"""Seeds 002 and 004 reproduced in simulation: the targets of the seeds' reported results and of
seed-notes' proposed tests, measured by the same code as tools/reproduce/seed002.py and
seed004.py (docs/results/seed002.md, seed004.md)."""

from __future__ import annotations

import numpy as np
import pytest

from robot_arm.sim import seed002, seed004

# Seed 002's reported experiment (sec. 5.2) and seed-notes' pass criteria.
MAX_ERROR_RAD = (0.01, 0.015)  # max |e1| after 2 s, joints 1 and 2
VELOCITY_ERROR_RAD_S = 0.2  # |x2_hat - x2| after 1 s, both links
ESTIMATE_REL = 0.05  # p_hat within 5 % of the truth at 16 s
P1_BIAS_WITH_FRICTION = 0.10  # "a bias of up to 10 %, as in the paper"
PBC_RATIO = 2.0  # "errors of the same order (within 2x)"
# Seed 004 (seed-notes T4a-T4d).
ENERGY_DRIFT = 1e-6
SKEW = 1e-12
PV_REL = 0.02
OFFSET_REL = 0.01
CENTRALIZED_RAD = 1e-6
FL_DEVIATION_RAD = 1e-6  # against expm((A + BK) t) E(0), from an initial error of 0.05 rad
MRAC_FINAL_REL = 0.01  # the last second's error under 1 % of the peak: going to zero
MRAC_GAIN_CHANGE = 1e-3  # the gains' norm changes by < 0.1 % over the last 4 s: bounded, settled


@pytest.fixture(scope="module")
def seed002_figures():
    return seed002.reproduce()[0]


def test_seed002_noise_free_meets_the_reported_bounds(seed002_figures):
    f = seed002_figures["noise_free"]
    assert np.all(np.array(f["max_error_rad"]) < MAX_ERROR_RAD), f["max_error_rad"]
    assert max(f["velocity_error_rad_s"]) < VELOCITY_ERROR_RAD_S, f["velocity_error_rad_s"]
    for name, rel in f["estimate_rel_error"].items():
        assert np.abs(rel).max() < ESTIMATE_REL, (name, f["estimates"][name])
    assert f["sets_disagree_rel"] < ESTIMATE_REL


def test_seed002_with_quantization_and_friction(seed002_figures):
    f = seed002_figures["quantized_friction"]
    assert np.all(np.array(f["max_error_rad"]) < MAX_ERROR_RAD), f["max_error_rad"]
    assert max(f["velocity_error_rad_s"]) < VELOCITY_ERROR_RAD_S, f["velocity_error_rad_s"]
    assert 0 < f["p1_bias_rel"] < P1_BIAS_WITH_FRICTION  # friction biases p1 upward
    for rel in f["estimate_rel_error"].values():
        assert np.abs(rel[1:]).max() < ESTIMATE_REL


def test_seed002_pbc_comparison_is_of_the_same_order(seed002_figures):
    """Once the estimates have converged, against the PBC of equal bandwidth at 4 ms."""
    f = seed002_figures["noise_free"]
    ratio = np.array(f["converged_max_error_rad"]) / f["pbc_converged_max_error_rad"]["4ms"]
    assert np.all(ratio < PBC_RATIO) and np.all(ratio > 1 / PBC_RATIO), ratio
    two, four = (np.array(f["pbc_max_error_rad"][k]) for k in ("2ms", "4ms"))
    assert np.all(two < four)  # the faster loop tracks better


def test_seed004_model_checks():
    assert seed004.energy_drift() < ENERGY_DRIFT
    assert seed004.skew_symmetry() < SKEW


def test_seed004_pv_servo_matches_its_formulas():
    pv = seed004.pv_checks()
    assert pv["omega0_rel_error"] < PV_REL and pv["damping_rel_error"] < PV_REL, pv["cases"]
    grav = seed004.gravity_offset()
    assert grav["rel_error"] < OFFSET_REL, grav
    assert abs(grav["compensated"]) < OFFSET_REL * abs(grav["formula"])
    assert seed004.ramp_error()["rel_error"] < OFFSET_REL


def test_seed004_centralized_nominal_control_is_exact_and_local_is_not():
    errors = seed004.nominal_tracking()
    assert max(errors["centralized"]) < CENTRALIZED_RAD, errors
    assert max(errors["local"][:2]) > 100 * CENTRALIZED_RAD  # cross-coupling left uncompensated


def test_seed004_feedback_linearization_decays_as_its_eigenvalues():
    fl = seed004.feedback_linearization()
    assert fl["max_deviation_rad"] < FL_DEVIATION_RAD, fl
    assert fl["eigenvalues"] == [-10.0]


def test_seed004_mrac_error_goes_to_zero_with_bounded_gains():
    m = seed004.mrac()
    assert m["final_error_rad"] < MRAC_FINAL_REL * m["peak_error_rad"], m["final_error_rad"]
    assert m["gain_norm_change_rel_last_4s"] < MRAC_GAIN_CHANGE
    assert np.isfinite(m["gain_norm_max"])
