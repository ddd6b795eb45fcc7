"""GPX tracks (gpxpy) and plain CSV logs: fixes, and speed/course/heading where the file has them.

GPX: every track point (``trkpt``, and route points of a file without tracks) with a time; GPX 1.0
``<speed>`` [m/s] and ``<course>`` [deg] give a velocity when both are there. A point without a time is
rejected ('no time'); a file that is not GPX XML is unusable as a whole.

CSV: a header row naming the columns (case-insensitive), then one row per sample:

- ``time`` (or ``timestamp``, ``utc``, ``datetime``): ISO 8601 (UTC unless it has an offset) or Unix seconds;
- ``lat``/``latitude`` and ``lon``/``lng``/``longitude`` [deg];
- optional speed over ground: ``sog_mps``/``speed_mps`` [m/s], or ``sog_kn``/``sog_kt``/``sog`` [kn];
- optional ``cog``/``cog_deg``/``course`` [deg true] and ``heading``/``heading_deg``/``hdt`` [deg true].

Separators ``,`` ``;`` or tab; empty optional cells are allowed. Rows that do not parse are rejected
by reason.
"""

from __future__ import annotations

import csv
import io
import math
from datetime import timezone
from pathlib import Path

from .nmea_log import R_FIELD, R_NO_TIME, _datetime_ns, parse_logger_stamp
from .records import KNOT, Fix, Heading, InputSummary, Record, Velocity

TIME_COLUMNS = ("time", "timestamp", "utc", "datetime", "date_time", "time_utc")
LAT_COLUMNS = ("lat", "latitude", "lat_deg")
LON_COLUMNS = ("lon", "lng", "long", "longitude", "lon_deg")
SOG_MPS_COLUMNS = ("sog_mps", "speed_mps", "sog_m_s")
SOG_KN_COLUMNS = ("sog_kn", "sog_kt", "sog_knots", "sog", "speed_kn")
COG_COLUMNS = ("cog", "cog_deg", "course", "course_deg")
HEADING_COLUMNS = ("heading", "heading_deg", "hdt", "true_heading")


def read_gpx(path: Path, index: int) -> tuple[list[Record], InputSummary]:
    """Fixes (and GPX 1.0 speed/course) of every timed track point of a GPX file."""
    import gpxpy
    import gpxpy.gpx

    summary = InputSummary(path=path, format="gpx")
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError as error:
        summary.fatal = f"cannot read: {error.strerror or error}"
        return [], summary
    if not text.strip():
        summary.fatal = "empty file"
        return [], summary
    try:
        document = gpxpy.parse(text)
    except (gpxpy.gpx.GPXException, ValueError) as error:
        summary.fatal = f"not a GPX file ({' '.join(str(error).split())[:80]})"
        return [], summary
    points = [p for track in document.tracks for segment in track.segments for p in segment.points]
    if not points:
        points = [p for route in document.routes for p in route.points]
    records: list[Record] = []
    for number, point in enumerate(points, start=1):
        summary.read += 1
        if point.time is None:
            summary.rejected[R_NO_TIME] += 1
            continue
        moment = point.time if point.time.tzinfo else point.time.replace(tzinfo=timezone.utc)
        t = _datetime_ns(moment)
        lat, lon = point.latitude, point.longitude
        if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
            summary.rejected[R_FIELD] += 1
            continue
        records.append(Fix(t, lat, lon, "gpx", (index, number)))
        speed, course = point.speed, getattr(point, "course", None)
        if speed is not None and course is not None and math.isfinite(speed) and math.isfinite(course):
            records.append(Velocity(t, float(speed), float(course) % 360.0, "gpx", (index, number)))
    return records, summary


def _column(header: list[str], names: tuple[str, ...]) -> int | None:
    for name in names:
        if name in header:
            return header.index(name)
    return None


def _csv_time(text: str) -> int:
    value = parse_logger_stamp(text)
    if value is None:
        try:
            number = float(text)
        except ValueError:
            raise ValueError(f"bad time {text!r}") from None
        value = int(round(number * 1e9))
    return value


def read_csv(path: Path, index: int) -> tuple[list[Record], InputSummary]:
    """Fixes, velocities and headings of a CSV log (see the module docstring for the columns)."""
    summary = InputSummary(path=path, format="csv")
    try:
        text = path.read_text(encoding="utf-8-sig", errors="replace")
    except OSError as error:
        summary.fatal = f"cannot read: {error.strerror or error}"
        return [], summary
    if not text.strip():
        summary.fatal = "empty file"
        return [], summary
    try:
        dialect = csv.Sniffer().sniff(text.splitlines()[0], delimiters=",;\t")
    except csv.Error:
        dialect = csv.excel
    rows = csv.reader(io.StringIO(text), dialect)
    header = [h.strip().lower() for h in next(rows)]
    t_col, lat_col, lon_col = (_column(header, c) for c in (TIME_COLUMNS, LAT_COLUMNS, LON_COLUMNS))
    if t_col is None or lat_col is None or lon_col is None:
        summary.fatal = f"no time/lat/lon columns in the header ({', '.join(header)[:80]})"
        return [], summary
    mps_col, kn_col = _column(header, SOG_MPS_COLUMNS), _column(header, SOG_KN_COLUMNS)
    cog_col, hdg_col = _column(header, COG_COLUMNS), _column(header, HEADING_COLUMNS)
    records: list[Record] = []
    for number, row in enumerate(rows, start=2):
        if not any(cell.strip() for cell in row):
            continue
        summary.read += 1
        key = (index, number)
        try:
            cells = [cell.strip() for cell in row]
            if not cells[t_col]:
                summary.rejected[R_NO_TIME] += 1
                continue
            t = _csv_time(cells[t_col])
            lat, lon = float(cells[lat_col]), float(cells[lon_col])
            if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
                raise ValueError("position out of range")
            extra: list[Record] = []
            sog = None
            if mps_col is not None and cells[mps_col]:
                sog = float(cells[mps_col])
            elif kn_col is not None and cells[kn_col]:
                sog = float(cells[kn_col]) * KNOT
            cog = float(cells[cog_col]) if cog_col is not None and cells[cog_col] else None
            if sog is not None and (cog is not None or sog == 0.0):
                extra.append(Velocity(t, sog, (cog or 0.0) % 360.0, "csv", key))
            if hdg_col is not None and cells[hdg_col]:
                raw = cells[hdg_col]
                decimals = len(raw.partition(".")[2])
                extra.append(Heading(t, float(raw) % 360.0, "csv", False, 10.0**-decimals, key))
            if not all(math.isfinite(v) for v in (lat, lon, sog or 0.0, cog or 0.0)):
                raise ValueError("not finite")
        except (ValueError, IndexError):
            summary.rejected[R_FIELD] += 1
            continue
        records.append(Fix(t, lat, lon, "csv", key))
        records.extend(extra)
    return records, summary


def sniff_format(path: Path) -> str:
    """'gpx', 'csv' or 'nmea' from the extension, else from the first bytes."""
    suffix = path.suffix.lower()
    if suffix == ".gpx":
        return "gpx"
    if suffix in (".csv", ".tsv"):
        return "csv"
    try:
        with path.open("rb") as stream:
            head = stream.read(4096)
    except OSError:
        return "nmea"
    text = head.decode("ascii", errors="replace").lstrip("\ufeff \r\n\t")
    if text.startswith("<?xml") or "<gpx" in text[:1000]:
        return "gpx"
    first = text.splitlines()[0].lower() if text else ""
    if "$" not in first and "!" not in first and any(c in first for c in LAT_COLUMNS) and "," in first:
        return "csv"
    return "nmea"
