"""Reading YAML or TOML configuration with one-line errors that name the file, the key and what was expected.

A :class:`Section` wraps one mapping of a loaded document and remembers where it came from
(``scenario.yaml: controller.gains``). Getters convert and check values; :meth:`Section.done`
rejects keys nobody asked for, so a typo such as ``duraton_s`` is an error rather than a
silently ignored setting.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Callable

import numpy as np
import yaml


class ConfigError(ValueError):
    """A configuration value is missing, malformed or out of range. ``str()`` is one line."""


_REQUIRED = object()


def _read_text(path: Path) -> str:
    try:
        return path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{path}: not UTF-8 text") from None


def _yaml_syntax(exc: yaml.YAMLError) -> str:
    mark = getattr(exc, "problem_mark", None)
    where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
    problem = getattr(exc, "problem", None) or "invalid YAML"
    return f"YAML syntax error{where}: {problem}"


def _json_syntax(exc: json.JSONDecodeError) -> str:
    return f"JSON syntax error at line {exc.lineno}, column {exc.colno}: {exc.msg}"


def _parsed(path: str | Path, parse: Callable[[str], Any], syntax: type[Exception],
            describe: Callable[[Any], str]) -> Any:
    """``parse`` of the file's text; a ``syntax`` error becomes ``path: describe(error)``."""
    path = Path(path)
    text = _read_text(path)
    try:
        return parse(text)
    except syntax as exc:
        raise ConfigError(f"{path}: {describe(exc)}") from None


def load_yaml(path: str | Path) -> Any:
    """Parse a YAML file; any I/O or syntax problem becomes a one-line :class:`ConfigError`."""
    return _parsed(path, yaml.safe_load, yaml.YAMLError, _yaml_syntax)


def load_json(path: str | Path) -> Any:
    """Parse a JSON file; any I/O or syntax problem becomes a one-line :class:`ConfigError`."""
    return _parsed(path, json.loads, json.JSONDecodeError, _json_syntax)


def load_config(path: str | Path) -> Any:
    """A ``.toml`` file through tomllib, ``.json`` through json (YAML 1.1 would read ``1e-05``
    as a string), anything else as YAML; one-line errors either way."""
    suffix = Path(path).suffix.lower()
    if suffix == ".json":
        return load_json(path)
    if suffix != ".toml":
        return load_yaml(path)
    import tomllib

    return _parsed(path, tomllib.loads, tomllib.TOMLDecodeError,
                   lambda exc: f"TOML syntax error: {exc}")


def load_mapping(path: str | Path, what: str,
                 load: Callable[[str | Path], Any] = load_config) -> tuple[Any, Path]:
    """``load`` of a file that must hold ``what`` (a scenario, a campaign: named in the error
    of an empty file), and the file's folder (what its relative paths are relative to)."""
    doc = load(path)
    if doc is None:
        raise ConfigError(f"{path}: empty file (expected {what} mapping)")
    return doc, Path(path).parent


def key_text(key: Any) -> str:
    """A key as an error message names it: plain when it is a printable word, else its repr
    (a key holding a line break must not break the one-line message)."""
    if isinstance(key, str) and key and key.isprintable() and key.strip() == key:
        return key
    return repr(key)


def describe(value: Any) -> str:
    """A value as an error message quotes it: its repr, cut to 60 characters."""
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


