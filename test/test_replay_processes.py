"""replay in two processes (the sensor in a second interpreter) against replay in one: the same bag,
byte for byte; the frames between them round-trip; a failing sensor process is reported, not hung on."""

from __future__ import annotations

import hashlib
import io
import os

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ["ROS_DOMAIN_ID"] = "63"  # no DDS traffic here; a domain of its own all the same

import pytest

pytest.importorskip("rosbags")

from gyrocompass_sim.bag import replay as replay_module  # noqa: E402
from gyrocompass_sim.bag.generate import write_inputs  # noqa: E402
from gyrocompass_sim.bag.replay import read_frame, replay, serve, write_frame  # noqa: E402
from gyrocompass_sim.sensor.config import PipelineConfig  # noqa: E402


def _digests(folder):
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir())}


@pytest.mark.parametrize(
    "options",
    [
        {},
        {"diagnostics_period_s": 5.0, "copy_inputs": False},
        {"config": {"output_time": "state", "damping": "none", "torque_psd": (0.0, 0.0, 1e-4, 0.0)}},
    ],
)
def test_two_processes_write_the_bag_of_one(tmp_path, monkeypatch, options):
    monkeypatch.setattr(replay_module, "BATCH_INPUTS", 700)  # several batches in flight, one cut short
    bag = tmp_path / "in"
    write_inputs(bag, {"scenario": "course-change", "start_time_s": 100.0}, 1500.0, 10.0)
    options = dict(options)
    config = PipelineConfig.from_mapping(options.pop("config", {}))
    outputs = {}
    for processes in (1, 2):
        (tmp_path / str(processes)).mkdir()
        out = tmp_path / str(processes) / "out"
        outputs[processes] = (replay(bag, out, config, processes=processes, **options), _digests(out))
    assert outputs[1][0].ticks > 14_000 and outputs[1][0].outputs > 28_000
    assert outputs[2] == outputs[1]


def test_processes_is_checked(tmp_path):
    with pytest.raises(ValueError, match="processes = 3"):
        replay(tmp_path / "none", tmp_path / "out", PipelineConfig(), processes=3)


def test_frames_round_trip():
    stream = io.BytesIO()
    values = [("take", [("/fix", 12, b"\x00\x01")]), ("finish", None), {"a": (1.5, None)}]
    for value in values:
        write_frame(stream, value)
    stream.seek(0)
    assert [read_frame(stream) for _ in values] == values
    with pytest.raises(EOFError):
        read_frame(stream)


def test_a_failing_sensor_process_says_why():
    requests, replies = io.BytesIO(), io.BytesIO()
    write_frame(requests, ("start", ("not a config",)))  # the loop cannot be built from this
    requests.seek(0)
    serve(requests, replies)
    replies.seek(0)
    kind, text = read_frame(replies)
    assert kind == "error" and "TypeError" in text
