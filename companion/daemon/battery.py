"""Thrust that stays the thrust as the pack drains: the setpoints scaled with its voltage.

An ESC drives its motor with a duty cycle of the pack's voltage, so a rotor's speed for a
given output falls with the voltage and its thrust with the square: a LiPo sagging from 4.05
to 3.6 V per cell under load gives 21 % less thrust for the same setpoint. An estimator that
reads the commanded or reported thrust through the belief's curve would take that for a
heavier vehicle. With the pack's voltage ``V`` (SYS_STATUS) and the voltage the thrust curve
holds at, ``V_ref``, the daemon asks for ``(V_ref / V)²`` times the thrust (and, in torque
mode, the moments: differential thrust) and reads reported motor outputs at the speed they
give now, so both sides of the regressions stay in the curve's units.

``V_ref`` is ``thrust_curve.reference_voltage_v`` when given, else ``BAT1_N_CELLS ×
BAT1_V_CHARGED`` when the autopilot has those parameters (PX4; the thrust curve of a vehicle
is that of a full pack under load, PX4's meaning of ``BAT1_V_CHARGED``). Without either the
compensation stays off and says so once: a reference guessed from the first reading (a
resting pack at arming reads 1-2 % above its loaded voltage) would put that error, squared,
into every thrust and the mass estimate.

Off when the autopilot compensates itself: PX4 with ``MC_BAT_SCALE_EN`` = 1 (it scales
thrust and torque by ``BAT1_V_CHARGED`` over the cell voltage, within 1..1.3, linear where the
rotors are quadratic: it removes about half the loss), ArduPilot with ``MOT_BAT_VOLT_MAX`` >
0 (``lift_max`` from the resting voltage). Both are off by default on those autopilots, so the
daemon's compensation is on by default wherever the autopilot reports a voltage
(``thrust_curve.voltage_compensation: false`` turns it off).

The voltage is low-pass filtered (``FILTER_S``, about ArduPilot's 0.5 Hz) and the factor kept
within ``FACTOR_RANGE``: an implausible reading (a loose sense lead, a pack swapped in flight)
cannot ask for more than 1.69 times the thrust (PX4's 1.3 cap, squared).
"""

from __future__ import annotations

import logging
import math

log = logging.getLogger(__name__)

FILTER_S = 0.3
FACTOR_RANGE = (0.8, 1.69)
UNKNOWN_MV = 65535  # SYS_STATUS.voltage_battery when the autopilot does not measure it
REFERENCE_PARAMS = ("BAT1_N_CELLS", "BAT1_V_CHARGED")
# Parameters by which an autopilot says it compensates for the voltage itself.
SELF_COMPENSATING = {"MC_BAT_SCALE_EN": lambda v: v >= 0.5, "MOT_BAT_VOLT_MAX": lambda v: v > 0.0}
PARAMS = (*REFERENCE_PARAMS, *SELF_COMPENSATING)


class VoltageCompensation:
    """The thrust factor ``(V_ref / V)²`` and the motors' supply ratio ``V / V_ref``."""

    def __init__(self, enabled: bool = True, reference_voltage_v: float | None = None) -> None:
        self.enabled = enabled
        self.reference_v = reference_voltage_v
        self._reference_from: str | None = "config" if reference_voltage_v else None
        self.voltage_v: float | None = None  # filtered
        self._t_s: float | None = None
        self.autopilot_compensates = False
        self._said_off = False

    def take_voltage(self, t_s: float, millivolts: int) -> None:
        """A SYS_STATUS pack voltage at vehicle time ``t_s``."""
        if millivolts in (UNKNOWN_MV, 0) or millivolts < 0:
            return
        v = millivolts / 1000.0
        if self.voltage_v is None or self._t_s is None or t_s < self._t_s:
            self.voltage_v = v
        else:
            a = min((t_s - self._t_s) / FILTER_S, 1.0)
            self.voltage_v += a * (v - self.voltage_v)
        self._t_s = t_s

    def take_params(self, params: dict[str, float], armed: bool) -> None:
        """What the autopilot's parameters say (called as they arrive, and at arming)."""
        for name, compensates in SELF_COMPENSATING.items():
            if name in params and compensates(params[name]) and not self.autopilot_compensates:
                self.autopilot_compensates = True
                log.info("%s = %g: the autopilot scales thrust with voltage; the daemon does "
                         "not", name, params[name])
        if self._reference_from is None and all(n in params for n in REFERENCE_PARAMS):
            self.reference_v = params["BAT1_N_CELLS"] * params["BAT1_V_CHARGED"]
            self._reference_from = "parameters"
            log.info("thrust curve at %.2f V (BAT1_N_CELLS x BAT1_V_CHARGED)", self.reference_v)
        if (self._reference_from is None and armed and self.enabled and not self._said_off
                and not self.autopilot_compensates):
            self._said_off = True
            log.warning("voltage compensation off: no thrust_curve.reference_voltage_v and no "
                        "BAT1_N_CELLS / BAT1_V_CHARGED from the autopilot; a draining pack "
                        "will read as added mass")

    @property
    def active(self) -> bool:
        return (self.enabled and not self.autopilot_compensates and self.voltage_v is not None
                and self.reference_v is not None)

    @property
    def supply_ratio(self) -> float:
        """``V / V_ref``: the motors' speed per output now, over the curve's (1 when off)."""
        return self.voltage_v / self.reference_v if self.active else 1.0

    @property
    def thrust_factor(self) -> float:
        """What to multiply a thrust (or moment) by so that it is flown: ``(V_ref / V)²``."""
        if not self.active:
            return 1.0
        lo, hi = FACTOR_RANGE
        return min(max((self.reference_v / self.voltage_v) ** 2, lo), hi)

    def summary(self) -> dict:
        return {"voltage_v": self.voltage_v, "reference_v": self.reference_v,
                "reference_from": self._reference_from, "active": self.active,
                "autopilot_compensates": self.autopilot_compensates,
                "thrust_factor": None if not self.active else self.thrust_factor}


def speed_scaled_outputs(outputs, ratio: float, speed_min: float, speed_max: float):
    """Normalised motor outputs as the speed they give at supply ratio ``ratio``, in the
    belief's output units: ``u'`` with ``ω(u') = ratio · ω(u)``, ``ω(u) = ω_min + u (ω_max −
    ω_min)`` (not clipped: a rotor faster than the curve's full speed is a rotor faster)."""
    if ratio == 1.0 or not math.isfinite(ratio):
        return outputs
    span = speed_max - speed_min
    return (ratio * (speed_min + outputs * span) - speed_min) / span
