"""Batch integrator: N independent trajectories of (1.25) in one call, each with its own compass (damped
or not, DAMPING.md), latitude, manoeuvre (any number of legs), valve, start, random-torque intensity
and seed (PHYSICS.md §3–§6, §8.5).

The integration is the fixed-step RK4 of :func:`.integrate.simulate` (``method='rk4'``, latitude
integrated with φ' = v_N/R, stage times t, t + h/2, t + h/2 and the left limit of t + h, steps split at
the manoeuvre's and the valve's breakpoints), so a trajectory of the batch equals the scalar run with
``output_interval = max_step = step`` to rounding (the tests hold it to 1e-12 rad). Random torque
draws ``standard_normal(4)`` per grid step from ``numpy.random.default_rng(seed)`` of each trajectory,
as ``simulate`` does; a step split at a breakpoint holds one draw over the whole grid step (``simulate``
draws one per substep, so the two differ only when noise and an off-grid breakpoint meet).

The motion of each trajectory is cut into pieces at its breakpoints; on a piece speed and course are
linear in t (:func:`_formula`, the arithmetic of the scenario's own ``velocity``). Two engines compute
the same numbers: ``numba`` (compiled loops over the trajectories that LLVM vectorises, see
:mod:`._batch_kernel`; they run on numba's threads, ``numba.set_num_threads``: one for the benchmark)
and ``numpy`` (array operations over the batch, the fallback when numba is not installed). Instead of
time series, the run keeps per-trajectory metrics updated at every grid time t_k = k·step, optionally
the state every ``record_interval`` and the ISO settling time.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .damping import Valve
from .dynamics import frame_and_acceleration, rates_from_frame
from .integrate import check_torque_psd
from .motion import Circulation, LegSequence, MotionInput, Scenario, SteadyCourse, Velocity
from .params import CompassParameters, ParameterError, check_range

MAX_ROT = 0.125
"""Largest stage increment of an angle [rad] that the compiled kernel's ``_rot`` turns exactly; beyond it
the step is redone by ``_rk4_exact`` (:mod:`._batch_kernel`)."""

ENGINES = ("auto", "numba", "numpy")
N_STATE = 5
"""Rows of an undamped batch state: the angles α, β, γ, δ (rows 0..3) and the latitude φ (the last row).
A damped batch has 7: b_ns, b_ew (DAMPING.md (D.2)) before φ."""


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
        state: (5, N) final α, β, γ, δ, φ, or (7, N) α, β, γ, δ, b_ns, b_ew, φ in a damped batch.
        x_final: (4, N) final x1..x4 of (4.1).
        max_abs_x1: max |x1| over the grid times [rad]. rms_x1: sqrt(mean x1²) over t_0..t_n [rad].
        max_abs_alpha_star: max |α*| over the grid times [rad]. time_above: Δt·#{k ≥ 1 : |x1(t_k)| >
        threshold} [s]. threshold: that threshold [rad]. failed: bool. failure: reason or None.
        record_t: recording times [s] (or empty); record_state: (n_rec, rows, N) states there (or None);
        engine: the engine that ran. settle_time: ISO 22090-1 settling time of x1 [s] (NaN: not
        settled in the run), or None unless asked for.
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
    settle_time: np.ndarray | None = None
    _constants: dict[str, Any] = field(repr=False, default_factory=dict)

    def record_x(self) -> np.ndarray:
        """x1..x4 of (4.1) at the recording times, shape (n_rec, 4, N) [rad] (α*, δ* at current V, φ)."""
        if self.record_state is None:
            raise ParameterError("record_interval was not set: nothing was recorded")
        out = np.empty((len(self.record_t), 4, self.record_state.shape[2]))
        for k, t in enumerate(self.record_t):
            out[k] = _deviations(self.record_state[k], float(t), self._constants)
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


@dataclass(frozen=True)
class _Pieces:
    """The motion of every trajectory as pieces on which speed and course are linear in t (PHYSICS.md §3).

    ``table`` (N_MOT, P): the pieces' columns (``_batch_kernel.MOT_*``). Trajectories with the same
    scenario and valve share a group: ``group`` (N,) its index; ``start`` (G, M) the start times of a
    group's pieces (+inf past its last), ``index`` (G, M) their columns in ``table``, ``breaks[g]`` the
    times in (0, duration) where the group changes piece (sorted).
    """

    table: np.ndarray
    group: np.ndarray
    start: np.ndarray
    index: np.ndarray
    breaks: list[list[float]]

    def at(self, t: float) -> np.ndarray:
        """The column in ``table`` of each trajectory's piece at time t [s] (the one starting last ≤ t)."""
        count = np.count_nonzero(self.start <= t, axis=1)
        per_group = self.index[np.arange(len(count)), np.maximum(count - 1, 0)]
        return per_group[self.group]


