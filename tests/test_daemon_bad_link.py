"""The daemon over a link that reorders and loses (issue 14), in-process: late messages are
dropped by the vehicle's timestamps and counted, never flown; a flight whose estimates had
to be reset is not reported as completed."""

from __future__ import annotations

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


def test_late_motor_outputs_are_dropped_but_a_new_time_base_is_taken():
    svc, _ = flying_service()
    feed(svc, outputs(2_000_000, 0.6))
    feed(svc, outputs(1_990_000, 0.9))  # 10 ms late
    assert svc.outputs[0] == 0.6 and svc.counters["out_of_order"] == 1
    feed(svc, outputs(1_000, 0.5))  # two seconds back: the autopilot rebooted (or wrapped)
    assert svc.outputs[0] == 0.5 and svc.counters["out_of_order"] == 1


def test_a_rebooted_autopilot_clock_is_followed():
    svc, link = flying_service()
    fly(svc, 50.0, 50.0 + 10 * DT)
    n = len(link.setpoints())
    fly(svc, 0.0, 10 * DT)  # time_boot_ms from zero again
    assert len(link.setpoints()) == n + 10 and svc.counters["out_of_order"] == 0


def test_a_flight_whose_estimates_were_reset_is_not_completed():
    cfg = flight(failsafe={"divergence_error_m": 1.0, "divergence_s": 0.5}, duration_s=2.0)
    svc, _ = flying_service(cfg)
    t = fly(svc, 0.0, 0.6, p=(0.0, 0.0, -4.0))  # 2 m off for 0.6 s: a divergence, reset
    assert svc.counters["divergences"] == 1 and svc.phase == "fly"
    fly(svc, t, 2.2)  # back on the reference until the plan's end
    assert svc.phase != "fly" and svc.completed is False


def test_a_clean_flight_is_completed():
    svc, _ = flying_service(flight(duration_s=1.0))
    fly(svc, 0.0, 1.2)
    assert svc.phase != "fly" and svc.completed is True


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
