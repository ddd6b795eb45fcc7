"""Batch integrator: N independent trajectories of (1.25) in one call, each with its own compass,
latitude, manoeuvre, start, random-torque intensity and seed (PHYSICS.md §3–§6, §8.5).

The integration is the fixed-step RK4 of :func:`.integrate.simulate` (``method='rk4'``, latitude
integrated with φ' = v_N/R, stage times t, t + h/2, t + h/2 and the left limit of t + h, steps split at
the manoeuvre's breakpoints), so a trajectory of the batch equals the scalar run with
``output_interval = max_step = step`` to rounding (the tests hold it to 1e-12 rad). Random torque
draws ``standard_normal(4)`` per grid step from ``numpy.random.default_rng(seed)`` of each trajectory,
as ``simulate`` does; a step split at a breakpoint holds one draw over the whole grid step (``simulate``
draws one per substep, so the two differ only when noise and an off-grid breakpoint meet).

Two engines compute the same numbers: ``numba`` (a compiled loop over the trajectories that LLVM
vectorises; see :mod:`._batch_kernel`) and ``numpy`` (array operations over the batch, the fallback
when numba is not installed). Instead of time series, the run keeps per-trajectory metrics updated
at every grid time t_k = k·step, and optionally the state every ``record_interval``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .dynamics import frame_and_acceleration, rates_from_frame
from .integrate import check_torque_psd
from .motion import Circulation, LegSequence, MotionInput, Scenario, SteadyCourse, Velocity
from .params import CompassParameters, ParameterError, check_range

ENGINES = ("auto", "numba", "numpy")
N_STATE = 5
"""Rows of a batch state: the angles α, β, γ, δ (rows 0..3) and the latitude φ (the last row). A model
with more states (damping, issue 8) adds rows before φ: the kernel's tuples in ``_rates``/``_rk4`` and
the row loops then grow with it; the host code here only uses N_STATE and the last row for φ."""


@dataclass(frozen=True)
class Manoeuvre:
    """Ship motion as one speed ramp and one course ramp (covers steady, circulation, speed change
    and course change; PHYSICS.md §3). Course ψ clockwise from North; SI and radians.

    speed(t) = speed + speed_rate·(min(t, speed_end) − speed_start) for t ≥ speed_start, else speed;
    course(t) = course + turn_rate·(min(t, turn_end) − turn_start) for t ≥ turn_start, else course;
    the derivatives are speed_rate on [speed_start, speed_end) and turn_rate on [turn_start, turn_end),
    zero elsewhere. A circulation ψ = ψ0 − w t has turn_rate = −w and turn_end = ∞.

    Attributes:
        speed: initial speed [m/s]. course: initial course ψ0 [rad].
        speed_rate: v' during the ramp [m/s²]. speed_start, speed_end: the ramp [s].
        turn_rate: ψ' during the turn [rad/s]. turn_start, turn_end: the turn [s].
    """

    speed: float = 0.0
    course: float = 0.0
    speed_rate: float = 0.0
    speed_start: float = 0.0
    speed_end: float = 0.0
    turn_rate: float = 0.0
    turn_start: float = 0.0
    turn_end: float = 0.0

    def __post_init__(self) -> None:
        check_range("speed", self.speed, 0.0, None, unit=" m/s")
        for name in ("course", "speed_rate", "turn_rate", "speed_start", "turn_start"):
            check_range(name, getattr(self, name))
        if not self.speed_end >= self.speed_start:
            raise ParameterError(f"speed_end = {self.speed_end!r} s is before speed_start")
        if not self.turn_end >= self.turn_start:
            raise ParameterError(f"turn_end = {self.turn_end!r} s is before turn_start")
        final = self.speed + self.speed_rate * (self.speed_end - self.speed_start)
        if not final >= -1e-9:
            raise ParameterError(f"the speed ramp ends at {final:g} m/s < 0")

    @classmethod
    def steady(cls, speed: float, course: float) -> Manoeuvre:
        """Constant speed [m/s] on a constant course [rad] (:class:`.motion.SteadyCourse`)."""
        return cls(speed, course)

    @classmethod
    def circulation(
        cls, speed: float, initial_course: float, turn_rate: float, start_time: float = 0.0
    ) -> Manoeuvre:
        """ψ = ψ0 − w (t − start) at constant speed (:class:`.motion.Circulation`); w [rad/s]."""
        check_range("turn_rate", turn_rate, -1.0, 1.0, unit=" rad/s")
        return cls(speed, initial_course, turn_rate=-turn_rate, turn_start=start_time, turn_end=math.inf)

    @classmethod
    def speed_change(
        cls, course: float, initial_speed: float, final_speed: float, acceleration: float, start_time: float
    ) -> Manoeuvre:
        """Ramp from ``initial_speed`` to ``final_speed`` at |v'| = acceleration from start_time
        (:func:`.motion.speed_change`)."""
        from .motion import speed_change

        return cls.from_scenario(speed_change(course, initial_speed, final_speed, acceleration, start_time))

    @classmethod
    def course_change(
        cls, speed: float, initial_course: float, final_course: float, turn_rate: float, start_time: float
    ) -> Manoeuvre:
        """Turn the shorter way to ``final_course`` at ``turn_rate`` > 0 from start_time
        (:func:`.motion.course_change`)."""
        from .motion import course_change

        return cls.from_scenario(course_change(speed, initial_course, final_course, turn_rate, start_time))

    @classmethod
    def from_scenario(cls, scenario: Scenario) -> Manoeuvre:
        """The same motion as a :class:`SteadyCourse`, :class:`Circulation` or a :class:`LegSequence`
        with at most one speed ramp and one course ramp."""
        if isinstance(scenario, Manoeuvre):
            return scenario
        if isinstance(scenario, SteadyCourse):
            return cls.steady(scenario.speed, scenario.course)
        if isinstance(scenario, Circulation):
            return cls.circulation(
                scenario.speed, scenario.initial_course, scenario.turn_rate, scenario.start_time
            )
        if isinstance(scenario, LegSequence):
            values: dict[str, float] = {}
            for seg in scenario._segments:
                if seg.speed_rate:
                    if "speed_rate" in values:
                        raise ParameterError("a batch manoeuvre holds one speed ramp; this has more")
                    values.update(speed_rate=seg.speed_rate, speed_start=seg.t0, speed_end=seg.speed_t1)
                if seg.course_rate:
                    if "turn_rate" in values:
                        raise ParameterError("a batch manoeuvre holds one course ramp; this has more")
                    values.update(turn_rate=seg.course_rate, turn_start=seg.t0, turn_end=seg.course_t1)
            return cls(scenario.initial_speed, scenario.initial_course, **values)
        raise ParameterError(f"scenario {type(scenario).__name__} has no batch form")

    def velocity(self, t: float) -> Velocity:
        """Velocity and acceleration at time t [s] (the :class:`.motion.Scenario` protocol)."""
        speed, dv, course, dpsi = self.speed, 0.0, self.course, 0.0
        if t >= self.speed_start:
            speed += self.speed_rate * (min(t, self.speed_end) - self.speed_start)
            dv = self.speed_rate if t < self.speed_end else 0.0
        if t >= self.turn_start:
            course += self.turn_rate * (min(t, self.turn_end) - self.turn_start)
            dpsi = self.turn_rate if t < self.turn_end else 0.0
        s, c = math.sin(course), math.cos(course)
        return Velocity(
            speed * s, speed * c, dv * s + speed * c * dpsi, dv * c - speed * s * dpsi, course % (2 * math.pi)
        )

    def breakpoints(self, t_end: float) -> list[float]:
        """Times in (0, t_end) where the acceleration jumps [s]."""
        times: set[float] = set()
        if self.speed_rate:
            times.update((self.speed_start, self.speed_end))
        if self.turn_rate:
            times.update((self.turn_start, self.turn_end))
        return sorted(t for t in times if 0.0 < t < t_end)

    def speed_and_course(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Speed [m/s] and course [rad] at the times t [s] (arrays; as :meth:`velocity`)."""
        t = np.asarray(t, dtype=float)
        ramp = np.clip(t, self.speed_start, self.speed_end) - self.speed_start
        speed = self.speed + self.speed_rate * np.where(t >= self.speed_start, ramp, 0.0)
        turn = np.minimum(t, self.turn_end) - self.turn_start
        course = self.course + self.turn_rate * np.where(t >= self.turn_start, turn, 0.0)
        return speed, course

    def max_speed(self) -> float:
        """The largest speed over ground of the manoeuvre [m/s]."""
        return max(self.speed, self.speed + self.speed_rate * (self.speed_end - self.speed_start))


