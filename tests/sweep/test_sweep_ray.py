"""The Ray engine: the local engine's rows, a private token, a refused stranger, and workers that die."""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import json
import os
import secrets
import signal
import socket
import stat
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

import pytest

from iiwa_mj.errors import InvalidInputError
from iiwa_mj.sweep import ray_engine
from iiwa_mj.sweep.journal import RESULTS_FILE
from iiwa_mj.sweep.local_engine import LocalEngine
from iiwa_mj.sweep.options import SweepOptions, build_spec
from iiwa_mj.sweep.ray_engine import RayEngine
from iiwa_mj.sweep.rows import BatchResult, run_batch
from iiwa_mj.sweep.runner import run_sweep
from iiwa_mj.sweep.spec import Run
from iiwa_mj.sweep.trajectories import TrajectoryOptions

try:
    import ray
    from ray._common.usage import usage_lib
    from ray._private import services
except ImportError:  # the install hint's test runs without it
    ray = None

needs_ray = pytest.mark.skipif(ray is None, reason="Ray is not installed: pip install -e '.[ray]'")

REPO = Path(__file__).resolve().parents[2]
SPEC = build_spec(
    SweepOptions(goals_grid=[-0.6, -0.2, 3, -0.2, 0.2, 2, 0.3, 0.3, 1], params={"r": [0.0, 1.0], "max_time_s": [1.0]})
)
HEAD_START_S = 90.0


