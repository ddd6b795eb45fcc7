"""Integrators: a fixed-step RK4 stepper for real time, offline runs over a scenario (fixed-step RK4
or adaptive DOP853 restarted at input discontinuities), and a vectorised batch integrator for Monte
Carlo. Random torque is white noise of intensity S_M [N²·m²·s] per axis, held over each step as
M_k = sqrt(S_M/Δt)·N(0, 1) (PHYSICS.md §8.5), drawn from a seeded ``numpy.random.Generator``.

Moment axes, in this order everywhere: (M_ζ, M_x*, M_z, M_y1).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from .damping import (
    DampingConstants,
    Valve,
    ValveController,
    damped_rates_from_frame,
    damped_steady_state,
    oil_at_rest,
    rk4_step6,
    valve_open_at,
    valve_schedule,
)
from .dynamics import ModelConstants, Number, Trig, frame_and_acceleration, frame_of, rates_from_frame
from .equilibrium import equilibrium, steady_start, velocity_deviation, wrap_angle, zero_start
from .linear import reference_motion, variational_rates
from .motion import MotionInput, Scenario
from .params import CompassParameters, ParameterError, check_range

State = tuple[float, ...]
"""(α, β, γ, δ) [rad], or (α, β, γ, δ, b_ns, b_ew) with damping."""
MOMENT_AXES = ("M_zeta", "M_xstar", "M_z", "M_y1")


def check_torque_psd(torque_psd: Sequence[float]) -> tuple[float, float, float, float]:
    """Validate four non-negative intensities [N²·m²·s]."""
    values = tuple(float(v) for v in torque_psd)
    if len(values) != 4:
        raise ParameterError(f"torque_psd = {list(torque_psd)!r} must have 4 entries {MOMENT_AXES}")
    for axis, value in zip(MOMENT_AXES, values, strict=True):
        check_range(f"torque_psd[{axis}]", value, 0.0, None, unit=" N^2*m^2*s")
    return values[0], values[1], values[2], values[3]


class RealTimeStepper:
    """Advance the nonlinear model (1.25) by dt with the ship motion held over the call.

    One :meth:`step` call splits dt into ceil(dt / max_step) equal RK4 substeps. With non-zero
    ``torque_psd`` a random moment is drawn for each substep from ``rng``.

    With a damped compass the state has six entries (α, β, γ, δ, b_ns, b_ew); a 4-entry ``state`` is
    extended with the oil at rest (D.2) for ``motion`` (required then). The ``valve`` is evaluated at the
    start of each call from the stepper's clock :attr:`time` (the sum of the dt so far, kept with damping
    only) and the call's motion, and held over the call;
    :attr:`valve_open` is its state (always True for an undamped compass).
    """

    def __init__(
        self,
        params: CompassParameters,
        state: State,
        *,
        max_step: float = 1.0,
        torque_psd: Sequence[float] = (0.0, 0.0, 0.0, 0.0),
        rng: np.random.Generator | None = None,
        valve: Valve | None = None,
        motion: MotionInput | None = None,
    ) -> None:
        self.params = params
        self.constants = ModelConstants.from_parameters(params)
        self.max_step = check_range("max_step_s", max_step, 0.0, 60.0, low_open=True, unit=" s")
        self.torque_psd = check_torque_psd(torque_psd)
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.damping = None if params.damping is None else DampingConstants.from_parameters(params)
        self.valve = ValveController(valve or Valve())
        self.valve_open = True
        self.time = 0.0
        values = tuple(float(v) for v in state)
        if self.damping is not None and len(values) == 4:
            if motion is None:
                raise ParameterError(
                    "a 4-entry state for a damped compass needs motion= (the oil at rest, D.2)"
                )
            values = oil_at_rest(values, motion, params)
        if len(values) != params.state_size:
            raise ParameterError(f"state has {len(values)} entries; this compass needs {params.state_size}")
        self.state: State = values

    def step(self, dt: float, motion: MotionInput) -> State:
        """Advance by dt [s] (≥ 0) under ``motion``; returns and stores the new state."""
        if not dt > 0.0:
            if dt == 0.0:
                return self.state
            raise ParameterError(f"dt = {dt!r} s is outside the allowed range [0, inf)")
        motion.check()
        self.params.check_latitude(motion.latitude)
        c = self.constants
        frame = frame_of(motion, c)
        substeps = max(1, math.ceil(dt / self.max_step - 1e-9))
        h = dt / substeps
        noisy = any(self.torque_psd)
        if self.damping is not None:
            self.valve_open = self.valve.update(self.time, motion)
            self.state = self._step_damped(substeps, h, frame, noisy, self.damping)
            self.time += dt
            return self.state
        a, b, g, d = self.state
        for _ in range(substeps):
            moments = self._draw(h) if noisy else (0.0, 0.0, 0.0, 0.0)
            a, b, g, d = rk4_step(a, b, g, d, h, frame, c, moments)
        if not all(math.isfinite(v) for v in (a, b, g, d)):
            raise FloatingPointError("the compass state became non-finite")
        self.state = (a, b, g, d)
        return self.state

    def _step_damped(
        self,
        substeps: int,
        h: float,
        frame: tuple[float, float, float, float, float, float],
        noisy: bool,
        damping: DampingConstants,
    ) -> State:
        """The damped substeps (D.1)–(D.4) with the valve held over the call."""
        y: tuple[float, ...] = self.state
        valve = 1.0 if self.valve_open else 0.0
        for _ in range(substeps):
            moments = self._draw(h) if noisy else (0.0, 0.0, 0.0, 0.0)
            y = rk4_step6(y, h, frame, self.constants, damping, valve, moments)
        if not all(math.isfinite(v) for v in y):
            raise FloatingPointError("the compass state became non-finite")
        return y

    def _draw(self, h: float) -> tuple[float, float, float, float]:
        n = self.rng.standard_normal(4)
        s = self.torque_psd
        return (
            math.sqrt(s[0] / h) * n[0],
            math.sqrt(s[1] / h) * n[1],
            math.sqrt(s[2] / h) * n[2],
            math.sqrt(s[3] / h) * n[3],
        )


def rk4_step(
    a: Number,
    b: Number,
    g: Number,
    d: Number,
    h: float,
    frame: tuple[Number, Number, Number, Number, Number, Number],
    constants: ModelConstants,
    moments: tuple[Number, Number, Number, Number],
    sin: Trig = math.sin,
    cos: Trig = math.cos,
) -> tuple[Number, Number, Number, Number]:
    """One classical RK4 step of (1.25) with frame and moments held over the step (floats, or numpy
    arrays of trajectories with ``sin=np.sin, cos=np.cos``)."""
    k1 = rates_from_frame(a, b, g, d, frame, constants, moments, sin, cos)
    h2 = 0.5 * h
    k2 = rates_from_frame(
        a + h2 * k1[0], b + h2 * k1[1], g + h2 * k1[2], d + h2 * k1[3], frame, constants, moments, sin, cos
    )
    k3 = rates_from_frame(
        a + h2 * k2[0], b + h2 * k2[1], g + h2 * k2[2], d + h2 * k2[3], frame, constants, moments, sin, cos
    )
    k4 = rates_from_frame(
        a + h * k3[0], b + h * k3[1], g + h * k3[2], d + h * k3[3], frame, constants, moments, sin, cos
    )
    h6 = h / 6.0
    return (
        a + h6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0]),
        b + h6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1]),
        g + h6 * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2]),
        d + h6 * (k1[3] + 2 * k2[3] + 2 * k3[3] + k4[3]),
    )


@dataclass(frozen=True)
class SimulationResult:
    """An offline run sampled at output times; arrays of equal length, SI and radians.

    Columns: t, latitude, v_east, v_north, course, alpha, beta, gamma, delta, alpha_star,
    delta_star, x (shape (4, n): x1..x4 of (4.1)); with damping also b_ns, b_ew [rad] (D.2) and
    valve_open (bool, the valve over the interval starting at t), else None.
    """

    t: np.ndarray
    latitude: np.ndarray
    v_east: np.ndarray
    v_north: np.ndarray
    course: np.ndarray
    alpha: np.ndarray
    beta: np.ndarray
    gamma: np.ndarray
    delta: np.ndarray
    alpha_star: np.ndarray
    delta_star: np.ndarray
    x: np.ndarray
    b_ns: np.ndarray | None = None
    b_ew: np.ndarray | None = None
    valve_open: np.ndarray | None = None

    @property
    def heading_indicated(self) -> np.ndarray:
        """ψ + α mod 2π [rad] (§1.4)."""
        return np.mod(self.course + self.alpha, 2 * np.pi)

    @property
    def heading_corrected(self) -> np.ndarray:
        """ψ + α − α* mod 2π [rad]: the speed-corrected heading."""
        return np.mod(self.course + self.alpha - self.alpha_star, 2 * np.pi)


START_MODES = ("zero", "steady")
MODELS = ("nonlinear", "linear")
METHODS = ("rk4", "adaptive")


def simulate(
    params: CompassParameters,
    scenario: Scenario,
    latitude: float,
    duration: float,
    output_interval: float,
    *,
    start: str = "zero",
    model: str = "nonlinear",
    fixed_latitude: bool = False,
    torque_psd: Sequence[float] = (0.0, 0.0, 0.0, 0.0),
    seed: int = 0,
    method: str = "rk4",
    max_step: float = 1.0,
    rtol: float = 1e-10,
    atol: float = 1e-13,
    valve: Valve | None = None,
    initial_heading_error: float = 0.0,
) -> SimulationResult:
    """Run the compass over a scenario from t = 0 to ``duration`` [s], sampled every ``output_interval``.

    A damped compass (``params.damping``) integrates six states; its ``valve`` (default open) follows
    :func:`valve_schedule` of the scenario, whose switch times become integration breakpoints. The zero
    start has the oil at rest (b = θ of the start state (D.2), with the accelerations at t = 0 left out);
    ``start = steady`` with damping is the damped settled state (D.6). ``initial_heading_error`` [rad]
    is added to α of the start (a switch-on error).

    ``model``: ``nonlinear`` (1.25) or ``linear`` (4.3) (x about the reference motion). ``start``:
    ``zero`` (the paper's x(0) = 0) or ``steady`` (§6). Latitude follows φ' = v_N/R unless
    ``fixed_latitude``. ``method``: ``rk4`` (fixed step ≤ ``max_step``, aligned with the scenario's
    breakpoints; required with random torque) or ``adaptive`` (DOP853 restarted at breakpoints).
    """
    check_range("duration", duration, 0.0, None, low_open=True, unit=" s")
    check_range("output_interval", output_interval, 0.0, duration, low_open=True, unit=" s")
    if start not in START_MODES:
        raise ParameterError(f"start = {start!r} is not one of {', '.join(START_MODES)}")
    if model not in MODELS:
        raise ParameterError(f"model = {model!r} is not one of {', '.join(MODELS)}")
    if method not in METHODS:
        raise ParameterError(f"method = {method!r} is not one of {', '.join(METHODS)}")
    psd = check_torque_psd(torque_psd)
    if any(psd) and method != "rk4":
        raise ParameterError("random torque needs method = 'rk4' (noise is held over fixed steps)")
    params.check_latitude(latitude, "latitude")
    constants = ModelConstants.from_parameters(params)
    r = params.earth.radius
    n_out = int(math.floor(duration / output_interval + 1e-9)) + 1
    t_out = np.arange(n_out) * output_interval

    def motion_at(t: float, phi: float) -> MotionInput:
        v = scenario.velocity(t)
        return MotionInput(phi, v.v_east, v.v_north, v.a_east, v.a_north)

    motion0 = motion_at(0.0, latitude)
    eq0 = equilibrium(motion0, params)
    if params.damping is not None:
        return _simulate_damped(
            params, scenario, latitude, duration, t_out, start, model, fixed_latitude, psd, seed, method,
            max_step, rtol, atol, valve or Valve(), initial_heading_error,
        )  # fmt: skip
    start_state = zero_start(motion0, params) if start == "zero" else steady_start(motion0, params)
    if initial_heading_error:
        start_state = (start_state[0] + initial_heading_error, *start_state[1:])

    if model == "nonlinear":
        y0 = [*start_state, latitude]

        def rhs(t: float, y: Sequence[float], moments: tuple[float, float, float, float]) -> list[float]:
            v = scenario.velocity(t)
            phi = latitude if fixed_latitude else y[4]
            frame = frame_and_acceleration(
                phi, v.v_east, v.v_north, v.a_east, v.a_north, 0.0, 0.0, r, constants.rotation_rate
            )
            rates = rates_from_frame(y[0], y[1], y[2], y[3], frame, constants, moments)
            return [*rates, 0.0 if fixed_latitude else v.v_north / r]
    else:
        x_start = (
            wrap_angle(start_state[0] - eq0.alpha_star),
            start_state[1],
            start_state[2],
            start_state[3] - eq0.delta_star,
        )
        y0 = [*x_start, latitude]

        def rhs(t: float, y: Sequence[float], moments: tuple[float, float, float, float]) -> list[float]:
            phi = latitude if fixed_latitude else y[4]
            motion = motion_at(t, phi)
            rates = variational_rates(
                (y[0], y[1], y[2], y[3]), reference_motion(motion, params), params, moments
            )
            return [*rates, 0.0 if fixed_latitude else motion.v_north / r]

    breakpoints = scenario.breakpoints(duration)
    if method == "rk4":
        rng = np.random.default_rng(seed)
        states = _rk4_over_grid(rhs, y0, t_out, breakpoints, max_step, psd, rng)
    else:
        states = _adaptive_over_grid(rhs, y0, t_out, breakpoints, rtol, atol, math.inf)
    return _result(params, scenario, t_out, states, model)


def _rk4_over_grid(
    rhs: Callable[[float, Sequence[float], tuple[float, float, float, float]], list[float]],
    y0: Sequence[float],
    t_out: np.ndarray,
    breakpoints: Sequence[float],
    max_step: float,
    psd: tuple[float, float, float, float],
    rng: np.random.Generator,
    on_interval: Callable[[float, float], None] | None = None,
) -> np.ndarray:
    """Fixed-step RK4 through every output time and breakpoint, substeps ≤ max_step.

    ``on_interval(t0, t1)`` is called before each grid interval (the damped path sets its valve there).
    """
    grid = sorted(set(t_out.tolist()) | set(breakpoints))
    out_index = {t: i for i, t in enumerate(t_out.tolist())}
    states = np.empty((len(t_out), len(y0)))
    y = list(y0)
    states[0] = y
    noisy = any(psd)
    zero = (0.0, 0.0, 0.0, 0.0)
    n = len(y)
    for t0, t1 in zip(grid[:-1], grid[1:], strict=True):
        if on_interval is not None:
            on_interval(t0, t1)
        substeps = max(1, math.ceil((t1 - t0) / max_step - 1e-9))
        h = (t1 - t0) / substeps
        for k in range(substeps):
            t = t0 + k * h
            t_next = t1 if k == substeps - 1 else t + h
            if noisy:
                normals = rng.standard_normal(4)
                moments = tuple(math.sqrt(s / h) * z for s, z in zip(psd, normals, strict=True))
            else:
                moments = zero
            k1 = rhs(t, y, moments)
            k2 = rhs(t + 0.5 * h, [y[i] + 0.5 * h * k1[i] for i in range(n)], moments)
            k3 = rhs(t + 0.5 * h, [y[i] + 0.5 * h * k2[i] for i in range(n)], moments)
            # Last stage at the left limit of t + h: accelerations may jump at a breakpoint there.
            k4 = rhs(math.nextafter(t_next, t), [y[i] + h * k3[i] for i in range(n)], moments)
            y = [y[i] + h / 6.0 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]) for i in range(n)]
        if t1 in out_index:
            states[out_index[t1]] = y
    return states


def _adaptive_over_grid(
    rhs: Callable[[float, Sequence[float], tuple[float, float, float, float]], list[float]],
    y0: Sequence[float],
    t_out: np.ndarray,
    breakpoints: Sequence[float],
    rtol: float,
    atol: float,
    max_step: float,
    on_interval: Callable[[float, float], None] | None = None,
) -> np.ndarray:
    """DOP853 (scipy ``solve_ivp``) restarted at each breakpoint; dense output at the output times."""
    from scipy.integrate import solve_ivp  # here, not at import (start-up time)

    zero = (0.0, 0.0, 0.0, 0.0)
    edges = [0.0, *[b for b in breakpoints if 0.0 < b < t_out[-1]], float(t_out[-1])]
    states = np.empty((len(t_out), len(y0)))
    states[0] = y0
    y = np.asarray(y0, dtype=float)
    for t0, t1 in zip(edges[:-1], edges[1:], strict=True):
        if on_interval is not None:
            on_interval(t0, t1)
        mask = (t_out > t0) & (t_out <= t1)
        t_eval = np.append(t_out[mask], t1) if not mask.any() or t_out[mask][-1] != t1 else t_out[mask]
        sol = solve_ivp(
            lambda t, yy: rhs(t, yy, zero),
            (t0, t1),
            y,
            method="DOP853",
            t_eval=t_eval,
            rtol=rtol,
            atol=atol,
            max_step=max_step,
        )
        if not sol.success:
            raise RuntimeError(f"solve_ivp failed: {sol.message}")
        states[mask] = sol.y[:, : int(mask.sum())].T
        y = sol.y[:, -1]
    return states


def _result(
    params: CompassParameters, scenario: Scenario, t_out: np.ndarray, states: np.ndarray, model: str
) -> SimulationResult:
    """Assemble the output columns (α*, δ* at the current V and φ) from integrated states."""
    n = len(t_out)
    cols = {k: np.empty(n) for k in ("v_east", "v_north", "course", "alpha_star", "delta_star")}
    for i, t in enumerate(t_out):
        v = scenario.velocity(float(t))
        eq = equilibrium(MotionInput(float(states[i, 4]), v.v_east, v.v_north), params)
        cols["v_east"][i], cols["v_north"][i], cols["course"][i] = v.v_east, v.v_north, v.course
        cols["alpha_star"][i], cols["delta_star"][i] = eq.alpha_star, eq.delta_star
    if model == "nonlinear":
        alpha, beta, gamma, delta = states[:, 0], states[:, 1], states[:, 2], states[:, 3]
        x = np.vstack(
            [
                np.remainder(alpha - cols["alpha_star"] + np.pi, 2 * np.pi) - np.pi,
                beta,
                gamma,
                delta - cols["delta_star"],
            ]
        )
    else:
        x = states[:, :4].T.copy()
        alpha, beta, gamma, delta = x[0] + cols["alpha_star"], x[1], x[2], x[3] + cols["delta_star"]
    return SimulationResult(
        t=t_out,
        latitude=states[:, 4].copy(),
        v_east=cols["v_east"],
        v_north=cols["v_north"],
        course=cols["course"],
        alpha=alpha.copy(),
        beta=beta.copy(),
        gamma=gamma.copy(),
        delta=delta.copy(),
        alpha_star=cols["alpha_star"],
        delta_star=cols["delta_star"],
        x=x,
    )


def _simulate_damped(
    params: CompassParameters,
    scenario: Scenario,
    latitude: float,
    duration: float,
    t_out: np.ndarray,
    start: str,
    model: str,
    fixed_latitude: bool,
    psd: tuple[float, float, float, float],
    seed: int,
    method: str,
    max_step: float,
    rtol: float,
    atol: float,
    valve: Valve,
    initial_heading_error: float,
) -> SimulationResult:
    """:func:`simulate` for a damped compass: six states (+ φ), the valve schedule as breakpoints."""
    constants = ModelConstants.from_parameters(params)
    dc = DampingConstants.from_parameters(params)
    r, u = params.earth.radius, constants.rotation_rate
    v0 = scenario.velocity(0.0)
    motion0 = MotionInput(latitude, v0.v_east, v0.v_north, v0.a_east, v0.a_north)
    if start == "zero":
        four = zero_start(motion0, params)
        # The oil at rest as on the course before any manoeuvre: accelerations zero (a run that starts
        # inside a turn would otherwise start with the oil flowed toward the turn's apparent vertical).
        unaccelerated = MotionInput(latitude, v0.v_east, v0.v_north)
        start_state = oil_at_rest((four[0] + initial_heading_error, *four[1:]), unaccelerated, params)
    else:
        settled = damped_steady_state(motion0, params)
        start_state = (settled[0] + initial_heading_error, *settled[1:])
    schedule = valve_schedule(valve, scenario, duration, resolution=min(1.0, max_step))
    current = [1.0]

    def on_interval(t0: float, t1: float) -> None:
        current[0] = 1.0 if valve_open_at(schedule, 0.5 * (t0 + t1)) else 0.0

    if model == "nonlinear":
        y0 = [*start_state, latitude]

        def rhs(t: float, y: Sequence[float], moments: tuple[float, float, float, float]) -> list[float]:
            v = scenario.velocity(t)
            phi = latitude if fixed_latitude else y[6]
            frame = frame_and_acceleration(phi, v.v_east, v.v_north, v.a_east, v.a_north, 0.0, 0.0, r, u)
            out = damped_rates_from_frame(
                y[0], y[1], y[2], y[3], y[4], y[5], frame, constants, dc, current[0], moments
            )
            return [*out, 0.0 if fixed_latitude else v.v_north / r]
    else:
        eq0 = equilibrium(motion0, params)
        y0 = [
            wrap_angle(start_state[0] - eq0.alpha_star),
            start_state[1],
            start_state[2],
            start_state[3] - eq0.delta_star,
            start_state[4],
            start_state[5],
            latitude,
        ]

        def rhs(t: float, y: Sequence[float], moments: tuple[float, float, float, float]) -> list[float]:
            phi = latitude if fixed_latitude else y[6]
            v = scenario.velocity(t)
            motion = MotionInput(phi, v.v_east, v.v_north, v.a_east, v.a_north)
            d_x, d_b = _damped_variational(y[:6], motion, params, constants, dc, current[0], moments)
            return [*d_x, *d_b, 0.0 if fixed_latitude else motion.v_north / r]

    edges = sorted({*scenario.breakpoints(duration), *(e for iv in schedule for e in iv if 0 < e < duration)})
    if method == "rk4":
        rng = np.random.default_rng(seed)
        states = _rk4_over_grid(rhs, y0, t_out, edges, max_step, psd, rng, on_interval)
    else:
        states = _adaptive_over_grid(rhs, y0, t_out, edges, rtol, atol, math.inf, on_interval)
    result = _result(params, scenario, t_out, np.column_stack([states[:, :4], states[:, 6]]), model)
    open_out = np.array([valve_open_at(schedule, float(t)) for t in t_out])
    return replace(result, b_ns=states[:, 4].copy(), b_ew=states[:, 5].copy(), valve_open=open_out)


def _damped_variational(
    y: Sequence[float],
    motion: MotionInput,
    params: CompassParameters,
    constants: ModelConstants,
    dc: DampingConstants,
    valve: float,
    moments: tuple[float, float, float, float],
) -> tuple[tuple[float, float, float, float], tuple[float, float]]:
    """Rates of the linear damped model: (4.3) with (D.5) generalised to a moving base.

    The drivers (D.1) are linearised about the reference motion (α*, 0, 0, δ*):
    θ_ns ≈ [W2 cos α* − W1 sin α* − (W1 cos α* + W2 sin α*) x1 + (g + W3) x2]/G and
    θ_ew ≈ [−W1 cos α* − W2 sin α* + (W1 sin α* − W2 cos α*) x1 + (g + W3) x3]/G (W = 0 for the
    geometric driver); the moments (D.3) to first order: M_x* = −P_ns b_ns, M_z = P_ew b_ew,
    M_ζ = −k_t lP θ_ns (D.4). On a fixed foundation this is (D.5).
    """
    x1, x2, x3, x4, b_ns, b_ew = y
    if dc.apparent:
        _, _, _, w1, w2, w3 = frame_of(motion, constants)
    else:
        w1 = w2 = w3 = 0.0
    a_star = velocity_deviation(motion, params)
    sa, ca = math.sin(a_star), math.cos(a_star)
    up = dc.gravity + w3
    big_g = math.sqrt(w1 * w1 + w2 * w2 + up * up)
    theta_ns = (w2 * ca - w1 * sa - (w1 * ca + w2 * sa) * x1 + up * x2) / big_g
    theta_ew = (-w1 * ca - w2 * sa + (w1 * sa - w2 * ca) * x1 + up * x3) / big_g
    total = (
        moments[0] - dc.p_tilt * theta_ns,
        moments[1] - dc.p_ns * b_ns,
        moments[2] + dc.p_ew * b_ew,
        moments[3],
    )
    d_x = variational_rates((x1, x2, x3, x4), reference_motion(motion, params), params, total)
    flow = valve * dc.inv_tau
    return d_x, (flow * (theta_ns - b_ns), flow * (theta_ew - b_ew))  # (D.2), (D.5)


@dataclass(frozen=True)
class MonteCarloResult:
    """Sample variances of x1..x4 over the runs at the output times (shape (4, n)) [rad²]; with damping
    also of b_ns, b_ew (``oil_variance``, shape (2, n)) and the valve state (``valve_open``, shape (n,))."""

    t: np.ndarray
    variance: np.ndarray
    runs: int
    oil_variance: np.ndarray | None = None
    valve_open: np.ndarray | None = None


def monte_carlo(
    params: CompassParameters,
    latitude: float,
    runs: int,
    duration: float,
    output_interval: float,
    torque_psd: Sequence[float],
    *,
    seed: int = 0,
    step: float = 1.0,
    motion: MotionInput | None = None,
    progress: Callable[[float], None] | None = None,
    valve: Valve | None = None,
) -> MonteCarloResult:
    """Vectorised RK4 of N = ``runs`` trajectories of (1.25) in one array, ship at rest by default.

    All runs start at the zero start (§6); each step draws independent moments per run. The sample
    variance (ddof = 1) of x1..x4 is returned at the output times. ``progress`` gets the done fraction.

    A damped compass integrates six states per run, starting at the damped settled state (D.6) (so the
    variance is the noise response alone); the moments are the generalised moments of (1.25) fed in as
    they are (M_z alone, as in (6.1)–(6.9), DAMPING.md (D.9)). The ``valve`` (open by default; ``auto``
    stays open on a constant course) is held for the run.
    """
    runs = int(check_range("runs", runs, 2, 10_000_000))
    check_range("duration", duration, 0.0, None, low_open=True, unit=" s")
    check_range("step", step, 0.0, output_interval, low_open=True, unit=" s")
    psd = check_torque_psd(torque_psd)
    motion = motion or MotionInput(latitude)
    params.check_latitude(motion.latitude)
    constants = ModelConstants.from_parameters(params)
    frame = frame_and_acceleration(
        motion.latitude,
        motion.v_east,
        motion.v_north,
        motion.a_east,
        motion.a_north,
        0.0,
        0.0,
        constants.radius,
        constants.rotation_rate,
    )
    eq = equilibrium(motion, params)
    damped = params.damping is not None
    if damped:
        dc = DampingConstants.from_parameters(params)
        start: tuple[float, ...] = damped_steady_state(motion, params)
        controller = ValveController(valve or Valve())
        valve_value = 1.0 if controller.update(0.0, motion) else 0.0
    else:
        start = zero_start(motion, params)
    rng = np.random.default_rng(seed)
    state = [np.full(runs, v, dtype=float) for v in start]
    n_out = int(math.floor(duration / output_interval + 1e-9)) + 1
    t_out = np.arange(n_out) * output_interval
    steps_per_output = max(1, round(output_interval / step))
    h = output_interval / steps_per_output
    variance = np.zeros((4, n_out))
    oil_variance = np.zeros((2, n_out)) if damped else None
    active = [i for i, s in enumerate(psd) if s > 0]
    zeros = np.zeros(runs)
    for k in range(1, n_out):
        for _ in range(steps_per_output):
            moments = [zeros, zeros, zeros, zeros]
            for axis in active:
                moments[axis] = math.sqrt(psd[axis] / h) * rng.standard_normal(runs)
            m = (moments[0], moments[1], moments[2], moments[3])
            if damped:
                trig = (np.sin, np.cos, np.arcsin, np.sqrt)
                state = list(rk4_step6(state, h, frame, constants, dc, valve_value, m, *trig))
            else:
                state = list(
                    rk4_step(state[0], state[1], state[2], state[3], h, frame, constants, m, np.sin, np.cos)
                )
        x1 = np.remainder(state[0] - eq.alpha_star + np.pi, 2 * np.pi) - np.pi
        devs = (x1, state[1], state[2], state[3] - eq.delta_star)
        for j in range(4):
            variance[j, k] = np.var(devs[j], ddof=1)
        if oil_variance is not None:
            oil_variance[0, k] = np.var(state[4], ddof=1)
            oil_variance[1, k] = np.var(state[5], ddof=1)
        if progress is not None:
            progress(k / (n_out - 1))
    if not damped:
        return MonteCarloResult(t_out, variance, runs)
    return MonteCarloResult(t_out, variance, runs, oil_variance, np.full(n_out, valve_value > 0))
