"""Rosbag2 bags with MCAP storage: writing, reading, recovery of interrupted recordings.

A bag is a folder ``NAME/`` holding ``metadata.yaml`` and ``NAME.mcap`` (rosbag2 format version 9, the
layout ``ros2 bag info/play`` reads). Every channel carries its full ``ros2msg`` schema, so Foxglove and
``mcap-ros2-support`` decode every topic without ROS installed. Timestamps are integer nanoseconds
(the MCAP ``log_time``: receive time for a recording, the model time for bags written offline).

Crash safety: messages are collected in an MCAP chunk in memory; the chunk is written and flushed to the
operating system when it reaches ``chunk_size`` bytes or is ``chunk_interval`` seconds old (and on
:meth:`BagWriter.flush`). After a SIGKILL the ``.mcap`` lacks its summary and footer and the folder lacks
``metadata.yaml``; :func:`read_bag` then reads the file as a stream and recovers every message of every
complete chunk (at most ``chunk_interval`` seconds of data are lost).

Splitting (``max_duration``, ``max_size``, as rosbag2's ``--max-bag-duration``/``--max-bag-size``): the bag
is cut into files ``NAME_0.mcap``, ``NAME_1.mcap``, ... listed in ``metadata.yaml``; each file is closed
(summary, footer) when the next one starts, so a crash loses at most the open file's open chunk. The open
file is ``NAME.mcap`` while recording (renamed ``NAME_<k>.mcap`` on close).

Chunk compression (:data:`COMPRESSIONS`): ``zstd`` (default), ``lz4`` or ``none``; the MCAP chunk records say
which, so every MCAP reader (rosbags, ``mcap``, Foxglove, ``ros2 bag``) decompresses them.

Speed (replay writes ~5 and reads ~2 messages per 10 Hz tick): rosbags' MCAP writer holds the file, its
summary and ``metadata.yaml``, but :meth:`BagWriter.write` appends the Message records to the pending chunk
itself and :func:`_close_chunk` writes the Chunk and MessageIndex records (the bytes rosbags writes, one
``struct.pack`` per record); :meth:`BagReader.messages` reads the chunks of closed, indexed files itself
(:func:`_chunk_messages`: the messages rosbags' reader yields, in its order) and leaves every other
layout to rosbags' reader.

Only this module touches rosbags, mcap and rclpy's serialisation; errors on bad input are
:class:`BagError` subclasses with a one-line message naming the path.
"""

from __future__ import annotations

import functools
import heapq
import importlib
import logging
import os
import shutil
import struct
import tempfile
import time
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any, NamedTuple

from rosbags.highlevel import AnyReader
from rosbags.interfaces import Qos, QosDurability
from rosbags.rosbag2 import StoragePlugin, Writer, WriterError
from rosbags.rosbag2.storage_mcap import McapWriter
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.store import Typestore

from ..errors import one_line

__all__ = [
    "COMPRESSIONS",
    "DEFAULT_CHUNK_INTERVAL",
    "DEFAULT_COMPRESSION",
    "DEFAULT_CHUNK_SIZE",
    "BagCorruptError",
    "BagError",
    "BagExistsError",
    "BagInfo",
    "BagMessage",
    "BagReader",
    "BagWriter",
    "TopicInfo",
    "bag_info",
    "deserialize",
    "fully_qualified",
    "message_class",
    "normalize_msgtype",
    "ReindexResult",
    "is_healthy",
    "read_bag",
    "reindex",
    "ros_typestore",
]

LOG = logging.getLogger("gyrocompass_sim.bag")

DEFAULT_CHUNK_SIZE = 256 * 1024
"""Uncompressed chunk size (bytes) at which a chunk is written to disk."""
DEFAULT_CHUNK_INTERVAL = 1.0
"""Age (s, wall clock) at which a non-empty chunk is written to disk: the most a SIGKILL can lose."""
COMPRESSIONS = ("zstd", "lz4", "none")
"""Chunk compressions of :class:`BagWriter`."""
DEFAULT_COMPRESSION = "zstd"
_ROSBAGS_CHUNK_LIMIT = 2**20  # rosbags' McapWriter closes a chunk by itself beyond this size

_MCAP_MAGIC = b"\x89MCAP0\r\n"
_OP_HEADER, _OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06


class BagError(Exception):
    """A bag cannot be written or read; the message is one line naming the path."""


class BagExistsError(BagError):
    """The bag path exists already; bags are never overwritten."""


class BagCorruptError(BagError):
    """Not a bag, a truncated or damaged file, or messages that do not match their declared type."""


class BagMessage(NamedTuple):
    """One serialised message of a bag."""

    topic: str
    msgtype: str  # 'pkg/msg/Type'
    timestamp_ns: int  # MCAP log time, ns
    data: bytes  # CDR, as on the wire


@dataclass(frozen=True)
class TopicInfo:
    """A topic of a bag."""

    name: str
    msgtype: str  # 'pkg/msg/Type'
    message_count: int
    qos: tuple[Qos, ...] = ()  # QoS offered by the recorded publishers (empty if unknown)

    @property
    def latched(self) -> bool:
        """True if every recorded publisher was transient-local (a 'latched' topic)."""
        return bool(self.qos) and all(q.durability == QosDurability.TRANSIENT_LOCAL for q in self.qos)


@dataclass(frozen=True)
class BagInfo:
    """Summary of a bag: its topics, message count and time span (ns)."""

    path: Path
    topics: tuple[TopicInfo, ...]
    message_count: int
    start_ns: int  # first message's timestamp, 0 for an empty bag
    end_ns: int  # last message's timestamp, 0 for an empty bag
    recovered: bool  # True when read from an interrupted recording (no summary)

    @property
    def duration_s(self) -> float:
        """Time between the first and the last message, s."""
        return max(0, self.end_ns - self.start_ns) * 1e-9

    def topic(self, name: str) -> TopicInfo:
        """The topic called ``name`` ('fix' and '/fix' are the same topic); raises BagError if absent."""
        wanted = fully_qualified(name)
        for info in self.topics:
            if fully_qualified(info.name) == wanted:
                return info
        raise BagError(f"{self.path}: no topic {name!r} (has: {', '.join(t.name for t in self.topics)})")


def fully_qualified(topic: str) -> str:
    """The topic name with a leading slash ('fix' -> '/fix'): relative names resolve in the root namespace."""
    return topic if topic.startswith("/") else "/" + topic


def normalize_msgtype(msgtype: str) -> str:
    """'sensor_msgs/Imu' or 'sensor_msgs/msg/Imu' -> 'sensor_msgs/msg/Imu'; raises BagError if malformed."""
    parts = msgtype.strip().split("/")
    if len(parts) == 2 and all(parts):
        return f"{parts[0]}/msg/{parts[1]}"
    if len(parts) == 3 and all(parts) and parts[1] == "msg":
        return "/".join(parts)
    raise BagError(f"malformed message type {msgtype!r} (expected 'package/msg/Type')")


