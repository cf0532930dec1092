"""The mink peer: its increments against our limits, our objective and the tip's motion."""

from __future__ import annotations

import sys

import mujoco
import numpy as np
import pytest
import scipy.optimize

from iiwa_mj.arm.model import ArmModel
from iiwa_mj.arm.spec import Q0
from iiwa_mj.bench.peer_mink import (
    INSTALL_HINT,
    MATCHED_SOLVER_SETTINGS,
    PEER_SOLVERS,
    MinkPeer,
    PeerUnavailableError,
    StretchTimer,
)
from iiwa_mj.control.weights import ObjectiveWeights
from iiwa_mj.errors import InvalidInputError

# qpsolvers warns each OSQP call that mink's dense H and G were made sparse.
pytestmark = pytest.mark.filterwarnings("ignore:Converted matrix")

DT = 1.0 / 500

# How far past a bound each backend's answer may lie [rad], from its own
# termination rule at MATCHED_SOLVER_SETTINGS. OSQP stops when the primal
# residual is below eps_abs + eps_rel * max(|G dq|, |z|), and both norms are
# below 1 rad here (|dq| <= 5e-3 rad). DAQP meets its active bounds exactly
# and the rest to its default primal_tol of 1e-6.
LIMIT_TOLERANCE_RAD = {
    "osqp": float(MATCHED_SOLVER_SETTINGS["osqp"]["eps_abs"]) + float(MATCHED_SOLVER_SETTINGS["osqp"]["eps_rel"]),
    "daqp": 1e-6,
}

# Saturating weights: the whole goal distance asked of one tick, uncapped.
GREEDY = ObjectiveWeights(gain_per_s=1.0 / DT, max_tip_speed=1e3)


@pytest.fixture(scope="module", params=PEER_SOLVERS)
def solver(request: pytest.FixtureRequest) -> str:
    pytest.importorskip("mink", reason=f"mink is not installed ({INSTALL_HINT})")
    qpsolvers = pytest.importorskip("qpsolvers", reason=f"qpsolvers is not installed ({INSTALL_HINT})")
    if request.param not in qpsolvers.available_solvers:
        pytest.skip(f"qpsolvers has no {request.param} backend ({INSTALL_HINT})")
    return str(request.param)


def _tip(arm: ArmModel, q: np.ndarray) -> np.ndarray:
    data = mujoco.MjData(arm.model)
    data.qpos[arm.qpos_adr] = q
    mujoco.mj_kinematics(arm.model, data)
    return data.site_xpos[arm.tip_site_id].copy()


