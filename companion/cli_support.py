"""What every command-line program of the project does the same way.

Bad input (a configuration error, an unreadable file, an invalid value) is one line on
stderr naming what and where, with exit status 2 and no traceback unless ``--debug``;
Ctrl-C exits 130. Only CLIs call this (libraries raise, they never print or exit).
"""

from __future__ import annotations

import argparse
import asyncio
import logging
import signal
import sys
from typing import Callable

from companion.config import ConfigError

EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130


def run_command(prog: str, parser: argparse.ArgumentParser, argv: list[str] | None,
                bad_input: tuple[type[BaseException], ...] = (ConfigError, ValueError, OSError)
                ) -> int:
    """Parse ``argv``, configure logging and call ``args.func(args)``.

    ``--debug`` is accepted before or after the subcommand.
    """
    parser.add_argument("--debug", action="store_true", help="show tracebacks and debug logs")
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                sub.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                                 help="show tracebacks and debug logs")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    for name in ("companion", "sitl_plant", "mission"):  # only our own loggers get chatty
        logging.getLogger(name).setLevel(logging.DEBUG if args.debug else logging.INFO)
    func: Callable[[argparse.Namespace], int] = args.func
    try:
        return func(args)
    except bad_input as exc:
        if args.debug:
            raise
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


def stop_on_signals(stop: Callable[[], None]) -> None:
    """Call ``stop`` on SIGINT and SIGTERM in the running event loop (a service's orderly
    end: logs closed, vehicle told). Where the loop cannot take signal handlers (not the
    main thread, as in the tests) the caller's own stop is the only way."""
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        try:
            loop.add_signal_handler(sig, stop)
        except (NotImplementedError, RuntimeError):  # not the main thread
            pass
