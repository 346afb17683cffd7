"""Typed values shared by the controllers, the plant, the harness and the daemon.

All vectors are float64 numpy arrays in NED (world) or FRD (body), SI units, radians;
quaternions ``(w, x, y, z)`` rotate body to world. Values are validated once, at
construction: a NaN or infinity raises :class:`NonFiniteError` here rather than deep inside
a controller. Arrays are made read-only so that a frozen value is really frozen.
"""

from __future__ import annotations

import dataclasses

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

GRAVITY_M_S2 = 9.80665  # standard gravity (ISO 80000-3), as PX4's CONSTANTS_ONE_G


class NonFiniteError(ValueError):
    """A value that must be finite is NaN or infinite."""


class VectorPart:
    """A read-only name for a part of an object's float vector: a state vector's slot, a
    declared layout's field (:mod:`companion.control.layout`), a row of a table.

    ``p_ned_m = VectorPart("x", slice(0, 3))`` on a class makes ``obj.p_ned_m`` read
    ``obj.x[0:3]`` (a view, as the vector's own flags allow); ``convert`` is applied to what
    is read (``float`` for a scalar slot, a reshape for a matrix). One line a name, where a
    property took three, and the name's docstring stays with it for ``help()``.
    """

    def __init__(self, vector: str, index, convert=None, doc: str | None = None):
        self.vector = vector
        self.index = index
        self.convert = convert
        self.__doc__ = doc

    def __get__(self, obj, owner=None):
        if obj is None:
            return self
        part = getattr(obj, self.vector)[self.index]
        return part if self.convert is None else self.convert(part)

    def __set__(self, obj, value):  # read-only, as a property without a setter
        raise AttributeError(f"{type(obj).__name__}'s vector part is read-only: write "
                             f"{self.vector}[{self.index}] instead")


_F64 = np.dtype(np.float64)
_NONE = np.zeros(0)  # stands for an absent optional vector in compiled checks


def _frozen_vector(value, n: int) -> np.ndarray:
    """A read-only float64 copy of ``value`` with shape ``(n,)``."""
    if type(value) is np.ndarray and value.dtype is _F64 and value.shape == (n,):
        arr = value.copy()  # the fast path: the producer's array, never aliased
    else:
        arr = np.array(value, dtype=float).reshape(n)
    arr.setflags(write=False)
    return arr


@njit(cache=True)
def _finite(a):
    for v in a:
        if not math.isfinite(v):
            return False
    return True


@njit(cache=True)
def _all_finite(a, b, c, d, e):
    return _finite(a) and _finite(b) and _finite(c) and _finite(d) and _finite(e)


@njit(cache=True)
def _finite2(a, b):
    return _finite(a) and _finite(b)


def _check_finite(owner: str, **arrays: np.ndarray) -> None:
    """Raise :class:`NonFiniteError` naming the first field holding a NaN or an infinity."""
    values = list(arrays.values())
    while len(values) < 5:
        values.append(values[0])
    if _all_finite(*values):
        return
    for name, arr in arrays.items():
        if not np.all(np.isfinite(arr)):
            raise NonFiniteError(f"{owner}.{name} is not finite: {np.asarray(arr).tolist()}")


