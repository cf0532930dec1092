"""``iiwa-mj serve``: the simulated arm driven over a pipe, commands as JSON lines on stdin, its state on stdout.

The protocol and its options are in docs/serve.md. The parts: the goal the
commands move and the thread that reads them (:mod:`iiwa_mj.sim.stream`), the
closed loop paced to the wall clock (:mod:`iiwa_mj.sim.loop`,
:mod:`iiwa_mj.sim.realtime`), and here the state lines (an observer of the
loop, written by a thread of their own so that a slow reader never holds a
tick), the error lines and the summary. No network port: stdin, stdout and
stderr only.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import os
import queue
import signal
import sys
import threading
from collections.abc import Callable, Iterator

import numpy as np

from iiwa_mj.arm.kinematics import tip_at
from iiwa_mj.arm.loader import arm_limits
from iiwa_mj.cli.goal_options import add_orientation_options, orientation_fields
from iiwa_mj.cli.options import Subparsers, add_arm_options, add_controller_options, arm_spec, controller_overrides
from iiwa_mj.control.solution import Solution
from iiwa_mj.sim.config import RunConfig
from iiwa_mj.sim.loop import ClosedLoop
from iiwa_mj.sim.realtime import Pacer
from iiwa_mj.sim.record import RunSummary
from iiwa_mj.sim.recorder import SUMMARY_ONLY, Recorder
from iiwa_mj.sim.stream import (
    DEFAULT_COMMAND_TIMEOUT_S,
    MAX_COMMAND_TIMEOUT_S,
    CommandError,
    CommandLimits,
    CommandReader,
    StreamGoal,
)
from iiwa_mj.validation import finite_number

DEFAULT_STATE_RATE_HZ = 50.0
"""State lines a second, by default."""

MAX_SERVE_TIME_S = 86_400.0
"""Longest ``--max-time`` [s]: a day (the pacer keeps 16 bytes a tick, 0.7 GB a day at 500 Hz)."""

STATE_QUEUE_LINES = 256
"""State lines waiting for a slow reader at most; a paced server drops (and counts) the ones beyond."""

CLOSE_WAIT_S = 2.0
"""How long the end waits for the state lines still queued to be written [s]."""

_DIGITS = 7
"""Decimals of the state lines' numbers (0.1 um, 0.1 urad)."""


def add_parser(sub: Subparsers) -> None:
    """Adds the command to the subcommands ``sub``."""
    serve = sub.add_parser(
        "serve",
        help="the simulated arm driven over a pipe: JSON commands on stdin, state on stdout",
        description='Run the arm live: goal and velocity commands as JSON lines on stdin ({"goal": [x, y, z]}, '
        '{"velocity": [vx, vy, vz]}), its state as JSON lines on stdout at --state-rate, a JSON error line on stderr '
        "for each bad line (the run goes on), paced to real time. EOF or Ctrl-C ends it (exit 0, a summary line on "
        "stderr). No network port. See docs/serve.md.",
        conflict_handler="resolve",  # its own --max-time replaces the controller options' one
    )
    serve.add_argument(
        "--goal",
        type=float,
        nargs=3,
        default=None,
        metavar=("X", "Y", "Z"),
        help="the start goal [m] (default: where the tip starts)",
    )
    add_orientation_options(serve)
    serve.add_argument(
        "--command-timeout",
        type=float,
        default=DEFAULT_COMMAND_TIMEOUT_S,
        metavar="S",
        help="a velocity command moves the goal this long [s of simulated time], then it stops where it is unless "
        f"a newer command came (default {DEFAULT_COMMAND_TIMEOUT_S:g}, at most {MAX_COMMAND_TIMEOUT_S:g})",
    )
    serve.add_argument(
        "--state-rate",
        type=float,
        default=DEFAULT_STATE_RATE_HZ,
        metavar="HZ",
        help=f"state lines a second [Hz of simulated time], at most the control rate "
        f"(default {DEFAULT_STATE_RATE_HZ:g})",
    )
    serve.add_argument(
        "--no-realtime",
        action="store_true",
        help="run as fast as the CPU allows instead of paced to the wall clock (commands are still taken at each "
        "tick's start; a velocity command goes stale after --command-timeout of simulated time)",
    )
    serve.add_argument("--r", type=float, default=0.0, help="axis weight [m^2/rad^2]; 0 = position only (default 0)")
    serve.add_argument(
        "--tip",
        type=float,
        nargs=3,
        default=None,
        metavar=("X", "Y", "Z"),
        help="tool tip in the control site's frame [m] (default: the arm's)",
    )
    serve.add_argument(
        "--q0", type=float, nargs="+", default=None, metavar="Q", help="start pose [rad] (default: the arm's)"
    )
    add_controller_options(serve)
    serve.add_argument(
        "--max-time",
        type=float,
        default=None,
        metavar="S",
        help=f"end after this much simulated time [s], at most {MAX_SERVE_TIME_S:g} (default: at EOF or Ctrl-C)",
    )
    serve.add_argument(
        "--json", action="store_true", help='the summary line on stderr as one JSON object, {"summary": {...}}'
    )
    add_arm_options(serve)


