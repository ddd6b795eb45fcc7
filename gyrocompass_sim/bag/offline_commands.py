"""Subcommands ``replay``, ``compare`` and ``generate`` of ``gyrocompass-sim`` (offline bag work)."""

from __future__ import annotations

import argparse
import math
import os
import sys

from ..core.params import ParameterError, check_range, read_yaml, resolve
from ..outputs import check_bag, check_folder, remove_bag
from ..progress import Progress
from ..rosmsg.contract import TOPIC_FIX, TOPIC_HEADING, TOPIC_ODOM, TOPIC_VEL
from .bagio import BagError, bag_info

NODE_NAMES = ("gyrocompass_node", "/gyrocompass_node", "/**")
"""Node names of a parameter file that apply to the compass (others are refused, not ignored)."""


def _node_parameters(path: str | None, overrides: dict[str, object]) -> dict[str, object]:
    """Node parameters from a ROS parameter file (``gyrocompass_node: ros__parameters:``) plus overrides.

    The file must be a mapping of node names (:data:`NODE_NAMES`) to ``{ros__parameters: {...}}``; any
    other node name (a misspelling would silently configure nothing) or layout is a ParameterError."""
    values: dict[str, object] = {}
    if path:
        where = f"--params-file {path}"
        document = read_yaml(path, "--params-file")
        if not isinstance(document, dict):
            raise ParameterError(
                f"{where}: expected 'gyrocompass_node: ros__parameters: ...', got a {type(document).__name__}"
            )
        for node, body in document.items():
            if node not in NODE_NAMES:
                raise ParameterError(
                    f"{where}: node {node!r} is not gyrocompass_node (allowed: {', '.join(NODE_NAMES)})"
                )
            if not isinstance(body, dict) or set(body) != {"ros__parameters"}:
                raise ParameterError(f"{where}: {node}: expected exactly one key 'ros__parameters'")
            parameters = body["ros__parameters"]
            if not isinstance(parameters, dict):
                raise ParameterError(f"{where}: {node}: ros__parameters is not a mapping")
            values.update(parameters)
    values.update({k: v for k, v in overrides.items() if v is not None})
    values.pop("use_sim_time", None)
    return values


def _compass_overrides(args: argparse.Namespace) -> dict[str, object]:
    return {
        "compass": args.compass,
        "design_latitude_deg": args.design_latitude_deg,
        "rate_hz": args.rate_hz,
        "start": args.start,
        "seed": args.seed,
        "torque_psd": None if args.torque_psd is None else [0.0, 0.0, float(args.torque_psd), 0.0],
        "velocity_source": args.velocity_source,
        "start_heading_error_deg": args.start_heading_error_deg,
        "accel_window_s": args.accel_window_s,
        "damping": args.damping,
        "valve": args.valve,
    }


def cmd_replay(args: argparse.Namespace) -> int:
    """Run the compass model over a bag's recorded ship motion into a new bag."""
    from ..sensor.config import PipelineConfig
    from .replay import replay

    output = check_bag("--output", args.output, args.overwrite)
    if not os.path.exists(args.bag):  # before an old output is removed
        raise ParameterError(f"{args.bag}: no such bag")
    config = PipelineConfig.from_mapping(_node_parameters(args.params_file, _compass_overrides(args)))
    config.compass_parameters()  # a bad compass file: one line, before the bag is created
    if args.overwrite:
        remove_bag(output)
    try:
        with Progress("replay", sys.stderr) as progress:
            stats = replay(
                args.bag,
                output,
                config,
                fix_topic=args.fix_topic,
                vel_topic=args.vel_topic,
                odom_topic=args.odom_topic,
                diagnostics_period_s=check_range(
                    "--diagnostics-period-s", args.diagnostics_period_s, 0.0, 1e7, unit=" s"
                ),
                progress=progress.update,
            )
    except BagError as error:
        raise ParameterError(str(error)) from None
    print(
        f"replayed {stats.inputs} input messages, {stats.duration_s:.1f} s of bag time: "
        f"{stats.ticks} ticks, {stats.outputs} output messages -> {args.output}"
    )
    return 0


