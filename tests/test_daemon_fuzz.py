"""The daemon's message handling against bad input.

Property-based (hypothesis), in-process: any field values in the autopilot's messages are
handled without an exception; a message with a non-finite value or an out-of-range enum moves
nothing (no time, no position, no mode) and yields no setpoint; every setpoint sent is
finite. Any bytes into the link decode to messages or are counted as bad frames.

Over the real socket (tools/fuzz_daemon.py, shortened): a lockstep flight completes while
random and mutated frames are sent to the daemon's port, every setpoint answers a state of
the vehicle's clock, and the summary counts what was rejected. The 1,000,000-frame run is
the tool's default (its figures are in the closing note of issue 14).
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from companion.daemon.link import MavlinkLink
from companion.mavlink import codec, mavlink
from tests.sitl_server import worker_instance
from tests.test_companion_service import DT, feed, fly, flying_service, position
from tools.fuzz_daemon import FrameFuzzer, run

FUZZ_FRAMES = 20_000  # the suite's run; tools/fuzz_daemon.py defaults to 1,000,000
FUZZ_INSTANCE = worker_instance(36)

floats = st.floats(allow_nan=True, allow_infinity=True, width=32)
stamps = st.integers(0, 2**32 - 1)


def sent_setpoints_finite(link) -> bool:
    return all(math.isfinite(v) for m in link.setpoints()
               for v in (m.thrust, m.body_roll_rate, m.body_pitch_rate, m.body_yaw_rate))


def snapshot(svc):
    tm = svc.telemetry
    return (tm.p_t, tm.t_now, tm.outputs_t_us, tm.mode, tm.armed, tm.landed_state,
            None if tm.p is None else tuple(tm.p))


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(t_ms=stamps, values=st.lists(floats, min_size=7, max_size=7))
def test_any_attitude_is_handled_and_a_bad_one_moves_nothing(t_ms, values):
    svc, link = flying_service()
    t = fly(svc, 0.0, 10 * DT)
    feed(svc, position(t))
    before, n = snapshot(svc), len(link.setpoints())
    msg = mavlink.MAVLink_attitude_quaternion_message(t_ms, *values, [0.0] * 4)
    feed(svc, msg)
    q = [msg.q1, msg.q2, msg.q3, msg.q4]  # as float32 on the wire
    valid = (all(map(math.isfinite, q + [msg.rollspeed, msg.pitchspeed, msg.yawspeed]))
             and abs(math.sqrt(sum(c * c for c in q)) - 1.0) <= 1e-3)
    if not valid:
        assert snapshot(svc) == before and len(link.setpoints()) == n
        assert svc.counters["rejected_states"] == 1
    assert sent_setpoints_finite(link)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(kind=st.sampled_from(["position", "outputs"]), t_ms=stamps,
       values=st.lists(floats, min_size=6, max_size=6))
def test_any_position_or_outputs_are_handled_and_bad_ones_move_nothing(kind, t_ms, values):
    svc, link = flying_service()
    t = fly(svc, 0.0, 10 * DT)
    before = snapshot(svc)
    if kind == "position":
        msg = mavlink.MAVLink_local_position_ned_message(t_ms, *values)
        fields = [msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz]
    else:
        msg = mavlink.MAVLink_actuator_output_status_message(t_ms * 1000, 4,
                                                             values[:4] + [0.0] * 28)
        fields = list(msg.actuator[:4])
    feed(svc, msg)
    if not all(map(math.isfinite, fields)):
        assert snapshot(svc) == before
    fly(svc, t, t + 5 * DT)  # and it flies on
    assert sent_setpoints_finite(link)


@settings(max_examples=200, deadline=None)
@given(mav_type=st.integers(0, 255), autopilot=st.integers(0, 255),
       status=st.integers(0, 255), landed=st.integers(0, 255), severity=st.integers(0, 255))
def test_enums_out_of_range_are_rejected(mav_type, autopilot, status, landed, severity):
    svc, _ = flying_service()
    fly(svc, 0.0, 5 * DT)
    before = snapshot(svc)
    hb = mavlink.MAVLink_heartbeat_message(mav_type, autopilot, 0, 0, status, 3)
    feed(svc, hb)
    expected = (mavlink.MAV_TYPE_QUADROTOR, svc.telemetry.profile.autopilot_id)
    if (mav_type, autopilot) != expected or \
            status > mavlink.MAV_STATE_FLIGHT_TERMINATION:
        assert snapshot(svc) == before and svc.counters["rejected_heartbeats"] == 1
    feed(svc, mavlink.MAVLink_extended_sys_state_message(0, landed))
    assert svc.telemetry.landed_state == (landed if landed <= 4 else before[5])
    feed(svc, mavlink.MAVLink_statustext_message(severity, b"text"))


@settings(max_examples=300, deadline=None)
@given(data=st.binary(max_size=600))
def test_any_bytes_into_the_link_are_decoded_or_counted(data):
    link = MavlinkLink("udpin://127.0.0.1:1", 1, 191)
    link.receive(data, datagram=True)
    link.receive(data[: len(data) // 2], datagram=True)
    while not link.queue.empty():
        assert link.queue.get_nowait().get_type() != "BAD_DATA"


def test_valid_frames_glued_to_garbage_still_arrive():
    sender = codec(1, 1)
    good = mavlink.MAVLink_heartbeat_message(2, 12, 0, 0, 4, 3).pack(sender)
    link = MavlinkLink("udpin://127.0.0.1:1", 1, 191)
    link.receive(bytes(range(7)) + good, datagram=True)
    kinds = []
    while not link.queue.empty():
        kinds.append(link.queue.get_nowait().get_type())
    assert kinds == ["HEARTBEAT"]


def test_a_lockstep_flight_completes_under_fuzzing(tmp_path):
    result = run(FUZZ_FRAMES, FUZZ_INSTANCE, seed=3, work=tmp_path, duration_s=20.0)
    summary = result["summary"]
    assert result["daemon_exit"] == 0 and summary["completed"] is True
    assert result["fuzzed_in_flight"] and result["frames_sent"] == FUZZ_FRAMES
    assert set(result["frames_by_kind"]) == set(FrameFuzzer.KINDS)
    sp = result["setpoints"]
    assert sp["rows"] == summary["setpoints"] and sp["bad_rows"] == 0 and sp["in_order"]
    # Every kind of bad message was seen and thrown away, and counted as such.
    for key in ("bad_frames", "rejected_states", "rejected_positions", "rejected_outputs",
                "rejected_heartbeats", "rejected_messages", "foreign_messages"):
        assert summary[key] > 0, key
    estimates = np.array(summary["inertia"])
    assert np.all(np.isfinite(estimates)) and math.isfinite(summary["mass"])
