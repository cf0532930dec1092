"""The MuJoCo viewer on a live run: the goal marker dragged with Ctrl + right-drag, the arm following in real time.

:func:`view_live` runs the closed loop (:class:`~iiwa_mj.sim.loop.ClosedLoop`)
paced to the wall clock (:class:`~iiwa_mj.sim.realtime.Pacer`) with the goal
a :class:`~iiwa_mj.sim.goals.MocapGoal` on the model's goal marker, and shows
it in ``mujoco.viewer.launch_passive``. The fixture, the collision rows and
every limit are the run's as always; the stop rules do not end a live run
(it goes on until the window is closed or ``max_time_s``).

How the pieces meet (all in the loop's thread; the viewer's own thread only
renders its copy of the state):

- An observer syncs the viewer every ``rate / sync_hz`` ticks (about 60 Hz),
  after the tick wrote its command. ``Handle.sync`` copies the state to the
  viewer and applies the user's perturbation to the loop's ``MjData``: under
  Ctrl + right-drag of a mocap body it writes that body's ``mocap_pos``
  (``mjv_applyPerturbPose``); of an arm link, a spring force in
  ``xfrc_applied``, cleared at every sync. The goal marker is selected from
  the start, and again whenever nothing is, so a Ctrl + right-drag moves it
  without a double-click on a marker a few pixels wide.
- The mocap goal reads the marker at the next tick. The loop writes the goal
  back to the marker after each move (``ClosedLoop._goal_moved``); that is
  the position it read from the marker the same tick, so the write never
  undoes a drag: the only writer between two syncs is the loop, with the
  marker's own value.
- The trail and the goal sphere (for an orientation goal the goal frame
  too: x red, y green, z blue, only z for a tool-axis goal) are written
  under ``Handle.lock()`` (``Handle.sync`` takes the same lock itself, so it
  is called after). The
  trail is a ring of line segments kept in the viewer's ``user_scn`` itself:
  one segment is written a frame, whatever its length. The text overlay goes
  through a thread of its own (:class:`_TextPoster`): ``Handle.set_texts``
  waits for the viewer's next frame.
- The viewer's reset (Backspace, a keyframe) would reset the loop's state:
  it is undone at once (:meth:`_LiveView._sync`).
- A closed window (``Handle.is_running()`` False) sets ``pacer.halt``: the
  loop ends before its next tick, with status 'stopped'.

The overlay's deadline misses are the pacer's running count
(:attr:`~iiwa_mj.sim.realtime.Pacer.misses`), the same as the summary's
``realtime`` figures (:meth:`~iiwa_mj.sim.realtime.Pacer.figures`).

A display is needed: :func:`check_display` says why there is none, before
anything is opened (``mujoco.viewer`` opens a GLFW window; ``MUJOCO_GL``, the
off-screen backend of the renders, plays no part).
"""

from __future__ import annotations

import dataclasses
import logging
import math
import os
import threading
import time
from collections.abc import Callable
from types import ModuleType
from typing import Any

import mujoco
import numpy as np

from iiwa_mj.arm.model import ArmModel
from iiwa_mj.control.orientation import OrientationGoal
from iiwa_mj.control.solution import Solution, TickStatus
from iiwa_mj.errors import IiwaMjError, InvalidInputError
from iiwa_mj.sim.config import RunConfig
from iiwa_mj.sim.goals import GoalSource, MocapGoal
from iiwa_mj.sim.loop import ClosedLoop
from iiwa_mj.sim.realtime import Pacer
from iiwa_mj.sim.stop import distance_beyond_reach
from iiwa_mj.view.cameras import WORKSPACE_AZIMUTH_DEG, WORKSPACE_ELEVATION_DEG
from iiwa_mj.view.markers import (
    GOAL_FRAME_LENGTH_M,
    GOAL_FRAME_RADIUS_M,
    GOAL_MARKER_RADIUS_M,
    GOAL_RGBA,
    TRAIL_RGBA,
    TRAIL_TYPE,
    TRAIL_WIDTH_PX,
    add_frame,
    frame_axes,
)

logger = logging.getLogger(__name__)

