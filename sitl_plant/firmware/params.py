"""The firmware's parameter table: PX4 names, defaults, ranges; saved to and loaded from JSON.

Gains follow PX4's units: rate-loop gains give a normalised torque (1 = the airframe's largest
moment about that axis at hover thrust) per rad/s; attitude gains give rad/s per rad; position
gains (m/s per m) and velocity gains (m/s² per m/s). Values are PX4 v1.14 defaults unless noted.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

MAV_PARAM_TYPE_INT32 = 6
MAV_PARAM_TYPE_REAL32 = 9


@dataclass(frozen=True)
class ParamSpec:
    default: float
    minimum: float
    maximum: float
    integer: bool = False
    description: str = ""


SPECS: dict[str, ParamSpec] = {
    "MC_ROLLRATE_P": ParamSpec(0.15, 0.01, 1.5, description="roll rate P"),
    "MC_ROLLRATE_I": ParamSpec(0.2, 0.0, 3.0, description="roll rate I"),
    "MC_ROLLRATE_D": ParamSpec(0.003, 0.0, 0.03, description="roll rate D"),
    "MC_PITCHRATE_P": ParamSpec(0.15, 0.01, 1.5, description="pitch rate P"),
    "MC_PITCHRATE_I": ParamSpec(0.2, 0.0, 3.0, description="pitch rate I"),
    "MC_PITCHRATE_D": ParamSpec(0.003, 0.0, 0.03, description="pitch rate D"),
    "MC_YAWRATE_P": ParamSpec(0.2, 0.0, 1.5, description="yaw rate P"),
    "MC_YAWRATE_I": ParamSpec(0.1, 0.0, 1.5, description="yaw rate I"),
    "MC_YAWRATE_D": ParamSpec(0.0, 0.0, 0.03, description="yaw rate D"),
    "MC_ROLLRATE_FF": ParamSpec(0.0, 0.0, 0.5, description="roll rate feed-forward"),
    "MC_PITCHRATE_FF": ParamSpec(0.0, 0.0, 0.5, description="pitch rate feed-forward"),
    "MC_YAWRATE_FF": ParamSpec(0.0, 0.0, 0.5, description="yaw rate feed-forward"),
    "MC_ROLLRATE_K": ParamSpec(1.0, 0.01, 5.0, description="roll rate P, I and D scale"),
    "MC_PITCHRATE_K": ParamSpec(1.0, 0.01, 5.0, description="pitch rate P, I and D scale"),
    "MC_YAWRATE_K": ParamSpec(1.0, 0.01, 5.0, description="yaw rate P, I and D scale"),
    "MC_RR_INT_LIM": ParamSpec(0.3, 0.0, 1.0, description="roll rate integrator limit"),
    "MC_PR_INT_LIM": ParamSpec(0.3, 0.0, 1.0, description="pitch rate integrator limit"),
    "MC_YR_INT_LIM": ParamSpec(0.3, 0.0, 1.0, description="yaw rate integrator limit"),
    "MC_ROLL_P": ParamSpec(6.5, 0.0, 12.0, description="roll P (rad/s per rad)"),
    "MC_PITCH_P": ParamSpec(6.5, 0.0, 12.0, description="pitch P"),
    "MC_YAW_P": ParamSpec(2.8, 0.0, 5.0, description="yaw P"),
    "MC_ROLLRATE_MAX": ParamSpec(220.0, 0.0, 1800.0, description="deg/s"),
    "MC_PITCHRATE_MAX": ParamSpec(220.0, 0.0, 1800.0, description="deg/s"),
    "MC_YAWRATE_MAX": ParamSpec(200.0, 0.0, 1800.0, description="deg/s"),
    "MPC_XY_P": ParamSpec(0.95, 0.0, 2.0, description="horizontal position P"),
    "MPC_Z_P": ParamSpec(1.0, 0.1, 1.5, description="vertical position P"),
    "MPC_XY_VEL_P_ACC": ParamSpec(1.8, 1.2, 5.0, description="horizontal velocity P"),
    "MPC_XY_VEL_I_ACC": ParamSpec(0.4, 0.0, 60.0, description="horizontal velocity I"),
    "MPC_XY_VEL_D_ACC": ParamSpec(0.2, 0.1, 2.0, description="horizontal velocity D"),
    "MPC_Z_VEL_P_ACC": ParamSpec(4.0, 2.0, 15.0, description="vertical velocity P"),
    "MPC_Z_VEL_I_ACC": ParamSpec(2.0, 0.2, 3.0, description="vertical velocity I"),
    "MPC_Z_VEL_D_ACC": ParamSpec(0.0, 0.0, 2.0, description="vertical velocity D"),
    "MPC_VELD_LP": ParamSpec(5.0, 0.0, 10.0,
                             description="velocity derivative low-pass cut-off, Hz"),
    "MPC_XY_VEL_MAX": ParamSpec(12.0, 0.0, 20.0, description="m/s"),
    "MPC_Z_VEL_MAX_UP": ParamSpec(3.0, 0.5, 8.0, description="m/s"),
    "MPC_Z_VEL_MAX_DN": ParamSpec(1.5, 0.5, 4.0, description="m/s"),
    "MPC_TILTMAX_AIR": ParamSpec(45.0, 20.0, 89.0, description="deg"),
    "MPC_THR_HOVER": ParamSpec(0.5, 0.1, 0.8, description="normalised hover thrust"),
    "MPC_THR_MIN": ParamSpec(0.12, 0.05, 1.0, description="normalised"),
    "MPC_THR_MAX": ParamSpec(1.0, 0.0, 1.0, description="normalised"),
    "MPC_TKO_SPEED": ParamSpec(1.5, 1.0, 5.0, description="take-off climb m/s"),
    "MPC_LAND_SPEED": ParamSpec(0.7, 0.6, 3.0, description="landing descent m/s"),
    "MIS_TAKEOFF_ALT": ParamSpec(2.5, 0.0, 100.0, description="m above home"),
    "MPC_YAWRAUTO_MAX": ParamSpec(45.0, 0.0, 360.0, description="auto yaw rate limit, deg/s"),
    "MPC_YAWRAUTO_ACC": ParamSpec(60.0, 5.0, 360.0,
                                  description="auto yaw acceleration limit, deg/s^2"),
    "MPC_YAW_MODE": ParamSpec(0, 0, 2, integer=True,
                              description="auto heading: 0 toward waypoint, 1 toward home, "
                                          "2 away from home"),
    "MPC_XY_CRUISE": ParamSpec(5.0, 3.0, 20.0, description="mission cruise speed, m/s"),
    "NAV_ACC_RAD": ParamSpec(10.0, 0.05, 200.0,
                             description="waypoint acceptance radius, m (an item's own wins)"),
    "NAV_MC_ALT_RAD": ParamSpec(0.8, 0.05, 200.0, description="altitude acceptance, m"),
    "RTL_RETURN_ALT": ParamSpec(60.0, 0.0, 150.0, description="return altitude above home, m"),
    "COM_OF_LOSS_T": ParamSpec(1.0, 0.0, 60.0, description="offboard loss timeout, s"),
    "COM_OBL_RC_ACT": ParamSpec(5, 0, 7, integer=True,
                                description="offboard loss action: 0 position, 4 land, 5 hold"),
    "COM_DISARM_LAND": ParamSpec(2.0, -1.0, 20.0, description="s on ground before disarm"),
    # The pack: the vehicle's defaults (FirmwareCore.default_params) fit its airframe.
    "BAT1_N_CELLS": ParamSpec(3, 1, 14, integer=True, description="cells in series"),
    "BAT1_CAPACITY": ParamSpec(5000.0, 1.0, 100000.0, description="mAh"),
    "BAT1_R_INTERNAL": ParamSpec(-1.0, -1.0, 0.2,
                                 description="pack internal resistance, ohm (-1: from capacity)"),
    "BAT1_V_CHARGED": ParamSpec(4.05, 3.6, 4.4, description="full cell voltage under load, V"),
    "BAT1_V_EMPTY": ParamSpec(3.5, 2.5, 4.0, description="empty cell voltage under load, V"),
    "BAT_LOW_THR": ParamSpec(0.15, 0.12, 0.5, description="low battery, fraction remaining"),
    "BAT_CRIT_THR": ParamSpec(0.07, 0.05, 0.25, description="critical battery, fraction"),
    "COM_LOW_BAT_ACT": ParamSpec(0, 0, 3, integer=True,
                                 description="battery failsafe: 0 warn, 2 land at critical, "
                                             "3 return at critical"),
    "MC_BAT_SCALE_EN": ParamSpec(0, 0, 1, integer=True,
                                 description="scale thrust and torque by battery voltage"),
}


class ParamError(ValueError):
    """Unknown parameter or value out of range."""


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
