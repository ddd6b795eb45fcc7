"""A small CDR codec for the fixed-layout messages of the contract, without building message objects.

rclpy's (de)serialisation goes through Python message classes: a NavSatFix costs ~25 µs to
deserialise and an Imu ~40 µs to build and serialise, more than the compass's own work per tick.
Replay, record and the node's raw subscriptions use these functions instead: ``struct`` over the
byte layout of the ROS 2 serialisation (XCDR1 as rmw_fastrtps writes it: a 4-byte encapsulation
header, then each field aligned to its size — 8 for doubles — counted from the end of that header;
strings are a uint32 length including the terminating NUL, then the bytes). Both byte orders are
read; the little-endian one is written. Padding is written as zeros.

Only what the contract needs is decoded (the header stamp and the fields the sensor reads), and
only the contract's output layouts are encoded (see :mod:`.contract` for the meaning of each field).
The tests check every function against rclpy's serialisation of the same values, both ways.
"""

from __future__ import annotations

import struct

__all__ = [
    "CdrError",
    "decode_navsatfix",
    "decode_odometry",
    "decode_twist_stamped",
    "encode_diagnostic_array",
    "encode_imu",
    "encode_vector3_stamped",
]

NS = 1_000_000_000
_HEADER_LE = b"\x00\x01\x00\x00"
_STAMP = {"<": struct.Struct("<iII"), ">": struct.Struct(">iII")}
_INT8 = {"<": struct.Struct("<b"), ">": struct.Struct(">b")}
_DOUBLE1 = {"<": struct.Struct("<d"), ">": struct.Struct(">d")}
_DOUBLE2 = {"<": struct.Struct("<2d"), ">": struct.Struct(">2d")}
_DOUBLE3 = {"<": struct.Struct("<3d"), ">": struct.Struct(">3d")}
_DOUBLE4 = {"<": struct.Struct("<4d"), ">": struct.Struct(">4d")}
_LENGTH = {"<": struct.Struct("<I"), ">": struct.Struct(">I")}
_IMU_BODY = struct.Struct("<37d")
_VECTOR3 = struct.Struct("<3d")


class CdrError(ValueError):
    """The bytes are not a serialised message of the expected type (too short, bad header, bad string)."""


def _byte_order(data: bytes | memoryview) -> str:
    if len(data) < 4 or data[0] != 0 or data[1] not in (0, 1):
        raise CdrError(f"not a CDR message (encapsulation header {bytes(data[:4]).hex() or 'missing'})")
    return "<" if data[1] == 1 else ">"


def _align(offset: int, size: int) -> int:
    """``offset`` (counted from the end of the 4-byte header) rounded up to a multiple of ``size``."""
    return offset + (-offset) % size


def _header(data: bytes | memoryview, order: str) -> tuple[int, int]:
    """(stamp [ns], offset after std_msgs/Header) of the serialised message starting with a Header."""
    try:
        sec, nanosec, length = _STAMP[order].unpack_from(data, 4)
    except struct.error:
        raise CdrError(f"message of {len(data)} bytes is too short for a std_msgs/Header") from None
    end = 16 + length
    if length < 1 or end > len(data):
        raise CdrError(f"frame_id length {length} does not fit a message of {len(data)} bytes")
    return sec * NS + nanosec, end - 4


def _string_end(data: bytes | memoryview, offset: int, order: str) -> int:
    """The offset after the CDR string at ``offset`` (header-relative)."""
    offset = _align(offset, 4)
    try:
        (length,) = _LENGTH[order].unpack_from(data, 4 + offset)
    except struct.error:
        raise CdrError(f"message of {len(data)} bytes ends inside a string length") from None
    end = offset + 4 + length
    if length < 1 or end + 4 > len(data):
        raise CdrError(f"string length {length} does not fit a message of {len(data)} bytes")
    return end


def _unpack(codec: dict[str, struct.Struct], data: bytes | memoryview, offset: int, order: str) -> tuple:
    try:
        return codec[order].unpack_from(data, 4 + offset)
    except struct.error:
        raise CdrError(f"message of {len(data)} bytes is too short at byte {4 + offset}") from None


def _require(data: bytes | memoryview, end: int, what: str) -> None:
    """The whole layout must be there: a message cut short is an error even where the fields read are in."""
    if 4 + end > len(data):
        raise CdrError(f"{what} needs {4 + end} bytes, the message has {len(data)}")


def decode_navsatfix(data: bytes | memoryview) -> tuple[int, float, int]:
    """(header stamp [ns], latitude [deg], status.status) of a serialised sensor_msgs/NavSatFix."""
    order = _byte_order(data)
    stamp, offset = _header(data, order)
    (status,) = _unpack(_INT8, data, offset, order)  # status.status; status.service is a uint16
    position = _align(_align(offset + 1, 2) + 2, 8)
    _require(data, position + 12 * 8 + 1, "sensor_msgs/NavSatFix")  # 3 doubles, covariance[9], a uint8
    (latitude,) = _unpack(_DOUBLE1, data, position, order)
    return stamp, latitude, status


