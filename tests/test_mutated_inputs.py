"""Bad input, found by mutation: the shipped configurations, scenarios and airframes with one
value replaced, removed or added at random must give exit 0 (still valid) or 2 with one line
on stderr, through the command lines users run, never a traceback.

A mutation picks a random place in the document (a key of a mapping at any depth, or an item
of a list) and replaces its value with junk of any type (None, a boolean, a number, NaN or
infinity, a string, a list, a mapping), deletes it, or adds an unknown key beside it.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import pytest
import yaml
from hypothesis import given, settings, strategies as st

from companion import cli as companion_cli
from sitl_plant import cli as sitl_cli

ROOT = Path(__file__).resolve().parent.parent
CONFIGS = sorted((ROOT / "configs").glob("*.toml")) + [ROOT / "examples" / "demo-flight.toml"]
SCENARIOS = sorted((ROOT / "examples").glob("*.yaml"))
AIRFRAMES = sorted((ROOT / "companion" / "airframes").glob("*.yaml"))
EXAMPLES = 100  # per file: about a thousand mutations in all, each a full load and validation

junk = st.one_of(
    st.none(), st.booleans(), st.integers(-10**9, 10**9),
    st.floats(allow_nan=True, allow_infinity=True), st.sampled_from([math.nan, -1.0, 0.0, 1e12]),
    st.text(max_size=8), st.lists(st.one_of(st.integers(-5, 5), st.text(max_size=3)), max_size=4),
    st.dictionaries(st.text(max_size=5), st.integers(-5, 5), max_size=2))


def _load(path: Path):
    if path.suffix == ".toml":
        with open(path, "rb") as f:
            return tomllib.load(f)
    return yaml.safe_load(path.read_text())


@st.composite
def mutated(draw, doc):
    """``doc`` (a mapping) with one random change somewhere inside it."""
    doc = yaml.safe_load(yaml.safe_dump(doc))  # a deep copy in YAML's types
    node = doc
    while True:  # walk down a random path; stop at a random depth
        keys = list(node) if isinstance(node, dict) else list(range(len(node)))
        if not keys:
            break
        key = draw(st.sampled_from(keys))
        child = node[key]
        if isinstance(child, (dict, list)) and child and draw(st.booleans()):
            node = child
            continue
        action = draw(st.sampled_from(["replace", "delete", "add"]))
        if action == "replace":
            node[key] = draw(junk)
        elif action == "delete":
            del node[key]
        elif isinstance(node, dict):
            node[draw(st.text(min_size=1, max_size=8))] = draw(junk)
        else:
            node.append(draw(junk))
        break
    return doc


def _check(capsys, main, argv) -> None:
    status = main(argv)
    err = capsys.readouterr().err
    assert status in (0, 2), err
    if status == 2:
        lines = err.strip().splitlines()
        assert len(lines) == 1, err
        assert "Traceback" not in err


def _write(tmp_path_factory, doc, suffix=".yaml") -> Path:
    path = tmp_path_factory.mktemp("mutated") / f"input{suffix}"
    # allow_unicode: junk text may hold any character; YAML is what every loader here reads.
    path.write_text(yaml.safe_dump(doc, allow_unicode=True), encoding="utf-8")
    return path


def _flight_config(path: Path):
    return companion_cli.main, ["run", "--connect", "udpin://127.0.0.1:9", "--config", str(path),
                                "--check"]


def _scenario(path: Path):
    return sitl_cli.main, ["sim", str(path), "--check"]


def _airframe(path: Path):
    return companion_cli.main, ["airframes", str(path)]


CASES = ([(p, _flight_config) for p in CONFIGS] + [(p, _scenario) for p in SCENARIOS]
         + [(p, _airframe) for p in AIRFRAMES])


@pytest.mark.parametrize("source,command", CASES,
                         ids=[f"{c.__name__[1:]}-{p.name}" for p, c in CASES])
def test_mutated_inputs_are_loaded_or_refused_in_one_line(source, command, tmp_path_factory,
                                                          capsys):
    @settings(max_examples=EXAMPLES)
    @given(mutated(_load(source)))
    def check(doc):
        _check(capsys, *command(_write(tmp_path_factory, doc)))

    check()


def test_a_belief_that_is_not_a_mapping_is_a_one_line_error(tmp_path, capsys):
    """The mutation that found the mechanism's gap: ``[controller] belief = "x"``."""
    text = (ROOT / "configs" / "seed000-quad.toml").read_text()
    path = tmp_path / "bad.toml"
    belief_table = "[controller.belief]"
    path.write_text(text.replace(belief_table, '[controller.unused]', 1).replace(
        "[controller]\n", '[controller]\nbelief = "x"\n', 1))
    assert '"x"' in path.read_text() and belief_table in text
    status = companion_cli.main(["run", "--connect", "udpin://127.0.0.1:9", "--config",
                                 str(path), "--check"])
    err = capsys.readouterr().err.strip()
    assert status == 2 and "controller.belief: expected a mapping" in err
