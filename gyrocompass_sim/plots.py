"""Matplotlib plots of simulation results (Agg backend, PNG files)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from .core import SimulationResult

ARCMIN = 60.0 * 180.0 / np.pi  # rad -> arcmin


def no_wrap(t: np.ndarray, degrees: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Angles in [0, 360) with a NaN inserted at each 0/360 crossing, so a plot draws no wrap line."""
    values = np.mod(np.asarray(degrees, dtype=float), 360.0)
    breaks = np.nonzero(np.abs(np.diff(values)) > 180.0)[0] + 1
    return np.insert(np.asarray(t, dtype=float), breaks, np.nan), np.insert(values, breaks, np.nan)


def _pyplot():  # noqa: ANN202 - matplotlib module
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_simulation(result: SimulationResult, path: str | Path, title: str = "") -> None:
    """x1..x4 [arcmin], α and α* [deg] against time [min]."""
    plot_simulations([result], [""], path, title)


def plot_simulations(
    results: Sequence[SimulationResult], labels: Sequence[str], path: str | Path, title: str = ""
) -> None:
    """Overlay several runs: deviations x1..x4 in arcmin and α, α* in degrees against minutes."""
    plt = _pyplot()
    fig, axes = plt.subplots(3, 2, figsize=(11, 9), sharex=True)
    names = ("x1 = α − α* (ballistic)", "x2 = β", "x3 = γ", "x4 = δ − δ*")
    for result, label in zip(results, labels, strict=True):
        minutes = result.t / 60.0
        for j, ax in enumerate(axes.flat[:4]):
            ax.plot(minutes, result.x[j] * ARCMIN, label=label or None)
        axes.flat[4].plot(minutes, np.degrees(result.alpha), label=f"α {label}")
        axes.flat[4].plot(minutes, np.degrees(result.alpha_star), "--", label=f"α* {label}")
        axes.flat[5].plot(*no_wrap(minutes, np.degrees(result.course)), label=label or None)
    for j, ax in enumerate(axes.flat[:4]):
        ax.set_ylabel(f"{names[j]} [arcmin]")
        ax.grid(True, alpha=0.3)
    axes.flat[4].set_ylabel("α, α* [deg]")
    axes.flat[5].set_ylabel("course ψ [deg]")
    axes.flat[5].set_ylim(0, 360)
    axes.flat[5].set_yticks(range(0, 361, 90))
    for ax in axes.flat[4:]:
        ax.grid(True, alpha=0.3)
        ax.set_xlabel("t [min]")
    if any(labels):
        axes.flat[0].legend(fontsize=8)
    axes.flat[4].legend(fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_settling(
    t: np.ndarray, heading_error: np.ndarray, result: object, path: str | Path, title: str = ""
) -> None:
    """Heading error [deg] against hours, the ISO 0.7° band and the readings of a ``SettlingResult``."""
    plt = _pyplot()
    fig, (ax, zoom) = plt.subplots(2, 1, figsize=(10, 8), sharex=True)
    hours = np.asarray(t) / 3600.0
    error_deg = np.degrees(np.unwrap(heading_error))
    reading_h = result.reading_times / 3600.0
    reading_deg = np.degrees(result.readings)
    for axis in (ax, zoom):
        axis.plot(hours, error_deg, lw=1.0, label="heading error")
        axis.plot(reading_h, reading_deg, "o", ms=4, label="30-min readings")
        if result.settle_point_readings.size:
            axis.plot(
                result.settle_point_times / 3600.0,
                np.degrees(result.settle_point_readings),
                "s",
                ms=3,
                label="settle-point readings",
            )
        axis.grid(True, alpha=0.3)
    if result.settle_time is not None:
        i = int(round(result.settle_time / (result.reading_times[1] - result.reading_times[0])))
        triple = reading_deg[i - 2 : i + 1]
        centre = 0.5 * (triple.max() + triple.min())
        for axis in (ax, zoom):
            axis.axhspan(centre - 0.35, centre + 0.35, color="green", alpha=0.15, label="0.7° band")
            axis.axvline(result.settle_time / 3600.0, color="green", ls="--", label="ISO settling time")
    else:
        for axis in (ax, zoom):
            axis.axhspan(-0.35, 0.35, color="grey", alpha=0.15, label="0.7° band about 0")
    zoom.set_ylim(-3, 3)
    ax.set_ylabel("heading error [deg]")
    zoom.set_ylabel("heading error [deg] (zoom)")
    zoom.set_xlabel("t [h]")
    ax.legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
