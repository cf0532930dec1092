"""`iiwa-mj serve` driven by a real client process: state lines, goals followed, velocity commands, bad lines, ends."""

from __future__ import annotations

import contextlib
import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest

from iiwa_mj.arm.loader import arm_limits
from iiwa_mj.cli.main import main
from iiwa_mj.sim.config import RunConfig
from iiwa_mj.sim.stream import (
    MAX_LINE_BYTES,
    Command,
    CommandError,
    CommandLimits,
    StreamGoal,
    parse_command,
)

CONFIG = RunConfig(goal=(0.5, 0.0, 0.5))
Q_LOWER, Q_UPPER = np.array(arm_limits(CONFIG.arm).q_lower), np.array(arm_limits(CONFIG.arm).q_upper)
ROUNDING = 1e-7
"""The state lines' numbers are rounded to 7 decimals."""


class Server:
    """`iiwa-mj serve` in a subprocess, its state lines read by a thread as they arrive (with their arrival time)."""

    def __init__(self, *flags: str) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "iiwa_mj.cli", "serve", "--json", *flags],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
        )
        self.states: list[dict[str, Any]] = []
        self.arrivals: list[float] = []
        self._new = threading.Condition()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        self.stderr = b""

    def _read(self) -> None:
        assert self.proc.stdout is not None
        with contextlib.suppress(OSError, ValueError):  # a test that closes the pipe under the reader
            for line in self.proc.stdout:
                state = json.loads(line)
                with self._new:
                    self.arrivals.append(time.monotonic())
                    self.states.append(state)
                    self._new.notify_all()

    def wait_for(self, done: Any, timeout: float = 20.0) -> dict[str, Any]:
        """Waits for a state line for which ``done(state)`` holds; returns it."""
        deadline = time.monotonic() + timeout
        seen = 0
        with self._new:
            while True:
                for state in self.states[seen:]:
                    if done(state):
                        return state
                seen = len(self.states)
                left = deadline - time.monotonic()
                assert left > 0, f"no such state line in {timeout} s; last: {self.states[-1:]}"
                self._new.wait(left)

    def send(self, line: str | bytes) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write((line if isinstance(line, bytes) else line.encode()) + b"\n")
        self.proc.stdin.flush()

    def close(self, timeout: float = 20.0) -> int:
        """EOF on stdin; returns the exit status once the server and its reader are done."""
        assert self.proc.stdin is not None
        self.proc.stdin.close()
        return self.finish(timeout)

    def finish(self, timeout: float = 20.0) -> int:
        assert self.proc.stderr is not None
        self.stderr = self.proc.stderr.read()
        rc = self.proc.wait(timeout)
        self._reader.join(timeout)
        return rc

    def stderr_lines(self) -> list[dict[str, Any]]:
        """Every stderr line, each a JSON object (the error lines, then the summary)."""
        return [json.loads(line) for line in self.stderr.decode().splitlines()]

    def summary(self) -> dict[str, Any]:
        last = self.stderr_lines()[-1]
        assert set(last) == {"summary"}, last
        return last["summary"]


@pytest.fixture
def server_factory() -> Iterator[Any]:
    made: list[Server] = []

    def make(*flags: str) -> Server:
        made.append(Server(*flags))
        return made[-1]

    yield make
    for server in made:
        if server.proc.poll() is None:
            server.proc.kill()
            server.proc.wait()


def assert_within_limits(states: list[dict[str, Any]], summary: dict[str, Any]) -> None:
    """No limit broken: every state line's commanded and measured angles inside the joint limits, the summary's
    commanded margin positive and every step within its speed limit."""
    for key in ("q_cmd", "q"):
        q = np.array([s[key] for s in states])
        assert np.all(q >= Q_LOWER - ROUNDING) and np.all(q <= Q_UPPER + ROUNDING), key
    assert summary["min_limit_margin_rad"] > 0.0
    assert summary["max_speed_ratio"] <= 1.0 + 1e-9
    assert summary["fixture_slack_ticks"] == 0


