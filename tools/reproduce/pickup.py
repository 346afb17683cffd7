"""The payload-pickup campaign (examples/campaign-pickup.yaml) for every controller, paired
run by run, each run measured from its own pickup on.

Writes docs/results/pickup.md (or prints ``--json``).

    python tools/reproduce/pickup.py [--campaign examples/campaign-pickup.yaml] [--runs N]
        [--workers N] [--controllers icl,mrac,geometric] [--json]

Every controller flies the same runs (a run's draws depend on the campaign's seed and the
run's index only, :mod:`sitl_plant.campaign.spec`). A run fails when the harness ends it
``crashed`` or ``diverged``. For each run, with ``t_p`` its pickup time and ``L`` the arm
length:

- ``sag_arms``: the largest distance from the reference in the 5 s after the pickup, in arm
  lengths (the vehicle's drop, and its swing from an off-centre payload);
- ``mass_error``: the largest |m̂/m − 1| from ``t_p + 15 s`` to the end (m the vehicle with
  its payload);
- ``rmse_arms``: the tracking RMSE over ``[t_p + 15, t_p + 20] s``, in arm lengths;
- ``touched_ground``: after the pickup the vehicle came within ``GROUND_CONTACT_ARMS`` of the
  ground (NED down 0): the harness ends a run ``crashed`` only at an impact over 2 m/s, and
  a vehicle that sinks onto the ground slower than that and climbs back is ``ok``, which an
  operator would not call it;
- ``within_3sigma`` of ``sigma_samples``: from ``t_p + 15 s`` on, the samples (mass and
  each inertia axis, where a spread is reported) whose true error is within 3 reported
  sigma.

The targets (issue "Estimates and control you can trust for a whole flight"): no failure for
ICL and MRAC, mass within 2 % and tracking RMSE within 3 % of the arm length 15 s after the
pickup.
"""

from __future__ import annotations

import logging
import os
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from campaign_cli import campaign_main, campaign_page, failures_section  # this folder
from sitl_plant.campaign.spec import sample
from sitl_plant.harness.runner import run
from sitl_plant.harness.scenario import scenario_from_mapping

ROOT = Path(__file__).resolve().parents[2]
CONTROLLERS = ("icl", "mrac", "geometric")
ADAPTIVE = ("icl", "mrac")
FAILED = ("crashed", "diverged", "error")
MASS_TOL, RMSE_TOL_ARMS = 0.02, 0.03  # the targets, 15 s after the pickup
SETTLE_S, MEASURE_S, SAG_S = 15.0, 5.0, 5.0
GROUND_CONTACT_ARMS = 0.05


def fly_one(args: tuple) -> dict:
    """One run of one controller: its status and the measures of the module's notes."""
    index, scenario, controller, base_dir = args
    logging.disable(logging.WARNING)
    doc = {**scenario, "controller": {**scenario["controller"], "type": controller}}
    sc = scenario_from_mapping(doc, f"run {index}", base_dir)
    pickup = next(e for e in sc.events if e.kind == "payload")
    arm = sc.airframe.arm_length_m
    row = {"run": index, "controller": controller, "airframe": sc.airframe.name,
           "t_pickup_s": pickup.t_s, "payload_fraction": pickup.payload_mass_kg
           / sc.airframe.mass_kg,
           "offset_arms": (np.asarray(pickup.payload_offset_frd_m) / arm).round(4).tolist()}
    try:
        result = run(sc)
    except Exception as exc:  # a run that raises is counted, never dropped
        return {**row, "status": "error", "detail": f"{type(exc).__name__}: {exc}"}
    row["status"] = result.status
    t = result.column("t_s")
    error = np.linalg.norm(result.timeseries[:, 1:4] - result.timeseries[:, 4:7], axis=1)
    after = (t >= pickup.t_s) & (t < pickup.t_s + SAG_S)
    row["sag_arms"] = float(error[after].max() / arm) if after.any() else None
    down = result.column("p_d_m")[t >= pickup.t_s]
    row["touched_ground"] = bool(down.size and down.max() >= -GROUND_CONTACT_ARMS * arm)
    settled = t >= pickup.t_s + SETTLE_S
    window = settled & (t < pickup.t_s + SETTLE_S + MEASURE_S)
    row["rmse_arms"] = (float(np.sqrt(np.mean(error[window] ** 2)) / arm)
                        if window.any() and result.status not in FAILED else None)
    mass = result.column("est_mass_kg")[settled]
    truth = result.column("truth_mass_kg")[settled]
    finite = np.isfinite(mass)
    row["mass_error"] = (float(np.max(np.abs(mass[finite] / truth[finite] - 1.0)))
                         if finite.any() and result.status not in FAILED else None)
    row["within_3sigma"], row["sigma_samples"] = _honesty(result, settled)
    return row


