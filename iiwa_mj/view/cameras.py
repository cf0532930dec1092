"""Where a run is seen from: the workspace camera (the model's own, or a free one framing the run) and the close-up.

Both are what :meth:`iiwa_mj.view.renderer.RunRenderer.update_scene` takes as
its camera: a model camera's name or a free ``mujoco.MjvCamera``. A free
workspace camera looks from the iiwa scene's ``workspace`` camera's direction
at the arm's geoms over the run; the close-up looks at the tip's path from
near enough that its manipulability ellipsoid is large in the frame.
"""

from __future__ import annotations

import mujoco
import numpy as np

from iiwa_mj.arm.model import ArmModel
from iiwa_mj.sim.record import RunRecord
from iiwa_mj.view.markers import ELLIPSOID_SCALE_RAD
from iiwa_mj.view.metrics import RunMetrics, run_metrics

DEFAULT_WIDTH, DEFAULT_HEIGHT = 480, 360
"""Default frame size [px]."""

WORKSPACE_AZIMUTH_DEG = 137.6
WORKSPACE_ELEVATION_DEG = -16.4
"""Heading and pitch of the iiwa scene's ``workspace`` camera's view [deg]: an
arm whose model has no camera is seen from the same direction."""

WORKSPACE_FILL = 0.85
"""The framed points reach at most this fraction of the frame's half-width and half-height."""

WORKSPACE_STATES = 5
"""Arm poses, spread over the run, whose geoms a free workspace camera frames."""


def start_data(arm: ArmModel, data: mujoco.MjData) -> None:
    """Puts ``data`` in the state a run of ``arm`` starts the whole model from: its keyframe, else qpos0.

    The bodies a run does not drive (a free object, gripper fingers) are then
    where the run had them at its start; the arm joints are set per state.
    """
    if arm.keyframe is None:
        mujoco.mj_resetData(arm.model, data)
    else:
        mujoco.mj_resetDataKeyframe(arm.model, data, arm.keyframe)


def close_up_camera(
    record: RunRecord,
    metrics: RunMetrics | None = None,
    ellipsoid_scale_rad: float = ELLIPSOID_SCALE_RAD,
    fovy_deg: float = 45.0,
) -> mujoco.MjvCamera:
    """A free camera on the tip's path, near enough that its ellipsoid is large in the frame.

    It looks at the centre of the box around the tip path and the goal (every
    tick's, for a goal that moved), from outside the arm (from beyond the
    path, seen from the base, turned 40 deg), so the links are behind the tip
    rather than in front of it, 25 deg from above, and from a distance at
    which the box, grown by the largest drawn ellipsoid, fits.

    Args:
        record: The run.
        metrics: Its metrics (computed here if None).
        ellipsoid_scale_rad: The scale the ellipsoid is drawn with.
        fovy_deg: The free camera's vertical field of view (the model's
            ``visual/global/fovy``, 45 deg by default) [deg].

    Returns:
        The camera, for :meth:`~iiwa_mj.view.renderer.RunRenderer.update_scene`.
    """
    points = np.vstack([record.tip, record.final_tip, record.goal_pos, record.goal])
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


def workspace_camera(
    arm: ArmModel, record: RunRecord, *, aspect: float = DEFAULT_WIDTH / DEFAULT_HEIGHT
) -> str | mujoco.MjvCamera:
    """The camera of the motion view and the stills: the model's own, else a free one that frames the run.

    With no camera in the model (``arm.camera`` None), a free camera looks
    from the iiwa workspace view's direction (:data:`WORKSPACE_AZIMUTH_DEG`,
    :data:`WORKSPACE_ELEVATION_DEG`) at the centre of a box around the arm's
    visible geoms (every body under the arm's root, gripper included) at a
    few poses of the run, the tip's path and the goal's; and from the nearest
    distance at which all of them lie within :data:`WORKSPACE_FILL` of the
    frame's edges.

    Args:
        arm: The run's arm.
        record: The run.
        aspect: Frame width over height.

    Returns:
        The model camera's name, or the free camera, for
        :meth:`~iiwa_mj.view.renderer.RunRenderer.update_scene`.
    """
    if arm.camera is not None:
        return arm.camera
    points = np.vstack([_arm_geom_corners(arm, record), record.tip, record.final_tip, record.goal_pos, record.goal])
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
