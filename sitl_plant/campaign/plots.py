"""A campaign's plots: the distribution of each error over the runs that finished, and each
error against each varied key (one point a run)."""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from sitl_plant.campaign.summary import ERRORS  # noqa: E402

LABELS = {"rmse_m": "tracking RMSE (m)", "max_error_m": "largest tracking error (m)",
          "mass_error_rel": "mass error (relative)",
          "inertia_error_max_rel": "largest inertia error (relative)"}


def _finite(value) -> bool:
    return isinstance(value, (int, float)) and math.isfinite(value)


def plot_campaign(rows: list[dict], out_dir: Path, title: str) -> list[Path]:
    """``distributions.png`` and ``vs_<key>.png`` for each varied key; returns the files."""
    out_dir.mkdir(parents=True, exist_ok=True)
    ok = [r for r in rows if r["status"] == "ok"]
    errors = [k for k in ERRORS if any(_finite(r.get(k)) for r in ok)]
    written = []
    fig, axes = plt.subplots(1, max(len(errors), 1), figsize=(4 * max(len(errors), 1), 3.2),
                             squeeze=False)
    for ax, key in zip(axes[0], errors):
        ax.hist([r[key] for r in ok if _finite(r.get(key))], bins=30, color="#4c72b0")
        ax.set_xlabel(LABELS[key])
        ax.set_ylabel("runs")
    fig.suptitle(f"{title}: {len(ok)} of {len(rows)} runs ok")
    fig.tight_layout()
    written.append(out_dir / "distributions.png")
    fig.savefig(written[-1], dpi=110)
    plt.close(fig)
    varied = [k for k in (rows[0] if rows else {}) if k.startswith("vary.")]
    for key in varied:
        fig, axes = plt.subplots(1, max(len(errors), 1), figsize=(4 * max(len(errors), 1), 3.2),
                                 squeeze=False)
        for ax, error in zip(axes[0], errors):
            points = [(r[key], r[error]) for r in ok
                      if _finite(r.get(key)) and _finite(r.get(error))]
            ax.scatter([p[0] for p in points], [p[1] for p in points], s=8, color="#dd8452")
            ax.set_xlabel(key[len("vary."):])
            ax.set_ylabel(LABELS[error])
        fig.suptitle(f"{title}: errors against {key[len('vary.'):]}")
        fig.tight_layout()
        written.append(out_dir / f"vs_{key[len('vary.'):].replace('.', '_')}.png")
        fig.savefig(written[-1], dpi=110)
        plt.close(fig)
    return written