@functools.cache
def ros_typestore() -> Typestore:
    """The rosbags type store of ROS 2 Jazzy (message definitions and RIHS01 hashes)."""
    return get_typestore(Stores.ROS2_JAZZY)


@functools.cache
def message_class(msgtype: str) -> Any:
    """The rclpy message class of 'pkg/msg/Type' (imported from the Python package ``pkg.msg``)."""
    msgtype = normalize_msgtype(msgtype)
    package, _, name = msgtype.split("/")
    try:
        module = importlib.import_module(f"{package}.msg")
        cls = getattr(module, name)
    except (ImportError, AttributeError):
        raise BagError(f"message type {msgtype!r} not available to rclpy (is {package} installed?)") from None
    return cls


def deserialize(message: BagMessage) -> Any:
    """The rclpy message object of a bag message; raises BagCorruptError if the data do not fit the type."""
    from rclpy.serialization import deserialize_message

    cls = message_class(message.msgtype)
    try:
        return deserialize_message(message.data, cls)
    except Exception as error:  # rclpy raises RuntimeError/TypeError subclasses from C
        detail = one_line(error).split(", at /")[0]  # drop the C source location rclpy appends
        raise BagCorruptError(
            f"message on {message.topic!r} at t={message.timestamp_ns} ns does not decode as "
            f"{message.msgtype}: {detail}"
        ) from None


# --------------------------------------------------------------------------------------------- writing


