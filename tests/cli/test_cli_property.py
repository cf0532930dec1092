"""No input ends in a traceback: every numeric flag, drawn across the whole float range, gets a clean answer.

For each numeric flag of ``run`` (and of ``scenarios``, ``bench`` and ``render``
where they have their own), hypothesis draws its values from everywhere:
zero, tiny, subnormal, negative, huge, NaN and the infinities, and whole
numbers of any size for the integer flags. Every command must end in one of:

- exit 0 with a valid summary (``--json``: a status among ``RUN_STATUSES``);
- exit 2 with one line on stderr naming the flag;
- exit 1 with one line saying the physics faulted;

and never raise out of ``main`` (a traceback), nor warn (a line on a user's
stderr). The other flags keep short runs (0.05 s of control) so that the
drawn one decides. Set ``IIWA_MJ_CLI_STATS=FILE`` to have the counts of drawn
inputs per flag and the exit codes seen written to FILE (JSON), and
``IIWA_MJ_CLI_EXAMPLES=N`` for N random examples per flag instead of CI's
fixed 40.
"""

from __future__ import annotations

import atexit
import collections
import contextlib
import io
import json
import os
import warnings
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from iiwa_mj.cli.main import main
from iiwa_mj.sim.record import RUN_STATUSES, save_run
from iiwa_mj.sim.scenarios import SCENARIOS
from iiwa_mj.sim.simulate import simulate

MODELS = Path(__file__).resolve().parents[1] / "models"

WILD_FLOATS = st.floats(allow_nan=True, allow_infinity=True, allow_subnormal=True)
"""Any double: hypothesis favours 0, -0, the smallest subnormal, the largest finite, NaN and the infinities."""

WILD_INTS = st.one_of(st.integers(min_value=-(10**30), max_value=10**30), st.integers(-3, 3))


def _text(value: float | int) -> str:
    return repr(value) if isinstance(value, float) else str(value)


def numbers(default: list[str], integer: bool = False) -> st.SearchStrategy[list[str]]:
    """A flag's values: each entry its default or a wild number (floats for an int flag too: argparse refuses them)."""
    wild = st.one_of(WILD_INTS, WILD_FLOATS) if integer else WILD_FLOATS
    entry = st.one_of(wild.map(_text), st.just("DEFAULT"))
    return st.lists(entry, min_size=len(default), max_size=len(default)).map(
        lambda drawn: [d if v == "DEFAULT" else v for v, d in zip(drawn, default, strict=True)]
    )


RUN = ["run", "--goal", "-0.5", "0", "0.1", "--max-time", "0.05", "--json"]
RUN_FLAGS: dict[str, tuple[list[str], bool]] = {
    "--goal": (["-0.5", "0", "0.1"], False),
    "--r": (["0"], False),
    "--tip": (["0", "0", "0.1"], False),
    "--q0": (["0", "0", "0", "1.5707963267948966", "0", "-1.5707963267948966", "0"], False),
    "--q-lower": (["-2.9", "-2", "-2.9", "-2", "-2.9", "-2", "-3"], False),
    "--q-upper": (["2.9", "2", "2.9", "2", "2.9", "2", "3"], False),
    "--noise": (["0"], False),
    "--push": (["10", "0", "0", "0", "0.01"], False),
    "--seed": (["0"], True),
    "--rate": (["500"], True),
    "--max-time": (["0.05"], False),
    "--tolerance": (["1e-4"], False),
    "--gain": (["2.5"], False),
    "--max-tip-speed": (["0.5"], False),
    "--damping": (["1e-4"], False),
    "--fixture-radius": (["0.003"], False),
    "--fixture-grid": (["8", "8"], True),
}
"""Every numeric flag of ``run``: its default values (one per number it takes) and whether it is whole."""

MODEL_RUN = [
    "run",
    "--goal",
    "0.3",
    "0.2",
    "0.5",
    "--max-time",
    "0.05",
    "--json",
    "--model",
    str(MODELS / "two_link.xml"),
]
MODEL_FLAGS = {"--qdot-max": (["1", "1"], False)}
"""``run --model``'s own numeric flag (the two-link test arm's)."""

SCENARIO_FLAGS = ("--rate", "--max-time", "--tolerance", "--gain", "--max-tip-speed", "--damping", "--fixture-grid")
BENCH = ["bench", "--no-tracking", "--ticks", "20", "--warmup", "2"]
BENCH_FLAGS: dict[str, tuple[list[str], bool]] = {
    "--ticks": (["20"], True),
    "--warmup": (["2"], True),
    "--r": (["0"], False),
    "--rate": (["500"], True),
}
RENDER_FLAGS: dict[str, tuple[list[str], bool]] = {
    "--width": (["64"], True),
    "--height": (["48"], True),
    "--fps": (["5"], False),
    "--speedup": (["1"], False),
}

