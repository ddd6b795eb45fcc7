"""gyrocompass_node as a separate process (its console script, a parameter file), driven over Fast DDS
from this test; NMEA over UDP decoded by pynmea2 with checksums verified."""

import math
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

from local_dds import local_dds_env

DOMAIN_ID = 22
ROS_ENV = local_dds_env(DOMAIN_ID)  # before rclpy is imported

import pytest  # noqa: E402

rclpy = pytest.importorskip("rclpy")

import pynmea2  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from geometry_msgs.msg import TwistStamped  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from sensor_msgs.msg import Imu, NavSatFix  # noqa: E402

from gyrocompass_sim.core import MotionInput, resolve, steady_start, velocity_deviation, wrap_angle  # noqa: E402
from gyrocompass_sim.rosmsg.contract import fix_message, imu_heading, stamp_to_ns, vel_message  # noqa: E402  # noqa: E402

BIN = Path(sys.executable).parent
LAT = math.radians(60.0)
PARAMS = resolve("roitenberg1964", math.radians(60.0))


class THS(pynmea2.TalkerSentence):
    """$--THS (NMEA 0183 v4): heading, mode indicator (pynmea2 1.19 lacks it; it still checks framing
    and checksum)."""

    fields = (("Heading", "heading", float), ("Mode indicator", "mode_ind"))


def env():
    return {**os.environ, **ROS_ENV}


def stop(process, timeout=10.0):
    """SIGINT (clean rclpy shutdown), then SIGKILL if it hangs; returns the exit code."""
    if process.poll() is None:
        process.send_signal(signal.SIGINT)
        try:
            process.wait(timeout)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait(5)
    return process.returncode


@pytest.fixture(scope="module")
def context():
    os.environ.update(ROS_ENV)
    ctx = rclpy.context.Context()
    rclpy.init(context=ctx, domain_id=DOMAIN_ID)
    yield ctx
    rclpy.shutdown(context=ctx)


def wait_for(executor, condition, timeout=20.0, on_spin=None):
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, "condition not met before the deadline"
        executor.spin_once(timeout_sec=0.01)
        if on_spin is not None:
            on_spin()


