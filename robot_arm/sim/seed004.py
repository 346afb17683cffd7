"""Seed 004's checks in simulation (seed-notes' tests T4a-T4d): the RRP arm's model, its
decentralized PV servos against their formulas, centralized and local nominal control,
feedback linearization and MRAC. :func:`reproduce` returns every figure that
tools/reproduce/seed004.py reports and the tests check."""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import expm

from robot_arm.control import rrp
from robot_arm.control.computed_torque import (FeedbackLinearization, MracGains,
                                           ModelReferenceAdaptive, error_dynamics)
from robot_arm.control.decentralized import (NominalServo, PVServo, design_pv, predicted_response)
from robot_arm.control.trajectories import quintic
from robot_arm.sim.harness import ArmLog, run_continuous, run_sampled
from robot_arm.sim.rrp import RRPArm

ARM = rrp.RRPParams()
DRIVE = rrp.DriveParams()
OMEGA_M_RAD_S = 60.0  # the structure's lowest resonance (seed-notes: assumed)
ENERGY_STEP_S = 1e-4  # T4a: RK4 at 0.1 ms over 10 s
SERVO_STEP_S = 1e-3  # RK4 step of the continuous-time servo runs (non-stiff with L neglected)
STEP_RAD = 0.1  # T4b: the step response's size (rad, or m on joint 3)
RAMP_SPEED = 0.5  # T4b: the ramp's speed (rad/s)
QUINTIC = ((0.0, 0.5, 0.0), (1.0, -0.4, 0.2), 1.5)  # T4c: start, end, duration (s)
FL_GAINS = ((100.0, 100.0, 100.0), (20.0, 20.0, 20.0))  # K_p (1/s²), K_d (1/s): poles at -10
FL_INITIAL_ERROR = np.array([0.05, -0.05, 0.02])  # T4d: q_d(0) - q(0)
MRAC = MracGains(omega_rad_s=4.0, f=(5000.0,) * 4, g=(500.0,) * 4)
MRAC_COMMAND = ((0.0, 0.5, 0.1), (0.8, -0.3, 0.25), 3.0)
MRAC_DURATION_S = 16.0


def inertia_range(joint: int) -> tuple[float, float]:
    """H_ii over every elbow angle (only H11 depends on it)."""
    values = [rrp.inertia([0.0, c, 0.0], ARM)[joint, joint] for c in (0.0, math.pi)]
    return min(values), max(values)


def servo_gains():
    return [design_pv(DRIVE, *inertia_range(j), OMEGA_M_RAD_S) for j in range(3)]


def energy_drift() -> float:
    """T4a: the arm alone with gravity balanced (P = (0, 0, m3 g)), q(0) = (0, 0.5, 0),
    q'(0) = (1, -2, 0.3): max |K(t) - K(0)| / K(0) over 10 s."""
    arm = RRPArm(drive_order=0)
    hold = np.array([0.0, 0.0, ARM.m3 * ARM.g])

    class Balanced:
        def update(self, t, q):
            return hold
    log = run_sampled(arm, Balanced(), arm.state([0, 0.5, 0], [1, -2, 0.3]), 10.0, 0.01,
                      int(round(0.01 / ENERGY_STEP_S)))
    k = np.array([rrp.kinetic_energy(q, v, ARM) for q, v in zip(log.q, log.qdot)])
    return float(np.abs(k - k[0]).max() / k[0])


def skew_symmetry(samples: int = 200, seed: int = 4) -> float:
    """max |N + Nᵀ| of N = H' - 2C over random states."""
    rng = np.random.default_rng(seed)
    worst = 0.0
    for _ in range(samples):
        q, v = rng.uniform(-math.pi, math.pi, 3), rng.uniform(-5, 5, 3)
        n = rrp.inertia_rate(q, v, ARM) - 2 * rrp.coriolis(q, v, ARM)
        worst = max(worst, float(np.abs(n + n.T).max()))
    return worst


def _locked_arm(joint: int, order: int = 2) -> RRPArm:
    return RRPArm(drive_order=order, locked=tuple(j != joint for j in range(3)))


def _constant(value):
    v = np.asarray(value, float)
    z = np.zeros_like(v)
    return lambda t: (v, z, z, z)


def _step_fit(log: ArmLog, joint: int, target: float) -> tuple[float, float, float]:
    """(omega_0, xi, offset) from the step response: least squares of q'' on (q - q_D, q', 1),
    q'' by central differences of the logged q'."""
    q, v = log.q[:, joint], log.qdot[:, joint]
    a = np.gradient(v, log.t)
    rows = slice(2, -2)
    basis = np.column_stack([q[rows] - target, v[rows], np.ones(q[rows].size)])
    (c_pos, c_vel, c_0), *_ = np.linalg.lstsq(basis, a[rows], rcond=None)
    omega0 = math.sqrt(-c_pos)
    return omega0, -c_vel / (2 * omega0), float(q[-1] - target)


