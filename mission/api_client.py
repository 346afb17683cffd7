"""The companion daemon's local control API from the client's side: one JSON-lines connection.

The daemon's end, and the commands it answers, are in :mod:`companion.daemon.api`. ``mission
fly --connect`` and ``--sim`` drive a flight through it, and the tests drive the daemon with
it. A connection that cannot be made or breaks is an :class:`ApiError` carrying the exit
status a command ends with: 2 when the address or the token is the user's mistake, 1 when the
daemon went away.
"""

from __future__ import annotations

import contextlib
import json
import socket
from pathlib import Path

from companion.config import ConfigError

EXIT_FAILED, EXIT_USAGE = 1, 2


class ApiError(Exception):
    """The daemon's API unreachable or gone (one line) and the exit status it ends with."""

    def __init__(self, message: str, status: int = EXIT_FAILED) -> None:
        super().__init__(message)
        self.status = status


def read_token(path: str | Path) -> str:
    """The API's token from ``path`` (its first line; a one-line error naming the file)."""
    try:
        return Path(path).read_text().strip()
    except OSError as exc:
        raise ConfigError(f"--api-token-file {path}: {exc.strerror or exc}") from None


class ApiClient:
    """One connection to the daemon's local API at ``unix:PATH`` or ``tcp://HOST:PORT``."""

    def __init__(self, spec: str, timeout_s: float = 5.0) -> None:
        try:
            if spec.startswith("unix:"):
                self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
                self.sock.settimeout(timeout_s)
                self.sock.connect(spec[5:])
            elif spec.startswith("tcp://"):
                host, _, port = spec[6:].rpartition(":")
                self.sock = socket.create_connection((host.strip("[]"), int(port)),
                                                     timeout=timeout_s)
            else:
                raise ConfigError(f"--connect: expected unix:PATH or tcp://127.0.0.1:PORT, got "
                                  f"{spec!r}")
        except (OSError, ValueError) as exc:
            raise ApiError(f"cannot reach the daemon's API at {spec}: {exc}", EXIT_USAGE) from None
        self.sock.settimeout(timeout_s)
        self.file = self.sock.makefile("rw", encoding="utf-8")

    def authenticate(self, token: str) -> dict:
        """The token line a TCP connection starts with; the daemon's answer (``ok`` false and
        the connection closed for a wrong one)."""
        return self.request({"token": token})

    def request(self, message: dict) -> dict:
        """Send one request, return its answer."""
        try:
            self.file.write(json.dumps(message) + "\n")
            self.file.flush()
            line = self.file.readline()
        except OSError as exc:
            raise ApiError(f"the daemon's API connection failed: {exc}") from None
        if not line:
            raise ApiError("the daemon closed its API connection")
        return json.loads(line)

    def call(self, cmd: str, **fields) -> dict:
        """``request({"cmd": cmd, **fields})``."""
        return self.request({"cmd": cmd, **fields})

    def read(self) -> dict | None:
        """The next line the daemon sends unasked (a subscription's event); None once it has
        closed the connection."""
        try:
            line = self.file.readline()
        except OSError:
            return None
        return json.loads(line) if line else None

    def status(self) -> dict | None:
        """The daemon's status; None when it is ending (its exit status then says how)."""
        try:
            answer = self.call("status")
        except ApiError:
            return None
        return answer.get("status")

    def close(self) -> None:
        with contextlib.suppress(OSError):
            self.file.close()
            self.sock.close()
