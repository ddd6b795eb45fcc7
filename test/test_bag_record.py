"""``gyrocompass-sim record`` as a subprocess on a real DDS graph: no loss at 100 Hz, SIGINT/SIGTERM, SIGKILL.

The test process publishes standard messages at 100 Hz; the recorder runs in its own process and is
stopped by a signal. Each test uses its own ROS domain (51..53) on localhost only.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from local_dds import local_dds_env  # noqa: E402

ROS_ENV = local_dds_env()  # the domain is set per test (Graph), and restored afterwards

rclpy = pytest.importorskip("rclpy", reason="rclpy (ROS 2 Jazzy wheels) not installed")
from geometry_msgs.msg import TwistStamped  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.duration import Duration  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from sensor_msgs.msg import Imu, NavSatFix  # noqa: E402

from gyrocompass_sim.bag import bag_info, deserialize, read_bag  # noqa: E402

DISCOVERY_TIMEOUT = 30.0  # s; first contact between processes took 1.2-3.7 s on the test machines
RATE_HZ = 100.0


class Graph:
    """A test node in its own rclpy context on ``domain``, and the environment for child processes."""

    def __init__(self, domain: int, monkeypatch) -> None:
        for key, value in {**ROS_ENV, "ROS_DOMAIN_ID": str(domain)}.items():
            monkeypatch.setenv(key, value)
        self.env = {**os.environ, **ROS_ENV, "ROS_DOMAIN_ID": str(domain)}
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = Node("test_bag_record", context=self.context)

    def close(self) -> None:
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


@pytest.fixture
def graph(request, monkeypatch):
    g = Graph(request.param, monkeypatch)
    yield g
    g.close()


def start_recorder(graph: Graph, bag: Path, *args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "gyrocompass_sim.cli", "record", str(bag), *args],
        env=graph.env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def wait_for(condition, timeout: float, what: str, proc: subprocess.Popen | None = None) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        if proc is not None and proc.poll() is not None:
            raise AssertionError(
                f"recorder exited early ({proc.returncode}) while waiting for {what}: {proc.stderr.read()}"
            )
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(0.01)


def publish_paced(publishers_and_makers, n: int, rate_hz: float = RATE_HZ) -> None:
    """Publish message i = 0..n-1 on every publisher at rate_hz (absolute schedule, no drift)."""
    start = time.monotonic()
    for i in range(n):
        for publisher, make in publishers_and_makers:
            publisher.publish(make(i))
        delay = start + (i + 1) / rate_hz - time.monotonic()
        if delay > 0:
            time.sleep(delay)


def stop(proc: subprocess.Popen, signum: int, timeout: float = 20.0) -> str:
    proc.send_signal(signum)
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        raise
    proc.summary = out  # the one summary line on stdout
    return err


def make_imu(i: int) -> Imu:
    m = Imu()
    m.header.frame_id = "imu"
    m.header.stamp.sec = i
    m.linear_acceleration.x = float(i)
    return m


def make_fix(i: int) -> NavSatFix:
    m = NavSatFix()
    m.header.stamp.sec = i
    m.latitude = 60.0 + i * 1e-6
    return m


def make_vel(i: int) -> TwistStamped:
    m = TwistStamped()
    m.header.stamp.sec = i
    m.twist.linear.x = 15.0 + i
    return m


# Reliable + transient-local with a history deeper than the run: the recorder adopts the publishers'
# QoS, so discovery races at start cannot drop a message and any loss would be the recorder's own.
LATCHED = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)


@pytest.mark.parametrize("graph", [51], indirect=True)
def test_sigint_no_loss_at_100hz(graph, tmp_path):
    n = 300
    publisher = graph.node.create_publisher(Imu, "/imu", LATCHED)
    bag = tmp_path / "imu_bag"
    proc = start_recorder(graph, bag, "--topics", "/imu")
    wait_for(lambda: publisher.get_subscription_count() >= 1, DISCOVERY_TIMEOUT, "the recorder", proc)
    publish_paced([(publisher, make_imu)], n)
    assert publisher.wait_for_all_acked(Duration(seconds=10))
    err = stop(proc, signal.SIGINT)
    assert proc.returncode == 0, err
    info = bag_info(bag)
    assert not info.recovered and (bag / "metadata.yaml").is_file()
    assert info.message_count == n
    assert info.topic("/imu").latched  # the publisher's offered QoS is in the metadata, for playback
    assert "transient_local" in (bag / "metadata.yaml").read_text()
    values = [deserialize(m).linear_acceleration.x for m in read_bag(bag)]
    assert values == [float(i) for i in range(n)]
    (line,) = proc.summary.splitlines()
    assert (
        line.startswith(f"recorded {n} messages on 1 topics in ") and f"to {bag}, stopped by SIGINT" in line
    )


@pytest.mark.parametrize("graph", [52], indirect=True)
def test_sigterm_two_topics_relative_names(graph, tmp_path):
    n = 200
    fix = graph.node.create_publisher(NavSatFix, "fix", LATCHED)
    vel = graph.node.create_publisher(TwistStamped, "vel", LATCHED)
    bag = tmp_path / "nav_bag"
    proc = start_recorder(graph, bag, "--topics", "fix", "vel:geometry_msgs/msg/TwistStamped")
    wait_for(
        lambda: fix.get_subscription_count() >= 1 and vel.get_subscription_count() >= 1,
        DISCOVERY_TIMEOUT,
        "the recorder",
        proc,
    )
    publish_paced([(fix, make_fix), (vel, make_vel)], n)
    assert fix.wait_for_all_acked(Duration(seconds=10)) and vel.wait_for_all_acked(Duration(seconds=10))
    err = stop(proc, signal.SIGTERM)
    assert proc.returncode == 0, err
    info = bag_info(bag)
    assert {t.name: (t.msgtype, t.message_count) for t in info.topics} == {
        "/fix": ("sensor_msgs/msg/NavSatFix", n),
        "/vel": ("geometry_msgs/msg/TwistStamped", n),
    }
    assert [deserialize(m).twist.linear.x for m in read_bag(bag, ["vel"])] == [15.0 + i for i in range(n)]
    stamps = [m.timestamp_ns for m in read_bag(bag)]
    assert stamps == sorted(stamps)
    assert 0.5 * n / RATE_HZ < (stamps[-1] - stamps[0]) * 1e-9 < 3 * n / RATE_HZ  # receive times, 100 Hz


@pytest.mark.parametrize("graph", [53], indirect=True)
def test_sigkill_bag_readable_up_to_last_chunk(graph, tmp_path):
    # default (volatile) QoS here: the start-up race may lose early messages, which this test tolerates
    publisher = graph.node.create_publisher(Imu, "/imu", 100)
    bag = tmp_path / "killed_bag"
    proc = start_recorder(graph, bag, "--topics", "/imu", "--chunk-interval", "0.3")
    wait_for(lambda: publisher.get_subscription_count() >= 1, DISCOVERY_TIMEOUT, "the recorder", proc)
    mcap = bag / "killed_bag.mcap"
    published = 0
    start = time.monotonic()
    deadline = start + 30.0
    # publish at 100 Hz until at least two chunks (>= 0.6 s of data) reached the disk
    while published < 150 or mcap.stat().st_size < 8000:
        publisher.publish(make_imu(published))
        published += 1
        assert time.monotonic() < deadline, "the recorder never wrote a chunk"
        delay = start + published / RATE_HZ - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    proc.kill()
    proc.communicate(timeout=20)
    assert proc.returncode == -signal.SIGKILL
    assert not (bag / "metadata.yaml").exists()
    messages = list(read_bag(bag))
    assert 0 < len(messages) <= published
    values = [deserialize(m).linear_acceleration.x for m in messages]
    assert values == sorted(values) and len(set(values)) == len(values)
    # lost at most the unwritten chunk (0.3 s at 100 Hz) plus what was in flight
    assert values[-1] >= published - 1 - 100
    assert bag_info(bag).recovered
