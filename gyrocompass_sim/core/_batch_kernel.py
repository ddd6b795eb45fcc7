"""Compiled (numba) kernel of the batch integrator: RK4 of (1.25), with or without the damping of
DAMPING.md (D.1)–(D.4), over N independent trajectories.

Everything here is scalar arithmetic inside loops over the trajectories, so that LLVM vectorises
them: sin/cos and atan are our own branch-free polynomials (Cody–Waite reduction and fdlibm's minimax
kernels; Cephes atan), no libm call sits in the hot loop. The formulas are those of :mod:`.dynamics`
and :mod:`.damping` (PHYSICS.md §3, §4, §5.3) written out; :mod:`.batch` is the documented front.

The hot loop (:func:`_main4`, :func:`_main6`) does the work of one RK4 step with four sincos of the
angles (stage 1) and one of the course: the stages 2–4 turn the stage-1 sines and cosines through
their increments (:func:`_rot`, exact to rounding for increments ≤ MAX_ROT; a larger one sends the
step to :func:`_rk4_exact`), and the ship motion of a piece (speed and course linear in t) gives the
three stage times from one sincos. Steps that hold a breakpoint of the motion or of the valve are
redone in substeps by :func:`_rk4_exact`, which evaluates everything afresh.

State layout: ``state[j, i]`` for trajectory i with j = 0..3 the angles (α, β, γ, δ), then b_ns, b_ew
when damped, and the latitude φ last (all rad). Per-trajectory constants, ``par[j, i]`` (SI): see
``PAR_*``. Motion, ``mot[j, i]``: the present piece of the trajectory's motion, ``MOT_*``.
"""

from __future__ import annotations

import math
import os
from typing import Any

import numba
import numpy as np
from numba import njit, prange

from .batch import MAX_ROT  # defined without numba: the tests of the numpy engine use it

CACHE = not bool(os.environ.get("GYROCOMPASS_NO_JIT_CACHE"))
Index = int | np.unsignedinteger[Any]
"""A trajectory index: the loops use unsigned ones (no wraparound code, so LLVM vectorises them)."""


def _prefer_512_bit_vectors() -> bool:
    """Let LLVM vectorise with 512-bit registers on an AVX-512 CPU (its default tuning for these CPUs
    keeps 256-bit vectors; here the hot loop runs 1.3x faster with 512). Only before numba's CPU target
    exists, and not when the user set NUMBA_CPU_FEATURES or GYROCOMPASS_VECTOR_256. Returns whether set."""
    from numba.core.registry import cpu_target

    if os.environ.get("NUMBA_CPU_FEATURES") or os.environ.get("GYROCOMPASS_VECTOR_256"):
        return False
    if "_toplevel_target_context" in vars(cpu_target) or getattr(numba.config, "CPU_FEATURES", None):
        return False  # compiled code exists already: its cache key must stay that of its features
    import llvmlite.binding as llvm  # type: ignore[import-untyped]
    from numba.core.codegen import get_host_cpu_features

    features = get_host_cpu_features()
    if not llvm.get_host_cpu_features().get("avx512f", False) or not features:
        return False
    setattr(numba.config, "CPU_FEATURES", features + ",-prefer-256-bit")  # noqa: B010 - not in its stubs
    return True


VECTOR_512 = _prefer_512_bit_vectors()
# par rows
(
    PAR_TWO_B,
    PAR_KAPPA,
    PAR_LP,
    PAR_LM,
    PAR_COS_EPS,
    PAR_SIN_EPS,
    PAR_R,
    PAR_U,
    PAR_LAT_ON,
    PAR_INV_R,
    PAR_LAT_LIMIT,
    PAR_P_NS,
    PAR_P_EW,
    PAR_P_TILT,
    PAR_INV_TAU,
    PAR_GRAVITY,
    PAR_APPARENT,
) = range(17)
N_PAR = 17
MAX_DPHI = 0.01
"""Largest latitude change over a step, |v_N|·step/R [rad], for which :func:`_shifted` is exact."""

# mot rows: a piece of motion, speed s + s'·(t − t_s), course c + c'·(t − t_c), the sines and cosines of
# c'·h/2 and c'·h (h the grid step), and the valve (1 open, 0 closed)
MOT_S, MOT_SR, MOT_TS, MOT_C, MOT_CR, MOT_TC, MOT_SH, MOT_CH, MOT_SF, MOT_CF, MOT_VALVE = range(11)
N_MOT = 11

_FLAGS = {"contract"}  # FMA contraction only (no reassociation: it would undo Cody–Waite). Contraction is
# decided on the scalar IR before vectorisation, so the vector body and the scalar remainder of a loop give
# the same bits: a trajectory does not depend on its place in the batch (tested); it doubles the throughput.

# π/2 in three 33-bit parts (fdlibm): k·PIO2_1 and k·PIO2_2 are exact for |k| < 2**20.
PIO2_1 = 1.57079632673412561417e00
PIO2_2 = 6.07710050630396597660e-11
PIO2_3 = 2.02226624871116645580e-21
TWO_OVER_PI = 0.63661977236758134308
# fdlibm k_sin.c, k_cos.c
_S1, _S2, _S3, _S4, _S5, _S6 = (
    -1.66666666666666324348e-01,
    8.33333333332248946124e-03,
    -1.98412698298579493134e-04,
    2.75573137070700676789e-06,
    -2.50507602534068634195e-08,
    1.58969099521155010221e-10,
)
_C1, _C2, _C3, _C4, _C5, _C6 = (
    4.16666666666666019037e-02,
    -1.38888888888741095749e-03,
    2.48015872894767294178e-05,
    -2.75573143513906633035e-07,
    2.08757232129817482790e-09,
    -1.13596475577881948265e-11,
)
# Cephes atan
_AP0, _AP1, _AP2, _AP3, _AP4 = (
    -8.750608600031904122785e-1,
    -1.615753718733365076637e1,
    -7.500855792314704667340e1,
    -1.228866684490136173410e2,
    -6.485021904942025371773e1,
)
_AQ0, _AQ1, _AQ2, _AQ3, _AQ4 = (
    2.485846490142306297962e1,
    1.650270098316988542046e2,
    4.328810604912902668951e2,
    4.853903996359136964868e2,
    1.945506571482613964425e2,
)
_T3P8 = 2.41421356237309504880
_MOREBITS = 6.123233995736765886130e-17


