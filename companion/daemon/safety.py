"""The safety layer between the controller and the link: setpoint limits, geofence and the
divergence check. Pure functions of vehicle time and state, so they are tested in-process.

- :class:`SetpointLimits`: every setpoint's normalised thrust, attitude-setpoint tilt and
  body rates are clipped (rate mode); in torque mode the thrust is clipped and the normalised
  moments are clipped to ±1 by the sender.
- :class:`Geofence`: a box (local NED, metres) or an upright cylinder around a NED point; a
  position outside it makes the service hand the vehicle back (hold or land, per config).
- :class:`DivergenceMonitor`: a tracking error above ``max_error_m`` for ``hold_s`` of vehicle
  time while adapting means the estimates are not to be trusted; the service resets them to
  the belief and reports it (STATUSTEXT, the API, the log). A second divergence hands the
  vehicle back.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from companion.geometry import quat_to_rotmat, rotmat_to_quat


@dataclass(frozen=True)
class SetpointLimits:
    thrust_min: float = 0.05  # normalised: never idle the rotors in flight
    thrust_max: float = 0.95
    max_tilt_rad: float = math.radians(45.0)
    max_rate_frd_rad_s: np.ndarray = field(
        default_factory=lambda: np.radians([220.0, 220.0, 200.0]))  # PX4's MC_*RATE_MAX

    def thrust(self, u: float) -> float:
        return min(max(u, self.thrust_min), self.thrust_max)

    def tilt(self, q_sp: np.ndarray) -> np.ndarray:
        """``q_sp`` with its tilt (angle of body z from NED down) at most ``max_tilt_rad``,
        heading kept."""
        r = quat_to_rotmat(q_sp)
        b3 = r[:, 2]
        tilt = math.acos(min(max(b3[2], -1.0), 1.0))
        if tilt <= self.max_tilt_rad:
            return q_sp
        horizontal = math.hypot(b3[0], b3[1])
        s, c = math.sin(self.max_tilt_rad), math.cos(self.max_tilt_rad)
        b3_new = (np.array([b3[0] / horizontal * s, b3[1] / horizontal * s, c])
                  if horizontal > 1e-9 else np.array([0.0, 0.0, 1.0]))
        # Keep the heading: body y stays horizontal-ish, as the setpoint's was.
        b1 = np.cross(r[:, 1], b3_new)
        b1 /= np.linalg.norm(b1)  # not parallel unless the setpoint is tilted > 90° + the limit
        b2 = np.cross(b3_new, b1)
        return rotmat_to_quat(np.column_stack([b1, b2, b3_new]))


@dataclass(frozen=True)
class Geofence:
    """``kind`` "box" (``low``/``high`` NED corners) or "cylinder" (``center`` NED, horizontal
    ``radius_m``, ``high`` NED down-limit not used, ``max_altitude_m`` above the center)."""

    kind: str
    low: np.ndarray | None = None
    high: np.ndarray | None = None
    center: np.ndarray | None = None
    radius_m: float = 0.0
    max_altitude_m: float = 0.0

    def breached(self, p_ned_m: np.ndarray) -> str | None:
        """Why ``p_ned_m`` is outside, or None."""
        if self.kind == "box":
            for axis, name in enumerate("NED"):
                if not self.low[axis] <= p_ned_m[axis] <= self.high[axis]:
                    return (f"geofence: {name} = {p_ned_m[axis]:.2f} m outside "
                            f"[{self.low[axis]:g}, {self.high[axis]:g}]")
            return None
        d = math.hypot(p_ned_m[0] - self.center[0], p_ned_m[1] - self.center[1])
        if d > self.radius_m:
            return f"geofence: {d:.2f} m from the center, radius {self.radius_m:g} m"
        altitude = self.center[2] - p_ned_m[2]
        if altitude > self.max_altitude_m:
            return f"geofence: altitude {altitude:.2f} m above {self.max_altitude_m:g} m"
        return None


@dataclass
class DivergenceMonitor:
    max_error_m: float = 2.0
    hold_s: float = 1.0
    _since: float | None = None
    events: int = 0

    def diverged(self, t_s: float, error_m: float, authority_limited: bool = False) -> bool:
        """Whether the error has been too large for ``hold_s``; the timer restarts after.

        ``authority_limited``: the thrust sits at its limit in the direction that would close
        the error (a vehicle below its reference at full thrust). The error is then the
        rotors' reach, not the estimates': resetting them to the belief makes it worse (a
        +50 % payload sank the vehicle 2.0-2.4 m with the thrust at its limit while the mass
        estimate rose toward the truth; the reset threw that away). The timer waits."""
        if authority_limited and math.isfinite(error_m):
            self._since = None
            return False
        if not math.isfinite(error_m) or error_m > self.max_error_m:
            if self._since is None:
                self._since = t_s
            if t_s - self._since >= self.hold_s:
                self._since = None
                self.events += 1
                return True
            return False
        self._since = None
        return False