SYNC_HZ = 60.0
"""How often the viewer is synced [Hz]: a frame of the screen's, not every tick."""

TRAIL_SEGMENTS = 300
"""The tip's trail keeps this many segments, one a frame: 5 s at 60 Hz."""

NO_DISPLAY = "no display: set DISPLAY (or WAYLAND_DISPLAY), or run it under xvfb-run (xvfb-run -a iiwa-mj view)"
"""The message when neither ``DISPLAY`` nor ``WAYLAND_DISPLAY`` is set."""

TEXT_PERIOD_S = 0.5
"""How often the text overlay is renewed [s] (:class:`_TextPoster`)."""

_FOREVER_TICKS = 10**15
"""The tick limit of a run that ends when its window closes: thousands of years at 1 kHz."""

_STATE = mujoco.mjtState.mjSTATE_INTEGRATION
"""The state a viewer's reset is undone with: everything the integration reads, the command and the marker included."""

_JOIN_S = 5.0
"""How long a closed viewer's thread is waited for [s]: its last frame swapped before the window goes."""

GoalScript = Callable[[float], "np.ndarray | None"]
"""A test hook: where a drag holds the goal marker [m], (3,), at a simulated time [s]; None: not dragged."""


class NoDisplayError(IiwaMjError):
    """No window can be opened: no display is set, or the one set cannot show an OpenGL window."""


@dataclasses.dataclass(frozen=True)
class LiveSummary:
    """How a live run went.

    Attributes:
        status: 'stopped' (the window closed, or halted from outside) or 'time_limit' (``max_time_s``).
        ticks: Control ticks run.
        sim_time_s: Simulated time at the end [s].
        final_error_m: The true tip's distance to the goal at the end [m].
        goal: The goal at the end [m], (3,).
        tip: The true tip at the end [m], (3,).
        frames: Times the viewer was synced.
        held_ticks: Ticks whose answer was refused (the last command held).
        goal_jumps: Moves of the marker larger than the fixture's radius in one tick (a mocap goal's).
        resets_undone: Resets of the simulation by the viewer (its Backspace) that were undone.
        realtime: The pacer's figures (:meth:`~iiwa_mj.sim.realtime.Pacer.figures`).
    """

    status: str
    ticks: int
    sim_time_s: float
    final_error_m: float
    goal: tuple[float, ...]
    tip: tuple[float, ...]
    frames: int
    held_ticks: int
    goal_jumps: int
    resets_undone: int
    realtime: dict[str, Any]

    def to_dict(self) -> dict[str, Any]:
        """The summary as plain JSON-ready values."""
        return dataclasses.asdict(self)


def check_display() -> ModuleType:
    """Checks that a viewer window can be opened here, and returns ``mujoco.viewer``.

    A display must be named (``DISPLAY`` or ``WAYLAND_DISPLAY``), ``mujoco.viewer``
    must import (it loads the GLFW library), and GLFW must open a hidden
    OpenGL window on the display: ``launch_passive`` itself, when it cannot,
    ends the process from its own thread, or waits for ever.

    Raises:
        NoDisplayError: If any of these fails; the message says what, and to set
            ``DISPLAY`` or run under ``xvfb-run``.
    """
    if not (os.environ.get("DISPLAY", "").strip() or os.environ.get("WAYLAND_DISPLAY", "").strip()):
        raise NoDisplayError(NO_DISPLAY)
    try:
        import mujoco.viewer as viewer  # the GLFW library is loaded here
    except (ImportError, OSError, RuntimeError) as err:
        raise NoDisplayError(f"the viewer cannot load GLFW ({err}); {NO_DISPLAY.split(': ', 1)[1]}") from err
    why = _window_fails()
    if why is not None:
        where = os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
        raise NoDisplayError(
            f"no window opens on display {where!r} ({why}); set DISPLAY to a display that shows OpenGL "
            "windows, or run it under xvfb-run (xvfb-run -a iiwa-mj view)"
        )
    return viewer


