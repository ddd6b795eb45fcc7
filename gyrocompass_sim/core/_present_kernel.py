"""Compiled form of the sensor's per-tick prediction to the present (issue 7): one midpoint step of
(1.25), or of the damped model (D.1)–(D.4), on one chord of the ship's motion, then α' at the present
motion. The arithmetic is that of :func:`._batch_kernel._rates` and :func:`._batch_kernel._rates6`
(PHYSICS.md §5.3: frame (1.2), W (1.14)); the reference is the sensor's pure-Python path
(:func:`gyrocompass_sim.sensor.compass._midpoint` with :func:`.dynamics.rates_from_frame`), which it
equals to rounding (tested).

It is built ahead of time with the batch kernel (:mod:`._aot_build`) and loaded through
:mod:`.present` without importing numba; this module needs numba and is imported only by the build.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ._batch_kernel import _FLAGS, CACHE, _rates, _rates6, sincos
from .present import X_CHORD, X_DAMPED, X_PRESENT, X_STEP, X_VALVE

SIGNATURE = "void(f8[:], f8[:], f8[:], f8[:])"


@njit(inline="always", fastmath=_FLAGS, cache=CACHE)
def _rates_at(
    y0: float,
    y1: float,
    y2: float,
    y3: float,
    y4: float,
    y5: float,
    x: np.ndarray,
    m: int,
    p: tuple,
    dp: tuple,
) -> tuple[float, float, float, float, float, float]:
    """The six rates (the oil ones 0 when undamped) at the state for the motion at x[m:m+5]."""
    sa, ca = sincos(y0)
    sb, cb = sincos(y1)
    sg, cg = sincos(y2)
    sd, cd = sincos(y3)
    sp, cp = sincos(x[m])
    ve, vn, ae, an = x[m + 1], x[m + 2], x[m + 3], x[m + 4]
    if x[X_DAMPED] != 0.0:
        r = _rates6(
            sa, ca, sb, cb, sg, cg, sd, cd, y4, y5, sp, cp, ve, vn, ae, an, p, dp, x[X_VALVE],
            0.0, 0.0, 0.0, 0.0,
        )  # fmt: skip
        return r[0], r[1], r[2], r[3], r[4], r[5]
    r4 = _rates(sa, ca, sb, cb, sg, cg, sd, cd, sp, cp, ve, vn, ae, an, p, 0.0, 0.0, 0.0, 0.0)
    return r4[0], r4[1], r4[2], r4[3], 0.0, 0.0


def present_step_py(x: np.ndarray, par: np.ndarray, dpar: np.ndarray, out: np.ndarray) -> None:
    """The midpoint step of length x[X_STEP] on the chord from the state x[0:6], and α' of the result
    at the present motion, into ``out`` (layout ``X_*``, ``OUT_SIZE``). ``par``: the ten constants of
    :func:`._batch_kernel._rates`; ``dpar``: the six of :func:`._batch_kernel._rates6`."""
    p = (par[0], par[1], par[2], par[3], par[4], par[5], par[6], par[7], par[8], par[9])
    dp = (dpar[0], dpar[1], dpar[2], dpar[3], dpar[4], dpar[5])
    h = x[X_STEP]
    half = 0.5 * h
    y0, y1, y2, y3, y4, y5 = x[0], x[1], x[2], x[3], x[4], x[5]
    k0, k1, k2, k3, k4, k5 = _rates_at(y0, y1, y2, y3, y4, y5, x, X_CHORD, p, dp)
    k0, k1, k2, k3, k4, k5 = _rates_at(
        y0 + half * k0, y1 + half * k1, y2 + half * k2, y3 + half * k3, y4 + half * k4, y5 + half * k5,
        x, X_CHORD, p, dp,
    )  # fmt: skip
    y0, y1, y2, y3, y4, y5 = y0 + h * k0, y1 + h * k1, y2 + h * k2, y3 + h * k3, y4 + h * k4, y5 + h * k5
    rate = _rates_at(y0, y1, y2, y3, y4, y5, x, X_PRESENT, p, dp)[0]
    out[0], out[1], out[2], out[3], out[4], out[5], out[6] = y0, y1, y2, y3, y4, y5, rate
