"""Equations of motion: (1.25) solved for the rates (§5.3) against the unsolved (1.25) and (2.6)."""

import math

import numpy as np
import pytest

from gyrocompass_sim.core import ModelConstants, MotionInput, rates, rates_absolute, roitenberg1964, space
from gyrocompass_sim.core.dynamics import frame_of


def random_cases(n: int, seed: int):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        state = (
            rng.uniform(-0.3, 0.3),
            rng.uniform(-0.02, 0.02),
            rng.uniform(-0.05, 0.05),
            rng.uniform(-0.2, 0.6),
        )
        motion = MotionInput(
            latitude=rng.uniform(-1.4, 1.4),
            v_east=rng.uniform(-20, 20),
            v_north=rng.uniform(-20, 20),
            a_east=rng.uniform(-0.5, 0.5),
            a_north=rng.uniform(-0.5, 0.5),
        )
        moments = tuple(rng.uniform(-1e-4, 1e-4, 4))
        yield state, motion, moments


@pytest.mark.parametrize("params", [roitenberg1964(math.radians(60)), space()], ids=["paper", "space"])
def test_rates_agree_with_absolute_velocity_form(params):
    """(1.25) on ξηζ and (2.6) on the absolute-velocity frame give the same rates to rounding."""
    constants = ModelConstants.from_parameters(params)
    for state, motion, moments in random_cases(200, seed=1):
        geographic = np.array(rates(state, motion, constants, moments))
        absolute = np.array(rates_absolute(state, motion, constants, moments))
        scale = np.max(np.abs(geographic)) + 1e-12
        np.testing.assert_allclose(absolute, geographic, rtol=0, atol=1e-10 * scale)


def test_solved_rates_satisfy_the_unsolved_equations():
    """Plug the §5.3 rates into (1.25) as written (with d/dt expanded) and check every residual is ~0."""
    params = roitenberg1964(math.radians(70))
    c = ModelConstants.from_parameters(params)
    lm, kappa = params.pendulous_mass_offset, params.spring_constant
    for state, motion, moments in random_cases(100, seed=2):
        a, b, g, d = state
        da, db, dg, dd = rates(state, motion, c, moments)
        u1, u2, u3, w1, w2, w3 = frame_of(motion, c)
        m_zeta, m_xstar, m_z, m_y1 = moments
        xi = c.angular_momentum * math.cos(c.epsilon - d)
        h = c.angular_momentum * math.sin(c.epsilon - d)
        big_l = params.pendulous_moment + lm * w3
        sa, ca, sb, cb = math.sin(a), math.cos(a), math.sin(b), math.cos(b)
        # Generalised forces as the partial derivatives of the force function Π (§5.1), by finite differences.

        def force_function(alpha, beta, gamma, w1=w1, w2=w2, big_l=big_l):
            y_e = math.cos(alpha) * math.sin(gamma) + math.sin(alpha) * math.sin(beta) * math.cos(gamma)
            y_n = math.sin(alpha) * math.sin(gamma) - math.cos(alpha) * math.sin(beta) * math.cos(gamma)
            y_u = math.cos(beta) * math.cos(gamma)
            return lm * w1 * y_e + lm * w2 * y_n + big_l * y_u

        eps = 1e-6
        q_a = (force_function(a + eps, b, g) - force_function(a - eps, b, g)) / (2 * eps)
        q_b = (force_function(a, b + eps, g) - force_function(a, b - eps, g)) / (2 * eps)
        q_g = (force_function(a, b, g + eps) - force_function(a, b, g - eps)) / (2 * eps)
        residuals = [
            xi * cb * db
            + h * dd * sb
            + xi * cb * (u1 * ca + u2 * sa)
            - q_a
            - m_zeta,  # d/dt[Ξ sinβ] = Ξ'sβ + Ξcβ β'
            xi * (da * cb + u1 * sa * sb - u2 * ca * sb + u3 * cb) + q_b - m_xstar,
            h * dd - q_g - m_z,
            h * (da * sb + dg - u1 * sa * cb + u2 * ca * cb + u3 * sb)
            - kappa * math.sin(d) * math.cos(d)
            + m_y1,
        ]
        scale = max(abs(q_a), abs(q_b), abs(q_g), c.angular_momentum * 1e-4)
        assert max(abs(r) for r in residuals) < 1e-7 * scale
