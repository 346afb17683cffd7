"""The actuator-model campaign (examples/campaign-actuators.yaml) for every controller, paired
run by run: which fail, and how close the adaptive estimates end.

Writes docs/results/actuators.md (or prints ``--json``).

    python tools/reproduce/actuators.py [--campaign examples/campaign-actuators.yaml]
        [--runs N] [--workers N] [--controllers icl,geometric,mrac,backstepping] [--json]

Every controller flies the same runs: a run's draws depend on the campaign's seed and the
run's index only (:mod:`sitl_plant.campaign.spec`), so run ``i`` is the same vehicle, belief
and noise for each. A run fails when the harness ends it ``crashed`` or ``diverged``.

What the estimates converge to. The controller's rotor model is ``k_f ω²`` with the belief's
``k_f``; the vehicle's thrust is ``a ω² + b ω`` (its ``thrust_linear``). No measurement on the
vehicle separates the mass from the thrust's scale (``F = m a`` holds for ``s F`` and ``s m``
alike), so an estimator that reads thrust through the belief's curve learns the mass in
that curve's units, the *effective* mass the controller must fly with:

    m_eff = m · T_b(ω_h) / T(ω_h),        T_b = k_f,b ω²,  ω_h the true hover speed,

and the roll and pitch inertia in the units of the belief's thrust slope (moments are
differential thrust about hover), the yaw inertia in those of its torque slope:

    J_xx,yy,eff = J · T_b'(ω_h) / T'(ω_h),     J_zz,eff = J_zz · Q_b'(ω_h) / Q'(ω_h).

(:func:`companion.estimation.actuators.effective_truth`). The errors are against these (and,
beside them, against the plant's mass). With the belief's thrust curve exact they are the
truth.
"""

from __future__ import annotations

import dataclasses
import sys
from collections import Counter
from pathlib import Path

import numpy as np

from campaign_cli import campaign_main, campaign_page, failures_section  # this folder
from companion.estimation.actuators import effective_truth
from sitl_plant.campaign.runner import run_campaign
from sitl_plant.campaign.spec import sample
from sitl_plant.harness.scenario import scenario_from_mapping

ROOT = Path(__file__).resolve().parents[2]
CONTROLLERS = ("icl", "geometric", "mrac", "backstepping")
ADAPTIVE = ("icl", "mrac")  # those that estimate mass (and inertia)
MASS_TOL, INERTIA_TOL = 0.02, 0.10  # the targets: at the end of the flight
FAILED = ("crashed", "diverged", "error")
MISSES_LISTED = 20  # beyond this many, a controller's misses are counted by airframe only


def fly(spec, controller: str, runs: int | None, workers: int | None) -> list[dict]:
    scenario = {**spec.scenario, "controller": {**spec.scenario["controller"], "type": controller}}
    spec = dataclasses.replace(spec, scenario=scenario, runs=runs or spec.runs)
    rows = run_campaign(spec, workers=workers)
    for run, row in zip(sample(spec), rows):
        sc = scenario_from_mapping(run.scenario, f"run {run.index}", spec.base_dir)
        row["airframe"] = sc.airframe.name
        if row.get("est_mass_kg") is None or row["status"] in FAILED:
            continue
        mass, j = effective_truth(sc.airframe, sc.belief)
        row["mass_error_eff"] = row["est_mass_kg"] / mass - 1.0
        est_j = [row.get(f"est_j{a}_kg_m2") for a in ("xx", "yy", "zz")]
        row["inertia_error_eff"] = (max((e / t - 1.0 for e, t in zip(est_j, j)), key=abs)
                                    if None not in est_j else None)
    return rows


def summary(rows_by: dict[str, list[dict]]) -> dict:
    out: dict = {}
    baseline = rows_by.get("geometric")
    for ctl, rows in rows_by.items():
        failed = [r for r in rows if r["status"] in FAILED]
        s = {"runs": len(rows), "ok": len(rows) - len(failed),
             "crashed": sum(r["status"] == "crashed" for r in failed),
             "diverged": sum(r["status"] == "diverged" for r in failed),
             "error": sum(r["status"] == "error" for r in failed),
             "failures": [{"run": r["run"], "airframe": r["airframe"], "status": r["status"],
                           **{k: v for k, v in r.items() if k.startswith("vary.")
                              and k != "vary.airframe"}} for r in failed]}
        if baseline is not None and ctl != "geometric":
            s["failed_where_geometric_flies"] = [
                r["run"] for r, g in zip(rows, baseline)
                if r["status"] in FAILED and g["status"] not in FAILED]
        ok = [r for r in rows if r["status"] not in FAILED]
        tracking = np.array([r["rmse_m"] for r in ok])
        s["rmse_m"] = _spread(tracking)
        if ctl in ADAPTIVE:
            mass = np.array([abs(r["mass_error_eff"]) for r in ok if "mass_error_eff" in r])
            inertia = np.array([abs(r["inertia_error_eff"]) for r in ok
                                if r.get("inertia_error_eff") is not None])
            s["mass_error_eff"] = _spread(mass)
            s["inertia_error_eff"] = _spread(inertia)
            s["mass_within_2pct"] = int(np.sum(mass <= MASS_TOL))
            s["inertia_within_10pct"] = int(np.sum(inertia <= INERTIA_TOL))
            s["mass_error_raw"] = _spread(np.array([abs(r["mass_error_rel"]) for r in ok
                                                    if r.get("mass_error_rel") is not None]))
            s["mass_misses"] = _misses(ok, "mass_error_eff", MASS_TOL)
            s["inertia_misses"] = _misses(ok, "inertia_error_eff", INERTIA_TOL)
        out[ctl] = s
    return out