def _formula(scenario: Scenario, a: float) -> tuple[float, float, float, float, float, float]:
    """(s, s', t_s, c, c', t_c) of the piece of ``scenario`` that starts at time a [s] and runs to its next
    breakpoint: speed s + s'·(t − t_s) and course c + c'·(t − t_c), the arithmetic of the scenario's own
    ``velocity`` (so the batch sees the same numbers as :func:`.integrate.simulate`)."""
    if isinstance(scenario, Manoeuvre):
        m = scenario
        speed: tuple[float, float, float] = (m.speed, 0.0, 0.0)
        if a >= m.speed_start:
            speed = (
                (m.speed, m.speed_rate, m.speed_start)
                if a < m.speed_end
                else (m.speed + m.speed_rate * (m.speed_end - m.speed_start), 0.0, 0.0)
            )
        course: tuple[float, float, float] = (m.course, 0.0, 0.0)
        if a >= m.turn_start:
            course = (
                (m.course, m.turn_rate, m.turn_start)
                if a < m.turn_end
                else (m.course + m.turn_rate * (m.turn_end - m.turn_start), 0.0, 0.0)
            )
        return (*speed, *course)
    if isinstance(scenario, SteadyCourse):
        return scenario.speed, 0.0, 0.0, scenario.course, 0.0, 0.0
    if isinstance(scenario, Circulation):
        if a < scenario.start_time:
            return scenario.speed, 0.0, 0.0, scenario.initial_course, 0.0, 0.0
        return scenario.speed, 0.0, 0.0, scenario.initial_course, -scenario.turn_rate, scenario.start_time
    if isinstance(scenario, LegSequence):
        segment = None
        for candidate in scenario._segments:
            if a >= candidate.t0:
                segment = candidate
        if segment is None:
            return scenario.initial_speed, 0.0, 0.0, scenario.initial_course, 0.0, 0.0
        s = segment
        speed = (
            (s.speed0, s.speed_rate, s.t0)
            if a < s.speed_t1
            else (s.speed0 + s.speed_rate * (s.speed_t1 - s.t0), 0.0, 0.0)
        )
        course = (
            (s.course0, s.course_rate, s.t0)
            if a < s.course_t1
            else (s.course0 + s.course_rate * (s.course_t1 - s.t0), 0.0, 0.0)
        )
        return (*speed, *course)
    raise ParameterError(f"scenario {type(scenario).__name__} has no batch form")


def _pieces(scenarios: Sequence[Scenario], valves: Sequence[Any], duration: float, step: float) -> _Pieces:
    """The pieces of every trajectory's motion and valve (:func:`.damping.valve_schedule` of its valve,
    None for an undamped compass) over [0, duration], computed once per distinct (scenario, valve)."""
    from .damping import valve_open_at, valve_schedule

    columns: list[tuple[float, ...]] = []
    by_id: dict[tuple[int, int], int] = {}
    by_value: dict[Any, int] = {}
    groups: list[tuple[list[float], list[int], list[float]]] = []
    group = np.empty(len(scenarios), dtype=np.int64)
    for i, (scenario, valve) in enumerate(zip(scenarios, valves, strict=True)):
        g = by_id.get((id(scenario), id(valve)))
        if g is None:
            key = (scenario, valve)
            g = by_value.get(key)
            if g is None:
                edges = set(scenario.breakpoints(duration))
                schedule: list[tuple[float, float]] = []
                if valve is not None:
                    schedule = valve_schedule(valve, scenario, duration, resolution=min(1.0, step))
                    edges.update(e for iv in schedule for e in iv if 0.0 < e < duration)
                breaks = sorted(t for t in edges if 0.0 < t < duration)
                starts = [0.0, *breaks]
                cols_of: list[int] = []
                for a in starts:
                    cols_of.append(len(columns))
                    s0, sr, ts, c0, cr, tc = _formula(scenario, a)
                    open_ = 1.0 if valve is None or valve_open_at(schedule, a) else 0.0
                    columns.append((s0, sr, ts, c0, cr, tc, open_))
                g = by_value[key] = len(groups)
                groups.append((starts, cols_of, breaks))
            by_id[(id(scenario), id(valve))] = g
        group[i] = g
    cols = np.array(columns, dtype=float).T  # rows s, s', t_s, c, c', t_c, valve
    table = np.empty((11, cols.shape[1]))  # _batch_kernel.N_MOT rows
    table[:6] = cols[:6]
    half, full = cols[4] * (0.5 * step), cols[4] * step
    table[6], table[7], table[8], table[9] = np.sin(half), np.cos(half), np.sin(full), np.cos(full)
    table[10] = cols[6]
    m = max(len(g[0]) for g in groups)
    start = np.full((len(groups), m), np.inf)
    index = np.zeros((len(groups), m), dtype=np.int64)
    for g, (starts, idx, _) in enumerate(groups):
        start[g, : len(starts)] = starts
        index[g, : len(idx)] = idx
        index[g, len(idx) :] = idx[-1]
    return _Pieces(table, group, start, index, [g[2] for g in groups])


