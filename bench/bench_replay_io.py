"""Replay's I/O cost per 10 Hz tick, part by part, of this tree against a git reference tree.

The reference is the merge base with ``main`` unless ``--ref`` names another.

Writes a 1 h input bag (fix + vel at 10 Hz), replays it once with the current tree while recording what
replay's I/O handles (the messages read, the heading outputs and sensor statuses encoded, the messages
written), then times each I/O part alone on those recorded values, with this tree's code and with the
reference's (``git archive REF gyrocompass_sim``, imported as a separate package), in the same run:

- ``replay_io``: the whole ``replay`` with the sensor taken out (recorded tick results; inputs only
  decoded): every I/O part, replay's loop included;
- ``read``: ``read_bag`` of the two input topics (iteration only);
- ``decode``: ``cdr.decode_navsatfix`` / ``decode_twist_stamped`` of every input;
- ``heading_payloads``: the three heading outputs of every tick;
- ``diagnostics_bytes``: the diagnostics of every status (once a second);
- ``write``: ``BagWriter.write`` of every message replay writes (outputs and copied inputs), with close.

CPU time (``time.process_time``: the machine may be loaded), median of ``--repeats`` runs, in µs per tick
(36001 ticks for 1 h). ``--full`` also times the whole ``replay`` of both trees. Prints a JSON report.

    PYTHONPATH=$PWD .venv/bin/python bench/bench_replay_io.py [--hours 1] [--repeats 3] [--ref REF]
"""

from __future__ import annotations

import argparse
import importlib
import json
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import Any

import gyrocompass_sim.bag.replay as replay_module
import gyrocompass_sim.rosmsg.pipeline as pipeline_module
from gyrocompass_sim.bag import bagio
from gyrocompass_sim.bag.generate import write_inputs
from gyrocompass_sim.sensor.config import PipelineConfig

REPO = Path(__file__).resolve().parents[1]


def reference_package(ref: str, where: Path) -> str:
    """Extract ``gyrocompass_sim`` at git ``ref`` as the package ``gyrocompass_sim_ref`` under ``where``."""
    archive = subprocess.run(
        ["git", "-C", str(REPO), "archive", ref, "gyrocompass_sim"], check=True, capture_output=True
    ).stdout
    subprocess.run(["tar", "-x", "-C", str(where)], input=archive, check=True)
    (where / "gyrocompass_sim").rename(where / "gyrocompass_sim_ref")
    sys.path.insert(0, str(where))
    return "gyrocompass_sim_ref"


def record(bag: Path, output: Path) -> dict[str, Any]:
    """Replay ``bag`` with this tree, recording the heading outputs, statuses and writes."""
    outputs: list[Any] = []
    statuses: list[Any] = []
    writes: list[tuple[str, int, bytes]] = []
    heading_payloads, diagnostics_bytes = pipeline_module.heading_payloads, replay_module.diagnostics_bytes
    write = bagio.BagWriter.write
    tick_payloads = pipeline_module.CompassPipeline.tick_payloads
    ticks: list[tuple[Any, Any]] = []  # per tick: (heading_payloads arguments or None, status or None)

    def tick_spy(self: Any, now_ns: int) -> tuple[list[tuple[str, bytes]], Any]:
        before = len(outputs)
        payloads, status = tick_payloads(self, now_ns)
        ticks.append((outputs[-1] if len(outputs) > before else None, status))
        return payloads, status

    def payloads_spy(out: Any, frame_id: str, publish_true: bool) -> list[tuple[str, bytes]]:
        outputs.append((out, frame_id, publish_true))
        return heading_payloads(out, frame_id, publish_true)

    def diagnostics_spy(status: Any, extra: Any = None) -> bytes:
        statuses.append(status)
        return diagnostics_bytes(status, extra)

    def write_spy(self: Any, topic: str, timestamp_ns: int, data: bytes | memoryview) -> None:
        writes.append((topic, timestamp_ns, bytes(data)))
        write(self, topic, timestamp_ns, data)

    pipeline_module.heading_payloads = payloads_spy  # type: ignore[assignment]
    replay_module.diagnostics_bytes = diagnostics_spy  # type: ignore[assignment]
    bagio.BagWriter.write = write_spy  # type: ignore[method-assign]
    pipeline_module.CompassPipeline.tick_payloads = tick_spy  # type: ignore[method-assign]
    try:
        stats = replay_module.replay(bag, output, PipelineConfig())
    finally:
        pipeline_module.heading_payloads = heading_payloads  # type: ignore[assignment]
        replay_module.diagnostics_bytes = diagnostics_bytes  # type: ignore[assignment]
        bagio.BagWriter.write = write  # type: ignore[method-assign]
        pipeline_module.CompassPipeline.tick_payloads = tick_payloads  # type: ignore[method-assign]
    topics = list(dict.fromkeys(topic for topic, _, _ in writes))
    return {
        "ticks": stats.ticks,
        "outputs": outputs,
        "statuses": statuses,
        "writes": writes,
        "topics": topics,
        "per_tick": ticks,
    }


