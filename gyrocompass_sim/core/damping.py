"""Damping of the gyrosphere (DAMPING.md): the oil vessel (D.1)–(D.3), damping in tilt (D.4), and the valve.

With damping the state is (α, β, γ, δ, b_ns, b_ew) [rad]: b_ns, b_ew are the tilts for which the present
oil distribution is at rest (D.2). The rates of (α, β, γ, δ) are those of (1.25) (PHYSICS.md §5.3) with the
oil's and the tilt damper's moments added to the external moments; with all k = 0 they are the paper's
rates exactly. Like :mod:`.dynamics`, the functions take floats or numpy arrays (``sin=np.sin, cos=np.cos``).

The valve (D.2): open, the oil flows, τ b' = θ − b; closed, b' = 0 (the oil is frozen and its moment held).
``auto`` closes it while the ship manoeuvres — turn rate over ground |ψ'| above ``turn_rate_threshold``
(default 0.1°/s) or horizontal acceleration over ground |(v_E', v_N')| above ``acceleration_threshold``
(default 0.02 m/s²; a turn at 15 m/s and 0.1°/s has 0.026 m/s²) — and for ``hold_time`` (default 300 s)
after the manoeuvre, then opens it again.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from .dynamics import ZERO_MOMENTS, ModelConstants, Number, Trig, frame_of
from .motion import MotionInput, Scenario
from .params import CompassParameters, Damping, ParameterError, check_range

VALVE_MODES = ("open", "closed", "auto")


@dataclass(frozen=True)
class DampingConstants:
    """The numbers the damped rates need (SI): P_ns = k_ns·lP, P_ew = k_ew·lP [N·m/rad] (D.3),
    k_t·lP [N·m/rad] (D.4), 1/τ [1/s] (D.2), g [m/s²] and whether the driver is the apparent vertical."""

    p_ns: float
    p_ew: float
    p_tilt: float
    inv_tau: float
    gravity: float
    apparent: bool

    @classmethod
    def from_parameters(cls, params: CompassParameters) -> DampingConstants:
        """Precompute from validated parameters (raises if the compass is undamped)."""
        damping = params.damping
        if damping is None:
            raise ParameterError("damping = None: this compass is undamped (4-state model)")
        lp = params.pendulous_moment
        return cls(
            damping.k_ns * lp,
            damping.k_ew * lp,
            damping.k_t * lp,
            1.0 / damping.tau,
            params.earth.gravity,
            damping.driver == "apparent",
        )


@dataclass(frozen=True)
class Valve:
    """The oil valve (D.2): ``mode`` open | closed | auto, and the thresholds of ``auto`` (module docstring).

    Attributes:
        mode: ``open`` (default), ``closed`` (frozen for the whole run) or ``auto``.
        turn_rate_threshold: |ψ'| above which the ship manoeuvres [rad/s] (default 0.1°/s).
        acceleration_threshold: |a| over ground above which the ship manoeuvres [m/s²] (default 0.02).
        hold_time: the valve stays closed this long after the manoeuvre ends [s] (default 300).
    """

    mode: str = "open"
    turn_rate_threshold: float = math.radians(0.1)
    acceleration_threshold: float = 0.02
    hold_time: float = 300.0

    def __post_init__(self) -> None:
        if self.mode not in VALVE_MODES:
            raise ParameterError(f"valve = {self.mode!r} is not one of {', '.join(VALVE_MODES)}")
        check_range("valve.turn_rate_threshold", self.turn_rate_threshold, 0.0, None, unit=" rad/s")
        check_range("valve.acceleration_threshold", self.acceleration_threshold, 0.0, None, unit=" m/s^2")
        check_range("valve.hold_time", self.hold_time, 0.0, None, unit=" s")

    def manoeuvring(self, v_east: float, v_north: float, a_east: float, a_north: float) -> bool:
        """True if the turn rate ψ' = (v_N a_E − v_E a_N)/v² or the acceleration exceeds its threshold."""
        accel = math.hypot(a_east, a_north)
        speed2 = v_east * v_east + v_north * v_north
        turn = abs(v_north * a_east - v_east * a_north) / speed2 if speed2 > 1e-6 else 0.0
        return turn > self.turn_rate_threshold or accel > self.acceleration_threshold