class BagWriter:
    """Writes a new rosbag2 bag (MCAP storage, format version 9); use as a context manager.

    ``BagWriter(path)`` refuses an existing ``path`` (:class:`BagExistsError`). Leaving the ``with`` block,
    normally or by an exception (KeyboardInterrupt included), closes the bag with every message written:
    MCAP summary, footer, then ``metadata.yaml``.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        chunk_size: int = DEFAULT_CHUNK_SIZE,
        chunk_interval: float = DEFAULT_CHUNK_INTERVAL,
        compression: str = DEFAULT_COMPRESSION,
        max_duration: float | None = None,
        max_size: int | None = None,
    ) -> None:
        """Prepare writing the bag folder ``path``; ``chunk_size`` (uncompressed) in bytes,
        ``chunk_interval`` in s, ``compression`` one of :data:`COMPRESSIONS`; split into a new file when the
        open one spans ``max_duration`` s of message time or holds ``max_size`` bytes (None: never)."""
        self.path = Path(path)
        if os.path.lexists(self.path):
            raise BagExistsError(f"{self.path} exists already; not overwriting a bag (choose another path)")
        if not 1024 <= chunk_size < _ROSBAGS_CHUNK_LIMIT:
            raise BagError(f"chunk_size {chunk_size} out of range [1024, {_ROSBAGS_CHUNK_LIMIT})")
        if not chunk_interval > 0:
            raise BagError(f"chunk_interval {chunk_interval} must be > 0 s")
        if compression not in COMPRESSIONS:
            raise BagError(f"compression {compression!r} unknown (one of {', '.join(COMPRESSIONS)})")
        self.compression = compression
        if max_duration is not None and not max_duration > 0:
            raise BagError(f"max_duration {max_duration} must be > 0 s")
        if max_size is not None and not max_size >= 4096:
            raise BagError(f"max_size {max_size} must be >= 4096 bytes")
        self.max_duration_ns = None if max_duration is None else int(max_duration * 1e9)
        self.max_size = max_size
        self._splits = max_duration is not None or max_size is not None
        self._files: list[dict[str, int | str]] = []  # closed split files: path, start, end, count
        self._file_start: int | None = None  # first message time of the open file
        self._file_end = 0
        self._file_count = 0
        self._qos_text: dict[str, str] = {}
        self.chunk_size = chunk_size
        self.chunk_interval = chunk_interval
        self._writer: Writer | None = None
        self._storage: McapWriter | None = None
        self._connections: dict[str, Any] = {}
        self._counts: dict[str, int] = {}  # per topic, messages of the closed chunks
        self._topic_of: dict[int, str] = {}  # channel id -> topic
        self._lanes: dict[str, int] = {}  # topic as written (either spelling) -> channel id, while open
        self._chunk_started = 0.0  # monotonic time of the first message of the pending chunk
        self._closed = False
        # The pending chunk, written into rosbags' PendingChunk directly (see _refresh and _settle): its
        # message index, its buffer's write and length, its time span and message count.
        self._msgs: dict[int, list[tuple[int, int]]] = {}
        self._put: Any = None
        self._pos = 0
        self._lo, self._hi = 2**63 - 1, 0

    @property
    def mcap_path(self) -> Path:
        """The MCAP file inside the bag folder."""
        return self.path / f"{self.path.name}.mcap"

    @property
    def splitting(self) -> bool:
        """True when the bag is cut into files by duration or size."""
        return self.max_duration_ns is not None or self.max_size is not None

    @property
    def files(self) -> list[Path]:
        """The closed split files so far (the open one is :attr:`mcap_path`)."""
        return [self.path / str(f["path"]) for f in self._files]

    @property
    def message_count(self) -> int:
        """Messages written so far (all topics)."""
        return sum(self._counts.values()) + self._pending

    @property
    def unflushed(self) -> int:
        """Messages written to the pending chunk but not yet to disk (lost on a SIGKILL now)."""
        return self._pending

    @property
    def _pending(self) -> int:
        """Messages in the pending chunk."""
        return sum(len(index) for index in self._msgs.values())

    @property
    def counts(self) -> dict[str, int]:
        """Messages written so far per topic."""
        counts = dict(self._counts)
        for channel, index in self._msgs.items():
            counts[self._topic_of[channel]] += len(index)
        return counts

    @property
    def topics(self) -> dict[str, str]:
        """Topic name -> message type of the topics added so far."""
        return {name: conn.msgtype for name, conn in self._connections.items()}

    def open(self) -> BagWriter:
        """Create the bag folder and the MCAP file (done by ``with``)."""
        if self._writer is not None or self._closed:
            raise BagError(f"{self.path}: writer already opened")
        try:
            writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
            writer.open()
        except WriterError as error:
            if os.path.lexists(self.path):
                raise BagExistsError(f"{self.path} exists already; not overwriting a bag") from None
            raise BagError(f"{self.path}: cannot create bag: {error}") from None
        except OSError as error:
            raise BagError(f"{self.path}: cannot create bag: {error.strerror or error}") from None
        storage = writer.storage
        if not isinstance(storage, McapWriter):  # pragma: no cover - rosbags internals changed
            writer.abort()
            raise BagError("rosbags MCAP writer has an unexpected layout (rosbags==0.11.9 expected)")
        storage.compression, storage.compressor = _compressor(self.compression)
        self._writer, self._storage = writer, storage
        self._refresh()
        return self

    def __enter__(self) -> BagWriter:
        """Open the bag."""
        return self.open()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc_val: BaseException | None,
        exc_tb: TracebackType | None,
    ) -> None:
        """Close the bag, keeping every message written, whatever ended the block."""
        self.close()

    def add_topic(
        self,
        name: str,
        msgtype: str,
        *,
        msgdef: str | None = None,
        rihs01: str | None = None,
        qos: Sequence[Qos] = (),
    ) -> None:
        """Declare topic ``name`` of type 'pkg/msg/Type' (definition from ROS 2 Jazzy unless ``msgdef``).

        Names are stored fully qualified ('fix' -> '/fix'), as rosbag2 does; write() accepts either.

        ``msgdef`` (ros2msg text, dependencies separated as rosbag2 does) and ``rihs01`` (type hash) are
        needed only for types outside the standard Jazzy set. ``qos``: offered QoS profiles to record.
        Adding the same topic twice with the same type is a no-op; with another type a BagError.
        """
        writer = self._require_open()
        msgtype = normalize_msgtype(msgtype)
        name = fully_qualified(name)
        if name in self._connections:
            if self._connections[name].msgtype != msgtype:
                raise BagError(
                    f"{self.path}: topic {name!r} already has type {self._connections[name].msgtype}, "
                    f"not {msgtype}"
                )
            return
        store = ros_typestore()
        if msgdef is None or rihs01 is None:
            if msgtype not in store.fielddefs:
                raise BagError(
                    f"{self.path}: message type {msgtype} unknown to the ROS 2 Jazzy type store "
                    "(pass msgdef= and rihs01=)"
                )
            msgdef, rihs01 = None, None
        try:
            self._connections[name] = writer.add_connection(
                name,
                msgtype,
                typestore=store if msgdef is None else None,
                msgdef=msgdef,
                rihs01=rihs01,
                offered_qos_profiles=list(qos),
            )
        except Exception as error:  # rosbags raises WriterError or TypesysError
            raise BagError(f"{self.path}: cannot add topic {name!r} ({msgtype}): {error}") from None
        self._counts[name] = 0
        self._qos_text[name] = _qos_text(qos)
        self._topic_of[self._connections[name].id] = name
        self._lanes[name] = self._connections[name].id
        self._refresh()  # the channel record went into the pending chunk

    def write(self, topic: str, timestamp_ns: int, data: bytes | memoryview) -> None:
        """Append one CDR-serialised message of an added topic at ``timestamp_ns`` (ns).

        The lean path of every message: one MCAP Message record (the bytes rosbags' ``McapWriter.write``
        writes) into the pending chunk, its index entry and the chunk's time span; the counts and
        statistics rosbags keeps per message are settled per chunk (:meth:`_settle`).
        """
        channel = self._lanes.get(topic)
        if channel is None:
            channel = self._channel(topic)
        stamp = timestamp_ns if type(timestamp_ns) is int else int(timestamp_ns)
        if stamp < 0:
            raise BagError(
                f"{self.path}: negative timestamp {timestamp_ns} ns on {self._topic_of[channel]!r}"
            )
        if self._splits and (self._file_count or self._msgs) and self._split_due(stamp):
            self._split()
        pos = self._pos
        self._msgs[channel].append((stamp, pos))
        size = len(data)
        self._put(_MESSAGE_RECORD.pack(0x05, 22 + size, channel, 0, stamp, stamp) + data)
        pos += 31 + size
        self._pos = pos
        if stamp < self._lo:
            self._lo = stamp
        if stamp > self._hi:
            self._hi = stamp
        if not self._chunk_started:
            self._chunk_started = time.monotonic()
            if pos >= self.chunk_size:  # the chunk's first message alone fills it
                self.flush()
        elif pos >= self.chunk_size or time.monotonic() - self._chunk_started >= self.chunk_interval:
            self.flush()

    def _channel(self, topic: str) -> int:
        """The channel id of ``topic`` (either spelling); raises BagError if closed or not added."""
        self._require_open()
        connection = self._connections.get(fully_qualified(topic))
        if connection is None:
            raise BagError(f"{self.path}: topic {fully_qualified(topic)!r} was not added (add_topic first)")
        self._lanes[topic] = connection.id
        return int(connection.id)

    def _refresh(self) -> None:
        """Point the lean path at the pending chunk of the open file (after it changed)."""
        assert self._storage is not None
        chunk = self._storage.chunk
        self._msgs, self._put, self._pos = chunk.msgs, chunk.bio.write, chunk.bio.tell()

    def _settle(self) -> None:
        """Bring the bookkeeping of rosbags' Writer and McapWriter, and our own, up to the pending chunk's
        messages (what their ``write`` does per message); before the chunk is closed."""
        writer, storage = self._writer, self._storage
        assert writer is not None and storage is not None
        if not self._pending:
            return
        lo, hi = self._lo, self._hi
        chunk = storage.chunk
        chunk.message_start_time = min(chunk.message_start_time, lo)
        chunk.message_end_time = max(chunk.message_end_time, hi)
        storage.message_start_time = min(storage.message_start_time, lo)
        storage.message_end_time = max(storage.message_end_time, hi)
        writer.min_timestamp = min(writer.min_timestamp, lo)
        writer.max_timestamp = max(writer.max_timestamp, hi)
        for channel, index in chunk.msgs.items():
            count = len(index)
            storage.channel_stats[channel] += count
            writer.counts[channel] += count
            self._counts[self._topic_of[channel]] += count
        self._file_start = lo if self._file_start is None else min(self._file_start, lo)
        self._file_end = max(self._file_end, hi)
        self._file_count += self._pending
        self._lo, self._hi = 2**63 - 1, 0

    def _close_chunk(self) -> None:
        """Settle and close the pending chunk (if any message is in it); the lean path moves to the next."""
        assert self._storage is not None
        self._settle()
        if self._storage.chunk.msgs:
            _close_chunk(self._storage)
        self._refresh()

    def write_message(self, topic: str, timestamp_ns: int, msg: Any) -> None:
        """Serialise the rclpy message ``msg`` and append it; adds the topic from the message type if new."""
        from rclpy.serialization import serialize_message

        if fully_qualified(topic) not in self._connections:
            self.add_topic(topic, _msgtype_of(msg))
        self.write(topic, timestamp_ns, serialize_message(msg))

    def flush(self) -> None:
        """Write the pending chunk (if any message is in it) and flush the file to the operating system."""
        if self._storage is None:
            return
        self._close_chunk()
        self._chunk_started = 0.0
        self._flush_file()

    def _split_due(self, timestamp_ns: int) -> bool:
        assert self._storage is not None
        start = self._lo if self._file_start is None else min(self._file_start, self._lo)
        if self.max_duration_ns is not None and timestamp_ns - start >= self.max_duration_ns:
            return True
        return self.max_size is not None and self._storage.bio.tell() >= self.max_size

    def _file_entry(self, name: str) -> dict[str, int | str]:
        start = self._file_start or 0
        return {"path": name, "start": start, "end": self._file_end, "count": self._file_count}

    def _split(self) -> None:
        """Close the open file (summary, footer) as NAME_<k>.mcap and go on in a new NAME.mcap."""
        writer, storage = self._writer, self._storage
        assert writer is not None and storage is not None
        self._close_chunk()
        storage.close(9, "")
        name = f"{self.path.name}_{len(self._files)}.mcap"
        os.replace(self.mcap_path, self.path / name)
        self._files.append(self._file_entry(name))
        fresh = McapWriter(self.path, writer.compression_mode)
        fresh.compression, fresh.compressor = _compressor(self.compression)
        added: set[str] = set()
        for connection in writer.connections:
            if connection.msgtype not in added:
                fresh.add_msgtype(connection)
                added.add(connection.msgtype)
            fresh.add_connection(connection, self._qos_text[connection.topic])
        writer.storage = fresh
        self._storage = fresh
        self._refresh()
        self._chunk_started = 0.0
        self._file_start, self._file_end, self._file_count = None, 0, 0
        self._flush_file()

    def flush_if_due(self) -> None:
        """Flush when the pending chunk is older than ``chunk_interval`` (call from a timer when idle)."""
        if self._storage is not None and self._chunk_started:
            if time.monotonic() - self._chunk_started >= self.chunk_interval:
                self.flush()

    def close(self) -> None:
        """Write the pending chunk, the MCAP summary and ``metadata.yaml``; idempotent."""
        if self._writer is not None:
            self._close_chunk()  # rosbags' close() closes what is left (a chunk of schemas only)
        writer, self._writer = self._writer, None
        self._storage = None
        self._closed = True
        self._lanes.clear()
        if writer is None:
            return
        try:
            writer.close()
        except Exception as error:
            writer.abort()
            raise BagError(f"{self.path}: cannot close bag: {error}") from None
        if self.splitting:
            name = f"{self.path.name}_{len(self._files)}.mcap"
            os.replace(self.mcap_path, self.path / name)
            self._files.append(self._file_entry(name))
            _write_split_metadata(self.path / "metadata.yaml", self._files)

    def _flush_file(self) -> None:
        assert self._storage is not None
        self._storage.bio.flush()

    def _require_open(self) -> Writer:
        if self._writer is None:
            state = "closed" if self._closed else "not opened (use 'with BagWriter(path) as bag:')"
            raise BagError(f"{self.path}: writer {state}")
        return self._writer


_MESSAGE_RECORD = struct.Struct("<BQHIQQ")
"""An MCAP Message record's opcode (0x05), length, channel id, sequence, log time and publish time."""
_CHUNK_HEAD = struct.Struct("<BQQQQI")
"""An MCAP Chunk record's opcode (0x06), length, message start and end time, uncompressed size, CRC."""
_INDEX_HEAD = struct.Struct("<BQHI")
"""An MCAP MessageIndex record's opcode (0x07), length, channel id and length of its (time, offset) array."""
_U32, _U64 = struct.Struct("<I"), struct.Struct("<Q")


