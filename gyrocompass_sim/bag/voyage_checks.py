"""The checks of ``compare`` that a recording of a real voyage needs (imported NMEA/GPX/CSV, replayed).

A real voyage has no analytic manoeuvre behind it, and its inputs are measured: ~1 Hz, irregular,
quantised (0.1 kn SOG steps), with metre-level position noise. Two checks of :mod:`.compare` were made
for the noise-free inputs of the sample bags, and on measured inputs they test the inputs, not the compass:

- **α* against (3.3) of the inputs interpolated linearly.** The compass evaluates (3.3) on *its own*
  velocity: with ``output_time: present`` the newest sample carried forward by the slope of the fit over
  the last window, with ``state`` the centred fit at the state time (:mod:`~gyrocompass_sim.sensor.accel`).
  On noise-free inputs every interpolation agrees with it to 2e-5 rad; on measured inputs they differ by
  the sample-to-sample noise, σ_v·|∂α*/∂v| (σ_v = 0.05 m/s at 46° is 1.2e-4 rad). Like is compared with
  like by :func:`check_compass_velocity_deviation`: (3.3), evaluated here by the core, on the velocity the
  compass had at each output, rebuilt from the recorded inputs with the same estimator and the estimator
  parameters of the diagnostics, to the sample bags' tolerance.
- **x1 against a re-simulation through an interpolating spline.** Its derivative amplifies the noise into
  false accelerations. :func:`check_smooth_ballistic` runs the core instead on a smoothing spline of the
  same track (λ by generalised cross-validation) and reports the difference, inside and outside the turns,
  as information: the two see different accelerations in a turn (below), so there is no tolerance to
  check against.

:func:`input_noise` decides which applies: inputs whose noise moves α* by more than a third of its
tolerance are measured inputs. :func:`check_reference_heading` puts the simulated heading beside the
log's own (``heading/reference`` of ``gyrocompass-sim import``) and the course over ground.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..core import MotionInput, velocity_deviation, wrap_angle
from ..core.params import CompassParameters
from ..core.recorded import RecordedMotion
from ..rosmsg.contract import KEY_OUTPUT_TIME, imu_heading, stamp_s
from ..sensor.accel import AccelerationEstimator
from ..sensor.config import OUTPUT_PRESENT, OUTPUT_STATE
from ..sensor.samples import NS
from .bagio import BagError, bag_info, deserialize, fully_qualified, read_bag

if TYPE_CHECKING:
    from .compare import Recording, Report

TOPIC_REFERENCE = "heading/reference"
"""The log's own true heading, as ``gyrocompass-sim import`` writes it (sensor_msgs/Imu)."""
NOISE_SIGMAS = 3.0
"""Inputs are *measured* (noisy) when NOISE_SIGMAS·σ_v·|∂α*/∂v| exceeds the α* tolerance."""
TURN_RATE = math.radians(2.0)
"""A turn: the smoothed course changes faster than this [rad/s] (a tack of ~90° in 10–40 s) ..."""
TURN_CHANGE = math.radians(20.0)
"""... by at least this much in all [rad] (the smooth fit of a straight course still wanders by a few °)."""
TURN_MARGIN_S = 30.0
"""The span of a turn is widened by this much on either side [s] for the in-turn figures."""
UNDER_WAY_MPS = 1.0
"""Heading figures are taken where the speed over ground is at least this [m/s] (COG is noise below)."""
BALLISTIC_EXPLANATION = (
    "Both integrate the same velocity change across each turn (the sensor's steps run on chords of its fit), "
    "but at other times: the compass from a 4 s fit of the raw 1 Hz samples, the core from a spline smoothed "
    "over many samples, so x1 differs most in and just after the tacks. With output_time present the "
    "published x1 is predicted 2.5 s ahead of the state on chords through the raw samples, and α* is taken "
    "from the newest raw sample: in a tack at up to 10°/s that adds transient differences of tens of "
    "arcminutes which vanish once the tack is over (state-time outputs of the same log: 0.6′ RMS in turns)"
)
"""Why x1 of a replayed real voyage differs from the core on a smooth fit (measured on Lake Geneva)."""
RESAMPLE_S = 1.0
"""Grid [s] on which the smoothing spline is handed to the core (an interpolating spline through it)."""