class ValveController:
    """The valve in real time: :meth:`update` with the present time and motion returns open (True) or not.

    ``auto``: closed while :meth:`Valve.manoeuvring`, and until ``hold_time`` after the last time it was.
    """

    def __init__(self, valve: Valve) -> None:
        self.valve = valve
        self.last_manoeuvre: float | None = None
        self.open = valve.mode != "closed"

    def update(self, t: float, motion: MotionInput) -> bool:
        """The valve state for time t [s] given the motion then."""
        v = self.valve
        if v.mode != "auto":
            self.open = v.mode == "open"
            return self.open
        if v.manoeuvring(motion.v_east, motion.v_north, motion.a_east, motion.a_north):
            self.last_manoeuvre = t
        self.open = self.last_manoeuvre is None or t - self.last_manoeuvre >= v.hold_time
        return self.open


def valve_schedule(
    valve: Valve, scenario: Scenario, duration: float, resolution: float = 1.0
) -> list[tuple[float, float]]:
    """Closed intervals [t0, t1] [s] of the valve over a scenario run from 0 to ``duration``.

    The scenario is sampled at the midpoints of a grid made of its breakpoints and a uniform grid of
    ``resolution`` [s]; a manoeuvring cell [a, b] closes the valve over [a, b + hold_time]. ``closed``
    gives [0, ∞), ``open`` nothing.
    """
    if valve.mode == "open":
        return []
    if valve.mode == "closed":
        return [(0.0, math.inf)]
    n = max(1, math.ceil(duration / resolution))
    grid = sorted({*(k * duration / n for k in range(n + 1)), *scenario.breakpoints(duration)})
    closed: list[tuple[float, float]] = []
    for a, b in zip(grid[:-1], grid[1:], strict=True):
        vel = scenario.velocity(0.5 * (a + b))
        if valve.manoeuvring(vel.v_east, vel.v_north, vel.a_east, vel.a_north):
            end = b + valve.hold_time
            if closed and a <= closed[-1][1]:
                closed[-1] = (closed[-1][0], max(closed[-1][1], end))
            else:
                closed.append((a, end))
    return closed


def valve_open_at(schedule: Sequence[tuple[float, float]], t: float) -> bool:
    """Open at time t unless t lies in [t0, t1) of a closed interval of :func:`valve_schedule`."""
    return not any(t0 <= t < t1 for t0, t1 in schedule)


def oil_drivers(
    alpha: Number,
    beta: Number,
    gamma: Number,
    frame: tuple[Number, Number, Number, Number, Number, Number],
    dc: DampingConstants,
    sin: Trig = math.sin,
    cos: Trig = math.cos,
    asin: Trig = math.asin,
    sqrt: Trig = math.sqrt,
) -> tuple[Number, Number]:
    """θ_ns, θ_ew [rad] (D.1): tilts of the sphere's z and x axes above the apparent horizontal
    (W = 0 for the geometric driver), with the direction cosines of PHYSICS.md §1.2."""
    sa, ca = sin(alpha), cos(alpha)
    sb, cb = sin(beta), cos(beta)
    sg, cg = sin(gamma), cos(gamma)
    z_e, z_n, z_u = -sa * cb, ca * cb, sb
    x_e, x_n, x_u = -ca * cg + sa * sb * sg, -sa * cg - ca * sb * sg, cb * sg
    if not dc.apparent:
        return asin(z_u), asin(x_u)
    _, _, _, w1, w2, w3 = frame
    up = dc.gravity + w3
    big_g = sqrt(w1 * w1 + w2 * w2 + up * up)  # G = |g_eff| (D.1)
    return asin((w1 * z_e + w2 * z_n + up * z_u) / big_g), asin((w1 * x_e + w2 * x_n + up * x_u) / big_g)


