"""Settling after ISO 22090-1 §3.10–3.11 (DAMPING.md D4), on a heading-error time series.

- **Settled** (§3.10): three readings taken at intervals of 30 min lie within a band of 0.7°. Readings are
  taken of the heading error (indicated − true heading) on a 30-min grid from switch-on, the reading at
  switch-on included; the settling time is the time of the third reading of the first triple with
  max − min ≤ 0.7°.
- **Settle-point heading** (§3.11): the mean of 10 readings at 20-min intervals after settling; here the
  readings at settle time + 20, 40, ..., 200 min. The settle-point error is its difference from true
  heading, i.e. the mean of those heading errors.
- **Envelope settling time** (beside the ISO rule, independent of the grid's phase): the earliest sample
  time T after which the whole series stays within a band of the same width (max − min over [T, end]
  ≤ 0.7°), counted only if at least one reading triple's span (60 min) of series follows T.

Angles in radians; times in seconds from switch-on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .integrate import SimulationResult, simulate
from .params import CompassParameters, ParameterError, check_range

ISO_BAND = math.radians(0.7)
"""Width of the settling band of ISO 22090-1 §3.10 [rad]."""
ISO_READING_INTERVAL = 1800.0
"""Interval of the settling readings [s] (§3.10)."""
ISO_SETTLE_POINT_INTERVAL = 1200.0
"""Interval of the settle-point readings [s] (§3.11)."""
ISO_SETTLE_POINT_COUNT = 10
"""Number of settle-point readings (§3.11)."""


@dataclass(frozen=True)
class SettlingResult:
    """The outcome of :func:`iso_settling` (SI, radians).

    Attributes:
        settle_time: ISO settling time [s], None if no triple within the band in the series.
        envelope_settle_time: the continuous-envelope time [s] (module docstring), or None.
        settle_point_error: mean of the settle-point readings [rad], None if not settled or the series
            ends before the tenth reading.
        reading_times, readings: the 30-min readings used [s], [rad].
        settle_point_times, settle_point_readings: the 20-min readings after settling [s], [rad].
        reason: why a value is None ("" if none is).
        triple_span: max − min of the settling triple [rad] (None if not settled): a triple just inside
            the band moves by one reading with the grid's phase (DAMPING.md D4).
    """

    settle_time: float | None
    envelope_settle_time: float | None
    settle_point_error: float | None
    reading_times: np.ndarray
    readings: np.ndarray
    settle_point_times: np.ndarray = field(default_factory=lambda: np.empty(0))
    settle_point_readings: np.ndarray = field(default_factory=lambda: np.empty(0))
    reason: str = ""
    triple_span: float | None = None


def _sample(t: np.ndarray, error: np.ndarray, at: np.ndarray) -> np.ndarray:
    return np.interp(at, t, error)


def iso_settling(
    t: np.ndarray,
    heading_error: np.ndarray,
    *,
    band: float = ISO_BAND,
    reading_interval: float = ISO_READING_INTERVAL,
    settle_point_interval: float = ISO_SETTLE_POINT_INTERVAL,
    settle_point_count: int = ISO_SETTLE_POINT_COUNT,
) -> SettlingResult:
    """Settling time, settle-point error and envelope time of a heading-error series (module docstring).

    ``t`` [s] strictly increasing from switch-on (t[0] is the switch-on); ``heading_error`` [rad] (it is
    unwrapped first, so a series crossing ±180° is handled). Readings between samples are interpolated
    linearly.
    """
    t = np.asarray(t, dtype=float)
    error = np.unwrap(np.asarray(heading_error, dtype=float))
    if t.ndim != 1 or t.shape != error.shape or t.size < 2:
        raise ParameterError("t and heading_error must be 1-D arrays of the same length ≥ 2")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(error)) and np.all(np.diff(t) > 0)):
        raise ParameterError("t must be finite and strictly increasing, heading_error finite")
    check_range("band", band, 0.0, None, low_open=True, unit=" rad")
    check_range("reading_interval", reading_interval, 0.0, None, low_open=True, unit=" s")
    start, end = t[0], t[-1]
    n_read = int(math.floor((end - start) / reading_interval + 1e-9)) + 1
    reading_times = start + reading_interval * np.arange(n_read)
    readings = _sample(t, error, reading_times)
    reasons = []
    settle_time = None
    span = None
    for i in range(n_read - 2):
        triple = readings[i : i + 3]
        if triple.max() - triple.min() <= band:
            settle_time = float(reading_times[i + 2] - start)
            span = float(triple.max() - triple.min())
            break
    if settle_time is None:
        reasons.append(
            f"no three successive {reading_interval / 60:g}-min readings within {math.degrees(band):g}° "
            f"in {(end - start) / 3600:g} h"
        )
    # Continuous envelope: range of the series over [T, end] from reverse running max/min.
    run_max = np.maximum.accumulate(error[::-1])[::-1]
    run_min = np.minimum.accumulate(error[::-1])[::-1]
    inside = (run_max - run_min <= band) & (t <= end - 2 * reading_interval)
    envelope = None
    if inside.any():
        first = int(np.argmax(inside))
        # The band must hold from `first` on: `inside` is monotone except for the tail cut-off.
        envelope = float(t[first] - start)
    else:
        reasons.append(f"the series does not stay within {math.degrees(band):g}° for the last hour")
    sp_error = None
    sp_times = np.empty(0)
    sp_readings = np.empty(0)
    if settle_time is not None:
        sp_times = start + settle_time + settle_point_interval * np.arange(1, settle_point_count + 1)
        if sp_times[-1] <= end + 1e-9:
            sp_readings = _sample(t, error, sp_times)
            sp_error = float(np.mean(sp_readings))
        else:
            reasons.append(
                f"the series ends before the {settle_point_count} settle-point readings "
                f"(needs {(sp_times[-1] - start) / 3600:g} h)"
            )
            sp_times = np.empty(0)
    return SettlingResult(
        settle_time, envelope, sp_error, reading_times - start, readings, sp_times - start if sp_times.size
        else sp_times, sp_readings, "; ".join(reasons), span,
    )  # fmt: skip


def switch_on(
    params: CompassParameters,
    latitude: float,
    initial_error: float,
    duration: float,
    output_interval: float = 60.0,
    *,
    max_step: float = 2.0,
) -> SimulationResult:
    """A switch-on at rest (DAMPING.md D4): β = γ = 0, δ = δ*, α = α* + ``initial_error`` [rad], the oil at
    rest (b = θ of that state), on a fixed foundation at latitude φ [rad], nonlinear model, RK4."""
    from .motion import SteadyCourse

    return simulate(
        params,
        SteadyCourse(0.0, 0.0),
        latitude,
        duration,
        output_interval,
        fixed_latitude=True,
        max_step=max_step,
        initial_heading_error=initial_error,
    )


class LiveSettling:
    """The ISO 22090-1 §3.10 rule measured live (a node's diagnostics): feed (t, heading error) samples in
    time order; a reading is taken every ``reading_interval`` from the first sample (linear interpolation
    between the samples around each reading time), and :attr:`settled` turns True at the third reading of
    the first triple within ``band``. Same rule as :func:`iso_settling` on the whole series.
    """

    def __init__(self, band: float = ISO_BAND, reading_interval: float = ISO_READING_INTERVAL) -> None:
        self.band = check_range("band", band, 0.0, None, low_open=True, unit=" rad")
        self.interval = check_range("reading_interval", reading_interval, 0.0, None, low_open=True, unit=" s")
        self.start: float | None = None
        self.readings: list[float] = []
        self.settle_time: float | None = None
        self._last: tuple[float, float] | None = None

    @property
    def settled(self) -> bool:
        """True once three successive readings lie within the band."""
        return self.settle_time is not None

    def update(self, t: float, heading_error: float) -> bool:
        """Add a sample at time t [s] with heading error [rad]; returns :attr:`settled`."""
        if self._last is not None and t <= self._last[0]:
            raise ParameterError(f"t = {t!r} s is not after the previous sample {self._last[0]!r} s")
        if self._last is not None:  # unwrap against the previous sample
            heading_error = self._last[1] + math.remainder(heading_error - self._last[1], 2 * math.pi)
        if self.start is None:
            self.start = t
            self.readings.append(heading_error)
        else:
            assert self._last is not None
            t0, e0 = self._last
            while self.start + len(self.readings) * self.interval <= t:
                at = self.start + len(self.readings) * self.interval
                self.readings.append(e0 + (heading_error - e0) * (at - t0) / (t - t0))
                last3 = self.readings[-3:]
                if self.settle_time is None and len(last3) == 3 and max(last3) - min(last3) <= self.band:
                    self.settle_time = at - self.start
        self._last = (t, heading_error)
        return self.settled
