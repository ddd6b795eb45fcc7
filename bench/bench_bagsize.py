"""Bag size per chunk compression, and recording throughput with each.

1. **Bytes per simulated hour at 10 Hz**: the compass node's topics (``fix``, ``vel`` at 10 Hz in;
   ``heading``, ``heading/deviation``, ``diagnostics`` at 10 Hz out) of the paper's circulation, written by
   :class:`~gyrocompass_sim.bag.BagWriter` with each compression, two ways: chunks of one second of bag time
   (a live recording at 1x: each chunk is closed by ``chunk_interval``) and full 256 KiB chunks (a recording
   at 100x sim speed, or offline tools). Scaled from ``--minutes`` of bag time to one hour.
2. **Recording throughput**: ``gyrocompass-sim record --compression X`` in its own process against a
   publisher of sensor_msgs/Imu (reliable, transient-local, depth 1000) in this one, as bench_record.py;
   the highest rate with zero median loss, and the messages per second received there.

Usage: .venv/bin/python bench/bench_bagsize.py [--minutes 10] [--rates 1000 3000 5000 8000] [--runs 2]
Writes bench/results_bagsize.json. Not a test: figures depend on the machine (report the core count).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROS_ENV = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "ROS_LOCALHOST_ONLY": "1", "ROS_DOMAIN_ID": "86"}
os.environ.update(ROS_ENV)

from gyrocompass_sim.bag import BagWriter, bag_info, read_bag  # noqa: E402
from gyrocompass_sim.bag.bagio import COMPRESSIONS  # noqa: E402
from gyrocompass_sim.bag.generate import generate  # noqa: E402

HERE = Path(__file__).resolve().parent
TOPIC = "/bench_imu"


def sizes(minutes: float, workdir: Path) -> dict[str, dict[str, float]]:
    """Bytes per simulated hour for each compression and chunking."""
    source = workdir / "source"
    ship = {"scenario": "circulation", "latitude_deg": 60.0, "speed_mps": 15.0}
    compass = {"rate_hz": 10.0, "design_latitude_deg": 60.0, "publish_true_heading": False}
    generate(source, ship, compass, minutes * 60.0, 10.0)
    messages = list(read_bag(source))
    info = bag_info(source)
    hours = info.duration_s / 3600.0
    result: dict[str, dict[str, float]] = {}
    for compression in COMPRESSIONS:
        row: dict[str, float] = {}
        for chunking in ("1 s chunks", "256 KiB chunks"):
            bag = workdir / f"{compression}_{chunking[:3].strip()}"
            started = time.perf_counter()
            with BagWriter(bag, compression=compression, chunk_interval=3600.0) as writer:
                for topic in info.topics:
                    writer.add_topic(topic.name, topic.msgtype)
                chunk_end = messages[0].timestamp_ns + 1_000_000_000
                for m in messages:
                    if chunking == "1 s chunks" and m.timestamp_ns >= chunk_end:
                        writer.flush()
                        chunk_end += 1_000_000_000
                    writer.write(m.topic, m.timestamp_ns, m.data)
            took = time.perf_counter() - started
            size = sum(p.stat().st_size for p in bag.iterdir())
            row[chunking] = size / hours
            row[f"{chunking} write msg/s"] = len(messages) / took
        result[compression] = row
    result["_messages_per_hour"] = {"all topics": len(messages) / hours}
    return result


def record_run(node, qos, compression: str, rate: float, seconds: float, workdir: Path, i: int):
    """(sent, received, seconds) of one recording at ``rate`` with ``compression``."""
    from rclpy.duration import Duration
    from sensor_msgs.msg import Imu

    publisher = node.create_publisher(Imu, TOPIC, qos)
    try:
        bag = workdir / f"rec_{compression}_{int(rate)}_{i}"
        cmd = [sys.executable, "-m", "gyrocompass_sim.cli", "record", str(bag), "--topics", TOPIC]
        proc = subprocess.Popen(
            [*cmd, "--compression", compression], stdout=subprocess.PIPE, stderr=subprocess.PIPE
        )
        deadline = time.monotonic() + 30
        while publisher.get_subscription_count() < 1:
            if time.monotonic() > deadline or proc.poll() is not None:
                proc.kill()
                raise RuntimeError(f"recorder did not appear: {proc.communicate()[1][-500:]!r}")
            time.sleep(0.01)
        n = int(rate * seconds)
        msg = Imu()
        msg.header.frame_id = "imu"
        start = time.monotonic()
        sent = 0
        while sent < n:
            due = min(n, int((time.monotonic() - start) * rate) + 1)
            while sent < due:
                msg.linear_acceleration.x = float(sent)
                publisher.publish(msg)
                sent += 1
            wait = start + sent / rate - time.monotonic()
            if wait > 0:
                time.sleep(min(wait, 0.001))
        took = time.monotonic() - start
        publisher.wait_for_all_acked(Duration(seconds=30))
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
        if proc.returncode != 0:
            raise RuntimeError(f"recorder exited {proc.returncode}: {err[-500:]!r}")
        return sent, bag_info(bag).message_count, took
    finally:
        node.destroy_publisher(publisher)


def throughput(rates: list[float], seconds: float, runs: int, workdir: Path) -> dict[str, dict[str, float]]:
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    qos = QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=1000,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )
    context = Context()
    rclpy.init(context=context)
    node = Node("bench_bagsize_publisher", context=context)
    out: dict[str, dict[str, float]] = {}
    try:
        for compression in COMPRESSIONS:
            best: dict[str, float] = {"rate_hz": 0.0, "received_per_s": 0.0}
            for rate in rates:
                results = [record_run(node, qos, compression, rate, seconds, workdir, i) for i in range(runs)]
                lost = statistics.median(s - r for s, r, _ in results)
                received = statistics.median(r / t for _, r, t in results)
                print(
                    f"  record --compression {compression:4s} {rate:6.0f} Hz: "
                    f"lost {lost:.0f}, {received:.0f} msg/s"
                )
                if lost == 0:
                    best = {"rate_hz": rate, "received_per_s": received}
            out[compression] = best
    finally:
        node.destroy_node()
        rclpy.shutdown(context=context)
    return out


def main() -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--minutes", type=float, default=10.0, help="bag time generated for the size figures")
    parser.add_argument("--rates", type=float, nargs="+", default=[1000, 3000, 5000, 8000])
    parser.add_argument("--seconds", type=float, default=2.0)
    parser.add_argument("--runs", type=int, default=2)
    parser.add_argument("--no-throughput", action="store_true", help="only the size figures (no DDS)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        table = sizes(args.minutes, Path(tmp))
        print(f"# {os.cpu_count()} cores; compass node topics at 10 Hz, MB per simulated hour")
        for compression in COMPRESSIONS:
            row = table[compression]
            print(
                f"  {compression:4s}: 1 s chunks {row['1 s chunks'] / 1e6:6.2f} MB/h, "
                f"256 KiB chunks {row['256 KiB chunks'] / 1e6:6.2f} MB/h, "
                f"writing {row['256 KiB chunks write msg/s']:.0f} msg/s"
            )
        result: dict[str, object] = {"cores": os.cpu_count(), "bytes_per_sim_hour_10hz": table}
        if not args.no_throughput:
            result["record_throughput"] = throughput(args.rates, args.seconds, args.runs, Path(tmp))
    (HERE / "results_bagsize.json").write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
