"""Live recorder: subscribes to topics of a ROS 2 graph and writes their CDR bytes into a bag.

Like ``ros2 bag record``: subscriptions are raw (the bytes received go straight into the bag, never
deserialised), topic types come from the graph (the recorder waits until a publisher appears) unless given
as ``NAME:pkg/msg/Type``, and the subscription QoS adapts to the publishers (reliable if every publisher is
reliable, transient-local if every publisher is). Timestamps are the receive time (system clock, ns), or the
node's clock when ``use_sim_time`` is set.

Shutdown: SIGINT and SIGTERM stop the recording, messages already received by the middleware are drained
into the bag, and the bag is closed (summary + ``metadata.yaml``). A chunk is written to disk at least
every ``chunk_interval`` seconds, so after a SIGKILL the bag loses at most that much (see bagio).
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

from ..signals import StopFlag
from .bagio import (
    DEFAULT_CHUNK_INTERVAL,
    DEFAULT_COMPRESSION,
    BagError,
    BagWriter,
    fully_qualified,
    message_class,
    normalize_msgtype,
)

EXCLUDED_WITH_ALL = frozenset({"/rosout", "/parameter_events"})
"""Topics not recorded by ``--all`` (the graph's own bookkeeping)."""
QUEUE_DEPTH = 1000
"""Subscription queue depth (messages) that absorbs bursts while a chunk is written."""


def parse_topic_spec(spec: str) -> tuple[str, str | None]:
    """'NAME' or 'NAME:pkg/msg/Type' -> (fully qualified name, type or None); raises BagError if malformed."""
    from rclpy.exceptions import InvalidTopicNameException
    from rclpy.validate_full_topic_name import validate_full_topic_name

    name, sep, msgtype = spec.partition(":")
    if not name or (sep and not msgtype):
        raise BagError(f"malformed topic {spec!r} (expected NAME or NAME:pkg/msg/Type)")
    full = fully_qualified(name.strip())
    try:
        validate_full_topic_name(full)
    except InvalidTopicNameException as error:
        reason = str(error).splitlines()[0].split(": ", 1)[-1].rstrip(":")
        raise BagError(f"invalid topic name {name!r} in {spec!r}: {reason}") from None
    return full, normalize_msgtype(msgtype) if msgtype else None


@dataclass
class RecordStats:
    """What a recording did: messages per topic and wall time (s) from start to stop."""

    counts: dict[str, int] = field(default_factory=dict)
    elapsed_s: float = 0.0
    stopped_by: str = ""  # 'SIGINT', 'SIGTERM', 'duration', 'count' or ''
    never_seen: list[str] = field(default_factory=list)
    """Topics asked for whose type never became known (no publisher appeared): not in the bag."""

    @property
    def silent(self) -> list[str]:
        """Topics asked for that got no message: never seen, or subscribed without a message."""
        return sorted({*self.never_seen, *(name for name, n in self.counts.items() if n == 0)})

    @property
    def message_count(self) -> int:
        """Messages recorded on all topics."""
        return sum(self.counts.values())


class BagRecorder(Node):
    """Node that records topics into an open :class:`BagWriter`.

    ``topics``: name -> type ('pkg/msg/Type') or None to take it from the graph. ``all_topics``: also
    record every other topic that appears (except :data:`EXCLUDED_WITH_ALL`).
    """

    def __init__(
        self,
        writer: BagWriter,
        topics: Mapping[str, str | None],
        *,
        all_topics: bool = False,
        use_sim_time: bool = False,
        context: Context | None = None,
        node_name: str = "gyrocompass_bag_recorder",
    ) -> None:
        """Create the node; subscriptions are made as topic types become known (``discover``)."""
        super().__init__(node_name, context=context)
        if use_sim_time:
            self.set_parameters([Parameter("use_sim_time", value=True)])
        self.writer = writer
        self.use_sim_time = use_sim_time
        self.all_topics = all_topics
        self.pending: dict[str, str | None] = {fully_qualified(k): v for k, v in topics.items()}
        self.subscribed: dict[str, str] = {}
        self.received = 0
        self._raw_subs: list[Any] = []
        self._before_clock: list[tuple[str, bytes]] = []
        self.discover()
        self._timer = self.create_timer(0.1, self._tick)

    def _tick(self) -> None:
        if self.pending or self.all_topics:
            self.discover()
        if self._before_clock:
            now = self.get_clock().now().nanoseconds
            if now:
                self.write_held(now)
        self.writer.flush_if_due()

    def write_held(self, timestamp_ns: int) -> None:
        """Write the messages received before the first /clock (sim time) at ``timestamp_ns``."""
        held, self._before_clock = self._before_clock, []
        for name, data in held:
            self.writer.write(name, timestamp_ns, data)

    def discover(self) -> None:
        """Subscribe to every wanted topic whose type is known (given, or offered by a publisher)."""
        graph: dict[str, list[str]] = {}
        if self.all_topics or any(t is None for t in self.pending.values()):
            graph = dict(self.get_topic_names_and_types())
        if self.all_topics:
            for name in graph:
                if name not in self.subscribed and name not in EXCLUDED_WITH_ALL:
                    self.pending.setdefault(name, None)
        for name, msgtype in list(self.pending.items()):
            if msgtype is None:
                types = graph.get(name, [])
                if not types or not self.get_publishers_info_by_topic(name):
                    continue
                if len(types) > 1:
                    self.get_logger().warning(f"topic {name} has several types {types}; recording {types[0]}")
                msgtype = types[0]
            self._subscribe(name, normalize_msgtype(msgtype))
            del self.pending[name]

    def _qos(self, name: str) -> QoSProfile:
        publishers = self.get_publishers_info_by_topic(name)
        reliable = bool(publishers) and all(
            p.qos_profile.reliability == ReliabilityPolicy.RELIABLE for p in publishers
        )
        latched = bool(publishers) and all(
            p.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in publishers
        )
        if not publishers:  # type given before any publisher: the ROS default
            reliable = True
        return QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=QUEUE_DEPTH,
            reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
            durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
        )

    def _subscribe(self, name: str, msgtype: str) -> None:
        cls = message_class(msgtype)
        offered = [to_rosbags_qos(p.qos_profile) for p in self.get_publishers_info_by_topic(name)]
        self.writer.add_topic(name, msgtype, qos=offered)
        write = self.writer.write
        clock = self.get_clock()

        if self.use_sim_time:

            def callback(data: bytes, info: dict[str, Any]) -> None:
                now = clock.now().nanoseconds
                if now == 0:  # no /clock yet: hold, and log at the first clock time (not at 0)
                    self._before_clock.append((name, data))
                else:
                    self.write_held(now)
                    write(name, now, data)
                self.received += 1

        else:

            def callback(data: bytes, info: dict[str, Any]) -> None:
                write(name, info.get("received_timestamp") or time.time_ns(), data)
                self.received += 1

        self._raw_subs.append(self.create_subscription(cls, name, callback, self._qos(name), raw=True))
        self.subscribed[name] = msgtype
        self.get_logger().debug(f"recording {name} ({msgtype})")


