"""``iiwa-mj render``: the GIFs, stills and plots of a run saved by ``iiwa-mj run --out``."""

from __future__ import annotations

import argparse
from pathlib import Path

from iiwa_mj.cli.options import Subparsers, add_media_options, add_overwrite, media_options
from iiwa_mj.cli.output import ProgressBar
from iiwa_mj.out_dir import check_out_dir
from iiwa_mj.view.media import MEDIA_FILES, write_run_media


def add_parser(sub: Subparsers) -> None:
    """Adds the command to the subcommands ``sub``."""
    render = sub.add_parser(
        "render",
        help="render a run saved by 'iiwa-mj run --out'",
        description="Write the GIFs, stills and plots of a saved run (record.npz + summary.json).",
    )
    render.add_argument("run_dir", type=Path, metavar="RUN_DIR", help="folder written by 'iiwa-mj run --out'")
    render.add_argument("--out", type=Path, default=None, metavar="DIR", help="output folder (default RUN_DIR)")
    add_overwrite(render, "media")
    add_media_options(render)


def execute(args: argparse.Namespace) -> int:
    """``iiwa-mj render``: a saved run's media written (into the run's folder unless ``--out``), a path a line."""
    out = args.out if args.out is not None else args.run_dir
    check_out_dir(out, overwrite=args.overwrite, holds=MEDIA_FILES, what="media")
    result = write_run_media(args.run_dir, args.out, options=media_options(args), progress=ProgressBar())
    for path in result.files:
        print(path)
    return 0
