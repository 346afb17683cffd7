"""Lockstep: a pymavlink torque-mode client flies the vehicle; two runs give identical truth logs."""

from __future__ import annotations

import numpy as np

from sitl_plant.harness.torque_client import fly
from tests.sitl_server import OFFBOARD_PEER, pymavlink_link, sitl, worker_instance

INSTANCE = worker_instance(6)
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


def lockstep_rows(text):
    """The rows of the client's flight: after it stops answering, the vehicle waits out the
    guard and runs free until the end of the run, which wall-clock timing decides."""
    rows = text.strip().splitlines()
    return [rows[0]] + [r for r in rows[1:] if float(r.split(",", 1)[0]) <= SIM_SECONDS]


def test_lockstep_torque_mode_is_repeatable(tmp_path):
    first = lockstep_rows(run_once(tmp_path, "a"))
    second = lockstep_rows(run_once(tmp_path, "b"))
    rows = first
    data = np.array([[float(v) for v in r.split(",")] for r in rows[1:]])
    z = data[:, 3]
    assert z.min() < -1.5  # it took off under the client's torque-mode control...
    assert abs(z[int(6.0 / 0.004)] + 2.0) < 0.3  # ...and holds near 2 m
    assert len(first) > SIM_SECONDS * 250
    assert first == second  # bit for bit
