"""Benchmarks of the physics core, each against scipy solve_ivp (DOP853) on the same problem.

Floors (issue 2): one RK4 step ≤ 20 µs; a 24 h deterministic run at 60° ≤ 2 s wall; vectorised Monte
Carlo ≥ 2e6 trajectory-steps/s on one core. Prints medians over repeats and ratios against the
baseline measured in the same run; writes bench/results_core.json.

    .venv/bin/python bench/bench_core.py [--repeats 5]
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
from scipy.integrate import solve_ivp

from gyrocompass_sim.core import (
    Leg,
    LegSequence,
    ModelConstants,
    MotionInput,
    RealTimeStepper,
    monte_carlo,
    roitenberg1964,
    simulate,
    zero_start,
)
from gyrocompass_sim.core.dynamics import frame_of, rates_from_frame

LAT = math.radians(60)
PARAMS = roitenberg1964(LAT)


def median_time(func, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        func()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def bench_single_step(repeats: int) -> dict:
    motion = MotionInput(LAT, 10.0, 5.0, 0.05, -0.1)
    stepper = RealTimeStepper(PARAMS, zero_start(motion, PARAMS), max_step=1.0)
    n = 20_000

    def ours():
        for _ in range(n):
            stepper.step(1.0, motion)

    constants = ModelConstants.from_parameters(PARAMS)
    frame = frame_of(motion, constants)
    y0 = np.array(zero_start(motion, PARAMS))
    n_scipy = 500

    def baseline():
        y = y0
        for _ in range(n_scipy):
            y = solve_ivp(
                lambda t, s: rates_from_frame(s[0], s[1], s[2], s[3], frame, constants),
                (0.0, 1.0), y, method="DOP853", rtol=1e-10, atol=1e-13,
            ).y[:, -1]  # fmt: skip

    ours_s = median_time(ours, repeats) / n
    base_s = median_time(baseline, repeats) / n_scipy
    return {"rk4_step_us": ours_s * 1e6, "solve_ivp_1s_step_us": base_s * 1e6, "speedup": base_s / ours_s}


def day_scenario() -> LegSequence:
    """24 h of zig-zag legs at 15 m/s: a 60° course change every 30 min, at 1°/s."""
    legs = tuple(Leg(math.radians(45 if k % 2 else 105), 15.0, hold=1800.0) for k in range(48))
    return LegSequence(15.0, math.radians(75), legs)


def bench_day(repeats: int) -> dict:
    scenario = day_scenario()
    duration = 86_400.0
    results = {}

    def ours():
        results["rk4"] = simulate(PARAMS, scenario, LAT, duration, 60.0, max_step=2.0)

    def baseline():
        results["dop853"] = simulate(
            PARAMS, scenario, LAT, duration, 60.0, method="adaptive", rtol=1e-9, atol=1e-12
        )

    ours_s = median_time(ours, repeats)
    base_s = median_time(baseline, max(1, repeats // 2))
    difference = float(np.max(np.abs(results["rk4"].alpha - results["dop853"].alpha)))
    return {
        "day_rk4_2s_wall_s": ours_s,
        "day_solve_ivp_dop853_wall_s": base_s,
        "speedup": base_s / ours_s,
        "max_alpha_difference_rad": difference,
    }


def bench_monte_carlo(repeats: int) -> dict:
    runs, duration, step = 2000, 1800.0, 1.0
    psd = (0.0, 0.0, 1e-6, 0.0)

    def ours():
        monte_carlo(PARAMS, LAT, runs, duration, 300.0, psd, seed=1, step=step)

    ours_s = median_time(ours, repeats)
    trajectory_steps = runs * duration / step
    # Baseline: solve_ivp DOP853 on the same N-trajectory system as one 4N-dimensional ODE (no noise,
    # since solve_ivp cannot hold a random moment over fixed steps), over the same simulated time.
    constants = ModelConstants.from_parameters(PARAMS)
    frame = frame_of(MotionInput(LAT), constants)
    rng = np.random.default_rng(0)
    y0 = (
        np.array(zero_start(MotionInput(LAT), PARAMS))[:, None] + 1e-4 * rng.standard_normal((4, runs))
    ).ravel()

    def rhs(t, y):
        a, b, g, d = y.reshape(4, runs)
        return np.concatenate(rates_from_frame(a, b, g, d, frame, constants, sin=np.sin, cos=np.cos))

    def baseline():
        solve_ivp(rhs, (0.0, duration), y0, method="DOP853", rtol=1e-10, atol=1e-13)

    base_s = median_time(baseline, max(1, repeats // 2))
    return {
        "montecarlo_trajectory_steps_per_s": trajectory_steps / ours_s,
        "montecarlo_wall_s": ours_s,
        "solve_ivp_equivalent_trajectory_steps_per_s": trajectory_steps / base_s,
        "speedup": base_s / ours_s,
        "runs": runs,
        "duration_s": duration,
        "step_s": step,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--output", default=str(Path(__file__).with_name("results_core.json")))
    args = parser.parse_args()
    try:
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})  # one core
    except (AttributeError, OSError):
        pass
    report = {
        "single_step": bench_single_step(args.repeats),
        "day_run": bench_day(args.repeats),
        "monte_carlo": bench_monte_carlo(args.repeats),
    }
    print(json.dumps(report, indent=2))
    floors = [
        ("RK4 step <= 20 us", report["single_step"]["rk4_step_us"] <= 20.0),
        ("24 h run <= 2 s", report["day_run"]["day_rk4_2s_wall_s"] <= 2.0),
        (">= 2e6 trajectory-steps/s", report["monte_carlo"]["montecarlo_trajectory_steps_per_s"] >= 2e6),
    ]
    for name, ok in floors:
        print(f"{'PASS' if ok else 'MISS'}  {name}")
    Path(args.output).write_text(json.dumps(report, indent=2) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
