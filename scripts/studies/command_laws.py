"""Compare two command laws on the report's goals: integrated ``q_cmd += dq`` vs ``q_measured + dq``.

The loop, the QP and its solver are the package's (:class:`iiwa_mj.sim.loop.ClosedLoop`);
only what is sent to the position servos differs (``RunConfig.command_law``).
Run: ``python scripts/studies/command_laws.py``.
"""

from __future__ import annotations

import argparse

from iiwa_mj.arm.loader import load_model
from iiwa_mj.sim.config import RunConfig
from iiwa_mj.sim.loop import ClosedLoop
from iiwa_mj.sim.scenarios import CLOSE_GOAL, FAR_GOAL

RATE_HZ = 500
SECONDS = 10.0


def final_error(goal: tuple[float, float, float], law: str) -> float:
    """The true tip's distance to ``goal`` [m] after ``SECONDS`` of control under ``law``, fixture off."""
    config = RunConfig(goal=goal, rate_hz=RATE_HZ, max_time_s=SECONDS, fixture="none", command_law=law)
    loop = ClosedLoop(config, load_model(), stop=False)
    loop.run()
    return loop.error


def main() -> None:
    argparse.ArgumentParser(description=__doc__.splitlines()[0]).parse_args()
    print(f"tip error after {SECONDS:g} s at {RATE_HZ} Hz, position objective (r = 0), fixture off")
    print(f"{'goal':<18} {'q_cmd += dq [mm]':>17} {'q_meas + dq [mm]':>17}")
    for goal in (CLOSE_GOAL, FAR_GOAL):
        integrated, measured = final_error(goal, "integrated"), final_error(goal, "measured")
        print(f"{str(goal):<18} {1e3 * integrated:>17.6f} {1e3 * measured:>17.1f}")


if __name__ == "__main__":
    main()
