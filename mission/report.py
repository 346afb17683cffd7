"""``mission report RUN_DIR -o report/``: what a flight did, from the daemon's run directory.

Reads ``controller.csv`` (position, reference, error, estimates: always there),
``trajectory.json`` (the plan and its waypoints, when ``mission fly`` flew it), ``truth.csv``
(the SITL plant's true mass and inertia, when there is one) and ``flight.tlog`` (the motor
outputs the autopilot reported: ACTUATOR_OUTPUT_STATUS or SERVO_OUTPUT_RAW). Writes
``path.png`` (plan and side views, flown against reference), ``error.png``,
``estimates.png`` (with the truth where known), ``motors.png``, a self-contained
``index.html`` (figures embedded) and ``summary.md``. ``--json`` prints the summary.
"""

from __future__ import annotations

import argparse
import base64
import html
import json
from pathlib import Path

import numpy as np

from companion.config import ConfigError, load_json
from mission.rundir import read_csv

FIGURES = ("path", "error", "estimates", "motors")


def add_report_parser(sub) -> None:
    rep = sub.add_parser("report", help="plots, HTML page and markdown summary of a flight")
    rep.add_argument("run_dir", help="the daemon's run directory (controller.csv, flight.tlog)")
    rep.add_argument("-o", "--output", required=True, metavar="DIR", help="report directory")
    rep.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    rep.set_defaults(func=cmd_report)


def load_run(run_dir: Path) -> dict:
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise ConfigError(f"{run_dir}: not a run directory")
    ctl_path = run_dir / "controller.csv"
    if not ctl_path.exists():
        raise ConfigError(f"{run_dir}: no controller.csv (not a companion run directory)")
    ctl = read_csv(ctl_path)
    if "t_s" not in ctl or len(ctl["t_s"]) == 0:
        raise ConfigError(f"{ctl_path}: no control updates logged")
    run = {"dir": run_dir, "ctl": ctl, "truth": None, "waypoints": None, "motors": None}
    if (run_dir / "truth.csv").exists():
        run["truth"] = read_csv(run_dir / "truth.csv")
    if (run_dir / "trajectory.json").exists():
        doc = load_json(run_dir / "trajectory.json")
        info = doc.get("info", {}) if isinstance(doc, dict) else {}
        if isinstance(info, dict) and info.get("waypoints_ned"):
            run["waypoints"] = np.array(info["waypoints_ned"], dtype=float)
    if (run_dir / "flight.tlog").exists():
        run["motors"] = _motor_outputs(run_dir / "flight.tlog")
    return run


def _motor_outputs(tlog: Path) -> tuple[np.ndarray, np.ndarray, str] | None:
    """(time s, outputs (n, rotors), unit) from the autopilot's reports in the tlog."""
    import companion.mavlink  # noqa: F401  (MAVLink 2 dialect before pymavlink loads)
    from pymavlink import mavutil

    try:
        log = mavutil.mavlink_connection(str(tlog), dialect="common")
    except OSError:
        return None
    times, values, unit = [], [], ""
    try:
        while (msg := log.recv_match(type=["ACTUATOR_OUTPUT_STATUS", "SERVO_OUTPUT_RAW"])):
            if msg.get_type() == "ACTUATOR_OUTPUT_STATUS":
                n = msg.active or 4  # the number of active outputs
                times.append(msg.time_usec * 1e-6)
                values.append(list(msg.actuator[:n]))
                unit = "normalised"
            else:
                times.append(msg.time_usec * 1e-6)
                values.append([msg.servo1_raw, msg.servo2_raw, msg.servo3_raw, msg.servo4_raw])
                unit = "PWM (us)"
    finally:
        log.close()
    if not times:
        return None
    width = min(len(v) for v in values)
    return np.array(times), np.array([v[:width] for v in values], dtype=float), unit


