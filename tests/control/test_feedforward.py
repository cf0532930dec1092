"""Stage 1's feedforward and the fixture's tube, checked against their formulas and against the QP's answer."""

from __future__ import annotations

import numpy as np
import osqp
import scipy.sparse as sp

from iiwa_mj.control.blocks.faces import CAPTURED, OFF
from iiwa_mj.control.fixture import sphere_fixture
from iiwa_mj.control.problem import IncrementProblem
from iiwa_mj.control.time_scale import SCALE_MIN, TimeScaler
from iiwa_mj.control.weights import ObjectiveWeights

QDOT_MAX = np.deg2rad([85, 85, 100, 75, 130, 135, 135])
UPPER = np.deg2rad([170, 120, 170, 120, 170, 120, 175])
TAU = 0.1
RATE = 500


def _problem() -> IncrementProblem:
    return IncrementProblem(-UPPER, UPPER, QDOT_MAX, 1 / RATE, ObjectiveWeights(), sphere_fixture(), servo_lag_s=TAU)


def _tick(rng: np.random.Generator) -> dict[str, np.ndarray]:
    axis = rng.normal(size=3)
    return {
        "tip": np.array([0.5, 0.0, 0.5]) + rng.normal(scale=1e-4, size=3),
        "tool_axis": axis / np.linalg.norm(axis),
        "jac_pos": rng.normal(scale=0.4, size=(3, 7)),
        "jac_rot": rng.normal(size=(3, 7)),
        "goal": np.array([0.5, 0.0, 0.5]),
        "q_cmd": np.zeros(7),
        "qdot": rng.normal(scale=0.05, size=7),
    }


def test_a_goal_at_rest_builds_the_same_numbers_as_no_goal_motion() -> None:
    rng = np.random.default_rng(1)
    tick = _tick(rng)
    plain, rested = _problem(), _problem()
    rested.set_goal_motion(np.array([0.1, 0.0, 0.0]), np.zeros(3))
    rested.set_goal_motion(np.zeros(3), np.zeros(3))  # the goal came to rest: as if it never moved
    for problem in (plain, rested):
        problem.build(**tick)
    for name in ("c", "lower", "upper", "A_data", "P_data"):
        np.testing.assert_array_equal(getattr(plain, name), getattr(rested, name), err_msg=name)
    assert plain.faces.state == rested.faces.state


def test_the_tip_term_is_the_feedback_less_the_feedforward_with_the_jacobians_change() -> None:
    """c_y = (g'(t - p) - w) / f with w = (v + tau (a - dJ qdot / dt)) dt, dJ the change since the last build."""
    rng = np.random.default_rng(2)
    first, second = _tick(rng), _tick(rng)
    v, a = np.array([0.1, -0.05, 0.02]), np.array([0.0, 0.3, -0.1])
    problem, reference = _problem(), _problem()
    problem.set_goal_motion(v, a)
    for tick in (first, second):
        problem.build(**tick)
        reference.build(**tick)
    dt, f = 1 / RATE, problem.scaling.f
    w = (v + TAU * a) * dt - TAU * (second["jac_pos"] - first["jac_pos"]) @ second["qdot"]
    iy = problem.n  # y follows the n joint variables
    np.testing.assert_allclose(problem.c[iy : iy + 3], reference.c[iy : iy + 3] - w / f, rtol=1e-12, atol=1e-15)


def test_the_qp_answer_steps_the_tip_with_the_goal() -> None:
    """On the goal, at rest, with the goal moving at v: the answer's tip step is the feedforward, v dt."""
    rng = np.random.default_rng(3)
    tick = _tick(rng)
    tick["tip"] = tick["goal"].copy()
    tick["qdot"][:] = 0.0
    v = np.array([0.0, 0.1, 0.05])
    problem = _problem()
    problem.set_goal_motion(v, np.zeros(3))
    problem.build(**tick)
    qp = problem.snapshot()
    solver = osqp.OSQP()
    solver.setup(
        P=sp.csc_matrix(qp.P), q=qp.c, A=sp.csc_matrix(qp.A), l=qp.lower, u=qp.upper, eps_abs=1e-10, eps_rel=1e-10,
        max_iter=100000, polishing=True, verbose=False,
    )  # fmt: skip
    x = solver.solve(raise_error=True).x
    dq = x[:7] * problem.scale
    assert qp.feasible(x, tol=1e-7)
    # The damping term keeps the step a little short of the target: within 1 % of v dt.
    np.testing.assert_allclose(tick["jac_pos"] @ dq, v / RATE, atol=1e-2 * np.linalg.norm(v) / RATE)


def test_the_tube_judges_the_tip_relative_to_the_moving_goal() -> None:
    """A tip moving with a goal at 0.4 m/s is headed 40 mm off the goal's point, but not off the moving goal."""
    rng = np.random.default_rng(4)
    tick = _tick(rng)
    tick["tip"] = tick["goal"].copy()
    v = np.array([0.0, 0.4, 0.0])
    # Joint speeds that move the tip at v: the least-squares ones.
    tick["qdot"] = np.linalg.lstsq(tick["jac_pos"], v, rcond=None)[0]
    still = _problem()
    still.build(**tick)
    assert still.faces.state == OFF and not still.captured  # headed 40 mm away: beyond the approach zone
    moving = _problem()
    moving.set_goal_motion(v, np.zeros(3))
    moving.build(**tick)
    assert moving.faces.state == CAPTURED and moving.captured


def test_the_time_scale_fits_the_feedforward_step_into_its_share_of_the_box() -> None:
    rng = np.random.default_rng(5)
    jac = rng.normal(scale=0.4, size=(3, 7))
    dt = 1 / RATE
    scaler = TimeScaler(QDOT_MAX, dt, TAU, max_tip_speed=100.0, share=0.7)
    assert scaler.limit(jac, np.array([0.0, 0.01, 0.0]), np.zeros(3)) == 1.0  # slow: no scaling
    fast = np.array([0.0, 20.0, 0.0])
    s = scaler.limit(jac, fast, np.zeros(3))
    assert SCALE_MIN < s < 1.0
    # The least-squares step of the scaled feedforward takes 70 % of the box at its worst joint.
    w = QDOT_MAX * dt
    js = jac * w
    z = js.T @ np.linalg.solve(js @ js.T + 1e-6 * np.eye(3), s * fast * dt)
    assert np.all(np.isfinite(z))
    np.testing.assert_allclose(np.max(np.abs(z)), 0.7, rtol=1e-9)
    # A cap on the tip speed caps s |v| too; the scale falls at once and rises slowly.
    capped = TimeScaler(QDOT_MAX, dt, TAU, max_tip_speed=0.5)
    assert capped.limit(jac, np.array([0.0, 1.0, 0.0]), np.zeros(3)) <= 0.5
    scaler.step(jac, fast, np.zeros(3))
    assert scaler.scale == s
    assert scaler.step(jac, np.zeros(3), np.zeros(3)) == s + 2.0 * dt
