"""Obstacles from the arm's own scene: the geoms of a model, off the arm, that an ``ArmSpec`` names.

A table or a post already in a user's MJCF can be kept from as ``--obstacle``
ones are (``ArmSpec.scene_obstacles``); the obstacles a run adds are in
:mod:`iiwa_mj.arm.obstacles`.
"""

from __future__ import annotations

import logging

import mujoco

from iiwa_mj.arm.spec import SCENE_OBSTACLES_ALL
from iiwa_mj.errors import InvalidInputError

logger = logging.getLogger(__name__)

_PLANE = int(mujoco.mjtGeom.mjGEOM_PLANE)


def _hanging_from(model: mujoco.MjModel, roots: set[int]) -> set[int]:
    """The bodies in ``roots`` and every body below one of them."""
    below: set[int] = set()
    for body in range(1, model.nbody):  # a parent's id is always below its children's
        if body in roots or int(model.body_parentid[body]) in below:
            below.add(body)
    return below


def scene_obstacle_geoms(
    model: mujoco.MjModel,
    tip_site_id: int,
    goal_body_id: int,
    selection: tuple[str, ...] | str | None,
    added: tuple[int, ...] = (),
    where: str = "the model",
) -> tuple[int, ...]:
    """The geom ids of the scene obstacles ``selection`` names, in the compiled ``model``.

    A scene geom is one that is not on the arm (the bodies from the world to
    the tip's body, and every body hanging from them: a gripper's fingers
    ride with the arm), not on the goal marker's body, not a plane welded to
    the world (the floor rows keep the arm from those already) and not an
    obstacle iiwa_mj added (``added``). Such a geom may move (a mocap body, a
    free or jointed body): the collision rows then measure its pairs every
    tick (:func:`iiwa_mj.control.collision.pairs.pair_motion`).

    Args:
        model: The compiled model, the iiwa_mj additions in: ids are read
            from it, so they are right however the additions shifted them.
        tip_site_id: The tool tip's site.
        goal_body_id: The goal marker's body (-1: none).
        selection: ``'all'`` (every scene geom that collides: ``contype`` or
            ``conaffinity`` nonzero), geom names (any scene geom, a
            visual-only one too: the user marked it), or None (none).
        added: Geom ids of the obstacles iiwa_mj added.
        where: How errors name the model.

    Returns:
        Geom ids, in the model's order for ``'all'``, in the given order for names.

    Raises:
        InvalidInputError: Naming 'scene_obstacles' and the accepted names
            when a name is not a geom of the model, or names a geom on the
            arm, on the goal marker or a fixed plane.
    """
    if not selection:
        return ()
    tip_body = int(model.site_bodyid[tip_site_id])
    path = set()
    body = tip_body
    while body > 0:
        path.add(body)
        body = int(model.body_parentid[body])
    on_arm = _hanging_from(model, path)
    on_goal = _hanging_from(model, {goal_body_id}) if goal_body_id > 0 else set()
    skip = set(added)

    def why_not(geom: int) -> str:
        body = int(model.geom_bodyid[geom])
        name = repr(model.body(body).name or body)
        if body in path:
            return f"is on the arm (its body {name})"
        if body in on_arm:
            return f"rides on the arm (body {name} hangs from it)"
        if body in on_goal:
            return "is on the goal marker"
        if int(model.geom_type[geom]) == _PLANE and int(model.body_weldid[body]) == 0:
            return "is a fixed plane (the floor rows keep the arm from it already)"
        if geom in skip:
            return "is an obstacle iiwa_mj added (--obstacle)"
        return ""

    scene = [g for g in range(model.ngeom) if not why_not(g)]
    if selection == SCENE_OBSTACLES_ALL:
        found = tuple(g for g in scene if model.geom_contype[g] or model.geom_conaffinity[g])
        logger.debug("scene obstacles 'all': %d geoms", len(found))
        return found
    names = [model.geom(g).name for g in scene if model.geom(g).name]
    accepted = (
        f"accepted: {SCENE_OBSTACLES_ALL!r}, or geoms of the scene off the arm: {names}"
        if names
        else f"accepted: {SCENE_OBSTACLES_ALL!r} (the scene has no named geom off the arm)"
    )
    geoms = []
    for name in selection:
        geom = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)
        if geom < 0:
            raise InvalidInputError("scene_obstacles", f"no geom {name!r} in {where}; {accepted}")
        reason = why_not(geom)
        if reason:
            raise InvalidInputError("scene_obstacles", f"geom {name!r} {reason}; {accepted}")
        geoms.append(geom)
    return tuple(geoms)