def cmd_compare(args: argparse.Namespace) -> int:
    """Compare a recording (or a set of random-torque recordings) with theory; exit 1 if a check fails."""
    from .compare import compare, write_report

    report_dir = check_folder("--report", args.report, args.overwrite)
    if args.compass is not None:
        resolve(args.compass)  # a bad compass name or file: one line, before reading the bags
    if args.reference is not None and not os.path.exists(args.reference):
        raise ParameterError(f"--reference {args.reference}: no such bag")
    try:
        report = compare(
            args.bags,
            compass=args.compass,
            torque_psd_z=args.torque_psd or 0.0,
            fix_topic=args.fix_topic,
            vel_topic=args.vel_topic,
            reference=args.reference,
        )
    except BagError as error:
        raise ParameterError(str(error)) from None
    path = write_report(report, report_dir)
    print(f"{report.kind}: {report.verdict} ({len(report.checks)} checks)")
    for check in report.checks:
        result = "info" if check.passed is None else ("pass" if check.passed else "FAIL")
        tolerance = "" if check.tolerance is None else f" (tolerance {check.tolerance:.3g})"
        print(f"  {result:4s}  {check.name}: {check.value:.4g} {check.unit}{tolerance}")
    print(f"report: {path}")
    return 0 if report.passed else 1


def cmd_generate(args: argparse.Namespace) -> int:
    """Write a bag with a scenario's inputs and the compass node's outputs (how bags/ is made)."""
    from .generate import generate

    output = check_bag("--output", args.output, args.overwrite)
    compass = _node_parameters(args.params_file, _compass_overrides(args))
    compass.setdefault("publish_true_heading", False)
    compass.setdefault("damping", "none")  # generate makes the paper's (undamped) sample bags
    from ..sensor.config import PipelineConfig

    params = PipelineConfig.from_mapping(compass).compass_parameters()
    limit = math.degrees(params.latitude_limit)
    ship = {
        "scenario": args.scenario,
        "latitude_deg": check_range(
            "--latitude-deg", args.latitude_deg, -limit, limit, low_open=True, high_open=True
        ),
        "speed_mps": check_range("--speed", args.speed, 0.0, 100.0),
        "course_deg": check_range("--initial-course-deg", args.initial_course_deg, -360.0, 360.0),
        "turn_rate_rad_s": check_range("--turn-rate", args.turn_rate, -1.0, 1.0, unit=" rad/s"),
    }
    duration = check_range("--duration", args.duration, 0.0, 1e7, low_open=True, unit=" s")
    rate = check_range("--input-rate-hz", args.input_rate_hz, 0.0, 1000.0, low_open=True, unit=" Hz")
    check_range("--duration × --input-rate-hz", duration * rate, 0.0, 1e8, unit=" input samples")
    diagnostics_period = check_range("--diagnostics-period-s", args.diagnostics_period_s, 0.0, 1e7, unit=" s")
    if args.overwrite:
        remove_bag(output)
    try:
        with Progress("generate", sys.stderr) as progress:
            stats = generate(
                output,
                ship,
                compass,
                duration,
                rate,
                diagnostics_period_s=diagnostics_period,
                progress=progress.update,
            )
    except BagError as error:
        raise ParameterError(str(error)) from None
    headings = bag_info(output).topic(TOPIC_HEADING).message_count
    if headings == 0:  # e.g. a track that leaves the compass's latitude range: no bag of nothing
        remove_bag(output)
        raise ParameterError(
            f"--output {args.output}: the compass gave no heading over the run (inputs rejected: "
            f"{stats.rejected}); not keeping an empty bag"
        )
    print(
        f"wrote {args.output}: {stats.inputs} input and {stats.outputs} output messages, "
        f"{stats.duration_s:.0f} s"
    )
    return 0