def pv_checks(order: int = 2) -> dict:
    """T4b on each joint with the others locked (joint 1 at both extremes of its inertia)."""
    gains = servo_gains()
    cases, worst_w, worst_xi = [], 0.0, 0.0
    for joint, elbow in ((0, 0.0), (0, math.pi), (1, 0.5), (2, 0.5)):
        q0 = np.array([0.0, elbow, 0.0])
        target = q0.copy()
        target[joint] += STEP_RAD
        static = [0.0, 0.0, ARM.m3 * ARM.g] if joint == 2 else None  # hold joint 3 up
        law = PVServo(gains, [DRIVE] * 3, _constant(target), static_load=static)
        arm = _locked_arm(joint, order)
        log = run_continuous(arm, law, arm.state(q0, [0, 0, 0]), 2.0, SERVO_STEP_S / (
            10 if order == 3 else 1))
        w, xi, _ = _step_fit(log, joint, target[joint])
        h_ii = rrp.inertia(q0, ARM)[joint, joint]
        p = predicted_response(DRIVE, h_ii, gains[joint])
        cases.append({"joint": joint + 1, "h_ii": h_ii, "omega0": w,
                      "omega0_formula": p.omega0_rad_s, "damping": xi,
                      "damping_formula": p.damping})
        worst_w = max(worst_w, abs(w / p.omega0_rad_s - 1))
        worst_xi = max(worst_xi, abs(xi / p.damping - 1))
    return {"cases": cases, "omega0_rel_error": worst_w, "damping_rel_error": worst_xi}


def gravity_offset() -> dict:
    """Joint 3 without gravity compensation: q(inf) - q_D against -K_m m3 g / (K_d K_P), and
    with it (eq. 4.12): the offset removed."""
    gains = servo_gains()
    arm = _locked_arm(2)
    q0 = np.array([0.0, 0.5, 0.0])
    target = q0 + [0, 0, STEP_RAD]
    out = {}
    for label, static in (("uncompensated", None), ("compensated", [0, 0, ARM.m3 * ARM.g])):
        law = PVServo(gains, [DRIVE] * 3, _constant(target), static_load=static)
        log = run_continuous(arm, law, arm.state(q0, [0, 0, 0]), 3.0, SERVO_STEP_S)
        out[label] = float(log.q[-1, 2] - target[2])
    predicted = predicted_response(DRIVE, ARM.m3, gains[2]).load_offset_per_unit * ARM.m3 * ARM.g
    out["formula"] = predicted
    out["rel_error"] = abs(out["uncompensated"] / predicted - 1)
    return out


def ramp_error() -> dict:
    """Joint 1 (elbow straight: the largest inertia) following q_D = v t."""
    gains = servo_gains()
    arm = _locked_arm(0)

    def ramp(t):
        z = np.zeros(3)
        return np.array([RAMP_SPEED * t, 0, 0]), np.array([RAMP_SPEED, 0, 0]), z, z
    law = PVServo(gains, [DRIVE] * 3, ramp)
    log = run_continuous(arm, law, arm.state([0, 0, 0], [0, 0, 0]), 3.0, SERVO_STEP_S)
    measured = float(RAMP_SPEED * log.t[-1] - log.q[-1, 0])
    predicted = predicted_response(DRIVE, inertia_range(0)[1], gains[0]).ramp_error_per_speed
    predicted *= RAMP_SPEED
    return {"measured": measured, "formula": predicted,
            "rel_error": abs(measured / predicted - 1)}


def nominal_tracking(order: int = 2) -> dict:
    """T4c: the coupled arm on a quintic, started on it: centralized nominal + PV, and local
    nominal (drive constants at each joint's largest inertia) + PV."""
    gains = servo_gains()
    start, end, duration = QUINTIC
    ref = quintic(start, end, duration)
    arm = RRPArm(drive_order=order)
    out = {}
    h_max = [inertia_range(j)[1] for j in range(3)]
    for label, law in (("centralized", NominalServo(gains, [DRIVE] * 3, ref, arm=ARM)),
                       ("local", NominalServo(gains, [DRIVE] * 3, ref, h_nominal=h_max))):
        # the drives' steady current on the trajectory's start (third order: i = h / (C_M N))
        i0 = rrp.bias(start, [0, 0, 0], ARM) / (DRIVE.k_m * DRIVE.n)
        log = run_continuous(arm, law, arm.state(start, [0, 0, 0], i0 if order == 3 else
                                                 (0, 0, 0)), duration + 0.5,
                             SERVO_STEP_S / (10 if order == 3 else 1))
        q_d = np.array([ref(t)[0] for t in log.t])
        out[label] = np.abs(log.q - q_d).max(axis=0).tolist()
    return out


