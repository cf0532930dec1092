"""The orientation maths: quaternions, the SO(3) log, the axis error, against scipy and finite differences."""

from __future__ import annotations

import math
import re

import mujoco
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from iiwa_mj.control.orientation import (
    OrientationGoal,
    axis_error,
    check_axis,
    check_quaternion,
    check_tolerance_deg,
    matrix_to_quat,
    quat_to_matrix,
    rotation_log,
)
from iiwa_mj.errors import InvalidInputError
from iiwa_mj.sim.config import RunConfig


def _wxyz(rotation: Rotation) -> np.ndarray:
    x, y, z, w = rotation.as_quat()
    return np.array([w, x, y, z])


def test_quaternion_matrix_round_trip_matches_scipy():
    rng = np.random.default_rng(3)
    for rotation in Rotation.random(50, random_state=rng):
        quat = _wxyz(rotation)
        np.testing.assert_allclose(quat_to_matrix(quat), rotation.as_matrix(), atol=1e-12)
        back = np.array(matrix_to_quat(rotation.as_matrix()))
        assert back[0] >= 0.0
        assert min(np.linalg.norm(back - quat), np.linalg.norm(back + quat)) < 1e-9


def test_rotation_log_matches_scipy_rotvec_including_near_pi():
    rng = np.random.default_rng(4)
    vectors = [Rotation.random(random_state=rng).as_rotvec() for _ in range(50)]
    axis = np.array([0.3, -0.4, 0.5]) / np.linalg.norm([0.3, -0.4, 0.5])
    vectors += [axis * angle for angle in (1e-9, 1e-4, 0.5, math.pi - 1e-6)]
    for v in vectors:
        got = rotation_log(Rotation.from_rotvec(v).as_matrix())
        np.testing.assert_allclose(got, v, atol=1e-8)
    assert np.array_equal(rotation_log(np.eye(3)), np.zeros(3))


def test_axis_error_turns_the_axis_onto_the_goal():
    rng = np.random.default_rng(5)
    for _ in range(50):
        a, b = rng.normal(size=(2, 3))
        a, b = a / np.linalg.norm(a), b / np.linalg.norm(b)
        e = axis_error(a, b)
        assert abs(e @ a) < 1e-12  # no roll about the axis
        np.testing.assert_allclose(Rotation.from_rotvec(e).apply(a), b, atol=1e-9)
        assert np.linalg.norm(e) == pytest.approx(math.acos(np.clip(a @ b, -1, 1)), abs=1e-9)
    a = np.array([0.0, 0.0, 1.0])
    flipped = axis_error(a, -a)
    assert np.linalg.norm(flipped) == pytest.approx(math.pi)
    np.testing.assert_allclose(Rotation.from_rotvec(flipped).apply(a), -a, atol=1e-12)
    assert np.array_equal(axis_error(a, a), np.zeros(3))


def test_pose_error_takes_the_tip_frame_onto_the_goal():
    rng = np.random.default_rng(6)
    for _ in range(20):
        goal_r, tip_r = Rotation.random(2, random_state=rng)
        goal = OrientationGoal.pose(_wxyz(goal_r))
        e = goal.error(tip_r.as_matrix())
        turned = Rotation.from_rotvec(e).as_matrix() @ tip_r.as_matrix()
        np.testing.assert_allclose(turned, goal_r.as_matrix(), atol=1e-9)
        assert goal.error_deg(tip_r.as_matrix()) == pytest.approx(math.degrees((goal_r * tip_r.inv()).magnitude()))
        # MuJoCo's row-major site_xmat is accepted as it is.
        assert goal.error_deg(tip_r.as_matrix().reshape(9)) == pytest.approx(goal.error_deg(tip_r.as_matrix()))


def test_error_moves_by_minus_jr_dq_to_first_order(arm):
    """The linearisation stage 2 relies on: e(q + dq) - e(q) = -Jr dq (pose), -(I - a a') Jr dq (axis)."""
    model, data = arm.model, mujoco.MjData(arm.model)
    rng = np.random.default_rng(7)
    q = 0.5 * (arm.q_lower + arm.q_upper) + rng.uniform(-1, 1, arm.nq) * 0.5
    data.qpos[arm.qpos_adr] = q
    mujoco.mj_forward(model, data)
    jacr = np.zeros((3, model.nv))
    mujoco.mj_jacSite(model, data, None, jacr, arm.tip_site_id)
    jr = jacr[:, arm.dof_adr]
    tip_r = data.site_xmat[arm.tip_site_id].reshape(3, 3).copy()
    goal_r = Rotation.from_rotvec([0.2, -0.1, 0.3]) * Rotation.from_matrix(tip_r)  # 0.37 rad away
    goals = [OrientationGoal.pose(_wxyz(goal_r)), OrientationGoal.tool_axis(goal_r.as_matrix()[:, 2])]
    dq = rng.normal(size=arm.nq) * 1e-6
    data.qpos[arm.qpos_adr] = q + dq
    mujoco.mj_forward(model, data)
    moved = data.site_xmat[arm.tip_site_id].reshape(3, 3).copy()
    a = tip_r[:, 2]
    for goal, M in zip(goals, (jr, jr - np.outer(a, a @ jr)), strict=True):
        change = goal.error(moved) - goal.error(tip_r)
        # The log's derivative is the identity only at zero error: within the error's own size, 0.37 rad.
        assert np.linalg.norm(change + M @ dq) <= 0.2 * np.linalg.norm(M @ dq)
    # At zero error the linearisation is exact to second order.
    at = OrientationGoal.pose(matrix_to_quat(tip_r))
    np.testing.assert_allclose(at.error(moved), -jr @ dq, atol=1e-10)


@pytest.mark.parametrize(
    ("check", "value", "words"),
    [
        (check_quaternion, (0, 0, 0, 0), "is zero"),
        (check_quaternion, (1, 0, 0), "expected 4 numbers"),
        (check_quaternion, (math.nan, 0, 0, 1), "NaN"),
        (check_axis, (0, 0, 0), "is zero"),
        (check_axis, (0, 1, math.inf), "NaN or infinity"),
        (check_axis, (1, 0, 0, 0), "expected 3 numbers"),
        (check_tolerance_deg, 0.0, "(0, 10] deg"),
        (check_tolerance_deg, -1.0, "(0, 10] deg"),
        (check_tolerance_deg, 10.5, "(0, 10] deg"),
        (check_tolerance_deg, math.nan, "(0, 10] deg"),
    ],
)
def test_bad_orientation_input_names_the_field(check, value, words):
    with pytest.raises(InvalidInputError, match=re.escape(words)):
        check(value)


def test_inputs_are_normalised_and_config_keeps_them():
    assert check_quaternion((0, 2, 0, 0)) == (0.0, 1.0, 0.0, 0.0)
    assert check_axis((0, 0, -3)) == (0.0, 0.0, -1.0)
    config = RunConfig(goal=(0.5, 0, 0.4), goal_axis=(1, 1, 0))
    assert config.goal_axis == pytest.approx((math.sqrt(0.5), math.sqrt(0.5), 0.0))
    assert config.orientation_goal() == OrientationGoal.tool_axis((1, 1, 0))
    saved = config.to_dict()
    assert RunConfig.from_dict(saved) == config
    plain = RunConfig(goal=(0.5, 0, 0.4)).to_dict()
    assert not {"goal_quat", "goal_axis", "orientation_tolerance_deg"} & set(plain)
    with pytest.raises(InvalidInputError, match="goal_axis: given with goal_quat"):
        RunConfig(goal=(0.5, 0, 0.4), goal_quat=(1, 0, 0, 0), goal_axis=(0, 0, 1))
