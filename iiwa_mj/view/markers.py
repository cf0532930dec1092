"""The geoms a frame adds to the model's own: the goal marker, the tip's trail, a moving goal's path, the ellipsoids.

Each is written into the next free slot of a built ``mujoco.MjvScene`` (after
``update_scene``, before ``render``) and silently left out when the scene is
full. Their colours, sizes and scales are here.
"""

from __future__ import annotations

import mujoco
import numpy as np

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
