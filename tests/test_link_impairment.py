"""The plant's link impairment (sitl_plant/impairment.py): loss at its rate, repeatable from
its seed, delays within [delay, delay + jitter], reordering when the jitter exceeds the
spacing; and through a real served vehicle, fewer messages reach the client."""

from __future__ import annotations

import asyncio
import time

import numpy as np
import pytest

from sitl_plant.impairment import LinkImpairment
from tests.sitl_server import OFFBOARD_PEER, pymavlink_link, sitl, worker_instance

N = 20_000
ARRIVAL_TIMEOUT_S = 10.0  # far beyond any delay and jitter here (at most 40 ms)
LOSS_SIGMAS = 5  # binomial: 5 standard deviations, a false failure once in ~3.5 million runs


def carried(imp: LinkImpairment, direction: str, n: int, spacing_s: float = 0.0):
    """Deliver n datagrams through ``direction``; (index, wall time sent, wall time arrived)."""
    got = []

    async def main():
        path = imp.path(direction)
        sent = []
        for i in range(n):
            sent.append(time.perf_counter())
            path.carry(lambda i=i: got.append((i, time.perf_counter())))
            if spacing_s:
                await asyncio.sleep(spacing_s)
        deadline = time.monotonic() + ARRIVAL_TIMEOUT_S
        while len(got) < n - path.dropped:  # every datagram not dropped has arrived
            assert time.monotonic() < deadline, f"{n - path.dropped - len(got)} never arrived"
            await asyncio.sleep(0.005)
        return path, sent

    path, sent = asyncio.run(main())
    return path, sent, got


def test_loss_has_its_rate_and_repeats_from_its_seed():
    imp = LinkImpairment(loss=0.3, seed=4)
    path, _, got = carried(imp, "to-client", N)
    sigma = np.sqrt(N * 0.3 * 0.7)
    assert abs(path.dropped - 0.3 * N) <= LOSS_SIGMAS * sigma
    again = [i for i, _ in carried(imp, "to-client", N)[2]]
    assert again == [i for i, _ in got]  # the same datagrams dropped
    other = [i for i, _ in carried(imp, "from-client", N)[2]]
    assert other != again  # each direction its own stream


def test_delay_and_jitter_bound_the_latency_and_reorder():
    imp = LinkImpairment(delay_s=0.02, jitter_s=0.02, seed=1)
    _, sent, got = carried(imp, "to-client", 200, spacing_s=0.002)
    latency = np.array([t - sent[i] for i, t in got])
    assert latency.min() >= 0.02 - 1e-3 and latency.max() <= 0.04 + 0.02  # event-loop slack
    order = [i for i, _ in got]
    assert order != sorted(order)  # 2 ms apart, 0-20 ms jitter: some arrive out of order


def test_only_the_chosen_direction_is_impaired():
    imp = LinkImpairment(loss=0.5, direction="to-client")
    assert imp.path("to-client") is not None and imp.path("from-client") is None
    assert LinkImpairment().path("to-client") is None  # nothing asked: no path at all


@pytest.mark.parametrize("kwargs", [{"loss": 1.0}, {"loss": -0.1}, {"delay_s": -1.0},
                                    {"direction": "up"}])
def test_bad_settings_are_refused(kwargs):
    with pytest.raises(ValueError):
        LinkImpairment(**kwargs)


IMPAIRED_INSTANCE = worker_instance(32)


def count_attitudes(instance: int, extra: tuple[str, ...], seconds: float) -> int:
    with sitl(instance, 1.0, *extra):
        conn = pymavlink_link(OFFBOARD_PEER + instance)
        deadline = time.monotonic() + seconds
        n = 0
        while time.monotonic() < deadline:
            if conn.recv_match(type="ATTITUDE_QUATERNION", blocking=True, timeout=0.2):
                n += 1
        conn.close()
        return n


def test_a_served_vehicle_drops_what_it_is_told_to():
    """Half the datagrams to the client lost: about half the attitude stream (50 Hz until a
    client asks for more) arrives."""
    clean = count_attitudes(IMPAIRED_INSTANCE, (), 3.0)
    lossy = count_attitudes(IMPAIRED_INSTANCE, ("--link-loss", "0.5", "--link-seed", "3"), 3.0)
    assert clean > 100
    assert 0.35 < lossy / clean < 0.65  # 0.5 expected; wide: the two windows differ in phase
