"""The library's public Python API, exactly as the README shows it: a break here breaks users."""

from __future__ import annotations

import numpy as np

from companion.airframes import load_airframe
from companion.config import Section
from companion.control import build_controller
from companion.trajectory import trajectory_from_config
from companion.types import Command, Estimates, Reference, VehicleState


def test_the_readme_example_runs_and_returns_the_documented_types():
    belief = load_airframe({"base": "seed000-quad", "mass": 0.9})
    controller = build_controller("icl", belief, Section({}, "mine"))
    trajectory = trajectory_from_config(Section({"type": "hover", "position": [0, 0, -2]},
                                                "mine"))
    state = VehicleState(0.0, [0, 0, -2], [0, 0, 0], [1, 0, 0, 0], [0, 0, 0])
    reference = trajectory.reference(0.0)
    command = controller.update(0.0, state, reference)
    estimates = controller.estimates()
    assert isinstance(reference, Reference) and isinstance(command, Command)
    assert isinstance(estimates, Estimates)
    # At rest on the reference, the thrust holds the believed weight.
    assert abs(command.thrust_n - 0.9 * 9.80665) < 1e-6
    assert estimates.mass_kg == 0.9 and estimates.inertia_kg_m2.shape == (3,)
    np.testing.assert_array_equal(estimates.com_offset_xy_frd_m, [0.0, 0.0])