def test_process_with_parameter_file_drives_and_sends_nmea(context, tmp_path):
    udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    udp.bind(("127.0.0.1", 0))
    udp.setblocking(False)
    port = udp.getsockname()[1]
    params = tmp_path / "compass.yaml"
    params.write_text(
        "gyrocompass_node:\n"
        "  ros__parameters:\n"
        "    rate_hz: 20\n"  # an integer for a float parameter
        "    frame_id: gyro_proc\n"
        "    input_timeout_s: 1.0\n"
        f"    nmea_udp: '127.0.0.1:{port}'\n"
        "    nmea_rate_hz: 10\n"
        "    correction: auto\n"
    )
    log = open(tmp_path / "node.log", "w")  # closed in the finally block
    process = subprocess.Popen(
        [str(BIN / "gyrocompass_node"), "--ros-args", "--params-file", str(params)],
        env=env(),
        stdout=log,
        stderr=subprocess.STDOUT,
    )
    node = rclpy.create_node("process_driver", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    got = {"heading": [], "diagnostics": []}
    node.create_subscription(Imu, "heading", got["heading"].append, 50)
    node.create_subscription(DiagnosticArray, "diagnostics", got["diagnostics"].append, 10)
    fix_pub = node.create_publisher(NavSatFix, "fix", 10)
    vel_pub = node.create_publisher(TwistStamped, "vel", 10)
    course, speed = math.radians(60.0), 10.0
    ve, vn = speed * math.sin(course), speed * math.cos(course)
    datagrams = []
    publishing = [True]
    next_pub = [0.0]

    def pump():
        while True:
            try:
                datagrams.append(udp.recv(1024).decode("ascii"))
            except BlockingIOError:
                break
        if publishing[0] and time.monotonic() >= next_pub[0]:
            next_pub[0] = time.monotonic() + 0.1
            now = node.get_clock().now().nanoseconds
            fix_pub.publish(fix_message(now, LAT))
            vel_pub.publish(vel_message(now, ve, vn))

    try:
        wait_for(executor, lambda: len(got["heading"]) >= 60, timeout=30.0, on_spin=pump)
        headings = got["heading"][-30:]
        # Independent expectation: the steady state of the (constant) motion, latitude at the state time
        lat = LAT - vn * 2.5 / PARAMS.earth.radius  # the state time lags the clock by 2.5 s
        motion = MotionInput(lat, ve, vn)
        alpha, alpha_star = steady_start(motion, PARAMS)[0], velocity_deviation(motion, PARAMS)
        expected = course + alpha - alpha_star
        for msg in headings:
            assert msg.header.frame_id == "gyro_proc"
            assert abs(wrap_angle(imu_heading(msg) - expected)) < 1e-6
            assert msg.orientation_covariance[8] == pytest.approx(
                (math.radians(0.25) / math.cos(LAT)) ** 2, rel=1e-4
            )
        stamps = sorted(stamp_to_ns(m.header.stamp) for m in headings)
        spacing = sorted(b - a for a, b in zip(stamps, stamps[1:], strict=False))
        assert spacing[len(spacing) // 2] == pytest.approx(50_000_000, rel=0.2)  # rate_hz: 20 from the file
        wait_for(executor, lambda: any("HEHDT" in d for d in datagrams), on_spin=pump)
        parsed = [pynmea2.parse(d.strip(), check=True) for d in datagrams]  # raises on a bad checksum
        hdt = [p for p in parsed if p.sentence_type == "HDT"]
        ths = [p for p in parsed if p.sentence_type == "THS"]
        rot = [p for p in parsed if p.sentence_type == "ROT"]
        assert hdt and ths and rot
        assert float(hdt[-1].heading) == pytest.approx(math.degrees(expected) % 360.0, abs=0.006)
        assert ths[-1].mode_ind == "S"
        assert float(rot[-1].rate_of_turn) == pytest.approx(0.0, abs=0.05) and rot[-1].status == "A"
        # inputs stop: after input_timeout_s THS says V, HDT stops, diagnostics go stale
        publishing[0] = False
        mark = len(datagrams)
        wait_for(executor, lambda: any("HETHS" in d and ",V*" in d for d in datagrams[mark:]), on_spin=pump)
        first_v = next(
            i for i in range(mark, len(datagrams)) if "HETHS" in datagrams[i] and ",V*" in datagrams[i]
        )
        wait_for(executor, lambda: len(datagrams) > first_v + 6, on_spin=pump)
        later = [pynmea2.parse(d.strip(), check=True) for d in datagrams[first_v:]]
        assert all(p.sentence_type != "HDT" for p in later)
        assert all(p.mode_ind == "V" for p in later if p.sentence_type == "THS")
        wait_for(executor, lambda: got["diagnostics"][-1].status[0].level == b"\x03", on_spin=pump)
        assert "inputs stale" in got["diagnostics"][-1].status[0].message
    finally:
        code = stop(process)
        executor.shutdown()
        node.destroy_node()
        udp.close()
        log.close()
    assert code == 0, (tmp_path / "node.log").read_text()


def test_process_refuses_an_invalid_parameter_file(tmp_path):
    params = tmp_path / "bad.yaml"
    params.write_text("/**:\n  ros__parameters:\n    rate_hz: 1000.0\n")
    result = subprocess.run(
        [str(BIN / "gyrocompass_node"), "--ros-args", "--params-file", str(params)],
        env=env(),
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 2
    for word in ("rate_hz", "1000", "200"):
        assert word in result.stderr, result.stderr


CONFIG = Path(__file__).resolve().parent.parent / "config"


def test_shipped_parameter_file_sets_every_parameter(context, tmp_path):
    """config/gyrocompass_node.yaml lists every parameter with its default; a copy with every value
    changed starts the node with exactly those values (read back over the parameter service)."""
    import yaml
    from rcl_interfaces.srv import GetParameters
    from rclpy.parameter import parameter_value_to_python

    from gyrocompass_sim.sensor.config import SPECS

    shipped = yaml.safe_load((CONFIG / "gyrocompass_node.yaml").read_text())["gyrocompass_node"][
        "ros__parameters"
    ]
    assert sorted(shipped) == sorted(["use_sim_time", *(s.name for s in SPECS)])
    for spec in SPECS:
        assert shipped[spec.name] == spec.default, spec.name
    changed = dict(shipped)
    changed.update(rate_hz=5.0, frame_id="gyro_test", correction="off", input_timeout_s=3.5, seed=7)
    changed.update(
        accel_fit_order=1, output_time="state", publish_true_heading=False, torque_psd=[0.0, 0.0, 1e-9, 0.0]
    )
    path = tmp_path / "params.yaml"
    path.write_text(yaml.safe_dump({"gyrocompass_node": {"ros__parameters": changed}}))
    node_process = subprocess.Popen(
        [str(BIN / "gyrocompass_node"), "--ros-args", "--params-file", str(path)],
        env=env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
    )
    node = rclpy.create_node("param_reader", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        client = node.create_client(GetParameters, "/gyrocompass_node/get_parameters")
        wait_for(executor, lambda: client.service_is_ready() or node_process.poll() is not None, timeout=30.0)
        assert node_process.poll() is None, node_process.stdout.read().decode()
        names = [s.name for s in SPECS]
        future = client.call_async(GetParameters.Request(names=names))
        wait_for(executor, future.done, timeout=20.0)
        got = {n: parameter_value_to_python(v) for n, v in zip(names, future.result().values, strict=True)}
    finally:
        assert stop(node_process) == 0
        executor.shutdown()
        node.destroy_node()
    for name in names:
        value = got[name]
        expected = changed[name]
        if isinstance(expected, list):
            assert list(value) == pytest.approx(expected), name
        else:
            assert value == expected, name


def test_unknown_parameter_in_a_file_is_an_error_naming_it(tmp_path):
    path = tmp_path / "params.yaml"
    path.write_text("gyrocompass_node:\n  ros__parameters:\n    rate_hzz: 5.0\n")
    result = subprocess.run(
        [str(BIN / "gyrocompass_node"), "--ros-args", "--params-file", str(path)],
        env=env(),
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 2, result.stderr
    lines = [line for line in result.stderr.splitlines() if "error" in line]
    assert lines == [
        "gyrocompass_node: error: rate_hzz is not a parameter of gyrocompass_node (did you mean rate_hz?); "
        "see gyrocompass_node --help"
    ]


@pytest.mark.parametrize("executable", ["gyrocompass_node", "ship_motion_node"])
def test_help_prints_every_parameter_and_exits_0(executable):
    result = subprocess.run(
        [str(BIN / executable), "--help"], env=env(), capture_output=True, text=True, timeout=60
    )
    assert result.returncode == 0, result.stderr
    if executable == "gyrocompass_node":
        from gyrocompass_sim.sensor.config import SPECS

        names = [s.name for s in SPECS]
    else:
        from gyrocompass_sim.ros.ship_motion_node import SHIP_PARAMETERS

        names = [row[0] for row in SHIP_PARAMETERS]
    for name in names:
        assert f"  {name} = " in result.stdout, name
    assert "[ros-args]" not in result.stdout and "rclpy" not in result.stderr
