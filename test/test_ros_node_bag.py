"""gyrocompass_node's own recording (parameter ``bag_path``, issue 4): the console script as a process on
sim time, driven from this test over Fast DDS; the bag is read back with bagio.read_bag.

The test owns /clock, so the node ticks only when the test advances it: every output the node
publishes is one this test waits for, nothing is in flight when the signal is sent, and the counts
in the bag can be compared exactly with what the test published (inputs) and received (outputs).
"""

import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from local_dds import local_dds_env

DOMAIN_ID = 25
ROS_ENV = local_dds_env(DOMAIN_ID)  # before rclpy is imported

import pytest  # noqa: E402

rclpy = pytest.importorskip("rclpy")

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from geometry_msgs.msg import TwistStamped, Vector3Stamped  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import Imu, NavSatFix  # noqa: E402

from gyrocompass_sim.bag.bagio import bag_info, deserialize, read_bag  # noqa: E402
from gyrocompass_sim.rosmsg.contract import fix_message, imu_heading, ns_to_stamp, stamp_to_ns, vel_message  # noqa: E402  # noqa: E402

BIN = Path(sys.executable).parent
NS = 1_000_000_000
STEP_NS = NS // 10  # input sample interval
T0 = 2_000 * NS  # sim time of the first input
INPUT_S = 8  # inputs from T0 to T0 + 8 s
DELAY_NS = 2_500_000_000  # state time = clock − (accel_window_s/2 + input_latency_s)
LAT_DEG = 60.0
SPEED, COURSE = 10.0, math.radians(40.0)
VE, VN = SPEED * math.sin(COURSE), SPEED * math.cos(COURSE)

TOPIC_TYPES = {
    "/fix": "sensor_msgs/msg/NavSatFix",
    "/vel": "geometry_msgs/msg/TwistStamped",
    "/heading": "sensor_msgs/msg/Imu",
    "/heading/deviation": "geometry_msgs/msg/Vector3Stamped",
    "/heading/true": "sensor_msgs/msg/Imu",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
}
OUTPUTS = {
    "heading": Imu,
    "heading/deviation": Vector3Stamped,
    "heading/true": Imu,
    "diagnostics": DiagnosticArray,
}


@pytest.fixture(scope="module")
def context():
    os.environ.update(ROS_ENV)
    ctx = rclpy.context.Context()
    rclpy.init(context=ctx, domain_id=DOMAIN_ID)
    yield ctx
    rclpy.shutdown(context=ctx)


def diag_values(array):
    return {kv.key: kv.value for kv in array.status[0].values}


def start_node(tmp_path, bag):
    params = tmp_path / "compass.yaml"
    params.write_text(
        "gyrocompass_node:\n  ros__parameters:\n"
        f"    use_sim_time: true\n    rate_hz: 10.0\n    input_timeout_s: 5.0\n    bag_path: '{bag}'\n"
        "    output_time: state\n"  # the driver waits for the outputs of the state time of its last tick
    )
    log = open(tmp_path / "node.log", "w")  # closed by Driver.close
    process = subprocess.Popen(
        [str(BIN / "gyrocompass_node"), "--ros-args", "--params-file", str(params)],
        env={**os.environ, **ROS_ENV},
        stdout=log,
        stderr=subprocess.STDOUT,
    )
    return process, log