@dataclasses.dataclass
class Ending:
    """Why the server is ending: 'eof', 'signal', 'stdout_closed' or 'max_time' (the first cause wins)."""

    cause: str = ""

    def set(self, cause: str) -> None:
        """Records ``cause`` unless one is recorded already."""
        if not self.cause:
            self.cause = cause


class ErrorLines:
    """Writes each refused command as one JSON line on stderr, from whichever thread refuses it, and counts them.

    Written with ``os.write`` (one call a line, under ``PIPE_BUF``: lines of
    two threads never interleave) rather than through ``sys.stderr``, whose
    buffer's lock a daemon thread could hold at interpreter shutdown.
    """

    def __init__(self, fd: int) -> None:
        self._fd = fd
        self._lock = threading.Lock()
        self.count = 0
        """Errors so far."""

    def __call__(self, error: CommandError) -> None:
        data = (json.dumps(error.to_dict()) + "\n").encode()
        with self._lock:
            self.count += 1
            with contextlib.suppress(OSError):  # stderr gone: the count still counts
                os.write(self._fd, data)


class LineWriter:
    """Writes the state lines to a file descriptor from a thread of its own, so that a slow reader never holds a tick.

    Paced (``blocking=False``), a line that finds ``STATE_QUEUE_LINES``
    waiting is dropped and counted; unpaced, the loop waits for the reader. A
    reader that went away (a broken pipe) calls ``on_closed`` once.

    Args:
        fd: Where the lines go (1, standard output).
        blocking: Wait for room in the queue instead of dropping a line.
        on_closed: Called (on the writer's thread) when the reader went away.
        halted: Whether the loop is ending (a blocked wait gives up then).
    """

    def __init__(self, fd: int, blocking: bool, on_closed: Callable[[], None], halted: Callable[[], bool]) -> None:
        self._fd, self._blocking, self._on_closed, self._halted = fd, blocking, on_closed, halted
        self._queue: queue.Queue[bytes | None] = queue.Queue(STATE_QUEUE_LINES)
        self.dropped = 0
        """Lines dropped for a reader too slow (paced only)."""
        self.closed = False
        """The reader went away."""
        self._thread = threading.Thread(target=self._run, name="iiwa-mj-state", daemon=True)
        self._thread.start()

    def put(self, line: str) -> None:
        """Queues one line (its newline added)."""
        if self.closed:
            return
        data = (line + "\n").encode()
        if not self._blocking:
            try:
                self._queue.put_nowait(data)
            except queue.Full:
                self.dropped += 1
            return
        while True:
            try:
                self._queue.put(data, timeout=0.1)
                return
            except queue.Full:
                if self.closed or self._halted():
                    self.dropped += 1
                    return

    def _run(self) -> None:
        while (data := self._queue.get()) is not None:
            if self.closed:
                continue  # drain, so that a waiting put() goes on
            try:
                view = memoryview(data)
                while view:
                    view = view[os.write(self._fd, view) :]
            except OSError:  # a broken pipe: the reader went away
                self.closed = True
                self._on_closed()

    def close(self) -> None:
        """Writes what is queued (waiting at most ``CLOSE_WAIT_S``) and stops the thread."""
        with contextlib.suppress(queue.Full):
            self._queue.put(None, timeout=CLOSE_WAIT_S)
        self._thread.join(CLOSE_WAIT_S)


def _numbers(values: np.ndarray) -> list[float]:
    return [round(x, _DIGITS) + 0.0 for x in values.tolist()]  # + 0.0: no -0.0


