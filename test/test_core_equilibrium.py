"""Equilibrium (3.3), (4.2), the design condition (5.4), the steady start, parameter validation."""

import math

import numpy as np
import pytest

from gyrocompass_sim.core import (
    ModelConstants,
    MotionInput,
    ParameterError,
    design_epsilon,
    equilibrium,
    housing_equilibrium,
    rates,
    resolve,
    roitenberg1964,
    space,
    steady_start,
    zero_start,
)
from gyrocompass_sim.core.equilibrium import NoEquilibriumError
from gyrocompass_sim.core.params import CompassParameters, EarthConstants

U = 7.2921e-5


@pytest.mark.parametrize("latitude_deg", [50.0, 60.0, 70.0, 80.0])
def test_equilibrium_is_a_fixed_point_on_a_fixed_foundation(latitude_deg):
    """At the design latitude, α = α* = 0, β = γ = 0, δ = δ* makes every rate of (1.25) vanish."""
    lat = math.radians(latitude_deg)
    params = roitenberg1964(lat)
    motion = MotionInput(lat)
    state = zero_start(motion, params)
    assert state[0] == 0.0
    rate = np.array(rates(state, motion, ModelConstants.from_parameters(params)))
    assert np.max(np.abs(rate)) < 1e-12 * U


def test_equilibrium_is_not_a_fixed_point_away_from_the_design_latitude():
    """Away from the design latitude Ξ1 ≠ lmRU cos φ and the zero start is forced (§6): α' ≠ 0."""
    params = roitenberg1964(math.radians(60))
    motion = MotionInput(math.radians(65))
    rate = rates(zero_start(motion, params), motion, ModelConstants.from_parameters(params))
    assert abs(rate[0]) > 1e-3 * U


@pytest.mark.parametrize(("latitude_deg", "printed_deg"), [(60.0, 45.23), (70.0, 62.01)])
def test_design_angle_reproduces_the_printed_values(latitude_deg, printed_deg):
    """ε from (5.4) with R = 6371 km matches the paper's 45.23° and 62.01° to 0.1° (PHYSICS.md §10)."""
    assert math.degrees(design_epsilon(math.radians(latitude_deg))) == pytest.approx(printed_deg, abs=0.1)


def test_design_angle_satisfies_its_defining_conditions():
    """(5.4): Ξ1 = 2B cos(ε − δ*) equals lmRU cos φ, and δ* solves (5.2)."""
    lat = math.radians(70)
    params = roitenberg1964(lat)
    speed = params.earth.radius * U * math.cos(lat)
    delta_star = housing_equilibrium(speed, params)
    xi1 = params.angular_momentum * math.cos(params.epsilon - delta_star)
    assert xi1 == pytest.approx(
        params.pendulous_mass_offset * params.earth.radius * U * math.cos(lat), rel=1e-12
    )


def test_housing_equilibrium_solves_4_2_and_space_closed_form():
    params = roitenberg1964(math.radians(60))
    for speed in (0.0, 100.0, 232.0, 260.0):
        d = housing_equilibrium(speed, params)
        lhs = params.angular_momentum * math.sin(params.epsilon - d) * speed / params.earth.radius
        assert lhs == pytest.approx(params.spring_constant * math.sin(d) * math.cos(d), abs=1e-16)
    sp = space()
    speed = 240.0
    # (4.5): sin δ* = lmV / 2B for the space compass.
    assert math.sin(housing_equilibrium(speed, sp)) == pytest.approx(
        sp.pendulous_mass_offset * speed / sp.angular_momentum, rel=1e-12
    )


def test_velocity_deviation_sign_and_value():
    """Steaming north gives α* > 0 (§6): α* = atan(v_N / (RU cos φ + v_E))."""
    params = roitenberg1964(math.radians(60))
    motion = MotionInput(math.radians(60), 0.0, 10.0)
    expected = math.atan(10.0 / (6_371_000 * U * 0.5))
    assert equilibrium(motion, params).alpha_star == pytest.approx(expected, rel=1e-12)
    assert equilibrium(MotionInput(math.radians(60), 0.0, -10.0), params).alpha_star == pytest.approx(
        -expected
    )


def test_steady_start_is_stationary_on_an_east_course():
    """The steady-state start (§6) makes every rate vanish under way (v_N = 0), and has β ≠ 0."""
    lat = math.radians(60)
    params = roitenberg1964(lat)
    motion = MotionInput(lat, 15.0, 0.0)
    state = steady_start(motion, params)
    rate = np.array(rates(state, motion, ModelConstants.from_parameters(params)))
    assert np.max(np.abs(rate)) < 1e-12 * U
    assert abs(state[1]) > 1e-7  # forced tilt, since Ξ1 ≠ lmV under way


