"""Offline bag work: replay determinism, compare against theory on the sample bags, failing checks,
random-torque sets against (6.9), and clear errors on corrupted bags."""

import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rclpy")

from gyrocompass_sim.bag.bagio import BagWriter, deserialize, read_bag  # noqa: E402
from gyrocompass_sim.bag.compare import compare, load, write_report  # noqa: E402
from gyrocompass_sim.bag.generate import write_inputs  # noqa: E402
from gyrocompass_sim.bag.replay import replay  # noqa: E402
from gyrocompass_sim.core import fixed_foundation, roitenberg1964  # noqa: E402
from gyrocompass_sim.sensor.config import PipelineConfig  # noqa: E402

BAGS = Path(__file__).resolve().parent.parent / "bags"
SAMPLE_BAGS = [
    "circulation_60",
    "circulation_70",
    "circulation_80",
    "fixed_foundation_60",
    "space_circulation_60",
    "settle_60",
]


def cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "gyrocompass_sim.cli", *args], capture_output=True, text=True, timeout=300
    )


def fields(message):
    """A message's content, independent of CDR padding bytes."""
    msg = deserialize(message)
    return message.topic, message.timestamp_ns, repr(msg)


@pytest.mark.parametrize("name", SAMPLE_BAGS)
def test_compare_passes_on_each_sample_bag(name, tmp_path):
    result = cli("compare", str(BAGS / name), "--report", str(tmp_path / "report"))
    assert result.returncode == 0, result.stdout + result.stderr
    assert (tmp_path / "report" / "report.md").is_file()
    assert (tmp_path / "report" / "summary.json").is_file()
    assert list((tmp_path / "report").glob("*.png"))


def test_sample_bags_hold_the_documented_topics():
    for name in SAMPLE_BAGS:
        topics = {m.topic for m in read_bag(BAGS / name)}
        assert {"/fix", "/vel", "/heading", "/heading/deviation", "/diagnostics"} <= topics, name


def test_compare_fails_when_the_recording_disagrees_with_theory(tmp_path):
    """The same recording judged as a space compass: ballistic deviation and (3.8) must fail (exit 1)."""
    result = cli(
        "compare", str(BAGS / "circulation_60"), "--report", str(tmp_path / "r"), "--compass", "space"
    )
    assert result.returncode == 1, result.stdout + result.stderr
    assert "FAIL" in result.stdout


@pytest.fixture(scope="module")
def short_inputs(tmp_path_factory):
    path = tmp_path_factory.mktemp("inputs") / "circ"
    write_inputs(path, {"latitude_deg": 70.0}, 300.0, 5.0)
    return path


def test_replay_is_deterministic_and_seeded(short_inputs, tmp_path):
    config = PipelineConfig.from_mapping(
        {"start": "zero", "torque_psd": [0.0, 0.0, 1e-5, 0.0], "seed": 3, "rate_hz": 2.0}
    )
    replay(short_inputs, tmp_path / "a", config)
    replay(short_inputs, tmp_path / "b", config)
    replay(short_inputs, tmp_path / "c", config.replace(seed=4))
    a = [fields(m) for m in read_bag(tmp_path / "a")]
    b = [fields(m) for m in read_bag(tmp_path / "b")]
    c = [fields(m) for m in read_bag(tmp_path / "c")]
    assert a == b
    assert len(a) == len(c) and a != c
    assert {t for t, _, _ in a} >= {"/fix", "/vel", "/heading", "/heading/deviation", "/diagnostics"}


def test_replay_output_matches_compare_resimulation(short_inputs, tmp_path):
    """A replayed bag passes compare: the pipeline agrees with an independent re-simulation."""
    replay(
        short_inputs,
        tmp_path / "out",
        PipelineConfig.from_mapping({"start": "zero", "design_latitude_deg": 70.0}),
    )
    report = compare([tmp_path / "out"])
    assert report.passed, [(c.name, c.value, c.tolerance) for c in report.checks]
    x1 = load(tmp_path / "out").ballistic
    assert np.max(np.abs(x1)) > 1e-3  # the check is not vacuous: x1 reaches arcminutes


