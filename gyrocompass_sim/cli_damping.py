"""The damping options of the core subcommands and ``gyrocompass-sim settle`` (DAMPING.md, issue 8).

Kept apart from :mod:`.cli_core`, which calls in here: ``--damping`` and its options on every compass
command, the damped keys of ``theory``, and the ISO 22090-1 settling subcommand.
"""

from __future__ import annotations

import argparse
import json
import math
import sys

import numpy as np

from .cli_core import (
    _add_compass_options,
    add_overwrite_option,
    check_step_resolves_modes,
    check_work,
    compass_from_args,
    write_csv,
)
from .core import CompassParameters, MotionInput, ParameterError, iso_settling, switch_on
from .core.damped_theory import damped_foundation
from .core.damping import VALVE_MODES, damped_steady_state
from .core.params import (
    DAMPING_DRIVERS,
    DAMPING_KINDS,
    MAX_DAMPING_TAU_S,
    MIN_DAMPING_TAU_S,
    Damping,
    check_range,
    make_damping,
)
from .outputs import check_distinct, check_file

DAMPED_COLUMNS = ("b_ns_rad", "b_ew_rad", "valve_open")
"""Extra ``simulate`` CSV columns with damping (valve_open: 1 open, 0 closed)."""
SETTLE_COLUMNS = ("t_s", "heading_error_deg", "x2_rad", "x3_rad", "x4_rad", "b_ns_rad", "b_ew_rad")
"""Columns of the ``settle --output`` CSV."""


def add_damping_options(parser: argparse.ArgumentParser) -> None:
    """Damping of the compass (DAMPING.md): oil vessel or tilt damping."""
    parser.add_argument(
        "--damping",
        choices=DAMPING_KINDS,
        default=None,
        help="none (the paper) | oil (vessel, damping in azimuth) | tilt (Sperry type); "
        "default: none, or the compass file's",
    )
    parser.add_argument("--damping-k", type=float, default=None, help="oil: k_ns = k_ew in [0, 1) (0.70)")
    parser.add_argument("--damping-k-ew", type=float, default=None, help="oil: override k_ew in [0, 1)")
    parser.add_argument("--damping-tau", type=float, default=None, help="oil time constant τ [s] (√(R/g))")
    parser.add_argument(
        "--damping-driver",
        choices=DAMPING_DRIVERS,
        default=None,
        help="apparent (default) | geometric vertical",
    )
    parser.add_argument(
        "--tilt-damping-ratio",
        type=float,
        default=None,
        help="tilt: damping ratio ζ of the Schuler mode (0.33)",
    )


def damping_from_args(
    args: argparse.Namespace, params: CompassParameters, design_latitude: float
) -> Damping | None:
    """The damping selected by the ``--damping*`` options, starting from the compass file's."""
    base = params.damping
    kind = args.damping or (base.kind if base is not None else "none")
    given = [
        flag
        for flag, value in (
            ("--damping-k", args.damping_k),
            ("--damping-k-ew", args.damping_k_ew),
            ("--damping-tau", args.damping_tau),
            ("--damping-driver", args.damping_driver),
            ("--tilt-damping-ratio", args.tilt_damping_ratio),
        )
        if value is not None
    ]
    if kind == "none":
        if given:
            raise ParameterError(f"{given[0]} needs --damping oil or tilt (the compass is undamped)")
        return None
    if args.damping is None and not given:
        return base
    checks = (
        ("--damping-k", args.damping_k, 0.0, 1.0),
        ("--damping-k-ew", args.damping_k_ew, 0.0, 1.0),
        ("--tilt-damping-ratio", args.tilt_damping_ratio, 0.0, 1.0),
    )
    for flag, value, low, high in checks:
        if value is not None:
            check_range(flag, value, low, high, high_open=True)
    if args.damping_tau is not None:
        check_range("--damping-tau", args.damping_tau, MIN_DAMPING_TAU_S, MAX_DAMPING_TAU_S, unit=" s")
    same = base is not None and base.kind == kind
    k = args.damping_k if args.damping_k is not None else (base.k_ns if same and kind == "oil" else None)
    k_ew = args.damping_k_ew
    if k_ew is None and same and kind == "oil" and args.damping_k is None:
        k_ew = base.k_ew
    tau = args.damping_tau if args.damping_tau is not None else (base.tau if same else None)
    driver = args.damping_driver or (base.driver if same else "apparent")
    return make_damping(
        kind,
        k=k,
        k_ew=k_ew,
        tau=tau,
        driver=driver,
        tilt_damping_ratio=args.tilt_damping_ratio,
        latitude=design_latitude,
        earth=params.earth,
    )