def _close_chunk(storage: McapWriter) -> None:
    """rosbags' ``McapWriter.close_chunk``, the same bytes with one ``struct.pack`` per record instead of
    two writes per message: the Chunk record of the pending chunk, its MessageIndex records, and its
    ChunkIndex kept for the summary; then a new pending chunk."""
    from collections import defaultdict
    from io import BytesIO

    from rosbags.rosbag2.storage_mcap import PendingChunk

    chunk = storage.chunk
    raw = chunk.bio.getvalue()
    compressed = storage.compressor(raw)
    compression = storage.compression.encode()
    start, end = chunk.message_start_time, chunk.message_end_time
    bio = storage.bio
    chunk_start = bio.tell()
    length = 8 + 8 + 8 + 4 + 4 + len(compression) + 8 + len(compressed)
    bio.write(
        _CHUNK_HEAD.pack(0x06, length, start, end, len(raw), 0)
        + _U32.pack(len(compression))
        + compression
        + _U64.pack(len(compressed))
    )
    bio.write(compressed)
    chunk_end = chunk_start + 9 + length
    offsets: list[tuple[int, int]] = []
    records: list[bytes] = []
    offset = chunk_end
    for channel, index in chunk.msgs.items():
        offsets.append((channel, offset))
        size = 16 * len(index)
        record = _INDEX_HEAD.pack(0x07, 6 + size, channel, size) + struct.pack(
            f"<{2 * len(index)}Q", *[value for entry in index for value in entry]
        )
        records.append(record)
        offset += len(record)
    bio.write(b"".join(records))
    summary = BytesIO()
    summary.write(
        struct.pack("<QQQQI", start, end, chunk_start, chunk_end - chunk_start, 10 * len(offsets))
        + b"".join(struct.pack("<HQ", channel, at) for channel, at in offsets)
        + _U64.pack(offset - chunk_end)
        + _U32.pack(len(compression))
        + compression
        + struct.pack("<QQ", len(compressed), len(raw))
    )
    storage.chunks.append(summary)  # rosbags writes it as a ChunkIndex record (its length: tell())
    storage.chunk = PendingChunk(2**63 - 1, 0, BytesIO(), defaultdict(list))


def _qos_text(qos: Sequence[Qos]) -> str:
    """The offered_qos_profiles text of an MCAP channel, as rosbags writes it (format version 9)."""
    try:
        return _qos_text_of(tuple(qos))
    except TypeError:  # an unhashable profile: not kept
        return _qos_text_of.__wrapped__(tuple(qos))


@functools.lru_cache(maxsize=64)
def _qos_text_of(qos: tuple[Qos, ...]) -> str:
    """:func:`_qos_text`, kept per profile tuple (a YAML dump costs milliseconds, per topic of a bag)."""
    from io import StringIO

    from rosbags.rosbag2.metadata import dump_qos_v9
    from ruamel.yaml import YAML

    stream = StringIO()
    yaml = YAML(typ="safe")
    yaml.default_flow_style = False
    yaml.dump(dump_qos_v9(list(qos)), stream)
    return stream.getvalue().strip()


def _write_split_metadata(metadata: Path, files: list[dict[str, int | str]]) -> None:
    """Rewrite the single-file metadata.yaml that rosbags wrote into one that lists every split file."""
    import yaml

    document = yaml.safe_load(metadata.read_text(encoding="utf-8"))
    info = document["rosbag2_bagfile_information"]
    info["relative_file_paths"] = [str(f["path"]) for f in files]
    info["files"] = [
        {
            "path": str(f["path"]),
            "starting_time": {"nanoseconds_since_epoch": int(f["start"])},
            "duration": {"nanoseconds": max(0, int(f["end"]) - int(f["start"]))},
            "message_count": int(f["count"]),
        }
        for f in files
    ]
    tmp = metadata.with_suffix(".yaml.tmp")
    tmp.write_text(yaml.safe_dump(document, sort_keys=False), encoding="utf-8")
    os.replace(tmp, metadata)