def _velocity_arrays(t: float, c: dict[str, Any]) -> tuple[np.ndarray, ...]:
    """(v_E, v_N, v_E', v_N') of every trajectory at time t (its piece there; the arithmetic of
    :func:`.motion._course_velocity`)."""
    pieces: _Pieces = c["_pieces"]
    q = pieces.at(t)
    s0, sr, ts, c0, cr, tc = (pieces.table[r, q] for r in range(6))
    v = s0 + sr * (t - ts)
    course = c0 + cr * (t - tc)
    s, co = np.sin(course), np.cos(course)
    return v * s, v * co, sr * s + v * co * cr, sr * co - v * s * cr


def _deviations(state: np.ndarray, t: float, c: dict[str, Any]) -> np.ndarray:
    """x1..x4 (4.1) of states (rows α, β, γ, δ, …, φ last; N columns) at time t: α* (3.3) and δ* (4.2)
    at the current V and φ."""
    ve, vn, _, _ = _velocity_arrays(t, c)
    v_abs_e = c["radius"] * c["rotation_rate"] * np.cos(state[-1]) + ve
    alpha_star = np.arctan2(vn, v_abs_e)
    delta_star = housing_equilibrium_array(
        np.hypot(v_abs_e, vn), c["two_b"], c["kappa"], c["epsilon"], c["radius"]
    )
    x1 = np.remainder(state[0] - alpha_star + np.pi, 2 * np.pi) - np.pi
    return np.vstack([x1, state[1], state[2], state[3] - delta_star])


