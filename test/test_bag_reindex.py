"""``gyrocompass-sim reindex``: an interrupted bag (SIGKILL: no MCAP summary, no metadata.yaml) rewritten
into one that independent readers open (the ``mcap`` package, rosbags), keeping every message of every
complete chunk; a healthy bag refused unless ``--force``; chunk compression kept.

The recorder test runs ``gyrocompass-sim record`` on a real DDS graph (domain 85, localhost only), kills it
with SIGKILL and counts what was lost against what was sent.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from local_dds import local_dds_env

pytest.importorskip("rclpy", reason="rclpy (ROS 2 Jazzy wheels) not installed")
from mcap.reader import make_reader  # noqa: E402
from rosbags.highlevel import AnyReader  # noqa: E402

from gyrocompass_sim.bag import BagError, BagWriter, bag_info, deserialize, read_bag  # noqa: E402
from gyrocompass_sim.bag.bagio import is_healthy, reindex  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
DOMAIN = 85

KILLED_WRITER = textwrap.dedent(
    """
    import os, signal, sys
    from gyrocompass_sim.bag import BagWriter
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import Imu
    bag = BagWriter(sys.argv[1], chunk_size=4096, chunk_interval=3600.0, compression=sys.argv[2]).open()
    bag.add_topic("/imu", "sensor_msgs/msg/Imu")
    durable = 0
    for i in range(500):
        msg = Imu()
        msg.linear_acceleration.x = float(i)
        bag.write("/imu", i * 10_000_000, serialize_message(msg))
        durable = bag.message_count - bag.unflushed
    print(durable, flush=True)
    os.kill(os.getpid(), signal.SIGKILL)
    """
)


def cli(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "gyrocompass_sim.cli", *args],
        capture_output=True,
        text=True,
        env={**(env or os.environ), "PYTHONPATH": str(ROOT)},
        timeout=120,
    )


def killed_bag(tmp_path: Path, compression: str = "zstd") -> tuple[Path, int]:
    bag = tmp_path / "killed"
    proc = subprocess.run(
        [sys.executable, "-c", KILLED_WRITER, str(bag), compression],
        capture_output=True,
        text=True,
        timeout=60,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    assert proc.returncode == -9, proc.stderr
    return bag, int(proc.stdout)


def mcap_summary(path: Path):
    with path.open("rb") as stream:
        return make_reader(stream).get_summary()


@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
def test_killed_bag_reindexed_opens_in_mcap_and_rosbags(tmp_path, compression):
    bag, durable = killed_bag(tmp_path, compression)
    mcap = bag / "killed.mcap"
    assert not (bag / "metadata.yaml").exists()
    from mcap.exceptions import McapError

    with pytest.raises(McapError):  # before: the mcap reader finds no footer (garbage where it looks)
        mcap_summary(mcap)
    with pytest.raises(Exception, match="magic"):  # noqa: B017 - and rosbags neither
        AnyReader([mcap]).open()
    assert not is_healthy(bag)
    result = cli("reindex", str(bag))
    assert result.returncode == 0, result.stderr
    assert f"{durable} messages" in result.stdout
    summary = mcap_summary(mcap)
    assert summary is not None and summary.statistics.message_count == durable
    assert {c.compression for c in summary.chunk_indexes} == {"" if compression == "none" else compression}
    with AnyReader([bag]) as reader:  # rosbags, through metadata.yaml
        assert reader.message_count == durable
        values = [x for _, _, x in reader.messages()]
    assert len(values) == durable
    xs = [deserialize(m).linear_acceleration.x for m in read_bag(bag)]
    assert xs == [float(i) for i in range(durable)]
    info = bag_info(bag)
    assert not info.recovered and info.topic("imu").msgtype == "sensor_msgs/msg/Imu"
    assert is_healthy(bag)
    again = cli("reindex", str(bag))
    assert again.returncode == 2 and "healthy" in again.stderr and len(again.stderr.splitlines()) == 1
    assert cli("reindex", str(bag), "--force").returncode == 0
    assert bag_info(bag).message_count == durable


def test_reindex_to_new_path_and_bare_mcap(tmp_path):
    bag, durable = killed_bag(tmp_path)
    new = tmp_path / "closed"
    result = reindex(bag, new)
    assert result.message_count == durable and result.output == new
    assert not (bag / "metadata.yaml").exists()  # the original stays as it was
    assert bag_info(new).message_count == durable
    bare = tmp_path / "bare.mcap"
    bare.write_bytes((bag / "killed.mcap").read_bytes())
    assert reindex(bare).message_count == durable
    assert mcap_summary(bare).statistics.message_count == durable
    with pytest.raises(BagError, match="exists already"):
        reindex(bag, new)


def test_healthy_bag_refused(tmp_path):
    bag = tmp_path / "fine"
    with BagWriter(bag) as writer:
        writer.add_topic("/x", "sensor_msgs/msg/Imu")
    with pytest.raises(BagError, match="healthy"):
        reindex(bag)
    # metadata.yaml lost but the .mcap closed: reindex restores the metadata
    (bag / "metadata.yaml").unlink()
    assert reindex(bag).message_count == 0 and (bag / "metadata.yaml").is_file()


def test_sigkilled_recorder_reindexed_lost_vs_sent(tmp_path, monkeypatch):
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node
    from sensor_msgs.msg import Imu

    env = local_dds_env(DOMAIN)
    for key, value in env.items():
        monkeypatch.setenv(key, value)
    context = Context()
    rclpy.init(context=context, domain_id=DOMAIN)
    node = Node("test_bag_reindex", context=context)
    try:
        publisher = node.create_publisher(Imu, "/imu", 1000)
        bag = tmp_path / "rec"
        proc = subprocess.Popen(
            [sys.executable, "-m", "gyrocompass_sim.cli", "record", str(bag), "--topics", "/imu"]
            + ["--chunk-interval", "0.2", "--max-duration", "1", "--compression", "lz4"],
            env={**os.environ, "PYTHONPATH": str(ROOT)},
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
        )
        deadline = time.monotonic() + 30
        while publisher.get_subscription_count() < 1:
            assert proc.poll() is None and time.monotonic() < deadline, "recorder did not subscribe"
            time.sleep(0.01)
        time.sleep(0.5)  # let the subscription match both ways before the first message
        sent, start = 0, time.monotonic()
        while sent < 300:  # 3 s at 100 Hz
            msg = Imu()
            msg.linear_acceleration.x = float(sent)
            publisher.publish(msg)
            sent += 1
            delay = start + sent / 100.0 - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        proc.kill()
        proc.communicate(timeout=20)
        assert proc.returncode == -signal.SIGKILL
    finally:
        node.destroy_node()
        rclpy.shutdown(context=context)
    assert len(list(bag.glob("rec_*.mcap"))) >= 2  # 1-s files, closed as the next one began
    result = cli("reindex", str(bag))
    assert result.returncode == 0, result.stderr
    kept = sum(mcap_summary(f).statistics.message_count for f in bag.glob("*.mcap"))
    with AnyReader([bag]) as reader:
        assert reader.message_count == kept
    lost = sent - kept
    print(f"\nSIGKILL + reindex: sent {sent}, kept {kept}, lost {lost} (chunks 0.2 s, files 1 s, 100 Hz)")
    assert 0 < kept <= sent
    assert lost <= 20 + 5  # the open chunk (0.2 s = 20 messages) plus what was in flight
    xs = [deserialize(m).linear_acceleration.x for m in read_bag(bag)]
    assert xs == sorted(xs) and xs[-1] >= sent - 1 - 25


def _write_split(bag: Path, n: int, **split) -> None:
    from sensor_msgs.msg import Imu

    with BagWriter(bag, chunk_size=4096, **split) as writer:
        for i in range(n):
            msg = Imu()
            msg.linear_acceleration.x = float(i)
            writer.write_message("imu", i * 100_000_000, msg)  # 10 Hz


def test_split_by_duration_and_size_every_file_closed(tmp_path):
    by_time = tmp_path / "by_time"
    _write_split(by_time, 250, max_duration=10.0)  # 25 s at 10 Hz -> 3 files
    files = sorted(by_time.glob("*.mcap"))
    assert [f.name for f in files] == ["by_time_0.mcap", "by_time_1.mcap", "by_time_2.mcap"]
    counts = [mcap_summary(f).statistics.message_count for f in files]
    assert counts == [100, 100, 50]  # each file closed with its own summary
    info = bag_info(by_time)
    assert info.message_count == 250 and not info.recovered
    with AnyReader([by_time]) as reader:
        assert reader.message_count == 250
    xs = [deserialize(m).linear_acceleration.x for m in read_bag(by_time)]
    assert xs == [float(i) for i in range(250)]
    by_size = tmp_path / "by_size"
    _write_split(by_size, 2000, max_size=64 * 1024, compression="none")
    sizes = [f.stat().st_size for f in sorted(by_size.glob("*.mcap"))]
    assert len(sizes) >= 3 and max(sizes) < 64 * 1024 + 8 * 4096
    assert bag_info(by_size).message_count == 2000


KILLED_SPLIT = KILLED_WRITER.replace("compression=sys.argv[2])", "compression=sys.argv[2], max_duration=1.0)")


def test_killed_split_bag_loses_only_the_open_chunk(tmp_path):
    bag = tmp_path / "killed"
    proc = subprocess.run(
        [sys.executable, "-c", KILLED_SPLIT, str(bag), "zstd"],
        capture_output=True,
        text=True,
        timeout=60,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    assert proc.returncode == -9, proc.stderr
    durable = int(proc.stdout)
    closed = sorted(bag.glob("killed_*.mcap"))
    assert len(closed) == 4  # 5 s at 100 Hz in 1-s files: 4 closed, the 5th open
    assert all(mcap_summary(f).statistics.message_count == 100 for f in closed)
    assert bag_info(bag).message_count == durable  # recovered, across the files
    result = reindex(bag)
    assert result.message_count == durable
    files = sorted(bag.glob("*.mcap"))  # kept split: the open file closed as the next one
    assert [f.name for f in files] == [f"killed_{k}.mcap" for k in range(5)]
    assert sum(mcap_summary(f).statistics.message_count for f in files) == durable
    with AnyReader([bag]) as reader:
        assert reader.message_count == durable
    info = bag_info(bag)
    assert not info.recovered and info.message_count == durable
    xs = [deserialize(m).linear_acceleration.x for m in read_bag(bag)]
    assert xs == [float(i) for i in range(durable)]
    assert is_healthy(bag)
    merged = reindex(bag, tmp_path / "merged", force=True)  # into a new bag: one file
    assert merged.message_count == durable and len(list((tmp_path / "merged").glob("*.mcap"))) == 1
