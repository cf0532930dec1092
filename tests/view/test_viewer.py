"""``iiwa-mj view`` for real: the viewer opened under Xvfb follows a scripted drag, shows the arm, exits by itself.

Each run is a child process under ``xvfb-run`` (a virtual X display with
Mesa's GLX): the viewer's GLFW window, the loop paced to the wall clock and
the drag are the real ones. One drag comes through the library's test hook
(``view_config(..., script=)``), which sets the viewer's perturbation as a
Ctrl + right-drag does, to a known end (the normal command line has no way
to it); another is a Ctrl + right-drag sent to the X server as key and mouse
events (XTEST), as a user's. No pacing figure is asserted: that is
docs/viewer.md's.
"""

from __future__ import annotations

import json
import os
import random
import shutil
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from iiwa_mj.view.live import NO_DISPLAY

XVFB_RUN = shutil.which("xvfb-run")
needs_xvfb = pytest.mark.skipif(
    XVFB_RUN is None, reason="xvfb-run is not installed (apt-get install xvfb xauth; .ci/run installs it)"
)

SCREEN = "-screen 0 1280x800x24"
"""Xvfb's screen: the viewer's window takes two thirds of it, at its top left."""

DRAG_S = (0.2, 3.2)
"""The scripted drag's start and end [s]: 3 s, from the tip's start 15 cm across and 10 cm up, at rest at both ends."""
DRAG_M = (0.0, 0.15, 0.10)

DRIVER = textwrap.dedent(
    """
    import json, os, sys
    import numpy as np
    from PIL import ImageGrab
    from iiwa_mj.cli import view
    from iiwa_mj.cli.main import build_parser

    out = sys.argv[1]
    t0, t1 = float(sys.argv[2]), float(sys.argv[3])
    args = build_parser().parse_args(["view", "--max-time", sys.argv[4], "--json"])
    config = view.config_from_args(args)
    start = np.array(config.goal)
    end = start + np.array([float(x) for x in sys.argv[5:8]])
    with open(os.path.join(out, "drag.json"), "w") as f:
        json.dump({"start": start.tolist(), "end": end.tolist()}, f)
    shots = []

    def drag(t):
        if t >= t1 + 0.2 and not shots:  # the window as it is, the drag over
            shots.append(ImageGrab.grab(xdisplay=os.environ["DISPLAY"]))
            shots[0].save(os.path.join(out, "screen.png"))
        if t > t1 + 0.1:
            return None  # let go, after a few frames held at the end
        s = min(max((t - t0) / (t1 - t0), 0.0), 1.0)
        return start + (3 * s * s - 2 * s ** 3) * (end - start)

    sys.exit(view.view_config(config, max_time_s=args.max_time, as_json=True, script=drag))
    """
)


