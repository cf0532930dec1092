"""What the benchmark drives: the goals it alternates between, the run to each, and the window of ticks it times.

At every rate the same stretch of control time is timed by default
(:data:`DEFAULT_WINDOW_S` after :data:`DEFAULT_WARMUP_S`), so that every rate
of a sweep is timed on the same motion: the arm sent close, far, close, ...
every :data:`DEFAULT_GOAL_PERIOD_S`.
"""

from __future__ import annotations

import mujoco
import numpy as np

from iiwa_mj.arm.model import ArmModel
from iiwa_mj.errors import InvalidInputError
from iiwa_mj.sim.config import RunConfig
from iiwa_mj.sim.scenarios import CLOSE_GOAL, FAR_GOAL

DEFAULT_WINDOW_S = 10.0
"""Control time timed at each rate by default: two close-far cycles of the
goal, so that every rate of a sweep is timed on the same motion (5000 ticks
at 500 Hz, 20000 at 2000 Hz)."""
DEFAULT_WARMUP_S = 1.0
"""Control time run untimed first at each rate by default (500 ticks at 500 Hz)."""
DEFAULT_GOAL_PERIOD_S = 2.5
MAX_TICKS = 2_000_000
"""Most timed (and warm-up) ticks a rate accepts: 1000 s of control at 2 kHz, some 300 MB of timings and record."""
GOALS: tuple[tuple[float, float, float], ...] = (CLOSE_GOAL, FAR_GOAL)


def ticks_for(rate_hz: int, ticks: int | None, warmup: int | None) -> tuple[int, int]:
    """Timed and warm-up ticks at ``rate_hz``: those given, else DEFAULT_WINDOW_S and DEFAULT_WARMUP_S of control."""
    timed = int(round(DEFAULT_WINDOW_S * rate_hz)) if ticks is None else ticks
    untimed = int(round(DEFAULT_WARMUP_S * rate_hz)) if warmup is None else warmup
    return timed, untimed


def check_window(ticks: int, warmup: int) -> tuple[int, int]:
    """The timed and warm-up ticks, checked: 1 to ``MAX_TICKS`` timed, 0 to ``MAX_TICKS`` warm-up.

    Raises:
        InvalidInputError: Naming 'ticks' or 'warmup' and the accepted range.
    """
    if not 1 <= ticks <= MAX_TICKS:
        raise InvalidInputError("ticks", f"{ticks} timed ticks; accepted: a whole number in [1, {MAX_TICKS}]")
    if not 0 <= warmup <= MAX_TICKS:
        raise InvalidInputError("warmup", f"{warmup} warm-up ticks; accepted: a whole number in [0, {MAX_TICKS}]")
    return ticks, warmup


def bench_goals(arm: ArmModel) -> tuple[tuple[float, float, float], ...]:
    """The goals a benchmark alternates between: the report's close and far goals on the built-in iiwa.

    Any other arm gets two goals it can reach: the tip positions of two
    seeded random configurations in the middle half of its joint ranges, at
    least 0.1 m above the floor.

    Raises:
        InvalidInputError: If no two such goals are found in 1000 draws.
    """
    if arm.spec.builtin:
        return GOALS
    rng = np.random.default_rng(0)
    data = mujoco.MjData(arm.model)
    mid, half = (arm.q_lower + arm.q_upper) / 2, (arm.q_upper - arm.q_lower) / 4
    goals: list[tuple[float, float, float]] = []
    for _ in range(1000):
        if arm.keyframe is not None:
            mujoco.mj_resetDataKeyframe(arm.model, data, arm.keyframe)
        data.qpos[arm.qpos_adr] = mid + half * rng.uniform(-1.0, 1.0, arm.nq)
        mujoco.mj_kinematics(arm.model, data)
        tip = data.site_xpos[arm.tip_site_id]
        if tip[2] >= 0.1:
            goals.append((float(tip[0]), float(tip[1]), float(tip[2])))
            if len(goals) == 2:
                return tuple(goals)
    raise InvalidInputError("arm", f"found no two benchmark goals 0.1 m above the floor for {arm.name!r}")


def arm_config(
    arm: ArmModel,
    goal: tuple[float, float, float],
    r: float,
    rate_hz: int,
    fixture: str,
    grid: tuple[int, int],
    collisions: bool = True,
) -> RunConfig:
    """A run of ``arm`` (its spec and tip) to ``goal``.

    Raises:
        InvalidInputError: If an input is out of range.
    """
    return RunConfig(
        goal=goal,
        r=r,
        rate_hz=rate_hz,
        fixture=fixture,
        fixture_grid=grid,
        arm=arm.spec,
        tip_offset=tuple(arm.tip_offset.tolist()),
        collisions=collisions,
    )
