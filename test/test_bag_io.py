"""Bag files without a ROS graph: round trips, ordering, overwrite refusal, recovery, corrupt input.

Bags are written with gyrocompass_sim.bag (rosbags underneath) and read back independently with
``mcap`` + ``mcap_ros2.decoder.DecoderFactory`` and with rclpy's deserialisation.
"""

from __future__ import annotations

import array
import os
import random
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import yaml

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

pytest.importorskip("rosbags", reason="rosbags not installed")
from gyrocompass_sim.bag import (  # noqa: E402
    BagCorruptError,
    BagError,
    BagExistsError,
    BagWriter,
    bag_info,
    deserialize,
    read_bag,
)

rclpy = pytest.importorskip("rclpy", reason="rclpy (ROS 2 Jazzy wheels) not installed")
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue  # noqa: E402
from geometry_msgs.msg import TwistStamped, Vector3Stamped  # noqa: E402
from rclpy.serialization import serialize_message  # noqa: E402
from sensor_msgs.msg import Imu, NavSatFix, NavSatStatus  # noqa: E402


@pytest.fixture(autouse=True)
def _ros_domain(monkeypatch):
    """Domain 50 for anything here that touches DDS (the CLI error paths), restored afterwards."""
    monkeypatch.setenv("ROS_DOMAIN_ID", "50")


def _stamp(msg, i: int, frame: str):
    msg.header.stamp.sec = 1_700_000_000 + i
    msg.header.stamp.nanosec = 123_456 * i
    msg.header.frame_id = frame
    return msg


def make_fix(i: int) -> NavSatFix:
    m = _stamp(NavSatFix(), i, "gps")
    m.status.status = NavSatStatus.STATUS_FIX
    m.status.service = NavSatStatus.SERVICE_GPS
    m.latitude, m.longitude, m.altitude = 60.0 + 1e-6 * i, 30.0 - 1e-6 * i, 1.5
    m.position_covariance = [float(k + i) for k in range(9)]
    m.position_covariance_type = NavSatFix.COVARIANCE_TYPE_DIAGONAL_KNOWN
    return m


def make_vel(i: int) -> TwistStamped:
    m = _stamp(TwistStamped(), i, "base_link")
    m.twist.linear.x, m.twist.linear.y = 15.0, 0.01 * i
    m.twist.angular.z = 0.01745
    return m


def make_imu(i: int) -> Imu:
    m = _stamp(Imu(), i, "imu")
    m.orientation.w, m.orientation.z = 0.9, 0.1 * (i % 5)
    m.angular_velocity.z = -0.001 * i
    m.linear_acceleration.x, m.linear_acceleration.z = 0.1 * i, 9.81
    m.orientation_covariance = [0.01 * k for k in range(9)]
    return m


def make_dev(i: int) -> Vector3Stamped:
    m = _stamp(Vector3Stamped(), i, "compass")
    m.vector.x, m.vector.y, m.vector.z = 1e-3 * i, -2e-3 * i, 0.5
    return m


def make_diag(i: int) -> DiagnosticArray:
    m = _stamp(DiagnosticArray(), i, "")
    status = DiagnosticStatus(level=DiagnosticStatus.WARN, name="gyrocompass", message=f"settling {i}")
    status.hardware_id = "sim"
    status.values = [KeyValue(key="alpha_deg", value=f"{0.1 * i:.3f}"), KeyValue(key="mode", value="run")]
    m.status = [status, DiagnosticStatus(level=DiagnosticStatus.OK, name="inputs", message="ok")]
    return m


MAKERS = {
    "/fix": make_fix,
    "/vel": make_vel,
    "/imu": make_imu,
    "/heading/deviation": make_dev,
    "/diagnostics": make_diag,
}


def as_plain(value):
    """A ROS message (rclpy or mcap_ros2 decoded) as nested dicts/lists of plain numbers and strings."""
    if hasattr(value, "get_fields_and_field_types"):  # rclpy message
        return {name: as_plain(getattr(value, name)) for name in value.get_fields_and_field_types()}
    if hasattr(value, "__slots__") and not isinstance(value, (bytes, str)):  # mcap_ros2 dynamic class
        return {name: as_plain(getattr(value, name)) for name in value.__slots__}
    if isinstance(value, (list, tuple, array.array)) or type(value).__name__ == "ndarray":
        return [as_plain(v) for v in value]
    if isinstance(value, bytes) and len(value) == 1:  # rclpy 'byte' field
        return value[0]
    return value