@dataclass(frozen=True, slots=True)
class VehicleState:
    """What a controller is told about the vehicle at time ``t_s`` (vehicle clock)."""

    t_s: float
    p_ned_m: np.ndarray
    v_ned_m_s: np.ndarray
    q_ned_frd: np.ndarray
    omega_frd_rad_s: np.ndarray
    landed: bool = False
    specific_force_frd_m_s2: np.ndarray | None = None  # accelerometer, when there is one
    motor_outputs: np.ndarray | None = None  # normalised outputs applied since the last sample
    # False when motor_outputs is a best guess for part of the interval (a report was lost
    # on the link): fly on it, but estimators should not learn from the interval.
    motor_outputs_complete: bool = True

    def __post_init__(self) -> None:
        # Every control step builds one: numpy copies and one compiled check (returning a
        # float, the cheapest value to box) instead of a compiled call returning arrays.
        p, v, q, w = self.p_ned_m, self.v_ned_m_s, self.q_ned_frd, self.omega_frd_rad_s
        if not (type(p) is np.ndarray and type(v) is np.ndarray and type(q) is np.ndarray
                and type(w) is np.ndarray and p.dtype is _F64 and v.dtype is _F64
                and q.dtype is _F64 and w.dtype is _F64):
            p, v, q, w = (np.asarray(a, dtype=float) for a in (p, v, q, w))
        if p.shape != (3,) or v.shape != (3,) or q.shape != (4,) or w.shape != (3,):
            raise ValueError(f"VehicleState: expected 3-vectors and a 4-vector quaternion, got "
                             f"shapes {p.shape}, {v.shape}, {q.shape}, {w.shape}")
        u, f = self.motor_outputs, self.specific_force_frd_m_s2
        if u is not None:
            u = np.array(u, dtype=float).reshape(-1)
        if f is not None:
            f = np.array(f, dtype=float).reshape(3)
        t = float(self.t_s)
        norm = _state_check(p, v, q, w, t, _NONE if u is None else u, _NONE if f is None else f)
        if not math.isfinite(norm):  # name the first field at fault
            _check_finite("VehicleState", p_ned_m=p, v_ned_m_s=v, q_ned_frd=q,
                          omega_frd_rad_s=w, t_s=np.array([t]))
            if u is not None:
                _check_finite("VehicleState", motor_outputs=u)
            if f is not None:
                _check_finite("VehicleState", specific_force_frd_m_s2=f)
        if abs(norm - 1.0) > 1e-3:
            raise ValueError(f"VehicleState.q_ned_frd is not a unit quaternion (norm {norm:.6f})")
        set_ = object.__setattr__
        for name, arr in (("p_ned_m", p.copy()), ("v_ned_m_s", v.copy()),
                          ("q_ned_frd", q / norm), ("omega_frd_rad_s", w.copy()),
                          ("motor_outputs", u), ("specific_force_frd_m_s2", f)):
            if arr is not None:
                arr.setflags(write=False)
            set_(self, name, arr)


    def with_velocity(self, v_ned_m_s: np.ndarray) -> "VehicleState":
        """The same state with another velocity (an estimate from positions), validated."""
        return dataclasses.replace(self, v_ned_m_s=np.array(v_ned_m_s, dtype=float))

    @classmethod
    def checked(cls, t_s: float, p_ned_m: np.ndarray, v_ned_m_s: np.ndarray,
                q_ned_frd: np.ndarray, omega_frd_rad_s: np.ndarray, landed: bool = False,
                specific_force_frd_m_s2: np.ndarray | None = None,
                motor_outputs: np.ndarray | None = None,
                motor_outputs_complete: bool = True) -> "VehicleState":
        """A state from a producer that checked it itself (the plant's sensors, every
        control step): read-only, finite float64 arrays of the right shapes, the quaternion
        already unit, none of them written again; taken as they are."""
        return _unchecked(cls, (t_s, p_ned_m, v_ned_m_s, q_ned_frd, omega_frd_rad_s, landed,
                                specific_force_frd_m_s2, motor_outputs, motor_outputs_complete))


def _unchecked(cls, values: tuple):
    """An instance of the frozen, slotted dataclass ``cls`` with its fields (in order) set to
    ``values`` as they are: the ``checked`` constructors, for producers that validated."""
    obj = object.__new__(cls)
    for name, value in zip(cls.__slots__, values):
        object.__setattr__(obj, name, value)
    return obj


@njit(cache=True)
def _state_check(p, v, q, w, t, u, f):
    """``|q|`` if every value is finite, else NaN."""
    if not (_finite(p) and _finite(v) and _finite(q) and _finite(w) and math.isfinite(t)
            and _finite(u) and _finite(f)):
        return math.nan
    return math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])


