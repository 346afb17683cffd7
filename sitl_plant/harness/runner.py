"""In-process closed loop: plant physics, sensors, a controller and the mixer in one process.

Per control period ``1/control_rate_hz``: events due are applied, the sensors sample the
truth, the trajectory gives the reference, the controller computes thrust and moment, the
mixer (built from the controller's belief of the airframe, as a firmware's mixer is
configured) turns them into normalised motor commands, and the plant integrates
``physics_rate_hz/control_rate_hz`` RK4 steps with those commands held (zero-order hold).
A ``control_delay_s`` delays the commands by whole physics steps. Events take effect at the
first control step at or after their time.

The run stops early as ``crashed`` (the vehicle hit the ground faster than
``CRASH_IMPACT_M_S``) or ``diverged``: a non-finite state, more than ``DIVERGED_ERROR_M``
from the reference, body rates above ``DIVERGED_RATE_RAD_S``, or farther from the
reference than :func:`far_bound_m` (the larger of ``FAR_ARM_LENGTHS`` arm lengths and the
reference path's extent) for ``FAR_SUSTAINED_S``. The last is a fly-away on the vehicle's
own scale: a 30 g quad 23 m above a 1.2 m loop never came near 50 m, and was called ``ok``.
"""

from __future__ import annotations

import collections
import math
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np
from numba import njit
from threadpoolctl import threadpool_limits

from companion.allocation import Mixer, allocate
from companion.control import build_controller
from companion.control.base import Controller
from companion.types import Reference, reference_table, thrust_to_command
from sitl_plant.harness.scenario import Scenario
from sitl_plant.physics.dynamics import step as dynamics_step
from sitl_plant.physics.events import apply_event
from sitl_plant.physics.plant import Plant
from sitl_plant.physics.sensors import Sensors
from sitl_plant.physics.wind import DrydenGusts

CRASH_IMPACT_M_S = 2.0  # touchdown faster than a firm landing (PX4 lands at 0.7 m/s)
DIVERGED_ERROR_M = 50.0  # far outside any scenario's volume
DIVERGED_RATE_RAD_S = 100.0  # beyond any gyro's range (about 2000 deg/s is 35 rad/s)
# Lost, on the vehicle's and the mission's scale: farther from the reference than the whole
# path is long and wide, and than ten arm lengths (a hover's bound), for two seconds (a
# payload pickup's sag or a gust's excursion lasts a fraction of that at this size).
FAR_ARM_LENGTHS = 10.0
FAR_SUSTAINED_S = 2.0

COLUMNS = (["t_s"] + [f"p_{a}_m" for a in "ned"] + [f"p_ref_{a}_m" for a in "ned"]
           + [f"v_{a}_m_s" for a in "ned"] + [f"v_ref_{a}_m_s" for a in "ned"]
           + [f"q_{a}" for a in "wxyz"] + [f"omega_{a}_rad_s" for a in "xyz"]
           + ["thrust_n"] + [f"moment_{a}_nm" for a in "xyz"]
           + ["est_mass_kg"] + [f"est_j{a}_kg_m2" for a in ("xx", "yy", "zz")]
           + ["truth_mass_kg"] + [f"truth_j{a}_kg_m2" for a in ("xx", "yy", "zz")]
           + [f"est_b_{a}_n" for a in "ned"]
           + [f"est_com_{a}_m" for a in "xy"] + [f"truth_com_{a}_m" for a in "xy"]
           + ["est_mass_sd_kg"] + [f"est_j{a}_sd_kg_m2" for a in ("xx", "yy", "zz")])
_COL = {name: i for i, name in enumerate(COLUMNS)}
# The estimates' reported spreads (Controller.uncertainty_vector) are recorded at 10 Hz of
# simulated time, NaN between: they change when a window is recorded (a few per second) and
# with the estimate's distance from its stack's fit, and are a Python call, not a kernel's.
SPREAD_PERIOD_S = 0.1
_SD = _COL["est_mass_sd_kg"]


