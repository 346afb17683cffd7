"""``sitl-plant serve``: the simulated vehicle on the network, on a simulation clock.

The loop advances the vehicle one control period at a time and paces simulation time against
absolute wall-clock deadlines (``speed`` simulated seconds per wall second; it runs as fast as
it can when it falls behind). Between periods it yields to the event loop, where the links
receive. SIGINT and SIGTERM stop it cleanly: sockets and the truth log closed. Before its
links open the vehicle warms up (:mod:`sitl_plant.warmup`), so that its first HEARTBEAT is
followed by telemetry at once, whatever the state of the numba cache.

Lockstep (``lockstep=True``): after each period in which the state message (ATTITUDE_QUATERNION)
went out on the offboard link, time stands still until a setpoint arrives there, so the
physics never runs ahead of the controller and a run is repeatable bit for bit whatever the
machine's load. A client sends its commands before the setpoint that answers a state. If no
setpoint comes for ``LOCKSTEP_GUARD_S`` of wall time the peer is silent: the vehicle runs on
at ``speed`` (its offboard-loss failsafe acts on the simulation clock) and returns to
lockstep with the next setpoint. Before the offboard link has heard its client, time does not
start at all (the vehicle heartbeats once a wall second meanwhile): however long a controller
takes to start, it finds the vehicle at t = 0, with its scenario's events still ahead.
"""

from __future__ import annotations

import asyncio
import logging
import time

from companion.cli_support import stop_on_signals
from companion.compiled import kernel_signatures, report_compiled_in_flight
from sitl_plant import telemetry
from sitl_plant.bridge import Bridge
from sitl_plant.truthlog import TruthLog
from sitl_plant.vehicle import SimulatedVehicle
from sitl_plant.warmup import warm_up

log = logging.getLogger(__name__)


LOCKSTEP_GUARD_S = 1.0


async def serve(vehicle: SimulatedVehicle, bridge: Bridge, speed: float,
                duration_s: float | None = None, stop: asyncio.Event | None = None,
                lockstep: bool = False, truth_log: TruthLog | None = None) -> None:
    stop = stop or asyncio.Event()
    loop = asyncio.get_running_loop()
    stop_on_signals(stop.set)
    # Before the first HEARTBEAT: a client that has heard the vehicle must not then wait
    # seconds for it while a cold numba cache compiles the kernels of its first steps.
    log.info("vehicle warming up (a cold numba cache compiles its kernels first)")
    started = time.perf_counter()
    warm_up(vehicle)
    log.info("vehicle warm-up done in %.1f s", time.perf_counter() - started)
    warm = kernel_signatures()
    await bridge.open()
    log.info("vehicle %d serving: offboard link from port %d, ground-station link from %d",
             bridge.system_id, bridge.offboard.transport.get_extra_info("sockname")[1],
             bridge.gcs.transport.get_extra_info("sockname")[1])
    silent = False
    try:
        if lockstep:
            await _wait_for_client(bridge, stop)
        wall0, sim0 = loop.time(), vehicle.t_s
        while not stop.is_set():
            if duration_s is not None and vehicle.t_s >= duration_s:
                break
            if silent and bridge.setpoint_arrived.is_set():
                silent = False  # the peer is back: lockstep again
            bridge.setpoint_arrived.clear()
            state_sent = bridge.tick(vehicle.t_s)
            if lockstep and state_sent and not silent:
                try:
                    await asyncio.wait_for(bridge.setpoint_arrived.wait(), LOCKSTEP_GUARD_S)
                except asyncio.TimeoutError:
                    silent = True
                    wall0, sim0 = loop.time(), vehicle.t_s
                    log.warning("lockstep: no setpoint for %.1f s, running free", LOCKSTEP_GUARD_S)
            vehicle.tick()
            if truth_log is not None:
                truth_log.write(vehicle)
            if lockstep and not silent:
                await asyncio.sleep(0)
                continue
            delay = wall0 + (vehicle.t_s - sim0) / speed - loop.time()
            await asyncio.sleep(delay if delay > 0 else 0)
    finally:
        bridge.close()
        if truth_log is not None:
            truth_log.close()
        report_compiled_in_flight(warm, "sitl-plant serve")


async def _wait_for_client(bridge: Bridge, stop: asyncio.Event) -> None:
    """Heartbeat on both links once a wall second until the offboard link hears a message."""
    log.info("lockstep: time starts when a client talks on the offboard link (to port %d)",
             bridge.offboard.transport.get_extra_info("sockname")[1])
    loop = asyncio.get_running_loop()
    next_heartbeat = loop.time()
    while not bridge.offboard.heard and not stop.is_set():
        if loop.time() >= next_heartbeat:
            next_heartbeat += 1.0
            for link in bridge.links:
                link.send(telemetry.heartbeat(bridge.vehicle))
        await asyncio.sleep(0.02)
