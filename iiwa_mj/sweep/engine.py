"""What a sweep engine is (:class:`Engine`), and the batching every engine shares.

An engine takes the runs still to do and yields a :class:`~iiwa_mj.sweep.rows.BatchResult`
as each batch finishes, in any order. :class:`Batcher` cuts the runs into tasks of
about :data:`TARGET_TASK_S`, so that the per-task overhead stays small, and queues
the runs of a task whose worker died again, one at a time; a run that kills its
worker every time is a ``WorkerDied`` row (:func:`died_rows`). A run is
deterministic and its row carries no timing, so a batch run twice gives the same
rows. The engines are :mod:`iiwa_mj.sweep.local_engine` (a process pool, the
default) and :mod:`iiwa_mj.sweep.ray_engine`; the runner chooses one.
"""

from __future__ import annotations

import collections
import dataclasses
import itertools
from collections.abc import Callable, Iterable, Iterator, Sequence
from typing import Protocol

from iiwa_mj.sweep.rows import BatchResult, error_row, input_row
from iiwa_mj.sweep.spec import Run

TARGET_TASK_S = 1.0
"""Aimed-for wall time of one task [s]: its overhead (pickling, scheduling) small against it."""

FIRST_BATCH = 2
"""Runs in each of the first tasks, before a run's cost is known."""

MAX_BATCH = 512
MAX_RETRIES = 3
"""Times a task whose worker died is run again (split into single runs after the first) before its runs
become rows of error kind ``WorkerDied``."""

ENGINES = ("local", "ray")
"""The engines :func:`~iiwa_mj.sweep.runner.make_engine` makes, by name."""


BatchTask = Callable[[Sequence[Run]], BatchResult]
"""What a worker runs on a batch of runs: :func:`~iiwa_mj.sweep.rows.run_batch`, or a fault test's stand-in."""


class Engine(Protocol):
    """Where a sweep's runs run.

    Attributes:
        name: The engine's name, for the report ('local', 'ray').
        workers: How many runs it runs at once.
    """

    name: str
    workers: int

    def run(self, runs: Iterable[Run]) -> Iterator[BatchResult]:
        """Runs ``runs``, yielding each batch's rows as it finishes, in any order."""
        ...

    def close(self) -> None:
        """Gives back what the engine holds (idempotent)."""
        ...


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
        first = self._next if self._peek() else None
        if first is None:
            return None
        self._next = None
        return Task([first, *itertools.islice(self._runs, self.size - 1)])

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
    message = f"the worker process died on this run {task.tries} times (a crash in the physics or the solver?)"
    return BatchResult([error_row(input_row(run), "WorkerDied", message) for run in task.runs], 0.0)
