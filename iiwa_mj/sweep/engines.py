"""Where a sweep's runs run: a local process pool (the default) or a Ray cluster (:mod:`iiwa_mj.sweep.ray_engine`).

An engine takes the runs still to do and yields :class:`~iiwa_mj.sweep.BatchResult`
as batches finish, in any order. Runs are batched into tasks of about
:data:`TARGET_TASK_S` so that the per-task overhead stays small; each worker
process loads a model once (:func:`iiwa_mj.sweep.run_batch` keeps them). A
run is deterministic and its row carries no timing, so a batch run twice (a
retry after a worker died) gives the same rows, and the table keeps one row per id.
"""

from __future__ import annotations

import collections
import concurrent.futures as cf
import dataclasses
import itertools
import logging
import multiprocessing
import os
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path

from iiwa_mj.errors import IiwaMjError, InvalidInputError
from iiwa_mj.sweep.core import SUMMARY_COLUMNS, BatchResult, Run, input_row, run_batch
from iiwa_mj.validation import whole_number

logger = logging.getLogger(__name__)

TARGET_TASK_S = 1.0
"""Aimed-for wall time of one task [s]: its overhead (pickling, scheduling) small against it."""

FIRST_BATCH = 2
"""Runs in each of the first tasks, before a run's cost is known."""

MAX_BATCH = 512
MAX_RETRIES = 3
"""Times a task whose worker died is run again (split into single runs after the first) before its runs
become rows of error kind ``WorkerDied``."""


@dataclasses.dataclass
class Task:
    """A batch of runs and how often its worker has died on it."""

    runs: list[Run]
    tries: int = 0


class Batcher:
    """Cuts the pending runs into tasks of about :data:`TARGET_TASK_S`, learning a run's cost as results come in.

    Args:
        runs: The runs to do, in order: read as tasks are cut, so a sweep of millions of runs is never
            held in memory at once.
        batch_size: A fixed batch size, or None to adapt.
    """

    def __init__(self, runs: Iterable[Run], batch_size: int | None = None) -> None:
        self._runs = iter(runs)
        self._next: Run | None = None
        self._more = True  # until the iterator is found empty
        self._retry: collections.deque[Task] = collections.deque()
        self._fixed = batch_size
        self._wall = 0.0
        self._timed = 0

    def observe(self, runs: int, wall_s: float) -> None:
        """Learns from a finished task of ``runs`` runs that took ``wall_s`` [s]."""
        self._timed += runs
        self._wall += wall_s

    @property
    def size(self) -> int:
        """The size of the next task."""
        if self._fixed is not None:
            return self._fixed
        if not self._timed:
            return FIRST_BATCH
        per_run = self._wall / self._timed
        return max(1, min(MAX_BATCH, round(TARGET_TASK_S / per_run))) if per_run > 0 else MAX_BATCH

    def retry(self, task: Task, counted: bool = True) -> None:
        """Queues a task again (its worker died): split into single runs, so that one bad run is found.

        Args:
            task: The lost task.
            counted: Whether the death counts against it: only when it was the one task in flight (or
                the engine can tell it was its own); a task lost with a pool that another task broke is
                queued again without a try counted.
        """
        task.tries += int(counted)
        if len(task.runs) > 1:
            for run in task.runs:
                self._retry.append(Task([run], task.tries))
        else:
            self._retry.append(task)

    def _peek(self) -> bool:
        """Whether a run is left to cut (keeps it in ``_next``)."""
        if self._next is None and self._more:
            self._next = next(self._runs, None)
            self._more = self._next is not None
        return self._next is not None

    def next(self) -> Task | None:
        """The next task, or None when every run is handed out."""
        if self._retry:
            return self._retry.popleft()
        if not self._peek():
            return None
        runs = [self._next]
        self._next = None
        runs.extend(itertools.islice(self._runs, self.size - 1))
        return Task(runs)  # type: ignore[arg-type]

    @property
    def retrying(self) -> bool:
        """Whether tasks lost with a worker are queued (they are run one at a time, to find the culprit)."""
        return bool(self._retry)

    def give_up(self, max_tries: int) -> list[Task]:
        """Takes out the queued tasks whose worker died on them more than ``max_tries`` times."""
        dead = [task for task in self._retry if task.tries > max_tries]
        for task in dead:
            self._retry.remove(task)
        return dead

    def __bool__(self) -> bool:
        return bool(self._retry) or self._peek()


def died_rows(task: Task) -> BatchResult:
    """Rows for runs whose worker died on every try: error kind ``WorkerDied``."""
    rows = []
    for run in task.runs:
        row = input_row(run)
        row.update(dict.fromkeys(SUMMARY_COLUMNS))
        row.update(
            error_kind="WorkerDied",
            error=f"the worker process died on this run {task.tries} times (a crash in the physics or the solver?)",
        )
        rows.append(row)
    return BatchResult(rows, 0.0)


def timed_batch(runs: Sequence[Run]) -> tuple[BatchResult, float]:
    """:func:`iiwa_mj.sweep.run_batch` and its wall time [s]: what a worker runs on a task."""
    started = time.perf_counter()
    result = run_batch(runs)
    return result, time.perf_counter() - started


