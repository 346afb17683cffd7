"""Long flights in the harness: do the estimates settle once and stay for 30 minutes?

Flies each airframe on four missions scaled to it, with the belief 30 % light and its inertia
50 % off, noise-free and with gyro noise, for each adaptive controller; reports per minute the
worst estimate error after convergence (and, where the controller reports one, how often the
error was outside its 3-sigma band). Writes docs/results/long_flights.md or prints ``--json``.

    python tools/reproduce/long_flight.py [--minutes 30] [--airframes crazyflie,...]
        [--missions loop_hovers,...] [--controllers icl,mrac] [--noise 0,0.005]
        [--workers 2] [--out docs/results] [--json]

The missions, in units of the vehicle's arm length ``a`` (``L = 6a``: 0.28 m on the
Crazyflie, 0.98 m on seed 000's quad, 3.6 m on the 25 kg quad) and of speeds ``sqrt(g L)``
(Froude scaling: the same manoeuvre at every size), planned by the mission planner
(:mod:`mission.planner`, min-snap) or the harness's figure-eight:

- ``loop_hovers``: a square of side ``L``, a 3 s hover at each corner, the heading turning
  90 deg at each (yaw excitation at rest), 0.3 sqrt(gL), 2 m/s²;
- ``figure8``: a lemniscate ``L x L/2``, peak acceleration about 2 m/s², a 30 deg yaw
  oscillation;
- ``aggressive``: a star of ``2L`` legs at 0.6 g (31 deg of tilt) and 0.8 sqrt(gL), the
  heading turning 120 deg per leg;
- ``survey``: a lawnmower of ``2L`` rows ``L/3`` apart at 0.15 sqrt(gL) and 0.5 m/s², facing
  along each row (PX4's default ``MIS_YAWMODE``: heading toward the next waypoint), so it
  turns 180 deg at the row ends: little excitation otherwise, which an estimate must survive
  without wandering.

"After convergence" is after ``CONVERGED_S`` (60 s, the issue's figure). The errors are
against the plant's truth at every control step.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import math
import multiprocessing
import sys
from pathlib import Path

import numpy as np

from companion.airframes import load_airframe
from companion.types import GRAVITY_M_S2
from mission.planner import Limits, Waypoint, plan
from sitl_plant.harness.runner import run
from sitl_plant.harness.scenario import scenario_from_mapping

ROOT = Path(__file__).resolve().parents[2]
MISSIONS = ("loop_hovers", "figure8", "aggressive", "survey")
AIRFRAMES = ("crazyflie", "seed000-quad", "heavy-quad-25kg")
CONTROLLERS = ("icl", "mrac")
NOISES = (0.0, 0.005)  # gyro noise, rad/s (the examples' figure)
CONVERGED_S = 60.0
EXTENT_ARMS = 6.0
ALTITUDE_ARMS = 10.0
BELIEF_MASS_SCALE = 0.7  # 30 % light
BELIEF_INERTIA_SCALE = (1.5, 1.5, 0.5)  # 50 % off, both ways (a rigid body: J1 + J2 >= J3)
# The issue's targets, for the summary's "met" column: noise-free, then with gyro noise.
TARGETS = {0.0: (0.005, 0.03), 0.005: (0.01, 0.08)}


def _planned(waypoints: list[Waypoint], limits: Limits, duration_s: float):
    """The pattern ``waypoints`` flown again and again until ``duration_s``: one plan."""
    one = plan(waypoints, limits).duration_s
    repeats = int(math.ceil(duration_s / one)) + 1
    loop = list(waypoints)
    for _ in range(repeats - 1):
        loop += waypoints[1:]
    return plan(loop, limits).trajectory


def mission_trajectory(mission: str, arm_m: float, duration_s: float):
    """``mission`` scaled to a vehicle of arm length ``arm_m`` (module notes): a harness
    trajectory mapping, or a planned trajectory."""
    length = EXTENT_ARMS * arm_m
    z = -ALTITUDE_ARMS * arm_m
    froude = math.sqrt(GRAVITY_M_S2 * length)
    if mission == "figure8":
        rate = math.sqrt(2.0 / length)  # 4 (L/4) w² = 2 m/s²
        period = 2.0 * math.pi / rate
        return {"type": "figure8", "center": [0.0, 0.0, z], "size": [length, 0.5 * length],
                "period_s": period, "yaw_amplitude_deg": 30.0, "yaw_period_s": 1.3 * period}
    if mission == "loop_hovers":
        corners = [(0, 0), (1, 0), (1, 1), (0, 1), (0, 0)]
        # Headings 0, 90, ... 360 deg: the planner unwraps them, so every loop turns on.
        wps = [Waypoint(np.array([n * length, e * length, z]), math.radians(90.0 * i), 3.0)
               for i, (n, e) in enumerate(corners)]
        limits = Limits(0.3 * froude, 2.0)
    elif mission == "aggressive":
        star = [(0.0, 0.0)] + [(length * math.cos(math.radians(144.0 * i)),
                                length * math.sin(math.radians(144.0 * i))) for i in range(1, 5)]
        star.append((0.0, 0.0))
        wps = [Waypoint(np.array([n, e, z]), math.radians(120.0 * i), 0.5)
               for i, (n, e) in enumerate(star)]
        limits = Limits(0.8 * froude, 0.6 * GRAVITY_M_S2)
    elif mission == "survey":
        pts, headings = [], []
        for i in range(6):  # rows along north, L/3 apart, flown back and forth
            ends = (0.0, 2.0 * length) if i % 2 == 0 else (2.0 * length, 0.0)
            pts += [(ends[0], i * length / 3.0), (ends[1], i * length / 3.0)]
            headings += [0.0 if i % 2 == 0 else 180.0] * 2  # facing along the row
        pts.append((0.0, 0.0))
        headings.append(0.0)
        wps = [Waypoint(np.array([n, e, z]), math.radians(h),
                        1.0 if i in (0, len(pts) - 1) else 0.0)
               for i, ((n, e), h) in enumerate(zip(pts, headings))]
        limits = Limits(0.15 * froude, 0.5)
    else:
        raise ValueError(f"unknown mission {mission!r}; expected one of {', '.join(MISSIONS)}")
    return _planned(wps, limits, duration_s)


def case_scenario(airframe: str, mission: str, controller: str, gyro_noise: float,
                  duration_s: float, seed: int = 25):
    """The harness scenario of one long flight (module notes)."""
    truth = load_airframe(airframe)
    trajectory = mission_trajectory(mission, truth.arm_length_m, duration_s)
    doc = {"airframe": airframe,
           "controller": {"type": controller,
                          "belief": {"scale": {"mass": BELIEF_MASS_SCALE,
                                               "inertia": list(BELIEF_INERTIA_SCALE)}}},
           "trajectory": trajectory if isinstance(trajectory, dict)
           else {"type": "hover", "position": [0.0, 0.0, -ALTITUDE_ARMS * truth.arm_length_m]},
           "sensors": {"gyro_noise_std": gyro_noise}, "duration_s": duration_s, "seed": seed,
           "metrics_from_s": CONVERGED_S}
    sc = scenario_from_mapping(doc, f"long flight {airframe}/{mission}")
    if not isinstance(trajectory, dict):
        start = trajectory.start()
        sc = dataclasses.replace(sc, trajectory=trajectory,
                                 initial=dataclasses.replace(sc.initial, p_ned_m=start.p_ned_m))
    return sc


def fly_case(case: tuple) -> dict:
    """One long flight: per minute after convergence, the worst mass and inertia errors."""
    airframe, mission, controller, noise, duration_s = case
    logging.disable(logging.WARNING)
    r = run(case_scenario(airframe, mission, controller, noise, duration_s))
    t = r.column("t_s")
    mass_err = np.abs(r.column("est_mass_kg") / r.column("truth_mass_kg") - 1.0)
    j_est = np.column_stack([r.column(f"est_j{a}_kg_m2") for a in ("xx", "yy", "zz")])
    j_true = np.column_stack([r.column(f"truth_j{a}_kg_m2") for a in ("xx", "yy", "zz")])
    j_err = np.abs(j_est / j_true - 1.0)
    after = t >= CONVERGED_S
    minutes = []
    for start in np.arange(CONVERGED_S, t[-1] + 1e-9 if len(t) else 0.0, 60.0):
        w = (t >= start) & (t < start + 60.0)
        if not np.any(w):
            continue
        minutes.append({"from_s": float(start),
                        "mass": _worst(mass_err[w]),
                        "inertia": [_worst(j_err[w, i]) for i in range(3)]})
    out = {"airframe": airframe, "mission": mission, "controller": controller,
           "gyro_noise_rad_s": noise, "status": r.status, "sim_time_s": r.sim_time_s,
           "wall_time_s": r.wall_time_s, "rmse_m": r.tracking["rmse_m"],
           "max_error_m": r.tracking["max_error_m"],
           "mass_worst": _worst(mass_err[after]),
           "inertia_worst": [_worst(j_err[after, i]) for i in range(3)],
           "per_minute": minutes}
    sd = _sd_columns(r)
    if sd is not None:
        m_sd, j_sd = sd
        est_err = np.column_stack([np.abs(r.column("est_mass_kg") - r.column("truth_mass_kg")),
                                   np.abs(j_est - j_true)])
        bands = 3.0 * np.column_stack([m_sd, j_sd])
        ok = np.isfinite(bands[after])
        inside = (est_err[after] <= bands[after]) & ok
        values = np.column_stack([r.column("truth_mass_kg"), j_true])[after]
        rel = bands[after] / 3.0 / values
        out["within_3sigma"] = [float(inside[:, i].sum() / ok[:, i].sum()) if ok[:, i].any()
                                else None for i in range(4)]
        out["sigma_samples"] = [int(ok[:, i].sum()) for i in range(4)]
        out["sd_relative_median"] = [float(np.median(rel[ok[:, i], i])) if ok[:, i].any()
                                     else None for i in range(4)]
    return out


def _sd_columns(r):
    """The controller's reported standard errors per step, where the run recorded them."""
    try:
        m_sd = r.column("est_mass_sd_kg")
    except KeyError:
        return None
    j_sd = np.column_stack([r.column(f"est_j{a}_sd_kg_m2") for a in ("xx", "yy", "zz")])
    if np.all(np.isnan(m_sd)) and np.all(np.isnan(j_sd)):
        return None
    return m_sd, j_sd