@dataclass
class RunResult:
    status: str
    sim_time_s: float
    wall_time_s: float
    truth_mass_kg: float
    truth_inertia_kg_m2: list[float]
    estimates: dict | None
    tracking: dict
    timeseries: np.ndarray  # rows of COLUMNS, one per control step actually run
    truth_com_offset_xy_m: list[float] | None = None  # from the rotor-plane centre, FRD
    truth_rotor_effectiveness: list[float] | None = None  # in rotor order, at the end

    def column(self, name: str) -> np.ndarray:
        return self.timeseries[:, _COL[name]]

    def to_json(self) -> dict:
        return {
            "status": self.status,
            "sim_time_s": self.sim_time_s,
            "wall_time_s": self.wall_time_s,
            "truth": {"mass": self.truth_mass_kg, "inertia": self.truth_inertia_kg_m2,
                      "com_offset_xy_m": self.truth_com_offset_xy_m,
                      "rotor_effectiveness": self.truth_rotor_effectiveness},
            "estimates": self.estimates,
            "tracking": self.tracking,
        }


@njit(cache=True)
def _record(row, t, x, flat_ref, thrust_n, moment_nm, mass_kg, inertia):
    """Fill one timeseries row (layout: COLUMNS) from the truth, reference and command."""
    row[0] = t
    row[1:4] = x[0:3]
    row[4:7] = flat_ref[0]
    row[7:10] = x[3:6]
    row[10:13] = flat_ref[1]
    row[13:17] = x[6:10]
    row[17:20] = x[10:13]
    row[20] = thrust_n
    row[21:24] = moment_nm
    row[28] = mass_kg
    row[29] = inertia[0, 0]
    row[30] = inertia[1, 1]
    row[31] = inertia[2, 2]


_EST_COM = _COL["est_com_x_m"]
_TRUTH_COM = _COL["truth_com_x_m"]
_NO_ESTIMATES = np.zeros(0)


@njit(cache=True)
def _record_estimates(row, est):
    """The estimate columns from :meth:`Controller.estimate_vector` (NaN where none)."""
    row[24:28] = est[0:4]
    row[32:35] = est[4:7]
    row[_EST_COM:_EST_COM + 2] = est[7:9]


@njit(cache=True)
def _diverged(x, flat_ref):
    """Whether the state is non-finite, too far from the reference or spinning faster than
    any gyro reads, and its squared distance from the reference (m²)."""
    err2 = 0.0
    for i in range(3):
        err2 += (x[i] - flat_ref[0, i]) ** 2
    for v in x:
        if not math.isfinite(v):
            return True, err2
    if err2 > DIVERGED_ERROR_M**2:
        return True, err2
    for i in range(10, 13):
        if abs(x[i]) > DIVERGED_RATE_RAD_S:
            return True, err2
    return False, err2


@njit(cache=True)
def _mix_record_step(row, t, flat_ref, thrust_n, moment_nm, est, b_pinv, t_min, t_max, k_f,
                     speed_min, speed_max, mass_kg, inertia, com, x, n_steps, dt, prm,
                     motor_model, j, j_inv, r_rotor, spin, eff, drag, wind_v, f_ext):
    """One control period after the controller: the mixer's motor commands (the belief's
    allocation and thrust curve, as :class:`~companion.allocation.Mixer`), the row (truth
    before the step, reference, command, estimates), ``n_steps`` physics steps with the
    commands held (none: the caller delays them), and whether the vehicle diverged.
    Returns ``(commands, landed, impact_m_s, diverged, squared error from the reference)``."""
    u = thrust_to_command(allocate(b_pinv, thrust_n, moment_nm, t_min, t_max), k_f, speed_min,
                          speed_max)
    _record(row, t, x, flat_ref, thrust_n, moment_nm, mass_kg, inertia)
    if est.shape[0] > 0:
        _record_estimates(row, est)
    row[_TRUTH_COM] = com[0]
    row[_TRUTH_COM + 1] = com[1]
    landed, impact = False, 0.0
    if n_steps > 0:
        landed, impact = dynamics_step(x, u, n_steps, dt, prm, motor_model, j, j_inv, r_rotor,
                                       spin, eff, drag, wind_v, f_ext)
    diverged, err2 = _diverged(x, flat_ref)
    return u, landed, impact, diverged, err2


