"""``sitl-plant serve``: the simulated vehicle on the network, on a simulation clock.

The loop advances the vehicle one control period at a time and paces simulation time against
absolute wall-clock deadlines (``speed`` simulated seconds per wall second; it runs as fast as
it can when it falls behind). Between periods it yields to the event loop, where the links
receive. SIGINT and SIGTERM stop it cleanly: sockets closed, parameters saved if asked.
"""

from __future__ import annotations

import asyncio
import logging
import signal

from sitl_plant.bridge import Bridge
from sitl_plant.vehicle import SimulatedVehicle

log = logging.getLogger(__name__)


async def serve(vehicle: SimulatedVehicle, bridge: Bridge, speed: float,
                duration_s: float | None = None, stop: asyncio.Event | None = None) -> None:
    stop = stop or asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        try:
            loop.add_signal_handler(sig, stop.set)
        except (NotImplementedError, RuntimeError):  # not the main thread
            pass
    await bridge.open()
    log.info("vehicle %d serving: offboard link from port %d, ground-station link from %d",
             bridge.system_id, bridge.offboard.transport.get_extra_info("sockname")[1],
             bridge.gcs.transport.get_extra_info("sockname")[1])
    wall0 = loop.time()
    try:
        while not stop.is_set():
            if duration_s is not None and vehicle.t_s >= duration_s:
                break
            bridge.tick(vehicle.t_s)
            vehicle.tick()
            delay = wall0 + vehicle.t_s / speed - loop.time()
            await asyncio.sleep(delay if delay > 0 else 0)
    finally:
        bridge.close()
