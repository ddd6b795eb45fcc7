"""Offline replay: run the compass model over the ship motion recorded in a bag, as fast as possible.

The recorded inputs (NavSatFix + TwistStamped, or Odometry) are fed, in log-time order, into the same
:class:`~gyrocompass_sim.rosmsg.pipeline.CompassPipeline` the live node uses, and the pipeline is ticked
at ``rate_hz`` on the bag's clock: ticks fall on the grid k/rate_hz of bag time, and a message logged at
the same instant as a tick is taken before the tick. The output bag holds the input topics (raw CDR,
as recorded) and every topic the live node would have published, logged at the tick time. Same bag,
same configuration, same seed: the same output, bit for bit. Ticking runs from the first input message
to the last one (not to the end of other topics); a silence in the inputs longer than a minute (e.g.
messages logged at 0 before a sim clock started) is skipped as a jump of the clock instead of being
ticked through.

Bags of at least :data:`PARALLEL_MIN_INPUTS` input messages are replayed in two processes when two CPUs
are there (``processes``): the sensor in a second interpreter, reading, serialising and writing here. The
output is the same, byte for byte.

A live node receives each message some transport latency after it was logged, and its timer does not
fall on the same grid: its outputs differ from a replay by that timing only (see the tests for the
measured tolerance).
"""

from __future__ import annotations

import contextlib
import itertools
import os
import pickle
import queue
import struct
import subprocess
import sys
import threading
import traceback
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO

from ..rosmsg.contract import (
    MESSAGE_TYPES,
    OUTPUT_TOPICS,
    TOPIC_DIAGNOSTICS,
    TOPIC_FIX,
    TOPIC_ODOM,
    TOPIC_VEL,
    diagnostics_bytes,
    heading_payloads,
)
from ..rosmsg.pipeline import CompassPipeline
from ..sensor.compass import HeadingOutput, SensorStatus
from ..sensor.config import PipelineConfig
from ..sensor.samples import INPUT_FIX, INPUT_ODOM, INPUT_VEL, NS
from ..sensor.ticker import GridTicker
from .bagio import BagError, BagMessage, BagReader, BagWriter, fully_qualified

GAP_S = 60.0
"""Silences in the inputs longer than max(GAP_S, 10·input_timeout_s) are skipped (a clock jump)."""
PARALLEL_MIN_INPUTS = 100_000
"""With ``processes=None``, bags with at least this many input messages (~1.4 h of 10 Hz fix and
velocity) are replayed in two processes when two CPUs are there (below it the second interpreter's
start costs more than it saves)."""
BATCH_INPUTS = 4096
"""Input messages per batch sent to the sensor process."""


@dataclass(frozen=True)
class ReplayStats:
    """What a replay did: input messages read, ticks run, output messages written, span of the inputs
    [s], inputs rejected by the pipeline, silences longer than the gap limit skipped."""

    inputs: int
    ticks: int
    outputs: int
    duration_s: float
    rejected: int
    skipped_gaps: int = 0


def replay(
    bag: str | Path,
    output: str | Path,
    config: PipelineConfig,
    *,
    fix_topic: str = TOPIC_FIX,
    vel_topic: str = TOPIC_VEL,
    odom_topic: str = TOPIC_ODOM,
    copy_inputs: bool = True,
    diagnostics_period_s: float = 0.0,
    progress: Callable[[float], None] | None = None,
    processes: int | None = None,
) -> ReplayStats:
    """Replay ``bag`` through the compass pipeline configured by ``config`` into the new bag ``output``.

    ``config.velocity_source`` selects TwistStamped (``vel``) or Odometry (``odom``) input.
    ``diagnostics_period_s`` > 0 keeps one ``diagnostics`` message per period (smaller bags).
    ``processes``: 1 runs everything here; 2 runs the sensor in a second process while this one reads,
    serialises and writes (the same output, byte for byte); None (default) takes 2 for bags of at least
    :data:`PARALLEL_MIN_INPUTS` input messages when two CPUs are there. Raises :class:`BagError` if the
    bag lacks the input topics or they have other types.
    """
    if processes not in (None, 1, 2):
        raise ValueError(f"processes = {processes!r} is not one of None, 1, 2")
    with BagReader(bag) as reader:  # one open for the summary and the messages
        info = reader.info
        source_topic = vel_topic if config.velocity_source == INPUT_VEL else odom_topic
        if fully_qualified(fix_topic) == fully_qualified(source_topic):
            raise BagError(f"{bag}: the fix and the velocity input are both {fully_qualified(fix_topic)}")
        wanted = {
            fully_qualified(fix_topic): INPUT_FIX,
            fully_qualified(source_topic): config.velocity_source,
        }
        for topic, kind in wanted.items():
            topic_info = info.topic(topic)
            if topic_info.msgtype != MESSAGE_TYPES[kind]:
                raise BagError(
                    f"{bag}: topic {topic} has type {topic_info.msgtype}, expected {MESSAGE_TYPES[kind]}"
                )
        if processes is None:
            count = sum(info.topic(topic).message_count for topic in wanted)
            processes = 2 if count >= PARALLEL_MIN_INPUTS and _cpus() >= 2 else 1
        messages = reader.messages(list(wanted))
        first = next(messages, None)
        if first is None:
            raise BagError(f"{bag}: no messages on {', '.join(wanted)}")
        loop_args = (config, wanted, first.timestamp_ns, copy_inputs, diagnostics_period_s)
        span = max(1, info.end_ns - first.timestamp_ns)
        with BagWriter(output) as writer:
            for topic, kind in wanted.items():
                writer.add_topic(topic, MESSAGE_TYPES[kind])
            for name in OUTPUT_TOPICS:
                writer.add_topic(name, MESSAGE_TYPES[name])
            stream = itertools.chain([first], messages)
            if processes == 1:
                stats = _replay_here(stream, writer, loop_args, span, progress)
            else:
                stats = _replay_in_two(stream, writer, loop_args, span, progress)
    if progress is not None:
        progress(1.0)
    return stats


