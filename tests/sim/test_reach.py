"""Issue 23: checked recoveries (clear poses, certified lines followed where rows act, plans), the last
millimetre, and a start inside the safety distance, each run audited apart from the rows."""

from __future__ import annotations

import logging

import pytest

from iiwa_mj.arm.model import ArmModel
from iiwa_mj.control.solution import Solution
from iiwa_mj.sim import transfers
from iiwa_mj.sim.audit import ClearanceAudit
from iiwa_mj.sim.config import RunConfig
from iiwa_mj.sim.loop import ClosedLoop
from iiwa_mj.sim.simulate import simulate

D_S = 0.01
"""The default safety distance [m]."""

# Issue 23's two examples. The first parked the arm 10 mm above the floor with joints on their limits, where
# the rows act, and its transfers ended on their first tick: time_limit 813 mm away. The second stalled
# 0.73 mm away with the base on its limit and the wrist straight: joint_limits.
BLOCKED_LINE = (
    (0.863873, -0.527010, 0.145816),
    (2.616628, 1.244000, -2.626057, 0.602892, -1.455968, -0.203726, -1.847099),
)
LAST_MILLIMETRE = (
    (0.930959, 0.244168, 0.576062),
    (1.572441, -1.231381, 1.418368, -0.746876, -0.905927, -1.006353, -0.841274),
)
SETTLE_M = 5e-5
"""How much deeper than its start a start inside d_s may go while the servos take their first steps [m]."""

INSIDE_D_S = (1.7096, 1.5929, -2.5168, 0.9238, -1.8132, 0.5706, 0.4539)
"""A start whose link nearest the floor is 4.7 mm above it (a seeded draw)."""


class PairAudit(ClearanceAudit):
    """The clearance audit (every pair, every tick, apart from the rows), measured to 0.2 m, and the ticks at
    which a transfer commanded while a distance row acted."""

    def __init__(self) -> None:
        super().__init__(distmax_m=0.2)
        self.transfer_ticks_with_rows = 0

    @property
    def nearest_m(self) -> float:
        """The nearest pair over the run [m]."""
        return self.minima["all"]

    def tick(self, loop: ClosedLoop, k: int, solution: Solution) -> None:
        super().tick(loop, k, solution)
        if solution.osqp_status == "joint transfer" and loop.controller.problem.distance_count:  # type: ignore[union-attr]
            self.transfer_ticks_with_rows += 1


def _run(arm: ArmModel, goal: tuple[float, ...], q0: tuple[float, ...], **fields: object) -> tuple[object, PairAudit]:
    audit = PairAudit()
    result = simulate(RunConfig(goal=goal, q0=q0, record_every=0, **fields), arm, observers=[audit])  # type: ignore[arg-type]
    return result.summary, audit


def test_the_blocked_line_converges_on_a_certified_line_followed_where_the_rows_act(arm: ArmModel) -> None:
    """Issue 23's first example converges through a checked recovery on a straight line, which the controller
    followed on ticks where distance rows acted (before, the transfer ended at the first such tick), with no
    pair ever nearer than d_s - 0.5 mm and no limit broken."""
    goal, q0 = BLOCKED_LINE
    s, audit = _run(arm, goal, q0)
    assert s.status == "converged"  # type: ignore[attr-defined]
    assert s.lines >= 1 and s.plans == 0 and s.recoveries == s.lines  # type: ignore[attr-defined]
    assert audit.transfer_ticks_with_rows > 0
    assert audit.nearest_m >= D_S - 5e-4
    assert s.min_limit_margin_rad >= 0.0 and s.max_speed_ratio <= 1.0 + 1e-9  # type: ignore[attr-defined]


def test_the_last_millimetre_converges(arm: ArmModel) -> None:
    """Issue 23's second example goes round again from its stall 0.73 mm away and converges, inside the 10 s,
    clear by d_s - 0.5 mm, with the capture figure within the fixture from the re-capture."""
    goal, q0 = LAST_MILLIMETRE
    s, audit = _run(arm, goal, q0)
    assert s.status == "converged" and s.recoveries == 1  # type: ignore[attr-defined]
    assert s.max_error_after_capture_m <= 3e-3  # type: ignore[attr-defined]
    assert audit.nearest_m >= D_S - 5e-4


def test_a_start_inside_the_safety_distance_is_reported_gets_out_and_never_goes_deeper(
    arm: ArmModel, caplog: pytest.LogCaptureFixture
) -> None:
    """A start 4.7 mm above the floor: the summary's start_clearance_m says so, one warning line names it,
    the arm gets out to d_s, and no pair is ever nearer than at the start, less SETTLE_M: the servos' first
    steps (measured: 0.010 mm deeper over the first 4 ticks, the links' coupling, then out)."""
    goal = (0.5, 0.0, 0.6)
    with caplog.at_level(logging.WARNING, logger="iiwa_mj"):
        s, audit = _run(arm, goal, INSIDE_D_S)
    assert audit.first_m is not None
    assert s.start_clearance_m == pytest.approx(audit.first_m, abs=1e-6)  # type: ignore[attr-defined]
    assert s.start_clearance_m < D_S  # type: ignore[attr-defined]
    warnings = [r for r in caplog.records if r.levelno == logging.WARNING and "inside the safety distance" in r.message]
    assert len(warnings) == 1
    assert audit.nearest_m >= audit.first_m - SETTLE_M
    assert s.status == "converged"  # type: ignore[attr-defined]
    # The rows' own minimum agrees with the audit's.
    assert min(s.min_distance_floor_m, s.min_distance_self_m) == pytest.approx(audit.nearest_m, abs=1e-6)  # type: ignore[attr-defined]


