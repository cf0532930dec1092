"""A sweep's rows: what a worker runs on a batch (:func:`run_batch`), and the row of each run.

A row is ``id``, the inputs flat (:data:`INPUT_COLUMNS`, ``q0_1``.. for the
start), every key of ``iiwa-mj run --json`` flat (:data:`SUMMARY_COLUMNS`;
``holds_by_reason`` and ``fixture_polytope`` as JSON text), then
``error_kind`` and ``error``: a run that raises is a row with its error, not
the end of the sweep. A run that follows a trajectory also has the
trajectory's :data:`TRAJECTORY_COLUMNS` after the inputs and the tracking
figures (:data:`~iiwa_mj.sim.record.TRACKING_KEYS`) after the summary; its
goal columns are the trajectory's first point, and its start, when the sweep
gives none, the pose found with the tip there (as ``iiwa-mj run`` starts it).
A sweep whose goals have an orientation also has :data:`ORIENTATION_COLUMNS`
after the inputs and :data:`ORIENTATION_SUMMARY_KEYS` after the summary; a
sweep of positions has neither. A row carries no timing, so it is the same,
bit for bit, whatever the engine, the number of workers or the batch size.
Each worker process loads an arm's model once.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import time
from collections.abc import Sequence
from pathlib import Path

from iiwa_mj.arm.loader import arm_limits
from iiwa_mj.arm.model import ArmModel
from iiwa_mj.arm.spec import ArmSpec
from iiwa_mj.errors import IiwaMjError
from iiwa_mj.sim.config import DEFAULT_TRACK_FROM_S, RunConfig
from iiwa_mj.sim.record import ORIENTATION_KEYS, TRACKING_KEYS, RunSummary
from iiwa_mj.sim.simulate import simulate, start_on_trajectory
from iiwa_mj.sweep.spec import ORIENTATION_PARAMS, PARAM_DEFAULTS, PARAMS, Run, trajectory_identity

logger = logging.getLogger(__name__)

POSITION_PARAMS: tuple[str, ...] = tuple(field for field in PARAMS if field not in ORIENTATION_PARAMS)
"""The swept fields every row has as columns (the orientation's are columns of a sweep with orientations only)."""

INPUT_COLUMNS: tuple[str, ...] = ("arm", "goal_x", "goal_y", "goal_z", *POSITION_PARAMS, "seed")
"""The inputs of a row, before the start's ``q0_1``.. columns."""

QUAT_COLUMNS = ("goal_qw", "goal_qx", "goal_qy", "goal_qz")
"""A full pose goal's quaternion (w first, unit) in a row."""
AXIS_COLUMNS = ("goal_ax", "goal_ay", "goal_az")
"""A tool axis goal's direction (unit) in a row."""

ORIENTATION_COLUMNS: tuple[str, ...] = (*QUAT_COLUMNS, *AXIS_COLUMNS, *ORIENTATION_PARAMS)
"""A sweep with orientations' columns after the inputs: a full pose's quaternion (w first, unit; empty for a
tool axis), a tool axis's direction (unit; empty for a pose), and the orientation tolerance [deg]."""

ORIENTATION_SUMMARY_KEYS: tuple[str, ...] = ("final_orientation_error_deg", "max_orientation_error_after_capture_deg")
"""The summary's orientation figures [deg]: columns of a sweep with orientations, after the summary's (the
summary's ``orientation_goal`` is the inputs' :data:`ORIENTATION_COLUMNS` already)."""

WALL_CLOCK_KEYS: tuple[str, ...] = ("plan_time_total_s", "plan_time_max_s")
"""The summary's plan times: wall time, not in a sweep's rows (the plans' count and path length are)."""

SUMMARY_COLUMNS: tuple[str, ...] = tuple(
    "fixture_polytope" if f.name == "fixture" else f.name
    for f in dataclasses.fields(RunSummary)
    if f.name not in ("goal", "r", "rate_hz", "realtime", *WALL_CLOCK_KEYS)
    and f.name not in (*TRACKING_KEYS, *ORIENTATION_KEYS)
)
"""The summary of a row: every key of ``iiwa-mj run --json`` (goal, r and rate are inputs already; the
summary's ``fixture``, the polytope's description, is ``fixture_polytope``: ``fixture`` is the input) but the
tracking and orientation keys, which only sweeps of moving or oriented goals have, and the wall-clock ones
(:data:`WALL_CLOCK_KEYS`): a row is the same whatever the engine and the machine."""

TRAJECTORY_COLUMNS: tuple[str, ...] = ("trajectory", "trajectory_id", "path_speed", "track_from_s")
"""A trajectory's run's columns after the inputs: the waypoint file's name or the path's, the trajectory's
content hash (:func:`~iiwa_mj.sweep.spec.trajectory_identity`: an edited file is another), the path's speed
[m/s] (empty for waypoints) and when the tracking figures start [s]."""

ERROR_COLUMNS = ("error_kind", "error")


def table_columns(starts: list[str], moving: bool, oriented: bool = False) -> list[str]:
    """A results table's header: with ``moving`` (a sweep of trajectories) the trajectory and tracking columns
    too, with ``oriented`` (goals with an orientation) the orientation's; without, the columns of a sweep of
    fixed positions, as they have always been."""
    return [
        "id",
        *INPUT_COLUMNS,
        *(ORIENTATION_COLUMNS if oriented else ()),
        *(TRAJECTORY_COLUMNS if moving else ()),
        *starts,
        *SUMMARY_COLUMNS,
        *(ORIENTATION_SUMMARY_KEYS if oriented else ()),
        *(TRACKING_KEYS if moving else ()),
        *ERROR_COLUMNS,
    ]


Row = dict[str, object]
"""One row: column -> a JSON value."""

_ARMS: dict[tuple[object, ...], ArmModel] = {}
"""Arms loaded in this process, by spec, tip and obstacles: a worker loads each model once."""


def _arm_for(config: RunConfig) -> ArmModel:
    key = (config.arm, config.tip_offset, config.obstacles)
    arm = _ARMS.get(key)
    if arm is None:
        arm = _ARMS[key] = config.load_arm()
    return arm


@dataclasses.dataclass(frozen=True)
class BatchResult:
    """What a batch of runs gave.

    Attributes:
        rows: One row per run, in the batch's order.
        cpu_s: CPU time the runs took in the worker [s].
        wall_s: Wall time the batch took in the worker [s]: what an engine sizes its tasks by.
    """

    rows: list[Row]
    cpu_s: float
    wall_s: float = 0.0


def run_batch(runs: Sequence[Run]) -> BatchResult:
    """Runs each run (summary only) and returns its row, with the batch's CPU and wall time: what a worker
    runs on a task. A run that raises gives a row with its error.

    Safe to run twice (an engine's retry): a row depends on its run's inputs only.
    """
    started, started_cpu = time.perf_counter(), time.process_time()
    rows = [run_row(run) for run in runs]
    return BatchResult(rows, time.process_time() - started_cpu, time.perf_counter() - started)


def run_row(run: Run) -> Row:
    """The row of one run (module docstring)."""
    row = input_row(run)
    try:
        config = run.config()
        arm = _arm_for(config)
        if run.starts_on_path:  # as `iiwa-mj run` starts a trajectory's run without --q0
            config = start_on_trajectory(config, arm)
            row.update((f"q0_{i}", value) for i, value in enumerate(config.q0 or (), start=1))
        summary = simulate(config, arm).summary
    except IiwaMjError as err:
        return error_row(row, type(err).__name__, str(err))
    except Exception as err:  # noqa: BLE001 - a run that raises is a row, never the end of the sweep
        logger.exception("run %s raised", run.id)
        return error_row(row, type(err).__name__, str(err))
    row.update(summary_row(summary))
    row.update(error_kind=None, error=None)
    return row


def error_row(row: Row, kind: str, message: str) -> Row:
    """``row`` (a run's :func:`input_row`) completed as the row of a run that raised ``kind``: no summary."""
    row.update(dict.fromkeys(SUMMARY_COLUMNS))
    row.update(error_kind=kind, error=message)
    return row


def input_row(run: Run) -> Row:
    """The row's id and inputs, flat."""
    inputs = run.inputs
    arm = inputs["arm"]
    row: Row = {"id": run.id, "arm": arm.get("name") if isinstance(arm, dict) else str(arm)}
    row["goal_x"], row["goal_y"], row["goal_z"] = inputs["goal"]
    for field in POSITION_PARAMS:
        row[field] = inputs.get(field, PARAM_DEFAULTS[field])
    row["seed"] = inputs.get("seed")
    quat, axis = inputs.get("goal_quat"), inputs.get("goal_axis")
    if quat is not None or axis is not None:  # a position goal's row has no orientation columns
        row.update(zip(QUAT_COLUMNS, quat or (None,) * 4, strict=True))
        row.update(zip(AXIS_COLUMNS, axis or (None,) * 3, strict=True))
        for field in ORIENTATION_PARAMS:
            row[field] = inputs.get(field, PARAM_DEFAULTS[field])
    trajectory = inputs.get("trajectory")
    if trajectory is not None:
        row["trajectory"] = Path(trajectory["file"]).name if trajectory.get("file") else trajectory["kind"]
        row["trajectory_id"] = trajectory_identity(trajectory)
        row["path_speed"] = trajectory.get("speed")  # a named path's; None for waypoints
        row["track_from_s"] = inputs.get("track_from_s", DEFAULT_TRACK_FROM_S)
        if run.starts_on_path:
            return row  # the start is the pose found on the first point: run_row writes it
    q0 = inputs.get("q0")
    if q0 is None:  # the arm's own start, written out
        try:
            q0 = list(arm_limits(ArmSpec.from_dict(arm)).q_start)
        except IiwaMjError:
            q0 = []
    for i, value in enumerate(q0, start=1):
        row[f"q0_{i}"] = value
    return row


def summary_row(summary: RunSummary) -> Row:
    """A summary as row columns: ``holds_by_reason``, ``limited_joints`` and ``fixture`` as compact JSON text."""
    values = summary.to_dict()
    values["fixture_polytope"] = values.pop("fixture")
    row = {key: values[key] for key in SUMMARY_COLUMNS}
    row.update((key, values[key]) for key in TRACKING_KEYS if key in values)  # a goal that moved
    row.update((key, values[key]) for key in ORIENTATION_SUMMARY_KEYS if values.get(key) is not None)
    row["holds_by_reason"] = json.dumps(values["holds_by_reason"], sort_keys=True, separators=(",", ":"))
    row["limited_joints"] = json.dumps(values["limited_joints"], separators=(",", ":"))
    polytope = values["fixture_polytope"]
    row["fixture_polytope"] = None if polytope is None else json.dumps(polytope, separators=(",", ":"))
    for key, value in row.items():
        if isinstance(value, float) and not math.isfinite(value):
            row[key] = None  # JSON has no infinity (a run of no ticks has no margin)
    return row
