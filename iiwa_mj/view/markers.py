"""The geoms a frame adds to the model's own: goal marker and frame, goal path, tip trail and frame, ellipsoids.

Each is written into the next free slot of a built ``mujoco.MjvScene`` (after
``update_scene``, before ``render``) and silently left out when the scene is
full. Their colours, sizes and scales are here.
"""

from __future__ import annotations

import mujoco
import numpy as np

from iiwa_mj.control.orientation import OrientationGoal
from iiwa_mj.view.metrics import Manipulability

ELLIPSOID_SCALE_RAD = 0.25
"""Drawn linear ellipsoid: ``{Jp dq : |dq| <= 0.25 rad}``, the tip displacements [m] of joint steps of norm 0.25 rad."""

ANGULAR_ELLIPSOID_SCALE_M = 0.05
"""Drawn angular ellipsoid: 0.05 m per rad of tool rotation, for joint steps of norm 1 rad."""

MAX_TRAIL_SEGMENTS = 150
"""The tip trail is drawn with at most this many line segments."""

TRAIL_TYPE = mujoco.mjtGeom.mjGEOM_LINE
"""GL lines: as many capsules would treble the frame time in software GL."""
TRAIL_WIDTH_PX = 3.0

LINEAR_RGBA = np.array([0.15, 0.4, 0.95, 0.35], dtype=np.float32)
ANGULAR_RGBA = np.array([0.95, 0.55, 0.1, 0.35], dtype=np.float32)
TRAIL_RGBA = np.array([0.1, 0.6, 0.3, 1.0], dtype=np.float32)
GOAL_RGBA = np.array([0.9, 0.05, 0.05, 0.7], dtype=np.float32)

MAX_PATH_SEGMENTS = 150
"""A moving goal's path is drawn with at most about this many line segments (travelled and ahead together)."""
PATH_WIDTH_PX = 5.0
"""[px]: wider than the tip's trail, so where the tip is on the path a red edge shows either side of the green."""
PATH_BEHIND_M = 0.002
"""The goal's path is drawn this far behind where it is, seen from the camera [m] (:func:`add_goal_path`)."""
PATH_TRAVELLED_RGBA = np.array([0.85, 0.05, 0.05, 1.0], dtype=np.float32)
"""The goal's path up to the frame's tick: the goal marker's red, opaque."""
PATH_AHEAD_RGBA = np.array([0.95, 0.6, 0.6, 1.0], dtype=np.float32)
"""The goal's path still to come: a pale red (opaque, so it is drawn in the opaque pass, in order, with no sorting)."""

GOAL_MARKER_RADIUS_M = 0.015
"""Radius of the red see-through sphere drawn around the goal [m]: the model's
own goal geoms (1.5 mm marker, 3 mm sphere) are under a pixel in the workspace view."""

FRAME_TYPE = mujoco.mjtGeom.mjGEOM_CAPSULE
"""A frame's axes are capsules: shaded, so their direction toward or away from the camera reads."""
FRAME_AXIS_RGBA = np.array([[0.9, 0.1, 0.1, 1.0], [0.1, 0.8, 0.1, 1.0], [0.15, 0.3, 1.0, 1.0]], dtype=np.float32)
"""Colours of a frame's x, y and z axes, rows: red, green, blue, as MuJoCo's own frames are drawn."""
GOAL_FRAME_LENGTH_M = 0.08
"""Length of each axis of the goal frame [m]."""
GOAL_FRAME_RADIUS_M = 0.004
"""Radius of the goal frame's axes [m]: about 2 px across in the 480 x 360 workspace view."""
TIP_FRAME_LENGTH_M = 0.08
"""Length of each axis of the tip's own frame [m]: the goal frame's, so once they agree the tip's is inside it."""
TIP_FRAME_RADIUS_M = 0.0015
"""Radius of the tip frame's axes [m]: thinner than the goal's, so the two read apart where they differ."""
FRAME_GEOMS = 6
"""Most geoms the goal and tip frames add together."""


def add_trail(scene: mujoco.MjvScene, points: np.ndarray) -> None:
    """Adds the tip's trail: the polyline through ``points`` (k, 3) [m] as green GL lines (:func:`add_polyline`)."""
    add_polyline(scene, points, TRAIL_RGBA, TRAIL_WIDTH_PX)


