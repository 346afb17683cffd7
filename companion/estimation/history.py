"""The history stack of integral concurrent learning: recorded windows ``b_j = y_j θ``.

Seed 000's ICL term is ``k_cl Γ Σ_j y_jᵀ (b_j − y_j θ̂)``, summed over recorded windows of the
integrated dynamics (``b = F, y = y_m`` for the mass; ``b = M̄, y = y_J`` for the inertia).
With exact data it equals ``k_cl Γ S θ̃``, ``S = Σ y_jᵀ y_j``, so the estimate converges at a
rate set by ``λ_min(S)``: the stack must stay informative, and must forget a vehicle that has
changed.

Its rules (selection, ageing, outliers and change, memory), each with what was measured:
docs/controllers.md, "The history stack's rules".
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import cached_property

import numpy as np
from numba import njit
from scipy.special import ndtr, stdtrit


@dataclass(frozen=True)
class HistoryConfig:
    window_s: float = 0.5  # integration window ΔT
    regressor_filter_s: float = 0.1  # low-pass time constant on the interval increments
    size: int = 20  # N windows in the stack
    selection: str = "max_min_eig"  # or "fifo"
    max_age_s: float = 60.0
    flush_ratio: float = 3.0
    flush_min: float = 0.03  # of the RMS prediction: the mass regression's (weight) scale
    # The inertia regression's: its windows' prediction is mostly the thrust's lever arm
    # through the centre-of-mass offset (f c ΔT, ten times J ΔΩ), so 3 % of it let a motor
    # glitch's second window, 20 times the noise, through.
    flush_min_inertia: float = 3e-4
    flush_windows: int = 3
    reject_outliers: bool = True  # hold disagreeing windows out of the stack
    # The memory's time constant (s; 0: none): how long the windows that left the stack, or
    # were not selected into it, still count in its fit (module notes, "Memory"). The mass's
    # stack determines the mass to 0.1 % from its own windows; the inertia's, on a slow
    # survey with gyro noise, to 20 % (see memory_s_inertia).
    memory_s: float = 0.0
    memory_s_inertia: float = 300.0

    def for_inertia(self) -> "HistoryConfig":
        """The settings for the inertia's stack (its own floor, ``flush_min_inertia``, and
        memory, ``memory_s_inertia``)."""
        return replace(self, flush_min=self.flush_min_inertia, memory_s=self.memory_s_inertia)

    def __post_init__(self) -> None:
        if self.window_s <= 0.0 or self.size < 1 or self.max_age_s <= 0.0:
            raise ValueError("history: window_s, size and max_age_s must be positive")
        if self.regressor_filter_s < 0.0:
            raise ValueError("history: regressor_filter_s must be >= 0 (0: no filter)")
        if self.memory_s < 0.0 or self.memory_s_inertia < 0.0:
            raise ValueError("history: memory_s and memory_s_inertia must be >= 0 (0: none)")
        if self.selection not in ("max_min_eig", "fifo"):
            raise ValueError(f"history: unknown selection {self.selection!r}")
        if (self.flush_windows < 1 or self.flush_ratio <= 1.0 or self.flush_min < 0.0
                or self.flush_min_inertia < 0.0):
            raise ValueError("history: flush_windows >= 1, flush_ratio > 1, flush_min >= 0")


@njit(cache=True)
def lambda_min(s):
    if s.shape[0] == 1:
        return s[0, 0]
    return np.linalg.eigvalsh(s)[0]


def _drop_worst(ys: np.ndarray, bs: np.ndarray, times: np.ndarray, count: int,
                config: HistoryConfig) -> int:
    """Drop, in place, the stack's worst window if the rest reject it (its slot takes the
    last window's, the last slot cleared); 1 if one was dropped, else 0."""
    worst, score = worst_window(ys, bs, count, config.flush_ratio, config.flush_min)
    if not score > 1.0:  # (a NaN score drops nothing)
        return 0
    last = count - 1
    ys[worst], bs[worst], times[worst] = ys[last], bs[last], times[last]
    ys[last], bs[last], times[last] = 0.0, 0.0, -np.inf
    return 1


@njit(cache=True)
def _sums(ys, bs, count):
    p = ys.shape[2]
    s_yy = np.zeros((p, p))
    s_yb = np.zeros(p)
    s_bb = 0.0
    for j in range(count):
        y = ys[j]
        s_yy += y.T @ y
        s_yb += y.T @ bs[j]
        s_bb += bs[j] @ bs[j]
    return s_yy, s_yb, s_bb