@dataclass(frozen=True, slots=True)
class Reference:
    """Flat outputs of a multirotor and their derivatives up to snap, plus yaw.

    ``flat_ned`` holds five NED rows: position (m), velocity (m/s), acceleration (m/s²),
    jerk (m/s³) and snap (m/s⁴), one array so that compiled controllers take it in one
    argument; the named properties read its rows.
    """

    flat_ned: np.ndarray
    yaw_rad: float = 0.0
    yaw_rate_rad_s: float = 0.0
    yaw_acc_rad_s2: float = 0.0

    def __post_init__(self) -> None:
        flat = self.flat_ned
        if type(flat) is np.ndarray and flat.dtype is _F64 and flat.shape == (5, 3):
            flat = flat.copy()
        else:
            flat = np.array(flat, dtype=float).reshape(5, 3)
        flat.setflags(write=False)
        object.__setattr__(self, "flat_ned", flat)
        yaw = (self.yaw_rad, self.yaw_rate_rad_s, self.yaw_acc_rad_s2)
        if not (_finite(flat.reshape(15)) and math.isfinite(yaw[0]) and math.isfinite(yaw[1])
                and math.isfinite(yaw[2])):
            _check_finite("Reference", flat_ned=flat.reshape(15), yaw=np.array(yaw, dtype=float))

    @classmethod
    def checked(cls, flat_ned: np.ndarray, yaw_rad: float, yaw_rate_rad_s: float,
                yaw_acc_rad_s2: float) -> "Reference":
        """A reference from a row of a table already validated whole (:func:`reference_table`):
        ``flat_ned`` a read-only, finite (5, 3) float64 array, taken as it is, without the
        copy and checks of the constructor (one per control step in the harness)."""
        return _unchecked(cls, (flat_ned, yaw_rad, yaw_rate_rad_s, yaw_acc_rad_s2))

    @classmethod
    def from_derivatives(cls, p_ned_m, v_ned_m_s=(0.0, 0.0, 0.0), a_ned_m_s2=(0.0, 0.0, 0.0),
                         j_ned_m_s3=(0.0, 0.0, 0.0), s_ned_m_s4=(0.0, 0.0, 0.0),
                         yaw_rad: float = 0.0, yaw_rate_rad_s: float = 0.0,
                         yaw_acc_rad_s2: float = 0.0) -> "Reference":
        return cls(np.array([p_ned_m, v_ned_m_s, a_ned_m_s2, j_ned_m_s3, s_ned_m_s4], dtype=float),
                   yaw_rad, yaw_rate_rad_s, yaw_acc_rad_s2)

    @classmethod
    def hover(cls, p_ned_m, yaw_rad: float = 0.0) -> "Reference":
        return cls.from_derivatives(p_ned_m, yaw_rad=yaw_rad)

    p_ned_m = VectorPart("flat_ned", 0)
    v_ned_m_s = VectorPart("flat_ned", 1)
    a_ned_m_s2 = VectorPart("flat_ned", 2)
    j_ned_m_s3 = VectorPart("flat_ned", 3)
    s_ned_m_s4 = VectorPart("flat_ned", 4)


def reference_table(flat_ned: np.ndarray, yaw: np.ndarray) -> tuple[np.ndarray, list]:
    """A table of references, validated once: ``flat_ned`` (n, 5, 3) made read-only and
    ``yaw`` (n, 3) as a list of float triples, for :meth:`Reference.checked` row by row."""
    flat = np.array(flat_ned, dtype=float).reshape(-1, 5, 3)
    yaw = np.array(yaw, dtype=float).reshape(len(flat), 3)
    if not (_finite(flat.reshape(-1)) and _finite(yaw.reshape(-1))):
        bad = int(np.flatnonzero(~(np.isfinite(flat).all(axis=(1, 2))
                                   & np.isfinite(yaw).all(axis=1)))[0])
        _check_finite(f"Reference[{bad}]", flat_ned=flat[bad].reshape(15), yaw=yaw[bad])
    flat.setflags(write=False)
    return flat, yaw.tolist()


@dataclass(frozen=True, slots=True)
class Command:
    """A controller's output.

    ``thrust_n`` is the collective thrust (along body −z) and ``moment_frd_nm`` the body
    moment; together they drive a mixer (torque mode). ``q_sp_ned_frd`` is the attitude
    setpoint the same update implies and ``rate_ff_frd_rad_s`` the desired frame's angular
    velocity expressed in the current body frame (``RᵀR_d Ω_d``); with them an autopilot's
    rate loop can fly the command (rate mode, :mod:`companion.control.rate_mode`).
    """

    thrust_n: float
    moment_frd_nm: np.ndarray
    q_sp_ned_frd: np.ndarray | None = None
    rate_ff_frd_rad_s: np.ndarray | None = None

    @classmethod
    def checked(cls, thrust_n: float, moment_frd_nm: np.ndarray, q_sp_ned_frd: np.ndarray,
                rate_ff_frd_rad_s: np.ndarray) -> "Command":
        """A command from a producer that checked it finite itself, its arrays read-only
        float64 of the right shapes, taken as they are (a compiled controller, every step)."""
        return _unchecked(cls, (thrust_n, moment_frd_nm, q_sp_ned_frd, rate_ff_frd_rad_s))

    def __post_init__(self) -> None:
        object.__setattr__(self, "moment_frd_nm", _frozen_vector(self.moment_frd_nm, 3))
        if not math.isfinite(self.thrust_n):
            raise NonFiniteError(f"Command.thrust_n is not finite: {self.thrust_n}")
        if self.rate_ff_frd_rad_s is None:
            if not _finite(self.moment_frd_nm):  # one compiled call: this runs every update
                _check_finite("Command", moment_frd_nm=self.moment_frd_nm)
            return
        ff = _frozen_vector(self.rate_ff_frd_rad_s, 3)
        object.__setattr__(self, "rate_ff_frd_rad_s", ff)
        if not _finite2(self.moment_frd_nm, ff):  # one compiled call: this runs every update
            _check_finite("Command", moment_frd_nm=self.moment_frd_nm, rate_ff_frd_rad_s=ff)