def _honesty(result, settled: np.ndarray) -> tuple[int, int]:
    """Of the samples from ``settled`` on where a spread is reported (mass and each inertia
    axis), how many have the true error within 3 reported sigma, and how many there are."""
    inside = total = 0
    for est, truth, sd in (("est_mass_kg", "truth_mass_kg", "est_mass_sd_kg"),
                           *((f"est_j{a}_kg_m2", f"truth_j{a}_kg_m2", f"est_j{a}_sd_kg_m2")
                             for a in ("xx", "yy", "zz"))):
        spread = result.column(sd)[settled]
        error = np.abs(result.column(est)[settled] - result.column(truth)[settled])
        known = np.isfinite(spread) & np.isfinite(error)
        inside += int(np.sum(error[known] <= 3.0 * spread[known]))
        total += int(np.sum(known))
    return inside, total


def fly(spec, controller: str, runs: int | None, workers: int | None) -> list[dict]:
    jobs = [(r.index, r.scenario, controller, spec.base_dir)
            for r in list(sample(spec))[:runs or spec.runs]]
    with ProcessPoolExecutor(max_workers=workers or os.cpu_count() or 1) as pool:
        return list(pool.map(fly_one, jobs, chunksize=4))


def _spread(values: list) -> dict | None:
    v = np.array([x for x in values if x is not None], dtype=float)
    if len(v) == 0:
        return None
    return {"n": int(len(v)), "median": float(np.median(v)), "p99": float(np.percentile(v, 99)),
            "max": float(v.max())}


def summary(rows_by: dict[str, list[dict]]) -> dict:
    out: dict = {}
    for ctl, rows in rows_by.items():
        failed = [r for r in rows if r["status"] in FAILED]
        ok = [r for r in rows if r["status"] not in FAILED]
        s = {"runs": len(rows), "ok": len(ok),
             "crashed": sum(r["status"] == "crashed" for r in failed),
             "diverged": sum(r["status"] == "diverged" for r in failed),
             "error": sum(r["status"] == "error" for r in failed),
             "failures": [{k: r[k] for k in ("run", "airframe", "status", "t_pickup_s",
                                             "payload_fraction", "offset_arms")}
                          for r in failed],
             "sag_arms": _spread([r["sag_arms"] for r in ok]),
             "rmse_arms": _spread([r["rmse_arms"] for r in ok]),
             "rmse_within_3pct_arm": sum(r["rmse_arms"] is not None
                                         and r["rmse_arms"] <= RMSE_TOL_ARMS for r in ok),
             "touched_ground": sum(r["touched_ground"] for r in ok)}
        if ctl in ADAPTIVE:
            inside = sum(r.get("within_3sigma", 0) for r in ok)
            total = sum(r.get("sigma_samples", 0) for r in ok)
            s["within_3sigma"] = {"inside": inside, "samples": total,
                                  "fraction": inside / total if total else None}
            s["mass_error"] = _spread([r["mass_error"] for r in ok])
            s["mass_within_2pct"] = sum(r["mass_error"] is not None
                                        and r["mass_error"] <= MASS_TOL for r in ok)
        s["by_airframe"] = {}
        for name in dict.fromkeys(r["airframe"] for r in rows):
            mine = [r for r in rows if r["airframe"] == name]
            good = [r for r in mine if r["status"] not in FAILED]
            s["by_airframe"][name] = {
                "runs": len(mine), "failed": len(mine) - len(good),
                "touched_ground": sum(r["touched_ground"] for r in good),
                "rmse_arms": _spread([r["rmse_arms"] for r in good]),
                "sag_arms": _spread([r["sag_arms"] for r in good]),
                "mass_error": (_spread([r["mass_error"] for r in good]) if ctl in ADAPTIVE
                               else None)}
        out[ctl] = s
    return out