@dataclass(frozen=True)
class BatchResult:
    """Per-trajectory results of :func:`integrate_batch` (arrays of length N unless noted; SI, rad).

    Attributes:
        t_final: the last grid time [s]. steps: number of grid steps. step: the grid step [s].
        state: (5, N) final α, β, γ, δ, φ. x_final: (4, N) final x1..x4 of (4.1).
        max_abs_x1: max |x1| over the grid times [rad]. rms_x1: sqrt(mean x1²) over t_0..t_n [rad].
        max_abs_alpha_star: max |α*| over the grid times [rad]. time_above: Δt·#{k ≥ 1 : |x1(t_k)| >
        threshold} [s]. threshold: that threshold [rad]. failed: bool. failure: reason or None.
        record_t: recording times [s] (or empty); record_state: (n_rec, 5, N) states there (or None);
        engine: the engine that ran.
    """

    t_final: float
    steps: int
    step: float
    state: np.ndarray
    x_final: np.ndarray
    max_abs_x1: np.ndarray
    rms_x1: np.ndarray
    max_abs_alpha_star: np.ndarray
    time_above: np.ndarray
    threshold: float
    failed: np.ndarray
    failure: list[str | None]
    record_t: np.ndarray
    record_state: np.ndarray | None
    engine: str
    _constants: dict[str, np.ndarray] = field(repr=False, default_factory=dict)
    _manoeuvres: tuple[Manoeuvre, ...] = field(repr=False, default=())

    def record_x(self) -> np.ndarray:
        """x1..x4 of (4.1) at the recording times, shape (n_rec, 4, N) [rad] (α*, δ* at current V, φ)."""
        if self.record_state is None:
            raise ParameterError("record_interval was not set: nothing was recorded")
        out = np.empty((len(self.record_t), 4, self.record_state.shape[2]))
        for k, t in enumerate(self.record_t):
            out[k] = _deviations(self.record_state[k], float(t), self._constants, self._manoeuvres)
        return out


