"""Robust acceleration of the ship from its velocity stream (PHYSICS.md §3).

Raw differences of noisy GNSS velocity inject false accelerations, and the compass reacts to the
acceleration directly through W (1.14). Worse, any causal derivative lags the velocity, and a
compass fed the current velocity with a lagged acceleration sees an inconsistent motion: at the
start of a turn (0.26 m/s² in the paper's circulation) a 2 s lag acts like a 0.5 m/s velocity kick
and leaves a lasting ballistic error of ~7 arcmin at 60°. Hence:

:class:`AccelerationEstimator` fits a local least-squares polynomial (``order`` 2 by default, or 1)
to the velocity samples (v_E, v_N) of the last ``window_s`` seconds of *header stamps* (a
Savitzky–Golay filter for irregular sampling) **centred on the stamp where it is evaluated**, and
velocity **and** acceleration come from the same fit. The pipeline evaluates it half a window
back, i.e. with a fixed **delay of window/2** (2 s for the default 4 s window): the compass state
and every output are computed for, and stamped with, that earlier instant, so velocity and
acceleration stay consistent, and the result depends only on the samples' stamps and values, not
on when they were delivered (bursts, duplicates and latency below the delay change nothing).

Filter figures (T = window, N samples in it, white velocity noise σ_v):

- centre derivative, order 1 or 2 (identical for a symmetric window): exact for constant jerk;
  σ_a ≈ σ_v·sqrt(12/(N·T²)) — σ_v = 0.05 m/s at 10 Hz, T = 4 s: σ_a ≈ 0.007 m/s² (raw
  differences: 0.7 m/s²). Gain of the derivative for a sinusoid: H = 3(sin x − x cos x)/x³ with
  x = ωT/2, −3 dB at ω ≈ 3.6/T (0.9 rad/s for T = 4 s), far above the compass modes (15–84 min).
- centre value: order 2 is exact for a quadratic velocity (σ_v,fit ≈ 1.5 σ_v/sqrt(N));
  order 1 is biased by v''·T²/24 in a turn (3 mm/s for the paper's circulation).
- a kink in velocity (a turn starting) is rounded over one window; the heading (course over
  ground) is then off by up to ~0.2° for about T, with no lasting ballistic error.

Robustness:

- non-finite samples are refused (:meth:`AccelerationEstimator.add` returns ``"rejected"``);
- a repeated stamp replaces the previous sample (``"duplicate"``); bursts with true stamps are
  harmless because the fit is in stamp time, not in arrival order;
- a stamp older than the newest by at most ``jump_back_s`` is dropped (``"out_of_order"``); a larger
  backward jump (a looping bag, a reset sim clock) clears the window (``"reset"``);
- samples older than ``keep_s`` (default two windows) before the newest fall out (the pipeline keeps
  more, so that ticks catching up behind the clock still find their windows).
- **Minimum samples** (irregular ~1 Hz GNSS, e.g. RMC at 0.87 Hz: a 4 s window then holds 3 samples, too
  few for order 2): a window holding fewer than ``order + 2`` samples is widened into the past, one
  older sample at a time, by at most half a window (never into the future: those samples may not have
  arrived when the tick needs the fit, so the result would depend on delivery); if it then holds only
  3 samples it is fitted with order 1 (value and slope with one redundant sample). A stamp between two
  samples more than ``max_gap_s`` apart (a gap in the input; the sensor passes ``input_timeout_s``) is
  not ``ready``, however many samples the window holds: the motion there is not observed.
- A window that still holds fewer than 3 samples (``order + 2`` for order 1), or spans less than a
  quarter of the window (start, after a gap or a reset), is not ``ready``: the nearest sample's velocity
  with zero acceleration.
- beyond the newest sample (inputs late or missing) the fit over the last window is continued
  along its tangent line (the pipeline does so for at most ``input_timeout_s``).
"""

from __future__ import annotations

import bisect
import math
from collections import deque
from typing import NamedTuple

from ..core.params import ParameterError, check_range

NS = 1_000_000_000