def _worst(values: np.ndarray) -> float | None:
    finite = values[np.isfinite(values)]
    return float(finite.max()) if len(finite) else None


def markdown(rows: list[dict], minutes: float) -> str:
    lines = [f"# Long flights ({minutes:g} min)", "",
             "Regenerated by `python tools/reproduce/long_flight.py`. Belief 30 % light, "
             "inertia x1.5 / x1.5 / x0.5; missions scaled to the vehicle (the tool's notes). "
             f"Worst error at any control step after {CONVERGED_S:g} s, against the plant's "
             "truth; targets: mass 0.5 % and inertia 3 % noise-free, 1 % and 8 % with "
             "0.005 rad/s gyro noise.", "",
             "| airframe | mission | controller | gyro (rad/s) | status | RMSE (cm) | mass worst "
             "| Jxx / Jyy / Jzz worst | within 3 sigma (m, J) | met |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        m_tol, j_tol = TARGETS.get(r["gyro_noise_rad_s"], (None, None))
        j = r["inertia_worst"]
        met = (r["status"] == "ok" and r["mass_worst"] is not None and m_tol is not None
               and r["mass_worst"] <= m_tol
               and all(v is None or v <= j_tol for v in j))
        sig = r.get("within_3sigma")
        lines.append(
            f"| {r['airframe']} | {r['mission']} | {r['controller']} | {r['gyro_noise_rad_s']:g} "
            f"| {r['status']} | {_cm(r['rmse_m'])} | {_pct(r['mass_worst'])} "
            f"| {' / '.join(_pct(v) for v in j)} "
            f"| {'-' if sig is None else ' / '.join('-' if v is None else f'{100 * v:.1f}' for v in sig)} "
            f"| {'yes' if met else 'no'} |")
    return "\n".join(lines) + "\n"


def _pct(v) -> str:
    return "-" if v is None else f"{100 * v:.2f} %"


def _cm(v) -> str:
    return "-" if v is None else f"{100 * v:.1f}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--minutes", type=float, default=30.0)
    parser.add_argument("--airframes", default=",".join(AIRFRAMES))
    parser.add_argument("--missions", default=",".join(MISSIONS))
    parser.add_argument("--controllers", default=",".join(CONTROLLERS))
    parser.add_argument("--noise", default=",".join(f"{n:g}" for n in NOISES))
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "results")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    for m in args.missions.split(","):
        if m not in MISSIONS:
            print(f"long_flight: --missions: unknown mission {m!r} "
                  f"(expected {', '.join(MISSIONS)})", file=sys.stderr)
            return 2
    cases = [(a, m, c, float(n), 60.0 * args.minutes)
             for a in args.airframes.split(",") for m in args.missions.split(",")
             for c in args.controllers.split(",") for n in args.noise.split(",")]
    if args.workers > 1:
        with multiprocessing.get_context("spawn").Pool(args.workers) as pool:
            rows = pool.map(fly_case, cases, chunksize=1)
    else:
        rows = [fly_case(c) for c in cases]
    if args.json:
        print(json.dumps(rows))
    else:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "long_flights.md").write_text(markdown(rows, args.minutes))
        print(markdown(rows, args.minutes))
    return 0


if __name__ == "__main__":
    sys.exit(main())
