"""Any MuJoCo arm: read from its MJCF, driven by the one closed loop, its limits and the fixture kept."""

from __future__ import annotations

import functools
import pickle

import mujoco
import numpy as np
import pytest

from iiwa_mj.arm.loader import load_arm, load_model, models_dir
from iiwa_mj.arm.model import ArmModel
from iiwa_mj.arm.profile import load_profile
from iiwa_mj.arm.spec import BUILTIN_ARM, ArmSpec
from iiwa_mj.bench.peer_mink import PeerUnavailableError
from iiwa_mj.control.solution import RawAnswer, TickStatus
from iiwa_mj.errors import IiwaMjError, InvalidInputError, SimulationError, SolverError
from iiwa_mj.sim.config import RunConfig
from iiwa_mj.sim.goals import SteppedGoal
from iiwa_mj.sim.loop import ClosedLoop
from iiwa_mj.sim.recorder import BLOCK_TICKS, Recorder
from iiwa_mj.sim.scenarios import SCENARIOS
from iiwa_mj.sim.simulate import simulate
from iiwa_mj.view.gl import GLBackendError
from iiwa_mj.view.live import NoDisplayError
from tests.arms import ARM_PROFILES

ARM_IDS = [p.stem for p in ARM_PROFILES]
STEP_SLACK = 1 + 1e-12  # |dq| may meet qdot_max dt to rounding, never pass it


@functools.cache
def _spec(path: str) -> ArmSpec:
    return load_profile(path)


@functools.cache
def _arm(path: str) -> ArmModel:
    return load_arm(_spec(path))


def reachable_goals(arm: ArmModel, count: int, seed: int) -> list[tuple[float, ...]]:
    """Tip positions of seeded random configurations in the central 90 % of the ranges, 0.1 m above the floor."""
    rng = np.random.default_rng(seed)
    data = mujoco.MjData(arm.model)
    mid, half = (arm.q_lower + arm.q_upper) / 2, 0.45 * (arm.q_upper - arm.q_lower)
    goals: list[tuple[float, ...]] = []
    while len(goals) < count:
        if arm.keyframe is not None:
            mujoco.mj_resetDataKeyframe(arm.model, data, arm.keyframe)
        data.qpos[arm.qpos_adr] = mid + half * rng.uniform(-1.0, 1.0, arm.nq)
        mujoco.mj_kinematics(arm.model, data)
        tip = data.site_xpos[arm.tip_site_id].copy()
        if tip[2] >= 0.1 and np.linalg.norm(tip[:2] - arm.shoulder[:2]) >= 0.15:
            goals.append(tuple(tip.tolist()))
    return goals


def assert_limits_kept(result) -> None:
    """Every commanded angle inside the limits and every step within the rated speed."""
    rec = result.record
    assert np.all(rec.q_cmd >= rec.q_lower) and np.all(rec.q_cmd <= rec.q_upper)
    assert np.all(np.abs(rec.dq) <= rec.step_max * STEP_SLACK)
    assert result.summary.min_limit_margin_rad >= 0.0 and result.summary.max_speed_ratio <= STEP_SLACK


@pytest.mark.parametrize("fixture", ["sphere", "none"])
@pytest.mark.parametrize("profile", ARM_PROFILES, ids=ARM_IDS)
def test_arm_converges_to_reachable_goals_within_its_limits(profile, fixture: str) -> None:
    """From its start pose each arm reaches seeded reachable goals to 0.1 mm, never breaking a limit."""
    arm = _arm(str(profile))
    for goal in reachable_goals(arm, 3, seed=11):
        result = simulate(RunConfig(goal=goal, arm=_spec(str(profile)), fixture=fixture), arm)
        assert result.summary.status == "converged", (goal, result.summary.status)
        assert result.summary.final_error_m <= 1e-4
        assert result.summary.holds == 0
        assert_limits_kept(result)
        if fixture == "sphere":
            assert result.summary.max_error_after_capture_m <= 3e-3


@pytest.mark.parametrize("profile", ARM_PROFILES, ids=ARM_IDS)
def test_runs_are_deterministic(profile) -> None:
    """The same inputs give the same motion, bit for bit, on every arm."""
    arm = _arm(str(profile))
    config = RunConfig(goal=reachable_goals(arm, 1, seed=3)[0], arm=_spec(str(profile)), max_time_s=1.0)
    first, second = simulate(config, arm).record, simulate(config, arm).record
    for name in ("q", "q_cmd", "dq", "tip", "error"):
        np.testing.assert_array_equal(getattr(first, name), getattr(second, name))


