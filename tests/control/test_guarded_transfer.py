"""Guarded transfers (issue 23): a certified line followed where distance rows act, each step the largest
share of itself the rows allow, and a plan's corners taken in turn."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from iiwa_mj.arm.model import ArmModel
from iiwa_mj.arm.sensor import Measurement, Sensor
from iiwa_mj.control.blocks.distance import DistanceSlots
from iiwa_mj.control.controller import CORNER_MIN_SHARE, GUARD_WAIT_S, TRANSFER_RAMP_S, Controller
from iiwa_mj.control.layout import Scaling
from iiwa_mj.control.weights import ObjectiveWeights

DT = 1 / 500


def _at_mid_range(arm: ArmModel) -> tuple[np.ndarray, Measurement]:
    data = mujoco.MjData(arm.model)
    q0 = 0.5 * (arm.q_lower + arm.q_upper)
    data.qpos[arm.qpos_adr] = q0
    mujoco.mj_forward(arm.model, data)
    return q0, Sensor(arm).read(data)


def _brute_share(rows: np.ndarray, bounds: np.ndarray, z: np.ndarray) -> float:
    """The largest t on a fine grid of [0, 1] with rows @ (t z) >= bounds, or -1 where none (the slow way)."""
    ts = np.linspace(0.0, 1.0, 100001)
    ok = np.all(np.outer(ts, rows @ z) >= bounds - 1e-12, axis=1)
    return float(ts[ok].max()) if ok.any() else -1.0


@pytest.mark.parametrize("seed", range(40))
def test_share_is_the_largest_step_share_the_rows_allow(arm: ArmModel, seed: int) -> None:
    """DistanceSlots.share against a brute-force grid: rows closing pairs outside d_s (bounds <= 0), rows
    that must open pairs inside it (bounds > 0), and none."""
    rng = np.random.default_rng(seed)
    n, slots = arm.nq, 8
    scaling = Scaling.of(arm.qdot_max, DT)
    distance = DistanceSlots(slots, n, scaling, np.zeros((n, slots)), np.zeros(slots))
    count = int(rng.integers(0, slots + 1))
    coeffs = rng.normal(size=(count, n))
    lower = rng.normal(scale=0.002, size=count) - (0.0 if seed % 3 == 0 else 0.002)
    distance.set_rows(coeffs, lower)
    z = rng.normal(size=n)
    share = distance.share(z)
    expected = _brute_share(distance.rows[:count], np.array(distance.bounds[:count]), z)
    if expected < 0.0:
        assert share == -1.0
    else:
        assert share == pytest.approx(expected, abs=2e-5)
        assert np.all(distance.rows[:count] @ (share * z) >= np.array(distance.bounds[:count]) - 1e-12)


def _closing_row(controller: Controller, target: np.ndarray, share: float) -> None:
    """A distance row that the transfer's full-speed step closes at 1 / share times what the row allows."""
    direction = (target - controller.q_cmd) / np.max(np.abs(target - controller.q_cmd) / (controller.problem.scale))
    c = -direction / np.linalg.norm(direction)  # the step closes the pair at |c . step| per tick
    closing = float(c @ direction)
    controller.problem.set_distance_rows(c[None, :], [share * closing])


def test_a_guarded_transfer_is_followed_where_a_row_acts_at_the_share_it_allows(arm: ArmModel) -> None:
    """With a distance row acting, a certified, guarded transfer goes on along its line, its step shortened to
    what the row allows, its speed ramping up again from there; an unguarded uncertified one hands the tick to
    the QP (the rule before issue 23, which ended a recovery's transfer at the first acting row)."""
    q0, meas = _at_mid_range(arm)
    goal = meas.tip + np.array([0.0, 0.0, 0.5])  # far: the transfer is not slowed for it
    target = q0 + np.array([1.0, -0.5, 0.2, 0.0, 0.3, -0.1, 0.05])
    controller = Controller(arm, DT, ObjectiveWeights(), goal, q0, meas, distance_rows=8)
    controller.start_transfer(target, certified=True, guarded=True)
    for _ in range(200):  # to full speed, no row
        controller.step(meas)
    assert controller.transferring
    _closing_row(controller, target, 0.25)
    before = controller.q_cmd.copy()
    solution = controller.step(meas)
    step = controller.q_cmd - before
    assert solution.osqp_status == "joint transfer" and controller.transferring
    assert float(np.max(np.abs(step) / controller.problem.scale)) == pytest.approx(0.25, rel=1e-9)
    line = (target - before) / np.linalg.norm(target - before)
    np.testing.assert_allclose(step / np.linalg.norm(step), line, atol=1e-12)  # on the line
    controller.problem.set_distance_rows(np.zeros((0, arm.nq)), [])
    controller.step(meas)  # the row gone: the ramp goes on from the share, one ramp tick up
    assert float(np.max(np.abs(controller.q_cmd - before - step) / controller.problem.scale)) < 0.3
    ticks = 0
    while controller.transferring and ticks < 5000:
        controller.step(meas)
        ticks += 1
    np.testing.assert_array_equal(controller.q_cmd, target)  # to its end

    plain = Controller(arm, DT, ObjectiveWeights(), goal, q0, meas, distance_rows=8)
    plain.start_transfer(target)
    plain.step(meas)
    _closing_row(plain, target, 0.25)
    assert plain.step(meas).osqp_status != "joint transfer" and not plain.transferring


