"""The companion service's decisions, in-process: what it sends for given telemetry.

A fake link records what the service sends; the telemetry is built message by message, so
every vehicle time is exact and each safety rule is checked against its threshold.
"""

from __future__ import annotations

import asyncio
import dataclasses
import logging
import math

import numpy as np
import pytest

from companion.compiled import kernel_signatures
from companion.daemon.autopilots import ArduPilot, Px4
from companion.daemon.flight_config import flight_config_from_mapping
from companion.daemon.phases import Phase
from companion.mavlink import codec, encode, mavlink
from companion.daemon.service import CompanionService
from companion.types import VehicleState

DT = 0.004  # 250 Hz telemetry
HOLD_PX4 = (4, 3)


class FakeLink:
    def __init__(self):
        self.sent = []
        self.recorder = None
        self.dropped = 0
        self.mav = codec(1, 191)
        self.queue = asyncio.Queue()  # what arrived and waits to be handled

    def send(self, message):
        self.sent.append(message)
        if self.recorder is not None:  # as MavlinkLink does: into the run's tlog
            self.recorder.frame(encode(self.mav, message))

    def of(self, kind):
        return [m for m in self.sent if m.get_type() == kind]

    def setpoints(self):
        return self.of("SET_ATTITUDE_TARGET") + self.of("SET_ACTUATOR_CONTROL_TARGET")

    def mode_commands(self):
        return [m for m in self.of("COMMAND_LONG") if m.command == mavlink.MAV_CMD_DO_SET_MODE]


def flight(**overrides):
    data = {"airframe": "seed000-quad", "controller": {"type": "icl"},
            "trajectory": {"type": "hover", "position": [0.0, 0.0, -2.0]}, "duration_s": 60.0}
    data.update(overrides)
    return flight_config_from_mapping(data, "test")


def flying_service(config=None, profile=None):
    """A service as if connected to vehicle 1 and external control had just been entered."""
    link = FakeLink()
    svc = CompanionService(link, config or flight(), "px4")
    tm = svc.telemetry  # what the autopilot's HEARTBEATs would have told it
    tm.profile = profile or Px4()
    tm.target, tm.mode, tm.armed, tm.landed_state = 1, "external", True, 2
    tm.vehicle_type = mavlink.MAV_TYPE_QUADROTOR
    tm.autopilot_field = tm.profile.autopilot_id
    svc.phases.go(Phase.FLY, 0.0)  # the flight's start, t_fly 0
    svc.control.start()  # as entering the flight does
    return svc, link


def position(t, p=(0.0, 0.0, -2.0)):
    return mavlink.MAVLink_local_position_ned_message(int(round(t * 1000)), *p, 0.0, 0.0, 0.0)


def attitude(t, q=(1.0, 0.0, 0.0, 0.0)):
    return mavlink.MAVLink_attitude_quaternion_message(int(round(t * 1000)), *q, 0.0, 0.0, 0.0,
                                                       [0.0] * 4)


def feed(svc, msg):
    """As if it came from the autopilot (system 1, component 1)."""
    msg._header = mavlink.MAVLink_header(msg.id, srcSystem=1, srcComponent=1)
    svc._handle(msg)


def fly(svc, t0, t1, p=(0.0, 0.0, -2.0), with_position=True):
    t = t0
    while t < t1 - 1e-9:
        if with_position:
            feed(svc, position(t, p))
        feed(svc, attitude(t))
        t += DT
    return t


def test_every_fresh_state_is_answered_with_a_rate_setpoint():
    svc, link = flying_service()
    fly(svc, 0.0, 10 * DT)
    sp = link.of("SET_ATTITUDE_TARGET")
    assert len(sp) == 10
    assert all(m.type_mask == mavlink.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE for m in sp)
    hover = svc.belief.mass_kg * 9.80665 / svc.config.thrust_curve.max_thrust_n
    assert sp[-1].thrust == pytest.approx(hover, rel=0.05)  # at rest on the reference: hover


def test_torque_mode_sends_actuator_controls():
    svc, link = flying_service(flight(mode="torque"))
    fly(svc, 0.0, 10 * DT)
    assert len(link.of("SET_ACTUATOR_CONTROL_TARGET")) == 10 and not link.of("SET_ATTITUDE_TARGET")


