"""What a cold numba cache costs each program before it does its job (a newcomer's first run).

For each program, a fresh empty NUMBA_CACHE_DIR: the time from the process start to the point
where it is ready, cold (everything compiles) and then warm (the same cache, loaded):

- ``sitl-plant sim examples/figure8.yaml``: the whole run (20 s simulated);
- ``sitl-plant serve``: to its "serving" line (the vehicle warmed up, links open);
- ``companion run`` (examples/demo-flight.toml): to its "link open:" line (warmed up).

    python tools/bench/cold_start.py [--repeat N]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PORT = 14990  # the companion listens here; nothing answers, it only has to get ready


def _until(cmd: list[str], ready: str | None, env: dict) -> float:
    """Seconds from start until a stderr line contains ``ready`` (or the process exits)."""
    started = time.perf_counter()
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    try:
        for line in proc.stderr:
            if ready is not None and ready in line:
                return time.perf_counter() - started
        proc.wait()
        if proc.returncode != 0:
            raise RuntimeError(f"{' '.join(cmd)} exited {proc.returncode}")
        return time.perf_counter() - started
    finally:
        if proc.poll() is None:
            proc.terminate()
            proc.wait(10)


PROGRAMS = {
    "sitl-plant sim (whole 20 s run)": ([sys.executable, "-m", "sitl_plant", "sim",
                                         "examples/figure8.yaml", "--json"], None),
    "sitl-plant serve (to serving)": ([sys.executable, "-m", "sitl_plant", "serve",
                                       "--instance", "90"], "serving"),
    "companion run (to link open)": ([sys.executable, "-m", "companion", "run", "--connect",
                                      f"udpin://127.0.0.1:{PORT}", "--config",
                                      "examples/demo-flight.toml", "--run-dir",
                                      tempfile.mkdtemp(prefix="cold-start-")], "link open:"),
}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=int, default=1)
    args = parser.parse_args()
    print(f"{'program':34s} {'cold (s)':>9s} {'warm (s)':>9s} {'compile (s)':>12s}")
    for name, (cmd, ready) in PROGRAMS.items():
        cold, warm = [], []
        for _ in range(args.repeat):
            env = dict(os.environ, NUMBA_CACHE_DIR=tempfile.mkdtemp(prefix="numba-cold-"))
            cold.append(_until(cmd, ready, env))
            warm.append(_until(cmd, ready, env))
        c, w = statistics.median(cold), statistics.median(warm)
        print(f"{name:34s} {c:9.1f} {w:9.1f} {c - w:12.1f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
