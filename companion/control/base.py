"""The controller interface every outer loop implements.

``update(t_s, state, reference) -> Command`` is pure apart from the controller's own adaptive
state, which lives in one frozen dataclass (``controller.state``) that each update replaces.
Saving ``state`` and later assigning it back restores the controller exactly, so a run can
be replayed. Controllers read no clock (time comes in ``t_s``, the vehicle's), open no file
or socket and know nothing of the plant.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from companion.types import Airframe, Command, Estimates, Reference, VehicleState


# The controllers integrate on the measurement's own time step. Outside this range a sample is
# a duplicate (Δt ≈ 0) or stale (a gap of more than 40 ms, PX4's upper clamp): adaptation
# freezes for that sample.
DT_MIN_S, DT_MAX_S = 0.0005, 0.040


def valid_interval(dt_s: float) -> bool:
    """Whether ``dt_s`` (NaN on the first sample) is a usable control interval."""
    return DT_MIN_S <= dt_s <= DT_MAX_S


@dataclass(frozen=True)
class NoState:
    """State of a controller without memory."""


class Controller(abc.ABC):
    """An outer loop: position and attitude to thrust and moment (and rate setpoints)."""

    kind: ClassVar[str]
    # Whether the moment this controller commands is the one flown. In rate mode the
    # autopilot's own rate loop makes the moment, so laws driven by the attitude tracking
    # error through the commanded moment (seed 000's inertia gradient term) must not run;
    # regressions on the moment rebuilt from motor outputs still hold.
    moment_applied: bool = True

    def __init__(self, belief: Airframe) -> None:
        self.belief = belief
        self.state = NoState()

    @abc.abstractmethod
    def update(self, t_s: float, state: VehicleState, reference: Reference) -> Command:
        """One control step at vehicle time ``t_s``."""

    def estimates(self) -> Estimates | None:
        """Current parameter estimates; ``None`` for a controller that does not estimate."""
        return None

    def estimate_vector(self) -> np.ndarray | None:
        """The estimates a time series records, as one vector (``ESTIMATE_VECTOR``; NaN where
        the controller has none), or ``None`` for a controller that does not estimate. The
        harness reads it every control step; adaptive controllers whose state holds these
        values override it to skip building an :class:`Estimates`."""
        est = self.estimates()
        if est is None:
            return None
        out = np.full(len(ESTIMATE_VECTOR), np.nan)
        for start, value in ((0, est.mass_kg), (1, est.inertia_kg_m2),
                             (4, est.disturbance_force_ned_n), (7, est.com_offset_xy_frd_m)):
            if value is not None:
                values = np.atleast_1d(np.asarray(value, dtype=float))
                out[start:start + len(values)] = values
        return out


    def uncertainty_vector(self) -> np.ndarray | None:
        """``[mass_sd_kg, jxx_sd, jyy_sd, jzz_sd]`` (NaN where none), or ``None`` for a
        controller that does not estimate: :attr:`Estimates.mass_sd_kg` and
        :attr:`Estimates.inertia_sd_kg_m2` as one vector."""
        est = self.estimates()
        if est is None:
            return None
        out = np.full(4, np.nan)
        if est.mass_sd_kg is not None:
            out[0] = est.mass_sd_kg
        if est.inertia_sd_kg_m2 is not None:
            out[1:] = est.inertia_sd_kg_m2
        return out


# The layout of Controller.estimate_vector: mass (kg), inertia diagonal (kg m², FRD), the
# disturbance force (N, NED), the centre of mass (x, y) from the rotor-plane centre (m, FRD).
ESTIMATE_VECTOR = ("mass_kg", "jxx_kg_m2", "jyy_kg_m2", "jzz_kg_m2", "disturbance_n_n",
                   "disturbance_e_n", "disturbance_d_n", "com_x_m", "com_y_m")


def as_gain_vector(value, name: str) -> np.ndarray:
    """A positive 3-vector from a scalar or three numbers."""
    arr = np.broadcast_to(np.asarray(value, dtype=float), (3,)).copy()
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0.0):
        raise ValueError(f"gain {name} must be positive and finite, got {arr.tolist()}")
    return arr
