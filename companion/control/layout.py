"""Flat float vectors declared once: the compiled updates' state, outputs and constants.

A compiled update (:mod:`companion.control.icl_step`, :mod:`companion.control.mrac_step`)
keeps its memory in one float64 vector, returns its outputs in another and reads its
constants from a third: numba compiles an index into such a vector to one load, where a
record of named fields would be a struct it must box for Python. Each vector is a table of
``(name, size)`` fields in order; :func:`declare` gives every field its offset, so a field is
added or resized in one line and no two can overlap, and defines them as the module's
integer constants (``X_MASS``, ``OUT_THRUST``...: numba reads a module's integer globals as
compile-time constants) with the table's total as ``<PREFIX>SIZE`` (or the name given).
``tests/test_kernel_layouts.py`` checks the tables against their users.
"""

from __future__ import annotations

import math

from numba import njit


def offsets(fields: tuple[tuple[str, int], ...]) -> tuple[dict[str, int], int]:
    """Each field's offset, in order, and the total size; a name twice or a size below 1 is a
    mistake in the table."""
    out: dict[str, int] = {}
    at = 0
    for name, size in fields:
        if name in out:
            raise ValueError(f"field {name} declared twice")
        if size < 1:
            raise ValueError(f"field {name}: size {size}")
        out[name] = at
        at += size
    return out, at


def declare(namespace: dict, prefix: str, fields: tuple[tuple[str, int], ...],
            size_name: str = "SIZE") -> None:
    """Define ``prefix + name`` = its offset for every field, and ``prefix + size_name`` =
    the total, in ``namespace`` (a module's ``globals()``)."""
    at, size = offsets(fields)
    for name, offset in at.items():
        namespace[prefix + name] = offset
    namespace[prefix + size_name] = size


@njit(cache=True)
def finite_flag(vector, start, stop):
    """1.0 if ``vector[start:stop]`` is all finite, else 0.0: a compiled update's ``FINITE``
    output over the command it wrote (its caller's guard against a NaN setpoint)."""
    for i in range(start, stop):
        if not math.isfinite(vector[i]):
            return 0.0
    return 1.0