class Driver:
    """Publishes /clock, fix and vel; receives the four outputs (reliable, deep queues)."""

    def __init__(self, context, process, log, tmp_path):
        self.process, self.log, self.tmp_path = process, log, tmp_path
        self.node = rclpy.create_node("bag_driver", context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.clock = self.node.create_publisher(Clock, "/clock", 10)
        self.fix = self.node.create_publisher(NavSatFix, "fix", 100)
        self.vel = self.node.create_publisher(TwistStamped, "vel", 100)
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.got = {name: [] for name in OUTPUTS}
        self.subs = [
            self.node.create_subscription(kind, name, lambda m, n=name: self.got[n].append(m), qos)
            for name, kind in OUTPUTS.items()
        ]
        self.published = {"fix": [], "vel": []}
        self.clock_ns = 0  # the last /clock sent
        self.clock_at_publish = []  # the last /clock sent before each input

    def wait_for(self, condition, timeout=20.0, what="condition", on_spin=None):
        deadline = time.monotonic() + timeout
        while not condition():
            assert self.process.poll() is None, f"node exited early:\n{self.node_log()}"
            assert time.monotonic() < deadline, f"{what} not met before the deadline\n{self.node_log()}"
            self.executor.spin_once(timeout_sec=0.01)
            if on_spin is not None:
                on_spin()

    def node_log(self):
        self.log.flush()
        last = diag_values(self.got["diagnostics"][-1]) if self.got["diagnostics"] else None
        return f"last diagnostics: {last}\n" + (self.tmp_path / "node.log").read_text()[-3000:]

    def wait_matched(self):
        self.wait_for(
            lambda: (
                all(p.get_subscription_count() > 0 for p in (self.clock, self.fix, self.vel))
                and all(s.get_publisher_count() > 0 for s in self.subs)
            ),
            timeout=30.0,
            what="discovery",
        )

    def inputs(self, t_from, t_to):
        """Publish fix and vel stamped every 0.1 s in [t_from, t_to]."""
        for t in range(t_from, t_to + 1, STEP_NS):
            fix, vel = fix_message(t, math.radians(LAT_DEG)), vel_message(t, VE, VN)
            self.fix.publish(fix)
            self.vel.publish(vel)
            self.executor.spin_once(timeout_sec=0.002)
            self.published["fix"].append(fix)
            self.published["vel"].append(vel)
            self.clock_at_publish.append(self.clock_ns)

    def clock_to(self, t):
        """Advance /clock to t and wait for the diagnostics of the node's tick at t (1 s strides: the
        node ticks the ten 10 Hz grid points up to t, the one at t publishes diagnostics). /clock is
        best effort with depth 1 on the node's side: the same time is re-sent every 50 ms until then (a
        repeated time does not advance the clock)."""
        message = Clock(clock=ns_to_stamp(t))
        sent = [time.monotonic()]
        self.clock.publish(message)
        self.clock_ns = t

        def resend():
            if time.monotonic() - sent[0] > 0.05:
                sent[0] = time.monotonic()
                self.clock.publish(message)

        self.wait_for(lambda: self.has("diagnostics", t), what=f"diagnostics at {t}", on_spin=resend)
        return next(diag_values(m) for m in self.got["diagnostics"] if stamp_to_ns(m.header.stamp) == t)

    def has(self, name, stamp):
        return any(stamp_to_ns(m.header.stamp) == stamp for m in self.got[name][-3:])

    def warm_up(self):
        """Tick the node (no inputs) in 1 s strides before T0 until its diagnostics show that its input
        subscriptions have matched this test's publishers (best-effort inputs sent before that would be
        lost). Diagnostics of these ticks may be published before the node matched this subscriber."""
        self.wait_matched()
        t = T0 - 20 * NS
        while True:
            message = Clock(clock=ns_to_stamp(t))
            self.clock_ns = t
            poll_end = time.monotonic() + 0.5
            self.wait_for(
                lambda t=t, end=poll_end: self.has("diagnostics", t) or time.monotonic() > end,
                on_spin=lambda m=message: self.clock.publish(m),
            )
            if self.got["diagnostics"]:
                last = diag_values(self.got["diagnostics"][-1])
                if int(last["fix_publishers"]) > 0 and int(last["vel_publishers"]) > 0:
                    return
            t += NS
            assert t < T0, f"the node's inputs did not match\n{self.node_log()}"

    def drive(self):
        """Sim time from T0 in 1 s strides, inputs every 0.1 s for INPUT_S s, then ticks without inputs
        until the node reports every input received. Returns (the last diagnostics, the clock then);
        after it the node is idle (the clock stands still) and every output it published has arrived."""
        self.warm_up()
        for second in range(INPUT_S + 1):
            t = T0 + second * NS
            self.inputs(t - NS + STEP_NS if second else t, t)
            self.clock_to(t)
        while True:  # inputs may arrive after the /clock sent after them: tick on until all are in
            t += NS
            final = self.clock_to(t)
            if int(final["received_fix"]) == len(self.published["fix"]) and int(final["received_vel"]) == len(
                self.published["vel"]
            ):
                break
            assert t < T0 + 30 * NS, f"inputs not received: {final}"
        assert final["started_at_s"] != "never", (final, self.node_log())
        self.wait_for(
            lambda: all(self.has(n, t - DELAY_NS) for n in ("heading", "heading/deviation", "heading/true")),
            what="outputs of the last tick",
        )
        return final, t

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        self.log.close()


def stop(process, signum, timeout=15.0):
    process.send_signal(signum)
    try:
        return process.wait(timeout)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait(5)
        raise


def check_bag(messages, driver, total, end):
    """Topics, types, counts, decoded values and log times of the bag against the test's own record
    (``end``: the clock of the node's last tick)."""
    by_topic = {}
    for m in messages:
        by_topic.setdefault(m.topic, []).append(m)
    assert {t: ms[0].msgtype for t, ms in by_topic.items()} == TOPIC_TYPES
    assert len(messages) == total
    assert [m.timestamp_ns for m in messages] == sorted(m.timestamp_ns for m in messages)
    # Inputs: every message the test published, as received, in order. Log time = the node's sim clock
    # at reception: not before the /clock sent before the message, not after the end (sim time, not
    # the wall clock).
    for name in ("fix", "vel"):
        recorded = by_topic["/" + name]
        assert len(recorded) == len(driver.published[name])
        for bag_msg, sent, clock in zip(
            recorded, driver.published[name], driver.clock_at_publish, strict=True
        ):
            assert deserialize(bag_msg) == sent  # every field (CDR padding bytes may differ)
            assert clock <= bag_msg.timestamp_ns <= end
    decoded = [deserialize(m) for m in by_topic["/vel"]]
    assert [(d.twist.linear.x, d.twist.linear.y) for d in decoded] == [(VE, VN)] * len(decoded)
    assert all(deserialize(m).latitude == pytest.approx(LAT_DEG, abs=1e-12) for m in by_topic["/fix"])
    # Outputs: exactly what the subscriber received (every field), logged at the tick (clock) time;
    # for diagnostics, also those of warm-up ticks (before T0) published before the node matched the
    # subscriber.
    diagnostics = by_topic["/diagnostics"]
    missed = len(diagnostics) - len(driver.got["diagnostics"])
    assert 0 <= missed and all(m.timestamp_ns < T0 for m in diagnostics[:missed])
    first_diag = diag_values(deserialize(diagnostics[0]))
    assert first_diag["ticks"] == "1"  # recorded from the node's first tick on
    by_topic["/diagnostics"] = diagnostics[missed:]
    for name in OUTPUTS:
        recorded, received = by_topic["/" + name], driver.got[name]
        assert len(recorded) == len(received), name
        for bag_msg, got in zip(recorded, received, strict=True):
            assert deserialize(bag_msg) == got, name
            lag = 0 if name == "diagnostics" else DELAY_NS
            assert bag_msg.timestamp_ns == stamp_to_ns(got.header.stamp) + lag, name
    headings = [deserialize(m) for m in by_topic["/heading"]]
    assert [imu_heading(h) for h in headings] == [imu_heading(h) for h in driver.got["heading"]]
    # The node ticks on the 10 Hz grid of sim time although /clock moves in 1 s strides: from the start
    # on, every grid point published heading, heading/deviation and heading/true (logged at the grid
    # point, stamped with its state time), and diagnostics came at 1 Hz, at the strides.
    first = by_topic["/heading"][0].timestamp_ns
    started = list(range(first, end + 1, STEP_NS))
    for name in ("/heading", "/heading/deviation", "/heading/true"):
        assert [m.timestamp_ns for m in by_topic[name]] == started, name
    assert len(started) >= 30 and started[-1] == end
    assert all((t - T0) % NS == 0 for t in (m.timestamp_ns for m in diagnostics[missed:]))
    assert stamp_to_ns(headings[0].header.stamp) >= T0 + 2 * NS  # the start policy: ≥ first sample + 2 s
    assert abs(math.degrees(imu_heading(headings[-1])) - 40.0) < 0.5  # a compass heading, near the course


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_node_records_inputs_and_outputs_and_closes_on_signal(context, tmp_path, signum):
    bag = tmp_path / "compass_bag"
    process, log = start_node(tmp_path, bag)
    driver = Driver(context, process, log, tmp_path)
    try:
        final, end = driver.drive()
        code = stop(process, signum)
        assert code == 0, driver.node_log()
    finally:
        if process.poll() is None:
            process.kill()
            process.wait(5)
        driver.close()
    text = (tmp_path / "node.log").read_text()
    assert f"{signal.Signals(signum).name}: shutting down" in text
    assert "closed:" in text
    info = bag_info(bag)
    assert not info.recovered  # closed cleanly: MCAP summary and metadata.yaml
    assert (bag / "metadata.yaml").is_file()
    assert {t.name: t.msgtype for t in info.topics} == TOPIC_TYPES
    # The final diagnostics counted the messages written before it; it is the last one written.
    check_bag(list(read_bag(bag)), driver, int(final["bag_messages"]) + 1, end)


def test_node_bag_survives_sigkill_up_to_the_last_flush(context, tmp_path):
    bag = tmp_path / "compass_bag"
    process, log = start_node(tmp_path, bag)
    driver = Driver(context, process, log, tmp_path)
    try:
        final, end = driver.drive()
        total = int(final["bag_messages"]) + 1
        # The node is idle now (sim time stands still); the wall-clock flush timer must put every
        # message on disk within about one chunk interval (1 s) plus one timer period.
        flushed = time.monotonic()

        def on_disk():
            try:
                return sum(1 for _ in read_bag(bag))
            except Exception:  # the file being written: not readable yet
                return -1

        driver.wait_for(lambda: on_disk() == total, timeout=10.0, what="all messages flushed")
        assert time.monotonic() - flushed < 3.0
        process.send_signal(signal.SIGKILL)
        assert process.wait(10) == -signal.SIGKILL
    finally:
        if process.poll() is None:
            process.kill()
            process.wait(5)
        driver.close()
    assert not (bag / "metadata.yaml").exists()  # killed: never closed
    info = bag_info(bag)
    assert info.recovered and info.message_count == total > 0
    check_bag(list(read_bag(bag)), driver, total, end)


def test_node_refuses_an_existing_bag_path(tmp_path):
    bag = tmp_path / "existing"
    bag.mkdir()
    (bag / "keep.txt").write_text("not a bag")
    result = subprocess.run(
        [str(BIN / "gyrocompass_node"), "--ros-args", "-p", f"bag_path:={bag}"],
        env={**os.environ, **ROS_ENV},
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 2
    errors = [line for line in result.stderr.splitlines() if "error" in line]
    assert errors == [
        f"gyrocompass_node: error: {bag} exists already; not overwriting a bag (choose another path)"
    ]
    assert sorted(p.name for p in bag.iterdir()) == ["keep.txt"]  # untouched
    assert (bag / "keep.txt").read_text() == "not a bag"