def test_a_start_clear_of_everything_has_its_clearance_in_the_summary_and_no_warning(
    arm: ArmModel, caplog: pytest.LogCaptureFixture
) -> None:
    """The default start: start_clearance_m, the nearest watched pair, is at least d_s and no nearer than an
    audit of every pair finds (which counts the pairs proven apart too), and nothing is warned of."""
    audit = PairAudit()
    with caplog.at_level(logging.WARNING, logger="iiwa_mj"):
        s = simulate(RunConfig(goal=(0.5, 0.2, 0.5), record_every=0), arm, observers=[audit]).summary
    assert s.start_clearance_m is not None and s.start_clearance_m >= D_S
    assert audit.first_m is not None and s.start_clearance_m >= audit.first_m
    assert not [r for r in caplog.records if "inside the safety distance" in r.message]
    assert s.lines == 0 and s.plans == 0 and s.plan_time_total_s == 0.0 and s.path_length_rad == 0.0
    assert (
        simulate(RunConfig(goal=(0.5, 0.2, 0.5), record_every=0, collisions=False), arm).summary.start_clearance_m
        is None
    )


# Two pairs of the obstacle study (scripts/studies/reach_study.py --obstacles, seed 777: pairs 2 and 465): an
# obstacle across the straight way, which the QP stalls at and no pose's straight line clears.
BEHIND_A_SPHERE = (
    (-0.22135223625022976, -0.07353812369673264, 0.6947882574586658),
    (-0.7940643653962509, -0.23483829022458488, -0.06339640853338088, 1.4416762137876058, -1.2960523266899604,
     1.7626497002978407, 1.9181316823256158),
    {"kind": "sphere", "center": [-0.3440889998509584, 0.0643592830808927, 0.7412328817163536],
     "size": [0.08738213497842473]},
)  # fmt: skip
BEHIND_A_BOX = (
    (0.1750166765889867, 0.0813653505292273, 1.2273365458869432),
    (-0.3094868418044559, -0.9547187159644609, -1.5588621296846865, -0.46791139933021525, 0.5796430942308125,
     0.39631727518042614, 2.559841038994177),
    {"kind": "box", "center": [-0.3113916092896951, -0.009714160490735799, 1.083560546146866],
     "size": [0.07628882146391538, 0.07513959594008557, 0.09326214782986819]},
)  # fmt: skip


@pytest.mark.parametrize("case", [BEHIND_A_SPHERE, BEHIND_A_BOX], ids=["sphere", "box"])
def test_a_goal_behind_an_obstacle_is_reached_round_it_through_the_planner(case: tuple) -> None:
    """The QP stalls at the obstacle; the recovery's plan (no straight line certifies) goes round it: the run
    converges, its plan's time and path length in the summary, no pair ever nearer than d_s - 0.5 mm."""
    goal, q0, obstacle = case
    config = RunConfig(goal=goal, q0=q0, obstacles=(obstacle,), record_every=0)
    arm = config.load_arm()
    s, audit = _run(arm, goal, q0, obstacles=(obstacle,))
    assert s.status == "converged"  # type: ignore[attr-defined]
    assert s.plans >= 1 and s.lines == 0 and s.recoveries == 1  # type: ignore[attr-defined]
    assert 0.0 < s.plan_time_max_s <= s.plan_time_total_s  # type: ignore[attr-defined]
    assert s.path_length_rad > 0.0  # type: ignore[attr-defined]
    assert audit.nearest_m >= D_S - 5e-4
    assert s.min_limit_margin_rad >= 0.0 and s.max_speed_ratio <= 1.0 + 1e-9  # type: ignore[attr-defined]


def test_a_plan_that_finds_no_path_ends_the_run_no_path(monkeypatch: pytest.MonkeyPatch) -> None:
    """With no time to plan (the budget cut to 1 us), the stall behind the sphere finds goal poses but no
    path: the run ends 'no_path' at the recovery, its two plans (with room, then on the certificate) in the
    summary."""
    monkeypatch.setattr(transfers, "PLAN_BUDGET_S", 1e-6)
    goal, q0, obstacle = BEHIND_A_SPHERE
    config = RunConfig(goal=goal, q0=q0, obstacles=(obstacle,), record_every=0)
    s = simulate(config, config.load_arm()).summary
    assert s.status == "no_path" and not s.converged
    assert s.plans == 2 and s.lines == 0 and s.recoveries == 0
    assert s.plan_time_total_s >= s.plan_time_max_s > 0.0 and s.path_length_rad == 0.0
    assert s.sim_time_s < 5.0  # ended at the recovery, not at the time limit