# An entry older than max_age_s gives way to a new window only if the stack keeps this much
# of its information (λ_min) without it: ageing must not trade an informative stack for a
# hover's on an unchanged vehicle (a change is the disagreement test's to find).
AGED_KEEP_FRACTION = 0.9
# A full stack's disagreeing streak is a change (a restart) only if each of its windows is
# this many times the threshold: a pickup's are 10-10⁴ times it. A streak barely over it
# (1.1-1.4 times, a noise-free Crazyflie figure-eight at 384 s, nothing changed) enters the
# stack as a young stack's does: restarted, the stack's trust was nil until it held 12
# windows again and the gradient terms alone took J_xx 66 % off for 5 s. So does a streak
# whose every window outweighs the stack (outlier_score's infinite score: the stack cannot
# judge them, which says the motion is new, not that the vehicle changed). Such a streak is
# held out, the stack keeping its memory, until one of its windows is judged (a finite
# score: decisive or marginal as above) or it has lasted UNJUDGED_STREAK_WINDOWS (then the
# motion is new for good, and the stack restarts on it, as any streak used to); a window
# that agrees ends it, and its windows are dropped as an event's. The three windows of a
# 0.1 s gust of 0.4 g and its recovery restarted seed 000's inertia stack in a waypoint
# loop, and the young stack's fit through the next gust took J_xx 17.7 % off (outliers.md;
# 0.1 % with outlier rejection off). A pickup's windows after the first are judged once the
# vehicle flies quietly again, and disagree decisively: let in instead, the windows of a
# +10 % Crazyflie pickup the mass's stack had missed crashed 2 of the campaign's 200.
DECISIVE_STREAK_RATIO = 2.0
UNJUDGED_STREAK_WINDOWS = 8


@njit(cache=True)
def information(s, primary):
    """What the selection maximises: ``λ_min`` of the information on the first ``primary``
    parameters given the others, the Schur complement ``S̄ = S_αα − S_αν S_νν⁻¹ S_να``
    (``S`` itself when ``primary`` covers them all). On the whole ``S`` the smallest
    eigenvalue is whichever direction is smallest in its own units: with the motor lag's
    and the thrust curve's columns among the inertia's nuisances (kg m² s, a fraction) it
    was theirs, or the yaw lag's and yaw damping's nearly collinear pair (normalised
    ``λ_min`` 4e-4), and the stack kept the windows that told those apart instead of the
    inertia. ``S_νν`` carries partial_fit's 1e-6 relative ridge, for nuisances no window has
    excited yet."""
    p = s.shape[0]
    if primary >= p:
        return lambda_min(s)
    s_nn = s[primary:, primary:].copy()
    for i in range(p - primary):
        s_nn[i, i] = s_nn[i, i] * (1.0 + 1e-6) + 1e-300
    n = np.linalg.solve(s_nn, np.ascontiguousarray(s[primary:, :primary]))
    return lambda_min(s[:primary, :primary] - np.ascontiguousarray(s[:primary, primary:]) @ n)


@njit(cache=True)
def _choose_slot(ys, times, count, y_new, t_new, s_yy, max_age, fifo, primary):
    """Index to write ``y_new`` into, or -1 to discard it."""
    n = ys.shape[0]
    if count < n:
        return count
    oldest = 0
    for j in range(n):
        if times[j] < times[oldest]:
            oldest = j
    if fifo:
        return oldest
    new_term = y_new.T @ y_new
    lam_now = information(s_yy, primary)
    if t_new - times[oldest] > max_age and information(
            s_yy - ys[oldest].T @ ys[oldest] + new_term, primary) >= AGED_KEEP_FRACTION * lam_now:
        return oldest
    best, best_lam = -1, lam_now
    for j in range(n):
        lam = information(s_yy - ys[j].T @ ys[j] + new_term, primary)
        if lam > best_lam * (1.0 + 1e-12):
            best, best_lam = j, lam
    return best


