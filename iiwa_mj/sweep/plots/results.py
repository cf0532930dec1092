"""A sweep's results.csv read into columns (:class:`SweepResults`), and the outcome of each row.

The outcome of a row is its ``status``, or ``error`` for a row whose run raised
(``error_kind`` set). Every figure and table of a sweep reads its table through
:func:`load_results`; nothing here imports matplotlib.
"""

from __future__ import annotations

import csv
import dataclasses
import logging
import math
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from iiwa_mj.errors import InvalidInputError
from iiwa_mj.sweep.journal import RESULTS_FILE
from iiwa_mj.sweep.spec import PARAMS

logger = logging.getLogger(__name__)

OUTCOMES: tuple[str, ...] = (
    "converged",
    "time_limit",
    "blocked",
    "joint_limits",
    "local_minimum",
    "no_path",
    "unreachable",
    "error",
)
"""How a row can end, best first: a run's status, or 'error' for a run that raised. ('stopped', a live run
halted from outside, never ends a sweep's run: it has a colour, not a column.)"""

AXES: tuple[str, ...] = (*PARAMS, "arm")
"""Columns that can be a sweep's axis, in the order figures and tables take them."""

EXTRA_MAP_WORDS = ("isotropy", "condition")
"""Numeric columns whose name holds one of these get a workspace map too (manipulability at the goal)."""

TEXT_COLUMNS = frozenset(
    {
        "id",
        "arm",
        "fixture",
        "status",
        "converged",
        "holds_by_reason",
        "fixture_polytope",
        "error_kind",
        "error",
        "trajectory",
        "trajectory_id",
    }
)
"""Columns read as text even where every cell looks like a number (an id of digits)."""

REQUIRED_COLUMNS = ("id", "goal_x", "goal_y", "goal_z", "r", "status", "error_kind")

ACCEPTED = "accepted: a sweep folder holding results.csv (iiwa-mj sweep --out DIR)"


@dataclasses.dataclass(frozen=True)
class SweepResults:
    """The columns of a sweep's results.csv.

    Attributes:
        path: The file read.
        columns: Column name -> array, one entry per row, in the file's order:
            float64 where every non-empty cell is a number (empty cells NaN),
            else text (empty cells ``""``).
    """

    path: Path
    columns: Mapping[str, np.ndarray]

    def __len__(self) -> int:
        return len(self.columns["id"])

    def __getitem__(self, name: str) -> np.ndarray:
        return self.columns[name]

    def __contains__(self, name: object) -> bool:
        return name in self.columns

    @property
    def outcomes(self) -> np.ndarray:
        """Each row's outcome (:data:`OUTCOMES`): its status, or 'error' where its run raised."""
        status = self["status"]
        raised = (self["error_kind"] != "") | (status == "")
        return np.where(raised, "error", status)

    def levels(self, name: str) -> list[object]:
        """The distinct values of a column, sorted (numbers as floats, NaN left out)."""
        values = self[name]
        if values.dtype.kind == "f":
            return [float(v) for v in np.unique(values[np.isfinite(values)])]
        return [text for text in sorted({str(v) for v in values if v != ""})]

    @property
    def swept(self) -> tuple[str, ...]:
        """The columns of :data:`AXES` that take more than one value here, in that order."""
        return tuple(name for name in AXES if name in self and len(self.levels(name)) > 1)

    @property
    def extra_map_columns(self) -> tuple[str, ...]:
        """Numeric columns of manipulability at the goal (:data:`EXTRA_MAP_WORDS`), in the file's order."""
        return tuple(
            name
            for name, values in self.columns.items()
            if values.dtype.kind == "f" and any(word in name.lower() for word in EXTRA_MAP_WORDS)
        )


def load_results(path: str | Path) -> SweepResults:
    """Reads a sweep's results.csv into columns.

    Args:
        path: The sweep's folder, or its results.csv.

    Returns:
        The columns (see :class:`SweepResults`).

    Raises:
        InvalidInputError: Naming 'sweep_dir' when the file is missing, unreadable,
            ragged or lacks a column every sweep writes.
    """
    path = Path(path)
    csv_path = path / RESULTS_FILE if path.is_dir() else path
    if not csv_path.exists():
        where = f"{path} does not exist" if not path.exists() else f"{path} holds no {RESULTS_FILE}"
        raise InvalidInputError("sweep_dir", f"{where}; {ACCEPTED}")
    try:
        with csv_path.open(newline="", encoding="utf-8") as f:
            reader = csv.reader(f)
            header = next(reader, None)
            rows = list(reader)
    except OSError as err:
        raise InvalidInputError("sweep_dir", f"{csv_path}: cannot read it ({err.strerror}); {ACCEPTED}") from err
    except (UnicodeDecodeError, csv.Error) as err:
        raise InvalidInputError("sweep_dir", f"{csv_path}: not a results table ({err}); {ACCEPTED}") from err
    if not header:
        raise InvalidInputError("sweep_dir", f"{csv_path} is empty; {ACCEPTED}")
    missing = [name for name in REQUIRED_COLUMNS if name not in header]
    if missing:
        raise InvalidInputError("sweep_dir", f"{csv_path} has no column {', '.join(missing)}; {ACCEPTED}")
    for line, row in enumerate(rows, start=2):
        if len(row) != len(header):
            raise InvalidInputError(
                "sweep_dir", f"{csv_path}, line {line}: {len(row)} cells for {len(header)} columns; {ACCEPTED}"
            )
    columns = {name: _column(name, [row[j] for row in rows]) for j, name in enumerate(header)}
    logger.debug("read %d rows of %d columns from %s", len(rows), len(header), csv_path)
    return SweepResults(csv_path, columns)


def _column(name: str, cells: list[str]) -> np.ndarray:
    if name not in TEXT_COLUMNS:
        try:
            return np.array([float(c) if c != "" else math.nan for c in cells], dtype=float)
        except ValueError:
            pass
    return np.array(cells, dtype=str) if cells else np.array([], dtype=str)


def outcome_names(results: SweepResults) -> list[str]:
    """:data:`OUTCOMES`, then any other status the table holds (one added after this module)."""
    others = sorted(set(results.outcomes.tolist()) - set(OUTCOMES))
    return [*OUTCOMES, *others]