def free_port() -> int:
    """A TCP port nothing on this machine listens on now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def private_token(folder: Path) -> Path:
    """A fresh random token in a file only its owner may read."""
    path = folder / "auth_token"
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(secrets.token_hex(32))
    return path


def rows_by_id(out: Path) -> dict[str, dict[str, str]]:
    with (out / RESULTS_FILE).open(newline="") as f:
        return {row["id"]: row for row in csv.DictReader(f)}


@pytest.fixture(scope="module")
def local_results(tmp_path_factory: pytest.TempPathFactory) -> dict[int, bytes]:
    """results.csv of SPEC run by the local engine, by its worker count."""
    results = {}
    for workers in (1, 2):
        out = tmp_path_factory.mktemp(f"local{workers}") / "out"
        run_sweep(SPEC, out, engine=LocalEngine(workers=workers), progress=False)
        results[workers] = (out / RESULTS_FILE).read_bytes()
    return results


@dataclasses.dataclass(frozen=True)
class Head:
    address: str
    token_path: Path
    temp_dir: Path


@pytest.fixture(scope="module")
def ray_head() -> Iterator[Head]:
    """A separate Ray head (``ray start --head --block``) with its own token, stopped however the tests end."""
    folder = Path(tempfile.mkdtemp(prefix="iiwa-mj-head-"))
    token_path = private_token(folder)
    port = free_port()
    env = {k: v for k, v in os.environ.items() if k not in ("RAY_AUTH_TOKEN", "RAY_ADDRESS")}
    env.update(RAY_AUTH_MODE="token", RAY_AUTH_TOKEN_PATH=str(token_path), RAY_USAGE_STATS_ENABLED="0")
    command = [
        str(Path(sys.executable).with_name("ray")),
        "start",
        "--head",
        "--block",
        "--port",
        str(port),
        "--node-ip-address",
        "127.0.0.1",
        "--num-cpus",
        "2",
        "--include-dashboard=false",
        "--disable-usage-stats",
        "--temp-dir",  # its address file here, not in /tmp/ray where a bare ray.init() would find it
        str(folder / "ray"),
    ]
    log = (folder / "head.log").open("wb")
    head = subprocess.Popen(command, env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        deadline = time.monotonic() + HEAD_START_S
        while b"Ray runtime started" not in (folder / "head.log").read_bytes():
            if head.poll() is not None or time.monotonic() > deadline:
                pytest.fail(f"ray start --head did not start:\n{(folder / 'head.log').read_text()}")
            time.sleep(0.2)
        yield Head(f"127.0.0.1:{port}", token_path, folder / "ray")
    finally:
        # SIGTERM: `ray start --block` stops the processes it started; then its whole process group, by its id.
        head.terminate()
        with contextlib.suppress(subprocess.TimeoutExpired):
            head.wait(timeout=30)
        with contextlib.suppress(ProcessLookupError):
            os.killpg(head.pid, signal.SIGKILL)
        head.wait()
        log.close()
        subprocess.run(["rm", "-rf", str(folder)], check=False)


def kill_first_task(marker: Path) -> Callable[[Sequence[Run]], BatchResult]:
    """A task body whose first call SIGKILLs its worker after one run; every later call is the real one."""

    def task(runs: Sequence[Run]) -> BatchResult:
        try:
            os.close(os.open(marker, os.O_WRONLY | os.O_CREAT | os.O_EXCL))
        except FileExistsError:
            return run_batch(runs)
        run_batch(runs[:1])
        os.kill(os.getpid(), signal.SIGKILL)
        raise AssertionError("unreachable")

    return task


def kill_tasks_holding(run_id: str) -> Callable[[Sequence[Run]], BatchResult]:
    """A task body that SIGKILLs its worker whenever its batch holds ``run_id``."""

    def task(runs: Sequence[Run]) -> BatchResult:
        if any(run.id == run_id for run in runs):
            os.kill(os.getpid(), signal.SIGKILL)
        return run_batch(runs)

    return task


@needs_ray
def test_ray_rows_equal_local_engine_rows(tmp_path: Path, local_results: dict[int, bytes]) -> None:
    """A sweep on a local Ray instance writes results.csv byte for byte as the local engine with 1 or 2 workers."""
    with RayEngine(workers=2) as engine:
        report = run_sweep(SPEC, tmp_path / "out", engine=engine, progress=False)
    ray_csv = (tmp_path / "out" / RESULTS_FILE).read_bytes()
    assert (report.engine, report.workers, report.ran) == ("ray", 2, SPEC.count)
    assert ray_csv == local_results[1]
    assert ray_csv == local_results[2]


@needs_ray
def test_ray_rows_of_a_trajectory_sweep_equal_local_engine_rows(tmp_path: Path) -> None:
    """A sweep of named paths at two speeds (their tracking columns, starts found on the path) on Ray writes
    results.csv byte for byte as the local engine."""
    spec = build_spec(
        SweepOptions(
            trajectories=TrajectoryOptions(path=["line"], speed=[0.1, 0.2], size=0.05), params={"max_time_s": [0.2]}
        )
    )
    run_sweep(spec, tmp_path / "local", engine=LocalEngine(workers=1), progress=False)
    with RayEngine(workers=2) as engine:
        report = run_sweep(spec, tmp_path / "ray", engine=engine, progress=False)
    assert report.ran == 2 and report.statuses.get("error", 0) == 0
    table = (tmp_path / "ray" / RESULTS_FILE).read_bytes()
    assert table == (tmp_path / "local" / RESULTS_FILE).read_bytes() and b"tracking_rms_m" in table


@needs_ray
def test_local_instance_token_is_private_and_removed(tmp_path: Path) -> None:
    """A local instance's token is 0600 in a 0700 folder outside the repo and the output, never written out, and
    gone after close(); no dashboard, no usage statistics, and the environment is put back."""
    out = tmp_path / "out"
    before = {k: os.environ.get(k) for k in ("RAY_AUTH_MODE", "RAY_AUTH_TOKEN_PATH", "RAY_USAGE_STATS_ENABLED")}
    engine = RayEngine(workers=1)
    try:
        token_path = Path(os.environ["RAY_AUTH_TOKEN_PATH"])
        token = token_path.read_text()
        node = ray._private.worker.global_worker.node
        session_dir = Path(node.get_session_dir_path())
        assert len(token) == 64
        assert stat.S_IMODE(token_path.stat().st_mode) == 0o600
        assert stat.S_IMODE(token_path.parent.stat().st_mode) == 0o700
        assert REPO not in token_path.parents and tmp_path not in token_path.parents
        assert os.environ["RAY_AUTH_MODE"] == "token"
        assert os.environ["RAY_USAGE_STATS_ENABLED"] == "0"
        assert not usage_lib.usage_stats_enabled()
        assert not node.webui_url
        assert not services.get_webui_url_from_internal_kv()
        run_sweep(SPEC, out, engine=engine, progress=False)
    finally:
        engine.close()
    engine.close()  # idempotent
    assert not token_path.exists() and not token_path.parent.exists()
    assert not ray.is_initialized()
    assert {k: os.environ.get(k) for k in before} == before
    written = [p for folder in (out, session_dir) for p in folder.rglob("*") if p.is_file()]
    assert any(p.name == RESULTS_FILE for p in written)
    assert [p for p in written if token.encode() in p.read_bytes()] == []


@needs_ray
def test_killed_worker_task_is_retried_by_ray(tmp_path: Path, local_results: dict[int, bytes]) -> None:
    """A task whose worker is SIGKILLed mid-batch is run again by Ray: every id once, the local engine's rows."""
    marker = tmp_path / "killed"
    with RayEngine(workers=2, task=kill_first_task(marker)) as engine:
        run_sweep(SPEC, tmp_path / "out", engine=engine, progress=False)
    with (tmp_path / "out" / RESULTS_FILE).open(newline="") as f:
        ids = [row["id"] for row in csv.DictReader(f)]
    assert marker.exists()  # a worker was killed
    assert engine.failed_tasks == 0  # and Ray's retry, not the engine's, ran its batch again
    assert sorted(ids) == sorted(run.id for run in SPEC.runs())
    assert (tmp_path / "out" / RESULTS_FILE).read_bytes() == local_results[2]