def _add_node_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--params-file", default=None, help="gyrocompass_node parameter file (YAML)")
    p.add_argument("--compass", default=None, help="roitenberg1964 | space | YAML (node parameter compass)")
    p.add_argument(
        "--design-latitude-deg", type=float, default=None, help="node parameter design_latitude_deg"
    )
    p.add_argument(
        "--rate-hz", type=float, default=None, help="compass output rate [Hz] (node parameter rate_hz)"
    )
    p.add_argument("--start", choices=("steady", "zero"), default=None, help="node parameter start")
    p.add_argument("--seed", type=int, default=None, help="random-torque seed")
    p.add_argument("--torque-psd", type=float, default=None, help="white-noise M_z intensity [N²·m²·s]")
    p.add_argument(
        "--velocity-source", choices=("vel", "odom"), default=None, help="node parameter velocity_source"
    )
    p.add_argument(
        "--start-heading-error-deg", type=float, default=None, help="switch-on misalignment added to α [deg]"
    )
    p.add_argument("--accel-window-s", type=float, default=None, help="velocity-fit window [s]")
    p.add_argument(
        "--damping",
        choices=("none", "oil", "tilt"),
        default=None,
        help="node parameter damping (replay: the node's default, oil; generate: none, the paper's)",
    )
    p.add_argument("--valve", choices=("open", "closed", "auto"), default=None, help="node parameter valve")


def add_subcommands(sub: argparse._SubParsersAction) -> None:
    """Register ``replay``, ``compare`` and ``generate``."""
    p = sub.add_parser("replay", help="run the compass model over a bag's ship motion, as fast as possible")
    p.add_argument("bag", help="input bag (rosbag2 folder or .mcap) with NavSatFix + TwistStamped/Odometry")
    p.add_argument("--output", required=True, help="output bag folder (must not exist unless --overwrite)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing output bag")
    p.add_argument("--fix-topic", default=TOPIC_FIX, help="NavSatFix topic in the bag")
    p.add_argument("--vel-topic", default=TOPIC_VEL, help="TwistStamped (ENU) topic in the bag")
    p.add_argument("--odom-topic", default=TOPIC_ODOM, help="Odometry topic (--velocity-source odom)")
    p.add_argument(
        "--diagnostics-period-s",
        type=float,
        default=0.0,
        help="keep one diagnostics message per period (smaller bags); 0 keeps all",
    )
    _add_node_options(p)
    p.set_defaults(func=cmd_replay)

    p = sub.add_parser(
        "compare", help="compare a recording with the analytic results; exit 1 on a failed check"
    )
    p.add_argument("bags", nargs="+", help="one bag, or several random-torque bags with the same inputs")
    p.add_argument("--report", required=True, help="folder for report.md, summary.json and plots")
    p.add_argument("--compass", default=None, help="override the compass named in the diagnostics")
    p.add_argument("--torque-psd", type=float, default=None, help="M_z intensity of a random-torque set")
    p.add_argument("--fix-topic", default=TOPIC_FIX, help="NavSatFix topic in the bag")
    p.add_argument("--vel-topic", default=TOPIC_VEL, help="TwistStamped (ENU) topic in the bag")
    p.add_argument(
        "--reference",
        default=None,
        metavar="BAG",
        help="bag with the log's own heading on heading/reference (an imported bag; default: the compared "
        "bag, if it has one)",
    )
    p.add_argument("--overwrite", action="store_true", help="write into an existing --report folder")
    p.set_defaults(func=cmd_compare)

    p = sub.add_parser("generate", help="write a bag of a scenario's inputs and the node's outputs")
    p.add_argument("--output", required=True, help="bag folder (must not exist unless --overwrite)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing output bag")
    p.add_argument("--scenario", default="circulation", choices=("circulation", "steady"), help="ship motion")
    p.add_argument("--latitude-deg", type=float, default=60.0, help="latitude of the start [deg]")
    p.add_argument("--speed", type=float, default=15.0, help="[m/s]")
    p.add_argument("--initial-course-deg", type=float, default=90.0, help="initial course [deg]")
    p.add_argument("--turn-rate", type=float, default=0.01745, help="[rad/s]")
    p.add_argument("--duration", type=float, default=1800.0, help="[s]")
    p.add_argument("--input-rate-hz", type=float, default=10.0, help="fix/vel rate [Hz]")
    p.add_argument("--diagnostics-period-s", type=float, default=0.0, help="keep one diagnostics per period")
    _add_node_options(p)
    p.set_defaults(func=cmd_generate)
