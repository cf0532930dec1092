"""Track goals that move: the circle at four speeds and three rates, a figure-eight, a circle too fast for the
joints, waypoints from a file and a trajectory with a pause; one table row each.

Every run starts with the tip at rest on the path's first point (``start_on_trajectory``), collision rows on.
The tracking figures are the summary's, from ``--track-from`` (0.5 s) to the trajectory's end. The table is
docs/moving-goals.md's "As measured".

Run: ``python scripts/studies/moving_goals.py`` (about a minute on 2 cores).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from iiwa_mj.sim.config import RunConfig
from iiwa_mj.sim.simulate import RunResult, simulate, start_on_trajectory
from iiwa_mj.sim.trajectory import TrajectorySpec

ROOT = Path(__file__).resolve().parents[2]
PAUSE = TrajectorySpec.from_waypoints(
    [0.0, 1.0, 3.0, 4.0], [[0.5, 0.0, 0.5], [0.5, 0.08, 0.5], [0.5, 0.08, 0.5], [0.5, 0.08, 0.58]]
)


def _cases() -> list[tuple[str, int, TrajectorySpec]]:
    circle = {"center": (0.5, 0.0, 0.5), "size": 0.1, "normal": (1.0, 0.0, 0.0)}
    cases = [
        (f"circle {v:g} m/s", 500, TrajectorySpec.named("circle", speed=v, **circle)) for v in (0.05, 0.1, 0.2, 0.4)
    ]
    cases += [
        (f"circle 0.1 m/s @ {hz} Hz", hz, TrajectorySpec.named("circle", speed=0.1, **circle)) for hz in (200, 1000)
    ]
    cases += [(f"eight {v:g} m/s", 500, TrajectorySpec.named("eight", speed=v, **circle)) for v in (0.1, 0.2)]
    cases.append(("circle 2 m/s (slowed)", 500, TrajectorySpec.named("circle", speed=2.0, **circle)))
    cases.append(("examples/waypoints.csv", 500, TrajectorySpec.from_file(ROOT / "examples" / "waypoints.csv")))
    cases.append(("waypoints, 2 s pause", 500, PAUSE))
    return cases


def _row(name: str, rate: int, result: RunResult) -> str:
    s = result.summary
    return (
        f"| {name} | {rate} | {1e3 * s.tracking_rms_m:.3f} | {1e3 * s.tracking_p95_m:.3f} | "
        f"{1e3 * s.tracking_max_m:.3f} | {1e3 * s.tracking_lag_s:.2f} | {s.tracking_outside_ticks} | "
        f"{s.time_scale_min:.3f} | {s.time_delay_s:.3f} | {s.min_limit_margin_rad:.3f} | {s.max_speed_ratio:.3f} | "
        f"{s.status} at {s.sim_time_s:.2f} s | {s.recoveries} |"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.parse_args()
    print(
        "| trajectory | Hz | RMS [mm] | p95 [mm] | max [mm] | lag [ms] | outside 3 mm | time scale min | delay [s] "
        "| min limit margin [rad] | max speed ratio | ended | recoveries |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|---:|")
    for name, rate, spec in _cases():
        result = simulate(start_on_trajectory(RunConfig(trajectory=spec, rate_hz=rate)))
        print(_row(name, rate, result), flush=True)


if __name__ == "__main__":
    main()
