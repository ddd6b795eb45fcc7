"""Benchmark of the batch integrator (core.batch) against today's monte_carlo and the scalar path, in
the same run, on one core. Goal (issue 10): >= 2e7 trajectory-steps/s for a batch of 1e4.

Every figure is a median over ``--repeats``; ratios are against the baselines measured in the same run.
The scalar limit is estimated two ways: for the Python scalar path, 4 evaluations of the right-hand
side per RK4 step (the step cannot be faster than its four rates_from_frame calls); for compiled
code, the 512-bit arithmetic instructions of one trajectory-step (counted in the kernel's assembly)
against the peak rate this core retires them (independent FMA chains, :func:`compiled_limit`).
The damped batch (oil vessel, auto valve, a fifth of it on legs) is timed too. The load average is
recorded (the machine is shared). Writes bench/results_batch.json.

    .venv/bin/python bench/bench_batch.py [--repeats 3] [--batch 10000] [--duration 600]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import statistics
import time
from pathlib import Path

import numpy as np

from gyrocompass_sim.core import (
    Circulation,
    Damping,
    Leg,
    LegSequence,
    ModelConstants,
    MotionInput,
    Valve,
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
    # compile afresh (the kernel is imported later): inspect_asm needs it for compiled_limit
    os.environ.setdefault("GYROCOMPASS_NO_JIT_CACHE", "1")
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
    if numba_available():
        # The damped batch (DAMPING.md oil vessel, valve auto: the manoeuvres close it), legs included.
        damped = PARAMS.with_damping(Damping())
        legs = LegSequence(
            10.0, 0.0, (Leg(0.0, 10.0, hold=60.0), Leg(math.radians(120), 14.0, turn_rate=math.radians(2)))
        )
        mixed = [legs if i % 5 == 4 else manoeuvres[i] for i in range(n)]
        start6 = _initial_states([damped] * n, list(lats), mixed, ["zero"] * n, 7)
        integrate_batch(damped, lats[:5], mixed[:5], 2.0, step, valve=Valve("auto"))

        def run_damped():
            integrate_batch(damped, lats, mixed, duration, step, initial_state=start6, valve=Valve("auto"))

        rate = n * duration / step / median_time(run_damped, args.repeats)
        report["batch_numba_damped_trajectory_steps_per_s"] = rate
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
    report["load_average"] = os.getloadavg()
    print(json.dumps(report, indent=2))
    Path(args.output).write_text(json.dumps(report, indent=2) + "\n", encoding="utf-8")


ARITHMETIC = re.compile(
    r"^\s*v(?:fn?m(?:add|sub)\d+|add|sub|mul|div|sqrt|max|min|and|xor|or|rndscale|cmp\w*|blendm)pd\s.*%zmm"
)


def _vector_ops(dispatcher) -> int:
    """512-bit arithmetic instructions (FMA, add, mul, div, sqrt, min/max, logic, compares, rounding,
    blends) in a compiled function: one per 8 trajectories in a vectorised loop."""
    asm = "\n".join(dispatcher.inspect_asm().values())
    return sum(1 for line in asm.splitlines() if ARITHMETIC.match(line))


def _peak_loop():  # type: ignore[no-untyped-def]
    """A vectorisable loop of 8 independent FMA chains, 8 deep, per element: the core's peak rate of
    512-bit arithmetic instructions (no loads, no spills, enough independent work to hide latency)."""
    from numba import njit, prange

    chains = "\n".join(f"            a{j} = x[i] + {j}.0" for j in range(8))
    steps = "\n".join(f"            a{j} = a{j} * 0.999 + 0.001" for _ in range(8) for j in range(8))
    total = " + ".join(f"a{j}" for j in range(8))
    source = (
        "def peak(x, out, reps):\n    for _ in range(reps):\n        for i in prange(x.shape[0]):\n"
        f"{chains}\n{steps}\n            out[i] = {total}\n    return out\n"
    )
    scope = {"prange": prange}
    exec(source, scope)  # noqa: S102 - generated straight-line code
    return njit(parallel=True, fastmath={"contract"})(scope["peak"])


def compiled_limit(n: int) -> dict:
    """A bound from this core's throughput: the 512-bit arithmetic instructions per trajectory-step of
    the kernel's loops (``_main4`` + ``_finish``, counted in their assembly, over 8 lanes) against the
    peak rate the core retires such instructions (:func:`_peak_loop`). Loads, stores and register
    spills are left out, so this is the arithmetic limit of this formulation on this core."""
    from gyrocompass_sim.core import _batch_kernel as kernel

    loop = _peak_loop()
    x = np.linspace(-3.0, 3.0, n)
    out = np.empty(n)
    loop(x, out, 1)
    reps = 200
    seconds = median_time(lambda: loop(x, out, reps), 5)
    ops_per_s = _vector_ops(loop) * (n / 8) * reps / seconds
    per_step = _vector_ops(kernel._main4) + _vector_ops(kernel._finish)
    return {
        "vector_ops_per_8_trajectory_steps": per_step,
        "peak_vector_ops_per_s": ops_per_s,
        "compiled_limit_trajectory_steps_per_s": 8 * ops_per_s / per_step,
    }


if __name__ == "__main__":
    main()