CONFLICTS: dict[str, tuple[str, ...]] = {
    "--q-lower": ("--q0", "--q-upper"),
    "--q-upper": ("--q0", "--q-lower"),
    "--rate": ("--gain", "--max-time"),
    "--q0": ("--q0",),
}
"""Flags whose values are checked against another's: an error may name that one instead."""

PHYSICS_FLAGS = frozenset({"--push"})
"""The flags whose values may make the physics fault (exit 1): a force the simulation cannot take."""

SEEN: dict[str, collections.Counter[int]] = collections.defaultdict(collections.Counter)
"""Exit codes seen, by command and flag."""


@atexit.register
def _write_stats() -> None:
    path = os.environ.get("IIWA_MJ_CLI_STATS")
    if path and SEEN:
        stats = {flag: {str(code): n for code, n in sorted(c.items())} for flag, c in sorted(SEEN.items())}
        Path(path).write_text(json.dumps(stats, indent=1) + "\n")


def check_cli(args: list[str], flag: str, key: str, json_out: bool = True) -> int:
    """Runs ``iiwa-mj args`` in-process and checks it answered cleanly (module docstring); returns its exit code."""
    out, err = io.StringIO(), io.StringIO()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            status = main(args)  # an exception here is the traceback this test forbids
    lines = err.getvalue().strip().splitlines()
    SEEN[key][status] += 1
    assert not [str(w.message) for w in caught], (args, [str(w.message) for w in caught])
    if status == 0:
        if json_out:
            summary = json.loads(out.getvalue())
            for s in summary if isinstance(summary, list) else [summary]:
                assert s["status"] in RUN_STATUSES
            assert lines == [], (args, lines)  # bench and render report progress on stderr
    elif status == 2:
        assert len(lines) == 1 and lines[0].startswith("iiwa-mj"), (args, lines)
        # The drawn flag, or one it is checked against (drawn limits that leave out the start name --q0).
        flags = {flag, *CONFLICTS.get(flag, ())}
        assert any(f"error: {f}" in lines[0] or f"argument {f}" in lines[0] for f in flags), (args, lines)
    elif status == 1:
        # Only a force can make the physics fault; any other flag's value is input, never blamed on it.
        assert flag in PHYSICS_FLAGS, (args, lines)
        assert len(lines) == 1 and ("physics" in lines[0] or "MuJoCo" in lines[0]), (args, lines)
    else:
        pytest.fail(f"exit {status} for {args}: {lines}")
    return status


EXAMPLES = int(os.environ.get("IIWA_MJ_CLI_EXAMPLES", "40"))
"""Examples per flag of ``run`` (the others take fewer); set IIWA_MJ_CLI_EXAMPLES for a longer, random search."""

PROPERTY = settings(
    max_examples=EXAMPLES,
    deadline=None,
    derandomize="IIWA_MJ_CLI_EXAMPLES" not in os.environ,  # CI draws the same inputs every run
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)


def _args(base: list[str], flag: str, values: list[str]) -> list[str]:
    args = list(base)
    if flag in args:
        i = args.index(flag)
        n = 1
        while i + n < len(args) and not args[i + n].startswith("--"):
            n += 1
        del args[i : i + n]
    return [*args, flag, *values]


@pytest.mark.parametrize("flag", list(RUN_FLAGS))
def test_run_answers_every_value_of_every_numeric_flag(flag: str) -> None:
    """`iiwa-mj run` with any values of one numeric flag exits 0, 1 or 2 with the right output, never a traceback."""
    default, integer = RUN_FLAGS[flag]

    @PROPERTY
    @given(numbers(default, integer))
    def check(values: list[str]) -> None:
        check_cli(_args(RUN, flag, values), flag, f"run {flag}")

    check()


def test_run_on_a_model_answers_every_speed_limit() -> None:
    """`iiwa-mj run --model ... --qdot-max` with any values exits cleanly (2 for the bad ones)."""
    flag = "--qdot-max"
    default, integer = MODEL_FLAGS[flag]

    @PROPERTY
    @given(numbers(default, integer))
    def check(values: list[str]) -> None:
        check_cli(_args([*MODEL_RUN, "--site", "tip"], flag, values), flag, f"run --model {flag}")

    check()


