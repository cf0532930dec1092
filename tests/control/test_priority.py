"""Stage 2 (the axis and posture terms under strict tip priority): answers against their constraints and an
independent solve, the tip step kept, limits kept, failures never commanded, at most two QPs a tick."""

from __future__ import annotations

import numpy as np
import osqp
import pytest
import scipy.optimize
import scipy.sparse as sp

from iiwa_mj.arm.model import ArmModel
from iiwa_mj.arm.spec import QDOT_MAX
from iiwa_mj.control.blocks.stage2 import POSTURE_BAND, TIP_STEP_MIN_SHARE
from iiwa_mj.control.fixture import sphere_fixture
from iiwa_mj.control.problem import IncrementProblem
from iiwa_mj.control.solution import TIP_STEP_TOLERANCE_M, RawAnswer, Secondary, TickStatus
from iiwa_mj.control.solver import IncrementSolver
from iiwa_mj.control.weights import ObjectiveWeights
from iiwa_mj.sim.config import RunConfig
from iiwa_mj.sim.loop import ClosedLoop
from iiwa_mj.sim.scenarios import scenario
from tests.ticks import Q_LOWER, Q_UPPER, random_tick, step_target

DT = 1 / 500
STEP = QDOT_MAX * DT


def _stage_1_alone(problem: IncrementProblem, tick: dict[str, np.ndarray]) -> np.ndarray:
    """Stage 1's answer for ``tick``, from a fresh position-only problem (r = 0, no posture) [rad]."""
    w = problem.weights
    alone = IncrementProblem(
        Q_LOWER, Q_UPPER, QDOT_MAX, problem.dt, ObjectiveWeights(r=0.0, damping=w.damping, posture_gain_per_s=0.0)
    )
    alone.build(**tick)
    solution = IncrementSolver(alone).solve()
    assert solution.ok
    return solution.dq


def _stage_2_objective(problem: IncrementProblem, dq: np.ndarray, alpha: float) -> float:
    """1/2 x'P2x + c2'x at ``x = (dq / s, alpha)``, from the snapshot (full P2, not the triangle)."""
    qp = problem.secondary_snapshot()
    x = np.concatenate([dq / problem.scale, [alpha]])
    P = qp.P + sp.triu(qp.P, k=1).T
    return float(0.5 * x @ (P @ x) + qp.c @ x)


def _spec_stage_2(
    tick: dict[str, np.ndarray], problem: IncrementProblem, dq: np.ndarray, y1_m: np.ndarray, alpha: float
):
    """Stage 2's objective written from the SPEC (Part B on the ray alpha * y1, damping), no posture, in m^2."""
    w = problem.weights
    target = step_target(tick, problem.gain, w.max_tip_speed * problem.dt)
    pos = alpha * y1_m + target
    axis = np.cross(tick["jac_rot"] @ dq, tick["tool_axis"])
    return float(pos @ pos + w.r * axis @ axis + w.damping * dq @ dq)


@pytest.mark.parametrize("r", [1.0, 7.5])
def test_stage_2_objective_is_part_b_on_the_ray_of_stage_1s_step_up_to_scale(r: float) -> None:
    """1/2 x'P2x + c2'x equals (f(dq, alpha) - f(0, 0)) / (2 mean(s^2)), f the SPEC's Part B objective with
    the tip step alpha * (stage 1's)."""
    rng = np.random.default_rng(31)
    w = ObjectiveWeights(r=r, damping=1e-3, max_tip_speed=1e6)
    problem = IncrementProblem(Q_LOWER, Q_UPPER, QDOT_MAX, DT, w)
    s2 = np.mean(STEP**2)
    f = problem.fixture_scale
    for _ in range(10):
        tick = random_tick(rng)
        problem.build(**tick)
        z1 = rng.uniform(-1, 1, size=7)
        problem.fix_tip_step(z1)
        y1_m = tick["jac_pos"] @ (z1 * problem.scale)
        np.testing.assert_allclose(problem.fixed_tip_step * f, y1_m, rtol=1e-12, atol=1e-18)
        for dq in rng.normal(scale=1e-3, size=(4, 7)):
            alpha = rng.uniform(0.5, 1.0)
            expected = _spec_stage_2(tick, problem, dq, y1_m, alpha) - _spec_stage_2(tick, problem, 0 * dq, y1_m, 0.0)
            assert _stage_2_objective(problem, dq, alpha) == pytest.approx(expected / (2 * s2), rel=1e-9, abs=1e-13)