class LocalEngine:
    """A pool of worker processes on this machine.

    A worker that dies (``BrokenProcessPool`` fails every pending task) costs
    the tasks in flight only: the pool is started again and their runs are
    queued again, each alone, and run one at a time until they are through,
    so that a run that kills its worker is told from the runs that only
    shared the pool with it. A run that kills its worker alone
    :data:`MAX_RETRIES` + 1 times is a ``WorkerDied`` row (run again when the
    sweep is resumed).

    Args:
        workers: Worker processes; every core if None.
        batch_size: Runs per task; adapted to about :data:`TARGET_TASK_S` if None.
        task: For fault tests: what a worker runs on a batch, returning its result and wall time
            (a module-level function the workers can import); :func:`timed_batch` if None.

    Raises:
        InvalidInputError: Naming 'workers' or 'batch_size' when not a whole number >= 1.
    """

    name = "local"

    def __init__(
        self,
        workers: int | None = None,
        batch_size: int | None = None,
        task: Callable[[Sequence[Run]], tuple[BatchResult, float]] | None = None,
    ) -> None:
        self._task = timed_batch if task is None else task
        if workers is None:
            self.workers = os.cpu_count() or 1
        else:
            self.workers = whole_number(workers, "workers", minimum=1, maximum=4096)
        self.batch_size = (
            None if batch_size is None else whole_number(batch_size, "batch_size", minimum=1, maximum=MAX_BATCH)
        )
        self.restarts = 0
        """Times the pool was started again after a worker died."""

    def _pool(self) -> cf.ProcessPoolExecutor:
        # forkserver: workers fork from a clean server that has imported the package once (fast, and
        # nothing of the driver's state, its threads or open files, is inherited).
        context = multiprocessing.get_context("forkserver")
        context.set_forkserver_preload(["iiwa_mj.sweep.core"])
        return cf.ProcessPoolExecutor(max_workers=self.workers, mp_context=context)

    def run(self, runs: Iterable[Run]) -> Iterator[BatchResult]:
        """Runs ``runs``, yielding each task's rows as it finishes (module docstring)."""
        batcher = Batcher(runs, self.batch_size)
        window = 2 * self.workers
        pool = self._pool()
        in_flight: dict[cf.Future[tuple[BatchResult, float]], Task] = {}
        completed = 0
        try:
            while batcher or in_flight:
                # Runs lost with a worker go one at a time, nothing beside them: a death is then theirs.
                limit = 1 if batcher.retrying else window
                broken = False
                while batcher and len(in_flight) < limit:
                    task = batcher.next()
                    assert task is not None
                    try:
                        in_flight[pool.submit(self._task, task.runs)] = task
                    except BrokenProcessPool:  # a worker died since the last wait: the pool takes no more
                        batcher.retry(task, counted=False)
                        broken = True
                        break
                if not broken:
                    alone = len(in_flight) == 1
                    finished, _ = cf.wait(in_flight, return_when=cf.FIRST_COMPLETED)
                    for future in finished:
                        task = in_flight.pop(future)
                        try:
                            result, wall_s = future.result()
                        except BrokenProcessPool:
                            broken = True
                            batcher.retry(task, counted=alone and len(task.runs) == 1)
                            continue
                        completed += 1
                        batcher.observe(len(task.runs), wall_s)
                        yield result
                if broken:
                    # Every task still in flight is lost with the pool: queue them again, start a new pool.
                    for task in in_flight.values():
                        batcher.retry(task, counted=False)
                    in_flight.clear()
                    pool.shutdown(wait=True, cancel_futures=True)
                    self.restarts += 1
                    logger.warning(
                        "a sweep worker died; pool restarted (%d so far), its tasks queued again", self.restarts
                    )
                    pool = self._pool()
                    for task in batcher.give_up(MAX_RETRIES):
                        if not completed:
                            raise IiwaMjError(
                                "every sweep worker died before finishing a run: called from a script, run_sweep "
                                "must be under `if __name__ == '__main__':` (the pool's workers import the main "
                                "module), or the model crashes MuJoCo; nothing was written for these runs"
                            )
                        yield died_rows(task)
        finally:
            pool.shutdown(wait=False, cancel_futures=True)

    def close(self) -> None:
        """Nothing held between runs (the pool lives for one :meth:`run`)."""


def pool_worker_pids() -> list[int]:
    """The process ids of this interpreter's local-pool workers (the children of its forkserver), for
    measuring them (``scripts/sweep_memory.py``) or killing one (the tests); none before a pool ran."""
    from multiprocessing import forkserver

    server = getattr(forkserver._forkserver, "_forkserver_pid", None)  # type: ignore[attr-defined]
    pids = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                ppid = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, ValueError, IndexError):
                continue
            if server is not None and ppid == server:
                pids.append(int(entry.name))
    return sorted(pids)


def make_engine(
    engine: str = "local",
    *,
    workers: int | None = None,
    batch_size: int | None = None,
    address: str | None = None,
) -> object:
    """The engine a name asks for.

    Args:
        engine: 'local' or 'ray'.
        workers: Worker processes (local) or CPUs to use (a local Ray instance); all if None.
        batch_size: Runs per task; adapted if None.
        address: With 'ray': a cluster to join (``HOST:PORT``); a local instance if None.

    Raises:
        InvalidInputError: Naming 'engine' (unknown, or Ray not installed: the install command named),
            'address' (given without ray, or unreachable), 'workers' or 'batch_size'.
    """
    if engine == "local":
        if address is not None:
            raise InvalidInputError("address", "joins a Ray cluster; accepted with --engine ray only")
        return LocalEngine(workers, batch_size)
    if engine == "ray":
        from iiwa_mj.sweep.ray_engine import RayEngine

        return RayEngine(address=address, workers=workers, batch_size=batch_size)
    raise InvalidInputError("engine", f"{engine!r}; accepted: 'local' or 'ray'")
