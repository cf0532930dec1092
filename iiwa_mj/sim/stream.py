"""A goal streamed as JSON command lines (``iiwa-mj serve``): the commands, their checks, the source they move.

Two commands, one JSON object a line (UTF-8, at most ``MAX_LINE_BYTES``):

- ``{"goal": [x, y, z]}`` [m]: the goal goes there. A move larger than the
  fixture's radius is a jump (the controller's capture and the velocity
  filter start afresh there, at rest); a stream of smaller steps is followed,
  its velocity and acceleration estimated by
  :class:`~iiwa_mj.sim.goals.MotionFilter` as :class:`~iiwa_mj.sim.goals.MocapGoal`
  estimates a dragged marker's. A goal still for ``MOCAP_SETTLE_S`` is at rest.
- ``{"velocity": [vx, vy, vz]}`` [m/s]: the goal moves at that speed from
  where it is until the command is ``timeout_s`` old (it is live), unless a
  newer command came; then it goes stale and the goal stops (MoveIt Servo's
  stale command). The goal's speed follows the commanded one through a
  critically damped lag (0.1 s), not a step (:class:`StreamGoal`): it ends
  as far as the commands asked, ``p0 + v timeout_s`` for one command. Time is
  the loop's clock, simulated time, which is the wall clock's when the loop
  is paced.

- ``{"quat": [w, x, y, z]}`` or ``{"axis": [ax, ay, az]}``: a run started
  with a goal orientation (``--goal-quat`` or ``--goal-axis``) turns it there
  at once, at rest (normalised; of the run's kind, or refused when applied).
  A turn larger than the orientation cone's radius (1 deg) is a jump.

Every line is checked (:func:`parse_command`): exactly one of the keys,
three finite numbers, a goal within ``GOAL_REACH_FACTOR`` times the arm's reach
of its shoulder (as ``RunConfig`` checks ``--goal``), a speed within a cap (the
run's ``max_tip_speed``). A bad line becomes a :class:`CommandError` naming
what was wrong and what is accepted; nothing is clamped. A velocity command
that would carry the goal past the reach bound before it goes stale is
refused when it is applied.

The hand-over: :class:`CommandReader` reads and checks the lines in a daemon
thread and appends the commands to :class:`StreamGoal`'s deque (appends and
pops of a deque are atomic); the loop drains it at the start of each tick
(:meth:`StreamGoal.update`). A tick with nothing pending costs a length test.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import os
import threading
import time
from collections import deque
from collections.abc import Callable

import mujoco
import numpy as np

from iiwa_mj.arm.limits import GOAL_REACH_FACTOR, ArmLimits
from iiwa_mj.control.fixture import CAPTURE_RADIUS_M
from iiwa_mj.control.orientation import OrientationGoal
from iiwa_mj.sim.goals import DEFAULT_FILTER_BANDWIDTH, MOCAP_SETTLE_S, GoalSource, MotionFilter
from iiwa_mj.validation import finite_number

logger = logging.getLogger(__name__)

MAX_LINE_BYTES = 4096
"""Longest command line taken [bytes]: a command is under 100; a longer line is refused, read to its end."""

READ_BYTES = 65536
"""Bytes asked of each read of the stream."""

MAX_PENDING = 4096
"""Commands read but not yet applied at most: a reader ahead of the loop by this many waits for it."""

DEFAULT_COMMAND_TIMEOUT_S = 0.1
"""How long a velocity command moves the goal [s] (MoveIt Servo's ``incoming_command_timeout``)."""

MAX_COMMAND_TIMEOUT_S = 10.0
"""Longest accepted velocity command timeout [s]."""

REST_M = 1e-6
"""A goal whose velocity command went stale is at rest once what is left of its travel is under this [m]."""

STALE_SLACK_S = 1e-9
"""A velocity command is stale once its age is within this of the timeout [s]: simulated time is a sum of ticks,
and 0.1 s at 500 Hz sums to a hair under 0.1."""

_RAMPED = ("velocity", "stopping")
"""The modes in which the velocity lag moves the goal."""

COMMAND_KEYS = ("goal", "velocity", "quat", "axis")
"""The keys of a command; each line has exactly one."""

ACCEPTED = (
    'accepted: one JSON object a line, {"goal": [x, y, z]} [m] or {"velocity": [vx, vy, vz]} [m/s] '
    '(or, with a goal orientation, {"quat": [w, x, y, z]} or {"axis": [ax, ay, az]})'
)

GOAL, VELOCITY, STOPPING, HOLD = "goal", "velocity", "stopping", "hold"
QUAT, AXIS = "quat", "axis"
""":attr:`StreamGoal.mode`: following goal commands; moved by a live velocity command; coming to rest after one
went stale; at rest."""


@dataclasses.dataclass(frozen=True)
class Command:
    """A checked command.

    Attributes:
        kind: 'goal', 'velocity', 'quat' or 'axis'.
        vector: The goal [m] or the velocity [m/s], (3,); the quaternion (4,) or the axis (3,), normalised.
        line: Its line number on the stream, from 1.
    """

    kind: str
    vector: np.ndarray
    line: int


@dataclasses.dataclass(frozen=True)
class CommandError:
    """A line refused, or a command refused when applied.

    Attributes:
        line: Its line number on the stream, from 1.
        field: What was wrong: 'line' (too long, not UTF-8), 'json' (not JSON,
            a NaN, a repeated key), 'command' (not an object, keys), 'goal' or 'velocity'.
        detail: What was wrong and what is accepted.
        text: The line's start, as read (at most 80 characters).
    """

    line: int
    field: str
    detail: str
    text: str = ""

    def to_dict(self) -> dict[str, object]:
        """The error as JSON-ready builtins: ``error`` (field and detail), ``field``, ``line``, ``text``."""
        return {"error": f"{self.field}: {self.detail}", "field": self.field, "line": self.line, "text": self.text}


@dataclasses.dataclass(frozen=True)
class CommandLimits:
    """What a command is checked against.

    Attributes:
        shoulder: The arm's shoulder [m], (3,).
        farthest_m: How far from it a goal may lie [m] (``ArmLimits.farthest_goal_m``).
        max_speed: The fastest velocity command [m/s].
    """

    shoulder: tuple[float, float, float]
    farthest_m: float
    max_speed: float

    @classmethod
    def of(cls, limits: ArmLimits, tip_offset: object, max_speed: float) -> CommandLimits:
        """The limits of an arm with this tool, the speed capped at ``max_speed`` [m/s]."""
        x, y, z = (float(v) for v in limits.shoulder)
        return cls((x, y, z), limits.farthest_goal_m(tip_offset), float(max_speed))

    def beyond(self, point: np.ndarray) -> float:
        """How far ``point`` is from the shoulder [m], or -1 when it is within ``farthest_m``."""
        distance = math.dist(point.tolist(), self.shoulder)  # scaled: no overflow for huge points
        return -1.0 if distance <= self.farthest_m else distance

    def reach_text(self) -> str:
        """The accepted region, as errors say it."""
        return f"within {self.farthest_m:.4g} m of the arm's shoulder {[round(x, 4) for x in self.shoulder]}"


class _RefusedError(ValueError):
    """A JSON constant (NaN, Infinity) or a repeated key: not a command's."""


def _no_constant(name: str) -> float:
    raise _RefusedError(f"{name} is not a finite number")


def _unique_keys(pairs: list[tuple[str, object]]) -> dict[str, object]:
    seen: dict[str, object] = {}
    for key, value in pairs:
        if key in seen:
            raise _RefusedError(f"the key {key!r} is repeated")
        seen[key] = value
    return seen


def _vector(value: object, field: str, unit: str, size: int = 3) -> np.ndarray | str:
    """``value`` as ``size`` finite floats, or what is wrong with it."""
    accepted = f"accepted: a list of {size} finite numbers" + (f" [{unit}]" if unit else "")
    if not isinstance(value, list):
        return f"expected a list of {size} numbers, got {_json_kind(value)}; {accepted}"
    if len(value) != size:
        return f"expected {size} numbers, got {len(value)}; {accepted}"
    for i, x in enumerate(value):
        if isinstance(x, bool) or not isinstance(x, int | float):
            return f"entry {i} is {_json_kind(x)}, not a number; {accepted}"
        try:
            number = float(x)
        except OverflowError:
            return f"entry {i} is too large for a float; {accepted}"
        if not math.isfinite(number):  # 1e400 reads as inf
            return f"entry {i} is {number}, not a finite number; {accepted}"
    return np.array(value, dtype=float)


def _json_kind(value: object) -> str:
    names = {dict: "an object", list: "a list", str: "a string", bool: "a boolean", type(None): "null"}
    return names.get(type(value), "a number")


def parse_command(raw: bytes, line: int, limits: CommandLimits) -> Command | CommandError | None:
    """One line read from the stream, checked (module docstring).

    Args:
        raw: The line's bytes, with or without its newline.
        line: Its line number, from 1.
        limits: What a goal and a velocity are checked against.

    Returns:
        The command; a :class:`CommandError` naming what is wrong; None for a blank line (ignored).
    """
    try:
        text = raw.decode("utf-8").strip()
    except UnicodeDecodeError as err:
        return CommandError(line, "line", f"not UTF-8 text (byte {err.start}); {ACCEPTED}", repr(raw[:60]))
    if not text:
        return None

    def refuse(field: str, detail: str) -> CommandError:
        return CommandError(line, field, detail, text[:80])

    try:
        obj = json.loads(text, parse_constant=_no_constant, object_pairs_hook=_unique_keys)
    except _RefusedError as err:
        return refuse("json", f"{err}; {ACCEPTED}")
    except json.JSONDecodeError as err:
        return refuse("json", f"not JSON ({err.msg} at column {err.colno}); {ACCEPTED}")
    except (RecursionError, ValueError) as err:  # nesting too deep; an integer of too many digits
        return refuse("json", f"not a command ({type(err).__name__}); {ACCEPTED}")
    if not isinstance(obj, dict):
        return refuse("command", f"{_json_kind(obj)}, not an object; {ACCEPTED}")
    unknown = sorted(set(obj) - set(COMMAND_KEYS))
    if unknown:
        return refuse("command", f"unknown key(s) {unknown}; accepted: exactly one of {list(COMMAND_KEYS)}")
    if len(obj) != 1:
        what = "no key" if not obj else f"both {list(COMMAND_KEYS)}"
        return refuse("command", f"{what}; accepted: exactly one of {list(COMMAND_KEYS)} a line")
    kind, value = next(iter(obj.items()))
    if kind in (QUAT, AXIS):
        turn = _vector(value, kind, "", 4 if kind == QUAT else 3)
        if isinstance(turn, str):
            return refuse(kind, turn)
        if not float(np.linalg.norm(turn)) > 1e-9:
            return refuse(kind, f"{turn.tolist()} is zero; accepted: a direction, not all zero (normalised here)")
        return Command(kind, turn / np.linalg.norm(turn), line)
    vector = _vector(value, kind, "m" if kind == GOAL else "m/s")
    if isinstance(vector, str):
        return refuse(kind, vector)
    if kind == GOAL:
        distance = limits.beyond(vector)
        if distance >= 0.0:
            return refuse(
                kind,
                f"{vector.tolist()} is {distance:.4g} m from the arm's shoulder, over {GOAL_REACH_FACTOR:g} times "
                f"its reach; accepted: a goal {limits.reach_text()} (metres, not millimetres)",
            )
    else:
        speed = math.hypot(*vector.tolist())
        if speed > limits.max_speed:
            return refuse(kind, f"{speed:.4g} m/s is too fast; accepted: a speed of at most {limits.max_speed:g} m/s")
    return Command(kind, vector, line)


class StreamGoal(GoalSource):
    """The goal the commands move (module docstring), read by the loop every tick.

    A velocity command does not step the goal's speed: a step from rest
    would put the tube ``tau v`` ahead of a tip captured at rest, farther than
    one tick can close (measured: every tick then held by OSQP, the arm
    frozen). The goal's velocity follows the commanded one, ``u`` (the
    command's while it is live, 0 once stale), through a critically damped
    second-order lag with its poles at ``-w`` (``w = ramp_bandwidth``),

        v'' = w^2 (u - v) - 2 w v',    a = v',    p' = v,

    stepped exactly for ``u`` constant over each tick: ``v`` and ``a`` are
    continuous and the tip keeps up (0.05 to 0.5 m/s: within the 3 mm tube,
    no held tick). Its DC gain is 1, so the goal travels exactly as far as
    the commands ask, ``sum u_i T_i`` (``T_i`` the time each was live), only
    later, by about ``2 / w`` (0.1 s): one command of ``v`` leaves it at rest at
    ``p0 + v timeout_s``. Once stale, the goal is at rest when what is left of
    its travel, ``2 v / w + a / w^2``, is under ``REST_M``: it is put at that
    end point, at rest (about 0.5 s after the command went stale).

    The reader thread calls :meth:`push` and :meth:`push_end`; everything else
    runs on the loop's thread, at :meth:`update`.

    Args:
        position: The start goal [m] (checked as any goal source's).
        limits: What an applied velocity command is checked against.
        timeout_s: How long a velocity command is live [s], in (0, ``MAX_COMMAND_TIMEOUT_S``].
        bandwidth: The goal commands' velocity filter's bandwidth [rad/s] (:class:`MotionFilter`).
        ramp_bandwidth: ``w`` of the velocity commands' lag [rad/s].
        jump_m: A goal command moving the goal farther is a jump [m] (the fixture's radius).
        on_refused: Told of a velocity command refused when applied (on the loop's thread).

    Raises:
        InvalidInputError: If ``position`` is not a goal, or ``timeout_s`` is out of range
            (field 'command_timeout').
    """

    static = False

    def __init__(
        self,
        position: object,
        limits: CommandLimits,
        timeout_s: float = DEFAULT_COMMAND_TIMEOUT_S,
        bandwidth: float = DEFAULT_FILTER_BANDWIDTH,
        ramp_bandwidth: float = DEFAULT_FILTER_BANDWIDTH,
        jump_m: float = CAPTURE_RADIUS_M,
        on_refused: Callable[[CommandError], None] | None = None,
    ) -> None:
        super().__init__(position)
        self.limits = limits
        self.timeout_s = finite_number(
            timeout_s, "command_timeout", minimum=0.0, strict=True, maximum=MAX_COMMAND_TIMEOUT_S, unit="s"
        )
        self.ramp_bandwidth = finite_number(ramp_bandwidth, "ramp_bandwidth", minimum=0.0, strict=True, unit="rad/s")
        self.jump_m = finite_number(jump_m, "jump_m", minimum=0.0, strict=True, unit="m")
        self.filter = MotionFilter(self.position, bandwidth)
        self._on_refused = on_refused
        self._pending: deque[Command | None] = deque()
        self.mode = HOLD
        """'goal' (following goal commands), 'velocity' (moved by a live velocity command), 'stopping' (coming to
        rest after one went stale) or 'hold' (at rest)."""
        self.commands = 0
        """Commands applied so far."""
        self.jumps = 0
        """Goal commands that were jumps."""
        self.ended = False
        """The stream ended (EOF) and every command before its end is applied: the loop may stop."""
        self._u = (0.0, 0.0, 0.0)  # the commanded velocity now [m/s]
        self._t_command = 0.0  # when the last command that moved the goal was applied [s]
        self._t_state = 0.0  # the time the goal's motion state is at [s]
        self._ramp_h = -1.0  # the tick length the ramp's coefficients are for [s]
        self._ramp_k = (0.0, 0.0, 0.0, 0.0)

    @property
    def settled(self) -> bool:
        return self.mode == HOLD

    # --- the reader's side ------------------------------------------------------------------------

    def push(self, command: Command) -> None:
        """Hands a checked command to the loop (thread-safe); waits while ``MAX_PENDING`` are pending."""
        while len(self._pending) >= MAX_PENDING:
            time.sleep(1e-3)
        self._pending.append(command)

    def push_end(self) -> None:
        """Marks the stream's end, after its last command (thread-safe)."""
        self._pending.append(None)

    # --- the loop's side --------------------------------------------------------------------------

    def start(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        self._t_state = self._t_command = float(data.time)

    def update(self, tick: int, t: float) -> bool:
        """Carries the goal's motion to time ``t`` [s] and applies the commands pending; True when it moved or
        came to rest."""
        moved = self.mode != HOLD
        if self.mode in _RAMPED:
            self._ramp(t - self._t_state)
        pending = self._pending
        while pending and not self.ended:
            command = pending.popleft()
            if command is None:
                self.ended = True
            elif command.kind == GOAL:
                moved = self._take_goal(command.vector, t) or moved
            elif command.kind in (QUAT, AXIS):
                moved = self._take_orientation(command) or moved
            else:
                moved = self._take_velocity(command, t) or moved
        mode = self.mode
        if mode == GOAL:
            h = t - self._t_state
            if h > 0.0:
                self.filter.step(self.position, h)
            if t - self._t_command >= MOCAP_SETTLE_S:
                self._rest()
            else:
                self.velocity[:] = self.filter.velocity
                self.acceleration[:] = self.filter.acceleration
        elif mode == VELOCITY and t - self._t_command >= self.timeout_s - STALE_SLACK_S:
            self.mode, self._u = STOPPING, (0.0, 0.0, 0.0)  # stale: the goal comes to rest
        if self.mode == STOPPING:
            self._rest_when_still()
        self._t_state = t
        return moved

    def _take_goal(self, target: np.ndarray, t: float) -> bool:
        """Moves the goal to ``target``; False when it is there already (at rest, or following: no change)."""
        self.commands += 1
        d = target - self.position
        step = math.sqrt(d.dot(d))
        if step == 0.0 and self.mode not in _RAMPED:
            return False
        f = self.filter
        if step > self.jump_m:
            f.reset(target)
            self.jumps += 1
        elif self.mode != GOAL:  # from rest, or moving at a velocity command: the filter starts there, now
            f.reset(self.position)
            f.velocity[:] = self.velocity
            f.acceleration[:] = self.acceleration
        if self.mode != GOAL or step > self.jump_m:
            self._t_state = t  # the filter's state is now's
        self.position[:] = target
        self.velocity[:] = f.velocity
        self.acceleration[:] = f.acceleration
        self._u = (0.0, 0.0, 0.0)
        self.mode, self._t_command = GOAL, t
        return True

    def _take_orientation(self, command: Command) -> bool:
        """Turns the goal orientation at once (at rest: no filter), if the run's goal is of that kind."""
        orientation = self.orientation
        wanted = "pose" if command.kind == QUAT else "axis"
        if orientation is None or orientation.kind != wanted:
            if self._on_refused is not None:
                have = "no goal orientation" if orientation is None else f"a {orientation.kind!r} goal"
                flag = "--goal-quat" if wanted == "pose" else "--goal-axis"
                self._on_refused(
                    CommandError(
                        command.line,
                        command.kind,
                        f"a run with {have} takes no {command.kind!r}; accepted: one started with {flag}",
                    )
                )
            return False
        self.commands += 1
        if wanted == "pose":
            self.orientation = OrientationGoal.pose(command.vector)
        else:
            self.orientation = OrientationGoal.tool_axis(command.vector)
        return True

    def _take_velocity(self, command: Command, t: float) -> bool:
        """Makes ``command`` the live one, unless the goal would be carried past the reach bound."""
        v = command.vector
        # Where the goal ends if nothing else comes: where it is headed now, then v for the timeout.
        w = self.ramp_bandwidth
        end = self.position + (2.0 / w) * self.velocity + self.acceleration / (w * w) + v * self.timeout_s
        distance = self.limits.beyond(end)
        if distance >= 0.0:
            if self._on_refused is not None:
                self._on_refused(
                    CommandError(
                        command.line,
                        VELOCITY,
                        f"{v.tolist()} m/s for {self.timeout_s:g} s would carry the goal to "
                        f"{np.round(end, 4).tolist()}, {distance:.4g} m from the shoulder; accepted: a goal "
                        f"{self.limits.reach_text()}",
                    )
                )
            return False
        if self.mode == GOAL:
            self._t_state = t  # the ramp starts from the goal as it is now, at the filter's speed
        self._u = tuple(v.tolist())
        self.mode, self._t_command = VELOCITY, t
        self.commands += 1
        return True

    def _ramp(self, h: float) -> None:
        """Steps the velocity lag ``h`` [s] with the commanded velocity constant (the exact solution, class
        docstring): with ``e = v - u`` and ``c = a + w e``, ``v(h) = u + (e + c h) E``, ``a(h) = (a - w c h) E``,
        ``p(h) = p + u h + e (1 - E) / w + c ((1 - E) / w^2 - h E / w)``, ``E = exp(-w h)``."""
        if h <= 0.0:
            return
        w = self.ramp_bandwidth
        if h != self._ramp_h:
            big_e = math.exp(-w * h)
            self._ramp_h = h
            self._ramp_k = (big_e, (1.0 - big_e) / w, (1.0 - big_e) / (w * w) - h * big_e / w, w * h)
        big_e, k_e, k_c, wh = self._ramp_k
        p, v, a = self.position, self.velocity, self.acceleration
        for i, u in enumerate(self._u):
            e = v[i] - u
            c = a[i] + w * e
            p[i] += u * h + k_e * e + k_c * c
            v[i] = u + (e + c * h) * big_e
            a[i] = (a[i] - wh * c) * big_e

    def _rest_when_still(self) -> None:
        """Puts the goal at rest at the end of its travel once what is left of it is under ``REST_M``."""
        w = self.ramp_bandwidth
        left = (2.0 / w) * self.velocity + self.acceleration / (w * w)
        if math.sqrt(left.dot(left)) < REST_M:
            self.position += left
            self._rest()

    def _rest(self) -> None:
        self.velocity[:] = 0.0
        self.acceleration[:] = 0.0
        self.filter.reset(self.position)
        self.mode = HOLD


class CommandReader:
    """Reads command lines from a file descriptor in a daemon thread, checks them, and hands them to the goal.

    The lines are read with ``os.read`` and split here, not through a Python
    file object: a daemon thread blocked in a buffered read would hold the
    buffer's lock at interpreter shutdown. Each bad line is given to
    ``on_error`` (on the reader's thread); at the stream's end (EOF, or a read
    that fails) the goal is told, after the last command. A last line without
    its newline is taken as a line.

    Args:
        fd: Where the lines come from (0, standard input).
        goal: The goal the commands move.
        on_error: Told of each bad line.
    """

    def __init__(self, fd: int, goal: StreamGoal, on_error: Callable[[CommandError], None]) -> None:
        self._fd, self._goal, self._on_error = fd, goal, on_error
        self.lines = 0
        """Lines read so far."""
        self._thread = threading.Thread(target=self._run, name="iiwa-mj-commands", daemon=True)

    def start(self) -> None:
        """Starts reading."""
        self._thread.start()

    def _run(self) -> None:
        try:
            self._read()
        except OSError as err:  # the stream failed under us: its end
            logger.warning("command stream: %s; taken as its end", err)
        finally:
            self._goal.push_end()

    def _read(self) -> None:
        fd, partial, skipping = self._fd, bytearray(), False
        while chunk := os.read(fd, READ_BYTES):
            start = 0
            while (end := chunk.find(b"\n", start)) >= 0:
                piece, start = chunk[start:end], end + 1
                if skipping:  # the end of a long line, refused already
                    skipping = False
                elif partial:
                    partial += piece
                    self._line(bytes(partial))
                    partial.clear()
                else:
                    self._line(piece)
            if not skipping and start < len(chunk):
                partial += chunk[start:]
                if len(partial) > MAX_LINE_BYTES:  # refused now; the rest of it is read and dropped
                    self._line(bytes(partial))
                    partial.clear()
                    skipping = True
        if partial and not skipping:
            self._line(bytes(partial))

    def _line(self, raw: bytes) -> None:
        self.lines += 1
        if len(raw) > MAX_LINE_BYTES:
            error = CommandError(self.lines, "line", f"over {MAX_LINE_BYTES} bytes; {ACCEPTED}", repr(raw[:60]))
            self._on_error(error)
            return
        result = parse_command(raw, self.lines, self._goal.limits)
        if isinstance(result, Command):
            self._goal.push(result)
        elif result is not None:
            self._on_error(result)