def feedback_linearization() -> dict:
    """T4d: the error of the coupled arm under feedback linearization against
    expm((A + BK) t) E(0), and the decay rates against the eigenvalues."""
    k_p, k_d = FL_GAINS
    start, end, duration = QUINTIC
    ref = quintic(start, end, duration)
    arm = RRPArm(drive_order=0)
    law = FeedbackLinearization(ARM, k_p, k_d, ref)
    q0 = np.array(start) - FL_INITIAL_ERROR
    log = run_continuous(arm, law, arm.state(q0, [0, 0, 0]), 2.0, SERVO_STEP_S)
    refs = [ref(t) for t in log.t]
    e = np.array([r[0] for r in refs]) - log.q
    e_dot = np.array([r[1] for r in refs]) - log.qdot
    a_cl = error_dynamics(k_p, k_d)
    e0 = np.concatenate([e[0], e_dot[0]])
    predicted = np.array([(expm(a_cl * t) @ e0)[:3] for t in log.t])
    eig = np.linalg.eigvals(a_cl)
    return {"max_deviation_rad": float(np.abs(e - predicted).max()),
            "initial_error_rad": float(np.abs(e[0]).max()),
            "eigenvalues": sorted(set(np.round(eig.real, 6).tolist())),
            "final_error_rad": float(np.abs(e[-1]).max())}


def mrac() -> dict:
    """T4d: MRAC on the arm (torques in, no drives), commanded through a quintic move and held:
    the error to the reference model and the adaptive gains over time."""
    start, end, duration = MRAC_COMMAND
    command = quintic(start, end, duration)
    arm = RRPArm(drive_order=0)
    law = ModelReferenceAdaptive(3, MRAC, command, start)
    log = run_continuous(arm, law, arm.state(start, [0, 0, 0]), MRAC_DURATION_S, SERVO_STEP_S)
    e = np.abs(log.law_states[:, :3] - log.q).max(axis=1)
    norms = np.array([law.gain_norm(x) for x in log.law_states])
    last = log.t >= MRAC_DURATION_S - 1.0
    tail = log.t >= MRAC_DURATION_S - 4.0
    return {"peak_error_rad": float(e.max()), "final_error_rad": float(e[last].max()),
            "gain_norm_max": float(norms.max()),
            "gain_norm_change_rel_last_4s": float(np.ptp(norms[tail]) / norms[tail].max()),
            "log": log, "error": e, "gain_norm": norms}


def reproduce() -> dict:
    """Every figure, with the headline keys of tools/reproduce/seed004.py --json."""
    pv = pv_checks()
    pv3 = pv_checks(order=3)
    grav, ramp = gravity_offset(), ramp_error()
    nominal, nominal3 = nominal_tracking(), nominal_tracking(order=3)
    fl, ad = feedback_linearization(), mrac()
    return {
        "energy_drift_rel": energy_drift(),
        "skew_symmetry_max": skew_symmetry(),
        "pv_omega0_rel_error": pv["omega0_rel_error"],
        "pv_damping_rel_error": pv["damping_rel_error"],
        "pv_cases": pv["cases"],
        "pv_third_order_omega0_rel_error": pv3["omega0_rel_error"],
        "pv_third_order_damping_rel_error": pv3["damping_rel_error"],
        "gravity_offset_rel_error": grav["rel_error"], "gravity_offset": grav,
        "ramp_error_rel_error": ramp["rel_error"], "ramp_error": ramp,
        "centralized_max_error_rad": max(nominal["centralized"]),
        "local_nominal_max_error_rad": max(nominal["local"]),
        "local_nominal_max_error_per_joint": nominal["local"],
        "centralized_third_order_max_error_rad": max(nominal3["centralized"]),
        "feedback_linearization_max_error_rad": fl["max_deviation_rad"],
        "feedback_linearization": fl,
        "mrac_final_error_rad": ad["final_error_rad"],
        "mrac": {k: v for k, v in ad.items() if k not in ("log", "error", "gain_norm")},
        "servo_gains": [{"k_p": g.k_p, "k_v": g.k_v} for g in servo_gains()],
    }
