"""Settling after ISO 22090-1 (DAMPING.md D4): the rule on series with known answers; the damped compass."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gyrocompass_sim.core import (
    Damping,
    LiveSettling,
    ParameterError,
    damped_foundation,
    iso_settling,
    roitenberg1964,
    switch_on,
)
from gyrocompass_sim.core.damped_theory import switch_on_state

HOUR = 3600.0


def test_exponential_decay_settles_when_three_readings_span_the_band():
    """e(t) = 10° e^{−t/1 h}: a triple starting at reading k spans 10°e^{−k/2}(1 − e^{−1}), ≤ 0.7° first for
    k = 5, so the settling time is the 7th reading, 3.5 h; the settle point is the mean of
    10°e^{−(3.5 h + j·20 min)/1 h}, j = 1..10; the envelope time solves e(T) − e(end) = 0.7°."""
    t = np.arange(0.0, 12 * HOUR + 1, 60.0)
    error = np.radians(10.0) * np.exp(-t / HOUR)
    result = iso_settling(t, error)
    assert result.settle_time == 3.5 * HOUR
    assert math.degrees(result.triple_span) == pytest.approx(
        10 * math.exp(-2.5) * (1 - math.exp(-1)), rel=1e-6
    )
    expected_sp = np.mean([10.0 * math.exp(-(3.5 + j / 3)) for j in range(1, 11)])
    assert math.degrees(result.settle_point_error) == pytest.approx(expected_sp, rel=1e-3)
    envelope = -math.log(0.07 + math.exp(-12.0)) * HOUR
    assert result.envelope_settle_time == pytest.approx(envelope, abs=60.0)
    np.testing.assert_allclose(result.reading_times, np.arange(25) * 1800.0)
    np.testing.assert_allclose(np.degrees(result.readings), 10 * np.exp(-np.arange(25) / 2), rtol=1e-9)
    assert result.reason == ""


def test_a_series_that_never_enters_the_band_does_not_settle_and_says_why():
    t = np.arange(0.0, 8 * HOUR + 1, 60.0)
    error = np.radians(5.0) * np.cos(2 * math.pi * t / (84.4 * 60))  # the undamped compass: no decay
    result = iso_settling(t, error)
    assert result.settle_time is None and result.settle_point_error is None
    assert result.envelope_settle_time is None
    assert "no three successive 30-min readings" in result.reason


@settings(max_examples=60, deadline=None)
@given(
    offset_deg=st.floats(-20.0, 20.0),
    amplitude_deg=st.floats(0.0, 40.0),
    decay_h=st.floats(0.3, 2.0),
    period_h=st.floats(0.5, 2.5),
)
def test_a_constant_heading_offset_moves_the_settle_point_and_nothing_else(
    offset_deg, amplitude_deg, decay_h, period_h
):
    t = np.arange(0.0, 10 * HOUR + 1, 120.0)
    error = (
        np.radians(amplitude_deg)
        * np.exp(-t / (decay_h * HOUR))
        * np.cos(2 * math.pi * t / (period_h * HOUR))
    )
    base = iso_settling(t, error)
    moved = iso_settling(t, error + math.radians(offset_deg))
    assert moved.settle_time == base.settle_time
    assert moved.envelope_settle_time == base.envelope_settle_time
    if base.settle_point_error is not None:
        assert moved.settle_point_error == pytest.approx(base.settle_point_error + math.radians(offset_deg))
        assert (
            base.settle_time is not None and base.settle_time >= 3600.0
        )  # the third reading at the earliest


def test_bad_series_are_rejected():
    with pytest.raises(ParameterError, match="strictly increasing"):
        iso_settling(np.array([0.0, 0.0, 1.0]), np.zeros(3))
    with pytest.raises(ParameterError, match="same length"):
        iso_settling(np.arange(3.0), np.zeros(4))


@pytest.mark.parametrize("latitude_deg", [60.0, 70.0])
def test_damped_compass_settles_from_60_degrees_within_6_hours(latitude_deg):
    """A.821: settled within 6 h up to 70°, settle-point error ≤ 0.75°·sec φ; the undamped compass never."""
    lat = math.radians(latitude_deg)
    run = switch_on(roitenberg1964(lat).with_damping(Damping()), lat, math.radians(60.0), 10 * HOUR)
    result = iso_settling(run.t, run.x[0])
    assert result.settle_time is not None and result.settle_time <= 6 * HOUR
    assert abs(math.degrees(result.settle_point_error)) < 0.75 / math.cos(lat)
    undamped = switch_on(roitenberg1964(lat), lat, math.radians(60.0), 8 * HOUR)
    assert iso_settling(undamped.t, undamped.x[0]).settle_time is None


def test_linear_and_nonlinear_settle_times_agree_for_10_degrees():
    """The nonlinear switch-on from 10° against x(t) = x_ss + e^{At}(x0 − x_ss) of (D.5)."""
    lat = math.radians(60)
    params = roitenberg1964(lat).with_damping(Damping())
    error0 = math.radians(10.0)
    nonlinear = switch_on(params, lat, error0, 8 * HOUR, 60.0)
    df = damped_foundation(lat, params)
    y0 = switch_on_state(lat, params, error0)
    x0 = np.array([error0, 0.0, 0.0, 0.0, y0[4], y0[5]])
    linear = df.response(x0, nonlinear.t)
    a = iso_settling(nonlinear.t, nonlinear.x[0])
    b = iso_settling(nonlinear.t, linear[0])
    assert a.settle_time == b.settle_time == 3.5 * HOUR
    assert abs(a.envelope_settle_time - b.envelope_settle_time) <= 120.0
    assert abs(a.settle_point_error - b.settle_point_error) < math.radians(0.05)


@settings(max_examples=40, deadline=None)
@given(
    amplitude_deg=st.floats(0.0, 40.0),
    decay_h=st.floats(0.3, 2.0),
    period_h=st.floats(0.5, 2.5),
    step_s=st.sampled_from([1.0, 7.0, 60.0, 300.0]),
)
def test_live_settling_agrees_with_the_batch_rule(amplitude_deg, decay_h, period_h, step_s):
    """Streaming the samples one by one gives the batch result of iso_settling (readings and time)."""
    t = np.arange(0.0, 8 * HOUR + 1, step_s)
    error = (
        np.radians(amplitude_deg)
        * np.exp(-t / (decay_h * HOUR))
        * np.cos(2 * math.pi * t / (period_h * HOUR))
    )
    live = LiveSettling()
    for ti, ei in zip(t, error, strict=True):
        live.update(float(ti), float(ei))
    batch = iso_settling(t, error)
    np.testing.assert_allclose(live.readings, batch.readings, rtol=0, atol=1e-12)
    assert live.settle_time == batch.settle_time


def test_live_settling_on_the_damped_compass_and_bad_time_order():
    lat = math.radians(60)
    run = switch_on(roitenberg1964(lat).with_damping(Damping()), lat, math.radians(30.0), 6 * HOUR, 60.0)
    live = LiveSettling()
    states = [live.update(float(ti), float(ei)) for ti, ei in zip(run.t, run.x[0], strict=True)]
    assert live.settle_time == 4.0 * HOUR and states.index(True) == int(4.0 * HOUR / 60.0)
    with pytest.raises(ParameterError, match="not after"):
        live.update(float(run.t[-1]), 0.0)