def _compressor(name: str) -> tuple[str, Any]:
    """(MCAP compression name, bytes -> bytes) for a chunk compression of :data:`COMPRESSIONS`."""
    if name == "zstd":
        try:
            from compression import zstd  # type: ignore[import-not-found]  # Python >= 3.14
        except ImportError:
            from backports import zstd  # type: ignore[no-redef]  # what rosbags uses before 3.14
        return "zstd", zstd.compress
    if name == "lz4":
        import lz4.frame

        return "lz4", lz4.frame.compress
    return "", bytes


def _msgtype_of(msg: Any) -> str:
    """'pkg/msg/Type' of an rclpy message instance."""
    cls = type(msg)
    module = cls.__module__.split(".")
    if len(module) < 2 or module[1] != "msg":
        raise BagError(f"{cls.__qualname__} is not a ROS message class")
    return f"{module[0]}/msg/{cls.__name__}"


# --------------------------------------------------------------------------------------------- reading


class BagReader:
    """Reads a rosbag2 MCAP bag folder, a bare ``.mcap`` file, or an interrupted recording.

    Opening validates the input and raises :class:`BagError` (missing path, not a bag) or
    :class:`BagCorruptError` (truncated or damaged file). A bag without ``metadata.yaml`` whose ``.mcap``
    has no summary (a recording killed with SIGKILL, or a power cut) is recovered: every message of every
    complete chunk is read, and a warning on logger ``gyrocompass_sim.bag`` says how many.
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        """Open ``path`` and read its summary."""
        self.path = Path(path)
        self._reader: AnyReader | None = None
        self._recovered: list[BagMessage] | None = None
        if not os.path.lexists(self.path):
            raise BagError(f"{self.path}: no such bag")
        source, has_metadata = self._locate()
        try:
            reader = AnyReader([source])
            reader.open()
        except Exception as error:  # rosbags: AnyReaderError, or KeyError/TypeError etc. on odd metadata
            detail = one_line(error)
            files = [source] if source.is_file() else _mcap_files(source)
            if has_metadata and all(_ends_with_magic(f) for f in files):
                # complete files, yet refused: not a truncation
                raise BagCorruptError(f"{self.path}: corrupt bag: {detail}") from None
            try:
                self._recovered = _recover_mcap(files, self.path)
            except BagCorruptError as recovery_error:
                if has_metadata and "no complete chunk" not in str(recovery_error):
                    raise BagCorruptError(f"{self.path}: corrupt bag: {detail}") from None
                raise
            self.info = self._recovered_info()
            why = (
                f"metadata.yaml is present but the bag does not open ({detail})"
                if has_metadata
                else "recording was not closed (no MCAP summary)"
            )
            LOG.warning(
                "%s: %s; recovered %d messages from complete chunks",
                self.path,
                why,
                self.info.message_count,
            )
            return
        self._reader = reader
        self.info = self._reader_info(reader)

    def _locate(self) -> tuple[Path, bool]:
        """(path for AnyReader, whether the folder has metadata.yaml); raises BagError if not a bag."""
        if self.path.is_file():
            if not _has_mcap_magic(self.path):
                raise BagCorruptError(f"{self.path}: not an MCAP file (no MCAP magic)")
            return self.path, False
        if not self.path.is_dir():
            raise BagError(f"{self.path}: not a bag folder or .mcap file")
        if (self.path / "metadata.yaml").is_file():
            return self.path, True
        files = _mcap_files(self.path)
        return (files[0] if len(files) == 1 else self.path), False

    def _reader_info(self, reader: AnyReader) -> BagInfo:
        counts: dict[str, int] = {}
        types: dict[str, str] = {}
        qos: dict[str, list[Qos]] = {}
        for connection in reader.connections:
            counts[connection.topic] = counts.get(connection.topic, 0) + connection.msgcount
            types.setdefault(connection.topic, connection.msgtype)
            qos.setdefault(connection.topic, []).extend(getattr(connection.ext, "offered_qos_profiles", []))
        count = reader.message_count
        return BagInfo(
            path=self.path,
            topics=tuple(TopicInfo(name, types[name], counts[name], tuple(qos[name])) for name in types),
            message_count=count,
            start_ns=reader.start_time if count else 0,
            end_ns=max(reader.end_time - 1, reader.start_time) if count else 0,
            recovered=False,
        )

    def _recovered_info(self) -> BagInfo:
        assert self._recovered is not None
        counts: dict[str, int] = {}
        types: dict[str, str] = {}
        for message in self._recovered:
            counts[message.topic] = counts.get(message.topic, 0) + 1
            types.setdefault(message.topic, message.msgtype)
        times = [m.timestamp_ns for m in self._recovered]
        return BagInfo(
            path=self.path,
            topics=tuple(TopicInfo(name, types[name], counts[name]) for name in types),
            message_count=len(self._recovered),
            start_ns=min(times, default=0),
            end_ns=max(times, default=0),
            recovered=True,
        )

    def messages(self, topics: Iterable[str] | None = None) -> Iterator[BagMessage]:
        """The messages of ``topics`` (all if None; 'fix' matches '/fix') in time order."""
        wanted = None if topics is None else {fully_qualified(self.info.topic(t).name) for t in topics}
        if self._recovered is not None:
            for message in self._recovered:
                if wanted is None or fully_qualified(message.topic) in wanted:
                    yield message
            return
        reader = self._reader
        if reader is None:
            raise BagError(f"{self.path}: reader closed")
        connections = [c for c in reader.connections if wanted is None or fully_qualified(c.topic) in wanted]
        if not connections:
            return
        try:
            files = _chunked_files(reader, connections)
            if files is not None:  # the same messages in the same order, read by _chunk_messages
                for storage, channels in files:
                    for chunk in storage.chunks:
                        if any(chunk.channel_count.get(channel, 0) for channel in channels):
                            yield from _chunk_messages(storage.bio, chunk, channels)
                return
            for connection, timestamp, data in reader.messages(connections=connections):
                yield BagMessage(connection.topic, connection.msgtype, timestamp, bytes(data))
        except Exception as error:  # any failure inside rosbags here means damaged data
            raise BagCorruptError(f"{self.path}: corrupt bag: {one_line(error)}") from None

    def close(self) -> None:
        """Release the file."""
        reader, self._reader = self._reader, None
        if reader is not None:
            reader.close()
        self._recovered = None

    def __enter__(self) -> BagReader:
        """The open reader."""
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc_val: BaseException | None,
        exc_tb: TracebackType | None,
    ) -> None:
        """Close."""
        self.close()


_RECORD_HEAD = struct.Struct("<BQ")
"""An MCAP record's opcode and length."""
_MESSAGE_HEAD = struct.Struct("<BQHIQ")
"""An MCAP Message record's opcode, length, channel id, sequence and log time."""


