"""OSQP's answers against an independent bounded least-squares solve, and the hold on failure."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.optimize

from iiwa_mj.arm.spec import QDOT_MAX
from iiwa_mj.control.problem import IncrementProblem
from iiwa_mj.control.solution import LIMIT_TOLERANCE_RAD, TickStatus
from iiwa_mj.control.solver import IncrementSolver
from iiwa_mj.control.weights import ObjectiveWeights
from tests.ticks import Q_LOWER, Q_UPPER, random_tick, step_target


def _reference(tick: dict[str, np.ndarray], problem: IncrementProblem) -> np.ndarray:
    """The same problem as a bounded linear least squares in dq, solved by scipy's BVLS."""
    w = problem.weights
    target = step_target(tick, problem.gain, w.max_tip_speed * problem.dt)
    skew_a = np.array(
        [
            [0, -tick["tool_axis"][2], tick["tool_axis"][1]],
            [tick["tool_axis"][2], 0, -tick["tool_axis"][0]],
            [-tick["tool_axis"][1], tick["tool_axis"][0], 0],
        ]
    )
    C = np.vstack([tick["jac_pos"], np.sqrt(w.r) * (-skew_a @ tick["jac_rot"]), np.sqrt(w.damping) * np.eye(7)])
    d = np.concatenate([-target, np.zeros(10)])
    step = QDOT_MAX * problem.dt
    lb = np.maximum(Q_LOWER - tick["q_cmd"], -step)
    ub = np.minimum(Q_UPPER - tick["q_cmd"], step)
    return scipy.optimize.lsq_linear(C, d, bounds=(lb, ub), method="bvls", tol=1e-14).x


def _objective(tick: dict[str, np.ndarray], problem: IncrementProblem, dq: np.ndarray) -> float:
    problem.build(**tick)
    return problem.snapshot().objective(dq)


@pytest.mark.parametrize("rate", [200, 1000])
@pytest.mark.parametrize("r", [0.0])
@pytest.mark.parametrize("near_limits", [False, True], ids=["free", "near-limits"])
def test_osqp_answer_matches_bounded_least_squares(rate: int, r: float, near_limits: bool) -> None:
    """Over a sequence of in-place updates, each stage-1 answer is feasible and as good as scipy's BVLS answer.

    At r = 0 (no posture) the commanded answer is stage 1's; stage 2 is tested in tests/test_priority.py.
    """
    rng = np.random.default_rng(rate + int(10 * r) + near_limits)
    dt = 1 / rate
    problem = IncrementProblem(Q_LOWER, Q_UPPER, QDOT_MAX, dt, ObjectiveWeights(r=r))
    ticks = [random_tick(rng, dt, near_limits) for _ in range(30)]
    for tick in ticks:
        tick["goal"] = tick["tip"] + rng.normal(size=3) * 10 ** rng.uniform(-4.3, -0.3)
    problem.build(**ticks[0])
    solver = IncrementSolver(problem)
    step = QDOT_MAX * dt
    for tick in ticks:
        problem.build(**tick)
        solution = solver.solve()
        assert solution.status is TickStatus.SOLVED, solution.reason
        dq = solution.dq
        q_new = tick["q_cmd"] + dq
        assert np.all(np.abs(dq) <= step * (1 + 1e-12))
        assert np.all(q_new >= Q_LOWER - 1e-12) and np.all(q_new <= Q_UPPER + 1e-12)
        ref = _reference(tick, problem)
        f_osqp, f_ref = _objective(tick, problem, dq), _objective(tick, problem, ref)
        # Objective within 1e-6 of its scale; the tip motion within 1e-3 of a full
        # step's; the increment itself within a tenth of a step: directions that
        # move neither tip nor axis cost only lambda ||dq||^2 (1e-4), so OSQP's
        # 1e-6 tolerance pins them to a few per cent of a step.
        assert f_osqp <= f_ref + 1e-6 * max(1.0, abs(f_ref))
        tip_step = np.linalg.norm(tick["jac_pos"], axis=0) @ step
        np.testing.assert_allclose(tick["jac_pos"] @ dq, tick["jac_pos"] @ ref, atol=1e-3 * tip_step)
        np.testing.assert_allclose(dq, ref, atol=0.1 * step.max())


def test_updated_solver_equals_fresh_solver() -> None:
    """An instance updated in place answers as a freshly set-up OSQP does: same stage-1 objective, same tip step."""
    rng = np.random.default_rng(21)
    dt = 1 / 500
    step = QDOT_MAX * dt
    problem = IncrementProblem(Q_LOWER, Q_UPPER, QDOT_MAX, dt, ObjectiveWeights(r=1.0))
    problem.build(**random_tick(rng, dt, False))
    reused = IncrementSolver(problem)
    for _ in range(10):
        tick = random_tick(rng, dt, False)
        problem.build(**tick)
        a = reused.solve().dq.copy()
        b = IncrementSolver(problem).solve().dq
        qp = problem.snapshot()
        assert qp.objective(a) == pytest.approx(qp.objective(b), abs=1e-6)
        tip_step = np.linalg.norm(tick["jac_pos"], axis=0) @ step
        np.testing.assert_allclose(tick["jac_pos"] @ a, tick["jac_pos"] @ b, atol=1e-3 * tip_step)
        np.testing.assert_allclose(a, b, atol=0.1 * step.max())


def test_unsolved_answer_is_held_with_its_reason() -> None:
    """When OSQP stops short (max_iter 1) the tick is held: status, zero increment, reason recorded."""
    rng = np.random.default_rng(22)
    problem = IncrementProblem(Q_LOWER, Q_UPPER, QDOT_MAX, 1 / 500, ObjectiveWeights(r=1.0))
    problem.build(**random_tick(rng, 1 / 500, False))
    solver = IncrementSolver(problem, {"max_iter": 1})
    solution = solver.solve()
    assert solution.status is TickStatus.NOT_SOLVED
    assert not solution.ok
    assert "maximum iterations" in solution.reason
    np.testing.assert_array_equal(solution.dq, 0.0)


def test_osqp_prints_nothing(capfd: pytest.CaptureFixture[str]) -> None:
    """Setting up and solving writes nothing to stdout or stderr."""
    rng = np.random.default_rng(23)
    problem = IncrementProblem(Q_LOWER, Q_UPPER, QDOT_MAX, 1 / 500, ObjectiveWeights())
    problem.build(**random_tick(rng, 1 / 500, False))
    solver = IncrementSolver(problem)
    for _ in range(3):
        problem.build(**random_tick(rng, 1 / 500, False))
        solver.solve()
    out, err = capfd.readouterr()
    assert out == "" and err == ""


def test_limit_tolerance_is_below_a_micro_radian() -> None:
    """The tolerance an answer may break a bound by before it is refused is at most 1e-6 rad."""
    assert 0.0 < LIMIT_TOLERANCE_RAD <= 1e-6
