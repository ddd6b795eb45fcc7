"""Integrators and scenarios: convergence, agreement between paths, analytic derivatives, headings."""

import math

import numpy as np
import pytest

from gyrocompass_sim.core import (
    Circulation,
    Leg,
    LegSequence,
    MotionInput,
    ParameterError,
    RealTimeStepper,
    SteadyCourse,
    course_change,
    roitenberg1964,
    simulate,
    speed_change,
)
from gyrocompass_sim.core.equilibrium import zero_start

LAT = math.radians(60)
SCENARIOS = {
    "steady": SteadyCourse(12.0, math.radians(30)),
    "circulation": Circulation(15.0, math.pi / 2, 0.01745, start_time=25.0),
    "speed-change": speed_change(math.radians(10), 2.0, 14.0, 0.2, 30.0),
    "course-change": course_change(10.0, math.radians(350), math.radians(80), math.radians(2), 15.0),
    "legs": LegSequence(
        5.0, 0.0, (Leg(math.radians(90), 10.0, hold=60.0), Leg(math.radians(200), 3.0, hold=10.0))
    ),
}


@pytest.mark.parametrize("name", SCENARIOS)
def test_scenario_accelerations_are_the_derivatives_of_the_velocities(name):
    scenario = SCENARIOS[name]
    h = 1e-4
    breaks = scenario.breakpoints(400.0)
    for t in np.linspace(0.5, 399.5, 97):
        if any(abs(t - b) < 2 * h for b in breaks):
            continue
        v0, v1, vm = scenario.velocity(t - h), scenario.velocity(t + h), scenario.velocity(t)
        assert (v1.v_east - v0.v_east) / (2 * h) == pytest.approx(vm.a_east, abs=1e-6)
        assert (v1.v_north - v0.v_north) / (2 * h) == pytest.approx(vm.a_north, abs=1e-6)
        assert math.atan2(vm.v_east, vm.v_north) % (2 * math.pi) == pytest.approx(vm.course, abs=1e-9)


def test_leg_sequence_reaches_its_legs():
    scenario = SCENARIOS["legs"]
    end = scenario.velocity(1000.0)
    assert math.hypot(end.v_east, end.v_north) == pytest.approx(3.0)
    assert end.course == pytest.approx(math.radians(200))


@pytest.mark.parametrize("name", ["circulation", "speed-change", "course-change", "legs"])
def test_fixed_step_rk4_agrees_with_adaptive_dop853(name):
    """Two independent integrators (RK4 at 0.5 s aligned to breakpoints, DOP853 restarted there) agree."""
    params = roitenberg1964(LAT)
    rk4 = simulate(params, SCENARIOS[name], LAT, 900.0, 30.0, max_step=0.5)
    dop = simulate(params, SCENARIOS[name], LAT, 900.0, 30.0, method="adaptive")
    for a, b in (
        (rk4.alpha, dop.alpha),
        (rk4.beta, dop.beta),
        (rk4.gamma, dop.gamma),
        (rk4.delta, dop.delta),
    ):
        assert np.max(np.abs(a - b)) < 1e-9


def test_rk4_converges_at_fourth_order():
    params = roitenberg1964(LAT)
    scenario = SCENARIOS["circulation"]
    reference = simulate(params, scenario, LAT, 600.0, 60.0, method="adaptive")
    errors = []
    for step in (4.0, 2.0):
        run = simulate(params, scenario, LAT, 600.0, 60.0, max_step=step)
        errors.append(np.max(np.abs(run.delta - reference.delta)))
    assert 10.0 < errors[0] / errors[1] < 24.0  # 2^4 = 16


def test_real_time_stepper_matches_simulate_with_held_inputs():
    """The stepper with constant inputs and simulate() on a steady course are the same integration."""
    params = roitenberg1964(LAT)
    scenario = SteadyCourse(15.0, math.radians(90))
    offline = simulate(params, scenario, LAT, 600.0, 10.0, fixed_latitude=True, max_step=0.5)
    v = scenario.velocity(0.0)
    motion = MotionInput(LAT, v.v_east, v.v_north)
    stepper = RealTimeStepper(params, zero_start(motion, params), max_step=0.5)
    for k in range(1, len(offline.t)):
        state = stepper.step(10.0, motion)
        assert state == pytest.approx(
            (offline.alpha[k], offline.beta[k], offline.gamma[k], offline.delta[k]), abs=1e-13
        )


