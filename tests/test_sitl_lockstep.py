"""Lockstep: a pymavlink torque-mode client flies the vehicle; two runs give identical truth logs."""

from __future__ import annotations

import numpy as np

from sitl_plant.harness.torque_client import fly
from tests.sitl_server import OFFBOARD_PEER, pymavlink_link, sitl

INSTANCE = 6
SIM_SECONDS = 8.0


def run_once(tmp_path, name):
    log = tmp_path / f"{name}.csv"
    with sitl(INSTANCE, 1.0, "--lockstep", "--truth-log", str(log),
              "--duration", str(SIM_SECONDS + 1.0)):
        conn = pymavlink_link(OFFBOARD_PEER + INSTANCE)
        try:
            fly(conn, 1 + INSTANCE, SIM_SECONDS)
        finally:
            conn.close()
    return log.read_text()


def test_lockstep_torque_mode_is_repeatable(tmp_path):
    first = run_once(tmp_path, "a")
    second = run_once(tmp_path, "b")
    rows = first.strip().splitlines()
    data = np.array([[float(v) for v in r.split(",")] for r in rows[1:]])
    z = data[:, 3]
    assert z.min() < -1.5  # it took off under the client's torque-mode control...
    assert abs(z[int(6.0 / 0.004)] + 2.0) < 0.3  # ...and holds near 2 m
    assert first == second  # bit for bit
