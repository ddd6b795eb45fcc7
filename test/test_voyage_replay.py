"""Real voyages through the compass: the sensor layer the node and ``replay`` share, fed the imported logs
(slices always, full logs from ../shared/realdata when there), and ``compare`` on them.

Expectations come from the logs themselves, not from the sensor: the flagged outputs from the log's own gap
structure, α* from (3.3) written out here on a numpy least-squares fit of the imported velocities.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pynmea2", reason="the NMEA importer needs pynmea2 (requirements-ros.txt)")

from gyrocompass_sim.core import design_epsilon  # noqa: E402
from gyrocompass_sim.sensor.accel import AccelerationEstimator  # noqa: E402
from gyrocompass_sim.sensor.compass import UNKNOWN_VARIANCE, CompassSensor, HeadingOutput  # noqa: E402
from gyrocompass_sim.sensor.config import PipelineConfig  # noqa: E402
from gyrocompass_sim.sensor.samples import INPUT_VEL, NS, FixSample, VelSample  # noqa: E402
from gyrocompass_sim.voyage import Voyage, load_voyage  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SLICES = ROOT / "test" / "data" / "realdata"
FULL = ROOT.parent / "shared" / "realdata"
LOGS = {
    "lake_geneva": ["anemomind_Irene_2014-06-25_NMEA0006.TXT"],
    "markermeer": ["avnav_20160815.nmea"],
    "nbp1406": ["openrvdas_NBP1406_gyr1-2014-08-01.txt", "openrvdas_NBP1406_s330-2014-08-01.txt"],
}
SLICE_LOGS = {
    "lake_geneva": ["anemomind_Irene_slice.TXT"],
    "markermeer": ["avnav_slice.nmea"],
    "nbp1406": ["openrvdas_gyr1_slice.txt", "openrvdas_s330_slice.txt"],
}
ALPHA_TOLERANCE = 2e-5  # compare's velocity_deviation_rad, the sample bags' tolerance
EARTH_RADIUS, EARTH_RATE = 6_371_000.0, 7.2921e-5  # PHYSICS.md §2


def voyage(name: str, full: bool) -> Voyage:
    if not full:
        return load_voyage([SLICES / n for n in SLICE_LOGS[name]])
    paths = [FULL / n for n in LOGS[name]]
    if not all(p.is_file() for p in paths):
        pytest.skip(f"{FULL} not there (the shared real-data folder is not beside this checkout)")
    return load_voyage(paths)


def enu(v) -> tuple[float, float]:
    cog = math.radians(v.cog_deg)
    return v.sog_mps * math.sin(cog), v.sog_mps * math.cos(cog)


def run(v: Voyage, **config) -> tuple[CompassSensor, list[HeadingOutput], list[int]]:
    """The sensor fed the voyage as ``replay`` feeds an imported bag: messages in log-time order (fix before
    vel at the same stamp, each received at its stamp), ticks on the 1/rate_hz grid, a message logged at a
    tick's time taken before that tick, ticking to the last input. Returns the outputs and the tick times."""
    sensor = CompassSensor(PipelineConfig(**config))
    events = sorted(
        [(f.t_ns, 0, f) for f in v.fixes] + [(x.t_ns, 1, x) for x in v.velocities], key=lambda e: e[:2]
    )
    period = int(round(NS / sensor.config.rate_hz))
    tick = -(-events[0][0] // period) * period
    outputs: list[HeadingOutput] = []
    ticks: list[int] = []

    def ticks_until(until: int, inclusive: bool) -> None:
        nonlocal tick
        while tick < until or (inclusive and tick == until):
            result = sensor.tick(tick)
            if result.heading is not None:
                outputs.append(result.heading)
                ticks.append(tick)
            tick += period

    for t, kind, item in events:
        ticks_until(t, False)
        if kind == 0:
            sensor.take_fix(FixSample(t, math.radians(item.lat_deg)), t)
        else:
            sensor.take_velocity(VelSample(t, *enu(item)), INPUT_VEL, t)
    ticks_until(events[-1][0], True)
    return sensor, outputs, ticks


def gaps(stamps_ns: list[int], longer_than_s: float) -> list[tuple[int, int]]:
    """(before, after) [ns] of consecutive stamps more than ``longer_than_s`` apart."""
    limit = int(longer_than_s * NS)
    return [(a, b) for a, b in zip(stamps_ns[:-1], stamps_ns[1:], strict=True) if b - a > limit]


# ------------------------------------------------------------------------------------ the estimator


def test_sparse_window_is_widened_into_the_past_and_exact_for_a_linear_velocity():
    # RMC at ~0.87 Hz as on Lake Geneva: whole seconds, every 7th second missing; a 2-s gap pair too
    stamps = [s for s in range(0, 60) if s % 7 != 3] + [60, 62, 64, 65, 66, 67]
    est = AccelerationEstimator(4.0, 2, keep_s=100.0, max_gap_s=2.0)
    for s in stamps:
        est.add(s * NS, 1.0 + 0.3 * s, -0.2 * s)
    checked = orders = 0
    for centre in np.arange(5.0, 66.0, 0.1):
        fit = est.estimate_at(int(round(centre * NS)))
        assert fit.ready, centre  # no interval here is longer than 2 s
        assert fit.v_east == pytest.approx(1.0 + 0.3 * centre, abs=1e-9)
        assert fit.v_north == pytest.approx(-0.2 * centre, abs=1e-9)
        assert (fit.a_east, fit.a_north) == pytest.approx((0.3, -0.2), abs=1e-9)
        in_window = sum(abs(s - centre) <= 2.0 for s in stamps)
        checked += in_window < 4  # windows the plain rule (order + 2 = 4 samples) refused
        orders += fit.order == 1
    assert checked > 50 and orders > 0


def test_a_stamp_inside_an_input_gap_is_not_ready_and_a_quadratic_is_exact_where_four_samples_are():
    stamps = [*range(0, 20), *range(26, 40)]  # a 6 s gap from 19 to 26
    est = AccelerationEstimator(4.0, 2, keep_s=100.0, max_gap_s=2.0)
    for s in stamps:
        est.add(s * NS, 0.05 * s * s, 1.0)
    for centre in (19.5, 22.0, 25.9):
        assert not est.estimate_at(int(centre * NS)).ready, centre
    fit = est.estimate_at(30 * NS)
    assert fit.ready and fit.order == 2
    assert (fit.v_east, fit.a_east) == pytest.approx((0.05 * 900, 0.1 * 30), abs=1e-9)
    assert AccelerationEstimator(4.0, 2).estimate_at(0) is None


# ------------------------------------------------------------------------------------ flags


@pytest.mark.parametrize("full", [False, True], ids=["slice", "full"])
@pytest.mark.parametrize("name", list(LOGS))
def test_flagged_outputs_are_the_logs_own_gaps(name, full):
    """Every output is flagged exactly where the log has a gap: the ticks while the newest input is older
    than input_timeout_s (the gap itself, always flagged), and those whose state time (output delay D
    behind) lies in it, up to half a fit window after it. Hence, with input gaps of lengths d_k > T_o:
    Σ(d_k − T_o) ≤ flagged time ≤ Σ(d_k + D − T_o + T/2); no gap, nothing flagged."""
    v = voyage(name, full)
    sensor, outputs, ticks = run(v)
    config = sensor.config
    timeout, delay = config.input_timeout_s, sensor.delay_ns / NS
    half = config.accel_window_s / 2
    period = 1.0 / config.rate_hz
    vel_gaps = gaps([x.t_ns for x in v.velocities], timeout)
    fix_gaps = gaps([f.t_ns for f in v.fixes], timeout)
    flagged = np.array([o.variance >= UNKNOWN_VARIANCE for o in outputs])
    tick_s = (np.array(ticks) - ticks[0]) / NS
    origin = ticks[0]
    allowed = np.zeros(flagged.size, dtype=bool)
    for a, b in vel_gaps + fix_gaps:
        a_s, b_s = (a - origin) / NS, (b - origin) / NS
        stale = (tick_s > a_s + timeout) & (tick_s < b_s)
        assert flagged[stale].all(), f"gap {b_s - a_s:.1f} s at {a_s:.0f} s: an output not flagged"
        allowed |= (tick_s > a_s + timeout - 1e-9) & (tick_s <= b_s + delay + half)
    assert not (flagged & ~allowed).any(), "an output flagged away from every gap of the log"
    lengths = np.array([(b - a) / NS for a, b in vel_gaps])
    low = float(np.sum(lengths - timeout)) / period - len(lengths)
    high = float(np.sum(lengths + delay - timeout + half)) / period
    assert low <= flagged.sum() <= high
    if not vel_gaps and not fix_gaps:
        assert flagged.sum() == 0
    print(f"{name}: {flagged.sum()} of {flagged.size} flagged ({flagged.mean():.2%}), gaps {len(vel_gaps)}")


def test_lake_geneva_full_log_flags_a_small_fraction():
    """The issue's figure: 46 % of Lake Geneva's outputs were flagged (3 samples in a 4 s window at 0.87 Hz);
    its gaps (35 intervals of 3-6 s between RMC) cover 2.3 % of the log."""
    v = voyage("lake_geneva", True)
    _, outputs, _ = run(v)
    fraction = np.mean([o.variance >= UNKNOWN_VARIANCE for o in outputs])
    stamps = [x.t_ns for x in v.velocities]
    covered = sum((b - a) / NS for a, b in gaps(stamps, 2.0)) / ((stamps[-1] - stamps[0]) / NS)
    assert covered < fraction < covered + 0.01


# ------------------------------------------------------------------------------------ α* against (3.3)


def alpha_star_3_3(latitude: float, v_east: float, v_north: float) -> float:
    """(3.3) written out: α* = atan2(v_N, RU cos φ + v_E)."""
    return math.atan2(v_north, EARTH_RADIUS * EARTH_RATE * math.cos(latitude) + v_east)


@pytest.mark.parametrize("output_time", ["state", "present"])
@pytest.mark.parametrize(("name", "full"), [("nbp1406", False), ("nbp1406", True), ("markermeer", True)])
def test_alpha_star_is_3_3_of_a_least_squares_fit_of_the_imported_velocities(name, full, output_time):
    """The published α* against (3.3) evaluated here on the imported inputs as the compass had them: for the
    state time the quadratic least-squares fit (numpy) of the samples within ±T/2, for the present the
    newest sample carried forward by the slope of the fit over the last T, to the sample bags' 2e-5 rad.
    Linear interpolation of the same inputs misses by far more: the 1 Hz samples are noisy."""
    v = voyage(name, full)
    sensor, outputs, _ = run(v, output_time=output_time)
    window = sensor.config.accel_window_s
    t = np.array([x.t_ns for x in v.velocities]) / NS
    ve, vn = np.array([enu(x) for x in v.velocities]).T
    fix_t = np.array([f.t_ns for f in v.fixes]) / NS
    fix_lat = np.radians([f.lat_deg for f in v.fixes])
    errors, interpolation = [], []
    for out in outputs:
        if out.variance >= UNKNOWN_VARIANCE:
            continue
        s = out.stamp_ns / NS
        if output_time == "state":
            near = np.abs(t - s) <= window / 2
            if near.sum() < 4:
                continue  # a widened window (the test of that rule is above)
            fit_e, fit_n = (np.polyfit(t[near] - s, c[near], 2) for c in (ve, vn))
            v_east, v_north = fit_e[-1], fit_n[-1]
        else:
            k = int(np.searchsorted(t, s, side="right")) - 1
            last = (t >= t[k] - window) & (t <= t[k])
            if last.sum() < 4:
                continue
            slope_e, slope_n = (np.polyfit(t[last] - t[k], c[last], 2)[-2] for c in (ve, vn))
            age = min(s - t[k], sensor.config.input_timeout_s)
            v_east, v_north = ve[k] + slope_e * age, vn[k] + slope_n * age
        latitude = float(np.interp(s, fix_t, fix_lat))
        errors.append(out.alpha_star - alpha_star_3_3(latitude, v_east, v_north))
        linear = alpha_star_3_3(latitude, float(np.interp(s, t, ve)), float(np.interp(s, t, vn)))
        interpolation.append(out.alpha_star - linear)
    assert len(errors) > 0.9 * len(outputs)
    assert np.max(np.abs(errors)) < ALPHA_TOLERANCE
    assert np.max(np.abs(interpolation)) > 3 * ALPHA_TOLERANCE


# ------------------------------------------------------------------------------------ southern hemisphere


@pytest.mark.parametrize("full", [False, True], ids=["slice", "full"])
def test_nbp1406_at_22_south_defaults_give_a_working_compass(full):
    """22° S, below the 46.8° from which the paper's compass has a Schuler-tuned ε (5.4): the defaults (fixed
    design latitude 60°) give ε of 60°, nothing flagged on this gap-free log, and the indicated heading
    follows the ship's gyro (HEHDT) as the log's own gyro − COG says it should."""
    v = voyage("nbp1406", full)
    sensor, outputs, _ = run(v)
    assert sensor.params.epsilon == pytest.approx(design_epsilon(math.radians(60.0)), abs=1e-12)
    assert all(o.latitude < math.radians(-21.9) for o in outputs)
    assert not any(o.variance >= UNKNOWN_VARIANCE for o in outputs)
    gyro_t = np.array([h.t_ns for h in v.headings]) / NS
    gyro = np.unwrap(np.radians([h.heading_deg for h in v.headings]))
    t = np.array([o.stamp_ns for o in outputs]) / NS
    indicated = np.array([o.true_heading + o.alpha for o in outputs])  # ψ + α
    cog = np.array([o.true_heading for o in outputs])
    logged = np.interp(t, gyro_t, gyro)
    wrap = np.vectorize(lambda a: (a + math.pi) % (2 * math.pi) - math.pi)
    compass_minus_gyro = np.median(wrap(indicated - logged))
    cog_minus_gyro = np.median(wrap(cog - logged))
    alpha = np.median([o.alpha for o in outputs])
    # indicated − gyro = (COG − gyro) + α: the simulated compass adds its own deviation (under a degree)
    assert compass_minus_gyro == pytest.approx(cog_minus_gyro + alpha, abs=math.radians(0.2))
    assert abs(alpha) < math.radians(1.5)


# ------------------------------------------------------------------------------------ the command line


def cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "gyrocompass_sim.cli", *args],
        capture_output=True,
        text=True,
        timeout=600,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )


def test_design_latitude_without_epsilon_is_one_line_saying_what_to_pass(tmp_path):
    result = cli(
        "replay",
        str(ROOT / "bags" / "lake_geneva_in"),
        "--output",
        str(tmp_path / "o"),
        "--design-latitude-deg",
        "-22",
    )
    assert result.returncode == 2 and len(result.stderr.strip().splitlines()) == 1
    assert "beyond 46.84° N or S" in result.stderr and "default, 60°" in result.stderr
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("name", ["nbp1406", "lake_geneva"])
def test_imported_slice_replayed_and_compared_has_no_failed_check(name, tmp_path):
    pytest.importorskip("rclpy", reason="replay writes ROS messages")
    bag, out, report = tmp_path / "in", tmp_path / "out", tmp_path / "report"
    imported = cli("import", *[str(SLICES / n) for n in SLICE_LOGS[name]], "--output", str(bag))
    assert imported.returncode == 0, imported.stderr
    assert cli("replay", str(bag), "--output", str(out)).returncode == 0
    result = cli("compare", str(out), "--report", str(report), "--reference", str(bag))
    assert result.returncode == 0, result.stdout + result.stderr
    import json

    summary = json.loads((report / "summary.json").read_text())
    assert summary["verdict"] == "PASSED" and summary["kind"] == "voyage (measured inputs)"
    assert all(c["passed"] is not False for c in summary["checks"])
    context = summary["context"]
    assert context["compass"] == "roitenberg1964"
    assert context["epsilon_deg"] == pytest.approx(math.degrees(design_epsilon(math.radians(60.0))), abs=1e-3)
    south = name == "nbp1406"
    assert (context["latitude_deg"] < -21.9) if south else (46.4 < context["latitude_deg"] < 46.6)
    figures = summary["figures"]
    assert figures["compass_velocity_deviation_error_rad"] < ALPHA_TOLERANCE
    assert figures["velocity_deviation_error_rad"] > ALPHA_TOLERANCE  # the interpolation: information
    assert math.isfinite(figures["heading_indicated_minus_reference_median_rad"])
    assert (report / "heading_vs_reference.png").is_file()
    assert (report / "ballistic_smooth_fit.png").is_file()
    assert "ε = 45.27°" in (report / "report.md").read_text()


