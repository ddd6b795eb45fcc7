"""Subcommands ``import`` (NMEA/GPX/CSV logs -> bag) and ``reindex`` (close an interrupted bag).

Bad input (existing output without ``--overwrite``, missing log, nothing usable, a healthy bag to reindex)
exits with status 2 and one line on stderr; ``import`` prints one summary line per input first.
"""

from __future__ import annotations

import argparse
from datetime import date

from ..core.params import ParameterError
from .bagio import COMPRESSIONS, DEFAULT_COMPRESSION, BagError


def _date(text: str) -> date:
    try:
        return date.fromisoformat(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a date YYYY-MM-DD") from None


def cmd_import(args: argparse.Namespace) -> int:
    """Import navigation logs into a new bag (``fix``, ``vel``, ``heading/reference``)."""
    from ..voyage import NothingUsable, VoyageError
    from .importer import import_logs

    try:
        result = import_logs(
            args.logs,
            args.output,
            fmt=args.format,
            date_hint=args.date,
            heading_source=args.heading_source,
            overwrite=args.overwrite,
            compression=args.compression,
        )
    except NothingUsable as error:
        raise ParameterError(f"nothing usable: {error}") from None
    except VoyageError as error:
        raise ParameterError(str(error)) from None
    except BagError as error:
        raise ParameterError(str(error)) from None
    for summary in result.voyage.inputs:
        print(summary.line())
    print(result.line())
    return 0


def cmd_reindex(args: argparse.Namespace) -> int:
    """Rewrite an interrupted bag into a closed one."""
    from .bagio import reindex

    try:
        result = reindex(args.bag, args.output, force=args.force, compression=args.compression)
    except BagError as error:
        raise ParameterError(str(error)) from None
    topics = ", ".join(f"{name} {n}" for name, n in result.counts.items())
    print(
        f"reindexed {result.output}: {result.message_count} messages from {result.chunks} complete chunks "
        f"({topics}); {result.dropped_bytes} bytes of an incomplete tail dropped; {result.compression} chunks"
    )
    return 0


def add_subcommands(sub: argparse._SubParsersAction) -> None:
    """Register ``import`` and ``reindex``."""
    p = sub.add_parser(
        "import",
        help="import NMEA 0183 / GPX / CSV navigation logs into a bag for replay and compare",
        description="Read navigation logs (NMEA 0183 with or without logger time stamps, GPX tracks, CSV "
        "time,lat,lon[,sog,cog,heading]), merge them by time, drop what is broken or implausible (counted by "
        "reason), and write a rosbag2 MCAP bag with fix (NavSatFix), vel (TwistStamped ENU) and, where the "
        "logs have a heading, heading/reference (Imu, true heading). Prints one summary line per input.",
    )
    p.add_argument("logs", nargs="+", metavar="LOG", help="log files (merged by time)")
    p.add_argument("--output", required=True, metavar="BAG", help="bag folder to create")
    p.add_argument("--format", choices=("auto", "nmea", "gpx", "csv"), default="auto", help="default: auto")
    p.add_argument(
        "--date", type=_date, default=None, metavar="YYYY-MM-DD", help="UTC date of a log without RMC/ZDA"
    )
    p.add_argument(
        "--heading-source",
        default=None,
        metavar="TTSSS",
        help="heading sentence for heading/reference, e.g. HEHDT (default: a true heading, most sentences)",
    )
    p.add_argument("--overwrite", action="store_true", help="replace an existing output bag")
    p.add_argument(
        "--compression", choices=COMPRESSIONS, default=DEFAULT_COMPRESSION, help="chunk compression"
    )
    p.set_defaults(func=cmd_import)

    p = sub.add_parser(
        "reindex",
        help="rewrite an interrupted bag (killed recorder) into one any MCAP/rosbag2 reader opens",
        description="Like 'ros2 bag reindex': a bag whose recorder was killed has no MCAP summary and no "
        "metadata.yaml. This rewrites it (in place, or into --output) keeping every message of every "
        "complete chunk. A healthy bag is refused unless --force.",
    )
    p.add_argument("bag", metavar="BAG", help="bag folder or .mcap file")
    p.add_argument("--output", default=None, metavar="NEW", help="write a new bag here instead of in place")
    p.add_argument("--force", action="store_true", help="rewrite a healthy bag too")
    p.add_argument(
        "--compression", choices=COMPRESSIONS, default=None, help="chunk compression (default: as recorded)"
    )
    p.set_defaults(func=cmd_reindex)