def test_nan_attitude_is_rejected_counted_and_logged(caplog):
    svc, link = flying_service()
    feed(svc, position(0.0))
    with caplog.at_level(logging.WARNING, logger="companion.daemon.service"):
        feed(svc, attitude(0.0, (math.nan, 0.0, 0.0, 0.0)))
    assert svc.counters["rejected_states"] == 1 and not link.setpoints()
    assert any("state rejected" in r.message for r in caplog.records)
    feed(svc, attitude(DT))
    assert len(link.setpoints()) == 1


def test_no_setpoint_from_state_older_than_100_ms_then_hold_after_the_grace_time():
    svc, link = flying_service()
    stale_s, grace_s = svc.config.failsafe.stale_s, svc.config.failsafe.grace_s
    t = fly(svc, 0.0, 1.0)  # a second of normal flight
    last_position_t = t - DT
    n_before = len(link.setpoints())
    sent_at = []
    while t < last_position_t + stale_s + grace_s + 0.1:  # attitude keeps coming, position not
        n = len(link.setpoints())
        feed(svc, attitude(t))
        if len(link.setpoints()) > n:
            sent_at.append(t)
        t += DT
    assert max(sent_at) - last_position_t <= stale_s + 1e-9  # none from older than 100 ms
    assert len(sent_at) == int(round(stale_s / DT))
    holds = [m for m in link.mode_commands() if (m.param2, m.param3) == HOLD_PX4]
    assert holds and svc.phases.phase in ("holding", "done")
    assert n_before == int(round(1.0 / DT))


def test_setpoints_respect_thrust_and_rate_limits_under_a_large_error():
    cfg = flight(limits={"thrust_max": 0.6, "max_rate_deg_s": 90.0, "max_tilt_deg": 30.0})
    svc, link = flying_service(cfg)
    fly(svc, 0.0, 0.5, p=(3.0, -3.0, 1.0))  # 3 m off and below: wants full thrust and tilt
    sp = link.of("SET_ATTITUDE_TARGET")
    rates = np.array([[m.body_roll_rate, m.body_pitch_rate, m.body_yaw_rate] for m in sp])
    thrust = np.array([m.thrust for m in sp])
    assert np.all(np.abs(rates) <= math.radians(90.0) + 1e-6)
    assert np.all((thrust >= 0.05) & (thrust <= 0.6 + 1e-12)) and thrust.max() == pytest.approx(0.6)
    assert np.abs(rates).max() == pytest.approx(math.radians(90.0))  # the limit acted


def test_geofence_breach_commands_hold_and_says_why():
    cfg = flight(geofence={"type": "box", "low": [-5, -5, -10], "high": [5, 5, 0.5]})
    svc, link = flying_service(cfg)
    t = fly(svc, 0.0, 0.1)
    n = len(link.setpoints())
    fly(svc, t, t + 0.1, p=(6.0, 0.0, -2.0))
    assert len(link.setpoints()) == n  # no setpoint once outside
    assert [m for m in link.mode_commands() if (m.param2, m.param3) == HOLD_PX4]
    assert any(b"geofence" in m.text.encode() if isinstance(m.text, str) else b"geofence" in m.text
               for m in link.of("STATUSTEXT"))


def test_divergence_resets_to_the_belief_then_hands_back():
    cfg = flight(failsafe={"divergence_error_m": 1.0, "divergence_s": 0.5})
    svc, link = flying_service(cfg)
    # 2 m off to the north for 0.6 s: the first divergence. (Held 2 m above the reference,
    # the force observer drives the thrust to its minimum, and an error the thrust's limit
    # cannot close is the rotors' reach, not the estimates': DivergenceMonitor waits.)
    t = fly(svc, 0.0, 0.6, p=(2.0, 0.0, -2.0))
    assert svc.counters["divergences"] == 1 and svc.phases.phase == "fly"
    assert svc.controller.estimates().mass_kg == pytest.approx(svc.belief.mass_kg, rel=0.01)
    fly(svc, t, t + 0.6, p=(2.0, 0.0, -2.0))
    assert svc.counters["divergences"] == 2 and svc.phases.phase in ("holding", "done")
    assert [m for m in link.mode_commands() if (m.param2, m.param3) == HOLD_PX4]
    texts = [m.text for m in link.of("STATUSTEXT")]
    assert any("reset to belief" in x for x in texts) and any("twice" in x for x in texts)