def _window_fails() -> str | None:
    """Opens and closes a hidden 16 x 16 GLFW window; None if that worked, else GLFW's reason."""
    import glfw  # mujoco.viewer's own dependency, importable once it is

    def reason(fallback: str) -> str:
        _, description = glfw.get_error()
        text = description.decode(errors="replace") if isinstance(description, bytes) else description
        return text.strip() if text else fallback

    reporting = glfw.ERROR_REPORTING
    glfw.ERROR_REPORTING = "ignore"  # read with get_error() instead of warnings on stderr
    try:
        if not glfw.init():
            return reason("GLFW could not start")
        glfw.window_hint(glfw.VISIBLE, glfw.FALSE)
        window = glfw.create_window(16, 16, "iiwa-mj probe", None, None)
        glfw.default_window_hints()
        if not window:
            return reason("GLFW could not open a window")
        glfw.destroy_window(window)
        return None
    finally:
        glfw.ERROR_REPORTING = reporting


def _spare_a_core() -> None:
    """Leaves the loop a core where Mesa renders the window on the CPU: ``LP_NUM_THREADS``, unless set, to cores - 1.

    Mesa's software rasteriser (llvmpipe, what Xvfb and a machine without a GPU give) draws with a
    thread a core, as fast as it can: on two cores it took both, and 5 to 20 % of the ticks missed their
    deadline against under 3 % with one thread (docs/viewer.md). It is read when the first OpenGL
    context of the process is made, so it is set before the probe window; a GPU's driver ignores it.
    """
    if "LP_NUM_THREADS" not in os.environ:
        os.environ["LP_NUM_THREADS"] = str(max(1, (os.cpu_count() or 2) - 1))