class Section:
    """A mapping being read, with its origin for error messages."""

    def __init__(self, data: Any, source: str, path: str = "") -> None:
        if data is None:
            data = {}
        self.source = source
        self.path = path
        if not isinstance(data, dict):
            raise self.error(None, f"expected a mapping, got {describe(data)}")
        self.data = data
        self._read: set[str] = set()

    # -- errors -------------------------------------------------------------------------
    def where(self, key: str | None) -> str:
        dotted = ".".join(part for part in (self.path, key_text(key) if key else None) if part)
        return f"{self.source}: {dotted}" if dotted else self.source

    def error(self, key: str | None, message: str) -> ConfigError:
        return ConfigError(f"{self.where(key)}: {message}")

    # -- access -------------------------------------------------------------------------
    def has(self, key: str) -> bool:
        return key in self.data

    def raw(self, key: str, default: Any = _REQUIRED) -> Any:
        self._read.add(key)
        if key not in self.data:
            if default is _REQUIRED:
                raise self.error(key, "missing (required)")
            return default
        return self.data[key]

    def _absent(self, key: str, default: Any) -> bool:
        """True (and the key marked read) when it is missing and has a default."""
        if key in self.data or default is _REQUIRED:
            return False
        self._read.add(key)
        return True

    def section(self, key: str, default: Any = _REQUIRED) -> "Section":
        value = self.raw(key, {} if default is _REQUIRED else default)
        if value is None and default is not _REQUIRED:
            value = {}
        return Section(value, self.source, ".".join(p for p in (self.path, key) if p))

    def float(self, key: str, default: Any = _REQUIRED, *, min: float | None = None,
              max: float | None = None, min_exclusive: bool = False) -> float:
        if self._absent(key, default):
            return default
        value = self.raw(key)
        return self.check_number(key, value, min=min, max=max, min_exclusive=min_exclusive)

    def nonnegative(self, key: str) -> float:
        """An optional float ``>= 0``, 0 when absent (a coefficient or a noise level that
        defaults to none)."""
        return self.float(key, 0.0, min=0.0)

    def int(self, key: str, default: Any = _REQUIRED, *, min: int | None = None,
            max: int | None = None) -> int:
        if self._absent(key, default):
            return default
        value = self.raw(key)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(key, f"expected an integer, got {describe(value)}")
        if (min is not None and value < min) or (max is not None and value > max):
            raise self.error(key, f"expected an integer in [{min}, {max}], got {value}")
        return value

    def bool(self, key: str, default: Any = _REQUIRED) -> bool:
        if self._absent(key, default):
            return default
        value = self.raw(key)
        if not isinstance(value, bool):
            raise self.error(key, f"expected true or false, got {describe(value)}")
        return value

    def str(self, key: str, default: Any = _REQUIRED, *, choices: tuple[str, ...] | None = None) -> str:
        if self._absent(key, default):
            return default
        value = self.raw(key)
        if not isinstance(value, str):
            raise self.error(key, f"expected a string, got {describe(value)}")
        if choices is not None and value not in choices:
            raise self.error(key, f"expected one of {', '.join(choices)}, got {value!r}")
        return value

    def vector(self, key: str, n: int, default: Any = _REQUIRED, *, scalar_ok: bool = False,
               min: float | None = None, min_exclusive: bool = False) -> np.ndarray:
        """A list of ``n`` finite numbers (or one number repeated, with ``scalar_ok``)."""
        if self._absent(key, default):
            return None if default is None else np.array(default, dtype=float)
        return self.check_vector(key, self.raw(key), n, scalar_ok=scalar_ok, min=min,
                                 min_exclusive=min_exclusive)

    def list(self, key: str, default: Any = _REQUIRED) -> list:
        value = self.raw(key, default)
        if not isinstance(value, list):
            raise self.error(key, f"expected a list, got {describe(value)}")
        return value

    # -- checks usable on values from lists ---------------------------------------------
    def check_number(self, key: str, value: Any, *, min: float | None = None,
                     max: float | None = None, min_exclusive: bool = False) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(key, f"expected a number, got {describe(value)}")
        value = float(value)
        if not math.isfinite(value):
            raise self.error(key, f"expected a finite number, got {value}")
        if min is not None and (value < min or (min_exclusive and value == min)):
            op = ">" if min_exclusive else ">="
            raise self.error(key, f"expected a number {op} {min:g}, got {value:g}")
        if max is not None and value > max:
            raise self.error(key, f"expected a number <= {max:g}, got {value:g}")
        return value

    def check_vector(self, key: str, value: Any, n: int, *, scalar_ok: bool = False,
                     min: float | None = None, min_exclusive: bool = False) -> np.ndarray:
        if scalar_ok and isinstance(value, (int, float)) and not isinstance(value, bool):
            return np.full(n, self.check_number(key, value, min=min, min_exclusive=min_exclusive))
        if not isinstance(value, (list, tuple)) or len(value) != n:
            alt = " or one number" if scalar_ok else ""
            raise self.error(key, f"expected a list of {n} numbers{alt}, got {describe(value)}")
        return np.array([self.check_number(f"{key}[{i}]", v, min=min, min_exclusive=min_exclusive)
                         for i, v in enumerate(value)])

    def done(self) -> None:
        """Reject keys that were never read: they are typos or unsupported settings."""
        unknown = sorted(set(self.data) - self._read, key=str)  # YAML keys may be numbers
        if unknown:
            known = ", ".join(sorted(self._read)) or "none"
            raise self.error(unknown[0], f"unknown key (known here: {known})")
