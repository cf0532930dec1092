"""The increment QP, built and inspected without a solver."""

from __future__ import annotations

import numpy as np
import pytest

from iiwa_mj.arm.spec import QDOT_MAX
from iiwa_mj.control.problem import IncrementProblem
from iiwa_mj.control.weights import ObjectiveWeights
from iiwa_mj.errors import InvalidInputError
from tests.ticks import Q_LOWER, Q_UPPER, random_tick


def _objective(tick: dict[str, np.ndarray], dq: np.ndarray, g: float, w: ObjectiveWeights) -> float:
    """The SPEC's objective, written directly with cross products."""
    pos = tick["jac_pos"] @ dq + g * (tick["tip"] - tick["goal"])
    axis = np.cross(tick["jac_rot"] @ dq, tick["tool_axis"])
    return float(pos @ pos + w.r * axis @ axis + w.damping * dq @ dq)


@pytest.mark.parametrize("r", [0.0, 1.0, 7.5])
def test_stage_1_objective_is_the_spec_position_objective_up_to_scale(r: float) -> None:
    """Stage 1's 1/2 z'Pz + c'z equals (f(dq) - f(0)) / (2 mean(s^2)) for the SPEC's f at r = 0, whatever r."""
    rng = np.random.default_rng(11)
    dt = 1 / 500
    # A large max tip speed so that the step target is not shortened here.
    w = ObjectiveWeights(r=r, gain_per_s=2.5, damping=1e-3, max_tip_speed=1e6)
    part_a = ObjectiveWeights(r=0.0, gain_per_s=2.5, damping=1e-3, max_tip_speed=1e6)
    problem = IncrementProblem(Q_LOWER, Q_UPPER, QDOT_MAX, dt, w)
    s2 = np.mean((QDOT_MAX * dt) ** 2)
    for _ in range(10):
        tick = random_tick(rng)
        problem.build(**tick)
        qp = problem.snapshot()
        for dq in rng.normal(scale=1e-3, size=(5, 7)):
            g = w.gain_per_s * dt
            expected = (_objective(tick, dq, g, part_a) - _objective(tick, np.zeros(7), g, part_a)) / (2 * s2)
            assert qp.objective(dq) == pytest.approx(expected, rel=1e-9, abs=1e-15)


@pytest.mark.parametrize("z_entries", [10])
def test_stage_1_p_is_a_constant_positive_diagonal(z_entries: int) -> None:
    """Stage 1's P is diagonal and positive, the joints' damping then I for the step, the same after any build."""
    rng = np.random.default_rng(12)
    problem = IncrementProblem(Q_LOWER, Q_UPPER, QDOT_MAX, 1 / 500, ObjectiveWeights(r=1.0))
    problem.build(**random_tick(rng))
    P = problem.P_matrix().toarray()
    assert problem.P_matrix().nnz == z_entries
    np.testing.assert_array_equal(P, np.diag(np.diag(P)))
    np.testing.assert_array_equal(P[7:, 7:], np.eye(3))
    assert np.diag(P).min() > 0.0
    problem.build(**random_tick(rng))
    np.testing.assert_array_equal(problem.P_matrix().toarray(), P)


def test_tip_step_rows_tie_y_to_the_increment() -> None:
    """The equality rows make y the tip step Jp dq in units of f, and hold with zero bounds."""
    rng = np.random.default_rng(15)
    problem = IncrementProblem(Q_LOWER, Q_UPPER, QDOT_MAX, 1 / 500, ObjectiveWeights())
    tick = random_tick(rng)
    problem.build(**tick)
    qp = problem.snapshot()
    dq = rng.normal(scale=1e-3, size=7)
    x = qp.variables(dq)
    np.testing.assert_allclose(x[7:10] * problem.fixture_scale, tick["jac_pos"] @ dq, rtol=1e-12)
    np.testing.assert_allclose((qp.A @ x)[7:10], 0.0, atol=1e-15)
    np.testing.assert_array_equal(qp.lower[7:10], 0.0)
    np.testing.assert_array_equal(qp.upper[7:10], 0.0)


def test_bounds_are_the_joint_position_and_speed_limits() -> None:
    """z in [l, u] exactly when q_cmd + dq is inside the joint limits and |dq| <= qdot_max dt."""
    rng = np.random.default_rng(13)
    dt = 1 / 200
    problem = IncrementProblem(Q_LOWER, Q_UPPER, QDOT_MAX, dt, ObjectiveWeights())
    step = QDOT_MAX * dt
    for _ in range(20):
        tick = random_tick(rng)
        # Commands near a limit, so that the position bound is the active one.
        tick["q_cmd"] = np.where(
            rng.random(7) < 0.5, Q_UPPER - rng.uniform(0, 2, 7) * step, Q_LOWER + rng.uniform(0, 2, 7) * step
        )
        problem.build(**tick)
        for dq in rng.uniform(-1.5, 1.5, size=(50, 7)) * step:
            z = dq / problem.scale
            inside_qp = np.all(z >= problem.lower[:7]) and np.all(z <= problem.upper[:7])
            q_new = tick["q_cmd"] + dq
            inside_limits = np.all(q_new >= Q_LOWER) and np.all(q_new <= Q_UPPER) and np.all(np.abs(dq) <= step)
            assert inside_qp == inside_limits


