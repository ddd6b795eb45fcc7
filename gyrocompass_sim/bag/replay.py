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

A live node receives each message some transport latency after it was logged, and its timer does not
fall on the same grid: its outputs differ from a replay by that timing only (see the tests for the
measured tolerance).
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from ..rosmsg.contract import (
    MESSAGE_TYPES,
    OUTPUT_TOPICS,
    TOPIC_DIAGNOSTICS,
    TOPIC_FIX,
    TOPIC_ODOM,
    TOPIC_VEL,
    diagnostics_bytes,
)
from ..rosmsg.pipeline import CompassPipeline
from ..sensor.config import PipelineConfig
from ..sensor.samples import INPUT_FIX, INPUT_VEL, NS
from ..sensor.ticker import GridTicker
from .bagio import BagError, BagReader, BagWriter, fully_qualified

GAP_S = 60.0
"""Silences in the inputs longer than max(GAP_S, 10·input_timeout_s) are skipped (a clock jump)."""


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
) -> ReplayStats:
    """Replay ``bag`` through the compass pipeline configured by ``config`` into the new bag ``output``.

    ``config.velocity_source`` selects TwistStamped (``vel``) or Odometry (``odom``) input.
    ``diagnostics_period_s`` > 0 keeps one ``diagnostics`` message per period (smaller bags). Raises
    :class:`BagError` if the bag lacks the input topics or they have other types.
    """
    with BagReader(bag) as reader:  # one open for the summary and the messages
        return _replay(
            reader,
            bag,
            output,
            config,
            fix_topic,
            vel_topic,
            odom_topic,
            copy_inputs,
            diagnostics_period_s,
            progress,
        )


def _replay(
    reader: BagReader,
    bag: str | Path,
    output: str | Path,
    config: PipelineConfig,
    fix_topic: str,
    vel_topic: str,
    odom_topic: str,
    copy_inputs: bool,
    diagnostics_period_s: float,
    progress: Callable[[float], None] | None,
) -> ReplayStats:
    """:func:`replay` of ``bag``, open in ``reader``."""
    info = reader.info
    source_topic = vel_topic if config.velocity_source == INPUT_VEL else odom_topic
    if fully_qualified(fix_topic) == fully_qualified(source_topic):
        raise BagError(f"{bag}: the fix and the velocity input are both {fully_qualified(fix_topic)}")
    wanted = {fully_qualified(fix_topic): INPUT_FIX, fully_qualified(source_topic): config.velocity_source}
    for topic, kind in wanted.items():
        topic_info = info.topic(topic)
        if topic_info.msgtype != MESSAGE_TYPES[kind]:
            raise BagError(
                f"{bag}: topic {topic} has type {topic_info.msgtype}, expected {MESSAGE_TYPES[kind]}"
            )
    pipeline = CompassPipeline(config)
    period_ns = int(round(NS / config.rate_hz))
    end_ns = info.end_ns
    messages = reader.messages(list(wanted))
    first = next(messages, None)
    if first is None:
        raise BagError(f"{bag}: no messages on {', '.join(wanted)}")
    start_ns = first.timestamp_ns
    ticker = GridTicker(period_ns)
    ticker.start_at(start_ns)  # the first grid point at or after the first input
    gap_ns = int(max(GAP_S, 10 * config.input_timeout_s) * NS)
    inputs = ticks = outputs = skipped = 0
    span = max(1, end_ns - start_ns)
    last_input_ns = start_ns
    diagnostics_period_ns = int(round(diagnostics_period_s * NS))
    last_diagnostics: int | None = None

    with BagWriter(output) as writer:
        for topic, kind in wanted.items():
            writer.add_topic(topic, MESSAGE_TYPES[kind])
        for name in OUTPUT_TOPICS:
            writer.add_topic(name, MESSAGE_TYPES[name])
        write = writer.write

        def run_ticks(until_ns: int, inclusive: bool) -> None:
            nonlocal ticks, outputs, last_diagnostics
            next_ns = ticker.next_ns
            assert next_ns is not None
            if not inclusive and next_ns < until_ns <= next_ns + period_ns and ticker.max_ticks is None:
                # the common case, one grid point due: what ticker.due() returns and records, inline
                due: Sequence[int] = (next_ns,)
                ticker.next_ns = next_ns + period_ns
                ticker.most = max(ticker.most, 1)
            else:
                due = ticker.due(until_ns, inclusive)[0]
            for tick_ns in due:
                ticks += 1
                payloads, status = pipeline.tick_payloads(tick_ns)
                for out_topic, data in payloads:
                    write(out_topic, tick_ns, data)
                outputs += len(payloads)
                if status is not None and (
                    not diagnostics_period_ns
                    or last_diagnostics is None
                    or tick_ns - last_diagnostics >= diagnostics_period_ns
                ):
                    last_diagnostics = tick_ns
                    write(TOPIC_DIAGNOSTICS, tick_ns, diagnostics_bytes(status))
                    outputs += 1

        # the input callbacks by topic as the bag spells it (the serialised message straight into the sensor)
        callbacks: dict[str, Callable[[bytes, int], object]] = {}
        for topic, _, stamp, data in itertools.chain([first], messages):
            next_ns = ticker.next_ns
            assert next_ns is not None
            if stamp - next_ns > gap_ns:  # a long silence: skip it, as a clock jump
                run_ticks(next_ns + gap_ns, inclusive=False)
                ticker.next_ns = next_ns = stamp // period_ns * period_ns
                skipped += 1
            if stamp > next_ns or stamp <= next_ns - period_ns:  # else no grid point is due (due() says [])
                run_ticks(stamp, inclusive=False)
            take = callbacks.get(topic)
            if take is None:
                kind = wanted[fully_qualified(topic)]
                if kind == INPUT_FIX:
                    take = pipeline.on_fix_bytes
                elif kind == INPUT_VEL:
                    take = pipeline.on_vel_bytes
                else:
                    take = pipeline.on_odom_bytes
                callbacks[topic] = take
            take(data, stamp)
            if copy_inputs:
                write(topic, stamp, data)
            inputs += 1
            last_input_ns = stamp
            if progress is not None and inputs % 500 == 0:
                progress((stamp - start_ns) / span)
        # Tick to the last input, not to the end of the bag: other topics (a reference heading, the outputs
        # of a recording) may run on after the inputs, and the compass would only flag them stale.
        run_ticks(last_input_ns, inclusive=True)
    if progress is not None:
        progress(1.0)
    rejected = sum(pipeline.rejected.values())
    return ReplayStats(inputs, ticks, outputs, (last_input_ns - start_ns) / NS, rejected, skipped)
