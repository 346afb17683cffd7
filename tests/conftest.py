"""Shared fixtures and strategies."""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st

finite = st.floats(min_value=-1e3, max_value=1e3, allow_nan=False, allow_infinity=False)
vec3 = st.lists(st.floats(min_value=-10.0, max_value=10.0, allow_nan=False), min_size=3,
                max_size=3).map(np.array)


@st.composite
def unit_quaternions(draw):
    """Uniform-ish unit quaternions of either sign, away from the zero vector."""
    q = np.array(draw(st.lists(st.floats(min_value=-1.0, max_value=1.0), min_size=4, max_size=4)))
    n = np.linalg.norm(q)
    if n < 1e-3:
        q = np.array([1.0, 0.0, 0.0, 0.0])
        n = 1.0
    return q / n

from hypothesis import settings  # noqa: E402

# Numba compiles on first call, so the first example of a test can take a second; deadlines
# measure that, not the code (timing belongs in tools/bench/). Derandomised so that CI and
# every developer run the same examples.
settings.register_profile("project", deadline=None, print_blob=True, derandomize=True)
settings.load_profile("project")