@njit(inline="always", fastmath=_FLAGS, cache=CACHE)
def sincos(x: float) -> tuple[float, float]:
    """(sin x, cos x) to ~1 ulp for |x| < 1e5 rad, without a library call (vectorisable)."""
    k = np.floor(x * TWO_OVER_PI + 0.5)  # a float: no conversion to an integer and back
    r = ((x - k * PIO2_1) - k * PIO2_2) - k * PIO2_3  # |r| ≤ π/4
    z = r * r
    # fdlibm's minimax polynomials on |r| ≤ π/4 (__kernel_sin, __kernel_cos: error < 2^-58)
    s = r + r * z * (_S1 + z * (_S2 + z * (_S3 + z * (_S4 + z * (_S5 + z * _S6)))))
    c = 1.0 - 0.5 * z + z * z * (_C1 + z * (_C2 + z * (_C3 + z * (_C4 + z * (_C5 + z * _C6)))))
    q = k - 4.0 * np.floor(k * 0.25)  # quadrant 0..3
    odd = (q == 1.0) | (q == 3.0)  # no short-circuit: no branch (and no alias for numba's prange)
    sin_x = c if odd else s
    cos_x = s if odd else c
    if q >= 2.0:
        sin_x = -sin_x
    if (q == 1.0) | (q == 2.0):
        cos_x = -cos_x
    return sin_x, cos_x


@njit(inline="always", fastmath=_FLAGS, cache=CACHE)
def atan2(y: float, x: float) -> float:
    """atan2(y, x) to ~1 ulp (Cephes atan with the quadrant of (x, y)), vectorisable."""
    ratio = y / x if x != 0.0 else (math.inf if y >= 0.0 else -math.inf)
    a = abs(ratio)
    big = a > _T3P8
    mid = a > 0.66
    base = math.pi / 2 if big else (math.pi / 4 if mid else 0.0)
    extra = _MOREBITS if big else (0.5 * _MOREBITS if mid else 0.0)
    xr = -1.0 / a if big else ((a - 1.0) / (a + 1.0) if mid else a)
    if big & (a == math.inf):
        xr = 0.0
    z = xr * xr
    p = (((_AP0 * z + _AP1) * z + _AP2) * z + _AP3) * z + _AP4
    q = ((((z + _AQ0) * z + _AQ1) * z + _AQ2) * z + _AQ3) * z + _AQ4
    t = base + (xr * (z * p / q) + xr + extra)
    if ratio < 0.0:
        t = -t
    if x < 0.0:
        t = t + math.pi if y >= 0.0 else t - math.pi
    return t


@njit(inline="always", fastmath=_FLAGS, cache=CACHE)
def _shifted(s: float, c: float, dphi: float) -> tuple[float, float]:
    """(sin(φ + dφ), cos(φ + dφ)) from (sin φ, cos φ) for a latitude stage increment |dφ| ≤ MAX_DPHI:
    the series of sin dφ and cos dφ stop at dφ^5/5! and dφ^6/6! (next terms < 1e-18)."""
    z = dphi * dphi
    sd = dphi * (1.0 - z * (1.0 / 6.0 - z * (1.0 / 120.0)))
    cd = 1.0 - z * (0.5 - z * (1.0 / 24.0 - z * (1.0 / 720.0)))
    return s * cd + c * sd, c * cd - s * sd


@njit(inline="always", fastmath=_FLAGS, cache=CACHE)
def _rot(s: float, c: float, d: float) -> tuple[float, float, float]:
    """(sin(x + d), cos(x + d), d²) from (sin x, cos x) for a stage increment |d| ≤ MAX_ROT: the series
    of sin d and cos d stop at d^9/9! and d^10/10! (the first omitted terms are < 3e-18 at |d| = 1/8)."""
    z = d * d
    sd = d + d * z * (-1.0 / 6.0 + z * (1.0 / 120.0 + z * (-1.0 / 5040.0 + z * (1.0 / 362880.0))))
    cd = (
        1.0
        - 0.5 * z
        + z * z * (1.0 / 24.0 + z * (-1.0 / 720.0 + z * (1.0 / 40320.0 + z * (-1.0 / 3628800.0))))
    )
    return s * cd + c * sd, c * cd - s * sd, z


@njit(inline="always", fastmath=_FLAGS, cache=CACHE)
def _asin(x: float) -> float:
    """arcsin x for |x| ≤ 1 as atan2(x, sqrt((1 − x)(1 + x))), vectorisable."""
    return atan2(x, math.sqrt((1.0 - x) * (1.0 + x)))


@njit(inline="always", fastmath=_FLAGS, cache=CACHE)
def velocity(
    tau: float, s0: float, sr: float, ts: float, c0: float, cr: float, tc: float
) -> tuple[float, float, float, float]:
    """(v_E, v_N, v_E', v_N') at time tau on one piece of the motion: speed v = s0 + sr·(tau − ts), course
    ψ = c0 + cr·(tau − tc), v_E = v sin ψ, v_N = v cos ψ and their derivatives with v' = sr, ψ' = cr (§3),
    the arithmetic of :func:`.motion._course_velocity`."""
    v = s0 + sr * (tau - ts)
    s, c = sincos(c0 + cr * (tau - tc))
    return v * s, v * c, sr * s + v * c * cr, sr * c - v * s * cr


