"""The daemon over a link that reorders and loses (issue 14), in-process: late messages are
dropped by the vehicle's timestamps and counted, never flown; a flight whose estimates had
to be reset is not reported as completed."""

from __future__ import annotations

import numpy as np
import pytest

from companion.mavlink import mavlink
from tests.test_companion_service import (DT, attitude, feed, flight, fly, flying_service,
                                          position)


def outputs(t_us, u=0.6):
    return mavlink.MAVLink_actuator_output_status_message(t_us, 4, [u] * 4 + [0.0] * 28)


def test_a_late_attitude_gets_no_setpoint_and_is_counted():
    svc, link = flying_service()
    t = fly(svc, 0.0, 10 * DT)
    n = len(link.setpoints())
    feed(svc, position(t))
    feed(svc, attitude(t - 3 * DT))  # delivered after newer ones
    assert len(link.setpoints()) == n and svc.counters["out_of_order"] == 1
    feed(svc, attitude(t))
    assert len(link.setpoints()) == n + 1


def test_a_late_position_does_not_replace_a_newer_one():
    svc, link = flying_service()
    t = fly(svc, 0.0, 10 * DT)
    feed(svc, position(t, (0.0, 0.0, -2.0)))
    feed(svc, position(t - 5 * DT, (9.0, 9.0, -9.0)))  # late and far: must be ignored
    assert svc.telemetry.p[0] == 0.0 and svc.counters["out_of_order"] == 1


def test_late_motor_outputs_for_an_interval_already_flown_are_dropped():
    svc, _ = flying_service()
    t = fly(svc, 0.0, 2.0)  # states flown up to 2 s
    feed(svc, outputs(2_000_000, 0.6))
    feed(svc, outputs(int((t - 5 * DT) * 1e6), 0.9))  # 20 ms late: its interval is integrated
    assert svc.telemetry.outputs[0] == 0.6 and svc.counters["out_of_order"] == 1
    feed(svc, outputs(1_000, 0.5))  # two seconds back: the autopilot rebooted (or wrapped)
    assert svc.telemetry.outputs[0] == 0.5 and svc.counters["out_of_order"] == 1


def test_a_state_takes_the_position_of_its_time_not_a_newer_one():
    svc, _ = flying_service()
    tm = svc.telemetry
    t = fly(svc, 0.0, 10 * DT)
    feed(svc, position(t, (0.1, 0.0, -2.0)))
    feed(svc, position(t + DT, (0.9, 0.0, -2.0)))  # overtook its attitude on the link
    state, _ = tm.state(attitude(t))
    assert state.p_ned_m[0] == 0.1
    state, _ = tm.state(attitude(t + DT))
    assert state.p_ned_m[0] == 0.9


def test_motor_outputs_are_what_was_held_over_the_interval_since_the_last_state():
    """A report holds from its stamp (when the autopilot computed it) to the next one's."""
    svc, _ = flying_service()
    tm = svc.telemetry
    feed(svc, position(0.0))
    feed(svc, outputs(0, 0.3))
    assert tm.state(attitude(0.0))[0].motor_outputs[0] == 0.3
    feed(svc, outputs(4_000, 0.4))
    feed(svc, outputs(8_000, 0.8))
    state, _ = tm.state(attitude(2 * DT))  # the attitude of 4 ms was lost: 0.3 then 0.4
    assert state.motor_outputs[0] == pytest.approx(0.35, abs=1e-12)
    feed(svc, outputs(16_000, 0.2))  # the report of 12 ms lost: 0.8 held 8-16 ms
    feed(svc, outputs(12_000, 0.6))  # ... until it arrives late, inside the interval
    state, _ = tm.state(attitude(4 * DT))
    assert state.motor_outputs[0] == pytest.approx(0.7, abs=1e-12)  # 0.8 then 0.6
    state, _ = tm.state(attitude(5 * DT))  # 16-20 ms: the report of 16 ms in force
    assert state.motor_outputs[0] == 0.2
    feed(svc, outputs(20_000, np.nan))  # rejected: as if lost, the report before holds
    state, _ = tm.state(attitude(6 * DT))
    assert state.motor_outputs[0] == 0.2 and svc.counters["rejected_outputs"] == 1


def test_an_interval_whose_outputs_were_lost_is_marked_incomplete():
    """The estimators leave such an interval out (companion.estimation.icl)."""
    svc, _ = flying_service()
    tm = svc.telemetry
    feed(svc, position(0.0))
    for k in range(20):  # a regular stream: its period is measured
        feed(svc, outputs(k * 4_000, 0.5))
        state, _ = tm.state(attitude(k * DT))
    assert state.motor_outputs_complete
    state, _ = tm.state(attitude(21 * DT))  # the report of 80 ms lost: 76 ms held to 84 ms
    assert state.motor_outputs[0] == 0.5 and not state.motor_outputs_complete
    feed(svc, outputs(84_000, 0.5))
    state, _ = tm.state(attitude(22 * DT))
    assert state.motor_outputs_complete


def test_a_daemon_that_fell_behind_answers_the_newest_state_only():
    svc, link = flying_service()
    t = fly(svc, 0.0, 10 * DT)
    n = len(link.setpoints())
    for k in range(3):  # three states queued while the daemon was busy
        msg = attitude(t + k * DT)
        msg._header = mavlink.MAVLink_header(msg.id, srcSystem=1, srcComponent=1)
        svc.link.queue.put_nowait(msg)
    feed(svc, position(t))
    feed(svc, svc.link.queue.get_nowait())
    assert len(link.setpoints()) == n + 1 and svc.counters["superseded_states"] == 2
    assert svc.telemetry.t_now == pytest.approx(t + 2 * DT)


