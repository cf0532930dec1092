"""How well the controller tracks at a benchmarked rate: the report's four scenarios run and summed up.

A benchmark times the tick; these runs check, at the same rate, that the
speed was not bought with accuracy: runs converged, the worst errors, and
ticks that left the joint limits or the 3 mm capture, or where the fixture
gave way.
"""

from __future__ import annotations

from typing import TypedDict

import numpy as np

from iiwa_mj.arm.model import ArmModel
from iiwa_mj.bench.task import arm_config, bench_goals
from iiwa_mj.control.fixture import CAPTURE_RADIUS_M
from iiwa_mj.control.solution import FIXTURE_TOLERANCE_M
from iiwa_mj.errors import IiwaMjError
from iiwa_mj.sim.scenarios import SCENARIOS
from iiwa_mj.sim.simulate import simulate


class Tracking(TypedDict):
    """How well the controller did at a rate, over the four scenarios (JSON-ready as it is).

    Attributes:
        converged: Runs that converged (of 4: :func:`tracking_runs`).
        ticks_to_converge: Ticks each run took, by name.
        max_final_error_m: Worst final tip error [m].
        max_error_after_capture_m: Worst error after first entering 3 mm [m].
        limit_violations: Ticks whose command left the joint limits or whose
            increment exceeded ``qdot_max dt`` (by more than 1e-9 rad).
        capture_violations: Ticks after capture with the tip beyond 3 mm.
        fixture_slack_ticks: Ticks where the fixture gave way.
        holds: Ticks whose answer was refused.
    """

    converged: int
    ticks_to_converge: dict[str, int]
    max_final_error_m: float
    max_error_after_capture_m: float
    limit_violations: int
    capture_violations: int
    fixture_slack_ticks: int
    holds: int


def tracking_runs(arm: ArmModel) -> tuple[tuple[str, tuple[float, float, float], float], ...]:
    """The runs a benchmark's tracking check makes: ``(name, goal, r)``.

    The report's four scenarios on the built-in iiwa; on another arm, its two
    :func:`~iiwa_mj.bench.task.bench_goals` at r = 0 and r = 1.
    """
    if arm.spec.builtin:
        return tuple((s.name, s.goal, s.r) for s in SCENARIOS)
    goals = bench_goals(arm)
    return tuple(
        (f"{part}-goal{i + 1}", goal, r) for part, r in (("A", 0.0), ("B", 1.0)) for i, goal in enumerate(goals)
    )


def tracking_at(
    arm: ArmModel, rate_hz: int, fixture: str, fixture_grid: tuple[int, int], collisions: bool = True
) -> Tracking:
    """Runs :func:`tracking_runs` at ``rate_hz`` and sums up how they went.

    Raises:
        InvalidInputError: If an input is out of range.
    """
    ticks, final, after, limits, capture, slack, holds, converged = {}, 0.0, 0.0, 0, 0, 0, 0, 0
    for name, goal, r in tracking_runs(arm):
        result = simulate(arm_config(arm, goal, r, rate_hz, fixture, fixture_grid, collisions), arm)
        rec, summary = result.record, result.summary
        if rec is None:  # a run keeps every tick unless told otherwise
            raise IiwaMjError(f"tracking run {name} kept no record")
        ticks[name] = summary.ticks
        converged += summary.converged
        final = max(final, summary.final_error_m)
        errors = rec.errors_with_final()
        inside = np.flatnonzero(errors <= CAPTURE_RADIUS_M)
        if inside.size:
            after = max(after, float(errors[inside[0] :].max()))
            capture += int(np.count_nonzero(errors[inside[0] :] > CAPTURE_RADIUS_M))
        outside = (rec.q_cmd < rec.q_lower) | (rec.q_cmd > rec.q_upper) | (np.abs(rec.dq) > rec.step_max + 1e-9)
        limits += int(np.count_nonzero(outside.any(axis=1)))
        slack += int(np.count_nonzero(rec.fixture_excess_m > FIXTURE_TOLERANCE_M))
        holds += summary.holds
    return Tracking(
        converged=converged,
        ticks_to_converge=ticks,
        max_final_error_m=final,
        max_error_after_capture_m=after,
        limit_violations=limits,
        capture_violations=capture,
        fixture_slack_ticks=slack,
        holds=holds,
    )