def test_a_vehicle_held_above_its_reference_at_minimum_thrust_is_not_reset():
    """2 m above the reference and not descending: the force observer takes the thrust to
    its minimum, and a height error the thrust's limit cannot close is not the estimates'
    (DivergenceMonitor's authority rule): no reset, however long it lasts."""
    cfg = flight(failsafe={"divergence_error_m": 1.0, "divergence_s": 0.5})
    svc, link = flying_service(cfg)
    fly(svc, 0.0, 1.5, p=(0.0, 0.0, -4.0))
    assert svc.counters["divergences"] == 0 and svc.phases.phase == "fly"
    assert link.setpoints()[-1].thrust == pytest.approx(svc.config.limits.thrust_min)


def test_never_retakes_control_after_the_autopilot_leaves_offboard():
    svc, link = flying_service()
    t = fly(svc, 0.0, 0.1)
    svc.telemetry.mode = "hold"  # the autopilot's failsafe or a pilot took over
    t = fly(svc, t, t + 0.1)
    n = len(link.setpoints())
    svc.telemetry.mode = "external"
    fly(svc, t, t + 1.0)
    assert svc.phases.phase == "done" and len(link.setpoints()) == n


def test_a_vehicle_disarmed_in_external_control_is_not_flown_on(caplog):
    """PX4's land detector (a vehicle that sank to the ground in OFFBOARD) or a pilot's kill
    switch disarms it and leaves the mode as it was: no setpoint after that, none when it
    is armed again, and the flight is not complete."""
    svc, link = flying_service()
    t = fly(svc, 0.0, 0.1)
    n = len(link.setpoints())
    svc.telemetry.armed = False
    with caplog.at_level(logging.WARNING):
        t = fly(svc, t, t + 0.1)
    assert svc.phases.phase == "done" and len(link.setpoints()) == n
    assert "vehicle disarmed" in caplog.text
    svc.telemetry.armed = True
    fly(svc, t, t + 1.0)
    assert len(link.setpoints()) == n and not svc.phases.completed


def test_the_warm_up_compiles_the_tilt_limited_rate_setpoint():
    """A first manoeuvre beyond the tilt limit builds the limited setpoint anew (other
    argument types): compiled in flight, it stalled a cold-cache daemon for seconds, its
    lockstep vehicle ran free and sank. After the warm-up it compiles nothing."""
    svc, _link = flying_service(flight(mode="rate"))
    svc.warm_up()
    warm = kernel_signatures()
    state = VehicleState(1.0, np.array([0.0, 0.0, -2.0]), np.zeros(3), [1.0, 0.0, 0.0, 0.0],
                         [0.0, 0.0, 0.0], motor_outputs=np.full(4, 0.5))  # as _paired builds it
    cmd = svc.controller.update(1.0, state, svc.phases.plan.trajectory.reference(1.0))
    half = 0.5 * (svc.config.limits.max_tilt_rad + 0.3)
    tilted = dataclasses.replace(cmd, q_sp_ned_frd=np.array([math.cos(half), math.sin(half),
                                                             0.0, 0.0]))
    svc.control.body_rates(state, tilted)
    assert kernel_signatures() - warm == frozenset()


def test_link_loss_and_return_do_not_resume_control():
    svc, link = flying_service()
    svc.phases.one_shot = False
    fly(svc, 0.0, 0.1)
    svc._link_lost()
    assert svc.phases.phase == "lost" and svc.phases.goal is None
    hb = mavlink.MAVLink_heartbeat_message(2, 12, 129, (6 << 16), 4, 3)
    feed(svc, hb)
    assert svc.phases.phase == "idle"
    n = len(link.setpoints())
    fly(svc, 0.2, 1.0)
    assert len(link.setpoints()) == n and svc.phases.phase == "idle"  # nothing until a new start


def test_ardupilot_without_the_thrust_bit_is_refused_with_the_reason():
    link = FakeLink()
    svc = CompanionService(link, flight(), "ardupilot")
    feed(svc, mavlink.MAVLink_heartbeat_message(2, 3, 81, 0, 3, 3))
    assert svc.phases.phase == "idle" and isinstance(svc.telemetry.profile, ArduPilot)
    t = 0.0
    while t < 0.2:
        feed(svc, position(t, (0.0, 0.0, 0.0)))
        feed(svc, attitude(t))
        if t > 0.05 and not svc.telemetry.params:
            for name, value in (("GUID_OPTIONS", 0.0), ("GUID_TIMEOUT", 3.0)):
                feed(svc, mavlink.MAVLink_param_value_message(name.encode(), value, 9, 2, 0))
        t += DT
    checked = [m.param_id for m in link.of("PARAM_REQUEST_READ")
               if m.param_id in ("GUID_OPTIONS", "GUID_TIMEOUT")]  # (and the battery's)
    assert checked[:2] == ["GUID_OPTIONS", "GUID_TIMEOUT"]
    assert svc.phases.phase == "done" and "GUID_OPTIONS = 0" in svc.phases.refusal
    assert "bit 3" in svc.phases.refusal and "set GUID_OPTIONS to 8" in svc.phases.refusal
    assert not link.setpoints()
    assert not [m for m in link.of("COMMAND_LONG")
                if m.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM]  # never armed


