"""The ``iiwa-mj`` command line: the parser of every command (each in its own module), and :func:`main`, which
runs the one asked for and turns its errors into one line and an exit status.

The commands only wire library calls together and print their results; what
several of them share (the parser, options, exit codes, error lines) is in
:mod:`iiwa_mj.cli.options`.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
from collections.abc import Callable, Sequence
from typing import NamedTuple

from iiwa_mj._version import __version__
from iiwa_mj.cli import bench, demo, render, run, scenarios, serve, sweep, sweep_plot, view
from iiwa_mj.cli.options import (
    EXIT_BAD_INPUT,
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    Parser,
    Subparsers,
    error_line,
)
from iiwa_mj.errors import IiwaMjError, SimulationError, SolverError

__all__ = ["build_parser", "main"]


class Command(NamedTuple):
    """A command of ``iiwa-mj``: what adds its parser, and what runs it (returning the exit status)."""

    add_parser: Callable[[Subparsers], None]
    execute: Callable[[argparse.Namespace], int]


COMMANDS: dict[str, Command] = {
    "run": Command(run.add_parser, run.execute),
    "scenarios": Command(scenarios.add_parser, scenarios.execute),
    "demo": Command(demo.add_parser, demo.execute),
    "render": Command(render.add_parser, render.execute),
    "bench": Command(bench.add_parser, bench.execute),
    "sweep": Command(sweep.add_parser, sweep.execute),
    "sweep-plot": Command(sweep_plot.add_parser, sweep_plot.execute),
    "serve": Command(serve.add_parser, serve.execute),
    "view": Command(view.add_parser, view.execute),
}
"""Every command, in the order ``iiwa-mj --help`` lists them."""


def build_parser() -> argparse.ArgumentParser:
    """The parser of ``iiwa-mj`` and every command's."""
    parser = Parser(
        prog="iiwa-mj",
        description="Drive a simulated arm's tool tip to a goal with a per-tick OSQP increment: the KUKA LBR "
        "iiwa 14 built in, or any MuJoCo arm (--arm PROFILE, or --model PATH --site NAME --qdot-max V..).",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    parser.add_argument("-v", "--verbose", action="count", default=0, help="log progress to stderr (-vv: debug)")
    sub = parser.add_subparsers(dest="command", required=True)
    for command in COMMANDS.values():
        command.add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``iiwa-mj``; returns the exit status.

    Bad input prints one line on stderr naming the flag and what it accepts,
    writes nothing else, and returns 2 (``EXIT_BAD_INPUT``): malformed
    arguments (argparse's own checks), values the library refuses
    (:class:`InvalidInputError`) and the package's other input errors (a
    missing run folder, no GL backend) alike. A run that fails on its own (the
    physics diverged, :class:`SimulationError`; OSQP refused the problem,
    :class:`SolverError`) prints one line and returns 1 (``EXIT_FAILED``).
    """
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as done:  # --help, --version, or argparse's one-line error
        return int(done.code or 0) if not isinstance(done.code, str) else EXIT_BAD_INPUT
    level = [logging.WARNING, logging.INFO, logging.DEBUG][min(args.verbose, 2)]
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
    try:
        return COMMANDS[args.command].execute(args)
    except KeyboardInterrupt:
        print(
            "iiwa-mj: interrupted; what finished is kept (a sweep's journal: run the same command to resume)",
            file=sys.stderr,
        )
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        # The reader went away (`iiwa-mj run | head -3`): no traceback, and none at exit when Python
        # flushes stdout into the closed pipe (the recipe of Python's signal docs).
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return EXIT_FAILED
    except OSError as err:  # the disk full, a folder taken away: one line, no traceback
        print(f"iiwa-mj: error: {err}", file=sys.stderr)
        return EXIT_FAILED
    except IiwaMjError as err:
        print(error_line(err), file=sys.stderr)
        return EXIT_FAILED if isinstance(err, SimulationError | SolverError) else EXIT_BAD_INPUT
