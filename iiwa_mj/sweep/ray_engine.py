"""The Ray engine: a sweep's runs on a new token-authenticated local Ray instance, or on a running cluster
joined by its address.

As Ray's own examples do it: a plain ``@ray.remote`` task over a batch of runs
(:func:`~iiwa_mj.sweep.rows.run_batch`, so each worker process loads a model
once), batches cut by :class:`~iiwa_mj.sweep.engine.Batcher`, a bounded window
of tasks in flight (:func:`ray.wait`), results yielded as they arrive, and Ray
running a task again when its worker dies. Secure by default, since a Ray
instance binds its ports on every interface: a local instance is started with
``address="local"`` (never a bare ``ray.init()``, which joins whatever cluster
an address file names) with token authentication and a fresh token in a
private file, no dashboard and no usage statistics; a joined cluster's token
comes from ``RAY_AUTH_TOKEN`` or ``RAY_AUTH_TOKEN_PATH``. Ray is imported when
an engine is made, so this module imports without it. See docs/sweeps.md.
"""

from __future__ import annotations

import contextlib
import logging
import os
import re
import secrets
import shutil
import socket
import tempfile
import time
import weakref
from collections.abc import Iterable, Iterator
from pathlib import Path
from types import ModuleType, TracebackType

from iiwa_mj._version import __version__
from iiwa_mj.errors import IiwaMjError, InvalidInputError
from iiwa_mj.sweep.engine import MAX_BATCH, MAX_RETRIES, Batcher, BatchTask, Task, died_rows
from iiwa_mj.sweep.rows import BatchResult, run_batch
from iiwa_mj.sweep.spec import Run
from iiwa_mj.validation import whole_number

logger = logging.getLogger(__name__)

RAY_REQUIREMENT = "ray>=2.61,<3"
"""The Ray this engine accepts: 2.61 is the first with token authentication on by default."""

MIN_RAY = (2, 61)
INSTALL_HINT = f"pip install -e '.[ray]' ({RAY_REQUIREMENT}, Python 3.11 to 3.14)"

CONNECT_TIMEOUT_S = 5.0
"""How long a cluster's address may take to accept a TCP connection before it is refused [s]; Ray itself
would try for minutes."""

VERSION_TIMEOUT_S = 120.0
"""How long a joined cluster may take to run the task that reports its iiwa-mj version [s]."""

ACCEPTED_ADDRESS = "the HOST:PORT of a running Ray cluster whose token is in RAY_AUTH_TOKEN or RAY_AUTH_TOKEN_PATH"

TOKEN_FILE = "auth_token"


def worker_version() -> str:
    """The iiwa-mj version a worker runs (a joined cluster's must be this driver's: rows depend on it)."""
    return __version__


def import_ray() -> ModuleType:
    """Ray, if an accepted version is installed.

    Raises:
        InvalidInputError: Naming 'engine' when Ray is missing or older than 2.61 (or 3 or newer).
    """
    try:
        import ray
    except ImportError as err:
        raise InvalidInputError("engine", f"Ray is not installed; accepted: {INSTALL_HINT}") from err
    version = tuple(int(part) for part in re.findall(r"\d+", ray.__version__)[:2])
    if not MIN_RAY <= version < (3,):
        raise InvalidInputError(
            "engine",
            f"Ray {ray.__version__} is installed; accepted: {RAY_REQUIREMENT} (token authentication on by "
            f"default): {INSTALL_HINT}",
        )
    return ray


def parse_address(address: str) -> tuple[str, int]:
    """``HOST:PORT`` (``[V6]:PORT`` too) as its host and port.

    Raises:
        InvalidInputError: Naming 'address' when it is not a host and a port in 1..65535.
    """
    host, _, port = str(address).strip().rpartition(":")
    host = host.removeprefix("[").removesuffix("]")
    if not host or "/" in host or not port.isdigit() or not 1 <= int(port) <= 65535:
        raise InvalidInputError("address", f"{address!r}; accepted: {ACCEPTED_ADDRESS}")
    return host, int(port)


def one_line(err: BaseException) -> str:
    """The first line of an error's message (Ray's may hold a traceback)."""
    text = str(err).strip() or type(err).__name__
    return text.splitlines()[0].rstrip(".")


class _Environ:
    """Sets variables of ``os.environ`` and puts back what was there before."""

    def __init__(self) -> None:
        self._before: dict[str, str | None] = {}

    def set(self, name: str, value: str | None) -> None:
        """Sets ``name`` (or removes it where ``value`` is None), remembering its first value."""
        self._before.setdefault(name, os.environ.get(name))
        if value is None:
            os.environ.pop(name, None)
        else:
            os.environ[name] = value

    def restore(self) -> None:
        """Puts back every variable set (idempotent)."""
        for name, value in self._before.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value
        self._before.clear()