def _cpus() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


class _Loop:
    """The replay proper: the pipeline fed the inputs in log-time order (:meth:`take`, then
    :meth:`finish`) and ticked on the bag's grid before each. A tick's outputs go to
    ``emit_tick(tick_ns, heading, status)`` (``status`` only when its diagnostics are to be written), the
    input copies to ``emit_input(topic, stamp, data)``, in the order they are to be written."""

    def __init__(
        self,
        config: PipelineConfig,
        wanted: dict[str, str],
        start_ns: int,
        copy_inputs: bool,
        diagnostics_period_s: float,
        emit_tick: Callable[[int, HeadingOutput | None, SensorStatus | None], None],
        emit_input: Callable[[str, int, bytes], None],
    ) -> None:
        self.pipeline = pipeline = CompassPipeline(config)
        self.period_ns = int(round(NS / config.rate_hz))
        self.ticker = GridTicker(self.period_ns)
        self.ticker.start_at(start_ns)  # the first grid point at or after the first input
        self.gap_ns = int(max(GAP_S, 10 * config.input_timeout_s) * NS)
        self.start_ns = self.last_input_ns = start_ns
        self.inputs = self.ticks = self.outputs = self.skipped = 0
        self.diagnostics_period_ns = int(round(diagnostics_period_s * NS))
        self.last_diagnostics: int | None = None
        self.copy_inputs = copy_inputs
        self.emit_tick, self.emit_input = emit_tick, emit_input
        self.heading_messages = 3 if config.publish_true_heading else 2
        takes = {
            INPUT_FIX: pipeline.on_fix_bytes,
            INPUT_VEL: pipeline.on_vel_bytes,
            INPUT_ODOM: pipeline.on_odom_bytes,
        }
        # the input callbacks by topic as the bag spells it (the serialised message straight into the sensor)
        self.callbacks: dict[str, Callable[[bytes, int], object]] = {
            topic: takes[kind] for topic, kind in wanted.items()
        }
        self.wanted = wanted
        self._takes = takes

    def run_ticks(self, until_ns: int, inclusive: bool) -> None:
        """Tick every grid point before ``until_ns`` (and at it when ``inclusive``) not ticked yet."""
        ticker, period_ns = self.ticker, self.period_ns
        next_ns = ticker.next_ns
        assert next_ns is not None
        if not inclusive and next_ns < until_ns <= next_ns + period_ns and ticker.max_ticks is None:
            # the common case, one grid point due: what ticker.due() returns and records, inline
            due: Sequence[int] = (next_ns,)
            ticker.next_ns = next_ns + period_ns
            ticker.most = max(ticker.most, 1)
        else:
            due = ticker.due(until_ns, inclusive)[0]
        tick, emit = self.pipeline.sensor.tick, self.emit_tick
        for tick_ns in due:
            self.ticks += 1
            heading, status = tick(tick_ns)
            if heading is not None:
                self.outputs += self.heading_messages
            if status is not None and (
                not self.diagnostics_period_ns
                or self.last_diagnostics is None
                or tick_ns - self.last_diagnostics >= self.diagnostics_period_ns
            ):
                self.last_diagnostics = tick_ns
                self.outputs += 1
            else:
                status = None
            if heading is not None or status is not None:
                emit(tick_ns, heading, status)

    def take(self, topic: str, stamp: int, data: bytes) -> None:
        """One input message logged at ``stamp`` [ns]: the grid points before it, then the message."""
        ticker = self.ticker
        next_ns = ticker.next_ns
        assert next_ns is not None
        if stamp - next_ns > self.gap_ns:  # a long silence: skip it, as a clock jump
            self.run_ticks(next_ns + self.gap_ns, inclusive=False)
            ticker.next_ns = next_ns = stamp // self.period_ns * self.period_ns
            self.skipped += 1
        if stamp > next_ns or stamp <= next_ns - self.period_ns:  # else no grid point is due (due() says [])
            self.run_ticks(stamp, inclusive=False)
        take = self.callbacks.get(topic)
        if take is None:  # the same topic spelt otherwise
            take = self.callbacks[topic] = self._takes[self.wanted[fully_qualified(topic)]]
        take(data, stamp)
        if self.copy_inputs:
            self.emit_input(topic, stamp, data)
        self.inputs += 1
        self.last_input_ns = stamp

    def finish(self) -> ReplayStats:
        """Tick to the last input, not to the end of the bag: other topics (a reference heading, the outputs
        of a recording) may run on after the inputs, and the compass would only flag them stale."""
        self.run_ticks(self.last_input_ns, inclusive=True)
        rejected = sum(self.pipeline.rejected.values())
        duration_s = (self.last_input_ns - self.start_ns) / NS
        return ReplayStats(self.inputs, self.ticks, self.outputs, duration_s, rejected, self.skipped)


