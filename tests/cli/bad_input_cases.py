"""Every bad input tried: the library call that must refuse it, and the ``iiwa-mj`` arguments for the same input.

Each :class:`BadInput` is a call into the library (which must raise
``InvalidInputError`` naming the field and the accepted values) and, where the
CLI can express it, the ``iiwa-mj`` arguments (which must exit 2 with one line
on stderr naming the flag); each :class:`Accepted` is an input that once failed
and must run. ``tests/cli/test_bad_input.py`` checks every case;
``scripts/docs/bad_inputs.py`` prints :func:`table`, the table of docs/errors.md.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import os
import tempfile
from collections.abc import Callable
from pathlib import Path

import mujoco
import numpy as np

from iiwa_mj.arm.loader import load_arm, load_model
from iiwa_mj.arm.profile import load_profile
from iiwa_mj.arm.sensor import Sensor
from iiwa_mj.arm.spec import Q0, QDOT_MAX, ArmSpec
from iiwa_mj.cli.main import main as cli_main
from iiwa_mj.control.controller import Controller
from iiwa_mj.control.fixture import sphere_fixture
from iiwa_mj.control.problem import IncrementProblem
from iiwa_mj.control.weights import ObjectiveWeights
from iiwa_mj.errors import InvalidInputError
from iiwa_mj.sim.config import Push, RunConfig
from iiwa_mj.sim.record import RECORD_FILE, SUMMARY_FILE
from iiwa_mj.sim.simulate import simulate

FILE = "{file}"
"""Stands for a file that exists, in CLI arguments (:func:`cli_result` makes one)."""
RUNS = "{runs}"
"""Stands for a folder of earlier output, in CLI arguments: ``RUNS/A-close`` holds a run (``record.npz``,
``summary.json``), ``RUNS/media-run`` a run and its media (``motion.gif``)."""
RUN_HOLDER = f"{RUNS}/A-close"

GOAL = (0.3, 0.5, 0.7)
RUN = ["run", "--goal", "0.3", "0.5", "0.7"]
MODELS = os.path.relpath(Path(__file__).resolve().parents[1] / "models")
"""Small models and profiles made for these cases (shown from the working folder: run from the repository root)."""
TWO_LINK = f"{MODELS}/two_link.xml"
MODEL_RUN = ["run", "--goal", "0.3", "0.2", "0.5"]


def _model_run(model: str, *extra: str, site: str = "tip", qdot_max: tuple[str, ...] = ("1", "1")) -> list[str]:
    return [*MODEL_RUN, "--model", model, "--site", site, "--qdot-max", *qdot_max, *extra]


def _load(
    model: str, site: str = "tip", qdot_max: tuple[float, ...] = (1.0, 1.0), **kwargs: object
) -> Callable[[], object]:
    return lambda: load_arm(ArmSpec(model=model, site=site, qdot_max=qdot_max, **kwargs))  # type: ignore[arg-type]


Q_UPPER = np.deg2rad([170, 120, 170, 120, 170, 120, 175])


@dataclasses.dataclass(frozen=True)
class BadInput:
    """One bad input.

    Attributes:
        what: What is wrong, for the table.
        call: The library call that must raise ``InvalidInputError``.
        field: The field the error must name.
        cli: The ``iiwa-mj`` arguments for the same input, or None where the
            CLI cannot express it (argparse's types make some impossible).
        flag: What the CLI's line must name (a flag, or argparse's 'argument --flag').
    """

    what: str
    call: Callable[[], object] | None
    field: str | None
    cli: list[str] | None = None
    flag: str | None = None


def _config(**kwargs: object) -> Callable[[], object]:
    return lambda: RunConfig(**{"goal": GOAL, **kwargs})  # type: ignore[arg-type]


def _q0_with(index: int, value: float) -> tuple[float, ...]:
    q = list(Q0)
    q[index] = value
    return tuple(q)


def _qs(values: tuple[float, ...]) -> list[str]:
    return [f"{v:g}" for v in values]


def _arm_lower_above_upper() -> object:
    # An ArmModel trusts what it is given; its limits change through with_limits, which checks them.
    arm = load_model()
    return arm.with_limits(np.r_[1.0, arm.q_lower[1:]], np.r_[0.5, arm.q_upper[1:]])


def _set_goal_nan() -> object:
    arm = load_model()
    data = mujoco.MjData(arm.model)
    data.qpos[arm.qpos_adr] = Q0
    mujoco.mj_forward(arm.model, data)
    controller = Controller(arm, 1 / 500, ObjectiveWeights(), np.array(GOAL), Q0, Sensor(arm).read(data))
    controller.set_goal(np.array([0.3, np.nan, 0.7]))
    return controller


NARROW_LOWER = (-1.0, -1.0, -1.0, 1.0, -1.0, -1.0, -1.0)
NARROW_UPPER = (1.0, 1.0, 1.0, 2.0, 1.0, 1.0, 1.0)

CASES: tuple[BadInput, ...] = (
    BadInput(
        "goal with a NaN", _config(goal=(0.3, float("nan"), 0.7)), "goal", [*RUN[:2], "0.3", "nan", "0.7"], "--goal"
    ),
    BadInput(
        "goal with an infinity",
        _config(goal=(0.3, 0.5, float("inf"))),
        "goal",
        [*RUN[:2], "0.3", "0.5", "inf"],
        "--goal",
    ),
    BadInput("goal of 2 numbers", _config(goal=(0.3, 0.5)), "goal", [*RUN[:2], "0.3", "0.5"], "argument --goal"),
    BadInput("goal not numbers", _config(goal="far"), "goal", [*RUN[:2], "0.3", "0.5", "far"], "argument --goal"),
    BadInput(
        "goal quaternion zero",
        _config(goal_quat=(0.0, 0.0, 0.0, 0.0)),
        "goal_quat",
        [*RUN, "--goal-quat", "0", "0", "0", "0"],
        "--goal-quat",
    ),
    BadInput(
        "goal quaternion 1e-12 long (taken for zero)",
        _config(goal_quat=(1e-12, 0.0, 0.0, 0.0)),
        "goal_quat",
        [*RUN, "--goal-quat", "1e-12", "0", "0", "0"],
        "--goal-quat",
    ),
    BadInput(
        "goal quaternion with a NaN",
        _config(goal_quat=(1.0, float("nan"), 0.0, 0.0)),
        "goal_quat",
        [*RUN, "--goal-quat", "1", "nan", "0", "0"],
        "--goal-quat",
    ),
    BadInput(
        "goal quaternion with an infinity",
        _config(goal_quat=(1.0, 0.0, 0.0, float("inf"))),
        "goal_quat",
        [*RUN, "--goal-quat", "1", "0", "0", "inf"],
        "--goal-quat",
    ),
    BadInput(
        "goal quaternion of 3 numbers",
        _config(goal_quat=(1.0, 0.0, 0.0)),
        "goal_quat",
        [*RUN, "--goal-quat", "1", "0", "0"],
        "argument --goal-quat",
    ),
    BadInput(
        # argparse takes four and cannot tie the fifth to the flag: it names the number left over.
        "goal quaternion of 5 numbers",
        _config(goal_quat=(1.0, 0.0, 0.0, 0.0, 0.5)),
        "goal_quat",
        [*RUN, "--goal-quat", "1", "0", "0", "0", "0.5"],
        "unrecognized arguments: 0.5",
    ),
    BadInput(
        "axis weight with a goal orientation",
        _config(goal_axis=(0.0, 0.0, 1.0), r=1.0),
        "r",
        [*RUN, "--goal-axis", "0", "0", "1", "--r", "1"],
        "--r",
    ),
    BadInput(
        "goal axis zero",
        _config(goal_axis=(0.0, 0.0, 0.0)),
        "goal_axis",
        [*RUN, "--goal-axis", "0", "0", "0"],
        "--goal-axis",
    ),
    BadInput(
        "goal axis with a NaN",
        _config(goal_axis=(0.0, float("nan"), 1.0)),
        "goal_axis",
        [*RUN, "--goal-axis", "0", "nan", "1"],
        "--goal-axis",
    ),
    BadInput(
        "goal axis with an infinity",
        _config(goal_axis=(0.0, float("-inf"), 1.0)),
        "goal_axis",
        [*RUN, "--goal-axis", "0", "-inf", "1"],
        "--goal-axis",
    ),
    BadInput(
        "goal axis of 2 numbers",
        _config(goal_axis=(0.0, 1.0)),
        "goal_axis",
        [*RUN, "--goal-axis", "0", "1"],
        "argument --goal-axis",
    ),
    BadInput(
        "goal axis with a goal quaternion",
        _config(goal_quat=(1.0, 0.0, 0.0, 0.0), goal_axis=(0.0, 0.0, 1.0)),
        "goal_axis",
        [*RUN, "--goal-quat", "1", "0", "0", "0", "--goal-axis", "0", "0", "1"],
        "argument --goal-axis",
    ),
    BadInput(
        "orientation tolerance zero",
        _config(goal_axis=(0.0, 0.0, 1.0), orientation_tolerance_deg=0.0),
        "orientation_tolerance_deg",
        [*RUN, "--goal-axis", "0", "0", "1", "--orientation-tolerance", "0"],
        "--orientation-tolerance",
    ),
    BadInput(
        "orientation tolerance negative",
        _config(goal_axis=(0.0, 0.0, 1.0), orientation_tolerance_deg=-0.1),
        "orientation_tolerance_deg",
        [*RUN, "--goal-axis", "0", "0", "1", "--orientation-tolerance", "-0.1"],
        "--orientation-tolerance",
    ),
    BadInput(
        "orientation tolerance over 10 deg",
        _config(goal_quat=(1.0, 0.0, 0.0, 0.0), orientation_tolerance_deg=10.5),
        "orientation_tolerance_deg",
        [*RUN, "--goal-quat", "1", "0", "0", "0", "--orientation-tolerance", "10.5"],
        "--orientation-tolerance",
    ),
    BadInput(
        "orientation tolerance NaN",
        _config(goal_quat=(1.0, 0.0, 0.0, 0.0), orientation_tolerance_deg=float("nan")),
        "orientation_tolerance_deg",
        [*RUN, "--goal-quat", "1", "0", "0", "0", "--orientation-tolerance", "nan"],
        "--orientation-tolerance",
    ),
    BadInput("r negative", _config(r=-1.0), "r", [*RUN, "--r", "-1"], "--r"),
    BadInput("r NaN", _config(r=float("nan")), "r", [*RUN, "--r", "nan"], "--r"),
    BadInput("r above 100", _config(r=1e4), "r", [*RUN, "--r", "1e4"], "--r"),
    BadInput("rate not dividing the physics rate", _config(rate_hz=300), "rate_hz", [*RUN, "--rate", "300"], "--rate"),
    BadInput("rate zero", _config(rate_hz=0), "rate_hz", [*RUN, "--rate", "0"], "--rate"),
    BadInput("rate negative", _config(rate_hz=-500), "rate_hz", [*RUN, "--rate", "-500"], "--rate"),
    BadInput("rate above 2 kHz", _config(rate_hz=4000), "rate_hz", [*RUN, "--rate", "4000"], "--rate"),
    BadInput("rate not whole", _config(rate_hz=500.5), "rate_hz", [*RUN, "--rate", "500.5"], "argument --rate"),
    BadInput(
        "tip offset of 2 numbers",
        _config(tip_offset=(0.0, 0.1)),
        "tip_offset",
        [*RUN, "--tip", "0", "0.1"],
        "argument --tip",
    ),
    BadInput(
        "tip offset NaN",
        _config(tip_offset=(0.0, 0.0, float("nan"))),
        "tip_offset",
        [*RUN, "--tip", "0", "0", "nan"],
        "--tip",
    ),
    BadInput(
        "tip offset 2 m (absurd)",
        _config(tip_offset=(0.0, 0.0, 2.0)),
        "tip_offset",
        [*RUN, "--tip", "0", "0", "2"],
        "--tip",
    ),
    BadInput("start of 6 numbers", _config(q0=(0.0,) * 6), "q0", [*RUN, "--q0", *["0"] * 6], "--q0"),
    BadInput(
        "start with a NaN",
        _config(q0=_q0_with(0, float("nan"))),
        "q0",
        [*RUN, "--q0", *_qs(_q0_with(0, float("nan")))],
        "--q0",
    ),
    BadInput(
        "start outside the joint limits",
        _config(q0=_q0_with(1, 2.2)),
        "q0",
        [*RUN, "--q0", *_qs(_q0_with(1, 2.2))],
        "--q0",
    ),
    BadInput(
        "start outside custom limits",
        _config(q_lower=NARROW_LOWER, q_upper=NARROW_UPPER, q0=(0.0,) * 7),
        "q0",
        [*RUN, "--q-lower", *_qs(NARROW_LOWER), "--q-upper", *_qs(NARROW_UPPER), "--q0", *["0"] * 7],
        "--q0",
    ),
    BadInput(
        "joint limits: lower above upper",
        _config(q_lower=(1.0, *NARROW_LOWER[1:]), q_upper=(0.5, *NARROW_UPPER[1:])),
        "q_lower",
        [*RUN, "--q-lower", "1", *_qs(NARROW_LOWER[1:]), "--q-upper", "0.5", *_qs(NARROW_UPPER[1:])],
        "--q-lower",
    ),
    BadInput(
        "joint limit beyond the model's",
        _config(q_upper=(3.5, *NARROW_UPPER[1:])),
        "q_upper",
        [*RUN, "--q-upper", "3.5", *_qs(NARROW_UPPER[1:])],
        "--q-upper",
    ),
    BadInput(
        "joint limits with a NaN",
        _config(q_lower=(float("nan"),) * 7),
        "q_lower",
        [*RUN, "--q-lower", *["nan"] * 7],
        "--q-lower",
    ),
    BadInput("model limits: lower above upper", _arm_lower_above_upper, "q_lower"),
    BadInput(
        "problem limits: lower above upper",
        lambda: IncrementProblem(Q_UPPER, -Q_UPPER, QDOT_MAX, 1 / 500, ObjectiveWeights()),
        "q_lower",
    ),
    BadInput(
        "problem speed limit zero",
        lambda: IncrementProblem(-Q_UPPER, Q_UPPER, np.r_[0.0, QDOT_MAX[1:]], 1 / 500, ObjectiveWeights()),
        "qdot_max",
    ),
    BadInput("max time zero", _config(max_time_s=0.0), "max_time_s", [*RUN, "--max-time", "0"], "--max-time"),
    BadInput(
        "max time under one tick", _config(max_time_s=1e-4), "max_time_s", [*RUN, "--max-time", "1e-4"], "--max-time"
    ),
    BadInput("max time 1 h", _config(max_time_s=3600.0), "max_time_s", [*RUN, "--max-time", "3600"], "--max-time"),
    BadInput("tolerance zero", _config(tolerance_m=0.0), "tolerance_m", [*RUN, "--tolerance", "0"], "--tolerance"),
    BadInput("tolerance 1 m", _config(tolerance_m=1.0), "tolerance_m", [*RUN, "--tolerance", "1"], "--tolerance"),
    BadInput("gain zero", _config(gain_per_s=0.0), "gain_per_s", [*RUN, "--gain", "0"], "--gain"),
    BadInput(
        "gain above one step per tick", _config(gain_per_s=1000.0), "gain_per_s", [*RUN, "--gain", "1000"], "--gain"
    ),
    BadInput("damping negative", _config(damping=-1e-4), "damping", [*RUN, "--damping", "-0.0001"], "--damping"),
    BadInput("damping 1", _config(damping=1.0), "damping", [*RUN, "--damping", "1"], "--damping"),
    BadInput(
        "tip speed cap zero",
        _config(max_tip_speed=0.0),
        "max_tip_speed",
        [*RUN, "--max-tip-speed", "0"],
        "--max-tip-speed",
    ),
    BadInput("fixture unknown", _config(fixture="cube"), "fixture", [*RUN, "--fixture", "cube"], "argument --fixture"),
    BadInput(
        "fixture radius zero",
        _config(fixture_radius=0.0),
        "fixture_radius",
        [*RUN, "--fixture-radius", "0"],
        "--fixture-radius",
    ),
    BadInput(
        "fixture radius negative",
        _config(fixture_radius=-3e-3),
        "fixture_radius",
        [*RUN, "--fixture-radius", "-0.003"],
        "--fixture-radius",
    ),
    BadInput(
        "fixture radius 1 m",
        _config(fixture_radius=1.0),
        "fixture_radius",
        [*RUN, "--fixture-radius", "1"],
        "--fixture-radius",
    ),
    BadInput(
        "fixture grid 1 ring",
        _config(fixture_grid=(1, 8)),
        "fixture_grid",
        [*RUN, "--fixture-grid", "1", "8"],
        "--fixture-grid",
    ),
    BadInput(
        "fixture grid 64 per ring",
        _config(fixture_grid=(8, 64)),
        "fixture_grid",
        [*RUN, "--fixture-grid", "8", "64"],
        "--fixture-grid",
    ),
    BadInput(
        "fixture grid not whole",
        _config(fixture_grid=(8.5, 8)),
        "fixture_grid",
        [*RUN, "--fixture-grid", "8.5", "8"],
        "argument --fixture-grid",
    ),
    BadInput(
        "fixture grid not a pair",
        _config(fixture_grid=8),
        "fixture_grid",
        [*RUN, "--fixture-grid", "8"],
        "argument --fixture-grid",
    ),
    BadInput("fixture radius zero (library, direct)", lambda: sphere_fixture(0.0), "fixture_radius"),
    BadInput("noise negative", _config(noise_m=-1e-4), "noise_m", [*RUN, "--noise", "-0.0001"], "--noise"),
    BadInput("noise 1 m", _config(noise_m=1.0), "noise_m", [*RUN, "--noise", "1"], "--noise"),
    BadInput(
        "push force NaN",
        lambda: Push(force=(float("nan"), 0.0, 0.0), start_s=0.5, duration_s=0.1),
        "push.force",
        [*RUN, "--push", "nan", "0", "0", "0.5", "0.1"],
        "--push FX FY FZ",
    ),
    BadInput(
        "push duration negative",
        lambda: Push(force=(10.0, 0.0, 0.0), start_s=0.5, duration_s=-0.1),
        "push.duration_s",
        [*RUN, "--push", "10", "0", "0", "0.5", "-0.1"],
        "--push DURATION",
    ),
    BadInput(
        "push after the time limit",
        _config(push=Push(force=(10.0, 0.0, 0.0), start_s=20.0, duration_s=0.1)),
        "push.start_s",
        [*RUN, "--push", "10", "0", "0", "20", "0.1"],
        "--push T0",
    ),
    BadInput("seed negative", _config(seed=-1), "seed", [*RUN, "--seed", "-1"], "--seed"),
    BadInput("seed not whole", _config(seed=1.5), "seed", [*RUN, "--seed", "1.5"], "argument --seed"),
    BadInput("new goal with a NaN (Controller.set_goal)", _set_goal_nan, "goal"),
    BadInput(
        "model loaded with another tip",
        lambda: simulate(RunConfig(goal=GOAL, tip_offset=(0.0, 0.0, 0.2)), load_model()),
        "arm",
    ),
    BadInput("scenarios at a bad rate", None, None, ["scenarios", "--rate", "7"], "--rate"),
    BadInput(
        "model file missing",
        lambda: ArmSpec(model=f"{MODELS}/missing.xml", site="tip", qdot_max=(1.0, 1.0)),
        "model",
        _model_run(f"{MODELS}/missing.xml"),
        "--model",
    ),
    BadInput(
        "model MuJoCo refuses",
        _load(f"{MODELS}/not_mjcf.xml"),
        "model",
        _model_run(f"{MODELS}/not_mjcf.xml"),
        "--model",
    ),
    BadInput(
        "site not in the model", _load(TWO_LINK, site="nope"), "site", _model_run(TWO_LINK, site="nope"), "--site"
    ),
    BadInput(
        "chain joint without a position servo",
        _load(f"{MODELS}/two_link_motor.xml"),
        "model",
        _model_run(f"{MODELS}/two_link_motor.xml"),
        "--model",
    ),
    BadInput(
        "unlimited joint without software limits",
        _load(f"{MODELS}/two_link_unlimited.xml"),
        "q_lower",
        _model_run(f"{MODELS}/two_link_unlimited.xml"),
        "--q-lower",
    ),
    BadInput(
        "joint not on the site's chain",
        _load(TWO_LINK, joints=("j1", "jx")),
        "joints",
        _model_run(TWO_LINK, "--joints", "j1", "jx"),
        "--joints",
    ),
    BadInput(
        "scene obstacle not a geom of the model",
        _load(TWO_LINK, scene_obstacles=("table",)),
        "scene_obstacles",
        _model_run(TWO_LINK, "--scene-obstacles", "table"),
        "--scene-obstacles",
    ),
    BadInput(
        "scene obstacles 'all' and a name",
        _load(TWO_LINK, scene_obstacles=("all", "table")),
        "scene_obstacles",
        _model_run(TWO_LINK, "--scene-obstacles", "all", "table"),
        "--scene-obstacles",
    ),
    BadInput(
        "speed limits of the wrong count",
        _load(TWO_LINK, qdot_max=(1.0, 1.0, 1.0)),
        "qdot_max",
        _model_run(TWO_LINK, qdot_max=("1", "1", "1")),
        "--qdot-max",
    ),
    BadInput(
        "speed limit zero",
        _load(TWO_LINK, qdot_max=(0.0, 1.0)),
        "qdot_max",
        _model_run(TWO_LINK, qdot_max=("0", "1")),
        "--qdot-max",
    ),
    BadInput(
        "speed limit negative",
        _load(TWO_LINK, qdot_max=(1.0, -1.0)),
        "qdot_max",
        _model_run(TWO_LINK, qdot_max=("1", "-1")),
        "--qdot-max",
    ),
    BadInput(
        "speed limit NaN",
        _load(TWO_LINK, qdot_max=(float("nan"), 1.0)),
        "qdot_max",
        _model_run(TWO_LINK, qdot_max=("nan", "1")),
        "--qdot-max",
    ),
    BadInput(
        "model without speed limits",
        lambda: ArmSpec(model=TWO_LINK, site="tip"),
        "qdot_max",
        [*MODEL_RUN, "--model", TWO_LINK, "--site", "tip"],
        "--qdot-max",
    ),
    BadInput("--site without --model", None, None, [*MODEL_RUN, "--site", "tip"], "--model"),
    BadInput(
        "--arm and --model together",
        None,
        None,
        [*_model_run(TWO_LINK), "--arm", f"{MODELS}/two_link.toml"],
        "--arm",
    ),
    BadInput(
        "start of the wrong count for the arm",
        lambda: RunConfig(goal=GOAL, arm=load_profile(f"{MODELS}/two_link.toml"), q0=(0.0, 0.0, 0.0)),
        "q0",
        [*MODEL_RUN, "--arm", f"{MODELS}/two_link.toml", "--q0", "0", "0", "0"],
        "--q0",
    ),
    BadInput(
        "profile with an unknown key",
        lambda: load_profile(f"{MODELS}/unknown_key.toml"),
        "arm",
        [*MODEL_RUN, "--arm", f"{MODELS}/unknown_key.toml"],
        "--arm",
    ),
    BadInput(
        "profile without a required key",
        lambda: load_profile(f"{MODELS}/missing_site.toml"),
        "arm",
        [*MODEL_RUN, "--arm", f"{MODELS}/missing_site.toml"],
        "--arm",
    ),
    BadInput(
        "profile file missing",
        lambda: load_profile(f"{MODELS}/nothere.toml"),
        "arm",
        [*MODEL_RUN, "--arm", f"{MODELS}/nothere.toml"],
        "--arm",
    ),
    BadInput("--out inside a file", None, None, [*RUN, "--max-time", "0.1", "--out", f"{FILE}/run"], "--out"),
    BadInput("--out holding an earlier run", None, None, [*RUN, "--max-time", "0.1", "--out", RUN_HOLDER], "--out"),
    BadInput(
        "scenarios --out holding earlier runs",
        None,
        None,
        ["scenarios", "--max-time", "0.1", "--out", RUNS],
        "--out",
    ),
    BadInput(
        "render into a folder holding media",
        None,
        None,
        ["render", f"{RUNS}/media-run", "--out", f"{RUNS}/media-run"],
        "--out",
    ),
    BadInput(
        "goal 1e308 m away",
        _config(goal=(1e308, 0.0, 0.0)),
        "goal",
        ["run", "--goal", "1e308", "0", "0"],
        "--goal",
    ),
    BadInput(
        "goal beyond ten times the reach",
        _config(goal=(12.0, 0.0, 0.0)),
        "goal",
        ["run", "--goal", "12", "0", "0"],
        "--goal",
    ),
)
"""Every bad input tried (the table of docs/errors.md)."""


@dataclasses.dataclass(frozen=True)
class Accepted:
    """An input that once failed on its own and now runs: the CLI must exit 0.

    Attributes:
        what: The input, for the table.
        cli: The ``iiwa-mj`` arguments.
    """

    what: str
    cli: list[str]


ACCEPTED: tuple[Accepted, ...] = (
    Accepted("tool tip at the flange (--tip 0 0 0)", [*RUN, "--tip", "0", "0", "0", "--max-time", "6"]),
    Accepted("tool tip of 1 nm (--tip 0 0 1e-9)", [*RUN, "--tip", "0", "0", "1e-9", "--max-time", "6"]),
    Accepted(
        "the tip at a model's own site (--tip 0 0 0)",
        [*_model_run(TWO_LINK, "--tip", "0", "0", "0")],
    ),
    Accepted("goal 5 m away (out of reach, not absurd)", ["run", "--goal", "5", "0", "0"]),
    Accepted(
        "goal quaternion not of unit length (normalised)",
        [*RUN, "--goal-quat", "0", "2", "0", "0", "--max-time", "0.05"],
    ),
    Accepted(
        "orientation tolerance 10 deg (the largest)",
        [*RUN, "--goal-axis", "0", "0", "-1", "--orientation-tolerance", "10", "--max-time", "0.05"],
    ),
    Accepted("--out holding a run, with --overwrite", [*RUN, "--max-time", "0.1", "--out", RUN_HOLDER, "--overwrite"]),
)
"""Inputs that must run (the table shows them after the refusals)."""


def library_error(case: BadInput) -> InvalidInputError | None:
    """The error the case's library call raises (None if it raised nothing, which is a failure)."""
    if case.call is None:
        return None
    try:
        case.call()
    except InvalidInputError as err:
        return err
    return None


