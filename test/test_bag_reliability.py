"""Issue 11, the bag subcommands: ``compare``, ``replay``, ``generate``, ``record`` and bag reading give
exit status 2 and one line on bad input, check outputs before the work, never overwrite without
``--overwrite``, and a random-torque check says "not enough bags" instead of passing."""

from __future__ import annotations

import contextlib
import io
import logging
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

pytest.importorskip("rclpy")

from gyrocompass_sim.bag.bagio import bag_info  # noqa: E402
from gyrocompass_sim.bag.compare import (  # noqa: E402
    NOT_ENOUGH_BAGS,
    TOLERANCES,
    compare,
    min_bags_for_variance_check,
)
from gyrocompass_sim.bag.generate import write_inputs  # noqa: E402
from gyrocompass_sim.bag.replay import replay  # noqa: E402
from gyrocompass_sim.cli import main  # noqa: E402
from gyrocompass_sim.sensor.config import PipelineConfig  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
BAG = ROOT / "bags" / "circulation_60"


def run_main(*args: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(list(args))
        except SystemExit as stop:
            code = int(stop.code or 0)
    return code, out.getvalue(), err.getvalue()


def one_line_error(code: int, err: str, *words: str) -> str:
    lines = [line for line in err.strip().splitlines() if "[WARN]" not in line]
    assert code == 2, err
    assert len(lines) == 1 and "Traceback" not in err, err
    for word in words:
        assert word in lines[0], (word, lines[0])
    return lines[0]


# ------------------------------------------------------------------------------ item 11: compare


def test_compare_refuses_an_existing_report_unless_overwrite(tmp_path):
    report = tmp_path / "report"
    report.mkdir()
    (report / "notes.txt").write_text("mine\n")
    code, _, err = run_main("compare", str(BAG), "--report", str(report))
    one_line_error(code, err, "--report", "exists", "--overwrite")
    assert sorted(p.name for p in report.iterdir()) == ["notes.txt"]
    code, out, err = run_main("compare", str(BAG), "--report", str(report), "--overwrite")
    assert code == 0, err
    assert (report / "report.md").is_file() and (report / "notes.txt").read_text() == "mine\n"


def test_compare_report_at_a_file_or_in_an_unwritable_folder(tmp_path):
    afile = tmp_path / "afile"
    afile.write_text("x")
    code, _, err = run_main("compare", str(BAG), "--report", str(afile))
    one_line_error(code, err, "--report", "is a file")
    code, _, err = run_main("compare", str(BAG), "--report", "/proc/gyrocompass_report")
    one_line_error(code, err, "--report", "cannot write")
    code, _, err = run_main("compare", str(BAG), "--report", str(tmp_path / "a" / "b"))
    one_line_error(code, err, "--report", "does not exist")


def test_compare_fix_topic_of_the_wrong_type(tmp_path):
    code, _, err = run_main("compare", str(BAG), "--report", str(tmp_path / "r"), "--fix-topic", "vel")
    one_line_error(
        code, err, "--fix-topic vel", "geometry_msgs/msg/TwistStamped", "sensor_msgs/msg/NavSatFix"
    )


def test_compare_bad_compass_file(tmp_path):
    garbled = tmp_path / "garbled.yaml"
    garbled.write_text("compass: {preset: [\n")
    code, _, err = run_main("compare", str(BAG), "--report", str(tmp_path / "r"), "--compass", str(garbled))
    one_line_error(code, err, "garbled.yaml", "not valid YAML")
    assert not (tmp_path / "r").exists()


# ------------------------------------------------------------------------------ item 12: not enough bags


def test_minimum_number_of_bags_for_the_variance_check():
    sigmas = TOLERANCES["variance_sigmas"][0]
    n = min_bags_for_variance_check()
    assert n == 20
    assert sigmas * math.sqrt(2 / (n - 1)) < 1 <= sigmas * math.sqrt(2 / (n - 2))


@pytest.fixture(scope="module")
def torque_free_bag(tmp_path_factory):
    """A compass at rest without random torque: over copies of it the variance ratio is 0."""
    work = tmp_path_factory.mktemp("torque_free")
    inputs = work / "rest"
    write_inputs(inputs, {"latitude_deg": 60.0, "speed_mps": 0.0, "scenario": "steady"}, 1200.0, 0.5)
    config = PipelineConfig.from_mapping(
        {"start": "zero", "rate_hz": 0.1, "accel_window_s": 10.0, "input_timeout_s": 20.0}
    )
    replay(inputs, work / "bag", config, diagnostics_period_s=60.0)
    return work / "bag"


def test_two_copies_of_a_torque_free_bag_do_not_pass(torque_free_bag, tmp_path):
    bag = str(torque_free_bag)
    code, out, err = run_main("compare", bag, bag, "--torque-psd", "1e-6", "--report", str(tmp_path / "r"))
    assert code == 1, err
    assert "random torque set: NOT ENOUGH BAGS" in out and "PASSED" not in out
    assert f"{NOT_ENOUGH_BAGS}: 2 given, at least 20 needed" in out
    assert "NOT ENOUGH BAGS" in (tmp_path / "r" / "report.md").read_text()


def test_with_enough_bags_a_torque_free_set_fails(torque_free_bag):
    report = compare([torque_free_bag] * 20, torque_psd_z=1e-6)
    assert report.verdict == "FAILED"
    assert [c.passed for c in report.checks] == [False] * 4


# ---------------------------------------------------------------- item 14: generate, replay, record


@pytest.mark.parametrize(
    ("flag", "value", "words"),
    [
        ("--latitude-deg", "85", ("--latitude-deg", "85")),
        ("--initial-course-deg", "nan", ("--initial-course-deg", "nan")),
        ("--diagnostics-period-s", "nan", ("--diagnostics-period-s", "nan")),
        ("--turn-rate", "inf", ("--turn-rate",)),
    ],
)
def test_generate_refuses_inputs_that_give_no_headings(tmp_path, flag, value, words):
    out = tmp_path / "g"
    code, _, err = run_main("generate", "--output", str(out), "--duration", "60", flag, value)
    one_line_error(code, err, *words)
    assert not out.exists()


def test_generate_keeps_no_bag_without_headings(tmp_path):
    out = tmp_path / "g"  # starts inside the limit, crosses 85° within a second at 100 m/s north
    code, _, err = run_main(
        "generate", "--output", str(out), "--latitude-deg", "84.9999", "--scenario", "steady",
        "--speed", "100", "--initial-course-deg", "0", "--duration", "30",
    )  # fmt: skip
    one_line_error(code, err, "no heading")
    assert not out.exists()


def test_generate_and_replay_overwrite_only_bags(tmp_path):
    out = tmp_path / "g"
    args = ("generate", "--output", str(out), "--duration", "20", "--scenario", "steady")
    assert run_main(*args)[0] == 0
    code, _, err = run_main(*args)
    one_line_error(code, err, "exists", "--overwrite")
    code, _, err = run_main(*args, "--overwrite")
    assert code == 0, err
    notabag = tmp_path / "mine"
    notabag.mkdir()
    (notabag / "thesis.tex").write_text("x")
    code, _, err = run_main("replay", str(out), "--output", str(notabag), "--overwrite")
    one_line_error(code, err, "not a bag folder")
    assert (notabag / "thesis.tex").exists()


@pytest.mark.parametrize(
    ("content", "words"),
    [
        (None, ("cannot read",)),
        ("gyrocompass_node: [\n", ("not valid YAML",)),
        ("- 1\n- 2\n", ("got a list",)),
        (
            "gyrocompas_node:\n  ros__parameters:\n    rate_hz: 5.0\n",
            ("'gyrocompas_node'", "not gyrocompass_node"),
        ),
        ("gyrocompass_node:\n  ros__parameter:\n    rate_hz: 5.0\n", ("ros__parameters",)),
        ("gyrocompass_node:\n  ros__parameters:\n    rate_hzz: 5.0\n", ("rate_hzz",)),
        ("", ("empty",)),
    ],
)
def test_replay_params_file_errors(tmp_path, content, words):
    params = tmp_path / "params.yaml"
    if content is not None:
        params.write_text(content)
    code, _, err = run_main("replay", str(BAG), "--output", str(tmp_path / "o"), "--params-file", str(params))
    one_line_error(code, err, *words)
    assert not (tmp_path / "o").exists()


def test_replay_same_topic_for_two_inputs(tmp_path):
    code, _, err = run_main("replay", str(BAG), "--output", str(tmp_path / "o"), "--fix-topic", "vel")
    one_line_error(code, err, "/vel")


def test_record_bad_topic_name_leaves_no_bag(tmp_path):
    bag = tmp_path / "rec"
    code, _, err = run_main("record", str(bag), "--topics", "bad topic!!:std_msgs/msg/String")
    one_line_error(code, err, "bad topic!!")
    assert not bag.exists()
    code, _, err = run_main("record", str(bag), "--topics", "ok:std_msgs…")
    one_line_error(code, err, "malformed message type")
    assert not bag.exists()


def test_record_warns_about_topics_nobody_publishes(tmp_path):
    env = {
        **os.environ,
        "PYTHONPATH": str(ROOT),
        "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
        "ROS_DOMAIN_ID": "77",
    }
    bag = tmp_path / "rec"
    result = subprocess.run(
        [sys.executable, "-m", "gyrocompass_sim.cli", "record", str(bag), "--duration", "1",
         "--topics", "/nobody_here", "typed_silence:std_msgs/msg/String"],
        capture_output=True, text=True, timeout=60, env=env,
    )  # fmt: skip
    assert result.returncode == 1, result.stderr  # nothing recorded: a failure
    assert "nothing on /nobody_here, /typed_silence" in result.stdout
    warnings = [line for line in result.stderr.splitlines() if "warning" in line]
    assert len(warnings) == 2 and "/nobody_here: no publisher appeared" in warnings[0]
    assert "Traceback" not in result.stderr


# ------------------------------------------------------------------------------ item 15: truncated bags


def test_truncated_bag_with_metadata_is_recovered(tmp_path, caplog):
    bag = tmp_path / "truncated"
    shutil.copytree(BAG, bag)
    mcap = next(bag.glob("*.mcap"))
    data = mcap.read_bytes()
    mcap.write_bytes(data[: len(data) // 2])
    assert (bag / "metadata.yaml").is_file()
    with caplog.at_level(logging.WARNING, logger="gyrocompass_sim.bag"):
        info = bag_info(bag)
    assert info.recovered and 0 < info.message_count < bag_info(BAG).message_count
    assert "metadata.yaml is present" in caplog.text


@pytest.mark.parametrize("keep_metadata", [True, False])
def test_bag_truncated_to_8_bytes_is_one_clear_line(tmp_path, keep_metadata):
    bag = tmp_path / "tiny"
    shutil.copytree(BAG, bag)
    if not keep_metadata:
        (bag / "metadata.yaml").unlink()
    mcap = next(bag.glob("*.mcap"))
    mcap.write_bytes(mcap.read_bytes()[:8])
    code, _, err = run_main("compare", str(bag), "--report", str(tmp_path / "r"))
    line = one_line_error(code, err, str(bag), "8 bytes", "nothing to recover")
    assert "ord()" not in line


# ------------------------------------------------------------------------------ property-based: generate

GENERATE_FLAGS = (
    "--latitude-deg", "--speed", "--initial-course-deg", "--turn-rate", "--duration", "--input-rate-hz",
    "--diagnostics-period-s", "--rate-hz", "--design-latitude-deg", "--start-heading-error-deg",
    "--accel-window-s", "--torque-psd",
)  # fmt: skip
SPECIAL = st.sampled_from([math.nan, math.inf, -math.inf, 0.0, -1.0, 1e308, -1e308, 5e-324, 85.0, 90.0])


@settings(
    max_examples=int(os.environ.get("GYROCOMPASS_HYPOTHESIS_EXAMPLES", "30")),
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(flag=st.sampled_from(GENERATE_FLAGS), value=st.one_of(SPECIAL, st.floats(-100, 100)))
def test_generate_any_number_in_any_flag(flag, value):
    """exit 0 with a bag that has headings, or exit 2 with one line and no bag; never a traceback."""
    import tempfile

    with tempfile.TemporaryDirectory() as work:
        out = Path(work) / "g"
        args = {"--duration": "10", "--scenario": "steady"}
        if flag == "--duration" and math.isfinite(value) and value > 60:
            value = 60.0  # legitimately long, not bad input
        if flag == "--input-rate-hz" and math.isfinite(value) and value > 50:
            value = 50.0
        args[flag] = repr(value)
        argv = ["generate", "--output", str(out)]
        for key, text in args.items():
            argv += [key, text]
        code, out_text, err = run_main(*argv)
        assert "Traceback" not in err
        if code == 0:
            assert bag_info(out).topic("heading").message_count > 0
        else:
            lines = [line for line in err.strip().splitlines() if "[WARN]" not in line]
            assert code == 2 and len(lines) == 1, err
            assert not out.exists()