def damped_theory(latitude: float, params: CompassParameters, null_reasons: dict[str, str]) -> dict:
    """The damped keys of ``theory`` (DAMPING.md D3): modes and oil time constants of (D.5), settled state."""
    damping = params.damping
    assert damping is not None
    out: dict[str, object] = {
        "damping": damping.kind,
        "damping_k_ns": damping.k_ns,
        "damping_k_ew": damping.k_ew,
        "damping_tau_s": damping.tau,
        "damping_k_t": damping.k_t,
        "damping_driver": damping.driver,
    }
    df = damped_foundation(latitude, params)
    modes = df.modes
    out["roots_rad_s"] = [[float(r.real), float(r.imag)] for r in sorted(df.roots_matrix, key=abs)]
    for index, label in ((0, "1"), (1, "2")):
        mode = modes[index] if len(modes) > index else None
        keys = (f"damped_period{label}_min", f"decay_time{label}_min")
        if mode is None:
            for key in keys:
                out[key] = None
                null_reasons[key] = "the mode is not oscillatory at this setting (no complex pair)"
            if label == "1":
                out["ratio_per_swing1"] = None
                null_reasons["ratio_per_swing1"] = null_reasons[keys[0]]
            continue
        out[keys[0]] = mode.damped_period / 60.0
        out[keys[1]] = None if mode.decay_time is None else mode.decay_time / 60.0
        if mode.decay_time is None:
            null_reasons[keys[1]] = "the mode is not damped (Re λ ≥ 0)"
        if label == "1":
            out["ratio_per_swing1"] = mode.ratio_per_swing
    out["oil_time_constants_min"] = [tc / 60.0 for tc in df.oil_time_constants]
    try:
        settled = damped_steady_state(MotionInput(latitude), params)
        out["settled_tilt_deg"] = math.degrees(settled[1])
        out["settled_heading_error_deg"] = math.degrees(settled[0])
    except ParameterError as error:
        out["settled_tilt_deg"] = out["settled_heading_error_deg"] = None
        null_reasons["settled_tilt_deg"] = null_reasons["settled_heading_error_deg"] = str(error)
    out["settled_tilt_linear_deg"] = math.degrees(float(df.settled[1]))
    out["settled_heading_error_linear_deg"] = math.degrees(float(df.settled[0]))
    return out


