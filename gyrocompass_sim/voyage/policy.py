"""From the records of one or more logs to one voyage: merge by time, choose sources, drop the implausible.

- **Receivers**: fixes and velocities come from one receiver (NMEA talker, or the GPX/CSV file): the one with
  the most fixes; the others are ignored ('other receiver'), so two GNSS never interleave into a zig-zag.
- **Epochs**: RMC, GGA and GLL of the same time are one fix (RMC first, then GGA, GLL); a second sentence of
  the same kind at the same time is a duplicate.
- **Velocity**: speed/course over ground of RMC, else VTG, else the track file's; where the log has none,
  from the positions by central differences (never across a gap). ``Voyage.vel_source`` says which.
- **Heading**: the reference is a true heading (HDT/THS) if the log has one, else a magnetic one
  corrected by the variation (HDG/HDM); among those the source with the most sentences, or the one asked
  for. Other heading sources are kept beside it.
- **Plausibility**: a fix that implies more than :data:`MAX_SPEED_MPS` from both its neighbours (an isolated
  spike), or from the last accepted fix, is an 'impossible jump'; :data:`RELOCATE_AFTER` mutually consistent
  fixes in a row away from the track start a new track (the log was restarted elsewhere). A speed over
  ground above the same limit is an 'impossible speed'.
- **Gaps** stay gaps: nothing is interpolated. A gap is an interval between fixes longer than twice the
  median interval; each input's summary counts them and gives the longest.

No ROS here: this module and its siblings only read logs.
"""

from __future__ import annotations

import math
import statistics
from collections import Counter, defaultdict
from collections.abc import Sequence
from dataclasses import dataclass, field

from .records import NS, Fix, Heading, InputSummary, Record, Velocity

MAX_SPEED_MPS = 50.0
"""Fastest plausible vessel [m/s] (97 kn: above any ship but a racing hydrofoil)."""
JITTER_M = 50.0
"""Position noise allowed on top of MAX_SPEED_MPS·Δt between two fixes [m]."""
RELOCATE_AFTER = 10
"""Consistent fixes in a row that start a new track after a jump."""
EARTH_RADIUS_M = 6_371_000.0
_FIX_ORDER = {"RMC": 0, "GGA": 1, "GLL": 2}
_VEL_ORDER = {"RMC": 0, "VTG": 1}


class VoyageError(ValueError):
    """The logs cannot make a voyage as asked (e.g. an unknown ``heading_source``); one line."""


class NothingUsable(VoyageError):
    """No fix survived: the message is one line naming the inputs and why."""


@dataclass
class Voyage:
    """The merged, checked inputs of ``gyrocompass-sim import``."""

    fixes: list[Fix]
    velocities: list[Velocity]
    vel_source: str
    headings: list[Heading]
    heading_source: str | None
    other_headings: dict[str, list[Heading]] = field(default_factory=dict)
    inputs: list[InputSummary] = field(default_factory=list)

    @property
    def start_ns(self) -> int:
        """Time of the first fix [ns]."""
        return self.fixes[0].t_ns

    @property
    def end_ns(self) -> int:
        """Time of the last fix [ns]."""
        return self.fixes[-1].t_ns


def _talker(source: str) -> str:
    return source[:2] if len(source) == 5 and source.isupper() else source


def _kind(source: str) -> str:
    return source[2:] if len(source) == 5 and source.isupper() else source


def distance_m(a: Fix, b: Fix) -> float:
    """Distance between two fixes [m] (equirectangular: exact enough below a few hundred km)."""
    lat = math.radians(0.5 * (a.lat_deg + b.lat_deg))
    dlon = (b.lon_deg - a.lon_deg + 540.0) % 360.0 - 180.0
    dx = math.radians(dlon) * math.cos(lat)
    dy = math.radians(b.lat_deg - a.lat_deg)
    return EARTH_RADIUS_M * math.hypot(dx, dy)


def _plausible(a: Fix, b: Fix) -> bool:
    return distance_m(a, b) <= MAX_SPEED_MPS * abs(b.t_ns - a.t_ns) / NS + JITTER_M


