"""Recovery from a stall: goal poses found by kinematics, the joint-space transfer, and runs it rescues."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from iiwa_mj.arm.model import ArmModel
from iiwa_mj.arm.sensor import Measurement, Sensor
from iiwa_mj.control.controller import TRANSFER_RAMP_S, TRANSFER_SLOW_M, Controller
from iiwa_mj.control.recovery import POSE_RANGE_SHARE, POSE_TOLERANCE_M, GoalPoses
from iiwa_mj.control.weights import ObjectiveWeights
from iiwa_mj.errors import InvalidInputError
from iiwa_mj.sim.config import RunConfig
from iiwa_mj.sim.simulate import simulate

# From the any-start yardstick (seed 1): without recovery the base ends on its limit with the free joints
# singular in the error's direction (20 mm away), and one that stalls 0.9 mm away, inside the fixture.
HELD_BY_THE_BASE = (
    (0.640203, -0.266522, 1.105689),
    (-1.506509, -1.416487, -1.138062, -1.511233, 2.181302, -1.306086, 0.655052),
)
CAPTURED_ON_THE_BASE_LIMIT = (
    (-0.562318, -0.381251, 1.033238),
    (2.146797, 1.733336, 0.30461, 0.734833, -0.529179, -1.638215, -0.737714),
)


def _tip(arm: ArmModel, q: np.ndarray) -> np.ndarray:
    data = mujoco.MjData(arm.model)
    data.qpos[arm.qpos_adr] = q
    mujoco.mj_forward(arm.model, data)
    return data.site_xpos[arm.tip_site_id].copy(), data.ncon


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_goal_pose_puts_the_tip_on_the_goal_inside_the_ranges_clear_of_the_floor(arm: ArmModel, seed: int) -> None:
    """A pose found for the tip of a random pose: its tip within POSE_TOLERANCE_M (by an independent mj_forward),
    every joint inside POSE_RANGE_SHARE of its range, no contact."""
    rng = np.random.default_rng(seed)
    mid, half = 0.5 * (arm.q_lower + arm.q_upper), 0.5 * (arm.q_upper - arm.q_lower)
    goal, _ = _tip(arm, mid + rng.uniform(-0.8, 0.8, 7) * half)
    q_now = mid + rng.uniform(-0.9, 0.9, 7) * half
    pose = GoalPoses(arm, seed=seed).search(goal, q_now)
    assert pose is not None
    tip, contacts = _tip(arm, pose.q)
    assert np.linalg.norm(tip - goal) <= POSE_TOLERANCE_M
    assert np.all(np.abs(pose.q - mid) <= POSE_RANGE_SHARE * half + 1e-12)
    assert contacts == 0
    assert pose.transfer_s == pytest.approx(float(np.max(np.abs(pose.q - q_now) / arm.qdot_max)))


def _at_mid_range(arm: ArmModel) -> tuple[mujoco.MjData, np.ndarray, Measurement]:
    """The arm at rest with every joint at the middle of its range: its data, the pose and a measurement."""
    data = mujoco.MjData(arm.model)
    q0 = 0.5 * (arm.q_lower + arm.q_upper)
    data.qpos[arm.qpos_adr] = q0
    mujoco.mj_forward(arm.model, data)
    return data, q0, Sensor(arm).read(data)


def test_no_goal_pose_beyond_reach(arm: ArmModel) -> None:
    """A goal 1 m beyond the reach sphere gets no pose."""
    goal = arm.shoulder + np.array([0.0, 0.0, arm.reach_m + 1.0])
    assert GoalPoses(arm).search(goal, 0.5 * (arm.q_lower + arm.q_upper)) is None


def test_transfer_moves_along_the_joint_line_within_a_step_a_tick_and_arrives(arm: ArmModel) -> None:
    """A transfer's commands lie on the segment to the target, move each joint at most a step a tick, all
    arriving on the same tick, exactly at the target, in the time of a trapezoidal profile; then the QP runs again."""
    data, q0, meas = _at_mid_range(arm)
    dt = 1 / 500
    # A goal far from the tip: the transfer does not slow for it (TRANSFER_SLOW_M) nor hand over.
    controller = Controller(arm, dt, ObjectiveWeights(), meas.tip + np.array([0.0, 0.0, 0.5]), q0, meas)
    target = q0 + np.array([1.0, -0.5, 0.2, 0.0, 0.3, -0.1, 0.05])
    controller.start_transfer(target)
    step = arm.qdot_max * dt
    ticks = 0
    while controller.transferring:
        before = controller.q_cmd.copy()
        solution = controller.step(meas)
        ticks += 1
        assert solution.ok and solution.iterations == 0
        assert np.all(np.abs(controller.q_cmd - before) <= step * (1 + 1e-12))
        along = (controller.q_cmd - q0) / (target - q0 + (target == q0))
        moving = target != q0
        assert np.allclose(along[moving], along[moving][0], atol=1e-12)  # on the segment
    np.testing.assert_array_equal(controller.q_cmd, target)
    # At full speed in between, ramping up and down over TRANSFER_RAMP_S (a trapezoid: one ramp's time more).
    full_speed_ticks = float(np.max(np.abs(target - q0) / step))
    assert full_speed_ticks <= ticks <= full_speed_ticks + TRANSFER_RAMP_S / dt + 2
    assert controller.step(meas).osqp_status == "solved"  # the QP again
    with pytest.raises(InvalidInputError, match="q_target"):
        controller.start_transfer(arm.q_upper + 0.1)


def test_a_start_the_base_limit_holds_back_converges_after_a_recovery(arm: ArmModel) -> None:
    """From a start that stalls with the base on its limit, the run transfers to a goal pose and converges
    within 10 s, every command inside the limits and within a step, the fixture kept."""
    goal, q0 = HELD_BY_THE_BASE
    result = simulate(RunConfig(goal=goal, q0=q0, r=0.0), arm)
    s = result.summary
    assert s.status == "converged" and s.recoveries >= 1
    assert s.min_limit_margin_rad >= 0.0 and s.max_speed_ratio <= 1.0 + 1e-9
    assert s.max_error_after_capture_m is not None and s.max_error_after_capture_m <= 3e-3
    assert np.count_nonzero(result.record.iterations == 0) > 100  # the transfer's ticks solve no QP


@pytest.mark.parametrize("collisions", [True, False])
def test_a_stall_inside_the_sphere_on_the_base_limit_goes_round_again(arm: ArmModel, collisions: bool) -> None:
    """A run whose tip stalls inside the 3 mm sphere with the base on its limit and the other joints singular
    for the tip (which ended 'joint_limits' 0.9 mm away before issue 23) goes round again: one recovery, the
    tip out of the sphere and back, converged, and the capture figure counted afresh from the re-capture."""
    goal, q0 = CAPTURED_ON_THE_BASE_LIMIT
    result = simulate(RunConfig(goal=goal, q0=q0, r=0.0, collisions=collisions), arm)
    s, record = result.summary, result.record
    assert s.status == "converged" and s.recoveries == 1
    assert s.final_error_m <= 1e-4
    inside = np.flatnonzero(record.error <= 3e-3)
    first_in = int(inside[0])
    left = first_in + int(np.flatnonzero(record.error[first_in:] > 3e-3)[0])  # it went round again
    assert record.error[left:].max() > 0.05
    back = left + int(np.flatnonzero(record.error[left:] <= 3e-3)[0])
    assert s.max_error_after_capture_m == pytest.approx(float(record.error[back:].max()))
    assert s.max_error_after_capture_m <= 3e-3
    assert s.min_limit_margin_rad >= 0.0 and s.max_speed_ratio <= 1.0 + 1e-9


def test_transfer_slows_near_the_goal_and_hands_over_inside_the_sphere(arm: ArmModel) -> None:
    """A transfer whose measured tip is within TRANSFER_SLOW_M moves slower in proportion; within
    TRANSFER_HANDOVER_M of the goal the QP takes the tick."""
    data, q0, meas = _at_mid_range(arm)
    dt = 1 / 500
    target = q0 + 1.5
    data.qvel[:] = 0.0
    speeds = []
    for offset in (0.5, 0.05):
        controller = Controller(arm, dt, ObjectiveWeights(), meas.tip + np.array([0.0, 0.0, offset]), q0, meas)
        controller.start_transfer(target)
        for _ in range(200 if offset > 0.3 else 400):  # past the ramp up, before the ramp down
            solution = controller.step(meas)
        speeds.append(float(np.max(np.abs(solution.dq) / (arm.qdot_max * dt))))
    assert speeds[0] == pytest.approx(1.0)
    assert speeds[1] == pytest.approx(0.05 / TRANSFER_SLOW_M, rel=1e-6)  # at rest: headed where it is
    controller = Controller(arm, dt, ObjectiveWeights(), meas.tip + np.array([0.0, 0.0, 1e-3]), q0, meas)
    controller.start_transfer(target)
    assert controller.step(meas).osqp_status == "solved" and not controller.transferring
