"""Adaptive geometric control with integral concurrent learning (ICL) of mass and inertia.

Source: seed 000 (000_20be0519f5f64a73.txt, "Controller Design" and "Estimator of the
Angular Velocity"; clean equations in shared/reference/seed-notes.md). NED, body FRD,
``m v̇ = m g e3 − f R e3``, ``J Ω̇ + Ω × JΩ = M``, ``θ_m = m``, ``θ_J = [J_xx, J_yy, J_zz]``,
``θ̃ = θ − θ̂``.

Control (seed, "Translational/Rotational Controller"):

    f = (k_x e_x + k_v e_v + Y_m θ̂_m) · R e3,        Y_m = [−ẍ_d1, −ẍ_d2, g − ẍ_d3]ᵀ
    M = −k_R e_R − k_Ω e_Ω − Y_J θ̂_J

``Y_J`` is derived so that ``Y_J θ_J = J Ω̄ − Ω × JΩ`` for diagonal J, with
``Ω̄ = hat(Ω) RᵀR_d Ω_d − RᵀR_d Ω̇_d``; then with ``θ̂_J = θ_J`` the moment is exactly Lee's
``−k_R e_R − k_Ω e_Ω + Ω × JΩ − J Ω̄`` (the geometric controller):

    Y_J = [[Ω̄₁,  Ω₂Ω₃, −Ω₂Ω₃],
           [−Ω₁Ω₃, Ω̄₂,  Ω₁Ω₃],
           [Ω₁Ω₂, −Ω₁Ω₂, Ω̄₃ ]]        (Ω × JΩ)₁ = Ω₂Ω₃ (J_zz − J_yy), and cyclically.

Update laws (seed; the gradient sign follows from V̇ with ``m ė_v = −k_x e_x − k_v e_v + Y_m θ̃_m``
and ``J ė_Ω = −k_R e_R − k_Ω e_Ω + Y_J θ̃_J``, the seed's closed-loop error systems):

    θ̂̇_m = Γ_m Y_mᵀ (e_v + c₁ e_x) + k_cl,m Γ_m Σ_j y_m,jᵀ (F_j − y_m,j θ̂_m)
    θ̂̇_J = Γ_J Y_Jᵀ (e_Ω + c₂ e_R) + k_cl,J Γ_J Σ_j y_J,jᵀ (M̄_j − y_J,j θ̂_J)

Integrated regressors over a window [t − ΔT, t] (no accelerations needed):

    y_m = g ΔT e3 − Δv,   F = ∫ f R e3 dτ                      (f R e3 = m (g e3 − v̇))
    y_J = [[ΔΩ₁, −∫Ω₂Ω₃, ∫Ω₂Ω₃], [∫Ω₁Ω₃, ΔΩ₂, −∫Ω₁Ω₃], [−∫Ω₁Ω₂, ∫Ω₁Ω₂, ΔΩ₃]],  M̄ = ∫ M dτ

(``y_J`` integrates ``Y_J^cl``, whose product terms have the opposite signs of ``Y_J``'s.)

Discrete-time choices and every departure from the seed, each with what was measured:
docs/controllers.md, "ICL in discrete time, and where it departs from seed 000".

The compiled kernels are in :mod:`companion.control.icl_kernels`; an update runs them as one
compiled call on a state vector (:mod:`companion.control.icl_step`), Python taking over only
when a window is recorded into a history stack.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from companion.allocation import Mixer
from companion.control import icl_step as k
from companion.control.base import Controller
from companion.control.geometric import (DEFAULT_MAX_POSITION_ERROR_M, DEFAULT_MAX_TILT_RAD,
                                         SEED000_INERTIA_KG_M2, SEED000_MASS_KG,
                                         GeometricGains)
from companion.control.icl_kernels import (  # the kernels, importable from here as before
    DAMPING_MAX_PER_S, INERTIA_PRIOR_FRACTION, N_J, N_NU, N_ROT, PRODUCT_FRACTION_MAX,
    adapt_rotational, icl_law, inertia_from_parameters, offset_moment, rate_quadratics,
    rotational_increments, rotational_regressor)
from companion.estimation.force_observer import (FORCE_DEADZONE_OF_WEIGHT, FORCE_MAX_OF_WEIGHT,
                                                 FORCE_OBSERVER_LOOP_RATIO, MOMENT_DEADZONE_RAD, MOMENT_MAX_RAD,
                                                 MOMENT_OBSERVER_LOOP_RATIO, observer_rate_per_s)
from companion.estimation.history import (SPREAD_FLOOR_RELATIVE, HistoryConfig, HistoryStack,
                                         reported_spread)
from companion.estimation.mass import (DRAG_MAX_PER_KG, N_DISTURBANCE, SPREAD_PRIOR_STD,
                                       WIND_FORCE_MAX_G)
from companion.estimation.projection import project_inertia
from companion.types import (GRAVITY_M_S2, Airframe, Command, Estimates, Reference, VectorPart,
                             VehicleState)

__all__ = ["AdaptationGains", "Bounds", "Diagnostics", "ICLController", "ICLState", "MODELS",
           "DAMPING_MAX_PER_S", "INERTIA_PRIOR_FRACTION", "N_J", "N_NU", "N_ROT",
           "PRODUCT_FRACTION_MAX", "adapt_rotational", "icl_law", "inertia_from_parameters",
           "offset_moment", "rate_quadratics", "rotational_increments", "rotational_regressor"]

MODELS = ("extended", "seed")
DRAG_MAX_FRACTION_OF_KV = 0.5  # the drag estimate's bound, of the velocity gain k_v
DAMPING_MAX_FRACTION_OF_KOMEGA = 0.5  # the rate damping estimate's, of the rate gain k_Ω
GAIN_TRUST_FRACTION = 0.1  # a parameter's standard error at which the gains follow it halfway
NUISANCE_COM_PRIOR_ARMS = 0.1  # the centre-of-mass offset's prior spread, of the arm length
NUISANCE_BOUND_PRIOR = 0.5  # damping's and drag's, of their bounds
# The rotors' in-plane forces' moment coefficient h (icl_kernels.rotational_increments): its
# prior spread makes, at the Froude speed √(g L) (L six arm lengths), this much of the
# weight times an arm length: a payload's centre 5 % of an arm below the rotors with
# rotor drag of a tenth of the weight at that speed is a tenth of it.
NUISANCE_PLANE_PRIOR_OF_WEIGHT_ARM = 0.05
NUISANCE_WIND_PRIOR_G = 0.1  # a steady wind force's, of the weight
LAG_PRIOR_OF_BELIEF = 1.0  # the motor lag's error's, of the belief's time constant


@dataclass(frozen=True)
class AdaptationGains:
    gamma_m: float = 0.1  # seed 000 firmware
    gamma_j: np.ndarray = dataclasses.field(default_factory=lambda: np.full(3, 0.02))
    c1: float = 0.1  # seed 000 firmware
    c2: float = 0.1
    k_cl_m: float = 0.05  # seed model: the mass's ICL gain is k_cl_m Γ_m
    k_cl_j: np.ndarray = dataclasses.field(default_factory=lambda: np.full(3, 1000.0))
    # extended: full inertia and centre-of-mass offset, inertia ICL at rate_j; seed: the
    # published law (diagonal inertia, no offset, ICL gain k_cl_j Γ_J).
    model: str = "extended"
    rate_j: float = 2.0  # 1/s: approach to the stack's least-squares inertia (extended)
    rate_m: float = 2.0  # 1/s: approach to the stack's least-squares mass (extended)
    disturbance: bool = True  # extended: estimate and compensate drag and steady wind force
    follow_gains: bool = True  # extended: the gains follow the estimates as far as trusted
    force_observer: bool = True  # extended: hold the unexplained force (force_observer)

    def __post_init__(self) -> None:
        if self.model not in MODELS:
            raise ValueError(f"adaptation model must be one of {', '.join(MODELS)}")

    @classmethod
    def scaled_for(cls, belief: Airframe) -> "AdaptationGains":
        """The defaults, with the adaptation gains Γ_m, Γ_J in proportion to the belief's mass
        and inertia (the seed's values at its 1.16 kg): the estimates then move at the same
        relative rate, gradient and ICL terms alike, on a 30 g or a 25 kg vehicle."""
        d = cls()
        return dataclasses.replace(
            d, gamma_m=d.gamma_m * belief.mass_kg / SEED000_MASS_KG,
            gamma_j=d.gamma_j * belief.inertia_diagonal / SEED000_INERTIA_KG_M2)


@dataclass(frozen=True)
class Bounds:
    mass_kg: tuple[float, float]
    inertia_min_kg_m2: np.ndarray
    inertia_max_kg_m2: np.ndarray
    com_offset_max_m: float = math.inf  # |c_x|, |c_y| from the belief's centre of mass
    damping_max_nm_s: np.ndarray = dataclasses.field(
        default_factory=lambda: np.full(3, np.inf))  # aerodynamic rate damping, per axis
    # The inertia triangle's tolerance for J_zz's units against J_xx's and J_yy's: the
    # belief's rotor torque-to-thrust ratio k_m / k_f known within this fraction
    # (companion.estimation.projection). The actuator campaign's beliefs have k_f within
    # 20 % and k_m exact, a ratio up to 25 % off; 0.3 is that with a margin.
    yaw_unit_tolerance: float = 0.3

    @classmethod
    def around(cls, belief: Airframe) -> "Bounds":
        """Default bounds: a quarter to four times the belief's mass, a fifth to five times
        its inertia, wide enough for any payload a multirotor can lift, a centre of mass
        within half an arm of the belief's (beyond that the rotors cannot hold it level) and
        a rate damping up to DAMPING_MAX_PER_S times the inertia."""
        j = belief.inertia_diagonal
        return cls((0.25 * belief.mass_kg, 4.0 * belief.mass_kg), 0.2 * j, 5.0 * j,
                   0.5 * belief.arm_length_m, DAMPING_MAX_PER_S * j)


@dataclass(frozen=True)
class ICLState:
    """Everything the controller remembers; replaced (never mutated) by each update.

    ``x`` is the state vector of :mod:`companion.control.icl_step` (estimates, the previous
    sample, the rotors' speeds, the two regressions' filters and windows); the VectorParts
    name its parts. ``mass_stack`` and ``inertia_stack`` are the two history stacks
    (the inertia's of θ_rot = [θ_J, ν]; the seed's model: J's diagonal only)."""

    x: np.ndarray
    mass_stack: HistoryStack
    inertia_stack: HistoryStack

    def __post_init__(self) -> None:
        self.x.setflags(write=False)

    theta_m = VectorPart("x", k.X_MASS, float)
    theta_j = VectorPart("x", slice(k.X_THETA_J, k.X_THETA_J + N_J),
                         doc="[J_xx, J_yy, J_zz, J_xy, J_xz, J_yz], kg m², FRD.")
    theta_nu = VectorPart(
        "x", slice(k.X_THETA_NU, k.X_THETA_NU + N_NU),
        doc="[c_x, c_y] offset from the belief's centre of mass (m, FRD), [q] rate damping "
            "(N m s), [δ_zz] the roll and pitch rows' J_zz less the yaw row's (kg m²), [κ_M] "
            "the thrust curve's shape in the moments, [p] the motor lag's error (kg m² s), [h] "
            "the rotors' in-plane forces' moment (N s; all in "
            "icl_kernels.rotational_increments).")
    disturbance = VectorPart("x", slice(k.X_PSI, k.X_PSI + N_DISTURBANCE),
                             doc="ψ̂ = [d_x, d_y, d_z, b_N, b_E, κ] (companion.estimation.mass).")
    t_prev_s = VectorPart("x", k.X_T_PREV, float)
    last_thrust_n = VectorPart("x", k.X_LAST_THRUST, float)
    last_moment_frd_nm = VectorPart("x", slice(k.X_LAST_MOMENT, k.X_LAST_MOMENT + 3))
    omega_hat_frd_rad_s = VectorPart("x", slice(k.X_OMEGA_HAT, k.X_OMEGA_HAT + 3))


@dataclass(frozen=True)
class Diagnostics:
    """The errors of the last update (for logs and the Lyapunov check)."""

    e_x: np.ndarray
    e_v: np.ndarray
    e_r: np.ndarray
    e_omega: np.ndarray
    psi: float
    adapting: bool

    @classmethod
    def from_outputs(cls, out: np.ndarray) -> "Diagnostics":
        return cls(out[k.OUT_E_X:k.OUT_E_X + 3], out[k.OUT_E_V:k.OUT_E_V + 3],
                   out[k.OUT_E_R:k.OUT_E_R + 3], out[k.OUT_E_OMEGA:k.OUT_E_OMEGA + 3],
                   float(out[k.OUT_PSI]), bool(out[k.OUT_ADAPTING]))


_EMPTY = np.zeros(0)
_NO_FIT = (np.zeros(0), np.zeros((0, 1)))


class ICLController(Controller):
    """Seed 000's adaptive geometric controller; ``variant`` is ``icl`` or ``adaptive``."""

    kind = "icl"

    def __init__(self, belief: Airframe, gains: GeometricGains | None = None,
                 adaptation: AdaptationGains | None = None, history: HistoryConfig | None = None,
                 bounds: Bounds | None = None, rate_observer_gain: float | None = None,
                 variant: str = "icl", max_tilt_rad: float = DEFAULT_MAX_TILT_RAD,
                 max_position_error_m: float = DEFAULT_MAX_POSITION_ERROR_M) -> None:
        super().__init__(belief)
        if variant not in ("icl", "adaptive"):
            raise ValueError(f"variant must be icl or adaptive, got {variant!r}")
        if rate_observer_gain is not None and not 0.0 < rate_observer_gain <= 1.0:
            raise ValueError(f"rate observer gain must be in (0, 1], got {rate_observer_gain}")
        self.variant = variant
        self.gains = gains or GeometricGains.scaled_for(belief)
        self.adaptation = adaptation or AdaptationGains.scaled_for(belief)
        self.history = history or HistoryConfig()
        self._inertia_history = self.history.for_inertia()
        self.bounds = bounds or Bounds.around(belief)
        self.rate_observer_gain = rate_observer_gain
        self._gains = self.gains.matrix()
        self._limits = np.array([math.tan(max_tilt_rad), max_position_error_m])
        a = self.adaptation
        learn = variant == "icl"
        self._k_cl_j = np.asarray(a.k_cl_j, dtype=float) if learn else np.zeros(3)
        g = np.asarray(a.gamma_j, dtype=float)  # products: the geometric mean of their axes
        self._gamma_j = np.concatenate([g, np.sqrt([g[0] * g[1], g[0] * g[2], g[1] * g[2]])])
        self._rate_j = a.rate_j if learn else 0.0
        self._extended = a.model == "extended"  # else the seed's stack: J's diagonal columns
        self._inertia_prior_std = INERTIA_PRIOR_FRACTION * float(
            np.linalg.norm(belief.inertia_diagonal))
        self._disturbance = self._extended and a.disturbance
        self.follow_gains = self._extended and a.follow_gains
        self._p_mass = 1 + (N_DISTURBANCE if self._disturbance else 0)
        self._p_rot = N_ROT if self._extended else 3
        self._nm, self._ni = 3 * self._p_mass + 3, 3 * self._p_rot + 3
        self._mixer = Mixer(belief)
        # The mass's ICL gain: k_cl_m Γ_m (seed), or rate_m (S̄ + δ)⁻¹ per stack (extended,
        # companion.estimation.mass: the same rate on every vehicle).
        self._rate_m = a.rate_m if learn and self._extended else 0.0
        self._k_cl_gamma_m = a.k_cl_m * a.gamma_m if learn and not self._extended else 0.0
        self._prm = self._kernel_constants(learn)
        self._nu_prior_std, self._psi_prior_std = self._nuisance_priors()
        bnd = self.bounds
        self._b_alloc = np.ascontiguousarray(belief.allocation_matrix())
        self._constants = (self._b_alloc, self._gains, self._limits, self._gamma_j,
                           self._k_cl_j, bnd.inertia_min_kg_m2, bnd.inertia_max_kg_m2,
                           self._damping_max(bnd))
        self._fits: tuple = (None, None, ())  # the stacks the cached law inputs are for
        self._errors: tuple = ()  # σ and the reduced systems of those stacks
        self.wrench_source: str | None = None
        self._out: np.ndarray | None = None  # the outputs of the last update
        self._out_state: ICLState | None = None  # the state that update left
        self.state = self.initial_state(belief.mass_kg, belief.inertia_diagonal)

    def _nuisance_priors(self) -> tuple[np.ndarray, np.ndarray]:
        """The nuisance parameters' prior spreads about zero (HistoryStack.partial_fit), of
        the inertia's stack and of the mass's: a centre of mass within a tenth of an arm,
        damping and drag within half their bounds, a wind force within a tenth of the
        weight, the thrust curve's spread term within SPREAD_PRIOR_STD, the rows' J_zz
        within the yaw units' tolerance, κ_M as κ, the lag's error within the belief's lag,
        the in-plane forces' moment as NUISANCE_PLANE_PRIOR_OF_WEIGHT_ARM says."""
        belief, bnd = self.belief, self.bounds
        m = belief.motor
        q_max = self._damping_max(bnd)
        nu = np.concatenate([np.full(2, NUISANCE_COM_PRIOR_ARMS * belief.arm_length_m),
                             NUISANCE_BOUND_PRIOR * q_max,
                             [max(bnd.yaw_unit_tolerance, 1e-6) * float(belief.inertia_diagonal[2]),
                              SPREAD_PRIOR_STD],
                             LAG_PRIOR_OF_BELIEF * m.time_constant_s * belief.inertia_diagonal,
                             [NUISANCE_PLANE_PRIOR_OF_WEIGHT_ARM * belief.mass_kg * GRAVITY_M_S2
                              * belief.arm_length_m
                              / math.sqrt(6.0 * GRAVITY_M_S2 * belief.arm_length_m)]])
        psi = np.concatenate([np.full(3, NUISANCE_BOUND_PRIOR * self._prm[k.P_D_MAX]),
                              np.full(2, NUISANCE_WIND_PRIOR_G * belief.mass_kg * GRAVITY_M_S2),
                              [SPREAD_PRIOR_STD]])
        return nu, psi

    def _kernel_constants(self, learn: bool) -> np.ndarray:
        """The compiled update's constants (icl_step's ``P_*``): the belief's rotors, the
        windows, the gains and bounds of the laws, the observers' bandwidths."""
        a, belief, rate_observer_gain = self.adaptation, self.belief, self.rate_observer_gain
        m, bnd = belief.motor, self.bounds
        prm = np.zeros(k.P_SIZE)
        prm[k.P_K_F], prm[k.P_W_MIN] = m.k_f_n_s2, m.speed_min_rad_s
        prm[k.P_W_MAX], prm[k.P_TAU] = m.speed_max_rad_s, m.time_constant_s
        prm[k.P_OBSERVER_GAIN] = rate_observer_gain or 0.0
        prm[k.P_G] = GRAVITY_M_S2
        prm[k.P_FILTER_S], prm[k.P_WINDOW_S] = (self.history.regressor_filter_s,
                                                self.history.window_s)
        prm[k.P_GAMMA_M], prm[k.P_C1] = a.gamma_m, a.c1
        # The drag estimate is compensated as velocity feedback of the opposite sign to the
        # loop's k_v: bounded below half of it, so that a drag fitted from a transient (the
        # stack's first windows of a ringing flight; 0.2 N s/m on a 30 g quad whose k_v is
        # 0.09, and a fly-away) can never take more than half the loop's damping.
        prm[k.P_D_MAX] = min(DRAG_MAX_PER_KG * bnd.mass_kg[1],
                             DRAG_MAX_FRACTION_OF_KV * float(np.min(self.gains.kv)))
        prm[k.P_B_MAX] = WIND_FORCE_MAX_G * bnd.mass_kg[1] * GRAVITY_M_S2
        prm[k.P_MASS_LO], prm[k.P_MASS_HI] = bnd.mass_kg
        prm[k.P_C2], prm[k.P_RATE_J], prm[k.P_C_MAX] = a.c2, self._rate_j, bnd.com_offset_max_m
        prm[k.P_YAW_UNIT_TOL] = bnd.yaw_unit_tolerance
        prm[k.P_RECORD_MASS] = 1.0 if self._rate_m + self._k_cl_gamma_m > 0.0 else 0.0
        prm[k.P_RECORD_INERTIA] = 1.0 if learn else 0.0
        prm[k.P_EXTENDED] = 1.0 if self._extended else 0.0
        prm[k.P_DISTURBANCE] = 1.0 if self._disturbance else 0.0
        prm[k.P_MOMENT_APPLIED] = 1.0  # torque mode until told otherwise (rate mode)
        prm[k.P_BELIEF_COM:k.P_BELIEF_COM + 2] = belief.com_offset_frd_m[:2]
        prm[k.P_FOLLOW_GAINS] = 1.0 if self.follow_gains else 0.0
        prm[k.P_BELIEF_MASS] = belief.mass_kg
        prm[k.P_BELIEF_J:k.P_BELIEF_J + 3] = belief.inertia_diagonal
        if self._extended and a.force_observer:
            prm[k.P_FORCE_RATE] = observer_rate_per_s(
                math.sqrt(float(self.gains.kx[2]) / belief.mass_kg), FORCE_OBSERVER_LOOP_RATIO,
                m.time_constant_s)
            prm[k.P_FORCE_BOUNDS:k.P_FORCE_BOUNDS + 2] = (FORCE_DEADZONE_OF_WEIGHT,
                                                          FORCE_MAX_OF_WEIGHT)
            k_r = float(np.min(self.gains.kr[:2]))
            j_xy = float(np.max(belief.inertia_diagonal[:2]))
            prm[k.P_MOMENT_RATE] = observer_rate_per_s(math.sqrt(k_r / j_xy),
                                                       MOMENT_OBSERVER_LOOP_RATIO,
                                                       m.time_constant_s)
            prm[k.P_MOMENT_BOUNDS:k.P_MOMENT_BOUNDS + 2] = (k_r * MOMENT_DEADZONE_RAD,
                                                            k_r * MOMENT_MAX_RAD)
        return prm

    def _damping_max(self, bounds: Bounds) -> np.ndarray:
        """The rate damping estimate's bound: the configured one, and below half the
        attitude loop's k_Ω. The estimate is compensated as rate feedback of the opposite
        sign to k_Ω; fitted while θ̂_J is still wrong (the stack's first windows, a belief
        50 % light), it absorbed the inertia's error up to 20 J/s, more than the 8 J/s of
        damping a 30 g quad's loop has with 88 ms motors, and the vehicle flew away."""
        return np.ascontiguousarray(np.minimum(
            np.asarray(bounds.damping_max_nm_s, dtype=float),
            DAMPING_MAX_FRACTION_OF_KOMEGA * np.asarray(self.gains.komega, dtype=float)))

    @property
    def moment_applied(self) -> bool:  # type: ignore[override]
        return self._prm[k.P_MOMENT_APPLIED] != 0.0

    @moment_applied.setter
    def moment_applied(self, value: bool) -> None:
        self._prm[k.P_MOMENT_APPLIED] = 1.0 if value else 0.0

    @property
    def diagnostics(self) -> Diagnostics | None:
        """The errors of the last update (None before the first)."""
        return None if self._out is None else Diagnostics.from_outputs(self._out)

    # -- estimates: reset and warm start --------------------------------------------------
    def initial_state(self, mass_kg: float, inertia_diag: np.ndarray) -> ICLState:
        """A fresh state with the given estimates (projected onto the bounds), empty stacks."""
        b = self.bounds
        n = self.belief.rotor_count
        x = np.zeros(k.state_size(n, self._nm, self._ni))
        mass = min(max(float(mass_kg), b.mass_kg[0]), b.mass_kg[1])
        x[k.X_MASS] = mass
        x[k.X_THETA_J:k.X_THETA_J + 3] = project_inertia(np.asarray(inertia_diag, dtype=float),
                                                         b.inertia_min_kg_m2, b.inertia_max_kg_m2,
                                                         b.yaw_unit_tolerance)
        speeds = k.offsets(n, self._nm, self._ni)[0]
        x[speeds:speeds + n] = math.sqrt(mass * GRAVITY_M_S2 / n / self.belief.motor.k_f_n_s2)
        for start, size in ((k.X_OMEGA_HAT, 3), (k.X_OMEGA_PREV, 3), (k.X_QUAD_PREV, 6),
                            (k.X_T_PREV, 1), (k.X_V_PREV, 3), (k.X_B3_PREV, 3),
                            (k.X_WDOT_LAGGED, 3)):
            x[start:start + size] = np.nan
        x[k.X_LAST_THRUST] = mass * GRAVITY_M_S2
        return ICLState(x, HistoryStack.empty(self.history, 3, self._p_mass),
                        HistoryStack.empty(self._inertia_history, 3, self._p_rot, N_J))

    def reset(self, mass_kg: float | None = None, inertia_diag: np.ndarray | None = None) -> None:
        """Start estimating again from the given values (default: the belief; the centre of
        mass the belief's), forgetting the recorded data: after a known change of vehicle,
        or to warm-start from a saved run."""
        self.state = self.initial_state(
            self.belief.mass_kg if mass_kg is None else mass_kg,
            self.belief.inertia_diagonal if inertia_diag is None else inertia_diag)

    def estimates(self) -> Estimates:
        s = self.state
        extended = self._extended
        f_dist = None
        if self._disturbance and self._out is not None:
            f_dist = self._out[k.OUT_F_DIST:k.OUT_F_DIST + 3].copy()
        sd = self.uncertainty_vector()
        determined = np.isfinite(sd)
        return Estimates(mass_kg=s.theta_m, inertia_kg_m2=s.theta_j[:3].copy(),
                         mass_sd_kg=float(sd[0]) if determined[0] else None,
                         inertia_sd_kg_m2=sd[1:].copy() if determined[1:].all() else None,
                         excitation_mass=s.mass_stack.excitation,
                         excitation_inertia=s.inertia_stack.excitation,
                         com_offset_xy_frd_m=(self.belief.com_offset_frd_m[:2] + s.theta_nu[:2]
                                              if extended else None),
                         inertia_products_kg_m2=s.theta_j[3:].copy() if extended else None,
                         wrench_source=self.wrench_source,
                         disturbance_force_ned_n=f_dist,
                         drag_frd_n_s_m=s.disturbance[:3].copy() if self._disturbance else None,
                         rate_damping_frd_nm_s=s.theta_nu[2:5].copy() if extended else None)

    def estimate_vector(self) -> np.ndarray:
        if self._out is None or self._out_state is not self.state:  # none since this state
            return super().estimate_vector()
        return self._out[k.OUT_ESTIMATES:k.OUT_ESTIMATES + 9]  # the update wrote it

    def uncertainty_vector(self) -> np.ndarray:
        """The reported spreads of ``[m, Jxx, Jyy, Jzz]``
        (:func:`~companion.estimation.history.reported_spread`; inf where undetermined)."""
        s = self.state
        self._law_inputs(s.mass_stack, s.inertia_stack)  # the errors of these stacks
        sigma, (m_bar, m_r, m_inv), (j_bar, j_r, j_inv) = self._errors
        # The stacks' fits about the current estimate (HistoryStack.least_squares, inline:
        # the daemon reads the estimates every control step).
        k_j = j_bar.shape[0]
        theta_j = s.theta_j[:k_j]
        fit_j = theta_j + j_inv @ (j_r - j_bar @ theta_j)
        fit_m = s.theta_m + float(m_inv[0, 0] * (m_r[0] - m_bar[0, 0] * s.theta_m))
        theta = np.array([s.theta_m, s.theta_j[0], s.theta_j[1], s.theta_j[2]])
        fit = np.array([fit_m, fit_j[0], fit_j[1], fit_j[2]])
        scale = np.array([s.mass_stack.band_scale] + [s.inertia_stack.band_scale] * 3)
        return reported_spread(theta, sigma, fit, SPREAD_FLOOR_RELATIVE, scale)

    # -- the update -----------------------------------------------------------------------
    def _law_inputs(self, mass_stack: HistoryStack, inertia_stack: HistoryStack) -> tuple:
        """The stacks' sums and partial fits the update laws read (and icl_step's arguments
        from the constants on), computed once per pair of stacks (they change only when a
        window is recorded)."""
        cached_mass, cached_inertia, inputs = self._fits
        if cached_mass is mass_stack and cached_inertia is inertia_stack:
            return inputs
        fit = self._disturbance and mass_stack.count > 0
        nu0, n_nu = mass_stack.partial_fit(1, None, self._psi_prior_std)[:2] if fit else _NO_FIT
        sigma = self._standard_errors(mass_stack, inertia_stack)
        weights = self._gain_trust(sigma)
        if self._extended:
            i_nu0, i_n_nu, s_bar_inv = inertia_stack.partial_fit(N_J, self._inertia_prior_std,
                                                                 self._nu_prior_std)
            # The ICL term moves each inertia parameter toward the stack's fit as far as the
            # stack determines it (its trust; the products of inertia by the least trusted
            # axis's). A pickup's window and those of the recovery after it carry 5-25 times a
            # waypoint loop's excitation; they pass the stack's test (a prediction interval
            # their own leverage widens) and a stack that has not yet weighed them against
            # others fits what they mix: at full rate that fit took a 1 kg quad's J_xx to a
            # fifth of the truth 1.5 s after a +50 % payload and a Crazyflie's to 5x 0.44 s
            # after +19 %, both then lost. Of the pickup campaign's 200 Crazyflie runs 6 were
            # lost and 31 touched the ground, 2 and 30 so; of the generic quad's 1, none. The
            # gradient terms, at 1 - w, carry a parameter meanwhile, and where a stack never
            # determines one well they move it more than its fit would: an actuator-campaign
            # Crazyflie (run 170, rotors 1.45x slower down than up, a thrust curve 32 %
            # linear) ended with J_yy 31 % off instead of 13 %.
            w_j = np.concatenate([weights[1:], np.full(N_J - 3, weights[1:].min())])
            s_bar_inv = w_j[:, None] * s_bar_inv
        else:
            i_nu0, i_n_nu, s_bar_inv = np.zeros(N_NU), np.zeros((N_NU, N_J)), np.zeros((N_J, N_J))
        m_gain = (self._rate_m * mass_stack.information_inverse() if self._extended
                  else self._k_cl_gamma_m)
        laws = (mass_stack.info_yy, mass_stack.info_yb, nu0, n_nu, fit, m_gain,
                inertia_stack.info_yy, inertia_stack.info_yb, i_nu0, i_n_nu, s_bar_inv)
        belief = np.concatenate([[self.belief.mass_kg], self.belief.inertia_diagonal])
        # The gains follow the stacks' fits, not the adaptive estimates: those also move with
        # the tracking error (the gradient terms), and gains that followed them on a
        # slow-motor Crazyflie's figure-eight (the inertia estimate swinging 80 % while the
        # stack's fit stayed within 10 %) fed the swing back and flew the vehicle away.
        fitted = self._fits_about(mass_stack, inertia_stack, belief)
        trust = np.concatenate([weights, fitted])
        gamma_m, gamma_j = self._gradient_gains(weights)
        # icl_laws' arguments after prm and icl_step's after the constants, whole: one pair
        # of tuples per pair of stacks.
        law_args = (gamma_j, *self._constants[4:], gamma_m, *laws)
        inputs = (law_args, (*self._constants[:3], *law_args, trust, self._nm, self._ni))
        self._fits = (mass_stack, inertia_stack, inputs)
        m_args, j_args = self._fit_args()
        self._errors = (sigma, mass_stack.reduced_system(*m_args),
                        inertia_stack.reduced_system(*j_args))
        return inputs

    def _fit_args(self) -> tuple[tuple, tuple]:
        """The (k, prior, nuisance prior) of the mass's and the inertia's partial fits."""
        psi = self._psi_prior_std if self._disturbance else None
        if self._extended:
            return (1, None, psi), (N_J, self._inertia_prior_std, self._nu_prior_std)
        return (1, None, psi), (3, None, None)

    def _standard_errors(self, mass_stack: HistoryStack,
                         inertia_stack: HistoryStack) -> np.ndarray:
        """``σ`` of ``[m, Jxx, Jyy, Jzz]``: the stacks' standard errors
        (:meth:`HistoryStack.standard_errors`: the residual spread through the information
        they have), the other parameters eliminated under the same priors as the laws'."""
        m_args, j_args = self._fit_args()
        return np.concatenate([mass_stack.standard_errors(*m_args),
                               inertia_stack.standard_errors(*j_args)[:3]])

    def _fits_about(self, mass_stack: HistoryStack, inertia_stack: HistoryStack,
                    around: np.ndarray) -> np.ndarray:
        """The stacks' least-squares ``[m, Jxx, Jyy, Jzz]``, undetermined directions kept
        near ``around`` (:meth:`HistoryStack.least_squares`; the inertia's products of
        inertia about the current estimate's)."""
        m_args, j_args = self._fit_args()
        j_around = around[1:4]
        if j_args[0] > 3:
            j_around = np.concatenate([j_around, self.state.theta_j[3:j_args[0]]])
        return np.concatenate([mass_stack.least_squares(*m_args, around=around[:1]),
                               inertia_stack.least_squares(*j_args, around=j_around)[:3]])

    def _gradient_gains(self, trust: np.ndarray) -> tuple[float, np.ndarray]:
        """``Γ_m`` and ``Γ_J`` of the gradient terms (seed 000's ``Γ y (e_v + c₁ e_x)`` and
        ``Γ Yᵀ (e_Ω + c₂ e_R)``), extended model: scaled by ``1 − w`` for a parameter trusted
        ``w`` (:meth:`_gain_trust`; the products of inertia by the least trusted axis's).
        The gradient terms move an estimate with the tracking error, whatever the vehicle
        did; once the stack determines a parameter its ICL term alone holds it at the fit,
        and an unmodelled effect that leaves a tracking error (rotor drag, a motor lag the
        model has wrong) no longer drags it: on a Crazyflie with 72 ms motors flying a
        figure-eight, told its own airframe, the inertia estimate swung up to 70 % after a
        minute with the stacks' fits steady. After a detected change the restarted stack
        determines nothing and the terms are back at full gain for the transient. With
        ``θ̃`` then driven to zero by the ICL term alone, at ``rate_j`` whatever the
        tracking, the attitude loop is the geometric law's with a decaying perturbation
        (seed 000's proof keeps the gradient term for the coupling before that)."""
        gamma_m, gamma_j = self._prm[k.P_GAMMA_M], self._constants[3]
        if not self._extended:
            return gamma_m, gamma_j
        off = 1.0 - trust
        gamma_j = gamma_j.copy()
        gamma_j[:3] *= off[1:]
        gamma_j[3:] *= off[1:].max()
        return gamma_m * off[0], gamma_j

    def _gain_trust(self, sigma: np.ndarray) -> np.ndarray:
        """``[w_m, w_Jxx, w_Jyy, w_Jzz]``: how far each estimate is trusted, ``1 / (1 + (σ /
        (f θ_b))²)`` with ``σ`` the stack's standard error of the parameter
        (:meth:`_standard_errors`), ``θ_b`` the belief's value and ``f`` =
        GAIN_TRUST_FRACTION: a parameter known to a tenth of its value is trusted halfway,
        one known to 3 % at 92 %, one the stack does not determine (none after a restart)
        not at all. The gains follow the estimates that far
        (:func:`~companion.control.icl_step.followed_gains`, with ``follow_gains``), and the
        rate observer engages as far as the inertia is trusted
        (:func:`~companion.control.icl_step.observer_gain`)."""
        scale = GAIN_TRUST_FRACTION * np.concatenate([[self.belief.mass_kg],
                                                      self.belief.inertia_diagonal])
        trust = np.zeros(4)
        finite = np.isfinite(sigma)
        trust[finite] = 1.0 / (1.0 + (sigma[finite] / scale[finite]) ** 2)
        return trust

    def update(self, t_s: float, state: VehicleState, reference: Reference) -> Command:
        s = self.state
        outputs, source = state.motor_outputs, k.SOURCE_REPORTED
        if outputs is None and self.moment_applied:
            # No outputs reported: the rotors follow what was commanded, through the same
            # mixer and lag model (without the lag J_xx came out 36 % high at 5 ms).
            outputs = self._mixer.motor_commands(s.last_thrust_n, s.last_moment_frd_nm)
            source = k.SOURCE_COMMANDED
        elif outputs is None:
            source = k.SOURCE_NONE  # rate mode: the autopilot makes the moment
        mass_stack, inertia_stack = s.mass_stack, s.inertia_stack
        x, out = k.icl_step(s.x, t_s, _EMPTY if outputs is None else outputs,
                            outputs is not None, source, state.motor_outputs_complete,
                            state.landed, state.p_ned_m, state.v_ned_m_s, state.q_ned_frd,
                            state.omega_frd_rad_s, reference.flat_ned, reference.yaw_rad,
                            reference.yaw_rate_rad_s, reference.yaw_acc_rad_s2, self._prm,
                            *self._law_inputs(mass_stack, inertia_stack)[1])
        if out[k.OUT_STAGE]:  # a window closed: the stacks first, then the laws
            mass_stack, inertia_stack = self._offer(out, t_s, mass_stack, inertia_stack,
                                                    x[k.X_THETA_NU:k.X_THETA_NU + N_NU])
            k.icl_laws(x, out, t_s - s.t_prev_s, self._prm,
                       *self._law_inputs(mass_stack, inertia_stack)[0])
        self.state = ICLState(x, mass_stack, inertia_stack)
        self.wrench_source = _SOURCES[source]
        out.setflags(write=False)  # the command, diagnostics and estimates are views of it
        self._out, self._out_state = out, self.state
        command = Command.checked if out[k.OUT_FINITE] else Command  # which names what is not
        return command(float(out[k.OUT_THRUST]), out[k.OUT_MOMENT:k.OUT_MOMENT + 3],
                       out[k.OUT_Q_SP:k.OUT_Q_SP + 4],
                       out[k.OUT_RATE_FF:k.OUT_RATE_FF + 3])  # RᵀR_dΩ_d

    def _offer(self, out: np.ndarray, t_s: float, mass_stack: HistoryStack,
               inertia_stack: HistoryStack, theta_nu: np.ndarray
               ) -> tuple[HistoryStack, HistoryStack]:
        """The closed windows to their stacks. Change is judged on the mass's windows
        (nearly noise-free): those of the inertia disagree also in a glitch's violent
        recovery, and a restart from them was worse than the glitch. Its outliers are held
        out all the same. A payload that changed the mass may have changed the inertia: its
        stack restarts if its windows say so (:meth:`HistoryStack.suspected`). ``theta_nu``:
        the nuisances' estimate before these windows, a restarted inertia stack's prior
        centre (:attr:`HistoryStack.nuisance_mean`)."""
        changed, flushes = False, inertia_stack.flushes
        closed = k.OUT_FIXED
        if out[k.OUT_OFFER_MASS]:
            window = out[closed:closed + self._nm + 1]
            kp = 3 * self._p_mass
            mass_stack, changed = mass_stack.offer(window[:kp].reshape(3, self._p_mass),
                                                   window[kp:-1].copy(), t_s, self.history,
                                                   True)
        closed += self._nm + 1
        if out[k.OUT_OFFER_INERTIA]:
            window = out[closed:closed + self._ni + 1]
            kp = 3 * self._p_rot
            inertia_stack, _ = inertia_stack.offer(window[:kp].reshape(3, self._p_rot),
                                                   window[kp:-1].copy(), t_s,
                                                   self._inertia_history, False)
        if changed:
            inertia_stack = inertia_stack.suspected(self._inertia_history)
        if inertia_stack.flushes != flushes:
            # Restarted: its few windows' fit of the nuisances is held about what the flight
            # had learnt of them (theta_nu: the centre of mass above all), not the belief's.
            inertia_stack = dataclasses.replace(inertia_stack, nuisance_mean=theta_nu.copy())
        return mass_stack, inertia_stack


_SOURCES = {k.SOURCE_REPORTED: "reported", k.SOURCE_COMMANDED: "commanded", k.SOURCE_NONE: "none"}
