"""Robust acceleration of the ship from its velocity stream (PHYSICS.md §3).

Raw differences of noisy GNSS velocity inject false accelerations, and the compass reacts to the
acceleration directly through W (1.14). :class:`AccelerationEstimator` therefore fits a local
least-squares polynomial to the velocity samples (v_E, v_N) of the last ``window_s`` seconds of
*header stamps* (a Savitzky–Golay derivative for irregular sampling):

- ``order = 1`` (default): a straight line. Its slope is the mean acceleration over the window and
  equals the derivative at the centroid of the sample times, i.e. a **lag of window/2** for uniform
  sampling (2 s for the default 4 s window). It is exact for constant acceleration. A step in the
  acceleration (start of a turn) is seen as a linear ramp over one window. Noise: for N uniform
  samples of white velocity noise σ_v, σ_a = σ_v·sqrt(12 / (N·T²)) approximately (T = window).
  Example: σ_v = 0.05 m/s at 10 Hz, T = 4 s: σ_a ≈ 0.007 m/s² (raw differences: 0.7 m/s²).
- ``order = 2``: a parabola; the derivative is taken at the newest sample, which removes the lag
  for any motion up to constant jerk, at about 4× the noise of ``order = 1``
  (σ_a ≈ σ_v·sqrt(192 / (N·T²))).

The velocity returned is the fitted value at the newest stamp (smoothed, no lag for a linear
velocity). Robustness:

- non-finite samples are refused (:meth:`add` returns ``"rejected"``);
- a repeated stamp replaces the previous sample (``"duplicate"``); bursts with true stamps are
  harmless because the fit is in stamp time, not in arrival order;
- a stamp older than the newest by at most ``jump_back_s`` is dropped (``"out_of_order"``); a larger
  backward jump (a looping bag, a reset sim clock) clears the window (``"reset"``);
- samples older than ``window_s`` before the newest fall out, so a gap longer than the window
  restarts the fit. Until the window holds at least ``order + 2`` samples spanning at least a
  quarter of the window, the estimate is not ``ready`` and its acceleration is zero (steady motion).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from ..core.params import ParameterError, check_range

NS = 1_000_000_000


@dataclass(frozen=True)
class VelocityEstimate:
    """Smoothed velocity and acceleration at the newest stamp (ENU, SI).

    Attributes:
        stamp_ns: the newest sample's stamp [ns]. v_east, v_north: fitted velocity at that stamp
        [m/s]. a_east, a_north: acceleration [m/s²] (zero when not ready). ready: the window is
        filled well enough for a fit. samples: samples in the window. span_s: their time span [s].
    """

    stamp_ns: int
    v_east: float
    v_north: float
    a_east: float
    a_north: float
    ready: bool
    samples: int
    span_s: float


class AccelerationEstimator:
    """Local least-squares (Savitzky–Golay-like) velocity fit over a sliding window of stamps."""

    def __init__(
        self, window_s: float = 4.0, order: int = 1, jump_back_s: float = 1.0, max_samples: int = 4096
    ) -> None:
        self.window_s = check_range("accel_window_s", window_s, 0.0, 600.0, low_open=True, unit=" s")
        if order not in (1, 2):
            raise ParameterError(f"accel_fit_order = {order!r} is outside the allowed values {{1, 2}}")
        self.order = int(order)
        self.jump_back_s = check_range("jump_back_s", jump_back_s, 0.0, None, unit=" s")
        self.max_samples = int(max_samples)
        self._samples: deque[tuple[int, float, float]] = deque()
        self._cache: VelocityEstimate | None = None
        self.resets = 0
        self.dropped = 0

    def reset(self) -> None:
        """Forget all samples (after a backward jump of time)."""
        self._samples.clear()
        self._cache = None

    @property
    def newest_ns(self) -> int | None:
        """Stamp of the newest sample [ns], or None when empty."""
        return self._samples[-1][0] if self._samples else None

    def add(self, stamp_ns: int, v_east: float, v_north: float) -> str:
        """Add one sample; returns ``ok``, ``duplicate``, ``out_of_order``, ``reset`` or ``rejected``."""
        if not (math.isfinite(v_east) and math.isfinite(v_north)):
            return "rejected"
        outcome = "ok"
        if self._samples:
            newest = self._samples[-1][0]
            if stamp_ns == newest:
                self._samples[-1] = (stamp_ns, float(v_east), float(v_north))
                self._cache = None
                return "duplicate"
            if stamp_ns < newest:
                if newest - stamp_ns <= self.jump_back_s * NS:
                    self.dropped += 1
                    return "out_of_order"
                self.reset()
                self.resets += 1
                outcome = "reset"
        self._samples.append((int(stamp_ns), float(v_east), float(v_north)))
        oldest_allowed = stamp_ns - int(self.window_s * NS)
        while self._samples[0][0] < oldest_allowed or len(self._samples) > self.max_samples:
            self._samples.popleft()
        self._cache = None
        return outcome

    def estimate(self) -> VelocityEstimate | None:
        """The current fit, or None before the first sample."""
        if not self._samples:
            return None
        if self._cache is None:
            self._cache = self._fit()
        return self._cache

    def _fit(self) -> VelocityEstimate:
        newest, ve_last, vn_last = self._samples[-1]
        n = len(self._samples)
        span = (newest - self._samples[0][0]) / NS
        if n < self.order + 2 or span < 0.25 * self.window_s:
            return VelocityEstimate(newest, ve_last, vn_last, 0.0, 0.0, False, n, span)
        data = np.array(self._samples, dtype=float)
        tau = (data[:, 0] - newest) / NS  # ≤ 0, seconds before the newest sample
        scale = max(span, 1e-9)
        x = tau / scale  # in [-1, 0]: a well-conditioned design matrix
        design = np.vander(x, self.order + 1, increasing=True)  # columns 1, x, (x²)
        coef, *_ = np.linalg.lstsq(design, data[:, 1:3], rcond=None)
        # The derivative at x = 0 (the newest stamp) is c1 for both orders; for a straight line it is the
        # same everywhere, i.e. the derivative at the centroid of the stamps (lag window/2).
        accel = coef[1] / scale
        return VelocityEstimate(
            newest, float(coef[0, 0]), float(coef[0, 1]), float(accel[0]), float(accel[1]), True, n, span
        )
