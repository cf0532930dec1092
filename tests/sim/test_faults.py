"""Solver and physics faults: a bad answer is never commanded, every hold is counted, MuJoCo's faults become errors."""

from __future__ import annotations

import mujoco
import numpy as np
import osqp
import pytest

from iiwa_mj.arm.model import ArmModel
from iiwa_mj.arm.sensor import Sensor
from iiwa_mj.arm.spec import Q0, QDOT_MAX
from iiwa_mj.control.controller import Controller
from iiwa_mj.control.problem import IncrementProblem
from iiwa_mj.control.solution import OSQP_STATUS_NAMES, RawAnswer, TickStatus, hold_reason, osqp_status_name
from iiwa_mj.control.solver import IncrementSolver
from iiwa_mj.control.weights import ObjectiveWeights
from iiwa_mj.errors import InvalidInputError, SimulationError
from iiwa_mj.sim.config import Push, RunConfig
from iiwa_mj.sim.goals import SteppedGoal
from iiwa_mj.sim.physics import PhysicsWatch, capture_mujoco_warnings
from iiwa_mj.sim.scenarios import scenario
from iiwa_mj.sim.simulate import simulate

SOLVED = int(osqp.SolverStatus.OSQP_SOLVED)
Q_UPPER = np.deg2rad([170, 120, 170, 120, 170, 120, 175])


class Injector:
    """Replaces OSQP's answer on chosen calls: (call index -> what to return instead)."""

    def __init__(self, faults: dict[int, str]) -> None:
        self.faults = faults
        self.calls = 0

    def __call__(self, raw: RawAnswer) -> RawAnswer:
        kind = self.faults.get(self.calls)
        self.calls += 1
        if kind is None:
            return raw
        x = raw.x.copy()
        if kind == "nan":
            x[2] = np.nan
            return raw._replace(x=x)
        if kind == "inf":
            x[0] = np.inf
            return raw._replace(x=x)
        if kind == "out_of_bounds":
            x[:7] = 1.5  # half as fast again as every speed limit allows
            return raw._replace(x=x)
        status = {
            "primal_infeasible": osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE,
            "dual_infeasible": osqp.SolverStatus.OSQP_DUAL_INFEASIBLE,
            "max_iter": osqp.SolverStatus.OSQP_MAX_ITER_REACHED,
            "solved_inaccurate": osqp.SolverStatus.OSQP_SOLVED_INACCURATE,
            "non_convex": osqp.SolverStatus.OSQP_NON_CVX,
            "time_limit": osqp.SolverStatus.OSQP_TIME_LIMIT_REACHED,
        }[kind]
        return raw._replace(status_val=int(status))


def _measurement(arm: ArmModel, q: np.ndarray) -> object:
    data = mujoco.MjData(arm.model)
    data.qpos[arm.qpos_adr] = q
    mujoco.mj_forward(arm.model, data)
    return Sensor(arm).read(data)


def test_every_osqp_status_has_a_name_and_only_solved_is_commanded() -> None:
    """Each osqp.SolverStatus value is mapped to a distinct name; unknown values get one too."""
    values = [int(s) for s in osqp.SolverStatus]
    assert sorted(OSQP_STATUS_NAMES) == sorted(values)
    assert len(set(OSQP_STATUS_NAMES.values())) == len(values)
    assert OSQP_STATUS_NAMES[SOLVED] == "solved"
    assert osqp_status_name(99) == "osqp_status_99"
    assert osqp_status_name(0) == "unknown"
    for value in values:
        reason = hold_reason(TickStatus.NOT_SOLVED, value)
        assert reason == OSQP_STATUS_NAMES[value]
    assert hold_reason(TickStatus.NOT_FINITE, SOLVED) == "not_finite"
    assert hold_reason(TickStatus.OUT_OF_BOUNDS, SOLVED) == "out_of_bounds"


