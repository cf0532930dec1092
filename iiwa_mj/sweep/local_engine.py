"""The local engine: a sweep's runs on a pool of worker processes of this machine (the default engine).

Workers fork from a forkserver that has imported :mod:`iiwa_mj.sweep.rows` (what they run) once, so a
worker starts fast and inherits nothing of the driver's state. A worker that dies costs the tasks in
flight only: the pool starts again and their runs are queued again (:class:`~iiwa_mj.sweep.engine.Batcher`).
"""

from __future__ import annotations

import concurrent.futures as cf
import logging
import multiprocessing
import os
from collections.abc import Iterable, Iterator
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path

from iiwa_mj.errors import IiwaMjError
from iiwa_mj.sweep.engine import MAX_BATCH, MAX_RETRIES, Batcher, BatchTask, Task, died_rows
from iiwa_mj.sweep.rows import BatchResult, run_batch
from iiwa_mj.sweep.spec import Run
from iiwa_mj.validation import whole_number

logger = logging.getLogger(__name__)

WORKER_MODULE = run_batch.__module__
"""The module that holds what the workers run: the forkserver imports it once, before any worker forks."""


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
        batch_size: Runs per task; adapted to about :data:`~iiwa_mj.sweep.engine.TARGET_TASK_S` if None.
        task: For fault tests: what a worker runs on a batch (a module-level function the workers can
            import); :func:`~iiwa_mj.sweep.rows.run_batch` if None.

    Raises:
        InvalidInputError: Naming 'workers' or 'batch_size' when not a whole number >= 1.
    """

    name = "local"

    def __init__(
        self, workers: int | None = None, batch_size: int | None = None, task: BatchTask | None = None
    ) -> None:
        self._task = run_batch if task is None else task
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
        # forkserver: workers fork from a clean server that has imported what they run once (fast, and
        # nothing of the driver's state, its threads or open files, is inherited).
        context = multiprocessing.get_context("forkserver")
        context.set_forkserver_preload([WORKER_MODULE])
        return cf.ProcessPoolExecutor(max_workers=self.workers, mp_context=context)

    def run(self, runs: Iterable[Run]) -> Iterator[BatchResult]:
        """Runs ``runs``, yielding each task's rows as it finishes (class docstring).

        Raises:
            IiwaMjError: When every worker died before a single run finished (a script without a main
                guard, or a model that crashes MuJoCo).
        """
        batcher = Batcher(runs, self.batch_size)
        pool = self._pool()
        in_flight: dict[cf.Future[BatchResult], Task] = {}
        completed = 0
        try:
            while batcher or in_flight:
                broken = not self._submit(pool, batcher, in_flight)
                if not broken:
                    alone = len(in_flight) == 1
                    finished, _ = cf.wait(in_flight, return_when=cf.FIRST_COMPLETED)
                    for future in finished:
                        task = in_flight.pop(future)
                        try:
                            result = future.result()
                        except BrokenProcessPool:
                            broken = True
                            batcher.retry(task, counted=alone and len(task.runs) == 1)
                            continue
                        completed += 1
                        batcher.observe(len(task.runs), result.wall_s)
                        yield result
                if broken:
                    pool = self._restart(pool, batcher, in_flight)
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

    def _submit(
        self, pool: cf.ProcessPoolExecutor, batcher: Batcher, in_flight: dict[cf.Future[BatchResult], Task]
    ) -> bool:
        """Fills the window of tasks in flight; False when the pool was found broken (a worker died)."""
        # Runs lost with a worker go one at a time, nothing beside them: a death is then theirs.
        limit = 1 if batcher.retrying else 2 * self.workers
        while batcher and len(in_flight) < limit:
            task = batcher.next()
            assert task is not None
            try:
                in_flight[pool.submit(self._task, task.runs)] = task
            except BrokenProcessPool:  # a worker died since the last wait: the pool takes no more
                batcher.retry(task, counted=False)
                return False
        return True

    def _restart(
        self, pool: cf.ProcessPoolExecutor, batcher: Batcher, in_flight: dict[cf.Future[BatchResult], Task]
    ) -> cf.ProcessPoolExecutor:
        """A new pool for a broken one: every task still in flight is lost with it and queued again."""
        for task in in_flight.values():
            batcher.retry(task, counted=False)
        in_flight.clear()
        pool.shutdown(wait=True, cancel_futures=True)
        self.restarts += 1
        logger.warning("a sweep worker died; pool restarted (%d so far), its tasks queued again", self.restarts)
        return self._pool()

    def close(self) -> None:
        """Nothing held between runs (the pool lives for one :meth:`run`)."""


def pool_worker_pids() -> list[int]:
    """The process ids of this interpreter's local-pool workers (the children of its forkserver), for
    measuring them (``scripts/costs/sweep_memory.py``) or killing one (the tests); none before a pool ran."""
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