def test_latitude_follows_v_north_over_r():
    params = roitenberg1964(LAT)
    result = simulate(params, SteadyCourse(10.0, 0.0), LAT, 3600.0, 600.0)
    expected = LAT + 10.0 * result.t / params.earth.radius
    np.testing.assert_allclose(result.latitude, expected, rtol=0, atol=1e-12)
    fixed = simulate(params, SteadyCourse(10.0, 0.0), LAT, 3600.0, 600.0, fixed_latitude=True)
    assert np.all(fixed.latitude == LAT)


def test_headings_follow_the_sign_convention():
    """Steaming north: α* > 0 and the indicated heading ψ + α reads high; the corrected one removes α*."""
    params = roitenberg1964(LAT)
    result = simulate(params, SteadyCourse(15.0, math.radians(2.0)), LAT, 60.0, 10.0, start="steady")
    psi = result.course
    assert np.all(result.alpha_star > 0)
    indicated = np.degrees(np.unwrap(result.heading_indicated))
    np.testing.assert_allclose(indicated, np.degrees(psi + result.alpha), atol=1e-9)
    corrected_error = np.degrees(np.angle(np.exp(1j * (result.heading_corrected - psi))))
    np.testing.assert_allclose(corrected_error, np.degrees(result.x[0]), atol=1e-9)


def test_random_torque_is_reproducible_from_its_seed():
    params = roitenberg1964(LAT)
    kwargs = dict(torque_psd=(0.0, 0.0, 1e-5, 0.0), max_step=1.0)
    a = simulate(params, SteadyCourse(), LAT, 300.0, 10.0, seed=3, **kwargs)
    b = simulate(params, SteadyCourse(), LAT, 300.0, 10.0, seed=3, **kwargs)
    c = simulate(params, SteadyCourse(), LAT, 300.0, 10.0, seed=4, **kwargs)
    assert np.array_equal(a.delta, b.delta)
    assert not np.array_equal(a.delta, c.delta)


def test_stepper_rejects_bad_inputs():
    params = roitenberg1964(LAT)
    stepper = RealTimeStepper(params, zero_start(MotionInput(LAT), params))
    with pytest.raises(ParameterError, match="v_north"):
        stepper.step(0.1, MotionInput(LAT, 1.0, float("nan")))
    with pytest.raises(ParameterError, match="latitude"):
        stepper.step(0.1, MotionInput(math.radians(86.0)))
    with pytest.raises(ParameterError, match="dt"):
        stepper.step(-0.1, MotionInput(LAT))
    with pytest.raises(ParameterError, match="max_step_s"):
        RealTimeStepper(params, (0, 0, 0, 0), max_step=0.0)
    with pytest.raises(ParameterError, match="torque_psd"):
        RealTimeStepper(params, (0, 0, 0, 0), torque_psd=(0, 0, -1, 0))


def test_recorded_motion_reproduces_the_analytic_scenario():
    """Round trip: a circulation sampled at 10 Hz and re-interpolated gives the same compass response."""
    from gyrocompass_sim.core.recorded import RecordedMotion

    scenario = Circulation(15.0, math.pi / 2, 0.01745)
    t = np.arange(0.0, 900.01, 0.1)
    samples = [scenario.velocity(float(x)) for x in t]
    recorded = RecordedMotion(
        t, np.array([s.v_east for s in samples]), np.array([s.v_north for s in samples])
    )
    params = roitenberg1964(LAT)
    analytic = simulate(params, scenario, LAT, 900.0, 10.0)
    replayed = simulate(params, recorded, LAT, 900.0, 10.0)
    assert np.max(np.abs(analytic.x - replayed.x)) < 1e-10
    noisy = RecordedMotion(t, recorded.v_east + 0.05 * np.sin(7.0 * t), recorded.v_north, smoothing=1.0)
    assert abs(noisy.velocity(400.0).a_east - scenario.velocity(400.0).a_east) < 0.05