X_EVENTS = textwrap.dedent(
    """
    import ctypes, ctypes.util, os, sys, threading, time
    from PIL import ImageGrab
    from iiwa_mj.cli import view
    from iiwa_mj.cli.main import build_parser

    c_void_p, c_ulong, c_int, c_uint = ctypes.c_void_p, ctypes.c_ulong, ctypes.c_int, ctypes.c_uint
    x11 = ctypes.CDLL(ctypes.util.find_library("X11"))
    xtst = ctypes.CDLL(ctypes.util.find_library("Xtst"))
    x11.XOpenDisplay.restype = c_void_p
    x11.XOpenDisplay.argtypes = [ctypes.c_char_p]
    x11.XStringToKeysym.restype = c_ulong
    x11.XStringToKeysym.argtypes = [ctypes.c_char_p]
    x11.XKeysymToKeycode.restype = ctypes.c_ubyte
    x11.XKeysymToKeycode.argtypes = [c_void_p, c_ulong]
    x11.XDefaultRootWindow.restype = c_ulong
    x11.XDefaultRootWindow.argtypes = [c_void_p]
    x11.XInternAtom.restype = c_ulong
    x11.XInternAtom.argtypes = [c_void_p, ctypes.c_char_p, c_int]
    x11.XQueryTree.argtypes = [c_void_p, c_ulong] + [ctypes.POINTER(c_ulong)] * 2 + [
        ctypes.POINTER(ctypes.POINTER(c_ulong)), ctypes.POINTER(c_uint)]
    x11.XFlush.argtypes = x11.XCloseDisplay.argtypes = [c_void_p]
    xtst.XTestFakeKeyEvent.argtypes = [c_void_p, c_uint, c_int, c_ulong]
    xtst.XTestFakeButtonEvent.argtypes = [c_void_p, c_uint, c_int, c_ulong]
    xtst.XTestFakeMotionEvent.argtypes = [c_void_p, c_int, c_int, c_int, c_ulong]

    class ClientMessage(ctypes.Structure):
        _fields_ = [("type", c_int), ("serial", c_ulong), ("send_event", c_int), ("display", c_void_p),
                    ("window", c_ulong), ("message_type", c_ulong), ("format", c_int), ("data", ctypes.c_long * 5)]

    class Event(ctypes.Union):
        _fields_ = [("xclient", ClientMessage), ("pad", ctypes.c_long * 24)]

    x11.XSendEvent.argtypes = [c_void_p, c_ulong, c_int, ctypes.c_long, ctypes.POINTER(Event)]

    def window_drawn():
        deadline = time.monotonic() + 60
        while ImageGrab.grab(xdisplay=os.environ["DISPLAY"]).getbbox() is None:  # all black: not drawn yet
            if time.monotonic() > deadline:
                raise SystemExit("the window never showed")
            time.sleep(0.2)
        time.sleep(0.5)

    def send(display, event, *args):
        event(display, *args, 0)
        x11.XFlush(display)

    def ctrl_right_drag():
        window_drawn()
        display = x11.XOpenDisplay(None)
        ctrl = x11.XKeysymToKeycode(display, x11.XStringToKeysym(b"Control_L"))
        x, y = 420, 260  # inside the window, which starts at the screen's top left
        send(display, xtst.XTestFakeMotionEvent, -1, x, y)
        time.sleep(0.3)
        send(display, xtst.XTestFakeKeyEvent, ctrl, 1)
        send(display, xtst.XTestFakeButtonEvent, 3, 1)  # the right button, Ctrl held
        time.sleep(0.3)
        for i in range(1, 61):  # 120 px right, 60 px up, over about 2 s
            send(display, xtst.XTestFakeMotionEvent, -1, x + 2 * i, y - i)
            time.sleep(0.03)
        time.sleep(0.3)
        send(display, xtst.XTestFakeButtonEvent, 3, 0)
        send(display, xtst.XTestFakeKeyEvent, ctrl, 0)
        x11.XCloseDisplay(display)
        print("dragged", file=sys.stderr)

    def close_window():
        window_drawn()
        time.sleep(1.0)
        display = x11.XOpenDisplay(None)
        root, parent, count = c_ulong(), c_ulong(), c_uint()
        children = ctypes.POINTER(c_ulong)()
        x11.XQueryTree(display, x11.XDefaultRootWindow(display), ctypes.byref(root), ctypes.byref(parent),
                       ctypes.byref(children), ctypes.byref(count))
        protocols = x11.XInternAtom(display, b"WM_PROTOCOLS", 0)
        delete = x11.XInternAtom(display, b"WM_DELETE_WINDOW", 0)
        for i in range(count.value):  # what a window manager sends when its close button is clicked
            event = Event()
            event.xclient.type, event.xclient.window = 33, children[i]  # ClientMessage
            event.xclient.message_type, event.xclient.format = protocols, 32
            event.xclient.data[0] = delete
            x11.XSendEvent(display, children[i], 0, 0, ctypes.byref(event))
        x11.XFlush(display)
        x11.XCloseDisplay(display)
        print("closed", file=sys.stderr)

    action = {"drag": ctrl_right_drag, "close": close_window}[sys.argv[1]]
    flags = ["view", "--json"] + (["--max-time", sys.argv[2]] if len(sys.argv) > 2 else [])
    args = build_parser().parse_args(flags)
    config = view.config_from_args(args)
    print("start", *config.goal, file=sys.stderr)
    threading.Thread(target=action, daemon=True).start()
    sys.exit(view.view_config(config, max_time_s=args.max_time, as_json=True))
    """
)
"""The user, through X: a Ctrl + right-drag (XTEST key and mouse events), or a click on a window manager's close
button (the WM_DELETE_WINDOW message it sends); the viewer reads them as a user's."""


