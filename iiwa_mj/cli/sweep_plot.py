"""``iiwa-mj sweep-plot``: a sweep's figures drawn from its results.csv, and its summary table printed."""

from __future__ import annotations

import argparse
from pathlib import Path

from iiwa_mj.cli.options import Subparsers


def add_parser(sub: Subparsers) -> None:
    """Adds the command to the subcommands ``sub``."""
    plot = sub.add_parser(
        "sweep-plot",
        help="draw a sweep's figures",
        description="Draw the figures of a sweep (workspace maps of the outcome, success against each swept "
        "parameter, r = 0 against r = 1) from DIR/results.csv into DIR/plots/, and print its summary table.",
    )
    plot.add_argument("sweep_dir", type=Path, metavar="DIR", help="a folder written by 'iiwa-mj sweep --out'")
    plot.add_argument("--out", type=Path, default=None, metavar="PLOTS", help="where the PNGs go (default DIR/plots)")


def print_plots(sweep_dir: Path, out: Path | None) -> None:
    """Draws a sweep's figures (into ``out``, else ``sweep_dir/plots``), then prints each PNG and the summary table."""
    from iiwa_mj.sweep.plots.results import load_results  # here: every other command starts without them
    from iiwa_mj.sweep.plots.stats import summary_table
    from iiwa_mj.sweep.plots.write import plot_sweep

    for path in plot_sweep(sweep_dir, out):
        print(path)
    print(summary_table(load_results(sweep_dir)))


def execute(args: argparse.Namespace) -> int:
    """``iiwa-mj sweep-plot``: a sweep's figures drawn and its summary table printed."""
    print_plots(args.sweep_dir, args.out)
    return 0