class _LiveView:
    """The observer that shows the loop in a passive viewer (module docstring)."""

    def __init__(
        self,
        viewer: ModuleType,
        *,
        sync_hz: float,
        select_goal: bool,
        script: GoalScript | None,
        orientation: OrientationGoal | None = None,
    ) -> None:
        self._viewer_module = viewer
        self._sync_hz = sync_hz
        self._select_goal = select_goal
        self._script = script
        self.handle: Any = None
        self._threads: list[threading.Thread] = []
        self._every = 1
        self._last_tip: np.ndarray | None = None
        self._segments = 0
        # The goal frame's matrix and the axes drawn of it, or None for a position goal.
        self._goal_frame = None if orientation is None else (orientation.matrix, frame_axes(orientation))
        self.frames = 0
        self.held = 0
        self._poster: _TextPoster | None = None
        self._state: np.ndarray | None = None
        self.resets_undone = 0

    # --- the observer ------------------------------------------------------------------------------

    def start(self, loop: ClosedLoop) -> None:
        """Opens the viewer on the loop's model and data, frames the arm, and selects the goal marker."""
        before = set(threading.enumerate())
        self.handle = handle = self._viewer_module.launch_passive(
            loop.model, loop.data, show_left_ui=False, show_right_ui=False
        )
        self._threads = [t for t in threading.enumerate() if t not in before]  # the window's, and its loader's
        self._every = max(1, round(loop.config.rate_hz / self._sync_hz))
        assert loop.pacer is not None  # view_live always paces
        with handle.lock():
            _frame_camera(handle.cam, loop)
            if self._select_goal:
                _select(handle.perturb, loop.arm.goal_body_id)
        self._poster = _TextPoster(handle)
        logger.info("viewer open, synced every %d ticks", self._every)

    def tick(self, loop: ClosedLoop, k: int, solution: Solution) -> None:
        """Counts holds; every ``rate / sync_hz`` ticks, draws and syncs a frame."""
        if solution.status != TickStatus.SOLVED:
            self.held += 1
        pacer = loop.pacer
        assert pacer is not None
        if k % self._every:
            return
        handle = self.handle
        if not handle.is_running():  # the window was closed
            pacer.halt = True
            return
        with handle.lock():
            if self._script is not None:
                _drag(handle.perturb, loop.arm.goal_body_id, self._script(float(loop.data.time)))
            if self._select_goal and not handle.perturb.select and not handle.perturb.active:
                _select(handle.perturb, loop.arm.goal_body_id)
            self._draw(handle.user_scn, loop)
        self._sync(handle, loop)
        if self._poster is not None:
            self._poster.post(_overlay(loop, pacer.misses, pacer.dropped_slots, self.held))
        self.frames += 1

    def _sync(self, handle: Any, loop: ClosedLoop) -> None:
        """Syncs the viewer, and undoes a reset of the simulation it made (its Backspace, a keyframe loaded).

        The passive viewer resets the ``MjData`` it shares with the loop
        (``mj_resetData``: the time back to 0, the command to 0, the marker to
        the model's place). A live run's time only goes on: the state from
        before the sync is put back (``mj_setState``, then ``mj_forward`` for
        the rest of the tick's physics).
        """
        model, data, state = loop.model, loop.data, self._state
        if state is None:
            state = self._state = np.empty(mujoco.mj_stateSize(model, _STATE))
        mujoco.mj_getState(model, data, state, _STATE)
        time_s = data.time
        handle.sync()
        if data.time < time_s:
            mujoco.mj_setState(model, data, state, _STATE)
            mujoco.mj_forward(model, data)
            self.resets_undone += 1
            logger.warning("the viewer reset the simulation at %.3f s: undone (a live run's time only goes on)", time_s)

    def finish(self, loop: ClosedLoop) -> None:
        """Closes the viewer (:meth:`close`)."""
        self.close()

    def close(self) -> None:
        """Closes the window and waits for the viewer's thread; idempotent."""
        handle, self.handle = self.handle, None
        if handle is None:
            return
        if self._poster is not None:
            self._poster.close()  # first: a text handed over while the window still renders
        handle.close()
        for thread in self._threads:
            thread.join(_JOIN_S)  # the last frame swapped before the process may exit (else an X error at exit)
            if thread.is_alive():
                logger.warning("the viewer's thread %s did not end within %.0f s", thread.name, _JOIN_S)

    # --- drawing -----------------------------------------------------------------------------------

    def _draw(self, scene: mujoco.MjvScene, loop: ClosedLoop) -> None:
        """The goal sphere in slot 0 (the goal frame's axes after it), then this frame's trail segment in its slot
        of the ring after them."""
        goal = loop.controller.goal  # type: ignore[union-attr]
        size = np.full(3, GOAL_MARKER_RADIUS_M)
        mujoco.mjv_initGeom(scene.geoms[0], mujoco.mjtGeom.mjGEOM_SPHERE, size, goal, np.eye(3).ravel(), GOAL_RGBA)
        base = 1
        if self._goal_frame is not None:
            matrix, axes = self._goal_frame
            if loop.orientation is not None:  # the goal as it is now: Ctrl + left-drag turns the marker
                matrix = loop.orientation.matrix
            scene.ngeom = base
            add_frame(scene, goal, matrix, GOAL_FRAME_LENGTH_M, GOAL_FRAME_RADIUS_M, axes)
            base = scene.ngeom
        tip, last = loop.true_tip, self._last_tip
        if last is None:
            self._last_tip = tip.copy()
        elif float(np.dot(tip - last, tip - last)) >= 1e-12:  # under 1 um: nothing to draw
            segments = min(TRAIL_SEGMENTS, scene.maxgeom - base)
            geom = scene.geoms[base + self._segments % segments]
            mujoco.mjv_initGeom(geom, TRAIL_TYPE, np.zeros(3), np.zeros(3), np.eye(3).ravel(), TRAIL_RGBA)
            mujoco.mjv_connector(geom, TRAIL_TYPE, TRAIL_WIDTH_PX, last, tip)
            self._segments += 1
            last[:] = tip
        scene.ngeom = base + min(self._segments, TRAIL_SEGMENTS, scene.maxgeom - base)