def _constants(params_l: Sequence[CompassParameters], fixed_latitude: bool) -> dict[str, Any]:
    """Per-trajectory constants as arrays (SI); the damping ones are zero for an undamped compass."""
    damp = [p.damping for p in params_l]
    lp = np.array([p.pendulous_moment for p in params_l])
    c: dict[str, Any] = {
        "two_b": np.array([p.angular_momentum for p in params_l]),
        "kappa": np.array([p.spring_constant for p in params_l]),
        "lp": lp,
        "lm": np.array([p.pendulous_mass_offset for p in params_l]),
        "epsilon": np.array([p.epsilon for p in params_l]),
        "radius": np.array([p.earth.radius for p in params_l]),
        "rotation_rate": np.array([p.earth.rotation_rate for p in params_l]),
        "lat_limit": np.array([p.latitude_limit for p in params_l]),
        "lat_on": np.full(len(params_l), 0.0 if fixed_latitude else 1.0),
        # (D.2)–(D.4): P_ns = k_ns lP, P_ew = k_ew lP, k_t lP, 1/τ, g, apparent driver
        "p_ns": np.array([d.k_ns if d else 0.0 for d in damp]) * lp,
        "p_ew": np.array([d.k_ew if d else 0.0 for d in damp]) * lp,
        "p_tilt": np.array([d.k_t if d else 0.0 for d in damp]) * lp,
        "inv_tau": np.array([1.0 / d.tau if d else 0.0 for d in damp]),
        "gravity": np.array([p.earth.gravity for p in params_l]),
        "apparent": np.array([1.0 if d is not None and d.driver == "apparent" else 0.0 for d in damp]),
    }
    return c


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
    valve: Valve | Sequence[Valve] | None = None,
    settle: bool = False,
    engine: str = "auto",
    block: int = 2048,
) -> BatchResult:
    """Integrate N trajectories of (1.25) with RK4 on the grid t_k = k·step up to ``duration`` [s].

    Each of ``params``, ``latitude`` [rad], ``manoeuvre`` (a :class:`Manoeuvre`, or a
    :class:`.motion.SteadyCourse`, :class:`.motion.Circulation` or :class:`.motion.LegSequence` with any
    number of legs), ``start`` (``zero`` | ``steady``, §6), ``torque_psd`` (S_M per axis (M_ζ, M_x*,
    M_z, M_y1) [N²·m²·s]), ``seed`` and ``valve`` (a :class:`.damping.Valve`, default open) is one
    value for all or one per trajectory. A damped compass (``params.damping``) integrates the six states
    of DAMPING.md with the oil and valve of :func:`.integrate.simulate`; if any trajectory is damped the
    state has 7 rows (α, β, γ, δ, b_ns, b_ew, φ), the undamped ones with zero oil, else 5 (α, β, γ, δ, φ).
    ``threshold`` [rad] is the |x1| level of ``time_above``. ``initial_state`` (rows as the state, N)
    overrides ``start``. ``settle`` adds the ISO 22090-1 settling time of x1 (readings every 30 min,
    :mod:`.settle`; 1800 s must be a whole number of steps). A trajectory that becomes non-finite or
    reaches the latitude limit is marked failed with its reason; the others complete. ``duration`` must
    be a whole number of steps. ``block``: trajectories per cache block of the compiled engine.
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
    block = int(check_range("block", block, 1, 1 << 20))
    n = _batch_size(params, latitude, manoeuvre, start, torque_psd, seed, valve)
    if initial_state is not None and np.ndim(initial_state) == 2:
        n = max(n, np.shape(initial_state)[1])
    params_l = _broadcast("params", params, n)
    lat_l = [float(v) for v in _broadcast("latitude", latitude, n)]
    man_l = tuple(_broadcast("manoeuvre", manoeuvre, n))
    for m in man_l:
        _formula(m, 0.0)  # raises for a scenario without a batch form
    start_l = _broadcast("start", start, n)
    checked: dict[int, tuple[float, float, float, float]] = {}
    psd_l = [
        checked[id(p)] if id(p) in checked else checked.setdefault(id(p), check_torque_psd(p))
        for p in _broadcast("torque_psd", torque_psd, n)
    ]
    seed_l = _broadcast("seed", seed, n)
    valve_l = [
        (v if v is not None else Valve()) if p.damping is not None else None
        for p, v in zip(params_l, _broadcast("valve", valve, n), strict=True)
    ]
    for p, lat in zip(params_l, lat_l, strict=True):
        p.check_latitude(lat, "latitude")
    damped = any(p.damping is not None for p in params_l)
    ns = 7 if damped else N_STATE
    read_every = 0
    if settle:
        from .settle import ISO_READING_INTERVAL

        read_every = round(ISO_READING_INTERVAL / step)
        if abs(read_every * step - ISO_READING_INTERVAL) > 1e-9 * ISO_READING_INTERVAL:
            raise ParameterError(f"settle needs 1800 s to be a whole number of steps; step = {step!r} s")

    c = _constants(params_l, fixed_latitude)
    c["_pieces"] = _pieces(man_l, valve_l, duration, step)
    if initial_state is None:
        state = _initial_states(params_l, lat_l, man_l, start_l, ns)
    else:
        state = np.array(initial_state, dtype=float).reshape(ns, n).copy()
    t_grid = np.arange(n_steps + 1) * step
    t_left = np.nextafter(t_grid[1:], t_grid[:-1])
    psd = np.array(psd_l).T.copy()  # (4, N)
    noisy_traj = np.flatnonzero(psd.any(axis=0))
    record_every = 0
    if record_interval is not None:
        check_range("record_interval", record_interval, step, duration, unit=" s")
        record_every = max(1, round(record_interval / step))
    n_rec = n_steps // record_every if record_every else 0
    record = np.empty((n_rec + 1, ns, n)) if record_every else np.empty((0, ns, n))
    if record_every:
        record[0] = state
    readings = np.empty((n_steps // read_every + 1 if read_every else 0, n))
    x0 = _deviations(state, 0.0, c)
    if read_every:
        readings[0] = x0[0]
    ve0, vn0, _, _ = _velocity_arrays(0.0, c)
    alpha_star0 = np.arctan2(vn0, c["radius"] * c["rotation_rate"] * np.cos(state[-1]) + ve0)
    metrics = np.zeros((4, n))
    metrics[0] = np.abs(x0[0])
    metrics[1] = x0[0] ** 2
    metrics[2] = np.abs(alpha_star0)
    fail_step = np.full(n, -1, dtype=np.int64)

    rngs = {int(i): np.random.default_rng(seed_l[i]) for i in noisy_traj}
    chunk = max(1, min(n_steps, int(32e6 // (32 * max(1, len(noisy_traj)))))) if len(noisy_traj) else n_steps
    run = _Run(state, c, psd, t_grid, t_left, threshold, metrics, fail_step, record_every, record,
               read_every, readings, block)  # fmt: skip
    for k0 in range(0, n_steps, chunk):
        count = min(chunk, n_steps - k0)
        if len(noisy_traj):
            drawn = np.empty((len(noisy_traj), count, 4))
            for row, rng in enumerate(rngs.values()):
                rng.standard_normal(out=drawn[row])  # each trajectory's own stream, contiguous
            normals = np.zeros((count, 4, n))
            normals[:, :, noisy_traj] = drawn.transpose(1, 2, 0)
        else:
            normals = np.zeros((count, 0, 0))
        if engine == "numba":
            run.advance_numba(normals, k0, count)
        else:
            run.advance_numpy(normals, k0, count)

    t_final = float(t_grid[-1])
    x_final = _deviations(state, t_final, c)
    failure: list[str | None] = [None] * n
    for i in np.flatnonzero(fail_step >= 0):
        t_fail = float(t_grid[fail_step[i] + 1])
        if np.isfinite(state[-1, i]) and abs(state[-1, i]) >= c["lat_limit"][i]:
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
        settle_time=_iso_settle_times(readings) if read_every else None,
        _constants=c,
    )


def _iso_settle_times(readings: np.ndarray) -> np.ndarray:
    """ISO 22090-1 §3.10 settling time [s] per trajectory from x1 readings every 30 min (rows from
    switch-on): the time of the third reading of the first three within a band of 0.7° (as
    :func:`.settle.iso_settling`); NaN where no such triple exists."""
    from .settle import ISO_BAND, ISO_READING_INTERVAL

    out = np.full(readings.shape[1], np.nan)
    if readings.shape[0] < 3:
        return out
    r = np.unwrap(readings, axis=0)
    triples = np.stack([r[:-2], r[1:-1], r[2:]])
    inside = triples.max(axis=0) - triples.min(axis=0) <= ISO_BAND
    first = np.argmax(inside, axis=0)
    hit = inside.any(axis=0)
    out[hit] = (first[hit] + 2) * ISO_READING_INTERVAL
    return out


def _initial_states(
    params_l: Sequence[CompassParameters],
    lat_l: Sequence[float],
    man_l: Sequence[Scenario],
    start_l: Sequence[str],
    ns: int = N_STATE,
) -> np.ndarray:
    """Starts of §6 per trajectory (as :func:`.integrate.simulate`: with damping the zero start has the
    oil at rest for the unaccelerated motion, the steady start is the damped settled state (D.6)),
    computed once per distinct (compass, latitude, velocity, mode)."""
    from .damping import damped_steady_state, oil_at_rest
    from .equilibrium import steady_start, zero_start

    cache: dict[tuple, tuple[float, ...]] = {}
    state = np.zeros((ns, len(params_l)))
    for i, (p, lat, m, mode) in enumerate(zip(params_l, lat_l, man_l, start_l, strict=True)):
        if mode not in ("zero", "steady"):
            raise ParameterError(f"start = {mode!r} is not one of zero, steady")
        v = m.velocity(0.0)
        key = (p, lat, v.v_east, v.v_north, v.a_east, v.a_north, mode)
        if key not in cache:
            motion = MotionInput(lat, v.v_east, v.v_north, v.a_east, v.a_north)
            if p.damping is None:
                cache[key] = zero_start(motion, p) if mode == "zero" else steady_start(motion, p)
            elif mode == "zero":
                cache[key] = oil_at_rest(zero_start(motion, p), MotionInput(lat, v.v_east, v.v_north), p)
            else:
                cache[key] = damped_steady_state(motion, p)
        values = cache[key]
        state[:4, i] = values[:4]
        if ns == 7 and len(values) == 6:
            state[4:6, i] = values[4:6]
        state[-1, i] = lat
    return state


@dataclass(frozen=True)
class _Events:
    """Substeps of trajectories whose grid step holds a breakpoint, and the piece switches at grid steps,
    each sorted by (block, step, trajectory); ``*_ptr[:, b]`` the next and end entries of block b."""

    step: np.ndarray
    traj: np.ndarray
    t0: np.ndarray
    t1: np.ndarray
    t1_left: np.ndarray
    piece: np.ndarray
    ptr: np.ndarray
    sw_step: np.ndarray
    sw_traj: np.ndarray
    sw_piece: np.ndarray
    sw_ptr: np.ndarray


def _block_pointers(traj: np.ndarray, n: int, block: int) -> np.ndarray:
    n_blocks = (n + block - 1) // block
    bounds = np.searchsorted(traj // block, np.arange(n_blocks + 1), side="left")
    return np.ascontiguousarray(np.vstack([bounds[:-1], bounds[1:]]).astype(np.int64))


def _events(pieces: _Pieces, t_grid: np.ndarray, block: int) -> _Events:
    """Where each trajectory changes piece: on a grid time t_k (a switch before step k) or inside a step
    (the step split into substeps at its breakpoints, and a switch at the next step); worked out once per
    group of trajectories with the same motion."""
    rows: list[np.ndarray] = []  # (step, traj, t0, t1, piece) per group, for all its members
    switches: list[np.ndarray] = []  # (step, traj, piece)
    n_grid = len(t_grid) - 1
    order = np.argsort(pieces.group, kind="stable")
    bounds = np.searchsorted(pieces.group[order], np.arange(len(pieces.breaks) + 1))
    members = [order[bounds[g] : bounds[g + 1]] for g in range(len(pieces.breaks))]
    for g, breaks in enumerate(pieces.breaks):
        if not breaks:
            continue
        starts, idx = pieces.start[g], pieces.index[g]
        g_rows: list[tuple[int, float, float, int]] = []
        g_switch: dict[int, int] = {}
        by_step: dict[int, list[float]] = {}
        for b in breaks:
            k = int(np.searchsorted(t_grid, b, side="right")) - 1
            if t_grid[k] != b:
                by_step.setdefault(k, []).append(b)
            k_switch = k if t_grid[k] == b else k + 1
            if k_switch < n_grid:
                g_switch[k_switch] = int(idx[np.count_nonzero(starts <= t_grid[k_switch]) - 1])
        for k, inner in sorted(by_step.items()):
            edges = [float(t_grid[k]), *sorted(set(inner)), float(t_grid[k + 1])]
            for a, b in zip(edges[:-1], edges[1:], strict=True):
                g_rows.append((k, a, b, int(idx[np.count_nonzero(starts <= a) - 1])))
        mem = members[g]
        for k, a, b, q in g_rows:
            full = [np.full(len(mem), v) for v in (k, a, b, q)]
            rows.append(np.column_stack([full[0], mem, full[1], full[2], full[3]]))
        for k, q in g_switch.items():
            switches.append(np.column_stack([np.full(len(mem), k), mem, np.full(len(mem), q)]))
    ev = np.concatenate(rows) if rows else np.empty((0, 5))
    sw = np.concatenate(switches) if switches else np.empty((0, 3))
    # sorted by (block, step, trajectory); the substeps of one step keep their time order (stable)
    ev = ev[np.lexsort((ev[:, 2], ev[:, 1], ev[:, 0], ev[:, 1] // block))] if len(ev) else ev
    sw = sw[np.lexsort((sw[:, 1], sw[:, 0], sw[:, 1] // block))] if len(sw) else sw
    n = len(pieces.group)
    traj = ev[:, 1].astype(np.int64)
    t0, t1 = ev[:, 2].copy(), ev[:, 3].copy()
    sw_traj = sw[:, 1].astype(np.int64)
    return _Events(
        ev[:, 0].astype(np.int64), traj, t0, t1, np.nextafter(t1, t0), ev[:, 4].astype(np.int64),
        _block_pointers(traj, n, block), sw[:, 0].astype(np.int64), sw_traj, sw[:, 2].astype(np.int64),
        _block_pointers(sw_traj, n, block),
    )  # fmt: skip


def _packed(c: dict[str, Any]) -> np.ndarray:
    """The (N_PAR, N) constants of the compiled kernel (rows ``_batch_kernel.PAR_*``)."""
    keys = ("two_b", "kappa", "lp", "lm", None, None, "radius", "rotation_rate", "lat_on", None, "lat_limit",
            "p_ns", "p_ew", "p_tilt", "inv_tau", "gravity", "apparent")  # fmt: skip
    par = np.empty((len(keys), len(c["two_b"])))
    for j, key in enumerate(keys):
        if key is not None:
            par[j] = c[key]
    par[4] = np.cos(c["epsilon"])
    par[5] = np.sin(c["epsilon"])
    par[9] = 1.0 / c["radius"]
    return par


class _Run:
    """The state of one batch run between calls of the engines (chunks of steps)."""

    def __init__(
        self, state: np.ndarray, c: dict[str, Any], psd: np.ndarray, t_grid: np.ndarray,
        t_left: np.ndarray, threshold: float, metrics: np.ndarray, fail_step: np.ndarray,
        record_every: int, record: np.ndarray, read_every: int, readings: np.ndarray, block: int,
    ) -> None:  # fmt: skip
        self.state, self.c, self.psd, self.t_grid, self.t_left = state, c, psd, t_grid, t_left
        self.threshold, self.metrics, self.fail_step = threshold, metrics, fail_step
        self.record_every, self.record, self.read_every, self.readings = (
            record_every, record, read_every, readings,
        )  # fmt: skip
        self.block = block
        self.pieces: _Pieces = c["_pieces"]
        self.events = _events(self.pieces, t_grid, block)
        self._kernel: dict[str, np.ndarray] | None = None
        self.ev_pos = 0

    def advance_numba(self, normals: np.ndarray, k0: int, count: int) -> None:
        from . import _batch_kernel as kernel

        state, n = self.state, self.state.shape[1]
        if self._kernel is None:
            mot = np.ascontiguousarray(self.pieces.table[:, self.pieces.at(0.0)])
            self._kernel = {
                "par": _packed(self.c), "mot": mot, "new": np.empty_like(state),
                "trig": np.vstack([np.sin(state[-1]), np.cos(state[-1])]), "tnew": np.empty((2, n)),
                "vel": np.zeros((2, n)), "x1s": np.zeros(n), "flag": np.zeros(n), "mom": np.zeros((4, n)),
            }  # fmt: skip
        w = self._kernel
        step_h = np.diff(self.t_grid[k0 : k0 + count + 1])
        if normals.shape[1]:
            sigma = np.sqrt(self.psd / step_h[0])  # grid steps differ from step by rounding only
        else:
            sigma = np.zeros((4, n))
        ev = self.events
        kernel.advance(
            state, w["new"], w["trig"], w["tnew"], w["vel"], w["x1s"], w["flag"], w["mom"], w["par"],
            w["mot"], self.pieces.table, sigma, normals, self.t_grid, self.t_left, k0, count, self.block,
            ev.sw_step, ev.sw_traj, ev.sw_piece, ev.sw_ptr, ev.step, ev.traj, ev.t0, ev.t1, ev.t1_left,
            ev.piece, ev.ptr, self.threshold, self.metrics, self.fail_step, self.record_every, self.record,
            self.read_every, self.readings,
        )  # fmt: skip

    def advance_numpy(self, normals: np.ndarray, k0: int, count: int) -> None:
        state, c, ev = self.state, self.c, self.events
        n = state.shape[1]
        zero = np.zeros(n)
        order = np.lexsort((ev.traj, ev.step))  # by step, then trajectory
        for s in range(count):
            k = k0 + s
            t, t1 = float(self.t_grid[k]), float(self.t_grid[k + 1])
            h = t1 - t
            if normals.shape[1]:
                sig = np.sqrt(self.psd / h)
                moments = tuple(sig[j] * normals[s, j] for j in range(4))
            else:
                moments = (zero, zero, zero, zero)
            valve = self.pieces.table[10, self.pieces.at(t)]
            new = _rk4_numpy(state, t, h, float(self.t_left[k]), c, moments, valve)
            here = order[ev.step[order] == k]
            for i in np.unique(ev.traj[here]):
                y = state[:, i : i + 1]
                m_i = tuple(np.array([m[i]]) for m in moments)
                for e in here[ev.traj[here] == i]:
                    t0 = float(ev.t0[e])
                    q = int(ev.piece[e])
                    y = _rk4_numpy(
                        y, t0, float(ev.t1[e]) - t0, float(ev.t1_left[e]), c, m_i,
                        self.pieces.table[10, q : q + 1], slice(i, i + 1), piece=q,
                    )  # fmt: skip
                new[:, i] = y[:, 0]
            state[:] = new
            ve, vn, _, _ = _velocity_arrays(t1, c)
            alpha_star = np.arctan2(vn, c["radius"] * c["rotation_rate"] * np.cos(state[-1]) + ve)
            x1 = np.remainder(state[0] - alpha_star + np.pi, 2 * np.pi) - np.pi
            ax1 = np.abs(x1)
            metrics = self.metrics
            np.fmax(metrics[0], ax1, out=metrics[0])
            metrics[1] += x1 * x1
            np.fmax(metrics[2], np.abs(alpha_star), out=metrics[2])
            metrics[3] += ax1 > self.threshold
            with np.errstate(invalid="ignore"):
                bad = ~(np.isfinite(state[0]) & np.isfinite(state[3]) & (np.abs(state[-1]) < c["lat_limit"]))
            self.fail_step[bad & (self.fail_step < 0)] = k
            if self.record_every and (k + 1) % self.record_every == 0:
                self.record[(k + 1) // self.record_every] = state
            if self.read_every and (k + 1) % self.read_every == 0:
                self.readings[(k + 1) // self.read_every] = x1


def _rates_numpy(
    y: np.ndarray,
    t: float,
    c: dict[str, Any],
    moments: tuple,
    valve: np.ndarray,
    idx: Any = slice(None),
    piece: int | None = None,
) -> np.ndarray:
    """The rates of trajectories ``idx`` at time t (arrays; the formulas of :mod:`.dynamics` and
    :mod:`.damping`); ``piece`` forces that piece of motion (a substep), else each one's piece at t."""
    from .damping import DampingConstants, damped_rates_from_frame

    sub = {k: v[idx] for k, v in c.items() if not k.startswith("_")}
    if piece is None:
        ve, vn, ae, an = (v[idx] for v in _velocity_arrays(t, c))
    else:
        s0, sr, ts, c0, cr, tc = (c["_pieces"].table[r, piece : piece + 1] for r in range(6))
        v = s0 + sr * (t - ts)
        course = c0 + cr * (t - tc)
        s, co = np.sin(course), np.cos(course)
        ve, vn, ae, an = v * s, v * co, sr * s + v * co * cr, sr * co - v * s * cr
    frame = frame_and_acceleration(
        y[-1], ve, vn, ae, an, 0.0, 0.0, sub["radius"], sub["rotation_rate"], np.sin, np.cos
    )
    constants = _ArrayConstants(sub)
    lat_rate = sub["lat_on"] * vn / sub["radius"]
    if y.shape[0] == N_STATE:
        rates = rates_from_frame(y[0], y[1], y[2], y[3], frame, constants, moments, np.sin, np.cos)  # type: ignore[arg-type]
        return np.vstack([*rates, lat_rate])
    app = sub["apparent"].astype(bool)

    def damped(apparent: bool) -> tuple[np.ndarray, ...]:
        dc = DampingConstants(
            sub["p_ns"], sub["p_ew"], sub["p_tilt"], sub["inv_tau"], sub["gravity"], apparent
        )
        return damped_rates_from_frame(
            y[0], y[1], y[2], y[3], y[4], y[5], frame, constants, dc, valve, moments,  # type: ignore[arg-type]
            np.sin, np.cos, np.arcsin, np.sqrt,
        )  # fmt: skip

    if app.all() or not app.any():
        six = damped(bool(app.all()))
    else:  # a batch mixing the drivers: each trajectory takes its own
        six = tuple(np.where(app, a, g) for a, g in zip(damped(True), damped(False), strict=True))
    return np.vstack([*six, lat_rate])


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
    y: np.ndarray,
    t: float,
    h: float,
    t_left: float,
    c: dict,
    moments: tuple,
    valve: np.ndarray,
    idx: Any = slice(None),
    piece: int | None = None,
) -> np.ndarray:
    k1 = _rates_numpy(y, t, c, moments, valve, idx, piece)
    k2 = _rates_numpy(y + 0.5 * h * k1, t + 0.5 * h, c, moments, valve, idx, piece)
    k3 = _rates_numpy(y + 0.5 * h * k2, t + 0.5 * h, c, moments, valve, idx, piece)
    k4 = _rates_numpy(y + h * k3, t_left, c, moments, valve, idx, piece)
    return y + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


