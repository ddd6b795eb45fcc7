"""replay's I/O (its own MCAP reading and writing, the CDR codec, the diagnostics encoder) against an
independent replay: rosbags' reader, rclpy message objects through CompassPipeline.on_fix/on_vel/tick,
and rosbags' reader again on the output bag. Every message of the output must be there, at its time,
with the fields rclpy decodes, and the copied inputs byte for byte."""

from __future__ import annotations

import os

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ["ROS_DOMAIN_ID"] = "62"  # no DDS traffic here; a domain of its own all the same

import pytest

pytest.importorskip("rclpy")

from rclpy.serialization import deserialize_message  # noqa: E402
from rosbags.highlevel import AnyReader  # noqa: E402

from gyrocompass_sim.bag.bagio import fully_qualified, message_class  # noqa: E402
from gyrocompass_sim.bag.generate import write_inputs  # noqa: E402
from gyrocompass_sim.bag.replay import replay  # noqa: E402
from gyrocompass_sim.rosmsg.pipeline import CompassPipeline  # noqa: E402
from gyrocompass_sim.sensor.config import PipelineConfig  # noqa: E402
from gyrocompass_sim.sensor.samples import NS  # noqa: E402
from gyrocompass_sim.sensor.ticker import GridTicker  # noqa: E402


def _rosbags_read(path):
    with AnyReader([path]) as reader:
        return [(c.topic, c.msgtype, t, bytes(d)) for c, t, d in reader.messages()]


def _reference_replay(bag, config: PipelineConfig) -> dict:
    """What replay must write, from message objects: {(topic, time): message or input bytes}."""
    from geometry_msgs.msg import TwistStamped
    from sensor_msgs.msg import NavSatFix

    pipeline = CompassPipeline(config)
    inputs = [m for m in _rosbags_read(bag) if m[0] in ("/fix", "/vel")]
    ticker = GridTicker(int(round(NS / config.rate_hz)))
    ticker.start_at(inputs[0][2])
    expected: dict = {}

    def tick(until: int, inclusive: bool) -> None:
        for when in ticker.due(until, inclusive)[0]:
            for topic, msg in pipeline.tick(when):
                expected[(fully_qualified(topic), when)] = msg

    for topic, _, stamp, data in inputs:
        tick(stamp, False)
        if topic == "/fix":
            pipeline.on_fix(deserialize_message(data, NavSatFix), stamp)
        else:
            pipeline.on_vel(deserialize_message(data, TwistStamped), stamp)
        expected[(topic, stamp)] = data
    tick(inputs[-1][2], True)
    return expected


@pytest.mark.parametrize("rate_hz", [10.0, 3.0])
def test_replay_writes_what_an_independent_replay_gives(tmp_path, rate_hz):
    bag = tmp_path / "inputs"
    write_inputs(bag, {"scenario": "course-change", "start_time_s": 20.0}, 90.0, 10.0)
    config = PipelineConfig(rate_hz=rate_hz)
    stats = replay(bag, tmp_path / "out", config)
    expected = _reference_replay(bag, config)
    written = _rosbags_read(tmp_path / "out")
    assert len(written) == len(expected) == stats.inputs + stats.outputs
    diagnostics = 0
    for topic, msgtype, stamp, data in written:
        want = expected[(topic, stamp)]
        if isinstance(want, bytes):  # a copied input
            assert data == want
        else:
            assert deserialize_message(data, message_class(msgtype)) == want, (topic, stamp)
            diagnostics += topic == "/diagnostics"
    assert diagnostics > 50  # about one a second, all compared
    times = [stamp for _, _, stamp, _ in written]
    assert times == sorted(times)