class _TextPoster:
    """Hands the overlay's texts to the viewer from a thread of its own, every ``TEXT_PERIOD_S``.

    ``Handle.set_texts`` waits (the GIL released) until the viewer has drawn the texts handed over
    before, a whole frame of its render thread: some 100 to 200 ms in software GL. The loop must not
    wait for that, nor call it under ``Handle.lock()``, which the render thread needs to draw (a
    deadlock). Handed over at most every half second, a text is nearly always drawn already when the
    next comes, so this thread seldom waits either: it asks only while the window is open, and is
    stopped before the viewer is closed.
    """

    def __init__(self, handle: Any, period_s: float = TEXT_PERIOD_S) -> None:
        self._handle = handle
        self._period_s = period_s
        self._texts: list[tuple[Any, Any, str, str]] | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="iiwa-mj overlay", daemon=True)
        self._thread.start()

    def post(self, texts: list[tuple[Any, Any, str, str]]) -> None:
        """Hands over the texts to show next, in place of any not passed on yet (a reference swap: no wait)."""
        self._texts = texts

    def _run(self) -> None:
        while not self._stop.wait(self._period_s):
            texts, self._texts = self._texts, None
            if texts is not None and self._handle.is_running():
                self._handle.set_texts(texts)

    def close(self) -> None:
        """Stops the thread and waits for it (within a frame of the viewer's); idempotent."""
        self._stop.set()
        self._thread.join(_JOIN_S)


def _drag(perturb: mujoco.MjvPerturb, body: int, position: np.ndarray | None) -> None:
    """The test hook's drag, as Ctrl + right-drag leaves the perturbation: the goal grabbed, its reference at
    ``position`` [m] (``Handle.sync`` then writes it to the marker, ``mjv_applyPerturbPose``); None lets go."""
    if position is None:
        perturb.active = 0
        return
    _select(perturb, body)
    perturb.refpos[:] = position
    perturb.refselpos[:] = position  # where the viewer draws the grab's line from (the mouse's point)
    perturb.active = int(mujoco.mjtPertBit.mjPERT_TRANSLATE)


def _select(perturb: mujoco.MjvPerturb, body: int) -> None:
    """Selects ``body`` for the viewer's perturbation, grabbed at its origin (where the goal is)."""
    if body > 0:
        perturb.select = body
        perturb.localpos[:] = 0.0


def _frame_camera(camera: mujoco.MjvCamera, loop: ClosedLoop) -> None:
    """A free camera from the renders' workspace direction on the arm and its goal (the user orbits it as usual).

    It looks at the middle of the shoulder and the goal from 1.7 times the arm's reach: the whole arm in
    view however it turns to reach.
    """
    arm = loop.arm
    camera.type = mujoco.mjtCamera.mjCAMERA_FREE
    camera.lookat[:] = 0.5 * (np.asarray(arm.shoulder) + loop.controller.goal)  # type: ignore[union-attr]
    camera.lookat[2] = max(float(camera.lookat[2]), 0.5 * float(arm.shoulder[2]))
    camera.distance = max(0.5, 1.7 * arm.reach_m)
    camera.azimuth = WORKSPACE_AZIMUTH_DEG
    camera.elevation = WORKSPACE_ELEVATION_DEG


def _status(loop: ClosedLoop) -> str:
    """What the tip is doing, in a few words, for the overlay."""
    controller, config = loop.controller, loop.config
    assert controller is not None
    if not loop.goal.settled:
        return "following the goal"
    if loop.error <= config.tolerance_m:
        return "at the goal"
    if controller.problem.captured:
        return "held within the fixture"
    if distance_beyond_reach(loop.arm, controller.goal) > 0.0:
        return "goal out of reach"
    return "reaching"


def _overlay(loop: ClosedLoop, misses: int, dropped: int, held: int) -> list[tuple[Any, Any, str, str]]:
    """The overlay's texts: the figures top left, the controls bottom left."""
    angle = () if loop.orientation is None else (("angle error", f"{loop.orientation_error_deg:.2f} deg"),)
    figures = (
        ("error", f"{1e3 * loop.error:.2f} mm"),
        *angle,
        ("status", _status(loop)),
        ("deadline misses", f"{misses} ({dropped} slots dropped)"),
        ("held ticks", str(held)),
        ("time", f"{loop.data.time:.1f} s"),
    )
    labels, values = "\n".join(k for k, _ in figures), "\n".join(v for _, v in figures)
    top = (mujoco.mjtFontScale.mjFONTSCALE_150, mujoco.mjtGridPos.mjGRID_TOPLEFT, labels, values)
    turn = "    Ctrl + left-drag: turn it" if loop.orientation is not None else ""
    hint = f"Ctrl + right-drag: move the red goal{turn}    Tab: the panels    close the window to stop"
    bottom = (mujoco.mjtFontScale.mjFONTSCALE_100, mujoco.mjtGridPos.mjGRID_BOTTOMLEFT, hint, "")
    return [top, bottom]


