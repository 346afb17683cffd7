"""The controller settings shown with their defaults ("defaults shown", docs/controllers.md;
in the README before the manual moved to docs/) against the dataclasses that hold them: each
default lives in one place, the documentation cannot drift from it.

Values shown that carry a scaling (``0.1 m0/1.16``: the seed's value scaled to the
belief) are compared by their leading number, the unscaled default."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import numpy as np
import pytest

from companion.control.backstepping import BacksteppingGains
from companion.control.icl import AdaptationGains
from companion.control.mrac import MracGains
from companion.estimation.history import HistoryConfig

DOC = (Path(__file__).resolve().parents[1] / "docs" / "controllers.md").read_text()
NUMBER = re.compile(r"^-?\d+(\.\d+)?(e-?\d+)?")


def readme_block(key: str) -> dict[str, str]:
    """``name: value`` pairs of the ``key:`` entry in docs/controllers.md's settings: a flow
    mapping on the line(s) after ``key:`` or an indented block below it."""
    m = re.search(rf"^\s*{key}:\s*\{{(.*?)\}}", DOC, re.M | re.S)
    if m:
        body = m.group(1)
        pairs = [p.strip() for p in re.split(r",\s*(?=[a-z_][a-z_0-9]*:)", body.replace("\n", " "))]
        return dict(p.split(":", 1) for p in pairs if ":" in p)
    m = re.search(rf"^(\s*){key}:\s*$((?:\n\1\s+\S.*)+)", DOC, re.M)
    assert m, f"docs/controllers.md has no {key} settings"
    out = {}
    for line in m.group(2).strip().splitlines():
        name, value = line.split("#")[0].split(":", 1)
        out[name.strip()] = value.strip()
    return out


def compare(name: str, shown: str, default) -> None:
    shown = shown.strip()
    if isinstance(default, bool):
        assert shown == str(default).lower(), name
    elif isinstance(default, str):
        assert shown == default, name
    else:
        value = np.atleast_1d(np.asarray(default, dtype=float))
        lead = NUMBER.match(shown)
        assert lead, f"{name}: docs/controllers.md shows {shown!r}"
        assert np.allclose(value, float(lead.group(0))), f"{name}: {shown} vs {default}"


@pytest.mark.parametrize("key, cls", [("history", HistoryConfig), ("adaptation", AdaptationGains),
                                      ("mrac", MracGains), ("backstepping", BacksteppingGains)])
def test_readme_shows_the_dataclass_defaults(key, cls):
    shown = readme_block(key)
    defaults = cls()
    fields = {f.name for f in dataclasses.fields(cls)}
    unknown = set(shown) - fields
    assert not unknown, f"docs/controllers.md's {key} shows keys {unknown} the dataclass does not have"
    for name, value in shown.items():
        compare(f"{key}.{name}", value, getattr(defaults, name))
