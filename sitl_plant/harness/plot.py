"""Figures of a harness run: path and position against the reference, errors, estimates."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from sitl_plant.harness.runner import RunResult  # noqa: E402


def plot_run(result: RunResult, path: str | Path, title: str) -> None:
    """Write a PNG: x-y path, position components, error norm, and estimates vs truth."""
    t = result.column("t_s")
    has_mass = np.isfinite(result.column("est_mass_kg")).any()
    has_inertia = np.isfinite(result.column("est_jxx_kg_m2")).any()
    n_rows = 3 + int(has_mass) + int(has_inertia)
    fig = plt.figure(figsize=(11, 2.6 * n_rows), constrained_layout=True)
    grid = fig.add_gridspec(n_rows, 2)
    ax = fig.add_subplot(grid[0:2, 0])
    ax.plot(result.column("p_ref_e_m"), result.column("p_ref_n_m"), "k--", lw=1, label="reference")
    ax.plot(result.column("p_e_m"), result.column("p_n_m"), lw=1, label="vehicle")
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(loc="best")
    ax.set_title("path (top view)")
    for i, axis in enumerate("ned"):
        a = fig.add_subplot(grid[i, 1])
        a.plot(t, result.column(f"p_ref_{axis}_m"), "k--", lw=1, label="reference")
        a.plot(t, result.column(f"p_{axis}_m"), lw=1, label="vehicle")
        a.set_ylabel(f"{axis.upper()} (m)")
        if i == 0:
            a.legend(loc="best")
    a.set_xlabel("time (s)")
    err = np.linalg.norm(np.column_stack([result.column(f"p_{a}_m") - result.column(f"p_ref_{a}_m")
                                          for a in "ned"]), axis=1)
    a = fig.add_subplot(grid[2, 0])
    a.plot(t, err * 100.0, lw=1, label="|e_x|")
    a.plot(t, np.abs(result.column("p_d_m") - result.column("p_ref_d_m")) * 100.0, lw=1,
           label="|e_z|")
    a.set_ylabel("position error (cm)")
    a.set_xlabel("time (s)")
    a.legend(loc="best")
    row = 3
    if has_mass:
        a = fig.add_subplot(grid[row, :])
        a.plot(t, result.column("truth_mass_kg"), "k--", lw=1, label="truth")
        a.plot(t, result.column("est_mass_kg"), lw=1, label="estimate")
        a.set_ylabel("mass (kg)")
        a.legend(loc="best")
        row += 1
    if has_inertia:
        a = fig.add_subplot(grid[row, :])
        for axis in ("xx", "yy", "zz"):
            line, = a.plot(t, result.column(f"est_j{axis}_kg_m2"), lw=1, label=f"J{axis} estimate")
            a.plot(t, result.column(f"truth_j{axis}_kg_m2"), "--", color=line.get_color(), lw=1)
        a.set_ylabel("inertia (kg m²)")
        a.set_xlabel("time (s)")
        a.legend(loc="best")
    fig.suptitle(title)
    fig.savefig(path, dpi=110)
    plt.close(fig)
