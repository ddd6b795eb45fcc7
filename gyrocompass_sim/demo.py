"""The main job (``make demo``): the paper's circulation (PHYSICS.md §9), live and offline.

1. **Live graph in sim time**: ``ship_motion_node`` drives ``/clock`` at 100× real time through the
   paper's circulation at 60° (ψ = 90° − w t, w = 0.01745 s⁻¹, 15 m/s, 30 minutes);
   ``gyrocompass_node`` (``use_sim_time``, the paper's zero start) integrates it, and
   ``gyrocompass-sim record`` records inputs and outputs into an MCAP bag; ``compare`` then checks the
   recording against theory and writes a report with plots.
2. **Offline**: the nonlinear model (1.25) and the linear theory (4.3) through the same circulation at
   60°, 70° and 80°; CSVs and plots.

Prints a short table of figures and where the report and plots are. DDS stays on this machine
(localhost discovery, domain 42 unless ``ROS_DOMAIN_ID`` is set).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from .cli_core import SIMULATE_COLUMNS, simulation_rows, write_csv
from .core import Circulation, roitenberg1964, simulate
from .plots import ARCMIN, plot_simulations

LATITUDES_DEG = (60.0, 70.0, 80.0)
SCENARIO = Circulation(speed=15.0, initial_course=math.radians(90.0), turn_rate=0.01745)
DURATION_S = 1800.0


def run_circulations(output_dir: Path) -> list[dict[str, float]]:
    """Simulate the circulation at each latitude; write CSV + plots; return a summary row per latitude."""
    summary = []
    nonlinear_runs, linear_runs = [], []
    for latitude_deg in LATITUDES_DEG:
        lat = math.radians(latitude_deg)
        params = roitenberg1964(lat)
        nonlinear = simulate(params, SCENARIO, lat, DURATION_S, 5.0)
        linear = simulate(params, SCENARIO, lat, DURATION_S, 5.0, model="linear")
        nonlinear_runs.append(nonlinear)
        linear_runs.append(linear)
        write_csv(
            output_dir / f"circulation_{latitude_deg:.0f}.csv", SIMULATE_COLUMNS, simulation_rows(nonlinear)
        )
        summary.append(
            {
                "latitude_deg": latitude_deg,
                "epsilon_deg": math.degrees(params.epsilon),
                "max_alpha_star_deg": float(np.degrees(np.max(np.abs(nonlinear.alpha_star)))),
                "max_ballistic_arcmin": float(np.max(np.abs(nonlinear.x[0])) * ARCMIN),
                "max_ballistic_linear_arcmin": float(np.max(np.abs(linear.x[0])) * ARCMIN),
                "max_x4_deg": float(np.degrees(np.max(np.abs(nonlinear.x[3])))),
            }
        )
    labels = [f"φ = {lat:.0f}°" for lat in LATITUDES_DEG]
    plot_simulations(
        nonlinear_runs,
        labels,
        output_dir / "circulation_nonlinear.png",
        "Circulation, nonlinear model (1.25)",
    )
    for lat, nonlinear, linear in zip(LATITUDES_DEG, nonlinear_runs, linear_runs, strict=True):
        plot_simulations(
            [nonlinear, linear],
            ["nonlinear (1.25)", "linear (4.3)"],
            output_dir / f"circulation_{lat:.0f}_linear_vs_nonlinear.png",
            f"Circulation at φ = {lat:.0f}°: nonlinear against linear theory",
        )
    return summary


def print_summary(summary: Sequence[dict[str, float]], stream=sys.stdout) -> None:  # noqa: ANN001
    """A short fixed-width table of the figures."""
    stream.write("latitude  epsilon   max|alpha*|  max|x1| (1.25)  max|x1| (4.3)  max|x4|\n")
    for row in summary:
        stream.write(
            f"{row['latitude_deg']:6.0f}°  {row['epsilon_deg']:6.2f}°  {row['max_alpha_star_deg']:9.2f}°"
            f"  {row['max_ballistic_arcmin']:11.1f}'  {row['max_ballistic_linear_arcmin']:12.1f}'"
            f"  {row['max_x4_deg']:6.2f}°\n"
        )


RECORDED_TOPICS = (
    "fix:sensor_msgs/msg/NavSatFix",
    "vel:geometry_msgs/msg/TwistStamped",
    "heading:sensor_msgs/msg/Imu",
    "heading/deviation:geometry_msgs/msg/Vector3Stamped",
    "diagnostics:diagnostic_msgs/msg/DiagnosticArray",
)


def _stop(process: subprocess.Popen, timeout: float = 20.0) -> None:
    """SIGINT, then SIGKILL if it does not exit in time."""
    if process.poll() is None:
        process.send_signal(signal.SIGINT)
        try:
            process.wait(timeout)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


def run_live(output_dir: Path, speedup: float = 100.0, timeout_s: float = 240.0) -> Path:
    """Run ship_motion_node + gyrocompass_node in sim time, record the bag; returns its path."""
    bin_dir = Path(sys.executable).parent
    env = dict(os.environ)
    env.update(ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    env.setdefault("ROS_DOMAIN_ID", "42")
    stamp = time.strftime("%Y%m%d-%H%M%S")
    bag = output_dir / f"live_circulation_60_{stamp}"
    logs = open(output_dir / f"live_{stamp}.log", "w", encoding="utf-8")  # noqa: SIM115 - closed below
    common = dict(env=env, stdout=logs, stderr=subprocess.STDOUT)
    recorder = subprocess.Popen(
        [
            str(bin_dir / "gyrocompass-sim"),
            "record",
            str(bag),
            "--use-sim-time",
            "--topics",
            *RECORDED_TOPICS,
        ],
        **common,
    )
    node = subprocess.Popen(
        [
            str(bin_dir / "gyrocompass_node"), "--ros-args",
            "-p", "use_sim_time:=true", "-p", "start:=zero", "-p", "design_latitude_deg:=60.0",
            "-p", "publish_true_heading:=false", "-p", "rate_hz:=10.0",
        ],
        **common,
    )  # fmt: skip
    ship = subprocess.Popen(
        [
            str(bin_dir / "ship_motion_node"), "--ros-args",
            "-p", "scenario:=circulation", "-p", "latitude_deg:=60.0", "-p", "speed_mps:=15.0",
            "-p", "course_deg:=90.0", "-p", "turn_rate_rad_s:=0.01745", "-p", f"duration_s:={DURATION_S}",
            "-p", f"clock_speedup:={speedup}", "-p", "wait_for_subscribers:=2", "-p", "rate_hz:=10.0",
        ],
        **common,
    )  # fmt: skip
    try:
        ship.wait(timeout_s)
        time.sleep(1.0)  # the last outputs are in flight (they lag the clock by the estimator delay)
    except subprocess.TimeoutExpired:
        print(f"ship_motion_node did not finish in {timeout_s:.0f} s; see {logs.name}", file=sys.stderr)
    finally:
        for process in (ship, recorder, node):
            _stop(process)
        logs.close()
    return bag


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``python -m gyrocompass_sim.demo``."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--output-dir", default="out/demo", help="folder for CSVs, plots and the report")
    parser.add_argument("--offline-only", action="store_true", help="skip the live ROS graph")
    parser.add_argument("--speedup", type=float, default=100.0, help="sim-time speed-up of the live run")
    args = parser.parse_args(argv)
    output_dir = Path(args.output_dir)
    output_dir.mkdir(parents=True, exist_ok=True)
    status = 0
    if not args.offline_only:
        status = live_part(output_dir, args.speedup)
    summary = run_circulations(output_dir)
    print("Paper's circulation (15 m/s, psi0 = 90 deg, w = 0.01745 1/s, zero start, 30 min):")
    print_summary(summary)
    print(f"CSVs and plots: {output_dir.resolve()}")
    return status


def live_part(output_dir: Path, speedup: float) -> int:
    """The live run, its comparison with theory, and a short printout; returns the compare status."""
    from .bag.compare import ARCMIN as ARCMIN_PER_RAD
    from .bag.compare import compare, write_report

    started = time.monotonic()
    print(
        f"Live graph: ship_motion_node at {speedup:g}x sim time -> gyrocompass_node -> record ...", flush=True
    )
    bag = run_live(output_dir, speedup)
    wall = time.monotonic() - started
    report = compare([bag])
    report_path = write_report(report, output_dir / f"{bag.name}_report")
    summary = json.loads((report_path.parent / "summary.json").read_text(encoding="utf-8"))
    print(f"recorded {bag} in {wall:.1f} s wall ({DURATION_S / wall:.0f}x real time overall)")
    print(f"compare ({summary['kind']}): {'PASSED' if report.passed else 'FAILED'}")
    for check in report.checks:
        result = "info" if check.passed is None else ("pass" if check.passed else "FAIL")
        value = f"{check.value * ARCMIN_PER_RAD:.3f}'" if check.unit == "rad" else f"{check.value:.3g}"
        tolerance = "" if check.tolerance is None else f" (tolerance {check.tolerance * ARCMIN_PER_RAD:.3f}')"
        print(f"  {result:4s}  {check.name}: {value}{tolerance}")
    print(f"report: {report_path}")
    return 0 if report.passed else 1


if __name__ == "__main__":
    sys.exit(main())
