"""Linear theory: the variational equations (4.3), the fixed-foundation oscillations (5.1)–(5.28) and
the variance growth under a white-noise moment about z (6.1)–(6.9). PHYSICS.md §8.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .dynamics import ModelConstants, velocity_frame
from .equilibrium import housing_equilibrium, housing_equilibrium_rate
from .motion import MotionInput
from .params import CompassParameters, ParameterError


@dataclass(frozen=True)
class ReferenceMotion:
    """The reference motion (α*, 0, 0, δ*) and the coefficients of (4.3) at one instant (SI).

    Attributes: speed V, speed_rate V', frame_rate Ω (2.4), delta_star δ*, xi1 = 2B cos(ε − δ*),
    xi2 = 2B sin(ε − δ*), xi1_rate, xi2_rate (4.4), pendulous_bar L̄ = l(P − mV²/R).
    """

    speed: float
    speed_rate: float
    frame_rate: float
    delta_star: float
    xi1: float
    xi2: float
    xi1_rate: float
    xi2_rate: float
    pendulous_bar: float


def reference_motion(motion: MotionInput, params: CompassParameters) -> ReferenceMotion:
    """Coefficients of (4.3) for the motion at one instant; δ*' from (4.4)."""
    constants = ModelConstants.from_parameters(params)
    vf = velocity_frame(motion, constants)
    delta_star = housing_equilibrium(vf.speed, params)
    delta_star_rate = housing_equilibrium_rate(vf.speed, vf.speed_rate, delta_star, params)
    xi1 = params.angular_momentum * math.cos(params.epsilon - delta_star)
    xi2 = params.angular_momentum * math.sin(params.epsilon - delta_star)
    return ReferenceMotion(
        speed=vf.speed,
        speed_rate=vf.speed_rate,
        frame_rate=vf.frame_rate,
        delta_star=delta_star,
        xi1=xi1,
        xi2=xi2,
        xi1_rate=xi2 * delta_star_rate,  # (4.4)
        xi2_rate=-xi1 * delta_star_rate,
        pendulous_bar=params.pendulous_moment
        - params.pendulous_mass_offset * vf.speed**2 / params.earth.radius,
    )


def variational_rates(
    x: tuple[float, float, float, float],
    ref: ReferenceMotion,
    params: CompassParameters,
    moments: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0),
) -> tuple[float, float, float, float]:
    """(x1', x2', x3', x4') of the variational equations (4.3) in the paper's form (PHYSICS.md §8.1).

    ``moments`` are (M_ζ, M_x*, M_z, M_y1) [N·m]. The forcing terms (lmV/Ξ1 − 1)Ω and
    (lmV' − Ξ1')/Ξ2 drive the ballistic deviation.
    """
    x1, x2, x3, x4 = x
    m_zeta, m_xstar, m_z, m_y1 = moments
    lm, r, kappa = params.pendulous_mass_offset, params.earth.radius, params.spring_constant
    v, v_rate, omega = ref.speed, ref.speed_rate, ref.frame_rate
    xi1, xi2, lbar = ref.xi1, ref.xi2, ref.pendulous_bar
    dx1 = (  # (4.3)
        -lm * v_rate / xi1 * x1
        + (lbar / xi1 + v / r) * x2
        - xi2 / xi1 * omega * x4
        + (lm * v / xi1 - 1.0) * omega
        + m_xstar / xi1
    )
    dx2 = -v / r * x1 + lm * v / xi1 * omega * x3 + m_zeta / xi1
    dx3 = -omega * x2 + (xi1 * v / r + kappa * math.cos(2 * ref.delta_star)) / xi2 * x4 - m_y1 / xi2
    dx4 = (lm * v * omega * x1 - lbar * x3 - ref.xi2_rate * x4 + lm * v_rate - ref.xi1_rate + m_z) / xi2
    return dx1, dx2, dx3, dx4


