"""Choosing the GL backend: the probes, the fallback from EGL to OSMesa, and the error naming the packages."""

from __future__ import annotations

import ctypes.util
import os
import subprocess
import sys

import pytest

from iiwa_mj.view import gl as gl_module
from iiwa_mj.view.gl import GLBackendError, gl_backend
from tests.view.helpers import needs_gl


def test_no_backend_raises_gl_backend_error_naming_the_packages(monkeypatch: pytest.MonkeyPatch) -> None:
    """With MUJOCO_GL unset and every backend failing, the error names libegl1 and libosmesa6."""
    monkeypatch.delenv("MUJOCO_GL", raising=False)
    monkeypatch.setattr(gl_module, "_probe", lambda backend: f"{backend} is broken")
    gl_backend.cache_clear()
    try:
        with pytest.raises(GLBackendError) as info:
            gl_backend()
    finally:
        gl_backend.cache_clear()
    message = str(info.value)
    assert "egl is broken" in message and "osmesa is broken" in message
    assert "libegl1" in message and "libosmesa6" in message


def _run_unset(script: str, **env: str) -> str:
    """Runs ``script`` in a fresh Python with MUJOCO_GL and PYOPENGL_PLATFORM unset (plus ``env``); its stdout."""
    environ = dict(os.environ, **env)
    environ.pop("MUJOCO_GL", None)
    environ.pop("PYOPENGL_PLATFORM", None)
    done = subprocess.run([sys.executable, "-c", script], env=environ, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    return done.stdout


_FALLBACK_SCRIPT = """
import os
from iiwa_mj.view.gl import gl_backend
print(gl_backend(), os.environ["MUJOCO_GL"])
"""


@pytest.mark.skipif(ctypes.util.find_library("OSMesa") is None, reason="libOSMesa is not installed (libosmesa6)")
def test_broken_egl_falls_back_to_osmesa() -> None:
    """With EGL made unusable (no vendor library), the backend chosen is OSMesa."""
    assert _run_unset(_FALLBACK_SCRIPT, __EGL_VENDOR_LIBRARY_FILENAMES=os.devnull).split() == ["osmesa", "osmesa"]


_AHEAD_SCRIPT = """
import os
from iiwa_mj.view import gl
spawned = []
spawn = gl._spawn_probe
gl._spawn_probe = lambda backend: spawned.append(backend) or spawn(backend)
gl.start_gl_probe()
started = dict(gl._started_probes)
backend = gl.gl_backend()
print(",".join(started), ",".join(spawned), backend, os.environ["MUJOCO_GL"], len(gl._started_probes),
      started["egl"].returncode)
"""


@needs_gl
def test_a_probe_started_ahead_is_the_one_gl_backend_uses() -> None:
    """start_gl_probe launches the EGL probe; gl_backend waits for that child rather than starting another."""
    started, spawned, backend, chosen, left, code = _run_unset(_AHEAD_SCRIPT).split()
    assert started == "egl" and backend == chosen and left == "0"
    assert code != "None"  # the child started ahead was waited for, whichever backend won
    # EGL chosen: one child in all, the one started ahead; else OSMesa was probed after it.
    assert spawned == ("egl" if backend == "egl" else "egl,osmesa")


_LATE_SCRIPT = """
import os
from iiwa_mj.view import gl
gl.start_gl_probe()
child = gl._started_probes["egl"]
os.environ["MUJOCO_GL"] = "egl"
gl.gl_backend()
print(len(gl._started_probes), child.returncode is not None)
"""


@needs_gl
def test_a_probe_made_needless_by_mujoco_gl_is_ended() -> None:
    """MUJOCO_GL set after a probe started: gl_backend uses it and ends (and reaps) the probe at once."""
    assert _run_unset(_LATE_SCRIPT).split() == ["0", "True"]
