"""``gyrocompass-sim record`` and ``gyrocompass-sim play``: bag recording and playback on a live graph.

Bad input (existing bag, corrupt bag, unknown type, bad numbers) raises ParameterError, which the CLI
turns into exit status 2 with one line. Progress is shown on stderr when it is a terminal, nothing
otherwise. ``replay`` and ``compare`` are registered by another module.
"""

from __future__ import annotations

import argparse
import sys

from ..core.params import ParameterError
from .bagio import COMPRESSIONS, DEFAULT_CHUNK_INTERVAL, DEFAULT_COMPRESSION, BagError


def add_subcommands(subparsers: argparse._SubParsersAction) -> None:
    """Register ``record`` and ``play`` on the ``gyrocompass-sim`` subparsers."""
    rec = subparsers.add_parser(
        "record",
        help="record topics of a live ROS 2 graph into a new MCAP bag",
        description="Record topics of a live ROS 2 graph into a new rosbag2 MCAP bag (raw CDR, like "
        "'ros2 bag record'). Types come from the graph (waits for a publisher) or NAME:pkg/msg/Type. "
        "Stop with Ctrl-C/SIGTERM (every message received is written) or --duration.",
    )
    rec.add_argument("bag", metavar="BAG", help="bag folder to create (must not exist unless --overwrite)")
    rec.add_argument("--overwrite", action="store_true", help="replace an existing bag at BAG")
    rec.add_argument(
        "--topics", nargs="+", default=[], metavar="TOPIC", help="topics: NAME or NAME:pkg/msg/Type"
    )
    rec.add_argument(
        "--all", action="store_true", help="record every topic (except /rosout, /parameter_events)"
    )
    rec.add_argument("--duration", type=float, metavar="S", help="stop after S seconds (wall clock)")
    rec.add_argument("--use-sim-time", action="store_true", help="timestamp messages with /clock time")
    rec.add_argument(
        "--chunk-interval",
        type=float,
        default=DEFAULT_CHUNK_INTERVAL,
        metavar="S",
        help="write a chunk to disk at least every S seconds: the most a SIGKILL loses "
        f"(default {DEFAULT_CHUNK_INTERVAL:g})",
    )
    rec.add_argument(
        "--compression",
        choices=COMPRESSIONS,
        default=DEFAULT_COMPRESSION,
        help=f"chunk compression (default {DEFAULT_COMPRESSION})",
    )
    rec.add_argument(
        "--max-duration",
        type=float,
        default=None,
        metavar="S",
        help="split into a new file every S seconds of recording (like ros2 bag record --max-bag-duration)",
    )
    rec.add_argument(
        "--max-size",
        type=_size,
        default=None,
        metavar="BYTES",
        help="split into a new file at this size, e.g. 500M (like --max-bag-size)",
    )
    rec.set_defaults(func=run_record)

    ply = subparsers.add_parser(
        "play",
        help="publish a bag's messages into a live ROS 2 graph at their recorded pace",
        description="Publish the messages of a rosbag2 MCAP bag at their recorded pace scaled by --rate "
        "(like 'ros2 bag play'), optionally driving /clock from the bag time.",
    )
    ply.add_argument("bag", metavar="BAG", help="bag folder or .mcap file")
    ply.add_argument("--rate", type=float, default=1.0, metavar="R", help="playback speed factor (default 1)")
    ply.add_argument(
        "--clock", action="store_true", help="publish /clock (rosgraph_msgs/Clock) from bag time"
    )
    ply.add_argument("--clock-hz", type=float, default=40.0, metavar="HZ", help="/clock rate (default 40)")
    ply.add_argument("--topics", nargs="+", metavar="TOPIC", help="play only these topics")
    ply.add_argument("--delay", type=float, default=0.0, metavar="S", help="wait S seconds before playing")
    ply.add_argument(
        "--wait-for-subscribers",
        type=float,
        default=0.0,
        metavar="S",
        help="wait up to S seconds until every topic (and /clock with --clock) has a subscriber",
    )
    ply.set_defaults(func=run_play)


