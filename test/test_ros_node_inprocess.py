"""gyrocompass_node in-process with a test node: real rclpy executor and Fast DDS, sim time from the test.

The test publishes /clock, fix and vel, spins both nodes in one executor and checks the outputs
against the physics core (steady_start, equilibrium) and closed-form relations.
"""

import math
import os

from local_dds import local_dds_env

DOMAIN_ID = 21
ROS_ENV = local_dds_env(DOMAIN_ID)  # before rclpy is imported

import pytest  # noqa: E402

rclpy = pytest.importorskip("rclpy")

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from geometry_msgs.msg import TwistStamped, Vector3Stamped  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.parameter_client import AsyncParameterClient  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import Imu, NavSatFix  # noqa: E402

from gyrocompass_sim.core import MotionInput, resolve, steady_start, velocity_deviation, wrap_angle  # noqa: E402
from gyrocompass_sim.ros.gyrocompass_node import GyrocompassNode  # noqa: E402
from gyrocompass_sim.rosmsg.contract import (  # noqa: E402  # noqa: E402
    UNKNOWN_VARIANCE,
    fix_message,
    imu_heading,
    ns_to_stamp,
    stamp_to_ns,
    vel_message,
)

NS = 1_000_000_000
LAT = math.radians(60.0)
PARAMS = resolve("roitenberg1964", math.radians(60.0))
DELAY_NS = 2_500_000_000  # accel_window_s / 2 + input_latency_s (defaults 4 s, 0.5 s)
HALF_WINDOW_NS = 2_000_000_000  # accel_window_s / 2
# Start policy: the first state time (tick − DELAY) lies at least half a fit window after the first
# velocity sample. Inputs and ticks at 10 Hz from t0: the first output comes from the tick at
# t0 + 4.5 s (k = 45), stamped t0 + 2 s.
FIRST_TICK = (HALF_WINDOW_NS + DELAY_NS) // (NS // 10)


@pytest.fixture(scope="module")
def context():
    os.environ.update(ROS_ENV)  # other modules may have changed it since import
    ctx = rclpy.context.Context()
    rclpy.init(context=ctx, domain_id=DOMAIN_ID)
    yield ctx
    rclpy.shutdown(context=ctx)


class Harness:
    """The compass node (sim time) plus a driver node publishing /clock, fix, vel and recording outputs."""

    def __init__(self, context, **params):
        params.setdefault("output_time", "state")  # these tests check the state-time stamping
        params.setdefault("damping", "none")  # against the paper's undamped theory
        overrides = [Parameter("use_sim_time", value=True)] + [
            Parameter(k, value=v) for k, v in params.items()
        ]
        self.compass = GyrocompassNode(context=context, parameter_overrides=overrides)
        self.driver = rclpy.create_node("driver", context=context)
        self.clock = self.driver.create_publisher(Clock, "/clock", 10)
        self.fix = self.driver.create_publisher(NavSatFix, "fix", 10)
        self.vel = self.driver.create_publisher(TwistStamped, "vel", 10)
        self.got = {"heading": [], "heading/deviation": [], "heading/true": [], "diagnostics": []}
        for name, kind in (
            ("heading", Imu),
            ("heading/deviation", Vector3Stamped),
            ("heading/true", Imu),
            ("diagnostics", DiagnosticArray),
        ):
            self.driver.create_subscription(kind, name, lambda m, n=name: self.got[n].append(m), 50)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.compass)
        self.executor.add_node(self.driver)
        self.wait_for(lambda: self.vel.get_subscription_count() > 0 and self.fix.get_subscription_count() > 0)
        self.wait_for(lambda: self.driver.count_publishers("heading") > 0)

    def wait_for(self, condition, timeout=15.0):
        import time

        deadline = time.monotonic() + timeout
        while not condition():
            assert time.monotonic() < deadline, "condition not met before the deadline"
            self.executor.spin_once(timeout_sec=0.02)

    def step(self, t_ns, ve=None, vn=None, lat=LAT, expect_tick=True):
        """Publish fix/vel stamped t (unless ve is None), then /clock = t; spin until the compass is at t
        and (``expect_tick``) has published the heading of the tick at t."""
        if ve is not None:
            self.fix.publish(fix_message(t_ns, lat))
            self.vel.publish(vel_message(t_ns, ve, vn))
        self.clock.publish(Clock(clock=ns_to_stamp(t_ns)))
        self.wait_for(lambda: self.compass.get_clock().now().nanoseconds == t_ns)
        if not expect_tick:
            return
        self.wait_for(
            lambda: any(stamp_to_ns(m.header.stamp) == t_ns - DELAY_NS for m in self.got["heading"][-3:])
        )

    def close(self):
        self.executor.shutdown()
        self.compass.destroy_node()
        self.driver.destroy_node()


