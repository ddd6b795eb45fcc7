"""The gyrocompass-sim command line: outputs against the core, and bad input exiting with status 2."""

import csv
import json
import math
import subprocess
import sys

import numpy as np
import pytest

from gyrocompass_sim.cli import main
from gyrocompass_sim.cli_core import MONTECARLO_COLUMNS, SIMULATE_COLUMNS
from gyrocompass_sim.core import fixed_foundation, roitenberg1964


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "gyrocompass_sim.cli", *args], capture_output=True, text=True, timeout=120
    )


def test_theory_prints_the_fixed_foundation_constants(capsys):
    assert main(["theory", "--latitude-deg", "60", "--speed", "15", "--course-deg", "45"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in (
        "epsilon_deg",
        "alpha_star_deg",
        "delta_star_deg",
        "V_mps",
        "omega1_rad_s",
        "omega2_rad_s",
        "period1_min",
        "period2_min",
        "schuler_period_min",
    ):
        assert key in out
    v_e = 6_371_000 * 7.2921e-5 * 0.5 + 15 * math.sin(math.radians(45))
    v_n = 15 * math.cos(math.radians(45))
    assert out["alpha_star_deg"] == pytest.approx(math.degrees(math.atan2(v_n, v_e)), rel=1e-9)  # (3.3)
    assert out["V_mps"] == pytest.approx(math.hypot(v_e, v_n), rel=1e-12)
    assert out["schuler_period_min"] == pytest.approx(
        2 * math.pi * math.sqrt(6_371_000 / 9.81) / 60, rel=1e-12
    )
    ff = fixed_foundation(math.radians(60), roitenberg1964(math.radians(60)))
    assert out["period2_min"] == pytest.approx(2 * math.pi / ff.omega2 / 60, rel=1e-12)
    assert 13.0 < out["period2_min"] < 25.0 and 80.0 < out["period1_min"] < 90.0


def test_theory_space_compass_has_schuler_modes(capsys):
    assert main(["theory", "--latitude-deg", "60", "--compass", "space"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["epsilon_deg"] == pytest.approx(90.0)
    omega = 7.2921e-5 * math.sin(math.radians(60))
    nu = math.sqrt(9.81 / 6_371_000)
    assert out["omega1_rad_s"] == pytest.approx(nu - omega, rel=2e-3)  # (5.16)
    assert out["omega2_rad_s"] == pytest.approx(nu + omega, rel=2e-3)


def test_simulate_writes_the_documented_columns(tmp_path):
    out = tmp_path / "run.csv"
    png = tmp_path / "run.png"
    code = main(
        [
            "simulate", "--latitude-deg", "60", "--scenario", "circulation", "--speed", "15",
            "--turn-rate", "0.01745", "--initial-course-deg", "90", "--duration", "600",
            "--output-interval", "10", "--output", str(out), "--plot", str(png),
        ]
    )  # fmt: skip
    assert code == 0
    with open(out, encoding="utf-8") as stream:
        reader = csv.DictReader(stream)
        assert tuple(reader.fieldnames) == SIMULATE_COLUMNS
        rows = list(reader)
    assert len(rows) == 61
    last = rows[-1]
    # Internal consistency with the documented definitions (§1.4, (4.1)).
    x1 = float(last["alpha_rad"]) - float(last["alpha_star_rad"])
    assert float(last["x1_rad"]) == pytest.approx(x1, abs=1e-15)
    indicated = (float(last["course_deg"]) + math.degrees(float(last["alpha_rad"]))) % 360
    assert float(last["heading_indicated_deg"]) == pytest.approx(indicated, abs=1e-9)
    assert float(last["course_deg"]) == pytest.approx((90 - math.degrees(0.01745 * 600)) % 360, abs=1e-9)
    assert png.stat().st_size > 10_000


def test_montecarlo_writes_variances_against_6_9(tmp_path):
    out = tmp_path / "var.csv"
    code = main(
        [
            "montecarlo", "--latitude-deg", "60", "--runs", "400", "--duration", "1800",
            "--torque-psd", "1e-6", "--seed", "1", "--output", str(out), "--output-interval", "900",
        ]
    )  # fmt: skip
    assert code == 0
    data = np.genfromtxt(out, delimiter=",", names=True)
    assert tuple(data.dtype.names) == MONTECARLO_COLUMNS
    ratio = data["var_x4"][-1] / data["theory_var_x4"][-1]
    assert abs(ratio - 1) < 4 * math.sqrt(2 / 399)


@pytest.mark.parametrize(
    ("args", "names"),
    [
        (["theory", "--latitude-deg", "85"], "--latitude-deg"),
        (["theory", "--latitude-deg", "nan"], "--latitude-deg"),
        (
            ["theory", "--latitude-deg", "60", "--compass", "space", "--speed", "100", "--course-deg", "90"],
            "V",
        ),
        (["theory", "--latitude-deg", "60", "--angular-momentum", "0"], "--angular-momentum"),
        (["theory", "--latitude-deg", "60", "--spring-constant", "-1"], "--spring-constant"),
        (["theory", "--latitude-deg", "60", "--pendulous-moment", "0"], "--pendulous-moment"),
        (["theory", "--latitude-deg", "60", "--speed", "nan"], "--speed"),
        (["theory", "--latitude-deg", "60", "--compass", "nonexistent"], "compass"),
        (
            ["simulate", "--latitude-deg", "60", "--compass", "space", "--speed", "100", "--duration", "60"],
            "V",
        ),
        (["simulate", "--latitude-deg", "60", "--duration", "-5"], "--duration"),
        (["montecarlo", "--latitude-deg", "60", "--torque-psd", "-1"], "--torque-psd"),
    ],
)
def test_bad_input_exits_2_with_one_line_naming_the_input(args, names):
    result = run_cli(*args)
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert names in lines[0]
    assert result.stdout == ""


def test_every_option_has_a_help_line_and_help_shows_the_defaults(capsys):
    import argparse

    from gyrocompass_sim.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for name, subparser in sub.choices.items():
        for action in subparser._actions:
            if action.dest == "help":
                continue
            assert action.help, f"{name} {action.option_strings or action.dest} has no help line"
        text = subparser.format_help()
        for action in subparser._actions:
            if (
                action.option_strings
                and action.default not in (None, argparse.SUPPRESS, False)
                and action.help
            ):
                flag = action.option_strings[-1]
                assert "(default:" in text, (name, flag)