@njit(inline="always", fastmath=_FLAGS, cache=CACHE)
def _rates(
    sa: float,
    ca: float,
    sb: float,
    cb: float,
    sg: float,
    cg: float,
    sd: float,
    cd: float,
    s_phi: float,
    c_phi: float,
    ve: float,
    vn: float,
    ae: float,
    an: float,
    p: tuple[float, float, float, float, float, float, float, float, float, float],
    m_zeta: float,
    m_xstar: float,
    m_z: float,
    m_y1: float,
) -> tuple[float, float, float, float, float]:
    """(α', β', γ', δ', φ') of (1.25) solved as in PHYSICS.md §5.3, frame (1.2) and W (1.14), v_ζ = 0,
    from the sines and cosines of the angles and of φ.

    ``p`` = (2B, κ, lP, lm, cos ε, sin ε, R, U, latitude on 1/0, 1/R). The four divisions of §5.3 (by
    cos φ, Ξ cos β, H) share one reciprocal.
    """  # fmt: skip
    two_b, kappa, lp, lm, ce, se, r, u, lat_on, inv_r = p
    xi = two_b * (ce * cd + se * sd)  # Ξ(δ) = 2B cos(ε − δ)
    hh = two_b * (se * cd - ce * sd)  # H(δ) = 2B sin(ε − δ)
    xi_cb = xi * cb
    inv = 1.0 / (c_phi * xi_cb * hh)
    inv_hh = inv * (c_phi * xi_cb)
    inv_xi_cb = inv * (c_phi * hh)
    tan_phi = s_phi * (inv * (xi_cb * hh))
    ve_r = ve * inv_r
    u1 = -vn * inv_r  # (1.2)
    u2 = u * c_phi + ve_r
    u3 = u * s_phi + ve_r * tan_phi
    w1 = ae - 2 * vn * u * s_phi - ve_r * vn * tan_phi  # (1.14)
    w2 = an + r * u * u * s_phi * c_phi + 2 * ve * u * s_phi + ve_r * ve * tan_phi
    w3 = -2 * ve * u * c_phi - r * u * u * c_phi * c_phi - (ve * ve + vn * vn) * inv_r
    lm_w1 = lm * w1
    lm_w2 = lm * w2
    pend = lp + lm * w3  # L = lP + lm W3
    sb_cg = sb * cg
    sb_sg = sb * sg
    q_alpha = lm_w1 * (-sa * sg + ca * sb_cg) + lm_w2 * (ca * sg + sa * sb_cg)  # (1.24)
    q_beta = (lm_w1 * sa - lm_w2 * ca) * cb * cg - pend * sb_cg
    q_gamma = lm_w1 * (ca * cg - sa * sb_sg) + lm_w2 * (sa * cg + ca * sb_sg) - pend * cb * sg
    d_delta = (q_gamma + m_z) * inv_hh
    d_beta = (q_alpha + m_zeta - hh * sb * d_delta) * inv_xi_cb - (u1 * ca + u2 * sa)
    d_alpha = (-q_beta + m_xstar) * inv_xi_cb - (u1 * sa * sb - u2 * ca * sb + u3 * cb) * (inv_xi_cb * xi)
    d_gamma = (kappa * sd * cd - m_y1) * inv_hh - d_alpha * sb - (-u1 * sa * cb + u2 * ca * cb + u3 * sb)
    return d_alpha, d_beta, d_gamma, d_delta, lat_on * vn * inv_r


@njit(inline="always", fastmath=_FLAGS, cache=CACHE)
def _rates6(
    sa: float,
    ca: float,
    sb: float,
    cb: float,
    sg: float,
    cg: float,
    sd: float,
    cd: float,
    bn: float,
    be: float,
    s_phi: float,
    c_phi: float,
    ve: float,
    vn: float,
    ae: float,
    an: float,
    p: tuple[float, float, float, float, float, float, float, float, float, float],
    dp: tuple[float, float, float, float, float, float],
    valve: float,
    m_zeta: float,
    m_xstar: float,
    m_z: float,
    m_y1: float,
) -> tuple[float, float, float, float, float, float, float]:
    """(α', β', γ', δ', b_ns', b_ew', φ'): :func:`_rates` with the oil vessel (D.1)–(D.3), the tilt damper
    (D.4) and the flow (D.2), the arithmetic of :func:`.damping.damped_rates_from_frame`.

    ``dp`` = (P_ns, P_ew, k_t·lP, 1/τ, g, apparent driver 1/0); ``valve`` 1 open, 0 closed.
    """  # fmt: skip
    two_b, kappa, lp, lm, ce, se, r, u, lat_on, inv_r = p
    p_ns, p_ew, p_tilt, inv_tau, gravity, apparent = dp
    xi = two_b * (ce * cd + se * sd)
    hh = two_b * (se * cd - ce * sd)
    xi_cb = xi * cb
    inv = 1.0 / (c_phi * xi_cb * hh)
    inv_hh = inv * (c_phi * xi_cb)
    inv_xi_cb = inv * (c_phi * hh)
    tan_phi = s_phi * (inv * (xi_cb * hh))
    ve_r = ve * inv_r
    u1 = -vn * inv_r  # (1.2)
    u2 = u * c_phi + ve_r
    u3 = u * s_phi + ve_r * tan_phi
    w1 = ae - 2 * vn * u * s_phi - ve_r * vn * tan_phi  # (1.14)
    w2 = an + r * u * u * s_phi * c_phi + 2 * ve * u * s_phi + ve_r * ve * tan_phi
    w3 = -2 * ve * u * c_phi - r * u * u * c_phi * c_phi - (ve * ve + vn * vn) * inv_r
    # (D.1): rows z and x of the direction cosines (PHYSICS.md §1.2); W = 0 for the geometric driver.
    z_e, z_n, z_u = -sa * cb, ca * cb, sb
    x_e, x_n, x_u = -ca * cg + sa * sb * sg, -sa * cg - ca * sb * sg, cb * sg
    aw1, aw2, aw3 = apparent * w1, apparent * w2, apparent * w3
    up = gravity + aw3
    inv_g = 1.0 / math.sqrt(aw1 * aw1 + aw2 * aw2 + up * up)  # 1/G, G = |g_eff|
    theta_ns = _asin((aw1 * z_e + aw2 * z_n + up * z_u) * inv_g)
    theta_ew = _asin((aw1 * x_e + aw2 * x_n + up * x_u) * inv_g)
    # (D.3), (D.4): M·ζ̂ = −P_ns b_ns x_U + P_ew b_ew z_U − k_t lP θ_ns, M·x̂* = −P_ns b_ns cos γ,
    # M·ẑ = P_ew b_ew
    m_ns = p_ns * bn
    m_ew = p_ew * be
    m_zeta = m_zeta + (-m_ns * cb * sg + m_ew * sb - p_tilt * theta_ns)
    m_xstar = m_xstar + -m_ns * cg
    m_z = m_z + m_ew
    lm_w1 = lm * w1
    lm_w2 = lm * w2
    pend = lp + lm * w3
    sb_cg = sb * cg
    sb_sg = sb * sg
    q_alpha = lm_w1 * (-sa * sg + ca * sb_cg) + lm_w2 * (ca * sg + sa * sb_cg)  # (1.24)
    q_beta = (lm_w1 * sa - lm_w2 * ca) * cb * cg - pend * sb_cg
    q_gamma = lm_w1 * (ca * cg - sa * sb_sg) + lm_w2 * (sa * cg + ca * sb_sg) - pend * cb * sg
    d_delta = (q_gamma + m_z) * inv_hh
    d_beta = (q_alpha + m_zeta - hh * sb * d_delta) * inv_xi_cb - (u1 * ca + u2 * sa)
    d_alpha = (-q_beta + m_xstar) * inv_xi_cb - (u1 * sa * sb - u2 * ca * sb + u3 * cb) * (inv_xi_cb * xi)
    d_gamma = (kappa * sd * cd - m_y1) * inv_hh - d_alpha * sb - (-u1 * sa * cb + u2 * ca * cb + u3 * sb)
    flow = valve * inv_tau
    return (
        d_alpha, d_beta, d_gamma, d_delta, flow * (theta_ns - bn), flow * (theta_ew - be),  # (D.2)
        lat_on * vn * inv_r,
    )  # fmt: skip