def test_fifty_goals_over_five_seconds_are_followed_at_the_state_rate(server_factory: Any) -> None:
    """A client sends 50 goals on a 2 cm circle, one every 0.1 s on its own clock, to a paced server: the state
    lines come at 50 Hz (within 5 % on the client's clock, exactly 0.02 s apart in simulated time), the tip stays
    within 1 mm of the circle and 2.5 mm of the current goal, passes within 1 mm of every goal, settles on the last, and
    no limit is broken."""
    server = server_factory()
    first = server.wait_for(lambda s: True)
    x, y, z = first["tip"]
    radius = 0.02  # 2.5 mm between goals: under the 3 mm radius, so a stream followed, not jumps
    goals = [
        (x, y - radius + radius * math.cos(a), z + radius * math.sin(a))
        for a in (2 * math.pi * (i + 1) / 50 for i in range(50))
    ]
    start = time.monotonic()
    for i, goal in enumerate(goals):
        server.send(json.dumps({"goal": list(goal)}))
        time.sleep(max(0.0, start + 0.1 * (i + 1) - time.monotonic()))
    time.sleep(1.0)  # to settle on the last goal
    assert server.close() == 0
    summary = server.summary()
    assert summary["ended_by"] == "eof" and summary["status"] == "stopped"
    assert (summary["commands"], summary["jumps"], summary["errors"]) == (50, 0, 0)
    states = server.states

    arrived = sum(1 for t in server.arrivals if start <= t <= start + 5.0)
    assert abs(arrived / 5.0 - 50.0) <= 0.05 * 50.0, arrived
    t = np.array([s["t"] for s in states[:-1]])  # the last line is the state at the end
    np.testing.assert_allclose(np.diff(t), 0.02, atol=1e-9)

    t_first = next(s["t"] for s in states if s["commands"] >= 1)
    t_last = next(s["t"] for s in states if s["commands"] == 50)
    following = [s for s in states if t_first + 0.5 <= s["t"] <= t_last + 0.1]
    tips = np.array([s["tip"] for s in following]) - (x, y - radius, z)
    off_circle = np.hypot(np.hypot(tips[:, 1], tips[:, 2]) - radius, tips[:, 0])
    errors = np.array([s["error_m"] for s in following])
    closest = [
        min(math.dist(s["tip"], goal) for s in states if np.allclose(s["goal"], goal, atol=ROUNDING)) for goal in goals
    ]
    print(
        f"\n{arrived / 5.0:.1f} state lines/s; off the circle max {1e3 * off_circle.max():.3f} mm, "
        f"RMS {1e3 * np.sqrt(np.mean(off_circle**2)):.3f} mm; error to the goal RMS "
        f"{1e3 * np.sqrt(np.mean(errors**2)):.3f} mm, max {1e3 * errors.max():.3f} mm; closest to each goal "
        f"median {1e3 * np.median(closest):.3f} mm, max {1e3 * max(closest):.3f} mm; final error "
        f"{1e3 * states[-1]['error_m']:.4f} mm; {summary['deadline_misses']} deadline misses, lateness p99 "
        f"{1e6 * summary['lateness_p99_s']:.1f} us, {summary['dropped_slots']} slots dropped; min limit margin "
        f"{summary['min_limit_margin_rad']:.4f} rad, max speed ratio {summary['max_speed_ratio']:.4f}, holds "
        f"{summary['holds_by_reason']}"
    )
    assert off_circle.max() < 1e-3
    assert errors.max() < 2.5e-3
    assert max(closest) < 1e-3
    assert states[-1]["error_m"] < 0.2e-3 and states[-1]["mode"] == "hold"
    assert_within_limits(states, summary)


