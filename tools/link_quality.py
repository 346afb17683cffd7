"""The daemon over a bad link: the same flight through the plant's link impairment.

`sitl-plant serve --speed 1` flies a 1.40 kg quadrotor with another inertia than the belief
(seed000-quad's 1.16 kg, (0.013, 0.013, 0.024) kg m²) and `companion run` flies it with
configs/seed000-quad.toml: a figure-eight with yaw motion for 60 s, then lands. Each case
impairs the offboard link both ways (`--link-loss`, `--link-jitter-ms`); the table gives the
daemon's tracking RMSE, its final estimates against the truth, and its counters.

    python tools/link_quality.py [--cases clean,loss30,loss5-jitter10,loss30-jitter50]
                                 [--instance 120] [--config FILE] [--mode rate|attitude]
                                 [--predict-delay] [--json]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from sitl_plant.launch import Process  # noqa: E402

TRUTH_MASS_KG = 1.40
TRUTH_INERTIA = (0.016, 0.015, 0.028)
CASES = {
    "clean": [],
    "loss30": ["--link-loss", "0.3"],
    "loss5-jitter10": ["--link-loss", "0.05", "--link-jitter-ms", "10"],
    "loss30-jitter50": ["--link-loss", "0.3", "--link-jitter-ms", "50"],
}
AIRFRAME = f"""base: seed000-quad
name: seed000-quad-1.4kg
mass: {TRUTH_MASS_KG}
inertia: {list(TRUTH_INERTIA)}
"""
TRAJECTORY = """type: figure8
center: [0.0, 0.0, -2.5]
size: [1.2, 0.6]
period_s: 8.0
yaw_amplitude_deg: 30.0
yaw_period_s: 4.0
duration_s: 60.0
"""
FLIGHT_TIMEOUT_S = 240.0


def fly(case: str, extra: list[str], instance: int, work: Path, config: Path) -> dict:
    run_dir = work / case
    run_dir.mkdir()
    with contextlib.ExitStack() as stack:
        out = open(run_dir / "daemon.out", "w")
        stack.callback(out.close)
        daemon = Process("companion", ["companion", "run", "--connect",
                                       f"udpin://127.0.0.1:{14540 + instance}", "--config",
                                       str(config),
                                       "--trajectory", str(work / "figure8.yaml"),
                                       "--run-dir", str(run_dir)],
                         run_dir / "daemon.log", stdout=out)
        stack.callback(daemon.stop)
        while "link open:" not in daemon.log_text():
            if daemon.proc.poll() is not None:
                raise RuntimeError(f"companion exited: {daemon.last_line()}")
            time.sleep(0.1)
        plant = Process("sitl_plant", ["sitl_plant", "serve", "--speed", "1", "--instance",
                                       str(instance), "--airframe", str(work / "airframe.yaml"),
                                       "--link-seed", "1", *extra], run_dir / "vehicle.log")
        stack.callback(plant.stop)
        deadline = time.monotonic() + FLIGHT_TIMEOUT_S
        while daemon.proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.5)
        out.flush()
    lines = (run_dir / "daemon.out").read_text().strip().splitlines()
    if not lines:
        return {"case": case, "error": daemon.last_line()}
    summary = json.loads(lines[-1])
    inertia = summary.get("inertia") or [float("nan")] * 3
    return {"case": case, "completed": summary["completed"],
            "tracking_rmse_m": summary["tracking_rmse_m"],
            "mass_error": summary["mass"] / TRUTH_MASS_KG - 1,
            "inertia_error": [j / t - 1 for j, t in zip(inertia, TRUTH_INERTIA)],
            "setpoints": summary["setpoints"], "stale_states": summary["stale_states"],
            "out_of_order": summary.get("out_of_order"), "divergences": summary["divergences"]}


def flight_config(path: Path, mode: str | None, predict_delay: bool, work: Path) -> Path:
    """``path``, or a copy of it with ``mode`` and ``predict_delay`` set (top-level keys)."""
    if mode is None and not predict_delay:
        return path
    lines = [line for line in path.read_text().splitlines()
             if not line.startswith(("mode ", "mode=", "predict_delay"))]
    first_section = next((i for i, line in enumerate(lines) if line.startswith("[")),
                         len(lines))
    extra = ([f'mode = "{mode}"'] if mode else []) + (["predict_delay = true"]
                                                      if predict_delay else [])
    copy = work / path.name
    copy.write_text("\n".join(lines[:first_section] + extra + lines[first_section:]) + "\n")
    return copy


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cases", default=",".join(CASES))
    parser.add_argument("--instance", type=int, default=120)
    parser.add_argument("--config", type=Path, default=ROOT / "configs" / "seed000-quad.toml",
                        help="the daemon's configuration")
    parser.add_argument("--mode", choices=("rate", "attitude", "torque"),
                        help="fly this mode instead of the configuration's")
    parser.add_argument("--predict-delay", action="store_true",
                        help="predict the state over the link's measured delay")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    work = Path(tempfile.mkdtemp(prefix="link-quality-"))
    (work / "airframe.yaml").write_text(AIRFRAME)
    (work / "figure8.yaml").write_text(TRAJECTORY)
    config = flight_config(args.config.resolve(), args.mode, args.predict_delay, work)
    rows = [fly(c, CASES[c], args.instance, work, config) for c in args.cases.split(",")]
    if args.json:
        print(json.dumps(rows))
        return
    print("| link | completed | tracking RMSE (cm) | mass (%) | inertia x, y, z (%) | "
          "setpoints | stale states | out of order | divergences |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        if "error" in r:
            print(f"| {r['case']} | failed: {r['error']} |")
            continue
        j = ", ".join(f"{100 * e:+.1f}" for e in r["inertia_error"])
        print(f"| {r['case']} | {r['completed']} | {100 * r['tracking_rmse_m']:.1f} | "
              f"{100 * r['mass_error']:+.2f} | {j} | {r['setpoints']} | {r['stale_states']} | "
              f"{r['out_of_order']} | {r['divergences']} |")
    print(f"logs in {work}")


if __name__ == "__main__":
    main()
