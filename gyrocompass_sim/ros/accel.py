"""Robust acceleration of the ship from its velocity stream (PHYSICS.md §3).

Raw differences of noisy GNSS velocity inject false accelerations, and the compass reacts to the
acceleration directly through W (1.14). Worse, any causal derivative lags the velocity, and a
compass fed the current velocity with a lagged acceleration sees an inconsistent motion: at the
start of a turn (0.26 m/s² in the paper's circulation) a 2 s lag acts like a 0.5 m/s velocity kick
and leaves a lasting ballistic error of ~7 arcmin at 60°. Hence:

:class:`AccelerationEstimator` fits a local least-squares polynomial (``order`` 2 by default, or 1)
to the velocity samples (v_E, v_N) of the last ``window_s`` seconds of *header stamps* (a
Savitzky–Golay filter for irregular sampling), and the pipeline evaluates velocity **and**
acceleration from the same fit at the **centre of the window**, i.e. with a fixed **delay of
window/2** (2 s for the default 4 s window). The compass state and every output are computed
for, and stamped with, that earlier instant, so velocity and acceleration stay consistent.

Filter figures (T = window, N samples in it, white velocity noise σ_v):

- centre derivative, order 1 or 2 (identical for a symmetric window): exact for constant jerk;
  σ_a ≈ σ_v·sqrt(12/(N·T²)) — σ_v = 0.05 m/s at 10 Hz, T = 4 s: σ_a ≈ 0.007 m/s² (raw
  differences: 0.7 m/s²). Gain of the derivative for a sinusoid: H = 3(sin x − x cos x)/x³ with
  x = ωT/2, −3 dB at ω ≈ 3.6/T (0.9 rad/s for T = 4 s), far above the compass modes (15–84 min).
- centre value: order 2 is exact for a quadratic velocity (σ_v,fit ≈ 1.5 σ_v/sqrt(N));
  order 1 is biased by v''·T²/24 in a turn (3 mm/s for the paper's circulation).
- a kink in velocity (a turn starting) is rounded over one window; the heading (course over
  ground) is then off by up to ~0.2° for about T, with no lasting ballistic error.
- Away from the window the polynomial is continued by its tangent line (used only when inputs
  are late, at most ``input_timeout_s``).

Robustness:

- non-finite samples are refused (:meth:`AccelerationEstimator.add` returns ``"rejected"``);
- a repeated stamp replaces the previous sample (``"duplicate"``); bursts with true stamps are
  harmless because the fit is in stamp time, not in arrival order;
- a stamp older than the newest by at most ``jump_back_s`` is dropped (``"out_of_order"``); a larger
  backward jump (a looping bag, a reset sim clock) clears the window (``"reset"``);
- samples older than ``window_s`` before the newest fall out, so a gap longer than the window
  restarts the fit. Until the window holds at least ``order + 2`` samples spanning at least a
  quarter of the window, the estimate is not ``ready``: constant velocity, zero acceleration.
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
    """The fitted velocity polynomial (ENU, SI) around the newest stamp.

    Attributes:
        stamp_ns: the newest sample's stamp [ns]. coef: polynomial coefficients in x = τ/scale_s
        (τ seconds relative to the newest stamp), shape (order + 1, 2) for (v_E, v_N); a constant
        (the newest sample) when not ready. scale_s: the samples' span [s]. ready: the window is
        filled well enough for a fit. samples: samples in the window.
    """

    stamp_ns: int
    coef: tuple[tuple[float, float], ...]
    scale_s: float
    ready: bool
    samples: int

    def at(self, tau: float) -> tuple[float, float, float, float]:
        """(v_E, v_N, a_E, a_N) at τ seconds from the newest stamp [m/s, m/s²]. Outside the samples'
        span the polynomial is continued by its tangent line at the nearest end."""
        if not self.ready:
            return self.coef[0][0], self.coef[0][1], 0.0, 0.0
        x = tau / self.scale_s
        x_end = min(max(x, -1.0), 0.0)
        ve = vn = de = dn = 0.0
        for k, (ce, cn) in enumerate(self.coef):
            ve += ce * x_end**k
            vn += cn * x_end**k
            if k:
                de += k * ce * x_end ** (k - 1)
                dn += k * cn * x_end ** (k - 1)
        ae, an = de / self.scale_s, dn / self.scale_s
        beyond = (x - x_end) * self.scale_s  # seconds past the end of the span (0 inside it)
        return ve + ae * beyond, vn + an * beyond, ae, an


class AccelerationEstimator:
    """Local least-squares (Savitzky–Golay-like) velocity fit over a sliding window of stamps."""

    def __init__(
        self, window_s: float = 4.0, order: int = 2, jump_back_s: float = 1.0, max_samples: int = 4096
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
            return VelocityEstimate(newest, ((ve_last, vn_last),), 1.0, False, n)
        data = np.array(self._samples, dtype=float)
        x = (data[:, 0] - newest) / NS / span  # in [-1, 0]: a well-conditioned design matrix
        design = np.vander(x, self.order + 1, increasing=True)  # columns 1, x, (x²)
        coef, *_ = np.linalg.lstsq(design, data[:, 1:3], rcond=None)
        return VelocityEstimate(newest, tuple((float(a), float(b)) for a, b in coef), span, True, n)
