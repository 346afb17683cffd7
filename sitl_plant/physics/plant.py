"""The simulated vehicle: truth state, mass properties that events change, and the stepping call.

:class:`Plant` owns the state vector of :mod:`sitl_plant.physics.dynamics` and the parameter
arrays its kernel reads. It does no I/O and knows nothing of controllers or MAVLink; the
firmware, the bridge and the harness drive it through :meth:`Plant.step`.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from companion.geometry import quat_to_rotmat
from companion.types import GRAVITY_M_S2, Airframe, VectorPart
from sitl_plant.physics import dynamics as dyn


def _parallel_axis(mass_kg: float, d: np.ndarray) -> np.ndarray:
    """Inertia of a point mass at ``d`` about the origin: m (|d|² I − d dᵀ)."""
    return mass_kg * (float(d @ d) * np.eye(3) - np.outer(d, d))


class Plant:
    """A multirotor integrated at ``physics_rate_hz`` with RK4."""

    def __init__(self, airframe: Airframe, physics_rate_hz: float = 1000.0) -> None:
        self.airframe = airframe
        self.dt_s = 1.0 / physics_rate_hz
        motor = airframe.motor
        self.n_rotors = airframe.rotor_count
        self.motor_model = dyn.MOTOR_DC if motor.model == "dc" else dyn.MOTOR_FIRST_ORDER
        if self.motor_model == dyn.MOTOR_DC:
            tau_e = motor.dc.inductance_h / motor.dc.resistance_ohm
            if self.dt_s > 2.0 * tau_e:
                raise ValueError(
                    f"physics step {self.dt_s * 1e3:.3g} ms is too long for the DC drive's "
                    f"electrical time constant L/R = {tau_e * 1e3:.3g} ms; raise physics_rate_hz "
                    f"to at least {1.0 / (2.0 * tau_e):.0f}")
        self.prm = self._parameters(airframe)
        self.spin = np.array(airframe.rotor_spin, dtype=float)
        # Each rotor's effectiveness (its thrust and torque over its curve's), changed in place
        # (the harness's compiled step holds this array); ramps: rotor -> (t0, from, to, s).
        self.efficiency = np.array(airframe.rotor_effectiveness, dtype=float)
        self._ramps: dict[int, tuple[float, float, float, float]] = {}
        self.drag = np.array(airframe.drag_frd_n_s_m, dtype=float)
        self.wind_ned_m_s = np.zeros(3)
        self.gust_ned_m_s = np.zeros(3)
        self.force_ext_ned_n = np.zeros(3)
        self._wind_total = np.zeros(3)
        size = dyn.STATE_BASE + self.n_rotors * (2 if self.motor_model == dyn.MOTOR_DC else 1)
        self.x = np.zeros(size)
        self.x[6] = 1.0
        self.t_s = 0.0
        self.landed = False
        self.last_impact_m_s = 0.0
        self._set_mass_properties(airframe.mass_kg, np.array(airframe.inertia_kg_m2),
                                  np.array(airframe.com_offset_frd_m))

    @staticmethod
    def _parameters(airframe: Airframe) -> np.ndarray:
        """The compiled step's parameter vector (``dyn.P_*``) for ``airframe``."""
        motor = airframe.motor
        prm = np.zeros(dyn.N_PRM)
        prm[dyn.P_GRAVITY] = GRAVITY_M_S2
        # The thrust a ω² + b ω, the drag torque (k_m / k_f) times it.
        a, b = motor.thrust_coefficients
        prm[dyn.P_KF] = a
        prm[dyn.P_KM] = motor.k_m_nm_s2 * a / motor.k_f_n_s2
        prm[dyn.P_KF_LINEAR] = b
        prm[dyn.P_W_MIN] = motor.speed_min_rad_s
        prm[dyn.P_W_MAX] = motor.speed_max_rad_s
        prm[dyn.P_TAU] = motor.time_constant_s
        prm[dyn.P_TAU_DOWN] = motor.time_constant_down_s
        prm[dyn.P_SUPPLY] = 1.0
        if motor.dc is not None:
            d = motor.dc
            prm[dyn.P_DC_R] = d.resistance_ohm
            prm[dyn.P_DC_L] = d.inductance_h
            prm[dyn.P_DC_KT] = d.torque_constant_nm_a
            prm[dyn.P_DC_KE] = d.back_emf_v_s_rad
            prm[dyn.P_DC_B] = d.viscous_friction_nm_s_rad
            prm[dyn.P_DC_JR] = d.rotor_inertia_kg_m2
            prm[dyn.P_DC_VMAX] = d.supply_voltage_v
        aero = airframe.aerodynamics
        if aero.active:
            prm[dyn.P_AERO] = 1.0
            prm[dyn.P_KD] = aero.rotor_drag
            prm[dyn.P_KZ] = aero.inflow
            prm[dyn.P_KH] = aero.translational_lift
            prm[dyn.P_KFLAP] = aero.flapping
            prm[dyn.P_CD:dyn.P_CD + 3] = aero.parasitic_drag
            prm[dyn.P_GE_R] = aero.ground_effect_rotor_radius_m
        return prm

    # -- mass properties ------------------------------------------------------------------
    def _set_mass_properties(self, mass_kg: float, inertia: np.ndarray, com: np.ndarray) -> None:
        self.mass_kg = mass_kg
        self.inertia_kg_m2 = inertia
        self.com_offset_frd_m = com
        self.prm[dyn.P_MASS] = mass_kg
        self.j = np.ascontiguousarray(inertia)
        self.j_inv = np.linalg.inv(inertia)
        self.r_rotor = np.ascontiguousarray(self.airframe.rotor_positions_frd_m - com)

    def truth_airframe(self) -> Airframe:
        """The airframe as it is now (after payload events)."""
        return dataclasses.replace(self.airframe, mass_kg=self.mass_kg,
                                   inertia_kg_m2=self.inertia_kg_m2.copy(),
                                   com_offset_frd_m=self.com_offset_frd_m.copy(),
                                   rotor_effectiveness=self.efficiency.copy())

    def attach_payload(self, mass_kg: float, inertia_kg_m2: np.ndarray,
                       offset_frd_m: np.ndarray) -> None:
        """Rigidly add a body (negative mass and inertia remove one) at ``offset_frd_m``.

        ``inertia_kg_m2`` is the payload's own (diagonal, about its centre of mass);
        ``offset_frd_m`` is its centre of mass from the rotor-plane centre. The new inertia
        about the new centre of mass follows from the parallel-axis theorem. The payload moves
        with the vehicle when attached, so the state is re-expressed at the new centre of mass
        with no impulse.
        """
        m0, c0 = self.mass_kg, self.com_offset_frd_m
        m1 = m0 + mass_kg
        if m1 <= 0.0:
            raise ValueError(f"payload of {mass_kg} kg leaves a mass of {m1} kg")
        offset = np.asarray(offset_frd_m, dtype=float)
        c1 = (m0 * c0 + mass_kg * offset) / m1
        j1 = (self.inertia_kg_m2 + _parallel_axis(m0, c0 - c1)
              + np.diag(np.asarray(inertia_kg_m2, dtype=float)) + _parallel_axis(mass_kg, offset - c1))
        j1 = 0.5 * (j1 + j1.T)
        if np.linalg.eigvalsh(j1)[0] <= 0.0:
            raise ValueError("payload change leaves an inertia that is not positive definite")
        r = quat_to_rotmat(self.x[6:10])
        shift = c1 - c0
        self.x[0:3] += r @ shift
        self.x[3:6] += r @ np.cross(self.x[10:13], shift)
        self._set_mass_properties(m1, j1, c1)

    def set_motor_efficiency(self, index: int, efficiency: float, ramp_s: float = 0.0) -> None:
        """Rotor ``index`` (0-based) at ``efficiency`` of its curve's thrust and torque: at
        once, or linearly over ``ramp_s`` from its present value (advanced at each
        :meth:`stepped`, that is once a control interval in the harness)."""
        if not 0 <= index < self.n_rotors:
            raise ValueError(f"motor index {index} out of range 0..{self.n_rotors - 1}")
        if ramp_s > 0.0:
            self._ramps[index] = (self.t_s, float(self.efficiency[index]), efficiency, ramp_s)
        else:
            self._ramps.pop(index, None)
            self.efficiency[index] = efficiency

    def _advance_ramps(self) -> None:
        for index, (t0, start, end, ramp_s) in list(self._ramps.items()):
            done = min((self.t_s - t0) / ramp_s, 1.0)
            self.efficiency[index] = start + done * (end - start)
            if done >= 1.0:
                del self._ramps[index]

    def set_supply_ratio(self, ratio: float) -> None:
        """The pack's voltage over the one the rotor figures hold at: the motors' speed for a
        command scales with it (:func:`~sitl_plant.physics.dynamics.rotor_targets`)."""
        self.prm[dyn.P_SUPPLY] = ratio

    def set_wind(self, velocity_ned_m_s=None, force_ned_n=None) -> None:
        if velocity_ned_m_s is not None:
            self.wind_ned_m_s = np.asarray(velocity_ned_m_s, dtype=float).copy()
        if force_ned_n is not None:
            self.force_ext_ned_n = np.asarray(force_ned_n, dtype=float).copy()

    # -- state ----------------------------------------------------------------------------
    def reset(self, p_ned_m, v_ned_m_s, q_ned_frd, omega_frd_rad_s, on_ground: bool = False,
              rotor_command: float | None = None) -> None:
        """Place the vehicle; rotors spin at the steady speed of ``rotor_command`` (default
        the hover command, or idle when on the ground)."""
        self.x[0:3] = p_ned_m
        self.x[3:6] = v_ned_m_s
        self.x[6:10] = np.asarray(q_ned_frd, dtype=float) / np.linalg.norm(q_ned_frd)
        self.x[10:13] = omega_frd_rad_s
        if rotor_command is None:
            rotor_command = 0.0 if on_ground else self.truth_airframe().hover_command
        speed = float(self.airframe.motor.speed_for_command(rotor_command))
        n = self.n_rotors
        self.x[dyn.STATE_BASE:dyn.STATE_BASE + n] = speed
        if self.motor_model == dyn.MOTOR_DC:
            m = self.airframe.motor
            torque = m.dc.viscous_friction_nm_s_rad * speed + m.k_m_nm_s2 * speed**2
            self.x[dyn.STATE_BASE + n:] = torque / m.dc.torque_constant_nm_a
        if on_ground:
            self.x[2] = 0.0
        self.landed = on_ground

    # The rigid body's part of the state (dynamics.step's layout), views into it.
    p_ned_m = VectorPart("x", slice(0, 3))
    v_ned_m_s = VectorPart("x", slice(3, 6))
    q_ned_frd = VectorPart("x", slice(6, 10))
    omega_frd_rad_s = VectorPart("x", slice(10, dyn.STATE_BASE))

    @property
    def rotor_speeds_rad_s(self) -> np.ndarray:
        return self.x[dyn.STATE_BASE:dyn.STATE_BASE + self.n_rotors]

    def rotor_thrusts_n(self) -> np.ndarray:
        w = self.rotor_speeds_rad_s
        return self.efficiency * self.airframe.motor.thrust_for_speed(w)

    def set_gust(self, gust_ned_m_s: np.ndarray) -> None:
        self.gust_ned_m_s = gust_ned_m_s

    def dynamics(self) -> tuple:
        """What :func:`dynamics.step` and :func:`dynamics.state_derivative` take after the
        state and the commands: the parameters and the wind as it is now (steady plus gust).
        For callers that fuse the step into a compiled call of their own (the harness);
        valid until the next event or gust."""
        np.add(self.wind_ned_m_s, self.gust_ned_m_s, out=self._wind_total)
        return (self.prm, self.motor_model, self.j, self.j_inv, self.r_rotor, self.spin,
                self.efficiency, self.drag, self._wind_total, self.force_ext_ned_n)

    def stepped(self, n_steps: int, landed: bool, impact_m_s: float) -> None:
        """Record that ``n_steps`` physics steps ran on ``x`` (what :func:`dynamics.step`
        returned)."""
        self.landed, self.last_impact_m_s = landed, impact_m_s
        self.t_s += n_steps * self.dt_s
        if self._ramps:
            self._advance_ramps()

    def step(self, motor_commands: np.ndarray, n_steps: int) -> None:
        """Advance ``n_steps`` physics steps with the normalised motor commands held."""
        self.stepped(n_steps, *dyn.step(self.x, motor_commands, n_steps, self.dt_s,
                                        *self.dynamics()))

    def derivative(self, motor_commands: np.ndarray) -> np.ndarray:
        return dyn.state_derivative(self.x, motor_commands, *self.dynamics())

    def specific_force_frd_m_s2(self, motor_commands: np.ndarray) -> np.ndarray:
        """What an ideal accelerometer at the centre of mass reads: Rᵀ (a − g e3)."""
        # Resting on the ground the gear carries the weight: the acceleration is zero.
        a = np.zeros(3) if self.landed else self.derivative(motor_commands)[3:6].copy()
        a[2] -= GRAVITY_M_S2
        return quat_to_rotmat(self.q_ned_frd).T @ a