def damped_rates_from_frame(
    alpha: Number,
    beta: Number,
    gamma: Number,
    delta: Number,
    b_ns: Number,
    b_ew: Number,
    frame: tuple[Number, Number, Number, Number, Number, Number],
    constants: ModelConstants,
    dc: DampingConstants,
    valve_open: Number = 1.0,
    moments: tuple[Number, Number, Number, Number] = ZERO_MOMENTS,
    sin: Trig = math.sin,
    cos: Trig = math.cos,
    asin: Trig = math.asin,
    sqrt: Trig = math.sqrt,
) -> tuple[Number, Number, Number, Number, Number, Number]:
    """(α', β', γ', δ', b_ns', b_ew') [rad/s]: (1.25) with the oil moments (D.3), the tilt damper (D.4)
    and the oil flow (D.2). ``valve_open`` is 1 (open) or 0 (closed; b' = 0); ``moments`` are further
    external moments (M_ζ, M_x*, M_z, M_y1) [N·m], added to the damping moments."""
    # One pass: the trigonometry is shared by the drivers (D.1), the moments (D.3) and (1.25). The (1.25)
    # part is the arithmetic of dynamics.rates_from_frame, term for term (k = 0 is tested bit for bit).
    u1, u2, u3, w1, w2, w3 = frame
    c = constants
    sa, ca = sin(alpha), cos(alpha)
    sb, cb = sin(beta), cos(beta)
    sg, cg = sin(gamma), cos(gamma)
    sd, cd = sin(delta), cos(delta)
    # (D.1): rows z and x of the direction cosines (PHYSICS.md §1.2).
    z_e, z_n, z_u = -sa * cb, ca * cb, sb
    x_e, x_n, x_u = -ca * cg + sa * sb * sg, -sa * cg - ca * sb * sg, cb * sg
    if dc.apparent:
        up = dc.gravity + w3
        big_g = sqrt(w1 * w1 + w2 * w2 + up * up)  # G = |g_eff|
        theta_ns = asin((w1 * z_e + w2 * z_n + up * z_u) / big_g)
        theta_ew = asin((w1 * x_e + w2 * x_n + up * x_u) / big_g)
    else:
        theta_ns, theta_ew = asin(z_u), asin(x_u)
    # (D.3): M = −P_ns b_ns x̂ + P_ew b_ew ẑ; M·ζ̂ = −P_ns b_ns x_U + P_ew b_ew z_U, M·x̂* = −P_ns b_ns cos γ
    # exactly (x̂·x̂* = cos γ, ẑ·x̂* = 0), M·ẑ = P_ew b_ew (x̂ ⊥ ẑ), M_y1 = 0; (D.4) adds −k_t lP θ_ns to M_ζ.
    m_ns, m_ew = dc.p_ns * b_ns, dc.p_ew * b_ew
    m_zeta = moments[0] + (-m_ns * cb * sg + m_ew * sb - dc.p_tilt * theta_ns)
    m_xstar = moments[1] + -m_ns * cg
    m_z = moments[2] + m_ew
    m_y1 = moments[3]
    # (1.25) solved in the order of PHYSICS.md §5.3, as in dynamics.rates_from_frame.
    xi = c.angular_momentum * (c.cos_epsilon * cd + c.sin_epsilon * sd)
    h = c.angular_momentum * (c.sin_epsilon * cd - c.cos_epsilon * sd)
    lm = c.pendulous_mass_offset
    lm_w1, lm_w2 = lm * w1, lm * w2
    pend = c.pendulous_moment + lm * w3
    sb_cg, sb_sg = sb * cg, sb * sg
    q_alpha = lm_w1 * (-sa * sg + ca * sb_cg) + lm_w2 * (ca * sg + sa * sb_cg)  # (1.24)
    q_beta = (lm_w1 * sa - lm_w2 * ca) * cb * cg - pend * sb_cg
    q_gamma = lm_w1 * (ca * cg - sa * sb_sg) + lm_w2 * (sa * cg + ca * sb_sg) - pend * cb * sg
    d_delta = (q_gamma + m_z) / h
    d_beta = (q_alpha + m_zeta - h * sb * d_delta) / (xi * cb) - (u1 * ca + u2 * sa)
    d_alpha = ((-q_beta + m_xstar) / xi - (u1 * sa * sb - u2 * ca * sb + u3 * cb)) / cb
    d_gamma = (
        (c.spring_constant * sd * cd - m_y1) / h - d_alpha * sb - (-u1 * sa * cb + u2 * ca * cb + u3 * sb)
    )
    flow = valve_open * dc.inv_tau
    return d_alpha, d_beta, d_gamma, d_delta, flow * (theta_ns - b_ns), flow * (theta_ew - b_ew)  # (D.2)