def _under_xvfb(args: list[str], tmp_path: Path, *, screen: str = SCREEN) -> subprocess.CompletedProcess[str]:
    """Runs ``args`` under ``xvfb-run -a`` with ``screen``, on a display of its own, for at most 120 s.

    ``xvfb-run -a`` takes the first free display from 99 up, and two started at once can take the same
    one (the second's X server then fails): each run starts its search at a random number instead.
    """
    assert XVFB_RUN is not None
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    first = str(random.SystemRandom().randrange(100, 30_000))
    command = [XVFB_RUN, "-a", "-n", first, "-s", screen, *args]
    # A session of its own: on a timeout the X server goes too, not only xvfb-run.
    pipe = subprocess.PIPE
    with subprocess.Popen(
        command, stdout=pipe, stderr=pipe, text=True, env=env, cwd=tmp_path, start_new_session=True
    ) as child:
        try:
            stdout, stderr = child.communicate(timeout=120)
        except subprocess.TimeoutExpired:
            os.killpg(child.pid, signal.SIGKILL)
            child.communicate()
            raise
    return subprocess.CompletedProcess(command, child.returncode, stdout, stderr)


def _window(screenshot: Image.Image) -> np.ndarray:
    """The viewer's window in a screenshot of the whole screen (the bare root window around it is black)."""
    box = screenshot.convert("RGB").getbbox()
    assert box is not None, "the screen is all black: no window"
    return np.asarray(screenshot.convert("RGB").crop(box)).astype(int)


@needs_xvfb
def test_the_viewer_follows_a_scripted_drag_of_the_goal_and_its_window_shows_the_arm(tmp_path: Path) -> None:
    """Under xvfb-run the viewer opens, the tip follows a 3 s drag of the goal to its end, the run exits 0 by
    itself, and a screenshot of the window is the arm (its orange), not a blank frame."""
    max_time = "4"
    done = _under_xvfb(
        [sys.executable, "-c", DRIVER, str(tmp_path), *map(str, DRAG_S), max_time, *map(str, DRAG_M)], tmp_path
    )
    assert done.returncode == 0, done.stderr[-2000:]
    summary = json.loads(done.stdout.strip().splitlines()[-1])
    drag = json.loads((tmp_path / "drag.json").read_text())
    start, end = np.array(drag["start"]), np.array(drag["end"])
    assert summary["status"] == "time_limit" and summary["ticks"] == 2000  # 4 s at 500 Hz, then out by itself
    assert summary["frames"] >= 100  # synced at about 60 Hz, not every tick nor never
    np.testing.assert_allclose(summary["goal"], end, atol=1e-9)  # the marker went where it was dragged
    tip = np.array(summary["tip"])
    assert np.linalg.norm(tip - end) < 2e-3 and np.linalg.norm(tip - start) > 0.15  # the arm followed it there
    assert summary["goal_jumps"] == 0 and summary["held_ticks"] == 0
    window = _window(Image.open(tmp_path / "screen.png"))
    red, green, blue = window[..., 0], window[..., 1], window[..., 2]
    orange = (red > 170) & (green > 60) & (green < 170) & (blue < 90)  # the links' rgba 0.9 0.45 0.05, lit
    assert window.shape[0] > 300 and window.shape[1] > 500
    assert len(np.unique(window.reshape(-1, 3), axis=0)) > 500  # a rendered scene, not a cleared frame
    assert orange.sum() > 1000, f"{orange.sum()} orange pixels: the arm is not in the window"


