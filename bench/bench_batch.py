"""Benchmark of the batch integrator (core.batch) against today's monte_carlo and the scalar path, in
the same run, on one core. Goal (issue 10): >= 2e7 trajectory-steps/s for a batch of 1e4.

Every figure is a median over ``--repeats``; ratios are against the baselines measured in the same run.
The scalar limit is estimated two ways: for the Python scalar path, 4 evaluations of the right-hand
side per RK4 step (the step cannot be faster than its four rates_from_frame calls); for compiled
code, the floating-point operations of one RK4 trajectory-step divided by the core's measured
throughput of the same kind of arithmetic (the kernel's own sincos polynomial run in a vectorised
loop). Writes bench/results_batch.json.

    .venv/bin/python bench/bench_batch.py [--repeats 3] [--batch 10000] [--duration 600]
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
    Circulation,
    ModelConstants,
    MotionInput,
    monte_carlo,
    roitenberg1964,
    simulate,
)
from gyrocompass_sim.core.batch import Manoeuvre, _initial_states, integrate_batch, numba_available
from gyrocompass_sim.core.dynamics import frame_of, rates_from_frame

LAT = math.radians(60)
PARAMS = roitenberg1964(LAT)
PSD = (0.0, 0.0, 1e-6, 0.0)


def median_time(func, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        func()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--batch", type=int, default=10_000)
    parser.add_argument("--duration", type=float, default=600.0)
    parser.add_argument("--output", default=str(Path(__file__).with_name("results_batch.json")))
    args = parser.parse_args()
    try:
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})  # one core
    except (AttributeError, OSError):
        pass
    if numba_available():
        import numba

        numba.set_num_threads(1)
    n, duration, step = args.batch, args.duration, 1.0
    steps = duration / step
    report: dict = {"batch": n, "duration_s": duration, "step_s": step}

    # Baseline 1: today's monte_carlo (one case at rest, vectorised numpy RK4), same batch size.
    def mc():
        monte_carlo(PARAMS, LAT, n, duration, duration, PSD, seed=1, step=step)

    mc_rate = n * steps / median_time(mc, args.repeats)
    report["monte_carlo_trajectory_steps_per_s"] = mc_rate

    # Baseline 2: the scalar path, simulate() rk4 one trajectory at a time (a circulation).
    scenario = Circulation(15.0, math.pi / 2, 0.01745)
    scalar_duration = 1800.0

    def scalar():
        simulate(PARAMS, scenario, LAT, scalar_duration, step, max_step=step)

    scalar_rate = (scalar_duration / step) / median_time(scalar, args.repeats)
    report["scalar_simulate_trajectory_steps_per_s"] = scalar_rate
    constants = ModelConstants.from_parameters(PARAMS)
    frame = frame_of(MotionInput(LAT, 15.0, 0.0, 0.0, 0.26), constants)
    calls = 20_000

    def rhs():
        for _ in range(calls):
            rates_from_frame(0.01, 1e-4, 1e-4, 0.3, frame, constants)

    rhs_s = median_time(rhs, args.repeats) / calls
    report["scalar_python_limit_trajectory_steps_per_s"] = 1.0 / (4 * rhs_s)

    # The batch: mixed latitudes 10°..80°, mixed manoeuvres, one compass.
    lats = np.radians(np.linspace(10.0, 80.0, n))
    kinds = [
        Manoeuvre.circulation(15.0, math.pi / 2, 0.01745),
        Manoeuvre.steady(12.0, math.radians(30)),
        Manoeuvre.speed_change(0.0, 5.0, 15.0, 0.1, 60.0),
        Manoeuvre.course_change(10.0, 0.0, math.radians(90), math.radians(1), 30.0),
    ]
    manoeuvres = [kinds[i % 4] for i in range(n)]
    start = _initial_states([PARAMS] * n, list(lats), manoeuvres, ["zero"] * n)
    engines = ["numpy"] + (["numba"] if numba_available() else [])
    for engine in engines:
        integrate_batch(PARAMS, lats[:4], manoeuvres[:4], 2.0, step, engine=engine)  # compile / warm up
        dur = duration if engine == "numba" else min(duration, 120.0)
        for label, psd in (("deterministic", (0.0, 0.0, 0.0, 0.0)), ("random_torque", PSD)):

            def run(engine=engine, dur=dur, psd=psd):
                integrate_batch(
                    PARAMS,
                    lats,
                    manoeuvres,
                    dur,
                    step,
                    torque_psd=psd,
                    seed=7,
                    initial_state=start,
                    engine=engine,
                )

            rate = n * dur / step / median_time(run, args.repeats)
            report[f"batch_{engine}_{label}_trajectory_steps_per_s"] = rate
    best = report.get(
        "batch_numba_deterministic_trajectory_steps_per_s",
        report["batch_numpy_deterministic_trajectory_steps_per_s"],
    )
    report["ratio_batch_vs_monte_carlo"] = best / mc_rate
    report["ratio_batch_vs_scalar"] = best / scalar_rate
    if numba_available():
        report.update(compiled_limit(n))
        report["fraction_of_compiled_limit"] = best / report["compiled_limit_trajectory_steps_per_s"]
    report["goal_2e7_met"] = best >= 2e7
    print(json.dumps(report, indent=2))
    Path(args.output).write_text(json.dumps(report, indent=2) + "\n", encoding="utf-8")


# Floating-point work of one RK4 trajectory-step of the kernel, counted from _batch_kernel.py:
# per stage 4 sincos (each ~38 flops: reduction 7, two polynomials 24, quadrant 7), the rates of
# §5.3 with the frame (1.2), (1.14) (~120 flops, one division); 3 course sincos and 3 velocity
# evaluations (~14 each), 3 latitude shifts (~14 each), the RK4 combination (~40), the metrics
# update (sincos, atan2 ~30, velocity, ~30 more).
FLOPS_PER_STEP = 4 * (4 * 38 + 120) + 3 * (38 + 14) + 3 * 14 + 40 + (38 + 14 + 30 + 30)


def compiled_limit(n: int) -> dict:
    """Flop throughput of the kernel's own vectorised sincos loop on this core -> steps/s bound."""
    from numba import njit, prange

    from gyrocompass_sim.core._batch_kernel import sincos

    @njit(parallel=True, fastmath={"contract"})
    def loop(x, out, reps):
        for _ in range(reps):
            for i in prange(x.shape[0]):
                s, c = sincos(x[i])
                out[i] = s + c
        return out

    x = np.linspace(-3.0, 3.0, n)
    out = np.empty(n)
    loop(x, out, 1)
    reps = 200
    seconds = median_time(lambda: loop(x, out, reps), 3)
    flops_per_s = 39 * n * reps / seconds
    return {
        "compiled_flops_per_trajectory_step": FLOPS_PER_STEP,
        "measured_vector_flops_per_s": flops_per_s,
        "compiled_limit_trajectory_steps_per_s": flops_per_s / FLOPS_PER_STEP,
    }


if __name__ == "__main__":
    main()
