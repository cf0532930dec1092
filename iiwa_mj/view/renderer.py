"""Off-screen rendering of a recorded run: the arm, goal, tip trail, ellipsoid and a caption."""

from __future__ import annotations

import atexit
import copy
import dataclasses
import functools
import importlib
import logging
import os
import subprocess
import sys
from collections.abc import Sequence

import mujoco
import numpy as np
from PIL import Image, ImageDraw, ImageFont

from iiwa_mj.arm.model import WORKSPACE_CAMERA, ArmModel
from iiwa_mj.arm.sensor import Sensor
from iiwa_mj.errors import IiwaMjError
from iiwa_mj.sim.record import RunRecord
from iiwa_mj.view.metrics import Manipulability, RunMetrics, manipulability, run_metrics

logger = logging.getLogger(__name__)

GL_BACKENDS: tuple[str, ...] = ("egl", "osmesa")
"""Off-screen backends tried, in order, when ``MUJOCO_GL`` is not set."""

GL_PACKAGES = {"egl": "libegl1 libgl1-mesa-dri libopengl0", "osmesa": "libosmesa6"}
"""Debian/Ubuntu packages that provide each backend (Mesa's software renderers work without a GPU)."""

DEFAULT_WIDTH, DEFAULT_HEIGHT = 480, 360
"""Default frame size [px]."""

DEFAULT_CAMERA = WORKSPACE_CAMERA
"""The built-in iiwa scene's fixed camera framing the arm's workspace (any arm's: :func:`workspace_camera`)."""

WORKSPACE_AZIMUTH_DEG = 137.6
WORKSPACE_ELEVATION_DEG = -16.4
"""Heading and pitch of the iiwa scene's ``workspace`` camera's view [deg]: an
arm whose model has no camera is seen from the same direction."""

WORKSPACE_FILL = 0.85
"""The framed points reach at most this fraction of the frame's half-width and half-height."""

WORKSPACE_STATES = 5
"""Arm poses, spread over the run, whose geoms a free workspace camera frames."""

ELLIPSOID_SCALE_RAD = 0.25
"""Drawn linear ellipsoid: ``{Jp dq : |dq| <= 0.25 rad}``, the tip displacements [m] of joint steps of norm 0.25 rad."""

ANGULAR_ELLIPSOID_SCALE_M = 0.05
"""Drawn angular ellipsoid: 0.05 m per rad of tool rotation, for joint steps of norm 1 rad."""

SHADOW_SIZE_PX = 2048
"""Shadow map size [px] when shadows are asked for (the scene's 4096 costs more for no visible gain)."""

MAX_TRAIL_SEGMENTS = 150
"""The tip trail is drawn with at most this many line segments."""

TRAIL_TYPE = mujoco.mjtGeom.mjGEOM_LINE
"""GL lines: as many capsules would treble the frame time in software GL."""
TRAIL_WIDTH_PX = 3.0

LINEAR_RGBA = np.array([0.15, 0.4, 0.95, 0.35], dtype=np.float32)
ANGULAR_RGBA = np.array([0.95, 0.55, 0.1, 0.35], dtype=np.float32)
TRAIL_RGBA = np.array([0.1, 0.6, 0.3, 1.0], dtype=np.float32)
GOAL_RGBA = np.array([0.9, 0.05, 0.05, 0.7], dtype=np.float32)

GOAL_MARKER_RADIUS_M = 0.015
"""Radius of the red see-through sphere drawn around the goal [m]: the model's
own goal geoms (1.5 mm marker, 3 mm sphere) are under a pixel in the workspace view."""

GOAL_GEOM_GROUP = 5
"""Geom group the renderer's copy of the model moves the goal geoms into, so they can be hidden."""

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

    A child process, because a failed backend can leave PyOpenGL bound to its
    platform in this one, and the next backend could then not be tried. A
    probe :func:`start_gl_probe` started is waited for rather than run again.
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


