"""The struct-based CDR codec (rosmsg/cdr.py) against two independent serialisers: rclpy's (the one the
node's publishers use) and rosbags' (which also writes big-endian CDR), both ways, over random values
and every frame_id length modulo 8 (the alignment of the doubles after the header)."""

import math
import os

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ["ROS_DOMAIN_ID"] = "61"  # no DDS traffic here; a domain of its own all the same

import pytest

pytest.importorskip("rclpy")

from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from sensor_msgs.msg import Imu  # noqa: E402

from gyrocompass_sim.bag.bagio import ros_typestore  # noqa: E402
from gyrocompass_sim.core import resolve  # noqa: E402
from gyrocompass_sim.rosmsg import cdr  # noqa: E402
from gyrocompass_sim.rosmsg.contract import (  # noqa: E402
    deviation_message,
    fix_message,
    heading_messages,
    heading_payloads,
    imu_bytes,
    imu_message,
    odom_message,
    parse_fix,
    parse_fix_bytes,
    parse_odom,
    parse_odom_bytes,
    parse_vel,
    parse_vel_bytes,
    vel_message,
)
from gyrocompass_sim.sensor.compass import HeadingOutput  # noqa: E402
from gyrocompass_sim.sensor.samples import NS  # noqa: E402

finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
angles = st.floats(-10.0, 10.0)
frames = st.text(alphabet="abcdefgh_/", min_size=0, max_size=17)
stamps = st.integers(0, 2**31 * NS - 1)
_LE = b"\x00\x01\x00\x00"


def _fields(msg) -> list:
    """Every field of an Imu, flattened (the comparison of two decodings)."""
    return [
        msg.header.stamp.sec,
        msg.header.stamp.nanosec,
        msg.header.frame_id,
        msg.orientation.x,
        msg.orientation.y,
        msg.orientation.z,
        msg.orientation.w,
        *msg.orientation_covariance,
        msg.angular_velocity.x,
        msg.angular_velocity.y,
        msg.angular_velocity.z,
        *msg.angular_velocity_covariance,
        msg.linear_acceleration.x,
        msg.linear_acceleration.y,
        msg.linear_acceleration.z,
        *msg.linear_acceleration_covariance,
    ]


@settings(max_examples=200, deadline=None)
@given(stamps, frames, angles, finite, st.floats(0.0, 1e6))
def test_imu_bytes_decode_like_the_message(stamp, frame, heading, rate, variance):
    data = imu_bytes(stamp, frame, heading, rate, variance)
    reference = serialize_message(imu_message(stamp, frame, heading, rate, variance))
    assert len(data) == len(reference)
    assert _fields(deserialize_message(data, Imu)) == _fields(
        imu_message(stamp, frame, heading, rate, variance)
    )


@settings(max_examples=100, deadline=None)
@given(stamps, frames, finite, finite, finite)
def test_vector3_stamped_against_rclpy(stamp, frame, x, y, z):
    from geometry_msgs.msg import Vector3Stamped

    data = cdr.encode_vector3_stamped(stamp, frame, x, y, z)
    msg = deserialize_message(data, Vector3Stamped)
    assert (msg.header.stamp.sec * NS + msg.header.stamp.nanosec, msg.header.frame_id) == (stamp, frame)
    assert (msg.vector.x, msg.vector.y, msg.vector.z) == (x, y, z)
    assert len(data) == len(serialize_message(deviation_message(stamp, frame, x, y, z)))


@settings(max_examples=200, deadline=None)
@given(stamps, frames, st.floats(-1.5, 1.5), st.integers(-1, 2))
def test_navsatfix_decodes_like_rclpy(stamp, frame, latitude, status):
    msg = fix_message(stamp, latitude, 0.3, status=status, frame_id=frame)
    assert cdr.decode_navsatfix(serialize_message(msg)) == (stamp, msg.latitude, status)


@settings(max_examples=200, deadline=None)
@given(stamps, frames, finite, finite)
def test_twist_stamped_decodes_like_rclpy(stamp, frame, v_east, v_north):
    data = serialize_message(vel_message(stamp, v_east, v_north, frame_id=frame))
    assert cdr.decode_twist_stamped(data) == (stamp, v_east, v_north)


@settings(max_examples=200, deadline=None)
@given(stamps, frames, frames, angles, st.floats(-30, 30), st.floats(-30, 30), st.floats(-1, 1))
def test_odometry_decodes_like_rclpy(stamp, frame, child, heading, v_east, v_north, rate):
    msg = odom_message(stamp, heading, v_east, v_north, rate, 5.0, -7.0, frame_id=frame, child_frame_id=child)
    q = msg.pose.pose.orientation
    expected = (stamp, (q.x, q.y, q.z, q.w), msg.twist.twist.linear.x, msg.twist.twist.linear.y, -rate)
    assert cdr.decode_odometry(serialize_message(msg)) == expected


