"""``iiwa-mj run``: the controller driven to one goal, its summary printed as a table or as JSON."""

from __future__ import annotations

import argparse
import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from iiwa_mj.cli.goal_options import add_goal_options, add_orientation_options, orientation_fields, trajectory_spec
from iiwa_mj.cli.options import (
    RUN_FILES,
    Subparsers,
    add_arm_options,
    add_controller_options,
    add_overwrite,
    arm_spec,
    controller_overrides,
)
from iiwa_mj.cli.output import fmt_mm, json_ready
from iiwa_mj.control.orientation import OrientationGoal
from iiwa_mj.errors import InvalidInputError
from iiwa_mj.out_dir import check_out_dir
from iiwa_mj.sim.config import Push, RunConfig
from iiwa_mj.sim.record import RunSummary, save_run
from iiwa_mj.sim.simulate import simulate, start_on_trajectory


def add_parser(sub: Subparsers) -> None:
    """Adds the command to the subcommands ``sub``."""
    run = sub.add_parser(
        "run",
        help="run one goal, fixed or moving",
        description="Run the controller to one goal, or along a trajectory (--waypoints, --path), and summarise "
        "it. A trajectory's run starts with the tip at rest on its first point (unless --q0 is given) and lasts "
        "to its end and the settling on it, at most --max-time after the end.",
    )
    add_goal_options(run)
    add_orientation_options(run)
    run.add_argument("--r", type=float, default=0.0, help="axis weight [m^2/rad^2]; 0 = position only (default 0)")
    _add_pose_options(run)
    run.add_argument(
        "--view",
        action="store_true",
        help="show the run in the MuJoCo viewer, paced to real time; a fixed goal is the marker Ctrl + right-drag "
        "moves (needs a display, or xvfb-run; docs/viewer.md); no record is kept, --out is refused",
    )
    run.add_argument(
        "--realtime",
        action="store_true",
        help="pace the ticks to the wall clock: each starts at its deadline (a sleep, then a spin; a late tick at "
        "once, slots a whole period late dropped); the motion is the same, the summary adds lateness and "
        "deadline misses",
    )
    run.add_argument("--out", type=Path, default=None, metavar="DIR", help="save record.npz and summary.json here")
    add_overwrite(run, "a run")
    _add_disturbance_options(run)
    add_controller_options(run)
    add_arm_options(run)


def _add_pose_options(run: argparse.ArgumentParser) -> None:
    """Adds the tool tip, the start pose and the software joint limits."""
    run.add_argument(
        "--tip",
        type=float,
        nargs=3,
        default=None,
        metavar=("X", "Y", "Z"),
        help="tool tip in the control site's frame [m] (default: the iiwa's 0 0 0.1 along its flange axis; "
        "a profile's tip; the site itself for --model)",
    )
    run.add_argument(
        "--q0",
        type=float,
        nargs="+",
        metavar="Q",
        default=None,
        help="start pose [rad], one per arm joint (default: the report's q0 on the iiwa; a profile's q0; "
        "else the model's first keyframe, else its qpos0; with a trajectory, a pose with the tip on its first "
        "point)",
    )
    run.add_argument(
        "--q-lower",
        type=float,
        nargs="+",
        metavar="Q",
        default=None,
        help="software joint lower limits [rad], one per arm joint, inside the model's (default the model's)",
    )
    run.add_argument(
        "--q-upper",
        type=float,
        nargs="+",
        metavar="Q",
        default=None,
        help="software joint upper limits [rad], one per arm joint, inside the model's (default the model's)",
    )


def _add_disturbance_options(run: argparse.ArgumentParser) -> None:
    """Adds what disturbs a run: measurement noise (and its seed), a push, obstacles."""
    run.add_argument(
        "--noise",
        type=float,
        default=0.0,
        metavar="SIGMA",
        help="Gaussian noise on the measured tip position, standard deviation [m]; the run goes on to --max-time",
    )
    run.add_argument(
        "--push",
        type=float,
        nargs=5,
        default=None,
        metavar=("FX", "FY", "FZ", "T0", "DURATION"),
        help="force [N] on the last link from T0 for DURATION [s]; the run goes on to --max-time",
    )
    run.add_argument("--seed", type=int, default=0, help="seed of the measurement noise (default 0)")
    run.add_argument(
        "--obstacle",
        nargs="+",
        action="append",
        default=None,
        metavar="WORD",
        help="an obstacle in the world, kept at the safety distance: 'sphere X Y Z R' or "
        "'box X Y Z HX HY HZ' [m]; repeatable",
    )


