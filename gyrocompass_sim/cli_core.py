"""Subcommands over the physics core: ``theory``, ``simulate``, ``montecarlo``.

Degrees on the command line (flags ending ``-deg``), SI elsewhere; CSV angles in radians unless the
column ends in ``_deg``.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
from pathlib import Path

import numpy as np

from .core import (
    Circulation,
    CompassParameters,
    MotionInput,
    ParameterError,
    SimulationResult,
    SteadyCourse,
    course_change,
    equilibrium,
    fixed_foundation,
    monte_carlo,
    resolve,
    simulate,
    speed_change,
)
from .core.motion import Scenario
from .core.params import check_range
from .progress import Progress

SIMULATE_COLUMNS = (
    "t_s",
    "latitude_deg",
    "v_east_mps",
    "v_north_mps",
    "course_deg",
    "alpha_rad",
    "beta_rad",
    "gamma_rad",
    "delta_rad",
    "alpha_star_rad",
    "delta_star_rad",
    "x1_rad",
    "x2_rad",
    "x3_rad",
    "x4_rad",
    "heading_indicated_deg",
    "heading_corrected_deg",
)
MONTECARLO_COLUMNS = (
    "t_s",
    "var_x1",
    "var_x2",
    "var_x3",
    "var_x4",
    "theory_var_x1",
    "theory_var_x2",
    "theory_var_x3",
    "theory_var_x4",
)


def _add_compass_options(parser: argparse.ArgumentParser) -> None:
    """Options that select and override the compass parameters."""
    parser.add_argument("--latitude-deg", type=float, required=True, help="latitude φ [deg], |φ| < 85")
    parser.add_argument(
        "--compass", default="roitenberg1964", help="preset (roitenberg1964 | space) or a YAML file (config/)"
    )
    parser.add_argument(
        "--epsilon-deg", type=float, default=None, help="design angle ε [deg] (default: (5.4))"
    )
    parser.add_argument(
        "--design-latitude-deg",
        type=float,
        default=None,
        help="latitude at which ε satisfies (5.4) [deg] (default: the simulated latitude)",
    )
    parser.add_argument("--angular-momentum", type=float, default=None, help="override 2B [N·m·s]")
    parser.add_argument("--spring-constant", type=float, default=None, help="override κ [N·m]")
    parser.add_argument("--pendulous-moment", type=float, default=None, help="override lP [N·m]")


def compass_from_args(args: argparse.Namespace) -> tuple[CompassParameters, float]:
    """Validated parameters and latitude [rad] from the command-line options."""
    latitude_deg = check_range("--latitude-deg", args.latitude_deg, -90.0, 90.0)
    design_deg = latitude_deg if args.design_latitude_deg is None else args.design_latitude_deg
    design_deg = check_range("--design-latitude-deg", design_deg, -90.0, 90.0)
    epsilon = None
    if args.epsilon_deg is not None:
        epsilon = math.radians(check_range("--epsilon-deg", args.epsilon_deg, 0.0, 90.0, low_open=True))
    overrides = {}
    for flag, field in (
        ("--angular-momentum", "angular_momentum"),
        ("--spring-constant", "spring_constant"),
        ("--pendulous-moment", "pendulous_moment"),
    ):
        value = getattr(args, field)
        if value is not None:
            overrides[field] = check_range(flag, value, 0.0, None, low_open=True)
    if overrides:
        from dataclasses import replace

        from .core.params import design_epsilon

        base = resolve(args.compass, math.radians(design_deg), epsilon=epsilon)
        params = replace(base, **overrides)
        if epsilon is None and params.name == "roitenberg1964":
            params = params.with_epsilon(
                design_epsilon(
                    math.radians(design_deg),
                    params.angular_momentum,
                    params.spring_constant,
                    params.pendulous_moment,
                    params.earth,
                )
            )
    else:
        params = resolve(args.compass, math.radians(design_deg), epsilon=epsilon)
    latitude = params.check_latitude(math.radians(latitude_deg), "--latitude-deg")
    return params, latitude


def cmd_theory(args: argparse.Namespace) -> int:
    """Print the equilibrium and the fixed-foundation theory as one JSON object."""
    params, latitude = compass_from_args(args)
    speed = check_range("--speed", args.speed, 0.0, None, unit=" m/s")
    course = math.radians(check_range("--course-deg", args.course_deg, -360.0, 360.0))
    motion = MotionInput(latitude, speed * math.sin(course), speed * math.cos(course))
    eq = equilibrium(motion, params)
    ff = fixed_foundation(latitude, params)
    omega1_approx, omega2_approx = ff.approximate_frequencies()
    nu = params.earth.schuler_frequency
    result = {
        "compass": params.name,
        "latitude_deg": math.degrees(latitude),
        "speed_mps": speed,
        "course_deg": math.degrees(course),
        "epsilon_deg": math.degrees(params.epsilon),
        "alpha_star_deg": math.degrees(eq.alpha_star),
        "delta_star_deg": math.degrees(eq.delta_star),
        "V_mps": eq.speed,
        "fixed_foundation_delta_star_deg": math.degrees(ff.delta_star),
        "nu_rad_s": nu,
        "mu_rad_s": ff.mu,
        "Omega_rad_s": ff.frame_rate,
        "omega1_rad_s": ff.omega1,
        "omega2_rad_s": ff.omega2,
        "omega1_approx_rad_s": omega1_approx,
        "omega2_approx_rad_s": omega2_approx,
        "period1_min": ff.period1 / 60.0,
        "period2_min": ff.period2 / 60.0,
        "schuler_period_min": 2 * math.pi / nu / 60.0,
        "angular_momentum_Nms": params.angular_momentum,
        "spring_constant_Nm": params.spring_constant,
        "pendulous_moment_Nm": params.pendulous_moment,
    }
    json.dump(result, sys.stdout, indent=2)
    sys.stdout.write("\n")
    return 0


def scenario_from_args(args: argparse.Namespace) -> Scenario:
    """The ship-motion scenario selected on the command line."""
    speed = check_range("--speed", args.speed, 0.0, None, unit=" m/s")
    course = math.radians(check_range("--initial-course-deg", args.initial_course_deg, -360.0, 360.0))
    change_time = check_range("--change-time", args.change_time, 0.0, None, unit=" s")
    if args.scenario == "circulation":
        turn_rate = check_range("--turn-rate", args.turn_rate, -1.0, 1.0, unit=" rad/s")
        return Circulation(speed, course, turn_rate, change_time)
    if args.scenario == "steady":
        return SteadyCourse(speed, course)
    if args.scenario == "speed-change":
        final = check_range("--final-speed", args.final_speed, 0.0, None, unit=" m/s")
        accel = check_range("--acceleration", args.acceleration, 0.0, None, low_open=True, unit=" m/s^2")
        return speed_change(course, speed, final, accel, change_time)
    if args.scenario == "course-change":
        final = math.radians(check_range("--final-course-deg", args.final_course_deg, -360.0, 360.0))
        rate = check_range("--turn-rate", abs(args.turn_rate), 0.0, 1.0, low_open=True, unit=" rad/s")
        return course_change(speed, course, final, rate, change_time)
    raise ParameterError(f"--scenario = {args.scenario!r} is not known")


def _check_speed_has_equilibrium(
    scenario: Scenario, duration: float, latitude: float, params: CompassParameters
) -> None:
    """Fail early (exit 2) if the housing equation (4.2) has no root at some time of the scenario."""
    for t in np.linspace(0.0, duration, 50):
        v = scenario.velocity(float(t))
        equilibrium(MotionInput(latitude, v.v_east, v.v_north), params)


def write_csv(path: Path | str, header: tuple[str, ...], rows: np.ndarray) -> None:
    """Write a CSV with ``header`` and one row per line of ``rows`` (full float precision)."""
    target = sys.stdout if str(path) == "-" else open(path, "w", newline="", encoding="utf-8")
    try:
        writer = csv.writer(target)
        writer.writerow(header)
        for row in np.asarray(rows, dtype=float).tolist():
            writer.writerow([repr(v) for v in row])
    finally:
        if target is not sys.stdout:
            target.close()


def simulation_rows(result: SimulationResult) -> np.ndarray:
    """The rows of the ``simulate`` CSV (:data:`SIMULATE_COLUMNS`) for a result."""
    return np.column_stack(
        [
            result.t,
            np.degrees(result.latitude),
            result.v_east,
            result.v_north,
            np.degrees(result.course),
            result.alpha,
            result.beta,
            result.gamma,
            result.delta,
            result.alpha_star,
            result.delta_star,
            result.x.T,
            np.degrees(result.heading_indicated),
            np.degrees(result.heading_corrected),
        ]
    )


def cmd_simulate(args: argparse.Namespace) -> int:
    """Run one scenario and write a CSV (and a plot)."""
    params, latitude = compass_from_args(args)
    scenario = scenario_from_args(args)
    duration = check_range("--duration", args.duration, 0.0, None, low_open=True, unit=" s")
    interval = check_range("--output-interval", args.output_interval, 0.0, duration, low_open=True, unit=" s")
    _check_speed_has_equilibrium(scenario, duration, latitude, params)
    psd_z = check_range("--torque-psd", args.torque_psd, 0.0, None, unit=" N^2*m^2*s")
    options = dict(
        start=args.start,
        model=args.model,
        fixed_latitude=args.fixed_latitude,
        torque_psd=(0.0, 0.0, psd_z, 0.0),
        seed=args.seed,
        method=args.method,
        max_step=check_range("--max-step", args.max_step, 0.0, 60.0, low_open=True, unit=" s"),
    )
    from .core.batch import simulate_compiled

    # The compiled kernel where it applies (same numbers to rounding, ~100x faster), else the core.
    result = simulate_compiled(params, scenario, latitude, duration, interval, **options)
    if result is None:
        result = simulate(params, scenario, latitude, duration, interval, **options)
    rows = simulation_rows(result)
    write_csv(args.output, SIMULATE_COLUMNS, rows)
    if args.plot:
        from .plots import plot_simulation

        plot_simulation(
            result, args.plot, title=f"{params.name}, φ = {math.degrees(latitude):g}°, {args.scenario}"
        )
    return 0


def cmd_montecarlo(args: argparse.Namespace) -> int:
    """Variance of x1..x4 under a white-noise M_z, sample over runs against (6.9)."""
    params, latitude = compass_from_args(args)
    runs = int(check_range("--runs", args.runs, 2, 10_000_000))
    duration = check_range("--duration", args.duration, 0.0, None, low_open=True, unit=" s")
    interval = check_range("--output-interval", args.output_interval, 0.0, duration, low_open=True, unit=" s")
    psd = check_range("--torque-psd", args.torque_psd, 0.0, None, low_open=True, unit=" N^2*m^2*s")
    step = check_range("--step", args.step, 0.0, interval, low_open=True, unit=" s")
    with Progress("montecarlo", sys.stderr) as progress:
        result = monte_carlo(
            params,
            latitude,
            runs,
            duration,
            interval,
            (0.0, 0.0, psd, 0.0),
            seed=args.seed,
            step=step,
            progress=progress.update,
        )
    theory = fixed_foundation(latitude, params).variance(result.t, psd, params)
    write_csv(args.output, MONTECARLO_COLUMNS, np.column_stack([result.t, result.variance.T, theory.T]))
    return 0


def add_subcommands(sub: argparse._SubParsersAction) -> None:
    """Register ``theory``, ``simulate`` and ``montecarlo``."""
    p = sub.add_parser("theory", help="equilibrium and natural frequencies as JSON")
    _add_compass_options(p)
    p.add_argument("--speed", type=float, default=0.0, help="ship speed over ground [m/s]")
    p.add_argument("--course-deg", type=float, default=0.0, help="course, clockwise from North [deg]")
    p.set_defaults(func=cmd_theory)

    p = sub.add_parser("simulate", help="simulate a manoeuvre, write CSV (and a plot)")
    _add_compass_options(p)
    p.add_argument(
        "--scenario",
        choices=("circulation", "steady", "speed-change", "course-change"),
        default="circulation",
    )
    p.add_argument("--speed", type=float, default=15.0, help="(initial) speed [m/s]")
    p.add_argument(
        "--turn-rate", type=float, default=0.01745, help="turn rate w [rad/s]; circulation ψ = ψ0 − w t"
    )
    p.add_argument("--initial-course-deg", type=float, default=90.0, help="initial course ψ0 [deg]")
    p.add_argument("--final-speed", type=float, default=0.0, help="speed-change: final speed [m/s]")
    p.add_argument("--acceleration", type=float, default=0.05, help="speed-change: |dv/dt| [m/s²]")
    p.add_argument("--final-course-deg", type=float, default=0.0, help="course-change: final course [deg]")
    p.add_argument("--change-time", type=float, default=0.0, help="time the manoeuvre starts [s]")
    p.add_argument("--duration", type=float, default=1800.0, help="simulated time [s]")
    p.add_argument("--output-interval", type=float, default=10.0, help="CSV row spacing [s]")
    p.add_argument("--output", default="-", help="CSV path (- = stdout)")
    p.add_argument(
        "--start", choices=("zero", "steady"), default="zero", help="paper's x(0)=0 or steady state"
    )
    p.add_argument("--model", choices=("nonlinear", "linear"), default="nonlinear", help="(1.25) or (4.3)")
    p.add_argument("--method", choices=("rk4", "adaptive"), default="rk4", help="fixed-step RK4 or DOP853")
    p.add_argument("--max-step", type=float, default=1.0, help="RK4 step [s]")
    p.add_argument("--fixed-latitude", action="store_true", help="hold φ instead of φ' = v_N/R")
    p.add_argument("--torque-psd", type=float, default=0.0, help="white-noise M_z intensity S_M [N²·m²·s]")
    p.add_argument("--seed", type=int, default=0, help="random seed")
    p.add_argument("--plot", default=None, help="write a PNG plot here")
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser("montecarlo", help="variance growth under random M_z against (6.9)")
    _add_compass_options(p)
    p.add_argument("--runs", type=int, default=2000)
    p.add_argument("--duration", type=float, default=3600.0, help="[s]")
    p.add_argument("--output-interval", type=float, default=60.0, help="[s]")
    p.add_argument("--step", type=float, default=1.0, help="RK4 step [s]")
    p.add_argument("--torque-psd", type=float, required=True, help="M_z intensity S_M [N²·m²·s]")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--output", default="-", help="CSV path (- = stdout)")
    p.set_defaults(func=cmd_montecarlo)