def filter_jumps(fixes: Sequence[Fix]) -> tuple[list[Fix], list[Fix]]:
    """(kept, rejected) fixes of one receiver in time order (see the module docstring)."""
    n = len(fixes)
    spike = [False] * n
    for i, fix in enumerate(fixes):
        prev = fixes[i - 1] if i > 0 else None
        nxt = fixes[i + 1] if i + 1 < n else None
        if prev is not None and nxt is not None:
            spike[i] = not _plausible(prev, fix) and not _plausible(fix, nxt) and _plausible(prev, nxt)
        elif nxt is not None and i + 2 < n:
            spike[i] = not _plausible(fix, nxt) and _plausible(nxt, fixes[i + 2])
        elif prev is not None and i >= 2:
            spike[i] = not _plausible(prev, fix) and _plausible(fixes[i - 2], prev)
    kept: list[Fix] = []
    rejected: list[Fix] = []
    run: list[Fix] = []
    for fix, is_spike in zip(fixes, spike, strict=True):
        if is_spike:
            rejected.append(fix)
        elif not kept or _plausible(kept[-1], fix):
            kept.append(fix)
            rejected.extend(run)
            run = []
        else:
            run.append(fix)
            consistent = all(_plausible(a, b) for a, b in zip(run, run[1:], strict=False))
            if len(run) >= RELOCATE_AFTER and consistent:
                kept.extend(run)
                run = []
    rejected.extend(run)
    return kept, rejected


def gap_threshold_s(fixes: Sequence[Fix]) -> float:
    """Twice the median interval between fixes [s] (0 with fewer than 3 fixes)."""
    if len(fixes) < 3:
        return 0.0
    steps = [(b.t_ns - a.t_ns) / NS for a, b in zip(fixes, fixes[1:], strict=False)]
    return 2.0 * statistics.median(steps)


def velocities_from_positions(fixes: Sequence[Fix]) -> list[Velocity]:
    """SOG/COG at each fix from central differences of the positions (one-sided at ends, not across gaps)."""
    limit = gap_threshold_s(fixes) or 10.0
    out: list[Velocity] = []
    for i, fix in enumerate(fixes):
        prev = fixes[i - 1] if i > 0 and (fix.t_ns - fixes[i - 1].t_ns) / NS <= limit else None
        nxt = fixes[i + 1] if i + 1 < len(fixes) and (fixes[i + 1].t_ns - fix.t_ns) / NS <= limit else None
        a, b = prev or fix, nxt or fix
        dt = (b.t_ns - a.t_ns) / NS
        if dt <= 0:
            continue
        lat = math.radians(0.5 * (a.lat_deg + b.lat_deg))
        dlon = (b.lon_deg - a.lon_deg + 540.0) % 360.0 - 180.0
        east = EARTH_RADIUS_M * math.radians(dlon) * math.cos(lat) / dt
        north = EARTH_RADIUS_M * math.radians(b.lat_deg - a.lat_deg) / dt
        cog = math.degrees(math.atan2(east, north)) % 360.0
        out.append(Velocity(fix.t_ns, math.hypot(east, north), cog, "positions", fix.line))
    return out


class _Account:
    """Reasons per line, each counted once per line (an RMC whose fix and SOG are both duplicates is one
    duplicate); a line used in part (the fix of an RMC with an impossible speed) counts as used and under
    its reason."""

    def __init__(self, summaries: Sequence[InputSummary]) -> None:
        self.summaries = summaries
        self.seen: set[tuple[tuple[int, int], str]] = set()

    def reject(self, record: Record, reason: str) -> None:
        if (record.line, reason) not in self.seen:
            self.seen.add((record.line, reason))
            self.summaries[record.line[0]].rejected[reason] += 1

    def ignore(self, record: Record, reason: str) -> None:
        if (record.line, reason) not in self.seen:
            self.seen.add((record.line, reason))
            self.summaries[record.line[0]].ignored[reason] += 1


def _dedupe(records: list, order: dict[str, int], account: _Account, what: str) -> list:
    """One record per time: the first by ``order`` of the sentence kind; count the others."""
    records = sorted(records, key=lambda r: (r.t_ns, order.get(_kind(r.source), 9), r.line))
    out: list = []
    for record in records:
        if out and out[-1].t_ns == record.t_ns:
            if out[-1].source == record.source:
                account.reject(record, "duplicate")
            else:
                account.ignore(record, f"same epoch as another {what}")
            continue
        out.append(record)
    return out