@pytest.mark.parametrize("profile", ARM_PROFILES, ids=ARM_IDS)
def test_a_faulted_answer_is_never_commanded(profile) -> None:
    """A NaN answer at one tick holds the command there, on every arm; the run goes on and converges."""
    arm = _arm(str(profile))

    calls = iter(range(10**9))

    def nan_at_tick_5(raw: RawAnswer) -> RawAnswer:
        return raw._replace(x=np.full_like(raw.x, np.nan)) if next(calls) == 5 else raw

    config = RunConfig(goal=reachable_goals(arm, 1, seed=5)[0], arm=_spec(str(profile)))
    result = simulate(config, arm, solver_fault=nan_at_tick_5)
    rec = result.record
    assert rec.status[5] == TickStatus.NOT_FINITE
    np.testing.assert_array_equal(rec.q_cmd[5], rec.q_cmd[4])
    np.testing.assert_array_equal(rec.dq[5], 0.0)
    assert result.summary.holds_by_reason == {"not_finite": 1}
    assert result.summary.converged
    assert_limits_kept(result)


def test_gripper_actuator_is_never_written() -> None:
    """The Panda's gripper actuator, between the arm's in ctrl, keeps its keyframe command every tick."""
    spec = _spec(str(ARM_PROFILES[2]))
    arm = _arm(str(ARM_PROFILES[2]))
    gripper = sorted(set(range(arm.model.nu)) - set(arm.ctrl_adr.tolist()))
    assert gripper == [4]  # the test model puts it among the arm's actuators
    held = float(arm.model.key_ctrl[arm.keyframe][4])

    class Watch:
        seen: list[float] = []

        def start(self, loop: ClosedLoop) -> None:
            self.seen.append(float(loop.data.ctrl[4]))

        def tick(self, loop: ClosedLoop, k: int, solution: object) -> None:
            self.seen.append(float(loop.data.ctrl[4]))

        def finish(self, loop: ClosedLoop) -> None:
            pass

    watch = Watch()
    goal = reachable_goals(arm, 1, seed=2)[0]
    loop = ClosedLoop(RunConfig(goal=goal, arm=spec), arm, observers=(watch,))
    assert loop.run().status == "converged"
    assert len(watch.seen) > 100 and set(watch.seen) == {held}
    # ... while the arm's actuators carry the command.
    np.testing.assert_array_equal(loop.data.ctrl[arm.ctrl_adr], loop.controller.q_cmd)


def test_arm_after_a_free_body_reads_and_moves_its_own_joints() -> None:
    """With a free box first in qpos, the arm's joints sit at qpos 7.. and the box stays where the keyframe put it."""
    arm = _arm(str(ARM_PROFILES[3]))
    assert arm.qpos_adr.tolist() == list(range(7, 13)) and arm.dof_adr.tolist() == list(range(6, 12))
    goal = reachable_goals(arm, 1, seed=4)[0]
    loop = ClosedLoop(RunConfig(goal=goal, arm=_spec(str(ARM_PROFILES[3]))), arm)
    assert loop.run().status == "converged"
    np.testing.assert_allclose(loop.data.qpos[:3], arm.model.key_qpos[arm.keyframe][:3], atol=1e-3)
    np.testing.assert_array_equal(loop.meas.q, loop.data.qpos[7:13])


