"""Outputs of a sweep: results.parquet, variance.parquet, summary.json, plots and report.md.

results.parquet carries the SPEC as JSON in its schema metadata (key ``gyrocompass_sim.spec``), so
it is readable with pandas/pyarrow alone.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .run import CHUNK_DIR, Chunk, SweepOutcome, _write_parquet, failed_rows
from .spec import METRICS, SweepSpec

ARCMIN = 60.0 * 180.0 / math.pi  # rad -> arcmin


def write_outputs(
    spec: SweepSpec, output: Path, chunks: Sequence[Chunk], outcome: SweepOutcome
) -> dict[str, Any]:
    """Gather the chunk files into results.parquet and variance.parquet, then summary, plots, report."""
    import pandas as pd

    frames, variances = [], []
    for chunk in chunks:
        rows = output / CHUNK_DIR / f"rows-{chunk.name}.parquet"
        if rows.is_file():
            frames.append(pd.read_parquet(rows))
            var = output / CHUNK_DIR / f"variance-{chunk.name}.parquet"
            if var.is_file():
                variances.append(pd.read_parquet(var))
        else:
            reason = outcome.failed_tasks.get(chunk.index, "not computed")
            frames.append(pd.DataFrame(failed_rows(spec, chunk, reason)))
    results = pd.concat(frames, ignore_index=True).sort_values(["point", "run"], kind="stable")
    results = results.reset_index(drop=True)
    _write_parquet(results, output / "results.parquet", {"gyrocompass_sim.spec": json.dumps(spec.source)})
    variance = pd.concat(variances, ignore_index=True) if variances else pd.DataFrame()
    if len(variance):
        _write_parquet(variance, output / "variance.parquet")
    theory = _variance_theory(spec, results, variance)
    plots = _plots(spec, results, variance, theory, output / "plots")
    summary = _summary(spec, results, outcome, theory, plots)
    (output / "summary.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    (output / "report.md").write_text(_report(spec, results, summary), encoding="utf-8")
    return summary


def _variance_theory(spec: SweepSpec, results: Any, variance: Any) -> list[dict[str, Any]]:
    """For noisy points at rest (speed 0) on a steady course: the final Monte Carlo variance of
    x1..x4 against (6.9) on a fixed foundation, with its standard error var·sqrt(2/(n − 1))."""
    from ..core.linear import fixed_foundation
    from .spec import compass_for

    out: list[dict[str, Any]] = []
    if not len(variance) or spec.manoeuvre != "steady":
        return out
    points = spec.points()
    for point_id, group in variance.groupby("point"):
        point = points[int(point_id)]
        if spec.value(point, "speed_mps") != 0.0:
            continue
        params = compass_for(spec, point)
        psd = spec.value(point, "torque_psd")
        last = group.sort_values("t_s").iloc[-1]
        runs = int(last["runs"])
        theory = fixed_foundation(math.radians(point["latitude_deg"]), params).variance(
            np.array([last["t_s"]]), psd, params
        )[:, 0]
        entry: dict[str, Any] = {"point": int(point_id), "t_s": float(last["t_s"]), "runs": runs}
        for c in range(4):
            mc = float(last[f"var_x{c + 1}_rad2"])
            entry[f"var_x{c + 1}_rad2"] = mc
            entry[f"theory_var_x{c + 1}_rad2"] = float(theory[c])
            entry[f"z_x{c + 1}"] = (mc - theory[c]) / (theory[c] * math.sqrt(2.0 / (runs - 1)))
        out.append(entry)
    return out


def _summary(
    spec: SweepSpec, results: Any, outcome: SweepOutcome, theory: list[dict[str, Any]], plots: list[str]
) -> dict[str, Any]:
    ok = results[~results["failed"]]
    metrics = {}
    for m in spec.metrics:
        column = METRICS[m]
        values = ok[column].to_numpy(dtype=float)
        values = values[np.isfinite(values)]
        metrics[column] = (
            {"min": float(values.min()), "median": float(np.median(values)), "max": float(values.max())}
            if values.size
            else {}
        )
    worst = None
    if "max_abs_x1_rad" in ok and len(ok):
        row = ok.loc[ok["max_abs_x1_rad"].idxmax()]
        worst = {name: float(row[name]) for name in spec.axes} | {
            "run": int(row["run"]),
            "max_abs_x1_rad": float(row["max_abs_x1_rad"]),
            "max_abs_x1_arcmin": float(row["max_abs_x1_rad"]) * ARCMIN,
        }
    failures = results[results["failed"]]
    return {
        "spec_digest": spec.digest,
        "spec": spec.source,
        "points": spec.n_points,
        "runs_per_point": spec.runs,
        "rows": int(len(results)),
        "trajectory_steps": int(len(results) * round(spec.duration_s / spec.step_s)),
        "failed_rows": int(len(failures)),
        "failures": [
            {"point": int(r.point), "run": int(r.run), "reason": str(r.failure)}
            for r in failures.head(50).itertuples()
        ],
        "chunks": outcome.chunks,
        "computed_chunks": outcome.computed,
        "failed_tasks": {str(k): v for k, v in outcome.failed_tasks.items()},
        "scheduler": outcome.scheduler,
        "workers": outcome.workers,
        "wall_s": outcome.wall_s,
        "metrics": metrics,
        "worst_max_abs_x1": worst,
        "variance_vs_6_9": theory,
        "plots": plots,
    }


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _plots(
    spec: SweepSpec, results: Any, variance: Any, theory: list[dict[str, Any]], folder: Path
) -> list[str]:
    """max |x1| over latitude × speed (heat map, max over the other axes and runs) or over latitude;
    the variance growth of the noisy points against (6.9)."""
    made: list[str] = []
    ok = results[~results["failed"]]
    if "max_abs_x1_rad" in ok and len(ok):
        folder.mkdir(exist_ok=True)
        plt = _pyplot()
        fig, ax = plt.subplots(figsize=(7, 4.5))
        if (
            "speed_mps" in spec.axes
            and len(spec.axes["speed_mps"]) > 1
            and len(spec.axes["latitude_deg"]) > 1
        ):
            table = ok.pivot_table(
                index="speed_mps", columns="latitude_deg", values="max_abs_x1_rad", aggfunc="max"
            )
            image = ax.pcolormesh(
                _edges(table.columns.to_numpy(float)),
                _edges(table.index.to_numpy(float)),
                table.to_numpy() * ARCMIN,
                shading="flat",
            )
            fig.colorbar(image, ax=ax, label="max |x1| [arcmin]")
            ax.set_xlabel("latitude [deg]")
            ax.set_ylabel("speed [m/s]")
        else:
            series = ok.groupby("latitude_deg")["max_abs_x1_rad"].max()
            ax.plot(series.index, series.to_numpy() * ARCMIN, "o-")
            ax.set_xlabel("latitude [deg]")
            ax.set_ylabel("max |x1| [arcmin]")
            ax.grid(True, alpha=0.3)
        ax.set_title(f"ballistic deviation, {spec.manoeuvre}, {spec.duration_s:g} s (max over other axes)")
        fig.tight_layout()
        fig.savefig(folder / "max_abs_x1.png", dpi=110)
        plt.close(fig)
        made.append("plots/max_abs_x1.png")
    if len(variance):
        from ..core.linear import fixed_foundation
        from .spec import compass_for

        folder.mkdir(exist_ok=True)
        plt = _pyplot()
        fig, axes = plt.subplots(2, 2, figsize=(10, 7), sharex=True)
        points = spec.points()
        for point_id, group in list(variance.groupby("point"))[:4]:
            point = points[int(point_id)]
            group = group.sort_values("t_s")
            t = group["t_s"].to_numpy(float)
            label = f"φ={point['latitude_deg']:g}°, S={spec.value(point, 'torque_psd'):g}"
            at_rest = spec.manoeuvre == "steady" and spec.value(point, "speed_mps") == 0.0
            params = compass_for(spec, point)
            ff_theory = fixed_foundation(math.radians(point["latitude_deg"]), params).variance(
                t, spec.value(point, "torque_psd"), params
            )
            for c, ax in enumerate(axes.flat):
                ax.plot(
                    t / 60, group[f"var_x{c + 1}_rad2"].to_numpy() * ARCMIN**2, label=f"Monte Carlo {label}"
                )
                ax.plot(
                    t / 60,
                    ff_theory[c] * ARCMIN**2,
                    "--",
                    label=f"(6.9) {label}" + ("" if at_rest else " (fixed foundation)"),
                )
        for c, ax in enumerate(axes.flat):
            ax.set_ylabel(f"var x{c + 1} [arcmin²]")
            ax.grid(True, alpha=0.3)
        for ax in axes[1]:
            ax.set_xlabel("t [min]")
        axes.flat[0].legend(fontsize=7)
        fig.suptitle("variance growth under random M_z against (6.9)")
        fig.tight_layout()
        fig.savefig(folder / "variance_growth.png", dpi=110)
        plt.close(fig)
        made.append("plots/variance_growth.png")
    return made


def _edges(centres: np.ndarray) -> np.ndarray:
    """Cell edges around sorted centres (for pcolormesh)."""
    if len(centres) == 1:
        return np.array([centres[0] - 0.5, centres[0] + 0.5])
    mid = 0.5 * (centres[1:] + centres[:-1])
    return np.concatenate([[2 * centres[0] - mid[0]], mid, [2 * centres[-1] - mid[-1]]])


def _report(spec: SweepSpec, results: Any, summary: dict[str, Any]) -> str:
    """report.md: the SPEC, what ran, metric ranges, worst points, failures, (6.9), plots."""
    lines = [
        "# Sweep report",
        "",
        f"SPEC digest `{spec.digest}`: {spec.n_points} points × {spec.runs} runs = "
        f"{summary['rows']} trajectories, "
        f"{spec.manoeuvre} from a {spec.start} start, {spec.duration_s:g} s at a {spec.step_s:g} s RK4 step, "
        f"compass `{Path(spec.compass).name}`.",
        "",
        f"Ran on {summary['scheduler']} with {summary['workers']} worker(s) in {summary['wall_s']:.1f} s: "
        f"{len(summary['computed_chunks'])} of {summary['chunks']} chunks computed in this run; "
        f"{summary['failed_rows']} failed rows.",
        "",
        "## Axes",
        "",
        "| axis | values |",
        "|---|---|",
    ]
    for name, values in spec.axes.items():
        shown = ", ".join(f"{v:g}" for v in values[:12]) + (" …" if len(values) > 12 else "")
        lines.append(f"| `{name}` | {shown} ({len(values)}) |")
    lines += [
        "",
        "## Metrics (over the rows that did not fail)",
        "",
        "| metric | min | median | max |",
        "|---|---|---|---|",
    ]
    for column, stats in summary["metrics"].items():
        if stats:
            lines.append(f"| `{column}` | {stats['min']:.4g} | {stats['median']:.4g} | {stats['max']:.4g} |")
        else:
            lines.append(f"| `{column}` | – | – | – |")
    ok = results[~results["failed"]]
    if "max_abs_x1_rad" in ok and len(ok):
        lines += [
            "",
            "## Worst points by max |x1|",
            "",
            "| " + " | ".join([*spec.axes, "run", "max |x1| [arcmin]"]) + " |",
        ]
        lines.append("|" + "---|" * (len(spec.axes) + 2))
        for _, row in ok.nlargest(5, "max_abs_x1_rad").iterrows():
            cells = [f"{row[name]:g}" for name in spec.axes] + [
                str(int(row["run"])),
                f"{row['max_abs_x1_rad'] * ARCMIN:.3f}",
            ]
            lines.append("| " + " | ".join(cells) + " |")
    if summary["variance_vs_6_9"]:
        lines += [
            "",
            "## Monte Carlo variance against (6.9) at the final time",
            "",
            "| point | runs | var x1 / (6.9) | var x4 / (6.9) | z x1 | z x4 |",
            "|---|---|---|---|---|---|",
        ]
        for e in summary["variance_vs_6_9"]:
            lines.append(
                f"| {e['point']} | {e['runs']} | {e['var_x1_rad2'] / e['theory_var_x1_rad2']:.3f} | "
                f"{e['var_x4_rad2'] / e['theory_var_x4_rad2']:.3f} | {e['z_x1']:+.2f} | {e['z_x4']:+.2f} |"
            )
        lines.append("")
        lines.append(
            "z is (Monte Carlo − theory) in standard errors of the sample variance, var·sqrt(2/(n − 1))."
        )
    if summary["failed_rows"]:
        lines += ["", "## Failures", ""]
        lines += [f"- point {f['point']}, run {f['run']}: {f['reason']}" for f in summary["failures"][:20]]
    if summary["plots"]:
        lines += ["", "## Plots", ""]
        lines += [f"![{Path(p).stem}]({p})" for p in summary["plots"]]
    lines += [
        "",
        "Files: `results.parquet` (one row per point and run; the SPEC as JSON in the schema metadata), "
        "`variance.parquet`, `summary.json`, `chunks/`.",
        "",
    ]
    return "\n".join(lines)