@needs_xvfb
def test_a_ctrl_right_drag_in_the_window_moves_the_goal_and_the_arm_follows(tmp_path: Path) -> None:
    """Ctrl + right-drag sent to the window as X events moves the goal marker centimetres, and the tip ends on it."""
    done = _under_xvfb([sys.executable, "-c", X_EVENTS, "drag", "7"], tmp_path)
    assert done.returncode == 0, done.stderr[-2000:]
    assert "dragged" in done.stderr, done.stderr[-2000:]  # the events were sent while the window was up
    start_line = next(line for line in done.stderr.splitlines() if line.startswith("start "))
    start = np.array([float(x) for x in start_line.split()[1:]])
    summary = json.loads(done.stdout.strip().splitlines()[-1])
    goal, tip = np.array(summary["goal"]), np.array(summary["tip"])
    assert summary["status"] == "time_limit" and summary["resets_undone"] == 0
    assert np.linalg.norm(goal - start) > 0.05  # the drag moved the marker, and the goal with it
    assert np.linalg.norm(tip - goal) < 2e-3  # the arm followed it there


@needs_xvfb
def test_closing_the_window_ends_the_run_stopped_with_exit_0(tmp_path: Path) -> None:
    """A run with no --max-time goes on until its window is closed, then ends 'stopped' and exits 0 by itself."""
    done = _under_xvfb([sys.executable, "-c", X_EVENTS, "close"], tmp_path)
    assert done.returncode == 0, done.stderr[-2000:]
    assert "closed" in done.stderr
    summary = json.loads(done.stdout.strip().splitlines()[-1])
    assert summary["status"] == "stopped" and summary["ticks"] > 250  # it ran, paced, until the close
    assert summary["final_error_m"] < 1e-4  # at rest on its goal all along


@needs_xvfb
def test_iiwa_mj_view_runs_for_max_time_and_prints_one_line(tmp_path: Path) -> None:
    """`iiwa-mj view --max-time 1` under xvfb-run opens the viewer, runs 1 s paced and exits 0 with one line."""
    done = _under_xvfb([sys.executable, "-m", "iiwa_mj.cli", "view", "--max-time", "1"], tmp_path)
    assert done.returncode == 0, done.stderr[-2000:]
    lines = done.stdout.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("time_limit after 1.00 s (500 ticks"), lines
    assert "deadline misses" in lines[0] and "error 0.00 mm" in lines[0]  # the arm at rest on its goal


@needs_xvfb
def test_a_display_without_opengl_windows_is_one_line_and_exit_2(tmp_path: Path) -> None:
    """On an X display that cannot show OpenGL windows (Xvfb without GLX) the command exits 2 with one line."""
    done = _under_xvfb(
        [sys.executable, "-m", "iiwa_mj.cli", "view", "--max-time", "1"], tmp_path, screen=f"{SCREEN} -extension GLX"
    )
    assert done.returncode == 2 and done.stdout == ""
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("iiwa-mj: error: no window opens on display"), lines
    assert "GLX" in lines[0] and "xvfb-run" in lines[0]


def test_without_a_display_view_exits_2_with_one_line() -> None:
    """With neither DISPLAY nor WAYLAND_DISPLAY set, `iiwa-mj view` exits 2 with the one line that says what to do."""
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    done = subprocess.run(
        [sys.executable, "-m", "iiwa_mj.cli", "view", "--max-time", "1"],
        capture_output=True,
        text=True,
        timeout=60,
        env=env,
    )
    assert done.returncode == 2 and done.stdout == ""
    assert done.stderr.strip().splitlines() == [f"iiwa-mj: error: {NO_DISPLAY}"]
    assert "DISPLAY" in NO_DISPLAY and "xvfb-run" in NO_DISPLAY