def _misses(rows: list[dict], key: str, tolerance: float) -> list[dict]:
    """The finished runs whose estimate ``key`` ended outside ``tolerance``."""
    return [{"run": r["run"], "airframe": r["airframe"], "error": r[key]} for r in rows
            if r.get(key) is not None and abs(r[key]) > tolerance]


def _misses_line(name: str, misses: list[dict]) -> str:
    by_airframe = Counter(m["airframe"] for m in misses).most_common()
    line = f"{name} {len(misses)} (" + ", ".join(f"{a} {n}" for a, n in by_airframe) + ")"
    if 0 < len(misses) <= MISSES_LISTED:
        line += ": " + ", ".join(f"run {m['run']} {m['error'] * 100:+.1f} %" for m in misses)
    return line


def _spread(values: np.ndarray) -> dict | None:
    if len(values) == 0:
        return None
    return {"n": int(len(values)), "median": float(np.median(values)),
            "p99": float(np.percentile(values, 99)), "max": float(values.max())}


def _row(ctl: str, v: dict) -> list:
    """A controller's row of the page's table."""
    where = v.get("failed_where_geometric_flies")
    rm = v["rmse_m"]
    row = [ctl, v["runs"], v["ok"], v["crashed"], v["diverged"],
           "-" if where is None else len(where),
           "-" if rm is None else f"{rm['median'] * 100:.1f} / {rm['p99'] * 100:.1f}"]
    if "mass_error_eff" not in v or v["mass_error_eff"] is None:
        return row + ["-"] * 4
    me, ie = v["mass_error_eff"], v["inertia_error_eff"]
    return row + [f"{me['median'] * 100:.2f} / {me['p99'] * 100:.2f} / {me['max'] * 100:.2f} %",
                  "-" if ie is None else
                  f"{ie['median'] * 100:.1f} / {ie['p99'] * 100:.1f} / {ie['max'] * 100:.1f} %",
                  f"{v['mass_within_2pct']} of {me['n']}",
                  "-" if ie is None else f"{v['inertia_within_10pct']} of {ie['n']}"]


def markdown(s: dict, campaign: str) -> str:
    lines = campaign_page(
        "Actuator-model robustness", campaign, "actuators", "vehicle, belief and noise",
        ". Estimate errors at the end of the 40 s flight, against the mass and inertia in the "
        "belief's thrust-curve units (the tool's notes derive them; no measurement separates "
        "mass from the thrust's scale); `raw` is against the plant's mass.",
        ["controller", "runs", "ok", "crashed", "diverged", "failed where geometric flies",
         "RMSE 20-40 s median / p99 (cm)", "mass err median / p99 / max",
         "inertia err median / p99 / max", "mass within 2 %", "inertia within 10 %"],
        [_row(ctl, v) for ctl, v in s.items()])
    lines += ["", "## Estimates outside the targets", "",
              "Runs that finished with the mass more than 2 % or an inertia axis more than "
              "10 % from the truth (the effective one, above) at the end of the flight.", ""]
    for ctl, v in s.items():
        if "mass_misses" in v:
            lines.append(f"- **{ctl}**: " + _misses_line("mass", v["mass_misses"]) + "; "
                         + _misses_line("inertia", v["inertia_misses"]))
    lines += failures_section(s, _varied)
    return "\n".join(lines) + "\n"


def _varied(failure: dict) -> str:
    return ", ".join(f"{k[5:]} {val:.3g}" if isinstance(val, float) else f"{k[5:]} {val}"
                     for k, val in failure.items() if k.startswith("vary."))


def main() -> int:
    return campaign_main(__doc__.split("\n\n")[0], ROOT / "examples/campaign-actuators.yaml",
                         ROOT / "docs/results/actuators.md", CONTROLLERS, fly, summary, markdown)


if __name__ == "__main__":
    sys.exit(main())
