"""The command line the campaign reproductions share (actuators.py, pickup.py): fly a
campaign file for some controllers on the same draws, summarise, and write the results
page or print the summary as JSON."""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path
from typing import Callable

from sitl_plant.campaign.spec import load_campaign


def campaign_main(description: str, campaign: Path, out: Path, controllers: tuple[str, ...],
                  fly: Callable, summary: Callable, markdown: Callable) -> int:
    """Parse ``--campaign --runs --workers --controllers --json --out``, fly each controller
    with ``fly(spec, controller, runs, workers)``, and write ``markdown(summary(rows),
    campaign name)`` to ``out`` (or print the summary with ``--json``)."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--campaign", default=str(campaign))
    parser.add_argument("--runs", type=int, default=None, help="the first N runs only")
    parser.add_argument("--workers", type=int, default=None)
    parser.add_argument("--controllers", default=",".join(controllers))
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--out", default=str(out))
    args = parser.parse_args()
    logging.basicConfig(level=logging.ERROR)
    spec = load_campaign(args.campaign)
    rows_by = {c: fly(spec, c, args.runs, args.workers) for c in args.controllers.split(",")}
    s = summary(rows_by)
    if args.json:
        json.dump(s, sys.stdout, indent=1)
        print()
    else:
        Path(args.out).write_text(markdown(s, Path(args.campaign).name))
        print(f"wrote {args.out}")
    return 0


def failures_section(summary: dict, detail: Callable[[dict], str]) -> list[str]:
    """The results page's "Failures" section: per controller the count, then each failed run
    with its airframe, status and ``detail(failure)`` (what the campaign varied for it)."""
    lines = ["", "## Failures", ""]
    for ctl, v in summary.items():
        lines.append(f"- **{ctl}**: {len(v['failures'])}" + (":" if v["failures"] else ""))
        for f in v["failures"]:
            lines.append(f"  - run {f['run']} ({f['airframe']}, {f['status']}): {detail(f)}")
    return lines
