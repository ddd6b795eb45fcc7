"""Recording throughput without loss: ``gyrocompass-sim record`` against a bare rclpy subscriber.

A publisher in this process sends sensor_msgs/Imu (reliable, transient-local, depth 1000) at increasing
rates for a few seconds; the subscriber under test runs in its own process (as in real use) and is stopped
with SIGINT once every message is acknowledged. Loss = published - received. For each rate the median over
runs is reported; the result is the highest rate with zero median loss. The baseline, measured in the same
run with the same QoS, is a plain rclpy node that deserialises and counts messages.

Usage: .venv/bin/python bench/bench_record.py [--rates 100 300 ...] [--seconds 2] [--runs 3]
Not a test: figures depend on the machine (report them with its core count).
"""

from __future__ import annotations

import argparse
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROS_ENV = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "ROS_DOMAIN_ID": "79"}
os.environ.update(ROS_ENV)

import rclpy  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.duration import Duration  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from sensor_msgs.msg import Imu  # noqa: E402

from gyrocompass_sim.bag import bag_info  # noqa: E402

TOPIC = "/bench_imu"
QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)

BASELINE = """
import signal, sys, time
import rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import Imu
stop = []
signal.signal(signal.SIGINT, lambda *a: stop.append(1))
rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
node = Node("bench_baseline")
count = [0]
def cb(msg):
    count[0] += 1
qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                 durability=DurabilityPolicy.TRANSIENT_LOCAL)
node.create_subscription(Imu, sys.argv[1], cb, qos)
while not stop:
    rclpy.spin_once(node, timeout_sec=0.05)
last, quiet = count[0], time.monotonic()
while time.monotonic() - quiet < 0.05:
    rclpy.spin_once(node, timeout_sec=0.01)
    if count[0] != last:
        last, quiet = count[0], time.monotonic()
print(count[0], flush=True)
"""


def publish(node: Node, publisher, rate: float, seconds: float) -> tuple[int, float]:
    """Publish at ``rate`` Hz for ``seconds`` (absolute schedule, bursts of up to 1 ms); (count, s taken)."""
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
            time.sleep(min(wait, 0.001) if rate > 1000 else wait)
    return sent, time.monotonic() - start


def one_run(
    node: Node, kind: str, rate: float, seconds: float, workdir: Path, index: int
) -> tuple[int, int, float]:
    """(published, received, publishing time s) for one subscriber process of ``kind``."""
    publisher = node.create_publisher(Imu, TOPIC, QOS)
    try:
        if kind == "record":
            bag = workdir / f"rec_{int(rate)}_{index}"
            cmd = [sys.executable, "-m", "gyrocompass_sim.cli", "record", str(bag), "--topics", TOPIC]
        else:
            cmd = [sys.executable, "-c", BASELINE, TOPIC]
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        deadline = time.monotonic() + 30
        while publisher.get_subscription_count() < 1:
            if time.monotonic() > deadline or proc.poll() is not None:
                proc.kill()
                raise RuntimeError(f"{kind} subscriber did not appear: {proc.communicate()[1][-500:]}")
            time.sleep(0.01)
        sent, took = publish(node, publisher, rate, seconds)
        publisher.wait_for_all_acked(Duration(seconds=30))
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
        if proc.returncode != 0:
            raise RuntimeError(f"{kind} exited {proc.returncode}: {err[-500:]}")
        received = bag_info(bag).message_count if kind == "record" else int(out.split()[-1])
        return sent, received, took
    finally:
        node.destroy_publisher(publisher)


def main() -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--rates", type=float, nargs="+", default=[100, 1000, 3000, 5000, 8000, 10000])
    parser.add_argument("--seconds", type=float, default=2.0, help="publishing time per run, s")
    parser.add_argument("--runs", type=int, default=3)
    args = parser.parse_args()

    context = Context()
    rclpy.init(context=context)
    node = Node("bench_record_publisher", context=context)
    results: dict[str, dict[float, tuple[int, float, float]]] = {"baseline": {}, "record": {}}
    print(f"# {os.cpu_count()} cores, Imu messages, {args.seconds:g} s per run, median of {args.runs} runs")
    print(f"{'subscriber':>10} {'rate Hz':>9} {'achieved Hz':>12} {'lost (median)':>14} {'received/s':>11}")
    with tempfile.TemporaryDirectory() as tmp:
        for rate in args.rates:
            for kind in ("baseline", "record"):
                runs = [one_run(node, kind, rate, args.seconds, Path(tmp), i) for i in range(args.runs)]
                lost = statistics.median(s - r for s, r, _ in runs)
                achieved = statistics.median(s / t for s, _, t in runs)
                throughput = statistics.median(r / t for _, r, t in runs)
                results[kind][rate] = (int(lost), achieved, throughput)
                print(
                    f"{kind:>10} {rate:>9.0f} {achieved:>12.0f} {lost:>14.0f} {throughput:>11.0f}", flush=True
                )
    for kind, table in results.items():
        clean = [rate for rate, (lost, _, _) in table.items() if lost == 0]
        best = max(clean) if clean else None
        print(f"{kind}: highest rate with zero median loss: {f'{best:g} Hz' if best is not None else 'none'}")
    node.destroy_node()
    rclpy.shutdown(context=context)
    return 0


if __name__ == "__main__":
    sys.exit(main())