class VelocityEstimate(NamedTuple):
    """Velocity and acceleration (ENU, SI) estimated at one stamp (an immutable record, built per fit).

    Attributes:
        stamp_ns: where it applies [ns]. v_east, v_north [m/s]; a_east, a_north [m/s²].
        ready: from a fit with enough samples (else the nearest sample, zero acceleration).
        centred: from the window centred on the stamp (else continued from the newest window).
        samples: samples used.
        order: polynomial order of the fit (lowered to 1 for a window of 3 samples; 0: no fit).
    """

    stamp_ns: int
    v_east: float
    v_north: float
    a_east: float
    a_north: float
    ready: bool
    centred: bool
    samples: int
    order: int = 0


class AccelerationEstimator:
    """Centred local least-squares (Savitzky–Golay-like) velocity fit in stamp time."""

    def __init__(
        self,
        window_s: float = 4.0,
        order: int = 2,
        jump_back_s: float = 1.0,
        max_samples: int = 8192,
        keep_s: float | None = None,
        max_gap_s: float | None = None,
    ) -> None:
        self.max_gap_s: float | None = None
        self._cache: dict[int, VelocityEstimate] = {}
        self.set_max_gap(max_gap_s)
        self.window_s = check_range("accel_window_s", window_s, 0.0, 600.0, low_open=True, unit=" s")
        self.keep_s = max(2.0 * self.window_s, 0.0 if keep_s is None else float(keep_s))
        if order not in (1, 2):
            raise ParameterError(f"accel_fit_order = {order!r} is outside the allowed values {{1, 2}}")
        self.order = int(order)
        self.jump_back_s = check_range("jump_back_s", jump_back_s, 0.0, None, unit=" s")
        self.max_samples = int(max_samples)
        self._samples: deque[tuple[int, float, float]] = deque()
        self._stamps: deque[int] = deque()  # the samples' stamps, for bisect without a key function
        self._sums = _PrefixSums(self.window_s / 2)
        self.resets = 0
        self.dropped = 0

    def set_max_gap(self, max_gap_s: float | None) -> None:
        """Change the longest interval between samples that is not a gap [s] (None: no gap rule)."""
        self.max_gap_s = (
            None if max_gap_s is None else check_range("max_gap_s", max_gap_s, 0.0, None, unit=" s")
        )
        self._cache.clear()

    def reset(self) -> None:
        """Forget all samples (after a backward jump of time)."""
        self._samples.clear()
        self._stamps.clear()
        self._cache.clear()
        self._sums.clear()

    @property
    def oldest_ns(self) -> int | None:
        """Stamp of the oldest sample kept [ns], or None when empty."""
        return self._samples[0][0] if self._samples else None

    @property
    def newest_ns(self) -> int | None:
        """Stamp of the newest sample [ns], or None when empty."""
        return self._samples[-1][0] if self._samples else None

    @property
    def newest(self) -> tuple[int, float, float] | None:
        """(stamp [ns], v_E, v_N [m/s]) of the newest sample."""
        return self._samples[-1] if self._samples else None

    def samples_after(self, stamp_ns: int) -> list[tuple[int, float, float]]:
        """The raw samples (stamp [ns], v_E, v_N [m/s]) with stamps after ``stamp_ns``, oldest first."""
        first = bisect.bisect_right(self._stamps, int(stamp_ns))
        return [self._samples[i] for i in range(first, len(self._samples))]

    def samples_around(
        self, stamp_ns: int
    ) -> tuple[tuple[int, float, float], tuple[int, float, float]] | None:
        """The raw samples at or just before and just after ``stamp_ns`` (None outside the samples)."""
        i = bisect.bisect_right(self._stamps, int(stamp_ns))
        if i == 0 or i >= len(self._samples):
            return None
        return self._samples[i - 1], self._samples[i]

    def add(self, stamp_ns: int, v_east: float, v_north: float) -> str:
        """Add one sample; returns ``ok``, ``duplicate``, ``out_of_order``, ``reset`` or ``rejected``."""
        if not (math.isfinite(v_east) and math.isfinite(v_north)):
            return "rejected"
        outcome = "ok"
        if self._samples:
            newest = self._samples[-1][0]
            if stamp_ns == newest:
                self._samples[-1] = (stamp_ns, float(v_east), float(v_north))
                self._sums.replace_last(self._samples)
                self._cache.clear()  # a memo within one tick: a new sample may change any fit
                return "duplicate"
            if stamp_ns < newest:
                if newest - stamp_ns <= self.jump_back_s * NS:
                    self.dropped += 1
                    return "out_of_order"
                self.reset()
                self.resets += 1
                outcome = "reset"
        self._samples.append((int(stamp_ns), float(v_east), float(v_north)))
        self._stamps.append(int(stamp_ns))
        self._sums.append(self._samples)
        oldest_allowed = stamp_ns - int(self.keep_s * NS)
        while self._samples[0][0] < oldest_allowed or len(self._samples) > self.max_samples:
            self._samples.popleft()
            self._stamps.popleft()
            self._sums.removed += 1
        self._cache.clear()  # a memo within one tick: a new sample may change any fit
        return outcome

    def estimate_at(self, stamp_ns: int) -> VelocityEstimate | None:
        """Velocity and acceleration at a stamp; None before the first sample.

        Inside the data (stamp ≤ newest): the fit over [stamp − window/2, stamp + window/2], evaluated
        at its centre. Beyond the newest sample: the fit over the last window, evaluated at its end
        and continued along its tangent. Not ``ready`` (too few samples, or spanning less than a
        quarter window): the nearest sample, zero acceleration.
        """
        if not self._samples:
            return None
        stamp_ns = int(stamp_ns)
        cached = self._cache.get(stamp_ns)
        if cached is None:
            cached = self._estimate(stamp_ns)
            if len(self._cache) > 16:
                self._cache.clear()
            self._cache[stamp_ns] = cached
        return cached

    def support_at(self, stamp_ns: int) -> tuple[bool, bool, int]:
        """(ready, centred, samples) of :meth:`estimate_at` at a stamp, without the fit (for flags);
        (False, False, 0) when there are no samples."""
        cached = self._cache.get(stamp_ns)
        if cached is not None:
            return cached.ready, cached.centred, cached.samples
        if not self._samples:
            return False, False, 0
        first, last, _, centred, ready = self._window(int(stamp_ns))
        return ready, centred, last - first

    def _window(self, stamp_ns: int) -> tuple[int, int, int, bool, bool]:
        """(first, last, order, centred, ready) of the fit at a stamp: samples[first:last] in the window
        (widened by the minimum-sample rule), its polynomial order, whether it is centred on the stamp,
        and whether it is a fit at all (enough samples, spanning a quarter window, not in a gap)."""
        newest = self._samples[-1][0]
        half = int(self.window_s * NS / 2)
        centred = stamp_ns <= newest
        centre = stamp_ns if centred else newest
        low, high = (centre - half, centre + half) if centred else (newest - 2 * half, newest)
        first = bisect.bisect_left(self._stamps, low)
        last = bisect.bisect_right(self._stamps, high)
        order = self.order
        if last - first < order + 2:  # the minimum-sample rule: widen into the past by ≤ half a window
            oldest_allowed = low - half
            while first > 0 and last - first < order + 2 and self._stamps[first - 1] >= oldest_allowed:
                first -= 1
            if last - first == 3:
                order = 1
        n = last - first
        span = (self._samples[last - 1][0] - self._samples[first][0]) / NS if n else 0.0
        ready = not (n < order + 2 or span < 0.25 * self.window_s or (centred and self._in_gap(stamp_ns)))
        return first, last, order, centred, ready

    def _estimate(self, stamp_ns: int) -> VelocityEstimate:
        first, last, order, centred, ready = self._window(stamp_ns)
        n = last - first
        newest = self._samples[-1][0]
        if not ready:
            i = bisect.bisect_left(self._stamps, stamp_ns)
            candidates = [self._samples[j] for j in (i - 1, i) if 0 <= j < len(self._samples)]
            nearest = min(candidates, key=lambda s: abs(s[0] - stamp_ns))
            return VelocityEstimate(stamp_ns, nearest[1], nearest[2], 0.0, 0.0, False, centred, n)
        scale = self.window_s / 2
        centre = stamp_ns if centred else newest
        moments = self._sums.moments(first, last, centre)
        if moments is None:  # samples older than the running sums cover: summed here
            moments = _moments(self._samples, first, last, centre, scale)
        ve, vn, ae, an = _solve(moments, scale, order)
        if not centred:
            ahead = (stamp_ns - newest) / NS
            ve, vn = ve + ae * ahead, vn + an * ahead
        return VelocityEstimate(stamp_ns, ve, vn, ae, an, True, centred, n, order)

    def _in_gap(self, stamp_ns: int) -> bool:
        """True when ``stamp_ns`` lies strictly between two samples more than ``max_gap_s`` apart."""
        if self.max_gap_s is None:
            return False
        i = bisect.bisect_right(self._stamps, stamp_ns)
        if i == 0 or i >= len(self._samples) or self._samples[i - 1][0] == stamp_ns:
            return False
        return self._samples[i][0] - self._samples[i - 1][0] > self.max_gap_s * NS