class StateLines:
    """The loop's observer that writes a state line every ``rate_hz / state_rate`` ticks and one at the end.

    It also ends the loop once the stream has ended (its last command applied
    this tick): it sets the pacer's ``halt``, and the loop stops before its next tick.
    """

    def __init__(
        self,
        writer: LineWriter,
        goal: StreamGoal,
        pacer: Pacer,
        errors: ErrorLines,
        ending: Ending,
        state_rate: float,
        rate_hz: int,
    ) -> None:
        self._writer, self._goal, self._pacer, self._errors, self._ending = writer, goal, pacer, errors, ending
        self._stride = rate_hz / state_rate  # ticks between lines
        self._next = 0.0
        self.lines = 0
        """State lines written so far."""

    def start(self, loop: ClosedLoop) -> None:
        """Nothing before the first tick."""

    def tick(self, loop: ClosedLoop, k: int, solution: Solution) -> None:
        """Ends the loop after the stream's end; writes tick ``k``'s line when one is due."""
        if self._goal.ended and not self._pacer.halt:
            self._ending.set("eof")
            self._pacer.halt = True
        if k >= self._next:
            self._next += self._stride
            self._write(loop, k, "running", solution.reason or None)

    def finish(self, loop: ClosedLoop) -> None:
        """The last line: the state after the last tick, with the run's end status."""
        assert loop.end is not None  # set before the observers are told
        self._write(loop, loop.end.ticks, loop.end.status, None)

    def _write(self, loop: ClosedLoop, k: int, status: str, held: str | None) -> None:
        meas, goal, controller = loop.meas, self._goal, loop.controller
        assert meas is not None and controller is not None  # set up before the first tick
        state = {
            "t": round(float(loop.data.time), 6),
            "tick": k,
            "q": _numbers(meas.q),
            "q_cmd": _numbers(controller.q_cmd),
            "tip": _numbers(loop.true_tip),
            "goal": _numbers(controller.goal),
            "goal_velocity": _numbers(goal.velocity),
            "mode": goal.mode,
            "error_m": round(loop.error, 9),
            "status": status,
            "held": held,
            "deadline_misses": self._pacer.misses,
            "commands": goal.commands,
            "errors": self._errors.count,
        }
        if loop.orientation is not None:  # a goal orientation: the goal's and the tip's angle to it
            state["goal_orientation"] = loop.orientation.to_dict()
            state["orientation_error_deg"] = round(loop.orientation_error_deg, 6)
        self.lines += 1
        self._writer.put(json.dumps(state))


