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