# ------------------------------------------------------------------------------------ x1 in real turns


def test_lake_geneva_x1_follows_the_core_on_a_smooth_fit_of_the_track():
    """The undamped compass over the 56-tack log, state-time outputs, against the core (1.25) run by DOP853 on
    a smoothing spline (GCV) of the same imported velocities from the compass's own start. The sensor's
    steps must integrate accelerations that add up to its velocity changes: with the fit's own slope (and
    the raw sample held into each gap) they drifted apart by 6–8 m/s and x1 by ~50′ RMS."""
    from scipy.interpolate import make_smoothing_spline

    from gyrocompass_sim.core import simulate
    from gyrocompass_sim.core.recorded import RecordedMotion

    v = voyage("lake_geneva", True)
    sensor, outputs, _ = run(v, output_time="state", damping="none")
    good = [o for o in outputs if o.variance < UNKNOWN_VARIANCE]
    t0 = outputs[0].state_time_ns / NS  # the compass starts (steady) at its first state time
    t = np.array([x.t_ns for x in v.velocities]) / NS - t0
    ve, vn = np.array([enu(x) for x in v.velocities]).T
    grid = np.arange(max(t[0], 0.0) - 10.0, t[-1], 1.0)
    motion = RecordedMotion(grid, make_smoothing_spline(t, ve)(grid), make_smoothing_spline(t, vn)(grid))
    stamps = np.array([o.stamp_ns / NS for o in good]) - t0
    latitude = math.radians(
        float(np.interp(t0, [f.t_ns / NS for f in v.fixes], [f.lat_deg for f in v.fixes]))
    )
    core = simulate(
        sensor.params,
        motion,
        latitude,
        float(stamps[-1]),
        1.0,
        start="steady",
        method="adaptive",
        rtol=1e-9,
        atol=1e-12,
    )
    x1_core = np.interp(stamps, core.t, core.x[0])
    difference = (np.array([o.x1 for o in good]) - x1_core) * 60 * 180 / math.pi  # arcmin
    peak = np.max(np.abs(x1_core)) * 60 * 180 / math.pi
    assert peak > 20.0  # the tacks do drive x1 (44′ measured)
    assert np.sqrt(np.mean(difference**2)) < 1.0