def _size(text: str) -> int:
    """'4096', '64K', '500M', '2G' -> bytes."""
    units = {"K": 1024, "M": 1024**2, "G": 1024**3}
    try:
        value = text.strip().upper().removesuffix("B")
        if value and value[-1] in units:
            return int(float(value[:-1]) * units[value[-1]])
        return int(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a size (bytes, or with K/M/G)") from None


def _progress_wanted() -> bool:
    return sys.stderr.isatty()


def run_record(args: argparse.Namespace) -> int:
    """``gyrocompass-sim record``; 0 when stopped by a signal or --duration."""
    if not args.topics and not args.all:
        raise ParameterError("give --topics NAME ... or --all")
    if args.duration is not None and not args.duration > 0:
        raise ParameterError(f"--duration {args.duration} must be > 0 s")
    if not args.chunk_interval > 0:
        raise ParameterError(f"--chunk-interval {args.chunk_interval} must be > 0 s")
    if args.max_duration is not None and not args.max_duration > 0:
        raise ParameterError(f"--max-duration {args.max_duration} must be > 0 s")
    if args.max_size is not None and args.max_size < 4096:
        raise ParameterError(f"--max-size {args.max_size} must be at least 4096 bytes")
    from ..outputs import check_bag, remove_bag

    bag = check_bag("BAG", args.bag, args.overwrite)
    recorder = _import_ros("recorder")
    for spec in args.topics:  # a bad name or type: one line, and no bag created
        try:
            recorder.parse_topic_spec(spec)
        except BagError as error:
            raise ParameterError(str(error)) from None
    if args.overwrite:
        remove_bag(bag)
    tty = _progress_wanted()
    try:
        stats = recorder.record(
            args.bag,
            args.topics,
            all_topics=args.all,
            duration=args.duration,
            use_sim_time=args.use_sim_time,
            chunk_interval=args.chunk_interval,
            compression=args.compression,
            max_duration=args.max_duration,
            max_size=args.max_size,
            progress=recorder.terminal_progress if tty else None,
        )
    except BagError as error:
        raise ParameterError(str(error)) from None
    if tty:
        sys.stderr.write("\r\x1b[K")  # clear the progress line
    stopped = f", stopped by {stats.stopped_by}" if stats.stopped_by else ""
    silent = stats.silent
    nothing = f"; nothing on {', '.join(silent)}" if silent else ""
    print(
        f"recorded {stats.message_count} messages on {len(stats.counts)} topics in {stats.elapsed_s:.1f} s "
        f"to {args.bag}{stopped}{nothing}"
    )
    for name in silent:
        why = "no publisher appeared" if name in stats.never_seen else "subscribed, but no message came"
        print(f"gyrocompass-sim record: warning: {name}: {why}", file=sys.stderr)
    return 0 if stats.message_count else 1  # an empty recording is a failure (the bag is kept)


def run_play(args: argparse.Namespace) -> int:
    """``gyrocompass-sim play``; 0 when played to the end or stopped by a signal."""
    if not args.rate > 0:
        raise ParameterError(f"--rate {args.rate} must be > 0")
    if not args.clock_hz > 0:
        raise ParameterError(f"--clock-hz {args.clock_hz} must be > 0")
    if args.delay < 0 or args.wait_for_subscribers < 0:
        raise ParameterError("--delay and --wait-for-subscribers must be >= 0 s")
    player = _import_ros("player")
    tty = _progress_wanted()
    try:
        stats = player.play(
            args.bag,
            rate=args.rate,
            clock=args.clock,
            clock_hz=args.clock_hz,
            topics=args.topics,
            delay=args.delay,
            wait_for_subscribers=args.wait_for_subscribers,
            progress=player.terminal_progress if tty else None,
        )
    except BagError as error:
        raise ParameterError(str(error)) from None
    if tty:
        sys.stderr.write("\r\x1b[K")  # clear the progress line
    stopped = f", stopped by {stats.stopped_by}" if stats.stopped_by else ""
    print(
        f"played {stats.message_count} of {stats.total} messages ({stats.bag_time_s:.1f} s of bag time) from "
        f"{args.bag} in {stats.elapsed_s:.1f} s{stopped}"
    )
    return 0


def _import_ros(module: str):  # noqa: ANN202 - returns a module
    """Import the rclpy-dependent module ``recorder`` or ``player``; ParameterError if ROS is missing."""
    import importlib

    try:
        return importlib.import_module(f"{__package__}.{module}")
    except ImportError as error:
        raise ParameterError(
            f"ROS 2 (rclpy) is not available ({error}); install requirements-ros.txt into the venv"
        ) from None