def damped_rates(
    state: Sequence[float],
    motion: MotionInput,
    constants: ModelConstants,
    dc: DampingConstants,
    valve_open: float = 1.0,
    moments: tuple[float, float, float, float] = ZERO_MOMENTS,
) -> tuple[float, float, float, float, float, float]:
    """The six rates [rad/s] for a :class:`MotionInput` (see :func:`damped_rates_from_frame`)."""
    a, b, g, d, bn, be = state
    return damped_rates_from_frame(
        a, b, g, d, bn, be, frame_of(motion, constants), constants, dc, valve_open, moments
    )


def rk4_step6(
    y: Sequence[Number],
    h: float,
    frame: tuple[Number, Number, Number, Number, Number, Number],
    constants: ModelConstants,
    dc: DampingConstants,
    valve_open: Number,
    moments: tuple[Number, Number, Number, Number],
    sin: Trig = math.sin,
    cos: Trig = math.cos,
    asin: Trig = math.asin,
    sqrt: Trig = math.sqrt,
) -> tuple[Number, ...]:
    """One classical RK4 step of the six damped rates with frame, valve and moments held over the step."""
    trig = (sin, cos, asin, sqrt)
    f = damped_rates_from_frame
    a, b, g, d, bn, be = y
    k1 = f(a, b, g, d, bn, be, frame, constants, dc, valve_open, moments, *trig)
    h2 = 0.5 * h
    k2 = f(
        a + h2 * k1[0], b + h2 * k1[1], g + h2 * k1[2], d + h2 * k1[3], bn + h2 * k1[4], be + h2 * k1[5],
        frame, constants, dc, valve_open, moments, *trig,
    )  # fmt: skip
    k3 = f(
        a + h2 * k2[0], b + h2 * k2[1], g + h2 * k2[2], d + h2 * k2[3], bn + h2 * k2[4], be + h2 * k2[5],
        frame, constants, dc, valve_open, moments, *trig,
    )  # fmt: skip
    k4 = f(
        a + h * k3[0], b + h * k3[1], g + h * k3[2], d + h * k3[3], bn + h * k3[4], be + h * k3[5],
        frame, constants, dc, valve_open, moments, *trig,
    )  # fmt: skip
    h6 = h / 6.0
    return (
        a + h6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0]),
        b + h6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1]),
        g + h6 * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2]),
        d + h6 * (k1[3] + 2 * k2[3] + 2 * k3[3] + k4[3]),
        bn + h6 * (k1[4] + 2 * k2[4] + 2 * k3[4] + k4[4]),
        be + h6 * (k1[5] + 2 * k2[5] + 2 * k3[5] + k4[5]),
    )


