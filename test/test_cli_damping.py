"""The damping options of gyrocompass-sim: theory keys against the core, settle, simulate columns, montecarlo
theory from (D.9), and every theory output finite or null with a reason at every latitude."""

import contextlib
import csv
import io
import json
import math
import subprocess
import sys

import numpy as np
import pytest

from gyrocompass_sim.cli import main
from gyrocompass_sim.cli_core import SIMULATE_COLUMNS
from gyrocompass_sim.cli_damping import DAMPED_COLUMNS, SETTLE_COLUMNS
from gyrocompass_sim.core import (
    Damping,
    damped_foundation,
    fixed_foundation,
    random_torque_covariance,
    resolve,
    roitenberg1964,
    space,
)
from gyrocompass_sim.core.params import tilt_damping_coefficient


def run_main(*args: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(list(args))
    return code, out.getvalue(), err.getvalue()


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "gyrocompass_sim.cli", *args], capture_output=True, text=True, timeout=120
    )


DAMPED_KEYS = (
    "damped_period1_min",
    "decay_time1_min",
    "ratio_per_swing1",
    "damped_period2_min",
    "decay_time2_min",
    "oil_time_constants_min",
    "settled_tilt_deg",
    "settled_heading_error_deg",
)


def test_theory_with_oil_damping_reports_the_modes_of_d5():
    code, out, _ = run_main("theory", "--latitude-deg", "60", "--damping", "oil")
    assert code == 0
    data = json.loads(out)
    lat = math.radians(60)
    df = damped_foundation(lat, roitenberg1964(lat).with_damping(Damping()))
    schuler, fast = df.modes
    assert data["damped_period1_min"] == pytest.approx(schuler.damped_period / 60, rel=1e-12)
    assert data["decay_time1_min"] == pytest.approx(-1 / schuler.root.real / 60, rel=1e-12)
    assert data["ratio_per_swing1"] == pytest.approx(
        math.exp(-schuler.root.real * math.pi / schuler.root.imag)
    )
    assert data["damped_period2_min"] == pytest.approx(2 * math.pi / fast.root.imag / 60, rel=1e-12)
    assert data["decay_time2_min"] == pytest.approx(-1 / fast.root.real / 60, rel=1e-12)
    real = sorted(-1 / r.real / 60 for r in df.roots_matrix if abs(r.imag) < 1e-12)
    assert data["oil_time_constants_min"] == pytest.approx(real)
    w2g = 6_371_000 * 7.2921e-5**2 * math.sin(lat) * math.cos(lat) / 9.81
    ff = fixed_foundation(lat, roitenberg1964(lat))
    beta_d6 = 0.7 * w2g / (0.3 - ff.frame_rate**2 / ff.mu**2)  # (D.6)
    assert math.radians(data["settled_tilt_deg"]) == pytest.approx(beta_d6, rel=5e-3)
    assert abs(data["settled_heading_error_deg"]) < 1e-10
    assert (
        data["damping"] == "oil"
        and data["damping_k_ns"] == 0.7
        and data["damping_tau_s"] == pytest.approx(math.sqrt(6_371_000 / 9.81))
    )
    assert 2.5 < data["ratio_per_swing1"] < 4.0


def test_theory_with_tilt_damping_settles_at_minus_kt_tan_phi():
    code, out, _ = run_main(
        "theory", "--latitude-deg", "70", "--damping", "tilt", "--tilt-damping-ratio", "0.3"
    )
    assert code == 0
    data = json.loads(out)
    lat = math.radians(70)
    k_t = tilt_damping_coefficient(0.3, lat)
    assert data["damping_k_t"] == pytest.approx(k_t)
    assert math.radians(data["settled_heading_error_deg"]) == pytest.approx(-k_t * math.tan(lat), rel=1e-2)
    assert data["oil_time_constants_min"] == []  # no oil: b_ns, b_ew only follow θ, they act on nothing


def test_damping_options_override_k_tau_driver():
    code, out, _ = run_main(
        "theory", "--latitude-deg", "60", "--damping", "oil", "--damping-k", "0.5", "--damping-k-ew", "0.2",
        "--damping-tau", "600", "--damping-driver", "geometric",
    )  # fmt: skip
    assert code == 0
    data = json.loads(out)
    assert (data["damping_k_ns"], data["damping_k_ew"], data["damping_tau_s"]) == (0.5, 0.2, 600.0)
    assert data["damping_driver"] == "geometric"
    assert abs(data["settled_tilt_deg"]) < 1e-10  # the geometric oil sees no W2/g: no settled tilt


