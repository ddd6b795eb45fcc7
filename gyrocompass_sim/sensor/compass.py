"""The compass as a sensor, without ROS: plain samples and clock values in, plain outputs out.

:class:`CompassSensor` is driven purely by checked samples (:mod:`.samples`) and nanosecond clock
values, so the live node and the offline tools (through
:class:`~gyrocompass_sim.rosmsg.pipeline.CompassPipeline`, which parses and builds the messages) get
identical, seed-deterministic results for the same call sequence::

    sensor = CompassSensor(PipelineConfig(rate_hz=10.0))
    sensor.take_fix(FixSample(stamp_ns, latitude), receive_ns)
    sensor.take_velocity(VelSample(stamp_ns, v_east, v_north), INPUT_VEL, receive_ns)
    result = sensor.tick(now_ns)                      # call at rate_hz
    result.heading                                    # HeadingOutput for now_ns (None before the start)
    result.status                                     # SensorStatus once per second (else None)

Policy, in short (SI and radians throughout):

- The integration starts (from the ``start`` state of the core, α offset by ``start_heading_error_deg``:
  a switch-on misalignment, e.g. for a free oscillation at rest) at the first tick with a valid fix
  and velocity whose state time (below) lies at least ``accel_window_s/2`` after the oldest velocity
  sample kept, with the fit there ready: the start state then gets the velocity and acceleration of
  a window covered on both sides. (The compass is undamped, so a start on an extrapolated or
  not-ready estimate would leave a lasting error: ~5e-4 rad in x1 for 1 Hz inputs in a turn.)
  With inputs from t0 and the defaults, the first output is stamped t0 + 2 s and comes at t0 + 4.5 s.
  Before that only diagnostics are produced (state ``invalid``, "filling the ... window").
- The state advances to the **state time** ``now − accel_window_s/2 − input_latency_s``
  (2.5 s by default: the centre of the velocity fit, see :mod:`~gyrocompass_sim.sensor.accel`, with an
  allowance for late inputs) with the motion held at the midpoint of the step: latitude from the
  fix that was newest at the tick, propagated by φ' = v_N/R, velocity and acceleration from the
  same fit. The state there is authoritative. With present-time outputs it advances once a second
  (:data:`STEP_PERIOD_S`), with state-time outputs at every tick.
- **Outputs for the present** (``output_time: present``, the default): each tick at clock time t gives the
  reading for t, stamped t: the state predicted from the state time to t on the chord of the velocity
  change (:meth:`CompassSensor._predict`), the ship's heading from the newest sample carried forward
  (:meth:`CompassSensor._present_motion`). The prediction is thrown away at every tick. With
  ``output_time: state`` the outputs describe, and are stamped with, the state time.
- **Plausibility.** Velocities faster than ``max_speed_mps``, velocity changes faster than
  ``max_acceleration_mps2`` (plus :data:`VELOCITY_NOISE_ALLOWANCE`) and fixes moving faster than
  ``max_speed_mps`` (plus :data:`POSITION_NOISE_ALLOWANCE`) are rejected and counted, never integrated.
- **Gaps.** Inputs stale longer than ``gap_restart_s``, or a forward clock jump beyond :data:`MAX_TICK_S`:
  the integration restarts from the configured start once the inputs are back (the state integrated on
  held motion carries an error nobody can know); :meth:`CompassSensor._restart_after_gap`.
- **Damping** (``damping`` oil | tilt): the state has six entries (the oil levels); the valve follows
  ``valve``; settled by the ISO 22090-1 rule measured live on x1
  (:class:`~gyrocompass_sim.core.settle.LiveSettling`).
- **Time bases.** Stamps are taken to be on the node clock unless even the sample that agreed best with
  it since the last reset (the smallest |receive − stamp|) was off by more than ``input_timeout_s`` (a
  driver stamping in another time base, a looping bag): then that sample's receive − stamp maps stamps
  to the clock. One sample on time settles it, so a sample that arrives late is late, never a sign of
  another time base (it used to be: the fit was then evaluated at the wrong instant, as far before the
  state time as the sample was late, unflagged).
- **Supported outputs.** An output is *supported* by its inputs when they are fresh, the velocity fit at
  the state time is ready and interpolates (the newest sample is at or after the state time), the fix
  is at most ``input_timeout_s`` older than the state time, and the same held for the motion the step
  to it was integrated on. Anything else (inputs later than the delay, a gap in the samples, a stale
  stamp) is flagged: heading variance :data:`UNKNOWN_VARIANCE`, state ``degraded``, NMEA mode V, and
  the reason in the diagnostics. Tangent-line extrapolation is still used to keep integrating (for at
  most ``input_timeout_s`` beyond the newest sample), but never silently.
- **Re-integration on late inputs.** The compass is undamped: a step integrated on extrapolated motion
  would leave a lasting error in every later output. So at the first such step a copy of the state
  before it is kept (a *shadow*), with every step taken since; as the late samples come in, the shadow
  is integrated over those steps on them, and once it has caught up it replaces the tentative state.
  Until then every output is flagged. Steps whose samples never come (a gap: later samples already
  arrived past their windows) are integrated on the best estimate then available, as a gap always is;
  a shadow more than :data:`CATCH_UP_S` behind is abandoned (reported). The latitude of a step comes
  from the fix that was newest at its tick (stamp at most the tick time), so a re-integration gives what
  a timely run gives.
- Steps longer than :data:`MOTION_STEP_S` are integrated in pieces, each on the motion at its own
  midpoint, so a coarse tick (a clock jump, skipped ticks) integrates the motion, not one sample of it.
  A tick whose state time does not advance publishes no heading (no duplicate stamps).
- Inputs older than ``input_timeout_s`` (by receive time) are stale: the compass keeps integrating
  on the last valid latitude and velocity with zero acceleration (steady motion: holding a turn's
  acceleration with a frozen velocity would be inconsistent), the heading variance becomes
  :data:`UNKNOWN_VARIANCE`, ``auto`` correction falls back to the indicated heading, NMEA THS mode V.
- Invalid messages (non-finite fields, fix status < 0, latitude beyond the compass limit) are
  rejected, counted and reported, never used.
- The clock running backwards (a looping bag, a reset simulation) resets the estimator and the
  input ages and continues from the current state; stamps jumping back do the same to the estimator.
"""

from __future__ import annotations

import bisect
import copy
import math
from collections import deque
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from ..core import (
    CompassParameters,
    MotionInput,
    NoEquilibriumError,
    ParameterError,
    RealTimeStepper,
    equilibrium,
    fixed_foundation,
    manual_correction,
    steady_start,
    velocity_deviation,
    velocity_deviation_rate,
    wrap_angle,
    zero_start,
)
from ..core.damping import (
    DampingConstants,
    Valve,
    ValveController,
    damped_rates,
    damped_rates_from_frame,
    damped_steady_state,
    resize_state,
)
from ..core.dynamics import ModelConstants, frame_of, rates, rates_from_frame
from ..core.present import PresentKernel, present_kernel
from ..core.settle import LiveSettling
from .accel import AccelerationEstimator, VelocityEstimate
from .config import OUTPUT_PRESENT, PHYSICS_FIELDS, PipelineConfig
from .samples import INPUT_FIX, INPUT_ODOM, INPUT_VEL, NS, TWO_PI, FixSample, HeadingHistory, VelSample

