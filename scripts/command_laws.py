"""Compare two command laws on the report's goals: integrated ``q_cmd += dq`` vs ``q_measured + dq``.

The QP and its solver are the package's; only what is sent to the position
servos differs. Run: ``python scripts/command_laws.py``.
"""

from __future__ import annotations

import mujoco
import numpy as np

from iiwa_mj.measurement import Sensor
from iiwa_mj.model import Q0, load_model
from iiwa_mj.problem import IncrementProblem, ObjectiveWeights
from iiwa_mj.scenarios import CLOSE_GOAL, FAR_GOAL
from iiwa_mj.solver import IncrementSolver

RATE_HZ = 500
SECONDS = 10.0


def final_error(goal: np.ndarray, integrated: bool) -> float:
    arm = load_model()
    model = arm.model
    model.opt.timestep = 0.001
    data = mujoco.MjData(model)
    data.qpos[arm.qpos_adr] = Q0
    data.ctrl[:] = Q0
    sensor = Sensor(arm)
    problem = IncrementProblem(arm.q_lower, arm.q_upper, arm.qdot_max, 1 / RATE_HZ, ObjectiveWeights())
    q_cmd = Q0.copy()
    solver = None
    for _ in range(int(SECONDS * RATE_HZ)):
        mujoco.mj_step1(model, data)
        meas = sensor.read(data)
        base = q_cmd if integrated else meas.q
        problem.build(meas.tip, meas.tool_axis, meas.jac_pos, meas.jac_rot, goal, base)
        solver = solver or IncrementSolver(problem)
        solution = solver.solve()
        q_cmd = base + solution.dq
        data.ctrl[:] = q_cmd
        mujoco.mj_step2(model, data)
        for _ in range(1000 // RATE_HZ - 1):
            mujoco.mj_step(model, data)
    mujoco.mj_step1(model, data)
    return float(np.linalg.norm(sensor.read(data).tip - goal))


def main() -> None:
    print(f"tip error after {SECONDS:g} s at {RATE_HZ} Hz, position objective (r = 0)")
    print(f"{'goal':<18} {'q_cmd += dq [mm]':>17} {'q_meas + dq [mm]':>17}")
    for goal in (CLOSE_GOAL, FAR_GOAL):
        g = np.array(goal)
        print(f"{str(goal):<18} {1e3 * final_error(g, True):>17.6f} {1e3 * final_error(g, False):>17.1f}")


if __name__ == "__main__":
    main()
