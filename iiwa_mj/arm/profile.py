"""Arm profiles: a small TOML file that says which model, site, joints, speed limits and start pose to drive.

::

    name = "ur5e-like"              # optional: a short name for tables
    model = "ur5e_like.xml"         # MJCF path, relative to the profile
    site = "tool0"                  # the control site
    joints = ["shoulder_pan", ...]  # optional: the arm joints, chain order
    qdot_max = [3.1416, ...]        # joint speed limits [rad/s]
    q0 = [0.0, -1.57, ...]          # optional: start pose [rad] (else keyframe 0, else qpos0)
    tip = [0.0, 0.0, 0.1]           # optional: tool tip in the site's frame [m]
    q_lower = [...]                 # optional: software limits [rad] (needed for unlimited joints)
    q_upper = [...]
    obstacles = ["table", "post"]   # optional: scene geoms to keep the arm from, or "all"

The built-in iiwa 14 ships as ``models/iiwa14.toml`` and is what every command
drives when given no arm.
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

from iiwa_mj.arm.loader import models_dir
from iiwa_mj.arm.spec import ArmSpec
from iiwa_mj.errors import InvalidInputError

REQUIRED_KEYS = ("model", "site", "qdot_max")
OPTIONAL_KEYS = ("name", "joints", "q0", "tip", "q_lower", "q_upper", "obstacles")
BUILTIN_PROFILE = "iiwa14.toml"
"""The built-in arm's profile, in :func:`iiwa_mj.arm.loader.models_dir`."""


def read_toml(path: Path, field: str, what: str) -> dict[str, object]:
    """A TOML file's table (an arm profile, a sweep file).

    Raises:
        InvalidInputError: Naming ``field`` and the file when it cannot be read or is not TOML.
    """
    try:
        return tomllib.loads(Path(path).read_text())
    except OSError as err:
        raise InvalidInputError(field, f"{path}: cannot read it ({err.strerror}); accepted: {what}") from err
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise InvalidInputError(field, f"{path}: not TOML ({err}); accepted: {what}") from err


def builtin_profile_path() -> Path:
    """The path of the iiwa 14's profile."""
    return models_dir() / BUILTIN_PROFILE


def load_profile(path: str | Path) -> ArmSpec:
    """Reads an arm profile.

    Args:
        path: The TOML file.

    Returns:
        The arm it names (``model`` resolved against the profile's folder).

    Raises:
        InvalidInputError: Naming 'arm', the file and what is wrong: it cannot
            be read, is not TOML, has an unknown key or lacks a required one,
            or a value is malformed.
    """
    path = Path(path)
    accepted = f"accepted: the keys {list(REQUIRED_KEYS)} (required) and {list(OPTIONAL_KEYS)} (optional)"
    values = read_toml(path, "arm", "an arm profile (.toml)")
    unknown = sorted(set(values) - set(REQUIRED_KEYS) - set(OPTIONAL_KEYS))
    if unknown:
        raise InvalidInputError("arm", f"{path}: unknown key {unknown[0]!r}; {accepted}")
    missing = [key for key in REQUIRED_KEYS if key not in values]
    if missing:
        raise InvalidInputError("arm", f"{path}: missing key {missing[0]!r}; {accepted}")
    for key in ("model", "site", "name"):
        if key in values and not isinstance(values[key], str):
            raise InvalidInputError("arm", f"{path}: {key} = {values[key]!r}; accepted: a string")
    model = Path(values["model"]).expanduser()
    if not model.is_absolute():
        model = path.resolve().parent / model
    fields: dict[str, Any] = {  # TOML values, checked by ArmSpec
        "model": str(model),
        "site": values["site"],
        "name": values.get("name", path.stem),
        "profile": str(path),
    }
    for key, field in (("joints", "joints"), ("qdot_max", "qdot_max"), ("q0", "q0"), ("tip", "tip_offset")):
        if key in values:
            if not isinstance(values[key], list):
                raise InvalidInputError("arm", f"{path}: {key} = {values[key]!r}; accepted: a list")
            fields[field] = tuple(values[key])
    for key in ("q_lower", "q_upper"):
        if key in values:
            if not isinstance(values[key], list):
                raise InvalidInputError("arm", f"{path}: {key} = {values[key]!r}; accepted: a list")
            fields[key] = tuple(values[key])
    if "obstacles" in values:
        obstacles = values["obstacles"]
        if not isinstance(obstacles, list | str):
            raise InvalidInputError(
                "arm", f'{path}: obstacles = {obstacles!r}; accepted: a list of geom names, or "all"'
            )
        fields["scene_obstacles"] = obstacles if isinstance(obstacles, str) else tuple(obstacles)
    try:
        return ArmSpec(**fields)
    except InvalidInputError as err:
        raise InvalidInputError("arm", f"{path}: {err}") from err
