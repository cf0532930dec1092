"""mink's pose peer: its increments against their limits and its own objective, its errors against ours."""

from __future__ import annotations

import json

import mujoco
import numpy as np
import pytest
import scipy.linalg
import scipy.optimize

from iiwa_mj.arm.model import ArmModel
from iiwa_mj.bench.peer_mink import INSTALL_HINT, LIMIT_TOLERANCE_RAD, PEER_SOLVERS, MinkPosePeer
from iiwa_mj.bench.pose_goals import PoseGoal, pose_goals
from iiwa_mj.control.orientation import ORIENTATION_KINDS, OrientationGoal
from iiwa_mj.errors import InvalidInputError

# qpsolvers warns each OSQP call that mink's dense H and G were made sparse.
pytestmark = pytest.mark.filterwarnings("ignore:Converted matrix")

DT = 1.0 / 500


@pytest.fixture(scope="module", params=PEER_SOLVERS)
def solver(request: pytest.FixtureRequest) -> str:
    pytest.importorskip("mink", reason=f"mink is not installed ({INSTALL_HINT})")
    qpsolvers = pytest.importorskip("qpsolvers", reason=f"qpsolvers is not installed ({INSTALL_HINT})")
    if request.param not in qpsolvers.available_solvers:
        pytest.skip(f"qpsolvers has no {request.param} backend ({INSTALL_HINT})")
    return str(request.param)


@pytest.fixture(scope="module")
def goals(arm: ArmModel) -> tuple[PoseGoal, ...]:
    return pose_goals(arm, 6, np.random.default_rng(5))


def _starts(arm: ArmModel, count: int, seed: int) -> list[np.ndarray]:
    """Random poses; half the joints of every other pose within one step of a limit."""
    rng = np.random.default_rng(seed)
    step = arm.qdot_max * DT
    out = []
    for k in range(count):
        q = rng.uniform(0.9 * arm.q_lower, 0.9 * arm.q_upper)
        if k % 2:
            near = rng.random(arm.nq) < 0.5
            upper = rng.random(arm.nq) < 0.5
            edge = np.where(
                upper, arm.q_upper - rng.uniform(0, 1, arm.nq) * step, arm.q_lower + rng.uniform(0, 1, arm.nq) * step
            )
            q = np.where(near, edge, q)
        out.append(q)
    return out


