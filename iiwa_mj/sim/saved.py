"""A saved run read back: the record and config that ``iiwa-mj run --out DIR`` wrote, for redrawing or study.

:func:`iiwa_mj.sim.record.save_run` writes ``record.npz`` and ``summary.json``
into a folder; :func:`load_run` reads them and rebuilds the run's
:class:`~iiwa_mj.sim.config.RunConfig`, so that the run can be drawn with the
arm and tip offset it ran with.
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path
from typing import NamedTuple

from iiwa_mj.errors import InvalidInputError
from iiwa_mj.sim.config import RunConfig
from iiwa_mj.sim.record import RECORD_FILE, SUMMARY_FILE, RunRecord


class SavedRun(NamedTuple):
    """A run read back by :func:`load_run`.

    Attributes:
        record: Its record.
        config: Its inputs (the arm and tip offset to draw it with among them).
        title: A title for its figures (the folder's name).
    """

    record: RunRecord
    config: RunConfig
    title: str


def load_run(run_dir: Path) -> SavedRun:
    """Reads a run saved by :func:`iiwa_mj.sim.record.save_run` (``iiwa-mj run --out DIR``).

    A summary written before runs named their arm (no ``config["arm"]``) is a
    run of the built-in iiwa 14; one with no config at all, a run of it with
    the default tip to the record's goal.

    Args:
        run_dir: The folder holding ``record.npz`` and ``summary.json``.

    Returns:
        The record, the config and a title.

    Raises:
        InvalidInputError: If a file is missing or unreadable, or the config
            does not make a run (say, its arm's model file is gone).
    """
    run_dir = Path(run_dir)
    record_path, summary_path = run_dir / RECORD_FILE, run_dir / SUMMARY_FILE
    for path in (record_path, summary_path):
        if not path.is_file():
            raise InvalidInputError(
                "run_dir", f"{path} not found; save a run with 'iiwa-mj run --out DIR' and render DIR"
            )
    try:
        record = RunRecord.load_npz(record_path)
        values = json.loads(summary_path.read_text()).get("config") or {}
    except (OSError, ValueError, KeyError, AttributeError, zipfile.BadZipFile) as err:
        raise InvalidInputError("run_dir", f"cannot read the run in {run_dir}: {err}") from err
    try:
        config = RunConfig.from_dict({"goal": record.goal.tolist(), **values})
    except InvalidInputError as err:
        raise InvalidInputError("run_dir", f"{summary_path}: its config does not make a run: {err}") from err
    return SavedRun(record, config, run_dir.resolve().name)