def summarise(run: dict) -> dict:
    ctl = run["ctl"]
    phase = ctl.get("phase")
    fly = (phase == "fly") if phase is not None else np.ones(len(ctl["t_s"]), bool)
    err = ctl["error_m"][fly] if np.any(fly) else np.array([])
    err = err[np.isfinite(err)]
    summary: dict = {"run_dir": str(run["dir"]), "updates": int(len(ctl["t_s"])),
                     "flown_s": float(np.ptp(ctl["t_s"][fly])) if np.any(fly) else 0.0,
                     "tracking": {"rmse_m": float(np.sqrt(np.mean(err ** 2))) if len(err)
                                  else None,
                                  "max_error_m": float(err.max()) if len(err) else None}}
    last = {k: float(ctl[k][-1]) for k in ("est_mass_kg", "est_jxx", "est_jyy", "est_jzz")
            if k in ctl and np.isfinite(ctl[k][-1])}
    summary["estimates"] = {"mass_kg": last.get("est_mass_kg"),
                            "inertia_kg_m2": [last[k] for k in ("est_jxx", "est_jyy", "est_jzz")]
                            if all(k in last for k in ("est_jxx", "est_jyy", "est_jzz"))
                            else None}
    truth = run["truth"]
    if truth is not None and len(truth["t_s"]):
        summary["truth"] = {"mass_kg": float(truth["mass_kg"][-1]),
                            "inertia_kg_m2": [float(truth[k][-1]) for k in ("jxx", "jyy", "jzz")]}
        if summary["estimates"]["mass_kg"] is not None:
            summary["mass_error"] = (summary["estimates"]["mass_kg"]
                                     / summary["truth"]["mass_kg"] - 1)
    if run["waypoints"] is not None and np.any(fly):
        p = np.column_stack([ctl["p_n_m"], ctl["p_e_m"], ctl["p_d_m"]])[fly]
        summary["waypoint_errors_m"] = [float(np.min(np.linalg.norm(p - w, axis=1)))
                                        for w in run["waypoints"]]
    return summary