UNKNOWN_VARIANCE = 1.0e6
"""Variance [rad²] for what is not measured (roll, pitch) and for the heading while inputs are stale or
do not support the output (the flag: every consumer's covariance gate rejects it)."""
RATE_OF_TURN_VARIANCE = math.radians(0.1) ** 2
"""Variance of the rate of turn [rad²/s²] (0.1 °/s RMS, from the acceleration fit)."""
DIAGNOSTICS_PERIOD_NS = NS
EVENT_HOLD_NS = 10 * NS
"""Events (clock jumps, estimator resets, restarts) stay in the diagnostics message this long."""
MAX_TICK_S = 3600.0
"""A forward clock jump longer than this [s] is integrated only over this length."""
MOTION_STEP_S = 1.0
"""Longest piece of a step integrated on one motion sample (its midpoint) [s]; longer steps are split."""
MAX_MOTION_PIECES = 100
"""At most this many pieces per step (a long clock jump is integrated in pieces of 36 s at most)."""
CATCH_UP_S = 300.0
"""Velocity samples (and odom headings) are kept this much longer than two fit windows, so that ticks
running behind the clock (a node catching up on sim-time grid points) still find their windows."""
VELOCITY_NOISE_ALLOWANCE = 0.5
"""A velocity sample may differ from the last accepted one by this much [m/s] more than
``max_acceleration_mps2`` allows (GNSS velocity noise, SOG quantisation)."""
POSITION_NOISE_ALLOWANCE = 50.0
"""A fix may move this much [m] more than ``max_speed_mps`` allows (GNSS position noise)."""
STEP_PERIOD_S = 1.0
"""With ``output_time: present`` the state behind advances once its state time is this far [s] ahead of
the state (one chord of at most :data:`MOTION_STEP_S`), not at every tick: the prediction to the present
then spans the output delay plus up to this much. (With ``output_time: state`` the state advances at
every tick, since it is the output.)"""
PREDICT_PIECE_S = 5.0
"""Shortest piece of the prediction to the present [s] (raw samples closer than this are skipped): the
output delay is 2.5 s, so one chord from the state time to the present (measured: the same error as
pieces of 0.25 s, at a fifth of the cost)."""

STATE_SETTLING = "settling"
STATE_SETTLED = "settled"
STATE_STALE = "inputs stale"
STATE_INVALID = "invalid"
STATE_DEGRADED = "degraded"
LEVEL_OK, LEVEL_WARN, LEVEL_ERROR, LEVEL_STALE = "ok", "warn", "error", "stale"
LEVELS = {
    STATE_SETTLED: LEVEL_OK,
    STATE_SETTLING: LEVEL_WARN,
    STATE_DEGRADED: LEVEL_WARN,
    STATE_STALE: LEVEL_STALE,
    STATE_INVALID: LEVEL_ERROR,
}
"""The severity of each state (the contract maps it onto diagnostic_msgs levels)."""


def _midpoint(
    y: tuple[float, ...],
    frame: tuple[float, float, float, float, float, float],
    h: float,
    constants: ModelConstants,
    dc: DampingConstants | None,
    valve: float,
) -> tuple[float, ...]:
    """One step of the midpoint rule of length h [s] for a frame (4 or 6 states, unrolled: it runs at
    every tick)."""
    half = 0.5 * h
    if dc is None:
        a, b, g, d = y
        ka, kb, kg, kd = rates_from_frame(a, b, g, d, frame, constants)
        ka, kb, kg, kd = rates_from_frame(
            a + half * ka, b + half * kb, g + half * kg, d + half * kd, frame, constants
        )
        return a + h * ka, b + h * kb, g + h * kg, d + h * kd
    a, b, g, d, bn, be = y
    ka, kb, kg, kd, kn, ke = damped_rates_from_frame(a, b, g, d, bn, be, frame, constants, dc, valve)
    ka, kb, kg, kd, kn, ke = damped_rates_from_frame(
        a + half * ka,
        b + half * kb,
        g + half * kg,
        d + half * kd,
        bn + half * kn,
        be + half * ke,
        frame,
        constants,
        dc,
        valve,
    )
    return a + h * ka, b + h * kb, g + h * kg, d + h * kd, bn + h * kn, be + h * ke


def _chord(
    start: tuple[int, float, float], end: tuple[int, float, float], latitude: float, now: int, radius: float
) -> tuple[float, float, float, float, float]:
    """The motion of a prediction piece between two velocity nodes (clock time [ns], v_E, v_N [m/s]) on its
    chord: (φ at its midpoint, carried back from ``latitude`` at ``now`` by φ' = v_N/R [rad], the mean
    v_E, v_N [m/s], the acceleration Δv/Δt [m/s²])."""
    (t0, ve0, vn0), (t1, ve1, vn1) = start, end
    dt = (t1 - t0) / NS
    v_north = 0.5 * (vn0 + vn1)
    return (
        latitude - v_north * (now - (t0 + t1) / 2) / NS / radius,
        0.5 * (ve0 + ve1),
        v_north,
        (ve1 - ve0) / dt,
        (vn1 - vn0) / dt,
    )


def _piece_end(piece: tuple[float, MotionInput]) -> tuple[float, float]:
    """The velocity (v_E, v_N) [m/s] at the end of a piece integrated on a chord (held motion: its own)."""
    dt, m = piece
    return m.v_east + 0.5 * dt * m.a_east, m.v_north + 0.5 * dt * m.a_north


def _fix_stamp(fix: FixSample) -> int:
    return fix.stamp_ns


def _least(current: int | None, value: int) -> int:
    """The one of ``current`` and ``value`` nearer zero (``current`` on a tie)."""
    return value if current is None or abs(value) < abs(current) else current


class HeadingOutput(NamedTuple):
    """What the compass shows at ``stamp_ns`` (radians, headings clockwise from North in [0, 2π)).
    (An immutable record; a NamedTuple rather than a frozen dataclass because one is built at every tick,
    and the frozen dataclass's constructor cost 6 µs of it.)

    heading/rate_of_turn: the published heading and its rate [rad/s, positive to starboard];
    true_heading/true_rate: the ship's; variance: heading variance [rad²]; valid: inputs fresh;
    alpha, beta, gamma, delta: the gyrosphere state; alpha_star, delta_star: (3.3) (for the stamp),
    (4.2) (for the state time of the integrated state: with present-time outputs it follows the state's
    steps, once a second);
    x1 = α − α*; total_deviation = published − true (wrapped); correction: the correction applied [rad];
    supported: the inputs support this output (see the module docstring; else variance is unknown);
    state_time_ns: the time of the integrated state behind it (= stamp_ns with ``output_time: state``;
    ``stamp_ns`` − output delay with ``present``, the values then predicted to the stamp);
    b_ns, b_ew: the oil levels of a damped compass [rad] (0 undamped); valve_open: the oil valve;
    settled: settled by the ISO 22090-1 rule on x1 (readings every 30 min since the start; a damped compass
    only, see :class:`~gyrocompass_sim.core.settle.LiveSettling`).
    """

    stamp_ns: int
    heading: float
    rate_of_turn: float
    true_heading: float
    true_rate: float
    variance: float
    valid: bool
    alpha: float
    beta: float
    gamma: float
    delta: float
    alpha_star: float
    delta_star: float
    x1: float
    total_deviation: float
    correction: float
    latitude: float
    state: str
    supported: bool = True
    state_time_ns: int = 0
    b_ns: float = 0.0
    b_ew: float = 0.0
    valve_open: bool = True
    settled: bool = False


class SensorStatus(NamedTuple):
    """The sensor's status for the diagnostics (the contract names its keys), at ``stamp_ns``.

    level: severity (:data:`LEVELS`); state and message: what the sensor is doing and why; times in s
    (None: never); angles in rad unless the name ends in ``_deg``; ``output``: the newest heading
    output (None before the integration starts).
    """

    stamp_ns: int
    name: str
    compass: str
    level: str
    state: str
    message: str
    correction: str
    correction_active: str
    epsilon: float
    start: str
    start_heading_error_deg: float
    velocity_source: str
    fix_age_s: float | None
    velocity_age_s: float | None
    input_timeout_s: float
    accel_ready: bool
    accel_samples: int
    accel_window_s: float
    accel_fit_order: int
    output_time: str
    output_delay_s: float
    input_lag_s: float | None
    velocity_stamp_offset_s: float
    fix_stamp_offset_s: float
    unsupported_outputs: int
    reintegrating_s: float
    reintegrations: int
    reintegrations_abandoned: int
    estimator_resets: int
    out_of_order_dropped: int
    clock_jumps_back: int
    rejected_fix: int
    rejected_velocity: int
    integration_time_s: float
    started_at_s: float | None
    integration_restarts: int
    damping: str
    damping_k_ns: float
    damping_k_ew: float
    damping_tau_s: float
    damping_k_t: float
    damping_driver: str
    valve: str
    settle_time_s: float | None
    output: HeadingOutput | None


