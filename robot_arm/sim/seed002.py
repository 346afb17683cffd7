"""Seed 002's experiment in simulation: the two-link arm on its 14-cycle trajectory, flown by the
adaptive output feedback law from both of the seed's initial parameter sets, and by the
passivity-based comparison law at 4 and 2 ms; noise-free and with encoder quantization and
Coulomb friction. :func:`reproduce` returns every figure that tools/reproduce/seed002.py reports
and the tests check."""

from __future__ import annotations

import numpy as np

from robot_arm.control.output_feedback import AdaptiveOutputFeedback, OutputFeedbackGains
from robot_arm.control.passivity import PassivityBased, PassivityGains
from robot_arm.control.trajectories import SEED002_DURATION_S, seed002_cycles
from robot_arm.control.two_link import THETA_SEED002
from robot_arm.sim.harness import ENCODER_QUANTUM_RAD, ArmLog, run_sampled
from robot_arm.sim.two_link import TwoLinkArm

INITIAL_SETS = {"set1": (1.5, 0.01, 0.3), "set2": (6.0, 0.5, 0.6)}  # seed 002 sec. 5.2
SAMPLE_S = 0.004  # the seed's DSP loop
PLANT_STEP_S = 1e-4  # RK4 within each sample (seed-notes' proposed test)
COULOMB_NM = (1.0, 0.3)  # seed-notes' example friction for the realistic runs
ERROR_FROM_S = 2.0  # tracking errors counted after the first (accelerating) cycle
VELOCITY_FROM_S = 1.0  # velocity-estimate errors after the observer's initial transient
CONVERGED_FROM_S = 8.0  # "the parameters converge within about 8 s" (seed-notes)


def arm(realistic: bool) -> TwoLinkArm:
    return TwoLinkArm(coulomb_nm=COULOMB_NM) if realistic else TwoLinkArm()


def fly(controller, realistic: bool, sample_s: float = SAMPLE_S) -> ArmLog:
    plant = arm(realistic)
    q0, v0, _, _ = controller.reference(0.0)
    return run_sampled(plant, controller, plant.state(q0, v0), SEED002_DURATION_S, sample_s,
                       int(round(sample_s / PLANT_STEP_S)),
                       quantum=ENCODER_QUANTUM_RAD if realistic else None)


def desired(log: ArmLog, reference) -> tuple[np.ndarray, np.ndarray]:
    refs = [reference(t) for t in log.t]
    return np.array([r[0] for r in refs]), np.array([r[1] for r in refs])


def max_error(log: ArmLog, reference, from_s: float) -> list[float]:
    q_d, _ = desired(log, reference)
    return np.abs(log.q - q_d)[log.t >= from_s].max(axis=0).tolist()


def adaptive_runs(realistic: bool) -> dict:
    """Both initial sets: {name: (log, controller)}."""
    runs = {}
    for name, theta0 in INITIAL_SETS.items():
        ctl = AdaptiveOutputFeedback(OutputFeedbackGains(), theta0, seed002_cycles(), SAMPLE_S)
        runs[name] = (fly(ctl, realistic), ctl)
    return runs


def _summary(runs: dict) -> dict:
    ref = seed002_cycles()
    logs = [log for log, _ in runs.values()]
    err = np.max([max_error(log, ref, ERROR_FROM_S) for log in logs], axis=0)
    conv = np.max([max_error(log, ref, CONVERGED_FROM_S) for log in logs], axis=0)
    vel = np.max([np.abs(log.velocity_hat - log.qdot)[log.t >= VELOCITY_FROM_S].max(axis=0)
                  for log in logs], axis=0)
    estimates = {name: ctl.theta_hat.tolist() for name, (_, ctl) in runs.items()}
    truth = np.array(THETA_SEED002)
    rel = {name: (np.array(v) / truth - 1.0).tolist() for name, v in estimates.items()}
    spread = (np.abs(np.array(estimates["set1"]) - estimates["set2"]) / truth).max()
    return {"max_error_rad": err.tolist(), "converged_max_error_rad": conv.tolist(),
            "velocity_error_rad_s": vel.tolist(), "estimates": estimates,
            "estimate_rel_error": rel, "sets_disagree_rel": float(spread)}


def pbc_runs(realistic: bool) -> dict:
    out = {}
    for sample_s in (0.004, 0.002):
        ctl = PassivityBased(PassivityGains(), THETA_SEED002, seed002_cycles(), sample_s)
        out[f"{sample_s * 1e3:.0f}ms"] = fly(ctl, realistic, sample_s)
    return out


def reproduce() -> tuple[dict, dict]:
    """(figures, logs): the figures as the JSON of tools/reproduce/seed002.py prints them."""
    ref = seed002_cycles()
    figures, logs = {"truth": list(THETA_SEED002), "sample_s": SAMPLE_S}, {}
    for label, realistic in (("noise_free", False), ("quantized_friction", True)):
        runs = adaptive_runs(realistic)
        pbc = pbc_runs(realistic)
        summary = _summary(runs)
        summary["p1_bias_rel"] = float(np.mean([summary["estimate_rel_error"][s][0]
                                                for s in INITIAL_SETS]))
        summary["pbc_max_error_rad"] = {k: max_error(v, ref, ERROR_FROM_S)
                                        for k, v in pbc.items()}
        summary["pbc_converged_max_error_rad"] = {k: max_error(v, ref, CONVERGED_FROM_S)
                                                  for k, v in pbc.items()}
        figures[label] = summary
        logs[label] = {"adaptive": runs, "pbc": pbc}
    # the headline keys: the noise-free case, as the issue and the seed's figures 3-5 state it
    for key in ("max_error_rad", "velocity_error_rad_s", "estimates"):
        figures[key] = figures["noise_free"][key]
    return figures, logs