@njit(cache=True)
def outlier_score(ys, bs, count, skip, y, b, ratio, floor):
    """How far the window ``(y, b)`` is from the fit of the stack's windows other than
    ``skip`` (−1: all of them), as a multiple of the threshold: above 1 it disagrees.

    The threshold is ``max(ratio × ρ √(1 + h/k), floor × π)``, with ``ρ`` those windows' RMS
    residual at their least-squares θ (per window, for its degrees of freedom), ``h`` the
    window's leverage ``tr(y S⁻¹ yᵀ)`` (a prediction interval, not only the noise: the
    externally studentised residual) and ``π`` their RMS prediction ``‖y_j θ‖``. 0 when
    those windows cannot judge: fewer equations than twice the parameters (a stack that just
    determines θ fits itself exactly and would call every new window an outlier). ``inf``
    (it disagrees) when the window's leverage exceeds ``k`` times its windows: it alone
    outweighs them in some direction (one they have not excited has a leverage of 1e9, the
    fit's scaled ridge, below) and they cannot judge it."""
    grams, crosses = _window_products(ys, bs, count)
    return _score(grams, crosses, ys, bs, count, skip, y, b, ratio, floor, 1.0)


@njit(cache=True)
def _window_products(ys, bs, count):
    """Each window's ``yᵀy`` and ``yᵀb``: the terms of the stack's sums, computed once for
    the many sums over all windows but one that :func:`worst_window` needs."""
    p = ys.shape[2]
    grams = np.empty((count, p, p))
    crosses = np.empty((count, p))
    for j in range(count):
        grams[j] = ys[j].T @ ys[j]
        crosses[j] = ys[j].T @ bs[j]
    return grams, crosses


@njit(cache=True)
def _score(grams, crosses, ys, bs, count, skip, y, b, ratio, floor, leverage_max):
    """:func:`outlier_score` from the windows' products (summed in window order, as the
    stack's sums are), with the leverage limit ``leverage_max`` (of ``k`` times the windows
    used; ``inf`` for :func:`worst_window`, where a window that alone determines a direction
    is the stack's information, not a window to drop)."""
    k, p = ys.shape[1], ys.shape[2]
    s_yy = np.zeros((p, p))
    s_yb = np.zeros(p)
    used = 0
    for j in range(count):
        if j != skip:
            s_yy += grams[j]
            s_yb += crosses[j]
            used += 1
    if used * k < 2 * p:
        return 0.0
    # The fit in units that make S's diagonal one, with a 1e-9 ridge there: the columns'
    # scales differ by ten orders (the mass's g ΔT, the thrust curve's spread term), and on
    # S itself a test for a singular stack (λ_min below 1e-12 of the trace) held every
    # window of a Crazyflie's mass stack "undetermined", so its change detection never ran.
    # A direction no window has excited stays at zero, and a new window that moves along it
    # has a leverage of 1e9: it is not judged, as it cannot be.
    scale = np.empty(p)
    for i in range(p):
        scale[i] = 1.0 / np.sqrt(s_yy[i, i]) if s_yy[i, i] > 0.0 else 1.0
    s_scaled = s_yy * np.outer(scale, scale)
    for i in range(p):
        s_scaled[i, i] += 1e-9
    theta = scale * np.linalg.solve(s_scaled, scale * s_yb)
    num = 0.0
    den = 0.0
    for j in range(count):
        if j != skip:
            pred = ys[j] @ theta
            r = bs[j] - pred
            num += r @ r
            den += pred @ pred
    # The spread a new window's residual has when it agrees: the windows' own noise plus
    # what their fit does not know in the window's direction (its leverage y S⁻¹ yᵀ). A
    # stack that determines θ poorly (a few early windows) predicts new kinds of motion
    # poorly; without the leverage it called every new window an outlier and never learnt.
    y_scaled = y * scale
    leverage = np.trace(y_scaled @ np.linalg.solve(s_scaled, np.ascontiguousarray(y_scaled.T)))
    noise = np.sqrt(num / (used - p / k) * (1.0 + leverage / k))
    if leverage > leverage_max * k * used:
        return np.inf
    threshold = max(ratio * noise, floor * np.sqrt(den / used))
    if threshold <= 0.0:
        return 0.0
    r_new = b - y @ theta
    return np.sqrt(r_new @ r_new) / threshold


@njit(cache=True)
def worst_window(ys, bs, count, ratio, floor):
    """The stack's window that disagrees most with the fit of the others, and its score."""
    grams, crosses = _window_products(ys, bs, count)
    worst, worst_score = -1, 0.0
    for j in range(count):
        score = _score(grams, crosses, ys, bs, count, j, ys[j], bs[j], ratio, floor, np.inf)
        if score > worst_score:
            worst, worst_score = j, score
    return worst, worst_score


