"""Reproduce seed 003's flight tests (quaternion attitude control with MRAC) in the harness.

Writes docs/results/seed003.md and PNG plots in docs/results/seed003/.

    python tools/reproduce/seed003.py [--out docs/results]

Vehicle: seed003-quad (2.856 kg, J = diag(0.07, 0.08, 0.12), + layout, 0.2 m arm, 13.73 N per
rotor, so at most 2.74 N m per roll/pitch axis). The controller believes the seed code's
J_D = diag(0.31, 0.23, 0.42) (443 / 288 / 350 % of true). Adaptation is switched on at
t = 20 s as in the seed. The payload is the seed's two 0.5 kg masses under two motors: 1 kg
at (0.1, 0.1, 0) m from the centre (a 0.98 N m gravity torque on x and y at hover, and the
mass, inertia and centre of mass of the vehicle change with it).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from companion.airframes import load_airframe  # noqa: E402
from companion.control.mrac import MracGains, lqr_position_gains  # noqa: E402
from companion.geometry import euler_from_quat  # noqa: E402
from sitl_plant.harness.attitude import fly_attitude  # noqa: E402
from sitl_plant.harness.runner import run  # noqa: E402
from sitl_plant.harness.scenario import scenario_from_mapping  # noqa: E402
from sitl_plant.physics.plant import Plant  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:  # run as a script from anywhere
    sys.path.insert(0, str(ROOT))

from tools.reproduce.results_page import command_line, figure_links, table_page  # noqa: E402
TRUTH = load_airframe("seed003-quad")
J_D = [0.31, 0.23, 0.42]
BELIEF = load_airframe({"base": "seed003-quad", "inertia": J_D})
PAYLOAD = {"mass": 1.0, "inertia": [0.01, 0.01, 0.02], "offset": [0.1, 0.1, 0.0]}


def known_payload_airframe():
    plant = Plant(TRUTH)
    plant.reset([0, 0, -10], np.zeros(3), [1, 0, 0, 0], np.zeros(3))
    plant.attach_payload(PAYLOAD["mass"], np.array(PAYLOAD["inertia"]), np.array(PAYLOAD["offset"]))
    return plant.truth_airframe()


def stats(r, a, b):
    e = r.error_deg("command")
    m = (r.t_s >= a) & (r.t_s < b)
    return float(np.sqrt(np.mean(e[m] ** 2))), float(e[m].max())


def helix(adapt_from_s, payload):
    doc = {"airframe": "seed003-quad",
           "controller": {"type": "mrac", "belief": {"inertia": J_D},
                          "mrac": {"adapt_from_s": adapt_from_s, "gamma_lambda": 50.0}},
           "trajectory": {"type": "circle", "center": [0, 0, -2], "radius": 2, "period_s": 20,
                          "ramp_s": 0, "climb_m_s": 0.1},
           "initial": {"position": [0, 0, -2]},
           "events": [{"t": 0, "payload": PAYLOAD}] if payload else [],
           "duration_s": 40, "control_rate_hz": 500, "physics_rate_hz": 2000}
    return run(scenario_from_mapping(doc, "seed003 helix"))


def helix_rms(result, a, b):
    t = result.column("t_s")
    err = np.linalg.norm(result.timeseries[:, 1:4] - result.timeseries[:, 4:7], axis=1)
    return float(np.sqrt(np.mean(err[(t >= a) & (t < b)] ** 2)))


def plot_attitude(runs: dict, path: Path, title: str) -> None:
    fig, axes = plt.subplots(4, 1, figsize=(11, 10), sharex=True, constrained_layout=True)
    any_run = next(iter(runs.values()))
    ref = np.degrees([euler_from_quat(q)[:2] for q in any_run.q_ref])
    for i, name in enumerate(("roll", "pitch")):
        axes[i].plot(any_run.t_s, ref[:, i], "k:", lw=1, label="reference")
        for label, r in runs.items():
            axes[i].plot(r.t_s, np.degrees([euler_from_quat(q)[i] for q in r.q]), lw=1,
                         label=label)
        axes[i].set_ylabel(f"{name} (deg)")
        axes[i].axvline(20.0, color="r", ls="--", lw=0.8)
    axes[0].legend(loc="upper right", fontsize=8)
    limit = 0.2 * (13.73 - TRUTH.motor.thrust_min_n)
    for i, name in enumerate(("x", "y")):
        for label, r in runs.items():
            axes[2 + i].plot(r.t_s, r.moment_nm[:, i], lw=0.8, label=f"{label} applied")
        axes[2 + i].axhline(limit, color="k", ls="--", lw=0.8)
        axes[2 + i].axhline(-limit, color="k", ls="--", lw=0.8)
        axes[2 + i].set_ylabel(f"moment {name} (N m)")
    axes[-1].set_xlabel("time (s)  [red: adaptation on; dashed black: rotor limits]")
    fig.suptitle(title)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_helix(results: dict, path: Path) -> None:
    fig = plt.figure(figsize=(11, 4.5), constrained_layout=True)
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    ax = fig.add_subplot(1, 2, 2)
    for label, r in results.items():
        p = r.timeseries[:, 1:4]
        ax3.plot(p[:, 1], p[:, 0], -p[:, 2], lw=1, label=label)
        t = r.column("t_s")
        ax.plot(t, np.linalg.norm(p - r.timeseries[:, 4:7], axis=1), lw=1, label=label)
    pr = next(iter(results.values())).timeseries[:, 4:7]
    ax3.plot(pr[:, 1], pr[:, 0], -pr[:, 2], "k--", lw=1, label="reference")
    ax3.set_xlabel("east (m)")
    ax3.set_ylabel("north (m)")
    ax3.set_zlabel("altitude (m)")
    ax.axvline(20.0, color="r", ls="--", lw=0.8)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("position error (m)")
    ax.legend(fontsize=8)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main() -> None:
    args, figures = command_line(__doc__, "seed003")
    wall = time.perf_counter()
    gains = MracGains(adapt_from_s=20.0, gamma_lambda=50.0)
    seed_gains = MracGains(adapt_from_s=20.0, gamma_theta=2.0, gamma_lambda=2.0)
    a = {
        "nominal": fly_attitude(TRUTH, TRUTH, gains, 40.0, adaptive=False),
        "baseline": fly_attitude(TRUTH, BELIEF, gains, 40.0, adaptive=False),
        "mrac": fly_attitude(TRUTH, BELIEF, gains, 40.0),
        "mrac_seed_gains": fly_attitude(TRUTH, BELIEF, seed_gains, 40.0),
        "p_nominal": fly_attitude(TRUTH, known_payload_airframe(), gains, 40.0, payload=PAYLOAD,
                                  adaptive=False),
        "p_baseline": fly_attitude(TRUTH, BELIEF, gains, 40.0, payload=PAYLOAD, adaptive=False),
        "p_mrac": fly_attitude(TRUTH, BELIEF, gains, 40.0, payload=PAYLOAD),
        "p_mrac_seed_gains": fly_attitude(TRUTH, BELIEF, seed_gains, 40.0, payload=PAYLOAD),
    }
    h = {"baseline": helix(1e9, False), "baseline_payload": helix(1e9, True),
         "mrac_payload": helix(20.0, True)}
    wall = time.perf_counter() - wall

    def cell(r, a_, b_):
        rms, mx = stats(r, a_, b_)
        return f"{rms:.2f} / {mx:.1f}"

    k_p, k_d = lqr_position_gains()
    rows = [
        ("K_pos from LQR, Q = diag(10, 1), R = 1", "3.16, 2.71", f"{k_p:.4f}, {k_d:.4f}"),
        ("Test 1: attitude error, [5, 20] s, before adaptation (RMS / max, deg)", "noticeable offsets",
         f"baseline {cell(a['baseline'], 5, 20)}; nominal (J known) {cell(a['nominal'], 5, 20)}"),
        ("Test 1: attitude error, [23, 40] s, adaptation on", "\"almost perfect\"",
         f"baseline {cell(a['baseline'], 23, 40)}; MRAC {cell(a['mrac'], 23, 40)}; "
         f"MRAC, seed's Γ = 2: {cell(a['mrac_seed_gains'], 23, 40)}; nominal {cell(a['nominal'], 23, 40)}"),
        ("Test 1: RMS after / before switch-on (seed notes propose <= 0.5)", "-",
         f"{stats(a['mrac'], 23, 40)[0] / stats(a['mrac'], 5, 20)[0]:.2f}"),
        ("Test 1: inertia from Λ̂ at 40 s (kg m²; truth 0.07, 0.08, 0.12)", "not claimed",
         ", ".join(f"{v:.3f}" for v in a["mrac"].inertia_estimate)),
        ("Test 2 (payload): attitude error, [5, 20] s", "large constant deviation",
         f"baseline {cell(a['p_baseline'], 5, 20)}"),
        ("Test 2 (payload): attitude error, [23, 40] s", "removed \"almost immediately\"",
         f"baseline {cell(a['p_baseline'], 23, 40)}; MRAC {cell(a['p_mrac'], 23, 40)}; "
         f"MRAC, Γ = 2: {cell(a['p_mrac_seed_gains'], 23, 40)}; "
         f"known-parameter baseline {cell(a['p_nominal'], 23, 40)}"),
        ("Test 2: MRAC RMS / known-parameter RMS (target <= 1.2)", "-",
         f"{stats(a['p_mrac'], 23, 40)[0] / stats(a['p_nominal'], 23, 40)[0]:.2f}"),
        ("Test 3: helix, no payload, position error RMS [10, 40] s", "near-perfect",
         f"{helix_rms(h['baseline'], 10, 40) * 100:.2f} cm"),
        ("Test 4: helix with payload, RMS [10, 20] s (before adaptation)", "large offsets",
         f"baseline {helix_rms(h['baseline_payload'], 10, 20):.2f} m; "
         f"MRAC {helix_rms(h['mrac_payload'], 10, 20):.2f} m"),
        ("Test 4: helix with payload, RMS [30, 40] s", "nominal again",
         f"baseline {helix_rms(h['baseline_payload'], 30, 40):.2f} m; "
         f"MRAC {helix_rms(h['mrac_payload'], 30, 40) * 100:.2f} cm"),
        ("Test 4: mass estimate at 40 s (truth 3.856 kg)", "not estimated",
         f"{h['mrac_payload'].estimates['mass']:.3f} kg"),
    ]
    plot_attitude({"baseline": a["baseline"], "MRAC": a["mrac"]}, figures / "test1.png",
                  "Test 1: attitude square, J_D 3.5x too large")
    plot_attitude({"baseline": a["p_baseline"], "MRAC": a["p_mrac"]}, figures / "test2.png",
                  "Test 2: attitude square with an unknown payload on two arms")
    plot_helix({"baseline": h["baseline_payload"], "MRAC (on at 20 s)": h["mrac_payload"]},
               figures / "helix.png")
    lines = table_page("Seed 003 reproduced: quaternion attitude control with MRAC",
                       "Table: seed 003 (Graesdal, MIT 2.152 slides) versus this project's "
                       "harness, regenerated by `python tools/reproduce/seed003.py` "
                       f"({wall:.0f} s of wall time).", ("quantity", "seed", "ours"), rows)
    lines += [
        "",
        "Attitude errors are the angle between the attitude and the command filter's output "
        "(what the loop tracks), in degrees.",
        "",
        "## Set-up",
        "",
        "- Attitude tests: the seed code's roll/pitch square (40 s), collective thrust at the "
        "true weight over the tilt, control at 1 kHz, physics at 4 kHz; gains k_q = 60, "
        "k_ω = 10, k_e = 25, γ_τ = 350, command filter ω₀ = 11 rad/s, D = 1 (the seed's); "
        "Γ_Θ = Γ_Λ = 50 (the seed's 2 is shown beside it); projection on; pseudo-control "
        "hedging while a motor saturates.",
        "- \"Nominal\" is the baseline told the true inertia; for the payload test the "
        "known-parameter baseline is told the vehicle with its payload (mass, inertia, centre "
        "of mass), the best a fixed controller can do with the same rotors.",
        "- Helix: r(t) = (2 cos θ, 2 sin θ, −2 − 0.1 t) m, θ = 2π t / 20 s (two turns in 40 s, "
        "climbing 4 m), started at rest 2 m off the path at (0, 0, −2) (the seed starts at "
        "the origin, which is the ground here); 500 Hz control; the adaptive mass (seed 000's "
        "ICL law) and the attitude MRAC both switch on at 20 s.",
        "",
        "## Plots",
        "",
        *figure_links("seed003", ("test 1", "test1"), ("test 2", "test2"),
                      ("helix", "helix")),
        "## Reading the results",
        "",
        "- With a 3.5× inertia belief the baseline's torque requests exceed the rotors' "
        "2.74 N m several-fold at every step; the command saturates and the attitude "
        "overshoots. MRAC learns Λ (the inertia from Λ̂ approaches the truth on roll and "
        "pitch; yaw is barely excited) and the payload torque (τ̂_d).",
        "- Without hedging the reference model runs ahead of the saturated plant and the "
        "estimates wind up (43° RMS in the payload test); with the seed's Γ = 2 Λ̂ learns "
        "too slowly under this much saturation to remove the baseline's overshoot.",
        "- The seed notes' proposed ratio (error after / before switch-on <= 0.5) is not "
        "reached: measured 0.56, because the error before switch-on (with the baseline's "
        "overshoot) is only 2.7 times the nominal controller's, and MRAC ends at 1.5 times "
        "the nominal under the same saturation.",
    ]
    (args.out / "seed003.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines[:len(rows) + 6]))


if __name__ == "__main__":
    main()
