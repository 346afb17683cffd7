"""A free SITL instance for ``mission fly --sim`` (sitl_plant/launch.py): one whose every UDP
port can be bound, never one a running vehicle or ground station holds."""

from __future__ import annotations

import pytest

from sitl_plant.launch import PORT_BASES, free_instance, ports_free
from tests.sitl_server import bound_udp, worker_instance


@pytest.mark.parametrize("base", PORT_BASES)
def test_an_instance_with_any_port_held_is_not_free(base):
    busy = worker_instance(38)  # and 39: both this pytest worker's
    assert ports_free(busy)
    with bound_udp(base + busy):
        assert not ports_free(busy)
        for _ in range(20):  # the draw is random: every draw must step over the held one
            assert free_instance(busy, busy + 1) == busy + 1
    assert ports_free(busy)


def test_no_free_instance_is_a_clear_error():
    busy = worker_instance(39)
    with bound_udp(PORT_BASES[0] + busy), pytest.raises(OSError, match=f"{busy}..{busy}"):
        free_instance(busy, busy)
