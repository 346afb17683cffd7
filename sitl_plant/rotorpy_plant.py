"""RotorPy's multirotor (Folk et al., "RotorPy: A Python-based Multirotor Simulator with
Aerodynamics for Education and Research", 2023) as a second, independent plant.

Its rotor dynamics (a first-order lag on each rotor's speed, ``tau_m``), its aerodynamics
(rotor drag ``k_d``, induced inflow ``k_z``, parasitic drag), its allocation and its
integrator (scipy's ``solve_ivp``) are not the project's: a controller and its estimators
flown on it meet physics they do not assume. Optional (the ``test`` extra installs it).

Frames: RotorPy's world is z-up and its body x-forward, y-left, z-up; the project's are NED
and FRD (docs/architecture.md). Each pair differs by a half-turn about x, ``P = diag(1, −1,
−1)``: ``p_ned = P x``, ``v_ned = P v``, ``R_ned_frd = P R P``, ``Ω_frd = P Ω``, and a moment
``M_flu = P M_frd``. The collective thrust is along body up in both.

Control: RotorPy's ``cmd_ctbm`` (collective thrust and body moments), which it allocates to
rotor speeds through its own geometry and ``k_eta`` before its rotors lag: the controller's
torque-mode command, as a mixer would take it. The controller is told no motor outputs (it
rebuilds the applied wrench from its command through its belief's lag model).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from companion.types import GRAVITY_M_S2, VehicleState

_P = np.diag([1.0, -1.0, -1.0])  # RotorPy's world (body) axes to NED (FRD): a half-turn about x


@dataclass(frozen=True)
class RotorpyFlight:
    """One flight's samples at the control rate: vehicle time (s), position and reference
    (NED, m), estimated mass (kg) and inertia diagonal (kg m²; NaN for a controller without)."""

    t_s: np.ndarray
    p_ned_m: np.ndarray
    ref_ned_m: np.ndarray
    est_mass_kg: np.ndarray
    est_inertia_kg_m2: np.ndarray

    def tracking_rmse_m(self, from_s: float) -> float:
        late = self.t_s >= from_s
        error = np.linalg.norm(self.p_ned_m[late] - self.ref_ned_m[late], axis=1)
        return float(np.sqrt(np.mean(error ** 2)))


def _quaternion_ned_frd(q_xyzw: np.ndarray) -> np.ndarray:
    """RotorPy's scalar-last world-to-body quaternion as the project's ``q_ned_frd`` (w, x, y,
    z): ``R_ned_frd = P R P`` negates the y and z components of the rotation's axis."""
    x, y, z, w = q_xyzw
    return np.array([w, x, -y, -z]) / np.sqrt(w * w + x * x + y * y + z * z)


def vehicle_state(t_s: float, state: dict) -> VehicleState:
    """RotorPy's state dictionary as the controller's :class:`VehicleState`."""
    return VehicleState(t_s, _P @ state["x"], _P @ state["v"], _quaternion_ned_frd(state["q"]),
                        _P @ state["w"])


def fly(controller, trajectory, quad_params: dict, duration_s: float,
        rate_hz: float = 250.0, aero: bool = True) -> RotorpyFlight:
    """Fly ``controller`` (the library's :class:`~companion.control.Controller`) along
    ``trajectory`` on RotorPy's ``Multirotor(quad_params)``, starting at rest and in hover at
    the trajectory's first point; the command is held for each control period."""
    from rotorpy.vehicles.multirotor import Multirotor

    start = trajectory.reference(0.0).p_ned_m
    hover_speed = np.sqrt(quad_params["mass"] * GRAVITY_M_S2
                          / (quad_params["num_rotors"] * quad_params["k_eta"]))
    state = {"x": _P @ start, "v": np.zeros(3), "q": np.array([0.0, 0.0, 0.0, 1.0]),
             "w": np.zeros(3), "wind": np.zeros(3),
             "rotor_speeds": np.full(quad_params["num_rotors"], hover_speed)}
    vehicle = Multirotor(quad_params, initial_state=state, control_abstraction="cmd_ctbm",
                         aero=aero)
    dt = 1.0 / rate_hz
    steps = int(round(duration_s * rate_hz))
    t = np.arange(steps) * dt
    p, ref_p = np.empty((steps, 3)), np.empty((steps, 3))
    mass, inertia = np.full(steps, np.nan), np.full((steps, 3), np.nan)
    for i, t_s in enumerate(t):
        sensed = vehicle_state(float(t_s), state)
        reference = trajectory.reference(float(t_s))
        command = controller.update(float(t_s), sensed, reference)
        p[i], ref_p[i] = sensed.p_ned_m, reference.p_ned_m
        est = controller.estimates()
        if est is not None:
            mass[i] = est.mass_kg
            if est.inertia_kg_m2 is not None:
                inertia[i] = est.inertia_kg_m2
        control = {"cmd_thrust": float(command.thrust_n),
                   "cmd_moment": _P @ np.asarray(command.moment_frd_nm, dtype=float)}
        state = vehicle.step(state, control, dt)
    return RotorpyFlight(t, p, ref_p, mass, inertia)