def _ticks(arm: ArmModel, count: int, seed: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """Random (q, goal) pairs; half the joints of every other pose within one step of a limit."""
    rng = np.random.default_rng(seed)
    step = arm.qdot_max * DT
    pairs = []
    for k in range(count):
        q = rng.uniform(0.9 * arm.q_lower, 0.9 * arm.q_upper)
        if k % 2:
            near = rng.random(arm.nq) < 0.5
            upper = rng.random(arm.nq) < 0.5
            at_limit = np.where(
                upper, arm.q_upper - rng.uniform(0, 1, arm.nq) * step, arm.q_lower + rng.uniform(0, 1, arm.nq) * step
            )
            q = np.where(near, at_limit, q)
        pairs.append((q, rng.uniform([-0.8, -0.8, 0.0], [0.8, 0.8, 1.2])))
    return pairs


def _bounds(arm: ArmModel, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    step = arm.qdot_max * DT
    return np.maximum(-step, arm.q_lower - q), np.minimum(step, arm.q_upper - q)


def test_peer_increment_keeps_our_position_and_speed_limits(arm: ArmModel, solver: str) -> None:
    """|dq| <= qdot_max dt and q + dq within the joint range, to the backend's tolerance, on saturated steps."""
    peer = MinkPeer(arm, DT, solver, weights=GREEDY)
    tol = LIMIT_TOLERANCE_RAD[solver]
    active = 0
    for q, goal in _ticks(arm, 12, seed=1):
        dq = peer.tick(q, goal)
        lower, upper = _bounds(arm, q)
        assert np.all(dq >= lower - tol), (dq - lower).min()
        assert np.all(dq <= upper + tol), (upper - dq).min()
        active += int(np.sum((dq <= lower + 1e-6) | (dq >= upper - 1e-6)))
    # The poses and goals are chosen so that bounds bind; otherwise this test checks nothing.
    assert active >= 12


def test_peer_increment_moves_the_tip_toward_the_goal(arm: ArmModel, solver: str) -> None:
    """After q + dq the tip is closer to the goal, by most of the sub-goal step it was asked for."""
    peer = MinkPeer(arm, DT, solver)
    weights = peer.weights
    for goal in [(0.3, 0.5, 0.7), (-0.5, 0.0, 0.1), (0.4, -0.2, 0.9)]:
        q = np.array(Q0)
        for _ in range(3):
            before = float(np.linalg.norm(_tip(arm, q) - goal))
            asked = min(weights.gain_per_s * DT * before, weights.max_tip_speed * DT)
            q = q + peer.tick(q, np.array(goal))
            after = float(np.linalg.norm(_tip(arm, q) - goal))
            assert before - after >= 0.9 * asked, (before, after, asked)


def test_daqp_peer_solves_our_position_objective(arm: ArmModel) -> None:
    """DAQP's increment is the bounded least-squares minimiser of our r = 0 objective (scipy BVLS)."""
    pytest.importorskip("mink", reason=f"mink is not installed ({INSTALL_HINT})")
    peer = MinkPeer(arm, DT, "daqp", weights=GREEDY)
    data = mujoco.MjData(arm.model)
    jac_pos = np.zeros((3, arm.model.nv))
    for q, goal in _ticks(arm, 6, seed=2):
        dq = peer.tick(q, goal)
        data.qpos[arm.qpos_adr] = q
        mujoco.mj_kinematics(arm.model, data)
        mujoco.mj_comPos(arm.model, data)
        mujoco.mj_jacSite(arm.model, data, jac_pos, None, arm.tip_site_id)
        C = np.vstack([jac_pos[:, arm.dof_adr], np.sqrt(GREEDY.damping) * np.eye(arm.nq)])
        d = np.concatenate([goal - data.site_xpos[arm.tip_site_id], np.zeros(arm.nq)])
        reference = scipy.optimize.lsq_linear(C, d, bounds=_bounds(arm, q), method="bvls", tol=1e-14).x
        # Both are exact active-set answers: they differ by rounding and DAQP's primal_tol.
        np.testing.assert_allclose(dq, reference, rtol=0, atol=1e-6)


def test_missing_mink_names_the_extra_to_install(arm: ArmModel, monkeypatch: pytest.MonkeyPatch) -> None:
    """Without mink, building a peer raises PeerUnavailableError that names pip install 'iiwa-mj[compare]'."""
    monkeypatch.setitem(sys.modules, "mink", None)  # makes `import mink` raise ImportError
    with pytest.raises(PeerUnavailableError, match=r"pip install 'iiwa-mj\[compare\]'"):
        MinkPeer(arm, DT, "daqp")


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"solver": "quadprog"}, "solver"),
        ({"dt": 0.0}, "dt"),
        ({"weights": ObjectiveWeights(r=1.0)}, "r"),
        ({"weights": ObjectiveWeights(gain_per_s=1e4)}, "gain_per_s"),
    ],
)
def test_bad_peer_input_names_the_field(arm: ArmModel, kwargs: dict[str, object], field: str) -> None:
    """A backend, period or weights the peer cannot run with raise InvalidInputError naming the field."""
    args: dict[str, object] = {"dt": DT, "solver": "daqp", **kwargs}
    with pytest.raises(InvalidInputError) as info:
        MinkPeer(arm, **args)  # type: ignore[arg-type]
    assert info.value.field == field


def test_stretch_timer_times_each_row_once_across_stretches(arm: ArmModel, solver: str) -> None:
    """Stretches handed over in turn are timed row by row into one set; the warm-up runs once; extra rows are left."""
    pairs = _ticks(arm, 12, seed=7)
    q_rows = np.array([q for q, _ in pairs])
    goals = np.array([g for _, g in pairs])
    timer = StretchTimer(MinkPeer(arm, DT, solver), ticks=10, warmup=3)
    calls = []
    tick = timer.peer.tick
    timer.peer.tick = lambda q, goal: calls.append(q.copy()) or tick(q, goal)  # type: ignore[method-assign]
    timer(q_rows[:4], goals[:4])
    timer(q_rows[4:], goals[4:])
    timing = timer.timing()
    assert len(timing.durations_us) == 10 and np.all(timing.durations_us > 0)
    assert len(calls) == 3 + 10  # the warm-up (rows 0-2) once, then rows 0-9 timed; rows 10-11 left
    np.testing.assert_array_equal(np.array(calls[3:]), q_rows[:10])