def _stamp(sample: tuple[int, float, float]) -> int:
    return sample[0]


Moments = tuple[float, float, float, float, float, float, float, float, float, float, float]
"""Σx⁰..Σx⁴, Σv_E·x⁰..², Σv_N·x⁰..² over the samples of a fit, in x = (t − centre)/scale."""


def _moments(
    samples: deque[tuple[int, float, float]], first: int, last: int, centre: int, scale: float
) -> Moments:
    """The moments of samples[first:last] about ``centre``, summed directly."""
    s0 = s1 = s2 = s3 = s4 = 0.0
    e0 = e1 = e2 = n0 = n1 = n2 = 0.0
    k = 1.0 / (NS * scale)
    for i in range(first, last):
        t, ve, vn = samples[i]
        x = (t - centre) * k
        x2 = x * x
        s0 += 1.0
        s1 += x
        s2 += x2
        s3 += x2 * x
        s4 += x2 * x2
        e0 += ve
        e1 += x * ve
        e2 += x2 * ve
        n0 += vn
        n1 += x * vn
        n2 += x2 * vn
    return s0, s1, s2, s3, s4, e0, e1, e2, n0, n1, n2


class _PrefixSums:
    """Running sums of the moments about a fixed origin, so that a fit costs O(1) instead of O(samples).

    Entry j holds the sums over the samples [start, start + j) (absolute indices: samples ever added
    since the last clear, counting those dropped at the left) in τ = (t − origin)/scale. A fit's moments
    about its centre c are the difference of two entries shifted by d = (c − origin)/scale with the
    binomial theorem: Σ(τ − d)^k = Σ_j C(k, j) (−d)^(k−j) Στ^j. The sums restart near the newest
    sample once it is more than :data:`REBASE_SCALES` scales past the origin, which keeps |τ|, |d| below
    that and the cancellation of the shift at ~1e-12 relative; a fit reaching before the start is summed
    directly (a tick far behind the newest sample)."""

    REBASE_SCALES = 8.0

    def __init__(self, scale: float) -> None:
        self.scale = float(scale)
        self._k = 1.0 / (NS * self.scale)
        self.clear()

    def clear(self) -> None:
        self.removed = 0  # samples dropped at the left since the clear
        self._start = 0  # absolute index of the first sample summed
        self._origin: int | None = None
        self._entries: list[Moments] = []

    def _push(self, sample: tuple[int, float, float]) -> None:
        # _terms added to the last entry, unrolled (it runs for every sample)
        assert self._origin is not None
        s0, s1, s2, s3, s4, e0, e1, e2, n0, n1, n2 = self._entries[-1]
        t, ve, vn = sample
        x = (t - self._origin) * self._k
        x2 = x * x
        self._entries.append(
            (
                s0 + 1.0,
                s1 + x,
                s2 + x2,
                s3 + x2 * x,
                s4 + x2 * x2,
                e0 + ve,
                e1 + x * ve,
                e2 + x2 * ve,
                n0 + vn,
                n1 + x * vn,
                n2 + x2 * vn,
            )
        )

    def _rebase(self, samples: deque[tuple[int, float, float]]) -> None:
        """Restart the sums at the samples of the last REBASE_SCALES/2 scales before the newest."""
        newest = samples[-1][0]
        back = newest - int(self.REBASE_SCALES / 2 * self.scale * NS)
        first = bisect.bisect_left(samples, back, key=_stamp)
        self._start = self.removed + first
        self._origin = samples[first][0]
        self._entries = [(0.0,) * 11]
        for i in range(first, len(samples)):
            self._push(samples[i])

    def append(self, samples: deque[tuple[int, float, float]]) -> None:
        """Take the sample just appended to ``samples``."""
        newest = samples[-1][0]
        if self._origin is None or (newest - self._origin) * self._k > self.REBASE_SCALES:
            self._rebase(samples)
        else:
            self._push(samples[-1])

    def replace_last(self, samples: deque[tuple[int, float, float]]) -> None:
        """The newest sample was replaced (a duplicate stamp)."""
        if len(self._entries) > 1 and self._start + len(self._entries) - 1 == self.removed + len(samples):
            self._entries.pop()
            self._push(samples[-1])
        else:
            self._rebase(samples)

    def moments(self, first: int, last: int, centre: int) -> Moments | None:
        """The moments of samples[first:last] (indices into the deque) about ``centre``, or None when
        the sums do not cover them."""
        a, b = self.removed + first - self._start, self.removed + last - self._start
        if self._origin is None or a < 0 or b >= len(self._entries):
            return None
        hi, lo = self._entries[b], self._entries[a]
        s0, t1, t2, t3, t4 = hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2], hi[3] - lo[3], hi[4] - lo[4]
        e0, f1, f2 = hi[5] - lo[5], hi[6] - lo[6], hi[7] - lo[7]
        n0, g1, g2 = hi[8] - lo[8], hi[9] - lo[9], hi[10] - lo[10]
        d = (centre - self._origin) * self._k  # x = τ − d
        d2 = d * d
        s1 = t1 - d * s0
        s2 = t2 - 2.0 * d * t1 + d2 * s0
        s3 = t3 - 3.0 * d * t2 + 3.0 * d2 * t1 - d2 * d * s0
        s4 = t4 - 4.0 * d * t3 + 6.0 * d2 * t2 - 4.0 * d2 * d * t1 + d2 * d2 * s0
        e1, e2 = f1 - d * e0, f2 - 2.0 * d * f1 + d2 * e0
        n1, n2 = g1 - d * n0, g2 - 2.0 * d * g1 + d2 * n0
        return s0, s1, s2, s3, s4, e0, e1, e2, n0, n1, n2


