"""MAVSDK (the pip native binding, unmodified) flies the served vehicle over loopback UDP."""

from __future__ import annotations

import math
import time

import pytest

from mavsdk import ComponentType, Configuration, Mavsdk
from mavsdk.plugins.action import Action
from mavsdk.plugins.offboard import AttitudeRate, Offboard, PositionNedYaw
from mavsdk.plugins.telemetry import FlightMode, LandedState, Telemetry

from tests.sitl_server import sitl, worker_instance
from tests.test_firmware import RATE_TRACKING_TOL, YAW_OVERSHOOT_MAX

INSTANCE = worker_instance(3)
SPEED = 2.0  # simulated seconds per wall second; MAVSDK's 20 Hz setpoints stay above 2 Hz
TAKEOFF_TOL_M = 0.15  # PX4's own take-off accepts 10-20 cm
POSITION_TOL_M = 0.1
YAW_RATE_DEG_S = 45.0
# Every wait is on the state it needs, bounded only against a hung vehicle: on a loaded
# 2-core machine MAVSDK's first EXTENDED_SYS_STATE (2 Hz) came after its health was
# complete, and the simulated vehicle runs slower than SPEED; how fast is benchmarks' work.
STEP_TIMEOUT_S = 60.0
SETTLED_S = 1.0  # wall seconds within HEADING_TOL_DEG before the heading step is over
HEADING_TOL_DEG = 1.0


def wait_for(predicate, timeout_s=STEP_TIMEOUT_S, period_s=0.05):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(period_s)
    return False


def test_mavsdk_arms_takes_off_flies_offboard_and_lands():
    with sitl(INSTANCE, SPEED):
        drone = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        drone.add_any_connection(f"udpin://0.0.0.0:{14540 + INSTANCE}")
        system = drone.first_autopilot(15.0)
        assert system is not None and system.get_system_id() == 1 + INSTANCE
        tel, act, off = Telemetry(system), Action(system), Offboard(system)
        try:
            def healthy():
                h = tel.health()
                return (h.is_home_position_ok and h.is_local_position_ok
                        and h.is_global_position_ok and h.is_armable)

            assert wait_for(healthy)
            assert wait_for(lambda: tel.landed_state() == LandedState.ON_GROUND)
            assert not tel.armed()
            assert wait_for(lambda: tel.flight_mode() == FlightMode.HOLD)
            q = tel.attitude_quaternion()
            assert abs(q.w - 1.0) < 1e-3

            act.arm()
            assert wait_for(tel.armed)
            act.takeoff()
            assert wait_for(lambda: tel.flight_mode() == FlightMode.TAKEOFF)
            assert wait_for(lambda: tel.flight_mode() == FlightMode.HOLD)
            assert wait_for(lambda: abs(-tel.position_velocity_ned().position.down_m - 2.5)
                            < TAKEOFF_TOL_M)
            assert wait_for(lambda: tel.landed_state() == LandedState.IN_AIR)

            # Body rates: +45 deg/s yaw turns clockwise seen from above, held within
            # RATE_TRACKING_TOL from 1 s on (PX4's rate loop); thrust above hover climbs.
            off.set_attitude_rate(AttitudeRate(0.0, 0.0, YAW_RATE_DEG_S, 0.6))
            off.start()
            assert wait_for(lambda: tel.flight_mode() == FlightMode.OFFBOARD)
            yaw0 = tel.attitude_euler().yaw_deg
            down0 = tel.position_velocity_ned().position.down_m

            def turned_deg():  # clockwise from above positive
                return (tel.attitude_euler().yaw_deg - yaw0 + 540.0) % 360.0 - 180.0

            assert wait_for(lambda: turned_deg() > 0.5 * YAW_RATE_DEG_S)  # half a second's
            assert wait_for(lambda: tel.position_velocity_ned().position.down_m < down0 - 0.1)  # climbing
            rates = []
            for _ in range(10):  # over the next simulated second
                rates.append(math.degrees(tel.attitude_angular_velocity_body().yaw_rad_s))
                time.sleep(0.1 / SPEED)
            print(f"yaw rate from 1 s on: {min(rates):.2f} to {max(rates):.2f} deg/s")
            assert max(abs(r - YAW_RATE_DEG_S) for r in rates) <= RATE_TRACKING_TOL * YAW_RATE_DEG_S

            target = PositionNedYaw(2.0, 1.0, -3.0, 0.0)
            off.set_position_ned(target)

            def at_target():
                p = tel.position_velocity_ned().position
                return math.dist((p.north_m, p.east_m, p.down_m), (2.0, 1.0, -3.0)) < POSITION_TOL_M

            assert wait_for(at_target)
            # A 90 deg heading change at the position: turned at MPC_YAWRAUTO_MAX (45 deg/s)
            # and stopped at 90 without overshooting more than YAW_OVERSHOOT_MAX.
            # The heading, turned by the yaw-rate phase, comes back to 0 at MPC_YAWRAUTO_MAX
            # on its own clock: waited for, not assumed done when the position is reached
            # (on a loaded machine it was still 5 degrees off then).
            assert wait_for(lambda: abs(tel.attitude_euler().yaw_deg) < HEADING_TOL_DEG)
            off.set_position_ned(PositionNedYaw(2.0, 1.0, -3.0, 90.0))
            headings = []  # until within HEADING_TOL_DEG of 90 for SETTLED_S: an overshoot
            settled_since = None  # past the band leaves it and restarts the clock
            deadline = time.monotonic() + STEP_TIMEOUT_S
            while time.monotonic() < deadline:
                headings.append(tel.attitude_euler().yaw_deg)
                now = time.monotonic()
                if abs(headings[-1] - 90.0) >= HEADING_TOL_DEG:
                    settled_since = None
                elif settled_since is None:
                    settled_since = now
                elif now - settled_since >= SETTLED_S:
                    break
                time.sleep(0.02)
            print(f"heading step: peak {max(headings):.2f} deg, final {headings[-1]:.2f}")
            assert max(headings) <= 90.0 * (1 + YAW_OVERSHOOT_MAX)
            assert headings[-1] == pytest.approx(90.0, abs=HEADING_TOL_DEG)
            off.stop()
            assert wait_for(lambda: tel.flight_mode() == FlightMode.HOLD)
            act.land()
            assert wait_for(lambda: not tel.armed())
            assert wait_for(lambda: tel.landed_state() == LandedState.ON_GROUND)
            assert abs(tel.position_velocity_ned().position.down_m) < 0.01
        finally:
            drone.destroy()
