"""The link's delay, measured from the states' own stamps, and the state predicted over it.

A setpoint computed from a state stamped ``t`` acts on the vehicle at ``t + H``: the state's
trip down the link, the daemon's work and the setpoint's trip up. Over a radio or Wi-Fi that
is tens of milliseconds and varies from message to message, which in rate mode eats the
attitude loop's phase margin (at 0-50 ms of jitter each way the loop settled into a ±220 °/s
limit cycle, the vehicle 40 cm low). So the daemon flies the state predicted at ``t + H``
against the reference of that time.

Without a shared clock only the delay *beyond the link's least* is measurable: each state's
``received − t`` (wall clock minus vehicle clock) exceeds the smallest seen over the last
WINDOW_S by its extra delay (a sliding minimum). The uplink's is assumed to be distributed as
the downlink's, so ``H = extra delay of this state + mean extra delay``. This needs the
vehicle's clock to run at the wall clock's rate: a simulation served faster or slower than
real time, or in lockstep, breaks the offset, so prediction acts only while the vehicle's
time has advanced within RATE_TOLERANCE of the wall clock's over the window, and only when
``H`` is at least MIN_HORIZON_S (on a clean link the extra delay is scheduling noise).

The prediction is constant-rate: position by the velocity, attitude by the body rates
(``q ⊗ exp(ω H / 2)``); the velocity and the rates are kept.
"""

from __future__ import annotations

import math
from collections import deque

from companion.geometry import quat_multiply, rotvec_to_quat
from companion.types import VehicleState

WINDOW_S = 10.0  # wall time over which the least delay is taken
MIN_SPAN_S = 2.0  # of states before the clock rate, and so any prediction, is trusted
RATE_TOLERANCE = 0.05  # the vehicle's clock within 5 % of the wall clock's rate
MIN_HORIZON_S = 0.004  # one state period: below it, nothing to predict
MAX_HORIZON_S = 0.15  # never predict further (a link this slow needs another set-up)
MEAN_EXTRA_GAIN = 0.02  # per state: the running mean of the extra delay (~50 states)


class LinkLatency:
    def __init__(self) -> None:
        self._offsets: deque = deque()  # (received, received − t), increasing offsets
        self._first: tuple[float, float] | None = None  # (received, t) at the window's start
        self._samples: deque = deque()  # (received, t) for the clock rate
        self.mean_extra_s = 0.0
        self.clock_rate = math.nan  # vehicle seconds per wall second, over the window
        self.horizon_s = 0.0  # the last state's

    def on_state(self, t: float, received: float) -> float:
        """A fresh state stamped ``t`` (vehicle s) arrived at ``received`` (wall s); returns
        the horizon to predict it over (0: no prediction)."""
        offset = received - t
        offsets = self._offsets
        while offsets and offsets[-1][1] >= offset:
            offsets.pop()
        offsets.append((received, offset))
        while offsets[0][0] < received - WINDOW_S:
            offsets.popleft()
        samples = self._samples
        samples.append((received, t))
        while samples[0][0] < received - WINDOW_S:
            samples.popleft()
        span = samples[-1][0] - samples[0][0]
        self.clock_rate = ((samples[-1][1] - samples[0][1]) / span if span >= MIN_SPAN_S
                           else math.nan)
        extra = offset - offsets[0][1]
        self.mean_extra_s += MEAN_EXTRA_GAIN * (extra - self.mean_extra_s)
        horizon = extra + self.mean_extra_s
        if not abs(self.clock_rate - 1.0) <= RATE_TOLERANCE or horizon < MIN_HORIZON_S:
            horizon = 0.0
        self.horizon_s = min(horizon, MAX_HORIZON_S)
        return self.horizon_s


def predicted(state: VehicleState, horizon_s: float) -> VehicleState:
    """``state`` carried ``horizon_s`` ahead at constant velocity and body rates."""
    q = quat_multiply(state.q_ned_frd, rotvec_to_quat(state.omega_frd_rad_s * horizon_s))
    return VehicleState(state.t_s + horizon_s, state.p_ned_m + state.v_ned_m_s * horizon_s,
                        state.v_ned_m_s, q, state.omega_frd_rad_s, state.landed,
                        state.specific_force_frd_m_s2, state.motor_outputs,
                        state.motor_outputs_complete)