def parts(package: str, bag: Path, data: dict[str, Any], out_dir: Path) -> dict[str, Callable[[], None]]:
    """The timed I/O parts, each a function of no argument, with the code of ``package``."""
    bag_io: ModuleType = importlib.import_module(f"{package}.bag.bagio")
    cdr: ModuleType = importlib.import_module(f"{package}.rosmsg.cdr")
    contract: ModuleType = importlib.import_module(f"{package}.rosmsg.contract")
    types = importlib.import_module(f"{package}.rosmsg.contract").MESSAGE_TYPES
    inputs = list(bagio.read_bag(bag, topics=["fix", "vel"]))
    counter = iter(range(10**6))

    def read() -> None:
        for _ in bag_io.read_bag(bag, topics=["fix", "vel"]):
            pass

    def decode() -> None:
        fix, vel = cdr.decode_navsatfix, cdr.decode_twist_stamped
        for message in inputs:
            (fix if message.topic == "/fix" else vel)(message.data)

    def heading() -> None:
        payloads = contract.heading_payloads
        for out, frame_id, publish_true in data["outputs"]:
            payloads(out, frame_id, publish_true)

    def diagnostics() -> None:
        encode = contract.diagnostics_bytes
        for status in data["statuses"]:
            encode(status)

    def write() -> None:
        with bag_io.BagWriter(out_dir / f"{package}-{next(counter)}") as writer:
            for topic in data["topics"]:
                short = topic.lstrip("/")
                writer.add_topic(topic, types[short] if short in types else types[topic])
            put = writer.write
            for topic, stamp, payload in data["writes"]:
                put(topic, stamp, payload)

    replay = importlib.import_module(f"{package}.bag.replay")
    config = importlib.import_module(f"{package}.sensor.config").PipelineConfig

    class Pipeline:
        """Replay's view of the pipeline with the sensor taken out: the recorded tick results, encoded
        by ``package``'s contract, and the inputs only decoded."""

        def __init__(self, _config: Any) -> None:
            self.per_tick = iter(data["per_tick"])
            self.rejected: dict[str, int] = {}

        def tick_payloads(self, now_ns: int) -> tuple[list[tuple[str, bytes]], Any]:
            out, status = next(self.per_tick)
            return ([] if out is None else contract.heading_payloads(*out)), status

        def on_fix_bytes(self, data: bytes, receive_ns: int) -> None:
            cdr.decode_navsatfix(data)

        def on_vel_bytes(self, data: bytes, receive_ns: int) -> None:
            cdr.decode_twist_stamped(data)

    def replay_io() -> None:
        real, replay.CompassPipeline = replay.CompassPipeline, Pipeline
        try:
            replay.replay(bag, out_dir / f"{package}-replay-{next(counter)}", config())
        finally:
            replay.CompassPipeline = real

    return {
        "replay_io": replay_io,
        "read": read,
        "decode": decode,
        "heading_payloads": heading,
        "diagnostics_bytes": diagnostics,
        "write": write,
    }


def cpu_median(function: Callable[[], None], repeats: int) -> float:
    """Median CPU (process) time of ``function`` over ``repeats`` runs [s]."""
    times = []
    for _ in range(repeats):
        start = time.process_time()
        function()
        times.append(time.process_time() - start)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--hours", type=float, default=1.0)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument(
        "--ref", default=None, help="git ref of the reference (default: merge base with main)"
    )
    parser.add_argument("--full", action="store_true", help="also time the whole replay of both trees")
    args = parser.parse_args()
    if args.ref is None:  # the tree this one started from (main may have moved on: another sensor)
        args.ref = subprocess.run(
            ["git", "-C", str(REPO), "merge-base", "HEAD", "main"], check=True, capture_output=True, text=True
        ).stdout.strip()
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        reference = reference_package(args.ref, tmp)
        bag = tmp / "inputs"
        write_inputs(bag, {"scenario": "course-change", "start_time_s": 600.0}, args.hours * 3600.0, 10.0)
        data = record(bag, tmp / "recorded")
        ticks = data["ticks"]
        report: dict[str, Any] = {"hours": args.hours, "ticks": ticks, "ref": args.ref, "us_per_tick": {}}
        totals = {"ref": 0.0, "new": 0.0}
        timed = {
            "ref": parts(reference, bag, data, tmp),
            "new": parts("gyrocompass_sim", bag, data, tmp),
        }
        for name in timed["new"]:
            row = {}
            for tree in ("ref", "new"):
                row[tree] = 1e6 * cpu_median(timed[tree][name], args.repeats) / ticks
                totals[tree] += row[tree] if name != "replay_io" else 0.0
            report["us_per_tick"][name] = {k: round(v, 2) for k, v in row.items()}
        report["us_per_tick"]["sum_of_parts"] = {k: round(v, 2) for k, v in totals.items()}
        if args.full:
            counter = iter(range(100))
            for tree, package in (("ref", reference), ("new", "gyrocompass_sim")):
                run = importlib.import_module(f"{package}.bag.replay").replay
                config = importlib.import_module(f"{package}.sensor.config").PipelineConfig

                def whole(run: Any = run, config: Any = config, tree: str = tree) -> None:
                    run(bag, tmp / f"full-{tree}-{next(counter)}", config())

                seconds = cpu_median(whole, args.repeats)
                report.setdefault("replay_us_per_tick", {})[tree] = round(1e6 * seconds / ticks, 2)
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