def test_a_velocity_command_moves_the_goal_as_far_as_it_asks_then_stops_it(server_factory: Any) -> None:
    """One velocity command, live for --command-timeout (0.2 s) of simulated time, moves the goal along its direction
    at up to its speed, then the goal comes to rest exactly v times the timeout from its start and stays there; the
    tip follows it within 0.5 mm, with no held tick."""
    server = server_factory("--no-realtime", "--command-timeout", "0.2")
    first = server.wait_for(lambda s: True)
    v = np.array([0.05, 0.0, -0.02])
    server.send(json.dumps({"velocity": v.tolist()}))
    server.wait_for(lambda s: s["t"] >= 1.5)
    assert server.close() == 0
    states, start = server.states, np.array(first["goal"])
    end = start + v * 0.2
    moving = [s for s in states if s["mode"] in ("velocity", "stopping")]
    assert moving and moving[0]["mode"] == "velocity" and moving[-1]["mode"] == "stopping"
    for s in moving:  # on the segment from the start to the end, at most at the command's speed
        along = np.dot(np.array(s["goal"]) - start, v) / np.dot(v, v)
        assert -1e-6 <= along <= 0.2 + 1e-6
        np.testing.assert_allclose(s["goal"], start + along * v, atol=2 * ROUNDING)
        np.testing.assert_allclose(np.cross(s["goal_velocity"], v), 0.0, atol=1e-8)  # along v (to the rounding)
        assert -ROUNDING <= np.dot(s["goal_velocity"], v) <= np.dot(v, v) * (1 + 1e-6)  # at most its speed
    after = [s for s in states if s["t"] > moving[-1]["t"]]
    assert after and all(s["mode"] == "hold" and s["goal_velocity"] == [0.0, 0.0, 0.0] for s in after)
    np.testing.assert_allclose([s["goal"] for s in after], [end] * len(after), atol=ROUNDING)
    assert after[0]["t"] < 1.0  # at rest within 0.8 s of going stale
    assert max(s["error_m"] for s in states) < 0.5e-3 and states[-1]["error_m"] < 0.05e-3
    assert all(s["held"] is None for s in states)
    assert_within_limits(states, server.summary())


def test_a_stream_of_velocity_commands_moves_the_goal_until_it_goes_stale(server_factory: Any) -> None:
    """Velocity commands every 30 ms for 0.6 s (paced) keep the goal moving at their speed without a stop; once they
    cease it goes stale 0.1 s after the last (the default timeout), comes to rest as far as the commands asked, and
    stays; the tip follows within 1 mm."""
    server = server_factory()
    first = server.wait_for(lambda s: True)
    start = time.monotonic()
    for i in range(20):
        server.send(json.dumps({"velocity": [0.0, 0.04, 0.0]}))
        time.sleep(max(0.0, start + 0.03 * (i + 1) - time.monotonic()))
    last = server.wait_for(lambda s: s["commands"] == 20)
    server.wait_for(lambda s: s["t"] >= last["t"] + 1.0)
    assert server.close() == 0
    states = server.states
    t_first = next(s["t"] for s in states if s["commands"] >= 1)
    during = [s for s in states if t_first <= s["t"] <= last["t"]]
    assert all(s["mode"] == "velocity" for s in during)  # never stale in between
    cruising = [s["goal_velocity"][1] for s in during if s["t"] >= t_first + 0.3]
    np.testing.assert_allclose(cruising, 0.04, rtol=0.03)
    stopped = [s for s in states if s["t"] >= last["t"] + 0.1 + 0.02]
    assert all(s["mode"] in ("stopping", "hold") for s in stopped) and stopped[-1]["mode"] == "hold"
    rest = [s for s in stopped if s["mode"] == "hold"]
    assert len({tuple(s["goal"]) for s in rest}) == 1
    moved = rest[0]["goal"][1] - first["goal"][1]
    live_s = last["t"] + 0.1 - t_first  # to within a state line's period at each end
    assert abs(moved - 0.04 * live_s) <= 0.04 * 0.04
    assert max(s["error_m"] for s in states) < 1e-3
    assert_within_limits(states, server.summary())