def test_estimates_are_saved_and_warm_started(tmp_path):
    svc, _ = flying_service()
    fly(svc, 0.0, 1.0)
    learnt = svc.controller.estimates()
    svc.controller.reset(mass_kg=1.3)  # as after a flight that learnt a heavier vehicle
    svc.save_state(tmp_path / "estimates.pkl")
    fresh, _ = flying_service()
    assert fresh.controller.estimates().mass_kg == pytest.approx(svc.belief.mass_kg)
    fresh.load_state(tmp_path / "estimates.pkl")
    assert fresh.controller.estimates().mass_kg == pytest.approx(1.3)
    assert learnt.inertia_kg_m2 is not None


def test_a_bad_warm_start_file_is_a_one_line_error(tmp_path):
    from companion.config import ConfigError

    svc, _ = flying_service()
    (tmp_path / "junk.pkl").write_bytes(b"not a pickle")
    with pytest.raises(ConfigError, match="cannot load"):
        svc.load_state(tmp_path / "junk.pkl")
    other, _ = flying_service(flight(controller={"type": "geometric"}))
    other.save_state(tmp_path / "geometric.pkl")
    with pytest.raises(ConfigError, match="saved by a geometric controller"):
        svc.load_state(tmp_path / "geometric.pkl")


def test_auto_picks_the_profile_from_the_heartbeat():
    for autopilot, cls in ((12, Px4), (3, ArduPilot)):
        svc = CompanionService(FakeLink(), flight(), "auto")
        feed(svc, mavlink.MAVLink_heartbeat_message(2, autopilot, 81, 0, 3, 3))
        assert isinstance(svc.telemetry.profile, cls) and svc.phases.phase == "idle"

    svc = CompanionService(FakeLink(), flight(), "auto")
    feed(svc, mavlink.MAVLink_heartbeat_message(2, 8, 0, 0, 3, 3))  # MAV_AUTOPILOT_INVALID
    # It waits for a real autopilot.
    assert svc.telemetry.profile is None and svc.phases.phase == "connect"


def test_the_companion_takes_the_vehicle_system_id():
    svc = CompanionService(FakeLink(), flight(), "auto")
    hb = mavlink.MAVLink_heartbeat_message(2, 12, 81, 0, 3, 3)
    hb._header = mavlink.MAVLink_header(hb.id, srcSystem=7, srcComponent=1)
    svc._handle(hb)
    assert svc.telemetry.target == 7 and svc.link.mav.srcSystem == 7  # component 191 of vehicle 7


def test_requested_streams_that_do_not_arrive_are_reported(caplog):
    svc, link = flying_service()
    svc.telemetry.seen = {"HEARTBEAT"}
    with caplog.at_level(logging.WARNING, logger="companion.daemon.service"):
        fly(svc, 0.0, 3.5)
    missing = [r.message for r in caplog.records if "not arriving" in r.message]
    assert len(missing) == 1 and "EXTENDED_SYS_STATE" in missing[0]
    assert "ACTUATOR_OUTPUT_STATUS" in missing[0] and "LOCAL_POSITION_NED" not in missing[0]


def test_trajectory_file_and_duration_override_the_config(tmp_path):
    from companion.daemon.flight_config import load_flight_config

    (tmp_path / "flight.toml").write_text('airframe = "seed000-quad"\n')
    (tmp_path / "circle.yaml").write_text("type: circle\ncenter: [0, 0, -3]\nradius: 1\n"
                                          "period_s: 6\n")
    cfg = load_flight_config(tmp_path / "flight.toml", tmp_path / "circle.yaml", 12.0)
    assert cfg.plan.trajectory.kind == "circle" and cfg.plan.duration_s == 12.0
    assert load_flight_config(tmp_path / "flight.toml").plan is None  # nothing to fly yet


