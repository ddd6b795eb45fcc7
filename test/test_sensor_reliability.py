"""Bad input to the ROS-free sensor (issue 11, items 1, 2, 8, 9, 15), and property-based tests over its
inputs: it never raises, never publishes a non-finite heading or a zero variance, and rejects what a
ship cannot do."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gyrocompass_sim.core import ParameterError
from gyrocompass_sim.sensor.compass import UNKNOWN_VARIANCE, CompassSensor
from gyrocompass_sim.sensor.config import PipelineConfig, validate_parameter
from gyrocompass_sim.sensor.samples import INPUT_VEL, NS, FixSample, VelSample

LAT = math.radians(60.0)


def feed(sensor: CompassSensor, seconds: float, start_s: float = 0.0, velocity=None, latitude=None):
    """10 Hz samples and ticks of a steady course (v_E, v_N = 8, 6 m/s) from ``start_s``; ``velocity``
    and ``latitude`` may override a sample (t -> value or None)."""
    outputs = []
    for k in range(int(round(seconds * 10)) + 1):
        t = int(round((start_s + k / 10) * NS))
        ts = t / NS
        lat = LAT + 6.0 * ts / 6_371_000.0
        if latitude is not None and latitude(ts) is not None:
            lat = latitude(ts)
        ve, vn = 8.0, 6.0
        if velocity is not None and velocity(ts) is not None:
            ve, vn = velocity(ts)
        sensor.take_fix(FixSample(t, lat), t)
        sensor.take_velocity(VelSample(t, ve, vn), INPUT_VEL, t)
        result = sensor.tick(t)
        if result.heading is not None:
            outputs.append(result.heading)
    return outputs


def config(**changes) -> PipelineConfig:
    return PipelineConfig(damping="none", correction="off", output_time="state", **changes)


def test_a_finite_absurd_speed_is_rejected_and_counted_not_integrated():
    """Item 1 (1e200 m/s killed the node in steady_start) and item 2 (300 m/s for 3 s left the compass
    15.6 deg off): both rejected by max_speed_mps, the outputs equal a run without them."""
    clean = feed(CompassSensor(config()), 120.0)
    for speed in (1e200, 300.0, 1e154):
        sensor = CompassSensor(config())

        def bad(ts: float, speed: float = speed):
            return (speed, 0.0) if 40.0 <= ts < 43.0 else None

        outputs = feed(sensor, 120.0, velocity=bad)
        assert sensor.rejected["vel"] == 30
        assert [o.stamp_ns for o in outputs] == [o.stamp_ns for o in clean]
        alpha = np.array([o.alpha for o in outputs])
        assert np.max(np.abs(alpha - np.array([o.alpha for o in clean]))) < 1e-9
        reason = sensor.take_velocity(VelSample(121 * NS, speed, 0.0), INPUT_VEL, 121 * NS)
        assert reason is not None and "above max_speed_mps = 60" in reason


def test_an_impossible_acceleration_and_a_latitude_jump_are_rejected():
    sensor = CompassSensor(config())

    def kick(ts: float):  # 40 m/s more within 0.1 s: below max_speed_mps, far beyond max_acceleration
        return (48.0, 6.0) if abs(ts - 50.0) < 1e-6 else None

    def jump(ts: float):  # 60 deg -> 84.9 deg in 0.1 s (item 2)
        return math.radians(84.9) if abs(ts - 60.0) < 1e-6 else None

    feed(sensor, 100.0, velocity=kick, latitude=jump)
    assert sensor.rejected == {"fix": 1, "vel": 1, "odom": 0}


def test_a_real_change_after_a_gap_is_accepted():
    """The plausibility check compares with the last accepted sample only within input_timeout_s: a
    ship seen again after a gap at another speed is taken (else it would be rejected for ever)."""
    sensor = CompassSensor(config())
    feed(sensor, 30.0)
    feed(sensor, 30.0, start_s=40.0, velocity=lambda ts: (30.0, 6.0))
    assert sensor.rejected["vel"] == 0
    assert sensor.latest is not None and sensor.latest.valid


def test_zero_heading_accuracy_is_refused():
    """Item 8: a variance of exactly 0 (a consumer divides by it) cannot be configured."""
    with pytest.raises(ParameterError, match="heading_accuracy_deg = 0"):
        validate_parameter("heading_accuracy_deg", 0.0)


def test_a_long_gap_restarts_the_integration_and_says_so():
    """Item 9: after a 2-hour gap the state integrated on held motion cannot be trusted: the
    integration restarts from the configured start when the inputs are back (no output until the fit
    window is full), the diagnostics say why, and the integration time starts again."""
    sensor = CompassSensor(config())
    feed(sensor, 60.0)
    assert sensor.latest is not None
    for k in range(1, 7200):  # two hours of ticks without inputs (1 Hz suffices)
        sensor.tick(int((60.0 + k) * NS))
    stale = sensor.status(int(7259 * NS))
    assert stale.state == "inputs stale"
    outputs = feed(sensor, 10.0, start_s=7260.0)
    status = sensor.status(int(7270 * NS))
    assert status.integration_restarts == 1
    # stale from input_timeout_s (2 s) after the last input (at 60 s) to their return (7260 s)
    assert "inputs stale for 7197.0 s" in status.message and "integration restarted" in status.message
    assert outputs, "the compass starts again once the fit window is full"
    assert outputs[0].stamp_ns >= int((7260.0 + 2.0) * NS)  # a fresh start, half a window after the inputs
    assert status.integration_time_s < 10.0


def test_short_gaps_keep_integrating_with_outputs_flagged_stale():
    sensor = CompassSensor(config())
    feed(sensor, 60.0)
    for k in range(1, 30):
        out = sensor.tick(int((60.0 + k) * NS)).heading
        if out is not None and k > 3:
            assert out.variance == UNKNOWN_VARIANCE and not out.valid
    feed(sensor, 10.0, start_s=90.0)
    assert sensor.status(100 * NS).integration_restarts == 0


def test_repeated_fix_stamps_cost_constant_time():
    """Item 15: a repeated stamp replaced the fix history by a copy (O(history) each)."""
    sensor = CompassSensor(config(input_timeout_s=3600.0))
    for k in range(2000):
        sensor.take_fix(FixSample(k * NS // 10, LAT), k * NS // 10)
    kept = len(sensor._fixes)  # noqa: SLF001 - the structure under test
    for _ in range(1000):
        sensor.take_fix(FixSample(1999 * NS // 10, LAT), 1999 * NS // 10)
    assert len(sensor._fixes) == kept  # noqa: SLF001


FLOATS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(min_value=-100.0, max_value=100.0),
    st.sampled_from([0.0, 1e-300, 1e200, -1e200, 300.0]),
)
EVENT = st.tuples(
    st.sampled_from(["fix", "vel", "tick"]),
    st.integers(min_value=-5, max_value=50),  # clock step [0.1 s], negative: jumps back
    FLOATS,
    FLOATS,
)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(EVENT, min_size=1, max_size=120), st.sampled_from(["none", "oil"]))
def test_no_input_sequence_breaks_the_sensor(events, damping):
    """Any sequence of fixes, velocities (NaN, inf, huge, negative) and ticks (clock jumping back and
    forth): no exception, every published heading finite in [0, 2π) with a positive variance, or
    flagged."""
    from gyrocompass_sim.sensor.samples import InputRejected, fix_sample, vel_sample

    sensor = CompassSensor(PipelineConfig(damping=damping))
    now = 10 * NS
    for kind, step, a, b in events:
        now += step * NS // 10
        now = max(now, 0)
        try:
            if kind == "fix":
                sensor.take_fix(fix_sample(now, now, a, 0, sensor.params), now)
            elif kind == "vel":
                sensor.take_velocity(vel_sample(now, now, a, b), INPUT_VEL, now)
        except InputRejected as error:
            sensor.reject(kind, now, str(error))
        out = sensor.tick(now).heading
        if out is not None:
            assert math.isfinite(out.heading) and 0.0 <= out.heading < 2 * math.pi
            assert out.variance > 0.0
            assert math.isfinite(out.rate_of_turn) or not out.supported