def _chunked_files(
    reader: AnyReader, connections: Sequence[Any]
) -> list[tuple[Any, dict[int, tuple[str, str]]]] | None:
    """The MCAP files of an open rosbags reader that :func:`_chunk_messages` reads as rosbags does, each with
    the (topic, msgtype) of its channels of ``connections`` by channel id; None when another layout needs
    rosbags' own reader (unindexed files, chunks overlapping in time, per-message compression, ...).

    rosbags 0.11.9 yields the files of a bag one after the other, and the messages of one file in the
    order of (log time, offset of their chunk), each chunk's messages sorted by log time (stably); with
    chunks in file order that do not overlap in time that is each chunk's messages, sorted, in turn.
    """
    from rosbags.rosbag2.reader import DirectoryReader
    from rosbags.rosbag2.storage_mcap import McapReader

    readers = getattr(reader, "readers", None)
    if not isinstance(readers, list) or len(readers) != 1:
        return None
    top = getattr(readers[0], "storage", None)
    if isinstance(top, McapReader):
        pairs = [(top, {c.id: (c.topic, c.msgtype) for c in connections})]
    elif isinstance(top, DirectoryReader):
        if top.metadata.compression_mode == "message":
            return None
        pairs = []
        for storage in top.storages:
            if not isinstance(storage, McapReader):
                return None
            channels: dict[int, tuple[str, str]] = {}
            for x in storage.connections:  # DirectoryReader.messages' match of the bag's connections
                match = next(
                    (
                        y
                        for y in connections
                        if y.topic == x.topic
                        and y.msgtype == x.msgtype
                        and y.ext == x.ext
                        and (not x.digest or not y.digest or y.digest == x.digest)
                    ),
                    None,
                )
                if match is not None:
                    channels[x.id] = (match.topic, match.msgtype)
            pairs.append((storage, channels))
    else:
        return None
    files = []
    for storage, channels in pairs:
        if not channels:
            continue
        chunks = storage.chunks
        if not chunks or storage.bio is None:
            return None
        for before, after in zip(chunks, chunks[1:], strict=False):
            if (
                after.chunk_start_offset <= before.chunk_start_offset
                or after.message_start_time < before.message_end_time
            ):
                return None
        files.append((storage, channels))
    return files


def _chunk_messages(stream: Any, chunk: Any, channels: dict[int, tuple[str, str]]) -> list[BagMessage]:
    """The messages of one MCAP chunk (a rosbags ChunkInfo) on ``channels``, sorted by log time (stably),
    as rosbags' ``msgsrc`` yields them (the same checks of the chunk: size, CRC, record bounds)."""
    from rosbags.rosbag2.storage_mcap import decompress

    stream.seek(chunk.chunk_start_offset + 9 + 24)
    (crc,) = struct.unpack("<I", stream.read(4))
    stream.seek(chunk.chunk_start_offset + 9 + 40 + len(chunk.compression))
    compressed = stream.read(chunk.compressed_size)
    if len(compressed) != chunk.compressed_size:
        raise BagCorruptError(f"truncated chunk at offset {chunk.chunk_start_offset}")
    raw = decompress(compressed, chunk.compression, chunk.uncompressed_size, crc)
    start, stop = chunk.message_start_time, chunk.message_end_time + 1
    end = len(raw)
    head, message_head = _RECORD_HEAD.unpack_from, _MESSAGE_HEAD.unpack_from
    new = tuple.__new__  # BagMessage(...) without its keyword-argument handling: 0.2 us less per message
    messages: list[BagMessage] = []
    append = messages.append
    ordered = True
    last = -1
    pos = 0
    while pos < end:
        if raw[pos] == _OP_MESSAGE:
            if pos + 31 > end:
                raise BagCorruptError(
                    f"truncated message record in chunk at offset {chunk.chunk_start_offset}"
                )
            _, length, channel, _, log_time = message_head(raw, pos)
            after = pos + 9 + length
            if length < 22 or after > end:
                raise BagCorruptError(f"bad message record in chunk at offset {chunk.chunk_start_offset}")
            names = channels.get(channel)
            if names is not None and start <= log_time < stop:
                append(new(BagMessage, (names[0], names[1], log_time, raw[pos + 31 : after])))
                if log_time < last:
                    ordered = False
                last = log_time
        else:
            if pos + 9 > end:
                raise BagCorruptError(f"truncated record in chunk at offset {chunk.chunk_start_offset}")
            after = pos + 9 + head(raw, pos)[1]
            if after > end:
                raise BagCorruptError(f"truncated record in chunk at offset {chunk.chunk_start_offset}")
        pos = after
    if not ordered:
        messages.sort(key=_time)
    return messages


def read_bag(path: str | os.PathLike[str], topics: Iterable[str] | None = None) -> Iterator[BagMessage]:
    """(topic, msgtype, timestamp_ns, cdr bytes) of the bag's messages in time order.

    The bag is opened and checked before this returns, so a missing or corrupt bag raises here
    (:class:`BagError`); a bad chunk met later raises :class:`BagCorruptError` from the iteration.
    An interrupted recording is recovered (see :class:`BagReader`).
    """
    reader = BagReader(path)
    if topics is not None:
        topics = list(topics)
        for name in topics:
            reader.info.topic(name)  # raises BagError on an unknown topic, now rather than later

    def generate() -> Iterator[BagMessage]:
        with reader:
            yield from reader.messages(topics)

    return generate()


def bag_info(path: str | os.PathLike[str]) -> BagInfo:
    """Topics, counts and time span of a bag (recovered if interrupted)."""
    with BagReader(path) as reader:
        return reader.info


def _has_mcap_magic(path: Path) -> bool:
    try:
        with path.open("rb") as stream:
            return stream.read(len(_MCAP_MAGIC)) == _MCAP_MAGIC
    except OSError:
        return False


def _ends_with_magic(path: Path) -> bool:
    """True if the file ends with the MCAP magic (written last: the file is complete)."""
    try:
        with path.open("rb") as stream:
            size = os.fstat(stream.fileno()).st_size
            if size < 2 * len(_MCAP_MAGIC):
                return False
            stream.seek(size - len(_MCAP_MAGIC))
            return stream.read() == _MCAP_MAGIC
    except OSError:
        return False


def _mcap_files(folder: Path) -> list[Path]:
    """The .mcap files of a folder without metadata.yaml, in recording order: the closed split files
    NAME_0, NAME_1, ... then the open NAME.mcap; raises BagError when there is none."""
    files = sorted(folder.glob("*.mcap"))
    if not files:
        raise BagError(f"{folder}: not a rosbag2 bag (no metadata.yaml and no .mcap file)")
    for path in files:
        if not _has_mcap_magic(path):
            raise BagCorruptError(f"{path}: not an MCAP file (no MCAP magic)")

    def order(path: Path) -> tuple[int, int, str]:
        stem, _, index = path.stem.rpartition("_")
        if stem == folder.name and index.isdigit():
            return (0, int(index), "")
        return (1 if path.stem == folder.name else 2, 0, path.name)

    return sorted(files, key=order)


class _Limited:
    """A read-only view of the first ``size`` bytes of a binary file (for mcap's StreamReader)."""

    def __init__(self, stream: Any, size: int) -> None:
        self._stream = stream
        self._left = size

    def read(self, size: int = -1) -> bytes:
        if size < 0 or size > self._left:
            size = self._left
        data = self._stream.read(size)
        self._left -= len(data)
        return data


