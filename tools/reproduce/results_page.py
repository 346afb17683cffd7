"""What the seed reproductions share (seed000.py ... seed004.py, payload.py): their command line
(``--out``, the results folder; a simulated ``--duration`` or ``--json`` where they take one),
their timing and closing report, and the head of their results page (title, where the figures
come from, the table)."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

RESULTS = Path(__file__).resolve().parents[2] / "docs" / "results"


def command_line(doc: str, name: str, duration_s: float | None = None,
                 json_option: bool = False) -> tuple[argparse.Namespace, Path]:
    """The parsed arguments and the figures' folder ``OUT/name`` (created)."""
    parser = argparse.ArgumentParser(description=doc.split("\n\n")[0])
    if duration_s is not None:
        parser.add_argument("--duration", type=float, default=duration_s)
    parser.add_argument("--out", type=Path, default=RESULTS)
    if json_option:
        parser.add_argument("--json", action="store_true",
                            help="print the figures as one JSON object")
    args = parser.parse_args()
    folder = args.out / name
    folder.mkdir(parents=True, exist_ok=True)
    return args, folder


def timed(reproduce: Callable[[], Any]) -> tuple[Any, float]:
    """What ``reproduce()`` returns and the wall time it took (s), for the page's footer."""
    start = time.perf_counter()
    result = reproduce()
    return result, time.perf_counter() - start


def report(args: argparse.Namespace, figures: dict, summary: str) -> None:
    """The figures as one JSON object with ``--json``, else the one-line summary."""
    print(json.dumps(figures) if args.json else summary)


def reproduction(doc: str, name: str, reproduce: Callable[[], Any],
                 publish: Callable[[Any, Path, float, Path], dict],
                 summary: Callable[[dict], str]) -> None:
    """The command of a reproduction that is one call (seed002.py, seed004.py): ``reproduce()``
    timed, then ``publish(result, figures folder, wall time, page)`` draws the plots, writes
    the page and returns the figures, printed as JSON with ``--json`` or summarised in one
    line (``summary(figures)``)."""
    args, folder = command_line(doc, name, json_option=True)
    result, wall = timed(reproduce)
    page = args.out / f"{name}.md"
    figures = publish(result, folder, wall, page)
    report(args, figures, f"{name}: {summary(figures)}; written {page}")


def figure_links(folder: str, *figures: tuple[str, str]) -> list[str]:
    """The page's image lines, ``![alt](folder/name.png)`` and a blank line for each
    ``(alt, name)``."""
    return [line for alt, name in figures for line in (f"![{alt}]({folder}/{name}.png)", "")]


def table_page(title: str, provenance: str, header: Sequence[str],
               rows: Iterable[Sequence]) -> list[str]:
    """The page's first lines: ``# title``, the provenance paragraph, the table."""
    return [f"# {title}", "", provenance, "", "| " + " | ".join(header) + " |",
            "|" + "---|" * len(header), *("| " + " | ".join(str(c) for c in row) + " |"
                                          for row in rows)]
