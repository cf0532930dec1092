"""A sweep's folder: ``sweep.json`` naming the sweep, the append-only journal of rows, and the tables at the end.

Rows go to ``DIR/journal.jsonl`` as each run finishes (one JSON object a line,
flushed and synced), and at the end to ``DIR/results.csv`` sorted by id (and
``results.parquet`` where pyarrow is installed). ``DIR/sweep.json`` names the
sweep by its digest and the versions that made its rows: the same sweep run
into the folder again resumes it (only the ids missing from the journal run),
another sweep is refused there. A lock keeps a second process out while one writes.
"""

from __future__ import annotations

import csv
import fcntl
import json
import logging
import os
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import TextIO

from iiwa_mj.errors import InvalidInputError
from iiwa_mj.out_dir import check_out_dir
from iiwa_mj.sim.record import RUN_STATUSES
from iiwa_mj.sweep.rows import Row, table_columns
from iiwa_mj.sweep.spec import SweepSpec

logger = logging.getLogger(__name__)

JOURNAL_FILE = "journal.jsonl"
RESULTS_FILE = "results.csv"
PARQUET_FILE = "results.parquet"
SPEC_FILE = "sweep.json"
LOCK_FILE = ".lock"


class Journal:
    """The sweep's output folder: its spec, the append-only journal of rows, and the table at the end.

    Args:
        out_dir: The folder; created if missing.
        spec: The sweep.

    Raises:
        InvalidInputError: Naming 'out' when the folder holds another sweep's
            journal, or cannot be a folder.
    """

    def __init__(self, out_dir: Path, spec: SweepSpec) -> None:
        self.out_dir = Path(out_dir)
        self.spec = spec
        self.path = self.out_dir / JOURNAL_FILE
        check_sweep_dir(self.out_dir, spec)
        self._file: TextIO | None = None
        self._lock: int | None = None

    def rows(self) -> Iterator[tuple[int, Row]]:
        """Every whole row of the journal with its byte offset; a torn or garbled line is skipped."""
        if not self.path.exists():
            return
        with self.path.open("rb") as f:
            offset = 0
            for line in f:
                start, offset = offset, offset + len(line)
                if not line.endswith(b"\n"):
                    continue  # the row in flight when the sweep was killed: it is run again
                try:
                    row = json.loads(line)
                except ValueError:
                    logger.warning("%s: an unreadable line at byte %d is skipped", self.path, start)
                    continue
                if isinstance(row, dict) and isinstance(row.get("id"), str):
                    yield start, row

    def index(self) -> tuple[dict[str, tuple[int, bool, str]], list[str]]:
        """One pass over the journal: for each id the row that stands for it, and the start columns seen.

        The row that stands for an id is its last real one (a ``WorkerDied`` row only if it has no
        other); it is kept as ``(offset, worker_died, outcome)``, the outcome its status or ``error``,
        so that memory holds the ids and not the rows.
        """
        entries: dict[str, tuple[int, bool, str]] = {}
        starts: dict[str, None] = {}
        for offset, row in self.rows():
            run = str(row["id"])
            died = _died(row)
            previous = entries.get(run)
            if previous is None or previous[1] or not died:
                entries[run] = (offset, died, "error" if row.get("error_kind") else str(row.get("status")))
            starts.update(dict.fromkeys(k for k in row if k.startswith("q0_")))
        return entries, sorted(starts, key=lambda k: int(k[3:]))

    def done_ids(self) -> set[str]:
        """The ids already done: every id with a row that is not ``WorkerDied`` (those are run again)."""
        return {run for run, (_, died, _) in self.index()[0].items() if not died}

    def open(self) -> None:
        """Starts (or resumes) the journal: locks the folder, writes sweep.json, drops a torn last line.

        Raises:
            InvalidInputError: Naming 'out' when another sweep holds the folder's lock, or wrote
                another sweep.json there meanwhile.
        """
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self._lock = os.open(self.out_dir / LOCK_FILE, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(self._lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as err:
            os.close(self._lock)
            self._lock = None
            raise InvalidInputError(
                "out", f"{self.out_dir} is being written by another sweep now; accepted: another folder, or wait"
            ) from err
        spec_path = self.out_dir / SPEC_FILE
        record = {"digest": self.spec.digest(), "versions": package_versions(), "spec": self.spec.to_dict()}
        try:
            fd = os.open(spec_path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        except FileExistsError:
            check_sweep_dir(self.out_dir, self.spec)  # written by another process since: the same sweep?
        else:
            with os.fdopen(fd, "w") as f:
                f.write(json.dumps(record, indent=1) + "\n")
        self._truncate_torn_tail()
        self._file = self.path.open("a", encoding="utf-8")

    def _truncate_torn_tail(self) -> None:
        if not self.path.exists():
            return
        with self.path.open("rb+") as f:
            data = f.read()
            keep = data.rfind(b"\n") + 1
            if keep != len(data):
                f.truncate(keep)

    def write(self, rows: Iterable[Row]) -> None:
        """Appends rows and flushes them to the disk."""
        assert self._file is not None, "open() first"
        for row in rows:
            self._file.write(json.dumps(row, separators=(",", ":"), allow_nan=False) + "\n")
        self._file.flush()
        os.fsync(self._file.fileno())

    def close(self) -> None:
        """Closes the journal and releases the folder (idempotent)."""
        if self._file is not None:
            self._file.close()
            self._file = None
        if self._lock is not None:
            os.close(self._lock)  # releases the flock
            self._lock = None

    def finish(self) -> tuple[list[Path], dict[str, int]]:
        """Writes results.csv (and results.parquet with pyarrow) from the journal, sorted by id, one row per
        id of this sweep (whatever else got in), and counts the rows by outcome.

        Reads the journal twice (an index of offsets, then the rows in id order), so that memory holds
        the ids and not the rows.

        Returns:
            The files written, and the rows by status (``error`` for runs that raised).
        """
        ids = {run.id for run in self.spec.runs()}
        entries, starts = self.index()
        offsets = {run: entry[0] for run, entry in entries.items() if run in ids}
        header = table_columns(starts, moving=bool(self.spec.trajectories), oriented=bool(self.spec.orientations))
        out = self.out_dir / RESULTS_FILE
        tmp = out.with_suffix(".partial")
        try:
            with self.path.open("rb") as journal, tmp.open("w", newline="", encoding="utf-8") as f:
                writer = csv.DictWriter(f, fieldnames=header, extrasaction="ignore", lineterminator="\n")
                writer.writeheader()
                for run in sorted(offsets):
                    journal.seek(offsets[run])
                    row = json.loads(journal.readline())
                    writer.writerow({k: _cell(v) for k, v in row.items()})
            os.replace(tmp, out)
        finally:
            tmp.unlink(missing_ok=True)
        written = [out]
        parquet = _write_parquet(out, self.out_dir / PARQUET_FILE)
        if parquet is not None:
            written.append(parquet)
        counts: dict[str, int] = {}
        for run, (_, _, outcome) in entries.items():
            if run in ids:
                counts[outcome] = counts.get(outcome, 0) + 1
        order = [*RUN_STATUSES, "error"]
        statuses = dict(sorted(counts.items(), key=lambda kv: order.index(kv[0]) if kv[0] in order else len(order)))
        return written, statuses


def _cell(value: object) -> object:
    """A row value as CSV text: floats at full precision (repr), None empty."""
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    return value


def _write_parquet(csv_path: Path, out: Path) -> Path | None:
    try:
        import pyarrow.csv as pacsv
        import pyarrow.parquet as pq
    except ImportError:
        return None
    table = pacsv.read_csv(csv_path)
    tmp = out.with_suffix(".partial")
    try:
        pq.write_table(table, tmp)
        os.replace(tmp, out)
    finally:
        tmp.unlink(missing_ok=True)
    return out


def _died(row: Row) -> bool:
    return row.get("error_kind") == "WorkerDied"


def package_versions() -> dict[str, str]:
    """The versions a row depends on: iiwa-mj and the libraries that compute it."""
    import importlib.metadata

    versions = {}
    for dist in ("iiwa-mj", "mujoco", "osqp", "numpy", "scipy"):
        try:
            versions[dist] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            versions[dist] = "none"
    return versions


def check_sweep_dir(out_dir: Path, spec: SweepSpec) -> None:
    """Refuses a folder that is a file or holds another sweep's journal; the same sweep's is resumed.

    Raises:
        InvalidInputError: Naming 'out'. Nothing is created here.
    """
    out_dir = Path(out_dir)
    check_out_dir(out_dir, accepted="new, or this sweep's", probe=False)
    spec_path = out_dir / SPEC_FILE
    if spec_path.exists():
        try:
            digest = json.loads(spec_path.read_text())["digest"]
        except (OSError, ValueError, KeyError) as err:
            raise InvalidInputError("out", f"{spec_path} is not a sweep's; accepted: a new folder") from err
        if digest != spec.digest():
            raise InvalidInputError(
                "out",
                f"{out_dir} holds another sweep's journal (sweep {digest}, this one {spec.digest()}); "
                "accepted: a new folder, or this same sweep to resume it",
            )
        recorded = json.loads(spec_path.read_text()).get("versions")
        if recorded is not None and recorded != package_versions():
            raise InvalidInputError(
                "out",
                f"{out_dir}'s rows were made with {recorded}, this is {package_versions()}: resumed, the table "
                "would mix rows of two versions; accepted: a new folder, or the versions it was made with",
            )
    elif (out_dir / JOURNAL_FILE).exists():
        raise InvalidInputError("out", f"{out_dir} holds a journal of no known sweep; accepted: a new folder")
