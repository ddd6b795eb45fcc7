"""The sweep SPEC (YAML): validation with errors that name the key, and the grid of points.

Top-level keys (see README "Campaigns"):

- ``compass``: preset or YAML file, as ``--compass``; ``compass_overrides``: a mapping of
  ``angular_momentum`` [N·m·s], ``spring_constant`` [N·m], ``pendulous_moment`` [N·m],
  ``epsilon_deg``, ``design_latitude_deg`` (default: each point's latitude, as on the command line).
- ``manoeuvre``: ``circulation`` | ``steady`` | ``speed-change`` | ``course-change`` | ``legs``; with
  ``legs``, the key ``legs`` lists the legs (``course_deg``, ``speed_mps``, optional ``hold_s``,
  ``turn_rate_rad_s``, ``acceleration_mps2``: :class:`..core.motion.Leg`) from ``speed_mps`` on
  ``initial_course_deg``; ``start``: ``zero`` | ``steady``; ``duration_s``, ``step_s`` (RK4 step; the
  duration is a whole number of steps).
- ``damping``: ``oil`` (DAMPING.md's defaults), ``none``, or a mapping of ``k_ns``, ``k_ew``,
  ``tau_s``, ``k_t``, ``driver`` (:class:`..core.params.Damping`); default: the compass file's. The
  damping axes ``damping_k_ns``, ``damping_k_ew``, ``damping_tau_s``, ``damping_k_t`` override it per
  point. ``valve``: ``open`` | ``closed`` | ``auto`` (:class:`..core.damping.Valve`).
- ``axes``: a mapping of axis name to a scalar, a list, or a range ``{start, stop, step}`` /
  ``{start, stop, num}`` (stop included); the grid is the product of the axes. Axis names are the
  manoeuvre inputs (:data:`MANOEUVRE_AXES`), ``torque_psd`` and the compass parameters
  (:data:`COMPASS_AXES`). ``latitude_deg`` is required.
- ``runs``: random-torque runs per point; ``seed``: base seed (the run seeds are derived from it,
  the point's values and the run index); ``torque_psd``: M_z intensity S_M [N²·m²·s] if not an axis.
- ``metrics``: any of :data:`METRICS`; ``threshold_arcmin`` for ``time_above_threshold``.
- ``fixed_latitude`` (bool), ``chunk_trajectories`` (trajectories per task), ``engine``.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..core.params import CompassParameters, ParameterError, design_epsilon, resolve


class SpecError(ParameterError):
    """A bad sweep SPEC; the message names the key or the point."""


MANOEUVRES = ("circulation", "steady", "speed-change", "course-change", "legs")
LEG_KEYS = {"course_deg", "speed_mps", "hold_s", "turn_rate_rad_s", "acceleration_mps2"}
DAMPING_KEYS = {"k_ns", "k_ew", "tau_s", "k_t", "driver"}
DAMPING_AXES = ("damping_k_ns", "damping_k_ew", "damping_tau_s", "damping_k_t")
"""Damping parameters as axes (override the SPEC's ``damping`` per point)."""
MANOEUVRE_AXES = {
    "latitude_deg": 60.0,
    "speed_mps": 15.0,
    "turn_rate_rad_s": 0.01745,
    "initial_course_deg": 90.0,
    "final_speed_mps": 0.0,
    "acceleration_mps2": 0.05,
    "final_course_deg": 0.0,
    "change_time_s": 0.0,
}
"""Manoeuvre axes and their defaults (the defaults of ``gyrocompass-sim simulate``)."""
COMPASS_AXES = (
    "angular_momentum",
    "spring_constant",
    "pendulous_moment",
    "epsilon_deg",
    "design_latitude_deg",
    *DAMPING_AXES,
)
METRICS = {
    "max_abs_x1": "max_abs_x1_rad",
    "rms_x1": "rms_x1_rad",
    "max_abs_alpha_star": "max_abs_alpha_star_rad",
    "time_above_threshold": "time_above_threshold_s",
    "final_var_x1": "final_var_x1_rad2",
    "final_var_x2": "final_var_x2_rad2",
    "final_var_x3": "final_var_x3_rad2",
    "final_var_x4": "final_var_x4_rad2",
    "final_x1": "final_x1_rad",
    "final_x2": "final_x2_rad",
    "final_x3": "final_x3_rad",
    "final_x4": "final_x4_rad",
    "settle_time": "settle_time_s",
}
"""Metric names in the SPEC and their Parquet columns (SI units in the suffix)."""
TOP_KEYS = (
    "compass",
    "compass_overrides",
    "manoeuvre",
    "start",
    "duration_s",
    "step_s",
    "axes",
    "runs",
    "seed",
    "torque_psd",
    "metrics",
    "threshold_arcmin",
    "fixed_latitude",
    "chunk_trajectories",
    "engine",
    "legs",
    "damping",
    "valve",
)
REQUIRED = ("compass", "manoeuvre", "duration_s", "step_s", "axes")
DEFAULT_CHUNK_TRAJECTORIES = 4096


@dataclass(frozen=True)
class SweepSpec:
    """A validated SPEC. ``axes`` maps each axis name to its tuple of values (spec order);
    ``source`` is the normalised mapping (JSON-serialisable) and ``digest`` its hash."""

    compass: str
    compass_overrides: dict[str, float]
    manoeuvre: str
    start: str
    duration_s: float
    step_s: float
    axes: dict[str, tuple[float, ...]]
    runs: int
    seed: int
    metrics: tuple[str, ...]
    threshold_arcmin: float
    fixed_latitude: bool
    chunk_trajectories: int
    engine: str
    source: dict[str, Any]
    digest: str
    legs: tuple[dict[str, float], ...] = ()
    damping: Any = None
    valve: str = "open"

    @property
    def n_points(self) -> int:
        """Number of grid points (product of the axis lengths)."""
        return math.prod(len(v) for v in self.axes.values())

    def points(self) -> list[dict[str, float]]:
        """Every grid point as a mapping axis -> value, in a fixed order (last axis fastest)."""
        names = list(self.axes)
        return [dict(zip(names, values, strict=True)) for values in itertools.product(*self.axes.values())]

    def value(self, point: dict[str, float], name: str) -> float:
        """An input of a point: its axis value, else the SPEC's scalar, else the default."""
        if name in point:
            return point[name]
        if name == "torque_psd":
            return float(self.source.get("torque_psd", 0.0))
        return MANOEUVRE_AXES[name]


def _number(key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise SpecError(f"{key} = {value!r} is not a number")
    number = float(value)
    if not math.isfinite(number):
        raise SpecError(f"{key} = {value!r} is not finite")
    return number


def _axis_values(key: str, value: Any) -> tuple[float, ...]:
    """A scalar, a list or a range mapping -> tuple of floats."""
    if isinstance(value, dict):
        unknown = set(value) - {"start", "stop", "step", "num"}
        if unknown:
            raise SpecError(
                f"{key}: unknown range key {sorted(unknown)[0]!r} (allowed: start, stop, step, num)"
            )
        if "start" not in value or "stop" not in value or ("step" in value) == ("num" in value):
            raise SpecError(f"{key}: a range needs start, stop and one of step, num")
        start, stop = _number(f"{key}.start", value["start"]), _number(f"{key}.stop", value["stop"])
        if "num" in value:
            num = value["num"]
            if isinstance(num, bool) or not isinstance(num, int) or num < 1:
                raise SpecError(f"{key}.num = {num!r} is not a positive integer")
            if num == 1:
                return (start,)
            return tuple(start + (stop - start) * k / (num - 1) for k in range(num))
        step = _number(f"{key}.step", value["step"])
        if step == 0 or (stop - start) / step < 0:
            raise SpecError(f"{key}.step = {step!r} does not go from {start:g} to {stop:g}")
        count = math.floor((stop - start) / step + 1e-9) + 1
        if count > 1_000_000:
            raise SpecError(f"{key}: the range has {count} values (at most 1000000)")
        return tuple(start + k * step for k in range(count))
    if isinstance(value, (list, tuple)):
        if not value:
            raise SpecError(f"{key} is empty")
        values = tuple(_number(f"{key}[{k}]", v) for k, v in enumerate(value))
        if len(set(values)) != len(values):
            raise SpecError(f"{key} repeats a value")
        return values
    return (_number(key, value),)


def _legs(value: Any, manoeuvre: str) -> tuple[dict[str, float], ...]:
    """The ``legs`` list: mappings of :data:`LEG_KEYS` (numbers), required with ``manoeuvre: legs``."""
    if value is None:
        if manoeuvre == "legs":
            raise SpecError("manoeuvre = 'legs' needs the key 'legs' (a list of legs)")
        return ()
    if manoeuvre != "legs":
        raise SpecError(f"legs is given but manoeuvre = {manoeuvre!r}")
    if not isinstance(value, list) or not value:
        raise SpecError("legs is not a non-empty list")
    out = []
    for k, leg in enumerate(value):
        if not isinstance(leg, dict):
            raise SpecError(f"legs[{k}] is not a mapping")
        for key in leg:
            if key not in LEG_KEYS:
                raise SpecError(f"legs[{k}]: unknown key {key!r} (allowed: {', '.join(sorted(LEG_KEYS))})")
        for key in ("course_deg", "speed_mps"):
            if key not in leg:
                raise SpecError(f"legs[{k}]: missing key {key!r}")
        out.append({key: _number(f"legs[{k}].{key}", v) for key, v in leg.items()})
    return tuple(out)


def _damping(value: Any) -> Any:
    """``oil``, ``none``/None or a mapping of :data:`DAMPING_KEYS` (checked by building a Damping)."""

    if value is None or value == "none":
        return None
    if value == "oil":
        return "oil"
    if not isinstance(value, dict):
        raise SpecError(f"damping = {value!r} is not oil, none or a mapping")
    for key in value:
        if key not in DAMPING_KEYS:
            raise SpecError(f"damping: unknown key {key!r} (allowed: {', '.join(sorted(DAMPING_KEYS))})")
    out = {k: (v if k == "driver" else _number(f"damping.{k}", v)) for k, v in value.items()}
    try:
        _damping_of(out, {})
    except ParameterError as error:
        raise SpecError(str(error)) from None
    return out


def _damping_of(damping: Any, point: dict[str, float]) -> Any:
    """A :class:`..core.params.Damping` from the SPEC's damping and the point's damping axes."""
    from ..core.params import Damping

    values: dict[str, Any] = {}
    if isinstance(damping, dict):
        values = {("tau" if k == "tau_s" else k): v for k, v in damping.items()}
    for axis in DAMPING_AXES:
        if axis in point:
            name = axis.removeprefix("damping_")
            values["tau" if name == "tau_s" else name] = point[axis]
    return Damping(**values)


def load_spec(path: str | Path) -> SweepSpec:
    """Read and validate a SPEC file (YAML)."""
    import yaml

    try:
        with open(path, encoding="utf-8") as stream:
            document = yaml.safe_load(stream)
    except FileNotFoundError:
        raise SpecError(f"SPEC file {path} does not exist") from None
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise SpecError(f"SPEC file {path} is not valid YAML{where}") from None
    if not isinstance(document, dict):
        raise SpecError(f"SPEC file {path} does not hold a mapping")
    return validate(document, base_dir=Path(path).resolve().parent)


def validate(document: dict[str, Any], base_dir: Path | None = None, *, check: bool = True) -> SweepSpec:
    """Validate a SPEC mapping; raises :class:`SpecError` naming the first bad entry. ``check``: also
    check every point (:func:`check_points`)."""
    for key in document:
        if key not in TOP_KEYS:
            raise SpecError(f"unknown key {key!r} (allowed: {', '.join(TOP_KEYS)})")
    for key in REQUIRED:
        if key not in document:
            raise SpecError(f"missing key {key!r}")
    compass = document["compass"]
    if not isinstance(compass, str) or not compass:
        raise SpecError(f"compass = {compass!r} is not a preset name or a file")
    if base_dir is not None and not compass.startswith("/") and (base_dir / compass).is_file():
        compass = str(base_dir / compass)
    manoeuvre = document["manoeuvre"]
    if manoeuvre not in MANOEUVRES:
        raise SpecError(f"manoeuvre = {manoeuvre!r} is not one of {', '.join(MANOEUVRES)}")
    start = document.get("start", "zero")
    if start not in ("zero", "steady"):
        raise SpecError(f"start = {start!r} is not one of zero, steady")
    duration = _number("duration_s", document["duration_s"])
    step = _number("step_s", document["step_s"])
    if not 0 < step <= 60:
        raise SpecError(f"step_s = {step!r} is outside the allowed range (0, 60] s")
    if duration <= 0 or abs(round(duration / step) * step - duration) > 1e-9 * duration:
        raise SpecError(f"duration_s = {duration!r} is not a positive whole number of steps of {step!r} s")
    overrides_in = document.get("compass_overrides") or {}
    if not isinstance(overrides_in, dict):
        raise SpecError("compass_overrides is not a mapping")
    overrides = {}
    for key, value in overrides_in.items():
        if key not in COMPASS_AXES:
            raise SpecError(f"compass_overrides: unknown key {key!r} (allowed: {', '.join(COMPASS_AXES)})")
        overrides[key] = _number(f"compass_overrides.{key}", value)
    axes_in = document["axes"]
    if not isinstance(axes_in, dict) or not axes_in:
        raise SpecError("axes is not a non-empty mapping")
    allowed_axes = (*MANOEUVRE_AXES, "torque_psd", *COMPASS_AXES)
    axes: dict[str, tuple[float, ...]] = {}
    for key, value in axes_in.items():
        if key not in allowed_axes:
            raise SpecError(f"axes: unknown axis {key!r} (allowed: {', '.join(allowed_axes)})")
        axes[key] = _axis_values(f"axes.{key}", value)
    if "latitude_deg" not in axes:
        raise SpecError("axes: missing axis 'latitude_deg'")
    if "torque_psd" in axes and "torque_psd" in document:
        raise SpecError("torque_psd is given both as an axis and as a scalar")
    torque = _number("torque_psd", document.get("torque_psd", 0.0))
    for key, values in axes.items():
        for v in values if key == "torque_psd" else ():
            if v < 0:
                raise SpecError(f"axes.torque_psd = {v:g} is negative")
    if torque < 0:
        raise SpecError(f"torque_psd = {torque:g} is negative")
    runs = document.get("runs", 1)
    if isinstance(runs, bool) or not isinstance(runs, int) or runs < 1:
        raise SpecError(f"runs = {runs!r} is not a positive integer")
    seed = document.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise SpecError(f"seed = {seed!r} is not a non-negative integer")
    metrics = document.get("metrics", ["max_abs_x1", "rms_x1", "max_abs_alpha_star", "final_var_x1"])
    if not isinstance(metrics, list) or not metrics:
        raise SpecError("metrics is not a non-empty list")
    for m in metrics:
        if m not in METRICS:
            raise SpecError(f"metrics: unknown metric {m!r} (allowed: {', '.join(METRICS)})")
    threshold = _number("threshold_arcmin", document.get("threshold_arcmin", 1.0))
    if threshold < 0:
        raise SpecError(f"threshold_arcmin = {threshold:g} is negative")
    fixed_latitude = document.get("fixed_latitude", False)
    if not isinstance(fixed_latitude, bool):
        raise SpecError(f"fixed_latitude = {fixed_latitude!r} is not true or false")
    chunk = document.get("chunk_trajectories", DEFAULT_CHUNK_TRAJECTORIES)
    if isinstance(chunk, bool) or not isinstance(chunk, int) or chunk < 1:
        raise SpecError(f"chunk_trajectories = {chunk!r} is not a positive integer")
    engine = document.get("engine", "auto")
    if engine not in ("auto", "numba", "numpy"):
        raise SpecError(f"engine = {engine!r} is not one of auto, numba, numpy")
    legs = _legs(document.get("legs"), manoeuvre)
    damping = _damping(document.get("damping"))
    valve = document.get("valve", "open")
    if valve not in ("open", "closed", "auto"):
        raise SpecError(f"valve = {valve!r} is not one of open, closed, auto")
    if "settle_time" in metrics and abs(round(1800.0 / step) * step - 1800.0) > 1e-9:
        raise SpecError(
            f"metrics: settle_time reads x1 every 30 min: 1800 s is not a whole number of steps of {step!r} s"
        )
    source = {
        "compass": compass,
        "compass_overrides": overrides,
        "manoeuvre": manoeuvre,
        "start": start,
        "duration_s": duration,
        "step_s": step,
        "axes": {k: list(v) for k, v in axes.items()},
        "runs": runs,
        "seed": seed,
        "metrics": list(metrics),
        "threshold_arcmin": threshold,
        "fixed_latitude": fixed_latitude,
        "engine": engine,
    }
    if "torque_psd" not in axes:
        source["torque_psd"] = torque
    if legs:
        source["legs"] = [dict(leg) for leg in legs]
    if "damping" in document:
        source["damping"] = damping if isinstance(damping, str) or damping is None else dict(damping)
    if "valve" in document:
        source["valve"] = valve
    digest = hashlib.sha256(json.dumps(source, sort_keys=True).encode()).hexdigest()[:16]
    spec = SweepSpec(
        compass=compass,
        compass_overrides=overrides,
        manoeuvre=manoeuvre,
        start=start,
        duration_s=duration,
        step_s=step,
        axes=axes,
        runs=runs,
        seed=seed,
        metrics=tuple(metrics),
        threshold_arcmin=threshold,
        fixed_latitude=fixed_latitude,
        chunk_trajectories=chunk,
        engine=engine,
        source=source,
        digest=digest,
        legs=legs,
        damping=damping if "damping" in document else "file",
        valve=valve,
    )
    if check:
        check_points(spec)
    return spec


def point_label(point: dict[str, float]) -> str:
    """``latitude_deg=60, speed_mps=15`` (for messages)."""
    return ", ".join(f"{k}={v:g}" for k, v in point.items())


def compass_for(spec: SweepSpec, point: dict[str, float]) -> CompassParameters:
    """The compass of a point: preset/file, then overrides, then the point's compass axes (SI)."""
    from dataclasses import replace

    values = {**spec.compass_overrides, **{k: point[k] for k in COMPASS_AXES if k in point}}
    design_deg = values.get("design_latitude_deg", point["latitude_deg"])
    if not -90 <= design_deg <= 90:
        raise SpecError(f"design_latitude_deg = {design_deg:g} is outside [-90, 90]")
    epsilon = math.radians(values["epsilon_deg"]) if "epsilon_deg" in values else None
    params = resolve(spec.compass, math.radians(design_deg), epsilon=epsilon)
    changes = {
        k: values[k] for k in ("angular_momentum", "spring_constant", "pendulous_moment") if k in values
    }
    if changes:
        params = replace(params, **changes)
        if epsilon is None and params.name == "roitenberg1964":
            params = params.with_epsilon(
                design_epsilon(
                    math.radians(design_deg),
                    params.angular_momentum,
                    params.spring_constant,
                    params.pendulous_moment,
                    params.earth,
                )
            )
    damping_axes = any(k in point for k in DAMPING_AXES)
    if spec.damping == "file" and not damping_axes:
        return params  # the compass file's damping, if any
    if spec.damping is None and not damping_axes:
        return params.with_damping(None)
    base = spec.damping
    if base == "file":  # damping axes over the file's damping (or over the defaults)
        from dataclasses import asdict

        file_damping = asdict(params.damping) if params.damping is not None else {}
        base = {("tau_s" if k == "tau" else k): v for k, v in file_damping.items()}
    try:
        return params.with_damping(_damping_of(base, point))
    except ParameterError as error:
        raise SpecError(f"point {point_label(point)}: {error}") from None


def manoeuvre_for(spec: SweepSpec, point: dict[str, float]) -> Any:
    """The :class:`..core.batch.Manoeuvre` of a point (as ``gyrocompass-sim simulate`` builds it)."""
    from ..core.batch import Manoeuvre

    speed = spec.value(point, "speed_mps")
    course = math.radians(spec.value(point, "initial_course_deg"))
    change = spec.value(point, "change_time_s")
    if speed < 0:
        raise SpecError(f"speed_mps = {speed:g} is negative")
    if change < 0:
        raise SpecError(f"change_time_s = {change:g} is negative")
    if spec.manoeuvre == "circulation":
        return Manoeuvre.circulation(speed, course, spec.value(point, "turn_rate_rad_s"), change)
    if spec.manoeuvre == "steady":
        return Manoeuvre.steady(speed, course)
    if spec.manoeuvre == "legs":
        from ..core.motion import Leg, LegSequence

        legs = []
        for k, leg in enumerate(spec.legs):
            options = {}
            if "hold_s" in leg:
                options["hold"] = leg["hold_s"]
            if "turn_rate_rad_s" in leg:
                options["turn_rate"] = leg["turn_rate_rad_s"]
            if "acceleration_mps2" in leg:
                options["acceleration"] = leg["acceleration_mps2"]
            try:
                legs.append(Leg(math.radians(leg["course_deg"]), leg["speed_mps"], **options))
            except ParameterError as error:
                raise SpecError(f"legs[{k}]: {error}") from None
        return LegSequence(speed, course, tuple(legs))
    if spec.manoeuvre == "speed-change":
        accel = spec.value(point, "acceleration_mps2")
        final = spec.value(point, "final_speed_mps")
        if accel <= 0 or final < 0:
            raise SpecError(f"acceleration_mps2 = {accel:g} / final_speed_mps = {final:g} out of range")
        return Manoeuvre.speed_change(course, speed, final, accel, change)
    rate = abs(spec.value(point, "turn_rate_rad_s"))
    if not 0 < rate <= 1:
        raise SpecError(f"turn_rate_rad_s = {rate:g} is outside (0, 1] for a course change")
    final = math.radians(spec.value(point, "final_course_deg"))
    return Manoeuvre.course_change(speed, course, final, rate, change)


def check_points(spec: SweepSpec) -> None:
    """Fail before any work on a latitude beyond the limit or a point without an equilibrium (4.2)
    at some time of its manoeuvre; the message names the entry or the point."""
    import numpy as np

    from ..core.batch import housing_equilibrium_array

    if spec.n_points > 5_000_000:
        raise SpecError(f"axes: the grid has {spec.n_points} points (at most 5000000)")
    for v in spec.axes.get("latitude_deg", ()):
        if not -90 < v < 90:
            raise SpecError(f"axes.latitude_deg = {v:g} is outside (-90, 90)")
    cache: dict[tuple, CompassParameters] = {}
    compass_keys = [k for k in COMPASS_AXES if k in spec.axes]
    times = np.linspace(0.0, spec.duration_s, 50)
    for point in spec.points():
        key = (point["latitude_deg"], *(point[k] for k in compass_keys))
        if key not in cache:
            try:
                cache[key] = compass_for(spec, point)
            except ParameterError as error:
                raise SpecError(f"point {point_label(point)}: {error}") from None
        params = cache[key]
        limit = math.degrees(params.latitude_limit)
        if abs(point["latitude_deg"]) >= limit:
            raise SpecError(
                f"axes.latitude_deg = {point['latitude_deg']:g} is outside the allowed range "
                f"(-{limit:g}, {limit:g})"
            )
        try:
            manoeuvre = manoeuvre_for(spec, point)
        except ParameterError as error:
            raise SpecError(f"point {point_label(point)}: {error}") from None
        if abs(params.epsilon - math.pi / 2) >= 1e-12:
            continue  # for ε < π/2, h(0) > 0 > h(ε): (4.2) has a root at every speed (PHYSICS.md §6)
        earth = params.earth
        lat = math.radians(point["latitude_deg"])
        ve_vn = [manoeuvre.velocity(float(t)) for t in times]
        speed = np.hypot(
            earth.radius * earth.rotation_rate * math.cos(lat) + np.array([v.v_east for v in ve_vn]),
            np.array([v.v_north for v in ve_vn]),
        )
        delta = housing_equilibrium_array(
            speed, params.angular_momentum, params.spring_constant, params.epsilon, earth.radius
        )
        if not np.all(np.isfinite(delta)):
            worst = float(speed[~np.isfinite(delta)].max())
            limit_speed = params.spring_constant * earth.radius / params.angular_momentum
            raise SpecError(
                f"point {point_label(point)}: the housing equation (4.2) has no root at V = {worst:.3f} m/s "
                f"(needs V < kappa*R/2B = {limit_speed:.3f} m/s)"
            )