@dataclass(frozen=True)
class FixedFoundation:
    """Natural oscillations on a fixed foundation (5.1)–(5.17) at latitude φ.

    Attributes:
        latitude: φ [rad]. nu: ν = sqrt(g/R) [rad/s]. mu: μ of (5.7) [rad/s]. frame_rate: Ω = U sin φ.
        delta_star: δ* of (5.2). xi1, xi2: Ξ1, Ξ2 at δ*. omega1, omega2: roots of (5.14), slow then
        fast [rad/s]. scale: the factors of (5.6), X_j = scale_j · x_j.
    """

    latitude: float
    nu: float
    mu: float
    frame_rate: float
    delta_star: float
    xi1: float
    xi2: float
    omega1: float
    omega2: float
    scale: tuple[float, float, float, float]

    @property
    def period1(self) -> float:
        """2π/ω1 [s]."""
        return 2 * math.pi / self.omega1

    @property
    def period2(self) -> float:
        """2π/ω2 [s]."""
        return 2 * math.pi / self.omega2

    def approximate_frequencies(self) -> tuple[float, float]:
        """ω1, ω2 from the approximation (5.17), valid for μ ≫ ν; for μ ≈ ν (the space compass, where
        (5.17) divides by μ² − ν² ≈ 0) ν ∓ Ω of (5.16). Raises :class:`ParameterError` where neither
        applies (see :meth:`approximation`)."""
        omega1, omega2, why = self.approximation()
        if omega1 is None or omega2 is None:
            raise ParameterError(why)
        return omega1, omega2

    def approximation(self) -> tuple[float | None, float | None, str]:
        """(ω1, ω2, which): (5.17) for μ ≥ 2ν, (5.16) ω = ν ∓ Ω for |μ/ν − 1| ≤ 1 %, else (None, None,
        the reason). ``which`` names the equation used."""
        nu2, mu2, om2 = self.nu**2, self.mu**2, self.frame_rate**2
        if self.mu >= 2 * self.nu:
            omega1 = (1 - (mu2 + 3 * nu2) / (2 * nu2 * (mu2 - nu2)) * om2) * self.nu  # (5.17)
            omega2 = (1 + (3 * mu2 + nu2) / (2 * mu2 * (mu2 - nu2)) * om2) * self.mu
            return omega1, omega2, "(5.17)"
        if abs(self.mu / self.nu - 1) <= 0.01:
            om = abs(self.frame_rate)  # ω1 is the slower one in either hemisphere
            return self.nu - om, self.nu + om, "(5.16)"  # (5.16), μ = ν (5.13)
        return (
            None,
            None,
            f"mu/nu = {self.mu / self.nu:.4f}: (5.17) assumes mu >> nu and (5.16) mu = nu; neither holds",
        )

    def system_matrix(self, d: complex = 0.0) -> np.ndarray:
        """f(D) of (5.18), (5.21) evaluated at D = d."""
        nu2, mu2, om = self.nu**2, self.mu**2, self.frame_rate
        return np.array(
            [
                [d, -nu2, 0, om],
                [1, d, -om, 0],
                [0, om, d, -mu2 / nu2],
                [-om, 0, nu2, d],
            ],
            dtype=complex if isinstance(d, complex) else float,
        )

    def weighting_matrix_expm(self, t: float) -> np.ndarray:
        """N(t) = exp(−f(0) t), the impulse response of f(D)X = y (5.24)."""
        from scipy.linalg import expm  # here, not at import (start-up time)

        return expm(-self.system_matrix() * t)

    def adjugate_coefficients(self, omega: float) -> np.ndarray:
        """The real coefficients A_jk of iF(iω) (5.25)–(5.28) at ω [rad/s], a 4×4 array."""
        nu2, mu2, om = self.nu**2, self.mu**2, self.frame_rate
        w, om2 = omega, om**2
        a = np.empty((4, 4))
        a[0, 0] = a[1, 1] = w**3 - (mu2 + om2) * w
        a[2, 2] = a[3, 3] = w**3 - (nu2 + om2) * w
        a[0, 1] = -nu2 * w**2 - om2 * nu2 + mu2 * nu2
        a[1, 0] = w**2 + om2 * mu2 / nu2 - mu2
        a[2, 0] = a[1, 3] = -om * (1 + mu2 / nu2) * w
        a[2, 1] = a[0, 3] = om * w**2 + om * mu2 - om**3
        a[3, 0] = a[1, 2] = -om * w**2 - om * nu2 + om**3
        a[3, 1] = a[0, 2] = -2 * om * nu2 * w
        a[2, 3] = -(w**2) * mu2 / nu2 - om2 + mu2
        a[3, 2] = nu2 * w**2 + om2 * nu2 - nu2**2
        return a

    def weighting_matrix(self, t: float) -> np.ndarray:
        """N(t) from the closed form (5.24) with the coefficients (5.25)–(5.28)."""
        pattern = np.array([[1, 1j, 1, 1j], [1j, 1, 1j, 1], [1, 1j, 1, 1j], [1j, 1, 1j, 1]])
        spread = self.omega2**2 - self.omega1**2
        result = np.zeros((4, 4))
        for sign, omega in ((-1.0, self.omega1), (1.0, self.omega2)):
            e_s = omega * spread
            i_f = pattern * self.adjugate_coefficients(omega)
            result += sign / e_s * np.real(i_f * np.exp(1j * omega * t))
        return result

    def variance_scaled(self, t: np.ndarray | float, intensity: float) -> np.ndarray:
        """D_j(t) of (6.9): variances of the scaled X_1..X_4 for y_4 = M_z/(lmR) white with intensity G.

        Returns an array of shape (4, len(t)).
        """
        t = np.atleast_1d(np.asarray(t, dtype=float))
        w1, w2 = self.omega1, self.omega2
        spread = w2**2 - w1**2
        a_coef = self.adjugate_coefficients(w1)[:, 3] / (w1 * spread)  # a_j4 = A(1)_j4 / e1
        b_coef = self.adjugate_coefficients(w2)[:, 3] / (w2 * spread)  # b_j4 = A(2)_j4 / e2
        out = np.empty((4, t.size))
        for j in range(4):
            a, b = a_coef[j], b_coef[j]
            sign = 1.0 if (j + 1) % 2 == 0 else -1.0  # (−1)^j with j = 1..4
            out[j] = intensity * (  # (6.9)
                (a * a + b * b) / 2 * t
                - a * b / (w1 - w2) * np.sin((w1 - w2) * t)
                + sign
                * (
                    a * a / (4 * w1) * np.sin(2 * w1 * t)
                    + b * b / (4 * w2) * np.sin(2 * w2 * t)
                    - a * b / (w1 + w2) * np.sin((w1 + w2) * t)
                )
            )
        return out

    def variance(self, t: np.ndarray | float, torque_psd_z: float, params: CompassParameters) -> np.ndarray:
        """var x_1..x_4 [rad²] under a white-noise M_z of intensity S_M [N²·m²·s]: (6.9) divided by the
        squared scale factors of (5.6), with G = S_M/(lmR)². Shape (4, len(t))."""
        lm_r = params.pendulous_mass_offset * params.earth.radius
        scaled = self.variance_scaled(t, torque_psd_z / lm_r**2)
        return scaled / np.square(np.asarray(self.scale))[:, None]