@pytest.mark.parametrize(("course_deg", "correction"), [(30.0, "auto"), (359.9, "off"), (270.0, "auto")])
def test_in_process_heading_alpha_star_yaw_and_covariance(context, course_deg, correction):
    course, speed = math.radians(course_deg), 10.0
    ve, vn = speed * math.sin(course), speed * math.cos(course)
    h = Harness(context, correction=correction, frame_id="gyro_link", rate_hz=10.0)
    try:
        t0 = 5_000 * NS
        for k in range(FIRST_TICK + 25):
            h.step(t0 + k * NS // 10, ve, vn, expect_tick=k >= FIRST_TICK)
            if k < FIRST_TICK:
                assert h.compass.pipeline.latest is None  # still filling the fit window
    finally:
        h.close()
    # Constant motion (the fix is constant, so the latitude extrapolated to the state time is too):
    # the steady start is an exact equilibrium. Independent expectation from the core:
    lat = LAT - vn * DELAY_NS / NS / PARAMS.earth.radius
    motion = MotionInput(lat, ve, vn)
    alpha = steady_start(motion, PARAMS)[0]
    alpha_star = velocity_deviation(motion, PARAMS)
    expected = (course + alpha - (alpha_star if correction == "auto" else 0.0)) % (2 * math.pi)
    if correction == "off" and course_deg > 359:
        assert expected < math.radians(5.0)  # the indicated heading wrapped past 360°
    for msg in h.got["heading"][-20:]:
        assert msg.header.frame_id == "gyro_link"
        heading = imu_heading(msg)
        assert abs(wrap_angle(heading - expected)) < 1e-6
        yaw = 2.0 * math.atan2(msg.orientation.z, msg.orientation.w)
        assert abs(wrap_angle(yaw - (math.pi / 2 - expected))) < 1e-6
        assert msg.orientation_covariance[8] == pytest.approx(
            (math.radians(0.25) / math.cos(lat)) ** 2, rel=1e-9
        )
        assert msg.orientation_covariance[0] == msg.orientation_covariance[4] == UNKNOWN_VARIANCE
        assert msg.linear_acceleration_covariance[0] == -1.0
    for dev in h.got["heading/deviation"][-20:]:
        assert dev.vector.x == pytest.approx(alpha_star, abs=1e-8)
        assert dev.vector.y == pytest.approx(wrap_angle(alpha - alpha_star), abs=1e-8)
    assert abs(wrap_angle(imu_heading(h.got["heading/true"][-1]) - course)) < 1e-9
    stamps = [stamp_to_ns(m.header.stamp) for m in h.got["heading"]]
    assert stamps == sorted(stamps) and stamps[-1] == t0 + (FIRST_TICK + 24) * NS // 10 - DELAY_NS
    assert stamps[0] == t0 + FIRST_TICK * NS // 10 - DELAY_NS == t0 + HALF_WINDOW_NS
    assert len(stamps) == 25


def test_in_process_parameters_rejected_with_reason_through_the_service(context):
    h = Harness(context)
    try:
        client = AsyncParameterClient(h.driver, "gyrocompass_node")
        h.wait_for(lambda: client.services_are_ready())

        def set_one(name, value):
            future = client.set_parameters([Parameter(name, value=value)])
            h.wait_for(future.done)
            return future.result().results[0]

        bad = [
            ("rate_hz", 1000.0, ["rate_hz", "1000", "200"]),
            ("correction", "sometimes", ["correction", "sometimes", "{auto, manual, off}"]),
            ("torque_psd", [0.0, 0.0, -1.0, 0.0], ["torque_psd[2]", "-1.0", "[0, 1]"]),
            ("nmea_rate_hz", 3, ["nmea_rate_hz", "3", "{1, 5, 10, 50}"]),
            ("compass", "missing.yaml", ["compass", "missing.yaml"]),
            ("bag_path", "/tmp/elsewhere", ["read-only", "bag_path"]),  # set at start only
        ]
        for name, value, words in bad:
            result = set_one(name, value)
            assert not result.successful
            for word in words:
                assert word in result.reason, (name, result.reason)
        good = set_one("rate_hz", 20)  # an integer for a float parameter is accepted
        assert good.successful
        assert h.compass.pipeline.config.rate_hz == 20.0
        assert h.compass.get_parameter("correction").value == "auto"  # unchanged after the rejection
    finally:
        h.close()


def test_in_process_stale_inputs_then_clock_jump_back(context):
    h = Harness(context, input_timeout_s=1.0)
    ve, vn = 10.0, 0.0
    try:
        t0 = 9_000 * NS
        n_in = FIRST_TICK + 5
        for k in range(n_in):
            h.step(t0 + k * NS // 10, ve, vn, expect_tick=k >= FIRST_TICK)
        for k in range(n_in, n_in + 30):  # inputs stop, the clock goes on
            h.step(t0 + k * NS // 10)
        h.wait_for(lambda: h.got["diagnostics"] and h.got["diagnostics"][-1].status[0].level == b"\x03")
        stale = h.got["diagnostics"][-1].status[0]
        assert {kv.key: kv.value for kv in stale.values}["state"] == "inputs stale"
        assert h.got["heading"][-1].orientation_covariance[8] == UNKNOWN_VARIANCE
        # the compass kept integrating on the last motion: the steady state of that motion
        alpha = steady_start(MotionInput(LAT, ve, vn), PARAMS)[0]
        assert abs(wrap_angle(imu_heading(h.got["heading"][-1]) - (math.pi / 2 + alpha))) < 1e-9
        # a looping bag: the clock jumps back 1000 s, inputs resume there
        back = t0 - 1000 * NS
        n_before = len(h.got["heading"])
        for k in range(30):  # rcl re-phases the timer after the jump: no tick at the jump itself
            h.step(back + k * NS // 10, ve, vn, expect_tick=k > 0)
        assert len(h.got["heading"]) >= n_before + 25
        h.wait_for(
            lambda: any(
                {kv.key: kv.value for kv in d.status[0].values}.get("clock_jumps_back") == "1"
                for d in h.got["diagnostics"]
            )
        )
        last = h.got["heading"][-1]
        assert stamp_to_ns(last.header.stamp) == back + 29 * NS // 10 - DELAY_NS
        assert last.orientation_covariance[8] < 1e-3  # valid again
    finally:
        h.close()


def test_live_valve_auto_closes_in_a_turn_and_reopens_after_the_hold(context):
    """Issue 8, node: the damped compass with the auto valve (the node's default) closes the oil valve while
    the ship turns and opens it again the hold time (300 s) after the turn; the diagnostics show it."""
    h = Harness(context, damping="oil", valve="auto", rate_hz=1.0, accel_window_s=8.0, input_timeout_s=3.0)
    t0 = 5_000 * NS
    turn_start, turn_end = 40, 70  # s: a 30° turn at 1°/s
    speed = 10.0
    try:
        for k in range(turn_end + 340):
            if k < turn_start:
                course = math.radians(90.0)
            elif k < turn_end:
                course = math.radians(90.0 + (k - turn_start))
            else:
                course = math.radians(120.0)
            h.step(t0 + k * NS, speed * math.sin(course), speed * math.cos(course), expect_tick=False)
        h.wait_for(lambda: len(h.got["diagnostics"]) > 300)
    finally:
        h.close()
    rows = []
    for array in h.got["diagnostics"]:
        values = {kv.key: kv.value for kv in array.status[0].values}
        if "valve_open" in values:
            rows.append(
                (stamp_to_ns(array.header.stamp) / NS - 5_000, values["valve_open"] == "true", values)
            )
    assert rows and all(r[2]["damping"] == "oil" and r[2]["valve"] == "auto" for r in rows)
    closed = [t for t, is_open, _ in rows if not is_open]
    assert closed, "the valve never closed"
    # the state lags the clock by DELAY_S plus half the 8 s window here; the valve follows the state's motion
    lag = 4.0 + 0.5
    assert turn_start - 8.0 < min(closed) - lag < turn_start + 4.0
    assert abs(max(closed) - lag - (turn_end + 300.0)) < 8.0
    assert all(is_open for t, is_open, _ in rows if t - lag > turn_end + 310.0)
    assert any(is_open for t, is_open, _ in rows if t - lag > turn_end + 310.0)