_AOT: list[Any] = []


def aot_module() -> Any:
    """The ahead-of-time build of the single-trajectory kernel (:mod:`._aot_build`) if it is there and
    not disabled by ``GYROCOMPASS_NO_AOT``, else None (looked up once per process)."""
    import os

    if not _AOT:
        module = None
        if not os.environ.get("GYROCOMPASS_NO_AOT"):
            from ._aot_build import load

            try:
                module = load()
            except (ImportError, OSError):
                module = None
        _AOT.append(module)
    return _AOT[0]


def simulate_compiled(
    params: CompassParameters,
    scenario: Scenario,
    latitude: float,
    duration: float,
    output_interval: float,
    **options: Any,
) -> Any:
    """:func:`.integrate.simulate` through the compiled kernel, or None when it does not apply.

    It applies to the undamped nonlinear model with ``method='rk4'``, no random torque, a scenario with a
    batch form (:func:`integrate_batch`), the ahead-of-time module (:func:`aot_module`, no numba import)
    or numba installed, and no option it does not know (so a future option of ``simulate`` falls back
    to it). The result equals ``simulate``'s to rounding (RK4 on the
    grid of the output times split into equal substeps ≤ ``max_step``, steps split at breakpoints).
    """
    from .equilibrium import steady_start, zero_start
    from .integrate import SimulationResult

    known = {"start", "model", "fixed_latitude", "torque_psd", "seed", "method", "max_step"}
    if set(options) - known or params.damping is not None:
        return None  # the single compiled trajectory is the undamped (1.25)
    aot = aot_module()
    if aot is None and not numba_available():
        return None
    if options.get("model", "nonlinear") != "nonlinear" or options.get("method", "rk4") != "rk4":
        return None
    if any(float(v) != 0.0 for v in options.get("torque_psd", (0.0, 0.0, 0.0, 0.0))):
        return None
    try:
        _formula(scenario, 0.0)
    except ParameterError:
        return None
    check_range("duration", duration, 0.0, None, low_open=True, unit=" s")
    check_range("output_interval", output_interval, 0.0, duration, low_open=True, unit=" s")
    max_step = check_range("max_step", options.get("max_step", 1.0), 0.0, 60.0, low_open=True, unit=" s")
    start = options.get("start", "zero")
    if start not in ("zero", "steady"):
        raise ParameterError(f"start = {start!r} is not one of zero, steady")
    params.check_latitude(latitude, "latitude")

    n_out = int(math.floor(duration / output_interval + 1e-9)) + 1
    t_out = np.arange(n_out) * output_interval
    # The grid of simulate()'s RK4: the output times and breakpoints, each interval split into equal
    # substeps ≤ max_step at t0 + k·h (integrate._rk4_over_grid); no step then holds a breakpoint.
    edges = np.array(sorted(set(t_out.tolist()) | set(scenario.breakpoints(float(t_out[-1])))))
    width = np.diff(edges)
    count = np.maximum(1, np.ceil(width / max_step - 1e-9)).astype(np.int64)
    first = np.repeat(np.cumsum(count) - count, count)
    t_grid = np.append(
        np.repeat(edges[:-1], count) + (np.arange(count.sum()) - first) * np.repeat(width / count, count),
        edges[-1],
    )
    t_left = np.nextafter(t_grid[1:], t_grid[:-1])
    rec_step = np.searchsorted(t_grid, t_out).astype(np.int64)
    v = scenario.velocity(0.0)
    motion = MotionInput(latitude, v.v_east, v.v_north, v.a_east, v.a_north)
    y = np.array(
        [*(zero_start(motion, params) if start == "zero" else steady_start(motion, params)), latitude]
    )
    c = _constants([params], bool(options.get("fixed_latitude", False)))
    pieces = _pieces([scenario], [None], float(t_grid[-1]), float(np.median(np.diff(t_grid))))
    c["_pieces"] = pieces
    if aot is not None:  # the ahead-of-time build: no numba import (start-up time)
        run_serial = aot.run_one
    else:
        from ._batch_kernel import run_serial
    ev = _events(pieces, t_grid, 1)
    states = np.empty((n_out, N_STATE))
    run_serial(
        y, _packed(c)[:, 0].copy(), pieces.table, int(pieces.at(0.0)[0]), t_grid, t_left, ev.sw_step,
        ev.sw_piece, ev.step, ev.t0, ev.t1, ev.t1_left, ev.piece, rec_step, states,
    )  # fmt: skip
    if not np.all(np.isfinite(states)):
        raise FloatingPointError("the compass state became non-finite")
    # The columns of integrate._result, vectorised: α* (3.3) and δ* (4.2) at the current V and φ.
    q = pieces.index[0, np.searchsorted(pieces.start[0], t_out, side="right") - 1]
    s0, sr, ts, c0, cr, tc = (pieces.table[r, q] for r in range(6))
    speed, course = s0 + sr * (t_out - ts), c0 + cr * (t_out - tc)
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
