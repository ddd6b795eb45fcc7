"""The compiled prediction step of the sensor (core.present, built ahead of time) against the sensor's
pure-Python midpoint step and rates (a second formulation of the same (1.25)/(D.1)-(D.4) arithmetic),
and a whole sensor run with and without it."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gyrocompass_sim.core import MotionInput
from gyrocompass_sim.core.damping import DampingConstants, damped_rates_from_frame
from gyrocompass_sim.core.dynamics import ModelConstants, frame_of, rates_from_frame
from gyrocompass_sim.core.present import PresentKernel
from gyrocompass_sim.sensor import compass
from gyrocompass_sim.sensor.compass import CompassSensor, _midpoint
from gyrocompass_sim.sensor.config import PipelineConfig
from gyrocompass_sim.sensor.samples import INPUT_VEL, NS, FixSample, VelSample

numba_pycc = pytest.importorskip("numba.pycc", reason="no numba to build the kernel with")


@pytest.fixture(scope="module")
def present_step(aot_dir):
    from gyrocompass_sim.core._aot_build import load

    module = load(aot_dir)
    assert module is not None
    return module.present_step


def _python_step(params, state, valve_open, h, chord, present):
    """The sensor's Python path: the midpoint step on the chord, then α' at the present motion."""
    constants = ModelConstants.from_parameters(params)
    dc = None if params.damping is None else DampingConstants.from_parameters(params)
    valve = 1.0 if valve_open else 0.0
    y = _midpoint(tuple(state), frame_of(MotionInput(*chord), constants), h, constants, dc, valve)
    frame = frame_of(MotionInput(*present), constants)
    if dc is None:
        rate = rates_from_frame(*y, frame, constants)[0]
    else:
        rate = damped_rates_from_frame(*y, frame, constants, dc, valve)[0]
    return y, rate


angle = st.floats(-0.3, 0.3)
motion = st.tuples(
    st.floats(-1.45, 1.45), st.floats(-20, 20), st.floats(-20, 20), st.floats(-1, 1), st.floats(-1, 1)
)


@settings(max_examples=200, deadline=None)
@given(
    damping=st.sampled_from(["none", "oil", "tilt"]),
    alpha=st.floats(-math.pi, math.pi),
    rest=st.tuples(angle, angle, angle, st.floats(-0.01, 0.01), st.floats(-0.01, 0.01)),
    valve_open=st.booleans(),
    h=st.floats(0.01, 3.5),
    chord=motion,
    present=motion,
)
def test_compiled_step_equals_the_python_step(
    present_step, damping, alpha, rest, valve_open, h, chord, present
):
    params = PipelineConfig(damping=damping).compass_parameters()
    state = (alpha, *rest) if params.damping is not None else (alpha, *rest[:3])
    expected, expected_rate = _python_step(params, state, valve_open, h, chord, present)
    got, rate = PresentKernel(present_step, params).step(state, valve_open, h, chord, present)
    assert len(got) == len(state)
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-13)
    assert rate == pytest.approx(expected_rate, rel=1e-9, abs=1e-17)


def _run(damping: str) -> np.ndarray:
    """10 min at 10 Hz at 75°: steady, then a 2°/s turn; the published heading, rate and state."""
    sensor = CompassSensor(PipelineConfig(damping=damping))
    rows = []
    course = 0.0
    for k in range(6000):
        t = k * NS // 10
        if k > 3000:
            course += math.radians(2.0) / 10
        sensor.take_fix(FixSample(t, math.radians(75.0)), t)
        sensor.take_velocity(VelSample(t, 12 * math.sin(course), 12 * math.cos(course)), INPUT_VEL, t)
        out = sensor.tick(t).heading
        if out is not None:
            rows.append((out.stamp_ns, out.heading, out.rate_of_turn, out.alpha, out.beta, out.b_ns, out.x1))
    return np.array(rows)


@pytest.mark.parametrize("damping", ["none", "oil"])
def test_sensor_with_the_compiled_step_equals_the_python_sensor(present_step, monkeypatch, damping):
    monkeypatch.setattr(compass, "present_kernel", lambda params: None)
    python = _run(damping)
    monkeypatch.setattr(compass, "present_kernel", lambda params: PresentKernel(present_step, params))
    compiled = _run(damping)
    assert compiled.shape == python.shape and len(python) > 5900
    np.testing.assert_array_equal(compiled[:, 0], python[:, 0])
    np.testing.assert_allclose(compiled[:, 1:], python[:, 1:], rtol=0, atol=1e-12)
    assert np.ptp(python[:, 1]) > 1.0  # the turn is in it