def test_stage_2_rows_tie_the_tip_step_to_alpha_times_stage_1s() -> None:
    """A2 (z, alpha) = (z, Jp S z / f - alpha y1, alpha) with zero bounds on the step rows and alpha in [1/2, 1]."""
    rng = np.random.default_rng(32)
    problem = IncrementProblem(Q_LOWER, Q_UPPER, QDOT_MAX, DT, ObjectiveWeights(r=1.0))
    tick = random_tick(rng)
    problem.build(**tick)
    z1 = rng.uniform(-1, 1, size=7)
    problem.fix_tip_step(z1)
    qp = problem.secondary_snapshot()
    assert qp.A.shape == (11, 8) and qp.P.shape == (8, 8)
    z, alpha = rng.uniform(-1, 1, size=7), 0.7
    rows = qp.A @ np.concatenate([z, [alpha]])
    np.testing.assert_array_equal(rows[:7], z)
    step = tick["jac_pos"] @ (z * problem.scale) / problem.fixture_scale
    y1 = tick["jac_pos"] @ (z1 * problem.scale) / problem.fixture_scale
    np.testing.assert_allclose(rows[7:10], step - alpha * y1, atol=1e-12)
    assert rows[10] == alpha
    np.testing.assert_array_equal(qp.lower[7:10], 0.0)
    np.testing.assert_array_equal(qp.upper[7:10], 0.0)
    assert (qp.lower[10], qp.upper[10]) == (TIP_STEP_MIN_SHARE, 1.0)
    full = qp.P + sp.triu(qp.P, k=1).T
    assert np.linalg.eigvalsh(full.toarray()).min() > 0.0


def _reference_stage_2(problem: IncrementProblem, x0: np.ndarray) -> np.ndarray:
    """Stage 2's QP, as last built and fixed, solved by scipy's SLSQP from ``x0`` (an independent solver)."""
    qp = problem.secondary_snapshot()
    P = (qp.P + sp.triu(qp.P, k=1).T).toarray()
    A = qp.A.toarray()
    n = problem.n
    bounds = list(zip(qp.lower[:n], qp.upper[:n], strict=True)) + [(qp.lower[n + 3], qp.upper[n + 3])]
    result = scipy.optimize.minimize(
        lambda x: 0.5 * x @ P @ x + qp.c @ x,
        x0,
        jac=lambda x: P @ x + qp.c,
        bounds=bounds,
        constraints=[{"type": "eq", "fun": lambda x: A[n : n + 3] @ x, "jac": lambda x: A[n : n + 3]}],
        method="SLSQP",
        options={"ftol": 1e-15, "maxiter": 500},
    )
    assert result.success, result.message
    return result.x


@pytest.mark.parametrize("near_limits", [False, True], ids=["free", "near-limits"])
@pytest.mark.parametrize("r", [1.0, 30.0])
def test_commanded_stage_2_answer_keeps_the_tip_step_the_limits_and_is_optimal(r: float, near_limits: bool) -> None:
    """Over in-place updates: each answer is stage 2's, inside the joint and speed limits, with a tip step alpha
    times stage 1's (alpha in [1/2, 1], to TIP_STEP_TOLERANCE_M), no worse than SLSQP's answer to stage 2."""
    rng = np.random.default_rng(33 + int(r) + near_limits)
    problem = IncrementProblem(Q_LOWER, Q_UPPER, QDOT_MAX, DT, ObjectiveWeights(r=r))
    ticks = [random_tick(rng, DT, near_limits) for _ in range(25)]
    for tick in ticks:
        tick["goal"] = tick["tip"] + rng.normal(size=3) * 10 ** rng.uniform(-4.3, -0.3)
    problem.build(**ticks[0])
    solver = IncrementSolver(problem)
    for tick in ticks:
        problem.build(**tick)
        solution = solver.solve()
        assert solution.status is TickStatus.SOLVED, solution.reason
        assert solution.secondary is Secondary.COMMANDED
        dq = solution.dq
        assert np.all(np.abs(dq) <= STEP * (1 + 1e-12))
        q_new = tick["q_cmd"] + dq
        assert np.all(q_new >= Q_LOWER - 1e-12) and np.all(q_new <= Q_UPPER + 1e-12)
        # The tip step: alpha times stage 1's, alpha in [alpha_min, 1].
        y1_m = problem.fixed_tip_step * problem.fixture_scale
        # ... and stage 1's is the position-only answer (to OSQP's accuracy: 1e-3 of a whole step's reach).
        tip_reach = np.linalg.norm(tick["jac_pos"], axis=0) @ STEP
        np.testing.assert_allclose(y1_m, tick["jac_pos"] @ _stage_1_alone(problem, tick), atol=1e-3 * tip_reach)
        step_m = tick["jac_pos"] @ dq
        # alpha: the share of y1 the step is, taken in [alpha_min, 1]; the step must be that share to tolerance.
        alpha = float(np.clip(step_m @ y1_m / max(y1_m @ y1_m, 1e-300), TIP_STEP_MIN_SHARE, 1.0))
        assert np.max(np.abs(step_m - alpha * y1_m)) <= 1.5 * TIP_STEP_TOLERANCE_M
        # As good as an independent solver on the same QP.
        x = np.concatenate([dq / problem.scale, [alpha]])
        ref = _reference_stage_2(problem, x)
        assert _stage_2_objective(problem, dq, alpha) <= _stage_2_objective(
            problem, ref[:7] * problem.scale, ref[7]
        ) + 1e-6 * max(1.0, abs(_stage_2_objective(problem, dq, alpha)))


