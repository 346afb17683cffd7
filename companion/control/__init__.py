"""Outer-loop controllers behind one interface (:class:`~companion.control.base.Controller`).

``CONTROLLER_TYPES`` maps the ``controller.type`` of a scenario or daemon configuration to a
builder ``(belief, section) -> Controller`` that reads its own settings (gains) from the
configuration section and rejects unknown keys.
"""

from __future__ import annotations

from typing import Callable

from companion.config import Section
from companion.control.base import Controller
from companion.control.geometric import GeometricController, GeometricGains
from companion.types import Airframe


def _geometric(belief: Airframe, section: Section) -> Controller:
    gains = section.section("gains")
    values = {key: gains.vector(key, 3, None, scalar_ok=True, min=0.0)
              for key in ("kx", "kv", "kr", "komega")}
    for key, value in values.items():
        if value is not None and (value <= 0.0).any():
            raise gains.error(key, f"gains must be positive, got {value.tolist()}")
    gains.done()
    section.done()
    return GeometricController(belief, GeometricGains.from_values(
        GeometricGains.scaled_for(belief), **values))


CONTROLLER_TYPES: dict[str, Callable[[Airframe, Section], Controller]] = {
    "geometric": _geometric,
}


def build_controller(kind: str, belief: Airframe, section: Section) -> Controller:
    return CONTROLLER_TYPES[kind](belief, section)