@dataclass(frozen=True, slots=True)
class Estimates:
    """What an adaptive controller currently believes (``None`` where it does not estimate)."""

    mass_kg: float | None = None
    inertia_kg_m2: np.ndarray | None = None  # diagonal [Jxx, Jyy, Jzz]
    excitation_mass: float | None = None  # λ_min of the mass regression's history stack
    excitation_inertia: float | None = None  # λ_min of the inertia regression's stack
    disturbance_force_ned_n: np.ndarray | None = None
    com_offset_xy_frd_m: np.ndarray | None = None  # centre of mass (x, y) from the rotor-plane centre
    inertia_products_kg_m2: np.ndarray | None = None  # [Jxy, Jxz, Jyz], FRD
    # Where the applied wrench in the regressions came from: "reported" motor outputs,
    # "commanded" (none reported: the last command through the mixer and the motor lag) or
    # "none" (none reported in rate mode: the moment is the autopilot's, inertia learning holds).
    wrench_source: str | None = None
    drag_frd_n_s_m: np.ndarray | None = None  # estimated linear drag per body axis
    rate_damping_frd_nm_s: np.ndarray | None = None  # estimated aerodynamic rate damping
    # 1-sigma spreads of mass_kg and inertia_kg_m2 (same units), None where the controller
    # has none or its data do not yet determine the parameter: the history stack's standard
    # error, widened by how far the adaptive estimate is from the stack's own fit
    # (companion.estimation.history.reported_spread). A ground station can tell "learnt"
    # (a spread of a few per cent) from "guessing" (None, or a spread like the value).
    mass_sd_kg: float | None = None
    inertia_sd_kg_m2: np.ndarray | None = None


@dataclass(frozen=True)
class Aerodynamics:
    """Rotor and frame aerodynamics beyond ``k_f ω²`` (all zero: the ideal rotor of the seeds).

    Per rotor, with ``v_i`` its air-relative velocity in body axes (the body's plus Ω × r_i)
    and ``ω_i`` its speed (after RotorPy, Folk et al. 2023, and Förster 2015):

    - rotor drag (H-force) ``−k_d ω_i (v_ix, v_iy)`` in the rotor plane;
    - axial inflow ``−k_z ω_i v_iz`` along the rotor axis (less thrust climbing);
    - translational lift ``+k_h (v_ix² + v_iy²)`` of thrust;
    - blade flapping, a moment ``k_flap ω_i (e3 × v_i)`` (nose up into the relative wind);
    - ground effect, thrust times ``1 / (1 − (R / 4h)²)`` at height ``h`` (``h ≥ R``) for
      rotor radius ``R`` (0: off);

    and the frame's quadratic parasitic drag ``−c_D ⊙ v_b ‖v_b‖`` (body axes).
    """

    rotor_drag: float = 0.0  # k_d, N/(rad/s · m/s)
    inflow: float = 0.0  # k_z, N/(rad/s · m/s)
    translational_lift: float = 0.0  # k_h, N/(m/s)²
    flapping: float = 0.0  # k_flap, N m/(rad/s · m/s)
    parasitic_drag: tuple[float, float, float] = (0.0, 0.0, 0.0)  # c_D, N/(m/s)² per body axis
    ground_effect_rotor_radius_m: float = 0.0

    @property
    def active(self) -> bool:
        return any((self.rotor_drag, self.inflow, self.translational_lift, self.flapping,
                    *self.parasitic_drag, self.ground_effect_rotor_radius_m))


