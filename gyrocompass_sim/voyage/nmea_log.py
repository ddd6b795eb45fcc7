"""NMEA 0183 logs: sentences (pynmea2), logger time stamps, dates, and timing of timeless sentences.

A line is ``[LOGGER_STAMP ]$TTSSS,...*HH``: an optional time stamp written by the data logger before the
``$`` (ISO 8601 such as ``2014-08-01T00:00:00.183000Z``, or Unix seconds/milliseconds), then the sentence.
Used sentences:

- positions: RMC (status A), GGA (quality > 0), GLL (status A): each carries a UTC time of day;
- dates: RMC (ddmmyy) and ZDA (dd, mm, yyyy), else the logger stamp's date, else ``date_hint``;
- speed and course over ground: RMC, VTG;
- heading: HDT and THS (true), HDG (magnetic sensor + deviation + variation from the sentence) and HDM
  (magnetic, with the variation of the latest RMC of the file).

Time: sentences with a UTC time of day get their date from RMC/ZDA; a time of day that falls more than
12 h before the previous one is the next day (midnight rollover). Sentences without a time (VTG, HDT,
THS, HDG, HDM) are timed by the **logger stamp** where the line has one, else by the **preceding timed
sentence** (RMC/GGA/GLL/ZDA) of the same file, spread evenly by line position up to the next one when the
two are at most :data:`SPREAD_MAX_S` apart (a 10 Hz heading between 1 Hz fixes gets 10 distinct times);
before the first timed sentence they have no time and are rejected.

Every line is accounted for: used, rejected by reason (checksum mismatch, truncated, binary garbage,
malformed, void fix, bad field, no time, no date, time far from the log), or ignored (sentences not
used here, AIS). The ROS-free half of ``gyrocompass-sim import``.
"""

from __future__ import annotations

import math
import re
import statistics
from dataclasses import dataclass
from datetime import date, datetime, time, timezone
from pathlib import Path
from typing import Any

import pynmea2

from .records import KNOT, NS, Fix, Heading, InputSummary, Record, Velocity

SPREAD_MAX_S = 2.5
"""Timeless sentences between two timed ones at most this far apart [s] are spread evenly between them."""
TIME_OUTLIER_S = 2 * 86400.0
"""A timed sentence more than this [s] from the median time of its file has a bad date and is rejected."""
TIMED = frozenset({"RMC", "GGA", "GLL", "ZDA"})
TIMELESS = frozenset({"VTG", "HDT", "THS", "HDG", "HDM"})
USED = TIMED | TIMELESS
DAY_NS = 86400 * NS
HALF_DAY_NS = DAY_NS // 2

_CHECKSUM = re.compile(r"\*[0-9A-Fa-f]{2}\s*$")
_EPOCH = re.compile(r"\d{9,10}(\.\d+)?|\d{12,13}")

# reasons (the words of the summary line)
R_CHECKSUM = "checksum mismatch"
R_TRUNCATED = "truncated (no checksum)"
R_GARBAGE = "binary garbage"
R_NOT_NMEA = "not NMEA"
R_MALFORMED = "malformed"
R_VOID = "void fix"
R_FIELD = "bad field"
R_NO_TIME = "no time"
R_BEFORE_TIME = "no time (before the first timed sentence)"
R_NO_DATE = "no date (no RMC/ZDA/logger stamp; pass --date)"
R_FAR = "time far from the log (bad date)"
R_NO_VARIATION = "magnetic heading without variation"
I_OTHER = "sentences not used"
I_AIS = "AIS"


@dataclass
class _Line:
    number: int
    logger_ns: int | None
    talker: str
    kind: str
    msg: Any  # pynmea2 sentence, or the field list of a THS
    tod: time | None = None
    explicit_date: date | None = None
    t_ns: int | None = None
    reason: str = ""  # rejection of the whole line


def parse_logger_stamp(prefix: str) -> int | None:
    """ns since the epoch of a logger stamp ('2014-08-01T00:00:00.18Z', '1407...' s or ms), or None."""
    text = prefix.strip().strip("[]").strip()
    if not text:
        return None
    if _EPOCH.fullmatch(text):
        value = float(text)
        return int(round(value * (1e6 if len(text.split(".")[0]) >= 12 else 1e9)))
    try:
        moment = datetime.fromisoformat(text.replace(" ", "T", 1))
    except ValueError:
        return None
    if moment.tzinfo is None:
        moment = moment.replace(tzinfo=timezone.utc)
    return _datetime_ns(moment)