def decode_twist_stamped(data: bytes | memoryview) -> tuple[int, float, float]:
    """(header stamp [ns], twist.linear.x, twist.linear.y) of a serialised geometry_msgs/TwistStamped."""
    order = _byte_order(data)
    stamp, offset = _header(data, order)
    twist = _align(offset, 8)
    _require(data, twist + 6 * 8, "geometry_msgs/TwistStamped")
    linear_x, linear_y = _unpack(_DOUBLE2, data, twist, order)
    return stamp, linear_x, linear_y


def decode_odometry(
    data: bytes | memoryview,
) -> tuple[int, tuple[float, float, float, float], float, float, float]:
    """(header stamp [ns], pose orientation (x, y, z, w), twist.linear.x, twist.linear.y, twist.angular.z)
    of a serialised nav_msgs/Odometry."""
    order = _byte_order(data)
    stamp, offset = _header(data, order)
    pose = _align(_string_end(data, offset, order), 8)  # after child_frame_id
    orientation = _unpack(_DOUBLE4, data, pose + 24, order)  # after position (3 doubles)
    twist = pose + (3 + 4 + 36) * 8  # after pose.pose and pose.covariance[36]
    _require(data, twist + (6 + 36) * 8, "nav_msgs/Odometry")
    linear_x, linear_y, _ = _unpack(_DOUBLE3, data, twist, order)
    (angular_z,) = _unpack(_DOUBLE1, data, twist + 40, order)
    return stamp, orientation, linear_x, linear_y, angular_z


def _header_bytes(stamp_ns: int, frame_id: str) -> bytes:
    """The encapsulation header and a std_msgs/Header, padded to the 8-byte alignment of a double."""
    name = frame_id.encode("utf-8", errors="replace").replace(b"\x00", b"") + b"\x00"
    stamp_ns = max(0, int(stamp_ns))
    body = struct.pack("<iII", stamp_ns // NS, stamp_ns % NS, len(name)) + name
    return _HEADER_LE + body + b"\x00" * ((-len(body)) % 8)


def encode_imu(
    stamp_ns: int,
    frame_id: str,
    orientation: tuple[float, float, float, float],
    orientation_covariance: tuple[float, ...],
    angular_velocity: tuple[float, float, float],
    angular_velocity_covariance: tuple[float, ...],
    linear_acceleration: tuple[float, float, float],
    linear_acceleration_covariance: tuple[float, ...],
) -> bytes:
    """A serialised sensor_msgs/Imu (orientation as x, y, z, w; covariances row-major, 9 each)."""
    return _header_bytes(stamp_ns, frame_id) + _IMU_BODY.pack(
        *orientation,
        *orientation_covariance,
        *angular_velocity,
        *angular_velocity_covariance,
        *linear_acceleration,
        *linear_acceleration_covariance,
    )


def encode_vector3_stamped(stamp_ns: int, frame_id: str, x: float, y: float, z: float) -> bytes:
    """A serialised geometry_msgs/Vector3Stamped."""
    return _header_bytes(stamp_ns, frame_id) + _VECTOR3.pack(x, y, z)


def _string(out: bytearray, text: str) -> None:
    """Append a CDR string (uint32 length with the NUL, aligned to 4 from the end of the header); a NUL
    inside the text would end it for every C reader, so NULs are dropped; a lone surrogate (a file name
    decoded with surrogateescape) has no UTF-8 form and becomes ``?``."""
    out.extend(b"\x00" * ((-(len(out) - 4)) % 4))
    data = text.encode("utf-8", errors="replace").replace(b"\x00", b"")
    out.extend(_LENGTH["<"].pack(len(data) + 1))
    out.extend(data)
    out.append(0)


def encode_diagnostic_array(
    stamp_ns: int,
    frame_id: str,
    statuses: list[tuple[int | bytes, str, str, str, list[tuple[str, str]]]],
) -> bytes:
    """A serialised diagnostic_msgs/DiagnosticArray of ``(level, name, message, hardware_id,
    [(key, value), ...])`` statuses (level: 0 OK, 1 WARN, 2 ERROR, 3 STALE, as an int or one byte,
    the type rclpy gives DiagnosticStatus.OK and the others)."""
    stamp_ns = max(0, int(stamp_ns))
    out = bytearray(_HEADER_LE)
    out.extend(struct.pack("<iI", stamp_ns // NS, stamp_ns % NS))
    _string(out, frame_id)
    out.extend(b"\x00" * ((-(len(out) - 4)) % 4))
    out.extend(_LENGTH["<"].pack(len(statuses)))
    for level, name, message, hardware_id, values in statuses:
        out.append(level[0] if isinstance(level, bytes) else level & 0xFF)
        _string(out, name)
        _string(out, message)
        _string(out, hardware_id)
        out.extend(b"\x00" * ((-(len(out) - 4)) % 4))
        out.extend(_LENGTH["<"].pack(len(values)))
        for key, value in values:
            _string(out, key)
            _string(out, value)
    return bytes(out)
