"""Goals with an orientation: reached to 0.1 mm and 0.1 deg, held, refused when out of reach; positions untouched."""

from __future__ import annotations

import math

import numpy as np
import pytest

from iiwa_mj import RunConfig, simulate
from iiwa_mj.arm.model import ArmModel
from iiwa_mj.control.orientation import CONE_RADIUS_DEG, OrientationGoal, quat_to_matrix
from iiwa_mj.control.solution import TIP_STEP_TOLERANCE_M, Secondary
from iiwa_mj.errors import InvalidInputError
from iiwa_mj.sim.goals import GoalSource, MocapGoal
from iiwa_mj.sim.loop import ClosedLoop
from iiwa_mj.sim.record import ORIENTATION_KEYS, RunRecord

DOWN_TURNED = (0.0, 1.0, 0.0, 0.0)
"""The tool pointing down, turned half a turn about the vertical from q0's tip frame."""

ROLL_THE_OTHER_WAY = (
    (-0.4546623179365637, 0.8091594411459476, 0.37714897945997305),
    (0.23940455775663308, -0.8882932342664479, 0.033944013123181405, 0.39047201135919696),
)
"""A reachable pose (the tip pose of a clear configuration) whose roll the iiwa's last joint reaches only the
other way round from q0: the QP alone ends 'joint_limits' 21 deg off, with joint 7 on its limit."""


def _check_pose_run(config: RunConfig, arm: ArmModel) -> None:
    result = simulate(config, arm)
    s, rec = result.summary, result.record
    assert s.status == "converged", s
    assert s.final_error_m <= config.tolerance_m
    assert s.final_orientation_error_deg <= config.orientation_tolerance_deg
    # Held once captured: the sphere and the cone.
    assert s.max_error_after_capture_m is not None and s.max_error_after_capture_m <= 3e-3
    assert s.max_orientation_error_after_capture_deg is not None
    assert s.max_orientation_error_after_capture_deg <= CONE_RADIUS_DEG
    assert s.min_limit_margin_rad >= 0.0 and s.max_speed_ratio <= 1.0 + 1e-9
    # The record's row is the angle of the tip frame it recorded.
    goal = config.orientation_goal()
    assert goal is not None and rec is not None and rec.orientation_error_deg is not None
    assert len(rec.orientation_error_deg) == rec.ticks
    out = s.to_dict()
    assert out["orientation_goal"]["kind"] == goal.kind
    assert out["orientation_goal"]["tolerance_deg"] == config.orientation_tolerance_deg


def test_a_full_pose_goal_is_reached_and_held(arm: ArmModel) -> None:
    _check_pose_run(RunConfig(goal=(0.5, 0.0, 0.4), goal_quat=DOWN_TURNED), arm)


def test_a_tool_axis_goal_is_reached_with_the_roll_free(arm: ArmModel) -> None:
    config = RunConfig(goal=(0.5, 0.0, 0.4), goal_axis=(0.0, 1.0, -1.0))
    _check_pose_run(config, arm)
    result = simulate(config, arm)
    axis = result.record.final_tool_axis
    angle = math.degrees(math.acos(np.clip(axis @ np.array(config.goal_axis), -1, 1)))
    assert angle <= config.orientation_tolerance_deg


def test_the_roll_the_other_way_round_is_reached_through_a_recovery(arm: ArmModel) -> None:
    goal, quat = ROLL_THE_OTHER_WAY
    result = simulate(RunConfig(goal=goal, goal_quat=quat, record_every=0), arm)
    s = result.summary
    assert s.status == "converged" and s.recoveries >= 1
    assert s.final_orientation_error_deg <= 0.1 and s.final_error_m <= 1e-4


@pytest.mark.parametrize(
    ("goal", "direction", "status"),
    [
        # The tool pointing back at the shoulder from 0.8 m out in front: no pose takes it.
        ((0.8, 0.0, 0.36), (-1.0, 0.0, 0.0), "unreachable"),
        # Pointing straight ahead from 0.5 m: the wrist would sit 0.28 m from the shoulder, and the elbow
        # folds only to 120 deg (141 needed).
        ((0.5, 0.0, 0.4), (1.0, 0.0, 0.0), "joint_limits"),
    ],
)
def test_an_orientation_out_of_reach_ends_unreachable_not_at_the_time_limit(arm: ArmModel, goal, direction, status):
    s = simulate(RunConfig(goal=goal, goal_axis=direction, record_every=0), arm).summary
    assert s.status == status
    assert s.final_error_m <= 1e-3 and s.final_orientation_error_deg > 45.0
    assert s.sim_time_s < 10.0