def far_bound_m(arm_length_m: float, reference_positions_ned_m: np.ndarray) -> float:
    """The distance from the reference beyond which a sustained stay is ``diverged``: the
    larger of ``FAR_ARM_LENGTHS`` arm lengths and the extent (bounding-box diagonal) of the
    reference positions."""
    extent = 0.0
    if len(reference_positions_ned_m):
        extent = float(np.linalg.norm(reference_positions_ned_m.max(axis=0)
                                      - reference_positions_ned_m.min(axis=0)))
    return max(FAR_ARM_LENGTHS * arm_length_m, extent)


def tracking_metrics(t_s: np.ndarray, error_ned_m: np.ndarray, metrics_from_s: float) -> dict:
    """RMSE, maximum and final position error from ``metrics_from_s``; z steady-state error
    as the mean |e_z| over the last 20 % of the run."""
    if len(t_s) == 0:
        return {"rmse_m": None, "max_error_m": None, "final_error_m": None,
                "z_steady_state_error_m": None}
    norm = np.linalg.norm(error_ned_m, axis=1)
    window = t_s >= metrics_from_s
    if not window.any():
        window = np.ones_like(t_s, dtype=bool)
    tail = t_s >= t_s[0] + 0.8 * (t_s[-1] - t_s[0])
    return {
        "rmse_m": float(np.sqrt(np.mean(norm[window] ** 2))),
        "max_error_m": float(norm[window].max()),
        "final_error_m": float(norm[-1]),
        "z_steady_state_error_m": float(np.mean(np.abs(error_ned_m[tail, 2]))),
    }


def run(scenario: Scenario, controller: Controller | None = None,
        progress: Callable[[float], None] | None = None) -> RunResult:
    """Fly ``scenario``; ``progress(sim_time_s)`` is called about every simulated second."""
    # A run is one core's work. The BLAS libraries' threads (numpy's and scipy's OpenBLAS,
    # which the compiled kernels call for 3x3 eigenproblems and inverses) only spin at these
    # sizes: MRAC used 20 % more CPU than wall time with them, and in a campaign they take
    # the core of the worker beside it.
    with threadpool_limits(limits=1):
        return _fly(scenario, controller, progress)


def _surroundings(scenario: Scenario, rng, dt_c: float):
    """The plant at the scenario's initial state in its wind, the gusts (or None) and the
    sensors: what a run's controller flies in."""
    plant = Plant(scenario.airframe, scenario.physics_rate_hz)
    init = scenario.initial
    plant.reset(init.p_ned_m, init.v_ned_m_s, init.q_ned_frd, np.zeros(3), init.on_ground)
    plant.set_wind(scenario.wind_velocity_ned_m_s, scenario.wind_force_ned_n)
    gusts = None
    if scenario.turbulence is not None:
        gusts = DrydenGusts(scenario.turbulence.w20_m_s, scenario.turbulence.altitude_m,
                            scenario.wind_velocity_ned_m_s, dt_c, rng)
    return plant, gusts, Sensors(scenario.sensors, rng, dt_c)


def _step_delayed(plant: Plant, pending: collections.deque, u_applied: np.ndarray, start: int,
                  steps: int) -> np.ndarray:
    """The physics steps ``start`` to ``start + steps`` with the commands that ``pending``
    (``(step it arrives at, command)``, in order) delivers on the way; the command applied
    at the end."""
    end = start + steps
    while start < end:
        if pending and pending[0][0] <= start:
            u_applied = pending.popleft()[1]
            continue
        stop = min(end, pending[0][0]) if pending else end
        plant.step(u_applied, stop - start)
        start = stop
    return u_applied


