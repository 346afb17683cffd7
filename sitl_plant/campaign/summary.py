"""A campaign's summary: runs by status, and the spread of each error over the runs that
finished (median, p90, p99, max of the magnitudes)."""

from __future__ import annotations

import math

import numpy as np

ERRORS = ("rmse_m", "max_error_m", "mass_error_rel", "inertia_error_max_rel")


def summarise(rows: list[dict]) -> dict:
    statuses: dict[str, int] = {}
    for row in rows:
        statuses[row["status"]] = statuses.get(row["status"], 0) + 1
    spread = {}
    for key in ERRORS:
        values = np.array([abs(r[key]) for r in rows if r["status"] == "ok"
                           and isinstance(r.get(key), float) and math.isfinite(r[key])])
        if values.size:
            spread[key] = {"median": float(np.median(values)),
                           "p90": float(np.percentile(values, 90)),
                           "p99": float(np.percentile(values, 99)),
                           "max": float(values.max()), "runs": int(values.size)}
    return {"status": statuses, "errors": spread}


def table(summary: dict) -> str:
    """The summary as a text table."""
    lines = ["runs: " + ", ".join(f"{n} {s}" for s, n in sorted(summary["status"].items())),
             f"{'error':<24}{'median':>10}{'p90':>10}{'p99':>10}{'max':>10}{'runs':>7}"]
    for key, s in summary["errors"].items():
        lines.append(f"{key:<24}{s['median']:>10.4g}{s['p90']:>10.4g}{s['p99']:>10.4g}"
                     f"{s['max']:>10.4g}{s['runs']:>7d}")
    return "\n".join(lines)