def cmd_settle(args: argparse.Namespace) -> int:
    """Switch-on at rest with a heading error; settling after ISO 22090-1 §3.10–3.11 (DAMPING.md D4)."""
    plot = check_file("--plot", args.plot, args.overwrite)
    output = check_file("--output", args.output, args.overwrite)
    check_distinct(("--output", output), ("--plot", plot))
    params, latitude = compass_from_args(args)
    error0 = math.radians(check_range("--initial-error-deg", args.initial_error_deg, -180.0, 180.0))
    duration = check_range("--duration", args.duration, 0.0, None, low_open=True, unit=" s")
    interval = check_range("--output-interval", args.output_interval, 0.0, 1800.0, low_open=True, unit=" s")
    max_step = check_range("--max-step", args.max_step, 0.0, 60.0, low_open=True, unit=" s")
    check_work(duration, interval, max_step)
    check_step_resolves_modes("--max-step", max_step, params, latitude)
    run = switch_on(params, latitude, error0, duration, interval, max_step=max_step)
    heading_error = run.x[0]  # at rest α* = 0: indicated − true heading
    result = iso_settling(run.t, heading_error)
    limit_deg = 0.75 / math.cos(latitude)  # A.821: ±0.75°·sec φ
    sp_deg = None if result.settle_point_error is None else math.degrees(result.settle_point_error)
    reasons = [result.reason] if result.reason else []
    if params.damping is None:
        reasons.insert(0, "the undamped compass (the paper's) never settles: its oscillation does not decay")
    report = {
        "compass": params.name,
        "damping": "none" if params.damping is None else params.damping.kind,
        "latitude_deg": math.degrees(latitude),
        "initial_error_deg": math.degrees(error0),
        "duration_h": duration / 3600.0,
        "settle_time_h": None if result.settle_time is None else result.settle_time / 3600.0,
        "envelope_settle_time_h": (
            None if result.envelope_settle_time is None else result.envelope_settle_time / 3600.0
        ),
        "settle_point_error_deg": sp_deg,
        "settle_triple_span_deg": None if result.triple_span is None else math.degrees(result.triple_span),
        "settle_point_limit_deg": limit_deg,
        "settle_point_within_limit": None if sp_deg is None else abs(sp_deg) <= limit_deg,
        "settled_within_6h": result.settle_time is not None and result.settle_time <= 6 * 3600.0,
        "readings": [
            {"t_h": float(t) / 3600.0, "error_deg": math.degrees(float(e))}
            for t, e in zip(result.reading_times, result.readings, strict=True)
        ],
        "settle_point_readings": [
            {"t_h": float(t) / 3600.0, "error_deg": math.degrees(float(e))}
            for t, e in zip(result.settle_point_times, result.settle_point_readings, strict=True)
        ],
        "reason": "; ".join(reasons),
    }
    if output is not None:
        zeros = np.zeros_like(run.t)
        b_ns = run.b_ns if run.b_ns is not None else zeros
        b_ew = run.b_ew if run.b_ew is not None else zeros
        rows = np.column_stack([run.t, np.degrees(heading_error), run.x[1], run.x[2], run.x[3], b_ns, b_ew])
        write_csv(output, SETTLE_COLUMNS, rows)
    if plot is not None:
        from .plots import plot_settling

        title = (
            f"{params.name}, {report['damping']} damping, φ = {math.degrees(latitude):g}°, switch-on error "
        )
        plot_settling(run.t, heading_error, result, plot, title=f"{title}{math.degrees(error0):g}°")
    json.dump(report, sys.stdout, indent=2)
    sys.stdout.write("\n")
    return 0


def add_valve_option(parser: argparse.ArgumentParser) -> None:
    """``--valve`` of ``simulate``."""
    parser.add_argument(
        "--valve",
        choices=VALVE_MODES,
        default="open",
        help="oil valve: open | closed (frozen) | auto (closed in manoeuvres and 300 s after)",
    )


def add_settle_subcommand(sub: argparse._SubParsersAction) -> None:
    """Register ``settle``."""
    p = sub.add_parser("settle", help="switch-on at rest: ISO 22090-1 settling time and settle-point error")
    _add_compass_options(p)
    p.add_argument("--initial-error-deg", type=float, required=True, help="heading error at switch-on [deg]")
    p.add_argument("--duration", type=float, default=28800.0, help="simulated time [s] (8 h)")
    p.add_argument("--output-interval", type=float, default=60.0, help="sample spacing [s]")
    p.add_argument("--max-step", type=float, default=2.0, help="RK4 step [s]")
    p.add_argument("--plot", default=None, help="PNG: heading error, the 0.7° band and the readings")
    p.add_argument("--output", default=None, help="CSV of the heading error (t_s, heading_error_deg, ...)")
    add_overwrite_option(p)
    p.set_defaults(func=cmd_settle)
