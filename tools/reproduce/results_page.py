"""What the seed reproductions share (seed000.py ... seed004.py, payload.py): their command line
(``--out``, the results folder; a simulated ``--duration`` or ``--json`` where they take one)
and the head of their results page (title, where the figures come from, the table)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Iterable, Sequence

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


def table_page(title: str, provenance: str, header: Sequence[str],
               rows: Iterable[Sequence]) -> list[str]:
    """The page's first lines: ``# title``, the provenance paragraph, the table."""
    return [f"# {title}", "", provenance, "", "| " + " | ".join(header) + " |",
            "|" + "---|" * len(header), *("| " + " | ".join(str(c) for c in row) + " |"
                                          for row in rows)]
