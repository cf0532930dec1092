"""The soak, short: 20000 ticks with the goal moving, no limit or fixture violation, flat memory."""

from __future__ import annotations

import numpy as np
import pytest

from iiwa_mj.errors import InvalidInputError
from iiwa_mj.sim.soak import random_goal, soak


def test_short_soak_breaks_no_limit_and_no_fixture() -> None:
    """20000 ticks at 1 kHz over 4 goals: no limit violation, no fixture violation, every tick counted, memory flat."""
    report = soak(ticks=20000)
    text = "\n".join(report.lines())
    assert "limit violations" in text and "fixture violations" in text
    assert report.ticks == 20000
    assert report.sim_time_s == pytest.approx(20.0, abs=1e-6)
    assert report.goals == 4
    assert report.goals_captured >= 1
    assert report.limit_violations == 0
    assert report.fixture_violation_ticks == 0 and report.fixture_violation_goals == 0
    assert report.worst_error_after_capture_m <= 3e-3
    assert report.holds == sum(report.holds_by_reason.values())
    # Memory: a few MiB of slack for the allocator; a per-tick leak of even 100 bytes would show 2 MB.
    assert report.rss_growth_kib < 8 * 1024
    assert report.objects_end - report.objects_start < 1000
    assert 0 < report.tick_p50_us <= report.tick_p999_us <= report.tick_worst_us + 1.0


def test_soak_goals_are_reachable_and_above_the_floor() -> None:
    """Every random goal lies in the drawing region, above the floor and well inside the arm's reach."""
    rng = np.random.default_rng(0)
    shoulder = np.array([0.0, 0.0, 0.36])
    for _ in range(200):
        goal = random_goal(rng, shoulder)
        assert goal[2] >= 0.15
        assert 0.3 <= np.linalg.norm(goal - shoulder) <= 0.8


def test_soak_refuses_a_bad_rate() -> None:
    """The soak checks its inputs as a run does: a rate that does not divide the physics rate is refused by name."""
    with pytest.raises(InvalidInputError, match="rate_hz"):
        soak(ticks=10, rate_hz=300)