def _complete_prefix(stream: Any, file_size: int) -> int:
    """Byte offset of the end of the last complete top-level MCAP record (after the magic)."""
    offset = len(_MCAP_MAGIC)
    while offset + 9 <= file_size:
        stream.seek(offset)
        head = stream.read(9)
        opcode, length = head[0], int.from_bytes(head[1:9], "little")
        end = offset + 9 + length
        if end > file_size:
            break
        offset = end
        if opcode == _OP_FOOTER:
            break
    return offset


@dataclass
class _Scan:
    """What the complete records of an MCAP file hold (schemas and channels by id, messages in time order)."""

    schemas: dict[int, Any]  # mcap.records.Schema
    channels: dict[int, Any]  # mcap.records.Channel
    messages: list[BagMessage]
    chunks: int
    compression: str  # of the first chunk ('' = none)
    complete_bytes: int  # length of the readable prefix
    file_bytes: int


def _scan_mcap(mcap: Path, bag: Path) -> _Scan:
    """Read every complete record of an MCAP file, with or without summary; messages in time order."""
    from mcap.exceptions import EndOfFile, McapError
    from mcap.records import Channel, Chunk, Message, Schema
    from mcap.stream_reader import StreamReader, breakup_chunk

    schemas: dict[int, Any] = {}
    channels: dict[int, Any] = {}
    per_chunk: list[list[BagMessage]] = []
    current: list[BagMessage] = []
    chunks, compression = 0, None
    size = 0
    try:
        with mcap.open("rb") as stream:
            size = os.fstat(stream.fileno()).st_size
            end = _complete_prefix(stream, size)
            stream.seek(0)
            reader = StreamReader(  # type: ignore[arg-type]
                _Limited(stream, end), record_size_limit=size, emit_chunks=True
            )
            try:
                for record in reader.records:
                    if isinstance(record, Chunk):
                        chunks += 1
                        compression = record.compression if compression is None else compression
                        if current:
                            per_chunk.append(current)
                            current = []
                        records: Iterable[Any] = breakup_chunk(record)
                    else:
                        records = (record,)
                    for item in records:
                        if isinstance(item, Schema):
                            schemas.setdefault(item.id, item)
                        elif isinstance(item, Channel):
                            channels.setdefault(item.id, item)
                        elif isinstance(item, Message) and item.channel_id in channels:
                            channel = channels[item.channel_id]
                            schema = schemas.get(channel.schema_id)
                            msgtype = schema.name if schema is not None else ""
                            current.append(
                                BagMessage(channel.topic, msgtype, item.log_time, bytes(item.data))
                            )
            except EndOfFile:
                pass
    except (McapError, OSError, ValueError, IndexError, KeyError) as error:
        raise BagCorruptError(f"{bag}: corrupt MCAP file {mcap.name}: {one_line(error)}") from None
    if current:
        per_chunk.append(current)
    messages = list(heapq.merge(*(sorted(c, key=_time) for c in per_chunk), key=_time))
    return _Scan(schemas, channels, messages, chunks, compression or "", end, size)


def _recover_mcap(files: Sequence[Path], bag: Path) -> list[BagMessage]:
    """Messages of every complete record of MCAP files (the last without summary), in time order."""
    scans = [_scan_mcap(mcap, bag) for mcap in files]
    if not any(scan.channels for scan in scans):
        names = ", ".join(f"{f.name} ({scan.file_bytes} bytes)" for f, scan in zip(files, scans, strict=True))
        raise BagCorruptError(
            f"{bag}: corrupt bag: truncated MCAP file {names} with no complete chunk (nothing to recover)"
        )
    return list(heapq.merge(*(scan.messages for scan in scans), key=_time))


def _time(message: BagMessage) -> int:
    return message.timestamp_ns


# --------------------------------------------------------------------------------------------- reindex


@dataclass(frozen=True)
class ReindexResult:
    """What ``reindex`` kept: messages per topic, complete chunks read, and bytes of the cut tail dropped."""

    output: Path
    counts: dict[str, int]
    chunks: int
    dropped_bytes: int
    compression: str

    @property
    def message_count(self) -> int:
        """Messages in the rewritten bag."""
        return sum(self.counts.values())


def is_healthy(path: str | os.PathLike[str]) -> bool:
    """True when the bag opens without recovery: a closed .mcap (summary, footer) and, for a folder,
    its ``metadata.yaml``."""
    path = Path(path)
    if path.is_dir() and not (path / "metadata.yaml").is_file():
        return False
    try:
        with BagReader(path) as reader:
            return not reader.info.recovered
    except BagError:
        return False


def _bag_mcaps(path: Path) -> list[Path]:
    """The .mcap files of a bag folder (those metadata.yaml names, else all, in recording order) or the
    file itself."""
    if path.is_file():
        if not _has_mcap_magic(path):
            raise BagCorruptError(f"{path}: not an MCAP file (no MCAP magic)")
        return [path]
    if not path.is_dir():
        raise BagError(f"{path}: no such bag")
    metadata = path / "metadata.yaml"
    if metadata.is_file():
        import yaml

        try:
            document = yaml.safe_load(metadata.read_text(encoding="utf-8")) or {}
            files = document["rosbag2_bagfile_information"]["relative_file_paths"]
        except (yaml.YAMLError, KeyError, TypeError):
            files = []
        if files and all((path / name).is_file() for name in files):
            return [path / name for name in files]
    return _mcap_files(path)


