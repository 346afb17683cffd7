"""The local control API: JSON lines over a Unix socket (0600) or loopback TCP with a token.

``--api unix:PATH`` creates the socket with owner-only permissions (only this user's
processes can fly the vehicle). ``--api tcp://127.0.0.1:PORT`` listens on loopback only and
needs ``--api-token-file``: the first line a client sends is ``{"token": "..."}``.

Each request is one JSON object on one line, each answer one line:

    {"cmd": "status"}                              → {"ok": true, "status": {...}}
    {"cmd": "load", "trajectory": {...}, "duration_s": 30}
    {"cmd": "takeoff"} | {"cmd": "start"} | {"cmd": "pause"} | {"cmd": "abort"} | {"cmd": "land"}
    {"cmd": "subscribe"}   → {"ok": true}, then one line per estimate update:
                             {"event": "estimates", "t_s": ..., "estimates": {...}, ...}

``start`` flies the loaded trajectory (taking off first when on the ground) and resumes it
where ``pause`` (hand back to Hold) stopped it; ``abort`` holds and rewinds it. Errors are
``{"ok": false, "error": "..."}`` and never close the connection, except a wrong token.
"""

from __future__ import annotations

import asyncio
import hmac
import json
import logging
import os
import re
import socket
from pathlib import Path

from companion.config import ConfigError, Section
from companion.daemon.flight_config import plan_from_section

log = logging.getLogger(__name__)

MAX_LINE = 1 << 20
SUBSCRIBER_QUEUE = 100
LISTEN_BACKLOG = 100  # asyncio.start_unix_server's own default
GOALS = {"takeoff": "takeoff", "start": "fly", "pause": "pause", "abort": "abort",
         "land": "land", "hold": "hold"}
_TCP = re.compile(r"^tcp://(127\.0\.0\.1|localhost|\[::1\]):(\d+)$")


class ControlApi:
    def __init__(self, service, spec: str, token_file: str | None = None) -> None:
        self.service = service
        self.server: asyncio.base_events.Server | None = None
        self.token: str | None = None
        if spec.startswith("unix:"):
            self.kind, self.path = "unix", Path(spec[5:])
            if not spec[5:]:
                raise ConfigError("--api unix:PATH: empty path")
        else:
            m = _TCP.match(spec)
            if not m:
                raise ConfigError(f"--api: expected unix:PATH or tcp://127.0.0.1:PORT "
                                  f"(loopback only), got {spec!r}")
            if token_file is None:
                raise ConfigError("--api tcp://...: needs --api-token-file")
            try:
                self.token = Path(token_file).read_text().strip()
            except OSError as exc:
                raise ConfigError(f"--api-token-file {token_file}: {exc.strerror}") from None
            if len(self.token) < 16:
                raise ConfigError(f"--api-token-file {token_file}: token shorter than 16 "
                                  f"characters")
            self.kind, self.host, self.port = "tcp", m.group(1).strip("[]"), int(m.group(2))

    async def start(self) -> None:
        if self.kind == "unix":
            if self.path.is_socket():
                self.path.unlink()  # left by a run that was killed
            # Bound under a temporary name and renamed once listening: the path appears only
            # when a client can connect (a client that waited for it was refused, under load,
            # between bind and listen).
            staging = self.path.with_name(f".{self.path.name}.{os.getpid()}")
            sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
            old = os.umask(0o177)  # created 0600: no window with wider permissions
            try:
                sock.bind(str(staging))
                sock.listen(LISTEN_BACKLOG)
                self.server = await asyncio.start_unix_server(self._client, sock=sock,
                                                              limit=MAX_LINE)
                os.replace(staging, self.path)
            except BaseException:
                sock.close()
                staging.unlink(missing_ok=True)
                raise
            finally:
                os.umask(old)
            log.info("control API on %s", self.path)
        else:
            self.server = await asyncio.start_server(self._client, self.host, self.port,
                                                     limit=MAX_LINE)
            log.info("control API on %s:%d", self.host, self.port)

    async def stop(self) -> None:
        if self.server is not None:
            self.server.close()
            await self.server.wait_closed()
        if self.kind == "unix" and self.path.is_socket():
            self.path.unlink()

    async def _client(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        queue: asyncio.Queue | None = None
        pump: asyncio.Task | None = None
        try:
            if self.token is not None and not await self._authorised(reader, writer):
                return
            while line := await reader.readline():
                answer, subscribe = self._answer(line)
                if subscribe and queue is None:
                    queue = asyncio.Queue(SUBSCRIBER_QUEUE)
                    self.service.publisher.subscribers.append(queue)
                    pump = asyncio.create_task(self._pump(queue, writer))
                writer.write((json.dumps(answer) + "\n").encode())
                await writer.drain()
        except (ConnectionError, asyncio.LimitOverrunError, ValueError):
            pass
        finally:
            if queue is not None:
                self.service.publisher.subscribers.remove(queue)
                pump.cancel()
            writer.close()

    async def _authorised(self, reader, writer) -> bool:
        try:
            first = json.loads(await reader.readline())
            given = first.get("token", "") if isinstance(first, dict) else ""
        except ValueError:
            given = ""
        if not isinstance(given, str) or not hmac.compare_digest(given, self.token):
            writer.write(b'{"ok": false, "error": "bad token"}\n')
            await writer.drain()
            log.warning("control API: connection with a bad token refused")
            return False
        writer.write(b'{"ok": true}\n')
        return True

    @staticmethod
    async def _pump(queue: asyncio.Queue, writer: asyncio.StreamWriter) -> None:
        while True:
            event = await queue.get()
            writer.write((json.dumps({"event": "estimates", **event}) + "\n").encode())

    def _answer(self, line: bytes) -> tuple[dict, bool]:
        try:
            request = json.loads(line)
        except ValueError:
            return {"ok": False, "error": "not a JSON line"}, False
        if not isinstance(request, dict) or not isinstance(request.get("cmd"), str):
            return {"ok": False, "error": 'expected {"cmd": ...}'}, False
        cmd, svc = request["cmd"], self.service
        if cmd == "status":
            return {"ok": True, "status": svc.status()}, False
        if cmd == "subscribe":
            return {"ok": True}, True
        if cmd == "load":
            trajectory = request.get("trajectory")
            if not isinstance(trajectory, dict):
                return {"ok": False, "error": "load: expected a trajectory mapping"}, False
            data = dict(trajectory)
            if "duration_s" in request:
                data["duration_s"] = request["duration_s"]
            try:
                plan = plan_from_section(Section(data, "load", "trajectory"))
            except ConfigError as exc:
                return {"ok": False, "error": str(exc)}, False
            why = svc.request("load", plan)
        elif cmd in GOALS:
            why = svc.request(GOALS[cmd])
        else:
            return {"ok": False, "error": f"unknown cmd {cmd!r} (status, load, takeoff, start, "
                                          f"pause, abort, land, subscribe)"}, False
        return ({"ok": False, "error": why} if why else {"ok": True}), False
