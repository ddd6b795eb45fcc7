"""``compare`` reports: every figure in summary.json as a number, the heading panel and the plot details."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rclpy", reason="rclpy (ROS 2 Jazzy wheels) not installed")
from gyrocompass_sim.bag.compare import _flagged_spans, compare, write_report  # noqa: E402
from gyrocompass_sim.plots import no_wrap  # noqa: E402

BAGS = Path(__file__).resolve().parents[1] / "bags"


def test_summary_json_numbers_and_heading_plot(tmp_path):
    report = compare([BAGS / "circulation_60"])
    write_report(report, tmp_path)
    summary = json.loads((tmp_path / "summary.json").read_text())
    figures = summary["figures"]
    # peak |x1| used to be only inside a note string: now a number, and the note agrees with it
    peak = figures["peak_abs_x1_rad"]
    assert isinstance(peak, float) and 0.005 < peak < 0.008  # 23′
    ballistic = next(c for c in summary["checks"] if c["name"].startswith("ballistic"))
    assert f"{peak * 60 * 180 / math.pi:.2f}′" in ballistic["note"]
    assert all(isinstance(v, (int, float)) or v is None for v in figures.values())
    for key in ("max_abs_alpha_star_rad", "velocity_deviation_error_rad", "linear_departs_after_s"):
        assert isinstance(figures[key], float)
    assert summary["context"]["compass"] == "roitenberg1964"
    assert summary["context"]["latitude_deg"] == pytest.approx(60.0, abs=0.1)
    assert {p.name for p in tmp_path.glob("*.png")} >= {"heading.png", "deviations.png", "gyrosphere.png"}
    assert "heading.png" in (tmp_path / "report.md").read_text()


def test_no_wrap_breaks_course_at_north():
    t = np.arange(6.0)
    x, y = no_wrap(t, np.array([350.0, 355.0, 359.0, 363.0, 368.0, 10.0]))
    assert np.isnan(y).sum() == 1 and np.nanmax(y) < 360 and np.nanmin(y) >= 0
    assert list(np.nan_to_num(y, nan=-1)) == [350.0, 355.0, 359.0, -1, 3.0, 8.0, 10.0]
    assert np.isnan(x).sum() == 1


def test_flagged_spans_grouped():
    t = np.arange(0.0, 100.0, 1.0)
    flagged = np.array([10.0, 11.0, 12.0, 50.0, 51.0])
    assert _flagged_spans(t, flagged) == [(9.5, 12.5), (49.5, 51.5)]


def _recording(v_east: np.ndarray, v_north: np.ndarray, t: np.ndarray):
    from gyrocompass_sim.bag.compare import Recording

    empty = np.zeros(0)
    return Recording(
        path=Path("synthetic"),
        fix_t=t,
        latitude=np.full(t.size, math.radians(46.5)),
        vel_t=t,
        v_east=v_east,
        v_north=v_north,
        dev_t=t,
        alpha_star=np.zeros(t.size),
        ballistic=np.zeros(t.size),
        total=np.zeros(t.size),
        diag_t=empty,
        diag={},
        meta={},
    )


def test_input_noise_from_third_differences_separates_measured_from_simulated_inputs():
    """σ_v of white noise added to the paper's 1°/s turn at 1 Hz is recovered (third differences, robust), the
    noise-free turn reads ~0, and only the noisy one counts as measured inputs (α* tolerance 2e-5 rad)."""
    from gyrocompass_sim.bag.compare import TOLERANCES
    from gyrocompass_sim.bag.voyage_checks import input_noise, measured_inputs
    from gyrocompass_sim.core import roitenberg1964

    t = np.arange(0.0, 1800.0, 1.0)
    course = math.radians(90.0) - 0.01745 * t
    clean_e, clean_n = 15.0 * np.sin(course), 15.0 * np.cos(course)
    rng = np.random.default_rng(7)
    sigma = 0.05
    noisy = _recording(
        clean_e + sigma * rng.standard_normal(t.size), clean_n + sigma * rng.standard_normal(t.size), t
    )
    clean = _recording(clean_e, clean_n, t)
    assert input_noise(noisy) == pytest.approx(sigma, rel=0.1)
    assert input_noise(clean) < 1e-4
    params = roitenberg1964(math.radians(60.0))
    tolerance = TOLERANCES["velocity_deviation_rad"][0]
    assert measured_inputs(noisy, params, tolerance)[0]
    assert not measured_inputs(clean, params, tolerance)[0]