def build_voyage(
    parsed: Sequence[tuple[list[Record], InputSummary]], heading_source: str | None = None
) -> Voyage:
    """Merge the parsed inputs into one voyage; raises :class:`NothingUsable` when no fix remains and
    :class:`VoyageError` when ``heading_source`` is not in the logs."""
    summaries = [summary for _, summary in parsed]
    account = _Account(summaries)
    records = [r for recs, _ in parsed for r in recs]
    for recs, summary in parsed:  # lines whose time goes back (sorted below, counted here)
        latest = None
        for r in sorted((r for r in recs if isinstance(r, Fix)), key=lambda r: r.line):
            if latest is not None and r.t_ns < latest:
                summary.out_of_order += 1
            latest = r.t_ns if latest is None else max(latest, r.t_ns)

    fixes_by_talker: dict[str, list[Fix]] = defaultdict(list)
    for r in records:
        if isinstance(r, Fix):
            fixes_by_talker[_talker(r.source)].append(r)
    if not fixes_by_talker:
        reasons = "; ".join(s.line() for s in summaries)
        raise NothingUsable(f"no usable position in {len(summaries)} input(s): {reasons}")
    talker = max(fixes_by_talker, key=lambda k: len(fixes_by_talker[k]))
    for r in records:
        if isinstance(r, (Fix, Velocity)) and _talker(r.source) != talker:
            account.ignore(r, f"other receiver ({_talker(r.source)})")

    fixes = _dedupe(fixes_by_talker[talker], _FIX_ORDER, account, "fix")
    fixes, jumps = filter_jumps(fixes)
    for r in jumps:
        account.reject(r, "impossible jump")
    jumped = {r.line for r in jumps}
    if not fixes:
        raise NothingUsable("no plausible position left (every fix an impossible jump)")

    velocities: list[Velocity] = []
    candidates = [
        r for r in records if isinstance(r, Velocity) and _talker(r.source) == talker and r.line not in jumped
    ]
    for r in candidates:
        if r.sog_mps > MAX_SPEED_MPS:
            account.reject(r, "impossible speed")
    candidates = [r for r in candidates if r.sog_mps <= MAX_SPEED_MPS]
    kinds = sorted({_kind(r.source) for r in candidates}, key=lambda k: _VEL_ORDER.get(k, 9))
    if kinds:
        chosen = kinds[0]
        for r in candidates:
            if _kind(r.source) != chosen:
                account.ignore(r, f"{_kind(r.source)} (SOG/COG taken from {chosen})")
        velocities = _dedupe([r for r in candidates if _kind(r.source) == chosen], {}, account, "velocity")
        vel_source = f"SOG/COG of {talker}{chosen}" if len(talker) == 2 else f"SOG/COG of the {chosen} file"
    else:
        velocities = velocities_from_positions(fixes)
        vel_source = "positions (central differences; the log has no SOG/COG)"

    by_source: dict[str, list[Heading]] = defaultdict(list)
    for r in records:
        if isinstance(r, Heading):
            by_source[r.source].append(r)
    headings: list[Heading] = []
    primary: str | None = None
    others: dict[str, list[Heading]] = {}
    if heading_source is not None and heading_source.upper() not in by_source:
        raise VoyageError(
            f"no heading from {heading_source} (the logs have: {', '.join(sorted(by_source)) or 'none'})"
        )
    if by_source:
        primary = (
            heading_source.upper()
            if heading_source
            else min(by_source, key=lambda s: (by_source[s][0].magnetic, -len(by_source[s]), s))
        )
        for source, items in by_source.items():
            kept = _dedupe(items, {}, account, f"{source} heading")
            if source == primary:
                headings = kept
            else:
                others[source] = kept

    used: dict[int, set[tuple[int, int]]] = defaultdict(set)
    for group in (fixes, velocities, headings, *others.values()):
        for r in group:
            used[r.line[0]].add(r.line)
    for i, summary in enumerate(summaries):
        summary.used += len(used[i])
        groups = (fixes, velocities, headings, *others.values())
        mine = [r for group in groups for r in group if r.line[0] == i]
        if mine:
            summary.start_ns = min(r.t_ns for r in mine)
            summary.end_ns = max(r.t_ns for r in mine)
        own = [f for f in fixes if f.line[0] == i]
        summary.fixes = len(own)
        threshold = gap_threshold_s(own)
        if threshold:
            steps = [(b.t_ns - a.t_ns) / NS for a, b in zip(own, own[1:], strict=False)]
            summary.gap_threshold_s = threshold
            summary.gaps = sum(step > threshold for step in steps)
            summary.longest_gap_s = max(steps)
    return Voyage(fixes, velocities, vel_source, headings, primary, others, list(summaries))


def reasons_total(summaries: Sequence[InputSummary]) -> Counter[str]:
    """Rejections by reason over all inputs."""
    total: Counter[str] = Counter()
    for summary in summaries:
        total.update(summary.rejected)
    return total
