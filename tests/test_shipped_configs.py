"""Each shipped companion configuration matches its airframe and flies it out of the box."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from companion.airframes import load_airframe
from companion.daemon.flight_config import load_flight_config
from tests.sitl_server import OFFBOARD_PEER, sitl, worker_instance

CONFIGS = sorted((Path(__file__).resolve().parent.parent / "configs").glob("*.toml"))
FIRST_INSTANCE = worker_instance(20)  # (one per config)
TRACKING_RMSE_M = 0.10  # a figure-eight flown from a correct belief: a few cm (demo: 8.7 cm
# from a 30 % wrong one); 10 cm would mean the thrust curve or geometry is off


def test_every_shipped_airframe_has_a_config():
    assert {p.stem for p in CONFIGS} == {"seed000-quad", "seed003-quad", "generic-quad-x"}


@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: p.stem)
def test_config_matches_the_plant_airframe(path):
    cfg = load_flight_config(path)
    truth = load_airframe(path.stem)
    assert cfg.thrust_curve.max_thrust_n == pytest.approx(truth.thrust_max_n, rel=1e-3)
    assert cfg.belief.mass_kg == truth.mass_kg
    np.testing.assert_allclose(cfg.belief.inertia_diagonal, truth.inertia_diagonal)
    np.testing.assert_allclose(cfg.belief.allocation_matrix(), truth.allocation_matrix())


@pytest.mark.parametrize("index, path", list(enumerate(CONFIGS)), ids=lambda x: getattr(x, "stem", ""))
def test_config_flies_its_airframe_out_of_the_box(tmp_path, index, path):
    instance = FIRST_INSTANCE + index
    with sitl(instance, 4.0, "--lockstep", "--airframe", path.stem):
        proc = subprocess.run([sys.executable, "-m", "companion", "run", "--connect",
                               f"udpin://0.0.0.0:{OFFBOARD_PEER + instance}", "--config",
                               str(path), "--duration", "16", "--run-dir", str(tmp_path)],
                              capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout.strip().splitlines()[-1])
    assert summary["completed"] and summary["tracking_rmse_m"] < TRACKING_RMSE_M
    assert "landing -> done" in proc.stderr  # flown, landed and disarmed
    print(f"{path.stem}: tracking RMSE {summary['tracking_rmse_m'] * 100:.1f} cm, "
          f"mass {summary['mass']:.3f} kg")