def test_replay_refuses_to_overwrite_and_reports_wrong_types(short_inputs, tmp_path):
    existing = tmp_path / "exists"
    existing.mkdir()
    result = cli("replay", str(short_inputs), "--output", str(existing))
    assert result.returncode == 2 and "exists" in result.stderr
    wrong = tmp_path / "wrong"
    with BagWriter(wrong) as writer:  # 'vel' carrying an Imu
        from sensor_msgs.msg import Imu

        writer.write_message("fix", 1, __import__("sensor_msgs.msg", fromlist=["NavSatFix"]).NavSatFix())
        writer.write_message("vel", 1, Imu())
    for command in (
        ["replay", str(wrong), "--output", str(tmp_path / "o")],
        ["compare", str(wrong), "--report", str(tmp_path / "r")],
    ):
        result = cli(*command)
        assert result.returncode == 2, result.stderr
        lines = [line for line in result.stderr.splitlines() if "[WARN]" not in line]
        assert len(lines) == 1 and "vel" in lines[0]


def test_truncated_bag_gives_one_line_error(tmp_path):
    """Truncated before its first complete chunk (a longer one is recovered: test_bag_reliability.py)."""
    bag = tmp_path / "truncated"
    shutil.copytree(BAGS / "circulation_60", bag)
    mcap = next(bag.glob("*.mcap"))
    data = mcap.read_bytes()
    mcap.write_bytes(data[:4096])
    result = cli("compare", str(bag), "--report", str(tmp_path / "r"))
    assert result.returncode == 2
    lines = [line for line in result.stderr.splitlines() if "[WARN]" not in line]
    assert len(lines) == 1 and str(bag) in lines[0]


def test_random_torque_set_against_6_9(tmp_path):
    """Bags at rest with white-noise M_z and different seeds: their spread matches (6.9); a wrong
    intensity (×4) is detected."""
    inputs = tmp_path / "rest"
    write_inputs(inputs, {"latitude_deg": 60.0, "speed_mps": 0.0, "scenario": "steady"}, 2400.0, 0.5)
    psd = 1e-6
    bags = []
    for seed in range(40):
        config = PipelineConfig.from_mapping(
            {
                "start": "zero",
                "torque_psd": [0.0, 0.0, psd, 0.0],
                "damping": "none",  # (6.9) is the undamped theory
                "seed": seed,
                "rate_hz": 0.1,
                "accel_window_s": 10.0,
                "input_timeout_s": 20.0,
            }
        )
        replay(inputs, tmp_path / f"s{seed}", config, diagnostics_period_s=60.0)
        bags.append(tmp_path / f"s{seed}")
    report = compare(bags, torque_psd_z=psd)
    assert report.kind == "random torque set"
    assert report.passed, [(c.name, c.note) for c in report.checks]
    write_report(report, tmp_path / "report")
    wrong = compare(bags, torque_psd_z=4 * psd)
    assert not wrong.passed
    # the theory column of the report is (6.9) itself
    lat = math.radians(60)
    t = report.series["variance"]["t"]
    np.testing.assert_allclose(
        report.series["variance"]["theory"],
        fixed_foundation(lat, roitenberg1964(lat)).variance(t, psd, roitenberg1964(lat)),
        rtol=1e-3,
    )


def test_settle_bag_settles_when_the_core_does_and_a_mistuned_damping_is_caught(tmp_path):
    """bags/settle_60 (damped switch-on, 30°): the recorded ISO settle time equals the core's switch-on
    within one reading; judged as the undamped compass (--compass names the preset, no damping) the
    same recording fails (it is not a free oscillation of (5.14))."""
    import json

    report = tmp_path / "settle"
    result = cli("compare", str(BAGS / "settle_60"), "--report", str(report))
    assert result.returncode == 0, result.stdout + result.stderr
    summary = json.loads((report / "summary.json").read_text())
    figures = {k: v for c in summary["checks"] for k, v in (c.get("figures") or {}).items()}
    assert 3.0 * 3600 <= figures["settle_time_recorded_s"] <= 6.0 * 3600  # IMO A.821: within 6 h
    assert abs(figures["settle_time_recorded_s"] - figures["settle_time_core_s"]) <= 1800.0
    wrong = cli(
        "compare", str(BAGS / "settle_60"), "--report", str(tmp_path / "wrong"), "--compass", "roitenberg1964"
    )
    assert wrong.returncode == 1, wrong.stdout