@njit(inline="always", cache=CACHE)
def _par(
    par: np.ndarray, i: Index
) -> tuple[float, float, float, float, float, float, float, float, float, float]:
    """The constants of trajectory i as a tuple of scalars (see :func:`_rates`)."""
    return (
        par[PAR_TWO_B, i], par[PAR_KAPPA, i], par[PAR_LP, i], par[PAR_LM, i], par[PAR_COS_EPS, i],
        par[PAR_SIN_EPS, i], par[PAR_R, i], par[PAR_U, i], par[PAR_LAT_ON, i], par[PAR_INV_R, i],
    )  # fmt: skip


@njit(inline="always", cache=CACHE)
def _dpar(par: np.ndarray, i: Index) -> tuple[float, float, float, float, float, float]:
    """The damping constants of trajectory i (see :func:`_rates6`)."""
    return (
        par[PAR_P_NS, i], par[PAR_P_EW, i], par[PAR_P_TILT, i], par[PAR_INV_TAU, i], par[PAR_GRAVITY, i],
        par[PAR_APPARENT, i],
    )  # fmt: skip


@njit(inline="always", fastmath=_FLAGS, cache=CACHE)
def _stage(
    z0: float,
    z1: float,
    z2: float,
    z3: float,
    z4: float,
    z5: float,
    z6: float,
    tau: float,
    p: tuple,
    dp: tuple,
    mo: tuple,
    m0: float,
    m1: float,
    m2: float,
    m3: float,
    damped: bool,
) -> tuple[float, float, float, float, float, float, float]:
    """The seven rates (α', β', γ', δ', b_ns', b_ew', φ') at (z, tau), every sine and cosine afresh; the
    oil rates are 0 when not ``damped``. ``mo`` = (s, s', t_s, c, c', t_c, valve) of the piece.
    """  # fmt: skip
    ve, vn, ae, an = velocity(tau, mo[0], mo[1], mo[2], mo[3], mo[4], mo[5])
    sa, ca = sincos(z0)
    sb, cb = sincos(z1)
    sg, cg = sincos(z2)
    sd, cd = sincos(z3)
    sp, cp = sincos(z6)
    if damped:
        return _rates6(
            sa, ca, sb, cb, sg, cg, sd, cd, z4, z5, sp, cp, ve, vn, ae, an, p, dp, mo[6], m0, m1, m2, m3
        )
    r0, r1, r2, r3, r4 = _rates(sa, ca, sb, cb, sg, cg, sd, cd, sp, cp, ve, vn, ae, an, p, m0, m1, m2, m3)
    return r0, r1, r2, r3, 0.0, 0.0, r4


@njit(fastmath=_FLAGS, cache=CACHE)
def _rk4_exact(
    y0: float,
    y1: float,
    y2: float,
    y3: float,
    y4: float,
    y5: float,
    y6: float,
    t: float,
    h: float,
    tl: float,
    p: tuple,
    dp: tuple,
    mo: tuple,
    m0: float,
    m1: float,
    m2: float,
    m3: float,
    damped: bool,
) -> tuple[float, float, float, float, float, float, float]:
    """One classical RK4 step from t over h with every sine and cosine evaluated afresh (the reference
    form; used for substeps at breakpoints and for steps whose increments exceed MAX_ROT). The last stage
    is at ``tl``, the left limit of t + h (accelerations may jump there), as :func:`.integrate.simulate`
    does. The state is (α, β, γ, δ, b_ns, b_ew, φ) (the oil unused when not ``damped``); ``mo`` the
    piece of motion (see :func:`_stage`). Scalars and tuples only: no array is aliased."""  # fmt: skip
    h2 = 0.5 * h
    k10, k11, k12, k13, k14, k15, k16 = _stage(
        y0, y1, y2, y3, y4, y5, y6, t, p, dp, mo, m0, m1, m2, m3, damped
    )
    k20, k21, k22, k23, k24, k25, k26 = _stage(
        y0 + h2 * k10, y1 + h2 * k11, y2 + h2 * k12, y3 + h2 * k13, y4 + h2 * k14, y5 + h2 * k15,
        y6 + h2 * k16, t + h2, p, dp, mo, m0, m1, m2, m3, damped,
    )  # fmt: skip
    k30, k31, k32, k33, k34, k35, k36 = _stage(
        y0 + h2 * k20, y1 + h2 * k21, y2 + h2 * k22, y3 + h2 * k23, y4 + h2 * k24, y5 + h2 * k25,
        y6 + h2 * k26, t + h2, p, dp, mo, m0, m1, m2, m3, damped,
    )  # fmt: skip
    k40, k41, k42, k43, k44, k45, k46 = _stage(
        y0 + h * k30, y1 + h * k31, y2 + h * k32, y3 + h * k33, y4 + h * k34, y5 + h * k35,
        y6 + h * k36, tl, p, dp, mo, m0, m1, m2, m3, damped,
    )  # fmt: skip
    h6 = h / 6.0
    return (
        y0 + h6 * (k10 + 2 * k20 + 2 * k30 + k40),
        y1 + h6 * (k11 + 2 * k21 + 2 * k31 + k41),
        y2 + h6 * (k12 + 2 * k22 + 2 * k32 + k42),
        y3 + h6 * (k13 + 2 * k23 + 2 * k33 + k43),
        y4 + h6 * (k14 + 2 * k24 + 2 * k34 + k44),
        y5 + h6 * (k15 + 2 * k25 + 2 * k35 + k45),
        y6 + h6 * (k16 + 2 * k26 + 2 * k36 + k46),
    )


@njit(inline="always", cache=CACHE)
def _piece(mo: np.ndarray, j: Index) -> tuple[float, float, float, float, float, float, float]:
    """Column j of a piece table as (s, s', t_s, c, c', t_c, valve)."""
    return (
        mo[MOT_S, j],
        mo[MOT_SR, j],
        mo[MOT_TS, j],
        mo[MOT_C, j],
        mo[MOT_CR, j],
        mo[MOT_TC, j],
        mo[MOT_VALVE, j],
    )


