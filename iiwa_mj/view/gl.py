"""Choosing the off-screen OpenGL backend: ``MUJOCO_GL`` if set, else the first of EGL and OSMesa that works.

MuJoCo reads ``MUJOCO_GL`` once, when ``mujoco`` is first imported. A user who
sets it before starting Python gets that backend as mujoco chose it. Unset,
each backend is tried in a child process (a failed one can leave PyOpenGL
bound to its platform in this process), the first that renders a frame is
written to ``MUJOCO_GL``, and its context class is handed to
``mujoco.Renderer``: what setting ``MUJOCO_GL`` before the import would have
done. Errors name the system packages to install.
"""

from __future__ import annotations

import atexit
import functools
import importlib
import logging
import os
import subprocess
import sys

import mujoco

from iiwa_mj.errors import IiwaMjError

logger = logging.getLogger(__name__)

GL_BACKENDS: tuple[str, ...] = ("egl", "osmesa")
"""Off-screen backends tried, in order, when ``MUJOCO_GL`` is not set."""

GL_PACKAGES = {"egl": "libegl1 libgl1-mesa-dri libopengl0", "osmesa": "libosmesa6"}
"""Debian/Ubuntu packages that provide each backend (Mesa's software renderers work without a GPU)."""

_PROBE_SCRIPT = """
import mujoco
model = mujoco.MjModel.from_xml_string("<mujoco><worldbody><geom size='0.1'/></worldbody></mujoco>")
data = mujoco.MjData(model)
with mujoco.Renderer(model, 8, 8) as renderer:
    renderer.update_scene(data)
    renderer.render()
print("ok")
"""
_PROBE_TIMEOUT_S = 60.0


class GLBackendError(IiwaMjError):
    """No OpenGL backend for off-screen rendering could be started."""


def install_hint() -> str:
    """What to install (or set) for a backend to work: the end of every :class:`GLBackendError`'s message."""
    return (
        f"install Mesa's EGL (apt-get install {GL_PACKAGES['egl']}) or OSMesa "
        f"(apt-get install {GL_PACKAGES['osmesa']}), or set MUJOCO_GL to a backend that works here"
    )


_started_probes: dict[str, subprocess.Popen[str]] = {}
"""Probes started ahead by :func:`start_gl_probe`, by backend, not yet waited for."""


@atexit.register
def _reap_started_probes() -> None:
    """Ends the probes started ahead that nothing collected (a choice made without them, or a caller that failed)."""
    while _started_probes:
        _, child = _started_probes.popitem()
        child.kill()
        child.communicate()


def _spawn_probe(backend: str) -> subprocess.Popen[str]:
    env = dict(os.environ, MUJOCO_GL=backend)
    env.pop("PYOPENGL_PLATFORM", None)
    return subprocess.Popen(
        [sys.executable, "-c", _PROBE_SCRIPT],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _probe(backend: str) -> str | None:
    """Renders one tiny frame in a child process with ``MUJOCO_GL=backend``; None if it worked, else why not.

    A probe :func:`start_gl_probe` started is waited for rather than run again.
    """
    try:
        child = _started_probes.pop(backend, None) or _spawn_probe(backend)
    except OSError as err:
        return str(err)
    try:
        stdout, stderr = child.communicate(timeout=_PROBE_TIMEOUT_S)
    except subprocess.TimeoutExpired as err:
        child.kill()
        child.communicate()
        return str(err)
    except BaseException:  # Ctrl-C, say: leave no child behind
        child.kill()
        child.communicate()
        raise
    if child.returncode == 0 and stdout.strip().endswith("ok"):
        return None
    lines = [line for line in stderr.strip().splitlines() if line.strip()]
    return lines[-1] if lines else f"exit status {child.returncode}"


def start_gl_probe() -> None:
    """Starts probing the first off-screen backend in a child process and returns at once.

    The probe (about 0.4 s of another core) then overlaps whatever the caller
    does next, and :func:`gl_backend` only collects its answer. Does nothing
    when the backend is already chosen or ``MUJOCO_GL`` is set. Call it from
    one thread (the CLI's); a probe nothing collects is ended by
    :func:`gl_backend` or at exit.
    """
    if os.environ.get("MUJOCO_GL", "").strip() or gl_backend.cache_info().currsize:
        return
    backend = GL_BACKENDS[0]
    if backend not in _started_probes:
        try:
            _started_probes[backend] = _spawn_probe(backend)
        except OSError as err:  # gl_backend will try again and report it
            logger.debug("could not start the %s probe: %s", backend, err)


def _bind(backend: str) -> None:
    """Makes ``mujoco.Renderer`` create its contexts with ``backend``, as ``MUJOCO_GL`` at mujoco's import would have.

    Raises:
        GLBackendError: If ``PYOPENGL_PLATFORM`` names another platform, or
            the backend's context class does not load.
    """
    if backend not in GL_BACKENDS:
        return  # glfw, glx, cgl, wgl: mujoco's own import-time choice already follows MUJOCO_GL.
    platform = os.environ.get("PYOPENGL_PLATFORM", backend)
    if platform != backend:
        raise GLBackendError(
            f"MUJOCO_GL={backend} needs PYOPENGL_PLATFORM unset or {backend!r}, it is {platform!r} "
            "(PyOpenGL binds one platform a process)"
        )
    try:
        context_cls = importlib.import_module(f"mujoco.{backend}").GLContext
    except (ImportError, OSError, AttributeError) as err:
        raise GLBackendError(f"MUJOCO_GL={backend}: {err}; {install_hint()}") from err
    renderer_module = sys.modules[mujoco.Renderer.__module__]
    gl_context = getattr(renderer_module, "gl_context", None)
    if gl_context is None:
        logger.warning("mujoco.Renderer has no gl_context module; relying on MUJOCO_GL at mujoco's import")
        return
    if getattr(gl_context, "GLContext", None) is not context_cls:
        logger.debug("binding mujoco.Renderer to the %s context", backend)
        gl_context.GLContext = context_cls


@functools.lru_cache(maxsize=1)
def gl_backend() -> str:
    """Chooses the off-screen OpenGL backend once per process and makes MuJoCo use it.

    With ``MUJOCO_GL`` set by the user, that backend is used as it is. Unset,
    EGL and then OSMesa are each tried in a child process (about 0.5 s each),
    and the first that renders a frame is chosen and written to ``MUJOCO_GL``.

    Returns:
        The backend's name, as ``MUJOCO_GL`` spells it.

    Raises:
        GLBackendError: If neither backend works; the message names the
            packages to install.
    """
    requested = os.environ.get("MUJOCO_GL", "").strip().lower()
    if requested:
        _reap_started_probes()  # set after a probe started: that probe is not needed
        _bind(requested)
        logger.info("off-screen rendering with MUJOCO_GL=%s (set by the user)", requested)
        return requested
    failures = []
    for backend in GL_BACKENDS:
        why = _probe(backend)
        if why is None:
            _reap_started_probes()
            os.environ["MUJOCO_GL"] = backend
            _bind(backend)
            logger.info("off-screen rendering with MUJOCO_GL=%s", backend)
            return backend
        logger.debug("MUJOCO_GL=%s does not work here: %s", backend, why)
        failures.append(f"MUJOCO_GL={backend}: {why}")
    raise GLBackendError(f"no off-screen OpenGL backend works ({'; '.join(failures)}); {install_hint()}")
