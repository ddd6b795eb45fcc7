"""Linear theory: (5.14), (5.24)–(5.28), (6.9), Table 4 of the paper, and the nonlinear model against them."""

import csv
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import quad

from gyrocompass_sim.core import (
    Circulation,
    MotionInput,
    fixed_foundation,
    monte_carlo,
    roitenberg1964,
    simulate,
    space,
    speed_change,
)
from gyrocompass_sim.core.equilibrium import zero_start
from gyrocompass_sim.core.integrate import RealTimeStepper

DATA = Path(__file__).parent / "data"
LATITUDES = [60.0, 70.0, 80.0]


@pytest.fixture(params=["paper60", "paper80", "space60"])
def foundation(request):
    name = request.param
    lat = math.radians(60.0 if name.endswith("60") else 80.0)
    params = space() if name.startswith("space") else roitenberg1964(lat)
    return fixed_foundation(lat, params)


def test_frequencies_are_roots_of_the_characteristic_equation(foundation):
    """det f(iω) = 0 at ω1, ω2 (5.14); (5.17) is close for the ordinary compass, ν ∓ Ω for the space one."""
    for omega in (foundation.omega1, foundation.omega2):
        det = np.linalg.det(foundation.system_matrix(1j * omega))
        scale = np.prod(np.abs(np.linalg.eigvals(foundation.system_matrix(0.0))))
        assert abs(det) < 1e-9 * scale
    if foundation.mu > 2 * foundation.nu:
        approx = foundation.approximate_frequencies()
        assert approx[0] == pytest.approx(foundation.omega1, rel=1e-5)
        assert approx[1] == pytest.approx(foundation.omega2, rel=1e-5)
    else:  # space compass: μ = ν (5.13) and ω = ν ∓ Ω (5.16), up to the approximation (5.8)
        assert foundation.mu == pytest.approx(foundation.nu, rel=2e-3)
        assert foundation.omega1 == pytest.approx(foundation.nu - foundation.frame_rate, rel=2e-3)
        assert foundation.omega2 == pytest.approx(foundation.nu + foundation.frame_rate, rel=2e-3)


def test_adjugate_coefficients_match_a_numerical_adjugate(foundation):
    """iF(iω_s) with F = adj f: the closed forms (5.25)–(5.28) against det(f)·f⁻¹ at a nearby ω."""
    pattern = np.array([[1, 1j, 1, 1j], [1j, 1, 1j, 1], [1, 1j, 1, 1j], [1j, 1, 1j, 1]])
    for omega in (foundation.omega1 * 1.01, foundation.omega2 * 0.99):  # off the root: f invertible
        f = foundation.system_matrix(1j * omega)
        adjugate = np.linalg.det(f) * np.linalg.inv(f)
        closed = pattern * foundation.adjugate_coefficients(omega)
        np.testing.assert_allclose(1j * adjugate, closed, rtol=1e-7, atol=1e-9 * np.max(np.abs(closed)))


def test_weighting_matrix_equals_the_matrix_exponential(foundation):
    """N(t) of (5.24) equals exp(−f(0) t), N(0) = I."""
    for t in (0.0, 137.0, 1000.0, 5000.0, 20000.0):
        np.testing.assert_allclose(
            foundation.weighting_matrix(t), foundation.weighting_matrix_expm(t), rtol=0, atol=2e-7
        )


def test_variance_closed_form_equals_quadrature_of_the_weighting_function(foundation):
    """(6.9) against G ∫ N_j4(τ)² dτ with N from the matrix exponential."""
    intensity = 3.0
    for t in (600.0, 4000.0):
        closed = foundation.variance_scaled(t, intensity)[:, 0]
        for j in range(4):
            numeric = (
                intensity
                * quad(lambda s, j=j: foundation.weighting_matrix_expm(s)[j, 3] ** 2, 0, t, limit=400)[0]
            )
            assert closed[j] == pytest.approx(numeric, rel=1e-6, abs=1e-12 * intensity * t)


def prony_frequencies(samples: np.ndarray, dt: float) -> np.ndarray:
    """Angular frequencies of two undamped sinusoids in several channels, by Prony's linear prediction."""
    rows, rhs = [], []
    for x in samples:
        for n in range(4, len(x)):
            rows.append(x[n - 4 : n][::-1])
            rhs.append(x[n])
    coef = np.linalg.lstsq(np.array(rows), np.array(rhs), rcond=None)[0]
    roots = np.roots(np.concatenate([[1.0], -coef]))
    return np.sort(np.unique(np.round(np.abs(np.angle(roots)) / dt, 12)))


@pytest.mark.parametrize("latitude_deg", [60.0, 80.0])
def test_free_oscillation_of_the_nonlinear_model_has_the_periods_of_5_14(latitude_deg):
    """Small offset on a fixed foundation: periods from the nonlinear run match ω1, ω2 to 0.5 %."""
    lat = math.radians(latitude_deg)
    params = roitenberg1964(lat)
    motion = MotionInput(lat)
    alpha, beta, gamma, delta = zero_start(motion, params)
    stepper = RealTimeStepper(params, (alpha + 2e-4, beta, gamma, delta + 1e-4), max_step=1.0)
    dt, n = 30.0, 960  # 8 h: several periods of both modes
    samples = np.empty((4, n))
    for k in range(n):
        state = stepper.step(dt, motion)
        samples[:, k] = np.array(state) - np.array((alpha, beta, gamma, delta))
    samples /= np.max(np.abs(samples), axis=1, keepdims=True)
    measured = prony_frequencies(samples, dt)
    ff = fixed_foundation(lat, params)
    assert len(measured) == 2
    assert measured[0] == pytest.approx(ff.omega1, rel=5e-3)
    assert measured[1] == pytest.approx(ff.omega2, rel=5e-3)