def _estimates_summary(est) -> dict | None:
    """A run's final estimates as its JSON has them (None for a controller without)."""
    if est is None:
        return None
    out = {"mass": est.mass_kg,
           "inertia": None if est.inertia_kg_m2 is None else list(map(float, est.inertia_kg_m2))}
    if est.disturbance_force_ned_n is not None:
        out["disturbance_force_n"] = list(map(float, est.disturbance_force_ned_n))
    if est.com_offset_xy_frd_m is not None:
        out["com_offset_xy_m"] = list(map(float, est.com_offset_xy_frd_m))
    if est.mass_sd_kg is not None:
        out["mass_sd"] = est.mass_sd_kg
    if est.inertia_sd_kg_m2 is not None:
        out["inertia_sd"] = list(map(float, est.inertia_sd_kg_m2))
    for key in ("excitation_mass", "excitation_inertia"):
        if getattr(est, key) is not None:
            out[key] = getattr(est, key)
    return out


def _mixing(belief) -> tuple:
    """The mixer's arguments of _mix_record_step: the belief's allocation and rotors."""
    mixer = Mixer(belief)
    motor = belief.motor
    return (mixer.b_pinv, mixer.t_min, mixer.t_max, motor.k_f_n_s2, motor.speed_min_rad_s,
            motor.speed_max_rad_s)


def _dynamics(plant: Plant, t: float, events: collections.deque, gusts, dynamics: tuple | None,
              fused_steps: int) -> tuple:
    """The plant's arguments of _mix_record_step at time ``t``: the events due by then
    applied and the next gust set (both change the plant's parameters, so they are read
    anew), else ``dynamics`` as it was."""
    if events and events[0].t_s <= t + 1e-9:
        while events and events[0].t_s <= t + 1e-9:
            apply_event(plant, events.popleft())
        dynamics = None  # the plant's parameters may have changed
    if gusts is not None:
        plant.set_gust(gusts.step())
        dynamics = None
    if dynamics is None:
        dynamics = (plant.mass_kg, plant.inertia_kg_m2, plant.com_offset_frd_m, plant.x,
                    fused_steps, plant.dt_s, *plant.dynamics())
    return dynamics


def _result(scenario: Scenario, controller: Controller, plant: Plant, rows: np.ndarray,
            status: str, wall_start: float) -> RunResult:
    """A run's result from its rows (the control steps flown) and how it ended."""
    error = rows[:, 1:4] - rows[:, 4:7]
    truth = plant.truth_airframe()
    return RunResult(status=status, sim_time_s=len(rows) * (1.0 / scenario.control_rate_hz),
                     wall_time_s=time.perf_counter() - wall_start,
                     truth_mass_kg=truth.mass_kg,
                     truth_inertia_kg_m2=[float(v) for v in truth.inertia_diagonal],
                     estimates=_estimates_summary(controller.estimates()),
                     tracking=tracking_metrics(rows[:, 0], error, scenario.metrics_from_s),
                     timeseries=rows,
                     truth_com_offset_xy_m=[float(v) for v in truth.com_offset_frd_m[:2]],
                     truth_rotor_effectiveness=[float(v) for v in truth.rotor_effectiveness])


def _tables(scenario: Scenario, dt_c: float) -> tuple:
    """The number of control steps, every step's reference (flat outputs and yaw: the
    trajectory does not depend on the flight, so one compiled pass), the rows to fill
    (NaN) and each step's squared far bound (far_bound_m)."""
    n_ctrl = int(round(scenario.duration_s * scenario.control_rate_hz))
    flat_refs, yaw_refs = reference_table(*scenario.trajectory.sample(np.arange(n_ctrl) * dt_c))
    rows = np.full((n_ctrl, len(COLUMNS)), np.nan)
    far2 = far_bound_m(scenario.airframe.arm_length_m, flat_refs[:, 0, :]) ** 2
    return n_ctrl, flat_refs, yaw_refs, rows, far2