def test_stage_2_keeps_stage_1s_whole_step_while_the_fixtures_faces_act() -> None:
    """With the faces on (the tip within the approach zone), alpha is held at 1: the tip step is stage 1's."""
    rng = np.random.default_rng(34)
    fixture = sphere_fixture(3e-3, (8, 8))
    problem = IncrementProblem(Q_LOWER, Q_UPPER, QDOT_MAX, DT, ObjectiveWeights(r=1.0), fixture, 0.1)
    tick = random_tick(rng)
    tick["goal"] = tick["tip"] + np.array([4e-3, -2e-3, 1e-3])
    problem.build(**tick, qdot=np.zeros(7))
    solver = IncrementSolver(problem)
    for _ in range(10):
        problem.build(**tick, qdot=np.zeros(7))
        assert problem.faces_on
        solution = solver.solve()
        assert solution.ok
        if solution.secondary is Secondary.COMMANDED:
            assert problem.sec_lower[10] == 1.0
            y1_m = problem.fixed_tip_step * problem.fixture_scale
            assert np.max(np.abs(tick["jac_pos"] @ solution.dq - y1_m)) <= 1.5 * TIP_STEP_TOLERANCE_M
            assert solution.fixture_excess_m <= 1e-7
        tick["tip"] = tick["tip"] + tick["jac_pos"] @ solution.dq


class _Fault:
    """Replaces stage 2's answer by a bad one."""

    def __init__(self, kind: str) -> None:
        self.kind = kind

    def __call__(self, raw: RawAnswer) -> RawAnswer:
        x = raw.x.copy()
        if self.kind == "nan":
            x[1] = np.nan
        elif self.kind == "out_of_bounds":
            x[:7] = 1.5
        elif self.kind == "tip_step":
            x[:7] = -x[:7]  # within the box, but the opposite step
        elif self.kind == "alpha":
            x[7] = 0.1
        else:
            return raw._replace(status_val=int(osqp.SolverStatus.OSQP_MAX_ITER_REACHED))
        return raw._replace(x=x)


@pytest.mark.parametrize("kind", ["nan", "out_of_bounds", "tip_step", "alpha", "max_iter"])
def test_a_failed_stage_2_is_never_commanded_stage_1s_answer_is(kind: str) -> None:
    """A stage-2 answer that is unsolved, not finite, out of bounds, off the tip step or off alpha's range is
    refused: the tick commands stage 1's answer, counted as rejected."""
    rng = np.random.default_rng(35)
    tick = random_tick(rng)
    tick["goal"] = tick["tip"] + np.array([0.05, 0.02, -0.03])
    plain = IncrementProblem(Q_LOWER, Q_UPPER, QDOT_MAX, DT, ObjectiveWeights(r=1.0))
    plain.build(**tick)
    good = IncrementSolver(plain).solve()
    problem = IncrementProblem(Q_LOWER, Q_UPPER, QDOT_MAX, DT, ObjectiveWeights(r=1.0))
    problem.build(**tick)
    solver = IncrementSolver(problem, secondary_fault=_Fault(kind))
    solution = solver.solve()
    assert solution.ok and solution.secondary is Secondary.REJECTED
    assert solver.secondary_rejected == 1
    np.testing.assert_allclose(solution.dq, _stage_1_alone(problem, tick), atol=0.05 * STEP.max())
    assert np.all(np.isfinite(solution.dq)) and np.all(np.abs(solution.dq) <= STEP * (1 + 1e-12))
    assert not np.allclose(solution.dq, good.dq, atol=1e-9)  # the good tick commanded stage 2's