@pytest.mark.parametrize("compass", ["roitenberg1964", "space"])
@pytest.mark.parametrize("damping", ["none", "oil"])
def test_every_theory_output_is_finite_or_null_with_a_reason_at_every_latitude(compass, damping):
    """Sweep −84°..84°: exit 0 with finite numbers (nulls named in null_reasons), or exit 2 where the compass
    has no equilibrium. The approximations of ω agree with the exact roots of (5.14) to 1 %."""
    answered = 0
    for lat in range(-84, 85, 3):
        code, out, err = run_main(
            "theory", "--latitude-deg", str(lat), "--compass", compass, "--damping", damping
        )
        if code != 0:
            assert code == 2 and ("equilibrium" in err or "epsilon" in err), (lat, err)
            continue
        answered += 1
        data = json.loads(out)
        reasons = data.get("null_reasons", {})
        for key, value in data.items():
            if value is None:
                assert key in reasons and reasons[key], (lat, key)
            elif isinstance(value, float):
                assert math.isfinite(value), (lat, key)
        assert all(r != "not finite" for r in reasons.values()), (lat, reasons)
        if data["omega1_approx_rad_s"] is not None:
            assert data["omega1_approx_rad_s"] == pytest.approx(data["omega1_rad_s"], rel=1e-2), lat
            assert data["omega2_approx_rad_s"] == pytest.approx(data["omega2_rad_s"], rel=1e-2), lat
        if compass == "space":
            assert data["omega_approx_equation"] == "(5.16)"
    assert answered >= 20


def test_space_compass_approximation_is_5_16_where_5_17_divided_by_zero():
    """μ = ν for the space compass (5.13); (5.17) divides by μ² − ν². ω1 = ν − |Ω| in either hemisphere."""
    for lat_deg in (50.0, 60.0, 72.0, 84.0, -60.0):
        lat = math.radians(lat_deg)
        ff = fixed_foundation(lat, space())
        omega1, omega2, which = ff.approximation()
        assert which == "(5.16)"
        om = abs(ff.frame_rate)
        assert omega1 == pytest.approx(ff.nu - om) and omega2 == pytest.approx(ff.nu + om)
        assert omega1 == pytest.approx(ff.omega1, rel=2e-3)


def test_simulate_with_damping_writes_the_oil_and_valve_columns(tmp_path):
    out = tmp_path / "run.csv"
    code, _, _ = run_main(
        "simulate", "--latitude-deg", "60", "--compass", "space", "--damping", "oil", "--valve", "auto",
        "--scenario", "circulation", "--change-time", "120", "--duration", "600", "--output-interval", "10",
        "--output", str(out),
    )  # fmt: skip
    assert code == 0
    with open(out, encoding="utf-8") as stream:
        reader = csv.DictReader(stream)
        assert tuple(reader.fieldnames) == SIMULATE_COLUMNS + DAMPED_COLUMNS
        rows = list(reader)
    valve = [float(r["valve_open"]) for r in rows]
    assert valve[:12] == [1.0] * 12 and set(valve[12:]) == {0.0}  # the turn starts at 120 s
    b_ns = [float(r["b_ns_rad"]) for r in rows]
    assert len(set(b_ns[12:])) == 1 and len(set(b_ns[:13])) > 1


def test_simulate_without_damping_keeps_todays_columns(tmp_path):
    out = tmp_path / "run.csv"
    assert run_main("simulate", "--latitude-deg", "60", "--duration", "60", "--output", str(out))[0] == 0
    with open(out, encoding="utf-8") as stream:
        assert tuple(csv.DictReader(stream).fieldnames) == SIMULATE_COLUMNS


