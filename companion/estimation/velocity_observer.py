"""Velocity from positions only: the nonlinear observer of seed 002 (Pagilla & Tomizuka 2001).

With the tracking error ``e = x - x_d`` and its bounded version

    e_c = A_c(e) e,   A_c = diag(lambda_c / (1 + |e_i| / s))                     (seed eq. 2)

the observer is

    x1_hat' = -eta1 (x1_hat - x) + x2_hat                                        (eq. 5)
    x2_hat  = x_d' - eta2 (x1_hat - x) + e_c                                     (eq. 6)

so it needs the measured position, the desired velocity and nothing else. ``|e_c,i| <
lambda_c s``: a large error (a start away from the trajectory) cannot drive the estimate
without bound, which is what makes the closed loop semi-globally stable (seed sec. 4).

The observer trusts the reference: in steady motion its error dynamics settle at
``x2_hat = (eta1 (x_d' + e_c) + eta2 x') / (eta1 + eta2)``, exact only while the motion
follows the reference (``x' = x_d' + e_c``, which the seed's closed loop makes true
asymptotically). Off it, the estimate is pulled toward the desired velocity.

Departures: the seed's saturation scale ``s`` is 1 in the joint's unit (rad); it is a
parameter here (``saturation``, default 1) so that the same law serves metres. The
observer is integrated with forward Euler at the sample period (what the seed's 4 ms DSP
loop does); Euler is stable for ``(eta1 + eta2) dt < 2`` and :meth:`VelocityObserver.step`
splits a longer step so that ``(eta1 + eta2) dt <= MAX_EULER_GAIN``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

MAX_EULER_GAIN = 0.5  # (eta1 + eta2) dt per Euler step: well inside the stability limit 2


@dataclass(frozen=True)
class ObserverGains:
    """Seed 002's observer gains. ``eta1``, ``eta2`` in 1/s; ``lambda_c`` in 1/s (the slope
    of ``e_c`` at zero error); ``saturation`` in the position's unit."""

    eta1: float
    eta2: float
    lambda_c: float
    saturation: float = 1.0

    def __post_init__(self) -> None:
        for name in ("eta1", "eta2", "lambda_c", "saturation"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"observer gain {name} = {value}: expected a positive number")


def bounded_error(e: np.ndarray, lambda_c: float, saturation: float = 1.0) -> np.ndarray:
    """``e_c = lambda_c e / (1 + |e| / saturation)`` elementwise (seed 002 eq. 2)."""
    return lambda_c * e / (1.0 + np.abs(e) / saturation)


def velocity_estimate(x1_hat: np.ndarray, x1: np.ndarray, v_desired: np.ndarray,
                      e_c: np.ndarray, eta2: float) -> np.ndarray:
    """``x2_hat = x_d' - eta2 (x1_hat - x1) + e_c`` (eq. 6)."""
    return v_desired - eta2 * (x1_hat - x1) + e_c


class VelocityObserver:
    """Seed 002's observer as a stateful estimator: :meth:`step` takes the measured position,
    the desired position and velocity at one sample and returns the velocity estimate there;
    it then propagates ``x1_hat`` to the next sample."""

    def __init__(self, gains: ObserverGains, x1_hat0: np.ndarray) -> None:
        self.gains = gains
        self.x1_hat = np.array(x1_hat0, dtype=float)

    def step(self, x1: np.ndarray, x_desired: np.ndarray, v_desired: np.ndarray,
             dt: float) -> np.ndarray:
        g = self.gains
        e_c = bounded_error(np.asarray(x1) - x_desired, g.lambda_c, g.saturation)
        x2_hat = velocity_estimate(self.x1_hat, x1, v_desired, e_c, g.eta2)
        n = max(1, math.ceil((g.eta1 + g.eta2) * dt / MAX_EULER_GAIN))
        h = dt / n
        for _ in range(n):  # inputs held over the sample; x1_hat and x2_hat move together
            rate = -g.eta1 * (self.x1_hat - x1) + velocity_estimate(self.x1_hat, x1, v_desired,
                                                                     e_c, g.eta2)
            self.x1_hat = self.x1_hat + h * rate
        return x2_hat