def test_a_position_goal_has_no_orientation_figures(arm: ArmModel, tmp_path) -> None:
    result = simulate(RunConfig(goal=(0.5, 0.0, 0.4), max_time_s=0.2), arm)
    assert result.record.orientation_error_deg is None
    assert not set(ORIENTATION_KEYS) & set(result.summary.to_dict())
    result.record.save_npz(tmp_path / "record.npz")
    with np.load(tmp_path / "record.npz") as npz:
        assert "orientation_error_deg" not in npz.files
    assert RunRecord.load_npz(tmp_path / "record.npz").orientation_error_deg is None


class _StageTwoAudit:
    """Checks every commanded stage-2 answer of a pose goal against its constraints, apart from OSQP."""

    def __init__(self) -> None:
        self.checked = 0

    def start(self, loop: ClosedLoop) -> None:
        pass

    def finish(self, loop: ClosedLoop) -> None:
        pass

    def tick(self, loop: ClosedLoop, k: int, solution) -> None:
        if solution.secondary != Secondary.COMMANDED:
            return
        problem = loop.controller.problem
        qp = problem.secondary_snapshot()
        n = problem.n
        z = solution.dq / problem.scale
        tol = 1e-6
        # The joint box (the position and speed limits).
        assert np.all(z >= qp.lower[:n] - tol) and np.all(z <= qp.upper[:n] + tol)
        # The tip step: stage 1's, shortened at most to alpha's lower bound, never turned.
        y1 = np.array(problem.fixed_tip_step)
        step = problem.tip_step(z, np.zeros(3))
        if np.linalg.norm(y1) > 1e-9:
            low = qp.lower[n + 3]
            alpha = min(1.0, max(low, float(step @ y1 / (y1 @ y1))))
            np.testing.assert_array_less(np.abs(step - alpha * y1), TIP_STEP_TOLERANCE_M / problem.fixture_scale * 1.01)
        # Every distance row set this tick holds as far as stage 1 kept it.
        assert problem.distance_excess(z) * problem.fixture_scale <= 1e-6 or problem.distance.count == 0
        self.checked += 1


def test_stage_two_answers_keep_the_box_the_tip_step_and_the_rows(arm: ArmModel) -> None:
    config = RunConfig(goal=(0.3, 0.5, 0.7), goal_quat=(0.0, 0.7071, 0.7071, 0.0))
    audit = _StageTwoAudit()
    loop = ClosedLoop(config, config.arm_limits(arm), observers=[audit], ticks=1500)
    loop.run()
    assert audit.checked > 1000


def test_an_orientation_goal_is_driven_by_stage_two_on_every_tick_it_can(arm: ArmModel) -> None:
    """The orientation's stage 2 runs after a full stage 1 too (a position goal's skips it there)."""
    config = RunConfig(goal=(0.5, 0.0, 0.4), goal_quat=DOWN_TURNED, record_every=0)
    loop = ClosedLoop(config, config.arm_limits(arm), ticks=1000)
    loop.run()
    solver = loop.controller.solver
    assert solver.secondary_runs == 1000
    assert loop.controller.problem.stage2.after_full
    assert OrientationGoal.pose(DOWN_TURNED).error_deg(loop.meas.tip_matrix) < 180.0


@pytest.mark.parametrize("field", ["goal_quat", "goal_axis"])
def test_the_orientation_reaches_the_controller(arm: ArmModel, field: str) -> None:
    value = DOWN_TURNED if field == "goal_quat" else (0.0, 0.0, -1.0)
    config = RunConfig(goal=(0.5, 0.0, 0.4), max_time_s=0.01, **{field: value})
    loop = ClosedLoop(config, config.arm_limits(arm))
    loop.run()
    assert loop.controller.orientation == config.orientation_goal()
    assert loop.controller.problem.stage2.has_orientation


class _Turning(GoalSource):
    """A fixed point whose goal orientation turns once, at tick ``at``."""

    static = False

    def __init__(self, position, later: OrientationGoal, at: int) -> None:
        super().__init__(position)
        self._later, self._at = later, at

    def update(self, tick: int, t: float) -> bool:
        if tick == self._at:
            self.orientation = self._later
            return True
        return False


