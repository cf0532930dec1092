"""Running a sweep: :func:`run_sweep` runs what its journal lacks on an engine and writes the tables;
:func:`make_engine` chooses the engine by name; :class:`SweepReport` says how it went.

Every run shared value is checked before any work (:func:`check_runs`); the
runs still to do are cut into tasks lazily, so a sweep of millions of runs is
never held whole, and each batch's rows go to the journal as it arrives. See
docs/sweeps.md.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from iiwa_mj.arm.loader import arm_limits
from iiwa_mj.errors import InvalidInputError
from iiwa_mj.sim.config import RunConfig
from iiwa_mj.sim.trajectory import TrajectorySpec
from iiwa_mj.sweep.engine import ENGINES, Engine
from iiwa_mj.sweep.journal import Journal
from iiwa_mj.sweep.local_engine import LocalEngine
from iiwa_mj.sweep.spec import SweepSpec, normalized, orientation_inputs

if TYPE_CHECKING:
    from tqdm import tqdm


@dataclasses.dataclass(frozen=True)
class SweepReport:
    """How a sweep went.

    Attributes:
        runs: Runs in the sweep.
        skipped: Runs already in the journal (not run again).
        ran: Runs run now.
        statuses: Rows by status (and ``error`` for rows of runs that raised), over the whole journal.
        wall_s: Wall time of this call [s].
        cpu_s: CPU time of the runs run now, in the workers [s].
        startup_s: Time from the start to the engine's first result [s].
        engine: The engine's name.
        workers: Its worker count.
        files: The tables written.
    """

    runs: int
    skipped: int
    ran: int
    statuses: dict[str, int]
    wall_s: float
    cpu_s: float
    startup_s: float
    engine: str
    workers: int
    files: tuple[Path, ...]

    @property
    def runs_per_s(self) -> float:
        """Runs run now per second of wall time."""
        return self.ran / self.wall_s if self.wall_s > 0 else 0.0

    @property
    def cpu_s_per_run(self) -> float:
        """CPU seconds per run run now."""
        return self.cpu_s / self.ran if self.ran else 0.0

    def lines(self) -> list[str]:
        """The report as text lines."""
        statuses = ", ".join(f"{k} {v}" for k, v in self.statuses.items())
        return [
            f"runs            {self.runs} ({self.ran} run now, {self.skipped} already in the journal)",
            f"statuses        {statuses}",
            f"engine          {self.engine}, {self.workers} workers",
            f"wall time       {self.wall_s:.1f} s ({self.runs_per_s:.1f} runs/s; first result after "
            f"{self.startup_s:.1f} s)",
            f"cpu per run     {self.cpu_s_per_run:.3f} s",
            *(f"wrote           {p}" for p in self.files),
        ]


def check_runs(spec: SweepSpec) -> None:
    """Checks what every run shares before any work: each arm loads, each trajectory and each swept value alone
    is accepted (with the first goal orientation, if the goals have one).

    A combination that is refused (a start outside a swept limit, say) is a row
    with its error, not a refusal of the sweep; a value no run could take is.

    Raises:
        InvalidInputError: Naming the field (its flag: the CLI maps it).
    """
    for arm in spec.arms:
        limits = arm_limits(arm)
        for start in spec.starts:
            if start is not None and len(start) != len(limits.joint_names):
                raise InvalidInputError(
                    "q0", f"expected {len(limits.joint_names)} numbers for arm {arm.name!r}, got {len(start)}"
                )
    orientation = orientation_inputs(spec.orientations[0]) if spec.orientations else {}
    for trajectory in spec.trajectories:
        _check_trajectory(spec, trajectory, orientation)
    goal = spec.first_goal()
    if orientation:
        RunConfig(goal=goal, arm=spec.arms[0], **orientation)  # type: ignore[arg-type]
    for field, values in spec.params:
        for value in values:
            swept: dict[str, Any] = {field: normalized(field, value), **orientation}
            RunConfig(goal=goal, arm=spec.arms[0], **swept)


def _check_trajectory(spec: SweepSpec, trajectory: TrajectorySpec, orientation: dict[str, list[float]]) -> None:
    """Refuses a trajectory that no arm of the sweep takes (too long, or a point far beyond every arm's reach).

    Raises:
        InvalidInputError: The first arm's refusal: 'waypoints' with the file's name, or 'path' with
            the path's name and speed.
    """
    refusals = []
    for arm in spec.arms:
        try:
            RunConfig(trajectory=trajectory, arm=arm, track_from_s=spec.track_from_s, **orientation)  # type: ignore[arg-type]
        except InvalidInputError as err:
            refusals.append(err)
        else:
            return
    refusal = refusals[0]
    if trajectory.file is not None and trajectory.file not in refusal.detail:
        raise InvalidInputError("waypoints", f"{trajectory.file}: {refusal}") from refusal
    if trajectory.file is None and refusal.field in ("goal", "trajectory"):  # too long, or too far
        detail = f"the {trajectory.kind} at {trajectory.speed:g} m/s: {refusal.detail}"
        raise InvalidInputError("path", detail) from refusal
    raise refusal


def run_sweep(
    spec: SweepSpec,
    out_dir: Path,
    *,
    engine: Engine | None = None,
    progress: bool = False,
) -> SweepReport:
    """Runs every run of ``spec`` not yet in ``out_dir``'s journal, then writes the results table.

    Args:
        spec: The sweep.
        out_dir: Its folder (``journal.jsonl``, ``sweep.json``, ``results.csv``).
        engine: Where the runs run (:func:`make_engine`); a local pool of every core if None.
        progress: Show progress on stderr (tqdm); the CLI turns it on.

    Returns:
        How it went.

    Raises:
        InvalidInputError: If the folder holds another sweep, or a swept value is refused.
        KeyboardInterrupt: On SIGINT, after the rows already finished are in the journal.
    """
    started = time.perf_counter()
    check_runs(spec)
    journal = Journal(out_dir, spec)
    done = journal.done_ids()
    # Lazily: a sweep of millions of runs is cut into tasks as it goes, never held whole.
    pending = (run for run in spec.runs() if run.id not in done)
    to_do = spec.count - len(done)
    engine = engine if engine is not None else LocalEngine()
    journal.open()
    ran = 0
    cpu_s = 0.0
    first_result = 0.0
    bar = _progress_bar(to_do, len(done), progress)
    try:
        if to_do:
            for result in engine.run(pending):
                if not first_result:
                    first_result = time.perf_counter() - started
                journal.write(result.rows)
                ran += len(result.rows)
                cpu_s += result.cpu_s
                if bar is not None:
                    failed = sum(1 for row in result.rows if row.get("error_kind"))
                    bar.update(len(result.rows))
                    if failed:
                        bar.set_postfix_str(f"{failed} raised", refresh=False)
    finally:
        journal.close()
        if bar is not None:
            bar.close()
    files, statuses = journal.finish()
    return SweepReport(
        runs=spec.count,
        skipped=len(done),
        ran=ran,
        statuses=statuses,
        wall_s=time.perf_counter() - started,
        cpu_s=cpu_s,
        startup_s=first_result,
        engine=engine.name,
        workers=engine.workers,
        files=tuple(files),
    )


def _progress_bar(total: int, done: int, enabled: bool) -> tqdm | None:
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, initial=0, unit="run", desc=f"sweep ({done} done before)" if done else "sweep", file=None)


def make_engine(
    engine: str = "local",
    *,
    workers: int | None = None,
    batch_size: int | None = None,
    address: str | None = None,
) -> Engine:
    """The engine a name asks for (:data:`ENGINES`).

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
    raise InvalidInputError("engine", f"{engine!r}; accepted: {' or '.join(map(repr, ENGINES))}")
