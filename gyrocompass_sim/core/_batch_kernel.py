"""Compiled (numba) kernel of the batch integrator: RK4 of (1.25) over N independent trajectories.

Everything here is scalar arithmetic inside one loop over the trajectories, so that LLVM vectorises
the loop (AVX2/AVX-512): sin/cos and atan are our own branch-free polynomials (Cody–Waite reduction
and Taylor series to < 1e-17; Cephes atan), no libm call sits in the hot loop. The formulas are those
of :mod:`.dynamics` (PHYSICS.md §3, §4, §5.3) written out; :mod:`.batch` is the documented front.

State layout: ``state[j, i]`` for trajectory i with j = 0..3 the angles (α, β, γ, δ) and j = 4 the
latitude φ (all rad). A damped model with a state of 6 adds rows before φ and terms in
:func:`_rates`; the loops below only see ``N_ANGLES``.

Per-trajectory constants, ``par[j, i]`` (SI): see ``PAR_*`` below. Motion, ``mot[j, i]``: one speed
ramp and one course ramp (see :class:`.batch.Manoeuvre`), ``MOT_*``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

N_ANGLES = 4
CACHE = not bool(__import__("os").environ.get("GYROCOMPASS_NO_JIT_CACHE"))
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
    PAR_LAT_LIMIT,
    PAR_INV_R,
) = range(11)
N_PAR = 11
MAX_DPHI = 0.01
"""Largest latitude change over a step, |v_N|·step/R [rad], for which :func:`_shifted` is exact."""
# mot rows
MOT_SPEED, MOT_COURSE, MOT_S_RATE, MOT_S_T0, MOT_S_T1, MOT_C_RATE, MOT_C_T0, MOT_C_T1 = range(8)
N_MOT = 8

_FLAGS = {"contract"}  # FMA contraction only (no reassociation: it would undo Cody–Waite). Contraction is
# decided on the scalar IR before vectorisation, so the vector body and the scalar remainder of a loop give
# the same bits: a trajectory does not depend on its place in the batch (tested); it doubles the throughput.

# π/2 in three 33-bit parts (fdlibm): k·PIO2_1 and k·PIO2_2 are exact for |k| < 2**20.
PIO2_1 = 1.57079632673412561417e00
PIO2_2 = 6.07710050630396597660e-11
PIO2_3 = 2.02226624871116645580e-21
TWO_OVER_PI = 0.63661977236758134308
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


@njit(fastmath=_FLAGS, cache=CACHE)
def sincos(x: float) -> tuple[float, float]:
    """(sin x, cos x) to ~1 ulp for |x| < 1e5 rad, without a library call (vectorisable)."""
    k = math.floor(x * TWO_OVER_PI + 0.5)
    r = ((x - k * PIO2_1) - k * PIO2_2) - k * PIO2_3  # |r| ≤ π/4
    z = r * r
    # Taylor series; the first omitted terms are r^19/19! and r^18/18! < 1e-17 for |r| ≤ π/4.
    s = r + r * z * (
        -1.0 / 6.0
        + z
        * (
            1.0 / 120.0
            + z
            * (
                -1.0 / 5040.0
                + z
                * (
                    1.0 / 362880.0
                    + z
                    * (
                        -1.0 / 39916800.0
                        + z
                        * (1.0 / 6227020800.0 + z * (-1.0 / 1307674368000.0 + z * (1.0 / 355687428096000.0)))
                    )
                )
            )
        )
    )
    c = (
        1.0
        - 0.5 * z
        + z
        * z
        * (
            1.0 / 24.0
            + z
            * (
                -1.0 / 720.0
                + z
                * (
                    1.0 / 40320.0
                    + z
                    * (
                        -1.0 / 3628800.0
                        + z * (1.0 / 479001600.0 + z * (-1.0 / 87178291200.0 + z * (1.0 / 20922789888000.0)))
                    )
                )
            )
        )
    )
    q = k - 4.0 * math.floor(k * 0.25)  # quadrant 0..3
    odd = q == 1.0 or q == 3.0
    sin_x = c if odd else s
    cos_x = s if odd else c
    if q >= 2.0:
        sin_x = -sin_x
    if q == 1.0 or q == 2.0:
        cos_x = -cos_x
    return sin_x, cos_x


@njit(fastmath=_FLAGS, cache=CACHE)
def atan2(y: float, x: float) -> float:
    """atan2(y, x) to ~1 ulp (Cephes atan with the quadrant of (x, y)), vectorisable."""
    ratio = y / x if x != 0.0 else (math.inf if y >= 0.0 else -math.inf)
    a = abs(ratio)
    big = a > _T3P8
    mid = a > 0.66
    base = math.pi / 2 if big else (math.pi / 4 if mid else 0.0)
    extra = _MOREBITS if big else (0.5 * _MOREBITS if mid else 0.0)
    xr = -1.0 / a if big else ((a - 1.0) / (a + 1.0) if mid else a)
    if big and a == math.inf:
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
def velocity(
    tau: float, mo: tuple[float, float, float, float, float, float, float, float]
) -> tuple[float, float, float, float]:
    """(v_E, v_N, v_E', v_N') at time tau of one speed ramp and one course ramp: v_E = v sin ψ,
    v_N = v cos ψ (§3). ``mo`` = (speed, course, speed rate, ramp start, ramp end, turn rate, turn
    start, turn end): scalars only, so that no array reference is counted inside the hot loop."""
    speed, course, s_rate, s_t0, s_t1, c_rate, c_t0, c_t1 = mo
    dv = 0.0
    if tau >= s_t0:
        speed = speed + s_rate * (min(tau, s_t1) - s_t0)
        if tau < s_t1:
            dv = s_rate
    dpsi = 0.0
    if tau >= c_t0:
        course = course + c_rate * (min(tau, c_t1) - c_t0)
        if tau < c_t1:
            dpsi = c_rate
    s, c = sincos(course)
    return speed * s, speed * c, dv * s + speed * c * dpsi, dv * c - speed * s * dpsi


@njit(inline="always", fastmath=_FLAGS, cache=CACHE)
def _rates(
    a: float,
    b: float,
    g: float,
    d: float,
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
    """(α', β', γ', δ', φ') of (1.25) solved as in PHYSICS.md §5.3, frame (1.2) and W (1.14), v_ζ = 0.

    ``p`` = (2B, κ, lP, lm, cos ε, sin ε, R, U, latitude on 1/0, 1/R); (s_phi, c_phi) = (sin φ, cos φ).
    The four divisions of §5.3 (by cos φ, Ξ cos β, H) share one reciprocal.
    """
    two_b, kappa, lp, lm, ce, se, r, u, lat_on, inv_r = p
    sa, ca = sincos(a)
    sb, cb = sincos(b)
    sg, cg = sincos(g)
    sd, cd = sincos(d)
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
def _shifted(s: float, c: float, dphi: float) -> tuple[float, float]:
    """(sin(φ + dφ), cos(φ + dφ)) from (sin φ, cos φ) for a latitude stage increment |dφ| ≤ MAX_DPHI:
    the series of sin dφ and cos dφ stop at dφ^5/5! and dφ^6/6! (next terms < 1e-18)."""
    z = dphi * dphi
    sd = dphi * (1.0 - z * (1.0 / 6.0 - z * (1.0 / 120.0)))
    cd = 1.0 - z * (0.5 - z * (1.0 / 24.0 - z * (1.0 / 720.0)))
    return s * cd + c * sd, c * cd - s * sd


@njit(inline="always", fastmath=_FLAGS, cache=CACHE)
def _rk4(
    y0: float,
    y1: float,
    y2: float,
    y3: float,
    y4: float,
    t: float,
    h: float,
    t_end_left: float,
    p: tuple[float, float, float, float, float, float, float, float, float, float],
    mo: tuple[float, float, float, float, float, float, float, float],
    m0: float,
    m1: float,
    m2: float,
    m3: float,
) -> tuple[float, float, float, float, float]:
    """One classical RK4 step from t over h; the last stage at ``t_end_left``, the left limit of t + h
    (accelerations may jump there), exactly as :func:`.integrate.simulate` does. ``p``: the
    constants of :func:`_rates`; ``mo``: the arguments of :func:`velocity` after tau."""
    h2 = 0.5 * h
    sp, cp = sincos(y4)
    ve, vn, ae, an = velocity(t, mo)
    k10, k11, k12, k13, k14 = _rates(y0, y1, y2, y3, sp, cp, ve, vn, ae, an, p, m0, m1, m2, m3)
    ve, vn, ae, an = velocity(t + h2, mo)
    s2, c2 = _shifted(sp, cp, h2 * k14)
    k20, k21, k22, k23, k24 = _rates(
        y0 + h2 * k10, y1 + h2 * k11, y2 + h2 * k12, y3 + h2 * k13, s2, c2,
        ve, vn, ae, an, p, m0, m1, m2, m3,
    )  # fmt: skip
    s3, c3 = _shifted(sp, cp, h2 * k24)
    k30, k31, k32, k33, k34 = _rates(
        y0 + h2 * k20, y1 + h2 * k21, y2 + h2 * k22, y3 + h2 * k23, s3, c3,
        ve, vn, ae, an, p, m0, m1, m2, m3,
    )  # fmt: skip
    ve, vn, ae, an = velocity(t_end_left, mo)
    s4, c4 = _shifted(sp, cp, h * k34)
    k40, k41, k42, k43, k44 = _rates(
        y0 + h * k30, y1 + h * k31, y2 + h * k32, y3 + h * k33, s4, c4,
        ve, vn, ae, an, p, m0, m1, m2, m3,
    )  # fmt: skip
    h6 = h / 6.0
    return (
        y0 + h6 * (k10 + 2 * k20 + 2 * k30 + k40),
        y1 + h6 * (k11 + 2 * k21 + 2 * k31 + k41),
        y2 + h6 * (k12 + 2 * k22 + 2 * k32 + k42),
        y3 + h6 * (k13 + 2 * k23 + 2 * k33 + k43),
        y4 + h6 * (k14 + 2 * k24 + 2 * k34 + k44),
    )


@njit(inline="always", cache=CACHE)
def _par(
    par: np.ndarray, i: int
) -> tuple[float, float, float, float, float, float, float, float, float, float]:
    """The constants of trajectory i as a tuple of scalars (see :func:`_rates`)."""
    return (
        par[PAR_TWO_B, i], par[PAR_KAPPA, i], par[PAR_LP, i], par[PAR_LM, i], par[PAR_COS_EPS, i],
        par[PAR_SIN_EPS, i], par[PAR_R, i], par[PAR_U, i], par[PAR_LAT_ON, i], par[PAR_INV_R, i],
    )  # fmt: skip


@njit(inline="always", cache=CACHE)
def _mot(mot: np.ndarray, i: int) -> tuple[float, float, float, float, float, float, float, float]:
    """The manoeuvre of trajectory i as a tuple of scalars (see :func:`velocity`)."""
    return (
        mot[MOT_SPEED, i], mot[MOT_COURSE, i], mot[MOT_S_RATE, i], mot[MOT_S_T0, i], mot[MOT_S_T1, i],
        mot[MOT_C_RATE, i], mot[MOT_C_T0, i], mot[MOT_C_T1, i],
    )  # fmt: skip


@njit(parallel=True, fastmath=_FLAGS, cache=CACHE)
def _step_all(
    state: np.ndarray,
    new: np.ndarray,
    par: np.ndarray,
    mot: np.ndarray,
    sigma: np.ndarray,
    normals: np.ndarray,
    step: int,
    t: float,
    h: float,
    tl: float,
) -> None:
    """One RK4 grid step of every trajectory from ``state`` into ``new``. ``prange`` lets numba mark
    the arrays as not aliased, which is what allows LLVM to vectorise the loop (one thread suffices)."""
    n = state.shape[1]
    if normals.shape[2] == n:
        for i in prange(n):
            y0, y1, y2, y3, y4 = _rk4(
                state[0, i], state[1, i], state[2, i], state[3, i], state[4, i],
                t, h, tl, _par(par, i), _mot(mot, i),
                sigma[0, i] * normals[step, 0, i], sigma[1, i] * normals[step, 1, i],
                sigma[2, i] * normals[step, 2, i], sigma[3, i] * normals[step, 3, i],
            )  # fmt: skip
            new[0, i] = y0
            new[1, i] = y1
            new[2, i] = y2
            new[3, i] = y3
            new[4, i] = y4
    else:
        for i in prange(n):
            y0, y1, y2, y3, y4 = _rk4(
                state[0, i], state[1, i], state[2, i], state[3, i], state[4, i],
                t, h, tl, _par(par, i), _mot(mot, i), 0.0, 0.0, 0.0, 0.0,
            )  # fmt: skip
            new[0, i] = y0
            new[1, i] = y1
            new[2, i] = y2
            new[3, i] = y3
            new[4, i] = y4


@njit(parallel=True, fastmath=_FLAGS, cache=CACHE)
def _update_all(
    state: np.ndarray,
    new: np.ndarray,
    par: np.ndarray,
    mot: np.ndarray,
    t1: float,
    k: int,
    threshold: float,
    metrics: np.ndarray,
    fail_step: np.ndarray,
) -> None:
    """Copy ``new`` into ``state`` and update the metrics at t1 = t_{k+1} (α* of (3.3), x1 of (4.1))."""
    n = state.shape[1]
    for i in prange(n):
        a = new[0, i]
        phi = new[4, i]
        state[0, i] = a
        state[1, i] = new[1, i]
        state[2, i] = new[2, i]
        state[3, i] = new[3, i]
        state[4, i] = phi
        ve, vn, _, _ = velocity(t1, _mot(mot, i))
        _, c_phi = sincos(phi)
        alpha_star = atan2(vn, par[PAR_R, i] * par[PAR_U, i] * c_phi + ve)  # (3.3)
        x1 = a - alpha_star
        x1 = x1 - 2 * math.pi * math.floor((x1 + math.pi) / (2 * math.pi))  # wrap to [−π, π)
        ax1 = abs(x1)
        # Branch-free updates (selects, unconditional stores) so that this loop vectorises too.
        m0 = metrics[0, i]
        metrics[0, i] = ax1 if ax1 > m0 else m0
        metrics[1, i] += x1 * x1
        aas = abs(alpha_star)
        m2 = metrics[2, i]
        metrics[2, i] = aas if aas > m2 else m2
        metrics[3, i] += 1.0 if ax1 > threshold else 0.0
        bad = not ((a - a == 0.0) & (new[3, i] - new[3, i] == 0.0) & (abs(phi) < par[PAR_LAT_LIMIT, i]))
        previous = fail_step[i]
        fail_step[i] = k if (bad & (previous < 0)) else previous


@njit(fastmath=_FLAGS, cache=CACHE)
def advance(
    state: np.ndarray,
    new: np.ndarray,
    par: np.ndarray,
    mot: np.ndarray,
    sigma: np.ndarray,
    normals: np.ndarray,
    t_grid: np.ndarray,
    t_left: np.ndarray,
    k_first: int,
    n_steps: int,
    ev_step: np.ndarray,
    ev_traj: np.ndarray,
    ev_t0: np.ndarray,
    ev_t1: np.ndarray,
    ev_t1_left: np.ndarray,
    ev_pos: int,
    threshold: float,
    metrics: np.ndarray,
    fail_step: np.ndarray,
    record_every: int,
    record: np.ndarray,
    record_pos: int,
) -> tuple[int, int]:
    """Advance every trajectory over the grid steps k_first .. k_first + len(normals) − 1.

    ``t_grid[k]`` is the grid time t_k, ``t_left[k]`` the left limit of t_{k+1}; ``sigma[j, i]`` is
    sqrt(S_M,j / Δt) and ``normals[n, j, i]`` the standard normals of the n-th step of this call
    (moments held over the grid step). Events (``ev_*``, sorted by step, from ``ev_pos``) split a
    trajectory's step at its breakpoints: it is redone from the old state in substeps. After each
    step the metrics are updated at t_{k+1}: ``metrics`` rows are max |x1|, Σ x1², max |α*|, steps
    with |x1| > threshold. ``fail_step[i]`` keeps the first step whose state is non-finite or whose
    |φ| reached the limit. Returns the next event and record positions.
    """
    n = state.shape[1]
    noisy = normals.shape[2] == n
    for step in range(n_steps):
        k = k_first + step
        t = t_grid[k]
        t1 = t_grid[k + 1]
        _step_all(state, new, par, mot, sigma, normals, step, t, t1 - t, t_left[k])
        while ev_pos < ev_step.shape[0] and ev_step[ev_pos] == k:
            i = ev_traj[ev_pos]
            y0, y1, y2, y3, y4 = state[0, i], state[1, i], state[2, i], state[3, i], state[4, i]
            m0 = m1 = m2 = m3 = 0.0
            if noisy:
                m0 = sigma[0, i] * normals[step, 0, i]
                m1 = sigma[1, i] * normals[step, 1, i]
                m2 = sigma[2, i] * normals[step, 2, i]
                m3 = sigma[3, i] * normals[step, 3, i]
            while ev_pos < ev_step.shape[0] and ev_step[ev_pos] == k and ev_traj[ev_pos] == i:
                s0 = ev_t0[ev_pos]
                y0, y1, y2, y3, y4 = _rk4(
                    y0, y1, y2, y3, y4, s0, ev_t1[ev_pos] - s0, ev_t1_left[ev_pos],
                    _par(par, i), _mot(mot, i), m0, m1, m2, m3,
                )  # fmt: skip
                ev_pos += 1
            new[0, i] = y0
            new[1, i] = y1
            new[2, i] = y2
            new[3, i] = y3
            new[4, i] = y4
        _update_all(state, new, par, mot, t1, k, threshold, metrics, fail_step)
        if record_every > 0 and (k + 1) % record_every == 0:
            record[record_pos] = state
            record_pos += 1
    return ev_pos, record_pos


@njit(fastmath=_FLAGS, cache=CACHE)
def run_serial(
    y: np.ndarray,
    par: np.ndarray,
    mot: np.ndarray,
    t_grid: np.ndarray,
    t_left: np.ndarray,
    ev_step: np.ndarray,
    ev_t0: np.ndarray,
    ev_t1: np.ndarray,
    ev_t1_left: np.ndarray,
    record_every: int,
    record: np.ndarray,
) -> None:
    """One noise-free trajectory (column 0 of ``par``, ``mot``) from state ``y`` (5,) over the whole
    grid in one compiled loop, the state stored in ``record[j]`` every ``record_every`` steps
    (``record[0]`` is the start). Events as in :func:`advance` (this trajectory's only)."""
    p = _par(par, 0)
    mo = _mot(mot, 0)
    y0, y1, y2, y3, y4 = y[0], y[1], y[2], y[3], y[4]
    record[0, 0], record[0, 1], record[0, 2], record[0, 3], record[0, 4] = y0, y1, y2, y3, y4
    ev_pos = 0
    pos = 1
    for k in range(t_grid.shape[0] - 1):
        if ev_pos < ev_step.shape[0] and ev_step[ev_pos] == k:
            while ev_pos < ev_step.shape[0] and ev_step[ev_pos] == k:
                s0 = ev_t0[ev_pos]
                y0, y1, y2, y3, y4 = _rk4(
                    y0, y1, y2, y3, y4, s0, ev_t1[ev_pos] - s0, ev_t1_left[ev_pos], p, mo, 0.0, 0.0, 0.0, 0.0
                )
                ev_pos += 1
        else:
            t = t_grid[k]
            y0, y1, y2, y3, y4 = _rk4(
                y0, y1, y2, y3, y4, t, t_grid[k + 1] - t, t_left[k], p, mo, 0.0, 0.0, 0.0, 0.0
            )
        if (k + 1) % record_every == 0:
            record[pos, 0], record[pos, 1], record[pos, 2], record[pos, 3], record[pos, 4] = (
                y0,
                y1,
                y2,
                y3,
                y4,
            )
            pos += 1