def _tick_writer(writer: BagWriter, config: PipelineConfig) -> Callable[[int, Any, Any], None]:
    """What writes a tick's outputs: the headings serialised, then the diagnostics."""
    write, frame_id, publish_true = writer.write, config.frame_id, config.publish_true_heading

    def write_tick(tick_ns: int, heading: HeadingOutput | None, status: SensorStatus | None) -> None:
        if heading is not None:
            for topic, data in heading_payloads(heading, frame_id, publish_true):
                write(topic, tick_ns, data)
        if status is not None:
            write(TOPIC_DIAGNOSTICS, tick_ns, diagnostics_bytes(status))

    return write_tick


def _replay_here(
    messages: Iterator[BagMessage],
    writer: BagWriter,
    loop_args: tuple[Any, ...],
    span: int,
    progress: Callable[[float], None] | None,
) -> ReplayStats:
    """The replay in this process."""
    loop = _Loop(*loop_args, emit_tick=_tick_writer(writer, loop_args[0]), emit_input=writer.write)
    take, start_ns = loop.take, loop.start_ns
    for k, (topic, _, stamp, data) in enumerate(messages, 1):
        take(topic, stamp, data)
        if progress is not None and k % 500 == 0:
            progress((stamp - start_ns) / span)
    return loop.finish()