def _fly(scenario: Scenario, controller: Controller | None,
         progress: Callable[[float], None] | None) -> RunResult:
    wall_start, rng = time.perf_counter(), np.random.default_rng(scenario.seed)
    if controller is None:
        controller = build_controller(scenario.controller_type, scenario.belief,
                                      scenario.controller, scenario.sensors.gyro_noise_std > 0.0)
    dt_c = 1.0 / scenario.control_rate_hz
    plant, gusts, sensors = _surroundings(scenario, rng, dt_c)
    mixing = _mixing(scenario.belief)
    dynamics = None
    steps_per = scenario.physics_steps_per_control
    delay_steps = int(round(scenario.control_delay_s * scenario.physics_rate_hz))
    u_applied = np.full(plant.n_rotors, 0.0 if scenario.initial.on_ground
                        else plant.truth_airframe().hover_command)
    pending, events = collections.deque(), collections.deque(scenario.events)
    n_ctrl, flat_refs, yaw_refs, rows, far2 = _tables(scenario, dt_c)
    far_limit, far_steps = int(round(FAR_SUSTAINED_S * scenario.control_rate_hz)), 0
    status, k_done, next_progress = "ok", 0, 1.0
    # The loop runs 250 times per simulated second: what it calls is looked up once.
    measure, update, estimate_vector = (sensors.measure, controller.update,
                                        controller.estimate_vector)
    spread_every = max(int(round(SPREAD_PERIOD_S * scenario.control_rate_hz)), 1)
    velocity = scenario.velocity_source.build()  # None: the sensors' velocity is flown
    accelerometer, x, fused_steps = (scenario.sensors.accelerometer, plant.x,
                                     steps_per if delay_steps == 0 else 0)
    for k in range(n_ctrl):
        t = k * dt_c
        dynamics = _dynamics(plant, t, events, gusts, dynamics, fused_steps)
        state = measure(t, x[0:3], x[3:6], x[6:10], x[10:13],
                        plant.specific_force_frd_m_s2(u_applied) if accelerometer else None,
                        plant.landed, u_applied)
        flat = flat_refs[k]
        if velocity is not None:
            state = state.with_velocity(velocity.estimate(t, state.p_ned_m, flat[0], flat[1]))
        cmd = update(t, state, Reference.checked(flat, *yaw_refs[k]))
        est = estimate_vector()
        # The mixer, the row, the physics steps and the divergence test in one compiled call.
        u, landed, impact, diverged, err2 = _mix_record_step(
            rows[k], t, flat, cmd.thrust_n, cmd.moment_frd_nm,
            _NO_ESTIMATES if est is None else est, *mixing, *dynamics)
        k_done = k + 1
        if est is not None and k % spread_every == 0:
            rows[k, _SD:_SD + 4] = controller.uncertainty_vector()
        if delay_steps == 0:
            u_applied = u
            plant.stepped(steps_per, landed, impact)
        else:
            pending.append((k * steps_per + delay_steps, u))
            u_applied = _step_delayed(plant, pending, u_applied, k * steps_per, steps_per)
            diverged, err2 = _diverged(x, flat)
        far_steps = far_steps + 1 if err2 > far2 else 0
        if plant.last_impact_m_s > CRASH_IMPACT_M_S or diverged or far_steps > far_limit:
            status = "crashed" if plant.last_impact_m_s > CRASH_IMPACT_M_S else "diverged"
            break
        if progress is not None and t >= next_progress:
            progress(t)
            next_progress += 1.0

    return _result(scenario, controller, plant, rows[:k_done], status, wall_start)