def test_motor_outputs_are_normalised_with_the_configured_range():
    svc, _ = flying_service(flight(motor_output_range=[1000, 2000]))
    feed(svc, mavlink.MAVLink_actuator_output_status_message(0, 4, [1500.0, 1000.0, 2000.0,
                                                                     1250.0] + [0.0] * 28))
    np.testing.assert_allclose(svc.telemetry.outputs, [0.5, 0.0, 1.0, 0.25])
    ardupilot, _ = flying_service(profile=ArduPilot())
    feed(ardupilot, mavlink.MAVLink_servo_output_raw_message(0, 0, 1500, 1600, 1700, 1800,
                                                             0, 0, 0, 0))
    np.testing.assert_allclose(ardupilot.telemetry.outputs, [0.5, 0.6, 0.7, 0.8])  # PWM by default


def test_nan_motor_outputs_are_dropped_not_flown_on():
    svc, link = flying_service()
    bad = mavlink.MAVLink_actuator_output_status_message(0, 4, [0.5, math.nan, 0.5, 0.5]
                                                         + [0.0] * 28)
    feed(svc, bad)
    assert svc.telemetry.outputs is None and svc.counters["rejected_outputs"] == 1
    fly(svc, 0.0, 10 * DT)
    assert len(link.setpoints()) == 10  # control goes on without them


def _commands(link, command):
    return [m for m in link.of("COMMAND_LONG") if m.command == command]


def test_a_link_gap_before_arming_delays_the_flight_and_checks_again():
    """The vehicle heartbeats, then goes silent (a cold first run compiling): the flight asked
    for still stands, and when the vehicle is back the service asks for its streams again and
    goes on to arm it."""
    link = FakeLink()
    svc = CompanionService(link, flight(), "px4")
    disarmed = mavlink.MAVLink_heartbeat_message(2, 12, 81, 0, 3, 3)
    feed(svc, disarmed)
    assert svc.phases.phase == "idle" and svc.phases.goal == "fly"
    requests = len(_commands(link, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL))
    svc._link_lost()
    assert svc.phases.phase == "lost" and svc.phases.goal == "fly"
    feed(svc, disarmed)
    assert svc.phases.phase == "idle"
    assert len(_commands(link, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL)) == 2 * requests
    fly(svc, 0.0, 0.1, p=(0.0, 0.0, 0.0))
    assert svc.phases.phase == "arming" and _commands(link, mavlink.MAV_CMD_COMPONENT_ARM_DISARM)


def test_a_link_gap_after_arming_ends_the_flight_without_resuming():
    link = FakeLink()
    svc = CompanionService(link, flight(), "px4")
    feed(svc, mavlink.MAVLink_heartbeat_message(2, 12, 81, 0, 3, 3))
    fly(svc, 0.0, 0.1, p=(0.0, 0.0, 0.0))
    armed = mavlink.MAVLink_heartbeat_message(2, 12, 81 | 128, 0, 4, 3)
    feed(svc, armed)
    fly(svc, 0.1, 0.2, p=(0.0, 0.0, 0.0))
    assert svc.phases.phase == "takeoff"
    svc._link_lost()
    assert svc.phases.phase == "lost" and svc.phases.goal is None
    feed(svc, armed)
    sent = len(link.sent)
    fly(svc, 0.2, 2.0, p=(0.0, 0.0, 0.0))
    assert svc.phases.phase == "done"  # one-shot: the flight is over, nothing resumed
    assert not [m for m in link.sent[sent:] if m.get_type() in
                ("COMMAND_LONG", "SET_ATTITUDE_TARGET", "SET_ACTUATOR_CONTROL_TARGET")]


def test_attitude_mode_sends_the_attitude_setpoint_and_thrust():
    """The autopilot's own attitude loop closes the fast loop (a link with a long delay)."""
    svc, link = flying_service(flight(mode="attitude"))
    fly(svc, 0.0, 10 * DT)
    sp = link.of("SET_ATTITUDE_TARGET")
    assert len(sp) == 10
    ignored = (mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
               | mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE)
    assert all(m.type_mask == ignored for m in sp)  # PX4: the yaw rate as feed-forward
    assert np.allclose(sp[-1].q, [1.0, 0.0, 0.0, 0.0], atol=0.02)  # level, on the reference
    hover = svc.belief.mass_kg * 9.80665 / svc.config.thrust_curve.max_thrust_n
    assert sp[-1].thrust == pytest.approx(hover, rel=0.05)