def numba_available() -> bool:
    """True if the compiled engine can be used."""
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


def _broadcast(name: str, value: Any, n: int) -> list[Any]:
    """A list of length n from one value or a sequence of length n."""
    if isinstance(value, (list, tuple, np.ndarray)) and not (
        name == "torque_psd" and len(value) == 4 and np.ndim(value) == 1
    ):
        items = list(value)
        if len(items) != n:
            raise ParameterError(f"{name} has {len(items)} entries, expected 1 or {n}")
        return items
    return [value] * n


def _batch_size(*values: Any) -> int:
    n = 1
    for v in values:
        if isinstance(v, (list, tuple, np.ndarray)):
            if isinstance(v, np.ndarray) and v.ndim == 1 and v.size == 4 and v.dtype != object:
                continue
            if isinstance(v, (list, tuple)) and len(v) == 4 and all(isinstance(x, (int, float)) for x in v):
                continue
            n = max(n, len(v))
    return n


def housing_equilibrium_array(
    speed: np.ndarray | float,
    two_b: np.ndarray | float,
    kappa: np.ndarray | float,
    epsilon: np.ndarray | float,
    radius: np.ndarray | float,
) -> np.ndarray:
    """δ* of (4.2) for arrays (Newton in a bracket on the strictly decreasing h(δ) of PHYSICS.md §6;
    the closed form sin δ* = 2BV/(κR) for ε = π/2). NaN where there is no root."""
    speed, two_b, kappa, epsilon, radius = np.broadcast_arrays(
        *(np.asarray(v, dtype=float) for v in (speed, two_b, kappa, epsilon, radius))
    )
    out = np.full(speed.shape, np.nan)
    space = np.abs(epsilon - math.pi / 2) < 1e-12
    with np.errstate(invalid="ignore"):
        sine = two_b * speed / (kappa * radius)
        out[space] = np.where(sine[space] < 1.0, np.arcsin(np.minimum(sine[space], 1.0)), np.nan)
    rest = ~space
    if rest.any():
        v, b2, k, e, r = (a[rest] for a in (speed, two_b, kappa, epsilon, radius))
        a_coef = b2 * v / r
        lo, hi = np.zeros_like(v), e.copy()
        x = 0.5 * (lo + hi)
        for _ in range(200):  # Newton kept inside the bracket (as equilibrium._decreasing_root)
            sx, cx, se, ce = np.sin(x), np.cos(x), np.sin(e - x), np.cos(e - x)
            h = a_coef * se / cx - k * sx
            lo = np.where(h > 0, x, lo)
            hi = np.where(h < 0, x, hi)
            slope = a_coef * (-ce * cx + se * sx) / (cx * cx) - k * cx
            with np.errstate(divide="ignore", invalid="ignore"):
                new = np.where(h == 0, x, x - h / slope)
            new = np.where((new > lo) & (new < hi) | (h == 0), new, 0.5 * (lo + hi))
            done = np.abs(new - x) <= 2.0 * np.finfo(float).eps * np.abs(x)
            x = new
            if done.all():
                break
        out[rest] = np.where(v == 0.0, 0.0, x)

    return out


def _velocity_arrays(t: float, c: dict[str, np.ndarray]) -> tuple[np.ndarray, ...]:
    """(v_E, v_N, v_E', v_N') of every trajectory at time t (vectorised :meth:`Manoeuvre.velocity`)."""
    on_s = t >= c["speed_start"]
    speed = np.where(
        on_s, c["speed"] + c["speed_rate"] * (np.minimum(t, c["speed_end"]) - c["speed_start"]), c["speed"]
    )
    dv = np.where(on_s & (t < c["speed_end"]), c["speed_rate"], 0.0)
    on_c = t >= c["turn_start"]
    course = np.where(
        on_c, c["course"] + c["turn_rate"] * (np.minimum(t, c["turn_end"]) - c["turn_start"]), c["course"]
    )
    dpsi = np.where(on_c & (t < c["turn_end"]), c["turn_rate"], 0.0)
    s, co = np.sin(course), np.cos(course)
    return speed * s, speed * co, dv * s + speed * co * dpsi, dv * co - speed * s * dpsi


