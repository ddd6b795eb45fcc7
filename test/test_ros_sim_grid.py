"""gyrocompass_node in sim time under a coarse /clock: it ticks on the rate_hz grid of sim time.

In-process (real rclpy executor and Fast DDS): the test drives /clock in 1 s steps with the node at
rate_hz 10, publishing the ten 10 Hz samples of each step before the clock. The node must publish ten
outputs per step, stamped with consecutive state times 0.1 s apart, and each equal to what the pipeline
gives when driven directly on the 0.1 s grid with the same inputs (the same code on the same numbers:
exact equality). A jump of the clock by more than MAX_TICKS_PER_CALLBACK periods skips the oldest grid
points and says so. Before, the rclpy timer fired once per /clock step: one output per sim second.
"""

import math
import os
import time

from local_dds import local_dds_env

DOMAIN_ID = 30
ROS_ENV = local_dds_env(DOMAIN_ID)  # before rclpy is imported

import pytest  # noqa: E402

rclpy = pytest.importorskip("rclpy")

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from geometry_msgs.msg import TwistStamped, Vector3Stamped  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import Imu, NavSatFix  # noqa: E402

from gyrocompass_sim.core import Circulation, resolve  # noqa: E402
from gyrocompass_sim.ros.gyrocompass_node import MAX_TICKS_PER_CALLBACK, GyrocompassNode  # noqa: E402
from gyrocompass_sim.rosmsg.contract import (  # noqa: E402  # noqa: E402
    TOPIC_DEVIATION,
    TOPIC_HEADING,
    fix_message,
    ns_to_stamp,
    stamp_to_ns,
    vel_message,
)
from gyrocompass_sim.rosmsg.pipeline import CompassPipeline  # noqa: E402
from gyrocompass_sim.sensor.config import PipelineConfig  # noqa: E402

NS = 1_000_000_000
STEP_NS = NS // 10  # the 10 Hz grid and sample interval
T0 = 5_000 * NS
DELAY_NS = 2_500_000_000  # accel_window_s / 2 + input_latency_s (defaults)
LAT = math.radians(60.0)
R = resolve("roitenberg1964", LAT).earth.radius
SCENARIO = Circulation(15.0, math.pi / 2, 0.01745, start_time=3.0)  # the paper's turn, from 3 s on
JUMP_S = 110  # a clock jump of 1100 grid points (> MAX_TICKS_PER_CALLBACK)


@pytest.fixture(scope="module")
def context():
    os.environ.update(ROS_ENV)
    ctx = rclpy.context.Context()
    rclpy.init(context=ctx, domain_id=DOMAIN_ID)
    yield ctx
    rclpy.shutdown(context=ctx)


class Ship:
    """10 Hz samples of the scenario: latitude by φ' = v_N/R (trapezoidal), stamped T0 + k/10 s."""

    def __init__(self):
        self.k, self.lat, self.v_prev = 0, LAT, SCENARIO.velocity(0.0)

    def next(self):
        t = self.k / 10
        v = SCENARIO.velocity(t)
        if self.k:
            self.lat += 0.5 * (self.v_prev.v_north + v.v_north) * 0.1 / R
        self.v_prev = v
        stamp = T0 + self.k * STEP_NS
        self.k += 1
        return fix_message(stamp, self.lat), vel_message(stamp, v.v_east, v.v_north)


def values(imu, dev):
    """Everything the outputs carry that the compass computes."""
    return (
        stamp_to_ns(imu.header.stamp),
        imu.orientation.z,
        imu.orientation.w,
        imu.orientation_covariance[8],
        imu.angular_velocity.z,
        dev.vector.x,
        dev.vector.y,
        dev.vector.z,
    )


def diag_values(array):
    return {kv.key: kv.value for kv in array.status[0].values}