@pytest.mark.parametrize(
    ("kind", "status", "reason"),
    [
        ("nan", TickStatus.NOT_FINITE, "not_finite"),
        ("inf", TickStatus.NOT_FINITE, "not_finite"),
        ("out_of_bounds", TickStatus.OUT_OF_BOUNDS, "out_of_bounds"),
        ("primal_infeasible", TickStatus.NOT_SOLVED, "primal_infeasible"),
        ("dual_infeasible", TickStatus.NOT_SOLVED, "dual_infeasible"),
        ("max_iter", TickStatus.NOT_SOLVED, "max_iter"),
        ("solved_inaccurate", TickStatus.NOT_SOLVED, "solved_inaccurate"),
        ("non_convex", TickStatus.NOT_SOLVED, "non_convex"),
        ("time_limit", TickStatus.NOT_SOLVED, "time_limit"),
    ],
)
def test_injected_fault_is_held_and_the_next_tick_commands_again(
    arm: ArmModel, kind: str, status: TickStatus, reason: str
) -> None:
    """A faulty answer leaves the command unchanged with its reason; the next, untouched, answer is commanded."""
    meas = _measurement(arm, Q0)
    controller = Controller(
        arm, 1 / 500, ObjectiveWeights(), np.array([0.3, 0.5, 0.7]), Q0, meas, solver_fault=Injector({0: kind})
    )
    before = controller.q_cmd.copy()
    held = controller.step(meas)
    assert held.status is status and not held.ok
    assert hold_reason(held.status, held.osqp_code) == reason
    assert held.reason
    np.testing.assert_array_equal(held.dq, 0.0)
    np.testing.assert_array_equal(controller.q_cmd, before)
    moved = controller.step(meas)
    assert moved.ok
    assert np.all(np.abs(moved.dq) <= QDOT_MAX / 500 * (1 + 1e-12))
    assert not np.array_equal(controller.q_cmd, before)


def test_default_solver_keeps_the_plain_run_method() -> None:
    """Without a fault the solver's run is the class's own method (the tick's path is unchanged)."""
    problem = IncrementProblem(-Q_UPPER, Q_UPPER, QDOT_MAX, 1 / 500, ObjectiveWeights())
    problem.build(np.zeros(3), np.array([0, 0, 1.0]), np.ones((3, 7)), np.ones((3, 7)), np.ones(3), np.zeros(7))
    solver = IncrementSolver(problem)
    assert "run" not in vars(solver)
    assert IncrementSolver(problem, fault=lambda raw: raw).run.__func__ is not IncrementSolver.run