def _figures(run: dict, out: Path) -> list[str]:
    """The report's figures written to ``out``; their names (FIGURES, those there are data
    for)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    made = []
    for name, draw in (("path", _path_figure), ("error", _error_figure),
                       ("estimates", _estimates_figure), ("motors", _motors_figure)):
        fig = draw(plt, run)
        if fig is not None:
            fig.savefig(out / f"{name}.png", dpi=100)
            plt.close(fig)
            made.append(name)
    return made


def _path_figure(plt, run: dict):
    ctl, t = run["ctl"], run["ctl"]["t_s"]
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.5), constrained_layout=True)
    ax1.plot(ctl["ref_e_m"], ctl["ref_n_m"], "k--", lw=0.9, label="reference")
    ax1.plot(ctl["p_e_m"], ctl["p_n_m"], lw=1.0, label="flown")
    ax2.plot(t, -ctl["ref_d_m"], "k--", lw=0.9, label="reference")
    ax2.plot(t, -ctl["p_d_m"], lw=1.0, label="flown")
    if run["waypoints"] is not None:
        w = run["waypoints"]
        ax1.plot(w[:, 1], w[:, 0], "o", color="C3", ms=5, label="waypoints")
    ax1.set_xlabel("east (m)")
    ax1.set_ylabel("north (m)")
    ax1.set_aspect("equal", adjustable="datalim")
    ax1.set_title("plan view")
    ax1.legend(fontsize=8)
    ax2.set_xlabel("vehicle time (s)")
    ax2.set_ylabel("altitude above the local origin (m)")
    ax2.set_title("side view")
    return fig


def _error_figure(plt, run: dict):
    fig, ax = plt.subplots(figsize=(10, 3.5), constrained_layout=True)
    ax.plot(run["ctl"]["t_s"], 100 * run["ctl"]["error_m"], lw=0.8)
    ax.set_xlabel("vehicle time (s)")
    ax.set_ylabel("position error (cm)")
    return fig


def _estimates_figure(plt, run: dict):
    ctl, t = run["ctl"], run["ctl"]["t_s"]
    fig, (axm, axj) = plt.subplots(2, 1, figsize=(10, 6), sharex=True, constrained_layout=True)
    axm.plot(t, ctl["est_mass_kg"], label="estimate")
    for name, label in (("est_jxx", "J_xx"), ("est_jyy", "J_yy"), ("est_jzz", "J_zz")):
        axj.plot(t, ctl[name], label=label)
    truth = run["truth"]
    if truth is not None and len(truth["t_s"]):
        axm.plot(truth["t_s"], truth["mass_kg"], "k--", lw=1, label="truth")
        for name, color in (("jxx", "C0"), ("jyy", "C1"), ("jzz", "C2")):
            axj.plot(truth["t_s"], truth[name], "--", color=color, lw=1)
    axm.set_ylabel("mass (kg)")
    axj.set_ylabel("inertia (kg m²)")
    axj.set_xlabel("vehicle time (s)")
    axm.legend(fontsize=8)
    axj.legend(fontsize=8, ncol=3)
    return fig


def _motors_figure(plt, run: dict):
    if run["motors"] is None:
        return None
    tm, u, unit = run["motors"]
    fig, ax = plt.subplots(figsize=(10, 3.5), constrained_layout=True)
    for i in range(u.shape[1]):
        ax.plot(tm, u[:, i], lw=0.7, label=f"motor {i + 1}")
    ax.set_xlabel("autopilot time (s)")
    ax.set_ylabel(f"output ({unit})")
    ax.legend(fontsize=8, ncol=4)
    return fig


def _rows(summary: dict) -> list[tuple[str, str]]:
    tr = summary["tracking"]
    rows = [("flown", f"{summary['flown_s']:.1f} s, {summary['updates']} control updates")]
    if tr["rmse_m"] is not None:
        rows.append(("tracking", f"RMSE {100 * tr['rmse_m']:.2f} cm, max "
                                 f"{100 * tr['max_error_m']:.2f} cm"))
    est = summary["estimates"]
    if est["mass_kg"] is not None:
        tail = ""
        if "truth" in summary:
            tail = (f" (truth {summary['truth']['mass_kg']:.4f} kg, "
                    f"{100 * summary['mass_error']:+.2f} %)")
        rows.append(("mass estimate", f"{est['mass_kg']:.4f} kg{tail}"))
    if est["inertia_kg_m2"] is not None:
        j = ", ".join(f"{v:.3g}" for v in est["inertia_kg_m2"])
        tail = ""
        if "truth" in summary:
            truth_j = summary["truth"]["inertia_kg_m2"]
            tail = " (truth " + ", ".join(f"{v:.3g}" for v in truth_j) + ")"
        rows.append(("inertia estimate", f"{j} kg m²{tail}"))
    if "waypoint_errors_m" in summary:
        rows.append(("waypoints, closest approach",
                     ", ".join(f"{100 * e:.1f}" for e in summary["waypoint_errors_m"]) + " cm"))
    return rows


def write_report(run: dict, out: Path) -> dict:
    out.mkdir(parents=True, exist_ok=True)
    summary = summarise(run)
    made = _figures(run, out)
    rows = _rows(summary)
    md = [f"# Flight report: {run['dir']}", "", "| | |", "|---|---|",
          *[f"| {k} | {v} |" for k, v in rows], ""]
    md += [f"![{name}]({name}.png)\n" for name in made]
    (out / "summary.md").write_text("\n".join(md))
    images = "".join(
        f'<h2>{name}</h2><img alt="{name}" src="data:image/png;base64,'
        f'{base64.b64encode((out / f"{name}.png").read_bytes()).decode()}">' for name in made)
    table = "".join(f"<tr><th>{html.escape(k)}</th><td>{html.escape(v)}</td></tr>"
                    for k, v in rows)
    (out / "index.html").write_text(
        "<!doctype html><html><head><meta charset='utf-8'><title>Flight report</title>"
        "<style>body{font-family:sans-serif;max-width:1100px;margin:2em auto}"
        "th{text-align:left;padding-right:1em}img{max-width:100%}</style></head><body>"
        f"<h1>Flight report</h1><p>{html.escape(str(run['dir']))}</p><table>{table}</table>"
        f"{images}</body></html>\n")
    summary["files"] = sorted(p.name for p in out.iterdir())
    return summary


def cmd_report(args: argparse.Namespace) -> int:
    run = load_run(Path(args.run_dir))
    summary = write_report(run, Path(args.output))
    if args.json:
        print(json.dumps(summary))
    else:
        for k, v in _rows(summary):
            print(f"{k:28s} {v}")
        print(f"{'report':28s} {Path(args.output) / 'index.html'}")
    return 0
