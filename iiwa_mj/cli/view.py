"""``iiwa-mj view``: the MuJoCo viewer on a live run; Ctrl + right-drag moves the goal and the arm follows in real time.

The library side is :func:`iiwa_mj.view.live.view_live`; this module reads the
flags into a :class:`~iiwa_mj.sim.config.RunConfig`, runs it, and prints one
line (or ``--json``) at the end. :func:`view_config` is what another command
calls to show its run in the viewer (``run --view``).
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import signal
from collections.abc import Iterator
from types import FrameType

from iiwa_mj.arm.kinematics import tip_at
from iiwa_mj.arm.loader import arm_limits
from iiwa_mj.cli.goal_options import add_orientation_options, orientation_fields
from iiwa_mj.cli.options import Subparsers, add_arm_options, add_controller_options, arm_spec, controller_overrides
from iiwa_mj.cli.output import fmt_mm, json_ready
from iiwa_mj.sim.config import DEFAULT_MAX_TIME_S, RunConfig
from iiwa_mj.sim.realtime import Pacer
from iiwa_mj.view.live import GoalScript, LiveSummary, view_live


def add_parser(sub: Subparsers) -> None:
    """Adds the command to the subcommands ``sub``."""
    view = sub.add_parser(
        "view",
        help="the MuJoCo viewer: drag the goal (Ctrl + right-drag), the arm follows in real time",
        description="Open the MuJoCo viewer on the arm, paced to real time, its goal the red marker: Ctrl + "
        "right-drag moves it and the tip follows (the 3 mm fixture, the collision rows and every limit on). "
        "Runs until the window is closed, or for --max-time. Needs a display: set DISPLAY, or run it under "
        "xvfb-run (see docs/viewer.md).",
        conflict_handler="resolve",  # --max-time below replaces the controller options' own
    )
    view.add_argument(
        "--goal",
        type=float,
        nargs=3,
        default=None,
        metavar=("X", "Y", "Z"),
        help="where the goal marker starts [m] (default: the tip at the start pose, the arm at rest on it)",
    )
    add_orientation_options(view)
    view.add_argument("--r", type=float, default=0.0, help="axis weight [m^2/rad^2]; 0 = position only (default 0)")
    view.add_argument(
        "--tip",
        type=float,
        nargs=3,
        default=None,
        metavar=("X", "Y", "Z"),
        help="tool tip in the control site's frame [m] (default: the arm's own, 0 0 0.1 on the iiwa)",
    )
    view.add_argument(
        "--q0", type=float, nargs="+", metavar="Q", default=None, help="start pose [rad], one per arm joint"
    )
    add_controller_options(view)
    view.add_argument(
        "--max-time",
        type=float,
        default=None,
        metavar="S",
        help="exit after S seconds of the run (simulated time, paced to the wall clock; default: run until the "
        "window is closed)",
    )
    add_arm_options(view)


def config_from_args(args: argparse.Namespace) -> RunConfig:
    """The run the flags ask for; with no ``--goal``, the goal at the start pose's tip (the arm is loaded for it)."""
    spec = arm_spec(args)
    fields = dict(controller_overrides(args), max_time_s=DEFAULT_MAX_TIME_S)  # the viewer's --max-time is its own
    config = RunConfig(
        goal=tuple(args.goal) if args.goal is not None else arm_limits(spec).shoulder,  # a goal any arm takes
        r=args.r,
        arm=spec,
        tip_offset=None if args.tip is None else tuple(args.tip),
        q0=None if args.q0 is None else tuple(args.q0),
        **orientation_fields(args),
        **fields,  # type: ignore[arg-type]
    )
    if args.goal is None:
        config = dataclasses.replace(config, goal=tuple(float(x) for x in tip_at(config.load_arm(), config.q0)))
    return config


def execute(args: argparse.Namespace) -> int:
    """``iiwa-mj view``: the viewer until its window is closed (or ``--max-time``), then one line."""
    return view_config(config_from_args(args), max_time_s=args.max_time, as_json=args.json)


def view_config(
    config: RunConfig, *, max_time_s: float | None = None, as_json: bool = False, script: GoalScript | None = None
) -> int:
    """Shows ``config``'s run in the MuJoCo viewer, in real time, and prints how it went; returns the exit status.

    A fixed goal becomes the marker the user drags (it starts at ``config.goal``); a trajectory
    (``run --view --path ...``) moves the marker itself. Ctrl-C ends the run as closing the window
    does (status 'stopped'); a second Ctrl-C interrupts at once.

    Args:
        config: The run.
        max_time_s: The run ends this long after its start (after a trajectory's end) [s]; None: when the
            window is closed.
        as_json: Print the summary as JSON rather than one line.
        script: A test hook, off by default (:func:`iiwa_mj.view.live.view_live`).

    Raises:
        NoDisplayError: If no window can be opened here (the CLI's one line, exit 2).
    """
    goal = config.goal_source() if config.trajectory is not None else None
    pacer = Pacer(config.rate_hz)
    with _halt_on_sigint(pacer):
        summary = view_live(config, goal=goal, max_time_s=max_time_s, pacer=pacer, script=script)
    if as_json:
        print(json.dumps(json_ready(summary.to_dict())))
    else:
        print(summary_line(summary))
    return 0


def summary_line(summary: LiveSummary) -> str:
    """The one line ``iiwa-mj view`` ends with."""
    figures = summary.realtime
    goal = ", ".join(f"{x:.3f}" for x in summary.goal)
    return (
        f"{summary.status} after {summary.sim_time_s:.2f} s ({summary.ticks} ticks, {summary.frames} frames): "
        f"error {fmt_mm(summary.final_error_m, 2)} mm at the goal ({goal}) m, {summary.held_ticks} held; real time: "
        f"lateness p99 {1e6 * figures['lateness_p99_s']:.0f} us, {figures['deadline_misses']} deadline misses, "
        f"{figures['dropped_slots']} slots dropped"
    )


@contextlib.contextmanager
def _halt_on_sigint(pacer: Pacer) -> Iterator[None]:
    """While in it, the first Ctrl-C halts the pacer (the run ends 'stopped'); the next one interrupts."""
    previous = signal.getsignal(signal.SIGINT)

    def halt(signum: int, frame: FrameType | None) -> None:
        pacer.halt = True
        signal.signal(signal.SIGINT, previous)

    try:
        signal.signal(signal.SIGINT, halt)
    except ValueError:  # not the main thread: Ctrl-C stays as it was
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