def fixed_foundation(latitude: float, params: CompassParameters) -> FixedFoundation:
    """Constants of the fixed-foundation theory at latitude φ [rad] (5.1), (5.2), (5.6), (5.7), (5.14)."""
    params.check_latitude(latitude)
    earth = params.earth
    u_cos = earth.rotation_rate * math.cos(latitude)
    speed = earth.radius * u_cos  # (5.1)
    delta_star = housing_equilibrium(speed, params)  # (5.2)
    xi1 = params.angular_momentum * math.cos(params.epsilon - delta_star)
    xi2 = params.angular_momentum * math.sin(params.epsilon - delta_star)
    lm = params.pendulous_mass_offset
    if not xi2 * xi2 > 1e-300:
        raise ParameterError(
            f"epsilon = {math.degrees(params.epsilon):g}° leaves Ξ2 = 2B sin(ε − δ*) = {xi2:g}: "
            "(5.7) divides by its square"
        )
    mu2 = (  # (5.7)
        params.pendulous_moment
        / xi2**2
        * (params.spring_constant * math.cos(2 * delta_star) + lm * earth.radius * u_cos**2)
    )
    nu = earth.schuler_frequency
    omega = earth.rotation_rate * math.sin(latitude)
    # (5.14) as a quadratic in s = λ² = −ω².
    b = nu**2 + mu2 + 2 * omega**2
    c = (nu**2 - omega**2) * (mu2 - omega**2)
    disc = math.sqrt(b * b - 4 * c)
    large = (b + disc) / 2
    small = c / large  # = (b − disc)/2 without the cancellation when μ² ≫ ν² (Vieta)
    if not (small >= 0 and math.isfinite(large)):
        raise ParameterError(
            f"the fixed-foundation modes (5.14) are not oscillatory for this compass at "
            f"{math.degrees(latitude):g}° (λ² roots {-small:.3g}, {-large:.3g} rad²/s²)"
        )
    roots = sorted((math.sqrt(small), math.sqrt(large)))
    scale = (u_cos, 1.0, 1.0, xi2 / xi1 * u_cos)  # (5.6)
    return FixedFoundation(
        latitude, nu, math.sqrt(mu2), omega, delta_star, xi1, xi2, roots[0], roots[1], scale
    )
