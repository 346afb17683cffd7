"""A campaign file, and the runs it stands for.

    scenario: examples/figure8.yaml      # a scenario file, or a scenario mapping inline
    runs: 200
    seed: 1                              # each run's seed derives from this and its index
    vary:                                # dotted keys into the scenario; lists by index
      airframe.mass: {uniform: [1.0, 1.6]}
      controller.belief.mass: {normal: [1.16, 0.1]}
      sensors.gyro_noise_std: {choice: [0.0, 0.005, 0.01]}
      events.0.payload.mass: {grid: [0.1, 0.2, 0.3]}

Grids multiply: their ``G`` combinations are taken in turn (run ``i`` flies combination
``i mod G``, so each gets ``runs / G`` runs, the first ones one more when it does not
divide); random draws (uniform, normal, choice) are made for every run. Each run's random numbers come from its own generator,
``SeedSequence([seed, i])``, so a run is the same whatever the number of runs, workers or
the backend, and a resumed campaign draws what the first one did. The run's ``seed`` (the
scenario's sensor noise and gusts) is drawn from the same generator.

A dotted key that reaches a shipped airframe's name (``airframe: seed000-quad``) turns it
into ``{base: seed000-quad, ...}``, the form that overrides some of its fields. Every
sampled scenario is validated before anything runs: a bad value is one line naming the run
and the key.
"""

from __future__ import annotations

import copy
import itertools
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from companion.config import ConfigError, load_config, load_mapping
from sitl_plant.harness.scenario import Scenario, scenario_from_mapping

KINDS = ("uniform", "normal", "choice", "grid")
SEED_BOUND = 2**31  # the scenario's seed field


@dataclass(frozen=True)
class Variation:
    key: str  # dotted path into the scenario
    kind: str
    args: tuple


@dataclass(frozen=True)
class CampaignSpec:
    scenario: dict  # the base scenario mapping
    base_dir: Path | None  # where the scenario's relative paths are read from
    source: str
    runs: int
    seed: int
    vary: tuple[Variation, ...]

    @property
    def grid(self) -> list[tuple]:
        """Every combination of the grid keys' values, in order (one empty one without)."""
        grids = [v.args for v in self.vary if v.kind == "grid"]
        return list(itertools.product(*grids))


@dataclass(frozen=True)
class RunSpec:
    index: int
    seed: int  # the scenario's seed
    values: dict[str, Any]  # each varied key's value
    scenario: dict


def _variation(key: Any, raw: Any, where: str) -> Variation:
    if not isinstance(key, str) or not key or any(not part for part in key.split(".")):
        raise ConfigError(f"{where}: vary: expected dotted keys (airframe.mass), got {key!r}")
    if not isinstance(raw, dict) or len(raw) != 1:
        raise ConfigError(f"{where}: vary.{key}: expected one of {', '.join(KINDS)}: "
                          f"{{uniform: [low, high]}}")
    kind, args = next(iter(raw.items()))
    if kind not in KINDS:
        raise ConfigError(f"{where}: vary.{key}: unknown distribution {kind!r} (expected "
                          f"{', '.join(KINDS)})")
    if not isinstance(args, list) or not args:
        raise ConfigError(f"{where}: vary.{key}.{kind}: expected a list")
    if kind in ("uniform", "normal"):
        if len(args) != 2 or not all(isinstance(a, (int, float)) and not isinstance(a, bool)
                                     and np.isfinite(a) for a in args):
            raise ConfigError(f"{where}: vary.{key}.{kind}: expected two finite numbers")
        if kind == "uniform" and not args[0] < args[1]:
            raise ConfigError(f"{where}: vary.{key}.uniform: expected low < high, got {args}")
        if kind == "normal" and not args[1] > 0:
            raise ConfigError(f"{where}: vary.{key}.normal: expected a positive standard "
                              f"deviation, got {args[1]}")
    return Variation(key, kind, tuple(args))


