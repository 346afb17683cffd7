"""Reproduce seed 000's experiment (ICL adaptive geometric control) in the in-process harness.

Writes docs/results/seed000.md (a table of the seed's figures beside ours) and PNG plots of
the estimates against the truth in docs/results/seed000/.

    python tools/reproduce/seed000.py [--duration 120] [--out docs/results]

Every run flies seed000-quad (1.16 kg, J = diag(0.013, 0.013, 0.024)) through the seed's
waypoints (0,0) -> (0.6,-0.6) -> (0,0.6) -> (-0.6,-0.6) -> (0,0) m at 1 m altitude as a
quintic spline (C4, 2.5 s per segment, a 10 s loop flown again and again), with a yaw
oscillation of 30 deg amplitude and 4 s period for J_zz. The controller starts from a wrong
belief: mass 30 % low, inertia +50 % / -30 % / -50 % on x / y / z.
"""

from __future__ import annotations

import copy
import math
import sys
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from sitl_plant.harness.runner import run  # noqa: E402
from sitl_plant.harness.scenario import scenario_from_mapping  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:  # run as a script from anywhere
    sys.path.insert(0, str(ROOT))

from tools.reproduce.results_page import command_line, figure_links, table_page  # noqa: E402
TRUE_M = 1.16
TRUE_J = np.array([0.013, 0.013, 0.024])
BELIEF = {"mass": 0.7 * TRUE_M, "inertia": [0.013 * 1.5, 0.013 * 0.7, 0.024 * 0.5]}
IMU_NOISE = {"gyro_noise_std": 0.01, "accel_noise_std": 0.1, "position_noise_std": 0.002,
             "velocity_noise_std": 0.02}
NO_ESTIMATOR = {"rate_observer": {"enabled": False}, "history": {"regressor_filter_s": 0.0}}
# Seed 000's firmware (ncrl-flight-control 1ac2354): 400 Hz, ten one-sample windows in a FIFO,
# Γ_m = 0.1, Γ_J = 8, k_cl,m = 7.5, k_cl,J = 5, no estimator; its law as published (model: seed),
# every window taken (no outlier rule).
FIRMWARE = {"adaptation": {"gamma_m": 0.1, "gamma_j": 8.0, "k_cl_m": 7.5, "k_cl_j": 5.0,
                           "model": "seed"},
            "history": {"window_s": 0.0025, "size": 10, "selection": "fifo",
                        "regressor_filter_s": 0.0, "reject_outliers": False},
            "rate_observer": {"enabled": False}}


def scenario(duration_s: float, controller: str = "icl", sensors=None, events=None,
             control_rate_hz: float = 250.0, physics_rate_hz: float = 1000.0, **keys) -> dict:
    loops = int(math.ceil(duration_s / 10.0)) + 1
    return {
        "airframe": "seed000-quad",
        "controller": {"type": controller, "belief": copy.deepcopy(BELIEF), **copy.deepcopy(keys)},
        "trajectory": {"type": "waypoints", "segment_s": 2.5, "repeat": loops,
                       "points": [[0, 0, -1], [0.6, -0.6, -1], [0, 0.6, -1], [-0.6, -0.6, -1],
                                  [0, 0, -1]],
                       "yaw_amplitude_deg": 30, "yaw_period_s": 4.0},
        "sensors": sensors or {}, "events": events or [], "duration_s": duration_s,
        "physics_rate_hz": physics_rate_hz, "control_rate_hz": control_rate_hz, "seed": 7,
    }


def at(result, column, t_s):
    t = result.column("t_s")
    return result.column(column)[min(np.searchsorted(t, t_s), len(t) - 1)]


def inertia_at(result, t_s):
    t = result.column("t_s")
    return result.timeseries[min(np.searchsorted(t, t_s), len(t) - 1), 25:28]


def pct(x) -> str:
    return ", ".join(f"{v * 100:+.1f} %" for v in np.atleast_1d(x))


