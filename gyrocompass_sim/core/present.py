"""The sensor's per-tick prediction step, compiled (numba-free front of :mod:`._present_kernel`).

:func:`present_kernel` gives a :class:`PresentKernel` for a compass when the ahead-of-time module
(:mod:`._aot_build`, built by ``make venv``) is there, else None: the sensor then takes its pure-Python
path, which gives the same numbers to rounding (~1e-16 relative; tested). The module is loaded without
importing numba.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .damping import DampingConstants
from .dynamics import ModelConstants
from .params import CompassParameters

# Layout of the kernel's input vector x (see _present_kernel.present_step_py).
X_DAMPED = 6
"""x[0:6]: α, β, γ, δ, b_ns, b_ew [rad] (the oil entries unused undamped); x[6]: 1.0 damped, 0.0 not."""
X_VALVE = 7
"""1.0: the oil valve open, 0.0: closed."""
X_STEP = 8
"""The length h [s] of the midpoint step."""
X_CHORD = 9
"""φ [rad], v_E, v_N [m/s], a_E, a_N [m/s²] of the chord the step is taken on."""
X_PRESENT = 14
"""φ, v_E, v_N, a_E, a_N of the present motion, for α' of the result."""
X_SIZE = 19
OUT_SIZE = 7
"""out[0:6]: the state after the step; out[6]: α' there at the present motion [rad/s]."""


class PresentKernel:
    """The compiled midpoint step for one compass: :meth:`step`."""

    def __init__(self, function: Any, params: CompassParameters) -> None:
        self._function = function
        self._x = np.zeros(X_SIZE)
        self._out = np.zeros(OUT_SIZE)
        c = ModelConstants.from_parameters(params)
        self._par = np.array(
            [
                c.angular_momentum,
                c.spring_constant,
                c.pendulous_moment,
                c.pendulous_mass_offset,
                c.cos_epsilon,
                c.sin_epsilon,
                c.radius,
                c.rotation_rate,
                1.0,  # the latitude rate is not used
                1.0 / c.radius,
            ]
        )
        self._dpar = np.zeros(6)
        if params.damping is not None:
            dc = DampingConstants.from_parameters(params)
            self._dpar[:] = (dc.p_ns, dc.p_ew, dc.p_tilt, dc.inv_tau, dc.gravity, float(dc.apparent))
        damping = params.damping
        self._damped = 0.0 if damping is None else 1.0

    def step(
        self,
        state: tuple[float, ...],
        valve_open: bool,
        h: float,
        chord: tuple[float, float, float, float, float],
        present: tuple[float, float, float, float, float],
    ) -> tuple[tuple[float, ...], float]:
        """One midpoint step of length h [s] from ``state`` (4 or 6 entries [rad]) on the motion
        ``chord`` (φ [rad], v_E, v_N [m/s], a_E, a_N [m/s²]), and α' [rad/s] of the result at the motion
        ``present``: (state after the step, α')."""
        x = self._x
        n = len(state)
        x[0:n] = state
        x[X_DAMPED:X_SIZE] = (self._damped, 1.0 if valve_open else 0.0, h, *chord, *present)
        self._function(x, self._par, self._dpar, self._out)
        out = self._out.tolist()
        return tuple(out[0:n]), out[6]


def present_kernel(params: CompassParameters) -> PresentKernel | None:
    """The compiled step for ``params`` from the ahead-of-time module, or None when it is not built
    (or ``GYROCOMPASS_NO_AOT`` is set)."""
    from .batch import aot_module

    module = aot_module()
    function = getattr(module, "present_step", None)
    return None if function is None else PresentKernel(function, params)
