"""ArmModel's copies and its memo: what each ``with_*`` copy shares with the arm it came from, and what it renews."""

from __future__ import annotations

import copy
from collections.abc import Callable

import numpy as np

from iiwa_mj.arm.loader import load_model
from iiwa_mj.arm.model import ArmModel
from iiwa_mj.arm.obstacles import Obstacle


def _counting() -> tuple[list[int], Callable[[], int]]:
    calls: list[int] = []

    def make() -> int:
        calls.append(1)
        return len(calls)

    return calls, make


def test_memo_makes_a_value_once_per_key() -> None:
    """memo calls make the first time a key is asked for and returns the kept value after; another key is its own."""
    arm = load_model(scene=False)
    calls, make = _counting()
    assert arm.memo(("a",), make) == 1
    assert arm.memo(("a",), make) == 1
    assert arm.memo(("b",), make) == 2
    assert len(calls) == 2


def test_copies_with_the_same_model_share_the_memo_and_others_start_afresh() -> None:
    """with_limits and with_timestep copies see the arm's memo; with_model and with_obstacles copies do not."""
    arm = load_model(scene=False)
    arm.memo(("kept",), lambda: "made once")
    narrow = arm.with_limits(arm.q_lower / 2, arm.q_upper / 2)
    finer = arm.with_timestep(0.0005)
    for shared in (narrow, finer):
        assert shared.memo(("kept",), lambda: "made again") == "made once"
    other_model = arm.with_model(copy.copy(arm.model))
    sphere = Obstacle("sphere", (0.5, 0.0, 0.5), (0.05,))
    other_obstacles = arm.with_obstacles((sphere,), (0,))
    for fresh in (other_model, other_obstacles):
        assert fresh.memo(("kept",), lambda: "made again") == "made again"
    assert other_obstacles.obstacles == (sphere,) and other_obstacles.obstacle_geoms == (0,)


def test_with_model_keeps_the_arm_and_gets_its_own_timestep_copies() -> None:
    """An arm on a copy of its model keeps every id and limit, and its time-step copies are its own."""
    arm: ArmModel = load_model()
    model = copy.copy(arm.model)
    moved = arm.with_model(model)
    assert moved.model is model and moved.tip_site_id == arm.tip_site_id and moved.joint_names == arm.joint_names
    np.testing.assert_array_equal(moved.q_lower, arm.q_lower)
    finer = arm.with_timestep(0.0005)
    assert moved.with_timestep(0.0005) is not finer and moved.with_timestep(0.0005).model.opt.timestep == 0.0005
    assert arm.model.opt.timestep == model.opt.timestep == 0.001