BAD_LINES: list[tuple[bytes, str, str]] = [
    (b"hello", "json", "not JSON"),
    (b'{"goal": [0.5, 0, 0.5]', "json", "not JSON"),
    (b"[0.5, 0, 0.5]", "command", "a list, not an object"),
    (b"42", "command", "a number, not an object"),
    (b'"goal"', "command", "a string, not an object"),
    (b"{}", "command", "no key"),
    (b'{"gaol": [0.5, 0, 0.5]}', "command", "unknown key(s) ['gaol']"),
    (b'{"goal": [0.5, 0, 0.5], "speed": 1}', "command", "unknown key(s) ['speed']"),
    (b'{"goal": [0.5, 0, 0.5], "velocity": [0, 0, 0]}', "command", "both"),
    (b'{"goal": [0.5, 0, 0.5], "goal": [0.4, 0, 0.5]}', "json", "repeated"),
    (b'{"goal": [0.5, 0]}', "goal", "expected 3 numbers, got 2"),
    (b'{"velocity": [0, 0, 0, 0]}', "velocity", "expected 3 numbers, got 4"),
    (b'{"goal": 0.5}', "goal", "expected a list of 3 numbers, got a number"),
    (b'{"goal": ["0.5", 0, 0.5]}', "goal", "entry 0 is a string"),
    (b'{"goal": [0.5, null, true]}', "goal", "entry 1 is null"),
    (b'{"goal": [NaN, 0, 0.5]}', "json", "NaN is not a finite number"),
    (b'{"velocity": [0, -Infinity, 0]}', "json", "-Infinity is not a finite number"),
    (b'{"goal": [1e400, 0, 0.5]}', "goal", "entry 0 is inf"),
    (b'{"goal": [1e300, 1e300, 1e300]}', "goal", "over 10 times its reach"),
    (b'{"goal": [50, 0, 0.5]}', "goal", "over 10 times its reach"),
    (b'{"goal": [500, 0, 500]}', "goal", "metres, not millimetres"),
    (b'{"velocity": [3, 0, 0]}', "velocity", "too fast"),
    (b'{"goal": [' + b"9" * 400 + b", 0, 0]}", "goal", "too large for a float"),
    (b'{"goal": [[0.5], [0], [0.5]]}', "goal", "entry 0 is a list"),
    (b"[" * 2000 + b"]" * 2000, "json", "not a command"),
    (b'{"quat": [1, 0, 0]}', "quat", "expected 4 numbers, got 3"),
    (b'{"quat": [0, 0, 0, 0]}', "quat", "is zero"),
    (b'{"axis": [0, 0, 0]}', "axis", "is zero"),
    (b'{"axis": [0, "1", 0]}', "axis", "entry 1 is a string"),
    (b'{"quat": [1, 0, 0, 0], "axis": [0, 0, 1]}', "command", "both"),
    (b'{"goal": [0.5, 0, 0.5]}' + b" " * MAX_LINE_BYTES, "line", f"over {MAX_LINE_BYTES} bytes"),
    (b'{"goal": [0.5, 0, \xff]}', "line", "not UTF-8"),
]
"""Bad lines, the field each error names and a piece of what it says."""


def test_each_bad_line_gets_one_json_error_line_and_the_run_goes_on(server_factory: Any) -> None:
    """Each of 27 kinds of bad line (not JSON, not an object, unknown, missing or repeated keys, wrong lengths and
    types, NaN, infinities, huge values, a goal beyond the reach bound, too fast, too long, not UTF-8) gets exactly one
    JSON error line on stderr naming its line and what was wrong; a good goal among them is taken, blank lines are
    ignored, and the run ends at EOF with exit 0 and no limit broken."""
    server = server_factory("--no-realtime")
    first = server.wait_for(lambda s: True)
    goal = [first["tip"][0], first["tip"][1] + 0.002, first["tip"][2]]
    for line, _, _ in BAD_LINES[:10]:
        server.send(line)
    server.send(json.dumps({"goal": goal}))
    server.send(b"   ")  # blank: ignored
    for line, _, _ in BAD_LINES[10:]:
        server.send(line)
    took = server.wait_for(lambda s: s["errors"] == len(BAD_LINES) and s["commands"] == 1)
    server.wait_for(lambda s: s["t"] >= took["t"] + 1.5)  # the run goes on
    assert server.close() == 0
    *errors, _ = server.stderr_lines()
    lines = [i + 1 for i in range(10)] + [i + 13 for i in range(len(BAD_LINES) - 10)]
    assert len(errors) == len(BAD_LINES)
    for error, number, (line, field, says) in zip(errors, lines, BAD_LINES, strict=True):
        assert error["line"] == number and error["field"] == field, (line[:60], error)
        assert says in error["error"] and "accepted" in error["error"], (line[:60], error)
    summary = server.summary()
    assert (summary["errors"], summary["commands"], summary["lines_read"]) == (len(BAD_LINES), 1, len(BAD_LINES) + 2)
    assert summary["ended_by"] == "eof"
    assert np.allclose(server.states[-1]["goal"], goal, atol=ROUNDING)
    assert server.states[-1]["error_m"] < 0.1e-3
    assert_within_limits(server.states, summary)