def add_goal_path(scene: mujoco.MjvScene, travelled: np.ndarray, ahead: np.ndarray) -> None:
    """Adds a moving goal's path: ``travelled`` (k, 3) [m] up to the goal now in red, ``ahead`` (m, 3) on in pale red.

    The two meet at the goal now (``travelled[-1] == ahead[0]``) and do not
    overlap. Every point is drawn :data:`PATH_BEHIND_M` further from the
    scene's camera along its line of sight: it lands on the same pixel, and
    the tip's trail, a fraction of a millimetre from the path where the tip
    tracks it, is drawn over the path instead of the two lines cutting
    through each other by depth.
    """
    eye = np.asarray(mujoco.mjv_averageCamera(scene.camera[0], scene.camera[1]).pos, dtype=float)
    for points, rgba in ((travelled, PATH_TRAVELLED_RGBA), (ahead, PATH_AHEAD_RGBA)):
        sight = points - eye
        distance = np.linalg.norm(sight, axis=1, keepdims=True)
        add_polyline(scene, points + PATH_BEHIND_M * sight / np.maximum(distance, 1e-9), rgba, PATH_WIDTH_PX)


def add_polyline(scene: mujoco.MjvScene, points: np.ndarray, rgba: np.ndarray, width_px: float) -> None:
    """Adds the polyline through ``points`` (k, 3) [m] as GL lines ``width_px`` wide, less segments under 1 um."""
    steps = np.diff(points, axis=0)
    moved = np.einsum("ij,ij->i", steps, steps) >= 1e-12
    for a, b in zip(points[:-1][moved], points[1:][moved], strict=True):
        if scene.ngeom >= scene.maxgeom:
            return
        geom = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(geom, TRAIL_TYPE, np.zeros(3), np.zeros(3), np.eye(3).ravel(), rgba)
        mujoco.mjv_connector(geom, TRAIL_TYPE, width_px, a, b)
        scene.ngeom += 1


def add_sphere(scene: mujoco.MjvScene, center: np.ndarray, radius: float, rgba: np.ndarray) -> None:
    """Adds a sphere of ``radius`` [m] at ``center`` (3,) [m]."""
    if scene.ngeom >= scene.maxgeom:
        return
    geom = scene.geoms[scene.ngeom]
    size = np.full(3, radius)
    mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_SPHERE, size, np.asarray(center, float), np.eye(3).ravel(), rgba)
    scene.ngeom += 1


def add_frame(
    scene: mujoco.MjvScene,
    origin: np.ndarray,
    matrix: np.ndarray,
    length_m: float,
    radius_m: float,
    axes: tuple[int, ...] = (0, 1, 2),
) -> None:
    """Adds the axes ``axes`` of the frame ``matrix`` (3, 3) at ``origin`` (3,) [m], in :data:`FRAME_AXIS_RGBA`.

    Axis ``k`` is a capsule of ``radius_m`` from ``origin`` to ``origin + length_m * matrix[:, k]``.
    """
    origin = np.asarray(origin, dtype=float)
    for k in axes:
        if scene.ngeom >= scene.maxgeom:
            return
        geom = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(geom, FRAME_TYPE, np.zeros(3), np.zeros(3), np.eye(3).ravel(), FRAME_AXIS_RGBA[k])
        mujoco.mjv_connector(geom, FRAME_TYPE, radius_m, origin, origin + length_m * matrix[:, k])
        scene.ngeom += 1


def frame_axes(orientation: OrientationGoal) -> tuple[int, ...]:
    """The axes of a frame drawn for ``orientation``: x, y and z for a full pose, only z (the tool axis) for an axis
    goal, whose roll is free."""
    return (0, 1, 2) if orientation.full else (2,)


def add_ellipsoid(
    scene: mujoco.MjvScene, center: np.ndarray, metrics: Manipulability, scale: float, rgba: np.ndarray
) -> None:
    """Adds the ellipsoid of ``metrics`` at ``center`` (3,) [m], its semi-axes times ``scale`` (at least 0.1 mm)."""
    if scene.ngeom >= scene.maxgeom:
        return
    size = np.maximum(metrics.semi_axes * scale, 1e-4)
    geom = scene.geoms[scene.ngeom]
    mujoco.mjv_initGeom(
        geom, mujoco.mjtGeom.mjGEOM_ELLIPSOID, size, np.asarray(center, float), metrics.axes.ravel(), rgba
    )
    scene.ngeom += 1
