"""Real voyages: reading NMEA 0183 logs, GPX tracks and CSV logs into checked fixes, velocities, headings.

ROS-free (no rclpy, no message packages): :mod:`.nmea_log`, :mod:`.tracks` parse, :mod:`.policy` merges
and checks, :mod:`.records` holds the results. Writing a bag is :mod:`gyrocompass_sim.bag.importer`'s job.
"""

from __future__ import annotations

from collections.abc import Sequence
from datetime import date
from pathlib import Path

from .nmea_log import read_nmea
from .policy import NothingUsable, Voyage, VoyageError, build_voyage
from .records import Fix, Heading, InputSummary, Record, Velocity
from .tracks import read_csv, read_gpx, sniff_format

FORMATS = ("auto", "nmea", "gpx", "csv")

__all__ = [
    "FORMATS",
    "Fix",
    "Heading",
    "InputSummary",
    "NothingUsable",
    "Record",
    "Velocity",
    "Voyage",
    "VoyageError",
    "build_voyage",
    "load_voyage",
    "read_log",
]


def read_log(
    path: str | Path, index: int = 0, fmt: str = "auto", date_hint: date | None = None
) -> tuple[list[Record], InputSummary]:
    """The records of one log file and its account; ``fmt`` one of :data:`FORMATS`."""
    path = Path(path)
    if fmt not in FORMATS:
        raise ValueError(f"unknown format {fmt!r} (one of {', '.join(FORMATS)})")
    kind = sniff_format(path) if fmt == "auto" else fmt
    if kind == "gpx":
        return read_gpx(path, index)
    if kind == "csv":
        return read_csv(path, index)
    return read_nmea(path, index, date_hint)


def load_voyage(
    paths: Sequence[str | Path],
    fmt: str = "auto",
    date_hint: date | None = None,
    heading_source: str | None = None,
) -> Voyage:
    """Read and merge ``paths`` into one voyage; raises :class:`NothingUsable` when no fix remains."""
    parsed = [read_log(p, i, fmt, date_hint) for i, p in enumerate(paths)]
    return build_voyage(parsed, heading_source)