@contextlib.contextmanager
def _halt_on_signals(pacer: Pacer, ending: Ending) -> Iterator[None]:
    """SIGINT and SIGTERM end the loop before its next tick (a second SIGINT interrupts at once)."""

    def halt(signum: int, frame: object) -> None:
        if pacer.halt and signum == signal.SIGINT:
            raise KeyboardInterrupt
        ending.set("signal")
        pacer.halt = True

    previous = {sig: signal.signal(sig, halt) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _config(args: argparse.Namespace) -> tuple[RunConfig, float | None]:
    """The run's config (its goal the tip's start unless ``--goal``) and the simulated time limit [s] or None."""
    spec = arm_spec(args)
    # The server's own flags are named as typed (FIELD_FLAGS maps the fields other commands share).
    finite_number(
        args.command_timeout, "--command-timeout", minimum=0.0, strict=True, maximum=MAX_COMMAND_TIMEOUT_S, unit="s"
    )
    max_time = args.max_time
    if max_time is not None:
        max_time = finite_number(max_time, "max_time_s", minimum=0.0, strict=True, maximum=MAX_SERVE_TIME_S)
    overrides = controller_overrides(args)
    del overrides["max_time_s"]  # the server's own, checked above
    config = RunConfig(
        goal=tuple(args.goal) if args.goal is not None else arm_limits(spec).shoulder,  # the tip's, below
        r=args.r,
        arm=spec,
        tip_offset=None if args.tip is None else tuple(args.tip),
        q0=None if args.q0 is None else tuple(args.q0),
        record_every=SUMMARY_ONLY,
        realtime=not args.no_realtime,
        **orientation_fields(args),
        **overrides,
    )
    finite_number(args.state_rate, "--state-rate", minimum=0.0, strict=True, maximum=config.rate_hz, unit="Hz")
    return config, max_time


def execute(args: argparse.Namespace) -> int:
    """``iiwa-mj serve``: the loop driven by stdin until EOF, a signal or ``--max-time``; returns 0."""
    config, max_time = _config(args)
    arm = config.arm_limits(config.load_arm())
    if args.goal is None:
        config = dataclasses.replace(config, goal=tuple(tip_at(arm, config.q0).tolist()))
    errors, ending = ErrorLines(sys.stderr.fileno()), Ending()
    limits = CommandLimits.of(arm_limits(config.arm), config.tip_offset, config.max_tip_speed)
    goal = StreamGoal(config.goal, limits, args.command_timeout, on_refused=errors)
    pacer = Pacer(config.rate_hz, realtime=config.realtime)
    ticks = sys.maxsize if max_time is None else max(1, round(max_time * config.rate_hz))
    loop = ClosedLoop(config, arm, goal, stop=False, ticks=ticks, pacer=pacer)

    def closed() -> None:
        ending.set("stdout_closed")
        pacer.halt = True

    writer = LineWriter(sys.stdout.fileno(), not config.realtime, closed, lambda: pacer.halt)
    state = StateLines(writer, goal, pacer, errors, ending, args.state_rate, config.rate_hz)
    recorder = Recorder(
        SUMMARY_ONLY,
        loop.max_ticks,
        arm.nq,
        arm.qdot_max * config.dt,
        arm.q_lower,
        arm.q_upper,
        orientation=loop.orientation is not None,
    )
    loop.observers = (recorder, state)
    reader = CommandReader(sys.stdin.fileno(), goal, errors)
    with _halt_on_signals(pacer, ending):
        reader.start()
        end = loop.run()
    writer.close()
    ending.set("max_time")
    recorder.record()  # folds the last block into the summary
    assert loop.meas is not None and loop.controller is not None
    summary = recorder.summary.summary(
        end.status,
        float(loop.data.time),
        loop.error,
        loop.meas.tool_axis,
        np.array(loop.controller.goal),
        config.r,
        config.rate_hz,
        config.fixture_polytope(),
        realtime=pacer.figures(),
        orientation=None
        if loop.orientation is None
        else recorder.summary.orientation_figures(
            loop.orientation, config.orientation_tolerance_deg, loop.orientation_error_deg, loop.error
        ),
    )
    figures = _summary_figures(summary, ending, goal, reader.lines, errors.count, state.lines, writer.dropped)
    print(json.dumps({"summary": figures}) if args.json else _summary_text(figures), file=sys.stderr, flush=True)
    return 0


def _summary_figures(
    summary: RunSummary, ending: Ending, goal: StreamGoal, lines: int, errors: int, states: int, dropped: int
) -> dict[str, object]:
    """The summary line's figures (docs/serve.md)."""
    realtime = summary.realtime or {}
    return {
        "status": summary.status,
        "ended_by": ending.cause,
        "ticks": summary.ticks,
        "sim_time_s": summary.sim_time_s,
        "wall_time_s": realtime.get("wall_time_s"),
        "paced": realtime.get("paced"),
        "lateness_p99_s": realtime.get("lateness_p99_s"),
        "lateness_max_s": realtime.get("lateness_max_s"),
        "deadline_misses": realtime.get("deadline_misses"),
        "dropped_slots": realtime.get("dropped_slots"),
        "lines_read": lines,
        "commands": goal.commands,
        "jumps": goal.jumps,
        "errors": errors,
        "state_lines": states,
        "state_lines_dropped": dropped,
        "final_error_m": summary.final_error_m,
        "min_limit_margin_rad": summary.min_limit_margin_rad,
        "max_speed_ratio": summary.max_speed_ratio,
        "holds": summary.holds,
        "holds_by_reason": summary.holds_by_reason,
        "fixture_slack_ticks": summary.fixture_slack_ticks,
        **(
            {"final_orientation_error_deg": summary.final_orientation_error_deg}
            if summary.final_orientation_error_deg is not None
            else {}
        ),
    }


def _summary_text(f: dict[str, object]) -> str:
    """The summary line for a person (``--json``: the figures as a JSON object)."""
    wall, p99 = f["wall_time_s"], f["lateness_p99_s"]
    assert isinstance(wall, float) and isinstance(p99, float)
    return (
        f"iiwa-mj serve: {f['status']} ({f['ended_by']}) after {f['ticks']} ticks, {f['sim_time_s']:.3f} s simulated "
        f"in {wall:.3f} s wall; lateness p99 {1e6 * p99:.1f} us, {f['deadline_misses']} deadline misses; "
        f"{f['commands']} commands taken, {f['errors']} errors; {f['state_lines']} state lines "
        f"({f['state_lines_dropped']} dropped); min joint-limit margin {f['min_limit_margin_rad']:.4f} rad, "
        f"max speed ratio {f['max_speed_ratio']:.4f}, {f['holds']} held ticks"
    )
