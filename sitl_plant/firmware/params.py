"""The firmware's parameters: the tables (``px4_params.yaml`` under PX4's names, with their
units and defaults; a personality may add its own, as ``ardupilot_params.yaml``) and the
current values, validated, saved to and loaded from JSON."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

from companion.config import ConfigError, Section, load_yaml

MAV_PARAM_TYPE_INT32 = 6
MAV_PARAM_TYPE_REAL32 = 9


@dataclass(frozen=True)
class ParamSpec:
    default: float
    minimum: float
    maximum: float
    integer: bool = False
    description: str = ""


def load_specs(path: Path) -> dict[str, ParamSpec]:
    """A personality's parameter table (``px4_params.yaml``, ``ardupilot_params.yaml``: name
    to ``{default, min, max, integer, description}``), in the file's order."""
    table = load_yaml(path)
    if not isinstance(table, dict):
        raise ConfigError(f"{path}: expected a mapping of parameter names")
    section = Section(table, path.name)
    specs = {}
    for name in table:
        entry = section.section(name)
        integer = entry.bool("integer", False)
        number = entry.int if integer else entry.float
        specs[name] = ParamSpec(number("default"), number("min"), number("max"), integer,
                                entry.str("description", ""))
        entry.done()
    return specs


class ParamError(ValueError):
    """Unknown parameter or value out of range."""


SPECS: dict[str, ParamSpec] = load_specs(Path(__file__).with_name("px4_params.yaml"))


class Parameters:
    """Current values; ``set`` validates, ``save``/``load`` persist to JSON."""

    def __init__(self, overrides: dict | None = None, specs: dict | None = None) -> None:
        self.specs = SPECS if specs is None else specs
        self.values = {name: spec.default for name, spec in self.specs.items()}
        self.revision = 0  # counts changes, for those who keep values derived from them
        for name, value in (overrides or {}).items():
            self.set(name, value)

    @property
    def names(self) -> list[str]:
        return list(self.specs)

    def __getitem__(self, name: str) -> float:
        return self.values[name]

    def set(self, name: str, value: float) -> float:
        """Set and return the stored value (integers rounded); raises :class:`ParamError`."""
        spec = self.specs.get(name)
        if spec is None:
            raise ParamError(f"unknown parameter {name!r}")
        value = float(value)
        if not math.isfinite(value) or not spec.minimum <= value <= spec.maximum:
            raise ParamError(f"{name}: {value} outside [{spec.minimum}, {spec.maximum}]")
        self.values[name] = float(round(value)) if spec.integer else value
        self.revision += 1
        return self.values[name]

    def mav_type(self, name: str) -> int:
        return MAV_PARAM_TYPE_INT32 if self.specs[name].integer else MAV_PARAM_TYPE_REAL32

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(self.values, indent=1, sort_keys=True) + "\n")

    @classmethod
    def load(cls, path: str | Path, specs: dict | None = None) -> "Parameters":
        path = Path(path)
        try:
            data = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise ParamError(f"{path}: cannot load parameters: {exc}") from None
        if not isinstance(data, dict):
            raise ParamError(f"{path}: expected a JSON object of parameter values")
        try:
            return cls(data, specs)
        except ParamError as exc:
            raise ParamError(f"{path}: {exc}") from None