def first_time_within(result, tol: float, t_from: float = 0.0) -> float | None:
    """Earliest time after which the mass estimate stays within ``tol`` of the truth."""
    t = result.column("t_s")
    err = np.abs(result.column("est_mass_kg") / result.column("truth_mass_kg") - 1)
    outside = np.where((t >= t_from) & (err > tol))[0]
    if len(outside) and outside[-1] == len(t) - 1:
        return None
    return float(t[outside[-1] + 1]) if len(outside) else t_from


def first_time_inertia_within(result, tol: float) -> float | None:
    t = result.column("t_s")
    err = np.abs(result.timeseries[:, 25:28] / TRUE_J - 1).max(axis=1)
    outside = np.where(err > tol)[0]
    if len(outside) and outside[-1] == len(t) - 1:
        return None
    return float(t[outside[-1] + 1]) if len(outside) else 0.0


def plot_estimates(results: dict, path: Path, title: str) -> None:
    fig, axes = plt.subplots(4, 1, figsize=(10, 10), sharex=True, constrained_layout=True)
    for label, result in results.items():
        t = result.column("t_s")
        axes[0].plot(t, result.column("est_mass_kg"), lw=1, label=label)
        for i, axis in enumerate(("xx", "yy", "zz")):
            axes[i + 1].plot(t, result.column(f"est_j{axis}_kg_m2"), lw=1, label=label)
    any_result = next(iter(results.values()))
    t = any_result.column("t_s")
    axes[0].plot(t, any_result.column("truth_mass_kg"), "k--", lw=1.2, label="truth")
    axes[0].set_ylabel("mass (kg)")
    for i, axis in enumerate(("xx", "yy", "zz")):
        axes[i + 1].plot(t, any_result.column(f"truth_j{axis}_kg_m2"), "k--", lw=1.2,
                         label="truth")
        axes[i + 1].set_ylabel(f"J{axis} (kg m²)")
    axes[0].legend(loc="lower right", fontsize=8)
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(title)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_z(results: dict, path: Path) -> None:
    fig, ax = plt.subplots(figsize=(10, 3.5), constrained_layout=True)
    for label, result in results.items():
        t = result.column("t_s")
        ax.plot(t, (result.column("p_d_m") - result.column("p_ref_d_m")) * 100, lw=1, label=label)
    ax.set_ylabel("z error (cm, + = below)")
    ax.set_xlabel("time (s)")
    ax.legend()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main() -> None:
    args, figures = command_line(__doc__, "seed000", duration_s=120.0)
    d = args.duration

    specs = {
        "icl": scenario(d),
        "icl_noisy": scenario(d, sensors=IMU_NOISE),
        "icl_noisy_no_estimator": scenario(d, sensors=IMU_NOISE, **NO_ESTIMATOR),
        "firmware_noisy": scenario(d, sensors=IMU_NOISE, control_rate_hz=400.0,
                                   physics_rate_hz=2000.0, **FIRMWARE),
        "firmware": scenario(d, control_rate_hz=400.0, physics_rate_hz=2000.0, **FIRMWARE),
        "adaptive": scenario(d, controller="adaptive"),
        "geometric": scenario(d, controller="geometric"),
        "payload": scenario(d, sensors=IMU_NOISE,
                            events=[{"t": d / 2, "payload": {"mass": 0.25 * TRUE_M}}]),
    }
    results = {}
    wall = time.perf_counter()
    for name, doc in specs.items():
        results[name] = run(scenario_from_mapping(doc, f"seed000:{name}"))
        assert results[name].status == "ok", (name, results[name].status)
    wall = time.perf_counter() - wall

    r = results
    mass_err = {k: at(r[k], "est_mass_kg", 30.0) / TRUE_M - 1
                for k in ("icl", "icl_noisy", "icl_noisy_no_estimator", "firmware_noisy")}
    j_err = {k: inertia_at(r[k], 60.0) / TRUE_J - 1
             for k in ("icl", "icl_noisy", "icl_noisy_no_estimator", "firmware_noisy",
                       "firmware", "adaptive")}
    j_end = {k: inertia_at(r[k], d) / TRUE_J - 1 for k in j_err}
    z = {k: r[k].tracking["z_steady_state_error_m"] for k in ("icl", "icl_noisy", "geometric")}
    recovery_t = first_time_within(r["payload"], 0.02, d / 2)
    recovery = None if recovery_t is None else recovery_t - d / 2
    t_mass_05 = first_time_within(r["icl"], 0.005)
    t_mass_1 = first_time_within(r["icl_noisy"], 0.01)
    t_j_3 = first_time_inertia_within(r["icl"], 0.03)
    t_j_8 = first_time_inertia_within(r["icl_noisy"], 0.08)

    def t_str(value):
        return "never" if value is None else f"{value:.1f} s"

    plot_estimates({"ICL": r["icl"], "adaptive (k_cl = 0)": r["adaptive"]},
                   figures / "noise_free.png", "Noise-free: ICL vs plain adaptive")
    plot_estimates({"ICL + estimator": r["icl_noisy"],
                    "ICL, no estimator": r["icl_noisy_no_estimator"],
                    "firmware settings (1-sample FIFO)": r["firmware_noisy"]},
                   figures / "noisy.png", "IMU noise (gyro 0.01 rad/s)")
    plot_estimates({"ICL + estimator": r["payload"]}, figures / "payload.png",
                   f"+25 % payload at t = {d / 2:g} s (IMU noise)")
    plot_z({"ICL": r["icl"], "geometric, same wrong belief": r["geometric"]},
           figures / "z_error.png")

    rows = [
        ("mass estimate, noise-free, at 30 s", "1 % (1.15 vs 1.16 kg, flight)",
         f"{pct(mass_err['icl'])} (within 0.5 % from {t_str(t_mass_05)})", "<= 0.5 % in 30 s"),
        ("mass estimate, IMU noise, at 30 s", "1 %",
         f"{pct(mass_err['icl_noisy'])} (within 1 % from {t_str(t_mass_1)})", "<= 1 % in 30 s"),
        ("mass estimate, IMU noise, no estimator / firmware settings, at 30 s", "-",
         f"{pct(mass_err['icl_noisy_no_estimator'])} / {pct(mass_err['firmware_noisy'])}", ""),
        ("inertia, noise-free, at 60 s", "-",
         f"{pct(j_err['icl'])} (all within 3 % from {t_str(t_j_3)})", "<= 3 % per axis in 60 s"),
        ("inertia, gyro noise + estimator, at 60 s", "0 / +7.7 / -8.3 % ([0.013, 0.014, 0.022])",
         f"{pct(j_err['icl_noisy'])} (all within 8 % from {t_str(t_j_8)})",
         "<= 8 % per axis in 60 s"),
        ("inertia, gyro noise, no estimator, at 60 s", "-75...-86 % ([0.0033, 0.0032, 0.0033])",
         pct(j_err["icl_noisy_no_estimator"]), "(seed's failure case)"),
        ("inertia, firmware settings + gyro noise, at 60 / "
         f"{d:g} s", "-75...-86 %", f"{pct(j_err['firmware_noisy'])} / {pct(j_end['firmware_noisy'])}",
         "(seed's failure case)"),
        ("inertia, firmware settings, noise-free, at 60 s", "-", pct(j_err["firmware"]), ""),
        ("z steady-state error, ICL (noise-free / noisy)", "< 0.5 cm",
         f"{z['icl'] * 100:.3f} / {z['icl_noisy'] * 100:.3f} cm", "<= 0.5 cm"),
        ("z steady-state error, geometric, same wrong belief", "> 10 cm",
         f"{z['geometric'] * 100:.1f} cm", "measured"),
        (f"inertia, plain adaptive (k_cl = 0), noise-free, at {d:g} s", "does not converge",
         pct(j_end["adaptive"]), "ICL converges, adaptive does not"),
        (f"inertia, ICL, noise-free, at {d:g} s", "converges", pct(j_end["icl"]), ""),
        ("mass after a +25 % payload step, back within 2 %", "-",
         "never" if recovery is None else f"{recovery:.1f} s", "<= 15 s"),
    ]
    lines = table_page("Seed 000 reproduced: ICL adaptive geometric control",
                       "Table: seed 000 (NCRL, NYCU slides) versus this project's harness, "
                       "regenerated by `python tools/reproduce/seed000.py` "
                       f"({len(specs)} runs of {d:g} s simulated, {wall:.0f} s of wall time).",
                       ("quantity", "seed", "ours", "target"), rows)
    lines += [
        "",
        "Estimation errors are estimate / truth − 1 on (x, y, z).",
        "",
        "## Set-up",
        "",
        "- Vehicle: `seed000-quad`, 1.16 kg, J = diag(0.013, 0.013, 0.024) kg m², quad X, "
        "0.1625 m arm, 20 ms rotor lag; physics RK4 at 1 kHz, control at 250 Hz (the "
        "firmware-settings runs at 400 Hz like the lab's firmware, physics at 2 kHz).",
        "- Trajectory: the seed's waypoints (0,0), (0.6,−0.6), (0,0.6), (−0.6,−0.6), (0,0) m "
        "at 1 m altitude through a quintic spline (C⁴, at rest at the ends), 2.5 s per "
        "segment, the 10 s loop repeated; yaw 30° sin(2πt/4 s), ramped in over the first "
        "period. The loop's lateral accelerations excite roll and pitch, the yaw oscillation "
        "excites J_zz.",
        "- Initial belief: mass 0.812 kg (30 % low), inertia [0.0195, 0.0091, 0.012] "
        "(+50 %, −30 %, −50 %). Gains: seed 000's firmware gains scaled to the belief; "
        "c₁ = c₂ = 0.1, Γ_m = 0.1 (firmware), Γ_J = 0.02, k_cl,m = 0.05, k_cl,J = 1000; "
        "windows of 0.5 s, a stack of 20 selected by λ_min, increments low-pass filtered "
        "at 0.1 s.",
        "- IMU noise (\"realistic\"): gyro 0.01 rad/s, accelerometer 0.1 m/s², position "
        "2 mm, velocity 0.02 m/s per sample. \"Estimator\" is seed 000's angular-velocity "
        "observer (gain 0.2) in the control law together with the filtered regressors; "
        "\"no estimator\" turns both off (raw gyro everywhere).",
        "- Firmware settings: ten one-sample windows in a FIFO (a 25 ms history), "
        "Γ_m = 0.1, Γ_J = 8, k_cl,m = 7.5, k_cl,J = 5, no estimator, as in "
        "ncrl-flight-control 1ac2354.",
        "",
        "## Plots",
        "",
        *figure_links("seed000", ("noise-free", "noise_free"), ("noisy", "noisy"),
                      ("payload", "payload"), ("z error", "z_error")),
        "## Reading the results",
        "",
        "- The seed's inertia failure (estimates 75-86 % low with gyro noise) comes from "
        "one-sample windows: ΔΩ over 2.5 ms is mostly noise, and least squares with noise in "
        "the regressor shrinks the estimate. The firmware-settings rows show the same "
        "collapse here. Long windows, filtered increments and a selected stack remove it.",
        "- Plain adaptive control (the gradient term alone) keeps the loop stable and finds the "
        "mass slowly (gravity excites it all the time), but the inertia estimate goes "
        "nowhere in particular: nothing in the tracking error demands the truth.",
        "- The geometric controller's altitude offset with the same belief is "
        "(m − m̂) g / k_z, with k_z scaled to the 0.812 kg belief.",
    ]
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "seed000.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines[:len(rows) + 6]))


if __name__ == "__main__":
    main()