def campaign_from_mapping(doc: Any, source: str, base_dir: Path | None = None) -> CampaignSpec:
    if not isinstance(doc, dict):
        raise ConfigError(f"{source}: expected a campaign mapping (scenario, runs, seed, vary)")
    unknown = set(doc) - {"scenario", "runs", "seed", "vary"}
    if unknown:
        raise ConfigError(f"{source}: unknown key(s) {', '.join(sorted(map(str, unknown)))}")
    raw = doc.get("scenario")
    scenario_dir = base_dir
    if isinstance(raw, str):
        path = Path(raw) if base_dir is None or Path(raw).is_absolute() else base_dir / raw
        if not path.exists() and not Path(raw).is_absolute():
            path = Path(raw)  # relative to the working directory, as the commands take it
        raw = load_config(path)
        scenario_dir = path.parent
    if not isinstance(raw, dict):
        raise ConfigError(f"{source}: scenario: expected a scenario file or mapping")
    runs, seed = doc.get("runs", 1), doc.get("seed", 0)
    for name, value in (("runs", runs), ("seed", seed)):
        if not isinstance(value, int) or isinstance(value, bool) or value < (1 if name == "runs"
                                                                             else 0):
            raise ConfigError(f"{source}: {name}: expected a whole number >= "
                              f"{1 if name == 'runs' else 0}, got {value!r}")
    vary = doc.get("vary", {}) or {}
    if not isinstance(vary, dict):
        raise ConfigError(f"{source}: vary: expected a mapping of dotted keys")
    spec = CampaignSpec(raw, scenario_dir, source, runs, seed,
                        tuple(_variation(k, v, source) for k, v in vary.items()))
    return spec


def load_campaign(path: str | Path) -> CampaignSpec:
    doc, folder = load_mapping(path, "a campaign")
    return campaign_from_mapping(doc, str(path), folder)


def _draw(v: Variation, rng: np.random.Generator) -> Any:
    if v.kind == "uniform":
        return float(rng.uniform(*v.args))
    if v.kind == "normal":
        return float(rng.normal(*v.args))
    choice = v.args[int(rng.integers(len(v.args)))]
    return choice.item() if isinstance(choice, np.generic) else choice


def _set(doc: dict, key: str, value: Any, where: str) -> None:
    """``doc`` with ``value`` at the dotted ``key`` (lists by index; a name in place of an
    airframe mapping becomes its ``base``)."""
    parts = key.split(".")
    node: Any = doc
    for depth, part in enumerate(parts):
        last = depth == len(parts) - 1
        if isinstance(node, list):
            if not part.isdigit() or int(part) >= len(node):
                raise ConfigError(f"{where}: vary.{key}: no item {part} in the list at "
                                  f"{'.'.join(parts[:depth]) or 'the top'}")
            index = int(part)
            if last:
                node[index] = value
            else:
                if isinstance(node[index], str):
                    node[index] = {"base": node[index]}
                node = node[index]
            continue
        if not isinstance(node, dict):
            raise ConfigError(f"{where}: vary.{key}: {'.'.join(parts[:depth])} is not a mapping")
        if last:
            node[part] = value
        else:
            child = node.get(part)
            if child is None:
                child = node[part] = {}
            elif isinstance(child, str):
                child = node[part] = {"base": child}
            node = child


def sample(spec: CampaignSpec) -> list[RunSpec]:
    """Every run of the campaign, in index order."""
    grid = spec.grid
    grid_keys = [v for v in spec.vary if v.kind == "grid"]
    random_keys = [v for v in spec.vary if v.kind != "grid"]
    out = []
    for i in range(spec.runs):
        rng = np.random.default_rng(np.random.SeedSequence([spec.seed, i]))
        values = {v.key: value for v, value in zip(grid_keys, grid[i % len(grid)])}
        values.update({v.key: _draw(v, rng) for v in random_keys})
        doc = copy.deepcopy(spec.scenario)
        for key, value in values.items():
            _set(doc, key, value, f"{spec.source}: run {i}")
        seed = int(rng.integers(SEED_BOUND))
        doc["seed"] = seed
        out.append(RunSpec(i, seed, values, doc))
    return out


def validated(spec: CampaignSpec, runs: list[RunSpec]) -> list[Scenario]:
    """Each run's scenario, built and checked; the first bad one is a one-line ConfigError
    naming the run."""
    scenarios = []
    for run in runs:
        try:
            scenarios.append(scenario_from_mapping(run.scenario, f"run {run.index}",
                                                   spec.base_dir))
        except ConfigError as exc:
            raise ConfigError(f"{spec.source}: {exc}") from None
    return scenarios
