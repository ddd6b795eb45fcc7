"""Ship motion from a recording: a scenario that interpolates recorded velocities (PHYSICS.md §3).

Accelerations are the derivative of a smoothing cubic spline through the recorded velocity over
ground, so noisy GNSS velocity does not inject false ballistic deviation. With ``smoothing = 0`` the
spline interpolates (exact for noise-free simulated inputs).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import CubicSpline, make_smoothing_spline

from .motion import Velocity
from .params import ParameterError


@dataclass(frozen=True)
class RecordedMotion:
    """Velocity over ground sampled at times ``t`` [s] (strictly increasing), ENU [m/s].

    ``smoothing`` is the penalty λ of :func:`scipy.interpolate.make_smoothing_spline` (0 = interpolate).
    Outside the recorded span the first/last velocity is held with zero acceleration.
    """

    t: np.ndarray
    v_east: np.ndarray
    v_north: np.ndarray
    smoothing: float = 0.0
    _splines: tuple = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        t = np.asarray(self.t, dtype=float)
        if t.ndim != 1 or t.size < 4:
            raise ParameterError(f"recorded motion needs at least 4 samples, got {t.size}")
        if not np.all(np.diff(t) > 0):
            raise ParameterError("recorded motion times must increase strictly")
        for name in ("v_east", "v_north"):
            values = np.asarray(getattr(self, name), dtype=float)
            if values.shape != t.shape or not np.all(np.isfinite(values)):
                raise ParameterError(f"recorded {name} must be finite and as long as t")
        splines = []
        for values in (self.v_east, self.v_north):
            values = np.asarray(values, dtype=float)
            if self.smoothing > 0:
                splines.append(make_smoothing_spline(t, values, lam=self.smoothing))
            else:
                splines.append(CubicSpline(t, values))
        object.__setattr__(self, "_splines", tuple(splines))
        object.__setattr__(self, "t", t)

    def velocity(self, t: float) -> Velocity:
        """Interpolated velocity and the spline's derivative at time t [s]."""
        t0, t1 = float(self.t[0]), float(self.t[-1])
        inside = t0 <= t <= t1
        tc = min(max(t, t0), t1)
        east, north = self._splines
        v_e, v_n = float(east(tc)), float(north(tc))
        a_e = float(east(tc, 1)) if inside else 0.0
        a_n = float(north(tc, 1)) if inside else 0.0
        return Velocity(v_e, v_n, a_e, a_n, math.atan2(v_e, v_n) % (2 * math.pi))

    def breakpoints(self, t_end: float) -> list[float]:  # noqa: ARG002 - a spline is smooth
        """None: the spline is twice continuously differentiable."""
        return []