# No estimate is reported as known better than this fraction of its value: a noise-free
# simulated mass regression gives standard errors of 1e-12 and errors of 1e-11 (round-off),
# and no real vehicle's data resolve a mass finer than its ESCs' command steps (DShot: 2000,
# 5e-4 of full throttle).
# The model's own accuracy, below which no stack's statistics can vouch for an estimate: the
# regressions' rigid body, first-order rotors and belief's thrust curve are not the vehicle
# to better than this. Measured on the noise-free 30-minute flights
# (tools/reproduce/long_flight.py, docs/results/long_flights.md), where the residuals say
# almost nothing: worst errors after the first minute 0.08 % of the mass and 1.5 % of an
# inertia axis (a Crazyflie's slow survey, whose stack's standard error was 0.01 %).
MASS_SPREAD_FLOOR_RELATIVE = 1e-3
INERTIA_SPREAD_FLOOR_RELATIVE = 1e-2
# [m, Jxx, Jyy, Jzz], the order of Controller.uncertainty_vector.
SPREAD_FLOOR_RELATIVE = np.array([MASS_SPREAD_FLOOR_RELATIVE]
                                 + [INERTIA_SPREAD_FLOOR_RELATIVE] * 3)


# The reported band: ±3 reported spreads is the two-sided 99.73 % interval.
BAND_SIGMAS = 3.0
_BAND_PROBABILITY = float(ndtr(BAND_SIGMAS))


def student_scale(dof: float) -> float:
    """How much wider the ``BAND_SIGMAS`` interval of an estimate is when its standard error
    comes from a residual variance of ``dof`` degrees of freedom than when it is known:
    ``t⁻¹(Φ(3), dof) / 3`` (Student's t; 1 for infinite ``dof``). A restarted inertia stack
    of 11 windows (33 equations, 16 parameters) has 17: 1.18. The pickup campaign's ICL
    errors (397,734 samples from 15 s after each pickup on, of stacks the pickup restarted)
    fell outside ±3 spreads in 1.02 % of the samples with the normal band, 0.88 % with
    this one (docs/results/pickup.md)."""
    if not dof > 0.0:
        return math.inf
    if not math.isfinite(dof):
        return 1.0
    return float(stdtrit(dof, _BAND_PROBABILITY)) / BAND_SIGMAS


def reported_spread(theta: np.ndarray, sigma: np.ndarray, theta_ls: np.ndarray,
                    floor_relative: np.ndarray | float,
                    scale: np.ndarray | float = 1.0) -> np.ndarray:
    """The 1-sigma spread reported with an adaptive estimate ``θ``: ``√((s σ)² + (θ − θ̂)² +
    (f θ)²)``, the stack's standard error ``σ`` of its least-squares value ``θ̂`` (its band
    widened by ``s``, ``scale``: :func:`student_scale` of the stack's residual degrees of
    freedom, so that ±3 spreads is the 99.73 % interval), widened by
    how far the adaptive law's estimate still is from that value (after a change the law
    takes seconds to reach what the restarted stack already says; its estimate is not better
    known than that distance), and at least ``f`` (``floor_relative``, per parameter: the
    model's accuracy, :data:`SPREAD_FLOOR_RELATIVE`) of the value. ``inf`` where the stack
    does not determine the parameter."""
    band = scale * sigma
    return np.sqrt(band * band + (theta - theta_ls) ** 2 + (floor_relative * theta) ** 2)


