"""Equilibrium of the compass: velocity deviation α* (3.3), housing angle δ* (4.2), the starts of §6.

Deviation variables (4.1): x1 = α − α* (wrapped), x2 = β, x3 = γ, x4 = δ − δ*, with α* and δ* at
the current V and φ.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .dynamics import ModelConstants, frame_of, rates_from_frame
from .motion import MotionInput
from .params import CompassParameters, ParameterError


class NoEquilibriumError(ParameterError):
    """The housing equation (4.2) has no root for this speed (e.g. a space compass with lmV ≥ 2B)."""


def wrap_angle(angle: float) -> float:
    """Wrap to (−π, π] [rad]."""
    wrapped = math.remainder(angle, 2 * math.pi)
    return math.pi if wrapped == -math.pi else wrapped


def absolute_speed(motion: MotionInput, params: CompassParameters) -> float:
    """V = |(RU cos φ + v_E, v_N)| [m/s] (1.16)."""
    earth = params.earth
    return math.hypot(
        earth.radius * earth.rotation_rate * math.cos(motion.latitude) + motion.v_east, motion.v_north
    )


def velocity_deviation(motion: MotionInput, params: CompassParameters) -> float:
    """α* = atan2(v_N, RU cos φ + v_E) [rad] (3.3); α* > 0 (steaming north) makes the raw reading high."""
    earth = params.earth
    return math.atan2(
        motion.v_north, earth.radius * earth.rotation_rate * math.cos(motion.latitude) + motion.v_east
    )


def housing_equilibrium(speed: float, params: CompassParameters) -> float:
    """δ* [rad] from 2B sin(ε − δ*) V/R = κ sin δ* cos δ* (4.2), by a bracketing root finder.

    h(δ) = 2B sin(ε − δ) V/(R cos δ) − κ sin δ decreases strictly on [0, ε] for ε ≤ π/2, so the root
    is unique. For ε = π/2 the root is sin δ* = 2BV/(κR), which needs 2BV < κR (lmV < 2B for the
    space compass (4.5)).
    """
    two_b, kappa, eps, r = (
        params.angular_momentum,
        params.spring_constant,
        params.epsilon,
        params.earth.radius,
    )
    if not math.isfinite(speed) or speed < 0:
        raise ParameterError(f"absolute speed V = {speed!r} m/s is outside the allowed range [0, inf)")
    if abs(eps - math.pi / 2) < 1e-12:
        sine = two_b * speed / (kappa * r)
        if sine >= 1.0:
            raise NoEquilibriumError(
                f"absolute speed V = {speed:.3f} m/s has no housing equilibrium (4.2): it needs "
                f"V < kappa*R/2B = {kappa * r / two_b:.3f} m/s (lmV < 2B for a space compass)"
            )
        return math.asin(sine)

    if speed == 0.0:
        return 0.0
    return _decreasing_root(two_b * speed / r, kappa, eps)


_EPS = sys.float_info.epsilon


def _decreasing_root(a: float, kappa: float, eps: float) -> float:
    """The root of h(δ) = a sin(ε − δ)/cos δ − κ sin δ on [0, ε] (h(0) > 0 > h(ε), strictly decreasing):
    Newton's method kept inside a shrinking bracket, to rounding, from the small-angle root
    δ₀ = a sin ε/(κ + a cos ε) (tan δ ≈ sin δ ≈ δ; δ* is a few degrees, so a few steps do). Pure
    Python, so that the equilibrium does not need scipy.optimize (its import alone is ~0.5 s of a
    command's start-up)."""
    lo, hi = 0.0, eps
    x = a * math.sin(eps) / (kappa + a * math.cos(eps))
    if not lo < x < hi:
        x = 0.5 * (lo + hi)
    for _ in range(200):
        s, c = math.sin(x), math.cos(x)
        se, ce = math.sin(eps - x), math.cos(eps - x)
        h = a * se / c - kappa * s
        if h > 0.0:
            lo = x
        elif h < 0.0:
            hi = x
        else:
            return x
        slope = a * (-ce * c + se * s) / (c * c) - kappa * c  # h'(δ) < 0
        step = h / slope
        new = x - step
        if not lo < new < hi:
            new = 0.5 * (lo + hi)  # Newton left the bracket: bisect
        if new == x or hi - lo <= 2.0 * _EPS * max(abs(x), 1e-300):
            return new
        if abs(new - x) <= 2.0 * _EPS * abs(x):
            return new
        x = new
    return x


def housing_equilibrium_rate(
    speed: float, speed_rate: float, delta_star: float, params: CompassParameters
) -> float:
    """δ*' = Ξ2 V'/R / (Ξ1 V/R + κ cos 2δ*) [rad/s] (4.4)."""
    r = params.earth.radius
    xi1 = params.angular_momentum * math.cos(params.epsilon - delta_star)
    xi2 = params.angular_momentum * math.sin(params.epsilon - delta_star)
    return xi2 * speed_rate / r / (xi1 * speed / r + params.spring_constant * math.cos(2 * delta_star))


@dataclass(frozen=True)
class Equilibrium:
    """α* (3.3) and δ* (4.2) [rad] at the absolute speed V [m/s]."""

    alpha_star: float
    delta_star: float
    speed: float


def velocity_deviation_rate(motion: MotionInput, params: CompassParameters) -> float:
    """dα*/dt [rad/s] of (3.3) along the motion: with E = RU cos φ + v_E, N = v_N and φ' = v_N/R,
    dα*/dt = (E·a_N − N·Ė)/(E² + N²), Ė = a_E − U sin φ · v_N."""
    earth = params.earth
    e = earth.radius * earth.rotation_rate * math.cos(motion.latitude) + motion.v_east
    n = motion.v_north
    e_dot = motion.a_east - earth.rotation_rate * math.sin(motion.latitude) * motion.v_north
    return (e * motion.a_north - n * e_dot) / (e * e + n * n)


def manual_correction(
    heading: float, heading_rate: float, speed: float, latitude: float, params: CompassParameters
) -> tuple[float, float]:
    """The correction a navigator dials in from a set speed [m/s] and latitude [rad]: α* of (3.3) with
    the velocity resolved along the compass ``heading`` [rad], and its rate [rad/s] for the heading's
    ``heading_rate`` (the speed and latitude held)."""
    earth = params.earth
    e0 = earth.radius * earth.rotation_rate * math.cos(latitude)
    s, c = math.sin(heading), math.cos(heading)
    e, n = e0 + speed * s, speed * c
    d_dpsi = (e * (-speed * s) - n * (speed * c)) / (e * e + n * n)
    return math.atan2(n, e), d_dpsi * heading_rate


def equilibrium(motion: MotionInput, params: CompassParameters) -> Equilibrium:
    """α*, δ* at the current V and φ; raises :class:`ParameterError` for a latitude beyond the limit."""
    params.check_latitude(motion.latitude)
    speed = absolute_speed(motion, params)
    return Equilibrium(velocity_deviation(motion, params), housing_equilibrium(speed, params), speed)


def deviations(
    state: tuple[float, float, float, float], eq: Equilibrium
) -> tuple[float, float, float, float]:
    """x1..x4 of (4.1): (α − α*, β, γ, δ − δ*) [rad], x1 wrapped to (−π, π]."""
    alpha, beta, gamma, delta = state
    return wrap_angle(alpha - eq.alpha_star), beta, gamma, delta - eq.delta_star


def zero_start(motion: MotionInput, params: CompassParameters) -> tuple[float, float, float, float]:
    """The paper's zero initial conditions: α = α*, β = γ = 0, δ = δ* (§6)."""
    eq = equilibrium(motion, params)
    return eq.alpha_star, 0.0, 0.0, eq.delta_star


def solve_rates(
    residual: Callable[[np.ndarray], np.ndarray], guess: np.ndarray, scale: np.ndarray, tolerance: float
) -> tuple[np.ndarray, float, str]:
    """A root of the scaled rates ``residual`` (rates / ``scale``; all rates zero, the steady state of §6)
    near ``guess``: (x, worst rate [rad/s], message). Newton's method with a central-difference Jacobian
    first (the guesses here are within the linear theory of the root, so a few steps reach rounding, and
    scipy.optimize, ~0.5 s to import, is not needed); scipy's hybr (then lm) only when Newton has not
    brought every rate within ``tolerance``."""
    x = np.array(guess, dtype=float)
    n = len(x)
    best, best_worst = x, math.inf
    for _ in range(12):  # Newton to rounding: until the step is lost in x (or no longer helps)
        f = residual(x)
        if not np.all(np.isfinite(f)):
            break
        worst = float(np.max(np.abs(f * scale)))
        if worst >= best_worst:
            break
        best, best_worst = x, worst
        if worst == 0.0:
            break
        jacobian = np.empty((n, n))
        for j in range(n):
            h = 1e-7 * max(1.0, abs(x[j]))
            up, down = x.copy(), x.copy()
            up[j] += h
            down[j] -= h
            jacobian[:, j] = (residual(up) - residual(down)) / (2.0 * h)
        try:
            step = np.linalg.solve(jacobian, f)
        except np.linalg.LinAlgError:
            break
        x = x - step
        if float(np.max(np.abs(step) / np.maximum(1.0, np.abs(x)))) <= 1e-16:
            f = residual(x)
            if np.all(np.isfinite(f)) and float(np.max(np.abs(f * scale))) < best_worst:
                best, best_worst = x, float(np.max(np.abs(f * scale)))
            break
    if best_worst <= tolerance:
        return best, best_worst, "Newton"
    from scipy.optimize import root  # here, not at import: it costs ~0.5 s of start-up

    solution = root(residual, np.array(guess, dtype=float), method="hybr", options={"xtol": 1e-14})
    for _ in range(3):  # polish: hybr may stop on "not making good progress" near the root
        if float(np.max(np.abs(residual(solution.x)) * scale)) <= tolerance:
            break
        solution = root(residual, solution.x, method="lm", options={"xtol": 1e-15, "ftol": 1e-15})
    worst = float(np.max(np.abs(residual(solution.x)) * scale))
    return solution.x, worst if np.all(np.isfinite(solution.x)) else math.inf, str(solution.message)


def steady_start(motion: MotionInput, params: CompassParameters) -> tuple[float, float, float, float]:
    """Steady-state start (§6): solve "all rates = 0" for the current velocity on a constant course.

    Accelerations are set to zero (steady course). Exactly stationary only for v_N = 0; otherwise φ
    drifts slowly. Raises :class:`NoEquilibriumError` if the solver does not converge.
    """
    steady = MotionInput(motion.latitude, motion.v_east, motion.v_north, 0.0, 0.0, motion.v_up, 0.0)
    constants = ModelConstants.from_parameters(params)
    frame = frame_of(steady, constants)
    guess = np.array(zero_start(steady, params))
    scale = np.array([1e-4, 1e-4, 1e-4, 1e-4])  # rad/s: rates of order U

    def residual(x: np.ndarray) -> np.ndarray:
        return np.array(rates_from_frame(x[0], x[1], x[2], x[3], frame, constants)) / scale

    # Accepted on its residual: 1e-14 rad/s is ~1e-10 of the Earth rate.
    root, worst, message = solve_rates(residual, guess, scale, 1e-14)
    if worst > 1e-14:
        raise NoEquilibriumError(
            f"no steady state found for this motion (residual {worst:.2e} rad/s): {message}"
        )
    alpha, beta, gamma, delta = (float(v) for v in root)
    return wrap_angle(alpha), beta, gamma, delta