def _bounds(arm: ArmModel, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    step = arm.qdot_max * DT
    return np.maximum(-step, arm.q_lower - q), np.minimum(step, arm.q_upper - q)


def _tip_matrix(arm: ArmModel, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    data = mujoco.MjData(arm.model)
    data.qpos[arm.qpos_adr] = q
    mujoco.mj_kinematics(arm.model, data)
    return data.site_xpos[arm.tip_site_id].copy(), data.site_xmat[arm.tip_site_id].reshape(3, 3).copy()


@pytest.mark.parametrize("kind", ORIENTATION_KINDS)
def test_pose_peer_increment_keeps_position_and_speed_limits(
    arm: ArmModel, solver: str, goals: tuple[PoseGoal, ...], kind: str
) -> None:
    """|dq| <= qdot_max dt and q + dq within the joint range, to the backend's tolerance, at gain 1 near limits."""
    tol = LIMIT_TOLERANCE_RAD[solver]
    peer = MinkPosePeer(arm, DT, solver, goals[0].orientation(kind))
    active = 0
    for q, goal in zip(_starts(arm, 12, seed=1), goals + goals, strict=True):
        peer.set_orientation(goal.orientation(kind))
        dq = peer.tick(q, np.array(goal.position))
        lower, upper = _bounds(arm, q)
        assert np.all(dq >= lower - tol), (dq - lower).min()
        assert np.all(dq <= upper + tol), (upper - dq).min()
        active += int(np.sum((dq <= lower + 1e-6) | (dq >= upper - 1e-6)))
    # Gain 1 asks for the whole error in one tick: bounds bind, or this test checks nothing.
    assert active >= 12


@pytest.mark.parametrize("kind", ORIENTATION_KINDS)
def test_pose_peer_error_falls_every_tick(arm: ArmModel, solver: str, goals: tuple[PoseGoal, ...], kind: str) -> None:
    """At mink's gain 1, its speed limits binding, the task error falls at each of five ticks from the start."""
    for goal in goals:
        peer = MinkPosePeer(arm, DT, solver, goal.orientation(kind))
        q, position = np.array(arm.q_start), np.array(goal.position)
        errors = [float(np.linalg.norm(peer.error(q, position)))]
        for _ in range(5):
            q = q + peer.tick(q, position)
            errors.append(float(np.linalg.norm(peer.error(q, position))))
        assert np.all(np.diff(errors) < 0.0), errors


def test_pose_peer_error_falls_by_most_of_its_gain(arm: ArmModel, solver: str, goals: tuple[PoseGoal, ...]) -> None:
    """At a small gain g, no limit binding, each tick takes nine tenths of g of the full pose's error away or more."""
    gain = 2e-4
    for goal in goals:
        peer = MinkPosePeer(arm, DT, solver, goal.orientation("pose"), gain=gain)
        q, position = np.array(arm.q_start), np.array(goal.position)
        for _ in range(4):
            before = float(np.linalg.norm(peer.error(q, position)))
            dq = peer.tick(q, position)
            assert np.all(np.abs(dq) < arm.qdot_max * DT)  # no speed limit binds: the gain alone sets the step
            q = q + dq
            after = float(np.linalg.norm(peer.error(q, position)))
            assert after <= (1.0 - 0.9 * gain) * before, (before, after)


def test_daqp_pose_peer_minimises_its_objective_in_the_box(arm: ArmModel, goals: tuple[PoseGoal, ...]) -> None:
    """DAQP's increment is the bounded least-squares minimiser of the QP mink built (scipy BVLS), for both kinds."""
    pytest.importorskip("mink", reason=f"mink is not installed ({INSTALL_HINT})")
    for kind in ORIENTATION_KINDS:
        peer = MinkPosePeer(arm, DT, "daqp", goals[0].orientation(kind))
        for q, goal in zip(_starts(arm, 6, seed=2), goals, strict=True):
            peer.set_orientation(goal.orientation(kind))
            problem = peer.build(q, np.array(goal.position))
            dq = peer.tick(q, np.array(goal.position))
            # 1/2 x'Px + c'x = 1/2 |Lx + L^-1 c|^2 + const with P = L L': least squares in the box.
            chol = scipy.linalg.cholesky(problem.P, lower=True)
            d = -scipy.linalg.solve_triangular(chol, problem.q, lower=True)
            lower, upper = _bounds(arm, q)
            reference = scipy.optimize.lsq_linear(chol.T, d, bounds=(lower, upper), method="bvls", tol=1e-14).x
            np.testing.assert_allclose(dq, reference, rtol=0, atol=1e-6)


def test_pose_peer_rotation_error_is_ours_in_the_tip_frame(arm: ArmModel, goals: tuple[PoseGoal, ...]) -> None:
    """The FrameTask's rotation error, turned into the world by the tip's rotation, is our orientation error."""
    pytest.importorskip("mink", reason=f"mink is not installed ({INSTALL_HINT})")
    peer = MinkPosePeer(arm, DT, "daqp", goals[0].orientation("pose"))
    for q, goal in zip(_starts(arm, 6, seed=3), goals, strict=True):
        orientation = goal.orientation("pose")
        peer.set_orientation(orientation)
        _, tip_matrix = _tip_matrix(arm, q)
        body = peer.error(q, np.array(goal.position))[3:]
        np.testing.assert_allclose(tip_matrix @ body, orientation.error(tip_matrix), rtol=0, atol=1e-9)


def test_axis_peer_leaves_the_roll_free(arm: ArmModel, goals: tuple[PoseGoal, ...]) -> None:
    """Rolled about the tool axis (the iiwa's last joint), a goal's own pose has no axis-goal error but a pose error."""
    pytest.importorskip("mink", reason=f"mink is not installed ({INSTALL_HINT})")
    goal = goals[0]
    rolled = np.array(goal.q)
    rolled[-1] += 0.3 if rolled[-1] < 0.0 else -0.3
    position = np.array(goal.position)
    axis = MinkPosePeer(arm, DT, "daqp", goal.orientation("axis"))
    pose = MinkPosePeer(arm, DT, "daqp", goal.orientation("pose"))
    np.testing.assert_allclose(axis.error(rolled, position), 0.0, atol=1e-9)
    assert np.linalg.norm(pose.error(rolled, position)[3:]) == pytest.approx(0.3, abs=1e-9)
    np.testing.assert_allclose(axis.tick(rolled, position), 0.0, atol=1e-6)  # nothing asked of it


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"solver": "quadprog"}, "solver"),
        ({"dt": 0.0}, "dt"),
        ({"gain": 0.0}, "gain"),
        ({"gain": 1.5}, "gain"),
        ({"position_cost": -1.0}, "position_cost"),
        ({"orientation_cost": float("nan")}, "orientation_cost"),
        ({"damping": -1e-4}, "damping"),
        ({"lm_damping": -1.0}, "lm_damping"),
    ],
)
def test_bad_pose_peer_input_names_the_field(arm: ArmModel, kwargs: dict[str, object], field: str) -> None:
    """A backend, period, gain, cost or damping the pose peer cannot run with raise InvalidInputError naming it."""
    args: dict[str, object] = {
        "dt": DT,
        "solver": "daqp",
        "orientation": OrientationGoal.tool_axis((0, 0, -1)),
        **kwargs,
    }
    with pytest.raises(InvalidInputError) as info:
        MinkPosePeer(arm, **args)  # type: ignore[arg-type]
    assert info.value.field == field


def test_bench_pose_prints_our_pose_tick_and_saves_the_json(tmp_path, capsys: pytest.CaptureFixture[str]) -> None:
    """``iiwa-mj bench --pose axis``: our tick toward a goal pose, phase by phase, without a peer unless asked."""
    from iiwa_mj.cli.main import main

    out = tmp_path / "pose.json"
    assert main(["bench", "--pose", "axis", "--pose-goals", "1", "--json", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "pose-goal tick (axis, iiwa14, 500 Hz, 1 goals" in printed and "ours" in printed
    saved = json.loads(out.read_text())
    assert saved["kind"] == "axis" and saved["ticks"] > 0 and saved["peers"] == {}
    assert saved["tick_us"]["p50"] > 0.0
