"""Task bodies for the local pool's fault tests: importable by its worker processes (forkserver)."""

from __future__ import annotations

import os
import signal
from collections.abc import Sequence

from iiwa_mj.sweep.core import BatchResult, Run
from iiwa_mj.sweep.engines import timed_batch


def kill_on(run_id: str, runs: Sequence[Run]) -> tuple[BatchResult, float]:
    """The worker's task, except that a batch holding ``run_id`` SIGKILLs its worker (every time)."""
    if any(run.id == run_id for run in runs):
        os.kill(os.getpid(), signal.SIGKILL)
    return timed_batch(runs)