# Keys of the diagnostics (sensor parameters) the velocity rebuild needs, with the node's defaults.
ESTIMATOR_KEYS = {"accel_window_s": 4.0, "accel_fit_order": 2, "input_timeout_s": 2.0, "output_delay_s": 2.5}


def input_noise(rec: Recording) -> float:
    """σ_v [m/s]: the white noise of the recorded velocity, from its third differences over runs of four
    equally spaced samples (a smooth motion's third difference is v'''·Δt³, ~1e-4 m/s in the paper's
    turn at 1 Hz; white noise gives 20·σ²), robustly (median absolute deviation); 0 with too few runs."""
    t = rec.vel_t
    if t.size < 8:
        return 0.0
    dt = np.diff(t)
    equal = (np.abs(dt[1:-1] - dt[:-2]) < 0.01 * dt[:-2]) & (np.abs(dt[2:] - dt[:-2]) < 0.01 * dt[:-2])
    variances = []
    for v in (rec.v_east, rec.v_north):
        d3 = (v[3:] - 3 * v[2:-1] + 3 * v[1:-2] - v[:-3])[equal]
        if d3.size < 4:
            return 0.0
        mad = float(np.median(np.abs(d3 - np.median(d3))))
        variances.append((1.4826 * mad) ** 2 / 20.0)
    return math.sqrt(sum(variances) / 2.0)


def alpha_star_sensitivity(rec: Recording, params: CompassParameters) -> float:
    """|∂α*/∂v| [rad per m/s] of (3.3) at the recording's mean latitude and median velocity."""
    latitude = float(np.mean(rec.latitude))
    ve, vn = float(np.median(rec.v_east)), float(np.median(rec.v_north))
    h = 1e-3
    base = velocity_deviation(MotionInput(latitude, ve, vn), params)
    d_east = (velocity_deviation(MotionInput(latitude, ve + h, vn), params) - base) / h
    d_north = (velocity_deviation(MotionInput(latitude, ve, vn + h), params) - base) / h
    return math.hypot(d_east, d_north)


def measured_inputs(rec: Recording, params: CompassParameters, tolerance: float) -> tuple[bool, float, float]:
    """(measured, σ_v [m/s], σ_α* [rad]): whether the input noise moves α* by more than a third of
    ``tolerance`` (then the checks made for noise-free inputs test the inputs, not the compass)."""
    sigma_v = input_noise(rec)
    sigma_alpha = sigma_v * alpha_star_sensitivity(rec, params)
    return NOISE_SIGMAS * sigma_alpha > tolerance, sigma_v, sigma_alpha


def _ns(seconds: np.ndarray) -> np.ndarray:
    """Seconds of the bag clock as integer ns (to the microsecond: float seconds near 1.4e9 carry ~0.2 µs)."""
    return np.round(np.asarray(seconds, dtype=float) * 1e6).astype(np.int64) * 1000