def test_coarse_clock_gives_every_grid_tick_equal_to_the_pipeline_on_the_grid(context):
    compass = GyrocompassNode(
        context=context,
        parameter_overrides=[
            Parameter("use_sim_time", value=True),
            Parameter("rate_hz", value=10.0),
            Parameter("output_time", value="state"),
        ],
    )
    driver = rclpy.create_node("grid_driver", context=context)
    deep = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    clock = driver.create_publisher(Clock, "/clock", 10)
    fix_pub = driver.create_publisher(NavSatFix, "fix", deep)
    vel_pub = driver.create_publisher(TwistStamped, "vel", deep)
    kinds = {"heading": Imu, "heading/deviation": Vector3Stamped, "diagnostics": DiagnosticArray}
    got = {name: [] for name in kinds}
    for name, kind in kinds.items():
        driver.create_subscription(kind, name, lambda m, n=name: got[n].append(m), deep)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(compass)
    executor.add_node(driver)

    def wait_for(condition, what, timeout=15.0):
        deadline = time.monotonic() + timeout
        while not condition():
            assert time.monotonic() < deadline, f"{what} not met before the deadline"
            executor.spin_once(timeout_sec=0.02)

    reference = CompassPipeline(PipelineConfig(output_time="state", rate_hz=10.0))
    expected = []  # (stamp, ...) of every output the reference pipeline gives
    ship = Ship()

    def step(clock_ns, samples, skip=0):
        """Publish ``samples`` samples, then /clock = clock_ns; the reference takes the same samples and
        ticks the grid points since the last step (the oldest ``skip`` of them not at all). Waits until
        the node published as many outputs as the reference and the diagnostics of the step arrived."""
        for _ in range(samples):
            fix, vel = ship.next()
            fix_pub.publish(fix)
            vel_pub.publish(vel)
            reference.on_fix(fix, clock_ns)
            reference.on_vel(vel, clock_ns)
        first = clock_ns - (samples - 1) * STEP_NS + skip * STEP_NS
        for tick in range(first, clock_ns + 1, STEP_NS):
            out = dict(reference.tick(tick))  # one heading and one deviation per tick at most
            if TOPIC_HEADING in out:
                expected.append(values(out[TOPIC_HEADING], out[TOPIC_DEVIATION]))
        clock.publish(Clock(clock=ns_to_stamp(clock_ns)))
        wait_for(lambda: compass.get_clock().now().nanoseconds == clock_ns, "the node's clock at the step")
        wait_for(lambda: len(got["heading/deviation"]) >= len(expected), "the outputs of the step")
        wait_for(  # diagnostics come at 1 Hz of the ticks: the last ones of the step
            lambda: got["diagnostics"] and stamp_to_ns(got["diagnostics"][-1].header.stamp) > clock_ns - NS,
            "the diagnostics of the step",
        )

    try:
        wait_for(
            lambda: (
                fix_pub.get_subscription_count() > 0
                and vel_pub.get_subscription_count() > 0
                and driver.count_publishers("heading/deviation") > 0
            ),
            "discovery",
        )
        clock.publish(Clock(clock=ns_to_stamp(T0 - NS)))
        wait_for(lambda: compass.get_clock().now().nanoseconds == T0 - NS, "the node on /clock")
        step(T0, 1)  # the first sample at T0
        counts = []
        for second in range(1, 13):  # 1 s steps: ten samples, then the clock
            before = len(got["heading"])
            step(T0 + second * NS, 10)
            counts.append(len(got["heading"]) - before)
        diag = diag_values(got["diagnostics"][-1])
        assert (diag["late_ticks"], diag["skipped_ticks"], diag["ticks_per_callback_max"]) == ("0", "0", "10")
        before = len(got["heading"])
        skipped = JUMP_S * 10 - MAX_TICKS_PER_CALLBACK
        step(T0 + (12 + JUMP_S) * NS, JUMP_S * 10, skip=skipped)
        jump_count = len(got["heading"]) - before
        jump_diag = got["diagnostics"][-1]
    finally:
        executor.shutdown()
        compass.destroy_node()
        driver.destroy_node()

    # The first output's state time lies half a fit window after the first sample (start policy): the
    # tick at T0 + 4.5 s, stamped T0 + 2 s, in the 5th step; then ten per step.
    assert counts == [0, 0, 0, 0, 6] + [10] * 7
    assert jump_count == MAX_TICKS_PER_CALLBACK
    stamps = [stamp_to_ns(m.header.stamp) for m in got["heading"]]
    assert stamps[0] == T0 + 2 * NS
    regular = stamps[:-MAX_TICKS_PER_CALLBACK]
    assert regular == list(range(T0 + 2 * NS, T0 + 12 * NS - DELAY_NS + 1, STEP_NS))
    after_jump = stamps[-MAX_TICKS_PER_CALLBACK:]
    end = T0 + (12 + JUMP_S) * NS - DELAY_NS
    assert after_jump == list(range(end - (MAX_TICKS_PER_CALLBACK - 1) * STEP_NS, end + 1, STEP_NS))
    # Each output equals the pipeline's on the grid, field for field.
    live = [values(h, d) for h, d in zip(got["heading"], got["heading/deviation"], strict=True)]
    assert len(live) == len(expected)
    assert live == expected
    # Non-trivial values: a turn with a heading variance of the static accuracy (inputs support them).
    assert max(abs(v[6]) for v in live) > 1e-4  # x1
    assert all(v[3] == pytest.approx((math.radians(0.25) / math.cos(LAT)) ** 2, rel=1e-3) for v in live)
    # The jump: the skipped grid points are counted (late_ticks means skipped ticks in sim time) and said.
    diag = diag_values(jump_diag)
    assert diag["skipped_ticks"] == diag["late_ticks"] == str(skipped)
    assert diag["ticks_per_callback_max"] == str(MAX_TICKS_PER_CALLBACK)
    assert f"{skipped} ticks skipped" in jump_diag.status[0].message