def test_step_target_is_shortened_to_the_tip_speed_cap() -> None:
    """Far from the goal the step asked for is max_tip_speed * dt long; close to it, gain * dt * error."""
    dt = 1 / 1000
    w = ObjectiveWeights(gain_per_s=2.5, max_tip_speed=0.5)
    problem = IncrementProblem(Q_LOWER, Q_UPPER, QDOT_MAX, dt, w)
    jac = np.eye(3, 7)
    for distance, expected_step in ((1.0, 0.5 * dt), (0.01, 2.5 * dt * 0.01)):
        problem.build(
            np.array([distance, 0, 0]), np.array([0, 0, 1.0]), jac, np.zeros((3, 7)), np.zeros(3), np.zeros(7)
        )
        # c_y = (step vector) / f: recover the step from c.
        asked = problem.c[7:10] * problem.fixture_scale
        assert np.linalg.norm(asked) == pytest.approx(expected_step, rel=1e-12)


def test_build_reuses_its_buffers() -> None:
    """Building a tick writes into the same arrays (no per-tick allocation of either stage's data)."""
    rng = np.random.default_rng(14)
    problem = IncrementProblem(Q_LOWER, Q_UPPER, QDOT_MAX, 1 / 500, ObjectiveWeights(r=1.0))
    names = ["P_data", "c", "lower", "upper", "sec_P_data", "sec_c", "sec_A_data", "sec_lower", "sec_upper"]
    buffers = [getattr(problem, name) for name in names]
    problem.build(**random_tick(rng))
    first = problem.sec_P_data.copy()
    problem.build(**random_tick(rng))
    assert all(a is getattr(problem, name) for a, name in zip(buffers, names, strict=True))
    assert not np.allclose(first, problem.sec_P_data)


@pytest.mark.parametrize(
    ("field", "kwargs"),
    [
        ("r", {"r": -1.0}),
        ("gain_per_s", {"gain_per_s": 0.0}),
        ("damping", {"damping": -1e-3}),
        ("max_tip_speed", {"max_tip_speed": 0.0}),
        ("r", {"r": float("nan")}),
    ],
)
def test_bad_weights_name_the_field(field: str, kwargs: dict[str, float]) -> None:
    """A negative r or damping, a non-positive gain or tip speed, or a NaN is refused by name."""
    with pytest.raises(InvalidInputError, match=field):
        ObjectiveWeights(**kwargs)


def test_gain_above_one_step_per_tick_is_refused() -> None:
    """A gain whose per-tick fraction gain * dt exceeds 1 is refused, naming the accepted range."""
    with pytest.raises(InvalidInputError, match=r"gain_per_s.*\(0, 100\]"):
        IncrementProblem(Q_LOWER, Q_UPPER, QDOT_MAX, 1 / 100, ObjectiveWeights(gain_per_s=150.0))


def test_box_kept_within_a_step_is_the_box_filled_afresh() -> None:
    """Builds promising a step at most keep the speed box only while it is exact: against fresh fills, every tick.

    The walk drives joints into their limits and back at up to full speed,
    so both the kept box and the refills near a limit are exercised.
    """
    rng = np.random.default_rng(21)
    dt = 1 / 500
    kept = IncrementProblem(Q_LOWER, Q_UPPER, QDOT_MAX, dt, ObjectiveWeights())
    fresh = IncrementProblem(Q_LOWER, Q_UPPER, QDOT_MAX, dt, ObjectiveWeights())
    step = QDOT_MAX * dt
    q = Q_UPPER - 30 * step  # 30 steps from the upper limits
    direction = np.ones(7)
    tick = random_tick(rng)
    at_speed_box = 0
    for k in range(3000):
        tick["q_cmd"] = q
        kept.build(**tick, within_a_step=True)
        fresh.build(**tick)
        np.testing.assert_array_equal(kept.lower[:7], fresh.lower[:7])
        np.testing.assert_array_equal(kept.upper[:7], fresh.upper[:7])
        at_speed_box += bool(np.all(fresh.lower[:7] == -1.0) and np.all(fresh.upper[:7] == 1.0))
        if k % 400 == 0:
            direction = rng.choice([-1.0, 1.0], size=7)
        q = np.clip(q + direction * step * rng.uniform(0.5, 1.0, size=7), Q_LOWER, Q_UPPER)
    assert 0 < at_speed_box < 3000  # both regimes were visited


def test_a_broken_step_promise_keeps_the_old_box() -> None:
    """within_a_step is a promise the problem does not check: a jump past it keeps the speed box (why only the
    Controller, whose commands move a step at most, makes it)."""
    problem = IncrementProblem(Q_LOWER, Q_UPPER, QDOT_MAX, 1 / 500, ObjectiveWeights())
    tick = random_tick(np.random.default_rng(22))
    tick["q_cmd"] = np.zeros(7)
    problem.build(**tick, within_a_step=True)
    tick["q_cmd"] = Q_UPPER.copy()  # at the limits: the box's upper side should be 0
    problem.build(**tick, within_a_step=True)
    np.testing.assert_array_equal(problem.upper[:7], 1.0)
    problem.build(**tick)
    np.testing.assert_array_equal(problem.upper[:7], 0.0)


def test_a_command_with_a_nan_keeps_no_box() -> None:
    """A NaN in the command leaves no room to count: the next build within a step fills the box again."""
    problem = IncrementProblem(Q_LOWER, Q_UPPER, QDOT_MAX, 1 / 500, ObjectiveWeights())
    tick = random_tick(np.random.default_rng(23))
    tick["q_cmd"] = np.zeros(7)
    tick["q_cmd"][3] = np.nan
    problem.build(**tick, within_a_step=True)
    assert np.isnan(problem.lower[3])
    tick["q_cmd"] = np.zeros(7)
    problem.build(**tick, within_a_step=True)
    np.testing.assert_array_equal(problem.lower[:7], -1.0)