def oil_at_rest(
    state: Sequence[float], motion: MotionInput, params: CompassParameters
) -> tuple[float, float, float, float, float, float]:
    """A 4-state (α, β, γ, δ) extended with the oil at rest for it: b = θ of that state (D.2)."""
    constants = ModelConstants.from_parameters(params)
    dc = DampingConstants.from_parameters(params)
    a, b, g, d = (float(v) for v in state[:4])
    theta_ns, theta_ew = oil_drivers(a, b, g, frame_of(motion, constants), dc)
    return a, b, g, d, float(theta_ns), float(theta_ew)


def damping_of(params: CompassParameters) -> Damping:
    """The compass's damping, or raise :class:`ParameterError` for an undamped compass."""
    if params.damping is None:
        raise ParameterError("damping = None: this compass is undamped")
    return params.damping


def damped_steady_state(
    motion: MotionInput, params: CompassParameters
) -> tuple[float, float, float, float, float, float]:
    """The damped settled state (valve open) for a constant course: all six rates = 0 (D.6).

    Accelerations are set to zero. The rates are scaled by 1/U before the root finder (they are of order
    1e-5, DAMPING.md D3). Exactly stationary only for v_N = 0. Raises :class:`NoEquilibriumError` if the
    solver does not converge (:func:`.equilibrium.solve_rates`). The guess is the undamped steady state
    with the oil at rest.
    """
    import numpy as np

    from .equilibrium import NoEquilibriumError, solve_rates, steady_start, wrap_angle, zero_start

    steady = MotionInput(motion.latitude, motion.v_east, motion.v_north, 0.0, 0.0, motion.v_up, 0.0)
    constants = ModelConstants.from_parameters(params)
    dc = DampingConstants.from_parameters(params)
    frame = frame_of(steady, constants)
    undamped = params.with_damping(None)
    try:
        guess4 = steady_start(steady, undamped)
    except NoEquilibriumError:
        guess4 = zero_start(steady, undamped)
    guess = np.array(oil_at_rest(guess4, steady, params))
    # Add the damped settled offsets of the linear theory at rest (D.6) to the guess.
    from .damped_theory import damped_foundation

    linear = damped_foundation(steady.latitude, params).settled
    guess = guess + np.array([linear[0], linear[1], linear[2], linear[3], 0.0, 0.0])
    guess[4:] = oil_at_rest(tuple(guess[:4]), steady, params)[4:]
    u = params.earth.rotation_rate
    # Angle rates over U; oil rates times τ (then θ − b [rad]): both of order of the angles.
    scale = np.array([u, u, u, u, dc.inv_tau, dc.inv_tau])

    def residual(x: np.ndarray) -> np.ndarray:
        rate = damped_rates_from_frame(x[0], x[1], x[2], x[3], x[4], x[5], frame, constants, dc)
        return np.array(rate) / scale

    root, worst, message = solve_rates(residual, guess, scale, 1e-15)
    if worst > 1e-15:
        raise NoEquilibriumError(
            f"no damped steady state found for this motion (residual {worst:.2e} rad/s): {message}"
        )
    a, b, g, d, bn, be = (float(v) for v in root)
    return wrap_angle(a), b, g, d, bn, be


def resize_state(state: Sequence[float], params: CompassParameters, motion: MotionInput) -> tuple[float, ...]:
    """A state for ``params`` from one of another damping setting (damping switched on or off at run time):
    4 → 6 puts the oil at rest for ``motion`` (accelerations left out, (D.2)), 6 → 4 drops b_ns, b_ew, and
    a state of the right size is returned unchanged."""
    values = tuple(float(v) for v in state)
    if len(values) not in (4, 6):
        raise ParameterError(f"state has {len(values)} entries; a compass state has 4 or 6")
    if len(values) == params.state_size:
        return values
    if params.damping is None:
        return values[:4]
    steady = MotionInput(motion.latitude, motion.v_east, motion.v_north, 0.0, 0.0, motion.v_up, 0.0)
    return oil_at_rest(values, steady, params)
