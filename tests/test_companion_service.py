"""The companion service's decisions, in-process: what it sends for given telemetry."""

from __future__ import annotations

import math

import numpy as np

from companion.airframes import load_airframe
from companion.config import Section
from companion.control import build_controller
from companion.mavlink import mavlink
from companion.service import STALE_GRACE_S, CompanionService, FlightPlan
from companion.trajectory import Hover, YawMotion


class FakeLink:
    def __init__(self):
        self.sent = []
        self.recorder = None

    def send(self, message):
        self.sent.append(message)

    def setpoints(self):
        return [m for m in self.sent if m.get_type() == "SET_ACTUATOR_CONTROL_TARGET"]

    def commands(self, cmd):
        return [m for m in self.sent if m.get_type() == "COMMAND_LONG" and m.command == cmd]


def service():
    belief = load_airframe("seed000-quad")
    controller = build_controller("icl", belief, Section({}, "test"))
    plan = FlightPlan(Hover([0.0, 0.0, -2.0], YawMotion()), 60.0)
    link = FakeLink()
    svc = CompanionService(link, controller, belief, plan)
    # As if connected to vehicle 1 and OFFBOARD had just been entered.
    svc.target, svc.tel.mode, svc.tel.armed, svc.tel.landed_state = 1, (6, 0), True, 2
    svc.phase, svc.t_fly = "fly", 0.0
    return svc, link


def position(t, z=-2.0):
    return mavlink.MAVLink_local_position_ned_message(int(t * 1000), 0.0, 0.0, z, 0.0, 0.0, 0.0)


def attitude(t, q=(1.0, 0.0, 0.0, 0.0)):
    return mavlink.MAVLink_attitude_quaternion_message(int(t * 1000), *q, 0.0, 0.0, 0.0,
                                                       [0.0] * 4)


def test_every_fresh_state_is_answered():
    svc, link = service()
    for k in range(10):
        t = 0.004 * k
        svc._handle(position(t))
        svc._handle(attitude(t))
    assert len(link.setpoints()) == 10


def test_no_setpoint_from_nan_or_stale_state_and_hold_after_the_grace_time():
    svc, link = service()
    svc._handle(position(0.0))
    svc._handle(attitude(0.0, (math.nan, 0.0, 0.0, 0.0)))
    assert svc.tel.rejected == 1 and not link.setpoints()
    svc._handle(attitude(0.004))
    assert len(link.setpoints()) == 1
    t = 0.004
    while t < 0.1 + STALE_GRACE_S + 0.1:  # attitude keeps coming, position stopped at t = 0
        t += 0.004
        svc._handle(attitude(t))
    assert len(link.setpoints()) == 1 + int(round((0.1 - 0.004) / 0.004))
    holds = [m for m in link.commands(176) if m.param2 == 4 and m.param3 == 3]
    assert holds and svc.phase == "done"
    assert svc.tel.stale > 100
    assert np.isfinite([c for m in link.setpoints() for c in m.controls]).all()
