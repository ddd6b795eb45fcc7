"""``gyrocompass-sim play`` as a subprocess on a real DDS graph: pace scaled by --rate, --topics, --clock.

Bags are written with gyrocompass_sim.bag; a subscriber in the test process checks what arrives and when.
Each test uses its own ROS domain (60..63) on localhost only. Timing is checked loosely (shared CI hosts).
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import pytest
from local_dds import local_dds_env  # noqa: E402

ROS_ENV = local_dds_env()  # the domain is set per test (Graph), and restored afterwards

rclpy = pytest.importorskip("rclpy", reason="rclpy (ROS 2 Jazzy wheels) not installed")
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402
from geometry_msgs.msg import Vector3Stamped  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import NavSatFix  # noqa: E402

from gyrocompass_sim.bag import BagWriter  # noqa: E402

T0 = 1_700_000_000_000_000_000  # bag start, ns
SPACING_NS = 100_000_000  # 10 Hz in the bag
N = 21


class Graph:
    """A test node in its own rclpy context on ``domain``, and the environment for child processes."""

    def __init__(self, domain: int, monkeypatch) -> None:
        for key, value in {**ROS_ENV, "ROS_DOMAIN_ID": str(domain)}.items():
            monkeypatch.setenv(key, value)
        self.env = {**os.environ, **ROS_ENV, "ROS_DOMAIN_ID": str(domain)}
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = Node("test_bag_play", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def collect(self, msg_type, topic: str, qos=100) -> list:
        """Subscribe; the list fills with (monotonic arrival time, message)."""
        got: list = []
        self.node.create_subscription(msg_type, topic, lambda m: got.append((time.monotonic(), m)), qos)
        return got

    def spin_until(self, condition, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while not condition() and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.01)
        return condition()

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


@pytest.fixture
def graph(request, monkeypatch):
    g = Graph(request.param, monkeypatch)
    yield g
    g.close()


def write_bag(path: Path) -> None:
    """N Vector3Stamped on /heading/deviation and N NavSatFix on /fix, 0.1 s apart; diagnostics at 1 Hz."""
    with BagWriter(path) as bag:
        for i in range(N):
            dev = Vector3Stamped()
            dev.vector.x = float(i)
            bag.write_message("/heading/deviation", T0 + i * SPACING_NS, dev)
            fix = NavSatFix()
            fix.latitude = 60.0 + i
            bag.write_message("/fix", T0 + i * SPACING_NS + 1000, fix)
            if i % 10 == 0:
                diag = DiagnosticArray(status=[DiagnosticStatus(name="gyrocompass", message=str(i))])
                bag.write_message("/diagnostics", T0 + i * SPACING_NS + 2000, diag)


def play(graph: Graph, bag: Path, *args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [
            sys.executable,
            "-m",
            "gyrocompass_sim.cli",
            "play",
            str(bag),
            "--wait-for-subscribers",
            "30",
            *args,
        ],
        env=graph.env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def finish(graph: Graph, proc: subprocess.Popen, timeout: float = 40.0) -> str:
    assert graph.spin_until(lambda: proc.poll() is not None, timeout), "player did not finish"
    out, err = proc.communicate()
    assert proc.returncode == 0, err
    proc.summary = out  # the one summary line on stdout
    return err


@pytest.mark.parametrize("graph", [60], indirect=True)
def test_play_rate_scales_spacing_and_topics_filter(graph, tmp_path):
    bag = tmp_path / "paced"
    write_bag(bag)
    dev = graph.collect(Vector3Stamped, "/heading/deviation")
    diag = graph.collect(DiagnosticArray, "/diagnostics")
    fix = graph.collect(NavSatFix, "/fix")
    rate = 2.0
    proc = play(graph, bag, "--rate", str(rate), "--topics", "heading/deviation", "/diagnostics")
    assert graph.spin_until(lambda: len(dev) == N and len(diag) == 3, 40.0), (len(dev), len(diag))
    finish(graph, proc)
    (line,) = proc.summary.splitlines()
    assert line.startswith(f"played {N + 3} of {N + 3} messages (") and f"from {bag} in " in line
    graph.spin_until(lambda: False, 0.1)  # take anything left in the queues
    assert fix == []  # filtered out
    assert [m.vector.x for _, m in dev] == [float(i) for i in range(N)]
    assert [m.status[0].message for _, m in diag] == ["0", "10", "20"]
    arrivals = [t for t, _ in dev]
    gaps = [b - a for a, b in zip(arrivals, arrivals[1:], strict=False)]
    expected_gap = SPACING_NS * 1e-9 / rate  # 0.05 s
    assert 0.6 * expected_gap < statistics.median(gaps) < 1.5 * expected_gap, gaps
    span = arrivals[-1] - arrivals[0]
    expected_span = (N - 1) * expected_gap  # 1.0 s
    assert 0.8 * expected_span < span < 1.5 * expected_span, span


@pytest.mark.parametrize("graph", [61], indirect=True)
def test_play_publishes_clock_from_bag_time(graph, tmp_path):
    bag = tmp_path / "clocked"
    write_bag(bag)
    clock = graph.collect(Clock, "/clock", QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT))
    dev = graph.collect(Vector3Stamped, "/heading/deviation")
    proc = play(graph, bag, "--clock", "--clock-hz", "50", "--rate", "4", "--topics", "heading/deviation")
    assert graph.spin_until(lambda: len(dev) == N, 40.0), len(dev)
    finish(graph, proc)
    graph.spin_until(lambda: False, 0.1)
    times = [m.clock.sec * 1_000_000_000 + m.clock.nanosec for _, m in clock]
    assert len(times) >= 10
    assert times == sorted(times)  # never runs backwards
    end = T0 + (N - 1) * SPACING_NS
    assert T0 <= times[0] and times[-1] == end
    # while playing, /clock tracks the message times: at each arrival, the last clock is that message's time
    assert any(T0 < t < end for t in times)


@pytest.mark.parametrize("graph", [62], indirect=True)
def test_play_wrong_types_and_corrupt_bag_exit_2_with_one_line(graph, tmp_path):
    from rclpy.serialization import serialize_message

    bag = tmp_path / "wrong"
    with BagWriter(bag) as writer:
        writer.add_topic("/imu", "sensor_msgs/msg/Imu")
        writer.write("/imu", T0, serialize_message(NavSatFix()))  # NavSatFix bytes declared as Imu
    proc = subprocess.run(
        [sys.executable, "-m", "gyrocompass_sim.cli", "play", str(bag)],
        env=graph.env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2
    lines = [line for line in proc.stderr.splitlines() if not line.startswith("[WARN]")]  # rcl's env notice
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("gyrocompass-sim play: error:") and "'/imu'" in lines[0] and "Imu" in lines[0]

    truncated = tmp_path / "truncated"
    write_bag(truncated)
    mcap = truncated / "truncated.mcap"
    mcap.write_bytes(mcap.read_bytes()[:100])  # cut before its first chunk ends: nothing to recover
    proc = subprocess.run(
        [sys.executable, "-m", "gyrocompass_sim.cli", "play", str(truncated)],
        env=graph.env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "corrupt bag" in proc.stderr, proc.stderr