@pytest.mark.parametrize("little_endian", [True, False])
def test_both_byte_orders_from_rosbags(little_endian):
    """rosbags' serialiser (a third implementation) in both byte orders."""
    store = ros_typestore()
    Header = store.types["std_msgs/msg/Header"]
    Time = store.types["builtin_interfaces/msg/Time"]
    Vector3 = store.types["geometry_msgs/msg/Vector3"]
    Twist = store.types["geometry_msgs/msg/Twist"]
    TwistStamped = store.types["geometry_msgs/msg/TwistStamped"]
    NavSatFix = store.types["sensor_msgs/msg/NavSatFix"]
    NavSatStatus = store.types["sensor_msgs/msg/NavSatStatus"]
    import numpy as np

    header = Header(stamp=Time(sec=12, nanosec=345), frame_id="gps_link")
    twist = TwistStamped(
        header=header,
        twist=Twist(linear=Vector3(x=1.5, y=-2.25, z=0.0), angular=Vector3(x=0.0, y=0.0, z=0.0)),
    )
    data = store.serialize_cdr(twist, "geometry_msgs/msg/TwistStamped", little_endian=little_endian)
    assert cdr.decode_twist_stamped(bytes(data)) == (12 * NS + 345, 1.5, -2.25)
    fix = NavSatFix(
        header=header,
        status=NavSatStatus(status=2, service=1),
        latitude=61.25,
        longitude=5.0,
        altitude=3.0,
        position_covariance=np.zeros(9),
        position_covariance_type=0,
    )
    data = store.serialize_cdr(fix, "sensor_msgs/msg/NavSatFix", little_endian=little_endian)
    assert cdr.decode_navsatfix(bytes(data)) == (12 * NS + 345, 61.25, 2)


def test_parsers_from_bytes_give_the_same_samples():
    params = resolve("roitenberg1964", math.radians(60.0))
    fix = fix_message(5 * NS + 7, math.radians(60.0), frame_id="g")
    vel = vel_message(5 * NS + 9, 3.0, -4.0)
    odom = odom_message(5 * NS + 11, 1.0, 3.0, -4.0, 0.01)
    receive = 6 * NS
    assert parse_fix_bytes(serialize_message(fix), receive, params) == parse_fix(fix, receive, params)
    assert parse_vel_bytes(serialize_message(vel), receive) == parse_vel(vel, receive)
    for frame in ("body", "world"):
        assert parse_odom_bytes(serialize_message(odom), receive, frame) == parse_odom(odom, receive, frame)


def test_heading_payloads_are_the_heading_messages():
    out = HeadingOutput(
        stamp_ns=3 * NS + 1, heading=5.5, rate_of_turn=0.01, true_heading=5.49, true_rate=0.011,
        variance=2e-6, valid=True, alpha=0.01, beta=1e-5, gamma=2e-5, delta=0.1, alpha_star=0.009,
        delta_star=0.1, x1=0.001, total_deviation=0.01, correction=0.0, latitude=1.0, state="settled",
        supported=True, state_time_ns=NS,
    )  # fmt: skip
    for publish_true in (False, True):
        payloads = heading_payloads(out, "gyro", publish_true)
        messages = heading_messages(out, "gyro", publish_true)
        assert [topic for topic, _ in payloads] == [topic for topic, _ in messages]
        for (_, data), (_, msg) in zip(payloads, messages, strict=True):
            assert deserialize_message(data, type(msg)) == msg


@pytest.mark.parametrize(
    "data",
    [
        b"",
        b"\x00\x01",
        b"\x07\x01\x00\x00" + bytes(60),
        b"\x00\x01\x00\x00" + bytes(6),
        b"\x00\x01\x00\x00" + bytes(11),
    ],
)
def test_malformed_bytes_raise_cdr_error(data):
    for decode in (cdr.decode_navsatfix, cdr.decode_twist_stamped, cdr.decode_odometry):
        with pytest.raises(cdr.CdrError):
            decode(data)


