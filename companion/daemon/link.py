"""MAVLink transports for the companion, asyncio all the way; pymavlink only as the codec.

URLs in MAVSDK's spelling, pymavlink's (``udpin:HOST:PORT``) accepted too:

- ``udpin://HOST:PORT``: listen there, reply to whoever last sent a message from the
  autopilot (PX4 SITL's offboard port).
- ``udpout://HOST:PORT``: send there from an ephemeral port.
- ``tcp://HOST:PORT``: connect as a client (ArduPilot SITL's 5760, a telemetry radio bridge);
  reconnects every second after the connection drops.
- ``serial:///dev/ttyX:BAUD`` (or ``serial:/dev/ttyX:BAUD``): a UART through pyserial, read
  by the event loop when the descriptor is readable (no thread); reopened after an error.

Received messages go to a bounded queue (the oldest is dropped when a consumer falls behind,
which it counts); undecodable bytes are counted and dropped. ``send`` never blocks.

With a signing key (MAVLink 2 signing, :func:`companion.mavlink.enable_signing`) everything
sent is signed, and only packets signed with the key are taken: unsigned, forged and
replayed ones are dropped and counted (``signature_rejects``), unless ``accept_unsigned``
lets unsigned ones through (an autopilot that signs nothing, read but still flown).
"""

from __future__ import annotations

import asyncio
import logging
import re
import time

from companion.config import ConfigError
from companion.mavlink import codec, decode_frames, enable_signing, encode

log = logging.getLogger(__name__)

_NET_URL = re.compile(r"^(udpin|udpout|tcp)(?::/{2}|:)([^:/]*):(\d+)$")
_SERIAL_URL = re.compile(r"^serial:(?:/{2})?(/[^:]+)(?::(\d+))?$")
QUEUE_SIZE = 2000
RECONNECT_S = 1.0
DEFAULT_BAUD = 57600
SIGNING_LINK_ID = 0  # the companion has one link; its stream is (0, its system, 191)


def parse_url(url: str) -> tuple[str, str, int]:
    """``(kind, host or device, port or baud)``; a one-line ConfigError otherwise."""
    text = url.strip()
    m = _SERIAL_URL.match(text)
    if m:
        baud = int(m.group(2) or DEFAULT_BAUD)
        if not 50 <= baud <= 4_000_000:
            raise ConfigError(f"--connect: baud rate {baud} out of range")
        return "serial", m.group(1), baud
    m = _NET_URL.match(text)
    if not m:
        raise ConfigError(f"--connect: expected udpin://HOST:PORT, udpout://HOST:PORT, "
                          f"tcp://HOST:PORT or serial:///dev/ttyX:BAUD, got {url!r}")
    port = int(m.group(3))
    if not 0 < port < 65536:
        raise ConfigError(f"--connect: port {port} out of range")
    kind, host = m.group(1), m.group(2)
    if kind == "tcp" and not host:
        raise ConfigError("--connect: tcp:// needs a host")
    return kind, host or "0.0.0.0", port


class MavlinkLink:
    """One transport; ``open()`` then ``queue`` of decoded messages and ``send(message)``."""

    def __init__(self, url: str, system_id: int, component_id: int,
                 signing_key: bytes | None = None, accept_unsigned: bool = False) -> None:
        self.kind, self.host, self.port = parse_url(url)
        self.url = url
        self.mav = codec(system_id, component_id)
        if signing_key is not None:
            enable_signing(self.mav, signing_key, SIGNING_LINK_ID,
                           (lambda mav, msg_id: True) if accept_unsigned else None)
        self.queue: asyncio.Queue = asyncio.Queue(QUEUE_SIZE)
        self.bad_frames = 0
        self.signature_rejects = 0
        self.dropped = 0
        self.recorder = None  # a RunLog: every frame in and out goes to its .tlog
        # Which messages may redirect a udpin link's replies (the service: the autopilot's
        # own); None: any message taken.
        self.peer_source = None
        self._transport = _TRANSPORTS[self.kind](self)

    async def open(self) -> None:
        await self._transport.open()

    def close(self) -> None:
        self._transport.close()

    def receive(self, data: bytes, datagram: bool = False) -> int:
        """Decode bytes from the transport into the queue; returns how many of them were
        from ``peer_source``. A datagram holds whole frames: what a bad one left half-parsed is dropped
        first, so it cannot swallow the next good one."""
        messages, bad, signature = decode_frames(self.mav, data, datagram)
        self.bad_frames += bad
        self.signature_rejects += signature
        taken = 0
        received = time.monotonic()
        for msg in messages:
            msg._received = received  # wall clock, for the link's delay (daemon.latency)
            if self.recorder is not None:
                self.recorder.frame(msg.get_msgbuf())
            if self.queue.full():
                self.queue.get_nowait()
                self.dropped += 1
            self.queue.put_nowait(msg)
            if self.peer_source is None or self.peer_source(msg):
                taken += 1
        return taken

    def send(self, message) -> None:
        data = encode(self.mav, message)
        if self._transport.write(data) and self.recorder is not None:
            self.recorder.frame(data)


