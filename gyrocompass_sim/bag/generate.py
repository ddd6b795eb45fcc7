"""Offline bag generation: a ship-motion scenario's ``fix``/``vel`` stream, run through the compass model.

The inputs are exactly what ``ship_motion_node`` publishes for the same parameters (same scenario
builder and track integration), stamped on a fixed epoch so that a bag is reproducible byte for byte;
the outputs come from :func:`~gyrocompass_sim.bag.replay.replay`. This is how the sample bags in
``bags/`` are made (``bags/README.md``).
"""

from __future__ import annotations

import math
import shutil
import tempfile
from collections.abc import Callable, Mapping
from dataclasses import asdict
from pathlib import Path
from typing import Any

from ..core.params import EarthConstants, ParameterError
from ..core.scenarios import ScenarioSpec, ShipTrack
from ..rosmsg.contract import MESSAGE_TYPES, TOPIC_FIX, TOPIC_VEL, fix_message, vel_message
from ..sensor.config import PipelineConfig
from .bagio import BagExistsError, BagWriter
from .replay import ReplayStats, replay

EPOCH_NS = 1_767_225_600 * 1_000_000_000
"""Scenario time 0 of generated bags: 2026-01-01T00:00:00Z [ns]."""


TRACK_START = {"latitude_deg": 60.0, "longitude_deg": 0.0}
"""Where generated tracks start [deg] unless the ship values say otherwise."""


def ship_values(overrides: Mapping[str, Any]) -> dict[str, Any]:
    """Ship values: the :class:`ScenarioSpec` fields and the start position, defaults with
    ``overrides`` (names checked)."""
    values: dict[str, Any] = {**asdict(ScenarioSpec()), **TRACK_START}
    for name, value in overrides.items():
        if name not in values:
            raise ParameterError(f"{name} is not a ship value; known: {', '.join(values)}")
        values[name] = value
    return values


def write_inputs(path: str | Path, ship: Mapping[str, Any], duration_s: float, rate_hz: float) -> int:
    """Write ``fix`` and ``vel`` of the scenario at ``rate_hz`` for ``duration_s`` into a new bag."""
    values = ship_values(ship)
    scenario = ScenarioSpec(**{k: v for k, v in values.items() if k not in TRACK_START}).build()
    track = ShipTrack(
        scenario,
        math.radians(values["latitude_deg"]),
        math.radians(values["longitude_deg"]),
        EarthConstants().radius,
    )
    samples = int(math.floor(duration_s * rate_hz + 1e-9)) + 1
    with BagWriter(path) as writer:
        writer.add_topic(TOPIC_FIX, MESSAGE_TYPES[TOPIC_FIX])
        writer.add_topic(TOPIC_VEL, MESSAGE_TYPES[TOPIC_VEL])
        for k in range(samples):
            t = k / rate_hz
            track.advance(t)
            stamp = EPOCH_NS + round(t * 1e9)
            v = scenario.velocity(t)
            writer.write_message(TOPIC_FIX, stamp, fix_message(stamp, track.latitude, track.longitude))
            writer.write_message(TOPIC_VEL, stamp, vel_message(stamp, v.v_east, v.v_north))
    return samples


def generate(
    output: str | Path,
    ship: Mapping[str, Any],
    compass: Mapping[str, Any],
    duration_s: float,
    input_rate_hz: float = 10.0,
    diagnostics_period_s: float = 0.0,
    progress: Callable[[float], None] | None = None,
) -> ReplayStats:
    """A bag with the scenario's inputs and the compass node's outputs (``compass``: node parameters)."""
    output = Path(output)
    if output.exists():
        raise BagExistsError(f"{output} exists already; not overwriting a bag (choose another path)")
    config = PipelineConfig.from_mapping(dict(compass))
    workdir = Path(tempfile.mkdtemp(prefix="gyrocompass_inputs_"))
    try:
        write_inputs(workdir / "inputs", ship, duration_s, input_rate_hz)
        return replay(
            workdir / "inputs", output, config, diagnostics_period_s=diagnostics_period_s, progress=progress
        )
    finally:
        shutil.rmtree(workdir, ignore_errors=True)