@njit(inline="always", fastmath=_FLAGS, cache=CACHE)
def _motion3(
    mot: np.ndarray, i: Index, t: float, h2: float, tl: float
) -> tuple[float, float, float, float, float, float, float, float, float, float, float, float]:
    """(v_E, v_N, v_E', v_N') of trajectory i at t, t + h/2 and the left limit of t + h on its present
    piece: one sincos of the course at t, the other two by the piece's rotations through ψ'·h/2 and ψ'·h."""
    s0, sr, ts = mot[MOT_S, i], mot[MOT_SR, i], mot[MOT_TS, i]
    cr = mot[MOT_CR, i]
    sc1, cc1 = sincos(mot[MOT_C, i] + cr * (t - mot[MOT_TC, i]))
    sh, ch, sf, cf = mot[MOT_SH, i], mot[MOT_CH, i], mot[MOT_SF, i], mot[MOT_CF, i]
    sc2 = sc1 * ch + cc1 * sh
    cc2 = cc1 * ch - sc1 * sh
    sc4 = sc1 * cf + cc1 * sf
    cc4 = cc1 * cf - sc1 * sf
    v1 = s0 + sr * (t - ts)
    v2 = s0 + sr * (t + h2 - ts)
    v4 = s0 + sr * (tl - ts)
    return (
        v1 * sc1, v1 * cc1, sr * sc1 + v1 * cc1 * cr, sr * cc1 - v1 * sc1 * cr,
        v2 * sc2, v2 * cc2, sr * sc2 + v2 * cc2 * cr, sr * cc2 - v2 * sc2 * cr,
        v4 * sc4, v4 * cc4, sr * sc4 + v4 * cc4 * cr, sr * cc4 - v4 * sc4 * cr,
    )  # fmt: skip


@njit(parallel=True, fastmath=_FLAGS, cache=CACHE)
def _main4(
    lo: int,
    hi: int,
    state: np.ndarray,
    new: np.ndarray,
    trig: np.ndarray,
    tnew: np.ndarray,
    vel: np.ndarray,
    flag: np.ndarray,
    mom: np.ndarray,
    par: np.ndarray,
    mot: np.ndarray,
    t: float,
    h: float,
    tl: float,
) -> None:
    """One RK4 grid step of trajectories lo..hi−1 (undamped, rows α, β, γ, δ, φ) from ``state`` into
    ``new``; ``tnew`` gets (sin φ, cos φ) and ``vel`` (v_E, v_N) at t + h, ``flag`` 1 where a stage
    increment of an angle exceeded MAX_ROT (that step is then redone by :func:`_rk4_exact`).

    The stage sines and cosines are those of stage 1 turned through the stage increment (:func:`_rot`,
    :func:`_shifted`): four sincos per step instead of sixteen; the ship motion of the four stages comes
    from one sincos (:func:`_motion3`)."""  # fmt: skip
    h2 = 0.5 * h
    h6 = h / 6.0
    ulo = np.uint64(lo)  # an unsigned index: no wraparound code, so LLVM can vectorise
    for ii in prange(hi - lo):
        i = ulo + np.uint64(ii)
        p = _par(par, i)
        m0, m1, m2, m3 = mom[0, i], mom[1, i], mom[2, i], mom[3, i]
        y0, y1, y2, y3, y4 = state[0, i], state[1, i], state[2, i], state[3, i], state[4, i]
        sp, cp = trig[0, i], trig[1, i]
        ve1, vn1, ae1, an1, ve2, vn2, ae2, an2, ve4, vn4, ae4, an4 = _motion3(mot, i, t, h2, tl)
        sa, ca = sincos(y0)
        sb, cb = sincos(y1)
        sg, cg = sincos(y2)
        sd, cd = sincos(y3)
        k10, k11, k12, k13, k14 = _rates(
            sa, ca, sb, cb, sg, cg, sd, cd, sp, cp, ve1, vn1, ae1, an1, p, m0, m1, m2, m3
        )
        d0, d1, d2, d3 = h2 * k10, h2 * k11, h2 * k12, h2 * k13
        sa2, ca2, z0 = _rot(sa, ca, d0)
        sb2, cb2, z1 = _rot(sb, cb, d1)
        sg2, cg2, z2 = _rot(sg, cg, d2)
        sd2, cd2, z3 = _rot(sd, cd, d3)
        big = max(max(z0, z1), max(z2, z3))
        sp2, cp2 = _shifted(sp, cp, h2 * k14)
        k20, k21, k22, k23, k24 = _rates(
            sa2, ca2, sb2, cb2, sg2, cg2, sd2, cd2, sp2, cp2, ve2, vn2, ae2, an2, p, m0, m1, m2, m3
        )
        d0, d1, d2, d3 = h2 * k20, h2 * k21, h2 * k22, h2 * k23
        sa2, ca2, z0 = _rot(sa, ca, d0)
        sb2, cb2, z1 = _rot(sb, cb, d1)
        sg2, cg2, z2 = _rot(sg, cg, d2)
        sd2, cd2, z3 = _rot(sd, cd, d3)
        big = max(big, max(max(z0, z1), max(z2, z3)))
        sp2, cp2 = _shifted(sp, cp, h2 * k24)
        k30, k31, k32, k33, k34 = _rates(
            sa2, ca2, sb2, cb2, sg2, cg2, sd2, cd2, sp2, cp2, ve2, vn2, ae2, an2, p, m0, m1, m2, m3
        )
        d0, d1, d2, d3 = h * k30, h * k31, h * k32, h * k33
        sa2, ca2, z0 = _rot(sa, ca, d0)
        sb2, cb2, z1 = _rot(sb, cb, d1)
        sg2, cg2, z2 = _rot(sg, cg, d2)
        sd2, cd2, z3 = _rot(sd, cd, d3)
        big = max(big, max(max(z0, z1), max(z2, z3)))
        sp2, cp2 = _shifted(sp, cp, h * k34)
        k40, k41, k42, k43, k44 = _rates(
            sa2, ca2, sb2, cb2, sg2, cg2, sd2, cd2, sp2, cp2, ve4, vn4, ae4, an4, p, m0, m1, m2, m3
        )
        new[0, i] = y0 + h6 * (k10 + 2 * k20 + 2 * k30 + k40)
        new[1, i] = y1 + h6 * (k11 + 2 * k21 + 2 * k31 + k41)
        new[2, i] = y2 + h6 * (k12 + 2 * k22 + 2 * k32 + k42)
        new[3, i] = y3 + h6 * (k13 + 2 * k23 + 2 * k33 + k43)
        phi = y4 + h6 * (k14 + 2 * k24 + 2 * k34 + k44)
        new[4, i] = phi
        s_new, c_new = sincos(phi)
        tnew[0, i] = s_new
        tnew[1, i] = c_new
        vel[0, i] = ve4
        vel[1, i] = vn4
        flag[i] = 1.0 if big > MAX_ROT * MAX_ROT else 0.0