def _cell(spread: dict | None, scale: float, unit: str, digits: int = 1) -> str:
    if spread is None:
        return "-"
    return (f"{spread['median'] * scale:.{digits}f} / {spread['max'] * scale:.{digits}f}"
            f"{unit}")


def _honest_cell(h: dict | None) -> str:
    if not h or not h["samples"]:
        return "-"
    return f"{h['fraction'] * 100:.2f} % of {h['samples']}"


def markdown(s: dict, campaign: str) -> str:
    lines = campaign_page(
        "Payload pickups", campaign, "pickup", "vehicle, payload, pickup time and noise",
        ", each measured from its own pickup: the sag is the largest distance from the "
        "reference in the 5 s after it, the mass error the largest from 15 s after it to the "
        "end, the RMSE over 15-20 s after it; lengths in arm lengths (median / worst). Touched the ground: "
        "runs the harness calls ok (no impact over 2 m/s) whose vehicle came within "
        f"{GROUND_CONTACT_ARMS:g} arm of the ground after the pickup. Within 3 sigma: of "
        "the samples from 15 s after the pickup where a spread is reported (mass and "
        "each inertia axis, 10 Hz), those whose true error is within 3 reported sigma.",
        ["controller", "runs", "ok", "crashed", "diverged", "ok, touched the ground",
         "sag (% arm)", "RMSE (% arm)", "RMSE within 3 % arm", "mass error", "mass within 2 %",
         "within 3 sigma"],
        [(ctl, v["runs"], v["ok"], v["crashed"], v["diverged"], v["touched_ground"],
          _cell(v["sag_arms"], 100.0, ""), _cell(v["rmse_arms"], 100.0, "", 2),
          f"{v['rmse_within_3pct_arm']} of {v['ok']}",
          _cell(v.get("mass_error"), 100.0, " %", 2),
          f"{v['mass_within_2pct']} of {v['ok']}" if "mass_within_2pct" in v else "-",
          _honest_cell(v.get("within_3sigma"))) for ctl, v in s.items()])
    lines += ["", "## By airframe", "",
              "| controller | airframe | runs | failed | ok, touched the ground | sag (% arm) "
              "| RMSE (% arm) | mass error |",
              "|---|---|---|---|---|---|---|---|"]
    for ctl, v in s.items():
        for name, a in v["by_airframe"].items():
            lines.append(f"| {ctl} | {name} | {a['runs']} | {a['failed']} | "
                         f"{a['touched_ground']} | "
                         f"{_cell(a['sag_arms'], 100.0, '')} | "
                         f"{_cell(a['rmse_arms'], 100.0, '', 2)} | "
                         f"{_cell(a['mass_error'], 100.0, ' %', 2)} |")
    lines += failures_section(s, lambda f: (
        f"pickup at {f['t_pickup_s']:.1f} s, +{f['payload_fraction'] * 100:.0f} %, "
        f"offset {f['offset_arms']} arm"))
    return "\n".join(lines) + "\n"


def main() -> int:
    return campaign_main(__doc__.split("\n\n")[0], ROOT / "examples/campaign-pickup.yaml",
                         ROOT / "docs/results/pickup.md", CONTROLLERS, fly, summary, markdown)


if __name__ == "__main__":
    sys.exit(main())
