"""Hold the tip at the goal under measurement noise and pushes, with and without the 3 mm fixture.

Starts at the pose where A-close converged (tip at the goal, at rest) and
reports the largest true tip error. Pushes act on the last link for
--duration seconds from 0.5 s; a push is held when the tip never leaves 3 mm.
The largest push held is the largest force F such that every force up to F
(in steps of --step newtons) is held. Also times OSQP per tick for fixture
grids 4x4, 8x8 and 12x12 on the four scenarios.

Run: ``python scripts/studies/disturbances.py`` (a few minutes on 2 cores).
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from iiwa_mj.arm.loader import load_model
from iiwa_mj.control.fixture import CAPTURE_RADIUS_M
from iiwa_mj.sim.config import Push
from iiwa_mj.sim.scenarios import SCENARIOS, scenario
from iiwa_mj.sim.simulate import simulate

DIRECTIONS = {"+x": (1, 0, 0), "-x": (-1, 0, 0), "+y": (0, 1, 0), "-y": (0, -1, 0), "+z": (0, 0, 1), "-z": (0, 0, -1)}
FIXTURES = ("sphere", "none")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--step", type=float, default=5.0, help="force step of the search [N] (default 5)")
    parser.add_argument("--max-force", type=float, default=200.0, help="largest force tried [N] (default 200)")
    parser.add_argument("--duration", type=float, default=0.1, help="push duration [s] (default 0.1)")
    args = parser.parse_args()

    arm = load_model()
    base = scenario("A-close")
    hold = tuple(simulate(base.config(), arm).record.final_q)

    def worst(fixture: str, **kw: object) -> tuple[float, int]:
        result = simulate(base.config(q0=hold, fixture=fixture, **kw), arm)
        return float(result.record.errors_with_final().max()), result.summary.fixture_slack_ticks

    print("holding at A-close's goal; worst true tip error [mm]")
    for fixture in FIXTURES:
        err, gave = worst(fixture, noise_m=3e-4, max_time_s=10.0)
        print(f"  noise 0.3 mm, 10 s, fixture {fixture:<6}: {1e3 * err:.3f}  (fixture gave {gave} ticks)")
    for fixture in FIXTURES:
        row = []
        for d in DIRECTIONS.values():
            push = Push(force=tuple(10.0 * np.array(d)), start_s=0.5, duration_s=args.duration)
            row.append(1e3 * worst(fixture, push=push, max_time_s=2.0)[0])
        cells = "  ".join(f"{k} {v:.3f}" for k, v in zip(DIRECTIONS, row, strict=True))
        print(f"  10 N pushes, fixture {fixture:<6}: {cells}")

    print(f"largest push held ({args.duration * 1e3:g} ms on link7, tip within 3 mm), by direction [N]")
    forces = np.arange(args.step, args.max_force + 1e-9, args.step)
    for fixture in FIXTURES:
        held = {}
        for name, d in DIRECTIONS.items():
            held[name] = 0.0
            for force in forces:
                push = Push(force=tuple(force * np.array(d)), start_s=0.5, duration_s=args.duration)
                err, gave = worst(fixture, push=push, max_time_s=2.0)
                if err > CAPTURE_RADIUS_M:
                    break
                held[name] = float(force)
            print(f"  fixture {fixture:<6} {name}: {held[name]:g}", file=sys.stderr, flush=True)
        cells = "  ".join(f"{k} {v:g}" for k, v in held.items())
        print(f"  fixture {fixture:<6}: {cells}  -> every direction: {min(held.values()):g} N")

    print("OSQP per tick on the four scenarios at 500 Hz (OSQP's own solve time) [us]")
    for label, fixture, grid in (
        ("none", "none", (8, 8)),
        ("4x4", "sphere", (4, 4)),
        ("8x8", "sphere", (8, 8)),
        ("12x12", "sphere", (12, 12)),
    ):
        times, iters, converged = [], [], 0
        for s in SCENARIOS:
            result = simulate(s.config(fixture=fixture, fixture_grid=grid), arm)
            times.append(result.record.solve_time_s)
            iters.append(result.record.iterations)
            converged += result.summary.converged
        t = 1e6 * np.concatenate(times)
        it = np.concatenate(iters)
        print(
            f"  {label:<6} p50 {np.percentile(t, 50):6.1f}  p99 {np.percentile(t, 99):6.1f}  max {t.max():7.1f}  "
            f"iterations mean {it.mean():5.1f} p99 {np.percentile(it, 99):5.0f}  converged {converged}/4"
        )


if __name__ == "__main__":
    main()