@njit(parallel=True, fastmath=_FLAGS, cache=CACHE)
def _main6(
    lo: int,
    hi: int,
    state: np.ndarray,
    new: np.ndarray,
    trig: np.ndarray,
    tnew: np.ndarray,
    vel: np.ndarray,
    flag: np.ndarray,
    mom: np.ndarray,
    par: np.ndarray,
    mot: np.ndarray,
    t: float,
    h: float,
    tl: float,
) -> None:
    """:func:`_main4` for the damped model: rows α, β, γ, δ, b_ns, b_ew, φ and :func:`_rates6`."""
    h2 = 0.5 * h
    h6 = h / 6.0
    ulo = np.uint64(lo)  # an unsigned index: no wraparound code, so LLVM can vectorise
    for ii in prange(hi - lo):
        i = ulo + np.uint64(ii)
        p = _par(par, i)
        dp = _dpar(par, i)
        valve = mot[MOT_VALVE, i]
        m0, m1, m2, m3 = mom[0, i], mom[1, i], mom[2, i], mom[3, i]
        y0, y1, y2, y3 = state[0, i], state[1, i], state[2, i], state[3, i]
        y4, y5, y6 = state[4, i], state[5, i], state[6, i]
        sp, cp = trig[0, i], trig[1, i]
        ve1, vn1, ae1, an1, ve2, vn2, ae2, an2, ve4, vn4, ae4, an4 = _motion3(mot, i, t, h2, tl)
        sa, ca = sincos(y0)
        sb, cb = sincos(y1)
        sg, cg = sincos(y2)
        sd, cd = sincos(y3)
        k10, k11, k12, k13, k14, k15, k16 = _rates6(
            sa, ca, sb, cb, sg, cg, sd, cd, y4, y5, sp, cp, ve1, vn1, ae1, an1, p, dp, valve, m0, m1, m2, m3
        )
        d0, d1, d2, d3 = h2 * k10, h2 * k11, h2 * k12, h2 * k13
        sa2, ca2, z0 = _rot(sa, ca, d0)
        sb2, cb2, z1 = _rot(sb, cb, d1)
        sg2, cg2, z2 = _rot(sg, cg, d2)
        sd2, cd2, z3 = _rot(sd, cd, d3)
        big = max(max(z0, z1), max(z2, z3))
        sp2, cp2 = _shifted(sp, cp, h2 * k16)
        k20, k21, k22, k23, k24, k25, k26 = _rates6(
            sa2, ca2, sb2, cb2, sg2, cg2, sd2, cd2, y4 + h2 * k14, y5 + h2 * k15, sp2, cp2,
            ve2, vn2, ae2, an2, p, dp, valve, m0, m1, m2, m3,
        )  # fmt: skip
        d0, d1, d2, d3 = h2 * k20, h2 * k21, h2 * k22, h2 * k23
        sa2, ca2, z0 = _rot(sa, ca, d0)
        sb2, cb2, z1 = _rot(sb, cb, d1)
        sg2, cg2, z2 = _rot(sg, cg, d2)
        sd2, cd2, z3 = _rot(sd, cd, d3)
        big = max(big, max(max(z0, z1), max(z2, z3)))
        sp2, cp2 = _shifted(sp, cp, h2 * k26)
        k30, k31, k32, k33, k34, k35, k36 = _rates6(
            sa2, ca2, sb2, cb2, sg2, cg2, sd2, cd2, y4 + h2 * k24, y5 + h2 * k25, sp2, cp2,
            ve2, vn2, ae2, an2, p, dp, valve, m0, m1, m2, m3,
        )  # fmt: skip
        d0, d1, d2, d3 = h * k30, h * k31, h * k32, h * k33
        sa2, ca2, z0 = _rot(sa, ca, d0)
        sb2, cb2, z1 = _rot(sb, cb, d1)
        sg2, cg2, z2 = _rot(sg, cg, d2)
        sd2, cd2, z3 = _rot(sd, cd, d3)
        big = max(big, max(max(z0, z1), max(z2, z3)))
        sp2, cp2 = _shifted(sp, cp, h * k36)
        k40, k41, k42, k43, k44, k45, k46 = _rates6(
            sa2, ca2, sb2, cb2, sg2, cg2, sd2, cd2, y4 + h * k34, y5 + h * k35, sp2, cp2,
            ve4, vn4, ae4, an4, p, dp, valve, m0, m1, m2, m3,
        )  # fmt: skip
        new[0, i] = y0 + h6 * (k10 + 2 * k20 + 2 * k30 + k40)
        new[1, i] = y1 + h6 * (k11 + 2 * k21 + 2 * k31 + k41)
        new[2, i] = y2 + h6 * (k12 + 2 * k22 + 2 * k32 + k42)
        new[3, i] = y3 + h6 * (k13 + 2 * k23 + 2 * k33 + k43)
        new[4, i] = y4 + h6 * (k14 + 2 * k24 + 2 * k34 + k44)
        new[5, i] = y5 + h6 * (k15 + 2 * k25 + 2 * k35 + k45)
        phi = y6 + h6 * (k16 + 2 * k26 + 2 * k36 + k46)
        new[6, i] = phi
        s_new, c_new = sincos(phi)
        tnew[0, i] = s_new
        tnew[1, i] = c_new
        vel[0, i] = ve4
        vel[1, i] = vn4
        flag[i] = 1.0 if big > MAX_ROT * MAX_ROT else 0.0