def execute(args: argparse.Namespace) -> int:
    """``iiwa-mj run``: one run to one goal, its summary printed (and saved with ``--out``)."""
    arm = arm_spec(args)  # first: with --model it takes --q-lower and --q-upper as the arm's own
    push = None
    if args.push is not None:
        fx, fy, fz, t0, duration = args.push
        push = Push(force=(fx, fy, fz), start_s=t0, duration_s=duration)
    trajectory = trajectory_spec(args)
    config = RunConfig(
        goal=None if args.goal is None else tuple(args.goal),
        trajectory=trajectory,
        track_from_s=args.track_from,
        realtime=args.realtime,
        r=args.r,
        arm=arm,
        tip_offset=None if args.tip is None else tuple(args.tip),
        q0=None if args.q0 is None else tuple(args.q0),
        push=push,
        q_lower=None if args.q_lower is None else tuple(args.q_lower),
        q_upper=None if args.q_upper is None else tuple(args.q_upper),
        noise_m=args.noise,
        seed=args.seed,
        # Each obstacle the kind and its numbers as typed (Obstacle.parse reads them).
        obstacles=() if args.obstacle is None else tuple(args.obstacle),
        **orientation_fields(args),
        **controller_overrides(args),
    )
    if args.view and args.out is not None:
        raise InvalidInputError("out", "with --view no record is kept; accepted: --view or --out, not both")
    check_out_dir(args.out, overwrite=args.overwrite, holds=RUN_FILES, what="a run")
    if trajectory is not None and args.q0 is None:
        config = start_on_trajectory(config)
    if args.view:
        from iiwa_mj.cli.view import view_config  # the viewer's imports only when it is asked for

        return view_config(config, max_time_s=args.max_time, as_json=args.json)
    result = simulate(config)
    if args.out is not None:
        save_run(args.out, result.record, result.summary, config.to_dict())
    if args.json:
        print(json.dumps(json_ready(result.summary.to_dict())))
    else:
        _print_summary(result.summary, config.orientation_goal(), config.orientation_tolerance_deg)
        if args.out is not None:
            print(f"saved to {args.out}/")
    return 0


def _print_summary(summary: RunSummary, orientation: OrientationGoal | None, tolerance_deg: float) -> None:
    rows = [
        ("status", summary.status),
        ("ticks", str(summary.ticks)),
        ("simulated time", f"{summary.sim_time_s:.3f} s"),
        ("final error", f"{fmt_mm(summary.final_error_m)} mm"),
        (
            "worst error after 3 mm" if orientation is None else "worst error after capture",
            f"{fmt_mm(summary.max_error_after_capture_m, 3)} mm",
        ),
        *orientation_rows(summary.to_dict(), orientation, tolerance_deg),
        ("tool-axis tilt", f"{summary.tilt_deg:.2f} deg (max {summary.max_tilt_deg:.2f})"),
        ("min joint-limit margin", f"{summary.min_limit_margin_rad:.4f} rad"),
        ("max |dq|/(qdot_max dt)", f"{summary.max_speed_ratio:.6f}"),
        ("held ticks", _holds_text(summary)),
        ("fixture", _fixture_text(summary.fixture)),
        ("fixture gave way", f"{summary.fixture_slack_ticks} ticks"),
        ("mean OSQP iterations", f"{summary.mean_iterations:.1f}"),
    ]
    if summary.min_distance_floor_m is not None or summary.min_distance_self_m is not None:
        nearest = ", ".join(
            f"{kind} {fmt_mm(value, 1)} mm"
            for kind, value in (
                ("floor", summary.min_distance_floor_m),
                ("self", summary.min_distance_self_m),
                ("obstacle", summary.min_distance_obstacle_m),
            )
            if value is not None
        )
        if summary.separated_pairs:
            nearest += f" ({summary.separated_pairs} pairs proven apart, not watched)"
        rows.append(("nearest pairs", nearest))
        rows.append(
            ("distance rows", f"acted {summary.distance_active_ticks} ticks, gave way {summary.distance_relaxed_ticks}")
        )
        if summary.start_clearance_m is not None:
            rows.append(
                ("start clearance", f"{fmt_mm(summary.start_clearance_m, 1)} mm (the nearest pair at the start)")
            )
    rows.append(("recoveries", _recoveries_text(summary)))
    if summary.best_error_m < summary.final_error_m:
        rows.insert(4, ("best error", f"{fmt_mm(summary.best_error_m)} mm"))
    rows.extend(_tracking_rows(summary))
    rows.extend(realtime_rows(summary.realtime))
    width = max(len(k) for k, _ in rows)
    for key, value in rows:
        print(f"{key:<{width}}  {value}")