def cli_result(args: list[str], folder: Path | None = None) -> tuple[int, str, str]:
    """Runs ``iiwa-mj`` in-process: exit status, stdout, stderr.

    Args:
        args: The arguments; ``FILE`` in them becomes a file made in ``folder``.
        folder: Where to make that file (a temporary folder if None).
    """
    with contextlib.ExitStack() as stack:
        if folder is None:
            folder = Path(stack.enter_context(tempfile.TemporaryDirectory()))
        file = folder / "a-file"
        file.write_text("not a folder\n")
        run = folder / "runs" / "A-close"
        media = folder / "runs" / "media-run"
        for path in (
            run / RECORD_FILE,
            run / SUMMARY_FILE,
            media / RECORD_FILE,
            media / SUMMARY_FILE,
            media / "motion.gif",
        ):
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text("an earlier run\n")
        args = [a.replace(FILE, str(file)).replace(RUNS, str(folder / "runs")) for a in args]
        out, err = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            status = cli_main(args)
        # Shown with the file's name, not the temporary folder's.
        return status, out.getvalue(), err.getvalue().replace(str(folder), "DIR")


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def table() -> tuple[list[str], int]:
    """The table of every case from real output (Markdown), and how many cases did not fail as they must.

    Returns:
        The table's lines (header, rule, one row per case, then one per accepted input) and the failures.
    """
    lines = ["| bad input | library: `InvalidInputError` | CLI (exit status, stderr) |", "|---|---|---|"]
    failures = 0
    for case in CASES:
        err = library_error(case)
        library = "-" if case.call is None else (f"`{err}`" if err is not None else "NOT REFUSED")
        if case.call is not None and (err is None or err.field != case.field):
            failures += 1
        cli = "-"
        if case.cli is not None:
            status, out, stderr = cli_result(case.cli)
            errors = stderr.strip().splitlines()
            cli = f"{status}: `{errors[0] if errors else ''}`"
            if status != 2 or len(errors) != 1 or out:
                failures += 1
        lines.append(f"| {_cell(case.what)} | {_cell(library)} | {_cell(cli)} |")
    for ok in ACCEPTED:
        status, out, stderr = cli_result(ok.cli)
        first = (out.strip().splitlines() or [""])[0]
        lines.append(f"| {_cell(ok.what)} | runs | {status}: `{' '.join(first.split())}` |")
        if status != 0:
            failures += 1
    return lines, failures