def _reload_auth_settings() -> None:
    # The driver's Ray reads RAY_AUTH_MODE when it is imported and caches the token it first loads: this
    # process may have joined another cluster (another token) before. Re-read both, as Ray's own
    # authentication_test_utils.reset_auth_token_state does.
    try:
        from ray._raylet import AuthenticationTokenLoader, Config
    except ImportError:  # pragma: no cover - both are there in every accepted Ray
        return
    Config.initialize("")
    AuthenticationTokenLoader.instance().reset_cache()


def _make_token_dir() -> Path:
    """A private folder (0700) holding a fresh random token in a private file (0600); returns the folder."""
    token_dir = Path(tempfile.mkdtemp(prefix="iiwa-mj-ray-"))  # mode 0700
    fd = os.open(token_dir / TOKEN_FILE, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(secrets.token_hex(32))
    return token_dir


def _remove_token_dir(token_dir: Path) -> None:
    with contextlib.suppress(FileNotFoundError):
        (token_dir / TOKEN_FILE).unlink()
    shutil.rmtree(token_dir, ignore_errors=True)


class RayEngine:
    """Ray workers: a new local instance of this machine, or a running cluster.

    Without ``address`` a new local Ray instance is started for this engine
    (token authentication with a fresh token, no dashboard, no usage
    statistics) and stopped by :meth:`close`, which also deletes the token.
    With ``address`` the cluster there is joined with the token in
    ``RAY_AUTH_TOKEN`` or ``RAY_AUTH_TOKEN_PATH``; its nodes must have this
    version of iiwa-mj installed. One engine at a time in a process (Ray's
    connection is global).

    Args:
        address: ``HOST:PORT`` of a running cluster (its GCS); a new local instance if None.
        workers: CPUs the sweep may use: the local instance's CPU count, or on a joined cluster the most
            tasks run at once; all the instance's or cluster's CPUs if None.
        batch_size: Runs per task; adapted to about :data:`~iiwa_mj.sweep.engine.TARGET_TASK_S` if None.
        task: For fault tests: the body of a Ray task over a batch; :func:`~iiwa_mj.sweep.rows.run_batch`
            if None.

    Raises:
        InvalidInputError: Naming 'engine' (Ray missing, too old, or already initialized in this process),
            'address' (malformed, unreachable, its token refused or missing, or another iiwa-mj version on
            its workers), 'workers' or 'batch_size'.
    """

    name = "ray"

    def __init__(
        self,
        address: str | None = None,
        workers: int | None = None,
        batch_size: int | None = None,
        task: BatchTask | None = None,
    ) -> None:
        self.workers = 0
        self.address = address
        self.batch_size = (
            None if batch_size is None else whole_number(batch_size, "batch_size", minimum=1, maximum=MAX_BATCH)
        )
        asked = None if workers is None else whole_number(workers, "workers", minimum=1, maximum=4096)
        target = None if address is None else parse_address(address)
        self._ray: ModuleType | None = None
        """Ray, while this engine is open."""
        self._owns_connection = False
        self._environ = _Environ()
        self.failed_tasks = 0
        """Tasks whose worker died on every try Ray made (their runs queued again alone, or WorkerDied rows)."""
        self._token_dir: Path | None = None
        self._remove_token: weakref.finalize | None = None
        ray = import_ray()
        if ray.is_initialized():
            raise InvalidInputError(
                "engine",
                "Ray is already initialized in this process (another RayEngine not closed?); "
                "accepted: one RayEngine at a time, close() the other first",
            )
        try:
            if address is None or target is None:
                self._start_local(ray, asked)
            else:
                self._join(ray, address, target)
            self._ray = ray
            cpus = int(ray.cluster_resources().get("CPU", 0))
            if cpus < 1:
                raise InvalidInputError("address", f"{address}: the cluster has no CPUs; accepted: {ACCEPTED_ADDRESS}")
            self.workers = asked if asked is not None else cpus
            remote = ray.remote(num_cpus=1, max_retries=MAX_RETRIES, retry_exceptions=False)
            self._task = remote(run_batch if task is None else task)
            if target is not None:
                self._check_worker_version(ray)
        except BaseException:
            self.close()
            raise
        # A joined cluster may hold more CPUs than the sweep may use: as many tasks in flight as it may.
        self._window = 2 * self.workers if address is None or asked is None else self.workers

    def _start_local(self, ray: ModuleType, num_cpus: int | None) -> None:
        self._token_dir = _make_token_dir()
        self._remove_token = weakref.finalize(self, _remove_token_dir, self._token_dir)
        env = self._environ
        env.set("RAY_AUTH_MODE", "token")
        env.set("RAY_AUTH_TOKEN", None)  # it would win over the file
        env.set("RAY_AUTH_TOKEN_PATH", str(self._token_dir / TOKEN_FILE))
        env.set("RAY_USAGE_STATS_ENABLED", "0")
        _reload_auth_settings()
        started = time.perf_counter()
        self._owns_connection = True
        ray.init(
            address="local",
            num_cpus=num_cpus,
            include_dashboard=False,
            log_to_driver=False,
            configure_logging=False,
        )
        logger.info(
            "started a local Ray instance (%s CPUs, token authentication, no dashboard) in %.1f s",
            num_cpus if num_cpus is not None else "all",
            time.perf_counter() - started,
        )

    def _join(self, ray: ModuleType, address: str, target: tuple[str, int]) -> None:
        env = self._environ
        if "RAY_AUTH_MODE" not in os.environ:
            env.set("RAY_AUTH_MODE", "token")
        elif os.environ["RAY_AUTH_MODE"] != "token":
            logger.warning(
                "RAY_AUTH_MODE=%s: joining %s without token authentication", os.environ["RAY_AUTH_MODE"], address
            )
        env.set("RAY_USAGE_STATS_ENABLED", "0")
        if "RAY_gcs_server_port_wait_time_s" not in os.environ:
            # One attempt at the GCS, not Ray's 20 (each up to 40 s): the port has answered already.
            env.set("RAY_gcs_server_port_wait_time_s", "1")
        try:
            socket.create_connection(target, timeout=CONNECT_TIMEOUT_S).close()
        except OSError as err:
            reason = err.strerror or one_line(err)
            raise InvalidInputError(
                "address", f"{address}: cannot connect ({reason}); accepted: {ACCEPTED_ADDRESS}"
            ) from err
        _reload_auth_settings()
        started = time.perf_counter()
        self._owns_connection = True
        try:
            ray.init(address=address, log_to_driver=False, configure_logging=False)
        except (ConnectionError, RuntimeError, ValueError) as err:  # AuthenticationError is a ConnectionError
            raise InvalidInputError("address", f"{address}: {one_line(err)}; accepted: {ACCEPTED_ADDRESS}") from err
        logger.info("joined the Ray cluster at %s in %.1f s", address, time.perf_counter() - started)

    def _check_worker_version(self, ray: ModuleType) -> None:
        mine = worker_version()
        probe = ray.remote(num_cpus=0, max_retries=MAX_RETRIES)(worker_version)
        try:
            theirs = ray.get(probe.remote(), timeout=VERSION_TIMEOUT_S)
        except ray.exceptions.RayError as err:
            raise InvalidInputError(
                "address",
                f"{self.address}: its workers cannot run iiwa-mj ({one_line(err)}); "
                f"accepted: a cluster whose nodes have iiwa-mj {mine} installed",
            ) from err
        if theirs != mine:
            raise InvalidInputError(
                "address",
                f"{self.address}: its workers run iiwa-mj {theirs}, this driver {mine}; "
                f"accepted: a cluster whose nodes have iiwa-mj {mine} installed",
            )

    def run(self, runs: Iterable[Run]) -> Iterator[BatchResult]:
        """Runs ``runs``, yielding each task's rows as it finishes, in any order (module docstring).

        Raises:
            IiwaMjError: When the engine is closed, or a task fails other than by its worker dying (Ray's
                message, one line; the rows yielded before are the journal's).
        """
        ray = self._ray
        if ray is None:
            raise IiwaMjError("this RayEngine is closed: make a new one")
        died = (
            ray.exceptions.WorkerCrashedError,
            ray.exceptions.OutOfMemoryError,  # Ray's memory monitor killed the worker
            ray.exceptions.NodeDiedError,
        )
        batcher = Batcher(runs, self.batch_size)
        in_flight: dict[object, Task] = {}
        try:
            while batcher or in_flight:
                while batcher and len(in_flight) < self._window:
                    task = batcher.next()
                    assert task is not None
                    in_flight[self._task.remote(task.runs)] = task
                finished, _ = ray.wait(list(in_flight), num_returns=1)
                for ref in finished:
                    task = in_flight.pop(ref)
                    try:
                        result = ray.get(ref)
                    except died as err:
                        self.failed_tasks += 1
                        tries = MAX_RETRIES + 1
                        if len(task.runs) > 1:
                            logger.warning(
                                "a sweep task of %d runs lost its worker %d times (%s); its runs queued again alone",
                                len(task.runs),
                                tries,
                                type(err).__name__,
                            )
                            batcher.retry(task)
                        else:
                            logger.warning("run %s lost its worker %d times: a WorkerDied row", task.runs[0].id, tries)
                            yield died_rows(Task(task.runs, tries))
                        continue
                    except ray.exceptions.RayError as err:
                        raise IiwaMjError(f"a Ray task of the sweep failed: {one_line(err)}") from err
                    batcher.observe(len(task.runs), result.wall_s)
                    yield result
        finally:
            for ref in in_flight:  # a sweep stopped early (an error, SIGINT) leaves no work behind
                with contextlib.suppress(Exception):
                    ray.cancel(ref)

    def close(self) -> None:
        """Disconnects from Ray, stops the local instance this engine started and deletes its token (idempotent)."""
        self._ray = None
        try:
            if self._owns_connection:  # a start that failed half-way too
                self._owns_connection = False
                import ray

                ray.shutdown()
        finally:
            self._environ.restore()
            if self._remove_token is not None:
                self._remove_token()

    def __enter__(self) -> RayEngine:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()
