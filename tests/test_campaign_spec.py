"""Campaign files (sitl_plant/campaign/spec.py): sampling reproducible run by run and
distributed as asked, grids multiplied, bad files and bad sampled values rejected in one
line naming the run and the key."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from companion.config import ConfigError
from sitl_plant.campaign.spec import campaign_from_mapping, sample, validated

ROOT = Path(__file__).resolve().parents[1]
# Each statistical check fails a correct sampler with probability ALPHA for a given seed;
# the seeds are fixed, so a pass is a pass for good, and a wrong distribution (a shifted
# mean, a wrong spread, a biased choice) fails by a wide margin at N runs.
ALPHA = 1e-3
N = 3000


def spec(vary, runs=12, seed=1, scenario="examples/figure8.yaml"):
    return campaign_from_mapping({"scenario": scenario, "runs": runs, "seed": seed,
                                  "vary": vary}, "campaign", ROOT)


def test_runs_are_reproducible_and_independent_of_the_campaign_size():
    vary = {"airframe.mass": {"uniform": [1.0, 1.6]},
            "events.0.payload.mass": {"grid": [0.1, 0.2, 0.3]}}
    a, b = sample(spec(vary, runs=12)), sample(spec(vary, runs=12))
    assert [(r.seed, r.values) for r in a] == [(r.seed, r.values) for r in b]
    longer = sample(spec(vary, runs=24))
    assert [(r.seed, r.values) for r in longer[:12]] == [(r.seed, r.values) for r in a]
    other = sample(spec(vary, runs=12, seed=2))
    assert [r.values for r in other] != [r.values for r in a]
    assert len({r.seed for r in a}) == 12  # each run its own noise


def test_grids_multiply_and_random_draws_fill_the_runs():
    vary = {"events.0.payload.mass": {"grid": [0.1, 0.2, 0.3]},
            "sensors.gyro_noise_std": {"grid": [0.0, 0.01]},
            "airframe.mass": {"uniform": [1.0, 1.6]}}
    runs = sample(spec(vary, runs=12))
    combos = [(r.values["events.0.payload.mass"], r.values["sensors.gyro_noise_std"])
              for r in runs]
    assert sorted(set(combos)) == sorted((p, g) for p in (0.1, 0.2, 0.3) for g in (0.0, 0.01))
    assert all(combos.count(c) == 2 for c in set(combos))  # 12 runs over 6 combinations
    uneven = [(r.values["events.0.payload.mass"], r.values["sensors.gyro_noise_std"])
              for r in sample(spec(vary, runs=10))]
    assert sorted(uneven.count(c) for c in set(uneven)) == [1, 1, 2, 2, 2, 2]  # 10 over 6


def test_the_draws_follow_their_distributions():
    runs = sample(spec({"airframe.mass": {"uniform": [1.0, 1.6]},
                        "controller.belief.mass": {"normal": [1.16, 0.1]},
                        "sensors.gyro_noise_std": {"choice": [0.0, 0.005, 0.01]}}, runs=N))
    uniform = np.array([r.values["airframe.mass"] for r in runs])
    normal = np.array([r.values["controller.belief.mass"] for r in runs])
    choice = [r.values["sensors.gyro_noise_std"] for r in runs]
    assert stats.kstest(uniform, stats.uniform(1.0, 0.6).cdf).pvalue > ALPHA
    assert stats.kstest(normal, stats.norm(1.16, 0.1).cdf).pvalue > ALPHA
    counts = [choice.count(c) for c in (0.0, 0.005, 0.01)]
    assert stats.chisquare(counts).pvalue > ALPHA
    # And the checks can fail: the same test rejects a shifted or a wider distribution.
    assert stats.kstest(uniform, stats.uniform(1.05, 0.6).cdf).pvalue < ALPHA
    assert stats.kstest(normal, stats.norm(1.16, 0.12).cdf).pvalue < ALPHA


def test_the_values_reach_the_scenario():
    runs = sample(spec({"airframe.mass": {"choice": [1.3]},
                        "controller.belief.mass": {"choice": [1.1]},
                        "events.0.payload.mass": {"grid": [0.25]}}, runs=1))
    scenario = validated(spec({}), runs)[0]
    assert scenario.airframe.mass_kg == 1.3 and scenario.belief.mass_kg == 1.1
    assert scenario.events[0].payload_mass_kg == 0.25 and scenario.seed == runs[0].seed
    assert scenario.airframe.inertia_diagonal.tolist() == [0.013, 0.013, 0.024]  # the base's


@pytest.mark.parametrize("doc, message", [
    ({"scenario": "examples/figure8.yaml", "runs": 0}, "runs: expected a whole number >= 1"),
    ({"scenario": "examples/figure8.yaml", "rns": 3}, "unknown key(s) rns"),
    ({"scenario": "examples/figure8.yaml", "vary": {"airframe.mass": {"gauss": [1, 2]}}},
     "unknown distribution 'gauss'"),
    ({"scenario": "examples/figure8.yaml", "vary": {"airframe.mass": {"uniform": [2, 1]}}},
     "expected low < high"),
    ({"scenario": "examples/figure8.yaml", "vary": {"airframe.mass": {"normal": [1, 0]}}},
     "positive standard deviation"),
    ({"scenario": "examples/figure8.yaml", "vary": {"airframe.mass": 1.2}},
     "expected one of uniform"),
    ({"scenario": 3}, "scenario: expected a scenario file or mapping"),
])
def test_bad_campaign_files_are_one_line_errors(doc, message):
    with pytest.raises(ConfigError) as exc:
        campaign_from_mapping(doc, "campaign.yaml", ROOT)
    assert message in str(exc.value) and "\n" not in str(exc.value)


def test_a_bad_sampled_value_names_the_run_and_the_key():
    bad = spec({"airframe.mass": {"uniform": [-1.0, -0.5]}}, runs=2)
    with pytest.raises(ConfigError, match=r"campaign: run 0: airframe") as exc:
        validated(bad, sample(bad))
    assert "mass" in str(exc.value) and "\n" not in str(exc.value)
    missing = spec({"events.3.payload.mass": {"choice": [0.1]}}, runs=1)
    with pytest.raises(ConfigError, match="vary.events.3.payload.mass: no item 3"):
        sample(missing)
