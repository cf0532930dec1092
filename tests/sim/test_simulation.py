"""The closed loop on the four scenarios: convergence, limits, capture, axis, record."""

from __future__ import annotations

import json

import mujoco
import numpy as np
import pytest

from iiwa_mj.arm.model import ArmModel
from iiwa_mj.arm.sensor import Sensor
from iiwa_mj.arm.spec import Q0
from iiwa_mj.control.controller import Controller
from iiwa_mj.control.fixture import CAPTURE_RADIUS_M
from iiwa_mj.control.solution import TickStatus
from iiwa_mj.control.weights import ObjectiveWeights
from iiwa_mj.errors import InvalidInputError
from iiwa_mj.sim.config import RunConfig
from iiwa_mj.sim.record import RunRecord, save_run
from iiwa_mj.sim.scenarios import SCENARIOS, scenario
from iiwa_mj.sim.simulate import RunResult, simulate
from tests.conftest import SCENARIO_RATES_HZ

RUNS = [(s.name, rate) for s in SCENARIOS for rate in SCENARIO_RATES_HZ]


@pytest.mark.parametrize(("name", "rate"), RUNS)
def test_scenario_converges_within_10_s(scenario_runs: dict, name: str, rate: int) -> None:
    """Each scenario ends within 0.1 mm of its goal, at rest, inside 10 s simulated, never holding."""
    s = scenario_runs[(name, rate)].summary
    assert s.status == "converged"
    assert s.final_error_m <= 1e-4
    assert s.sim_time_s <= 10.0
    assert s.holds == 0


@pytest.mark.parametrize(("name", "rate"), RUNS)
def test_every_command_respects_joint_position_and_speed_limits(scenario_runs: dict, name: str, rate: int) -> None:
    """In every tick the command is inside the joint limits and |dq_i| <= qdot_max_i dt (to 1e-9)."""
    result: RunResult = scenario_runs[(name, rate)]
    rec = result.record
    assert np.all(rec.q_cmd >= rec.q_lower) and np.all(rec.q_cmd <= rec.q_upper)
    assert np.all(np.abs(rec.dq) <= rec.step_max + 1e-9)
    # The recorded increments are what moved the command.
    q_prev = np.vstack([rec.q_cmd0, rec.q_cmd[:-1]])
    np.testing.assert_allclose(rec.q_cmd - q_prev, rec.dq, atol=1e-15)
    assert result.summary.max_speed_ratio <= 1.0 + 1e-9
    assert result.summary.min_limit_margin_rad >= 0.0


@pytest.mark.parametrize(("name", "rate"), RUNS)
def test_tip_never_leaves_3mm_after_first_entering(scenario_runs: dict, name: str, rate: int) -> None:
    """Once the measured tip first comes within 3 mm of the goal it stays within 3 mm to the end."""
    rec = scenario_runs[(name, rate)].record
    errors = rec.errors_with_final()
    first = int(np.argmax(errors <= CAPTURE_RADIUS_M))
    assert errors[first] <= CAPTURE_RADIUS_M
    assert np.all(errors[first:] <= CAPTURE_RADIUS_M)
    assert scenario_runs[(name, rate)].summary.max_error_after_capture_m == pytest.approx(errors[first:].max())


@pytest.mark.parametrize("rate", SCENARIO_RATES_HZ)
@pytest.mark.parametrize("goal", ["close", "far"])
def test_axis_term_halves_the_tool_tilt(scenario_runs: dict, rate: int, goal: str) -> None:
    """With r = 1 the B run ends with at most half the tool-axis tilt of its A twin."""
    a = scenario_runs[(f"A-{goal}", rate)].summary
    b = scenario_runs[(f"B-{goal}", rate)].summary
    assert a.tilt_deg > 1.0
    assert b.tilt_deg <= 0.5 * a.tilt_deg


def test_summary_figures_follow_from_the_record(scenario_runs: dict) -> None:
    """Summary tilt, margin, speed ratio and tick count are recomputed from the record."""
    result = scenario_runs[("B-far", 500)]
    rec, s = result.record, result.summary
    assert s.ticks == rec.ticks == len(rec.q) == len(rec.status)
    cos = np.clip(rec.final_tool_axis @ rec.tool_axis[0], -1, 1)
    assert s.tilt_deg == pytest.approx(np.degrees(np.arccos(cos)))
    assert s.max_speed_ratio == pytest.approx(np.max(np.abs(rec.dq) / rec.step_max))
    assert s.min_limit_margin_rad == pytest.approx(
        min((rec.q_cmd - rec.q_lower).min(), (rec.q_upper - rec.q_cmd).min())
    )
    np.testing.assert_allclose(np.diff(rec.t), 1 / 500, atol=1e-12)
    np.testing.assert_allclose(rec.error, np.linalg.norm(rec.tip - rec.goal, axis=1))


def test_start_and_end_at_the_report_pose(scenario_runs: dict) -> None:
    """The first tick measures the tip at the report's start (-0.4, 0, 0.554) with the tool down."""
    rec = scenario_runs[("A-close", 500)].record
    np.testing.assert_allclose(rec.tip[0], [-0.4, 0.0, 0.554], atol=1e-9)
    np.testing.assert_allclose(rec.tool_axis[0], [0.0, 0.0, -1.0], atol=1e-9)


def test_control_at_2000_hz_converges(arm: ArmModel) -> None:
    """At 2 kHz control (physics at 2 kHz) the close scenario converges within the limits."""
    result = simulate(scenario("A-close").config(rate_hz=2000), arm)
    assert result.summary.converged
    assert result.summary.max_speed_ratio <= 1.0 + 1e-9