def read_table4():
    with open(DATA / "roitenberg1964_table4.csv", encoding="utf-8") as stream:
        rows = list(csv.DictReader(stream))
    with open(DATA / "roitenberg1964_table4_uncertain.csv", encoding="utf-8") as stream:
        uncertain = {(float(r["t_s"]), r["column"]) for r in csv.DictReader(stream)}
    return rows, uncertain


@pytest.mark.parametrize(("latitude_deg", "printed_epsilon_deg"), [(60, 45.23), (70, 62.01), (80, 76.60)])
def test_linear_model_reproduces_table4(latitude_deg, printed_epsilon_deg):
    """(4.3) with the printed ε and w = 0.020 s⁻¹ reproduces the paper's Table 4 (PHYSICS.md §9) to 2 % RMS
    of each column's maximum; cells whose OCR reading is uncertain are left out."""
    rows, uncertain = read_table4()
    params = roitenberg1964(epsilon=math.radians(printed_epsilon_deg))
    lat = math.radians(latitude_deg)
    result = simulate(params, Circulation(15.0, math.pi / 2, 0.020), lat, 360.0, 20.0, model="linear")
    assert np.allclose(result.t, [float(r["t_s"]) for r in rows])
    for j in range(4):
        column = f"x{j + 1}_{latitude_deg}"
        printed = np.array([float(r[column]) for r in rows])
        keep = np.array([(float(r["t_s"]), column) not in uncertain for r in rows])
        rms = np.sqrt(np.mean((result.x[j][keep] - printed[keep]) ** 2))
        assert rms < 0.02 * np.max(np.abs(printed)), column


def test_linear_and_nonlinear_agree_early_in_the_turn_and_part_later():
    """(4.3) is the linearisation: the two agree in the first minute, and depart later at 80° (§8.1)."""
    lat = math.radians(80)
    params = roitenberg1964(lat)
    scenario = Circulation(15.0, math.pi / 2, 0.01745)
    nonlinear = simulate(params, scenario, lat, 1800.0, 10.0)
    linear = simulate(params, scenario, lat, 1800.0, 10.0, model="linear")
    early = nonlinear.t <= 60.0
    scale = np.max(np.abs(nonlinear.x[0][early]))
    assert np.max(np.abs(nonlinear.x[0][early] - linear.x[0][early])) < 0.03 * scale
    assert np.max(np.abs(nonlinear.x[0] - linear.x[0])) > 0.05 * np.max(np.abs(nonlinear.x[0]))


def test_monte_carlo_variance_matches_6_9():
    """Nonlinear model at rest under white-noise M_z: sample variance of x1..x4 against (6.9).

    The sample variance of N normal draws has a relative standard deviation sqrt(2/(N−1)); allow 4 of them.
    """
    lat = math.radians(60)
    params = roitenberg1964(lat)
    runs, psd = 2000, 1e-6
    result = monte_carlo(params, lat, runs, 3600.0, 600.0, (0.0, 0.0, psd, 0.0), seed=7, step=2.0)
    theory = fixed_foundation(lat, params).variance(result.t, psd, params)
    tolerance = 4 * math.sqrt(2 / (runs - 1))
    for k in (3, 6):  # t = 1800 s and 3600 s
        ratio = result.variance[:, k] / theory[:, k]
        assert np.all(np.abs(ratio - 1) < tolerance), (result.t[k], ratio)


@pytest.mark.parametrize(
    "scenario",
    [Circulation(15.0, math.pi / 2, 0.01745), speed_change(0.3, 0.0, 15.0, 0.1, 60.0)],
    ids=["circulation", "speed-change"],
)
def test_space_gyrocompass_follows_the_exact_solution_3_8(scenario):
    """ε = π/2, κ = 4B²/(lmR): α = α*(t), β = γ = 0, δ = δ*(t) under any manoeuvre (3.8)."""
    lat = math.radians(60)
    result = simulate(space(), scenario, lat, 1800.0, 10.0, max_step=1.0)
    assert np.max(np.abs(result.beta)) < 1e-7
    assert np.max(np.abs(result.gamma)) < 1e-7
    assert np.max(np.abs(result.alpha - result.alpha_star)) < 1e-7
    assert np.max(np.abs(result.alpha_star)) > 1e-3  # α* itself moves a lot


def test_ordinary_compass_shows_a_ballistic_deviation_in_the_same_turn():
    """The same circulation excites the ordinary compass: x1 reaches arcminutes."""
    lat = math.radians(60)
    result = simulate(roitenberg1964(lat), Circulation(15.0, math.pi / 2, 0.01745), lat, 600.0, 10.0)
    assert np.max(np.abs(result.x[0])) > 1e-3
