"""The motor outputs the autopilot reported, in time order, and what it held over an interval.

A report holds from its stamp (when the autopilot computed it) to the next report's, so the
outputs over an interval are the time-weighted mean of the reports in force across it. A
report is known to hold for up to HOLD_PERIODS of the stream's period (the median spacing of
the stamps, measured as they come): a longer gap means reports were lost on the link, and
the report before it stands in as a guess, the interval then *incomplete* (the estimators
leave it out, :mod:`companion.estimation.icl`). A report that arrives after a newer one
takes its place in time.
"""

from __future__ import annotations

import bisect
import math

import numpy as np

HISTORY = 160  # reports kept (0.64 s at 250 Hz: past learning.MAX_SETTLE_S)
HOLD_PERIODS = 1.5  # a report known to hold this many stream periods (stamps jitter)


class OutputHistory:
    def __init__(self) -> None:
        self._times: list[float] = []
        self._values: list[np.ndarray] = []
        self.period_s = math.inf  # the stream's period, once measured
        self._added = 0

    def clear(self) -> None:
        """A new time base (an autopilot that rebooted): the old reports are void."""
        self._times.clear()
        self._values.clear()

    def add(self, t: float, outputs: np.ndarray) -> None:
        """The report stamped ``t`` (s), in any order; a duplicate is ignored."""
        times, values = self._times, self._values
        if times and t <= times[-1]:
            i = bisect.bisect_left(times, t)
            if times[i] != t:
                times.insert(i, t)
                values.insert(i, outputs)
            return
        times.append(t)
        values.append(outputs)
        if len(times) > HISTORY:
            del times[0], values[0]
        self._added += 1
        # Every 8th report: a median of 160 spacings on every one was 7 % of the daemon's
        # time in a lockstep flight.
        if len(times) >= 3 and self._added % 8 == 0:
            self.period_s = float(np.median(np.diff(times)))

    def over(self, t_prev: float, t: float) -> tuple[np.ndarray | None, bool]:
        """The mean outputs over [t_prev, t] and whether reports covered all of it (the
        interval's start takes the report in force then); None when none is known."""
        times, values = self._times, self._values
        end = bisect.bisect_right(times, t + 1e-9)  # reports stamped up to t
        if end == 0:
            return None, False
        reach = HOLD_PERIODS * self.period_s + 1e-9
        if not math.isfinite(t_prev) or t <= t_prev:
            return values[end - 1], t - times[end - 1] <= reach
        start = bisect.bisect_right(times, t_prev + 1e-9) - 1  # in force at t_prev
        complete = start >= 0
        start = max(start, 0)
        total = np.zeros_like(values[start])
        for i in range(start, end):
            a = max(times[i], t_prev)
            b = t if i == end - 1 else min(times[i + 1], t)
            complete = complete and b - times[i] <= reach
            total += values[i] * (b - a)
        covered = t - max(times[start], t_prev)
        return (total / covered if covered > 0.0 else values[end - 1]), complete