def test_at_r_0_without_posture_a_tick_solves_stage_1_alone() -> None:
    """Position only, posture off (the default): stage 2 never runs."""
    rng = np.random.default_rng(36)
    problem = IncrementProblem(Q_LOWER, Q_UPPER, QDOT_MAX, DT, ObjectiveWeights())
    problem.build(**random_tick(rng))
    solver = IncrementSolver(problem)
    for _ in range(20):
        problem.build(**random_tick(rng))
        assert solver.solve().secondary is Secondary.SKIPPED
    assert solver.secondary_runs == 0 and not problem.has_secondary


def test_posture_moves_a_joint_past_the_band_back_in_the_null_space_of_the_tip_step() -> None:
    """r = 0 with posture: a joint near its limit is moved back toward the band while the tip step is kept."""
    rng = np.random.default_rng(37)
    problem = IncrementProblem(Q_LOWER, Q_UPPER, QDOT_MAX, DT, ObjectiveWeights(posture_gain_per_s=2.0))
    tick = random_tick(rng)
    tick["q_cmd"] = np.zeros(7)
    tick["q_cmd"][2] = 0.97 * Q_UPPER[2]  # past the band, below the limit
    tick["goal"] = tick["tip"] + np.array([0.01, 0.0, 0.0])
    problem.build(**tick)
    weights, request = problem.posture()
    assert weights[2] > 0 and request[2] < 0 and np.count_nonzero(weights) == 1
    assert abs(tick["q_cmd"][2] / Q_UPPER[2]) > POSTURE_BAND
    solver = IncrementSolver(problem)
    solution = solver.solve()
    assert solution.secondary is Secondary.COMMANDED
    assert solution.dq[2] < 0
    y1_m = problem.fixed_tip_step * problem.fixture_scale
    assert np.max(np.abs(tick["jac_pos"] @ solution.dq - y1_m)) <= 1.5 * TIP_STEP_TOLERANCE_M


class _SolveCounter:
    """Counts each tick's QP solves from the solver's counters: stage 1 (one), the full QP, stage 2."""

    def start(self, loop: ClosedLoop) -> None:
        self.solver = loop.controller.solver  # type: ignore[union-attr]
        self.last = (0, 0)
        self.most = 0
        self.secondary = 0

    def tick(self, loop: ClosedLoop, k: int, solution: object) -> None:
        now = (self.solver.full_solves, self.solver.secondary_runs)
        solves = 1 + (now[0] - self.last[0]) + (now[1] - self.last[1])
        self.most = max(self.most, solves)
        self.secondary += now[1] - self.last[1]
        self.last = now

    def finish(self, loop: ClosedLoop) -> None:
        pass


@pytest.mark.parametrize("name", ["B-close", "B-far"])
def test_no_tick_solves_more_than_two_qps(arm: ArmModel, name: str) -> None:
    """With the fixture and the axis term, every tick solves stage 1 and at most one more QP (the full one, or
    stage 2), and stage 2 runs on most ticks."""
    counter = _SolveCounter()
    loop = ClosedLoop(scenario(name).config(record_every=0), arm, observers=[counter])
    end = loop.run()
    assert end.status == "converged"
    assert counter.most == 2
    assert counter.secondary > 0.9 * end.ticks


def test_random_starts_at_r_1_keep_limits_and_the_fixture(arm: ArmModel) -> None:
    """From random starts to reachable goals at r = 1: commands inside the limits, within a step, and once
    within 3 mm the tip never leaves."""
    from iiwa_mj.sim.simulate import simulate
    from iiwa_mj.sweep.axes import goals_reachable, starts_random

    rng = np.random.default_rng(38)
    goals = goals_reachable(arm, 4, rng)
    starts = starts_random(arm, 4, rng)
    for goal, q0 in zip(goals, starts, strict=True):
        s = simulate(RunConfig(goal=goal, q0=q0, r=1.0, record_every=0), arm).summary
        assert s.min_limit_margin_rad >= 0.0
        assert s.max_speed_ratio <= 1.0 + 1e-9
        assert s.holds == 0
        if s.max_error_after_capture_m is not None:
            assert s.max_error_after_capture_m <= 3e-3