def view_live(
    config: RunConfig,
    arm: ArmModel | None = None,
    *,
    goal: GoalSource | None = None,
    max_time_s: float | None = None,
    pacer: Pacer | None = None,
    sync_hz: float = SYNC_HZ,
    script: GoalScript | None = None,
) -> LiveSummary:
    """Runs the loop in real time in the MuJoCo viewer, the goal following the marker the user drags.

    Args:
        config: The run: rate, controller, fixture, collision rows, arm, start pose; ``config.goal``
            is where the goal marker starts. Its ``max_time_s`` and ``realtime`` are not read.
        arm: ``config``'s arm, loaded with its tip offset and obstacles; loaded here if None. Its
            model is shown as it is (the loop's copy at its physics step).
        goal: The goal source; None: a :class:`~iiwa_mj.sim.goals.MocapGoal` on the goal marker,
            which the viewer drags. Another source (a trajectory's) moves the marker itself and
            is not dragged.
        max_time_s: The run ends after this much simulated time (paced: as much wall time) [s],
            after the end of a trajectory known ahead (``GoalSource.end_s``); None: when the
            window is closed.
        pacer: The pacer (one paced to ``config.rate_hz``, made here if None); setting its
            ``halt`` (a signal handler, say) ends the run before its next tick.
        sync_hz: How often the viewer is synced [Hz].
        script: A test hook, off by default: called at each frame with the simulated time, it
            drags the goal marker to where it returns, as Ctrl + right-drag does (the viewer's
            perturbation, applied at the frame's sync); None lets go.

    Returns:
        How the run went (:class:`LiveSummary`).

    Raises:
        NoDisplayError: If no window can be opened here (:func:`check_display`).
        InvalidInputError: If the start pose is outside the arm's limits, or ``max_time_s``
            or ``sync_hz`` is not a positive number.
        SimulationError: If MuJoCo warned or the state was not finite.
    """
    for name, value in (("max_time_s", max_time_s), ("sync_hz", sync_hz)):
        if value is not None and not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
            raise InvalidInputError(name, f"{value!r}; accepted: a finite number > 0")
    _spare_a_core()
    viewer = check_display()
    arm = config.arm_limits(config.load_arm() if arm is None else arm)
    if goal is None and arm.goal_mocap_id < 0:
        raise InvalidInputError("arm", "its model has no goal marker to drag; accepted: an arm loaded by iiwa_mj")
    source = goal if goal is not None else MocapGoal(arm.model.body(arm.goal_body_id).name)
    pacer = pacer if pacer is not None else Pacer(config.rate_hz)
    end_s = (source.end_s or 0.0) + (max_time_s if max_time_s is not None else math.inf)
    ticks = int(round(end_s * config.rate_hz)) if math.isfinite(end_s) else _FOREVER_TICKS
    live = _LiveView(
        viewer, sync_hz=sync_hz, select_goal=goal is None, script=script, orientation=config.orientation_goal()
    )
    loop = ClosedLoop(config, arm, source, (live,), stop=False, ticks=ticks, pacer=pacer)
    started = time.perf_counter()
    try:
        end = loop.run()
    finally:
        live.close()
    controller = loop.controller
    assert controller is not None  # set up by run()
    figures = pacer.figures()
    summary = LiveSummary(
        status=end.status,
        ticks=end.ticks,
        sim_time_s=float(loop.data.time),
        final_error_m=float(loop.error),
        goal=tuple(float(x) for x in controller.goal),
        tip=tuple(float(x) for x in loop.true_tip),
        frames=live.frames,
        held_ticks=live.held,
        goal_jumps=int(getattr(source, "jumps", 0)),
        resets_undone=live.resets_undone,
        realtime=figures,
    )
    logger.info(
        "live run %s after %d ticks (%.1f s wall): error %.3g m, %d deadline misses",
        end.status,
        end.ticks,
        time.perf_counter() - started,
        summary.final_error_m,
        figures["deadline_misses"],
    )
    return summary