def test_a_rebooted_autopilot_clock_is_followed():
    svc, link = flying_service()
    fly(svc, 50.0, 50.0 + 10 * DT)
    n = len(link.setpoints())
    fly(svc, 0.0, 10 * DT)  # time_boot_ms from zero again
    assert len(link.setpoints()) == n + 10 and svc.counters["out_of_order"] == 0


def test_a_flight_whose_estimates_were_reset_is_not_completed():
    cfg = flight(failsafe={"divergence_error_m": 1.0, "divergence_s": 0.5}, duration_s=2.0)
    svc, _ = flying_service(cfg)
    t = fly(svc, 0.0, 0.6, p=(2.0, 0.0, -2.0))  # 2 m off for 0.6 s: a divergence, reset
    assert svc.counters["divergences"] == 1 and svc.phases.phase == "fly"
    fly(svc, t, 2.2)  # back on the reference until the plan's end
    assert svc.phases.phase != "fly" and svc.phases.completed is False


def test_a_clean_flight_is_completed():
    svc, _ = flying_service(flight(duration_s=1.0))
    fly(svc, 0.0, 1.2)
    assert svc.phases.phase != "fly" and svc.phases.completed is True


def test_estimates_are_saved_in_flight_whole_and_warm_start_from_them(tmp_path):
    """A daemon killed outright keeps what it learnt up to SAVE_EVERY_S ago."""
    from companion.daemon.runlog import RunLog
    from companion.daemon.service import SAVE_EVERY_S

    svc, _ = flying_service()
    svc.run_log = RunLog(tmp_path)
    saved = tmp_path / "estimates.pkl"
    fly(svc, 0.0, SAVE_EVERY_S - DT)
    assert not saved.exists()
    fly(svc, SAVE_EVERY_S, SAVE_EVERY_S + DT)  # the state at 5 s: saved after its update
    assert saved.exists() and not (tmp_path / "estimates.pkl.partial").exists()
    svc.run_log.close()
    other, _ = flying_service()
    other.load_state(saved)  # what --warm-start does
    a, b = other.controller.estimates(), svc.controller.estimates()
    assert a.mass_kg == b.mass_kg and (a.inertia_kg_m2 == b.inertia_kg_m2).all()
    assert other.controller.state.t_prev_s == SAVE_EVERY_S  # the state of the 5 s update


def test_the_run_log_rotates_at_its_cap_and_keeps_the_last_stretch(tmp_path):
    """--log-max-mb: each file is rotated to NAME.1 at a quarter of the cap."""
    import csv

    from companion.daemon.runlog import RunLog
    from pymavlink import mavutil

    cap = 200_000
    svc, _ = flying_service()
    svc.run_log = RunLog(tmp_path, cap)
    fly(svc, 0.0, 10.0)  # 2500 states: several parts of each file
    svc.run_log.close()
    logs = sorted(p for p in tmp_path.iterdir() if p.name != "estimates.pkl")
    assert [p.name for p in logs] == ["controller.1.csv", "controller.csv", "flight.1.tlog",
                                      "flight.tlog"]
    assert svc.run_log.rotations >= 4
    assert sum(p.stat().st_size for p in logs) <= cap
    rows = list(csv.DictReader(open(tmp_path / "controller.csv")))  # a header of its own
    assert rows and float(rows[-1]["t_s"]) == pytest.approx(10.0 - DT)
    older = list(csv.DictReader(open(tmp_path / "controller.1.csv")))
    assert float(older[-1]["t_s"]) + DT == pytest.approx(float(rows[0]["t_s"]))  # contiguous
    tlog = mavutil.mavlink_connection(str(tmp_path / "flight.tlog"))
    assert tlog.recv_match(type="SET_ATTITUDE_TARGET") is not None  # a readable tlog


def test_no_divergence_is_declared_while_the_thrust_limit_holds_the_error_open():
    """A vehicle below its reference at full thrust (a heavy payload) is out of reach of
    its rotors, not of its estimates: the divergence timer waits; above it, it runs."""
    from companion.daemon.safety import DivergenceMonitor

    monitor = DivergenceMonitor(max_error_m=2.0, hold_s=1.0)
    assert not any(monitor.diverged(0.01 * k, 3.0, authority_limited=True) for k in range(300))
    assert any(monitor.diverged(3.0 + 0.01 * k, 3.0) for k in range(150))
    from companion.types import Command, Reference, VehicleState

    svc, _ = flying_service()
    ref = Reference.hover([0.0, 0.0, -2.0])
    full = Command(thrust_n=svc.config.thrust_curve.max_thrust_n, moment_frd_nm=np.zeros(3))
    idle = Command(thrust_n=0.0, moment_frd_nm=np.zeros(3))

    def state(down_m):
        return VehicleState(0.0, [0.0, 0.0, down_m], np.zeros(3), [1.0, 0.0, 0.0, 0.0],
                            np.zeros(3))

    step = svc.control
    assert step._authority_limited(state(0.0), ref, full)  # below, at full thrust
    assert not step._authority_limited(state(-4.0), ref, full)  # above at full: runs away
    assert step._authority_limited(state(-4.0), ref, idle)  # above, at the minimum
    assert not step._authority_limited(state(0.0), ref, idle)
