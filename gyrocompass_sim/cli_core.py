"""Subcommands over the physics core: ``theory``, ``simulate``, ``montecarlo``, ``settle``.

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
from typing import Any

import numpy as np

from .core import (
    CompassParameters,
    MotionInput,
    SimulationResult,
    equilibrium,
    fixed_foundation,
    monte_carlo,
    resolve,
    simulate,
)
from .core.motion import Scenario
from .core.params import MOMENT_RANGE, ParameterError, check_range
from .core.scenarios import ScenarioSpec
from .outputs import check_distinct, check_file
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
    from .cli_damping import add_damping_options  # DAMPING.md

    add_damping_options(parser)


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
        if value is not None:  # 1e-6..1e6: a millionth to a million times the paper's compass and beyond
            overrides[field] = check_range(flag, value, MOMENT_RANGE[0], MOMENT_RANGE[1])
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
    if hasattr(args, "damping"):
        from .cli_damping import damping_from_args

        params = params.with_damping(damping_from_args(args, params, math.radians(design_deg)))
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
    omega1_approx, omega2_approx, approximation = ff.approximation()
    null_reasons: dict[str, str] = {}
    if omega1_approx is None:
        null_reasons["omega1_approx_rad_s"] = null_reasons["omega2_approx_rad_s"] = approximation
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
        "omega_approx_equation": approximation if omega1_approx is not None else None,
        "period1_min": _period_min(ff.omega1, "period1_min", null_reasons),
        "period2_min": _period_min(ff.omega2, "period2_min", null_reasons),
        "schuler_period_min": 2 * math.pi / nu / 60.0,
        "angular_momentum_Nms": params.angular_momentum,
        "spring_constant_Nm": params.spring_constant,
        "pendulous_moment_Nm": params.pendulous_moment,
    }
    if omega1_approx is None:
        null_reasons["omega_approx_equation"] = approximation
    if params.damping is not None:
        from .cli_damping import damped_theory

        result.update(damped_theory(latitude, params, null_reasons))
    else:
        result["damping"] = "none"
    for key, value in result.items():
        if isinstance(value, float) and not math.isfinite(value):
            result[key] = None
            null_reasons.setdefault(key, "not finite")
    if null_reasons:
        result["null_reasons"] = null_reasons
    json.dump(result, sys.stdout, indent=2)
    sys.stdout.write("\n")
    return 0


SCENARIO_FLAGS = {
    "scenario": "--scenario",
    "speed_mps": "--speed",
    "course_deg": "--initial-course-deg",
    "turn_rate_rad_s": "--turn-rate",
    "final_speed_mps": "--final-speed",
    "acceleration_mps2": "--acceleration",
    "final_course_deg": "--final-course-deg",
    "start_time_s": "--change-time",
}
"""The ``simulate`` flag of each :class:`ScenarioSpec` field."""


def scenario_from_args(args: argparse.Namespace) -> Scenario:
    """The ship-motion scenario selected on the command line (the core's one factory)."""
    spec = ScenarioSpec(
        scenario=args.scenario,
        speed_mps=args.speed,
        course_deg=args.initial_course_deg,
        turn_rate_rad_s=args.turn_rate,
        final_speed_mps=args.final_speed,
        acceleration_mps2=args.acceleration,
        final_course_deg=args.final_course_deg,
        start_time_s=args.change_time,
    )
    return spec.build(SCENARIO_FLAGS)


def _check_speed_has_equilibrium(
    scenario: Scenario, duration: float, latitude: float, params: CompassParameters
) -> None:
    """Fail early (exit 2) if the housing equation (4.2) has no root at some time of the scenario."""
    for t in np.linspace(0.0, duration, 50):
        v = scenario.velocity(float(t))
        equilibrium(MotionInput(latitude, v.v_east, v.v_north), params)


def _period_min(omega: float, key: str, null_reasons: dict[str, str]) -> float | None:
    """2π/ω in minutes, or None (with its reason) when ω is 0 at double precision."""
    if omega > 0 and math.isfinite(omega):
        return 2 * math.pi / omega / 60.0
    null_reasons[key] = f"the mode's frequency is {omega!r} rad/s at double precision (no period)"
    return None


def check_step_resolves_modes(flag: str, step: float, params: CompassParameters, latitude: float) -> None:
    """Refuse an RK4 step that cannot follow the compass's fastest mode or its oil (it would diverge):
    step·ω2 ≤ 1 with ω2 of (5.14), and step ≤ τ of the oil vessel (D.2)."""
    omega2 = fixed_foundation(latitude, params).omega2
    if math.isfinite(omega2) and step * omega2 > 1.0:
        raise ParameterError(
            f"{flag} = {step:g} s does not resolve the compass's fastest mode (ω2 = {omega2:.4g} rad/s, "
            f"period {2 * math.pi / omega2:.4g} s): RK4 needs step·ω2 ≤ 1, i.e. {flag} ≤ {1 / omega2:.4g} s"
        )
    damping = params.damping
    if damping is not None and damping.kind == "oil" and step > damping.tau:
        raise ParameterError(
            f"{flag} = {step:g} s is longer than the oil time constant τ = {damping.tau:g} s "
            f"(--damping-tau); RK4 needs {flag} ≤ τ"
        )


MAX_ROWS = 10_000_000
"""Most output rows (``--duration`` / ``--output-interval``) a command accepts."""
MAX_STEPS = 100_000_000
"""Most integration steps (``--duration`` / step) of one trajectory a command accepts."""
MAX_TRAJECTORY_STEPS = 10_000_000_000
"""Most ``--runs`` × steps of ``montecarlo`` (about an hour on one core)."""
MAX_SEED = 2**63 - 1


def check_seed(flag: str, value: int) -> int:
    """A random seed: an integer in [0, 2^63 − 1] (numpy refuses negative seeds)."""
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= MAX_SEED:
        raise ParameterError(f"{flag} = {value!r} is outside the allowed range [0, 2^63 - 1]")
    return value


def check_work(duration: float, interval: float, step: float | None, runs: int = 1) -> None:
    """Refuse requests whose size alone is absurd (rows, integration steps) before allocating them."""
    rows = duration / interval
    if rows > MAX_ROWS:
        raise ParameterError(
            f"--duration / --output-interval = {rows:.3g} output rows; at most {MAX_ROWS:.0e} are allowed"
        )
    if step is not None:
        steps = duration / step
        if steps > MAX_STEPS:
            raise ParameterError(
                f"--duration / step = {steps:.3g} integration steps; at most {MAX_STEPS:.0e} are allowed"
            )
        if runs * steps > MAX_TRAJECTORY_STEPS:
            raise ParameterError(
                f"--runs × steps = {runs * steps:.3g} trajectory-steps; at most {MAX_TRAJECTORY_STEPS:.0e} "
                "are allowed"
            )


def write_csv(path: Path | str, header: tuple[str, ...], rows: np.ndarray) -> None:
    """Write a CSV with ``header`` and one row per line of ``rows`` (full float precision)."""
    target = sys.stdout if str(path) == "-" else open(path, "w", newline="", encoding="utf-8")
    try:
        writer = csv.writer(target)
        writer.writerow(header)
        # csv formats a float with str(), which is repr() (shortest round-trip): full precision
        writer.writerows(np.asarray(rows, dtype=float).tolist())
    finally:
        if target is not sys.stdout:
            target.close()


def simulation_rows(result: SimulationResult) -> np.ndarray:
    """The rows of the ``simulate`` CSV: :data:`SIMULATE_COLUMNS`, then :data:`DAMPED_COLUMNS` if damped."""
    if result.b_ns is not None and result.b_ew is not None and result.valve_open is not None:
        damped = np.column_stack([result.b_ns, result.b_ew, result.valve_open.astype(float)])
        return np.column_stack([_undamped_rows(result), damped])
    return _undamped_rows(result)


def _undamped_rows(result: SimulationResult) -> np.ndarray:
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
    output = check_file("--output", args.output, args.overwrite)
    plot = check_file("--plot", args.plot, args.overwrite)
    check_distinct(("--output", output), ("--plot", plot))
    seed = check_seed("--seed", args.seed)
    params, latitude = compass_from_args(args)
    scenario = scenario_from_args(args)
    duration = check_range("--duration", args.duration, 0.0, None, low_open=True, unit=" s")
    interval = check_range("--output-interval", args.output_interval, 0.0, duration, low_open=True, unit=" s")
    max_step = check_range("--max-step", args.max_step, 0.0, 60.0, low_open=True, unit=" s")
    check_work(duration, interval, max_step if args.method == "rk4" else None)
    if args.method == "rk4":
        check_step_resolves_modes("--max-step", max_step, params, latitude)
    _check_speed_has_equilibrium(scenario, duration, latitude, params)
    psd_z = check_range("--torque-psd", args.torque_psd, 0.0, 1.0, unit=" N^2*m^2*s")
    options: dict[str, Any] = dict(
        start=args.start,
        model=args.model,
        fixed_latitude=args.fixed_latitude,
        torque_psd=(0.0, 0.0, psd_z, 0.0),
        seed=seed,
        method=args.method,
        max_step=max_step,
    )
    if params.damping is not None:  # the compiled kernel is undamped: it declines the valve option
        from .core.damping import Valve

        options["valve"] = Valve(args.valve)
    from .core.batch import simulate_compiled

    # The compiled kernel where it applies (same numbers to rounding, ~100x faster), else the core.
    result = simulate_compiled(params, scenario, latitude, duration, interval, **options)
    if result is None:
        result = simulate(params, scenario, latitude, duration, interval, **options)
    rows = simulation_rows(result)
    from .cli_damping import DAMPED_COLUMNS

    header = SIMULATE_COLUMNS + (DAMPED_COLUMNS if params.damping is not None else ())
    write_csv(output or "-", header, rows)
    if plot is not None:
        from .plots import plot_simulation

        plot_simulation(
            result, plot, title=f"{params.name}, φ = {math.degrees(latitude):g}°, {args.scenario}"
        )
    return 0


def cmd_montecarlo(args: argparse.Namespace) -> int:
    """Variance of x1..x4 under a white-noise M_z, sample over runs against (6.9)."""
    output = check_file("--output", args.output, args.overwrite)
    seed = check_seed("--seed", args.seed)
    params, latitude = compass_from_args(args)
    runs = int(check_range("--runs", args.runs, 2, 10_000_000))
    duration = check_range("--duration", args.duration, 0.0, None, low_open=True, unit=" s")
    interval = check_range("--output-interval", args.output_interval, 0.0, duration, low_open=True, unit=" s")
    psd = check_range("--torque-psd", args.torque_psd, 0.0, 1.0, low_open=True, unit=" N^2*m^2*s")
    step = check_range("--step", args.step, 0.0, interval, low_open=True, unit=" s")
    check_work(duration, interval, step, runs)
    check_step_resolves_modes("--step", step, params, latitude)
    with Progress("montecarlo", sys.stderr) as progress:
        result = monte_carlo(
            params,
            latitude,
            runs,
            duration,
            interval,
            (0.0, 0.0, psd, 0.0),
            seed=seed,
            step=step,
            progress=progress.update,
        )
    if params.damping is not None:  # (D.9): P(t) of the Jacobian at the damped settled state
        from .core import random_torque_covariance

        theory = random_torque_covariance(latitude, params, psd).variances(result.t)[:4]
    else:
        theory = fixed_foundation(latitude, params).variance(result.t, psd, params)
    write_csv(output or "-", MONTECARLO_COLUMNS, np.column_stack([result.t, result.variance.T, theory.T]))
    return 0


def add_overwrite_option(parser: argparse.ArgumentParser) -> None:
    """``--overwrite``: replace existing outputs (refused by default, checked before any work)."""
    parser.add_argument(
        "--overwrite", action="store_true", help="replace existing outputs (default: refuse them)"
    )


def add_subcommands(sub: argparse._SubParsersAction) -> None:
    """Register ``theory``, ``simulate``, ``montecarlo`` and ``settle``."""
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
        help="ship motion",
    )
    spec = ScenarioSpec()
    p.add_argument("--speed", type=float, default=spec.speed_mps, help="(initial) speed [m/s]")
    p.add_argument(
        "--turn-rate",
        type=float,
        default=spec.turn_rate_rad_s,
        help="turn rate w [rad/s]; circulation ψ = ψ0 − w t; course-change |w| > 0",
    )
    p.add_argument(
        "--initial-course-deg", type=float, default=spec.course_deg, help="initial course ψ0 [deg]"
    )
    p.add_argument(
        "--final-speed", type=float, default=spec.final_speed_mps, help="speed-change: final speed [m/s]"
    )
    p.add_argument(
        "--acceleration", type=float, default=spec.acceleration_mps2, help="speed-change: |dv/dt| [m/s²]"
    )
    p.add_argument(
        "--final-course-deg",
        type=float,
        default=spec.final_course_deg,
        help="course-change: final course [deg]",
    )
    p.add_argument(
        "--change-time", type=float, default=spec.start_time_s, help="time the manoeuvre starts [s]"
    )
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
    add_overwrite_option(p)
    from .cli_damping import add_settle_subcommand, add_valve_option

    add_valve_option(p)
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser("montecarlo", help="variance growth under random M_z against (6.9)")
    _add_compass_options(p)
    p.add_argument("--runs", type=int, default=2000, help="number of random-torque trajectories")
    p.add_argument("--duration", type=float, default=3600.0, help="[s]")
    p.add_argument("--output-interval", type=float, default=60.0, help="[s]")
    p.add_argument("--step", type=float, default=1.0, help="RK4 step [s]")
    p.add_argument("--torque-psd", type=float, required=True, help="M_z intensity S_M [N²·m²·s]")
    p.add_argument("--seed", type=int, default=0, help="random seed")
    p.add_argument("--output", default="-", help="CSV path (- = stdout)")
    add_overwrite_option(p)
    p.set_defaults(func=cmd_montecarlo)

    add_settle_subcommand(sub)