def test_time_limit_ends_an_unfinished_run(arm: ArmModel) -> None:
    """A run cut short by max_time_s reports 'time_limit' with one row per tick."""
    result = simulate(scenario("A-far").config(max_time_s=0.5), arm)
    assert result.summary.status == "time_limit" and not result.summary.converged
    assert result.record.ticks == 250


def test_sensor_reads_the_simulation_state(arm: ArmModel) -> None:
    """The measurement is MuJoCo's own state: qpos, qvel, tip site, its z axis and mj_jacSite."""
    data = mujoco.MjData(arm.model)
    rng = np.random.default_rng(31)
    data.qpos[arm.qpos_adr] = rng.uniform(arm.q_lower, arm.q_upper)
    data.qvel[arm.dof_adr] = rng.normal(size=7)
    mujoco.mj_forward(arm.model, data)
    meas = Sensor(arm).read(data)
    np.testing.assert_array_equal(meas.q, data.qpos[arm.qpos_adr])
    np.testing.assert_array_equal(meas.qdot, data.qvel[arm.dof_adr])
    np.testing.assert_array_equal(meas.tip, data.site_xpos[arm.tip_site_id])
    np.testing.assert_array_equal(meas.tool_axis, data.site_xmat[arm.tip_site_id].reshape(3, 3)[:, 2])
    jacp, jacr = np.zeros((3, arm.model.nv)), np.zeros((3, arm.model.nv))
    mujoco.mj_jacSite(arm.model, data, jacp, jacr, arm.tip_site_id)
    np.testing.assert_array_equal(meas.jac_pos, jacp[:, arm.dof_adr])
    np.testing.assert_array_equal(meas.jac_rot, jacr[:, arm.dof_adr])


def test_failed_solve_holds_the_last_command(arm: ArmModel) -> None:
    """A tick whose solve fails leaves the command unchanged and says why."""
    data = mujoco.MjData(arm.model)
    data.qpos[arm.qpos_adr] = Q0
    mujoco.mj_forward(arm.model, data)
    meas = Sensor(arm).read(data)
    controller = Controller(
        arm, 1 / 500, ObjectiveWeights(), np.array([0.3, 0.5, 0.7]), Q0, meas, solver_settings={"max_iter": 1}
    )
    before = controller.q_cmd.copy()
    solution = controller.step(meas)
    assert solution.status is TickStatus.NOT_SOLVED and solution.reason
    np.testing.assert_array_equal(controller.q_cmd, before)


def test_start_outside_the_limits_is_refused(arm: ArmModel) -> None:
    """A start pose beyond a joint limit is refused, naming q0 and the limits."""
    q0 = np.array(Q0)
    q0[1] = 2.2
    with pytest.raises(InvalidInputError, match="q0.*outside the joint limits"):
        simulate(RunConfig(goal=(0.3, 0.5, 0.7), q0=tuple(q0)), arm)


@pytest.mark.parametrize(
    ("field", "kwargs"),
    [
        ("rate_hz", {"rate_hz": 300}),
        ("rate_hz", {"rate_hz": 0}),
        ("goal", {"goal": (0.1, 0.2)}),
        ("goal", {"goal": (0.1, float("inf"), 0.2)}),
        ("q0", {"q0": (0.0,) * 6}),
        ("max_time_s", {"max_time_s": -1.0}),
        ("r", {"r": -0.5}),
    ],
)
def test_bad_run_config_names_the_field(field: str, kwargs: dict) -> None:
    """Each malformed run input is refused with an error naming its field."""
    base = {"goal": (0.3, 0.5, 0.7)}
    base.update(kwargs)
    with pytest.raises(InvalidInputError, match=field):
        RunConfig(**base)


def test_saved_run_files_get_the_users_file_mode(scenario_runs: dict, tmp_path) -> None:
    """Under umask 022 the saved record and summary are 0644, not the temporary files' private 0600."""
    import os

    result = scenario_runs[("A-close", 200)]
    old = os.umask(0o022)
    try:
        save_run(tmp_path, result.record, result.summary, result.config.to_dict())
    finally:
        os.umask(old)
    for name in ("record.npz", "summary.json"):
        assert (tmp_path / name).stat().st_mode & 0o777 == 0o644


def test_saved_run_round_trips(scenario_runs: dict, tmp_path) -> None:
    """save_run writes record.npz and summary.json that read back to the same record and summary."""
    result = scenario_runs[("B-close", 200)]
    save_run(tmp_path, result.record, result.summary, result.config.to_dict())
    loaded = RunRecord.load_npz(tmp_path / "record.npz")
    np.testing.assert_array_equal(loaded.q_cmd, result.record.q_cmd)
    np.testing.assert_array_equal(loaded.status, result.record.status)
    payload = json.loads((tmp_path / "summary.json").read_text())
    assert payload["summary"] == json.loads(json.dumps(result.summary.to_dict()))
    assert payload["config"]["goal"] == [-0.5, 0.0, 0.1]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["record.npz", "summary.json"]


def test_active_bounds_mark_speed_saturation(scenario_runs: dict) -> None:
    """Ticks that ran a joint at its rated speed are marked active on that joint, free ticks are not."""
    rec = scenario_runs[("B-far", 500)].record
    active = rec.active_bounds()
    saturated = np.abs(rec.dq) >= rec.step_max - 1e-9
    assert saturated.any()
    assert np.all(active[saturated] != 0)
    free = np.abs(rec.dq) < 0.5 * rec.step_max
    near_limit = np.minimum(rec.q_cmd - rec.q_lower, rec.q_upper - rec.q_cmd) < 2 * rec.step_max
    assert np.all(active[free & ~near_limit] == 0)
