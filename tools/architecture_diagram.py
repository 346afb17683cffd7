"""docs/architecture.png: the layers (who imports whom) and the walk of one telemetry sample
through the daemon. Regenerate after changing either (docs/architecture.md describes both):

    python tools/architecture_diagram.py [--out docs/architecture.png]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import FancyArrowPatch, FancyBboxPatch  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]

# (x, y, width, height, title, lines, colour), in axes units
LAYERS = {
    "laws": (0.05, 0.04, 0.9, 0.2, "companion: the laws (no I/O, no clock)",
             "types · geometry · allocation · control/ · estimation/", "#dbe9f6"),
    "library": (0.05, 0.30, 0.9, 0.17, "companion: the rest of the library (files, no sockets)",
                "airframes · config · trajectory · mavlink (codec) · identify · compiled\n"
                "(robot_arm, seeds 002 and 004, sits beside the programs: it imports the "
                "library, none of them imports it)", "#e3f1e0"),
    "daemon": (0.05, 0.55, 0.27, 0.2, "companion.daemon",
               "link · telemetry · output_history\nlearning · latency · phases\ncontrol_step · publisher · outbox\nservice · api",
               "#fde7d2"),
    "plant": (0.365, 0.55, 0.27, 0.2, "sitl_plant",
              "physics (geometry, types only)\nfirmware: core · px4 · ardupilot\n"
              "bridge (HANDLERS) · serve\nharness · launch", "#f3e1f5"),
    "mission": (0.68, 0.55, 0.27, 0.2, "mission",
                "planner · missionfile · planning\ncli · fly · report\n"
                "api_client · rundir · flown", "#f7f3d0"),
    "programs": (0.05, 0.83, 0.9, 0.12, "programs",
                 "companion (companion.cli) · sitl-plant (sitl_plant.cli) · mission (mission.cli)",
                 "#eeeeee"),
}
IMPORTS = [("daemon", "library"), ("plant", "library"), ("mission", "library"),
           ("library", "laws"), ("programs", "daemon"), ("programs", "plant"),
           ("programs", "mission")]
PROCESS_LINKS = [("mission", "plant", "starts as processes\n(sitl_plant.launch)"),
                 ("mission", "daemon", "local API\n(socket)")]

WALK = [
    ("socket", "UDP / TCP / serial bytes\ndaemon.link: decoded, queued"),
    ("service._handle", "from the autopilot? file it\n(telemetry.take) or, for an\nATTITUDE_QUATERNION, tick"),
    ("telemetry.state", "with the position and outputs\nof its time: stale? invalid?\n-> none, else a VehicleState"),
    ("phases.advance", "one step toward the goal\n(commands via outbox)"),
    ("control_step.fly", "learn from the settled states;\nreference, controller, checks,\nsetpoint -> link, run-log row"),
    ("publisher.publish", "estimates at estimate_rate_hz:\nNAMED_VALUE_FLOAT, API events"),
]


def _box(ax, x, y, w, h, title, body, colour):
    ax.add_patch(FancyBboxPatch((x, y), w, h, boxstyle="round,pad=0.01", fc=colour,
                                ec="0.35", lw=1.0))
    ax.text(x + w / 2, y + h - 0.03, title, ha="center", va="top", fontsize=9,
            fontweight="bold")
    ax.text(x + w / 2, y + h / 2 - 0.03, body, ha="center", va="center", fontsize=7.5)


def _arrow(ax, a, b, style="-|>", ls="-", colour="0.25"):
    ax.add_patch(FancyArrowPatch(a, b, arrowstyle=style, mutation_scale=12, lw=1.0, ls=ls,
                                 color=colour))


def draw(path: Path) -> None:
    fig, (left, right) = plt.subplots(1, 2, figsize=(14, 7), gridspec_kw={"width_ratios": [3, 2]})
    for ax in (left, right):
        ax.set_xlim(0, 1)
        ax.set_ylim(0, 1)
        ax.axis("off")
    for name, (x, y, w, h, title, body, colour) in LAYERS.items():
        _box(left, x, y, w, h, title, body, colour)
    for src, dst in IMPORTS:
        sx, sy, sw, _, *_ = LAYERS[src]
        dx, dy, dw, dh, *_ = LAYERS[dst]
        start = (sx + sw / 2, LAYERS[src][1])
        end = (min(max(sx + sw / 2, dx + 0.05), dx + dw - 0.05), dy + dh)
        _arrow(left, start, end)
    mx, my, _, mh, *_ = LAYERS["mission"]
    px, py, pw, ph, *_ = LAYERS["plant"]
    _arrow(left, (mx, my + 0.13), (px + pw, py + 0.13), ls="--", colour="C3")
    left.text((mx + px + pw) / 2, my + 0.165, "starts", ha="center", fontsize=7, color="C3")
    left.text(0.5, 0.785, "solid: imports (downward only)   dashed: at run time, not an import "
              "(mission fly starts the plant and talks to the daemon's API)", ha="center",
              fontsize=7.5, color="0.3")
    left.set_title("Layers", fontsize=11)
    n = len(WALK)
    for i, (title, body) in enumerate(WALK):
        y = 0.92 - i * (0.88 / n)
        _box(right, 0.08, y - 0.1, 0.84, 0.1, title, body, "#fde7d2")
        if i + 1 < n:
            _arrow(right, (0.5, y - 0.1), (0.5, y - 0.88 / n + 0.005))
    right.set_title("One ATTITUDE_QUATERNION through the daemon", fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "architecture.png")
    args = parser.parse_args()
    draw(args.out)
    print(f"written {args.out}")


if __name__ == "__main__":
    main()