def test_sample_bag_lake_geneva_compares_as_its_stored_report(tmp_path):
    """bags/lake_geneva (replayed) with the logged heading of bags/lake_geneva_in: compare passes, and its
    figures are those of the stored report (bags/lake_geneva_report/summary.json, bags/README.md)."""
    pytest.importorskip("rosbags", reason="compare reads bags")
    import json

    bags = ROOT / "bags"
    result = cli(
        "compare",
        str(bags / "lake_geneva"),
        "--reference",
        str(bags / "lake_geneva_in"),
        "--report",
        str(tmp_path / "r"),
    )
    assert result.returncode == 0, result.stdout + result.stderr
    fresh = json.loads((tmp_path / "r" / "summary.json").read_text())["figures"]
    stored = json.loads((bags / "lake_geneva_report" / "summary.json").read_text())["figures"]
    assert fresh.keys() == stored.keys()
    for key, value in stored.items():
        assert fresh[key] == pytest.approx(value, rel=1e-9, abs=1e-12), key
    # the flags are the log's: its 35 RMC gaps of 3-6 s are 2.3 % of it, the 0.5 Hz ticks round up to 3 %
    assert 0.023 < fresh["flagged_fraction"] < 0.035


def test_input_timeout_changed_at_run_time_moves_the_gap_rule():
    """The node's set-parameters path (configure): a longer input_timeout_s makes a 4 s silence no gap."""
    sensor = CompassSensor(PipelineConfig())
    for s in [*range(0, 20), *range(23, 40)]:
        sensor.take_velocity(VelSample(s * NS, 1.0, 2.0), INPUT_VEL, s * NS)
    assert sensor.estimator.max_gap_s == 2.0
    assert not sensor.estimator.estimate_at(21 * NS).ready
    sensor.configure(sensor.config.replace(input_timeout_s=10.0))
    assert sensor.estimator.max_gap_s == 10.0
    fit = sensor.estimator.estimate_at(21 * NS)
    assert fit.ready and (fit.v_east, fit.v_north) == pytest.approx((1.0, 2.0), abs=1e-12)