@dataclass(frozen=True)
class HistoryStack:
    """Recorded windows for one regression ``b = y θ`` (``y``: k×p). Immutable: :meth:`offer`
    returns a new stack, so a controller state holding one can be saved and restored."""

    ys: np.ndarray  # (N, k, p)
    bs: np.ndarray  # (N, k)
    times: np.ndarray  # (N,) window end times, s
    count: int
    recent_ys: np.ndarray  # the last flush_windows windows, newest last
    recent_bs: np.ndarray
    recent_times: np.ndarray
    recent_count: int
    disagreeing: int  # consecutive windows that disagree with the stack
    s_yy: np.ndarray  # Σ yᵀy (p×p)
    s_yb: np.ndarray  # Σ yᵀb (p)
    flushes: int = 0
    outliers: int = 0  # windows dropped from the stack as outliers (held-out ones not counted)
    s_bb: float = 0.0  # Σ bᵀb
    # The memory (module notes): the same sums over the windows that agreed with the stack
    # and are not in it, each weighted e^(−age/memory_s); None while empty.
    memory_yy: np.ndarray | None = None
    memory_yb: np.ndarray | None = None
    memory_bb: float = 0.0
    memory_equations: float = 0.0  # their equations (k per window), weighted alike
    memory_t_s: float = -math.inf  # when the weights were last brought up to date
    memory_from_s: float = -math.inf  # when it was last forgotten: older windows are not its
    # Windows still to come for which a disagreeing streak restarts the stack although its
    # regression does not detect change itself (:meth:`suspected`).
    watching: int = 0
    # The parameters the selection keeps the stack informative about (the first ``primary``;
    # the rest are nuisances, :func:`information`); all of them if 0.
    primary: int = 0
    # The centre of partial_fit's prior on the nuisances (None: zero): the controller's
    # estimate of them when the stack last restarted (ICLController._offer).
    nuisance_mean: np.ndarray | None = None
    streak_score: float = math.inf  # the smallest score of the current disagreeing streak

    @classmethod
    def empty(cls, config: HistoryConfig, k: int, p: int, primary: int = 0) -> "HistoryStack":
        """An empty stack for windows of ``k`` equations in ``p`` parameters, its selection
        for the first ``primary`` of them (all if 0)."""
        n, r = config.size, config.flush_windows
        return cls(np.zeros((n, k, p)), np.zeros((n, k)), np.full(n, -np.inf), 0,
                   np.zeros((r, k, p)), np.zeros((r, k)), np.zeros(r), 0, 0,
                   np.zeros((p, p)), np.zeros(p), primary=primary)

    @cached_property  # the stack is immutable; estimates are read every control step
    def excitation(self) -> float:
        """``λ_min(Σ yᵀy)``: zero until the stack determines every parameter."""
        return float(lambda_min(self.s_yy)) if self.count else 0.0

    @cached_property
    def info_yy(self) -> np.ndarray:
        """``Σ yᵀy`` over the stack and its memory: the information the fits use."""
        return self.s_yy if self.memory_yy is None else self.s_yy + self.memory_yy

    @cached_property
    def info_yb(self) -> np.ndarray:
        """``Σ yᵀb`` over the stack and its memory."""
        return self.s_yb if self.memory_yb is None else self.s_yb + self.memory_yb

    @cached_property
    def residual_dof(self) -> float:
        """The residual variance's degrees of freedom: the equations of the stack and its
        (weighted) memory less the parameters."""
        k, p = self.ys.shape[1], self.ys.shape[2]
        return self.count * k + self.memory_equations - p

    @cached_property
    def band_scale(self) -> float:
        """:func:`student_scale` of :attr:`residual_dof` (the reported spreads' widening)."""
        return student_scale(self.residual_dof)

    @cached_property  # read by every estimate's spread
    def _residual_variance(self) -> float:
        p = self.ys.shape[2]
        dof = self.residual_dof
        # Not before twice as many equations as parameters (as outlier_score): with fewer
        # the fit absorbs what the model leaves out and the variance is a chi-square of one
        # or two degrees of freedom. A slow-motor Crazyflie's inertia stack of 4 windows
        # (12 equations, 11 parameters) gave σ² = 3.5e-17, 1e-5 of the next window's: its
        # standard errors of 1 % trusted a fit with J_xx negative, the ridge σ²/prior² did
        # not hold it, and the vehicle crashed 0.9 s later.
        if dof < p:
            return math.inf
        theta = np.linalg.lstsq(self.info_yy, self.info_yb, rcond=1e-12)[0]
        return max(self.s_bb + self.memory_bb - float(theta @ self.info_yb), 0.0) / dof

    def residual_variance(self) -> float:
        """The residual variance per equation of the stack and its memory at their
        least-squares θ (``inf`` until they hold twice as many equations as parameters)."""
        return self._residual_variance

    def partial_fit(self, k: int, prior_std: float | None = None,
                    nuisance_std: np.ndarray | None = None
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """For ``θ = [α (k values), ν (the rest)]``: ``ν̂(α) = ν₀ − N α``, the stack's least-squares
        nuisance values given α (a 1e-6 relative ridge on S_νν's diagonal, for a stack that
        does not yet determine them), and ``(S̄ + δI)⁻¹`` with ``S̄ = S_αα − S_αν N`` the reduced
        information matrix. ``δ`` is 0.1 % of S̄'s mean eigenvalue, or with ``prior_std`` (the
        spread of α believed before any data) ``σ²/prior_std²`` if larger, ``σ²`` the stack's
        residual variance: the ridge of a Gaussian prior on α around the current estimate.
        Directions the stack determines no better than the noise then barely move, instead
        of being driven by it (the inverse of a nearly singular S̄ amplified noise from the
        first hover windows into bound-to-bound jumps of the inertia); a stack with fewer
        equations than twice the parameters gives zero. ``nuisance_std`` (one spread per ν,
        about :attr:`nuisance_mean`, zero if None) puts the same prior on ν:
        ``σ²/nuisance_std²`` on S_νν's diagonal, so that ν̂ stays near that centre until the
        stack determines it (at it, ν̂ = centre, while σ² is unknown): fitted from the
        first two windows with a motor lag model 1.9x too slow, a 30 g quad's
        centre-of-mass estimate jumped 3 mm and its compensation crashed the vehicle.
        Computed once per stack (the stack is immutable; the controllers ask every step)."""
        key = f"_partial_{k}_{prior_std}_{None if nuisance_std is None else nuisance_std.tobytes()}"
        if key not in self.__dict__:
            s_yy, s_yb = self.info_yy, self.info_yb
            s_nn = s_yy[k:, k:].copy()
            s_nn[np.diag_indices_from(s_nn)] *= 1.0 + 1e-6
            s_nn[np.diag_indices_from(s_nn)] += 1e-300
            cross = s_yb[k:]
            if nuisance_std is not None:
                mean = (np.zeros(s_yy.shape[0] - k) if self.nuisance_mean is None
                        else self.nuisance_mean)
                variance = self.residual_variance()
                if not math.isfinite(variance):
                    self.__dict__[key] = (mean.copy(), np.zeros((mean.size, k)),
                                          np.zeros((k, k)))
                    return self.__dict__[key]
                ridge = variance / nuisance_std ** 2
                s_nn[np.diag_indices_from(s_nn)] += ridge
                cross = cross + ridge * mean
            nu0 = np.linalg.solve(s_nn, cross)
            n = np.linalg.solve(s_nn, s_yy[k:, :k])
            s_bar = s_yy[:k, :k] - s_yy[:k, k:] @ n
            delta = 1e-3 * np.trace(s_bar) / k
            if prior_std is not None:
                delta = max(delta, self.residual_variance() / prior_std ** 2)
            s_bar_inv = (np.linalg.inv(s_bar + delta * np.eye(k))
                         if 0.0 < delta < math.inf else np.zeros((k, k)))
            self.__dict__[key] = (nu0, np.ascontiguousarray(n), s_bar_inv)
        return self.__dict__[key]

    def standard_errors(self, k: int, prior_std: float | None = None,
                        nuisance_std: np.ndarray | None = None) -> np.ndarray:
        """The standard errors of the stack's least-squares values of its first ``k``
        parameters given the others: ``σ √diag((S̄ + δI)⁻¹)``, ``σ²`` the residual variance
        per equation, ``S̄`` and ``δ`` as in :meth:`partial_fit`; ``inf`` while the stack has
        fewer equations than twice the parameters."""
        key = f"_errors_{k}_{prior_std}_{None if nuisance_std is None else nuisance_std.tobytes()}"
        if key not in self.__dict__:
            variance = self.residual_variance()
            if not math.isfinite(variance):
                self.__dict__[key] = np.full(k, np.inf)
            else:
                s_bar_inv = self.partial_fit(k, prior_std, nuisance_std)[2]
                self.__dict__[key] = np.sqrt(variance * np.maximum(np.diag(s_bar_inv), 0.0))
        return self.__dict__[key]

    def least_squares(self, k: int, prior_std: float | None = None,
                      nuisance_std: np.ndarray | None = None,
                      around: np.ndarray | None = None) -> np.ndarray:
        """The stack's least-squares values of its first ``k`` parameters, the nuisance ones
        eliminated as in :meth:`partial_fit` (``S_αα α + S_αν ν = S_αb`` with ``ν = ν₀ − N α``
        gives ``S̄ α = r``, ``r = S_αb − S_αν ν₀``), under the ridge ``δ`` about ``around``
        (zeros if not given): ``α̂ = a + (S̄ + δI)⁻¹ (r − S̄ a)``. Directions the stack
        determines come out at its fit whatever ``a``; the others stay near ``a``. ``a``
        where the stack determines nothing (fewer equations than twice the parameters)."""
        a = np.zeros(k) if around is None else np.asarray(around, dtype=float)
        s_bar, r, s_bar_inv = self.reduced_system(k, prior_std, nuisance_std)
        return a + s_bar_inv @ (r - s_bar @ a)

    def reduced_system(self, k: int, prior_std: float | None = None,
                       nuisance_std: np.ndarray | None = None
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(S̄, r, (S̄ + δI)⁻¹)`` of :meth:`least_squares`, computed once per stack."""
        key = f"_reduced_{k}_{prior_std}_{None if nuisance_std is None else nuisance_std.tobytes()}"
        if key not in self.__dict__:
            nu0, n, s_bar_inv = self.partial_fit(k, prior_std, nuisance_std)
            s_yy, s_yb = self.info_yy, self.info_yb
            self.__dict__[key] = (s_yy[:k, :k] - s_yy[:k, k:] @ n,
                                  s_yb[:k] - s_yy[:k, k:] @ nu0, s_bar_inv)
        return self.__dict__[key]

    def information_inverse(self) -> float:
        """``(S₀₀ (1 + 10⁻³))⁻¹``, the inverse of the first parameter's (the mass's) own
        information ``Σ y₀ᵀy₀``, 0 while the stack is empty. Its own, not its Schur
        complement given the other parameters: until the stack determines those (two
        windows do not determine six parameters) the complement is near zero, and its
        inverse gave a normalised gain 1e5 times the full stack's and a crash."""
        return 1.0 / (self.info_yy[0, 0] * (1.0 + 1e-3)) if self.count else 0.0

    def restarted(self, config: HistoryConfig) -> "HistoryStack":
        """The stack holding only its most recent windows (after a detected change), less the
        oldest of them: the first window to disagree began before the change (unless it fell
        on a window boundary) and mixes two vehicles. One such window of an off-centre
        payload's moment outweighed the inertia's whole signal."""
        r, n = config.flush_windows, config.size
        keep = max(min(self.recent_count, n) - 1, 0)
        ys = np.zeros_like(self.ys)
        bs = np.zeros_like(self.bs)
        times = np.full(n, -np.inf)
        ys[:keep] = self.recent_ys[r - keep:]
        bs[:keep] = self.recent_bs[r - keep:]
        times[:keep] = self.recent_times[r - keep:]
        s_yy, s_yb, s_bb = _sums(ys, bs, keep)
        return HistoryStack(ys, bs, times, keep, self.recent_ys, self.recent_bs,
                            self.recent_times, self.recent_count, 0, s_yy, s_yb,
                            self.flushes + 1, self.outliers, s_bb, primary=self.primary,
                            nuisance_mean=self.nuisance_mean)

    def suspected(self, config: HistoryConfig) -> "HistoryStack":
        """The stack after another regression of the same vehicle detected a change (the
        mass's, for the inertia's stack): restarted (:meth:`restarted`) if its own latest
        window disagreed too or it could not yet judge; otherwise kept whole, memory and
        all, and for its next ``2 flush_windows`` windows a disagreeing streak restarts it as
        a change would (module notes, "Outliers and change")."""
        if self.disagreeing > 0 or self.count < config.flush_windows:
            return self.restarted(config)
        return replace(self, watching=2 * config.flush_windows)

    def offer(self, y: np.ndarray, b: np.ndarray, t_s: float, config: HistoryConfig,
              detect_change: bool = True) -> tuple["HistoryStack", bool]:
        """The stack after a completed window ``(y, b)`` ending at ``t_s``, and whether it
        concluded that the vehicle changed (then the stack restarts from recent windows).
        ``detect_change``: whether a streak of a stack that is not yet full is a change too
        (a full stack's decisive one always is, DECISIVE_STREAK_RATIO; module notes, "Outliers
        and change")."""
        r = config.flush_windows
        recent_ys, recent_bs, recent_times, recent_count = self._recent_with(y, b, t_s, r)

        disagreeing, streak_score = 0, math.inf
        if self.count >= r:
            score = outlier_score(self.ys, self.bs, self.count, -1, y, b, config.flush_ratio,
                                  config.flush_min)
            disagreeing = self.disagreeing + 1 if score > 1.0 else 0
            streak_score = min(self.streak_score, score) if disagreeing else math.inf
        # A full stack's decisive streak is a change whatever the regression (module notes);
        # one whose every window outweighs the stack (an infinite score) is not judged yet:
        # held out until a window is judged or it has lasted UNJUDGED_STREAK_WINDOWS.
        full = self.count == self.ys.shape[0]
        judged = streak_score < math.inf
        decisive = full and (streak_score >= DECISIVE_STREAK_RATIO if judged
                             else disagreeing >= UNJUDGED_STREAK_WINDOWS)
        change = (detect_change or self.watching > 0 or decisive) and disagreeing >= r
        memory = self._memory_at(t_s, config.memory_s, disagreeing >= r and (change or judged))
        moved = replace(self, recent_ys=recent_ys, recent_bs=recent_bs,
                        recent_times=recent_times, recent_count=recent_count,
                        disagreeing=disagreeing, watching=max(self.watching - 1, 0),
                        streak_score=streak_score, **memory)
        if change:
            return moved.restarted(config), True
        if config.reject_outliers and (0 < disagreeing < r
                                       or (full and disagreeing and not judged)):
            return moved, False  # held out until the streak decides (see the module's notes)

        slot = _choose_slot(self.ys, self.times, self.count, y, t_s, self.s_yy,
                            config.max_age_s, config.selection == "fifo",
                            self.primary or self.s_yy.shape[0])
        if slot < 0:  # not selected: remembered
            return replace(moved, **_remembering(memory, config.memory_s, y, b)), False
        if slot < self.count and self.times[slot] >= memory["memory_from_s"]:
            # The window it replaces: remembered, unless it was of the vehicle forgotten.
            memory = _remembering(memory, config.memory_s, self.ys[slot], self.bs[slot])
        ys, bs, times = self.ys.copy(), self.bs.copy(), self.times.copy()
        ys[slot], bs[slot], times[slot] = y, b, t_s
        count = max(self.count, slot + 1)
        outliers = self.outliers
        if config.reject_outliers and count > r and disagreeing < r:
            # What entered while the stack could not judge (right after a restart, when a
            # ground touch or a knock looks like any other window) is found once it can.
            dropped = _drop_worst(ys, bs, times, count, config)
            count, outliers = count - dropped, outliers + dropped
        s_yy, s_yb, s_bb = _sums(ys, bs, count)
        return HistoryStack(ys, bs, times, count, recent_ys, recent_bs, recent_times,
                            recent_count, disagreeing, s_yy, s_yb, self.flushes,
                            outliers, s_bb, **memory, watching=moved.watching,
                            primary=self.primary, nuisance_mean=self.nuisance_mean,
                            streak_score=streak_score), False

    def _recent_with(self, y: np.ndarray, b: np.ndarray, t_s: float, r: int) -> tuple:
        """The last ``r`` windows with ``(y, b)`` at ``t_s`` the newest, and their count."""
        recent_ys = np.roll(self.recent_ys, -1, axis=0)
        recent_bs = np.roll(self.recent_bs, -1, axis=0)
        recent_times = np.roll(self.recent_times, -1)
        recent_ys[-1], recent_bs[-1], recent_times[-1] = y, b, t_s
        return recent_ys, recent_bs, recent_times, min(self.recent_count + 1, r)

    def _memory_at(self, t_s: float, memory_s: float, forget: bool) -> dict:
        """The memory's fields with its weights brought to ``t_s`` (empty if ``forget``: a
        streak of disagreeing windows says the vehicle is no longer the one remembered)."""
        since = t_s if forget else self.memory_from_s
        if forget or memory_s <= 0.0 or self.memory_yy is None:
            return {"memory_yy": None, "memory_yb": None, "memory_bb": 0.0,
                    "memory_equations": 0.0, "memory_t_s": t_s, "memory_from_s": since}
        w = math.exp(-max(t_s - self.memory_t_s, 0.0) / memory_s)
        return {"memory_yy": w * self.memory_yy, "memory_yb": w * self.memory_yb,
                "memory_bb": w * self.memory_bb,
                "memory_equations": w * self.memory_equations, "memory_t_s": t_s,
                "memory_from_s": since}


def _remembering(memory: dict, memory_s: float, y: np.ndarray, b: np.ndarray) -> dict:
    """``memory`` (fields of :meth:`HistoryStack._memory_at`) with the window ``(y, b)``."""
    if memory_s <= 0.0:
        return memory
    p = y.shape[1]
    yy = np.zeros((p, p)) if memory["memory_yy"] is None else memory["memory_yy"]
    yb = np.zeros(p) if memory["memory_yb"] is None else memory["memory_yb"]
    return {**memory, "memory_yy": yy + y.T @ y, "memory_yb": yb + y.T @ b,
            "memory_bb": memory["memory_bb"] + float(b @ b),
            "memory_equations": memory["memory_equations"] + y.shape[0]}
