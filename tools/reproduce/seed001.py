"""Reproduce seed 001's simulation (adaptive backstepping, constant force disturbance).

Writes docs/results/seed001.md and PNG plots in docs/results/seed001/.

    python tools/reproduce/seed001.py [--duration 150] [--out docs/results]

The seed's eight p_d(t) = [5 cos(0.2 t) − 5, 2.5 sin(0.4 t), −10] m is already NED (its u3
points down; z = −10 is 10 m up), flown here as the harness's figure-eight with centre
(−5, 0, −10), extents (10, −5) (mirrored in y) and a 90° phase, at full speed from t = 0 as in
the seed. The vehicle (1 kg, generic-quad-x without drag, so that the only disturbance is the
one the seed applies) starts at rest at (0, 0, −2), 8 m below the path (p_max = 1 m: the
saturation is active). Disturbances: a constant lateral wind force of 4.76 N at 45° and a
controller that believes g 5 % too large, so b̂ should converge to
b_eff = (3.366, 3.366, −0.05 m g) N.
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from companion.geometry import quat_to_rotmat  # noqa: E402
from companion.types import GRAVITY_M_S2  # noqa: E402
from sitl_plant.harness.runner import run  # noqa: E402
from sitl_plant.harness.scenario import scenario_from_mapping  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:  # run as a script from anywhere
    sys.path.insert(0, str(ROOT))

from tools.reproduce.results_page import command_line, table_page  # noqa: E402
WIND_N = 4.76
B_WIND = np.array([WIND_N / math.sqrt(2), WIND_N / math.sqrt(2), 0.0])
MASS = 1.0
B_EFF = B_WIND + np.array([0.0, 0.0, -0.05 * MASS * GRAVITY_M_S2])


def scenario(duration_s: float, yaw: str, sensors=None) -> dict:
    return {
        "airframe": {"base": "generic-quad-x", "drag": 0.0},
        "controller": {"type": "backstepping",
                       "backstepping": {"yaw": yaw, "gravity_m_s2": 1.05 * GRAVITY_M_S2}},
        "trajectory": {"type": "figure8", "center": [-5, 0, -10], "size": [10, -5],
                       "period_s": 2 * math.pi / 0.2, "ramp_s": 0, "phase_deg": 90},
        "initial": {"position": [0, 0, -2]},
        "wind": {"force_n": B_WIND.tolist()},
        "sensors": sensors or {},
        "duration_s": duration_s, "control_rate_hz": 250, "seed": 1,
    }


def body_lateral_velocity(result) -> np.ndarray:
    q = result.timeseries[:, 13:17]
    v = result.timeseries[:, 7:10]
    return np.array([(quat_to_rotmat(qi).T @ vi)[1] for qi, vi in zip(q, v)])


def b_hat(result) -> np.ndarray:
    return np.column_stack([result.column(f"est_b_{a}_n") for a in "ned"])


def settle_time(t, err, tol) -> float | None:
    outside = np.where(err > tol)[0]
    if len(outside) and outside[-1] == len(t) - 1:
        return None
    return float(t[outside[-1] + 1]) if len(outside) else 0.0


def main() -> None:
    args, figures = command_line(__doc__, "seed001", duration_s=150.0)
    d = args.duration
    wall = time.perf_counter()
    runs = {
        "zero_sideslip": run(scenario_from_mapping(scenario(d, "zero_sideslip"), "seed001")),
        "rate_damping": run(scenario_from_mapping(scenario(d, "rate_damping"), "seed001")),
        "noisy": run(scenario_from_mapping(scenario(d, "zero_sideslip", {
            "position_noise_std": 0.01, "velocity_noise_std": 0.02, "gyro_noise_std": 0.01}),
            "seed001")),
    }
    wall = time.perf_counter() - wall
    r = runs["zero_sideslip"]
    t = r.column("t_s")
    err = np.linalg.norm(r.timeseries[:, 1:4] - r.timeseries[:, 4:7], axis=1)
    b = b_hat(r)
    b_rel = np.linalg.norm(b - B_EFF, axis=1) / np.linalg.norm(B_EFF)
    t_b5 = settle_time(t, b_rel, 0.05)
    t_b1 = settle_time(t, b_rel, 0.01)
    t_sat = settle_time(t, err, 1.0)  # leaves the saturated region for good
    vy = {k: body_lateral_velocity(v) for k, v in runs.items()}
    late = t > 100.0
    noisy = runs["noisy"]
    noisy_err = np.linalg.norm(noisy.timeseries[:, 1:4] - noisy.timeseries[:, 4:7], axis=1)
    noisy_b = np.linalg.norm(b_hat(noisy)[-1] - B_EFF) / np.linalg.norm(B_EFF)
    sat_phase = t < (t_sat or 0.0)
    speed = np.linalg.norm(r.timeseries[:, 7:10], axis=1)

    def fmt(x):
        return "never" if x is None else f"{x:.1f} s"

    rows = [
        ("b̂ converges to b_eff (x, y: wind; z: −0.05 m g)", "qualitative",
         f"b̂({d:g} s) = ({b[-1, 0]:.3f}, {b[-1, 1]:.3f}, {b[-1, 2]:.3f}) N vs "
         f"({B_EFF[0]:.3f}, {B_EFF[1]:.3f}, {B_EFF[2]:.3f})"),
        ("time until ‖b̂ − b_eff‖ stays within 5 % / 1 % of ‖b_eff‖", "-",
         f"{fmt(t_b5)} / {fmt(t_b1)}"),
        ("position error", "asymptotic tracking",
         f"8.0 m at start; below p_max after {fmt(t_sat)}; max after 100 s "
         f"{err[late].max() * 100:.3f} cm; final {err[-1] * 1e3:.3f} mm"),
        ("velocity while saturated", "bounded",
         f"max speed {speed[sat_phase].max() if sat_phase.any() else float('nan'):.2f} m/s "
         f"during the first {fmt(t_sat)}; position error decreasing: "
         f"{bool(np.all(np.diff(err[sat_phase]) <= 1e-9)) if sat_phase.any() else '-'}"),
        ("lateral body velocity v_y after 100 s, zero-sideslip yaw", "v_y → 0",
         f"max |v_y| {np.abs(vy['zero_sideslip'][late]).max() * 100:.3f} cm/s"),
        ("lateral body velocity v_y after 100 s, yaw-rate damping", "-",
         f"max |v_y| {np.abs(vy['rate_damping'][late]).max() * 100:.1f} cm/s"),
        ("noisy (position 1 cm, velocity 2 cm/s, gyro 0.01 rad/s): error RMS after 100 s / b̂ error",
         "-", f"{np.sqrt(np.mean(noisy_err[late] ** 2)) * 100:.2f} cm / {noisy_b * 100:.1f} %"),
    ]

    fig = plt.figure(figsize=(12, 8), constrained_layout=True)
    ax3 = fig.add_subplot(2, 2, 1, projection="3d")
    p, pr = r.timeseries[:, 1:4], r.timeseries[:, 4:7]
    ax3.plot(p[:, 1], p[:, 0], -p[:, 2], lw=1, label="vehicle")
    ax3.plot(pr[:, 1], pr[:, 0], -pr[:, 2], "k--", lw=1, label="reference")
    ax3.set_xlabel("east (m)")
    ax3.set_ylabel("north (m)")
    ax3.set_zlabel("altitude (m)")
    ax3.legend()
    ax = fig.add_subplot(2, 2, 2)
    for i, axis in enumerate("NED"):
        line, = ax.plot(t, b[:, i], lw=1, label=f"b̂ {axis}")
        ax.axhline(B_EFF[i], color=line.get_color(), ls="--", lw=0.8)
    ax.set_ylabel("force (N)")
    ax.set_xlabel("time (s)")
    ax.legend()
    ax.set_title("disturbance estimate (dashed: b_eff)")
    ax = fig.add_subplot(2, 2, 3)
    ax.semilogy(t, np.maximum(err, 1e-6), lw=1)
    ax.axhline(1.0, color="k", ls=":", lw=0.8)
    ax.set_ylabel("position error (m)")
    ax.set_xlabel("time (s)")
    ax = fig.add_subplot(2, 2, 4)
    for k in ("zero_sideslip", "rate_damping"):
        ax.plot(t, vy[k], lw=1, label=k.replace("_", " "))
    ax.set_ylabel("body-y velocity v_y (m/s)")
    ax.set_xlabel("time (s)")
    ax.legend()
    fig.savefig(figures / "seed001.png", dpi=100)
    plt.close(fig)

    lines = table_page(
        "Seed 001 reproduced: adaptive backstepping with a constant force disturbance",
        "Table: seed 001 (Cabecinhas, Cunha, Silvestre, slides of July 2010; it has no numeric "
        "results) versus this project's harness, regenerated by "
        f"`python tools/reproduce/seed001.py` ({d:g} s simulated per run, {wall:.0f} s of wall "
        "time).", ("quantity", "seed", "ours"), rows)
    lines += [
        "",
        "## Set-up",
        "",
        "- Gains (the seed gives none): k₁ = 1, c₂ = c₃ = c₄ = 2, Γ = 0.5 I, p_max = 1 m, "
        "yaw l₁ = 1, l₂ = 2 (zero sideslip) or k₃ = 2 (rate damping); 250 Hz control, "
        "1 kHz physics, 20 ms rotor lag.",
        "- The trajectory starts at full speed (ṗ_d(0) = (0, 1, 0) m/s), as in the seed; the "
        "vehicle starts at rest 8 m below it.",
        "- b_eff = wind + m (g − ĝ) e3 with ĝ = 1.05 g: the estimate absorbs the gravity error "
        "in z.",
        "",
        "![seed 001](seed001/seed001.png)",
    ]
    (args.out / "seed001.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines[:len(rows) + 6]))


if __name__ == "__main__":
    main()
