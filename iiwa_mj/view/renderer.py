"""RunRenderer: a recorded run drawn off-screen, with its goal (path, frame), tip trail and frame, ellipsoids, caption.

MuJoCo's ``Renderer`` under a run's record: a context manager with an
idempotent :meth:`RunRenderer.close`, and per frame two phases, ``update_scene``
(pose the arm at a state, build the scene, add the markers) then ``render``
into one reused frame buffer. The backend is :func:`iiwa_mj.view.gl.gl_backend`'s,
the cameras :mod:`iiwa_mj.view.cameras`', the markers :mod:`iiwa_mj.view.markers`'.
"""

from __future__ import annotations

import copy
import logging
from collections.abc import Sequence

import mujoco
import numpy as np

from iiwa_mj.arm.model import ArmModel
from iiwa_mj.arm.sensor import Sensor
from iiwa_mj.control.orientation import OrientationGoal
from iiwa_mj.sim.record import RunRecord
from iiwa_mj.view.cameras import DEFAULT_HEIGHT, DEFAULT_WIDTH, start_data, workspace_camera
from iiwa_mj.view.caption import burn_caption, caption_text
from iiwa_mj.view.gl import GLBackendError, gl_backend, install_hint
from iiwa_mj.view.markers import (
    ANGULAR_ELLIPSOID_SCALE_M,
    ANGULAR_RGBA,
    ELLIPSOID_SCALE_RAD,
    FRAME_GEOMS,
    GOAL_FRAME_LENGTH_M,
    GOAL_FRAME_RADIUS_M,
    GOAL_MARKER_RADIUS_M,
    GOAL_RGBA,
    LINEAR_RGBA,
    MAX_PATH_SEGMENTS,
    MAX_TRAIL_SEGMENTS,
    TIP_FRAME_LENGTH_M,
    TIP_FRAME_RADIUS_M,
    add_ellipsoid,
    add_frame,
    add_goal_path,
    add_sphere,
    add_trail,
    frame_axes,
)
from iiwa_mj.view.metrics import Manipulability, RunMetrics, manipulability, run_metrics

logger = logging.getLogger(__name__)

SHADOW_SIZE_PX = 2048
"""Shadow map size [px] when shadows are asked for (the scene's 4096 costs more for no visible gain)."""

GOAL_GEOM_GROUP = 5
"""Geom group the renderer's copy of the model moves the goal geoms into, so they can be hidden."""


def goal_path_ticks(record: RunRecord, max_segments: int = MAX_PATH_SEGMENTS) -> np.ndarray | None:
    """The ticks whose goals draw the path of a goal that moved, or None for a goal that never moved.

    The goal moved when any tick says so (``goal_moving``) or its position is
    not the same at every tick (a live goal that jumped). The path's ticks
    are the first and those where the goal changed, thinned to at most
    ``max_segments`` segments, the last change (where it came to rest) kept.

    Args:
        record: The run.
        max_segments: Most segments of the path.

    Returns:
        The ticks, increasing, (k,), or None.
    """
    goal_pos = record.goal_pos
    changed = np.flatnonzero(np.any(goal_pos[1:] != goal_pos[:-1], axis=1)) + 1
    if changed.size == 0 and not np.any(record.goal_moving):
        return None
    ticks = np.concatenate([[0], changed])
    stride = max(1, int(np.ceil((len(ticks) - 1) / max_segments)))
    thinned = ticks[::stride]
    return thinned if thinned[-1] == ticks[-1] else np.append(thinned, ticks[-1])


def _render_model(arm: ArmModel, width: int, height: int, antialias: bool) -> mujoco.MjModel:
    """A copy of ``arm``'s model set up to draw ``width`` x ``height`` frames, the goal's geoms in their own group.

    A copy, so the caller's model keeps its shadow size and geom groups.
    """
    model = copy.deepcopy(arm.model)
    model.vis.quality.shadowsize = min(int(model.vis.quality.shadowsize), SHADOW_SIZE_PX)
    model.vis.quality.offsamples = 4 if antialias else 0
    # The off-screen buffer sized to the frame: software GL clears all of it every frame.
    model.vis.global_.offwidth = width
    model.vis.global_.offheight = height
    goal_body = arm.goal_body_id
    goal_geoms = np.flatnonzero(model.geom_bodyid == goal_body) if goal_body >= 0 else np.zeros(0, int)
    model.geom_group[goal_geoms] = GOAL_GEOM_GROUP
    return model