@needs_ray
def test_run_that_always_kills_its_worker_is_one_worker_died_row(
    tmp_path: Path, local_results: dict[int, bytes]
) -> None:
    """A run that kills every worker it is given ends as a WorkerDied row; its batch-mates' rows are the local ones."""
    poison = next(SPEC.runs()).id
    with RayEngine(workers=2, task=kill_tasks_holding(poison)) as engine:
        run_sweep(SPEC, tmp_path / "out", engine=engine, progress=False)
    rows = rows_by_id(tmp_path / "out")
    local_out = tmp_path / "local"
    local_out.mkdir()
    (local_out / RESULTS_FILE).write_bytes(local_results[2])
    expected = rows_by_id(local_out)
    assert engine.failed_tasks == 2  # its first batch of two, then the run alone
    assert rows[poison]["error_kind"] == "WorkerDied"
    assert "died on this run 4 times" in rows[poison]["error"]
    assert rows[poison]["status"] == ""
    assert {k: v for k, v in rows.items() if k != poison} == {k: v for k, v in expected.items() if k != poison}


@needs_ray
def test_joined_cluster_rows_equal_local_engine_rows(
    tmp_path: Path, ray_head: Head, local_results: dict[int, bytes], monkeypatch: pytest.MonkeyPatch
) -> None:
    """A cluster started by `ray start --head`, joined with its token, writes the local engine's results.csv."""
    monkeypatch.delenv("RAY_AUTH_TOKEN", raising=False)
    monkeypatch.setenv("RAY_AUTH_TOKEN_PATH", str(ray_head.token_path))
    with RayEngine(address=ray_head.address) as engine:
        assert engine.workers == 2  # the head's --num-cpus
        run_sweep(SPEC, tmp_path / "out", engine=engine, progress=False)
    assert not ray.is_initialized()
    assert (tmp_path / "out" / RESULTS_FILE).read_bytes() == local_results[2]


@needs_ray
def test_join_without_token_is_refused(tmp_path: Path, ray_head: Head, monkeypatch: pytest.MonkeyPatch) -> None:
    """A driver with no token is refused by the cluster: an InvalidInputError on 'address' naming the token."""
    monkeypatch.delenv("RAY_AUTH_TOKEN", raising=False)
    monkeypatch.delenv("RAY_AUTH_TOKEN_PATH", raising=False)
    monkeypatch.setenv("HOME", str(tmp_path))  # no ~/.ray/auth_token either
    with pytest.raises(InvalidInputError) as caught:
        RayEngine(address=ray_head.address)
    assert caught.value.field == "address"
    assert caught.value.detail.startswith(f"{ray_head.address}: Token authentication is enabled")
    assert "RAY_AUTH_TOKEN_PATH" in caught.value.detail
    assert not ray.is_initialized()


@needs_ray
def test_join_with_wrong_token_is_refused_and_leaves_nothing(ray_head: Head, monkeypatch: pytest.MonkeyPatch) -> None:
    """A wrong token is refused (InvalidInputError on 'address'); the right one joins after it in the same process."""
    monkeypatch.delenv("RAY_AUTH_TOKEN_PATH", raising=False)
    monkeypatch.setenv("RAY_AUTH_TOKEN", secrets.token_hex(32))
    with pytest.raises(InvalidInputError) as caught:
        RayEngine(address=ray_head.address)
    assert caught.value.field == "address"
    assert "Authentication token is missing or incorrect" in caught.value.detail
    assert not ray.is_initialized()
    monkeypatch.delenv("RAY_AUTH_TOKEN")
    monkeypatch.setenv("RAY_AUTH_TOKEN_PATH", str(ray_head.token_path))
    with RayEngine(address=ray_head.address) as engine:
        assert ray.is_initialized() and engine.workers == 2