def _solve(moments: Moments, scale: float, order: int) -> tuple[float, float, float, float]:
    """Least-squares polynomial (order 1 or 2) from the moments in x = (t − centre)/scale: the value and
    the derivative [per s] at x = 0 of v_E and v_N, from the normal equations (x lies in [−2, 1], so
    they are well conditioned; no array is built: a few dozen flops per fit)."""
    s0, s1, s2, s3, s4, e0, e1, e2, n0, n1, n2 = moments
    if order == 1:
        det = s0 * s2 - s1 * s1
        value_e, slope_e = (s2 * e0 - s1 * e1) / det, (s0 * e1 - s1 * e0) / det
        value_n, slope_n = (s2 * n0 - s1 * n1) / det, (s0 * n1 - s1 * n0) / det
        return value_e, value_n, slope_e / scale, slope_n / scale
    # 3x3 normal matrix [[s0 s1 s2] [s1 s2 s3] [s2 s3 s4]]: the first two entries of its inverse times b
    c00 = s2 * s4 - s3 * s3
    c01 = s2 * s3 - s1 * s4
    c02 = s1 * s3 - s2 * s2
    c11 = s0 * s4 - s2 * s2
    c12 = s1 * s2 - s0 * s3
    det = s0 * c00 + s1 * c01 + s2 * c02
    value_e = (c00 * e0 + c01 * e1 + c02 * e2) / det
    slope_e = (c01 * e0 + c11 * e1 + c12 * e2) / det
    value_n = (c00 * n0 + c01 * n1 + c02 * n2) / det
    slope_n = (c01 * n0 + c11 * n1 + c12 * n2) / det
    return value_e, value_n, slope_e / scale, slope_n / scale