def test_a_velocity_command_that_would_leave_the_reach_bound_is_refused(server_factory: Any) -> None:
    """A velocity command that would carry the goal past 10 times the arm's reach before it goes stale is refused
    with an error line when it is applied, and the goal stays where it was: refused, not clamped."""
    server = server_factory("--no-realtime", "--goal", "9", "0", "0.36", "--command-timeout", "10")
    server.wait_for(lambda s: True)
    server.send(json.dumps({"velocity": [0.5, 0.0, 0.0]}))  # 5 m in 10 s: to 14 m from the shoulder
    server.wait_for(lambda s: s["errors"] == 1)
    assert server.close() == 0
    error, _ = server.stderr_lines()
    assert error["field"] == "velocity" and error["line"] == 1 and "accepted: a goal within" in error["error"]
    assert server.summary()["commands"] == 0
    assert all(s["goal"] == [9.0, 0.0, 0.36] and s["mode"] == "hold" for s in server.states)


def test_sigint_ends_the_server_with_exit_0_and_a_summary(server_factory: Any) -> None:
    """SIGINT stops the loop before its next tick: exit 0, a last state line with status 'stopped', the summary."""
    server = server_factory()
    server.wait_for(lambda s: s["t"] >= 0.2)
    server.proc.send_signal(signal.SIGINT)
    assert server.finish() == 0
    summary = server.summary()
    assert summary["ended_by"] == "signal" and summary["status"] == "stopped"
    assert server.states[-1]["status"] == "stopped"


def test_a_reader_that_goes_away_ends_the_server_cleanly(server_factory: Any) -> None:
    """When the client closes the server's stdout, the server ends with exit 0 and its summary, no traceback."""
    server = server_factory()
    server.wait_for(lambda s: True)
    assert server.proc.stdout is not None
    os.close(server.proc.stdout.fileno())  # the pipe's reading end, under the reader thread
    assert server.finish() == 0
    assert server.summary()["ended_by"] == "stdout_closed"
    assert b"Traceback" not in server.stderr


def test_max_time_ends_the_run_with_one_state_line_per_period(server_factory: Any) -> None:
    """With --max-time the run ends on its own after that much simulated time: state lines at t = 0, 0.04, ..., then
    the end's, status 'time_limit'."""
    server = server_factory("--no-realtime", "--max-time", "0.4", "--state-rate", "25")
    assert server.finish() == 0
    t = [s["t"] for s in server.states]
    np.testing.assert_allclose(t[:-1], np.arange(10) * 0.04, atol=1e-9)
    assert server.states[-1]["status"] == "time_limit" and t[-1] == pytest.approx(0.4)
    assert server.summary()["ended_by"] == "max_time"
    server.proc.stdin.close()  # type: ignore[union-attr]


