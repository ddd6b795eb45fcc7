"""Issue 11, the command line: bad input gives exit status 2 and one line before any work, outputs are
never overwritten without ``--overwrite``, compass files are read strictly; and property-based tests over
the numeric flags of ``theory``, ``simulate`` and ``settle`` (exit 0 with finite output, or exit 2 with
exactly one line, never a traceback)."""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gyrocompass_sim.cli import main
from gyrocompass_sim.core.params import MAX_YAML_BYTES, ParameterError, load_yaml, resolve

ROOT = Path(__file__).resolve().parent.parent
CONFIG = ROOT / "config"


def run_main(*args: str) -> tuple[int, str, str]:
    """``gyrocompass-sim ARGS`` in this process: (exit status, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(list(args))
        except SystemExit as stop:  # argparse
            code = int(stop.code or 0)
    return code, out.getvalue(), err.getvalue()


def one_line_error(code: int, err: str, *words: str) -> str:
    lines = err.strip().splitlines()
    assert code == 2, err
    assert len(lines) == 1, err
    assert "Traceback" not in err
    for word in words:
        assert word in lines[0], (word, lines[0])
    return lines[0]


SIM = ("simulate", "--latitude-deg", "60", "--duration", "60", "--output-interval", "10")


# ------------------------------------------------------------------------------ item 10: output paths


@pytest.mark.parametrize("flag", ["--output", "--plot"])
def test_simulate_output_in_a_missing_folder_or_at_a_folder(tmp_path, flag):
    other = ["--output", str(tmp_path / "ok.csv")] if flag == "--plot" else []
    missing = tmp_path / "no" / "such" / "run.file"
    code, _, err = run_main(*SIM, *other, flag, str(missing))
    one_line_error(code, err, flag, str(missing), "does not exist")
    code, _, err = run_main(*SIM, *other, flag, str(tmp_path))
    one_line_error(code, err, flag, str(tmp_path), "folder")
    assert not (tmp_path / "ok.csv").exists()  # nothing written before the check failed


def test_simulate_refuses_an_existing_csv_unless_overwrite(tmp_path):
    csv = tmp_path / "run.csv"
    csv.write_text("keep me\n")
    code, _, err = run_main(*SIM, "--output", str(csv))
    one_line_error(code, err, "--output", "exists", "--overwrite")
    assert csv.read_text() == "keep me\n"
    code, _, err = run_main(*SIM, "--output", str(csv), "--overwrite")
    assert code == 0, err
    assert csv.read_text().startswith("t_s,")


def test_simulate_plot_checked_before_the_csv_is_written(tmp_path):
    csv = tmp_path / "run.csv"
    code, _, err = run_main(*SIM, "--output", str(csv), "--plot", str(tmp_path / "missing" / "p.png"))
    one_line_error(code, err, "--plot")
    assert not csv.exists()
    code, _, err = run_main(*SIM, "--output", str(csv), "--plot", str(csv))
    one_line_error(code, err, "--plot", "same file")


def test_unwritable_folder_is_one_line():
    # /proc refuses new files even for root (a chmod'ed folder would not stop root)
    code, _, err = run_main(*SIM, "--output", "/proc/gyrocompass_run.csv")
    one_line_error(code, err, "--output", "/proc", "cannot write")


def test_montecarlo_finds_a_bad_output_before_computing(tmp_path):
    start = time.monotonic()
    code, _, err = run_main(
        "montecarlo", "--latitude-deg", "60", "--torque-psd", "1e-6", "--runs", "200000",
        "--duration", "36000", "--output", str(tmp_path / "missing" / "var.csv"),
    )  # fmt: skip
    one_line_error(code, err, "--output", "does not exist")
    assert time.monotonic() - start < 5.0  # 200000 runs × 36000 steps would take hours
    existing = tmp_path / "var.csv"
    existing.write_text("x\n")
    code, _, err = run_main(
        "montecarlo", "--latitude-deg", "60", "--torque-psd", "1e-6", "--output", str(existing)
    )
    one_line_error(code, err, "exists")


def test_settle_uses_the_same_rule(tmp_path):
    existing = tmp_path / "s.csv"
    existing.write_text("x\n")
    args = ("settle", "--latitude-deg", "60", "--initial-error-deg", "1", "--duration", "3600")
    code, _, err = run_main(*args, "--output", str(existing))
    one_line_error(code, err, "--output", "exists", "--overwrite")
    code, _, err = run_main(*args, "--output", str(existing), "--overwrite")
    assert code == 0, err


@pytest.mark.parametrize("command", [SIM, ("montecarlo", "--latitude-deg", "60", "--torque-psd", "1e-6")])
def test_negative_seed_is_one_line(command):
    code, _, err = run_main(*command, "--seed", "-1")
    one_line_error(code, err, "--seed", "-1")


def test_absurd_sizes_are_refused_before_allocating():
    code, _, err = run_main(*SIM[:-2], "--output-interval", "1e-12")
    one_line_error(code, err, "output rows")
    code, _, err = run_main(*SIM, "--max-step", "1e-9")
    one_line_error(code, err, "integration steps")


# ------------------------------------------------------------------------------ item 13: compass files


def write(tmp_path: Path, text: str, name: str = "compass.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def theory_with(path: Path) -> tuple[int, str, str]:
    return run_main("theory", "--latitude-deg", "60", "--compass", str(path))


def test_shipped_compass_files_load_and_equal_the_presets():
    for name in ("roitenberg1964", "space"):
        from_file = load_yaml(CONFIG / f"{name}.yaml", math.radians(60))
        preset = resolve(name, math.radians(60))
        for field in ("angular_momentum", "spring_constant", "pendulous_moment", "epsilon"):
            assert getattr(from_file, field) == pytest.approx(getattr(preset, field), rel=1e-8)
        assert from_file.damping is None
        text = (CONFIG / f"{name}.yaml").read_text()
        assert "ros__parameters" not in text and "\ncompass:\n" in text


def test_misspelled_key_names_the_nearest(tmp_path):
    code, _, err = theory_with(write(tmp_path, "compass:\n  angular_momentun: 30\n"))
    one_line_error(code, err, "'angular_momentun'", "did you mean 'angular_momentum'")


def test_empty_file_is_an_error(tmp_path):
    code, _, err = theory_with(write(tmp_path, ""))
    one_line_error(code, err, "empty")
    code, _, err = theory_with(write(tmp_path, "compass:\n"))
    one_line_error(code, err, "empty")


@pytest.mark.parametrize(
    ("value", "word"),
    [("abc", "not a number"), ("[1, 2]", "not a number"), ("-3", "outside"), (".nan", "outside"),
     ("true", "not a number")],
)  # fmt: skip
def test_values_are_checked(tmp_path, value, word):
    code, _, err = theory_with(write(tmp_path, f"compass:\n  angular_momentum: {value}\n"))
    one_line_error(code, err, "angular_momentum", word)


def test_damping_values_are_checked(tmp_path):
    code, _, err = theory_with(write(tmp_path, "compass:\n  damping: oil\n  damping_k: 1.5\n"))
    one_line_error(code, err, "damping_k", "outside")
    code, _, err = theory_with(write(tmp_path, "compass:\n  damping: sponge\n"))
    one_line_error(code, err, "damping", "sponge")


def test_old_node_parameter_layout_is_refused_with_the_conversion(tmp_path):
    path = write(tmp_path, "gyrocompass_node:\n  ros__parameters:\n    preset: space\n")
    code, _, err = theory_with(path)
    line = one_line_error(code, err, "old node-parameter layout", "compass:")
    assert "ros__parameters" in line
    code, _, err = theory_with(write(tmp_path, "preset: space\n"))  # the old plain mapping
    one_line_error(code, err, "compass:")


def test_billion_laughs_is_refused_quickly(tmp_path):
    lines = ['a0: &a0 ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]']
    lines += [f"a{i}: &a{i} [{', '.join(f'*a{i - 1}' for _ in range(9))}]" for i in range(1, 9)]
    path = write(tmp_path, "\n".join(lines) + "\ncompass: {name: *a8}\n")
    start = time.monotonic()
    code, out, err = theory_with(path)
    one_line_error(code, err, "anchor")
    assert time.monotonic() - start < 2.0 and out == ""


def test_large_documents_are_refused(tmp_path):
    path = write(tmp_path, "compass:\n  preset: space\n" + "# padding\n" * (MAX_YAML_BYTES // 10 + 1))
    code, _, err = theory_with(path)
    one_line_error(code, err, "KiB")


def test_python_tags_are_not_executed(tmp_path):
    marker = tmp_path / "executed"
    path = write(tmp_path, f'compass: !!python/object/apply:os.system ["touch {marker}"]\n')
    code, _, err = theory_with(path)
    one_line_error(code, err, "python/object/apply")
    assert not marker.exists()
    with pytest.raises(ParameterError):
        load_yaml(path)


def test_garbled_yaml_and_duplicate_keys(tmp_path):
    code, _, err = theory_with(write(tmp_path, "compass: {preset: space\n"))
    one_line_error(code, err, "not valid YAML", "line")
    code, _, err = theory_with(write(tmp_path, "compass:\n  preset: space\n  preset: roitenberg1964\n"))
    one_line_error(code, err, "'preset' appears twice")


def test_compass_file_given_to_the_node_as_a_params_file_fails_loudly(tmp_path):
    """config/space.yaml used to look like a node parameter file and was silently ignored by
    ``gyrocompass_node --ros-args --params-file``; now rcl refuses it (no ros__parameters)."""
    pytest.importorskip("rclpy")
    node = Path(sys.executable).parent / "gyrocompass_node"
    command = [str(node)] if node.exists() else [sys.executable, "-m", "gyrocompass_sim.ros.gyrocompass_node"]
    env = {
        **os.environ,
        "PYTHONPATH": str(ROOT),
        "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
        "ROS_DOMAIN_ID": "76",
    }
    result = subprocess.run(
        [*command, "--ros-args", "--params-file", str(CONFIG / "space.yaml")],
        capture_output=True, text=True, timeout=60, env=env, cwd=tmp_path,
    )  # fmt: skip
    assert result.returncode != 0
    assert "ros__parameters" in result.stderr and "space.yaml" in result.stderr


# ------------------------------------------------------------------------------ property-based tests

SPECIAL = st.sampled_from(
    [math.nan, math.inf, -math.inf, 0.0, -0.0, -1.0, 1e308, -1e308, 1e-308, 5e-324, 1e20, -1e20, 90.0, 85.0]
)
NUMBERS = st.one_of(SPECIAL, st.floats(-1e3, 1e3, allow_nan=False), st.floats(allow_nan=True))


def check_outcome(code: int, out: str, err: str) -> None:
    """Exit 0 with finite output, or exit 2 with exactly one line on stderr; never a traceback."""
    assert "Traceback" not in err, err
    if code == 0:
        for token in ("NaN", "Infinity"):
            assert token not in out, out[:500]
        return
    assert code == 2, (code, err)
    assert len(err.strip().splitlines()) == 1, err


def finite_csv(text: str) -> None:
    rows = [line.split(",") for line in text.strip().splitlines()[1:]]
    assert rows, text[:200]
    assert np.all(np.isfinite(np.array(rows, dtype=float)))


THEORY_FLAGS = (
    "--latitude-deg", "--speed", "--course-deg", "--epsilon-deg", "--design-latitude-deg",
    "--angular-momentum", "--spring-constant", "--pendulous-moment", "--damping-k", "--damping-k-ew",
    "--damping-tau", "--tilt-damping-ratio",
)  # fmt: skip
PROPERTY = settings(
    max_examples=int(os.environ.get("GYROCOMPASS_HYPOTHESIS_EXAMPLES", "50")),
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)


@PROPERTY
@given(flag=st.sampled_from(THEORY_FLAGS), value=NUMBERS, damping=st.sampled_from(["none", "oil", "tilt"]))
def test_theory_any_number_in_any_flag(flag, value, damping):
    args = {"--latitude-deg": "60"}
    args[flag] = repr(value)
    if flag.startswith(("--damping", "--tilt")) and damping == "none":
        damping = "oil" if flag.startswith("--damping") else "tilt"
    argv = ["theory", "--damping", damping]
    for key, text in args.items():
        argv += [key, text]
    code, out, err = run_main(*argv)
    check_outcome(code, out, err)
    if code == 0:
        result = json.loads(out)
        for key, item in result.items():
            if isinstance(item, float):
                assert math.isfinite(item), key


SIMULATE_FLAGS = (
    "--latitude-deg", "--speed", "--turn-rate", "--initial-course-deg", "--final-speed", "--acceleration",
    "--final-course-deg", "--change-time", "--duration", "--output-interval", "--max-step", "--torque-psd",
    "--epsilon-deg", "--design-latitude-deg", "--angular-momentum", "--spring-constant", "--pendulous-moment",
)  # fmt: skip


@PROPERTY
@given(
    flag=st.sampled_from(SIMULATE_FLAGS),
    value=NUMBERS,
    scenario=st.sampled_from(["circulation", "steady", "speed-change", "course-change"]),
)
def test_simulate_any_number_in_any_flag(flag, value, scenario):
    args = {"--latitude-deg": "60", "--duration": "60", "--output-interval": "10", "--max-step": "1"}
    if flag == "--duration" and not (math.isfinite(value) and value <= 600):
        args["--output-interval"] = "1e9"  # keep a huge duration cheap in rows; steps are capped
    args[flag] = repr(value)
    if flag in ("--max-step", "--output-interval") and math.isfinite(value) and 0 < value < 1e-3:
        args[flag] = "1e-3"  # legitimately slow, not a bad input
    argv = ["simulate", "--scenario", scenario]
    for key, text in args.items():
        argv += [key, text]
    code, out, err = run_main(*argv)
    check_outcome(code, out, err)
    if code == 0:
        finite_csv(out)


SETTLE_FLAGS = (
    "--latitude-deg", "--initial-error-deg", "--duration", "--output-interval", "--max-step",
    "--damping-k", "--damping-tau",
)  # fmt: skip


@PROPERTY
@given(flag=st.sampled_from(SETTLE_FLAGS), value=NUMBERS)
def test_settle_any_number_in_any_flag(flag, value):
    args = {
        "--latitude-deg": "60",
        "--initial-error-deg": "10",
        "--duration": "3600",
        "--output-interval": "60",
        "--max-step": "10",
    }
    args[flag] = repr(value)
    if flag == "--max-step" and math.isfinite(value) and 0 < value < 0.01:
        args[flag] = "0.01"
    if flag == "--duration" and math.isfinite(value) and value > 1e5:
        args["--max-step"] = "60"
    argv = ["settle", "--damping", "oil"]
    for key, text in args.items():
        argv += [key, text]
    code, out, err = run_main(*argv)
    check_outcome(code, out, err)


MONTECARLO_FLAGS = ("--latitude-deg", "--duration", "--output-interval", "--step", "--torque-psd", "--runs")


@PROPERTY
@given(flag=st.sampled_from(MONTECARLO_FLAGS), value=NUMBERS)
def test_montecarlo_any_number_in_any_flag(flag, value):
    args = {
        "--latitude-deg": "60",
        "--duration": "600",
        "--output-interval": "60",
        "--step": "10",
        "--torque-psd": "1e-6",
        "--runs": "20",
    }
    if flag == "--runs":
        if not math.isfinite(value) or abs(value) > 1e4:
            value = math.copysign(1e12, value) if not math.isnan(value) else -5.0
        args[flag] = str(int(value))  # argparse takes integers only
    else:
        args[flag] = repr(value)
    if flag == "--step" and math.isfinite(value) and 0 < value < 0.1:
        args[flag] = "0.1"
    if flag == "--duration" and math.isfinite(value) and value > 1e5:
        args["--output-interval"] = "1e9"
        args["--step"] = "60"
    argv = ["montecarlo"]
    for key, text in args.items():
        argv += [key, text]
    code, out, err = run_main(*argv)
    check_outcome(code, out, err)
    if code == 0:
        finite_csv(out)
