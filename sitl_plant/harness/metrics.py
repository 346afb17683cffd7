"""Figures of a harness run over a stretch of time: what the reproductions and tests report.

All errors are against the plant's truth at the same step (after its events), the inertia
about the vehicle's current centre of mass, the centre of mass from the rotor-plane centre.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sitl_plant.harness.runner import RunResult


@dataclass(frozen=True)
class Stretch:
    """Worst errors in ``[t0, t1)``; ``None`` where the controller does not estimate it."""

    rmse_m: float
    mass_rel: float | None  # max |m̂/m − 1|
    inertia_rel: np.ndarray | None  # max |Ĵ_ii/J_ii − 1| per axis
    com_m: np.ndarray | None  # max |ĉ − c| per horizontal axis

    def row(self) -> list[str]:
        """Table cells: RMSE cm, mass %, inertia %, centre of mass mm."""
        def pct(v):
            return "n/a" if v is None else ", ".join(f"{100 * x:.1f}" for x in np.atleast_1d(v))

        return [f"{100 * self.rmse_m:.2f}", pct(self.mass_rel), pct(self.inertia_rel),
                "n/a" if self.com_m is None else ", ".join(f"{1000 * x:.1f}" for x in self.com_m)]


def _estimated(values: np.ndarray) -> bool:
    return bool(np.all(np.isfinite(values)))


def stretch(result: RunResult, t0: float, t1: float) -> Stretch:
    t = result.column("t_s")
    w = (t >= t0 - 1e-9) & (t < t1 - 1e-9)
    if not np.any(w):
        raise ValueError(f"no samples in [{t0}, {t1}) s")
    err = np.stack([result.column(f"p_{a}_m") - result.column(f"p_ref_{a}_m") for a in "ned"],
                   axis=1)[w]
    rmse = float(np.sqrt(np.mean(np.sum(err * err, axis=1))))
    mass = result.column("est_mass_kg")[w]
    mass_rel = (float(np.max(np.abs(mass / result.column("truth_mass_kg")[w] - 1)))
                if _estimated(mass) else None)
    axes = ("xx", "yy", "zz")
    j = np.stack([result.column(f"est_j{a}_kg_m2") for a in axes], axis=1)[w]
    j_true = np.stack([result.column(f"truth_j{a}_kg_m2") for a in axes], axis=1)[w]
    inertia_rel = np.max(np.abs(j / j_true - 1), axis=0) if _estimated(j) else None
    c = np.stack([result.column(f"est_com_{a}_m") for a in "xy"], axis=1)[w]
    c_true = np.stack([result.column(f"truth_com_{a}_m") for a in "xy"], axis=1)[w]
    com = np.max(np.abs(c - c_true), axis=0) if _estimated(c) else None
    return Stretch(rmse, mass_rel, inertia_rel, com)
