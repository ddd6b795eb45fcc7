"""``gyrocompass-sim import``: a voyage read from NMEA/GPX/CSV logs written as a rosbag2 MCAP bag.

The bag holds what ``replay`` and ``compare`` take from a recording:

- ``/fix`` (sensor_msgs/NavSatFix, frame ``gps``): the positions, status FIX, covariance unknown;
- ``/vel`` (geometry_msgs/TwistStamped, ENU: linear.x east, linear.y north [m/s]) at the fix times: from the
  log's speed/course over ground, or from the positions where it has none (the summary says which);
- ``/heading/reference`` (sensor_msgs/Imu, REP-145 yaw-only ENU orientation as the compass node publishes
  its ``heading``): the log's true heading (HDT/THS, or HDG/HDM corrected by the variation), heading
  variance from the logged resolution (r²/12), roll/pitch unknown (variance 1e6, as the node), rates and
  accelerations absent (covariance[0] = −1), frame_id ``heading_<source>`` (e.g. ``heading_hehdt``);
  other heading sources of the log on ``/heading/reference/<source>`` (e.g. ``/heading/reference/inhdt``).

Log time and header stamp are the sentence UTC (see :mod:`gyrocompass_sim.voyage.nmea_log`). The output path
is checked before any log is read; an existing bag is replaced only with ``overwrite``, and only once the new
one is complete (written beside it, then renamed).
"""

from __future__ import annotations

import math
import os
import shutil
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import date
from pathlib import Path

from sensor_msgs.msg import Imu

from ..rosmsg.contract import (
    TOPIC_FIX,
    TOPIC_VEL,
    UNKNOWN_VARIANCE,
    fix_message,
    heading_to_yaw,
    ns_to_stamp,
    vel_message,
)
from ..voyage import Heading, Voyage, load_voyage
from .bagio import DEFAULT_COMPRESSION, BagError, BagExistsError, BagWriter

TOPIC_REFERENCE = "heading/reference"


@dataclass(frozen=True)
class ImportResult:
    """What was written: the voyage (with its per-input accounts) and messages per topic."""

    voyage: Voyage
    counts: dict[str, int]
    output: Path

    def line(self) -> str:
        """The closing line of ``gyrocompass-sim import``."""
        v = self.voyage
        text = (
            f"wrote {self.output}: {self.counts.get('/' + TOPIC_FIX, 0)} fix, "
            f"{self.counts.get('/' + TOPIC_VEL, 0)} vel (from {v.vel_source})"
        )
        if v.heading_source:
            kind = "magnetic + variation" if v.headings and v.headings[0].magnetic else "true"
            text += f", {len(v.headings)} heading/reference ({v.heading_source}, {kind})"
        for source, items in v.other_headings.items():
            text += f", {len(items)} heading/reference/{source.lower()}"
        return text + f"; {(v.end_ns - v.start_ns) / 1e9 / 60:.1f} min"


def reference_message(heading: Heading, frame_id: str = "heading_reference") -> Imu:
    """sensor_msgs/Imu of a logged true heading: yaw-only ENU orientation, variance (resolution²/12)."""
    msg = Imu()
    msg.header.stamp = ns_to_stamp(heading.t_ns)
    msg.header.frame_id = frame_id
    yaw = heading_to_yaw(math.radians(heading.heading_deg))
    msg.orientation.z = math.sin(yaw / 2)
    msg.orientation.w = math.cos(yaw / 2)
    variance = math.radians(heading.resolution_deg) ** 2 / 12.0
    msg.orientation_covariance = [UNKNOWN_VARIANCE, 0.0, 0.0, 0.0, UNKNOWN_VARIANCE, 0.0, 0.0, 0.0, variance]
    msg.angular_velocity_covariance[0] = -1.0  # no rates
    msg.linear_acceleration_covariance[0] = -1.0  # no accelerations
    return msg


def check_output(output: str | os.PathLike[str], overwrite: bool) -> Path:
    """The output path, refused when it exists (unless ``overwrite`` and it is a bag)."""
    path = Path(output)
    if os.path.lexists(path):
        if not overwrite:
            raise BagExistsError(f"{path} exists already; not overwriting it (--overwrite replaces it)")
        is_bag = path.is_dir() and ((path / "metadata.yaml").is_file() or any(path.glob("*.mcap")))
        if not is_bag:
            raise BagError(f"{path} exists and is not a bag folder; not replacing it")
    if not path.parent.is_dir():
        raise BagError(f"{path.parent}: no such folder for the output bag")
    return path


def write_voyage(
    voyage: Voyage, output: str | os.PathLike[str], compression: str = DEFAULT_COMPRESSION
) -> dict[str, int]:
    """Write the voyage's topics into the new bag ``output``; returns messages per topic."""
    streams: list[tuple[int, int, str, object]] = []  # (time, order, topic, message)
    for fix in voyage.fixes:
        msg = fix_message(fix.t_ns, math.radians(fix.lat_deg), math.radians(fix.lon_deg))
        streams.append((fix.t_ns, 0, TOPIC_FIX, msg))
    for vel in voyage.velocities:
        cog = math.radians(vel.cog_deg)
        msg = vel_message(vel.t_ns, vel.sog_mps * math.sin(cog), vel.sog_mps * math.cos(cog))
        streams.append((vel.t_ns, 1, TOPIC_VEL, msg))
    for heading in voyage.headings:  # frame_id names the source, e.g. heading_iihdg
        frame = f"heading_{heading.source.lower()}"
        streams.append((heading.t_ns, 2, TOPIC_REFERENCE, reference_message(heading, frame)))
    for source, items in voyage.other_headings.items():
        topic = f"{TOPIC_REFERENCE}/{source.lower()}"
        for heading in items:
            streams.append((heading.t_ns, 3, topic, reference_message(heading, f"heading_{source.lower()}")))
    streams.sort(key=lambda item: (item[0], item[1]))
    with BagWriter(output, compression=compression, chunk_interval=3600.0) as writer:
        writer.add_topic(TOPIC_FIX, "sensor_msgs/msg/NavSatFix")
        writer.add_topic(TOPIC_VEL, "geometry_msgs/msg/TwistStamped")
        if voyage.headings:
            writer.add_topic(TOPIC_REFERENCE, "sensor_msgs/msg/Imu")
        for t_ns, _, topic, msg in streams:
            writer.write_message(topic, t_ns, msg)
        return writer.counts


def import_logs(
    logs: Sequence[str | os.PathLike[str]],
    output: str | os.PathLike[str],
    *,
    fmt: str = "auto",
    date_hint: date | None = None,
    heading_source: str | None = None,
    overwrite: bool = False,
    compression: str = DEFAULT_COMPRESSION,
) -> ImportResult:
    """Read, merge and check ``logs``, then write them as the bag ``output``.

    Raises :class:`BagError` for a bad output path (before reading anything) or a missing log, and
    :class:`~gyrocompass_sim.voyage.NothingUsable` when no fix survives.
    """
    path = check_output(output, overwrite)
    for log in logs:
        if not Path(log).is_file():
            raise BagError(f"{log}: no such log file")
    voyage = load_voyage([Path(p) for p in logs], fmt, date_hint, heading_source)
    workdir = Path(tempfile.mkdtemp(prefix=f".{path.name}.importing-", dir=path.parent))
    try:
        counts = write_voyage(voyage, workdir / path.name, compression)
        if os.path.lexists(path):
            shutil.rmtree(path)
        os.replace(workdir / path.name, path)
    finally:
        shutil.rmtree(workdir, ignore_errors=True)
    return ImportResult(voyage, counts, path)
