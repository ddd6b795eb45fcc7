"""Playback: publish a bag's messages into a live ROS 2 graph at their recorded pace, like ``ros2 bag play``.

Messages are published as the CDR bytes stored in the bag (rclpy's ``Publisher.publish`` takes ``bytes``),
after a check that each one decodes as its declared type, so a bag with wrong types stops with a clear
error instead of feeding garbage to subscribers. Message ``k`` is published at wall time
``start + (t_k - t_0) / rate``. With ``clock`` the player publishes ``/clock`` (rosgraph_msgs/Clock) with the
bag time being played, ``clock_hz`` times per wall second and just before each message, so that nodes with
``use_sim_time`` follow the bag. Publishers are reliable, depth 1000, volatile, or transient-local for a topic
whose recorded publishers all were (as ``ros2 bag play`` does for latched topics).
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import rclpy
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from ..rosmsg.contract import TOPIC_CLOCK
from ..signals import StopFlag
from .bagio import BagError, BagInfo, BagReader, deserialize, fully_qualified, message_class

PUBLISHER_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
LATCHED_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
CLOCK_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)


@dataclass
class PlayStats:
    """What a playback did: messages published per topic, /clock messages, wall time (s)."""

    counts: dict[str, int] = field(default_factory=dict)
    clock_messages: int = 0
    elapsed_s: float = 0.0
    bag_time_s: float = 0.0  # bag time played, s from the first message
    stopped_by: str = ""  # 'SIGINT', 'SIGTERM' or '' (played to the end)
    total: int = 0  # messages selected for playback

    @property
    def message_count(self) -> int:
        """Messages published on the bag's topics."""
        return sum(self.counts.values())


def play(
    path: str | os.PathLike[str],
    *,
    rate: float = 1.0,
    clock: bool = False,
    clock_hz: float = 40.0,
    topics: Sequence[str] | None = None,
    delay: float = 0.0,
    wait_for_subscribers: float = 0.0,
    progress: Callable[[PlayStats, BagInfo], None] | None = None,
) -> PlayStats:
    """Publish the messages of bag ``path`` (only ``topics`` if given) at ``rate`` times their recorded pace.

    ``clock``: publish /clock at ``clock_hz`` Hz (wall). ``delay``: wait this long (s) before the first
    message. ``wait_for_subscribers``: wait up to this long (s) until every topic (and /clock) has a
    subscriber.
    Stops early on SIGINT/SIGTERM. Must run in the main thread; initialises its own rclpy context.
    """
    if not rate > 0:
        raise BagError(f"rate {rate} must be > 0")
    if clock and not clock_hz > 0:
        raise BagError(f"clock rate {clock_hz} Hz must be > 0")
    if delay < 0 or wait_for_subscribers < 0:
        raise BagError("delay and wait-for-subscribers must be >= 0 s")
    reader = BagReader(path)
    with reader, StopFlag() as stop:
        info = reader.info
        selected = [info.topic(t) for t in topics] if topics else list(info.topics)
        classes = {fully_qualified(t.name): message_class(t.msgtype) for t in selected}
        stats = PlayStats(counts=dict.fromkeys(classes, 0), total=sum(t.message_count for t in selected))
        context = Context()
        rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
        try:
            node = Node("gyrocompass_bag_player", context=context)
            try:
                _Playback(node, reader, classes, stats, stop, rate, clock, clock_hz, progress).run(
                    delay, wait_for_subscribers
                )
            finally:
                node.destroy_node()
        finally:
            rclpy.shutdown(context=context)
    return stats


