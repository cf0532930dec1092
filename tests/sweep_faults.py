"""Task bodies for the local pool's fault tests: importable by its worker processes (forkserver)."""

from __future__ import annotations

import os
import signal
from collections.abc import Sequence

from iiwa_mj.sweep.rows import BatchResult, run_batch
from iiwa_mj.sweep.spec import Run


def kill_on(run_id: str, runs: Sequence[Run]) -> BatchResult:
    """The worker's task, except that a batch holding ``run_id`` SIGKILLs its worker (every time)."""
    if any(run.id == run_id for run in runs):
        os.kill(os.getpid(), signal.SIGKILL)
    return run_batch(runs)