def test_a_row_no_share_allows_gives_the_qp_the_tick_and_the_transfer_goes_on(arm: ArmModel) -> None:
    """A row that must open a pair (headed inside d_s) which the line's step does not open: the QP takes the
    tick (it may pull the command back), the transfer kept; with the row gone the transfer goes on from where
    the QP left the command; a row that asks it for more than GUARD_WAIT_S of ticks, not counting afresh after
    a tick that only crawls, hands the transfer to the QP."""
    q0, meas = _at_mid_range(arm)
    target = q0 + 0.5
    goal = meas.tip + np.array([0.0, 0.0, 0.5])
    controller = Controller(arm, DT, ObjectiveWeights(), goal, q0, meas, distance_rows=8)
    controller.start_transfer(target, certified=True, guarded=True)
    controller.step(meas)
    direction = target - controller.q_cmd
    c = -direction / np.linalg.norm(direction)
    wait = int(round(GUARD_WAIT_S / DT))
    for _ in range(3):
        controller.problem.set_distance_rows(c[None, :], [1e-4])  # must open by 0.1 mm; the step closes it
        solution = controller.step(meas)
        assert solution.osqp_status == "solved" and controller.transferring  # the QP's tick
        assert float(c @ solution.dq) >= 1e-4 - 1e-6  # which opens the pair, as its row asks
    controller.problem.set_distance_rows(np.zeros((0, arm.nq)), [])
    before = controller.q_cmd.copy()
    assert controller.step(meas).osqp_status == "joint transfer"  # on again, from where the QP left it
    step = controller.q_cmd - before
    to_end = target - before
    np.testing.assert_allclose(step / np.linalg.norm(step), to_end / np.linalg.norm(to_end), atol=1e-12)
    for _ in range(wait + 1 - 3):
        controller.problem.set_distance_rows(c[None, :], [1e-4])
        controller.step(meas)
    # The tick between only crawled (its ramp restarted by the holds): the held ticks count on across it.
    assert not controller.transferring
    assert controller.guarded_holds == wait + 1


def _on_path(q: np.ndarray, points: list[np.ndarray]) -> int:
    """The index of the path segment ``q`` lies on (to rounding), or -1."""
    for i, (a, b) in enumerate(zip(points[:-1], points[1:], strict=True)):
        along = float((q - a) @ (b - a) / ((b - a) @ (b - a)))
        if -1e-12 <= along <= 1 + 1e-12 and np.allclose(q, a + along * (b - a), atol=1e-12):
            return i
    return -1


def test_a_path_is_followed_corner_by_corner_to_its_end(arm: ArmModel) -> None:
    """A transfer with waypoints: every command lies on the path, the segments taken in order, each joint at
    most a step a tick, slowed through a sharp corner and not stopped at a straight one; it ends at the
    target; then the QP runs."""
    q0, meas = _at_mid_range(arm)
    corners = [q0 + np.array([0.4, 0.0, 0.0, 0.2, 0.0, 0.0, 0.0]), q0 + np.array([0.4, -0.3, 0.1, 0.2, 0.0, 0.0, 0.0])]
    corners.append(corners[1] + (corners[1] - corners[0]))  # straight on: no slowing there
    target = q0 + np.array([0.0, -0.3, 0.1, 0.2, 0.2, 0.0, 0.1])
    controller = Controller(arm, DT, ObjectiveWeights(), meas.tip + np.array([0.0, 0.0, 0.5]), q0, meas)
    controller.start_transfer(target, certified=True, guarded=True, waypoints=corners)
    points = [q0, *corners, target]
    step = arm.qdot_max * DT
    segments, speeds, ticks = [], [], 0
    while controller.transferring and ticks < 20000:
        before = controller.q_cmd.copy()
        controller.step(meas)
        ticks += 1
        moved = controller.q_cmd - before
        assert np.all(np.abs(moved) <= step * (1 + 1e-12))
        segment = _on_path(controller.q_cmd, points)
        assert segment >= 0 and (not segments or segment >= segments[-1])
        segments.append(segment)
        speeds.append(float(np.max(np.abs(moved) / step)))
    assert sorted(set(segments)) == [0, 1, 2, 3]
    np.testing.assert_array_equal(controller.q_cmd, target)
    first = segments.index(1)  # the first tick past the sharp corner (90 degrees): slowed to the least share
    assert min(speeds[first - 3 : first + 3]) <= CORNER_MIN_SHARE + 2.0 / (TRANSFER_RAMP_S / DT)
    straight = segments.index(2)  # the straight corner: through it near full speed
    assert min(speeds[straight - 3 : straight + 3]) > 0.9
    assert controller.step(meas).osqp_status == "solved"


def test_a_guarded_transfer_at_its_end_waits_for_the_arm_then_hands_over(arm: ArmModel) -> None:
    """Its command at the end, a guarded transfer holds it there while the measured tip is more than the
    handover distance from the goal (the arm a servo lag behind), GUARD_WAIT_S at most; an unguarded one
    hands over at once."""
    q0, meas = _at_mid_range(arm)
    target = q0 + 0.05
    goal = meas.tip + np.array([0.0, 0.0, 0.5])  # the measured tip never gets there: the wait runs out
    wait = int(round(GUARD_WAIT_S / DT))
    for guarded, waits in ((True, wait), (False, 0)):
        controller = Controller(arm, DT, ObjectiveWeights(), goal, q0, meas, distance_rows=8)
        controller.start_transfer(target, certified=True, guarded=guarded)
        ticks = 0
        while not np.array_equal(controller.q_cmd, target):
            controller.step(meas)
            ticks += 1
        held = 0
        while (solution := controller.step(meas)).osqp_status == "joint transfer":
            assert not solution.dq.any()
            np.testing.assert_array_equal(controller.q_cmd, target)
            held += 1
        assert held == waits and not controller.transferring  # then the QP's tick
