"""Damping (DAMPING.md): oil vessel and tilt damping against k = 0, (D.5)–(D.9), the valve, second kind."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.linalg import expm
from scipy.optimize import least_squares

from gyrocompass_sim.core import (
    CompassParameters,
    Damping,
    DampingConstants,
    Leg,
    LegSequence,
    ModelConstants,
    MotionInput,
    ParameterError,
    RealTimeStepper,
    Valve,
    damped_foundation,
    damped_rates,
    damped_steady_state,
    design_epsilon,
    fixed_foundation,
    make_damping,
    monte_carlo,
    nonlinear_jacobian,
    random_torque_covariance,
    rates,
    resize_state,
    roitenberg1964,
    simulate,
    space,
)
from gyrocompass_sim.core.damped_theory import reduced_schuler_roots
from gyrocompass_sim.core.dynamics import frame_of
from gyrocompass_sim.core.params import GF_CM, tilt_damping_coefficient

ARCMIN = 180 * 60 / math.pi
U, R, G = 7.2921e-5, 6_371_000.0, 9.81


def w2_over_g(lat: float) -> float:
    """W2/g at rest (1.14): RU² sin φ cos φ / g."""
    return R * U * U * math.sin(lat) * math.cos(lat) / G


def nearest(roots: np.ndarray, target: complex) -> complex:
    return complex(min(roots, key=lambda z: abs(z - target)))


# --- k = 0 and validation ---

angles = st.floats(-0.5, 0.5)
velocities = st.floats(-20.0, 20.0)
accelerations = st.floats(-0.5, 0.5)


@settings(max_examples=200, deadline=None)
@given(
    alpha=angles,
    beta=st.floats(-0.02, 0.02),
    gamma=st.floats(-0.05, 0.05),
    delta=st.floats(-0.2, 0.6),
    b_ns=st.floats(-0.05, 0.05),
    b_ew=st.floats(-0.05, 0.05),
    latitude=st.floats(-1.4, 1.4),
    v_e=velocities,
    v_n=velocities,
    a_e=accelerations,
    a_n=accelerations,
    driver=st.sampled_from(["apparent", "geometric"]),
)
def test_k_zero_reproduces_the_paper_rates_exactly(
    alpha, beta, gamma, delta, b_ns, b_ew, latitude, v_e, v_n, a_e, a_n, driver
):
    """With k_ns = k_ew = k_t = 0 the first four damped rates are the undamped (1.25) rates, bit for bit."""
    params = roitenberg1964(math.radians(60)).with_damping(Damping(0.0, 0.0, 500.0, 0.0, driver))
    motion = MotionInput(latitude, v_e, v_n, a_e, a_n)
    constants = ModelConstants.from_parameters(params)
    state = (alpha, beta, gamma, delta)
    six = damped_rates((*state, b_ns, b_ew), motion, constants, DampingConstants.from_parameters(params))
    assert six[:4] == rates(state, motion, constants)


@settings(max_examples=200, deadline=None)
@given(
    state=st.tuples(angles, st.floats(-0.02, 0.02), st.floats(-0.05, 0.05), st.floats(-0.2, 0.6)),
    oil=st.tuples(st.floats(-0.05, 0.05), st.floats(-0.05, 0.05)),
    motion=st.tuples(st.floats(-1.4, 1.4), velocities, velocities, accelerations, accelerations),
    k=st.tuples(st.floats(0.0, 0.99), st.floats(0.0, 0.99), st.floats(0.0, 0.5)),
    driver=st.sampled_from(["apparent", "geometric"]),
    valve=st.sampled_from([0.0, 1.0]),
)
def test_damped_rates_equal_1_25_with_the_oil_moments_as_external_moments(
    state, oil, motion, k, driver, valve
):
    """Second formulation: the one-pass damped rates against (1.25) of dynamics.rates with the moments of
    (D.3)/(D.4) built from the direction cosines (PHYSICS.md §1.2), projected on ζ̂, x̂*, ẑ as vectors."""
    params = roitenberg1964(math.radians(60)).with_damping(Damping(k[0], k[1], 700.0, k[2], driver))
    m = MotionInput(*motion)
    constants = ModelConstants.from_parameters(params)
    dc = DampingConstants.from_parameters(params)
    a, b, g, _ = state
    sa, ca, sb, cb, sg, cg = math.sin(a), math.cos(a), math.sin(b), math.cos(b), math.sin(g), math.cos(g)
    x_row = np.array([-ca * cg + sa * sb * sg, -sa * cg - ca * sb * sg, cb * sg])
    z_row = np.array([-sa * cb, ca * cb, sb])
    w = np.array(frame_of(m, constants)[3:]) if driver == "apparent" else np.zeros(3)
    apparent_up = np.array([w[0], w[1], G + w[2]]) / math.hypot(w[0], w[1], G + w[2])  # −g_eff/G (D.1)
    theta_ns, theta_ew = math.asin(z_row @ apparent_up), math.asin(x_row @ apparent_up)
    lp = params.pendulous_moment
    vector = -k[0] * lp * oil[0] * x_row + k[1] * lp * oil[1] * z_row  # (D.3)
    nodal = np.array([-ca, -sa, 0.0])
    moments = (vector[2] - k[2] * lp * theta_ns, vector @ nodal, vector @ z_row, 0.0)
    expected = rates(state, m, constants, moments)
    got = damped_rates((*state, *oil), m, constants, dc, valve)
    scale = max(abs(v) for v in expected) + 1e-12
    np.testing.assert_allclose(got[:4], expected, rtol=0, atol=1e-12 * scale)
    assert got[4] == pytest.approx(valve / 700.0 * (theta_ns - oil[0]), abs=1e-15)
    assert got[5] == pytest.approx(valve / 700.0 * (theta_ew - oil[1]), abs=1e-15)


def test_k_zero_run_equals_the_undamped_run_and_the_4_state_path_is_unchanged():
    """A whole RK4 run with k = 0 equals the undamped run exactly; an undamped result has no oil columns."""
    lat = math.radians(60)
    scenario = LegSequence(15.0, math.radians(90), (Leg(math.radians(200), 15.0, hold=60.0),))
    undamped = simulate(roitenberg1964(lat), scenario, lat, 600.0, 10.0)
    zero = simulate(roitenberg1964(lat).with_damping(Damping(0.0, 0.0)), scenario, lat, 600.0, 10.0)
    for name in ("alpha", "beta", "gamma", "delta", "latitude"):
        assert np.array_equal(getattr(undamped, name), getattr(zero, name)), name
    assert undamped.b_ns is None and undamped.valve_open is None
    assert zero.b_ns is not None and np.all(zero.valve_open)


@pytest.mark.parametrize(
    ("kwargs", "name", "allowed"),
    [
        ({"k_ns": 1.0}, "damping.k_ns", "[0, 1)"),
        ({"k_ns": -0.1}, "damping.k_ns", "[0, 1)"),
        ({"k_ew": 1.5}, "damping.k_ew", "[0, 1)"),
        ({"tau": 0.0}, "damping.tau", "(0, inf)"),
        ({"tau": -3.0}, "damping.tau", "(0, inf)"),
        ({"k_t": float("nan")}, "damping.k_t", "[0, 1)"),
        ({"driver": "magnetic"}, "damping.driver", "apparent, geometric"),
    ],
)
def test_parameter_errors_name_the_parameter_its_value_and_the_range(kwargs, name, allowed):
    with pytest.raises(ParameterError) as error:
        Damping(**kwargs)
    message = str(error.value)
    assert name in message and allowed in message
    assert repr(next(iter(kwargs.values()))) in message


@settings(max_examples=100, deadline=None)
@given(k=st.floats(allow_nan=False, allow_infinity=False, width=64))
def test_k_is_accepted_exactly_on_0_to_1(k):
    if 0.0 <= k < 1.0:
        assert Damping(k_ns=k, k_ew=k).k_ns == k
    else:
        with pytest.raises(ParameterError, match=r"damping\.k_ns"):
            Damping(k_ns=k)


def test_valve_and_damping_names_are_validated():
    with pytest.raises(ParameterError, match="valve = 'ajar'"):
        Valve("ajar")
    with pytest.raises(ParameterError, match="valve.hold_time"):
        Valve("auto", hold_time=-1.0)
    with pytest.raises(ParameterError, match="damping = 'sponge'"):
        make_damping("sponge")
    with pytest.raises(ParameterError, match="tilt_damping_ratio"):
        make_damping("tilt", tilt_damping_ratio=1.0)


def test_defaults_are_those_of_damping_md_and_the_presets_stay_undamped():
    d = Damping()
    assert (d.k_ns, d.k_ew, d.k_t, d.driver) == (0.70, 0.70, 0.0, "apparent")
    assert d.tau == pytest.approx(math.sqrt(R / G)) and d.tau * math.sqrt(G / R) == pytest.approx(
        1.0
    )  # ντ = 1
    assert roitenberg1964().damping is None and space().damping is None
    assert make_damping("none") is None


# --- settled state (D.6), (D.4) ---


def low_latitude_compass(lat: float) -> CompassParameters:
    """The paper's 2B and κ with lP / 2: (5.4) has a solution at 30° (the paper's lP needs ≳ 47°)."""
    lp = 3380 * GF_CM
    eps = design_epsilon(lat, 219_000 * GF_CM, 140 * GF_CM, lp)
    return CompassParameters(219_000 * GF_CM, 140 * GF_CM, lp, eps, name="half-lP")


@pytest.mark.parametrize("latitude_deg", [60.0, 70.0, 30.0])
def test_settled_state_has_no_heading_error_and_the_tilt_of_d6(latitude_deg):
    """Oil vessel at rest: x1 = 0 to 1e-12 rad, β_ss = k (W2/g)/(1 − k − Ω²/μ²) (D.6) within 0.5 %, the oil
    at rest on the apparent vertical; and a 12-h nonlinear run from a 1° switch-on error ends there."""
    lat = math.radians(latitude_deg)
    base = low_latitude_compass(lat) if latitude_deg < 40 else roitenberg1964(lat)
    params = base.with_damping(Damping())
    y = damped_steady_state(MotionInput(lat), params)
    ff = fixed_foundation(lat, base)
    beta_d6 = 0.7 * w2_over_g(lat) / (1 - 0.7 - ff.frame_rate**2 / ff.mu**2)
    assert abs(y[0]) < 1e-12
    assert y[1] == pytest.approx(beta_d6, rel=5e-3)
    assert y[4] == pytest.approx(y[1] + w2_over_g(lat), rel=5e-3)  # b_ns = β_ss + W2/g
    assert abs(y[5]) < 1e-12  # b_ew = 0
    stepper = RealTimeStepper(params, (y[0] + math.radians(1.0), 0.0, 0.0, y[3]), max_step=2.0,
                              motion=MotionInput(lat))  # fmt: skip
    for _ in range(12 * 60):
        end = stepper.step(60.0, MotionInput(lat))
    assert abs(end[0]) < 1e-8
    assert end[1] == pytest.approx(y[1], abs=1e-8)


@pytest.mark.parametrize("latitude_deg", [60.0, 70.0])
def test_tilt_damping_settles_off_the_meridian_at_minus_kt_tan_phi(latitude_deg):
    lat = math.radians(latitude_deg)
    params = roitenberg1964(lat).with_damping(make_damping("tilt", tilt_damping_ratio=0.33, latitude=lat))
    k_t = params.damping.k_t
    assert k_t == pytest.approx(2 * 0.33 * U * math.cos(lat) / math.sqrt(G / R))  # (D.4)
    y = damped_steady_state(MotionInput(lat), params)
    assert y[0] == pytest.approx(-k_t * math.tan(lat), rel=1e-2)


# --- roots (D.5), (D.7), (D.8) and the nonlinear Jacobian ---


@pytest.mark.parametrize("latitude_deg", [60.0, 70.0])
def test_six_roots_from_the_jacobian_the_matrix_and_the_polynomial_agree(latitude_deg):
    """Jacobian of the nonlinear rates at the settled state vs (D.5): 0.5 %; (D.7) vs (D.5): 1 %."""
    lat = math.radians(latitude_deg)
    params = roitenberg1964(lat).with_damping(Damping())
    df = damped_foundation(lat, params)
    jac, _, _ = nonlinear_jacobian(lat, params)
    jac_roots = np.linalg.eigvals(jac)
    assert len(df.roots_matrix) == 6 and np.all(df.roots_matrix.real < 0)
    for root in df.roots_matrix:
        assert abs(nearest(jac_roots, root) / root - 1) < 5e-3
        assert abs(nearest(df.roots_polynomial, root) / root - 1) < 1e-2
    # The matrix roots really are roots of (D.7)'s determinant form: det(λI − A) = 0.
    for root in df.roots_matrix:
        assert abs(np.linalg.det(root * np.eye(6) - df.matrix)) < 1e-9 * np.prod(np.abs(df.roots_matrix))


@pytest.mark.parametrize("latitude_deg", [60.0, 70.0, 80.0])
def test_reduced_schuler_mode_d8_matches_the_schuler_pair(latitude_deg):
    """(D.8) against the Schuler pair of (D.5) (1 %); the closed form of the reduced cubic at ντ = 1:
    s³ + s² + s + (1 − k) = 0 with s = λ/ν."""
    lat = math.radians(latitude_deg)
    df = damped_foundation(lat, roitenberg1964(lat).with_damping(Damping()))
    schuler = df.modes[0]
    reduced = df.reduced_schuler_mode()
    assert reduced.damped_period == pytest.approx(schuler.damped_period, rel=1e-2)
    assert reduced.decay_time == pytest.approx(schuler.decay_time, rel=1e-2)
    nu = math.sqrt(G / R)
    cubic = np.roots([1.0, 1.0, 1.0, 0.3]) * nu
    np.testing.assert_allclose(
        np.sort_complex(cubic), np.sort_complex(reduced_schuler_roots(nu, 0.7, 1 / nu))
    )


@settings(max_examples=40, deadline=None)
@given(k=st.floats(0.01, 0.99), tau_factor=st.floats(0.05, 20.0))
def test_d8_is_damped_for_every_k_in_0_1_and_every_tau(k, tau_factor):
    nu = math.sqrt(G / R)
    assert np.all(reduced_schuler_roots(nu, k, tau_factor / nu).real < 0)


def test_azimuth_damping_lengthens_the_period_and_tilt_damping_does_not():
    """(D.8): the oil vessel on a Schuler-tuned compass lengthens the period (103 min vs 84.5); tilt damping
    with ζ = 0.33 gives about 3:1 per swing at about the undamped period √(1 − ζ²)⁻¹ × 84.5 min."""
    lat = math.radians(60)
    undamped = fixed_foundation(lat, roitenberg1964(lat))
    oil = damped_foundation(lat, roitenberg1964(lat).with_damping(Damping())).modes[0]
    assert oil.damped_period > 1.15 * undamped.period1
    tilt_params = roitenberg1964(lat).with_damping(
        make_damping("tilt", tilt_damping_ratio=0.33, latitude=lat)
    )
    tilt = damped_foundation(lat, tilt_params).modes[0]
    assert tilt.damped_period == pytest.approx(undamped.period1 / math.sqrt(1 - 0.33**2), rel=0.02)
    assert tilt.ratio_per_swing == pytest.approx(math.exp(0.33 * math.pi / math.sqrt(1 - 0.33**2)), rel=0.03)


# --- nonlinear free oscillation, fitted ---


def six_mode_model(q: np.ndarray, t: np.ndarray) -> np.ndarray:
    s1, w1, a1, b1, s2, w2, a2, b2, r1, c1, r2, c2 = q
    return (
        np.exp(-s1 * t) * (a1 * np.cos(w1 * t) + b1 * np.sin(w1 * t))
        + np.exp(-s2 * t) * (a2 * np.cos(w2 * t) + b2 * np.sin(w2 * t))
        + c1 * np.exp(-r1 * t)
        + c2 * np.exp(-r2 * t)
    )


@pytest.mark.parametrize(("offset_deg", "tolerance"), [(1.0, 0.01), (10.0, 0.02), (30.0, 0.02)])
def test_nonlinear_free_oscillation_has_the_damped_period_and_decay_of_the_linear_theory(
    offset_deg, tolerance
):
    """8 h of the nonlinear model at 60° from the settled state with a heading offset; x1(t) fitted by least
    squares with two damped pairs and two exponentials (the six roots' form), started at the linear roots."""
    lat = math.radians(60)
    params = roitenberg1964(lat).with_damping(Damping())
    df = damped_foundation(lat, params)
    schuler, fast = df.modes
    oil = df.oil_time_constants
    y_ss = np.array(damped_steady_state(MotionInput(lat), params))
    offset = math.radians(offset_deg)
    stepper = RealTimeStepper(params, tuple(y_ss + np.array([offset, 0, 0, 0, 0, 0])), max_step=1.0)
    dt, n = 60.0, 480
    t = np.arange(1, n + 1) * dt
    x1 = np.array([stepper.step(dt, MotionInput(lat))[0] - y_ss[0] for _ in range(n)]) / offset
    u = 1e-3  # parameters in units of 1e-3 s⁻¹
    scale = np.array([u, u, 1, 1, u, u, 1, 1, u, 1, u, 1])
    q0 = [-schuler.root.real / u, schuler.root.imag / u, 0.5, 0.0, -fast.root.real / u, fast.root.imag / u,
          0.0, 0.0, 1 / oil[0] / u, 0.3, 1 / oil[1] / u, 0.2]  # fmt: skip
    fit = least_squares(lambda q: six_mode_model(q * scale, t) - x1, q0, x_scale="jac")
    sigma, omega = fit.x[0] * u, fit.x[1] * u
    assert np.sqrt(np.mean(fit.fun**2)) < 1e-3
    assert 2 * math.pi / omega == pytest.approx(schuler.damped_period, rel=tolerance)
    assert 1 / sigma == pytest.approx(schuler.decay_time, rel=tolerance)


# --- valve ---


def turn_360(start: float = 60.0, speed: float = 15.0) -> LegSequence:
    """A full turn to starboard at 1°/s (three 120° legs) after ``start`` s on course 090°, at ``speed``."""
    rate = math.radians(1.0)
    legs = (Leg(math.radians(90), speed, hold=start),) + tuple(
        Leg(math.radians(90 + 120 * k), speed, turn_rate=rate) for k in (1, 2, 3)
    )
    return LegSequence(speed, math.radians(90), legs)


def test_valve_closed_holds_the_oil_and_auto_reopens_after_the_hold():
    lat = math.radians(60)
    params = roitenberg1964(lat).with_damping(Damping())
    scenario = turn_360()
    closed = simulate(params, scenario, lat, 1800.0, 10.0, valve=Valve("closed"), start="steady")
    assert np.all(closed.b_ns == closed.b_ns[0]) and np.all(closed.b_ew == closed.b_ew[0])
    assert not np.any(closed.valve_open)
    opened = simulate(params, scenario, lat, 1800.0, 10.0, valve=Valve("open"), start="steady")
    assert np.ptp(opened.b_ns) > 1e-3  # the oil flows in the turn
    auto = simulate(params, scenario, lat, 1800.0, 10.0, valve=Valve("auto", hold_time=300.0), start="steady")
    shut = ~auto.valve_open
    assert auto.t[shut][0] == 60.0 and auto.t[shut][-1] == 710.0  # turn 60–420 s, + 300 s hold
    assert np.all(auto.b_ns[shut] == auto.b_ns[0])  # frozen while closed
    assert np.ptp(auto.b_ns[auto.t >= 720.0]) > 0.0  # flows again


def test_stepper_valve_closes_in_a_turn_and_reopens_after_the_hold():
    lat = math.radians(60)
    params = roitenberg1964(lat).with_damping(Damping())
    stepper = RealTimeStepper(params, (0.0, 0.0, 0.0, 0.0), valve=Valve("auto", hold_time=120.0),
                              motion=MotionInput(lat))  # fmt: skip
    turning = MotionInput(lat, 15.0, 0.0, 0.0, -15.0 * math.radians(1.0))  # ψ' = 1°/s
    steady = MotionInput(lat, 15.0, 0.0)
    states = []
    for k in range(400):
        stepper.step(1.0, turning if k < 100 else steady)
        states.append((stepper.valve_open, stepper.state[4]))
    assert states[0][0] is False and states[99][0] is False
    assert states[218][0] is False and states[220][0] is True  # last manoeuvre at t = 99 s, hold 120 s
    assert states[150][1] == states[0][1]  # frozen oil


def test_rk4_and_dop853_agree_with_damping_and_the_auto_valve():
    lat = math.radians(70)
    params = space().with_damping(Damping())
    scenario = turn_360()
    rk4 = simulate(params, scenario, lat, 1500.0, 30.0, max_step=0.5, valve=Valve("auto"), start="steady")
    dop = simulate(
        params, scenario, lat, 1500.0, 30.0, method="adaptive", valve=Valve("auto"), start="steady"
    )
    for name in ("alpha", "beta", "gamma", "delta", "b_ns", "b_ew"):
        assert np.max(np.abs(getattr(rk4, name) - getattr(dop, name))) < 1e-9, name
    assert np.array_equal(rk4.valve_open, dop.valve_open)


def test_linear_damped_model_follows_the_nonlinear_one_early_in_a_turn():
    lat = math.radians(60)
    params = roitenberg1964(lat).with_damping(Damping())
    scenario = turn_360(start=0.0)
    nonlinear = simulate(params, scenario, lat, 600.0, 10.0)
    linear = simulate(params, scenario, lat, 600.0, 10.0, model="linear")
    early = nonlinear.t <= 60.0
    scale = np.max(np.abs(nonlinear.x[0][early]))
    assert np.max(np.abs(nonlinear.x[0][early] - linear.x[0][early])) < 0.03 * scale
    assert np.max(np.abs(nonlinear.b_ns[early] - linear.b_ns[early])) < 0.03 * np.max(np.abs(nonlinear.b_ns))


# --- second kind ---


def second_kind(params: CompassParameters, valve: str) -> float:
    """Peak |x1| [rad] over 3 h: settled on 090° at 15 m/s, 360° turn at 1°/s from t = 60 s."""
    lat = math.radians(60)
    start = "zero" if params.damping is None else "steady"
    run = simulate(
        params, turn_360(), lat, 3 * 3600.0, 10.0, valve=Valve(valve, hold_time=300.0), start=start
    )
    return float(np.max(np.abs(run.x[0])))


def test_second_kind_error_of_the_space_compass():
    """Undamped: zero (3.8). Oil, valve open: tens of arcminutes; closed for the turn + 5 min: a few
    arcminutes at most; geometric driver: zero to 1e-6 rad."""
    lat = math.radians(60)
    assert second_kind(space(), "open") < 1e-9
    assert 10.0 < second_kind(space().with_damping(Damping()), "open") * ARCMIN < 100.0
    assert second_kind(space().with_damping(Damping()), "auto") * ARCMIN < 3.0
    assert second_kind(space().with_damping(Damping(driver="geometric")), "open") < 1e-6
    del lat


# --- random torque (D.9) ---


def test_covariance_grows_to_the_lyapunov_solution():
    """P(12 h) of Van Loan's exponential → P∞ (0.1 %); P(t) = P∞ − e^{At} P∞ e^{Aᵀt} (a second formula)."""
    lat = math.radians(60)
    cov = random_torque_covariance(lat, roitenberg1964(lat).with_damping(Damping()), 1e-6)
    assert cov.p_inf is not None
    np.testing.assert_allclose(np.diag(cov.at(12 * 3600.0)), np.diag(cov.p_inf), rtol=1e-3)
    t = 3600.0
    e = expm(cov.a * t)
    np.testing.assert_allclose(
        cov.at(t), cov.p_inf - e @ cov.p_inf @ e.T, rtol=1e-6, atol=1e-9 * np.max(cov.p_inf)
    )
    residual = cov.a @ cov.p_inf + cov.p_inf @ cov.a.T + 1e-6 * np.outer(cov.b, cov.b)
    assert np.max(np.abs(residual)) < 1e-9 * np.max(np.abs(1e-6 * np.outer(cov.b, cov.b)))


def test_monte_carlo_with_damping_agrees_with_p_infinity():
    """Nonlinear Monte Carlo (1000 runs, 6 h, RK4 4 s) against P∞ of (D.9) within 3 standard errors
    (the sample variance of N normal draws has a relative standard error √(2/(N−1)))."""
    lat = math.radians(60)
    params = roitenberg1964(lat).with_damping(Damping())
    runs, psd = 1000, 1e-6
    result = monte_carlo(params, lat, runs, 6 * 3600.0, 3 * 3600.0, (0.0, 0.0, psd, 0.0), seed=11, step=4.0)
    cov = random_torque_covariance(lat, params, psd)
    tolerance = 3 * math.sqrt(2 / (runs - 1))
    ratio = result.variance[:, -1] / np.diag(cov.p_inf)[:4]
    assert np.all(np.abs(ratio - 1) < tolerance), ratio
    oil_ratio = result.oil_variance[:, -1] / np.diag(cov.p_inf)[4:]
    assert np.all(np.abs(oil_ratio - 1) < tolerance), oil_ratio
    assert np.all(result.valve_open)


def test_bounded_heading_variance_needs_the_east_west_pair():
    """k_ew = 0: the fast pair is almost undamped and the heading variance in 12 h is far above the ring
    vessel's bounded one."""
    lat = math.radians(60)
    ring = damped_foundation(lat, roitenberg1964(lat).with_damping(Damping()))
    ns_only = damped_foundation(lat, roitenberg1964(lat).with_damping(Damping(k_ew=0.0)))
    assert ns_only.modes[1].decay_time > 10 * ring.modes[1].decay_time
    p_ring = random_torque_covariance(lat, roitenberg1964(lat).with_damping(Damping()), 1e-6)
    p_ns = random_torque_covariance(lat, roitenberg1964(lat).with_damping(Damping(k_ew=0.0)), 1e-6)
    day, half = p_ns.at(24 * 3600.0)[0, 0], p_ns.at(12 * 3600.0)[0, 0]
    assert day > 1.5 * half and day > 5 * p_ring.p_inf[0, 0]  # still growing, nearly linearly
    assert p_ring.at(24 * 3600.0)[0, 0] == pytest.approx(p_ring.p_inf[0, 0], rel=1e-6)
    assert tilt_damping_coefficient(0.0, lat) == 0.0


def test_state_grows_and_shrinks_with_the_damping_setting():
    """Switching damping on at run time adds the oil at rest (b = θ of the state on the steady course);
    switching it off drops b; the 4-state part is untouched both ways."""
    lat = math.radians(60)
    undamped = roitenberg1964(lat)
    damped = undamped.with_damping(Damping())
    motion = MotionInput(lat, 10.0, 2.0, 0.3, -0.2)
    four = (0.01, 0.002, -0.001, 0.2)
    six = resize_state(four, damped, motion)
    assert six[:4] == four
    assert six[4] == pytest.approx(0.002 + w2_over_g(lat), abs=2e-4)  # θ_ns ≈ β + W2/g (+ Coriolis)
    assert resize_state(six, undamped, motion) == four
    assert resize_state(six, damped, motion) == six
    with pytest.raises(ParameterError, match="5 entries"):
        resize_state((0.0,) * 5, damped, motion)
    with pytest.raises(ParameterError, match="motion="):
        RealTimeStepper(damped, four)
    with pytest.raises(ParameterError, match="needs 6"):
        RealTimeStepper(damped, (0.0,) * 5)
    assert RealTimeStepper(damped, six).state == six
