"""A flight's run directory read back: the daemon's ``controller.csv``
(:mod:`companion.daemon.runlog`) and the SITL vehicle's ``truth.csv``
(:mod:`sitl_plant.truthlog`), for ``mission fly``'s outcome and ``mission report``."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from companion.config import ConfigError


def read_csv(path: Path) -> dict[str, np.ndarray]:
    """Every column of a CSV log: numbers as floats (an empty cell NaN), any other column as
    its strings (``phase``); a one-line error naming the file when it cannot be read."""
    try:
        with open(path, newline="") as f:
            reader = csv.DictReader(f)
            rows = list(reader)
            fields = reader.fieldnames or []
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read: {exc.strerror or exc}") from None
    out: dict[str, np.ndarray] = {}
    for name in fields:
        values = [r[name] for r in rows]
        try:
            out[name] = np.array([float(v) if v not in ("", None) else math.nan
                                  for v in values])
        except ValueError:
            out[name] = np.array(values, dtype=object)
    return out


def last_flight(ctl: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The rows of ``controller.csv``'s last uninterrupted ``fly`` phase (a daemon serving
    the API may have flown others before), every column."""
    flying = np.asarray(ctl.get("phase", np.array([], dtype=object))) == "fly"
    start = stop = 0
    if flying.any():
        stop = int(np.flatnonzero(flying)[-1]) + 1
        before = np.flatnonzero(~flying[:stop])
        start = int(before[-1]) + 1 if before.size else 0
    return {name: column[start:stop] for name, column in ctl.items()}