def compass_velocity(rec: Recording, stamps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The velocity over ground (v_E, v_N) [m/s] the compass had at each output stamp [s], rebuilt from the
    recorded ``vel`` samples with the sensor's estimator and the parameters in the diagnostics.

    ``output_time: present``: the newest sample at or before the stamp carried forward (at most
    ``input_timeout_s``) by the slope of the fit over the last window ending at it, or, where that fit is
    not ready, the fit at the state time (stamp − output delay). ``state``: the centred fit at the stamp,
    from the samples up to the stamp + output delay (what had arrived at the tick). The samples are fed
    in stamp order as they would have arrived (a replay takes a message logged at a tick's time first).
    """
    meta = rec.meta
    window = float(meta.get("accel_window_s", ESTIMATOR_KEYS["accel_window_s"]))
    order = int(meta.get("accel_fit_order", ESTIMATOR_KEYS["accel_fit_order"]))
    timeout = float(meta.get("input_timeout_s", ESTIMATOR_KEYS["input_timeout_s"]))
    delay = int(round(float(meta.get("output_delay_s", window / 2 + 0.5)) * NS))
    present = meta.get(KEY_OUTPUT_TIME, OUTPUT_STATE) == OUTPUT_PRESENT
    estimator = AccelerationEstimator(window, order, keep_s=4.0 * window + timeout, max_gap_s=timeout)
    vel_ns = _ns(rec.vel_t)
    out_e, out_n = np.full(stamps.size, np.nan), np.full(stamps.size, np.nan)
    j = 0
    for i, stamp in enumerate(_ns(stamps)):
        horizon = stamp if present else stamp + delay
        while j < vel_ns.size and vel_ns[j] <= horizon:
            estimator.add(int(vel_ns[j]), float(rec.v_east[j]), float(rec.v_north[j]))
            j += 1
        newest = estimator.newest
        if newest is None:
            continue
        if present:
            end = estimator.estimate_at(newest[0] + 1)  # the fit over the last whole window, at its end
            if end is not None and end.ready:
                age = min((int(stamp) - newest[0]) / NS, timeout)
                out_e[i], out_n[i] = newest[1] + end.a_east * age, newest[2] + end.a_north * age
                continue
            est = estimator.estimate_at(int(stamp) - delay)
        else:
            est = estimator.estimate_at(int(stamp))
        if est is not None:
            out_e[i], out_n[i] = est.v_east, est.v_north
    return out_e, out_n


def check_compass_velocity_deviation(rec: Recording, params: CompassParameters, report: Report) -> None:
    """heading/deviation.x against (3.3) of the velocity the compass had (:func:`compass_velocity`)."""
    from .compare import TOLERANCES, Check

    inside = (rec.dev_t >= rec.vel_t[0]) & (rec.dev_t <= rec.vel_t[-1])
    t = rec.dev_t[inside]
    ve, vn = compass_velocity(rec, t)
    latitude = np.interp(t, rec.fix_t, rec.latitude)
    theory = np.array(
        [
            velocity_deviation(MotionInput(a, b, c), params)  # (3.3)
            for a, b, c in zip(latitude, ve, vn, strict=True)
        ]
    )
    ok = np.isfinite(theory)
    error = float(np.max(np.abs(rec.alpha_star[inside][ok] - theory[ok]))) if ok.any() else math.nan
    tol = TOLERANCES["velocity_deviation_rad"][0]
    mode = rec.meta.get(KEY_OUTPUT_TIME, OUTPUT_STATE)
    report.checks.append(
        Check(
            "velocity deviation α* vs (3.3) of the compass's own velocity",
            error,
            tol,
            bool(error <= tol),
            "rad",
            f"{int(ok.sum())} outputs; velocity rebuilt from the recorded inputs as the compass had it "
            f"(output_time {mode})",
            {"compass_velocity_deviation_error_rad": error},
        )
    )


def smooth_motion(rec: Recording, t0: float) -> RecordedMotion:
    """The recorded velocity through a smoothing spline (λ by generalised cross-validation), as core
    motion from ``t0`` [s] (an interpolating spline through it every :data:`RESAMPLE_S`)."""
    from scipy.interpolate import make_smoothing_spline

    t = rec.vel_t - t0
    splines = [make_smoothing_spline(t, v) for v in (rec.v_east, rec.v_north)]
    grid = np.arange(float(t[0]), float(t[-1]), RESAMPLE_S)
    return RecordedMotion(grid, splines[0](grid), splines[1](grid))


@dataclass(frozen=True)
class Turn:
    """A turn of the smoothed track: start and end [s of the bag clock], course change [rad]."""

    start: float
    end: float
    change: float


def turns(motion: RecordedMotion, t0: float) -> list[Turn]:
    """The turns of a smoothed track: spans where its course changes faster than :data:`TURN_RATE`
    under way (speed ≥ :data:`UNDER_WAY_MPS`), by :data:`TURN_CHANGE` at least."""
    t = motion.t
    rates, courses = np.zeros(t.size), np.zeros(t.size)
    for k, tk in enumerate(t):
        v = motion.velocity(float(tk))
        speed2 = v.v_east**2 + v.v_north**2
        courses[k] = v.course
        if speed2 >= UNDER_WAY_MPS**2:
            rates[k] = (v.v_north * v.a_east - v.v_east * v.a_north) / speed2
    fast = np.abs(rates) > TURN_RATE
    found: list[Turn] = []
    k = 0
    while k < t.size:
        if not fast[k]:
            k += 1
            continue
        j = k
        while j + 1 < t.size and fast[j + 1]:
            j += 1
        change = float(np.unwrap(courses[k : j + 1])[-1] - courses[k])
        if abs(change) >= TURN_CHANGE:
            found.append(Turn(float(t[k]) + t0, float(t[j]) + t0, change))
        k = j + 1
    return found


def check_smooth_ballistic(rec: Recording, params: CompassParameters, report: Report) -> None:
    """x1 against the core on a smoothing spline of the same track, in and out of the turns (information)."""
    from .compare import ARCMIN, Check, resimulate, resimulation_start

    t0, how = resimulation_start(rec)
    motion = smooth_motion(rec, t0)
    _, nonlinear = resimulate(rec, params, "nonlinear", motion=motion)
    difference = rec.ballistic - nonlinear
    found = turns(motion, t0)
    in_turn = np.zeros(rec.dev_t.size, dtype=bool)
    for turn in found:
        in_turn |= (rec.dev_t >= turn.start - TURN_MARGIN_S) & (rec.dev_t <= turn.end + TURN_MARGIN_S)
    after = rec.dev_t >= t0

    def stats(mask: np.ndarray) -> tuple[float, float]:
        d = difference[mask & after]
        return (float(np.max(np.abs(d))), float(np.sqrt(np.mean(d * d)))) if d.size else (math.nan, math.nan)

    max_in, rms_in = stats(in_turn)
    max_out, rms_out = stats(~in_turn)
    peak = float(np.max(np.abs(nonlinear)))
    recorded_peak = float(np.max(np.abs(rec.ballistic[after]))) if after.any() else math.nan
    report.checks.append(
        Check(
            "ballistic deviation x1 vs the core on a smooth fit of the track (information)",
            float(np.max(np.abs(difference[after]))) if after.any() else math.nan,
            None,
            None,
            "rad",
            (
                f"{len(found)} turns (faster than {math.degrees(TURN_RATE):g}°/s, "
                f"≥ {math.degrees(TURN_CHANGE):g}°); in turns (±{TURN_MARGIN_S:g} s) max "
                f"{max_in * ARCMIN:.2f}′, RMS {rms_in * ARCMIN:.2f}′; elsewhere "
                if found
                else "no turns; "
            )
            + f"max {max_out * ARCMIN:.2f}′, RMS {rms_out * ARCMIN:.2f}′; peak |x1| recorded "
            f"{recorded_peak * ARCMIN:.2f}′, smooth-fit core {peak * ARCMIN:.2f}′; re-simulated {how}. "
            f"{BALLISTIC_EXPLANATION}",
            {
                "turns": float(len(found)),
                "smooth_fit_peak_abs_x1_rad": peak,
                "smooth_fit_x1_difference_max_in_turns_rad": max_in,
                "smooth_fit_x1_difference_rms_in_turns_rad": rms_in,
                "smooth_fit_x1_difference_max_elsewhere_rad": max_out,
                "smooth_fit_x1_difference_rms_elsewhere_rad": rms_out,
            },
        )
    )
    report.series["smooth_ballistic"] = {
        "t": rec.dev_t,
        "recorded": rec.ballistic,
        "smooth": nonlinear,
        "turns": [(turn.start, turn.end) for turn in found],
    }


@dataclass(frozen=True)
class Reference:
    """A logged true heading [rad, clockwise from North] at stamps t [s], and where it came from."""

    t: np.ndarray
    heading: np.ndarray
    source: str


def load_reference(path: str | Path) -> Reference | None:
    """``heading/reference`` of a bag (None when it has none)."""
    info = bag_info(path)
    names = {fully_qualified(topic.name) for topic in info.topics}
    name = fully_qualified(TOPIC_REFERENCE)
    if name not in names:
        return None
    msgtype = info.topic(TOPIC_REFERENCE).msgtype
    if msgtype != "sensor_msgs/msg/Imu":
        raise BagError(f"{path}: {TOPIC_REFERENCE} has type {msgtype}, expected sensor_msgs/msg/Imu")
    rows = [(stamp_s(m), imu_heading(m)) for m in (deserialize(x) for x in read_bag(path, topics=[name]))]
    if not rows:
        return None
    rows.sort()
    a = np.array(rows)
    frame = ""
    for message in read_bag(path, topics=[name]):
        frame = deserialize(message).header.frame_id
        break
    source = frame[len("heading_") :].upper() if frame.startswith("heading_") else frame  # e.g. IIHDG
    return Reference(a[:, 0], a[:, 1], source or TOPIC_REFERENCE)


def _angle_interp(t: np.ndarray, tp: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """Angles [rad] interpolated along the shorter arc, in [0, 2π)."""
    return np.interp(t, tp, np.unwrap(angles)) % (2 * math.pi)


def _spread(values: np.ndarray) -> dict[str, float]:
    if not values.size:
        return {"median": math.nan, "p05": math.nan, "p95": math.nan, "rms": math.nan}
    return {
        "median": float(np.median(values)),
        "p05": float(np.percentile(values, 5)),
        "p95": float(np.percentile(values, 95)),
        "rms": float(np.sqrt(np.mean(values * values))),
    }


def check_reference_heading(rec: Recording, reference: Reference, report: Report) -> None:
    """The simulated indicated and published headings beside the log's heading and the course over ground:
    their differences (median, 5 %, 95 %, RMS) where under way, unflagged outputs only (information)."""
    from .compare import Check

    t = rec.heading_t
    keep = (t >= reference.t[0]) & (t <= reference.t[-1]) & (t >= rec.vel_t[0]) & (t <= rec.vel_t[-1])
    t = t[keep]
    published = rec.heading[keep]
    alpha_star = np.interp(t, rec.dev_t, rec.alpha_star)
    correction = rec.meta.get("correction", "off")
    indicated = (published + (alpha_star if correction == "auto" else 0.0)) % (2 * math.pi)  # ψ + α
    real = _angle_interp(t, reference.t, reference.heading)
    ve, vn = np.interp(t, rec.vel_t, rec.v_east), np.interp(t, rec.vel_t, rec.v_north)
    if rec.true_t.size:  # the simulated ship's heading: its course over ground as the compass had it
        cog = _angle_interp(t, rec.true_t, rec.true_heading)
    else:
        cog = np.arctan2(ve, vn) % (2 * math.pi)
    under_way = np.hypot(ve, vn) >= UNDER_WAY_MPS
    wrap = np.vectorize(wrap_angle)
    pairs = {
        "indicated_minus_reference": wrap(indicated - real),
        "published_minus_reference": wrap(published - real),
        "reference_minus_cog": wrap(real - cog),
    }
    figures: dict[str, float] = {"heading_samples_under_way": float(under_way.sum())}
    parts = []
    for name, values in pairs.items():
        spread = _spread(values[under_way])
        for key, value in spread.items():
            figures[f"heading_{name}_{key}_rad"] = value
        parts.append(
            f"{name.replace('_', ' ')}: median {math.degrees(spread['median']):+.2f}°, "
            f"5–95 % {math.degrees(spread['p05']):+.2f}…{math.degrees(spread['p95']):+.2f}°, "
            f"RMS {math.degrees(spread['rms']):.2f}°"
        )
    report.checks.append(
        Check(
            f"simulated heading vs the log's heading ({reference.source}) and COG (information)",
            figures["heading_indicated_minus_reference_rms_rad"],
            None,
            None,
            "rad",
            "; ".join(parts)
            + f" (under way ≥ {UNDER_WAY_MPS:g} m/s, {int(under_way.sum())} outputs). The simulated ship's "
            "heading is its course over ground, so simulated − logged heading is mostly the log's own "
            "heading − COG (leeway, current, compass deviation), plus the simulated compass error",
            figures,
        )
    )
    report.series["reference"] = {
        "t": t,
        "indicated": indicated,
        "published": published,
        "reference": real,
        "cog": cog,
        "source": reference.source,
        "under_way": under_way,
    }


def plot_reference(report: Report, out: Path, colours: dict[str, str], title: str) -> Path | None:
    """``heading_vs_reference.png``: simulated indicated heading, the log's heading and COG [deg], and their
    differences [deg], flagged spans shaded."""
    series: dict[str, Any] | None = report.series.get("reference")
    if series is None or not series["t"].size:
        return None
    import matplotlib.pyplot as plt

    from ..plots import no_wrap
    from .compare import _flagged_spans, _shade

    t = series["t"]
    t0 = float(t[0])
    minutes = (t - t0) / 60
    fig, axes = plt.subplots(2, 1, figsize=(10, 7), sharex=True)
    lines = (
        ("indicated", "simulated indicated heading ψ + α", colours["recorded"]),
        ("reference", f"logged heading ({series['source']})", colours["reference"]),
        ("cog", "course over ground", colours["course"]),
    )
    for key, label, colour in lines:
        x, y = no_wrap(minutes, np.degrees(series[key]))
        axes[0].plot(x, y, color=colour, lw=0.8, label=label)
    axes[0].set_ylim(0, 360)
    axes[0].set_yticks(range(0, 361, 90))
    axes[0].set_ylabel("heading, course [deg]")
    axes[0].legend(fontsize=8, loc="best")
    wrap = np.vectorize(wrap_angle)
    for a, b, label, colour in (
        ("indicated", "reference", "simulated indicated − logged heading", colours["recorded"]),
        ("reference", "cog", "logged heading − COG", colours["reference"]),
    ):
        d = np.where(series["under_way"], np.degrees(wrap(series[a] - series[b])), np.nan)
        axes[1].plot(minutes, d, color=colour, lw=0.6, label=label)
    axes[1].set_ylabel("difference [deg] (under way)")
    axes[1].set_xlabel("time since the first output [min]")
    axes[1].legend(fontsize=8, loc="best")
    total = report.series.get("total")
    if total is not None:
        spans = _flagged_spans(total["t"], total["flagged_t"])
        for ax in axes:
            _shade(ax, spans, t0, label=False)
    for ax in axes:
        ax.grid(True, alpha=0.3)
    axes[0].set_title(title, fontsize=10)
    fig.tight_layout()
    path = out / "heading_vs_reference.png"
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def plot_smooth_ballistic(report: Report, out: Path, colours: dict[str, str], title: str) -> Path | None:
    """``ballistic_smooth_fit.png``: recorded x1 and the core on the smooth fit [arcmin], turns shaded."""
    series: dict[str, Any] | None = report.series.get("smooth_ballistic")
    if series is None:
        return None
    import matplotlib.pyplot as plt

    from .compare import ARCMIN

    t = series["t"]
    t0 = float(t[0])
    fig, ax = plt.subplots(figsize=(10, 4.5))
    for k, (a, b) in enumerate(series["turns"]):
        label = f"turns faster than {math.degrees(TURN_RATE):g}°/s" if k == 0 else None
        ax.axvspan((a - t0) / 60, (b - t0) / 60, color=colours["turn"], alpha=0.3, lw=0, label=label)
    ax.plot(
        (t - t0) / 60, series["recorded"] * ARCMIN, color=colours["recorded"], lw=0.8, label="recorded x1"
    )
    ax.plot(
        (t - t0) / 60,
        series["smooth"] * ARCMIN,
        "--",
        color=colours["theory"],
        lw=0.8,
        label="core (1.25) on a smoothing spline of the track",
    )
    ax.set_ylabel("ballistic deviation x1 [arcmin]")
    ax.set_xlabel("time since the first output [min]")
    ax.legend(fontsize=8, loc="best")
    ax.grid(True, alpha=0.3)
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    path = out / "ballistic_smooth_fit.png"
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