def write_sample_bag(path: Path, n: int = 20) -> dict[str, list]:
    """A bag with every project topic, n messages each at 10 Hz; returns the messages written."""
    written: dict[str, list] = {topic: [] for topic in MAKERS}
    with BagWriter(path) as bag:
        for i in range(n):
            for k, (topic, make) in enumerate(MAKERS.items()):
                msg = make(i)
                bag.write_message(topic, 1_000_000_000 + i * 100_000_000 + k, msg)
                written[topic].append(msg)
    return written


def test_round_trip_mcap_decoder(tmp_path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    bag = tmp_path / "rt"
    written = write_sample_bag(bag)
    assert sorted(p.name for p in bag.iterdir()) == ["metadata.yaml", "rt.mcap"]
    with (bag / "rt.mcap").open("rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}
        decoded: dict[str, list] = {topic: [] for topic in MAKERS}
        for _schema, channel, message, obj in reader.iter_decoded_messages():
            assert message.log_time == message.publish_time
            decoded[channel.topic].append(as_plain(obj))
    for topic, messages in written.items():
        assert decoded[topic] == [as_plain(m) for m in messages], topic


def test_round_trip_rclpy(tmp_path):
    bag = tmp_path / "rt"
    written = write_sample_bag(bag)
    got: dict[str, list] = {topic: [] for topic in MAKERS}
    for message in read_bag(bag):
        got[message.topic].append(deserialize(message))
    for topic, messages in written.items():
        assert [as_plain(m) for m in got[topic]] == [as_plain(m) for m in messages], topic
        assert all(type(a) is type(b) for a, b in zip(got[topic], messages, strict=True))


def test_rosbags_serialised_bytes_decode_with_rclpy(tmp_path):
    """CDR made by rosbags' own serialiser (not rclpy's) decodes with rclpy: independent encoders agree."""
    from gyrocompass_sim.bag.bagio import ros_typestore

    store = ros_typestore()
    Vector3 = store.types["geometry_msgs/msg/Vector3"]
    Header = store.types["std_msgs/msg/Header"]
    Time = store.types["builtin_interfaces/msg/Time"]
    V3S = store.types["geometry_msgs/msg/Vector3Stamped"]
    msg = V3S(
        header=Header(stamp=Time(sec=7, nanosec=9), frame_id="x"), vector=Vector3(x=1.0, y=-2.0, z=0.25)
    )
    with BagWriter(tmp_path / "rb") as bag:
        bag.add_topic("/heading/deviation", "geometry_msgs/msg/Vector3Stamped")
        bag.write("/heading/deviation", 5, store.serialize_cdr(msg, "geometry_msgs/msg/Vector3Stamped"))
    (message,) = list(read_bag(tmp_path / "rb"))
    decoded = deserialize(message)
    assert (decoded.vector.x, decoded.vector.y, decoded.vector.z) == (1.0, -2.0, 0.25)
    assert (decoded.header.stamp.sec, decoded.header.stamp.nanosec, decoded.header.frame_id) == (7, 9, "x")


def test_metadata_for_ros2_bag(tmp_path):
    bag = tmp_path / "meta"
    write_sample_bag(bag, n=10)
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9
    assert meta["storage_identifier"] == "mcap"
    assert meta["relative_file_paths"] == ["meta.mcap"]
    assert meta["message_count"] == 50
    topics = {t["topic_metadata"]["name"]: t for t in meta["topics_with_message_count"]}
    assert topics["/fix"]["topic_metadata"]["type"] == "sensor_msgs/msg/NavSatFix"
    assert topics["/fix"]["topic_metadata"]["serialization_format"] == "cdr"
    assert topics["/fix"]["topic_metadata"]["type_description_hash"].startswith("RIHS01_")
    assert all(t["message_count"] == 10 for t in topics.values())
    info = bag_info(bag)
    assert info.message_count == 50 and not info.recovered
    assert info.start_ns == 1_000_000_000 and info.end_ns == 1_900_000_004
    assert info.topic("fix").msgtype == "sensor_msgs/msg/NavSatFix"


def test_time_order_and_topic_filter(tmp_path):
    with BagWriter(tmp_path / "order", chunk_size=1024) as bag:
        for i, t in enumerate([50, 10, 40, 20, 30] * 20):
            bag.write_message("vel" if i % 2 else "fix", t * 1000 + i, make_vel(i) if i % 2 else make_fix(i))
    times = [m.timestamp_ns for m in read_bag(tmp_path / "order")]
    assert times == sorted(times) and len(times) == 100
    only = list(read_bag(tmp_path / "order", topics=["vel"]))
    assert {m.topic for m in only} == {"/vel"} and len(only) == 50
    with pytest.raises(BagError, match="no topic 'nope'"):
        read_bag(tmp_path / "order", topics=["nope"])


def test_refuses_to_overwrite(tmp_path):
    bag = tmp_path / "exists"
    write_sample_bag(bag, n=2)
    before = {p.name: p.read_bytes() for p in bag.iterdir()}
    with pytest.raises(BagExistsError, match=str(bag)):
        BagWriter(bag)
    (tmp_path / "empty_dir").mkdir()
    with pytest.raises(BagExistsError):
        BagWriter(tmp_path / "empty_dir")
    (tmp_path / "a_file").write_text("x")
    with pytest.raises(BagExistsError):
        BagWriter(tmp_path / "a_file")
    assert {p.name: p.read_bytes() for p in bag.iterdir()} == before


def test_exception_inside_with_still_closes_bag(tmp_path):
    bag = tmp_path / "interrupted"
    with pytest.raises(KeyboardInterrupt), BagWriter(bag) as writer:
        for i in range(30):
            writer.write_message("imu", i * 10_000_000, make_imu(i))
        raise KeyboardInterrupt
    assert (bag / "metadata.yaml").is_file()
    assert [deserialize(m).linear_acceleration.x for m in read_bag(bag)] == [0.1 * i for i in range(30)]


SIGKILL_CHILD = textwrap.dedent(
    """
    import os, signal, sys
    from gyrocompass_sim.bag import BagWriter
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import Imu
    bag = BagWriter(sys.argv[1], chunk_size=4096, chunk_interval=3600.0).open()
    bag.add_topic("/imu", "sensor_msgs/msg/Imu")
    durable = 0
    for i in range(500):
        msg = Imu()
        msg.linear_acceleration.x = float(i)
        bag.write("/imu", i * 10_000_000, serialize_message(msg))
        durable = bag.message_count - bag.unflushed  # messages in chunks written and flushed
    print(durable, flush=True)
    os.kill(os.getpid(), signal.SIGKILL)
    """
)


def test_sigkill_while_writing_keeps_complete_chunks(tmp_path, caplog):
    bag = tmp_path / "killed"
    proc = subprocess.run(
        [sys.executable, "-c", SIGKILL_CHILD, str(bag)], capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == -9, proc.stderr
    durable = int(proc.stdout)
    assert 0 < durable < 500
    assert not (bag / "metadata.yaml").exists()
    with caplog.at_level("WARNING", logger="gyrocompass_sim.bag"):
        messages = list(read_bag(bag))
    assert len(messages) == durable
    assert [deserialize(m).linear_acceleration.x for m in messages] == [float(i) for i in range(durable)]
    assert f"recovered {durable} messages" in caplog.text
    assert bag_info(bag).recovered


def _assert_one_line(error: BaseException, *fragments: str) -> None:
    text = str(error)
    assert "\n" not in text and "Traceback" not in text
    for fragment in fragments:
        assert fragment in text, text


def test_truncated_bag_gives_clear_error(tmp_path):
    bag = tmp_path / "trunc"
    write_sample_bag(bag, n=200)
    mcap = bag / "trunc.mcap"
    mcap.write_bytes(mcap.read_bytes()[: mcap.stat().st_size // 2])
    # metadata.yaml present, the .mcap cut in half (issue 11, item 15): recovered from its complete chunks
    info = bag_info(bag)
    assert info.recovered and 0 < info.message_count <= 5 * 200  # every message of the complete chunks
    assert len(list(read_bag(bag))) == info.message_count
    cut = tmp_path / "cut"
    write_sample_bag(cut, n=200)
    (cut / "cut.mcap").write_bytes((cut / "cut.mcap").read_bytes()[:100])
    with pytest.raises(BagCorruptError) as caught:
        read_bag(cut)
    _assert_one_line(caught.value, str(cut), "corrupt")
    # a bare .mcap cut before its first chunk ends has nothing to recover
    tiny = tmp_path / "tiny.mcap"
    tiny.write_bytes(mcap.read_bytes()[:100])
    with pytest.raises(BagCorruptError) as caught:
        read_bag(tiny)
    _assert_one_line(caught.value, "tiny.mcap", "no complete chunk")


def test_not_a_bag_gives_clear_error(tmp_path):
    folder = tmp_path / "photos"
    folder.mkdir()
    (folder / "cat.jpg").write_bytes(b"\xff\xd8\xff\xe0 not a bag")
    with pytest.raises(BagError) as caught:
        read_bag(folder)
    _assert_one_line(caught.value, str(folder), "not a rosbag2 bag")
    fake = tmp_path / "fake"
    fake.mkdir()
    (fake / "fake.mcap").write_text("hello, I am text")
    with pytest.raises(BagCorruptError) as caught:
        read_bag(fake)
    _assert_one_line(caught.value, "not an MCAP file")
    (fake / "metadata.yaml").write_text("rosbag2_bagfile_information: {version: 9}\n")
    with pytest.raises(BagCorruptError) as caught:
        read_bag(fake)
    _assert_one_line(caught.value, str(fake))
    with pytest.raises(BagError, match="no such bag"):
        read_bag(tmp_path / "missing")


def test_wrong_types_give_clear_error(tmp_path):
    bag = tmp_path / "wrong"
    with BagWriter(bag) as writer:
        writer.add_topic("/imu", "sensor_msgs/msg/Imu")
        writer.write("/imu", 1, serialize_message(make_fix(0)))  # NavSatFix bytes on an Imu topic
    (message,) = list(read_bag(bag))
    with pytest.raises(BagCorruptError) as caught:
        deserialize(message)
    _assert_one_line(caught.value, "'/imu'", "sensor_msgs/msg/Imu")

    # a schema that does not match its declared type hash
    mismatch = tmp_path / "mismatch"
    with BagWriter(mismatch) as writer:
        writer.add_topic("/x", "nonexistent_msgs/msg/Foo", msgdef="float64 a\n", rihs01="RIHS01_" + "0" * 64)
        writer.write("/x", 1, b"\x00\x01\x00\x00" + bytes(8))
    with pytest.raises(BagCorruptError) as caught:
        read_bag(mismatch)
    _assert_one_line(caught.value, str(mismatch), "hash mismatch")

    # a well-formed bag of a type this ROS installation does not have
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg("float64 a\n", "nonexistent_msgs/msg/Foo"))
    unknown = tmp_path / "unknown"
    with BagWriter(unknown) as writer:
        writer.add_topic(
            "/x",
            "nonexistent_msgs/msg/Foo",
            msgdef="float64 a\n",
            rihs01=store.hash_rihs01("nonexistent_msgs/msg/Foo"),
        )
        writer.write("/x", 1, b"\x00\x01\x00\x00" + bytes(8))
    (message,) = list(read_bag(unknown))
    with pytest.raises(BagError) as caught:
        deserialize(message)
    _assert_one_line(caught.value, "nonexistent_msgs/msg/Foo", "not available")
    with (
        pytest.raises(BagError, match="unknown to the ROS 2 Jazzy type store"),
        BagWriter(tmp_path / "u2") as w,
    ):
        w.add_topic("/x", "nonexistent_msgs/msg/Foo")


def test_cli_errors_are_one_line(tmp_path, capsys):
    from gyrocompass_sim.cli import main

    folder = tmp_path / "notabag"
    folder.mkdir()
    assert main(["play", str(folder)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("gyrocompass-sim play: error:") and str(folder) in err[0]

    bag = tmp_path / "there"
    write_sample_bag(bag, n=1)
    assert main(["record", str(bag), "--topics", "fix"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "exists already" in err[0]
    assert main(["record", str(tmp_path / "new"), "--topics", "fix:no_such_msgs/msg/X"]) == 2
    assert "not available" in capsys.readouterr().err
    assert not (tmp_path / "new").exists()


@pytest.mark.parametrize("compression", ["none", "zstd"])
def test_lean_append_writes_what_rosbags_writer_writes(tmp_path, compression):
    """BagWriter appends Message records itself (one struct.pack); rosbags' own Writer.write is the
    reference: the same messages, channels, log times and summary statistics, read back by the
    independent ``mcap`` reader, over several chunks (a 1 MiB chunk closes itself)."""
    from mcap.reader import make_reader
    from rosbags.rosbag2 import StoragePlugin, Writer

    from gyrocompass_sim.bag.bagio import ros_typestore

    messages = [
        ("/fix" if i % 3 else "/heading/deviation", 1_000 + 37 * i, bytes([i % 251]) * (i % 900 + 1))
        for i in range(6000)
    ]
    types = {"/fix": "sensor_msgs/msg/NavSatFix", "/heading/deviation": "geometry_msgs/msg/Vector3Stamped"}
    ours = tmp_path / "ours"
    with BagWriter(ours, compression=compression) as bag:
        for topic, msgtype in types.items():
            bag.add_topic(topic, msgtype)
        for topic, stamp, data in messages:
            bag.write(topic, stamp, data)
    reference = tmp_path / "reference"
    writer = Writer(reference, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    connections = {
        topic: writer.add_connection(topic, msgtype, typestore=ros_typestore())
        for topic, msgtype in types.items()
    }
    for topic, stamp, data in messages:
        writer.write(connections[topic], stamp, data)
    writer.close()

    def content(folder: Path):
        (mcap,) = folder.glob("*.mcap")
        with mcap.open("rb") as stream:
            reader = make_reader(stream)
            stats = reader.get_summary().statistics
            rows = [(c.topic, m.log_time, m.publish_time, m.data) for _, c, m in reader.iter_messages()]
        return rows, stats.message_count, dict(stats.channel_message_counts), stats.message_start_time

    rows, count, per_channel, start = content(ours)
    assert (rows, count, per_channel, start) == content(reference)
    assert rows == [(topic, stamp, stamp, data) for topic, stamp, data in messages]
    mine, theirs = bag_info(ours), bag_info(reference)  # metadata.yaml
    assert (mine.start_ns, mine.end_ns, mine.message_count) == (theirs.start_ns, theirs.end_ns, 6000)


@pytest.mark.parametrize("compression", ["none", "zstd", "lz4"])
@pytest.mark.parametrize("split", [False, True])
def test_lean_chunks_are_the_bytes_rosbags_closes(tmp_path, monkeypatch, compression, split):
    """BagWriter closes chunks itself (bagio._close_chunk); with rosbags' own McapWriter.close_chunk in
    its place, every .mcap file of the same writes is the same, byte for byte, and so is metadata.yaml
    (chunks close on size only here: the wall-clock interval is an hour)."""
    from gyrocompass_sim.bag import bagio

    noise = random.Random(7)  # incompressible payloads: the split files fill at the same pace compressed
    messages = [
        ("/fix" if i % 3 else "heading/deviation", 1_000 + 37 * i - 5 * (i % 7), noise.randbytes(i % 400 + 1))
        for i in range(5000)
    ]
    options = {"compression": compression, "chunk_size": 64 * 1024, "chunk_interval": 3600.0}
    if split:
        options["max_size"] = 300 * 1024

    def write(path: Path) -> None:
        with BagWriter(path, **options) as bag:
            bag.add_topic("/fix", "sensor_msgs/msg/NavSatFix")
            bag.add_topic("heading/deviation", "geometry_msgs/msg/Vector3Stamped")
            for topic, stamp, data in messages:
                bag.write(topic, stamp, data)
            assert bag.message_count == len(messages) and bag.counts["/fix"] == 3333

    write(tmp_path / "ours" / "bag")
    monkeypatch.setattr(bagio, "_close_chunk", lambda storage: storage.close_chunk())
    write(tmp_path / "ref" / "bag")
    ours, ref = tmp_path / "ours" / "bag", tmp_path / "ref" / "bag"
    names = sorted(p.name for p in ours.iterdir())
    assert names == sorted(p.name for p in ref.iterdir())
    assert len(names) > 2 if split else len(names) == 2
    for name in names:
        assert (ours / name).read_bytes() == (ref / name).read_bytes(), name
    assert [m.data for m in read_bag(ours)] == [m.data for m in read_bag(ref)]


def _rosbags_messages(path: Path, topics=None) -> list:
    """The messages of a bag as rosbags' own AnyReader yields them (the reference of the fast path)."""
    from rosbags.highlevel import AnyReader

    with AnyReader([path]) as reader:
        wanted = [c for c in reader.connections if topics is None or c.topic in topics]
        return [(c.topic, c.msgtype, t, bytes(d)) for c, t, d in reader.messages(connections=wanted)]


_TYPES = {
    "/fix": "sensor_msgs/msg/NavSatFix",
    "/vel": "geometry_msgs/msg/TwistStamped",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
}


def _write_ours(path: Path, messages, flush_every: int = 0, **options) -> None:
    with BagWriter(path, chunk_interval=3600.0, **options) as bag:
        for topic, msgtype in _TYPES.items():
            bag.add_topic(topic, msgtype)
        for k, (topic, stamp, data) in enumerate(messages):
            bag.write(topic, stamp, data)
            if flush_every and k % flush_every == flush_every - 1:
                bag.flush()


@pytest.mark.parametrize("compression", ["none", "zstd", "lz4"])
@pytest.mark.parametrize("order", ["sorted", "ties", "shuffled-in-chunks", "overlapping"])
@pytest.mark.parametrize("split", [False, True])
def test_fast_read_is_rosbags_reading(tmp_path, compression, order, split):
    """read_bag reads closed MCAP chunks itself: the same messages in the same order as rosbags' reader,
    whatever the chunk compression, equal timestamps (within and across chunks), messages out of order
    inside chunks, chunks overlapping in time (rosbags' own reader then), split files, topic filters."""
    from gyrocompass_sim.bag import bagio

    rng = random.Random(hash((compression, order, split)) & 0xFFFF)
    stamps = [10_000 + 1000 * (i // 3 if order == "ties" else i) for i in range(4000)]
    if order == "shuffled-in-chunks":
        for k in range(0, len(stamps), 50):
            block = stamps[k : k + 50]
            rng.shuffle(block)
            stamps[k : k + 50] = block
    if order == "overlapping":
        stamps = [s + rng.randrange(-200_000, 200_000) for s in stamps]
    topics = ("/fix", "/vel", "/diagnostics")
    messages = [
        (topics[i % 3], max(0, s), rng.randbytes(rng.randrange(1, 300))) for i, s in enumerate(stamps)
    ]
    bag = tmp_path / "bag"
    options = {"compression": compression, "chunk_size": 16 * 1024}
    if split:
        options["max_size"] = 200 * 1024
    _write_ours(bag, messages, 50 if order == "shuffled-in-chunks" else 0, **options)
    assert len(list(bag.glob("*.mcap"))) > 1 if split else True
    chunked = []
    real = bagio._chunk_messages

    def spy(*args):
        chunked.append(1)
        return real(*args)

    bagio._chunk_messages = spy
    try:
        for wanted in (None, ["/fix", "/diagnostics"], ["vel"]):
            names = None if wanted is None else [bagio.fully_qualified(t) for t in wanted]
            got = [tuple(m) for m in read_bag(bag, topics=wanted)]
            assert got == _rosbags_messages(bag, names)
            assert len(got) == (len(messages) if wanted is None else sum(t in names for t, _, _ in messages))
    finally:
        bagio._chunk_messages = real
    assert bool(chunked) == (order != "overlapping")  # which reader read them


@pytest.mark.parametrize("storage", ["none", "zstd"])
def test_fast_read_of_bags_rosbags_wrote(tmp_path, storage):
    """Bags written by rosbags' own Writer (1 MiB chunks, zstd storage compression or none) read the same."""
    from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer

    from gyrocompass_sim.bag.bagio import ros_typestore

    rng = random.Random(3)
    path = tmp_path / "rosbags"
    writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    if storage == "zstd":
        writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    writer.open()
    fix = writer.add_connection("/fix", "sensor_msgs/msg/NavSatFix", typestore=ros_typestore())
    vel = writer.add_connection("/vel", "geometry_msgs/msg/TwistStamped", typestore=ros_typestore())
    for i in range(6000):
        writer.write(fix if i % 2 else vel, 5_000 + 100 * (i // 2), rng.randbytes(rng.randrange(1, 600)))
    writer.close()
    assert [tuple(m) for m in read_bag(path)] == _rosbags_messages(path)
    (mcap,) = path.glob("*.mcap")
    assert [tuple(m) for m in read_bag(mcap, topics=["vel"])] == _rosbags_messages(mcap, ["/vel"])