@pytest.mark.parametrize(
    ("flags", "says"),
    [
        (["--state-rate", "0"], "--state-rate: "),
        (["--state-rate", "1000"], "--state-rate: "),
        (["--command-timeout", "-1"], "--command-timeout: "),
        (["--command-timeout", "nan"], "--command-timeout: "),
        (["--max-time", "0"], "--max-time: "),
        (["--goal", "500", "0", "500"], "--goal: "),
        (["--rate", "300"], "--rate: "),
    ],
)
def test_bad_options_exit_2_with_one_line_naming_the_flag(
    flags: list[str], says: str, capsys: pytest.CaptureFixture[str]
) -> None:
    """A bad option exits 2 before the server starts, with one error line that names the flag."""
    assert main(["serve", *flags]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err.count("\n") == 1 and says in captured.err


LIMITS = CommandLimits.of(arm_limits(CONFIG.arm), CONFIG.tip_offset, CONFIG.max_tip_speed)


@pytest.mark.parametrize(
    ("line", "field", "says"), BAD_LINES[:-2] + BAD_LINES[-1:]
)  # the reader refuses a long line itself
def test_parse_command_names_what_is_wrong(line: bytes, field: str, says: str) -> None:
    """parse_command turns each bad line into a CommandError naming the field and what was wrong."""
    error = parse_command(line, 7, LIMITS)
    assert isinstance(error, CommandError) and error.line == 7 and error.field == field and says in error.detail


def test_parse_command_takes_good_commands() -> None:
    """Good lines become commands with their numbers; blank lines are None."""
    goal = parse_command(b' {"goal": [0.5, -0.1, 0.4]} \n', 1, LIMITS)
    assert isinstance(goal, Command) and goal.kind == "goal" and goal.vector.tolist() == [0.5, -0.1, 0.4]
    velocity = parse_command(b'{"velocity": [0, 0.5, 0]}', 2, LIMITS)
    assert isinstance(velocity, Command) and velocity.kind == "velocity"
    assert parse_command(b"\n", 3, LIMITS) is None


def _goal_source(**kwargs: Any) -> StreamGoal:
    return StreamGoal((0.5, 0.0, 0.5), LIMITS, **kwargs)  # its clock at 0, as a run's start leaves it


def _ticks(source: StreamGoal, first: int, last: int, dt: float = 0.002) -> None:
    for k in range(first, last):
        source.update(k, k * dt)


def test_a_goal_step_over_the_fixture_radius_is_a_jump_and_a_smaller_one_is_followed() -> None:
    """A goal command more than 3 mm away is a jump (at rest there); one closer is followed with an estimated
    velocity toward it; a goal still for 0.2 s is at rest, its velocity exactly 0."""
    source = _goal_source()
    source.push(Command("goal", np.array([0.505, 0.0, 0.5]), 1))
    _ticks(source, 0, 1)
    assert source.jumps == 1 and source.mode == "goal" and source.velocity.tolist() == [0.0, 0.0, 0.0]
    source.push(Command("goal", np.array([0.507, 0.0, 0.5]), 2))
    _ticks(source, 1, 3)
    assert source.jumps == 1 and source.velocity[0] > 0.0 and source.position.tolist() == [0.507, 0.0, 0.5]
    _ticks(source, 3, 110)
    assert source.mode == "hold" and source.settled and source.velocity.tolist() == [0.0, 0.0, 0.0]


def test_velocity_commands_move_the_goal_exactly_as_far_as_they_ask() -> None:
    """However velocity commands follow each other, the goal comes to rest at the start plus the sum of each
    command's velocity times the time it was live, its speed continuous on the way (the lag, not a step)."""
    source = _goal_source(timeout_s=0.1)
    plan = {0: (0.1, 0.0, 0.0), 20: (0.0, -0.2, 0.05), 30: (0.0, 0.0, 0.3)}  # the last goes stale at tick 80
    speeds = []
    for k in range(600):
        if k in plan:
            source.push(Command("velocity", np.array(plan[k]), k))
        source.update(k, k * 0.002)
        speeds.append(source.velocity.copy())
    live = {0: 20, 20: 10, 30: 50}  # ticks each was live
    expected = np.array([0.5, 0.0, 0.5]) + sum(np.array(plan[k]) * n * 0.002 for k, n in live.items())
    assert source.mode == "hold"
    np.testing.assert_allclose(source.position, expected, atol=1e-9)
    assert np.max(np.abs(np.diff(speeds, axis=0))) < 0.01  # no step in the speed: at most 10 mm/s a tick


def test_a_goal_orientation_is_turned_over_the_stream_and_followed(server_factory: Any) -> None:
    """{"quat": ...} turns a pose goal at once; the state lines carry the goal orientation and the angle to it.
    An axis for a pose run is refused when applied, with an error line."""
    server = server_factory("--no-realtime", "--goal", "0.5", "0", "0.4", "--goal-quat", "0", "1", "0", "0")
    server.wait_for(lambda s: s["orientation_error_deg"] < 0.1 and s["error_m"] < 1e-4)
    server.send(json.dumps({"quat": [0.0, 0.7071068, 0.7071068, 0.0]}))
    server.send(json.dumps({"axis": [0.0, 0.0, 1.0]}))
    turned = server.wait_for(lambda s: s["goal_orientation"]["quat"][2] > 0.5 and s["orientation_error_deg"] < 0.1)
    assert turned["error_m"] < 1e-3
    assert server.close() == 0
    (error,) = [line for line in server.stderr_lines() if "field" in line]
    assert error["field"] == "axis" and "takes no 'axis'" in error["error"] and "--goal-axis" in error["error"]
    summary = server.summary()
    assert summary["commands"] == 1 and summary["final_orientation_error_deg"] < 0.1