def test_profile_of_the_iiwa_moves_as_the_builtin_arm() -> None:
    """The iiwa read from its MJCF through models/iiwa14.toml makes the built-in arm's motion, bit for bit."""
    spec = load_profile(models_dir() / "iiwa14.toml")
    builtin, from_file = load_model(), load_arm(spec)
    assert from_file.joint_names == builtin.joint_names
    np.testing.assert_array_equal(from_file.qdot_max, builtin.qdot_max)
    for scenario in SCENARIOS[:2]:
        a = simulate(scenario.config(), builtin).record
        b = simulate(scenario.config(arm=spec), from_file).record
        for name in ("t", "q", "qdot", "q_cmd", "dq", "tip", "error"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


@pytest.mark.parametrize("profile", ARM_PROFILES, ids=ARM_IDS)
def test_reach_sphere_holds_every_pose_and_the_shoulder_never_moves(profile) -> None:
    """Over random configurations the tip stays within reach_m of the shoulder, which stays put."""
    arm = _arm(str(profile))
    rng = np.random.default_rng(8)
    data = mujoco.MjData(arm.model)
    for _ in range(200):
        data.qpos[arm.qpos_adr] = rng.uniform(arm.q_lower, arm.q_upper)
        mujoco.mj_kinematics(arm.model, data)
        assert np.linalg.norm(data.site_xpos[arm.tip_site_id] - arm.shoulder) <= arm.reach_m + 1e-9
        anchors = data.xanchor[arm.joint_ids]
        assert np.min(np.linalg.norm(anchors - arm.shoulder, axis=1)) < 1e-9  # the shoulder is a joint's anchor


def test_a_run_never_changes_the_model_it_is_given(arm: ArmModel) -> None:
    """A 2 kHz run steps physics at 0.5 ms on a copy; the caller's model keeps its 1 ms step."""
    before = arm.model.opt.timestep
    result = simulate(SCENARIOS[0].config(rate_hz=2000, max_time_s=0.05), arm)
    assert arm.model.opt.timestep == before == 0.001
    assert result.record.t[1] - result.record.t[0] == pytest.approx(0.0005)
    assert arm.with_timestep(0.0005) is arm.with_timestep(0.0005)  # one copy per step, kept


@pytest.mark.parametrize("every", [1, 7, 0])
def test_record_policy_keeps_its_rows_and_sums_up_every_tick(every: int) -> None:
    """Every k-th tick keeps exactly the full record's rows k apart; with none kept the summary is the same."""
    config = SCENARIOS[3].config()
    full = simulate(config)
    thin = simulate(RunConfig(**{**config.__dict__, "record_every": every}))
    if every == 0:
        assert thin.record is None
    else:
        for name in ("t", "q", "q_cmd", "dq", "error", "status"):
            np.testing.assert_array_equal(getattr(thin.record, name), getattr(full.record, name)[::every])
    a, b = full.summary.to_dict(), thin.summary.to_dict()
    for key, value in a.items():
        if isinstance(value, float):
            assert b[key] == pytest.approx(value, rel=1e-12, abs=1e-15), key
        else:
            assert b[key] == value, key


def test_recorder_memory_is_bounded_by_the_policy() -> None:
    """A summary-only or every-k recorder buffers one block, however long the run may be."""
    step = np.ones(7)
    for every in (0, 10):
        recorder = Recorder(every, 10_000_000, 7, step, -step, step)
        assert max(len(v) for v in recorder.rows.values()) == BLOCK_TICKS
    assert len(Recorder(1, 5000, 7, step, -step, step).rows["q"]) == 5000


def test_goal_source_moves_the_goal_and_a_repeat_keeps_the_capture() -> None:
    """A stepped goal moves the marker and the controller's goal; the same goal again keeps the capture."""
    config = SCENARIOS[0].config(max_time_s=6.0)
    goals = iter([(-0.45, 0.05, 0.15)])
    source = SteppedGoal(config.goal, lambda: next(goals), period_ticks=2000)
    arm = load_model()
    loop = ClosedLoop(config, arm, source, stop=False, ticks=2500)
    loop.run()
    np.testing.assert_array_equal(loop.controller.goal, (-0.45, 0.05, 0.15))
    np.testing.assert_array_equal(loop.data.mocap_pos[arm.goal_mocap_id], (-0.45, 0.05, 0.15))
    problem = loop.controller.problem
    assert source.jumps == 1 and loop.error < 0.02
    problem.captured = True
    loop.controller.set_goal(np.array([-0.45, 0.05, 0.15]))
    assert problem.captured
    loop.controller.set_goal(np.array([-0.45, 0.05, 0.16]))
    assert not problem.captured


ERRORS = [
    IiwaMjError("root"),
    InvalidInputError("goal", "[0.3, nan, 0.7] holds a NaN or infinity; accepted: 3 finite numbers [m]"),
    SolverError("OSQP setup failed: x"),
    SimulationError("MuJoCo warning mjWARN_BADQACC by t = 0.1 s"),
    PeerUnavailableError("the mink peer needs 'mink'"),
    GLBackendError("MUJOCO_GL=egl could not create a context"),
    NoDisplayError("no display: set DISPLAY (or WAYLAND_DISPLAY), or run it under xvfb-run"),
]


def test_every_package_error_class_is_covered() -> None:
    """The list above holds every exception class the package defines (so the pickle test sees them all)."""
    import iiwa_mj

    def subclasses(cls: type) -> set[type]:
        return {cls} | {s for c in cls.__subclasses__() for s in subclasses(c)}

    defined = {c for c in subclasses(IiwaMjError) if c.__module__.startswith(iiwa_mj.__name__)}
    assert defined == {type(e) for e in ERRORS}


@pytest.mark.parametrize("error", ERRORS, ids=lambda e: type(e).__name__)
def test_errors_cross_processes(error: IiwaMjError) -> None:
    """Every package error pickles and unpickles to an equal one, its fields and message kept."""
    back = pickle.loads(pickle.dumps(error))
    assert back == error and type(back) is type(error) and str(back) == str(error)
    if isinstance(error, InvalidInputError):
        assert (back.field, back.detail) == (error.field, error.detail)


def test_builtin_spec_round_trips_through_a_saved_config() -> None:
    """A config's arm survives to_dict / from_dict (what summary.json keeps), built-in and from a profile."""
    for spec in (BUILTIN_ARM, _spec(str(ARM_PROFILES[0]))):
        config = RunConfig(goal=(0.3, 0.2, 0.4), arm=spec, q0=None)
        assert RunConfig.from_dict(config.to_dict()) == config
