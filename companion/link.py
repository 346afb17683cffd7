"""MAVLink over UDP for the companion: URLs in MAVSDK's and pymavlink's spellings, asyncio.

``udpin://HOST:PORT`` (or ``udpin:HOST:PORT``) listens there and replies to whoever spoke
last; ``udpout://HOST:PORT`` sends there from an ephemeral port. Received messages go to a
bounded queue (the oldest is dropped when a consumer falls behind, which it reports); bad
bytes are counted and dropped.
"""

from __future__ import annotations

import asyncio
import logging
import re

from companion.config import ConfigError
from companion.mavlink import codec, encode

log = logging.getLogger(__name__)

_URL = re.compile(r"^(udpin|udpout)(?::/{2}|:)([^:/]*):(\d+)$")
QUEUE_SIZE = 2000


def parse_url(url: str) -> tuple[str, str, int]:
    """``(mode, host, port)`` from a connection URL; a one-line ConfigError otherwise."""
    m = _URL.match(url.strip())
    if not m:
        raise ConfigError(f"--connect: expected udpin://HOST:PORT or udpout://HOST:PORT "
                          f"(tcp and serial come later), got {url!r}")
    port = int(m.group(3))
    if not 0 < port < 65536:
        raise ConfigError(f"--connect: port {port} out of range")
    return m.group(1), m.group(2) or "0.0.0.0", port


class MavlinkLink(asyncio.DatagramProtocol):
    def __init__(self, url: str, system_id: int, component_id: int) -> None:
        self.mode, self.host, self.port = parse_url(url)
        self.mav = codec(system_id, component_id)
        self.queue: asyncio.Queue = asyncio.Queue(QUEUE_SIZE)
        self.peer = None if self.mode == "udpin" else (self.host, self.port)
        self.transport = None
        self.bad_frames = 0
        self.dropped = 0
        self.recorder = None  # a RunLog: every frame in and out goes to its .tlog

    async def open(self) -> None:
        loop = asyncio.get_running_loop()
        if self.mode == "udpin":
            await loop.create_datagram_endpoint(lambda: self, local_addr=(self.host, self.port))
        else:
            await loop.create_datagram_endpoint(lambda: self, remote_addr=(self.host, self.port))

    def connection_made(self, transport) -> None:
        self.transport = transport

    def datagram_received(self, data: bytes, addr) -> None:
        if self.mode == "udpin":
            self.peer = addr
        try:
            messages = self.mav.parse_buffer(data) or []
        except Exception:  # noqa: BLE001 - pymavlink raises assorted errors on garbage
            self.bad_frames += 1
            return
        for msg in messages:
            if msg.get_type() == "BAD_DATA":
                self.bad_frames += 1
                continue
            if self.recorder is not None:
                self.recorder.frame(msg.get_msgbuf())
            if self.queue.full():
                self.queue.get_nowait()
                self.dropped += 1
            self.queue.put_nowait(msg)

    def error_received(self, exc) -> None:
        log.debug("link: %s", exc)

    def send(self, message) -> None:
        if self.transport is None or self.transport.is_closing() or self.peer is None:
            return
        data = encode(self.mav, message)
        if self.recorder is not None:
            self.recorder.frame(data)
        if self.mode == "udpin":
            self.transport.sendto(data, self.peer)
        else:
            self.transport.sendto(data)

    def close(self) -> None:
        if self.transport is not None:
            self.transport.close()