def test_space_compass_needs_lmv_below_2b():
    sp = space()
    limit = sp.angular_momentum / sp.pendulous_mass_offset
    with pytest.raises(NoEquilibriumError, match="absolute speed V"):
        housing_equilibrium(limit * 1.01, sp)


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("angular_momentum", 0.0),
        ("spring_constant", -1.0),
        ("pendulous_moment", float("nan")),
        ("epsilon", 2.0),
    ],
)
def test_invalid_parameters_name_the_parameter_value_and_range(field, value):
    good = dict(angular_momentum=21.5, spring_constant=0.0137, pendulous_moment=0.663, epsilon=0.79)
    good[field] = value
    with pytest.raises(ParameterError, match=field) as info:
        CompassParameters(**good)
    assert "range" in str(info.value) or "not a number" in str(info.value)


def test_latitude_limit_and_design_latitude_without_solution():
    params = roitenberg1964(math.radians(60))
    with pytest.raises(ParameterError, match="latitude"):
        equilibrium(MotionInput(math.radians(85.0)), params)
    with pytest.raises(ParameterError, match="design_latitude"):
        design_epsilon(math.radians(30.0))  # lmRU cos φ > 2B: no ε exists


def test_yaml_presets_equal_the_code_presets():
    for name, code in (("roitenberg1964", roitenberg1964(math.radians(60))), ("space", space())):
        from_yaml = resolve(f"{name}.yaml", math.radians(60))
        for field in ("angular_momentum", "spring_constant", "pendulous_moment", "epsilon"):
            assert getattr(from_yaml, field) == pytest.approx(getattr(code, field), rel=1e-8), (name, field)


def test_earth_constants_are_overridable_and_validated():
    earth = EarthConstants(radius=6_378_137.0)
    assert roitenberg1964(math.radians(60), earth=earth).earth.radius == 6_378_137.0
    with pytest.raises(ParameterError, match="earth.gravity"):
        EarthConstants(gravity=0.0)


def test_steady_start_converges_all_round_a_circulation():
    """The steady state exists on every course (§6); the solver must accept it (a regression: hybr
    used to report failure on converged roots for ~1/4 of the courses)."""
    lat = math.radians(60)
    params = roitenberg1964(lat)
    constants = ModelConstants.from_parameters(params)
    for course in np.linspace(0.0, 2 * math.pi, 73):
        motion = MotionInput(lat, 15 * math.sin(course), 15 * math.cos(course))
        state = steady_start(motion, params)
        assert np.max(np.abs(rates(state, motion, constants))) < 1e-14


@pytest.mark.parametrize("damped", [False, True])
def test_newton_steady_state_is_scipys_root(damped):
    """solve_rates (Newton, no scipy) against scipy.optimize.root (hybr) on the same scaled rates: the
    same steady state to 1e-12 rad, undamped (1.25) and damped (D.1)-(D.4), on courses all round."""
    from scipy.optimize import root

    from gyrocompass_sim.core.damping import DampingConstants, damped_rates_from_frame, damped_steady_state
    from gyrocompass_sim.core.dynamics import frame_of, rates_from_frame
    from gyrocompass_sim.sensor.config import PipelineConfig

    lat = math.radians(65)
    params = PipelineConfig(damping="oil").compass_parameters() if damped else roitenberg1964(lat)
    constants = ModelConstants.from_parameters(params)
    for course in np.linspace(0.0, 2 * math.pi, 13):
        motion = MotionInput(lat, 12 * math.sin(course), 12 * math.cos(course))
        frame = frame_of(motion, constants)
        if damped:
            dc = DampingConstants.from_parameters(params)
            state = np.array(damped_steady_state(motion, params))

            def residual(x, frame=frame, dc=dc):
                return np.array(damped_rates_from_frame(*x, frame, constants, dc)) / U
        else:
            state = np.array(steady_start(motion, params))

            def residual(x, frame=frame):
                return np.array(rates_from_frame(*x, frame, constants)) / U

        reference = root(residual, state + 1e-6, method="hybr", options={"xtol": 1e-15}).x
        difference = (state - reference + math.pi) % (2 * math.pi) - math.pi
        assert np.max(np.abs(difference)) < 1e-12
