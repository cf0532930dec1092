"""Properties over random inputs (hypothesis): the command never leaves the limits, the record adds up, runs repeat."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from iiwa_mj.arm.loader import load_model, model_joint_ranges
from iiwa_mj.arm.model import ArmModel
from iiwa_mj.control.solution import TickStatus
from iiwa_mj.sim.config import FIXTURE_KINDS, RunConfig, accepted_rates
from iiwa_mj.sim.record import RUN_STATUSES, RunRecord
from iiwa_mj.sim.simulate import RunResult, simulate

LOWER, UPPER = model_joint_ranges()
PER_TICK = [
    f.name
    for f in dataclasses.fields(RunRecord)
    if f.name not in {"q_cmd0", "final_t", "final_q", "final_tip", "final_tool_axis", "goal", "q_lower", "q_upper"}
    and f.name != "step_max"
]

# Goals in and far out of the workspace (reach: 1.046 m around the shoulder at z = 0.36), under the floor too.
goals = st.tuples(
    st.floats(-2.0, 2.0, allow_nan=False),
    st.floats(-2.0, 2.0, allow_nan=False),
    st.floats(-0.5, 2.5, allow_nan=False),
)
starts = st.tuples(*(st.floats(float(lo), float(hi), allow_nan=False) for lo, hi in zip(LOWER, UPPER, strict=True)))
PROPERTY_SETTINGS = settings(
    max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True
)


def _touches_the_floor(arm: ArmModel, q: tuple[float, ...]) -> bool:
    data = mujoco.MjData(arm.model)
    data.qpos[arm.qpos_adr] = q
    mujoco.mj_forward(arm.model, data)
    return data.ncon > 0


def _check_run(result: RunResult) -> None:
    rec, s, config = result.record, result.summary, result.config
    # The command: inside the limits, within a tick's speed, never NaN, and what the increments add up to.
    assert np.all(np.isfinite(rec.q_cmd)) and np.all(np.isfinite(rec.dq))
    assert np.all(rec.q_cmd >= rec.q_lower) and np.all(rec.q_cmd <= rec.q_upper)
    assert np.all(np.abs(rec.dq) <= rec.step_max + 1e-9)
    q_prev = np.vstack([rec.q_cmd0, rec.q_cmd[:-1]])
    np.testing.assert_allclose(rec.q_cmd - q_prev, rec.dq, atol=1e-12)
    held = rec.status != TickStatus.SOLVED
    np.testing.assert_array_equal(rec.dq[held], 0.0)
    # One row per tick, evenly spaced.
    max_ticks = round(config.max_time_s * config.rate_hz)
    assert 0 < s.ticks == rec.ticks <= max_ticks
    for name in PER_TICK:
        if name == "orientation_error_deg":  # a goal orientation's row only
            assert (getattr(rec, name) is None) == (config.orientation_goal() is None), name
            if getattr(rec, name) is None:
                continue
        assert len(getattr(rec, name)) == rec.ticks, name
    np.testing.assert_allclose(np.diff(rec.t), config.dt, atol=1e-9)
    # The summary's counters add up.
    assert s.status in RUN_STATUSES and s.converged == (s.status == "converged")
    assert s.holds == int(held.sum()) == sum(s.holds_by_reason.values())
    assert 0 <= s.fixture_slack_ticks <= s.ticks
    if s.status == "time_limit":
        assert s.ticks == max_ticks
    assert s.max_speed_ratio <= 1.0 + 1e-9 and s.min_limit_margin_rad >= 0.0


@PROPERTY_SETTINGS
@given(
    goal=goals,
    q0=starts,
    rate=st.sampled_from(accepted_rates()),
    r=st.sampled_from([0.0, 0.3, 1.0, 10.0]),
    fixture=st.sampled_from(FIXTURE_KINDS),
)
def test_random_runs_keep_the_command_in_the_limits_and_the_record_adds_up(
    arm: ArmModel, goal: tuple, q0: tuple, rate: int, r: float, fixture: str
) -> None:
    """Any goal, start inside the limits, rate and r: limits, speed (1e-9), no NaN, one row a tick, counters add up."""
    assume(not _touches_the_floor(arm, q0))
    config = RunConfig(goal=goal, q0=q0, rate_hz=rate, r=r, fixture=fixture, max_time_s=0.5)
    _check_run(simulate(config, arm))


@settings(max_examples=10, deadline=None, derandomize=True)
@given(
    goal=goals,
    lower_frac=st.floats(0.0, 0.45),
    upper_frac=st.floats(0.55, 1.0),
    rate=st.sampled_from([200, 1000]),
)
def test_random_software_limits_are_never_left(
    arm: ArmModel, goal: tuple, lower_frac: float, upper_frac: float, rate: int
) -> None:
    """With software limits narrowed to a random band around the start, no command leaves the band."""
    q_lower = LOWER + lower_frac * (UPPER - LOWER)
    q_upper = LOWER + upper_frac * (UPPER - LOWER)
    q0 = 0.5 * (q_lower + q_upper)
    assume(not _touches_the_floor(arm, tuple(q0)))
    config = RunConfig(
        goal=goal, q0=tuple(q0), q_lower=tuple(q_lower), q_upper=tuple(q_upper), rate_hz=rate, max_time_s=0.5
    )
    result = simulate(config, arm)
    np.testing.assert_array_equal(result.record.q_lower, q_lower)
    _check_run(result)


def _assert_bit_identical(a: RunRecord, b: RunRecord) -> None:
    for f in dataclasses.fields(RunRecord):
        if f.name == "solve_time_s":  # OSQP's own timer: wall-clock, not state
            continue
        x, y = np.asarray(getattr(a, f.name)), np.asarray(getattr(b, f.name))
        assert x.dtype == y.dtype and x.shape == y.shape, f.name
        assert x.tobytes() == y.tobytes(), f.name


def test_same_inputs_give_a_bit_identical_record(arm: ArmModel) -> None:
    """Two runs of one config (fixture, axis term, seeded noise) match bit for bit, on one model or a fresh one."""
    config = RunConfig(goal=(0.3, 0.5, 0.7), r=1.0, noise_m=2e-4, seed=7, max_time_s=1.0, rate_hz=1000)
    first = simulate(config, arm)
    _assert_bit_identical(first.record, simulate(config, arm).record)
    _assert_bit_identical(first.record, simulate(config, load_model()).record)
    assert first.summary.to_dict() == simulate(config, arm).summary.to_dict()


def test_a_different_seed_gives_a_different_noisy_record(arm: ArmModel) -> None:
    """The noise seed matters: another seed changes the measured tips (so the identity above is not vacuous)."""
    config = RunConfig(goal=(0.3, 0.5, 0.7), noise_m=2e-4, seed=7, max_time_s=0.2)
    other = dataclasses.replace(config, seed=8)
    assert not np.array_equal(simulate(config, arm).record.tip_measured, simulate(other, arm).record.tip_measured)
