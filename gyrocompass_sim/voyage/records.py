"""What a navigation log yields: fixes, velocities, headings, and the account of every line read.

Times are integer nanoseconds since the Unix epoch (UTC); angles in degrees as logs give them
(latitude/longitude, course and heading clockwise from true North), speeds in m/s.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path

NS = 1_000_000_000
KNOT = 1852.0 / 3600.0
"""One knot [m/s]."""


@dataclass(frozen=True)
class Fix:
    """A position from a receiver ('GPRMC', 'GPGGA', 'gpx', 'csv' ...)."""

    t_ns: int
    lat_deg: float
    lon_deg: float
    source: str
    line: tuple[int, int]  # (input index, line number): where it came from


@dataclass(frozen=True)
class Velocity:
    """Speed and course over ground of a receiver."""

    t_ns: int
    sog_mps: float
    cog_deg: float
    source: str
    line: tuple[int, int]


@dataclass(frozen=True)
class Heading:
    """A true heading (magnetic ones already corrected by the variation); ``resolution_deg`` as logged."""

    t_ns: int
    heading_deg: float
    source: str  # talker + sentence, e.g. 'HEHDT', 'IIHDG'
    magnetic: bool
    resolution_deg: float
    line: tuple[int, int]


Record = Fix | Velocity | Heading


@dataclass
class InputSummary:
    """The account of one input file: lines read, used, rejected by reason, ignored by reason."""

    path: Path
    format: str
    read: int = 0
    used: int = 0
    rejected: Counter[str] = field(default_factory=Counter)
    ignored: Counter[str] = field(default_factory=Counter)
    out_of_order: int = 0
    start_ns: int | None = None
    end_ns: int | None = None
    fixes: int = 0
    gaps: int = 0
    gap_threshold_s: float = 0.0
    longest_gap_s: float = 0.0
    timing: list[str] = field(default_factory=list)  # how timeless sentences were timed
    fatal: str = ""  # the whole file was unusable (empty, not this format)

    @property
    def span_s(self) -> float:
        """Time from the first to the last used record [s]."""
        if self.start_ns is None or self.end_ns is None:
            return 0.0
        return (self.end_ns - self.start_ns) / NS

    def line(self) -> str:
        """The one-line summary printed by ``gyrocompass-sim import``."""
        parts = [f"{self.path.name}: {self.format}, {self.read} lines read, {self.used} used"]
        parts.append(f"{sum(self.rejected.values())} rejected{_reasons(self.rejected)}")
        if self.ignored:
            parts.append(f"{sum(self.ignored.values())} ignored{_reasons(self.ignored)}")
        if self.fatal:
            parts.append(self.fatal)
        if self.start_ns is not None and self.end_ns is not None:
            parts.append(f"{iso(self.start_ns)} to {iso(self.end_ns)} ({self.span_s / 60:.1f} min)")
        if self.fixes:
            text = f"{self.fixes} fixes"
            if self.gap_threshold_s:
                text += f", {self.gaps} gaps > {self.gap_threshold_s:.1f} s"
                text += f", longest {self.longest_gap_s:.1f} s"
            parts.append(text)
        if self.out_of_order:
            parts.append(f"{self.out_of_order} out of order (sorted)")
        parts.extend(self.timing)
        return "; ".join(parts)

    def as_dict(self) -> dict[str, object]:
        """The same account as numbers (for JSON)."""
        return {
            "path": str(self.path),
            "format": self.format,
            "read": self.read,
            "used": self.used,
            "rejected": dict(self.rejected),
            "ignored": dict(self.ignored),
            "out_of_order": self.out_of_order,
            "start": iso(self.start_ns) if self.start_ns is not None else None,
            "end": iso(self.end_ns) if self.end_ns is not None else None,
            "span_s": self.span_s,
            "fixes": self.fixes,
            "gaps": self.gaps,
            "gap_threshold_s": self.gap_threshold_s,
            "longest_gap_s": self.longest_gap_s,
            "timing": list(self.timing),
            "fatal": self.fatal,
        }


def _reasons(counter: Counter[str]) -> str:
    if not counter:
        return ""
    return " (" + ", ".join(f"{reason} {n}" for reason, n in counter.most_common()) + ")"


def iso(t_ns: int) -> str:
    """'2014-08-01T00:00:00.18Z' (UTC, to the hundredth of a second)."""
    moment = datetime.fromtimestamp(t_ns / NS, tz=timezone.utc)
    text = moment.strftime("%Y-%m-%dT%H:%M:%S") + f".{moment.microsecond // 10000:02d}"
    return text + "Z"
