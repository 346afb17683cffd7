"""The import rules of docs/architecture.md, checked on the source (``ast``: every import,
at the top of a module or inside a function), so that the layering cannot rot silently; and
what one program loads at start."""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# What may be imported where. A module matches the most specific rule (longest prefix).
PURE = {"socket", "asyncio", "selectors", "threading", "subprocess", "serial", "time",
        "datetime", "signal", "pymavlink", "companion.daemon", "companion.mavlink",
        "sitl_plant", "mission", "tools", "robot_arm"}
LIBRARY = {"socket", "asyncio", "selectors", "threading", "subprocess", "serial", "signal",
           "companion.daemon", "sitl_plant", "mission", "tools", "robot_arm"}
RULES = {
    # The laws: no I/O, no clock, no knowledge of who calls them.
    "companion.control": PURE,
    "companion.estimation": PURE,
    "companion.geometry": PURE,
    "companion.allocation": PURE,
    "companion.types": PURE,
    # The rest of the library: may read files (configuration, logs), never a socket.
    "companion": LIBRARY,
    # The daemon: everything of the library, nothing of the simulator or the mission tool.
    "companion.daemon": {"sitl_plant", "mission", "tools", "robot_arm"},
    "companion.cli": {"sitl_plant", "mission", "tools", "robot_arm"},
    # What every program does alike, its end on SIGINT / SIGTERM among it.
    "companion.cli_support": {"sitl_plant", "mission", "tools", "robot_arm"},
    "companion.__main__": {"sitl_plant", "mission", "tools", "robot_arm"},
    # The simulator stands on the library, never on the daemon or the mission tool.
    "sitl_plant": {"companion.daemon", "mission", "tools", "robot_arm"},
    # The mission tool talks to the daemon over its API and starts the simulator as processes.
    "mission": {"companion.daemon", "sitl_plant", "tools", "robot_arm"},
    # The robot-arm seeds stand apart: their laws pure, their simulation on the library only.
    "robot_arm.control": PURE - {"robot_arm"},
    "robot_arm": {"companion.daemon", "sitl_plant", "mission", "tools"},
}
ALLOWED = {("mission", "sitl_plant.launch")}  # mission fly --sim starts the processes


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), str(path))
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.add(node.module)
    return found


def rule_for(module: str) -> tuple[str, set[str]]:
    matches = [p for p in RULES if module == p or module.startswith(p + ".")]
    prefix = max(matches, key=len)
    return prefix, RULES[prefix]


def forbidden(name: str, banned: set[str]) -> bool:
    return any(name == b or name.startswith(b + ".") for b in banned)


PACKAGES = ("companion", "sitl_plant", "mission", "robot_arm")
MODULES = sorted(p for package in PACKAGES
                 for p in (ROOT / package).rglob("*.py"))


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(ROOT)))
def test_imports_follow_the_layers(path):
    module = module_name(path)
    prefix, banned = rule_for(module)
    bad = sorted(name for name in imports(path) if forbidden(name, banned)
                 and (prefix, name) not in ALLOWED)
    assert not bad, f"{module} ({prefix} layer) imports {', '.join(bad)}"


def test_the_laws_open_no_files():
    """Nothing under control/ or estimation/ calls open() (or reads a clock: the imports above)."""
    for package in ("control", "estimation"):
        for path in (ROOT / "companion" / package).rglob("*.py"):
            tree = ast.parse(path.read_text(), str(path))
            calls = [n for n in ast.walk(tree) if isinstance(n, ast.Call)
                     and isinstance(n.func, ast.Name) and n.func.id == "open"]
            assert not calls, f"{path.relative_to(ROOT)} opens a file"


def test_every_module_has_a_rule():
    assert all(rule_for(module_name(p)) for p in MODULES)


def test_the_plants_physics_stands_on_geometry_and_types_only():
    """The truth model must not share code with what it tests (the controllers, estimators,
    mixer): a bug in one would hide in the other."""
    for path in (ROOT / "sitl_plant" / "physics").rglob("*.py"):
        ours = {n for n in imports(path) if n.startswith("companion")}
        assert ours <= {"companion.geometry", "companion.types"}, (path.name, ours)


def test_the_daemons_module_list_in_docs_architecture_is_the_tree():
    """docs/architecture.md lists companion/daemon/ file by file: a module added or removed
    without the list is a reader sent to the wrong place."""
    text = (ROOT / "docs" / "architecture.md").read_text()
    block = text.split("```\ncompanion/daemon/\n", 1)[1].split("```", 1)[0]
    listed = {line.split()[0] for line in block.splitlines() if line.strip()}
    tree = {p.name for p in (ROOT / "companion" / "daemon").glob("*.py")}
    assert listed == tree, (f"only listed: {sorted(listed - tree)}; "
                            f"only in the tree: {sorted(tree - listed)}")


def listed_paths(block: str) -> set[str]:
    """The paths of docs/architecture.md's tree: the first column of the lines indented at
    most two spaces (a description runs on in deeper ones). Names after a comma are in the
    folder of the first; an indented line continues a list that ended with a comma, or else
    lists what is inside the folder named above it."""
    paths: set[str] = set()
    base = inside = ""
    continued = False
    for line in block.splitlines():
        if not line.strip() or len(line) - len(line.lstrip()) > 2:
            continue
        column = re.split(r"\s{2,}", line.strip())[0]
        names = [n.strip() for n in column.split(",") if n.strip()]
        if not line.startswith(" "):
            base = names[0].rstrip("/").rpartition("/")[0]
            base = base + "/" if base else ""
            if names[-1].endswith("/"):
                inside = base + names[-1] if "/" not in names[-1].rstrip("/") else names[-1]
        folder = base if not line.startswith(" ") or continued else inside
        for name in names:
            path = name if "/" in name.rstrip("/") else folder + name
            paths.add(path.rstrip("/"))
        continued = column.endswith(",")
    return paths


def test_the_tree_in_docs_architecture_is_the_tree():
    """docs/architecture.md's tree names every module and package at the top of the three
    programs' packages, and nothing that is not there: a reader looking for where a job
    lives is sent to a file that exists."""
    text = (ROOT / "docs" / "architecture.md").read_text()
    block = text.split("## The tree", 1)[1].split("```", 2)[1]
    listed = listed_paths(block)
    missing = [f"{p.parent.name}/{p.name}" for pkg in PACKAGES
               for p in sorted((ROOT / pkg).iterdir())
               if (p.suffix == ".py" and p.stem not in ("__init__", "__main__"))
               or (p.is_dir() and (p / "__init__.py").exists())
               if f"{pkg}/{p.name}".removesuffix("/") not in listed]
    assert not missing, f"in the tree, not in docs/architecture.md: {missing}"
    absent = sorted(p for p in listed if not (ROOT / p).exists())
    assert not absent, f"in docs/architecture.md, not in the tree: {absent}"


def test_the_served_vehicle_loads_no_controller():
    """``sitl-plant serve`` without a scenario imports neither the controllers it exists to
    test nor the scenario code (the events it applies live in sitl_plant.physics.events)."""
    code = ("import sys, sitl_plant.cli, sitl_plant.serve; "
            "print(sorted(m for m in sys.modules if m.startswith(('companion.control', "
            "'sitl_plant.harness'))))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=ROOT).stdout
    assert out.strip() == "[]"