def _datetime_ns(moment: datetime) -> int:
    delta = moment - datetime(1970, 1, 1, tzinfo=timezone.utc)
    return (delta.days * 86400 + delta.seconds) * NS + delta.microseconds * 1000


def _day_ns(day: date) -> int:
    return (day - date(1970, 1, 1)).days * DAY_NS


def _tod_ns(tod: time) -> int:
    return ((tod.hour * 60 + tod.minute) * 60 + tod.second) * NS + tod.microsecond * 1000


def _split(raw: bytes) -> tuple[str | None, str | None, str]:
    """(logger prefix, sentence, rejection reason) of one raw line."""
    try:
        text = raw.decode("ascii")
    except UnicodeDecodeError:
        return None, None, R_GARBAGE
    if any(ord(c) < 32 and c != "\t" for c in text):
        return None, None, R_GARBAGE
    starts = [i for i in (text.find("$"), text.find("!")) if i >= 0]
    if not starts:
        return None, None, R_NOT_NMEA
    start = min(starts)
    return text[:start], text[start:].strip(), ""


def _resolution(raw: str) -> float:
    _, _, decimals = raw.strip().partition(".")
    return 10.0 ** -len(decimals)


def _float(value: Any) -> float | None:
    if value is None or value == "":
        return None
    result = float(value)
    if not math.isfinite(result):
        raise ValueError(f"not finite: {value}")
    return result


def read_nmea(path: Path, index: int, date_hint: date | None = None) -> tuple[list[Record], InputSummary]:
    """The fixes, velocities and headings of one NMEA log, and its account (see the module docstring)."""
    summary = InputSummary(path=path, format="nmea")
    try:
        data = path.read_bytes()
    except OSError as error:
        summary.fatal = f"cannot read: {error.strerror or error}"
        return [], summary
    if not data.strip():
        summary.fatal = "empty file"
        return [], summary
    lines: list[_Line] = []
    with_checksum = 0
    no_checksum: list[_Line] = []
    lines_raw = data.replace(b"\r\n", b"\n").replace(b"\r", b"\n").split(b"\n")  # CRLF, LF or CR
    for number, raw in enumerate(lines_raw, start=1):
        raw = raw.strip(b"\r\n\t \x00")
        if not raw:
            continue
        summary.read += 1
        prefix, sentence, reason = _split(raw)
        if reason:
            summary.rejected[reason] += 1
            continue
        assert prefix is not None and sentence is not None
        if sentence.startswith("!"):
            summary.ignored[I_AIS] += 1
            continue
        logger_ns = parse_logger_stamp(prefix) if prefix.strip() else None
        has_checksum = bool(_CHECKSUM.search(sentence))
        try:
            msg: Any = pynmea2.parse(sentence)
        except pynmea2.ChecksumError:
            summary.rejected[R_CHECKSUM] += 1
            continue
        except pynmea2.SentenceTypeError:
            body = sentence[1:].split("*")[0].split(",")
            if len(body[0]) == 5 and body[0][2:].upper() == "THS":
                msg = body[1:]
                line = _Line(number, logger_ns, body[0][:2].upper(), "THS", msg)
            else:
                summary.ignored[I_OTHER] += 1
                continue
        except pynmea2.ParseError:
            summary.rejected[R_MALFORMED] += 1
            continue
        else:
            kind = getattr(msg, "sentence_type", "")
            talker = getattr(msg, "talker", "")
            if kind not in USED or not talker:
                summary.ignored[I_OTHER] += 1
                if has_checksum:
                    with_checksum += 1
                continue
            line = _Line(number, logger_ns, talker, kind, msg)
        if has_checksum:
            with_checksum += 1
            lines.append(line)
        else:
            no_checksum.append(line)
            lines.append(line)
    if with_checksum:  # a file with checksums: a line without one was cut short
        missing = {id(x) for x in no_checksum}
        for line in no_checksum:
            line.reason = R_TRUNCATED
        lines = [x for x in lines if id(x) not in missing]
        if no_checksum:
            summary.rejected[R_TRUNCATED] += len(no_checksum)
    elif lines:
        summary.timing.append("no checksums in this file (accepted unchecked)")
    _resolve_times(lines, date_hint, summary)
    records = _records(lines, index, summary)
    return records, summary