def test_settle_reports_the_iso_figures_and_refuses_to_overwrite(tmp_path):
    png, table = tmp_path / "settle.png", tmp_path / "settle.csv"
    args = ["settle", "--latitude-deg", "60", "--initial-error-deg", "30", "--damping", "oil",
            "--plot", str(png), "--output", str(table)]  # fmt: skip
    code, out, _ = run_main(*args)
    assert code == 0
    data = json.loads(out)
    for key in ("settle_time_h", "envelope_settle_time_h", "settle_point_error_deg", "readings"):
        assert key in data
    assert 0 < data["settle_time_h"] <= 6 and data["settled_within_6h"] is True
    assert abs(data["settle_point_error_deg"]) < 0.75 / math.cos(math.radians(60))
    readings = data["readings"]
    assert readings[0] == {"t_h": 0.0, "error_deg": pytest.approx(30.0)}
    k = round(data["settle_time_h"] * 2)
    triple = [r["error_deg"] for r in readings[k - 2 : k + 1]]
    assert max(triple) - min(triple) <= 0.7
    assert png.stat().st_size > 10_000
    with open(table, encoding="utf-8") as stream:
        assert tuple(csv.DictReader(stream).fieldnames) == SETTLE_COLUMNS
    before = png.stat().st_mtime_ns
    result = run_cli(*args)
    assert result.returncode == 2 and "exists" in result.stderr and "--overwrite" in result.stderr
    assert result.stdout == "" and png.stat().st_mtime_ns == before
    assert run_main(*args, "--overwrite")[0] == 0


def test_settle_says_the_undamped_compass_never_settles():
    code, out, _ = run_main("settle", "--latitude-deg", "60", "--initial-error-deg", "60")
    assert code == 0
    data = json.loads(out)
    assert data["settle_time_h"] is None and data["settle_point_error_deg"] is None
    assert "never settles" in data["reason"]


def test_montecarlo_with_damping_uses_the_d9_covariance(tmp_path):
    out = tmp_path / "var.csv"
    code, _, _ = run_main(
        "montecarlo", "--latitude-deg", "60", "--damping", "oil", "--runs", "50", "--duration", "3600",
        "--output-interval", "1800", "--torque-psd", "1e-6", "--step", "4", "--output", str(out),
    )  # fmt: skip
    assert code == 0
    data = np.genfromtxt(out, delimiter=",", names=True)
    lat = math.radians(60)
    cov = random_torque_covariance(lat, roitenberg1964(lat).with_damping(Damping()), 1e-6)
    np.testing.assert_allclose(data["theory_var_x1"][-1], cov.at(3600.0)[0, 0], rtol=1e-9)


def test_a_compass_file_switches_damping_on(tmp_path):
    path = tmp_path / "damped.yaml"
    path.write_text(
        "compass:\n  preset: roitenberg1964\n  damping: oil\n  damping_k: 0.6\n  damping_tau_s: 700.0\n",
        encoding="utf-8",
    )
    params = resolve(str(path), math.radians(60))
    assert params.damping == Damping(0.6, 0.6, 700.0)
    code, out, _ = run_main("theory", "--latitude-deg", "60", "--compass", str(path))
    assert code == 0 and json.loads(out)["damping_k_ns"] == 0.6
    code, out, _ = run_main("theory", "--latitude-deg", "60", "--compass", str(path), "--damping", "none")
    assert code == 0 and json.loads(out)["damping"] == "none"


@pytest.mark.parametrize(
    ("args", "names"),
    [
        (["theory", "--latitude-deg", "60", "--damping", "oil", "--damping-k", "1.0"], "--damping-k"),
        (["theory", "--latitude-deg", "60", "--damping", "oil", "--damping-k-ew", "-0.1"], "--damping-k-ew"),
        (["theory", "--latitude-deg", "60", "--damping", "oil", "--damping-tau", "0"], "--damping-tau"),
        (["theory", "--latitude-deg", "60", "--damping-k", "0.5"], "--damping-k"),
        (
            ["theory", "--latitude-deg", "60", "--damping", "tilt", "--tilt-damping-ratio", "1.2"],
            "--tilt-damping-ratio",
        ),
        (
            ["settle", "--latitude-deg", "60", "--initial-error-deg", "30", "--output", "/nonexistent/x.csv"],
            "--output",
        ),
    ],
)
def test_bad_damping_input_exits_2_with_one_line_naming_the_input(args, names):
    result = run_cli(*args)
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and names in lines[0], result.stderr
    assert result.stdout == ""