def test_a_goal_orientation_that_turns_is_followed_and_its_capture_starts_afresh(arm: ArmModel) -> None:
    config = RunConfig(goal=(0.5, 0.0, 0.4), goal_quat=DOWN_TURNED)
    later = OrientationGoal.pose((0.0, 0.7071068, 0.7071068, 0.0))  # 90 deg about the vertical
    result = simulate(config, arm, goal=_Turning(config.goal, later, 2100))  # just before it converges
    s, rec = result.summary, result.record
    assert s.status == "converged"
    assert later.error_deg(_final_matrix(arm, rec.final_q)) <= 0.1
    # The jump restarted the capture: the angle after it rose to 90 deg and that is not a cone left.
    assert rec.orientation_error_deg[2100] > 80.0
    assert s.max_orientation_error_after_capture_deg is not None and s.max_orientation_error_after_capture_deg <= 1.0


def _final_matrix(arm: ArmModel, q: np.ndarray) -> np.ndarray:
    import mujoco

    data = mujoco.MjData(arm.model)
    data.qpos[arm.qpos_adr] = q
    mujoco.mj_kinematics(arm.model, data)
    return data.site_xmat[arm.tip_site_id].copy()


def test_a_turned_marker_turns_the_goal(arm: ArmModel) -> None:
    """The goal marker a viewer drags: turned (Ctrl + left-drag writes its mocap quaternion), it turns the goal."""
    import mujoco

    for kind, value in (("goal_quat", DOWN_TURNED), ("goal_axis", (0.0, 0.0, -1.0))):
        config = RunConfig(goal=(0.5, 0.0, 0.4), record_every=0, **{kind: value})
        source = MocapGoal(arm.model.body(arm.goal_body_id).name)
        loop = ClosedLoop(config, config.arm_limits(arm), goal=source, ticks=1)
        loop.run()
        data = loop.data
        mocap = source._mocap_id  # noqa: SLF001 - the test reads where the source looks
        start = source.orientation
        assert start is not None and start.error_deg(quat_to_matrix(data.mocap_quat[mocap])) < 1e-6
        turned = np.zeros(4)
        mujoco.mju_axisAngle2Quat(turned, np.array([1.0, 0.0, 0.0]), 0.5)
        data.mocap_quat[mocap] = turned
        assert source.update(1, float(data.time) + 0.002) and not source.settled
        assert source.orientation is not start and source.orientation.kind == start.kind
        assert source.orientation.error_deg(quat_to_matrix(turned)) < 1e-6


def test_a_turn_of_another_kind_is_refused(arm: ArmModel) -> None:
    config = RunConfig(goal=(0.5, 0.0, 0.4), goal_quat=DOWN_TURNED, max_time_s=0.01)
    loop = ClosedLoop(config, config.arm_limits(arm))
    loop.run()
    with pytest.raises(InvalidInputError, match="orientation: a 'axis' goal orientation for a run with 'pose'"):
        loop.controller.set_orientation(OrientationGoal.tool_axis((0, 0, 1)))
    plain = RunConfig(goal=(0.5, 0.0, 0.4), max_time_s=0.01)
    source = GoalSource(plain.goal)
    source.orientation = OrientationGoal.pose(DOWN_TURNED)
    with pytest.raises(InvalidInputError, match="goal_quat: none, with a goal source that carries an orientation"):
        ClosedLoop(plain, plain.arm_limits(arm), goal=source).run()


def test_a_certified_transfer_is_followed_where_distance_rows_act() -> None:
    """On the Panda-like arm the start's transfer passes near the arm's own links: cut where a distance row acts,
    it left the tool 59 deg off ('blocked'); certified clear by d_s + 5 mm, it is followed to the pose."""
    from iiwa_mj.arm.profile import load_profile
    from tests.arms import ARMS_DIR

    spec = load_profile(ARMS_DIR / "panda_like.toml")
    config = RunConfig(
        goal=(-0.10316997378810326, 0.29441202192473737, 1.165681049374932),
        goal_quat=(0.5622926863536727, 0.03298984826254893, -0.6123538987797511, -0.5547623882654825),
        arm=spec,
        record_every=0,
    )
    s = simulate(config).summary
    assert s.status == "converged" and s.recoveries >= 1
    assert s.distance_active_ticks > 0  # rows acted while the line was followed
    nearest = min(d for d in (s.min_distance_floor_m, s.min_distance_self_m) if d is not None)
    assert nearest >= config.safety_distance_m - 1e-4