class _Udp(asyncio.DatagramProtocol):
    def __init__(self, link: MavlinkLink) -> None:
        self.link = link
        self.peer = None if link.kind == "udpin" else (link.host, link.port)
        self.transport = None

    async def open(self) -> None:
        loop = asyncio.get_running_loop()
        addr = (self.link.host, self.link.port)
        if self.link.kind == "udpin":
            try:
                await loop.create_datagram_endpoint(lambda: self, local_addr=addr)
            except OSError as exc:
                raise OSError(f"{self.link.url}: cannot listen on UDP port "
                                         f"{self.link.port}: {exc.strerror} (another "
                                         f"companion or ground station on it?)") from None
        else:
            await loop.create_datagram_endpoint(lambda: self, remote_addr=addr)

    def connection_made(self, transport) -> None:
        self.transport = transport

    def datagram_received(self, data: bytes, addr) -> None:
        # Reply to whoever last sent a message from the autopilot: garbage, a packet that
        # fails the signature or another system's message must not redirect the setpoints.
        if self.link.receive(data, datagram=True) and self.link.kind == "udpin":
            self.peer = addr

    def error_received(self, exc) -> None:
        log.debug("link: %s", exc)

    def write(self, data: bytes) -> bool:
        if self.transport is None or self.transport.is_closing() or self.peer is None:
            return False
        if self.link.kind == "udpin":
            self.transport.sendto(data, self.peer)
        else:
            self.transport.sendto(data)
        return True

    def close(self) -> None:
        if self.transport is not None:
            self.transport.close()


class _Tcp(asyncio.Protocol):
    """A TCP client that keeps reconnecting: the autopilot may go away and come back."""

    def __init__(self, link: MavlinkLink) -> None:
        self.link = link
        self.transport = None
        self._task: asyncio.Task | None = None
        self._closed = False
        self._lost: asyncio.Event | None = None

    async def open(self) -> None:
        self._lost = asyncio.Event()
        self._task = asyncio.create_task(self._keep_connected())

    async def _keep_connected(self) -> None:
        loop = asyncio.get_running_loop()
        while not self._closed:
            try:
                await loop.create_connection(lambda: self, self.link.host, self.link.port)
                log.info("link: connected to %s:%d", self.link.host, self.link.port)
                self._lost.clear()
                await self._lost.wait()
            except OSError as exc:
                log.debug("link: %s", exc)
            await asyncio.sleep(RECONNECT_S)

    def connection_made(self, transport) -> None:
        self.transport = transport

    def data_received(self, data: bytes) -> None:
        self.link.receive(data)

    def connection_lost(self, exc) -> None:
        self.transport = None
        if self._lost is not None:
            self._lost.set()

    def write(self, data: bytes) -> bool:
        if self.transport is None or self.transport.is_closing():
            return False
        self.transport.write(data)
        return True

    def close(self) -> None:
        self._closed = True
        if self.transport is not None:
            self.transport.close()
        if self._task is not None:
            self._task.cancel()


class _Serial:
    """A UART read from the event loop when its descriptor is readable (POSIX)."""

    def __init__(self, link: MavlinkLink) -> None:
        self.link = link
        self.port = None

    async def open(self) -> None:
        import serial  # pyserial

        try:
            self.port = serial.Serial(self.link.host, self.link.port, timeout=0,
                                      write_timeout=0)
        except (serial.SerialException, ValueError) as exc:
            raise ConfigError(f"--connect {self.link.url}: cannot open: {exc}") from None
        asyncio.get_running_loop().add_reader(self.port.fileno(), self._readable)

    def _readable(self) -> None:
        try:
            data = self.port.read(self.port.in_waiting or 1)
        except OSError as exc:  # unplugged: stop reading; the service sees a lost link
            log.warning("link: serial read failed: %s", exc)
            asyncio.get_running_loop().remove_reader(self.port.fileno())
            return
        if data:
            self.link.receive(data)

    def write(self, data: bytes) -> bool:
        if self.port is None:
            return False
        try:
            self.port.write(data)
        except Exception as exc:  # noqa: BLE001 - pyserial's write timeout, a gone device
            log.debug("link: serial write: %s", exc)
            return False
        return True

    def close(self) -> None:
        if self.port is not None:
            try:
                asyncio.get_running_loop().remove_reader(self.port.fileno())
            except (RuntimeError, ValueError):
                pass
            self.port.close()


_TRANSPORTS = {"udpin": _Udp, "udpout": _Udp, "tcp": _Tcp, "serial": _Serial}