@njit(parallel=True, fastmath=_FLAGS, cache=CACHE)
def _finish(
    lo: int,
    hi: int,
    state: np.ndarray,
    new: np.ndarray,
    trig: np.ndarray,
    tnew: np.ndarray,
    vel: np.ndarray,
    x1s: np.ndarray,
    par: np.ndarray,
    k: int,
    threshold: float,
    metrics: np.ndarray,
    fail_step: np.ndarray,
) -> None:
    """Copy ``new`` into ``state`` (angles and φ, the last row) and update the metrics at t_{k+1}
    (α* of (3.3), x1 of (4.1), also kept in ``x1s``)."""  # fmt: skip
    last = state.shape[0] - 1
    ulo = np.uint64(lo)  # an unsigned index: no wraparound code, so LLVM can vectorise
    for ii in prange(hi - lo):
        i = ulo + np.uint64(ii)
        a = new[0, i]
        phi = new[last, i]
        state[0, i] = a
        state[1, i] = new[1, i]
        state[2, i] = new[2, i]
        state[3, i] = new[3, i]
        state[last, i] = phi
        c_phi = tnew[1, i]
        trig[0, i] = tnew[0, i]
        trig[1, i] = c_phi
        alpha_star = atan2(vel[1, i], par[PAR_R, i] * par[PAR_U, i] * c_phi + vel[0, i])  # (3.3)
        x1 = a - alpha_star
        x1 = x1 - 2 * math.pi * np.floor((x1 + math.pi) / (2 * math.pi))  # wrap to [−π, π)
        ax1 = abs(x1)
        # Branch-free updates (selects, unconditional stores) so that this loop vectorises too.
        m0 = metrics[0, i]
        metrics[0, i] = ax1 if ax1 > m0 else m0
        metrics[1, i] += x1 * x1
        aas = abs(alpha_star)
        m2 = metrics[2, i]
        metrics[2, i] = aas if aas > m2 else m2
        metrics[3, i] += 1.0 if ax1 > threshold else 0.0
        x1s[i] = x1
        bad = not ((a - a == 0.0) & (new[3, i] - new[3, i] == 0.0) & (abs(phi) < par[PAR_LAT_LIMIT, i]))
        previous = fail_step[i]
        fail_step[i] = k if (bad & (previous < 0)) else previous


@njit(inline="always", cache=CACHE)
def _load(state: np.ndarray, i: int) -> tuple[float, float, float, float, float, float, float]:
    """Column i of a state as (α, β, γ, δ, b_ns, b_ew, φ) (zero oil for the undamped rows)."""
    last = state.shape[0] - 1
    oil = last == 6
    return (
        state[0, i], state[1, i], state[2, i], state[3, i], state[4, i] if oil else 0.0,
        state[5, i] if oil else 0.0, state[last, i],
    )  # fmt: skip


@njit(inline="always", cache=CACHE)
def _store(
    new: np.ndarray,
    tnew: np.ndarray,
    i: int,
    y0: float,
    y1: float,
    y2: float,
    y3: float,
    y4: float,
    y5: float,
    y6: float,
) -> None:
    """Write (α, β, γ, δ, b_ns, b_ew, φ) into column i of ``new`` and (sin φ, cos φ) into ``tnew``."""
    last = new.shape[0] - 1
    new[0, i] = y0
    new[1, i] = y1
    new[2, i] = y2
    new[3, i] = y3
    if last == 6:
        new[4, i] = y4
        new[5, i] = y5
    new[last, i] = y6
    s, c = sincos(y6)
    tnew[0, i] = s
    tnew[1, i] = c


@njit(fastmath=_FLAGS, cache=CACHE)
def advance(
    state: np.ndarray,
    new: np.ndarray,
    trig: np.ndarray,
    tnew: np.ndarray,
    vel: np.ndarray,
    x1s: np.ndarray,
    flag: np.ndarray,
    mom: np.ndarray,
    par: np.ndarray,
    mot: np.ndarray,
    pieces: np.ndarray,
    sigma: np.ndarray,
    normals: np.ndarray,
    t_grid: np.ndarray,
    t_left: np.ndarray,
    k_first: int,
    n_steps: int,
    block: int,
    sw_step: np.ndarray,
    sw_traj: np.ndarray,
    sw_piece: np.ndarray,
    sw_ptr: np.ndarray,
    ev_step: np.ndarray,
    ev_traj: np.ndarray,
    ev_t0: np.ndarray,
    ev_t1: np.ndarray,
    ev_t1_left: np.ndarray,
    ev_piece: np.ndarray,
    ev_ptr: np.ndarray,
    threshold: float,
    metrics: np.ndarray,
    fail_step: np.ndarray,
    record_every: int,
    record: np.ndarray,
    read_every: int,
    readings: np.ndarray,
) -> None:
    """Advance every trajectory over the grid steps k_first .. k_first + n_steps − 1.

    The trajectories are taken in blocks of ``block`` (their arrays stay in cache), each over all the
    steps; the loops over a block are ``prange`` loops (numba then marks the arrays as not aliased, which
    lets LLVM vectorise them; one thread suffices). ``state`` (5, N) undamped or (7, N) damped (α, β,
    γ, δ[, b_ns, b_ew], φ), ``trig`` (2, N) sin φ, cos φ of it; ``new``, ``tnew``, ``vel``, ``x1s``,
    ``flag``, ``mom`` are scratch. ``par`` (N_PAR, N) constants; ``mot`` (N_MOT, N) each
    trajectory's present piece of motion, taken from the columns of
    ``pieces`` by the switches (``sw_*``: at step k trajectory i takes piece q; sorted by block, step,
    trajectory; ``sw_ptr[0, b]`` the next and ``sw_ptr[1, b]`` the end of block b's entries, updated).
    ``t_grid[k]`` is t_k, ``t_left[k]`` the left limit of t_{k+1}; ``sigma[j, i]`` is sqrt(S_M,j / Δt)
    and ``normals[n, j, i]`` the standard normals of the n-th step of this call (held over the grid
    step), or ``normals`` has no columns (no random torque). Events (``ev_*``, sorted and pointed to
    like the switches) split a trajectory's step at its breakpoints: it is redone from the old state in
    substeps [t0, t1) on piece ``ev_piece``. After each step the metrics are updated at t_{k+1}:
    ``metrics`` rows max |x1|, Σ x1², max |α*|, steps with |x1| > threshold; ``fail_step[i]`` keeps the
    first step whose state is non-finite or whose |φ| reached the limit; the state is stored in
    ``record[(k + 1) // record_every]`` every ``record_every`` steps (0: never), and x1 in
    ``readings[(k + 1) // read_every]`` every ``read_every`` steps (0: never).
    """  # fmt: skip
    n = state.shape[1]
    ns = state.shape[0]
    damped = ns == 7
    noisy = normals.shape[2] == n
    n_blocks = (n + block - 1) // block
    for b in range(n_blocks):
        lo = b * block
        hi = min(n, lo + block)
        sw = sw_ptr[0, b]
        sw_end = sw_ptr[1, b]
        ev = ev_ptr[0, b]
        ev_end = ev_ptr[1, b]
        for step in range(n_steps):
            k = k_first + step
            t = t_grid[k]
            h = t_grid[k + 1] - t
            tl = t_left[k]
            while sw < sw_end and sw_step[sw] == k:
                i = sw_traj[sw]
                q = sw_piece[sw]
                for r in range(N_MOT):
                    mot[r, i] = pieces[r, q]
                sw += 1
            if noisy:
                for i in range(lo, hi):
                    mom[0, i] = sigma[0, i] * normals[step, 0, i]
                    mom[1, i] = sigma[1, i] * normals[step, 1, i]
                    mom[2, i] = sigma[2, i] * normals[step, 2, i]
                    mom[3, i] = sigma[3, i] * normals[step, 3, i]
            if damped:
                _main6(lo, hi, state, new, trig, tnew, vel, flag, mom, par, mot, t, h, tl)
            else:
                _main4(lo, hi, state, new, trig, tnew, vel, flag, mom, par, mot, t, h, tl)
            # Steps with a breakpoint inside: substeps from the old state, each on its own piece.
            while ev < ev_end and ev_step[ev] == k:
                i = ev_traj[ev]
                y0, y1, y2, y3, y4, y5, y6 = _load(state, i)
                q = ev_piece[ev]
                while ev < ev_end and ev_step[ev] == k and ev_traj[ev] == i:
                    q = ev_piece[ev]
                    s0 = ev_t0[ev]
                    y0, y1, y2, y3, y4, y5, y6 = _rk4_exact(
                        y0, y1, y2, y3, y4, y5, y6, s0, ev_t1[ev] - s0, ev_t1_left[ev], _par(par, i),
                        _dpar(par, i), _piece(pieces, q), mom[0, i], mom[1, i], mom[2, i], mom[3, i], damped,
                    )  # fmt: skip
                    ev += 1
                _store(new, tnew, i, y0, y1, y2, y3, y4, y5, y6)
                ve, vn, _, _ = velocity(
                    t + h, pieces[MOT_S, q], pieces[MOT_SR, q], pieces[MOT_TS, q], pieces[MOT_C, q],
                    pieces[MOT_CR, q], pieces[MOT_TC, q],
                )  # fmt: skip
                vel[0, i] = ve
                vel[1, i] = vn
                flag[i] = 0.0
            # Stage increments beyond MAX_ROT: the step again with every sine and cosine afresh.
            for i in range(lo, hi):
                if flag[i] != 0.0:
                    y0, y1, y2, y3, y4, y5, y6 = _load(state, i)
                    y0, y1, y2, y3, y4, y5, y6 = _rk4_exact(
                        y0, y1, y2, y3, y4, y5, y6, t, h, tl, _par(par, i), _dpar(par, i), _piece(mot, i),
                        mom[0, i], mom[1, i], mom[2, i], mom[3, i], damped,
                    )  # fmt: skip
                    _store(new, tnew, i, y0, y1, y2, y3, y4, y5, y6)
            _finish(lo, hi, state, new, trig, tnew, vel, x1s, par, k, threshold, metrics, fail_step)
            if damped:
                for i in range(lo, hi):
                    state[4, i] = new[4, i]
                    state[5, i] = new[5, i]
            if record_every > 0 and (k + 1) % record_every == 0:
                pos = (k + 1) // record_every
                for r in range(ns):
                    for i in range(lo, hi):
                        record[pos, r, i] = state[r, i]
            if read_every > 0 and (k + 1) % read_every == 0:
                pos = (k + 1) // read_every
                for i in range(lo, hi):
                    readings[pos, i] = x1s[i]
        sw_ptr[0, b] = sw
        ev_ptr[0, b] = ev


