"""The compiled updates' vectors (companion.control.layout) against their users: every field a
module indexes is declared, no slice reaches past its field into the next one, and the
vectors the controllers build have the declared sizes. One slip in a hand-numbered offset
would silently feed one estimator's state into another."""

from __future__ import annotations

import importlib
import re
from pathlib import Path

import numpy as np
import pytest

import companion.control.icl_step as icl_step
import companion.control.mrac_step as mrac_step
from companion.airframes import load_airframe
from companion.control import build_controller
from companion.config import Section
from companion.control.layout import declare, offsets

ROOT = Path(__file__).resolve().parents[1]
KERNELS = {icl_step: ("icl.py", "icl_step.py"), mrac_step: ("mrac.py", "mrac_step.py")}
TABLES = (("X_", "STATE"), ("OUT_", "OUTPUTS"), ("P_", "CONSTANTS"))
# ``x[k.X_PSI:k.X_PSI + N_DISTURBANCE]``: a field's slice, its length a literal or a constant
SLICE = re.compile(r"\b(?:\w+\.)?((?:X|OUT|P)_[A-Z0-9_]+):\s*(?:\w+\.)?\1\s*\+\s*([A-Za-z0-9_]+)\]")
USE = re.compile(r"\b(?:k\.)?((?:X|OUT|P)_[A-Z][A-Z0-9_]*[A-Z0-9])\b")


def declared(module) -> dict[str, int]:
    """``prefix + name`` -> size for every field of the module's three tables."""
    return {prefix + name: size for prefix, table in TABLES
            for name, size in getattr(module, table)}


@pytest.mark.parametrize("module", KERNELS, ids=lambda m: m.__name__)
def test_every_indexed_field_is_declared_and_no_slice_runs_past_it(module):
    sizes = declared(module)
    totals = {"X_FIXED", "OUT_FIXED", "OUT_SIZE", "P_SIZE"}
    for filename in KERNELS[module]:
        source = (ROOT / "companion" / "control" / filename).read_text()
        own = importlib.import_module(f"companion.control.{filename[:-3]}")  # its constants
        used = set(USE.findall(source)) - totals
        assert used <= set(sizes), f"{filename} uses undeclared {sorted(used - set(sizes))}"
        for name, length in SLICE.findall(source):
            n = int(length) if length.isdigit() else getattr(own, length)
            assert n <= sizes[name], f"{filename}: {name}'s slice of {n} passes its {sizes[name]}"


@pytest.mark.parametrize("module", KERNELS, ids=lambda m: m.__name__)
def test_the_offsets_follow_the_tables(module):
    for prefix, table in TABLES:
        at, total = offsets(getattr(module, table))
        for name, offset in at.items():
            assert getattr(module, prefix + name) == offset
        end = "FIXED" if prefix == "X_" or (prefix == "OUT_" and module is icl_step) else "SIZE"
        assert getattr(module, prefix + end) == total


@pytest.mark.parametrize("kind", ["icl", "mrac"])
def test_the_controllers_vectors_have_the_declared_sizes(kind):
    belief = load_airframe("seed000-quad")
    ctl = build_controller(kind, belief, Section({}, "test"))
    step = icl_step if kind == "icl" else mrac_step
    assert ctl._prm.shape == (step.P_SIZE,)
    n = belief.rotor_count
    expected = (step.state_size(n, ctl._nm, ctl._ni) if kind == "icl" else step.state_size(n))
    assert ctl.state.x.shape == (expected,)


def test_a_table_mistake_is_an_error():
    with pytest.raises(ValueError, match="declared twice"):
        offsets((("A", 1), ("A", 2)))
    with pytest.raises(ValueError, match="size 0"):
        offsets((("A", 0),))
    space: dict = {}
    declare(space, "T_", (("A", 2), ("B", 3)))
    assert space == {"T_A": 0, "T_B": 2, "T_SIZE": 5}
    assert np.all(np.diff([space["T_A"], space["T_B"], space["T_SIZE"]]) > 0)
