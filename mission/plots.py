"""Figures of a planned mission (matplotlib, Agg: no display needed)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mission.planner import Limits, Plan

SAMPLES_PER_S = 50.0


def sample_plan(plan: Plan) -> dict:
    """The reference at ``SAMPLES_PER_S`` (and at every break): time, derivatives, yaw."""
    n = max(int(plan.duration_s * SAMPLES_PER_S), 2)
    t = np.union1d(np.linspace(0.0, plan.duration_s, n), plan.trajectory.breaks)
    d, yaw = plan.trajectory.sample(t)
    return {"t": t, "d": d, "yaw": yaw}


def preview_figure(plan: Plan, limits: Limits, path: str | Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s = sample_plan(plan)
    t, d = s["t"], s["d"]
    wp = plan.waypoints_ned_m
    fig, axes = plt.subplots(2, 2, figsize=(11, 8), constrained_layout=True)
    ax = axes[0, 0]
    ax.plot(d[:, 0, 1], d[:, 0, 0], lw=1.2, label="reference")
    ax.plot(wp[:, 1], wp[:, 0], "o", ms=5, color="C3", label="waypoints")
    for i, (n, e) in enumerate(wp[:, :2]):
        ax.annotate(str(i), (e, n), textcoords="offset points", xytext=(4, 4), fontsize=7)
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title("plan view")
    ax.legend(fontsize=8)
    ax = axes[0, 1]
    along = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(d[:, 0, :2], axis=0),
                                                             axis=1))])
    ax.plot(along, -d[:, 0, 2], lw=1.2)
    wp_along = np.interp(plan.waypoint_times_s, t, along)
    ax.plot(wp_along, -wp[:, 2], "o", ms=5, color="C3")
    ax.set_xlabel("horizontal distance along the path (m)")
    ax.set_ylabel("altitude above home (m)")
    ax.set_title("side view")
    for ax, der, limit, name, unit in ((axes[1, 0], 1, limits.speed_m_s, "speed", "m/s"),
                                       (axes[1, 1], 2, limits.accel_m_s2, "acceleration",
                                        "m/s²")):
        ax.plot(t, np.linalg.norm(d[:, der], axis=1), label=name)
        ax.axhline(limit, color="k", ls="--", lw=0.8, label=f"limit ({limit:g} {unit})")
        ax.set_ylabel(f"{name} ({unit})")
        ax.set_xlabel("time (s)")
        ax.legend(fontsize=8)
    for ax in axes[1]:
        for tw in plan.waypoint_times_s:
            ax.axvline(tw, color="0.85", lw=0.6, zorder=0)
    fig.suptitle(title, fontsize=10)
    fig.savefig(path, dpi=110)
    plt.close(fig)
