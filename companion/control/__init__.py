"""Outer-loop controllers behind one interface (:class:`~companion.control.base.Controller`).

``CONTROLLER_TYPES`` maps the ``controller.type`` of a scenario or daemon configuration to a
builder ``(belief, section) -> Controller`` that reads its own settings (gains) from the
configuration section and rejects unknown keys.
"""

from __future__ import annotations

import math
from typing import Callable

from companion.config import Section
from companion.control.base import Controller
from companion.control.geometric import GeometricController, GeometricGains
from companion.types import Airframe


def _geometric(belief: Airframe, section: Section) -> Controller:
    gains = section.section("gains")
    values = {key: gains.vector(key, 3, None, scalar_ok=True, min=0.0, min_exclusive=True)
              for key in ("kx", "kv", "kr", "komega")}
    gains.done()
    max_tilt_deg = section.float("max_tilt_deg", 60.0, min=1.0, max=89.0)
    max_error = section.float("max_position_error_m", 1.0, min=0.0, min_exclusive=True)
    section.done()
    return GeometricController(belief, GeometricGains.from_values(
        GeometricGains.scaled_for(belief), **values), math.radians(max_tilt_deg), max_error)


CONTROLLER_TYPES: dict[str, Callable[[Airframe, Section], Controller]] = {
    "geometric": _geometric,
}


def build_controller(kind: str, belief: Airframe, section: Section) -> Controller:
    return CONTROLLER_TYPES[kind](belief, section)
