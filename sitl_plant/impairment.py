"""A bad radio between the vehicle and its offboard client: loss, delay, jitter (and so
reordering), repeatable from a seed.

Each direction of the offboard link has its own :class:`ImpairedPath` (its own random
stream, so that one direction's traffic does not change the other's). A datagram is dropped
with probability ``loss``; otherwise it is delivered after ``delay_s + U(0, jitter_s)`` of wall
time (the link is real: at ``--speed S`` the vehicle's time runs S times faster), so datagrams
that leave close together arrive in either order when the jitter exceeds their spacing.
"""

from __future__ import annotations

import asyncio
from dataclasses import dataclass
from typing import Callable

import numpy as np

DIRECTIONS = ("both", "to-client", "from-client")


@dataclass(frozen=True)
class LinkImpairment:
    loss: float = 0.0  # probability that a datagram is dropped
    delay_s: float = 0.0  # fixed one-way delay (wall time)
    jitter_s: float = 0.0  # extra delay, uniform in [0, jitter_s]
    direction: str = "both"
    seed: int = 0

    def __post_init__(self) -> None:
        if not 0.0 <= self.loss < 1.0:
            raise ValueError(f"--link-loss: expected a probability in [0, 1), got {self.loss}")
        if self.delay_s < 0.0 or self.jitter_s < 0.0:
            raise ValueError("--link-delay-ms and --link-jitter-ms must be >= 0")
        if self.direction not in DIRECTIONS:
            raise ValueError(f"--link-direction: expected one of {', '.join(DIRECTIONS)}")

    @property
    def active(self) -> bool:
        return self.loss > 0.0 or self.delay_s > 0.0 or self.jitter_s > 0.0

    def path(self, direction: str) -> "ImpairedPath | None":
        """The impairment of ``direction`` (``to-client`` or ``from-client``), if it has one."""
        if not self.active or self.direction not in ("both", direction):
            return None
        stream = 0 if direction == "to-client" else 1
        return ImpairedPath(self, np.random.default_rng([self.seed, stream]))


class ImpairedPath:
    def __init__(self, impairment: LinkImpairment, rng: np.random.Generator) -> None:
        self.imp = impairment
        self.rng = rng
        self.dropped = 0
        self.delivered = 0

    def carry(self, deliver: Callable[[], None]) -> None:
        """Drop, or deliver now or later (from the running event loop)."""
        imp = self.imp
        if imp.loss > 0.0 and self.rng.random() < imp.loss:
            self.dropped += 1
            return
        self.delivered += 1
        delay = imp.delay_s + (self.rng.uniform(0.0, imp.jitter_s) if imp.jitter_s > 0 else 0.0)
        if delay <= 0.0:
            deliver()
        else:
            asyncio.get_running_loop().call_later(delay, deliver)