def _resolve_times(lines: list[_Line], date_hint: date | None, summary: InputSummary) -> None:
    """Give every usable line its time (``t_ns``) or a rejection reason."""
    timed: list[_Line] = []
    for line in lines:
        if line.kind not in TIMED:
            continue
        try:
            tod = line.msg.timestamp
            if line.kind == "ZDA":
                line.explicit_date = date(int(line.msg.year), int(line.msg.month), int(line.msg.day))
            elif line.kind == "RMC":
                stamp = line.msg.datestamp
                line.explicit_date = stamp if isinstance(stamp, date) else None
        except (ValueError, TypeError, AttributeError):
            line.reason = R_FIELD
            continue
        if not isinstance(tod, time):
            line.reason = R_NO_TIME if tod in (None, "") else R_FIELD
            continue
        line.tod = tod
        timed.append(line)
    first = next((x for x in timed if x.explicit_date is not None), None)
    first_ns = (
        None
        if first is None or first.explicit_date is None or first.tod is None
        else (_day_ns(first.explicit_date) + _tod_ns(first.tod))
    )
    last_ns: int | None = None
    for line in timed:
        assert line.tod is not None
        tod = _tod_ns(line.tod)
        if line.explicit_date is not None:
            t = _day_ns(line.explicit_date) + tod
        elif line.logger_ns is not None:
            t = _nearest(line.logger_ns // DAY_NS * DAY_NS + tod, line.logger_ns)
        elif last_ns is not None:
            t = _nearest(last_ns // DAY_NS * DAY_NS + tod, last_ns)
            if t < last_ns - HALF_DAY_NS:
                t += DAY_NS
        elif first_ns is not None:
            t = _nearest(first_ns // DAY_NS * DAY_NS + tod, first_ns)
        elif date_hint is not None:
            t = _day_ns(date_hint) + tod
        else:
            line.reason = R_NO_DATE
            continue
        line.t_ns = t
        last_ns = t
    times = [x.t_ns for x in timed if x.t_ns is not None]
    if times:
        median = statistics.median_low(times)
        for line in timed:
            if line.t_ns is not None and abs(line.t_ns - median) > TIME_OUTLIER_S * NS:
                line.t_ns, line.reason = None, R_FAR
    anchors: list[_Line] = []  # the first timed line of each new time, in line order
    for line in lines:
        if line.kind in TIMED and line.t_ns is not None and (not anchors or anchors[-1].t_ns != line.t_ns):
            anchors.append(line)
    by_logger = spread = preceding = 0
    j = 0  # anchors[j - 1] is the last anchor before the current line
    for line in lines:
        while j < len(anchors) and anchors[j].number < line.number:
            j += 1
        if line.kind not in TIMELESS or line.reason:
            continue
        if line.logger_ns is not None:
            line.t_ns = line.logger_ns
            by_logger += 1
            continue
        if j == 0:
            line.reason = R_BEFORE_TIME
            continue
        before = anchors[j - 1]
        assert before.t_ns is not None
        after = anchors[j] if j < len(anchors) else None
        close = after is not None and after.t_ns is not None
        if close and after is not None and 0 <= after.t_ns - before.t_ns <= SPREAD_MAX_S * NS:
            share = (line.number - before.number) / (after.number - before.number)
            line.t_ns = before.t_ns + round((after.t_ns - before.t_ns) * share)
            spread += 1
        else:
            line.t_ns = before.t_ns
            preceding += 1
    kinds = sorted({x.talker + x.kind for x in lines if x.kind in TIMELESS})
    if by_logger:
        summary.timing.append(f"{'/'.join(kinds)} timed by the logger stamp")
    if spread or preceding:
        summary.timing.append(
            f"{'/'.join(kinds)} timed by the preceding fix"
            + (f" (spread evenly up to the next one, {spread} of {spread + preceding})" if spread else "")
        )


def _nearest(t: int, reference: int) -> int:
    """t shifted by whole days to within half a day of ``reference``."""
    while t - reference > HALF_DAY_NS:
        t -= DAY_NS
    while reference - t > HALF_DAY_NS:
        t += DAY_NS
    return t


def _position(msg: Any) -> tuple[float, float] | None:
    if not msg.lat or not msg.lon or not msg.lat_dir or not msg.lon_dir:
        return None
    lat, lon = float(msg.latitude), float(msg.longitude)
    hemispheres = msg.lat_dir in ("N", "S") and msg.lon_dir in ("E", "W")
    if not (hemispheres and -90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
        raise ValueError("position out of range")
    return lat, lon


def _records(lines: list[_Line], index: int, summary: InputSummary) -> list[Record]:
    """Fixes, velocities and headings of the timed lines; rejection reasons for the rest."""
    records: list[Record] = []
    variation: float | None = None  # of the latest RMC, for HDM/HDG without one [deg, east +]
    for line in lines:
        msg, kind, key = line.msg, line.kind, (index, line.number)
        source = line.talker + kind
        try:
            if kind == "RMC":
                var = _float(msg.mag_variation)
                if var is not None and msg.mag_var_dir in ("E", "W"):
                    variation = var if msg.mag_var_dir == "E" else -var
        except ValueError:
            pass
        if line.reason:
            summary.rejected[line.reason] += 1
            continue
        assert line.t_ns is not None
        t = line.t_ns
        try:
            if kind == "ZDA":  # a time and date reference only
                summary.used += 1
            elif kind in ("RMC", "GGA", "GLL"):
                if kind == "GGA":
                    valid = str(msg.gps_qual or "0") not in ("0", "")
                else:
                    valid = msg.status == "A" and getattr(msg, "mode_indicator", "A") != "N"
                if not valid:
                    summary.rejected[R_VOID] += 1
                    continue
                position = _position(msg)
                if position is None:
                    summary.rejected[R_VOID] += 1
                    continue
                records.append(Fix(t, position[0], position[1], source, key))
                if kind == "RMC":
                    sog = _float(msg.spd_over_grnd)
                    cog = _float(msg.true_course)
                    if sog is not None and (cog is not None or sog == 0.0):
                        records.append(Velocity(t, sog * KNOT, (cog or 0.0) % 360.0, source, key))
            elif kind == "VTG":
                sog = _float(msg.spd_over_grnd_kts)
                if sog is None and _float(msg.spd_over_grnd_kmph) is not None:
                    sog = float(msg.spd_over_grnd_kmph) / 3.6 / KNOT
                cog = _float(msg.true_track)
                if sog is None or (cog is None and sog != 0.0) or getattr(msg, "faa_mode", "A") == "N":
                    summary.rejected[R_VOID] += 1
                    continue
                records.append(Velocity(t, sog * KNOT, (cog or 0.0) % 360.0, source, key))
            else:
                heading = _heading(line, variation)
                if isinstance(heading, str):
                    summary.rejected[heading] += 1
                    continue
                value, magnetic, resolution = heading
                records.append(Heading(t, value % 360.0, source, magnetic, resolution, key))
        except (ValueError, TypeError, AttributeError, IndexError):
            summary.rejected[R_FIELD] += 1
    return records


def _heading(line: _Line, variation: float | None) -> tuple[float, bool, float] | str:
    """(true heading [deg], magnetic source, resolution [deg]) of a heading line, or a rejection reason."""
    msg, kind = line.msg, line.kind
    if kind == "THS":
        raw, mode = (msg + ["", ""])[:2]
        if mode.upper() in ("V", "S") or not raw:
            return R_VOID
        value = float(raw)
        return value, False, _resolution(raw)
    raw = msg.data[0] if msg.data else ""
    if not raw:
        return R_VOID
    value = float(raw)
    if not 0.0 <= value <= 360.0:
        raise ValueError("heading out of range")
    if kind == "HDT":
        return value, False, _resolution(raw)
    if kind == "HDG":
        deviation = _float(msg.deviation)
        if deviation is not None:
            value += deviation if msg.dev_dir == "E" else -deviation
        var = _float(msg.variation)
        if var is not None and msg.var_dir in ("E", "W"):
            variation = var if msg.var_dir == "E" else -var
    if variation is None:
        return R_NO_VARIATION
    return value + variation, True, _resolution(raw)