class RunRenderer:
    """Renders the states of a recorded run off-screen, one frame buffer reused.

    State ``k`` in ``0 .. record.ticks - 1`` is what tick ``k`` measured; state
    ``record.ticks`` is the final one: the arm joints (at ``arm.qpos_adr``)
    from the record, every other body where the run started it (the arm's
    keyframe, else qpos0). Use as a context manager or call :meth:`close`;
    then, per frame, :meth:`update_scene` and :meth:`render`.

    A goal that moved (:func:`goal_path_ticks`) is drawn where it was at the
    frame's tick (:meth:`goal_at`), with its path: red up to that tick, pale
    red ahead of it, under the tip's green trail. A fixed goal's frames have
    no path and are what they were before goals moved, pixel for pixel.

    A run with an orientation goal draws the goal frame at the goal, x red,
    y green, z blue (for a tool-axis goal only z, the roll being free), and
    the tip's own frame, the same axes thinner, at the tip; its caption adds
    the tip's orientation error. A position goal's frames have neither and
    are what they were before goals had orientations, pixel for pixel.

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
        orientation: The run's goal orientation
            (:meth:`~iiwa_mj.sim.config.RunConfig.orientation_goal`), or None
            for a position goal.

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
        orientation: OrientationGoal | None = None,
    ) -> None:
        self._renderer: mujoco.Renderer | None = None
        if width <= 0 or height <= 0:
            raise ValueError(f"frame size must be positive, got {width} x {height}")
        backend = gl_backend()
        model = _render_model(arm, width, height, antialias)
        self._arm = arm.with_model(model)
        self._model = model
        self._data = mujoco.MjData(model)
        self._sensor = Sensor(self._arm)
        self.ellipsoid_scale_rad = float(ellipsoid_scale_rad)
        self.angular_scale_m = ANGULAR_ELLIPSOID_SCALE_M
        self._option = mujoco.MjvOption()
        self._option.geomgroup[GOAL_GEOM_GROUP] = 1
        try:
            self._renderer = mujoco.Renderer(
                model,
                height=height,
                width=width,
                max_geom=model.ngeom + MAX_TRAIL_SEGMENTS + MAX_PATH_SEGMENTS + FRAME_GEOMS + 16,
            )
        except Exception as err:  # mujoco raises FatalError, ImportError or OSError depending on the backend
            why = str(err).strip().rstrip(".")
            raise GLBackendError(f"MUJOCO_GL={backend} could not create a context: {why}; {install_hint()}") from err
        self._flags = {
            mujoco.mjtRndFlag.mjRND_SHADOW: int(shadows),
            mujoco.mjtRndFlag.mjRND_REFLECTION: int(reflection),
        }
        self._frame = np.zeros((height, width, 3), dtype=np.uint8)
        self._caption = ""
        self.load(record, metrics, orientation)
        logger.debug("renderer %d x %d on %s", width, height, backend)

    def load(
        self, record: RunRecord, metrics: RunMetrics | None = None, orientation: OrientationGoal | None = None
    ) -> None:
        """Renders ``record`` from now on, in the same GL context.

        Creating the context costs about 0.2 s in software GL, several frames'
        worth; a renderer kept open across runs (``iiwa-mj demo``) pays it once.

        Args:
            record: A run of a model with this renderer's tip offset.
            metrics: Its metrics (computed here if None).
            orientation: Its goal orientation, or None for a position goal.
        """
        start_data(self._arm, self._data)
        self._record = record
        self._orientation = orientation
        self._camera = workspace_camera(self._arm, record, aspect=self.width / self.height)
        self._metrics = metrics if metrics is not None else run_metrics(record)
        self._final = self._final_metrics()
        stride = max(1, int(np.ceil(record.ticks / MAX_TRAIL_SEGMENTS)))
        self._trail_ticks = np.arange(0, record.ticks, stride)
        self._path_ticks = goal_path_ticks(record)

    @property
    def orientation(self) -> OrientationGoal | None:
        """The loaded run's goal orientation, or None for a position goal."""
        return self._orientation

    @property
    def goal_moves(self) -> bool:
        """Whether the loaded run's goal moved (so its frames draw the goal's path)."""
        return self._path_ticks is not None

    def goal_at(self, state: int) -> np.ndarray:
        """The goal drawn at ``state`` [m], (3,).

        The tick's ``goal_pos`` if the goal moved; ``record.goal`` for a
        fixed goal and at the final state.
        """
        if self._path_ticks is None or state == self._record.ticks:
            return self._record.goal
        return self._record.goal_pos[state]

    def _goal_path(self, ticks: np.ndarray, state: int, goal_now: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The path of ``ticks``' goals up to ``state`` and on from it, both through ``goal_now`` [m]."""
        points = self._record.goal_pos[ticks]
        passed = ticks <= state
        travelled = np.vstack([points[passed], goal_now])
        ahead = np.vstack([goal_now, points[~passed], self._record.goal])
        return travelled, ahead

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
    def caption(self) -> str:
        """The caption of the last :meth:`update_scene`, burnt in by :meth:`render` ('' when off)."""
        return self._caption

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
        self._set_state(self._record.final_q, self._record.goal)
        meas = self._sensor.read(self._data)
        return manipulability(meas.jac_pos), manipulability(meas.jac_rot)

    def _set_state(self, q: np.ndarray, goal: np.ndarray) -> None:
        self._data.qpos[self._arm.qpos_adr] = q
        if self._arm.goal_mocap_id >= 0:
            self._data.mocap_pos[self._arm.goal_mocap_id] = goal
        # Kinematics for the geoms, comPos for the Jacobians, camlight for the
        # camera and light poses: mj_forward's position stage without collisions.
        mujoco.mj_kinematics(self._model, self._data)
        mujoco.mj_comPos(self._model, self._data)
        mujoco.mj_camlight(self._model, self._data)

    def tip_matrix(self) -> np.ndarray:
        """The tip frame's rotation in the world (3, 3) at the state last posed (:meth:`update_scene`)."""
        return self._data.site_xmat[self._arm.tip_site_id].reshape(3, 3).copy()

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
        path: bool = True,
        trail: bool = True,
        tip_frame: bool = True,
        ellipsoid: bool = False,
        angular_ellipsoid: bool = False,
        caption: bool = True,
    ) -> None:
        """Poses the arm at ``state`` and builds the scene to draw.

        Args:
            state: Tick index, or ``record.ticks`` for the final state.
            camera: The model camera's name, a free camera
                (:func:`close_up_camera`), or None for :attr:`camera`.
            goal: Draw the goal marker and its 3 mm sphere, at the goal of this state (:meth:`goal_at`),
                and with an orientation goal the goal frame there.
            path: Draw a moving goal's path, red up to this state and pale
                red ahead of it (nothing for a fixed goal).
            trail: Draw the tip's path up to this state.
            tip_frame: With an orientation goal, draw the tip's own frame (the
                goal frame's axes, thinner) at the tip.
            ellipsoid: Draw the linear manipulability ellipsoid at the tip
                (see-through blue, scaled by ``ellipsoid_scale_rad``).
            angular_ellipsoid: Draw the angular one, at the tip too (see-through
                orange, :data:`ANGULAR_ELLIPSOID_SCALE_M` m/rad); the two
                overlap, so draw one at a time.
            caption: Burn time, tip error (and orientation error) and the
                condition numbers of ``Jp`` and ``Jr`` into the frame.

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
        goal_now = self.goal_at(state)
        self._set_state(q, goal_now)
        self._option.geomgroup[GOAL_GEOM_GROUP] = int(goal)
        renderer.update_scene(self._data, camera=self._camera if camera is None else camera, scene_option=self._option)
        scene = renderer.scene
        for flag, value in self._flags.items():
            scene.flags[flag] = value
        linear, angular = self.state_metrics(state)
        orientation = self._orientation
        if goal:
            add_sphere(scene, goal_now, GOAL_MARKER_RADIUS_M, GOAL_RGBA)
            if orientation is not None:
                axes = frame_axes(orientation)
                add_frame(scene, goal_now, orientation.matrix, GOAL_FRAME_LENGTH_M, GOAL_FRAME_RADIUS_M, axes)
        if tip_frame and orientation is not None:
            add_frame(scene, tip, self.tip_matrix(), TIP_FRAME_LENGTH_M, TIP_FRAME_RADIUS_M, frame_axes(orientation))
        if path and self._path_ticks is not None:
            add_goal_path(scene, *self._goal_path(self._path_ticks, state, goal_now))
        if trail:
            points = record.tip[self._trail_ticks[self._trail_ticks <= state]]
            add_trail(scene, np.vstack([points, tip]) if len(points) else tip[np.newaxis])
        if ellipsoid:
            add_ellipsoid(scene, tip, linear, self.ellipsoid_scale_rad, LINEAR_RGBA)
        if angular_ellipsoid:
            add_ellipsoid(scene, tip, angular, self.angular_scale_m, ANGULAR_RGBA)
        if caption:
            t = record.final_t if final else float(record.t[state])
            error = record.final_error if final else float(record.error[state])
            self._caption = caption_text(t, error, linear, angular)
            if orientation is not None:
                self._caption += f"  rot {orientation.error_deg(self.tip_matrix()):.2f} deg"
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