def to_rosbags_qos(profile: QoSProfile) -> Qos:
    """rclpy QoS profile -> rosbags Qos (as written to metadata.yaml's offered_qos_profiles)."""

    def split(duration: Any) -> QosTime:
        sec, nsec = divmod(int(duration.nanoseconds), 1_000_000_000)
        return QosTime(sec, nsec)

    return Qos(
        history=QosHistory(int(profile.history)),
        depth=int(profile.depth),
        reliability=QosReliability(int(profile.reliability)),
        durability=QosDurability(int(profile.durability)),
        deadline=split(profile.deadline),
        lifespan=split(profile.lifespan),
        liveliness=QosLiveliness(int(profile.liveliness)),
        liveliness_lease_duration=split(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions),
    )


def record(
    path: str | os.PathLike[str],
    topics: Sequence[str],
    *,
    all_topics: bool = False,
    duration: float | None = None,
    max_messages: int | None = None,
    use_sim_time: bool = False,
    chunk_interval: float = DEFAULT_CHUNK_INTERVAL,
    compression: str = DEFAULT_COMPRESSION,
    max_duration: float | None = None,
    max_size: int | None = None,
    progress: Callable[[RecordStats, Sequence[str]], None] | None = None,
) -> RecordStats:
    """Record ``topics`` ('NAME' or 'NAME:pkg/msg/Type') into the new bag ``path`` until a stop.

    Stops on SIGINT/SIGTERM, after ``duration`` s (wall clock, from the start), or after ``max_messages``.
    ``compression``: chunk compression (see :data:`~.bagio.COMPRESSIONS`); ``max_duration`` [s of message
    time] and ``max_size`` [bytes] split the bag into files as rosbag2 does (see :class:`BagWriter`).
    ``progress(stats, waiting_topics)`` is called about twice a second. Returns what was recorded.
    Must run in the main thread (it installs signal handlers); initialises its own rclpy context.
    """
    wanted: dict[str, str | None] = {}
    for spec in topics:
        name, msgtype = parse_topic_spec(spec)
        wanted[name] = msgtype
    if not wanted and not all_topics:
        raise BagError("nothing to record: give topics or all_topics")
    if duration is not None and not duration > 0:
        raise BagError(f"duration {duration} s must be > 0")
    for msgtype in wanted.values():
        if msgtype is not None:
            message_class(msgtype)  # fail before creating the bag

    stats = RecordStats()
    with (
        StopFlag() as stop,
        BagWriter(
            path,
            chunk_interval=chunk_interval,
            compression=compression,
            max_duration=max_duration,
            max_size=max_size,
        ) as writer,
    ):
        context = Context()
        rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
        try:
            node = BagRecorder(
                writer, wanted, all_topics=all_topics, use_sim_time=use_sim_time, context=context
            )
            executor = SingleThreadedExecutor(context=context)
            executor.add_node(node)
            start = time.monotonic()
            next_report = start
            while not stop.reason:
                executor.spin_once(timeout_sec=0.05)
                now = time.monotonic()
                if duration is not None and now - start >= duration:
                    stop.reason = "duration"
                elif max_messages is not None and node.received >= max_messages:
                    stop.reason = "count"
                if progress is not None and now >= next_report:
                    stats.counts, stats.elapsed_s = writer.counts, now - start
                    progress(stats, list(node.pending))
                    next_report = now + 0.5
            if stop.reason != "count":
                _drain(executor, node)
            node.write_held(node.get_clock().now().nanoseconds)  # at 0 if /clock never came
            stats.elapsed_s = time.monotonic() - start
            stats.stopped_by = stop.reason
            stats.never_seen = sorted(node.pending)
            executor.remove_node(node)
            node.destroy_node()
            executor.shutdown(timeout_sec=1.0)
        finally:
            rclpy.shutdown(context=context)
        stats.counts = writer.counts
    return stats


def _drain(
    executor: SingleThreadedExecutor, node: BagRecorder, quiet: float = 0.05, limit: float = 1.0
) -> None:
    """Take what the middleware holds already: spin until ``quiet`` s without a message (``limit`` s max)."""
    deadline = time.monotonic() + limit
    last_count, last_change = node.received, time.monotonic()
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.02)
        if node.received != last_count:
            last_count, last_change = node.received, time.monotonic()
        elif time.monotonic() - last_change >= quiet:
            break


def terminal_progress(stats: RecordStats, waiting: Sequence[str]) -> None:
    """One self-overwriting status line on stderr."""
    text = (
        f"\rrecording: {stats.message_count} messages on {len(stats.counts)} topics, {stats.elapsed_s:.0f} s"
    )
    if waiting:
        text += f"; waiting for {', '.join(waiting)}"
    sys.stderr.write(text[:160] + "\x1b[K")
    sys.stderr.flush()
