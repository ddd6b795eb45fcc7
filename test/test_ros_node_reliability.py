"""The node must not die, stall or lie (issue 11, items 3-7): run-time parameter changes to broken
compass files, bad files at start, a non-ASCII or unresolvable NMEA host, a failing bag."""

import errno
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

from local_dds import local_dds_env

DOMAIN_ID = 36
ROS_ENV = local_dds_env(DOMAIN_ID)  # before rclpy is imported

import pytest  # noqa: E402

rclpy = pytest.importorskip("rclpy")

from rclpy.parameter import Parameter  # noqa: E402
from rclpy.serialization import serialize_message  # noqa: E402

from gyrocompass_sim.rosmsg.contract import fix_message, vel_message  # noqa: E402
from gyrocompass_sim.sensor import nmea  # noqa: E402

BIN = Path(sys.executable).parent
NS = 1_000_000_000


@pytest.fixture(scope="module")
def context():
    os.environ.update(ROS_ENV)
    ctx = rclpy.context.Context()
    rclpy.init(context=ctx, domain_id=DOMAIN_ID)
    yield ctx
    rclpy.shutdown(context=ctx)


def make_node(context, **params):
    from gyrocompass_sim.ros.gyrocompass_node import GyrocompassNode

    overrides = [Parameter(k, value=v) for k, v in params.items()]
    return GyrocompassNode(context=context, parameter_overrides=overrides)


def test_setting_a_garbled_compass_file_at_run_time_is_refused_with_a_reason(context, tmp_path):
    """Item 3: a garbled compass file given at run time, or the running compass's file garbled and then
    any parameter set, raised out of the parameter callback and killed the node."""
    good = tmp_path / "good.yaml"
    good.write_text((Path(__file__).resolve().parent.parent / "config" / "roitenberg1964.yaml").read_text())
    garbled = tmp_path / "garbled.yaml"
    garbled.write_text("compass: [unclosed\n  : :\n")
    node = make_node(context, compass=str(good))
    try:
        result = node.set_parameters([Parameter("compass", value=str(garbled))])[0]
        assert not result.successful and result.reason and "\n" not in result.reason
        assert node.get_parameter("compass").value == str(good)
        good.write_text("compass: {angular_momentum: [1, 2\n")  # the running compass's file garbled
        result = node.set_parameters([Parameter("rate_hz", value=5.0)])[0]
        assert not result.successful and result.reason
        node.pipeline.tick(10 * NS)  # still ticking
    finally:
        node.destroy_node()


def run_node(*args, timeout=60):
    return subprocess.run(
        [str(BIN / "gyrocompass_node"), *args],
        env={**os.environ, **ROS_ENV},
        capture_output=True,
        text=True,
        timeout=timeout,
    )


@pytest.mark.parametrize(
    "kind", ["garbled compass", "number written abc", "params file garbled", "params file missing"]
)
def test_bad_files_at_start_exit_2_with_one_line(tmp_path, kind):
    """Item 4: these gave a traceback and exit 1."""
    garbled = tmp_path / "garbled.yaml"
    garbled.write_text("compass: [unclosed\n")
    args = {
        "garbled compass": ["--ros-args", "-p", f"compass:={garbled}"],
        "number written abc": ["--ros-args", "-p", "rate_hz:=abc"],
        "params file garbled": ["--ros-args", "--params-file", str(garbled)],
        "params file missing": ["--ros-args", "--params-file", str(tmp_path / "missing.yaml")],
    }[kind]
    result = run_node(*args)
    assert result.returncode == 2, (result.returncode, result.stderr[-2000:])
    errors = [line for line in result.stderr.splitlines() if line.startswith("gyrocompass_node: error:")]
    assert len(errors) == 1, result.stderr[-2000:]
    assert "Traceback" not in result.stderr


def test_non_ascii_nmea_host_is_refused():
    """Item 5: it passed validation and then sendto raised in the NMEA timer (the node died)."""
    from gyrocompass_sim.core import ParameterError

    with pytest.raises(ParameterError, match="not an IP address or a host name"):
        nmea.parse_target("gyrö.local:10110")


def test_a_dns_server_that_never_answers_delays_no_sentence(monkeypatch):
    """Item 6: every datagram did a blocking lookup on the executor thread. Now the name is resolved once,
    on another thread: send() returns at once while the lookup hangs, and sends once it answers."""
    release, asked = threading.Event(), threading.Event()
    real = nmea.socket.getaddrinfo

    def hanging(host, port, *args, **kwargs):
        asked.set()
        release.wait()
        return real("127.0.0.1", port, *args, **kwargs)

    monkeypatch.setattr(nmea.socket, "getaddrinfo", hanging)
    sender = nmea.UdpSender("slow-dns.invalid:10110")
    try:
        assert asked.wait(10)
        for _ in range(100):
            sender.send(["$HEHDT,1.00,T*00\r\n"])  # would block 100 times without the resolver thread
        assert (sender.sent, sender.errors) == (0, 100)
        release.set()
        deadline = time.monotonic() + 10
        while not sender.resolved:
            assert time.monotonic() < deadline
            time.sleep(0.01)
        sender.send(["$HEHDT,1.00,T*00\r\n"])
        assert sender.sent == 1
    finally:
        release.set()
        sender.close()


def test_a_full_disk_never_stops_the_sensor(context, tmp_path, monkeypatch):
    """Item 7: on a full disk the writer's abort() raised OSError and the node died. Now the bag is given
    up, the diagnostics say why, and the headings go on."""
    from gyrocompass_sim.bag import bagio

    node = make_node(context, bag_path=str(tmp_path / "bag"), damping="none")

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(bagio.BagWriter, "write_message", full)
    monkeypatch.setattr(bagio.BagWriter, "write", full)
    monkeypatch.setattr(bagio.BagWriter, "close", full)
    try:
        ticks = 0
        for _ in range(80):  # inputs recorded (the write fails), then ticks: the sensor keeps running
            t = node.get_clock().now().nanoseconds
            # the callbacks under test, with the CDR bytes their raw subscriptions deliver
            node._on_fix(serialize_message(fix_message(t, 1.0471975511965976)))  # noqa: SLF001
            node._on_vel(serialize_message(vel_message(t, 8.0, 6.0)))  # noqa: SLF001
            node._run_tick(t)  # noqa: SLF001
            ticks += 1
        assert ticks == 80  # no exception escaped the callbacks or the tick
        assert node._bag is None and "No space left" in node._bag_error  # noqa: SLF001
        array = node.pipeline.diagnostics(node.get_clock().now().nanoseconds)
        node._add_node_diagnostics(array)  # noqa: SLF001
        values = {kv.key: kv.value for kv in array.status[0].values}
        assert "No space left" in values["bag_error"]
    finally:
        node.destroy_node()