@needs_ray
def test_cluster_with_another_iiwa_mj_is_refused(ray_head: Head, monkeypatch: pytest.MonkeyPatch) -> None:
    """A cluster whose workers run another iiwa-mj version (rows would differ) is refused on 'address'."""

    monkeypatch.delenv("RAY_AUTH_TOKEN", raising=False)
    monkeypatch.setenv("RAY_AUTH_TOKEN_PATH", str(ray_head.token_path))
    installed = ray_engine.__version__
    monkeypatch.setattr(ray_engine, "__version__", "0.0.0-driver")  # in this process only, not in the workers
    with pytest.raises(InvalidInputError) as caught:
        RayEngine(address=ray_head.address)
    assert caught.value.field == "address"
    assert f"its workers run iiwa-mj {installed}, this driver 0.0.0-driver" in caught.value.detail
    assert not ray.is_initialized()


@needs_ray
def test_second_engine_is_refused_while_one_is_open(ray_head: Head, monkeypatch: pytest.MonkeyPatch) -> None:
    """A second RayEngine while one is open is an InvalidInputError on 'engine' that leaves the first connected."""
    monkeypatch.delenv("RAY_AUTH_TOKEN", raising=False)
    monkeypatch.setenv("RAY_AUTH_TOKEN_PATH", str(ray_head.token_path))
    with RayEngine(address=ray_head.address) as engine:
        with pytest.raises(InvalidInputError, match="already initialized") as caught:
            RayEngine(workers=1)
        assert caught.value.field == "engine"
        assert ray.is_initialized()
        assert os.environ["RAY_AUTH_TOKEN_PATH"] == str(ray_head.token_path)
        assert sum(len(result.rows) for result in engine.run(list(SPEC.runs())[:2])) == 2
    assert not ray.is_initialized()


@pytest.mark.parametrize("address", ["127.0.0.1", "127.0.0.1:0", "ray://127.0.0.1:10001", "auto", ":6379"])
def test_malformed_address_is_refused(address: str) -> None:
    """An address that is not HOST:PORT is an InvalidInputError on 'address' saying what is accepted."""
    with pytest.raises(InvalidInputError, match="accepted: the HOST:PORT of a running Ray cluster") as caught:
        RayEngine(address=address)
    assert caught.value.field == "address"


@needs_ray
def test_unreachable_address_is_refused() -> None:
    """A port nothing listens on is refused at once (not after Ray's minutes of retries), naming the address."""
    address = f"127.0.0.1:{free_port()}"
    with pytest.raises(InvalidInputError) as caught:
        RayEngine(address=address)
    assert caught.value.field == "address"
    assert caught.value.detail.startswith(f"{address}: cannot connect (Connection refused)")
    assert not ray.is_initialized()


@needs_ray
def test_old_ray_is_refused(monkeypatch: pytest.MonkeyPatch) -> None:
    """A Ray older than 2.61 (no token authentication by default) is an InvalidInputError on 'engine'."""
    monkeypatch.setattr(ray, "__version__", "2.60.0")
    with pytest.raises(InvalidInputError, match=r"Ray 2\.60\.0 is installed; accepted: ray>=2\.61,<3") as caught:
        RayEngine()
    assert caught.value.field == "engine"
    assert not ray.is_initialized()


def test_missing_ray_names_the_install_command() -> None:
    """Without Ray the module still imports, and RayEngine() names the command that installs Ray."""
    script = (
        "import json, sys\n"
        "sys.modules['ray'] = None\n"
        "from iiwa_mj.errors import InvalidInputError\n"
        "from iiwa_mj.sweep.ray_engine import RayEngine\n"
        "try:\n"
        "    RayEngine(workers=1)\n"
        "except InvalidInputError as err:\n"
        "    print(json.dumps([err.field, err.detail]))\n"
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120, check=True)
    assert json.loads(done.stdout) == [
        "engine",
        "Ray is not installed; accepted: pip install -e '.[ray]' (ray>=2.61,<3, Python 3.11 to 3.14)",
    ]
