"""Kinematics of the suspension point and the nonlinear equations of motion (1.25), (2.6).

The state is ``(alpha, beta, gamma, delta)`` [rad] (PHYSICS.md §1.2, §1.3):

- alpha: azimuth of the sphere about the vertical, counter-clockwise seen from above; α > 0 puts
  compass north West of true North;
- beta: tilt about the nodal line, β > 0 lifts the north end of the meridian axis z;
- gamma: rotation about z, γ > 0 leans the rotor-plane normal y toward East;
- delta: housing angle (housing 1 at +δ, housing 2 at −δ).

The functions take plain floats *or* numpy arrays (pass ``sin=np.sin, cos=np.cos``), so the same
code serves the real-time stepper and the vectorised Monte Carlo integrator.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from .motion import MotionInput
from .params import CompassParameters

Number = Any  # a float or a numpy array
Trig = Callable[[Number], Number]
ZERO_MOMENTS = (0.0, 0.0, 0.0, 0.0)
"""External moments (M_zeta, M_x*, M_z, M_y1) [N·m], all zero."""


@dataclass(frozen=True)
class ModelConstants:
    """The numbers the rates need, precomputed from :class:`CompassParameters` (SI)."""

    angular_momentum: float  # 2B
    spring_constant: float  # kappa
    pendulous_moment: float  # lP
    pendulous_mass_offset: float  # lm = lP / g
    epsilon: float
    radius: float
    rotation_rate: float
    sin_epsilon: float = field(init=False)
    cos_epsilon: float = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "sin_epsilon", math.sin(self.epsilon))
        object.__setattr__(self, "cos_epsilon", math.cos(self.epsilon))

    @classmethod
    def from_parameters(cls, params: CompassParameters) -> ModelConstants:
        """Precompute from validated parameters."""
        return cls(
            params.angular_momentum,
            params.spring_constant,
            params.pendulous_moment,
            params.pendulous_mass_offset,
            params.epsilon,
            params.earth.radius,
            params.earth.rotation_rate,
        )


def frame_and_acceleration(
    latitude: Number,
    v_east: Number,
    v_north: Number,
    a_east: Number,
    a_north: Number,
    v_up: Number,
    a_up: Number,
    radius: float,
    rotation_rate: float,
    sin: Trig = math.sin,
    cos: Trig = math.cos,
) -> tuple[Number, Number, Number, Number, Number, Number]:
    """Angular velocity (u1, u2, u3) of the geographic frame (1.2) [rad/s] and the absolute
    acceleration (W1, W2, W3) of the suspension point on ξηζ (1.14) [m/s²]."""
    s_phi, c_phi = sin(latitude), cos(latitude)
    tan_phi = s_phi / c_phi
    u = rotation_rate
    r = radius
    u1 = -v_north / r  # (1.2)
    u2 = u * c_phi + v_east / r
    u3 = u * s_phi + v_east / r * tan_phi
    w1 = (  # (1.14)
        a_east
        - 2 * v_north * u * s_phi
        - v_east * v_north / r * tan_phi
        + 2 * v_up * u * c_phi
        + v_east * v_up / r
    )
    w2 = (
        a_north
        + r * u * u * s_phi * c_phi
        + 2 * v_east * u * s_phi
        + v_east * v_east / r * tan_phi
        + v_north * v_up / r
    )
    w3 = a_up - 2 * v_east * u * c_phi - r * u * u * c_phi * c_phi - (v_east * v_east + v_north * v_north) / r
    return u1, u2, u3, w1, w2, w3


def rates_from_frame(
    alpha: Number,
    beta: Number,
    gamma: Number,
    delta: Number,
    frame: tuple[Number, Number, Number, Number, Number, Number],
    constants: ModelConstants,
    moments: tuple[Number, Number, Number, Number] = ZERO_MOMENTS,
    sin: Trig = math.sin,
    cos: Trig = math.cos,
) -> tuple[Number, Number, Number, Number]:
    """(α', β', γ', δ') of (1.25) solved for the rates (PHYSICS.md §5.3).

    ``frame`` is (u1, u2, u3, W1, W2, W3) from :func:`frame_and_acceleration`; ``moments`` are the
    external moments (M_ζ, M_x*, M_z, M_y1) [N·m].
    """
    u1, u2, u3, w1, w2, w3 = frame
    m_zeta, m_xstar, m_z, m_y1 = moments
    c = constants
    sa, ca = sin(alpha), cos(alpha)
    sb, cb = sin(beta), cos(beta)
    sg, cg = sin(gamma), cos(gamma)
    sd, cd = sin(delta), cos(delta)
    # Ξ(δ) = 2B cos(ε − δ), H(δ) = 2B sin(ε − δ), expanded to reuse sin δ, cos δ.
    xi = c.angular_momentum * (c.cos_epsilon * cd + c.sin_epsilon * sd)
    h = c.angular_momentum * (c.sin_epsilon * cd - c.cos_epsilon * sd)
    lm = c.pendulous_mass_offset
    lm_w1, lm_w2 = lm * w1, lm * w2
    pend = c.pendulous_moment + lm * w3  # L = lP + lm W3
    sb_cg, sb_sg = sb * cg, sb * sg
    # Generalised forces of gravity plus inertia (1.24).
    q_alpha = lm_w1 * (-sa * sg + ca * sb_cg) + lm_w2 * (ca * sg + sa * sb_cg)
    q_beta = (lm_w1 * sa - lm_w2 * ca) * cb * cg - pend * sb_cg
    q_gamma = lm_w1 * (ca * cg - sa * sb_sg) + lm_w2 * (sa * cg + ca * sb_sg) - pend * cb * sg
    # (1.25) solved in the order of §5.3.
    d_delta = (q_gamma + m_z) / h
    d_beta = (q_alpha + m_zeta - h * sb * d_delta) / (xi * cb) - (u1 * ca + u2 * sa)
    d_alpha = ((-q_beta + m_xstar) / xi - (u1 * sa * sb - u2 * ca * sb + u3 * cb)) / cb
    d_gamma = (
        (c.spring_constant * sd * cd - m_y1) / h - d_alpha * sb - (-u1 * sa * cb + u2 * ca * cb + u3 * sb)
    )
    return d_alpha, d_beta, d_gamma, d_delta


def frame_of(
    motion: MotionInput, constants: ModelConstants
) -> tuple[float, float, float, float, float, float]:
    """(u1, u2, u3, W1, W2, W3) of a :class:`MotionInput` (1.2), (1.14)."""
    return frame_and_acceleration(
        motion.latitude,
        motion.v_east,
        motion.v_north,
        motion.a_east,
        motion.a_north,
        motion.v_up,
        motion.a_up,
        constants.radius,
        constants.rotation_rate,
    )


def rates(
    state: tuple[float, float, float, float],
    motion: MotionInput,
    constants: ModelConstants,
    moments: tuple[float, float, float, float] = ZERO_MOMENTS,
) -> tuple[float, float, float, float]:
    """(α', β', γ', δ') [rad/s] of the nonlinear model (1.25) on the geographic frame."""
    alpha, beta, gamma, delta = state
    return rates_from_frame(alpha, beta, gamma, delta, frame_of(motion, constants), constants, moments)


@dataclass(frozen=True)
class VelocityFrame:
    """The absolute-velocity frame ξ0η0ζ of §2 (v_ζ = 0).

    Attributes: v_abs_east, v_abs_north, speed (V), azimuth σ (counter-clockwise from East) (1.13),
    (2.1); speed_rate V' and frame rate Ω (2.4); sigma_rate σ' = Ω − u3.
    """

    v_abs_east: float
    v_abs_north: float
    speed: float
    azimuth: float
    speed_rate: float
    frame_rate: float
    sigma_rate: float


def velocity_frame(motion: MotionInput, constants: ModelConstants) -> VelocityFrame:
    """V, σ, V' and Ω of the suspension point (1.13), (1.16), (2.1), (2.4)."""
    _, _, u3, w1, w2, _ = frame_of(motion, constants)
    v_e = constants.radius * constants.rotation_rate * math.cos(motion.latitude) + motion.v_east  # (1.16)
    v_n = motion.v_north
    speed = math.hypot(v_e, v_n)
    speed_rate = (v_e * w1 + v_n * w2) / speed  # (2.4)
    frame_rate = (v_e * w2 - v_n * w1) / speed**2  # (2.4)
    return VelocityFrame(v_e, v_n, speed, math.atan2(v_n, v_e), speed_rate, frame_rate, frame_rate - u3)


def rates_absolute(
    state: tuple[float, float, float, float],
    motion: MotionInput,
    constants: ModelConstants,
    moments: tuple[float, float, float, float] = ZERO_MOMENTS,
) -> tuple[float, float, float, float]:
    """(α', β', γ', δ') from the absolute-velocity form (2.6): an independent cross-check of (1.25).

    α is replaced by α1 = α − σ, (u1, u2, u3) by (0, V/R, Ω) (2.3) and (W1, W2, W3) by
    (V', VΩ, −V²/R) (2.5); then α' = α1' + σ'. Valid for v_ζ = 0.
    """
    alpha, beta, gamma, delta = state
    vf = velocity_frame(motion, constants)
    r = constants.radius
    frame = (0.0, vf.speed / r, vf.frame_rate, vf.speed_rate, vf.speed * vf.frame_rate, -(vf.speed**2) / r)
    d_alpha1, d_beta, d_gamma, d_delta = rates_from_frame(
        alpha - vf.azimuth, beta, gamma, delta, frame, constants, moments
    )
    return d_alpha1 + vf.sigma_rate, d_beta, d_gamma, d_delta