# -- velocity for a vehicle that reports positions only (motion capture without velocity) ----------
VELOCITY_SOURCES = ("reported", "observer", "finite_difference")
# The multirotor's defaults, in 1/s and not tied to a vehicle's size: the same gains fly the
# 30 g Crazyflie and the 25 kg quad on positions with 2 mm of noise within 1.1 cm RMSE
# (docs/results/position_only.md; a one-step difference: 14-77 cm). The estimate's noise
# grows with eta2. lambda_c is far below seed 002's 5: on the multirotor e_c adds lambda_c
# times the position error to the velocity the controller damps, i.e. stiffness, and with
# the 25 kg quad's slow rotors lambda_c = 2 tracked 79 cm RMSE (0.1: 2.2 cm, 0.02: 1.1 cm); it
# stays to bound the estimate's correction after a large error (saturation 0.5 m). The gains
# were chosen on figure-eights (sensitive below eta ~ 3: (3, 3) gave 23 cm on the 25 kg quad).
MULTIROTOR_OBSERVER = ObserverGains(eta1=6.0, eta2=6.0, lambda_c=0.02, saturation=0.5)


class PositionVelocity:
    """The velocity the controller flies with when the reported one is ignored: seed 002's
    observer (it needs the reference: position and velocity) or a one-step finite difference of
    the position fixes (seed 002's comparison, what a naive position-only loop does).

    :meth:`estimate` is called once per control step with the measured position; a fix held
    between position samples (the same value again) does not make a new difference."""

    def __init__(self, kind: str, gains: ObserverGains = MULTIROTOR_OBSERVER) -> None:
        if kind not in ("observer", "finite_difference"):
            raise ValueError(f"velocity source {kind!r}: expected observer or finite_difference")
        self.kind, self.gains = kind, gains
        self._observer: VelocityObserver | None = None
        self._t: float | None = None
        self._p: np.ndarray | None = None
        self._v = np.zeros(3)

    def estimate(self, t_s: float, p_ned_m: np.ndarray, p_desired_ned_m: np.ndarray,
                 v_desired_ned_m_s: np.ndarray) -> np.ndarray:
        p = np.asarray(p_ned_m, dtype=float)
        if self._t is None or t_s <= self._t:
            if self._t is None:  # first fix: start at it, moving as the reference does
                self._observer = VelocityObserver(self.gains, p)
                self._v = np.array(v_desired_ned_m_s, dtype=float)
            self._t, self._p = t_s, p
            return self._v.copy()
        dt = t_s - self._t
        if self.kind == "observer":
            self._v = self._observer.step(p, p_desired_ned_m, v_desired_ned_m_s, dt)
            self._t = t_s
        elif not np.array_equal(p, self._p):  # a new fix
            self._v = (p - self._p) / dt
            self._t, self._p = t_s, p
        return self._v.copy()


@dataclass(frozen=True)
class VelocitySourceConfig:
    """Where the controller's velocity comes from: ``kind`` one of VELOCITY_SOURCES."""

    kind: str = "reported"
    gains: ObserverGains = MULTIROTOR_OBSERVER

    def build(self) -> PositionVelocity | None:
        """The estimator, or None when the reported velocity is flown."""
        return None if self.kind == "reported" else PositionVelocity(self.kind, self.gains)


def velocity_source_from_config(section) -> VelocitySourceConfig:
    """A ``velocity_source`` section (:class:`companion.config.Section`): ``type`` and, for the
    observer, ``eta1``, ``eta2``, ``lambda_c``, ``saturation`` (defaults MULTIROTOR_OBSERVER)."""
    kind = section.str("type", "reported", choices=VELOCITY_SOURCES)
    d = MULTIROTOR_OBSERVER
    gains = ObserverGains(*(section.float(key, getattr(d, key), min=0.0, min_exclusive=True)
                            for key in ("eta1", "eta2", "lambda_c", "saturation")))
    section.done()
    return VelocitySourceConfig(kind, gains)
