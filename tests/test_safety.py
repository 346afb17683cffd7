"""The safety layer's pieces on their own: tilt limiting, geofence shapes, divergence timer."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.geometry import euler_from_quat, quat_from_euler, quat_to_rotmat
from companion.daemon.safety import DivergenceMonitor, Geofence, SetpointLimits


def tilt_deg(q):
    return math.degrees(math.acos(quat_to_rotmat(q)[2, 2]))


@pytest.mark.parametrize("roll, pitch, yaw", [(60, 0, 0), (0, -70, 45), (40, 40, -120),
                                              (10, -5, 170)])
def test_tilt_is_limited_and_the_heading_kept(roll, pitch, yaw):
    limits = SetpointLimits(max_tilt_rad=math.radians(30.0))
    q = quat_from_euler(*np.radians([roll, pitch, yaw]))
    limited = limits.tilt(q)
    assert tilt_deg(limited) <= 30.0 + 1e-9
    assert np.linalg.norm(limited) == pytest.approx(1.0)
    if tilt_deg(q) <= 30.0:
        np.testing.assert_allclose(limited, q)  # within the limit: untouched
    else:
        assert tilt_deg(limited) == pytest.approx(30.0)
        # The tilt direction (where body z leans) is the same.
        lean, lean_limited = quat_to_rotmat(q)[:2, 2], quat_to_rotmat(limited)[:2, 2]
        assert float(lean @ lean_limited) / (np.linalg.norm(lean) * np.linalg.norm(lean_limited)) \
            == pytest.approx(1.0)
        heading = euler_from_quat(limited)[2]
        assert math.degrees(abs(math.remainder(heading - math.radians(yaw), 2 * math.pi))) < 25


def test_thrust_clip():
    limits = SetpointLimits(thrust_min=0.1, thrust_max=0.8)
    assert [limits.thrust(u) for u in (-1.0, 0.5, 2.0)] == [0.1, 0.5, 0.8]


def test_box_and_cylinder_geofences():
    box = Geofence("box", low=np.array([-5.0, -5.0, -10.0]), high=np.array([5.0, 5.0, 0.5]))
    assert box.breached(np.array([0.0, 0.0, -2.0])) is None
    assert "E = 5.10 m" in box.breached(np.array([0.0, 5.1, -2.0]))
    cyl = Geofence("cylinder", center=np.zeros(3), radius_m=10.0, max_altitude_m=15.0)
    assert cyl.breached(np.array([6.0, 7.0, -14.0])) is None
    assert "radius" in cyl.breached(np.array([8.0, 7.0, -2.0]))
    assert "altitude" in cyl.breached(np.array([0.0, 0.0, -15.5]))


def test_divergence_needs_the_error_for_the_whole_hold_time():
    mon = DivergenceMonitor(max_error_m=1.0, hold_s=0.5)
    assert not any(mon.diverged(t, 2.0) for t in np.arange(0.0, 0.49, 0.004))
    assert not mon.diverged(0.49, 0.5)  # back within: the timer restarts
    assert not mon.diverged(0.6, 2.0)
    assert mon.diverged(1.1, 2.0) and mon.events == 1
    assert mon.diverged(2.0, math.nan) is False  # a NaN error starts a new timer...
    assert mon.diverged(2.5, math.nan) and mon.events == 2  # ...and counts as divergence
