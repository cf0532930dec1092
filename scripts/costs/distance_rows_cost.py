"""What one fill of the distance rows costs for the built-in iiwa's watched pairs.

The pairs are a run's (``separation.run_pairs``: the 42 default pairs less
the 13 proven apart). ``DistanceRows.fill`` asks ``mj_geomDistance`` only
for the pairs the joints' motion since their last measurement may have
brought within ``d_i``, and builds the rows of the pairs closer than ``d_i``
(an ``mj_jac`` for each moving side). Timed here, one fill at a time
(``perf_counter_ns``): at the report's start pose q0, ``--calls`` fills of
the same state (no motion: only the pairs within ``d_i`` are asked); then at
``--configs`` random configurations inside the joint limits whose arm stays
above the floor, one fill each (each a jump that has every pair asked).
Prints the median and 90th percentile [us] with the number of acting rows,
for ``d_i`` 0.05 and 0.1 m.

Run: ``python scripts/costs/distance_rows_cost.py [--calls N] [--configs N]``.
"""

from __future__ import annotations

import argparse
import time

import mujoco
import numpy as np

from iiwa_mj.arm.loader import load_model
from iiwa_mj.arm.spec import Q0
from iiwa_mj.control.collision.guard import DEFAULT_SAFETY_M
from iiwa_mj.control.collision.rows import DistanceRows
from iiwa_mj.control.collision.separation import run_pairs

SAFETY_M = DEFAULT_SAFETY_M
GAIN_M = 0.001  # xi: the fill's cost does not depend on it


def fill_us(rows: DistanceRows, data: mujoco.MjData) -> tuple[float, int]:
    """Wall time of one fill [us] and the rows that act."""
    started = time.perf_counter_ns()
    active = rows.fill(data)
    return (time.perf_counter_ns() - started) / 1e3, active


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=20000, help="fills at q0 (default 20000)")
    parser.add_argument("--configs", type=int, default=5000, help="random configurations (default 5000)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    args = parser.parse_args()

    arm = load_model()
    model = arm.model
    pairs = run_pairs(arm, SAFETY_M)[0]
    data = mujoco.MjData(model)
    kinds = {kind: sum(p.kind == kind for p in pairs) for kind in ("floor", "self")}
    print(f"{len(pairs)} watched pairs ({kinds['floor']} floor, {kinds['self']} self)")
    q_random = np.random.default_rng(args.seed).uniform(arm.q_lower, arm.q_upper, size=(args.configs, arm.nq))
    for detect_m in (0.05, 0.1):
        rows = DistanceRows(arm, pairs, safety_m=SAFETY_M, detect_m=detect_m, gain_m=GAIN_M)
        data.qpos[arm.qpos_adr] = Q0
        mujoco.mj_fwdPosition(model, data)
        for _ in range(100):  # warm up
            rows.fill(data)
        times, active = zip(*(fill_us(rows, data) for _ in range(args.calls)), strict=True)
        print(
            f"d_i {detect_m:.2f} m, q0: median {np.median(times):.1f} us, p90 {np.percentile(times, 90):.1f} us, "
            f"{active[0]} rows acting ({args.calls} fills)"
        )
        times, active = [], []
        for q in q_random:
            data.qpos[arm.qpos_adr] = q
            mujoco.mj_fwdPosition(model, data)
            t, n = fill_us(rows, data)
            if rows.minima.floor_m < 0.0:  # an arm geom under the floor: not a pose it can take
                continue
            times.append(t)
            active.append(n)
        print(
            f"d_i {detect_m:.2f} m, random poses above the floor ({len(times)}): median {np.median(times):.1f} us, "
            f"p90 {np.percentile(times, 90):.1f} us, rows acting: median {np.median(active):.0f}, max {max(active)}"
        )


if __name__ == "__main__":
    main()
