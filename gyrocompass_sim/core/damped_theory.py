"""Linear theory of the damped compass on a fixed foundation (DAMPING.md D3): the 6×6 system (D.5), its
settled state (D.6), the characteristic equation (D.7), the reduced Schuler mode (D.8) and the bounded
random-torque covariance (D.9).

Variables: x = (x1, x2, x3, x4, b_ns, b_ew) [rad] with x1..x4 of (4.1) (PHYSICS.md §6) and b of (D.2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .damping import DampingConstants, damped_rates_from_frame, damped_steady_state
from .dynamics import ModelConstants, frame_of
from .equilibrium import equilibrium
from .linear import FixedFoundation, fixed_foundation
from .motion import MotionInput
from .params import CompassParameters, ParameterError


@dataclass(frozen=True)
class Mode:
    """A complex pair λ = −σ ± iω of the damped system.

    Attributes: root (the one with ω > 0) [1/s]; damped_period 2π/ω [s]; decay_time 1/σ [s] (None if
    σ ≤ 0: not damped); ratio_per_swing e^{σπ/ω}, the amplitude ratio of successive swings to either side,
    half a period apart (the literature's "3:1").
    """

    root: complex
    damped_period: float
    decay_time: float | None
    ratio_per_swing: float

    @classmethod
    def of(cls, root: complex) -> Mode:
        """The mode of a root with Im λ ≠ 0."""
        sigma, omega = -root.real, abs(root.imag)
        return cls(
            complex(root.real, omega),
            2 * math.pi / omega,
            1.0 / sigma if sigma > 0 else None,
            math.exp(sigma * math.pi / omega),
        )


def characteristic_polynomial_d7(
    nu: float, mu: float, omega: float, k_ns: float, k_ew: float, tau: float
) -> np.ndarray:
    """Coefficients (highest power first) of (D.7):
    (1+τλ)² Δ4(λ) − (1+τλ)[k_ns(ν²λ² + ν²μ² − Ω²μ²) + k_ew(μ²λ² + μ²ν² − Ω²ν²)] + k_ns k_ew μ²ν²,
    with Δ4 the left side of (5.14)."""
    nu2, mu2, om2 = nu * nu, mu * mu, omega * omega
    delta4 = np.array([1.0, 0.0, nu2 + mu2 + 2 * om2, 0.0, (nu2 - om2) * (mu2 - om2)])  # (5.14)
    lag = np.array([tau, 1.0])
    oil = np.array(
        [k_ns * nu2 + k_ew * mu2, 0.0, k_ns * (nu2 * mu2 - om2 * mu2) + k_ew * (mu2 * nu2 - om2 * nu2)]
    )
    poly = np.polymul(np.polymul(lag, lag), delta4)
    poly = np.polysub(poly, np.polymul(lag, oil))
    return np.polyadd(poly, [k_ns * k_ew * mu2 * nu2])


def reduced_schuler_roots(nu: float, k: float, tau: float) -> np.ndarray:
    """Roots of the reduced Schuler mode (D.8): τλ³ + λ² + ν²τλ + ν²(1 − k) = 0."""
    return np.roots([tau, 1.0, nu * nu * tau, nu * nu * (1 - k)])


def _classify(roots: np.ndarray) -> tuple[list[Mode], list[float]]:
    """The two oscillating modes (the complex pairs of largest |Im λ|, Schuler-type first, then the fast
    pair) and the oil roots: −Re λ of the rest [1/s] (the real roots, or a slow complex oil pair, as with
    the space compass whose two oil roots meet and split off the real axis)."""
    scale = np.max(np.abs(roots))
    pairs = sorted((complex(r) for r in roots if r.imag > 1e-9 * scale), key=lambda r: r.imag)
    real = [float(r.real) for r in roots if abs(r.imag) <= 1e-9 * scale]
    modes = pairs[-2:]
    for extra in pairs[:-2]:
        real += [extra.real, extra.real]
    return [Mode.of(r) for r in modes], sorted(real)


@dataclass(frozen=True)
class DampedFoundation:
    """The damped compass on a fixed foundation at latitude φ (D.5)–(D.9).

    Attributes:
        latitude: φ [rad]. base: the undamped :class:`FixedFoundation` (ν, μ, Ω, Ξ1, Ξ2, ...).
        w2_over_g: W2/g = RU² sin φ cos φ / g [rad] (D.5) (0 for the geometric driver).
        matrix: A of (D.5), 6×6 [1/s], with ``forcing`` c [rad/s]: x' = A x + c.
        roots_matrix: eigenvalues of A. roots_polynomial: roots of (D.7) (None with tilt damping, which
            (D.7) does not include).
        settled: the linear settled state −A⁻¹c [rad] (D.6).
    """

    latitude: float
    base: FixedFoundation
    k_ns: float
    k_ew: float
    k_t: float
    tau: float
    w2_over_g: float
    matrix: np.ndarray
    forcing: np.ndarray
    roots_matrix: np.ndarray
    roots_polynomial: np.ndarray | None
    settled: np.ndarray

    @property
    def modes(self) -> list[Mode]:
        """The complex pairs from the matrix, Schuler-type first, then the fast pair."""
        return _classify(self.roots_matrix)[0]

    @property
    def oil_time_constants(self) -> list[float]:
        """−1/Re λ of the oil roots [s], ascending (the real roots; a slow oil pair counts twice). Empty
        without an oil vessel (tilt damping: b only follows θ at −1/τ and acts on nothing)."""
        if self.k_ns == 0.0 and self.k_ew == 0.0:
            return []
        return sorted(-1.0 / r for r in _classify(self.roots_matrix)[1] if r != 0.0)

    def settled_tilt_formula(self) -> float:
        """β_ss = k_ns (W2/g) / (1 − k_ns − Ω²/μ²) [rad] (D.6), the oil vessel at the design latitude."""
        b = self.base
        return self.k_ns * self.w2_over_g / (1 - self.k_ns - b.frame_rate**2 / b.mu**2)

    def settled_heading_error_formula(self) -> float:
        """x1 at the settled state [rad]: 0 for the oil vessel (D.6), −k_t tan φ for tilt damping (D.4)."""
        return -self.k_t * math.tan(self.latitude)

    def reduced_schuler_mode(self) -> Mode:
        """The complex pair of (D.8) with k = k_ns."""
        roots = reduced_schuler_roots(self.base.nu, self.k_ns, self.tau)
        return Mode.of(complex(max(roots, key=lambda r: r.imag)))

    def response(self, x0: np.ndarray, t: np.ndarray) -> np.ndarray:
        """x(t) of x' = A x + c from x(0) = x0, by the matrix exponential; shape (6, len(t))."""
        dev0 = np.asarray(x0, dtype=float) - self.settled
        out = np.empty((6, len(t)))
        for i, ti in enumerate(np.asarray(t, dtype=float)):
            from scipy.linalg import expm  # here: theory's start-up skips scipy

            out[:, i] = self.settled + expm(self.matrix * ti) @ dev0
        return out


def damped_foundation(latitude: float, params: CompassParameters) -> DampedFoundation:
    """The (D.5) system and its roots at latitude φ [rad] for a damped compass on a fixed foundation."""
    damping = params.damping
    if damping is None:
        raise ParameterError("damping = None: the damped theory needs a damped compass")
    ff = fixed_foundation(latitude, params)
    earth = params.earth
    lp, lm, kappa = params.pendulous_moment, params.pendulous_mass_offset, params.spring_constant
    r = earth.radius
    v = r * earth.rotation_rate * math.cos(latitude)  # (5.1)
    om = ff.frame_rate
    xi1, xi2 = ff.xi1, ff.xi2
    lbar = lp - lm * v * v / r
    tau = damping.tau
    w2g = r * earth.rotation_rate**2 * math.sin(latitude) * math.cos(latitude) / earth.gravity
    if damping.driver == "geometric":
        w2g_driver = 0.0
    else:
        w2g_driver = w2g
    p_ns, p_ew, p_t = damping.k_ns * lp, damping.k_ew * lp, damping.k_t * lp
    a = np.zeros((6, 6))
    c = np.zeros(6)
    # (4.3) on a fixed foundation (V' = 0, Ξ' = 0), PHYSICS.md §8.1, plus (D.5).
    a[0, 1] = lbar / xi1 + v / r
    a[0, 3] = -xi2 / xi1 * om
    a[0, 4] = -p_ns / xi1
    c[0] = (lm * v / xi1 - 1.0) * om
    a[1, 0] = -v / r
    a[1, 2] = lm * v / xi1 * om
    a[1, 1] = -p_t / xi1  # (D.5): ẋ2 += −(k_t lP/Ξ1) θ_ns, θ_ns = x2 + W2/g
    c[1] = -p_t / xi1 * w2g_driver
    a[2, 1] = -om
    a[2, 3] = (xi1 * v / r + kappa * math.cos(2 * ff.delta_star)) / xi2
    a[3, 0] = lm * v * om / xi2
    a[3, 2] = -lbar / xi2
    a[3, 5] = p_ew / xi2
    a[4, 1] = 1.0 / tau  # τ ḃ_ns = x2 + W2/g − b_ns
    a[4, 4] = -1.0 / tau
    c[4] = w2g_driver / tau
    a[5, 2] = 1.0 / tau  # τ ḃ_ew = x3 − (W2/g) x1 − b_ew
    a[5, 0] = -w2g_driver / tau
    a[5, 5] = -1.0 / tau
    roots = np.linalg.eigvals(a)
    poly_roots = None
    if damping.k_t == 0.0:
        poly_roots = np.roots(characteristic_polynomial_d7(ff.nu, ff.mu, om, damping.k_ns, damping.k_ew, tau))
    settled = np.linalg.solve(a, -c)
    return DampedFoundation(
        latitude,
        ff,
        damping.k_ns,
        damping.k_ew,
        damping.k_t,
        tau,
        w2g_driver,
        a,
        c,
        roots,
        poly_roots,
        settled,
    )


def nonlinear_jacobian(
    latitude: float, params: CompassParameters, step: float = 1e-7
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(J, B, y_ss): the numerical Jacobian of the six nonlinear rates at the damped settled state y_ss at
    rest (D.6) (central differences, ``step`` [rad]), and B = ∂(rates)/∂M_z there [1/(N·m·s)], M_z the
    paper's generalised moment about z fed in alone (D.9)."""
    motion = MotionInput(latitude)
    constants = ModelConstants.from_parameters(params)
    dc = DampingConstants.from_parameters(params)
    frame = frame_of(motion, constants)
    y_ss = np.array(damped_steady_state(motion, params))

    def f(y: np.ndarray, m_z: float = 0.0) -> np.ndarray:
        moments = (0.0, 0.0, m_z, 0.0)
        rate = damped_rates_from_frame(y[0], y[1], y[2], y[3], y[4], y[5], frame, constants, dc, 1.0, moments)
        return np.array(rate)

    jac = np.empty((6, 6))
    for j in range(6):
        e = np.zeros(6)
        e[j] = step
        jac[:, j] = (f(y_ss + e) - f(y_ss - e)) / (2 * step)
    dm = 1e-6 * params.pendulous_moment
    b = (f(y_ss, dm) - f(y_ss, -dm)) / (2 * dm)
    return jac, b, y_ss


@dataclass(frozen=True)
class RandomTorqueCovariance:
    """Covariance of x = (x1, x2, x3, x4, b_ns, b_ew) under a white-noise M_z of intensity S_M (D.9).

    ``a``, ``b``: the linearisation used (the nonlinear Jacobian at the damped settled state and
    B = ∂(rates)/∂M_z with M_z the generalised moment alone, as the Monte Carlo feeds it, or (D.5) with
    B = e4/Ξ2). ``p_inf`` solves A P + P Aᵀ + S_M B Bᵀ = 0 (None if A has a root with Re λ ≥ 0).
    """

    a: np.ndarray
    b: np.ndarray
    intensity: float
    p_inf: np.ndarray | None

    def at(self, t: float) -> np.ndarray:
        """P(t) from P(0) = 0: ∫0^t e^{As} Q e^{Aᵀs} ds, Q = S_M B Bᵀ.

        Van Loan's matrix exponential over a short step h = t/2^m with ‖A‖h ≤ 1/2 (over long spans its
        e^{−At} block overflows), then doubled m times: P(2h) = Φ(h) P(h) Φ(h)ᵀ + P(h), Φ(2h) = Φ(h)².
        """
        n = self.a.shape[0]
        q = self.intensity * np.outer(self.b, self.b)
        norm = float(np.linalg.norm(self.a, 1))
        m = max(0, math.ceil(math.log2(max(norm * t / 0.5, 1.0))))
        h = t / 2**m
        big = np.zeros((2 * n, 2 * n))
        big[:n, :n] = -self.a
        big[:n, n:] = q
        big[n:, n:] = self.a.T
        from scipy.linalg import expm  # here: theory's start-up skips scipy

        e = expm(big * h)
        phi = e[n:, n:].T  # e^{Ah}
        p = phi @ e[:n, n:]
        for _ in range(m):
            p = phi @ p @ phi.T + p
            phi = phi @ phi
        return 0.5 * (p + p.T)

    def variances(self, t: np.ndarray) -> np.ndarray:
        """diag P(t) at each time, shape (6, len(t)) [rad²]."""
        return np.column_stack([np.diag(self.at(float(ti))) for ti in np.atleast_1d(t)])


def random_torque_covariance(
    latitude: float, params: CompassParameters, torque_psd_z: float, *, linearisation: str = "jacobian"
) -> RandomTorqueCovariance:
    """(D.9) at rest at latitude φ [rad] for a white-noise generalised moment M_z [N²·m²·s].

    ``linearisation``: ``jacobian`` (the nonlinear rates at the damped settled state, where β_ss ≠ 0
    couples M_z into β') or ``D.5`` (the linear system, M_z enters x4' only).
    """
    if linearisation == "jacobian":
        a, b, _ = nonlinear_jacobian(latitude, params)
    elif linearisation == "D.5":
        df = damped_foundation(latitude, params)
        a = df.matrix
        b = np.zeros(6)
        b[3] = 1.0 / df.base.xi2
    else:
        raise ParameterError(f"linearisation = {linearisation!r} is not one of jacobian, D.5")
    stable = bool(np.all(np.linalg.eigvals(a).real < 0))
    from scipy.linalg import solve_continuous_lyapunov  # here: theory's start-up skips scipy

    p_inf = solve_continuous_lyapunov(a, -torque_psd_z * np.outer(b, b)) if stable else None
    return RandomTorqueCovariance(a, b, torque_psd_z, p_inf)


def switch_on_state(
    latitude: float, params: CompassParameters, initial_error: float
) -> tuple[float, float, float, float, float, float]:
    """A switch-on at rest (DAMPING.md D4): α = α* + error, β = γ = 0, δ = δ*, the oil at rest (b = θ)."""
    from .damping import oil_at_rest

    motion = MotionInput(latitude)
    eq = equilibrium(motion, params)
    return oil_at_rest((eq.alpha_star + initial_error, 0.0, 0.0, eq.delta_star), motion, params)
