"""The main job (``make demo``): the paper's circulation (PHYSICS.md §9) at 60°, 70° and 80°.

Runs the nonlinear model (1.25) and the linear theory (4.3) through a regular circulation
ψ = 90° − w t, w = 0.01745 s⁻¹, 15 m/s, from the paper's zero start, for 30 minutes; writes CSVs and
plots to the output folder and prints a table of the peak deviations.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from .cli_core import SIMULATE_COLUMNS, write_csv
from .core import Circulation, SimulationResult, roitenberg1964, simulate
from .plots import ARCMIN, plot_simulations

LATITUDES_DEG = (60.0, 70.0, 80.0)
SCENARIO = Circulation(speed=15.0, initial_course=math.radians(90.0), turn_rate=0.01745)
DURATION_S = 1800.0


def result_rows(result: SimulationResult) -> np.ndarray:
    """The CSV rows of ``gyrocompass-sim simulate`` for a result."""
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
            output_dir / f"circulation_{latitude_deg:.0f}.csv", SIMULATE_COLUMNS, result_rows(nonlinear)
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


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``python -m gyrocompass_sim.demo``."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--output-dir", default="out/demo", help="folder for CSVs, plots and the report")
    args = parser.parse_args(argv)
    output_dir = Path(args.output_dir)
    output_dir.mkdir(parents=True, exist_ok=True)
    summary = run_circulations(output_dir)
    print("Paper's circulation (15 m/s, psi0 = 90 deg, w = 0.01745 1/s, zero start, 30 min):")
    print_summary(summary)
    print(f"CSVs and plots: {output_dir.resolve()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