def reindex(
    path: str | os.PathLike[str],
    output: str | os.PathLike[str] | None = None,
    *,
    force: bool = False,
    compression: str | None = None,
) -> ReindexResult:
    """Rewrite an interrupted bag (no MCAP summary, no ``metadata.yaml``) into a closed one.

    Every message of every complete chunk is kept, with its channel, schema and recorded QoS; the cut
    chunk at the end (if any) is dropped. In place unless ``output`` (a new bag folder) is given; a bare
    ``.mcap`` file is rewritten as a closed ``.mcap``; a split bag reindexed in place keeps its files (the
    closed ones as they are, the open one closed as the next ``NAME_<k>.mcap``), into ``output`` it is
    merged into one file. A healthy bag is refused (:class:`BagError`) unless ``force``. ``compression`` of
    the new chunks: that of the recorded chunks unless given.
    """
    path = Path(path)
    if not os.path.lexists(path):
        raise BagError(f"{path}: no such bag")
    if output is not None and os.path.lexists(output):
        raise BagExistsError(f"{output} exists already; not overwriting a bag (choose another path)")
    if not force and is_healthy(path):
        raise BagError(
            f"{path}: a healthy bag (MCAP summary and metadata.yaml present), nothing to reindex "
            "(--force rewrites it anyway)"
        )
    files = _bag_mcaps(path)
    scans = [_scan_mcap(mcap, path) for mcap in files]
    if output is None and path.is_dir() and len(files) > 1:
        return _reindex_split(path, files, scans, compression)
    scan = _Scan(
        {k: v for x in scans for k, v in x.schemas.items()},
        {k: v for x in scans for k, v in x.channels.items()},
        list(heapq.merge(*(x.messages for x in scans), key=_time)),
        sum(x.chunks for x in scans),
        next((x.compression for x in scans if x.chunks), ""),
        sum(x.complete_bytes for x in scans),
        sum(x.file_bytes for x in scans),
    )
    if not scan.channels:
        names = ", ".join(f"{f.name} ({scan.file_bytes} bytes)" for f, scan in zip(files, scans, strict=True))
        raise BagCorruptError(f"{path}: MCAP file {names} has no complete chunk (nothing to recover)")
    chosen = compression or {"zstd": "zstd", "lz4": "lz4"}.get(scan.compression, "none")
    target = Path(output) if output is not None else path
    name = target.stem if target.suffix == ".mcap" else target.name
    workdir = Path(tempfile.mkdtemp(prefix=f".{name}.reindex-", dir=target.parent))
    try:
        new_bag = workdir / name
        with BagWriter(new_bag, compression=chosen, chunk_interval=3600.0) as writer:
            _write_topics(writer, scan)
            for message in scan.messages:
                if fully_qualified(message.topic) in writer.topics:
                    writer.write(message.topic, message.timestamp_ns, message.data)
            counts = writer.counts
        if output is None and path.is_file() or target.suffix == ".mcap":
            os.replace(new_bag / f"{name}.mcap", target)
        else:
            if output is None:
                backup = workdir / "interrupted"
                os.replace(path, backup)
            os.replace(new_bag, target)
    finally:
        shutil.rmtree(workdir, ignore_errors=True)
    return ReindexResult(target, counts, scan.chunks, scan.file_bytes - scan.complete_bytes, chosen)


def _mcap_closed(mcap: Path) -> bool:
    """True when an MCAP file has its summary and footer (a split file closed before a crash)."""
    from mcap.reader import make_reader

    try:
        with mcap.open("rb") as stream:
            return make_reader(stream).get_summary() is not None
    except Exception:  # the mcap reader raises its own errors (and struct/EOF ones) on an open file
        return False


def _write_topics(writer: BagWriter, scan: _Scan) -> None:
    """Add the channels of ``scan`` to ``writer`` (types from the Jazzy store, else the recorded schema)."""
    from rosbags.rosbag2.metadata import parse_qos

    store = ros_typestore()
    for channel in sorted(scan.channels.values(), key=lambda c: c.id):
        schema = scan.schemas.get(channel.schema_id)
        if schema is None:
            continue
        msgtype = normalize_msgtype(schema.name)
        known = msgtype in store.fielddefs
        writer.add_topic(
            channel.topic,
            msgtype,
            msgdef=None if known else schema.data.decode("utf-8", errors="replace"),
            rihs01=None if known else "",
            qos=parse_qos(channel.metadata.get("offered_qos_profiles", "")),
        )


def _reindex_split(
    path: Path, files: list[Path], scans: list[_Scan], compression: str | None
) -> ReindexResult:
    """Close the open file(s) of a split bag in place and write a metadata.yaml listing every file."""
    import yaml
    from rosbags.rosbag2.metadata import dump_qos_v9, parse_qos

    if not any(scan.channels for scan in scans):
        raise BagCorruptError(f"{path}: no complete chunk in {len(files)} MCAP files (nothing to recover)")
    used = {int(f.stem.rpartition("_")[2]) for f in files if f.stem.rpartition("_")[2].isdigit()}
    index = max(used, default=-1) + 1
    entries: list[tuple[str, _Scan]] = []
    chosen = "none"
    workdir = Path(tempfile.mkdtemp(prefix=f".{path.name}.reindex-", dir=path.parent))
    try:
        for mcap, scan in zip(files, scans, strict=True):
            if scan.compression:
                chosen = compression or scan.compression
            if _mcap_closed(mcap):
                entries.append((mcap.name, scan))
                continue
            if not scan.messages:  # an open file with no complete chunk: nothing in it to keep
                mcap.unlink()
                continue
            name = f"{path.name}_{index}.mcap"
            index += 1
            bag = workdir / path.name
            with BagWriter(bag, compression=compression or chosen, chunk_interval=3600.0) as writer:
                _write_topics(writer, scan)
                for message in scan.messages:
                    if fully_qualified(message.topic) in writer.topics:
                        writer.write(message.topic, message.timestamp_ns, message.data)
            os.replace(bag / f"{path.name}.mcap", path / name)
            shutil.rmtree(bag)
            if mcap.name != name:
                mcap.unlink()
            entries.append((name, scan))
    finally:
        shutil.rmtree(workdir, ignore_errors=True)
    store = ros_typestore()
    counts: dict[str, int] = {}
    topics: dict[str, dict[str, Any]] = {}
    for _, scan in entries:
        for channel in scan.channels.values():
            schema = scan.schemas.get(channel.schema_id)
            if schema is None or channel.topic in topics:
                continue
            msgtype = normalize_msgtype(schema.name)
            topics[channel.topic] = {
                "name": channel.topic,
                "type": msgtype,
                "serialization_format": channel.message_encoding or "cdr",
                "offered_qos_profiles": dump_qos_v9(
                    parse_qos(channel.metadata.get("offered_qos_profiles", ""))
                ),
                "type_description_hash": store.hash_rihs01(msgtype) if msgtype in store.fielddefs else "",
            }
        for message in scan.messages:
            counts[message.topic] = counts.get(message.topic, 0) + 1
    times = [m.timestamp_ns for _, scan in entries for m in scan.messages]
    start, end = (min(times), max(times)) if times else (0, 0)

    def span(scan: _Scan) -> dict[str, Any]:
        t = [m.timestamp_ns for m in scan.messages] or [0]
        return {
            "starting_time": {"nanoseconds_since_epoch": min(t)},
            "duration": {"nanoseconds": max(t) - min(t)},
            "message_count": len(scan.messages),
        }

    document = {
        "rosbag2_bagfile_information": {
            "version": 9,
            "storage_identifier": "mcap",
            "relative_file_paths": [name for name, _ in entries],
            "duration": {"nanoseconds": end - start},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": len(times),
            "topics_with_message_count": [
                {"topic_metadata": meta, "message_count": counts.get(n, 0)} for n, meta in topics.items()
            ],
            "compression_format": "",
            "compression_mode": "",
            "files": [{"path": name, **span(scan)} for name, scan in entries],
            "custom_data": None,
            "ros_distro": "rosbags",
        }
    }
    metadata = path / "metadata.yaml"
    tmp = metadata.with_suffix(".yaml.tmp")
    tmp.write_text(yaml.safe_dump(document, sort_keys=False), encoding="utf-8")
    os.replace(tmp, metadata)
    dropped = sum(scan.file_bytes - scan.complete_bytes for scan in scans)
    return ReindexResult(path, counts, sum(scan.chunks for scan in scans), dropped, chosen)