@dataclass(frozen=True)
class DcMotor:
    """Armature-controlled DC drive of one rotor (seed 004, drive model, eqs. 3.10-3.12).

    ``L di/dt + R i + k_e ω = V`` and ``J_r dω/dt = k_t i − b ω − k_m ω²``; the last term is the
    rotor's aerodynamic drag torque, the same ``k_m`` that yaws the airframe.
    """

    resistance_ohm: float
    inductance_h: float
    torque_constant_nm_a: float
    back_emf_v_s_rad: float
    viscous_friction_nm_s_rad: float
    rotor_inertia_kg_m2: float
    supply_voltage_v: float


@njit(cache=True)
def thrust_to_command(thrust_n, k_f, speed_min, speed_max):
    """Normalised commands for rotor thrusts through the thrust curve
    ``T = k_f (ω_min + u (ω_max − ω_min))²``, clipped to [0, 1] (see :class:`MotorModel`)."""
    out = np.empty(thrust_n.shape[0])
    for i in range(thrust_n.shape[0]):
        speed = math.sqrt(max(thrust_n[i], 0.0) / k_f)
        out[i] = min(max((speed - speed_min) / (speed_max - speed_min), 0.0), 1.0)
    return out


@dataclass(frozen=True)
class MotorModel:
    """Rotor thrust ``k_f ω²``, drag torque ``k_m ω²`` and the speed limits.

    The normalised command ``u`` in [0, 1] (what an autopilot writes to its outputs) sets the
    steady-state speed ``ω_min + u (ω_max − ω_min)``; ``time_constant_s`` is the first-order
    lag toward it (``time_constant_down_ratio`` times that while the rotor slows down). With
    ``dc`` set and ``model == "dc"``, the ESC applies the voltage that gives that steady speed
    and the drive's own electrical and mechanical dynamics replace the lag.

    ``thrust_linear`` (λ, in [0, 0.9]) gives the thrust a linear term at the same full-speed
    thrust, ``k_f ω_max² ((1 − λ)(ω/ω_max)² + λ ω/ω_max)`` (the drag torque in proportion), as
    the thrust curves identified on small rotors have: the Crazyflie's is
    ``0.0915 u² + 0.0677 u`` N per rotor against the command ``u`` (crazyflie-firmware's
    ``PWM_TO_THRUST_a``, ``_b``, from Förster's identification, ETH Zurich 2015), λ = 0.43.
    The plant flies it and this class's curve includes it; the controllers' rotor model
    (mixer, applied-wrench reconstruction) is ``k_f ω²``, so a vehicle with a linear term is
    one whose thrust curve's shape the controller does not know.
    """

    k_f_n_s2: float
    k_m_nm_s2: float
    speed_min_rad_s: float
    speed_max_rad_s: float
    time_constant_s: float
    model: str = "first_order"
    dc: DcMotor | None = None
    thrust_linear: float = 0.0  # of the thrust, the share linear in the speed (see below)
    time_constant_down_ratio: float = 1.0  # the lag slowing down, of time_constant_s

    @property
    def time_constant_down_s(self) -> float:
        """The lag while a rotor slows down."""
        return self.time_constant_s * self.time_constant_down_ratio

    @property
    def thrust_coefficients(self) -> tuple[float, float]:
        """``(a, b)`` with the rotor thrust ``a ω² + b ω`` (N)."""
        lam = self.thrust_linear
        return (1.0 - lam) * self.k_f_n_s2, lam * self.k_f_n_s2 * self.speed_max_rad_s

    def thrust_for_speed(self, w):
        a, b = self.thrust_coefficients
        return (a * w + b) * w

    @property
    def thrust_max_n(self) -> float:
        return self.thrust_for_speed(self.speed_max_rad_s)

    @property
    def thrust_min_n(self) -> float:
        return self.thrust_for_speed(self.speed_min_rad_s)

    def speed_for_command(self, u):
        u = np.clip(u, 0.0, 1.0)
        return self.speed_min_rad_s + u * (self.speed_max_rad_s - self.speed_min_rad_s)

    def thrust_for_command(self, u):
        """Steady-state rotor thrust (N) for normalised command(s) ``u``: the thrust curve."""
        return self.thrust_for_speed(self.speed_for_command(u))

    def command_for_thrust(self, thrust_n):
        """Inverse of :meth:`thrust_for_command`, clipped to the achievable range."""
        arr = np.asarray(thrust_n, dtype=float)
        if self.thrust_linear == 0.0:
            u = thrust_to_command(arr.reshape(-1), self.k_f_n_s2, self.speed_min_rad_s,
                                  self.speed_max_rad_s)
        else:  # the positive root of a ω² + b ω = T
            a, b = self.thrust_coefficients
            w = (np.sqrt(b * b + 4.0 * a * np.maximum(arr.reshape(-1), 0.0)) - b) / (2.0 * a)
            u = np.clip((w - self.speed_min_rad_s)
                        / (self.speed_max_rad_s - self.speed_min_rad_s), 0.0, 1.0)
        return u.reshape(arr.shape) if arr.ndim else float(u[0])

    def dc_voltage_for_speed(self, speed_rad_s):
        """Steady-state drive voltage for a rotor speed (DC model only)."""
        d = self.dc
        w = np.asarray(speed_rad_s, dtype=float)
        torque = d.viscous_friction_nm_s_rad * w + self.k_m_nm_s2 * w * w
        return d.resistance_ohm * torque / d.torque_constant_nm_a + d.back_emf_v_s_rad * w


