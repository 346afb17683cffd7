"""Child processes for a SITL flight on one machine: the vehicle (``sitl-plant serve``) and
the companion daemon (``companion run``), as ``make demo`` and ``mission fly --sim`` start them.

A :class:`Process` writes its stderr to a log file and is stopped (SIGINT, then SIGKILL after
``STOP_TIMEOUT_S``) by :meth:`Process.stop`, which callers put on an ``ExitStack`` so that it
runs on every way out. :func:`free_instance` picks a SITL instance whose ports are all free.
"""

from __future__ import annotations

import random
import signal
import socket
import subprocess
import sys
from pathlib import Path

STOP_TIMEOUT_S = 10.0
# The ports of instance N (sitl_plant.bridge): offboard 14580+N -> 14540+N, ground station
# 18570+N -> 14550+N.
PORT_BASES = (14540, 14550, 14580, 18570)


class Process:
    """A child ``python -m ...`` whose stderr goes to a file; stopped on :meth:`stop`."""

    def __init__(self, name: str, args: list[str], log_path: Path, stdout=None) -> None:
        self.name, self.log_path = name, log_path
        self._log = open(log_path, "w")
        self.proc = subprocess.Popen([sys.executable, "-m", *args], stderr=self._log,
                                     stdout=stdout or subprocess.DEVNULL)

    @property
    def pid(self) -> int:
        return self.proc.pid

    def log_text(self) -> str:
        return self.log_path.read_text()

    def last_line(self) -> str:
        lines = [ln for ln in self.log_text().splitlines() if ln.strip()]
        return lines[-1] if lines else f"{self.name} exited {self.proc.returncode}"

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(STOP_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._log.close()


def ports_free(instance: int) -> bool:
    """Whether every UDP port of SITL ``instance`` can be bound on the loopback now."""
    for base in PORT_BASES:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            try:
                s.bind(("127.0.0.1", base + instance))
            except OSError:
                return False
    return True


def free_instance(first: int = 100, last: int = 200) -> int:
    """A SITL instance in [first, last] whose ports are free (tried in random order, so two
    flights started together rarely pick the same one)."""
    candidates = list(range(first, last + 1))
    random.shuffle(candidates)
    for n in candidates:
        if ports_free(n):
            return n
    raise OSError(f"no SITL instance in {first}..{last} has all its UDP ports free")