def test_faults_in_a_run_are_held_and_counted_by_reason(arm: ArmModel) -> None:
    """In a closed-loop run with injected faults, each faulty tick holds, and holds_by_reason adds up to holds."""
    plan = {}
    for k in range(0, 900, 7):
        plan[k] = ("nan", "primal_infeasible", "max_iter", "out_of_bounds", "dual_infeasible")[(k // 7) % 5]
    injector = Injector(plan)
    result = simulate(scenario("A-far").config(max_time_s=2.0, rate_hz=500), arm, solver_fault=injector)
    rec, s = result.record, result.summary
    faulty = np.array(sorted(k for k in plan if k < rec.ticks))
    held = np.flatnonzero(rec.status != TickStatus.SOLVED)
    np.testing.assert_array_equal(held, faulty)
    np.testing.assert_array_equal(rec.dq[held], 0.0)
    q_prev = np.vstack([rec.q_cmd0, rec.q_cmd[:-1]])
    np.testing.assert_array_equal(rec.q_cmd[held], q_prev[held])
    expected: dict[str, int] = {}
    for k in faulty:
        name = {"nan": "not_finite", "out_of_bounds": "out_of_bounds"}.get(plan[k], plan[k])
        expected[name] = expected.get(name, 0) + 1
    assert s.holds == len(faulty) == sum(s.holds_by_reason.values())
    assert s.holds_by_reason == expected
    assert np.all(rec.q_cmd >= rec.q_lower) and np.all(rec.q_cmd <= rec.q_upper)
    assert np.all(np.abs(rec.dq) <= rec.step_max + 1e-9)


def test_a_nan_measurement_is_held_and_the_solver_recovers(arm: ArmModel) -> None:
    """A NaN in the measured tip is held (never commanded); the next finite tick solves again in few iterations."""
    meas = _measurement(arm, Q0)
    controller = Controller(arm, 1 / 500, ObjectiveWeights(), np.array([0.3, 0.5, 0.7]), Q0, meas)
    controller.step(meas)
    before = controller.q_cmd.copy()
    good_tip = meas.tip.copy()
    meas.tip[1] = np.nan
    held = controller.step(meas)
    assert not held.ok
    np.testing.assert_array_equal(controller.q_cmd, before)
    meas.tip[:] = good_tip
    again = controller.step(meas)
    assert again.ok and again.iterations < 200
    assert np.all(np.isfinite(controller.q_cmd))


def test_nan_in_qpos_mid_run_raises_naming_mujocos_warning(arm: ArmModel, monkeypatch: pytest.MonkeyPatch) -> None:
    """A NaN put into qpos mid-run (MuJoCo resets the state silently) ends the run with mjWARN_BADQPOS named."""
    real_step1 = mujoco.mj_step1

    def poisoned_step1(model: mujoco.MjModel, data: mujoco.MjData) -> None:
        if data.time >= 0.2:
            data.qpos[3] = np.nan
        real_step1(model, data)

    monkeypatch.setattr(mujoco, "mj_step1", poisoned_step1)
    with pytest.raises(SimulationError, match=r"mjWARN_BADQPOS.*reset the state") as info:
        simulate(scenario("A-close").config(max_time_s=1.0), arm)
    assert "t = 0.20" in str(info.value)


def test_huge_push_raises_naming_the_instability(arm: ArmModel, capfd: pytest.CaptureFixture[str]) -> None:
    """A 1e9 N push ends the run with a SimulationError naming mjWARN_BADQACC, and MuJoCo prints nothing itself."""
    push = Push(force=(1e9, 0.0, 0.0), start_s=0.1, duration_s=0.05)
    with pytest.raises(SimulationError, match="mjWARN_BADQACC"):
        simulate(RunConfig(goal=(0.3, 0.5, 0.7), push=push, max_time_s=0.5), arm)
    out, err = capfd.readouterr()
    assert out == "" and err == ""


def test_physics_watch_notices_the_auto_reset(arm: ArmModel) -> None:
    """After MuJoCo resets a NaN state to a finite one, the watch still raises, from the warning counter alone."""
    data = mujoco.MjData(arm.model)
    data.qpos[arm.qpos_adr] = Q0
    mujoco.mj_forward(arm.model, data)
    with capture_mujoco_warnings() as texts:
        watch = PhysicsWatch(data, 1 / 500, texts)
        watch.check(0.1, 0)
        data.qpos[0] = np.nan
        mujoco.mj_step(arm.model, data)
    # Reset to the model's defaults and stepped on: finite, joint 4 back near 0 from pi/2, the clock restarted.
    assert np.all(np.isfinite(data.qpos))
    assert abs(data.qpos[arm.qpos_adr[3]]) < 0.01
    assert data.time <= arm.model.opt.timestep
    with pytest.raises(SimulationError, match="mjWARN_BADQPOS"):
        watch.check(0.1, 1)
    assert texts and "QPOS" in texts[0]


def test_physics_watch_refuses_a_non_finite_state(arm: ArmModel) -> None:
    """A NaN tip error from a NaN state raises a physics fault even when MuJoCo has not warned."""
    data = mujoco.MjData(arm.model)
    watch = PhysicsWatch(data, 1 / 500)
    data.qvel[2] = np.nan
    with pytest.raises(SimulationError, match="non-finite"):
        watch.check(float("nan"), 3)


def test_physics_watch_blames_the_goal_not_the_physics_when_the_state_is_finite(arm: ArmModel) -> None:
    """An infinite tip error while the state is finite comes from an input: InvalidInputError on 'goal'."""
    watch = PhysicsWatch(mujoco.MjData(arm.model), 1 / 500)
    with pytest.raises(InvalidInputError, match="state is finite") as info:
        watch.check(float("inf"), 3)
    assert info.value.field == "goal"


def test_a_goal_source_moving_to_an_absurd_goal_is_bad_input_not_a_physics_fault(arm: ArmModel) -> None:
    """A goal source that jumps to 1e308 m ends the run with InvalidInputError naming 'goal'."""
    config = scenario("A-close").config(max_time_s=0.5)
    source = SteppedGoal(config.goal, lambda: (1e308, 1e308, 0.0), period_ticks=10)
    with pytest.raises(InvalidInputError) as info:
        simulate(config, arm, goal=source)
    assert info.value.field == "goal"


def test_mujoco_warning_handler_is_put_back(arm: ArmModel) -> None:
    """capture_mujoco_warnings restores the process's previous MuJoCo warning handler."""
    before = mujoco.get_mju_user_warning()
    with capture_mujoco_warnings():
        assert mujoco.get_mju_user_warning() is not before
    assert mujoco.get_mju_user_warning() is before


def test_a_record_saved_without_osqp_status_reads_back_with_it(arm: ArmModel, tmp_path) -> None:
    """A record.npz from before osqp_status was kept loads, 'solved' on commanded ticks and 'unknown' on held ones."""
    rec = simulate(scenario("A-close").config(max_time_s=0.1), arm, solver_fault=Injector({3: "max_iter"})).record
    kept = [f for f in rec.__dataclass_fields__ if f != "osqp_status" and getattr(rec, f) is not None]
    fields = {f: getattr(rec, f) for f in kept}
    np.savez_compressed(tmp_path / "old.npz", **fields)
    loaded = type(rec).load_npz(tmp_path / "old.npz")
    expected = np.where(rec.status == TickStatus.SOLVED, SOLVED, 0)
    np.testing.assert_array_equal(loaded.osqp_status, expected)
    assert loaded.holds_by_reason() == {"unknown": 1}
