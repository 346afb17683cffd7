"""Reproduce seed 002 (Pagilla & Tomizuka 2001: adaptive output feedback of a two-link arm).

Writes docs/results/seed002.md and PNG plots in docs/results/seed002/; with --json prints one
JSON object instead of the summary line (max_error_rad, velocity_error_rad_s, estimates, truth
and the rest of :func:`robot_arm.sim.seed002.reproduce`).

    python tools/reproduce/seed002.py [--out docs/results] [--json]
"""

from __future__ import annotations

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from robot_arm.control.trajectories import seed002_cycles  # noqa: E402
from robot_arm.sim import seed002  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:  # run as a script from anywhere
    sys.path.insert(0, str(ROOT))

from tools.reproduce.results_page import figure_links, reproduction, table_page  # noqa: E402


def plot(logs: dict, folder: Path) -> None:
    ref = seed002_cycles()
    runs = logs["noise_free"]["adaptive"]
    fig, axes = plt.subplots(2, 1, figsize=(8, 6.5), sharex=True)
    for name, (log, _) in runs.items():
        q_d, _ = seed002.desired(log, ref)
        for j, style in ((0, "-"), (1, "--")):
            axes[0].plot(log.t, log.q[:, j] - q_d[:, j], style, label=f"{name}, joint {j + 1}")
            axes[1].plot(log.t, log.velocity_hat[:, j] - log.qdot[:, j], style,
                         label=f"{name}, joint {j + 1}")
    pbc = logs["noise_free"]["pbc"]["4ms"]
    q_d, _ = seed002.desired(pbc, ref)
    axes[0].plot(pbc.t, pbc.q[:, 0] - q_d[:, 0], ":", color="k", label="PBC 4 ms, joint 1")
    axes[0].set_ylim(-0.012, 0.012)
    axes[0].set_ylabel("e1 (rad)")
    axes[1].set_ylim(-0.25, 0.25)
    axes[1].set_ylabel("x2_hat - x2 (rad/s)")
    axes[1].set_xlabel("t (s)")
    for ax in axes:
        ax.grid(True)
        ax.legend(fontsize=7, ncol=2)
    fig.suptitle("Seed 002: adaptive output feedback, noise-free")
    fig.tight_layout()
    fig.savefig(folder / "errors.png", dpi=90)
    plt.close(fig)


def estimate_plot(folder: Path) -> None:
    """p_hat over time from both sets (a separate pass recording the estimates)."""
    from robot_arm.control.output_feedback import AdaptiveOutputFeedback, OutputFeedbackGains

    class Recording(AdaptiveOutputFeedback):
        def update(self, t, q):
            tau = super().update(t, q)
            self.history.append(self.theta_hat.copy())
            return tau
    fig, ax = plt.subplots(figsize=(8, 4))
    for name, theta0 in seed002.INITIAL_SETS.items():
        ctl = Recording(OutputFeedbackGains(), theta0, seed002_cycles(), seed002.SAMPLE_S)
        ctl.history = []
        log = seed002.fly(ctl, realistic=False)
        ratio = np.array(ctl.history) / np.array(seed002.THETA_SEED002)
        for i, style in enumerate(("-", "--", ":")):
            ax.plot(log.t, ratio[:, i], style, label=f"{name}: p{i + 1}")
    ax.set_ylim(0, 3)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("p_hat / p")
    ax.grid(True)
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(folder / "estimates.png", dpi=90)
    plt.close(fig)


def fmt(values, digits=4) -> str:
    return ", ".join(f"{v:.{digits}f}" for v in values)


