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

Only this module touches rosbags, mcap and rclpy's serialisation; errors on bad input are
:class:`BagError` subclasses with a one-line message naming the path.
"""

from __future__ import annotations

import functools
import heapq
import importlib
import logging
import os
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

__all__ = [
    "DEFAULT_CHUNK_INTERVAL",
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
    "read_bag",
    "ros_typestore",
]

LOG = logging.getLogger("gyrocompass_sim.bag")

DEFAULT_CHUNK_SIZE = 256 * 1024
"""Uncompressed chunk size (bytes) at which a chunk is written to disk."""
DEFAULT_CHUNK_INTERVAL = 1.0
"""Age (s, wall clock) at which a non-empty chunk is written to disk: the most a SIGKILL can lose."""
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
        detail = _one_line(error).split(", at /")[0]  # drop the C source location rclpy appends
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
    ) -> None:
        """Prepare writing the bag folder ``path``; ``chunk_size`` in bytes, ``chunk_interval`` in s."""
        self.path = Path(path)
        if os.path.lexists(self.path):
            raise BagExistsError(f"{self.path} exists already; not overwriting a bag (choose another path)")
        if not 1024 <= chunk_size < _ROSBAGS_CHUNK_LIMIT:
            raise BagError(f"chunk_size {chunk_size} out of range [1024, {_ROSBAGS_CHUNK_LIMIT})")
        if not chunk_interval > 0:
            raise BagError(f"chunk_interval {chunk_interval} must be > 0 s")
        self.chunk_size = chunk_size
        self.chunk_interval = chunk_interval
        self._writer: Writer | None = None
        self._storage: McapWriter | None = None
        self._connections: dict[str, Any] = {}
        self._counts: dict[str, int] = {}
        self._chunk_started = 0.0  # monotonic time of the first message of the pending chunk
        self._chunks_seen = 0
        self._unflushed = 0
        self._closed = False

    @property
    def mcap_path(self) -> Path:
        """The MCAP file inside the bag folder."""
        return self.path / f"{self.path.name}.mcap"

    @property
    def message_count(self) -> int:
        """Messages written so far (all topics)."""
        return sum(self._counts.values())

    @property
    def unflushed(self) -> int:
        """Messages written to the pending chunk but not yet to disk (lost on a SIGKILL now)."""
        return self._unflushed

    @property
    def counts(self) -> dict[str, int]:
        """Messages written so far per topic."""
        return dict(self._counts)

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
        self._writer, self._storage = writer, storage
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

    def write(self, topic: str, timestamp_ns: int, data: bytes | memoryview) -> None:
        """Append one CDR-serialised message of an added topic at ``timestamp_ns`` (ns)."""
        writer = self._require_open()
        topic = fully_qualified(topic)
        connection = self._connections.get(topic)
        if connection is None:
            raise BagError(f"{self.path}: topic {topic!r} was not added (add_topic first)")
        if timestamp_ns < 0:
            raise BagError(f"{self.path}: negative timestamp {timestamp_ns} ns on {topic!r}")
        assert self._storage is not None
        if not self._chunk_started:
            self._chunk_started = time.monotonic()
        writer.write(connection, int(timestamp_ns), data)
        self._counts[topic] += 1
        self._unflushed += 1
        storage = self._storage
        if (
            storage.chunk.bio.tell() >= self.chunk_size
            or time.monotonic() - self._chunk_started >= self.chunk_interval
        ):
            self.flush()
        elif len(storage.chunks) != self._chunks_seen:  # rosbags closed a chunk by itself (huge message)
            self._flush_file()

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
        if self._storage.chunk.msgs:
            self._storage.close_chunk()
        self._chunk_started = 0.0
        self._flush_file()

    def flush_if_due(self) -> None:
        """Flush when the pending chunk is older than ``chunk_interval`` (call from a timer when idle)."""
        if self._storage is not None and self._chunk_started:
            if time.monotonic() - self._chunk_started >= self.chunk_interval:
                self.flush()

    def close(self) -> None:
        """Write the pending chunk, the MCAP summary and ``metadata.yaml``; idempotent."""
        writer, self._writer = self._writer, None
        self._storage = None
        self._closed = True
        if writer is None:
            return
        try:
            writer.close()
        except Exception as error:
            writer.abort()
            raise BagError(f"{self.path}: cannot close bag: {error}") from None

    def _flush_file(self) -> None:
        assert self._storage is not None
        self._storage.bio.flush()
        self._chunks_seen = len(self._storage.chunks)
        if not self._storage.chunk.msgs:
            self._unflushed = 0

    def _require_open(self) -> Writer:
        if self._writer is None:
            state = "closed" if self._closed else "not opened (use 'with BagWriter(path) as bag:')"
            raise BagError(f"{self.path}: writer {state}")
        return self._writer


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
            detail = _one_line(error)
            mcap = source if source.is_file() else _single_mcap(source)
            if has_metadata and _ends_with_magic(mcap):  # complete file, yet refused: not a truncation
                raise BagCorruptError(f"{self.path}: corrupt bag: {detail}") from None
            try:
                self._recovered = _recover_mcap(mcap, self.path)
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
        return _single_mcap(self.path), False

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
            for connection, timestamp, data in reader.messages(connections=connections):
                yield BagMessage(connection.topic, connection.msgtype, timestamp, bytes(data))
        except Exception as error:  # any failure inside rosbags here means damaged data
            raise BagCorruptError(f"{self.path}: corrupt bag: {_one_line(error)}") from None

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


def _one_line(error: BaseException) -> str:
    text = " ".join(str(error).split())
    if isinstance(error, (KeyError, TypeError, AttributeError, IndexError)):
        text = f"{type(error).__name__}: {text}"  # bare 'version' says little
    return text or type(error).__name__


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


def _single_mcap(folder: Path) -> Path:
    """The one .mcap file of a folder without metadata.yaml; raises BagError otherwise."""
    files = sorted(folder.glob("*.mcap"))
    if not files:
        raise BagError(f"{folder}: not a rosbag2 bag (no metadata.yaml and no .mcap file)")
    if len(files) > 1:
        raise BagError(f"{folder}: no metadata.yaml and {len(files)} .mcap files; open one of them")
    if not _has_mcap_magic(files[0]):
        raise BagCorruptError(f"{files[0]}: not an MCAP file (no MCAP magic)")
    return files[0]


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


def _recover_mcap(mcap: Path, bag: Path) -> list[BagMessage]:
    """Messages of every complete record of an MCAP file without summary, in time order."""
    from mcap.exceptions import EndOfFile, McapError
    from mcap.records import Channel, Message, Schema
    from mcap.stream_reader import StreamReader

    schemas: dict[int, str] = {}
    channels: dict[int, tuple[str, str]] = {}
    per_chunk: list[list[BagMessage]] = []
    current: list[BagMessage] = []
    size = 0
    try:
        with mcap.open("rb") as stream:
            size = os.fstat(stream.fileno()).st_size
            end = _complete_prefix(stream, size)
            stream.seek(0)
            reader = StreamReader(_Limited(stream, end), record_size_limit=size)  # type: ignore[arg-type]
            try:
                for record in reader.records:
                    if isinstance(record, Schema):
                        schemas[record.id] = record.name
                    elif isinstance(record, Channel):
                        channels[record.id] = (record.topic, schemas.get(record.schema_id, ""))
                    elif isinstance(record, Message):
                        if record.channel_id in channels:
                            topic, msgtype = channels[record.channel_id]
                            current.append(BagMessage(topic, msgtype, record.log_time, bytes(record.data)))
                    else:
                        if current:
                            per_chunk.append(current)
                            current = []
            except EndOfFile:
                pass
    except (McapError, OSError, ValueError, IndexError) as error:
        raise BagCorruptError(f"{bag}: corrupt MCAP file {mcap.name}: {_one_line(error)}") from None
    if current:
        per_chunk.append(current)
    if not channels:
        raise BagCorruptError(
            f"{bag}: corrupt bag: truncated MCAP file {mcap.name} ({size} bytes) with no complete chunk "
            "(nothing to recover)"
        )
    return list(heapq.merge(*(sorted(c, key=_time) for c in per_chunk), key=_time))


def _time(message: BagMessage) -> int:
    return message.timestamp_ns
