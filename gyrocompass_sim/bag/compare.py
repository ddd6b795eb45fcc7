"""Offline comparison of a recording with the analytic results (``gyrocompass-sim compare``).

Reads the compass node's topics from a bag (``fix``, ``vel``, ``heading/deviation``, ``diagnostics``)
and checks them against theory:

- **velocity deviation**: ``heading/deviation.x`` against α* of (3.3) recomputed from the recorded
  inputs at the same stamps, and against (3.3) of the velocity the compass had at each output (rebuilt
  from the recorded inputs with its estimator: like with like, whatever the input noise);
- **ballistic deviation**: ``heading/deviation.y`` against an independent re-simulation of the
  recorded inputs with the core (velocity through a cubic spline, accelerations its derivative,
  DOP853), and against the linear theory (4.3), reporting where the linear theory departs (§8.1);
- **fixed foundation**: the natural frequencies estimated from the recording (Prony's method) against
  ω1, ω2 of (5.14);
- **random torque** (several bags with the same inputs and different seeds): the spread of x1..x4
  over the bags against (6.9);
- **space gyrocompass**: β and γ stay at zero and α follows α* (3.8).

On a real voyage (measured, noisy inputs: :func:`~.voyage_checks.measured_inputs`) the interpolation
and spline re-simulation checks would test the inputs' noise, not the compass: they are information, x1
is set beside the core on a smooth fit of the track, and a logged heading (``heading/reference``) beside
the simulated one (:mod:`.voyage_checks`).

Each check has a tolerance; :func:`compare` returns a :class:`Report` whose ``passed`` is False when a
check exceeds it. Tolerances are stated with their reason in :data:`TOLERANCES`.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..core import (
    MotionInput,
    ParameterError,
    fixed_foundation,
    resolve,
    simulate,
    velocity_deviation,
)
from ..core.damping import Valve
from ..core.params import CompassParameters, Damping
from ..core.recorded import RecordedMotion
from ..plots import no_wrap
from ..rosmsg.contract import (
    DAMPING_KEYS,
    FLAGGED_VARIANCE,
    KEY_BETA,
    KEY_COMPASS,
    KEY_CORRECTION,
    KEY_DAMPING,
    KEY_DAMPING_DRIVER,
    KEY_DAMPING_K_EW,
    KEY_DAMPING_K_NS,
    KEY_DAMPING_K_T,
    KEY_DAMPING_TAU,
    KEY_DELTA,
    KEY_DELTA_STAR,
    KEY_EPSILON,
    KEY_GAMMA,
    KEY_OUTPUT_TIME,
    KEY_START,
    KEY_START_ERROR,
    KEY_STARTED_AT,
    KEY_VALVE,
    MESSAGE_TYPES,
    STATE_KEYS,
    TOPIC_DEVIATION,
    TOPIC_DIAGNOSTICS,
    TOPIC_FIX,
    TOPIC_HEADING,
    TOPIC_TRUE,
    TOPIC_VEL,
    decode_deviation,
    diagnostics_values,
    imu_heading,
    is_flagged,
    stamp_s,
)
from .bagio import BagError, bag_info, deserialize, fully_qualified, read_bag
from .voyage_checks import ESTIMATOR_KEYS

__all__ = ["FLAGGED_VARIANCE", "Recording", "compare", "load", "write_report"]
ARCMIN = 60.0 * 180.0 / math.pi

TOLERANCES: dict[str, tuple[float, str]] = {
    "velocity_deviation_rad": (
        2e-5,
        "α* is evaluated by the node from its velocity fit at the state time and here from the recorded "
        "samples interpolated linearly; 2e-5 rad (4″) covers interpolation between samples in a 1°/s turn",
    ),
    "ballistic_relative": (
        0.01,
        "the node integrates RK4 on accelerations from its 4 s velocity fit with the motion held over each "
        "tick; the re-simulation uses a spline and DOP853: their difference stays within 1 % of the peak "
        "|x1| (measured 0.2 % in the paper's circulation at 1 Hz), plus the floor below",
    ),
    "ballistic_floor_rad": (2e-5, "absolute part of the ballistic-deviation tolerance"),
    "frequency_relative": (
        0.01,
        "Prony's estimate on a few hours of a noise-free recording resolves ω1, ω2 to ≪ 1 %; (5.14) itself "
        "uses P − mRU²cos²φ ≈ P (5.8), an error below 0.1 %",
    ),
    "space_tilt_rad": (
        1e-6,
        "(3.8): β and γ stay 0 for any manoeuvre; measured ≤ 3.3e-7 rad in the circulation",
    ),
    "space_alpha_rad": (
        3e-5,
        "(3.8) is exact for consistent inputs; the node's centred quadratic fit over T = 4 s passes a "
        "turn at rate w with the gain 1 − (wT/2)²/10, so in the paper's 1°/s turn it sees 1.2e-4 too "
        "little acceleration for its velocity, which leaves ~1e-5 rad in α − α*",
    ),
    "variance_sigmas": (
        3.0,
        "the sample variance of N normal draws has a relative standard deviation sqrt(2/(N−1)); a ratio "
        "to (6.9) within 3 of them passes; the check needs N ≥ 20 bags, for with fewer the tolerance is ≥ 1 "
        "and a set without any random torque (ratio 0) would pass",
    ),
}
NOT_ENOUGH_BAGS = "not enough bags"
"""Name of the failing check of a random-torque set too small for the variance check to be able to fail."""


def min_bags_for_variance_check(sigmas: float | None = None) -> int:
    """Fewest bags N for which the variance check can fail on a set without random torque.

    The check passes when |ratio − 1| ≤ sigmas·sqrt(2/(N−1)); with no torque the ratio is 0, so it can
    fail only if sigmas·sqrt(2/(N−1)) < 1, i.e. N − 1 > 2·sigmas²: N = floor(2·sigmas²) + 2
    (20 at the 3 sigmas used).
    """
    k = TOLERANCES["variance_sigmas"][0] if sigmas is None else sigmas
    return math.floor(2.0 * k * k) + 2


@dataclass
class Recording:
    """The compass topics of one bag as arrays (times in s of the bag clock, angles in rad)."""

    path: Path
    fix_t: np.ndarray
    latitude: np.ndarray
    vel_t: np.ndarray
    v_east: np.ndarray
    v_north: np.ndarray
    dev_t: np.ndarray
    alpha_star: np.ndarray
    ballistic: np.ndarray
    total: np.ndarray
    diag_t: np.ndarray
    diag: dict[str, np.ndarray]
    meta: dict[str, str]
    flagged: int = 0
    """Outputs the node flagged invalid (heading variance ≥ FLAGGED_VARIANCE), left out of the checks."""
    flagged_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """Stamps [s] of the flagged outputs (shaded in the plots)."""
    heading_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    heading: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """The published heading [rad, clockwise from North] of the unflagged outputs, at heading_t [s]."""
    true_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    true_heading: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """heading/true (the simulated ship's heading, its course over ground) [rad] at true_t [s] (if any)."""

    @property
    def speed_max(self) -> float:
        """Largest recorded speed over ground [m/s]."""
        return float(np.max(np.hypot(self.v_east, self.v_north))) if self.vel_t.size else 0.0


def load(path: str | Path, fix_topic: str = TOPIC_FIX, vel_topic: str = TOPIC_VEL) -> Recording:
    """Read the compass topics of a bag; raises :class:`BagError` when one is missing or mistyped."""
    info = bag_info(path)
    roles = [
        ("--fix-topic", fix_topic, MESSAGE_TYPES[TOPIC_FIX]),
        ("--vel-topic", vel_topic, MESSAGE_TYPES[TOPIC_VEL]),
        ("the deviation topic", TOPIC_DEVIATION, MESSAGE_TYPES[TOPIC_DEVIATION]),
        ("the diagnostics topic", TOPIC_DIAGNOSTICS, MESSAGE_TYPES[TOPIC_DIAGNOSTICS]),
        ("the heading topic", TOPIC_HEADING, MESSAGE_TYPES[TOPIC_HEADING]),
    ]
    expected: dict[str, str] = {}
    for role, topic, msgtype in roles:
        name = fully_qualified(topic)
        actual = info.topic(topic).msgtype
        if actual != msgtype:
            raise BagError(f"{path}: {role} {topic} has type {actual}, expected {msgtype}")
        if name in expected:
            raise BagError(f"{path}: {role} {topic} is also used for another input; give distinct topics")
        expected[name] = msgtype
    fix, vel, dev, diag_rows, flagged, headings, true = [], [], [], [], set(), [], []
    if any(fully_qualified(t.name) == fully_qualified(TOPIC_TRUE) for t in info.topics):
        if info.topic(TOPIC_TRUE).msgtype == MESSAGE_TYPES[TOPIC_TRUE]:
            expected[fully_qualified(TOPIC_TRUE)] = MESSAGE_TYPES[TOPIC_TRUE]
    meta: dict[str, str] = {}
    for message in read_bag(path, topics=list(expected)):
        msg = deserialize(message)
        topic = fully_qualified(message.topic)
        if topic == fully_qualified(fix_topic):
            if msg.status.status >= 0 and math.isfinite(msg.latitude):
                fix.append((stamp_s(msg), math.radians(msg.latitude)))
        elif topic == fully_qualified(vel_topic):
            vel.append((stamp_s(msg), msg.twist.linear.x, msg.twist.linear.y))
        elif topic == fully_qualified(TOPIC_DEVIATION):
            dev.append((stamp_s(msg), *decode_deviation(msg)))
        elif topic == fully_qualified(TOPIC_TRUE):
            true.append((stamp_s(msg), imu_heading(msg)))
        elif topic == fully_qualified(TOPIC_HEADING):
            if is_flagged(msg):
                flagged.add(stamp_s(msg))
            else:
                headings.append((stamp_s(msg), imu_heading(msg)))
        else:
            values = diagnostics_values(msg)
            if values is None or KEY_BETA not in values:
                continue
            for key in (
                KEY_COMPASS,
                KEY_EPSILON,
                KEY_START,
                KEY_STARTED_AT,
                KEY_CORRECTION,
                KEY_OUTPUT_TIME,
                KEY_VALVE,
                KEY_START_ERROR,
                *DAMPING_KEYS,
                *ESTIMATOR_KEYS,
            ):
                if key in values:
                    meta[key] = values[key]
            diag_rows.append((stamp_s(msg), values))
    if len(dev) < 4 or len(vel) < 4 or not fix:
        raise BagError(
            f"{path}: too few compass messages (deviation {len(dev)}, vel {len(vel)}, fix {len(fix)})"
        )
    fix_a, vel_a = np.array(fix), np.array(vel)
    dev_all = len(dev)
    dev_a = np.array([row for row in dev if row[0] not in flagged])
    if len(dev_a) < 4:
        raise BagError(f"{path}: fewer than 4 valid compass outputs ({dev_all} in all, the rest flagged)")
    diag = {k: np.array([float(v[k]) for _, v in diag_rows]) for k in STATE_KEYS}
    return Recording(
        path=Path(path),
        fix_t=fix_a[:, 0],
        latitude=fix_a[:, 1],
        vel_t=vel_a[:, 0],
        v_east=vel_a[:, 1],
        v_north=vel_a[:, 2],
        dev_t=dev_a[:, 0],
        alpha_star=dev_a[:, 1],
        ballistic=dev_a[:, 2],
        total=dev_a[:, 3],
        diag_t=np.array([t for t, _ in diag_rows]),
        diag=diag,
        meta=meta,
        flagged=dev_all - len(dev_a),
        flagged_t=np.array(sorted(flagged)),
        heading_t=np.array([t for t, _ in headings]),
        heading=np.array([h for _, h in headings]),
        true_t=np.array([t for t, _ in true]),
        true_heading=np.array([h for _, h in true]),
    )


def compass_of(recording: Recording, compass: str | None = None) -> CompassParameters:
    """The compass the node ran: name and ε from its diagnostics, unless ``compass`` is given."""
    name = compass or recording.meta.get(KEY_COMPASS, "roitenberg1964")
    epsilon = recording.meta.get(KEY_EPSILON)
    params = resolve(name, math.radians(60.0), epsilon=math.radians(float(epsilon)) if epsilon else None)
    if compass is None:
        params = params.with_damping(recorded_damping(recording))
    return params


def recorded_damping(recording: Recording) -> Damping | None:
    """The damping of the diagnostics (None: undamped, or a recording from before damping existed)."""
    meta = recording.meta
    if meta.get(KEY_DAMPING, "none") == "none":
        return None
    return Damping(
        k_ns=float(meta[KEY_DAMPING_K_NS]),
        k_ew=float(meta[KEY_DAMPING_K_EW]),
        tau=float(meta[KEY_DAMPING_TAU]),
        k_t=float(meta[KEY_DAMPING_K_T]),
        driver=meta[KEY_DAMPING_DRIVER],
    )


@dataclass
class Check:
    """One comparison: a measured value against a tolerance (``passed`` None = informational)."""

    name: str
    value: float
    tolerance: float | None
    passed: bool | None
    unit: str
    note: str = ""
    figures: dict[str, float] = field(default_factory=dict)
    """Every number of the note, by name with its unit in the name (``peak_x1_rad`` ...), for summary.json."""


@dataclass
class Report:
    """All checks of one comparison, and the arrays behind the plots."""

    bags: list[str]
    kind: str
    checks: list[Check] = field(default_factory=list)
    series: dict[str, Any] = field(default_factory=dict)

    @property
    def passed(self) -> bool:
        """True when no check exceeded its tolerance."""
        return all(c.passed is not False for c in self.checks)

    @property
    def verdict(self) -> str:
        """``PASSED``, ``FAILED``, or ``NOT ENOUGH BAGS`` (a random-torque set too small to decide)."""
        if any(c.name.startswith(NOT_ENOUGH_BAGS) for c in self.checks):
            return NOT_ENOUGH_BAGS.upper()
        return "PASSED" if self.passed else "FAILED"

    def summary(self) -> dict[str, Any]:
        """The JSON summary (``summary.json``)."""
        figures: dict[str, float] = {}
        for check in self.checks:
            figures.update(check.figures)
        return {
            "bags": self.bags,
            "kind": self.kind,
            "passed": self.passed,
            "verdict": self.verdict,
            "context": dict(self.series.get("context", {})),
            "figures": {k: _number(v) for k, v in figures.items()},
            "checks": [_check_dict(c) for c in self.checks],
            "tolerances": {k: {"value": v, "reason": r} for k, (v, r) in TOLERANCES.items()},
        }


def _check_dict(check: Check) -> dict[str, Any]:
    """A check for summary.json: numbers as JSON numbers (NaN as null)."""
    out = asdict(check)
    out["value"] = _number(check.value)
    out["tolerance"] = None if check.tolerance is None else _number(check.tolerance)
    out["figures"] = {k: _number(v) for k, v in check.figures.items()}
    return out


def _number(value: float) -> float | None:
    """A JSON number (None for NaN/inf, which JSON has no number for)."""
    value = float(value)
    return value if math.isfinite(value) else None


def _interp_inputs(rec: Recording, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    lat = np.interp(t, rec.fix_t, rec.latitude)
    return lat, np.interp(t, rec.vel_t, rec.v_east), np.interp(t, rec.vel_t, rec.v_north)


def check_velocity_deviation(
    rec: Recording,
    params: CompassParameters,
    report: Report,
    measured: tuple[bool, float, float] | None = None,
) -> None:
    """heading/deviation.x against (3.3) recomputed from the recorded inputs interpolated linearly; with
    ``measured`` inputs (:func:`~.voyage_checks.measured_inputs`: noisy, σ_v, σ_α*) information only."""
    inside = (rec.dev_t >= rec.vel_t[0]) & (rec.dev_t <= rec.vel_t[-1])
    t = rec.dev_t[inside]
    lat, ve, vn = _interp_inputs(rec, t)
    theory = np.array(
        [velocity_deviation(MotionInput(a, b, c), params) for a, b, c in zip(lat, ve, vn, strict=True)]
    )
    error = float(np.max(np.abs(rec.alpha_star[inside] - theory)))
    tol = TOLERANCES["velocity_deviation_rad"][0]
    figures = {"max_abs_alpha_star_rad": float(np.max(np.abs(theory))), "velocity_deviation_error_rad": error}
    note = f"max |α*| {np.max(np.abs(theory)):.4g} rad"
    if measured is not None and measured[0]:
        _, sigma_v, sigma_alpha = measured
        figures.update({"input_noise_mps": sigma_v, "input_noise_alpha_star_rad": sigma_alpha})
        note += (
            f"; measured inputs: velocity noise σ_v = {sigma_v:.3g} m/s (third differences) moves α* by "
            f"σ = {sigma_alpha:.3g} rad between samples, so interpolating them tests the inputs, not the "
            "compass (information; the check against the compass's own velocity above is the test)"
        )
    report.checks.append(
        Check(
            "velocity deviation α* vs (3.3)" + (" of the inputs interpolated" if measured else ""),
            error,
            None if measured is not None and measured[0] else tol,
            None if measured is not None and measured[0] else error <= tol,
            "rad",
            note,
            figures,
        )
    )
    report.series["alpha_star"] = (t, rec.alpha_star[inside], theory)


def resimulation_start(rec: Recording) -> tuple[float, str]:
    """Where the re-simulation starts [s of the bag clock], and how that was chosen: at the time the
    compass started (``started_at_s`` of its diagnostics) with its start mode, when the recorded inputs
    cover it; else at the first recorded output (an older bag, or inputs recorded from later on)."""
    started = rec.meta.get(KEY_STARTED_AT, "never")
    try:
        t_start = float(started)
    except ValueError:
        t_start = math.nan
    if math.isfinite(t_start) and rec.vel_t.size and rec.vel_t[0] <= t_start <= rec.dev_t[-1]:
        return (
            t_start,
            f"from the compass's recorded start at {t_start:.3f} s ({rec.meta.get(KEY_START, 'steady')})",
        )
    t0 = float(rec.dev_t[0])
    return t0, f"from the first recorded output at {t0:.3f} s (no usable started_at_s in the diagnostics)"


def resimulate(
    rec: Recording, params: CompassParameters, model: str, motion: RecordedMotion | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """x1 at the recording's deviation stamps from the core over the recorded inputs (an interpolating
    spline, or ``motion``, times from the start), from the compass's own start
    (:func:`resimulation_start`)."""
    t0, _ = resimulation_start(rec)
    if motion is None:
        motion = RecordedMotion(rec.vel_t - t0, rec.v_east, rec.v_north)
    duration = float(rec.dev_t[-1] - t0)
    interval = float(np.median(np.diff(rec.dev_t)))
    interval = duration / max(1, round(duration / interval))
    latitude = float(np.interp(t0, rec.fix_t, rec.latitude))
    result = simulate(
        params,
        motion,
        latitude,
        duration,
        interval,
        start=rec.meta.get(KEY_START, "steady"),
        model=model,
        method="adaptive",
        rtol=1e-9,
        atol=1e-12,
        valve=None if params.damping is None else Valve(rec.meta.get(KEY_VALVE, "open")),
    )
    return result.t + t0, np.interp(rec.dev_t, result.t + t0, result.x[0])


def check_ballistic(rec: Recording, params: CompassParameters, report: Report) -> None:
    """heading/deviation.y against a re-simulation (nonlinear) and the linear theory (4.3)."""
    _, nonlinear = resimulate(rec, params, "nonlinear")
    peak = float(np.max(np.abs(nonlinear)))
    error = float(np.max(np.abs(rec.ballistic - nonlinear)))
    relative, floor = TOLERANCES["ballistic_relative"][0], TOLERANCES["ballistic_floor_rad"][0]
    tol = relative * peak + floor
    report.checks.append(
        Check(
            "ballistic deviation x1 vs re-simulation (1.25)",
            error,
            tol,
            error <= tol,
            "rad",
            f"peak |x1| {peak * ARCMIN:.2f}′, max difference {error * ARCMIN:.3f}′; re-simulated "
            f"{resimulation_start(rec)[1]}",
            {
                "peak_abs_x1_rad": peak,
                "ballistic_error_rad": error,
                "ballistic_tolerance_rad": tol,
                "resimulation_start_s": resimulation_start(rec)[0],
            },
        )
    )
    report.series["ballistic"] = {"t": rec.dev_t, "recorded": rec.ballistic, "nonlinear": nonlinear}
    if peak < 1e-6:
        return
    _, linear = resimulate(rec, params, "linear")
    report.series["ballistic"]["linear"] = linear
    departure = np.abs(linear - nonlinear) > 0.1 * peak
    first = float(rec.dev_t[np.argmax(departure)] - rec.dev_t[0]) if departure.any() else float("nan")
    rms = float(np.sqrt(np.mean((linear - nonlinear) ** 2)))
    x4 = rec.diag[KEY_DELTA] - rec.diag[KEY_DELTA_STAR] if rec.diag_t.size else np.zeros(1)
    x4_max = float(np.max(np.abs(x4))) if x4.size else 0.0
    report.checks.append(
        Check(
            "linear theory (4.3) vs nonlinear, RMS of x1 difference",
            rms,
            None,
            None,
            "rad",
            (
                f"departs by more than 10 % of the peak after {first:.0f} s; "
                f"max |x4| = {math.degrees(float(np.max(np.abs(x4)))):.2f}° (the linearisation of sin/cos δ "
                "and the neglected forcing×x products of §8.1 grow with x4)"
                if departure.any()
                else "stays within 10 % of the peak throughout"
            ),
            {"linear_rms_difference_rad": rms, "linear_departs_after_s": first, "max_abs_x4_rad": x4_max},
        )
    )


def prony(samples: np.ndarray, dt: float, order: int = 4) -> np.ndarray:
    """Angular frequencies [rad/s] of undamped sinusoids in uniformly sampled data (Prony's method)."""
    rows = np.array([samples[n - order : n][::-1] for n in range(order, len(samples))])
    coef = np.linalg.lstsq(rows, samples[order:], rcond=None)[0]
    roots = np.roots(np.concatenate([[1.0], -coef]))
    return np.sort(np.unique(np.round(np.abs(np.angle(roots)) / dt, 12)))


def check_settling(rec: Recording, params: CompassParameters, report: Report) -> None:
    """A damped switch-on at rest: the ISO 22090-1 settle time of the recorded x1 against the core's
    switch-on (:func:`~gyrocompass_sim.core.settle.switch_on`) with the same compass, latitude and initial
    error, and the settle-point error against 0.75°·sec φ (IMO A.821)."""
    from ..core.settle import ISO_READING_INTERVAL, iso_settling, switch_on

    t0, _ = resimulation_start(rec)
    latitude = float(np.mean(rec.latitude))
    initial = math.radians(float(rec.meta.get(KEY_START_ERROR, "0") or 0.0))
    keep = rec.dev_t >= t0
    recorded = iso_settling(rec.dev_t[keep] - t0, rec.ballistic[keep])
    duration = float(rec.dev_t[-1] - t0)
    core = switch_on(params, latitude, initial, duration, 60.0)
    theory = iso_settling(core.t, core.x[0])
    tol = ISO_READING_INTERVAL
    difference = float("inf")
    if recorded.settle_time is not None and theory.settle_time is not None:
        difference = abs(recorded.settle_time - theory.settle_time)
    report.checks.append(
        Check(
            "ISO settle time vs the core's switch-on",
            difference,
            tol,
            bool(difference <= tol),
            "s",
            f"recorded {_hours(recorded.settle_time)}, core {_hours(theory.settle_time)} (ISO readings every "
            f"{ISO_READING_INTERVAL / 60:.0f} min: one reading of tolerance); initial error "
            f"{math.degrees(initial):g}°",
            {
                "settle_time_recorded_s": recorded.settle_time,
                "settle_time_core_s": theory.settle_time,
                "envelope_settle_time_recorded_s": recorded.envelope_settle_time,
            },
        )
    )
    limit = math.radians(0.75) / math.cos(latitude)
    error = abs(recorded.settle_point_error) if recorded.settle_point_error is not None else float("inf")
    report.checks.append(
        Check(
            "settle-point error vs 0.75°·sec φ (IMO A.821)",
            error,
            limit,
            bool(error <= limit),
            "rad",
            recorded.reason or f"{math.degrees(error):.3f}° against {math.degrees(limit):.3f}°",
            {"settle_point_error_rad": recorded.settle_point_error},
        )
    )
    report.series["free"] = {"t": rec.dev_t, "x1": rec.ballistic}


def _hours(seconds: float | None) -> str:
    return "never" if seconds is None else f"{seconds / 3600:.2f} h"


def check_fixed_foundation(rec: Recording, params: CompassParameters, report: Report) -> None:
    """Periods of the free oscillation in the recording against ω1, ω2 of (5.14)."""
    dt = float(np.median(np.diff(rec.dev_t)))
    step = max(1, int(round(10.0 / dt)))  # resample near 10 s: well above the noise of the fit
    grid = np.arange(rec.dev_t[0], rec.dev_t[-1], dt * step)
    x1 = np.interp(grid, rec.dev_t, rec.ballistic)
    x1 = x1 - np.mean(x1) if abs(np.mean(x1)) > 10 * np.std(x1) else x1
    measured = prony(x1 / np.max(np.abs(x1)), dt * step)
    ff = fixed_foundation(float(np.mean(rec.latitude)), params)
    tol = TOLERANCES["frequency_relative"][0]
    for label, theory in (("ω1 (Schuler-type)", ff.omega1), ("ω2 (housing)", ff.omega2)):
        nearest = float(measured[np.argmin(np.abs(measured - theory))]) if measured.size else float("nan")
        error = abs(nearest / theory - 1)
        report.checks.append(
            Check(
                f"fixed foundation {label} vs (5.14)",
                error,
                tol,
                bool(error <= tol),
                "relative",
                f"measured period {2 * math.pi / nearest / 60:.3f} min, "
                f"theory {2 * math.pi / theory / 60:.3f} min",
                {
                    f"{label.split()[0]}_measured_period_s": 2 * math.pi / nearest,
                    f"{label.split()[0]}_theory_period_s": 2 * math.pi / theory,
                },
            )
        )
    report.series["free"] = {"t": rec.dev_t, "x1": rec.ballistic}


def check_space(rec: Recording, report: Report) -> None:
    """(3.8): β = γ = 0 and α = α* for the space gyrocompass."""
    tilt, alpha = TOLERANCES["space_tilt_rad"][0], TOLERANCES["space_alpha_rad"][0]
    for name, values, tol in (
        ("β", rec.diag[KEY_BETA], tilt),
        ("γ", rec.diag[KEY_GAMMA], tilt),
        ("x1 = α − α*", rec.ballistic, alpha),
    ):
        value = float(np.max(np.abs(values))) if values.size else float("nan")
        report.checks.append(Check(f"space gyrocompass max |{name}| (3.8)", value, tol, value <= tol, "rad"))


def check_variance(
    recs: Sequence[Recording], params: CompassParameters, torque_psd_z: float, report: Report
) -> None:
    """Sample variance over bags of x1..x4 against (6.9) at the common output times."""
    n = len(recs)
    start = max(r.diag_t[0] for r in recs)
    end = min(r.diag_t[-1] for r in recs)
    grid = np.linspace(start, end, 7)[1:]
    columns = []
    for r in recs:
        x2 = np.interp(grid, r.diag_t, r.diag[KEY_BETA])
        x3 = np.interp(grid, r.diag_t, r.diag[KEY_GAMMA])
        x4 = np.interp(grid, r.diag_t, r.diag[KEY_DELTA] - r.diag[KEY_DELTA_STAR])
        x1 = np.interp(grid, r.dev_t, r.ballistic)
        columns.append(np.vstack([x1, x2, x3, x4]))
    stack = np.array(columns)  # (bags, 4, times)
    variance = np.var(stack, axis=0, ddof=1)
    started = float(recs[0].meta.get(KEY_STARTED_AT, recs[0].dev_t[0]))
    ff = fixed_foundation(float(np.mean(recs[0].latitude)), params)
    theory = ff.variance(grid - started, torque_psd_z, params)
    sigma = math.sqrt(2.0 / (n - 1))
    tol = TOLERANCES["variance_sigmas"][0] * sigma
    needed = min_bags_for_variance_check()
    decidable = n >= needed
    if not decidable:
        report.checks.append(
            Check(
                f"{NOT_ENOUGH_BAGS}: {n} given, at least {needed} needed",
                n,
                needed,
                False,
                "bags",
                f"with {n} bags the tolerance 3·sqrt(2/(N−1)) = {tol:.3g} ≥ 1, so a set without random "
                "torque (variance ratio 0) would pass: the check cannot fail; the ratios below are "
                "information only",
            )
        )
    for j in range(4):
        ratio = variance[j] / theory[j]
        worst = float(np.max(np.abs(ratio - 1)))
        report.checks.append(
            Check(
                f"variance of x{j + 1} over {n} bags / (6.9)",
                worst,
                tol,
                (worst <= tol) if decidable else None,
                "|ratio − 1|",
                "ratios " + ", ".join(f"{v:.2f}" for v in ratio),
                {f"x{j + 1}_variance_ratio_{k}": float(v) for k, v in enumerate(ratio)},
            )
        )
    report.series["variance"] = {"t": grid - started, "sample": variance, "theory": theory}


def compare(
    bags: Sequence[str | Path],
    *,
    compass: str | None = None,
    torque_psd_z: float = 0.0,
    fix_topic: str = TOPIC_FIX,
    vel_topic: str = TOPIC_VEL,
    reference: str | Path | None = None,
) -> Report:
    """Compare one bag (or a set with random torque) with theory; see the module docstring. ``reference``:
    a bag with the log's own heading on ``heading/reference`` (default: the compared bag, if it has one)."""
    from . import voyage_checks

    recs = [load(b, fix_topic, vel_topic) for b in bags]
    params = compass_of(recs[0], compass)
    if len(recs) > 1:
        if not torque_psd_z > 0:
            raise ParameterError("--torque-psd must be > 0 to compare a set of bags with (6.9)")
        report = Report([str(b) for b in bags], "random torque set")
        report.series["context"] = {
            "compass": recs[0].meta.get(KEY_COMPASS, compass or "roitenberg1964"),
            "epsilon_deg": float(recs[0].meta[KEY_EPSILON]) if KEY_EPSILON in recs[0].meta else None,
            "latitude_deg": float(np.degrees(np.mean(recs[0].latitude))),
            "manoeuvre": f"random torque, {len(recs)} bags",
        }
        check_variance(recs, params, torque_psd_z, report)
        return report
    rec = recs[0]
    measured = voyage_checks.measured_inputs(rec, params, TOLERANCES["velocity_deviation_rad"][0])
    if params.is_space_compass:
        kind = "space gyrocompass"
    elif rec.speed_max < 0.05:
        kind = "fixed foundation"
    elif measured[0]:
        kind = "voyage (measured inputs)"
    else:
        kind = "under way"
    report = Report([str(rec.path)], kind)
    report.series["context"] = {
        "compass": recs[0].meta.get(KEY_COMPASS, compass or "roitenberg1964"),
        "epsilon_deg": float(recs[0].meta[KEY_EPSILON]) if KEY_EPSILON in recs[0].meta else None,
        "latitude_deg": float(np.degrees(np.mean(rec.latitude))),
        "manoeuvre": kind,
        "correction": recs[0].meta.get(KEY_CORRECTION, "off"),
    }
    if rec.flagged:
        outputs = rec.flagged + rec.dev_t.size
        report.checks.append(
            Check(
                "outputs flagged invalid by the node (left out)",
                rec.flagged,
                None,
                None,
                "messages",
                f"{100 * rec.flagged / outputs:.1f} % of {outputs}",
                {"flagged_outputs": rec.flagged, "flagged_fraction": rec.flagged / outputs},
            )
        )
    voyage_checks.check_compass_velocity_deviation(rec, params, report)
    check_velocity_deviation(rec, params, report, measured)
    if kind == "fixed foundation" and params.damping is not None:
        check_settling(rec, params, report)
    elif kind == "fixed foundation":
        check_fixed_foundation(rec, params, report)
    elif measured[0]:
        voyage_checks.check_smooth_ballistic(rec, params, report)
    else:
        check_ballistic(rec, params, report)
    logged = voyage_checks.load_reference(reference if reference is not None else rec.path)
    if reference is not None and logged is None:
        raise BagError(f"{reference}: no {voyage_checks.TOPIC_REFERENCE} topic (a logged heading)")
    if logged is not None:
        voyage_checks.check_reference_heading(rec, logged, report)
    if kind == "space gyrocompass":
        check_space(rec, report)
    report.series["diag"] = {"t": rec.diag_t, **rec.diag}
    report.series["total"] = {"t": rec.dev_t, "total": rec.total, "flagged_t": rec.flagged_t}
    report.series["course"] = {"t": rec.vel_t, "cog": np.arctan2(rec.v_east, rec.v_north) % (2 * math.pi)}
    return report


def write_report(report: Report, directory: str | Path) -> Path:
    """Write ``report.md``, ``summary.json`` and PNG plots into ``directory``; returns the Markdown path."""
    out = Path(directory)
    out.mkdir(exist_ok=True)
    (out / "summary.json").write_text(json.dumps(report.summary(), indent=2) + "\n", encoding="utf-8")
    plots = _plots(report, out)
    lines = [
        f"# Comparison with theory: {report.kind}",
        "",
        "Bags: " + ", ".join(f"`{b}`" for b in report.bags),
        "",
        _context_line(report),
        "",
        f"**{report.verdict}**",
        "",
        "| check | value | tolerance | result | note |",
        "|---|---|---|---|---|",
    ]
    for c in report.checks:
        result = "info" if c.passed is None else ("pass" if c.passed else "**FAIL**")
        tol = "" if c.tolerance is None else f"{c.tolerance:.3g} {c.unit}"
        cells = [c.name, f"{c.value:.4g} {c.unit}", tol, result, c.note]
        lines.append("| " + " | ".join(cell.replace("|", "\\|") for cell in cells) + " |")
    lines += ["", "Tolerances and why:", ""]
    lines += [f"- `{k}` = {v:g}: {r}" for k, (v, r) in TOLERANCES.items()]
    lines += ["", *[f"![{p.stem}]({p.name})" for p in plots], ""]
    path = out / "report.md"
    path.write_text("\n".join(lines), encoding="utf-8")
    return path


COLOURS = {
    "recorded": "C0",  # what the node published
    "theory": "C1",  # (3.3), the re-simulation: the reference the check compares with
    "linear": "C2",  # linear theory (4.3)
    "reference": "C3",  # a logged (real) heading
    "turn": "C9",  # shading of the turns of a real voyage
    "course": "C7",
    "beta": "C4",
    "gamma": "C5",
    "x4": "C6",
    "flagged": "0.8",  # shading of the spans the node flagged invalid
}
"""One colour per meaning, the same in every panel of a report."""


def _context_line(report: Report) -> str:
    """Which compass, ε, latitude and manoeuvre (the first line of report.md)."""
    context = report.series.get("context", {})
    epsilon = context.get("epsilon_deg")
    latitude = context.get("latitude_deg")
    parts = [f"Compass **{context.get('compass', '?')}**"]
    if epsilon is not None:
        parts.append(f"ε = {epsilon:.2f}° (from the node's diagnostics)")
    if latitude is not None:
        parts.append(f"mean latitude {abs(latitude):.3f}° {'N' if latitude >= 0 else 'S'}")
    parts.append(f"manoeuvre: {context.get('manoeuvre', report.kind)}")
    if context.get("correction"):
        parts.append(f"correction {context['correction']}")
    return ", ".join(parts) + "."


def _title(report: Report, what: str) -> str:
    context = report.series.get("context", {})
    compass = context.get("compass", "?")
    epsilon = context.get("epsilon_deg")
    latitude = context.get("latitude_deg")
    parts = [f"{compass}" + (f" (ε = {epsilon:.2f}°)" if epsilon is not None else "")]
    if latitude is not None:
        parts.append(f"φ = {abs(latitude):.2f}° {'N' if latitude >= 0 else 'S'}")
    parts.append(str(context.get("manoeuvre", report.kind)))
    if context.get("correction"):
        parts.append(f"correction {context['correction']}")
    return f"{what}: " + ", ".join(parts)


def _flagged_spans(t: np.ndarray, flagged: np.ndarray) -> list[tuple[float, float]]:
    """Spans [s] of consecutive flagged output stamps (each stamp ± half an output interval)."""
    if not flagged.size:
        return []
    step = float(np.median(np.diff(t))) if t.size > 1 else 1.0
    flagged = np.sort(flagged)
    starts = [0, *list(np.nonzero(np.diff(flagged) > 1.5 * step)[0] + 1)]
    ends = [*[s - 1 for s in starts[1:]], flagged.size - 1]
    spans = [
        (float(flagged[a]) - step / 2, float(flagged[b]) + step / 2)
        for a, b in zip(starts, ends, strict=True)
    ]
    return spans


def _shade(ax: Any, spans: list[tuple[float, float]], t0: float, label: bool = True) -> None:
    for k, (a, b) in enumerate(spans):
        text = "flagged invalid by the node" if label and k == 0 else None
        ax.axvspan((a - t0) / 60, (b - t0) / 60, color=COLOURS["flagged"], alpha=0.6, lw=0, label=text)


def _annotate_peaks(ax: Any, minutes: np.ndarray, values: np.ndarray, unit: str) -> None:
    finite = np.isfinite(values)
    if not finite.any():
        return
    top, bottom = int(np.nanargmax(values)), int(np.nanargmin(values))
    both = values[top] > 0 > values[bottom]
    peaks = {top, bottom} if both else {top if abs(values[top]) >= abs(values[bottom]) else bottom}
    for index in peaks:
        ax.annotate(
            f"{values[index]:+.3g}{unit} at {minutes[index]:.1f} min",
            (minutes[index], values[index]),
            textcoords="offset points",
            xytext=(6, 6 if values[index] >= 0 else -14),
            fontsize=8,
            arrowprops={"arrowstyle": "-", "lw": 0.5},
        )


def _heading_panel(report: Report, ax: Any) -> None:
    """Published − true heading [deg] against the theory with its tolerance band, flagged spans shaded."""
    total = report.series["total"]
    t, recorded = total["t"], total["total"]
    t0 = float(t[0])
    minutes = (t - t0) / 60
    _shade(ax, _flagged_spans(t, total["flagged_t"]), t0)
    correction = report.series.get("context", {}).get("correction", "off")
    if "alpha_star" in report.series and "ballistic" in report.series and correction != "manual":
        # the node publishes indicated − correction: with 'auto' the correction is α*, what remains is x1
        t_star, _, theory_star = report.series["alpha_star"]
        b = report.series["ballistic"]
        theory = b["nonlinear"] + (0.0 if correction == "auto" else np.interp(t, t_star, theory_star))
        label = "re-simulated x1 (α* corrected)" if correction == "auto" else "(3.3) + re-simulated x1"
        band = TOLERANCES["velocity_deviation_rad"][0] + next(
            (c.tolerance for c in report.checks if c.name.startswith("ballistic") and c.tolerance), 0.0
        )
        ax.fill_between(
            minutes,
            np.degrees(theory - band),
            np.degrees(theory + band),
            color=COLOURS["theory"],
            alpha=0.25,
            lw=0,
            label=f"tolerance band ±{np.degrees(band):.3g}°",
        )
        ax.plot(minutes, np.degrees(theory), "--", color=COLOURS["theory"], lw=1, label=label)
    step = float(np.median(np.diff(t))) if t.size > 1 else 1.0
    breaks = np.nonzero(np.diff(t) > 1.5 * step)[0] + 1  # no line drawn across the flagged outputs
    ax.plot(
        np.insert(minutes, breaks, np.nan),
        np.insert(np.degrees(recorded), breaks, np.nan),
        color=COLOURS["recorded"],
        lw=1,
        label="published − true heading",
    )
    _annotate_peaks(ax, minutes, np.degrees(recorded), "°")
    ax.set_ylabel("heading error, published − true [deg]")
    ax.set_xlabel("time since the first output [min]")
    ax.legend(fontsize=8, loc="best")
    ax.grid(True, alpha=0.3)


def _plots(report: Report, out: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    series = report.series
    if "total" in series and series["total"]["t"].size:
        fig, ax = plt.subplots(figsize=(10, 4.5))
        _heading_panel(report, ax)
        ax.set_title(_title(report, "Heading error"), fontsize=10)
        fig.tight_layout()
        paths.append(out / "heading.png")
        fig.savefig(paths[-1], dpi=100)
        plt.close(fig)
    if "ballistic" in series or "alpha_star" in series:
        fig, axes = plt.subplots(3, 1, figsize=(10, 9), sharex=True)
        t_start = (
            float(series["ballistic"]["t"][0]) if "ballistic" in series else float(series["alpha_star"][0][0])
        )
        if "course" in series:
            c = series["course"]
            x, y = no_wrap((c["t"] - t_start) / 60, np.degrees(c["cog"]))
            axes[0].plot(x, y, color=COLOURS["course"], lw=1, label="course over ground (from vel)")
            axes[0].set_ylim(0, 360)
            axes[0].set_yticks(range(0, 361, 90))
            axes[0].set_ylabel("course over ground [deg]")
            axes[0].legend(fontsize=8)
        if "alpha_star" in series:
            t, recorded, theory = series["alpha_star"]
            minutes = (t - t_start) / 60
            axes[1].plot(
                minutes, np.degrees(recorded), color=COLOURS["recorded"], label="recorded heading/deviation.x"
            )
            axes[1].plot(
                minutes, np.degrees(theory), "--", color=COLOURS["theory"], label="(3.3) from recorded inputs"
            )
            axes[1].set_ylabel("velocity deviation α* [deg]")
            axes[1].legend(fontsize=8)
        if "ballistic" in series:
            b = series["ballistic"]
            minutes = (b["t"] - t_start) / 60
            axes[2].plot(minutes, b["recorded"] * ARCMIN, color=COLOURS["recorded"], label="recorded x1")
            axes[2].plot(
                minutes, b["nonlinear"] * ARCMIN, "--", color=COLOURS["theory"], label="re-simulation (1.25)"
            )
            if "linear" in b:
                axes[2].plot(
                    minutes, b["linear"] * ARCMIN, ":", color=COLOURS["linear"], label="linear theory (4.3)"
                )
            axes[2].set_ylabel("ballistic deviation x1 [arcmin]")
            axes[2].legend(fontsize=8)
        if "total" in series:
            spans = _flagged_spans(series["total"]["t"], series["total"]["flagged_t"])
            for ax in axes:
                _shade(ax, spans, t_start, label=False)
        axes[2].set_xlabel("time since the first output [min]")
        for ax in axes:
            ax.grid(True, alpha=0.3)
        axes[0].set_title(_title(report, "Course and deviations"), fontsize=10)
        fig.tight_layout()
        paths.append(out / "deviations.png")
        fig.savefig(paths[-1], dpi=100)
        plt.close(fig)
    if "free" in series:
        fig, ax = plt.subplots(figsize=(10, 4))
        f = series["free"]
        ax.plot((f["t"] - f["t"][0]) / 60, f["x1"] * ARCMIN, color=COLOURS["recorded"], label="recorded x1")
        ax.set_xlabel("time since the first output [min]")
        ax.set_ylabel("ballistic deviation x1 [arcmin]")
        ax.legend(fontsize=8)
        ax.grid(True, alpha=0.3)
        ax.set_title(_title(report, "Free oscillation on a fixed foundation"), fontsize=10)
        fig.tight_layout()
        paths.append(out / "free_oscillation.png")
        fig.savefig(paths[-1], dpi=100)
        plt.close(fig)
    if "variance" in series:
        v = series["variance"]
        fig, axes = plt.subplots(2, 2, figsize=(10, 7), sharex=True)
        for j, ax in enumerate(axes.flat):
            ax.plot(v["t"] / 60, v["sample"][j], "o", color=COLOURS["recorded"], label="sample over bags")
            ax.plot(v["t"] / 60, v["theory"][j], "-", color=COLOURS["theory"], label="(6.9)")
            ax.set_ylabel(f"variance of x{j + 1} [rad²]")
            ax.grid(True, alpha=0.3)
        for ax in axes[1]:
            ax.set_xlabel("time since the compass started [min]")
        axes.flat[0].legend(fontsize=8)
        fig.suptitle(_title(report, "Variance over bags"), fontsize=10)
        fig.tight_layout()
        paths.append(out / "variance.png")
        fig.savefig(paths[-1], dpi=100)
        plt.close(fig)
    from .voyage_checks import plot_reference, plot_smooth_ballistic

    for plot, what in (
        (plot_smooth_ballistic, "Ballistic deviation against the core on a smooth fit"),
        (plot_reference, "Simulated and logged heading"),
    ):
        path = plot(report, out, COLOURS, _title(report, what))
        if path is not None:
            paths.append(path)
    diag = series.get("diag")
    if diag is not None and diag["t"].size:
        fig, ax = plt.subplots(figsize=(10, 4))
        minutes = (diag["t"] - diag["t"][0]) / 60
        ax.plot(minutes, diag[KEY_BETA] * ARCMIN, color=COLOURS["beta"], label="x2 = β")
        ax.plot(minutes, diag[KEY_GAMMA] * ARCMIN, color=COLOURS["gamma"], label="x3 = γ")
        x4 = (diag[KEY_DELTA] - diag[KEY_DELTA_STAR]) * ARCMIN / 10
        ax.plot(minutes, x4, color=COLOURS["x4"], label="x4 / 10 = (δ − δ*)/10")
        ax.set_ylabel("gyrosphere angles [arcmin]")
        ax.set_xlabel("time since the first diagnostics [min]")
        ax.legend(fontsize=8)
        ax.grid(True, alpha=0.3)
        ax.set_title(_title(report, "Gyrosphere tilt and housing angle"), fontsize=10)
        fig.tight_layout()
        paths.append(out / "gyrosphere.png")
        fig.savefig(paths[-1], dpi=100)
        plt.close(fig)
    return paths