class SensorTick(NamedTuple):
    """What one tick produced: a heading output (None before the start or without a new state time)
    and the status when diagnostics are due (once per :data:`DIAGNOSTICS_PERIOD_NS`)."""

    heading: HeadingOutput | None
    status: SensorStatus | None


@dataclass
class _Step:
    """One step of the integration: its end (state time), whether the inputs were fresh, why they did
    not support its motion ("" if they did), and the motion pieces it was integrated on."""

    end: int
    fresh: bool
    problem: str
    pieces: list[tuple[float, MotionInput]]


@dataclass
class _Shadow:
    """The integration redone on the inputs as they arrive late: the state at ``t``, and the steps the
    tentative integration has taken since."""

    stepper: RealTimeStepper
    t: int
    integrated_s: float
    steps: deque[_Step]
    since: int
    without_inputs: int = 0
    v_end: tuple[float, float] | None = None  # the velocity its integration has reached (see _step_motion)


class CompassSensor:
    """Acceleration estimator, real-time stepper, prediction to the present, validity state machine and
    correction mode: plain samples and clock values in, :class:`SensorTick` out."""

    def __init__(self, config: PipelineConfig | None = None, name: str = "gyrocompass_node") -> None:
        self.name = name
        self.config = config or PipelineConfig()
        self.params = self.config.compass_parameters()
        self.constants = ModelConstants.from_parameters(self.params)
        self._kernel_for: CompassParameters | None = None
        self._kernel_cache: PresentKernel | None = None
        self.estimator = self._new_estimator()
        self.delay_ns = self._delay_ns(self.config)
        self.latest: HeadingOutput | None = None
        self.state = STATE_INVALID
        self.message = "waiting for a valid fix and velocity"
        self._stepper: RealTimeStepper | None = None
        self._t_state: int | None = None
        self._start_ns: int | None = None
        self._integrated_s = 0.0
        self._last_tick: int | None = None
        self._last_diag: int | None = None
        self._fix: FixSample | None = None
        self._fix_rx: int | None = None
        self._fixes: deque[FixSample] = deque()  # recent valid fixes, by stamp
        self._vel_rx: int | None = None
        self._held: tuple[int, float, float] | None = None  # newest valid (stamp, v_E, v_N)
        # the (receive − stamp) [ns] nearest zero since the last reset: the time base of the stamps
        self._vel_base: int | None = None
        self._fix_base: int | None = None
        self._odom_heading = HeadingHistory(self._keep_s(self.config))
        self._last_output_ns: int | None = None  # state time of the last heading published
        self._unsupported = 0
        self._problem = ""
        self._shadow: _Shadow | None = None
        self._reintegrations = 0
        self._abandoned = 0
        self._cog: float | None = None
        self._rejected = {INPUT_FIX: 0, INPUT_VEL: 0, INPUT_ODOM: 0}
        self._last_reject: dict[str, tuple[int, str]] = {}
        self._clock_jumps = 0
        self._out_of_order = 0
        self._last_event = ""
        self._last_event_ns: int | None = None
        self._ff_cache: tuple[float, Any] | None = None
        self._reset_settling()
        self._stale_since: int | None = None  # clock time the inputs went stale [ns]
        self._restarts = 0
        self._v_end: tuple[float, float] | None = None  # the velocity the integration has reached [m/s]
        self._delta_star: float | None = None  # δ* (4.2) at the state time of the last step [rad]

    # -- configuration -------------------------------------------------------------------------
    @staticmethod
    def _delay_ns(config: PipelineConfig) -> int:
        """State time lag behind the clock: half the fit window plus the latency allowance [ns]."""
        return int(round((config.accel_window_s / 2 + config.input_latency_s) * NS))

    @property
    def _kernel(self) -> PresentKernel | None:
        """The compiled prediction step for the present parameters (None: not built, use Python)."""
        if self._kernel_for is not self.params:
            self._kernel_for, self._kernel_cache = self.params, present_kernel(self.params)
        return self._kernel_cache

    @property
    def _step_period_ns(self) -> int:
        """How far the state time must be ahead of the state before the state advances [ns]
        (:data:`STEP_PERIOD_S` for present-time outputs, every tick for state-time ones)."""
        return int(STEP_PERIOD_S * NS) if self.config.output_time == OUTPUT_PRESENT else 0

    @staticmethod
    def _keep_s(config: PipelineConfig) -> float:
        return 2.0 * config.accel_window_s + config.input_timeout_s + CATCH_UP_S

    def _new_estimator(self) -> AccelerationEstimator:
        return AccelerationEstimator(
            self.config.accel_window_s,
            self.config.accel_fit_order,
            keep_s=self._keep_s(self.config),
            max_gap_s=self.config.input_timeout_s,  # a gap in the samples is a gap in the inputs
        )

    def configure(self, config: PipelineConfig) -> None:
        """Apply a new configuration. Physics changes restart the integration at the next tick."""
        old = self.config
        params = config.compass_parameters()  # raises before anything changes
        self.config = config
        restart = any(getattr(old, f) != getattr(config, f) for f in PHYSICS_FIELDS)
        if (
            not restart
            and params != self.params
            and params.with_damping(None) == self.params.with_damping(None)
        ):
            self._change_damping(params)  # only the damping changed: the state grows or shrinks
        elif restart or params != self.params:
            self.params = params
            self.constants = ModelConstants.from_parameters(params)
            self._stepper = None
            self._shadow = None
            self._ff_cache = None
            self._event(self._last_tick, "physics parameters changed: integration restarted")
        if old.valve != config.valve and self._stepper is not None:
            self._stepper.valve = ValveController(Valve(config.valve))
        if (old.accel_window_s, old.accel_fit_order) != (config.accel_window_s, config.accel_fit_order):
            self.estimator = self._new_estimator()  # empty: outputs flagged until its window fills
            self._vel_base = None
            self._shadow = None  # its steps could not be redone without the old samples
        self.delay_ns = self._delay_ns(config)
        self.estimator.set_max_gap(config.input_timeout_s)
        if self._keep_s(old) != self._keep_s(config):
            self._odom_heading = HeadingHistory(self._keep_s(config))
            if self.estimator.keep_s != self._keep_s(config):
                self.estimator.keep_s = max(2.0 * self.estimator.window_s, self._keep_s(config))

    def _reset_settling(self) -> None:
        """Start the ISO settling rule afresh (a new start, another damping, a new timeline)."""
        self._settling = LiveSettling()
        self._settled_until = -1  # stamp of the last sample given to the settling rule [ns]

    def _change_damping(self, params: CompassParameters) -> None:
        """Switch the damping at run time and keep integrating: the state is resized (the oil put at rest
        for the present motion, or dropped) and the valve kept."""
        self.params = params
        self.constants = ModelConstants.from_parameters(params)
        self._ff_cache = None
        self._shadow = None  # its steps were taken with the old damping
        self._reset_settling()
        stepper = self._stepper
        if stepper is None or self._t_state is None or self._fix is None or self._held is None:
            self._stepper = None
            return
        motion, _, _ = self._motion(self._t_state, True)
        state = resize_state(stepper.state, params, motion)
        self._stepper = RealTimeStepper(
            params,
            state,
            max_step=self.config.max_step_s,
            torque_psd=self.config.torque_psd,
            rng=stepper.rng,
            valve=Valve(self.config.valve),
        )
        kind = "off" if params.damping is None else self.config.damping
        self._event(
            self._last_tick, f"damping {kind}: the state has {len(state)} entries, integration continues"
        )

    def _event(self, when: int | None, text: str) -> None:
        """Remember a notable event for the diagnostics message (shown for EVENT_HOLD_NS)."""
        self._last_event, self._last_event_ns = text, when

    def note_event(self, when: int, text: str) -> None:
        """Show an event of the caller (e.g. the node skipping ticks) in the diagnostics for a while."""
        self._event(int(when), text)

    def _recent_event(self, now: int) -> bool:
        return bool(self._last_event) and (
            self._last_event_ns is None or abs(now - self._last_event_ns) <= EVENT_HOLD_NS
        )

    # -- inputs --------------------------------------------------------------------------------
    @property
    def rejected(self) -> dict[str, int]:
        """Inputs rejected so far, by kind (fix, vel, odom)."""
        return dict(self._rejected)

    def reject(self, source: str, receive_ns: int, reason: str) -> str:
        """Count an input of kind ``source`` refused at the door (e.g. :class:`InputRejected`); the reason
        shows in the status while it is recent. Returns the reason."""
        self._rejected[source] += 1
        self._last_reject[source] = (int(receive_ns), reason)
        return reason

    def take_fix(self, sample: FixSample, receive_ns: int) -> str | None:
        """Take a checked fix received at ``receive_ns``; returns why it was not used, or None."""
        reason = self._implausible_fix(sample)
        if reason:
            return self.reject(INPUT_FIX, receive_ns, reason)
        jump_back_ns = int(self.estimator.jump_back_s * NS)
        if self._fix is not None and sample.stamp_ns < self._fix.stamp_ns - jump_back_ns:
            self._fix_base = None  # stamps jumped back (a looping bag): their time base is new
            self._fixes.clear()
        while self._fixes and sample.stamp_ns <= self._fixes[-1].stamp_ns:
            self._fixes.pop()  # a repeated or older stamp replaces the newer ones: O(1) amortised
        self._fixes.append(sample)
        oldest = sample.stamp_ns - int(self._keep_s(self.config) * NS)
        while self._fixes[0].stamp_ns < oldest:
            self._fixes.popleft()
        self._fix, self._fix_rx = sample, int(receive_ns)
        self._fix_base = _least(self._fix_base, int(receive_ns) - sample.stamp_ns)
        return None

    def take_velocity(self, sample: VelSample, source: str, receive_ns: int) -> str | None:
        """Take a checked velocity sample of kind ``source`` (vel or odom) received at ``receive_ns``;
        ignored unless it is the configured ``velocity_source``. Returns why it was not used, or None."""
        if self.config.velocity_source != source:
            return f"ignored: velocity_source is not {source}"
        return self._take_velocity(sample, receive_ns)

    def _implausible_velocity(self, sample: VelSample) -> str:
        """Why a velocity sample is not a ship's ("" if it is): faster than ``max_speed_mps``, or changed
        from the last accepted sample faster than ``max_acceleration_mps2`` (plus
        :data:`VELOCITY_NOISE_ALLOWANCE` for GNSS noise). A sample after the last accepted one by more
        than ``input_timeout_s`` is judged on its speed only (a real jump after a gap is accepted)."""
        speed = math.hypot(sample.v_east, sample.v_north)
        if speed > self.config.max_speed_mps:
            return f"vel speed {speed:.6g} m/s is above max_speed_mps = {self.config.max_speed_mps:g}"
        last = self.estimator.newest
        if last is None:
            return ""
        dt = (sample.stamp_ns - last[0]) / NS
        if not 0.0 < dt <= self.config.input_timeout_s:
            return ""
        change = math.hypot(sample.v_east - last[1], sample.v_north - last[2])
        allowed = self.config.max_acceleration_mps2 * dt + VELOCITY_NOISE_ALLOWANCE
        if change > allowed:
            return (
                f"vel changed by {change:.3g} m/s in {dt:.3g} s (more than max_acceleration_mps2 = "
                f"{self.config.max_acceleration_mps2:g} allows)"
            )
        return ""

    def _implausible_fix(self, sample: FixSample) -> str:
        """Why a fix is not a ship's ("" if it is): its latitude moved from the last accepted fix faster
        than ``max_speed_mps`` allows (plus :data:`POSITION_NOISE_ALLOWANCE`)."""
        last = self._fix
        if last is None:
            return ""
        dt = (sample.stamp_ns - last.stamp_ns) / NS
        if not 0.0 < dt <= self.config.input_timeout_s:
            return ""
        moved = abs(sample.latitude - last.latitude) * self.params.earth.radius
        allowed = self.config.max_speed_mps * dt + POSITION_NOISE_ALLOWANCE
        if moved > allowed:
            return (
                f"fix latitude jumped {math.degrees(sample.latitude - last.latitude):+.6g} deg in {dt:.3g} s "
                f"({moved:.4g} m, more than max_speed_mps = {self.config.max_speed_mps:g} allows)"
            )
        return ""

    def _take_velocity(self, sample: VelSample, receive_ns: int) -> str | None:
        source = self.config.velocity_source
        reason = self._implausible_velocity(sample)
        if reason:
            return self.reject(source, receive_ns, reason)
        outcome = self.estimator.add(sample.stamp_ns, sample.v_east, sample.v_north)
        if outcome == "out_of_order":
            self._out_of_order += 1
            return "dropped: stamp older than the newest sample"
        if outcome == "reset":
            self._event(receive_ns, "velocity stamps jumped back: acceleration estimator reset")
            self._vel_base = None
        self._vel_base = _least(self._vel_base, int(receive_ns) - sample.stamp_ns)
        self._vel_rx = int(receive_ns)
        self._held = self.estimator.newest
        if sample.heading is not None and sample.heading_rate is not None:
            self._odom_heading.add(sample.stamp_ns, sample.heading, sample.heading_rate)
        return None

    # -- motion --------------------------------------------------------------------------------
    def _fresh(self, now: int) -> bool:
        timeout = self.config.input_timeout_s * NS
        return (
            self._fix_rx is not None
            and self._vel_rx is not None
            and now - self._fix_rx <= timeout
            and now - self._vel_rx <= timeout
        )

    def _offset(self, base: int | None) -> int:
        """What to add to a stamp for the clock time it stands for [ns]: 0 while the best agreement of
        stamp and receive time since the last reset is within ``input_timeout_s`` (stamps on the node
        clock), else that receive − stamp (stamps in another time base)."""
        if base is None or abs(base) <= self.config.input_timeout_s * NS:
            return 0
        return base

    def input_lag_s(self, t: int) -> float | None:
        """How far state time t lies beyond the newest velocity sample [s] (> 0: extrapolated)."""
        newest = self.estimator.newest_ns
        if newest is None:
            return None
        return (t - self._offset(self._vel_base) - newest) / NS

    def _velocity(self, t: int, fresh: bool) -> VelocityEstimate:
        """The fit at state time t (inputs fresh, at most ``input_timeout_s`` beyond the newest sample),
        or the newest valid velocity held with zero acceleration (stale, or the estimator was reset)."""
        assert self._held is not None
        newest = self.estimator.newest_ns
        if fresh and newest is not None:
            target = t - self._offset(self._vel_base)
            if target - newest <= self.config.input_timeout_s * NS:
                est = self.estimator.estimate_at(target)
                if est is not None:
                    return est
        stamp, v_east, v_north = self._held
        return VelocityEstimate(stamp, v_east, v_north, 0.0, 0.0, False, False, 0)

    def _fix_for(self, as_of: int) -> FixSample:
        """The fix that was the newest at the tick of state time ``as_of`` (stamp ≤ as_of + delay on the
        clock), or the oldest kept if all are newer."""
        assert self._fix is not None
        limit = as_of + self.delay_ns - self._offset(self._fix_base)
        if not self._fixes or self._fix.stamp_ns <= limit:
            return self._fix
        i = bisect.bisect_right(self._fixes, limit, key=_fix_stamp)
        return self._fixes[max(0, i - 1)]

    def _motion(
        self, t: int, fresh: bool, as_of: int | None = None
    ) -> tuple[MotionInput, VelocityEstimate, str]:
        """The ship's motion at state time t (held when not fresh), its estimate, and why the inputs do
        not support it ("" when they do; always "" when not fresh: stale is flagged as such). ``as_of``:
        the state time of the tick it is for (default t), which chooses the fix."""
        assert self._fix is not None and self._fix_rx is not None
        fix = self._fix_for(t if as_of is None else as_of)
        est = self._velocity(t, fresh)
        if fresh and est.ready:
            v_east, v_north, a_east, a_north = est.v_east, est.v_north, est.a_east, est.a_north
        else:
            v_east, v_north, a_east, a_north = est.v_east, est.v_north, 0.0, 0.0
        latitude, problem = self._latitude(t, fix, v_north, fresh), ""
        if fresh:
            problem = self._why_unsupported(t, fix, est.ready, est.centred, est.samples)
        return MotionInput(latitude, v_east, v_north, a_east, a_north), est, problem

    def _latitude(self, t: int, fix: FixSample, v_north: float, fresh: bool) -> float:
        """The fix's latitude carried to state time t by φ' = v_N/R (fresh inputs, a fix at most
        ``input_timeout_s`` old; else held) [rad]."""
        if not fresh:
            return fix.latitude
        tau_fix = (t - self._offset(self._fix_base) - fix.stamp_ns) / NS
        if tau_fix > self.config.input_timeout_s:
            return fix.latitude
        limit = self.params.latitude_limit - 1e-9
        return min(max(fix.latitude + v_north * tau_fix / self.params.earth.radius, -limit), limit)

    def _why_unsupported(self, t: int, fix: FixSample, ready: bool, centred: bool, samples: int) -> str:
        """Why fresh inputs do not support the motion at state time t ("" when they do), from the fix and
        the readiness of the velocity fit there."""
        timeout = self.config.input_timeout_s
        problem = ""
        tau_fix = (t - self._offset(self._fix_base) - fix.stamp_ns) / NS
        if tau_fix > timeout:
            problem = f"newest fix {tau_fix:.2f} s older than the state time (latitude held)"
        lag = self.input_lag_s(t)
        if lag is not None and lag > timeout:
            problem = f"newest {self.config.velocity_source} {lag:.2f} s older than the state time"
        elif not ready:
            problem = f"velocity fit not ready ({samples} samples around the state time)"
        elif not centred:
            problem = (
                f"inputs late: newest {self.config.velocity_source} {lag:.2f} s before the state time "
                "(velocity extrapolated)"
            )
        return problem

    def _support(self, t: int) -> tuple[bool, str]:
        """For fresh inputs: whether the velocity fit at state time t is ready, and why the inputs do not
        support the motion there (:meth:`_why_unsupported`), as :meth:`_motion` gives them, without the fit
        itself (a present-time output between steps needs only these)."""
        assert self._fix is not None
        newest = self.estimator.newest_ns
        ready, centred, samples = False, False, 0  # the held sample (as _velocity)
        if newest is not None:
            target = t - self._offset(self._vel_base)
            if target - newest <= self.config.input_timeout_s * NS:
                ready, centred, samples = self.estimator.support_at(target)
        return ready, self._why_unsupported(t, self._fix_for(t), ready, centred, samples)

    def _true_heading(self, t: int, motion: MotionInput, fresh: bool) -> tuple[float, float]:
        """The ship's true heading ψ [rad] and rate [rad/s]: odom orientation, or course over ground."""
        if self.config.velocity_source == INPUT_ODOM and self._odom_heading.newest_ns is not None:
            newest = self._odom_heading.newest_ns
            target = t - self._offset(self._vel_base)
            target = min(target, newest + int(self.config.input_timeout_s * NS))
            heading_rate = self._odom_heading.at(target, fresh)
            assert heading_rate is not None
            return heading_rate[0], heading_rate[1] if fresh else 0.0
        speed = math.hypot(motion.v_east, motion.v_north)
        if speed >= max(self.config.cog_min_speed_mps, 1e-6):
            self._cog = math.atan2(motion.v_east, motion.v_north) % TWO_PI
            rate = (motion.v_north * motion.a_east - motion.v_east * motion.a_north) / (speed * speed)
            return self._cog, rate if fresh else 0.0
        return (self._cog if self._cog is not None else 0.0), 0.0

    # -- clock ---------------------------------------------------------------------------------
    def _clock_jumped_back(self, now: int) -> None:
        assert self._last_tick is not None
        jump = (self._last_tick - now) / NS
        self._clock_jumps += 1
        self.estimator.reset()
        self.estimator.resets += 1
        # The last valid inputs stand for the jump time now (their stamps belong to the old timeline).
        if self._fix is not None:
            self._fix, self._fix_rx = FixSample(now, self._fix.latitude), now
            self._fixes = deque([self._fix])
        self._shadow = None
        if self._held is not None:
            self._held, self._vel_rx = (now, self._held[1], self._held[2]), now
        self._fix_base = self._vel_base = None
        odom = self._odom_heading.at(self._odom_heading.newest_ns or 0, False)
        self._odom_heading.clear()
        if odom is not None:
            self._odom_heading.add(now, odom[0], odom[1])
        if self._t_state is not None:
            self._t_state = now - self.delay_ns
        self._v_end = None
        self._last_output_ns = None
        self._last_diag = None
        self._reset_settling()  # its readings belong to the old timeline
        self._event(now, f"clock jumped back by {jump:.3f} s: estimator reset, integration continues")

    def _start(self, now: int) -> None:
        """Start the integration at ``now`` (the state time) from the configured start, with α offset by
        ``start_heading_error_deg`` (a switch-on misalignment: x1 starts at that value)."""
        motion, _, _ = self._motion(now, True)
        damped = self.params.damping is not None
        state: tuple[float, ...]
        try:
            if self.config.start == "steady":
                state = (
                    damped_steady_state(motion, self.params) if damped else steady_start(motion, self.params)
                )
            else:
                state = zero_start(motion, self.params)  # damped: the oil at rest for it (below)
        except NoEquilibriumError as error:
            if self.config.start != "steady":
                raise
            # The core's steady-state solver can refuse a converged root (reported); fall back.
            state = zero_start(motion, self.params)
            self._event(now, f"steady start failed ({error}); zero start used")
        state = (state[0] + math.radians(self.config.start_heading_error_deg), *state[1:])
        self._stepper = RealTimeStepper(
            self.params,
            state,
            max_step=self.config.max_step_s,
            torque_psd=self.config.torque_psd,
            rng=np.random.default_rng(self.config.seed),
            valve=Valve(self.config.valve),
            # the oil at rest for the velocity without the accelerations, as the core's starts (D.2)
            motion=MotionInput(motion.latitude, motion.v_east, motion.v_north),
        )
        self._reset_settling()
        self._t_state = now
        self._delta_star = None
        self._v_end = (motion.v_east, motion.v_north)
        self._start_ns = now
        self._integrated_s = 0.0

    # -- the tick ------------------------------------------------------------------------------
    def tick(self, now_ns: int) -> SensorTick:
        """Advance the compass to ``now_ns`` (the clock) and return what it shows then, and the status
        when diagnostics are due."""
        now = int(now_ns)
        if self._last_tick is not None and now < self._last_tick:
            self._clock_jumped_back(now)
        fresh = self._fresh(now) and self._held is not None and self._fix is not None
        state_time = now - self.delay_ns
        step_problem = ""
        heading: HeadingOutput | None = None
        self._restart_after_gap(now, state_time, fresh)
        try:
            if self._stepper is None:
                if fresh and self._window_filled(state_time):
                    self._start(state_time)
            else:
                assert self._t_state is not None
                if state_time - self._t_state >= self._step_period_ns:
                    step_problem = self._integrate(state_time, fresh)
                if self._shadow is not None and not step_problem:
                    step_problem = (
                        f"{(self._t_state - self._shadow.t) / NS:.1f} s of it on extrapolated motion, "
                        "re-integrating as the late inputs arrive"
                    )
        except (ParameterError, ArithmeticError, ValueError) as error:  # never out of the tick
            self._stepper = None
            self._shadow = None
            self.latest = None
            self._event(now, f"integration stopped: {error}; restarting from the next valid inputs")
        if self._stepper is not None:
            if self._last_output_ns is None or state_time > self._last_output_ns:
                heading = self._output(state_time, now, fresh, step_problem)
                self.latest = heading
                self._last_output_ns = state_time
        else:
            self.state = STATE_INVALID
            self.message = self._waiting_message(now)
        self._last_tick = now
        status = None
        if self._last_diag is None or now - self._last_diag >= DIAGNOSTICS_PERIOD_NS:
            self._last_diag = now
            status = self.status(now)
        return SensorTick(heading, status)

    def _restart_after_gap(self, now: int, state_time: int, fresh: bool) -> None:
        """The gap rule. The simulated gyrosphere integrates the ship's motion; without inputs it can only
        hold the last one, and its error grows unseen (for ever in the undamped compass). So after inputs
        stale for longer than ``gap_restart_s``, or a forward clock jump of more than :data:`MAX_TICK_S`
        (integrated only over its last hour), the integration restarts from the configured start once the
        inputs are back; the outputs are absent (state ``invalid``, "filling the window") until it has, and
        the diagnostics say why. Shorter gaps are integrated on the held motion, outputs flagged stale."""
        if self._stepper is None:
            self._stale_since = None
            return
        if not fresh:
            if self._stale_since is None:
                self._stale_since = now
            return
        gap_s = 0.0 if self._stale_since is None else (now - self._stale_since) / NS
        self._stale_since = None
        jump_s = 0.0 if self._t_state is None else (state_time - self._t_state) / NS
        if gap_s > self.config.gap_restart_s or jump_s > MAX_TICK_S:
            what = (
                f"inputs stale for {gap_s:.1f} s"
                if gap_s > self.config.gap_restart_s
                else (f"the clock jumped {jump_s:.1f} s ahead")
            )
            self._stepper = None
            self._shadow = None
            self.latest = None
            self._restarts += 1
            self._event(
                now,
                f"{what} (more than {'gap_restart_s' if gap_s else 'an hour'}): the state integrated on "
                "held motion carries an unknown error; integration restarted from the "
                f"{self.config.start} start",
            )

    def _pieces(self, t0: int, t1: int) -> list[tuple[int, int]]:
        """The pieces (≤ MOTION_STEP_S, at most MAX_MOTION_PIECES) of the step from t0 to t1 (the last
        MAX_TICK_S of it) [ns]."""
        dt = t1 - t0
        span = min(dt, int(MAX_TICK_S * NS))
        n = min(MAX_MOTION_PIECES, max(1, math.ceil(span / (MOTION_STEP_S * NS) - 1e-9)))
        begin = t1 - span if span < dt else t0
        return [(begin + span * k // n, begin + span * (k + 1) // n) for k in range(n)]

    def _step_motion(
        self, t0: int, t1: int, fresh: bool, v_start: tuple[float, float] | None = None
    ) -> tuple[list[tuple[float, MotionInput]], str]:
        """The pieces of the step t0 -> t1 as (length [s], motion), and why the inputs did not support some
        piece's motion ("" if they did). Fresh inputs: each piece on the chord of the fitted velocity, its
        mean velocity and the acceleration Δv/Δt, so that the accelerations integrate to the velocity change
        (a fit's own slope does not: on irregular 1 Hz GNSS its integral drifted 6–8 m/s from the fitted
        velocity over the Lake Geneva log, which the undamped compass keeps as ballistic error); stale: the
        held motion at the midpoint. ``v_start``: the velocity the integration has reached at t0, where the
        first chord starts and which a stale span holds (with zero acceleration), so that no velocity change,
        across a gap or into one, escapes the integration; None: the fit at t0 (stale: the newest sample)."""
        pieces: list[tuple[float, MotionInput]] = []
        problem = ""
        for a, b in self._pieces(t0, t1):
            if not fresh:
                motion, _, piece_problem = self._motion(a + (b - a) // 2, fresh, as_of=t1)
                if v_start is not None:  # held where the integration had got to, not the raw newest sample
                    motion = MotionInput(motion.latitude, v_start[0], v_start[1])
            else:
                end, _, piece_problem = self._motion(b, fresh, as_of=t1)
                if v_start is None:
                    start, _, start_problem = self._motion(a, fresh, as_of=t1)
                    v_start, piece_problem = (start.v_east, start.v_north), piece_problem or start_problem
                dt, v_north = (b - a) / NS, 0.5 * (v_start[1] + end.v_north)
                motion = MotionInput(
                    end.latitude - v_north * dt / 2 / self.params.earth.radius,
                    0.5 * (v_start[0] + end.v_east),
                    v_north,
                    (end.v_east - v_start[0]) / dt,
                    (end.v_north - v_start[1]) / dt,
                )
            problem = problem or piece_problem
            pieces.append(((b - a) / NS, motion))
            v_start = _piece_end(pieces[-1])
        return pieces, problem

    @staticmethod
    def _run(stepper: RealTimeStepper, pieces: list[tuple[float, MotionInput]]) -> float:
        for dt, motion in pieces:
            stepper.step(dt, motion)
        return sum(dt for dt, _ in pieces)

    def _integrate(self, state_time: int, fresh: bool) -> str:
        """Step the compass from its state time to ``state_time`` (at most :data:`MAX_TICK_S`), in pieces
        of at most :data:`MOTION_STEP_S`, each on the motion at its midpoint; keep or advance the shadow.
        Returns why the inputs did not support the motion of some piece ("" if they did)."""
        assert self._stepper is not None and self._t_state is not None
        if state_time <= self._t_state:
            return ""
        pieces, problem = self._step_motion(self._t_state, state_time, fresh, self._v_end)
        if problem and self._shadow is None:
            self._shadow = _Shadow(
                copy.deepcopy(self._stepper),
                self._t_state,
                self._integrated_s,
                deque(),
                self._t_state,
                v_end=self._v_end,
            )
        self._integrated_s += self._run(self._stepper, pieces)
        self._t_state = state_time
        self._v_end = _piece_end(pieces[-1]) if pieces else self._v_end
        if self._shadow is not None:
            self._shadow.steps.append(_Step(state_time, fresh, problem, pieces))
            self._advance_shadow(state_time)
        return problem

    def _advance_shadow(self, state_time: int) -> None:
        """Integrate the shadow over the steps whose inputs are in now; once it has caught up, it replaces
        the tentative state. Every step is redone from the velocity the shadow has reached; one the inputs
        did not support when it was taken (and were fresh) waits while the samples for it may still come
        (none yet past its windows)."""
        shadow = self._shadow
        assert shadow is not None
        if state_time - shadow.t > int(CATCH_UP_S * NS):
            self._shadow = None
            self._abandoned += 1
            self._event(
                state_time + self.delay_ns,
                f"late inputs not in after {CATCH_UP_S:g} s: the integration since "
                f"{shadow.since / NS:.3f} s stays on the extrapolated motion",
            )
            return
        half = int(self.config.accel_window_s * NS) // 2
        newest = self.estimator.newest_ns
        newest_clock = None if newest is None else newest + self._offset(self._vel_base)
        while shadow.steps:
            step = shadow.steps[0]
            # Every step is redone, not only those whose inputs were missing: a chord starts from the
            # velocity the integration has reached (see _step_motion), which the redone steps have changed.
            pieces, problem = self._step_motion(shadow.t, step.end, step.fresh, shadow.v_end)
            if step.problem and step.fresh and problem:
                if newest_clock is None or newest_clock < step.end + half:
                    return  # its samples may still come
                shadow.without_inputs += 1  # a gap: the best estimate there is
            shadow.integrated_s += self._run(shadow.stepper, pieces)
            shadow.t = step.end
            shadow.v_end = _piece_end(pieces[-1]) if pieces else shadow.v_end
            shadow.steps.popleft()
        self._stepper, self._integrated_s = shadow.stepper, shadow.integrated_s
        self._v_end = shadow.v_end
        self._shadow = None
        self._reintegrations += 1
        gap = f" ({shadow.without_inputs} steps without their samples)" if shadow.without_inputs else ""
        self._event(
            state_time + self.delay_ns,
            f"re-integrated {(state_time - shadow.since) / NS:.1f} s from {shadow.since / NS:.3f} s on the "
            f"late inputs{gap}",
        )

    def _window_filled(self, state_time: int) -> bool:
        """True when the velocity fit at ``state_time`` is ready and its window is covered by samples on
        both sides: the start state then gets a consistent velocity and acceleration (an estimate
        extrapolated before the first sample would leave a lasting, undamped heading error)."""
        oldest = self.estimator.oldest_ns
        half = int(self.config.accel_window_s * NS) // 2
        if oldest is None or oldest + self._offset(self._vel_base) > state_time - half:
            return False
        _, est, problem = self._motion(state_time, True)
        return est.ready and not problem

    def _waiting_message(self, now: int) -> str:
        parts = []
        if self._fix is None:
            parts.append("no valid fix yet")
        if self._held is None:
            parts.append(f"no valid {self.config.velocity_source} yet")
        if not parts and self._fresh(now):
            parts.append(f"filling the {self.config.accel_window_s:g} s velocity fit window")
        if not parts:
            parts.append("inputs stale")
        reasons = [f"{k}: {v[1]}" for k, v in sorted(self._last_reject.items()) if now - v[0] <= 10 * NS]
        text = "waiting: " + ", ".join(parts)
        if self._recent_event(now):
            text += f"; {self._last_event}"
        return text + (f"; rejected {'; '.join(reasons)}" if reasons else "")

    def _torque_variance(self, latitude: float) -> float:
        """var x1 [rad²] built up by the random torque M_z by (6.9) (fixed-foundation theory)."""
        s_mz = self.config.torque_psd[2]
        if s_mz <= 0.0:
            return 0.0
        if self._ff_cache is None or abs(self._ff_cache[0] - latitude) > 1e-4:
            self._ff_cache = (latitude, fixed_foundation(latitude, self.params))
        return float(self._ff_cache[1].variance(self._integrated_s, s_mz, self.params)[0, 0])

    def static_variance(self, latitude: float) -> float:
        """(heading_accuracy_deg · sec φ)² in rad²."""
        return (math.radians(self.config.heading_accuracy_deg) / math.cos(latitude)) ** 2

    def _output(self, t: int, now: int, fresh: bool, step_problem: str = "") -> HeadingOutput:
        """The compass reading for the tick at clock time ``now`` from the state at state time t.

        ``output_time: present`` (default): for, and stamped, ``now``: the state predicted from its own
        time (at most :data:`STEP_PERIOD_S` before t) to now (:meth:`_predict`), the ship's heading
        from the newest input carried forward by its rate.
        ``state``: for, and stamped, t. Whether the inputs support it is judged at t (the authoritative
        state): ``step_problem`` says why the motion of the step to t was not supported ("" if it was).
        """
        assert self._stepper is not None and self._t_state is not None
        present = self.config.output_time == OUTPUT_PRESENT and now > t
        if (
            present
            and fresh
            and self._t_state < t
            and self._v_end is not None
            and self._delta_star is not None
        ):
            # between steps: the prediction starts from the state (up to STEP_PERIOD_S behind t) and its
            # velocity; the fit at t only says whether the inputs support the output
            ready, problem = self._support(t)
            assert self._fix is not None
            v_east, v_north = self._v_end
            start = MotionInput(self._latitude(t, self._fix_for(t), v_north, fresh), v_east, v_north)
            motion = start
        else:
            motion, est, problem = self._motion(t, fresh)
            ready = est.ready
            start = motion
            if present and fresh and self._v_end is not None and self._t_state < t:
                start = MotionInput(motion.latitude, self._v_end[0], self._v_end[1])
        if step_problem and not problem:
            problem = f"step integrated on unsupported motion: {step_problem}"
        if present:
            stamp = now
            if self._t_state == t or self._delta_star is None:  # δ* of the state, as it advances
                self._delta_star = equilibrium(motion, self.params).delta_star
            delta_star = self._delta_star
            state, motion_out, alpha_rate = self._predict(
                self._stepper.state, start, self._t_state, now, fresh
            )
            alpha_star = velocity_deviation(motion_out, self.params)  # (3.3) at the present
        else:
            eq = equilibrium(motion, self.params)
            stamp, state, motion_out, alpha_star = t, self._stepper.state, motion, eq.alpha_star
            delta_star = eq.delta_star
            alpha_rate = self._alpha_rate(state, motion_out)
        alpha, beta, gamma, delta = state[:4]
        psi, psi_rate = self._true_heading(stamp, motion_out, fresh)
        indicated = (psi + alpha) % TWO_PI
        indicated_rate = psi_rate + alpha_rate
        mode = self.config.correction
        correction, correction_rate = 0.0, 0.0
        if mode == "auto" and fresh:
            correction, correction_rate = alpha_star, velocity_deviation_rate(motion_out, self.params)
        elif mode == "manual":
            correction, correction_rate = manual_correction(
                indicated,
                indicated_rate,
                self.config.manual_speed_mps,
                math.radians(self.config.manual_latitude_deg),
                self.params,
            )
        heading = (indicated - correction) % TWO_PI
        x1 = wrap_angle(alpha - alpha_star)
        latitude = motion_out.latitude
        damped = self.params.damping is not None
        if damped and fresh and not problem and stamp > self._settled_until:
            self._settling.update(stamp / NS, x1)
            self._settled_until = stamp
        settled = damped and self._settling.settled
        accuracy = math.radians(self.config.heading_accuracy_deg) / math.cos(latitude)
        self._problem = problem if fresh else ""
        if not fresh:
            self.state = STATE_INVALID if self._recent_rejection(now) else STATE_STALE
            variance = UNKNOWN_VARIANCE
        elif problem:
            self.state = STATE_DEGRADED
            variance = UNKNOWN_VARIANCE
            self._unsupported += 1
        else:
            variance = self.static_variance(latitude) + self._torque_variance(latitude)
            if damped and not settled:
                variance += x1 * x1  # not settled yet: the error from the settle point counts
            if self._recent_rejection(now) or not ready:
                self.state = STATE_DEGRADED
            elif (damped and not settled) or (not damped and abs(x1) > accuracy):
                self.state = STATE_SETTLING
            else:
                self.state = STATE_SETTLED
        self.message = self._state_message(now, fresh, ready)
        return HeadingOutput(  # positional (a NamedTuple builds faster so), in the order of its fields
            stamp,  # stamp_ns
            heading,
            indicated_rate - correction_rate,  # rate_of_turn
            psi,  # true_heading
            psi_rate,  # true_rate
            variance,
            fresh,  # valid
            wrap_angle(alpha),
            beta,
            gamma,
            delta,
            alpha_star,
            delta_star,
            x1,
            wrap_angle(heading - psi),  # total_deviation
            correction,
            latitude,
            self.state,
            fresh and not problem,  # supported
            t,  # state_time_ns
            state[4] if len(state) == 6 else 0.0,  # b_ns
            state[5] if len(state) == 6 else 0.0,  # b_ew
            self._stepper.valve_open,
            settled,
        )

    def _alpha_rate(self, state: tuple[float, ...], motion: MotionInput) -> float:
        """α' [rad/s] of the state under the motion: (1.25), or the damped rates with the valve as it is."""
        assert self._stepper is not None
        if self._stepper.damping is None:
            return rates((state[0], state[1], state[2], state[3]), motion, self.constants)[0]
        valve = 1.0 if self._stepper.valve_open else 0.0
        return damped_rates(state, motion, self.constants, self._stepper.damping, valve)[0]

    def _present_motion(self, motion: MotionInput, now: int, fresh: bool) -> tuple[MotionInput, int | None]:
        """The ship's motion at clock time ``now`` from the inputs, and the clock time of the newest
        velocity sample at or before ``now`` (None when the motion is held).

        Velocity: beyond the newest sample, that sample carried forward by the acceleration of the fit
        over the last window (evaluated at its end), over at most ``input_timeout_s``; with samples
        after ``now`` already in (a tick catching up behind the clock), the raw samples on either side
        interpolated (the acceleration from the centred fit).
        Latitude: the newest fix at or before ``now`` carried by φ' = v_N/R. Stale inputs (or no fit
        yet): the state-time motion, held.
        """
        newest = self.estimator.newest_ns
        if not fresh or newest is None or self._held is None or self._fix is None:
            return motion, None
        offset = self._offset(self._vel_base)
        target = now - offset
        timeout = self.config.input_timeout_s
        if target < newest:  # later samples are in (a tick catching up): interpolate the raw samples
            est = self.estimator.estimate_at(target)
            if est is None or not est.ready:
                return motion, None
            a_east, a_north = est.a_east, est.a_north
            around = self.estimator.samples_around(target)
            if around is None:
                return motion, None
            (t0, ve0, vn0), (t1, ve1, vn1) = around
            f = (target - t0) / (t1 - t0) if t1 > t0 else 1.0
            v_east, v_north = ve0 + f * (ve1 - ve0), vn0 + f * (vn1 - vn0)
            newest_clock = t0 + offset
        else:
            end = self.estimator.estimate_at(newest + 1)  # the fit over the last whole window, at its end
            if end is None or not end.ready:
                return motion, None
            newest_clock = newest + offset
            age = min((now - newest_clock) / NS, timeout)
            _, v_east, v_north = self._held  # the newest sample itself: exact at a kink, unlike a fit
            a_east, a_north = end.a_east, end.a_north
            v_east += a_east * age
            v_north += a_north * age
        fix = self._fix_for(now - self.delay_ns)
        tau_fix = min((now - self._offset(self._fix_base) - fix.stamp_ns) / NS, timeout)
        limit = self.params.latitude_limit - 1e-9
        latitude = min(max(fix.latitude + v_north * tau_fix / self.params.earth.radius, -limit), limit)
        return MotionInput(latitude, v_east, v_north, a_east, a_north), newest_clock

    def _predict(
        self, state: tuple[float, ...], motion: MotionInput, t: int, now: int, fresh: bool
    ) -> tuple[tuple[float, ...], MotionInput, float]:
        """A throw-away prediction of the state from state time t to clock time ``now`` (without random
        torque; the midpoint rule per piece), the motion at ``now`` and α' there [rad/s].

        The velocity runs piecewise linearly through the state time's fitted velocity, the raw samples
        after it (at most one node per :data:`PREDICT_PIECE_S`) and the present velocity
        (:meth:`_present_motion`); each piece is integrated on its chord: the acceleration Δv/Δt and the
        velocity at its midpoint. The compass reacts to the velocity change over the span (its
        acceleration integrated), which the chords carry exactly, whatever the fit's lag at a turn's
        start. Stale inputs: the held motion. One chord in one step (the usual case) is computed by the
        compiled kernel when it is built (:mod:`~gyrocompass_sim.core.present`; the same numbers to
        rounding), else here.
        """
        present, newest_clock = self._present_motion(motion, now, fresh)
        nodes: list[tuple[int, float, float]] = [(t, motion.v_east, motion.v_north)]
        min_gap = int(PREDICT_PIECE_S * NS)
        if newest_clock is not None and now - t >= min_gap + min_gap // 2:  # else no sample can be a node
            offset = self._offset(self._vel_base)
            for stamp, v_east, v_north in self.estimator.samples_after(t - offset):
                clock = stamp + offset
                if clock > newest_clock:
                    break  # samples after the present (a tick catching up): the present node stands for them
                if clock - nodes[-1][0] >= min_gap and now - clock >= min_gap // 2:
                    nodes.append((clock, v_east, v_north))
        nodes.append((now, present.v_east, present.v_north))
        c = self.constants
        radius = self.params.earth.radius
        assert self._stepper is not None
        dc = self._stepper.damping
        valve = 1.0 if self._stepper.valve_open else 0.0
        y = tuple(state)
        if len(nodes) == 2 and newest_clock is not None and self._kernel is not None:
            dt = (nodes[1][0] - nodes[0][0]) / NS
            if 0.0 < dt <= self.config.max_step_s:
                p = present
                y, rate = self._kernel.step(
                    y,
                    self._stepper.valve_open,
                    dt,
                    _chord(nodes[0], nodes[1], present.latitude, now, radius),
                    (p.latitude, p.v_east, p.v_north, p.a_east, p.a_north),
                )
                return y, present, rate
        for start, end in zip(nodes[:-1], nodes[1:], strict=True):
            dt = (end[0] - start[0]) / NS
            if dt <= 0.0:
                continue
            if newest_clock is None:
                piece = motion
            else:
                piece = MotionInput(*_chord(start, end, present.latitude, now, radius))
            frame = frame_of(piece, c)
            substeps = max(1, math.ceil(dt / self.config.max_step_s - 1e-9))
            h = dt / substeps
            for _ in range(substeps):  # the midpoint rule: the compass modes are slow (15-103 min)
                y = _midpoint(y, frame, h, c, dc, valve)
        return y, present, self._alpha_rate(y, present)

    def _recent_rejection(self, now: int) -> bool:
        """The newest message of some input was rejected within the timeout."""
        if not self._last_reject:
            return False
        timeout = self.config.input_timeout_s * NS
        valid_rx = {INPUT_FIX: self._fix_rx, INPUT_VEL: self._vel_rx, INPUT_ODOM: self._vel_rx}
        for source, (rx, _) in self._last_reject.items():
            last_valid = valid_rx[source]
            if now - rx <= timeout and (last_valid is None or rx >= last_valid):
                return True
        return False

    def _state_message(self, now: int, fresh: bool, fit_ready: bool) -> str:
        parts = []
        if not fresh:
            parts.append(
                f"inputs older than {self.config.input_timeout_s:g} s: integrating on the last valid motion"
            )
            if self.config.correction == "auto":
                parts.append("auto correction fell back to the uncorrected (indicated) heading")
        if self._problem:
            parts.append(f"heading not supported by the inputs (variance unknown): {self._problem}")
        elif not fit_ready:
            parts.append("acceleration estimator filling its window (acceleration taken as zero)")
        for source, (rx, reason) in sorted(self._last_reject.items()):
            if now - rx <= self.config.input_timeout_s * NS:
                parts.append(f"rejected {source}: {reason}")
        if self._recent_event(now):
            parts.append(self._last_event)
        return "; ".join(parts) if parts else self.state

    # -- status ------------------------------------------------------------------------------
    def status(self, now: int) -> SensorStatus:
        """The sensor's status at clock time ``now`` (what the diagnostics show)."""

        def age(rx: int | None) -> float | None:
            return None if rx is None else max(0, now - rx) / NS

        est = self.estimator.estimate_at(now - self.delay_ns - self._offset(self._vel_base))
        out = self.latest if self._stepper is not None else None
        correction_active = self.config.correction
        if self.config.correction == "auto" and (out is None or not out.valid):
            correction_active = "off (auto fallback: no valid inputs)"
        source = self.config.velocity_source
        message = f"{self.state}: {self.message}" if self.message != self.state else self.state
        reintegrating = 0.0
        if self._shadow is not None and self._t_state is not None:
            reintegrating = (self._t_state - self._shadow.t) / NS
        return SensorStatus(
            stamp_ns=now,
            name=self.name,
            compass=self.params.name,
            level=LEVELS[self.state],
            state=self.state,
            message=message,
            correction=self.config.correction,
            correction_active=correction_active,
            epsilon=self.params.epsilon,
            start=self.config.start,
            start_heading_error_deg=self.config.start_heading_error_deg,
            velocity_source=source,
            fix_age_s=age(self._fix_rx),
            velocity_age_s=age(self._vel_rx),
            input_timeout_s=self.config.input_timeout_s,
            accel_ready=bool(est and est.ready),
            accel_samples=est.samples if est else 0,
            accel_window_s=self.config.accel_window_s,
            accel_fit_order=self.config.accel_fit_order,
            output_time=self.config.output_time,
            output_delay_s=self.delay_ns / NS,
            input_lag_s=self.input_lag_s(now - self.delay_ns),
            velocity_stamp_offset_s=self._offset(self._vel_base) / NS,
            fix_stamp_offset_s=self._offset(self._fix_base) / NS,
            unsupported_outputs=self._unsupported,
            reintegrating_s=reintegrating,
            reintegrations=self._reintegrations,
            reintegrations_abandoned=self._abandoned,
            estimator_resets=self.estimator.resets,
            out_of_order_dropped=self._out_of_order,
            clock_jumps_back=self._clock_jumps,
            rejected_fix=self._rejected[INPUT_FIX],
            rejected_velocity=self._rejected[source],
            integration_time_s=self._integrated_s,
            started_at_s=None if self._start_ns is None else self._start_ns / NS,
            integration_restarts=self._restarts,
            damping="none" if self.params.damping is None else self.config.damping,
            damping_k_ns=0.0 if self.params.damping is None else self.params.damping.k_ns,
            damping_k_ew=0.0 if self.params.damping is None else self.params.damping.k_ew,
            damping_tau_s=0.0 if self.params.damping is None else self.params.damping.tau,
            damping_k_t=0.0 if self.params.damping is None else self.params.damping.k_t,
            damping_driver="" if self.params.damping is None else self.params.damping.driver,
            valve=self.config.valve,
            settle_time_s=self._settling.settle_time,
            output=out,
        )