def _install_hint() -> str:
    return (
        f"install Mesa's EGL (apt-get install {GL_PACKAGES['egl']}) or OSMesa "
        f"(apt-get install {GL_PACKAGES['osmesa']}), or set MUJOCO_GL to a backend that works here"
    )


def _bind(backend: str) -> None:
    """Makes ``mujoco.Renderer`` create its contexts with ``backend``.

    MuJoCo reads ``MUJOCO_GL`` once, when ``mujoco`` is first imported, and this
    package imports ``mujoco`` before any renderer exists; so the backend's
    context class is handed to the module ``mujoco.Renderer`` takes it from,
    which is what setting ``MUJOCO_GL`` before the import would have done.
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
        raise GLBackendError(f"MUJOCO_GL={backend}: {err}; {_install_hint()}") from err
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
    raise GLBackendError(f"no off-screen OpenGL backend works ({'; '.join(failures)}); {_install_hint()}")


@functools.lru_cache(maxsize=4)
def _caption_font(size_px: int) -> ImageFont.FreeTypeFont | ImageFont.ImageFont:
    # matplotlib's own copy of DejaVu Sans Mono: no system font needed.
    try:
        import matplotlib

        path = os.path.join(matplotlib.get_data_path(), "fonts", "ttf", "DejaVuSansMono.ttf")
        return ImageFont.truetype(path, size_px)
    except (ImportError, OSError):
        return ImageFont.load_default()


def burn_caption(frame: np.ndarray, text: str) -> None:
    """Writes ``text`` in white on a darkened band across the top of ``frame``, in place.

    Args:
        frame: RGB image, (H, W, 3) uint8.
        text: One line.
    """
    # DejaVu Sans Mono advances 0.6 em a character: shrink the font to fit the width.
    size_px = max(8, min(frame.shape[0] // 26, int(frame.shape[1] / (0.62 * max(len(text), 1) + 1))))
    band_px = min(frame.shape[0], int(size_px * 1.7))
    band = frame[:band_px]
    band[:] = (band.astype(np.uint16) * 2 // 5).astype(np.uint8)
    image = Image.fromarray(band)
    ImageDraw.Draw(image).text(
        (size_px // 2, (band_px - size_px) // 2 - 1), text, font=_caption_font(size_px), fill=(255, 255, 255)
    )
    band[:] = np.asarray(image)


def _format_mm(error_m: float) -> str:
    mm = error_m * 1e3
    if mm >= 100:
        return f"{mm:.0f}"
    if mm >= 10:
        return f"{mm:.1f}"
    return f"{mm:.2f}"


def _format_number(value: float) -> str:
    return "inf" if not np.isfinite(value) else f"{value:.2f}"


def close_up_camera(
    record: RunRecord,
    metrics: RunMetrics | None = None,
    ellipsoid_scale_rad: float = ELLIPSOID_SCALE_RAD,
    fovy_deg: float = 45.0,
) -> mujoco.MjvCamera:
    """A free camera on the tip's path, near enough that its ellipsoid is large in the frame.

    It looks at the centre of the box around the tip path and the goal, from
    outside the arm (from beyond the path, seen from the base, turned 40 deg),
    so the links are behind the tip rather than in front of it, 25 deg from
    above, and from a distance at which the box, grown by the largest drawn
    ellipsoid, fits.

    Args:
        record: The run.
        metrics: Its metrics (computed here if None).
        ellipsoid_scale_rad: The scale the ellipsoid is drawn with.
        fovy_deg: The free camera's vertical field of view (the model's
            ``visual/global/fovy``, 45 deg by default) [deg].

    Returns:
        The camera, for :meth:`RunRenderer.update_scene`.
    """
    points = np.vstack([record.tip, record.final_tip, record.goal])
    lo, hi = points.min(axis=0), points.max(axis=0)
    center = 0.5 * (lo + hi)
    metrics = metrics if metrics is not None else run_metrics(record)
    reach = float(metrics.linear.semi_axes[:, 0].max()) * ellipsoid_scale_rad if len(metrics.linear) else 0.1
    radius = 0.5 * float(np.linalg.norm(hi - lo)) + reach
    radial = center[:2]
    # MjvCamera's azimuth is the heading of its viewing direction: look back toward the base.
    heading = np.degrees(np.arctan2(-radial[1], -radial[0])) if np.linalg.norm(radial) > 1e-3 else 140.0
    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_FREE
    camera.lookat[:] = center
    camera.distance = max(0.3, 1.25 * radius / np.tan(np.radians(fovy_deg) / 2))
    camera.azimuth = heading + 40.0
    camera.elevation = -25.0
    return camera


def start_data(arm: ArmModel, data: mujoco.MjData) -> None:
    """Puts ``data`` in the state a run of ``arm`` starts the whole model from: its keyframe, else qpos0.

    The bodies a run does not drive (a free object, gripper fingers) are then
    where the run had them at its start; the arm joints are set per state.
    """
    if arm.keyframe is None:
        mujoco.mj_resetData(arm.model, data)
    else:
        mujoco.mj_resetDataKeyframe(arm.model, data, arm.keyframe)


def workspace_camera(
    arm: ArmModel, record: RunRecord, *, aspect: float = DEFAULT_WIDTH / DEFAULT_HEIGHT
) -> str | mujoco.MjvCamera:
    """The camera of the motion view and the stills: the model's own, else a free one that frames the run.

    With no camera in the model (``arm.camera`` None), a free camera looks
    from the iiwa workspace view's direction (:data:`WORKSPACE_AZIMUTH_DEG`,
    :data:`WORKSPACE_ELEVATION_DEG`) at the centre of a box around the arm's
    visible geoms (every body under the arm's root, gripper included) at a
    few poses of the run, the tip's path and the goal; and from the nearest
    distance at which all of them lie within :data:`WORKSPACE_FILL` of the
    frame's edges.

    Args:
        arm: The run's arm.
        record: The run.
        aspect: Frame width over height.

    Returns:
        The model camera's name, or the free camera, for :meth:`RunRenderer.update_scene`.
    """
    if arm.camera is not None:
        return arm.camera
    points = np.vstack([_arm_geom_corners(arm, record), record.tip, record.final_tip, record.goal])
    return _framing_camera(points, float(arm.model.vis.global_.fovy), aspect)


def _arm_geom_corners(arm: ArmModel, record: RunRecord) -> np.ndarray:
    """World corners of the bounding boxes of the arm's visible geoms at a few of the run's poses, (k, 3)."""
    model = arm.model
    root = int(model.body_rootid[model.site_bodyid[arm.flange_site_id]])
    visible = np.flatnonzero(mujoco.MjvOption().geomgroup)
    arm_body = model.body_rootid == root if root > 0 else np.ones(model.nbody, bool)
    geoms = np.flatnonzero(arm_body[model.geom_bodyid] & np.isin(model.geom_group, visible))
    geoms = geoms[model.geom_type[geoms] != mujoco.mjtGeom.mjGEOM_PLANE]  # a floor has no extent to frame
    if geoms.size == 0:
        return np.zeros((0, 3))
    signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float)
    aabb = model.geom_aabb[geoms]  # (g, 6): centre and half-sizes in the geom's frame
    local = aabb[:, np.newaxis, :3] + signs * aabb[:, np.newaxis, 3:]  # (g, 8, 3)
    data = mujoco.MjData(model)
    start_data(arm, data)
    poses = [record.q[k] for k in np.linspace(0, record.ticks - 1, min(WORKSPACE_STATES, record.ticks)).astype(int)]
    corners = []
    for q in [*poses, record.final_q]:
        data.qpos[arm.qpos_adr] = q
        mujoco.mj_kinematics(model, data)
        xmat = data.geom_xmat[geoms].reshape(-1, 3, 3)
        corners.append(data.geom_xpos[geoms, np.newaxis] + np.einsum("gij,gkj->gki", xmat, local))
    return np.concatenate(corners).reshape(-1, 3)


def _framing_camera(points: np.ndarray, fovy_deg: float, aspect: float) -> mujoco.MjvCamera:
    """A free camera from the workspace direction at the centre of ``points``' box, near enough to still see them all.

    A point at ``(right, up, ahead)`` from the look-at point, in the camera's
    axes, is in view from distance ``d`` when ``|up| <= fill tan(fovy / 2) (d + ahead)``
    and likewise across with the width's half-angle; ``d`` is the least that
    meets every point's bounds.
    """
    lo, hi = points.min(axis=0), points.max(axis=0)
    center = 0.5 * (lo + hi)
    azimuth, elevation = np.radians(WORKSPACE_AZIMUTH_DEG), np.radians(WORKSPACE_ELEVATION_DEG)
    # MjvCamera's azimuth and elevation are those of its viewing direction.
    forward = np.array([np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth), np.sin(elevation)])
    right = np.array([np.sin(azimuth), -np.cos(azimuth), 0.0])
    up = np.cross(right, forward)
    rel = points - center
    tan_up = WORKSPACE_FILL * np.tan(np.radians(fovy_deg) / 2)
    tan_across = tan_up * aspect
    needed = np.maximum(np.abs(rel @ up) / tan_up, np.abs(rel @ right) / tan_across) - rel @ forward
    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_FREE
    camera.lookat[:] = center
    camera.distance = max(0.3, float(needed.max()))
    camera.azimuth = WORKSPACE_AZIMUTH_DEG
    camera.elevation = WORKSPACE_ELEVATION_DEG
    return camera


class RunRenderer:
    """Renders the states of a recorded run off-screen, one frame buffer reused.

    State ``k`` in ``0 .. record.ticks - 1`` is what tick ``k`` measured; state
    ``record.ticks`` is the final one: the arm joints (at ``arm.qpos_adr``)
    from the record, every other body where the run started it (the arm's
    keyframe, else qpos0). Use as a context manager or call :meth:`close`;
    then, per frame, :meth:`update_scene` and :meth:`render`.

    Args:
        arm: A model loaded with the run's tip offset.
        record: The run.
        width: Frame width [px].
        height: Frame height [px].
        metrics: The run's metrics (computed here if None).
        ellipsoid_scale_rad: Joint-step norm the linear ellipsoid is drawn for [rad].
        shadows: Draw shadows. Off by default: in software GL they cut the
            frame rate about fivefold (about 10 against 60 to 110 frames/s at
            480 x 360), and with this scene's lights they wash the floor out.
        reflection: Draw the floor's reflection (about half the frame rate).
        antialias: 4x multisampling. Off by default: in software GL it costs
            about 2.5 times the frame time, and GIFs of hard edges are smaller.

    Raises:
        GLBackendError: If no off-screen OpenGL backend works.
        ValueError: If the size is not positive.
    """

    def __init__(
        self,
        arm: ArmModel,
        record: RunRecord,
        *,
        width: int = DEFAULT_WIDTH,
        height: int = DEFAULT_HEIGHT,
        metrics: RunMetrics | None = None,
        ellipsoid_scale_rad: float = ELLIPSOID_SCALE_RAD,
        shadows: bool = False,
        reflection: bool = False,
        antialias: bool = False,
    ) -> None:
        self._renderer: mujoco.Renderer | None = None
        if width <= 0 or height <= 0:
            raise ValueError(f"frame size must be positive, got {width} x {height}")
        backend = gl_backend()
        # A copy, so the caller's model keeps its shadow size and geom groups.
        model = copy.deepcopy(arm.model)
        model.vis.quality.shadowsize = min(int(model.vis.quality.shadowsize), SHADOW_SIZE_PX)
        model.vis.quality.offsamples = 4 if antialias else 0
        # The off-screen buffer sized to the frame: software GL clears all of it every frame.
        model.vis.global_.offwidth = width
        model.vis.global_.offheight = height
        goal_body = arm.goal_body_id
        goal_geoms = np.flatnonzero(model.geom_bodyid == goal_body) if goal_body >= 0 else np.zeros(0, int)
        model.geom_group[goal_geoms] = GOAL_GEOM_GROUP
        self._arm = dataclasses.replace(arm, model=model)
        self._model = model
        self._data = mujoco.MjData(model)
        self._sensor = Sensor(self._arm)
        self.ellipsoid_scale_rad = float(ellipsoid_scale_rad)
        self.angular_scale_m = ANGULAR_ELLIPSOID_SCALE_M
        self._option = mujoco.MjvOption()
        self._option.geomgroup[GOAL_GEOM_GROUP] = 1
        try:
            self._renderer = mujoco.Renderer(
                model, height=height, width=width, max_geom=model.ngeom + MAX_TRAIL_SEGMENTS + 8
            )
        except Exception as err:  # mujoco raises FatalError, ImportError or OSError depending on the backend
            why = str(err).strip().rstrip(".")
            raise GLBackendError(f"MUJOCO_GL={backend} could not create a context: {why}; {_install_hint()}") from err
        self._flags = {
            mujoco.mjtRndFlag.mjRND_SHADOW: int(shadows),
            mujoco.mjtRndFlag.mjRND_REFLECTION: int(reflection),
        }
        self._frame = np.zeros((height, width, 3), dtype=np.uint8)
        self._caption = ""
        self.load(record, metrics)
        logger.debug("renderer %d x %d on %s", width, height, backend)

    def load(self, record: RunRecord, metrics: RunMetrics | None = None) -> None:
        """Renders ``record`` from now on, in the same GL context.

        Creating the context costs about 0.2 s in software GL, several frames'
        worth; a renderer kept open across runs (``iiwa-mj demo``) pays it once.

        Args:
            record: A run of a model with this renderer's tip offset.
            metrics: Its metrics (computed here if None).
        """
        start_data(self._arm, self._data)
        self._record = record
        self._camera = workspace_camera(self._arm, record, aspect=self.width / self.height)
        self._metrics = metrics if metrics is not None else run_metrics(record)
        self._final = self._final_metrics()
        stride = max(1, int(np.ceil(record.ticks / MAX_TRAIL_SEGMENTS)))
        self._trail_ticks = np.arange(0, record.ticks, stride)

    @property
    def states(self) -> int:
        """Number of renderable states: every tick plus the final state."""
        return self._record.ticks + 1

    @property
    def camera(self) -> str | mujoco.MjvCamera:
        """The loaded run's :func:`workspace_camera`: what :meth:`update_scene` draws from by default."""
        return self._camera

    @property
    def data(self) -> mujoco.MjData:
        """The model state of the last :meth:`update_scene` (the renderer's own: read it, do not change it)."""
        return self._data

    @property
    def arm(self) -> ArmModel:
        """The renderer's model (its own copy, with the goal's geoms in their group)."""
        return self._arm

    @property
    def width(self) -> int:
        """Frame width [px]."""
        return self._frame.shape[1]

    @property
    def height(self) -> int:
        """Frame height [px]."""
        return self._frame.shape[0]

    @property
    def scene(self) -> mujoco.MjvScene:
        """The scene of the last :meth:`update_scene` (extra geoms can be added to it)."""
        return self._require().scene

    def state_metrics(self, state: int) -> tuple[Manipulability, Manipulability]:
        """Linear and angular manipulability at ``state``."""
        if state == self._record.ticks:
            return self._final
        return self._metrics.linear.at(state), self._metrics.angular.at(state)

    def _final_metrics(self) -> tuple[Manipulability, Manipulability]:
        self._set_state_q(self._record.final_q)
        meas = self._sensor.read(self._data)
        return manipulability(meas.jac_pos), manipulability(meas.jac_rot)

    def _set_state_q(self, q: np.ndarray) -> None:
        self._data.qpos[self._arm.qpos_adr] = q
        if self._arm.goal_mocap_id >= 0:
            self._data.mocap_pos[self._arm.goal_mocap_id] = self._record.goal
        # Kinematics for the geoms, comPos for the Jacobians, camlight for the
        # camera and light poses: mj_forward's position stage without collisions.
        mujoco.mj_kinematics(self._model, self._data)
        mujoco.mj_comPos(self._model, self._data)
        mujoco.mj_camlight(self._model, self._data)

    def _require(self) -> mujoco.Renderer:
        if self._renderer is None:
            raise RuntimeError("the renderer is closed")
        return self._renderer

    def update_scene(
        self,
        state: int,
        *,
        camera: str | mujoco.MjvCamera | None = None,
        goal: bool = True,
        trail: bool = True,
        ellipsoid: bool = False,
        angular_ellipsoid: bool = False,
        caption: bool = True,
    ) -> None:
        """Poses the arm at ``state`` and builds the scene to draw.

        Args:
            state: Tick index, or ``record.ticks`` for the final state.
            camera: The model camera's name, a free camera
                (:func:`close_up_camera`), or None for :attr:`camera`.
            goal: Draw the goal marker and its 3 mm sphere.
            trail: Draw the tip's path up to this state.
            ellipsoid: Draw the linear manipulability ellipsoid at the tip
                (see-through blue, scaled by ``ellipsoid_scale_rad``).
            angular_ellipsoid: Draw the angular one, at the tip too (see-through
                orange, :data:`ANGULAR_ELLIPSOID_SCALE_M` m/rad); the two
                overlap, so draw one at a time.
            caption: Burn time, tip error and the condition numbers of ``Jp``
                and ``Jr`` into the frame.

        Raises:
            IndexError: If ``state`` is outside ``0 .. record.ticks``.
        """
        renderer = self._require()
        record = self._record
        if not 0 <= state <= record.ticks:
            raise IndexError(f"state {state} outside 0..{record.ticks}")
        final = state == record.ticks
        q = record.final_q if final else record.q[state]
        tip = record.final_tip if final else record.tip[state]
        self._set_state_q(q)
        self._option.geomgroup[GOAL_GEOM_GROUP] = int(goal)
        renderer.update_scene(self._data, camera=self._camera if camera is None else camera, scene_option=self._option)
        scene = renderer.scene
        for flag, value in self._flags.items():
            scene.flags[flag] = value
        linear, angular = self.state_metrics(state)
        if goal:
            self._add_sphere(scene, record.goal, GOAL_MARKER_RADIUS_M, GOAL_RGBA)
        if trail:
            points = record.tip[self._trail_ticks[self._trail_ticks <= state]]
            self._add_trail(scene, np.vstack([points, tip]) if len(points) else tip[np.newaxis])
        if ellipsoid:
            self._add_ellipsoid(scene, tip, linear, self.ellipsoid_scale_rad, LINEAR_RGBA)
        if angular_ellipsoid:
            self._add_ellipsoid(scene, tip, angular, self.angular_scale_m, ANGULAR_RGBA)
        if caption:
            t = record.final_t if final else float(record.t[state])
            error = record.final_error if final else float(record.error[state])
            self._caption = (
                f"t {t:5.2f} s  error {_format_mm(error)} mm  "
                f"cond Jp {_format_number(linear.condition_number)}  Jr {_format_number(angular.condition_number)}"
            )
        else:
            self._caption = ""

    def render(self, out: np.ndarray | None = None) -> np.ndarray:
        """Draws the scene of the last :meth:`update_scene`.

        Args:
            out: Array to draw into, (height, width, 3) uint8; the renderer's
                own buffer if None.

        Returns:
            The frame, ``out`` or the renderer's buffer (overwritten by the
            next call: copy what you keep).
        """
        renderer = self._require()
        frame = self._frame if out is None else out
        renderer.render(out=frame)
        if self._caption:
            burn_caption(frame, self._caption)
        return frame

    def project(self, point_world: Sequence[float]) -> tuple[float, float]:
        """Pixel (column, row) where the scene's camera sees ``point_world``, from the last scene."""
        cam = self._require().scene.camera
        # The two eyes sit half the inter-pupillary distance either side; a
        # mono frame is drawn from their average, as mjr_render does.
        eye = mujoco.mjv_averageCamera(cam[0], cam[1])
        pos = np.asarray(eye.pos, dtype=float)
        forward = np.asarray(eye.forward, dtype=float)
        up = np.asarray(eye.up, dtype=float)
        right = np.cross(forward, up)
        rel = np.asarray(point_world, dtype=float) - pos
        depth = float(rel @ forward)
        if depth <= 0:
            raise ValueError("point is behind the camera")
        x = float(rel @ right) / depth
        y = float(rel @ up) / depth
        near = eye.frustum_near
        bottom, top = eye.frustum_bottom, eye.frustum_top
        # As mjr_render: a zero frustum width means "match the frame's aspect ratio".
        half_width = 0.5 * eye.frustum_width if eye.frustum_width else 0.5 * (top - bottom) * self.width / self.height
        left = eye.frustum_center - half_width
        u = (x * near - left) / (2.0 * half_width)
        v = (y * near - bottom) / (top - bottom)
        return u * self.width, (1.0 - v) * self.height

    def _add_trail(self, scene: mujoco.MjvScene, points: np.ndarray) -> None:
        steps = np.diff(points, axis=0)
        moved = np.einsum("ij,ij->i", steps, steps) >= 1e-12  # segments of at least 1 um
        for a, b in zip(points[:-1][moved], points[1:][moved], strict=True):
            if scene.ngeom >= scene.maxgeom:
                return
            geom = scene.geoms[scene.ngeom]
            mujoco.mjv_initGeom(geom, TRAIL_TYPE, np.zeros(3), np.zeros(3), np.eye(3).ravel(), TRAIL_RGBA)
            mujoco.mjv_connector(geom, TRAIL_TYPE, TRAIL_WIDTH_PX, a, b)
            scene.ngeom += 1

    def _add_sphere(self, scene: mujoco.MjvScene, center: np.ndarray, radius: float, rgba: np.ndarray) -> None:
        if scene.ngeom >= scene.maxgeom:
            return
        geom = scene.geoms[scene.ngeom]
        size = np.full(3, radius)
        mujoco.mjv_initGeom(
            geom, mujoco.mjtGeom.mjGEOM_SPHERE, size, np.asarray(center, float), np.eye(3).ravel(), rgba
        )
        scene.ngeom += 1

    def _add_ellipsoid(
        self, scene: mujoco.MjvScene, center: np.ndarray, metrics: Manipulability, scale: float, rgba: np.ndarray
    ) -> None:
        if scene.ngeom >= scene.maxgeom:
            return
        size = np.maximum(metrics.semi_axes * scale, 1e-4)
        geom = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(
            geom, mujoco.mjtGeom.mjGEOM_ELLIPSOID, size, np.asarray(center, float), metrics.axes.ravel(), rgba
        )
        scene.ngeom += 1

    def close(self) -> None:
        """Frees the GL context; safe to call more than once."""
        renderer, self._renderer = self._renderer, None
        if renderer is not None:
            renderer.close()

    def __enter__(self) -> RunRenderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        # Interpreter shutdown can tear down ctypes before this runs; closing
        # early (or the with-block) is the reliable path.
        try:
            self.close()
        except Exception:
            pass
