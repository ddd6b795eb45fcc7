"""Input samples of the sensor, checked at the door (ROS-free).

The sensor takes plain samples, not messages: :class:`FixSample` (latitude) and :class:`VelSample`
(velocity over ground, ENU, and for odometry also the ship's heading and its rate). The functions
here build them from the plain values a message carries and refuse what must never be used
(:class:`InputRejected`, whose message names the field and its value). Times are integer
nanoseconds (:data:`NS` per second) of the sensor's clock or of the input's own stamps.
"""

from __future__ import annotations

import bisect
import math
from collections import deque
from typing import NamedTuple

from ..core import CompassParameters, ParameterError, wrap_angle

NS = 1_000_000_000
"""Nanoseconds per second: every time in the sensor layer is an integer count of them."""
TWO_PI = 2.0 * math.pi

INPUT_FIX, INPUT_VEL, INPUT_ODOM = "fix", "vel", "odom"
"""The input kinds (also the velocity_source values and the default topic names)."""


class InputRejected(ValueError):
    """An input that must not be used; the message says which field and why."""


class FixSample(NamedTuple):
    """Latitude φ [rad] at ``stamp_ns``. (The samples are NamedTuples: immutable records that are
    cheap to build, one per message.)"""

    stamp_ns: int
    latitude: float


class VelSample(NamedTuple):
    """Velocity over ground (ENU) [m/s] at ``stamp_ns``; for odom also the ship's heading ψ [rad,
    clockwise from North] and its rate [rad/s, positive to starboard]."""

    stamp_ns: int
    v_east: float
    v_north: float
    heading: float | None = None
    heading_rate: float | None = None


def stamp_or_receive(stamp_ns: int, receive_ns: int) -> int:
    """The stamp, or the receive time when the stamp is unset (zero) [ns]."""
    return int(stamp_ns) if stamp_ns > 0 else int(receive_ns)


def _finite(label: str, **values: float) -> None:
    for name, value in values.items():
        if not math.isfinite(value):
            raise InputRejected(f"{label} {name} = {value!r} is not finite")


def fix_sample(
    stamp_ns: int, receive_ns: int, latitude_deg: float, status: int, params: CompassParameters
) -> FixSample:
    """A fix from its latitude [deg] and status; rejects status < 0 (no fix), a non-finite latitude or
    one beyond the compass's latitude limit."""
    if int(status) < 0:
        raise InputRejected(f"fix status = {int(status)} (no fix)")
    latitude_deg = float(latitude_deg)
    if not math.isfinite(latitude_deg):
        _finite("fix", latitude=latitude_deg)
    latitude = math.radians(latitude_deg)
    try:
        params.check_latitude(latitude, "fix latitude")
    except ParameterError as error:
        raise InputRejected(str(error)) from None
    return FixSample(stamp_or_receive(stamp_ns, receive_ns), latitude)


def vel_sample(stamp_ns: int, receive_ns: int, v_east: float, v_north: float) -> VelSample:
    """A velocity over ground in ENU world axes [m/s]; rejects non-finite components."""
    v_east, v_north = float(v_east), float(v_north)
    if not (math.isfinite(v_east) and math.isfinite(v_north)):
        _finite("vel", **{"linear.x": v_east, "linear.y": v_north})
    return VelSample(stamp_or_receive(stamp_ns, receive_ns), v_east, v_north)


def odom_sample(
    stamp_ns: int,
    receive_ns: int,
    orientation: tuple[float, float, float, float],
    forward: float,
    left: float,
    yaw_rate: float,
    twist_frame: str = "body",
) -> VelSample:
    """Heading from an ENU orientation quaternion (x, y, z, w; yaw → ψ = π/2 − yaw) and velocity
    from the twist.

    ``twist_frame = body`` (nav_msgs convention, twist in child_frame_id, forward-left-up):
    v_E = u sin ψ − v_l cos ψ, v_N = u cos ψ + v_l sin ψ (PHYSICS.md §1.4); ``world``: ENU
    (``forward`` is then v_E and ``left`` v_N). The heading rate is −yaw_rate.
    """
    qx, qy, qz, qw = (float(q) for q in orientation)
    _finite("odom", **{"orientation.x": qx, "orientation.y": qy, "orientation.z": qz, "orientation.w": qw})
    _finite("odom", **{"twist.linear.x": forward, "twist.linear.y": left, "twist.angular.z": yaw_rate})
    norm = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    if not 0.5 < norm < 1.5:
        raise InputRejected(f"odom orientation quaternion norm = {norm:g} is not 1")
    yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    heading = (math.pi / 2 - yaw) % TWO_PI
    if twist_frame == "body":
        s, c = math.sin(heading), math.cos(heading)
        v_east, v_north = forward * s - left * c, forward * c + left * s
    else:
        v_east, v_north = float(forward), float(left)
    return VelSample(stamp_or_receive(stamp_ns, receive_ns), v_east, v_north, heading, -float(yaw_rate))


class HeadingHistory:
    """Recent (stamp, heading, rate) samples of the odom orientation, interpolated at a stamp."""

    def __init__(self, keep_s: float) -> None:
        self.keep_ns = int(keep_s * NS)
        self._samples: deque[tuple[int, float, float]] = deque()

    def clear(self) -> None:
        """Forget all samples."""
        self._samples.clear()

    def add(self, stamp_ns: int, heading: float, rate: float) -> None:
        """Append a sample; a stamp older than the newest clears the history first."""
        if self._samples and stamp_ns <= self._samples[-1][0]:
            if stamp_ns == self._samples[-1][0]:
                self._samples.pop()
            else:
                self._samples.clear()
        self._samples.append((int(stamp_ns), float(heading), float(rate)))
        while self._samples[0][0] < stamp_ns - self.keep_ns:
            self._samples.popleft()

    @property
    def newest_ns(self) -> int | None:
        """Stamp of the newest sample [ns]."""
        return self._samples[-1][0] if self._samples else None

    @property
    def newest(self) -> tuple[int, float, float] | None:
        """The newest (stamp [ns], heading [rad], rate [rad/s])."""
        return self._samples[-1] if self._samples else None

    def at(self, stamp_ns: int, extrapolate: bool) -> tuple[float, float] | None:
        """Heading [rad] and rate [rad/s] at a stamp: interpolated inside, the nearest end outside
        (continued at its rate beyond the newest when ``extrapolate``)."""
        if not self._samples:
            return None
        newest = self._samples[-1]
        if stamp_ns >= newest[0]:
            rate = newest[2] if extrapolate else 0.0
            return (newest[1] + rate * (stamp_ns - newest[0]) / NS) % TWO_PI, rate
        if stamp_ns <= self._samples[0][0]:
            return self._samples[0][1], self._samples[0][2]
        i = bisect.bisect_left(self._samples, (stamp_ns, -math.inf, -math.inf))
        (t0, h0, r0), (t1, h1, r1) = self._samples[i - 1], self._samples[i]
        f = (stamp_ns - t0) / (t1 - t0)
        return (h0 + f * wrap_angle(h1 - h0)) % TWO_PI, r0 + f * (r1 - r0)