@pytest.mark.parametrize("flag", SCENARIO_FLAGS)
def test_scenarios_answer_every_value_of_their_numeric_flags(flag: str) -> None:
    """`iiwa-mj scenarios` with any values of one of its numeric flags exits cleanly."""
    default, integer = RUN_FLAGS[flag]

    @settings(PROPERTY, max_examples=max(6, EXAMPLES // 7))
    @given(numbers(default, integer))
    def check(values: list[str]) -> None:
        check_cli(_args(["scenarios", "--max-time", "0.05", "--json"], flag, values), flag, f"scenarios {flag}")

    check()


@pytest.mark.parametrize("flag", list(BENCH_FLAGS))
def test_bench_answers_every_value_of_its_numeric_flags(flag: str) -> None:
    """`iiwa-mj bench` (a short window, no tracking) with any values of one numeric flag exits cleanly."""
    default, integer = BENCH_FLAGS[flag]
    # Whole numbers of ticks beyond the accepted 2e6 are drawn (and refused); fewer than 60 run quickly.
    small = st.integers(-5, 60).map(lambda v: [str(v)])
    huge = st.integers(2_000_001, 10**30).map(lambda v: [str(v)])
    drawn = (
        st.one_of(numbers(default, integer), small, huge)
        if flag in ("--ticks", "--warmup")
        else numbers(default, integer)
    )

    @settings(PROPERTY, max_examples=max(10, EXAMPLES // 4))
    @given(drawn)
    def check(values: list[str]) -> None:
        check_cli(_args(BENCH, flag, values), flag, f"bench {flag}", json_out=False)

    check()


SWEEP = ["sweep", "--out", "/nonexistent-never-written", "--dry-run"]
SWEEP_FLAGS: dict[str, tuple[list[str], bool, list[str]]] = {
    "--goal": (["-0.5", "0", "0.3"], False, []),
    "--q0": (["0", "0", "0", "1.57", "0", "-1.57", "0"], False, ["--goal", "-0.5", "0", "0.3"]),
    "--goals-grid": (["-0.5", "0.5", "2", "-0.5", "0.5", "2", "0.3", "0.3", "1"], True, []),
    "--goals-random": (["3"], True, []),
    "--goals-box": (["-0.5", "0.5", "-0.5", "0.5", "0.2", "0.6"], False, ["--goals-random", "3"]),
    "--goals-shell": (["0.3", "0.6"], False, ["--goals-random", "3"]),
    "--r": (["0", "1"], False, ["--goal", "-0.5", "0", "0.3"]),
    "--max-time": (["1", "2"], False, ["--goal", "-0.5", "0", "0.3"]),
    "--seed": (["0"], True, ["--goals-random", "2"]),
}
"""``sweep``'s numeric flags (its run counts and axes), with ``--dry-run``: the sweep is built, nothing run."""


def _refused_or_small(text: str) -> bool:
    try:
        value = float(text)
    except ValueError:
        return True
    return not (value == value and 1000 < value <= 1_000_000)


@pytest.mark.parametrize("flag", list(SWEEP_FLAGS))
def test_sweep_answers_every_value_of_its_numeric_flags(flag: str) -> None:
    """`iiwa-mj sweep --dry-run` with any values of one numeric flag exits 0 or 2 (naming it), never a traceback."""
    default, integer, rest = SWEEP_FLAGS[flag]
    drawn = numbers(default, integer)
    if flag == "--goals-random":  # counts a sweep takes (up to 10^6 goals) are slow to draw: small or refused ones
        drawn = st.one_of(drawn.filter(lambda v: _refused_or_small(v[0])), st.integers(-3, 40).map(lambda v: [str(v)]))

    @settings(PROPERTY, max_examples=max(10, EXAMPLES // 2))
    @given(drawn)
    def check(values: list[str]) -> None:
        args = [*SWEEP, *rest, flag, *values]
        status = check_cli(args, flag, f"sweep {flag}", json_out=False)
        assert status in (0, 2)

    check()


@pytest.fixture(scope="module")
def saved_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    result = simulate(SCENARIOS[0].config(max_time_s=0.1))
    folder = tmp_path_factory.mktemp("saved")
    save_run(folder, result.record, result.summary, result.config.to_dict())
    return folder


@pytest.mark.parametrize("flag", list(RENDER_FLAGS))
def test_render_answers_every_value_of_its_media_flags(flag: str, saved_run: Path, tmp_path: Path) -> None:
    """`iiwa-mj render` (the media flags it shares with demo) with any values exits cleanly."""
    default, integer = RENDER_FLAGS[flag]
    counter = iter(range(10**6))
    base = ["render", str(saved_run), "--width", "64", "--height", "48", "--fps", "5"]

    @settings(PROPERTY, max_examples=max(5, EXAMPLES // 8))
    @given(numbers(default, integer))
    def check(values: list[str]) -> None:
        out = tmp_path / f"out{next(counter)}"
        check_cli([*_args(base, flag, values), "--out", str(out)], flag, f"render {flag}", json_out=False)

    check()
