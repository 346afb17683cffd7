"""The suite waits on events, not on the clock.

A test that sleeps a fixed time and then looks (``time.sleep(3.0)`` after a take-off) passes
when the machine keeps up and fails when it does not: the vehicle, the daemon and MAVProxy all
run late on a loaded 2-core machine. A wait is a loop on the event it needs (a line of output,
a message, a state) with a generous deadline, sleeping briefly between looks. This test flags
any ``sleep`` call in the tests outside a loop: a sleep that is not the pause of a polling or
pacing loop is a fixed wait.
"""

from __future__ import annotations

import ast
from pathlib import Path

TESTS = Path(__file__).resolve().parent
LOOPS = (ast.While, ast.For, ast.AsyncFor)


def _fixed_sleeps(source: str) -> list[int]:
    """Lines of ``*.sleep(...)`` calls with no loop around them in their function."""
    tree = ast.parse(source)
    parent = {child: node for node in ast.walk(tree) for child in ast.iter_child_nodes(node)}
    lines = []
    for node in ast.walk(tree):
        if not (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
                and node.func.attr == "sleep"):
            continue
        up = parent.get(node)
        while up is not None and not isinstance(up, LOOPS):
            up = parent.get(up)
        if up is None:
            lines.append(node.lineno)
    return lines


def test_no_test_waits_a_fixed_time():
    found = {path.name: lines for path in sorted(TESTS.glob("*.py"))
             if (lines := _fixed_sleeps(path.read_text()))}
    assert found == {}, f"fixed waits (file: lines): {found}"


def test_the_rule_tells_a_fixed_wait_from_a_polling_loop():
    fixed = "import time\ndef f():\n    time.sleep(3.0)\n    return look()\n"
    polling = ("import time\ndef f():\n    while not done():\n        time.sleep(0.05)\n")
    pacing = ("import asyncio\nasync def f():\n    for _ in range(9):\n"
              "        await asyncio.sleep(0.1)\n")
    assert _fixed_sleeps(fixed) == [3]
    assert _fixed_sleeps(polling) == [] and _fixed_sleeps(pacing) == []
