"""Soak: a million control ticks with the goal moving every few seconds; limits, fixture, holds, memory, worst tick.

The command line of :func:`iiwa_mj.sim.soak.soak`: the package's closed loop
on the built-in iiwa, a new random goal (fixed seed) every ``--goal-period``
seconds, every tick checked (limit and fixture violations, holds by reason,
the controller's tick time) and memory sampled after the first goal and at the
end. See docs/errors.md ("The soak").

    python scripts/studies/soak.py                    # 10^6 ticks at 1 kHz, 1000 s simulated (about a minute)
    python scripts/studies/soak.py --no-collisions    # the bare controller
    python scripts/studies/soak.py --ticks 20000      # a quick one (the test suite runs this size)

Exits 1 if a command broke a joint limit or a speed limit.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from collections.abc import Sequence

from iiwa_mj.sim.config import FIXTURE_KINDS
from iiwa_mj.sim.soak import DEFAULT_GOAL_PERIOD_S, DEFAULT_RATE_HZ, DEFAULT_TICKS, SoakReport, soak


def main(argv: Sequence[str] | None = None) -> SoakReport:
    """Runs the soak and prints its report (or JSON with ``--json``).

    Returns:
        The report.
    """
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ticks", type=int, default=DEFAULT_TICKS, help=f"control ticks (default {DEFAULT_TICKS})")
    parser.add_argument(
        "--rate", type=int, default=DEFAULT_RATE_HZ, help=f"control rate [Hz] (default {DEFAULT_RATE_HZ})"
    )
    parser.add_argument(
        "--goal-period",
        type=float,
        default=DEFAULT_GOAL_PERIOD_S,
        metavar="S",
        help=f"the goal moves this often [s] (default {DEFAULT_GOAL_PERIOD_S:g})",
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the goals (default 0)")
    parser.add_argument("--r", type=float, default=0.0, help="axis weight (default 0)")
    parser.add_argument("--fixture", choices=FIXTURE_KINDS, default="sphere", help="virtual fixture")
    parser.add_argument(
        "--collisions",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="with the collision rows, as a run has them (default on; --no-collisions: the bare controller)",
    )
    parser.add_argument("--json", action="store_true", help="print the report as JSON")
    args = parser.parse_args(argv)
    report = soak(args.ticks, args.rate, args.goal_period, args.seed, args.r, args.fixture, args.collisions)
    if args.json:
        print(json.dumps(dataclasses.asdict(report)))
    else:
        print("\n".join(report.lines()))
    return report


if __name__ == "__main__":
    sys.exit(0 if main().limit_violations == 0 else 1)