@dataclass(frozen=True)
class Airframe:
    """A multirotor's physics: what the plant simulates and what a controller believes.

    Rotor positions are FRD metres from the rotor-plane centre; ``com_offset_frd_m`` is the
    centre of mass from that same point. ``inertia_kg_m2`` is about the centre of mass.
    ``rotor_spin`` is +1 for a rotor turning counter-clockwise seen from above (its reaction
    yaws the body clockwise, +z FRD) and −1 for clockwise.
    """

    name: str
    mass_kg: float
    inertia_kg_m2: np.ndarray
    com_offset_frd_m: np.ndarray
    geometry: str
    arm_length_m: float
    rotor_positions_frd_m: np.ndarray
    rotor_spin: np.ndarray
    motor: MotorModel
    drag_frd_n_s_m: np.ndarray = field(default_factory=lambda: np.zeros(3))
    aerodynamics: Aerodynamics = field(default_factory=Aerodynamics)
    # Each rotor's thrust and drag torque over its curve's (1 healthy, 0 failed), in rotor
    # order: the simulated vehicle's; None is every rotor at 1.
    rotor_effectiveness: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.rotor_effectiveness is None:
            object.__setattr__(self, "rotor_effectiveness", np.ones(len(self.rotor_spin)))
        for name in ("inertia_kg_m2", "com_offset_frd_m", "rotor_positions_frd_m", "rotor_spin",
                     "drag_frd_n_s_m", "rotor_effectiveness"):
            arr = np.array(getattr(self, name), dtype=float)
            arr.flags.writeable = False
            object.__setattr__(self, name, arr)

    @property
    def rotor_count(self) -> int:
        return len(self.rotor_spin)

    @property
    def inertia_diagonal(self) -> np.ndarray:
        return np.diag(self.inertia_kg_m2).copy()

    @property
    def thrust_max_n(self) -> float:
        return self.rotor_count * self.motor.thrust_max_n

    @property
    def thrust_to_weight(self) -> float:
        return self.thrust_max_n / (self.mass_kg * GRAVITY_M_S2)

    @property
    def hover_command(self) -> float:
        """Normalised motor command that holds the vehicle in hover (all rotors equal)."""
        return float(self.motor.command_for_thrust(self.mass_kg * GRAVITY_M_S2 / self.rotor_count))

    def allocation_matrix(self) -> np.ndarray:
        """``B`` with ``[f, Mx, My, Mz] = B @ T`` for rotor thrusts ``T`` (N).

        A rotor at ``r`` (from the centre of mass) pushing along −z makes the moment
        ``r × (0, 0, −T) = (−y T, x T, 0)``; its drag torque is ``spin k_m/k_f T`` about z.
        """
        r = self.rotor_positions_frd_m - self.com_offset_frd_m
        kappa = self.motor.k_m_nm_s2 / self.motor.k_f_n_s2
        return np.vstack([np.ones(self.rotor_count), -r[:, 1], r[:, 0], self.rotor_spin * kappa])