def run_serial_py(
    y: np.ndarray, par: np.ndarray, pieces: np.ndarray, q: int, t_grid: np.ndarray, t_left: np.ndarray,
    sw_step: np.ndarray, sw_piece: np.ndarray, ev_step: np.ndarray, ev_t0: np.ndarray, ev_t1: np.ndarray,
    ev_t1_left: np.ndarray, ev_piece: np.ndarray, rec_step: np.ndarray, record: np.ndarray,
) -> None:  # fmt: skip
    """One undamped trajectory from ``y`` (α, β, γ, δ, φ) over the grid ``t_grid`` (``t_left[k]`` the
    left limit of t_{k+1}) on piece column ``q`` of ``pieces``, switching piece before the steps
    ``sw_step`` and split into the substeps ``ev_*`` at breakpoints (as :func:`._batch_kernel.advance`);
    the state (α, β, γ, δ, φ) after step ``rec_step[j] − 1`` goes into ``record[j]`` (sorted; a
    ``rec_step`` of 0 is the start).
    ``par`` the constants of :func:`._batch_kernel._rates` (its first ten ``PAR_*`` rows)."""
    p = (par[0], par[1], par[2], par[3], par[4], par[5], par[6], par[7], par[8], par[9])
    dp = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    y0, y1, y2, y3, y6 = y[0], y[1], y[2], y[3], y[4]
    y4 = y5 = 0.0
    j = 0
    while j < rec_step.shape[0] and rec_step[j] == 0:
        record[j, 0], record[j, 1], record[j, 2], record[j, 3], record[j, 4] = y0, y1, y2, y3, y6
        j += 1
    sw = 0
    ev = 0
    for k in range(t_grid.shape[0] - 1):
        while sw < sw_step.shape[0] and sw_step[sw] == k:
            q = sw_piece[sw]
            sw += 1
        if ev < ev_step.shape[0] and ev_step[ev] == k:
            while ev < ev_step.shape[0] and ev_step[ev] == k:
                s0 = ev_t0[ev]
                y0, y1, y2, y3, y4, y5, y6 = _rk4_exact(
                    y0, y1, y2, y3, y4, y5, y6, s0, ev_t1[ev] - s0, ev_t1_left[ev], p, dp,
                    _piece(pieces, ev_piece[ev]), 0.0, 0.0, 0.0, 0.0, False,
                )  # fmt: skip
                ev += 1
        else:
            t = t_grid[k]
            y0, y1, y2, y3, y4, y5, y6 = _rk4_exact(
                y0, y1, y2, y3, y4, y5, y6, t, t_grid[k + 1] - t, t_left[k], p, dp, _piece(pieces, q),
                0.0, 0.0, 0.0, 0.0, False,
            )  # fmt: skip
        while j < rec_step.shape[0] and rec_step[j] == k + 1:
            record[j, 0], record[j, 1], record[j, 2], record[j, 3], record[j, 4] = y0, y1, y2, y3, y6
            j += 1


run_serial = njit(fastmath=_FLAGS, cache=CACHE)(run_serial_py)