class _Playback:
    """The timing loop of :func:`play`."""

    def __init__(
        self,
        node: Node,
        reader: BagReader,
        classes: dict[str, Any],
        stats: PlayStats,
        stop: StopFlag,
        rate: float,
        clock: bool,
        clock_hz: float,
        progress: Callable[[PlayStats, BagInfo], None] | None,
    ) -> None:
        self.node, self.reader, self.stats, self.stop = node, reader, stats, stop
        self.rate, self.progress = rate, progress
        self.publishers = {
            name: node.create_publisher(
                cls, name, LATCHED_QOS if reader.info.topic(name).latched else PUBLISHER_QOS
            )
            for name, cls in classes.items()
        }
        self.clock_pub = None
        self.clock_period = 1.0 / clock_hz
        if clock:
            from rosgraph_msgs.msg import Clock

            self.clock_cls = Clock
            self.clock_pub = node.create_publisher(Clock, TOPIC_CLOCK, CLOCK_QOS)
        self.next_clock = 0.0
        self.next_report = 0.0
        self.last_clock = 0

    def publish_clock(self, bag_ns: int) -> None:
        """Publish /clock = ``bag_ns`` (ns), never less than the time published before."""
        if self.clock_pub is None:
            return
        self.last_clock = max(self.last_clock, int(bag_ns))
        msg = self.clock_cls()
        msg.clock.sec, msg.clock.nanosec = divmod(self.last_clock, 1_000_000_000)
        self.clock_pub.publish(msg)
        self.stats.clock_messages += 1

    def idle_until(self, wall: float, bag_ns_at: Callable[[float], int], cap_ns: int) -> None:
        """Sleep until monotonic time ``wall``, publishing /clock (at most ``cap_ns``) and progress."""
        while not self.stop.reason:
            now = time.monotonic()
            if self.clock_pub is not None and now >= self.next_clock:
                self.publish_clock(min(bag_ns_at(now), cap_ns))
                self.next_clock = now + self.clock_period
            if self.progress is not None and now >= self.next_report:
                self.progress(self.stats, self.reader.info)
                self.next_report = now + 0.5
            if now >= wall:
                return
            wake = [wall]
            if self.clock_pub is not None:
                wake.append(self.next_clock)
            if self.progress is not None:
                wake.append(self.next_report)
            time.sleep(max(0.0, min(min(wake) - now, 0.1)))

    def run(self, delay: float, wait_for_subscribers: float) -> None:
        info = self.reader.info
        start_ns = info.start_ns
        begin = time.monotonic()
        if wait_for_subscribers > 0:
            deadline = begin + wait_for_subscribers
            while not self.stop.reason and time.monotonic() < deadline:
                waited = [*self.publishers.values(), *([self.clock_pub] if self.clock_pub else [])]
                if all(p.get_subscription_count() > 0 for p in waited):
                    break
                self.idle_until(min(deadline, time.monotonic() + 0.02), lambda _: start_ns, start_ns)
        if delay > 0:
            self.idle_until(time.monotonic() + delay, lambda _: start_ns, start_ns)
        wall0 = time.monotonic()

        def bag_ns_at(now: float) -> int:
            return start_ns + int((now - wall0) * self.rate * 1e9)

        first: int | None = None
        for message in self.reader.messages(list(self.publishers)):
            if self.stop.reason:
                break
            if first is None:
                first = message.timestamp_ns
                start_ns = first
            deserialize(message)  # raises BagCorruptError on data that do not fit the type
            target = wall0 + (message.timestamp_ns - start_ns) * 1e-9 / self.rate
            self.idle_until(target, bag_ns_at, message.timestamp_ns)
            if self.stop.reason:
                break
            self.publish_clock(message.timestamp_ns)
            topic = fully_qualified(message.topic)
            self.publishers[topic].publish(message.data)
            self.stats.counts[topic] += 1
            self.stats.bag_time_s = (message.timestamp_ns - start_ns) * 1e-9
        self.stats.stopped_by = self.stop.reason
        for publisher in [*self.publishers.values(), self.clock_pub]:
            if publisher is not None and not self.stop.reason:
                publisher.wait_for_all_acked(Duration(seconds=2))
        self.stats.elapsed_s = time.monotonic() - wall0
        if self.progress is not None:
            self.progress(self.stats, info)


def terminal_progress(stats: PlayStats, info: BagInfo) -> None:
    """One self-overwriting status line on stderr."""
    text = (
        f"\rplaying: {stats.bag_time_s:.1f}/{info.duration_s:.1f} s of bag time, "
        f"{stats.message_count}/{stats.total} messages"
    )
    sys.stderr.write(text + "\x1b[K")
    sys.stderr.flush()