def _replay_in_two(
    messages: Iterator[BagMessage],
    writer: BagWriter,
    loop_args: tuple[Any, ...],
    span: int,
    progress: Callable[[float], None] | None,
) -> ReplayStats:
    """The replay with the sensor in a second process (:mod:`._replay_worker`, on its stdin and stdout):
    this one reads the inputs in batches and sends them; the sensor process feeds and ticks the pipeline
    and sends back, batch by batch, each tick's outputs (``HeadingOutput`` and ``SensorStatus`` as plain
    tuples) and a marker for each input copy, in order; this one serialises and writes them, the copies
    from its own batch, while the next batch is being ticked. The same messages in the same order as
    :func:`_replay_here`. A thread sends, so that a batch going one way never waits on one coming the
    other way; the sensor process is a fresh interpreter (``python -m``, given this one's ``sys.path``),
    so nothing of this process (its threads, its ``__main__``) is inherited."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in sys.path if p)}
    worker = subprocess.Popen(
        [sys.executable, "-m", "gyrocompass_sim.bag._replay_worker"],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        env=env,
    )
    assert worker.stdin is not None and worker.stdout is not None
    requests: queue.Queue[tuple[str, Any] | None] = queue.Queue()

    def send() -> None:
        assert worker.stdin is not None
        try:
            while (request := requests.get()) is not None:
                write_frame(worker.stdin, request)
        except OSError:  # the sensor process ended: reply() says why
            pass
        finally:
            with contextlib.suppress(OSError):
                worker.stdin.close()

    sender = threading.Thread(target=send, name="replay-sender", daemon=True)
    sender.start()

    def reply() -> Any:
        assert worker.stdout is not None
        try:
            kind, value = read_frame(worker.stdout)
        except EOFError:
            worker.wait(timeout=30)
            raise RuntimeError(
                f"replay: the sensor process ended unexpectedly (exit code {worker.returncode})"
            ) from None
        if kind == "error":
            raise RuntimeError(f"replay: the sensor process failed:\n{value}")
        return value

    write, write_tick = writer.write, _tick_writer(writer, loop_args[0])
    make_heading, make_status = HeadingOutput._make, SensorStatus._make
    in_flight: deque[list[tuple[str, int, bytes]]] = deque()

    def write_back() -> None:
        inputs = iter(in_flight.popleft())
        for record in reply():
            if record is None:  # the next input of the batch
                topic, stamp, data = next(inputs)
                write(topic, stamp, data)
            else:
                tick_ns, heading, status = record
                if status is not None:
                    *values, output = status
                    status = make_status((*values, None if output is None else make_heading(output)))
                write_tick(tick_ns, None if heading is None else make_heading(heading), status)

    start_ns = loop_args[2]
    try:
        requests.put(("start", loop_args))
        batch: list[tuple[str, int, bytes]] = []
        for topic, _, stamp, data in messages:
            batch.append((topic, stamp, bytes(data)))
            if len(batch) == BATCH_INPUTS:
                requests.put(("take", batch))
                in_flight.append(batch)
                batch = []
                if len(in_flight) > 1:  # keep one batch queued while the other is ticked
                    write_back()
                if progress is not None:
                    progress((stamp - start_ns) / span)
        requests.put(("take", batch))
        in_flight.append(batch)
        requests.put(("finish", None))
        in_flight.append([])  # the ticks after the last input
        while in_flight:
            write_back()
        stats: ReplayStats = reply()
        return stats
    finally:
        worker.stdout.close()  # a sensor process still writing (this one failed) gets a broken pipe
        requests.put(None)
        sender.join(timeout=30)
        try:
            worker.wait(timeout=30)
        except subprocess.TimeoutExpired:
            worker.kill()
            worker.wait()


_FRAME = struct.Struct("<Q")


def write_frame(stream: BinaryIO, value: Any) -> None:
    """One pickled value, length-prefixed, on the pipe between a replay and its sensor process."""
    data = pickle.dumps(value, protocol=pickle.HIGHEST_PROTOCOL)
    stream.write(_FRAME.pack(len(data)))
    stream.write(data)
    stream.flush()


def read_frame(stream: BinaryIO) -> Any:
    """The value of :func:`write_frame`; EOFError when the other end has closed."""
    header = stream.read(_FRAME.size)
    if len(header) < _FRAME.size:
        raise EOFError
    (size,) = _FRAME.unpack(header)
    data = stream.read(size)
    if len(data) < size:
        raise EOFError
    return pickle.loads(data)


def serve(requests: BinaryIO, replies: BinaryIO) -> None:
    """The sensor process of a two-process replay: ``("start", loop arguments)``, then ``("take", batch)``
    ... ``("finish", None)`` in; per batch the records (``(tick_ns, heading, status)`` as plain tuples, or
    None for an input copy), then the stats, out; ``("error", traceback)`` if it fails."""
    records: list[tuple[int, Any, Any] | None] = []

    def emit_tick(tick_ns: int, heading: HeadingOutput | None, status: SensorStatus | None) -> None:
        plain_status = None
        if status is not None:
            output = status.output
            plain_status = (*status[:-1], None if output is None else tuple(output))
        records.append((tick_ns, None if heading is None else tuple(heading), plain_status))

    def emit_input(topic: str, stamp: int, data: bytes) -> None:
        records.append(None)

    try:
        _, loop_args = read_frame(requests)
        loop = _Loop(*loop_args, emit_tick=emit_tick, emit_input=emit_input)
        while True:
            kind, batch = read_frame(requests)
            if kind == "finish":
                stats = loop.finish()
                write_frame(replies, ("records", records))
                write_frame(replies, ("stats", stats))
                return
            take = loop.take
            for topic, stamp, data in batch:
                take(topic, stamp, data)
            write_frame(replies, ("records", records))
            records = []
    except (EOFError, BrokenPipeError):
        return  # the replay ended on its side (it says why)
    except BaseException:
        with contextlib.suppress(OSError):
            write_frame(replies, ("error", traceback.format_exc()))
