"""Present-heading figures of the sensor (issue 7 §1) and its speed without ROS.

Prints, for the manoeuvres of test/test_sensor_present.py at 60° and 80°: the RMS and max error of the
published heading against the truth (ψ of the exact scenario + α of the core on the exact motion),
outside and inside the first second after each kink, for noise-free 10 Hz inputs, for GNSS-like noise
(σ_v = 0.05 m/s) at 1 Hz, and for the old state-time outputs read on arrival. Then the sensor's ticks
per second without ROS (10 Hz inputs, 10 Hz ticks), median of 5 runs. Writes bench/results_present.json.

    .venv/bin/python bench/bench_present.py
"""

from __future__ import annotations

import json
import statistics
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "test"))

from test_sensor_present import CASES, figures, run  # noqa: E402

from gyrocompass_sim.sensor.compass import CompassSensor  # noqa: E402
from gyrocompass_sim.sensor.config import PipelineConfig  # noqa: E402
from gyrocompass_sim.sensor.samples import INPUT_VEL, NS, FixSample, VelSample  # noqa: E402


def ticks_per_second(output_time: str, seconds: float = 300.0) -> float:
    """Sensor ticks per wall second, 10 Hz inputs and ticks, a steady course at 60°."""
    sensor = CompassSensor(PipelineConfig(output_time=output_time))
    n = int(seconds * 10)
    begin = time.perf_counter()
    for k in range(n):
        t = k * NS // 10
        sensor.take_fix(FixSample(t, 1.0471975511965976), t)
        sensor.take_velocity(VelSample(t, 7.5, 12.99), INPUT_VEL, t)
        sensor.tick(t)
    return n / (time.perf_counter() - begin)


def main() -> None:
    results: dict[str, dict[str, list[float]]] = {}
    for label, kwargs in (
        ("noise-free 10 Hz", {}),
        ("sigma_v 0.05 m/s, 1 Hz", {"rate_hz": 1.0, "noise_mps": 0.05}),
    ):
        results[label] = {}
        print(f"{label}: rms / max outside the first second after a kink, max inside it [deg]")
        for case in CASES:
            for lat in (60.0, 80.0):
                rms, peak, kink = figures(run(CASES[case], lat, **kwargs))
                results[label][f"{case} {lat:g}"] = [rms, peak, kink]
                print(f"  {case:13s} {lat:4.0f}°  {rms:.4f}  {peak:.4f}  {kink:.4f}")
    speeds = {}
    for mode in ("present", "state"):
        speeds[mode] = statistics.median(ticks_per_second(mode) for _ in range(5))
        print(f"sensor alone, output_time {mode}: {speeds[mode]:.0f} ticks/s (median of 5)")
    (HERE / "results_present.json").write_text(
        json.dumps({"errors_deg": results, "ticks_per_s": speeds}, indent=2)
    )


if __name__ == "__main__":
    main()
