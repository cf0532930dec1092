"""``iiwa-mj demo``: the four scenarios and a figure-eight tracked, each one's run and media written."""

from __future__ import annotations

import argparse
from pathlib import Path

from iiwa_mj.cli.options import (
    RUN_FILES,
    Subparsers,
    add_arm_options,
    add_media_options,
    add_overwrite,
    arm_spec,
    media_options,
)
from iiwa_mj.cli.output import ProgressBar
from iiwa_mj.out_dir import check_out_dir
from iiwa_mj.sim.config import DEFAULT_RATE_HZ, RunConfig
from iiwa_mj.view.media import MEDIA_FILES, demo_folders, write_demo


def add_parser(sub: Subparsers) -> None:
    """Adds the command to the subcommands ``sub``."""
    demo = sub.add_parser(
        "demo",
        help="run the four scenarios and a figure-eight tracked, and write their media",
        description="Run A-close, A-far, B-close and B-far, and track a figure-eight (eight: 0.1 m each side of "
        "(0.5, 0, 0.5) in the plane x = 0.5, at 0.1 m/s, the tip starting on it), and write each one's run, GIFs, "
        "stills and plots under DIR/<name>/ (off-screen: EGL, else OSMesa).",
    )
    demo.add_argument("--out", type=Path, default=Path("media"), metavar="DIR", help="output folder (default media)")
    add_overwrite(demo, "runs and media")
    demo.add_argument(
        "--rate", type=int, default=DEFAULT_RATE_HZ, metavar="HZ", help=f"control rate [Hz] (default {DEFAULT_RATE_HZ})"
    )
    add_media_options(demo)
    add_arm_options(demo)


def execute(args: argparse.Namespace) -> int:
    """``iiwa-mj demo``: the scenarios' runs and media written under ``--out``, a line each."""
    options = media_options(args)
    arm = arm_spec(args)
    RunConfig(goal=(0.0, 0.0, 0.5), rate_hz=args.rate, arm=arm)  # checks the rate and the arm before any work
    check_out_dir(
        args.out,
        overwrite=args.overwrite,
        holds=(*RUN_FILES, *MEDIA_FILES),
        subfolders=demo_folders(),
        what="a run or its media",
    )
    results = write_demo(args.out, rate_hz=args.rate, options=options, progress=ProgressBar(), arm=arm)
    for result in results:
        sizes = ", ".join(f"{p.name} {p.stat().st_size / 1e6:.2f} MB" for p in result.files if p.suffix == ".gif")
        print(
            f"{result.out_dir}/: {result.frames} frames at {result.speedup:g}x ({sizes}), "
            f"rendered in {result.render_s + result.plot_s:.1f} s"
        )
    return 0
