"""Cost of damping and the damping figures (issue 8).

Cost: one RK4 step of the real-time stepper and one Monte Carlo trajectory-step, damped (six states, oil
vessel, valve open) against undamped (four states, the paper) measured alternately in the same run;
medians over repeats and their ratios. Figures: damped period, decay time and ratio per swing at 60°, 70°
and 80° (linear theory (D.5)); ISO 22090-1 settling time from 10°, 30° and 60° switch-on errors (nonlinear
run, DAMPING.md D4); second-kind errors of a 360° turn at 1°/s, 15 m/s, for the valve open, closed for
the turn + 5 min, and the geometric driver (space compass and the paper's compass). Writes
bench/results_damping.json.

    .venv/bin/python bench/bench_damping.py [--repeats 5]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import time
from pathlib import Path

import numpy as np

from gyrocompass_sim.core import (
    Damping,
    Leg,
    LegSequence,
    MotionInput,
    RealTimeStepper,
    Valve,
    damped_foundation,
    iso_settling,
    monte_carlo,
    roitenberg1964,
    simulate,
    space,
    switch_on,
    zero_start,
)

LAT = math.radians(60)
ARCMIN = 180 * 60 / math.pi


def paired_medians(first, second, repeats: int) -> tuple[float, float]:
    """Median wall times of two functions run alternately (so both see the same machine load)."""
    a, b = [], []
    for _ in range(repeats):
        for func, times in ((first, a), (second, b)):
            start = time.perf_counter()
            func()
            times.append(time.perf_counter() - start)
    return statistics.median(a), statistics.median(b)


def bench_step(repeats: int) -> dict:
    motion = MotionInput(LAT, 10.0, 5.0, 0.05, -0.1)
    undamped = roitenberg1964(LAT)
    damped = undamped.with_damping(Damping())
    plain = RealTimeStepper(undamped, zero_start(motion, undamped), max_step=1.0)
    oil = RealTimeStepper(damped, zero_start(motion, undamped), max_step=1.0, motion=motion)
    n = 10_000

    def run(stepper):
        def go():
            for _ in range(n):
                stepper.step(1.0, motion)

        return go

    t_plain, t_oil = paired_medians(run(plain), run(oil), repeats)
    return {
        "rk4_step_undamped_us": t_plain / n * 1e6,
        "rk4_step_damped_us": t_oil / n * 1e6,
        "ratio_damped_over_undamped": t_oil / t_plain,
    }


def bench_monte_carlo(repeats: int) -> dict:
    runs, duration, step = 2000, 900.0, 1.0
    psd = (0.0, 0.0, 1e-6, 0.0)
    undamped = roitenberg1964(LAT)
    damped = undamped.with_damping(Damping())

    def plain():
        monte_carlo(undamped, LAT, runs, duration, 300.0, psd, seed=1, step=step)

    def oil():
        monte_carlo(damped, LAT, runs, duration, 300.0, psd, seed=1, step=step)

    t_plain, t_oil = paired_medians(plain, oil, repeats)
    steps = runs * duration / step
    return {
        "undamped_trajectory_steps_per_s": steps / t_plain,
        "damped_trajectory_steps_per_s": steps / t_oil,
        "undamped_ns_per_trajectory_step": t_plain / steps * 1e9,
        "damped_ns_per_trajectory_step": t_oil / steps * 1e9,
        "ratio_damped_over_undamped": t_oil / t_plain,
        "runs": runs,
        "duration_s": duration,
    }


def modes() -> dict:
    out = {}
    for name, make in (("roitenberg1964", roitenberg1964), ("space", lambda lat: space())):
        for lat_deg in (60, 70, 80):
            lat = math.radians(lat_deg)
            df = damped_foundation(lat, make(lat).with_damping(Damping()))
            schuler, fast = df.modes
            out[f"{name}_{lat_deg}"] = {
                "damped_period1_min": schuler.damped_period / 60,
                "decay_time1_min": schuler.decay_time / 60,
                "ratio_per_swing1": schuler.ratio_per_swing,
                "damped_period2_min": fast.damped_period / 60,
                "decay_time2_min": fast.decay_time / 60,
                "oil_time_constants_min": [tc / 60 for tc in df.oil_time_constants],
                "roots_rad_s": [[float(r.real), float(r.imag)] for r in df.roots_matrix],
            }
    return out


def settling() -> dict:
    out = {}
    for lat_deg in (60, 70, 80):
        lat = math.radians(lat_deg)
        params = roitenberg1964(lat).with_damping(Damping())
        for error in (10, 30, 60):
            run = switch_on(params, lat, math.radians(error), 10 * 3600.0, 60.0)
            result = iso_settling(run.t, run.x[0])
            out[f"{lat_deg}_{error}"] = {
                "settle_time_h": None if result.settle_time is None else result.settle_time / 3600,
                "envelope_settle_time_h": result.envelope_settle_time / 3600,
                "settle_point_error_deg": math.degrees(result.settle_point_error),
                "limit_deg": 0.75 / math.cos(lat),
            }
    return out


def turn_360() -> LegSequence:
    rate = math.radians(1.0)
    legs = (Leg(math.radians(90), 15.0, hold=60.0),) + tuple(
        Leg(math.radians(90 + 120 * k), 15.0, turn_rate=rate) for k in (1, 2, 3)
    )
    return LegSequence(15.0, math.radians(90), legs)


def second_kind() -> dict:
    out = {}
    for name, base in (("space", space()), ("roitenberg1964", roitenberg1964(LAT))):
        cases = {
            "undamped": (None, "open", "zero"),
            "valve_open": (Damping(), "open", "steady"),
            "valve_closed_turn_plus_5min": (Damping(), "auto", "steady"),
            "valve_closed_whole_run": (Damping(), "closed", "steady"),
            "geometric_driver": (Damping(driver="geometric"), "open", "steady"),
        }
        for label, (damping, valve, start) in cases.items():
            run = simulate(
                base.with_damping(damping), turn_360(), LAT, 3 * 3600.0, 10.0, valve=Valve(valve), start=start
            )
            out[f"{name}_{label}"] = {
                "peak_x1_arcmin": float(np.max(np.abs(run.x[0]))) * ARCMIN,
                "peak_x1_rad": float(np.max(np.abs(run.x[0]))),
            }
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--output", default=str(Path(__file__).with_name("results_damping.json")))
    args = parser.parse_args()
    try:
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})  # one core
    except (AttributeError, OSError):
        pass
    report = {
        "cost_rk4_step": bench_step(args.repeats),
        "cost_monte_carlo": bench_monte_carlo(args.repeats),
        "modes": modes(),
        "settling": settling(),
        "second_kind_60deg": second_kind(),
    }
    print(json.dumps(report, indent=2))
    Path(args.output).write_text(json.dumps(report, indent=2) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