def write_markdown(f: dict, wall: float, path: Path) -> None:
    nf, qf = f["noise_free"], f["quantized_friction"]
    ratio = np.array(nf["converged_max_error_rad"]) / nf["pbc_converged_max_error_rad"]["4ms"]
    rows = [
        ("max abs e1 after 2 s, joints 1 / 2 (rad)", "about 0.01 / 0.015",
         fmt(nf["max_error_rad"]), fmt(qf["max_error_rad"])),
        ("max abs e1 over 8-16 s, parameters converged (rad)", "-",
         fmt(nf["converged_max_error_rad"]), fmt(qf["converged_max_error_rad"])),
        ("max abs velocity-estimate error after 1 s (rad/s)", "< 0.2, both links",
         fmt(nf["velocity_error_rad_s"], 3), fmt(qf["velocity_error_rad_s"], 3)),
        ("p_hat at 16 s from (1.5, 0.01, 0.3)", "close to (3.6, 0.2, 0.15)",
         fmt(nf["estimates"]["set1"], 3), fmt(qf["estimates"]["set1"], 3)),
        ("p_hat at 16 s from (6.0, 0.5, 0.6)", "close to (3.6, 0.2, 0.15)",
         fmt(nf["estimates"]["set2"], 3), fmt(qf["estimates"]["set2"], 3)),
        ("p1 bias", "slight (friction)", f"{nf['p1_bias_rel'] * 100:+.1f} %",
         f"{qf['p1_bias_rel'] * 100:+.1f} %"),
        ("PBC (exact parameters, finite differences), 4 ms: max abs e1 after 2 s", "similar",
         fmt(nf["pbc_max_error_rad"]["4ms"]), fmt(qf["pbc_max_error_rad"]["4ms"])),
        ("PBC, 2 ms", "similar to 4 ms", fmt(nf["pbc_max_error_rad"]["2ms"]),
         fmt(qf["pbc_max_error_rad"]["2ms"])),
        ("proposed (8-16 s) / PBC 4 ms, joints 1 / 2", "about 1", fmt(ratio, 2), "-"),
    ]
    lines = table_page(
        "Seed 002 reproduced: adaptive output feedback of a two-link arm",
        "Table: seed 002 (Pagilla & Tomizuka, Automatica 2001, figs. 3-12) against this "
        "project's simulation, regenerated by `python tools/reproduce/seed002.py` "
        f"({wall:.0f} s of wall time).",
        ("quantity", "seed (experiment)", "ours, noise-free",
         "ours, encoder 156,400 counts/rev + Coulomb 1 / 0.3 N m"), rows)
    lines += [
        "",
        "## Set-up",
        "",
        "- Arm: p = (3.6, 0.2, 0.15) kg m² (the seed's), C11 corrected to -p3 q2' s2, torque "
        "limits 245 / 40 N m; RK4 at 0.1 ms (`robot_arm/sim/two_link.py`).",
        "- Trajectory: 14 cycles in 16 s (2 s accelerating, 12 x 1 s, 2 s decelerating), the "
        "joint-space surrogate q_i = q_i0 + A_i sin(phi + phi_i), A = (0.32, 0.8) rad, peak "
        "speeds 2.0 and 5.0 rad/s (`robot_arm/control/trajectories.py`). The seed's Cartesian "
        "circle and link lengths are not given.",
        "- Proposed law (`robot_arm/control/output_feedback.py`), sampled at 4 ms: K_p = (1500, "
        "100), K_d = (250, 15), lambda_c = 5, eta1 = 25, eta2 = 75, Gamma = (5, 0.5, 0.5). "
        "The seed gives no gains. With seed-notes' starting observer gains (50, 150) the 4 ms "
        "loop settles on estimates 2.8x the truth (eta2 T = 0.6); at 1 ms they converge, so it "
        "is the sampling, and (25, 75) converges at 4 ms.",
        "- PBC (`robot_arm/control/passivity.py`): K_p = 400, K_d = 40, F_v = (200, 15), the same "
        "20 rad/s bandwidth as the proposed law's PD part; not pushed further. With higher "
        "gains it tracks better still (K_p = 900, K_d = 60: 0.0003 / 0.0007 rad at 4 ms), so "
        "\"similar\" holds against a PBC of equal bandwidth: once the estimates have converged "
        "the proposed law's errors are within 2x of the PBC's; over 2-8 s, while they "
        "converge, joint 1's is up to 9x.",
        "- The remaining 2-3 % estimate bias (the same from both sets) is the 4 ms sampling: "
        "at 1 ms the estimates come within 0.5 %.",
        "",
        *figure_links("seed002", ("errors", "errors"), ("estimates", "estimates")),
    ]
    path.write_text("\n".join(lines))


def publish(result: tuple, folder: Path, wall: float, page: Path) -> dict:
    """The plots and the page of :func:`robot_arm.sim.seed002.reproduce`'s figures and logs."""
    figures, logs = result
    plot(logs, folder)
    estimate_plot(folder)
    write_markdown(figures, wall, page)
    return figures


def main() -> None:
    reproduction(__doc__, "seed002", seed002.reproduce, publish,
                 lambda f: f"max |e1| {fmt(f['max_error_rad'])} rad")


if __name__ == "__main__":
    main()
