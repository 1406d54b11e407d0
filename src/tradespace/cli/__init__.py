"""The ``tradespace`` command line: parsing, printing and exit codes; the work is in the package.

Every user mistake (a malformed number, e ≥ 1, an unknown option, a horizon the model cannot
see) ends in one line on stderr and exit code 2: argparse's own errors, and every
:class:`tradespace.errors.TradespaceError` the package raises. A traceback means a bug in
tradespace, never in the input.

One module a command (:mod:`.dataset` holds its three actions), each with ``add_parser(sub)``
beside its handler; :mod:`.args` holds the argparse types and the options several commands share,
:mod:`.common` what their handlers share, :mod:`.signals` how a command ends. The handlers import
the package's heavy modules (torch, numba, matplotlib) when they run, so ``tradespace --help`` is quick.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import threading
from collections.abc import Sequence
from typing import NoReturn

from tradespace import __version__
from tradespace.cli import dataset, drift, evaluate, export, pareto, solve, sweep, train, verify
from tradespace.cli.args import (
    EXIT_USAGE,
    CliError,
    Parser,
    hours,
    non_negative_int,
    number,
    parse_elements,
    parse_floats,
    positive,
)
from tradespace.cli.signals import Stopped, end, on_signal, stop_message
from tradespace.errors import TradespaceError

__all__ = [
    "EXIT_USAGE",
    "CliError",
    "build_parser",
    "entry",
    "hours",
    "main",
    "non_negative_int",
    "number",
    "parse_elements",
    "parse_floats",
    "positive",
]

COMMANDS = (
    drift,
    solve,
    dataset,
    train,
    pareto,
    sweep,
    evaluate,
    export,
    verify,
)  # in the order --help lists them


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(
        prog="tradespace",
        description=(
            "Rendezvous tradespace exploration: passively safe trajectories, Δv against flight time. "
            "Units: inputs state their units in each option's help; SI inside."
        ),
    )
    parser.add_argument("--version", action="version", version=f"tradespace {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    for command in COMMANDS:
        command.add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run one command. Exit codes: 0 done; 1 the command's own negative answer (verify: not safe)
    or a closed output pipe; 2 a user error, one line on stderr (bad input, an unusable file, an
    output that cannot be written: full disk, read-only, another process's directory); 130/143
    interrupted by SIGINT/SIGTERM, finished work kept."""
    in_main_thread = threading.current_thread() is threading.main_thread()
    if in_main_thread:
        previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    args = argparse.Namespace()  # a signal may arrive while the options are parsed
    try:
        try:
            parser = build_parser()
            args = parser.parse_args(argv)
            if args.command is None:
                parser.print_help()
                return 0
            code = int(args.func(args) or 0)
            sys.stdout.flush()  # a closed pipe shows here, not in the interpreter's shutdown
            return code
        except TradespaceError as exc:
            print(f"tradespace: error: {exc}", file=sys.stderr)
            return EXIT_USAGE
        except BrokenPipeError:  # the reader went away (`tradespace sweep | head`): stop quietly
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
            return 1
        except Stopped as exc:
            print(stop_message(args, exc.signum), file=sys.stderr)
            if (
                argv is None
            ):  # a process of its own (the console script, python -m): leave at once, nothing left behind
                end(128 + exc.signum)
            return 128 + exc.signum
        except KeyboardInterrupt:  # raised by the code itself (tests), not by a signal
            print(stop_message(args, signal.SIGINT), file=sys.stderr)
            return 130
    finally:
        if in_main_thread:
            for sig, handler in previous.items():
                signal.signal(sig, handler)


def entry() -> NoReturn:
    """The ``tradespace`` command: :func:`main`, then leave at once (:func:`.signals.end`). By the time
    main returns every file is written and closed and every pool ended; the interpreter's own shutdown
    would then spend ≈ 0.5 s here tearing down torch, numba and matplotlib, for nothing the user sees."""
    end(main())
