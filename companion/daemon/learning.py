"""The estimation timeline: every state learnt from in the vehicle's time order, once the link
has delivered what belongs to it.

Control and estimation want different things from a link that delays and reorders. A
setpoint must answer the freshest state (an older one is a past the vehicle has left), so
the control step flies only states newer than the last flown. The estimators integrate the
dynamics over the vehicle's own time, and want every state, in order, with the motor outputs
of each interval complete: a state that arrived late is still a good sample, and the motor
outputs of the newest interval are often still on the way when its state arrives.

So states are also queued here, in time order, and handed to the estimators (a second,
delayed pass of the controller, :class:`~companion.daemon.control_step.ControlStep`) once
they are ``settle_s`` older than the newest state: the link's measured lateness, the largest
by which a message arrived behind the newest state over the last LATENESS_MEMORY_S, capped
at MAX_SETTLE_S. On a link that never reorders ``settle_s`` is zero and each state is learnt
from as it is flown, in one pass.
"""

from __future__ import annotations

import bisect
import math
from collections import deque

LATENESS_MEMORY_S = 5.0  # vehicle time over which the link's worst lateness is remembered
MAX_SETTLE_S = 0.2  # never wait longer than this to learn (the telemetry history covers it)
SETTLE_MARGIN_S = 0.002  # beyond the worst lateness seen (stamps are whole milliseconds)


class LearningTimeline:
    def __init__(self) -> None:
        self.active = False  # states are queued only while the controller flies
        self._times: list[float] = []
        self._samples: list = []
        self.t_learnt = -math.inf  # the newest state handed to the estimators
        self._late: deque = deque()  # (vehicle time, lateness s): a sliding maximum
        self.settle_s = 0.0

    def start(self) -> None:
        """Learning (re)starts: nothing queued, nothing learnt yet."""
        self.active = True
        self._times.clear()
        self._samples.clear()
        self.t_learnt = -math.inf

    def stop(self) -> None:
        self.active = False
        self._times.clear()
        self._samples.clear()

    def add(self, t: float, sample) -> None:
        """Queue the state sampled at ``t`` (any order); too late to learn from: ignored."""
        if not self.active or t <= self.t_learnt:
            return
        i = bisect.bisect_left(self._times, t)
        if i < len(self._times) and self._times[i] == t:
            return  # a duplicate
        self._times.insert(i, t)
        self._samples.insert(i, sample)

    def note_late(self, lateness_s: float, t_now: float) -> None:
        """A message arrived ``lateness_s`` behind the newest state (at vehicle time
        ``t_now``)."""
        late = self._late
        while late and late[-1][1] <= lateness_s:
            late.pop()
        late.append((t_now, lateness_s))
        self._refresh(t_now)

    def _refresh(self, t_now: float) -> None:
        late = self._late
        while late and late[0][0] < t_now - LATENESS_MEMORY_S:
            late.popleft()
        self.settle_s = min(late[0][1] + SETTLE_MARGIN_S, MAX_SETTLE_S) if late else 0.0

    def settled(self, t_newest: float) -> list[tuple[float, float, object]]:
        """``(t, t_previous, sample)`` of every queued state now settled, oldest first:
        ``t_previous`` is the state learnt before it (the interval to integrate)."""
        self._refresh(t_newest)
        limit = t_newest - self.settle_s + 1e-9
        n = bisect.bisect_right(self._times, limit)
        out = []
        for t, sample in zip(self._times[:n], self._samples[:n]):
            out.append((t, self.t_learnt, sample))
            self.t_learnt = t
        del self._times[:n], self._samples[:n]
        return out
