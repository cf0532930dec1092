"""A sweep's rows: what a worker runs on a batch (:func:`run_batch`), and the row of each run.

A row is ``id``, the inputs flat (:data:`INPUT_COLUMNS`, ``q0_1``.. for the
start), every key of ``iiwa-mj run --json`` flat (:data:`SUMMARY_COLUMNS`;
``holds_by_reason`` and ``fixture_polytope`` as JSON text), then
``error_kind`` and ``error``: a run that raises is a row with its error, not
the end of the sweep. A row carries no timing, so it is the same, bit for bit,
whatever the engine, the number of workers or the batch size. Each worker
process loads an arm's model once.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import time
from collections.abc import Sequence

from iiwa_mj.arm.loader import arm_limits
from iiwa_mj.arm.model import ArmModel
from iiwa_mj.arm.spec import ArmSpec
from iiwa_mj.errors import IiwaMjError
from iiwa_mj.sim.config import RunConfig
from iiwa_mj.sim.record import TRACKING_KEYS, RunSummary
from iiwa_mj.sim.simulate import simulate
from iiwa_mj.sweep.spec import PARAM_DEFAULTS, PARAMS, Run

logger = logging.getLogger(__name__)

INPUT_COLUMNS: tuple[str, ...] = ("arm", "goal_x", "goal_y", "goal_z", *PARAMS, "seed")
"""The inputs of a row, before the start's ``q0_1``.. columns."""

SUMMARY_COLUMNS: tuple[str, ...] = tuple(
    "fixture_polytope" if f.name == "fixture" else f.name
    for f in dataclasses.fields(RunSummary)
    if f.name not in ("goal", "r", "rate_hz") and f.name not in TRACKING_KEYS
)
"""The summary of a row: every key of ``iiwa-mj run --json`` (goal, r and rate are inputs already; the
summary's ``fixture``, the polytope's description, is ``fixture_polytope``: ``fixture`` is the input)."""

ERROR_COLUMNS = ("error_kind", "error")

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
        summary = simulate(config, _arm_for(config)).summary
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
    for field in PARAMS:
        row[field] = inputs.get(field, PARAM_DEFAULTS[field])
    row["seed"] = inputs.get("seed")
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
    row["holds_by_reason"] = json.dumps(values["holds_by_reason"], sort_keys=True, separators=(",", ":"))
    row["limited_joints"] = json.dumps(values["limited_joints"], separators=(",", ":"))
    polytope = values["fixture_polytope"]
    row["fixture_polytope"] = None if polytope is None else json.dumps(polytope, separators=(",", ":"))
    for key, value in row.items():
        if isinstance(value, float) and not math.isfinite(value):
            row[key] = None  # JSON has no infinity (a run of no ticks has no margin)
    return row
