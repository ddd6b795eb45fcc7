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

import functools
import struct

__all__ = [
    "CdrError",
    "ImuEncoder",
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
_STAMP_LE = struct.Struct("<iI")
_LENGTH_LE = _LENGTH["<"]
_IMU_BODY = struct.Struct("<37d")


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


_STAMP_FRAME_LE = _STAMP["<"]
_INT8_LE = _INT8["<"]
_DOUBLE1_LE = _DOUBLE1["<"]
_DOUBLE2_LE = _DOUBLE2["<"]


def decode_navsatfix(data: bytes | memoryview) -> tuple[int, float, int]:
    """(header stamp [ns], latitude [deg], status.status) of a serialised sensor_msgs/NavSatFix."""
    size = len(data)
    if size >= 16 and data[0] == 0 and data[1] == 1:  # little-endian and complete: the short path
        sec, nanosec, length = _STAMP_FRAME_LE.unpack_from(data, 4)
        offset = 12 + length
        position = (((offset + 2) & ~1) + 2 + 7) & ~7  # _align(_align(offset + 1, 2) + 2, 8)
        if length >= 1 and 4 + position + 12 * 8 + 1 <= size:
            return (
                sec * NS + nanosec,
                _DOUBLE1_LE.unpack_from(data, 4 + position)[0],
                _INT8_LE.unpack_from(data, 4 + offset)[0],
            )
    return _decode_navsatfix(data)


def _decode_navsatfix(data: bytes | memoryview) -> tuple[int, float, int]:
    """:func:`decode_navsatfix` of either byte order, with the error of a message that does not fit."""
    order = _byte_order(data)
    stamp, offset = _header(data, order)
    (status,) = _unpack(_INT8, data, offset, order)  # status.status; status.service is a uint16
    position = _align(_align(offset + 1, 2) + 2, 8)
    _require(data, position + 12 * 8 + 1, "sensor_msgs/NavSatFix")  # 3 doubles, covariance[9], a uint8
    (latitude,) = _unpack(_DOUBLE1, data, position, order)
    return stamp, latitude, status


def decode_twist_stamped(data: bytes | memoryview) -> tuple[int, float, float]:
    """(header stamp [ns], twist.linear.x, twist.linear.y) of a serialised geometry_msgs/TwistStamped."""
    size = len(data)
    if size >= 16 and data[0] == 0 and data[1] == 1:  # little-endian and complete: the short path
        sec, nanosec, length = _STAMP_FRAME_LE.unpack_from(data, 4)
        twist = (12 + length + 7) & ~7  # _align(12 + length, 8)
        if length >= 1 and 4 + twist + 6 * 8 <= size:
            linear_x, linear_y = _DOUBLE2_LE.unpack_from(data, 4 + twist)
            return sec * NS + nanosec, linear_x, linear_y
    return _decode_twist_stamped(data)


def _decode_twist_stamped(data: bytes | memoryview) -> tuple[int, float, float]:
    """:func:`decode_twist_stamped` of either byte order, with the error of a message that does not fit."""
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


@functools.lru_cache(maxsize=256)
def _frame_block(frame_id: str) -> bytes:
    """The frame_id string of a std_msgs/Header and the padding after it to the 8-byte alignment of a
    double (what follows the stamp; the same for every message of that frame)."""
    name = frame_id.encode("utf-8", errors="replace").replace(b"\x00", b"") + b"\x00"
    return _LENGTH_LE.pack(len(name)) + name + b"\x00" * ((-(12 + len(name))) % 8)


def _header_bytes(stamp_ns: int, frame_id: str) -> bytes:
    """The encapsulation header and a std_msgs/Header, padded to the 8-byte alignment of a double."""
    stamp_ns = max(0, int(stamp_ns))
    return _HEADER_LE + _STAMP_LE.pack(stamp_ns // NS, stamp_ns % NS) + _frame_block(frame_id)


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


class ImuEncoder:
    """:func:`encode_imu` of one frame_id with the fields a heading output does not change fixed: the
    first 8 orientation covariances, the angular velocity covariance, the linear acceleration and its
    covariance. :meth:`encode` packs the rest in one ``struct`` call (the same bytes)."""

    def __init__(
        self,
        frame_id: str,
        orientation_covariance_head: tuple[float, ...],
        angular_velocity_covariance: tuple[float, ...],
        linear_acceleration: tuple[float, float, float],
        linear_acceleration_covariance: tuple[float, ...],
    ) -> None:
        """Fix ``frame_id``, orientation_covariance[0:8], and the other constant fields."""
        if (len(orientation_covariance_head), len(angular_velocity_covariance)) != (8, 9) or (
            len(linear_acceleration),
            len(linear_acceleration_covariance),
        ) != (3, 9):
            raise ValueError("ImuEncoder needs 8 orientation covariances, then 9, 3 and 9 values")
        self._block = _frame_block(frame_id)
        self._head = struct.pack("<8d", *orientation_covariance_head)
        self._tail = struct.pack(
            "<21d", *angular_velocity_covariance, *linear_acceleration, *linear_acceleration_covariance
        )
        self._pack = struct.Struct(f"<4siI{len(self._block)}s4d64sd3d168s").pack

    def encode(
        self,
        stamp_ns: int,
        orientation: tuple[float, float, float, float],
        variance: float,
        angular_velocity: tuple[float, float, float],
    ) -> bytes:
        """The serialised Imu at ``stamp_ns`` [ns] of ``orientation`` (x, y, z, w), orientation_covariance[8]
        = ``variance`` and ``angular_velocity`` (x, y, z) [rad/s]."""
        stamp_ns = max(0, int(stamp_ns))
        x, y, z, w = orientation
        rx, ry, rz = angular_velocity
        return self._pack(
            _HEADER_LE, stamp_ns // NS, stamp_ns % NS, self._block, x, y, z, w,
            self._head, variance, rx, ry, rz, self._tail,
        )  # fmt: skip


@functools.lru_cache(maxsize=256)
def _vector3_stamped_pack(frame_id: str) -> tuple[bytes, functools.partial[bytes]]:
    block = _frame_block(frame_id)
    return block, functools.partial(struct.Struct(f"<4siI{len(block)}s3d").pack, _HEADER_LE)


def encode_vector3_stamped(stamp_ns: int, frame_id: str, x: float, y: float, z: float) -> bytes:
    """A serialised geometry_msgs/Vector3Stamped."""
    block, pack = _vector3_stamped_pack(frame_id)
    stamp_ns = max(0, int(stamp_ns))
    return pack(stamp_ns // NS, stamp_ns % NS, block, x, y, z)


def _string(out: bytearray, text: str) -> None:
    """Append a CDR string (uint32 length with the NUL, aligned to 4 from the end of the header); a NUL
    inside the text would end it for every C reader, so NULs are dropped; a lone surrogate (a file name
    decoded with surrogateescape) has no UTF-8 form and becomes ``?``."""
    out.extend(_PADS[-(len(out) - 4) & 3])
    out.extend(_cdr_string(text))


_PADS = (b"", b"\x00", b"\x00\x00", b"\x00\x00\x00")
_CONSTANT_STRINGS: dict[str, bytes] = {}
"""CDR strings of the texts that recur in every diagnostics message (keys, names), by text."""
_CONSTANT_STRINGS_MAX = 4096


def _cdr_string(text: str) -> bytes:
    """A CDR string, unaligned: uint32 length with the NUL, the UTF-8 bytes (NULs dropped, a lone
    surrogate as ``?``), the NUL."""
    data = text.encode("utf-8", "replace")
    if b"\x00" in data:
        data = data.replace(b"\x00", b"")
    return _LENGTH_LE.pack(len(data) + 1) + data + b"\x00"


def _constant_string(text: str) -> bytes:
    """:func:`_cdr_string` of a recurring text, encoded once (at most 4096 distinct texts are kept)."""
    data = _CONSTANT_STRINGS.get(text)
    if data is None:
        data = _cdr_string(text)
        if len(_CONSTANT_STRINGS) < _CONSTANT_STRINGS_MAX:
            _CONSTANT_STRINGS[text] = data
    return data


def encode_diagnostic_array(
    stamp_ns: int,
    frame_id: str,
    statuses: list[tuple[int | bytes, str, str, str, list[tuple[str, str]]]],
) -> bytes:
    """A serialised diagnostic_msgs/DiagnosticArray of ``(level, name, message, hardware_id,
    [(key, value), ...])`` statuses (level: 0 OK, 1 WARN, 2 ERROR, 3 STALE, as an int or one byte,
    the type rclpy gives DiagnosticStatus.OK and the others).

    The keys, names and hardware ids are encoded once per distinct text (they recur in every message);
    the parts are joined once: ``pos`` is the offset from the end of the encapsulation header, which
    the 4-byte alignment of every string length counts from."""
    stamp_ns = max(0, int(stamp_ns))
    pads = _PADS
    frame = _cdr_string(frame_id)
    parts = [_HEADER_LE, _STAMP_LE.pack(stamp_ns // NS, stamp_ns % NS), frame]
    pos = 8 + len(frame)
    parts.append(pads[-pos & 3])
    pos += -pos & 3
    parts.append(_LENGTH_LE.pack(len(statuses)))
    pos += 4
    append = parts.append
    for level, name, message, hardware_id, values in statuses:
        append(bytes((level[0] if isinstance(level, bytes) else level & 0xFF,)))
        pos += 1
        for text in (_constant_string(name), _cdr_string(message), _constant_string(hardware_id)):
            pad = -pos & 3
            append(pads[pad])
            append(text)
            pos += pad + len(text)
        pad = -pos & 3
        append(pads[pad])
        append(_LENGTH_LE.pack(len(values)))
        pos += pad + 4
        prefixes, last = _KEY_PREFIXES, _LAST_VALUES
        for key, value in values:
            table = prefixes.get(key)
            if table is None:
                table = _key_prefixes(key)
            prefix, delta = table[pos & 3]
            kept = last.get(key)
            if kept is not None and kept[0] == value:
                text = kept[1]
            else:
                text = _cdr_string(value)
                if kept is not None or len(last) < _CONSTANT_STRINGS_MAX:
                    last[key] = (value, text)
            append(prefix)
            append(text)
            pos += delta + len(text)
    return b"".join(parts)


_LAST_VALUES: dict[str, tuple[str, bytes]] = {}
"""The last value of each key and its CDR string: most diagnostics values do not change between messages."""


_KEY_PREFIXES: dict[str, tuple[tuple[bytes, int], ...]] = {}
"""What precedes a KeyValue's value length, by key and by the offset modulo 4 the KeyValue starts at:
(the key's padding, the key string, the value's padding; its length)."""


def _key_prefixes(key: str) -> tuple[tuple[bytes, int], ...]:
    """The 4 :data:`_KEY_PREFIXES` entries of ``key`` (kept for at most 4096 distinct keys)."""
    text = _cdr_string(key)
    table = []
    for start in range(4):
        pad = -start & 3
        after = start + pad + len(text)
        prefix = _PADS[pad] + text + _PADS[-after & 3]
        table.append((prefix, len(prefix)))
    entry = tuple(table)
    if len(_KEY_PREFIXES) < _CONSTANT_STRINGS_MAX:
        _KEY_PREFIXES[key] = entry
    return entry