def _recoveries_text(summary: RunSummary) -> str:
    """The recoveries, and a position goal's checked transfers and plans where it made any."""
    text = str(summary.recoveries)
    if summary.lines or summary.plans:
        text += f" ({summary.lines} on a certified line, {summary.plans} planned"
        if summary.plans:
            text += (
                f": {1e3 * summary.plan_time_total_s:.1f} ms planning, longest {1e3 * summary.plan_time_max_s:.1f} ms,"
                f" paths {summary.path_length_rad:.2f} rad"
            )
        text += ")"
    return text


ORIENTATION_ROWS = (
    ("final_orientation_error_deg", "final angle error"),
    ("max_orientation_error_after_capture_deg", "worst angle after capture"),
)
"""The summary's orientation figures [deg] and their rows' names: a row each where the summary has the key. For
a goal with an orientation both "after capture" rows count from the pose's capture: the tip within the sphere and
the orientation within the cone."""


def orientation_rows(
    summary: Mapping[str, Any], orientation: OrientationGoal | None, tolerance_deg: float
) -> list[tuple[str, str]]:
    """The goal orientation and the summary's orientation figures as table rows; none for a position goal."""
    if orientation is None:
        return []
    if orientation.quat is not None:
        goal = f"pose, quaternion (w x y z) {_numbers(orientation.quat)}"
    else:
        goal = f"tool axis {_numbers(orientation.axis)}, roll free"
    rows = [("orientation goal", f"{goal}; tolerance {tolerance_deg:g} deg")]
    for key, name in ORIENTATION_ROWS:
        if key in summary:
            value = summary[key]
            rows.append((name, f"{'-' if value is None else f'{float(value):.4f}'} deg"))
    return rows


def _numbers(values: tuple[float, ...]) -> str:
    return " ".join(f"{v:.6g}" for v in values)


def realtime_rows(figures: Mapping[str, Any] | None) -> list[tuple[str, str]]:
    """A paced run's figures (:meth:`iiwa_mj.sim.realtime.Pacer.figures`) as table rows; none unpaced."""
    if figures is None:
        return []
    return [
        (
            "real time",
            f"{figures['ticks']} ticks in {figures['wall_time_s']:.3f} s wall; lateness p50 "
            f"{1e6 * figures['lateness_p50_s']:.1f} us, p99 {1e6 * figures['lateness_p99_s']:.1f} us, "
            f"max {1e6 * figures['lateness_max_s']:.1f} us",
        ),
        (
            "deadline misses",
            f"{figures['deadline_misses']} (late by over half a period, or work over a period); "
            f"{figures['dropped_slots']} slots dropped",
        ),
    ]


def _tracking_rows(summary: RunSummary) -> list[tuple[str, str]]:
    """The tracking figures of a goal that moved (none for a fixed goal)."""
    if summary.tracking_ticks is None:
        return []
    if not summary.tracking_ticks:
        return [("tracking", "no tick of the moving goal after --track-from")]
    rows = [
        (
            "tracking error",
            f"RMS {fmt_mm(summary.tracking_rms_m, 3)} mm, p95 {fmt_mm(summary.tracking_p95_m, 3)} mm, "
            f"max {fmt_mm(summary.tracking_max_m, 3)} mm over {summary.tracking_ticks} ticks",
        ),
        ("tracking lag", f"{1e3 * (summary.tracking_lag_s or 0.0):.2f} ms"),
        ("outside the tube", f"{summary.tracking_outside_ticks} ticks after capture"),
    ]
    if summary.time_scale_min is not None:
        rows.append(("time scale", f"min {summary.time_scale_min:.3f}, delay {summary.time_delay_s or 0.0:.3f} s"))
    return rows


def _fixture_text(fixture: Mapping[str, Any] | None) -> str:
    if fixture is None:
        return "none"
    n, m = fixture["grid"]
    return (
        f"sphere r = {1e3 * float(fixture['radius_m']):g} mm, {n}x{m} faces, "
        f"inner radius {1e3 * float(fixture['inner_radius_m']):.3f} mm"
    )


def _holds_text(summary: RunSummary) -> str:
    if not summary.holds:
        return "0"
    reasons = ", ".join(f"{name} {count}" for name, count in summary.holds_by_reason.items())
    return f"{summary.holds} ({reasons})"
