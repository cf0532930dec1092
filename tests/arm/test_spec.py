"""The arm's boundary: an ArmSpec checks its values when made, loading checks what only the model can tell."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from iiwa_mj.arm.loader import compile_arm, load_arm
from iiwa_mj.arm.spec import BUILTIN_ARM, DEFAULT_TIP_OFFSET, ArmSpec
from iiwa_mj.errors import InvalidInputError
from iiwa_mj.sim.config import RunConfig

SERVO_OUTSIDE_XML = """
<mujoco model="servo_outside">
  <compiler angle="radian" autolimits="true"/>
  <worldbody>
    <body name="l1" pos="0 0 0.5">
      <joint name="j1" axis="0 0 1" range="-1 1"/>
      <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.03" mass="1"/>
      <body name="l2" pos="0.3 0 0">
        <joint name="j2" axis="0 0 1" range="-2 2"/>
        <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.03" mass="1"/>
        <site name="tip" pos="0.3 0 0"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <position joint="j1" kp="100" kv="10" ctrlrange="2 3"/>
    <position joint="j2" kp="100" kv="10"/>
  </actuator>
</mujoco>"""
"""A two-link arm whose first servo can only be commanded to [2, 3] rad, outside its joint's range [-1, 1]."""

TWO_LINK = Path(__file__).resolve().parents[1] / "models" / "two_link.xml"


@pytest.mark.parametrize(
    ("field", "value", "detail"),
    [
        ("qdot_max", (1.0, -1.0), "joint2: -1 rad/s; accepted: every entry in [0.0001, 100] rad/s"),
        ("qdot_max", (1.0, 1e3), "joint2: 1000 rad/s; accepted: every entry in [0.0001, 100] rad/s"),
        ("q0", (0.0, float("nan")), "[0.0, nan] holds a NaN or infinity; accepted: 2 finite numbers [rad]"),
        ("q_lower", "low", "expected numbers, got 'low'; accepted: finite numbers [rad]"),
        (
            "tip_offset",
            (0.0, 0.0, 0.9),
            "the tool is 0.900 m long; accepted: 3 numbers [m] at most 0.5 m from the flange",
        ),
    ],
)
def test_a_spec_refuses_a_malformed_value_when_made(field: str, value: object, detail: str) -> None:
    """Speed limits, start pose, software limits and the tip are checked by ArmSpec itself, naming the field."""
    values: dict[str, Any] = {"model": str(TWO_LINK), "site": "tip", "qdot_max": (1.0, 1.0), field: value}
    with pytest.raises(InvalidInputError) as info:
        ArmSpec(**values)
    assert (info.value.field, info.value.detail) == (field, detail)


@pytest.mark.parametrize(("field", "unit"), [("qdot_max", "rad/s"), ("q0", "rad")])
def test_a_builtin_spec_of_the_wrong_count_loads_no_arm(field: str, unit: str) -> None:
    """Six numbers for the iiwa's seven joints make a spec (it knows no joints) and fail at load_arm and RunConfig."""
    values: dict[str, Any] = {field: (1.0,) * 6}
    spec = ArmSpec(**values)
    detail = f"expected 7 numbers, got 6; accepted: 7 finite numbers [{unit}]"
    for call in (lambda: load_arm(spec), lambda: RunConfig(goal=(0.3, 0.2, 0.5), arm=spec)):
        with pytest.raises(InvalidInputError) as info:
            call()
        assert (info.value.field, info.value.detail) == (field, detail)


def test_a_file_spec_of_the_wrong_count_names_the_arm_joints() -> None:
    """A start pose of three numbers for a two-joint model fails at load, naming the joints it should match."""
    spec = ArmSpec(model=str(TWO_LINK), site="tip", qdot_max=(1.0, 1.0), q0=(0.0, 0.0, 0.0))
    with pytest.raises(InvalidInputError) as info:
        load_arm(spec)
    assert info.value.field == "q0"
    assert info.value.detail == (
        "expected 2 numbers (one per arm joint ['j1', 'j2']), got 3; accepted: 2 numbers [rad]"
    )


def test_a_servo_range_that_misses_its_joint_range_is_refused_at_load(tmp_path: Path) -> None:
    """A servo commandable only outside its joint's range leaves the arm no range there: load_arm names q_lower."""
    path = tmp_path / "servo_outside.xml"
    path.write_text(SERVO_OUTSIDE_XML)
    spec = ArmSpec(model=str(path), site="tip", qdot_max=(1.0, 1.0))
    for call in (lambda: load_arm(spec), lambda: RunConfig(goal=(0.3, 0.2, 0.5), arm=spec)):
        with pytest.raises(InvalidInputError) as info:
            call()
        assert info.value.field == "q_lower"
        assert info.value.detail == (
            "joint1: lower limit 2 rad is not below its upper limit 1 rad; accepted: q_lower < q_upper for every joint"
        )


def test_load_arm_checks_a_tip_it_is_given_and_trusts_the_specs() -> None:
    """A tip passed to load_arm is checked there; with none, the spec's own (checked when made) is the tip."""
    with pytest.raises(InvalidInputError) as info:
        load_arm(BUILTIN_ARM, (0.0, 0.0, 0.9))
    assert info.value.field == "tip_offset"
    spec = ArmSpec(tip_offset=(0.0, 0.01, 0.2))
    np.testing.assert_array_equal(load_arm(spec).tip_offset, (0.0, 0.01, 0.2))
    np.testing.assert_array_equal(load_arm().tip_offset, DEFAULT_TIP_OFFSET)


def test_a_run_config_loads_the_arm_its_checked_fields_name() -> None:
    """RunConfig.load_arm compiles the config's spec, tip and obstacles as load_arm would from the same values."""
    config = RunConfig(goal=(0.3, 0.2, 0.5), tip_offset=(0.0, 0.0, 0.15), obstacles=[["sphere", 0.4, 0.0, 0.6, 0.05]])
    arm, same = config.load_arm(), load_arm(config.arm, config.tip_offset, config.obstacles)
    np.testing.assert_array_equal(arm.tip_offset, (0.0, 0.0, 0.15))
    assert arm.obstacles == config.obstacles == same.obstacles and arm.obstacle_geoms == same.obstacle_geoms
    np.testing.assert_array_equal(arm.model.site_pos, same.model.site_pos)
    trusted = compile_arm(config.arm, np.asarray(config.tip_offset), config.obstacles)
    np.testing.assert_array_equal(trusted.model.geom_size, same.model.geom_size)