def _deviations(
    state: np.ndarray,
    t: float,
    c: dict[str, np.ndarray],
    manoeuvres: Sequence[Manoeuvre],  # noqa: ARG001
) -> np.ndarray:
    """x1..x4 (4.1) of states (5, N) at time t: α* (3.3) and δ* (4.2) at the current V and φ."""
    ve, vn, _, _ = _velocity_arrays(t, c)
    v_abs_e = c["radius"] * c["rotation_rate"] * np.cos(state[4]) + ve
    alpha_star = np.arctan2(vn, v_abs_e)
    delta_star = housing_equilibrium_array(
        np.hypot(v_abs_e, vn), c["two_b"], c["kappa"], c["epsilon"], c["radius"]
    )
    x1 = np.remainder(state[0] - alpha_star + np.pi, 2 * np.pi) - np.pi
    return np.vstack([x1, state[1], state[2], state[3] - delta_star])


def integrate_batch(
    params: CompassParameters | Sequence[CompassParameters],
    latitude: float | Sequence[float],
    manoeuvre: Manoeuvre | Scenario | Sequence[Manoeuvre | Scenario],
    duration: float,
    step: float = 1.0,
    *,
    start: str | Sequence[str] = "zero",
    torque_psd: Sequence[float] | Sequence[Sequence[float]] = (0.0, 0.0, 0.0, 0.0),
    seed: int | Sequence[int] = 0,
    fixed_latitude: bool = False,
    threshold: float = math.radians(1.0 / 60.0),
    record_interval: float | None = None,
    initial_state: np.ndarray | None = None,
    engine: str = "auto",
) -> BatchResult:
    """Integrate N trajectories of (1.25) with RK4 on the grid t_k = k·step up to ``duration`` [s].

    Each of ``params``, ``latitude`` [rad], ``manoeuvre``, ``start`` (``zero`` | ``steady``, §6),
    ``torque_psd`` (S_M per axis (M_ζ, M_x*, M_z, M_y1) [N²·m²·s]) and ``seed`` is one value for all
    or one per trajectory. ``threshold`` [rad] is the |x1| level of ``time_above``. ``initial_state``
    (5, N) overrides ``start``. A trajectory that becomes non-finite or reaches the latitude limit is
    marked failed with its reason; the others complete. ``duration`` must be a whole number of steps.
    """
    if engine not in ENGINES:
        raise ParameterError(f"engine = {engine!r} is not one of {', '.join(ENGINES)}")
    if engine == "auto":
        engine = "numba" if numba_available() else "numpy"
    check_range("step", step, 0.0, 60.0, low_open=True, unit=" s")
    check_range("duration", duration, 0.0, None, low_open=True, unit=" s")
    n_steps = round(duration / step)
    if abs(n_steps * step - duration) > 1e-9 * max(1.0, duration):
        raise ParameterError(f"duration = {duration!r} s is not a whole number of steps of {step!r} s")
    threshold = check_range("threshold", threshold, 0.0, None, unit=" rad")
    n = _batch_size(params, latitude, manoeuvre, start, torque_psd, seed)
    params_l = _broadcast("params", params, n)
    for p in params_l:
        if p.damping is not None:  # the kernel is the undamped (1.25): refuse rather than drop the oil
            raise ParameterError(
                f"compass {p.name!r} is damped; the batch kernel integrates the undamped (1.25)"
            )
    lat_l = [float(v) for v in _broadcast("latitude", latitude, n)]
    man_l = tuple(Manoeuvre.from_scenario(m) for m in _broadcast("manoeuvre", manoeuvre, n))
    start_l = _broadcast("start", start, n)
    psd_l = [check_torque_psd(p) for p in _broadcast("torque_psd", torque_psd, n)]
    seed_l = _broadcast("seed", seed, n)
    for p, lat in zip(params_l, lat_l, strict=True):
        p.check_latitude(lat, "latitude")

    c = {
        "two_b": np.array([p.angular_momentum for p in params_l]),
        "kappa": np.array([p.spring_constant for p in params_l]),
        "lp": np.array([p.pendulous_moment for p in params_l]),
        "lm": np.array([p.pendulous_mass_offset for p in params_l]),
        "epsilon": np.array([p.epsilon for p in params_l]),
        "radius": np.array([p.earth.radius for p in params_l]),
        "rotation_rate": np.array([p.earth.rotation_rate for p in params_l]),
        "lat_limit": np.array([p.latitude_limit for p in params_l]),
    }
    for name in (
        "speed",
        "course",
        "speed_rate",
        "speed_start",
        "speed_end",
        "turn_rate",
        "turn_start",
        "turn_end",
    ):
        c[name] = np.array([getattr(m, name) for m in man_l], dtype=float)
    c["lat_on"] = np.full(n, 0.0 if fixed_latitude else 1.0)

    if initial_state is None:
        state = _initial_states(params_l, lat_l, man_l, start_l)
    else:
        state = np.array(initial_state, dtype=float).reshape(N_STATE, n).copy()
    t_grid = np.arange(n_steps + 1) * step
    t_left = np.nextafter(t_grid[1:], t_grid[:-1])
    events = _events(man_l, t_grid, duration)
    psd = np.array(psd_l).T.copy()  # (4, N)
    noisy_traj = np.flatnonzero(psd.any(axis=0))
    record_every = 0
    if record_interval is not None:
        check_range("record_interval", record_interval, step, duration, unit=" s")
        record_every = max(1, round(record_interval / step))
    n_rec = n_steps // record_every if record_every else 0
    record = np.empty((n_rec + 1, N_STATE, n)) if record_every else np.empty((0, N_STATE, n))
    if record_every:
        record[0] = state
    x0 = _deviations(state, 0.0, c, man_l)
    ve0, vn0, _, _ = _velocity_arrays(0.0, c)
    alpha_star0 = np.arctan2(vn0, c["radius"] * c["rotation_rate"] * np.cos(state[4]) + ve0)
    metrics = np.zeros((4, n))
    metrics[0] = np.abs(x0[0])
    metrics[1] = x0[0] ** 2
    metrics[2] = np.abs(alpha_star0)
    fail_step = np.full(n, -1, dtype=np.int64)

    rngs = {int(i): np.random.default_rng(seed_l[i]) for i in noisy_traj}
    block = max(1, min(n_steps, int(32e6 // (32 * max(1, len(noisy_traj)))))) if len(noisy_traj) else n_steps
    ev_pos, rec_pos = 0, 1
    for k0 in range(0, n_steps, block):
        count = min(block, n_steps - k0)
        if len(noisy_traj):
            drawn = np.empty((len(noisy_traj), count, 4))
            for row, rng in enumerate(rngs.values()):
                rng.standard_normal(out=drawn[row])  # each trajectory's own stream, contiguous
            normals = np.zeros((count, 4, n))
            normals[:, :, noisy_traj] = drawn.transpose(1, 2, 0)
        else:
            normals = np.zeros((count, 0, 0))
        step_h = np.diff(t_grid[k0 : k0 + count + 1])
        if engine == "numba":
            ev_pos, rec_pos = _advance_numba(
                state, c, psd, normals, t_grid, t_left, k0, count, step_h, events, ev_pos, threshold,
                metrics, fail_step, record_every, record, rec_pos,
            )  # fmt: skip
        else:
            ev_pos, rec_pos = _advance_numpy(
                state, c, psd, normals, t_grid, t_left, k0, count, events, ev_pos, threshold,
                metrics, fail_step, record_every, record, rec_pos,
            )  # fmt: skip

    t_final = float(t_grid[-1])
    x_final = _deviations(state, t_final, c, man_l)
    failure: list[str | None] = [None] * n
    for i in np.flatnonzero(fail_step >= 0):
        t_fail = float(t_grid[fail_step[i] + 1])
        if np.isfinite(state[4, i]) and abs(state[4, i]) >= c["lat_limit"][i]:
            failure[i] = (
                f"latitude reached the limit ±{math.degrees(c['lat_limit'][i]):g}° at t = {t_fail:g} s"
            )
        else:
            failure[i] = f"the compass state became non-finite at t = {t_fail:g} s"
    for i in np.flatnonzero(~np.isfinite(x_final[3]) & (fail_step < 0)):
        failure[i] = "the housing equation (4.2) has no root at the final speed"
    failed = np.array([f is not None for f in failure])
    return BatchResult(
        t_final=t_final,
        steps=n_steps,
        step=float(step),
        state=state,
        x_final=x_final,
        max_abs_x1=metrics[0].copy(),
        rms_x1=np.sqrt(metrics[1] / (n_steps + 1)),
        max_abs_alpha_star=metrics[2].copy(),
        time_above=metrics[3] * step,
        threshold=threshold,
        failed=failed,
        failure=failure,
        record_t=np.arange(len(record)) * record_every * step if record_every else np.empty(0),
        record_state=record if record_every else None,
        engine=engine,
        _constants=c,
        _manoeuvres=man_l,
    )


def _initial_states(
    params_l: Sequence[CompassParameters],
    lat_l: Sequence[float],
    man_l: Sequence[Manoeuvre],
    start_l: Sequence[str],
) -> np.ndarray:
    """Starts of §6 per trajectory, computed once per distinct (compass, latitude, velocity, mode)."""
    from .equilibrium import steady_start, zero_start

    cache: dict[tuple, tuple[float, ...]] = {}
    state = np.empty((N_STATE, len(params_l)))
    for i, (p, lat, m, mode) in enumerate(zip(params_l, lat_l, man_l, start_l, strict=True)):
        if mode not in ("zero", "steady"):
            raise ParameterError(f"start = {mode!r} is not one of zero, steady")
        v = m.velocity(0.0)
        key = (p, lat, v.v_east, v.v_north, v.a_east, v.a_north, mode)
        if key not in cache:
            motion = MotionInput(lat, v.v_east, v.v_north, v.a_east, v.a_north)
            cache[key] = zero_start(motion, p) if mode == "zero" else steady_start(motion, p)
        state[:4, i] = cache[key]
        state[4, i] = lat
    return state


@dataclass(frozen=True)
class _Events:
    """Substeps of trajectories whose grid step holds a breakpoint, sorted by (step, trajectory)."""

    step: np.ndarray
    traj: np.ndarray
    t0: np.ndarray
    t1: np.ndarray
    t1_left: np.ndarray


def _events(man_l: Sequence[Manoeuvre], t_grid: np.ndarray, duration: float) -> _Events:
    rows: list[tuple[int, int, float, float]] = []
    for i, m in enumerate(man_l):
        by_step: dict[int, list[float]] = {}
        for b in m.breakpoints(duration):
            k = int(np.searchsorted(t_grid, b, side="right")) - 1
            if k < 0 or k >= len(t_grid) - 1 or t_grid[k] == b:
                continue
            by_step.setdefault(k, []).append(b)
        for k, inner in sorted(by_step.items()):
            edges = [float(t_grid[k]), *sorted(set(inner)), float(t_grid[k + 1])]
            rows.extend((k, i, a, b) for a, b in zip(edges[:-1], edges[1:], strict=True))
    rows.sort(key=lambda r: (r[0], r[1]))
    step = np.array([r[0] for r in rows], dtype=np.int64)
    traj = np.array([r[1] for r in rows], dtype=np.int64)
    t0 = np.array([r[2] for r in rows], dtype=float)
    t1 = np.array([r[3] for r in rows], dtype=float)
    return _Events(step, traj, t0, t1, np.nextafter(t1, t0))


_PAR_KEYS = ("two_b", "kappa", "lp", "lm", None, None, "radius", "rotation_rate", "lat_on", "lat_limit", None)
_MOT_KEYS = (
    "speed",
    "course",
    "speed_rate",
    "speed_start",
    "speed_end",
    "turn_rate",
    "turn_start",
    "turn_end",
)


def _packed(c: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """The (N_PAR, N) and (N_MOT, N) arrays of the compiled kernel."""
    cached = c.get("_par")
    if cached is not None:
        return cached, c["_mot"]
    n = len(c["two_b"])
    par = np.empty((len(_PAR_KEYS), n))
    for j, key in enumerate(_PAR_KEYS):
        if key is not None:
            par[j] = c[key]
    par[4] = np.cos(c["epsilon"])
    par[5] = np.sin(c["epsilon"])
    par[10] = 1.0 / c["radius"]
    mot = np.ascontiguousarray(np.array([c[k] for k in _MOT_KEYS]))
    c["_par"], c["_mot"] = par, mot
    return par, mot


def _advance_numba(
    state: np.ndarray,
    c: dict[str, np.ndarray],
    psd: np.ndarray,
    normals: np.ndarray,
    t_grid: np.ndarray,
    t_left: np.ndarray,
    k0: int,
    count: int,
    step_h: np.ndarray,
    ev: _Events,
    ev_pos: int,
    threshold: float,
    metrics: np.ndarray,
    fail_step: np.ndarray,
    record_every: int,
    record: np.ndarray,
    rec_pos: int,
) -> tuple[int, int]:
    from . import _batch_kernel as kernel

    par, mot = _packed(c)
    n = state.shape[1]
    if normals.shape[1]:
        sigma = np.sqrt(psd / step_h[0])  # grid steps differ from step by rounding only
    else:
        sigma = np.zeros((4, n))
        normals = np.zeros((count, 4, 1))
    new = np.empty_like(state)
    return kernel.advance(
        state, new, par, mot, sigma, normals, t_grid, t_left, k0, count, ev.step, ev.traj, ev.t0, ev.t1,
        ev.t1_left, ev_pos, threshold, metrics, fail_step, record_every, record, rec_pos,
    )  # fmt: skip


def _rates_numpy(
    y: np.ndarray, t: float, c: dict[str, np.ndarray], moments: tuple, idx: Any = slice(None)
) -> np.ndarray:
    """(α', β', γ', δ', φ') of trajectories ``idx`` at time t (arrays; the same formulas as the kernel)."""
    sub = {k: v[idx] for k, v in c.items() if not k.startswith("_")}
    ve, vn, ae, an = _velocity_arrays(t, sub)
    frame = frame_and_acceleration(
        y[4], ve, vn, ae, an, 0.0, 0.0, sub["radius"], sub["rotation_rate"], np.sin, np.cos
    )
    constants = _ArrayConstants(sub)
    rates = rates_from_frame(y[0], y[1], y[2], y[3], frame, constants, moments, np.sin, np.cos)  # type: ignore[arg-type]
    return np.vstack([*rates, sub["lat_on"] * vn / sub["radius"]])


class _ArrayConstants:
    """The attributes of :class:`.dynamics.ModelConstants` as arrays over the batch."""

    def __init__(self, c: dict[str, np.ndarray]) -> None:
        self.angular_momentum = c["two_b"]
        self.spring_constant = c["kappa"]
        self.pendulous_moment = c["lp"]
        self.pendulous_mass_offset = c["lm"]
        self.cos_epsilon = np.cos(c["epsilon"])
        self.sin_epsilon = np.sin(c["epsilon"])


def _rk4_numpy(
    y: np.ndarray, t: float, h: float, t_left: float, c: dict, moments: tuple, idx: Any = slice(None)
) -> np.ndarray:
    k1 = _rates_numpy(y, t, c, moments, idx)
    k2 = _rates_numpy(y + 0.5 * h * k1, t + 0.5 * h, c, moments, idx)
    k3 = _rates_numpy(y + 0.5 * h * k2, t + 0.5 * h, c, moments, idx)
    k4 = _rates_numpy(y + h * k3, t_left, c, moments, idx)
    return y + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


def _advance_numpy(
    state: np.ndarray,
    c: dict[str, np.ndarray],
    psd: np.ndarray,
    normals: np.ndarray,
    t_grid: np.ndarray,
    t_left: np.ndarray,
    k0: int,
    count: int,
    ev: _Events,
    ev_pos: int,
    threshold: float,
    metrics: np.ndarray,
    fail_step: np.ndarray,
    record_every: int,
    record: np.ndarray,
    rec_pos: int,
) -> tuple[int, int]:
    n = state.shape[1]
    zero = np.zeros(n)
    for s in range(count):
        k = k0 + s
        t, t1 = float(t_grid[k]), float(t_grid[k + 1])
        h = t1 - t
        if normals.shape[1]:
            sig = np.sqrt(psd / h)
            moments = tuple(sig[j] * normals[s, j] for j in range(4))
        else:
            moments = (zero, zero, zero, zero)
        new = _rk4_numpy(state, t, h, float(t_left[k]), c, moments)
        while ev_pos < len(ev.step) and ev.step[ev_pos] == k:
            i = int(ev.traj[ev_pos])
            y = state[:, i : i + 1]
            m_i = tuple(np.array([m[i]]) for m in moments)
            while ev_pos < len(ev.step) and ev.step[ev_pos] == k and ev.traj[ev_pos] == i:
                t0 = float(ev.t0[ev_pos])
                y = _rk4_numpy(
                    y, t0, float(ev.t1[ev_pos]) - t0, float(ev.t1_left[ev_pos]), c, m_i, slice(i, i + 1)
                )
                ev_pos += 1
            new[:, i] = y[:, 0]
        state[:] = new
        ve, vn, _, _ = _velocity_arrays(t1, c)
        alpha_star = np.arctan2(vn, c["radius"] * c["rotation_rate"] * np.cos(state[4]) + ve)
        x1 = np.remainder(state[0] - alpha_star + np.pi, 2 * np.pi) - np.pi
        ax1 = np.abs(x1)
        np.fmax(metrics[0], ax1, out=metrics[0])
        metrics[1] += x1 * x1
        np.fmax(metrics[2], np.abs(alpha_star), out=metrics[2])
        metrics[3] += ax1 > threshold
        with np.errstate(invalid="ignore"):
            bad = ~(np.isfinite(state[0]) & np.isfinite(state[3]) & (np.abs(state[4]) < c["lat_limit"]))
        fail_step[bad & (fail_step < 0)] = k
        if record_every and (k + 1) % record_every == 0:
            record[rec_pos] = state
            rec_pos += 1
    return ev_pos, rec_pos


def simulate_compiled(
    params: CompassParameters,
    scenario: Scenario,
    latitude: float,
    duration: float,
    output_interval: float,
    **options: Any,
) -> Any:
    """:func:`.integrate.simulate` through the compiled kernel, or None when it does not apply.

    It applies to the nonlinear model with ``method='rk4'``, no random torque, a scenario with a
    :class:`Manoeuvre` form, numba installed and no option it does not know (so a future option of
    ``simulate`` falls back to it). The result equals ``simulate``'s to rounding (RK4 on the same
    grid: output times and breakpoints, substeps ≤ ``max_step``).
    """
    from .equilibrium import steady_start, zero_start
    from .integrate import SimulationResult

    known = {"start", "model", "fixed_latitude", "torque_psd", "seed", "method", "max_step"}
    if set(options) - known or not numba_available() or params.damping is not None:
        return None  # the compiled kernel is the undamped (1.25)
    if options.get("model", "nonlinear") != "nonlinear" or options.get("method", "rk4") != "rk4":
        return None
    if any(float(v) != 0.0 for v in options.get("torque_psd", (0.0, 0.0, 0.0, 0.0))):
        return None
    try:
        manoeuvre = Manoeuvre.from_scenario(scenario)
    except ParameterError:
        return None
    check_range("duration", duration, 0.0, None, low_open=True, unit=" s")
    check_range("output_interval", output_interval, 0.0, duration, low_open=True, unit=" s")
    max_step = check_range("max_step", options.get("max_step", 1.0), 0.0, 60.0, low_open=True, unit=" s")
    start = options.get("start", "zero")
    if start not in ("zero", "steady"):
        raise ParameterError(f"start = {start!r} is not one of zero, steady")
    params.check_latitude(latitude, "latitude")
    from . import _batch_kernel as kernel

    n_out = int(math.floor(duration / output_interval + 1e-9)) + 1
    per_output = max(1, math.ceil(output_interval / max_step - 1e-9))
    t_out = np.arange(n_out) * output_interval
    # The grid of simulate(): each output interval split into equal substeps ≤ max_step.
    t_grid = (
        t_out[:-1, None] + (t_out[1:] - t_out[:-1])[:, None] * (np.arange(per_output) / per_output)
    ).ravel()
    t_grid = np.append(t_grid, t_out[-1])
    t_left = np.nextafter(t_grid[1:], t_grid[:-1])
    v = manoeuvre.velocity(0.0)
    motion = MotionInput(latitude, v.v_east, v.v_north, v.a_east, v.a_north)
    y = np.array(
        [*(zero_start(motion, params) if start == "zero" else steady_start(motion, params)), latitude]
    )
    c = {
        "two_b": np.array([params.angular_momentum]),
        "kappa": np.array([params.spring_constant]),
        "lp": np.array([params.pendulous_moment]),
        "lm": np.array([params.pendulous_mass_offset]),
        "epsilon": np.array([params.epsilon]),
        "radius": np.array([params.earth.radius]),
        "rotation_rate": np.array([params.earth.rotation_rate]),
        "lat_limit": np.array([params.latitude_limit]),
        "lat_on": np.array([0.0 if options.get("fixed_latitude", False) else 1.0]),
    }
    for name in _MOT_KEYS:
        c[name] = np.array([getattr(manoeuvre, name)], dtype=float)
    par, mot = _packed(c)
    ev = _events([manoeuvre], t_grid, float(t_grid[-1]))
    states = np.empty((n_out, 5))
    kernel.run_serial(y, par, mot, t_grid, t_left, ev.step, ev.t0, ev.t1, ev.t1_left, per_output, states)
    if not np.all(np.isfinite(states)):
        raise FloatingPointError("the compass state became non-finite")
    # The columns of integrate._result, vectorised: α* (3.3) and δ* (4.2) at the current V and φ.
    speed, course = manoeuvre.speed_and_course(t_out)
    v_east, v_north = speed * np.sin(course), speed * np.cos(course)
    v_abs_e = params.earth.radius * params.earth.rotation_rate * np.cos(states[:, 4]) + v_east
    alpha_star = np.arctan2(v_north, v_abs_e)
    delta_star = housing_equilibrium_array(
        np.hypot(v_abs_e, v_north),
        params.angular_momentum,
        params.spring_constant,
        params.epsilon,
        params.earth.radius,
    )
    alpha, beta, gamma, delta = (states[:, j].copy() for j in range(4))
    x = np.vstack(
        [np.remainder(alpha - alpha_star + np.pi, 2 * np.pi) - np.pi, beta, gamma, delta - delta_star]
    )
    return SimulationResult(
        t=t_out,
        latitude=states[:, 4].copy(),
        v_east=v_east,
        v_north=v_north,
        course=np.mod(course, 2 * np.pi),
        alpha=alpha,
        beta=beta,
        gamma=gamma,
        delta=delta,
        alpha_star=alpha_star,
        delta_star=delta_star,
        x=x,
    )
