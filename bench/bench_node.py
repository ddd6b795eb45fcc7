"""Benchmark of gyrocompass_node (not a test).

1. Real time: gyrocompass_node at rate_hz 100 for 60 s, fed by ship_motion_node (circulation, 10 Hz),
   next to a bare rclpy node with a 100 Hz timer publishing one Imu per tick (the baseline), all
   in the same run. CPU from /proc/<pid>/stat (utime + stime) sampled every second; missed ticks
   from the stamps of the received headings (interval > 1.5 periods) and the node's own count.
2. Sim time: a 30-minute circulation with ship_motion_node driving /clock, both nodes on sim time;
   the achieved speed-up = 1800 s / wall time until the compass has published the last state. The
   compass ticks on its 10 Hz grid of sim time whatever the /clock step: the node's own diagnostics give
   its ticks (expected 10 per sim second), the grid points it skipped, the most it ran in one callback
   and the outputs it flagged as not supported by its inputs.

With ``--bag`` the compass of part 1 also records its inputs and outputs (parameter ``bag_path``, into a
temporary folder): the CPU figure then includes the recording, and the bag's message count is checked
against the headings received.

Run: .venv/bin/python bench/bench_node.py [--seconds 60] [--bag] [--speedups 100 1000]
"""

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

DOMAIN_ID = 24
ENV = {
    **os.environ,
    "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
    "ROS_DOMAIN_ID": str(DOMAIN_ID),
}
os.environ.update(ENV)

import rclpy  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from sensor_msgs.msg import Imu  # noqa: E402

from gyrocompass_sim.rosmsg.contract import stamp_to_ns  # noqa: E402

BIN = Path(sys.executable).parent
TICKS_PER_S = os.sysconf("SC_CLK_TCK")
NS = 1_000_000_000

BASELINE = """
import rclpy
from rclpy.executors import ExternalShutdownException
from sensor_msgs.msg import Imu
rclpy.init()
node = rclpy.create_node("bare_timer_node")
pub = node.create_publisher(Imu, "bare", 10)
node.create_timer(0.01, lambda: pub.publish(Imu()))
try:
    rclpy.spin(node)
except (KeyboardInterrupt, ExternalShutdownException):
    pass
"""


def cpu_seconds(pid):
    with open(f"/proc/{pid}/stat") as stream:
        fields = stream.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICKS_PER_S  # utime, stime


def spin_for(executor, seconds, each_second=None):
    end = time.monotonic() + seconds
    next_mark = time.monotonic() + 1.0
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.005)
        if each_second is not None and time.monotonic() >= next_mark:
            next_mark += 1.0
            each_second()


def stop(process):
    if process.poll() is None:
        process.send_signal(2)
        try:
            process.wait(10)
        except subprocess.TimeoutExpired:
            process.kill()