def test_truncated_messages_raise_cdr_error():
    full = serialize_message(odom_message(NS, 1.0, 2.0, 3.0))
    for size in (8, 20, len(full) // 2, len(full) - 8):
        with pytest.raises(cdr.CdrError):
            cdr.decode_odometry(full[:size])
    fix = serialize_message(fix_message(NS, 1.0))
    with pytest.raises(cdr.CdrError):
        cdr.decode_navsatfix(fix[:30])


# ROS strings end at a NUL; lone surrogates have no UTF-8 form (test_unencodable_text_is_replaced)
texts = st.text(st.characters(blacklist_characters="\x00", blacklist_categories=("Cs",)), max_size=30)


@settings(max_examples=100, deadline=None)
@given(
    stamps,
    st.lists(
        st.tuples(
            st.integers(0, 3),
            texts,
            texts,
            texts,
            st.lists(st.tuples(texts, texts), max_size=6),
        ),
        max_size=3,
    ),
)
def test_diagnostic_array_against_rclpy(stamp, statuses):
    """Strings of every length modulo 4 (the alignment of the next length), non-ASCII text included."""
    from diagnostic_msgs.msg import DiagnosticArray

    msg = deserialize_message(cdr.encode_diagnostic_array(stamp, "", statuses), DiagnosticArray)
    assert msg.header.stamp.sec * NS + msg.header.stamp.nanosec == stamp
    got = [
        (s.level[0], s.name, s.message, s.hardware_id, [(kv.key, kv.value) for kv in s.values])
        for s in msg.status
    ]
    assert got == statuses


def test_diagnostics_bytes_are_the_diagnostics_message():
    from diagnostic_msgs.msg import DiagnosticArray

    from gyrocompass_sim.rosmsg.contract import add_key_values, diagnostics_bytes, diagnostics_message
    from gyrocompass_sim.rosmsg.pipeline import CompassPipeline

    pipeline = CompassPipeline()
    pipeline.on_fix(fix_message(NS, math.radians(60.0)), NS)
    pipeline.on_vel(vel_message(NS, 3.0, 4.0), NS)
    status = pipeline.sensor.status(2 * NS)
    extra = {"node_ticks": "17", "bag_path": "/tmp/ä"}
    expected = diagnostics_message(status)
    add_key_values(expected, extra)
    assert deserialize_message(diagnostics_bytes(status, extra), DiagnosticArray) == expected


def test_unencodable_text_is_replaced_not_raised():
    """A lone surrogate (e.g. a bag path decoded with surrogateescape) in a diagnostics value or a frame id:
    the message still encodes, with '?' in its place, and decodes with rclpy."""
    from diagnostic_msgs.msg import DiagnosticArray

    data = cdr.encode_diagnostic_array(
        NS, "x\ud800", [(1, "n", "m\x00!", "h", [("bag_path", "/tmp/\udcff.bag")])]
    )
    msg = deserialize_message(data, DiagnosticArray)
    assert msg.header.frame_id == "x?"
    assert (msg.status[0].message, msg.status[0].values[0].value) == ("m!", "/tmp/?.bag")
    imu = deserialize_message(imu_bytes(NS, "g\udcff", 1.0, 0.0, 1e-4), Imu)
    assert imu.header.frame_id == "g?"


# -- byte for byte: the encoders write what rosbags writes ----------------------------------------------
# (rclpy's serialisation leaves the alignment padding uninitialised, rosbags writes zeros as cdr.py does)
any_floats = st.floats(width=64)  # NaN and infinities included
any_frames = st.text(st.characters(blacklist_characters="\x00", blacklist_categories=("Cs",)), max_size=19)


def _rosbags_value(store, node, value):
    import numpy as np

    kind, spec = node
    if kind == 1:  # a base type
        if spec[0] == "byte":
            return value[0] if isinstance(value, bytes) else int(value)
        return value
    if kind == 2:  # a message
        return _rosbags_message(store, spec, value)
    (element, _size) = spec
    if element[0] == 1 and element[1][0] != "string":
        return np.asarray(list(value), dtype=element[1][0])
    return [_rosbags_value(store, element, v) for v in value]


def _rosbags_message(store, msgtype, msg):
    fields = store.fielddefs[msgtype][1]
    return store.types[msgtype](**{n: _rosbags_value(store, node, getattr(msg, n)) for n, node in fields})


def rosbags_bytes(msg) -> bytes:
    """rosbags' little-endian CDR of an rclpy message (converted field by field)."""
    store = ros_typestore()
    msgtype = f"{type(msg).__module__.split('.')[0]}/msg/{type(msg).__name__}"
    return bytes(store.serialize_cdr(_rosbags_message(store, msgtype, msg), msgtype, little_endian=True))


@settings(max_examples=300, deadline=None)
@given(stamps, any_frames, finite, any_floats, any_floats)
def test_imu_bytes_are_rosbags_bytes(stamp, frame, heading, rate, variance):
    """imu_bytes (constant fields packed once per frame_id) is rosbags' serialisation of imu_message."""
    assert imu_bytes(stamp, frame, heading, rate, variance) == rosbags_bytes(
        imu_message(stamp, frame, heading, rate, variance)
    )


@settings(max_examples=300, deadline=None)
@given(stamps, any_frames, any_floats, any_floats, any_floats)
def test_vector3_stamped_is_rosbags_bytes(stamp, frame, x, y, z):
    assert cdr.encode_vector3_stamped(stamp, frame, x, y, z) == rosbags_bytes(
        deviation_message(stamp, frame, x, y, z)
    )


@settings(max_examples=100, deadline=None)
@given(stamps, any_frames, finite, any_floats, any_floats, st.floats(-10.0, 10.0), st.floats(-1.0, 1.0))
def test_heading_payloads_are_rosbags_bytes(stamp, frame, heading, rate, variance, true_heading, true_rate):
    out = HeadingOutput(
        stamp_ns=stamp, heading=heading, rate_of_turn=rate, true_heading=true_heading, true_rate=true_rate,
        variance=variance, valid=True, alpha=0.01, beta=1e-5, gamma=2e-5, delta=0.1, alpha_star=rate,
        delta_star=0.1, x1=variance, total_deviation=heading, correction=0.0, latitude=1.0, state="settled",
        supported=True, state_time_ns=NS,
    )  # fmt: skip
    for publish_true in (False, True):
        payloads = heading_payloads(out, frame, publish_true)
        expected = [(t, rosbags_bytes(m)) for t, m in heading_messages(out, frame, publish_true)]
        assert payloads == expected


@settings(max_examples=150, deadline=None)
@given(
    stamps,
    texts,
    st.lists(
        st.tuples(st.integers(0, 3), texts, texts, texts, st.lists(st.tuples(texts, texts), max_size=8)),
        max_size=3,
    ),
)
def test_diagnostic_array_is_rosbags_bytes(stamp, frame, statuses):
    """encode_diagnostic_array (keys encoded once, per alignment) is rosbags' serialisation, byte for byte,
    for strings of every length modulo 4, repeated keys (cached) and non-ASCII text."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    msg = DiagnosticArray()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, NS)
    msg.header.frame_id = frame
    for level, name, message, hardware_id, values in statuses:
        entry = DiagnosticStatus(level=bytes([level]), name=name, message=message, hardware_id=hardware_id)
        entry.values = [KeyValue(key=k, value=v) for k, v in values]
        msg.status.append(entry)
    for _ in range(2):  # the second time from the caches
        assert cdr.encode_diagnostic_array(stamp, frame, statuses) == rosbags_bytes(msg)


def test_diagnostics_bytes_are_rosbags_bytes_along_a_run():
    """The diagnostics of a pipeline run, every status of 60 s at 10 Hz, against rosbags' serialisation."""
    from gyrocompass_sim.rosmsg.contract import diagnostics_bytes, diagnostics_message
    from gyrocompass_sim.rosmsg.pipeline import CompassPipeline

    pipeline = CompassPipeline()
    count = 0
    for k in range(600):
        now = 100 * NS + k * NS // 10
        pipeline.on_fix(fix_message(now, math.radians(60.0)), now)
        pipeline.on_vel(vel_message(now, 3.0, 4.0 + 1e-3 * k), now)
        status = pipeline.tick_payloads(now)[1]
        if status is not None:
            count += 1
            assert diagnostics_bytes(status) == rosbags_bytes(diagnostics_message(status))
    assert count >= 50


@settings(max_examples=300, deadline=None)
@given(stamps, frames, st.floats(-90.0, 90.0), st.integers(-1, 2), st.integers(0, 140), st.binary(max_size=8))
def test_short_decode_paths_agree_with_the_checked_ones(stamp, frame, latitude, status, cut, junk):
    """decode_navsatfix/decode_twist_stamped take a short path for complete little-endian messages: on
    rclpy's bytes, cut anywhere or with bytes appended, they give what the checked path gives, or the
    same CdrError."""
    fix = serialize_message(fix_message(stamp, math.radians(latitude), status=status, frame_id=frame))
    vel = serialize_message(vel_message(stamp, latitude, -latitude, frame_id=frame))
    for data, fast, checked in (
        (fix, cdr.decode_navsatfix, cdr._decode_navsatfix),
        (vel, cdr.decode_twist_stamped, cdr._decode_twist_stamped),
    ):
        for variant in (data, data[:cut], data + junk, memoryview(data)):
            try:
                expected = checked(variant)
            except cdr.CdrError as error:
                with pytest.raises(cdr.CdrError, match=str(error).replace("(", r"\(").replace(")", r"\)")):
                    fast(variant)
            else:
                assert fast(variant) == expected