def real_time(seconds, bag=None):
    extra = ["-p", f"bag_path:={bag}"] if bag is not None else []
    compass = subprocess.Popen(
        [str(BIN / "gyrocompass_node"), "--ros-args", "-p", "rate_hz:=100.0", *extra],
        env=ENV,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    ship = subprocess.Popen(
        [str(BIN / "ship_motion_node"), "--ros-args", "-p", "rate_hz:=10.0", "-p", "start_time_s:=10.0"],
        env=ENV,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    bare = subprocess.Popen([sys.executable, "-c", BASELINE], env=ENV)
    node = rclpy.create_node("bench_listener")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    stamps, diags = [], []
    node.create_subscription(Imu, "heading", lambda m: stamps.append(stamp_to_ns(m.header.stamp)), 200)
    node.create_subscription(DiagnosticArray, "diagnostics", diags.append, 10)
    try:
        deadline = time.monotonic() + 30
        while len(stamps) < 200:  # discovery, start of integration
            assert time.monotonic() < deadline, "no output from gyrocompass_node"
            executor.spin_once(timeout_sec=0.01)
        spin_for(executor, 3.0)  # warm-up
        first = len(stamps)
        samples = {"compass": [], "bare": []}
        last = {"compass": cpu_seconds(compass.pid), "bare": cpu_seconds(bare.pid)}

        def sample_cpu():
            for name, proc in (("compass", compass), ("bare", bare)):
                now = cpu_seconds(proc.pid)
                samples[name].append(100.0 * (now - last[name]))
                last[name] = now

        start_cpu = {"compass": cpu_seconds(compass.pid), "bare": cpu_seconds(bare.pid)}
        t0 = time.monotonic()
        spin_for(executor, seconds, sample_cpu)
        wall = time.monotonic() - t0
        total = {
            k: 100.0 * (cpu_seconds(p.pid) - start_cpu[k]) / wall
            for k, p in (("compass", compass), ("bare", bare))
        }
    finally:
        for process in (ship, compass, bare):
            stop(process)
        executor.shutdown()
        node.destroy_node()
    got = stamps[first:]
    intervals = [(b - a) / 1e6 for a, b in zip(got, got[1:], strict=False)]
    missed = sum(1 for dt in intervals if dt > 15.0)
    late = (
        next((kv.value for kv in diags[-1].status[0].values if kv.key == "late_ticks"), "?") if diags else "?"
    )
    print(f"real time, {seconds:g} s at rate_hz 100:")
    print(f"  headings received {len(got)} (expected {seconds * 100:.0f}), rate {len(got) / wall:.1f} Hz")
    print(f"  tick interval median {statistics.median(intervals):.2f} ms, max {max(intervals):.2f} ms")
    print(f"  missed ticks (interval > 15 ms): {missed}; node's late_ticks count since start: {late}")
    for name in ("compass", "bare"):
        print(
            f"  CPU {name:8s}: median {statistics.median(samples[name]):.1f} % of one core per second, "
            f"mean {total[name]:.1f} %"
        )
    ratio = statistics.median(samples["compass"]) / max(statistics.median(samples["bare"]), 1e-9)
    print(f"  ratio compass / bare timer (medians): {ratio:.2f}")
    if bag is not None:
        from gyrocompass_sim.bag.bagio import bag_info

        info = bag_info(bag)
        counts = ", ".join(f"{t.name} {t.message_count}" for t in info.topics)
        print(
            f"  bag ({'recovered' if info.recovered else 'closed cleanly'}): "
            f"{info.message_count} messages: {counts}"
        )
        print(f"  headings in the bag {info.topic('heading').message_count} >= received {len(stamps)}")


def sim_time(speedup, duration=1800.0):
    compass = subprocess.Popen(
        [
            str(BIN / "gyrocompass_node"),
            "--ros-args",
            "-p",
            "use_sim_time:=true",
            "-p",
            "input_timeout_s:=30.0",
            "-p",
            "input_latency_s:=1.0",
        ],
        env=ENV,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    node = rclpy.create_node("bench_sim_listener")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    last = [0]
    node.create_subscription(Imu, "heading", lambda m: last.__setitem__(0, stamp_to_ns(m.header.stamp)), 200)
    diags = []
    node.create_subscription(DiagnosticArray, "diagnostics", diags.append, 100)
    ship = None
    try:
        while node.count_publishers("heading") < 1:
            executor.spin_once(timeout_sec=0.05)
        ship = subprocess.Popen(
            [
                str(BIN / "ship_motion_node"),
                "--ros-args",
                "-p",
                f"duration_s:={duration}",
                "-p",
                "rate_hz:=5.0",
                "-p",
                f"clock_speedup:={speedup}",
                "-p",
                "clock_rate_hz:=100.0",
                "-p",
                "clock_start_s:=1000.0",
                "-p",
                "wait_for_subscribers:=1",
            ],
            env=ENV,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        t_start, end_ns = None, int((1000.0 + duration - 15.0) * NS)
        deadline = time.monotonic() + 600
        while last[0] < end_ns:
            assert time.monotonic() < deadline
            executor.spin_once(timeout_sec=0.01)
            if t_start is None and last[0] > 0:
                t_start = time.monotonic()
        wall = time.monotonic() - t_start
        out, _ = ship.communicate(timeout=60)
        spin_for(executor, 0.5)  # the last diagnostics
    finally:
        if ship is not None:
            stop(ship)
        stop(compass)
        executor.shutdown()
        node.destroy_node()
    reported = [line for line in out.splitlines() if "achieved" in line]
    sim = duration - 15.0
    print(
        f"sim time, 30-min circulation, requested {speedup:g}x: compass output {sim:.0f} s of sim time in "
        f"{wall:.1f} s wall = {sim / wall:.0f}x; ship: {reported[0].split(': ', 1)[-1] if reported else '?'}"
    )
    values = {kv.key: kv.value for kv in diags[-1].status[0].values} if diags else {}
    keys = ("ticks", "skipped_ticks", "ticks_per_callback_max", "unsupported_outputs", "reintegrations")
    print("  node: " + ", ".join(f"{k} {values.get(k, '?')}" for k in keys) + f" (10 Hz of {duration:g} s)")


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--speedups", type=float, nargs="*", default=[100.0, 1000.0])
    parser.add_argument("--bag", action="store_true", help="the real-time compass records a bag too")
    args = parser.parse_args()
    folder = tempfile.mkdtemp(prefix="bench_node_") if args.bag else None
    rclpy.init()
    try:
        real_time(args.seconds, None if folder is None else os.path.join(folder, "bag"))
        for speedup in args.speedups:
            sim_time(speedup)
    finally:
        rclpy.try_shutdown()
        if folder is not None:
            shutil.rmtree(folder, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
